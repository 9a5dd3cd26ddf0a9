#!/usr/bin/env python3
"""Chapter 4 evidence (report/ch4/results.json, figures): subgoal sweeps, held-out evaluation with baselines,
Figs 4.4-4.5, closed loop under perception error.

Subgoal sweeps (is there a state-dependent optimum?): at --sweep-states poses one subgoal (--sweep-subgoal,
default the pull angle) takes --sweep-values values across its bounds, the others fixed (--sweep-base),
--sweep-episodes episodes per value: success per value and pose, and where the constant mean of the tuned
subgoals and the learned policy's subgoal fall in them.

Held-out evaluation: candidate poses are drawn uniformly from the task's training range (seed 123); a pose
is reachable if EpisodeRunner.reachable (the pre-grasp of some grasp height has IK and a collision-free
approach on the true pose) and feasible if EpisodeRunner.feasible (some subgoal sequence of a grid has every
primitive's entry and motion: the planner could find a plan); the unreachable and the reachable-but-infeasible
fractions are reported apart and the first --poses feasible poses are evaluated. Three subgoal distributions
N(mu_g(s), Sigma_g): the fixed initial mu0, the constant mean of the tuned subgoals (the mean over the
training states of the shipped run's tuned means: learning without a state dependence) and the learned
policy; each alone (one episode with its mean subgoals at the perceived state) and inside the planner
(Algorithm 4 closed loop, 10 samples per primitive), --episodes times per pose, under --perception (default
the task's perception error, about 1 cm and 2 degrees; 'truth': the simulator's truth, with which every
episode of a pose alone is the same). Each episode k of pose j is an independent draw: its perception error,
PRM* roadmaps and the planner's subgoal samples are seeded from (--seed, j, k) (EpisodeRunner.set_state), the
same draw for the three distributions (common random numbers), so a run is reproducible from --seed
whatever worker runs a pose. Success rates per pose, 95 % intervals by a bootstrap over poses (a cluster
bootstrap: a pose's episodes stay together); paired comparisons over the same poses: the mean per-pose
difference of success rates with its cluster-bootstrap interval, a sign-flip permutation test of it and a
Wilcoxon signed-rank test of the per-pose differences (the poses are the independent units, their repeated
stochastic outcomes are averaged within them). The planner
also reports planning time (perception updates plus searches), edge evaluations and the subgoal samples drawn
(the first set and every resample of run_closed_loop) per run.

Figs 4.4-4.5: the inner loop of Algorithm 3 at --curve-states random feasible training states, for each lambda in
--lambdas (the same sampling seeds), --iterations iterations of 10 episodes: mean sequential cost
J(Gamma_1) and success per iteration of the sampled episodes and of the noise-free rollout of the mean
(before each update and after the last: the cost of the policy itself, as PI2 learning curves show it),
averaged over the states with a 95 % t-band, and the last-minus-first change over the states with a paired
sign-flip test; or (--curves-from) the sampled curves from the records of a learning run (its lambda, its
states where an episode succeeded).

Perception error: the closed loop with the task's perception error (config/tasks/<task>.yaml `perception`,
task_model.PoseEstimator) on --noise-poses reachable poses, and runs in which the estimate is drawn anew
0.8 s into the reach (the planner must re-plan for it).

--parts runs some of the four (sweep, held_out, figs, perception); their keys replace those of an existing
results.json, the others are kept.

.venv/bin/python scripts/evidence_ch4.py [--poses 30] [--planner-poses 30] [--episodes 3] [--workers 2] [--out report/ch4]
"""
import argparse
import concurrent.futures
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import matplotlib  # noqa: E402
import matplotlib.ticker  # noqa: E402
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.sequential.episodes import EpisodeRunner  # noqa: E402
from manip_learning_ros.sequential.spatiotemporal_roadmap import run_closed_loop  # noqa: E402
from manip_learning_ros.sequential.subgoal_learning import (SubgoalPolicy, learn_state,  # noqa: E402
                                                             state_anova)
from manip_learning_ros.sequential.task_model import load_task, random_states, training_states  # noqa: E402
from manip_learning_ros.storage import atomic_write_bytes, atomic_write_json, read_json  # noqa: E402

_RUNNERS = {}
BASELINES = ('mu0', 'constant', 'learned')
PARTS = ('sweep', 'held_out', 'figs', 'perception')


def runner(task, noisy):
    """This process's runner of the task, with the task's perception error or the simulator's truth."""
    key = (task, noisy, os.getpid())
    if key not in _RUNNERS:
        _RUNNERS[key] = EpisodeRunner(task, perception='task' if noisy else None)
    return _RUNNERS[key]


def classify(task, state):
    """(reachable, feasible) of a pose on the truth: EpisodeRunner.reachable (the first primitive can start) and,
    if so, EpisodeRunner.feasible (some subgoal sequence has every primitive's entry and motion)."""
    r = runner(task, False)
    reachable = bool(r.reachable(np.asarray(state)))
    return reachable, reachable and bool(r.feasible(np.asarray(state)))


def policies(task, learned, constant):
    const = np.zeros((len(constant), 6))
    const[:, -1] = constant
    return {'mu0': SubgoalPolicy.fixed(task), 'constant': SubgoalPolicy(task, const),
            'learned': SubgoalPolicy.from_dict(learned)}


def episode_seed(seed, pose, episode):
    """The seed of episode `episode` of pose `pose` in the run of --seed `seed`."""
    return int(np.random.SeedSequence([int(seed), int(pose), int(episode)]).generate_state(1)[0])


def evaluate_pose(task, state, learned, constant, episodes, seed, pose, planner=True, noisy=True):
    """--episodes rounds at one pose (index `pose`); in each, every distribution alone and (planner) inside the
    planner, on the draw of episode_seed(seed, pose, k): perception error (noisy) and roadmaps."""
    r = runner(task, noisy)
    pols = policies(task, learned, constant)
    out = {'state': list(state), 'alone': {b: [] for b in BASELINES}, 'planner': {b: [] for b in BASELINES}}
    for k in range(int(episodes)):
        order = BASELINES[k % 3:] + BASELINES[:k % 3]
        draw = episode_seed(seed, pose, k)
        for b in order:
            r.set_state(np.asarray(state), seed=draw)
            r.sim.reset()
            r.estimator.redraw()
            g = pols[b].mean(r.task.features(r.perceive()))
            res = r.run(g)
            out['alone'][b].append({'success': bool(res.success), 'subgoals': g.tolist(), 'reason': res.reason[:120]})
        for b in order if planner else ():
            t0 = time.time()
            r.set_state(np.asarray(state), seed=draw)
            info = run_closed_loop(r, pols[b], np.asarray(state), seed=draw)
            out['planner'][b].append({'success': bool(info['success']), 'reason': info['reason'][:120],
                                      'planning_s': float(sum(info['plan_times']) + sum(info['update_times'])),
                                      'evaluations': info.get('stats', {}).get('evaluations'),
                                      'subgoal_samples': info['subgoal_samples'],
                                      'subgoals': info.get('subgoals'), 'wall_s': time.time() - t0})
    return out


def noisy_run(task, state, learned, seed, change_estimate):
    """The closed loop with the task's perception error; change_estimate: a new estimate 0.8 s into the reach.
    grasp_error_mm: the distance of the grasp link (handle; an object without one: its base) estimate the last plan
    was made on from the truth."""
    r = runner(task, True)
    changed = []

    def perturb(sim):
        if change_estimate and sim.sim_time > 0.8 and not changed:
            r.estimator.redraw()
            changed.append(sim.sim_time)
    r.set_state(np.asarray(state), seed=seed)
    r.sim.reset()
    true = r.sim.task_context()['objects'][r.task.object]
    handle = np.asarray(true.get('grasp_link', true)['position'])  # the truth: grasp link, or the object's base
    info = run_closed_loop(r, SubgoalPolicy.from_dict(learned), np.asarray(state), perturb=perturb, seed=seed)
    error = np.array(info['grasp_links'][-1]) - handle if info['grasp_links'] else np.full(3, np.nan)
    return {'state': list(state), 'success': bool(info['success']), 'reason': info['reason'][:120],
            'replans': info['replans'], 'entry_replans': info['entry_replans'], 'estimates': info['poses'],
            'grasp_error_mm': float(1000 * np.linalg.norm(error)), 'changed_at': changed[0] if changed else None,
            'planning_s': float(sum(info['plan_times']) + sum(info['update_times']))}


def sweep(task, state, i, values, base, episodes):
    """Success count of `episodes` episodes per value of subgoal i (the others at `base`) at one pose."""
    r = runner(task, False)
    r.set_state(np.asarray(state))
    rows = []
    for v in values:
        g = np.array(base, float)
        g[i] = v
        res = [r.run(g) for _ in range(int(episodes))]
        rows.append({'value': float(v), 'success': int(sum(x.success for x in res)), 'episodes': int(episodes),
                     'reason': next((x.reason[:120] for x in res if not x.success), '')})
    return {'state': list(state), 'subgoal': i, 'base': list(base), 'rows': rows}


def summarise_sweeps(task, sweeps, learned, constant):
    """Per swept pose: the values that succeeded in every episode, and whether the constant mean's and the
    learned policy's subgoal (at that pose) lie within a step of them (the sweep's resolution)."""
    out = []
    pols = policies(task.name, learned, constant)
    for sw in sweeps:
        i, rows = sw['subgoal'], sw['rows']
        step = rows[1]['value'] - rows[0]['value']
        good = [r['value'] for r in rows if r['success'] == r['episodes']]
        r = runner(task.name, False)
        r.set_state(np.asarray(sw['state']))
        r.sim.reset()
        phi = r.task.features(r.sim.task_context())
        picks = {b: float(pols[b].mean(phi)[i]) for b in BASELINES}
        near = {b: bool(good) and min(abs(v - picks[b]) for v in good) <= step / 2 + 1e-9 for b in BASELINES}
        out.append({'state': sw['state'], 'subgoal': task.primitives[i].subgoal, 'always_succeeded': good,
                    'picked': picks, 'pick_in_the_successful_values': near})
    return out


def curve(task, state, lam, iterations, seed):
    return curve_of(learn_state(task, state, iterations, 10, lam, seed, evaluate_mean=True), lam)


def curve_of(rec, lam):
    """Learning curve of one state's Algorithm 3 record: mean J(Gamma_1) and success of the K sampled episodes
    per iteration, and (records with mean rollouts, learn_state(evaluate_mean=True)) J(Gamma_1) and success of
    the noise-free rollout of the mean before each update and after the last one."""
    hist = rec['history']
    out = {'state': list(rec['state']), 'lambda': lam,
           'mean_J1': [float(np.mean(np.array(h['sequential_costs'])[:, 0])) for h in hist],
           'success': [float(np.mean(h['success'])) for h in hist], 'history': hist, 'mu': rec['mu']}
    if rec.get('final_rollout'):
        rollouts = [h['mean_rollout'] for h in hist] + [rec['final_rollout']]
        out['rollout_J1'] = [float(r['sequential_costs'][0]) for r in rollouts]
        out['rollout_success'] = [float(r['success']) for r in rollouts]
    return out


# ------------------------------------------------------------------ statistics
def bootstrap_ci(per_pose, rng, n=10000):
    """95 % percentile interval of the mean of per-pose values (resampling poses)."""
    x = np.asarray(per_pose, float)
    means = x[rng.integers(0, len(x), size=(n, len(x)))].mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def sign_flip_p(d, rng, n=20000):
    """Two-sided permutation p-value of the mean of per-pose differences d under H0 (each pose's difference
    is symmetric about 0): random sign flips, exact when there are at most 16 non-zero differences."""
    d = np.asarray(d, float)
    d = d[d != 0]
    if len(d) == 0:
        return 1.0
    obs = abs(d.mean())
    if len(d) <= 16:
        signs = np.array(np.meshgrid(*[[-1, 1]] * len(d))).reshape(len(d), -1).T
    else:
        signs = rng.choice([-1, 1], size=(n, len(d)))
    return float(np.mean(np.abs((signs * d).mean(axis=1)) >= obs - 1e-12))


def wilcoxon_p(d):
    """Two-sided Wilcoxon signed-rank p-value of per-pose differences d (zeros dropped); 1 if all are 0."""
    from scipy.stats import wilcoxon
    d = np.asarray(d, float)
    return float(wilcoxon(d[d != 0]).pvalue) if np.any(d != 0) else 1.0


def summarise(rows, part, rng):
    rates = {b: np.array([np.mean([e['success'] for e in r[part][b]]) for r in rows]) for b in BASELINES}
    out = {b: {'success': float(v.mean()), 'ci95': bootstrap_ci(v, rng)} for b, v in rates.items()}
    for other in ('mu0', 'constant'):
        d = rates['learned'] - rates[other]
        out[f'learned_minus_{other}'] = {'mean': float(d.mean()), 'ci95': bootstrap_ci(d, rng),
                                         'p_sign_flip': sign_flip_p(d, rng), 'p_wilcoxon': wilcoxon_p(d),
                                         'poses_better': int(np.sum(d > 0)), 'poses_worse': int(np.sum(d < 0))}
    if part == 'planner':
        for b in BASELINES:
            runs = [e for r in rows for e in r[part][b]]
            out[b]['planning_s_median'] = float(np.median([e['planning_s'] for e in runs]))
            out[b]['evaluations_median'] = float(np.median([e['evaluations'] or 0 for e in runs]))
            out[b]['subgoal_samples_mean'] = float(np.mean([e['subgoal_samples'] for e in runs]))
        out['planning_time_ratio_learned_to_mu0'] = out['learned']['planning_s_median'] / out['mu0']['planning_s_median']
        out['evaluations_ratio_learned_to_mu0'] = (out['learned']['evaluations_median'] /
                                                   max(out['mu0']['evaluations_median'], 1.0))
        out['samples_ratio_learned_to_mu0'] = (out['learned']['subgoal_samples_mean'] /
                                               out['mu0']['subgoal_samples_mean'])
    return out


def savefig(fig, path):
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=110, bbox_inches='tight')
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


CURVE_KEYS = {'mean_J1': ('J(Gamma_1)', 'K sampled episodes', '--'), 'success': ('success', 'K sampled episodes', '--'),
              'rollout_J1': ('J(Gamma_1)', 'rollout of the mean', '-'),
              'rollout_success': ('success', 'rollout of the mean', '-')}


def figures(task, curves, out, rng):
    """Fig 4.5: J(Gamma_1) and success over iterations per lambda, of the K sampled episodes and (if recorded)
    of the noise-free rollout of the mean (mean over states, 95 % t-band), with the first-to-last change of
    each over the states (mean, 95 % t-interval, paired sign-flip p); Fig 4.4: the subgoal samples of the
    first state with a successful episode at lambda = 1 (or the first lambda), coloured by cost."""
    from scipy.stats import t as student
    lams = sorted({c['lambda'] for c in curves})
    fig, axes = plt.subplots(2, len(lams), figsize=(4.4 * len(lams), 6.4), squeeze=False, sharey='row')
    summary = {}
    for n, lam in enumerate(lams):
        cs = [c for c in curves if c['lambda'] == lam]
        for key, (what, of, style) in CURVE_KEYS.items():
            if key not in cs[0]:
                continue
            Y = np.array([c[key] for c in cs])
            m = Y.mean(axis=0)
            tq = student.ppf(0.975, len(Y) - 1) if len(Y) > 1 else 0.0
            h = tq * Y.std(axis=0, ddof=1) / np.sqrt(len(Y)) if len(Y) > 1 else 0 * m
            d = Y[:, -1] - Y[:, 0]
            dh = tq * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0.0
            ax = axes[0 if what.startswith('J') else 1, n]
            colour = 'C0' if style == '-' else 'C1'
            ax.plot(range(len(m)), m, style, marker='o', color=colour, label=of)
            ax.fill_between(range(len(m)), m - h, m + h, color=colour, alpha=0.15)
            summary.setdefault(f'{lam:g}', {'states': len(cs)})[key] = {
                'mean': m.tolist(), 'ci95_half': np.asarray(h).tolist(),
                'last_minus_first': {'mean': float(d.mean()), 'ci95': [float(d.mean() - dh), float(d.mean() + dh)],
                                     'p_sign_flip': sign_flip_p(d, rng)}}
        axes[0, n].set_title(f'lambda = {lam:g}')
        axes[1, n].set_xlabel('iteration (number of mean updates)')
    axes[0, 0].set_ylabel('sequential cost J(Gamma_1)')
    axes[1, 0].set_ylabel('episode success')
    for ax in axes.ravel():
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.legend(fontsize=7)
    fig.suptitle(f'Fig 4.5: Algorithm 3 at {len(curves) // max(len(summary), 1)} training states '
                 f'(mean, 95 % bands; sigma_g {np.round(task.sigma, 3).tolist()})')
    savefig(fig, os.path.join(out, 'fig4_5_learning_curve.png'))
    ref = [c for c in curves if c['lambda'] == 1.0] or curves
    ref = [c for c in ref if any(any(h['success']) for h in c['history'])] or ref  # the first state with a success
    hist = ref[0]['history']
    fig, axes = plt.subplots(1, len(task.primitives), figsize=(4.6 * len(task.primitives), 3.8))
    for i, ax in enumerate(axes):
        for it, h in enumerate(hist):
            G, J = np.array(h['samples']), np.array(h['sequential_costs'])
            sc = ax.scatter(np.full(len(G), it), G[:, i], c=J[:, i], cmap='RdYlGn_r', vmin=0,
                            vmax=task.costs['w_T'] * (len(task.primitives) - i), edgecolors='k', s=30)
        ax.plot(range(len(hist) + 1), [h['mu'][i] for h in hist] + [ref[0]['mu'][i]], 'b-o', ms=3, label='mean')
        p = task.primitives[i]
        ax.set_title(f'{p.name}: {p.subgoal} [{p.unit}]', fontsize=9)
        ax.set_xlabel('iteration')
        fig.colorbar(sc, ax=ax, label='J(Gamma_i)')
    fig.suptitle(f'Fig 4.4: subgoal samples over iterations (state {ref[0]["state"]}, lambda={ref[0]["lambda"]})')
    savefig(fig, os.path.join(out, 'fig4_4_subgoals.png'))
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--task', default='microwave')
    ap.add_argument('--poses', type=int, default=30, help='reachable held-out poses evaluated')
    ap.add_argument('--planner-poses', type=int, default=30, help='of those, evaluated inside the planner too')
    ap.add_argument('--candidates', type=int, default=100, help='candidate poses drawn (reachability reported)')
    ap.add_argument('--seed', type=int, default=123, help='seed of the candidate poses')
    ap.add_argument('--episodes', type=int, default=3, help='episodes per pose and distribution')
    ap.add_argument('--perception', default='task', choices=('task', 'truth'),
                    help="held-out episodes perceive with the task's perception error (task) or the truth")
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--iterations', type=int, default=4)
    ap.add_argument('--curve-states', type=int, default=8)
    ap.add_argument('--lambdas', type=float, nargs='+', default=[0.1, 1.0, 10.0])
    ap.add_argument('--noise-poses', type=int, default=20)
    ap.add_argument('--sweep-states', type=float, nargs='+',
                    default=[c for yaw in (-0.75, -0.5, -0.25, 0.0, 0.25) for c in (0.8, 0.2, 0.0, yaw)],
                    help='poses [x y z yaw ...] of the subgoal sweeps (default: the training yaws at the grid centre)')
    ap.add_argument('--sweep-subgoal', type=int, default=1, help='index of the swept subgoal')
    ap.add_argument('--sweep-base', type=float, nargs='+', default=[-0.06, 1.05, 0.0], help='the other subgoals')
    ap.add_argument('--sweep-values', type=int, default=19, help='values across the bounds (19: 0.1 rad for g2)')
    ap.add_argument('--sweep-episodes', type=int, default=3)
    ap.add_argument('--parts', nargs='+', default=list(PARTS), choices=PARTS)
    ap.add_argument('--curves-from', default=None,
                    help='Figs 4.4-4.5 from the states of this learning run (<policy>.states.json: its lambda, the '
                         'states where an episode succeeded) instead of new runs')
    ap.add_argument('--policy', default=None, help='learned policy (default: the shipped one of --task)')
    ap.add_argument('--out', default='report/ch4')
    args = ap.parse_args()
    args.policy = args.policy or share_path('data', 'subgoal_policies', f'{args.task}.json')
    os.makedirs(args.out, exist_ok=True)
    task = load_task(args.task)
    learned = SubgoalPolicy.load(args.policy).to_dict()
    tuned = [r['mu'] for r in read_json(args.policy + '.states.json')['states']
             if any(any(h['success']) for h in r['history'])]
    constant = np.mean(tuned, axis=0).tolist()
    rng = np.random.default_rng(0)
    path = os.path.join(args.out, 'results.json')
    results = read_json(path) if os.path.isfile(path) and set(args.parts) != set(PARTS) else {}
    results.update({'policy': args.policy, 'constant_mean': constant, 'args': vars(args),
                    'state_dependence': dict(zip([p.subgoal for p in task.primitives],
                                                 state_anova(read_json(args.policy + '.states.json')['states'])))})
    t0 = time.time()
    parts = set(args.parts)
    with concurrent.futures.ProcessPoolExecutor(args.workers) as ex:
        sweep_jobs, curve_jobs, pose_jobs, noise_jobs, change_jobs = [], [], [], [], []
        if parts & {'held_out', 'perception'}:
            candidates = random_states(task, args.candidates, np.random.default_rng(args.seed))
            reach, feasible = np.array(list(ex.map(classify, [task.name] * len(candidates), candidates.tolist())),
                                       bool).reshape(-1, 2).T
            poses = candidates[feasible][:args.poses]
            results['reachability'] = {'candidates': len(candidates), 'reachable': int(reach.sum()),
                                       'feasible': int(feasible.sum()),
                                       'unreachable_fraction': 1.0 - float(reach.mean()),
                                       'reachable_infeasible_fraction': float(np.mean(reach & ~feasible)),
                                       'unreachable': candidates[~reach].tolist(),
                                       'reachable_infeasible': candidates[reach & ~feasible].tolist()}
        if 'sweep' in parts:
            lo, hi = task.bounds[args.sweep_subgoal]
            values = np.round(np.linspace(lo, hi, args.sweep_values), 4).tolist()
            sweep_jobs = [ex.submit(sweep, task.name, s, args.sweep_subgoal, values, args.sweep_base,
                                    args.sweep_episodes) for s in np.reshape(args.sweep_states, (-1, 4)).tolist()]
        curves = []   # Figs 4.4-4.5: a learning run's records (--curves-from), or the curve jobs' results below
        if 'figs' in parts and args.curves_from:
            run = read_json(args.curves_from)
            curves = [curve_of(r, float(run['lambda'])) for r in run['states']
                      if any(any(h['success']) for h in r['history'])]
        elif 'figs' in parts:
            grid = training_states(task)
            order = grid[np.random.default_rng(7).permutation(len(grid))]
            curve_states = []
            for s in order:  # the first --curve-states feasible grid states of a random order
                if len(curve_states) == args.curve_states:
                    break
                if classify(task.name, s.tolist())[1]:
                    curve_states.append(s)
            curve_jobs = [ex.submit(curve, task.name, s.tolist(), lam, args.iterations, 7 + j)
                          for j, s in enumerate(curve_states) for lam in args.lambdas]
        if 'held_out' in parts:
            pose_jobs = [ex.submit(evaluate_pose, task.name, s.tolist(), learned, constant, args.episodes,
                                   args.seed, j, j < args.planner_poses, args.perception == 'task')
                         for j, s in enumerate(poses)]
        if 'perception' in parts:
            noise_poses = poses[:args.noise_poses]
            noise_jobs = [ex.submit(noisy_run, task.name, s.tolist(), learned, episode_seed(args.seed, j, 100), False)
                          for j, s in enumerate(noise_poses)]
            change_jobs = [ex.submit(noisy_run, task.name, s.tolist(), learned, episode_seed(args.seed, j, 200), True)
                           for j, s in enumerate(noise_poses[:5])]
        sweeps = [f.result() for f in sweep_jobs]
        rows = [f.result() for f in pose_jobs]
        curves += [f.result() for f in curve_jobs]
        noisy = [f.result() for f in noise_jobs]
        changed = [f.result() for f in change_jobs]
    previous = results.get('wall_seconds')
    results['wall_seconds'] = {**(previous if isinstance(previous, dict) else {}),
                               ' '.join(args.parts): time.time() - t0}
    if 'sweep' in parts:
        results['sweep'] = {'sweeps': sweeps}
    if 'sweep' in results:  # where this policy's and this constant's subgoals fall in the sweeps
        results['sweep']['summary'] = summarise_sweeps(task, results['sweep']['sweeps'], learned, constant)
    if 'held_out' in parts:
        results['held_out'] = {'poses': len(rows), 'episodes_per_pose': args.episodes, 'seed': args.seed,
                               'perception': task.perception if args.perception == 'task' else 'truth',
                               'planner_poses': sum(bool(r['planner']['mu0']) for r in rows),
                               'alone': summarise(rows, 'alone', rng),
                               'planner': summarise([r for r in rows if r['planner']['mu0']], 'planner', rng),
                               'rows': rows}
    if 'figs' in parts:
        results['figs_4_4_4_5'] = figures(task, curves, args.out, rng)
        results['curves'] = [{k: v for k, v in c.items() if k != 'history'} for c in curves]
    if 'perception' in parts:
        ok = np.array([n['success'] for n in noisy], float)
        results['perception_error'] = {
            'noise': task.perception, 'runs': len(noisy), 'success': float(ok.mean()) if len(ok) else None,
            'ci95': bootstrap_ci(ok, rng) if len(ok) else None, 'replans': [n['replans'] for n in noisy],
            'entry_replans': [n['entry_replans'] for n in noisy], 'grasp_error_mm': [n['grasp_error_mm'] for n in noisy],
            'estimate_changed': {'runs': len(changed), 'replanned': sum(c['replans'] >= 1 for c in changed),
                                 'success': sum(c['success'] for c in changed)},
            'rows': noisy, 'changed_rows': changed}
    atomic_write_json(path, results)
    print(report(results))


def report(results):
    lines = []
    for sw, sm in zip(results.get('sweep', {}).get('sweeps', []), results.get('sweep', {}).get('summary', [])):
        lines.append(f"sweep of {sm['subgoal']} at {np.round(sw['state'], 3).tolist()}: " +
                     ' '.join(f"{r['value']:.2f}:{r['success']}/{r['episodes']}" for r in sw['rows']) +
                     '; picked ' + ', '.join(f"{b} {sm['picked'][b]:.2f}{'' if sm['pick_in_the_successful_values'][b] else ' (fails)'}"
                                             for b in BASELINES))
    if 'held_out' in results:
        lines += held_out_report(results)
    lines += figs_report(results) if 'figs_4_4_4_5' in results else []
    lines += perception_report(results) if 'perception_error' in results else []
    lines.append(f"wall time {json.dumps({k: round(v) for k, v in results['wall_seconds'].items()})} s")
    return '\n'.join(lines)


def held_out_report(results):
    r, h = results['reachability'], results['held_out']
    lines = [f"reachable: {r['reachable']} of {r['candidates']} candidate poses (unreachable fraction "
             f"{r['unreachable_fraction']:.2f}), feasible {r['feasible']} (reachable but infeasible fraction "
             f"{r['reachable_infeasible_fraction']:.2f}); {h['poses']} feasible poses ({h['planner_poses']} in the "
             f"planner) x {h['episodes_per_pose']} episodes, perception {json.dumps(h.get('perception'))}"]
    for part in ('alone', 'planner'):
        s = h[part]
        cells = [f"{b} {s[b]['success']:.2f} [{s[b]['ci95'][0]:.2f}, {s[b]['ci95'][1]:.2f}]" for b in BASELINES]
        lines.append(f"{part:8s}: " + ', '.join(cells))
        for other in ('mu0', 'constant'):
            d = s[f'learned_minus_{other}']
            lines.append(f"          learned - {other}: {d['mean']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}], "
                         f"p = {d['p_sign_flip']:.3f} (sign flip), {d.get('p_wilcoxon', float('nan')):.3f} "
                         f"(Wilcoxon) (poses better {d['poses_better']}, worse {d['poses_worse']})")
    p = h['planner']
    lines.append('planner planning time median ' + ', '.join(f"{b} {p[b]['planning_s_median']:.2f} s" for b in BASELINES)
                 + f"; learned/mu0 {p['planning_time_ratio_learned_to_mu0']:.2f}; edge evaluations median "
                 + ', '.join(f"{b} {p[b]['evaluations_median']:.0f}" for b in BASELINES)
                 + '; subgoal samples drawn per run, mean ' + ', '.join(f"{b} {p[b]['subgoal_samples_mean']:.1f}"
                                                                        for b in BASELINES)
                 + f"; learned/mu0 {p['samples_ratio_learned_to_mu0']:.2f}")
    for name, d in results['state_dependence'].items():
        lines.append(f"state dependence of {name} (first iteration, {d['states']} states): ANOVA F = {d['F']:.2f}, "
                     f"p = {d['p']:.2g}, eta^2 {d['eta2']:.2f}; sd of the state means {d['sd_of_state_means']:.3f} vs "
                     f"{d['sampling_se_of_a_state_mean']:.3f} from sampling alone")
    return lines


def figs_report(results):
    lines = []
    for lam, c in results['figs_4_4_4_5'].items():
        for key, (what, of, _) in CURVE_KEYS.items():
            if key in c:
                d = c[key]['last_minus_first']
                lines.append(f"lambda {lam} ({c['states']} states), {what} of the {of}: "
                             f"{np.round(c[key]['mean'], 2).tolist()} (+- {np.round(c[key]['ci95_half'], 2).tolist()});"
                             f" last - first {d['mean']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}], "
                             f"p = {d['p_sign_flip']:.3g}")
    return lines


def perception_report(results):
    n = results['perception_error']
    if not n['runs']:
        return []
    err = n['grasp_error_mm']
    return [f"perception error {json.dumps(n['noise'])}: closed loop {n['success']:.2f} "
            f"[{n['ci95'][0]:.2f}, {n['ci95'][1]:.2f}] over {n['runs']} poses (re-planned at the pre-grasp "
            f"in {sum(k > 0 for k in n['entry_replans'])}; the handle estimate grasped on was "
            f"{np.nanmedian(err):.1f} mm from the truth, median, {np.nanmax(err):.1f} at most); "
            f"estimate changed mid-reach: "
            f"re-planned {n['estimate_changed']['replanned']}/{n['estimate_changed']['runs']}, succeeded "
            f"{n['estimate_changed']['success']}"]

if __name__ == '__main__':
    main()
