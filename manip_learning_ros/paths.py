"""Where the package's shared files (config, models, data) and the Baxter URDF live.

Works from the source tree (console scripts here) and from a colcon install (share/ via the ament index).
"""
import glob
import os
import sys

PACKAGE = 'manip_learning_ros'
_SOURCE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def share_dir():
    """Directory holding config/, models/, data/ and launch/ of this package."""
    if os.path.isdir(os.path.join(_SOURCE_ROOT, 'config')):
        return _SOURCE_ROOT
    try:
        from ament_index_python.packages import get_package_share_directory
        return get_package_share_directory(PACKAGE)
    except Exception as exc:  # noqa: BLE001 - any lookup failure means the same thing here
        raise FileNotFoundError(f'cannot find the share directory of {PACKAGE}: {exc}') from exc


def share_path(*parts):
    """Path of a file under the package's share directory."""
    return os.path.join(share_dir(), *parts)


def baxter_description_dir():
    """robots/baxter_description of the example-robot-data wheel (URDF and meshes)."""
    candidates = []
    for base in [sys.prefix] + list(sys.path):
        candidates += glob.glob(os.path.join(
            base, '**', 'cmeel.prefix', 'share', 'example-robot-data', 'robots', 'baxter_description'),
            recursive=False)
        candidates += glob.glob(os.path.join(
            base, 'lib', 'python3*', 'site-packages', 'cmeel.prefix', 'share', 'example-robot-data',
            'robots', 'baxter_description'))
    for cand in candidates:
        if os.path.isfile(os.path.join(cand, 'urdf', 'baxter.urdf')):
            return cand
    raise FileNotFoundError('baxter_description not found: install the example-robot-data wheel '
                            '(requirements.txt)')


def baxter_urdf_path():
    """The Baxter URDF shipped by example-robot-data, loadable by pinocchio and pybullet."""
    return os.path.join(baxter_description_dir(), 'urdf', 'baxter.urdf')


def data_home(*parts):
    """Where learned things live unless a node parameter says otherwise: $MANIP_LEARNING_HOME, else
    $ROS_HOME/manip_learning_ros, else ~/.ros/manip_learning_ros."""
    base = os.environ.get('MANIP_LEARNING_HOME') or os.path.join(
        os.environ.get('ROS_HOME', os.path.join(os.path.expanduser('~'), '.ros')), 'manip_learning_ros')
    return os.path.join(base, *parts)
