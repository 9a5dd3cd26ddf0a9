"""Tests of the pybullet Baxter stand-in: commands, timeout, trajectories, limits, gripper, contacts, microwave."""
import numpy as np
import pytest

from manip_learning_ros.robot import joint_interface as ji
from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.robot.joint_interface import TrajectoryRejected
from manip_learning_ros.robot.kinematics import BaxterArm

R_DOWN = np.diag([-1.0, 1.0, -1.0])  # left_gripper z axis pointing down, fingers closing along y
R_FORWARD = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # z along +x, fingers close along y


@pytest.fixture(scope='module')
def sim():
    s = BaxterSimulation('empty', seed=3)
    yield s
    s.close()


@pytest.fixture(scope='module')
def arm():
    return BaxterArm('left')


def _ik_path(arm, points, rotations, q0):
    qs, q = [], q0
    for p, rot in zip(points, rotations):
        res = arm.ik(p, rot, q0=q)
        assert res.success, res.reason
        q = res.q
        qs.append(q)
    return np.array(qs)


def _move(sim, arm, points, rotation, duration):
    rotations = rotation if isinstance(rotation, list) else [rotation] * len(points)
    qs = _ik_path(arm, points, rotations, sim.joint_positions('left'))
    times = np.linspace(duration / len(qs), duration, len(qs))
    return sim.execute_trajectory('left', sim.joint_names['left'], times, qs)


def test_gripper_frame_agrees_with_pinocchio(sim, arm):
    sim.reset()
    for q in (sim.joint_positions('left'), np.array([0.3, -0.2, 0.4, 1.0, -0.5, 0.8, 0.2])):
        sim.reset(arm_positions={'left': q})
        p, _ = sim.endpoint_state("left")
        p_ref, _ = arm.fk(q)
        assert np.linalg.norm(p - p_ref) < 1e-5


def test_simulation_urdf_drops_only_placeholder_frames():
    import xml.etree.ElementTree as ET
    from manip_learning_ros.paths import baxter_simulation_urdf_path, baxter_urdf_path
    full, sim_urdf = (ET.parse(p).getroot() for p in (baxter_urdf_path(), baxter_simulation_urdf_path()))
    links = {link.get('name'): link for link in full.findall('link')}
    kept = {link.get('name') for link in sim_urdf.findall('link')}
    dropped = set(links) - kept
    assert {'left_gripper', 'right_gripper', 'left_hand_link', 'l_gripper_l_finger_tip'} <= kept
    assert {'left_hand_camera_link', 'head_camera_link', 'left_arm_itb'} <= dropped and len(dropped) == 15
    assert all(links[n].find('collision') is None and float(links[n].find('inertial/mass').get('value')) <= 1e-4
               for n in dropped)
    movable = [j.get('name') for j in sim_urdf.findall('joint') if j.get('type') != 'fixed']
    assert movable == [j.get('name') for j in full.findall('joint') if j.get('type') != 'fixed']
    assert 'package://' not in ET.tostring(sim_urdf, encoding='unicode')
    bare = ET.parse(baxter_simulation_urdf_path(visuals=False)).getroot()  # what the simulator loads without GUI
    assert not bare.findall('link/visual') and sim_urdf.findall('link/visual')
    assert [ET.tostring(c) for c in bare.iter('collision')] == [ET.tostring(c) for c in sim_urdf.iter('collision')]


def test_joint_state_lists_both_limbs(sim):
    sim.reset()
    js = sim.joint_state()
    for limb in ji.LIMBS:
        for name in ji.ARM_JOINTS[limb] + list(ji.GRIPPER_JOINTS[limb]):
            assert name in js['name']
    assert js['position'].shape == js['velocity'].shape == js['effort'].shape == (len(js['name']),)


@pytest.mark.parametrize('mode', [ji.POSITION_MODE, ji.RAW_POSITION_MODE])
def test_position_command_reaches_target(sim, mode):
    sim.reset()
    target = sim.joint_positions('left') + np.array([0.3, 0.2, -0.3, 0.3, 0.4, -0.3, 0.5])
    for _ in range(40):  # 4 s, re-sent every 0.1 s like a 10 Hz publisher
        sim.set_joint_command('left', mode, sim.joint_names['left'], target)
        sim.run(0.1)
    assert np.max(np.abs(sim.joint_positions('left') - target)) < 0.01
    right = sim.joint_positions('right')
    assert np.allclose(right, sim._home['right'], atol=1e-3)  # the other limb held


def test_position_mode_speed_ratio_is_slower_than_raw(sim):
    moved = {}
    for mode in (ji.POSITION_MODE, ji.RAW_POSITION_MODE):
        sim.reset()
        q0 = sim.joint_positions('left')
        target = q0 + np.array([0.6, 0, 0, 0, 0, 0, 0])
        for _ in range(2):
            sim.set_joint_command('left', mode, sim.joint_names['left'], target)
            sim.run(0.1)
        moved[mode] = sim.joint_positions('left')[0] - q0[0]
    assert 0 < moved[ji.POSITION_MODE] < 0.5 * moved[ji.RAW_POSITION_MODE]
    assert moved[ji.RAW_POSITION_MODE] <= 1.5 * 0.2 + 0.01  # never faster than the URDF velocity limit


def test_command_timeout_holds_position(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    sim.set_joint_command('left', ji.VELOCITY_MODE, ['left_s0'], [0.5])
    sim.run(1.0)
    q1 = sim.joint_positions('left')
    moved = q1[0] - q0[0]
    assert 0.5 * 0.15 < moved < 0.5 * 0.3  # moved for about the 0.2 s timeout, then stopped
    sim.run(1.0)
    assert abs(sim.joint_positions('left')[0] - q1[0]) < 2e-3
    assert abs(sim.joint_state()['velocity'][0]) < 1e-2


def test_velocity_mode_stops_at_joint_limit(sim):
    sim.reset()
    for _ in range(40):
        sim.set_joint_command('left', ji.VELOCITY_MODE, ['left_w2'], [4.0])
        sim.run(0.1)
    assert sim.joint_positions('left')[6] <= sim.upper['left'][6] + 1e-3
    assert sim.joint_positions('left')[6] > sim.upper['left'][6] - 0.02


def test_torque_mode_with_gravity_compensation(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    for _ in range(5):
        sim.set_joint_command('left', ji.TORQUE_MODE, sim.joint_names['left'], np.zeros(7))
        sim.run(0.1)
    # zero torque + gravity compensation about the true joint axes: the arm stays put (it drifted 0.09 rad in
    # 0.5 s when the torques were applied about pybullet's centre-of-mass-frame axes taken as link-frame ones)
    assert np.max(np.abs(sim.joint_positions("left") - q0)) < 1e-4
    for _ in range(3):
        sim.set_joint_command('left', ji.TORQUE_MODE, ['left_w2'], [1.0])
        sim.run(0.1)
    assert sim.joint_positions('left')[6] - q0[6] > 0.1


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_torque_mode_keeps_the_joints_within_their_limits(sim, sign):
    # full URDF effort on every joint, alternating directions: before, joints ran 0.10-0.13 rad past their
    # limits at up to 26 x their velocity limit; now the velocity motors brake them (max 1.011 x, 0 rad past)
    sim.reset()
    names, eff = sim.joint_names['left'], sim.effort_limits['left']
    lo, hi, vmax = sim.lower['left'], sim.upper['left'], sim.velocity_limits['left']
    worst_speed, worst_over = 0.0, 0.0
    for _ in range(150):  # 2.5 s at 60 Hz
        sim.set_joint_command('left', ji.TORQUE_MODE, names, sign * eff * np.where(np.arange(7) % 2, 1.0, -1.0))
        for _ in range(4):
            sim.step()
            q, dq = sim.joint_positions('left'), sim.joint_state()['velocity'][:7]
            worst_speed = max(worst_speed, float(np.max(np.abs(dq) / vmax)))
            worst_over = max(worst_over, float(np.max(np.maximum(q - hi, lo - q))))
    assert worst_speed < 1.05 and worst_over < 1e-3
    assert np.max(np.minimum(hi - q, q - lo)) < 0.01  # every joint was driven to a limit and stopped there
    q_stop = sim.joint_positions('left')
    sim.run(2.0)  # the torque stream stopped: the arm holds after the timeout, no oscillation
    assert np.max(np.abs(sim.joint_positions('left') - q_stop)) < 2e-3


@pytest.mark.parametrize('mode', [ji.POSITION_MODE, ji.RAW_POSITION_MODE, ji.VELOCITY_MODE])
def test_stream_stop_holds_the_position_measured_at_the_timeout(sim, mode):
    sim.reset()
    q0, names = sim.joint_positions('left'), sim.joint_names['left']
    target = np.clip(q0 + np.array([1.0, 0.5, -1.0, 0.8, 1.5, -0.8, 2.0]), sim.lower['left'], sim.upper['left'])
    command = np.array([0.8, 0.5, -0.8, 0.8, 2.0, -1.0, 3.0]) if mode == ji.VELOCITY_MODE else target
    for _ in range(50):  # a 100 Hz stream for 0.5 s, far from its target: the arm moves at speed when it stops
        sim.set_joint_command('left', mode, names, command)
        sim.run(0.01)
    last = sim.sim_time
    samples = []
    while sim.sim_time < last + 2.0:
        samples.append((sim.sim_time, sim.joint_positions('left')))
        sim.step()
    # the command holds for its 0.2 s (the arm carries it out), then the limb holds where it was
    q_timeout = next(q for t, q in samples if t - last > sim.command_timeout + 1e-9)
    drift = max(np.max(np.abs(q - q_timeout)) for t, q in samples if t - last > sim.command_timeout + 1e-9)
    assert drift < 0.02, drift
    assert np.max(np.abs(sim.joint_state()['velocity'][:7])) < 1e-3


@pytest.mark.parametrize('mode,names,command,match', [
    (ji.POSITION_MODE, ['left_s0'], [2.0], 'outside its limits'),
    (ji.POSITION_MODE, ['left_s0'], [float('nan')], 'NaN'),
    (ji.POSITION_MODE, ['left_s0', 'left_s1'], [0.1], 'shape'),
    (ji.POSITION_MODE, ['right_s0'], [0.1], 'unknown joint'),
    (ji.POSITION_MODE, ['left_s0', 'left_s0'], [0.1, 0.1], 'unique'),
    (ji.VELOCITY_MODE, ['left_w0'], [4.5], 'exceeds the limit'),
    (ji.TORQUE_MODE, ['left_s0'], [60.0], 'exceeds the limit'),
    (7, ['left_s0'], [0.1], 'mode'),
])
def test_malformed_commands_rejected(sim, mode, names, command, match):
    with pytest.raises(ValueError, match=match):
        sim.set_joint_command('left', mode, names, command)


def test_gripper_and_limb_arguments_rejected(sim):
    with pytest.raises(ValueError, match='limb'):
        sim.set_joint_command('middle', ji.POSITION_MODE, ['left_s0'], [0.0])
    with pytest.raises(ValueError, match=r'\[0, 100\]'):
        sim.command_gripper('left', 120.0)
    with pytest.raises(ValueError, match='NaN'):
        sim.command_gripper('left', float('nan'))


def _smooth(q0, q1, duration, n=30):
    times = np.linspace(duration / n, duration, n)
    s = times / duration
    s = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return times, q0 + s[:, None] * (q1 - q0)


def test_trajectory_tracking_accuracy(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    times, pos = _smooth(q0, q0 + np.array([0.5, 0.3, -0.4, 0.5, 0.6, -0.4, 0.8]), 3.0)
    status, tracking = sim.execute_trajectory('left', sim.joint_names['left'], times, pos)
    assert status.state == 'succeeded' and status.error_code == ji.SUCCESSFUL
    rms = tracking.gripper_rms_error
    print(f'\ngripper-path RMS tracking error: {1000 * rms:.2f} mm (max {1000 * tracking.gripper_max_error:.2f} mm,'
          f' path length {1000 * np.sum(np.linalg.norm(np.diff(tracking.gripper_desired, axis=0), axis=1)):.0f} mm)')
    assert rms < 0.004
    assert np.max(np.abs(sim.joint_positions('left') - pos[-1])) < 0.02
    assert tracking.q_desired.shape == tracking.q_actual.shape and tracking.time.shape[0] == tracking.q_actual.shape[0]
    assert status.desired.shape == status.actual.shape == status.error.shape == (7,)


def test_trajectory_with_velocities_partial_joints(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    names = ['left_e1', 'left_w1']
    pos = np.array([[q0[3] + 0.2, q0[5] - 0.2], [q0[3] + 0.4, q0[5] - 0.4]])
    vel = np.array([[0.2, -0.2], [0.0, 0.0]])
    status, tracking = sim.execute_trajectory('left', names, [1.0, 2.0], pos, vel)
    assert status.state == 'succeeded'
    q = sim.joint_positions('left')
    assert abs(q[3] - pos[-1, 0]) < 0.02 and abs(q[5] - pos[-1, 1]) < 0.02
    assert abs(q[0] - q0[0]) < 0.01  # unnamed joints held
    print(f'\nHermite trajectory gripper RMS error: {1000 * tracking.gripper_rms_error:.2f} mm')


@pytest.mark.parametrize('names,times,positions,velocities,code,match', [
    (['left_s0', 'right_s0'], [1.0], [[0.0, 0.0]], None, ji.INVALID_JOINTS, 'unknown joint'),
    (['left_s0'], [1.0], [[1.9]], None, ji.INVALID_GOAL, 'outside its limits'),
    (['left_s0'], [1.0, 1.1], [[0.5], [-0.5]], None, ji.INVALID_GOAL, 'velocity'),
    (['left_s0'], [0.5], [[1.2]], None, ji.INVALID_GOAL, 'velocity'),
    (['left_s0'], [1.0], [[float('nan')]], None, ji.INVALID_GOAL, 'NaN'),
    (['left_s0'], [1.0, 2.0], [[0.1]], None, ji.INVALID_GOAL, 'shape'),
    (['left_s0'], [2.0, 1.0], [[0.1], [0.2]], None, ji.INVALID_GOAL, 'increasing'),
    (['left_s0'], [1.0], [[0.1]], [[5.0]], ji.INVALID_GOAL, 'exceeds the limit'),
    (['left_w1'], [1.5, 2.0], [[-1.5], [-1.5]], [[-3.0], [0.0]], ji.INVALID_GOAL, 'interpolated position'),
])
def test_invalid_trajectories_rejected(sim, names, times, positions, velocities, code, match):
    sim.reset()
    q_before = sim.joint_positions('left')
    with pytest.raises(TrajectoryRejected, match=match) as info:
        sim.start_trajectory('left', names, times, positions, velocities)
    assert info.value.error_code == code
    sim.step(24)
    assert np.max(np.abs(sim.joint_positions('left') - q_before)) < 1e-3


def test_old_header_timestamp(sim):
    sim.reset()
    sim.run(2.0)
    with pytest.raises(TrajectoryRejected) as info:
        sim.start_trajectory('left', ['left_s0'], [0.5], [[0.1]], start_time=1.0)
    assert info.value.error_code == ji.OLD_HEADER_TIMESTAMP


def test_cancel_trajectory_holds(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    times, pos = _smooth(q0, q0 + np.array([0.6, 0, 0, 0, 0, 0, 0]), 2.0)
    goal = sim.start_trajectory('left', sim.joint_names['left'], times, pos)
    sim.run(1.0)
    assert sim.trajectory_status('left').state == 'active' and sim.trajectory_status('left').goal_id == goal
    assert sim.cancel_trajectory('left')
    sim.run(0.3)
    q_stop = sim.joint_positions('left')
    sim.run(1.0)
    assert sim.trajectory_status('left').state == 'canceled'
    assert 0.1 < q_stop[0] - q0[0] < 0.5
    assert abs(sim.joint_positions('left')[0] - q_stop[0]) < 2e-3
    assert not sim.cancel_trajectory('left')


def test_gripper_schedule_runs_in_the_goals_time(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    times, pos = _smooth(q0, q0 + np.array([0.3, 0, 0, 0, 0, 0, 0]), 2.0)
    sim.start_trajectory('left', sim.joint_names['left'], times, pos, gripper=([0.0, 0.5, 1.5], [100.0, 0.0, 60.0]))
    commands = []
    while not sim.trajectory_status('left').done:
        sim.step(1)
        commands.append((sim.sim_time, sim.gripper_state('left')['command']))
    t, command = np.array(commands).T
    # each opening is commanded in the step that reaches its time, whatever the wall clock did
    assert np.all(command[t <= 0.5] == 100.0) and np.all(command[(t > 0.5 + sim.time_step) & (t <= 1.5)] == 0.0)
    assert np.all(command[t > 1.5 + sim.time_step] == 60.0)


def test_gripper_schedule_of_a_canceled_goal_stops(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    times, pos = _smooth(q0, q0 + np.array([0.3, 0, 0, 0, 0, 0, 0]), 2.0)
    sim.start_trajectory('left', sim.joint_names['left'], times, pos, gripper=([0.2, 1.0], [0.0, 100.0]))
    sim.run(0.5)
    sim.cancel_trajectory('left')
    sim.run(1.0)
    assert sim.gripper_state('left')['command'] == 0.0


@pytest.mark.parametrize('gripper,match', [
    (([0.5, 0.2], [0.0, 100.0]), 'non-decreasing'),
    (([0.5, 3.0], [0.0, 100.0]), r'within \[0, 2.000\]'),
    (([-0.1], [0.0]), 'within'),
    (([0.5], [120.0]), r'\[0, 100\]'),
    (([0.5], [float('nan')]), 'NaN'),
    (([0.5, 1.0], [0.0]), 'one per gripper time'),
])
def test_invalid_gripper_schedules_rejected(sim, gripper, match):
    sim.reset()
    q0 = sim.joint_positions('left')
    with pytest.raises(TrajectoryRejected, match=match) as info:
        sim.start_trajectory('left', ['left_s0'], [1.0, 2.0], [[q0[0]], [q0[0] + 0.1]], gripper=gripper)
    assert info.value.error_code == ji.INVALID_GOAL and sim.trajectory_status('left') is None


def test_joint_command_preempts_a_goal_with_a_code_and_reason(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    times, pos = _smooth(q0, q0 + np.array([0.6, 0, 0, 0, 0, 0, 0]), 2.0)
    sim.start_trajectory('left', sim.joint_names['left'], times, pos)
    status = sim.trajectory_status('left')
    sim.run(0.5)
    sim.set_joint_command('left', ji.POSITION_MODE, ['left_s0'], [q0[0]])
    assert status.done and status.state == 'aborted' and status.error_code == ji.PREEMPTED
    assert 'joint command' in status.error_string


def test_scene_reset_ends_a_goal_with_a_code_and_reason(sim):
    sim.reset()
    q0 = sim.joint_positions('left')
    times, pos = _smooth(q0, q0 + np.array([0.6, 0, 0, 0, 0, 0, 0]), 2.0)
    first = sim.start_trajectory('left', sim.joint_names['left'], times, pos)
    status = sim.trajectory_status('left')
    sim.run(0.5)
    sim.load_scene('empty')
    assert status.state == 'aborted' and status.error_code == ji.PREEMPTED and 'scene reset' in status.error_string
    assert sim.trajectory_status('left') is None
    assert sim.start_trajectory('left', sim.joint_names['left'], times, pos) != first  # ids unique over resets
    sim.cancel_trajectory('left')


def test_long_trajectory_is_checked_analytically(sim):
    import time
    sim.reset()
    q0 = sim.joint_positions('left')
    started = time.perf_counter()
    sim.start_trajectory('left', sim.joint_names['left'], [1e5], [q0 + 0.1])  # 1e5 s (~4 GB to sample densely)
    assert time.perf_counter() - started < 0.5
    sim.run(0.05)
    assert sim.trajectory_status('left').state == 'active'
    sim.cancel_trajectory('left')
    # a long goal whose last Hermite segment leaves the limits between its points (by 0.21 rad at t = 50000.33 s)
    hi = sim.upper['left'][5]
    with pytest.raises(TrajectoryRejected, match='interpolated position.*t=50000.33'):
        sim.start_trajectory('left', ['left_w1'], [5e4, 5e4 + 0.5], [[hi - 0.01], [hi - 0.01]], [[0.0], [-3.0]])


def test_segment_extrema_match_dense_sampling():
    from scipy.interpolate import CubicHermiteSpline
    from manip_learning_ros.robot.trajectories import segment_extrema
    rng = np.random.default_rng(0)
    for _ in range(20):
        t = np.cumsum(rng.uniform(0.1, 2.0, 6))
        spline = CubicHermiteSpline(t, rng.normal(size=(6, 7)), rng.normal(size=(6, 7)), axis=0)
        _, qs, vs = segment_extrema(spline, t)
        dense = np.linspace(t[0], t[-1], 200001)
        q, v = spline(dense), spline.derivative()(dense)
        assert np.allclose(qs.max(axis=0), q.max(axis=0), atol=1e-6)
        assert np.allclose(qs.min(axis=0), q.min(axis=0), atol=1e-6)
        assert np.allclose(np.abs(vs).max(axis=0), np.abs(v).max(axis=0), atol=1e-4)


def test_reset_is_deterministic(sim):
    finals = []
    for _ in range(2):
        sim.reset()
        q0 = sim.joint_positions('left')
        times, pos = _smooth(q0, q0 + np.array([0.3, 0.2, 0.1, 0.2, 0.3, 0.1, 0.2]), 1.0)
        sim.execute_trajectory('left', sim.joint_names['left'], times, pos)
        finals.append(sim.joint_positions('left'))
    assert np.array_equal(finals[0], finals[1])


def test_contacts_only_when_driven_into_obstacle(sim, arm):
    sim.load_scene('table_bowl')
    bowl = sim.object_pose('bowl')[0]
    above = [bowl + np.array([0.0, 0.0, 0.2]), bowl + np.array([0.075, 0.0, 0.15])]
    status, _ = _move(sim, arm, above, R_DOWN, 3.0)
    assert status.state == 'succeeded'
    assert sim.contact_events() == []  # free motion above the bowl: no contact
    start = sim.sim_time
    into_wall = [bowl + np.array([0.075, 0.0, z]) for z in np.linspace(0.13, -0.01, 8)]
    qs = _ik_path(arm, into_wall, [R_DOWN] * 8, sim.joint_positions('left'))
    status, _ = sim.execute_trajectory('left', sim.joint_names['left'], np.linspace(0.25, 2.0, 8), qs,
                                       path_tolerance=0.1, goal_time_tolerance=0.5)
    events = sim.contact_events(since=start, objects=['bowl'])
    assert events, 'driving the gripper into the bowl wall must report contacts'
    assert all(e.limb == 'left' for e in events)
    assert max(e.normal_force for e in events) > 1.0
    assert status.error_code in (ji.PATH_TOLERANCE_VIOLATED, ji.GOAL_TOLERANCE_VIOLATED)
    print(f'\n{len(events)} contact events with the bowl, links {sorted({e.robot_link for e in events})}, '
          f'result {status.error_code}: {status.error_string}')


def test_gripper_grasps_and_transports_cube(sim, arm):
    sim.load_scene('table_bowl')
    cube = sim.object_pose('cube')[0]
    center = cube + np.array([0.0, 0.0, 0.015])
    _move(sim, arm, [center + np.array([0.0, 0.0, 0.15])], R_DOWN, 3.0)
    _move(sim, arm, [center + np.array([0.0, 0.0, z]) for z in np.linspace(0.13, 0.0, 8)], R_DOWN, 1.6)
    assert not sim.gripper_state('left')['gripping']
    sim.command_gripper('left', 0.0)
    sim.run(0.6)
    state = sim.gripper_state('left')
    assert state['gripping'] and state['object'] == 'cube' and state['attached']
    assert 40 < state['position'] < 75  # stopped by the 4 cm cube, far from closed
    _move(sim, arm, [center + np.array([0.0, 0.0, z]) for z in np.linspace(0.03, 0.2, 8)], R_DOWN, 2.0)
    assert sim.object_pose('cube')[0][2] > cube[2] + 0.15
    touched = {e.object_name for e in sim.contact_events()}
    assert touched == {'cube'}  # the planned contact only: no table, no bowl
    sim.command_gripper('left', 100.0)
    sim.run(1.0)
    assert not sim.gripper_state('left')['gripping']
    assert sim.object_pose('cube')[0][2] < cube[2] + 0.01  # dropped back onto the table


def test_gripper_closing_on_nothing_is_missed(sim):
    sim.load_scene('empty')
    sim.command_gripper('left', 0.0)
    sim.run(0.6)
    state = sim.gripper_state('left')
    assert not state['gripping'] and state['missed'] and state['position'] < 2.0


def test_microwave_door_opens_when_handle_pulled(sim, arm):
    sim.load_scene('microwave')
    assert sim.door_angle() == pytest.approx(0.0, abs=1e-6)
    handle = sim.task_context()['objects']['microwave']['grasp_link']
    hp = np.asarray(handle['position'])
    approach = R_FORWARD[:, 2]
    _move(sim, arm, [hp - 0.12 * approach], R_FORWARD, 3.0)
    _move(sim, arm, [hp + approach * (0.005 - 0.12 + 0.125 * s) for s in np.linspace(0, 1, 8)[1:]], R_FORWARD, 1.5)
    sim.command_gripper('left', 0.0)
    sim.run(0.6)
    state = sim.gripper_state('left')
    assert state['gripping'] and state['object'] == 'microwave'
    mw_pos = sim.object_pose('microwave')[0]
    hinge = mw_pos + np.array([-0.16, 0.23, 0.0])
    rel = sim.endpoint_state('left')[0] - hinge

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    angles = np.linspace(0, 0.8, 17)[1:]
    status, tracking = _move(sim, arm, [hinge + rz(-a) @ rel for a in angles], [rz(-a) @ R_FORWARD for a in angles],
                             4.0)
    assert status.state == 'succeeded'
    assert sim.door_angle() == pytest.approx(0.8, abs=0.05)
    sim.command_gripper('left', 100.0)
    sim.run(0.5)
    assert sim.door_angle() == pytest.approx(0.8, abs=0.05)  # friction keeps the door where it was left
    assert sim.task_context()['objects']['microwave']['joints']['door_hinge'] == pytest.approx(0.8, abs=0.05)
    print(f'\ndoor pulled to {sim.door_angle():.3f} rad, gripper RMS error on the arc '
          f'{1000 * tracking.gripper_rms_error:.2f} mm')


def test_scene_switch_and_reset(sim):
    sim.load_scene('pick_place')
    assert set(sim.scene.objects) == {'bottle', 'cube'}
    p0 = sim.object_pose('bottle')[0]
    sim.run(0.5)
    assert np.linalg.norm(sim.object_pose('bottle')[0] - p0) < 2e-3  # resting on the table
    sim.load_scene('knife_fragile')
    assert set(sim.scene.objects) == {'knife', 'duck'}
    sim.reset()
    assert sim.sim_time == 0.0 and sim.contact_events() == []


def test_one_arm_simulation_welds_the_other_arm_where_it_stands(sim):
    """limbs=('left',): the right arm (home, fingers open) and the head are welded, 9 degrees of freedom are
    left; every link is where the full model has it at reset, and the left arm tracks a trajectory as in the
    full model (the fixed base decouples the arms; the solver's shared iterations leave 6e-6 rad)."""
    import pybullet as pb
    one = BaxterSimulation('microwave', limbs=('left',))
    full = BaxterSimulation('microwave')
    try:
        assert len(one._movable) == 9 and one.limbs == ('left',)
        for s in (one, full):
            s.reset()
        links = [pb.getLinkState(s.robot, j, physicsClientId=s.client)[4]
                 for s in (one, full) for j in range(pb.getNumJoints(s.robot, physicsClientId=s.client))]
        n = len(links) // 2
        assert np.allclose(links[:n], links[n:], atol=1e-9)
        q0 = full.joint_positions('left')
        times, pos = _smooth(q0, q0 + np.array([0.5, 0.3, -0.4, 0.5, 0.6, -0.4, 0.8]), 2.0)
        ends = [s.execute_trajectory('left', s.joint_names['left'], times, pos)[1].q_actual for s in (one, full)]
        assert ends[0].shape == ends[1].shape and np.max(np.abs(ends[0] - ends[1])) < 1e-4
        with pytest.raises(ValueError, match='welded'):
            one.joint_positions('right')
        with pytest.raises(ValueError, match='subset'):
            BaxterSimulation(limbs=('middle',))
    finally:
        one.close()
        full.close()
