"""scripts/import_grasp_surface.py without the (unshipped) recordings: the Study object's marker layout on a
synthetic grasp - lift - put back, the object-marker ground truth, the session it writes, the missing clone."""
import json
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from manip_learning_ros.demonstration.tracker_sessions import SETUP_FILE, read_session, read_setup_yaml
from manip_learning_ros.paths import share_path

SCRIPTS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'scripts')
sys.path.insert(0, SCRIPTS)
import import_grasp_surface as igs  # noqa: E402

RATE = igs.SOURCE_RATE
GRASP, RELEASE = 300, 800          # source frames: the object starts moving / is back at rest
N = 1100


def smooth_step(t, a, b):
    s = np.clip((t - a) / (b - a), 0.0, 1.0)
    return s * s * (3 - 2 * s)


def synthetic_study(missing_thumb=()):
    """A Study-like object (matio MatlabOpaque: .properties) of one trial: the hand reaches 0.3 m forward
    (lab +y), the object (4 markers) is lifted 0.2 m between GRASP and RELEASE and put back 15 mm aside."""
    k = np.arange(N)
    lift = 200.0 * (smooth_step(k, GRASP, 500) - smooth_step(k, 600, RELEASE))
    slide = 15.0 * smooth_step(k, GRASP, RELEASE)
    obj = np.stack([400.0 + slide, 900.0 + 0 * k, 100.0 + lift], axis=1)
    reach = 300.0 * (smooth_step(k, 50, GRASP) - smooth_step(k, RELEASE, 1050))
    palm = np.stack([400.0 + 0 * k, 600.0 + reach, 40.0 + lift * (k > GRASP) * (k < RELEASE)], axis=1)

    def marker(name, traj, exist=None):
        exist = np.ones(N, bool) if exist is None else exist
        return SimpleNamespace(properties={'traj': traj, 'traj_exist': exist[:, None], 'id_mk': np.array([name])})

    hand = [marker(m, palm + [10.0 * i, 0.0, 0.0]) for i, m in enumerate(igs.PALM_MARKERS)]
    thumb_ok = np.ones(N, bool)
    thumb_ok[list(missing_thumb)] = False
    hand += [marker('RTH3', palm + [-40.0, 60.0, 0.0], thumb_ok), marker('RIF3', palm + [40.0, 60.0, 0.0]),
             marker('RWRA', palm - [0.0, 90.0, 0.0])]
    objects = [marker(f'Internal{i + 1}', obj + [5.0 * i, 0.0, 0.0]) for i in range(4)]
    subjects = np.empty((1, 2), dtype=object)
    subjects[0, 0] = SimpleNamespace(properties={'markers': np.array(hand, dtype=object)[None, :],
                                                 'id_sub': np.array(['RH_TEST_1200'])})
    subjects[0, 1] = SimpleNamespace(properties={'markers': np.array(objects, dtype=object)[None, :],
                                                 'id_sub': np.array(['Cylinder'])})
    return SimpleNamespace(classname='Study', properties={'subjects': subjects})


def trial(study, name='MT_RH_TEST_1200 001'):
    hand, obj_name, obj_markers = igs.split_hand_object(igs.study_markers(study))
    palm, thumb, index = igs.hand_points(hand)
    obj = igs.object_position(obj_markers)
    t = np.arange(N) / RATE
    return {'name': name, 'trial': '001', 'object_name': obj_name, 't': t, 'palm': palm, 'thumb': thumb,
            'index': index, 'object': obj, 'events': igs.object_events(t, obj)}


def test_study_markers_keep_missing_samples_missing_and_find_hand_and_object():
    tr = trial(synthetic_study(missing_thumb=range(400, 420)))
    assert tr['object_name'] == 'Cylinder'
    assert np.isnan(tr['thumb'][400:420]).all() and np.isfinite(tr['thumb'][:400]).all()
    np.testing.assert_allclose(tr['palm'][0], [425.0, 600.0, 40.0])     # centroid of the six RH markers
    np.testing.assert_allclose(tr['index'][0] - tr['thumb'][0], [80.0, 0.0, 0.0])


def test_ground_truth_is_the_object_starting_to_move_and_coming_back_to_rest():
    (s, e, left, arrived, lift), = trial(synthetic_study())['events']
    assert abs(s - GRASP) <= 15 and abs(e - RELEASE) <= 15        # 20 mm/s of a smooth step: its ends
    assert GRASP < left < arrived < RELEASE and lift == pytest.approx(200.0, abs=1.0)


def test_an_object_pushed_but_not_lifted_is_no_grasp():
    t = np.arange(N) / RATE
    obj = np.stack([400.0 + 40.0 * smooth_step(np.arange(N), 300, 400), 900.0 + 0 * t, 100.0 + 0 * t], axis=1)
    assert igs.object_events(t, obj) == []


def test_session_written_at_30_hz_in_the_camera_frame_with_its_truth(tmp_path):
    extrinsics, body = read_setup_yaml(share_path('data', 'demonstrations', SETUP_FILE))
    trials = [trial(synthetic_study()), trial(synthetic_study(), 'MT_RH_TEST_1200 002')]
    name, n_trials, n_grasps, n_frames = igs.write_person(str(tmp_path), 'TEST', trials, body,
                                                          extrinsics.rotation, extrinsics.translation, 2.0)
    session = read_session(str(tmp_path / f'{name}.csv'))
    assert (n_trials, n_grasps) == (2, 2) and len(session) == n_frames
    assert np.allclose(np.diff(session.stamps[session.demo == 0]), 1 / 30.0, atol=2e-6)
    base = session.palm[0] @ extrinsics.rotation.T + extrinsics.translation       # back into the base frame
    assert base[0] == pytest.approx(body.demonstrator_centre[0] - (igs.REACH - 0.3), abs=0.01)  # faces the robot
    truth = json.load(open(tmp_path / f'{name}.groundtruth.json'))
    assert truth['demos'][1]['start'] == pytest.approx(truth['demos'][0]['end'] + 2.0)
    assert truth['demos'][1]['cycles'][0]['grasp_frame30'] == pytest.approx(GRASP * 30 / RATE, abs=5)


def test_without_the_clone_it_says_where_to_get_it(tmp_path):
    out = subprocess.run([sys.executable, os.path.join(SCRIPTS, 'import_grasp_surface.py'), '--repo',
                          str(tmp_path / 'missing'), '--out', str(tmp_path)], capture_output=True, text=True)
    assert out.returncode == 2 and 'diegaso-xhc/Grasp_Surface_Detection_Tracking_and_Analysis' in out.stderr
