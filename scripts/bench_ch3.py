#!/usr/bin/env python3
"""Benchmark of chapter 3 movement adaptation: a 200-step 7-DOF imitation with 1..3 obstacles.

Compares the prebuilt parametric MPC (MPCAdapter, SX virtual machine and compiled C; obstacle
constraints on every body sphere of the arm) with a straightforward casadi Opti implementation of the
same formulation that rebuilds the NLP at every step, and times ProMP conditioning.  The per-step p99
is reported as a ratio to the 10 ms budget of Baxter's 100 Hz control cycle.  Results are printed and written to report/ch3/bench_ch3.json.
The rebuild baseline is slow (~0.1-0.2 s per step), so it runs on the first --opti-steps steps (default
20) and the ratios compare mean time per step over those same steps (warm-started adapter steps).
"""
import argparse
import os
import sys
import time

import casadi as ca
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros import storage  # noqa: E402
from manip_learning_ros.robot.kinematics import BaxterArm  # noqa: E402
from manip_learning_ros.adaptation.mpc_adapter import STRIDE, MPCAdapter  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.adaptation.promp import ProMP  # noqa: E402
from manip_learning_ros.adaptation.reward_features import (CASADI_OPS, WeightLayout, casadi_step_reward,  # noqa: E402
                                                            control_step)
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos  # noqa: E402

BUDGET_S = 0.01   # one MPC step per Baxter control cycle (100 Hz)


def opti_rebuild_adapt(arm, y_D, sigma_D, obstacles, w, horizon=11, stride=STRIDE, margin=1e-3, n_steps=None):
    """Same MPC (Eq. 3.12: nodes t + 1 and then every `stride` steps, body spheres kept out of the obstacles),
    but a new casadi Opti problem is built and solved at every step (first n_steps steps only when given)."""
    T, d = y_D.shape[0] - 1, y_D.shape[1]
    lay = WeightLayout(d)
    n_max = lay.n_obstacles
    P_D = arm.fk_positions(y_D)
    ev = np.exp(-sigma_D)
    obs = np.tile([10.0, 10.0, 10.0, 1.0], (n_max, 1))
    obs[:len(obstacles)] = obstacles
    w_eff = w.copy()
    for k in range(len(obstacles), n_max):
        w_eff[lay.O[k]] = 0.0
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
            f += steps[j] * casadi_step_reward(Y[:, j], Y[:, j], ca.DM(y_D[tt]), ca.DM(ev[tt]), fk(Y[:, j]),
                                               ca.DM(P_D[tt]), ca.DM(obs), ca.DM(w_eff), lay)
            f += w_eff[lay.C] * control_step(CASADI_OPS, Y[:, j], prev, d) / max(steps[j], 1)
            points = body(Y[:, j])
            for k in range(n_max):
                for i, rho in enumerate(arm.body_radii):
                    diff = points[:, i] - ca.DM(obs[k, :3])
                    opti.subject_to(ca.dot(diff, diff) >= (obs[k, 3] + rho + margin) ** 2)
            if tt >= T:
                opti.subject_to(Y[:, j] == ca.DM(y_D[T]))
            else:
                opti.subject_to(opti.bounded(arm.lower, Y[:, j], arm.upper))
            opti.set_initial(Y[:, j], y_D[tt])
        opti.minimize(-f)
        opti.solver('ipopt', {'print_time': False}, {'print_level': 0, 'sb': 'yes', 'tol': 1e-6})
        sol = opti.solve()
        y.append(np.array(sol.value(Y[:, 0])).ravel())
        times.append(time.perf_counter() - start)
    return np.array(y), np.array(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--no-opti', action='store_true', help='skip the rebuild-every-step baseline')
    ap.add_argument('--opti-steps', type=int, default=20, help='steps of the rebuild baseline (0: all 200)')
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
    results = {'promp_condition_ms_median': 1e3 * float(np.median(cond)), 'cases': []}
    t0 = time.perf_counter()
    vm = MPCAdapter(arm)
    build_vm = time.perf_counter() - t0
    t0 = time.perf_counter()
    compiled = MPCAdapter(arm, compiled=True)
    build_c = time.perf_counter() - t0
    print(f'build: SX VM {build_vm:.2f} s; compiled {build_c:.2f} s ({compiled.compile_status})')
    w = WeightLayout().initial()
    for n in (1, 2, 3):
        obstacles = np.array([[*centres[k], radii[k]] for k in range(n)])
        row = {'n_obstacles': n}
        for name, adapter in (('vm', vm), ('compiled', compiled)):
            res = adapter.adapt(y_D, sigma_D, obstacles, w)
            if not res.success:
                raise RuntimeError(f'{n} obstacle(s), MPCAdapter[{name}]: {res.reason}')
            row[name] = {'success': res.success, 'total_s': res.total_time,
                         'mean_ms': 1e3 * float(np.mean(res.solve_times)),
                         'median_ms': 1e3 * float(np.median(res.solve_times)),
                         'p99_ms': 1e3 * float(np.percentile(res.solve_times, 99)),
                         'max_ms': 1e3 * float(np.max(res.solve_times)),
                         'p99_over_budget': float(np.percentile(res.solve_times, 99)) / BUDGET_S,
                         'mean_iterations': float(np.mean(res.iterations)),
                         'min_clearance_m': res.min_clearance.tolist()}
            row[name + '_y'] = res.y
            row[name + '_times'] = res.solve_times
            print(f'{n} obstacle(s), MPCAdapter[{name}]: success={res.success} total {res.total_time:.3f} s, '
                  f'per step mean {row[name]["mean_ms"]:.2f} / median {row[name]["median_ms"]:.2f} / '
                  f'p99 {row[name]["p99_ms"]:.2f} ({row[name]["p99_over_budget"]:.2f}x the 10 ms budget) / '
                  f'max {row[name]["max_ms"]:.1f} ms, clearance {np.round(res.min_clearance, 4)}')
        if not args.no_opti:
            n_opt = args.opti_steps or None
            y_o, times_o = opti_rebuild_adapt(arm, y_D, sigma_D, obstacles, w, n_steps=n_opt)
            k = len(times_o)
            row['opti_rebuild'] = {'steps': k, 'total_s': float(times_o.sum()), 'mean_ms': 1e3 * float(times_o.mean()),
                                   'max_diff_to_adapter_rad': float(np.max(np.abs(y_o - row['vm_y'][:k + 1])))}
            ratio_vm = float(times_o.mean() / np.mean(row['vm_times'][:k]))
            ratio_c = float(times_o.mean() / np.mean(row['compiled_times'][:k]))
            row['speedup_vm'], row['speedup_compiled'] = ratio_vm, ratio_c
            print(f'{n} obstacle(s), Opti rebuilt every step (first {k} steps): per step '
                  f'{1e3 * times_o.mean():.2f} ms vs adapter {1e3 * np.mean(row["vm_times"][:k]):.2f} ms (VM), '
                  f'{1e3 * np.mean(row["compiled_times"][:k]):.2f} ms (compiled) on the same steps -> ratio '
                  f'{ratio_vm:.1f}x (VM), {ratio_c:.1f}x (compiled); '
                  f'max |y_opti - y_adapter| = {row["opti_rebuild"]["max_diff_to_adapter_rad"]:.2e} rad')
        row.pop('vm_times')
        row.pop('compiled_times')
        row['max_diff_vm_compiled_rad'] = float(np.max(np.abs(row.pop('vm_y') - row.pop('compiled_y'))))
        results['cases'].append(row)
    storage.atomic_write_json(args.out, results)
    print(f'written {args.out}')


if __name__ == '__main__':
    main()
