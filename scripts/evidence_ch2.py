#!/usr/bin/env python3
"""Evidence for thesis chapter 2 (Sec. 2.4) on the shipped demonstrations (data/demonstrations).

Writes report/ch2/: table_2_1.md/.csv (whole-trajectory error per task and lambda), segmentation.md
(GRASP / RELEASE / strokes against the ground truth, both sequences of every task),
keypoint_vs_single_dmp.md, fig_2_5_<task>.png (generated vs held-out test sequence), fig_2_6.png and
fig_2_6.md (object shifted), grammar.md and fig_2_8.png (DMP clusters, induced grammar).  Prints every
table and exits non-zero if a check fails.

Usage: .venv/bin/python scripts/evidence_ch2.py [--out report/ch2]
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from manip_learning_ros.demonstration.dmp import segment_fit_error  # noqa: E402
from manip_learning_ros.demonstration.grammar_induction import induce_grammar, label_primitives  # noqa: E402
from manip_learning_ros.demonstration.hand_skill import generate, learn_skill  # noqa: E402
from manip_learning_ros.paths import share_dir, share_path  # noqa: E402
from manip_learning_ros.demonstration.segmentation import local_maxima, segment_demonstration  # noqa: E402
from manip_learning_ros.storage import atomic_write_bytes, read_json  # noqa: E402
from manip_learning_ros.demonstration.tracker_processing import accepted, process_session  # noqa: E402
from manip_learning_ros.demonstration.tracker_sessions import read_session_csv, read_setup_yaml  # noqa: E402

TASKS = ('place', 'chop', 'saw')
LAMBDAS = np.round(np.arange(0.0, 1.01, 0.1), 1)
FRAME_TOLERANCE = 3
PASS_DISTANCE = 0.01
SHIFTS = {'a) 5 cm in x': (0.05, 0.0, 0.0), 'b) 10 cm in y': (0.0, 0.10, 0.0),
          'c) 20 cm in x and y': (0.20, 0.20, 0.0)}


class Checks:
    def __init__(self):
        self.failed = []

    def __call__(self, ok, what):
        if not ok:
            self.failed.append(what)
        return 'ok' if ok else 'FAIL'


def load_demos():
    folder = share_path('data', 'demonstrations')
    ext, body = read_setup_yaml(os.path.join(folder, 'kinect_extrinsics.yaml'))
    demos = {}
    for task in TASKS:
        for role in ('train', 'test'):
            base = os.path.join(folder, f'{task}_{role}')
            results = accepted(process_session(read_session_csv(base + '.csv'), ext, body))
            if len(results) != 1:
                raise SystemExit(f'{base}.csv: expected one accepted demonstration, got {len(results)}')
            demos[(task, role)] = (results[0], read_json(base + '.json'))
    return demos


def write(out, name, text):
    atomic_write_bytes(os.path.join(out, name), text.encode())
    print(f'\n== {name}\n{text}')


def md_table(header, rows):
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c) for c in r) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def stroke_axis_peaks(positions, axis, prominence):
    return len(local_maxima(positions[:, axis], prominence))


def table_2_1(demos, out):
    rows, csv = [], ['lambda,' + ','.join(f'{t}_m2' for t in TASKS)]
    for lam in LAMBDAS:
        errs = []
        for task in TASKS:
            d, _ = demos[(task, 'train')]
            errs.append(segment_demonstration(d.stamps, d.palm, d.finger_gap, lam=lam).j_whole)
        rows.append([f'{lam:.1f}'] + [f'{e:.6f}' for e in errs])
        csv.append(f'{lam:.1f},' + ','.join(f'{e:.8f}' for e in errs))
    text = ('Table 2.1: whole-trajectory squared error J_whole = J_reach + J_mani + J_withdraw (m^2, sum over '
            'samples and x, y, z) of the learned model on the training sequence, per motion weight lambda '
            '(Eq. 2.6), N = 30 basis functions per DMP.\n\n')
    write(out, 'table_2_1.md', text + md_table(['lambda'] + [f'{t} (m^2)' for t in TASKS], rows))
    atomic_write_bytes(os.path.join(out, 'table_2_1.csv'), ('\n'.join(csv) + '\n').encode())


def segmentation_report(demos, out, check):
    rows, results = [], {}
    for task in TASKS:
        for role in ('train', 'test'):
            d, gt = demos[(task, role)]
            res = segment_demonstration(d.stamps, d.palm, d.finger_gap)
            results[(task, role)] = res
            dg, dr = res.t_grasp - gt['grasp_index'], res.t_release - gt['release_index']
            ok = check(abs(dg) <= FRAME_TOLERANCE and abs(dr) <= FRAME_TOLERANCE
                       and res.stroke_count == gt['stroke_count'], f'segmentation {task}_{role}')
            rows.append([f'{task}_{role}', gt['grasp_index'], res.t_grasp, f'{dg:+d}', gt['release_index'],
                         res.t_release, f'{dr:+d}', gt['stroke_count'], res.stroke_count,
                         res.n_manipulation_segments, ok])
    text = (f'Automatic segmentation (Sec. 2.3.3, lambda = 0.5) against the generator ground truth (grasp / '
            f'release frame = centre of the dwell). Check: within {FRAME_TOLERANCE} frames and stroke count '
            'equal.\n\n')
    write(out, 'segmentation.md', text + md_table(
        ['sequence', 'grasp gt', 'grasp', 'off', 'release gt', 'release', 'off', 'strokes gt', 'strokes',
         'manip. segments', 'check'], rows))
    return results


def keypoint_report(demos, seg, out, check):
    rows = []
    for task in TASKS:
        for role in ('train', 'test'):
            d, _ = demos[(task, role)]
            res = seg[(task, role)]
            single = segment_fit_error(d.palm[res.t_grasp:res.t_release + 1])
            ok = check(res.j_mani <= single * (1 + 1e-9) and (task == 'place' or res.j_mani < 0.5 * single),
                       f'key points vs single DMP {task}_{role}')
            rows.append([f'{task}_{role}', res.n_manipulation_segments, f'{res.j_mani:.6f}', f'{single:.6f}',
                         f'{single / max(res.j_mani, 1e-300):.1f}', ok])
    text = ('Manipulation phase (t_grasp..t_release): squared error (m^2) of the key-point model '
            '(Algorithm 1, one DMP per segment) against ONE DMP with 30 basis functions for the whole phase. '
            'Check: never worse, and at least 2x better for the periodic tasks.\n\n')
    write(out, 'keypoint_vs_single_dmp.md', text + md_table(
        ['sequence', 'segments', 'J key points', 'J one DMP', 'ratio', 'check'], rows))


def plot_xyz(ax_row, t_obs, obs, t_gen, gen, title):
    for i, ax in enumerate(ax_row):
        ax.plot(t_obs, obs[:, i], 'k-', lw=1, label='observed test')
        ax.plot(t_gen, gen[:, i], 'r--', lw=1.2, label='generated')
        ax.set_ylabel(f'{"xyz"[i]} (m)')
    ax_row[0].set_title(title)
    ax_row[-1].set_xlabel('t (s)')


def fig_2_5(demos, seg, skills, out, check):
    rows = []
    for task in TASKS:
        d, _ = demos[(task, 'test')]
        res = seg[(task, 'test')]
        t = d.stamps - d.stamps[0]
        grasp, release = d.palm[res.t_grasp], d.palm[res.t_release]
        durations = (t[res.t_grasp], t[res.t_release] - t[res.t_grasp], t[-1] - t[res.t_release])
        m = generate(skills[task], d.palm[0], grasp, release, durations)
        dg = np.linalg.norm(m.positions - grasp, axis=1).min()
        dr = np.linalg.norm(m.positions - release, axis=1).min()
        n = min(len(t), len(m.times))
        rms = float(np.sqrt(np.mean(np.sum((m.positions[:n] - d.palm[:n]) ** 2, axis=1))))
        ok = check(np.allclose(m.positions[0], d.palm[0]) and dg < PASS_DISTANCE and dr < PASS_DISTANCE,
                   f'fig 2.5 {task}')
        rows.append([task, f'{1000 * dg:.1f}', f'{1000 * dr:.1f}', f'{m.times[-1]:.2f}', f'{t[-1]:.2f}',
                     f'{100 * rms:.1f}', ok])
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        plot_xyz(axes, t, d.palm, m.times, m.positions,
                 f'Fig. 2.5 {task}: generated (trained on {task}_train) vs observed {task}_test')
        axes[0].legend(loc='best', fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(out, f'fig_2_5_{task}.png'), dpi=110)
        plt.close(fig)
    text = ('Fig. 2.5: the model learned on the training sequence generates the test sequence given its start, '
            'its grasp / release locations and its phase durations (from the automatic segmentation of the '
            'test sequence). Distances are the closest approach of the generated path to the test grasp / '
            'release location; RMS is the per-sample distance to the observed test trajectory (the two '
            'demonstrators differ in style, stroke count and amplitude, so it is not expected to vanish). '
            f'Check: starts at the start, passes within {100 * PASS_DISTANCE:.0f} cm of grasp and release.\n\n')
    write(out, 'fig_2_5.md', text + md_table(
        ['task', 'grasp dist (mm)', 'release dist (mm)', 'T generated (s)', 'T test (s)', 'RMS (cm)',
         'check'], rows))


def fig_2_6(demos, skills, out, check):
    d, gt = demos[('chop', 'train')]
    skill = skills['chop']
    mani = (d.stamps - d.stamps[0] >= skill.key_times[0]) & (d.stamps - d.stamps[0] <= skill.key_times[-1])
    amp = float(np.min(gt['stroke_amplitudes']))
    demo_peaks = stroke_axis_peaks(d.palm[mani], 2, 0.5 * amp)
    rows = []
    fig = plt.figure(figsize=(13, 4.5))
    for k, (label, shift) in enumerate(SHIFTS.items()):
        grasp, release = skill.key_positions[0] + shift, skill.key_positions[-1] + shift
        m = generate(skill, d.palm[0], grasp, release, skill.duration)
        dg = np.linalg.norm(m.positions - grasp, axis=1).min()
        dr = np.linalg.norm(m.positions - release, axis=1).min()
        gen_mani = m.positions[[p == 'manipulation' for p in m.phases]]
        peaks = stroke_axis_peaks(gen_mani, 2, 0.5 * amp)
        shape = float(np.abs((gen_mani - gen_mani[0]) - (d.palm[mani][:len(gen_mani)] - d.palm[mani][0])).max()) \
            if len(gen_mani) == int(mani.sum()) else float('nan')
        ok = check(np.allclose(m.positions[0], d.palm[0]) and dg < PASS_DISTANCE and dr < PASS_DISTANCE
                   and peaks == gt['stroke_count'] == demo_peaks, f'fig 2.6 {label}')
        rows.append([label, f'{np.linalg.norm(m.positions[0] - d.palm[0]) * 1000:.2f}', f'{1000 * dg:.1f}',
                     f'{1000 * dr:.1f}', f'{gt["stroke_count"]}', f'{demo_peaks}', f'{peaks}',
                     f'{1000 * shape:.1f}', ok])
        ax = fig.add_subplot(1, 3, k + 1, projection='3d')
        ax.plot(*d.palm.T, 'k-', lw=0.8, label='demonstration')
        ax.plot(*m.positions.T, 'r-', lw=1.0, label='generated')
        ax.scatter(*grasp, c='g', s=30, label='new grasp')
        ax.scatter(*release, c='b', s=30, marker='^', label='new release')
        ax.set_title(f'{label}', fontsize=9)
        ax.set_xlabel('x')
        ax.set_ylabel('y')
        ax.set_zlabel('z')
        if k == 0:
            ax.legend(fontsize=7, loc='upper left')
    fig.suptitle('Fig. 2.6: chop generated for a shifted object')
    fig.tight_layout()
    fig.savefig(os.path.join(out, 'fig_2_6.png'), dpi=110)
    plt.close(fig)
    text = ('Fig. 2.6: chop model, object (grasp and release) shifted on the table; same start and duration '
            'as the demonstration. Strokes = peaks of z during manipulation with prominence >= half the '
            'smallest demonstrated stroke amplitude; shape = largest deviation of the manipulation path, '
            'relative to its grasp point, from the demonstration\'s. Check: starts at the given start, within '
            f'{100 * PASS_DISTANCE:.0f} cm of the new grasp and release, same stroke count.\n\n')
    write(out, 'fig_2_6.md', text + md_table(
        ['shift', 'start err (mm)', 'grasp dist (mm)', 'release dist (mm)', 'strokes gt', 'strokes demo',
         'strokes generated', 'shape dev (mm)', 'check'], rows))


def grammar_report(demos, seg, out, check):
    text, fig = [], plt.figure(figsize=(10, 4))
    for k, task in enumerate(('chop', 'saw')):
        name = task.capitalize()
        lab = label_primitives([seg[(task, r)].dmps for r in ('train', 'test')], task=name)
        grammar = induce_grammar(lab.sequences)
        expected = f'S -> Reach X Withdraw\nX -> {name}1 {name}2 X | {name}1 {name}2'
        ok = check(str(grammar) == expected and all(grammar.accepts(s) for s in lab.sequences),
                   f'grammar {task}')
        text.append(f'### {name}\n\nLabel sequences (train, test):\n\n' +
                    ''.join(f'    {" ".join(s)}\n' for s in lab.sequences) +
                    f'\nInduced grammar ({ok}):\n\n' + ''.join(f'    {line}\n' for line in str(grammar).splitlines()))
        ax = fig.add_subplot(1, 2, k + 1)
        labels = np.array(lab.labels)
        for lbl, mk in zip(['Reach', 'Withdraw', f'{name}1', f'{name}2'], 'o^sD'):
            sel = labels == lbl
            ax.scatter(lab.points[sel, 0], lab.points[sel, 1], marker=mk, label=lbl)
        ax.set_title(f'{name}: DMPs in 2-D PCA space')
        ax.set_xlabel('PC 1')
        ax.set_ylabel('PC 2')
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out, 'fig_2_8.png'), dpi=110)
    plt.close(fig)
    write(out, 'grammar.md', 'Grammar induction (Sec. 2.4.4) from the DMPs of both sequences.\n\n' + '\n'.join(text))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default=os.path.join(share_dir(), 'report', 'ch2'))
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    check = Checks()
    demos = load_demos()
    table_2_1(demos, args.out)
    seg = segmentation_report(demos, args.out, check)
    keypoint_report(demos, seg, args.out, check)
    skills = {task: learn_skill(demos[(task, 'train')][0].stamps, demos[(task, 'train')][0].palm,
                                demos[(task, 'train')][0].finger_gap, name=task) for task in TASKS}
    fig_2_5(demos, seg, skills, args.out, check)
    fig_2_6(demos, skills, args.out, check)
    grammar_report(demos, seg, args.out, check)
    if check.failed:
        print('\nFAILED checks: ' + '; '.join(check.failed))
        return 1
    print(f'\nall checks passed; report in {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
