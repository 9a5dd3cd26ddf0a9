"""Tests of the hand-tracker ingest (thesis Sec. 2.3.1)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from manip_learning_ros.demonstration.tracker_processing import (BodyFrame, Demonstration, Extrinsics, ProcessingParams,
                                                   Rejection, TrackerSession, accepted, finger_gap,
                                                   moving_average, process_session, relative_to_body_centre,
                                                   repair_dropouts, split_session, transform_points)

RATE = 30.0
EXT = Extrinsics.from_translation_quaternion([0.15, 0.0, 0.65],
                                             Rotation.from_euler('xyz', [-125.0, 0.0, -90.0], degrees=True).as_quat())
BODY = BodyFrame([1.45, 0.0, 0.05])


def make_session(n=90, t0=0.0, demo=None, name='s'):
    """Smooth hand movement ~1 m in front of the camera, exact 30 fps stamps."""
    t = t0 + np.arange(n) / RATE
    palm = np.column_stack([0.1 * np.sin(t), 0.05 * t - 0.2, 1.0 + 0.1 * np.cos(t)])
    thumb = palm + [0.03, 0.02, 0.0]
    index = palm + [-0.02, 0.03, 0.01]
    return TrackerSession(t, palm, thumb, index, np.ones(n), demo, name=name)


def only(results):
    assert len(results) == 1
    return results[0]


# ---------------------------------------------------------------- geometry

def test_extrinsics_round_trips():
    d = EXT.to_dict()
    again = Extrinsics.from_dict(d)
    np.testing.assert_allclose(again.matrix, EXT.matrix, atol=1e-12)
    from_matrix = Extrinsics.from_dict({'matrix': EXT.matrix.tolist()})
    np.testing.assert_allclose(from_matrix.quaternion() * np.sign(from_matrix.quaternion()[3]),
                               EXT.quaternion() * np.sign(EXT.quaternion()[3]), atol=1e-12)
    np.testing.assert_allclose(EXT.inverse().matrix @ EXT.matrix, np.eye(4), atol=1e-12)
    p = np.random.default_rng(0).normal(size=(20, 3))
    np.testing.assert_allclose(EXT.inverse().apply(EXT.apply(p)), p, atol=1e-12)


def test_transform_points_known_pose():
    # camera 1 m up, rotated +90 deg about z: camera x axis is base y
    ext = Extrinsics.from_translation_quaternion([0.0, 0.0, 1.0], [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    np.testing.assert_allclose(transform_points(ext, [[1.0, 0.0, 0.0], [0.0, 2.0, 0.5]]),
                               [[0.0, 1.0, 1.0], [-2.0, 0.0, 1.5]], atol=1e-12)


@pytest.mark.parametrize('bad', [
    {'translation': [0, 0, 0], 'rotation': [0, 0, 0, 2.0]},
    {'translation': [0, 0], 'rotation': [0, 0, 0, 1.0]},
    {'matrix': np.diag([1.0, 1.0, -1.0, 1.0]).tolist()},
    {'matrix': [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]},
    {'translation': [0, 0, 0]},
])
def test_bad_extrinsics_raise(bad):
    with pytest.raises(ValueError):
        Extrinsics.from_dict(bad)


def test_body_frame_mirror_mapping_and_round_trip():
    # demonstrator at x = 1.45 facing the robot; his right hand 0.7 m in front of him, 0.25 m to his right
    hand = np.array([[1.45 - 0.7, 0.25, 0.05 - 0.1]])
    np.testing.assert_allclose(BODY.apply(hand), [[0.7, 0.25, -0.1]], atol=1e-12)
    np.testing.assert_allclose(relative_to_body_centre(hand, BodyFrame([1.45, 0, 0.05], mapping='rotate_facing')),
                               [[0.7, -0.25, -0.1]], atol=1e-12)
    p = np.random.default_rng(1).normal(size=(10, 3))
    for mapping in ('mirror_facing', 'rotate_facing', 'identity', Rotation.from_euler('z', 0.3).as_matrix()):
        body = BodyFrame([1.0, 0.2, 0.1], [0.1, 0.0, 0.0], mapping)
        np.testing.assert_allclose(body.inverse_apply(body.apply(p)), p, atol=1e-12)
        np.testing.assert_allclose(BodyFrame.from_dict(body.to_dict()).apply(p), body.apply(p), atol=1e-12)
    with pytest.raises(ValueError):
        BodyFrame([0, 0, 0], mapping=np.diag([1.0, 2.0, 1.0]))
    with pytest.raises(ValueError):
        BodyFrame([0, 0, 0], mapping='sideways')


# ---------------------------------------------------------------- smoothing, finger gap

def test_moving_average():
    n = 50
    line = np.column_stack([np.arange(n) * 0.1, np.full(n, 2.0)])
    np.testing.assert_allclose(moving_average(line, 7), line, atol=1e-12)        # lines and constants kept
    x = np.random.default_rng(2).normal(size=n)
    y = moving_average(x, 5)
    np.testing.assert_allclose(y[2:-2], np.convolve(x, np.ones(5) / 5, mode='valid'), atol=1e-12)
    assert y[0] == x[0] and y[-1] == x[-1]
    np.testing.assert_allclose(y[1], x[:3].mean())
    noise = np.random.default_rng(3).normal(0.0, 1.0, 10000)
    assert abs(np.std(moving_average(noise, 9)) - 1 / 3) < 0.02
    np.testing.assert_allclose(moving_average(x, 1), x)
    with pytest.raises(ValueError):
        moving_average(x, 4)
    with pytest.raises(ValueError):
        moving_average(np.array([1.0, np.nan, 2.0]), 3)


def test_finger_gap():
    thumb = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    index = np.array([[0.03, 0.04, 0.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(finger_gap(thumb, index), [0.05, 0.0])
    with pytest.raises(ValueError):
        finger_gap(thumb, index[:1])


# ---------------------------------------------------------------- dropouts

def test_repair_dropouts_interpolates_and_fills_missing_frames():
    t = np.arange(40) / RATE
    t = np.delete(t, [20, 21])                      # two missing frames
    v = np.column_stack([2.0 * t, 1.0 - t])
    valid = np.ones(t.size, dtype=bool)
    valid[[5, 6, 7]] = False                        # dropout
    v_bad = v.copy()
    v_bad[[5, 6, 7]] = np.nan
    grid, (out,), largest = repair_dropouts(t, [v_bad], valid, RATE, 0.2)
    np.testing.assert_allclose(grid, np.arange(40) / RATE, atol=1e-9)
    np.testing.assert_allclose(out, np.column_stack([2.0 * grid, 1.0 - grid]), atol=1e-9)
    assert largest == pytest.approx(4 / RATE)


def test_short_dropout_repaired_in_pipeline():
    clean = make_session()
    holes = make_session()
    holes.palm[30:34] = np.nan
    holes.thumb[50] = np.nan
    holes.confidence[60:62] = 0.05                  # tracker unsure: dropout
    a = only(process_session(clean, EXT, BODY))
    b = only(process_session(holes, EXT, BODY))
    assert a.ok and b.ok
    assert b.source['repairs']['dropouts'] == 4 + 1 + 2
    np.testing.assert_allclose(b.palm, a.palm, atol=2e-4)
    np.testing.assert_allclose(b.finger_gap, a.finger_gap, atol=2e-4)


def test_pipeline_is_transform_body_centre_smoothing():
    s = make_session()
    d = only(process_session(s, EXT, BODY, ProcessingParams(smoothing_window=7)))
    assert isinstance(d, Demonstration)
    expect = moving_average(BODY.apply(EXT.apply(s.palm)), 7)
    np.testing.assert_allclose(d.stamps, s.stamps, atol=1e-9)
    np.testing.assert_allclose(d.palm, expect, atol=1e-9)
    thumb = moving_average(BODY.apply(EXT.apply(s.thumb)), 7)
    index = moving_average(BODY.apply(EXT.apply(s.index)), 7)
    np.testing.assert_allclose(d.finger_gap, np.linalg.norm(thumb - index, axis=1), atol=1e-9)
    assert d.name == 's#0' and d.duration == pytest.approx(89 / RATE)


def test_glitch_frame_is_removed():
    s = make_session()
    clean = only(process_session(make_session(), EXT, BODY))
    s.palm[40] += [0.5, 0.0, 0.0]
    d = only(process_session(s, EXT, BODY))
    assert d.ok and d.source['repairs']['outliers'] == 1
    np.testing.assert_allclose(d.palm, clean.palm, atol=1e-3)


# ---------------------------------------------------------------- rejections

def _reason(session, params=None):
    r = only(process_session(session, EXT, BODY, params))
    assert isinstance(r, Rejection), 'expected a rejection'
    return r.reason


def test_fingertip_hidden_at_grasp_is_bridged_from_the_hand_and_marked():
    clean = only(process_session(make_session(), EXT, BODY))
    s = make_session()
    s.thumb[30:45] = np.nan                         # 0.53 s: longer than max_gap, shorter than max_finger_gap
    s.index[40:43] = np.nan
    d = only(process_session(s, EXT, BODY))
    assert d.ok
    # the offset to the palm is constant here, so bridging from the hand geometry is exact
    np.testing.assert_allclose(d.finger_gap, clean.finger_gap, atol=1e-9)
    np.testing.assert_allclose(d.palm, clean.palm, atol=1e-12)
    assert np.flatnonzero(d.repaired).tolist() == list(range(30, 45))
    assert [(b['point'], round(b['length'] * RATE)) for b in d.source['bridged']] == [('thumb', 16), ('index', 4)]
    assert d.source['repairs']['palm_dropouts'] == 0 and d.source['repairs']['bridged_finger_gaps'] == 2


def test_fingertip_lost_too_long_names_the_tip():
    s = make_session()
    s.index[20:50] = np.nan                         # 1 s
    reason = _reason(s)
    assert reason.startswith('index tip lost for 1.033 s') and 'max_finger_gap 0.6 s' in reason
    assert only(process_session(s, EXT, BODY, ProcessingParams(max_finger_gap=1.5, split_gap=2.0))).ok
    s.index[:] = np.nan
    assert 'index tip never tracked' in _reason(s)


def test_workspace_warning_without_moving_the_data():
    d = only(process_session(make_session(), EXT, BODY))
    assert d.warnings == []
    far = make_session()
    for p in (far.palm, far.thumb, far.index):
        p += [0.0, 0.0, 1.5]                        # 1.5 m deeper: the hand lands behind the robot's reach
    w = only(process_session(far, EXT, BODY))
    assert w.ok and len(w.warnings) == 1 and 'm in 100% of the samples' in w.warnings[0]
    np.testing.assert_allclose(w.palm, BODY.apply(EXT.apply(far.palm)), atol=0.01)
    with pytest.raises(ValueError, match='workspace_min'):
        ProcessingParams(workspace_min=(0.0, 0.0, 0.0), workspace_max=(1.0, -1.0, 1.0))


def test_long_dropout_rejected():
    s = make_session()
    s.palm[30:40] = np.nan                          # 11 frames = 0.37 s > max_gap 0.2 s
    assert 'tracking dropout' in _reason(s) and 'max_gap' in _reason(s)
    assert only(process_session(s, EXT, BODY, ProcessingParams(max_gap=0.5))).ok


def test_millimetres_rejected_unless_declared():
    s = make_session()
    metres = only(process_session(s, EXT, BODY))
    mm = make_session()
    for p in (mm.palm, mm.thumb, mm.index):
        p *= 1000.0
    assert 'millimetres' in _reason(mm)
    mm.units = 'mm'
    d = only(process_session(mm, EXT, BODY))
    np.testing.assert_allclose(d.palm, metres.palm, atol=1e-9)
    metres_as_mm = make_session()
    metres_as_mm.units = 'mm'
    assert 'below' in _reason(metres_as_mm)


def test_stamp_problems():
    # a few repeated and swapped frames are repaired
    s = make_session()
    messy = s.subset(np.r_[0:40, 40, 40, 41, 43, 42, 44:90])
    messy.palm[40] = np.nan                         # of two copies of a frame, the valid one is kept
    d = only(process_session(messy, EXT, BODY))
    assert d.ok and d.source['repairs']['duplicates'] == 1 and d.source['repairs']['out_of_order'] == 1
    assert d.source['repairs']['dropouts'] == 0
    np.testing.assert_allclose(d.palm, only(process_session(s, EXT, BODY)).palm, atol=1e-9)
    # a shuffled recording is not
    shuffled = s.subset(np.random.default_rng(4).permutation(90))
    shuffled.demo[:] = 0
    assert 'out-of-order' in _reason(shuffled)
    repeated = s.subset(np.repeat(np.arange(90), 2))
    assert 'duplicates' in _reason(repeated)
    # stamps in milliseconds
    ms = make_session()
    ms.stamps *= 1000.0
    ms.demo[:] = 0
    assert 'frame rate' in _reason(ms)
    # NaN stamps are dropped
    nan_stamp = make_session()
    nan_stamp.stamps[10] = np.nan
    d = only(process_session(nan_stamp, EXT, BODY))
    assert d.ok and d.source['repairs']['nonfinite_stamps'] == 1


def test_too_short_empty_and_lost():
    assert 'too short' in _reason(make_session(n=20))
    assert 'too short' in _reason(make_session(n=1))
    empty = make_session(n=0)
    assert 'empty session' in _reason(empty)
    lost = make_session()
    lost.palm[:] = np.nan
    assert 'no valid palm frame' in _reason(lost)


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        TrackerSession(np.zeros(3), np.zeros((3, 2)), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError):
        TrackerSession(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), units='cm')
    with pytest.raises(ValueError):
        ProcessingParams(smoothing_window=4)
    with pytest.raises(ValueError):
        ProcessingParams(max_gap=2.0, split_gap=1.0)
    with pytest.raises(ValueError):
        process_session('not a session', EXT, BODY)


# ---------------------------------------------------------------- splitting, good after bad

def _concat(*sessions):
    cat = [np.concatenate([getattr(s, k) for s in sessions]) for k in
           ('stamps', 'palm', 'thumb', 'index', 'confidence', 'demo')]
    return TrackerSession(*cat, name='cat')


def test_good_demonstration_after_bad_one_survives():
    bad = make_session(demo=np.zeros(90, dtype=int))
    bad.palm[20:50] = np.nan
    short = make_session(n=10, t0=5.0, demo=np.ones(10, dtype=int))
    good = make_session(t0=10.0, demo=np.full(90, 2))
    between = make_session(n=15, t0=8.0, demo=np.full(15, -1))
    results = process_session(_concat(bad, short, between, good), EXT, BODY)
    assert [r.ok for r in results] == [False, False, True]
    assert [r.name for r in results] == ['cat#0', 'cat#1', 'cat#2']
    assert 'tracking dropout' in results[0].reason and 'too short' in results[1].reason
    expect = only(process_session(make_session(t0=10.0), EXT, BODY))
    np.testing.assert_allclose(results[2].palm, expect.palm, atol=1e-9)
    assert accepted(results) == [results[2]]


def test_split_on_pause_and_tracking_loss_without_demo_column():
    a = make_session(n=60)
    b = make_session(n=60, t0=4.0)                  # 2 s recording pause
    c = make_session(n=120, t0=7.0)
    c.palm[40:80] = np.nan                          # 1.3 s tracking loss inside c
    s = _concat(a, b, c)
    s.demo[:] = -1
    params = ProcessingParams()
    parts = split_session(s, params)
    assert len(parts) == 4
    results = process_session(s, EXT, BODY, params)
    assert all(r.ok for r in results)
    np.testing.assert_allclose([r.stamps[0] for r in results], [0.0, 4.0, 7.0, 7.0 + 80 / RATE], atol=1e-9)
    np.testing.assert_allclose([r.stamps[-1] for r in results],
                               [59 / RATE, 4.0 + 59 / RATE, 7.0 + 39 / RATE, 7.0 + 119 / RATE], atol=1e-9)


def test_resting_hand_rejected():
    s = make_session()
    s.palm[:] = s.palm[0] + np.random.default_rng(5).normal(0.0, 0.002, s.palm.shape)
    assert 'no hand movement' in _reason(s)


def test_split_at_rest_between_demonstrations():
    from manip_learning_ros.demonstration.synthetic_demonstrations import default_setup, generate_session
    ext, body = default_setup()
    (a, ta), (b, tb) = generate_session('chop', 'train', seed=1), generate_session('saw', 'train', seed=2)
    off = a.stamps[-1] + 1 / RATE
    # the hand rests where the first demonstration ended before the second starts
    shift = np.nanmean(a.palm[-10:], axis=0) - np.nanmean(b.palm[:10], axis=0)
    cat = TrackerSession(np.r_[a.stamps, b.stamps + off], np.r_[a.palm, b.palm + shift],
                         np.r_[a.thumb, b.thumb + shift], np.r_[a.index, b.index + shift],
                         np.r_[a.confidence, b.confidence], name='two')
    assert len(process_session(cat, ext, body)) == 1
    first, second = process_session(cat, ext, body, ProcessingParams(rest_split=2.0))
    assert first.ok and second.ok
    assert ta['release_dwell'][1] + 1.0 < first.stamps[-1] < second.stamps[0] < tb['grasp_dwell'][0] + off - 1.0
    assert abs(first.stamps[-1] - off) < 1.0                    # cut in the middle of the rest
    (alone,) = process_session(b, ext, body)
    at = int(np.argmin(np.abs(second.stamps - (tb['grasp_time'] + off))))
    at_alone = int(np.argmin(np.abs(alone.stamps - tb['grasp_time'])))
    moved = body.mapping @ ext.rotation @ shift                 # the camera-frame shift, in the robot frame
    assert np.linalg.norm(second.palm[at] - alone.palm[at_alone] - moved) < 0.01
