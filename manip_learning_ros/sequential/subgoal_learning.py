"""Subgoal learning by practice (thesis 4.3.2-4.3.3, Algorithm 3).

Inner loop (per training state s^j): in each iteration K subgoal vectors are drawn from N(mu_g, Sigma_g)
(diagonal Sigma_g from the task model: the thesis' "known independent standard covariance", read as the
exploration width the subgoals' success windows allow, config/tasks/microwave.yaml; samples clipped to the
subgoal bounds), each is planned and executed as an episode (episodes.EpisodeRunner), the per-primitive
costs J(T_i) (eqs. 4.6-4.8) give the sequential costs J(Gamma_i) (eq. 4.9), the probability weights
P(Gamma_i)_k = softmax_k(-J(Gamma_i)_k / lambda) (eq. 4.10) and the mean of every primitive's subgoal is
updated with its own weights (eq. 4.11); improve() is this loop on any episode function.
Outer loop: regression mu_g = W phi(s) (eq. 4.12) on the tuned means, 4:1 train/test split, with one of two
feature maps phi: the handle pose (x, y, z, cos/sin yaw, bias; least squares, a small ridge term with the
bias unpenalised keeps it well-posed on a reduced grid), or normalised Gaussian kernels of the pose around
the training states (W = their tuned means: Nadaraya-Watson regression, fit_policy(bandwidth=...)).
Readings chosen here: states in which no episode succeeded in any iteration are left out of the regression
(all their costs are equal, so eq. 4.11 only averages random samples and carries no information). The
kernels (bandwidth > 0) carried the tuned subgoals of the microwave's earlier model (its pull angle in the
microwave's frame, 625-state grid) to validation poses better than the linear map; the shipped microwave
policy, and the default of the tools (learn_subgoals.py, the subgoal_learner node), is the linear map of the
thesis (bandwidth 0), since with the pull angle in the robot's frame the tuned pull angle is about linear in
the yaw (README, chapter 4), and regresses only the subgoals the state explains (learn_policy(explained_only=
True), state_explained: a one-way ANOVA of the first iteration's successful samples, where every state
samples from N(mu0, Sigma_g)); the others keep the constant mean of the tuned subgoals, since regressing them
carried only sampling noise to new poses (README). L = 2 iterations by default (the full 625-state grid
took 28 min with them with the earlier task model; now 2140 CPU s, 18-28 min on 2 workers, extrapolated, README); the
shipped policy used L = 3 on the stride-2 grid, where the sampled episodes' success rose over all three (README).

Parallelism: the unit of work is one training state (all its iterations run in one worker, so the per-state
PRM* roadmaps are reused by all K x L episodes). `learn_policy(executor=...)` takes anything with a
concurrent.futures-like `submit(fn, *args) -> future` whose futures have `done()` and `result()`: the default
is a local ProcessPoolExecutor; a dask.distributed.Client works as is (run `dask scheduler` and
`dask worker --nthreads 1` on the nodes, pass Client('tcp://host:8786'); scripts/learn_subgoals.py --dask,
tested against a LocalCluster of worker processes). Each state's record names the process that learned it.
Every finished state is persisted at once (atomic JSON), so a stopped run resumes without losing states.
"""
import concurrent.futures
import ctypes
import multiprocessing
import os
import signal
import socket
import sys
import time

import numpy as np

from manip_learning_ros import storage
from manip_learning_ros.sequential.episodes import EpisodeRunner
from manip_learning_ros.sequential.task_model import features, load_task
from manip_learning_ros.storage import atomic_write_json, read_json

POSE_SCALE = np.array([0.05, 0.05, 0.05, 0.25, 0.25])  # training-grid spacing in the pose features (m, m, m, -, -)
_RUNNERS = {}


def sample_subgoals(mu, sigma, bounds, k, rng):
    """K samples of N(mu, diag(sigma^2)) clipped to the bounds (N, 2): (K, N)."""
    mu, sigma, bounds = np.asarray(mu, float), np.asarray(sigma, float), np.asarray(bounds, float)
    if mu.shape != sigma.shape or bounds.shape != mu.shape + (2,) or not np.all(np.isfinite(mu)):
        raise ValueError('mu, sigma (N,) and bounds (N, 2) must match and be finite')
    g = rng.normal(mu, sigma, size=(int(k), len(mu)))
    return np.clip(g, bounds[:, 0], bounds[:, 1])


def probability_weights(costs, lam):
    """Eq. 4.10: P_k = exp(-J_k / lambda) / sum_l exp(-J_l / lambda), per column of costs (K, N)."""
    costs = np.asarray(costs, float)
    if not lam > 0:
        raise ValueError(f'lambda must be > 0, got {lam}')
    if not np.all(np.isfinite(costs)):
        raise ValueError('costs must be finite')
    z = -(costs - costs.min(axis=0)) / lam
    w = np.exp(z)
    return w / w.sum(axis=0)


def update_mean(samples, sequential_costs, lam):
    """Eq. 4.11: mu_{g_i} = sum_k P(Gamma_i)_k g_{i,k}, each primitive i with its own sequential cost."""
    samples = np.asarray(samples, float)
    P = probability_weights(sequential_costs, lam)
    if P.shape != samples.shape:
        raise ValueError(f'samples {samples.shape} and costs {P.shape} must have the same shape (K, N)')
    return np.sum(P * samples, axis=0)


def _runner(task):
    key = (task.name, os.getpid())
    if key not in _RUNNERS:
        _RUNNERS[key] = EpisodeRunner(task)
    return _RUNNERS[key]


def improve(episode, mu0, sigma, bounds, iterations=2, k=10, lam=1.0, rng=None, evaluate_mean=False):
    """Algorithm 3's inner loop (eqs. 4.9-4.11) on any episode function episode(g) -> (sequential costs
    J(Gamma_i) (N,), success, reason): per iteration K samples of N(mu, Sigma_g) (sample_subgoals), their
    episodes, the mean update of eq. 4.11. Returns (final mean, history, final_rollout): history has per
    iteration the mean, samples, sequential costs, successes and reasons.

    evaluate_mean: also roll out each iteration's mean and the final one without exploration noise (the
    cost of the policy itself, what PI2 learning curves report beside the noisy samples): each history entry
    gets 'mean_rollout' {sequential_costs, success, reason} of its mean; final_rollout is that of the final
    mean (None without evaluate_mean). The rollouts do not enter the update."""
    rng = np.random.default_rng() if rng is None else rng

    def rollout(g):
        J, ok, why = episode(g)
        return {'sequential_costs': np.asarray(J, float).tolist(), 'success': bool(ok), 'reason': why}
    mu = np.asarray(mu0, float).copy()
    history = []
    for _ in range(int(iterations)):
        G = sample_subgoals(mu, sigma, bounds, k, rng)
        results = [episode(g) for g in G]
        J = np.array([r[0] for r in results], float)
        entry = {'mu': mu.tolist(), 'samples': G.tolist(), 'sequential_costs': J.tolist(),
                 'success': [bool(r[1]) for r in results], 'reasons': [r[2] for r in results]}
        if evaluate_mean:
            entry['mean_rollout'] = rollout(mu)
        history.append(entry)
        mu = update_mean(G, J, lam)
    return mu, history, rollout(mu) if evaluate_mean else None


def learn_state(task, state, iterations=2, k=10, lam=1.0, seed=0, mu0=None, evaluate_mean=False):
    """Algorithm 3 inner loop (improve) for one training state, its episodes run by this process's
    EpisodeRunner; returns a JSON-able record with the history (and the mean rollouts: evaluate_mean), the
    seconds of its episodes and the setup_seconds of loading the state's scene before them."""
    t_setup = time.time()
    task = load_task(task)
    runner = _runner(task)
    runner.set_state(np.asarray(state, float), seed=seed)
    phi = features(runner.perceive(), task)

    def episode(g):
        res = runner.run(g)
        return res.sequential_costs(), res.success, res.reason[:120]
    t0 = time.time()
    mu, history, final = improve(episode, task.mu0 if mu0 is None else mu0, task.sigma, task.bounds, iterations,
                                 k, lam, np.random.default_rng(seed), evaluate_mean)
    rec = {'state': np.asarray(state, float).tolist(), 'features': phi.tolist(), 'mu': mu.tolist(),
           'history': history, 'seconds': time.time() - t0, 'setup_seconds': t0 - t_setup,
           'episodes': int(iterations) * int(k),
           'worker': f'{socket.gethostname()}:{os.getpid()}'}
    if evaluate_mean:
        rec['final_rollout'] = final
    return rec


def kernel_features(phi, centres, bandwidth):
    """Normalised Gaussian kernels of pose features phi ((F,) or (P, F); the first 5 are used) around the
    centres (M, 5), widths bandwidth x POSE_SCALE: (P, M), each row summing to 1."""
    phi = np.atleast_2d(np.asarray(phi, float))[:, :5]
    d2 = np.sum(((phi[:, None, :] - np.asarray(centres, float)[None]) / (bandwidth * POSE_SCALE)) ** 2, axis=2)
    k = np.exp(-0.5 * (d2 - d2.min(axis=1, keepdims=True)))
    return k / k.sum(axis=1, keepdims=True)


def first_iteration_successes(records):
    """The successful subgoal samples (S, N) of each state's first iteration of Algorithm 3, for the states with
    at least 2 successes there (every state samples from the same N(mu0, Sigma_g) in that iteration)."""
    groups = []
    for r in records:
        h = r['history'][0]
        ok = np.array(h['success'], bool)
        if ok.sum() >= 2:
            groups.append(np.array(h['samples'])[ok])
    return groups


def state_anova(records):
    """Is there a state-dependent optimum to learn? In the first iteration of Algorithm 3 every training state
    samples from the same N(mu0, Sigma_g), so differences between the states' successful subgoals come from
    the state or from sampling alone. Per subgoal, a one-way ANOVA over first_iteration_successes: a list of
    dicts with the states and successful samples compared, F, p, the share of the variance the state explains
    (eta2), the spread of the per-state means and the standard error that sampling alone gives a per-state
    mean (sd / sqrt(successes)); [] with fewer than 2 such states (no test)."""
    from scipy.stats import f_oneway
    groups = first_iteration_successes(records)
    if len(groups) < 2:
        return []
    out = []
    for i in range(groups[0].shape[1]):
        g = [x[:, i] for x in groups]
        allv = np.concatenate(g)
        means = np.array([x.mean() for x in g])
        eta2 = sum(len(x) * (x.mean() - allv.mean()) ** 2 for x in g) / np.sum((allv - allv.mean()) ** 2)
        F, p = f_oneway(*g)
        out.append({'states': len(g), 'successful_samples': len(allv), 'F': float(F), 'p': float(p),
                    'eta2': float(eta2), 'sd_of_state_means': float(means.std()),
                    'sampling_se_of_a_state_mean': float(np.mean([x.std(ddof=1) / np.sqrt(len(x)) for x in g]))})
    return out


def state_explained(records, alpha=0.05):
    """(N,) bool: the subgoals whose successful first-iteration samples differ between the states (state_anova
    p < alpha); all True when fewer than 2 states qualify (no test)."""
    anova = state_anova(records)
    if not anova:
        return np.ones(len(records[0]['mu']), bool)
    return np.array([d['p'] < alpha for d in anova])


def fit_policy(phi, mu, test_fraction=0.2, seed=0, ridge=0.0, bandwidth=None, keep=None):
    """Eq. 4.12 mu_g = W phi(s) on a random train split (4:1) of the tuned means; returns (W, centres, train
    RMSE, test RMSE). keep (N,) bool: the subgoals regressed on the state; the others get the constant mean
    of their training tuned means (default: all regressed).

    bandwidth None: phi(s) are the pose features themselves and W (N, F) is the (ridge-regularised, bias
    unpenalised) least-squares fit; centres is None. bandwidth > 0: phi(s) are the normalised kernels around
    the training states (kernel_features; centres (M, 5) their pose features) and W (N, M) their tuned means,
    i.e. Nadaraya-Watson regression."""
    phi, mu = np.asarray(phi, float), np.asarray(mu, float)
    if phi.ndim != 2 or mu.ndim != 2 or len(phi) != len(mu) or len(phi) < 2:
        raise ValueError('need matching (M, F) features and (M, N) subgoal means with M >= 2')
    if bandwidth is not None and not bandwidth > 0:
        raise ValueError(f'kernel bandwidth must be > 0, got {bandwidth}')
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(phi))
    n_test = max(1, int(round(test_fraction * len(phi)))) if len(phi) >= 5 else 0
    test, train = idx[:n_test], idx[n_test:]
    if bandwidth is None:
        centres, X = None, phi[train]
        penalty = ridge * np.eye(X.shape[1])
        penalty[-1, -1] = 0.0
        W = np.linalg.solve(X.T @ X + penalty + 1e-12 * np.eye(X.shape[1]), X.T @ mu[train]).T
        predict = lambda sel: phi[sel] @ W.T
    else:
        centres, W = phi[train, :5], mu[train].T.copy()
        predict = lambda sel: kernel_features(phi[sel], centres, bandwidth) @ W.T
    for i in np.flatnonzero(~np.asarray(np.ones(mu.shape[1], bool) if keep is None else keep, bool)):
        W[i] = 0.0
        W[i, -1 if bandwidth is None else slice(None)] = mu[train, i].mean()  # kernel rows sum to 1
    rmse = lambda sel: np.sqrt(np.mean((predict(sel) - mu[sel]) ** 2, axis=0)) if len(sel) else \
        np.full(mu.shape[1], np.nan)
    return W, centres, rmse(train), rmse(test)


class SubgoalPolicy:
    """Learned subgoal distribution N(mu_g(s), Sigma_g) of a task, mu_g(s) = W phi(s) (eq. 4.12), diagonal
    Sigma_g. phi(s) are the pose features (TaskImplementation.features; W (N, 6)) or, given centres (M, 5) and
    a bandwidth, the normalised kernels around the training states (kernel_features; W (N, M))."""

    def __init__(self, task, W, sigma=None, centres=None, bandwidth=None):
        self.task = load_task(task)
        self.W = np.asarray(W, float)
        self.sigma = self.task.sigma if sigma is None else np.asarray(sigma, float)
        n = len(self.task.primitives)
        if centres is None:
            self.centres, self.bandwidth = None, None
            if self.W.shape != (n, 6):
                raise ValueError(f'W must be ({n}, 6), got {self.W.shape}')
        else:
            self.centres = np.asarray(centres, float)
            self.bandwidth = float('nan') if bandwidth is None else float(bandwidth)
            m = len(self.centres)
            if self.centres.shape != (m, 5) or self.W.shape != (n, m) or m < 1:
                raise ValueError(f'kernel policy needs centres (M, 5) and W ({n}, M), got {self.centres.shape} '
                                 f'and {self.W.shape}')
            if not (self.bandwidth > 0 and np.all(np.isfinite(self.centres))):
                raise ValueError('kernel policy needs finite centres and a bandwidth > 0')
        if not np.all(np.isfinite(self.W)):
            raise ValueError('policy weights must be finite')

    @classmethod
    def fixed(cls, task):
        """The untrained policy: mu_g = mu0 for every state (bias weight only)."""
        task = load_task(task)
        W = np.zeros((len(task.primitives), 6))
        W[:, -1] = task.mu0
        return cls(task, W)

    def mean(self, phi):
        """Mean subgoals (N,) for the state features phi (eq. 4.12), clipped to the subgoal bounds."""
        x = np.asarray(phi, float) if self.centres is None else \
            kernel_features(phi, self.centres, self.bandwidth)[0]
        return np.clip(self.W @ x, self.task.bounds[:, 0], self.task.bounds[:, 1])

    def feature_names(self):
        """Names of the features the weights W act on."""
        if self.centres is None:
            return ['handle_x', 'handle_y', 'handle_z', 'cos_yaw', 'sin_yaw', 'bias']
        return [f'kernel_{m}' for m in range(len(self.centres))]

    KEYS = ('task', 'W', 'sigma', 'features', 'centres', 'bandwidth')

    def to_dict(self):
        """JSON-able form (task, W, sigma, features, kernel centres and bandwidth); see from_dict."""
        d = {'task': self.task.name, 'W': self.W.tolist(), 'sigma': self.sigma.tolist(),
             'features': self.feature_names()}
        if self.centres is not None:
            d.update(centres=self.centres.tolist(), bandwidth=self.bandwidth)
        return d

    @classmethod
    def from_dict(cls, d):
        """SubgoalPolicy from its to_dict form."""
        return cls(d['task'], d['W'], d['sigma'], d.get('centres'), d.get('bandwidth'))

    def save(self, path, extra=None):
        """Write the policy (and `extra` keys) as JSON, atomically."""
        atomic_write_json(path, {**self.to_dict(), **(extra or {})})

    @classmethod
    def load(cls, path):
        """Read a policy written by save."""
        return cls.from_dict(read_json(path))

    def save_version(self, path, extra=None, keep=3):
        """Store as a new version of the learned policy at path (storage.write_version); returns it."""
        return storage.write_version(path, {**self.to_dict(), **(extra or {})}, keep=keep)

    @classmethod
    def load_latest(cls, path, warn=None):
        """(policy, the document's extra fields, version) of the newest readable version stored at path (or
        the plain file at path), (None, {}, None) if there is none; unreadable versions are set aside."""
        def check(doc):
            return cls.from_dict(doc), {k: v for k, v in doc.items() if k not in cls.KEYS}
        found, version = storage.read_latest(path, check, warn)
        return (None, {}, None) if found is None else (found[0], found[1], version)


class LearningStopped(Exception):
    """learn_policy was told to stop; the states it finished are in its results file."""


def _episode_worker_init(parent):
    """Initializer of an episode worker process: it ignores SIGINT (a Ctrl-C in a terminal reaches the whole
    process group; the parent decides when its workers stop) and, on Linux, is killed when the parent dies, so
    a parent that could not stop its pool (SIGKILL) leaves no orphan computing episodes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith('linux'):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the death signal was set
        os._exit(1)


def episode_pool(workers):
    """A local pool of episode processes: spawned, not forked (a fork of a multi-threaded process such as an
    rclpy node can deadlock), see _episode_worker_init; stop it with stop_pool."""
    return concurrent.futures.ProcessPoolExecutor(int(workers), mp_context=multiprocessing.get_context('spawn'),
                                                  initializer=_episode_worker_init, initargs=(os.getpid(),))


def stop_pool(pool):
    """Stop a ProcessPoolExecutor now: its queued work is cancelled and its worker processes are terminated
    in the middle of what they run (shutdown alone waits for the running states, minutes each; Python 3.11's
    executor has no public way to terminate its workers, hence its _processes)."""
    processes = list((getattr(pool, '_processes', None) or {}).values())
    for process in processes:
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.join(1.0)


def learn_policy(task, states, iterations=2, k=10, lam=1.0, executor=None, workers=2, results_path=None,
                 resume=True, seed=0, progress=sys.stdout, ridge=1e-2, bandwidth=None, stop=None,
                 explained_only=False, expected_seconds=None):
    """Algorithm 3 over training states (in parallel), then eq. 4.12 (linear in the pose features, or with
    kernel features of the given bandwidth: fit_policy). Returns (policy, results, fit info).

    results_path: JSON file of finished states (updated atomically after each one; reused on resume; one
    that cannot be read is set aside and the run starts over, with a line to progress).
    stop: an object with is_set() (threading.Event); once set, LearningStopped is raised (within 0.2 s) and
    the finished states stay in results_path, so that a run with resume=True continues from them.
    explained_only: regress only the subgoals the state explains (state_explained), the others constant.
    expected_seconds: (len(states),) expected learning time of each state (e.g. a previous run's record
    'seconds'): the states are submitted longest first, so that no long state starts last and runs alone
    while the other workers idle (the executors start their work in submission order). State j is learned
    with seed + j in any order, so a resumed or reordered run learns each state as an uninterrupted one.
    """
    task = load_task(task)
    states = np.asarray(states, float)
    done = {}
    if results_path and resume and os.path.isfile(results_path):
        done = storage.read_checked(
            results_path, lambda doc: {tuple(np.round(r['state'], 6)): r for r in doc['states']},
            None if progress is None else lambda message: print(message, file=progress, flush=True)) or {}
    todo = [j for j, s in enumerate(states) if tuple(np.round(s, 6)) not in done]
    if expected_seconds is not None:
        expected = np.asarray(expected_seconds, float)
        if expected.shape != (len(states),):
            raise ValueError(f'expected_seconds must have one value per state ({len(states)}), got {expected.shape}')
        todo.sort(key=lambda j: -expected[j])
    own = executor is None
    if own:
        executor = episode_pool(workers)
    t0 = time.time()
    try:
        pending = {executor.submit(learn_state, task.name, states[j].tolist(),
                                   iterations, k, lam, seed + j): states[j] for j in todo}
        finished = 0
        while pending:
            if stop is not None and stop.is_set():
                raise LearningStopped(f'stopped with {len(done)} of {len(states)} states finished')
            ready = [f for f in pending if f.done()]
            if not ready:
                time.sleep(0.2)
                continue
            for f in ready:
                s = pending.pop(f)
                rec = f.result()
                done[tuple(np.round(s, 6))] = rec
                finished += 1
                if results_path:
                    atomic_write_json(results_path, {'task': task.name, 'iterations': iterations, 'k': k,
                                                     'lambda': lam, 'states': list(done.values())})
                if progress is not None:
                    el = time.time() - t0
                    eta = el / finished * (len(todo) - finished)
                    last = rec['history'][-1]
                    print(f'[{len(done)}/{len(states)}] state {np.round(s, 3).tolist()} mu {np.round(rec["mu"], 3)}'
                          f' last-iter success {np.mean(last["success"]):.1f}  elapsed {el:.0f}s  ETA {eta:.0f}s',
                          file=progress, flush=True)
    except BaseException:
        if own:
            stop_pool(executor)
        raise
    finally:
        if own:
            executor.shutdown(cancel_futures=True)
    recs = [done[tuple(np.round(s, 6))] for s in states]
    # states where no episode ever succeeded carry no information on good subgoals (all weights equal,
    # the mean only random-walks): the regression uses the states with at least one success
    informative = [r for r in recs if any(any(h['success']) for h in r['history'])]
    used = informative if len(informative) >= 2 else recs
    phi = np.array([r['features'] for r in used])
    mu = np.array([r['mu'] for r in used])
    keep = state_explained(used) if explained_only else None
    W, centres, train_rmse, test_rmse = fit_policy(phi, mu, seed=seed, ridge=ridge, bandwidth=bandwidth, keep=keep)
    policy = SubgoalPolicy(task, W, centres=centres, bandwidth=bandwidth)
    return policy, recs, {'train_rmse': train_rmse.tolist(), 'test_rmse': test_rmse.tolist(),
                          'n_states': len(recs), 'n_states_with_success': len(informative),
                          'n_states_fitted': len(used), 'seconds': time.time() - t0,
                          'regressed': None if keep is None else keep.tolist()}
