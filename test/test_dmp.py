"""DMP of thesis Sec. 2.3.2 (Eqs. 2.1-2.5): imitation, new goals, time scaling, exact integration."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from manip_learning_ros.demonstration.dmp import DMP, forcing_basis, segment_fit_error

DT = 1.0 / 30.0


def demo(duration=2.0, dt=DT):
    t = np.arange(0.0, duration + 1e-9, dt)
    s = t / t[-1]
    mj = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    return np.stack([0.3 * mj, 0.1 * np.sin(2 * np.pi * s), 0.05 * mj + 0.02 * np.sin(6 * np.pi * s)], 1)


def test_reproduces_demonstration():
    y = demo()
    dmp = DMP(3).imitate(y, DT)
    t, gen, vel = dmp.rollout()
    assert gen.shape == y.shape and t[-1] == pytest.approx(2.0)
    assert np.abs(gen - y).max() < 2e-3
    assert np.allclose(gen[0], y[0])
    assert np.abs(vel[0] - np.gradient(y, DT, axis=0, edge_order=2)[0]).max() < 1e-9


def test_exact_integration_matches_ode_solver():
    dmp = DMP(3).imitate(demo(), DT)
    t, gen, _ = dmp.rollout()

    def rhs(tc, z):
        f = dmp.forcing(np.array([np.exp(-dmp.alpha_x * tc / dmp.tau)]))[0]
        return np.r_[z[3:] / dmp.tau, (dmp.alpha_v * (dmp.beta_v * (dmp.goal - z[:3]) - z[3:]) + f) / dmp.tau]
    sol = solve_ivp(rhs, [0.0, dmp.tau], np.r_[dmp.y0, dmp.v0], t_eval=t, rtol=1e-10, atol=1e-12)
    assert np.abs(sol.y[:3].T - gen).max() < 5e-4


def test_converges_to_new_goal_and_start():
    y = demo()
    dmp = DMP(3).imitate(y, DT)
    start, goal = y[0] + [0.05, -0.02, 0.0], y[-1] + [0.1, 0.1, -0.05]
    _, gen, _ = dmp.rollout(y0=start, goal=goal)
    assert np.allclose(gen[0], start)
    assert np.linalg.norm(gen[-1] - goal) < 2e-3
    # the shape is kept: the deviation from the demonstration stays smooth and bounded by the offsets
    assert np.abs(gen - y).max() < 0.2


def test_time_scaling():
    y = demo()
    dmp = DMP(3).imitate(y, DT)
    _, base, _ = dmp.rollout()
    t2, slow, vel2 = dmp.rollout(tau=2 * dmp.tau, dt=2 * DT)
    assert np.allclose(slow, base, atol=1e-12)        # dimensionless: identical samples
    t3, slow_fine, _ = dmp.rollout(tau=2 * dmp.tau)   # twice as long at the demo rate
    assert len(t3) == 2 * len(base) - 1
    assert np.abs(slow_fine[::2] - base).max() < 1e-3
    _, _, vel = dmp.rollout()
    assert np.allclose(vel2, vel / 2.0, atol=1e-12)


def test_segment_fit_error_is_rollout_error_and_dt_free():
    y = demo()
    dmp = DMP(3).imitate(y, DT)
    _, gen, _ = dmp.rollout()
    err = np.sum((gen - y) ** 2)
    assert segment_fit_error(y) == pytest.approx(err, rel=1e-9)
    assert DMP(3).imitate(y, 0.01).rollout()[1] == pytest.approx(gen)


def test_forcing_basis_normalised():
    x = np.exp(-4.0 * np.linspace(0, 1, 50))
    phi = forcing_basis(x, 30, 4.0)
    assert phi.shape == (50, 30)
    assert np.allclose(phi.sum(axis=1), x)


def test_dict_round_trip():
    dmp = DMP(3).imitate(demo(), DT)
    back = DMP.from_dict(dmp.to_dict())
    assert np.allclose(back.rollout()[1], dmp.rollout()[1])
    bad = dmp.to_dict()
    bad['weights'] = bad['weights'][:-1]
    with pytest.raises(ValueError):
        DMP.from_dict(bad)


def test_bad_input():
    y = demo()
    with pytest.raises(ValueError):
        DMP(3).imitate(np.where(np.arange(len(y))[:, None] == 5, np.nan, y), DT)
    with pytest.raises(ValueError):
        DMP(3).imitate(y[:2], DT)
    with pytest.raises(ValueError):
        DMP(2).imitate(y, DT)
    with pytest.raises(ValueError):
        DMP(3).imitate(y, -1.0)
    with pytest.raises(ValueError):
        DMP(3).rollout()
    dmp = DMP(3).imitate(y, DT)
    with pytest.raises(ValueError):
        dmp.rollout(goal=[1.0, 2.0])
    with pytest.raises(ValueError):
        dmp.rollout(tau=0.0)


def test_closed_form_discretisation_matches_matrix_exponential():
    from manip_learning_ros.demonstration.dmp import _discrete_system
    for step in (1e-4, 1.0 / 1799, 0.05, 0.5):
        closed = _discrete_system(step, 25.0, 6.25)
        general = _discrete_system(step, 25.0, 6.25 * (1 + 1e-10))   # expm path
        for a, b in zip(closed, general):
            assert np.allclose(a, b, rtol=1e-7, atol=1e-12)
