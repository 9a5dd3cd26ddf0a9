"""The microwave task of thesis 4.4 ("open the microwave"): its geometry, primitives and planning model.

All poses derive from the perceived microwave pose (task context):
- reach_grasp(g1): PRM* from the current configuration to a pre-grasp 10 cm in front of the handle, then a
  straight Cartesian approach to the handle bar at height offset g1 (m, relative to the bar centre; the bar
  is 24 cm long, its stand-offs at +-0.113 m) with the gripper horizontal and normal to the door; the
  gripper closes and must hold the handle (point constraint of the simulator).
- pull_open(g2): Cartesian arc of the grasp point about the hinge up to the door angle theta = g2 + yaw
  (MicrowaveGeometry.door_angle), orientation turning with the door (the bar turning in the fingers by up to
  BAR_TURN), waypoints every PULL_STEP (shared by the
  arcs to different g2); release and retract 8 cm along the door normal. The pull angle g2 is measured in
  the robot's frame: the opened door's plane ends at yaw -g2 in the base frame (see "Subgoal frames").
- insert_push(g3): PRM* to a point above the wedge between the partially opened door and the frame, lower
  the gripper into the wedge (radius 0.24 m from the hinge, on the bisector of the measured opening), the
  gripper pointing down and tilted by the pitch g3 (rad, about the radial axis; > 0 leans the fingers
  towards the door), then sweep the arc to 1.75 rad so that the gripper pushes the door fully open.
Success: door angle >= success.door_open at the end, with no unplanned collision, no planning or IK failure,
no lost grasp and no rejected or aborted trajectory (episodes.EpisodeRunner). The subgoals matter
physically: the grasp height decides whether the open fingers clear the handle stand-offs and whether the
horizontal grasp and the pull arc are reachable at the microwave's height; the pull angle decides whether
the gripper fits into the wedge (its chord at 0.24 m is 0.48 sin(theta/2)) and whether the arc stays reachable;
the pitch decides whether the descent and the push sweep are reachable and collision free.

Subgoal frames (a reading of 4.4: the thesis names g2 "the angle between the desired opened door and the
microwave frame"; here it is the opened door's angle in the robot's frame, door angle = g2 + yaw). In the
microwave's frame the best subgoals are nearly the same at every pose: sweeps of one subgoal over its
bounds (others fixed) at poses across and beyond the thesis' range (yaw -1 to 0.25, z -0.1 to 0.25, x 0.7
to 0.9) found door angles near 0.7 rad succeeding at every pose where any did (0.2 rad steps), grasp
heights in overlapping windows (-0.08 to 0.04 m in all) and only pitch 0 (of -0.8 to 0.8 in 0.2 steps);
over the 625 learned states of that parametrisation a constant subgoal succeeded as often as the learned
policy (README, chapter 4). The door angle the gripper fits and pushes from is a property of the
microwave, the direction the robot must pull in is not: in the robot's frame the best g2 moves one for one
with the microwave's yaw, a constant g2 opens the door to a useful angle only in a band of yaws 0.2-0.4 rad
wide, and the subgoal has to be chosen per state, as in the thesis.

Features phi(s) (4.4.1): location and orientation of the handle (grasp link) relative to the torso:
[x, y, z, cos(yaw), sin(yaw), 1] (TaskImplementation.features).

On the spatiotemporal roadmap (4.3.4, MicrowavePlanScene): p1 is a transit of the `reach` planner to the
pre-grasp of g1 and the approach; p2 has no transit, its pull arc starts at the grasp of g1 (the arcs of one
grasp share one PullArc); p3 is a transit of the `insert` planner with the door at the angle of g2 to above
the wedge of (g2, g3), then the descent and the push. In the closed loop p3 is planned again from the perceived door when
the pull left the door more than DOOR_TOLERANCE from the planned door angle; a grasp that closed on nothing and
a pull that left the door more than PULL_SHORTFALL short are backed out of to the pre-grasp and re-planned
without that motion (MicrowavePlanScene.recover).
"""
import numpy as np

from manip_learning_ros.sequential.episodes import HOME, LIMB, settle
from manip_learning_ros.sequential.primitive_planning import path_length
from manip_learning_ros.sequential.task_model import (PlanScene, PrimitiveOutcome, PrimitivePlanning,
                                                      TaskImplementation, axis_angle, rotz)

PULL_STEP = 0.1  # rad: door-angle spacing of the pull arc's waypoints
DOOR_TOLERANCE = 0.05   # rad: a door this far from the planned door angle gets p3 re-planned
DOOR_RANGE = (0.1, 1.6)  # rad: door angles a pull may aim at (the door's limit is 1.9)
# rad: the handle bar may turn in the closed fingers by up to this while pulling (the gripper turns with half
# the door angle up to twice this, then with the door): a finger tip meets a bar stand-off beyond it; with
# half the door angle throughout, pulls of the held-out runs stalled where the bar had turned 0.40-0.53 rad,
# the arm's joints at their effort limits and a finger tip pressing 246 N on the stand-off (door 0.95 rad
# after pulling to 1.10)
BAR_TURN = 0.3
PULL_SHORTFALL = 0.15  # rad: a pull whose door stays this far short of its target failed
# 0.1 s waits a closing gripper gets after the first 0.35 s (while it still moves). Added when over ROS at a
# load of 9-12 it was still at 56-87 % after 0.35 s of sim time ('grasp failed' in make demo's stage 6); that
# was the command reaching baxter_sim late, which ros_robot.command_gripper now waits out for every task (it
# returns once the robot acts on the command); these waits remain for a gripper still moving after 0.35 s
GRASP_WAITS = 10


class MicrowaveGeometry:
    """Handle, hinge and wedge poses of the microwave model (models/microwave.urdf) at a perceived pose."""
    HINGE = np.array([-0.16, 0.23, 0.0])
    HANDLE = np.array([-0.066, -0.31, 0.14])  # in the door frame (= hinge frame at angle 0)
    WEDGE_RADIUS = 0.24

    def __init__(self, position, yaw):
        self.p, self.yaw = np.asarray(position, float), float(yaw)
        self.R = rotz(self.yaw)
        self.hinge = self.p + self.R @ self.HINGE

    def door_angle(self, g2):
        """Door angle (rad, microwave frame) of the pull angle g2 (rad, robot frame): g2 + yaw."""
        return float(g2) + self.yaw

    def door_rot(self, angle):
        """Rotation (3, 3) of the door frame at door angle `angle` (rad)."""
        return self.R @ rotz(-angle)

    def handle(self, angle, z_offset=0.0):
        """Handle bar centre (3,) in m at door angle `angle` (rad), z_offset (m) along the bar."""
        return self.hinge + self.door_rot(angle) @ (self.HANDLE + [0, 0, z_offset])

    def grasp_rotation(self, angle):
        """Gripper frame: z along the door normal (into the door), y horizontal along the door, x down."""
        D = self.door_rot(angle)
        z, y = D[:, 0], D[:, 1]
        return np.column_stack([np.cross(y, z), y, z])

    def wedge_point(self, phi, height=0.14):
        """Point (3,) in m in the wedge between door and frame on the bisector phi (rad), at `height` (m)."""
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
        """Gripper position (3,) in m and rotation (3, 3) on the pull arc at door angle `angle` (rad)."""
        turn = max(0.5 * angle, angle - BAR_TURN)  # the bar turns in the fingers by up to BAR_TURN
        R = self.geo.grasp_rotation(turn) * [self.flip, self.flip, 1.0]
        return self.geo.handle(angle, self.g1) + 0.012 * R[:, 2], R

    def _segment(self, q0, a0, a1):
        """Joint path (steps <= delta) from q0 at door angle a0 to the waypoint at a1, or (None, why)."""
        p, R = self.waypoint(a1)
        return self.runner.cartesian([p], [R], q0, {(self.runner.task.object, 'handle', 'gripper')},
                                     joint=('door_hinge', [0.0, 1.0], [a0, a1]))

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
                                 descent[-1], allowed, joint=('door_hinge', [0.0, 1.0], [theta, 1.75 + 0.17]))
    runner.checker.set_object_joint(runner.task.object, 'door_hinge', theta)
    if push is None:
        return None, f'push: {why}'
    return {'q_above': q_above, 'descent': descent, 'push': push}, ''


def close_on_handle(runner):
    """Close the gripper on the handle once the arm has settled, waiting (up to GRASP_WAITS x 0.1 s) while it
    still closes; PrimitiveOutcome (fails if the handle is not held)."""
    settle(runner)
    runner.sim.command_gripper(LIMB, 0.0)
    hold = runner.wait(0.35, ('handle',), 'grasp')
    if not hold.success:
        return hold
    st = runner.sim.gripper_state(LIMB)
    for _ in range(GRASP_WAITS):  # still closing
        if st['attached'] or st['position'] < 2.0:
            break
        before = st['position']
        hold = runner.wait(0.1, ('handle',), 'grasp')
        st = runner.sim.gripper_state(LIMB)
        if not hold.success or abs(st['position'] - before) < 0.5:  # stopped (blocked) or a collision
            break
    if not hold.success:
        return hold
    if not (st['attached'] and st['object'] == runner.task.object):
        return PrimitiveOutcome(False, 0.0, f'grasp failed (gripper {st["position"]:.0f} %, object {st["object"]})')
    return PrimitiveOutcome(True, 0.0)


def check_pulled(runner, g2):
    """After the pull to g2 (rad): the grasp held and the door opened to g2 - PULL_SHORTFALL or more, then release."""
    st = runner.sim.gripper_state(LIMB)
    if not st['attached']:
        return PrimitiveOutcome(False, 0.0, 'grasp lost while pulling')
    angle = runner.sim.door_angle(runner.task.object)
    if angle < g2 - PULL_SHORTFALL:
        return PrimitiveOutcome(False, 0.0, f'door at {angle:.2f} rad after pulling to {g2:.2f}')
    runner.sim.command_gripper(LIMB, 100.0)
    return runner.wait(0.25, ('handle', 'door'), 'release')


def reach_grasp(runner, g1):
    """p1: PRM* to the pre-grasp, approach the handle at height offset g1, close the gripper. With perception
    error (runner.estimator.noisy) the arm stops at the pre-grasp and looks again, as the closed loop does at
    its entry (spatiotemporal_roadmap._reach_entry): the hand camera 10 cm from the handle sees it with a
    seventh of the error (task_model.PoseEstimator), and the approach is planned again from that estimate
    (from the first look at home alone, 1 cm of error, the fingers closed on nothing in 16-17 of 24
    held-out episodes of each policy, at 8 poses); with the truth there is nothing new to see and it approaches without stopping."""
    geo, _ = _microwave(runner)
    grasp, why = plan_grasp(runner, geo, g1)
    if grasp is None:
        return PrimitiveOutcome(False, 0.0, why)
    plan = runner.plan_to('reach', grasp['q_pre'])
    if not plan.success:
        return PrimitiveOutcome(False, 0.0, f'reach: {plan.reason}')
    length = 0.0
    if runner.estimator.noisy:
        out = runner.execute(plan.path, (), 'reach', transit=len(plan.path) - 1)
        if not out.success:
            return out
        settle(runner)
        length = out.cost_path
        geo, _ = _microwave(runner)
        grasp, why = plan_grasp(runner, geo, g1, seed=runner.sim.joint_positions(LIMB))
        if grasp is None:
            return PrimitiveOutcome(False, 0.0, f'at the pre-grasp: {why}')
        out = runner.execute(grasp['approach'], ('handle',), 'reach approach')
    else:
        out = runner.execute(np.vstack([plan.path, grasp['approach'][1:]]), ('handle',), 'reach',
                             transit=len(plan.path) - 1)
    if not out.success:
        return out
    out.cost_path += length
    hold = close_on_handle(runner)
    if not hold.success:
        return hold
    runner.memory.update(g1=g1, geo=geo, flip=grasp['flip'])
    return PrimitiveOutcome(True, out.cost_path)


def pull_target(geo, g2):
    """(door angle of the pull angle g2 at the perceived pose, '') or (None, why) outside DOOR_RANGE."""
    theta = geo.door_angle(g2)
    if not DOOR_RANGE[0] <= theta <= DOOR_RANGE[1]:
        return None, f'pull angle {g2:.2f} is a door angle of {theta:.2f} rad at this yaw (outside {DOOR_RANGE})'
    return theta, ''


def pull_open(runner, g2):
    """p2: pull the handle along the door arc to the door angle of g2 (pull_target), release, retract."""
    geo, g1, flip = runner.memory['geo'], runner.memory['g1'], runner.memory['flip']
    theta, why = pull_target(geo, g2)
    if theta is None:
        return PrimitiveOutcome(False, 0.0, f'pull: {why}')
    pull, why = plan_pull(runner, geo, g1, flip, theta, runner.sim.joint_positions(LIMB))
    if pull is None:
        return PrimitiveOutcome(False, 0.0, why)
    out = runner.execute(pull['path'], ('handle',), 'pull', goal_tolerance=0.25)  # the door loads the arm
    if not out.success:
        return out
    rel = check_pulled(runner, theta)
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


def success(runner):
    """Success of the microwave task: door angle >= success.door_open; (ok, reason)."""
    angle = runner.sim.door_angle(runner.task.object)
    need = float(runner.task.success['door_open'])
    return (angle >= need), f'door at {angle:.2f} rad (open: >= {need})'


class MicrowavePlanScene(PlanScene):
    """The microwave at one perception update for the spatiotemporal roadmap. The pre-grasp IK is seeded with
    the previous update's solution for the nearest g1, the IK above the wedge with the previous solution of
    the nearest (g2, g3) in units of sigma (warm starts after a move), else with a grasp configuration."""

    def __init__(self, runner, context, previous=None):
        self.runner, self.task = runner, runner.task
        self.G, self.P, self.I = (self.task.primitive_index(n) for n in ('reach_grasp', 'pull_open', 'insert_push'))
        e = context['objects'][self.task.object]
        self.geo = MicrowaveGeometry(e['position'], e['yaw'])
        self.grasps, self.inserts, self.arcs = {}, {}, {}
        self.prev_grasps = {} if previous is None else {g: v for g, v in previous.grasps.items() if v is not None}
        self.prev_inserts = [] if previous is None else [(k, v['q_above']) for k, v in previous.inserts.items()
                                                         if v is not None]

    def setup_transit(self, i, g):
        self.runner.checker.allow(())
        door = self.geo.door_angle(g[self.P]) if i == self.I else 0.0
        self.runner.checker.set_object_joint(self.task.object, 'door_hinge', door)
        return ()

    def grasp(self, g1):
        """Planned grasp (pre-grasp and grasp configurations) for subgoal g1 (m), cached per g1."""
        if g1 not in self.grasps:
            seed = None
            if self.prev_grasps:
                seed = self.prev_grasps[min(self.prev_grasps, key=lambda h: abs(h - g1))]['q_pre']
            self.grasps[g1], _ = plan_grasp(self.runner, self.geo, g1, seed)
        return self.grasps[g1]

    def insert(self, g2, g3):
        """Planned insertion into the wedge for pull angle g2 (rad) and pitch g3 (rad), cached; None if the door
        angle of g2 is outside DOOR_RANGE."""
        if (g2, g3) not in self.inserts:
            theta, _ = pull_target(self.geo, g2)
            self.inserts[(g2, g3)] = None if theta is None else \
                plan_insert(self.runner, self.geo, theta, g3, self._above_seed(g2, g3))[0]
        return self.inserts[(g2, g3)]

    def _above_seed(self, g2, g3):
        if not self.prev_inserts:
            for grasp in self.grasps.values():
                if grasp is not None:
                    return grasp['approach'][-1]
            return self.runner.sim.joint_positions(LIMB)
        s = self.task.sigma[[self.P, self.I]]
        d = [((k[0] - g2) / s[0]) ** 2 + ((k[1] - g3) / s[1]) ** 2 for k, _ in self.prev_inserts]
        return self.prev_inserts[int(np.argmin(d))][1]

    def arc(self, g1):
        """The pull arc of the grasp at g1 (shared by its pulls to every g2)."""
        if g1 not in self.arcs:
            grasp = self.grasps[g1]
            self.arcs[g1] = PullArc(self.runner, self.geo, g1, grasp['flip'], grasp['approach'][-1])
        return self.arcs[g1]

    def entry(self, i, g):
        if i == self.G:
            grasp = self.grasp(g[self.G])
            return (None, 'no pre-grasp') if grasp is None else (grasp['q_pre'], '')
        ins = self.insert(g[self.P], g[self.I])
        return (None, 'no insertion') if ins is None else (ins['q_above'], '')

    def motion(self, i, g, q_start):
        r = self.runner
        if i == self.G:
            approach = self.grasps[g[self.G]]['approach']
            return [('move', approach, ('handle',), 0.03), ('call', close_on_handle)], approach[-1], ''
        if i == self.P:
            g1, (theta, why) = g[self.G], pull_target(self.geo, g[self.P])
            if theta is None:
                return None, None, why
            pull, why = plan_pull(r, self.geo, g1, self.grasps[g1]['flip'], theta, None, self.arc(g1))
            if pull is None:
                return None, None, why
            ret, why = plan_retract(r, pull['end'], pull['R'], pull['path'][-1], theta)
            if ret is None:
                return None, None, why
            return [('move', pull['path'], ('handle',), 0.25),
                    ('call', lambda runner: check_pulled(runner, theta)),
                    ('move', ret, ('handle',), 0.03)], ret[-1], ''
        ins = self.insert(g[self.P], g[self.I])
        return [('move', ins['descent'], (), 0.03), ('move', ins['push'], ('door', 'handle'), 0.25)], \
            ins['push'][-1], ''

    def replan(self, i, g):
        if i != self.I:
            return None
        door = self.runner.perceive()['objects'][self.task.object]['joints']['door_hinge']
        if abs(door - self.geo.door_angle(g[self.P])) <= DOOR_TOLERANCE:
            return None
        # p3 was planned for the door at the angle of the sampled pull angle g2; it stopped elsewhere: plan p3 (transit,
        # descent, push) again from the perceived door, seeded with the planned IK solution above the wedge
        planned = self.inserts.get((g[self.P], g[self.I]))
        seed = None if planned is None else planned['q_above']
        return lambda runner: insert_push(runner, g[self.I], seed)

    def recover(self, i, g, outcome):
        """A grasp whose gripper closed on nothing (gripper_state 'missed'): open it and back the approach out
        to the pre-grasp. A pull that left the door more than PULL_SHORTFALL short of the planned angle
        while the grasp still holds: pull the door back closed along the executed part of the arc, open the
        gripper and back out the same way. Other failures (a collision, a lost grasp, the insertion) stand."""
        r, g1 = self.runner, g.get(self.G)
        grasp = self.grasps.get(g1)
        if grasp is None or i not in (self.G, self.P):
            return None
        st = r.sim.gripper_state(LIMB)
        if i == self.G:
            return (lambda runner: back_out(runner, [], grasp['approach'])) if st['missed'] else None
        theta, _ = pull_target(self.geo, g[self.P])
        pull, _ = plan_pull(r, self.geo, g1, grasp['flip'], theta, None, self.arc(g1))
        short = r.sim.door_angle(self.task.object) < theta - PULL_SHORTFALL
        if not (st['attached'] and short) or pull is None:
            return None
        return lambda runner: back_out(runner, pull['path'], grasp['approach'])


def back_out(runner, pull, approach):
    """Back off from the handle: along the joint path `pull` (the door held; may be empty) from its waypoint
    nearest to the measured configuration back to its start, open the gripper, then along the approach path
    back to the pre-grasp; PrimitiveOutcome."""
    def reverse(path, links):
        path = np.asarray(path)
        k = int(np.argmin(np.linalg.norm(path - runner.sim.joint_positions(LIMB), axis=1)))
        return runner.execute(path[k::-1], links, 'back off', goal_tolerance=0.1)
    out = reverse(pull, ('handle', 'door')) if len(pull) else PrimitiveOutcome(True, 0.0)
    if out.success:
        runner.sim.command_gripper(LIMB, 100.0)
        out = runner.wait(0.25, ('handle', 'door'), 'release')
    return reverse(approach, ('handle',)) if out.success else out


class MicrowaveTask(TaskImplementation):
    """TaskImplementation of the microwave (module docstring)."""
    primitives = {'reach_grasp': reach_grasp, 'pull_open': pull_open, 'insert_push': insert_push}
    planning = {'reach_grasp': PrimitivePlanning('reach', ('reach_grasp',)),
                'pull_open': PrimitivePlanning(None, ('reach_grasp', 'pull_open')),
                'insert_push': PrimitivePlanning('insert', ('pull_open', 'insert_push'))}

    def success(self, runner):
        return success(runner)

    def plan_scene(self, runner, context, previous=None):
        return MicrowavePlanScene(runner, context, previous)
