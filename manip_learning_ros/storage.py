"""Atomic persistence: everything learned is written to a temporary file and renamed into place,
so a crash never leaves a half-written file and a restart finds the last complete version."""
import json
import os
import tempfile

import numpy as np


def atomic_write_bytes(path, data):
    """Write bytes to path atomically (temp file in the same directory, fsync, os.replace)."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', dir=directory)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; learned files are ordinary files
        with os.fdopen(fd, 'wb') as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _to_jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(v) for v in obj]
    return obj


def atomic_write_json(path, obj):
    """Write a JSON document (numpy arrays become lists) atomically."""
    atomic_write_bytes(path, json.dumps(_to_jsonable(obj), indent=1, sort_keys=True).encode())


def read_json(path):
    """Read a JSON document written by atomic_write_json."""
    with open(path, 'rb') as fh:
        return json.loads(fh.read().decode())
