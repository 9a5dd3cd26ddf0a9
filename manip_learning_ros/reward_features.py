"""Reward features of movement adaptation (thesis Sec. 3.4.2.3 and 3.4.3, Eqs. 3.13-3.24).

The reward f(y, x_c, y_D; w) = w^T phi (Eq. 3.21) is maximised, with
w = [w_D (d), w_C, w_O,1 (4), ..., w_O,K (4), w_B, w_S] and phi = [phi_D, phi_C, phi_E].
One implementation of the per-step terms serves both numpy (whole trajectories, time along axis 0,
for co-active learning) and casadi (one symbolic step, for the MPC): the functions take an `ops`
namespace (NUMPY_OPS or CASADI_OPS) giving exp, sqrt and component access.

Readings chosen where the thesis text (Eqs. 3.17-3.19) is garbled:

* phi_O,k(t) = [-||E(y) - O_k||, (E(y_D) - E(y))^T] * exp(-||E(y) - O_k||^2 / d_k)  (Eq. 3.18), 4 numbers:
  a distance feature and the full 3-D deviation vector from the adapted to the imitation point.  Hence
  w_O,k = [w_dist, w_dev_x, w_dev_y, w_dev_z].  Because f_E = -sum_k w_O,k^T phi_O,k, the reward of the
  deviation part is w_dev^T (E(y) - E(y_D)) exp(.): w_dev is the *preferred direction of deviation*
  of the adapted trajectory from the imitation one near the obstacle (z > 0: above, y: around).
  The thesis' "last two parameters ... in [-100, 100]" is generalised to all three deviation entries
  (a planar figure cannot show the third); w_dist stays in [0, 100].
* The exponent uses d_k (the obstacle radius, metres) as written, not d_k^2.
* phi_B (Eq. 3.19): B_1 = (0, 0.8, 0) and B_2 = (0, -0.8, 0) are the leftmost/rightmost table edges;
  a point border at x = 0 would make no sense for a table edge, so the distance to a border is measured
  along y only (distance to the border plane y = B_i,y):  phi_B = sum_i exp(-(E_y(y) - B_i,y)^2 / d_min),
  d_min = 0.1.  The stray line between Eqs. 3.18 and 3.19 is a duplicate of 3.19 and is ignored.
* phi_S (Eq. 3.20) with S = (0, 0, -0.1): the table surface is a plane, so only the height difference
  counts: phi_S = (E_z(y) - S_z)^2.
* Obstacle slots: weights hold a fixed number of obstacle slots (default 3); obstacle k of a context
  uses slot k and empty slots have zero features.
* phi_E = -sum_t [...] (Eq. 3.24), so w_B > 0 rewards staying away from the borders and w_S > 0 rewards
  staying close to the table top, w_dist > 0 rewards distance from the obstacle.
"""
import casadi as ca
import numpy as np

N_OBSTACLES_MAX = 3
D_MIN = 0.1
BORDERS = np.array([[0.0, 0.8, 0.0], [0.0, -0.8, 0.0]])
SURFACE = np.array([0.0, 0.0, -0.1])


class _Ops:
    def __init__(self, exp, sqrt, comp):
        self.exp, self.sqrt, self.comp = exp, sqrt, comp


NUMPY_OPS = _Ops(np.exp, np.sqrt, lambda v, j: v[..., j])
CASADI_OPS = _Ops(ca.exp, ca.sqrt, lambda v, j: v[j])


class WeightLayout:
    """Index layout, bounds (set C of Algorithm 2) and initial values of the weight vector w."""

    def __init__(self, d=7, n_obstacles=N_OBSTACLES_MAX):
        self.d, self.n_obstacles = int(d), int(n_obstacles)
        self.D = slice(0, self.d)
        self.C = self.d
        self.O = [slice(self.d + 1 + 4 * k, self.d + 5 + 4 * k) for k in range(self.n_obstacles)]
        self.B = self.d + 1 + 4 * self.n_obstacles
        self.S = self.B + 1
        self.size = self.S + 1
        self.E = slice(self.d + 1, self.size)
        lo, hi = np.zeros(self.size), np.full(self.size, 100.0)
        lo[self.D], lo[self.C] = 1.0, 1.0
        for sl in self.O:
            lo[sl.start + 1:sl.stop] = -100.0
        self.lower, self.upper = lo, hi

    def initial(self, w_D=30.0, w_C=10.0, w_E=0.0):
        """Initial weights of Sec. 3.5.2: w_D = 30 * 1, w_C = 10, w_E = 0."""
        w = np.empty(self.size)
        w[self.D], w[self.C], w[self.E] = w_D, w_C, w_E
        return self.project(w)

    def project(self, w):
        """Euclidean projection onto the box C (Algorithm 2, weights projection) = clipping."""
        return np.clip(self.check(w), self.lower, self.upper)

    def check(self, w):
        w = np.asarray(w, dtype=float).reshape(-1)
        if w.shape != (self.size,):
            raise ValueError(f'weight vector must have {self.size} entries, got {w.shape[0]}')
        if not np.all(np.isfinite(w)):
            raise ValueError('weight vector contains NaN or inf')
        return w

    def names(self):
        out = [f'w_D{j}' for j in range(self.d)] + ['w_C']
        for k in range(self.n_obstacles):
            out += [f'w_O{k}_dist', f'w_O{k}_dev_x', f'w_O{k}_dev_y', f'w_O{k}_dev_z']
        return out + ['w_B', 'w_S']


def check_obstacles(obstacles, n_max=N_OBSTACLES_MAX):
    """Obstacles as an array (K, 4) of [x, y, z, radius], K <= n_max, radius > 0."""
    if obstacles is None:
        return np.zeros((0, 4))
    obs = np.asarray(obstacles, dtype=float)
    if obs.size == 0:
        return np.zeros((0, 4))
    obs = obs.reshape(-1, 4) if obs.ndim == 1 else obs
    if obs.ndim != 2 or obs.shape[1] != 4:
        raise ValueError(f'obstacles must be (K, 4) rows [x, y, z, radius], got shape {obs.shape}')
    if obs.shape[0] > n_max:
        raise ValueError(f'at most {n_max} obstacles are supported, got {obs.shape[0]}')
    if not np.all(np.isfinite(obs)):
        raise ValueError('obstacles contain NaN or inf')
    if np.any(obs[:, 3] <= 0):
        raise ValueError('obstacle radii must be positive')
    return obs


# ------------------------------------------------------------------ per-step terms (shared numpy/casadi)
def imitation_step(ops, y, y_D, exp_neg_var, d):
    """Per-step terms of phi_D (Eq. 3.22): -(y_i - y_D,i)^2 exp(-sigma_i^2), one per joint."""
    return [-(ops.comp(y, i) - ops.comp(y_D, i)) ** 2 * ops.comp(exp_neg_var, i) for i in range(d)]


def control_step(ops, y, y_prev, d):
    """Per-step term of phi_C (Eq. 3.23): -||y(t) - y(t-1)||^2."""
    return -sum((ops.comp(y, i) - ops.comp(y_prev, i)) ** 2 for i in range(d))


def obstacle_step(ops, p, p_D, centre, radius):
    """Per-step term of phi_E for one obstacle: -phi_O,k (Eqs. 3.18, 3.24), 4 entries."""
    diff = [ops.comp(p, j) - centre[j] for j in range(3)]
    dist2 = diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2
    decay = ops.exp(-dist2 / radius)
    out = [ops.sqrt(dist2) * decay]
    out += [(ops.comp(p, j) - ops.comp(p_D, j)) * decay for j in range(3)]
    return out


def border_step(ops, p):
    """Per-step term of phi_E for the borders: -phi_B (Eq. 3.19, distance along y)."""
    return -sum(ops.exp(-(ops.comp(p, 1) - b[1]) ** 2 / D_MIN) for b in BORDERS)


def surface_step(ops, p):
    """Per-step term of phi_E for the table surface: -phi_S (Eq. 3.20, height difference)."""
    return -(ops.comp(p, 2) - SURFACE[2]) ** 2


# ------------------------------------------------------------------ numpy trajectory features
def _check_traj(name, a, shape):
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise ValueError(f'{name} must have shape {shape}, got {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name} contains NaN or inf')
    return a


def trajectory_features(y, y_D, sigma_D, obstacles, arm, layout=None, p=None, p_D=None):
    """phi = [phi_D, phi_C, phi_E] of a whole trajectory y (T+1, d) (Eqs. 3.22-3.24).

    p, p_D: optional precomputed gripper positions E(y), E(y_D) (T+1, 3).
    """
    layout = layout or WeightLayout()
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != layout.d or y.shape[0] < 2:
        raise ValueError(f'trajectory must be (T+1, {layout.d}) with T >= 1, got {y.shape}')
    y = _check_traj('trajectory', y, y.shape)
    y_D = _check_traj('y_D', y_D, y.shape)
    sigma_D = _check_traj('Sigma_D', sigma_D, y.shape)
    obs = check_obstacles(obstacles, layout.n_obstacles)
    p = arm.fk_positions(y) if p is None else _check_traj('E(y)', p, (y.shape[0], 3))
    p_D = arm.fk_positions(y_D) if p_D is None else _check_traj('E(y_D)', p_D, (y.shape[0], 3))
    ops = NUMPY_OPS
    phi = np.zeros(layout.size)
    phi[layout.D] = np.sum(np.stack(imitation_step(ops, y, y_D, np.exp(-sigma_D), layout.d)), axis=1)
    phi[layout.C] = np.sum(control_step(ops, y[1:], y[:-1], layout.d))
    for k, ob in enumerate(obs):
        phi[layout.O[k]] = np.sum(np.stack(obstacle_step(ops, p, p_D, ob[:3], ob[3])), axis=1)
    phi[layout.B] = np.sum(border_step(ops, p))
    phi[layout.S] = np.sum(surface_step(ops, p))
    return phi


def reward(w, phi):
    """f = w^T phi (Eq. 3.21)."""
    return float(np.dot(w, phi))


# ------------------------------------------------------------------ casadi step reward (MPC)
def casadi_step_reward(y, y_prev, y_D, exp_neg_var, p, p_D, obstacles, w, layout=None):
    """Symbolic f_t (Eq. 3.13) for one step: w^T phi_t with casadi y, p and parameter symbols.

    obstacles: casadi (K, 4) symbol/matrix of [x, y, z, radius] for the K weight slots;
    w: casadi vector of the layout size (inactive slots must carry zero weights).
    """
    layout = layout or WeightLayout()
    ops = CASADI_OPS
    f = 0
    for i, term in enumerate(imitation_step(ops, y, y_D, exp_neg_var, layout.d)):
        f += w[i] * term
    f += w[layout.C] * control_step(ops, y, y_prev, layout.d)
    for k in range(layout.n_obstacles):
        terms = obstacle_step(ops, p, p_D, [obstacles[k, j] for j in range(3)], obstacles[k, 3])
        for j, term in enumerate(terms):
            f += w[layout.O[k].start + j] * term
    f += w[layout.B] * border_step(ops, p) + w[layout.S] * surface_step(ops, p)
    return f


def casadi_step_features(y, y_prev, y_D, exp_neg_var, p, p_D, obstacles, layout=None):
    """Symbolic per-step feature vector phi_t (casadi column), for checking against the numpy version."""
    layout = layout or WeightLayout()
    ops = CASADI_OPS
    terms = imitation_step(ops, y, y_D, exp_neg_var, layout.d)
    terms.append(control_step(ops, y, y_prev, layout.d))
    for k in range(layout.n_obstacles):
        terms += obstacle_step(ops, p, p_D, [obstacles[k, j] for j in range(3)], obstacles[k, 3])
    terms += [border_step(ops, p), surface_step(ops, p)]
    return ca.vertcat(*terms)
