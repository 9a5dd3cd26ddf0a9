"""A client of the trajectory action whose robot dies mid-goal gets an answer, not a hang (issue 21: with the
sim killed mid-plan, `plan` gave no reply for 15 minutes and `generate` waited 140 s)."""
import signal
import threading
import time

import pytest
from sensor_msgs.msg import JointState

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_ros.robot.kinematics import LEFT_ARM_JOINTS
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.trajectory_client import SILENCE_LIMIT, TrajectoryClient, feedback_clock
from ros_harness import Client, NodeProcess, wait_until

pytestmark = pytest.mark.integration


def test_a_goal_whose_robot_is_killed_ends_within_the_silence_limit():
    sim = NodeProcess('baxter_sim', 'sim_to_kill', {'scene': 'empty', 'real_time_factor': 1.0})
    client = Client('robot_loss_client')
    states = client.collect(JointState, '/robot/joint_states')
    trajectories = TrajectoryClient(client.node, 'left')
    try:
        wait_until(lambda: len(states) > 5, 90.0, 'no joint states from baxter_sim')
        assert trajectories.wait_for_server(30.0)
        index = {n: i for i, n in enumerate(states[-1].name)}
        target = [states[-1].position[index[n]] for n in LEFT_ARM_JOINTS]
        target[0] -= 0.8
        goal = ExecuteJointTrajectory.Goal(trajectory=cv.arrays_to_joint_trajectory(LEFT_ARM_JOINTS, [60.0],
                                                                                      [target]))
        on_feedback, progress = feedback_clock()
        handle, future = trajectories.send(goal, feedback_callback=on_feedback, timeout=30.0)
        assert handle is not None, future
        wait_until(lambda: progress()[0] is not None, 30.0, 'no feedback from the running goal')
        sim.proc.send_signal(signal.SIGKILL)
        sim.proc.wait()
        killed = time.monotonic()
        answer = []
        waiter = threading.Thread(target=lambda: answer.append(trajectories.wait(handle, future, 60.0, 1.0,
                                                                                  progress)), daemon=True)
        waiter.start()
        waiter.join(SILENCE_LIMIT + 5.0)
        waited = time.monotonic() - killed
        assert answer, f'no answer {waited:.0f} s after the robot was killed'
        outcome = answer[0]
        print(f'the client answered {waited:.1f} s after the robot was killed: {outcome.error_string}')
        assert not outcome.succeeded and outcome.state == 'timeout'
        assert 'no feedback from the robot' in outcome.error_string
    finally:
        trajectories.close()
        client.close()
        sim.stop()


def test_a_wait_for_sim_time_follows_a_slow_clock_and_raises_when_it_stops():
    from manip_learning_ros.ros.ros_robot import RosRobot
    robot = RosRobot.__new__(RosRobot)  # only the clock: run() reads sim_time, timeout and _stopped
    robot.sim_time, robot.timeout, robot._stopped = 0.0, 0.5, threading.Event()
    ticking = threading.Event()
    ticking.set()

    def clock():  # 0.1 x real time, as with real_time_factor 0.1, until ticking is cleared
        while ticking.is_set():
            robot.sim_time += 0.001
            time.sleep(0.01)
    threading.Thread(target=clock, daemon=True).start()
    started = time.monotonic()
    robot.run(0.2)  # 2 s of wall time: longer than the timeout, but the clock advances
    assert robot.sim_time >= 0.2 and time.monotonic() - started > 1.5
    ticking.clear()
    with pytest.raises(TimeoutError, match='sim time stopped'):
        robot.run(0.1)
