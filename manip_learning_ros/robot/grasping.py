"""The simulated Baxter electric gripper and its grasps (pybullet, ROS-free).

Both finger joints are position motors (URDF effort 20 N); position 0..100 % of the opening (0 = closed,
like the Baxter electric gripper). Gripping = the commanded opening is smaller than the measured one and
both fingers touch the same object. A grip on an object whose scene `attach` mode is `fixed` (graspable
objects) or `point` (the microwave handle: a point-to-point constraint, so the door can turn around the bar)
adds a constraint between gripper and object so transport is robust; opening the gripper removes it.
Fingers have friction 1.5.
"""
import numpy as np
import pybullet as pb

from manip_learning_ros.robot.joint_interface import GRIPPER_EFFORT, GRIPPER_STROKE, finite

FINGER_SPEED = 0.1  # m/s, speed of the finger set-point
FINGER_FRICTION = 1.5
GRASP_MAX_FORCE = 300.0  # N, strength of the grasp constraint


class Gripper:
    """One limb's gripper: `finger_idx` the two finger joints (pybullet indices), `finger_links` the
    (left, right) sets of finger link indices, `base_link` the gripper base link the grasp constraint holds."""

    def __init__(self, client, robot, finger_idx, finger_links, base_link, time_step):
        self.client, self.robot, self.finger_idx = client, robot, finger_idx
        self.finger_links, self.base_link, self.time_step = finger_links, base_link, time_step
        for links in finger_links:
            for link in links:
                pb.changeDynamics(robot, link, lateralFriction=FINGER_FRICTION, physicsClientId=client)
        self.constraint = None
        self.reset()

    def reset(self):
        """Open (command 100 %, full force), holding nothing; the fingers must be reset open by the caller."""
        self.release()
        self.command, self.max_force, self.setpoint = 100.0, GRIPPER_EFFORT, GRIPPER_STROKE
        self._sent = None

    def _fingers(self):
        """Measured (left, right) finger joint positions (m; the right one is negative when open)."""
        return tuple(pb.getJointState(self.robot, j, physicsClientId=self.client)[0] for j in self.finger_idx)

    def position(self):
        """Measured opening in % (0 = closed, 100 = open)."""
        ql, qr = self._fingers()
        return 100.0 * (ql - qr) / (2 * GRIPPER_STROKE)

    def set_command(self, position, max_force=None):
        """Command the opening 0 (closed) .. 100 % (open); max_force in N (default: URDF effort 20 N).
        Opening by more than 1 % beyond the measured opening releases a grasp. Raises ValueError."""
        pos = finite(position, (), 'gripper position')
        if not 0.0 <= pos <= 100.0:
            raise ValueError(f'gripper position must be in [0, 100] %, got {float(pos)}')
        force = GRIPPER_EFFORT if max_force is None else float(finite(max_force, (), 'gripper max_force'))
        if not 0.0 < force <= GRIPPER_EFFORT:
            raise ValueError(f'gripper max_force must be in (0, {GRIPPER_EFFORT}] N, got {force}')
        if pos > self.position() + 1.0 and self.constraint is not None:
            self.release()
        self.command, self.max_force = float(pos), force

    def state(self, contacts_now, scene):
        """dict: position (% opening), command (%), gripping, missed (closed on nothing), force (N, summed
        normal force on the fingers), object (name or None), attached (a grasp constraint holds it)."""
        position = self.position()
        obj, force = self.finger_contact(contacts_now, scene)
        return {'position': float(position), 'command': self.command, 'gripping': self.gripping,
                'missed': bool(self.command < 1.0 and position < 2.0 and obj is None),
                'force': force, 'object': self.object if self.gripping else (obj[0] if obj else None),
                'attached': self.constraint is not None}

    def finger_contact(self, contacts_now, scene):
        """((name of the body both fingers touch, its link index) or None, summed normal force on the fingers
        (N)) from this step's pybullet contact points `contacts_now`."""
        left, right = self.finger_links
        touched = [set(), set()]
        force = 0.0
        for c in contacts_now:
            for k, links in enumerate((left, right)):
                if c[3] in links:
                    touched[k].add((c[2], c[4]))
                    force += c[9]
        common = touched[0] & touched[1]
        if not common:
            return None, force
        body, link = sorted(common)[0]
        return (scene.body_name(body) or str(body), link), force

    def apply(self):
        """Move the finger set-point towards the command at FINGER_SPEED for one physics step."""
        target = GRIPPER_STROKE * self.command / 100.0
        rate = FINGER_SPEED * self.time_step
        self.setpoint += min(max(target - self.setpoint, -rate), rate)
        if self._sent == (self.setpoint, self.max_force):
            return  # the motors keep their last command
        self._sent = (self.setpoint, self.max_force)
        pb.setJointMotorControlArray(self.robot, self.finger_idx, pb.POSITION_CONTROL,
                                     targetPositions=[self.setpoint, -self.setpoint],
                                     forces=[self.max_force] * 2, physicsClientId=self.client)

    def update(self, contacts_now, scene, fingers=None):
        """Grip detection after a physics step; attaches a graspable object of `scene` the fingers close on.
        fingers: the finger joints' positions (m) after the step, if the caller has read them."""
        if self.constraint is None and self.command >= 100.0:  # fully open and holding nothing
            self.gripping, self.object = False, None
            return
        ql, qr = self._fingers() if fingers is None else fingers
        contact, _ = self.finger_contact(contacts_now, scene)
        closing_blocked = self.command / 100.0 * GRIPPER_STROKE < (ql - qr) / 2 - 0.001
        self.gripping = bool(closing_blocked and contact is not None) or (self.constraint is not None)
        if contact is not None and self.gripping:
            self.object = contact[0]
        if self.gripping and self.constraint is None and contact is not None:
            obj = scene.objects.get(contact[0])
            if obj is not None and obj.can_attach(contact[1]):
                self._attach(obj, contact[1])
        if not self.gripping:
            self.object = None

    def _com_frame(self, body, link):
        if link == -1:
            return pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        s = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self.client)
        return s[0], s[1]

    def _attach(self, obj, link):
        """Grasp constraint between the gripper base and the gripped object link (fixed or point)."""
        ppos, porn = self._com_frame(self.robot, self.base_link)
        cpos, corn = self._com_frame(obj.body_id, link)
        inv_p = pb.invertTransform(ppos, porn)
        inv_c = pb.invertTransform(cpos, corn)
        if obj.attach == 'fixed':
            rel_pos, rel_orn = pb.multiplyTransforms(inv_p[0], inv_p[1], cpos, corn)
            cid = pb.createConstraint(self.robot, self.base_link, obj.body_id, link, pb.JOINT_FIXED,
                                      [0, 0, 0], rel_pos, [0, 0, 0], rel_orn, [0, 0, 0, 1],
                                      physicsClientId=self.client)
        else:
            tips = [pb.getLinkState(self.robot, min(links), computeForwardKinematics=True,
                                    physicsClientId=self.client)[4] for links in self.finger_links]
            point = (np.array(tips[0]) + np.array(tips[1])) / 2
            in_parent = pb.multiplyTransforms(inv_p[0], inv_p[1], point.tolist(), [0, 0, 0, 1])[0]
            in_child = pb.multiplyTransforms(inv_c[0], inv_c[1], point.tolist(), [0, 0, 0, 1])[0]
            cid = pb.createConstraint(self.robot, self.base_link, obj.body_id, link, pb.JOINT_POINT2POINT,
                                      [0, 0, 0], in_parent, in_child, physicsClientId=self.client)
        pb.changeConstraint(cid, maxForce=GRASP_MAX_FORCE, physicsClientId=self.client)
        self.constraint, self.object = cid, obj.name

    def release(self):
        """Remove the grasp constraint (if any); the gripper holds nothing."""
        if self.constraint is not None:
            pb.removeConstraint(self.constraint, physicsClientId=self.client)
        self.constraint, self.gripping, self.object = None, False, None
