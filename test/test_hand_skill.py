"""Learned hand skill and movement generation (thesis Sec. 2.3.4) and the versioned skill library."""
import json
import os

import numpy as np
import pytest

from manip_learning_ros import storage
from manip_learning_ros.demonstration.hand_skill import HandSkill, SkillLibrary, generate, learn_skill, learn_skills
from manip_learning_ros.demonstration.segmentation import local_maxima
from test_segmentation import synthetic   # test/ is on sys.path under pytest's default import mode


@pytest.fixture(scope='module')
def chop():
    stamps, palm, gap, truth = synthetic('chop', n_strokes=4)
    return learn_skill(stamps, palm, gap, name='chop'), palm, gap, truth


def strokes_in(motion, axis=2, prominence=0.04):
    mani = motion.positions[[p == 'manipulation' for p in motion.phases], axis]
    return len(local_maxima(mani, prominence))


def test_model_structure(chop):
    skill, palm, gap, truth = chop
    n = skill.n_keys
    assert len(skill.dmps) == n + 3
    assert skill.key_positions.shape == (n + 2, 3) and skill.motion_vectors.shape == (n, 3)
    assert np.allclose(skill.motion_vectors, np.diff(skill.key_positions[:-1], axis=0))
    assert skill.segment_durations.sum() == pytest.approx(skill.duration)
    assert skill.grasp_gap == pytest.approx(0.035, abs=2e-3)
    assert skill.open_gap > skill.grasp_gap


def test_reproduces_demonstration(chop):
    skill, palm, gap, truth = chop
    m = generate(skill, palm[0], skill.key_positions[0], skill.key_positions[-1], skill.duration)
    assert m.positions.shape == palm.shape
    assert np.abs(m.positions - palm).max() < 5e-3
    assert strokes_in(m) == truth['strokes']


@pytest.mark.parametrize('offset', [[0.05, 0, 0], [0, 0.10, 0], [0.20, 0.20, 0]])
def test_generalises_to_shifted_object(chop, offset):
    skill, palm, gap, truth = chop
    start = palm[0] + [0.0, -0.05, 0.02]
    grasp, release = skill.key_positions[0] + offset, skill.key_positions[-1] + offset
    m = generate(skill, start, grasp, release, 1.2 * skill.duration)
    assert np.allclose(m.positions[0], start)
    assert np.linalg.norm(m.positions - grasp, axis=1).min() < 0.01
    assert np.linalg.norm(m.positions - release, axis=1).min() < 0.01
    assert np.linalg.norm(m.positions[m.key_indices[0]] - grasp) < 0.01
    assert np.linalg.norm(m.positions[m.key_indices[-1]] - release) < 0.01
    assert strokes_in(m) == truth['strokes']
    assert m.times[-1] == pytest.approx(1.2 * skill.duration, abs=skill.dt)
    assert np.all(np.isfinite(m.velocities)) and np.abs(np.diff(m.positions, axis=0)).max() < 0.05


def test_one_skill_per_back_to_back_repetition():
    from manip_learning_ros.demonstration.synthetic_demonstrations import default_setup, generate_session
    from manip_learning_ros.demonstration.tracker_processing import process_session
    session, truth = generate_session('place', 'train', seed=2, repetitions=3)
    (demo,) = process_session(session, *default_setup())
    skills, skipped = learn_skills(demo.stamps, demo.palm, demo.finger_gap, name='place')
    assert len(skills) == 3 and skipped == [] and all(s.open_gap > s.grasp_gap for s in skills)
    again, _ = learn_skills(demo.stamps, demo.palm, demo.finger_gap)
    assert [s.n_keys for s in skills] == [s.n_keys for s in again]
    assert len(learn_skills(demo.stamps[:200], demo.palm[:200], demo.finger_gap[:200])[0]) == 1


def test_gripper_follows_the_demonstrations_own_gap_range(chop):
    from manip_learning_ros.robot.arm_motion import GRIPPER_MAX_OPENING, gap_to_gripper_percent
    skill, palm, gap, truth = chop
    m = generate(skill, palm[0], skill.key_positions[0], skill.key_positions[-1], skill.duration)
    human = np.array([0.09, 0.16])                       # a human hand's gaps exceed the gripper opening
    raw, warning = gap_to_gripper_percent(human)
    assert np.all(raw == 100.0) and 'saturated in 100%' in warning
    own, warning = gap_to_gripper_percent(m.gripper, (skill.grasp_gap, skill.open_gap), 0.01)
    mani = np.array(m.phases) == 'manipulation'
    np.testing.assert_allclose(own[mani], 100.0 * 0.01 / GRIPPER_MAX_OPENING)
    np.testing.assert_allclose(own[~mani], 100.0)
    assert warning == ''
    assert 'without contrast' in gap_to_gripper_percent(human, (0.1, 0.1))[1]
    assert 'saturated in 50%' in gap_to_gripper_percent(np.array([0.05, 0.2]), (0.05, 0.15))[1]
    with pytest.raises(ValueError):
        gap_to_gripper_percent(human, (0.05, 0.1), object_width=0.2)


def test_gripper_schedule_keeps_the_openings_changes(chop):
    from manip_learning_ros.robot.arm_motion import gap_to_gripper_percent, gripper_changes
    skill, palm, gap, truth = chop
    m = generate(skill, palm[0], skill.key_positions[0], skill.key_positions[-1], skill.duration)
    opening, _ = gap_to_gripper_percent(m.gripper, (skill.grasp_gap, skill.open_gap))
    times, openings = gripper_changes(m.times, opening)
    held = m.times[np.array(m.phases) == 'manipulation']
    assert times.tolist() == [m.times[0], held[0], m.times[np.searchsorted(m.times, held[-1]) + 1]]
    assert openings.tolist() == [100.0, 0.0, 100.0]
    # a slow ramp is followed in steps of the resolution, not lost between samples 0.5 % apart
    times, openings = gripper_changes(np.arange(11.0), np.linspace(0.0, 5.0, 11))
    assert times.tolist() == [0.0, 3.0, 6.0, 9.0] and openings.tolist() == [0.0, 1.5, 3.0, 4.5]


def test_phase_durations_and_gripper(chop):
    skill, palm, gap, truth = chop
    m = generate(skill, palm[0], skill.key_positions[0], skill.key_positions[-1], (2.0, 3.0, 1.5))
    k_grasp, k_release = m.key_indices[0], m.key_indices[-1]
    assert m.times[k_grasp] == pytest.approx(2.0, abs=skill.dt)
    assert m.times[k_release] - m.times[k_grasp] == pytest.approx(3.0, abs=skill.dt)
    assert m.times[-1] == pytest.approx(6.5, abs=skill.dt)
    phases = np.array(m.phases)
    assert set(phases[:k_grasp]) == {'reach'} and set(phases[k_release + 1:]) == {'withdraw'}
    assert set(phases[k_grasp:k_release + 1]) == {'manipulation'}
    assert np.all(m.gripper[phases == 'manipulation'] == skill.grasp_gap)
    assert np.all(m.gripper[phases != 'manipulation'] == skill.open_gap)
    assert list(np.unique(m.segment)) == list(range(len(skill.dmps)))


def test_generate_bad_input(chop):
    skill, palm, _, _ = chop
    g, r = skill.key_positions[0], skill.key_positions[-1]
    with pytest.raises(ValueError):
        generate(skill, [np.nan, 0, 0], g, r, 5.0)
    with pytest.raises(ValueError):
        generate(skill, palm[0], g[:2], r, 5.0)
    with pytest.raises(ValueError):
        generate(skill, palm[0], g, r, -1.0)
    with pytest.raises(ValueError, match='too short'):
        generate(skill, palm[0], g, r, 0.2)
    with pytest.raises(ValueError):
        learn_skill(np.arange(10) / 30.0, palm[:10], np.ones(10), name='x')
    with pytest.raises(ValueError):
        learn_skill(*synthetic('chop')[:3], name='../evil')
    with pytest.raises(ValueError, match='skill name must match'):   # its files' names would be too long
        learn_skill(*synthetic('chop')[:3], name='c' * 101)


def test_dict_round_trip(chop):
    skill = chop[0]
    back = HandSkill.from_dict(json.loads(json.dumps(skill.to_dict())))
    args = (skill.start, skill.key_positions[0] + 0.05, skill.key_positions[-1] + 0.05, 6.0)
    assert np.allclose(generate(back, *args).positions, generate(skill, *args).positions)
    bad = skill.to_dict()
    bad['dmps'] = bad['dmps'][:-1]
    with pytest.raises(ValueError):
        HandSkill.from_dict(bad)
    with pytest.raises(ValueError):
        HandSkill.from_dict({'format': 'something else'})


def test_library_versions(tmp_path, chop):
    lib = SkillLibrary(tmp_path / 'skills')
    skill = chop[0]
    assert lib.list() == {}
    assert lib.save(skill) == 1
    assert lib.save(skill) == 2
    assert lib.list() == {'chop': [1, 2]}
    assert sorted(os.listdir(tmp_path / 'skills')) == ['chop.v1.json', 'chop.v2.json']
    latest = lib.load('chop')
    assert np.allclose(latest.key_positions, skill.key_positions)
    assert lib.load('chop', 1).name == 'chop'
    with pytest.raises(ValueError):
        lib.load('chop', 7)
    with pytest.raises(ValueError):
        lib.load('saw')
    (tmp_path / 'skills' / 'chop.v3.json').write_text('{"format": "truncated')
    (tmp_path / 'skills' / 'chop (copy).json').write_text('{}')
    warnings = []
    lib.warn = warnings.append
    skill_, version, _ = lib.entry('chop')           # the corrupt newest version is set aside, v2 is used
    assert version == 2 and np.allclose(skill_.key_positions, skill.key_positions)
    assert lib.list() == {'chop': [1, 2]}
    assert sorted(f.split('-')[0] for f in os.listdir(tmp_path / 'skills')) == [
        'chop (copy).json.stray', 'chop.v1.json', 'chop.v2.json', 'chop.v3.json.corrupt']
    assert len(warnings) == 2 and 'JSONDecodeError' in warnings[0] + warnings[1]
    assert lib.save(skill) == 3


def test_library_save_is_idempotent_per_source(tmp_path, chop):
    lib = SkillLibrary(tmp_path)
    skill = chop[0]
    assert lib.save(skill, source={'ids': ['sha256:a', 'demo@1.0'], 'task': 'chop'}) == 1
    assert lib.save(skill, source={'ids': ['demo@1.0'], 'task': 'chop'}) == 1    # recognised: nothing written
    assert lib.save(skill, source={'ids': ['sha256:b'], 'task': 'chop'}) == 2
    assert lib.learned_ids() == {'sha256:a', 'demo@1.0', 'sha256:b'}
    assert lib.entry('chop', 1)[2] == {'ids': ['demo@1.0', 'sha256:a'], 'task': 'chop', 'part': 1, 'parts': 1}
    assert sorted(os.listdir(tmp_path)) == ['chop.v1.json', 'chop.v2.json']
    # a demonstration of 2 repetitions, killed after the first one's version: not learned until both are in
    assert lib.save(skill, source={'ids': ['sha256:c'], 'part': 1, 'parts': 2}) == 3
    assert 'sha256:c' not in lib.learned_ids()
    assert lib.save(skill, source={'ids': ['sha256:c'], 'part': 1, 'parts': 2}) == 3    # learned on: kept
    assert lib.save(skill, source={'ids': ['sha256:c'], 'part': 2, 'parts': 2}) == 4
    assert 'sha256:c' in lib.learned_ids()


def test_library_write_is_atomic(tmp_path, chop, monkeypatch):
    lib = SkillLibrary(tmp_path)
    skill = chop[0]
    assert lib.save(skill) == 1
    before = (tmp_path / 'chop.v1.json').read_bytes()

    def crash(*args, **kwargs):
        raise OSError('disk full')
    monkeypatch.setattr(storage.os, 'link', crash)
    with pytest.raises(OSError):
        lib.save(skill)
    assert sorted(os.listdir(tmp_path)) == ['chop.v1.json']    # no partial file, no staging file left
    assert (tmp_path / 'chop.v1.json').read_bytes() == before

    def bad_dump(obj):
        raise TypeError('not serialisable')
    monkeypatch.undo()
    monkeypatch.setattr(storage, '_encode', bad_dump)
    with pytest.raises(TypeError):
        lib.save(skill)
    assert sorted(os.listdir(tmp_path)) == ['chop.v1.json']
