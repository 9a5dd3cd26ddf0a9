"""The Baxter SDK's joint-interface vocabulary, as the simulator speaks it (ROS-free).

Limb and joint names, JointCommand modes (baxter_core_msgs), FollowJointTrajectory error codes
(control_msgs) and the checks every command and goal passes before it reaches the physics: known limb,
known and unique joint names, finite values of the right shape, positions within the URDF limits (rad),
velocities and efforts within the URDF limits (rad/s, N m). Out-of-range input is rejected with a reason
(ValueError), never clamped.
"""
import dataclasses

import numpy as np

LIMBS = ('left', 'right')
ARM_JOINTS = {limb: [f'{limb}_{j}' for j in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2')] for limb in LIMBS}
GRIPPER_JOINTS = {'left': ('l_gripper_l_finger_joint', 'l_gripper_r_finger_joint'),
                  'right': ('r_gripper_l_finger_joint', 'r_gripper_r_finger_joint')}
GRIPPER_STROKE = 0.020833  # m, travel of each finger (URDF limit)
GRIPPER_EFFORT = 20.0  # N, URDF effort of the finger joints
POSITION_MODE, VELOCITY_MODE, TORQUE_MODE, RAW_POSITION_MODE = 1, 2, 3, 4
MODES = {POSITION_MODE: 'POSITION', VELOCITY_MODE: 'VELOCITY', TORQUE_MODE: 'TORQUE',
         RAW_POSITION_MODE: 'RAW_POSITION'}
# control_msgs/FollowJointTrajectoryResult error codes
SUCCESSFUL, INVALID_GOAL, INVALID_JOINTS, OLD_HEADER_TIMESTAMP = 0, -1, -2, -3
PATH_TOLERANCE_VIOLATED, GOAL_TOLERANCE_VIOLATED = -4, -5
# not in control_msgs (whose preempted goals end with SUCCESSFUL): the goal ended before its end, canceled by
# its client, replaced by a newer goal or a JointCommand, cut by a scene reset, or its client left
PREEMPTED = -6


class TrajectoryRejected(ValueError):
    """A trajectory goal that cannot be accepted; `error_code` is the control_msgs code (int < 0)."""

    def __init__(self, error_code, reason):
        super().__init__(reason)
        self.error_code = error_code


def check_limb(limb):
    """Raise ValueError unless `limb` is 'left' or 'right'."""
    if limb not in LIMBS:
        raise ValueError(f'unknown limb {limb!r}; use one of {LIMBS}')


def finite(values, shape, what):
    """`values` as a float array of exactly `shape` (tuple) with only finite entries, else ValueError
    naming `what`."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{what} must be numeric, got {values!r}') from exc
    if arr.shape != shape:
        raise ValueError(f'{what} must have shape {shape}, got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} contains NaN or infinite values')
    return arr


def tolerance(value, k, what):
    """A tolerance (rad) given as one positive number or k positive numbers, as a (k,) array."""
    arr = np.asarray(value, dtype=float)
    arr = np.full(k, float(arr)) if arr.ndim == 0 else arr
    if arr.shape != (k,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f'{what} must be a positive number or {k} positive numbers')
    return arr


@dataclasses.dataclass
class JointLimits:
    """One limb's seven arm joints and their URDF limits: `names` (7,), `lower`/`upper` (7,) rad,
    `velocity` (7,) rad/s, `effort` (7,) N m."""
    limb: str
    names: list
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def select(self, names, error_cls=ValueError):
        """Indices (k,) into the limb's joints of the given joint names (non-empty, unique, of this limb).
        Raises ValueError, or TrajectoryRejected(INVALID_JOINTS) if error_cls is TrajectoryRejected."""
        names = list(names)
        unknown = [n for n in names if n not in self.names]
        msg = None
        if unknown:
            msg = f'unknown joint names for limb {self.limb!r}: {unknown} (joints: {self.names})'
        elif len(set(names)) != len(names) or not names:
            msg = f'joint names must be non-empty and unique, got {names}'
        if msg:
            raise TrajectoryRejected(INVALID_JOINTS, msg) if error_cls is TrajectoryRejected else ValueError(msg)
        return [self.names.index(n) for n in names]

    def check_positions(self, names, values, what):
        """Joint positions (k,) rad for the named joints, finite and within [lower, upper], else ValueError."""
        sel = self.select(names)
        q = finite(values, (len(sel),), what)
        lo, hi = self.lower[sel], self.upper[sel]
        bad = np.where((q < lo) | (q > hi))[0]
        if len(bad):
            k = bad[0]
            raise ValueError(f'{what}: {names[k]} = {q[k]:.4f} rad outside its limits [{lo[k]:.4f}, {hi[k]:.4f}]')
        return q

    def check_command(self, mode, names, command):
        """A JointCommand's (indices (k,), values (k,)): positions in rad (modes 1, 4) within the position
        limits, velocities in rad/s (mode 2) or torques in N m (mode 3) within |limit|. Raises ValueError."""
        if mode not in MODES:
            raise ValueError(f'unknown JointCommand mode {mode!r}; use one of {MODES}')
        names = list(names)
        sel = self.select(names)
        if mode in (POSITION_MODE, RAW_POSITION_MODE):
            return sel, self.check_positions(names, command, 'position command')
        values = finite(command, (len(sel),), f'{MODES[mode].lower()} command')
        limit = (self.velocity if mode == VELOCITY_MODE else self.effort)[sel]
        bad = np.where(np.abs(values) > limit)[0]
        if len(bad):
            k = bad[0]
            unit = 'rad/s' if mode == VELOCITY_MODE else 'N m'
            raise ValueError(f'{MODES[mode].lower()} command: |{names[k]}| = {abs(values[k]):.4f} {unit} '
                             f'exceeds the limit {limit[k]:.4f}')
        return sel, values
