"""Co-active rewards learning (thesis Algorithm 2): update direction, step size, projection, persistence."""
import os

import numpy as np
import pytest

from manip_learning_ros import storage
from manip_learning_ros.adaptation.coactive_learning import CoactiveLearner, learning_error
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.adaptation.reward_features import WeightLayout, trajectory_features


@pytest.fixture(scope='module')
def arm():
    return BaxterArm()


@pytest.fixture(scope='module')
def scene(arm):
    T = 20
    q0 = np.array([-0.9, -1.0, 0.6, 1.8, -0.4, 0.9, -2.5])
    y_D = q0 + np.linspace(0, 1, T + 1)[:, None] * np.array([-0.3, 0.2, 0.0, -0.3, 0.1, 0.1, 0.0])
    bump = np.sin(np.linspace(0, np.pi, T + 1))[:, None]
    y = y_D + 0.02 * bump * np.array([0, 1, 0, -1, 0, 0, 0])          # robot's adapted trajectory
    y_bar = y_D + 0.05 * bump * np.array([1, 0, 0, 0, 0, 0, 0])       # user feedback
    sigma = np.full(y.shape, 0.01)
    obstacles = np.array([[*arm.fk_position(y_D[10]), 0.03]])
    return y, y_bar, y_D, sigma, obstacles


def test_update_follows_algorithm_2(arm, scene, tmp_path):
    y, y_bar, y_D, sigma, obs = scene
    lay = WeightLayout()
    w0 = np.clip(np.full(lay.size, 50.0), lay.lower, lay.upper)
    learner = CoactiveLearner(str(tmp_path / 'w.json'), arm=arm, initial_weights=w0)
    learner.set_adapted(y, y_D, sigma, obs)
    phi_bar = trajectory_features(y_bar, y_D, sigma, obs, arm, lay)
    phi_y = trajectory_features(y, y_D, sigma, obs, arm, lay)
    eta = lay.learning_rates(y.shape[0])
    rec = learner.feedback(y_bar)
    assert rec['iteration'] == 1 and rec['alpha'] == 1.0
    assert np.allclose(rec['eta'], eta)
    assert np.allclose(learner.weights, lay.project(w0 + eta * (phi_bar - phi_y)))
    # the feedback's reward relative to the adapted one increases with the update
    assert learner.weights @ (phi_bar - phi_y) > w0 @ (phi_bar - phi_y)
    rec2 = learner.feedback(y_bar)
    assert rec2['alpha'] == pytest.approx(1 / np.sqrt(2))
    assert np.allclose(rec2['weights_after'],
                       lay.project(rec['weights_after'] + eta * (phi_bar - phi_y) / np.sqrt(2)))
    assert rec['error'] == pytest.approx(np.sum((y_bar - y) ** 2) / (y.shape[0] - 1))
    assert learning_error(y, y) == 0


def test_projection_clips_to_the_feasible_set(arm, scene):
    y, y_bar, y_D, sigma, obs = scene
    lay = WeightLayout()
    learner = CoactiveLearner(None, arm=arm)
    learner.set_adapted(y, y_D, sigma, obs)
    far = y_D + 10.0 * np.sin(np.linspace(0, np.pi, y.shape[0]))[:, None]
    for _ in range(5):
        learner.feedback(far)
    w = learner.weights
    assert np.all(w >= lay.lower) and np.all(w <= lay.upper)
    assert np.all(w[lay.D] == 1.0)          # absurdly far feedback drives w_D to its lower bound 1


def test_one_moderate_feedback_changes_w_D_by_less_than_one(arm, scene):
    """The per-group step (learning_rates) keeps a 0.1-0.3 rad correction from collapsing w_D."""
    y, y_bar, y_D, sigma, obs = scene
    learner = CoactiveLearner(None, arm=arm)
    learner.set_adapted(y, y_D, sigma, obs)
    w0 = learner.weights.copy()
    learner.feedback(y + 0.3 * np.sin(np.linspace(0, np.pi, y.shape[0]))[:, None])
    assert np.max(np.abs(learner.weights[learner.layout.D] - w0[learner.layout.D])) < 1.0


def after_one_update(arm, scene, path):
    y, y_bar, y_D, sigma, obs = scene
    learner = CoactiveLearner(path, arm=arm)
    learner.set_adapted(y, y_D, sigma, obs)
    learner.feedback(y_bar)
    return learner


def test_state_persists_and_reloads(arm, scene, tmp_path):
    y, y_bar, y_D, sigma, obs = scene
    path = str(tmp_path / 'learner.json')
    learner = after_one_update(arm, scene, path)
    again = CoactiveLearner(path, arm=arm)
    assert again.iteration == 1 and np.allclose(again.weights, learner.weights)
    assert len(again.history) == 1 and np.allclose(again.history[0]['feedback'], y_bar)
    assert np.allclose(again.last['y'], y) and again.last['obstacles'].shape == (1, 4)
    rec = again.feedback(y_bar)                 # continues with i = 2
    assert rec['iteration'] == 2 and rec['alpha'] == pytest.approx(1 / np.sqrt(2))
    assert storage.versions(path) == [1, 2, 3]   # set_adapted, then one version per update
    assert storage.read_json(storage.version_path(path, 3))['iteration'] == 2
    again.set_adapted(y + 0.01, y_D, sigma, obs)
    assert storage.versions(path) == [2, 3, 4]   # the newest 3 are kept


def test_invalid_feedback_is_rejected_without_state_change(arm, scene, tmp_path):
    y, y_bar, y_D, sigma, obs = scene
    path = str(tmp_path / 'l.json')
    learner = CoactiveLearner(path, arm=arm)
    with pytest.raises(ValueError, match='no adapted trajectory'):
        learner.feedback(y_bar)
    assert not os.listdir(tmp_path)
    learner.set_adapted(y, y_D, sigma, obs)
    before = sorted(os.listdir(tmp_path))
    w_before = learner.weights.copy()
    nan = y_bar.copy()
    nan[3, 2] = np.nan
    for bad, msg in [(y_bar[:, :6], 'joint positions'), (y_bar[:-1], 'steps, expected'), (nan, 'NaN')]:
        with pytest.raises(ValueError, match=msg):
            learner.feedback(bad)
    assert learner.iteration == 0 and learner.history == [] and np.array_equal(learner.weights, w_before)
    assert sorted(os.listdir(tmp_path)) == before


def test_mismatching_file_is_set_aside(arm, scene, tmp_path):
    path = str(tmp_path / 'x.json')
    storage.atomic_write_json(path, {'format': 'something else'})
    warnings = []
    learner = CoactiveLearner(path, arm=arm, warn=warnings.append)
    assert learner.iteration == 0 and learner.version is None
    assert len(warnings) == 1 and 'not a co-active learner file' in warnings[0]
    assert [f.split('.corrupt-')[0] for f in os.listdir(tmp_path)] == ['x.json']


def test_retried_feedback_is_recognised_across_a_crash(arm, scene, tmp_path):
    """A kill after the update's write but before the reply: the restarted learner recognises the retry
    (same feedback for the same adapted trajectory) and returns the recorded update without applying it."""
    y, y_bar, y_D, sigma, obs = scene
    path = str(tmp_path / 'bottle.json')
    learner = CoactiveLearner(path, arm=arm)
    learner.set_adapted(y, y_D, sigma, obs, source=[12, 5])
    first = learner.feedback(y_bar, idempotent=True)
    restarted = CoactiveLearner(path, arm=arm)
    restarted.set_adapted(y, y_D, sigma, obs, source=[12, 5])    # the latched message, delivered again
    versions = storage.versions(path)
    retry = restarted.feedback(y_bar, idempotent=True)
    assert retry['repeated'] and retry['iteration'] == 1 and np.array_equal(retry['weights_after'],
                                                                            first['weights_after'])
    assert restarted.iteration == 1 and storage.versions(path) == versions    # nothing written
    other = restarted.feedback(y_bar + 0.01, idempotent=True)               # another feedback is applied
    assert other['iteration'] == 2 and not other.get('repeated')
    restarted.set_adapted(y, y_D, sigma, obs, source=[13, 0])    # the same trajectory adapted again
    assert restarted.feedback(y_bar, idempotent=True)['iteration'] == 3


def test_crash_before_the_write_applies_the_retry_once(arm, scene, tmp_path, monkeypatch):
    y, y_bar, y_D, sigma, obs = scene
    path = str(tmp_path / 'bottle.json')
    learner = CoactiveLearner(path, arm=arm)
    learner.set_adapted(y, y_D, sigma, obs, source=[1, 0])

    def killed(*args, **kwargs):
        raise KeyboardInterrupt('killed between the update and its write')
    monkeypatch.setattr(storage.os, 'link', killed)
    with pytest.raises(KeyboardInterrupt):
        learner.feedback(y_bar, idempotent=True)
    monkeypatch.undo()
    assert learner.iteration == 0 and learner.history == []
    restarted = CoactiveLearner(path, arm=arm)
    assert restarted.iteration == 0
    assert restarted.feedback(y_bar, idempotent=True)['iteration'] == 1
    assert not [f for f in os.listdir(tmp_path) if f.startswith('.')]      # no temporary file left


def test_truncated_newest_version_falls_back(arm, scene, tmp_path):
    y_bar = scene[1]
    path = str(tmp_path / 'bottle.json')
    learner = after_one_update(arm, scene, path)
    good = learner.weights.copy()
    learner.feedback(y_bar)
    newest = storage.version_path(path, storage.versions(path)[-1])
    text = open(newest).read()
    open(newest, 'w').write(text[:len(text) // 2])
    warnings = []
    again = CoactiveLearner(path, arm=arm, warn=warnings.append)
    assert again.iteration == 1 and np.array_equal(again.weights, good)
    assert len(warnings) == 1 and 'set aside' in warnings[0]
    assert any('.corrupt-' in f for f in os.listdir(tmp_path))
