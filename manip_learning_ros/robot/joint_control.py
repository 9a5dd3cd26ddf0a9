"""Joint control of the simulated Baxter arms in pybullet: JointCommand modes and gravity compensation.

- Joint commands (JointCommand): POSITION_MODE=1 moves towards the target at `speed_ratio` (default 0.3,
  like baxter_interface's joint position speed) times the URDF velocity limit; RAW_POSITION_MODE=4 at the
  full velocity limit (the real raw mode skips the smoothing; the limit keeps the arm within the URDF);
  VELOCITY_MODE=2 integrates the velocities into a position target (the arm stops at a joint limit);
  TORQUE_MODE=3 applies the commanded torques within Baxter's limits, as the robot's joint safety does:
  no joint moves faster than its velocity limit, nor towards a position limit faster than
  LIMIT_APPROACH_RATE times its distance to it, so it stops at the limit (and is driven back from beyond). Position/velocity modes and trajectories use
  pybullet position motors with velocity feed-forward, forces capped at the URDF efforts. A limb
  without command for `command_timeout` (0.2 s sim time) holds its measured position, as the robot does.
- Gravity compensation: the URDF efforts (50 N m at s1) cannot hold the arm (50.2 N m of gravity at
  s1 already in the neutral pose), because the real Baxter carries much of it with springs and a model-based
  term. So, in every step and every mode (also torque mode, as on Baxter by default), the gravity torques
  g(q) from inverse dynamics are applied to the arm joints as equal and opposite link torques about the
  joint axes; the motors then only track (idle residual 0 N m, and in torque mode with zero torque the arm
  stays put).
"""
import operator

import numpy as np
import pybullet as pb

from manip_learning_ros.robot.joint_interface import POSITION_MODE, RAW_POSITION_MODE, TORQUE_MODE, VELOCITY_MODE

GRAVITY_REUSE_TOLERANCE = 1e-2  # rad: gravity torques are recomputed when a joint moved this far
LIMIT_APPROACH_RATE = 10.0  # 1/s: in torque mode, the speed towards a position limit is at most this x distance


class ArmController:
    """The motors of one arm's seven joints (pybullet joint indices `joint_idx`, limits a JointLimits):
    the last JointCommand, the position set-point (7,) rad the motors track, and holding."""

    def __init__(self, client, robot, joint_idx, limits, time_step, command_timeout, speed_ratio,
                 position_gain, velocity_gain):
        self.client, self.robot, self.joint_idx, self.limits = client, robot, joint_idx, limits
        self.time_step, self.command_timeout, self.speed_ratio = time_step, command_timeout, speed_ratio
        self._kp, self._kd = position_gain, velocity_gain
        self.cmd, self.torque = None, False
        self.setpoint = self.measured()[0].copy()

    def measured(self):
        """Measured (positions (7,) rad, velocities (7,) rad/s, motor torques (7,) N m)."""
        states = pb.getJointStates(self.robot, self.joint_idx, physicsClientId=self.client)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]),
                np.array([s[3] for s in states]))

    def efforts(self, measured_tau):
        """Joint efforts (7,) N m to report: the commanded torques in torque mode, else the measured ones."""
        return self.cmd['command'] if self.torque and self.cmd is not None else measured_tau

    def command(self, mode, sel, values, now):
        """Take a validated JointCommand at sim time `now` (s): joints `sel` (k,) get `values` (k,) (rad, rad/s
        or N m by mode); the others keep their target (a mode change starts from the measured positions,
        or zero velocities/torques)."""
        prev = self.cmd
        if prev is None or prev['mode'] != mode:
            q = self.measured()[0]
            base = q.copy() if mode in (POSITION_MODE, RAW_POSITION_MODE) else np.zeros(7)
            prev = {'mode': mode, 'command': base}
            self.setpoint = q.copy()
        target = prev['command'].copy()
        target[sel] = values
        self.cmd = {'mode': mode, 'command': target, 'time': now}
        if mode == TORQUE_MODE:
            if not self.torque:
                pb.setJointMotorControlArray(self.robot, self.joint_idx, pb.VELOCITY_CONTROL, forces=[0.0] * 7,
                                             physicsClientId=self.client)
                self.torque = True
        else:
            self.torque = False

    def drop_command(self):
        """Forget the JointCommand (a trajectory takes over the motors)."""
        self.torque = False
        self.cmd = None

    def hold(self):
        """Hold the measured position (command timeout, trajectory end or abort)."""
        self.drop_command()
        self.setpoint = self.measured()[0].copy()
        self.track(self.setpoint, np.zeros(7))

    def rest_at(self, q):
        """Drop the command and hold the joint positions q (7,) rad (a trajectory's final point)."""
        self.cmd = None
        self.setpoint = q.copy()
        self.track(q, np.zeros(7))

    def track(self, q, dq):
        """Position motors towards q (7,) rad with velocity feed-forward dq (7,) rad/s, forces <= URDF efforts."""
        pb.setJointMotorControlArray(self.robot, self.joint_idx, pb.POSITION_CONTROL, targetPositions=q.tolist(),
                                     targetVelocities=dq.tolist(), forces=self.limits.effort.tolist(),
                                     positionGains=[self._kp] * 7, velocityGains=[self._kd] * 7,
                                     physicsClientId=self.client)

    def step(self, now):
        """Apply the JointCommand for one physics step at sim time `now` (s), or hold after the timeout."""
        cmd = self.cmd
        if cmd is None:
            return
        if now - cmd['time'] > self.command_timeout + 1e-9:
            self.hold()
            return
        mode, target = cmd['mode'], cmd['command']
        vmax = self.limits.velocity
        if mode in (POSITION_MODE, RAW_POSITION_MODE):
            rate = vmax * (self.speed_ratio if mode == POSITION_MODE else 1.0)
            delta = np.clip(target - self.setpoint, -rate * self.time_step, rate * self.time_step)
            self.setpoint = self.setpoint + delta
            self.track(self.setpoint, delta / self.time_step)
        elif mode == VELOCITY_MODE:
            new = np.clip(self.setpoint + target * self.time_step, self.limits.lower, self.limits.upper)
            vel = (new - self.setpoint) / self.time_step
            self.setpoint = new
            self.track(new, vel)
        else:
            self._torque_step(target)

    def _torque_step(self, tau):
        """Commanded torques tau (7,) N m within the limits: each joint's velocity motor with force |tau| and the
        target speed allowed in tau's direction applies exactly tau until the joint reaches that speed (the
        motor is saturated), and no more; a joint moving towards a limit faster than allowed is braked with
        the URDF effort. Allowed speed: min(velocity limit, LIMIT_APPROACH_RATE x distance to the limit)."""
        q, dq, _ = self.measured()
        lim = self.limits

        def allowed(direction):  # rad/s towards the limit in `direction` (< 0: back from beyond it)
            room = np.where(direction > 0, lim.upper - q, q - lim.lower)
            return np.minimum(lim.velocity, LIMIT_APPROACH_RATE * room)

        moving, pushed = np.sign(dq), np.sign(tau)
        brake = (moving != 0) & (moving * dq > allowed(moving))
        target = np.where(brake, moving * allowed(moving), pushed * allowed(pushed))
        force = np.where(brake, lim.effort, np.abs(tau))
        pb.setJointMotorControlArray(self.robot, self.joint_idx, pb.VELOCITY_CONTROL, targetVelocities=target.tolist(),
                                     forces=force.tolist(), physicsClientId=self.client)


class GravityCompensation:
    """Gravity torques g(q) of both arms (inverse dynamics at rest) applied as joint torques through
    equal and opposite link torques about each joint axis (in the links' frames, whose joint axes are
    constant): stands in for Baxter's gravity compensation (springs on s1 and the controller's
    model-based term) that the URDF efforts alone cannot carry. The torques are recomputed when a joint
    moved by GRAVITY_REUSE_TOLERANCE rad since the last computation (the change of g(q) below that is far
    below the motors' resolution). `arm_joints` are the pybullet indices of the arm joints, `movable` those
    of all non-fixed joints (the inverse dynamics' degrees of freedom)."""

    def __init__(self, client, robot, arm_joints, movable):
        self.client, self.robot, self.arm_joints, self.movable = client, robot, arm_joints, movable
        self._arm_dof = [movable.index(j) for j in arm_joints]
        parents = [pb.getJointInfo(robot, j, physicsClientId=client)[16] for j in arm_joints]
        rows = [(k, arm_joints.index(par)) for k, par in enumerate(parents)
                if par in arm_joints]  # parents that are not arm links are fixed to the base
        self._child_rows, self._parent_rows = [k for k, _ in rows], [p for _, p in rows]
        if len(set(self._parent_rows)) != len(rows):
            raise ValueError('gravity compensation assumes arm chains (one child per arm joint)')
        self._axis_own, self._axis_in_parent = self._joint_axes_in_link_frames()
        self._cache = None

    def _joint_axes_in_link_frames(self):
        """Each arm joint's axis in its link's centre-of-mass frame (pybullet's joint axis is given in that
        frame), and (rows of the child joints) in the parent link's one. Both are constant: a revolute
        joint's rotation leaves its own axis unchanged."""
        c = self.client
        states = pb.getLinkStates(self.robot, self.arm_joints, computeForwardKinematics=True, physicsClientId=c)
        com = [np.array(pb.getMatrixFromQuaternion(st[1])).reshape(3, 3) for st in states]
        own = np.array([pb.getJointInfo(self.robot, j, physicsClientId=c)[13] for j in self.arm_joints])
        in_parent = np.array([com[p].T @ com[k] @ own[k] for k, p in zip(self._child_rows, self._parent_rows)])
        return own, in_parent

    def reset(self):
        """Forget the cached torques (the joints were reset)."""
        self._cache = None

    def apply(self, q=None):
        """Apply g(q) for the next physics step (external link torques, N m). q: the positions (list) of the
        `movable` joints now, if the caller has read them since the last change (default: read here)."""
        c = self.client
        if q is None:
            q = [st[0] for st in pb.getJointStates(self.robot, self.movable, physicsClientId=c)]
        cached = self._cache
        if cached is None or max(map(abs, map(operator.sub, q, cached[0]))) >= GRAVITY_REUSE_TOLERANCE:
            zeros = [0.0] * len(q)
            tau = np.asarray(pb.calculateInverseDynamics(self.robot, q, zeros, zeros, physicsClientId=c))[self._arm_dof]
            net = tau[:, None] * self._axis_own
            net[self._parent_rows] -= tau[self._child_rows, None] * self._axis_in_parent
            cached = self._cache = (q, net.tolist())
        robot, frame = self.robot, pb.LINK_FRAME
        for j, torque in zip(self.arm_joints, cached[1]):
            pb.applyExternalTorque(robot, j, torque, frame, physicsClientId=c)
