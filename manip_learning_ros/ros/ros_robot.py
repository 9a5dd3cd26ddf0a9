"""The robot as the chapter 4 planner sees it, over ROS: the subset of BaxterSimulation's interface that
episodes / spatiotemporal_roadmap use, backed by the Baxter SDK topics and the trajectory action
of baxter_sim or the real robot (joint states, /clock, gripper command/state, contacts, perception).

So the same planning and execution code runs in the learner's in-process simulator (fast episodes) and
in the sequential_planner node against whatever robot is on the graph. Calls block in the caller's
thread; the node's executor must spin in another thread. Trajectory goals go through
ros/trajectory_client.py: heartbeats (the robot cancels the goal of a dead client), a deadline derived
from the trajectory's duration (the goal is cancelled when it passes) and `shutdown()` cancelling them.
"""
import collections
import threading
import time

from rosgraph_msgs.msg import Clock
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_msgs.msg import ContactEvents, GripperCommand, GripperState, TaskContext
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.contacts import ContactEvent
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import subscribe, wait_for
from manip_learning_ros.ros.trajectory_client import TrajectoryClient, feedback_clock

GRIPPER_ACK_TIMEOUT = 1.0   # s of wall time command_gripper waits for the robot to act on the command
MAX_CONTACT_EVENTS = 20_000  # kept (newest): resting against an object sends ~100 events a second for as long


class RobotStopped(RuntimeError):
    """The robot interface was shut down (its node stops) while a call waited on the robot."""


class RosTrajectoryStatus:
    """State of the last trajectory goal, as BaxterSimulation.trajectory_status reports it."""

    def __init__(self):
        self.state, self.error_code, self.error_string = 'pending', 0, ''

    @property
    def done(self):
        return self.state in ('succeeded', 'aborted', 'canceled')


class RosRobot:
    """Joint states, gripper, contacts, perception and trajectory execution of one limb over ROS."""

    def __init__(self, node, limb='left', timeout=30.0):
        self.node, self.limb, self.timeout = node, limb, float(timeout)
        self.arm = BaxterArm(limb)
        self.sim_time = 0.0
        self.contacts = collections.deque(maxlen=MAX_CONTACT_EVENTS)
        self._joints = self._gripper = self._context = None
        self._status = None
        self._lock = threading.Lock()
        self._stopped = threading.Event()
        subscribe(node, JointState, '/robot/joint_states', self._on_joints, 10)
        subscribe(node, Clock, '/clock', lambda m: setattr(self, 'sim_time', cv.time_to_sec(m.clock)), 10)
        subscribe(node, ContactEvents, '/robot/contacts', self._on_contacts, 100)
        subscribe(node, TaskContext, '/perception/task_context', self._on_context, 10)
        subscribe(node, GripperState, f'/robot/end_effector/{limb}_gripper/state',
                  lambda m: setattr(self, '_gripper', m), 10)
        self._gripper_pub = node.create_publisher(GripperCommand, f'/robot/end_effector/{limb}_gripper/command', 10)
        self._trajectories = TrajectoryClient(node, limb)
        self._gripper_command = 100.0

    # ------------------------------------------------------------------ subscriptions
    def _on_joints(self, msg):
        self._joints = cv.joint_state_positions(msg, self.arm.joint_names)

    def _on_context(self, msg):
        cv.task_context_to_dict(msg)  # kept only if the planner can read it
        self._context = msg

    def _on_contacts(self, msg):
        with self._lock:
            for e in msg.events:
                self.contacts.append(ContactEvent(cv.time_to_sec(e.stamp), self.limb, e.robot_link, e.object_name,
                                                  e.object_link, cv.point_to_array(e.position), e.normal_force))

    def wait_ready(self):
        """Block until joint states, perception and the trajectory action are there."""
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self._joints is not None and self._context is not None and self._gripper is not None:
                if self._trajectories.wait_for_server(1.0):
                    return
            self._wait(lambda: False, 0.05)
        raise TimeoutError('robot not ready: no joint states, task context, gripper state or trajectory action')

    # ------------------------------------------------------------------ the world is not ours to load
    def load_scene(self, scene, overrides=None):
        """Nothing to load: the robot's world is what perception reports (the planner takes its state from
        there, so the task's scene file only describes the objects' shapes to the collision checker)."""

    def reset(self, arm_positions=None):
        """Nothing to reset: a task on the robot starts from the current state."""

    def close(self):
        """The subscriptions belong to the node; nothing to release."""

    def shutdown(self):
        """Cancel the trajectory goals still running (the node is going away); returns how many. Every call
        waiting on the robot, and every call after, raises RobotStopped (within 5 ms)."""
        self._stopped.set()
        return self._trajectories.close()

    def _wait(self, predicate, timeout):
        """node_tools.wait_for that gives up when the interface is shut down."""
        result = wait_for(lambda: self._stopped.is_set() or predicate(), timeout)
        if self._stopped.is_set():
            raise RobotStopped('the robot interface was shut down')
        return result

    def _fresh(self, attr, what):
        """The latest message in `attr` once one stamped at or after the current sim time has arrived (within
        `timeout` s of wall time, else TimeoutError): never an older reading (before, after 2 s of waiting
        the older one was returned, e.g. of a gripper still closing)."""
        now = self.sim_time
        if not self._wait(lambda: cv.time_to_sec(getattr(self, attr).header.stamp) >= now, self.timeout):
            raise TimeoutError(f'no {what} stamped after sim time {now:.2f} s within {self.timeout:.0f} s: '
                               'is the robot (baxter_sim) running?')
        return getattr(self, attr)

    # ------------------------------------------------------------------ state
    def _check(self, limb):
        if limb != self.limb:
            raise ValueError(f'this robot interface drives the {self.limb} limb, not {limb!r}')

    def joint_positions(self, limb):
        self._check(limb)
        return self._joints.copy()

    def endpoint_state(self, limb):
        p, R = self.arm.fk(self.joint_positions(limb))
        return p, Rotation.from_matrix(R).as_quat()

    def task_context(self):
        """The latest perception as scenes.Scene.task_context's dict: objects with position, yaw,
        orientation, joints and grasp link. Waits for perception taken after the current sim time, so that
        what the last motion did (e.g. the door angle) is seen."""
        msg = self._fresh('_context', 'perception')
        ctx = cv.task_context_to_dict(msg)
        objects = {}
        for name, (position, quaternion) in ctx['objects'].items():
            if '/' in name:
                continue
            objects[name] = {'position': position, 'orientation': quaternion,
                             'yaw': float(Rotation.from_quat(quaternion).as_euler('xyz')[2]),
                             'joints': {j.split('/', 1)[1]: v for j, v in ctx['object_joints'].items()
                                        if j.startswith(name + '/')}}
        for name, (position, quaternion) in ctx['objects'].items():
            if '/' in name and name.split('/', 1)[0] in objects:
                objects[name.split('/', 1)[0]]['grasp_link'] = {
                    'name': name.split('/', 1)[1], 'position': position,
                    'yaw': float(Rotation.from_quat(quaternion).as_euler('xyz')[2])}
        table = None
        if msg.table_surface.z or msg.table_border_left.y:
            table = {'surface_z': msg.table_surface.z, 'y_left': msg.table_border_left.y,
                     'y_right': msg.table_border_right.y}
        return {'scene': msg.header.frame_id, 'table': table, 'objects': objects}

    def object_pose(self, name):
        entry = self.task_context()['objects'][name]
        return entry['position'], entry['orientation']

    def door_angle(self, name='microwave'):
        return float(self.task_context()['objects'][name]['joints']['door_hinge'])

    # ------------------------------------------------------------------ gripper
    def command_gripper(self, limb, position, max_force=None):
        """Command the opening (%) and return once the robot reports acting on it: the opening moved towards
        the command by 0.5 % or more, is within 2 % of it, or the gripper grips (at most GRIPPER_ACK_TIMEOUT s
        of wall time, for a gripper that cannot move). The callers time the grasp in sim time from here, as on
        the in-process simulator: without the wait the command could reach baxter_sim after the 0.35 s of
        sim time a grasp waits (3 x real time), and the check read a gripper still at 100, 47 or 33 %
        (test_ch4_pick_place_nodes failed 2 of 6 runs on a quiet machine)."""
        self._check(limb)
        start = self._fresh('_gripper', 'gripper state').position
        toward = 1.0 if position > start else -1.0
        self._gripper_command = float(position)
        self._gripper_pub.publish(GripperCommand(position=float(position), force=float(max_force or 0.0)))

        def acted():
            g = self._gripper
            return g.gripping or abs(g.position - position) <= 2.0 or toward * (g.position - start) >= 0.5

        self._wait(acted, GRIPPER_ACK_TIMEOUT)

    def gripper_state(self, limb):
        """The gripper as reported after the current sim time (a grip is detected while it closes)."""
        self._check(limb)
        g = self._fresh('_gripper', 'gripper state')
        return {'position': g.position, 'command': self._gripper_command, 'gripping': g.gripping,
                'missed': bool(self._gripper_command < 1.0 and g.position < 2.0 and not g.gripping),
                'force': 0.0, 'object': g.gripped_object or None, 'attached': g.gripping}

    # ------------------------------------------------------------------ trajectories
    def start_trajectory(self, limb, names, times, positions, velocities=None, goal_tolerance=0.02,
                         goal_time_tolerance=1.0, **_):
        """Send a trajectory goal; raises ValueError when the robot rejects it (like the simulator). A thread
        awaits the result until the deadline (trajectory_client.TrajectoryClient.wait), then cancels."""
        self._check(limb)
        goal = ExecuteJointTrajectory.Goal(
            trajectory=cv.arrays_to_joint_trajectory(names, times, positions, velocities),
            goal_tolerance=float(goal_tolerance), goal_time_tolerance=float(goal_time_tolerance))
        status = self._status = RosTrajectoryStatus()
        on_feedback, progress = feedback_clock()
        handle, future = self._trajectories.send(goal, on_feedback, self.timeout)
        if handle is None:
            status.state = 'aborted'
            raise ValueError(f'trajectory goal not accepted by the robot: {future}')
        status.state = 'active'

        def finish():
            out = self._trajectories.wait(handle, future, float(times[-1]), float(goal_time_tolerance), progress)
            status.error_code, status.error_string = out.error_code, out.error_string
            status.state = 'succeeded' if out.succeeded else ('canceled' if out.state == 'canceled' else 'aborted')
        threading.Thread(target=finish, daemon=True).start()
        return id(status)

    def trajectory_status(self, limb):
        self._check(limb)
        return self._status

    def execute_trajectory(self, limb, names, times, positions, velocities=None, **kwargs):
        """Blocking execution; returns (status, None) (no tracking samples over ROS). Ends at the latest at the
        goal's deadline (then cancelled) or when the robot stays silent (trajectory_client.SILENCE_LIMIT)."""
        kwargs.pop('record_every', None)
        self.start_trajectory(limb, names, times, positions, velocities, **kwargs)
        self._wait(lambda: self._status.done, float('inf'))
        if self._status.state == 'aborted' and self._status.error_code == ExecuteJointTrajectory.Result.INVALID_GOAL:
            raise ValueError(self._status.error_string)
        return self._status, None

    # ------------------------------------------------------------------ time and contacts
    def run(self, seconds):
        """Wait for `seconds` of robot (sim) time, however slowly the clock runs (real_time_factor); raise
        TimeoutError if it stops advancing for `timeout` s of wall time (before, after 10 + 3 x seconds of
        wall time it returned as if the time had passed)."""
        end = self.sim_time + float(seconds)
        while True:
            start = self.sim_time
            if self._wait(lambda: self.sim_time >= end or self.sim_time > start, self.timeout):
                if self.sim_time >= end:
                    return
                continue
            raise TimeoutError(f'the sim time stopped at {self.sim_time:.2f} s, {end - self.sim_time:.2f} s '
                               f'short of the wait, for {self.timeout:.0f} s: is the robot (baxter_sim) running?')

    def step(self, n=1):
        self.run(0.01 * n)

    def contact_events(self, since=None, objects=None, min_force=0.0):
        with self._lock:
            return [e for e in self.contacts if (since is None or e.time > since) and
                    (objects is None or e.object_name in objects) and e.normal_force >= min_force]

    def clear_contacts(self):
        with self._lock:
            self.contacts.clear()

