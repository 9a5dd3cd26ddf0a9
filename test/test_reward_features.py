"""Reward features (thesis Eqs. 3.14-3.24): numpy == casadi, signs and the readings of Eqs. 3.17-3.20."""
import casadi as ca
import numpy as np
import pytest

from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.adaptation.reward_features import (BORDERS, D_MIN, SURFACE, WeightLayout, casadi_step_features,
                                                casadi_step_reward, check_obstacles, path_tangents, reward,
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
    assert lay.size == 7 + 1 + 3 * 4 + 2
    assert np.all(lay.lower[lay.D] == 1) and lay.lower[lay.C] == 1
    for sl in lay.O:
        assert lay.lower[sl.start] == 0 and np.all(lay.lower[sl.start + 1:sl.stop] == -100)
    assert lay.lower[lay.B] == 0 and lay.lower[lay.S] == 0 and np.all(lay.upper == 100)
    w = lay.initial()
    assert np.all(w[lay.D] == 30) and w[lay.C] == 10 and np.all(w[lay.E] == 0)
    assert np.allclose(lay.project(np.full(lay.size, -500.0)), lay.lower)
    with pytest.raises(ValueError):
        lay.project(np.zeros(5))


def test_numpy_features_equal_casadi_step_sums(arm, scene):
    y, y_D, sigma, obstacles = scene
    lay = WeightLayout()
    phi = trajectory_features(y, y_D, sigma, obstacles, arm, lay)
    qs, qp, qd, ev = (ca.SX.sym(n, 7) for n in ('y', 'yp', 'yd', 'ev'))
    pd, vd = ca.SX.sym('pd', 3), ca.SX.sym('vd', 3)
    obs = ca.SX.sym('obs', 3, 4)
    w = ca.SX.sym('w', lay.size)
    fk = arm.casadi_fk_function()
    feat = ca.Function('f', [qs, qp, qd, ev, pd, vd, obs],
                       [casadi_step_features(qs, qp, qd, ev, fk(qs), pd, obs, lay, vd)])
    rew = ca.Function('r', [qs, qp, qd, ev, pd, vd, obs, w],
                      [casadi_step_reward(qs, qp, qd, ev, fk(qs), pd, obs, w, lay, vd)])
    P_D = arm.fk_positions(y_D)
    V_D = path_tangents(P_D)
    total = np.zeros(lay.size)
    wv = np.random.default_rng(2).uniform(lay.lower, lay.upper)
    for t in range(y.shape[0]):
        step = np.array(feat(y[t], y[t - 1] if t else y[t], y_D[t], np.exp(-sigma[t]), P_D[t], V_D[t],
                             obstacles)).ravel()
        assert float(rew(y[t], y[t - 1] if t else y[t], y_D[t], np.exp(-sigma[t]), P_D[t], V_D[t], obstacles,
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
    assert np.all(phi[lay.E][:12] == 0)          # no obstacles -> empty slots have zero features
    same = trajectory_features(y_D, y_D, sigma, None, arm, lay)
    assert np.allclose(same[lay.D], 0)


def test_deviation_feature_points_from_imitation_to_adapted(arm, scene):
    """Going above the imitation near an obstacle gives a positive z deviation feature (Eq. 3.18), in
    units of DEVIATION_SCALE, with the decay exp(-||E(y_D) - O||^2 / d^2) evaluated on the imitation, and
    perpendicular to the imitation path."""
    from manip_learning_ros.adaptation.reward_features import DEVIATION_SCALE
    _, y_D, sigma, _ = scene
    lay = WeightLayout()
    T = y_D.shape[0] - 1
    P_D = np.c_[np.linspace(0.5, 0.8, T + 1), np.full(T + 1, 0.3), np.full(T + 1, 0.1)]   # straight along x
    P = P_D + np.array([0.0, 0.0, 0.05])
    obstacle = np.array([[*P_D[15], 0.05]])
    phi = trajectory_features(y_D, y_D, sigma, obstacle, arm, lay, p=P, p_D=P_D)
    dist_f, dx, dy, dz = phi[lay.O[0]]
    assert dz > 0 and abs(dx) < 1e-12 and abs(dy) < 1e-12 and dist_f > 0
    decay = np.exp(-np.linalg.norm(P_D - P_D[15], axis=1) ** 2 / 0.05 ** 2)
    assert dz == pytest.approx(np.sum(0.05 / DEVIATION_SCALE * decay))
    ahead = trajectory_features(y_D, y_D, sigma, obstacle, arm, lay, p=P_D + [0.02, 0.0, 0.0], p_D=P_D)
    assert np.allclose(ahead[lay.O[0]][1:], 0.0, atol=1e-12)     # running ahead along the path: no deviation


def test_deviation_decay_is_local_and_does_not_depend_on_the_adapted_point():
    """Decay 37 % where the imitation is one radius from the obstacle, 1.8 % at two radii; moving the
    adapted point toward the obstacle does not increase it (no pull onto the obstacle)."""
    from manip_learning_ros.adaptation.reward_features import DEVIATION_SCALE, NUMPY_OPS, obstacle_step
    centre, r = np.zeros(3), 0.1
    p_D = np.array([[r, 0.0, 0.0], [2 * r, 0.0, 0.0]])
    p = p_D + [0.0, 0.05, 0.0]
    _, _, dev, _ = obstacle_step(NUMPY_OPS, p, p_D, centre, r)
    assert dev == pytest.approx(0.05 / DEVIATION_SCALE * np.exp([-1.0, -4.0]))
    _, _, closer, _ = obstacle_step(NUMPY_OPS, p * [0.5, 1.0, 1.0], p_D, centre, r)
    assert closer == pytest.approx(dev)


def test_learning_rates_scale_the_accumulating_features():
    lay = WeightLayout()
    eta = lay.learning_rates(201)
    assert np.allclose(eta[lay.D], 1 / 201) and eta[lay.C] == pytest.approx(1 / 200)
    assert eta[lay.B] == pytest.approx(1 / 201) and eta[lay.S] == pytest.approx(1 / 201)
    assert all(np.all(eta[sl] == 1.0) for sl in lay.O)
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
