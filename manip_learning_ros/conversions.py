"""The one place where ROS messages become numpy arrays and back.

Every function validates what it reads and raises ValueError with the reason (wrong lengths, NaN,
unknown joints), so nodes can log or return that reason and keep running.
"""
import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Vector3
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_learning_msgs.msg import ObstacleSphere, RewardWeights, TaskContext, TrajectoryWithVariance


def finite_array(values, name, shape=None):
    """float array of values; ValueError if it has non-finite entries or the wrong shape."""
    arr = np.asarray(values, dtype=float)
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(f'{name}: expected shape {tuple(shape)}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name}: contains NaN or infinity')
    return arr


def duration_to_sec(d):
    return d.sec + d.nanosec * 1e-9


def sec_to_duration(t):
    sec = int(np.floor(t))
    return Duration(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def time_to_sec(t):
    return t.sec + t.nanosec * 1e-9


def sec_to_time(t):
    sec = int(np.floor(t))
    return Time(sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def point_to_array(p):
    return finite_array([p.x, p.y, p.z], 'point')


def array_to_point(a):
    a = finite_array(a, 'point', (3,))
    return Point(x=float(a[0]), y=float(a[1]), z=float(a[2]))


def points_to_array(points, name='points'):
    if len(points) == 0:
        return np.zeros((0, 3))
    return finite_array([[p.x, p.y, p.z] for p in points], name)


def array_to_points(arr):
    return [Point(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in np.asarray(arr, dtype=float)]


def array_to_vectors(arr):
    return [Vector3(x=float(a[0]), y=float(a[1]), z=float(a[2])) for a in np.asarray(arr, dtype=float)]


def order_joints(names, expected, what='joint names'):
    """Index array that maps `expected` joint order into `names`; ValueError on unknown or missing joints."""
    names = list(names)
    if len(set(names)) != len(names):
        raise ValueError(f'{what}: duplicate joint names {names}')
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise ValueError(f'{what}: unknown joints {unknown} (expected {list(expected)})')
    missing = [n for n in expected if n not in names]
    if missing:
        raise ValueError(f'{what}: missing joints {missing}')
    return np.array([names.index(n) for n in expected])


def joint_trajectory_to_arrays(msg, expected_joints=None):
    """(joint_names, times (N,), positions (N,d), velocities (N,d) or None) of a JointTrajectory.

    With expected_joints, columns are reordered to that order and unknown/missing joints are rejected.
    Times must be strictly increasing; every point must have d positions, and d velocities or none.
    """
    names = list(msg.joint_names)
    if not names:
        raise ValueError('trajectory has no joint names')
    if not msg.points:
        raise ValueError('trajectory has no points')
    d = len(names)
    for i, pt in enumerate(msg.points):
        if len(pt.positions) != d:
            raise ValueError(f'point {i}: {len(pt.positions)} positions for {d} joints')
        if len(pt.velocities) not in (0, d):
            raise ValueError(f'point {i}: {len(pt.velocities)} velocities for {d} joints')
    times = finite_array([duration_to_sec(p.time_from_start) for p in msg.points], 'time_from_start')
    if np.any(np.diff(times) <= 0):
        raise ValueError('time_from_start must be strictly increasing')
    positions = finite_array([list(p.positions) for p in msg.points], 'positions')
    velocities = None
    if all(len(p.velocities) == d for p in msg.points):
        velocities = finite_array([list(p.velocities) for p in msg.points], 'velocities')
    if expected_joints is not None:
        idx = order_joints(names, expected_joints)
        positions = positions[:, idx]
        velocities = velocities[:, idx] if velocities is not None else None
        names = list(expected_joints)
    return names, times, positions, velocities


def arrays_to_joint_trajectory(joint_names, times, positions, velocities=None, frame_id=''):
    """JointTrajectory from times (N,) and positions (N,d) (and optional velocities)."""
    positions = finite_array(positions, 'positions')
    times = finite_array(times, 'times', (positions.shape[0],))
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.joint_names = list(joint_names)
    for i, t in enumerate(times):
        pt = JointTrajectoryPoint(positions=positions[i].tolist(), time_from_start=sec_to_duration(t))
        if velocities is not None:
            pt.velocities = np.asarray(velocities[i], dtype=float).tolist()
        msg.points.append(pt)
    return msg


def trajectory_with_variance_to_arrays(msg, expected_joints=None):
    """(joint_names, times, mean (N,d), variance (N,d) or None) of a TrajectoryWithVariance."""
    names, times, mean, _ = joint_trajectory_to_arrays(msg.trajectory, expected_joints)
    variance = None
    if len(msg.variance):
        raw_names = list(msg.trajectory.joint_names)
        variance = finite_array(msg.variance, 'variance')
        if variance.size != mean.size:
            raise ValueError(f'variance has {variance.size} values for {mean.shape[0]}x{mean.shape[1]} points')
        variance = variance.reshape(mean.shape[0], len(raw_names))
        if expected_joints is not None:
            variance = variance[:, order_joints(raw_names, expected_joints)]
        if np.any(variance < 0):
            raise ValueError('variance must be non-negative')
    return names, times, mean, variance


def arrays_to_trajectory_with_variance(joint_names, times, mean, variance=None, skill_name=''):
    msg = TrajectoryWithVariance(skill_name=skill_name)
    msg.trajectory = arrays_to_joint_trajectory(joint_names, times, mean)
    if variance is not None:
        msg.variance = finite_array(variance, 'variance', np.shape(mean)).ravel().tolist()
    return msg


def task_context_to_dict(msg):
    """Task context x_c as plain data: obstacles [(name, centre (3,), radius)], table, start/goal, object."""
    obstacles = []
    for ob in msg.obstacles:
        if not np.isfinite(ob.radius) or ob.radius <= 0:
            raise ValueError(f'obstacle {ob.name!r}: radius must be a positive number, got {ob.radius}')
        obstacles.append({'name': ob.name, 'center': point_to_array(ob.center), 'radius': float(ob.radius)})
    if len(msg.object_names) != len(msg.object_poses):
        raise ValueError(f'{len(msg.object_names)} object names for {len(msg.object_poses)} object poses')
    objects = {}
    for name, pose in zip(msg.object_names, msg.object_poses):
        objects[name] = pose_to_arrays(pose)
    return {
        'obstacles': obstacles,
        'table_border_left': point_to_array(msg.table_border_left),
        'table_border_right': point_to_array(msg.table_border_right),
        'table_surface': point_to_array(msg.table_surface),
        'start_joints': finite_array(msg.start_joints, 'start_joints'),
        'goal_joints': finite_array(msg.goal_joints, 'goal_joints'),
        'start_position': point_to_array(msg.start_position),
        'goal_position': point_to_array(msg.goal_position),
        'object_type': msg.object_type,
        'objects': objects,
    }


def dict_to_task_context(ctx):
    msg = TaskContext()
    for ob in ctx.get('obstacles', []):
        msg.obstacles.append(ObstacleSphere(name=ob.get('name', ''), center=array_to_point(ob['center']),
                                            radius=float(ob['radius'])))
    for key in ('table_border_left', 'table_border_right', 'table_surface', 'start_position', 'goal_position'):
        if key in ctx:
            setattr(msg, key, array_to_point(ctx[key]))
    msg.start_joints = np.asarray(ctx.get('start_joints', []), dtype=float).tolist()
    msg.goal_joints = np.asarray(ctx.get('goal_joints', []), dtype=float).tolist()
    msg.object_type = ctx.get('object_type', '')
    for name, (position, quaternion) in ctx.get('objects', {}).items():
        msg.object_names.append(name)
        msg.object_poses.append(arrays_to_pose(position, quaternion))
    return msg


def pose_to_arrays(pose):
    """(position (3,), quaternion xyzw (4,)) of a geometry_msgs/Pose."""
    p = finite_array([pose.position.x, pose.position.y, pose.position.z], 'pose position')
    q = finite_array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w],
                     'pose orientation')
    return p, q


def arrays_to_pose(position, quaternion):
    pose = Pose()
    pose.position = array_to_point(position)
    q = finite_array(quaternion, 'quaternion', (4,))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = map(float, q)
    return pose


def reward_weights_to_dict(msg):
    return {'object_type': msg.object_type, 'iteration': int(msg.iteration),
            'imitation': finite_array(msg.imitation, 'imitation weights'),
            'control': float(finite_array(msg.control, 'control weight')),
            'response': finite_array(msg.response, 'response weights')}


def dict_to_reward_weights(w):
    return RewardWeights(object_type=w.get('object_type', ''), iteration=int(w.get('iteration', 0)),
                         imitation=np.asarray(w['imitation'], dtype=float).tolist(),
                         control=float(w['control']),
                         response=np.asarray(w['response'], dtype=float).tolist())
