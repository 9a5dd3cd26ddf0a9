"""Movement adaptation by model predictive control (thesis Sec. 3.4.2, Eqs. 3.6-3.12).

Linear "trajectory dynamics" z(t+1) = A z(t) + B a(t), y = C z with A = 0.9 I, B = C = I (Sec. 3.5.2).
At step i the MPC maximises sum_{t=i+1}^{i+T_p} f_t(y(t)) (Eq. 3.12, f_t of Eq. 3.13 with the reward
features of reward_features) subject to joint limits L <= y(t) <= U (Eq. 3.9), obstacle spheres
||E(y(t)) - O_k||^2 >= d_k^2 (Eq. 3.10, symbolic Baxter FK) and y(T) = y_D(T) (Eq. 3.11); only the first
action is applied.  Eq. 3.10 keeps the gripper point out of the spheres; here every sphere of the arm's
body model (kinematics.BODY_SPHERES: elbow, forearm, wrist, hand, gripper base, four spheres on each
open finger and the finger-tip point) keeps ||c_i(y) - O_k|| >= d_k + rho_i, so that the forearm, the
elbow or a finger cannot pass through an obstacle either.  One constraint per predicted state and
obstacle sphere: the soft minimum -s log sum_i exp(-c_i / s) of the spheres' clearances c_i (s =
SOFT_MIN = 4 mm) is >= 0.  It lies below the true minimum by at most s log 16 = 11 mm (when all 16
spheres are equally close), so it is a little conservative and never lets a sphere in; one constraint per sphere made 8 times as many
constraints and the steps 1.5 times as slow (155 vs 103 ms per step, SX virtual machine, 3 obstacles
on a T = 40 transfer, loaded machine).

Implementation choices:

* Because B = C = I is invertible, the decision variables are the predicted states y(i+1..i+T_p)
  themselves (multiple-shooting form with the dynamics eliminated); the actions follow as
  a(t) = y(t+1) - A y(t) and are returned.  This is the same optimum and gives a sparser NLP.
* Horizon nodes: the T_p = 11 predicted states are y(i+1) (the one applied) and then every STRIDE
  steps, each node standing for the steps up to it (its reward counts that many times, its control
  cost is that of moving there in equal steps, ||dy||^2 / stride).  STRIDE = 1 (consecutive steps, as
  in the thesis): measured on 4 leaking-bottle situations, a stride of 5 (a look-ahead of 51 steps)
  gave the same paths (length ratios 1.38-1.48 vs 1.44-1.52 after one correction, measured before phi_P
  and the soft minimum below) at twice the time per step.  The stride is a parameter of the NLP, so a step that cannot be solved is retried with a
  longer look-ahead without a rebuild (below).
* The NLP is built ONCE; per step only parameters change: current state, y_D /
  exp(-Sigma_D) / E(y_D) at the horizon's nodes, the steps each node stands for, N_max obstacle sphere
  slots [x, y, z, radius, left of the imitation's motion there (reward_features.obstacle_lefts)] (unused
  slots sit 10 m away with zero reward weights) and the weights, one obstacle slot per sphere slot: each
  sphere carries the weights of its object's slot of the layout (groups).  N_max defaults to the layout's
  obstacle slots (3); n_spheres gives more (mpc_adapter_node: 3 objects of 4 spheres each, 12 slots).
* One function per node: a node's reward and its N_max soft-minimum constraints are one SX function of
  that node's y (FK, reward, constraints), the control cost of moving there from the previous node another;
  an MX graph calls each once for all T_p nodes (Function.map); ipopt's gradient and Jacobian are casadi's
  AD of that graph with respect to y alone (the parameters are not differentiable inputs, is_diff_in).  A
  third node function gives the node's gradient, constraints, their Jacobian and its Lagrangian's Hessian
  block, mapped the same way: the RTI's data, and ipopt's Hessian (hess_lag: the blocks plus the control
  cost's; by AD of the graph ipopt spent 2.8 of its 6.5 CPU s in the Hessian over bench_ch3's 200 covers
  steps, now 1.0 of 4.5 s, median step 24 -> 16 ms, the same 3567 iterations +- 1).  So the generated C
  holds each node function and its derivatives once: it grows with the sphere slots, not the horizon.
  Expanded over nodes x slots x body spheres in one SX graph (as before) it was 19 MB for 3 sphere slots
  (gcc -O1 92 CPU s, 2.2 GB) and 65 MB for 12 (not compiled after 73 min, 9 GB); now 1.1 MB (4.2 CPU s,
  0.25 GB) and 3.8 MB (11.8 CPU s, 0.54 GB), with the same adapted trajectories (bench_ch3's 9 timed runs
  and 24 side-by-side paths within 1.7e-12 rad of the SX graph's) and faster compiled steps (3 obstacles:
  CPU median 0.52 vs 0.68 ms, p99 0.73 vs 2.43 ms; load 5-6).
* Real-time iteration (Diehl's RTI): a step starts from the previous step's solution and multipliers
  moved on by one step (interpolated at the new nodes' times) and takes one full SQP step: the QP with
  the linearised constraints, the objective's gradient and the Lagrangian's exact Hessian, made
  positive definite node by node (the Hessian is the control cost's, convex and coupling neighbouring
  nodes, plus one 7x7 block per node whose eigenvalues are clipped at RTI_MIN_CURVATURE), inside a
  trust region of RTI_TRUST = 0.05 rad per predicted joint angle, solved by DAQP (dense dual active
  set).  While y(t+1) still moves by the whole trust region another SQP step follows (at most
  RTI_MAX_ITERATIONS = 3); then ipopt takes over (below).  The QP data (gradient, Jacobian, Hessian
  blocks) is one casadi Function evaluated in place on numpy arrays (_InPlace).  Measured in
  bench_ch3 (200 steps, body spheres, compiled; machine load 9-11 on 2 cores): with 3 obstacles median
  3.8 ms, p99 13.5 ms wall clock (1.35x the 10 ms budget), CPU time p99 3.1 ms (0.31x); with 1 and 2
  obstacles CPU p99 3.2 and 2.2 ms, wall p99 19.8 and 14.4 ms (the wall clock's tail there is the
  scheduler's); 1 of 200 steps by ipopt (the first).  ipopt at every step as before: 3 obstacles median
  29.8 ms, p99 111 ms (CPU p99 37 ms); the NLP rebuilt at every step (casadi Opti) 2.8 s.  Paths side by
  side on evidence_ch3's situations (12 paths, initial and preferred-side weights): the same side in all
  12, length ratio median 1.33 (ipopt 1.31), max 1.50 (1.50), no loops, excess deviation max 7.0 cm
  (6.8), the same clearances; one path is longer (1.38x against 1.32x), the others equal within 0.01.
  ipopt took 2400 of their steps, the RTI 16.  At a quieter moment (load 2.3-3.1): 3 obstacles median
  0.93 ms, p99 1.51 ms (0.15x), ipopt at every step 11.5 / 34.0 ms, the rebuild 598 ms; 1 and 2 obstacles
  p99 1.8 and 1.1 ms; 36 adaptations of evidence_ch3 situations all succeeded, 40 of their 7200 steps by
  ipopt.  Rejected
  after measuring: casadi sqpmethod (eigen-clip convexification made the Hessian dense and the QP
  fail; 'regularize' took 1e-4-sized steps), qpOASES (2.6 ms of CPU per QP against DAQP's 1.5; it
  does not hot-start again after a failed QP), the trust region on every node (the horizon's last
  nodes move by more when an obstacle enters the horizon: a fallback there at every such step), an
  unbounded step (a feasible but 1.3 m jump of the gripper in one step), and the DM conversions of an
  ordinary casadi call (1.3 ms per call).
* ipopt (exact Hessian, mumps) solves a step the RTI does not: warm start with small bound pushes,
  mu_init 1e-3 with the adaptive barrier strategy, tol 1e-6.
* Side of an obstacle: the 11-step window cannot see which side of an obstacle the whole movement is
  best passed on, so adapt() first scores candidate passages (over it, around it left / right) on the
  whole movement with the weights in use (passages.best_passage, f = w^T phi of Eq. 3.21); while the
  window covers steps where this best candidate, the guide, leaves the imitation, ipopt from the guide
  (its first node halfway from y(t)) comes right after the RTI, and elsewhere the warm start's new nodes
  start on it.  The guide (the imitation moved over or around the object along the shortest way,
  passages.passage_candidates) is the reference of the imitation terms phi_D and phi_P and of the obstacle
  features' window (AdaptationContext.y_ref, p_ref: the NLP's imitation parameters), and the chosen side's
  own obstacle weights are 0 while adapting (passages.committed_weights): tracking the imitation at its own
  time, the path stayed on it until the object's surface pushed it up and came down only after it,
  climbing in walls (evidence_ch3 knife at b8057eb: length ratio median 1.50), and around an object it
  stalled in front of it while the imitation passed through it, then jumped past it in one step (23-25 cm
  in 8 of 10 learned bottle paths at 7e2b01b, 3 of them backtracking).
* Perception uncertainty: the obstacles come from perception, off by its error (evidence_ch3: 1 cm per axis,
  one displacement per object).  Kept the 1 mm margin out of the perceived spheres, the arm was up to 2.0 cm
  inside the true ones (evidence_ch3 at e6ea72a, 20 situations).  A context therefore carries perception_std
  (m per axis, default 0) and the adapter keeps the arm out of the perceived spheres grown by UNCERTAINTY_K =
  2.5 times it (inflate_obstacles; along one direction the error exceeds 2.5 sigma with probability 0.6 %):
  the constraints, the reward's obstacle features, the passage candidates and the per-step check all use
  the grown spheres (the obstacle model in effect, ctx.obstacles), and a learner given the adapted path
  should get the same spheres (evidence_ch3.model).  Measured (evidence_ch3 at b8057eb, 20 new situations,
  initial and learned weights): the worst arm clearance to the true spheres +0.5 cm; the price is the
  detour, 2.5 cm more on every side (the knife's bound, path_quality.taut_length_ratio: median 1.27 against
  1.16 without the growth, 12 random situations).
* Never stuck without a reason: a step whose solve does not converge or whose next state breaks a
  constraint is solved again (ATTEMPTS): the RTI, ipopt from the previous solution, from rest at y(t)
  (the first node is then feasible), from the guide, then with a 2x and 4x longer look-ahead (the
  stride is a parameter of the NLP: no rebuild); only then the adaptation fails, with a reason naming
  every attempt and where the arm is (which body sphere, how far from which obstacle).  A start or
  goal posture that is itself in collision is reported before the first step (y(T) = y_D(T) could
  not hold).  A failed RTI leaves the previous solution as the warm start of the ipopt attempts.
* compiled=True generates C code of the NLP functions (objective, constraints, gradients, exact
  Hessian) and of the RTI's QP data, compiles it once with gcc -O1 (sizes and times above; at nice 10:
  while mpc_adapter_node compiled at normal priority in a fresh clone, make demo's microwave stage failed
  in 2 of 2 runs at load 9-14, passing with a cached library) and caches the library by content hash under $MANIP_LEARNING_CACHE or ~/.cache/manip_learning_ros; without a compiler it falls back to
  casadi's SX virtual machine (compile_status tells which).  A cached library is loaded only from a
  folder of this user that group and others cannot write, and only if its SHA-256 is the one recorded
  beside it when it was built (else it is rebuilt; a foreign or shared folder means the VM).  casadi's
  sqpmethod + qrqp to convergence was measured too and rejected: faster on free-space steps but it
  fails ("Search_Direction_Becomes_Too_Small") and takes long near active obstacle constraints.
* Terminal constraint: a window slot whose time index is >= T is fixed to y_D(T) through its variable
  bounds (lbx = ubx), so Eq. 3.11 is enforced exactly as soon as the window reaches T; slots past T add
  only constant reward.  The adapted trajectory therefore has T + 1 points with y(T) = y_D(T).
* The solver keeps the obstacle distance with a small safety margin (default 1 mm); every applied
  state y(t+1) is checked with numpy FK (all body spheres) against the unpadded constraints of the
  obstacles *in effect at that step* (the update callback may change them mid-run).  This per-step check is the authority:
  min_clearance[k] is the minimum over the steps of the clearance to the k-th obstacle in effect at
  each step, step_clearance[t] the clearance of y(t) to the nearest obstacle in effect when y(t) was
  produced.  A failed or violating step ends the adaptation with success=False and the reason; no
  violating trajectory is returned as a success.
"""
import hashlib
import os
import shutil
import stat
import subprocess
import tempfile
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from manip_learning_ros.adaptation.feedback_trajectories import nearest_approach
from manip_learning_ros.adaptation.passages import best_passage, committed_weights
from manip_learning_ros.adaptation.reward_features import (CASADI_OPS, WeightLayout, casadi_step_reward, check_groups,
                                                            check_obstacles, control_step, obstacle_lefts)

A_SYS = 0.9
STRIDE = 1   # steps between the horizon nodes after the first (module docstring)
SOFT_MIN = 0.004   # m: smoothing of the minimum over the body spheres in the obstacle constraints
# (stride factor, initial point) tried in turn by a step until one gives a valid next state (module docstring)
ATTEMPTS = (((1, 'rti'), (1, 'warm'), (1, 'rest'), (1, 'guide'), (2, 'rest'), (2, 'guide'), (4, 'imitation')))
# real-time iteration (module docstring)
RTI_TRUST = 0.05           # rad: trust region of an SQP step, per predicted joint angle
RTI_MAX_ITERATIONS = 3     # SQP steps while y(t+1) still moves by the trust region; then ipopt
RTI_MIN_CURVATURE = 1e-4   # smallest eigenvalue of a node's Hessian block in the QP
FAR_CENTRE = np.array([10.0, 10.0, 10.0])
KEEP_PASSAGE = 0.02   # m: an obstacle update within this keeps the passage chosen (AdaptationContext.with_obstacles)
UNCERTAINTY_K = 2.5   # a perceived obstacle sphere is grown by this many standard deviations of the perception error
COMPILE_NICENESS = 10   # gcc yields the cores to the simulator and planner (module docstring, compiled=True)


def inflate_obstacles(obstacles, perception_std=0.0, k=UNCERTAINTY_K):
    """The obstacle spheres (K, 4) the adapter keeps the arm out of: the perceived ones with their radii grown
    by k * perception_std (module docstring, 'Perception uncertainty')."""
    perception_std = float(perception_std)
    if not np.isfinite(perception_std) or perception_std < 0:
        raise ValueError(f'perception_std must be finite and >= 0, got {perception_std}')
    obstacles = np.array(obstacles, dtype=float).reshape(-1, 4)
    obstacles[:, 3] += k * perception_std
    return obstacles


class AdaptationContext:
    """Imitation y_D (T+1, d), variance Sigma_D (T+1, d) and obstacles (K, 4) as perceived, with FK precomputed;
    perception_std: the standard deviation (m per axis) of the perceived centres, self.obstacles the spheres
    grown by UNCERTAINTY_K times it (inflate_obstacles); guide: the path the window's new nodes start on
    (module docstring), y_D until adapt() chose a passage."""

    def __init__(self, arm, y_D, sigma_D, obstacles, n_max, p_D=None, groups=None, perception_std=0.0,
                 n_slots=None):
        y_D = np.asarray(y_D, dtype=float)
        sigma_D = np.asarray(sigma_D, dtype=float)
        if y_D.ndim != 2 or y_D.shape[1] != arm.dof or y_D.shape[0] < 2:
            raise ValueError(f'y_D must be (T+1, {arm.dof}), got {y_D.shape}')
        if sigma_D.shape != y_D.shape:
            raise ValueError(f'Sigma_D must have the shape of y_D {y_D.shape}, got {sigma_D.shape}')
        if not (np.all(np.isfinite(y_D)) and np.all(np.isfinite(sigma_D))):
            raise ValueError('y_D / Sigma_D contain NaN or inf')
        if np.any(sigma_D < 0):
            raise ValueError('Sigma_D must be non-negative')
        self.y_D, self.sigma_D = y_D, sigma_D
        self.T = y_D.shape[0] - 1
        self.exp_neg_var = np.exp(-sigma_D)
        self.p_D = arm.fk_positions(y_D) if p_D is None else np.asarray(p_D, dtype=float)
        self.perception_std = float(perception_std)
        self.obstacles = inflate_obstacles(check_obstacles(obstacles, n_max), self.perception_std)
        self.n_slots = n_max if n_slots is None else n_slots   # the weight layout's obstacle slots
        self.groups = check_groups(groups, len(self.obstacles), self.n_slots)   # weight slot of each sphere
        self.lefts = obstacle_lefts(self.p_D, self.obstacles)   # the side features' directions
        self._arm, self._n_max = arm, n_max
        self.guide, self.passage, self.guided = y_D, None, np.zeros(len(y_D), dtype=bool)
        self.y_ref, self.p_ref = y_D, self.p_D   # the imitation terms' reference (module docstring)

    def with_obstacles(self, obstacles, groups=None):
        """Same imitation and perception error, new (perceived) obstacles (cheap: reuses E(y_D)).  The chosen passage and its guide are kept
        when the obstacles moved or grew by at most KEEP_PASSAGE (a perception update of the same scene), and
        are the imitation's again otherwise."""
        if groups is None and np.asarray(obstacles).reshape(-1, 4).shape == self.obstacles.shape:
            groups = self.groups   # the same objects, moved
        ctx = AdaptationContext(self._arm, self.y_D, self.sigma_D, obstacles, self._n_max, self.p_D, groups,
                                self.perception_std, self.n_slots)
        if ctx.obstacles.shape == self.obstacles.shape and \
                np.all(np.abs(ctx.obstacles - self.obstacles) <= KEEP_PASSAGE):
            ctx.guide, ctx.passage, ctx.guided = self.guide, self.passage, self.guided
            ctx.y_ref, ctx.p_ref = self.y_ref, self.p_ref
        return ctx


@dataclass
class StepResult:
    """One MPC step: next state y(t+1), predicted window, solver time and status."""

    t: int
    y_next: np.ndarray
    action: np.ndarray
    plan: np.ndarray
    solve_time: float
    success: bool
    reason: str = ''
    iterations: int = 0
    rti: bool = False   # the real-time iteration gave y(t+1) (else ipopt, the fallback)
    cpu_time: float = 0.0   # CPU time of this thread for the step [s] (solve_time is wall-clock time)


@dataclass
class AdaptationResult:
    """Adapted trajectory y (T+1, d; fewer rows when a step failed), actions a(t) = y(t+1) - A y(t),
    per-step solve times [s] and ipopt iterations, numpy-FK clearances (distance to the centre minus
    radius, m) against the obstacles in effect at each step: min_clearance (K,) per obstacle slot and
    step_clearance (rows of y,) to the nearest one (inf without obstacles), the constraint checks, the
    passage chosen before the first step (passages.best_passage: label, candidate rewards, seconds), and per
    step whether the real-time iteration gave it (rti) and its CPU time (cpu_times, s)."""

    success: bool
    y: np.ndarray
    actions: np.ndarray
    solve_times: np.ndarray
    min_clearance: np.ndarray
    reason: str = ''
    checks: dict = field(default_factory=dict)
    iterations: list = field(default_factory=list)
    step_clearance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    passage: str = None
    passage_rewards: dict = field(default_factory=dict)
    passage_time: float = 0.0
    rti: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))   # per step: RTI (else ipopt)
    cpu_times: np.ndarray = field(default_factory=lambda: np.zeros(0))        # per step: CPU time [s]

    @property
    def total_time(self):
        """Sum of the per-step solve times in s."""
        return float(np.sum(self.solve_times))


def _unsafe_path(path):
    """Why code at path must not be loaded ('' if it may): not owned by this user, or writable by others."""
    info = os.stat(path)
    if info.st_uid != os.getuid():
        return f'owned by uid {info.st_uid}, not {os.getuid()}'
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f'writable by group or others (mode {stat.S_IMODE(info.st_mode):o})'
    return ''


def _file_hash(path):
    with open(path, 'rb') as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def _recorded_hash(library):
    """The SHA-256 recorded when the library was built, or None."""
    try:
        with open(library + '.sha256') as fh:
            return fh.read().strip()
    except OSError:
        return None


class _InPlace:
    """A casadi Function evaluated on numpy arrays it owns (casadi's FunctionBuffer), without the conversion to
    and from DM of an ordinary call (1.3 ms of CPU per call of the RTI's QP data, measured; this: 0.04 ms).
    Calling it copies the arguments (nonzeros, column-major) in and returns its result arrays, which the next
    call overwrites."""

    def __init__(self, function):
        self.buffer, self._run = function.buffer()
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, a in enumerate(self._args):
            self.buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self.buffer.set_res(i, memoryview(r))

    def __call__(self, *args):
        for a, v in zip(self._args, args):
            a[:] = v
        self._run()
        return self._res


class MPCAdapter:
    """MPC movement adaptation with a prebuilt parametric NLP (Sec. 3.4.2.2), each step a real-time iteration
    with ipopt as its fallback; real_time_iteration=False solves every step with ipopt (bench_ch3 compares).
    n_obstacles: obstacle slots of the weight layout (objects); n_spheres: sphere slots of the NLP (default
    n_obstacles; module docstring)."""

    def __init__(self, arm, horizon=11, n_obstacles=3, layout=None, margin=1e-3, tol=1e-6, max_iter=200,
                 compiled=False, cache_dir=None, stride=STRIDE, real_time_iteration=True, n_spheres=None):
        self.arm = arm
        self.d = arm.dof
        self.Tp = int(horizon)
        self.stride = int(stride)
        if self.Tp < 2 or self.stride < 1:
            raise ValueError('the horizon needs at least 2 nodes and a stride of at least 1 step')
        self.n_max = int(n_obstacles if n_spheres is None else n_spheres)   # sphere slots of the NLP
        self.layout = layout or WeightLayout(self.d, int(n_obstacles))
        if self.layout.n_obstacles != int(n_obstacles) or self.layout.d != self.d or self.n_max < int(n_obstacles):
            raise ValueError('weight layout does not match the arm dof / obstacle slots (or fewer sphere slots)')
        self._sphere_layout = WeightLayout(self.d, self.n_max)   # the NLP's weights: one obstacle slot per sphere
        self.margin = float(margin)
        self.n_g = self.n_max   # obstacle constraints per predicted state
        self.lower, self.upper = arm.lower.copy(), arm.upper.copy()
        self.compile_status = 'not requested'
        self.attempts = tuple(a for a in ATTEMPTS if real_time_iteration or a[1] != 'rti')
        self._build(tol, max_iter, compiled, cache_dir)
        self._warm = None

    # ------------------------------------------------------------------ NLP (built once)
    def _node_functions(self):
        """The SX functions of one horizon node (module docstring, 'One function per node'): its reward and
        its K obstacle constraints at y; the RTI's data of that node (gradient of its negated reward, its
        constraints, their Jacobian, the Hessian of its Lagrangian, all with respect to y); and the control
        cost of moving there from the previous node."""
        d, K, lay = self.d, self.n_max, self._sphere_layout
        y, prev, y_D, ev = (ca.SX.sym(name, d) for name in ('y', 'prev', 'yD', 'ev'))
        p_D, dt, w_C = ca.SX.sym('pD', 3), ca.SX.sym('dt'), ca.SX.sym('wC')
        obs = ca.SX.sym('obs', K, 6)   # [x, y, z, radius, left of the imitation's motion (2)]
        w = ca.SX.sym('w', lay.size)
        points = self.arm.casadi_body_function()(y)   # its last sphere is the gripper point E(y)
        # the node stands for dt steps: its reward counts dt times (the call without y_prev has zero control term)
        reward = dt * casadi_step_reward(y, y, y_D, ev, points[:, -1], p_D, obs, w, lay)
        g = []
        for k in range(K):   # soft minimum over the body spheres of their clearance to obstacle k
            clear = [ca.sqrt(ca.sumsqr(points[:, i] - obs[k, :3].T) + 1e-12) - (obs[k, 3] + rho + self.margin)
                     for i, rho in enumerate(self.arm.body_radii)]
            nearest = ca.mmin(ca.vertcat(*clear))
            g.append(nearest - SOFT_MIN * ca.log(sum(ca.exp(-(c - nearest) / SOFT_MIN) for c in clear)))
        g = ca.vertcat(*g)
        inputs, names = [y, y_D, ev, p_D, dt, obs, w], ['y', 'yD', 'ev', 'pD', 'dt', 'obs', 'w']
        # derivatives with respect to y only: the parameters are not differentiated (nor their seeds generated)
        only_y = {'is_diff_in': [True] + [False] * (len(inputs) - 1)}
        node = ca.Function('mpc_node', inputs, [reward, g], names, ['reward', 'g'], only_y)
        lam, sigma = ca.SX.sym('lam', K), ca.SX.sym('sigma')   # sigma: the objective's factor in the Lagrangian
        rti_node = ca.Function('rti_node', inputs + [lam, sigma],
                               [ca.gradient(-reward, y), g, ca.jacobian(g, y),
                                ca.hessian(ca.dot(lam, g) - sigma * reward, y)[0]],
                               names + ['lam', 'sigma'], ['grad', 'g', 'jac', 'hess'])
        # moving to y in dt equal steps costs ||dy||^2 / dt (control_step is -||dy||^2)
        move = ca.Function('mpc_move', [y, prev, dt, w_C], [w_C * control_step(CASADI_OPS, y, prev, d) / ca.fmax(dt, 1.0)],
                           ['y', 'prev', 'dt', 'wC'], ['reward'], {'is_diff_in': [True, True, False, False]})
        return node, rti_node, move

    def _build(self, tol, max_iter, compiled, cache_dir):
        d, Tp, K = self.d, self.Tp, self.n_max
        node, rti_node, move = self._node_functions()
        x = ca.MX.sym('x', d * Tp)
        Y = ca.reshape(x, d, Tp)
        sizes = [d, d * Tp, d * Tp, 3 * Tp, Tp, 6 * K, self._sphere_layout.size]   # the parameters of _params
        params = ca.MX.sym('p', sum(sizes))
        y0, yD, ev, pD, dt, obs, w = ca.vertsplit(params, np.cumsum([0] + sizes).tolist())
        yD, ev, pD, obs = ca.reshape(yD, d, Tp), ca.reshape(ev, d, Tp), ca.reshape(pD, 3, Tp), ca.reshape(obs, K, 6)
        # each Function called once for all nodes (obs and w shared, the rewards summed): code of one node
        f_nodes, G = node.map('mpc_nodes', 'serial', Tp, [5, 6], [0])(Y, yD, ev, pD, dt.T, obs, w)
        f_moves = move.map('mpc_moves', 'serial', Tp, [3], [0])(Y, ca.horzcat(y0, Y[:, :-1]), dt.T,
                                                                 w[self._sphere_layout.C])
        G = ca.vec(G)   # constraint k of node j at j * K + k
        nlp = {'x': x, 'p': params, 'f': -(f_nodes + f_moves), 'g': G}
        opts = {'print_time': False, 'calc_lam_p': False,   # no parameter sensitivities (is_diff_in above)
                'ipopt': {'print_level': 0, 'sb': 'yes', 'tol': tol, 'acceptable_tol': 1e-4,
                          'max_iter': max_iter, 'warm_start_init_point': 'yes',
                          'warm_start_bound_push': 1e-6, 'warm_start_mult_bound_push': 1e-6,
                          'mu_init': 1e-3, 'mu_strategy': 'adaptive', 'bound_relax_factor': 0.0,
                          'constr_viol_tol': 1e-7, 'linear_solver': 'mumps'}}
        # The Lagrangian's Hessian is that of the control cost (convex, couples neighbouring nodes, constant) plus
        # one 7x7 block per node (reward and constraints of that node): ipopt's from the nodes' blocks (casadi's
        # AD of the whole graph took 0.74 ms per evaluation with 12 sphere slots, the blocks 0.29 ms), and the
        # real-time iteration's QP data at a linearisation point x with multipliers lam (module docstring),
        # whose blocks _rti makes positive definite
        lam, sigma = ca.MX.sym('lam', G.numel()), ca.MX.sym('sigma')
        node_data = rti_node.map('rti_nodes', 'serial', Tp, [5, 6, 8], [])
        _, _, _, hess_blocks = node_data(Y, yD, ev, pD, dt.T, obs, w, ca.reshape(lam, K, Tp), sigma)
        move_hess = ca.hessian(-f_moves, x)[0]
        opts['hess_lag'] = ca.Function('nlp_hess_l', [x, params, sigma, lam],
                                       [ca.triu(ca.diagcat(*ca.horzsplit(hess_blocks, d)) + sigma * move_hess)],
                                       ['x', 'p', 'lam_f', 'lam_g'], ['triu_hess_gamma_x_x'])
        self.solver = ca.nlpsol('mpc', 'ipopt', nlp, opts)
        grad, _, jac, blocks = node_data(Y, yD, ev, pD, dt.T, obs, w, ca.reshape(lam, K, Tp), 1.0)
        rti_data = ca.Function('rti_data', [x, params, lam],   # dense outputs: _InPlace returns their nonzeros
                               [ca.densify(e) for e in (ca.vec(grad) - ca.gradient(f_moves, x), G,
                                                        ca.diagcat(*ca.horzsplit(jac, d)), blocks, move_hess)])
        self._rti_function = rti_data   # what _generate_code writes
        if compiled:
            library = self._compiled_library(cache_dir)
            if library is not None:
                opts.pop('hess_lag')   # the library's nlp_hess_l is that function compiled
                self.solver = ca.nlpsol('mpc', 'ipopt', library, opts)
                rti_data = ca.external('rti_data', library)
        self._rti_data = _InPlace(rti_data)
        self._rti_qp = self._new_rti_qp()

    def _new_rti_qp(self):
        n, m = self.d * self.Tp, self.Tp * self.n_g
        return _InPlace(ca.conic('rti_qp', 'daqp', {'h': ca.Sparsity.dense(n, n), 'a': ca.Sparsity.dense(m, n)},
                                 {'error_on_fail': False}))

    def _generate_code(self, source):
        """Write the C code of what ipopt evaluates and of the RTI's QP data to the file source (before
        _build loads the compiled library). The folder is casadi's prefix, not the working directory: the
        node compiles in a thread of its own, and a chdir would move the whole process."""
        gen = ca.CodeGenerator(os.path.basename(source))
        for function in [self.solver.oracle(), self._rti_function] + [self.solver.get_function(name) for name
                                                                      in self.solver.get_function()]:
            gen.add(function)
        gen.generate(os.path.dirname(os.path.abspath(source)) + os.sep)

    def _compiled_library(self, cache_dir):
        """C code of the NLP functions compiled once (gcc -O1) and cached by content hash.

        The library is loaded (dlopen) only from a folder that is ours and not writable by group or others,
        and only if its SHA-256 is the one recorded next to it (`<library>.sha256`) when this code built it;
        otherwise it is rebuilt, or (foreign folder) the casadi virtual machine is used."""
        cache_dir = cache_dir or os.environ.get(
            'MANIP_LEARNING_CACHE', os.path.join(os.path.expanduser('~'), '.cache', 'manip_learning_ros'))
        os.makedirs(cache_dir, mode=0o700, exist_ok=True)
        unsafe = _unsafe_path(cache_dir)
        if unsafe:
            self.compile_status = f'not loading compiled code from {cache_dir}: {unsafe}; using the casadi ' \
                'virtual machine'
            return None
        with tempfile.TemporaryDirectory(dir=cache_dir) as tmp:
            source = os.path.join(tmp, 'mpc_nlp.c')
            self._generate_code(source)
            with open(source, 'rb') as fh:
                digest = hashlib.sha256(fh.read()).hexdigest()[:16]
            library = os.path.join(cache_dir, f'mpc_nlp_{digest}.so')
            if os.path.exists(library) and not _unsafe_path(library) and _recorded_hash(library) == _file_hash(library):
                self.compile_status = f'cached {library}'
                return library
            compiler = shutil.which('gcc') or shutil.which('cc')
            if compiler is None:
                self.compile_status = 'no C compiler: using the casadi virtual machine'
                return None
            out = os.path.join(tmp, 'lib.so')
            nice = [shutil.which('nice'), '-n', str(COMPILE_NICENESS)] if shutil.which('nice') else []
            proc = subprocess.run(nice + [compiler, '-O1', '-shared', '-fPIC', source, '-o', out],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                self.compile_status = f'compilation failed: {proc.stderr.strip()[:200]}'
                return None
            with open(out + '.sha256', 'w') as fh:
                fh.write(_file_hash(out))
            os.replace(out, library)
            os.replace(out + '.sha256', library + '.sha256')
            self.compile_status = f'compiled {library}'
            return library

    # ------------------------------------------------------------------ API
    def make_context(self, y_D, sigma_D, obstacles=None, groups=None, perception_std=0.0):
        """AdaptationContext for this adapter's arm and obstacle slots (groups: the weight slot of each sphere,
        reward_features.check_groups; perception_std: m per axis of the perceived centres, inflate_obstacles)."""
        return AdaptationContext(self.arm, y_D, sigma_D, obstacles, self.n_max, groups=groups,
                                 perception_std=perception_std, n_slots=self.layout.n_obstacles)

    def reset(self):
        """Forget the warm start (next step starts cold)."""
        self._warm = None

    def _times(self, t, T, stride):
        """Time steps of the horizon's nodes at step t: t + 1, then every `stride` steps, clipped at T."""
        return np.minimum(t + 1 + stride * np.arange(self.Tp), T)

    def _params(self, t, y_t, ctx, w, times):
        obs = np.tile(np.r_[FAR_CENTRE, 1.0, 1.0, 0.0], (self.n_max, 1))
        w, lay, sph = self.layout.check(w), self.layout, self._sphere_layout
        w_eff = np.zeros(sph.size)
        w_eff[:lay.P + 1], w_eff[[sph.B, sph.S]] = w[:lay.P + 1], w[[lay.B, lay.S]]   # w_D, w_C, w_P; w_B, w_S
        K = ctx.obstacles.shape[0]
        obs[:K, :4], obs[:K, 4:] = ctx.obstacles, ctx.lefts
        for k in range(K):   # sphere k carries the weights of its object's slot (zero: no sphere)
            w_eff[sph.O[k]] = w[lay.O[ctx.groups[k]]]
        return np.concatenate([y_t, ctx.y_ref[times].ravel(), ctx.exp_neg_var[times].ravel(), ctx.p_ref[times].ravel(),
                               np.diff(np.r_[t, times]), obs.T.ravel(), w_eff])

    def step(self, state, context, weights):
        """One MPC step from state = (t, y(t)) toward y(t+1) (Eq. 3.12) under `weights` (layout vector).

        Returns StepResult; success=False with the reason when the solver fails or the applied state
        violates a hard constraint.
        """
        t, y_t = state
        t = int(t)
        y_t = self.arm.check_configuration(y_t)
        ctx = context
        if not isinstance(ctx, AdaptationContext):
            raise ValueError('context must be an AdaptationContext (see make_context)')
        if not 0 <= t < ctx.T:
            raise ValueError(f'step index t={t} outside 0..{ctx.T - 1}')
        d, Tp = self.d, self.Tp
        start, start_cpu = time.perf_counter(), time.thread_time()
        self.last_iterations, failures = 0, []
        attempts = self.attempts
        if np.any(ctx.guided[self._times(t, ctx.T, self.stride)]):   # the guide leaves the imitation here: start on it
            attempts = tuple(a for a in attempts if a == (1, 'rti')) + ((1, 'guide'),) + \
                tuple(a for a in attempts if a not in ((1, 'rti'), (1, 'guide')))
        for stride, seed in attempts:
            times = self._times(t, ctx.T, stride * self.stride)
            p = self._params(t, y_t, ctx, weights, times)
            lbx, ubx = np.tile(self.lower, (Tp, 1)), np.tile(self.upper, (Tp, 1))
            fixed = times >= ctx.T
            lbx[fixed] = ubx[fixed] = ctx.y_D[-1]
            lam_x0, lam_g0 = np.zeros((Tp, d)), np.zeros((Tp, self.n_g))
            if seed in ('rti', 'warm'):
                if self._warm is None or self._warm[0] != t - 1:
                    continue
                _, prev_times, x_prev, lam_x_prev, lam_g_prev = self._warm   # moved on by one step
                x0, lam_x0, lam_g0 = (np.stack([np.interp(times, prev_times, a[:, i]) for i in range(a.shape[1])],
                                               axis=1) for a in (x_prev, lam_x_prev, lam_g_prev))
                new = times > prev_times[-1]
                x0[new] = ctx.guide[times[new]]   # nodes the previous window did not cover: on the guide
            elif seed == 'rest':   # y(t) passed the checks: a feasible point of the first node
                x0 = np.tile(y_t, (Tp, 1))
            else:                  # the guide or the imitation, its first node halfway from y(t)
                x0 = (ctx.guide if seed == 'guide' else ctx.y_D)[times].copy()
                x0[0] = 0.5 * (x0[0] + y_t)
            solve = self._rti if seed == 'rti' else self._solve
            X, lam_x, lam_g, status, converged, iterations = solve(x0, lam_x0, lam_g0, p, lbx, ubx)
            self.last_iterations += iterations
            viol = self._violations(X[0], ctx, t + 1) if converged else f'{"RTI QP" if seed == "rti" else "ipopt"}: {status}'
            if seed != 'rti' or not viol:   # a failed RTI leaves the previous solution to the ipopt attempts
                self._warm = (t, times, X, lam_x, lam_g)
            if not viol:
                return StepResult(t, X[0], X[0] - A_SYS * y_t, X, time.perf_counter() - start, True, '',
                                  self.last_iterations, seed == 'rti', time.thread_time() - start_cpu)
            failures.append(f'{seed} start, look-ahead {int(times[-1] - t)} steps: {viol}')
        reason = (f'step {t} of {ctx.T}: no next state that keeps the arm out of the obstacles was found '
                  f'({"; ".join(failures)}); {self._situation(y_t, ctx)}')
        return StepResult(t, y_t, y_t - A_SYS * y_t, np.tile(y_t, (Tp, 1)), time.perf_counter() - start, False,
                          reason, self.last_iterations, False, time.thread_time() - start_cpu)

    def _situation(self, q, ctx):
        """Where the arm is at q, for a failure reason: its closest body sphere to each obstacle."""
        if not ctx.obstacles.shape[0]:
            return 'no obstacles'
        clear = self.arm.body_clearance(q, ctx.obstacles)
        parts = []
        for k in range(clear.shape[0]):
            i = int(np.argmin(clear[k]))
            parts.append(f'the {self.arm.body_labels[i]} is {100 * clear[k, i]:.1f} cm from obstacle {k}')
        return ', '.join(parts)

    def _solve(self, x0, lam_x0, lam_g0, p, lbx, ubx):
        """One ipopt solve of a step's window: (X (Tp, d), lam_x, lam_g, return status, converged, iterations)."""
        Tp, d = self.Tp, self.d
        sol = self.solver(x0=np.clip(x0, lbx, ubx).ravel(), p=p, lbx=lbx.ravel(), ubx=ubx.ravel(),
                          lbg=0.0, ubg=np.inf, lam_x0=lam_x0.ravel(), lam_g0=lam_g0.ravel())
        stats = self.solver.stats()
        if stats.get('return_status') == 'User_Requested_Stop':
            # ipopt catches SIGINT during a solve and only ends that solve: the Ctrl-C is the caller's
            raise KeyboardInterrupt('SIGINT during an MPC solve')
        X = np.array(sol['x']).reshape(Tp, d)
        status = stats.get('return_status', 'unknown')
        converged = bool((stats.get('success') or status == 'Solved_To_Acceptable_Level') and np.all(np.isfinite(X)))
        return (X, np.array(sol['lam_x']).reshape(Tp, d), np.array(sol['lam_g']).reshape(Tp, self.n_g), status,
                converged, int(stats.get('iter_count', -1)))

    def _rti(self, x0, lam_x0, lam_g0, p, lbx, ubx):
        """One real-time iteration (module docstring): a full SQP step from x0 with multipliers lam_g0, the QP
        with the Lagrangian's Hessian made positive definite node by node.  Returns what _solve does."""
        Tp, d = self.Tp, self.d
        x, lam_x, lam_g = np.clip(x0, lbx, ubx).ravel(), lam_x0.ravel(), lam_g0.ravel()
        nodes = np.arange(Tp)

        def result(status, converged, iteration):
            return x.reshape(Tp, d), lam_x.reshape(Tp, d), lam_g.reshape(Tp, self.n_g), status, converged, iteration

        for iteration in range(1, RTI_MAX_ITERATIONS + 1):
            grad, G, jac, blocks, H = self._rti_data(x, p, lam_g)
            vals, vecs = np.linalg.eigh(blocks.reshape(Tp, d, d))   # symmetric: column-major = row-major
            H = H.reshape(Tp, d, Tp, d)
            H[nodes, :, nodes, :] += (vecs * np.maximum(vals, RTI_MIN_CURVATURE)[:, None, :]) @ vecs.transpose(0, 2, 1)
            dx, _, lam_a, lam_b = self._rti_qp(H.ravel(), grad, jac, -G, np.inf, np.maximum(lbx.ravel() - x, -RTI_TRUST),
                                               np.minimum(ubx.ravel() - x, RTI_TRUST), 0.0, lam_x, lam_g)
            stats = self._rti_qp.buffer.stats()
            if not (stats.get('success') and np.all(np.isfinite(dx))):
                self._rti_qp = self._new_rti_qp()   # a fresh QP solver (< 1 ms): keeps no state of a failure
                return result(stats.get('return_status', 'unknown'), False, iteration)
            x, lam_x, lam_g = x + dx, lam_b.copy(), lam_a.copy()
            if np.max(np.abs(dx[:d])) < 0.999 * RTI_TRUST:   # the applied state y(t+1) moved less than that
                return result('ok', True, iteration)
        return result(f'y(t+1) still moved by the trust region ({RTI_TRUST} rad) after {RTI_MAX_ITERATIONS} '
                      'iterations', False, RTI_MAX_ITERATIONS)

    def adapt(self, y_D, sigma_D, context=None, weights=None, y0=None, update=None, perception_std=0.0):
        """Adapt the imitation trajectory y_D (T+1, d) to the obstacles in `context` (Eqs. 3.7-3.12).

        context: obstacles (K, 4) as perceived or an AdaptationContext (which has its own perception_std);
        weights: layout vector (default: initial weights of Sec. 3.5.2); y0: start state (default y_D(0));
        update(t, y_t) may return a dict with new 'obstacles' (with their 'groups', default: those of the
        same number of spheres before) and/or 'weights' that take effect from step t on; perception_std: m
        per axis of the perceived centres, the obstacles are grown by UNCERTAINTY_K times it
        (inflate_obstacles).
        """
        ctx = context if isinstance(context, AdaptationContext) else \
            self.make_context(y_D, sigma_D, context, perception_std=perception_std)
        w = self.layout.initial() if weights is None else self.layout.check(weights)
        y = np.empty((ctx.T + 1, self.d))
        y[0] = ctx.y_D[0] if y0 is None else self.arm.check_configuration(y0)
        actions = np.zeros((ctx.T, self.d))
        times, iterations, rti, cpu = [], [], [], []
        self.reset()
        clearances = [self._clearance(y[0], ctx)]
        reason = self._violations(y[0], ctx, 0)
        if reason:
            return self._result(False, y[:1], actions[:0], times, iterations, clearances, ctx.T,
                                f'the start posture is not collision-free ({reason}; {self._situation(y[0], ctx)})')
        reason = self._violations(ctx.y_D[-1], ctx, 0)
        if reason:   # y(T) = y_D(T) (Eq. 3.11) cannot hold
            return self._result(False, y[:1], actions[:0], times, iterations, clearances, ctx.T,
                                f'the goal posture y_D(T) is not collision-free ({reason}; '
                                f'{self._situation(ctx.y_D[-1], ctx)}): move the goal or the obstacle')
        chosen = time.perf_counter()
        ctx.passage, guide, rewards = best_passage(self.arm, ctx.y_D, ctx.sigma_D, ctx.obstacles, w, self.layout,
                                                   ctx.p_D, ctx.groups)
        ctx.guide = ctx.y_D if guide is None else guide
        ctx.guided = np.max(np.abs(ctx.guide - ctx.y_D), axis=1) > 1e-3
        if ctx.passage is not None:   # the guide is the imitation terms' reference (module docstring)
            ctx.y_ref, ctx.p_ref = ctx.guide, self.arm.fk_positions(ctx.guide)
        nearest = ctx.groups[nearest_approach(ctx.p_D, ctx.obstacles)[1]] if ctx.passage is not None else 0
        learned, w = w, committed_weights(w, self.layout, ctx.passage, nearest)
        passage = (ctx.passage, rewards, time.perf_counter() - chosen)
        for t in range(ctx.T):
            if update is not None:
                change = update(t, y[t]) or {}
                if 'obstacles' in change:
                    ctx = ctx.with_obstacles(change['obstacles'], change.get('groups'))
                if 'weights' in change:
                    learned = self.layout.check(change['weights'])
                if change:
                    w = committed_weights(learned, self.layout, ctx.passage, nearest)
            res = self.step((t, y[t]), ctx, w)
            times.append(res.solve_time)
            iterations.append(res.iterations)
            rti.append(res.rti)
            cpu.append(res.cpu_time)
            if not res.success:
                return self._result(False, y[:t + 1], actions[:t], times, iterations, clearances, ctx.T,
                                    res.reason, passage=passage, per_step=(rti, cpu))
            y[t + 1], actions[t] = res.y_next, res.action
            clearances.append(self._clearance(y[t + 1], ctx))
        return self._result(True, y, actions, times, iterations, clearances, ctx.T, '', ctx.y_D[-1], passage,
                            (rti, cpu))

    # ------------------------------------------------------------------ verification (numpy)
    def _violations(self, q, ctx, t):
        tol = 1e-7
        msgs = []
        if np.any(q < self.lower - tol) or np.any(q > self.upper + tol):
            bad = [self.arm.joint_names[j] for j in np.where((q < self.lower - tol) | (q > self.upper + tol))[0]]
            msgs.append(f'joint limits violated ({", ".join(bad)})')
        if ctx.obstacles.shape[0]:
            clear = self.arm.body_clearance(q, ctx.obstacles)
            for k in np.where(np.min(clear, axis=1) < -1e-6)[0]:
                i = int(np.argmin(clear[k]))
                msgs.append(f'obstacle {k} penetrated by {-clear[k, i]:.4f} m ({self.arm.body_labels[i]})')
        if t == ctx.T and np.max(np.abs(q - ctx.y_D[-1])) > 1e-6:
            msgs.append(f'terminal state misses y_D(T) by {np.max(np.abs(q - ctx.y_D[-1])):.2e} rad')
        return '; '.join(msgs)

    def _clearance(self, q, ctx):
        """Clearance of the arm (gripper and links, kinematics.BODY_SPHERES) at q to each obstacle of ctx."""
        if not ctx.obstacles.shape[0]:
            return np.zeros(0)
        return np.min(self.arm.body_clearance(q, ctx.obstacles), axis=1)

    def _result(self, success, y, actions, times, iterations, clearances, T, reason, y_T=None, passage=(None, {}, 0.0),
                per_step=((), ())):
        n_slots = max((len(c) for c in clearances), default=0)
        per_slot = np.full((len(clearances), n_slots), np.inf)
        for t, c in enumerate(clearances):
            per_slot[t, :len(c)] = c
        min_clear = np.min(per_slot, axis=0) if n_slots else np.zeros(0)
        step_clear = np.min(per_slot, axis=1) if n_slots else np.full(len(clearances), np.inf)
        checks = {'joint_limits': bool(np.all(y >= self.lower - 1e-7) and np.all(y <= self.upper + 1e-7)),
                  'obstacles': bool(np.all(step_clear >= -1e-6)),
                  'terminal': bool(y.shape[0] == T + 1 and y_T is not None
                                   and np.max(np.abs(y[-1] - y_T)) <= 1e-6)}
        if success and not all(checks.values()):
            success = False
            reason = 'constraint check failed: ' + ', '.join(k for k, v in checks.items() if not v)
        return AdaptationResult(success, y, actions, np.asarray(times), min_clear, reason, checks, iterations,
                                step_clear, *passage, np.asarray(per_step[0], dtype=bool),
                                np.asarray(per_step[1], dtype=float))
