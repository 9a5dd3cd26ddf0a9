"""Sequential tasks of thesis chapter 4: task models as data, primitives, episodes in the simulator.

A task model (config/tasks/<name>.yaml) is a sequence of primitives {p_1..p_N}, each with one subgoal
parameter g_i (initial mean mu0, exploration std sigma, physical bounds), a training grid of object poses,
the cost weights w_T, w_c (eqs. 4.7-4.8) and a success criterion. The primitive implementations are
registered by name in PRIMITIVES; the YAML chooses and orders them.

Microwave ("open the microwave", 4.4), all poses derived from the perceived microwave pose (task_context):
- reach_grasp(g1): PRM* from the current configuration to a pre-grasp 10 cm in front of the handle, then a
  straight Cartesian approach to the handle bar at height offset g1 (m, relative to the bar centre; the bar
  is 24 cm long, its stand-offs at +-0.113 m) with the gripper horizontal and normal to the door; the
  gripper closes and must hold the handle (point constraint of the simulator).
- pull_open(g2): Cartesian arc of the grasp point about the hinge up to door angle g2 (rad), orientation
  turning with the door, waypoints every PULL_STEP (shared by the arcs to different g2); release and
  retract 8 cm along the door normal.
- insert_push(g3): PRM* to a point above the wedge between the partially opened door and the frame, lower
  the gripper into the wedge (radius 0.24 m from the hinge, on the bisector of the measured opening), the
  gripper pointing down and tilted by the pitch g3 (rad, about the radial axis; > 0 leans the fingers
  towards the door), then sweep the arc to 1.75 rad so that the gripper pushes the door fully open.
Success: door angle >= success.door_open at the end, with no unplanned collision (any contact of an arm
link, or of the gripper with anything but the planned link of the current phase, above 1 N), no planning
or IK failure, no lost grasp and no rejected or aborted trajectory. The subgoals matter physically: the
grasp height decides whether the open fingers clear the handle stand-offs and whether the horizontal
grasp and the pull arc are reachable at the microwave's height; the pull angle decides whether the
gripper fits into the wedge (its chord at 0.24 m is 0.48 sin(g2/2)) and whether the arc stays reachable;
the pitch decides whether the descent and the push sweep are reachable and collision free.

Pick-place (4.3.3: reach, grasp, transport, place, withdraw) is the second, smaller example.

Costs (eqs. 4.6-4.8): each primitive's cost is w_T (1 - success) + w_c * sum_t ||y_{t+1} - y_t|| over its
executed joint path y, i.e. the path length (eq. 4.8 squares the steps; for steps of the fixed size delta of
eq. 4.3 the two differ by the factor delta, and the length does not depend on the discretisation); a failed primitive
gets w_T and every later primitive counts as failed too (the episode stops there), so the sequential cost
J(Gamma_i) of eq. 4.9 penalises subgoals that make later primitives fail.

Features phi(s) (4.4.1): location and orientation of the handle (grasp link) relative to the torso:
[x, y, z, cos(yaw), sin(yaw), 1].
"""
import dataclasses
import itertools
import math
import os

import numpy as np
import yaml
from scipy.interpolate import PchipInterpolator

from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.robot.joint_interface import TrajectoryRejected
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.paths import share_path
from manip_learning_ros.sequential.primitive_planning import (LIMIT_MARGIN, PrimitivePlanner, SceneCollisionChecker,
                                                   cartesian_path, interpolate_path, path_length, time_parametrize)

HOME = np.array([0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0])
LIMB = 'left'
CONTACT_FORCE = 1.0  # N: contacts below this are grazes, not collisions
START_TOLERANCE = 1e-3  # rad: a path starting farther from the measured configuration is joined to it
DELTA = 0.05  # rad, eq. 4.3 step bound
PULL_STEP = 0.1  # rad: door-angle spacing of the pull arc's waypoints


@dataclasses.dataclass
class PrimitiveSpec:
    name: str
    subgoal: str
    mu0: float
    sigma: float
    bounds: tuple
    unit: str = ''


@dataclasses.dataclass
class TaskModel:
    """A sequential task: primitives with subgoal distributions, training grid, costs and success."""
    name: str
    scene: str
    object: str
    primitives: list
    training: dict
    costs: dict
    success: dict
    extra: dict

    @property
    def mu0(self):
        return np.array([p.mu0 for p in self.primitives])

    @property
    def sigma(self):
        return np.array([p.sigma for p in self.primitives])

    @property
    def bounds(self):
        return np.array([p.bounds for p in self.primitives], dtype=float)


def load_task(task):
    """TaskModel from a shipped name ('microwave'), a YAML path or a dict."""
    if isinstance(task, TaskModel):
        return task
    if isinstance(task, dict):
        spec = dict(task)
    else:
        path = task if str(task).endswith('.yaml') else share_path('config', 'tasks', f'{task}.yaml')
        if not os.path.isfile(path):
            raise ValueError(f'unknown task {task!r}: no file {path}')
        with open(path) as fh:
            spec = yaml.safe_load(fh)
    for key in ('name', 'scene', 'object', 'primitives', 'training', 'costs', 'success'):
        if key not in spec:
            raise ValueError(f'task model lacks {key!r}')
    prims = []
    for p in spec['primitives']:
        if p['name'] not in PRIMITIVES:
            raise ValueError(f'unknown primitive {p["name"]!r} (known: {sorted(PRIMITIVES)})')
        lo, hi = (float(b) for b in p['bounds'])
        prim = PrimitiveSpec(p['name'], p['subgoal'], float(p['mu0']), float(p['sigma']), (lo, hi), p.get('unit', ''))
        if not (lo < hi and lo <= prim.mu0 <= hi and prim.sigma > 0):
            raise ValueError(f'primitive {prim.name}: need lower < upper bound, mu0 inside, sigma > 0')
        prims.append(prim)
    extra = {k: v for k, v in spec.items() if k not in ('name', 'scene', 'object', 'primitives', 'training',
                                                        'costs', 'success')}
    return TaskModel(spec['name'], spec['scene'], spec['object'], prims, dict(spec['training']),
                     {k: float(v) for k, v in spec['costs'].items()}, dict(spec['success']), extra)


def training_states(task, stride=1):
    """Training object poses (M, 4) [x, y, z, yaw] of the task grid; stride > 1 keeps every stride-th
    grid value per axis (the reduced grid of the same code path)."""
    task = load_task(task)
    if int(stride) < 1:
        raise ValueError(f'stride must be >= 1, got {stride}')
    tr = task.training
    lo, hi, step = np.array(tr['position_min'], float), np.array(tr['position_max'], float), float(tr['position_step'])
    axes = [np.round(np.arange(lo[i], hi[i] + step / 2, step), 6)[::int(stride)] for i in range(3)]
    yaws = np.round(np.arange(tr['yaw_min'], tr['yaw_max'] + tr['yaw_step'] / 2, tr['yaw_step']), 6)[::int(stride)]
    return np.array(list(itertools.product(*axes, yaws)))


def state_range(task):
    """Lower and upper corners (4,) [x, y, z, yaw] of the training range of object poses."""
    tr = load_task(task).training
    return (np.array(list(tr['position_min']) + [tr['yaw_min']], float),
            np.array(list(tr['position_max']) + [tr['yaw_max']], float))


def random_states(task, n, rng):
    """n uniformly random object poses in the training range (held-out test states)."""
    lo, hi = state_range(task)
    return rng.uniform(lo, hi, size=(int(n), 4))


def scene_overrides(task, state):
    state = _check_state(state)
    return {'objects': {task.object: {'position': state[:3].tolist(), 'yaw': float(state[3])}}}


def _check_state(state):
    state = np.asarray(state, dtype=float)
    if state.shape != (4,) or not np.all(np.isfinite(state)):
        raise ValueError(f'a state is a finite [x, y, z, yaw], got {state}')
    return state


def features(context, task):
    """phi(s): grasp-link (handle) position relative to the torso, cos/sin of its yaw, bias (eq. 4.12)."""
    task = load_task(task)
    entry = context['objects'][task.object]
    ref = entry.get('grasp_link', entry)
    p, yaw = np.asarray(ref['position'], dtype=float), float(ref['yaw'])
    return np.array([p[0], p[1], p[2], math.cos(yaw), math.sin(yaw), 1.0])


def rotz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle(axis, a):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


@dataclasses.dataclass
class PrimitiveOutcome:
    success: bool
    cost_path: float
    reason: str = ''


@dataclasses.dataclass
class EpisodeResult:
    """One planned and executed episode: per-primitive costs J(T_i) (eq. 4.6), success, failure reason."""
    subgoals: np.ndarray
    costs: np.ndarray
    success: bool
    failed_primitive: int
    reason: str
    path_lengths: np.ndarray

    def sequential_costs(self):
        """J(Gamma_i) = sum_{d >= i} J(T_d) (eq. 4.9)."""
        return np.cumsum(self.costs[::-1])[::-1]


class EpisodeRunner:
    """Plans and executes episodes of one task in one BaxterSimulation, reusing per-state roadmaps.

    set_state(state) loads the scene with the object at the state and builds the collision checker and
    one PRM* roadmap per primitive (kept for all episodes of that state); run(subgoals) executes one episode
    from the home posture and returns an EpisodeResult.
    """

    def __init__(self, task, delta=DELTA, plan_time=1.0, speed=0.6, transit_speed=0.9, robot=None):
        self.task = load_task(task)
        self.arm = BaxterArm(LIMB)
        # robot: an in-process BaxterSimulation (default, for learning episodes) or any object with its
        # interface, e.g. ros_robot.RosRobot for the robot on the ROS graph
        self.sim = BaxterSimulation(self.task.scene) if robot is None else robot
        self.delta, self.plan_time = float(delta), float(plan_time)
        self.speed, self.transit_speed = float(speed), float(transit_speed)
        self.state = None
        self.checker = None
        self.planners = {}
        self.log = []

    def close(self):
        if self.checker is not None:
            self.checker.close()
        self.sim.close()

    def set_state(self, state):
        """Load the scene with the object at `state`; the collision checker is built once and re-posed."""
        state = _check_state(state)
        if self.state is not None and np.array_equal(state, self.state):
            return
        overrides = scene_overrides(self.task, state)
        self.sim.load_scene(self.task.scene, overrides)
        if self.checker is None:
            self.checker = SceneCollisionChecker(self.task.scene, overrides)
        self.checker.set_object_pose(self.task.object, state[:3], state[3])
        self.planners = {}
        self.state = state

    def planner(self, key):
        if key not in self.planners:
            self.planners[key] = PrimitivePlanner(self.checker, self.arm.lower, self.arm.upper, self.delta)
        return self.planners[key]

    def perceive(self):
        ctx = self.sim.task_context()
        self.checker.update_from_context(ctx)
        return ctx

    # ------------------------------------------------------------- execution helpers
    def execute(self, path, planned_links=(), what='', goal_tolerance=0.03, transit=0):
        """Run a joint path in the sim (its first `transit` segments are free-space motion at transit_speed);
        fail on rejection/abort or an unplanned contact (> CONTACT_FORCE)."""
        path = np.asarray(path)
        if len(path) < 2:
            return PrimitiveOutcome(True, 0.0)
        q_now = self.sim.joint_positions(LIMB)
        if np.max(np.abs(q_now - path[0])) > START_TOLERANCE:
            # the arm is not where the path was planned to start (e.g. held back by the door while pulling):
            # join it to the path first, so the timing covers that distance
            join = interpolate_path(np.array([q_now, path[0]]), self.delta)
            path = np.vstack([join, path[1:]])
            fast = slice(len(join) - 1, len(join) - 1 + transit)  # the join itself stays slow
        else:
            fast = slice(0, transit)
        times, vel = self.timing(path, fast)
        t0 = self.sim.sim_time
        try:
            status, _ = self.sim.execute_trajectory(LIMB, self.arm.joint_names, times[1:], path[1:], vel[1:],
                                                    record_every=1000, goal_tolerance=goal_tolerance,
                                                    goal_time_tolerance=0.3)
        except TrajectoryRejected as exc:
            return PrimitiveOutcome(False, 0.0, f'{what}: trajectory rejected: {exc}')
        bad = self.unplanned_contacts(t0, planned_links)
        if bad:
            return PrimitiveOutcome(False, 0.0, f'{what}: collision {bad[0]}')
        if status.state != 'succeeded':
            return PrimitiveOutcome(False, 0.0, f'{what}: trajectory {status.state}: {status.error_string}')
        return PrimitiveOutcome(True, path_length(path))

    def timing(self, path, fast=slice(0, 0)):
        """Waypoint times (the segments `fast` at transit_speed, the rest at speed) and shape-preserving
        (PCHIP) knot velocities, zero at both ends: the Hermite spline of the simulator then cannot
        overshoot the waypoints (no joint-limit violations)."""
        ratio = np.full(len(path) - 1, self.speed)
        ratio[fast] = self.transit_speed
        times = time_parametrize(path, self.arm.velocity_limits, ratio) + 0.02
        times[0] = 0.0
        vel = PchipInterpolator(times, path, axis=0).derivative()(times)
        vel[0] = vel[-1] = 0.0
        return times, np.clip(vel, -self.arm.velocity_limits, self.arm.velocity_limits)

    def unplanned_contacts(self, since, planned_links=()):
        out = []
        for ev in self.sim.contact_events(since=since, min_force=CONTACT_FORCE):
            gripper = ev.robot_link.startswith(('l_gripper', 'left_gripper', 'left_hand'))
            if gripper and ev.object_name == self.task.object and ev.object_link in planned_links:
                continue
            out.append((ev.robot_link, ev.object_name, ev.object_link, round(ev.normal_force, 1)))
        return out

    def wait(self, seconds, planned_links=(), what=''):
        t0 = self.sim.sim_time
        self.sim.run(seconds)
        bad = self.unplanned_contacts(t0, planned_links)
        return PrimitiveOutcome(not bad, 0.0, f'{what}: collision {bad[0]}' if bad else '')

    def ik(self, p, R, q0):
        res = self.arm.ik(p, R, q0=q0, restarts=3, max_iter=100, limit_margin=LIMIT_MARGIN)
        return res.q if res.success else None

    def cartesian(self, positions, rotations, q0, allowed=(), door=None):
        """IK path through waypoints, collision checked with the given allowed pairs (door angles per point)."""
        path, why = cartesian_path(self.arm, positions, rotations, q0, self.delta)
        if path is None:
            return None, why
        self.checker.allow(allowed)
        n = len(path)
        for k, q in enumerate(path):
            if door is not None:
                self.checker.set_object_joint(self.task.object, 'door_hinge', np.interp(k / max(n - 1, 1),
                                                                                         *door))
            hits = self.checker.colliding_pairs(q)
            if hits:
                return None, f'Cartesian path in collision: {hits[0]}'
        return path, ''

    def plan_to(self, key, q_goal, allowed=()):
        return self.plan_between(key, self.sim.joint_positions(LIMB), q_goal, allowed)

    def plan_between(self, key, q_start, q_goal, allowed=(), time_limit=None):
        """Query of the planner `key` (straight segment, warm start, PRM*; see PrimitivePlanner.plan) from
        q_start kept inside the joint limits."""
        self.checker.allow(allowed)
        q = np.clip(q_start, self.arm.lower + LIMIT_MARGIN, self.arm.upper - LIMIT_MARGIN)
        limit = self.plan_time if time_limit is None else float(time_limit)
        return self.planner(key).plan(q, q_goal, limit)

    # ------------------------------------------------------------- episode
    def run(self, subgoals):
        """Plan and execute all primitives with the given subgoals from the home posture (one episode)."""
        if self.state is None:
            raise ValueError('call set_state(state) before run()')
        g = np.asarray(subgoals, dtype=float)
        n = len(self.task.primitives)
        if g.shape != (n,) or not np.all(np.isfinite(g)):
            raise ValueError(f'subgoals must be {n} finite numbers, got {subgoals}')
        self.sim.reset()
        self.sim.clear_contacts()
        self.memory = {}
        w_T, w_c = self.task.costs['w_T'], self.task.costs['w_c']
        costs, lengths = np.full(n, w_T), np.zeros(n)
        for i, prim in enumerate(self.task.primitives):
            out = PRIMITIVES[prim.name](self, g[i])
            if not out.success:
                return EpisodeResult(g, costs, False, i, f'{prim.name}: {out.reason}', lengths)
            costs[i], lengths[i] = w_c * out.cost_path, out.cost_path
        ok, why = SUCCESS[self.task.name](self)
        if not ok:
            costs[-1] = w_T
            return EpisodeResult(g, costs, False, n - 1, why, lengths)
        return EpisodeResult(g, costs, True, -1, '', lengths)


# ----------------------------------------------------------------- microwave geometry
class MicrowaveGeometry:
    """Handle, hinge and wedge poses of the microwave model (models/microwave.urdf) at a perceived pose."""
    HINGE = np.array([-0.16, 0.23, 0.0])
    HANDLE = np.array([-0.066, -0.31, 0.14])  # in the door frame (= hinge frame at angle 0)
    WEDGE_RADIUS = 0.24

    def __init__(self, position, yaw):
        self.p, self.yaw = np.asarray(position, float), float(yaw)
        self.R = rotz(self.yaw)
        self.hinge = self.p + self.R @ self.HINGE

    def door_rot(self, angle):
        return self.R @ rotz(-angle)

    def handle(self, angle, z_offset=0.0):
        return self.hinge + self.door_rot(angle) @ (self.HANDLE + [0, 0, z_offset])

    def grasp_rotation(self, angle):
        """Gripper frame: z along the door normal (into the door), y horizontal along the door, x down."""
        D = self.door_rot(angle)
        z, y = D[:, 0], D[:, 1]
        return np.column_stack([np.cross(y, z), y, z])

    def wedge_point(self, phi, height=0.14):
        return self.hinge + self.door_rot(phi) @ np.array([0.0, -self.WEDGE_RADIUS, height])

    def push_rotation(self, phi, pitch):
        """Gripper pointing down, y radial, tilted by pitch about the radial axis towards the door."""
        D = self.door_rot(phi)
        radial = -D[:, 1]
        z = axis_angle(radial, -pitch) @ np.array([0.0, 0.0, -1.0])
        y = radial
        return np.column_stack([np.cross(y, z), y, z])


def _microwave(runner):
    ctx = runner.perceive()
    e = ctx['objects'][runner.task.object]
    return MicrowaveGeometry(e['position'], e['yaw']), ctx


def plan_grasp(runner, geo, g1, seed=None):
    """Pre-grasp configuration (IK seeded with `seed`, default the home posture) and Cartesian approach to
    the handle at height offset g1.

    Returns (dict(q_pre, approach, flip), '') or (None, reason)."""
    allowed = {(runner.task.object, 'handle', 'gripper')}  # the open fingers straddle the bar closely
    why = 'no IK for the pre-grasp'
    for flip in (1.0, -1.0):  # the two horizontal grasps (fingers' x axis down or up)
        R = geo.grasp_rotation(0.0) * [flip, flip, 1.0]
        target = geo.handle(0.0, g1) + 0.012 * R[:, 2]
        pre = target - 0.10 * R[:, 2]
        q_pre = runner.ik(pre, R, HOME if seed is None else seed)
        if q_pre is None:
            continue
        runner.checker.set_object_joint(runner.task.object, 'door_hinge', 0.0)
        approach, why = runner.cartesian(np.linspace(pre, target, 5)[1:], [R] * 4, q_pre, allowed)
        if approach is not None:
            return {'q_pre': q_pre, 'approach': approach, 'flip': flip}, ''
    return None, f'approach: {why}'


class PullArc:
    """The pull arcs of one grasp (handle height g1, grasp flip, grasp configuration): the grasp point moves
    on the circle about the hinge, the gripper turning with the door. Waypoints sit at the multiples of
    PULL_STEP below the target angle g2 and at g2 itself, so the arcs to different g2 share their waypoints:
    each one's IK (seeded with the previous waypoint's solution only) and the collision check of the segment
    before it (EpisodeRunner.cartesian: steps <= delta, the door at the angle interpolated along the
    segment) are computed once.
    The first grid waypoint that fails bounds every pull of this grasp: `failed_at` = its angle, and a pull
    to g2 > failed_at is infeasible."""

    def __init__(self, runner, geo, g1, flip, q_grasp):
        self.runner, self.geo, self.g1, self.flip = runner, geo, float(g1), float(flip)
        self.angles, self.q, self.segments = [0.0], [np.asarray(q_grasp, float)], []
        self.failed_at, self.why = None, ''

    def waypoint(self, angle):
        R = self.geo.grasp_rotation(0.5 * angle) * [self.flip, self.flip, 1.0]  # the bar may turn in the fingers
        return self.geo.handle(angle, self.g1) + 0.012 * R[:, 2], R

    def _segment(self, q0, a0, a1):
        """Joint path (steps <= delta) from q0 at door angle a0 to the waypoint at a1, or (None, why)."""
        p, R = self.waypoint(a1)
        return self.runner.cartesian([p], [R], q0, {(self.runner.task.object, 'handle', 'gripper')},
                                     door=([0.0, 1.0], [a0, a1]))

    def extend(self, angle):
        """Compute the grid waypoints below `angle` (rad) not known yet; stops at the first failure."""
        while self.failed_at is None and len(self.angles) * PULL_STEP < angle - 1e-9:
            a = len(self.angles) * PULL_STEP
            seg, why = self._segment(self.q[-1], self.angles[-1], a)
            if seg is None:
                self.failed_at, self.why = a, why
                return
            self.angles.append(a)
            self.q.append(seg[-1])
            self.segments.append(seg)

    def path(self, g2):
        """Joint path of the pull to g2 > 0 from the grasp configuration, or (None, reason)."""
        if not g2 > 0:
            raise ValueError(f'a pull angle must be > 0, got {g2}')
        self.extend(g2)
        if self.failed_at is not None and g2 >= self.failed_at - 1e-9:
            return None, f'IK or collision on the arc at {self.failed_at:.2f} rad: {self.why}'
        k = int(np.searchsorted(self.angles, g2 - 1e-9)) - 1  # last grid waypoint below g2
        last, why = self._segment(self.q[k], self.angles[k], g2)
        if last is None:
            return None, why
        return np.vstack([self.q[0]] + [s[1:] for s in self.segments[:k]] + [last[1:]]), ''


def plan_pull(runner, geo, g1, flip, g2, q_grasp, arc=None):
    """Cartesian pull arc from the grasp to door angle g2 (PullArc; pass `arc` to share its waypoints);
    returns (dict(path, end, R), '') or (None, why)."""
    arc = PullArc(runner, geo, g1, flip, q_grasp) if arc is None else arc
    path, why = arc.path(g2)
    if path is None:
        return None, f'pull: {why}'
    end, R = arc.waypoint(g2)
    return {'path': path, 'end': end, 'R': R}, ''


def plan_retract(runner, end, R, q, door_angle):
    """Retract 8 cm along the gripper axis after releasing the handle (door at door_angle); the fingers start
    opened against the door, as the release left them."""
    runner.checker.set_object_joint(runner.task.object, 'door_hinge', door_angle)
    back = [end - s * R[:, 2] for s in (0.04, 0.08)]
    path, why = runner.cartesian(back, [R, R], q, {(runner.task.object, 'handle', 'gripper'),
                                                   (runner.task.object, 'door', 'gripper')})
    return path, (f'retract: {why}' if path is None else '')


def plan_insert(runner, geo, theta, g3, q_seed):
    """Configuration above the wedge of the door opened to theta, descent (pitch g3) and push sweep.

    Returns (dict(q_above, descent, push), '') or (None, reason); the door is left at theta in the checker."""
    phi0 = theta / 2.0
    tip = geo.wedge_point(phi0)
    R0 = geo.push_rotation(phi0, g3)
    above = tip + np.array([0.0, 0.0, 0.16])
    q_above = runner.ik(above, R0, q_seed)
    if q_above is None:
        return None, 'no IK above the wedge'
    runner.checker.set_object_joint(runner.task.object, 'door_hinge', theta)
    descent, why = runner.cartesian(np.linspace(above, tip, 5)[1:], [R0] * 4, q_above)
    if descent is None:
        return None, f'insert: {why}'
    phis = np.linspace(phi0, 1.75, max(3, int(np.ceil((1.75 - phi0) / 0.1))) + 1)[1:]
    allowed = {(runner.task.object, 'door', 'gripper'), (runner.task.object, 'handle', 'gripper')}
    push, why = runner.cartesian([geo.wedge_point(f) for f in phis], [geo.push_rotation(f, g3) for f in phis],
                                 descent[-1], allowed, door=([0.0, 1.0], [theta, 1.75 + 0.17]))
    runner.checker.set_object_joint(runner.task.object, 'door_hinge', theta)
    if push is None:
        return None, f'push: {why}'
    return {'q_above': q_above, 'descent': descent, 'push': push}, ''


def settle(runner, timeout=0.5, period=0.05, tolerance=1e-3):
    """Wait (sim time, at most `timeout`) until the arm has stopped: a trajectory counts as finished within
    its goal tolerance, and the fingers must not close while the arm still creeps towards the handle."""
    q = runner.sim.joint_positions(LIMB)
    for _ in range(int(round(timeout / period))):
        runner.sim.run(period)
        q_next = runner.sim.joint_positions(LIMB)
        if np.max(np.abs(q_next - q)) < tolerance:
            return
        q = q_next


def close_on_handle(runner):
    """Close the gripper on the handle once the arm has settled; PrimitiveOutcome (fails if the handle is
    not held)."""
    settle(runner)
    runner.sim.command_gripper(LIMB, 0.0)
    hold = runner.wait(0.35, ('handle',), 'grasp')
    if not hold.success:
        return hold
    st = runner.sim.gripper_state(LIMB)
    if not (st['attached'] and st['object'] == runner.task.object):
        return PrimitiveOutcome(False, 0.0, f'grasp failed (gripper {st["position"]:.0f} %, object {st["object"]})')
    return PrimitiveOutcome(True, 0.0)


def check_pulled(runner, g2):
    st = runner.sim.gripper_state(LIMB)
    if not st['attached']:
        return PrimitiveOutcome(False, 0.0, 'grasp lost while pulling')
    angle = runner.sim.door_angle(runner.task.object)
    if angle < g2 - 0.15:
        return PrimitiveOutcome(False, 0.0, f'door at {angle:.2f} rad after pulling to {g2:.2f}')
    runner.sim.command_gripper(LIMB, 100.0)
    return runner.wait(0.25, ('handle', 'door'), 'release')


def reach_grasp(runner, g1):
    """p1: PRM* to the pre-grasp, approach the handle at height offset g1, close the gripper."""
    geo, _ = _microwave(runner)
    grasp, why = plan_grasp(runner, geo, g1)
    if grasp is None:
        return PrimitiveOutcome(False, 0.0, why)
    plan = runner.plan_to('reach', grasp['q_pre'])
    if not plan.success:
        return PrimitiveOutcome(False, 0.0, f'reach: {plan.reason}')
    out = runner.execute(np.vstack([plan.path, grasp['approach'][1:]]), ('handle',), 'reach',
                         transit=len(plan.path) - 1)
    if not out.success:
        return out
    hold = close_on_handle(runner)
    if not hold.success:
        return hold
    runner.memory.update(g1=g1, geo=geo, flip=grasp['flip'])
    return PrimitiveOutcome(True, out.cost_path)


def pull_open(runner, g2):
    """p2: pull the handle along the door arc to angle g2, release, retract."""
    geo, g1, flip = runner.memory['geo'], runner.memory['g1'], runner.memory['flip']
    pull, why = plan_pull(runner, geo, g1, flip, g2, runner.sim.joint_positions(LIMB))
    if pull is None:
        return PrimitiveOutcome(False, 0.0, why)
    out = runner.execute(pull['path'], ('handle',), 'pull', goal_tolerance=0.25)  # the door loads the arm
    if not out.success:
        return out
    rel = check_pulled(runner, g2)
    if not rel.success:
        return rel
    retract, why = plan_retract(runner, pull['end'], pull['R'], runner.sim.joint_positions(LIMB),
                                runner.sim.door_angle(runner.task.object))
    if retract is None:
        return PrimitiveOutcome(False, 0.0, why)
    out2 = runner.execute(retract, ('handle',), 'retract')
    if not out2.success:
        return out2
    return PrimitiveOutcome(True, out.cost_path + out2.cost_path)


def insert_push(runner, g3, seed=None):
    """p3: PRM* above the wedge, lower the gripper (pitch g3) into it, sweep the arc to push the door open.
    seed: IK seed above the wedge (default the current configuration)."""
    geo, ctx = _microwave(runner)
    theta = ctx['objects'][runner.task.object]['joints']['door_hinge']
    ins, why = plan_insert(runner, geo, theta, g3, runner.sim.joint_positions(LIMB) if seed is None else seed)
    if ins is None:
        return PrimitiveOutcome(False, 0.0, why)
    plan = runner.plan_to('insert', ins['q_above'])
    if not plan.success:
        return PrimitiveOutcome(False, 0.0, f'transit: {plan.reason}')
    out = runner.execute(np.vstack([plan.path, ins['descent'][1:]]), (), 'insert', transit=len(plan.path) - 1)
    if not out.success:
        return out
    out2 = runner.execute(ins['push'], ('door', 'handle'), 'push', goal_tolerance=0.25)
    if not out2.success:
        return out2
    return PrimitiveOutcome(True, out.cost_path + out2.cost_path)


def microwave_success(runner):
    angle = runner.sim.door_angle(runner.task.object)
    need = float(runner.task.success['door_open'])
    return (angle >= need), f'door only at {angle:.2f} rad (< {need})'


# ----------------------------------------------------------------- pick-place (second example)
def _top_grasp(yaw):
    """Gripper pointing down, fingers closing along the horizontal direction at yaw."""
    z = np.array([0.0, 0.0, -1.0])
    y = rotz(yaw) @ np.array([0.0, 1.0, 0.0])
    return np.column_stack([np.cross(y, z), y, z])


def _bottle(runner):
    ctx = runner.perceive()
    e = ctx['objects'][runner.task.object]
    return np.asarray(e['position'], float)


def _links(runner):
    return tuple(runner.checker.scene.objects[runner.task.object].link_names.values())


def _allowed(runner):
    return {(runner.task.object, link, 'gripper') for link in _links(runner)}


def pp_reach(runner, height):
    """Reach: PRM* to `height` above the bottle's grasp point (its neck, 0.18 m above its base)."""
    p = _bottle(runner) + [0, 0, 0.18]
    runner.memory.update(grasp_point=p)
    q = runner.ik(p + [0, 0, height], _top_grasp(0.0), HOME)
    if q is None:
        return PrimitiveOutcome(False, 0.0, 'no IK above the object')
    plan = runner.plan_to('reach', q)
    if not plan.success:
        return PrimitiveOutcome(False, 0.0, plan.reason)
    runner.memory.update(height=height)
    return runner.execute(plan.path, (), 'reach')


def pp_grasp(runner, angle):
    """Grasp: turn the gripper to `angle` about the vertical, descend, close."""
    p, h = runner.memory['grasp_point'], runner.memory['height']
    R = _top_grasp(angle)
    path, why = runner.cartesian(np.linspace(p + [0, 0, h], p, 5), [R] * 5, runner.sim.joint_positions(LIMB),
                                 _allowed(runner))
    if path is None:
        return PrimitiveOutcome(False, 0.0, why)
    out = runner.execute(path, _links(runner), 'grasp')
    if not out.success:
        return out
    runner.sim.command_gripper(LIMB, 0.0)
    runner.sim.run(0.35)
    st = runner.sim.gripper_state(LIMB)
    if not (st['attached'] and st['object'] == runner.task.object):
        return PrimitiveOutcome(False, 0.0, 'grasp failed')
    runner.memory.update(R=R)
    return out


def pp_transport(runner, height):
    """Transport: lift, then PRM* to `height` above the target area (grasped object allowed)."""
    target = np.array(list(runner.task.extra['target']) + [runner.memory['grasp_point'][2]])
    R = runner.memory['R']
    q = runner.ik(target + [0, 0, height], R, runner.sim.joint_positions(LIMB))
    if q is None:
        return PrimitiveOutcome(False, 0.0, 'no IK above the target')
    lift, why = runner.cartesian([runner.sim.endpoint_state(LIMB)[0] + [0, 0, height]], [R],
                                 runner.sim.joint_positions(LIMB), _allowed(runner))
    if lift is None:
        return PrimitiveOutcome(False, 0.0, f'lift: {why}')
    out = runner.execute(lift, _links(runner), 'lift')
    if not out.success:
        return out
    runner.checker.set_object_pose(runner.task.object, [0.0, -2.0, -0.5], 0.0)  # carried: not an obstacle
    plan = runner.plan_to('transport', q)
    if not plan.success:
        return PrimitiveOutcome(False, 0.0, plan.reason)
    out2 = runner.execute(plan.path, _links(runner), 'transport')
    runner.memory.update(target=target, height=height)
    return PrimitiveOutcome(out2.success, out.cost_path + out2.cost_path, out2.reason)


def pp_place(runner, angle):
    """Place: descend while turning by `angle`, open the gripper."""
    t, h, R = runner.memory['target'], runner.memory['height'], runner.memory['R']
    R2 = rotz(angle) @ R
    path, why = runner.cartesian(np.linspace(t + [0, 0, h], t + [0, 0, 0.005], 4),
                                 [R, R2, R2, R2], runner.sim.joint_positions(LIMB))
    if path is None:
        return PrimitiveOutcome(False, 0.0, why)
    out = runner.execute(path, _links(runner), 'place')
    if not out.success:
        return out
    runner.sim.command_gripper(LIMB, 100.0)
    runner.sim.run(0.3)
    runner.memory.update(R=R2)
    return out


def pp_withdraw(runner, height):
    """Withdraw: straight up by `height`."""
    p = runner.sim.endpoint_state(LIMB)[0]
    R = runner.memory['R']
    path, why = runner.cartesian([p + [0, 0, height]], [R], runner.sim.joint_positions(LIMB), _allowed(runner))
    if path is None:
        return PrimitiveOutcome(False, 0.0, why)
    return runner.execute(path, _links(runner), 'withdraw')


def pick_place_success(runner):
    pos, quat = runner.sim.object_pose(runner.task.object)
    target = np.asarray(runner.task.extra['target'], float)
    err = float(np.linalg.norm(pos[:2] - target))
    upright = abs(quat[0]) < 0.1 and abs(quat[1]) < 0.1
    tol = float(runner.task.success['place_tolerance'])
    return (err <= tol and upright), f'object {err:.3f} m from the target (upright: {upright})'


PRIMITIVES = {'reach_grasp': reach_grasp, 'pull_open': pull_open, 'insert_push': insert_push,
              'reach': pp_reach, 'grasp': pp_grasp, 'transport': pp_transport, 'place': pp_place,
              'withdraw': pp_withdraw}
SUCCESS = {'microwave': microwave_success, 'pick_place': pick_place_success}
