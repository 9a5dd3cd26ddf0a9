"""Cartesian hand paths to Baxter joint trajectories (thesis section 2.4.3: the generated hand movement
controls the gripper), and the finger gap to gripper-opening mapping.

The gripper keeps a fixed orientation during the movement ("we assumed the robot gripper would have a
fixed orientation", section 2.3.1): pointing down by default. Every sample is solved by damped least
squares IK seeded with the previous solution, so the joint path is continuous; a sample that is not
reachable, or a joint step that would exceed the URDF velocity limits, is reported as a failure.
"""
import numpy as np

from manip_learning_ros.robot.joint_interface import GRIPPER_STROKE
from manip_learning_ros.robot.kinematics import GRIPPER_DOWN
GRIPPER_MAX_OPENING = 2 * GRIPPER_STROKE  # m between the fingers when fully open


class PathNotExecutable(ValueError):
    """A Cartesian path that cannot become a joint trajectory, with the reason."""


def cartesian_to_joint_path(arm, positions, q0, orientation=GRIPPER_DOWN, tol=2e-3, limit_margin=0.05):
    """Joint positions (N,7) reaching each gripper position (N,3) with a fixed orientation, every joint
    limit_margin rad inside its limits (the trajectory's interpolation must not touch a limit)."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3 or not np.all(np.isfinite(positions)):
        raise PathNotExecutable('path must be finite positions of shape (N, 3)')
    q = arm.check_configuration(q0)
    out = np.empty((len(positions), arm.dof))
    for i, p in enumerate(positions):
        result = arm.ik(p, orientation, q0=q, tol=tol * 0.1, rot_tol=0.01, restarts=2 if i else 20,
                        limit_margin=limit_margin)
        if not result.success:
            raise PathNotExecutable(f'sample {i} at {np.round(p, 3).tolist()} not reachable: {result.reason}')
        if i and np.max(np.abs(result.q - q)) > 0.5:
            raise PathNotExecutable(f'sample {i}: IK jumped to another arm configuration')
        q = out[i] = result.q
    return out


def check_joint_velocities(arm, times, joint_path, margin=0.9):
    """Raise PathNotExecutable if a step between samples needs more than margin x the velocity limit."""
    speed = np.abs(np.diff(joint_path, axis=0)) / np.diff(times)[:, None]
    ratio = speed / (margin * arm.velocity_limits)
    if np.any(ratio > 1.0):
        i, j = np.unravel_index(np.argmax(ratio), ratio.shape)
        raise PathNotExecutable(f'{arm.joint_names[j]} would move at {speed[i, j]:.2f} rad/s at t={times[i]:.2f} s '
                                f'(limit {arm.velocity_limits[j]:.2f}): give the movement more time')


def gap_to_gripper_percent(gap, gap_range=None, object_width=0.0):
    """Finger gap (m) to the Baxter electric gripper opening in percent (0 closed, 100 fully open).

    gap_range=(closed, open): the demonstration's own grasping and open-hand gaps (HandSkill.grasp_gap,
    open_gap) or a declared hand size; `closed` maps to the object's width (object_width, m: the fingers
    stop at the object, 0 closes fully), `open` to fully open, linearly in between. Without it the gap is
    taken as the distance between the gripper fingers (a human hand's 90-160 mm exceed the gripper's
    42 mm). Returns (percent (N,), warning or ''): the warning reports samples clipped at 0 or 100 %
    (saturation) or a range without contrast.
    """
    gap = np.asarray(gap, dtype=float)
    floor = 100.0 * float(object_width) / GRIPPER_MAX_OPENING
    if not 0.0 <= floor <= 100.0:
        raise ValueError(f'object width {object_width} m is outside the gripper range 0..{GRIPPER_MAX_OPENING} m')
    if gap_range is None:
        raw = 100.0 * gap / GRIPPER_MAX_OPENING
    else:
        closed, opened = (float(v) for v in gap_range)
        if not opened > closed:
            percent = np.full(gap.shape, 100.0)
            return percent, (f'finger gap range without contrast (closed {1000 * closed:.0f} mm >= open '
                             f'{1000 * opened:.0f} mm): the gripper stays open')
        raw = floor + (100.0 - floor) * (gap - closed) / (opened - closed)
    clipped = (raw < -1e-9) | (raw > 100.0 + 1e-9)
    warning = (f'gripper saturated in {clipped.mean():.0%} of the samples (finger gap '
               f'{1000 * gap.min():.0f}-{1000 * gap.max():.0f} mm, gripper opening {1000 * GRIPPER_MAX_OPENING:.0f} mm'
               f'{"" if gap_range is None else ", mapped range %.0f-%.0f mm" % tuple(1000 * np.asarray(gap_range))})'
               if np.any(clipped) else '')
    return np.clip(raw, 0.0, 100.0), warning


def execution_duration(y, velocity_limits, nominal=6.0, safety=0.8):
    """Duration [s] for executing y (T+1, d) on T equal time steps: the nominal duration (the ProMP
    imitation's, 6 s in the node config), stretched when a step would need more than `safety` x the
    joint velocity limits (the simulator / robot rejects faster goals)."""
    y = np.asarray(y, dtype=float)
    vmax = np.asarray(velocity_limits, dtype=float)
    if y.ndim != 2 or y.shape[0] < 2 or vmax.shape != (y.shape[1],) or np.any(vmax <= 0):
        raise ValueError('need y (T+1, d) with T >= 1 and d positive velocity limits')
    if not (np.all(np.isfinite(y)) and nominal > 0 and 0 < safety <= 1):
        raise ValueError('y must be finite, nominal > 0 and safety in (0, 1]')
    T = y.shape[0] - 1
    needed = T * float(np.max(np.abs(np.diff(y, axis=0)) / (safety * vmax)))
    return max(float(nominal), needed)


def execution_timing(arm, y, nominal=6.0, safety=0.5):
    """(times, velocities) to execute y (T+1, d) on T equal steps within the velocity limits: the duration
    of execution_duration and finite-difference knot velocities, zero at both ends and at a joint limit,
    so the robot's cubic Hermite interpolation neither exceeds the limits nor overshoots a joint limit."""
    times = np.linspace(0.0, execution_duration(y, arm.velocity_limits, nominal, safety), len(y))
    velocities = np.gradient(y, times, axis=0)
    velocities[[0, -1]] = 0.0
    velocities[(y - arm.lower < 1e-3) | (arm.upper - y < 1e-3)] = 0.0
    return times, velocities


def gripper_changes(times, openings, resolution=1.0):
    """The gripper schedule of a generated movement: (times (g,) s, openings (g,) %) of its first sample and of
    every sample whose opening differs by more than `resolution` % from the last one kept (the goal's
    gripper_times / gripper_positions)."""
    kept = [0]
    for k in range(1, len(openings)):
        if abs(openings[k] - openings[kept[-1]]) > resolution:
            kept.append(k)
    return np.asarray(times, dtype=float)[kept], np.asarray(openings, dtype=float)[kept]


def lead_in_time(arm, q_now, q_start, speed_fraction=0.3, minimum=2.0):
    """Time (s) to move from the current configuration to a trajectory's first point at speed_fraction of
    the velocity limits, so a trajectory can start wherever the arm is."""
    return max(minimum, float(np.max(np.abs(np.asarray(q_start) - q_now) / (speed_fraction * arm.velocity_limits))))
