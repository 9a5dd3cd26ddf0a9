"""Reward features of movement adaptation (thesis Sec. 3.4.2.3 and 3.4.3, Eqs. 3.13-3.24).

The reward f(y, x_c, y_D; w) = w^T phi (Eq. 3.21) is maximised, with
w = [w_D (d), w_C, w_P, w_O,1 (4), ..., w_O,K (4), w_B, w_S] and phi = [phi_D, phi_C, phi_E].
One implementation of the per-step terms serves both numpy (whole trajectories, time along axis 0,
for co-active learning) and casadi (one symbolic step, for the MPC): the functions take an `ops`
namespace (NUMPY_OPS or CASADI_OPS) giving exp, sqrt and component access.

Readings chosen where the thesis text (Eqs. 3.17-3.19) is garbled:

* phi_O,k(t) (Eq. 3.18): the thesis rewards the distance to the obstacle and a linear "deviation vector"
  from the imitation with learned direction weights.  A reward linear in a distance has no optimum short
  of the constraints: measured on the whole adapted paths (path_quality), with learned weights they
  strayed 0.2-0.3 m from the imitation, climbed far above the obstacle and were 1.6-1.9 times as long as
  the imitation after one correction, although the correction only asked to pass beside it.  What an
  operator corrects is the *side* on which the obstacle is passed and how close, so the obstacle
  features here measure how far the gripper point E(y) is from being clear of obstacle k in three ways,
  each a smooth min(x - CLEARANCE, 0) (soft_shortfall) that is zero once the point is CLEARANCE = 3.5 cm
  past the obstacle's surface and grows linearly with the shortfall before (3.5 cm: 5 mm more than the
  3 cm body sphere of the finger tips around E(y), which the MPC keeps out of the obstacle, so the height
  that satisfies 'above' is outside the constraint over the obstacle's centre; measured with 5 cm, the
  learned knife paths over the duck flattened 5 cm above its top and were 1.37-1.51 times as long as
  the imitation, 4 situations):
      clear:  x = ||E(y) - O_k|| - d_k                      (any side)
      above:  x = E_z(y) - (O_k,z + d_k)                    (over its top)
      beside: x = ||E_xy(y) - O_k,xy|| - d_k                (outside its vertical cylinder: around it)
  times the window exp(-max(||E(y_D) - O_k|| - d_k, 0)^2 / (2 WINDOW^2)) evaluated on the imitation,
  divided by OBSTACLE_SCALE.  Once a side is cleared its reward is flat, so the learned preference moves
  the path just past the obstacle on that side and the imitation term brings it back after.
* The signed direction (Eq. 3.18's deviation vector with the "preferred deviation direction" weights of
  Sec. 3.5.2, which may be in [-100, 100]): the three features above cannot say on WHICH side of the
  obstacle to pass around it, so a correction on the left taught 'around' and the passage choice took the
  right when its detour was shorter (e(i) of evidence_ch3's bottle 0.123 -> 0.1275 over 6 updates of one
  fixed feedback).  The fourth feature is signed:
      side:   tanh(((E_xy(y) - O_k,xy) . l_k) / SIDE_WIDTH) * (d_k + CLEARANCE + beside)
  i.e. the sign of the offset across the motion (smooth within SIDE_WIDTH = 2 cm of the centre line) times
  how far the point is out of the vertical cylinder, up to d_k + CLEARANCE where 'beside' is cleared, times
  a gate that is 1 up to the obstacle's top and 0 from CLEARANCE over it (linear between, soft_clip: the
  side of a path beside the obstacle, not of one over it; flat below the top, so that
  w_side does not pull a path beside it downward: a gate growing down to the centre's height did, the
  paths around a bottle dived to its upper sphere's centre, evidence_ch3).  The feature is flat once the
  path is clear beside the obstacle, like 'beside' (the offset across the motion clipped to d_k +
  CLEARANCE instead kept the paths out by that much over the whole window: with w_beside 30 and w_side
  -20, 4.3 cm off the imitation 5 cm past the obstacle against 3.3 cm, test_mpc_adapter's imitation), in
  the same window and scale, where l_k
  is the horizontal unit vector to the LEFT of the imitation's motion where it passes closest to
  obstacle k (left_of_motion on E(y_D): fixed per context, so the feedback and the adapted path are
  measured against the same direction).  It is + (d_k + CLEARANCE) beside the obstacle on the left, - on
  the right and 0 over it, flat once the path is beside it, so a positive w_side rewards passing on the
  left, a negative one on the right, and an "around" correction on one side moves w_side toward that
  side (Algorithm 2).  Hence w_O,k = [w_clear, w_above, w_beside, w_side]; as in Sec. 3.5.2 the last two
  may be in [-100, 100], w_clear and w_above in [0, 100]: a correction toward one side must also be able
  to teach "not beside it".  With w_beside in [0, 100] (measured, evidence_ch3, knife): a correction from a
  path around the duck on the right to one over it raised w_above and, as the side feature of the feedback
  (0) exceeds that of the path (-), w_side toward the LEFT by about as much, so over and around-left scored
  alike and e(i) went up and down (0.111 0.117 0.100 0.105 0.100 0.102 0.099); the negative w_beside the
  same correction now teaches makes over it win.  A negative w_above (tried) pulled the paths beside a
  bottle down toward the table within the window (the shortfall from its top grows without bound below
  it), so w_above stays non-negative.  The hard sphere constraint (Eq. 3.10) keeps the arm out of the
  obstacle in any case; the features only choose how it passes (and passages.best_passage which side
  the MPC's short window starts on).
* The window is evaluated on the imitation E(y_D), not on the adapted point: it is then a fixed time
  window around the imitation's passage through the obstacle and cannot pull the adapted point toward
  the obstacle.  It is 1 while the imitation is inside the obstacle and falls off within WINDOW = 3 cm
  of its surface (61 % at 3 cm, 1 % at 9 cm), so the obstacle features vanish outside the obstacle's
  neighbourhood along the path and the imitation terms alone bring the path back after it.  The
  former window exp(-||E(y_D) - O_k||^2 / (2 d_k^2)) was still 37 % where the imitation was 1.4 radii
  from the centre: a learned w_above kept the knife's paths raised there (3.8-5.8 cm off the imitation
  where no obstacle was near, length 1.44x the imitation's, evidence_ch3).
* Feature scaling: OBSTACLE_SCALE = 0.1 m is the length unit of the obstacle features, so what a
  weight w_O is worth against the imitation terms: passing the leaking-bottle scenario's bowl sphere
  (radius 8.6 cm) around rather than over costs the imitation terms 1200-1900 more (passages'
  candidates, initial weights, 4 situations), and a path over it has a beside feature of about -54 at
  this scale, so a learned w_beside of 25-40 pays for the detour (at the former 0.25 m even 70 would
  not).  ETA_OBSTACLE = 1.5 is the obstacle weights' step factor in Algorithm 2: measured, one "around"
  correction then raised w_beside to about 40 (at 0.5: 14, and 2-3 corrections were needed), and one
  "above" correction of the knife w_above to about 60, not to the bound 100.
* phi_P (not in the thesis): the gripper path's imitation, -sum_t ||E(y(t)) - E(y_D(t))||^2 /
  FEATURE_SCALE^2, weight w_P in [0, 100], initially W_P_INITIAL = 50 (a 5 cm drift costs about what
  the joint imitation phi_D charges for it; FEATURE_SCALE = 0.25 m).  phi_D alone (joint space) leaves the gripper free to drift
  where the joints are cheap to move: measured, a path lifted over an obstacle by w_above also moved
  6-9 cm sideways (off the obstacle's footprint) and 9-12 cm away from the imitation where no obstacle
  was near.  Its step factor in Algorithm 2 is 1/(T+1) like w_D's.
* phi_B (Eq. 3.19): B_1 = (0, 0.8, 0) and B_2 = (0, -0.8, 0) are the leftmost/rightmost table edges;
  a point border at x = 0 would make no sense for a table edge, so the distance to a border is measured
  along y only (distance to the border plane y = B_i,y):  phi_B = sum_i exp(-(E_y(y) - B_i,y)^2 / d_min),
  d_min = 0.1.  The stray line between Eqs. 3.18 and 3.19 is a duplicate of 3.19 and is ignored.
* phi_S (Eq. 3.20) with S = (0, 0, -0.1): the table surface is a plane, so only the height difference
  counts: phi_S = (E_z(y) - S_z)^2.
* Learning step per feature group (WeightLayout.learning_rates, used by coactive_learning): the
  features stay the sums of Eqs. 3.22-3.24, so the MPC maximises exactly f = w^T phi, but the update
  of Algorithm 2 uses alpha_i * eta_g with eta = 1/(T+1) for w_D, w_P, w_B, w_S, 1/T for w_C and
  ETA_OBSTACLE for the obstacle weights w_O,k (a diagonal scaling of the step = the thesis update for the features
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
  uses slot k and empty slots have zero features.  An object modelled as several spheres (a stack for a
  bottle, a grid for a box: scenes.sphere_cover) is ONE obstacle of Eq. 3.17: `groups` gives each sphere
  its object's slot, the object's features are the sums of its spheres' and its weights act on each of
  them, so a correction teaches the object's weights whichever of its spheres the path passed closest.
* phi_E = -sum_t [...] (Eq. 3.24), so w_B > 0 rewards staying away from the borders and w_S > 0 rewards
  staying close to the table top; w_clear, w_above, w_beside > 0 reward being clear of the obstacle
  (w_beside < 0: penalises being beside it), w_side > 0 (< 0) passing it on the left (right) of the
  motion.
"""
import casadi as ca
import numpy as np

N_OBSTACLES_MAX = 3
OBSTACLE_FEATURES = ('clear', 'above', 'beside', 'side')   # per obstacle, in this order (module docstring)
N_OBSTACLE_FEATURES = len(OBSTACLE_FEATURES)
FEATURE_SCALE = 0.25    # m: length unit of the gripper path feature phi_P
OBSTACLE_SCALE = 0.1    # m: length unit of the obstacle features (sets what a w_O is worth, module docstring)
WINDOW = 0.03           # m: width of the obstacle features' window outside the obstacle (module docstring)
CLEARANCE = 0.035       # m past the obstacle surface where the obstacle features reach zero (module docstring)
SOFTNESS = 0.01         # m: rounding of soft_shortfall
SIDE_WIDTH = 0.02       # m: across the motion, the signed side feature turns from one side to the other within this
W_P_INITIAL = 50.0      # initial weight of the gripper path imitation phi_P (module docstring)
ETA_OBSTACLE = 1.5      # Algorithm 2 step factor of the obstacle weights (module docstring)
D_MIN = 0.1
BORDERS = np.array([[0.0, 0.8, 0.0], [0.0, -0.8, 0.0]])
SURFACE = np.array([0.0, 0.0, -0.1])


class _Ops:
    def __init__(self, exp, sqrt, comp, logaddexp, fmax, tanh):
        self.exp, self.sqrt, self.comp, self.logaddexp, self.fmax, self.tanh = exp, sqrt, comp, logaddexp, fmax, tanh


NUMPY_OPS = _Ops(np.exp, np.sqrt, lambda v, j: v[..., j], np.logaddexp, np.maximum, np.tanh)
CASADI_OPS = _Ops(ca.exp, ca.sqrt, lambda v, j: v[j],
                  lambda a, b: ca.fmax(a, b) + ca.log(1.0 + ca.exp(-ca.fabs(a - b))), ca.fmax, ca.tanh)   # overflow-free


class WeightLayout:
    """Index layout, bounds (set C of Algorithm 2) and initial values of the weight vector w."""

    def __init__(self, d=7, n_obstacles=N_OBSTACLES_MAX):
        self.d, self.n_obstacles = int(d), int(n_obstacles)
        self.D = slice(0, self.d)
        self.C = self.d
        self.P = self.d + 1
        self.O = [slice(self.d + 2 + N_OBSTACLE_FEATURES * k, self.d + 2 + N_OBSTACLE_FEATURES * (k + 1))
                  for k in range(self.n_obstacles)]
        self.B = self.d + 2 + N_OBSTACLE_FEATURES * self.n_obstacles
        self.S = self.B + 1
        self.size = self.S + 1
        self.E = slice(self.d + 1, self.size)
        lo, hi = np.zeros(self.size), np.full(self.size, 100.0)
        lo[self.D], lo[self.C] = 1.0, 1.0
        for k in range(self.n_obstacles):   # the signed direction weights w_beside, w_side (module docstring)
            lo[[self.obstacle(k, 'beside'), self.obstacle(k, 'side')]] = -100.0
        self.lower, self.upper = lo, hi

    def obstacle(self, k, feature):
        """Index in w of obstacle slot k's weight of `feature` (one of OBSTACLE_FEATURES)."""
        return self.O[k].start + OBSTACLE_FEATURES.index(feature)

    def learning_rates(self, n_steps):
        """Per-weight step factors eta of the Algorithm 2 update for trajectories of n_steps = T + 1
        samples (module docstring): 1/(T+1) for w_D, w_P, w_B, w_S, 1/T for w_C, ETA_OBSTACLE for the obstacle
        weights."""
        if int(n_steps) < 2:
            raise ValueError('trajectories need at least 2 steps')
        eta = np.full(self.size, ETA_OBSTACLE)
        eta[self.D], eta[self.C] = 1.0 / n_steps, 1.0 / (n_steps - 1)
        eta[self.P] = eta[self.B] = eta[self.S] = 1.0 / n_steps
        return eta

    def initial(self, w_D=30.0, w_C=10.0, w_E=0.0, w_P=W_P_INITIAL):
        """Initial weights of Sec. 3.5.2: w_D = 30 * 1, w_C = 10, w_E = 0, and the gripper path's w_P."""
        w = np.empty(self.size)
        w[self.D], w[self.C], w[self.E] = w_D, w_C, w_E
        w[self.P] = w_P
        return self.project(w)

    def project(self, w):
        """Euclidean projection onto the box C (Algorithm 2, weights projection) = clipping."""
        return np.clip(self.check(w), self.lower, self.upper)

    def check(self, w):
        """w as a finite float vector (size,); ValueError on another length or NaN/inf."""
        w = np.asarray(w, dtype=float).reshape(-1)
        if w.shape != (self.size,):
            raise ValueError(f'weight vector must have {self.size} entries, got {w.shape[0]}')
        if not np.all(np.isfinite(w)):
            raise ValueError('weight vector contains NaN or inf')
        return w

    def names(self):
        """Name of each entry of the weight vector, in order."""
        out = [f'w_D{j}' for j in range(self.d)] + ['w_C', 'w_P']
        for k in range(self.n_obstacles):
            out += [f'w_O{k}_{feature}' for feature in OBSTACLE_FEATURES]
        return out + ['w_B', 'w_S']


def check_groups(groups, n_spheres, n_slots=N_OBSTACLES_MAX):
    """Weight slot of each of n_spheres obstacle spheres (int array): `groups` (one object index per sphere,
    all below n_slots) or, when None, sphere k in slot k (at most n_slots spheres)."""
    if groups is None:
        if n_spheres > n_slots:
            raise ValueError(f'at most {n_slots} obstacles are supported without groups, got {n_spheres}')
        return np.arange(n_spheres)
    groups = np.asarray(groups).reshape(-1)
    if groups.shape != (n_spheres,) or not np.all(groups == np.round(groups)):
        raise ValueError(f'groups must be one integer slot per obstacle sphere ({n_spheres}), got {groups}')
    groups = groups.astype(int)
    if np.any(groups < 0) or np.any(groups >= n_slots):
        raise ValueError(f'obstacle groups must be in 0..{n_slots - 1}, got {groups.tolist()}')
    return groups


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


def path_step(ops, p, p_D):
    """Per-step term of phi_P (module docstring): -||E(y) - E(y_D)||^2 / FEATURE_SCALE^2."""
    return -sum((ops.comp(p, j) - ops.comp(p_D, j)) ** 2 for j in range(3)) / FEATURE_SCALE ** 2


def control_step(ops, y, y_prev, d):
    """Per-step term of phi_C (Eq. 3.23): -||y(t) - y(t-1)||^2."""
    return -sum((ops.comp(y, i) - ops.comp(y_prev, i)) ** 2 for i in range(d))


def soft_shortfall(ops, x):
    """Smooth min(x, 0): -SOFTNESS log(1 + exp(-x / SOFTNESS)); 0 for x >> SOFTNESS, x for x << -SOFTNESS."""
    return -SOFTNESS * ops.logaddexp(0.0 * x, -x / SOFTNESS)


def soft_floor(ops, x, bound):
    """Smooth max(x, -bound) (soft_shortfall rounding; exact far from -bound)."""
    return -bound - soft_shortfall(ops, -x - bound)


def soft_clip(ops, x, bound):
    """Smooth clip of x to [-bound, bound] from two soft_shortfall roundings (exact far from the bounds)."""
    return bound + soft_shortfall(ops, soft_floor(ops, x, bound) - bound)   # smooth min(max(x, -bound), bound)


def left_of_motion(positions, t):
    """Horizontal unit vector (2,) to the left of the path positions (N, 3) at step t (central difference;
    the whole path's direction where the path stands still)."""
    positions = np.asarray(positions, dtype=float)
    heading = positions[min(t + 1, len(positions) - 1), :2] - positions[max(t - 1, 0), :2]
    if np.linalg.norm(heading) < 1e-9:
        heading = positions[-1, :2] - positions[0, :2]
    return np.array([-heading[1], heading[0]]) / max(np.linalg.norm(heading), 1e-12)


def obstacle_lefts(p_D, obstacles):
    """(K, 2): for each obstacle sphere the left of the imitation E(y_D) = p_D where it passes closest to
    that sphere (the direction of the signed side feature, module docstring)."""
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 4)
    return np.array([left_of_motion(p_D, int(np.argmin(np.linalg.norm(p_D - ob[:3], axis=1))))
                     for ob in obstacles]).reshape(-1, 2)


def obstacle_step(ops, p, p_D, centre, radius, left):
    """Per-step obstacle features [clear, above, beside, side] of one obstacle (Eq. 3.18 as read in the
    module docstring): the soft shortfall of E(y) = p from CLEARANCE past the sphere, its top and its
    vertical cylinder, and its signed offset beside the sphere along `left` (2,), in the window of the
    imitation point p_D's distance to the obstacle."""
    diff = [ops.comp(p, j) - centre[j] for j in range(3)]
    horizontal = ops.sqrt(diff[0] ** 2 + diff[1] ** 2 + 1e-12)
    distance = ops.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2 + 1e-12)
    diff_D = [ops.comp(p_D, j) - centre[j] for j in range(3)]
    outside = ops.fmax(ops.sqrt(diff_D[0] ** 2 + diff_D[1] ** 2 + diff_D[2] ** 2 + 1e-12) - radius, 0.0)
    window = ops.exp(-outside ** 2 / (2.0 * WINDOW ** 2)) / OBSTACLE_SCALE
    reach = radius + CLEARANCE
    clear, beside = (soft_shortfall(ops, x - reach) for x in (distance, horizontal))
    above = soft_shortfall(ops, diff[2] - reach)
    half = 0.5 * CLEARANCE   # gate: 1 up to the top, 0 from CLEARANCE over it, linear between (flat below the top)
    gate = 0.5 - soft_clip(ops, diff[2] - radius - half, half) / CLEARANCE
    side = ops.tanh((diff[0] * left[0] + diff[1] * left[1]) / SIDE_WIDTH) * (reach + beside) * gate
    return [clear * window, above * window, beside * window, side * window]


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


def trajectory_features(y, y_D, sigma_D, obstacles, arm, layout=None, p=None, p_D=None, groups=None):
    """phi = [phi_D, phi_C, phi_E] of a whole trajectory y (T+1, d) (Eqs. 3.22-3.24).

    p, p_D: optional precomputed gripper positions E(y), E(y_D) (T+1, 3); groups: the weight slot of each
    obstacle sphere (check_groups; module docstring: an object of several spheres).
    """
    layout = layout or WeightLayout()
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != layout.d or y.shape[0] < 2:
        raise ValueError(f'trajectory must be (T+1, {layout.d}) with T >= 1, got {y.shape}')
    y = _check_traj('trajectory', y, y.shape)
    y_D = _check_traj('y_D', y_D, y.shape)
    sigma_D = _check_traj('Sigma_D', sigma_D, y.shape)
    obs = check_obstacles(obstacles, layout.n_obstacles if groups is None else np.inf)   # grouped: any number
    p = arm.fk_positions(y) if p is None else _check_traj('E(y)', p, (y.shape[0], 3))
    p_D = arm.fk_positions(y_D) if p_D is None else _check_traj('E(y_D)', p_D, (y.shape[0], 3))
    ops = NUMPY_OPS
    phi = np.zeros(layout.size)
    phi[layout.D] = np.sum(np.stack(imitation_step(ops, y, y_D, np.exp(-sigma_D), layout.d)), axis=1)
    phi[layout.C] = np.sum(control_step(ops, y[1:], y[:-1], layout.d))
    phi[layout.P] = np.sum(path_step(ops, p, p_D))
    for k, ob, left in zip(check_groups(groups, len(obs), layout.n_obstacles), obs, obstacle_lefts(p_D, obs)):
        phi[layout.O[k]] += np.sum(np.stack(obstacle_step(ops, p, p_D, ob[:3], ob[3], left)), axis=1)
    phi[layout.B] = np.sum(border_step(ops, p))
    phi[layout.S] = np.sum(surface_step(ops, p))
    return phi


def reward(w, phi):
    """f = w^T phi (Eq. 3.21)."""
    return float(np.dot(w, phi))


# ------------------------------------------------------------------ casadi step reward (MPC)
def casadi_step_reward(y, y_prev, y_D, exp_neg_var, p, p_D, obstacles, w, layout=None):
    """Symbolic f_t (Eq. 3.13) for one step: w^T phi_t with casadi y, p and parameter symbols.

    obstacles: casadi (K, 6) symbol/matrix of [x, y, z, radius, l_x, l_y] for the K weight slots (l: the
    left of the imitation's motion at the obstacle, obstacle_lefts);
    w: casadi vector of the layout size (inactive slots must carry zero weights).
    """
    layout = layout or WeightLayout()
    ops = CASADI_OPS
    f = 0
    for i, term in enumerate(imitation_step(ops, y, y_D, exp_neg_var, layout.d)):
        f += w[i] * term
    f += w[layout.C] * control_step(ops, y, y_prev, layout.d) + w[layout.P] * path_step(ops, p, p_D)
    for k in range(layout.n_obstacles):
        terms = obstacle_step(ops, p, p_D, [obstacles[k, j] for j in range(3)], obstacles[k, 3],
                              [obstacles[k, 4], obstacles[k, 5]])
        for j, term in enumerate(terms):
            f += w[layout.O[k].start + j] * term
    f += w[layout.B] * border_step(ops, p) + w[layout.S] * surface_step(ops, p)
    return f


def casadi_step_features(y, y_prev, y_D, exp_neg_var, p, p_D, obstacles, layout=None):
    """Symbolic per-step feature vector phi_t (casadi column), for checking against the numpy version."""
    layout = layout or WeightLayout()
    ops = CASADI_OPS
    terms = imitation_step(ops, y, y_D, exp_neg_var, layout.d)
    terms += [control_step(ops, y, y_prev, layout.d), path_step(ops, p, p_D)]
    for k in range(layout.n_obstacles):
        terms += obstacle_step(ops, p, p_D, [obstacles[k, j] for j in range(3)], obstacles[k, 3],
                               [obstacles[k, 4], obstacles[k, 5]])
    terms += [border_step(ops, p), surface_step(ops, p)]
    return ca.vertcat(*terms)
