"""MPC movement adaptation (thesis Sec. 3.4.2, Eq. 3.12) on a short horizon T = 40."""
import numpy as np
import pytest

from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.robot.arm_motion import execution_duration
from manip_learning_ros.adaptation import path_quality
from manip_learning_ros.adaptation import mpc_adapter
from manip_learning_ros.adaptation.mpc_adapter import MPCAdapter
from manip_learning_ros.adaptation.passages import best_passage
from manip_learning_ros.paths import share_path
from manip_learning_ros.adaptation.promp import ProMP
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos

T = 40


@pytest.fixture(scope='module')
def arm():
    return BaxterArm()


@pytest.fixture(scope='module')
def adapter(arm):
    return MPCAdapter(arm)


@pytest.fixture(scope='module')
def imitation(arm):
    demos = load_demos(share_path('data', 'transfer_demos', 'train.json'))
    promp = ProMP(n_steps=T).fit(demos)
    longest = max(demos, key=lambda demo: np.linalg.norm(demo['start'][:2] - demo['target'][:2]))['positions']
    y_D, sigma_D = promp.condition(longest[0], longest[-1])   # an obstacle midway clears the arm at both ends
    return y_D, sigma_D, arm.fk_positions(y_D)


def body_clearance(arm, y, obstacle):
    """Per-step clearance of the arm's body spheres (kinematics.BODY_SPHERES) to one obstacle."""
    points = np.array([arm.body_points(q) for q in y])
    return np.min(np.linalg.norm(points - obstacle[:3], axis=2) - obstacle[3] - arm.body_radii, axis=1)


def test_without_obstacles_the_adapted_trajectory_follows_the_imitation(adapter, imitation):
    y_D, sigma_D, _ = imitation
    res = adapter.adapt(y_D, sigma_D, None)
    assert res.success, res.reason
    assert res.y.shape == (T + 1, 7) and res.actions.shape == (T, 7)
    assert np.max(np.abs(res.y - y_D)) < 0.01
    assert np.array_equal(res.y[-1], y_D[-1])
    assert np.allclose(res.actions, res.y[1:] - 0.9 * res.y[:-1])


def test_sphere_on_the_imitation_path_is_avoided(arm, adapter, imitation):
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2], 0.06]])
    assert np.min(np.linalg.norm(P_D - obstacle[0, :3], axis=1)) < 0.06      # imitation collides
    res = adapter.adapt(y_D, sigma_D, obstacle)
    assert res.success, res.reason
    P = arm.fk_positions(res.y)
    assert np.min(np.linalg.norm(P - obstacle[0, :3], axis=1)) >= 0.06 + arm.body_radii[-1] - 1e-6
    assert np.min(body_clearance(arm, res.y, obstacle[0])) >= -1e-6            # forearm, wrist, hand too
    assert res.min_clearance[0] >= -1e-6 and res.min_clearance[0] < 0.01   # touches the margin only
    assert np.all(res.y >= arm.lower) and np.all(res.y <= arm.upper)
    assert np.max(np.abs(res.y[-1] - y_D[-1])) <= 1e-9
    assert all(res.checks.values())


def test_three_obstacles_and_joint_limits(arm, adapter, imitation):
    y_D, sigma_D, P_D = imitation
    obstacles = np.array([[*P_D[16], 0.04], [*P_D[21] + [0, 0, 0.02], 0.05], [*P_D[26] + [0.02, 0, 0], 0.04]])
    res = adapter.adapt(y_D, sigma_D, obstacles)
    assert res.success, res.reason
    assert np.all(res.min_clearance >= -1e-6)
    assert np.all(res.y >= arm.lower - 1e-9) and np.all(res.y <= arm.upper + 1e-9)
    assert np.min([np.min(body_clearance(arm, res.y, ob)) for ob in obstacles]) >= -1e-6   # speed: bench_ch3


def test_learned_side_weights_choose_how_the_obstacle_is_passed(arm, adapter, imitation):
    """w_above passes over the obstacle, w_beside beside it, with a short path back on the imitation
    (reward_features)."""
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2] - [0.0, 0.0, 0.03], 0.05]])
    lay = adapter.layout
    sides = {}
    for name, entry in (('above', 1), ('around', 2)):
        w = lay.initial()
        w[lay.O[0].start + entry] = 30.0
        res = adapter.adapt(y_D, sigma_D, obstacle, w)
        assert res.success, res.reason
        P = arm.fk_positions(res.y)
        sides[name] = path_quality.passage_side(P, obstacle[0])
        quality = path_quality.summary(P, P_D, obstacle)
        assert quality['length_ratio'] <= 1.3 and quality['backtracks'] == 0, quality
        if name == 'above':
            assert quality['excess_deviation_m'] <= 0.03, quality              # back on the imitation after it
        else:   # beside it the hand and fingers keep its 'around' passage 4.1 cm out where the gripper point is 5
            free = np.array([np.min(arm.body_clearance(q, obstacle)) >= 0.05 for q in y_D])   # cm clear
            assert path_quality.deviation_where_free(P, P_D, free) <= 0.03, quality
    assert sides == {'above': 'above', 'around': 'around'}


def test_the_side_is_chosen_on_whole_passages_by_their_reward(arm, adapter, imitation):
    """passages.best_passage: with the initial weights the shorter detour (over the low obstacle) has the
    highest reward f = w^T phi; a learned w_beside makes a passage around it win; the MPC passes on the
    chosen candidate's side."""
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2] - [0.0, 0.0, 0.03], 0.05]])
    lay = adapter.layout
    label, guide, scores = best_passage(arm, y_D, sigma_D, obstacle, lay.initial(), lay)
    assert set(scores) == {'above', 'around left', 'around right'} and label == 'above'
    assert path_quality.passage_side(arm.fk_positions(guide), obstacle[0]) == 'above'
    res = adapter.adapt(y_D, sigma_D, obstacle, lay.initial())       # the MPC follows the chosen passage
    assert res.success and res.passage == 'above', res.reason
    assert path_quality.passage_side(arm.fk_positions(res.y), obstacle[0]) == 'above'
    w = lay.initial()
    w[lay.O[0].start + 2] = 100.0
    label, guide, scores = best_passage(arm, y_D, sigma_D, obstacle, w, lay)
    assert label.startswith('around') and scores[label] == max(scores.values())
    res = adapter.adapt(y_D, sigma_D, obstacle, w)
    assert res.success, res.reason
    assert res.passage == label and path_quality.passage_side(arm.fk_positions(res.y), obstacle[0]) == 'around'
    assert best_passage(arm, y_D, sigma_D, obstacle + [0.0, 0.0, 0.5, 0.0], w, lay) == (None, None, {})  # not in the way


def test_step_api_picks_up_new_obstacles_at_the_next_step(arm, adapter, imitation):
    y_D, sigma_D, P_D = imitation
    ctx = adapter.make_context(y_D, sigma_D, None)
    w = adapter.layout.initial()
    adapter.reset()
    y = y_D[0]
    obstacle = np.array([[*P_D[T // 2], 0.06]])
    for t in range(T):
        if t == 5:
            ctx = ctx.with_obstacles(obstacle)
        res = adapter.step((t, y), ctx, w)
        assert res.success, res.reason
        y = res.y_next
        if t >= 5:
            assert np.linalg.norm(arm.fk_position(y) - obstacle[0, :3]) >= 0.06 - 1e-6
    assert np.max(np.abs(y - y_D[-1])) <= 1e-9


def test_clearance_is_checked_against_the_obstacles_in_effect_at_each_step(arm, adapter, imitation):
    """An obstacle on the path for the first half, moved away by the update callback afterwards: the
    per-step check uses the obstacle of each step, so the reported clearance is that of the first
    half (about the safety margin), not the large one to the final obstacle position."""
    y_D, sigma_D, P_D = imitation
    on_path = np.array([[*P_D[16], 0.05]])                 # the first one the start posture clears
    far = np.array([[*(P_D[16] + [0.0, 0.0, 0.5]), 0.05]])
    res = adapter.adapt(y_D, sigma_D, on_path, update=lambda t, y: {'obstacles': far} if t == T // 2 else None)
    assert res.success, res.reason
    late = np.min(body_clearance(arm, res.y[T // 2 + 1:], far[0]))
    early = np.min(body_clearance(arm, res.y[:T // 2 + 1], on_path[0]))
    assert res.min_clearance[0] == pytest.approx(min(early, late), abs=1e-9)
    assert res.min_clearance[0] < 0.01 < late
    assert res.step_clearance.shape == (T + 1,) and np.all(res.step_clearance >= -1e-6)


@pytest.fixture(scope='module')
def ipopt_adapter(arm):
    return MPCAdapter(arm, real_time_iteration=False)


def test_real_time_iteration_gives_the_paths_of_ipopt(arm, adapter, ipopt_adapter, imitation):
    """After the first step (ipopt from rest) every step is one to three SQP steps from the previous solution,
    and the path is as good as ipopt's at every step (side, length, loops, deviation where nothing requires
    one) over the obstacle and around it."""
    y_D, sigma_D, P_D = imitation
    lay = adapter.layout
    w = lay.initial()
    w[lay.O[0].start + 1] = 30.0
    for obstacle, weights in ((np.array([[*P_D[T // 2] - [0.0, 0.0, 0.03], 0.05]]), w),
                              (np.array([[*P_D[T // 2], 0.06]]), lay.initial())):
        rti, ipopt = adapter.adapt(y_D, sigma_D, obstacle, weights), ipopt_adapter.adapt(y_D, sigma_D, obstacle, weights)
        assert rti.success and ipopt.success, (rti.reason, ipopt.reason)
        assert not rti.rti[0] and np.all(rti.rti[1:]) and not np.any(ipopt.rti)
        assert np.all(rti.step_clearance >= -1e-6)
        ours, theirs = (path_quality.summary(arm.fk_positions(r.y), P_D, obstacle) for r in (rti, ipopt))
        assert path_quality.passage_side(arm.fk_positions(rti.y), obstacle[0]) == \
            path_quality.passage_side(arm.fk_positions(ipopt.y), obstacle[0])
        assert ours['length_ratio'] <= theirs['length_ratio'] + 1e-3 and ours['backtracks'] == 0, (ours, theirs)
        assert ours['excess_deviation_m'] <= theirs['excess_deviation_m'] + 1e-3, (ours, theirs)
    assert np.max(np.abs(rti.cpu_times)) > 0 and rti.cpu_times.shape == rti.solve_times.shape


def test_a_real_time_iteration_that_fails_falls_back_to_ipopt(arm, adapter, ipopt_adapter, imitation, monkeypatch):
    """With no SQP step allowed, every RTI is refused and ipopt (warm-started from the previous solution,
    which the failed RTI leaves alone) gives the steps: ipopt's trajectory."""
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2], 0.06]])
    monkeypatch.setattr(mpc_adapter, 'RTI_MAX_ITERATIONS', 0)
    res = adapter.adapt(y_D, sigma_D, obstacle)
    assert res.success, res.reason
    assert not np.any(res.rti)
    assert np.max(np.abs(res.y - ipopt_adapter.adapt(y_D, sigma_D, obstacle).y)) < 1e-6


def test_execution_duration_respects_velocity_limits(arm, imitation):
    y_D = imitation[0]
    vmax = arm.velocity_limits
    assert execution_duration(y_D, vmax, nominal=6.0) == pytest.approx(max(
        6.0, T * np.max(np.abs(np.diff(y_D, axis=0)) / (0.8 * vmax))))
    fast = y_D.copy()
    fast[T // 2:] += 0.5                                 # a 0.5 rad jump in one step
    d = execution_duration(fast, vmax, nominal=6.0)
    assert d > 6.0 and np.all(np.abs(np.diff(fast, axis=0)) / (d / T) <= 0.8 * vmax + 1e-9)
    with pytest.raises(ValueError):
        execution_duration(y_D[:, :3], vmax)


def test_perceived_obstacles_are_grown_by_their_uncertainty(arm, adapter, imitation):
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2], 0.06]])
    grown = 0.06 + mpc_adapter.UNCERTAINTY_K * 0.01
    ctx = adapter.make_context(y_D, sigma_D, obstacle, perception_std=0.01)
    assert ctx.obstacles[0, 3] == pytest.approx(grown) and obstacle[0, 3] == 0.06
    assert ctx.with_obstacles(obstacle + [0.01, 0.0, 0.0, 0.0]).obstacles[0, 3] == pytest.approx(grown)
    res = adapter.adapt(y_D, sigma_D, obstacle, perception_std=0.01)
    assert res.success, res.reason
    assert np.min(body_clearance(arm, res.y, obstacle[0])) >= grown - 0.06 - 1e-6   # room for the error
    with pytest.raises(ValueError):
        adapter.make_context(y_D, sigma_D, obstacle, perception_std=-0.01)


def test_obstacle_on_the_target_is_reported_infeasible(adapter, imitation):
    y_D, sigma_D, P_D = imitation
    res = adapter.adapt(y_D, sigma_D, np.array([[*P_D[-1], 0.05]]))
    assert not res.success
    assert 'the goal posture' in res.reason and 'gripper' in res.reason and res.y.shape[0] < T + 1


def test_bad_inputs(adapter, imitation):
    y_D, sigma_D, P_D = imitation
    with pytest.raises(ValueError, match='Sigma_D'):
        adapter.adapt(y_D, sigma_D[:-1], None)
    with pytest.raises(ValueError, match='NaN'):
        adapter.adapt(np.where(np.eye(T + 1, 7) > 0, np.nan, y_D), sigma_D, None)
    with pytest.raises(ValueError, match='weight vector'):
        adapter.adapt(y_D, sigma_D, None, np.zeros(3))
    res = adapter.adapt(y_D, sigma_D, np.array([[*P_D[0], 0.05]]))
    assert not res.success and 'the start posture' in res.reason


def test_compiled_nlp_matches_the_virtual_machine_and_is_cached(arm, imitation, tmp_path):
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2], 0.05]])
    vm = MPCAdapter(arm, horizon=3, n_obstacles=1)
    compiled = MPCAdapter(arm, horizon=3, n_obstacles=1, compiled=True, cache_dir=str(tmp_path))
    assert compiled.compile_status.startswith('compiled'), compiled.compile_status
    a = vm.adapt(y_D, sigma_D, obstacle)
    b = compiled.adapt(y_D, sigma_D, obstacle)
    assert a.success and b.success, (a.reason, b.reason)
    assert np.max(np.abs(a.y - b.y)) < 1e-6
    again = MPCAdapter(arm, horizon=3, n_obstacles=1, compiled=True, cache_dir=str(tmp_path))
    assert again.compile_status.startswith('cached')


def test_the_signed_side_weight_chooses_left_or_right(arm, adapter, imitation):
    """Eq. 3.18's signed direction weight (w_side in [-100, 100]): with the same w_beside a positive w_side
    passes the obstacle on the left of the motion, a negative one on the right (passage choice and MPC)."""
    from manip_learning_ros.adaptation.reward_features import obstacle_lefts
    y_D, sigma_D, P_D = imitation
    obstacle = np.array([[*P_D[T // 2] - [0.0, 0.0, 0.03], 0.05]])
    left = obstacle_lefts(P_D, obstacle)[0]
    lay = adapter.layout
    for w_side, sign in ((40.0, 1.0), (-40.0, -1.0)):
        w = lay.initial()
        w[lay.O[0].start + 2], w[lay.O[0].start + 3] = 30.0, w_side
        res = adapter.adapt(y_D, sigma_D, obstacle, w)
        assert res.success, res.reason
        P = arm.fk_positions(res.y)
        assert res.passage == ('around left' if sign > 0 else 'around right')
        assert path_quality.passage_side(P, obstacle[0]) == 'around'
        across = (P[:, :2] - obstacle[0, :2]) @ left
        assert sign * across[np.argmin(np.linalg.norm(P[:, :2] - obstacle[0, :2], axis=1))] > 0.05


def test_more_sphere_slots_than_weight_slots_give_the_same_adaptation(arm, adapter, imitation):
    """n_spheres (mpc_adapter_node: 3 objects x 4 spheres): one object of 3 spheres in an NLP of 3 sphere
    slots under a layout of 1 object slot adapts exactly as the default adapter (3 slots of each) with the
    spheres grouped into slot 0 and the same learned weights; more spheres than weight slots are refused
    without groups."""
    y_D, sigma_D, P_D = imitation
    spheres = np.array([[*(P_D[T // 2] + [dx, 0.0, 0.0]), 0.04] for dx in (-0.03, 0.0, 0.03)])
    one = MPCAdapter(arm, n_obstacles=1, n_spheres=3)
    w1, w3 = one.layout.initial(), adapter.layout.initial()
    for name, value in (('beside', 40.0), ('side', -30.0)):
        w1[one.layout.obstacle(0, name)] = w3[adapter.layout.obstacle(0, name)] = value
    a = one.adapt(y_D, sigma_D, one.make_context(y_D, sigma_D, spheres, np.zeros(3, int)), w1)
    b = adapter.adapt(y_D, sigma_D, adapter.make_context(y_D, sigma_D, spheres, np.zeros(3, int)), w3)
    assert a.success and b.success, (a.reason, b.reason)
    assert a.passage == b.passage and np.allclose(a.y, b.y, atol=1e-9)
    with pytest.raises(ValueError, match='at most 1 obstacles'):
        one.adapt(y_D, sigma_D, spheres, w1)
    with pytest.raises(ValueError, match='fewer sphere slots'):
        MPCAdapter(arm, n_obstacles=3, n_spheres=2)


def test_the_generated_code_does_not_grow_with_the_horizon(arm, tmp_path):
    """The NLP is one function per horizon node mapped over the nodes (module docstring): its C code, what
    compiled=True gives gcc, grows by little from 11 to 22 nodes (1.07x; expanded over the nodes in SX it
    was 10.2 -> 20.9 MB, 2.05x)."""
    sizes = []
    for horizon in (11, 22):
        source = tmp_path / f'nlp_{horizon}.c'
        MPCAdapter(arm, horizon=horizon, n_obstacles=1)._generate_code(str(source))
        sizes.append(source.stat().st_size)
    assert sizes[1] < 1.2 * sizes[0], sizes


def test_over_a_tall_obstacle_the_path_is_the_taut_passage(arm, adapter, imitation):
    """Over an object that stands far above the imitation, the MPC follows the 'above' passage (its guide,
    the shortest way over the object for the gripper and fingers, feedback_trajectories.taut_lift) as its
    imitation terms' reference, within 1 % of its length and a few per cent of what the geometry allows
    (path_quality.taut_length_ratio); tracking the imitation it climbed in walls at the imitation's time."""
    from manip_learning_ros.adaptation.feedback_trajectories import gripper_lift
    y_D, sigma_D, P_D = imitation
    spheres = np.array([[*(P_D[T // 2, :2]), z, 0.05] for z in (P_D[T // 2, 2] - 0.02, P_D[T // 2, 2] + 0.05)])
    w = adapter.layout.initial()
    w[adapter.layout.obstacle(0, 'above')] = 40.0
    res = adapter.adapt(y_D, sigma_D, adapter.make_context(y_D, sigma_D, spheres, np.zeros(2, int)), w)
    assert res.success and res.passage == 'above', res.reason
    label, guide, _ = best_passage(arm, y_D, sigma_D, spheres, w, adapter.layout, groups=np.zeros(2, int))
    assert label == 'above'
    P = arm.fk_positions(res.y)
    assert path_quality.passage_side(P, spheres) == 'above'
    ratio = path_quality.length_ratio(P, P_D)
    assert ratio <= 1.01 * path_quality.length_ratio(arm.fk_positions(guide), P_D)
    assert ratio <= 1.06 * path_quality.taut_length_ratio(P_D, gripper_lift(arm, y_D, P_D, P_D, spheres, 1e-3))
    assert np.min(res.step_clearance) >= -1e-6


def test_around_a_tall_object_the_path_follows_the_guide_without_a_jump(arm, adapter, imitation):
    """Around an object the imitation passes through (a stack of spheres, a bottle), the MPC follows the
    'around' passage (passages.around_guide: the shortest way beside it for the hand and fingers) as its
    imitation terms' reference: progress along the imitation monotone, no step much longer than the
    imitation's, back within 3 cm of it where its whole arm is clear.  Tracking the imitation at its own
    time the path stalled in front of the object and jumped past it (evidence_ch3 bottle, 23-25 cm steps)."""
    y_D, sigma_D, P_D = imitation
    spheres = np.array([[*(P_D[T // 2, :2]), P_D[T // 2, 2] + dz, 0.05] for dz in (-0.12, -0.06, 0.0)])
    w = adapter.layout.initial()
    w[adapter.layout.obstacle(0, 'beside')], w[adapter.layout.obstacle(0, 'side')] = 60.0, 100.0
    res = adapter.adapt(y_D, sigma_D, adapter.make_context(y_D, sigma_D, spheres, np.zeros(3, int)), w)
    assert res.success and res.passage == 'around left', (res.passage, res.reason)
    P = arm.fk_positions(res.y)
    assert path_quality.passage_side(P, spheres) == 'around'
    steps, imitation_steps = (np.linalg.norm(np.diff(Q, axis=0), axis=1) for Q in (P, P_D))
    assert np.max(steps) <= 1.5 * np.max(imitation_steps), (np.max(steps), np.max(imitation_steps))
    assert path_quality.backtracks(P, P_D) == 0
    free = np.array([np.min(arm.body_clearance(q, spheres)) >= 0.05 for q in y_D])
    assert path_quality.deviation_where_free(P, P_D, free) <= 0.03
    assert path_quality.length_ratio(P, P_D) <= 1.3
    assert np.min(res.step_clearance) >= -1e-6
