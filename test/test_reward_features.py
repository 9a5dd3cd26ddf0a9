"""Reward features (thesis Eqs. 3.14-3.24): numpy == casadi, signs and the readings of Eqs. 3.17-3.20."""
import casadi as ca
import numpy as np
import pytest

from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.adaptation.reward_features import (BORDERS, D_MIN, ETA_OBSTACLE, SURFACE, WeightLayout, casadi_step_features,
                                                casadi_step_reward, check_obstacles, obstacle_lefts, reward,
                                                trajectory_features)


@pytest.fixture(scope='module')
def arm():
    return BaxterArm()


@pytest.fixture(scope='module')
def scene(arm):
    rng = np.random.default_rng(1)
    T = 30
    q0 = np.array([-0.9, -1.0, 0.6, 1.8, -0.4, 0.9, -2.5])
    y_D = q0 + np.linspace(0, 1, T + 1)[:, None] * np.array([-0.3, 0.2, 0.0, -0.3, 0.1, 0.1, 0.0])
    y = y_D + 0.05 * np.sin(np.linspace(0, np.pi, T + 1))[:, None] * rng.normal(size=7)
    sigma = rng.uniform(0.0, 0.5, y.shape)
    P = arm.fk_positions(y_D)
    obstacles = np.array([[*P[10] + [0.02, 0.0, 0.0], 0.05], [*P[20] + [0.0, 0.03, 0.0], 0.08],
                          [*P[25] + [0.0, 0.0, -0.05], 0.1]])
    return y, y_D, sigma, obstacles


def test_layout_bounds_match_the_feasible_set_of_sec_3_5_2():
    lay = WeightLayout()
    assert lay.size == 7 + 1 + 1 + 3 * 4 + 2
    assert np.all(lay.lower[lay.D] == 1) and lay.lower[lay.C] == 1
    # w_clear, w_above in [0, 100], the last two (w_beside, w_side) in [-100, 100] (Sec. 3.5.2)
    assert all(np.all(lay.lower[sl][:2] == 0) and np.all(lay.lower[sl][2:] == -100) for sl in lay.O)
    assert [lay.names()[sl][3] for sl in lay.O] == ['w_O0_side', 'w_O1_side', 'w_O2_side']
    assert lay.lower[lay.B] == 0 and lay.lower[lay.S] == 0 and np.all(lay.upper == 100)
    w = lay.initial()
    assert np.all(w[lay.D] == 30) and w[lay.C] == 10 and w[lay.P] == 50
    assert all(np.all(w[sl] == 0) for sl in lay.O) and w[lay.B] == 0 and w[lay.S] == 0
    assert np.allclose(lay.project(np.full(lay.size, -500.0)), lay.lower)
    with pytest.raises(ValueError):
        lay.project(np.zeros(5))


def test_numpy_features_equal_casadi_step_sums(arm, scene):
    y, y_D, sigma, obstacles = scene
    lay = WeightLayout()
    phi = trajectory_features(y, y_D, sigma, obstacles, arm, lay)
    qs, qp, qd, ev = (ca.SX.sym(n, 7) for n in ('y', 'yp', 'yd', 'ev'))
    pd = ca.SX.sym('pd', 3)
    obs = ca.SX.sym('obs', 3, 6)
    w = ca.SX.sym('w', lay.size)
    P_D = arm.fk_positions(y_D)
    obstacles = np.c_[obstacles, obstacle_lefts(P_D, obstacles)]
    fk = arm.casadi_fk_function()
    feat = ca.Function('f', [qs, qp, qd, ev, pd, obs], [casadi_step_features(qs, qp, qd, ev, fk(qs), pd, obs, lay)])
    rew = ca.Function('r', [qs, qp, qd, ev, pd, obs, w], [casadi_step_reward(qs, qp, qd, ev, fk(qs), pd, obs, w, lay)])
    total = np.zeros(lay.size)
    wv = np.random.default_rng(2).uniform(lay.lower, lay.upper)
    for t in range(y.shape[0]):
        step = np.array(feat(y[t], y[t - 1] if t else y[t], y_D[t], np.exp(-sigma[t]), P_D[t], obstacles)).ravel()
        assert float(rew(y[t], y[t - 1] if t else y[t], y_D[t], np.exp(-sigma[t]), P_D[t], obstacles,
                         wv)) == pytest.approx(wv @ step, rel=1e-9, abs=1e-9)
        total += step
    assert np.allclose(total, phi, rtol=1e-9, atol=1e-12)
    assert reward(wv, phi) == pytest.approx(wv @ phi)


def test_imitation_and_control_features_follow_eqs_3_22_3_23(arm, scene):
    y, y_D, sigma, _ = scene
    lay = WeightLayout()
    phi = trajectory_features(y, y_D, sigma, None, arm, lay)
    assert np.allclose(phi[lay.D], -np.sum((y - y_D) ** 2 * np.exp(-sigma), axis=0))
    assert phi[lay.C] == pytest.approx(-np.sum(np.diff(y, axis=0) ** 2))
    assert all(np.all(phi[sl] == 0) for sl in lay.O)          # no obstacles -> empty slots have zero features
    P, P_D = arm.fk_positions(y), arm.fk_positions(y_D)
    assert phi[lay.P] == pytest.approx(-np.sum((P - P_D) ** 2) / 0.25 ** 2)
    same = trajectory_features(y_D, y_D, sigma, None, arm, lay)
    assert np.allclose(same[lay.D], 0) and same[lay.P] == 0


LEFT = (0.0, 1.0)   # motion along +x: its left is +y


def test_side_features_are_zero_once_that_side_is_clear():
    """Eq. 3.18 as read in reward_features: [clear, above, beside] are the soft shortfalls from CLEARANCE
    past the sphere, its top and its vertical cylinder, windowed on the imitation's distance."""
    from manip_learning_ros.adaptation.reward_features import CLEARANCE, NUMPY_OPS, OBSTACLE_SCALE, obstacle_step
    centre, r = np.zeros(3), 0.1
    p_D = np.zeros((1, 3))                                   # imitation through the centre: window 1 / OBSTACLE_SCALE
    over = np.array([[0.0, 0.0, r + CLEARANCE + 0.05]])
    beside = np.array([[r + CLEARANCE + 0.05, 0.0, 0.0]])
    low_beside = np.array([[0.0, r + CLEARANCE + 0.05, -0.05]])
    c, a, b = (float(v[0]) for v in obstacle_step(NUMPY_OPS, over, p_D, centre, r, LEFT)[:3])
    assert abs(c) < 1e-3 and abs(a) < 1e-3
    assert b == pytest.approx(-(r + CLEARANCE) / OBSTACLE_SCALE, abs=1e-3)   # right over the centre: not beside
    c, a, b = (float(v[0]) for v in obstacle_step(NUMPY_OPS, beside, p_D, centre, r, LEFT)[:3])
    assert abs(c) < 1e-3 and abs(b) < 1e-3
    assert a == pytest.approx(-(r + CLEARANCE) / OBSTACLE_SCALE, abs=1e-3)   # at the centre's height: not above
    _, a, b = (float(v[0]) for v in obstacle_step(NUMPY_OPS, low_beside, p_D, centre, r, LEFT)[:3])
    assert abs(b) < 1e-3 and a == pytest.approx(-(r + CLEARANCE + 0.05) / OBSTACLE_SCALE, abs=1e-3)
    farther = over + [0.0, 0.0, 0.3]                         # nothing gained by going farther than needed
    assert np.allclose(obstacle_step(NUMPY_OPS, farther, p_D, centre, r, LEFT)[1], 0.0, atol=1e-3)


def test_signed_side_feature_tells_left_from_right():
    """The fourth obstacle feature (Eq. 3.18's deviation direction, weight in [-100, 100]): + (r + CLEARANCE)
    beside the obstacle on the left of the motion, - on the right, 0 over it, flat beyond."""
    from manip_learning_ros.adaptation.reward_features import CLEARANCE, NUMPY_OPS, OBSTACLE_SCALE, obstacle_step
    centre, r = np.zeros(3), 0.1
    p_D = np.zeros((4, 3))
    p = np.array([[0.0, r + CLEARANCE + 0.05, -0.05], [0.0, -(r + CLEARANCE + 0.05), -0.05],
                  [0.0, 0.0, r + CLEARANCE + 0.05], [0.0, r + CLEARANCE + 0.3, -0.05]])
    side = obstacle_step(NUMPY_OPS, p, p_D, centre, r, LEFT)[3] * OBSTACLE_SCALE
    assert side == pytest.approx([r + CLEARANCE, -(r + CLEARANCE), 0.0, r + CLEARANCE], abs=2e-3)   # gate rounding
    assert obstacle_step(NUMPY_OPS, p, p_D, centre, r, (0.0, -1.0))[3] * OBSTACLE_SCALE == \
        pytest.approx(-side, abs=1e-9)                         # the other way along: the sides swap
    # the direction is the left of the imitation where it passes closest to each obstacle
    path = np.c_[np.linspace(0.0, 1.0, 11), np.zeros(11), np.zeros(11)]
    assert obstacle_lefts(path, [[0.5, 0.0, 0.0, 0.1]])[0] == pytest.approx([0.0, 1.0])
    assert obstacle_lefts(path[::-1], [[0.5, 0.0, 0.0, 0.1]])[0] == pytest.approx([0.0, -1.0])


def test_side_window_is_local_on_the_imitation():
    """Window 1 while the imitation is inside the obstacle, 61 % WINDOW outside its surface, 1 % at 3 WINDOW."""
    from manip_learning_ros.adaptation.reward_features import NUMPY_OPS, WINDOW, obstacle_step
    centre, r = np.zeros(3), 0.1
    p_D = np.array([[0.0, 0.0, 0.0], [0.9 * r, 0.0, 0.0], [r + WINDOW, 0.0, 0.0], [r + 3 * WINDOW, 0.0, 0.0]])
    p = np.zeros((4, 3))                                    # deep inside: shortfall r + CLEARANCE for 'clear'
    clear = obstacle_step(NUMPY_OPS, p, p_D, centre, r, LEFT)[0]
    window = clear / clear[0]
    assert window == pytest.approx([1.0, 1.0, np.exp(-0.5), np.exp(-4.5)], rel=1e-6)
    assert window[-1] < 0.012


def test_learning_rates_scale_the_accumulating_features():
    lay = WeightLayout()
    eta = lay.learning_rates(201)
    assert np.allclose(eta[lay.D], 1 / 201) and eta[lay.C] == pytest.approx(1 / 200)
    assert eta[lay.B] == pytest.approx(1 / 201) and eta[lay.S] == pytest.approx(1 / 201)
    assert eta[lay.P] == pytest.approx(1 / 201)
    assert all(np.all(eta[sl] == ETA_OBSTACLE) for sl in lay.O)
    with pytest.raises(ValueError):
        lay.learning_rates(1)


def test_border_and_surface_features(arm, scene):
    _, y_D, sigma, _ = scene
    lay = WeightLayout()
    P = np.tile([0.7, 0.8, 0.2], (y_D.shape[0], 1))       # on the left border plane, 0.3 m above S
    phi = trajectory_features(y_D, y_D, sigma, None, arm, lay, p=P, p_D=P)
    per_step_b = 1.0 + np.exp(-(0.8 - BORDERS[1, 1]) ** 2 / D_MIN)
    assert phi[lay.B] == pytest.approx(-y_D.shape[0] * per_step_b)
    assert phi[lay.S] == pytest.approx(-y_D.shape[0] * (0.2 - SURFACE[2]) ** 2)


def test_bad_inputs(arm, scene):
    y, y_D, sigma, obstacles = scene
    with pytest.raises(ValueError, match='trajectory must be'):
        trajectory_features(y[:, :6], y_D, sigma, None, arm)
    with pytest.raises(ValueError, match='NaN'):
        trajectory_features(np.where(np.eye(31, 7) > 0, np.nan, y), y_D, sigma, None, arm)
    with pytest.raises(ValueError, match='at most 3'):
        check_obstacles(np.vstack([obstacles, obstacles]))
    with pytest.raises(ValueError, match='radii'):
        check_obstacles([[0, 0, 0, 0.0]])


def test_step_reward_has_finite_derivatives_where_the_imitation_meets_the_centre(arm):
    """ipopt's multipliers need d f_t / d E(y_D): finite also where an imitation sample lies on an obstacle's
    centre (bench_ch3 puts one there; sqrt(0) gave NaN before)."""
    lay = WeightLayout()
    w = lay.initial()
    w[lay.O[0]] = [10.0, 10.0, 10.0, 10.0]
    q, pd, obs = ca.SX.sym('q', 7), ca.SX.sym('pd', 3), ca.SX.sym('obs', 3, 6)
    f = casadi_step_reward(q, q, q, ca.DM.ones(7), arm.casadi_fk_function()(q), pd, obs, ca.DM(w), lay)
    grad = ca.Function('g', [q, pd, obs], [ca.gradient(f, pd), ca.gradient(f, q)])
    q0 = np.array([-0.9, -1.0, 0.6, 1.8, -0.4, 0.9, -2.5])
    centre = arm.fk_position(q0) + [0.0, 0.0, -0.02]
    obstacles = np.array([[*centre, 0.05, 0.0, 1.0], [10.0, 10.0, 10.0, 1.0, 1.0, 0.0], [10.0, 10.0, 10.0, 1.0, 1.0, 0.0]])
    for g in grad(q0, centre, obstacles):
        assert np.all(np.isfinite(np.array(g)))
