"""Chapter 2 over DDS: ingest replays a tracker session, the learner learns and stores the skill, a new
movement is generated for new object locations and executed on the simulated Baxter."""
import json
import math
import os
import shutil
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point

from manip_learning_msgs.msg import ContactEvents, Demonstration, SkillModel
from manip_learning_msgs.srv import GenerateMovement, ReplaySession, ResetScene
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, SKILLS_QOS
from manip_learning_ros.paths import share_path
from manip_learning_ros.demonstration.synthetic_demonstrations import generate_session
from manip_learning_ros.demonstration.tracker_sessions import SETUP_FILE, read_session, write_session_csv
from manip_learning_ros.robot.grasping import FINGER_SPEED
from manip_learning_ros.robot.joint_interface import GRIPPER_STROKE
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration
DATA = share_path('data', 'demonstrations')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    library = str(tmp_path_factory.mktemp('skills'))
    nodes = {'sim': NodeProcess('baxter_sim', 'ch2_sim', {'scene': 'empty', 'real_time_factor': 3.0}),
             'ingest': NodeProcess('hand_tracker_ingest', 'ch2_ingest', {}),
             'learner': NodeProcess('segmenter_dmp_learner', 'ch2_learner', {'skill_library': library})}
    client = Client('ch2_test_client')
    client.library = library
    client.skills = client.collect(SkillModel, '/skills', SKILLS_QOS)
    client.contacts = client.collect(ContactEvents, '/robot/contacts')
    client.diagnostics = client.collect(DiagnosticArray, '/diagnostics')
    client.demo_pub = client.node.create_publisher(Demonstration, '/demonstrations', DEMONSTRATIONS_QOS)
    try:
        yield client
    finally:
        client.close()
        stop_all(nodes)


def chop_request(truth):
    """Grasp and release 5 cm beyond the demonstrated ones, and the generate(execute=true) request for them."""
    grasp = np.array(truth['grasp_position']) + [0.05, 0.0, 0.0]
    release = np.array(truth['release_position']) + [0.05, 0.0, 0.0]
    return grasp, release, GenerateMovement.Request(
        skill_name='chop', start=Point(x=0.55, y=0.35, z=0.25), grasp=Point(x=grasp[0], y=grasp[1], z=grasp[2]),
        release=Point(x=release[0], y=release[1], z=release[2]), duration=float(truth['duration']) * 1.5,
        execute=True)


def test_bad_replays_are_rejected_with_a_reason(graph):
    missing = graph.call(ReplaySession, '/ch2_ingest/replay_session', ReplaySession.Request(path='/no/such.csv'))
    assert not missing.success and 'no/such.csv' in missing.message


def test_malformed_demonstration_is_rejected_and_nothing_is_learned(graph):
    bad = Demonstration(name='broken', task='broken', times=[0.0, 0.1, 0.2], palm=[Point()] * 2,
                        finger_gap=[0.0, 0.0, float('nan')])
    wait_until(lambda: graph.demo_pub.get_subscription_count() >= 1, 20.0, 'learner not subscribed')
    graph.demo_pub.publish(bad)
    wait_until(lambda: any('broken' in s.message for d in graph.diagnostics for s in d.status), 20.0,
               'no diagnostic about the malformed demonstration')
    assert not any(s.name == 'broken' for s in graph.skills)


def test_replay_learns_the_chop_skill_and_generation_executes_it(graph):
    truth = json.load(open(os.path.join(DATA, 'chop_train.truth.json')))
    wait_until(lambda: graph.node.count_subscribers('/demonstrations') >= 1, 30.0, 'learner not subscribed')
    reply = graph.call(ReplaySession, '/ch2_ingest/replay_session',
                       ReplaySession.Request(path=os.path.join(DATA, 'chop_train.csv'), task='chop'))
    assert reply.success and reply.accepted == 1, reply.message
    wait_until(lambda: any(s.name == 'chop' for s in graph.skills), 60.0, 'no chop skill published')
    skill = next(s for s in graph.skills if s.name == 'chop')
    manipulation = [seg for seg in skill.segments if seg.label.startswith('manipulation')]
    assert len(manipulation) == 2 * truth['stroke_count']  # a down and an up movement per stroke
    assert abs(skill.key_times[0] - truth['grasp_time']) < 3 / 30.0
    assert os.path.isfile(os.path.join(graph.library, 'chop.v1.json'))

    grasp, release, request = chop_request(truth)
    del graph.contacts[:]
    reply = graph.call(GenerateMovement, '/ch2_learner/generate', request, timeout=180.0)
    assert reply.success, reply.message
    path = np.array([[p.x, p.y, p.z] for p in reply.positions])
    assert np.linalg.norm(path[0] - [0.55, 0.35, 0.25]) < 1e-6
    assert np.min(np.linalg.norm(path - grasp, axis=1)) < 0.01
    assert np.min(np.linalg.norm(path - release, axis=1)) < 0.01
    assert 'manipulation' in reply.phases and math.isfinite(reply.execution_rms_error)
    print(f'executed chop: gripper RMS error {reply.execution_rms_error * 1000:.1f} mm')
    assert reply.execution_rms_error < 0.02
    assert not [e for c in graph.contacts for e in c.events], 'the arm touched something'


def _replay_copy(graph, tmp_path, session, name, task):
    """Write a session with the set-up beside it (tracker_sessions.resolve_setup) and replay it."""
    write_session_csv(str(tmp_path / f'{name}.csv'), session)
    shutil.copy(os.path.join(os.path.dirname(session.meta.get('path', os.path.join(DATA, 'x'))), SETUP_FILE),
                tmp_path / SETUP_FILE)
    wait_until(lambda: graph.node.count_subscribers('/demonstrations') >= 1, 30.0, 'learner not subscribed')
    return graph.call(ReplaySession, '/ch2_ingest/replay_session',
                      ReplaySession.Request(path=str(tmp_path / f'{name}.csv'), task=task), timeout=60.0)


def test_real_recording_with_occluded_finger_gives_one_skill_per_repetition(graph, tmp_path):
    """vMCI subject2 run 2 (index tip hidden 0.23 s, rejected before issue 17): two pick-and-place cycles."""
    session = read_session(os.path.join(share_path('data', 'real_demonstrations', 'vmci_pnp'),
                                        'vmci_pnp_subject2.csv'))
    reply = _replay_copy(graph, tmp_path, session.subset(session.demo == 1), 'vmci_run2', 'pnp')
    assert reply.success and reply.accepted == 1 and reply.rejected == 0, reply.message
    wait_until(lambda: sum(s.name == 'pnp' for s in graph.skills) >= 2, 180.0, 'no two pnp skill versions')
    assert sorted(s.version for s in graph.skills if s.name == 'pnp') == [1, 2]
    assert any('bridged' == kv.key and 'index' in kv.value for d in graph.diagnostics for s in d.status
               for kv in s.values)


# the sim's fingers follow their set-point at FINGER_SPEED: a full stroke (open -> closed) takes
# GRIPPER_STROKE / FINGER_SPEED = 0.21 s, the opening crosses 50 % half-way. The learner sends the opening's
# changes with the goal (its gripper schedule), which the sim runs in sim time, so the gripper is on time at
# any real_time_factor and load (the fixture's 3). Allowed: one full stroke plus 0.1 s for finding the
# trajectory's start in the joint states (before, the learner switched the gripper from the action feedback
# and was 0.45-0.91 s late on a loaded machine even in real time)
GRIPPER_TOLERANCE = GRIPPER_STROKE / FINGER_SPEED + 0.1
PATH_TOLERANCE = 0.015   # m, executed gripper vs generated path at every generated sample (measured 6.6 mm)


def _stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_real_recording_executes_with_the_gripper_closed_over_the_learned_hold(graph, tmp_path):
    """vMCI subject2 run 2 (real) -> hand_tracker_ingest -> segmenter_dmp_learner -> generate(execute=true) of
    its first repetition (box from the shelf to the table) for the demonstrated grasp / release and for the
    box 3 cm further in y, from the demonstration's start, on the simulated left arm: the movement is
    reachable with the gripper down (the set-up's robot centre, scripts/import_vmci_pnp.py), the gripper is
    closed over the learned hold and the executed gripper follows the generated path."""
    from manip_learning_msgs.msg import GripperState
    from sensor_msgs.msg import JointState
    from manip_learning_ros.demonstration.hand_skill import learn_skills
    from manip_learning_ros.demonstration.tracker_sessions import load_demonstrations
    from manip_learning_ros.robot.kinematics import BaxterArm
    session = read_session(os.path.join(share_path('data', 'real_demonstrations', 'vmci_pnp'),
                                        'vmci_pnp_subject2.csv'))
    reply = _replay_copy(graph, tmp_path, session.subset(session.demo == 1), 'vmci_run2', 'pnp')
    assert reply.success and reply.rejected == 0, reply.message
    wait_until(lambda: any(s.name == 'pnp' and s.version == 1 for s in graph.skills), 180.0, 'no pnp v1')
    skill = next(s for s in graph.skills if s.name == 'pnp' and s.version == 1)
    demo, = load_demonstrations(str(tmp_path / 'vmci_run2.csv'))        # the same set-up rule, offline
    assert not demo.warnings, demo.warnings                              # inside the left arm's workspace
    offline = learn_skills(demo.stamps, demo.palm, demo.finger_gap, name='pnp')[0][0]
    assert np.allclose(skill.key_times, offline.key_times)
    keys = np.array([[p.x, p.y, p.z] for p in skill.key_points])
    start = demo.palm[0]
    arm = BaxterArm('left')
    # deep queues: with the default 10 the test's executor, starved at a load of 7, lost 0.5-0.7 s of joint
    # states (sim time) in the first execution, and the path error interpolated across the gap reached 13.7 mm
    joints = graph.collect(JointState, '/robot/joint_states', 1000)
    states = graph.collect(GripperState, '/robot/end_effector/left_gripper/state', 1000)
    _execute_real_pnp(graph, arm, offline, start, keys, joints, states)


def _execute_real_pnp(graph, arm, offline, start, keys, joints, states):
    from manip_learning_ros.robot.kinematics import LEFT_ARM_JOINTS
    for shift in ((0.0, 0.0, 0.0), (0.0, 0.03, 0.0)):
        grasp, release = keys[0] + shift, keys[-1] + shift
        assert graph.call(ResetScene, '/ch2_sim/reset_scene', ResetScene.Request()).success
        time.sleep(0.5)
        del joints[:], states[:], graph.contacts[:]
        # the human carried the box 0.92 m in 1.27 s: at that speed left_s0 would need 3.7 rad/s (limit 1.5),
        # at 4.5 x the demonstrated time 0.83 rad/s
        request = GenerateMovement.Request(
            skill_name='pnp', version=1, start=Point(x=start[0], y=start[1], z=start[2]),
            grasp=Point(x=grasp[0], y=grasp[1], z=grasp[2]), release=Point(x=release[0], y=release[1], z=release[2]),
            duration=4.5 * offline.duration, execute=True)
        reply = graph.call(GenerateMovement, '/ch2_learner/generate', request, timeout=240.0)
        assert reply.success, reply.message
        time.sleep(0.5)
        path, times = np.array([[p.x, p.y, p.z] for p in reply.positions]), np.array(reply.times)
        assert np.min(np.linalg.norm(path - grasp, axis=1)) < 0.01
        assert np.min(np.linalg.norm(path - release, axis=1)) < 0.01
        phases, opening = np.array(reply.phases), np.array(reply.gripper_opening)
        assert np.all(opening[phases == 'manipulation'] == 0.0) and np.all(opening[phases != 'manipulation'] == 100.0)
        assert not [s for d in graph.diagnostics for s in d.status if 'saturated' in s.message]
        # the arm starts moving when the trajectory starts; its first point follows a lead-in move
        joint_states, gripper_states = list(joints), list(states)    # the sim keeps publishing
        index = {n: i for i, n in enumerate(joint_states[0].name)}
        t_joint = np.array([_stamp(m) for m in joint_states])
        q = np.array([[m.position[index[n]] for n in LEFT_ARM_JOINTS] for m in joint_states])
        speed = np.array([max(abs(m.velocity[index[n]]) for n in LEFT_ARM_JOINTS) for m in joint_states])
        t0 = t_joint[np.flatnonzero(speed > 0.02)[0]]
        first = reply.joint_trajectory.points[0].time_from_start
        due = t0 + first.sec + 1e-9 * first.nanosec + times          # when each generated sample is due
        executed = np.array([arm.fk_position(x) for x in q])
        at_due = np.array([np.interp(due, t_joint, executed[:, k]) for k in range(3)]).T
        error = np.linalg.norm(at_due - path, axis=1)
        held = due[phases == 'manipulation']
        t_state = np.array([_stamp(m) for m in gripper_states])
        closed = np.flatnonzero(np.array([m.position for m in gripper_states]) < 50.0)
        assert closed.size and np.all(np.diff(closed) == 1), 'the gripper did not close once'
        t_close, t_open = t_state[closed[0]], t_state[min(closed[-1] + 1, len(t_state) - 1)]
        print(f'pnp v1 executed, box moved {shift}: path error max {1000 * error.max():.1f} mm (mean '
              f'{1000 * error.mean():.1f}) over {len(path)} samples; gripper closed {t_close - held[0]:+.2f} s / '
              f'opened {t_open - held[-1]:+.2f} s from the learned grasp / release ({held[-1] - held[0]:.2f} s hold)')
        assert error.max() < PATH_TOLERANCE
        assert abs(t_close - held[0]) < GRIPPER_TOLERANCE and abs(t_open - held[-1]) < GRIPPER_TOLERANCE
        assert not [e for c in graph.contacts for e in c.events], 'the arm touched something'


def test_one_dwell_recording_executes_with_the_gripper_closing_and_opening_at_the_learned_times(graph, tmp_path):
    from manip_learning_msgs.msg import GripperState
    session, truth = generate_session('press', 'train', seed=1)
    session.meta['path'] = os.path.join(DATA, 'press.csv')      # the shipped set-up goes beside it
    reply = _replay_copy(graph, tmp_path, session, 'press_train', 'press')
    assert reply.success and reply.accepted == 1, reply.message
    wait_until(lambda: any(s.name == 'press' for s in graph.skills), 180.0, 'no press skill published')
    skill = next(s for s in graph.skills if s.name == 'press')
    assert abs(skill.key_times[0] - truth['grasp_time']) < 3 / 30.0
    assert abs(skill.key_times[-1] - truth['release_time']) < 3 / 30.0
    states = graph.collect(GripperState, '/robot/end_effector/left_gripper/state', 1000)
    grasp, release = np.array(truth['grasp_position']), np.array(truth['release_position'])
    request = GenerateMovement.Request(skill_name='press', start=Point(x=0.55, y=0.35, z=0.25),
                                       grasp=Point(x=grasp[0], y=grasp[1], z=grasp[2]),
                                       release=Point(x=release[0], y=release[1], z=release[2]),
                                       duration=float(truth['duration']) * 2.5, execute=True)
    reply = graph.call(GenerateMovement, '/ch2_learner/generate', request, timeout=180.0)
    assert reply.success, reply.message
    phases = np.array(reply.phases)
    times = np.array(reply.times)
    held = times[phases == 'manipulation']
    opening = np.array(reply.gripper_opening)
    assert np.all(opening[phases == 'manipulation'] == 0.0) and np.all(opening[phases != 'manipulation'] == 100.0)
    t = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states])
    pos = np.array([s.position for s in states])
    closed = np.flatnonzero(pos < 50.0)
    assert closed.size, 'the gripper never closed'
    t_close, t_open = t[closed[0]], t[closed[-1] + 1] if closed[-1] + 1 < len(t) else t[-1]
    print(f'press executed: gripper closed {t_open - t_close:.2f} s (sim), learned hold {held[-1] - held[0]:.2f} s')
    assert abs((t_open - t_close) - (held[-1] - held[0])) < 0.05     # both crossings lag by half a stroke


def test_generate_reports_a_preempted_execution_as_failed(graph):
    # a JointCommand during the execution ends the goal with PREEMPTED: before, the goal ended with code 0
    # and generate(execute=true) replied "executed" 0.74 rad short of the movement's end
    from manip_learning_msgs.msg import JointCommand
    from manip_learning_ros.robot.kinematics import LEFT_ARM_JOINTS
    from sensor_msgs.msg import JointState
    states = graph.collect(JointState, '/robot/joint_states')
    commands = graph.node.create_publisher(JointCommand, '/robot/limb/left/joint_command', 10)
    _, _, request = chop_request(json.load(open(os.path.join(DATA, 'chop_train.truth.json'))))
    # from the home posture again, as the execution above (from its end pose the generated trajectory is
    # rejected: 'time_from_start must be strictly increasing')
    assert graph.call(ResetScene, '/ch2_sim/reset_scene', ResetScene.Request()).success
    client = graph.node.create_client(GenerateMovement, '/ch2_learner/generate')
    assert client.wait_for_service(timeout_sec=20.0)
    wait_until(lambda: commands.get_subscription_count() >= 1, 20.0, 'the sim does not take joint commands')
    future = client.call_async(request)
    wait_until(lambda: future.done() or (states and max(abs(v) for v in states[-1].velocity[:7]) > 0.02), 180.0,
               'the arm never moved')
    assert not future.done(), f'generate replied before the arm moved: {future.result().message}'
    time.sleep(0.5)
    index = {n: i for i, n in enumerate(states[-1].name)}
    here = [states[-1].position[index[n]] for n in LEFT_ARM_JOINTS]
    commands.publish(JointCommand(mode=JointCommand.POSITION_MODE, names=LEFT_ARM_JOINTS, command=here))
    wait_until(future.done, 60.0, 'generate did not reply')
    reply = future.result()
    assert not reply.success and 'preempted by a joint command' in reply.message and '(-6)' in reply.message, \
        reply.message
