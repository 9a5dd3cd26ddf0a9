"""Co-active rewards learning for movement adaptation (thesis Sec. 3.4.3, Algorithm 2).

After the robot executed its adapted trajectory y in context x_c (imitation y_D, Sigma_D, obstacles),
a user feedback trajectory y_bar (f*(y_bar) > f*(y)) updates the reward weights

    w <- Proj_C( w + alpha_i eta (phi(y_bar) - phi(y)) ),   alpha_i = 1 / sqrt(i),  i = 1, 2, ...

with phi = [phi_D, phi_C, phi_E] of reward_features (Eqs. 3.22-3.24), eta the per-group step factors
WeightLayout.learning_rates (1/(T+1) for w_D, w_P, w_B, w_S, 1/T for w_C, ETA_OBSTACLE = 1.5 for the
obstacle weights: the reading of reward_features' docstring that keeps one feedback from collapsing w_D)
and C the box of Sec. 3.5.2
(w_D in [1,100]^d, w_C in [1,100], w_E in [0,100] but the signed direction weights w_side in [-100, 100]); the
Euclidean projection onto a box is clipping.  The learning error of Sec. 3.5.2 is
e(i) = 1/T sum_{t=0..T} ||y_bar(t) - y(t)||^2.

The learner keeps the weights, the last adapted trajectory with its context and the full history of
updates, and writes them after every change as one new version of its file (storage.write_version, the
newest KEEP versions kept); a new learner on the same path continues from the newest version that can be
read (storage.read_latest sets unreadable ones aside). Each update records the id of its feedback, the
content id of y_bar and of the adapted trajectory it corrects, in the same write, so a retried feedback
(after a crash before the reply) can be recognised and return its recorded update instead of being applied
again (feedback(idempotent=True); the adapted trajectory's id includes its source, e.g. the message stamp,
so the same trajectory adapted again is a new one).  Invalid feedback raises ValueError and changes nothing.
"""
import numpy as np

from manip_learning_ros import storage
from manip_learning_ros.adaptation.reward_features import (WeightLayout, check_groups, check_obstacles,
                                                            trajectory_features)

FORMAT = 'coactive_learner/3'   # /3: the obstacle weights [clear, above, beside, side] (reward_features)
KEEP = 3


def learning_error(y_bar, y):
    """e(i) = 1/T sum_t ||y_bar(t) - y(t)||^2 over t = 0..T (Sec. 3.5.2)."""
    y_bar, y = np.asarray(y_bar, dtype=float), np.asarray(y, dtype=float)
    return float(np.sum((y_bar - y) ** 2) / (y.shape[0] - 1))


class CoactiveLearner:
    """Weights, last adapted trajectory and update history of Algorithm 2, persisted at `path`."""

    def __init__(self, path=None, arm=None, layout=None, initial_weights=None, warn=None):
        self.layout = layout or WeightLayout()
        self.path = path
        self._arm = arm
        self.weights = self.layout.initial() if initial_weights is None else \
            self.layout.check(initial_weights).copy()
        self.iteration = 0
        self.history = []
        self.last = None
        self.version = None
        if path is not None:
            self.version = storage.read_latest(path, self._load, warn)[1]

    @property
    def arm(self):
        """The BaxterArm used for the features (created on first use)."""
        if self._arm is None:
            from manip_learning_ros.robot.kinematics import BaxterArm
            self._arm = BaxterArm()
        return self._arm

    # ------------------------------------------------------------------ robot side
    def set_adapted(self, y, y_D, sigma_D, obstacles, source=None, groups=None):
        """Record the robot's last adapted trajectory y (T+1, d) and its context (y_D, Sigma_D, obstacles;
        groups: the weight slot of each obstacle sphere, reward_features.check_groups, default one per sphere).
        source: what tells this adaptation from an identical earlier one (e.g. the message stamp); the same
        trajectory from the same source again (a re-delivery) changes nothing."""
        y = self._check_traj('adapted trajectory', y)
        y_D = self._check_traj('y_D', y_D, y.shape)
        sigma_D = self._check_traj('Sigma_D', sigma_D, y.shape)
        if np.any(sigma_D < 0):
            raise ValueError('Sigma_D must be non-negative')
        obs = check_obstacles(obstacles, self.layout.n_obstacles if groups is None else np.inf)   # grouped: any number
        groups = check_groups(groups, len(obs), self.layout.n_obstacles)
        grouped = () if np.array_equal(groups, np.arange(len(obs))) else (groups,)   # one object per sphere: as before
        adapted_id = storage.content_id(y, y_D, sigma_D, obs, source, *grouped)
        if self.last is not None and self.last['id'] == adapted_id:
            return
        self.last = {'y': y, 'y_D': y_D, 'sigma_D': sigma_D, 'obstacles': obs, 'groups': groups, 'id': adapted_id}
        self._save()

    # ------------------------------------------------------------------ user side (Algorithm 2)
    def feedback(self, y_bar, idempotent=False):
        """Apply one update of Algorithm 2 with feedback y_bar for the last adapted trajectory.

        Returns the history record {iteration, alpha, error, phi_feedback, phi_adapted, weights_before,
        weights_after, feedback_id, ...}.  idempotent=True (a service whose caller may retry): a feedback
        whose id (content id of y_bar and of the adapted trajectory's id) a recorded update has returns that
        record, with repeated=True, and nothing changes.  Raises ValueError (no state change) when there is
        no adapted trajectory or y_bar has the wrong joint count / length or contains NaN.
        """
        if self.last is None:
            raise ValueError('no adapted trajectory to compare the feedback with (call set_adapted first)')
        y = self.last['y']
        y_bar = self._check_traj('feedback trajectory', y_bar, y.shape)
        feedback_id = storage.content_id(y_bar, self.last['id'])
        for rec in self.history if idempotent else ():
            if rec.get('feedback_id') == feedback_id:
                return dict(rec, repeated=True)
        ctx = (self.last['y_D'], self.last['sigma_D'], self.last['obstacles'])
        p_D = self.arm.fk_positions(ctx[0])
        groups = self.last['groups']
        phi_bar = trajectory_features(y_bar, *ctx, self.arm, self.layout, p_D=p_D, groups=groups)
        phi_y = trajectory_features(y, *ctx, self.arm, self.layout, p_D=p_D, groups=groups)
        i = self.iteration + 1
        alpha = 1.0 / np.sqrt(i)
        before = self.weights.copy()
        eta = self.layout.learning_rates(y.shape[0])
        after = self.layout.project(before + alpha * eta * (phi_bar - phi_y))
        record = {'iteration': i, 'alpha': alpha, 'eta': eta, 'error': learning_error(y_bar, y),
                  'feedback': y_bar, 'adapted': y, 'obstacles': ctx[2],
                  'phi_feedback': phi_bar, 'phi_adapted': phi_y,
                  'weights_before': before, 'weights_after': after, 'feedback_id': feedback_id}
        self.weights, self.iteration = after, i
        self.history.append(record)
        try:
            self._save()
        except BaseException:
            self.weights, self.iteration = before, i - 1
            self.history.pop()
            raise
        return record

    def errors(self):
        """Learning curve e(i) over the recorded iterations."""
        return [rec['error'] for rec in self.history]

    # ------------------------------------------------------------------ validation / persistence
    def _check_traj(self, name, a, shape=None):
        a = np.asarray(a, dtype=float)
        if a.ndim != 2 or a.shape[1] != self.layout.d:
            raise ValueError(f'{name} must be (T+1, {self.layout.d}) joint positions, got shape {a.shape}')
        if shape is not None and a.shape != shape:
            raise ValueError(f'{name} has {a.shape[0]} steps, expected {shape[0]}')
        if a.shape[0] < 2:
            raise ValueError(f'{name} needs at least 2 steps')
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{name} contains NaN or inf')
        return a.copy()

    def to_dict(self):
        """JSON-able state: layout, weights, iteration, last update and history; see from_dict."""
        last = None if self.last is None else {k: v if k == 'id' else v.tolist() for k, v in self.last.items()}
        return {'format': FORMAT, 'd': self.layout.d, 'n_obstacles': self.layout.n_obstacles,
                'weight_names': self.layout.names(), 'weights': self.weights.tolist(),
                'iteration': self.iteration, 'last': last, 'history': self.history}

    def _save(self):
        if self.path is not None:
            self.version = storage.write_version(self.path, self.to_dict(), keep=KEEP)

    def _load(self, data):
        """Take the state of a stored document (the check of storage.read_latest): True, or ValueError (or
        KeyError, TypeError) leaving the learner unchanged when it is not a learner file of this layout."""
        if data.get('format') != FORMAT:
            raise ValueError(f'{self.path}: not a co-active learner file (format {data.get("format")!r})')
        if data.get('d') != self.layout.d or data.get('n_obstacles') != self.layout.n_obstacles:
            raise ValueError(f'{self.path}: layout d={data.get("d")}, n_obstacles={data.get("n_obstacles")} '
                             f'does not match d={self.layout.d}, n_obstacles={self.layout.n_obstacles}')
        weights = self.layout.check(data['weights']).copy()
        iteration = int(data['iteration'])
        history = [{k: (np.asarray(v) if isinstance(v, list) else v) for k, v in rec.items()}
                   for rec in data.get('history', [])]
        last = data.get('last')
        if last is not None:
            arrays = {k: np.asarray(last[k], dtype=float) for k in ('y', 'y_D', 'sigma_D')}
            arrays['obstacles'] = np.asarray(last['obstacles'], dtype=float).reshape(-1, 4)
            arrays['groups'] = check_groups(last.get('groups'), len(arrays['obstacles']), self.layout.n_obstacles)
            # files written before adaptations had ids: the id of the content alone
            arrays['id'] = str(last.get('id') or storage.content_id(*(arrays[k] for k in ('y', 'y_D', 'sigma_D',
                                                                                             'obstacles')), None))
            last = arrays
        self.weights, self.iteration, self.history, self.last = weights, iteration, history, last
        return True
