#!/usr/bin/env python3
"""Benchmark of chapter 3 movement adaptation: a 200-step 7-DOF imitation with 1..3 obstacles, and the 3
obstacles as 4-sphere covers of table objects (12 sphere slots of the NLP, mpc_adapter_node's model).

Compares the prebuilt parametric MPC (MPCAdapter: real-time iteration with the ipopt fallback, SX virtual
machine and compiled C; the compiled NLP solved by ipopt at every step as before; obstacle constraints on
every body sphere of the arm) with a straightforward casadi Opti implementation of the same formulation
that rebuilds the NLP at every step, and times ProMP conditioning.  The per-step median and p99 (wall
clock, and this thread's CPU time) are reported as ratios to the 10 ms budget of Baxter's 100 Hz control
cycle, with the load average of the machine next to them.  The rebuild baseline is slow (~0.1-0.2 s per
step), so it runs on the first --opti-steps steps (default 20) and the ratios compare mean time per step
over those same steps.  The compiled adapters' build times (C generation and gcc, in an empty cache) are
printed with them.  Then the paths of the real-time iteration and of ipopt side by side on --situations
random situations per evidence_ch3 scenario (its situation generator, initial weights and the preferred
side's weight at 30): side taken, length ratio, loops, excess deviation, arm clearance.
Results are printed and written to report/ch3/bench_ch3.json.
"""
import argparse
import os
import resource
import sys
import tempfile
import time

import casadi as ca
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import evidence_ch3  # noqa: E402  (its situation generator, for the side-by-side path quality)
from manip_learning_ros import storage  # noqa: E402
from manip_learning_ros.robot.kinematics import BaxterArm  # noqa: E402
from manip_learning_ros.robot.scenes import COVER_SPACING, collision_balls, models_dir, sphere_cover  # noqa: E402
from manip_learning_ros.adaptation.feedback_trajectories import nearest_approach  # noqa: E402
from manip_learning_ros.adaptation.mpc_adapter import STRIDE, MPCAdapter  # noqa: E402
from manip_learning_ros.adaptation.passages import committed_weights  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.adaptation.promp import ProMP  # noqa: E402
from manip_learning_ros.adaptation.reward_features import (CASADI_OPS, WeightLayout, casadi_step_reward,  # noqa: E402
                                                            control_step, obstacle_lefts)
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos  # noqa: E402
from manip_learning_ros.adaptation import path_quality  # noqa: E402

BUDGET_S = 0.01   # one MPC step per Baxter control cycle (100 Hz)
COVER_MODELS = ('bowl', 'bottle', 'cube')   # the objects whose 4-sphere covers stand in the 3 obstacles' places
COVER_SPHERES = 4   # baxter_sim's obstacle_cover_spheres


def covers(centres, radii, n=COVER_SPHERES):
    """(spheres (3 n, 4), groups): obstacle k as the n-sphere cover (scenes.sphere_cover) of COVER_MODELS[k],
    scaled and moved so that the sphere around the cover is the obstacle sphere (centres[k], radii[k])."""
    spheres, groups = [], []
    for k, (centre, radius) in enumerate(zip(centres, radii)):
        balls = np.concatenate(list(collision_balls(os.path.join(models_dir(), COVER_MODELS[k] + '.urdf'),
                                                    COVER_SPACING).values()))
        cover = np.array([[*c, r] for c, r in sphere_cover(balls, n)])
        around = np.max(np.linalg.norm(cover[:, :3] - cover[:, :3].mean(axis=0), axis=1) + cover[:, 3])
        scale = radius / around
        spheres += [[*(centre + scale * (c[:3] - cover[:, :3].mean(axis=0))), scale * c[3]] for c in cover]
        groups += [k] * n
    return np.array(spheres), np.array(groups)


def opti_rebuild_adapt(arm, y_D, sigma_D, obstacles, w, horizon=11, stride=STRIDE, margin=1e-3, n_steps=None,
                       groups=None, reference=None):
    """Same MPC (Eq. 3.12: nodes t + 1 and then every `stride` steps, body spheres kept out of the obstacles),
    but a new casadi Opti problem is built and solved at every step (first n_steps steps only when given).
    groups: the object (weight slot of w) of each obstacle sphere (default: sphere k is object k); reference:
    the joint path the imitation terms track (default y_D; MPCAdapter.adapt: the chosen passage)."""
    T, d = y_D.shape[0] - 1, y_D.shape[1]
    lay = WeightLayout(d)
    groups = np.arange(len(obstacles)) if groups is None else np.asarray(groups)
    n_max = max(lay.n_obstacles, len(obstacles))
    spheres = WeightLayout(d, n_max)   # one weight slot per sphere, its object's weights (zero: no sphere)
    P_D = arm.fk_positions(y_D)
    y_ref = y_D if reference is None else reference
    P_ref = arm.fk_positions(y_ref)
    ev = np.exp(-sigma_D)
    obs = np.tile([10.0, 10.0, 10.0, 1.0, 1.0, 0.0], (n_max, 1))
    obs[:len(obstacles), :4], obs[:len(obstacles), 4:] = obstacles, obstacle_lefts(P_D, obstacles)
    w_eff = np.zeros(spheres.size)
    w_eff[:lay.P + 1], w_eff[[spheres.B, spheres.S]] = w[:lay.P + 1], w[[lay.B, lay.S]]
    for k, group in enumerate(groups):
        w_eff[spheres.O[k]] = w[lay.O[group]]
    fk, body = arm.casadi_fk_function(), arm.casadi_body_function()
    y = [y_D[0]]
    times = []
    for t in range(T if n_steps is None else min(T, n_steps)):
        start = time.perf_counter()
        opti = ca.Opti()
        Y = opti.variable(d, horizon)
        nodes = np.minimum(t + 1 + stride * np.arange(horizon), T)
        steps = np.diff(np.r_[t, nodes])
        f = 0
        for j, tt in enumerate(nodes):
            prev = ca.DM(y[-1]) if j == 0 else Y[:, j - 1]
            f += steps[j] * casadi_step_reward(Y[:, j], Y[:, j], ca.DM(y_ref[tt]), ca.DM(ev[tt]), fk(Y[:, j]),
                                               ca.DM(P_ref[tt]), ca.DM(obs), ca.DM(w_eff), spheres)
            f += w_eff[spheres.C] * control_step(CASADI_OPS, Y[:, j], prev, d) / max(steps[j], 1)
            points = body(Y[:, j])
            for k in range(n_max):
                for i, rho in enumerate(arm.body_radii):
                    diff = points[:, i] - ca.DM(obs[k, :3])
                    opti.subject_to(ca.dot(diff, diff) >= (obs[k, 3] + rho + margin) ** 2)
            if tt >= T:
                opti.subject_to(Y[:, j] == ca.DM(y_D[T]))
            else:
                opti.subject_to(opti.bounded(arm.lower, Y[:, j], arm.upper))
            opti.set_initial(Y[:, j], y_ref[tt])
        opti.minimize(-f)
        opti.solver('ipopt', {'print_time': False}, {'print_level': 0, 'sb': 'yes', 'tol': 1e-6})
        sol = opti.solve()
        y.append(np.array(sol.value(Y[:, 0])).ravel())
        times.append(time.perf_counter() - start)
    return np.array(y), np.array(times)


def load():
    """'load 1-min/5-min' of the machine, printed next to every timing."""
    return 'load {:.1f}/{:.1f}'.format(*os.getloadavg()[:2])


def timing(res):
    """Per-step timing of an adaptation: wall clock and CPU [ms], ratios to the 10 ms budget, fallbacks."""
    wall, cpu = 1e3 * res.solve_times, 1e3 * res.cpu_times
    return {'success': res.success, 'total_s': res.total_time, 'mean_ms': float(np.mean(wall)),
            'median_ms': float(np.median(wall)), 'p99_ms': float(np.percentile(wall, 99)), 'max_ms': float(np.max(wall)),
            'cpu_median_ms': float(np.median(cpu)), 'cpu_p99_ms': float(np.percentile(cpu, 99)),
            'p99_over_budget': float(np.percentile(wall, 99)) / (1e3 * BUDGET_S),
            'cpu_p99_over_budget': float(np.percentile(cpu, 99)) / (1e3 * BUDGET_S),
            'ipopt_steps': int(np.sum(~res.rti)), 'steps': len(wall), 'mean_iterations': float(np.mean(res.iterations)),
            'min_clearance_m': res.min_clearance.tolist(), 'load': list(os.getloadavg())}


def path_row(arm, res, P_D, true):
    """Whole-path quality of an adaptation against the true obstacle (evidence_ch3's measures)."""
    if not res.success:
        return {'success': False, 'reason': res.reason}
    P = arm.fk_positions(res.y)
    row = dict(path_quality.summary(P, P_D, true), success=True, side=path_quality.passage_side(P, true),
               clearance_m=evidence_ch3.arm_clearance(arm, res.y, true),
               p99_ms=1e3 * float(np.percentile(res.solve_times, 99)), ipopt_steps=int(np.sum(~res.rti)))
    return row


def side_by_side(arm, promp, adapters, n):
    """RTI vs ipopt on n evidence_ch3 situations per scenario, initial weights and the preferred side's."""
    rows = []
    folder = tempfile.mkdtemp(prefix='bench_ch3_')   # the evidence's generated box models
    for seed, (name, mode, kinds, box_size) in enumerate(evidence_ch3.SCENARIOS):
        world = evidence_ch3.World(folder)
        rng = np.random.default_rng(100 + seed)
        for i in range(n):
            y_D, sigma_D, true, perceived, _ = evidence_ch3.make_situation(rng, promp, arm, world, kinds, box_size)
            P_D = arm.fk_positions(y_D)
            for weights in ('initial', mode):
                lay = adapters['rti'].layout
                w = lay.initial()
                if weights != 'initial':
                    w[lay.obstacle(0, 'above' if mode == 'above' else 'beside')] = 30.0
                row = {'scenario': name, 'situation': i, 'weights': weights}
                for key, adapter in adapters.items():
                    row[key] = path_row(arm, evidence_ch3.adapt(adapter, y_D, sigma_D, perceived, w), P_D, true)
                rows.append(row)
                print('  {:14s} {} w {:8s}'.format(name, i, weights) + ''.join(
                    f' | {key}: ' + (f'{r["side"]:7s} length {r["length_ratio"]:.2f}x loops {r["backtracks"]} '
                                     f'excess {r["excess_deviation_m"]:.3f} m clearance {r["clearance_m"]:+.4f} m '
                                     f'p99 {r["p99_ms"]:.1f} ms ipopt steps {r["ipopt_steps"]}' if r['success']
                                     else f'FAILED {r["reason"]}') for key, r in ((k, row[k]) for k in adapters)),
                    flush=True)
        world.sim.close()
    summary = {}
    for key in adapters:
        ok = [r[key] for r in rows if r[key]['success']]
        ratios = [r['length_ratio'] for r in ok]
        summary[key] = {'failed': len(rows) - len(ok), 'length_ratio_median': float(np.median(ratios)) if ok else None,
                        'length_ratio_max': max(ratios, default=None), 'loops': sum(r['backtracks'] for r in ok),
                        'excess_deviation_max_m': max((r['excess_deviation_m'] for r in ok), default=None),
                        'clearance_min_m': min((r['clearance_m'] for r in ok), default=None),
                        'ipopt_steps': sum(r['ipopt_steps'] for r in ok)}
    summary['same_side'] = sum(r['rti'].get('side') == r['ipopt'].get('side') for r in rows)
    summary['paths'] = len(rows)
    return rows, summary


def build_adapters(arm, n_spheres, cache_dir):
    """The SX virtual machine, compiled RTI and compiled ipopt-at-every-step adapters with n_spheres sphere slots,
    and their build times (the compiled one's includes C generation and gcc when cache_dir has no library)."""
    t0 = time.perf_counter()
    vm = MPCAdapter(arm, n_spheres=n_spheres)
    build_vm = time.perf_counter() - t0
    t0, gcc0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    compiled = MPCAdapter(arm, compiled=True, n_spheres=n_spheres, cache_dir=cache_dir)
    build_c, gcc1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    ipopt = MPCAdapter(arm, compiled=True, real_time_iteration=False, n_spheres=n_spheres,
                        cache_dir=cache_dir)   # the same library, cached
    gcc_cpu = gcc1.ru_utime + gcc1.ru_stime - gcc0.ru_utime - gcc0.ru_stime
    print(f'{n_spheres} sphere slots, build: SX VM {build_vm:.2f} s; compiled {build_c:.2f} s (gcc CPU {gcc_cpu:.1f} s; '
          f'{compiled.compile_status}), {load()}')
    return (('vm', vm), ('compiled', compiled), ('compiled_ipopt', ipopt)), {
        'n_spheres': n_spheres, 'build_vm_s': build_vm, 'build_compiled_s': build_c, 'gcc_cpu_s': gcc_cpu,
        'compile_status': compiled.compile_status, 'load': list(os.getloadavg())}


def run_case(args, arm, y_D, sigma_D, w, adapters, label, obstacles, groups):
    """Time every adapter on one obstacle set (groups: the object of each sphere) and the rebuild baseline on its
    first steps; the row of bench_ch3.json."""
    row = {'case': label, 'n_obstacles': len(obstacles) if groups is None else len(set(groups)),
           'n_spheres': len(obstacles)}
    for name, adapter in adapters:
        ctx = adapter.make_context(y_D, sigma_D, obstacles, groups)
        res = adapter.adapt(y_D, sigma_D, ctx, w)   # sets ctx's passage and reference
        if not res.success:
            raise RuntimeError(f'{label}, MPCAdapter[{name}]: {res.reason}')
        row[name] = r = timing(res)
        row[name + '_y'] = res.y
        row[name + '_times'] = res.solve_times
        print(f'{label}, MPCAdapter[{name}]: per step median {r["median_ms"]:.2f} / p99 {r["p99_ms"]:.2f} '
              f'({r["p99_over_budget"]:.2f}x the 10 ms budget) / max {r["max_ms"]:.1f} ms wall clock, CPU median '
              f'{r["cpu_median_ms"]:.2f} / p99 {r["cpu_p99_ms"]:.2f} ms ({r["cpu_p99_over_budget"]:.2f}x); '
              f'{r["ipopt_steps"]} of {r["steps"]} steps by ipopt; clearance {np.round(res.min_clearance, 4)}; '
              f'{load()}')
    if not args.no_opti:
        n_opt = args.opti_steps or None
        w_used = w if ctx.passage is None else committed_weights(   # the weights MPCAdapter.adapt used
            w, adapters[0][1].layout, ctx.passage, ctx.groups[nearest_approach(ctx.p_D, ctx.obstacles)[1]])
        y_o, times_o = opti_rebuild_adapt(arm, y_D, sigma_D, obstacles, w_used, n_steps=n_opt, groups=groups,
                                          reference=ctx.y_ref)
        k = len(times_o)
        row['opti_rebuild'] = {'steps': k, 'total_s': float(times_o.sum()), 'mean_ms': 1e3 * float(times_o.mean()),
                               'max_diff_to_adapter_rad': float(np.max(np.abs(y_o - row['compiled_ipopt_y'][:k + 1])))}
        ratios = {name: float(times_o.mean() / np.mean(row[name + '_times'][:k])) for name, _ in adapters}
        row['speedup'] = ratios
        print(f'{label}, Opti rebuilt every step (first {k} steps): per step {1e3 * times_o.mean():.2f} ms, '
              'adapter on the same steps ' + ', '.join(
                  f'{1e3 * np.mean(row[name + "_times"][:k]):.2f} ms ({name}, {ratios[name]:.1f}x faster)'
                  for name, _ in adapters) +
              f'; max |y_opti - y_ipopt| = {row["opti_rebuild"]["max_diff_to_adapter_rad"]:.2e} rad; {load()}')
    for name, _ in adapters:
        row.pop(name + '_times')
    row['max_diff_vm_compiled_rad'] = float(np.max(np.abs(row['vm_y'] - row['compiled_y'])))
    row['max_diff_rti_ipopt_rad'] = float(np.max(np.abs(row['compiled_y'] - row['compiled_ipopt_y'])))
    print(f'{label}: max |y_rti - y_ipopt| = {row["max_diff_rti_ipopt_rad"]:.2e} rad, '
          f'|y_vm - y_compiled| = {row["max_diff_vm_compiled_rad"]:.2e} rad')
    for name, _ in adapters:
        row.pop(name + '_y')
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--no-opti', action='store_true', help='skip the rebuild-every-step baseline')
    ap.add_argument('--opti-steps', type=int, default=20, help='steps of the rebuild baseline (0: all 200)')
    ap.add_argument('--situations', type=int, default=3,
                    help='evidence situations per scenario for the RTI / ipopt path comparison (0: none)')
    ap.add_argument('--out', default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  'report', 'ch3', 'bench_ch3.json'))
    args = ap.parse_args()
    arm = BaxterArm()
    promp = ProMP().fit(load_demos(share_path('data', 'transfer_demos', 'train.json')))
    demos = load_demos(share_path('data', 'transfer_demos', 'train.json'))
    longest = max(demos, key=lambda demo: np.linalg.norm(demo['start'][:2] - demo['target'][:2]))['positions']
    cond = []
    for _ in range(1000):   # the longest training transfer: 3 obstacles on it leave the arm free at both ends
        t0 = time.perf_counter()
        y_D, sigma_D = promp.condition(longest[0], longest[-1])
        cond.append(time.perf_counter() - t0)
    print(f'ProMP conditioning: median {1e3 * np.median(cond):.3f} ms, max {1e3 * np.max(cond):.3f} ms')
    P_D = arm.fk_positions(y_D)
    centres = [P_D[100], P_D[75] + [0.0, 0.0, 0.02], P_D[125] + [0.02, 0.0, 0.0]]
    radii = [0.06, 0.05, 0.05]
    results = {'promp_condition_ms_median': 1e3 * float(np.median(cond)), 'builds': [], 'cases': []}
    w = WeightLayout().initial()
    cache = tempfile.mkdtemp(prefix='bench_ch3_cache_')   # empty: the builds include C generation and gcc
    adapters, build = build_adapters(arm, 3, cache)
    results['builds'].append(build)
    for n in (1, 2, 3):
        results['cases'].append(run_case(args, arm, y_D, sigma_D, w, adapters, f'{n} obstacle(s)',
                                         np.array([[*centres[k], radii[k]] for k in range(n)]), None))
    compiled, ipopt = adapters[1][1], adapters[2][1]   # for the paths side by side
    cover_adapters, build = build_adapters(arm, 3 * COVER_SPHERES, cache)
    results['builds'].append(build)
    results['cases'].append(run_case(args, arm, y_D, sigma_D, w, cover_adapters,
                                     f'3 obstacles as {COVER_SPHERES}-sphere covers', *covers(centres, radii)))
    if args.situations:
        print(f'paths side by side, real-time iteration (rti) and ipopt at every step (ipopt), {args.situations} '
              'situations per scenario:')
        rows, summary = side_by_side(arm, promp, {'rti': compiled, 'ipopt': ipopt}, args.situations)
        results['side_by_side'] = {'rows': rows, 'summary': summary}
        for key in ('rti', 'ipopt'):
            sm = summary[key]
            print(f'  {key}: {sm["failed"]} failed; length ratio median {sm["length_ratio_median"]:.2f}, max '
                  f'{sm["length_ratio_max"]:.2f}; loops {sm["loops"]}; excess deviation max '
                  f'{sm["excess_deviation_max_m"]:.3f} m; arm clearance min {sm["clearance_min_m"]:+.4f} m '
                  f'(true obstacle; the MPC sees it with 1 cm noise); ipopt steps {sm["ipopt_steps"]}')
        print(f'  same side in {summary["same_side"]} of {summary["paths"]} paths; {load()}')
    storage.atomic_write_json(args.out, results)
    print(f'written {args.out}')


if __name__ == '__main__':
    main()
