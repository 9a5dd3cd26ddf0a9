#!/usr/bin/env python3
"""Evidence for thesis chapter 3 (Figs. 3.4-3.7) with the PyBullet simulator, written to report/ch3/.

* Fig. 3.4: ProMP learned from the shipped transfer demos, conditioned on the start/target of a held-out
  demo: joint s0 mean with the +-2 sigma band and the side-view gripper path, next to the held-out demo.
* Leaking bottle (Sec. 3.5.2, scene table_bowl, obstacle bowl, preference "around") and knife with a
  fragile obstacle (scene knife_fragile, obstacle duck, preference "above").  Learning situation (the first
  random one whose initial adaptation does not already take the preferred side): the imitation cuts
  the obstacle sphere; adaptation with the initial weights (w_D = 30, w_C = 10, w_E = 0)
  avoids it; the operator feedback y_bar = feedback_trajectories.nudge(arm, y, obstacle, preference)
  (the code behind `feedback_tool nudge around|above`) is given for the adapted trajectory y and kept
  fixed while Algorithm 2 iterates (adapt with w(i), update): learning curve e(i) (Fig. 3.6b).
  Then Algorithm 2 as written, over new contexts x_c(i): in each of --practice new situations the robot
  adapts with the current w and the operator gives the same kind of nudge only where it does not take
  the preferred side.  Feedback in one situation also teaches that situation's incidental directions
  (e.g. "not toward the far side" when the robot went around there, a horizontal w_dev); feedback over
  several situations keeps what they share, the preferred side.
  Then N new random situations (new start/target, new obstacle position): imitation, adaptation with
  the initial weights and with the learned weights; the learned one is EXECUTED in the simulator.
* Situations: start/target gripper positions drawn from the demo boxes (transfer_demonstrations),
  joint start/target by IK with the gripper pointing down (seeded with the ProMP prior's ends), the
  imitation y_D by ProMP conditioning; start and target at least MIN_TRANSFER = 0.38 m apart, so
  that the obstacle does not span the whole transfer, and both at least END_CLEARANCE = 5 cm outside
  the (inflated) sphere: the learned deviation reward decays with the distance to the obstacle and
  must not act on the very first / last steps (kinks there, see reward_features).  The obstacle body is placed (set_object_pose, fixed body) so
  that its perceived sphere (sim.obstacle_spheres(), the AABB sphere) is centred under the imitation at
  a random phase 0.45-0.55, a fraction of its radius below the path (bowl 70-85 %, so that the shortest
  avoidance tends to go above; duck 10-35 %, shortest avoidance tends to go around; imitation penetration >= 1 cm): the imitation penetrates the sphere.
  The obstacles stand in the air (as on a stand) because on the table top their spheres (tops at
  0.05 / 0.07 m in the base frame) lie below the demonstrated transfer paths (gripper z 0.0-0.17 m).
  The MPC obstacle is that sphere inflated by the gripper's size (GRIPPER_SIZE = 3 cm: E(y) is the
  finger-tip frame and the fingers reach 4.4 cm sideways; without it the fingers touch the bowl while
  the frame keeps 1 mm from the sphere).  Imitation penetration is reported against the perceived
  (uninflated) sphere, clearances of the adaptation against the inflated one.
* Execution: sim reset at y(0), obstacle placed, the adapted 201-step trajectory sent with equal time
  steps over arm_motion.execution_timing (6 s, stretched if a step needs more than 50 % of a URDF
  velocity limit) with finite-difference velocities (cubic Hermite interpolation in the simulator stays
  below 1.5x the step's mean velocity, so below the limit); reported: contact events with the obstacle, gripper RMS tracking error, duration.
* Side rule: at the step c where the imitation passes closest to the obstacle centre,
  u = (E(y(c)) - O) / ||E(y(c)) - O||: "above" if u_z >= ||u_xy|| (elevation >= 45 deg), "below" if
  -u_z >= ||u_xy||, otherwise "around".
e(i) is measured in joint space against the fixed feedback, which the MPC cannot reproduce exactly
(other posture / timing), so it converges to a plateau above 0.
Exit status 1 if any check fails (the failed checks are printed).
"""
import argparse
import os
import sys
import time

import matplotlib
import numpy as np

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros import storage  # noqa: E402
from manip_learning_ros.robot.baxter_simulation import BaxterSimulation  # noqa: E402
from manip_learning_ros.adaptation.coactive_learning import CoactiveLearner, learning_error  # noqa: E402
from manip_learning_ros.adaptation.feedback_trajectories import nudge  # noqa: E402
from manip_learning_ros.robot.kinematics import BaxterArm  # noqa: E402
from manip_learning_ros.robot.arm_motion import execution_timing  # noqa: E402
from manip_learning_ros.adaptation.mpc_adapter import MPCAdapter  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.adaptation.promp import ProMP, resample_demo  # noqa: E402
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos, obstacle_situation  # noqa: E402

# name, scene, obstacle body, preference, sphere centre depth below the imitation (fraction of the radius)
SCENARIOS = (('leaking_bottle', 'table_bowl', 'bowl', 'around', (0.7, 0.85)),
             ('knife_fragile', 'knife_fragile', 'duck', 'above', (0.1, 0.35)))
NOMINAL_DURATION = 6.0
FEEDBACK_MARGIN = 0.04
MIN_TRANSFER = 0.38   # m between start and target (the obstacle sphere is 0.2-0.3 m wide)
END_CLEARANCE = 0.05  # m of start / target outside the (inflated) obstacle sphere
GRIPPER_SIZE = 0.03   # E(y) is the finger-tip frame; the fingers reach 4.4 cm sideways of it
FIG_3_6B = 'leaking_bottle'   # the scenario of the thesis' learning curve


def classify_side(P, P_D, obstacle):
    """'above' / 'below' / 'around' by the rule of the module docstring."""
    c = int(np.argmin(np.linalg.norm(P_D - obstacle[:3], axis=1)))
    u = P[c] - obstacle[:3]
    u = u / np.linalg.norm(u)
    horiz = np.linalg.norm(u[:2])
    if u[2] >= horiz:
        return 'above'
    if -u[2] >= horiz:
        return 'below'
    return 'around'


def clearance(P, obstacle):
    return float(np.min(np.linalg.norm(P - obstacle[:3], axis=1)) - obstacle[3])


class World:
    """Simulator with one scenario's obstacle body, placed so that its perceived sphere is where wanted."""

    def __init__(self, scene, name):
        self.sim = BaxterSimulation(scene, scene_overrides={'objects': {name: {'fixed': True}}})
        self.name = name
        pos, self.quat = self.sim.object_pose(name)
        centre, self.radius = self.sim.obstacle_spheres()[name]
        self.offset = np.asarray(centre) - np.asarray(pos)    # sphere centre relative to the body origin

    def place(self, centre):
        """Put the body so that its sphere centre is at `centre`; return the perceived [x, y, z, r]."""
        self.sim.set_object_pose(self.name, np.asarray(centre) - self.offset, self.quat)
        c, r = self.sim.obstacle_spheres()[self.name]
        return np.r_[c, r]

    def execute(self, arm, y, obstacle_centre):
        """Reset at y(0), place the obstacle, execute y; (status, contacts, tracking, duration)."""
        self.sim.reset({'left': y[0]})
        self.place(obstacle_centre)
        self.sim.clear_contacts()
        times, velocities = execution_timing(arm, y, NOMINAL_DURATION)
        duration = times[-1]
        status, tracking = self.sim.execute_trajectory('left', arm.joint_names, times, y, velocities)
        return status, self.sim.contact_events(objects=[self.name]), tracking, duration


def make_situation(rng, promp, arm, world, depth):
    """Random start/target and obstacle on the imitation path (module docstring); the obstacle body is
    placed where the situation wants its sphere."""
    _, _, y_D, sigma_D, centre = obstacle_situation(rng, promp, arm, world.radius, depth, GRIPPER_SIZE,
                                                    MIN_TRANSFER, END_CLEARANCE)
    world.sim.reset({'left': y_D[0]})
    obstacle = world.place(centre)
    return y_D, sigma_D, obstacle, obstacle + np.r_[0.0, 0.0, 0.0, GRIPPER_SIZE]


def fig_3_4(promp, arm, held, out):
    truth = resample_demo(held['stamps'], held['positions'], promp.n_steps)
    start = time.perf_counter()
    y_D, sigma_D = promp.condition(truth[0], truth[-1])
    cond_ms = 1e3 * (time.perf_counter() - start)
    prior, _ = promp.prior()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for label, Y, style in (('prior mean', prior, 'k:'), ('imitation y_D', y_D, 'b-'), ('held-out demo', truth, 'g--')):
        P = arm.fk_positions(Y)
        a.plot(P[:, 1], P[:, 2], style, label=label)
    P0 = arm.fk_positions(truth[[0, -1]])
    a.plot(P0[:, 1], P0[:, 2], 'bx', ms=10, label='new start / target')
    a.invert_xaxis()
    a.set_xlabel('y [m]')
    a.set_ylabel('z [m]')
    a.set_title('(a) gripper path (side view)')
    a.legend(fontsize=8)
    t = np.arange(promp.n_steps + 1)
    sd = np.sqrt(sigma_D[:, 0])
    b.fill_between(t, y_D[:, 0] - 2 * sd, y_D[:, 0] + 2 * sd, color='b', alpha=0.2, label='+-2 sigma')
    b.plot(t, prior[:, 0], 'k:', label='prior mean')
    b.plot(t, y_D[:, 0], 'b-', label='imitation y_D')
    b.plot(t, truth[:, 0], 'g--', label='held-out demo')
    b.set_xlabel('t')
    b.set_ylabel('s0 [rad]')
    b.set_title('(b) joint s0')
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out, 'fig3_4_promp.png'), dpi=110)
    plt.close(fig)
    inside = np.abs(truth - y_D) <= 2 * np.sqrt(sigma_D)
    return {'rms_error_conditioned_rad': float(np.sqrt(np.mean((y_D - truth) ** 2))),
            'rms_error_prior_rad': float(np.sqrt(np.mean((prior - truth) ** 2))),
            'start_error_rad': float(np.max(np.abs(y_D[0] - truth[0]))),
            'target_error_rad': float(np.max(np.abs(y_D[-1] - truth[-1]))),
            'fraction_inside_2sigma': float(np.mean(inside)), 'condition_ms': cond_ms,
            'sigma_s0_start_mid_end': [float(sigma_D[0, 0]), float(sigma_D[promp.n_steps // 2, 0]),
                                       float(sigma_D[-1, 0])]}


def plot_paths(ax_top, ax_side, curves, obstacle):
    for label, P, style in curves:
        ax_top.plot(P[:, 1], P[:, 0], style, label=label)
        ax_side.plot(P[:, 1], P[:, 2], style, label=label)
    for ax, (a, b) in ((ax_top, (1, 0)), (ax_side, (1, 2))):
        ax.add_patch(plt.Circle((obstacle[a], obstacle[b]), obstacle[3], color='tab:red', alpha=0.3))
        ax.set_aspect('equal')
        ax.grid(True, alpha=0.3)
        ax.invert_xaxis()
        ax.set_xlabel('y [m]')
    ax_top.set_ylabel('x [m]')
    ax_side.set_ylabel('z [m]')


def scenario(name, scene, body, mode, depth, promp, arm, adapter, out, iterations, practice_situations, n_new, seed):
    world = World(scene, body)
    rng = np.random.default_rng(seed)
    path = os.path.join(out, f'{name}_learner.json')
    storage.discard(path)                       # every scenario starts from the initial weights
    learner = CoactiveLearner(path, arm=arm)
    w0 = learner.weights.copy()
    for _ in range(20):   # learning situation: the robot does not already take the preferred side
        y_D, sigma_D, perceived, obstacle = make_situation(rng, promp, arm, world, depth)
        P_D = arm.fk_positions(y_D)
        first = adapter.adapt(y_D, sigma_D, obstacle[None], w0)
        if first.success and classify_side(arm.fk_positions(first.y), P_D, obstacle) != mode:
            break
    else:
        raise RuntimeError(f'{name}: no learning situation where the initial adaptation avoids differently')
    y_bar = nudge(arm, first.y, obstacle[None], mode, margin=FEEDBACK_MARGIN)
    P_bar = arm.fk_positions(y_bar)
    curve, adapted, w_hist = [], first, [w0]
    for i in range(iterations):
        learner.set_adapted(adapted.y, y_D, sigma_D, obstacle[None])
        curve.append(learner.feedback(y_bar)['error'])
        w_hist.append(learner.weights.copy())
        adapted = adapter.adapt(y_D, sigma_D, obstacle[None], learner.weights)
        if not adapted.success:
            raise RuntimeError(f'{name}: adaptation at iteration {i + 1} failed: {adapted.reason}')
    curve.append(learning_error(y_bar, adapted.y))
    practice = []   # Algorithm 2 over new contexts x_c(i): feedback only where the robot is not yet as preferred
    for _ in range(practice_situations):
        yp, sp, _, op = make_situation(rng, promp, arm, world, depth)
        res = adapter.adapt(yp, sp, op[None], learner.weights)
        side = classify_side(arm.fk_positions(res.y), arm.fk_positions(yp), op) if res.success else 'failed'
        practice.append({'side': side, 'feedback': res.success and side != mode})
        if practice[-1]['feedback']:
            learner.set_adapted(res.y, yp, sp, op[None])
            learner.feedback(nudge(arm, res.y, op[None], mode, margin=FEEDBACK_MARGIN))
            w_hist.append(learner.weights.copy())
    learn = {'imitation_clearance_m': clearance(P_D, perceived), 'obstacle': perceived.tolist(),
             'initial_side': classify_side(arm.fk_positions(first.y), P_D, obstacle),
             'initial_min_clearance_m': float(np.min(first.step_clearance)),
             'feedback_side': classify_side(P_bar, P_D, obstacle),
             'feedback_min_clearance_m': clearance(P_bar, obstacle),
             'learned_side': classify_side(arm.fk_positions(adapted.y), P_D, obstacle),
             'learning_curve_e': curve, 'practice': practice, 'weight_names': learner.layout.names(),
             'weights': [w.tolist() for w in w_hist]}
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    plot_paths(axes[0, 0], axes[1, 0], [('imitation', P_D, 'k:'), ('adapted, initial w', arm.fk_positions(first.y), 'b-'),
                                        (f'feedback nudge {mode}', P_bar, 'g--'),
                                        (f'adapted after {iterations} updates', arm.fk_positions(adapted.y), 'm-')],
               obstacle)
    axes[0, 0].set_title(f'{name}: learning situation')
    axes[0, 0].legend(fontsize=7)
    rows = []
    for k in range(n_new):
        yn, sn, perc, on = make_situation(rng, promp, arm, world, depth)
        PnD = arm.fk_positions(yn)
        row = {'situation': k + 1, 'obstacle': perc.tolist(), 'imitation_clearance_m': clearance(PnD, perc)}
        status, contacts, _, _ = world.execute(arm, yn, on[:3])
        row['imitation_sim'] = {'state': status.state, 'contact': bool(contacts)}
        init = adapter.adapt(yn, sn, on[None], w0)
        row['initial'] = {'success': init.success, 'reason': init.reason,
                          'side': classify_side(arm.fk_positions(init.y), PnD, on) if init.success else 'failed',
                          'min_clearance_m': float(np.min(init.step_clearance))}
        res = adapter.adapt(yn, sn, on[None], learner.weights)
        row['learned'] = {'success': res.success, 'reason': res.reason,
                          'side': classify_side(arm.fk_positions(res.y), PnD, on) if res.success else 'failed',
                          'min_clearance_m': float(np.min(res.step_clearance)),
                          'mpc_ms_per_step': 1e3 * float(np.mean(res.solve_times))}
        if res.success:
            status, contacts, tracking, duration = world.execute(arm, res.y, on[:3])
            executed = tracking.gripper_actual
            row['learned'].update(sim_state=status.state, sim_error=status.error_string, contact=bool(contacts),
                                  contact_links=sorted({c.robot_link for c in contacts}),
                                  rms_tracking_m=tracking.gripper_rms_error, duration_s=duration,
                                  executed_min_clearance_m=clearance(executed, on))
        if k == 0:
            plot_paths(axes[0, 1], axes[1, 1], [('imitation', PnD, 'k:'),
                                                ('initial w', arm.fk_positions(init.y), 'b-'),
                                                ('learned w (planned)', arm.fk_positions(res.y), 'm-'),
                                                ('learned w (executed in sim)', executed, 'c--')], on)
            axes[0, 1].set_title(f'{name}: new situation 1')
            axes[0, 1].legend(fontsize=7)
        rows.append(row)
    fig.tight_layout()
    fig.savefig(os.path.join(out, f'{name}.png'), dpi=110)
    plt.close(fig)
    world.sim.close()
    learn['new_situations'] = rows
    return learn


def checks_for(name, mode, res):
    rows = res['new_situations']
    ok_rows = [r for r in rows if r['learned']['success'] and r['learned'].get('sim_state') == 'succeeded']
    preferred = sum(r['learned']['side'] == mode for r in rows)
    e = np.asarray(res['learning_curve_e'])
    checks = {
        f'{name}: imitation penetrates the obstacle (learning + all new situations)':
            res['imitation_clearance_m'] < 0 and all(r['imitation_clearance_m'] < 0 for r in rows),
        f'{name}: initial-weight adaptation avoids the obstacle':
            res['initial_min_clearance_m'] >= -1e-6
            and all(r['initial']['success'] and r['initial']['min_clearance_m'] >= -1e-6 for r in rows),
        f'{name}: feedback goes {mode} and clears the obstacle':
            res['feedback_side'] == mode and res['feedback_min_clearance_m'] > 0,
        f'{name}: learned adaptation succeeds and executes in sim (all new situations)': len(ok_rows) == len(rows),
        f'{name}: no sim contact with the obstacle': all(not r['learned'].get('contact', True) for r in rows),
        f'{name}: preferred side {mode} in >= 80 % of new situations': preferred >= 0.8 * len(rows),
    }
    if name == FIG_3_6B:
        checks[f'Fig 3.6b ({name}): e(i) decreases and converges (e_last <= 0.9 e_1, no rise > 0.02 e_1, '
               f'|e_last - e_prev| <= 0.02 e_1)'] = bool(e[-1] <= 0.9 * e[0] and np.all(np.diff(e) <= 0.02 * e[0])
                                                         and abs(e[-1] - e[-2]) <= 0.02 * e[0])
    else:   # reported with its rises (see the closing print), required to end below where it started
        checks[f'{name}: e(i) ends below e_1'] = bool(e[-1] < e[0])
    return checks


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  'report', 'ch3'))
    ap.add_argument('--iterations', type=int, default=6)
    ap.add_argument('--practice', type=int, default=4, help='practice situations of Algorithm 2 after the fixed feedback')
    ap.add_argument('--situations', type=int, default=10)
    ap.add_argument('--only', choices=[s[0] for s in SCENARIOS])
    ap.add_argument('--no-compile', action='store_true')
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    arm = BaxterArm()
    promp = ProMP().fit(load_demos(share_path('data', 'transfer_demos', 'train.json')))
    held = load_demos(share_path('data', 'transfer_demos', 'held_out.json'))
    adapter = MPCAdapter(arm, compiled=not args.no_compile)
    results = {'compile_status': adapter.compile_status, 'fig3_4': fig_3_4(promp, arm, held[0], args.out)}
    f34 = results['fig3_4']
    print('Fig 3.4: RMS conditioned {:.4f} rad vs prior {:.4f} rad, start/target error {:.1e}/{:.1e} rad, '
          '{:.0%} of held-out samples inside +-2 sigma, conditioning {:.3f} ms'.format(
              f34['rms_error_conditioned_rad'], f34['rms_error_prior_rad'], f34['start_error_rad'],
              f34['target_error_rad'], f34['fraction_inside_2sigma'], f34['condition_ms']))
    checks = {'Fig 3.4: conditioning meets start/target (< 1e-3 rad) and beats the prior':
              f34['start_error_rad'] < 1e-3 and f34['target_error_rad'] < 1e-3
              and f34['rms_error_conditioned_rad'] < f34['rms_error_prior_rad']}
    for seed, (name, scene, body, mode, depth) in enumerate(SCENARIOS):
        if args.only and name != args.only:
            continue
        res = scenario(name, scene, body, mode, depth, promp, arm, adapter, args.out, args.iterations, args.practice,
                       args.situations, seed + 11)
        results[name] = res
        print(f'\n{name} (preference {mode}): learning situation: imitation clearance '
              f'{res["imitation_clearance_m"]:+.3f} m, initial adaptation {res["initial_side"]} '
              f'(clearance {res["initial_min_clearance_m"]:+.3f} m), feedback {res["feedback_side"]}, after '
              f'{args.iterations} updates {res["learned_side"]}')
        print('  e(i): ' + ' '.join(f'{e:.4f}' for e in res['learning_curve_e']))
        print('  practice (Algorithm 2 in new situations): ' + ', '.join(
            f'{p["side"]}{" -> feedback" if p["feedback"] else ""}' for p in res['practice']))
        names, w = res['weight_names'], np.asarray(res['weights'])
        changed = [j for j in range(len(names)) if abs(w[-1, j] - w[0, j]) > 0.05]
        print('  weights initial -> final: ' + ', '.join(f'{names[j]} {w[0, j]:.1f}->{w[-1, j]:.1f}'
                                                         for j in changed))
        print('  sit | imit clear | imit contact | initial side | learned side | min clear | contact | '
              'RMS track | duration')
        for r in res['new_situations']:
            L = r['learned']
            print(f'  {r["situation"]:3d} | {r["imitation_clearance_m"]:+9.3f}m | {str(r["imitation_sim"]["contact"]):12s} | '
                  f'{r["initial"]["side"]:12s} | {L["side"]:12s} | {L["min_clearance_m"]:+8.4f}m | '
                  f'{str(L.get("contact", "-")):7s} | {1e3 * L.get("rms_tracking_m", np.nan):6.2f}mm | '
                  f'{L.get("duration_s", np.nan):.2f}s' + ('' if L.get('sim_state', 'succeeded') == 'succeeded'
                                                            else f' sim {L.get("sim_state")}: {L.get("sim_error")}'))
        checks.update(checks_for(name, mode, res))
    results['checks'] = checks
    results['wall_time_s'] = time.time() - t0
    storage.atomic_write_json(os.path.join(args.out, 'evidence_ch3.json'), results)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for name, *_ in SCENARIOS:
        if name in results:
            e = results[name]['learning_curve_e']
            ax.plot(np.arange(1, len(e) + 1), e, 'o-', label=name)
    ax.set_xlabel('iteration i')
    ax.set_ylabel('e(i) [rad^2]')
    ax.set_title('Learning curve under fixed feedback (Fig. 3.6b)')
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, 'fig3_6b_learning_curve.png'), dpi=110)
    print('\nchecks:')
    for k, v in checks.items():
        print(f'  [{"PASS" if v else "FAIL"}] {k}')
    print(f'done in {results["wall_time_s"]:.0f} s -> {args.out}')
    return 0 if all(checks.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
