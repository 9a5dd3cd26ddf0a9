#!/usr/bin/env python3
"""Chapter 4 benchmark: episodes per second (plan + execute), wall time of the learning run (the shipped
policy's full 625-state run: its recorded wall and per-state worker seconds; Algorithm 3 re-run now on
--grid-sample random states of the full grid, 2 workers, extrapolated to 625 and compared with the recorded
seconds of the same states), the speed-up of learning from 1 to 2 workers (local pool and Dask LocalCluster),
planning / re-planning time of the spatiotemporal planner, PRM*'s searches on the reach transits.

.venv/bin/python scripts/bench_ch4.py [--episodes 20] [--workers 2] [--parts episodes speedup planner transits]
    [--replans 30] [--transit-states 40] [--seed 1]

--parts runs only those parts (default all) and replaces only their entries of --out.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.sequential import EpisodeRunner, load_task, state_range, training_states  # noqa: E402
from manip_learning_ros.storage import atomic_write_json, read_json  # noqa: E402
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy, learn_policy, sample_subgoals  # noqa: E402


PARTS = ('episodes', 'speedup', 'planner', 'transits')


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


def transits(runner, args):
    """PRM* searches on the reach transits (home -> the pre-grasp entry of subgoals drawn from N(mu0, Sigma_g))
    at --transit-states random grid states, a fresh planner per query (no roadmap reuse, no warm start), the
    queries whose straight segment is blocked: success, collision-free (the checker's margin), path length
    and its ratio to the straight distance, CPU seconds per query."""
    from manip_learning_ros.sequential.primitive_planning import PrimitivePlanner
    task = runner.task
    grid = training_states(task, 1)
    rng = np.random.default_rng(args.seed)
    depends = task.planning(0).depends
    rows, load_before = [], os.getloadavg()
    for s in grid[rng.choice(len(grid), args.transit_states, replace=False)]:
        runner.set_state(s)
        runner.sim.reset()
        scene = task.impl.plan_scene(runner, runner.perceive())
        for g in sample_subgoals(task.mu0, task.sigma, task.bounds, 4, rng):
            values = {j: float(g[j]) for j in depends}
            q_entry, _ = scene.entry(0, values)
            if q_entry is None:
                continue
            scene.setup_transit(0, values)
            planner = PrimitivePlanner(runner.checker, runner.arm.lower, runner.arm.upper, runner.delta,
                                       seed=len(rows))
            q_home = runner.sim.joint_positions('left')
            cpu = time.process_time()
            res = planner.plan(q_home, q_entry)
            cpu = time.process_time() - cpu
            if not planner.direct:
                rows.append({'ok': bool(res.success), 'valid': bool(res.success and runner.checker.path_valid(res.path)),
                             'cpu_s': cpu, 'length': res.length if res.success else None,
                             'straight': float(np.linalg.norm(q_entry - q_home))})
    ok = [r for r in rows if r['ok']]
    return {'states': args.transit_states, 'searches': len(rows), 'success': len(ok),
            'collision_free': sum(r['valid'] for r in rows),
            'cpu_s_median': float(np.median([r['cpu_s'] for r in rows])), 'cpu_s_max': float(max(r['cpu_s'] for r in rows)),
            'length_median': float(np.median([r['length'] for r in ok])),
            'length_to_straight_median': float(np.median([r['length'] / r['straight'] for r in ok])),
            'load_average_before_after': [load_before, os.getloadavg()]}


def _warm(_):
    """Import the episode code in a worker (so that the timed run does not include the imports)."""
    import manip_learning_ros.sequential.episodes  # noqa: F401
    return os.getpid()


def list_schedule(seconds, workers):
    """Makespan (s) of running jobs of the given durations in this order on `workers` workers, each job
    starting on the first free worker (what the pool and the Dask scheduler do with equal workers)."""
    free = [0.0] * int(workers)
    for d in seconds:
        k = int(np.argmin(free))
        free[k] += d
    return max(free)


def _outcomes(recs):
    """Every episode's (success, sequential costs, reason) of learn_policy records, states and iterations in order."""
    return [(ok, J, why) for r in recs for h in r['history']
            for ok, J, why in zip(h['success'], h['sequential_costs'], h['reasons'])]


def _differing(a, b):
    return sum(x != y for x, y in zip(a, b)) + abs(len(a) - len(b))


def _speedup_run(task, states, args, executor, expected=None):
    """One timed learn_policy run: wall s, the records, per-worker busy seconds (setup + episodes)."""
    t0 = time.time()
    _, recs, _ = learn_policy(task, states, args.iterations, 10, 1.0, executor=executor, progress=None,
                              seed=args.seed, expected_seconds=expected)
    wall = time.time() - t0
    busy = {}
    for r in recs:
        busy[r['worker']] = busy.get(r['worker'], 0.0) + r['seconds'] + r['setup_seconds']
    return wall, recs, sorted(busy.values(), reverse=True)


def worker_speedup(task, args):
    """The 1 -> 2 worker speed-up of Algorithm 3 (learn_policy): the same --speedup-states random grid states
    and seeds, learned with 1 worker and then with 2 workers longest first (by the 1-worker run's seconds of
    each state), on the local process pool and on a dask.distributed LocalCluster (worker processes, a real
    scheduler), each warmed up before it is timed. Besides speed-up = wall(1) / wall(2), where the rest of
    the ideal 2x goes: `contention` = the states' summed seconds with 2 workers over those with 1 (> 1: the
    two workers share the cores, with each other and the machine's other load), `imbalance` = the busiest
    worker's seconds over the mean of both, `overhead_s` = wall minus the busiest worker's seconds
    (submission, transfer of the records, worker start), the list-schedule makespans of the 2-worker seconds
    in the submitted order (grid sample) and longest first; and whether the episode outcomes (success,
    sequential costs, reason) agreed between the runs and engines."""
    from manip_learning_ros.sequential.subgoal_learning import episode_pool, stop_pool
    grid = training_states(task, 1)
    states = grid[np.random.default_rng(args.seed).choice(len(grid), args.speedup_states, replace=False)]
    engines = {'pool': lambda w: (episode_pool(w), stop_pool)} if 'pool' in args.speedup_engines else {}
    try:
        from dask.distributed import Client, LocalCluster

        def dask(w):
            cluster = LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
            return client, lambda c: (c.close(), cluster.close())
        if 'dask' in args.speedup_engines:
            engines['dask'] = dask
    except ImportError:
        pass
    out = {'states': len(states), 'iterations': args.iterations, 'episodes_per_state': 10 * args.iterations,
           'load_average_before': os.getloadavg()}
    episodes = {}
    for name, make in engines.items():
        runs, expected = {}, None
        for w in (1, 2):
            ex, stop = make(w)
            try:
                [f.result() for f in [ex.submit(_warm, k) for k in range(4 * w)]]
                runs[w] = _speedup_run(task, states, args, ex, expected)
            finally:
                stop(ex)
            expected = [r['seconds'] + r['setup_seconds'] for r in runs[w][1]]
            print(f'{name}, {w} worker(s): {runs[w][0]:.1f} s', flush=True)
        (wall1, recs1, busy1), (wall2, recs2, busy2) = runs[1], runs[2]
        seconds1, seconds2 = [np.array([r['seconds'] + r['setup_seconds'] for r in recs]) for recs in (recs1, recs2)]
        episodes[name] = _outcomes(recs1)
        out[name] = {'wall_s_1': wall1, 'wall_s_2': wall2, 'speedup': wall1 / wall2,
                     'state_s_sum_1': float(seconds1.sum()), 'state_s_sum_2': float(seconds2.sum()),
                     'state_s_max_1': float(seconds1.max()), 'state_s_min_1': float(seconds1.min()),
                     'contention': float(seconds2.sum() / seconds1.sum()),
                     'busy_s_per_worker_2': busy2, 'imbalance': float(busy2[0] / (seconds2.sum() / 2)),
                     'overhead_s_1': wall1 - busy1[0], 'overhead_s_2': wall2 - busy2[0],
                     'makespan_submitted_order_s': float(list_schedule(seconds2, 2)),
                     'makespan_longest_first_s': float(list_schedule(sorted(seconds2, reverse=True), 2)),
                     'episodes': len(episodes[name]),
                     'differing_episodes_1_2_workers': _differing(episodes[name], _outcomes(recs2))}
    if len(episodes) == 2:
        out['differing_episodes_pool_dask'] = _differing(episodes['pool'], episodes['dask'])
    out['load_average_after'] = os.getloadavg()
    return out


def replanning(runner, args):
    """Algorithm 4 planning and re-planning times on --replans random scenarios: the microwave at a random pose
    of the training range (build: first update with 0.3 s of roadmap growth; plan from the home posture), then
    moved by up to 5 cm per axis and 0.2 rad of yaw (clipped to the range) while the arm is 40 % along the
    planned reach; the re-plan is the perception update (0.05 s of growth, grasps, edges) plus the lazy
    search from there, with the closed loop's resampling when no sequence of the samples is feasible. The
    re-plan is reported in wall seconds and in this process's CPU seconds (what it would take on a machine
    it has to itself, roughly; the roadmap growth is bounded in wall time), with the load average."""
    import pybullet as pb
    from manip_learning_ros.sequential.spatiotemporal_roadmap import SpatiotemporalRoadmap, _reach_path
    policy = SubgoalPolicy.load(share_path('data', 'subgoal_policies', 'microwave.json'))
    lo, hi = state_range(runner.task)
    rng = np.random.default_rng(args.seed)
    rows, load_before = [], os.getloadavg()
    for k in range(args.replans):
        start = rng.uniform(lo, hi)
        moved = np.clip(start + rng.uniform(-1, 1, 4) * [0.05, 0.05, 0.05, 0.2], lo, hi)
        runner.set_state(start)
        runner.sim.reset()
        st = SpatiotemporalRoadmap(runner, policy, seed=k)
        row = {'start': start.round(4).tolist(), 'moved_to': moved.round(4).tolist()}
        t = time.perf_counter()
        st.update(runner.perceive(), grow_seconds=0.3)
        row['build_s'] = time.perf_counter() - t
        t = time.perf_counter()
        _, edges, _ = st.plan_or_resample(runner.sim.joint_positions('left'), after_move=False)
        row['plan_s'] = time.perf_counter() - t
        row['planned'] = bool(edges)
        if edges:
            reach = _reach_path(edges)[0]
            q = reach[int(0.4 * (len(reach) - 1))]
            runner.sim.set_object_pose('microwave', moved[:3], pb.getQuaternionFromEuler([0, 0, moved[3]]))
            t, cpu = time.perf_counter(), time.process_time()
            st.update(runner.perceive(), grow_seconds=0.05)
            row['update_s'] = time.perf_counter() - t
            t = time.perf_counter()
            _, edges, row['resamples'] = st.plan_or_resample(q, after_move=True)
            row['replan_s'] = time.perf_counter() - t
            row['replan_incl_update_s'] = row['update_s'] + row['replan_s']
            row['replan_incl_update_cpu_s'] = time.process_time() - cpu
            row['replanned'] = bool(edges)
        rows.append(row)
        print(f'scenario {k}:', json.dumps({key: round(v, 3) if isinstance(v, float) else v for key, v in row.items()}))
    done = [r for r in rows if r.get('replanned')]
    ok = [r['replan_incl_update_s'] for r in done]
    cpu = [r['replan_incl_update_cpu_s'] for r in done]
    failed = [r['replan_incl_update_s'] for r in rows if r['planned'] and not r['replanned']]
    ratio = [r['replan_incl_update_s'] / (r['build_s'] + r['plan_s']) for r in done]
    summary = {'scenarios': len(rows), 'planned': sum(r['planned'] for r in rows), 'replanned': len(ok),
               'first_plan_incl_build_median_s': float(np.median([r['build_s'] + r['plan_s'] for r in rows])),
               'replan_to_first_plan_median_ratio': float(np.median(ratio)) if ok else None,
               'replan_incl_update_median_s': float(np.median(ok)) if ok else None,
               'replan_incl_update_p90_s': float(np.percentile(ok, 90)) if ok else None,
               'replan_incl_update_max_s': float(np.max(ok)) if ok else None,
               'replans_under_0.5_s': int(np.sum(np.array(ok) < 0.5)),
               'replan_incl_update_cpu_median_s': float(np.median(cpu)) if ok else None,
               'replan_incl_update_cpu_p90_s': float(np.percentile(cpu, 90)) if ok else None,
               'replan_incl_update_cpu_max_s': float(np.max(cpu)) if ok else None,
               'load_average_1_5_15_min': {'before': load_before, 'after': os.getloadavg()},
               'replans_with_resampling': sum(r['resamples'] > 0 for r in done),
               'no_plan_after_move_s': failed}
    return {'summary': summary, 'scenarios': rows}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--episodes', type=int, default=20)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--iterations', type=int, default=2)
    ap.add_argument('--grid-sample', type=int, default=8, help='random grid states learned for the run time')
    ap.add_argument('--replans', type=int, default=30, help='random re-planning scenarios')
    ap.add_argument('--speedup-states', type=int, default=12, help='grid states learned for the 1 -> 2 worker speed-up')
    ap.add_argument('--speedup-engines', nargs='+', choices=('pool', 'dask'), default=['pool', 'dask'],
                    help='engines of the speed-up part (Dask only if installed)')
    ap.add_argument('--transit-states', type=int, default=40, help='grid states of the PRM* transit searches')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--out', default='report/ch4/bench.json')
    ap.add_argument('--parts', nargs='+', choices=PARTS, default=list(PARTS),
                    help='episodes: episode rate and learning run time; speedup: 1 -> 2 workers; planner: '
                    're-planning; transits: PRM* searches of the reach transits; only their entries of --out are '
                    'replaced')
    args = ap.parse_args()
    task = load_task('microwave')
    runner = EpisodeRunner(task)
    out = read_json(args.out) if os.path.isfile(args.out) else {}
    if 'episodes' in args.parts:
        out.update(episodes(runner, args))
    if 'speedup' in args.parts:
        out['worker_speedup'] = worker_speedup(task, args)
    if 'planner' in args.parts:
        out['spatiotemporal'] = replanning(runner, args)
    if 'transits' in args.parts:
        out['prm_transits'] = transits(runner, args)
    atomic_write_json(args.out, out)
    for k, v in out.items():
        print(f"{k}: {v['summary'] if k == 'spatiotemporal' else v}")


if __name__ == '__main__':
    main()
