"""The validation layer (ros/validation.py), the bounded readers of input files, scene loading that keeps
the current scene, and the checks before the MPC loads compiled code."""
import json
import os
import stat

import numpy as np
import pytest
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from manip_learning_msgs.msg import (ContactEvent, ContactEvents, Demonstration, GripperCommand, HandTrackerFrame,
                                     JointCommand, ObstacleSphere, SubgoalPolicy, TaskContext, TrajectoryWithVariance)
from manip_learning_msgs.srv import GenerateMovement, LearnSubgoals, ReplaySession, SetObjectPose
from manip_learning_ros.demonstration import tracker_sessions
from manip_learning_ros.demonstration.synthetic_demonstrations import generate_session
from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.validation import check

LEFT = [f'left_{j}' for j in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2')]


def trajectory(points=2, names=LEFT):
    return cv.arrays_to_joint_trajectory(names, np.arange(1, points + 1, dtype=float), np.zeros((points, len(names))))


def rejects(msg, *words):
    with pytest.raises(ValueError) as info:
        check(msg)
    for word in words:
        assert word in str(info.value), str(info.value)
    return str(info.value)


def test_valid_messages_pass():
    check(TaskContext())
    check(JointState(name=LEFT, position=[0.0] * 7))
    check(TrajectoryWithVariance(trajectory=trajectory(3), variance=[0.1] * 21))
    check(GenerateMovement.Request(skill_name='chop', duration=15.0, start=Point(x=0.5, y=0.3, z=0.2)))
    check(HandTrackerFrame(palm=Point(x=float('nan'), y=0.0, z=1.0), confidence=0.0))  # a dropout
    check(SubgoalPolicy(subgoal_names=['g'], feature_names=['b'], weights=[0.1], subgoal_std=[0.05],
                        train_error=float('nan')))


def test_names_and_strings_have_a_maximum_length_and_a_pattern():
    assert 'at most 100' in rejects(ReplaySession.Request(path='a.csv', task='c' * 240), 'task')
    rejects(TaskContext(object_type='b' * 250), 'object_type')
    rejects(ReplaySession.Request(path='a.csv', task='../x'), 'must match')
    rejects(JointState(name=['left_s0\x01'], position=[0.0]), 'control')
    rejects(ReplaySession.Request(path='p' * 5000), 'at most 4096')
    rejects(Demonstration(name='d' * 300, times=[0.0], palm=[Point()], finger_gap=[0.0]), 'name')


def test_finite_values_sizes_and_matching_lengths():
    rejects(ContactEvents(events=[ContactEvent(position=Point(x=float('nan')))]), 'events[0].position.x', 'finite')
    rejects(JointState(name=LEFT, position=[0.0] * 6), '7 name but 6 position')
    rejects(JointState(name=['a'], position=[0.0], velocity=[float('inf')]), 'finite')
    rejects(TrajectoryWithVariance(trajectory=trajectory(1)), 'at least 2')
    rejects(TrajectoryWithVariance(trajectory=trajectory(2), variance=[0.1] * 13), 'variance')
    rejects(TaskContext(object_names=['a'], object_poses=[]), 'object_names')
    rejects(TaskContext(obstacles=[ObstacleSphere(radius=0.0)]), 'radius')
    rejects(TaskContext(start_joints=[0.0] * 100_001), 'at most 100000')
    rejects(Demonstration(times=[0.0, 1.0], palm=[Point()], finger_gap=[0.0, 0.0]), '2 times but 1 palm')
    rejects(ContactEvents(events=[ContactEvent()] * 1001), 'at most 1000')


def test_joints_time_spans_and_ranges():
    rejects(TrajectoryWithVariance(trajectory=trajectory(2, ['left_s0', 'elbow'])), 'unknown joints')
    long = trajectory(2)
    long.points[1].time_from_start.sec = 10 ** 6
    rejects(TrajectoryWithVariance(trajectory=long), 'spans')
    back = trajectory(3)
    back.points[2].time_from_start = back.points[0].time_from_start
    rejects(TrajectoryWithVariance(trajectory=back), 'increase')
    rejects(TrajectoryWithVariance(trajectory=_with_point(JointTrajectoryPoint(positions=[1e6] * 7))), 'above')
    rejects(GenerateMovement.Request(duration=1e9), 'duration')
    rejects(GenerateMovement.Request(duration=0.0), 'duration')
    rejects(LearnSubgoals.Request(grid_stride=0), 'grid_stride')
    rejects(LearnSubgoals.Request(grid_stride=2 ** 32 - 1), 'grid_stride')
    for std in ([-0.1], [], [1e9]):
        rejects(SubgoalPolicy(subgoal_names=['g'], feature_names=['b'], weights=[0.1], subgoal_std=std), 'subgoal_std')
    request = SetObjectPose.Request(name='microwave')
    request.pose.position = Point(x=100.0, y=-50.0, z=20.0)
    request.pose.orientation.w = 1.0
    rejects(request, 'workspace')
    rejects(JointCommand(mode=7), 'mode')
    rejects(GripperCommand(position=150.0), '[0, 100]')


def _with_point(point):
    msg = trajectory(2)
    point.time_from_start.sec = 5
    msg.points.append(point)
    return msg


# ------------------------------------------------------------------------------------------ input files

def test_session_files_that_are_not_sessions_are_rejected_with_the_reason(tmp_path):
    good = tmp_path / 'good.mcap'
    tracker_sessions.write_session(str(good), generate_session('chop')[0])
    files = {
        'random.mcap': os.urandom(4096),
        'truncated.mcap': good.read_bytes()[:len(good.read_bytes()) // 2],
        'nested.json': b'[' * 100_000 + b']' * 100_000,
        'frames_int.json': json.dumps({'format': tracker_sessions.JSON_FORMAT, 'frames': 5}).encode(),
        'palm_flat.json': json.dumps({'format': tracker_sessions.JSON_FORMAT, 'frames': {
            'stamp': [0.0, 0.1], 'palm': [1.0, 2.0, 3.0], 'thumb': [], 'index': []}}).encode(),
        'big_field.csv': b'stamp,demo\n' + b'"' + b'x' * 200_000 + b'"\n',
    }
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ValueError) as info:
            tracker_sessions.read_session(str(tmp_path / name))
        assert len(str(info.value)) > 20, (name, info.value)   # a reason, not just the exception's name
    fifo = tmp_path / 'fifo.csv'
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match='not a regular file'):
        tracker_sessions.read_session(str(fifo))   # returns at once: nothing writes to the FIFO
    huge = tmp_path / 'huge.csv'
    with open(huge, 'wb') as fh:
        fh.truncate(tracker_sessions.MAX_SESSION_BYTES + 1)
    with pytest.raises(ValueError, match='at most'):
        tracker_sessions.read_session(str(huge))


@pytest.fixture(scope='module')
def sim():
    sim = BaxterSimulation(scene='table_bowl')
    yield sim
    sim.close()


@pytest.mark.parametrize('text, reason', [
    ('name: [unclosed', 'not valid YAML'),
    ('%%% not yaml at all :::\n\t- x', 'not valid YAML'),
    ("!!python/object/apply:os.system ['true']", 'not valid YAML'),
    ('objects: 5', 'malformed scene'),
    ('- just\n- a list', 'must hold a mapping'),
    ('objects:\n  - name: box\n    model: NOT_A_URDF\n    position: [0.6, 0.0, 0.0]', 'not'),
])
def test_a_malformed_scene_is_rejected_and_the_current_scene_stays(sim, tmp_path, text, reason):
    (tmp_path / 'NOT_A_URDF').write_text('<html><body>no robot</body></html>')
    path = tmp_path / 'bad.yaml'
    path.write_text(text.replace('NOT_A_URDF', str(tmp_path / 'NOT_A_URDF')))
    before = sim.scene
    with pytest.raises(ValueError, match=reason):
        sim.load_scene(str(path))
    assert sim.scene is before and 'bowl' in sim.task_context()['objects']
    sim.step(10)


def test_the_mpc_loads_compiled_code_only_from_a_private_folder_with_the_recorded_hash(tmp_path):
    from manip_learning_ros.adaptation.mpc_adapter import MPCAdapter
    from manip_learning_ros.robot.kinematics import BaxterArm
    shared = tmp_path / 'shared'
    shared.mkdir()
    os.chmod(shared, 0o777)
    arm = BaxterArm('left')
    adapter = MPCAdapter(arm, horizon=3, n_obstacles=1, compiled=True, cache_dir=str(shared))
    assert 'writable by group or others' in adapter.compile_status and not list(shared.glob('*.so'))
    private = tmp_path / 'private'
    adapter = MPCAdapter(arm, horizon=3, n_obstacles=1, compiled=True, cache_dir=str(private))
    if not adapter.compile_status.startswith('compiled'):
        pytest.skip(adapter.compile_status)  # no C compiler here
    assert stat.S_IMODE(os.stat(private).st_mode) & 0o077 == 0
    library = next(private.glob('*.so'))
    assert MPCAdapter(arm, horizon=3, n_obstacles=1, compiled=True, cache_dir=str(private)).compile_status == \
        f'cached {library}'
    changed = private / 'changed.so'   # not the file it built (replaced, not rewritten: the old one is mapped)
    changed.write_bytes(library.read_bytes() + b'\0')
    os.replace(changed, library)
    assert MPCAdapter(arm, horizon=3, n_obstacles=1, compiled=True, cache_dir=str(private)).compile_status == \
        f'compiled {library}'
