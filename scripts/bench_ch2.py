#!/usr/bin/env python3
"""Benchmark of the chapter 2 learning core.

1. Automatic segmentation (Sec. 2.3.3, memoised Algorithm 1) of a 60 s chop demonstration at 30 fps
   (target < 1 s).
2. DMP fit + rollout per segment of that demonstration: ours (manip_learning_ros.demonstration.dmp, exact
   first-order-hold integration) against the `movement-primitives` library's DMP (imitate + open_loop,
   its default RK4 integration with int_dt = 1 ms, and with int_dt = the frame period), same segments,
   30 weights per dimension; time ratio ours / theirs and the reproduction error of both.
3. Movement generation (Sec. 2.3.4) per request.

movement-primitives is a benchmark-only extra:
    .venv/bin/pip install movement-primitives==0.9.1
Its `movement_primitives.dmp` package __init__ imports pytransform3d (only for the Cartesian DMPs, an
undeclared dependency without the [all] extra); this script loads the plain DMP module without that
__init__, so pytransform3d is not needed.  Without the library, part 2 reports ours only.

Usage: .venv/bin/python scripts/bench_ch2.py [--repeats 5]
"""
import argparse
import os
import sys
import time
import types

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from manip_learning_ros.demonstration.dmp import DMP  # noqa: E402
from manip_learning_ros.demonstration.hand_skill import generate, learn_skill  # noqa: E402
from manip_learning_ros.demonstration.segmentation import moving_average, segment_demonstration  # noqa: E402
from manip_learning_ros.demonstration.synthetic_demonstrations import minimum_jerk  # noqa: E402

FPS = 30.0


def long_chop(duration=60.0, seed=0):
    """Palm and finger gap of a chop demonstration lasting `duration` s (rest, reach with pre-shaping,
    grasp dwell, vertical strokes of ~0.6 s, release dwell, withdraw, rest), 2 mm noise, 5-frame average."""
    rng = np.random.default_rng(seed)
    rest, grasp = np.array([0.38, 0.42, 0.16]), np.array([0.70, 0.22, 0.0])

    def line(a, b, n):
        return a + np.outer(minimum_jerk(np.linspace(0, 1, n)), b - a)
    palm = [np.tile(rest, (60, 1)), line(rest, grasp, 48), np.tile(grasp, (14, 1))]
    gap = [np.full(60, 0.05), 0.05 + 0.045 * minimum_jerk(np.linspace(0, 2.5, 48))
           - 0.06 * minimum_jerk(np.linspace(-1.2, 1, 48)), np.full(14, 0.035)]
    n_tail, strokes = 14 + 45 + 60, 0
    while sum(len(p) for p in palm) + n_tail < duration * FPS:
        n = int(round(18 * np.clip(1 + 0.15 * rng.standard_normal(), 0.7, 1.3)))
        amp = 0.09 * np.clip(1 + 0.15 * rng.standard_normal(), 0.6, 1.4)
        s = np.arange(1, n + 1) / n
        palm.append(grasp + np.outer(amp * 0.5 * (1 - np.cos(2 * np.pi * s)), [0, 0, 1.0]))
        gap.append(np.full(n, 0.035))
        strokes += 1
    palm += [np.tile(grasp, (14, 1)), line(grasp, rest, 45), np.tile(rest, (60, 1))]
    gap += [np.full(14, 0.035), 0.035 + 0.06 * minimum_jerk(np.linspace(0, 2.5, 45))
            - 0.045 * minimum_jerk(np.linspace(-1.2, 1, 45)), np.full(60, 0.05)]
    palm, gap = np.vstack(palm), np.concatenate(gap)
    palm = moving_average(palm + rng.normal(0, 0.002, palm.shape), 5)
    gap = moving_average(gap + rng.normal(0, 0.002, gap.shape), 5)
    return np.arange(len(palm)) / FPS, palm, gap, strokes


def load_reference_dmp():
    """The movement-primitives DMP class, or None if the library is not installed."""
    try:
        import movement_primitives
    except ImportError:
        return None
    pkg = types.ModuleType('movement_primitives.dmp')
    pkg.__path__ = [os.path.join(os.path.dirname(movement_primitives.__file__), 'dmp')]
    sys.modules.setdefault('movement_primitives.dmp', pkg)
    from movement_primitives.dmp._dmp import DMP as ReferenceDMP
    return ReferenceDMP


def best_of(repeats, fn):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def ours(segments, dt):
    err = 0.0
    for y in segments:
        _, gen, _ = DMP(3).imitate(np.arange(len(y)) * dt, y).rollout()
        err += float(np.sum((gen - y) ** 2))
    return err


def theirs(reference, segments, dt, int_dt):
    err = 0.0
    for y in segments:
        t = np.arange(len(y)) * dt
        dmp = reference(3, execution_time=t[-1], dt=dt, n_weights_per_dim=30, int_dt=int_dt)
        dmp.imitate(t, y)
        _, gen = dmp.open_loop()
        err += float(np.sum((gen[:len(y)] - y) ** 2))
    return err


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5)
    args = parser.parse_args(argv)
    stamps, palm, gap, strokes = long_chop()
    dt = 1.0 / FPS
    print(f'demonstration: {len(stamps)} frames, {stamps[-1]:.1f} s at {FPS:.0f} fps, {strokes} strokes')

    t_cold, _ = best_of(1, lambda: segment_demonstration(stamps, palm, gap))
    t_seg, res = best_of(args.repeats, lambda: segment_demonstration(stamps, palm, gap))
    print(f'1. segmentation: first call {t_cold * 1000:.0f} ms (cold caches), then {t_seg * 1000:.0f} ms '
          f'(best of {args.repeats}; target < 1000 ms); '
          f'{len(res.grasp_candidates)}x{len(res.release_candidates)} candidate pairs, '
          f'{res.n_manipulation_segments} manipulation segments, {res.stroke_count} strokes, '
          f'{res.fit_calls} DMP fits')

    segments = [palm[a:b + 1] for a, b in res.bounds]
    lengths = np.array([len(s) for s in segments])
    t_ours, e_ours = best_of(args.repeats, lambda: ours(segments, dt))
    n = len(segments)
    print(f'2. DMP fit + rollout, {n} segments ({lengths.min()}-{lengths.max()} samples, '
          f'{lengths.sum()} in all), 30 weights per dimension:')
    print(f'   ours:  {t_ours * 1e3:8.2f} ms  ({t_ours / n * 1e6:7.1f} us per segment)  '
          f'squared error {e_ours:.3e} m^2')
    reference = load_reference_dmp()
    if reference is None:
        print('   movement-primitives not installed: .venv/bin/pip install movement-primitives==0.9.1')
    else:
        for label, int_dt in (('int_dt = 1 ms (default)', 0.001), (f'int_dt = {dt * 1e3:.1f} ms', dt)):
            t_ref, e_ref = best_of(max(1, args.repeats // 2), lambda: theirs(reference, segments, dt, int_dt))
            print(f'   movement-primitives 0.9.1, {label}: {t_ref * 1e3:8.2f} ms  '
                  f'({t_ref / n * 1e6:7.1f} us per segment)  squared error {e_ref:.3e} m^2  '
                  f'ratio ours/theirs = {t_ours / t_ref:.3f}')

    t_learn, skill = best_of(1, lambda: learn_skill(stamps, palm, gap, name='chop60'))
    shift = np.array([0.2, 0.2, 0.0])
    t_gen, motion = best_of(args.repeats * 4, lambda: generate(
        skill, palm[0], skill.key_positions[0] + shift, skill.key_positions[-1] + shift, skill.duration))
    print(f'3. generation: {t_gen * 1e3:.2f} ms per request ({len(motion.times)} samples, '
          f'{len(skill.dmps)} DMPs); learn_skill {t_learn * 1e3:.0f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
