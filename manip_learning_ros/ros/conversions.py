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
    """Duration of t seconds, rounded to the nanosecond (t = 23.9999999997 is 24 s, not 23 s)."""
    sec, nanosec = divmod(int(round(float(t) * 1e9)), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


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
    if len(msg.object_joint_names) != len(msg.object_joint_positions):
        raise ValueError(f'{len(msg.object_joint_names)} object joint names for '
                         f'{len(msg.object_joint_positions)} positions')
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
        'object_joints': dict(zip(msg.object_joint_names, finite_array(msg.object_joint_positions,
                                                                        'object joint positions'))),
    }


def obstacle_array(msg):
    """Obstacle spheres of a TaskContext as (K, 4) rows [x, y, z, radius] (thesis {O_k, d_k})."""
    obstacles = task_context_to_dict(msg)['obstacles'] if msg.obstacles else []
    return np.array([np.r_[ob['center'], ob['radius']] for ob in obstacles]).reshape(-1, 4)


def grouped_obstacles(msg, max_objects=None):
    """(spheres (K, 4), groups (K,), object names) of a TaskContext's obstacle spheres: the spheres of one
    name are one object (baxter_sim reports each object as its sphere cover, ObstacleSphere.msg) and groups
    gives each sphere its object's index, in the order the objects first appear (the weight slot of
    reward_features' layout); an unnamed sphere is an object of its own.  ValueError with more than
    max_objects objects."""
    spheres = obstacle_array(msg)
    names, groups = [], []
    for ob in msg.obstacles:
        if not ob.name or ob.name not in names:
            names.append(ob.name)
            groups.append(len(names) - 1)
        else:
            groups.append(names.index(ob.name))
    if max_objects is not None and len(names) > max_objects:
        raise ValueError(f'{len(names)} obstacle objects ({", ".join(repr(n) for n in names)}), at most '
                         f'{max_objects} (the weight slots)')
    return spheres, np.array(groups, dtype=int), names


def obstacle_spheres_to_msgs(spheres, groups, names):
    """ObstacleSphere messages of spheres (K, 4), each named after its object (groups, names as from
    grouped_obstacles)."""
    return [ObstacleSphere(name=names[k], center=array_to_point(s[:3]), radius=float(s[3]))
            for s, k in zip(np.asarray(spheres, dtype=float).reshape(-1, 4), groups)]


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
    for name, value in ctx.get('object_joints', {}).items():
        msg.object_joint_names.append(name)
        msg.object_joint_positions.append(float(value))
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


def weights_to_msg(layout, w, object_type='', iteration=0):
    """RewardWeights message of a reward_features.WeightLayout vector w = [w_D, w_C, w_E]."""
    w = layout.check(w)
    return RewardWeights(object_type=object_type, iteration=int(iteration), imitation=w[layout.D].tolist(),
                         control=float(w[layout.C]), response=w[layout.E].tolist())


def msg_to_weights(layout, msg):
    """Weight vector of a RewardWeights message; ValueError on wrong lengths, NaN or values outside C."""
    if len(msg.imitation) != layout.d:
        raise ValueError(f'imitation weights: expected {layout.d}, got {len(msg.imitation)}')
    n_e = layout.size - layout.d - 1
    if len(msg.response) != n_e:
        raise ValueError(f'response weights: expected {n_e}, got {len(msg.response)}')
    w = layout.check(np.r_[msg.imitation, msg.control, msg.response])
    if np.any(w < layout.lower) or np.any(w > layout.upper):
        raise ValueError('weights outside the feasible set C')
    return w


def hand_demonstration_to_msg(demo, task=''):
    """Demonstration message of an accepted tracker_processing.Demonstration (robot frame)."""
    from manip_learning_msgs.msg import Demonstration as DemonstrationMsg
    msg = DemonstrationMsg(name=demo.name, task=task, source=str(demo.source.get('path', demo.source))
                           if isinstance(demo.source, dict) else str(demo.source))
    msg.header.frame_id = 'base'
    msg.times = np.asarray(demo.stamps - demo.stamps[0], dtype=float).tolist()
    msg.palm = array_to_points(demo.palm)
    msg.thumb_tip = array_to_points(demo.thumb)
    msg.index_tip = array_to_points(demo.index)
    msg.finger_gap = np.asarray(demo.finger_gap, dtype=float).tolist()
    return msg


def msg_to_hand_demonstration(msg):
    """(name, task, times (N,), palm (N,3), finger_gap (N,)) of a hand Demonstration; ValueError if malformed."""
    times = finite_array(msg.times, 'times')
    n = times.shape[0]
    if n < 3:
        raise ValueError(f'demonstration {msg.name!r} has {n} samples')
    if np.any(np.diff(times) <= 0):
        raise ValueError(f'demonstration {msg.name!r}: times must be strictly increasing')
    palm = points_to_array(msg.palm, 'palm')
    gap = finite_array(msg.finger_gap, 'finger_gap')
    if palm.shape != (n, 3) or gap.shape != (n,):
        raise ValueError(f'demonstration {msg.name!r}: {n} times, {palm.shape[0]} palm points, '
                         f'{gap.shape[0]} finger gaps')
    return msg.name, msg.task, times, palm, gap


def hand_skill_to_msg(skill, version, task=''):
    """SkillModel message of a hand_skill.HandSkill (thesis section 2.3.4)."""
    from manip_learning_msgs.msg import DmpSegment, SkillModel
    msg = SkillModel(name=skill.name, version=int(version), task=task, motion_weight=float(skill.lam),
                     dt=float(skill.dt), finger_gap=float(skill.grasp_gap),
                     error_reach=float(skill.errors['j_reach']), error_manipulation=float(skill.errors['j_mani']),
                     error_withdraw=float(skill.errors['j_withdraw']), error_total=float(skill.errors['j_whole']))
    msg.header.frame_id = 'base'
    msg.key_times = np.asarray(skill.key_times, dtype=float).tolist()
    msg.key_points = array_to_points(skill.key_positions)
    msg.motion_vectors = array_to_vectors(skill.motion_vectors)
    bounds = np.concatenate([[0.0], skill.key_times, [skill.duration]])
    labels = ['reach'] + [f'manipulation_{i}' for i in range(len(skill.dmps) - 2)] + ['withdraw']
    for i, (dmp, label) in enumerate(zip(skill.dmps, labels)):
        msg.segments.append(DmpSegment(
            label=label, start_index=int(round(bounds[i] / skill.dt)), end_index=int(round(bounds[i + 1] / skill.dt)),
            duration=float(dmp.tau), start=dmp.y0.tolist(), goal=dmp.goal.tolist(), n_basis=int(dmp.n_basis),
            weights=dmp.weights.T.ravel().tolist()))
    return msg


def joint_state_positions(msg, joint_names):
    """Positions of joint_names (in that order) from a sensor_msgs/JointState; ValueError if any is missing."""
    names = list(msg.name)
    if len(msg.position) != len(names):
        raise ValueError(f'joint state has {len(names)} names and {len(msg.position)} positions')
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in joint_names if n not in index]
    if missing:
        raise ValueError(f'joint state lacks joints {missing}')
    return finite_array([msg.position[index[n]] for n in joint_names], 'joint positions')


def _marker(namespace, marker_id, kind, rgba, frame_id):
    """An ADD visualization_msgs/Marker of type `kind` (a Marker constant name) with colour rgba."""
    from visualization_msgs.msg import Marker
    marker = Marker(ns=namespace, id=marker_id, type=getattr(Marker, kind), action=Marker.ADD)
    marker.header.frame_id = frame_id
    marker.pose.orientation.w = 1.0
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = (float(c) for c in rgba)
    return marker


def path_markers(namespace, positions, rgb, frame_id='base', width=0.01, variance_radius=None):
    """visualization_msgs/MarkerArray with a line strip through positions (N,3); with variance_radius (N,)
    also spheres of that radius along the path (the ProMP variance band)."""
    from visualization_msgs.msg import MarkerArray
    line = _marker(namespace, 0, 'LINE_STRIP', (*rgb[:3], 1.0), frame_id)
    line.scale.x = width
    line.points = array_to_points(positions)
    markers = MarkerArray(markers=[line])
    if variance_radius is not None:
        band = _marker(namespace + '_variance', 1, 'SPHERE_LIST', (*rgb[:3], 0.2), frame_id)
        band.scale.x = band.scale.y = band.scale.z = float(2 * np.max(variance_radius))
        band.points = array_to_points(positions)
        markers.markers.append(band)
    return markers


def scene_markers(table, obstacles, frame_id='base'):
    """visualization_msgs/MarkerArray of the perceived scene: the table top as a box (table: dict with
    x_min, x_max, y_left, y_right, surface_z, thickness, or None) and the obstacle spheres {O_k, d_k}
    (obstacles: {name: [(centre (3,), radius), ...]}, each object's sphere cover) as translucent spheres,
    namespace obstacle/<name>."""
    from visualization_msgs.msg import Marker, MarkerArray
    markers = MarkerArray(markers=[Marker(action=Marker.DELETEALL)])
    if table:
        top = _marker('table', 0, 'CUBE', (0.6, 0.45, 0.3, 1.0), frame_id)
        top.pose.position = array_to_point([0.5 * (table['x_min'] + table['x_max']),
                                            0.5 * (table['y_left'] + table['y_right']),
                                            table['surface_z'] - 0.5 * table['thickness']])
        top.scale.x, top.scale.y = table['x_max'] - table['x_min'], table['y_left'] - table['y_right']
        top.scale.z = table['thickness']
        markers.markers.append(top)
    spheres = [(name, centre, radius) for name, cover in sorted(obstacles.items()) for centre, radius in cover]
    for k, (name, centre, radius) in enumerate(spheres):
        sphere = _marker(f'obstacle/{name}', k, 'SPHERE', (1.0, 0.2, 0.2, 0.35), frame_id)
        sphere.pose.position = array_to_point(centre)
        sphere.scale.x = sphere.scale.y = sphere.scale.z = 2.0 * float(radius)
        markers.markers.append(sphere)
    return markers


def roadmap_markers(vertex_positions, path_positions, frame_id='base'):
    """visualization_msgs/MarkerArray of a roadmap: its vertices (gripper positions (N,3)) as points and the
    planned gripper path (M,3) as a line strip."""
    markers = path_markers('plan', path_positions, (0.1, 0.8, 0.8), frame_id)
    points = _marker('roadmap', 1, 'POINTS', (0.5, 0.5, 0.5, 0.8), frame_id)
    points.scale.x = points.scale.y = 0.01
    points.points = array_to_points(vertex_positions)
    markers.markers.append(points)
    return markers


def subgoal_policy_to_msg(policy, info=None):
    """SubgoalPolicy message of a subgoal_learning.SubgoalPolicy (mu_g = W phi(s), eq. 4.12)."""
    from manip_learning_msgs.msg import SubgoalPolicy
    info = info or {}
    msg = SubgoalPolicy(task=policy.task.name, subgoal_names=[p.subgoal for p in policy.task.primitives],
                        feature_names=policy.feature_names(), weights=policy.W.ravel().tolist(),
                        subgoal_std=np.asarray(policy.sigma, dtype=float).tolist(),
                        kernel_centres=[] if policy.centres is None else policy.centres.ravel().tolist(),
                        kernel_bandwidth=0.0 if policy.centres is None else policy.bandwidth,
                        train_error=float(np.mean(info.get('train_rmse', [np.nan]))),
                        test_error=float(np.mean(info.get('test_rmse', [np.nan]))),
                        n_training_states=int(info.get('n_states', 0)))
    return msg


def msg_to_subgoal_policy(msg):
    """subgoal_learning.SubgoalPolicy of a SubgoalPolicy message; ValueError if it does not fit its task."""
    from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy
    n, m = len(msg.subgoal_names), len(msg.feature_names)
    weights = finite_array(msg.weights, 'policy weights')
    if weights.size != n * m:
        raise ValueError(f'policy has {weights.size} weights for {n} subgoals x {m} features')
    centres = None
    if msg.kernel_bandwidth != 0.0:
        centres = finite_array(msg.kernel_centres, 'kernel centres')
        if centres.size != 5 * m:
            raise ValueError(f'policy has {centres.size} kernel centre values for {m} kernels x 5 pose features')
        centres = centres.reshape(m, 5)
    return SubgoalPolicy(msg.task, weights.reshape(n, m), finite_array(msg.subgoal_std, 'subgoal std'), centres,
                         msg.kernel_bandwidth if centres is not None else None)
