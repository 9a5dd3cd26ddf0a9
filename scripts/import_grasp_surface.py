#!/usr/bin/env python3
"""Import the TUM grasp-surface VICON recordings (hand + object markers) into manip_learning_ros hand-tracker
sessions, with an object-marker ground truth for grasp and release.

Source
    GitHub diegaso-xhc/Grasp_Surface_Detection_Tracking_and_Analysis, commit
    05c0d308d836b54c2a05837c0a2af89365fab391 (2023-09-11), Trials/MT_*.mat: 15 trials of 7 pseudonymised
    people (129F, 995W, AJZ8, F413, HKRD, T895, A5C6B22C1EE8D; 2 trials each, HKRD 3), each saved as one
    HMCL_lib Study object (MATLAB classdef, MCOS): st.subjects = {hand Subject, object Subject}, each with
    markers = {Marker: traj (N, 3) mm, traj_exist (N,), id_mk}. VICON, 16 cameras, 26 markers on the right
    hand, 4 markers ('Internal1-4') on a 3D-printed object. Developed by Diego Hidalgo C. (TUM).
    The EMBC2023_* files (re-saves and other takes of the same sessions) and the RH_* files (21 hand points
    only, no object) are not used.
Licence
    None given: the repository's README says "intended for research purposes only" (commercial use: ask the
    author). Nothing of it is committed here: this script reads a local clone (--repo or the environment
    variable GRASP_SURFACE_REPO) and writes the sessions to --out; without the clone it exits with code 2
    and a message. Reading the MCOS objects needs the PyPI package mat-io (in requirements-bench.txt, module
    matio; it pulls pandas and h5py): scipy.io.loadmat returns them as opaque bytes.
Frame rate
    Not stated anywhere in the repository or in the Study objects (HMCL_lib reads the trajectories from
    ViconNexus without the rate). ASSUMED 100 Hz, the VICON Nexus default (trials then last 10-23 s; the
    palm's peak speed is 0.1-0.4 m/s in the reach). If the true rate is r, every time here scales by
    100 / r, and so do the errors in frames at 30 Hz.
Task
    One grasp per trial: the hand starts at rest on the table, reaches for the object (Cylinder or
    Wine_glass), grasps it, lifts it 0.13-0.25 m, puts it back on the same spot, lets go and withdraws.
    The object is carried (thesis "Place" style: grasp and release dwells distinct, same place).

Marker mapping (HMCL_lib / Fit_MANO/config/markers_setting.json labels; Visualizations/Setup_markers.png)
    palm   = centroid of RH1-RH6, the six markers on the back of the hand (RH2-RH5 over the four knuckles,
             RH1 and RH6 proximal on the metacarpals): dorsal, about 2-3 cm above a markerless tracker's
             palm centre. NaN if any of the six is missing.
    thumb  = RTH3 (distal thumb phalanx, on the nail; 3 = most distal of RTH1-3, as Fit_MANO maps it to
             MANO vertex 727 near the thumb tip)
    index  = RIF3 (distal index phalanx, on the nail; MANO vertex 314)
    RWRA/RWRB (wrist), RFA1/RFA2 (forearm), RTF (middle), RRF (ring), RPF (little finger) are not used.
    object = Internal1-4 -> ground truth only, not written to the session.
    A missing marker (traj_exist false) stays NaN: nothing is filled here.

Resampling
    Source stamps t = k / 100 s; onto a uniform 30 Hz grid by linear interpolation between the two
    neighbouring source frames (import_vmci_pnp.resample: NaN if either neighbour is NaN). No filtering.

Placement (VICON lab frame -> robot base -> camera frame of kinect_extrinsics.yaml)
    Lab frame: Z up (checked per trial: the object's markers rest above z = 0 and it is lifted along +z), lab
    z = 0 at the table (the palm markers rest at z -8..+3 mm). Per person one rigid transform (rotation about
    the vertical + translation, no scaling), as in scripts/import_vmci_pnp.py:
      forward f = horizontal direction from the palm at rest (first 0.5 s) to the object's rest place,
                  averaged over the person's trials;
      f -> base -x (the demonstrator faces the robot), up -> base +z, the person's left -> base -y;
      body centre = the object's mean rest place - REACH (0.45 m) along f (there are no torso markers; the
                  objects stand 0.2-0.45 m in front of the resting hand) -> demonstrator_centre (x, y) of the
                  set-up; lab z = 0 (the table) -> base z = TABLE_Z (0.0 m);
    then p_cam = R^T (p_base - t) with T_base_camera of the set-up file, written beside the sessions, with
    the robot centre c_r of import_vmci_pnp (ROBOT_CENTRE) so that the movement is reproduced where Baxter's
    left arm reaches. A translation only changes the workspace warnings, never a segmentation result.

Ground truth (object markers only; the finger gap and the palm are never used)
    Written down before any segmentation run, and revised once before it, after a plot of this truth
    alone showed put-downs slower than 100 mm/s ending the first rule's grasp in mid-air.
    Object position = mean of its 4 markers in frames where all 4 exist (NaN otherwise); speed = centred
    difference of its 5-frame centred moving average (mm/s). Onset = the first frame with speed > 100 mm/s,
    walked back while speed > 20 mm/s; z_rest = the median object height over the 0.2 s before it; the
    object must rise > 50 mm above z_rest (else it was pushed, not grasped: search on); "down" = the first
    frame after that with z - z_rest <= 10 mm (back on the table; it is put back 2-30 mm from where it
    stood); release = from "down" walked forward while speed > 20 mm/s. grasp = onset (the object starts
    moving), release = it has come to rest on the table. One per trial (15 of 15 found). Also given: the
    first frame > 10 mm from the rest place and the frame from which it stays within 10 mm of its final
    rest place.

Usage
    .venv/bin/python scripts/import_grasp_surface.py --repo CLONE [--out DIR] [--setup kinect_extrinsics.yaml]
    Writes DIR/grasp_surface_<person>.csv (one session per person, one demonstration index per trial,
    trials 2 s apart), <name>.groundtruth.json and kinect_extrinsics.yaml (default DIR:
    /tmp/grasp_surface_sessions; never commit it).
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
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from import_vmci_pnp import ROBOT_CENTRE, TABLE_Z, facing_rotation, moving_average_nan, resample  # noqa: E402
from manip_learning_ros.demonstration.tracker_processing import BodyFrame, TrackerSession  # noqa: E402
from manip_learning_ros.demonstration.tracker_sessions import SETUP_FILE, read_setup_yaml, write_session_csv, \
    write_setup_yaml  # noqa: E402
from manip_learning_ros.paths import share_path  # noqa: E402

SOURCE = {'repository': 'https://github.com/diegaso-xhc/Grasp_Surface_Detection_Tracking_and_Analysis',
          'commit': '05c0d308d836b54c2a05837c0a2af89365fab391',
          'path': 'Trials/MT_*.mat',
          'licence': 'none given ("intended for research purposes only"): not redistributed, read from a clone'}
ENV_REPO = 'GRASP_SURFACE_REPO'
DEFAULT_OUT = '/tmp/grasp_surface_sessions'
SOURCE_RATE = 100.0       # Hz, ASSUMED (see the docstring)
RATE = 30.0
REACH = 0.45              # object rest place -> body centre, along -forward (m)
PALM_MARKERS = ('RH1', 'RH2', 'RH3', 'RH4', 'RH5', 'RH6')
THUMB_MARKER, INDEX_MARKER = 'RTH3', 'RIF3'
MOVE_ON, MOVE_OFF = 100.0, 20.0   # object speed thresholds (mm/s)
MIN_LIFT = 50.0                   # a grasp moves the object at least this far from its rest place (mm)
NEAR = 10.0                       # object within this distance of a rest place (mm)


def read_study(path):
    """{subject name: {marker name: (traj (N, 3) mm with NaN where missing)}} of one HMCL_lib Study .mat."""
    try:
        from matio import load_from_mat
    except ImportError as exc:
        raise SystemExit(f'{path}: the Study objects need the PyPI package mat-io (pip install -r requirements-bench.txt): {exc}')
    variables = load_from_mat(path, raw_data=True)
    if 'st' not in variables or getattr(variables['st'], 'classname', None) != 'Study':
        raise ValueError(f'{path}: no Study object "st" (found {sorted(k for k in variables if k[0] != "_")})')
    return study_markers(variables['st'])


def study_markers(study):
    """The marker trajectories of a Study object (anything with .properties like matio's MatlabOpaque):
    {subject: {marker: (N, 3) mm, NaN where traj_exist is false}}."""
    subjects = {}
    for subject in np.ravel(study.properties['subjects']):
        markers = {}
        for marker in np.ravel(subject.properties['markers']):
            traj = np.array(marker.properties['traj'], dtype=float).reshape(-1, 3)
            exist = np.ravel(marker.properties['traj_exist']).astype(bool)
            if exist.shape[0] != traj.shape[0]:
                raise ValueError(f'marker {marker.properties["id_mk"]}: {traj.shape[0]} samples, '
                                 f'{exist.shape[0]} existence flags')
            traj[~exist] = np.nan
            markers[str(np.ravel(marker.properties['id_mk'])[0])] = traj
        subjects[str(np.ravel(subject.properties['id_sub'])[0])] = markers
    return subjects


def split_hand_object(subjects, path=''):
    """(hand markers, object name, object markers): the hand is the subject with the palm markers."""
    hands = [s for s, m in subjects.items() if all(k in m for k in PALM_MARKERS + (THUMB_MARKER, INDEX_MARKER))]
    objects = [s for s in subjects if s not in hands]
    if len(hands) != 1 or len(objects) != 1:
        raise ValueError(f'{path}: expected one hand and one object subject, got {sorted(subjects)}')
    return subjects[hands[0]], objects[0], subjects[objects[0]]


def hand_points(markers):
    """(palm, thumb, index), each (N, 3) mm: see the marker mapping in the docstring."""
    palm = np.mean(np.stack([markers[k] for k in PALM_MARKERS]), axis=0)   # NaN if any is NaN
    return palm, markers[THUMB_MARKER], markers[INDEX_MARKER]


def object_position(markers):
    """Mean of the object's markers, NaN in frames where any is missing."""
    return np.mean(np.stack(list(markers.values())), axis=0)


def object_events(t, obj):
    """Grasps of the object from its position alone: list of (onset, release, left 10 mm, within 10 mm of
    the final rest) source frame indices and the lift (mm above the rest height). See the docstring."""
    p = moving_average_nan(obj, 5)
    speed = np.full(len(t), np.nan)
    speed[1:-1] = np.linalg.norm(p[2:] - p[:-2], axis=1) / (t[2:] - t[:-2])
    speed = np.nan_to_num(speed, nan=0.0)
    events, start = [], 0
    while True:
        fast = np.flatnonzero(speed[start:] > MOVE_ON)
        if not len(fast):
            return events
        s = onset = start + int(fast[0])
        while s > start and speed[s - 1] > MOVE_OFF:
            s -= 1
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            rest = np.nanmedian(obj[max(s - 20, 0):s + 1], axis=0)       # rest place before (0.2 s)
        height = obj[:, 2] - rest[2]              # NaN (object not seen) is neither up nor down
        with np.errstate(invalid='ignore'):
            up = np.flatnonzero(height[onset:] > MIN_LIFT)
        if not len(up):
            start = onset + 1                     # moved but not lifted: not a grasp, search on
            continue
        top = onset + int(up[0])
        with np.errstate(invalid='ignore'):
            down = np.flatnonzero(height[top:] <= NEAR)
        if not len(down):
            return events                         # never put back down within the recording
        e = top + int(down[0])
        while e < len(t) - 1 and speed[e + 1] > MOVE_OFF:
            e += 1
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            final = np.nanmedian(obj[e:e + 21], axis=0)                   # rest place after (0.2 s)
        off = np.nan_to_num(np.linalg.norm(obj[s:e + 1] - rest, axis=1), nan=0.0)
        far = np.flatnonzero(np.nan_to_num(np.linalg.norm(obj[s:e + 1] - final, axis=1), nan=np.inf) > NEAR)
        events.append((s, e, s + int(np.argmax(off > NEAR)), min(s + (int(far[-1]) + 1 if len(far) else 0), e),
                       float(np.nanmax(height[s:e + 1]))))
        start = e + 1


def person_transform(trials, body):
    """Rigid lab (mm) -> base (m) transform for one person (see the docstring)."""
    fwd, rests = [], []
    for tr in trials:
        first = tr['t'] < tr['t'][0] + 0.5
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            palm0 = np.nanmean(tr['palm'][first], axis=0)
            obj0 = np.nanmean(tr['object'][first], axis=0)
        if not (np.all(np.isfinite(palm0)) and np.all(np.isfinite(obj0))):
            raise ValueError(f"{tr['name']}: palm or object not seen in the first 0.5 s")
        lifted = np.nanmax(tr['object'][:, 2]) - obj0[2]
        if not (obj0[2] > 0.0 and lifted > MIN_LIFT):
            raise ValueError(f"{tr['name']}: object at rest z {obj0[2]:.0f} mm, lifted {lifted:.0f} mm along lab +z: "
                             'lab frame not Z-up with the table at z = 0?')
        d = obj0 - palm0
        d[2] = 0.0
        fwd.append(d / np.linalg.norm(d))
        rests.append(obj0)
    f, R = facing_rotation(fwd)
    body_lab = np.mean(rests, axis=0) - REACH * 1000.0 * f
    body_lab[2] = 0.0
    t_xy = body.demonstrator_centre[:2] - (R @ body_lab / 1000.0)[:2]
    trans = np.array([t_xy[0], t_xy[1], TABLE_Z])
    return R, trans, {'forward_lab': f.round(4).tolist(), 'body_centre_lab_mm': body_lab.round(1).tolist(),
                      'R_base_lab': R.round(6).tolist(), 't_base_lab_m': trans.round(6).tolist()}


def read_trials(repo):
    """{person: [trial dict]} from Trials/MT_*.mat of the clone, trials in file-name order."""
    people = {}
    for path in sorted(glob.glob(os.path.join(repo, 'Trials', 'MT_*.mat'))):
        m = re.match(r'MT_RH(?:and)?_([0-9A-Z]+)_\w+ (\d+)\.mat$', os.path.basename(path))
        if not m:
            raise ValueError(f'{path}: unexpected trial file name')
        hand, obj_name, obj_markers = split_hand_object(read_study(path), path)
        palm, thumb, index = hand_points(hand)
        obj = object_position(obj_markers)
        t = np.arange(len(palm)) / SOURCE_RATE
        people.setdefault(m.group(1), []).append(
            {'name': os.path.basename(path)[:-4], 'trial': m.group(2), 'object_name': obj_name, 't': t,
             'palm': palm, 'thumb': thumb, 'index': index, 'object': obj, 'events': object_events(t, obj)})
    return people


def write_person(out, person, trials, body, R_bc, t_bc, gap):
    """One person's session CSV and ground truth JSON; returns (name, trials, grasps, frames at 30 Hz)."""
    R, trans, placement = person_transform(trials, body)

    def to_cam(p_mm):
        return (p_mm @ R.T / 1000.0 + trans - t_bc) @ R_bc     # R_bc^T (p_base - t_bc), row vectors

    name = f'grasp_surface_{person}'
    S, D, P, T, I, demos, offset = [], [], [], [], [], [], 0.0
    for k, tr in enumerate(trials):
        t = tr['t']
        grid = np.arange(t[0], t[-1] + 1e-9, 1.0 / RATE)
        stamps = offset + grid - t[0]
        S.append(stamps)
        D.append(np.full(len(grid), k))
        for acc, x in ((P, tr['palm']), (T, tr['thumb']), (I, tr['index'])):
            acc.append(to_cam(resample(t, x, grid)))
        at = lambda i, offset=offset: round(offset + float(t[i] - t[0]), 4)
        cycles = [{'grasp': at(s), 'release': at(e), 'grasp_frame30': int(round((t[s] - t[0]) * RATE)),
                   'release_frame30': int(round((t[e] - t[0]) * RATE)), 'object_left_rest_10mm': at(left),
                   'object_within_10mm_of_final_rest': at(arrived), 'object_lift_mm': round(lift, 1)}
                  for s, e, left, arrived, lift in tr['events']]
        if len(cycles) != 1:
            print(f"warning: {tr['name']}: {len(cycles)} grasps of the object found (expected 1)", file=sys.stderr)
        demos.append({'demo': k, 'run': tr['name'], 'object': tr['object_name'], 'start': round(offset, 4),
                      'end': round(float(stamps[-1]), 4), 'source_rate_hz': SOURCE_RATE, 'cycles': cycles,
                      'manual_segmentation': []})
        offset = float(stamps[-1]) + gap
    cat = lambda L: np.concatenate(L, axis=0)
    write_session_csv(os.path.join(out, name + '.csv'), TrackerSession(cat(S), cat(P), cat(T), cat(I),
                                                                       demo=cat(D), name=name))
    truth = {'name': name, 'source': SOURCE, 'person': person, 'stamp_unit': 's', 'rate_hz': RATE,
             'source_rate_hz_assumed': SOURCE_RATE,
             'definition': {'grasp': 'object markers start moving (speed > 100 mm/s, walked back while > 20 mm/s)',
                            'release': 'object back within 10 mm of its rest height after a lift > 50 mm, then '
                                       'walked forward while speed > 20 mm/s (at rest)',
                            'object_left_rest_10mm': 'first time the object is > 10 mm from its rest place',
                            'object_within_10mm_of_final_rest': 'from this time on within 10 mm of its final rest',
                            'frame30': 'index on the 30 Hz grid counted from the start of that demonstration',
                            'not_used': 'finger gap and palm are never used here'},
             'placement': placement, 'demos': demos}
    with open(os.path.join(out, name + '.groundtruth.json'), 'w') as fh:
        json.dump(truth, fh, indent=1)
        fh.write('\n')
    return name, len(trials), sum(len(d['cycles']) for d in demos), int(sum(len(s) for s in S))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--repo', default=os.environ.get(ENV_REPO),
                    help=f'local clone of {SOURCE["repository"]} (default: ${ENV_REPO})')
    ap.add_argument('--out', default=DEFAULT_OUT)
    ap.add_argument('--setup', default=share_path('data', 'demonstrations', SETUP_FILE),
                    help='set-up YAML (default: the one of the shipped demonstrations)')
    ap.add_argument('--gap', type=float, default=2.0, help='pause inserted between trials in the session (s)')
    args = ap.parse_args(argv)
    if not args.repo or not glob.glob(os.path.join(args.repo, 'Trials', 'MT_*.mat')):
        print(f'grasp-surface recordings not found (--repo / ${ENV_REPO}: {args.repo!r}): clone '
              f'{SOURCE["repository"]} (commit {SOURCE["commit"][:8]}; no open licence, so it is not shipped) '
              'and pass its folder', file=sys.stderr)
        return 2
    extrinsics, body = read_setup_yaml(args.setup)
    body = BodyFrame(body.demonstrator_centre, ROBOT_CENTRE, body.mapping)
    os.makedirs(args.out, exist_ok=True)
    write_setup_yaml(os.path.join(args.out, SETUP_FILE), extrinsics, body,
                     'Set-up of the imported grasp-surface sessions (written by scripts/import_grasp_surface.py).')
    for person, trials in read_trials(args.repo).items():
        name, n_trials, n_grasps, n_frames = write_person(args.out, person, trials, body, extrinsics.rotation,
                                                          extrinsics.translation, args.gap)
        print(f'{name}: {n_trials} demonstrations (trials), {n_grasps} grasp/release cycles, {n_frames} frames '
              'at 30 Hz')
    return 0


if __name__ == '__main__':
    sys.exit(main())
