#!/usr/bin/env python3
"""Generate the shipped transfer demonstrations: data/transfer_demos/{train,held_out}.json."""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros.robot.kinematics import BaxterArm  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.adaptation.transfer_demonstrations import make_demos, save_demos  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--train', type=int, default=12)
    ap.add_argument('--held-out', type=int, default=3)
    ap.add_argument('--seed', type=int, default=3)
    ap.add_argument('--out', default=share_path('data', 'transfer_demos'))
    args = ap.parse_args()
    arm = BaxterArm()
    t0 = time.time()
    demos = make_demos(arm, args.train + args.held_out, seed=args.seed)
    os.makedirs(args.out, exist_ok=True)
    save_demos(os.path.join(args.out, 'train.json'), demos[:args.train])
    save_demos(os.path.join(args.out, 'held_out.json'), demos[args.train:])
    print(f'{len(demos)} demos ({args.train} train, {args.held_out} held out) in {time.time() - t0:.1f} s '
          f'-> {args.out}')


if __name__ == '__main__':
    main()
