import io
import os
import subprocess
import sys

import numpy as np
import pytest

from manip_learning_ros import storage
from manip_learning_ros.paths import share_path
from manip_learning_ros.sequential.task_model import load_task
from manip_learning_ros.storage import atomic_write_json, read_json
from manip_learning_ros.sequential.subgoal_learning import (SubgoalPolicy, _runner, fit_policy, improve,
                                                            learn_policy, learn_state, probability_weights,
                                                            sample_subgoals, state_explained, update_mean)


def test_probability_weights_eq_4_10():
    J = np.array([[1.0, 5.0], [2.0, 1.0], [12.0, 3.0]])
    P = probability_weights(J, 1.0)
    assert np.allclose(P.sum(axis=0), 1.0)
    assert np.argmax(P[:, 0]) == 0 and np.argmax(P[:, 1]) == 1
    e = np.exp(-J[:, 0])
    assert np.allclose(P[:, 0], e / e.sum())
    flat = probability_weights(J, 100.0)
    assert np.all(flat.max(axis=0) < P.max(axis=0))  # higher temperature, flatter weights
    with pytest.raises(ValueError):
        probability_weights(J, 0.0)
    with pytest.raises(ValueError):
        probability_weights([[np.nan]], 1.0)


def test_mean_update_uses_each_primitives_sequential_cost():
    G = np.array([[0.0, 1.0], [1.0, 0.0]])
    # primitive 0: sample 1 cheaper; primitive 1: sample 0 cheaper
    J = np.array([[20.0, 0.0], [0.0, 20.0]])
    mu = update_mean(G, J, 1.0)
    assert mu[0] == pytest.approx(1.0, abs=1e-6) and mu[1] == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(ValueError):
        update_mean(G, J[:, :1], 1.0)


def window_episode(target, window, w_T=10.0, w_c=0.1):
    """A synthetic sequential task of two primitives: the episode succeeds when every subgoal lies within
    `window` of `target`; a primitive costs w_c (1 + its squared miss) when it succeeds, w_T when it or an
    earlier one fails (as in episodes.EpisodeRunner: the episode stops at the first failure)."""
    def episode(g):
        miss = np.abs(np.asarray(g) - target) / window
        ok = miss < 1.0
        failed = np.cumsum(~ok) > 0
        costs = np.where(failed, w_T, w_c * (1.0 + miss ** 2))
        return np.cumsum(costs[::-1])[::-1], bool(ok.all()), '' if ok.all() else 'outside the window'
    return episode


def test_the_inner_loop_lowers_the_cost_of_the_mean_and_of_the_samples():
    """Algorithm 3's inner loop (improve) on the synthetic window task, the mean starting outside the
    window (its rollout fails): over 20 seeds the update of eq. 4.11 carries the mean into the window within
    4 iterations of K = 10 (its noise-free rollout succeeds), and the mean cost of the sampled episodes falls
    from the first to the last iteration. Weights that ignored the costs (a random walk of the mean) or
    pointed away from the cheap samples fail this."""
    target, window = np.array([0.3, -0.2]), np.array([0.25, 0.25])
    episode = window_episode(target, window)
    bounds = np.array([[-1.0, 1.0], [-1.0, 1.0]])
    first, last, final_ok = [], [], []
    for seed in range(20):
        mu, history, final = improve(episode, [0.0, 0.0], [0.12, 0.12], bounds, iterations=4, k=10, lam=1.0,
                                     rng=np.random.default_rng(seed), evaluate_mean=True)
        assert history[0]['mean_rollout']['success'] is False and len(history) == 4
        first.append(np.mean(np.array(history[0]['sequential_costs'])[:, 0]))
        last.append(np.mean(np.array(history[-1]['sequential_costs'])[:, 0]))
        final_ok.append(final['success'])
        assert np.allclose(final['sequential_costs'], episode(mu)[0])
    assert np.mean(final_ok) >= 0.9
    assert np.mean(last) < 0.5 * np.mean(first)
    _, history, final = improve(episode, [0.0, 0.0], [0.12, 0.12], bounds, iterations=1, k=4,
                                rng=np.random.default_rng(0))
    assert final is None and 'mean_rollout' not in history[0]


def test_sampling_respects_bounds():
    task = load_task('microwave')
    G = sample_subgoals(task.mu0, task.sigma * 10, task.bounds, 500, np.random.default_rng(0))
    assert G.shape == (500, 3)
    assert np.all(G >= task.bounds[:, 0]) and np.all(G <= task.bounds[:, 1])


def test_linear_regression_recovers_weights():
    rng = np.random.default_rng(1)
    phi = np.column_stack([rng.uniform(size=(40, 5)), np.ones(40)])
    W = rng.normal(size=(3, 6))
    W_hat, centres, train, test = fit_policy(phi, phi @ W.T)
    assert centres is None and np.allclose(W_hat, W, atol=1e-8) and np.all(test < 1e-8)
    with pytest.raises(ValueError):
        fit_policy(phi[:1], (phi @ W.T)[:1])


def test_kernel_regression_follows_a_nonlinear_optimum():
    """Tuned means that are not linear in the pose features (a bowl in x, a product of x and yaw): the
    normalised kernels around the training states follow them with half the linear fit's test RMSE; a
    prediction is a convex combination of tuned means, and a narrow kernel returns the nearest one."""
    yaws = np.repeat(np.linspace(-0.5, 0.5, 5), 8)
    xs = np.tile(np.linspace(0.7, 0.9, 8), 5)
    phi = np.column_stack([xs, np.full(40, 0.2), np.zeros(40), np.cos(yaws), np.sin(yaws), np.ones(40)])
    mu = np.column_stack([-0.05 - 10 * (xs - 0.8) ** 2, np.full(40, 0.8), 4 * (xs - 0.8) * yaws])
    _, _, _, linear_test = fit_policy(phi, mu)
    W, centres, _, kernel_test = fit_policy(phi, mu, bandwidth=0.5)
    assert centres.shape == (32, 5) and W.shape == (3, 32)
    assert np.all(kernel_test[[0, 2]] < 0.6 * linear_test[[0, 2]])
    policy = SubgoalPolicy('microwave', W, centres=centres, bandwidth=0.5)
    g = np.array([policy.mean(p) for p in phi])
    assert np.all(g >= W.min(axis=1) - 1e-12) and np.all(g <= W.max(axis=1) + 1e-12)
    narrow = SubgoalPolicy('microwave', W, centres=centres, bandwidth=0.05)
    assert np.allclose(narrow.mean(np.append(centres[3], 1.0)), W[:, 3], atol=1e-6)
    with pytest.raises(ValueError):
        fit_policy(phi, mu, bandwidth=0.0)
    with pytest.raises(ValueError):
        SubgoalPolicy('microwave', W[:, :5], centres=centres, bandwidth=0.5)
    for bad in (float('nan'), None, -1.0):
        with pytest.raises(ValueError):
            SubgoalPolicy('microwave', W, centres=centres, bandwidth=bad)


def test_resume_uses_persisted_states_without_running(tmp_path):
    """Every state already in the results file: nothing is run, the regression is fitted on them."""
    rng = np.random.default_rng(2)
    states = rng.uniform(size=(6, 4))
    recs = [{'state': s.tolist(), 'features': [s[0], s[1], s[2], 1.0, 0.0, 1.0], 'mu': [0.1 * s[2], 0.8, 0.0],
             'history': [], 'seconds': 0.0, 'episodes': 0} for s in states]
    path = os.path.join(tmp_path, 'states.json')
    atomic_write_json(path, {'states': recs})

    class NoExecutor:
        def submit(self, *args):
            raise AssertionError('a finished state was run again')
    policy, out, fit = learn_policy('microwave', states, executor=NoExecutor(), results_path=path, progress=None)
    assert len(out) == 6 and np.allclose([r['mu'] for r in out], [r['mu'] for r in recs])
    assert policy.W.shape == (3, 6)


def test_only_the_subgoals_the_state_explains_are_regressed():
    """state_explained: first-iteration successes whose first subgoal moves with the state (two groups of
    states 0.3 apart) and whose second does not (the same spread everywhere); fit_policy(keep=...) then
    regresses the first and keeps the second at its constant mean."""
    rng = np.random.default_rng(1)
    records = []
    for j in range(8):
        centre = 0.3 * (j % 2)
        g = np.column_stack([centre + 0.02 * rng.standard_normal(4), 0.8 + 0.1 * rng.standard_normal(4)])
        records.append({'mu': [centre, 0.8], 'history': [{'samples': g.tolist(), 'success': [True] * 4}]})
    keep = state_explained(records)
    assert keep.tolist() == [True, False]
    assert state_explained(records[:1]).tolist() == [True, True]  # one state: no test, all regressed
    phi = np.column_stack([np.arange(4) % 2, np.zeros(4), np.zeros(4), np.ones(4), np.zeros(4), np.ones(4)])
    mu = np.column_stack([0.3 * (np.arange(4) % 2), 0.8 + 0.05 * rng.standard_normal(4)])  # < 5: no test split
    W, _, _, _ = fit_policy(phi, mu, keep=keep)
    assert np.allclose(W[1, :-1], 0.0) and W[1, -1] == pytest.approx(mu[:, 1].mean())
    assert phi[1] @ W[0] == pytest.approx(0.3, abs=1e-6)
    Wk, _, _, _ = fit_policy(phi, mu, keep=keep, bandwidth=1.0)
    assert np.allclose(Wk[1], mu[:, 1].mean())


def test_policy_roundtrip_and_shipped_policy(tmp_path):
    fixed = SubgoalPolicy.fixed('microwave')
    assert np.allclose(fixed.mean(np.array([0.5, 0.2, 0.1, 1.0, 0.0, 1.0])), load_task('microwave').mu0)
    path = os.path.join(tmp_path, 'p.json')
    fixed.save(path)
    assert np.allclose(SubgoalPolicy.load(path).W, fixed.W)
    kernel = SubgoalPolicy('microwave', [[-0.1, -0.2], [0.8, 0.7], [0.0, 0.1]],
                           centres=[[0.8, 0.2, 0.0, 1.0, 0.0], [0.85, 0.2, 0.0, 1.0, 0.0]], bandwidth=1.0)
    kernel.save(path)
    again = SubgoalPolicy.load(path)
    phi = np.array([0.81, 0.2, 0.0, 1.0, 0.0, 1.0])
    assert again.bandwidth == 1.0 and np.allclose(again.mean(phi), kernel.mean(phi))
    shipped = SubgoalPolicy.load(share_path('data', 'subgoal_policies', 'microwave.json'))
    mu = shipped.mean(np.array([0.55, 0.1, 0.1, 1.0, 0.0, 1.0]))
    task = load_task('microwave')
    assert np.all(mu >= task.bounds[:, 0]) and np.all(mu <= task.bounds[:, 1])
    with pytest.raises(ValueError):
        SubgoalPolicy('microwave', np.zeros((2, 6)))


def test_learn_subgoals_on_a_dask_cluster_of_worker_processes(tmp_path):
    """scripts/learn_subgoals.py --dask against a real scheduler (dask.distributed.LocalCluster with 2 worker
    processes): the 16 states of the stride-4 grid (one iteration of one episode each) are learned by both
    workers, not in this process, and the policy is fitted and saved."""
    from dask.distributed import Client, LocalCluster
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = os.path.join(tmp_path, 'microwave.json')
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        pids = set(client.run(os.getpid).values())
        res = subprocess.run([sys.executable, 'scripts/learn_subgoals.py', '--grid-stride', '4', '--iterations', '1',
                              '--samples', '1', '--dask', cluster.scheduler_address, '--out', out],
                             cwd=root, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stdout[-1000:] + res.stderr[-2000:]
    recs = read_json(out + '.states.json')['states']
    assert len(recs) == 16 and all(r['episodes'] == 1 for r in recs)
    used = {int(r['worker'].rsplit(':', 1)[1]) for r in recs}
    assert len(pids) == 2 and used == pids and os.getpid() not in used
    assert SubgoalPolicy.load(out).W.shape[0] == 3


def test_learned_policy_versions_fall_back_to_the_last_good_one(tmp_path):
    path = os.path.join(tmp_path, 'microwave.json')
    assert SubgoalPolicy.load_latest(path) == (None, {}, None)
    fixed = SubgoalPolicy.fixed('microwave')
    fixed.save_version(path, extra={'fit': {'n_states': 16}})
    moved = SubgoalPolicy('microwave', fixed.W + 0.01)
    assert moved.save_version(path, extra={'fit': {'n_states': 625}}) == 2
    policy, extra, version = SubgoalPolicy.load_latest(path)
    assert version == 2 and extra == {'fit': {'n_states': 625}} and np.allclose(policy.W, moved.W)
    newest = storage.version_path(path, 2)
    open(newest, 'w').write(open(newest).read()[:40])
    warnings = []
    policy, extra, version = SubgoalPolicy.load_latest(path, warnings.append)
    assert version == 1 and extra['fit']['n_states'] == 16 and np.allclose(policy.W, fixed.W)
    assert 'set aside' in warnings[0]


def test_unreadable_results_file_is_set_aside_and_the_run_starts_over(tmp_path):
    results = os.path.join(tmp_path, 'states.json')
    open(results, 'w').write('{"states": [{"state": [0.8, 0.2')
    lines = io.StringIO()

    class NoWorkers:
        def submit(self, *args):
            raise RuntimeError('the test only reads the results file')
    with pytest.raises(RuntimeError, match='only reads'):
        learn_policy('microwave', [[0.8, 0.2, 0.0, 0.0]], executor=NoWorkers(), results_path=results,
                     progress=lines)
    assert 'set aside' in lines.getvalue() and not os.path.exists(results)


def test_states_are_submitted_longest_first_with_their_own_seeds(tmp_path):
    """expected_seconds orders the submissions (longest first); state j keeps seed + j whatever the order and
    whichever states a resumed run has finished already."""
    import concurrent.futures
    states = np.array([[0.7 + 0.05 * j, 0.2, 0.0, 0.0] for j in range(5)])
    path = os.path.join(tmp_path, 'states.json')

    def record(s):
        return {'state': list(s), 'features': [s[0], s[1], s[2], 1.0, 0.0, 1.0], 'mu': [-0.1, 0.8, 0.0],
                'history': [{'success': [True]}], 'seconds': 0.0, 'setup_seconds': 0.0, 'episodes': 1}
    atomic_write_json(path, {'states': [record(states[1].tolist())]})
    submitted = []

    class Recorder:
        def submit(self, fn, task, state, iterations, k, lam, seed):
            submitted.append((state, seed))
            f = concurrent.futures.Future()
            f.set_result(record(state))
            return f
    learn_policy('microwave', states, executor=Recorder(), results_path=path, progress=None, seed=10,
                 expected_seconds=[5.0, 1.0, 2.0, 9.0, 0.5])
    order = [int(np.argmin(np.abs(states[:, 0] - s[0]))) for s, _ in submitted]
    assert order == [3, 0, 2, 4]
    assert [seed for _, seed in submitted] == [10 + j for j in order]
    with pytest.raises(ValueError, match='one value per state'):
        learn_policy('microwave', states, executor=Recorder(), progress=None, expected_seconds=[1.0])


def test_a_states_episodes_are_a_function_of_its_seed():
    """Algorithm 3 at one state and seed gives the same episodes (sequential costs, successes, reasons) and
    mean in repeated runs, whatever the worker learned before (a worker of a 2-worker pool learns other states
    before it than the one of a 1-worker run): the state's PRM* roadmaps start anew, seeded from its seed, and
    are bounded by samples, not wall time. The state's episodes include PRM* searches (its reach transit)."""
    state, seed = [0.9, 0.15, 0.05, 0.0], 3

    def run():
        rec = learn_state('microwave', state, iterations=1, k=4, seed=seed)
        planners = _runner(load_task('microwave')).planners.values()
        return rec['history'], rec['mu'], sum(p.queries - p.direct - p.reused for p in planners)
    history, mu, searches = run()
    learn_state('microwave', [0.9, 0.25, 0.0, 0.5], iterations=1, k=4, seed=3)
    again, mu_again, _ = run()
    assert searches > 0
    assert again == history and mu_again == mu
