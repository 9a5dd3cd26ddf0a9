"""Where the package's shared files (config, models, data) and the Baxter URDF live.

Works from the source tree (console scripts here) and from a colcon install (share/ via the ament index).
"""
import glob
import hashlib
import os
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np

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


def baxter_simulation_urdf_path(keep=('left_gripper', 'right_gripper'), welded=None, visuals=True):
    """The Baxter URDF for pybullet without its placeholder frames: fixed leaf links without collision
    geometry (camera, range finder, accelerometer, display, interface-button frames; 0.1 g each) except the
    frames in `keep` (the gripper endpoints the simulator reads). Every link is one more body of the
    multibody in every physics step; without these 15 a step takes about 12 % less time. welded: {joint name:
    position (rad or m)} of joints made fixed at that position (weld_joints). visuals False: without the
    visual geometry, which nothing but the GUI uses (pybullet's Collada import of the visual meshes took 0.67
    of the 0.70 s that loading the robot took). Mesh references become absolute paths. The file is named by
    its content's hash and written (atomically) to the temporary directory if it is not there yet."""
    root = ET.parse(baxter_urdf_path()).getroot()
    weld_joints(root, welded or {})
    if not visuals:
        for link in root.findall('link'):
            for visual in link.findall('visual'):
                link.remove(visual)
    links = {link.get('name'): link for link in root.findall('link')}
    pruned = True
    while pruned:  # a frame whose only children were pruned becomes a leaf
        pruned = False
        parents = {j.find('parent').get('link') for j in root.findall('joint')}
        for joint in root.findall('joint'):
            child = joint.find('child').get('link')
            if joint.get('type') == 'fixed' and child not in parents and child not in keep \
                    and links[child].find('collision') is None:
                root.remove(joint)
                root.remove(links.pop(child))
                pruned = True
    return _write_urdf(root, 'baxter_sim')


def weld_joints(root, positions):
    """Make the named revolute/prismatic joints of a URDF tree fixed at the given positions (rad about the
    axis, m along it), the position baked into the joint's origin: the child links stay where they are at
    that position, and the joint is no degree of freedom of the multibody any more."""
    from scipy.spatial.transform import Rotation
    joints = {j.get('name'): j for j in root.findall('joint')}
    for name, value in positions.items():
        joint = joints[name]
        if joint.get('type') not in ('revolute', 'continuous', 'prismatic'):
            raise ValueError(f'joint {name!r} is {joint.get("type")}, not revolute or prismatic')
        origin = joint.find('origin')
        if origin is None:
            origin = ET.SubElement(joint, 'origin')
        xyz = np.array(origin.get('xyz', '0 0 0').split(), float)
        rotation = Rotation.from_euler('xyz', np.array(origin.get('rpy', '0 0 0').split(), float))
        axis = np.array(joint.find('axis').get('xyz').split(), float) if joint.find('axis') is not None \
            else np.array([1.0, 0.0, 0.0])
        axis = axis / np.linalg.norm(axis)
        if joint.get('type') == 'prismatic':
            xyz = xyz + rotation.apply(axis * float(value))
        else:
            rotation = rotation * Rotation.from_rotvec(axis * float(value))
        origin.set('xyz', ' '.join(repr(float(v)) for v in xyz))
        origin.set('rpy', ' '.join(repr(float(v)) for v in rotation.as_euler('xyz')))
        joint.set('type', 'fixed')


def arm_link_names(names, limb):
    """The links of one limb's arm and gripper among `names` (its shoulder mount and torso frame excluded)."""
    prefix = 'l_gripper' if limb == 'left' else 'r_gripper'
    return {n for n in names if (n.startswith(f'{limb}_') or n.startswith(prefix))
            and n not in (f'{limb}_arm_mount', f'{limb}_torso_itb')}


def baxter_arm_collision_urdf_path(limb='left'):
    """The simulation URDF reduced to one limb for collision checks of that arm against the scene: its arm
    and gripper links and their ancestors (base, torso, mount), the ancestors without collision geometry.
    pybullet's closest-point query visits every link of the robot, so the 23 links a check of this arm
    against the scene does not need cost it 35-50 % of its time (kinematics, joint names and the arm's
    collision geometry are those of the full model; no visual geometry)."""
    root = ET.parse(baxter_simulation_urdf_path(visuals=False)).getroot()
    links = {link.get('name'): link for link in root.findall('link')}
    parent = {j.find('child').get('link'): j.find('parent').get('link') for j in root.findall('joint')}
    arm = arm_link_names(links, limb)
    keep = set()
    for name in arm:
        while name is not None and name not in keep:
            keep.add(name)
            name = parent.get(name)
    for joint in root.findall('joint'):
        if joint.find('child').get('link') not in keep:
            root.remove(joint)
    for name, link in links.items():
        if name not in keep:
            root.remove(link)
        elif name not in arm:
            for collision in link.findall('collision'):
                link.remove(collision)
    return _write_urdf(root, f'baxter_{limb}_arm_collision')


def _write_urdf(root, stem):
    """Write a URDF tree with absolute mesh paths to the temporary directory, named by its content's hash
    (atomically, once)."""
    body = ET.tostring(root, encoding='unicode').replace(
        'package://example-robot-data/robots/baxter_description/', baxter_description_dir() + '/')
    digest = hashlib.sha1(body.encode()).hexdigest()[:12]
    out = os.path.join(tempfile.gettempdir(), f'{PACKAGE}-{os.getuid()}', f'{stem}_{digest}.urdf')
    if not os.path.isfile(out):
        os.makedirs(os.path.dirname(out), exist_ok=True)
        tmp = f'{out}.{os.getpid()}.tmp'
        with open(tmp, 'w') as fh:
            fh.write(body)
        os.replace(tmp, out)
    return out


def data_home(*parts):
    """Where learned things live unless a node parameter says otherwise: $MANIP_LEARNING_HOME, else
    $ROS_HOME/manip_learning_ros, else ~/.ros/manip_learning_ros."""
    base = os.environ.get('MANIP_LEARNING_HOME') or os.path.join(
        os.environ.get('ROS_HOME', os.path.join(os.path.expanduser('~'), '.ros')), 'manip_learning_ros')
    return os.path.join(base, *parts)
