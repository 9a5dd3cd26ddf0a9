#!/usr/bin/env python3
"""Evidence for thesis chapter 3 (Figs. 3.4-3.7) with the PyBullet simulator, written to report/ch3/.

* Fig. 3.4: ProMP learned from the shipped transfer demos, conditioned on the start/target of a held-out
  demo: joint s0 mean with the +-2 sigma band and the side-view gripper path, next to the held-out demo.
* Leaking bottle (Sec. 3.5.2, preference "around": a bottle or a box of random size in the way) and knife
  with a fragile object (preference "above": a box of random size in the way), the objects resting on the
  table.  Learning situation (the first random one whose initial adaptation does not already take the
  preferred side): the imitation's arm enters the object; adaptation with the initial weights (w_D = 30,
  w_C = 10, w_E = 0) avoids it; the operator feedback y_bar = feedback_trajectories.nudge(arm, y, object,
  preference) (the code behind `feedback_tool nudge around|above`) is given for the adapted trajectory y
  and kept fixed while Algorithm 2 iterates (adapt with w(i), update): learning curve e(i) (Fig. 3.6b).
  Then the operator's corrections (Algorithm 2 over new contexts x_c(i)), from the initial weights: in
  a new situation where the robot does not pass as preferred, the operator gives the feedback_tool's
  nudge, seeing the executed path and the object where it looks to be (OPERATOR_NOISE = 1 cm per axis
  off its true pose), never its spheres; after 0, 1, 2, 3 corrections the robot adapts the same
  --situations new random situations (new start/target, new object and position), and the last ones are
  EXECUTED in the simulator.  The MPC gets the object with PERCEPTION_NOISE = 1 cm per axis and, knowing
  that, grows its spheres by UNCERTAINTY_K = 2.5 times it (mpc_adapter.inflate_obstacles); sides, clearances
  and contacts are those of the true object.
* Situations: start/target gripper positions drawn from the demo boxes, joint start/target by IK with the
  gripper pointing down, the imitation y_D by ProMP conditioning (transfer_demonstrations.
  transfer_situation), start and target at least MIN_TRANSFER = 0.38 m apart.  The object (the shipped
  bottle, 21 cm tall, or a box of random width and depth 5-14 cm and height 16-30 cm; for the knife a box
  of 5-10 cm and 20-34 cm: shorter ones are passed over with the initial weights already) rests on the table
  (fixed body) at a random point under the imitation (phase 0.3-0.7, 2 cm spread across it, random yaw),
  and the situation is drawn again until the imitation's arm enters the object by 1 cm or more (nothing to
  adapt otherwise; a bowl on the table lies below every demonstrated path, gripper z 0.0-0.17 m) while the
  arm at start and target is END_CLEARANCE = 5 cm outside it (and outside the MPC's grown model of it, else
  the adapter refuses the start or goal posture).  The MPC and the clearances model the object
  as N_SPHERES = 3 spheres fitted to its collision shapes (scenes.sphere_cover: a stack for the bottle, a
  row for a box), one obstacle of the reward (groups: one weight slot); the MPC keeps every sphere of the
  arm's body model out of them (kinematics.BODY_SPHERES: elbow, forearm, wrist, hand, gripper base, the two
  open fingers and the finger-tip point).
* Execution: object placed, sim reset at y(0), the adapted 201-step trajectory sent with equal time
  steps over arm_motion.execution_timing (6 s, stretched if a step needs more than 50 % of a URDF
  velocity limit) with finite-difference velocities (cubic Hermite interpolation in the simulator stays
  below 1.5x the step's mean velocity, so below the limit); reported: contact events with the obstacle, gripper RMS tracking error, duration.
* Path quality on the whole adapted path (adaptation.path_quality): length over the imitation's, loops
  (stretches where the progress along the imitation goes back by more than 1 cm), largest deviation from
  the imitation, and the largest deviation where nothing requires one (points whose nearest imitation
  point is more than 5 cm from the object's spheres).  The side taken is judged from the whole passage
  (path_quality.passage_side): 'around' if no point is over a footprint of the object's spheres, 'above'
  if every point over one is higher than that sphere's centre, 'through' otherwise.  What the geometry
  allows: the shortest path over the MPC's grown model of the object that keeps the imitation's top view
  and the gripper, hand and fingers clear, at most BACK_ON_PATH off the imitation where its whole arm is
  FREE_REACH clear of the object (path_quality.taut_length_ratio of feedback_trajectories.gripper_lift), a
  lower bound of the length ratio of any path over it that meets the deviation goal (the forearm is left out).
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
from manip_learning_ros.adaptation import path_quality  # noqa: E402
from manip_learning_ros.adaptation.feedback_trajectories import displace, gripper_lift, nudge  # noqa: E402
from manip_learning_ros.robot.kinematics import BaxterArm  # noqa: E402
from manip_learning_ros.robot.arm_motion import execution_timing  # noqa: E402
from manip_learning_ros.adaptation.mpc_adapter import MPCAdapter, UNCERTAINTY_K, inflate_obstacles  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.adaptation.promp import ProMP, resample_demo  # noqa: E402
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos, transfer_situation  # noqa: E402
from manip_learning_ros.robot.scenes import models_dir  # noqa: E402

# name, preference, the objects that may stand in the way, the range of a box's width, depth, height (m)
SCENARIOS = (('leaking_bottle', 'around', ('bottle', 'box'), ((0.05, 0.05, 0.16), (0.14, 0.14, 0.30))),
             ('knife_fragile', 'above', ('box',), ((0.05, 0.05, 0.20), (0.10, 0.10, 0.34))))
N_SPHERES = 3                                           # spheres per object (scenes.sphere_cover)
PHASE = (0.3, 0.7)                                      # where along the imitation the object stands
OBJECT = 'object'
BOX_URDF = """<?xml version="1.0"?>
<robot name="box"><link name="base">
  <inertial><origin xyz="0 0 {hz}"/><mass value="0.5"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  <visual><origin xyz="0 0 {hz}"/><geometry><box size="{w} {d} {h}"/></geometry></visual>
  <collision><origin xyz="0 0 {hz}"/><geometry><box size="{w} {d} {h}"/></geometry></collision>
</link></robot>
"""
NOMINAL_DURATION = 6.0
FEEDBACK_MARGIN = 0.06   # m: the nudge clears the object by the open fingers' reach (4.9 cm) and 1 cm
PERCEPTION_NOISE = 0.01   # m per axis on the obstacle centre the MPC is given
OPERATOR_NOISE = 0.01     # m per axis on where the operator sees the obstacle when correcting
MIN_TRANSFER = 0.38   # m between start and target
END_CLEARANCE = 0.05  # m of the arm at start / target outside the object's spheres
MEDIAN_RATIO, MAX_RATIO = 1.3, 1.6   # path length over the imitation's an operator accepts (issue 18)
BACK_ON_PATH = 0.03   # m: largest deviation from the imitation where no obstacle requires one
SEED = 41             # random situations of the first scenario (the second: SEED + 1)
FREE_REACH = 0.05     # m: the imitation's arm this far outside the object needs no detour (quality)


def quality(arm, y, y_D, spheres):
    """Whole-path measures (path_quality.summary) of the joint trajectory y, gripper path, and the deviation
    beyond the object's extent for the arm (path_quality.deviation_where_free: where the imitation's whole arm
    is FREE_REACH outside the object's spheres)."""
    P, P_D = arm.fk_positions(y), arm.fk_positions(y_D)
    free = np.array([np.min(arm.body_clearance(q, spheres)) >= FREE_REACH for q in y_D])
    return dict(path_quality.summary(P, P_D, spheres), free_deviation_m=path_quality.deviation_where_free(P, P_D, free))


def clearance(P, spheres):
    """Clearance of the gripper points P (N, 3) to the object's spheres (K, 4)."""
    return float(np.min(np.linalg.norm(P[:, None, :] - spheres[None, :, :3], axis=2) - spheres[None, :, 3]))


def arm_clearance(arm, y, spheres):
    """Clearance of the arm's body spheres along the joint path y to the object's spheres (K, 4)."""
    return float(min(np.min(arm.body_clearance(q, spheres)) for q in y))


def adapt(adapter, y_D, sigma_D, spheres, w):
    """The MPC adaptation around one object of several perceived spheres (one weight slot: groups 0), grown by
    the perception error (mpc_adapter.inflate_obstacles: UNCERTAINTY_K x PERCEPTION_NOISE)."""
    return adapter.adapt(y_D, sigma_D, adapter.make_context(y_D, sigma_D, spheres, np.zeros(len(spheres), int),
                                                            perception_std=PERCEPTION_NOISE), w)


def model(spheres):
    """The perceived spheres as the MPC models them (grown by the perception error): the context of the learner."""
    return inflate_obstacles(spheres, PERCEPTION_NOISE)


class World:
    """Simulator with the table and the situation's object resting on it (a bottle, a box of random size)."""

    def __init__(self, folder):
        self.sim = BaxterSimulation('empty')
        self.folder = folder   # the generated box models

    def box(self, size):
        """Path of a URDF box of `size` (w, d, h) with its origin at the centre of its bottom face."""
        w, d, h = (float(v) for v in size)
        path = os.path.join(self.folder, f'box_{1000 * w:.0f}x{1000 * d:.0f}x{1000 * h:.0f}.urdf')
        with open(path, 'w') as fh:
            fh.write(BOX_URDF.format(w=w, d=d, h=h, hz=h / 2))
        return path

    def put(self, placed):
        """Load the table with the object `placed` ({model, position (x, y), yaw}) resting on it; its spheres
        (N_SPHERES, 4) fitted to its collision shapes (scenes.sphere_cover)."""
        self.sim.load_scene({'name': 'ch3_situation', 'table': {}, 'objects': [
            {'name': OBJECT, 'model': placed['model'], 'role': 'obstacle', 'position': list(placed['position']),
             'yaw': float(placed['yaw']), 'fixed': True}]})
        return np.array([np.r_[c, r] for c, r in self.sim.scene.obstacle_sphere_sets(N_SPHERES)[OBJECT]])

    def execute(self, arm, y, placed):
        """Put the object, reset at y(0), execute y; (status, contacts, tracking, duration)."""
        self.put(placed)
        self.sim.reset({'left': y[0]})
        self.sim.clear_contacts()
        times, velocities = execution_timing(arm, y, NOMINAL_DURATION)
        duration = times[-1]
        status, tracking = self.sim.execute_trajectory('left', arm.joint_names, times, y, velocities)
        return status, self.sim.contact_events(objects=[OBJECT]), tracking, duration


def make_situation(rng, promp, arm, world, kinds, box_size):
    """A random transfer (transfer_demonstrations.transfer_situation) and one of `kinds` resting on the table
    at a random point under the imitation's phase PHASE (2 cm spread across, random yaw; a box of random
    size), drawn again until the imitation's arm enters the object's spheres by 1 cm or more and is
    END_CLEARANCE outside them and outside the MPC's model of them (model: perceived and grown) at start and
    target: (y_D, Sigma_D, true spheres, perceived spheres, placed)."""
    while True:
        _, _, y_D, sigma_D = transfer_situation(rng, promp, arm, MIN_TRANSFER)
        P_D = arm.fk_positions(y_D)
        kind = kinds[int(rng.integers(len(kinds)))]
        size = rng.uniform(*box_size) if kind == 'box' else None
        placed = {'kind': kind, 'model': world.box(size) if kind == 'box' else os.path.join(models_dir(), 'bottle.urdf'),
                  'size': None if size is None else size.tolist(),
                  'position': (P_D[int(rng.uniform(*PHASE) * (len(P_D) - 1)), :2] + rng.normal(0.0, 0.02, 2)).tolist(),
                  'yaw': float(rng.uniform(-np.pi, np.pi))}
        true = world.put(placed)
        perceived = seen(rng, true, PERCEPTION_NOISE)
        ends = min(np.min(arm.body_clearance(q, spheres)) - gap for q in (y_D[0], y_D[-1])
                   for spheres, gap in ((true, END_CLEARANCE), (model(perceived), 0.0)))
        if ends >= 0.0 and arm_clearance(arm, y_D, true) < -0.01:
            return y_D, sigma_D, true, perceived, placed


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


def plot_paths(ax_top, ax_side, curves, spheres):
    for label, P, style in curves:
        ax_top.plot(P[:, 1], P[:, 0], style, label=label)
        ax_side.plot(P[:, 1], P[:, 2], style, label=label)
    for ax, (a, b) in ((ax_top, (1, 0)), (ax_side, (1, 2))):
        for sphere in spheres:
            ax.add_patch(plt.Circle((sphere[a], sphere[b]), sphere[3], color='tab:red', alpha=0.2))
        ax.set_aspect('equal')
        ax.grid(True, alpha=0.3)
        ax.invert_xaxis()
        ax.set_xlabel('y [m]')
    ax_top.set_ylabel('x [m]')
    ax_side.set_ylabel('z [m]')


def load_peer():
    """movement_primitives' DMP and its obstacle-avoidance coupling term (benchmark-only extra,
    requirements-bench.txt), or None."""
    try:
        from movement_primitives.dmp import DMP, CouplingTermObstacleAvoidance3D
    except ImportError:
        return None
    return DMP, CouplingTermObstacleAvoidance3D


def peer_adapt(peer, arm, y_D, perceived):
    """The peer on the same situation: a 3-D DMP of the imitation's gripper path E(y_D) rolled out with
    the obstacle-avoidance coupling term (Ijspeert et al. 2013; point obstacle at the perceived centre,
    the library's default gamma and beta), then IK along it (feedback_trajectories.displace: orientation
    of y_D, seeded with y_D).  (joint path or None, seconds, reason)."""
    DMP, Coupling = peer
    P_D = arm.fk_positions(y_D)
    start = time.perf_counter()
    dmp = DMP(3, execution_time=NOMINAL_DURATION, dt=NOMINAL_DURATION / (len(y_D) - 1), n_weights_per_dim=20)
    dmp.imitate(np.linspace(0.0, NOMINAL_DURATION, len(y_D)), P_D)
    dmp.configure(start_y=P_D[0], goal_y=P_D[-1])
    _, P = dmp.open_loop(coupling_term=Coupling(np.mean(perceived[:, :3], axis=0)))
    P = P[:len(y_D)]
    try:
        y = displace(arm, y_D, P - P_D)
    except ValueError as exc:
        return None, time.perf_counter() - start, str(exc)
    return y, time.perf_counter() - start, ''


def seen(rng, spheres, std):
    """The object's spheres (K, 4) as perception (or the operator's eye) has them: one displacement of
    N(0, std) per axis (a pose estimate of the whole object)."""
    return spheres + np.r_[rng.normal(0.0, std, 3), 0.0]


def evaluate(arm, adapter, situations, w, mode):
    """Adapt every situation (imitation, sigma, true sphere, perceived sphere) with w; side and quality
    against the true sphere."""
    rows = []
    for y_D, sigma_D, true, perceived, _ in situations:
        res = adapt(adapter, y_D, sigma_D, perceived, w)
        row = {'success': bool(res.success), 'reason': res.reason, 'y': res.y,
               'side': path_quality.passage_side(arm.fk_positions(res.y), true) if res.success else 'failed',
               'min_clearance_m': arm_clearance(arm, res.y, true),
               'quality': quality(arm, res.y, y_D, true) if res.success else {},
               'mpc_ms_p99': 1e3 * float(np.percentile(res.solve_times, 99)) if len(res.solve_times) else 0.0,
               'adapt_s': res.total_time + res.passage_time, 'passage': res.passage, 'passage_s': res.passage_time}
        row['preferred'] = row['side'] == mode
        rows.append(row)
    return rows


def scenario(name, mode, kinds, box_size, promp, arm, adapter, out, iterations, corrections, n_new, seed, peer):
    """Fig. 3.6b (fixed feedback in one situation) and the operator's corrections over new situations."""
    folder = os.path.join(out, f'{name}_models')
    os.makedirs(folder, exist_ok=True)
    world = World(folder)
    # three independent streams: the test situations are the same whatever the search for the learning and
    # the correction situations consumed (it depends on the method: the first where the robot is wrong)
    rng, test_rng, correction_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))

    def situation(stream=rng):
        return make_situation(stream, promp, arm, world, kinds, box_size)

    # Fig. 3.6b: Algorithm 2 with one fixed feedback in one situation where the robot is not as preferred
    fixed = CoactiveLearner(None, arm=arm)
    w0 = fixed.weights.copy()
    for _ in range(40):
        y_D, sigma_D, true, perceived, placed = situation()
        first = adapt(adapter, y_D, sigma_D, perceived, w0)
        if first.success and path_quality.passage_side(arm.fk_positions(first.y), true) != mode:
            break
    else:   # every one tried already passes as preferred: the curve is measured on the last (printed)
        print(f'{name}: the initial adaptation passed {mode} in all 40 situations tried; learning curve on the last')
    P_D = arm.fk_positions(y_D)
    y_bar = nudge(arm, first.y, seen(rng, true, OPERATOR_NOISE), mode, margin=FEEDBACK_MARGIN)
    P_bar = arm.fk_positions(y_bar)
    curve, adapted, curve_failure = [], first, ''
    for i in range(iterations):
        fixed.set_adapted(adapted.y, y_D, sigma_D, model(perceived), groups=np.zeros(len(perceived), int))
        curve.append(fixed.feedback(y_bar)['error'])
        adapted = adapt(adapter, y_D, sigma_D, perceived, fixed.weights)
        if not adapted.success:   # the curve ends here (its check fails)
            curve_failure = f'adaptation at iteration {i + 1} failed: {adapted.reason}'
            adapted = first
            break
    else:
        curve.append(learning_error(y_bar, adapted.y))
    learn = {'imitation_clearance_m': arm_clearance(arm, y_D, true), 'obstacle': true.tolist(), 'placed': placed,
             'initial_side': path_quality.passage_side(arm.fk_positions(first.y), true),
             'initial_min_clearance_m': float(np.min(first.step_clearance)),
             'feedback_side': path_quality.passage_side(P_bar, true),
             'feedback_min_clearance_m': clearance(P_bar, true),
             'feedback_quality': path_quality.summary(P_bar, P_D, true),
             'learned_side': path_quality.passage_side(arm.fk_positions(adapted.y), true),
             'learning_curve_e': curve, 'learning_curve_failure': curve_failure}
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    plot_paths(axes[0, 0], axes[1, 0], [('imitation', P_D, 'k:'), ('adapted, initial w', arm.fk_positions(first.y), 'b-'),
                                        (f'feedback nudge {mode}', P_bar, 'g--'),
                                        (f'adapted after {iterations} updates', arm.fk_positions(adapted.y), 'm-')],
               true)
    axes[0, 0].set_title(f'{name}: learning curve situation (Fig. 3.6b)')
    axes[0, 0].legend(fontsize=7)

    # the operator's corrections (Algorithm 2 over new contexts): the robot starts from the initial weights;
    # a correction (feedback_tool nudge, given from the executed path and a noisy obstacle position) is given
    # in a new situation where the robot does not pass as preferred; after 0..corrections of them the
    # robot adapts the same n_new new situations
    path = os.path.join(out, f'{name}_learner.json')
    storage.discard(path)                       # every scenario starts from the initial weights
    learner = CoactiveLearner(path, arm=arm)
    tests = [situation(test_rng) for _ in range(n_new)]
    stages = [evaluate(arm, adapter, tests, learner.weights, mode)]
    given = []
    for _ in range(corrections):
        for _ in range(20):
            yp, sp, tp, pp, _ = situation(correction_rng)
            res = adapt(adapter, yp, sp, pp, learner.weights)
            if res.success and path_quality.passage_side(arm.fk_positions(res.y), tp) != mode:
                break
        else:
            break   # the robot already passes as preferred wherever it was tried
        learner.set_adapted(res.y, yp, sp, model(pp), groups=np.zeros(len(pp), int))
        record = learner.feedback(nudge(arm, res.y, seen(correction_rng, tp, OPERATOR_NOISE), mode,
                                        margin=FEEDBACK_MARGIN))
        given.append({'error': record['error'], 'side_before': path_quality.passage_side(arm.fk_positions(res.y), tp)})
        stages.append(evaluate(arm, adapter, tests, learner.weights, mode))
    learn.update(corrections=given, weight_names=learner.layout.names(), weights=[w0.tolist(), learner.weights.tolist()],
                 preferred_after_corrections=[int(sum(r['preferred'] for r in st)) for st in stages])
    rows = []
    for k, ((yn, sn, true_n, perc_n, placed_n), init, res) in enumerate(zip(tests, stages[0], stages[-1])):
        PnD = arm.fk_positions(yn)
        row = {'situation': k + 1, 'obstacle': true_n.tolist(), 'perceived': perc_n.tolist(), 'placed': placed_n,
               'imitation_clearance_m': arm_clearance(arm, yn, true_n),
               'above_bound': path_quality.taut_length_ratio(
                   PnD, gripper_lift(arm, yn, PnD, PnD, model(perc_n), adapter.margin),
                   np.where([np.min(arm.body_clearance(q, true_n)) >= FREE_REACH for q in yn], BACK_ON_PATH, np.inf))}
        status, contacts, _, _ = world.execute(arm, yn, placed_n)
        row['imitation_sim'] = {'state': status.state, 'contact': bool(contacts)}
        row['initial'] = {key: v for key, v in init.items() if key != 'y'}
        row['learned'] = {key: v for key, v in res.items() if key != 'y'}
        if peer is not None:
            y_peer, seconds, reason = peer_adapt(peer, arm, yn, perc_n)
            row['peer'] = {'success': y_peer is not None, 'reason': reason, 'seconds': seconds}
            if y_peer is not None:
                status, contacts, _, _ = world.execute(arm, y_peer, placed_n)
                row['peer'].update(contact=bool(contacts), sim_state=status.state,
                                   min_clearance_m=arm_clearance(arm, y_peer, true_n),
                                   quality=quality(arm, y_peer, yn, true_n),
                                   side=path_quality.passage_side(arm.fk_positions(y_peer), true_n))
        executed = None
        if res['success']:
            status, contacts, tracking, duration = world.execute(arm, res['y'], placed_n)
            executed = tracking.gripper_actual
            row['learned'].update(sim_state=status.state, sim_error=status.error_string, contact=bool(contacts),
                                  contact_links=sorted({c.robot_link for c in contacts}),
                                  rms_tracking_m=tracking.gripper_rms_error, duration_s=duration,
                                  executed_min_clearance_m=clearance(executed, true_n),
                                  executed_quality=path_quality.summary(executed, PnD, true_n),
                                  executed_side=path_quality.passage_side(executed, true_n))
        if k == 0:
            curves = [('imitation', PnD, 'k:'), ('initial w', arm.fk_positions(init['y']), 'b-'),
                      (f'after {len(given)} corrections (planned)', arm.fk_positions(res['y']), 'm-')]
            if executed is not None:
                curves.append(('executed in sim', executed, 'c--'))
            plot_paths(axes[0, 1], axes[1, 1], curves, true_n)
            axes[0, 1].set_title(f'{name}: new situation 1')
            axes[0, 1].legend(fontsize=7)
        rows.append(row)
    fig.tight_layout()
    fig.savefig(os.path.join(out, f'{name}.png'), dpi=110)
    plt.close(fig)
    world.sim.close()
    learn['new_situations'] = rows
    return learn


def print_peer(rows):
    """Side by side on the same situations: the learned MPC vs movement_primitives' DMP obstacle avoidance."""
    print('  peer (same situations)        | success w/o contact | min arm clearance | length ratio (median/max) | '
          'time per movement (median)')
    for label, key, time_key in (('learned MPC (after corrections)', 'learned', 'adapt_s'),
                                 ('DMP + obstacle coupling term', 'peer', 'seconds')):
        got = [r[key] for r in rows if key in r]
        ok = [g for g in got if g['success'] and not g.get('contact', True)]
        ratios = [g['quality']['length_ratio'] for g in got if g.get('quality')]
        clear = [g['min_clearance_m'] for g in got if 'min_clearance_m' in g]
        print(f'  {label:30s} | {len(ok):2d} / {len(got):2d}             | '
              f'{min(clear) if clear else np.nan:+.3f} m (worst)  | '
              f'{np.median(ratios) if ratios else np.nan:.2f} / {max(ratios) if ratios else np.nan:.2f}'
              f'               | {np.median([g[time_key] for g in got]) if got else np.nan:.2f} s')


def checks_for(name, mode, res):
    rows = res['new_situations']
    ok_rows = [r for r in rows if r['learned']['success'] and r['learned'].get('sim_state') == 'succeeded']
    preferred = sum(r['learned']['side'] == mode for r in rows)
    ratios = [r['learned']['quality']['length_ratio'] for r in rows if r['learned']['success']]
    e = np.asarray(res['learning_curve_e'])
    complete = not res['learning_curve_failure'] and len(e) >= 2
    return {
        f'{name}: imitation penetrates the obstacle (learning + all new situations)':
            res['imitation_clearance_m'] < 0 and all(r['imitation_clearance_m'] < 0 for r in rows),
        f'{name}: initial-weight adaptation avoids the obstacle':
            res['initial_min_clearance_m'] >= -1e-6
            and all(r['initial']['success'] and r['initial']['min_clearance_m'] >= -1e-6 for r in rows),
        f'{name}: feedback goes {mode} and clears the obstacle':
            res['feedback_side'] == mode and res['feedback_min_clearance_m'] > 0,
        f'{name}: learned adaptation succeeds and executes in sim (all new situations)': len(ok_rows) == len(rows),
        f'{name}: no sim contact with the obstacle': all(not r['learned'].get('contact', True) for r in rows),
        f'{name}: preferred side {mode} over the whole passage in >= 9 of {len(rows)} new situations':
            preferred >= 0.9 * len(rows),
        f'{name}: learned path length <= {MEDIAN_RATIO}x the imitation (median), never > {MAX_RATIO}x':
            bool(ratios) and np.median(ratios) <= MEDIAN_RATIO and max(ratios) <= MAX_RATIO,
        f'{name}: no loops or backtracking (progress along the imitation monotone within 1 cm)':
            all(r['learned']['quality'].get('backtracks', 1) == 0 for r in rows),
        f'{name}: back on the imitation within {100 * BACK_ON_PATH:.0f} cm away from the obstacle':
            all(r['learned']['quality'].get('excess_deviation_m', 1.0) <= BACK_ON_PATH for r in rows),
        f'Fig 3.6b ({name}): e(i) decreases and converges (e_last <= 0.9 e_1, no rise > 0.02 e_1, '
        f'|e_last - e_prev| <= 0.02 e_1)': bool(complete and e[-1] <= 0.9 * e[0] and np.all(np.diff(e) <= 0.02 * e[0])
                                                and abs(e[-1] - e[-2]) <= 0.02 * e[0]),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  'report', 'ch3'))
    ap.add_argument('--iterations', type=int, default=6)
    ap.add_argument('--corrections', type=int, default=3, help='operator corrections in new situations')
    ap.add_argument('--situations', type=int, default=10)
    ap.add_argument('--only', choices=[s[0] for s in SCENARIOS])
    ap.add_argument('--no-compile', action='store_true')
    ap.add_argument('--seed', type=int, default=SEED, help='the scenarios draw their situations from seed, seed + 1')
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()
    arm = BaxterArm()
    promp = ProMP().fit(load_demos(share_path('data', 'transfer_demos', 'train.json')))
    held = load_demos(share_path('data', 'transfer_demos', 'held_out.json'))
    adapter = MPCAdapter(arm, compiled=not args.no_compile)
    peer = load_peer()
    if peer is None:
        print('movement_primitives is not installed (pip install -r requirements-bench.txt): no peer table')
    results = {'compile_status': adapter.compile_status, 'fig3_4': fig_3_4(promp, arm, held[0], args.out),
               'obstacle_growth_m': UNCERTAINTY_K * PERCEPTION_NOISE}
    print(f'perception error {100 * PERCEPTION_NOISE:.0f} cm per axis: the MPC grows the perceived spheres by '
          f'{UNCERTAINTY_K} x {100 * PERCEPTION_NOISE:.0f} cm')
    f34 = results['fig3_4']
    print('Fig 3.4: RMS conditioned {:.4f} rad vs prior {:.4f} rad, start/target error {:.1e}/{:.1e} rad, '
          '{:.0%} of held-out samples inside +-2 sigma, conditioning {:.3f} ms'.format(
              f34['rms_error_conditioned_rad'], f34['rms_error_prior_rad'], f34['start_error_rad'],
              f34['target_error_rad'], f34['fraction_inside_2sigma'], f34['condition_ms']))
    checks = {'Fig 3.4: conditioning meets start/target (< 1e-3 rad) and beats the prior':
              f34['start_error_rad'] < 1e-3 and f34['target_error_rad'] < 1e-3
              and f34['rms_error_conditioned_rad'] < f34['rms_error_prior_rad']}
    for seed, (name, mode, kinds, box_size) in enumerate(SCENARIOS):
        if args.only and name != args.only:
            continue
        res = scenario(name, mode, kinds, box_size, promp, arm, adapter, args.out, args.iterations, args.corrections,
                       args.situations, args.seed + seed, peer)
        results[name] = res
        print(f'\n{name} (preference {mode}): learning situation: imitation clearance '
              f'{res["imitation_clearance_m"]:+.3f} m, initial adaptation {res["initial_side"]} '
              f'(clearance {res["initial_min_clearance_m"]:+.3f} m), feedback {res["feedback_side"]}, after '
              f'{args.iterations} updates {res["learned_side"]}')
        print('  e(i): ' + ' '.join(f'{e:.4f}' for e in res['learning_curve_e']) + (
            f' (then {res["learning_curve_failure"]})' if res['learning_curve_failure'] else ''))
        fq = res['feedback_quality']
        print(f'  feedback path: length {fq["length_ratio"]:.2f}x, loops {fq["backtracks"]}, '
              f'max deviation {fq["max_deviation_m"]:.3f} m, excess {fq["excess_deviation_m"]:.3f} m')
        print(f'  preferred side ({mode}) in the {args.situations} new situations after 0..{len(res["corrections"])} '
              f'corrections: ' + ' -> '.join(str(n) for n in res['preferred_after_corrections']))
        names, w = res['weight_names'], np.asarray(res['weights'])
        changed = [j for j in range(len(names)) if abs(w[-1, j] - w[0, j]) > 0.05]
        print('  weights initial -> final: ' + ', '.join(f'{names[j]} {w[0, j]:.1f}->{w[-1, j]:.1f}'
                                                         for j in changed))
        print('  sit | imit clear | initial side | learned side (passage chosen) | length ratio | loops | max dev | '
              'excess dev | beyond arm | arm clear | contact | executed side | RMS track | MPC p99 | above bound')
        for r in res['new_situations']:
            L = r['learned']
            Q = L.get('quality') or {}
            print(f'  {r["situation"]:3d} | {r["imitation_clearance_m"]:+9.3f}m | {r["initial"]["side"]:12s} | '
                  f'{L["side"]:12s} ({str(L.get("passage")):12s}) | {Q.get("length_ratio", np.nan):12.2f} | {Q.get("backtracks", -1):5d} | '
                  f'{Q.get("max_deviation_m", np.nan):6.3f}m | {Q.get("excess_deviation_m", np.nan):9.3f}m | '
                  f'{Q.get("free_deviation_m", np.nan):9.3f}m | '
                  f'{L["min_clearance_m"]:+8.4f}m | {str(L.get("contact", "-")):7s} | '
                  f'{L.get("executed_side", "-"):13s} | {1e3 * L.get("rms_tracking_m", np.nan):6.2f}mm | '
                  f'{L.get("mpc_ms_p99", np.nan):5.1f}ms | {r["above_bound"]:.2f}' + ('' if L.get('sim_state', 'succeeded') == 'succeeded'
                                                         else f' sim {L.get("sim_state")}: {L.get("sim_error")}')
                  + ('' if L['success'] else f' FAILED: {L["reason"]}'))
        ratios = [r['learned']['quality']['length_ratio'] for r in res['new_situations'] if r['learned']['success']]
        if ratios:
            print(f'  learned path length ratio: median {np.median(ratios):.2f}, max {max(ratios):.2f}; '
                  f'loops in {sum(r["learned"]["quality"].get("backtracks", 0) > 0 for r in res["new_situations"])}'
                  f' of {len(res["new_situations"])} paths; deviation beyond the object\'s extent for the arm '
                  f'(imitation arm {100 * FREE_REACH:.0f} cm clear) max '
                  f'{max(r["learned"]["quality"]["free_deviation_m"] for r in res["new_situations"] if r["learned"]["success"]):.3f} m')
        bounds = [r['above_bound'] for r in res['new_situations']]
        print(f'  shortest path over the grown object keeping the imitation\'s top view (gripper, hand and fingers '
              f'clear, within {100 * BACK_ON_PATH:.0f} cm of it where its arm is free; a lower bound for above): median {np.median(bounds):.2f}, max {max(bounds):.2f}')
        if peer is not None:
            print_peer(res['new_situations'])
        checks.update(checks_for(name, mode, res))
    results['checks'] = checks = {k: bool(v) for k, v in checks.items()}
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
