"""FollowJointTrajectory goals for the simulated Baxter: validation, interpolation, tolerances (ROS-free).

A goal is checked before it is accepted (finite values, strictly increasing times, positions and
velocities within the URDF limits on the points, on consecutive-point mean velocities and on the
interpolant) and rejected with a control_msgs error code and a reason (TrajectoryRejected). The current
state is prepended at t=0; with velocities the segments are cubic Hermite polynomials, without them a C2
cubic spline with zero velocity at both ends. While it runs, `Trajectory.verdict` applies the path and goal
tolerances. A goal may carry a gripper schedule (openings at times from its start) that runs in the same time
base as the arm (`Trajectory.gripper_due`): a client that commanded the gripper from the action feedback
was as late as the feedback's latency (0.4-0.9 s on this loaded 2-core machine).
"""
import dataclasses
import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from manip_learning_ros.robot.joint_interface import (GOAL_TOLERANCE_VIOLATED, INVALID_GOAL, OLD_HEADER_TIMESTAMP,
                                                      PATH_TOLERANCE_VIOLATED, SUCCESSFUL, TrajectoryRejected,
                                                      finite, tolerance)

SAMPLE_CHUNK = 240  # trajectory setpoints tabulated per vectorised spline evaluation (1 s at 240 Hz)


@dataclasses.dataclass
class TrajectoryStatus:
    """State of a limb's trajectory goal: `state` pending/active/succeeded/aborted/canceled, control_msgs
    `error_code` and `error_string`, the limb's 7 `joint_names`; feedback: `time` since the goal's start (s),
    `desired`, `actual` and `error` = desired - actual joint positions (7,) rad."""
    goal_id: int
    state: str
    error_code: int
    error_string: str
    joint_names: list
    time: float = 0.0
    desired: np.ndarray = None
    actual: np.ndarray = None
    error: np.ndarray = None

    @property
    def done(self):
        """True once the goal succeeded, aborted or was canceled."""
        return self.state in ('succeeded', 'aborted', 'canceled')


@dataclasses.dataclass
class Tracking:
    """Samples of one executed trajectory: sim `time` (n,) s, `q_desired`/`q_actual` (n, 7) rad and the
    desired/actual gripper positions `gripper_desired`/`gripper_actual` (n, 3) m in `base`."""
    time: np.ndarray
    q_desired: np.ndarray
    q_actual: np.ndarray
    gripper_desired: np.ndarray
    gripper_actual: np.ndarray

    @property
    def gripper_rms_error(self):
        """RMS of the Euclidean distance between desired and actual gripper positions (m)."""
        if len(self.time) == 0:
            return float('nan')
        return float(np.sqrt(np.mean(np.sum((self.gripper_desired - self.gripper_actual) ** 2, axis=1))))

    @property
    def gripper_max_error(self):
        """Largest distance between desired and actual gripper positions (m)."""
        return float(np.max(np.linalg.norm(self.gripper_desired - self.gripper_actual, axis=1)))


class Trajectory:
    """An accepted goal of one limb: knots `times` (m,) s from `start_time` (sim s), `positions` (m, 7) rad
    and optional `velocities` (m, 7) rad/s (the current state prepended), its spline, and the tolerances
    (7,) rad (`path_tolerance` None = unchecked; joints the goal does not name are unchecked) and
    `goal_time_tolerance` s. `joint_names` (7,) name the limb's joints in error messages."""

    def __init__(self, goal_id, joint_names, times, positions, velocities, start_time,
                 path_tolerance, goal_tolerance, goal_time_tolerance, gripper=((), ())):
        self.goal_id, self.joint_names = goal_id, joint_names
        self.gripper_times, self.gripper_openings = gripper
        self._gripper_next = 0
        self.start_time, self.duration = start_time, float(times[-1])
        self.path_tolerance, self.goal_tolerance = path_tolerance, goal_tolerance
        self.goal_time_tolerance = goal_time_tolerance
        self.spline = interpolant(times, positions, velocities)
        self.dspline = self.spline.derivative()
        self.final = positions[-1]
        self._table_start, self._table = 0, None

    def sample_step(self, step, time_step):
        """Desired (q (7,) rad, dq (7,) rad/s) at sim step `step` (time step * time_step - start_time, clamped
        to the trajectory): tabulated SAMPLE_CHUNK steps ahead by one vectorised spline evaluation."""
        k = step - self._table_start
        if self._table is None or not 0 <= k < SAMPLE_CHUNK:
            self._table_start, k = step, 0
            t = np.clip(np.arange(step, step + SAMPLE_CHUNK) * time_step - self.start_time, 0.0, self.duration)
            self._table = (self.spline(t), self.dspline(t))
        return self._table[0][k].copy(), self._table[1][k].copy()

    def gripper_due(self, t_rel):
        """The gripper openings (%) of the schedule that fall due by `t_rel` s since the start and were not yet
        returned, in order (each is returned once)."""
        first = self._gripper_next
        while self._gripper_next < len(self.gripper_times) and self.gripper_times[self._gripper_next] <= t_rel:
            self._gripper_next += 1
        return self.gripper_openings[first:self._gripper_next]

    def verdict(self, t_rel, q, err):
        """Outcome after a physics step at `t_rel` s since the start with measured joints q (7,) rad and
        tracking error err (7,) rad: None while running, else (state, control_msgs code, reason)."""
        names = self.joint_names
        in_path = 0 <= t_rel <= self.duration
        if self.path_tolerance is not None and in_path and np.any(np.abs(err) > self.path_tolerance):
            k = int(np.argmax(np.abs(err) - self.path_tolerance))
            return 'aborted', PATH_TOLERANCE_VIOLATED, (f'{names[k]} error {err[k]:.4f} rad exceeds the path '
                                                        f'tolerance at t={t_rel:.3f} s')
        if t_rel >= self.duration:
            if np.all(np.abs(q - self.final) <= self.goal_tolerance):
                return 'succeeded', SUCCESSFUL, ''
            if t_rel > self.duration + self.goal_time_tolerance:
                k = int(np.argmax(np.abs(q - self.final) - self.goal_tolerance))
                return 'aborted', GOAL_TOLERANCE_VIOLATED, (f'{names[k]} is {q[k] - self.final[k]:.4f} rad from '
                                                            f'the goal {self.goal_time_tolerance:.2f} s after the end')
        return None


def interpolant(times, positions, velocities=None):
    """The trajectory's spline q(t) over knots times (m,) s, positions (m, 7) rad and optional velocities
    (m, 7) rad/s: cubic Hermite with velocities, else a C2 cubic spline clamped to zero end velocities."""
    if velocities is None:
        return CubicSpline(times, positions, axis=0, bc_type='clamped')
    return CubicHermiteSpline(times, positions, velocities, axis=0)


def plan_trajectory(goal_id, limits, names, times, positions, velocities, now, q_now, dq_now, start_time=None,
                    path_tolerance=None, goal_tolerance=0.02, goal_time_tolerance=1.0, gripper=None):
    """Validate a goal for the limb of `limits` (JointLimits) and return its Trajectory.

    names (k,) joint names, times (n,) time_from_start in s, positions (n, k) rad, velocities (n, k) rad/s
    or None; `now` sim time (s), q_now / dq_now the measured state (7,) rad, rad/s; start_time sim time of
    t=0 (None: now); tolerances in rad (scalar or (k,)) and s; gripper None or (times (g,) s from the start,
    non-decreasing within [0, the last point's time], openings (g,) % in [0, 100]). Joints the goal does not
    name hold q_now. Raises TrajectoryRejected with the control_msgs code and the reason.
    """
    sel = limits.select(names, TrajectoryRejected)
    names = list(names)
    try:
        t = finite(times, (np.size(times),), 'times').reshape(-1)
        n = len(t)
        if n == 0:
            raise ValueError('a trajectory needs at least one point')
        pos = finite(positions, (n, len(sel)), 'positions')
        vel = None if velocities is None else finite(velocities, (n, len(sel)), 'velocities')
        path_tol = None if path_tolerance is None else tolerance(path_tolerance, len(sel), 'path_tolerance')
        goal_tol = tolerance(goal_tolerance, len(sel), 'goal_tolerance')
        goal_time_tol = float(goal_time_tolerance)
        if not (math.isfinite(goal_time_tol) and goal_time_tol >= 0):
            raise ValueError('goal_time_tolerance must be finite and >= 0')
        schedule = gripper_schedule(gripper, t[-1])
    except ValueError as exc:
        raise TrajectoryRejected(INVALID_GOAL, str(exc)) from exc
    if t[0] < 0 or np.any(np.diff(t) <= 0) or t[-1] <= 0:
        raise TrajectoryRejected(INVALID_GOAL, f'time_from_start must be >= 0, strictly increasing and end > 0, '
                                               f'got {t.tolist()}')
    start = now if start_time is None else float(start_time)
    if not math.isfinite(start):
        raise TrajectoryRejected(INVALID_GOAL, 'start_time must be finite')
    if start + t[-1] < now:
        raise TrajectoryRejected(OLD_HEADER_TIMESTAMP, f'trajectory ended at {start + t[-1]:.3f} s, before now '
                                                       f'({now:.3f} s)')
    _check_points(limits, sel, names, pos, vel)
    q_now = np.clip(q_now, limits.lower, limits.upper)  # solver noise at a limit
    full = np.tile(q_now, (n, 1))
    full[:, sel] = pos
    full_vel = None
    if vel is not None:
        full_vel = np.zeros((n, 7))
        full_vel[:, sel] = vel
    if t[0] > 0:
        knots_t = np.concatenate([[0.0], t])
        knots_q = np.vstack([q_now, full])
        knots_v = None if full_vel is None else np.vstack([np.where(np.abs(dq_now) < limits.velocity,
                                                                    dq_now, 0.0), full_vel])
    else:
        if np.any(np.abs(full[0] - q_now) > 0.05):
            k = int(np.argmax(np.abs(full[0] - q_now)))
            raise TrajectoryRejected(INVALID_GOAL, f'point 0 at time 0 is {abs(full[0, k] - q_now[k]):.3f} rad '
                                                   f'away from the current {limits.names[k]}')
        knots_t, knots_q, knots_v = t, full, full_vel
    check_interpolant(limits, knots_t, knots_q, knots_v)
    ptol = None if path_tol is None else _expand(path_tol, sel, np.inf)
    return Trajectory(goal_id, limits.names, knots_t, knots_q, knots_v, start, ptol, _expand(goal_tol, sel, np.inf),
                      goal_time_tol, schedule)


def gripper_schedule(gripper, duration):
    """(times (g,) s, openings (g,) %) of a goal's gripper schedule (None: empty) checked against the goal's
    `duration` s; ValueError with the reason."""
    if gripper is None:
        return np.zeros(0), np.zeros(0)
    times, openings = gripper
    g = np.size(times)
    times = finite(times, (g,), 'gripper times').reshape(-1)
    openings = finite(openings, (g,), 'gripper openings (one per gripper time)').reshape(-1)
    if np.any(np.diff(times) < 0) or (g and not 0 <= times[0] <= times[-1] <= duration):
        raise ValueError(f'gripper times must be non-decreasing within [0, {duration:.3f}] s, got {times.tolist()}')
    if np.any((openings < 0) | (openings > 100)):
        raise ValueError(f'gripper openings must be in [0, 100] %, got {openings.tolist()}')
    return times, openings


def _check_points(limits, sel, names, pos, vel):
    """Every point's positions (n, k) rad within the limits and velocities (n, k) rad/s within |limit|."""
    lo, hi, vmax = limits.lower[sel], limits.upper[sel], limits.velocity[sel]
    bad_q = (pos < lo) | (pos > hi)
    bad_v = np.zeros_like(bad_q) if vel is None else np.abs(vel) > vmax
    if not (bad_q.any() or bad_v.any()):
        return
    i = int(np.argmax(bad_q.any(axis=1) | bad_v.any(axis=1)))  # the first bad point, positions first
    if bad_q[i].any():
        k = int(np.argmax(bad_q[i]))
        raise TrajectoryRejected(INVALID_GOAL, f'point {i}: {names[k]} = {pos[i, k]:.4f} rad outside its '
                                               f'limits [{lo[k]:.4f}, {hi[k]:.4f}]')
    k = int(np.argmax(bad_v[i]))
    raise TrajectoryRejected(INVALID_GOAL, f'point {i}: velocity of {names[k]} = {vel[i, k]:.4f} '
                                           f'rad/s exceeds the limit {vmax[k]:.4f}')


def _expand(values, sel, fill):
    out = np.full(7, fill)
    out[sel] = values
    return out


def check_interpolant(limits, t, q, v):
    """Reject (TrajectoryRejected INVALID_GOAL) knots t (m,) s, q (m, 7) rad, v (m, 7) rad/s or None whose
    consecutive-point mean velocities or interpolant leave the velocity (rad/s) or position (rad) limits.

    The interpolant is checked exactly and in O(m): on each cubic segment the velocity peaks at an end or
    where the acceleration is zero, the position at an end or where the velocity is zero (the roots of a
    quadratic). A goal of 1e5 s is checked as fast as one of 1 s.
    """
    names = limits.names
    vmax, lo, hi = limits.velocity, limits.lower, limits.upper
    mean_v = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None]
    seg, k = np.unravel_index(np.argmax(mean_v / vmax), mean_v.shape)
    if mean_v[seg, k] > vmax[k] * (1 + 1e-9):
        raise TrajectoryRejected(INVALID_GOAL, f'segment {seg}->{seg + 1}: {names[k]} needs a mean velocity '
                                               f'of {mean_v[seg, k]:.4f} rad/s > limit {vmax[k]:.4f}')
    ts, qs, vs = segment_extrema(interpolant(t, q, v), t)
    over_v = np.abs(vs) - vmax * (1 + 1e-6)
    if np.any(over_v > 0):
        i, k = np.unravel_index(np.argmax(over_v), over_v.shape)
        raise TrajectoryRejected(INVALID_GOAL, f'interpolated velocity of {names[k]} reaches {abs(vs[i, k]):.4f} '
                                               f'rad/s at t={ts[i, k]:.3f} s > limit {vmax[k]:.4f}')
    over_q = np.maximum(qs - hi, lo - qs)
    if np.any(over_q > 1e-9):
        i, k = np.unravel_index(np.argmax(over_q), over_q.shape)
        raise TrajectoryRejected(INVALID_GOAL, f'interpolated position of {names[k]} reaches {qs[i, k]:.4f} rad '
                                               f'at t={ts[i, k]:.3f} s, outside [{lo[k]:.4f}, {hi[k]:.4f}]')


def segment_extrema(spline, t):
    """Candidate extrema of a piecewise cubic `spline` (scipy PPoly over knots t (m,) s, values (7,)): per
    joint the times (5 (m - 1), 7) s of each segment's start, end, zero acceleration and two zero-velocity
    roots (the start again where one of these leaves the segment), and the positions (rad) and velocities
    (rad/s) there, same shape. Their max / min are the interpolant's exact extrema."""
    c3, c2, c1, c0 = spline.c  # (m - 1, 7) each: q = c3 s^3 + c2 s^2 + c1 s + c0 on s in [0, h]
    h = np.diff(t)[:, None] * np.ones_like(c0)
    with np.errstate(divide='ignore', invalid='ignore'):
        s_acc = -c2 / (3 * c3)  # dq/ds = 3 c3 s^2 + 2 c2 s + c1 peaks here
        disc = c2 ** 2 - 3 * c3 * c1
        root = np.sqrt(np.maximum(disc, 0.0))
        qq = -(c2 + np.where(c2 >= 0, root, -root))
        roots = [np.where(disc >= 0, r, np.nan) for r in (qq / (3 * c3), c1 / qq)]  # stable, also for c3 = 0
        s = np.stack([np.where((x >= 0) & (x <= h), x, 0.0) for x in [np.zeros_like(h), h, s_acc] + roots])
    pos = ((c3 * s + c2) * s + c1) * s + c0
    vel = (3 * c3 * s + 2 * c2) * s + c1
    return (s + t[:-1, None]).reshape(-1, 7), pos.reshape(-1, 7), vel.reshape(-1, 7)
