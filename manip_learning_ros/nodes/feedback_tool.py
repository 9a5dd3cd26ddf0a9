"""feedback_tool: give the robot feedback on its last adapted trajectory, as an operator at the robot would.

    feedback_tool nudge around|above [--margin 0.05]   # "pass around / above the obstacle"
    feedback_tool offset DX DY DZ [--at 0.5]           # move the waypoint at phase 0.5 by (DX, DY, DZ) m
    feedback_tool file PATH                            # JSON {joint_names, positions[, stamps]}
    feedback_tool kinesthetic [--seconds 8]            # record the arm while someone moves it
    feedback_tool show                                 # the weights now, per object type

Each feedback goes to /coactive_feedback/submit together with the adapted trajectory's context; the tool
prints the learning error e(i) and the weights before and after.  The context's obstacle spheres of one
name are one object (conversions.grouped_obstacles, as the MPC adapter and coactive_feedback use them): a
nudge passes the object nearest to the path, clearing every sphere, and its weights are that object's slot
w_O<k>_... (the tool names the object of each slot).
"""
import argparse
import sys
import time

import numpy as np
import rclpy
from sensor_msgs.msg import JointState

from manip_learning_msgs.msg import AdaptedTrajectory, RewardWeights
from manip_learning_msgs.srv import SubmitFeedback
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.adaptation.feedback_trajectories import (bump_trajectory, moving_part, nearest_approach, nudge,
                                                                 resample)
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import LATCHED, WEIGHTS_QOS
from manip_learning_ros.adaptation.reward_features import WeightLayout
from manip_learning_ros.storage import read_json


def wait_for(node, predicate, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not predicate():
        rclpy.spin_once(node, timeout_sec=0.05)
    return predicate()


def last_adapted(node, seconds):
    received = []
    node.create_subscription(AdaptedTrajectory, '/adapted_trajectory', received.append, LATCHED)
    if not wait_for(node, lambda: received, seconds):
        raise SystemExit('no adapted trajectory on /adapted_trajectory: run an adaptation first')
    return received[-1]


def record(node, arm, seconds):
    samples = []

    def on_state(msg):
        try:
            samples.append((cv.time_to_sec(msg.header.stamp), cv.joint_state_positions(msg, arm.joint_names)))
        except ValueError:
            pass
    node.create_subscription(JointState, '/robot/joint_states', on_state, 100)
    print(f'recording the left arm for {seconds:.0f} s: move it now')
    wait_for(node, lambda: False, seconds)
    if len(samples) < 2:
        raise SystemExit('no joint states received from /robot/joint_states')
    times, positions = np.array([s[0] for s in samples]), np.array([s[1] for s in samples])
    keep = np.r_[True, np.diff(times) > 0]
    return moving_part(times[keep], positions[keep])


def feedback_trajectory(args, node, arm, adapted):
    _, _, y, _ = cv.joint_trajectory_to_arrays(adapted.adapted, arm.joint_names)
    if args.command == 'nudge':
        spheres, groups, names = cv.grouped_obstacles(adapted.context)
        slot = groups[nearest_approach(arm.fk_positions(y), spheres)[1]]
        print(f'nudge {args.preference} {names[slot]!r} ({int(np.sum(groups == slot))} spheres, weight slot O{slot})')
        return nudge(arm, y, spheres, args.preference, margin=args.margin)
    if args.command == 'offset':
        t_star = int(round(args.at * (len(y) - 1)))
        return bump_trajectory(arm, y, t_star, [args.dx, args.dy, args.dz], args.width * (len(y) - 1))
    if args.command == 'file':
        doc = read_json(args.path)
        positions = np.asarray(doc['positions'], dtype=float)
        order = cv.order_joints(doc['joint_names'], arm.joint_names)
        times = np.asarray(doc.get('stamps', np.arange(len(positions))), dtype=float)
        return resample(times, positions[:, order], len(y) - 1)
    times, positions = record(node, arm, args.seconds)
    return resample(times, positions, len(y) - 1)


def show_weights(node, layout, seconds, service):
    received = {}
    node.create_subscription(RewardWeights, '/reward_weights', lambda m: received.__setitem__(m.object_type, m),
                             WEIGHTS_QOS)
    client = node.create_client(SubmitFeedback, service)
    wait_for(node, lambda: False, seconds)
    if not received:
        if client.wait_for_service(timeout_sec=seconds):
            print('no feedback given yet: the MPC adapter uses the initial weights for every object type:')
            print_weights(layout, layout.initial())
        else:
            print(f'coactive_feedback is not running: no weights on /reward_weights and no {service}')
        return
    for object_type, msg in sorted(received.items()):
        print(f'{object_type or "default"} (iteration {msg.iteration}):')
        print_weights(layout, cv.msg_to_weights(layout, msg))


def print_weights(layout, w, before=None):
    for name, value, old in zip(layout.names(), w, before if before is not None else w):
        change = f'  (was {old:8.3f})' if before is not None and abs(value - old) > 1e-9 else ''
        print(f'  {name:12s} {value:8.3f}{change}')


def main(argv=None):
    parser = argparse.ArgumentParser(prog='feedback_tool', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--service', default='/coactive_feedback/submit')
    parser.add_argument('--timeout', type=float, default=10.0, help='seconds to wait for topics/services')
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('nudge', help='pass around or above the nearest obstacle')
    p.add_argument('preference', choices=['around', 'above'])
    p.add_argument('--margin', type=float, default=0.05, help='clearance on the preferred side (m)')
    p = sub.add_parser('offset', help='move one waypoint by an offset (m)')
    p.add_argument('dx', type=float)
    p.add_argument('dy', type=float)
    p.add_argument('dz', type=float)
    p.add_argument('--at', type=float, default=0.5, help='phase of the waypoint, 0..1')
    p.add_argument('--width', type=float, default=0.12, help='bump width as a fraction of the trajectory')
    p = sub.add_parser('file', help='a feedback trajectory from a JSON file')
    p.add_argument('path')
    p = sub.add_parser('kinesthetic', help='record the arm while it is moved by hand')
    p.add_argument('--seconds', type=float, default=8.0)
    sub.add_parser('show', help='print the current weights')
    args = parser.parse_args(argv if argv is not None else rclpy.utilities.remove_ros_args(sys.argv)[1:])

    rclpy.init()
    node = rclpy.create_node('feedback_tool')
    arm = BaxterArm('left')
    layout = WeightLayout(arm.dof)
    try:
        if args.command == 'show':
            show_weights(node, layout, min(args.timeout, 2.0), args.service)
            return 0
        adapted = last_adapted(node, args.timeout)
        try:
            y_bar = feedback_trajectory(args, node, arm, adapted)
        except (ValueError, KeyError, OSError) as exc:
            print(f'cannot build the feedback trajectory: {exc}', file=sys.stderr)
            return 2
        times = [cv.duration_to_sec(pt.time_from_start) for pt in adapted.adapted.points]
        request = SubmitFeedback.Request(feedback=cv.arrays_to_joint_trajectory(arm.joint_names, times, y_bar),
                                         context=adapted.context)
        client = node.create_client(SubmitFeedback, args.service)
        if not client.wait_for_service(timeout_sec=args.timeout):
            print(f'{args.service} is not available', file=sys.stderr)
            return 2
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
        reply = future.result()
        if reply is None or not reply.success:
            print(f'feedback rejected: {reply.message if reply else "no answer"}', file=sys.stderr)
            return 1
        print(f'iteration {reply.iteration}: learning error e(i) = {reply.learning_error:.5f}')
        names = cv.grouped_obstacles(adapted.context)[2]
        if names:
            print('obstacle slots: ' + ', '.join(f'O{k} = {name!r}' for k, name in enumerate(names)))
        print_weights(layout, cv.msg_to_weights(layout, reply.weights_after),
                      cv.msg_to_weights(layout, reply.weights_before))
        return 0
    finally:
        node.destroy_node()
        rclpy.shutdown()


if __name__ == '__main__':
    sys.exit(main())
