"""The committed real recordings (data/real_demonstrations/vmci_pnp, scripts/import_vmci_pnp.py) and their
ingest: finger occlusion bridged instead of rejected, the human workspace's excursions warned about."""
import filecmp
import os
import subprocess
import sys

import numpy as np
import pytest

from manip_learning_ros.paths import share_path
from manip_learning_ros.demonstration.segmentation import segment_repetitions
from manip_learning_ros.storage import read_json
from manip_learning_ros.demonstration.tracker_processing import WORKSPACE_MAX, WORKSPACE_MIN
from manip_learning_ros.demonstration.tracker_processing import process_session
from manip_learning_ros.demonstration.tracker_sessions import load_demonstrations, read_session, resolve_setup

REAL = share_path('data', 'real_demonstrations', 'vmci_pnp')
SCRIPT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'scripts', 'import_vmci_pnp.py')
pytestmark = pytest.mark.skipif(not os.path.isdir(os.path.join(REAL, 'raw')), reason='raw vMCI files absent')


def test_committed_sessions_are_what_the_importer_writes(tmp_path):
    subprocess.run([sys.executable, SCRIPT, '--out', str(tmp_path)], check=True, capture_output=True)
    names = sorted(f for f in os.listdir(tmp_path))
    assert len(names) == 7
    for name in names:
        assert filecmp.cmp(tmp_path / name, os.path.join(REAL, name), shallow=False), name
    assert os.path.isfile(os.path.join(REAL, 'raw', 'LICENSE'))


def test_importer_without_raw_data_says_where_to_get_it(tmp_path):
    out = subprocess.run([sys.executable, SCRIPT, '--raw', str(tmp_path / 'missing'), '--out', str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 2 and 'dfki-ric/vMCI_segmentation' in out.stderr


def test_occluded_fingertips_are_bridged_and_the_workspace_warned_about():
    results = load_demonstrations(os.path.join(REAL, 'vmci_pnp_subject2.csv'))
    assert len(results) == 6 and all(r.ok for r in results)
    run2 = results[1]
    index = [b for b in run2.source['bridged'] if b['point'] == 'index']
    assert max(b['length'] for b in index) > 0.2          # rejected by the palm's max_gap before issue 17
    assert run2.repaired.sum() >= 6
    lo, hi = np.array(WORKSPACE_MIN), np.array(WORKSPACE_MAX)
    outside = [bool(np.any((r.palm < lo) | (r.palm > hi))) for r in results]
    assert [bool(r.warnings) for r in results] == outside and any(outside)   # the shelf end, 0.6 m up
    assert results[0].source['setup'] == os.path.join(REAL, 'kinect_extrinsics.yaml')


def test_carried_box_grasp_and_release_within_3_frames_on_the_tuning_people():
    """subject1-2 (the people the thresholds were chosen on; subject3 stays out of the suite): grasp = the box
    starts moving, release = it comes to rest (box markers, never seen by the segmentation)."""
    both = []
    for subject in (1, 2):
        path = os.path.join(REAL, f'vmci_pnp_subject{subject}.csv')
        truth = read_json(path[:-4] + '.groundtruth.json')
        for demo, gt in zip(load_demonstrations(path), truth['demos']):
            found, failed = segment_repetitions(demo.stamps, demo.palm, demo.finger_gap)
            assert len(found) == len(gt['cycles']) and not failed, gt['run']
            for (a, _, res), cycle in zip(found, gt['cycles']):
                errors = (30.0 * (demo.stamps[a + res.t_grasp] - cycle['grasp']),
                          30.0 * (demo.stamps[a + res.t_release] - cycle['release']))
                both.append(max(abs(e) for e in errors) <= 3.5)
    assert len(both) == 30 and sum(both) >= 27


def test_segment_structure_survives_3_mm_of_added_noise():
    """subject2 (a tuning person): every run has the same repetitions and manipulation segments per repetition
    as without noise in >= 4 of 5 seeds of 3 mm Gaussian noise on the camera-frame palm and fingertips."""
    path = os.path.join(REAL, 'vmci_pnp_subject2.csv')

    def structure(demo):
        try:
            found, failed = segment_repetitions(demo.stamps, demo.palm, demo.finger_gap)
        except ValueError:
            return None
        rows = [(a, res.n_manipulation_segments) for a, _, res in found] + [(a, None) for a, _, _ in failed]
        return tuple(n for _, n in sorted(rows, key=lambda row: row[0]))
    clean = {demo.name: structure(demo) for demo in load_demonstrations(path)}
    same = dict.fromkeys(clean, 0)
    session = read_session(path)
    for seed in range(5):
        noisy = session.subset(np.arange(len(session)))
        rng = np.random.default_rng(2000 + seed)
        for p in (noisy.palm, noisy.thumb, noisy.index):
            p += rng.normal(0.0, 0.003, p.shape)
        for demo in process_session(noisy, *resolve_setup(path)[:2]):
            same[demo.name] += demo.ok and structure(demo) == clean[demo.name]
    assert len(same) == 6 and min(same.values()) >= 4, same
