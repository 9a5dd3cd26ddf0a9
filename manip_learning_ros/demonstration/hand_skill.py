"""The learned hand-movement model and its generation of new movements (thesis Sec. 2.3.4).

A HandSkill holds the n + 3 DMPs (reach, the n + 1 manipulation segments, withdraw), the key points
t_0 = t_grasp, t_1..t_n, t_{n+1} = t_release with their locations and the relative motion vectors
MV_i = y(t_i) - y(t_{i-1}), i = 1..n, and the mean finger gap during manipulation.

generate() implements the three steps of Sec. 2.3.4:
 1. new key point locations y'(t_0) = grasp', y'(t_i) = y'(t_{i-1}) + MV_i (i = 1..n), y'(t_{n+1}) =
    release' (the last segment absorbs any change of release - grasp, MV_{n+1} is not used);
 2. segment durations scaled to the requested time: one total duration scales every segment alike;
    (reach, manipulation, withdraw) durations scale the three phases separately (the Sec. 2.4.2 test
    passes the test sequence's phase durations);
 3. each DMP rolled out from the end of the previous segment (position and velocity, so the movement is
    C1-continuous) to its new key point, and the segments concatenated.

Choices where the thesis leaves room: the withdraw goal is release' plus the demonstrated withdraw
displacement unless an end point is given; segment boundaries are snapped to the output sample grid
(durations change by less than dt / 2); the reach starts at rest; the gripper opening is the learned
grasping finger gap from grasp to release (inclusive) and the open hand otherwise: the 95th percentile of the gap
during reach and withdraw (the pre-shaping; the mean would mix in the relaxed hand, which on real recordings
is narrower than the hand holding a wide object). (grasp_gap, open_gap) is the demonstration's own
closed/open range that robot.arm_motion.gap_to_gripper_percent maps onto the gripper.

SkillLibrary persists skills as <dir>/<name>.v<k>.json, one immutable file per version, written
atomically and claimed with a hard link so concurrent savers never overwrite each other's version
(manip_learning_ros.storage); a version records the demonstrations it was learned from.
"""
import os
from dataclasses import dataclass

import numpy as np

from manip_learning_ros.demonstration.dmp import DEFAULT_N_BASIS, DMP
from manip_learning_ros import storage
from manip_learning_ros.demonstration.segmentation import check_demonstration, repetition_span, \
    segment_demonstration, segment_repetitions

FORMAT = 'manip_learning_ros.demonstration.hand_skill'
FORMAT_VERSION = 1
PHASES = ('reach', 'manipulation', 'withdraw')
_NAME_RE = storage.ITEM_RE  # a skill name names its files
OPEN_PERCENTILE = 95    # the open hand of a demonstration: this percentile of its gap outside the hold


@dataclass(eq=False)
class HandSkill:
    """Learned model of one demonstrated hand task (Sec. 2.3.4)."""
    name: str
    dmps: list                 # n + 3 DMPs: reach, manipulation segments, withdraw
    key_times: np.ndarray      # (n + 2,) t_0 .. t_{n+1} in s from the demonstration start
    key_positions: np.ndarray  # (n + 2, 3) y(t_i)
    start: np.ndarray          # (3,) demonstrated start
    end: np.ndarray            # (3,) demonstrated end
    duration: float            # demonstrated total duration (s)
    grasp_gap: float           # mean finger gap during manipulation (m)
    open_gap: float            # the open hand: 95th percentile of the gap during reach and withdraw (m)
    lam: float
    errors: dict               # j_reach, j_mani, j_withdraw, j_whole (m^2)
    dt: float

    @property
    def n_keys(self):
        """n, the number of key points inside the manipulation phase."""
        return len(self.key_times) - 2

    @property
    def motion_vectors(self):
        """MV_i = y(t_i) - y(t_{i-1}), i = 1..n, shape (n, 3)."""
        return np.diff(self.key_positions[:-1], axis=0)

    @property
    def segment_durations(self):
        """Durations of the n + 3 segments (s)."""
        times = np.concatenate([[0.0], self.key_times, [self.duration]])
        return np.diff(times)

    @property
    def phase_durations(self):
        """(reach, manipulation, withdraw) durations (s)."""
        return np.array([self.key_times[0], self.key_times[-1] - self.key_times[0],
                         self.duration - self.key_times[-1]])

    def to_dict(self):
        """JSON-able form of the skill (format, DMPs, key times and positions, gaps); see from_dict."""
        return {'format': FORMAT, 'format_version': FORMAT_VERSION, 'name': self.name,
                'dmps': [d.to_dict() for d in self.dmps], 'key_times': self.key_times.tolist(),
                'key_positions': self.key_positions.tolist(), 'start': self.start.tolist(),
                'end': self.end.tolist(), 'duration': self.duration, 'grasp_gap': self.grasp_gap,
                'open_gap': self.open_gap, 'lam': self.lam, 'errors': dict(self.errors), 'dt': self.dt}

    @classmethod
    def from_dict(cls, d):
        """Inverse of to_dict; raises ValueError on a document that is not a valid skill."""
        if not isinstance(d, dict) or d.get('format') != FORMAT:
            raise ValueError('not a hand skill document')
        if d.get('format_version') != FORMAT_VERSION:
            raise ValueError(f'unsupported hand skill format version {d.get("format_version")}')
        try:
            skill = cls(name=str(d['name']), dmps=[DMP.from_dict(x) for x in d['dmps']],
                        key_times=np.asarray(d['key_times'], dtype=float),
                        key_positions=np.asarray(d['key_positions'], dtype=float),
                        start=np.asarray(d['start'], dtype=float), end=np.asarray(d['end'], dtype=float),
                        duration=float(d['duration']), grasp_gap=float(d['grasp_gap']),
                        open_gap=float(d['open_gap']), lam=float(d['lam']),
                        errors={k: float(v) for k, v in d['errors'].items()}, dt=float(d['dt']))
        except (KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f'invalid hand skill document: {exc!r}') from exc
        n = len(skill.key_times) - 2
        if n < 0 or skill.key_positions.shape != (n + 2, 3) or len(skill.dmps) != n + 3:
            raise ValueError('invalid hand skill document: key points and DMPs do not match')
        if np.any(np.diff(skill.key_times) <= 0) or skill.key_times[0] <= 0 or \
                skill.key_times[-1] >= skill.duration:
            raise ValueError('invalid hand skill document: key times not increasing inside (0, duration)')
        return skill


def learn_skill(stamps, palm, finger_gap, lam=0.5, n_basis=DEFAULT_N_BASIS, name='skill', **kwargs):
    """Segment one demonstration (Sec. 2.3.3) and build its HandSkill (Sec. 2.3.4).

    kwargs go to segmentation.segment_demonstration (smoothing, prominence, DMP gains, ...).
    """
    _check_name(name)
    stamps, palm, finger_gap, dt = check_demonstration(stamps, palm, finger_gap)
    seg = segment_demonstration(stamps, palm, finger_gap, lam=lam, n_basis=n_basis, **kwargs)
    return _skill(seg, stamps, palm, finger_gap, lam, name, dt)


def learn_skills(stamps, palm, finger_gap, lam=0.5, n_basis=DEFAULT_N_BASIS, name='skill', **kwargs):
    """One HandSkill per back-to-back repetition of the task in the demonstration
    (segmentation.segment_repetitions); a demonstration of one repetition gives one skill.

    Returns (skills, skipped): skipped = ['repetition at 12.3-20.1 s: <reason>'] for the repetitions that
    do not segment (the others are still learned). Raises ValueError when none does."""
    _check_name(name)
    stamps, palm, finger_gap, dt = check_demonstration(stamps, palm, finger_gap)
    found, failed = segment_repetitions(stamps, palm, finger_gap, lam=lam, n_basis=n_basis, **kwargs)
    skills = [_skill(seg, stamps[a:b + 1], palm[a:b + 1], finger_gap[a:b + 1], lam, name, dt) for a, b, seg in found]
    return skills, [f'{repetition_span(stamps, a, b)}: {reason}' for a, b, reason in failed]


def _check_name(name):
    if not _NAME_RE.match(str(name)):
        raise ValueError(f'skill name must match {_NAME_RE.pattern}, got {name!r}')


def _skill(seg, stamps, palm, finger_gap, lam, name, dt):
    keys = np.array(seg.key_points)
    t = stamps - stamps[0]
    outside = np.r_[finger_gap[:seg.t_grasp], finger_gap[seg.t_release + 1:]]
    outside = outside if outside.size else finger_gap
    return HandSkill(name=str(name), dmps=seg.dmps, key_times=t[keys], key_positions=palm[keys].copy(),
                     start=palm[0].copy(), end=palm[-1].copy(), duration=float(t[-1]),
                     grasp_gap=float(np.mean(finger_gap[seg.t_grasp:seg.t_release + 1])),
                     open_gap=float(np.percentile(outside, OPEN_PERCENTILE)), lam=float(lam),
                     errors={'j_reach': seg.j_reach, 'j_mani': seg.j_mani, 'j_withdraw': seg.j_withdraw,
                             'j_whole': seg.j_whole}, dt=dt)


@dataclass(eq=False)
class GeneratedMotion:
    """Output of generate(): samples of the new movement."""
    times: np.ndarray          # (M,) s
    positions: np.ndarray      # (M, 3)
    velocities: np.ndarray     # (M, 3)
    gripper: np.ndarray        # (M,) finger gap / gripper opening (m)
    phases: list               # (M,) 'reach' | 'manipulation' | 'withdraw'
    segment: np.ndarray        # (M,) index of the DMP that produced each sample (0 = reach)
    key_indices: np.ndarray    # (n + 2,) sample indices of the new key points t_0'..t_{n+1}'
    key_positions: np.ndarray  # (n + 2, 3) targets y'(t_i) of Step 1


def _point(p, name):
    p = np.asarray(p, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f'{name} must be 3 finite numbers, got {p}')
    return p


def _scaled_durations(skill, duration):
    """Step 2: new durations of the n + 3 segments."""
    d = np.atleast_1d(np.asarray(duration, dtype=float))
    if d.shape not in ((1,), (3,)) or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f'duration must be a positive total time or 3 positive phase durations, got {duration}')
    seg = skill.segment_durations
    if d.shape == (1,):
        return seg * (d[0] / skill.duration)
    phase_of_segment = np.r_[0, np.ones(len(seg) - 2, dtype=int), 2]
    return seg * (d / skill.phase_durations)[phase_of_segment]


def generate(skill, start, grasp, release, duration, end=None, dt=None, open_gap=None):
    """Generate a movement for a new start, grasp and release location (Sec. 2.3.4, Steps 1-3).

    duration: total time (s) or (reach, manipulation, withdraw) durations.  end: withdraw goal
    (default release + demonstrated withdraw displacement).  dt: output sample period (default the
    demonstration's).  Raises ValueError on invalid input or segments shorter than 2 samples.
    """
    start, grasp, release = _point(start, 'start'), _point(grasp, 'grasp'), _point(release, 'release')
    end = release + (skill.end - skill.key_positions[-1]) if end is None else _point(end, 'end')
    dt = skill.dt if dt is None else float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f'dt must be positive, got {dt}')
    gap_open = skill.open_gap if open_gap is None else float(open_gap)
    # Step 1: key point locations.
    keys = np.empty_like(skill.key_positions)
    keys[0] = grasp
    for i, mv in enumerate(skill.motion_vectors, start=1):
        keys[i] = keys[i - 1] + mv
    keys[-1] = release
    targets = np.vstack([keys, end[None, :]])
    # Step 2: durations on the output grid.
    bounds = np.rint(np.concatenate([[0.0], np.cumsum(_scaled_durations(skill, duration))]) / dt).astype(int)
    if np.any(np.diff(bounds) < 2):
        raise ValueError('requested duration too short: a segment would have fewer than 3 samples '
                         f'at dt = {dt} s')
    # Step 3: roll out the DMPs one after the other and concatenate.
    positions, velocities, segment = [start[None, :]], [np.zeros((1, 3))], [np.zeros(1, dtype=int)]
    y, yd = start, np.zeros(3)
    for i, (dmp, goal) in enumerate(zip(skill.dmps, targets)):
        steps = bounds[i + 1] - bounds[i]
        _, ys, yds = dmp.rollout(y0=y, goal=goal, tau=steps * dt, dt=dt, yd0=yd)
        positions.append(ys[1:])
        velocities.append(yds[1:])
        segment.append(np.full(steps, i))
        y, yd = ys[-1], yds[-1]
    positions, velocities = np.vstack(positions), np.vstack(velocities)
    segment = np.concatenate(segment)
    key_indices = bounds[1:-1]
    k_grasp, k_release = key_indices[0], key_indices[-1]
    idx = np.arange(len(positions))
    phase_id = np.where(idx < k_grasp, 0, np.where(idx <= k_release, 1, 2))
    gripper = np.where(phase_id == 1, skill.grasp_gap, gap_open)
    return GeneratedMotion(times=idx * dt, positions=positions, velocities=velocities, gripper=gripper,
                           phases=[PHASES[p] for p in phase_id], segment=segment,
                           key_indices=key_indices, key_positions=keys)


class SkillLibrary:
    """Versioned skill store: <directory>/<name>.v<k>.json, each version written once, atomically
    (storage.write_version). A version may record its source, {'ids': content ids of the demonstrations
    it was learned from, 'task': ...}, in the same file, so that a demonstration delivered again is
    recognised (learned_ids, save) and nothing records a demonstration the library does not hold. A version
    that cannot be read is set aside with a message to warn(); load falls back to the newest good one."""

    def __init__(self, directory, warn=None):
        self.directory = os.path.abspath(directory)
        self.warn = warn

    def path(self, name, version):
        """File of version `version` of skill `name` in the library."""
        return storage.version_path(os.path.join(self.directory, f'{name}.json'), version)

    def list(self):
        """{name: sorted versions} of every stored skill (stray files are set aside)."""
        out = {name: storage.versions(os.path.join(self.directory, f'{name}.json'))
               for name in storage.list_items(self.directory, self.warn)}
        return {k: v for k, v in out.items() if v}

    def versions(self, name):
        """Stored version numbers of skill `name`, oldest first ([] for an invalid name)."""
        return storage.versions(os.path.join(self.directory, f'{name}.json')) if _NAME_RE.match(str(name)) else []

    def save(self, skill, source=None):
        """Store skill as the next version of its name; returns that version (1, 2, ...). source: {'ids',
        'task', 'part', 'parts'} (part k of the parts one demonstration gave, default 1 of 1); when a stored
        version records one of its ids for the same part, nothing is written and that version is returned."""
        if not _NAME_RE.match(skill.name):
            raise ValueError(f'skill name must match {_NAME_RE.pattern}, got {skill.name!r}')
        source = dict(source or {})
        ids, part = set(source.get('ids', ())), int(source.get('part', 1))
        if ids:
            for version in self.versions(skill.name):
                stored = self._read(skill.name, version)
                if stored is not None and ids & set(stored[1].get('ids', ())) and stored[1].get('part', 1) == part:
                    return version
        doc = skill.to_dict()
        HandSkill.from_dict(doc)  # never store what cannot be loaded back
        if source:
            doc['source'] = {'ids': sorted(ids), 'task': str(source.get('task', '')), 'part': part,
                             'parts': int(source.get('parts', 1))}
        return storage.write_version(os.path.join(self.directory, f'{skill.name}.json'), doc)

    def entry(self, name, version=None):
        """(skill, version, source) of the given version, or of the newest one that can be read (older
        ones are the fallback when the newest is corrupt); ValueError if there is none."""
        versions = self.versions(name)
        if not versions:
            raise ValueError(f'no skill named {name!r} in {self.directory}')
        if version is not None and int(version) not in versions:
            raise ValueError(f'skill {name!r} has no version {version} (have {versions})')
        for v in ([int(version)] if version is not None else reversed(versions)):
            stored = self._read(name, v)
            if stored is not None:
                return stored[0], v, stored[1]
        raise ValueError(f'no readable version of skill {name!r} in {self.directory} (set aside)')

    def load(self, name, version=None):
        """Load a skill (the newest readable version by default); ValueError if missing or unreadable."""
        return self.entry(name, version)[0]

    def learned_ids(self):
        """Ids of every demonstration whose parts are all stored (a crash between the versions of one
        demonstration's parts leaves it out, so it is learned again and the stored parts are kept)."""
        parts = {}
        for name, versions in self.list().items():
            for version in versions:
                stored = self._read(name, version)
                if stored is not None:
                    source = stored[1]
                    for i in source.get('ids', ()):
                        parts.setdefault(i, [set(), 0])
                        parts[i][0].add(source.get('part', 1))
                        parts[i][1] = max(parts[i][1], source.get('parts', 1))
        return {i for i, (have, n) in parts.items() if len(have) >= n}

    def _read(self, name, version):
        def check(doc):
            source = doc.get('source') or {}
            if not isinstance(source, dict):
                raise ValueError('source is not a mapping')
            return HandSkill.from_dict(doc), source
        return storage.read_checked(self.path(name, version), check, self.warn)
