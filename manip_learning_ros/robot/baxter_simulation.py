"""PyBullet stand-in for the Baxter joint interface (baxter_interface / baxter_core_msgs semantics), ROS-free.

The class is step-based: a ROS node calls `step()` from a timer and maps its topics/actions onto
`set_joint_command`, `command_gripper`, `start_trajectory` / `trajectory_status` / `cancel_trajectory`,
`joint_state`, `gripper_state`, `endpoint_state`, `contact_events` and `task_context`.

`BaxterSimulation` loads the robot and composes the collaborators of one physics step, each in its module:
- `joint_interface`: limb/joint names, JointCommand modes, control_msgs error codes and the input checks
  (out-of-range commands and trajectories are rejected with a reason, never clamped);
- `joint_control`: each arm's motors (`ArmController`: the command modes, holding after the 0.2 s command
  timeout) and the gravity compensation of both arms;
- `trajectories`: validation and interpolation of FollowJointTrajectory goals, path and goal tolerances;
- `grasping`: the electric grippers and their grasp constraints;
- `contacts`: the log of robot-scene contacts;
- `scenes`: the objects, the table and the perceived task context.

Robot model (documented here because the real robot and the URDF leave it open): example-robot-data's
baxter.urdf, fixed base, URDF root `base` = pybullet world origin, so poses agree with
manip_learning_ros.robot.kinematics (frame `left_gripper`). pybullet loads the .DAE meshes itself (its
Collada importer): the torso and pedestal collision meshes become convex hulls, the arm links collide
through the URDF's primitive cylinders/boxes, so no collision shape had to be rebuilt. Self-collision is
off (pybullet default for one multibody): arm-arm and arm-torso contacts are not simulated. With the
gravity compensation, the neutral pose holds to 1e-15 rad and a smooth 3 s trajectory is tracked with a
gripper-path RMS error below 1 mm.
"""
import numpy as np
import pybullet as pb

from manip_learning_ros.paths import baxter_simulation_urdf_path
from manip_learning_ros.robot.contacts import ContactLog
from manip_learning_ros.robot.grasping import Gripper
from manip_learning_ros.robot.joint_control import ArmController, GravityCompensation
from manip_learning_ros.robot.joint_interface import (ARM_JOINTS, GRIPPER_JOINTS, GRIPPER_STROKE, LIMBS,
                                                      PREEMPTED, SUCCESSFUL, JointLimits, check_limb)
from manip_learning_ros.robot.scenes import Scene, load_scene_spec
from manip_learning_ros.robot.trajectories import Tracking, TrajectoryStatus, plan_trajectory

HOME = np.array([0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0])  # rad, both arms' posture after reset


class BaxterSimulation:
    """Baxter in pybullet: joint states, JointCommand, trajectories, grippers, contacts and scenes.

    scene: shipped name, YAML path or dict (see scenes.load_scene_spec); time_step in s (<= 1/240);
    seed of the perception noise; command_timeout in s of sim time; speed_ratio of POSITION_MODE (fraction
    of the URDF velocity limits); gravity on/off; pybullet motor position/velocity gains. limbs: the arms
    simulated (default both); without one, that arm (joints at HOME, fingers open) and the head are welded
    (paths.weld_joints): the multibody loses those 12 degrees of freedom, and with the fixed base they never
    moved the other arm, so one arm's episodes run the same in less time (README, chapter 4). Per simulated
    limb, `joint_names[limb]` (7,) and the URDF limits `lower`, `upper` (7,) rad, `velocity_limits` (7,)
    rad/s, `effort_limits` (7,) N m.
    """

    def __init__(self, scene='empty', gui=False, time_step=1.0 / 240.0, seed=0, command_timeout=0.2,
                 speed_ratio=0.3, gravity=True, position_gain=0.6, velocity_gain=1.0,
                 scene_overrides=None, limbs=LIMBS):
        if not (0 < time_step <= 1.0 / 240.0):
            raise ValueError(f'time_step must be in (0, 1/240] s, got {time_step}')
        if not (command_timeout > 0 and 0 < speed_ratio <= 1.0):
            raise ValueError('command_timeout must be > 0 and speed_ratio in (0, 1]')
        self.time_step, self.command_timeout, self.speed_ratio = float(time_step), float(command_timeout), \
            float(speed_ratio)
        self.seed = seed
        if not limbs or any(limb not in LIMBS for limb in limbs):
            raise ValueError(f'limbs must be a non-empty subset of {LIMBS}, got {limbs}')
        self.limbs = tuple(limb for limb in LIMBS if limb in limbs)
        welded = {}
        for limb in [limb for limb in LIMBS if limb not in self.limbs]:
            welded.update(zip(ARM_JOINTS[limb], HOME.tolist()))
            welded.update(zip(GRIPPER_JOINTS[limb], (GRIPPER_STROKE, -GRIPPER_STROKE)))
        if welded:
            welded['head_pan'] = 0.0
        self.gravity = bool(gravity)
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        c = self.client
        pb.setTimeStep(self.time_step, physicsClientId=c)
        pb.setGravity(0, 0, -9.81 if gravity else 0.0, physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self.robot = pb.loadURDF(baxter_simulation_urdf_path(welded=welded, visuals=gui), useFixedBase=True,
                                 flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        self._joint_index, self._link_index, self._link_name = {}, {}, {}
        info = {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=c)):
            info[j] = pb.getJointInfo(self.robot, j, physicsClientId=c)
            name, link = info[j][1].decode(), info[j][12].decode()
            self._joint_index[name], self._link_index[link], self._link_name[j] = j, j, link
        self._movable = [j for j, inf in info.items() if inf[2] != pb.JOINT_FIXED]
        self._max_force = {j: info[j][10] for j in self._movable}
        self.limits = {}
        for limb in self.limbs:
            urdf = np.array([info[self._joint_index[n]][8:12] for n in ARM_JOINTS[limb]])  # lower, upper, effort, vmax
            self.limits[limb] = JointLimits(limb, list(ARM_JOINTS[limb]), urdf[:, 0], urdf[:, 1], urdf[:, 3],
                                            urdf[:, 2])
        self.joint_names = {limb: self.limits[limb].names for limb in self.limbs}
        self.lower = {limb: self.limits[limb].lower for limb in self.limbs}
        self.upper = {limb: self.limits[limb].upper for limb in self.limbs}
        self.velocity_limits = {limb: self.limits[limb].velocity for limb in self.limbs}
        self.effort_limits = {limb: self.limits[limb].effort for limb in self.limbs}
        self._idx = {limb: [self._joint_index[n] for n in ARM_JOINTS[limb]] for limb in self.limbs}
        self._gravity = GravityCompensation(c, self.robot, sum((self._idx[limb] for limb in self.limbs), []),
                                            self._movable)
        self._arm_rows = {limb: [self._movable.index(j) for j in self._idx[limb]] for limb in self.limbs}
        self._q_movable = None  # positions of the movable joints read after the last step (None: not since reset)
        self._arms = {limb: ArmController(c, self.robot, self._idx[limb], self.limits[limb], self.time_step,
                                          self.command_timeout, self.speed_ratio, position_gain, velocity_gain)
                      for limb in self.limbs}
        self._finger_idx = {limb: [self._joint_index[n] for n in GRIPPER_JOINTS[limb]] for limb in self.limbs}
        self._finger_rows = {limb: [self._movable.index(j) for j in self._finger_idx[limb]] for limb in self.limbs}
        self._gripper_frame = {limb: self._link_index[f'{limb}_gripper'] for limb in self.limbs}
        prefix = {'left': 'l_gripper_', 'right': 'r_gripper_'}
        self._grippers = {limb: Gripper(c, self.robot, self._finger_idx[limb], tuple(
            {self._link_index[prefix[limb] + f'{side}_finger'], self._link_index[prefix[limb] + f'{side}_finger_tip']}
            for side in 'lr'), self._link_index[f'{limb}_gripper_base_link'], self.time_step) for limb in self.limbs}
        limb_of_link = {}
        for j, link in self._link_name.items():
            for limb in LIMBS:  # a welded arm is still touched by what it touches
                if link.startswith((f'{limb}_', prefix[limb])) and link not in (
                        f'{limb}_arm_mount', f'{limb}_torso_itb'):
                    limb_of_link[j] = limb
        self._contacts = ContactLog(c, self.robot, limb_of_link, self._link_name)
        self._home = {limb: HOME.copy() for limb in self.limbs}
        self._fk_arms = {}
        self._goal_counter = 0  # goal ids stay unique over resets
        self._traj = {limb: None for limb in self.limbs}
        self.scene = None
        self._loaded_state = None  # pybullet snapshot of the physics just after the scene was loaded
        self.load_scene(scene, overrides=scene_overrides)

    def _check_limb(self, limb):
        check_limb(limb)
        if limb not in self.limbs:
            raise ValueError(f'limb {limb!r} is welded in this simulation (limbs={self.limbs})')

    # ------------------------------------------------------------------ lifecycle / scenes
    def close(self):
        """Disconnect the pybullet client."""
        if self.client is not None:
            pb.disconnect(physicsClientId=self.client)
            self.client = None

    def load_scene(self, scene, overrides=None):
        """Replace the scene (shipped name, YAML path or dict; see scenes.load_scene_spec) and reset. The new
        scene is built before the current one is removed: one that fails (ValueError) leaves it in place."""
        new = Scene(load_scene_spec(scene, overrides), self.client)
        self._release_all()
        if self.scene is not None:
            self.scene.remove()
        self.scene = new
        self.scene.set_seed(self.seed)
        if self._loaded_state is not None:
            pb.removeState(self._loaded_state, physicsClientId=self.client)
            self._loaded_state = None
        self.reset()
        self._loaded_state = pb.saveState(physicsClientId=self.client)

    def reset(self, arm_positions=None):
        """Reset time, robot (arms at `arm_positions` {limb: (7,) rad} or the home posture, grippers open),
        scene objects, commands, trajectories, grasps and the contact log. An active goal ends aborted
        (PREEMPTED, 'aborted by a scene reset'). The physics starts from its snapshot taken when the scene was
        loaded (pybullet's contact caches included), so that what runs after a reset does not depend on what
        ran before it: without it, the same episode after other ones differed in its costs by up to 4e-14."""
        for limb in self.limbs:
            if self._traj[limb] is not None:
                self._end_goal(limb, 'aborted', PREEMPTED, 'aborted by a scene reset')
        self._release_all()
        if self._loaded_state is not None:
            pb.restoreState(self._loaded_state, physicsClientId=self.client)
        self.sim_time = 0.0
        self._step_count = 0
        self._contacts.reset()
        arm_positions = arm_positions or {}
        for limb in self.limbs:
            q = self._home[limb] if limb not in arm_positions else self.limits[limb].check_positions(
                self.joint_names[limb], arm_positions[limb], 'arm_positions')
            for j, qj in zip(self._idx[limb], q):
                pb.resetJointState(self.robot, j, float(qj), 0.0, physicsClientId=self.client)
            for j, s in zip(self._finger_idx[limb], (1.0, -1.0)):
                pb.resetJointState(self.robot, j, s * GRIPPER_STROKE, 0.0, physicsClientId=self.client)
        for j in self._movable:
            current = pb.getJointState(self.robot, j, physicsClientId=self.client)[0]
            pb.setJointMotorControl2(self.robot, j, pb.POSITION_CONTROL, targetPosition=current,
                                     force=self._max_force[j], physicsClientId=self.client)
        self._traj = {limb: None for limb in self.limbs}
        self._status = {limb: None for limb in self.limbs}
        self._gravity.reset()
        self._q_movable = None
        for limb in self.limbs:
            self._grippers[limb].reset()
            self._arms[limb].hold()
        self.scene.reset()

    # ------------------------------------------------------------------ state
    def joint_state(self):
        """All arm and gripper joints of both limbs (sensor_msgs/JointState-like dict: name (18,), position
        (18,) rad or m, velocity (18,), effort (18,) N m or N). Efforts are the motor torques (the commanded
        ones in torque mode)."""
        names, pos, vel, eff = [], [], [], []
        for limb in self.limbs:
            q, dq, tau = self._arms[limb].measured()
            names += self.joint_names[limb]
            pos += q.tolist()
            vel += dq.tolist()
            eff += list(self._arms[limb].efforts(tau))
            for name, j in zip(GRIPPER_JOINTS[limb], self._finger_idx[limb]):
                s = pb.getJointState(self.robot, j, physicsClientId=self.client)
                names.append(name)
                pos.append(s[0])
                vel.append(s[1])
                eff.append(s[3])
        return {'name': names, 'position': np.array(pos), 'velocity': np.array(vel), 'effort': np.array(eff)}

    def joint_positions(self, limb):
        """Measured joint positions (7,) rad of a limb in the order of joint_names[limb]."""
        self._check_limb(limb)
        return self._arms[limb].measured()[0]

    def endpoint_state(self, limb):
        """Pose of the `<limb>_gripper` frame in `base`: (position (3,) m, quaternion xyzw (4,))."""
        self._check_limb(limb)
        s = pb.getLinkState(self.robot, self._gripper_frame[limb], computeForwardKinematics=True,
                            physicsClientId=self.client)
        return np.array(s[4]), np.array(s[5])

    # ------------------------------------------------------------------ joint commands
    def set_joint_command(self, limb, mode, names, command):
        """baxter_core_msgs/JointCommand for one limb: mode 1..4, joint names (k,), command values (k,) in rad,
        rad/s or N m by mode.

        Joints not named keep their current target. Raises ValueError on unknown mode/names, NaN,
        length mismatch, positions outside the URDF limits, |velocity| or |torque| above the URDF limits.
        A command ends an active trajectory of the limb (aborted, PREEMPTED, 'preempted by a joint command').
        Must be repeated within command_timeout; then the limb holds the position measured at the timeout.
        """
        self._check_limb(limb)
        sel, values = self.limits[limb].check_command(mode, names, command)
        if self._traj[limb] is not None:
            self._finish(limb, 'aborted', PREEMPTED, 'preempted by a joint command')
        self._arms[limb].command(mode, sel, values, self.sim_time)

    # ------------------------------------------------------------------ trajectories
    def start_trajectory(self, limb, names, times, positions, velocities=None, start_time=None,
                         path_tolerance=None, goal_tolerance=0.02, goal_time_tolerance=1.0, gripper=None):
        """Accept a FollowJointTrajectory goal for a limb and return its goal id.

        names (k,), times (n,) time_from_start in s (strictly increasing, > 0 at the end), positions (n, k) rad,
        optional velocities (n, k) rad/s. start_time: sim time (s) at which t=0 is (default now). Tolerances in
        rad (scalar or (k,)), goal_time_tolerance in s; path_tolerance None = unchecked. gripper: None or
        (times (g,) s from t=0, openings (g,) %): the limb's gripper is commanded to each opening at its time,
        in sim time, while the goal runs (command_gripper's default force). Joints of the limb not
        named hold their position. Raises TrajectoryRejected (a ValueError with error_code) with the reason.
        Preempts an active goal (it ends aborted, PREEMPTED). The check of the interpolant is exact and O(number
        of points), so any duration is accepted quickly (a 1e5 s goal as fast as a 1 s one).
        """
        self._check_limb(limb)
        q_now, dq_now, _ = self._arms[limb].measured()
        traj = plan_trajectory(self._goal_counter + 1, self.limits[limb], names, times, positions, velocities,
                               self.sim_time, q_now, dq_now, start_time, path_tolerance, goal_tolerance,
                               goal_time_tolerance, gripper)
        if self._traj[limb] is not None:
            self._finish(limb, 'aborted', PREEMPTED, 'preempted by a new goal')
        self._goal_counter += 1
        self._traj[limb] = traj
        self._arms[limb].drop_command()
        self._status[limb] = TrajectoryStatus(traj.goal_id, 'pending' if traj.start_time > self.sim_time else 'active',
                                              SUCCESSFUL, '', list(self.joint_names[limb]))
        return traj.goal_id

    def trajectory_status(self, limb):
        """TrajectoryStatus of the limb's last goal (None if none was sent since reset)."""
        self._check_limb(limb)
        return self._status[limb]

    def cancel_trajectory(self, limb, reason='canceled'):
        """Cancel the limb's active goal (canceled, PREEMPTED, `reason`; the arm holds where it is). Returns True
        if one was active."""
        self._check_limb(limb)
        if self._traj[limb] is None:
            return False
        self._finish(limb, 'canceled', PREEMPTED, str(reason))
        return True

    def _end_goal(self, limb, state, code, text):
        """Close the limb's goal status (the object trajectory_status returned is updated in place)."""
        st = self._status[limb]
        st.state, st.error_code, st.error_string = state, code, text
        final = self._traj[limb].final
        self._traj[limb] = None
        return final

    def _finish(self, limb, state, code, text):
        final = self._end_goal(limb, state, code, text)
        if state == 'succeeded':  # keep the goal, at rest
            self._arms[limb].rest_at(final)
        else:
            self._arms[limb].hold()

    def _apply_trajectory(self, limb):
        traj, st = self._traj[limb], self._status[limb]
        t_rel = self.sim_time - traj.start_time
        q_des, dq_des = traj.sample_step(self._step_count, self.time_step)
        if t_rel < 0:
            dq_des = np.zeros(7)
        self._arms[limb].track(q_des, dq_des)
        self._arms[limb].setpoint = q_des
        for opening in traj.gripper_due(t_rel):
            self._grippers[limb].set_command(opening)
        st.state = 'active' if t_rel >= 0 else 'pending'
        st.time, st.desired = t_rel, q_des

    def _check_trajectory(self, limb, q):
        traj, st = self._traj[limb], self._status[limb]
        st.actual, st.error = q, st.desired - q
        verdict = traj.verdict(self.sim_time - traj.start_time, q, st.error)
        if verdict is not None:
            self._finish(limb, *verdict)

    def execute_trajectory(self, limb, names, times, positions, velocities=None, record_every=1, **kwargs):
        """Blocking helper: start_trajectory, step until the goal is done, return (TrajectoryStatus, Tracking).

        Tracking has sim time, desired/actual joints and desired/actual `<limb>_gripper` positions
        (desired ones by forward kinematics of the desired joints with manip_learning_ros.robot.kinematics),
        sampled every `record_every` physics steps.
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
        self._grippers[limb].set_command(position, max_force)

    def gripper_state(self, limb):
        """dict: position (% opening), command, gripping, missed, force (N on the fingers), object, attached."""
        self._check_limb(limb)
        return self._grippers[limb].state(self._contacts.now, self.scene)

    def _release_all(self):
        for gripper in self._grippers.values():
            gripper.release()

    # ------------------------------------------------------------------ stepping / contacts
    def step(self, n=1):
        """Advance the physics by n time steps: commands, trajectories, gripper, contacts, grip detection.
        The movable joints' positions are read once after each step (the trajectory checks and the next step's
        gravity compensation use them; only reset() moves the joints between steps)."""
        n = int(n)
        if n < 0:
            raise ValueError(f'step count must be >= 0, got {n}')
        c, robot, movable = self.client, self.robot, self._movable
        for _ in range(n):
            for limb in self.limbs:
                if self._traj[limb] is not None:
                    self._apply_trajectory(limb)
                else:
                    self._arms[limb].step(self.sim_time)
                self._grippers[limb].apply()
            if self.gravity:
                self._gravity.apply(self._q_movable)
            pb.stepSimulation(physicsClientId=c)
            self._step_count += 1
            self.sim_time = self._step_count * self.time_step
            q = self._q_movable = [st[0] for st in pb.getJointStates(robot, movable, physicsClientId=c)]
            self._contacts.record(self.scene, self.sim_time)
            for limb in self.limbs:
                if self._traj[limb] is not None:
                    self._check_trajectory(limb, np.array([q[k] for k in self._arm_rows[limb]]))
                self._grippers[limb].update(self._contacts.now, self.scene, [q[k] for k in self._finger_rows[limb]])

    def run(self, seconds):
        """Step for the given sim time (s, rounded to whole steps)."""
        self.step(int(round(float(seconds) / self.time_step)))

    @property
    def contacts(self):
        """The contact log: a deque of ContactEvent since the last reset or clear_contacts."""
        return self._contacts.events

    def contact_events(self, since=None, objects=None, min_force=0.0):
        """Logged contacts (ContactEvent list), optionally after sim time `since` (s), with objects in `objects`
        (names; 'table' and 'floor' included) and a normal force >= min_force (N)."""
        return self._contacts.query(since, objects, min_force)

    def clear_contacts(self):
        """Empty the contact log."""
        self._contacts.events.clear()

    # ------------------------------------------------------------------ scene access
    def task_context(self, position_std=None, yaw_std=None, seed=None):
        """Perceived object poses with optional seeded Gaussian noise (m, rad; see scenes.Scene.task_context)."""
        return self.scene.task_context(position_std, yaw_std, seed)

    def object_pose(self, name):
        """True pose (position (3,) m, quaternion xyzw (4,)) of a scene object."""
        return self.scene.object_pose(name)

    def set_object_pose(self, name, position, quaternion):
        """Move a scene object (see scenes.Scene.set_object_pose); a grasp on it is released."""
        for gripper in self._grippers.values():
            if gripper.object == name:
                gripper.release()
        self.scene.set_object_pose(name, position, quaternion)

    def obstacle_spheres(self, margin=0.0):
        """Obstacles as spheres {name: (centre (3,) m, radius + margin m)} (see scenes.Scene.obstacle_spheres)."""
        return self.scene.obstacle_spheres(margin)

    def obstacle_covers(self, n, margin=0.0):
        """Obstacles as their sphere covers {name: [(centre (3,) m, radius + margin m), ...]}: n spheres
        fitted to each object's collision shapes (scenes.Scene.obstacle_sphere_sets, what evidence_ch3
        measures with), or with n = 1, or in a scene with a body that has no cover (joints, mesh geometry),
        each object's one sphere (scenes.Scene.obstacle_spheres)."""
        if n > 1:
            try:
                return self.scene.obstacle_sphere_sets(n, margin)
            except ValueError:
                pass
        return {name: [sphere] for name, sphere in self.scene.obstacle_spheres(margin).items()}

    def door_angle(self, name='microwave'):
        """Angle (rad) of the microwave's door_hinge (0 = closed)."""
        return self.scene.joint_position(name, 'door_hinge')
