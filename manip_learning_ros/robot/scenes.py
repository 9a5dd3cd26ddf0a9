"""Scenes of the Baxter simulator: YAML specs in config/scenes/, bodies built in pybullet, task context.

A scene file (config/scenes/<name>.yaml) holds:

    name: table_bowl
    floor_z: -0.93                 # floor plane height in the Baxter `base` frame (m)
    table:                         # optional; built from box primitives (top and four legs)
      surface_z: -0.1              # height of the top surface
      x_min: 0.35                  # near / far border along x
      x_max: 1.05
      y_left: 0.75                 # left (+y) and right (-y) borders
      y_right: -0.45
      thickness: 0.04
    objects:
      - name: bowl
        model: bowl.urdf           # file in models/
        role: obstacle             # obstacle | graspable | articulated
        position: [0.65, 0.25]     # x, y (z omitted or null: resting on the table top)
        yaw: 0.0
        fixed: false               # true: static (immovable) body
        attach: fixed              # grasp attachment once a grip is detected: fixed | point | none
        grasp_link: handle         # articulated objects: link that may be grasped (default: base)
        joint_friction: 0.3        # articulated objects: Coulomb-like friction torque on every joint (N m)
    noise:                         # default Gaussian noise of the task context (perception module)
      position_std: 0.0
      yaw_std: 0.0

All our models have their origin at the centre of their bottom face, so "resting on the table" means
z = table.surface_z. Poses are in the Baxter `base` frame (= pybullet world frame of the simulator).
The task context (chapter 3/4 "perception module") lists each object's pose (position, yaw, quaternion)
with optional seeded Gaussian noise on position and yaw; articulated objects also report their joint
angles (e.g. `door_hinge`) and the pose of their grasp link (the microwave handle), moved rigidly with
the object's noisy pose (the noise is one rigid displacement per object, as from a pose estimator).
"""
import copy
import glob
import math
import os
import xml.etree.ElementTree as ElementTree

import numpy as np
import pybullet as pb
import yaml
from scipy.spatial import ConvexHull, QhullError

from manip_learning_ros.paths import share_path
from manip_learning_ros.storage import read_input_file

ROLES = ('obstacle', 'graspable', 'articulated')
ATTACH_MODES = ('fixed', 'point', 'none')
MAX_SCENE_BYTES = 2 ** 20      # a scene file
MAX_MODEL_BYTES = 16 * 2 ** 20  # an object's URDF
TABLE_DEFAULTS = {'surface_z': -0.1, 'x_min': 0.35, 'x_max': 1.05, 'y_left': 0.75, 'y_right': -0.45,
                  'thickness': 0.04}


def scenes_dir():
    """Directory of the shipped scene files."""
    return share_path('config', 'scenes')


def models_dir():
    """Directory of the shipped object models."""
    return share_path('models')


def scene_names():
    """Names of the shipped scenes (file names without .yaml)."""
    return sorted(os.path.splitext(os.path.basename(f))[0] for f in glob.glob(os.path.join(scenes_dir(), '*.yaml')))


def _finite_vector(value, length, what):
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{what} must be {length} numbers, got {value!r}') from exc
    if arr.shape != (length,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} must be {length} finite numbers, got {value!r}')
    return arr


def _finite_number(value, what):
    try:
        val = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{what} must be a number, got {value!r}') from exc
    if not math.isfinite(val):
        raise ValueError(f'{what} must be finite, got {value!r}')
    return val


def _deep_update(base, overrides):
    for key, val in overrides.items():
        if isinstance(val, dict) and isinstance(base.get(key), dict):
            _deep_update(base[key], val)
        else:
            base[key] = copy.deepcopy(val)


def load_scene_spec(scene, overrides=None):
    """Read and validate a scene: a shipped name ('table_bowl'), a YAML path or an already-parsed dict.

    overrides: dict merged into the spec; `objects` may be given as {name: {field: value}} to change
    single objects (e.g. {'objects': {'microwave': {'position': [0.8, 0.2, 0.0], 'yaw': 0.3}}}).
    Returns a normalized dict (table filled with defaults, object positions 3-vectors, etc.).
    """
    if isinstance(scene, dict):
        spec = copy.deepcopy(scene)
    else:
        path = scene if (os.sep in str(scene) or str(scene).endswith('.yaml')) else os.path.join(
            scenes_dir(), f'{scene}.yaml')
        if not os.path.isfile(path):
            raise ValueError(f'unknown scene {scene!r}: no file {path} (shipped: {scene_names()})')
        try:
            spec = yaml.safe_load(read_input_file(path, MAX_SCENE_BYTES, 'scene file')) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f'scene file {path} is not valid YAML: {exc}') from exc
        if not isinstance(spec, dict):
            raise ValueError(f'scene file {path} must hold a mapping, not {type(spec).__name__}')
        spec.setdefault('name', os.path.splitext(os.path.basename(path))[0])
    if not isinstance(spec, dict):
        raise ValueError('a scene spec must be a mapping')
    if overrides:
        overrides = copy.deepcopy(overrides)
        obj_over = overrides.pop('objects', None)
        _deep_update(spec, overrides)
        if obj_over:
            by_name = {o.get('name'): o for o in spec.get('objects') or []}
            for name, fields in obj_over.items():
                if name not in by_name:
                    raise ValueError(f'override for unknown object {name!r} (scene has {sorted(by_name)})')
                by_name[name].update(copy.deepcopy(fields))
    try:
        return _normalize(spec)
    except (TypeError, AttributeError, KeyError) as exc:  # a field of the wrong kind, e.g. objects: 5
        raise ValueError(f'malformed scene: {type(exc).__name__}: {exc}') from exc


def _check_urdf(path, what):
    """ValueError unless path is a regular file of at most MAX_MODEL_BYTES holding a URDF (<robot> root)."""
    if not os.path.exists(path):
        raise ValueError(f'{what}: model file {path} not found')
    try:
        root = ElementTree.fromstring(read_input_file(path, MAX_MODEL_BYTES, f'{what} model'))
    except ElementTree.ParseError as exc:
        raise ValueError(f'{what}: model {path} is not XML: {exc}') from exc
    if root.tag != 'robot':
        raise ValueError(f'{what}: model {path} is not a URDF (root element <{root.tag}>, expected <robot>)')


def _normalize(spec):
    out = {'name': str(spec.get('name', 'unnamed')),
           'floor_z': _finite_number(spec.get('floor_z', -0.93), 'floor_z'),
           'table': None, 'objects': [],
           'noise': {'position_std': 0.0, 'yaw_std': 0.0}}
    if spec.get('table') is not None:
        table = dict(TABLE_DEFAULTS)
        unknown = set(spec['table']) - set(TABLE_DEFAULTS)
        if unknown:
            raise ValueError(f'unknown table fields {sorted(unknown)} (known: {sorted(TABLE_DEFAULTS)})')
        table.update(spec['table'])
        table = {k: _finite_number(v, f'table.{k}') for k, v in table.items()}
        if table['x_max'] <= table['x_min'] or table['y_left'] <= table['y_right'] or table['thickness'] <= 0:
            raise ValueError(f'table borders must satisfy x_min < x_max, y_right < y_left, thickness > 0: {table}')
        if table['surface_z'] - table['thickness'] <= out['floor_z']:
            raise ValueError('table top must be above the floor')
        out['table'] = table
    noise = spec.get('noise') or {}
    for key in ('position_std', 'yaw_std'):
        val = _finite_number(noise.get(key, 0.0), f'noise.{key}')
        if val < 0:
            raise ValueError(f'noise.{key} must be >= 0')
        out['noise'][key] = val
    names = set()
    for i, obj in enumerate(spec.get('objects') or []):
        if not isinstance(obj, dict) or 'name' not in obj or 'model' not in obj:
            raise ValueError(f'object #{i} needs at least name and model')
        name = str(obj['name'])
        if name in names:
            raise ValueError(f'duplicate object name {name!r}')
        names.add(name)
        role = obj.get('role', 'obstacle')
        if role not in ROLES:
            raise ValueError(f'object {name!r}: role must be one of {ROLES}, got {role!r}')
        model = os.path.join(models_dir(), obj['model']) if not os.path.isabs(obj['model']) else obj['model']
        _check_urdf(model, f'object {name!r}')
        pos = list(obj.get('position', [0.0, 0.0]))
        if len(pos) == 2 or (len(pos) == 3 and pos[2] is None):
            if out['table'] is None:
                raise ValueError(f'object {name!r}: position needs z when the scene has no table')
            pos = [pos[0], pos[1], out['table']['surface_z']]
        attach = obj.get('attach', 'fixed' if role == 'graspable' else ('point' if role == 'articulated' else 'none'))
        if attach not in ATTACH_MODES:
            raise ValueError(f'object {name!r}: attach must be one of {ATTACH_MODES}, got {attach!r}')
        out['objects'].append({
            'name': name, 'model': model, 'role': role,
            'position': _finite_vector(pos, 3, f'object {name!r} position'),
            'yaw': _finite_number(obj.get('yaw', 0.0), f'object {name!r} yaw'),
            'fixed': bool(obj.get('fixed', role == 'articulated')),
            'attach': attach,
            'grasp_link': obj.get('grasp_link'),
            'joint_friction': _finite_number(obj.get('joint_friction', 0.3), f'object {name!r} joint_friction'),
            'lateral_friction': _finite_number(obj.get('lateral_friction', 1.0), f'object {name!r} lateral_friction'),
        })
    return out


RIM_POINTS = 32   # points per circle of a cylinder's rims, on the circumscribed polygon (encloses the circle)


def _quat_matrix(quat):
    """3x3 rotation matrix of a quaternion [x, y, z, w]."""
    return np.array(pb.getMatrixFromQuaternion(list(quat))).reshape(3, 3)


def _rpy_matrix(rpy):
    return _quat_matrix(pb.getQuaternionFromEuler(list(rpy)))


def _levels(half, spacing):
    """Coordinates -half..half: both ends (spacing None) or every `spacing` at most (both ends included)."""
    n = 2 if spacing is None else max(2, int(math.ceil(2 * half / spacing)) + 1)
    return np.linspace(-half, half, n)


def collision_balls(urdf_path, spacing=None):
    """{link name: (n, 4) [x, y, z, r] in the link frame} whose union of balls encloses the link's URDF
    collision primitives: box corners (r = 0), cylinder rims on their circumscribed RIM_POINTS-gons (r = 0),
    spheres (their centre and radius); None if a link has another geometry (a mesh).  With `spacing` (m)
    the boxes' faces are sampled on a grid and the cylinders' rims repeated along their axis and, on the
    end caps, on concentric circles, every `spacing` at most (for sphere_cover, which splits them)."""
    root = ElementTree.fromstring(read_input_file(urdf_path, MAX_MODEL_BYTES, 'object model'))
    out = {}
    for link in root.iter('link'):
        balls = []
        for col in link.iter('collision'):
            origin = col.find('origin')
            xyz = np.array([float(v) for v in (origin.get('xyz', '0 0 0') if origin is not None else '0 0 0').split()])
            R = _rpy_matrix([float(v) for v in (origin.get('rpy', '0 0 0') if origin is not None else '0 0 0').split()])
            geom = col.find('geometry')
            box, cyl, sph = geom.find('box'), geom.find('cylinder'), geom.find('sphere')
            if box is not None:
                half = 0.5 * np.array([float(v) for v in box.get('size').split()])
                grid = np.stack(np.meshgrid(*(_levels(hw, spacing) for hw in half), indexing='ij'), -1).reshape(-1, 3)
                local = grid[np.any(np.isclose(np.abs(grid), half), axis=1)]   # on a face
                balls += list(np.c_[xyz + local @ R.T, np.zeros(len(local))])
            elif cyl is not None:
                r = float(cyl.get('radius')) / math.cos(math.pi / RIM_POINTS)
                h = 0.5 * float(cyl.get('length'))
                ang = 2 * math.pi * np.arange(RIM_POINTS) / RIM_POINTS
                radii = [r] if spacing is None else np.linspace(r, 0.0, max(2, int(math.ceil(r / spacing)) + 1))
                local = [[rr * math.cos(a), rr * math.sin(a), z] for a in ang for z in _levels(h, spacing)
                         for rr in (radii if abs(z) == h else radii[:1])]   # the end caps' discs, the mantle
                balls += [np.r_[xyz + R @ np.array(c), 0.0] for c in local]
            elif sph is not None:
                balls.append(np.r_[xyz, float(sph.get('radius'))])
            else:
                return None
        out[link.get('name')] = np.array(balls).reshape(-1, 4)
    return out


def enclosing_sphere(balls, iterations=2000):
    """(centre (3,), radius) of a sphere that encloses every ball (n, 4) [x, y, z, r]: the centre by
    Badoiu and Clarkson's iteration (step 1/(i+1) toward the farthest point of the farthest ball, from the
    balls' mean; within about 1/sqrt(iterations) of the smallest radius), the radius max_i(||c - x_i|| + r_i)
    at that centre, so the sphere encloses them however close to the smallest it is."""
    balls = np.asarray(balls, dtype=float)
    centre = balls[:, :3].mean(axis=0)
    best = (np.inf, centre)
    for i in range(1, iterations + 1):
        offsets = balls[:, :3] - centre
        dist = np.linalg.norm(offsets, axis=1)
        far = int(np.argmax(dist + balls[:, 3]))
        best = min(best, (float(dist[far] + balls[far, 3]), centre.copy()), key=lambda b: b[0])
        tip = balls[far, :3] + balls[far, 3] * offsets[far] / max(dist[far], 1e-12)
        centre = centre + (tip - centre) / (i + 1)
    return best[1], best[0]


COVER_SPACING = 0.004   # m: sampling of the collision shapes that sphere_cover splits
_FITTED = {}            # (model path, n) -> [(centre in the body frame, radius)] or None: _fitted_spheres


def sphere_cover(balls, n, spacing=COVER_SPACING):
    """[(centre (3,), radius)] of n spheres that together enclose the balls (m, 4) [x, y, z, r] (a shape
    sampled by collision_balls(..., spacing)): the part with the largest enclosing sphere is halved across
    its longest extent until there are n parts (so a bottle becomes a stack, a box a row or grid), each part
    enclosed by enclosing_sphere, every radius then grown by the largest distance of a ball outside all
    spheres (0 up to rounding) plus spacing / sqrt(2), the farthest a point of a sampled face can lie from
    its nearest sample."""
    balls = np.asarray(balls, dtype=float).reshape(-1, 4)
    def enclose(part):   # a sphere encloses points iff it encloses their convex hull: fit the hull's vertices
        points, round_balls = part[part[:, 3] == 0], part[part[:, 3] > 0]
        if len(points) > 8:
            try:
                points = points[ConvexHull(points[:, :3]).vertices]
            except QhullError:   # flat or degenerate: all of them
                pass
        return enclosing_sphere(np.concatenate([points, round_balls]))

    parts = [balls]
    spheres = [enclose(balls)]
    while len(parts) < n:
        i = int(np.argmax([r for _, r in spheres]))
        part = parts[i]
        extent = part[:, :3].max(axis=0) - part[:, :3].min(axis=0)
        axis = int(np.argmax(extent))
        cut = part[:, axis].min() + 0.5 * extent[axis]
        halves = [part[part[:, axis] <= cut], part[part[:, axis] > cut]]
        if extent[axis] < 1e-9 or not all(len(h) for h in halves):
            break   # nothing left to split (a single ball)
        parts[i:i + 1] = halves
        spheres[i:i + 1] = [enclose(h) for h in halves]
    centres = np.array([c for c, _ in spheres])
    radii = np.array([r for _, r in spheres])
    gap = np.linalg.norm(balls[:, None, :3] - centres[None], axis=2) + balls[:, 3:4] - radii[None]
    pad = max(float(np.max(np.min(gap, axis=1))), 0.0) + spacing / math.sqrt(2.0)
    return [(c, float(r + pad)) for c, r in zip(centres, radii)]


class SceneObject:
    """A body of the scene: name, role, pybullet id, link names, joints and grasp attachment mode."""

    def __init__(self, spec, body_id, client):
        self.spec = spec
        self.name = spec['name']
        self.role = spec['role']
        self.attach = spec['attach']
        self.body_id = body_id
        self._client = client
        self.link_names = {-1: pb.getBodyInfo(body_id, physicsClientId=client)[0].decode()}
        self.joints = {}
        for j in range(pb.getNumJoints(body_id, physicsClientId=client)):
            info = pb.getJointInfo(body_id, j, physicsClientId=client)
            self.link_names[j] = info[12].decode()
            if info[2] in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                self.joints[info[1].decode()] = j
        link_ids = {v: k for k, v in self.link_names.items()}
        grasp = spec['grasp_link']
        if grasp is not None and grasp not in link_ids:
            raise ValueError(f'object {self.name!r}: grasp_link {grasp!r} not in {sorted(link_ids)}')
        self.grasp_link = link_ids[grasp] if grasp is not None else None

    def link_index(self, link_name):
        """pybullet link index (-1 = base) of a link name of this body."""
        for idx, name in self.link_names.items():
            if name == link_name:
                return idx
        raise ValueError(f'object {self.name!r} has no link {link_name!r}')

    def can_attach(self, link):
        """True if a grip on `link` of this object may be turned into an attachment constraint."""
        if self.attach == 'none':
            return False
        return self.grasp_link is None or link == self.grasp_link


class Scene:
    """The bodies of one scene spec in a pybullet client; reset restores the initial poses and joints."""

    def __init__(self, spec, client):
        self.spec = spec
        self.name = spec['name']
        self._client = client
        self.objects = {}
        self.static_ids = []
        self._rng = None
        try:
            self._build()
        except (pb.error, ValueError) as exc:  # e.g. a URDF pybullet cannot load: remove what was built
            self.remove()
            raise ValueError(f'scene {self.name!r} cannot be built: {exc}') from exc

    def _build(self):
        c = self._client
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.floor_id = pb.createMultiBody(0.0, plane, basePosition=[0, 0, self.spec['floor_z']], physicsClientId=c)
        self.static_ids.append(self.floor_id)
        self.table_ids = []
        table = self.spec['table']
        if table is not None:
            cx, cy = (table['x_min'] + table['x_max']) / 2, (table['y_left'] + table['y_right']) / 2
            hx, hy, ht = (table['x_max'] - table['x_min']) / 2, (table['y_left'] - table['y_right']) / 2, \
                table['thickness'] / 2
            leg_h = (table['surface_z'] - 2 * ht - self.spec['floor_z']) / 2
            top_z = table['surface_z'] - ht
            legs = [[sx * (hx - 0.04), sy * (hy - 0.04), self.spec['floor_z'] + leg_h - top_z]
                    for sx in (-1, 1) for sy in (-1, 1)]
            # one body: the top as its base, the legs as fixed links (one collision query instead of five)
            leg_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.025, 0.025, leg_h], physicsClientId=c)
            leg_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.025, 0.025, leg_h],
                                           rgbaColor=[0.5, 0.35, 0.2, 1], physicsClientId=c)
            top = pb.createMultiBody(
                0.0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, ht], physicsClientId=c),
                pb.createVisualShape(pb.GEOM_BOX, halfExtents=[hx, hy, ht], rgbaColor=[0.6, 0.45, 0.3, 1],
                                     physicsClientId=c),
                basePosition=[cx, cy, top_z], linkMasses=[0.0] * 4, linkCollisionShapeIndices=[leg_col] * 4,
                linkVisualShapeIndices=[leg_vis] * 4, linkPositions=legs, linkOrientations=[[0, 0, 0, 1]] * 4,
                linkInertialFramePositions=[[0, 0, 0]] * 4, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
                linkParentIndices=[0] * 4, linkJointTypes=[pb.JOINT_FIXED] * 4, linkJointAxis=[[0, 0, 1]] * 4,
                physicsClientId=c)
            pb.changeDynamics(top, -1, lateralFriction=1.0, physicsClientId=c)
            self.table_ids.append(top)
            self.static_ids += self.table_ids
        for ospec in self.spec['objects']:
            body = pb.loadURDF(ospec['model'], basePosition=ospec['position'].tolist(),
                               baseOrientation=pb.getQuaternionFromEuler([0, 0, ospec['yaw']]),
                               useFixedBase=ospec['fixed'], physicsClientId=c)
            obj = SceneObject(ospec, body, c)
            for link in obj.link_names:
                pb.changeDynamics(body, link, lateralFriction=ospec['lateral_friction'], physicsClientId=c)
            self.objects[obj.name] = obj
        self.reset()

    @property
    def table(self):
        """Table parameters (surface_z, x_min, x_max, y_left, y_right, thickness) or None."""
        return self.spec['table']

    def _set_base_pose(self, body, pos, quat):
        """Place the URDF base frame (pybullet's reset works on the centre-of-mass frame)."""
        info = pb.getDynamicsInfo(body, -1, physicsClientId=self._client)
        com = pb.multiplyTransforms(pos, quat, info[3], info[4])
        pb.resetBasePositionAndOrientation(body, com[0], com[1], physicsClientId=self._client)

    def _base_pose(self, body):
        info = pb.getDynamicsInfo(body, -1, physicsClientId=self._client)
        com = pb.getBasePositionAndOrientation(body, physicsClientId=self._client)
        inv = pb.invertTransform(info[3], info[4])
        return pb.multiplyTransforms(com[0], com[1], inv[0], inv[1])

    def reset(self):
        """Put every object back at its initial pose, joints at 0 and at rest; friction motors on joints."""
        c = self._client
        for obj in self.objects.values():
            self._set_base_pose(obj.body_id, obj.spec['position'].tolist(),
                                pb.getQuaternionFromEuler([0, 0, obj.spec['yaw']]))
            pb.resetBaseVelocity(obj.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=c)
            for j in obj.joints.values():
                pb.resetJointState(obj.body_id, j, 0.0, 0.0, physicsClientId=c)
                pb.setJointMotorControl2(obj.body_id, j, pb.VELOCITY_CONTROL, targetVelocity=0.0,
                                         force=obj.spec['joint_friction'], physicsClientId=c)

    def remove(self):
        """Remove all bodies of this scene from the client."""
        for obj in self.objects.values():
            pb.removeBody(obj.body_id, physicsClientId=self._client)
        for body in self.static_ids:
            pb.removeBody(body, physicsClientId=self._client)
        self.objects = {}
        self.static_ids = []

    def object_by_body(self, body_id):
        """SceneObject with this pybullet body id, or None (floor, table and robot are no SceneObject)."""
        for obj in self.objects.values():
            if obj.body_id == body_id:
                return obj
        return None

    def body_name(self, body_id):
        """Name of a body of the scene: object name, 'table' or 'floor'; None if not in the scene."""
        obj = self.object_by_body(body_id)
        if obj is not None:
            return obj.name
        if body_id in self.table_ids:
            return 'table'
        if body_id == self.floor_id:
            return 'floor'
        return None

    def _obj(self, name):
        if name not in self.objects:
            raise ValueError(f'scene {self.name!r} has no object {name!r} (objects: {sorted(self.objects)})')
        return self.objects[name]

    def object_pose(self, name):
        """True pose of an object's URDF base frame: (position (3,), quaternion xyzw (4,))."""
        pos, quat = self._base_pose(self._obj(name).body_id)
        return np.array(pos), np.array(quat)

    def set_object_pose(self, name, position, quaternion):
        """Move an object's base frame to a new pose (e.g. the microwave mid-task), at rest."""
        obj = self._obj(name)
        position = _finite_vector(position, 3, f'{name} position')
        quaternion = _finite_vector(quaternion, 4, f'{name} quaternion')
        norm = np.linalg.norm(quaternion)
        if not norm > 1e-6:
            raise ValueError(f'{name} quaternion must not be zero')
        self._set_base_pose(obj.body_id, position.tolist(), (quaternion / norm).tolist())
        pb.resetBaseVelocity(obj.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=self._client)

    def obstacle_spheres(self, margin=0.0):
        """{name: (centre (3,), radius)} of the obstacles as the spheres {O_k, d_k} of thesis section 3.4.2.1,
        grown by `margin` (a safety distance): the smallest sphere found that encloses the body's URDF
        collision primitives (enclosing_sphere of collision_balls), computed once in the body's frame and
        moved with it; for a body with joints or mesh geometry the sphere around its axis-aligned bounding
        box.  For the bowl (16 x 16 x 6 cm) this is 8.5 cm instead of the bounding box's 11.8 cm."""
        spheres = {}
        for name, obj, pos, R in self._obstacle_poses():
            fitted = self._fitted_spheres(obj, pos, R, None)
            if fitted is not None:
                (centre, radius), = fitted
                spheres[name] = (pos + R @ centre, float(radius + margin))
                continue
            lo, hi = (np.array(v) for v in pb.getAABB(obj.body_id, -1, physicsClientId=self._client))
            for link in obj.link_names:
                if link >= 0:
                    llo, lhi = pb.getAABB(obj.body_id, link, physicsClientId=self._client)
                    lo, hi = np.minimum(lo, llo), np.maximum(hi, lhi)
            spheres[name] = (0.5 * (lo + hi), float(0.5 * np.linalg.norm(hi - lo) + margin))
        return spheres

    def obstacle_sphere_sets(self, n, margin=0.0):
        """{name: [(centre (3,), radius), ...]} of the obstacles each as n spheres fitted to its shape
        (sphere_cover of its collision primitives: a stack for a bottle, a row or grid for a box), grown by
        `margin`; computed in the body's frame and moved with it.  ValueError for a body with joints or
        mesh geometry."""
        out = {}
        for name, obj, pos, R in self._obstacle_poses():
            fitted = self._fitted_spheres(obj, pos, R, int(n))
            if fitted is None:
                raise ValueError(f'object {name!r}: no sphere cover for joints or mesh geometry')
            out[name] = [(pos + R @ c, float(r + margin)) for c, r in fitted]
        return out

    def _obstacle_poses(self):
        """(name, SceneObject, position (3,), rotation (3, 3)) of each obstacle."""
        for name, obj in self.objects.items():
            if obj.role == 'obstacle':
                pos, quat = self.object_pose(name)
                yield name, obj, pos, _quat_matrix(quat)

    def _local_balls(self, obj, pos, R, spacing=None):
        """Balls (m, 4) of the body's collision primitives in its base frame (collision_balls), or None
        (joints, or geometry other than boxes, cylinders and spheres)."""
        balls = collision_balls(obj.spec['model'], spacing)
        if obj.joints or balls is None:
            return None
        local = []
        for idx, link_name in obj.link_names.items():
            b = balls.get(link_name, np.zeros((0, 4)))
            if idx == -1:
                local.append(b)
                continue
            state = pb.getLinkState(obj.body_id, idx, computeForwardKinematics=True, physicsClientId=self._client)
            R_l = _quat_matrix(state[5])
            world = np.asarray(state[4]) + b[:, :3] @ R_l.T
            local.append(np.c_[(world - pos) @ R, b[:, 3]])
        return np.concatenate(local)

    def _fitted_spheres(self, obj, pos, R, n):
        """[(centre in the body's base frame, radius)] fitted to its collision primitives once per model (a
        body without joints: its fit depends on its model alone): n = None the one enclosing sphere
        (enclosing_sphere), else n spheres (sphere_cover); None for joints, or geometry other than boxes,
        cylinders and spheres."""
        key = (obj.spec['model'], n)
        if key not in _FITTED:
            balls = self._local_balls(obj, pos, R, None if n is None else COVER_SPACING)
            _FITTED[key] = None if balls is None else [enclosing_sphere(balls)] if n is None else sphere_cover(balls, n)
        return _FITTED[key]

    def joint_position(self, name, joint):
        """Angle / position of a joint of an articulated object (e.g. ('microwave', 'door_hinge'))."""
        obj = self._obj(name)
        if joint not in obj.joints:
            raise ValueError(f'object {name!r} has no joint {joint!r} (joints: {sorted(obj.joints)})')
        return float(pb.getJointState(obj.body_id, obj.joints[joint], physicsClientId=self._client)[0])

    def link_pose(self, name, link_name):
        """World pose of a link of an object (URDF link frame): (position (3,), quaternion xyzw (4,))."""
        obj = self._obj(name)
        idx = obj.link_index(link_name)
        if idx == -1:
            return self.object_pose(name)
        state = pb.getLinkState(obj.body_id, idx, computeForwardKinematics=True, physicsClientId=self._client)
        return np.array(state[4]), np.array(state[5])

    def task_context(self, position_std=None, yaw_std=None, seed=None):
        """Object poses as seen by the perception module: dict name -> {role, position, yaw, orientation,
        [joints], [grasp_link: {name, position, yaw}]} plus 'table' (the spec's parameters).

        Gaussian noise (std in m and rad; defaults from the scene's `noise`) is added to positions and yaw;
        with `seed` the noise is reproducible, without it a generator seeded at scene creation is used.
        """
        pstd = self.spec['noise']['position_std'] if position_std is None else float(position_std)
        ystd = self.spec['noise']['yaw_std'] if yaw_std is None else float(yaw_std)
        if not (math.isfinite(pstd) and math.isfinite(ystd)) or pstd < 0 or ystd < 0:
            raise ValueError(f'noise std must be finite and >= 0, got {pstd}, {ystd}')
        if seed is not None:
            rng = np.random.default_rng(seed)
        else:
            if self._rng is None:
                self._rng = np.random.default_rng(0)
            rng = self._rng
        context = {'scene': self.name, 'table': dict(self.spec['table']) if self.spec['table'] else None,
                   'objects': {}}
        for name, obj in self.objects.items():
            pos, quat = self.object_pose(name)
            yaw = pb.getEulerFromQuaternion(quat.tolist())[2]
            dp, dyaw = rng.normal(0.0, pstd, 3) if pstd > 0 else np.zeros(3), rng.normal(0.0, ystd) if ystd > 0 else 0.0
            entry = {'role': obj.role, 'position': pos + dp, 'yaw': yaw + dyaw,
                     'orientation': np.array(pb.getQuaternionFromEuler(
                         list(pb.getEulerFromQuaternion(quat.tolist())[:2]) + [yaw + dyaw]))}
            if obj.joints:
                entry['joints'] = {j: self.joint_position(name, j) for j in obj.joints}
            if obj.grasp_link is not None:
                lpos, lquat = self.link_pose(name, obj.link_names[obj.grasp_link])
                c, s = math.cos(dyaw), math.sin(dyaw)
                offset = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ (lpos - pos)
                entry['grasp_link'] = {'name': obj.link_names[obj.grasp_link], 'position': pos + dp + offset,
                                       'yaw': pb.getEulerFromQuaternion(lquat.tolist())[2] + dyaw}
            context['objects'][name] = entry
        return context

    def set_seed(self, seed):
        """Re-seed the generator used by task_context() when no explicit seed is given."""
        self._rng = np.random.default_rng(seed)
