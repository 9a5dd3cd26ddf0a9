"""Reward features of movement adaptation (thesis Sec. 3.4.2.3 and 3.4.3, Eqs. 3.13-3.24).

The reward f(y, x_c, y_D; w) = w^T phi (Eq. 3.21) is maximised, with
w = [w_D (d), w_C, w_O,1 (4), ..., w_O,K (4), w_B, w_S] and phi = [phi_D, phi_C, phi_E].
One implementation of the per-step terms serves both numpy (whole trajectories, time along axis 0,
for co-active learning) and casadi (one symbolic step, for the MPC): the functions take an `ops`
namespace (NUMPY_OPS or CASADI_OPS) giving exp, sqrt and component access.

Readings chosen where the thesis text (Eqs. 3.17-3.19) is garbled:

* phi_O,k(t) = [-||E(y) - O_k||, (E(y_D) - E(y))_perp^T] / L * exp(-||E(y_D) - O_k||^2 / d_k^2)
  (Eq. 3.18 with the readings below), 4 numbers: a distance feature and the 3-D deviation vector
  between the imitation and the adapted point.  Hence w_O,k = [w_dist, w_dev_x, w_dev_y, w_dev_z].
  Because f_E = -sum_k w_O,k^T phi_O,k, the reward of the deviation part is
  w_dev^T (E(y) - E(y_D))_perp / L exp(.): w_dev is the *preferred direction of deviation* of the
  adapted trajectory from the imitation near the obstacle (z > 0: above, horizontal: around).
  The thesis' "last two parameters ... in [-100, 100]" is generalised to all three deviation entries
  (a planar figure cannot show the third); w_dist stays in [0, 100].
* The decay is evaluated on the imitation, exp(-||E(y_D(t)) - O_k||^2 / d_k^2), not on the adapted
  point E(y(t)).  With E(y) the linear deviation reward is largest *at* the obstacle, so a learned
  preference pulls the trajectory toward the obstacle surface (the adapted path lunges onto the
  sphere within the first steps: kinks) and the MPC optimum jumps between sides as w changes.  With
  E(y_D) the decay is a fixed time window around the imitation's passage by the obstacle: the reward
  is linear in the deviation with fixed per-step weights, the MPC objective stays concave (quadratic
  imitation/control terms + linear terms), and the adapted trajectory deviates smoothly, in
  proportion to w, toward the preferred side.
* The exponent is read as ||. - O_k||^2 / d_k^2 (dimensionless; length scale = the obstacle radius).
  The literal "/ d_k" (d_k in metres) gives a length scale sqrt(d_k), about 0.25-0.35 m for 6-12 cm
  obstacles: the deviation reward then acts from the first steps of the trajectory (kinks at the start)
  and over most of it (the 0.2 m overshoot seen after learning).  With d_k^2 it falls to 2 % at twice
  the radius, so the learned preference acts only where the imitation passes the obstacle.
* phi_B (Eq. 3.19): B_1 = (0, 0.8, 0) and B_2 = (0, -0.8, 0) are the leftmost/rightmost table edges;
  a point border at x = 0 would make no sense for a table edge, so the distance to a border is measured
  along y only (distance to the border plane y = B_i,y):  phi_B = sum_i exp(-(E_y(y) - B_i,y)^2 / d_min),
  d_min = 0.1.  The stray line between Eqs. 3.18 and 3.19 is a duplicate of 3.19 and is ignored.
* phi_S (Eq. 3.20) with S = (0, 0, -0.1): the table surface is a plane, so only the height difference
  counts: phi_S = (E_z(y) - S_z)^2.
* Deviation perpendicular to the imitation path: Fig. 3.3 defines the deviation vector as the vector
  "from the original imitation trajectory to the adapted one".  The raw same-time difference
  E(y(t)) - E(y_D(t)) also contains the along-path component, i.e. timing (the adapted trajectory
  running ahead of / behind the imitation).  A linear reward on it makes the MPC speed up or slow
  down near the obstacle, and since the adapted trajectory's timing changes with w, the learned
  along-path weights flip sign from one update to the next (the spike in e(i)).  The deviation is
  therefore the component perpendicular to the imitation's unit tangent v_D(t) (central differences
  of E(y_D)): (I - v_D v_D^T)(E(y) - E(y_D)).
* Feature scaling: distance and deviation are divided by DEVIATION_SCALE = 0.5 m, phi_O,k =
  [-||E(y) - O_k||, (E(y_D) - E(y))_perp^T] / 0.5 m * exp(.).  This length sets the step of Algorithm 2
  for w_O (a feature scale s multiplies the loop gain feedback -> w -> adapted trajectory -> next
  update by s^2).  Measured on the leaking-bottle situation (decay on E(y_D)): in metres (s = 1) w_O
  grows too slowly to switch the adapted trajectory from above to around within 6 updates; in units
  of the obstacle radius or diameter (s = 7 / 3.6) the first update moves the path up to 1 m and the
  weights oscillate in sign; s = 2 switches within 2-3 updates with e(i) decreasing monotonically.
* Learning step per feature group (WeightLayout.learning_rates, used by coactive_learning): the
  features stay the sums of Eqs. 3.22-3.24, so the MPC maximises exactly f = w^T phi, but the update
  of Algorithm 2 uses alpha_i * eta_g with eta = 1/(T+1) for w_D, w_B, w_S, 1/T for w_C and 1 for
  the obstacle weights w_O,k (a diagonal scaling of the step = the thesis update for the features
  that accumulate over every step rescaled to time averages; the obstacle features are local through
  their decay and keep their sums).  With eta = 1 a feedback that passes an obstacle on
  another side (joints ~0.3 rad apart over ~100 steps) changes a w_D by ~9 per update: w_D hits its
  lower bound 1 within two or three updates, the imitation pull vanishes, the MPC trajectories get
  kinks and overshoot and the next feedback difference has the opposite sign (the spike in e(i)).
  With eta_D = 1/(T+1), w_D and w_C move by a fraction of a unit per update and the correction is
  carried by the obstacle weights w_O,k, which act only near the obstacle.  Likewise summed border /
  surface features (every step contributes) made w_B reach ~30 in six updates, pulling the whole
  trajectory from its first step on (kinks at the start).
* Obstacle slots: weights hold a fixed number of obstacle slots (default 3); obstacle k of a context
  uses slot k and empty slots have zero features.
* phi_E = -sum_t [...] (Eq. 3.24), so w_B > 0 rewards staying away from the borders and w_S > 0 rewards
  staying close to the table top, w_dist > 0 rewards distance from the obstacle.
"""
import casadi as ca
import numpy as np

N_OBSTACLES_MAX = 3
DEVIATION_SCALE = 0.5   # m: length unit of the obstacle features (sets the Algorithm 2 step of w_O)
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

    def learning_rates(self, n_steps):
        """Per-weight step factors eta of the Algorithm 2 update for trajectories of n_steps = T + 1
        samples (module docstring): 1/(T+1) for w_D, w_B, w_S, 1/T for w_C, 1 for the obstacle weights."""
        if int(n_steps) < 2:
            raise ValueError('trajectories need at least 2 steps')
        eta = np.ones(self.size)
        eta[self.D], eta[self.C] = 1.0 / n_steps, 1.0 / (n_steps - 1)
        eta[self.B] = eta[self.S] = 1.0 / n_steps
        return eta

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


def obstacle_step(ops, p, p_D, centre, radius, v_D=None):
    """Per-step term of phi_E for one obstacle: -phi_O,k (Eqs. 3.18, 3.24), 4 entries.

    v_D: unit tangent of the imitation path E(y_D) at this step; the deviation is taken perpendicular
    to it (module docstring).  None: the full difference E(y) - E(y_D)."""
    diff = [ops.comp(p, j) - centre[j] for j in range(3)]
    dist2 = diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2
    diff_D = [ops.comp(p_D, j) - centre[j] for j in range(3)]
    decay = ops.exp(-(diff_D[0] ** 2 + diff_D[1] ** 2 + diff_D[2] ** 2) / radius ** 2)
    dev = [ops.comp(p, j) - ops.comp(p_D, j) for j in range(3)]
    if v_D is not None:
        along = sum(dev[j] * ops.comp(v_D, j) for j in range(3))
        dev = [dev[j] - along * ops.comp(v_D, j) for j in range(3)]
    scale = decay / DEVIATION_SCALE
    return [ops.sqrt(dist2) * scale] + [dev[j] * scale for j in range(3)]


def path_tangents(p_D):
    """Unit tangents (T+1, 3) of a gripper path by central differences (zero where it does not move)."""
    v = np.gradient(np.asarray(p_D, dtype=float), axis=0)
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-12), 0.0)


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
    v_D = path_tangents(p_D)
    for k, ob in enumerate(obs):
        phi[layout.O[k]] = np.sum(np.stack(obstacle_step(ops, p, p_D, ob[:3], ob[3], v_D)), axis=1)
    phi[layout.B] = np.sum(border_step(ops, p))
    phi[layout.S] = np.sum(surface_step(ops, p))
    return phi


def reward(w, phi):
    """f = w^T phi (Eq. 3.21)."""
    return float(np.dot(w, phi))


# ------------------------------------------------------------------ casadi step reward (MPC)
def casadi_step_reward(y, y_prev, y_D, exp_neg_var, p, p_D, obstacles, w, layout=None, v_D=None):
    """Symbolic f_t (Eq. 3.13) for one step: w^T phi_t with casadi y, p and parameter symbols.

    obstacles: casadi (K, 4) symbol/matrix of [x, y, z, radius] for the K weight slots;
    w: casadi vector of the layout size (inactive slots must carry zero weights);
    v_D: unit tangent of E(y_D) at this step (path_tangents).
    """
    layout = layout or WeightLayout()
    ops = CASADI_OPS
    f = 0
    for i, term in enumerate(imitation_step(ops, y, y_D, exp_neg_var, layout.d)):
        f += w[i] * term
    f += w[layout.C] * control_step(ops, y, y_prev, layout.d)
    for k in range(layout.n_obstacles):
        terms = obstacle_step(ops, p, p_D, [obstacles[k, j] for j in range(3)], obstacles[k, 3], v_D)
        for j, term in enumerate(terms):
            f += w[layout.O[k].start + j] * term
    f += w[layout.B] * border_step(ops, p) + w[layout.S] * surface_step(ops, p)
    return f


def casadi_step_features(y, y_prev, y_D, exp_neg_var, p, p_D, obstacles, layout=None, v_D=None):
    """Symbolic per-step feature vector phi_t (casadi column), for checking against the numpy version."""
    layout = layout or WeightLayout()
    ops = CASADI_OPS
    terms = imitation_step(ops, y, y_D, exp_neg_var, layout.d)
    terms.append(control_step(ops, y, y_prev, layout.d))
    for k in range(layout.n_obstacles):
        terms += obstacle_step(ops, p, p_D, [obstacles[k, j] for j in range(3)], obstacles[k, 3], v_D)
    terms += [border_step(ops, p), surface_step(ops, p)]
    return ca.vertcat(*terms)
