"""Segmentation of thesis Sec. 2.3.3 (Eqs. 2.6-2.10, Algorithm 1)."""
import os

import numpy as np
import pytest

from manip_learning_ros.paths import share_path
from manip_learning_ros.demonstration.segmentation import (ManipulationSegmenter, carried_events, carried_speed,
                                                            count_strokes,
                                                            gap_episodes, gap_events, gap_instant, gap_range,
                                                            local_maxima, local_minima,
                                                            DEFAULT_NOISE_PROMINENCE, motion_noise,
                                                            motion_reference, moving_average, noise_level,
                                                            noise_width, palm_extrema, palm_speed,
                                                            segment_demonstration, segment_repetitions,
                                                            split_repetitions, velocity_noise, velocity_speed)
from manip_learning_ros.demonstration.synthetic_demonstrations import default_setup, generate_session
from manip_learning_ros.demonstration.tracker_processing import ProcessingParams, process_session

FPS = 30.0


def _mj(a, b, n):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return a + (np.asarray(b) - a) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


def synthetic(task='chop', n_strokes=4, seed=0, noise=0.0005, dwell=15):
    """Palm (robot frame) and finger gap: rest, reach with pre-shaping, grasp dwell, strokes (or a
    transport for 'place'), release dwell, withdraw.  Returns stamps, palm, gap and the ground truth."""
    rng = np.random.default_rng(seed)
    rest, grasp = np.array([0.40, 0.40, 0.15]), np.array([0.70, 0.20, 0.00])
    parts, gaps = [np.tile(rest, (20, 1)), _mj(rest, grasp, 45)[1:]], [np.full(20, 0.05)]
    reach_gap = np.r_[_mj(np.array([0.05]), [0.09], 15)[:, 0], np.full(10, 0.09),
                      _mj(np.array([0.09]), [0.035], 19)[:, 0]]
    gaps.append(reach_gap)
    parts.append(np.tile(grasp, (dwell, 1)))
    gaps.append(np.full(dwell, 0.035))
    turning = []
    release = grasp
    if task == 'place':
        release = grasp + [0.02, 0.15, 0.0]
        lift = _mj(grasp, release, 45)[1:] + np.r_[0, 0, 1.0] * 0.1 * np.sin(np.linspace(0, np.pi, 45))[1:, None]
        parts.append(lift)
        gaps.append(np.full(44, 0.035))
    else:
        axis = np.array([0.0, 0.0, 1.0]) if task == 'chop' else np.array([1.0, 0.0, 0.0])
        for _ in range(n_strokes):
            up, down = _mj(grasp, grasp + 0.08 * axis, 9)[1:], _mj(grasp + 0.08 * axis, grasp, 9)[1:]
            parts += [up, down]
            gaps += [np.full(8, 0.035)] * 2
            n_before = sum(len(p) for p in parts)
            turning += [n_before - 9, n_before - 1]
    parts.append(np.tile(release, (dwell, 1)))
    gaps.append(np.full(dwell, 0.035))
    end = rest + [0.0, 0.05, 0.05]
    parts.append(_mj(release, end, 40)[1:])
    gaps.append(np.r_[_mj(np.array([0.035]), [0.09], 15)[:, 0], _mj(np.array([0.09]), [0.05], 24)[:, 0]])
    parts.append(np.tile(end, (20, 1)))
    gaps.append(np.full(20, 0.05))
    palm, gap = np.vstack(parts), np.concatenate(gaps)
    n = len(palm)
    palm = moving_average(palm + rng.normal(0, noise, palm.shape), 5)
    gap = moving_average(gap + rng.normal(0, noise, n), 5)
    # carried object: grasp = the object starts moving (the last sample of the grasp dwell, where the lift /
    # the first stroke starts), release = it comes to rest (the first sample of the release dwell)
    strokes_end = 20 + 44 + dwell + (44 if task == 'place' else 16 * n_strokes)
    truth = {'grasp': 20 + 44 + dwell - 1, 'release': strokes_end - 1, 'closing': (45, 63),
             'opening': strokes_end + dwell, 'strokes': 0 if task == 'place' else n_strokes, 'turning': turning}
    return np.arange(n) / FPS, palm, gap, truth


def test_motion_reference_eq_2_6():
    y = np.cumsum(np.ones((20, 1)), axis=0) * 0.01          # constant speed 0.01 per frame
    s = motion_reference(y, lam=0.5, smoothing=1)
    assert np.allclose(s[2:-2], 0.5 * 0.01 ** 2)
    assert np.allclose(motion_reference(y, lam=0.0, smoothing=1)[2:-2], 0.0)
    with pytest.raises(ValueError):
        motion_reference(y, lam=1.5)
    with pytest.raises(ValueError):
        motion_reference(np.full((10, 1), np.nan))


def test_extrema_with_prominence():
    t = np.linspace(0, 4 * np.pi, 400)
    s = np.cos(t) + 0.01 * np.sin(40 * t)
    assert len(local_minima(s, 0.0)) > 2
    assert len(local_minima(s, 0.5)) == 2
    assert len(local_maxima(s, 0.5)) == 1


@pytest.mark.parametrize('task,n_strokes', [('chop', 4), ('saw', 3), ('place', 0)])
def test_finds_grasp_release_and_strokes(task, n_strokes):
    stamps, palm, gap, truth = synthetic(task, n_strokes)
    res = segment_demonstration(stamps, palm, gap)
    assert abs(res.t_grasp - truth['grasp']) <= 3
    assert abs(res.t_release - truth['release']) <= 3
    assert res.stroke_count == truth['strokes']
    assert len(res.dmps) == len(res.keys) + 3
    assert res.j_whole == pytest.approx(res.j_reach + res.j_mani + res.j_withdraw)
    assert res.j_whole == pytest.approx(min(res.pair_errors.values()))
    if n_strokes:
        # key points sit at the stroke turning points (the last one is the release dwell)
        for k in truth['turning'][:-1]:
            assert np.min(np.abs(np.array(res.keys) - k)) <= 2


def test_gap_events_split_closing_and_opening():
    stamps, palm, gap, truth = synthetic('chop')
    closing, opening = gap_events(gap)
    assert closing[0] < truth['grasp'] < opening[-1]
    assert opening[0] < closing[0]          # the pre-shaping opening comes first
    assert truth['release'] < opening[-1]


def test_gap_episodes_bridge_a_short_pause_but_not_a_hold():
    def closing_with_pause(pause):
        v = np.r_[np.full(10, -1.0), np.zeros(pause), np.full(10, -1.0)]
        return gap_episodes(np.cumsum(v), v, amplitude=5.0, still=0.5, bridge=3)
    assert closing_with_pause(3) == [(0, 22)]                 # noise within one closing
    assert closing_with_pause(8) == [(0, 9), (18, 27)]        # two closings with a hold between them


def test_gap_instant_is_where_the_closing_has_slowed_to_the_fraction_of_its_peak_speed():
    s = np.linspace(0.0, 1.0, 31)
    gap = np.r_[np.full(20, 0.09), 0.09 - 0.05 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5), np.full(20, 0.04),
                0.04 + 0.05 * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5), np.full(20, 0.09)]
    v = np.gradient(gap)
    for fraction in (0.2, 0.5, 0.8):
        root = np.sqrt(1.0 - np.sqrt(fraction))       # minimum-jerk speed 16 s^2 (1 - s)^2 of its peak
        closing_end = 20 + 30 * 0.5 * (1.0 + root)
        opening_start = 20 + 31 + 20 + 30 * 0.5 * (1.0 - root)
        assert abs(gap_instant(v, 35, fraction, closing=True) - closing_end) <= 1
        assert abs(gap_instant(v, 86, fraction, closing=False) - opening_start) <= 1


def test_smoothing_widens_with_the_noise_estimated_from_the_data():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 300)
    clean = 0.06 + 0.03 * np.sin(t)
    assert noise_width(clean, 3) == 3
    widths = []
    for sigma in (0.0005, 0.001, 0.002):
        noisy = clean + rng.normal(0.0, sigma, t.size)
        assert noise_level(noisy) == pytest.approx(sigma, rel=0.25)
        widths.append(noise_width(noisy, 3))
    assert widths == sorted(widths) and widths[-1] > widths[0] > 3 and all(w % 2 for w in widths)


def test_extrema_need_a_relative_depth():
    t = np.linspace(0.0, 1.0, 201)
    bell = lambda c, w: np.exp(-0.5 * ((t - c) / w) ** 2)
    shallow = bell(0.45, 0.04) + 0.9 * bell(0.55, 0.04)    # one movement whose speed top is split by a dip
    deep = bell(0.3, 0.05) + bell(0.7, 0.05)               # two movements, the motion nearly stops between
    assert len(local_minima(shallow)) == 1 and len(local_minima(shallow, depth=0.6)) == 0
    assert len(local_maxima(shallow, depth=0.6)) == 1      # the lower bump is no peak of its own
    assert len(local_minima(deep, depth=0.6)) == 1 and len(local_maxima(deep, depth=0.6)) == 2


def test_algorithm_1_splits_off_no_part_smaller_than_min_extent():
    n = 120
    palm = np.zeros((n, 3))
    palm[:100, 0] = _mj(np.zeros(1), [0.8], 100)[:, 0]                  # a 0.8 m transport
    palm[100:, 0] = 0.8 + _mj(np.zeros(1), [0.04], 20)[:, 0]            # then a 4 cm set-down adjustment
    minima, maxima = palm_extrema(motion_reference(palm), depth=0.6)
    kwargs = dict(min_segment=7, n_basis=10)
    keys, _ = ManipulationSegmenter(palm, minima, maxima, min_extent=0.0, **kwargs).segment(0, n - 1)
    assert keys and abs(keys[0] - 100) <= 3                 # the literal algorithm splits off the adjustment
    assert ManipulationSegmenter(palm, minima, maxima, min_extent=0.2, **kwargs).segment(0, n - 1)[0] == ()


def test_a_slow_lift_and_put_back_under_tracker_noise_is_two_sub_movements():
    """3 mm white noise, smoothed over 5 frames as the tracker does, on a 0.15 m lift and put back of 2 s
    each: without the noise-aware prominence noise minima of s(t) split the movements in some seeds."""
    n = 150
    clean = np.zeros((n, 3)) + [0.6, 0.2, 0.0]
    clean[:60, 2] = _mj(np.zeros(1), [0.15], 60)[:, 0]
    clean[60:90, 2] = 0.15
    clean[90:, 2] = 0.15 - _mj(np.zeros(1), [0.15], 60)[:, 0]
    split_more = 0
    for seed in range(8):
        palm = moving_average(clean + np.random.default_rng(seed).normal(0.0, 0.003, clean.shape), 5)
        s = motion_reference(palm)
        floor = DEFAULT_NOISE_PROMINENCE * np.sqrt(0.5) * motion_noise(palm)
        assert motion_noise(palm) > 0.0002           # m per frame; the clean lift has none (below)
        keys, _ = ManipulationSegmenter(palm, *palm_extrema(s, root_prominence=floor), min_segment=7,
                                        n_basis=30).segment(0, n - 1)
        assert len(keys) == 1 and 50 <= keys[0] <= 95, (seed, keys)     # at the top, between the two
        literal, _ = ManipulationSegmenter(palm, *palm_extrema(s), min_segment=7, n_basis=30).segment(0, n - 1)
        split_more += len(literal) > 1
    assert split_more >= 2
    assert motion_noise(clean) < 1e-6


def test_velocity_speed_of_a_resting_hand_is_its_smoothed_noise():
    rng = np.random.default_rng(3)
    palm = np.array([0.6, 0.2, 0.1]) + rng.normal(0.0, 0.001, (3000, 3))      # 1 mm white noise, at rest
    dt, width = 1.0 / FPS, 7
    floor = velocity_noise(palm, dt, width)
    # one component: (y[i+4] + y[i+3] - y[i-3] - y[i-4]) / (2 x 7) / dt, std 0.001 x 2 / 14 x 30 m/s
    assert floor == pytest.approx(0.001 * 2.0 / 14.0 * FPS, rel=0.1)
    speed = velocity_speed(palm, dt, width)
    assert np.mean(speed) == pytest.approx(np.sqrt(8.0 / np.pi) * floor, rel=0.1)   # mean of a 3-D chi
    # the average of the magnitudes keeps the noise: about 1.1 x noise / dt, whatever the smoothing
    assert np.mean(palm_speed(palm, dt, width)) > 0.9 * 0.001 * FPS > 3 * np.mean(speed)


def test_the_release_arrival_is_searched_after_the_grasp_departure():
    """A release event (a palm-motion minimum) 4 frames before a V-shaped set-down's speed minimum, with the
    grasp dwell inside the 2 event windows before it: the arrival must not be found in the grasp dwell (an
    object cannot come to rest before it was lifted); it is the set-down."""
    speed = np.concatenate([np.full(40, 0.02), np.linspace(0.02, 1.0, 10), np.linspace(1.0, 0.10, 21),
                            np.linspace(0.10, 0.5, 10), np.full(39, 0.5)])       # grasp dwell, transport, V at 70
    window, persist = 18, 7
    c_grasp, c_release = carried_events(speed, (0.05, 0.05), 35, [66], window, persist)
    assert 40 <= c_grasp[0] <= 42                                    # the palm leaves the grasp dwell
    assert c_release[0] >= c_grasp[0] + persist and 60 <= c_release[0] <= 70   # on the way into the set-down


def test_a_slow_lift_is_timed_on_the_lift_not_on_the_hand_adjusting_its_grip():
    """A slow mover on a low-noise tracker (the grasp-surface VICON people: 95th-percentile speed ~0.2 m/s,
    0.1 mm noise) adjusts its grip in the grasp dwell (a 2 mm, 1 Hz sway, up to 12.6 mm/s) and then lifts
    slowly from sample 120 (15 mm/s at 129): 0.02 x p95 + 8 x noise is ~7 mm/s, below the sway, and timed the sway; the
    level is at least rest_speed (15 mm/s), so the departure is the lift."""
    t = np.arange(300) / FPS
    x = 0.25 * (1 - np.cos(np.pi * np.clip(np.arange(300) / 60.0, 0, 1))) / 2      # reach, 0.2 m/s peak
    lift = np.clip((t - 4.0) / 2.0, 0, 1)
    z = 0.15 * (lift - np.sin(2 * np.pi * lift) / (2 * np.pi))                       # from sample 120, slow
    sway = np.where((t > 2.0) & (t < 4.0), 0.002 * np.sin(2 * np.pi * (t - 2.0)), 0.0)
    palm = np.stack([x + sway, np.zeros_like(t), z], 1) + np.random.default_rng(0).normal(0, 1e-4, (300, 3))
    speed, levels = carried_speed(palm, 1.0 / FPS)
    assert 0.0035 < carried_speed(palm, 1.0 / FPS, rest_speed=0.0)[1][0] < 0.0126 <= levels[0]
    old = carried_events(speed, carried_speed(palm, 1.0 / FPS, rest_speed=0.0)[1], 100, [250], 18, 7)[0][0]
    c_grasp = carried_events(speed, levels, 100, [250], 18, 7)[0]     # the hand closed at sample 100
    assert old < 115 and 120 <= c_grasp[0] <= 132


def test_a_small_closing_beside_a_large_relaxing_is_a_grasp():
    """subject3 of the vMCI recordings closes the hand 17 mm at the grasp and relaxes it 75 mm after the
    release: the closing is an event relative to the demonstration's own gap range, not to the largest s_gap."""
    stamps, palm, gap, truth = synthetic('place')
    small = gap.copy()
    small[:truth['grasp']] = 0.035 + (gap[:truth['grasp']] - 0.035) * 0.017 / 0.055
    small[truth['opening'] + 24:] = 0.035 + np.minimum(np.arange(small.size - truth['opening'] - 24), 6) * 0.0125
    closing, _ = gap_events(small)
    assert np.any((closing >= truth['closing'][0]) & (closing <= truth['closing'][1]))
    res = segment_demonstration(stamps, palm, small)
    assert abs(res.t_grasp - truth['grasp']) <= 3


def test_memoised_algorithm_1_equals_plain_recursion():
    # three dimensions oscillating with different periods: up to three key candidates per level
    t = np.arange(70)
    palm = np.stack([0.05 * np.cos(2 * np.pi * t / 24), 0.03 * np.cos(2 * np.pi * t / 31 + 0.7),
                     0.04 * np.cos(2 * np.pi * t / 19 + 1.3)], 1)
    minima, maxima = palm_extrema(motion_reference(palm))
    memo = ManipulationSegmenter(palm, minima, maxima, memoize=True)
    plain = ManipulationSegmenter(palm, minima, maxima, memoize=False)
    keys_m, j_m = memo.segment(0, 69)
    keys_p, j_p = plain.segment(0, 69)
    assert keys_m == keys_p and j_m == j_p
    assert len(keys_m) >= 4
    assert j_m < memo.fit(0, 69)
    assert memo.fit_calls * 5 < plain.fit_calls


def test_keys_at_stroke_turning_points():
    stamps, palm, gap, truth = synthetic('chop', n_strokes=3)
    minima, maxima = palm_extrema(motion_reference(palm))
    keys, _ = ManipulationSegmenter(palm, minima, maxima).segment(truth['grasp'], truth['release'])
    for k in truth['turning'][:-1]:   # the last turning point starts the release dwell
        assert np.min(np.abs(np.array(keys) - k)) <= 2


def test_count_strokes():
    up, down = [0, 0, 0.1], [0, 0, 0]
    assert count_strokes(np.array([down, up, down, up, down, up, down])) == 3
    assert count_strokes(np.array([[0, 0, 0], [0, 0.1, 0.1], [0, 0.2, 0]])) == 0   # a transport arc
    assert count_strokes(np.array([[0, 0, 0], [0, 0, 0.1]])) == 0


def test_bad_input():
    stamps, palm, gap, _ = synthetic('chop')
    with pytest.raises(ValueError, match='the finger gap never closes'):
        segment_demonstration(stamps, palm, np.full_like(gap, 0.05))
    with pytest.raises(ValueError):
        segment_demonstration(stamps, palm[:, :2], gap)
    bad = palm.copy()
    bad[10, 1] = np.nan
    with pytest.raises(ValueError):
        segment_demonstration(stamps, bad, gap)
    with pytest.raises(ValueError):
        segment_demonstration(stamps[::-1], palm, gap)


SHIPPED = share_path('data', 'demonstrations', 'chop_train.csv')


@pytest.mark.skipif(not os.path.exists(SHIPPED), reason='shipped demonstrations not generated')
def test_shipped_chop_demonstration():
    from manip_learning_ros.storage import read_json
    from manip_learning_ros.demonstration.tracker_processing import accepted, process_session
    from manip_learning_ros.demonstration.tracker_sessions import read_session_csv, read_setup_yaml
    ext, body = read_setup_yaml(share_path('data', 'demonstrations', 'kinect_extrinsics.yaml'))
    demo = accepted(process_session(read_session_csv(SHIPPED), ext, body))[0]
    truth = read_json(SHIPPED[:-4] + '.truth.json')
    res = segment_demonstration(demo.stamps, demo.palm, demo.finger_gap)
    assert abs(res.t_grasp - truth['grasp_index']) <= 3
    assert abs(res.t_release - truth['release_index']) <= 3
    assert res.stroke_count == truth['stroke_count']


# ---------------------------------------------------------------- the failure cases of issue 17 (generated)

def _ingest(task, seed, **kw):
    session, truth = generate_session(task, 'train', seed=seed, **kw)
    ext, body = default_setup()
    (demo,) = process_session(session, ext, body)
    return demo, truth


def _cycles(demo):
    """(grasp time, release time, strokes, one_dwell) of every repetition split_repetitions finds."""
    found, failed = segment_repetitions(demo.stamps, demo.palm, demo.finger_gap)
    assert failed == []
    return [(demo.stamps[a + res.t_grasp], demo.stamps[a + res.t_release], res.stroke_count, res.one_dwell)
            for a, _, res in found]


def _within(t, truth_time, frames=3):
    return abs(t - truth_time) * FPS <= frames + 0.5


@pytest.mark.parametrize('seed', range(4))
def test_one_dwell_grasp_at_closing_and_release_at_opening(seed):
    demo, truth = _ingest('press', seed)
    ((t_g, t_r, strokes, one_dwell),) = _cycles(demo)
    assert one_dwell and strokes == 0
    assert _within(t_g, truth['grasp_time']) and _within(t_r, truth['release_time'])


@pytest.mark.parametrize('task,seed', [('chop', 0), ('chop', 1), ('place', 2), ('press', 3)])
def test_back_to_back_repetitions_are_split(task, seed):
    demo, truth = _ingest(task, seed, repetitions=3)
    found = _cycles(demo)
    assert len(found) == 3
    for (t_g, t_r, strokes, one_dwell), c in zip(found, truth['cycles']):
        assert _within(t_g, c['grasp_time']) and _within(t_r, c['release_time'])
        assert strokes == c['stroke_count'] and one_dwell == (task == 'press')


@pytest.mark.parametrize('seed', range(3))
def test_finger_dropout_at_grasp_is_bridged(seed):
    demo, truth = _ingest('place', seed, finger_dropout=0.5)
    assert demo.ok and [b['point'] for b in demo.source['bridged']].count('thumb') >= 1
    assert max(b['length'] for b in demo.source['bridged']) >= 0.5
    ((t_g, t_r, _, _),) = _cycles(demo)
    assert _within(t_g, truth['grasp_time']) and _within(t_r, truth['release_time'])
    session, _ = generate_session('place', 'train', seed=seed, finger_dropout=0.5)
    (rejected,) = process_session(session, *default_setup(), ProcessingParams(max_finger_gap=0.3))
    assert not rejected.ok and rejected.reason.startswith('thumb tip lost for')


def test_relaxing_hand_after_release_starts_no_new_hold():
    demo, _ = _ingest('place', 0)
    assert len(split_repetitions(demo.stamps, demo.palm, demo.finger_gap)) == 1


@pytest.mark.parametrize('seed', range(4))
@pytest.mark.parametrize('sign', (-1, 1))
def test_finger_gap_blip_during_the_transport_ends_no_hold(seed, sign):
    """A closing / opening of half the gap range mid-transport (tracker noise at 5 mm) neither ends the hold
    nor poses as the letting go: one repetition, grasp and release where they were."""
    demo, truth = _ingest('place', seed)
    gap = demo.finger_gap.copy()
    mid = (truth['grasp_index'] + truth['release_index']) // 2
    gap[mid - 6:mid + 7] += sign * 0.5 * gap_range(gap) * np.hanning(13)
    ((a, _, res),), failed = segment_repetitions(demo.stamps, demo.palm, gap)
    assert failed == []
    assert _within(demo.stamps[a + res.t_grasp], truth['grasp_time'])
    assert _within(demo.stamps[a + res.t_release], truth['release_time'])


def test_a_repetition_that_does_not_segment_loses_only_itself():
    """Back-to-back Place: the second hold's palm frozen (no transport to find a release in) leaves its part
    without a valid pair; the other repetitions are still segmented and the failure names where it is."""
    demo, truth = _ingest('place', 2, repetitions=3)
    (a, b, (g, r, _, _)) = split_repetitions(demo.stamps, demo.palm, demo.finger_gap)[1]
    palm = demo.palm.copy()
    palm[a + g:a + r + 1] = palm[a + g]
    found, failed = segment_repetitions(demo.stamps, palm, demo.finger_gap)
    assert len(found) == 2 and len(failed) == 1
    assert all(res.t_release > res.t_grasp for _, _, res in found)
    assert 'no valid GRASP/RELEASE pair' in failed[0][2]
    with pytest.raises(ValueError, match='GRASP/RELEASE'):
        segment_repetitions(demo.stamps[failed[0][0]:], palm[failed[0][0]:], demo.finger_gap[failed[0][0]:])


@pytest.mark.parametrize('seed', (0, 1))
def test_a_hand_closing_during_the_reach_deceleration_keeps_its_cycle(seed):
    """Back-to-back Place whose first closing comes 8 frames (0.27 s) earlier than the generator's
    demonstrator: its fastest closing lies 19 frames before the palm is slow, its completion 13. The grasp
    is tested against the dwell where the hand has closed; before, the first cycle was lost and the second
    taken for it (one repetition)."""
    demo, truth = _ingest('place', seed, repetitions=2)
    gap = demo.finger_gap.copy()
    g = truth['cycles'][0]['grasp_index']
    gap[g - 70:g - 8] = gap[g - 62:g]            # the reach's pre-shaping and closing, 8 frames earlier
    gap[g - 8:g] = gap[g]
    found, failed = segment_repetitions(demo.stamps, demo.palm, gap)
    assert failed == [] and len(found) == 2
    for (a, _, res), cycle in zip(found, truth['cycles']):
        assert _within(demo.stamps[a + res.t_grasp], cycle['grasp_time'])
        assert _within(demo.stamps[a + res.t_release], cycle['release_time'])
