"""Recorded hand-tracker sessions on disk: CSV, JSON and MCAP, and the set-up YAML (thesis Sec. 2.3.1, 2.4).

CSV (``.csv``), one frame per row, camera frame, declared units (metres by default)::

    # units: m
    # frame_id: kinect_rgb_optical_frame
    # name: chop_train
    stamp,demo,palm_x,palm_y,palm_z,thumb_x,thumb_y,thumb_z,index_x,index_y,index_z,confidence
    0.000000,0,0.0310,0.2455,1.0612,...

``stamp`` in seconds; ``demo`` the demonstration index (-1 or empty = not given; optional column);
``confidence`` in [0, 1] (optional, default 1). An empty field or ``nan`` is a dropout. Columns are found by
name (any order, extra columns ignored). Leading ``# key: value`` lines are metadata (``units: mm`` declares
millimetres, converted on processing). A row with a non-numeric field keeps its stamp and becomes a dropout;
a row with a wrong number of fields or no stamp is skipped; both are listed in ``session.meta['bad_rows']``.

JSON (``.json``)::

    {"format": "manip_learning_ros/hand_tracker_session", "version": 1, "name": ..., "units": "m",
     "frame_id": ..., "frames": {"stamp": [...], "demo": [...], "palm": [[x, y, z], ...], "thumb": ...,
     "index": ..., "confidence": [...]}}

with ``null`` for NaN.

MCAP (``.mcap``): messages on ``/hand_tracker/frames`` of type ``manip_learning_msgs/msg/HandTrackerFrame``
(CDR, ros2msg schema :data:`HAND_TRACKER_FRAME_SCHEMA`), readable by ``ros2 bag`` and Foxglove. Stamps are
``header.stamp``; frames are read in recording order. ``demonstration_index`` is uint32: a frame without a
demonstration index is written as :data:`NO_DEMO_INDEX` (2**32 - 1) and read back as -1. Session name and
units go to the MCAP metadata record ``hand_tracker_session``.

Set-up YAML (:func:`write_setup_yaml`): ``extrinsics`` (T_base_camera as translation + quaternion x, y, z, w,
or ``matrix`` 4x4) and ``body_frame`` (demonstrator_centre, robot_centre, mapping; see tracker_processing).
"""
import csv
import io
import json
import math
import os
import struct

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

from manip_learning_ros import storage
from manip_learning_ros.paths import share_path
from .tracker_processing import UNKNOWN_DEMO, BodyFrame, Extrinsics, TrackerSession, process_session

CSV_COLUMNS = ('stamp', 'demo', 'palm_x', 'palm_y', 'palm_z', 'thumb_x', 'thumb_y', 'thumb_z',
               'index_x', 'index_y', 'index_z', 'confidence')
_REQUIRED = ('stamp',) + CSV_COLUMNS[2:11]
JSON_FORMAT = 'manip_learning_ros/hand_tracker_session'
TOPIC = '/hand_tracker/frames'
MSG_TYPE = 'manip_learning_msgs/msg/HandTrackerFrame'
NO_DEMO_INDEX = 2 ** 32 - 1
MAX_SESSION_BYTES = 64 * 2 ** 20  # a recording file (a 20-minute 30 Hz CSV session has about 4 MB)
# what a malformed recording raises in the csv, json and mcap readers besides ValueError
_MALFORMED = (csv.Error, RecursionError, TypeError, KeyError, IndexError, AttributeError, struct.error, EOFError,
              McapError)
_SEP = '=' * 80
HAND_TRACKER_FRAME_SCHEMA = f"""\
# manip_learning_msgs/msg/HandTrackerFrame: one frame of a markerless hand tracker (camera frame, metres)
std_msgs/Header header
uint32 demonstration_index
geometry_msgs/Point palm
geometry_msgs/Point thumb_tip
geometry_msgs/Point index_tip
float32 confidence
{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
{_SEP}
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
"""


def _num(text):
    text = text.strip()
    return math.nan if text == '' or text.lower() == 'nan' else float(text)


def _fmt(x):
    return '' if not np.isfinite(x) else f'{x:.6f}'


# ---------------------------------------------------------------- CSV

def write_session_csv(path, session):
    """Write a session in the documented CSV format (atomic)."""
    out = io.StringIO()
    out.write(f'# units: {session.units}\n# frame_id: {session.frame_id}\n# name: {session.name}\n')
    w = csv.writer(out, lineterminator='\n')
    w.writerow(CSV_COLUMNS)
    for k in range(len(session)):
        row = [_fmt(session.stamps[k]), str(int(session.demo[k]))]
        for p in (session.palm, session.thumb, session.index):
            row += [_fmt(v) for v in p[k]]
        row.append(_fmt(session.confidence[k]))
        w.writerow(row)
    storage.atomic_write_bytes(path, out.getvalue().encode())


def read_session_csv(path, name=None):
    """Read a CSV session (format in the module docstring)."""
    lines = storage.read_input_file(path, MAX_SESSION_BYTES, 'session').decode().splitlines()
    meta = {}
    k = 0
    while k < len(lines) and (lines[k].startswith('#') or not lines[k].strip()):
        key, sep, value = lines[k].lstrip('#').partition(':')
        if sep:
            meta[key.strip()] = value.strip()
        k += 1
    if k == len(lines):
        raise ValueError(f'{path}: no CSV header line (expected {",".join(CSV_COLUMNS)})')
    header = [h.strip() for h in next(csv.reader([lines[k]]))]
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        raise ValueError(f'{path}: CSV header lacks columns {missing}; expected {",".join(CSV_COLUMNS)}')
    col = {c: header.index(c) for c in CSV_COLUMNS if c in header}
    rows, bad = [], []
    for lineno, fields in enumerate(csv.reader(lines[k + 1:]), start=k + 2):
        if not fields or all(not f.strip() for f in fields):
            continue
        try:
            if len(fields) != len(header):
                raise ValueError('field count')
            stamp = float(fields[col['stamp']])
        except ValueError:
            bad.append(lineno)
            continue
        values = []
        for c in CSV_COLUMNS[1:]:
            try:
                values.append(_num(fields[col[c]]) if c in col else math.nan)
            except ValueError:
                values.append(math.nan)
                if lineno not in bad:
                    bad.append(lineno)
        rows.append([stamp] + values)
    data = np.array(rows, dtype=float).reshape(-1, len(CSV_COLUMNS))
    demo = data[:, 1]
    demo = np.where(np.isfinite(demo), demo, UNKNOWN_DEMO).astype(np.int64)
    conf = data[:, 11] if 'confidence' in col else np.ones(len(data))
    units = meta.pop('units', 'm')
    meta['bad_rows'] = bad
    meta['path'] = os.path.abspath(path)
    return TrackerSession(data[:, 0], data[:, 2:5], data[:, 5:8], data[:, 8:11], conf, demo, units,
                          meta.pop('frame_id', 'kinect_rgb_optical_frame'),
                          name or meta.pop('name', None) or os.path.splitext(os.path.basename(path))[0], meta)


# ---------------------------------------------------------------- JSON

def _nan_to_none(a):
    return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]


def session_to_dict(session):
    """JSON-able form of a TrackerSession (NaN written as null); see session_from_dict."""
    def pts(p):
        return [_nan_to_none(r) for r in p]
    return {'format': JSON_FORMAT, 'version': 1, 'name': session.name, 'units': session.units,
            'frame_id': session.frame_id,
            'frames': {'stamp': _nan_to_none(session.stamps), 'demo': [int(d) for d in session.demo],
                       'palm': pts(session.palm), 'thumb': pts(session.thumb), 'index': pts(session.index),
                       'confidence': _nan_to_none(session.confidence)}}


def session_from_dict(d):
    """TrackerSession from its JSON form; ValueError on a document of another format or shape."""
    if not isinstance(d, dict) or d.get('format') != JSON_FORMAT:
        raise ValueError(f"not a hand-tracker session document (format must be {JSON_FORMAT!r})")
    f = d.get('frames')
    if not isinstance(f, dict) or any(k not in f for k in ('stamp', 'palm', 'thumb', 'index')):
        raise ValueError("session document needs frames.stamp, frames.palm, frames.thumb and frames.index")

    def arr(v, shape_tail=()):
        a = np.array([np.nan if x is None else x for x in v] if not shape_tail else
                     [[np.nan if x is None else x for x in r] for r in v], dtype=float)
        return a.reshape((-1,) + shape_tail)
    n = len(f['stamp'])
    return TrackerSession(arr(f['stamp']), arr(f['palm'], (3,)), arr(f['thumb'], (3,)), arr(f['index'], (3,)),
                          arr(f['confidence']) if 'confidence' in f else None,
                          np.asarray(f.get('demo', [UNKNOWN_DEMO] * n), dtype=np.int64),
                          d.get('units', 'm'), d.get('frame_id', 'kinect_rgb_optical_frame'),
                          d.get('name', 'session'))


def write_session_json(path, session):
    """Write a session as JSON, atomically."""
    storage.atomic_write_json(path, session_to_dict(session))


def read_session_json(path):
    """Read a session written by write_session_json; ValueError if it is not one."""
    session = session_from_dict(json.loads(storage.read_input_file(path, MAX_SESSION_BYTES, 'session').decode()))
    session.meta['path'] = os.path.abspath(path)
    return session


# ---------------------------------------------------------------- MCAP

def _get(obj, name):
    return obj[name] if isinstance(obj, dict) else getattr(obj, name)


def frame_message(session, k):
    """Frame k of a session as a HandTrackerFrame message dict (for the mcap ROS 2 writer)."""
    stamp = float(session.stamps[k])
    if not np.isfinite(stamp) or stamp < 0:
        raise ValueError(f'frame {k}: stamp {stamp} cannot be a ROS time')
    sec = int(math.floor(stamp))
    nanosec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
    demo = int(session.demo[k])

    def point(p):
        return {'x': float(p[0]), 'y': float(p[1]), 'z': float(p[2])}
    return {'header': {'stamp': {'sec': sec, 'nanosec': nanosec}, 'frame_id': session.frame_id},
            'demonstration_index': demo if demo >= 0 else NO_DEMO_INDEX,
            'palm': point(session.palm[k]), 'thumb_tip': point(session.thumb[k]),
            'index_tip': point(session.index[k]), 'confidence': float(session.confidence[k])}


def session_from_messages(messages, name='session', units='m'):
    """TrackerSession from HandTrackerFrame messages in arrival order: decoded MCAP messages, rclpy messages
    or dicts with the same fields (duck-typed, no ROS import)."""
    stamps, demo, palm, thumb, index, conf = [], [], [], [], [], []
    frame_id = 'kinect_rgb_optical_frame'
    for m in messages:
        header = _get(m, 'header')
        st = _get(header, 'stamp')
        stamps.append(_get(st, 'sec') + _get(st, 'nanosec') * 1e-9)
        frame_id = _get(header, 'frame_id') or frame_id
        d = int(_get(m, 'demonstration_index'))
        demo.append(UNKNOWN_DEMO if d == NO_DEMO_INDEX else d)
        for lst, key in ((palm, 'palm'), (thumb, 'thumb_tip'), (index, 'index_tip')):
            p = _get(m, key)
            lst.append([_get(p, 'x'), _get(p, 'y'), _get(p, 'z')])
        conf.append(_get(m, 'confidence'))
    return TrackerSession(np.asarray(stamps, dtype=float), np.reshape(palm, (-1, 3)), np.reshape(thumb, (-1, 3)),
                          np.reshape(index, (-1, 3)), np.asarray(conf, dtype=float),
                          np.asarray(demo, dtype=np.int64), units, frame_id, name)


def write_session_mcap(path, session, topic=TOPIC):
    """Write a session as HandTrackerFrame messages (log time = header stamp) to an MCAP file (atomic)."""
    msgs = [frame_message(session, k) for k in range(len(session))]
    buf = io.BytesIO()
    writer = Writer(buf)
    schema = writer.register_msgdef(MSG_TYPE, HAND_TRACKER_FRAME_SCHEMA)
    for k, msg in enumerate(msgs):
        t = msg['header']['stamp']['sec'] * 1_000_000_000 + msg['header']['stamp']['nanosec']
        writer.write_message(topic, schema, msg, log_time=t, publish_time=t, sequence=k)
    writer.add_metadata('hand_tracker_session', {'name': session.name, 'units': session.units})
    writer.finish()
    storage.atomic_write_bytes(path, buf.getvalue())


def read_session_mcap(path, topic=TOPIC, name=None):
    """Read the HandTrackerFrame messages of `topic` from an MCAP file, in recording order."""
    with io.BytesIO(storage.read_input_file(path, MAX_SESSION_BYTES, 'session')) as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None or not any(c.topic == topic for c in summary.channels.values()):
            raise ValueError(f'{path}: no channel {topic!r} in the MCAP file')
        schema_names = {summary.schemas[c.schema_id].name for c in summary.channels.values() if c.topic == topic}
        if schema_names != {MSG_TYPE}:
            raise ValueError(f'{path}: topic {topic!r} has type {sorted(schema_names)}, expected {MSG_TYPE}')
        meta = {}
        for record in reader.iter_metadata():
            if record.name == 'hand_tracker_session':
                meta = dict(record.metadata)
        fh.seek(0)
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        msgs = [m for _, _, _, m in reader.iter_decoded_messages(topics=[topic], log_time_order=False)]
    session = session_from_messages(msgs, name or meta.get('name') or os.path.splitext(os.path.basename(path))[0],
                                    meta.get('units', 'm'))
    session.meta['path'] = os.path.abspath(path)
    return session


# ---------------------------------------------------------------- any format, set-up

def read_session(path):
    """Read a session by file extension (.csv, .json, .mcap): a regular file of at most MAX_SESSION_BYTES.
    Raises ValueError with the reason for anything else, whatever the parser found wrong."""
    ext = os.path.splitext(path)[1].lower()
    readers = {'.csv': read_session_csv, '.json': read_session_json, '.mcap': read_session_mcap}
    if ext not in readers:
        raise ValueError(f'{path}: unknown session format {ext!r}; use .csv, .json or .mcap')
    try:
        return readers[ext](path)
    except _MALFORMED as exc:
        raise ValueError(f'{path}: malformed {ext[1:]} session ({type(exc).__name__}: {exc})') from exc


def write_session(path, session):
    """Write a session by file extension (.csv, .json, .mcap)."""
    ext = os.path.splitext(path)[1].lower()
    writers = {'.csv': write_session_csv, '.json': write_session_json, '.mcap': write_session_mcap}
    if ext not in writers:
        raise ValueError(f'{path}: unknown session format {ext!r}; use .csv, .json or .mcap')
    writers[ext](path, session)


def setup_to_dict(extrinsics, body):
    """The set-up YAML form of camera extrinsics and body frame."""
    return {'extrinsics': extrinsics.to_dict(), 'body_frame': body.to_dict()}


def setup_from_dict(d):
    """(Extrinsics, BodyFrame) from {'extrinsics': ..., 'body_frame': ...}."""
    if not isinstance(d, dict) or 'extrinsics' not in d or 'body_frame' not in d:
        raise ValueError("set-up needs 'extrinsics' and 'body_frame' sections")
    return Extrinsics.from_dict(d['extrinsics']), BodyFrame.from_dict(d['body_frame'])


def write_setup_yaml(path, extrinsics, body, comment=''):
    """Write extrinsics and body frame as YAML (atomic)."""
    text = ''.join(f'# {line}\n' for line in comment.splitlines())
    text += yaml.safe_dump(setup_to_dict(extrinsics, body), sort_keys=False, default_flow_style=None)
    storage.atomic_write_bytes(path, text.encode())


def read_setup_yaml(path):
    """(Extrinsics, BodyFrame) from a set-up YAML file."""
    with open(path) as fh:
        return setup_from_dict(yaml.safe_load(fh))


SETUP_FILE = 'kinect_extrinsics.yaml'


def resolve_setup(path=None, setup_path=None):
    """The one set-up rule of the offline loader (load_demonstrations) and of the replay service and live
    input of hand_tracker_ingest: a set-up file given explicitly (argument / node parameter ``setup_file``)
    wins; else the kinect_extrinsics.yaml beside the recording `path`; else the one shipped with the
    synthetic demonstrations (data/demonstrations). Returns (Extrinsics, BodyFrame, file used). Positions
    placed with the wrong set-up are not rejected, but land outside the robot workspace and are warned about
    (tracker_processing step 8)."""
    if not setup_path and path is not None:
        beside = os.path.join(os.path.dirname(os.path.abspath(path)), SETUP_FILE)
        setup_path = beside if os.path.isfile(beside) else None
    setup_path = setup_path or share_path('data', 'demonstrations', SETUP_FILE)
    extrinsics, body = read_setup_yaml(setup_path)
    return extrinsics, body, setup_path


def load_demonstrations(path, setup_path=None, params=None):
    """Read a recorded session and run the ingest (tracker_processing.process_session) on it, with the set-up
    of resolve_setup (named in every result's source['setup']). Returns the list of results."""
    extrinsics, body, used = resolve_setup(path, setup_path)
    results = process_session(read_session(path), extrinsics, body, params)
    for r in results:
        r.source['setup'] = used
    return results
