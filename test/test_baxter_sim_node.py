"""baxter_sim as a separate process, driven over real topics, services and the trajectory action."""
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_msgs.msg import ContactEvents, GripperState, JointCommand, TaskContext
from manip_learning_msgs.srv import ResetScene, SetObjectPose
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.kinematics import LEFT_ARM_JOINTS, BaxterArm
from manip_learning_ros.ros.node_tools import LATCHED
from manip_learning_ros.robot.joint_interface import PREEMPTED
from manip_learning_ros.ros.trajectory_client import ThreadSafeActionClient
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration
Result = ExecuteJointTrajectory.Result


@pytest.fixture(scope='module')
def sim():
    node = NodeProcess('baxter_sim', 'sim_under_test', {'scene': 'table_bowl', 'real_time_factor': 3.0})
    client = Client('sim_test_client')
    client.states = client.collect(JointState, '/robot/joint_states')
    client.contacts = client.collect(ContactEvents, '/robot/contacts')
    client.contexts = client.collect(TaskContext, '/perception/task_context')
    client.clock = client.collect(Clock, '/clock')
    client.scene_markers = client.collect(MarkerArray, '/visualization/scene', LATCHED)
    client.grippers = client.collect(GripperState, '/robot/end_effector/left_gripper/state')
    client.commands = client.node.create_publisher(JointCommand, '/robot/limb/left/joint_command', 10)
    client.action = ThreadSafeActionClient(client.node, ExecuteJointTrajectory, '/robot/limb/left/follow_joint_trajectory')
    try:
        wait_until(lambda: len(client.states) > 5, 60.0, 'no joint states from baxter_sim')
        assert client.action.wait_for_server(timeout_sec=30.0)
        yield client
    finally:
        client.close()
        stop_all({'baxter_sim': node})


def left_positions(state):
    index = {n: i for i, n in enumerate(state.name)}
    return np.array([state.position[index[n]] for n in LEFT_ARM_JOINTS])


def send(sim, names, times, positions, timeout=60.0, feedback=None, gripper=((), ())):
    goal = ExecuteJointTrajectory.Goal(trajectory=cv.arrays_to_joint_trajectory(names, times, positions),
                                       gripper_times=list(gripper[0]), gripper_positions=list(gripper[1]))
    future = sim.action.send_goal_async(goal, feedback_callback=feedback)
    wait_until(future.done, timeout, 'goal not answered')
    handle = future.result()
    result_future = handle.get_result_async()
    return handle, result_future


def result_of(result_future, timeout=60.0):
    wait_until(result_future.done, timeout, 'no result')
    return result_future.result().result


def test_joint_states_clock_and_task_context(sim):
    # every state arrives (a multi-threaded client executor took only some: gaps of up to 1.4 s of sim time)
    wait_until(lambda: len(sim.states) >= 40, 30.0, 'fewer than 40 joint states')
    state = sim.states[-1]
    assert set(LEFT_ARM_JOINTS) <= set(state.name) and len(state.velocity) == len(state.name)
    stamps = [cv.time_to_sec(s.header.stamp) for s in sim.states[-20:]]
    assert np.all(np.diff(stamps) > 0) and np.median(np.diff(stamps)) == pytest.approx(0.01, abs=1e-3)  # 100 Hz
    assert sim.clock and cv.time_to_sec(sim.clock[-1].clock) > 0
    wait_until(lambda: sim.contexts, 10.0, 'no task context')
    ctx = sim.contexts[-1]
    assert 'bowl' in ctx.object_names
    # the bowl as its sphere cover (obstacle_cover_spheres, 4 by default), every sphere named after it
    bowl = sorted((o.radius, o.center.x, o.center.y, o.center.z) for o in ctx.obstacles if o.name == 'bowl')
    assert len(bowl) == 4 and all(r > 0.03 for r, *_ in bowl)
    assert ctx.table_surface.z == pytest.approx(-0.1)
    wait_until(lambda: sim.scene_markers, 10.0, 'no scene markers')
    markers = [m for m in sim.scene_markers[-1].markers if m.action == Marker.ADD]
    table = next(m for m in markers if m.ns == 'table')
    assert table.type == Marker.CUBE and table.pose.position.z < -0.1
    shown = sorted((0.5 * m.scale.x, m.pose.position.x, m.pose.position.y, m.pose.position.z)
                   for m in markers if m.ns == 'obstacle/bowl')
    assert np.allclose(shown, bowl, atol=1e-6)   # the markers are the spheres perceived (the pose is fixed)


def test_trajectory_is_tracked_with_feedback(sim):
    start = left_positions(sim.states[-1])
    target = start + np.array([0.3, -0.2, 0.1, 0.2, 0.0, -0.2, 0.3])
    times = np.linspace(0.5, 3.0, 6)
    path = start + (target - start) * ((times - 0.0) / 3.0)[:, None]
    feedback = []
    _, future = send(sim, LEFT_ARM_JOINTS, times, path, feedback=feedback.append)
    result = result_of(future)
    assert result.error_code == Result.SUCCESSFUL, result.error_string
    assert feedback, 'no feedback'
    print(f'gripper RMS tracking error over the action: {result.rms_error * 1000:.2f} mm')
    assert result.rms_error < 0.01
    time.sleep(0.3)
    assert np.allclose(left_positions(sim.states[-1]), target, atol=0.02)


def test_invalid_trajectories_are_rejected_with_reasons(sim):
    start = left_positions(sim.states[-1])
    beyond = start.copy()
    beyond[3] = 3.0  # left_e1 upper limit is 2.618
    _, future = send(sim, LEFT_ARM_JOINTS, [2.0], [beyond])
    result = result_of(future)
    assert result.error_code == Result.INVALID_GOAL and 'left_e1' in result.error_string
    _, future = send(sim, LEFT_ARM_JOINTS[:6] + ['left_w9'], [2.0], [start])
    result = result_of(future)
    assert result.error_code == Result.INVALID_JOINTS and 'left_w9' in result.error_string
    too_fast = start.copy()
    too_fast[0] += 1.0
    _, future = send(sim, LEFT_ARM_JOINTS, [0.1], [too_fast])  # 10 rad/s > 1.5 rad/s
    result = result_of(future)
    assert result.error_code == Result.INVALID_GOAL and 'velocity' in result.error_string
    _, future = send(sim, LEFT_ARM_JOINTS, [2.0], [start], gripper=([0.5, 1.0], [0.0]))
    result = result_of(future)
    assert result.error_code == Result.INVALID_GOAL and 'one per gripper time' in result.error_string
    _, future = send(sim, LEFT_ARM_JOINTS, [2.0], [start], gripper=([2.5], [0.0]))
    result = result_of(future)
    assert result.error_code == Result.INVALID_GOAL and 'gripper times' in result.error_string
    assert np.allclose(left_positions(sim.states[-1]), start, atol=0.01)


def test_cancel_stops_the_arm(sim):
    start = left_positions(sim.states[-1])
    target = start.copy()
    target[0] -= 0.8
    handle, future = send(sim, LEFT_ARM_JOINTS, [6.0], [target])
    time.sleep(0.5)
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, 10.0, 'cancel not answered')
    result_of(future)
    stopped = left_positions(sim.states[-1])
    time.sleep(0.5)
    assert np.allclose(left_positions(sim.states[-1]), stopped, atol=0.01)
    assert abs(stopped[0] - target[0]) > 0.2


def test_joint_commands_move_then_hold_and_malformed_ones_are_ignored(sim):
    start = left_positions(sim.states[-1])
    goal = start.copy()
    goal[0] += 0.2
    for _ in range(150):  # 1.5 s of commands at 100 Hz (wall)
        sim.commands.publish(JointCommand(mode=JointCommand.POSITION_MODE, names=LEFT_ARM_JOINTS,
                                          command=goal.tolist()))
        time.sleep(0.01)
    time.sleep(0.5)
    reached = left_positions(sim.states[-1])
    assert np.allclose(reached, goal, atol=0.03)
    for bad in (JointCommand(mode=1, names=LEFT_ARM_JOINTS, command=[float('nan')] * 7),
                JointCommand(mode=1, names=LEFT_ARM_JOINTS, command=[0.0] * 6),
                JointCommand(mode=1, names=['left_q0'] + LEFT_ARM_JOINTS[1:], command=[0.0] * 7),
                JointCommand(mode=9, names=LEFT_ARM_JOINTS, command=[0.0] * 7)):
        sim.commands.publish(bad)
    time.sleep(1.0)  # command timeout passed: the arm holds where it is
    assert np.allclose(left_positions(sim.states[-1]), reached, atol=0.01)


def test_contact_with_the_bowl_is_reported_only_when_driven_into_it(sim):
    sim.call(ResetScene, '/sim_under_test/reset_scene', ResetScene.Request())
    time.sleep(0.5)
    del sim.contacts[:]
    arm = BaxterArm()
    start = left_positions(sim.states[-1])
    bowl = next(o for o in sim.contexts[-1].obstacles if o.name == 'bowl')
    above = arm.ik(cv.point_to_array(bowl.center) + [0.0, 0.0, 0.30], q0=start)
    into = arm.ik(cv.point_to_array(bowl.center) + [0.0, 0.0, 0.0], q0=above.q)
    assert above.success and into.success
    _, future = send(sim, LEFT_ARM_JOINTS, [3.0], [above.q])
    assert result_of(future).error_code == Result.SUCCESSFUL
    time.sleep(0.3)
    assert not [e for c in sim.contacts for e in c.events if e.object_name == 'bowl']
    _, future = send(sim, LEFT_ARM_JOINTS, [3.0], [into.q])
    result_of(future)
    wait_until(lambda: [e for c in sim.contacts for e in c.events if e.object_name == 'bowl'], 5.0,
               'no contact event with the bowl')


def test_scene_services(sim):
    bad = sim.call(ResetScene, '/sim_under_test/reset_scene', ResetScene.Request(scene='no_such_scene'))
    assert not bad.success and 'no_such_scene' in bad.message
    ok = sim.call(ResetScene, '/sim_under_test/reset_scene', ResetScene.Request(scene='microwave'))
    assert ok.success, ok.message
    del sim.contexts[:]
    wait_until(lambda: sim.contexts and 'microwave/door_hinge' in sim.contexts[-1].object_joint_names, 10.0,
               'microwave state missing from the task context')
    moved = sim.call(SetObjectPose, '/sim_under_test/set_object_pose', SetObjectPose.Request(
        name='microwave', pose=cv.arrays_to_pose([0.85, 0.25, -0.1], [0.0, 0.0, 0.0, 1.0])))
    assert moved.success, moved.message

    def microwave_x():
        ctx = sim.contexts[-1]
        return ctx.object_poses[list(ctx.object_names).index('microwave')].position.x
    # a context published before the move may still be in flight: wait for the moved pose to be perceived
    wait_until(lambda: sim.contexts and abs(microwave_x() - 0.85) < 1e-3, 10.0,
               'the task context does not show the moved microwave')
    unknown = sim.call(SetObjectPose, '/sim_under_test/set_object_pose', SetObjectPose.Request(name='nothing'))
    assert not unknown.success and 'nothing' in unknown.message


def _long_goal(sim, duration=6.0, delta=0.8):
    start = left_positions(sim.states[-1])
    target = start.copy()
    target[0] -= delta
    return start, target, send(sim, LEFT_ARM_JOINTS, [duration], [target])


def test_joint_command_during_a_goal_ends_it_with_a_code_and_reason(sim):
    _, _, (handle, future) = _long_goal(sim)
    time.sleep(0.5)
    here = left_positions(sim.states[-1])
    sim.commands.publish(JointCommand(mode=JointCommand.POSITION_MODE, names=LEFT_ARM_JOINTS, command=here.tolist()))
    result = result_of(future)
    assert result.error_code == PREEMPTED and 'joint command' in result.error_string, result.error_string
    assert future.result().status == GoalStatus.STATUS_ABORTED


def test_scene_reset_during_a_goal_ends_it_cleanly(sim):
    _, _, (handle, future) = _long_goal(sim)
    time.sleep(0.5)
    assert sim.call(ResetScene, '/sim_under_test/reset_scene', ResetScene.Request()).success
    result = result_of(future)
    assert result.error_code == PREEMPTED and 'scene reset' in result.error_string, result.error_string
    assert future.result().status == GoalStatus.STATUS_ABORTED
    time.sleep(0.3)  # the action server still works
    start = left_positions(sim.states[-1])
    _, future = send(sim, LEFT_ARM_JOINTS, [1.0], [start + 0.05])
    assert result_of(future).error_code == Result.SUCCESSFUL


CLIENT = """
import sys, time, rclpy, threading
from rclpy.executors import SingleThreadedExecutor
from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.trajectory_client import TrajectoryClient
rclpy.init()
node = rclpy.create_node('doomed_planner')
client = TrajectoryClient(node, 'left')
executor = SingleThreadedExecutor()
executor.add_node(node)
threading.Thread(target=executor.spin, daemon=True).start()
assert client.wait_for_server(30.0)
target = [float(v) for v in sys.argv[1:]]
goal = ExecuteJointTrajectory.Goal(trajectory=cv.arrays_to_joint_trajectory(
    ['left_s0', 'left_s1', 'left_e0', 'left_e1', 'left_w0', 'left_w1', 'left_w2'], [60.0], [target]))
handle, _ = client.send(goal)
print('sent' if handle is not None else 'rejected', flush=True)
time.sleep(600)
"""


def test_goal_of_a_killed_client_is_cancelled(sim):
    # a killed planner left its goal running (the arm moved 2 rad more); now its heartbeat stops and the sim
    # cancels the goal within trajectory_client.HEARTBEAT_TIMEOUT (5 s) + 0.5 s
    import subprocess
    import sys
    start = left_positions(sim.states[-1])
    target = start.copy()
    target[0] -= 1.2
    proc = subprocess.Popen([sys.executable, '-c', CLIENT] + [str(v) for v in target], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == 'sent'
        time.sleep(0.5)
        proc.kill()
        proc.wait()
        killed = left_positions(sim.states[-1])
        time.sleep(7.0)  # wall time (the sim runs at 3x real time: the 60 s goal would run 20 s)
        stopped = left_positions(sim.states[-1])
        time.sleep(1.0)
        assert np.allclose(left_positions(sim.states[-1]), stopped, atol=0.005), 'the arm still moves'
        assert abs(stopped[0] - target[0]) > 0.3, 'the goal ran to its end'
        print(f'moved {abs(stopped[0] - killed[0]):.2f} rad after the client was killed (goal: '
              f'{abs(target[0] - killed[0]):.2f} rad more)')
    finally:
        if proc.poll() is None:
            proc.kill()
