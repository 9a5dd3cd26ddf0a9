"""Persistence of what the graph learns.

Every write is atomic: a temporary file in the same directory, fsync, then a rename (or a hard link that
claims a new name), so a crash never leaves a half-written file. On top of that:

* Versioned items: an item stored at <base>.json lives in immutable versions <base>.v<k>.json, each one
  complete (write_version). Reading (read_latest) takes the newest version that parses and passes the
  caller's check, falling back to older ones, then to a pre-versioning <base>.json.
* What cannot be read (truncated or empty JSON, a document that fails its check, a stray file such as
  'bottle (copy).json') is set aside, renamed to <name>.corrupt-<UTC time> or <name>.stray-<UTC time>,
  with a message to the caller's warn(); it is never read again and never deleted.
* Idempotence: content_id() names an item by a hash of its content, so a learner records the ids of what
  it learned inside the same file as what it learned, and a re-delivered or retried item is recognised.
"""
import hashlib
import json
import os
import re
import stat
import tempfile
import time

import numpy as np

_VERSION_RE = re.compile(r'^(.+)\.v(\d+)\.json$')
# names of stored items: at most 100 characters, which leaves room in a file name's 255 bytes for
# '.v<k>.json.corrupt-<UTC time>-<n>' (a longer task or object type was a crash loop: 'File name too long')
ITEM_RE = re.compile(r'^[A-Za-z0-9_\-]{1,100}$')
# what read_json raises on a file that is not a readable JSON document (empty, truncated, binary, too deep)
UNREADABLE = (OSError, ValueError, RecursionError)
# what a caller's check raises on a document of the wrong shape
INVALID = (ValueError, KeyError, TypeError, IndexError, AttributeError)


def atomic_write_bytes(path, data):
    """Write bytes to path atomically (temp file in the same directory, fsync, os.replace, fsync of the
    directory so the new name survives a power cut too)."""
    tmp = _write_temporary(path, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
    _fsync_directory(path)


def _fsync_directory(path):
    fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_temporary(path, data):
    """A complete, fsynced copy of data next to path (a dot file); its name is returned."""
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
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return tmp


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


def _encode(obj):
    return json.dumps(_to_jsonable(obj), indent=1, sort_keys=True).encode()


def atomic_write_json(path, obj):
    """Write a JSON document (numpy arrays become lists) atomically."""
    atomic_write_bytes(path, _encode(obj))


def read_json(path):
    """Read a JSON document; ValueError when the file is empty, truncated or not JSON (also one nested too
    deeply to parse), OSError when it cannot be opened."""
    with open(path, 'rb') as fh:
        data = fh.read()
    try:
        return json.loads(data.decode())
    except RecursionError as exc:
        raise ValueError(f'{path}: JSON nested too deeply') from exc


def content_id(*parts):
    """'sha256:<hex>' of the content of parts (arrays by dtype, shape and bytes; anything else by its JSON),
    the identity under which a learned item is recognised when it comes again."""
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            digest.update(f'{part.dtype.str}{part.shape}'.encode())
            digest.update(np.ascontiguousarray(part).tobytes())
        elif isinstance(part, bytes):
            digest.update(part)
        else:
            digest.update(json.dumps(_to_jsonable(part), sort_keys=True).encode())
        digest.update(b'\x00')
    return 'sha256:' + digest.hexdigest()


def set_aside(path, reason, warn=None, kind='corrupt'):
    """Rename path to <path>.<kind>-<UTC time> (never overwriting) so it is not read again; tell warn()."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    target, n = f'{path}.{kind}-{stamp}', 1
    while os.path.lexists(target):
        n += 1
        target = f'{path}.{kind}-{stamp}-{n}'
    os.rename(path, target)
    if warn is not None:
        warn(f'{path} set aside as {os.path.basename(target)}: {reason}')
    return target


def version_path(base, version):
    """<base without .json>.v<version>.json."""
    return f'{os.path.splitext(base)[0]}.v{int(version)}.json'


def versions(base):
    """Sorted version numbers stored for the item at base (<stem>.json)."""
    directory, stem = os.path.split(os.path.splitext(os.path.abspath(base))[0])
    out = []
    if os.path.isdir(directory):
        for fname in os.listdir(directory):
            m = _VERSION_RE.match(fname)
            if m and m.group(1) == stem:
                out.append(int(m.group(2)))
    return sorted(out)


def read_checked(path, check, warn=None):
    """check(document) of the JSON file at path, or None after setting the file aside when it is unreadable
    or check raises (ValueError, KeyError, TypeError, ...)."""
    try:
        return check(read_json(path))
    except UNREADABLE + INVALID as exc:
        if os.path.lexists(path):
            set_aside(path, f'{type(exc).__name__}: {exc}', warn)
        elif warn is not None:
            warn(f'{path} unreadable: {exc}')
        return None


def read_latest(base, check=lambda doc: doc, warn=None, legacy=True):
    """(check(document), version) of the newest good version of the item at base, falling back to older
    versions and (legacy=True) to base itself (version 0); (None, None) when there is none. Versions that
    cannot be read are set aside."""
    candidates = [(v, version_path(base, v)) for v in reversed(versions(base))]
    if legacy and os.path.isfile(base):
        candidates.append((0, base))
    for version, path in candidates:
        value = read_checked(path, check, warn)
        if value is not None:
            return value, version
    return None, None


def write_version(base, doc, keep=None):
    """Store doc as a new version of the item at base and return its number. The complete file is written
    aside and claimed under the next free version number with a hard link, so concurrent writers never
    overwrite each other's version. keep: delete all but the newest `keep` versions (and the pre-versioning
    base file) afterwards."""
    tmp = _write_temporary(version_path(base, 0), _encode(doc))
    try:
        version = (versions(base) or [0])[-1] + 1
        while True:
            try:
                os.link(tmp, version_path(base, version))
                break
            except FileExistsError:
                version += 1
    finally:
        os.unlink(tmp)
    _fsync_directory(base)
    if keep is not None:
        for old in versions(base)[:-keep]:
            _unlink_if_present(version_path(base, old))
        _unlink_if_present(base)
    return version


def discard(base):
    """Delete every version of the item at base and the pre-versioning base file (a fresh start)."""
    for version in versions(base):
        _unlink_if_present(version_path(base, version))
    _unlink_if_present(base)


def _unlink_if_present(path):
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def list_items(directory, warn=None):
    """Names of the versioned items (<name>.v<k>.json or a pre-versioning <name>.json, name matching
    ITEM_RE) in directory. Any other *.json there (a stray copy such as 'bottle (copy).json') is set aside;
    dot files (temporary files of an interrupted write) and files set aside are ignored."""
    names = set()
    if not os.path.isdir(directory):
        return []
    for fname in sorted(os.listdir(directory)):
        if fname.startswith('.') or not fname.endswith('.json'):
            continue
        m = _VERSION_RE.match(fname)
        stem = m.group(1) if m else fname[:-5]
        if ITEM_RE.match(stem) and os.path.isfile(os.path.join(directory, fname)):
            names.add(stem)
        else:
            set_aside(os.path.join(directory, fname), f'not a stored item (names match {ITEM_RE.pattern})',
                      warn, kind='stray')
    return sorted(names)


def read_input_file(path, max_bytes, what='file'):
    """Bytes of a file given as input (a recording, a scene, a model): ValueError unless it is a regular file
    of at most max_bytes. Opened without blocking and checked on the open descriptor, so a FIFO, a device or
    a directory under the expected name is refused instead of blocking or being read without end."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise ValueError(f'cannot open {what} {path}: {exc.strerror}') from exc
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f'{what} {path} is not a regular file')
        if info.st_size > max_bytes:
            raise ValueError(f'{what} {path} has {info.st_size} bytes, at most {max_bytes}')
        with os.fdopen(fd, 'rb', closefd=False) as fh:
            data = fh.read(max_bytes + 1)
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise ValueError(f'{what} {path} grew beyond {max_bytes} bytes')
    return data
