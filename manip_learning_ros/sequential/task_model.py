"""Task models of thesis chapter 4: the data of a sequential task and the interface its implementation fills.

A task model (config/tasks/<name>.yaml, Sec. 4.3.1) is a sequence of primitives {p_1..p_N}, each with one
subgoal parameter g_i (initial mean mu0, exploration std sigma, physical bounds), a training grid of object
poses, the cost weights w_T, w_c (eqs. 4.7-4.8) and a success criterion. Its `implementation` names the class
(module:Class) that knows the task's geometry: a TaskImplementation. The episode runner (episodes.py), the
learner (subgoal_learning.py, Algorithm 3) and the planner (spatiotemporal_roadmap.py, Algorithm 4) only use
that interface, never a task module:

- `primitives`: name -> fn(runner, g) executing the primitive with subgoal g in an episode (PrimitiveOutcome);
- `success(runner)`: the task's success check at the end of an episode;
- `features(context)`: the state features phi(s) of eq. 4.12 from a perceived task context;
- `planning`: per primitive name a PrimitivePlanning (does it start with a free-space transit, and which
  primitives' subgoals its motion depends on: the temporal structure of the roadmap of Sec. 4.3.4);
- `plan_scene(runner, context, previous)`: a PlanScene for one perception update, which turns subgoals into
  motions (the entry configuration a transit must reach, the constrained motion of the primitive) and tells
  the closed loop when a primitive has to be re-planned from what it perceives.
"""
import dataclasses
import importlib
import itertools
import math
import os

import numpy as np
import yaml

from manip_learning_ros.paths import share_path

REQUIRED_KEYS = ('name', 'scene', 'object', 'primitives', 'training', 'costs', 'success', 'implementation')
MODEL_KEYS = REQUIRED_KEYS + ('perception',)


@dataclasses.dataclass
class PrimitiveSpec:
    name: str
    subgoal: str
    mu0: float
    sigma: float
    bounds: tuple
    unit: str = ''


@dataclasses.dataclass
class PrimitiveOutcome:
    """What executing (or planning) one primitive gave: success, joint-path length (eq. 4.8), reason."""
    success: bool
    cost_path: float
    reason: str = ''


@dataclasses.dataclass(frozen=True)
class PrimitivePlanning:
    """How a primitive sits on the spatiotemporal roadmap (Sec. 4.3.4): `transit` names the PRM* planner of
    the free-space motion that reaches its entry configuration (None: it starts where the previous primitive
    ended), `depends` the primitives whose subgoals (its own included) decide its motion and end
    configuration."""
    transit: str = None
    depends: tuple = ()


class PlanScene:
    """The task's geometry at one perception update, for the planner. Subgoal values are passed as dicts
    {primitive index: g}; `entry` and `motion` see the subgoals of the primitive's `depends`."""

    def setup_transit(self, i, g):
        """Put the collision checker in the state of the free-space transit into primitive i; returns the object
        links the gripper may touch while executing it (e.g. an object it carries)."""
        raise NotImplementedError

    def entry(self, i, g):
        """(configuration the transit into primitive i must reach, '') or (None, why)."""
        raise NotImplementedError

    def motion(self, i, g, q_start):
        """The constrained motion of primitive i from q_start: (steps, end configuration, '') or (None, None,
        why); steps are ('move', joint path, planned links, goal tolerance) or ('call', fn(runner) ->
        PrimitiveOutcome)."""
        raise NotImplementedError

    def replan(self, i, g):
        """Closed loop, before primitive i executes: None to execute the plan, or fn(runner) ->
        PrimitiveOutcome that plans and executes primitive i afresh from what is perceived then."""
        return None

    def recover(self, i, g, outcome):
        """Closed loop, after primitive i's planned motion failed with `outcome`: None if the failure stands,
        or fn(runner) -> PrimitiveOutcome that backs off (from what it observes) to a configuration from which
        the task starts again as it did before the plan (e.g. the object released where it was), so that the
        planner may plan again from there without that motion."""
        return None


class TaskImplementation:
    """The interface a task module implements (see the module docstring); one instance per TaskModel."""
    primitives = {}
    planning = {}

    def __init__(self, task):
        self.task = task

    def success(self, runner):
        """(ok, description) at the end of an episode."""
        raise NotImplementedError

    def features(self, context):
        """phi(s) (eq. 4.12, Sec. 4.4.1): the grasp link's position relative to the torso (base frame), cos and
        sin of its yaw, bias."""
        entry = context['objects'][self.task.object]
        ref = entry.get('grasp_link', entry)
        p, yaw = np.asarray(ref['position'], dtype=float), float(ref['yaw'])
        return np.array([p[0], p[1], p[2], math.cos(yaw), math.sin(yaw), 1.0])

    def plan_scene(self, runner, context, previous=None):
        """PlanScene of the perceived context; `previous` (the last update's) may warm-start its IK."""
        raise NotImplementedError(f'task {self.task.name!r} has no planning model')


@dataclasses.dataclass
class TaskModel:
    """A sequential task: primitives with subgoal distributions, training grid, costs, success and the
    implementation (TaskImplementation) of its primitives."""
    name: str
    scene: str
    object: str
    primitives: list
    training: dict
    costs: dict
    success: dict
    extra: dict
    impl: TaskImplementation = None
    perception: dict = dataclasses.field(default_factory=dict)  # PoseEstimator's error (std in m, rad)

    @property
    def mu0(self):
        """Initial subgoal means (N,), one per primitive."""
        return np.array([p.mu0 for p in self.primitives])

    @property
    def sigma(self):
        """Exploration standard deviations (N,), one per primitive."""
        return np.array([p.sigma for p in self.primitives])

    @property
    def bounds(self):
        """Physical subgoal bounds (N, 2) [lower, upper], one row per primitive."""
        return np.array([p.bounds for p in self.primitives], dtype=float)

    def features(self, context):
        """State features phi(s) of a perceived task context (the implementation's, Sec. 4.4.1)."""
        return self.impl.features(context)

    def primitive_index(self, name):
        """Position of the primitive called `name` in the sequence; ValueError if there is none."""
        names = [p.name for p in self.primitives]
        if name not in names:
            raise ValueError(f'task {self.name} has no primitive {name!r}')
        return names.index(name)

    def planning(self, i):
        """PrimitivePlanning of primitive i with `depends` as primitive indices of this task (sorted)."""
        spec = self.impl.planning[self.primitives[i].name]
        names = [p.name for p in self.primitives]
        deps = tuple(sorted(names.index(d) for d in spec.depends))
        if i not in deps or any(d > i for d in deps):
            raise ValueError(f'primitive {names[i]}: depends must hold it and earlier primitives only')
        return PrimitivePlanning(spec.transit, deps)


def _implementation(path):
    module, _, cls = str(path).partition(':')
    if not module.startswith('manip_learning_ros.sequential.') or not cls:
        raise ValueError(f'implementation must be manip_learning_ros.sequential.<module>:<Class>, got {path!r}')
    impl = getattr(importlib.import_module(module), cls)
    if not (isinstance(impl, type) and issubclass(impl, TaskImplementation)):
        raise ValueError(f'{path} is not a TaskImplementation')
    return impl


def load_task(task):
    """TaskModel from a shipped name ('microwave'), a YAML path or a dict."""
    if isinstance(task, TaskModel):
        return task
    if isinstance(task, dict):
        spec = dict(task)
    else:
        path = task if str(task).endswith('.yaml') else share_path('config', 'tasks', f'{task}.yaml')
        if not os.path.isfile(path):
            raise ValueError(f'unknown task {task!r}: no file {path}')
        with open(path) as fh:
            spec = yaml.safe_load(fh)
    for key in REQUIRED_KEYS:
        if key not in spec:
            raise ValueError(f'task model lacks {key!r}')
    impl = _implementation(spec['implementation'])
    prims = []
    for p in spec['primitives']:
        if p['name'] not in impl.primitives:
            raise ValueError(f'unknown primitive {p["name"]!r} (known: {sorted(impl.primitives)})')
        lo, hi = (float(b) for b in p['bounds'])
        prim = PrimitiveSpec(p['name'], p['subgoal'], float(p['mu0']), float(p['sigma']), (lo, hi), p.get('unit', ''))
        if not (lo < hi and lo <= prim.mu0 <= hi and prim.sigma > 0):
            raise ValueError(f'primitive {prim.name}: need lower < upper bound, mu0 inside, sigma > 0')
        prims.append(prim)
    extra = {k: v for k, v in spec.items() if k not in MODEL_KEYS}
    model = TaskModel(spec['name'], spec['scene'], spec['object'], prims, dict(spec['training']),
                      {k: float(v) for k, v in spec['costs'].items()}, dict(spec['success']), extra)
    model.impl = impl(model)
    model.perception = {k: float(v) for k, v in (spec.get('perception') or {}).items()}
    PoseEstimator(model.object, **model.perception)  # validates it
    return model


def training_states(task, stride=1):
    """Training object poses (M, 4) [x, y, z, yaw] of the task grid; stride > 1 keeps every stride-th
    grid value per axis (the reduced grid of the same code path)."""
    task = load_task(task)
    if int(stride) < 1:
        raise ValueError(f'stride must be >= 1, got {stride}')
    tr = task.training
    lo, hi, step = np.array(tr['position_min'], float), np.array(tr['position_max'], float), float(tr['position_step'])
    axes = [np.round(np.arange(lo[i], hi[i] + step / 2, step), 6)[::int(stride)] for i in range(3)]
    yaws = np.round(np.arange(tr['yaw_min'], tr['yaw_max'] + tr['yaw_step'] / 2, tr['yaw_step']), 6)[::int(stride)]
    return np.array(list(itertools.product(*axes, yaws)))


def state_range(task):
    """Lower and upper corners (4,) [x, y, z, yaw] of the training range of object poses."""
    tr = load_task(task).training
    return (np.array(list(tr['position_min']) + [tr['yaw_min']], float),
            np.array(list(tr['position_max']) + [tr['yaw_max']], float))


def random_states(task, n, rng):
    """n uniformly random object poses in the training range (held-out test states)."""
    lo, hi = state_range(task)
    return rng.uniform(lo, hi, size=(int(n), 4))


def features(context, task):
    """phi(s) of the task (TaskImplementation.features) from a perceived task context (eq. 4.12)."""
    return load_task(task).features(context)


def check_state(state):
    """state as a finite [x (m), y (m), z (m), yaw (rad)] array (4,); ValueError otherwise."""
    state = np.asarray(state, dtype=float)
    if state.shape != (4,) or not np.all(np.isfinite(state)):
        raise ValueError(f'a state is a finite [x, y, z, yaw], got {state}')
    return state


def scene_overrides(task, state):
    """Scene overrides that put the task object at `state` [x, y, z, yaw]."""
    state = check_state(state)
    return {'objects': {task.object: {'position': state[:3].tolist(), 'yaw': float(state[3])}}}


def rotz(a):
    """Rotation (3, 3) by angle a (rad) about z."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle(axis, a):
    """Rotation (3, 3) by angle a (rad) about `axis` (3,) (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


class PoseEstimator:
    """Perception with error: the task context an RGB-D pose estimator would give (thesis 4.4 perceives the
    object's pose; here the simulator's truth plus an error), re-perceived at every call as a real robot does
    while it moves.

    Each call is one measurement with a fresh error: the object's pose displaced rigidly by N(0, s^2) per
    position axis and a yaw error N(0, s_yaw^2) about its grasp link (the feature the pose fit is anchored on:
    the handle; the object's origin if it has none), each joint (the door) by N(0, s_joint^2). The standard
    deviations are the configured ones at `reference_distance` (m) from the camera and shrink in proportion
    to the camera's distance to the grasp link, down to `min_distance` (the camera's near limit): a wrist
    (hand) camera's pixel footprint, hence the lateral error of what it sees, grows linearly with range
    (RGB-D depth noise grows faster, quadratically, so the linear model is the conservative one). Without a
    camera position the configured deviations apply. The estimate is the inverse-variance weighted mean of
    the measurements since the object last moved (the Kalman filter of a static pose): it improves as the
    camera closes in, the near views dominating. The filter restarts when the truth moves more than
    `tolerance` (m, rad) from where it started (per joint for the joints), or on redraw(); so a moved object
    or a pulled door gives a new estimate, and the closed loop re-plans for it."""

    def __init__(self, obj, position_std=0.0, yaw_std=0.0, joint_std=0.0, tolerance=(0.01, 0.02), seed=0,
                 reference_distance=0.7, min_distance=0.1):
        self.object = obj
        self.std = np.array([position_std, yaw_std, joint_std], float)
        if self.std.shape != (3,) or not np.all(np.isfinite(self.std)) or np.any(self.std < 0):
            raise ValueError(f'perception noise std must be finite and >= 0, got {self.std}')
        self.reference_distance, self.min_distance = float(reference_distance), float(min_distance)
        if not 0 < self.min_distance <= self.reference_distance < math.inf:
            raise ValueError(f'need 0 < min_distance <= reference_distance, got {min_distance}, {reference_distance}')
        self.tolerance = tuple(float(t) for t in tolerance)
        self.rng = np.random.default_rng(seed)
        self.redraw()

    @property
    def noisy(self):
        """Whether the estimate has an error (any deviation > 0); without one it is the truth."""
        return bool(np.any(self.std > 0))

    def redraw(self):
        """Forget the measurements: the next call starts the estimate anew."""
        self.pose_at, self.pose_sum, self.pose_weight = None, np.zeros(4), np.zeros(4)
        self.joints_at, self.joint_sum = {}, {}

    def scale(self, camera, target):
        """Factor (<= 1 within reference_distance) of the configured deviations for a camera at `camera` (3,)
        m looking at `target` (3,) m; 1 without a camera."""
        if camera is None:
            return 1.0
        d = float(np.linalg.norm(np.asarray(camera, float) - np.asarray(target, float)))
        return max(d, self.min_distance) / self.reference_distance

    def _fuse(self, sums, std):
        """Add one measurement error drawn with deviations std (array) to the running weighted sums [sum w e,
        sum w]; returns the filtered error."""
        w = 1.0 / std ** 2
        sums[0] += w * self.rng.normal(0.0, std)
        sums[1] += w
        return sums[0] / sums[1]

    def __call__(self, context, camera=None):
        """The context with the object's estimate in place of its true pose and joints (a copy); camera: the
        camera's position (3,) m in the base frame (None: the configured deviations)."""
        if not self.noisy or self.object not in context['objects']:
            return context
        true = context['objects'][self.object]
        pivot = np.asarray(true.get('grasp_link', true)['position'], float)
        pose = np.r_[true['position'], true['yaw']]
        if self.pose_at is None or np.linalg.norm(pose[:3] - self.pose_at[:3]) > self.tolerance[0] or \
                abs(pose[3] - self.pose_at[3]) > self.tolerance[1]:
            self.pose_at, self.pose_sum, self.pose_weight = pose, np.zeros(4), np.zeros(4)
        k = self.scale(camera, pivot)
        std = np.maximum(k * np.r_[np.full(3, self.std[0]), self.std[1]], 1e-12)
        sums = [self.pose_sum, self.pose_weight]
        err = self._fuse(sums, std) if np.any(self.std[:2] > 0) else np.zeros(4)
        dp, dyaw = err[:3], float(err[3])
        turn = rotz(dyaw)
        entry = dict(true, position=pivot + dp + turn @ (np.asarray(true['position'], float) - pivot),
                     yaw=float(true['yaw']) + dyaw)
        if 'orientation' in true:
            entry['orientation'] = _quat_yaw(true['orientation'], dyaw)
        if 'grasp_link' in true:
            g = true['grasp_link']
            entry['grasp_link'] = dict(g, position=pivot + dp, yaw=float(g['yaw']) + dyaw)
        if 'joints' in true:
            entry['joints'] = {}
            for j, v in true['joints'].items():
                if j not in self.joints_at or abs(v - self.joints_at[j]) > self.tolerance[1]:
                    self.joints_at[j], self.joint_sum[j] = v, [0.0, 0.0]
                e = self._fuse(self.joint_sum[j], max(k * self.std[2], 1e-12)) if self.std[2] > 0 else 0.0
                entry['joints'][j] = float(v) + float(e)
        return dict(context, objects=dict(context['objects'], **{self.object: entry}))


def _quat_yaw(quat, dyaw):
    """Quaternion (x, y, z, w) rotated by dyaw about the world z axis."""
    x, y, z, w = (float(v) for v in quat)
    c, s = math.cos(dyaw / 2), math.sin(dyaw / 2)
    return np.array([c * x - s * y, c * y + s * x, c * z + s * w, c * w - s * z])
