#!/usr/bin/env python3
"""Learn the subgoal policy of a sequential task (thesis Algorithm 3 + eq. 4.12) and save it atomically.

Example (the shipped policy; the defaults are its recipe: eq. 4.12 linear, only the subgoals the state explains
regressed):  .venv/bin/python scripts/learn_subgoals.py --grid-stride 2 --iterations 3 --samples 10 --workers 2 \
    --out data/subgoal_policies/microwave.json
Per-state results go to <out>.states.json as they finish; --resume continues a stopped run.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros.sequential.task_model import load_task, training_states  # noqa: E402
from manip_learning_ros.sequential.subgoal_learning import learn_policy  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--task', default='microwave')
    ap.add_argument('--grid-stride', type=int, default=1, help='keep every n-th grid value per axis')
    ap.add_argument('--iterations', type=int, default=2)
    ap.add_argument('--samples', type=int, default=10, help='K episodes per iteration')
    ap.add_argument('--lam', type=float, default=1.0)
    ap.add_argument('--bandwidth', type=float, default=0.0,
                    help='eq. 4.12 with kernel features this many grid spacings wide (0, the default: linear features)')
    ap.add_argument('--explained-only', action=argparse.BooleanOptionalAction, default=True,
                    help='regress only the subgoals the state explains (subgoal_learning.state_explained; the '
                         'default), the others keep the constant mean of the tuned subgoals')
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--resume', action='store_true')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', default=None)
    ap.add_argument('--dask', default=None, help='address of a dask.distributed scheduler (optional)')
    args = ap.parse_args()
    task = load_task(args.task)
    out = args.out or os.path.join('data', 'subgoal_policies', f'{task.name}.json')
    states = training_states(task, args.grid_stride)
    print(f'{task.name}: {len(states)} training states, {args.iterations} iterations x {args.samples} episodes')
    executor = None
    if args.dask:
        from dask.distributed import Client
        executor = Client(args.dask)
    try:
        policy, recs, fit = learn_policy(task, states, args.iterations, args.samples, args.lam, executor=executor,
                                         workers=args.workers, results_path=out + '.states.json',
                                         resume=args.resume, seed=args.seed, bandwidth=args.bandwidth or None,
                                         explained_only=args.explained_only)
    finally:
        if executor is not None:
            executor.close()
    policy.save(out, {'grid_stride': args.grid_stride, 'grid_states': len(states), 'iterations': args.iterations,
                      'k': args.samples, 'lambda': args.lam, 'explained_only': args.explained_only, 'fit': fit})
    print(f'saved {out}: train RMSE {fit["train_rmse"]}, test RMSE {fit["test_rmse"]}, {fit["seconds"]:.0f} s')


if __name__ == '__main__':
    main()
