"""Kinesthetic-style demonstrations of "transferring an object" on a table without obstacles
(the offline learning data of thesis Sec. 3.5.1).

Each demonstration moves the left gripper from a start to a target on the table (base frame, metres:
start x 0.55-0.75, y 0.30-0.50; target x 0.55-0.75, y 0.00-0.20; both z 0.00-0.08), with human-like
variability: a minimum-jerk (bell-shaped velocity) progress along the straight line with a random
time warp, a lift arc of random height (0.06-0.15 m, peak at a random phase), a small lateral bulge,
a random duration (3-5 s) and a few 1e-4 rad of recording noise.  The gripper keeps pointing down
(carrying an upright object); the Cartesian path is converted to joint space by continuous IK, each
sample seeded with the previous solution (the first one from a fixed home posture), and recorded at
25 Hz.  A demo whose path leaves the reachable workspace is drawn again.
"""
import numpy as np

from manip_learning_ros import storage
from manip_learning_ros.robot.kinematics import GRIPPER_DOWN

HOME = np.array([-0.3, -0.6, -0.2, 1.4, 0.2, 0.8, 0.0])
START_BOX = np.array([[0.55, 0.30, 0.00], [0.75, 0.50, 0.08]])
TARGET_BOX = np.array([[0.55, 0.00, 0.00], [0.75, 0.20, 0.08]])
RATE = 25.0


def cartesian_path(start, target, s, lift, peak, bulge):
    """Gripper positions (N, 3) at progress s in [0, 1]: line + lift arc + lateral bulge."""
    start, target = np.asarray(start, float), np.asarray(target, float)
    delta = target - start
    lateral = np.array([-delta[1], delta[0], 0.0])
    lateral /= max(np.linalg.norm(lateral), 1e-9)
    # arc with zero value at both ends, maximum 1 at phase `peak`
    gamma = np.log(0.5) / np.log(peak)
    arc = np.sin(np.pi * np.clip(s, 0.0, 1.0) ** gamma)
    return (start + delta * s[:, None] + lift * arc[:, None] * np.array([0.0, 0.0, 1.0])
            + bulge * np.sin(np.pi * s)[:, None] * lateral)


def min_jerk(u):
    """Minimum-jerk profile 10u^3 - 15u^4 + 6u^5 of the normalised time u in [0, 1]."""
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5


def make_demo(arm, rng, start=None, target=None, max_tries=20):
    """One demonstration dict {stamps, joint_names, positions (N,7), start, target, lift_height}."""
    for _ in range(max_tries):
        p0 = rng.uniform(*START_BOX) if start is None else np.asarray(start, float)
        p1 = rng.uniform(*TARGET_BOX) if target is None else np.asarray(target, float)
        duration = rng.uniform(3.0, 5.0)
        n = int(round(duration * RATE)) + 1
        stamps = np.linspace(0.0, duration, n)
        u = stamps / duration
        warp = rng.uniform(0.8, 1.25)
        s = min_jerk(u ** warp)
        lift, peak, bulge = rng.uniform(0.06, 0.15), rng.uniform(0.4, 0.6), rng.uniform(-0.03, 0.03)
        path = cartesian_path(p0, p1, s, lift, peak, bulge)
        q_prev, qs = HOME, []
        for p in path:
            res = arm.ik(p, GRIPPER_DOWN, q0=q_prev, restarts=0 if qs else 8)
            if not res.success or (qs and np.max(np.abs(res.q - q_prev)) > 0.2):
                break
            qs.append(res.q)
            q_prev = res.q
        if len(qs) == n:
            q = np.array(qs) + rng.normal(0.0, 1e-4, (n, arm.dof))
            q = np.clip(q, arm.lower, arm.upper)
            return {'stamps': stamps, 'joint_names': list(arm.joint_names), 'positions': q,
                    'start': p0, 'target': p1, 'lift_height': lift}
        if start is not None and target is not None:
            break
    raise ValueError('could not generate a reachable transfer demonstration '
                     f'(start {start}, target {target})')


def make_demos(arm, n, seed=0):
    """n demonstrations with a reproducible random generator."""
    rng = np.random.default_rng(seed)
    return [make_demo(arm, rng) for _ in range(n)]


def save_demos(path, demos):
    """Write demonstrations (dicts with stamps and positions) as JSON, atomically."""
    storage.atomic_write_json(path, list(demos))


def load_demos(path):
    """List of demos with numpy arrays; validates the fields."""
    data = storage.read_json(path)
    if not isinstance(data, list):
        raise ValueError(f'{path}: expected a list of demonstrations')
    out = []
    for k, demo in enumerate(data):
        try:
            stamps = np.asarray(demo['stamps'], dtype=float)
            pos = np.asarray(demo['positions'], dtype=float)
            names = list(demo['joint_names'])
        except (KeyError, TypeError) as exc:
            raise ValueError(f'{path}: demo {k} lacks {exc}') from exc
        if pos.ndim != 2 or pos.shape[0] != stamps.shape[0] or pos.shape[1] != len(names):
            raise ValueError(f'{path}: demo {k} has inconsistent shapes {stamps.shape}, {pos.shape}')
        rec = dict(demo)
        rec.update(stamps=stamps, positions=pos, joint_names=names)
        for key in ('start', 'target'):
            if key in rec:
                rec[key] = np.asarray(rec[key], dtype=float)
        out.append(rec)
    return out


def transfer_situation(rng, promp, arm, min_transfer=0.38):
    """A new transfer situation without obstacles: (start (d,), target (d,), y_D, Sigma_D).  Start and target
    gripper positions are drawn from the demonstration boxes, at least min_transfer apart, and solved by IK
    with the gripper pointing down; the imitation y_D is the ProMP conditioned on them (within the joint
    limits)."""
    prior, _ = promp.prior()
    while True:
        start, target = rng.uniform(*START_BOX), rng.uniform(*TARGET_BOX)
        if np.linalg.norm(start[:2] - target[:2]) < min_transfer:
            continue
        r0 = arm.ik(start, GRIPPER_DOWN, q0=prior[0], restarts=3)  # a failed draw is cheap to replace
        r1 = arm.ik(target, GRIPPER_DOWN, q0=prior[-1], restarts=3) if r0.success else r0
        if not (r0.success and r1.success):
            continue
        y_D, sigma_D = promp.condition(r0.q, r1.q)
        if np.all(y_D >= arm.lower) and np.all(y_D <= arm.upper):
            return r0.q, r1.q, y_D, sigma_D


def obstacle_situation(rng, promp, arm, radius, depth=(0.55, 0.8), gripper_size=0.03, min_transfer=0.38,
                       min_end_clearance=0.05, tries=10000):
    """A new transfer situation with an obstacle sphere of `radius` in the way (thesis section 3.5.2):
    (start (d,), target (d,), y_D, Sigma_D, obstacle centre (3,)).

    Start, target and y_D as in transfer_situation; the obstacle is centred under the imitation at a random
    phase 0.45-0.55, a fraction `depth` of its radius below the path, so the imitation cuts through it (by
    1 cm or more) while start and target stay min_end_clearance outside the sphere inflated by the gripper's
    size (what the MPC keeps E(y) out of), and the whole arm (kinematics.BODY_SPHERES) at start and target
    min_end_clearance outside the sphere (the MPC refuses a start or goal posture in collision).
    """
    for _ in range(tries):
        q0, q1, y_D, sigma_D = transfer_situation(rng, promp, arm, min_transfer)
        path = arm.fk_positions(y_D)
        above = path[int(rng.uniform(0.45, 0.55) * promp.n_steps)]
        centre = np.r_[above[:2] + rng.normal(0.0, 0.01, 2), above[2] - rng.uniform(*depth) * radius]
        clearance = np.linalg.norm(path - centre, axis=1) - radius
        ends = clearance[[0, -1]] - gripper_size
        if clearance.min() < -0.01 and ends.min() > min_end_clearance:
            sphere = np.array([[*centre, radius]])
            if min(arm.body_clearance(q, sphere).min() for q in (q0, q1)) > min_end_clearance:
                return q0, q1, y_D, sigma_D, centre
    raise ValueError(f'no situation with an obstacle of radius {radius:.3f} m in the way found in {tries} tries')
