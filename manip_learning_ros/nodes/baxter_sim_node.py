"""baxter_sim: the PyBullet Baxter behind the Baxter SDK's topic names (baxter_interface semantics).

Publishes /robot/joint_states (100 Hz of sim time), /clock, gripper states, contact events and the
perceived task context (each obstacle object as its sphere cover: `obstacle_cover_spheres` ObstacleSphere
entries with the object's name, ObstacleSphere.msg); takes JointCommand and gripper commands per limb and a joint-trajectory action
per limb; resets or switches scenes and moves objects by service. The physics runs in its own thread at
`real_time_factor` times real time (0: as fast as the machine allows).

A trajectory goal ends with the simulator's code and reason: a JointCommand, a newer goal or a scene reset
abort it with PREEMPTED. A goal is cancelled when its client goes away: when the heartbeat its client
publishes (ros/trajectory_client.py) stops for HEARTBEAT_TIMEOUT s, or when no client of the action is left
on the graph.
"""
import ctypes
import ctypes.util
import os
import threading
import time

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint
from unique_identifier_msgs.msg import UUID
from visualization_msgs.msg import MarkerArray

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_msgs.msg import (ContactEvent, ContactEvents, GripperCommand, GripperState, JointCommand,
                                     ObstacleSphere, TaskContext)
from manip_learning_msgs.srv import ResetScene, SetObjectPose
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.baxter_simulation import BaxterSimulation
from manip_learning_ros.robot.joint_interface import LIMBS, TrajectoryRejected
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import LATCHED, Status, declare, serve, setter, spin, subscribe
from manip_learning_ros.ros.trajectory_client import HEARTBEAT_TIMEOUT, action_name, heartbeat_topic

TOPIC_PREFIX = '/robot'


class BaxterSimNode(Node):
    def __init__(self):
        super().__init__('baxter_sim')
        # scene, real_time_factor, the perception noise and obstacle_margin can be set at runtime (setting
        # scene loads it, as ~/reset_scene does); the others are read-only
        self.scene_name = declare(self, 'scene', 'table_bowl', 'scene in config/scenes/ (name or YAML path); '
                                  'setting it loads the scene', on_change=self.load_scene)
        gui = declare(self, 'gui', False, 'open the pybullet GUI window (without an X display: DIRECT, warned)')
        seed = declare(self, 'seed', 0, 'seed of the perception noise', 0, 2 ** 31 - 1)
        physics_rate = declare(self, 'physics_rate', 300.0, 'physics steps per second of sim time (a multiple of '
                               'publish_rate)', 240.0, 2000.0)
        publish_rate = declare(self, 'publish_rate', 100.0, 'joint-state rate in Hz of sim time', 1.0, 500.0)
        timeout = declare(self, 'command_timeout', 0.2, 'a limb without command for this long holds (s)',
                          0.01, 10.0)
        self.rtf = declare(self, 'real_time_factor', 1.0, 'sim seconds per wall second; 0 = as fast as possible',
                           0.0, 1000.0, on_change=self.set_real_time_factor)
        self.rtf_changed = False
        context_rate = declare(self, 'task_context_rate', 10.0, 'task-context rate in Hz of sim time', 0.1, 100.0)
        self.position_std = declare(self, 'perception_position_std', 0.0, 'perception noise on positions (m)',
                                    0.0, 0.1, on_change=setter(self, 'position_std'))
        self.yaw_std = declare(self, 'perception_yaw_std', 0.0, 'perception noise on yaw (rad)', 0.0, 0.5,
                               on_change=setter(self, 'yaw_std'))
        self.obstacle_margin = declare(self, 'obstacle_margin', 0.005, 'safety distance added to the obstacle '
                                       'spheres d_k (m); the MPC keeps the body spheres of the arm, fingers included, out of '
                                       'them', 0.0, 0.5,
                                       on_change=setter(self, 'obstacle_margin'))
        self.cover_spheres = declare(self, 'obstacle_cover_spheres', 4, 'spheres per obstacle object on '
                                     '/perception/task_context (its sphere cover, all with the object\'s name; '
                                     '1: one sphere around it)', 1, 8, on_change=setter(self, 'cover_spheres'))
        self.status = Status(self)
        if gui and not x_display_available():
            self.status.report('warn', f"gui: no X display can be opened (DISPLAY={os.environ.get('DISPLAY', '')!r}): "
                               'simulating without the window (pybullet DIRECT)')
            gui = False
        self.lock = threading.RLock()
        self.sim = BaxterSimulation(scene=self.scene_name, gui=gui, time_step=1.0 / physics_rate, seed=seed,
                                    command_timeout=timeout)
        self.arms = {limb: BaxterArm(limb) for limb in LIMBS}
        self.steps_per_publish = max(1, int(round(physics_rate / publish_rate)))
        if abs(self.steps_per_publish * publish_rate - physics_rate) > 1e-6:
            self.get_logger().warning(f'physics_rate {physics_rate} is not a multiple of publish_rate {publish_rate}: '
                                      f'publishing at {physics_rate / self.steps_per_publish:.1f} Hz')
        self.publishes_per_context = max(1, int(round(publish_rate / context_rate)))

        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.joint_pub = self.create_publisher(JointState, f'{TOPIC_PREFIX}/joint_states', 10)
        self.contact_pub = self.create_publisher(ContactEvents, f'{TOPIC_PREFIX}/contacts', 50)
        self.context_pub = self.create_publisher(TaskContext, '/perception/task_context', 10)
        self.scene_marker_pub = self.create_publisher(MarkerArray, '/visualization/scene', LATCHED)
        self.gripper_pubs = {limb: self.create_publisher(
            GripperState, f'{TOPIC_PREFIX}/end_effector/{limb}_gripper/state', 10) for limb in LIMBS}
        group = ReentrantCallbackGroup()
        self.heartbeats = {}  # UUID bytes of a running goal -> wall time of its client's last heartbeat (or None)
        for limb in LIMBS:
            subscribe(self, UUID, heartbeat_topic(limb), self.on_heartbeat, 50)
            subscribe(self, JointCommand, f'{TOPIC_PREFIX}/limb/{limb}/joint_command',
                      lambda msg, limb=limb: self.on_joint_command(limb, msg), 10)
            subscribe(self, GripperCommand, f'{TOPIC_PREFIX}/end_effector/{limb}_gripper/command',
                      lambda msg, limb=limb: self.on_gripper_command(limb, msg), 10)
            ActionServer(self, ExecuteJointTrajectory, action_name(limb),
                         execute_callback=lambda handle, limb=limb: self.execute(limb, handle),
                         goal_callback=lambda _goal: GoalResponse.ACCEPT,
                         cancel_callback=lambda _handle: CancelResponse.ACCEPT, callback_group=group)
        serve(self, ResetScene, '~/reset_scene', self.on_reset_scene)
        serve(self, SetObjectPose, '~/set_object_pose', self.on_set_object_pose)
        self.running = True
        self.thread = threading.Thread(target=self.physics_loop, daemon=True)
        self.thread.start()
        self.status.report('ok', f'simulating scene {self.sim.scene.name}', physics_rate=physics_rate,
                           real_time_factor=self.rtf)

    # ---------------------------------------------------------------- physics thread
    def set_real_time_factor(self, value):
        # under the lock, so the physics loop paces with the factor and the anchor taken together: set while
        # it was between its check and its sleep, the new factor met the old anchor, and a lower one slept
        # (1 - new / old) x the sim time since the anchor (test_ch2_nodes, 3 -> 1: a goal got no feedback)
        with self.lock:
            self.rtf, self.rtf_changed = value, True

    def physics_loop(self):
        wall0, sim0, count = time.monotonic(), self.sim.sim_time, 0
        while self.running and self.context.ok():
            with self.lock:
                self.sim.step(self.steps_per_publish)
                t = self.sim.sim_time
                if self.rtf_changed:  # pace the new factor from here
                    wall0, sim0, self.rtf_changed = time.monotonic(), t, False
                rtf = self.rtf
                try:
                    self.publish_state(context=count % self.publishes_per_context == 0)
                except Exception as exc:  # noqa: BLE001 - a publishing bug must not stop the physics
                    if not self.context.ok():
                        break  # shutting down: the publishers are gone
                    self.get_logger().error(f'publishing the sim state failed: {exc!r}', throttle_duration_sec=5.0)
            count += 1
            if rtf > 0:
                delay = wall0 + (t - sim0) / rtf - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -1.0:  # fell behind (machine busy): do not try to catch up in a burst
                    wall0, sim0 = time.monotonic(), t
            else:
                time.sleep(0)

    def publish_state(self, context):
        stamp = cv.sec_to_time(self.sim.sim_time)
        self.clock_pub.publish(Clock(clock=stamp))
        js = self.sim.joint_state()
        msg = JointState(name=js['name'], position=js['position'].tolist(), velocity=js['velocity'].tolist(),
                         effort=js['effort'].tolist())
        msg.header.stamp = stamp
        self.joint_pub.publish(msg)
        for limb in LIMBS:
            g = self.sim.gripper_state(limb)
            state = GripperState(position=g['position'], gripping=bool(g['gripping']),
                                 moving=bool(abs(g['command'] - g['position']) > 2.0 and not g['gripping']),
                                 gripped_object=(g['object'] or '') if g['gripping'] else '')
            state.header.stamp = stamp
            self.gripper_pubs[limb].publish(state)
        if self.sim.contacts:
            events = ContactEvents()
            events.header.stamp = stamp
            for ev in self.sim.contacts:
                events.events.append(ContactEvent(stamp=cv.sec_to_time(ev.time), robot_link=ev.robot_link,
                                                  object_name=ev.object_name, object_link=ev.object_link,
                                                  position=cv.array_to_point(ev.position),
                                                  normal_force=ev.normal_force))
            self.sim.clear_contacts()
            self.contact_pub.publish(events)
        if context:
            ctx = self.sim.task_context(self.position_std, self.yaw_std)
            covers = self.sim.obstacle_covers(self.cover_spheres, self.obstacle_margin)
            self.context_pub.publish(self.task_context_msg(stamp, ctx, covers))
            self.scene_marker_pub.publish(cv.scene_markers(ctx['table'], covers))

    def task_context_msg(self, stamp, ctx, covers):
        msg = TaskContext()
        msg.header.stamp = stamp
        msg.header.frame_id = 'base'
        table = ctx['table']
        if table:
            msg.table_border_left = cv.array_to_point([0.0, table['y_left'], 0.0])
            msg.table_border_right = cv.array_to_point([0.0, table['y_right'], 0.0])
            msg.table_surface = cv.array_to_point([0.0, 0.0, table['surface_z']])
        for name, cover in covers.items():   # every sphere of an object's cover carries its name
            msg.obstacles += [ObstacleSphere(name=name, center=cv.array_to_point(c), radius=r) for c, r in cover]
        for name, obj in ctx['objects'].items():
            msg.object_names.append(name)
            msg.object_poses.append(cv.arrays_to_pose(obj['position'], obj['orientation']))
            link = obj.get('grasp_link')
            if link:
                msg.object_names.append(f"{name}/{link['name']}")
                msg.object_poses.append(cv.arrays_to_pose(link['position'], yaw_quaternion(link['yaw'])))
            for joint, value in obj.get('joints', {}).items():
                msg.object_joint_names.append(f'{name}/{joint}')
                msg.object_joint_positions.append(float(value))
        return msg

    # ---------------------------------------------------------------- commands
    def on_joint_command(self, limb, msg):
        with self.lock:
            self.sim.set_joint_command(limb, msg.mode, list(msg.names), list(msg.command))

    def on_gripper_command(self, limb, msg):
        with self.lock:
            self.sim.command_gripper(limb, msg.position, msg.force if msg.force > 0 else None)

    def on_heartbeat(self, msg):
        key = bytes(msg.uuid)
        if key in self.heartbeats:  # only running goals: the dict stays as small as the number of goals
            self.heartbeats[key] = time.monotonic()

    def client_gone(self, limb, handle):
        """Why the goal's client is gone (its heartbeat stopped, or no client of the action is left), or None."""
        key = bytes(handle.goal_id.uuid)
        beat = self.heartbeats.get(key)
        if beat is not None and time.monotonic() - beat > HEARTBEAT_TIMEOUT:
            return f'canceled: no heartbeat from its client for {HEARTBEAT_TIMEOUT:.0f} s'
        if self.count_subscribers(f'{action_name(limb)}/_action/feedback') == 0:
            return 'canceled: its client left the graph'
        return None

    def execute(self, limb, handle):
        """FollowJointTrajectory-like execution: validate, track, feed back, honour cancellation; the goal
        ends with the simulator's status (code and reason) and is cancelled when its client goes away."""
        result = ExecuteJointTrajectory.Result()
        try:
            names, times, positions, velocities = cv.joint_trajectory_to_arrays(handle.request.trajectory)
            goal = handle.request
            with self.lock:
                self.sim.start_trajectory(
                    limb, names, times, positions, velocities,
                    goal_tolerance=goal.goal_tolerance if goal.goal_tolerance > 0 else 0.02,
                    goal_time_tolerance=goal.goal_time_tolerance if goal.goal_time_tolerance > 0 else 1.0,
                    gripper=(goal.gripper_times, goal.gripper_positions))
                st = self.sim.trajectory_status(limb)  # updated in place until the goal ends, however it ends
        except TrajectoryRejected as exc:
            return self.abort(handle, result, exc.error_code, str(exc))
        except ValueError as exc:
            return self.abort(handle, result, ExecuteJointTrajectory.Result.INVALID_GOAL, str(exc))
        arm, errors, checked = self.arms[limb], [], time.monotonic()
        self.heartbeats.setdefault(bytes(handle.goal_id.uuid), None)
        try:
            while True:
                gone = None
                if time.monotonic() - checked > 0.5:
                    gone, checked = self.client_gone(limb, handle), time.monotonic()
                with self.lock:
                    if not st.done and (handle.is_cancel_requested or gone):
                        self.sim.cancel_trajectory(limb, gone or 'canceled')
                    if st.desired is not None and st.actual is not None and not st.done:
                        errors.append(np.linalg.norm(arm.fk_position(st.desired) - arm.fk_position(st.actual)))
                        handle.publish_feedback(self.feedback(st))
                    if st.done:
                        break
                time.sleep(0.01)
        finally:
            self.heartbeats.pop(bytes(handle.goal_id.uuid), None)
        result.error_code, result.error_string = int(st.error_code), st.error_string
        result.rms_error = float(np.sqrt(np.mean(np.square(errors)))) if errors else 0.0
        if st.state == 'succeeded':
            handle.succeed()
        elif handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        if st.state != 'succeeded':
            self.status.report('warn', f'{limb} trajectory goal ended {st.state}: {st.error_string}')
        return result

    def feedback(self, st):
        fb = ExecuteJointTrajectory.Feedback(joint_names=list(st.joint_names))
        fb.header.stamp = cv.sec_to_time(self.sim.sim_time)
        fb.desired = JointTrajectoryPoint(positions=np.asarray(st.desired).tolist())
        fb.actual = JointTrajectoryPoint(positions=np.asarray(st.actual).tolist())
        fb.error = JointTrajectoryPoint(positions=(np.asarray(st.desired) - np.asarray(st.actual)).tolist())
        return fb

    def abort(self, handle, result, code, reason):
        self.status.report('warn', f'trajectory goal rejected: {reason}')
        result.error_code, result.error_string = int(code), reason
        handle.abort()
        return result

    # ---------------------------------------------------------------- services
    def load_scene(self, scene):
        """Load a scene (the scene parameter's on_change): ValueError when it cannot be loaded. A scene that
        fails to load leaves the current one simulated and perceived (load_scene builds the new scene before
        it removes the old one)."""
        try:
            with self.lock:
                self.sim.load_scene(scene)
        except (ValueError, OSError) as exc:
            raise ValueError(f'cannot load scene {scene!r}: {exc}') from exc
        self.scene_name = scene

    def on_reset_scene(self, request, response):
        """Reset the current scene, or switch to request.scene, which becomes the scene parameter."""
        if request.scene:
            result = self.set_parameters([Parameter('scene', Parameter.Type.STRING, request.scene)])[0]
            if not result.successful:
                raise ValueError(result.reason)
        else:
            self.load_scene(self.scene_name)
        response.success, response.message = True, f'scene {self.sim.scene.name} reset'
        self.status.report('ok', response.message)
        return response

    def on_set_object_pose(self, request, response):
        position, quaternion = cv.pose_to_arrays(request.pose)
        with self.lock:
            self.sim.set_object_pose(request.name, position, quaternion)
        response.success, response.message = True, f'{request.name} moved'
        return response

    def close(self):
        self.running = False
        self.thread.join(timeout=2.0)
        with self.lock:
            self.sim.close()


def x_display_available():
    """Whether the X display of $DISPLAY can be opened: pybullet's GUI mode ends the process ('cannot connect
    to X server') when it cannot."""
    if not os.environ.get('DISPLAY'):
        return False
    try:
        xlib = ctypes.CDLL(ctypes.util.find_library('X11') or 'libX11.so.6')
    except OSError:
        return False  # no Xlib: pybullet's GUI could not open a window either
    xlib.XOpenDisplay.restype = ctypes.c_void_p
    display = xlib.XOpenDisplay(None)
    if display:
        xlib.XCloseDisplay(ctypes.c_void_p(display))
    return bool(display)


def yaw_quaternion(yaw):
    return np.array([0.0, 0.0, np.sin(yaw / 2.0), np.cos(yaw / 2.0)])


def main(args=None):
    spin(BaxterSimNode, args, threads=4)


if __name__ == '__main__':
    main()
