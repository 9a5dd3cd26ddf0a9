"""Tests of recorded hand-tracker sessions: CSV, JSON, MCAP and the set-up YAML."""
import json
import os
from types import SimpleNamespace

import numpy as np
import pytest

from manip_learning_ros.paths import share_path
from manip_learning_ros.demonstration.tracker_processing import BodyFrame, Extrinsics, ProcessingParams, TrackerSession
from manip_learning_ros.demonstration.tracker_sessions import (CSV_COLUMNS, HAND_TRACKER_FRAME_SCHEMA, MSG_TYPE, NO_DEMO_INDEX,
                                                 TOPIC, frame_message, load_demonstrations, read_session,
                                                 read_session_csv, read_session_mcap, read_setup_yaml,
                                                 resolve_setup,
                                                 session_from_messages, write_session, write_setup_yaml)


def make_session():
    rng = np.random.default_rng(0)
    n = 40
    stamps = 1700000000.0 + np.arange(n) / 30.0
    palm, thumb, index = (rng.normal(0.0, 0.3, (n, 3)) + [0.0, 0.0, 1.0] for _ in range(3))
    palm[5] = np.nan
    thumb[7, 1] = np.nan
    conf = rng.uniform(0.5, 1.0, n)
    conf[9] = np.nan
    demo = np.r_[np.zeros(15), np.full(5, -1), np.ones(20)].astype(int)
    return TrackerSession(stamps, palm, thumb, index, conf, demo, 'm', 'kinect_optical', 'rec')


def assert_same(a, b, atol):
    np.testing.assert_allclose(a.stamps, b.stamps, atol=atol, rtol=0)
    for k in ('palm', 'thumb', 'index', 'confidence'):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), atol=atol, rtol=0)   # NaN where NaN
    np.testing.assert_array_equal(a.demo, b.demo)
    assert (a.units, a.frame_id, a.name) == (b.units, b.frame_id, b.name)


@pytest.mark.parametrize('ext', ['.csv', '.json', '.mcap'])
def test_round_trip(tmp_path, ext):
    s = make_session()
    path = str(tmp_path / f'rec{ext}')
    write_session(path, s)
    back = read_session(path)
    assert_same(back, s, atol=2e-6 if ext == '.csv' else 1e-6 if ext == '.mcap' else 0.0)
    if ext == '.mcap':   # float32 confidence, nanosecond stamps
        np.testing.assert_allclose(back.palm, s.palm, atol=0, rtol=0)


def test_csv_layout_and_units(tmp_path):
    s = make_session()
    s.units = 'mm'
    path = tmp_path / 'rec.csv'
    write_session(str(path), s)
    lines = path.read_text().splitlines()
    assert lines[:3] == ['# units: mm', '# frame_id: kinect_optical', '# name: rec']
    assert lines[3] == ','.join(CSV_COLUMNS)
    row5 = lines[4 + 5].split(',')
    assert row5[2:5] == ['', '', '']                # dropout = empty fields
    assert read_session_csv(str(path)).units == 'mm'


def test_csv_reader_tolerates_column_order_missing_optionals_and_bad_rows(tmp_path):
    path = tmp_path / 'hand.csv'
    path.write_text('index_x,index_y,index_z,stamp,palm_x,palm_y,palm_z,thumb_x,thumb_y,thumb_z,extra\n'
                    '1,2,3,0.0,4,5,6,7,8,9,x\n'
                    '1,2,3,0.1,nan,5,6,7,8,9,x\n'
                    '1,2,3,0.2,oops,5,6,7,8,9,x\n'
                    '1,2,3,0.3,4,5\n'
                    '1,2,3,,4,5,6,7,8,9,x\n'
                    '1,2,3,0.5,4,5,6,7,8,9,x\n')
    s = read_session_csv(str(path))
    np.testing.assert_allclose(s.stamps, [0.0, 0.1, 0.2, 0.5])
    np.testing.assert_allclose(s.index[0], [1, 2, 3])
    np.testing.assert_allclose(s.palm[3], [4, 5, 6])
    assert np.isnan(s.palm[1, 0]) and np.isnan(s.palm[2, 0])
    np.testing.assert_array_equal(s.demo, -1)
    np.testing.assert_array_equal(s.confidence, 1.0)
    assert s.meta['bad_rows'] == [4, 5, 6] and s.name == 'hand'


def test_csv_without_required_columns_raises(tmp_path):
    path = tmp_path / 'bad.csv'
    path.write_text('stamp,palm_x,palm_y\n0,1,2\n')
    with pytest.raises(ValueError, match='lacks columns'):
        read_session_csv(str(path))
    path.write_text('# only a comment\n')
    with pytest.raises(ValueError, match='no CSV header'):
        read_session_csv(str(path))


def test_json_is_strict_json(tmp_path):
    path = tmp_path / 'rec.json'
    write_session(str(path), make_session())

    def refuse(name):
        raise AssertionError(f'non-standard JSON constant {name}')
    doc = json.loads(path.read_text(), parse_constant=refuse)
    assert doc['frames']['palm'][5] == [None, None, None]
    path.write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match='not a hand-tracker session'):
        read_session(str(path))


def test_mcap_schema_topic_and_sentinel(tmp_path):
    from mcap.reader import make_reader
    s = make_session()
    path = str(tmp_path / 'rec.mcap')
    write_session(path, s)
    with open(path, 'rb') as fh:
        summary = make_reader(fh).get_summary()
    (channel,) = summary.channels.values()
    schema = summary.schemas[channel.schema_id]
    assert channel.topic == TOPIC and channel.message_encoding == 'cdr'
    assert schema.name == MSG_TYPE and schema.encoding == 'ros2msg'
    assert schema.data.decode() == HAND_TRACKER_FRAME_SCHEMA
    for dep in ('std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/Point'):
        assert f'MSG: {dep}' in HAND_TRACKER_FRAME_SCHEMA
    assert frame_message(s, 16)['demonstration_index'] == NO_DEMO_INDEX
    assert summary.statistics.message_count == len(s)
    with pytest.raises(ValueError, match='no channel'):
        read_session_mcap(path, topic='/other')


def test_schema_matches_the_package_message_definition():
    msg = os.path.join(os.path.dirname(__file__), '..', 'msg_defs', 'msg', 'HandTrackerFrame.msg')

    def fields(text):
        return [line.split('#')[0].strip() for line in text.splitlines() if line.split('#')[0].strip()]
    with open(msg) as fh:
        assert fields(fh.read()) == fields(HAND_TRACKER_FRAME_SCHEMA.split('=' * 80)[0])


def test_mcap_keeps_recording_order(tmp_path):
    s = make_session()
    swapped = s.subset(np.r_[0:10, 11, 10, 12:40])
    path = str(tmp_path / 'swapped.mcap')
    write_session(path, swapped)
    np.testing.assert_allclose(read_session(path).stamps, swapped.stamps, atol=1e-6, rtol=0)


def test_session_from_message_objects():
    s = make_session()
    msgs = [frame_message(s, k) for k in range(3)]

    def ns(d):
        return SimpleNamespace(**{k: ns(v) if isinstance(v, dict) else v for k, v in d.items()})
    for batch in (msgs, [ns(m) for m in msgs]):
        back = session_from_messages(batch, name='live')
        np.testing.assert_allclose(back.stamps, s.stamps[:3], atol=1e-6, rtol=0)
        np.testing.assert_allclose(back.index, s.index[:3])
        assert back.frame_id == 'kinect_optical' and back.name == 'live'


def test_frame_with_invalid_stamp_cannot_be_a_ros_message():
    s = make_session()
    s.stamps[0] = np.nan
    with pytest.raises(ValueError, match='ROS time'):
        frame_message(s, 0)


def test_setup_yaml_round_trip(tmp_path):
    q = np.array([0.1, -0.2, 0.3, 0.9])
    ext = Extrinsics.from_translation_quaternion([0.1, 0.2, 0.6], q / np.linalg.norm(q))
    body = BodyFrame([1.4, 0.1, 0.0], [0.0, 0.0, 0.02], 'mirror_facing')
    path = str(tmp_path / 'setup.yaml')
    write_setup_yaml(path, ext, body, 'a comment\nsecond line')
    ext2, body2 = read_setup_yaml(path)
    np.testing.assert_allclose(ext2.matrix, ext.matrix, atol=1e-12)
    np.testing.assert_allclose(body2.demonstrator_centre, body.demonstrator_centre)
    np.testing.assert_allclose(body2.mapping, body.mapping)
    (tmp_path / 'm.yaml').write_text('extrinsics:\n  matrix: [[1,0,0,0.5],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n'
                                     'body_frame:\n  demonstrator_centre: [1, 0, 0]\n  mapping: identity\n')
    ext3, body3 = read_setup_yaml(str(tmp_path / 'm.yaml'))
    np.testing.assert_allclose(ext3.translation, [0.5, 0, 0])
    np.testing.assert_allclose(body3.mapping, np.eye(3))
    (tmp_path / 'x.yaml').write_text('extrinsics: {}\n')
    with pytest.raises(ValueError):
        read_setup_yaml(str(tmp_path / 'x.yaml'))


def test_one_setup_rule_explicit_then_beside_then_shipped(tmp_path):
    s = make_session()
    s.palm[5] = s.palm[4]
    s.thumb[7] = s.thumb[6]
    rec = str(tmp_path / 'rec.json')
    write_session(rec, s)
    params = ProcessingParams(min_duration=0.3, outlier_jump=5.0)
    shipped = share_path('data', 'demonstrations', 'kinect_extrinsics.yaml')
    assert resolve_setup(rec)[2] == shipped == load_demonstrations(rec, params=params)[0].source['setup']
    ext = Extrinsics(np.eye(4))
    beside = str(tmp_path / 'kinect_extrinsics.yaml')
    write_setup_yaml(beside, ext, BodyFrame([0.0, 0.0, 0.0], mapping='identity'))
    results = load_demonstrations(rec, params=params)
    assert [r.name for r in results] == ['rec#0', 'rec#1'] and all(r.ok for r in results)
    assert results[0].source['setup'] == beside and resolve_setup(rec, shipped)[2] == shipped
    np.testing.assert_allclose(results[0].stamps, s.stamps[:15], atol=1e-6, rtol=0)
    np.testing.assert_allclose(results[0].palm[0], s.palm[0], atol=0.01)     # identity set-up, no shift


def test_unknown_extension_raises(tmp_path):
    with pytest.raises(ValueError, match='unknown session format'):
        read_session(str(tmp_path / 'a.bag'))
    with pytest.raises(ValueError, match='unknown session format'):
        write_session(str(tmp_path / 'a.txt'), make_session())
