"""The one validation layer for every message and service request the nodes accept.

node_tools.serve / node_tools.subscribe run `check` on each request and message before the node's callback
sees it, so a callback only gets input within these limits; `check` raises ValueError with the field path
and the reason. Two parts:

- Field rules, from the message definition itself (rosidl introspection, so new fields are covered):
  every float is finite (NaN only where the message defines it as "unknown"); every string has a
  maximum length and no control characters, names (elements of string arrays, frame ids) match NAME_RE,
  fields that become file names (skill, task, object type) have at most MAX_FILE_NAME characters of
  FILE_NAME_RE (the rule of storage.ITEM_RE); every array has a maximum
  size; every time and duration has nanosec < 1e9; every geometry_msgs/Point is inside WORKSPACE, every
  Vector3 shorter than MAX_VECTOR and every quaternion non-zero.
- Message rules (RULES, per type): matching lengths (names and values, points and samples, variance
  and points), known joint names, increasing times and time spans up to a maximum, value ranges of
  modes, gripper positions, obstacle radii, subgoal spreads, grid strides and movement durations.
"""
import math
import re

MAX_NAME = 64           # names: joints, links, scene objects, frames
MAX_LABEL = 256         # free text: demonstration names
MAX_PATH = 4096         # file paths (PATH_MAX)
MAX_ITEMS = 100_000     # elements of a numeric array (a 30 Hz demonstration of 55 min)
MAX_RECORDS = 10_000    # elements of an array of messages (trajectory points, demonstration samples' points)
MAX_NAMES = 1_000       # elements of a string array
MAX_FILE_NAME = 100     # names that name stored files (skills, tasks, object types): storage.ITEM_RE's rule
NAME_RE = re.compile(r'^[A-Za-z0-9_./\-]*$')
FILE_NAME_RE = re.compile(r'^[A-Za-z0-9_\-]*$')  # storage.ITEM_RE, or empty (none given)
_CONTROL = re.compile(r'[\x00-\x1f\x7f]')
WORKSPACE = ((-3.0, 3.0), (-3.0, 3.0), (-1.5, 3.0))   # m, box in the robot's base frame around everything it reaches
CAMERA_RANGE = 10.0     # m, |coordinate| of a hand-tracker point in the camera frame
MAX_VECTOR = 3.0        # m, length of a motion vector
MAX_TRAJECTORY_SECONDS = 600.0   # time span of a joint trajectory or demonstration
MAX_MOVEMENT_SECONDS = 300.0     # GenerateMovement.duration
MAX_OBSTACLES = 32
MAX_RADIUS = 2.0        # m, obstacle sphere
MAX_SUBGOAL_STD = 10.0  # subgoal spread Sigma_g (rad or m)
MAX_GRID_STRIDE = 64
MAX_CONTACTS = 1_000    # events in one ContactEvents message
MAX_OBJECT_TYPES = 64   # object types a node keeps weights (and weight files) for
MAX_JOINT_VALUE = 100.0  # |rad|, |rad/s|, |N m| of a joint trajectory point or command
ARM_JOINTS = tuple(f'{limb}_{j}' for limb in ('left', 'right') for j in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2'))

# string fields (message type, field) with other rules than MAX_LABEL free text
FILE_NAMES = {('Demonstration', 'task'), ('TaskContext', 'object_type'), ('RewardWeights', 'object_type'),
              ('SubgoalPolicy', 'task'), ('TrajectoryWithVariance', 'skill_name'),
              ('GenerateMovement_Request', 'skill_name'), ('ImitateMovement_Request', 'skill_name'),
              ('LearnSubgoals_Request', 'task'), ('PlanSequence_Request', 'task'), ('ReplaySession_Request', 'task'),
              ('SkillModel', 'name'), ('SkillModel', 'task')}
NAMES = {('Header', 'frame_id'), ('SetObjectPose_Request', 'name'), ('ObstacleSphere', 'name'),
         ('ContactEvent', 'robot_link'), ('ContactEvent', 'object_name'), ('ContactEvent', 'object_link'),
         ('GripperState', 'gripped_object')}
PATHS = {('ReplaySession_Request', 'path'), ('ResetScene_Request', 'scene'), ('Demonstration', 'source')}
# float fields whose NaN means "unknown" (SubgoalPolicy: no fit information), and message types whose
# points may be NaN (a hand-tracker dropout, repaired by the ingest)
NAN_FIELDS = {('SubgoalPolicy', 'train_error'), ('SubgoalPolicy', 'test_error')}
NAN_POINTS = {'HandTrackerFrame'}


def check(msg):
    """Validate a message or request against the field rules and its type's rules; returns it.
    Raises ValueError('<field path>: <reason>')."""
    _check_fields(msg, type(msg).__name__)
    return msg


def _short(name):
    return name.rsplit('/', 1)[-1]


def _check_fields(msg, path, nan_ok=False):
    kind = type(msg).__name__
    for field, ftype in msg.get_fields_and_field_types().items():
        value = getattr(msg, field)
        where = f'{path}.{field}'
        base, is_seq = _element_type(ftype)
        if is_seq:
            _check_sequence(value, base, where, kind, field, nan_ok or kind in NAN_POINTS)
        else:
            _check_value(value, base, where, kind, field, nan_ok or kind in NAN_POINTS)
    rule = RULES.get(kind)
    if rule is not None and not (nan_ok and kind == 'Point'):   # a tracker's points are in the camera frame
        rule(msg, path)


def _element_type(ftype):
    """('double', True) for 'sequence<double>', 'sequence<double, 3>' and 'double[3]'; (type, False) else."""
    if ftype.startswith('sequence<'):
        return ftype[len('sequence<'):-1].split(',')[0].strip(), True
    if ftype.endswith(']'):
        return ftype[:ftype.index('[')], True
    return ftype, False


def _check_sequence(values, base, where, kind, field, nan_ok):
    limit = MAX_NAMES if base.startswith('string') else MAX_ITEMS if '/' not in base else MAX_RECORDS
    if len(values) > limit:
        raise ValueError(f'{where}: {len(values)} elements, at most {limit}')
    if base in ('double', 'float'):
        if len(values) and not (nan_ok or (kind, field) in NAN_FIELDS):
            bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
            if bad:
                raise ValueError(f'{where}[{bad[0]}]: {values[bad[0]]} is not a finite number')
        return
    if base.startswith('string'):
        for i, v in enumerate(values):
            _check_text(v, f'{where}[{i}]', MAX_NAME, NAME_RE)
        return
    if '/' in base:
        for i, v in enumerate(values):
            _check_fields(v, f'{where}[{i}]', nan_ok)


def _check_value(value, base, where, kind, field, nan_ok):
    if base in ('double', 'float'):
        if math.isnan(value) and (nan_ok or (kind, field) in NAN_FIELDS):
            return
        if not math.isfinite(value):
            raise ValueError(f'{where}: {value} is not a finite number')
    elif base.startswith('string'):
        if (kind, field) in FILE_NAMES:
            _check_text(value, where, MAX_FILE_NAME, FILE_NAME_RE)
        elif (kind, field) in NAMES:
            _check_text(value, where, MAX_NAME, NAME_RE)
        elif (kind, field) in PATHS:
            _check_text(value, where, MAX_PATH)
        else:
            _check_text(value, where, MAX_LABEL)
    elif '/' in base:
        _check_fields(value, where, nan_ok)


def _check_text(value, where, max_len, pattern=None):
    if len(value) > max_len:
        raise ValueError(f'{where}: {len(value)} characters, at most {max_len}')
    if _CONTROL.search(value):
        raise ValueError(f'{where}: contains control characters')
    if pattern is not None and not pattern.match(value):
        raise ValueError(f'{where}: {value!r} must match {pattern.pattern}')


# ---------------------------------------------------------------------------------------- message rules

def _stamp(msg, where):
    if msg.nanosec >= 1_000_000_000:
        raise ValueError(f'{where}: nanosec {msg.nanosec} must be below 1e9')


def _duration(msg, where):
    _stamp(msg, where)
    if msg.sec < 0:
        raise ValueError(f'{where}: negative duration')


def _point(msg, where):
    for axis, (low, high) in zip('xyz', WORKSPACE):
        v = getattr(msg, axis)
        if not low <= v <= high:   # NaN (a tracker dropout) only reaches here from HandTrackerFrame
            raise ValueError(f'{where}.{axis}: {v} m is outside the workspace [{low}, {high}] m')


def _vector(msg, where):
    length = math.sqrt(msg.x ** 2 + msg.y ** 2 + msg.z ** 2)
    if length > MAX_VECTOR:
        raise ValueError(f'{where}: length {length:.3g} m, at most {MAX_VECTOR} m')


def _quaternion(msg, where):
    if not 1e-3 < math.sqrt(msg.x ** 2 + msg.y ** 2 + msg.z ** 2 + msg.w ** 2) < 1e3:
        raise ValueError(f'{where}: the quaternion must have a norm near 1')


def _hand_tracker_frame(msg, where):
    for key in ('palm', 'thumb_tip', 'index_tip'):
        p = getattr(msg, key)
        for axis in 'xyz':
            v = getattr(p, axis)
            if math.isinf(v) or abs(v) > CAMERA_RANGE:
                raise ValueError(f'{where}.{key}.{axis}: {v} m is beyond the tracker range {CAMERA_RANGE} m')
    if not 0.0 <= msg.confidence <= 1.0:
        raise ValueError(f'{where}.confidence: {msg.confidence} is outside [0, 1]')


def _same_length(msg, where, names, values, optional=False):
    n, m = len(getattr(msg, names)), len(getattr(msg, values))
    if m != n and not (optional and m == 0):
        raise ValueError(f'{where}: {n} {names} but {m} {values}')


def _unique_known_joints(names, where):
    if len(set(names)) != len(names):
        raise ValueError(f'{where}: duplicate joint names')
    unknown = [n for n in names if n not in ARM_JOINTS]
    if unknown:
        raise ValueError(f'{where}: unknown joints {unknown[:3]} (known: {list(ARM_JOINTS)})')


def _joint_trajectory(msg, where):
    if not msg.joint_names and not msg.points:
        return   # empty: "none given"
    _unique_known_joints(msg.joint_names, f'{where}.joint_names')
    if not msg.points:
        raise ValueError(f'{where}: joint names but no points')
    d, last = len(msg.joint_names), -1.0
    for i, point in enumerate(msg.points):
        if len(point.positions) != d:
            raise ValueError(f'{where}.points[{i}]: {len(point.positions)} positions for {d} joints')
        for key in ('velocities', 'accelerations', 'effort'):
            if len(getattr(point, key)) not in (0, d):
                raise ValueError(f'{where}.points[{i}]: {len(getattr(point, key))} {key} for {d} joints')
            _magnitude(getattr(point, key), f'{where}.points[{i}].{key}')
        _magnitude(point.positions, f'{where}.points[{i}].positions')
        t = point.time_from_start.sec + point.time_from_start.nanosec * 1e-9
        if t <= last:
            raise ValueError(f'{where}.points[{i}]: time_from_start must increase')
        last = t
    if last > MAX_TRAJECTORY_SECONDS:
        raise ValueError(f'{where}: spans {last:.6g} s, at most {MAX_TRAJECTORY_SECONDS} s')


def _magnitude(values, where):
    if len(values) and max(abs(v) for v in values) > MAX_JOINT_VALUE:
        raise ValueError(f'{where}: |value| above {MAX_JOINT_VALUE}')


def _trajectory_with_variance(msg, where):
    trajectory = msg.trajectory
    if trajectory.points and len(trajectory.points) < 2:
        raise ValueError(f'{where}.trajectory: {len(trajectory.points)} point(s), a trajectory needs at least 2')
    expected = len(trajectory.points) * len(trajectory.joint_names)
    if len(msg.variance) not in (0, expected):
        raise ValueError(f'{where}.variance: {len(msg.variance)} values for {len(trajectory.points)} points x '
                         f'{len(trajectory.joint_names)} joints')
    if any(v < 0 for v in msg.variance):
        raise ValueError(f'{where}.variance: negative values')


def _demonstration(msg, where):
    n = len(msg.times)
    for key in ('palm', 'finger_gap'):
        if len(getattr(msg, key)) != n:
            raise ValueError(f'{where}: {n} times but {len(getattr(msg, key))} {key}')
    for key in ('thumb_tip', 'index_tip'):
        if len(getattr(msg, key)) not in (0, n):
            raise ValueError(f'{where}: {n} times but {len(getattr(msg, key))} {key}')
    if n and max(msg.times) - min(msg.times) > MAX_TRAJECTORY_SECONDS:
        raise ValueError(f'{where}.times: span above {MAX_TRAJECTORY_SECONDS} s')
    if not n and not msg.joint_trajectory.points:
        raise ValueError(f'{where}: neither hand samples nor a joint trajectory')


def _task_context(msg, where):
    if len(msg.obstacles) > MAX_OBSTACLES:
        raise ValueError(f'{where}.obstacles: {len(msg.obstacles)}, at most {MAX_OBSTACLES}')
    _same_length(msg, where, 'object_names', 'object_poses')
    _same_length(msg, where, 'object_joint_names', 'object_joint_positions')
    for key in ('start_joints', 'goal_joints'):
        _magnitude(getattr(msg, key), f'{where}.{key}')


def _obstacle(msg, where):
    if not 0.0 < msg.radius <= MAX_RADIUS:
        raise ValueError(f'{where}.radius: {msg.radius} m, must be in (0, {MAX_RADIUS}] m')


def _joint_state(msg, where):
    _same_length(msg, where, 'name', 'position')
    _same_length(msg, where, 'name', 'velocity', optional=True)
    _same_length(msg, where, 'name', 'effort', optional=True)
    if len(set(msg.name)) != len(msg.name):
        raise ValueError(f'{where}.name: duplicate joint names')


def _joint_command(msg, where):
    if msg.mode not in (msg.POSITION_MODE, msg.VELOCITY_MODE, msg.TORQUE_MODE, msg.RAW_POSITION_MODE):
        raise ValueError(f'{where}.mode: unknown mode {msg.mode}')
    _same_length(msg, where, 'names', 'command')
    _unique_known_joints(msg.names, f'{where}.names')
    _magnitude(msg.command, f'{where}.command')


def _gripper_command(msg, where):
    if not 0.0 <= msg.position <= 100.0:
        raise ValueError(f'{where}.position: {msg.position} %, must be in [0, 100] %')
    if not 0.0 <= msg.force <= 1000.0:
        raise ValueError(f'{where}.force: {msg.force} N, must be in [0, 1000] N')


def _gripper_state(msg, where):
    if not -10.0 <= msg.position <= 110.0:
        raise ValueError(f'{where}.position: {msg.position} %, outside the gripper range')


def _contact_events(msg, where):
    if len(msg.events) > MAX_CONTACTS:
        raise ValueError(f'{where}.events: {len(msg.events)}, at most {MAX_CONTACTS}')


def _contact_event(msg, where):
    if msg.normal_force < 0:
        raise ValueError(f'{where}.normal_force: negative')


def _reward_weights(msg, where):
    if len(msg.imitation) > 100 or len(msg.response) > 100:
        raise ValueError(f'{where}: more than 100 weights')


def _subgoal_policy(msg, where):
    n, m = len(msg.subgoal_names), len(msg.feature_names)
    if not n:
        raise ValueError(f'{where}.subgoal_names: empty')
    if len(msg.weights) != n * m:
        raise ValueError(f'{where}.weights: {len(msg.weights)} for {n} subgoals x {m} features')
    if len(msg.subgoal_std) != n:
        raise ValueError(f'{where}.subgoal_std: {len(msg.subgoal_std)} values for {n} subgoals')
    bad = [s for s in msg.subgoal_std if not 0.0 < s <= MAX_SUBGOAL_STD]
    if bad:
        raise ValueError(f'{where}.subgoal_std: {bad[0]}, each must be in (0, {MAX_SUBGOAL_STD}]')
    if msg.kernel_bandwidth < 0 or msg.kernel_bandwidth > 100:
        raise ValueError(f'{where}.kernel_bandwidth: {msg.kernel_bandwidth}, must be in [0, 100]')


def _generate_movement(msg, where):
    if not 0.0 < msg.duration <= MAX_MOVEMENT_SECONDS:
        raise ValueError(f'{where}.duration: {msg.duration} s, must be in (0, {MAX_MOVEMENT_SECONDS}] s')


def _imitate_movement(msg, where):
    for key in ('start_joints', 'goal_joints'):
        _magnitude(getattr(msg, key), f'{where}.{key}')


def _learn_subgoals(msg, where):
    if not 1 <= msg.grid_stride <= MAX_GRID_STRIDE:
        raise ValueError(f'{where}.grid_stride: {msg.grid_stride}, must be in [1, {MAX_GRID_STRIDE}] '
                         '(1: the full grid)')


RULES = {
    'Time': _stamp, 'Duration': _duration, 'Point': _point, 'Vector3': _vector, 'Quaternion': _quaternion,
    'HandTrackerFrame': _hand_tracker_frame, 'JointTrajectory': _joint_trajectory,
    'TrajectoryWithVariance': _trajectory_with_variance, 'Demonstration': _demonstration,
    'TaskContext': _task_context, 'ObstacleSphere': _obstacle, 'JointState': _joint_state,
    'JointCommand': _joint_command, 'GripperCommand': _gripper_command, 'GripperState': _gripper_state,
    'ContactEvents': _contact_events, 'ContactEvent': _contact_event, 'RewardWeights': _reward_weights,
    'SubgoalPolicy': _subgoal_policy, 'GenerateMovement_Request': _generate_movement,
    'ImitateMovement_Request': _imitate_movement, 'LearnSubgoals_Request': _learn_subgoals,
}
