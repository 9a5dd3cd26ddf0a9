"""Episodes of a sequential task in the simulator (thesis 4.3.2: one episode plans and executes every
primitive with its subgoal; eqs. 4.6-4.9 give its costs).

EpisodeRunner knows no task: it executes the primitives the task model's implementation names
(task_model.TaskImplementation.primitives) and checks its success, and gives them the tools they share:
joint-path execution with contact monitoring, IK, Cartesian paths checked for collisions, PRM* queries on
per-state roadmaps (primitive_planning, Sec. 4.3.4).

Costs (eqs. 4.6-4.8): each primitive's cost is w_T (1 - success) + w_c * sum_t ||y_{t+1} - y_t|| over its
executed joint path y, i.e. the path length (eq. 4.8 squares the steps; for steps of the fixed size delta of
eq. 4.3 the two differ by the factor delta, and the length does not depend on the discretisation); a failed
primitive gets w_T and every later primitive counts as failed too (the episode stops there), so the
sequential cost J(Gamma_i) of eq. 4.9 penalises subgoals that make later primitives fail. A contact of an arm
link, or of the gripper with anything but the links a primitive plans to touch, above CONTACT_FORCE is a
collision and fails the primitive.
"""
import dataclasses
import itertools
import zlib

import numpy as np
from scipy.interpolate import PchipInterpolator

from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.robot.joint_interface import TrajectoryRejected
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.sequential.primitive_planning import (LIMIT_MARGIN, PrimitivePlanner, SceneCollisionChecker,
                                                              cartesian_path, interpolate_path, path_length,
                                                              time_parametrize)
from manip_learning_ros.sequential.task_model import (PoseEstimator, PrimitiveOutcome, check_state, load_task,
                                                      scene_overrides)

HOME = np.array([0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0])
LIMB = 'left'
CONTACT_FORCE = 1.0  # N: contacts below this are grazes, not collisions
START_TOLERANCE = 1e-3  # rad: a path starting farther from the measured configuration is joined to it
DELTA = 0.05  # rad, eq. 4.3 step bound
IK_RESTARTS, IK_SOLUTIONS = 30, 4  # EpisodeRunner.ik's random starts and the solutions it chooses from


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

    set_state(state) loads the scene with the object at the state (in a BaxterSimulation of its own unless a
    robot was given) and builds the collision checker and one PRM* roadmap per primitive (kept for all
    episodes of that state); run(subgoals) executes one episode from the home posture and returns an
    EpisodeResult.
    """

    def __init__(self, task, delta=DELTA, plan_time=None, speed=0.6, transit_speed=0.9, robot=None,
                 perception=None, seed=0):
        self.task = load_task(task)
        # perception: the error of the perceived object pose and joints: 'task' for the task model's
        # `perception` (about 1 cm and 2 degrees), a dict of task_model.PoseEstimator keywords, or None for
        # the simulator's truth (the default: learning and the shipped policy use it)
        noise = self.task.perception if perception == 'task' else dict(perception or {})
        self.estimator = PoseEstimator(self.task.object, **noise, seed=seed)
        self.arm = BaxterArm(LIMB)
        # robot: any object with the interface of BaxterSimulation, e.g. ros_robot.RosRobot for the robot on the
        # ROS graph; None (the default, for learning episodes): an in-process BaxterSimulation, built by set_state
        self.sim = robot
        self.own_sim = robot is None
        # plan_time: a wall-time bound of the PRM* queries (None: only their sample budget, so that an episode
        # does not depend on the machine's load)
        self.delta, self.plan_time = float(delta), plan_time
        self.speed, self.transit_speed = float(speed), float(transit_speed)
        self.state = None
        self.checker = None
        self.planners = {}
        self.planner_seed = int(seed)
        self.log = []

    def close(self):
        """Disconnect the collision checker and the simulator."""
        if self.checker is not None:
            self.checker.close()
        if self.sim is not None:
            self.sim.close()

    def set_state(self, state, seed=None):
        """Load the scene with the object at `state`; the collision checker is built once and re-posed.
        seed: the state's PRM* roadmaps start anew and the perception error is drawn afresh, both seeded from
        it (the same state and seed give the same episodes in any process, whatever it ran before; another
        seed, another draw of the error and of the roadmaps)."""
        state = check_state(state)
        if seed is not None:
            self.planner_seed, self.planners = int(seed), {}
            self.estimator.rng = np.random.default_rng(int(seed))
        if self.state is not None and np.array_equal(state, self.state):
            return
        overrides = scene_overrides(self.task, state)
        if self.own_sim:
            # the simulator is built anew for each state: pybullet's results depend on how its world came about
            # (a state learned after another one differed from the same state learned first)
            if self.sim is not None:
                self.sim.close()
            self.sim = BaxterSimulation(self.task.scene, scene_overrides=overrides, limbs=(LIMB,))
        else:
            self.sim.load_scene(self.task.scene, overrides)
        if self.checker is None:
            self.checker = SceneCollisionChecker(self.task.scene, overrides)
        self.checker.set_object_pose(self.task.object, state[:3], state[3])
        self.planners = {}
        self.state = state

    def reachable(self, state, n=9):
        """Whether the task can start at `state`: its first primitive's entry (the microwave's pre-grasp: IK and
        a collision-free approach to the handle) exists, on the true pose, for some subgoal of an n-point grid
        over the bounds of the subgoals it depends on. The held-out evaluation draws its poses from this
        reachable part of the training range and reports the rest separately."""
        self.set_state(state)
        self.sim.reset()
        ctx = self.sim.task_context()
        self.checker.update_from_context(ctx)
        scene = self.task.impl.plan_scene(self, ctx)
        deps = self.task.planning(0).depends
        grids = [np.linspace(*self.task.bounds[j], int(n)) for j in deps]
        return any(scene.entry(0, dict(zip(deps, map(float, g))))[0] is not None for g in itertools.product(*grids))

    def feasible(self, state, n=9):
        """Whether the planner can find a subgoal sequence at `state` (on the true pose): some subgoal vector of
        an n-point grid over each subgoal's bounds has every primitive's entry and constrained motion
        (PlanScene.entry, PlanScene.motion: the IK and collision-checked Cartesian motions the spatiotemporal
        roadmap evaluates), each motion starting where the previous primitive's ended; the free-space transits
        (PRM* queries) are not checked. Depth-first over the primitives, the scene caching what the subgoal
        combinations share. A pose that is reachable but not feasible has a first primitive the arm can start
        and no sequence the planner could complete."""
        self.set_state(state)
        self.sim.reset()
        ctx = self.sim.task_context()
        self.checker.update_from_context(ctx)
        scene = self.task.impl.plan_scene(self, ctx)
        plans = [self.task.planning(i) for i in range(len(self.task.primitives))]
        grids = [np.linspace(*b, int(n)) for b in self.task.bounds]

        def search(i, chosen, q):
            if i == len(plans):
                return True
            for g in grids[i]:
                values = {**chosen, i: float(g)}
                sub = {j: values[j] for j in plans[i].depends}
                q_start = q if plans[i].transit is None else scene.entry(i, sub)[0]
                if q_start is None:
                    continue
                steps, q_end, _ = scene.motion(i, sub, q_start)
                if steps is not None and search(i + 1, values, q_end):
                    return True
            return False
        return search(0, {}, self.sim.joint_positions(LIMB))

    def planner(self, key):
        """The PRM* planner of roadmap `key` (one per primitive motion), created on first use, seeded from the
        state's seed and the key."""
        if key not in self.planners:
            self.planners[key] = PrimitivePlanner(self.checker, self.arm.lower, self.arm.upper, self.delta,
                                                  seed=[self.planner_seed, zlib.crc32(key.encode())])
        return self.planners[key]

    def perceive(self):
        """The task context as perceived (with the estimator's error, for a camera at the gripper: the hand
        camera); the collision checker follows it."""
        ctx = self.estimator(self.sim.task_context(), self.arm.fk_position(self.sim.joint_positions(LIMB)))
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
        """Contacts above CONTACT_FORCE since sim time `since` other than the gripper on the planned links."""
        out = []
        for ev in self.sim.contact_events(since=since, min_force=CONTACT_FORCE):
            gripper = ev.robot_link.startswith(('l_gripper', 'left_gripper', 'left_hand'))
            if gripper and ev.object_name == self.task.object and ev.object_link in planned_links:
                continue
            out.append((ev.robot_link, ev.object_name, ev.object_link, round(ev.normal_force, 1)))
        return out

    def wait(self, seconds, planned_links=(), what=''):
        """Run the simulator for `seconds`; fails on any unplanned contact meanwhile."""
        t0 = self.sim.sim_time
        self.sim.run(seconds)
        bad = self.unplanned_contacts(t0, planned_links)
        return PrimitiveOutcome(not bad, 0.0, f'{what}: collision {bad[0]}' if bad else '')

    def ik(self, p, R, q0):
        """IK configuration (7,) in rad for gripper position p (3,) m and rotation R (3, 3), or None: from the
        seed q0, else from the home posture, else the solution nearest to q0 (max joint distance) of the first
        IK_SOLUTIONS found from IK_RESTARTS random starts. Home comes before random starts: from the
        configuration a primitive left (the gripper horizontal at the door after the pull) the damped least
        squares stalled at joint limits for wedge poses the arm reaches from home ('no IK above the wedge' in 2-3
        of 30 alone episodes per policy, none with home); with 3 random starts the pre-grasp of 35 of 80 handle
        poses had no IK, 18 with 30; the first random solution lies on branches the following Cartesian
        motions could not follow (alone successes fell from 19 to 14 of 30 poses), the nearest did not."""
        for seed in (q0, HOME):
            res = self.arm.ik(p, R, q0=seed, max_iter=100, limit_margin=LIMIT_MARGIN, fallback=False)
            if res.success:
                return res.q
        rng, found = np.random.default_rng(0), []
        for _ in range(IK_RESTARTS):
            res = self.arm.ik(p, R, q0=self.arm.random_configuration(rng), max_iter=100, limit_margin=LIMIT_MARGIN,
                              fallback=False)
            if res.success:
                found.append(res.q)
                if len(found) == IK_SOLUTIONS:
                    break
        return min(found, key=lambda q: np.max(np.abs(q - q0))) if found else None

    def cartesian(self, positions, rotations, q0, allowed=(), joint=None):
        """IK path through waypoints (steps <= delta), collision checked with the given allowed pairs;
        joint=(name, fractions, positions): the task object's joint moves along the path (its position
        interpolated at each configuration's fraction of the path), e.g. a door being pulled."""
        path, why = cartesian_path(self.arm, positions, rotations, q0, self.delta)
        if path is None:
            return None, why
        self.checker.allow(allowed)
        n = len(path)
        for k, q in enumerate(path):
            if joint is not None:
                self.checker.set_object_joint(self.task.object, joint[0], np.interp(k / max(n - 1, 1), *joint[1:]))
            hits = self.checker.colliding_pairs(q)
            if hits:
                return None, f'Cartesian path in collision: {hits[0]}'
        return path, ''

    def plan_to(self, key, q_goal, allowed=()):
        """Plan from the measured configuration to q_goal (7,) rad on roadmap `key`; see plan_between."""
        return self.plan_between(key, self.sim.joint_positions(LIMB), q_goal, allowed)

    def plan_between(self, key, q_start, q_goal, allowed=(), time_limit=None):
        """Query of the planner `key` (straight segment, warm start, PRM*; see PrimitivePlanner.plan) from
        q_start kept inside the joint limits."""
        self.checker.allow(allowed)
        q = np.clip(q_start, self.arm.lower + LIMIT_MARGIN, self.arm.upper - LIMIT_MARGIN)
        return self.planner(key).plan(q, q_goal, self.plan_time if time_limit is None else time_limit)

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
        self.estimator.redraw()  # every episode perceives the scene anew
        self.memory = {}
        w_T, w_c = self.task.costs['w_T'], self.task.costs['w_c']
        costs, lengths = np.full(n, w_T), np.zeros(n)
        for i, prim in enumerate(self.task.primitives):
            out = self.task.impl.primitives[prim.name](self, g[i])
            if not out.success:
                return EpisodeResult(g, costs, False, i, f'{prim.name}: {out.reason}', lengths)
            costs[i], lengths[i] = w_c * out.cost_path, out.cost_path
        ok, why = self.task.impl.success(self)
        if not ok:
            costs[-1] = w_T
            return EpisodeResult(g, costs, False, n - 1, why, lengths)
        return EpisodeResult(g, costs, True, -1, '', lengths)



def settle(runner, timeout=0.5, period=0.05, tolerance=1e-3):
    """Wait (sim time, at most `timeout`) until the arm has stopped: a trajectory counts as finished within
    its goal tolerance, and the fingers must not close while the arm still creeps towards its target."""
    q = runner.sim.joint_positions(LIMB)
    for _ in range(int(round(timeout / period))):
        runner.sim.run(period)
        q_next = runner.sim.joint_positions(LIMB)
        if np.max(np.abs(q_next - q)) < tolerance:
            return
        q = q_next


def planned_primitive(name):
    """An episode primitive executed from its task's planning model (task_model.PlanScene): the transit of the
    primitive's planner to PlanScene.entry (if it has one), then the steps of PlanScene.motion, so that the
    episodes of Algorithm 3 run the motions the planner of Algorithm 4 plans. The PlanScene is made from the
    perception at the episode's first primitive; the subgoals of earlier primitives come from runner.memory."""
    def run(runner, g):
        task = runner.task
        i = task.primitive_index(name)
        if i == 0:
            runner.memory.update(scene=task.impl.plan_scene(runner, runner.perceive()), subgoals={})
        scene, chosen = runner.memory['scene'], runner.memory['subgoals']
        chosen[i] = float(g)
        plan = task.planning(i)
        values = {j: chosen[j] for j in plan.depends}
        length = 0.0
        if plan.transit is not None:
            q_entry, why = scene.entry(i, values)
            if q_entry is None:
                return PrimitiveOutcome(False, 0.0, why)
            touching = scene.setup_transit(i, values)
            res = runner.plan_between(plan.transit, runner.sim.joint_positions(LIMB), q_entry,
                                      allowed=runner.checker.allowed)
            if not res.success:
                return PrimitiveOutcome(False, 0.0, f'transit: {res.reason}')
            out = runner.execute(res.path, touching, f'{name} transit', transit=len(res.path) - 1)
            if not out.success:
                return out
            length += out.cost_path
        steps, _, why = scene.motion(i, values, runner.sim.joint_positions(LIMB))
        if steps is None:
            return PrimitiveOutcome(False, 0.0, why)
        for step in steps:
            out = step[1](runner) if step[0] == 'call' else \
                runner.execute(step[1], step[2], name, goal_tolerance=step[3])
            if not out.success:
                return out
            length += out.cost_path
        return PrimitiveOutcome(True, length)
    run.__doc__ = f'{name}: executed from the planning model (planned_primitive)'
    return run
