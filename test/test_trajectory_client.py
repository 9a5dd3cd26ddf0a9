"""The trajectory client's action client answers goals sent from another thread than the executor's, also when
the response arrives before rclpy has registered the request (ros2/rclpy#1123)."""
import time

import pytest
from rclpy.action import ActionClient, ActionServer

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_ros.ros.trajectory_client import ThreadSafeActionClient
from ros_harness import Client, wait_until

ACTION = '/test_trajectory_client/follow_joint_trajectory'


class _SlowRegistration:
    """The client's rcl handle, with the window of ros2/rclpy#1123 held open: after a request has been sent
    the sending thread sleeps before rclpy registers it, while the executor takes the response."""

    def __init__(self, handle, delay):
        self._handle, self._delay = handle, delay

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def send_goal_request(self, request):
        sequence_number = self._handle.send_goal_request(request)
        time.sleep(self._delay)
        return sequence_number


def _succeed(goal_handle):
    goal_handle.succeed()
    return ExecuteJointTrajectory.Result(error_code=ExecuteJointTrajectory.Result.SUCCESSFUL)


@pytest.mark.parametrize('client_type, answered', [(ThreadSafeActionClient, True), (ActionClient, False)])
def test_a_goal_answered_before_its_request_is_registered_is_not_lost(client_type, answered):
    """With rclpy's ActionClient the goal's future never completes (the case shows the race is forced);
    with ThreadSafeActionClient it completes and the result arrives."""
    client = Client('test_trajectory_client')
    try:
        ActionServer(client.node, ExecuteJointTrajectory, ACTION, execute_callback=_succeed)
        action = client_type(client.node, ExecuteJointTrajectory, ACTION)
        assert action.wait_for_server(timeout_sec=10.0)
        action._client_handle = _SlowRegistration(action._client_handle, delay=1.0)
        sent = action.send_goal_async(ExecuteJointTrajectory.Goal())   # from this thread, not the executor's
        if not answered:
            time.sleep(3.0)
            assert not sent.done()
            return
        wait_until(sent.done, 10.0, 'goal response lost')
        handle = sent.result()
        assert handle.accepted
        result = handle.get_result_async()
        wait_until(result.done, 10.0, 'no result')
        assert result.result().result.error_code == ExecuteJointTrajectory.Result.SUCCESSFUL
    finally:
        client.close()
