#!/usr/bin/env python3
"""Chapter 4 evidence (report/ch4/): Fig. 4.4/4.5 learning curves for several lambda, held-out success rate of
the learned subgoal policy vs the fixed initial subgoals (both executed in the simulator: one episode with
the mean subgoals, and the sequential planner of Algorithm 4 with 10 subgoal samples per primitive from
each distribution), and closed-loop re-planning runs in which the microwave moves during the task.

.venv/bin/python scripts/evidence_ch4.py [--n-test 100] [--workers 2] [--iterations 5]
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
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.sequential.task_model import features, load_task, random_states  # noqa: E402
from manip_learning_ros.storage import atomic_write_bytes, atomic_write_json  # noqa: E402
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy, _runner, learn_state  # noqa: E402

LEARN_STATE = [0.7, 0.3, -0.1, -0.5]
REPLAN_RUNS = [([0.7, 0.1, -0.1, -0.5], [0.75, 0.12, -0.1, -0.3]),
               ([0.7, 0.3, -0.1, -0.5], [0.72, 0.22, -0.05, -0.4]),
               ([0.75, 0.15, -0.05, -0.45], [0.7, 0.25, -0.1, -0.5])]


def evaluate_state(state, policy):
    """Run one episode with the learned mean subgoals (policy: SubgoalPolicy.to_dict) and one with the fixed
    initial ones."""
    task = load_task('microwave')
    runner = _runner(task)
    runner.set_state(np.asarray(state))
    phi = features(runner.perceive(), task)
    learned = SubgoalPolicy.from_dict(policy).mean(phi)
    out = {'state': list(state)}
    for name, g in (('learned', learned), ('fixed', task.mu0)):
        res = runner.run(g)
        out[name] = {'subgoals': g.tolist(), 'success': bool(res.success), 'reason': res.reason[:160]}
    return out


def planner_state(state, policy):
    """Algorithm 4 (the sequential planner: 10 subgoal samples per primitive on the spatiotemporal roadmap,
    then executed) once with the learned subgoal distribution and once with the fixed initial one."""
    from manip_learning_ros.sequential.spatiotemporal_roadmap import run_closed_loop
    task = load_task('microwave')
    runner = _runner(task)
    out = {'state': list(state)}
    for name, pol in (('learned', SubgoalPolicy.from_dict(policy)), ('fixed', SubgoalPolicy.fixed(task))):
        info = run_closed_loop(runner, pol, np.asarray(state))
        out[name] = {'success': bool(info['success']), 'reason': info['reason'][:160]}
    return out


def replanning_run(policy, start, moved_to):
    """Algorithm 4 closed loop; the microwave is moved to `moved_to` 0.8 s into the reach."""
    import pybullet as pb
    from manip_learning_ros.sequential.spatiotemporal_roadmap import run_closed_loop
    task = load_task('microwave')
    runner = _runner(task)
    moved = []

    def perturb(sim):
        if sim.sim_time > 0.8 and not moved:
            sim.set_object_pose('microwave', moved_to[:3], pb.getQuaternionFromEuler([0, 0, moved_to[3]]))
            moved.append(sim.sim_time)
    t0 = time.time()
    info = run_closed_loop(runner, SubgoalPolicy.from_dict(policy), np.array(start), perturb=perturb)
    info.update(start=start, moved_to=moved_to, moved_at=moved[0] if moved else None, wall=time.time() - t0)
    return info


def paired(rows):
    """Paired comparison over the same poses: counts of poses where only the learned / only the fixed
    policy succeeded, and the exact two-sided McNemar p-value (binomial test on those discordant poses)."""
    from scipy.stats import binomtest
    only_l = sum(r['learned']['success'] and not r['fixed']['success'] for r in rows)
    only_f = sum(r['fixed']['success'] and not r['learned']['success'] for r in rows)
    p = binomtest(only_l, only_l + only_f).pvalue if only_l + only_f else 1.0
    return {'only_learned': only_l, 'only_fixed': only_f, 'mcnemar_p': float(p)}


def savefig(fig, path):
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format='png', dpi=110, bbox_inches='tight')
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--n-test', type=int, default=100)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--iterations', type=int, default=5)
    ap.add_argument('--lambdas', type=float, nargs='+', default=[0.3, 1.0, 3.0])
    ap.add_argument('--policy', default=share_path('data', 'subgoal_policies', 'microwave.json'))
    ap.add_argument('--out', default='report/ch4')
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    task = load_task('microwave')
    policy = SubgoalPolicy.load(args.policy)
    results = {'policy': args.policy}
    t0 = time.time()
    with concurrent.futures.ProcessPoolExecutor(args.workers) as ex:
        lam_jobs = {lam: ex.submit(learn_state, 'microwave', LEARN_STATE, args.iterations, 10, lam, 7)
                    for lam in args.lambdas}
        states = random_states(task, args.n_test, np.random.default_rng(123))
        d = policy.to_dict()
        test_jobs = [ex.submit(evaluate_state, s.tolist(), d) for s in states]
        planner_jobs = [ex.submit(planner_state, s.tolist(), d) for s in states]
        replan_jobs = [ex.submit(replanning_run, d, a, b) for a, b in REPLAN_RUNS]
        curves = {lam: f.result() for lam, f in lam_jobs.items()}
        tests = [f.result() for f in test_jobs]
        planned = [f.result() for f in planner_jobs]
        replans = [f.result() for f in replan_jobs]
    results['wall_seconds'] = time.time() - t0
    # Fig. 4.4: subgoal samples per iteration coloured by sequential cost (lambda = 1 if present)
    lam_ref = 1.0 if 1.0 in curves else args.lambdas[0]
    hist = curves[lam_ref]['history']
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    names = [f'{p.name}: {p.subgoal} [{p.unit}]' for p in task.primitives]
    for i, ax in enumerate(axes):
        for it, h in enumerate(hist):
            G, J = np.array(h['samples']), np.array(h['sequential_costs'])
            sc = ax.scatter(np.full(len(G), it), G[:, i], c=J[:, i], cmap='RdYlGn_r', vmin=0, vmax=10 * (3 - i),
                            edgecolors='k', s=30)
        ax.plot(range(len(hist) + 1), [h['mu'][i] for h in hist] + [curves[lam_ref]['mu'][i]], 'b-o', ms=3,
                label='mean')
        ax.set_xlabel('iteration')
        ax.set_title(names[i], fontsize=9)
        fig.colorbar(sc, ax=ax, label='J(Gamma_i)')
    axes[0].legend()
    fig.suptitle(f'Fig 4.4: subgoals over learning iterations (state {LEARN_STATE}, lambda={lam_ref})')
    savefig(fig, os.path.join(args.out, 'fig4_4_subgoals.png'))
    # Fig. 4.5: mean sequential cost over iterations for each lambda
    fig, ax = plt.subplots(figsize=(6, 4))
    results['learning_curves'] = {}
    for lam, rec in curves.items():
        c = [float(np.mean(np.array(h['sequential_costs'])[:, 0])) for h in rec['history']]
        s = [float(np.mean(h['success'])) for h in rec['history']]
        results['learning_curves'][str(lam)] = {'mean_J_Gamma_1': c, 'success_rate': s, 'final_mu': rec['mu']}
        ax.plot(range(len(c)), c, '-o', label=f'lambda={lam}')
    ax.set_xlabel('iteration')
    ax.set_ylabel('mean sequential cost J(Gamma_1)')
    ax.legend()
    ax.set_title('Fig 4.5: learning curves')
    savefig(fig, os.path.join(args.out, 'fig4_5_learning_curve.png'))
    sl = float(np.mean([t['learned']['success'] for t in tests]))
    sf = float(np.mean([t['fixed']['success'] for t in tests]))
    results['held_out'] = {'n': len(tests), 'success_learned': sl, 'success_fixed': sf, **paired(tests),
                           'episodes': tests}
    pl = float(np.mean([t['learned']['success'] for t in planned]))
    pf = float(np.mean([t['fixed']['success'] for t in planned]))
    results['held_out_planner'] = {'n': len(planned), 'success_learned': pl, 'success_fixed': pf,
                                   **paired(planned), 'runs': planned}
    results['replanning'] = replans
    atomic_write_json(os.path.join(args.out, 'results.json'), results)
    for what, key in (('one episode with the mean subgoals', 'held_out'),
                      ('sequential planner (Algorithm 4, sampled subgoals)', 'held_out_planner')):
        r = results[key]
        print(f'held-out ({r["n"]} random poses), {what}: success learned {r["success_learned"]:.2f} vs fixed '
              f'{r["success_fixed"]:.2f} ({100 * (r["success_learned"] - r["success_fixed"]):+.0f} percentage '
              f'points; only learned {r["only_learned"]}, only fixed {r["only_fixed"]}, McNemar p = '
              f'{r["mcnemar_p"]:.3f})')
    for lam, c in results['learning_curves'].items():
        print(f'lambda {lam}: mean J(Gamma_1) per iteration {np.round(c["mean_J_Gamma_1"], 2).tolist()}, '
              f'success {np.round(c["success_rate"], 2).tolist()}')
    for replan in replans:
        print('re-planning run:', json.dumps({k: replan.get(k) for k in (
            'start', 'moved_to', 'success', 'reason', 'replans', 'plan_times', 'update_times', 'subgoals',
            'outcome', 'moved_at', 'wall')}, default=float))
    print(f'wall time {results["wall_seconds"]:.0f} s')


if __name__ == '__main__':
    main()
