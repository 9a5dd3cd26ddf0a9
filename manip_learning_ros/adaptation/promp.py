"""Probabilistic Movement Primitives for movement imitation (thesis Sec. 3.4.1, Eqs. 3.1-3.5).

A trajectory {y(t)}, t = 0..T (T = n_steps phase steps, not a duration), of a d-DOF arm (joint space) is
modelled per dimension as
y_i(t) = psi(t)^T w_i + eps_y (Eq. 3.1) with n normalised Gaussian basis functions over the phase
s = t / T in [0, 1].  The weight vector is stacked per joint, w = [w_1^T, ..., w_d^T]^T, so that
Psi(t) = diag(psi(t), ..., psi(t)) (Eq. 3.2).

Choices where the thesis leaves room:

* Time normalisation: every demonstration is resampled by linear interpolation over its normalised
  time (stamps - stamps[0]) / duration onto T + 1 equidistant phase points, t = 0..T (the thesis
  indexes trajectories t = 0..T, so a "T = 200 step" trajectory has 201 samples).
* Per-demonstration weights by ridge regression; sigma_y^2 is the maximum-likelihood residual variance
  of those fits (with a floor).
* The weight distribution N(mu_w, Sigma_w) is the maximum-likelihood estimate regularised so that few
  demonstrations still give a positive definite covariance: the sample covariance is shrunk toward its
  diagonal and a small isotropic prior variance is added,
  Sigma_w = (1 - lam) S + lam diag(S) + prior_var I.
* Conditioning (Eq. 3.5) on Y* = [y_0*, y_T*] with accuracy Sigma_y* = target_variance I (a variance,
  default 1e-8 rad^2).  condition() gives the conditioned mean and variance on the model's own T + 1 phase
  points or at any phases s in [0, 1] (for times t of a movement of duration D, s = t / D).
  Psi*, Sigma_w Psi* and the per-step products Psi(t)^T Sigma_w Psi* are precomputed at fit time, so a
  conditioning is a 14x14 solve plus a few small einsums (well under 1 ms).
  Sigma_D(t) = diag(Psi(t)^T Sigma_w' Psi(t)) + sigma_y^2 (Eqs. 3.2-3.4).
"""
import numpy as np


def resample_demo(stamps, positions, n_steps=200):
    """Time-normalise one demonstration onto n_steps + 1 equidistant phase points (Sec. 3.5.1).

    stamps: (N,) strictly increasing times in s; positions: (N, d).  Returns (n_steps + 1, d).
    """
    stamps = np.asarray(stamps, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or stamps.ndim != 1 or stamps.shape[0] != positions.shape[0]:
        raise ValueError(f'demo needs stamps (N,) and positions (N, d); got {stamps.shape} and '
                         f'{positions.shape}')
    if positions.shape[0] < 2:
        raise ValueError('demo needs at least 2 samples')
    if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(positions))):
        raise ValueError('demo contains NaN or inf')
    if np.any(np.diff(stamps) <= 0):
        raise ValueError('demo stamps must be strictly increasing')
    phase = (stamps - stamps[0]) / (stamps[-1] - stamps[0])
    grid = np.linspace(0.0, 1.0, n_steps + 1)
    return np.stack([np.interp(grid, phase, positions[:, j]) for j in range(positions.shape[1])], axis=1)


def basis_matrix(n_basis, phase, width=None):
    """Normalised Gaussian basis functions psi(s) at phases s (m,) in [0, 1], shape (m, n_basis) (Eq. 3.1)."""
    s = np.asarray(phase, dtype=float)
    centres = np.linspace(0.0, 1.0, n_basis)
    if width is None:
        width = (1.0 / max(n_basis - 1, 1)) ** 2
    raw = np.exp(-(s[:, None] - centres[None, :]) ** 2 / (2.0 * width))
    return raw / raw.sum(axis=1, keepdims=True)


class ProMP:
    """ProMP over d dimensions (joints) with n_basis basis functions each (Sec. 3.4.1).

    Use::

        promp = ProMP().fit([(stamps, positions), ...])     # stamps (N,) s, positions (N, d); d from the data
        mean, var = promp.condition(y0, yT)                   # (n_steps + 1, d) each, var in units^2
        mean, var = promp.condition(y0, yT, phase=t / duration)   # at the times t of a movement

    n_steps: number of phase steps T of the normalised trajectory (T + 1 samples), not a duration.
    """

    def __init__(self, n_basis=10, n_steps=200, d=None, ridge=1e-8, shrinkage=0.1, prior_var=1e-6,
                 min_sigma_y=1e-4):
        if n_basis < 2 or n_steps < 2 or (d is not None and d < 1):
            raise ValueError('need n_basis >= 2, n_steps >= 2, d >= 1')
        if not 0.0 <= shrinkage <= 1.0:
            raise ValueError('shrinkage must be in [0, 1]')
        self.n_basis, self.n_steps = int(n_basis), int(n_steps)
        self.d = None if d is None else int(d)
        self.ridge, self.shrinkage, self.prior_var = float(ridge), float(shrinkage), float(prior_var)
        self.min_sigma_y = float(min_sigma_y)
        self.phi = basis_matrix(self.n_basis, np.linspace(0.0, 1.0, self.n_steps + 1))
        self.mu_w = None
        self.sigma_w = None
        self.sigma_y = None
        self.n_demos = 0

    # ---------------------------------------------------------------- learning (Sec. 3.4.1.1)
    def fit(self, demos):
        """Learn N(mu_w, Sigma_w) from demos: list of (stamps (N,) in s, positions (N, d)) pairs or dicts
        with those keys; returns self.  d is taken from the first demonstration when not given."""
        trajs, d = [], self.d
        for k, demo in enumerate(demos):
            if isinstance(demo, dict):
                stamps, positions = demo.get('stamps'), demo.get('positions')
            else:
                stamps, positions = demo
            positions = np.asarray(positions, dtype=float)
            if d is None and positions.ndim == 2:
                d = positions.shape[1]
            if positions.ndim != 2 or positions.shape[1] != d:
                raise ValueError(f'demo {k}: positions must be (N, {d}), got {positions.shape}')
            trajs.append(resample_demo(stamps, positions, self.n_steps))
        if len(trajs) < 2:
            raise ValueError('ProMP needs at least 2 demonstrations')
        self.d = d
        Y = np.stack(trajs)                                   # (N, T+1, d)
        A = self.phi.T @ self.phi + self.ridge * np.eye(self.n_basis)
        W = np.linalg.solve(A, np.einsum('tn,ktd->knd', self.phi, Y))   # (N, n, d)
        resid = Y - np.einsum('tn,knd->ktd', self.phi, W)
        self.sigma_y = max(float(np.sqrt(np.mean(resid ** 2))), self.min_sigma_y)
        w = W.transpose(0, 2, 1).reshape(len(trajs), -1)      # stacked per joint [w_1, ..., w_d]
        self.mu_w = w.mean(axis=0)
        S = np.cov(w, rowvar=False, bias=True)
        self.sigma_w = ((1.0 - self.shrinkage) * S + self.shrinkage * np.diag(np.diag(S))
                        + self.prior_var * np.eye(S.shape[0]))
        self.n_demos = len(trajs)
        self._precompute()
        return self

    def _precompute(self):
        n, d = self.n_basis, self.d
        # Psi* = [Psi(0), Psi(T)] (nd x 2d); block structure: Psi(t)[j*n:(j+1)*n, j] = psi(t).
        psi_star = np.zeros((n * d, 2 * d))
        for j in range(d):
            psi_star[j * n:(j + 1) * n, j] = self.phi[0]
            psi_star[j * n:(j + 1) * n, d + j] = self.phi[-1]
        self._psi_star = psi_star
        self._sw_ps = self.sigma_w @ psi_star                           # (nd, 2d)
        self._ps_sw_ps = psi_star.T @ self._sw_ps                       # (2d, 2d)
        self._ps_mu = psi_star.T @ self.mu_w                            # (2d,)
        self._sw_blocks = np.stack([self.sigma_w[j * n:(j + 1) * n, j * n:(j + 1) * n] for j in range(d)])
        self._grid = self._at(self.phi)

    def _at(self, psi):
        """G (m d, 2d) with G[t d + j] = (Psi(t)^T Sigma_w Psi*)[j], prior mean and variance (m, d) at the
        phases whose basis rows are psi (m, n)."""
        n, d = self.n_basis, self.d
        G = np.einsum('tn,jnk->tjk', psi, self._sw_ps.reshape(d, n, 2 * d)).reshape(-1, 2 * d)
        mean = psi @ self.mu_w.reshape(d, n).T
        var = np.einsum('tn,jnm,tm->tj', psi, self._sw_blocks, psi)
        return G, mean, var

    def _require_fit(self):
        if self.mu_w is None:
            raise ValueError('ProMP is not trained')

    def prior(self):
        """Mean (n_steps + 1, d) and variance (n_steps + 1, d) of the learned trajectory distribution (Eq. 3.4)."""
        self._require_fit()
        _, mean, var = self._grid
        return mean.copy(), var + self.sigma_y ** 2

    # ---------------------------------------------------------------- generation (Sec. 3.4.1.2)
    def condition(self, y0, yT, target_variance=1e-8, phase=None):
        """Condition on initial state y0 (d,) and target yT (d,) reached with variance Sigma_y* (Eq. 3.5).

        target_variance: Sigma_y* in units^2 (scalar or (d,)).  phase: (m,) phases in [0, 1] at which to
        return the result (default: the model's n_steps + 1 points; for times t in s of a movement of
        duration D pass t / D).  Returns y_D (m, d) and Sigma_D (m, d), the per-step diagonal variance.
        """
        self._require_fit()
        y0 = np.asarray(y0, dtype=float).reshape(-1)
        yT = np.asarray(yT, dtype=float).reshape(-1)
        if y0.shape != (self.d,) or yT.shape != (self.d,):
            raise ValueError(f'y0 and yT must have {self.d} entries, got {y0.shape} and {yT.shape}')
        if not (np.all(np.isfinite(y0)) and np.all(np.isfinite(yT))):
            raise ValueError('y0 / yT contain NaN or inf')
        s = np.broadcast_to(np.asarray(target_variance, dtype=float), (self.d,))
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError('target_variance must be positive')
        if phase is None:
            G, prior_mean, prior_var = self._grid
        else:
            phase = np.asarray(phase, dtype=float).reshape(-1)
            if not np.all(np.isfinite(phase)) or np.any(phase < 0.0) or np.any(phase > 1.0):
                raise ValueError('phase must lie in [0, 1] (times divided by the movement duration)')
            G, prior_mean, prior_var = self._at(basis_matrix(self.n_basis, phase))
        M = self._ps_sw_ps + np.diag(np.concatenate([s, s]))
        innov = np.concatenate([y0, yT]) - self._ps_mu
        GM = G @ np.linalg.inv(M)                                       # (m d, 2d)
        m = prior_mean.shape[0]
        mean = prior_mean + (GM @ innov).reshape(m, self.d)
        var = prior_var - np.sum(GM * G, axis=1).reshape(m, self.d)
        return mean, np.maximum(var, 0.0) + self.sigma_y ** 2

    def conditioned_weights(self, y0, yT, target_variance=1e-8):
        """mu_w' (n_basis d,) and Sigma_w' (n_basis d, n_basis d) of Eq. 3.5 (condition() is the fast path)."""
        self._require_fit()
        s = np.broadcast_to(np.asarray(target_variance, dtype=float), (self.d,))
        M = self._ps_sw_ps + np.diag(np.concatenate([s, s]))
        K = np.linalg.solve(M, self._sw_ps.T).T
        mu = self.mu_w + K @ (np.concatenate([np.ravel(y0), np.ravel(yT)]) - self._ps_mu)
        return mu, self.sigma_w - K @ self._sw_ps.T

    # ---------------------------------------------------------------- persistence
    def to_dict(self):
        """JSON-able description (use storage.atomic_write_json)."""
        self._require_fit()
        return {'type': 'ProMP', 'n_basis': self.n_basis, 'n_steps': self.n_steps, 'd': self.d, 'ridge': self.ridge,
                'shrinkage': self.shrinkage, 'prior_var': self.prior_var, 'min_sigma_y': self.min_sigma_y,
                'mu_w': self.mu_w.tolist(), 'sigma_w': self.sigma_w.tolist(), 'sigma_y': self.sigma_y,
                'n_demos': self.n_demos}

    @classmethod
    def from_dict(cls, data):
        """Inverse of to_dict; validates shapes and positive definiteness (files of earlier versions
        name n_steps 'T')."""
        try:
            n_steps = data['n_steps'] if 'n_steps' in data else data['T']
            obj = cls(n_basis=data['n_basis'], n_steps=n_steps, d=data['d'], ridge=data['ridge'],
                      shrinkage=data['shrinkage'], prior_var=data['prior_var'],
                      min_sigma_y=data['min_sigma_y'])
            mu = np.asarray(data['mu_w'], dtype=float)
            sw = np.asarray(data['sigma_w'], dtype=float)
            sigma_y = float(data['sigma_y'])
        except (KeyError, TypeError) as exc:
            raise ValueError(f'invalid ProMP dict: {exc}') from exc
        nd = obj.n_basis * obj.d
        if mu.shape != (nd,) or sw.shape != (nd, nd):
            raise ValueError(f'invalid ProMP dict: mu_w {mu.shape}, sigma_w {sw.shape}, expected ({nd},)')
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(sw)) and np.isfinite(sigma_y)):
            raise ValueError('invalid ProMP dict: NaN or inf')
        try:
            np.linalg.cholesky(sw)
        except np.linalg.LinAlgError as exc:
            raise ValueError('invalid ProMP dict: sigma_w is not positive definite') from exc
        obj.mu_w, obj.sigma_w, obj.sigma_y = mu, sw, sigma_y
        obj.n_demos = int(data.get('n_demos', 0))
        obj._precompute()
        return obj
