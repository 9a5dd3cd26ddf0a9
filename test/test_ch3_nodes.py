"""Chapter 3 over DDS: ProMP imitation, MPC adaptation around a bowl and around a bottle on the table (the
objects as baxter_sim's sphere covers, one weight slot per object), operator feedback through the
feedback_tool, execution in the simulator, and the coactive service keeping what it learned across a restart."""
import os
import subprocess
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_msgs.msg import AdaptedTrajectory, ContactEvents, ObstacleSphere, RewardWeights, TaskContext
from manip_learning_msgs.srv import AdaptMovement, ImitateMovement, ResetScene, SetObjectPose, SubmitFeedback
from manip_learning_ros import storage
from manip_learning_ros.adaptation import path_quality
from manip_learning_ros.adaptation.coactive_learning import CoactiveLearner
from manip_learning_ros.adaptation.reward_features import WeightLayout
from manip_learning_ros.robot.arm_motion import execution_timing
from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import LATCHED, WEIGHTS_QOS
from manip_learning_ros.ros.trajectory_client import ThreadSafeActionClient
from manip_learning_ros.paths import share_path
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos
from manip_learning_ros.robot.scenes import models_dir
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    home = tmp_path_factory.mktemp('ch3')
    params = {'coactive': {'weights_dir': str(home / 'coactive')}}
    nodes = {'sim': NodeProcess('baxter_sim', 'ch3_sim', {'scene': 'table_bowl', 'real_time_factor': 3.0}),
             'promp': NodeProcess('promp_imitator', 'ch3_promp', {'model_file': str(home / 'transfer.json')}),
             'mpc': NodeProcess('mpc_adapter', 'ch3_mpc', {}),   # the defaults: 4-sphere covers, 12 slots, compiled
             'coactive': NodeProcess('coactive_feedback', 'coactive_feedback', params['coactive'])}
    client = Client('ch3_test_client')
    client.nodes, client.params = nodes, params
    client.adapted = client.collect(AdaptedTrajectory, '/adapted_trajectory', LATCHED)
    client.weights = client.collect(RewardWeights, '/reward_weights', WEIGHTS_QOS)
    client.contexts = client.collect(TaskContext, '/perception/task_context')
    client.contacts = client.collect(ContactEvents, '/robot/contacts', 50)
    client.diagnostics = client.collect(DiagnosticArray, '/diagnostics')
    client.action = ThreadSafeActionClient(client.node, ExecuteJointTrajectory, '/robot/limb/left/follow_joint_trajectory')
    client.home = home
    try:   # the adaptations below run on the compiled NLP (its gcc build starts with the node: an empty cache)
        wait_until(lambda: compiled_in_use(client), 600.0, 'mpc_adapter did not report its compiled NLP in use')
        yield client
    finally:
        client.close()
        stop_all(nodes)

def compiled_in_use(graph):
    """Whether ch3_mpc reported on /diagnostics that it adapts with the compiled NLP; a failed compilation
    fails the test."""
    reports = [s for d in graph.diagnostics for s in d.status if s.name == 'ch3_mpc']
    failed = [s.message for s in reports if 'compiling the NLP failed' in s.message]
    assert not failed, failed
    return any(s.message == 'compiled NLP in use' for s in reports)


def transfer_ends():
    """Start and goal of the longest training transfer (0.49 m): with an 8 cm ball midway the whole arm is
    8-9 cm clear of it at both ends (the held-out demo's 0.2 m transfer puts the hand into such a ball)."""
    demos = load_demos(share_path('data', 'transfer_demos', 'train.json'))
    demo = max(demos, key=lambda demo: np.linalg.norm(demo['start'][:2] - demo['target'][:2]))
    return demo['positions'][0], demo['positions'][-1]


def restart_coactive(graph, object_type):
    """Stop coactive_feedback, start it again on the same weights folder, and return the weights it republishes
    for object_type."""
    graph.nodes['coactive'].stop()
    del graph.weights[:]
    graph.nodes['coactive'] = NodeProcess('coactive_feedback', 'coactive_feedback', graph.params['coactive'])
    wait_until(lambda: any(w.object_type == object_type for w in graph.weights), 30.0,
               f'restarted coactive_feedback did not republish the {object_type} weights')
    return next(w for w in graph.weights if w.object_type == object_type)


def test_imitation_adaptation_feedback_and_restart(graph):
    start, goal = transfer_ends()
    reply = graph.call(ImitateMovement, '/ch3_promp/imitate', ImitateMovement.Request(
        skill_name='transfer', start_joints=start.tolist(), goal_joints=goal.tolist()), timeout=120.0)  # start-up
    assert reply.success, reply.message
    _, _, mean, variance = cv.trajectory_with_variance_to_arrays(reply.imitation)
    assert mean.shape == (201, 7) and variance.shape == (201, 7)
    assert np.allclose(mean[0], start, atol=1e-3) and np.allclose(mean[-1], goal, atol=1e-3)

    arm = BaxterArm()
    path = arm.fk_positions(mean)
    bowl = path[len(path) // 2] + [0.0, 0.0, -0.02]
    context = TaskContext(object_type='bottle', obstacles=[ObstacleSphere(
        name='bowl', center=Point(x=bowl[0], y=bowl[1], z=bowl[2]), radius=0.08)])
    adapted = graph.call(AdaptMovement, '/ch3_mpc/adapt', AdaptMovement.Request(
        imitation=reply.imitation, context=context), timeout=240.0)
    assert adapted.success and adapted.constraints_satisfied, adapted.message
    assert min(adapted.min_clearance) >= -1e-6
    _, _, y, _ = cv.joint_trajectory_to_arrays(adapted.adapted)
    assert np.allclose(y[-1], mean[-1], atol=1e-5)
    print(adapted.message)
    wait_until(lambda: graph.adapted, 10.0, 'no /adapted_trajectory')

    tool = subprocess.run(['feedback_tool', 'nudge', 'around'], capture_output=True, text=True, timeout=120)
    assert tool.returncode == 0, tool.stdout + tool.stderr
    assert 'learning error e(i)' in tool.stdout and 'w_O0_beside' in tool.stdout
    wait_until(lambda: any(w.object_type == 'bottle' and w.iteration == 1 for w in graph.weights), 10.0,
               'no updated weights for the bottle')
    learned = next(w for w in graph.weights if w.object_type == 'bottle' and w.iteration == 1)

    bad = graph.call(SubmitFeedback, '/coactive_feedback/submit', SubmitFeedback.Request(
        feedback=cv.arrays_to_joint_trajectory(arm.joint_names[:6], [0.0, 1.0], np.zeros((2, 6))),
        context=context))
    assert not bad.success and 'missing joints' in bad.message

    restored = restart_coactive(graph, 'bottle')
    assert restored.iteration == 1 and np.allclose(restored.response, learned.response)


def test_held_out_transfer_is_adapted_around_the_perceived_bowl(graph):
    """The README's recipe: the first held-out demonstration's start and goal, adapted around the bowl that
    baxter_sim perceives on the table (no obstacles in the request).  With the bowl's bounding-box sphere
    (11.8 cm, plus a 4.5 cm margin) the goal posture's fingers were inside it and ~/adapt refused; its
    4-sphere cover (margin 5 mm) leaves the goal posture 2.6 mm clear (a 3-sphere cover, one 8.8 cm sphere
    over half the disc, 3.3 mm inside)."""
    held = load_demos(share_path('data', 'transfer_demos', 'held_out.json'))[0]['positions']
    seen = graph.collect(TaskContext, '/perception/task_context')
    wait_until(lambda: any(len(c.obstacles) == 4 for c in seen), 60.0, 'baxter_sim perceives no bowl')
    reply = graph.call(ImitateMovement, '/ch3_promp/imitate', ImitateMovement.Request(
        skill_name='transfer', start_joints=held[0].tolist(), goal_joints=held[-1].tolist()))
    assert reply.success, reply.message
    adapted = graph.call(AdaptMovement, '/ch3_mpc/adapt', AdaptMovement.Request(
        imitation=reply.imitation, context=TaskContext(object_type='bottle')), timeout=240.0)
    assert adapted.success and adapted.constraints_satisfied, adapted.message
    assert len(adapted.min_clearance) == 4 and min(adapted.min_clearance) >= -1e-6
    wait_until(lambda: graph.adapted and len(graph.adapted[-1].context.obstacles) == 4, 10.0,
               'no /adapted_trajectory around the perceived bowl')
    # the bowl as its 4-sphere cover (quarters of its disc, 6.5 cm plus the 5 mm margin), one object
    bowl = graph.adapted[-1].context.obstacles
    assert {o.name for o in bowl} == {'bowl'} and all(o.center.z == pytest.approx(-0.07, abs=1e-3) for o in bowl)
    assert [o.radius for o in bowl] == pytest.approx([0.0651 + 0.005] * 4, abs=1e-3)


# the bottle situation: start and goal of transfer_situation(default_rng(3), ProMP of train.json, arm, 0.38),
# the bottle (21 cm, the shipped model) on the table under the imitation's middle, where its arm enters it
BOTTLE_START = [-0.802, -0.909, 0.557, 1.518, -0.38, 1.071, -2.512]
BOTTLE_GOAL = [-1.634, -0.957, 0.664, 1.943, -0.536, 0.768, -3.017]
PARKED = [1.0, -0.35]   # table corner outside the left arm's transfer workspace (scripts/demo.py)


def bottle_scene(folder, xy):
    """A table scene file with the shipped bottle standing on it at xy as an obstacle."""
    path = os.path.join(folder, 'table_bottle.yaml')
    with open(path, 'w') as fh:
        fh.write('name: table_bottle\nfloor_z: -0.93\n'
                 'table: {surface_z: -0.1, x_min: 0.35, x_max: 1.05, y_left: 0.75, y_right: -0.45, thickness: 0.04}\n'
                 f'objects:\n  - {{name: bottle, model: {os.path.join(models_dir(), "bottle.urdf")}, role: obstacle, '
                 f'position: [{float(xy[0])!r}, {float(xy[1])!r}], yaw: 0.0, fixed: true}}\n')
    return path


def execute(graph, arm, y):
    """Run y on the sim's left arm (arm_motion.execution_timing, lead-in from where the arm is); the
    contact events with the bottle during it."""
    times, velocities = execution_timing(arm, y)
    lead = 3.0
    del graph.contacts[:]
    goal = ExecuteJointTrajectory.Goal(trajectory=cv.arrays_to_joint_trajectory(arm.joint_names, times + lead, y,
                                                                               velocities))
    sent = graph.action.send_goal_async(goal)   # from this thread: ThreadSafeActionClient (rclpy issue 1123)
    wait_until(sent.done, 30.0, 'trajectory goal not answered')
    assert sent.result().accepted
    result = sent.result().get_result_async()
    wait_until(result.done, 120.0 + 4.0 * (times[-1] + lead), 'execution did not finish')
    assert result.result().result.error_code == ExecuteJointTrajectory.Result.SUCCESSFUL, \
        result.result().result.error_string
    time.sleep(0.5)
    return [e for c in graph.contacts for e in c.events if e.object_name == 'bottle']


def restart_with_a_file_of_another_layout(graph, arm):
    """coactive_feedback restarted with a weight file of another layout next to its own (one obstacle slot,
    as max_obstacles 1 writes it): that file is set aside with the reason, the leaking bottle's weights
    (3 object slots, learned on its 4-sphere cover) come back unchanged."""
    learned = next(w for w in graph.weights if w.object_type == 'leaking_bottle' and w.iteration == 1)
    other = CoactiveLearner(None, arm, WeightLayout(arm.dof, 1))
    storage.atomic_write_json(os.path.join(graph.params['coactive']['weights_dir'], 'cup.json'), other.to_dict())
    restored = restart_coactive(graph, 'leaking_bottle')
    assert restored.iteration == 1 and list(restored.response) == list(learned.response)
    out = graph.nodes['coactive'].output()
    assert 'n_obstacles=1 does not match d=7, n_obstacles=3' in out and 'set aside' in out, out


def test_bottle_cover_adapted_corrected_around_and_executed(graph):
    """Issue 18 over ROS: baxter_sim reports the bottle on the table as its sphere cover (3 spheres named
    bottle, scenes.obstacle_sphere_sets as evidence_ch3 models it, plus obstacle_margin); the adapter uses
    those spheres as one object with one weight slot; one `feedback_tool nudge around` correction and the
    next adaptation of the same situation, after a restart of coactive_feedback, passes around it
    (path_quality.passage_side on the whole passage, as evidence_ch3 judges it) and runs in the simulator
    without touching it."""
    arm = BaxterArm()
    reply = graph.call(ImitateMovement, '/ch3_promp/imitate', ImitateMovement.Request(
        skill_name='transfer', start_joints=BOTTLE_START, goal_joints=BOTTLE_GOAL), timeout=120.0)
    assert reply.success, reply.message
    _, _, y_D, _ = cv.trajectory_with_variance_to_arrays(reply.imitation, arm.joint_names)
    middle = arm.fk_positions(y_D)[len(y_D) // 2, :2]
    sim = BaxterSimulation(bottle_scene(str(graph.home), middle))   # what the library models it as
    cover = np.array([np.r_[c, r] for c, r in sim.obstacle_covers(4, 0.005)['bottle']])
    sim.close()
    assert min(np.min(arm.body_clearance(q, cover)) for q in y_D) < -0.01   # the imitation's arm enters it
    try:
        # the arm goes to the start with the bottle parked, then the bottle is put in the way
        graph.call(ResetScene, '/ch3_sim/reset_scene', ResetScene.Request(scene=bottle_scene(str(graph.home), PARKED)))
        assert graph.action.wait_for_server(timeout_sec=30.0)
        assert not execute(graph, arm, np.array([y_D[0], y_D[0]]))
        del graph.contexts[:]
        wait_until(lambda: graph.contexts, 30.0, 'no task context')
        parked = graph.contexts[-1]
        position, orientation = cv.pose_to_arrays(parked.object_poses[list(parked.object_names).index('bottle')])
        moved = graph.call(SetObjectPose, '/ch3_sim/set_object_pose', SetObjectPose.Request(
            name='bottle', pose=cv.arrays_to_pose(np.r_[middle, position[2]], orientation)))
        assert moved.success, moved.message
        time.sleep(0.5)
        del graph.contexts[:]
        wait_until(lambda: graph.contexts, 30.0, 'no task context')
        perceived = cv.obstacle_array(graph.contexts[-1])
        assert [o.name for o in graph.contexts[-1].obstacles] == ['bottle'] * 4
        assert np.allclose(perceived, cover, atol=1e-5)

        paths = []
        for label in ('initial weights', 'after one correction'):
            del graph.adapted[:]
            adapted = graph.call(AdaptMovement, '/ch3_mpc/adapt', AdaptMovement.Request(
                imitation=reply.imitation, context=TaskContext(object_type='leaking_bottle')), timeout=300.0)
            assert adapted.success and adapted.constraints_satisfied, f'{label}: {adapted.message}'
            assert len(adapted.min_clearance) == 4 and min(adapted.min_clearance) >= -1e-6
            wait_until(lambda: graph.adapted, 20.0, 'no /adapted_trajectory')
            used = graph.adapted[-1].context   # the obstacles the adapter used: the sim's cover, one object
            assert [o.name for o in used.obstacles] == ['bottle'] * 4
            assert np.allclose(cv.obstacle_array(used), cover, atol=1e-5)
            _, _, y, _ = cv.joint_trajectory_to_arrays(adapted.adapted, arm.joint_names)
            paths.append(y)
            print(label, adapted.message, path_quality.passage_side(arm.fk_positions(y), cover))
            if label == 'initial weights':
                tool = subprocess.run(['feedback_tool', 'nudge', 'around'], capture_output=True, text=True,
                                      timeout=180)
                assert tool.returncode == 0, tool.stdout + tool.stderr
                print(tool.stdout)
                assert "'bottle'" in tool.stdout   # the nudge is about the bottle, its weight slot O0
                wait_until(lambda: any(w.object_type == 'leaking_bottle' and w.iteration == 1 for w in graph.weights),
                           20.0, 'no updated weights for the leaking bottle')
                restart_with_a_file_of_another_layout(graph, arm)
        assert path_quality.passage_side(arm.fk_positions(paths[0]), cover) != 'around'   # a correction is needed
        assert path_quality.passage_side(arm.fk_positions(paths[1]), cover) == 'around'
        assert min(np.min(arm.body_clearance(q, cover)) for q in paths[1]) >= -1e-6
        assert not execute(graph, arm, np.array([paths[1][0], paths[1][0]]))   # at the start already
        touched = execute(graph, arm, paths[1])
        assert not touched, sorted({f'{e.robot_link}-{e.object_name}' for e in touched})
    finally:
        graph.call(ResetScene, '/ch3_sim/reset_scene', ResetScene.Request(scene='table_bowl'))


def test_perception_error_grows_the_obstacle_the_adapter_keeps_out_of(graph):
    """mpc_adapter's perception_std (issue 18: perception noise of about 1 cm): the arm is kept out of the
    perceived sphere grown by UNCERTAINTY_K x it, and /adapted_trajectory carries the grown sphere (what the
    coactive learner scores)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from manip_learning_ros.adaptation.mpc_adapter import UNCERTAINTY_K

    def set_std(value):
        reply = graph.call(SetParameters, '/ch3_mpc/set_parameters', SetParameters.Request(
            parameters=[Parameter('perception_std', value=value).to_parameter_msg()]))
        assert reply.results[0].successful, reply.results[0].reason

    start, goal = transfer_ends()
    reply = graph.call(ImitateMovement, '/ch3_promp/imitate', ImitateMovement.Request(
        skill_name='transfer', start_joints=start.tolist(), goal_joints=goal.tolist()), timeout=120.0)
    assert reply.success, reply.message
    _, _, mean, _ = cv.trajectory_with_variance_to_arrays(reply.imitation)
    arm = BaxterArm()
    path = arm.fk_positions(mean)
    bowl = path[len(path) // 2] + [0.0, 0.0, -0.02]
    grown = 0.08 + UNCERTAINTY_K * 0.01
    set_std(0.01)
    try:
        del graph.adapted[:]
        adapted = graph.call(AdaptMovement, '/ch3_mpc/adapt', AdaptMovement.Request(
            imitation=reply.imitation, context=TaskContext(obstacles=[ObstacleSphere(
                name='bowl', center=Point(x=bowl[0], y=bowl[1], z=bowl[2]), radius=0.08)])), timeout=240.0)
        assert adapted.success and adapted.constraints_satisfied, adapted.message
        wait_until(lambda: graph.adapted, 10.0, 'no /adapted_trajectory')
        used = graph.adapted[-1].context.obstacles
        assert len(used) == 1 and used[0].radius == pytest.approx(grown)
        _, _, y, _ = cv.joint_trajectory_to_arrays(adapted.adapted)
        clearance = min(np.min(arm.body_clearance(q, np.array([[*bowl, grown]]))) for q in y)
        print(f'perception_std 1 cm: every body sphere {clearance * 100:.1f} cm clear of the {grown * 100:.1f} cm '
              'grown sphere')
        assert clearance >= -1e-3
    finally:
        set_std(0.0)
