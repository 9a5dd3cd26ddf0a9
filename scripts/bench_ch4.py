#!/usr/bin/env python3
"""Chapter 4 benchmark: episodes per second (plan + execute), wall time of the learning run (the shipped
policy's full 625-state run: its recorded wall and per-state worker seconds; Algorithm 3 re-run now on
--grid-sample random states of the full grid, 2 workers, extrapolated to 625 and compared with the recorded
seconds of the same states), planning / re-planning time of the spatiotemporal planner.

.venv/bin/python scripts/bench_ch4.py [--episodes 20] [--workers 2] [--only-planner]
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.sequential_tasks import EpisodeRunner, load_task, training_states  # noqa: E402
from manip_learning_ros.storage import atomic_write_json, read_json  # noqa: E402
from manip_learning_ros.subgoal_learning import SubgoalPolicy, learn_policy, sample_subgoals  # noqa: E402


def episodes(runner, args):
    """Episodes per second of plan + execute and the extrapolated wall time of the learning run."""
    task = runner.task
    rng = np.random.default_rng(0)
    states = training_states(task, 2)[rng.choice(81, 2, replace=False)]
    t0 = time.time()
    n, succ, sim_time = 0, 0, 0.0
    for s in states:
        runner.set_state(s)
        for g in sample_subgoals(task.mu0, task.sigma, task.bounds, args.episodes // len(states), rng):
            res = runner.run(g)
            n += 1
            succ += res.success
            sim_time += runner.sim.sim_time
    wall = time.time() - t0
    eps = n / wall
    full = 625 * args.iterations * 10
    out = {'episodes': n, 'wall_s': wall, 'episodes_per_s_one_process': eps, 'success_rate_mu0_samples': succ / n,
           'mean_sim_seconds_per_episode': sim_time / n, 'realtime_factor': sim_time / wall,
           'full_run_episodes': full,
           'full_run_extrapolated_h': full / (eps * args.workers) / 3600.0}
    # Algorithm 3 itself (learn_policy, the local pool) on random states of the full grid: the full run's
    # wall time extrapolated from their mean wall time per state
    grid = training_states(task, 1)
    sample = grid[rng.choice(len(grid), args.grid_sample, replace=False)]
    t0 = time.time()
    _, recs, _ = learn_policy(task, sample, args.iterations, 10, 1.0, workers=args.workers, progress=sys.stdout)
    wall = time.time() - t0
    worker_s = sum(r['seconds'] for r in recs)
    out['learning_sample'] = {'states': len(sample), 'workers': args.workers, 'wall_s': wall,
                              'wall_s_per_state': wall / len(sample),
                              'worker_s_per_episode': worker_s / sum(r['episodes'] for r in recs),
                              'full_625_extrapolated_h': len(grid) * wall / len(sample) / 3600.0}
    # the shipped policy's full-grid run: its recorded per-state worker seconds, and the same states now
    recorded = read_json(share_path('data', 'subgoal_policies', 'microwave.json.states.json'))
    seconds = {tuple(np.round(r['state'], 6)): r['seconds'] for r in recorded['states']}
    if recorded['iterations'] == args.iterations and len(seconds) == len(grid):
        then = sum(seconds[tuple(np.round(s, 6))] for s in sample)
        fit = read_json(share_path('data', 'subgoal_policies', 'microwave.json')).get('fit', {})
        out['recorded_full_run'] = {'states': len(seconds), 'iterations': recorded['iterations'],
                                    'wall_s': fit.get('seconds'), 'worker_s': sum(seconds.values()),
                                    'wall_h_on_2_workers': sum(seconds.values()) / 2 / 3600.0,
                                    'sample_worker_s_recorded': then, 'sample_worker_s_now': worker_s,
                                    'ratio_now_to_recorded': worker_s / then}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--episodes', type=int, default=20)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--iterations', type=int, default=2)
    ap.add_argument('--grid-sample', type=int, default=8, help='random grid states learned for the run time')
    ap.add_argument('--replans', type=int, default=3)
    ap.add_argument('--out', default='report/ch4/bench.json')
    ap.add_argument('--only-planner', action='store_true',
                    help='skip the episode part; only the spatiotemporal entry of --out is replaced')
    args = ap.parse_args()
    task = load_task('microwave')
    runner = EpisodeRunner(task)
    if args.only_planner:
        out = read_json(args.out) if os.path.isfile(args.out) else {}
    else:
        out = episodes(runner, args)
    # spatiotemporal planner: build, plan, re-plan after the microwave moved
    import pybullet as pb
    from manip_learning_ros.spatiotemporal_roadmap import SpatiotemporalRoadmap
    policy = SubgoalPolicy.load(share_path('data', 'subgoal_policies', 'microwave.json'))
    build, plan, update, replan, found, stats = [], [], [], [], [], []
    for k in range(args.replans):
        s = np.array([0.7, 0.1, -0.1, -0.5])
        runner.set_state(s)
        runner.sim.reset()
        st = SpatiotemporalRoadmap(runner, policy, seed=k)
        t = time.time()
        st.update(runner.perceive(), grow_seconds=0.3)
        build.append(time.time() - t)
        t = time.time()
        cost, edges = st.plan(runner.sim.joint_positions('left'))
        plan.append(time.time() - t)
        runner.sim.set_object_pose('microwave', [0.75, 0.12, -0.1], pb.getQuaternionFromEuler([0, 0, -0.3]))
        t = time.time()
        st.update(runner.perceive(), grow_seconds=0.05)
        update.append(time.time() - t)
        t = time.time()
        cost2, edges2 = st.plan(runner.sim.joint_positions('left'))
        replan.append(time.time() - t)
        found.append([bool(edges), bool(edges2)])
        stats.append(dict(st.stats))
    out['spatiotemporal'] = {'build_s': build, 'plan_s': plan, 'update_s': update, 'replan_s': replan,
                             'path_found_before_after_move': found, 'planner_stats': stats,
                             'mean_replan_incl_update_s': float(np.mean(np.add(update, replan)))}
    atomic_write_json(args.out, out)
    for k, v in out.items():
        print(f'{k}: {v}')


if __name__ == '__main__':
    main()
