#!/usr/bin/env python3
"""Real-time factor of the Baxter simulator: sim seconds per wall second while the left arm tracks a
smooth trajectory (gravity, contacts and grip detection on). Prints the ratio against real time 1.0.

    .venv/bin/python scripts/bench_sim.py [--scene table_bowl] [--seconds 10] [--time-step 0.0041667]
"""
import argparse
import time

import numpy as np

from manip_learning_ros.robot.baxter_simulation import BaxterSimulation


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scene', default='table_bowl')
    parser.add_argument('--seconds', type=float, default=10.0, help='sim time of the trajectory')
    parser.add_argument('--time-step', type=float, default=1.0 / 240.0)
    args = parser.parse_args()
    sim = BaxterSimulation(args.scene, time_step=args.time_step)
    q0 = sim.joint_positions('left')
    amp = np.array([0.4, 0.25, -0.3, 0.4, 0.5, -0.3, 0.6])
    times = np.linspace(0.1, args.seconds, int(args.seconds * 10))
    s = np.sin(np.pi * times / args.seconds) ** 2  # out and back, zero velocity at both ends
    positions = q0 + s[:, None] * amp
    start = time.perf_counter()
    status, tracking = sim.execute_trajectory('left', sim.joint_names['left'], times, positions)
    wall = time.perf_counter() - start
    sim_seconds = sim.sim_time
    print(f'scene {args.scene}, time step {args.time_step:.6f} s ({1 / args.time_step:.0f} Hz)')
    print(f'trajectory: {status.state} (error code {status.error_code}), '
          f'gripper RMS tracking error {1000 * tracking.gripper_rms_error:.2f} mm')
    print(f'{sim_seconds:.2f} sim s in {wall:.2f} wall s: real-time factor {sim_seconds / wall:.2f} '
          f'(real time = 1.0)')
    sim.close()


if __name__ == '__main__':
    main()
