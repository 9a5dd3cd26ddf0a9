"""Operator feedback trajectories y_bar for coactive learning (thesis section 3.4.3, Fig. 3.6a).

A person at the robot corrects the last adapted trajectory y: by a kinesthetic recording (resampled onto
y's T+1 steps), or by nudging it, i.e. displacing the gripper path and solving IK for the displaced poses
(gripper orientation kept).  bump_trajectory displaces by one offset times a smooth bump around one
waypoint.  nudge gives the named preferences "around" (lateral, horizontally away from the nearest
obstacle on the side where y passes it closest) and "above" (vertical): every waypoint is moved along
that one direction by the smallest amount that puts it `margin` outside every obstacle sphere
("above") or, for "around", `margin` outside the vertical cylinder of the sphere's radius wherever
the waypoint is within the sphere's height band.  Before that, the other side's deviation of y is undone:
for "around" waypoints that pass over the obstacle are lowered to at most half a radius above its centre
(beside it, not over it), for "above" waypoints that pass beside it (across the motion, start to goal,
outside the footprint; a path crossing the footprint off-centre stays) are moved sideways onto its centre
line, never beyond it (over it, not diagonally beside and above it, also when y went around, up to
BESIDE_BAND = 6 cm outside its cylinder + margin: the MPC keeps the fingers out of the obstacle, so its
gripper point passes 4-6 cm outside the cylinder, and with the band at 0 such a path got an 'above'
feedback equal to y, e(i) = 0, measured in evidence_ch3's knife; a feedback that kept y's sideways detour
would teach a diagonal direction whose horizontal part flips sign between updates).  The "around"
displacement profile is smoothed (running maximum under a Gaussian of width_fraction * T steps) so the
correction is smooth and covers the whole stretch near the obstacle, and it is tapered linearly to zero
over the first / last width_fraction * T / 2 steps (start and end of y unchanged); the "above" lift is
the shortest way over what the waypoints need (taut_lift: from the start straight up to where the path
clears the obstacle and from there to the goal; the smoothed plateau climbed in walls, and a 30 cm box's
feedback was 2.46x the imitation's length, evidence_ch3).  For either preference a step of y longer than
JUMP is first spread over its neighbours (smooth_timing).
The feedback is thus the smallest correction of y toward the preferred side that clears the obstacles,
which is what co-active learning needs (f*(y_bar) > f*(y), Sec. 3.4.3).

Joint-space choice: the IK of a displaced waypoint is seeded with y(t) plus the joint correction of the
previous waypoint and never restarted from random postures (if the orientation of y cannot be kept
from that seed, only the position is solved), so the feedback keeps y's redundancy resolution (elbow/wrist posture) and differs
from y only by what the Cartesian displacement needs.  Seeding with the previous feedback waypoint alone
lets the 7-DOF posture drift along the path; the drift then shows up in the imitation features
phi_D (Eq. 3.22) and co-active learning lowers w_D for joints the user never meant to correct.
"""
import numpy as np

from manip_learning_ros.adaptation import path_quality
from manip_learning_ros.adaptation.reward_features import left_of_motion

PREFERENCES = ('around', 'above')
JUMP = 0.03   # m: a longer gripper step of y is spread over its neighbours before nudging (smooth_timing)
BESIDE_BAND = 0.06   # m outside the obstacle's cylinder + margin where 'above' still undoes a detour beside it


def bump_trajectory(arm, y, t_star, offset, width):
    """y (T+1, d) with its gripper path displaced by offset (3,) x a Gaussian bump centred at step t_star
    with standard deviation `width` steps, zero at both ends; IK per step (seeded with y)."""
    y = np.asarray(y, dtype=float)
    bump = _bump_profile(y.shape[0], t_star, width)
    return displace(arm, y, bump[:, None] * np.asarray(offset, dtype=float)[None, :])


def displace(arm, y, displacement):
    """y (T+1, d) with its gripper path moved by displacement (T+1, 3); IK per moved step, orientation of
    y kept where reachable, seeded with y(t) + the previous step's joint correction (module docstring)."""
    y = np.asarray(y, dtype=float)
    displacement = np.asarray(displacement, dtype=float)
    if displacement.shape != (y.shape[0], 3) or not np.all(np.isfinite(displacement)):
        raise ValueError(f'displacement must be finite with shape {(y.shape[0], 3)}')
    y_bar = y.copy()
    correction = np.zeros(y.shape[1])
    for t in np.nonzero(np.linalg.norm(displacement, axis=1) > 1e-6)[0]:
        p, R = arm.fk(y[t])
        seed = np.clip(y[t] + correction, arm.lower, arm.upper)
        result = arm.ik(p + displacement[t], R, q0=seed, restarts=0, max_iter=400)
        if not result.success:   # keep the posture branch: position only rather than a random restart
            result = arm.ik(p + displacement[t], None, q0=seed, restarts=0, max_iter=400)
        if not result.success:
            raise ValueError(f'nudged waypoint {t} is not reachable: {result.reason}')
        y_bar[t] = result.q
        correction = y_bar[t] - y[t]
    return y_bar


def _bump_profile(n, t_star, width):
    """Gaussian bump over n steps, max 1, exactly zero at the first and last step."""
    steps = np.arange(n)
    bump = np.exp(-0.5 * ((steps - t_star) / float(width)) ** 2)
    bump -= bump[0] + (bump[-1] - bump[0]) * steps / steps[-1]
    return np.clip(bump / max(bump.max(), 1e-12), 0.0, 1.0)


def nearest_approach(positions, obstacles):
    """(t*, k, obstacles (K, 4)): the step t* at which the gripper path positions (N, 3) comes closest to the
    surface of an obstacle sphere, and that obstacle's index k (the obstacle nudge and the passages pass)."""
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    if not len(obstacles):
        raise ValueError('the trajectory has no obstacle to prefer a side of')
    if obstacles.shape[1] != 4 or not np.all(np.isfinite(obstacles)) or np.any(obstacles[:, 3] <= 0):
        raise ValueError('obstacles must be finite rows [x, y, z, radius] with radius > 0')
    dist = np.linalg.norm(positions[:, None, :] - obstacles[None, :, :3], axis=2) - obstacles[None, :, 3]
    t_star, k = np.unravel_index(np.argmin(dist), dist.shape)
    return int(t_star), int(k), obstacles


def preferred_direction(positions, t_star, obstacle, prefer, side=None):
    """Unit direction of the preferred side: +z ('above') or, for 'around', horizontal and across the
    motion at the closest approach, toward the side where y passes the obstacle (side +1: to the left of
    the motion, -1: to the right, None: where y passes it)."""
    if prefer not in PREFERENCES:
        raise ValueError(f'preference must be one of {PREFERENCES}, got {prefer!r}')
    if prefer == 'above':
        return np.array([0.0, 0.0, 1.0])
    left = left_of_motion(positions, t_star)   # the direction of reward_features' signed side feature
    if side is None:
        side = 1 if np.dot(positions[t_star, :2] - obstacle[:2], left) >= 0.0 else -1   # where y passes it
    return np.r_[left if side >= 0 else -left, 0.0]   # straight over the centre: to the left


def clearing_step(p, u, obstacle, margin, prefer='above'):
    """Smallest s >= 0 with ||p + s u - O|| >= d + margin (u unit vector; 'above': u = +z).  'around':
    beside the obstacle, i.e. the horizontal distance >= d + margin wherever p is within the
    obstacle's height band |p_z - O_z| < d + margin (a vertical cylinder), at an unchanged height."""
    rel = p - obstacle[:3]
    if prefer == 'around':
        if abs(rel[2]) >= obstacle[3] + margin:
            return 0.0
        rel, u = np.r_[rel[:2], 0.0], np.r_[u[:2], 0.0]
    b, c = np.dot(rel, u), np.dot(rel, rel) - (obstacle[3] + margin) ** 2
    if c >= 0:   # already outside
        return 0.0
    disc = b * b - c
    return float(max(0.0, -b + np.sqrt(max(disc, 0.0))))


def gripper_lift(arm, y, positions, moved, obstacles, margin):
    """Lift (N,) of the points `moved` that puts the gripper's rigid body spheres (hand, gripper base, fingers,
    gripper point of kinematics.BODY_SPHERES, as placed around E(y) = positions by y's posture) `margin` over
    the obstacle spheres (K, 4)."""
    rigid = [i for i, label in enumerate(arm.body_labels) if label not in ('elbow', 'forearm', 'wrist')]
    reach = obstacles[:, 3][None, :] + arm.body_radii[rigid][:, None] + margin   # (n, K)
    lift = np.zeros(len(y))
    for t, q in enumerate(y):
        points = arm.body_points(q)[rigid] - positions[t] + moved[t]   # (n, 3)
        h = np.linalg.norm(points[:, None, :2] - obstacles[None, :, :2], axis=2)
        over = h < reach
        if np.any(over):
            top = obstacles[None, :, 2] + np.sqrt(np.where(over, reach ** 2 - h ** 2, 0.0)) - points[:, None, 2]
            lift[t] = max(0.0, float(np.max(np.where(over, top, 0.0))))
    return lift


def nudge(arm, y, obstacles, prefer, margin=0.05, width_fraction=0.12, side=None, positions=None, body_margin=None,
          ceiling=None):
    """Feedback "pass <prefer> the nearest obstacle" for the adapted trajectory y (T+1, d): the smallest
    smooth displacement along the preferred direction that clears the obstacles by `margin`.  side: for
    'around', +1 / -1 passes it on the left / right of the motion (default: the side where y passes it);
    positions: E(y) if already computed; body_margin: for 'above', also lift the gripper's rigid body spheres
    (its fingers, hand) that much over the obstacles (gripper_lift); ceiling (T+1,): the largest displacement
    at each step where the obstacles need less (taut_lift, also for 'around'; passages' candidates)."""
    y = np.asarray(y, dtype=float)
    positions = arm.fk_positions(y) if positions is None else positions
    original, y, positions = y, *smooth_timing(arm, y, positions, width_fraction)
    t_star, k, obs = nearest_approach(positions, obstacles)
    obstacle = obs[k]
    u = preferred_direction(positions, t_star, obstacle, prefer, side)
    # first undo the other side's deviation: "around" lowers waypoints that pass over the obstacle to at most
    # half a radius above its centre, "above" moves waypoints that pass beside it over its centre line
    if prefer == 'around':
        back = np.array([0.0, 0.0, 1.0])
    else:   # across the whole motion (start to goal), toward where y passes the obstacle
        chord = positions[-1, :2] - positions[0, :2]
        across = np.array([-chord[1], chord[0]]) / max(np.linalg.norm(chord), 1e-12)
        back = np.r_[across if np.dot(positions[t_star, :2] - obstacle[:2], across) >= 0 else -across, 0.0]
    undo = np.zeros(len(y))
    band = BESIDE_BAND if prefer == 'above' else 0.0
    for o in obs:
        near = (np.linalg.norm(positions[:, :2] - o[:2], axis=1) < o[3] + margin + band) & \
               (positions[:, 2] < o[2] + o[3] + margin)
        if prefer == 'around':
            excess = positions[:, 2] - (o[2] + 0.5 * o[3])
        else:   # beside: across the motion outside the footprint (a path crossing it off-centre stays)
            excess = (positions - o[:3]) @ back
            near &= excess >= o[3]
        undo = np.maximum(undo, np.where(near, excess, 0.0))
    n = len(y)
    kernel = np.exp(-0.5 * ((np.arange(n)[:, None] - np.arange(n)[None, :]) / (width_fraction * (n - 1))) ** 2)
    steps = np.arange(n)
    ramp = max(1.0, 0.5 * width_fraction * (n - 1))
    taper = np.minimum(1.0, np.minimum(steps, steps[-1] - steps) / ramp)   # zero at t = 0 and t = T
    undo = np.max(kernel * np.clip(undo, 0.0, None)[None, :], axis=1) * taper    # smooth envelope
    if prefer == 'above':   # never past the centre line: the envelope alone moved neighbours 7 cm beyond it
        undo = np.minimum(undo, np.clip(np.min([(positions - o[:3]) @ back for o in obs], axis=0), 0.0, None))
    moved = positions - undo[:, None] * back[None, :]
    need = np.array([max(clearing_step(p, u, o, margin, prefer) for o in obs) for p in moved])
    if prefer == 'above' and body_margin is not None:
        need = np.maximum(need, gripper_lift(arm, y, positions, moved, obs, body_margin))
    if not np.any(need > 0) and not np.any(undo > 0):
        return original.copy()
    if prefer == 'above' or ceiling is not None:
        amount = taut_lift(moved, need, u, ceiling)
    else:
        amount = np.max(kernel * need[None, :], axis=1) * taper            # smooth envelope >= need
    return displace(arm, y, amount[:, None] * u[None, :] - undo[:, None] * back[None, :])


def smooth_timing(arm, y, positions, width_fraction=0.12):
    """(y, E(y)) with every gripper step longer than JUMP spread over its neighbours (the excess under a
    Gaussian of width_fraction * T / 4 steps, the path's length kept), y re-sampled along its joint-space
    polyline at the new arc lengths; y itself if no step is longer.  A path that crossed an object in one
    step (28 cm at step 105 of evidence_ch3's knife learning situation) had no waypoint over it to lift."""
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    excess = np.maximum(steps - JUMP, 0.0)
    if not np.any(excess > 0):
        return y, positions
    n = len(steps)
    kernel = np.exp(-0.5 * ((np.arange(n)[:, None] - np.arange(n)[None, :]) / max(1.0, 0.25 * width_fraction * n)) ** 2)
    spread = (kernel / kernel.sum(axis=0)[None, :]) @ excess   # each excess spread with total kept
    s, target = np.r_[0.0, np.cumsum(steps)], np.r_[0.0, np.cumsum(steps - excess + spread)]
    target *= s[-1] / target[-1]
    k = np.clip(np.searchsorted(s, target, side='right') - 1, 0, n - 1)
    f = np.clip((target - s[k]) / np.maximum(steps[k], 1e-12), 0.0, 1.0)[:, None]
    timed = y[k] + f * (y[k + 1] - y[k])
    timed[[0, -1]] = y[[0, -1]]
    return timed, arm.fk_positions(timed)


def taut_lift(positions, need, u, ceiling=None):
    """Displacement (N,) along the unit direction u (3,) of the path positions (N, 3) that moves every point at
    least need (N,) along u on the shortest way (path_quality.taut_heights over the horizontal arc length: a
    taut string from the start past the obstacle to the goal), never moving a point back, and at most ceiling
    (N,, default no bound) where the need is less (module docstring)."""
    height = positions @ u
    return path_quality.taut_heights(path_quality.horizontal_arc_length(positions), height, need, ceiling) - height


def resample(times, positions, n_steps):
    """A recorded trajectory (times (N,), positions (N, d)) on n_steps + 1 time-normalised samples."""
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or len(times) != len(positions) or len(times) < 2:
        raise ValueError('recording needs times (N,) and positions (N, d) with N >= 2')
    if np.any(np.diff(times) <= 0) or not np.all(np.isfinite(positions)):
        raise ValueError('recording times must increase and positions be finite')
    phase = (times - times[0]) / (times[-1] - times[0])
    grid = np.linspace(0.0, 1.0, n_steps + 1)
    return np.stack([np.interp(grid, phase, positions[:, j]) for j in range(positions.shape[1])], axis=1)


def moving_part(times, positions, threshold=0.01):
    """The part of a kinesthetic recording between the first and last sample that moved (rad)."""
    moved = np.nonzero(np.max(np.abs(positions - positions[0]), axis=1) > threshold)[0]
    if not len(moved):
        raise ValueError('the arm did not move during the recording')
    end_moved = np.nonzero(np.max(np.abs(positions - positions[-1]), axis=1) > threshold)[0]
    first, last = max(moved[0] - 1, 0), min(end_moved[-1] + 1, len(times) - 1)
    return times[first:last + 1], positions[first:last + 1]
