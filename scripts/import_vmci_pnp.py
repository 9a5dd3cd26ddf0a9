#!/usr/bin/env python3
"""Import the vMCI pick-and-place motion-capture recordings into manip_learning_ros hand-tracker sessions.

Source
    GitHub dfki-ric/vMCI_segmentation, commit 5b2c932f583e7f49409f2782ed3623c0be8c828b (2022-11-04),
    examples/data/pick_and_place_mocap_data/subject{1,2,3}_run{N}.tsv (+ *_manually_segmented.json).
    Qualisys export (TSV, mm, 60 Hz), recorded 2015-11-12, Robotics Group, University of Bremen / DFKI.
    Cite: L. Gutzeit, F. Kirchner, "Unsupervised Segmentation of Human Manipulation Building Blocks"
    (refs.bib of the repository), and Senger et al., ICPR 2014 (vMCI).
Licence
    BSD 3-Clause ("Copyright 2018-2022 Lisa Gutzeit (Robotics Research Group, University of Bremen)",
    LICENSE at the repository root; the data files ship in the same repository under it). Redistribution
    in source or binary form is permitted if the copyright notice, the conditions and the disclaimer are
    retained (data/real_demonstrations/vmci_pnp/raw/LICENSE stays next to the data) and the names are not
    used for endorsement.
Task
    One person (right hand) per file: reach forward to a box on a shelf, grasp, carry it to a table on the
    right, release, hand to the side ("move_to_rest_right"), reach for the box on the table, grasp, carry it
    back to the shelf, release, hand down to rest. Two grasp/release cycles per run (object carried:
    thesis "Place" style). 3 subjects: 9 + 6 + 6 runs = 21 runs, 42 grasp/release cycles.

Marker mapping (Qualisys labels)
    palm   = centroid of 'Hand top', 'Hand right', 'Hand left' (three markers on the back of the hand,
             the dorsum; NOT offset towards the palm surface: about 2-3 cm dorsal of a markerless tracker's
             palm centre). NaN if any of the three is missing.
    thumb  = 'Thumb'  (fingertip marker; the data set does not say where on the finger, the thumb-index
             distance of 35-173 mm is consistent with tip markers)
    index  = 'Index'
    'Middle' (middle fingertip) is not used.
    object = 'Box back', 'Box left' (two markers on the box) -> ground truth only, not written to the CSV.
    A missing marker is an empty field in the TSV; it stays NaN (nothing is filled or interpolated across).

Resampling
    From the 60 Hz source stamps ('Time' column) onto a uniform 30 Hz grid by linear interpolation between
    the two neighbouring source frames; an output sample is NaN if either neighbour is NaN (no gap is
    bridged). No extra filtering (60 -> 30 Hz, hand motion has no content near 15 Hz).

Placement (lab frame -> robot base -> camera frame of kinect_extrinsics.yaml)
    Lab frame: Qualisys, Z up (checked per run: the median upper-arm vector, shoulder -> elbow, points down).
    Per subject one rigid transform (rotation about the vertical + translation, no scaling):
      forward f = horizontal direction from the torso (mean of 'Back top/right/left' in the first 0.5 s of
                  each run) to the box's first rest position (on the shelf, the labelled "approach_forward"
                  target), averaged over the subject's runs;
      f -> base -x (the demonstrator faces the robot), up -> base +z, the subject's left -> base -y
      (so the right hand works on the robot's left, +y, as in the synthetic sets with 'mirror_facing');
      body centre = torso + 0.10 m along f (the back markers sit on the back) -> the set-up's
      demonstrator_centre (x, y) (1.45, 0.0 in the shipped kinect_extrinsics.yaml);
      vertical: the box's rest height on the table (its lowest rest position) -> base z = TABLE_Z (0.0 m).
    Then p_cam = R^T (p_base - t) with T_base_camera of the set-up file. The set-up used is written beside
    the session CSVs as kinect_extrinsics.yaml (found there by tracker_sessions.load_demonstrations and by
    the replay service: tracker_sessions.resolve_setup), with the robot centre c_r of its body frame set to
    ROBOT_CENTRE (p_robot = c_r + M (p_base - c_d), Sec. 2.3.1): the person's movement is reproduced about a
    point beside Baxter's left shoulder, 0.35 m below the base origin. About the base origin (the shipped
    synthetic set-up's c_r) the shelf end lies 0.5-0.6 m above the table and 0.75-0.85 m in front of the
    base, the table end 0.1 m in front of it: out of the left arm's reach with the gripper down at both ends
    (34 of 40 samples of a generated subject2 movement have no IK solution). Translations on a 5 cm grid
    (x -0.4..0.4, y -0.4..0.6, z -0.7..0.2 m) were ranked by the share of subject1-2 palm samples inside the
    gripper-down reachable set (IK on a 10 cm grid); the best few were checked on the 30 repetitions learned
    from subject1-2, 90 generated movements (own grasp / release, and both moved 3 cm in x or in y): with
    ROBOT_CENTRE 85 of 90 have a continuous gripper-down IK path within 0.9 x the joint velocity limits at
    4 x the demonstrated time (the other 5 exceed them by at most 1.06 x), 90 of 90 at 5 x; (0, 0.35, -0.35)
    82 of 90 at 5 x (the shelf end at x 0.81-0.84 out of reach), (-0.1, 0.35, -0.35) 71 and (-0.05, 0.3, -0.4)
    67 of 90 at 4 x. A translation only: every segmentation result is the same as about the base origin (a
    rotation would change Algorithm 1's bounding-box extents). subject3 played no part.

Ground truth (independent of the finger gap, written to <name>.groundtruth.json)
    From the box markers: the box's speed (5-frame centred moving average of the positions, 60 Hz), moving
    intervals where the speed > 100 mm/s, merged across gaps < 0.3 s and kept if the box is displaced
    > 100 mm; the onset is walked back and the end forward while the speed > 20 mm/s.
    grasp = box starts moving, release = box comes to rest (what the issue asks for). Also given:
    the dataset authors' manual segmentation (labelled independently of this project): the window between
    the end of 'approach_*' and the start of 'move_obj_*' (grasp), and between the end of 'move_obj_*' and
    the start of 'move_to_rest_*' (release), in the same session time base.

Usage
    .venv/bin/python scripts/import_vmci_pnp.py [--raw DIR] [--out DIR] [--setup kinect_extrinsics.yaml]
                                                [--subjects 1 2 3] [--gap 2.0]
    Reads data/real_demonstrations/vmci_pnp/raw/ (the unchanged source files, committed with their LICENSE)
    and writes data/real_demonstrations/vmci_pnp/vmci_pnp_subject<N>.csv (one session per subject, one
    demonstration index per run, runs 2 s apart), <name>.groundtruth.json and kinect_extrinsics.yaml.
    Without the raw folder it exits with a message saying where to get the files.
"""
import argparse
import glob
import json
import os
import re
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_learning_ros.demonstration.tracker_processing import BodyFrame, TrackerSession  # noqa: E402
from manip_learning_ros.demonstration.tracker_sessions import SETUP_FILE, read_setup_yaml, write_session_csv, \
    write_setup_yaml  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402

HERE = share_path('data', 'real_demonstrations', 'vmci_pnp')

SOURCE = {'repository': 'https://github.com/dfki-ric/vMCI_segmentation',
          'commit': '5b2c932f583e7f49409f2782ed3623c0be8c828b',
          'path': 'examples/data/pick_and_place_mocap_data/',
          'licence': 'BSD-3-Clause (Copyright 2018-2022 Lisa Gutzeit, Robotics Research Group, University of Bremen)'}
RATE = 30.0
TABLE_Z = 0.0          # base-frame height of the box's rest position on the table (m)
BODY_DEPTH = 0.10      # torso (back markers) -> body centre, along the subject's forward direction (m)
ROBOT_CENTRE = (-0.05, 0.35, -0.35)  # body frame c_r: where the robot reproduces the movement (m)
MOVE_ON, MOVE_OFF = 100.0, 20.0   # box speed thresholds (mm/s)
MIN_DISPLACEMENT = 100.0          # a transport moves the box at least this far (mm)
MERGE_GAP = 0.3                   # s
NEAR = 10.0                       # box within this distance of a rest place (mm)


def read_qualisys_tsv(path):
    """Qualisys 3D TSV export -> (meta dict, times (N,), frames (N,), {marker: (N, 3) mm, NaN if missing})."""
    with open(path, encoding='utf-8-sig') as fh:
        lines = fh.read().splitlines()
    meta, k = {}, 0
    while k < len(lines) and not lines[k].startswith('Frame\t'):
        parts = lines[k].split('\t')
        meta[parts[0]] = parts[1:]
        k += 1
    if k == len(lines):
        raise ValueError(f'{path}: no "Frame" header line')
    header = [h for h in lines[k].split('\t') if h]
    rows = []
    for line in lines[k + 1:]:
        if not line.strip():
            continue
        fields = line.split('\t')[:len(header)]
        fields += [''] * (len(header) - len(fields))
        rows.append([float(x) if x.strip() not in ('', 'null', 'NaN', 'nan') else np.nan for x in fields])
    data = np.array(rows, dtype=float)
    markers = {}
    for name in meta['MARKER_NAMES']:
        cols = [header.index(f'{name} {ax}') for ax in 'XYZ']
        markers[name] = data[:, cols]
    rate = float(meta['FREQUENCY'][0])
    return meta, data[:, header.index('Time')], data[:, header.index('Frame')].astype(int), markers, rate


def moving_average_nan(x, w):
    """Centred moving average over w frames; NaN where any sample in the window is NaN."""
    pad = w // 2
    xp = np.pad(x, ((pad, pad), (0, 0)), mode='edge')
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), xp]), axis=0)
    return (c[w:] - c[:-w]) / w


def resample(t_src, x_src, t_new):
    """Linear interpolation, NaN where either neighbouring source sample is NaN."""
    idx = np.clip(np.searchsorted(t_src, t_new, side='right') - 1, 0, len(t_src) - 2)
    t0, t1 = t_src[idx], t_src[idx + 1]
    a = np.clip((t_new - t0) / (t1 - t0), 0.0, 1.0)[:, None]
    return (1 - a) * x_src[idx] + a * x_src[idx + 1]   # NaN propagates from either neighbour


def box_events(t, markers, rate):
    """Transports of the box: list of (onset time, end time, displacement mm) from the box markers only."""
    speeds = []
    for name in ('Box back', 'Box left'):
        p = moving_average_nan(markers[name], 5)
        v = np.full(len(t), np.nan)
        v[1:-1] = np.linalg.norm(p[2:] - p[:-2], axis=1) / (t[2:] - t[:-2])
        speeds.append(v)
    with warnings.catch_warnings():        # frames where both box markers are missing stay NaN
        warnings.simplefilter('ignore', RuntimeWarning)
        speed = np.nanmean(np.vstack(speeds), axis=0)
        box = np.nanmean(np.stack([markers['Box back'], markers['Box left']]), axis=0)
    moving = np.nan_to_num(speed, nan=0.0) > MOVE_ON
    edges = np.flatnonzero(np.diff(np.r_[0, moving.astype(int), 0]))
    intervals = [[s, e - 1] for s, e in zip(edges[::2], edges[1::2])]
    merged = []
    for s, e in intervals:
        if merged and t[s] - t[merged[-1][1]] < MERGE_GAP:
            merged[-1][1] = e
        else:
            merged.append([s, e])
    events = []
    for s, e in merged:
        while s > 0 and np.nan_to_num(speed[s - 1], nan=0.0) > MOVE_OFF:
            s -= 1
        while e < len(t) - 1 and np.nan_to_num(speed[e + 1], nan=0.0) > MOVE_OFF:
            e += 1
        start = np.nanmedian(box[max(s - 12, 0):s + 1], axis=0)         # rest place before (0.2 s)
        end = np.nanmedian(box[e:e + 13], axis=0)                       # rest place after (0.2 s)
        disp = float(np.linalg.norm(end - start))
        if disp > MIN_DISPLACEMENT:
            d0 = np.linalg.norm(box[s:e + 1] - start, axis=1)
            d1 = np.linalg.norm(box[s:e + 1] - end, axis=1)
            left = s + int(np.argmax(np.nan_to_num(d0, nan=0.0) > NEAR))          # first frame > 10 mm off
            far = np.flatnonzero(np.nan_to_num(d1, nan=np.inf) > NEAR)
            arrived = s + (int(far[-1]) + 1 if len(far) else 0)                # from here on within 10 mm
            events.append((s, e, disp, left, min(arrived, e)))
    return events, box


def manual_windows(segments, frame_to_time):
    """Grasp/release windows from the authors' manual segmentation (whole segments, '_part' and 'idle' skipped)."""
    segs = sorted((s for s in segments if not s['label'].endswith('_part') and s['label'] != 'idle'),
                  key=lambda s: s['start index'])
    out = []
    for i, s in enumerate(segs):
        if s['label'].startswith('move_obj'):
            prev = [p for p in segs[:i] if p['label'].startswith('approach')]
            nxt = [n for n in segs[i + 1:] if n['label'].startswith('move_to_rest')]
            out.append({'label': s['label'],
                        'grasp_window': [frame_to_time(prev[-1]['end index']) if prev else None,
                                         frame_to_time(s['start index'])],
                        'release_window': [frame_to_time(s['end index']),
                                           frame_to_time(nxt[0]['start index']) if nxt else None]})
    return out


def facing_rotation(forwards):
    """(f, R) for a Z-up lab frame: f = the mean of the horizontal unit directions `forwards` the person
    faces, R (p_base = R @ p_lab, directions) maps f -> base -x (facing the robot), the person's left ->
    base -y, up -> base +z."""
    f = np.mean(forwards, axis=0)
    f[2] = 0.0
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0])
    return f, np.vstack([-f, -np.cross(up, f), up])


def subject_transform(runs, body):
    """Rigid lab(mm) -> base(m) transform for one subject (see module docstring)."""
    fwd, torso, table_z = [], [], []
    for r in runs:
        m, t = r['markers'], r['t']
        first = t < t[0] + 0.5
        back = np.nanmean(np.stack([m['Back top'], m['Back right'], m['Back left']]), axis=0)
        tor = np.nanmean(back[first], axis=0)
        arm = np.nanmedian(m['Elbow'] - m['Shoulder'], axis=0)
        if not arm[2] < -0.7 * np.linalg.norm(arm):
            raise ValueError(f"{r['name']}: upper arm does not mostly point down along lab -Z "
                             f'({arm.round(0).tolist()} mm): lab frame not Z-up?')
        box0 = np.nanmean(r['box'][first], axis=0)
        d = box0 - tor
        d[2] = 0.0
        fwd.append(d / np.linalg.norm(d))
        torso.append(tor)
        ev = r['events']
        rests = [box0] + [np.nanmedian(r['box'][e + 1:e + 13], axis=0) for (_, e, *_) in ev]
        table_z.append(min(p[2] for p in rests))       # the lower of the box's rest places: the table
    f, R = facing_rotation(fwd)
    body_lab = np.mean(torso, axis=0) + BODY_DEPTH * 1000.0 * f
    c_d = body.demonstrator_centre
    t_xy = c_d[:2] - (R @ body_lab / 1000.0)[:2]
    t_z = TABLE_Z - (R @ np.array([0, 0, np.mean(table_z)]) / 1000.0)[2]
    trans = np.array([t_xy[0], t_xy[1], t_z])
    return R, trans, {'forward_lab': f.round(4).tolist(), 'body_centre_lab_mm': body_lab.round(1).tolist(),
                      'table_rest_height_lab_mm': round(float(np.mean(table_z)), 1),
                      'R_base_lab': R.round(6).tolist(), 't_base_lab_m': trans.round(6).tolist()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--raw', default=os.path.join(HERE, 'raw'))
    ap.add_argument('--out', default=HERE)
    ap.add_argument('--setup', default=share_path('data', 'demonstrations', SETUP_FILE),
                    help='set-up YAML (default: the one of the shipped demonstrations)')
    ap.add_argument('--subjects', type=int, nargs='+', default=[1, 2, 3])
    ap.add_argument('--gap', type=float, default=2.0, help='pause inserted between runs in the session (s)')
    args = ap.parse_args(argv)
    if not os.path.isdir(args.raw):
        print(f'raw data not found at {args.raw}: get {SOURCE["path"]} of {SOURCE["repository"]} at commit '
              f'{SOURCE["commit"]} and copy its files (with the LICENSE) there', file=sys.stderr)
        return 2
    extrinsics, body = read_setup_yaml(args.setup)
    body = BodyFrame(body.demonstrator_centre, ROBOT_CENTRE, body.mapping)
    R_bc, t_bc = extrinsics.rotation, extrinsics.translation
    os.makedirs(args.out, exist_ok=True)
    write_setup_yaml(os.path.join(args.out, SETUP_FILE), extrinsics, body,
                     'Set-up of the imported vMCI pick-and-place sessions (written by scripts/import_vmci_pnp.py).')
    summary = []
    for subj in args.subjects:
        files = sorted(glob.glob(os.path.join(args.raw, f'subject{subj}_run*.tsv')),
                       key=lambda p: int(re.search(r'run(\d+)', p).group(1)))
        runs = []
        for path in files:
            meta, t, frames, markers, rate = read_qualisys_tsv(path)
            events, box = box_events(t, markers, rate)
            seg_path = path[:-4] + '_manually_segmented.json'
            segments = json.load(open(seg_path)) if os.path.exists(seg_path) else []
            runs.append({'name': os.path.basename(path)[:-4], 'meta': meta, 't': t, 'frames': frames,
                         'markers': markers, 'rate': rate, 'events': events, 'box': box, 'segments': segments})
        R, trans, placement = subject_transform(runs, body)

        def to_cam(p_mm):
            p_base = p_mm @ R.T / 1000.0 + trans
            return (p_base - t_bc) @ R_bc     # R^T (p - t), row vectors

        name = f'vmci_pnp_subject{subj}'
        S, D, P, T, I = [], [], [], [], []
        gt_demos, offset = [], 0.0
        for k, r in enumerate(runs):
            m, t = r['markers'], r['t']
            palm = np.mean(np.stack([m['Hand top'], m['Hand right'], m['Hand left']]), axis=0)  # NaN if any NaN
            grid = np.arange(t[0], t[-1] + 1e-9, 1.0 / RATE)
            stamps = offset + (grid - t[0])
            S.append(stamps)
            D.append(np.full(len(grid), k))
            for acc, x in ((P, palm), (T, m['Thumb']), (I, m['Index'])):
                acc.append(to_cam(resample(t, x, grid)))
            to_session = lambda tt, r=r, offset=offset: None if tt is None else round(offset + tt - r['t'][0], 4)
            frame_time = lambda fr, r=r: float(r['t'][0] + (fr - r['frames'][0]) / r['rate'])
            cycles = []
            for (s, e, disp, left, arrived) in r['events']:
                cycles.append({'grasp': to_session(t[s]), 'release': to_session(t[e]),
                               'grasp_frame30': int(round((t[s] - t[0]) * RATE)),
                               'release_frame30': int(round((t[e] - t[0]) * RATE)),
                               'box_left_rest_10mm': to_session(t[left]),
                               'box_within_10mm_of_final_rest': to_session(t[arrived]),
                               'box_displacement_mm': round(disp, 1)})
            manual = manual_windows(r['segments'], frame_time)
            for w in manual:
                w['grasp_window'] = [to_session(x) for x in w['grasp_window']]
                w['release_window'] = [to_session(x) for x in w['release_window']]
            if len(cycles) != 2:
                print(f"warning: {r['name']}: {len(cycles)} box transports found (expected 2)", file=sys.stderr)
            gt_demos.append({'demo': k, 'run': r['name'], 'start': round(offset, 4),
                             'end': round(float(stamps[-1]), 4), 'source_rate_hz': r['rate'],
                             'recorded': ' '.join(r['meta'].get('TIME_STAMP', [])[:1]),
                             'cycles': cycles, 'manual_segmentation': manual})
            offset = float(stamps[-1]) + args.gap
        cat = lambda L: np.concatenate(L, axis=0)
        write_session_csv(os.path.join(args.out, name + '.csv'),
                          TrackerSession(cat(S), cat(P), cat(T), cat(I), demo=cat(D), name=name))
        gt = {'name': name, 'source': SOURCE, 'subject': subj, 'stamp_unit': 's', 'rate_hz': RATE,
              'definition': {'grasp': 'box markers start moving (speed > 100 mm/s, walked back while > 20 mm/s)',
                             'release': 'box markers come to rest (walked forward while speed > 20 mm/s)',
                             'box_left_rest_10mm': 'first time the box is > 10 mm from its rest place before',
                             'box_within_10mm_of_final_rest': 'from this time on the box stays within 10 mm of '
                                                              'its rest place after (placed, before settling)',
                             'frame30': 'index on the 30 Hz grid counted from the start of that demonstration',
                             'manual_segmentation': "dataset authors' labels: grasp_window = [end of approach_*, "
                                                    'start of move_obj_*], release_window = [end of move_obj_*, '
                                                    'start of move_to_rest_*]',
                             'not_used': 'finger gap (thumb/index) is never used here'},
              'placement': placement, 'demos': gt_demos}
        with open(os.path.join(args.out, name + '.groundtruth.json'), 'w') as fh:
            json.dump(gt, fh, indent=1)
            fh.write('\n')
        n_cycles = sum(len(d['cycles']) for d in gt_demos)
        summary.append((name, len(runs), n_cycles, int(sum(len(s) for s in S))))
    for name, n_runs, n_cycles, n_frames in summary:
        print(f'{name}: {n_runs} demonstrations (runs), {n_cycles} grasp/release cycles, {n_frames} frames at 30 Hz')
    return 0


if __name__ == '__main__':
    sys.exit(main())
