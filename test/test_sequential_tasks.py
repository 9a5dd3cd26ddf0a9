from types import SimpleNamespace

import numpy as np
import pybullet as pb
import pytest

from manip_learning_ros.sequential.episodes import HOME, EpisodeRunner
from manip_learning_ros.sequential.microwave import (BAR_TURN, MicrowaveGeometry, PullArc, close_on_handle, plan_grasp,
                                                    plan_pull, pull_target, reach_grasp)
from manip_learning_ros.sequential.task_model import (PoseEstimator, PrimitiveOutcome, features, load_task, random_states,
                                                      training_states)

GOOD_STATE = np.array([0.7, 0.1, -0.1, -0.5])


def test_task_models_load():
    mw = load_task('microwave')
    assert [p.name for p in mw.primitives] == ['reach_grasp', 'pull_open', 'insert_push']
    assert np.allclose(mw.mu0, [-0.1, 1.05, 0.0])  # g2: the thesis' door angle 0.8 at the range's central yaw
    pp = load_task('pick_place')
    assert [p.name for p in pp.primitives] == ['reach', 'grasp', 'transport', 'place', 'withdraw']
    spec = {'name': 'x', 'scene': 'microwave', 'object': 'microwave', 'training': {}, 'costs': {}, 'success': {},
            'implementation': 'manip_learning_ros.sequential.microwave:MicrowaveTask',
            'primitives': [{'name': 'fly', 'subgoal': 'g', 'mu0': 0, 'sigma': 1, 'bounds': [-1, 1]}]}
    with pytest.raises(ValueError, match='unknown primitive'):
        load_task(spec)
    spec['primitives'][0]['name'] = 'reach_grasp'
    for impl in ('manip_learning_ros.sequential.episodes:EpisodeRunner', 'os:path'):
        with pytest.raises(ValueError):
            load_task({**spec, 'implementation': impl})
    assert load_task(spec).impl.primitives['reach_grasp'] is mw.impl.primitives['reach_grasp']
    with pytest.raises(ValueError):
        load_task('no_such_task')


def test_training_grid():
    states = training_states('microwave')
    assert states.shape == (625, 4)
    assert np.allclose(states.min(axis=0), [0.7, 0.1, -0.1, -0.75])
    assert np.allclose(states.max(axis=0), [0.9, 0.3, 0.1, 0.25])
    assert training_states('microwave', 2).shape == (81, 4)
    assert training_states('microwave', 4).shape == (16, 4)
    with pytest.raises(ValueError):
        training_states('microwave', 0)
    r = random_states('microwave', 50, np.random.default_rng(0))
    assert r.shape == (50, 4) and np.all(r[:, 3] >= -0.75) and np.all(r[:, 3] <= 0.25)


@pytest.fixture(scope='module')
def runner():
    r = EpisodeRunner('microwave')
    yield r
    r.close()


def test_geometry_matches_simulated_microwave(runner):
    runner.set_state(GOOD_STATE)
    geo = MicrowaveGeometry(GOOD_STATE[:3], GOOD_STATE[3])
    handle = runner.sim.scene.link_pose('microwave', 'handle')[0]
    assert np.allclose(geo.handle(0.0), handle, atol=1e-6)
    obj = runner.sim.scene.objects['microwave']
    pb.resetJointState(obj.body_id, obj.joints['door_hinge'], 0.9, physicsClientId=runner.sim.client)
    assert np.allclose(geo.handle(0.9), runner.sim.scene.link_pose('microwave', 'handle')[0], atol=1e-6)
    R = geo.grasp_rotation(0.3)
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    runner.sim.reset()
    phi = features(runner.sim.task_context(), 'microwave')
    assert phi.shape == (6,) and np.allclose(phi[:3], handle) and phi[-1] == 1.0


def test_pull_arcs_share_their_waypoints_and_a_failure_bounds_them(runner):
    runner.set_state(GOOD_STATE)
    geo = MicrowaveGeometry(GOOD_STATE[:3], GOOD_STATE[3])
    grasp, why = plan_grasp(runner, geo, 0.0)
    assert grasp is not None, why
    q = grasp['approach'][-1]
    arc = PullArc(runner, geo, 0.0, grasp['flip'], q)
    short, _ = plan_pull(runner, geo, 0.0, grasp['flip'], 0.65, None, arc)
    assert np.allclose(arc.angles, np.arange(7) * 0.1)  # the grid below 0.65
    long, _ = plan_pull(runner, geo, 0.0, grasp['flip'], 0.9, None, arc)
    fresh, _ = plan_pull(runner, geo, 0.0, grasp['flip'], 0.65, q)
    assert np.array_equal(short['path'], fresh['path']) and np.allclose(short['end'], geo.handle(0.65, 0.0) +
                                                                         0.012 * short['R'][:, 2])
    k = len(arc.segments[0]) - 1  # the arcs share the segments up to 0.6 rad
    assert np.array_equal(short['path'][:k + 1], long['path'][:k + 1])
    assert np.max(np.abs(np.diff(long['path'], axis=0))) <= runner.delta + 1e-9

    # a grid waypoint in collision (here: the checker reports one at door angles above 0.45) rules out the
    # pulls beyond it, while pulls ending before it are still evaluated
    door = runner.checker.scene.objects['microwave']
    real = runner.checker.colliding_pairs

    def colliding_beyond(q, margin=None):
        angle = pb.getJointState(door.body_id, door.joints['door_hinge'], physicsClientId=runner.checker.client)[0]
        return [('left_wrist', 'microwave', 'door')] if angle > 0.45 else real(q, margin)
    runner.checker.colliding_pairs = colliding_beyond
    try:
        arc = PullArc(runner, geo, 0.0, grasp['flip'], q)
        arc.extend(1.2)
        assert arc.failed_at == pytest.approx(0.5) and len(arc.angles) == 5
        assert arc.path(0.8)[0] is None and 'at 0.50 rad' in arc.path(0.8)[1]
        assert arc.path(0.42)[0] is not None and arc.path(0.48)[0] is None
    finally:
        runner.checker.colliding_pairs = real


def test_the_door_follows_a_long_pull_to_its_planned_angle(runner):
    """At [0.871, 0.214, -0.017, 0.319], with the gripper turning by half the door angle throughout, a pull to
    1.10 rad stalled at 0.95 rad (a finger tip on the bar's stand-off, the arm at its effort limits); the bar
    turns in the fingers by at most BAR_TURN, then the gripper turns with the door, and the door follows a
    pull to 1.3 rad."""
    state = np.array([0.871, 0.214, -0.017, 0.319])
    runner.set_state(state)
    runner.sim.reset()
    runner.memory = {}
    geo = MicrowaveGeometry(state[:3], state[3])
    arc = PullArc(runner, geo, -0.1, 1.0, np.zeros(7))
    for angle in (0.4, 0.6, 1.0, 1.3):
        R = arc.waypoint(angle)[1]
        turn = np.arccos(np.clip(R[:, 2] @ geo.grasp_rotation(angle)[:, 2], -1, 1))  # gripper vs door normal
        assert turn == pytest.approx(min(0.5 * angle, BAR_TURN), abs=1e-9)
    assert reach_grasp(runner, -0.1).success
    pull, why = plan_pull(runner, geo, -0.1, runner.memory['flip'], 1.3, runner.sim.joint_positions('left'))
    assert pull is not None, why
    out = runner.execute(pull['path'], ('handle',), 'pull', goal_tolerance=0.25)
    assert out.success, out.reason
    assert runner.sim.door_angle('microwave') >= 1.2  # the execution's goal tolerance: within 0.1 rad


def test_the_pull_angle_is_the_opened_doors_angle_in_the_robots_frame():
    """g2 is measured in the robot's frame: the door angle it pulls to is g2 + yaw, and a pull angle whose door
    angle is outside DOOR_RANGE is infeasible (with the reason)."""
    geo = MicrowaveGeometry([0.8, 0.2, 0.0], -0.5)
    assert geo.door_angle(1.3) == pytest.approx(0.8)
    assert pull_target(geo, 1.3) == (pytest.approx(0.8), '')
    assert pull_target(MicrowaveGeometry([0.8, 0.2, 0.0], 0.3), 0.8)[0] == pytest.approx(1.1)
    for g2 in (0.5, 2.2):
        theta, why = pull_target(geo, g2)
        assert theta is None and 'door angle' in why
    # the opened door's plane ends at yaw -g2 in the base frame, whatever the microwave's yaw
    for yaw in (-0.4, 0.0, 0.3):
        geo = MicrowaveGeometry([0.8, 0.2, 0.0], yaw)
        door_x = geo.door_rot(geo.door_angle(0.9))[:, 0]
        assert np.arctan2(door_x[1], door_x[0]) == pytest.approx(-0.9)


def test_ik_tries_home_then_the_nearest_of_random_starts(runner):
    """EpisodeRunner.ik: above the wedge from the configuration a pull to 0.86 rad left (gripper horizontal at
    the door), and the pre-grasp of a handle turned by 0.48 rad from home, where the seed, the mid-range and 3
    random starts (the IK before) found nothing; the solutions reach the pose."""
    geo = MicrowaveGeometry([0.825, 0.193, 0.007], 0.109)
    after_pull = np.array([0.193, 0.329, 0.523, 2.224, -1.304, 2.084, -2.12])
    above = geo.wedge_point(0.43) + [0.0, 0.0, 0.16]
    handle = MicrowaveGeometry([0.86, 0.222, 0.078], 0.48)
    R = handle.grasp_rotation(0.0)
    pre = handle.handle(0.0, -0.1) - 0.088 * R[:, 2]
    for p, R, seed in ((above, geo.push_rotation(0.43, 0.0), after_pull), (pre, R, HOME)):
        q = runner.ik(p, R, seed)
        assert q is not None
        assert np.linalg.norm(runner.arm.fk_position(q) - p) < 1e-3


def test_episode_success_and_failure(runner):
    runner.set_state(GOOD_STATE)
    ok = runner.run(np.array([0.0, 1.3, 0.0]))  # the pull angle is in the robot's frame: door angle 0.8 at yaw -0.5
    assert ok.success, ok.reason
    assert runner.sim.door_angle('microwave') >= 1.45
    assert np.all(ok.costs < 10.0)
    seq = ok.sequential_costs()
    assert seq[0] == pytest.approx(ok.costs.sum()) and seq[-1] == pytest.approx(ok.costs[-1])
    bad = runner.run(np.array([0.0, 0.65, 0.0]))  # door barely opened (0.15 rad): the gripper does not fit the wedge
    assert not bad.success and bad.failed_primitive >= 1
    assert np.all(bad.costs[bad.failed_primitive:] == 10.0)
    with pytest.raises(ValueError):
        runner.run(np.array([0.0, np.nan, 0.0]))


def test_reachable_and_feasible_poses(runner):
    """A pose where episodes succeed is reachable (the pre-grasp exists) and feasible (a whole subgoal sequence
    has its entries and motions); at [0.7, 0.1, -0.1, 0.5] (turned away, near the robot) no grasp height has a
    pre-grasp; at [0.85, 0.25, 0.1, 0.5] the pre-grasp exists but no subgoal sequence of the grid gets through
    (none of 135 episodes of Algorithm 3 succeeded there): reachable, not feasible."""
    assert runner.reachable(GOOD_STATE) and runner.feasible(GOOD_STATE)
    assert not runner.reachable(np.array([0.7, 0.1, -0.1, 0.5]))
    starts_only = np.array([0.85, 0.25, 0.1, 0.5])
    assert runner.reachable(starts_only) and not runner.feasible(starts_only)


def test_pick_place_task_runs_with_the_same_machinery():
    """The bottle's flat neck (80 x 26 mm, the gripper opens 58 mm) takes grasp angles near its yaw only: at
    yaw 1 mu0's grasp angle 0 puts the fingers on the neck, 0.75 grasps it (with the round neck of before, any
    angle did)."""
    runner = EpisodeRunner('pick_place')
    try:
        runner.set_state(np.array([0.6, 0.2, -0.1, 0.0]))
        res = runner.run(load_task('pick_place').mu0)
        pos = runner.sim.object_pose('bottle')[0]
        assert res.success, res.reason
        assert np.linalg.norm(pos[:2] - np.array([0.75, 0.45])) < 0.05
        runner.set_state(np.array([0.7, 0.3, -0.1, 1.0]))
        turned = load_task('pick_place').mu0
        assert not runner.run(turned).success
        turned[1] = 0.75
        res = runner.run(turned)
        assert res.success, res.reason
    finally:
        runner.close()


def test_pick_place_planner_rejects_a_grasp_angle_that_puts_the_open_fingers_on_the_neck():
    """The grasp descent is checked for contacts of the open fingers with the bottle: at yaw 1 mu0's grasp
    angle 0 puts them on the flat neck (the planner accepted it while the gripper could touch the bottle, and
    the executed grasp failed), 0.75 straddles the neck."""
    runner = EpisodeRunner('pick_place')
    try:
        runner.set_state(np.array([0.7, 0.3, -0.1, 1.0]))
        runner.sim.reset()
        ctx = runner.sim.task_context()
        runner.checker.update_from_context(ctx)
        scene = runner.task.impl.plan_scene(runner, ctx)
        reach, grasp = scene.R, scene.G
        q_above = scene.entry(reach, {reach: 0.12})[0]
        steps, _, why = scene.motion(grasp, {reach: 0.12, grasp: 0.0}, q_above)
        assert steps is None and 'bottle' in why, why
        steps, _, why = scene.motion(grasp, {reach: 0.12, grasp: 0.75}, q_above)
        assert steps is not None, why
    finally:
        runner.close()


def test_a_path_planned_from_elsewhere_is_joined_to_the_measured_configuration(runner):
    """The arm stopped 0.2 rad away from where the next path starts (a door held it back): the path is
    joined to the measured configuration instead of being rejected for the jump."""
    runner.set_state(GOOD_STATE)
    q_now = runner.sim.joint_positions('left')
    planned_start = q_now + np.r_[0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    path = np.array([planned_start, planned_start + np.r_[0.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]])
    out = runner.execute(path, what='test')
    assert out.success, out.reason
    assert np.allclose(runner.sim.joint_positions('left'), path[-1], atol=0.03)


def test_the_pose_estimate_filters_fresh_measurements_improves_nearer_and_restarts_when_the_object_moves():
    true = {'position': np.array([0.8, 0.2, 0.0]), 'yaw': 0.1, 'joints': {'door_hinge': 0.4},
            'orientation': np.array(pb.getQuaternionFromEuler([0.0, 0.0, 0.1])),
            'grasp_link': {'name': 'handle', 'position': np.array([0.7, 0.05, 0.14]), 'yaw': 0.1}}
    ctx = {'objects': {'microwave': true, 'table': {'position': [0.0, 0.0, 0.0], 'yaw': 0.0}}}
    est = PoseEstimator('microwave', position_std=0.01, yaw_std=0.035, joint_std=0.035, seed=3,
                        reference_distance=0.7, min_distance=0.1)
    a, b = est(ctx)['objects']['microwave'], est(ctx)['objects']['microwave']
    assert not np.allclose(a['position'], b['position'])  # every call is a fresh measurement
    assert not np.allclose(a['position'], true['position']) and a['joints']['door_hinge'] != 0.4
    # one rigid displacement whose yaw turns about the grasp link (the handle the fit is anchored on)
    turn = np.linalg.norm(a['position'] - a['grasp_link']['position'])
    assert turn == pytest.approx(np.linalg.norm(true['position'] - true['grasp_link']['position']))
    assert a['grasp_link']['yaw'] - 0.1 == pytest.approx(a['yaw'] - 0.1)
    assert pb.getEulerFromQuaternion(a['orientation'].tolist())[2] == pytest.approx(a['yaw'])
    assert est(ctx)['objects']['table'] is ctx['objects']['table'] and true['yaw'] == 0.1  # the truth is kept
    before = est(ctx)['objects']['microwave']['position'] - true['position']
    moved = {'objects': {'microwave': dict(true, position=true['position'] + [0.02, 0.0, 0.0])}}
    after = est(moved)['objects']['microwave']['position'] - moved['objects']['microwave']['position']
    assert est.pose_weight[0] == pytest.approx(1e4)  # the filter restarted: one measurement at 0.01 m

    def errors(calls, camera):
        out = []
        for _ in range(400):
            est.redraw()
            for _ in range(calls):
                e = est(ctx, camera)['objects']['microwave']
            out.append(np.r_[e['grasp_link']['position'] - true['grasp_link']['position'], e['yaw'] - 0.1,
                             e['joints']['door_hinge'] - 0.4])
        return np.std(out, axis=0)
    far = true['grasp_link']['position'] + [0.0, 0.7, 0.0]  # at the reference distance: the configured std
    assert np.allclose(errors(1, far), [0.01] * 3 + [0.035] * 2, rtol=0.2)
    assert np.allclose(errors(1, None), [0.01] * 3 + [0.035] * 2, rtol=0.2)
    assert np.allclose(errors(4, far), [0.005] * 3 + [0.0175] * 2, rtol=0.2)  # filtered: std / sqrt(n)
    near = true['grasp_link']['position'] + [0.0, 0.35, 0.0]  # half the distance: half the error
    assert np.allclose(errors(1, near), [0.005] * 3 + [0.0175] * 2, rtol=0.2)
    touching = true['grasp_link']['position'] + [0.0, 0.01, 0.0]  # below the near limit: its error
    assert np.allclose(errors(1, touching), [0.01 / 7] * 3 + [0.005] * 2, rtol=0.2)
    assert not np.allclose(before, after)
    assert PoseEstimator('microwave')(ctx) is ctx
    with pytest.raises(ValueError):
        PoseEstimator('microwave', position_std=-0.01)
    with pytest.raises(ValueError):
        PoseEstimator('microwave', position_std=0.01, reference_distance=0.05)


def test_a_seeded_state_draws_its_own_perception_error():
    """set_state(state, seed) seeds the perception error with the roadmaps: the held-out evaluation's episodes
    of one pose are independent draws (one seed each) and reproducible in any process, whatever it ran before
    (unseeded, the estimator's draws followed the process's history)."""
    r = EpisodeRunner('microwave', perception='task')
    try:
        def look(seed, before=0):
            for _ in range(before):
                r.perceive()  # another episode's measurements
            r.set_state(GOOD_STATE, seed=seed)
            r.estimator.redraw()
            return np.asarray(r.perceive()['objects']['microwave']['position'])
        first = look(5)
        assert np.array_equal(look(5, before=3), first)
        assert not np.allclose(look(6), first)
    finally:
        r.close()


def test_with_perception_error_an_episode_looks_again_at_the_pre_grasp():
    """With the task's perception error (1 cm at home) the grasp planned from the first look closed on nothing
    in 6 of 8 seeded episodes at GOOD_STATE (seeds 2-7); looking again at the pre-grasp, 10 cm from the handle,
    all 8 succeeded."""
    r = EpisodeRunner('microwave', perception='task')
    try:
        for seed in (2, 3, 4, 5):
            r.set_state(GOOD_STATE, seed=seed)
            res = r.run(np.array([0.0, 1.3, 0.0]))
            assert res.success, (seed, res.reason)
    finally:
        r.close()


def test_a_grasp_waits_for_a_gripper_that_is_still_closing():
    """Over ROS on a loaded machine the gripper command arrives late: 0.35 s of sim time after it the gripper
    was still at 56-87 % (make demo's stage 6 'grasp failed'). close_on_handle waits while it still moves; a
    gripper that stopped without gripping fails as before."""
    class Gripper:  # starts closing 0.3 s late at 200 %/s, grips the bar at 40 % (or never: blocked at 70 %)
        def __init__(self, blocked):
            self.t, self.blocked = 0.0, blocked

        def run(self, seconds):
            self.t += seconds

        def joint_positions(self, limb):
            return np.zeros(7)

        def command_gripper(self, limb, position):
            pass

        def gripper_state(self, limb):
            p = max(40.0, 100.0 - 200.0 * max(0.0, self.t - 0.3))
            p = max(p, 70.0) if self.blocked else p
            return {'position': p, 'attached': p <= 40.0 and not self.blocked, 'object': 'microwave'}
    for blocked in (False, True):
        sim = Gripper(blocked)
        runner = SimpleNamespace(sim=sim, task=SimpleNamespace(object='microwave'),
                                 wait=lambda s, *_: (sim.run(s), PrimitiveOutcome(True, 0.0))[1])
        assert close_on_handle(runner).success is not blocked
