"""The ProMP's learned demonstrations on disk (adaptation.promp_store): one atomic file per demonstration,
nothing learned twice across crashes, a corrupt model rebuilt from all of them, out-of-limit ones refused."""
import os

import numpy as np
import pytest

from manip_learning_ros import storage
from manip_learning_ros.adaptation import promp_store
from manip_learning_ros.adaptation.promp_store import ProMPStore
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos
from manip_learning_ros.paths import share_path
from manip_learning_ros.robot.kinematics import BaxterArm


@pytest.fixture(scope='module')
def setting():
    arm = BaxterArm('left')
    shipped = [(d['stamps'], d['positions']) for d in load_demos(share_path('data', 'transfer_demos', 'train.json'))]
    rng = np.random.default_rng(3)
    new = [(s, np.clip(p + rng.normal(0.0, 0.02, 7), arm.lower, arm.upper)) for s, p in shipped[:3]]
    return arm, shipped, new


def store(setting, tmp_path, **kwargs):
    arm, shipped, _ = setting
    return ProMPStore(str(tmp_path / 'transfer.json'), shipped, 10, 100, arm.lower, arm.upper, **kwargs)


def test_learned_demonstrations_survive_and_are_not_learned_twice(setting, tmp_path):
    _, shipped, new = setting
    first = store(setting, tmp_path)
    assert len(first.demos) == len(shipped) and first.promp.n_demos == len(shipped)
    assert first.learn(['sha256:a', 'a@1.0'], *new[0])
    assert not first.learn(['a@1.0'], *new[0])                  # re-delivered: recognised by either id
    assert not first.learn(['sha256:a2'], *new[0])               # same data under another id: recorded only
    assert first.learn(['sha256:b'], *new[1])
    assert first.promp.n_demos == len(shipped) + 2
    restarted = store(setting, tmp_path)
    assert len(restarted.demos) == len(shipped) + 2 and restarted.known(['sha256:a2'])
    assert np.allclose(restarted.promp.mu_w, first.promp.mu_w)
    assert not restarted.learn(['sha256:b'], *new[1])


def test_truncated_model_is_rebuilt_from_all_demonstrations(setting, tmp_path):
    _, shipped, new = setting
    first = store(setting, tmp_path)
    for k, demo in enumerate(new):
        first.learn([f'sha256:{k}'], *demo)
    model = tmp_path / 'transfer.json'
    model.write_text(model.read_text()[:1000])
    warnings = []
    again = store(setting, tmp_path, warn=warnings.append)
    assert again.promp.n_demos == len(shipped) + 3 and np.allclose(again.promp.mu_w, first.promp.mu_w)
    assert 'set aside' in warnings[0] and any('.corrupt-' in f for f in os.listdir(tmp_path))
    model.write_text('')                                         # empty
    assert store(setting, tmp_path).promp.n_demos == len(shipped) + 3


def test_kill_between_the_demonstration_and_the_model_write(setting, tmp_path, monkeypatch):
    _, shipped, new = setting
    first = store(setting, tmp_path)

    def killed(self):
        raise KeyboardInterrupt('kill -9 after the demonstration file was written')
    monkeypatch.setattr(ProMPStore, '_write_model', killed)
    with pytest.raises(KeyboardInterrupt):
        first.learn(['sha256:a'], *new[0])
    monkeypatch.undo()
    warnings = []
    again = store(setting, tmp_path, warn=warnings.append)     # the model names fewer demonstrations: refit
    assert again.promp.n_demos == len(shipped) + 1 and 'fitting again' in warnings[0]
    assert not again.learn(['sha256:a'], *new[0])             # the re-delivery is not learned a second time
    assert len(os.listdir(tmp_path / 'transfer.demonstrations')) == 1


def test_kill_before_the_demonstration_write_learns_it_once_later(setting, tmp_path, monkeypatch):
    _, shipped, new = setting
    first = store(setting, tmp_path)

    def killed(path, doc):
        raise KeyboardInterrupt('kill -9 before the demonstration file was written')
    monkeypatch.setattr(promp_store.storage, 'atomic_write_json', killed)
    with pytest.raises(KeyboardInterrupt):
        first.learn(['sha256:a'], *new[0])
    monkeypatch.undo()
    again = store(setting, tmp_path)
    assert again.promp.n_demos == len(shipped) and again.learn(['sha256:a'], *new[0])
    assert again.promp.n_demos == len(shipped) + 1


def test_out_of_limit_demonstrations_are_refused(setting, tmp_path):
    _, shipped, new = setting
    first = store(setting, tmp_path)
    stamps, positions = new[0]
    bad = positions.copy()
    bad[:, 0] = np.linspace(3.0, 6.0, len(bad))                  # s0 of 3-6 rad: beyond Baxter's 1.70
    with pytest.raises(ValueError, match='outside the joint limits: joint 0 reaches 3.000'):
        first.learn(['sha256:bad'], stamps, bad)
    assert not os.path.exists(tmp_path / 'transfer.demonstrations') and first.promp.n_demos == len(shipped)
    # one stored before the check existed is set aside at start
    storage.atomic_write_json(str(tmp_path / 'transfer.demonstrations' / 'old.json'),
                              {'ids': ['x'], 'stamps': stamps, 'positions': bad})
    warnings = []
    assert store(setting, tmp_path, warn=warnings.append).promp.n_demos == len(shipped)
    assert 'outside the joint limits' in warnings[0]


def test_model_file_of_the_earlier_format_is_split(setting, tmp_path):
    """The earlier node kept every demonstration in the model file: the learned ones become files."""
    _, shipped, new = setting
    storage.atomic_write_json(str(tmp_path / 'transfer.json'), {'skill': 'transfer', 'promp': {}, 'demonstrations': [
        {'stamps': s, 'positions': p} for s, p in shipped + new[:2]]})
    migrated = store(setting, tmp_path)
    assert len(migrated.learned) == 2 and migrated.promp.n_demos == len(shipped) + 2
    assert storage.read_json(str(tmp_path / 'transfer.json'))['format'] == promp_store.FORMAT
    assert store(setting, tmp_path).promp.n_demos == len(shipped) + 2
