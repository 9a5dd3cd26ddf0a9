"""Hand-tracker ingest: data acquisition from markerless demonstrations (thesis Sec. 2.3.1).

Input: frames of the FORTH Kinect hand tracker (3-D palm, thumb-tip and index-tip positions, ~30 fps, in the
Kinect camera frame, metres) as a :class:`TrackerSession`. Output of :func:`process_session`: one result per
demonstration, either an accepted :class:`Demonstration` (uniform stamps, smoothed palm/thumb/index in the robot
frame, finger gap) or a :class:`Rejection` with the reason. A bad demonstration never costs a good one.

Pipeline of Sec. 2.3.1, per demonstration, and the choices made where the thesis is silent:

1. Stamps (:func:`sanitize_stamps`): frames without a finite stamp are dropped; out-of-order frames (transport
   reordering) are sorted back in time; repeated stamps keep the first valid frame. More than
   ``max_disorder_fraction`` reordered or repeated frames means a merged or corrupt recording: rejected. The
   median frame rate must be within a factor ``rate_tolerance`` of ``rate`` (catches stamps in ms / ns).
2. Units (:func:`check_units`): a session declaring ``units='mm'`` is converted to metres. Positions are then
   checked against the Kinect depth range (median palm distance from the camera in
   [``min_camera_range``, ``max_camera_range``]); millimetres declared as metres are rejected with that reason.
3. Dropouts (:func:`point_valid`, :func:`mark_outliers`, :func:`repair_dropouts`, :func:`bridge_fingers`):
   palm and fingertips are judged separately. A point is missing in a frame if any of its coordinates is
   NaN/inf; a whole frame is a dropout if its confidence is below ``min_confidence`` (NaN confidence = not
   reported). A point jumping more than ``outlier_jump`` from the running median of its own valid frames is
   a tracking glitch and counts as missing. Leading/trailing frames without a palm are trimmed. The palm is
   resampled on a uniform grid at ``rate`` (this also fills missing frames) by linear interpolation between
   its valid frames; a palm gap longer than ``max_gap`` cannot be repaired and rejects the demonstration.
   A fingertip hidden by the hand (any real tracker loses fingertips at contact) is bridged from the hand
   geometry: its offset from the palm is interpolated linearly across the gap and added to the repaired
   palm, so the tip moves with the hand; at the ends the nearest offset is held. A fingertip gap longer
   than ``max_finger_gap`` rejects the demonstration with the tip, the time and the length. Every bridged
   grid sample is marked (``Demonstration.repaired``) and every bridged gap is listed in
   ``source['bridged']`` (point, start, length).
   Demonstrations shorter than ``min_duration``, or whose palm never gets farther than ``min_travel`` from
   where it started (a resting hand), are rejected.
4. Camera to robot base (:func:`transform_points`): p_base = R p_cam + t with the extrinsics T_base_camera
   (4x4, or translation + quaternion, from config). Robot base frame as Baxter's: x forward, y left, z up,
   origin at the robot body centre.
5. Relative to the demonstrator's body centre (:func:`relative_to_body_centre`): the demonstrator's body centre
   c_d is fixed during the demonstration and given in config in the robot base frame (:class:`BodyFrame`).
   The trajectory relative to it, d = p_base - c_d, is reproduced by the robot relative to its own body centre
   c_r (the base origin by default): p_robot = c_r + M d. M maps the demonstrator's body axes onto the
   robot's. For a demonstrator facing the robot across a table (the thesis set-up, Kinect on Baxter) the
   default is the mirror mapping M = diag(-1, 1, 1): "towards the demonstrator's front" becomes "towards the
   robot's front", and the demonstrator's right hand (on the robot's left, +y) drives Baxter's left arm, as
   in front of a mirror. ``'rotate_facing'`` (diag(-1, -1, 1), anatomical imitation) and ``'identity'``
   (demonstrator standing beside the robot, looking the same way) are the other named choices; any orthogonal
   3x3 is accepted. The learner gets p_robot, in the robot base frame.
6. Moving-average smoothing (:func:`moving_average`): centred window of ``smoothing_window`` frames, shrunk
   symmetrically at the ends so the first and last samples (DMP start and goal) are not biased.
7. Finger gap (:func:`finger_gap`): ||thumb - index|| of the smoothed tips (invariant under steps 4-5).
8. Workspace (:func:`workspace_warnings`): an accepted demonstration whose palm (robot frame) leaves the box
   [``workspace_min``, ``workspace_max``] (default: where Baxter's left arm reaches with the gripper pointing
   down, measured with robot.kinematics) carries a warning with the share of samples outside and the largest
   excursion: positions in a wrong frame or a demonstrator working far from the robot's reach. The data is
   never moved or scaled to hide it.

Splitting a session into demonstrations (:func:`split_session`): if the session carries demonstration
indices (a ``demo`` column >= 0), frames are grouped by index (order of first appearance) and frames with a
negative index (between demonstrations) are dropped. Otherwise the session is split in recording order
wherever two consecutive frames with a valid palm are more than ``split_gap`` apart in time: a pause of the recording, a
clock jump, or a tracking loss longer than ``split_gap`` (the dropout frames of that loss are the separator).
With ``rest_split`` set (s), a session without indices is also split in the middle of every interior rest:
the palm (camera frame) moving slower than ``rest_speed`` for at least ``rest_split`` seconds, as when the
demonstrator lowers the hand between demonstrations while the tracker keeps tracking, with at least
``min_duration`` of movement on both sides (choose ``rest_split`` longer than the grasp and release dwells,
e.g. 2 s).
"""
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import median_filter
from scipy.spatial.transform import Rotation

UNKNOWN_DEMO = -1
POINTS = ('palm', 'thumb', 'index')
# Baxter's left arm, gripper pointing down, 0.05 rad inside the joint limits (robot base frame, m): the bounding
# box, widened by one grid step, of the IK-reachable points of a 10 cm grid over x 0..1.3, y -0.4..1.0,
# z -0.4..0.8 (782 points reachable within x 0..0.8, y -0.4..1.0, z -0.4..0.5; robot.kinematics.BaxterArm)
WORKSPACE_MIN = (-0.1, -0.5, -0.5)
WORKSPACE_MAX = (0.9, 1.1, 0.6)
_STAMP_EPS = 1e-4        # stamps closer than this (s) are the same frame
_MIRROR_FACING = np.diag([-1.0, 1.0, 1.0])
NAMED_MAPPINGS = {
    'mirror_facing': _MIRROR_FACING,
    'rotate_facing': np.diag([-1.0, -1.0, 1.0]),
    'identity': np.eye(3),
}


class IngestRejection(ValueError):
    """A demonstration that cannot be repaired; the message is the rejection reason."""


def _points(name, value, n=None):
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f'({n}, 3)' if n is not None else '(N, 3)'
        raise ValueError(f'{name} must have shape {want}, got {arr.shape}')
    return arr


@dataclass(eq=False)
class TrackerSession:
    """Recorded or live tracker frames (camera frame): stamps (N,) in s, palm/thumb/index (N, 3).

    confidence (N,) in [0, 1] (NaN = not reported, default 1), demo (N,) demonstration index (-1 = not given),
    units 'm' or 'mm' as declared by the source.
    """
    stamps: np.ndarray
    palm: np.ndarray
    thumb: np.ndarray
    index: np.ndarray
    confidence: np.ndarray = None
    demo: np.ndarray = None
    units: str = 'm'
    frame_id: str = 'kinect_rgb_optical_frame'
    name: str = 'session'
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.stamps = np.asarray(self.stamps, dtype=float)
        if self.stamps.ndim != 1:
            raise ValueError(f'stamps must have shape (N,), got {self.stamps.shape}')
        n = self.stamps.shape[0]
        self.palm = _points('palm', self.palm, n)
        self.thumb = _points('thumb', self.thumb, n)
        self.index = _points('index', self.index, n)
        self.confidence = (np.ones(n) if self.confidence is None
                           else np.asarray(self.confidence, dtype=float))
        if self.confidence.shape != (n,):
            raise ValueError(f'confidence must have shape ({n},), got {self.confidence.shape}')
        demo = np.full(n, UNKNOWN_DEMO) if self.demo is None else np.asarray(self.demo)
        if demo.shape != (n,):
            raise ValueError(f'demo must have shape ({n},), got {demo.shape}')
        if demo.dtype.kind == 'f':
            if not np.all(np.isfinite(demo) & (demo == np.round(demo))):
                raise ValueError('demo indices must be integers')
        elif demo.dtype.kind not in 'iu':
            raise ValueError(f'demo indices must be integers, got dtype {demo.dtype}')
        self.demo = demo.astype(np.int64)
        if self.units not in ('m', 'mm'):
            raise ValueError(f"units must be 'm' or 'mm', got {self.units!r}")

    def __len__(self):
        return self.stamps.shape[0]

    def subset(self, rows):
        """The session restricted to rows (index array or boolean mask), same metadata."""
        return TrackerSession(self.stamps[rows], self.palm[rows], self.thumb[rows], self.index[rows],
                              self.confidence[rows], self.demo[rows], self.units, self.frame_id, self.name,
                              dict(self.meta))


@dataclass(eq=False)
class Extrinsics:
    """Pose of the Kinect camera frame in the robot base frame, T_base_camera (4x4)."""
    matrix: np.ndarray
    parent_frame: str = 'base'
    child_frame: str = 'kinect_rgb_optical_frame'

    def __post_init__(self):
        m = np.asarray(self.matrix, dtype=float)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ValueError(f'extrinsics matrix must be a finite 4x4, got shape {m.shape}')
        if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            raise ValueError(f'extrinsics matrix bottom row must be [0, 0, 0, 1], got {m[3].tolist()}')
        r = m[:3, :3]
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0.0:
            raise ValueError('extrinsics rotation block is not a proper rotation (orthonormal, det +1)')
        self.matrix = m

    @classmethod
    def from_translation_quaternion(cls, translation, quaternion, **frames):
        """From translation (3,) and unit quaternion (x, y, z, w), the ROS/tf2 convention."""
        t = np.asarray(translation, dtype=float)
        q = np.asarray(quaternion, dtype=float)
        if t.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ValueError('extrinsics need a finite translation (3,) and quaternion (x, y, z, w)')
        if abs(np.linalg.norm(q) - 1.0) > 1e-2:
            raise ValueError(f'extrinsics quaternion is not a unit quaternion (norm {np.linalg.norm(q):.4f})')
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        m[:3, 3] = t
        return cls(m, **frames)

    @classmethod
    def from_dict(cls, d):
        """From {'matrix': 4x4} or {'translation': [x, y, z], 'rotation': [qx, qy, qz, qw]} (+ frame names)."""
        if not isinstance(d, dict):
            raise ValueError(f'extrinsics config must be a mapping, got {type(d).__name__}')
        frames = {k: str(d[k]) for k in ('parent_frame', 'child_frame') if k in d}
        if 'matrix' in d:
            return cls(np.asarray(d['matrix'], dtype=float), **frames)
        if 'translation' in d and 'rotation' in d:
            return cls.from_translation_quaternion(d['translation'], d['rotation'], **frames)
        raise ValueError("extrinsics config needs 'matrix' or 'translation' and 'rotation' (quaternion x, y, z, w)")

    @property
    def rotation(self):
        """Rotation (3, 3) of the camera frame in the parent (robot base) frame."""
        return self.matrix[:3, :3]

    @property
    def translation(self):
        """Position (3,) in m of the camera origin in the parent (robot base) frame."""
        return self.matrix[:3, 3]

    def quaternion(self):
        """Unit quaternion (x, y, z, w) of the rotation."""
        return Rotation.from_matrix(self.rotation).as_quat()

    def to_dict(self):
        """YAML-able form: frames, translation (m) and rotation quaternion [x, y, z, w]."""
        return {'parent_frame': self.parent_frame, 'child_frame': self.child_frame,
                'translation': self.translation.tolist(), 'rotation': self.quaternion().tolist()}

    def inverse(self):
        """T_camera_base."""
        m = np.eye(4)
        m[:3, :3] = self.rotation.T
        m[:3, 3] = -self.rotation.T @ self.translation
        return Extrinsics(m, self.child_frame, self.parent_frame)

    def apply(self, points):
        """Points (N, 3) in the child frame expressed in the parent frame."""
        return transform_points(self, points)


@dataclass(eq=False)
class BodyFrame:
    """Body centres for the relative-trajectory step (Sec. 2.3.1), all in the robot base frame.

    demonstrator_centre: the demonstrator's body centre c_d (fixed during the demonstration);
    robot_centre: the point c_r the robot reproduces the relative movement about (default base origin);
    mapping: 3x3 orthogonal M or a name in NAMED_MAPPINGS (default 'mirror_facing').
    """
    demonstrator_centre: np.ndarray
    robot_centre: np.ndarray = None
    mapping: np.ndarray = 'mirror_facing'

    def __post_init__(self):
        self.demonstrator_centre = np.asarray(self.demonstrator_centre, dtype=float)
        self.robot_centre = (np.zeros(3) if self.robot_centre is None
                             else np.asarray(self.robot_centre, dtype=float))
        for name, c in (('demonstrator_centre', self.demonstrator_centre), ('robot_centre', self.robot_centre)):
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                raise ValueError(f'{name} must be a finite 3-vector, got {c.tolist()}')
        if isinstance(self.mapping, str):
            if self.mapping not in NAMED_MAPPINGS:
                raise ValueError(f'unknown body mapping {self.mapping!r}; use one of {sorted(NAMED_MAPPINGS)} '
                                 'or a 3x3 orthogonal matrix')
            self.mapping = NAMED_MAPPINGS[self.mapping].copy()
        m = np.asarray(self.mapping, dtype=float)
        if m.shape != (3, 3) or not np.all(np.isfinite(m)) or not np.allclose(m @ m.T, np.eye(3), atol=1e-6):
            raise ValueError('body mapping must be an orthogonal 3x3 matrix')
        self.mapping = m

    @classmethod
    def from_dict(cls, d):
        """BodyFrame from its YAML form (demonstrator_centre in m required); ValueError otherwise."""
        if not isinstance(d, dict) or 'demonstrator_centre' not in d:
            raise ValueError("body frame config needs 'demonstrator_centre' (robot base frame, m)")
        return cls(d['demonstrator_centre'], d.get('robot_centre'), d.get('mapping', 'mirror_facing'))

    def mapping_name(self):
        """Name of the axis mapping in NAMED_MAPPINGS, or None for a custom matrix."""
        for name, m in NAMED_MAPPINGS.items():
            if np.allclose(m, self.mapping):
                return name
        return None

    def to_dict(self):
        """YAML-able form: centres in m, the mapping by name where it has one."""
        name = self.mapping_name()
        return {'demonstrator_centre': self.demonstrator_centre.tolist(),
                'robot_centre': self.robot_centre.tolist(),
                'mapping': name if name is not None else self.mapping.tolist()}

    def apply(self, points):
        """p_robot = c_r + M (p_base - c_d) for points (N, 3)."""
        return relative_to_body_centre(points, self)

    def inverse_apply(self, points):
        """p_base = c_d + M^T (p_robot - c_r): where the demonstrator's hand was for a robot-frame point."""
        p = _points('points', points)
        return self.demonstrator_centre + (p - self.robot_centre) @ self.mapping


@dataclass(frozen=True)
class ProcessingParams:
    """Parameters of the ingest (seconds, metres, frames)."""
    rate: float = 30.0                # nominal tracker rate (Hz) and output grid
    smoothing_window: int = 5         # moving-average window (frames, odd)
    max_gap: float = 0.2              # longest palm dropout repaired by interpolation (s)
    max_finger_gap: float = 0.6       # longest fingertip dropout bridged from the hand geometry (s)
    split_gap: float = 1.0            # pause / tracking loss that separates demonstrations (s)
    min_duration: float = 1.0         # shortest accepted demonstration (s)
    min_confidence: float = 0.3       # frames with lower tracker confidence are dropouts
    outlier_jump: float = 0.15        # distance from the running median that marks a glitch (m)
    max_disorder_fraction: float = 0.1  # tolerated fraction of reordered / repeated frames
    rate_tolerance: float = 3.0       # accepted factor between measured and nominal frame rate
    min_camera_range: float = 0.1     # plausible palm distance from the Kinect (m)
    max_camera_range: float = 8.0
    min_travel: float = 0.05          # a demonstration's palm must move at least this far (m)
    rest_split: float = None          # split sessions without indices at rests this long (s); None = off
    rest_speed: float = 0.05          # palm speed below which the hand is at rest (m/s)
    workspace_min: tuple = WORKSPACE_MIN   # robot-frame box outside which a demonstration is warned about (m)
    workspace_max: tuple = WORKSPACE_MAX

    def __post_init__(self):
        if not (isinstance(self.smoothing_window, (int, np.integer)) and self.smoothing_window >= 1
                and self.smoothing_window % 2 == 1):
            raise ValueError(f'smoothing_window must be a positive odd integer, got {self.smoothing_window}')
        positive = ('rate', 'max_gap', 'max_finger_gap', 'split_gap', 'min_duration', 'outlier_jump',
                    'min_camera_range', 'rest_speed', 'min_travel') + (('rest_split',) if self.rest_split is not None else ())
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f'{name} must be positive, got {v}')
        if self.max_gap >= self.split_gap:
            raise ValueError(f'max_gap ({self.max_gap}) must be smaller than split_gap ({self.split_gap})')
        if not 0.0 <= self.max_disorder_fraction <= 1.0 or not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError('max_disorder_fraction and min_confidence must be in [0, 1]')
        if not self.rate_tolerance >= 1.0 or not self.max_camera_range > self.min_camera_range:
            raise ValueError('rate_tolerance must be >= 1 and max_camera_range > min_camera_range')
        lo, hi = np.asarray(self.workspace_min, dtype=float), np.asarray(self.workspace_max, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise ValueError(f'workspace_min {self.workspace_min} must be below workspace_max {self.workspace_max} '
                             'in x, y and z')


@dataclass(eq=False)
class Demonstration:
    """An accepted demonstration in the robot frame: stamps (N,), palm/thumb/index (N, 3), finger_gap (N,);
    repaired (N,) marks the samples where a point was interpolated or bridged; warnings (workspace)."""
    name: str
    stamps: np.ndarray
    palm: np.ndarray
    thumb: np.ndarray
    index: np.ndarray
    finger_gap: np.ndarray
    source: dict
    repaired: np.ndarray = None
    warnings: list = field(default_factory=list)
    ok = True

    def __post_init__(self):
        if self.repaired is None:
            self.repaired = np.zeros(len(self.stamps), dtype=bool)

    @property
    def duration(self):
        """Duration in s from the first to the last stamp."""
        return float(self.stamps[-1] - self.stamps[0])


@dataclass(eq=False)
class Rejection:
    """A demonstration that could not be used, with the reason."""
    name: str
    reason: str
    source: dict
    ok = False


def transform_points(extrinsics, points):
    """Kinect space to robot space (Sec. 2.3.1): p_base = R p_cam + t for points (N, 3)."""
    p = _points('points', points)
    return p @ extrinsics.rotation.T + extrinsics.translation


def relative_to_body_centre(points, body):
    """Relative trajectory about the demonstrator's body centre, reproduced about the robot's (Sec. 2.3.1)."""
    p = _points('points', points)
    return body.robot_centre + (p - body.demonstrator_centre) @ body.mapping.T


def moving_average(x, window):
    """Centred moving average over `window` (odd) samples along axis 0, window shrunk symmetrically at the
    ends (Sec. 2.3.1 smoothing). x: (N,) or (N, D) finite."""
    a = np.asarray(x, dtype=float)
    if a.ndim not in (1, 2) or a.shape[0] == 0:
        raise ValueError(f'moving_average needs a non-empty (N,) or (N, D) array, got shape {a.shape}')
    if not (isinstance(window, (int, np.integer)) and window >= 1 and window % 2 == 1):
        raise ValueError(f'window must be a positive odd integer, got {window}')
    if not np.all(np.isfinite(a)):
        raise ValueError('moving_average input contains NaN or inf; repair dropouts first')
    flat = a.reshape(a.shape[0], -1)
    n = flat.shape[0]
    csum = np.vstack([np.zeros((1, flat.shape[1])), np.cumsum(flat, axis=0)])
    i = np.arange(n)
    half = np.minimum(window // 2, np.minimum(i, n - 1 - i))
    out = (csum[i + half + 1] - csum[i - half]) / (2 * half + 1)[:, None]
    return out.reshape(a.shape)


def finger_gap(thumb, index):
    """Distance between thumb tip and index tip (Sec. 2.3.1), (N,)."""
    t = _points('thumb', thumb)
    i = _points('index', index, t.shape[0])
    return np.linalg.norm(t - i, axis=1)


def point_valid(session, min_confidence):
    """Per point (palm, thumb, index) the frames where it is finite and the frame's confidence is at least
    min_confidence (NaN confidence: not reported). Returns a list of three (N,) masks."""
    conf = session.confidence
    trusted = np.isnan(conf) | (conf >= min_confidence)
    return [np.all(np.isfinite(p), axis=1) & trusted for p in (session.palm, session.thumb, session.index)]


def sanitize_stamps(stamps, valid, max_disorder_fraction):
    """Rows to keep, in time order: drops non-finite stamps, sorts reordered frames, keeps the first valid
    frame of repeated stamps. Returns (rows, counts); raises IngestRejection beyond max_disorder_fraction."""
    stamps = np.asarray(stamps, dtype=float)
    finite_rows = np.flatnonzero(np.isfinite(stamps))
    counts = {'nonfinite_stamps': int(stamps.size - finite_rows.size), 'out_of_order': 0, 'duplicates': 0}
    if finite_rows.size == 0:
        raise IngestRejection('no frame has a finite stamp')
    s = stamps[finite_rows]
    counts['out_of_order'] = int(np.sum(s[1:] < np.maximum.accumulate(s)[:-1]))
    # sort by stamp, valid frames first among equal stamps, then recording order
    order = np.lexsort((np.arange(s.size), ~valid[finite_rows], s))
    rows = finite_rows[order]
    s = stamps[rows]
    keep = np.ones(rows.size, dtype=bool)
    keep[1:] = np.diff(s) > _STAMP_EPS
    # a run of stamps each within eps of the previous one collapses to its first frame
    counts['duplicates'] = int(np.sum(~keep))
    n = max(int(stamps.size), 1)
    for what in ('out_of_order', 'duplicates'):
        if counts[what] > max_disorder_fraction * n:
            raise IngestRejection(
                f'{counts[what]} of {n} frames {what.replace("_", "-")} (> {max_disorder_fraction:.0%}): '
                'stamps corrupt or sessions merged')
    return rows[keep], counts


def check_frame_rate(stamps, rate, tolerance):
    """The median frame rate of time-ordered stamps must be within a factor `tolerance` of `rate`."""
    if stamps.size < 2:
        raise IngestRejection(f'too short: {stamps.size} frame(s)')
    measured = 1.0 / float(np.median(np.diff(stamps)))
    if not rate / tolerance <= measured <= rate * tolerance:
        raise IngestRejection(f'frame rate {measured:.4g} Hz is not near the nominal {rate:g} Hz: '
                              'stamps not in seconds?')
    return measured


def to_metres(points, units):
    """Positions in declared units ('m' or 'mm') converted to metres."""
    if units not in ('m', 'mm'):
        raise ValueError(f"units must be 'm' or 'mm', got {units!r}")
    return np.asarray(points, dtype=float) * (1e-3 if units == 'mm' else 1.0)


def check_units(palm_m, min_range, max_range):
    """Median palm distance from the camera of valid frames (metres after declared conversion) must be a
    plausible Kinect range; millimetres (or metres declared as mm) are rejected with that reason."""
    dist = float(np.median(np.linalg.norm(palm_m, axis=1)))
    if dist > max_range:
        hint = ('the positions look like millimetres; declare units mm to convert'
                if min_range <= dist * 1e-3 <= max_range else 'positions not in metres')
        raise IngestRejection(f'median palm distance from the camera {dist:.4g} m exceeds {max_range:g} m: {hint}')
    if dist < min_range:
        hint = ('metres declared as mm?' if min_range <= dist * 1e3 <= max_range else 'wrong units or frame')
        raise IngestRejection(f'median palm distance from the camera {dist:.4g} m is below {min_range:g} m: {hint}')
    return dist


def mark_outliers(points, valid, threshold, width=5):
    """Valid frames farther than `threshold` from the running median (over `width` valid frames) of any of
    the tracked points are glitches. points: list of (N, 3). Returns the new valid mask."""
    rows = np.flatnonzero(valid)
    out = valid.copy()
    if rows.size < width:
        return out
    bad = np.zeros(rows.size, dtype=bool)
    for p in points:
        q = p[rows]
        med = median_filter(q, size=(width, 1), mode='nearest')
        bad |= np.linalg.norm(q - med, axis=1) > threshold
    out[rows[bad]] = False
    return out


def repair_dropouts(stamps, values, valid, rate, max_gap):
    """Resample on the uniform grid t0 + k / rate between the first and last valid frame, interpolating
    linearly over dropouts and missing frames; a gap between valid frames > max_gap raises IngestRejection.
    stamps (N,) increasing, values list of (N, D). Returns (grid (M,), list of (M, D), largest gap)."""
    rows = np.flatnonzero(valid)
    if rows.size == 0:
        raise IngestRejection('no valid tracker frame (tracking lost for the whole demonstration)')
    t = stamps[rows]
    gaps = np.diff(t)
    largest = float(gaps.max()) if gaps.size else 0.0
    if largest > max_gap + _STAMP_EPS:
        k = int(np.argmax(gaps))
        raise IngestRejection(f'palm tracking dropout of {largest:.3f} s at t={t[k]:.3f} s exceeds max_gap '
                              f'{max_gap:g} s (the palm cannot be bridged)')
    count = int(np.floor((t[-1] - t[0]) * rate + 1e-6)) + 1
    grid = t[0] + np.arange(count) / rate
    out = [np.column_stack([np.interp(grid, t, v[rows, j]) for j in range(v.shape[1])]) for v in values]
    return grid, out, largest


def gap_samples(stamps, valid, grid, rate):
    """(M,) mask of grid times farther than half a frame period from every valid frame of a point: the
    samples that interpolation or bridging made up."""
    t = stamps[valid]
    k = np.clip(np.searchsorted(t, grid), 1, max(t.size - 1, 1))
    nearest = np.minimum(np.abs(grid - t[k - 1]), np.abs(t[np.minimum(k, t.size - 1)] - grid))
    return nearest > 0.5 / rate + _STAMP_EPS


def bridge_fingers(stamps, palm_src, palm_ok, grid, palm_grid, fingers, fingers_ok, max_finger_gap, rate):
    """Fingertips on the grid from the hand geometry: the offset finger - palm of the frames where both are
    valid, interpolated linearly (held at the ends), plus the repaired palm. Raises IngestRejection for a
    gap longer than max_finger_gap. Returns (list of (M, 3), list of bridged gaps as dicts, (M,) mask)."""
    out, bridged = [], []
    marked = np.zeros(grid.size, dtype=bool)
    for name, p, ok in zip(POINTS[1:], fingers, fingers_ok):
        use = ok & palm_ok
        if not np.any(use):
            raise IngestRejection(f'{name} tip never tracked while the palm was: no finger gap')
        t = stamps[use]
        edges = np.r_[grid[0], t, grid[-1]]
        lengths = np.diff(edges)
        for k in np.flatnonzero(lengths > 1.5 / rate + _STAMP_EPS):
            length = float(lengths[k])
            if length > max_finger_gap + _STAMP_EPS:
                raise IngestRejection(f'{name} tip lost for {length:.3f} s at t={edges[k]:.3f} s, longer than '
                                      f'max_finger_gap {max_finger_gap:g} s (the palm was tracked)')
            bridged.append({'point': name, 'start': float(edges[k]), 'length': length})
        offset = p[use] - palm_src[use]
        out.append(palm_grid + np.column_stack([np.interp(grid, t, offset[:, j]) for j in range(3)]))
        marked |= gap_samples(stamps, use, grid, rate)
    return out, bridged, marked


def workspace_warnings(palm, lower, upper):
    """Warnings (list of str) when the palm (N, 3, robot frame) leaves the box [lower, upper]."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    excess = np.maximum(lower - palm, 0.0) + np.maximum(palm - upper, 0.0)
    outside = np.any(excess > 0.0, axis=1)
    if not np.any(outside):
        return []
    worst = int(np.argmax(np.linalg.norm(excess, axis=1)))
    return [f'palm outside the robot workspace {np.round(lower, 2).tolist()}..{np.round(upper, 2).tolist()} m '
            f'in {outside.mean():.0%} of the samples, by up to {np.linalg.norm(excess[worst]):.2f} m at '
            f'{np.round(palm[worst], 2).tolist()} (wrong frame or set-up? the data is not moved)']


def find_rests(stamps, palm, rest_speed, min_duration, k=5):
    """Row intervals [(a, b)] where the palm (finite, m; smoothed over 5 frames) moves slower than rest_speed
    (displacement over +-k frames) for at least min_duration seconds, and the rest mask (N,)."""
    n = stamps.size
    if n < 2 * k + 1:
        return [], np.zeros(n, dtype=bool)
    p = moving_average(palm, 5)
    i = np.arange(n)
    lo, hi = np.maximum(i - k, 0), np.minimum(i + k, n - 1)
    dt = np.maximum(np.abs(stamps[hi] - stamps[lo]), _STAMP_EPS)
    slow = np.linalg.norm(p[hi] - p[lo], axis=1) / dt < rest_speed
    edges = np.diff(np.concatenate([[0], slow.astype(int), [0]]))
    runs = zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1)
    return [(int(a), int(b)) for a, b in runs if abs(stamps[b] - stamps[a]) >= min_duration], slow


def split_session(session, params):
    """Demonstrations of a session as [(label, rows)], see the module docstring for the rule."""
    if np.any(session.demo >= 0):
        labels = []
        for d in session.demo:
            if d >= 0 and d not in labels:
                labels.append(int(d))
        return [(d, np.flatnonzero(session.demo == d)) for d in labels]
    valid_rows = np.flatnonzero(point_valid(session, params.min_confidence)[0] & np.isfinite(session.stamps))
    if valid_rows.size == 0:
        return [(0, np.arange(len(session)))]
    t = session.stamps[valid_rows]
    cuts = list(np.flatnonzero(np.abs(np.diff(t)) > params.split_gap) + 1)
    if params.rest_split is not None:
        palm = to_metres(session.palm[valid_rows], session.units)
        bounds = [0] + cuts + [valid_rows.size]
        for a, b in zip(bounds[:-1], bounds[1:]):
            rests, slow = find_rests(t[a:b], palm[a:b], params.rest_speed, params.rest_split)
            for r0, r1 in rests:   # a rest between two movements of at least min_duration each
                if min(np.sum(~slow[:r0]), np.sum(~slow[r1 + 1:])) >= params.min_duration * params.rate:
                    cuts.append(a + (r0 + r1 + 1) // 2)
        cuts = sorted(cuts)
    starts = [0] + cuts
    ends = [c - 1 for c in cuts] + [valid_rows.size - 1]
    return [(k, np.arange(valid_rows[a], valid_rows[b] + 1)) for k, (a, b) in enumerate(zip(starts, ends))]


def process_demonstration(part, extrinsics, body, params, name):
    """Steps 1-8 of the module docstring for the frames of one demonstration; raises IngestRejection."""
    ok = point_valid(part, params.min_confidence)
    rows, counts = sanitize_stamps(part.stamps, ok[0], params.max_disorder_fraction)
    stamps = part.stamps[rows]
    pts = [to_metres(p[rows], part.units) for p in (part.palm, part.thumb, part.index)]
    ok = [v[rows] for v in ok]
    if not np.any(ok[0]):
        raise IngestRejection('no valid palm frame (tracking lost for the whole demonstration)')
    measured_rate = check_frame_rate(stamps, params.rate, params.rate_tolerance)
    check_units(pts[0][ok[0]], params.min_camera_range, params.max_camera_range)
    kept = [mark_outliers([p], v, params.outlier_jump) for p, v in zip(pts, ok)]
    counts['outliers'] = int(sum(np.sum(v & ~k) for v, k in zip(ok, kept)))
    ok = kept
    rows_valid = np.flatnonzero(ok[0])
    if rows_valid.size == 0:
        raise IngestRejection('no valid palm frame after removing glitches')
    duration = float(stamps[rows_valid[-1]] - stamps[rows_valid[0]])
    if duration < params.min_duration or rows_valid.size < 3:
        raise IngestRejection(f'too short: {duration:.2f} s of palm tracking ({rows_valid.size} valid frames), '
                              f'need {params.min_duration:g} s')
    inner = slice(rows_valid[0], rows_valid[-1] + 1)
    counts['dropouts'] = int(np.sum(~(ok[0] & ok[1] & ok[2])[inner]))
    counts['palm_dropouts'] = int(np.sum(~ok[0][inner]))
    counts['trimmed'] = int(ok[0].size - (rows_valid[-1] + 1 - rows_valid[0]))
    grid, (palm,), largest_gap = repair_dropouts(stamps, pts[:1], ok[0], params.rate, params.max_gap)
    (thumb, index), bridged, marked = bridge_fingers(stamps, pts[0], ok[0], grid, palm, pts[1:], ok[1:],
                                                     params.max_finger_gap, params.rate)
    counts['bridged_finger_gaps'] = len(bridged)
    travel = float(np.max(np.linalg.norm(palm - palm[0], axis=1)))
    if travel < params.min_travel:
        raise IngestRejection(f'no hand movement: the palm stays within {travel:.3f} m of its start '
                              f'(min_travel {params.min_travel:g} m)')
    palm, thumb, index = (moving_average(body.apply(transform_points(extrinsics, p)), params.smoothing_window)
                          for p in (palm, thumb, index))
    source = {'session': part.name, 'frames': len(part), 'measured_rate': measured_rate,
              'largest_gap': largest_gap, 'first_stamp': float(grid[0]), 'last_stamp': float(grid[-1]),
              'repairs': counts, 'bridged': bridged}
    repaired = marked | gap_samples(stamps, ok[0], grid, params.rate)
    return Demonstration(name, grid, palm, thumb, index, finger_gap(thumb, index), source, repaired,
                         workspace_warnings(palm, params.workspace_min, params.workspace_max))


def process_session(session, extrinsics, body, params=None):
    """Thesis Sec. 2.3.1 for a whole session: split, then process each demonstration independently.
    Returns a list of Demonstration or Rejection, in session order."""
    if not isinstance(session, TrackerSession):
        raise ValueError(f'process_session needs a TrackerSession, got {type(session).__name__}')
    params = params if params is not None else ProcessingParams()
    if len(session) == 0:
        return [Rejection(f'{session.name}#0', 'empty session: no frames', {'session': session.name})]
    results = []
    for label, rows in split_session(session, params):
        name = f'{session.name}#{label}'
        source = {'session': session.name, 'demo': label, 'first_row': int(rows[0]), 'last_row': int(rows[-1])}
        try:
            demo = process_demonstration(session.subset(rows), extrinsics, body, params, name)
        except IngestRejection as exc:
            results.append(Rejection(name, str(exc), source))
            continue
        demo.source.update(source)
        results.append(demo)
    return results


def accepted(results):
    """The accepted demonstrations of a process_session result."""
    return [r for r in results if r.ok]
