"""PyBullet stand-in for the Baxter joint interface (baxter_interface / baxter_core_msgs semantics), ROS-free.

The class is step-based: a ROS node calls `step()` from a timer and maps its topics/actions onto
`set_joint_command`, `command_gripper`, `start_trajectory` / `trajectory_status` / `cancel_trajectory`,
`joint_state`, `gripper_state`, `endpoint_state`, `contact_events` and `task_context`.

Model and choices (documented here because the real robot and the URDF leave them open):
- Robot: example-robot-data's baxter.urdf, fixed base, URDF root `base` = pybullet world origin, so poses
  agree with manip_learning_ros.robot.kinematics (frame `left_gripper`). pybullet loads the .DAE meshes itself
  (its Collada importer): the torso and pedestal collision meshes become convex hulls, the arm links collide
  through the URDF's primitive cylinders/boxes, so no collision shape had to be rebuilt. Self-collision is
  off (pybullet default for one multibody): arm-arm and arm-torso contacts are not simulated.
- Joint commands (JointCommand): POSITION_MODE=1 moves towards the target at `speed_ratio` (default 0.3,
  like baxter_interface's joint position speed) times the URDF velocity limit; RAW_POSITION_MODE=4 at the
  full velocity limit (the real raw mode skips the smoothing; the limit keeps the arm within the URDF);
  VELOCITY_MODE=2 integrates the velocities into a position target (the arm stops at a joint limit);
  TORQUE_MODE=3 applies the commanded torques (motors off). Position/velocity modes and trajectories use
  pybullet position motors with velocity feed-forward, forces capped at the URDF efforts. A limb
  without command for `command_timeout` (0.2 s sim time) holds its measured position, as the robot does.
- Gravity compensation: the URDF efforts (50 N m at s1) cannot hold the arm (50.2 N m of gravity at
  s1 already in the neutral pose), because the real Baxter carries much of it with springs and a model-based
  term. So, in every step and every mode (also torque mode, as on Baxter by default), the gravity torques
  g(q) from inverse dynamics are applied to the arm joints as equal and opposite link torques about the
  joint axes; the motors then only track (idle residual 0 N m, and in torque mode with zero torque the arm
  stays put). With this, the neutral pose holds to 1e-15 rad and a smooth 3 s trajectory is tracked with a
  gripper-path RMS error below 1 mm.
- Out-of-range commands and trajectories are rejected with a reason (ValueError), never clamped.
- Trajectories (FollowJointTrajectory): the current state is prepended at t=0; with velocities the segments
  are cubic Hermite polynomials, without them a C2 cubic spline with zero velocity at both ends. Position
  and velocity limits are checked on the points, on consecutive-point mean velocities and on the densely
  sampled interpolant. Error codes mirror control_msgs/FollowJointTrajectoryResult.
- Gripper: both finger joints are position motors (URDF effort 20 N); position 0..100 % of the opening
  (0 = closed, like the Baxter electric gripper). Gripping = the commanded opening is smaller than the
  measured one and both fingers touch the same object. A grip on an object whose scene `attach` mode is
  `fixed` (graspable objects) or `point` (the microwave handle: a point-to-point constraint, so the door
  can turn around the bar) adds a constraint between gripper and object so transport is robust; opening
  the gripper removes it. Fingers have friction 1.5.
- Contacts between any arm/gripper link and any scene body (objects, table, floor) are logged per step
  and per (link, body, body link) with the summed normal force; the object name tells planned contacts
  (grasped object, handle) from collisions.
"""
import collections
import dataclasses
import math

import numpy as np
import pybullet as pb
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from manip_learning_ros.paths import baxter_simulation_urdf_path
from manip_learning_ros.robot.scenes import Scene, load_scene_spec

LIMBS = ('left', 'right')
ARM_JOINTS = {limb: [f'{limb}_{j}' for j in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2')] for limb in LIMBS}
GRIPPER_JOINTS = {'left': ('l_gripper_l_finger_joint', 'l_gripper_r_finger_joint'),
                  'right': ('r_gripper_l_finger_joint', 'r_gripper_r_finger_joint')}
GRIPPER_STROKE = 0.020833  # m, travel of each finger (URDF limit)
GRIPPER_EFFORT = 20.0  # N, URDF effort of the finger joints
GRAVITY_REUSE_TOLERANCE = 1e-2  # rad: gravity torques are recomputed when a joint moved this far
SAMPLE_CHUNK = 240  # trajectory setpoints tabulated per vectorised spline evaluation (1 s at 240 Hz)
POSITION_MODE, VELOCITY_MODE, TORQUE_MODE, RAW_POSITION_MODE = 1, 2, 3, 4
MODES = {POSITION_MODE: 'POSITION', VELOCITY_MODE: 'VELOCITY', TORQUE_MODE: 'TORQUE',
         RAW_POSITION_MODE: 'RAW_POSITION'}
# control_msgs/FollowJointTrajectoryResult error codes
SUCCESSFUL, INVALID_GOAL, INVALID_JOINTS, OLD_HEADER_TIMESTAMP = 0, -1, -2, -3
PATH_TOLERANCE_VIOLATED, GOAL_TOLERANCE_VIOLATED = -4, -5


class TrajectoryRejected(ValueError):
    """A trajectory goal that cannot be accepted; `error_code` is the control_msgs code."""

    def __init__(self, error_code, reason):
        super().__init__(reason)
        self.error_code = error_code


@dataclasses.dataclass
class ContactEvent:
    """One robot-scene contact during one physics step (normal force summed over its contact points)."""
    time: float
    limb: str
    robot_link: str
    object_name: str
    object_link: str
    position: np.ndarray
    normal_force: float


@dataclasses.dataclass
class TrajectoryStatus:
    """State of a limb's trajectory goal: pending/active/succeeded/aborted/canceled, result and feedback."""
    goal_id: int
    state: str
    error_code: int
    error_string: str
    joint_names: list
    time: float = 0.0
    desired: np.ndarray = None
    actual: np.ndarray = None
    error: np.ndarray = None

    @property
    def done(self):
        return self.state in ('succeeded', 'aborted', 'canceled')


@dataclasses.dataclass
class Tracking:
    """Samples of one executed trajectory: sim time, desired/actual joints and gripper (`*_gripper`) positions."""
    time: np.ndarray
    q_desired: np.ndarray
    q_actual: np.ndarray
    gripper_desired: np.ndarray
    gripper_actual: np.ndarray

    @property
    def gripper_rms_error(self):
        """RMS of the Euclidean distance between desired and actual gripper positions (m)."""
        if len(self.time) == 0:
            return float('nan')
        return float(np.sqrt(np.mean(np.sum((self.gripper_desired - self.gripper_actual) ** 2, axis=1))))

    @property
    def gripper_max_error(self):
        return float(np.max(np.linalg.norm(self.gripper_desired - self.gripper_actual, axis=1)))


class _Trajectory:
    """Interpolated goal: knots (prepended current state), spline, tolerances, start time."""

    def __init__(self, goal_id, joint_idx, names, times, positions, velocities, start_time,
                 path_tolerance, goal_tolerance, goal_time_tolerance):
        self.goal_id, self.joint_idx, self.names = goal_id, joint_idx, names
        self.start_time, self.duration = start_time, float(times[-1])
        self.path_tolerance, self.goal_tolerance = path_tolerance, goal_tolerance
        self.goal_time_tolerance = goal_time_tolerance
        if velocities is None:
            self.spline = CubicSpline(times, positions, axis=0, bc_type='clamped')
        else:
            self.spline = CubicHermiteSpline(times, positions, velocities, axis=0)
        self.dspline = self.spline.derivative()
        self.final = positions[-1]
        self._table_start, self._table = 0, None

    def sample_step(self, step, time_step):
        """Desired (q, dq) at sim step `step` (time step * time_step - start_time, clamped to the trajectory):
        tabulated SAMPLE_CHUNK steps ahead by one vectorised spline evaluation."""
        k = step - self._table_start
        if self._table is None or not 0 <= k < SAMPLE_CHUNK:
            self._table_start, k = step, 0
            t = np.clip(np.arange(step, step + SAMPLE_CHUNK) * time_step - self.start_time, 0.0, self.duration)
            self._table = (self.spline(t), self.dspline(t))
        return self._table[0][k].copy(), self._table[1][k].copy()


class BaxterSimulation:
    """Baxter in pybullet: joint states, JointCommand, trajectories, grippers, contacts and scenes."""

    def __init__(self, scene='empty', gui=False, time_step=1.0 / 240.0, seed=0, command_timeout=0.2,
                 speed_ratio=0.3, gravity=True, position_gain=0.6, velocity_gain=1.0,
                 scene_overrides=None):
        if not (0 < time_step <= 1.0 / 240.0):
            raise ValueError(f'time_step must be in (0, 1/240] s, got {time_step}')
        if not (command_timeout > 0 and 0 < speed_ratio <= 1.0):
            raise ValueError('command_timeout must be > 0 and speed_ratio in (0, 1]')
        self.time_step, self.command_timeout, self.speed_ratio = float(time_step), float(command_timeout), \
            float(speed_ratio)
        self.seed = seed
        self._kp, self._kd = position_gain, velocity_gain
        self.gravity = bool(gravity)
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        c = self.client
        pb.setTimeStep(self.time_step, physicsClientId=c)
        pb.setGravity(0, 0, -9.81 if gravity else 0.0, physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self.robot = pb.loadURDF(baxter_simulation_urdf_path(), useFixedBase=True,
                                 flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        self._joint_index, self._link_index, self._link_name = {}, {}, {}
        lower, upper, vmax, effort = {}, {}, {}, {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=c)
            name, link = info[1].decode(), info[12].decode()
            self._joint_index[name], self._link_index[link], self._link_name[j] = j, j, link
            lower[name], upper[name], effort[name], vmax[name] = info[8], info[9], info[10], info[11]
        self._movable = [j for j in range(pb.getNumJoints(self.robot, physicsClientId=c))
                         if pb.getJointInfo(self.robot, j, physicsClientId=c)[2] != pb.JOINT_FIXED]
        self.joint_names = {limb: list(ARM_JOINTS[limb]) for limb in LIMBS}
        self._idx = {limb: [self._joint_index[n] for n in ARM_JOINTS[limb]] for limb in LIMBS}
        self.lower = {limb: np.array([lower[n] for n in ARM_JOINTS[limb]]) for limb in LIMBS}
        self.upper = {limb: np.array([upper[n] for n in ARM_JOINTS[limb]]) for limb in LIMBS}
        self.velocity_limits = {limb: np.array([vmax[n] for n in ARM_JOINTS[limb]]) for limb in LIMBS}
        self.effort_limits = {limb: np.array([effort[n] for n in ARM_JOINTS[limb]]) for limb in LIMBS}
        self._arm_joints = self._idx['left'] + self._idx['right']
        self._arm_dof = [self._movable.index(j) for j in self._arm_joints]
        parents = [pb.getJointInfo(self.robot, j, physicsClientId=c)[16] for j in self._arm_joints]
        rows = [(k, self._arm_joints.index(par)) for k, par in enumerate(parents)
                if par in self._arm_joints]  # parents that are not arm links are fixed to the base
        self._arm_child_rows, self._arm_parent_rows = [k for k, _ in rows], [p for _, p in rows]
        if len(set(self._arm_parent_rows)) != len(rows):
            raise ValueError('gravity compensation assumes arm chains (one child per arm joint)')
        self._axis_own, self._axis_in_parent = self._joint_axes_in_link_frames()
        self._finger_idx = {limb: [self._joint_index[n] for n in GRIPPER_JOINTS[limb]] for limb in LIMBS}
        self._gripper_frame = {limb: self._link_index[f'{limb}_gripper'] for limb in LIMBS}
        self._gripper_base = {limb: self._link_index[f'{limb}_gripper_base_link'] for limb in LIMBS}
        prefix = {'left': 'l_gripper_', 'right': 'r_gripper_'}
        self._finger_links = {limb: ({self._link_index[prefix[limb] + 'l_finger'],
                                      self._link_index[prefix[limb] + 'l_finger_tip']},
                                     {self._link_index[prefix[limb] + 'r_finger'],
                                      self._link_index[prefix[limb] + 'r_finger_tip']}) for limb in LIMBS}
        self._limb_of_link = {}
        for j, link in self._link_name.items():
            for limb in LIMBS:
                if link.startswith((f'{limb}_', prefix[limb])) and link not in (
                        f'{limb}_arm_mount', f'{limb}_torso_itb'):
                    self._limb_of_link[j] = limb
        for limb in LIMBS:
            for links in self._finger_links[limb]:
                for link in links:
                    pb.changeDynamics(self.robot, link, lateralFriction=1.5, physicsClientId=c)
        self._home = {limb: np.zeros(7) for limb in LIMBS}
        self._home['left'] = np.array([0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0])
        self._home['right'] = np.array([0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0])
        self._fk_arms = {}
        self.scene = None
        self._scene_spec = None
        self.load_scene(scene, overrides=scene_overrides)

    # ------------------------------------------------------------------ lifecycle / scenes
    def close(self):
        """Disconnect the pybullet client."""
        if self.client is not None:
            pb.disconnect(physicsClientId=self.client)
            self.client = None

    def load_scene(self, scene, overrides=None):
        """Replace the scene (shipped name, YAML path or dict; see scenes.load_scene_spec) and reset."""
        spec = load_scene_spec(scene, overrides)
        self._release_all()
        if self.scene is not None:
            self.scene.remove()
        self.scene = Scene(spec, self.client)
        self.scene.set_seed(self.seed)
        self.reset()

    def reset(self, arm_positions=None):
        """Reset time, robot (arms at `arm_positions` {limb: (7,)} or the home posture, grippers open),
        scene objects, commands, trajectories, grasps and the contact log."""
        self._release_all()
        self.sim_time = 0.0
        self._step_count = 0
        self._goal_counter = 0
        self.contacts = collections.deque(maxlen=200000)
        self._contacts_now = []
        arm_positions = arm_positions or {}
        for limb in LIMBS:
            q = self._home[limb] if limb not in arm_positions else self._check_positions(
                limb, self.joint_names[limb], arm_positions[limb], 'arm_positions')
            for j, qj in zip(self._idx[limb], q):
                pb.resetJointState(self.robot, j, float(qj), 0.0, physicsClientId=self.client)
            for j, s in zip(self._finger_idx[limb], (1.0, -1.0)):
                pb.resetJointState(self.robot, j, s * GRIPPER_STROKE, 0.0, physicsClientId=self.client)
        for idx in self._joint_index.values():
            info = pb.getJointInfo(self.robot, idx, physicsClientId=self.client)
            if info[2] != pb.JOINT_FIXED:
                current = pb.getJointState(self.robot, idx, physicsClientId=self.client)[0]
                pb.setJointMotorControl2(self.robot, idx, pb.POSITION_CONTROL, targetPosition=current,
                                         force=info[10], physicsClientId=self.client)
        self._cmd = {limb: None for limb in LIMBS}
        self._setpoint = {limb: self._measured(limb)[0].copy() for limb in LIMBS}
        self._traj = {limb: None for limb in LIMBS}
        self._status = {limb: None for limb in LIMBS}
        self._gripper = {limb: {'command': 100.0, 'max_force': GRIPPER_EFFORT, 'setpoint': GRIPPER_STROKE,
                                'constraint': None, 'object': None, 'gripping': False} for limb in LIMBS}
        self._torque_limbs = set()
        self._gravity_cache = None
        for limb in LIMBS:
            self._hold(limb)
        self.scene.reset()

    # ------------------------------------------------------------------ state
    def _measured(self, limb):
        states = pb.getJointStates(self.robot, self._idx[limb], physicsClientId=self.client)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]),
                np.array([s[3] for s in states]))

    def joint_state(self):
        """All arm and gripper joints of both limbs (sensor_msgs/JointState-like dict: name, position,
        velocity, effort). Efforts are the motor torques (the commanded ones in torque mode)."""
        names, pos, vel, eff = [], [], [], []
        for limb in LIMBS:
            q, dq, tau = self._measured(limb)
            if limb in self._torque_limbs and self._cmd[limb] is not None:
                tau = self._cmd[limb]['command']
            names += self.joint_names[limb]
            pos += q.tolist()
            vel += dq.tolist()
            eff += list(tau)
            for name, j in zip(GRIPPER_JOINTS[limb], self._finger_idx[limb]):
                s = pb.getJointState(self.robot, j, physicsClientId=self.client)
                names.append(name)
                pos.append(s[0])
                vel.append(s[1])
                eff.append(s[3])
        return {'name': names, 'position': np.array(pos), 'velocity': np.array(vel), 'effort': np.array(eff)}

    def joint_positions(self, limb):
        """Measured joint positions (7,) of a limb in the order of joint_names[limb]."""
        self._check_limb(limb)
        return self._measured(limb)[0]

    def endpoint_state(self, limb):
        """Pose of the `<limb>_gripper` frame in `base`: (position (3,), quaternion xyzw (4,))."""
        self._check_limb(limb)
        s = pb.getLinkState(self.robot, self._gripper_frame[limb], computeForwardKinematics=True,
                            physicsClientId=self.client)
        return np.array(s[4]), np.array(s[5])

    # ------------------------------------------------------------------ validation
    def _check_limb(self, limb):
        if limb not in LIMBS:
            raise ValueError(f'unknown limb {limb!r}; use one of {LIMBS}')

    def _check_names(self, limb, names, error_cls=ValueError):
        self._check_limb(limb)
        names = list(names)
        unknown = [n for n in names if n not in self.joint_names[limb]]
        if unknown:
            msg = f'unknown joint names for limb {limb!r}: {unknown} (joints: {self.joint_names[limb]})'
            raise (TrajectoryRejected(INVALID_JOINTS, msg) if error_cls is TrajectoryRejected else ValueError(msg))
        if len(set(names)) != len(names) or not names:
            msg = f'joint names must be non-empty and unique, got {names}'
            raise (TrajectoryRejected(INVALID_JOINTS, msg) if error_cls is TrajectoryRejected else ValueError(msg))
        return [self.joint_names[limb].index(n) for n in names]

    def _check_positions(self, limb, names, values, what):
        sel = self._check_names(limb, names)
        q = self._finite(values, (len(sel),), what)
        lo, hi = self.lower[limb][sel], self.upper[limb][sel]
        bad = np.where((q < lo) | (q > hi))[0]
        if len(bad):
            k = bad[0]
            raise ValueError(f'{what}: {names[k]} = {q[k]:.4f} rad outside its limits [{lo[k]:.4f}, {hi[k]:.4f}]')
        return q

    @staticmethod
    def _finite(values, shape, what):
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f'{what} must be numeric, got {values!r}') from exc
        if arr.shape != shape:
            raise ValueError(f'{what} must have shape {shape}, got {arr.shape}')
        if not np.all(np.isfinite(arr)):
            raise ValueError(f'{what} contains NaN or infinite values')
        return arr

    # ------------------------------------------------------------------ joint commands
    def set_joint_command(self, limb, mode, names, command):
        """baxter_core_msgs/JointCommand for one limb: mode 1..4, joint names, command values.

        Joints not named keep their current target. Raises ValueError on unknown mode/names, NaN,
        length mismatch, positions outside the URDF limits, |velocity| or |torque| above the URDF limits.
        A command cancels an active trajectory of the limb. Must be repeated within command_timeout.
        """
        if mode not in MODES:
            raise ValueError(f'unknown JointCommand mode {mode!r}; use one of {MODES}')
        names = list(names)
        sel = self._check_names(limb, names)
        if mode in (POSITION_MODE, RAW_POSITION_MODE):
            values = self._check_positions(limb, names, command, 'position command')
        else:
            values = self._finite(command, (len(sel),), f'{MODES[mode].lower()} command')
            limit = (self.velocity_limits if mode == VELOCITY_MODE else self.effort_limits)[limb][sel]
            bad = np.where(np.abs(values) > limit)[0]
            if len(bad):
                k = bad[0]
                unit = 'rad/s' if mode == VELOCITY_MODE else 'N m'
                raise ValueError(f'{MODES[mode].lower()} command: |{names[k]}| = {abs(values[k]):.4f} {unit} '
                                 f'exceeds the limit {limit[k]:.4f}')
        if self._traj[limb] is not None:
            self._finish(limb, 'canceled', SUCCESSFUL, 'canceled by a joint command')
        prev = self._cmd[limb]
        if prev is None or prev['mode'] != mode:
            q = self._measured(limb)[0]
            base = q.copy() if mode in (POSITION_MODE, RAW_POSITION_MODE) else np.zeros(7)
            prev = {'mode': mode, 'command': base}
            self._setpoint[limb] = q.copy()
        target = prev['command'].copy()
        target[sel] = values
        self._cmd[limb] = {'mode': mode, 'command': target, 'time': self.sim_time}
        if mode == TORQUE_MODE:
            self._enter_torque(limb)
        else:
            self._leave_torque(limb)

    def _enter_torque(self, limb):
        if limb not in self._torque_limbs:
            pb.setJointMotorControlArray(self.robot, self._idx[limb], pb.VELOCITY_CONTROL, forces=[0.0] * 7,
                                         physicsClientId=self.client)
            self._torque_limbs.add(limb)

    def _leave_torque(self, limb):
        self._torque_limbs.discard(limb)

    def _hold(self, limb):
        """Hold the measured position (command timeout, trajectory end or abort)."""
        self._leave_torque(limb)
        self._cmd[limb] = None
        self._setpoint[limb] = self._measured(limb)[0].copy()
        self._motor(limb, self._setpoint[limb], np.zeros(7))

    def _motor(self, limb, q, dq):
        pb.setJointMotorControlArray(self.robot, self._idx[limb], pb.POSITION_CONTROL, targetPositions=q.tolist(),
                                     targetVelocities=dq.tolist(), forces=self.effort_limits[limb].tolist(),
                                     positionGains=[self._kp] * 7, velocityGains=[self._kd] * 7,
                                     physicsClientId=self.client)

    def _joint_axes_in_link_frames(self):
        """Each arm joint's axis in its link's centre-of-mass frame (pybullet's joint axis is given in that
        frame), and (rows of the child joints) in the parent link's one. Both are constant: a revolute
        joint's rotation leaves its own axis unchanged."""
        c = self.client
        states = pb.getLinkStates(self.robot, self._arm_joints, computeForwardKinematics=True, physicsClientId=c)
        com = [np.array(pb.getMatrixFromQuaternion(st[1])).reshape(3, 3) for st in states]
        own = np.array([pb.getJointInfo(self.robot, j, physicsClientId=c)[13] for j in self._arm_joints])
        in_parent = np.array([com[p].T @ com[k] @ own[k] for k, p in zip(self._arm_child_rows, self._arm_parent_rows)])
        return own, in_parent

    def _apply_gravity_compensation(self):
        """Gravity torques g(q) of both arms (inverse dynamics at rest) applied as joint torques through
        equal and opposite link torques about each joint axis (in the links' frames, whose joint axes are
        constant): stands in for Baxter's gravity compensation (springs on s1 and the controller's
        model-based term) that the URDF efforts alone cannot carry. The torques are recomputed when a joint
        moved by GRAVITY_REUSE_TOLERANCE since the last computation (the change of g(q) below that is far
        below the motors' resolution)."""
        c = self.client
        states = pb.getJointStates(self.robot, self._movable, physicsClientId=c)
        q = [st[0] for st in states]
        cached = self._gravity_cache
        if cached is None or max(abs(a - b) for a, b in zip(q, cached[0])) >= GRAVITY_REUSE_TOLERANCE:
            zeros = [0.0] * len(q)
            tau = np.asarray(pb.calculateInverseDynamics(self.robot, q, zeros, zeros, physicsClientId=c))[self._arm_dof]
            net = tau[:, None] * self._axis_own
            net[self._arm_parent_rows] -= tau[self._arm_child_rows, None] * self._axis_in_parent
            cached = self._gravity_cache = (q, net.tolist())
        for j, torque in zip(self._arm_joints, cached[1]):
            pb.applyExternalTorque(self.robot, j, torque, pb.LINK_FRAME, physicsClientId=c)

    def _apply_command(self, limb):
        cmd = self._cmd[limb]
        if cmd is None:
            return
        if self.sim_time - cmd['time'] > self.command_timeout + 1e-9:
            self._hold(limb)
            return
        mode, target = cmd['mode'], cmd['command']
        vmax = self.velocity_limits[limb]
        if mode in (POSITION_MODE, RAW_POSITION_MODE):
            rate = vmax * (self.speed_ratio if mode == POSITION_MODE else 1.0)
            delta = np.clip(target - self._setpoint[limb], -rate * self.time_step, rate * self.time_step)
            self._setpoint[limb] = self._setpoint[limb] + delta
            self._motor(limb, self._setpoint[limb], delta / self.time_step)
        elif mode == VELOCITY_MODE:
            new = np.clip(self._setpoint[limb] + target * self.time_step, self.lower[limb], self.upper[limb])
            vel = (new - self._setpoint[limb]) / self.time_step
            self._setpoint[limb] = new
            self._motor(limb, new, vel)
        else:
            pb.setJointMotorControlArray(self.robot, self._idx[limb], pb.TORQUE_CONTROL, forces=target.tolist(),
                                         physicsClientId=self.client)

    # ------------------------------------------------------------------ trajectories
    def start_trajectory(self, limb, names, times, positions, velocities=None, start_time=None,
                         path_tolerance=None, goal_tolerance=0.02, goal_time_tolerance=1.0):
        """Accept a FollowJointTrajectory goal for a limb and return its goal id.

        names (k,), times (n,) time_from_start in s (strictly increasing, > 0 at the end), positions (n, k),
        optional velocities (n, k). start_time: sim time at which t=0 is (default now). Tolerances in rad
        (scalar or (k,)); path_tolerance None = unchecked. Joints of the limb not named hold their position.
        Raises TrajectoryRejected (a ValueError with error_code) with the reason. Preempts an active goal.
        """
        self._check_limb(limb)
        sel = self._check_names(limb, names, TrajectoryRejected)
        names = list(names)
        try:
            t = self._finite(times, (np.size(times),), 'times').reshape(-1)
            n = len(t)
            if n == 0:
                raise ValueError('a trajectory needs at least one point')
            pos = self._finite(positions, (n, len(sel)), 'positions')
            vel = None if velocities is None else self._finite(velocities, (n, len(sel)), 'velocities')
            path_tol = None if path_tolerance is None else self._tolerance(path_tolerance, len(sel), 'path_tolerance')
            goal_tol = self._tolerance(goal_tolerance, len(sel), 'goal_tolerance')
            goal_time_tol = float(goal_time_tolerance)
            if not (math.isfinite(goal_time_tol) and goal_time_tol >= 0):
                raise ValueError('goal_time_tolerance must be finite and >= 0')
        except ValueError as exc:
            raise TrajectoryRejected(INVALID_GOAL, str(exc)) from exc
        if t[0] < 0 or np.any(np.diff(t) <= 0) or t[-1] <= 0:
            raise TrajectoryRejected(INVALID_GOAL, f'time_from_start must be >= 0, strictly increasing and end > 0, '
                                                   f'got {t.tolist()}')
        start = self.sim_time if start_time is None else float(start_time)
        if not math.isfinite(start):
            raise TrajectoryRejected(INVALID_GOAL, 'start_time must be finite')
        if start + t[-1] < self.sim_time:
            raise TrajectoryRejected(OLD_HEADER_TIMESTAMP, f'trajectory ended at {start + t[-1]:.3f} s, before now '
                                                           f'({self.sim_time:.3f} s)')
        lo, hi, vmax = self.lower[limb][sel], self.upper[limb][sel], self.velocity_limits[limb][sel]
        for i in range(n):
            bad = np.where((pos[i] < lo) | (pos[i] > hi))[0]
            if len(bad):
                k = bad[0]
                raise TrajectoryRejected(INVALID_GOAL, f'point {i}: {names[k]} = {pos[i, k]:.4f} rad outside its '
                                                       f'limits [{lo[k]:.4f}, {hi[k]:.4f}]')
            if vel is not None:
                bad = np.where(np.abs(vel[i]) > vmax)[0]
                if len(bad):
                    k = bad[0]
                    raise TrajectoryRejected(INVALID_GOAL, f'point {i}: velocity of {names[k]} = {vel[i, k]:.4f} '
                                                           f'rad/s exceeds the limit {vmax[k]:.4f}')
        q_now, dq_now, _ = self._measured(limb)
        q_now = np.clip(q_now, self.lower[limb], self.upper[limb])  # solver noise at a limit
        full = np.tile(q_now, (n, 1))
        full[:, sel] = pos
        full_vel = None
        if vel is not None:
            full_vel = np.zeros((n, 7))
            full_vel[:, sel] = vel
        if t[0] > 0:
            knots_t = np.concatenate([[0.0], t])
            knots_q = np.vstack([q_now, full])
            knots_v = None if full_vel is None else np.vstack([np.where(np.abs(dq_now) < self.velocity_limits[limb],
                                                                        dq_now, 0.0), full_vel])
        else:
            if np.any(np.abs(full[0] - q_now) > 0.05):
                k = int(np.argmax(np.abs(full[0] - q_now)))
                raise TrajectoryRejected(INVALID_GOAL, f'point 0 at time 0 is {abs(full[0, k] - q_now[k]):.3f} rad '
                                                       f'away from the current {self.joint_names[limb][k]}')
            knots_t, knots_q, knots_v = t, full, full_vel
        self._check_interpolant(limb, knots_t, knots_q, knots_v)
        if self._traj[limb] is not None:
            self._finish(limb, 'canceled', SUCCESSFUL, 'preempted by a new goal')
        self._goal_counter += 1
        ptol = None if path_tol is None else self._expand(path_tol, sel, np.inf)
        gtol = self._expand(goal_tol, sel, np.inf)
        self._traj[limb] = _Trajectory(self._goal_counter, sel, names, knots_t, knots_q, knots_v, start,
                                       ptol, gtol, goal_time_tol)
        self._leave_torque(limb)
        self._cmd[limb] = None
        self._status[limb] = TrajectoryStatus(self._goal_counter, 'pending' if start > self.sim_time else 'active',
                                              SUCCESSFUL, '', list(self.joint_names[limb]))
        return self._goal_counter

    @staticmethod
    def _tolerance(value, k, what):
        arr = np.asarray(value, dtype=float)
        arr = np.full(k, float(arr)) if arr.ndim == 0 else arr
        if arr.shape != (k,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(f'{what} must be a positive number or {k} positive numbers')
        return arr

    @staticmethod
    def _expand(values, sel, fill):
        out = np.full(7, fill)
        out[sel] = values
        return out

    def _check_interpolant(self, limb, t, q, v):
        names = self.joint_names[limb]
        vmax, lo, hi = self.velocity_limits[limb], self.lower[limb], self.upper[limb]
        mean_v = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
        seg, k = np.unravel_index(np.argmax(mean_v / vmax), mean_v.shape)
        if mean_v[seg, k] > vmax[k] * (1 + 1e-9):
            raise TrajectoryRejected(INVALID_GOAL, f'segment {seg}->{seg + 1}: {names[k]} needs a mean velocity '
                                                   f'of {mean_v[seg, k]:.4f} rad/s > limit {vmax[k]:.4f}')
        spline = CubicSpline(t, q, axis=0, bc_type='clamped') if v is None else CubicHermiteSpline(t, q, v, axis=0)
        ts = np.linspace(0.0, t[-1], max(200, int(t[-1] / 0.005)))
        qs, vs = spline(ts), spline.derivative()(ts)
        over_v = np.abs(vs) - vmax * (1 + 1e-6)
        if np.any(over_v > 0):
            i, k = np.unravel_index(np.argmax(over_v), over_v.shape)
            raise TrajectoryRejected(INVALID_GOAL, f'interpolated velocity of {names[k]} reaches {abs(vs[i, k]):.4f} '
                                                   f'rad/s at t={ts[i]:.3f} s > limit {vmax[k]:.4f}')
        over_q = np.maximum(qs - hi, lo - qs)
        if np.any(over_q > 1e-9):
            i, k = np.unravel_index(np.argmax(over_q), over_q.shape)
            raise TrajectoryRejected(INVALID_GOAL, f'interpolated position of {names[k]} reaches {qs[i, k]:.4f} rad '
                                                   f'at t={ts[i]:.3f} s, outside [{lo[k]:.4f}, {hi[k]:.4f}]')

    def trajectory_status(self, limb):
        """TrajectoryStatus of the limb's last goal (None if none was sent since reset)."""
        self._check_limb(limb)
        return self._status[limb]

    def cancel_trajectory(self, limb):
        """Cancel the limb's active goal (the arm holds where it is). Returns True if one was active."""
        self._check_limb(limb)
        if self._traj[limb] is None:
            return False
        self._finish(limb, 'canceled', SUCCESSFUL, 'canceled')
        return True

    def _finish(self, limb, state, code, text):
        st = self._status[limb]
        st.state, st.error_code, st.error_string = state, code, text
        final = self._traj[limb].final
        self._traj[limb] = None
        if state == 'succeeded':  # keep the goal, at rest
            self._cmd[limb] = None
            self._setpoint[limb] = final.copy()
            self._motor(limb, final, np.zeros(7))
        else:
            self._hold(limb)

    def _apply_trajectory(self, limb):
        traj = self._traj[limb]
        st = self._status[limb]
        t_rel = self.sim_time - traj.start_time
        q_des, dq_des = traj.sample_step(self._step_count, self.time_step)
        if t_rel < 0:
            dq_des = np.zeros(7)
        self._motor(limb, q_des, dq_des)
        self._setpoint[limb] = q_des
        st.state = 'active' if t_rel >= 0 else 'pending'
        st.time, st.desired = t_rel, q_des

    def _check_trajectory(self, limb):
        traj = self._traj[limb]
        st = self._status[limb]
        q = self._measured(limb)[0]
        err = st.desired - q
        st.actual, st.error = q, err
        t_rel = self.sim_time - traj.start_time
        in_path = 0 <= t_rel <= traj.duration
        if traj.path_tolerance is not None and in_path and np.any(np.abs(err) > traj.path_tolerance):
            k = int(np.argmax(np.abs(err) - traj.path_tolerance))
            self._finish(limb, 'aborted', PATH_TOLERANCE_VIOLATED, f'{self.joint_names[limb][k]} error {err[k]:.4f} '
                                                                   f'rad exceeds the path tolerance at t={t_rel:.3f} s')
        elif t_rel >= traj.duration:
            if np.all(np.abs(q - traj.final) <= traj.goal_tolerance):
                self._finish(limb, 'succeeded', SUCCESSFUL, '')
            elif t_rel > traj.duration + traj.goal_time_tolerance:
                k = int(np.argmax(np.abs(q - traj.final) - traj.goal_tolerance))
                self._finish(limb, 'aborted', GOAL_TOLERANCE_VIOLATED,
                             f'{self.joint_names[limb][k]} is {q[k] - traj.final[k]:.4f} rad from the goal '
                             f'{traj.goal_time_tolerance:.2f} s after the end')

    def execute_trajectory(self, limb, names, times, positions, velocities=None, record_every=1, **kwargs):
        """Blocking helper: start_trajectory, step until the goal is done, return (TrajectoryStatus, Tracking).

        Tracking has sim time, desired/actual joints and desired/actual `<limb>_gripper` positions
        (desired ones by forward kinematics of the desired joints with manip_learning_ros.robot.kinematics).
        """
        if int(record_every) < 1:
            raise ValueError(f'record_every must be >= 1, got {record_every}')
        self.start_trajectory(limb, names, times, positions, velocities, **kwargs)
        ts, qd, qa, pa = [], [], [], []
        while self._traj[limb] is not None:
            self.step()
            st = self._status[limb]
            if self._step_count % record_every == 0 and st.actual is not None and st.time >= 0:
                ts.append(self.sim_time)
                qd.append(st.desired)
                qa.append(st.actual)
                pa.append(self.endpoint_state(limb)[0])
        arm = self._fk_arm(limb)
        pd = arm.fk_positions(np.array(qd)) if qd else np.zeros((0, 3))
        return self._status[limb], Tracking(np.array(ts), np.array(qd).reshape(-1, 7), np.array(qa).reshape(-1, 7),
                                            np.asarray(pd).reshape(-1, 3), np.array(pa).reshape(-1, 3))

    def _fk_arm(self, limb):
        if limb not in self._fk_arms:
            from manip_learning_ros.robot.kinematics import BaxterArm
            self._fk_arms[limb] = BaxterArm(limb)
        return self._fk_arms[limb]

    # ------------------------------------------------------------------ gripper
    def command_gripper(self, limb, position, max_force=None):
        """Command the opening 0 (closed) .. 100 % (open); max_force in N (default: URDF effort 20 N)."""
        self._check_limb(limb)
        pos = self._finite(position, (), 'gripper position')
        if not 0.0 <= pos <= 100.0:
            raise ValueError(f'gripper position must be in [0, 100] %, got {float(pos)}')
        force = GRIPPER_EFFORT if max_force is None else float(self._finite(max_force, (), 'gripper max_force'))
        if not 0.0 < force <= GRIPPER_EFFORT:
            raise ValueError(f'gripper max_force must be in (0, {GRIPPER_EFFORT}] N, got {force}')
        g = self._gripper[limb]
        if pos > self.gripper_state(limb)['position'] + 1.0 and g['constraint'] is not None:
            self._release(limb)
        g['command'], g['max_force'] = float(pos), force

    def gripper_state(self, limb):
        """dict: position (% opening), command, gripping, missed, force (N on the fingers), object, attached."""
        self._check_limb(limb)
        g = self._gripper[limb]
        ql, qr = (pb.getJointState(self.robot, j, physicsClientId=self.client)[0] for j in self._finger_idx[limb])
        position = 100.0 * (ql - qr) / (2 * GRIPPER_STROKE)
        obj, force = self._finger_contact(limb)
        return {'position': float(position), 'command': g['command'], 'gripping': g['gripping'],
                'missed': bool(g['command'] < 1.0 and position < 2.0 and obj is None),
                'force': force, 'object': g['object'] if g['gripping'] else (obj[0] if obj else None),
                'attached': g['constraint'] is not None}

    def _finger_contact(self, limb):
        """(name of the body both fingers touch or None, summed normal force on the fingers)."""
        left, right = self._finger_links[limb]
        touched = [set(), set()]
        force = 0.0
        for c in self._contacts_now:
            for k, links in enumerate((left, right)):
                if c[3] in links:
                    touched[k].add((c[2], c[4]))
                    force += c[9]
        common = touched[0] & touched[1]
        if not common:
            return None, force
        body, link = sorted(common)[0]
        return (self.scene.body_name(body) or str(body), link), force

    def _apply_gripper(self, limb):
        g = self._gripper[limb]
        target = GRIPPER_STROKE * g['command'] / 100.0
        rate = 0.1 * self.time_step  # 0.1 m/s finger speed
        g['setpoint'] += min(max(target - g['setpoint'], -rate), rate)
        if g.get('sent') == (g['setpoint'], g['max_force']):
            return  # the motors keep their last command
        g['sent'] = (g['setpoint'], g['max_force'])
        pb.setJointMotorControlArray(self.robot, self._finger_idx[limb], pb.POSITION_CONTROL,
                                     targetPositions=[g['setpoint'], -g['setpoint']],
                                     forces=[g['max_force']] * 2, physicsClientId=self.client)

    def _update_grip(self, limb):
        g = self._gripper[limb]
        if g['constraint'] is None and g['command'] >= 100.0:  # fully open and holding nothing
            g['gripping'], g['object'] = False, None
            return
        ql, qr = (pb.getJointState(self.robot, j, physicsClientId=self.client)[0] for j in self._finger_idx[limb])
        opening = (ql - qr) / 2
        contact, _ = self._finger_contact(limb)
        closing_blocked = g['command'] / 100.0 * GRIPPER_STROKE < opening - 0.001
        g['gripping'] = bool(closing_blocked and contact is not None) or (g['constraint'] is not None)
        if contact is not None and g['gripping']:
            g['object'] = contact[0]
        if g['gripping'] and g['constraint'] is None and contact is not None:
            obj = self.scene.objects.get(contact[0])
            if obj is not None and obj.can_attach(contact[1]):
                self._attach(limb, obj, contact[1])
        if not g['gripping']:
            g['object'] = None

    def _com_frame(self, body, link):
        if link == -1:
            return pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        s = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self.client)
        return s[0], s[1]

    def _attach(self, limb, obj, link):
        """Grasp constraint between the gripper base and the gripped object link (fixed or point)."""
        ppos, porn = self._com_frame(self.robot, self._gripper_base[limb])
        cpos, corn = self._com_frame(obj.body_id, link)
        inv_p = pb.invertTransform(ppos, porn)
        inv_c = pb.invertTransform(cpos, corn)
        if obj.attach == 'fixed':
            rel_pos, rel_orn = pb.multiplyTransforms(inv_p[0], inv_p[1], cpos, corn)
            cid = pb.createConstraint(self.robot, self._gripper_base[limb], obj.body_id, link, pb.JOINT_FIXED,
                                      [0, 0, 0], rel_pos, [0, 0, 0], rel_orn, [0, 0, 0, 1],
                                      physicsClientId=self.client)
        else:
            tips = [pb.getLinkState(self.robot, min(links), computeForwardKinematics=True,
                                    physicsClientId=self.client)[4] for links in self._finger_links[limb]]
            point = (np.array(tips[0]) + np.array(tips[1])) / 2
            in_parent = pb.multiplyTransforms(inv_p[0], inv_p[1], point.tolist(), [0, 0, 0, 1])[0]
            in_child = pb.multiplyTransforms(inv_c[0], inv_c[1], point.tolist(), [0, 0, 0, 1])[0]
            cid = pb.createConstraint(self.robot, self._gripper_base[limb], obj.body_id, link, pb.JOINT_POINT2POINT,
                                      [0, 0, 0], in_parent, in_child, physicsClientId=self.client)
        pb.changeConstraint(cid, maxForce=300.0, physicsClientId=self.client)
        self._gripper[limb]['constraint'] = cid
        self._gripper[limb]['object'] = obj.name

    def _release(self, limb):
        g = self._gripper[limb]
        if g['constraint'] is not None:
            pb.removeConstraint(g['constraint'], physicsClientId=self.client)
        g['constraint'] = None
        g['gripping'] = False
        g['object'] = None

    def _release_all(self):
        if getattr(self, '_gripper', None):
            for limb in LIMBS:
                self._release(limb)

    # ------------------------------------------------------------------ stepping / contacts
    def step(self, n=1):
        """Advance the physics by n time steps: commands, trajectories, gripper, contacts, grip detection."""
        n = int(n)
        if n < 0:
            raise ValueError(f'step count must be >= 0, got {n}')
        for _ in range(n):
            for limb in LIMBS:
                if self._traj[limb] is not None:
                    self._apply_trajectory(limb)
                else:
                    self._apply_command(limb)
                self._apply_gripper(limb)
            if self.gravity:
                self._apply_gravity_compensation()
            pb.stepSimulation(physicsClientId=self.client)
            self._step_count += 1
            self.sim_time = self._step_count * self.time_step
            self._record_contacts()
            for limb in LIMBS:
                if self._traj[limb] is not None:
                    self._check_trajectory(limb)
                self._update_grip(limb)

    def run(self, seconds):
        """Step for the given sim time (rounded to whole steps)."""
        self.step(int(round(float(seconds) / self.time_step)))

    def _record_contacts(self):
        points = pb.getContactPoints(bodyA=self.robot, physicsClientId=self.client)
        self._contacts_now = [c for c in points if c[3] in self._limb_of_link and c[2] != self.robot]
        agg = {}
        for c in self._contacts_now:
            key = (c[3], c[2], c[4])
            if key not in agg:
                agg[key] = [0.0, c[6], -1.0]
            agg[key][0] += c[9]
            if c[9] > agg[key][2]:
                agg[key][1], agg[key][2] = c[6], c[9]
        for (link, body, blink), (force, pos, _) in agg.items():
            obj = self.scene.object_by_body(body)
            name = self.scene.body_name(body) or f'body{body}'
            olink = obj.link_names.get(blink, str(blink)) if obj is not None else ''
            self.contacts.append(ContactEvent(self.sim_time, self._limb_of_link[link], self._link_name[link], name,
                                              olink, np.array(pos), float(force)))

    def contact_events(self, since=None, objects=None, min_force=0.0):
        """Logged contacts (ContactEvent list), optionally after sim time `since`, with objects in `objects`
        (names; 'table' and 'floor' included) and a normal force >= min_force."""
        out = []
        for ev in self.contacts:
            if since is not None and ev.time <= since:
                continue
            if objects is not None and ev.object_name not in objects:
                continue
            if ev.normal_force < min_force:
                continue
            out.append(ev)
        return out

    def clear_contacts(self):
        """Empty the contact log."""
        self.contacts.clear()

    # ------------------------------------------------------------------ scene access
    def task_context(self, position_std=None, yaw_std=None, seed=None):
        """Perceived object poses with optional seeded Gaussian noise (see scenes.Scene.task_context)."""
        return self.scene.task_context(position_std, yaw_std, seed)

    def object_pose(self, name):
        """True pose (position, quaternion xyzw) of a scene object."""
        return self.scene.object_pose(name)

    def set_object_pose(self, name, position, quaternion):
        """Move a scene object (see scenes.Scene.set_object_pose); a grasp on it is released."""
        for limb in LIMBS:
            if self._gripper[limb]['object'] == name:
                self._release(limb)
        self.scene.set_object_pose(name, position, quaternion)

    def obstacle_spheres(self, margin=0.0):
        """Obstacles as spheres {name: (centre, radius + margin)} (see scenes.Scene.obstacle_spheres)."""
        return self.scene.obstacle_spheres(margin)

    def door_angle(self, name='microwave'):
        """Angle of the microwave's door_hinge (0 = closed)."""
        return self.scene.joint_position(name, 'door_hinge')
