"""Operator feedback trajectories y_bar for coactive learning (thesis section 3.4.3, Fig. 3.6a).

A person at the robot corrects the last adapted trajectory y: by a kinesthetic recording (resampled onto
y's T+1 steps), or by nudging it, i.e. displacing the gripper path by a smooth bump around one waypoint and
solving IK for the displaced poses (seeded with y, gripper orientation kept). The named preferences
"around" (lateral, away from the nearest obstacle) and "above" (vertical) choose the waypoint of closest
approach to the nearest obstacle and the offset that puts the gripper `margin` outside the obstacle on that
side; start and end of y are unchanged.
"""
import numpy as np

PREFERENCES = ('around', 'above')


def bump_trajectory(arm, y, t_star, offset, width):
    """y (T+1, d) with its gripper path displaced by offset (3,) x a Gaussian bump centred at step t_star
    with standard deviation `width` steps, zero at both ends; IK per step (seeded with y)."""
    y = np.asarray(y, dtype=float)
    steps = np.arange(y.shape[0])
    bump = np.exp(-0.5 * ((steps - t_star) / float(width)) ** 2)
    bump -= bump[0] + (bump[-1] - bump[0]) * steps / steps[-1]  # exactly zero at t = 0 and t = T
    bump = np.clip(bump / max(bump.max(), 1e-12), 0.0, 1.0)
    y_bar = y.copy()
    for t in np.nonzero(bump > 1e-4)[0]:
        p, R = arm.fk(y[t])
        result = arm.ik(p + bump[t] * np.asarray(offset, dtype=float), R, q0=y_bar[t - 1] if t else y[t],
                        restarts=4)
        if not result.success:
            raise ValueError(f'nudged waypoint {t} is not reachable: {result.reason}')
        y_bar[t] = result.q
    return y_bar


def preference_offset(positions, obstacles, prefer, margin=0.05):
    """(t_star, offset (3,)) that moves the closest approach to the nearest obstacle to its `prefer` side."""
    if prefer not in PREFERENCES:
        raise ValueError(f'preference must be one of {PREFERENCES}, got {prefer!r}')
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    if not len(obstacles):
        raise ValueError('the trajectory has no obstacle to prefer a side of')
    dist = np.linalg.norm(positions[:, None, :] - obstacles[None, :, :3], axis=2) - obstacles[None, :, 3]
    t_star, k = np.unravel_index(np.argmin(dist), dist.shape)
    centre, radius = obstacles[k, :3], obstacles[k, 3]
    p = positions[t_star]
    if prefer == 'above':
        target = np.array([p[0], p[1], centre[2] + radius + margin])
    else:
        lateral = p[:2] - centre[:2]
        if np.linalg.norm(lateral) < 1e-6:  # straight over the centre: go to the side away from the path's bend
            heading = positions[-1, :2] - positions[0, :2]
            lateral = np.array([-heading[1], heading[0]])
        lateral /= np.linalg.norm(lateral)
        target = np.r_[centre[:2] + lateral * (radius + margin), min(p[2], centre[2] + 0.5 * radius)]
    return int(t_star), target - p


def nudge(arm, y, obstacles, prefer, margin=0.05, width_fraction=0.12):
    """Feedback "pass <prefer> the nearest obstacle" for the adapted trajectory y (T+1, d)."""
    t_star, offset = preference_offset(arm.fk_positions(y), obstacles, prefer, margin)
    return bump_trajectory(arm, y, t_star, offset, width_fraction * (len(y) - 1))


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
