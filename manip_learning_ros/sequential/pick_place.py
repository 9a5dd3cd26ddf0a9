"""The pick-and-place task of thesis 4.3.3 (reach, grasp, transport, place, withdraw): a bottle on the table is
picked up at its neck and placed upright at the target area of the task model (`target`, x and y in the
base frame). Its neck is flat (models/flat_bottle.urdf: 80 x 26 mm, the gripper opens 58 mm), so the fingers
must close across it: the grasp angle has to follow the bottle's yaw (within about 0.5 rad). Its primitives are defined once, as a planning model (PickPlaceScene), and the episodes execute
them from it (episodes.planned_primitive), so Algorithm 3 learns what Algorithm 4 plans:

- reach(h): transit (`reach` planner) to h above the bottle's grasp point (its neck, 0.18 m above its base),
  gripper pointing down;
- grasp(a): turn the gripper to a (rad, base frame) about the vertical while descending to the neck (in the
  descent's first half: TURN), close the gripper (it must hold the bottle), lift back to the reach height;
- transport(h): transit (`transport` planner; the carried bottle is no obstacle) to h above the target;
- place(a): descend to the table while turning by a, open the gripper;
- withdraw(h): straight up by h.
Success: the bottle within success.place_tolerance of the target, upright. Features phi(s): the bottle's
position and yaw (TaskImplementation.features).
"""
import numpy as np

from manip_learning_ros.sequential.episodes import HOME, LIMB, planned_primitive
from manip_learning_ros.sequential.task_model import (PlanScene, PrimitiveOutcome, PrimitivePlanning,
                                                      TaskImplementation, rotz)

NECK = 0.18  # m: grasp point above the bottle's base
PARKED = ([0.0, -2.0, -0.5], 0.0)  # where the collision checker keeps the carried bottle: out of the way
PRIMITIVES = ('reach', 'grasp', 'transport', 'place', 'withdraw')
# fractions of the grasp angle the gripper has turned at the grasp descent's waypoints (from the reach height
# to the neck): it turns in the first half, so that its fingers are aligned before they reach the bottle's neck
TURN = (0.0, 0.5, 1.0, 1.0, 1.0)


def top_grasp(yaw):
    """Gripper pointing down, fingers closing along the horizontal direction at yaw."""
    z = np.array([0.0, 0.0, -1.0])
    y = rotz(yaw) @ np.array([0.0, 1.0, 0.0])
    return np.column_stack([np.cross(y, z), y, z])


def close_on_bottle(runner):
    """Close the gripper and check that it holds the task object (PrimitiveOutcome)."""
    runner.sim.command_gripper(LIMB, 0.0)
    runner.sim.run(0.35)
    st = runner.sim.gripper_state(LIMB)
    if not (st['attached'] and st['object'] == runner.task.object):
        return PrimitiveOutcome(False, 0.0, f'grasp failed (gripper {st["position"]:.0f} %, object {st["object"]})')
    return PrimitiveOutcome(True, 0.0)


def release(runner):
    """Open the gripper and let it settle (PrimitiveOutcome)."""
    runner.sim.command_gripper(LIMB, 100.0)
    runner.sim.run(0.3)
    return PrimitiveOutcome(True, 0.0)


class PickPlaceScene(PlanScene):
    """Pick-and-place at one perception update: the perceived bottle and the task's target."""

    def __init__(self, runner, context, previous=None):
        self.runner, self.task = runner, runner.task
        self.R, self.G, self.T, self.P, self.W = (self.task.primitive_index(n) for n in PRIMITIVES)
        e = context['objects'][self.task.object]
        self.pose = (np.asarray(e['position'], float), float(e['yaw']))
        self.neck = self.pose[0] + [0.0, 0.0, NECK]
        self.target = np.r_[np.asarray(self.task.extra['target'], float), self.neck[2]]
        self.links = tuple(runner.checker.scene.objects[self.task.object].link_names.values())
        self.allowed = {(self.task.object, link, 'gripper') for link in self.links}
        self.entries = {}

    def _bottle(self, where):
        """Pose the bottle in the collision checker: on the table as perceived, carried (parked), or placed."""
        c, obj = self.runner.checker, self.task.object
        if where == 'table':
            c.set_object_pose(obj, *self.pose)
        elif where == 'carried':
            c.set_object_pose(obj, *PARKED)
        else:
            c.set_object_pose(obj, self.target - [0.0, 0.0, NECK], self.pose[1])

    def setup_transit(self, i, g):
        self.runner.checker.allow(())
        self._bottle('carried' if i == self.T else 'table')
        return self.links if i == self.T else ()

    def entry(self, i, g):
        key = (i,) + tuple(sorted(g.items()))
        if key not in self.entries:
            if i == self.R:
                q = self.runner.ik(self.neck + [0.0, 0.0, g[self.R]], top_grasp(0.0), HOME)
                why = 'no IK above the object'
            else:
                q = self.runner.ik(self.target + [0.0, 0.0, g[self.T]], top_grasp(g[self.G]), HOME)
                why = 'no IK above the target'
            self.entries[key] = (q, '' if q is not None else why)
        return self.entries[key]

    def motion(self, i, g, q_start):
        if i in (self.R, self.T):
            return [], q_start, ''   # the transit ends where the primitive ends
        if i == self.G:
            self._bottle('table')
            top = self.neck + [0.0, 0.0, g[self.R]]
            R = top_grasp(g[self.G])
            turns = [top_grasp(f * g[self.G]) for f in TURN]  # turned in the first half, straight down after
            # the open fingers straddle the neck until they close: no contact with the bottle on the way down
            down, why = self.runner.cartesian(np.linspace(top, self.neck, len(TURN)), turns, q_start)
            if down is None:
                return None, None, f'grasp: {why}'
            up, why = self.runner.cartesian([top], [R], down[-1], self.allowed)
            if up is None:
                return None, None, f'lift: {why}'
            return [('move', down, self.links, 0.03), ('call', close_on_bottle), ('move', up, self.links, 0.03)], \
                up[-1], ''
        R = top_grasp(g[self.G])
        R2 = rotz(g[self.P]) @ R
        low = self.target + [0.0, 0.0, 0.005]
        if i == self.P:
            self._bottle('carried')
            down, why = self.runner.cartesian(np.linspace(self.target + [0.0, 0.0, g[self.T]], low, 4), [R, R2, R2, R2],
                                   q_start)
            if down is None:
                return None, None, f'place: {why}'
            return [('move', down, self.links, 0.03), ('call', release)], down[-1], ''
        self._bottle('placed')
        up, why = self.runner.cartesian([low + [0.0, 0.0, g[self.W]]], [R2], q_start, self.allowed)
        if up is None:
            return None, None, f'withdraw: {why}'
        return [('move', up, self.links, 0.03)], up[-1], ''


def pick_place_success(runner):
    """Success of pick-and-place: the object upright within place_tolerance (m) of the target; (ok, reason)."""
    pos, quat = runner.sim.object_pose(runner.task.object)
    target = np.asarray(runner.task.extra['target'], float)
    err = float(np.linalg.norm(np.asarray(pos)[:2] - target))
    upright = abs(quat[0]) < 0.1 and abs(quat[1]) < 0.1
    tol = float(runner.task.success['place_tolerance'])
    return (err <= tol and upright), f'object {err:.3f} m from the target (upright: {upright})'


class PickPlaceTask(TaskImplementation):
    """TaskImplementation of pick-and-place (module docstring)."""
    primitives = {name: planned_primitive(name) for name in PRIMITIVES}
    planning = {'reach': PrimitivePlanning('reach', ('reach',)),
                'grasp': PrimitivePlanning(None, ('reach', 'grasp')),
                'transport': PrimitivePlanning('transport', ('grasp', 'transport')),
                'place': PrimitivePlanning(None, ('grasp', 'transport', 'place')),
                'withdraw': PrimitivePlanning(None, ('grasp', 'transport', 'place', 'withdraw'))}

    def success(self, runner):
        return pick_place_success(runner)

    def plan_scene(self, runner, context, previous=None):
        return PickPlaceScene(runner, context, previous)
