"""Persistence (manip_learning_ros.storage): versions, fallback to the last good one, files set aside."""
import os

import numpy as np
import pytest

from manip_learning_ros import storage


def test_versions_fall_back_to_the_newest_good_one(tmp_path):
    base = str(tmp_path / 'item.json')
    assert storage.read_latest(base) == (None, None)
    for k in range(1, 5):
        assert storage.write_version(base, {'k': k}, keep=3) == k
    assert storage.versions(base) == [2, 3, 4]
    assert storage.read_latest(base) == ({'k': 4}, 4)
    open(storage.version_path(base, 4), 'w').write('{"k": ')          # truncated
    open(storage.version_path(base, 3), 'w').write('')                # empty
    warnings = []
    assert storage.read_latest(base, warn=warnings.append) == ({'k': 2}, 2)
    assert len(warnings) == 2 and all('set aside as item.v' in w for w in warnings)
    assert sorted(f.split('.corrupt-')[0] for f in os.listdir(tmp_path)) == [
        'item.v2.json', 'item.v3.json', 'item.v4.json']
    assert storage.write_version(base, {'k': 5}) == 3                 # set-aside files are not versions


def test_check_failure_sets_aside_and_the_legacy_file_is_the_last_fallback(tmp_path):
    base = str(tmp_path / 'item.json')
    storage.atomic_write_json(base, {'k': 0})
    storage.write_version(base, {'k': 'one'})

    def check(doc):
        return int(doc['k'])
    warnings = []
    assert storage.read_latest(base, check, warnings.append) == (0, 0)
    assert 'ValueError' in warnings[0]
    assert storage.write_version(base, {'k': 2}, keep=1) == 1     # v1 was set aside
    assert not os.path.exists(base) and storage.versions(base) == [1]
    storage.atomic_write_json(base, {'k': 0})
    storage.discard(base)
    assert storage.read_latest(base, check) == (None, None)


def test_unreadable_documents_are_value_errors(tmp_path):
    path = str(tmp_path / 'deep.json')
    open(path, 'w').write('[' * 100000 + ']' * 100000)
    with pytest.raises(ValueError, match='nested too deeply'):
        storage.read_json(path)
    open(path, 'wb').write(b'\xff\xfe\x00garbage')
    with pytest.raises(ValueError):
        storage.read_json(path)
    assert storage.read_checked(path, lambda doc: doc) is None and not os.path.exists(path)


def test_stray_files_are_set_aside_and_dot_files_ignored(tmp_path):
    for name in ('bottle.json', 'cup.v2.json', 'bottle (copy).json', '.bottle.v3.json.abc123',
                 'old.json.corrupt-20260101T000000Z', 'notes.txt'):
        (tmp_path / name).write_text('{}')
    warnings = []
    assert storage.list_items(str(tmp_path), warnings.append) == ['bottle', 'cup']
    assert len(warnings) == 1 and 'bottle (copy).json' in warnings[0]
    assert not (tmp_path / 'bottle (copy).json').exists()
    assert any(f.startswith('bottle (copy).json.stray-') for f in os.listdir(tmp_path))


def test_a_crash_inside_a_write_leaves_the_previous_versions(tmp_path, monkeypatch):
    base = str(tmp_path / 'item.json')
    storage.write_version(base, {'k': 1})

    def killed(*args, **kwargs):
        raise KeyboardInterrupt('killed')
    monkeypatch.setattr(storage.os, 'link', killed)
    with pytest.raises(KeyboardInterrupt):
        storage.write_version(base, {'k': 2})
    monkeypatch.undo()
    assert os.listdir(tmp_path) == ['item.v1.json'] and storage.read_latest(base) == ({'k': 1}, 1)


def test_content_id_names_content():
    a = np.arange(6.0).reshape(2, 3)
    assert storage.content_id(a, 'x') == storage.content_id(a.copy(), 'x')
    assert storage.content_id(a, 'x') != storage.content_id(a.reshape(3, 2), 'x')
    assert storage.content_id(a, 'x') != storage.content_id(a + 1e-12, 'x')
    assert storage.content_id([1, 2]) != storage.content_id([1], [2])
