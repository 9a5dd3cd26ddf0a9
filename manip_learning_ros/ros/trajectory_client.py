"""Client side of a limb's trajectory action (ExecuteJointTrajectory), with the safety a robot needs.

- Heartbeat: while a goal of this client runs, its UUID is published on `<action>/heartbeat`
  (unique_identifier_msgs/UUID) every HEARTBEAT_PERIOD s by a thread of its own (not the node's executor,
  which a busy callback can hold up); baxter_sim cancels a goal whose heartbeat stops for HEARTBEAT_TIMEOUT
  (the client was killed or hangs), so a dead planner does not leave the arm moving.
- Deadline: the result is awaited until the trajectory's duration plus its goal time tolerance plus
  DEADLINE_MARGIN have passed in robot time (the feedback stamps), or until the robot sent no feedback for
  SILENCE_LIMIT s of wall time (it died); then the goal is cancelled and the call reports why.
- Shutdown: `close()` cancels the goals still running.
- Requests from any thread: `send` is called from the caller's thread while the executor spins in another;
  rclpy's ActionClient can then lose the answer (ros2/rclpy#1123, open): the executor may take and drop the
  response ('Ignoring unexpected goal response') before the request is registered, and the goal's future
  never completes. ThreadSafeActionClient closes that window.
A goal that ends early has error code joint_interface.PREEMPTED (-6, beyond control_msgs' codes).
"""
import threading
import time

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.impl.implementation_singleton import rclpy_implementation
from unique_identifier_msgs.msg import UUID

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_ros.robot.joint_interface import PREEMPTED
from manip_learning_ros.ros import conversions as cv

HEARTBEAT_PERIOD = 0.2  # s of wall time between heartbeats of a running goal
# s of wall time without heartbeat after which the server cancels the goal: with 2 s, one goal of the demo's
# full graph on the loaded 2-core machine lost its heartbeat for longer (stage 3, 1 of 1 runs)
HEARTBEAT_TIMEOUT = 5.0
DEADLINE_MARGIN = 5.0  # s of robot time after duration + goal time tolerance before the client gives up
SILENCE_LIMIT = 10.0  # s of wall time without feedback after which the robot counts as gone
# s of wall time a client waits for the action server to be discovered: 5 s once ran out on the loaded 2-core
# machine (load 12) with baxter_sim running (test_ch2_nodes' chop execution, 1 of about 10 runs)
SERVER_TIMEOUT = 30.0
RCLError = rclpy_implementation.RCLError


def action_name(limb):
    """The trajectory action of a limb (baxter_sim and the robot)."""
    return f'/robot/limb/{limb}/follow_joint_trajectory'


def heartbeat_topic(limb):
    """The topic on which clients of the limb's trajectory action publish their running goals' UUIDs."""
    return f'{action_name(limb)}/heartbeat'


class ThreadSafeActionClient(ActionClient):
    """rclpy's ActionClient whose goal, cancel and result requests may be sent from any thread: sending a
    request and registering its future happen under one lock, and the executor passes that lock before it
    looks a response up, so a response can no longer arrive between the two (ros2/rclpy#1123)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._request_lock = threading.RLock()

    def send_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, goal_handle):
        with self._request_lock:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._request_lock:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        with self._request_lock:   # a request being sent now is registered once this is passed
            pass
        await super().execute(taken_data)


class TrajectoryOutcome:
    """How a goal ended: `state` succeeded/aborted/canceled/rejected/timeout, control_msgs `error_code`,
    `error_string` (reason), `rms_error` (m, gripper path RMS error reported by the robot)."""

    def __init__(self, state, error_code, error_string, rms_error=0.0):
        self.state, self.error_code, self.error_string, self.rms_error = state, error_code, error_string, rms_error

    @property
    def succeeded(self):
        """True only for a goal the robot reports succeeded with error code 0."""
        return self.state == 'succeeded' and self.error_code == ExecuteJointTrajectory.Result.SUCCESSFUL


class TrajectoryClient:
    """The limb's ExecuteJointTrajectory client of `node` with heartbeats, deadlines and cancel on close.
    `send` and `wait` block the calling thread: the node's executor must spin in another one."""

    def __init__(self, node, limb, callback_group=None):
        self.node = node
        self.action = ThreadSafeActionClient(node, ExecuteJointTrajectory, action_name(limb),
                                             callback_group=callback_group)
        self._heartbeat = node.create_publisher(UUID, heartbeat_topic(limb), 10)
        self._running = {}  # goal UUID bytes -> ClientGoalHandle
        self._lock = threading.Lock()
        self._closed = threading.Event()
        threading.Thread(target=self._beat, daemon=True).start()

    def _beat(self):
        while not self._closed.wait(HEARTBEAT_PERIOD):
            with self._lock:
                uuids = [handle.goal_id.uuid for handle in self._running.values()]
            try:
                for uuid in uuids:
                    self._heartbeat.publish(UUID(uuid=uuid))
            except RCLError:  # the context is shut down
                return

    def wait_for_server(self, timeout):
        """True when the action server is there within `timeout` s."""
        return self.action.wait_for_server(timeout_sec=timeout)

    def send(self, goal, feedback_callback=None, timeout=10.0):
        """Send `goal`; return (ClientGoalHandle, result future) or (None, reason) when it is not accepted in
        `timeout` s. The goal's heartbeat runs until its result arrives."""
        sent = self.action.send_goal_async(goal, feedback_callback=feedback_callback)
        deadline = time.monotonic() + timeout
        while not sent.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if not sent.done():
            sent.cancel()
            return None, f'no answer from the trajectory action in {timeout:.0f} s'
        handle = sent.result()
        if not handle.accepted:
            return None, 'trajectory goal not accepted'
        key = bytes(handle.goal_id.uuid)
        with self._lock:
            self._running[key] = handle
        future = handle.get_result_async()
        future.add_done_callback(lambda _f: self._forget(key))
        return handle, future

    def _forget(self, key):
        with self._lock:
            self._running.pop(key, None)

    def wait(self, handle, future, duration, goal_time_tolerance, progress):
        """Await the result of a sent goal; `progress()` returns (robot time of the last feedback or None,
        wall time it arrived). Cancels the goal at the deadline (see the module docstring). Returns a
        TrajectoryOutcome."""
        started = time.monotonic()
        limit = duration + goal_time_tolerance + DEADLINE_MARGIN
        first = None
        while not future.done():
            stamp, received = progress()
            if stamp is not None and first is None:
                first = stamp
            if first is not None and stamp - first > limit:
                return self._give_up(handle, future, f'no result {limit:.1f} s of robot time after the start')
            if time.monotonic() - (received if received is not None else started) > SILENCE_LIMIT:
                return self._give_up(handle, future, f'no feedback from the robot for {SILENCE_LIMIT:.0f} s')
            time.sleep(0.01)
        return outcome(future.result())

    def _give_up(self, handle, future, reason):
        handle.cancel_goal_async()
        deadline = time.monotonic() + 2.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return TrajectoryOutcome('timeout', PREEMPTED, f'{reason}; goal cancelled')

    def close(self):
        """Cancel every goal of this client that is still running (call before the node is destroyed)."""
        self._closed.set()
        with self._lock:
            handles = list(self._running.values())
        try:
            futures = [handle.cancel_goal_async() for handle in handles]
        except RCLError:  # the context is shut down already: the stopped heartbeat cancels them instead
            return 0
        deadline = time.monotonic() + 1.0
        while not all(f.done() for f in futures) and time.monotonic() < deadline:
            time.sleep(0.01)
        return len(handles)


def outcome(result_response):
    """TrajectoryOutcome of an action result response (its GoalStatus and ExecuteJointTrajectory.Result)."""
    result = result_response.result
    state = {GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_CANCELED: 'canceled'}.get(
        result_response.status, 'aborted')
    return TrajectoryOutcome(state, int(result.error_code), result.error_string, float(result.rms_error))


def feedback_clock():
    """(callback for feedback messages, progress()) tracking the robot time of the last feedback and the wall
    time it arrived, for TrajectoryClient.wait."""
    last = {'stamp': None, 'received': None}

    def on_feedback(fb):
        last['stamp'], last['received'] = cv.time_to_sec(fb.feedback.header.stamp), time.monotonic()

    return on_feedback, lambda: (last['stamp'], last['received'])
