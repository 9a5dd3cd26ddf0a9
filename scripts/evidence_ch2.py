#!/usr/bin/env python3
"""Evidence for thesis chapter 2 (Sec. 2.4) on the shipped demonstrations (data/demonstrations) and on real
human recordings (data/real_demonstrations).

Writes report/ch2/: table_2_1.md/.csv (whole-trajectory error per task and lambda), segmentation.md
(GRASP / RELEASE / strokes against the ground truth, both sequences of every task),
keypoint_vs_single_dmp.md, fig_2_5_<task>.png (generated vs held-out test sequence), fig_2_6.png and
fig_2_6.md (object shifted), grammar.md and fig_2_8.png (DMP clusters, induced grammar), real_data.md
(ingest and segmentation of the vMCI pick-and-place motion capture, scripts/import_vmci_pnp.py, against
the box-marker ground truth; see real_data_report), real_data_grasp_surface.md (the second source,
scripts/import_grasp_surface.py, when $GRASP_SURFACE_REPO names a clone; see grasp_surface_report).  Prints
every table and exits non-zero if a check fails.

Usage: [GRASP_SURFACE_REPO=CLONE] .venv/bin/python scripts/evidence_ch2.py [--out report/ch2]
"""
import argparse
import glob
import os
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from manip_learning_ros.demonstration.dmp import segment_fit_error  # noqa: E402
from manip_learning_ros.demonstration.grammar_induction import induce_grammar, label_primitives  # noqa: E402
from manip_learning_ros.demonstration.hand_skill import generate, learn_skill  # noqa: E402
from manip_learning_ros.paths import share_dir, share_path  # noqa: E402
from manip_learning_ros.demonstration.segmentation import local_maxima, segment_demonstration, \
    segment_repetitions  # noqa: E402
from manip_learning_ros.storage import atomic_write_bytes, read_json  # noqa: E402
from manip_learning_ros.demonstration.tracker_processing import accepted, process_session  # noqa: E402
from manip_learning_ros.demonstration.tracker_sessions import load_demonstrations, read_session, \
    read_session_csv, read_setup_yaml, resolve_setup  # noqa: E402

import import_grasp_surface  # noqa: E402  (scripts/, beside this file)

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
            demos[(task, role)] = (results[0], read_json(base + '.truth.json'))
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
            'release frame = the carried object starts moving with the palm at the end of the grasp dwell / comes '
            f'to rest at the start of the release dwell). Check: within {FRAME_TOLERANCE} frames and '
            'stroke count equal.\n\n')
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


REAL = share_path('data', 'real_demonstrations', 'vmci_pnp')
REAL_SUBJECTS = (1, 2, 3)
HELD_OUT = 3            # subject3: never used while choosing a threshold; reported (eleventh look)
NOISE_LEVELS = (0.003, 0.005)
NOISE_SEEDS = 5
GRASP_SURFACE_TUNING = ('129F', '995W', 'AJZ8', 'F413')   # by name order, before tuning on it


def segment_real(demo):
    """Repetitions of one accepted demonstration in their order: (grasp time, release time, manipulation
    segments, J_whole) in session time, or (None, None, 0, reason) for one that does not segment; [(None,
    None, 0, reason)] when none does."""
    try:
        found, failed = segment_repetitions(demo.stamps, demo.palm, demo.finger_gap)
    except ValueError as exc:
        return [(None, None, 0, str(exc))]
    rows = [(a, (demo.stamps[a + r.t_grasp], demo.stamps[a + r.t_release], r.n_manipulation_segments, r.j_whole))
            for a, _, r in found] + [(a, (None, None, 0, reason)) for a, _, reason in failed]
    return [row for _, row in sorted(rows, key=lambda item: item[0])]


def structure(found):
    """Segment structure of a demonstration: (repetitions, manipulation segments of each)."""
    return (len(found), tuple(f[2] for f in found))


def outside_window(t, window):
    """Frames at 30 Hz from t to the manual window [a, b] (0 inside)."""
    a, b = window
    return 0.0 if a is None or b is None or a <= t <= b else 30.0 * min(abs(t - a), abs(t - b))


def real_recording(path, seed_base):
    """Clean and noisy evaluation of one imported session (CSV + <name>.groundtruth.json beside it; noise
    seeds seed_base + 0..4). Returns (rows per run, summary dict)."""
    truth = read_json(path[:-4] + '.groundtruth.json')
    results = load_demonstrations(path)
    runs, summary = [], {'runs': len(results), 'accepted': 0, 'cycles': 0, 'found': 0, 'grasp': [], 'release': [],
                         'manual': [], 'segments': [], 'j_whole': [], 'warned': 0,
                         'bridged': 0, 'stable': {n: [0, 0] for n in NOISE_LEVELS},
                         'stable_reps': {n: 0 for n in NOISE_LEVELS}}
    clean = {}
    for res, gt in zip(results, truth['demos']):
        summary['cycles'] += len(gt['cycles'])
        if not res.ok:
            runs.append([gt['run'], 'rejected: ' + res.reason] + [''] * 5)
            continue
        summary['accepted'] += 1
        summary['warned'] += bool(res.warnings)
        summary['bridged'] += len(res.source['bridged'])
        found = segment_real(res)
        clean[res.name] = structure(found)
        errors = []
        for k, cycle in enumerate(gt['cycles']):
            if k >= len(found) or found[k][0] is None:
                errors.append('missed')
                continue
            t_g, t_r, n_seg, j = found[k]
            dg, dr = round(30 * (t_g - cycle['grasp'])), round(30 * (t_r - cycle['release']))
            summary['found'] += 1
            summary['grasp'].append(dg)
            summary['release'].append(dr)
            manual = gt['manual_segmentation'][k] if k < len(gt['manual_segmentation']) else None
            if manual:
                summary['manual'].append(max(outside_window(t_g, manual['grasp_window']),
                                             outside_window(t_r, manual['release_window'])))
            summary['segments'].append(n_seg)
            summary['j_whole'].append(j)
            errors.append(f'{dg:+d} / {dr:+d}')
        runs.append([gt['run'], f'{len(found)} (truth {len(gt["cycles"])})', '; '.join(errors),
                     ' '.join(str(f[2]) for f in found), ' '.join(f'{f[3]:.2e}' if f[0] is not None else '-'
                                                                 for f in found),
                     len(res.source['bridged']), 'yes' if res.warnings else 'no'])
    session = read_session(path)
    for level in NOISE_LEVELS:
        same = {name: 0 for name in clean}
        same_reps = dict(same)
        for seed in range(NOISE_SEEDS):
            noisy = session.subset(np.arange(len(session)))
            rng = np.random.default_rng(seed_base + seed)
            for p in (noisy.palm, noisy.thumb, noisy.index):
                p += rng.normal(0.0, level, p.shape)
            for res in process_session(noisy, *resolve_setup(path)[:2]):
                if res.ok and res.name in same:
                    found = structure(segment_real(res))
                    same[res.name] += found == clean[res.name]
                    same_reps[res.name] += found[0] == clean[res.name][0]
        summary['stable'][level] = [sum(v >= NOISE_SEEDS - 1 for v in same.values()), len(same)]
        summary['stable_reps'][level] = sum(v >= NOISE_SEEDS - 1 for v in same_reps.values())
    return runs, summary


def pct(values, ok):
    values = np.asarray(values)
    return f'{np.mean(ok(values)):.0%}' if values.size else '-'


def real_data_report(out, check):
    """Real human recordings (issue 17): ingest and segmentation of the vMCI pick-and-place motion capture
    (3 people, Qualisys 60 Hz resampled to 30 Hz, placed in the camera frame of the shipped set-up) against
    the box-marker ground truth, decided before any run (grasp = the box starts moving, release = it comes to
    rest); the authors' manual phase labels as an unscored second truth. subject3 was held out: every
    threshold was chosen on subject1 and subject2 only; this is its eleventh look, not a clean hold-out."""
    if not os.path.isfile(os.path.join(REAL, 'vmci_pnp_subject1.csv')):
        print(f'\n== real_data.md skipped: no imported recordings in {REAL} '
              '(run scripts/import_vmci_pnp.py with the raw files in place)')
        return
    sessions = [(f'subject{subject}' + (' (held out, eleventh look)' if subject == HELD_OUT else ''),
                 os.path.join(REAL, f'vmci_pnp_subject{subject}.csv'), 1000 * subject) for subject in REAL_SUBJECTS]
    write(out, 'real_data.md', real_sessions_report(real_data_report.__doc__, sessions, check, 'real data'))


REAL_HEADER = ['recording', 'demos accepted', 'cycles found', 'grasp <= 3 fr', 'release <= 3 fr', 'both',
               'median grasp / release err (fr)', 'within manual window +-3 fr', 'segments (mean)',
               'J_whole (mean, m^2)', 'bridged finger gaps', 'workspace warnings', 'same structure 3 mm',
               'same structure 5 mm', 'same repetitions 3 mm', 'same repetitions 5 mm']


def real_sessions_report(doc, sessions, check, what):
    """The real-data table of sessions [(row name, session CSV, noise seed base)]: one row each, the goals
    of issue 17 over all of them, and the per-run details. doc's first paragraph heads it."""
    rows, details, total = [], [], {'runs': 0, 'accepted': 0, 'both': []}
    for name, path, seed_base in sessions:
        runs, s = real_recording(path, seed_base)
        g, r = np.asarray(s['grasp']), np.asarray(s['release'])
        both = (np.abs(g) <= FRAME_TOLERANCE) & (np.abs(r) <= FRAME_TOLERANCE)
        total['runs'] += s['runs']
        total['accepted'] += s['accepted']
        total['both'] += both.tolist()
        rows.append([name, f"{s['accepted']}/{s['runs']}", f"{s['found']}/{s['cycles']}",
                     pct(g, lambda v: np.abs(v) <= FRAME_TOLERANCE), pct(r, lambda v: np.abs(v) <= FRAME_TOLERANCE),
                     f'{both.mean():.0%}' if both.size else '-',
                     f'{np.median(g):+.1f} / {np.median(r):+.1f}' if g.size else '-',
                     pct(s['manual'], lambda v: v <= FRAME_TOLERANCE),
                     f"{np.mean(s['segments']):.1f}" if s['segments'] else '-',
                     f"{np.mean(s['j_whole']):.2e}" if s['j_whole'] else '-', s['bridged'],
                     f"{s['warned']}/{s['accepted']}"] +
                    [f"{s['stable'][n][0]}/{s['stable'][n][1]}" for n in NOISE_LEVELS] +
                    [f"{s['stable_reps'][n]}/{s['stable'][n][1]}" for n in NOISE_LEVELS])
        details.append(f'### {name}\n\n' + md_table(
            ['run', 'repetitions', 'grasp / release error (frames at 30 Hz)', 'segments', 'J_whole (m^2)',
             'bridged', 'workspace warning'], runs))
    accepted = total['accepted'] / total['runs']
    both = np.mean(total['both']) if total['both'] else 0.0
    check(accepted >= 0.9, f'{what}: >= 90 % of the demonstrations accepted')
    goals = (f'Goals (issue 17): >= 90 % accepted: {accepted:.0%} ({"met" if accepted >= 0.9 else "MISSED"}); '
             f'grasp and release within {FRAME_TOLERANCE} frames in >= 90 % of the cycles: {both:.0%} '
             f'({"met" if both >= 0.9 else "MISSED"}); same structure in >= 4 of 5 noise seeds: see the columns '
             '"same structure" (demonstrations with the same number of repetitions and of manipulation segments '
             'per repetition as without noise, in >= 4 of 5 seeds) and "same repetitions" (the number of '
             'repetitions only).\n\n')
    return (doc.split('\n\n')[0].replace('\n    ', ' ') + '\n\n'
            'Errors are detected minus truth, frames at 30 Hz (negative = early). A cycle counts once per '
            'grasp/release pair of the truth; cycles found = repetitions the split produced for it. Noise: '
            f'Gaussian, per coordinate, on the camera-frame palm and fingertips, {NOISE_SEEDS} seeds.\n\n'
            + goals + md_table(REAL_HEADER, rows) + '\n' + '\n'.join(details))


def grasp_surface_report(out, check):
    """Second source (issue 17): the TUM grasp-surface VICON recordings (7 people, one grasp - lift - put back
    per trial, 15 trials; scripts/import_grasp_surface.py: 100 Hz assumed, resampled to 30 Hz, placed in the
    camera frame) against the object-marker ground truth written down before any run (grasp = the object
    starts moving, release = it is back on the table and at rest). Split by name order before any tuning on
    it: rest_speed and noise_prominence of the segmentation were chosen on the tuning people
    (GRASP_SURFACE_TUNING); the held-out three were seen in aggregate with the code of 9c64d63 and of
    9a58415, so their table is a third look. Not
    shipped (no open licence): read from the clone named by $GRASP_SURFACE_REPO, imported into a temporary
    folder."""
    repo = os.environ.get(import_grasp_surface.ENV_REPO)
    if not repo or not glob.glob(os.path.join(repo, 'Trials', 'MT_*.mat')):
        print(f'\n== real_data_grasp_surface.md skipped: set {import_grasp_surface.ENV_REPO} to a clone of '
              f'{import_grasp_surface.SOURCE["repository"]} (not shipped: no open licence)')
        return
    with tempfile.TemporaryDirectory() as folder:
        if import_grasp_surface.main(['--repo', repo, '--out', folder]) != 0:
            check(False, 'grasp-surface import')
            return
        paths = sorted(glob.glob(os.path.join(folder, 'grasp_surface_*.csv')))
        sessions = [(os.path.basename(p)[len('grasp_surface_'):-4], p, 7000 + 100 * k) for k, p in enumerate(paths)]
        tuning = [row for row in sessions if row[0] in GRASP_SURFACE_TUNING]
        held_out = [(name + ' (held out, third look)', p, seed) for name, p, seed in sessions
                    if name not in GRASP_SURFACE_TUNING]
        write(out, 'real_data_grasp_surface.md',
              real_sessions_report(grasp_surface_report.__doc__, tuning, check, 'grasp-surface tuning')
              + '\n## Held out\n\n'
              + real_sessions_report(f'People {", ".join(row[0].split()[0] for row in held_out)}, held out.',
                                     held_out, check, 'grasp-surface held-out'))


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
    real_data_report(args.out, check)
    grasp_surface_report(args.out, check)
    if check.failed:
        print('\nFAILED checks: ' + '; '.join(check.failed))
        return 1
    print(f'\nall checks passed; report in {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
