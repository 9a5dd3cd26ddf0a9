"""Discrete Dynamic Movement Primitives (thesis Sec. 2.3.2, Eqs. 2.1-2.5).

Per Cartesian dimension y:

    tau * dv/dt = alpha_v * (beta_v * (g - y) - v) + f(x)      (2.1)
    tau * dy/dt = v                                              (2.2)
    tau * dx/dt = -alpha_x * x                                   (2.3)
    f(x) = sum_k w_k Psi_k(x) / sum_k Psi_k(x) * x               (2.4)
    Psi_k(x) = exp(-h_k (x - c_k)^2)                             (2.5)

Choices where the thesis leaves room:

* f(x) is used exactly as in Eq. 2.4, i.e. without the usual (g - y0) amplitude factor.  The forcing
  shape is therefore kept in absolute units when start/goal move, which keeps chop/saw stroke amplitudes
  when an object is shifted, and it cannot blow up on segments whose start and goal nearly coincide.
* tau is the segment duration; alpha_x = 4 so that x(tau) = exp(-4) ~ 0.018 (the forcing term still has
  authority at the end of a segment); beta_v = alpha_v / 4 (critical damping); N = 30 basis functions
  with centres equally spaced in time (c_k = exp(-alpha_x k / (N - 1))) and widths from the spacing,
  h_k = 1 / (c_{k+1} - c_k)^2 (neighbouring bases cross at exp(-1)).
* Learning: the demonstration derivatives are second-order finite differences; f_target follows from
  Eq. 2.1 with y0 / g the first / last sample; the weights of all dimensions are one batched least
  squares problem min ||Phi W - F||^2 + ridge * ||W||^2 (ridge relative to trace(Phi^T Phi) / N).
* Rollout: the transformation system is linear in (y, v) for a given f(x(t)), so it is integrated
  exactly (matrix exponential) with f linearly interpolated between samples (first-order hold).  The
  resulting second-order recurrence is evaluated with scipy.signal.lfilter, vectorised over dimensions
  and free of Python loops over time or basis functions.  The start velocity is the demonstration's
  phase velocity v0 = tau * dy/dt(0) when the demonstrated start is kept, zero for a new start, or given
  (chained segments pass the previous segment's end velocity, so they keep moving).
* Time: imitate(t, y) takes time stamps (the argument order of movement_primitives' imitate(T, Y));
  rollout ends exactly at tau, with the sample period shortened where tau is not a multiple of dt.
* Everything of a segment fit that depends only on the sample count (phase grid, basis matrix, Cholesky
  factor of the regularised Gram matrix, discretised system in closed form) is cached, because
  segmentation fits thousands of segments; the small products use einsum rather than threaded BLAS,
  whose start-up cost dominates such tiny matrices on a loaded machine.
"""
import math
from functools import lru_cache

import numpy as np
import scipy.interpolate
import scipy.linalg
import scipy.signal

DEFAULT_N_BASIS = 30
DEFAULT_ALPHA_V = 25.0
DEFAULT_ALPHA_X = 4.0
DEFAULT_RIDGE = 1e-9


def basis_centres_widths(n_basis, alpha_x):
    """Centres c_k (equally spaced in time, i.e. exponentially in phase) and widths h_k (Eq. 2.5)."""
    if n_basis < 2:
        raise ValueError(f'n_basis must be >= 2, got {n_basis}')
    centres = np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))
    spacing = np.abs(np.diff(centres))
    widths = 1.0 / np.append(spacing, spacing[-1]) ** 2
    return centres, widths


def forcing_basis(x, n_basis, alpha_x):
    """Matrix Phi with f(x) = Phi @ w: Phi_k(x) = Psi_k(x) x / sum_j Psi_j(x) (Eqs. 2.4, 2.5)."""
    centres, widths = basis_centres_widths(n_basis, alpha_x)
    x = np.asarray(x, dtype=float)
    if np.any(x < 0) or np.any(x > 1):
        raise ValueError('phase x must lie in [0, 1]')
    # for x in [exp(-alpha_x), 1] (t in [0, tau]) the nearest centre is within half a spacing, so its
    # exponent is >= -1/4 and the normalisation never divides by an underflowed sum
    psi = np.exp(-widths[None, :] * (x[:, None] - centres[None, :]) ** 2)
    return psi * (x / psi.sum(axis=1))[:, None]


@lru_cache(maxsize=4096)
def _discrete_system(step, alpha_v, beta_v):
    """Exact first-order-hold discretisation of Eqs. 2.1-2.2 for dt / tau = step.

    Returns (Phi, G0, G1): z_{k+1} = Phi z_k + G0 u_k + G1 u_{k+1} with z = (y, v) and the input
    u = alpha_v beta_v g + f, which makes the system linear time-invariant.  Closed form for the
    critically damped case beta_v = alpha_v / 4 (double eigenvalue -alpha_v / 2), matrix exponential
    otherwise.
    """
    if abs(beta_v - alpha_v / 4.0) > 1e-12 * alpha_v:
        m = np.zeros((4, 4))
        m[0, 1] = step
        m[1, 0] = -alpha_v * beta_v * step
        m[1, 1] = -alpha_v * step
        m[1, 2] = step
        m[2, 3] = 1.0
        e = scipy.linalg.expm(m)
        return e[:2, :2], e[:2, 2] - e[:2, 3], e[:2, 3]
    lam, h = -alpha_v / 2.0, step
    e, em1 = np.exp(lam * h), np.expm1(lam * h)
    phi = e * (np.eye(2) + h * np.array([[-lam, 1.0], [-lam * lam, lam]]))
    # I_m = int_0^h tau^m exp(lam tau) dtau; Phi(tau) b = exp(lam tau) (tau, 1 + lam tau)
    i0 = em1 / lam
    i1 = (h * e - i0) / lam
    i2 = (h * h * e - 2.0 * i1) / lam
    gamma = np.array([i1, i0 + lam * i1])             # int_0^h Phi(tau) b dtau (zero-order hold)
    g0 = np.array([i2, i1 + lam * i2]) / h
    return phi, g0, gamma - g0


def integrate_transformation(y0, v0, goal, forcing, step, alpha_v, beta_v, with_velocity=True):
    """Integrate Eqs. 2.1-2.2 exactly on n samples spaced dt = step * tau.

    y0, v0, goal: (D,); forcing: (n, D) values of f(x(t_k)).  Returns positions and phase velocities
    v = tau dy/dt, both (n, D) (velocities None unless with_velocity).
    """
    phi, g0, g1 = _discrete_system(float(step), float(alpha_v), float(beta_v))
    u = alpha_v * beta_v * goal[None, :] + forcing
    n = u.shape[0]
    tr, det = phi[0, 0] + phi[1, 1], phi[0, 0] * phi[1, 1] - phi[0, 1] * phi[1, 0]
    denominator = [1.0, -tr, det]
    # b_j = G0 u_j + G1 u_{j+1}: the effect of the input between samples j and j + 1 (2, n-1, D).
    b = g0[:, None, None] * u[None, :-1] + g1[:, None, None] * u[None, 1:]
    z0 = np.stack([y0, v0])
    phi_z0 = phi[:, :1] * z0[:1] + phi[:, 1:] * z0[1:]
    phi_b = phi[:, 0, None, None] * b[None, 0] + phi[:, 1, None, None] * b[None, 1]
    out = [None, None]
    for c in ((0, 1) if with_velocity else (0,)):  # position, velocity
        r = np.empty((n,) + u.shape[1:])
        r[0] = z0[c]
        if n > 1:
            r[1] = phi_z0[c] + b[c, 0] - tr * z0[c]
        if n > 2:
            r[2:] = b[c, 1:] + phi_b[c, :-1] - tr * b[c, :-1]
        out[c] = scipy.signal.lfilter([1.0], denominator, r, axis=0)
    return out[0], out[1]


@lru_cache(maxsize=512)
def _segment_model(n, n_basis, alpha_x, ridge):
    """Phase grid, basis matrix and regression matrix for a segment of n samples with tau = (n-1) dt."""
    x = np.exp(-alpha_x * np.linspace(0.0, 1.0, n))
    phi = forcing_basis(x, n_basis, alpha_x)
    gram = np.einsum('ij,ik->jk', phi, phi)   # einsum: no threaded BLAS for these small products
    reg = ridge * max(np.trace(gram) / n_basis, 1e-300)
    factor = scipy.linalg.cho_factor(gram + reg * np.eye(n_basis))
    phi.setflags(write=False)
    return phi, factor


def _check_trajectory(y, name='trajectory'):
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2:
        raise ValueError(f'{name} must have shape (n,) or (n, D), got {y.shape}')
    if y.shape[0] < 3:
        raise ValueError(f'{name} needs at least 3 samples, got {y.shape[0]}')
    if not np.all(np.isfinite(y)):
        raise ValueError(f'{name} contains NaN or inf')
    return y


def _fit_normalised(y, n_basis, alpha_v, beta_v, alpha_x, ridge):
    """Weights (N, D) and phase start velocity for y sampled on n points over tau = 1 (learning)."""
    n = y.shape[0]
    h = 1.0 / (n - 1)
    yd = np.gradient(y, h, axis=0, edge_order=2)
    ydd = np.gradient(yd, h, axis=0, edge_order=2)
    goal = y[-1]
    f_target = ydd - alpha_v * (beta_v * (goal[None, :] - y) - yd)
    phi, factor = _segment_model(n, n_basis, float(alpha_x), float(ridge))
    return scipy.linalg.cho_solve(factor, np.einsum('ij,ik->jk', phi, f_target)), yd[0]


def segment_fit_error(y, n_basis=DEFAULT_N_BASIS, alpha_v=DEFAULT_ALPHA_V, beta_v=None,
                      alpha_x=DEFAULT_ALPHA_X, ridge=DEFAULT_RIDGE):
    """Squared error sum of one DMP fitted to y (n, D) and rolled out with y's own start, goal and
    duration: sum_t sum_i (y(t)^i - y_generated(t)^i)^2 (the J of Eqs. 2.9-2.10).

    Independent of the sample period: with tau = (n - 1) dt the fit only depends on the samples.
    """
    y = _check_trajectory(y, 'segment')
    beta_v = alpha_v / 4.0 if beta_v is None else beta_v
    weights, v0 = _fit_normalised(y, n_basis, alpha_v, beta_v, alpha_x, ridge)
    phi, _ = _segment_model(y.shape[0], n_basis, float(alpha_x), float(ridge))
    gen, _ = integrate_transformation(y[0], v0, y[-1], phi @ weights, 1.0 / (y.shape[0] - 1),
                                      alpha_v, beta_v, with_velocity=False)
    return float(np.sum((gen - y) ** 2))


class DMP:
    """Multi-dimensional discrete DMP (Eqs. 2.1-2.5): one shared phase, one weight column per dimension.

    Use::

        dmp = DMP().imitate(t, y)                  # t (n,) time stamps in s, y (n, D) positions
        t2, y2, yd2 = dmp.rollout(goal=new_goal)   # same duration and sample period, new goal

    n_dims is taken from the first demonstration when not given.
    """

    def __init__(self, n_dims=None, n_basis=DEFAULT_N_BASIS, alpha_v=DEFAULT_ALPHA_V, beta_v=None,
                 alpha_x=DEFAULT_ALPHA_X, ridge=DEFAULT_RIDGE):
        if n_dims is not None and n_dims < 1:
            raise ValueError(f'n_dims must be >= 1, got {n_dims}')
        if n_basis < 2:
            raise ValueError(f'n_basis must be >= 2, got {n_basis}')
        if alpha_v <= 0 or alpha_x <= 0 or (beta_v is not None and beta_v <= 0):
            raise ValueError('alpha_v, beta_v and alpha_x must be positive')
        self.n_dims = None if n_dims is None else int(n_dims)
        self.n_basis = int(n_basis)
        self.alpha_v = float(alpha_v)
        self.beta_v = float(alpha_v / 4.0 if beta_v is None else beta_v)
        self.alpha_x = float(alpha_x)
        self.ridge = float(ridge)
        self.weights = None
        self.y0 = None
        self.goal = None
        self.v0 = None
        self.tau = None
        self.dt = None

    @property
    def fitted(self):
        """True once imitate() (or from_dict) has set the weights."""
        return self.weights is not None

    def imitate(self, t, y):
        """Learn the weights from a demonstration (Sec. 2.3.2); returns self.

        t: (n,) time stamps in seconds, strictly increasing (n >= 3); y: (n, D) or (n,) positions.
        tau becomes t[-1] - t[0].  Uniformly sampled stamps are used as they are; non-uniform ones are
        resampled onto n equidistant times by a cubic spline through the samples (the fit's finite
        differences need a uniform grid).  Raises ValueError on non-increasing or non-finite stamps, on
        NaN/inf positions, on fewer than 3 samples and on a dimension other than n_dims.
        """
        t = np.asarray(t, dtype=float)
        y = _check_trajectory(y, 'demonstration')
        if t.ndim != 1 or t.shape[0] != y.shape[0]:
            raise ValueError(f'time stamps must have shape ({y.shape[0]},) like the demonstration, got {t.shape}')
        if not np.all(np.isfinite(t)):
            raise ValueError('time stamps contain NaN or inf')
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ValueError(f'time stamps must be strictly increasing: t[{k + 1}] = {t[k + 1]} follows '
                             f't[{k}] = {t[k]}')
        if self.n_dims is None:
            self.n_dims = y.shape[1]
        if y.shape[1] != self.n_dims:
            raise ValueError(f'demonstration has {y.shape[1]} dimensions, DMP has {self.n_dims}')
        dt = float(t[-1] - t[0]) / (len(t) - 1)
        if not np.allclose(steps, dt, rtol=1e-6, atol=1e-12):
            y = scipy.interpolate.CubicSpline(t, y, axis=0)(t[0] + dt * np.arange(len(t)))
        self.weights, self.v0 = _fit_normalised(y, self.n_basis, self.alpha_v, self.beta_v,
                                                self.alpha_x, self.ridge)
        self.y0, self.goal = y[0].copy(), y[-1].copy()
        self.dt = dt
        self.tau = float(t[-1] - t[0])
        return self

    def forcing(self, x):
        """f(x) of Eq. 2.4 for phases x (n,), shape (n, D)."""
        self._require_fit()
        return forcing_basis(x, self.n_basis, self.alpha_x) @ self.weights

    def rollout(self, y0=None, goal=None, tau=None, dt=None, yd0=None):
        """Generate a trajectory (Sec. 2.3.2, trajectory generation) from y0' to g' in duration tau'.

        y0, goal: (D,) positions (default: the demonstration's start and goal); tau: duration in s (default
        the demonstration's); dt: the largest sample period in s (default the demonstration's).  The samples
        are equidistant, the first at t = 0 and the last at t = tau exactly, so the spacing is
        tau / ceil(tau / dt) <= dt.  yd0: start velocity dy/dt (D,) in units/s; by default the
        demonstration's start velocity (scaled to tau) when y0 is not given, and 0 (start at rest) when a
        new start y0 is given.  Returns (t (n,), y (n, D), yd (n, D)) with yd in units/s.
        """
        self._require_fit()
        new_start = y0 is not None
        y0 = self._vector(self.y0 if y0 is None else y0, 'y0')
        goal = self._vector(self.goal if goal is None else goal, 'goal')
        tau = self.tau if tau is None else float(tau)
        dt = self.dt if dt is None else float(dt)
        if not (np.isfinite(tau) and np.isfinite(dt) and tau > 0 and dt > 0):
            raise ValueError(f'tau and dt must be positive numbers, got tau={tau}, dt={dt}')
        n = max(int(math.ceil(tau / dt - 1e-6)), 2) + 1
        # The forcing term is held linear between integration samples; output periods coarser than the
        # demonstration's (in phase) are integrated on a k times finer grid and subsampled.
        k = max(int(math.ceil(self.tau / (self.dt * (n - 1)) - 1e-6)), 1)
        if yd0 is not None:
            v0 = self._vector(yd0, 'yd0') * tau
        else:
            v0 = np.zeros(self.n_dims) if new_start else self.v0
        x = np.exp(-self.alpha_x * np.linspace(0.0, 1.0, k * (n - 1) + 1))
        y, v = integrate_transformation(y0, v0, goal, self.forcing(x), 1.0 / (k * (n - 1)), self.alpha_v,
                                        self.beta_v)
        return np.linspace(0.0, tau, n), y[::k], v[::k] / tau

    def to_dict(self):
        """JSON-serialisable parameters (see from_dict)."""
        self._require_fit()
        return {'n_dims': self.n_dims, 'n_basis': self.n_basis, 'alpha_v': self.alpha_v,
                'beta_v': self.beta_v, 'alpha_x': self.alpha_x, 'ridge': self.ridge,
                'weights': self.weights.tolist(), 'y0': self.y0.tolist(), 'goal': self.goal.tolist(),
                'v0': self.v0.tolist(), 'tau': self.tau, 'dt': self.dt}

    @classmethod
    def from_dict(cls, d):
        """Inverse of to_dict; raises ValueError on missing or inconsistent fields."""
        try:
            dmp = cls(d['n_dims'], d['n_basis'], d['alpha_v'], d['beta_v'], d['alpha_x'], d['ridge'])
            weights = np.asarray(d['weights'], dtype=float)
            vectors = [np.asarray(d[k], dtype=float) for k in ('y0', 'goal', 'v0')]
            tau, dt = float(d['tau']), float(d['dt'])
        except (KeyError, TypeError) as exc:
            raise ValueError(f'invalid DMP dictionary: {exc!r}') from exc
        if weights.shape != (dmp.n_basis, dmp.n_dims) or any(v.shape != (dmp.n_dims,) for v in vectors):
            raise ValueError('invalid DMP dictionary: array shapes do not match n_basis / n_dims')
        if not (np.all(np.isfinite(weights)) and all(np.all(np.isfinite(v)) for v in vectors)):
            raise ValueError('invalid DMP dictionary: NaN or inf')
        dmp.weights = weights
        dmp.y0, dmp.goal, dmp.v0 = vectors
        dmp.tau, dmp.dt = tau, dt
        return dmp

    def _vector(self, v, name):
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.shape != (self.n_dims,) or not np.all(np.isfinite(v)):
            raise ValueError(f'{name} must be {self.n_dims} finite numbers, got {v}')
        return v

    def _require_fit(self):
        if not self.fitted:
            raise ValueError('DMP is not fitted: call imitate() first')
