"""Quality of an adapted movement measured on its whole gripper path (what an operator judges, Sec. 3.5.2).

All functions take gripper paths as (N, 3) arrays in the base frame (E(y) of the MPC, metres).

* length_ratio: arc length of the adapted path over the imitation's.
* progress: the arc-length coordinate along the imitation E(y_D) of each adapted point's nearest point
  on the imitation polyline.  A path that moves on along the imitation without loops or backtracking has
  a non-decreasing progress; backtracks counts the stretches where progress falls by more than `tol`
  (a loop, a doubling back) between its running maximum and a later point.
* deviation: distance of each adapted point to the imitation polyline.  Where an obstacle requires a
  detour the deviation rises; excess_deviation reports the largest deviation at points whose nearest
  imitation point is farther than `reach` from every obstacle surface (there nothing requires a
  detour, the path should be back on the imitation).
* deviation_where_free: the largest deviation at points whose nearest imitation point lies where the
  imitation itself needs no detour (a boolean per imitation sample, e.g. its whole arm `reach` clear of
  the object): the deviation beyond the object's extent for the arm, not only for the gripper point.
* passage_side: which side a path takes, judged from the whole passage over the obstacle's extent:
  the points whose horizontal distance to the obstacle's centre is within its radius cross its
  footprint; if the path has none (it passes beside the obstacle's vertical cylinder) the side is
  'around'; if all of them are higher than the centre (over the obstacle: a collision-free path there
  passes over its upper half) the side is 'above'; otherwise (at the centre's height or below, i.e.
  through or under it) 'through'.  A path hugging a sphere's upper half is 'above' although its
  points near the footprint's rim are lower than the sphere's top.
"""
import numpy as np
from scipy import optimize


def path_length(P):
    """Arc length of a polyline (N, 3)."""
    P = np.asarray(P, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))


def length_ratio(P, P_D):
    """Arc length of P over the arc length of the imitation P_D."""
    return path_length(P) / max(path_length(P_D), 1e-12)


def _project(P, P_D):
    """(arc-length coordinate, distance) of each point of P to its nearest point on the polyline P_D."""
    P, P_D = np.asarray(P, dtype=float), np.asarray(P_D, dtype=float)
    a, seg = P_D[:-1], np.diff(P_D, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    cum = np.r_[0.0, np.cumsum(seg_len)]
    rel = P[:, None, :] - a[None, :, :]
    u = np.clip(np.einsum('nkj,kj->nk', rel, seg) / np.maximum(seg_len ** 2, 1e-18)[None, :], 0.0, 1.0)
    closest = a[None, :, :] + u[:, :, None] * seg[None, :, :]
    dist = np.linalg.norm(P[:, None, :] - closest, axis=2)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(P))
    return cum[k] + u[rows, k] * seg_len[k], dist[rows, k]


def progress(P, P_D):
    """Arc-length coordinate along the imitation of each point of P (module docstring)."""
    return _project(P, P_D)[0]


def deviation(P, P_D):
    """Distance of each point of P to the imitation polyline P_D."""
    return _project(P, P_D)[1]


def backtracks(P, P_D, tol=0.01):
    """Number of stretches where the progress along the imitation falls more than tol below its running max."""
    s = progress(P, P_D)
    count, peak, inside = 0, -np.inf, False
    for v in s:
        if v >= peak:
            peak, inside = v, False
        elif peak - v > tol and not inside:
            count, inside = count + 1, True
    return count


def excess_deviation(P, P_D, obstacles, reach=0.05):
    """Largest deviation from the imitation at points whose nearest imitation point is farther than
    `reach` from every obstacle sphere's surface (nothing there requires a detour); 0 if there are none."""
    s, dist = _project(P, P_D)
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P_D, axis=0), axis=1))]
    foot = np.stack([np.interp(s, cum, P_D[:, j]) for j in range(3)], axis=1)
    if len(obstacles):
        near = np.min(np.linalg.norm(foot[:, None, :] - obstacles[None, :, :3], axis=2) - obstacles[None, :, 3],
                      axis=1) <= reach
    else:
        near = np.zeros(len(P), dtype=bool)
    return float(np.max(dist[~near])) if np.any(~near) else 0.0


def deviation_where_free(P, P_D, free):
    """Largest deviation from the imitation P_D (N_D, 3) at points of P whose nearest imitation point lies
    on a segment with both ends `free` (N_D bools: the imitation needs no detour there); 0 if none."""
    free = np.asarray(free, dtype=bool).reshape(-1)
    P_D = np.asarray(P_D, dtype=float)
    if free.shape != (len(P_D),):
        raise ValueError(f'free must have one entry per imitation point ({len(P_D)}), got {free.shape}')
    s, dist = _project(P, P_D)
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P_D, axis=0), axis=1))]
    k = np.clip(np.searchsorted(cum, s, side='right') - 1, 0, len(P_D) - 2)
    ok = free[k] & free[k + 1]
    return float(np.max(dist[ok])) if np.any(ok) else 0.0


def horizontal_arc_length(P):
    """Arc length (N,) along the top view of the path P (N, 3) from its first point."""
    P = np.asarray(P, dtype=float)
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1))]


def taut_heights(s, height, lift, ceiling=None):
    """Heights (N,) of the shortest way from the first to the last point of a path given by its arc length s
    (N,, non-decreasing) and height (N,) that passes at least lift (N,, >= 0) over every point and at most
    ceiling (N,, inf: no bound) over it, the ends kept: a taut string over what the lift needs, in the
    corridor the ceiling leaves (L-BFGS-B on the polyline's length; without a ceiling the upper concave hull
    of the lifted points)."""
    s, height, lift = (np.asarray(a, dtype=float) for a in (s, height, lift))
    low = height + np.maximum(lift, 0.0)
    high = np.full(len(s), np.inf) if ceiling is None else height + np.maximum(np.asarray(ceiling, dtype=float), lift)
    low[[0, -1]] = high[[0, -1]] = height[[0, -1]]
    ds = np.diff(s)

    def length(z):
        dz = np.diff(z)
        seg = np.sqrt(ds ** 2 + dz ** 2 + 1e-10)
        grad = dz / seg
        return float(np.sum(seg)), np.r_[0.0, grad] - np.r_[grad, 0.0]

    bounds = [(a, None if not np.isfinite(b) else b) for a, b in zip(low, high)]
    z = optimize.minimize(length, low, jac=True, bounds=bounds, method='L-BFGS-B',
                          options={'maxiter': 5000, 'ftol': 1e-10, 'gtol': 1e-7}).x
    return np.clip(z, low, high)


def taut_length_ratio(P_D, lift, ceiling=None):
    """Length of the taut string over the imitation P_D (N, 3) lifted by lift (N,) (taut_heights over its
    horizontal arc length, at most ceiling over it) over the length of P_D: with lift what the gripper needs
    to pass over an object (feedback_trajectories.gripper_lift), the shortest 'above' passage that keeps the
    imitation's top view, a lower bound of what the MPC can reach there (its arm, timing and margins add)."""
    P_D = np.asarray(P_D, dtype=float)
    s = horizontal_arc_length(P_D)
    z = taut_heights(s, P_D[:, 2], lift, ceiling)
    return float(np.sum(np.hypot(np.diff(s), np.diff(z)))) / max(path_length(P_D), 1e-12)


def passage_side(P, obstacle):
    """'above', 'around' or 'through' from the whole passage over the obstacle's extent (module docstring);
    obstacle: one sphere [x, y, z, r] or the spheres (K, 4) of one object (a stack, a grid): 'around' if
    the path crosses none of their footprints, 'above' if it is over every footprint it crosses higher
    than that sphere's centre, else 'through'."""
    P, spheres = np.asarray(P, dtype=float), np.asarray(obstacle, dtype=float).reshape(-1, 4)
    over = [np.linalg.norm(P[:, :2] - s[:2], axis=1) < s[3] for s in spheres]
    if not any(np.any(o) for o in over):
        return 'around'
    return 'above' if all(np.all(P[o, 2] > s[2]) for o, s in zip(over, spheres)) else 'through'


def summary(P, P_D, obstacles, reach=0.05, tol=0.01):
    """Dict of the path measures: length_ratio, backtracks, max_deviation, excess_deviation, goal_error."""
    P, P_D = np.asarray(P, dtype=float), np.asarray(P_D, dtype=float)
    return {'length_ratio': length_ratio(P, P_D), 'backtracks': backtracks(P, P_D, tol),
            'max_deviation_m': float(np.max(deviation(P, P_D))),
            'excess_deviation_m': excess_deviation(P, P_D, obstacles, reach),
            'goal_error_m': float(np.linalg.norm(P[-1] - P_D[-1]))}
