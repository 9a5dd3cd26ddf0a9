"""Fuzz test of the running graph (issue 21's "done when"): bad values for every field of every message and
request the eight nodes accept (msg_defs/ and the standard messages they subscribe to), sent over DDS.

The bad values come from a deterministic generator per field type, applied to one field of a valid
message at a time: NaN and infinities for floats, a NaN element and one element too many for float
arrays, over-long and control-character strings, over-long names and too many names in string arrays,
one element too many in message arrays, nanosec >= 1e9 in times; then hand-written cases per message
for what the type alone cannot say (mismatched lengths, unknown joints, ranges, spans, workspace, the
crash inputs of the issue, malformed recording and scene files). Passes when no node died, every bad
input was rejected on /diagnostics with a reason (each node's running count of rejections per topic or
service equals what was sent there), none was an internal error, and every node still answers a valid
request afterwards.
"""
import os
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from manip_learning_msgs.msg import (AdaptedTrajectory, ContactEvent, ContactEvents, Demonstration, GripperCommand,
                                     GripperState, HandTrackerFrame, JointCommand, ObstacleSphere, RewardWeights,
                                     SkillModel, SubgoalPolicy, TaskContext, TrajectoryWithVariance)
from manip_learning_msgs.srv import (AdaptMovement, GenerateMovement, ImitateMovement, LearnSubgoals, PlanSequence,
                                     ReplaySession, ResetScene, SetObjectPose, SubmitFeedback)
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos
from manip_learning_ros.paths import share_path
from manip_learning_ros.robot.kinematics import LEFT_ARM_JOINTS
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros import validation as va
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, LATCHED, WEIGHTS_QOS
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration
NAN, INF = float('nan'), float('inf')
WINDOW, MESSAGE_TIMEOUT = 4, 30.0   # see send_all


# ------------------------------------------------------------------------------------------ valid messages

def trajectory(n=3):
    return cv.arrays_to_joint_trajectory(LEFT_ARM_JOINTS, 0.5 * np.arange(1, n + 1), np.full((n, 7), 0.1))


def task_context():
    return TaskContext(obstacles=[ObstacleSphere(name='bowl', center=Point(x=0.6, y=0.2, z=0.0), radius=0.08)],
                       table_surface=Point(z=-0.1), start_joints=[0.1] * 7, goal_joints=[0.2] * 7,
                       object_type='bottle', object_names=['bowl'],
                       object_poses=[cv.arrays_to_pose([0.6, 0.2, -0.1], [0.0, 0.0, 0.0, 1.0])],
                       object_joint_names=['microwave/door_hinge'], object_joint_positions=[0.1])


def with_variance(n=3):
    return TrajectoryWithVariance(skill_name='transfer', trajectory=trajectory(n), variance=[0.01] * (7 * n))


def weights():
    return RewardWeights(object_type='bottle', imitation=[1.0] * 7, control=0.1, response=[1.0] * 3)


EXEMPLARS = {
    JointCommand: lambda: JointCommand(mode=JointCommand.POSITION_MODE, names=list(LEFT_ARM_JOINTS), command=[0.1] * 7),
    GripperCommand: lambda: GripperCommand(position=50.0, force=10.0),
    HandTrackerFrame: lambda: HandTrackerFrame(palm=Point(x=0.1, y=0.2, z=1.5), thumb_tip=Point(x=0.1, y=0.25, z=1.5),
                                               index_tip=Point(x=0.15, y=0.2, z=1.5), confidence=0.9),
    Demonstration: lambda: Demonstration(name='fuzz_demo', task='fuzz', source='fuzz.csv', times=[0.0, 0.1, 0.2],
                                         palm=[Point(x=0.6, y=0.2, z=0.1)] * 3, thumb_tip=[Point(x=0.6, y=0.2)] * 3,
                                         index_tip=[Point(x=0.6, y=0.25)] * 3, finger_gap=[0.05] * 3),
    JointState: lambda: JointState(name=list(LEFT_ARM_JOINTS), position=[0.1] * 7, velocity=[0.0] * 7,
                                   effort=[0.0] * 7),
    TrajectoryWithVariance: with_variance,
    TaskContext: task_context,
    RewardWeights: weights,
    AdaptedTrajectory: lambda: AdaptedTrajectory(imitation=with_variance(), adapted=trajectory(),
                                                 context=task_context(), weights=weights(), min_clearance=[0.05] * 3),
    SubgoalPolicy: lambda: SubgoalPolicy(task='microwave', subgoal_names=['g1', 'g2'], feature_names=['bias'],
                                         weights=[0.1, 0.2], subgoal_std=[0.05, 0.05]),
    Clock: lambda: Clock(clock=cv.sec_to_time(12.5)),
    ContactEvents: lambda: ContactEvents(events=[ContactEvent(
        stamp=cv.sec_to_time(1.0), robot_link='left_hand', object_name='bowl', object_link='base',
        position=Point(x=0.6, y=0.2, z=0.0), normal_force=2.0)]),
    GripperState: lambda: GripperState(position=50.0, gripped_object='bowl'),
    ResetScene.Request: lambda: ResetScene.Request(scene='microwave'),
    SetObjectPose.Request: lambda: SetObjectPose.Request(name='microwave', pose=cv.arrays_to_pose(
        [0.8, 0.2, -0.1], [0.0, 0.0, 0.0, 1.0])),
    ReplaySession.Request: lambda: ReplaySession.Request(path='/nonexistent/fuzz.csv', task='fuzz'),
    GenerateMovement.Request: lambda: GenerateMovement.Request(
        skill_name='no_such_skill', start=Point(x=0.55, y=0.4, z=0.25), grasp=Point(x=0.7, y=0.3),
        release=Point(x=0.7, y=0.25), duration=15.0),
    ImitateMovement.Request: lambda: ImitateMovement.Request(skill_name='transfer', start_joints=[0.1] * 7,
                                                             goal_joints=[0.2] * 7),
    AdaptMovement.Request: lambda: AdaptMovement.Request(imitation=with_variance(), context=task_context()),
    SubmitFeedback.Request: lambda: SubmitFeedback.Request(feedback=trajectory(), context=task_context()),
    LearnSubgoals.Request: lambda: LearnSubgoals.Request(task='microwave', grid_stride=4),
    PlanSequence.Request: lambda: PlanSequence.Request(task='microwave', context=task_context()),
}


# ------------------------------------------------------------------------------------------ bad values

def _element_type(ftype):
    if ftype.startswith('sequence<'):
        return ftype[len('sequence<'):-1].split(',')[0].strip(), True
    return ftype, False


def _message_class(base):
    package, name = base.split('/')
    module = __import__(f'{package}.msg', fromlist=[name])
    return getattr(module, name)


def field_mutations(msg, path=(), nan_ok=False):
    """(path, bad value) for every leaf field of msg (into the first element of message arrays)."""
    kind = type(msg).__name__
    nan_ok = nan_ok or kind in va.NAN_POINTS
    for field, ftype in msg.get_fields_and_field_types().items():
        base, is_seq = _element_type(ftype)
        here, value = path + (field,), getattr(msg, field)
        may_be_nan = nan_ok or (kind, field) in va.NAN_FIELDS
        if base in ('double', 'float'):
            if is_seq:
                if not may_be_nan:
                    yield here, [NAN] + list(value)[1:]
                yield here, [0.0] * (va.MAX_ITEMS + 1)
            else:
                yield here, INF
                if not may_be_nan:
                    yield here, NAN
        elif base.startswith('string'):
            if is_seq:
                yield here, ['n' * (va.MAX_NAME + 1)] + list(value)[1:]
                yield here, [''] * (va.MAX_NAMES + 1)
            else:
                yield here, 'x' * (va.MAX_PATH + 1)
                yield here, 'bell\x07'
        elif field == 'nanosec':
            yield here, 2_000_000_000
        elif '/' in base:
            if is_seq:
                yield here, [_message_class(base)() for _ in range(va.MAX_RECORDS + 1)]
                if len(value):
                    yield from field_mutations(value[0], here + (0,), nan_ok)
            else:
                yield from field_mutations(value, here, nan_ok)


def mutated(msg_type, path, value):
    msg = EXEMPLARS[msg_type]()
    target = msg
    for step in path[:-1]:
        target = target[step] if isinstance(step, int) else getattr(target, step)
    setattr(target, path[-1], value)
    return msg


def semantic_cases(tmp):
    """Bad inputs the field types cannot express, keyed by input name: (what, message or request)."""
    def make(msg_type, **fields):
        msg = EXEMPLARS[msg_type]()
        for name, value in fields.items():
            target = msg
            *parents, last = name.split('__')
            for parent in parents:
                target = getattr(target, parent)
            setattr(target, last, value)
        return msg

    one_point = with_variance(1)
    unknown = trajectory()
    unknown.joint_names[0] = 'left_elbow'
    repeated = trajectory()
    repeated.joint_names[1] = repeated.joint_names[0]
    backwards = trajectory()
    backwards.points[2].time_from_start = backwards.points[0].time_from_start
    forever = trajectory()
    forever.points[-1].time_from_start.sec = 10 ** 6
    far = cv.arrays_to_pose([100.0, -50.0, 20.0], [0.0, 0.0, 0.0, 1.0])
    zero_q = cv.arrays_to_pose([0.8, 0.2, -0.1], [0.0, 0.0, 0.0, 1.0])
    zero_q.orientation.w = 0.0
    files = session_files(tmp)
    scenes = scene_files(tmp)
    return {
        'joint_command_left': [
            ('unknown mode', make(JointCommand, mode=9)), ('names/command', make(JointCommand, command=[0.1] * 6)),
            ('unknown joint', make(JointCommand, names=['left_x'] + list(LEFT_ARM_JOINTS[1:]))),
            ('right joints on the left', make(JointCommand, names=[n.replace('left', 'right')
                                                                   for n in LEFT_ARM_JOINTS])),
            ('beyond the limit', make(JointCommand, command=[50.0] * 7))],
        'gripper_left': [('position -1', make(GripperCommand, position=-1.0)),
                         ('position 101', make(GripperCommand, position=101.0)),
                         ('force -1', make(GripperCommand, force=-1.0))],
        'reset_scene': [(f'scene {name}', ResetScene.Request(scene=path)) for name, path in scenes.items()],
        'set_object_pose': [('(100, -50, 20) m', make(SetObjectPose.Request, pose=far)),
                            ('zero quaternion', make(SetObjectPose.Request, pose=zero_q)),
                            ('unknown object', make(SetObjectPose.Request, name='nothing'))],
        'frames': [('confidence 2', make(HandTrackerFrame, confidence=2.0)),
                   ('palm 1 km away', make(HandTrackerFrame, palm=Point(x=1000.0)))],
        'replay_session': [(f'file {name}', ReplaySession.Request(path=path, task='fuzz'))
                           for name, path in files.items()] + [
            ('240-character task', ReplaySession.Request(path=files['random.mcap'], task='t' * 240))],
        'demonstrations': [
            ('240-character task', make(Demonstration, task='t' * 240)),
            ('palm shorter than times', make(Demonstration, palm=[Point(x=0.6)] * 2)),
            ('gap longer than times', make(Demonstration, finger_gap=[0.05] * 4)),
            ('times spanning 1e6 s', make(Demonstration, times=[0.0, 1.0, 1e6])),
            ('no samples, no trajectory', Demonstration(name='empty', task='fuzz')),
            ('task with a slash', make(Demonstration, task='../skills'))],
        'joint_states': [('names/positions', make(JointState, position=[0.1] * 6)),
                         ('duplicate names', make(JointState, name=['left_s0'] * 7)),
                         ('velocities of 3 joints', make(JointState, velocity=[0.0] * 3))],
        'generate': [('duration 1e9 s', make(GenerateMovement.Request, duration=1e9)),
                     ('duration 0', make(GenerateMovement.Request, duration=0.0)),
                     ('duration -1', make(GenerateMovement.Request, duration=-1.0)),
                     ('start 100 m away', make(GenerateMovement.Request, start=Point(x=100.0)))],
        'imitate': [('6 start joints', make(ImitateMovement.Request, start_joints=[0.1] * 6)),
                    ('outside the limits', make(ImitateMovement.Request, goal_joints=[3.0] * 7)),
                    ('another skill', make(ImitateMovement.Request, skill_name='pour'))],
        'imitation': [('one point', one_point), ('unknown joint', TrajectoryWithVariance(trajectory=unknown)),
                      ('repeated joint', TrajectoryWithVariance(trajectory=repeated)),
                      ('time going back', TrajectoryWithVariance(trajectory=backwards)),
                      ('1e6 s long', TrajectoryWithVariance(trajectory=forever)),
                      ('variance of 5 values', make(TrajectoryWithVariance, variance=[0.1] * 5)),
                      ('negative variance', make(TrajectoryWithVariance, variance=[-0.1] * 21))],
        'task_context': [('250-character object type', make(TaskContext, object_type='o' * 250)),
                         ('names/poses', make(TaskContext, object_names=['bowl', 'cup'])),
                         ('joint names/positions', make(TaskContext, object_joint_positions=[0.1, 0.2])),
                         ('radius 0', make(TaskContext, obstacles=[ObstacleSphere(name='b', radius=0.0)])),
                         ('radius 5 m', make(TaskContext, obstacles=[ObstacleSphere(name='b', radius=5.0)])),
                         ('obstacle 100 m away', make(TaskContext, obstacles=[ObstacleSphere(
                             name='b', center=Point(x=100.0, y=-50.0, z=20.0), radius=0.1)])),
                         ('40 obstacles', make(TaskContext, obstacles=[ObstacleSphere(name='b', radius=0.1)] * 40))],
        'reward_weights': [('6 imitation weights', make(RewardWeights, imitation=[1.0] * 6)),
                           ('negative weights', make(RewardWeights, imitation=[-1.0] * 7)),
                           ('250-character object type', make(RewardWeights, object_type='o' * 250))],
        'adapt': [('one-point imitation', AdaptMovement.Request(imitation=one_point)),
                  ('250-character object type', make(AdaptMovement.Request, context__object_type='o' * 250)),
                  ('imitation of other joints', AdaptMovement.Request(imitation=TrajectoryWithVariance(
                      trajectory=cv.arrays_to_joint_trajectory(LEFT_ARM_JOINTS[:6], [0.5, 1.0], np.zeros((2, 6))))))],
        'adapted': [('250-character object type', make(AdaptedTrajectory, context__object_type='o' * 250)),
                    ('one-point imitation', make(AdaptedTrajectory, imitation=one_point))],
        'submit': [('6 joints', SubmitFeedback.Request(feedback=cv.arrays_to_joint_trajectory(
            LEFT_ARM_JOINTS[:6], [0.5, 1.0], np.zeros((2, 6))), context=task_context())),
            ('250-character object type', make(SubmitFeedback.Request, context__object_type='o' * 250)),
            ('no feedback', SubmitFeedback.Request())],
        'learn': [('grid stride 0', make(LearnSubgoals.Request, grid_stride=0)),
                  ('grid stride 2^32-1', make(LearnSubgoals.Request, grid_stride=2 ** 32 - 1)),
                  ('grid stride 5: one state', make(LearnSubgoals.Request, grid_stride=5)),
                  ('another task', make(LearnSubgoals.Request, task='dishwasher'))],
        'policy': [('negative std', make(SubgoalPolicy, subgoal_std=[-0.1, 0.05])),
                   ('empty std', make(SubgoalPolicy, subgoal_std=[])),
                   ('std 1e9', make(SubgoalPolicy, subgoal_std=[1e9, 0.05])),
                   ('weights/features', make(SubgoalPolicy, weights=[0.1]))],
        'contacts': [('negative force', ContactEvents(events=[ContactEvent(normal_force=-1.0)])),
                     ('contact 100 m away', ContactEvents(events=[ContactEvent(position=Point(x=100.0))]))],
        'gripper_state': [('position 1000 %', make(GripperState, position=1000.0))],
        'plan': [('another task', make(PlanSequence.Request, task='dishwasher'))],
    }


def session_files(tmp):
    """Recordings that are not recordings: the replay_session crash inputs of issue 21."""
    from manip_learning_ros.demonstration import tracker_sessions as ts
    good = open(share_path('data', 'demonstrations', 'chop_train.mcap'), 'rb').read()
    contents = {
        'random.mcap': np.random.default_rng(0).bytes(8192), 'truncated.mcap': good[:len(good) // 2],
        'nested.json': b'[' * 200_000 + b']' * 200_000,
        'frames_int.json': ('{"format": "%s", "frames": 5}' % ts.JSON_FORMAT).encode(),
        'palm_flat.json': ('{"format": "%s", "frames": {"stamp": [0, 0.1], "palm": [1, 2, 3], "thumb": [], '
                           '"index": []}}' % ts.JSON_FORMAT).encode(),
        'big_field.csv': b'stamp,demo\n"' + b'x' * 200_000 + b'"\n', 'empty.csv': b'',
    }
    paths = {}
    for name, data in contents.items():
        paths[name] = str(tmp / name)
        with open(paths[name], 'wb') as fh:
            fh.write(data)
    paths['fifo.csv'] = str(tmp / 'fifo.csv')
    os.mkfifo(paths['fifo.csv'])
    paths['directory.csv'] = str(tmp / 'directory.csv')
    os.mkdir(paths['directory.csv'])
    paths['missing.csv'] = str(tmp / 'missing.csv')
    return paths


def scene_files(tmp):
    """Scene files that are not scenes: the reset_scene crash inputs of issue 21."""
    html = tmp / 'page.urdf'
    html.write_text('<html><body>not a robot</body></html>')
    contents = {'binary.yaml': '\x00\x01\x02 not yaml', 'syntax.yaml': 'name: [unclosed',
                'python_tag.yaml': "!!python/object/apply:os.system ['true']", 'objects_5.yaml': 'objects: 5',
                'not_urdf.yaml': f'objects:\n  - {{name: box, model: {html}, position: [0.6, 0.0, 0.0]}}',
                'list.yaml': '- a\n- b'}
    paths = {}
    for name, text in contents.items():
        (tmp / name).write_text(text)
        paths[name] = str(tmp / name)
    paths['fifo'] = str(tmp / 'scene_fifo.yaml')
    os.mkfifo(paths['fifo'])
    paths['unknown name'] = 'no_such_scene'
    return paths


# ------------------------------------------------------------------------------------------ the graph

PREFIX = 'fuzz_'  # node names fuzz_baxter_sim, ...: no other graph on the machine answers their services
NODES = {   # node -> (executable, parameters)
    # joint states at 2 Hz (not 100): a bad one sent among them must not drop out of a subscriber's queue
    'baxter_sim': ('baxter_sim', {'scene': 'microwave', 'real_time_factor': 1.0, 'publish_rate': 2.0}),
    'hand_tracker_ingest': ('hand_tracker_ingest', {}),
    'segmenter_dmp_learner': ('segmenter_dmp_learner', {}),
    'promp_imitator': ('promp_imitator', {}),
    'mpc_adapter': ('mpc_adapter', {'compiled': False}),
    'coactive_feedback': ('coactive_feedback', {}),
    'subgoal_learner': ('subgoal_learner', {}),
    'sequential_planner': ('sequential_planner', {}),
}
LEARNER_PLANNER = ['segmenter_dmp_learner', 'sequential_planner']
INPUTS = {   # name -> (topic or service, type, QoS of the subscribers (None: a service), receiving nodes)
    'joint_command_left': ('/robot/limb/left/joint_command', JointCommand, 10, ['baxter_sim']),
    'gripper_left': ('/robot/end_effector/left_gripper/command', GripperCommand, 10, ['baxter_sim']),
    'reset_scene': ('/fuzz_baxter_sim/reset_scene', ResetScene, None, ['baxter_sim']),
    'set_object_pose': ('/fuzz_baxter_sim/set_object_pose', SetObjectPose, None, ['baxter_sim']),
    'frames': ('/hand_tracker/frames', HandTrackerFrame, 1000, ['hand_tracker_ingest']),
    'replay_session': ('/fuzz_hand_tracker_ingest/replay_session', ReplaySession, None, ['hand_tracker_ingest']),
    'demonstrations': ('/demonstrations', Demonstration, DEMONSTRATIONS_QOS,
                       ['segmenter_dmp_learner', 'promp_imitator']),
    'joint_states': ('/robot/joint_states', JointState, 10, LEARNER_PLANNER),
    'generate': ('/fuzz_segmenter_dmp_learner/generate', GenerateMovement, None, ['segmenter_dmp_learner']),
    'imitate': ('/fuzz_promp_imitator/imitate', ImitateMovement, None, ['promp_imitator']),
    'imitation': ('/imitation', TrajectoryWithVariance, LATCHED, ['mpc_adapter']),
    'task_context': ('/perception/task_context', TaskContext, 10, ['mpc_adapter', 'sequential_planner']),
    'reward_weights': ('/reward_weights', RewardWeights, WEIGHTS_QOS, ['mpc_adapter']),
    'adapt': ('/fuzz_mpc_adapter/adapt', AdaptMovement, None, ['mpc_adapter']),
    'adapted': ('/adapted_trajectory', AdaptedTrajectory, LATCHED, ['coactive_feedback']),
    'submit': ('/fuzz_coactive_feedback/submit', SubmitFeedback, None, ['coactive_feedback']),
    'learn': ('/fuzz_subgoal_learner/learn', LearnSubgoals, None, ['subgoal_learner']),
    'policy': ('/subgoal_policy', SubgoalPolicy, LATCHED, ['sequential_planner']),
    'clock': ('/clock', Clock, 10, ['sequential_planner']),
    'contacts': ('/robot/contacts', ContactEvents, 100, ['sequential_planner']),
    'gripper_state': ('/robot/end_effector/left_gripper/state', GripperState, 10, ['sequential_planner']),
    'plan': ('/fuzz_sequential_planner/plan', PlanSequence, None, ['sequential_planner']),
}


def bad_inputs(tmp):
    """{input name: [(what, message or request)]}: the field mutations of its type, then the cases."""
    cases = semantic_cases(tmp)
    out = {}
    for name, (_, msg_type, qos, _) in INPUTS.items():
        base = msg_type if qos is not None else msg_type.Request
        out[name] = [('.'.join(map(str, path)), mutated(base, path, value),
                      isinstance(value, list) and len(value) > 1000)
                     for path, value in field_mutations(EXEMPLARS[base]())] + [
            (what, msg, False) for what, msg in cases.get(name, [])]
    return out


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    home = tmp_path_factory.mktemp('fuzz')
    previous = os.environ.get('MANIP_LEARNING_HOME')
    os.environ['MANIP_LEARNING_HOME'] = str(home / 'home')
    nodes = {name: NodeProcess(exe, PREFIX + name, params) for name, (exe, params) in NODES.items()}
    client = Client('fuzz_client')
    client.nodes, client.tmp = nodes, home
    client.counts, client.reports = {}, {}
    client.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: count(client, m), 1000)
    client.skills = client.collect(SkillModel, '/skills', LATCHED)
    try:
        yield client
    finally:
        client.close()
        stop_all(nodes)
        if previous is None:
            os.environ.pop('MANIP_LEARNING_HOME')
        else:
            os.environ['MANIP_LEARNING_HOME'] = previous


def count(graph, array):
    """Keep each node's running count of rejections per source and the reports' messages."""
    for status in array.status:
        values = {kv.key: kv.value for kv in status.values}
        if 'rejected' in values:
            key = (status.name, values['source'])
            graph.counts[key] = max(graph.counts.get(key, 0), int(values['rejected']))
            graph.reports.setdefault(key, []).append(status.message)


def send_all(graph, inputs):
    """Publish every bad message and call every bad request; returns the replies [(service, what, reply)].
    Topics and services run side by side. On a topic the next message goes out once every receiving node
    reported the previous one as rejected (their queues keep 1 to 10 messages, so a burst would lose some
    before they are seen); a service has up to WINDOW requests in flight (its request queue keeps 10)."""
    topics, services = {}, {}
    for name, (topic, msg_type, qos, receivers) in INPUTS.items():
        queue = list(inputs[name])
        if qos is None:
            client = graph.node.create_client(msg_type, topic)
            assert client.wait_for_service(timeout_sec=120.0), topic
            services[name] = (client, queue, [])
        else:
            profile = qos if isinstance(qos, QoSProfile) else QoSProfile(depth=qos)
            pub = graph.node.create_publisher(msg_type, topic, QoSProfile(
                depth=len(queue), durability=profile.durability, reliability=profile.reliability))
            wait_until(lambda: pub.get_subscription_count() >= len(receivers), 120.0, f'no subscribers on {topic}')
            topics[name] = {'pub': pub, 'queue': queue, 'sent': 0, 'since': 0.0, 'what': ''}
    time.sleep(2.0)   # discovery of the services' response readers settles after wait_for_service
    replies, deadline = [], time.monotonic() + 300.0
    while any(t['queue'] or not delivered(graph, name, t) for name, t in topics.items()) or \
            any(s[1] or s[2] for s in services.values()):
        assert time.monotonic() < deadline, 'the graph did not take the bad inputs in 300 s'
        for name, t in topics.items():
            if not delivered(graph, name, t):
                assert time.monotonic() - t['since'] < MESSAGE_TIMEOUT, \
                    f"{INPUTS[name][0]}: {t['what']} not reported as rejected by {INPUTS[name][3]}"
            elif t['queue']:
                t['what'], msg, _ = t['queue'].pop(0)
                t['sent'], t['since'] = t['sent'] + 1, time.monotonic()
                t['pub'].publish(msg)
        for name, (client, queue, flying) in services.items():
            for item in [f for f in flying if f[0].done()]:
                flying.remove(item)
                replies.append((INPUTS[name][0], item[1], item[0].result()))
            for _, what, since in flying:
                assert time.monotonic() - since < MESSAGE_TIMEOUT, f'{INPUTS[name][0]}: no reply to {what}'
            while queue and len(flying) < WINDOW:
                what, request, _ = queue.pop(0)
                flying.append((client.call_async(request), what, time.monotonic()))
        time.sleep(0.005)
    return replies


def delivered(graph, name, state):
    topic, _, _, receivers = INPUTS[name]
    return all(graph.counts.get((PREFIX + node, topic), 0) >= state['sent'] for node in receivers)


def test_bad_values_in_every_field_are_rejected_and_no_node_dies(graph):
    inputs = bad_inputs(graph.tmp)
    replies = send_all(graph, inputs)
    expected = {(PREFIX + node, topic): len(inputs[name]) for name, (topic, _, _, receivers) in INPUTS.items()
                for node in receivers}
    total = sum(len(v) for v in inputs.values())
    print(f'{total} bad inputs on {len(INPUTS)} topics and services of {len(NODES)} nodes, '
          f'{sum(expected.values())} deliveries')

    accepted = [(topic, what, reply.message) for topic, what, reply in replies if reply.success]
    assert not accepted, f'bad requests answered with success: {accepted[:5]}'
    assert all(reply.message for _, _, reply in replies), 'a rejection without a reason'

    try:
        wait_until(lambda: all(graph.counts.get(key, 0) == n for key, n in expected.items()), 30.0)
    except TimeoutError:
        wrong = {key: (graph.counts.get(key, 0), n) for key, n in expected.items() if graph.counts.get(key, 0) != n}
        raise AssertionError(f'rejections counted on /diagnostics vs sent: {wrong}') from None
    messages = [m for key in expected for m in graph.reports[key]]
    assert not [m for m in messages if 'internal error' in m], [m for m in messages if 'internal error' in m][:5]
    assert all(m.split('rejected: ', 1)[1] for m in messages)
    dead = [name for name, node in graph.nodes.items() if not node.alive()]
    assert not dead, {name: graph.nodes[name].output()[-2000:] for name in dead}

    still_answering(graph)


def still_answering(graph):
    """A valid request to every node's service after the fuzzing."""
    moved = graph.call(SetObjectPose, '/fuzz_baxter_sim/set_object_pose', SetObjectPose.Request(
        name='microwave', pose=cv.arrays_to_pose([0.8, 0.2, -0.1], [0.0, 0.0, 0.0, 1.0])))
    assert moved.success, moved.message
    reset = graph.call(ResetScene, '/fuzz_baxter_sim/reset_scene', ResetScene.Request())
    assert reset.success and 'microwave' in reset.message, reset.message

    demo = load_demos(share_path('data', 'transfer_demos', 'held_out.json'))[0]
    imitated = graph.call(ImitateMovement, '/fuzz_promp_imitator/imitate', ImitateMovement.Request(
        skill_name='transfer', start_joints=demo['positions'][0].tolist(), goal_joints=demo['positions'][-1].tolist()))
    assert imitated.success, imitated.message
    _, times, mean, variance = cv.trajectory_with_variance_to_arrays(imitated.imitation)
    keep = np.linspace(0, len(times) - 1, 12).astype(int)
    short = cv.arrays_to_trajectory_with_variance(LEFT_ARM_JOINTS, times[keep], mean[keep], variance[keep])
    adapted = graph.call(AdaptMovement, '/fuzz_mpc_adapter/adapt', AdaptMovement.Request(
        imitation=short, context=TaskContext(object_type='fuzz', obstacles=[ObstacleSphere(   # away from the path
            name='far', center=Point(x=-1.0, y=-1.0, z=1.5), radius=0.05)])), timeout=120.0)
    assert adapted.success, adapted.message
    _, _, y, _ = cv.joint_trajectory_to_arrays(adapted.adapted)
    wait_until(lambda: _feedback_ready(graph, y), 10.0, 'coactive_feedback did not take the adapted trajectory')

    replayed = graph.call(ReplaySession, '/fuzz_hand_tracker_ingest/replay_session', ReplaySession.Request(
        path=share_path('data', 'demonstrations', 'chop_test.csv'), task='fuzzcheck'))
    assert replayed.success, replayed.message
    wait_until(lambda: any(s.name == 'fuzzcheck' for s in graph.skills), 120.0, 'the learner learned nothing')
    generated = graph.call(GenerateMovement, '/fuzz_segmenter_dmp_learner/generate', generate_request(
        next(s for s in graph.skills if s.name == 'fuzzcheck')), timeout=120.0)
    assert generated.success or 'not executable' in generated.message, generated.message

    learn = graph.call(LearnSubgoals, '/fuzz_subgoal_learner/learn',
                       LearnSubgoals.Request(task='dishwasher', grid_stride=4))
    assert not learn.success and 'dishwasher' in learn.message   # answered (a valid run would take minutes)
    plan = graph.call(PlanSequence, '/fuzz_sequential_planner/plan', PlanSequence.Request(task='microwave'),
                      timeout=120.0)
    assert plan.success, plan.message


def _feedback_ready(graph, y):
    """coactive_feedback answers a valid correction of the adapted trajectory (it got it on the topic)."""
    reply = graph.call(SubmitFeedback, '/fuzz_coactive_feedback/submit', SubmitFeedback.Request(
        feedback=cv.arrays_to_joint_trajectory(LEFT_ARM_JOINTS, 0.5 * np.arange(1, len(y) + 1), y + 0.05),
        context=TaskContext(object_type='fuzz')))
    return reply.success


def generate_request(skill):
    """The skill's own demonstration situation: start of the reach, first and last key points."""
    start = skill.segments[0].start
    return GenerateMovement.Request(
        skill_name=skill.name, start=Point(x=start[0], y=start[1], z=start[2]), grasp=skill.key_points[0],
        release=skill.key_points[-1], duration=float(sum(s.duration for s in skill.segments)))


def test_the_generator_covers_every_field_type():
    """Every message and request type the nodes accept has an exemplar that passes validation, and every one
    of its generated bad variants fails it."""
    for msg_type, make in EXEMPLARS.items():
        va.check(make())
        for path, value in field_mutations(make()):
            with pytest.raises(ValueError):
                va.check(mutated(msg_type, path, value))
