"""Test set-up: DDS stays on this machine and on this run's own domain; what the tests and the node
processes they start write to the temporary directory or to $MANIP_LEARNING_HOME goes under pytest's
temporary directory."""
import os
import tempfile

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))


@pytest.fixture(scope='session', autouse=True)
def temporary_files_under_pytest(tmp_path_factory):
    """Parameter files and node logs (ros_harness), the simulator's URDF copies (paths), learned files of
    nodes started without a path parameter: all under this session's pytest base temporary directory
    (TMPDIR and MANIP_LEARNING_HOME reach the node processes)."""
    base = tmp_path_factory.mktemp('tmp')
    saved = {k: os.environ.get(k) for k in ('TMPDIR', 'MANIP_LEARNING_HOME')}
    os.environ['TMPDIR'], tempfile.tempdir = str(base), str(base)
    os.environ['MANIP_LEARNING_HOME'] = str(base / 'home')
    yield base
    tempfile.tempdir = None
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
