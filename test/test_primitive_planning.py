import numpy as np
import pybullet as pb
import pytest

from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.sequential.primitive_planning import (PrimitivePlanner, SceneCollisionChecker, cartesian_path,
                                                   interpolate_path, path_length, time_parametrize)

HOME = np.array([0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0])


@pytest.fixture(scope='module')
def setup():
    arm = BaxterArm()
    checker = SceneCollisionChecker('microwave', {'objects': {'microwave': {'position': [0.8, 0.2, -0.1],
                                                                           'yaw': 0.0}}})
    yield arm, checker
    checker.close()


def test_interpolation_obeys_step_bound():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.3]])
    out = interpolate_path(path, 0.07)
    assert np.all(np.linalg.norm(np.diff(out, axis=0), axis=1) <= 0.07 + 1e-12)
    assert np.allclose(out[0], path[0]) and np.allclose(out[-1], path[-1])
    assert path_length(out) == pytest.approx(1.3)
    with pytest.raises(ValueError):
        interpolate_path(np.array([[0.0, np.nan]]), 0.1)
    with pytest.raises(ValueError):
        interpolate_path(path, 0.0)


def test_time_parametrization_respects_velocity():
    path = np.array([[0.0, 0.0], [0.5, 0.1], [0.5, 1.1]])
    t = time_parametrize(path, np.array([1.0, 2.0]), ratio=0.5)
    v = np.abs(np.diff(path, axis=0)) / np.diff(t)[:, None]
    assert np.all(v <= np.array([0.5, 1.0]) + 1e-9)


def test_time_parametrization_ramps_and_slows_at_corners():
    vmax = np.array([1.0, 1.0])
    straight = interpolate_path(np.array([[0.0, 0.0], [2.0, 0.0]]), 0.05)
    t = time_parametrize(straight, vmax, ratio=1.0, ramp=0.3)
    v = np.diff(straight[:, 0]) / np.diff(t)
    assert v[0] < 0.3 and v[-1] < 0.3 and v.max() == pytest.approx(1.0, abs=0.02)
    mid = (t[1:] + t[:-1]) / 2
    assert np.all(np.abs(np.diff(v)) / np.diff(mid) <= 1.0 / 0.3 * 1.05)  # acceleration <= full speed / ramp
    assert t[-1] == pytest.approx(2.0 + 0.3, abs=0.05)  # full speed except the two ramps
    corner = interpolate_path(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.05)
    tc = time_parametrize(corner, vmax, ratio=1.0, ramp=0.3, corner_jump=0.2)
    k = int(np.argmin(np.linalg.norm(corner - [1.0, 0.0], axis=1)))
    speed_in = 0.05 / (tc[k] - tc[k - 1])
    assert speed_in < 0.5  # slowed down into the corner (x: 1 -> 0, y: 0 -> 1), full speed would be 1
    short = time_parametrize(np.array([[0.0, 0.0], [0.03, 0.0]]), vmax, ratio=1.0, ramp=0.3)  # rest to rest
    assert short[-1] == pytest.approx(2 * np.sqrt(0.03 * 0.3))  # accelerate half-way, brake the rest
    per_segment = time_parametrize(straight, vmax, ratio=np.r_[np.full(20, 1.0), np.full(20, 0.5)], ramp=0.0)
    assert np.diff(per_segment)[0] == pytest.approx(0.05) and np.diff(per_segment)[-1] == pytest.approx(0.1)


def test_collision_checker(setup):
    arm, checker = setup
    assert not checker.in_collision(HOME)
    # gripper inside the microwave body
    res = arm.ik(np.array([0.82, 0.2, 0.04]), q0=HOME)
    assert res.success
    assert checker.in_collision(res.q)
    checker.set_object_pose('microwave', [0.8, -0.6, -0.1], 0.0)
    assert not checker.in_collision(res.q)  # moved away in the perceived scene
    checker.set_object_pose('microwave', [0.8, 0.2, -0.1], 0.0)
    with pytest.raises(ValueError):
        checker.set_object_pose('microwave', [0.8, np.nan, 0.0], 0.0)


def test_checker_fingers_are_where_the_simulated_open_gripper_has_them(setup):
    _, checker = setup
    sim = BaxterSimulation(scene='microwave')
    q = sim.joint_positions('left')
    checker._set_q(q)
    assert sim.gripper_state('left')['position'] > 99
    for name in ('l_gripper_l_finger_tip', 'l_gripper_r_finger_tip'):
        link = next(j for j, n in checker.link_name.items() if n == name)
        in_checker = pb.getLinkState(checker.robot, link, physicsClientId=checker.client)[0]
        in_sim = pb.getLinkState(sim.robot, sim._link_index[name], physicsClientId=sim.client)[0]
        assert np.allclose(in_checker, in_sim, atol=1e-4), name
    sim.close()


def test_arm_only_model_finds_the_same_contacts_as_the_full_robot(setup):
    from manip_learning_ros.paths import baxter_simulation_urdf_path
    arm, checker = setup
    full = SceneCollisionChecker('microwave', {'objects': {'microwave': {'position': [0.8, 0.2, -0.1], 'yaw': 0.0}}},
                                 robot_urdf=baxter_simulation_urdf_path())
    assert pb.getNumJoints(checker.robot, physicsClientId=checker.client) < \
        pb.getNumJoints(full.robot, physicsClientId=full.client)
    assert {checker.link_name[j] for j in checker.arm_links} == {full.link_name[j] for j in full.arm_links}
    rng = np.random.default_rng(3)
    hits = 0
    for door in (0.0, 0.8):
        checker.set_object_joint('microwave', 'door_hinge', door)
        full.set_object_joint('microwave', 'door_hinge', door)
        for q in rng.uniform(arm.lower, arm.upper, (150, 7)):
            pairs = sorted(checker.colliding_pairs(q, 0.02))
            assert pairs == sorted(full.colliding_pairs(q, 0.02))
            hits += bool(pairs)
    checker.set_object_joint('microwave', 'door_hinge', 0.0)
    full.close()
    assert 10 < hits < 290  # both free and colliding configurations were compared


def test_prm_plans_valid_paths_and_reuses_roadmap(setup):
    arm, checker = setup
    planner = PrimitivePlanner(checker, arm.lower, arm.upper, delta=0.05)
    goal = arm.ik(np.array([0.55, 0.4, 0.25]), q0=HOME).q  # 2 cm clear of the microwave, open fingers too
    res = planner.plan(HOME, goal, time_limit=2.0)
    assert res.success, res.reason
    assert np.allclose(res.path[0], HOME) and np.allclose(res.path[-1], goal)
    assert np.all(np.linalg.norm(np.diff(res.path, axis=0), axis=1) <= 0.05 + 1e-9)
    assert checker.path_valid(res.path)
    # this goal is in free space: the straight segment is the path, no search
    assert planner.direct == 1 and res.length == pytest.approx(np.linalg.norm(goal - HOME))
    n0 = len(planner.roadmap()[0])
    planner.grow(0.2)
    verts, edges = planner.roadmap()
    assert len(verts) >= n0 and all(0 <= i < len(verts) and 0 <= j < len(verts) for i, j, _ in edges)
    bad = planner.plan(HOME, np.full(7, 5.0))
    assert not bad.success and 'limits' in bad.reason
    with pytest.raises(ValueError):
        planner.plan(HOME[:3], goal)


class _BallChecker:
    """Stub h(q): balls of radius 0.3 around `centres` in joint space are in collision."""

    def __init__(self, *centres):
        self.centres = [np.asarray(c, float) for c in centres]

    def colliding_pairs(self, q, margin=None):
        return [('ball', str(k), '') for k, c in enumerate(self.centres) if np.linalg.norm(q - c) <= 0.3]

    def in_collision(self, q, margin=None):
        return bool(self.colliding_pairs(np.asarray(q)))

    def path_valid(self, path):
        return not any(self.in_collision(q) for q in path)


def test_queries_are_straight_or_warm_started_before_prm():
    e = np.eye(7)
    checker = _BallChecker(e[0])
    planner = PrimitivePlanner(checker, np.full(7, -3.0), np.full(7, 3.0), delta=0.05)
    a, b = np.zeros(7), 2.0 * e[0]  # the straight segment crosses the ball
    first = planner.plan(a, b, time_limit=2.0)
    assert first.success and planner.queries == 1 and planner.direct == 0 and planner.reused == 0
    assert checker.path_valid(first.path)
    free = planner.plan(a, -e[0])
    assert free.success and planner.direct == 1 and len(free.path) == 21  # straight, interpolated
    # nearby ends: the known solution re-joined to them, no search
    a2, b2 = a + 0.04, b - 0.04
    path = planner.plan(a2, b2).path
    assert planner.reused == 1 and np.allclose(path[0], a2) and np.allclose(path[-1], b2)
    assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= 0.05 + 1e-9 and checker.path_valid(path)
    assert path_length(path) == pytest.approx(first.length, abs=0.2)
    # an obstacle on the known solution: it is not reused, PRM* searches again
    checker.centres.append(first.path[len(first.path) // 2])
    again = planner.plan(a2, b2, time_limit=2.0)
    assert planner.reused == 1 and (not again.success or checker.path_valid(again.path))
    assert len(planner.known_solutions()) >= 2


def test_cartesian_path_is_warm_started_without_restarts():
    arm = BaxterArm()
    p0, R = arm.fk(HOME)
    path, why = cartesian_path(arm, [p0 + [0.0, 0.0, 0.02], p0 + [0.0, 0.0, 0.04]], [R, R], HOME, 0.05)
    assert path is not None, why
    assert np.allclose(path[0], HOME) and np.allclose(arm.fk(path[-1])[0], p0 + [0.0, 0.0, 0.04], atol=1e-3)
    assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) <= 0.05 + 1e-9)
    # an unreachable waypoint costs one DLS run from the warm start, not mid-range / random restarts
    calls = []
    dls = arm._dls
    arm._dls = lambda *a: calls.append(1) or dls(*a)
    path, why = cartesian_path(arm, [p0 + [0.0, 0.0, 0.02], [2.5, 0.0, 0.0]], [R, R], HOME, 0.05)
    assert path is None and 'IK failed at waypoint 1' in why
    assert len(calls) == 2


def test_prm_is_a_function_of_its_seed_within_its_sample_budget():
    """Planners of one seed answer the same queries with the same paths (no clock seed, no wall-time bound);
    another seed samples another roadmap; a query that cannot be answered within `stretch` stops after its
    sample budget with a reason."""
    e = np.eye(7)

    def answers(seed):
        checker = _BallChecker(e[0], e[0] + 0.4 * e[1])
        planner = PrimitivePlanner(checker, np.full(7, -3.0), np.full(7, 3.0), delta=0.05, seed=seed)
        out = [planner.plan(np.zeros(7), 2.0 * e[0]), planner.plan(0.5 * e[2], 2.0 * e[0] + 0.6 * e[1])]
        assert all(r.success and checker.path_valid(r.path) for r in out) and planner.direct == 0
        return [r.path for r in out], planner.roadmap()[0]
    (paths, verts), (again, verts_again), (other, verts_other) = answers(4), answers(4), answers(5)
    assert all(np.array_equal(a, b) for a, b in zip(paths, again)) and np.array_equal(verts, verts_again)
    assert not np.array_equal(verts, verts_other)
    planner = PrimitivePlanner(_BallChecker(e[0]), np.full(7, -3.0), np.full(7, 3.0), stretch=1.001, samples=120)
    res = planner.plan(np.zeros(7), 2.0 * e[0])
    assert not res.success and 'within 1.001 x' in res.reason and len(planner.roadmap()[0]) == 2 + 120
