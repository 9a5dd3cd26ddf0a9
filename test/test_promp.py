"""ProMP (thesis Sec. 3.4.1, Eqs. 3.1-3.5): fit, conditioning on start/target, variance, persistence."""
import json

import numpy as np
import pytest

from manip_learning_ros.paths import share_path
from manip_learning_ros.adaptation.promp import ProMP, basis_matrix, resample_demo
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos


@pytest.fixture(scope='module')
def demos():
    return load_demos(share_path('data', 'transfer_demos', 'train.json'))


@pytest.fixture(scope='module')
def held_out():
    return load_demos(share_path('data', 'transfer_demos', 'held_out.json'))


@pytest.fixture(scope='module')
def promp(demos):
    return ProMP().fit(demos)


def test_basis_is_normalised_and_resampling_keeps_endpoints(demos):
    phi = basis_matrix(10, np.linspace(0.0, 1.0, 201))
    assert phi.shape == (201, 10)
    assert np.allclose(phi.sum(axis=1), 1.0)
    d = demos[0]
    r = resample_demo(d['stamps'], d['positions'], 200)
    assert r.shape == (201, 7)
    assert np.allclose(r[0], d['positions'][0]) and np.allclose(r[-1], d['positions'][-1])


def test_weight_covariance_is_positive_definite_even_with_two_demos(demos):
    p = ProMP().fit(demos[:2])
    np.linalg.cholesky(p.sigma_w)
    assert p.mu_w.shape == (70,)


def test_conditioning_hits_start_and_target_and_shrinks_variance(promp, held_out):
    demo = held_out[0]
    y0, yT = demo['positions'][0], demo['positions'][-1]
    mean, var = promp.condition(y0, yT)
    assert mean.shape == (201, 7) and var.shape == (201, 7)
    assert np.max(np.abs(mean[0] - y0)) < 1e-4
    assert np.max(np.abs(mean[-1] - yT)) < 1e-4
    _, prior_var = promp.prior()
    assert np.all(var[0] < 0.01 * prior_var[0]) and np.all(var[-1] < 0.01 * prior_var[-1])
    assert np.all(var[100] > 10 * var[0])


def test_conditioned_mean_predicts_held_out_demo_better_than_prior(promp, held_out):
    prior_mean, _ = promp.prior()
    for demo in held_out:
        truth = resample_demo(demo['stamps'], demo['positions'], 200)
        mean, _ = promp.condition(truth[0], truth[-1])
        assert np.sqrt(np.mean((mean - truth) ** 2)) < 0.5 * np.sqrt(np.mean((prior_mean - truth) ** 2))


def test_fast_path_matches_full_eq_3_5(promp, held_out):
    y0, yT = held_out[1]['positions'][0], held_out[1]['positions'][-1]
    mean, var = promp.condition(y0, yT)
    mu, cov = promp.conditioned_weights(y0, yT)
    n = promp.n_basis
    full_mean = promp.phi @ mu.reshape(7, n).T
    full_var = np.stack([np.einsum('tn,nm,tm->t', promp.phi, cov[j * n:(j + 1) * n, j * n:(j + 1) * n],
                                   promp.phi) for j in range(7)], axis=1) + promp.sigma_y ** 2
    assert np.allclose(mean, full_mean, atol=1e-10)
    assert np.allclose(var, full_var, atol=1e-10)


def test_round_trip_through_json(promp, held_out):
    data = json.loads(json.dumps(promp.to_dict()))
    other = ProMP.from_dict(data)
    y0, yT = held_out[2]['positions'][0], held_out[2]['positions'][-1]
    for a, b in zip(promp.condition(y0, yT), other.condition(y0, yT)):
        assert np.allclose(a, b)


def test_bad_inputs_raise_value_error(promp, demos):
    with pytest.raises(ValueError, match='7 entries'):
        promp.condition(np.zeros(6), np.zeros(7))
    with pytest.raises(ValueError, match='NaN'):
        promp.condition(np.full(7, np.nan), np.zeros(7))
    with pytest.raises(ValueError, match='at least 2'):
        ProMP().fit(demos[:1])
    with pytest.raises(ValueError, match='positions must be'):
        ProMP(d=7).fit([(d['stamps'], d['positions'][:, :6]) for d in demos[:3]])
    with pytest.raises(ValueError, match='positions must be'):
        ProMP().fit([(d['stamps'], d['positions'][:, :6 + k % 2]) for k, d in enumerate(demos[:3])])
    with pytest.raises(ValueError, match='not trained'):
        ProMP().condition(np.zeros(7), np.zeros(7))
    bad = promp.to_dict()
    bad['sigma_w'] = (-np.eye(70)).tolist()
    with pytest.raises(ValueError, match='positive definite'):
        ProMP.from_dict(bad)


def test_dimension_comes_from_the_data():
    """A 2-D user needs no d=2: ProMP() takes the dimension from the first demonstration."""
    rng = np.random.default_rng(0)
    demos = []
    for _ in range(5):
        t = np.linspace(0.0, 2.0, 50)
        demos.append((t, np.stack([np.sin(t) + 0.01 * rng.standard_normal(50), t ** 2], 1)))
    p = ProMP(n_steps=50).fit(demos)
    mean, var = p.condition([0.0, 0.0], [1.0, 4.0])
    assert p.d == 2 and mean.shape == (51, 2) and var.shape == (51, 2)
    with pytest.raises(ValueError, match=r'\(N, 2\)'):
        ProMP(d=2).fit(demos + [(np.linspace(0, 1, 10), np.zeros((10, 3)))])


def test_condition_at_requested_phases_matches_the_grid(promp, held_out):
    """condition(..., phase=s) gives the conditioned mean and variance at any phases, equal to the grid's
    at the grid's own phases and in between an interpolation of it."""
    y0, yT = held_out[0]['positions'][0], held_out[0]['positions'][-1]
    mean, var = promp.condition(y0, yT, target_variance=1e-6)
    grid = np.linspace(0.0, 1.0, promp.n_steps + 1)
    at_mean, at_var = promp.condition(y0, yT, target_variance=1e-6, phase=grid[::10])
    assert np.allclose(at_mean, mean[::10], atol=1e-12) and np.allclose(at_var, var[::10], atol=1e-12)
    between = (grid[:-1] + grid[1:]) / 2
    mid_mean, _ = promp.condition(y0, yT, target_variance=1e-6, phase=between)
    assert np.abs(mid_mean - (mean[:-1] + mean[1:]) / 2).max() < 1e-3
    with pytest.raises(ValueError, match='phase'):
        promp.condition(y0, yT, phase=[0.5, 1.5])


def test_model_files_of_earlier_versions_still_load(promp):
    """Files written before the n_steps rename name it 'T'."""
    old = promp.to_dict()
    old['T'] = old.pop('n_steps')
    back = ProMP.from_dict(old)
    assert back.n_steps == promp.n_steps and np.allclose(back.condition(*promp.prior()[0][[0, -1]])[0],
                                                         promp.condition(*promp.prior()[0][[0, -1]])[0])
