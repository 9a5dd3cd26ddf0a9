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


def stamps(y, dt=DT):
    return np.arange(len(y)) * dt


def test_reproduces_demonstration():
    y = demo()
    dmp = DMP(3).imitate(stamps(y), y)
    t, gen, vel = dmp.rollout()
    assert gen.shape == y.shape and t[-1] == pytest.approx(2.0)
    assert np.abs(gen - y).max() < 2e-3
    assert np.allclose(gen[0], y[0])
    assert np.abs(vel[0] - np.gradient(y, DT, axis=0, edge_order=2)[0]).max() < 1e-9


def test_exact_integration_matches_ode_solver():
    dmp = DMP(3).imitate(stamps(demo()), demo())
    t, gen, _ = dmp.rollout()

    def rhs(tc, z):
        f = dmp.forcing(np.array([np.exp(-dmp.alpha_x * tc / dmp.tau)]))[0]
        return np.r_[z[3:] / dmp.tau, (dmp.alpha_v * (dmp.beta_v * (dmp.goal - z[:3]) - z[3:]) + f) / dmp.tau]
    sol = solve_ivp(rhs, [0.0, dmp.tau], np.r_[dmp.y0, dmp.v0], t_eval=t, rtol=1e-10, atol=1e-12)
    assert np.abs(sol.y[:3].T - gen).max() < 5e-4


def test_converges_to_new_goal_and_start():
    y = demo()
    dmp = DMP(3).imitate(stamps(y), y)
    start, goal = y[0] + [0.05, -0.02, 0.0], y[-1] + [0.1, 0.1, -0.05]
    _, gen, _ = dmp.rollout(y0=start, goal=goal)
    assert np.allclose(gen[0], start)
    assert np.linalg.norm(gen[-1] - goal) < 2e-3
    # the shape is kept: the deviation from the demonstration stays smooth and bounded by the offsets
    assert np.abs(gen - y).max() < 0.2


def test_time_scaling():
    y = demo()
    dmp = DMP(3).imitate(stamps(y), y)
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
    dmp = DMP(3).imitate(stamps(y), y)
    _, gen, _ = dmp.rollout()
    err = np.sum((gen - y) ** 2)
    assert segment_fit_error(y) == pytest.approx(err, rel=1e-9)
    assert DMP(3).imitate(stamps(y, 0.01), y).rollout()[1] == pytest.approx(gen)


def test_forcing_basis_normalised():
    x = np.exp(-4.0 * np.linspace(0, 1, 50))
    phi = forcing_basis(x, 30, 4.0)
    assert phi.shape == (50, 30)
    assert np.allclose(phi.sum(axis=1), x)


def test_dict_round_trip():
    dmp = DMP(3).imitate(stamps(demo()), demo())
    back = DMP.from_dict(dmp.to_dict())
    assert np.allclose(back.rollout()[1], dmp.rollout()[1])
    bad = dmp.to_dict()
    bad['weights'] = bad['weights'][:-1]
    with pytest.raises(ValueError):
        DMP.from_dict(bad)


def test_bad_input():
    y = demo()
    with pytest.raises(ValueError):
        DMP(3).imitate(stamps(np.where(np.arange(len(y))[:, None] == 5, np.nan, y), DT), np.where(np.arange(len(y))[:, None] == 5, np.nan, y))
    with pytest.raises(ValueError):
        DMP(3).imitate(stamps(y[:2], DT), y[:2])
    with pytest.raises(ValueError):
        DMP(2).imitate(stamps(y), y)
    with pytest.raises(ValueError):
        DMP(3).imitate(stamps(y, -1.0), y)
    with pytest.raises(ValueError, match='strictly increasing'):
        DMP(3).imitate(np.r_[stamps(y)[:10], stamps(y)[9:-1]], y)
    with pytest.raises(ValueError):
        DMP(3).rollout()
    dmp = DMP(3).imitate(stamps(y), y)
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


def test_non_uniform_stamps_are_resampled_not_taken_as_uniform():
    """A demonstration sampled unevenly (a tracker that drops and bunches frames) is learned on its real time
    axis: the same motion sampled uniformly and non-uniformly gives the same rollout."""
    duration = 2.0
    rng = np.random.default_rng(3)
    uniform = np.linspace(0.0, duration, 61)
    jitter = np.sort(np.r_[0.0, rng.uniform(0.0, duration, 59), duration])

    def motion(t):
        s = t / duration
        return np.stack([0.3 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5), 0.1 * np.sin(2 * np.pi * s)], 1)
    reference = DMP().imitate(uniform, motion(uniform)).rollout()[1]
    uneven = DMP().imitate(jitter, motion(jitter))
    assert uneven.tau == pytest.approx(duration)
    assert np.abs(uneven.rollout()[1] - reference).max() < 5e-3
    # taking the uneven samples as uniform (the old behaviour) distorts the path by centimetres
    wrong = DMP().imitate(uniform, motion(jitter)).rollout()[1]
    assert np.abs(wrong - reference).max() > 1e-2


def test_n_dims_is_taken_from_the_data():
    y = demo()[:, :2]
    dmp = DMP().imitate(stamps(y), y)
    assert dmp.n_dims == 2 and dmp.rollout()[1].shape == y.shape
    with pytest.raises(ValueError, match='dimensions'):
        dmp.imitate(stamps(demo()), demo())


@pytest.mark.parametrize('tau, dt', [(1.0, 0.3), (2.0, 1.0 / 30.0), (0.7, 0.25), (3.0, 0.5)])
def test_rollout_ends_at_tau_on_the_goal(tau, dt):
    """The last sample is at t = tau whatever dt: rollout(tau=1.0, dt=0.3) used to stop at t = 0.9."""
    y = demo()
    dmp = DMP().imitate(stamps(y), y)
    goal = y[-1] + [0.05, 0.0, -0.02]
    t, gen, _ = dmp.rollout(goal=goal, tau=tau, dt=dt)
    assert t[0] == 0.0 and t[-1] == pytest.approx(tau, abs=1e-12)
    assert np.all(np.diff(t) <= dt + 1e-12)
    assert np.linalg.norm(gen[-1] - goal) < 1e-3


def test_a_new_start_starts_at_rest_unless_told():
    y = demo()
    dmp = DMP().imitate(stamps(y), y)
    demo_v0 = dmp.rollout()[2][0]
    assert np.linalg.norm(demo_v0) > 0.01               # the demonstration starts moving
    assert np.allclose(dmp.rollout(y0=y[0] + 0.05)[2][0], 0.0)
    assert np.allclose(dmp.rollout(y0=y[0] + 0.05, yd0=demo_v0)[2][0], demo_v0)
