"""Baxter left-arm kinematics: pinocchio FK/Jacobian, damped-least-squares IK and a casadi FK.

The model is the example-robot-data Baxter URDF reduced to the seven left-arm joints (all other joints
locked at zero). The end effector is the `left_gripper` frame (electric gripper tip), expressed in the
URDF root `base`. The casadi FK (E(y) of thesis eq. 3.10/3.18, used by the MPC adapter) is built from
the same model's joint placements and axes, so it agrees with pinocchio to machine precision.
"""
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from manip_learning_ros.paths import baxter_urdf_path

LEFT_ARM_JOINTS = ['left_s0', 'left_s1', 'left_e0', 'left_e1', 'left_w0', 'left_w1', 'left_w2']
RIGHT_ARM_JOINTS = [name.replace('left_', 'right_') for name in LEFT_ARM_JOINTS]
GRIPPER_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # gripper z axis pointing down
STALL_WINDOW, STALL_RATIO = 20, 0.9  # IK start abandoned: error not 10 % lower after 20 iterations
# Arm links kept out of obstacles by the MPC (thesis Eq. 3.10 extended from the gripper to the arm): spheres
# (label, frame a, frame b, fraction along a -> b, radius m, offset (3,) in frame a's axes) on the elbow, forearm,
# wrist, hand, the gripper's base cylinder and the two open fingers, radii from the URDF's collision shapes
# (0.06 m cylinders for the arm links).  Each open finger (URDF boxes of l_gripper_l/r_finger and its paddle
# tip, finger joint at its open limit 0.0208 m) is three spheres in the gripper-tip frame: two over the paddle
# (x +-10.5 mm, 34 mm beside the axis, 15 mm behind the tip, r 24 mm) and two along the shaft (36.5 mm beside
# the axis, 53 and 90 mm behind the tip, r 20 / 21 mm); with the hand sphere they cover every point of those
# boxes to within 0.6 mm (sampled on an 11^3 grid per box).  The former single finger-tip sphere (3 cm) missed
# the paddles' outer edges 4.4-4.9 cm from E(y): a finger touched the bowl in evidence_ch3 (README).  The
# finger-tip point E(y) is the last sphere (3 cm: what the gripper holds between the fingers).  Frame names
# without the limb.
_FINGER_Y = (('l', 1.0), ('r', -1.0))
BODY_SPHERES = (('elbow', 'e1', 'e1', 0.0, 0.07, (0, 0, 0)), ('forearm', 'w0', 'w0', 0.0, 0.06, (0, 0, 0)),
                ('forearm', 'w0', 'w1', 0.5, 0.06, (0, 0, 0)), ('wrist', 'w1', 'w1', 0.0, 0.06, (0, 0, 0)),
                ('wrist', 'w2', 'w2', 0.0, 0.06, (0, 0, 0)),
                ('hand', 'gripper_base_link', 'gripper_base_link', 0.0, 0.05, (0, 0, 0)),
                ('gripper base', 'gripper_base_link', 'gripper', 0.5, 0.045, (0, 0, 0))) + tuple(
    (f'{side} finger', 'gripper', 'gripper', 0.0, r, (x, sign * y, z)) for side, sign in _FINGER_Y
    for x, y, z, r in ((0.0105, 0.034, -0.015, 0.024), (-0.0105, 0.034, -0.015, 0.024),
                       (0.0, 0.0365, -0.053, 0.02), (0.0, 0.0365, -0.09, 0.021))) + (
    ('gripper', 'gripper', 'gripper', 0.0, 0.03, (0, 0, 0)),)
_AXES = {'JointModelRX': (1.0, 0.0, 0.0), 'JointModelRY': (0.0, 1.0, 0.0), 'JointModelRZ': (0.0, 0.0, 1.0)}


@dataclass
class IKResult:
    """Outcome of an IK query: success flag, joint solution, residual errors and a reason on failure."""

    success: bool
    q: np.ndarray
    position_error: float
    orientation_error: float
    reason: str = ''


def _rotation_sym(axis, angle):
    """Rodrigues rotation about a fixed unit axis, as a casadi 3x3 expression."""
    k = ca.DM(axis)
    kx = ca.skew(k)
    return ca.DM.eye(3) + ca.sin(angle) * kx + (1 - ca.cos(angle)) * (kx @ kx)


class BaxterArm:
    """Kinematic model of one Baxter arm (left by default) built from the URDF with pinocchio."""

    def __init__(self, limb='left', urdf_path=None):
        if limb not in ('left', 'right'):
            raise ValueError(f"limb must be 'left' or 'right', got {limb!r}")
        self.limb = limb
        self.joint_names = list(LEFT_ARM_JOINTS if limb == 'left' else RIGHT_ARM_JOINTS)
        self.frame_name = f'{limb}_gripper'
        full = pin.buildModelFromUrdf(urdf_path or baxter_urdf_path())
        locked = [full.getJointId(n) for n in full.names[1:] if n not in self.joint_names]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        self.data = self.model.createData()
        order = [self.model.names[i] for i in range(1, self.model.njoints)]
        if order != self.joint_names:
            raise RuntimeError(f'unexpected joint order in reduced model: {order}')
        self.frame_id = self.model.getFrameId(self.frame_name)
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)
        self.velocity_limits = np.array(self.model.velocityLimit, dtype=float)
        self.effort_limits = np.array(self.model.effortLimit, dtype=float)
        self.body_labels = [b[0] for b in BODY_SPHERES]
        self.body_radii = np.array([b[4] for b in BODY_SPHERES])
        self._body = [(self.model.getFrameId(f'{limb}_{a}' if a != 'gripper' else self.frame_name),
                       self.model.getFrameId(f'{limb}_{b}' if b != 'gripper' else self.frame_name), frac,
                       np.asarray(offset, dtype=float))
                      for _, a, b, frac, _, offset in BODY_SPHERES]
        self._casadi_fk = None
        self._casadi_body = None

    @property
    def dof(self):
        """Number of arm joints (7)."""
        return len(self.joint_names)

    def check_configuration(self, q):
        """Return q as a float array of shape (7,), raising ValueError on wrong length or non-finite values."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.dof,):
            raise ValueError(f'expected {self.dof} joint values, got {q.shape[0]}')
        if not np.all(np.isfinite(q)):
            raise ValueError('joint values contain NaN or infinity')
        return q

    def within_limits(self, q, margin=0.0):
        """True if the configuration q (dof,) in rad lies at least margin (rad) inside the joint limits."""
        q = self.check_configuration(q)
        return bool(np.all(q >= self.lower + margin) and np.all(q <= self.upper - margin))

    def fk(self, q):
        """Gripper position (3,) and rotation (3,3) in the base frame."""
        q = self.check_configuration(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        placement = self.data.oMf[self.frame_id]
        return placement.translation.copy(), placement.rotation.copy()

    def fk_position(self, q):
        """Gripper position (3,) in m, base frame, of the configuration q (dof,) in rad."""
        return self.fk(q)[0]

    def fk_positions(self, trajectory):
        """Gripper positions (N,3) of a joint trajectory (N,7)."""
        trajectory = np.asarray(trajectory, dtype=float)
        return np.array([self.fk_position(q) for q in trajectory])

    def body_points(self, q):
        """Centres (n, 3) of the arm's BODY_SPHERES (radii self.body_radii) in the base frame."""
        q = self.check_configuration(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf
        return np.array([(1.0 - f) * oMf[a].translation + f * oMf[b].translation + oMf[a].rotation @ offset
                         for a, b, f, offset in self._body])

    def body_clearance(self, q, obstacles):
        """(K, n) clearance of the BODY_SPHERES at q to obstacle spheres (K, 4) [x, y, z, radius]: distance
        of the centres minus both radii (m)."""
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
        points = self.body_points(q)
        return (np.linalg.norm(points[None, :, :] - obstacles[:, None, :3], axis=2)
                - obstacles[:, 3:4] - self.body_radii[None, :])

    def jacobian(self, q):
        """6x7 Jacobian of the gripper frame (linear; angular), axes aligned with the base frame."""
        q = self.check_configuration(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED).copy()

    def random_configuration(self, rng, margin=0.05):
        """A uniformly random configuration (dof,) in rad, margin (rad) inside the joint limits."""
        return rng.uniform(self.lower + margin, self.upper - margin)

    def ik(self, position, orientation=None, q0=None, tol=1e-4, rot_tol=1e-3, max_iter=200, damping=1e-2,
           restarts=20, rng=None, limit_margin=0.0, fallback=True):
        """Damped least squares IK within joint limits; random restarts when a start does not converge.

        Solves for the gripper `position` (and `orientation` as a 3x3 rotation when given), keeping every
        joint `limit_margin` rad inside its limits. With fallback=False and a q0 only q0 is tried (no
        mid-range or random restarts). Returns an IKResult; success is False with the reason when the pose
        is not reached within tolerance. A start is abandoned once its error fell by less than
        1 - STALL_RATIO over STALL_WINDOW iterations (held at joint limits or near a singularity, it would
        not converge within max_iter either).
        """
        target_p = np.asarray(position, dtype=float).reshape(-1)
        if target_p.shape != (3,) or not np.all(np.isfinite(target_p)):
            return IKResult(False, np.full(self.dof, np.nan), np.inf, np.inf,
                            'target position must be 3 finite numbers')
        target_R = None
        if orientation is not None:
            target_R = np.asarray(orientation, dtype=float)
            if target_R.shape != (3, 3) or not np.all(np.isfinite(target_R)):
                return IKResult(False, np.full(self.dof, np.nan), np.inf, np.inf,
                                'target orientation must be a finite 3x3 rotation matrix')
        rng = rng if rng is not None else np.random.default_rng(0)
        lower, upper = self.lower + limit_margin, self.upper - limit_margin
        mid = 0.5 * (self.lower + self.upper)
        seeds = [np.clip(self.check_configuration(q0), lower, upper)] if q0 is not None else []
        if fallback or q0 is None:
            seeds += [mid] + [self.random_configuration(rng, margin=max(limit_margin, 0.05)) for _ in range(restarts)]
        best = None
        for seed in seeds:
            result = self._dls(seed, target_p, target_R, tol, rot_tol, max_iter, damping, lower, upper)
            if result.success:
                return result
            if best is None or result.position_error + result.orientation_error < \
                    best.position_error + best.orientation_error:
                best = result
        best.reason = (f'pose not reachable within joint limits: best position error '
                       f'{best.position_error:.4f} m, orientation error {best.orientation_error:.4f} rad')
        return best

    def _dls(self, q, target_p, target_R, tol, rot_tol, max_iter, damping, lower, upper):
        model, data, fid = self.model, self.data, self.frame_id
        jacobians, placements, frame_jacobian = pin.computeJointJacobians, pin.updateFramePlacements, \
            pin.getFrameJacobian
        log3, solve, sqrt, aligned = pin.log3, np.linalg.solve, math.sqrt, pin.LOCAL_WORLD_ALIGNED
        rows = 6 if target_R is not None else 3
        regularizer = damping ** 2 * np.eye(rows)
        q = q.copy()
        checkpoint = np.inf
        for it in range(max_iter + 1):
            jacobians(model, data, q)  # forward kinematics and joint Jacobians in one pass
            placements(model, data)
            placement = data.oMf[fid]
            p, R = placement.translation, placement.rotation
            err = np.empty(rows)
            err[:3] = target_p - p
            rot_err = 0.0
            if target_R is not None:
                w = R @ log3(R.T @ target_R)
                err[3:] = w
                rot_err = sqrt(w.dot(w))  # = np.linalg.norm (sqrt of the dot product), without its overhead
            e = err[:3]
            pos_err = sqrt(e.dot(e))
            if pos_err < tol and rot_err < rot_tol:
                return IKResult(True, q, pos_err, rot_err)
            if it == max_iter:
                return IKResult(False, q, pos_err, rot_err)
            if it % STALL_WINDOW == 0:
                if pos_err + rot_err > STALL_RATIO * checkpoint:
                    return IKResult(False, q, pos_err, rot_err)  # stalled (joint limits or singularity)
                checkpoint = pos_err + rot_err
            J = frame_jacobian(model, data, fid, aligned)[:rows]
            dq = J.T @ solve(J @ J.T + regularizer, err)
            step = sqrt(dq.dot(dq))
            if step > 0.5:
                dq *= 0.5 / step
            q = np.clip(q + dq, lower, upper)

    def casadi_fk_position(self, q):
        """Symbolic gripper position E(q) (casadi 3x1) for a casadi 7x1 q (SX or MX)."""
        return self.casadi_fk_function()(q)

    def casadi_fk_function(self):
        """casadi Function fk(q[7]) -> p[3], built once from the joint placements and axes."""
        if self._casadi_fk is None:
            q = ca.SX.sym('q', self.dof)
            self._casadi_fk = ca.Function('fk', [q], [self._fk_expression(q)], ['q'], ['p'])
        return self._casadi_fk

    def casadi_body_function(self):
        """casadi Function body(q[7]) -> (3, n) centres of the BODY_SPHERES, built once."""
        if self._casadi_body is None:
            q = ca.SX.sym('q', self.dof)
            R_world, p_world = self._joint_placements(q)

            def frame(fid, offset=np.zeros(3)):   # the point at `offset` (frame axes) from frame fid's origin
                fr = self.model.frames[fid]
                local = fr.placement.translation + fr.placement.rotation @ offset
                return p_world[fr.parentJoint] + R_world[fr.parentJoint] @ ca.DM(local)
            points = [(1.0 - f) * frame(a) + f * frame(b) + frame(a, offset) - frame(a)
                      for a, b, f, offset in self._body]
            self._casadi_body = ca.Function('body', [q], [ca.horzcat(*points)], ['q'], ['points'])
        return self._casadi_body

    def _fk_expression(self, q):
        R_world, p_world = self._joint_placements(q)
        frame = self.model.frames[self.frame_id]
        joint = frame.parentJoint
        return p_world[joint] + R_world[joint] @ ca.DM(frame.placement.translation)

    def _joint_placements(self, q):
        """World rotations and origins {joint index: casadi expression} of the model's joints for casadi q."""
        R_world = {0: ca.SX.eye(3)}
        p_world = {0: ca.SX.zeros(3)}
        for j in range(1, self.model.njoints):
            parent = self.model.parents[j]
            placement = self.model.jointPlacements[j]
            shortname = self.model.joints[j].shortname()
            if shortname not in _AXES:
                raise RuntimeError(f'unsupported joint type {shortname} for the casadi FK')
            R_parent, p_parent = R_world[parent], p_world[parent]
            p_world[j] = p_parent + R_parent @ ca.DM(placement.translation)
            R_world[j] = R_parent @ ca.DM(placement.rotation) @ _rotation_sym(_AXES[shortname], q[j - 1])
        return R_world, p_world
