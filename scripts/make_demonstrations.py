#!/usr/bin/env python3
"""Write the shipped synthetic demonstrations (thesis Sec. 2.4: Place, Chop, Saw; one sequence to learn from,
one to test against): data/demonstrations/{task}_{train,test}.csv (tracker sessions, camera frame),
{task}_{role}.truth.json (ground truth, robot frame; not a session), kinect_extrinsics.yaml (set-up) and chop_train.mcap.

Usage: .venv/bin/python scripts/make_demonstrations.py [--out DIR] [--seed N]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros import storage  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402
from manip_learning_ros.demonstration.synthetic_demonstrations import ROLES, TASKS, default_setup, generate_session  # noqa: E402
from manip_learning_ros.demonstration.tracker_processing import process_session  # noqa: E402
from manip_learning_ros.demonstration.tracker_sessions import (write_session_csv, write_session_mcap,  # noqa: E402
                                                 write_setup_yaml)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default=share_path('data', 'demonstrations'))
    parser.add_argument('--seed', type=int, default=2023, help='base seed (task i, role j use seed + 10 i + j)')
    args = parser.parse_args(argv)
    extrinsics, body = default_setup()
    os.makedirs(args.out, exist_ok=True)
    write_setup_yaml(os.path.join(args.out, 'kinect_extrinsics.yaml'), extrinsics, body,
                     'Set-up of the synthetic demonstrations: T_base_camera of the Kinect (translation, quaternion\n'
                     'x y z w) and the body frame of Sec. 2.3.1 (robot base frame, m). Read with\n'
                     'manip_learning_ros.demonstration.tracker_sessions.read_setup_yaml.')
    for i, task in enumerate(TASKS):
        for j, role in enumerate(ROLES):
            session, truth = generate_session(task, role, seed=args.seed + 10 * i + j,
                                              extrinsics=extrinsics, body=body)
            base = os.path.join(args.out, f'{task}_{role}')
            write_session_csv(base + '.csv', session)
            storage.atomic_write_json(base + '.truth.json', truth)  # metadata, not a session
            if (task, role) == ('chop', 'train'):
                write_session_mcap(base + '.mcap', session)
            results = process_session(session, extrinsics, body)
            status = ', '.join('accepted' if r.ok else f'rejected: {r.reason}' for r in results)
            print(f'{task}_{role}: {len(session)} frames, {truth["duration"]:.1f} s, '
                  f'{truth["stroke_count"]} strokes, {status}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
