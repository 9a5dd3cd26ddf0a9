"""Primitive motion planning (thesis section 4.3.1): PRM* in the 7-D joint space of Baxter's left arm.

A primitive planning problem <C, E, h, F, e_0, e_t> is solved for a joint path gamma with
gamma_0 = F^-1(e_0) (eq. 4.1), gamma_T = F^-1(e_t) (eq. 4.2), ||gamma_i - gamma_{i-1}|| <= delta (eq. 4.3),
gamma_i in C (joint limits, eq. 4.4) and h(gamma_i) = 0 (collision free, eq. 4.5).

- h is `SceneCollisionChecker`: a separate pybullet DIRECT client holding the Baxter URDF and the perceived
  scene (table, floor, objects posed from the perception context, articulated joints set to their perceived
  angles). A configuration is in collision when any left-arm/gripper link is closer than `margin` to a
  scene body; pairs can be allowed (the grasped handle). Arm-torso self-collision is not checked (the
  simulator does not simulate it either).
- `PrimitivePlanner` is PRM* (Karaman and Frazzoli's k-nearest PRM*) with lazy collision checking, its own
  (numpy, scipy.sparse.csgraph): seeded and bounded by a sample budget per query, not by wall time, so that an
  episode of Algorithm 3 is a function of its seed (OMPL's PRM* seeds its samplers from the clock, grows for
  a wall-time budget and checks for a solution in a second thread: the same query returned paths of 4.64,
  4.22 and 4.06 rad). Every checked motion segment obeys eq. 4.3 (points <= delta apart) and returned paths
  are interpolated to steps <= delta. The roadmap is kept between queries, so all episodes of one scene reuse
  and grow the same roadmap; a query returns the shortest roadmap path within `stretch` x the straight-line
  distance, shortened by shortcuts. A free straight segment or a re-joined earlier solution is returned without
  a search.
- `time_parametrize` gives executed paths a velocity ramp at both ends and slows down at corners: the
  simulated arm lagged up to 4 cm behind a path that started or turned at full speed, more than the
  planning margin.
- Pulling/pushing along the door arc are Cartesian paths: IK per waypoint, seeded with the previous
  solution (`cartesian_path`), each joint step then bounded by delta and collision checked.
"""
import dataclasses
import time

import numpy as np
import pybullet as pb
import scipy.sparse
import scipy.sparse.csgraph

from manip_learning_ros.robot.joint_interface import GRIPPER_JOINTS, GRIPPER_STROKE
from manip_learning_ros.paths import arm_link_names, baxter_arm_collision_urdf_path
from manip_learning_ros.robot.scenes import Scene, load_scene_spec

LIMIT_MARGIN = 0.01  # rad: planned configurations stay this far inside the URDF joint limits


@dataclasses.dataclass
class PlanResult:
    """A planned joint path (n, 7) with its length; success False with a reason on failure."""
    success: bool
    path: np.ndarray
    length: float
    reason: str = ''


def path_length(path):
    """Sum of joint-space step lengths of a path (n, 7) (spatial edge cost, eq. 4.8 uses squared steps)."""
    path = np.asarray(path, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(path) > 1 else 0.0


def interpolate_path(path, delta):
    """Insert points so that consecutive joint vectors differ by at most delta (eq. 4.3)."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[0] < 1 or not np.all(np.isfinite(path)):
        raise ValueError(f'path must be a finite (n, d) array, got shape {path.shape}')
    if not delta > 0:
        raise ValueError(f'delta must be > 0, got {delta}')
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / delta)))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


def time_parametrize(path, velocity_limits, ratio=0.5, min_dt=0.02, ramp=0.3, corner_jump=0.3):
    """Waypoint times (n,): every joint moves at <= ratio (scalar or per segment) x its velocity limit; at a
    corner of the path the speed is capped so that no joint velocity changes by more than corner_jump (rad/s)
    there; and the speed along the path changes with a constant acceleration that reaches full speed in
    `ramp` seconds (forward/backward pass over the segments), from rest to rest. Without the ramp and the corner caps a
    path would start, and turn corners, at full speed within one 20 ms segment: the arm then lags or cuts
    the corner by centimetres."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return np.zeros(len(path))
    step = np.diff(path, axis=0)
    ratio = np.broadcast_to(np.asarray(ratio, dtype=float), (len(step),))  # scalar or one per segment
    L = (np.abs(step) / (ratio[:, None] * np.asarray(velocity_limits))).max(axis=1)  # durations at full speed
    v = step / np.maximum(L, 1e-12)[:, None]  # joint velocities at full speed per segment
    jump = np.abs(np.diff(v, axis=0)).max(axis=1) if len(v) > 1 else np.zeros(0)
    u = np.ones(len(path))  # speed at each waypoint as a fraction of full speed
    u[1:-1] = np.minimum(1.0, corner_jump / np.maximum(jump, 1e-12))
    u[0] = u[-1] = 0.0
    if ramp > 0:
        acc = 1.0 / float(ramp)
        for k in range(len(L)):
            u[k + 1] = min(u[k + 1], np.sqrt(u[k] ** 2 + 2 * acc * L[k]))
        for k in range(len(L) - 1, -1, -1):
            u[k] = min(u[k], np.sqrt(u[k + 1] ** 2 + 2 * acc * L[k]))
        # a segment from rest to rest (a two-waypoint path) accelerates over half of it and brakes over the rest
        moving = u[:-1] + u[1:] > 1e-9
        dt = np.where(moving, 2 * L / np.where(moving, u[:-1] + u[1:], 1.0), 2 * np.sqrt(L / acc))
    else:
        dt = L
    return np.concatenate([[0.0], np.cumsum(np.maximum(dt, min_dt))])


class SceneCollisionChecker:
    """h(q) of eq. 4.5: collision of the left arm with the perceived scene in a pybullet DIRECT client.

    The robot is the arm-only model (paths.baxter_arm_collision_urdf_path) unless `robot_urdf` names
    another model of the same robot; only the arm's links are checked, against the scene's bodies."""

    def __init__(self, scene, overrides=None, margin=0.005, limb='left', robot_urdf=None):
        self.spec = load_scene_spec(scene, overrides)
        self.margin = float(margin)
        self.client = pb.connect(pb.DIRECT)
        urdf = baxter_arm_collision_urdf_path(limb) if robot_urdf is None else robot_urdf
        self.robot = pb.loadURDF(urdf, useFixedBase=True, physicsClientId=self.client)
        self.scene = Scene(self.spec, self.client)
        prefix = 'l_gripper' if limb == 'left' else 'r_gripper'
        self.joint_index, self.link_name = {}, {}
        for j in range(pb.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pb.getJointInfo(self.robot, j, physicsClientId=self.client)
            self.joint_index[info[1].decode()] = j
            self.link_name[j] = info[12].decode()
        self.arm_joints = [self.joint_index[f'{limb}_{n}'] for n in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2')]
        # the fingers open, as the robot moves with them (when they hold an object, the open ones are the
        # wider model): they reach 2 cm further out than at the URDF's zero (a finger-table contact was missed)
        for name, sign in zip(GRIPPER_JOINTS[limb], (1.0, -1.0)):
            pb.resetJointState(self.robot, self.joint_index[name], sign * GRIPPER_STROKE, physicsClientId=self.client)
        arm = arm_link_names(self.link_name.values(), limb)
        self.arm_links = {j for j, n in self.link_name.items() if n in arm}
        self.gripper_links = {j for j in self.arm_links
                              if self.link_name[j].startswith((prefix, f'{limb}_gripper', f'{limb}_hand'))}
        self.bodies = list(self.scene.static_ids) + [o.body_id for o in self.scene.objects.values()]
        self.allowed = set()
        self.checks = 0

    def close(self):
        """Disconnect the checker's pybullet client."""
        if self.client is not None:
            pb.disconnect(physicsClientId=self.client)
            self.client = None

    def set_object_pose(self, name, position, yaw):
        """Move an object of the perceived scene (URDF base frame at position, rotated by yaw about z)."""
        position = np.asarray(position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)) or not np.isfinite(yaw):
            raise ValueError(f'object pose must be a finite position (3,) and yaw, got {position}, {yaw}')
        self.scene._obj(name).spec['position'] = position  # reset() keeps the perceived pose
        self.scene.set_object_pose(name, position, pb.getQuaternionFromEuler([0, 0, float(yaw)]))

    def set_object_joint(self, name, joint, value):
        """Set joint `joint` of scene object `name` (e.g. the microwave door, rad) in the checker."""
        obj = self.scene._obj(name)
        if joint not in obj.joints:
            raise ValueError(f'object {name!r} has no joint {joint!r}')
        pb.resetJointState(obj.body_id, obj.joints[joint], float(value), 0.0, physicsClientId=self.client)

    def update_from_context(self, context):
        """Pose every object as perceived (task_context dict of the simulator / perception)."""
        for name, entry in context['objects'].items():
            if name in self.scene.objects:
                self.set_object_pose(name, entry['position'], entry['yaw'])
                for joint, value in entry.get('joints', {}).items():
                    self.set_object_joint(name, joint, value)

    def allow(self, pairs):
        """Allowed contacts: iterable of (object name, object link name, 'gripper' | 'arm')."""
        self.allowed = set(pairs)

    def _set_q(self, q):
        pb.resetJointStatesMultiDof(self.robot, self.arm_joints, [[v] for v in np.asarray(q, float).tolist()],
                                    physicsClientId=self.client)  # from a list: 13.5 instead of 17.4 us per call

    def colliding_pairs(self, q, margin=None):
        """List of (robot link, object name, object link) closer than the margin (default the checker's) at q."""
        self._set_q(q)
        self.checks += 1
        out = []
        margin = self.margin if margin is None else float(margin)
        for body in self.bodies:
            for c in pb.getClosestPoints(self.robot, body, margin, physicsClientId=self.client):
                if c[3] not in self.arm_links:
                    continue
                obj = self.scene.object_by_body(body)
                name = self.scene.body_name(body)
                link = obj.link_names.get(c[4], str(c[4])) if obj is not None else ''
                kind = 'gripper' if c[3] in self.gripper_links else 'arm'
                if (name, link, kind) in self.allowed:
                    continue
                out.append((self.link_name[c[3]], name, link))
        return out

    def in_collision(self, q, margin=None):
        """True if the arm at q (7,) rad is closer than margin (m) to the scene."""
        return bool(self.colliding_pairs(q, margin))

    def path_valid(self, path):
        """True if every configuration of the path (already interpolated to <= delta) is collision free."""
        return all(not self.in_collision(q) for q in path)


class PrimitivePlanner:
    """PRM* with lazy collision checking, seeded and bounded by a sample budget; validity = limits + checker.

    A query first tries the straight segment (the shortest path when it is free), then the interiors of the
    known solutions with the nearest ends re-joined to the new ends (warm start: the episodes of one scene
    ask nearly the same queries), then the roadmap search: start and goal join the roadmap, the shortest
    roadmap path (Dijkstra) no longer than `stretch` x the straight-line distance has its vertices and then its
    edges checked (each edge coarse to fine, so a collision is found early); an invalid vertex or edge is
    dropped for this query and the search repeats; when start and goal are not connected, BATCH uniform
    samples join the roadmap, each connected to its k_PRM* = ceil(e (1 + 1/d) log n) nearest vertices, at most
    `samples` per query. The found path is shortened (_shorten: from each waypoint the farthest free straight
    segment, then SHORTCUTS seeded partial shortcuts). The roadmap (vertices and edges, not their validity) is
    kept between queries: the scene, the allowed contacts and the relaxed ends change between them, so
    validity is only known for one query.

    Seeded (numpy Generator from `seed`) and bounded by samples, not wall time: the same queries on planners
    of the same seed give the same paths on any machine load. `time_limit` (plan, grow) adds a wall-time
    bound for a real-time caller (Algorithm 4's re-planning); with it the result depends on the load.
    Free means `clearance` (2 cm) from the scene except near the query's ends: shortest paths graze
    obstacles, and the executed arm deviates from the plan by a few millimetres.
    """
    KNOWN = 32  # known solutions kept for warm starts
    WARM = 3  # of which the nearest are tried before the roadmap search
    BATCH = 50  # samples added to the roadmap per round of the search
    SAMPLES = 1000  # sample budget per query
    ROADMAP = 300  # vertices the roadmap has (sampled, from the budget) before it is searched
    SHORTCUTS = 30  # partial shortcuts tried on a found path

    def __init__(self, checker, lower, upper, delta=0.05, stretch=3.0, clearance=0.02, relax=0.3, seed=0,
                 samples=SAMPLES):
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if lower.shape != upper.shape or lower.ndim != 1 or np.any(lower >= upper):
            raise ValueError('lower/upper joint limits must be equal-length vectors with lower < upper')
        if int(samples) < 0:
            raise ValueError(f'samples must be >= 0, got {samples}')
        self.checker, self.lower, self.upper = checker, lower, upper
        # LIMIT_MARGIN inside: the executed spline through a knot must not touch a limit
        self.sample_low, self.sample_high = lower + LIMIT_MARGIN, upper - LIMIT_MARGIN
        self.delta, self.stretch, self.samples = float(delta), float(stretch), int(samples)
        self.dim = len(lower)
        self.k_constant = np.e * (1.0 + 1.0 / self.dim)  # PRM*'s k_n = ceil(k_constant log n)
        self.rng = np.random.default_rng(seed)
        self.clearance, self.relax = float(clearance), float(relax)
        self._ends = ()
        self.queries = self.direct = self.reused = 0
        self._known = []  # (start, interior waypoints, goal) of the last solutions (searched or warm started)
        self._vertices = np.zeros((0, self.dim))
        self._edges = np.zeros((0, 2), dtype=int)  # vertex index pairs (i < j)
        self._edge_ids = {}  # (i, j) -> row of _edges
        self._vertex_ok = self._edge_ok = None  # this query's validity: 0 unknown, 1 free, -1 in collision

    def _free(self, q):
        """Validity of a configuration: `clearance` from the scene, or only the checker's margin within
        `relax` (joint-space distance) of the query's start or goal, which may lie close to an object."""
        near = any(np.linalg.norm(q - e) < self.relax for e in self._ends)
        return not self.checker.in_collision(q, None if near else self.clearance)

    def _path_free(self, path):
        return all(self._free(q) for q in path)

    def _segment_free(self, a, b):
        """Whether the interior points of interpolate_path([a, b]) are free, checked coarse to fine."""
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / self.delta)))
        return all(self._free(a + (b - a) * (k / n)) for k in _coarse_to_fine(n))

    def _check(self, q, what):
        q = np.asarray(q, dtype=float)
        if q.shape != (self.dim,) or not np.all(np.isfinite(q)):
            raise ValueError(f'{what} must be a finite ({self.dim},) joint vector')
        if np.any(q < self.lower) or np.any(q > self.upper):
            return q, f'{what} outside the joint limits'
        hits = self.checker.colliding_pairs(q)
        return q, (f'{what} in collision: {hits[:3]}' if hits else '')

    def _add_vertices(self, points):
        """Add vertices (m, d), each connected to its k_PRM* nearest among all vertices; their indices."""
        points = np.atleast_2d(points)
        first = len(self._vertices)
        self._vertices = np.vstack([self._vertices, points])
        n = len(self._vertices)
        if n < 2:
            return np.arange(first, n)
        k = min(n - 1, int(np.ceil(self.k_constant * np.log(n))))
        d = np.linalg.norm(points[:, None, :] - self._vertices[None, :, :], axis=2)
        d[np.arange(len(points)), np.arange(first, n)] = np.inf
        new = []
        for row, i in enumerate(range(first, n)):
            for j in np.argpartition(d[row], k - 1)[:k]:
                pair = (min(i, int(j)), max(i, int(j)))
                if pair not in self._edge_ids:
                    self._edge_ids[pair] = len(self._edge_ids)
                    new.append(pair)
        if new:
            self._edges = np.vstack([self._edges, np.array(new, dtype=int)])
        if self._vertex_ok is not None:
            self._vertex_ok = np.concatenate([self._vertex_ok, np.zeros(len(points), np.int8)])
            self._edge_ok = np.concatenate([self._edge_ok, np.zeros(len(new), np.int8)])
        return np.arange(first, n)

    def _sample(self, n):
        return self.rng.uniform(self.sample_low, self.sample_high, size=(int(n), self.dim))

    def _shortest(self, s, g, limit):
        """Vertex indices of the shortest path s -> g over the edges and vertices not known to be in
        collision and no longer than limit, or None."""
        i, j = self._edges[:, 0], self._edges[:, 1]
        keep = (self._edge_ok >= 0) & (self._vertex_ok[i] >= 0) & (self._vertex_ok[j] >= 0)
        i, j = i[keep], j[keep]
        w = np.linalg.norm(self._vertices[i] - self._vertices[j], axis=1) + 1e-12  # 0 would be no edge
        n = len(self._vertices)
        graph = scipy.sparse.csr_matrix((w, (i, j)), shape=(n, n))
        dist, pred = scipy.sparse.csgraph.dijkstra(graph, directed=False, indices=s, return_predecessors=True,
                                                    limit=limit)
        if not np.isfinite(dist[g]):
            return None
        path = [g]
        while path[-1] != s:
            path.append(int(pred[path[-1]]))
        return path[::-1]

    def _search(self, s, g, limit, deadline):
        """Lazy PRM* search (see the class); waypoints (m, d) from s to g or None."""
        added = min(self.samples, max(0, self.ROADMAP - len(self._vertices)))
        if added:
            self._add_vertices(self._sample(added))
        while True:
            path = self._shortest(s, g, limit)
            if path is None:
                if added >= self.samples or (deadline is not None and time.perf_counter() > deadline):
                    return None
                m = min(self.BATCH, self.samples - added)
                self._add_vertices(self._sample(m))
                added += m
                continue
            for v in path:
                if self._vertex_ok[v] == 0:
                    self._vertex_ok[v] = 1 if self._free(self._vertices[v]) else -1
            if np.any(self._vertex_ok[path] < 0):
                continue
            for a, b in zip(path[:-1], path[1:]):
                e = self._edge_ids[(min(a, b), max(a, b))]
                if self._edge_ok[e] == 0:
                    self._edge_ok[e] = 1 if self._segment_free(self._vertices[a], self._vertices[b]) else -1
                if self._edge_ok[e] < 0:
                    break
            else:
                return self._vertices[path]

    def _shortcut(self, waypoints):
        """From each waypoint, jump to the farthest later one with a free straight segment."""
        out, i = [waypoints[0]], 0
        while i < len(waypoints) - 1:
            j = len(waypoints) - 1
            while j > i + 1 and not self._segment_free(waypoints[i], waypoints[j]):
                j -= 1
            out.append(waypoints[j])
            i = j
        return np.array(out)

    def _partial_shortcuts(self, waypoints):
        """SHORTCUTS partial shortcuts (Geraerts and Overmars): two points drawn along the path (seeded) are
        joined straight when that segment is free."""
        w = waypoints
        for _ in range(self.SHORTCUTS):
            step = np.linalg.norm(np.diff(w, axis=0), axis=1)
            at = np.concatenate([[0.0], np.cumsum(step)])
            s1, s2 = np.sort(self.rng.uniform(0.0, at[-1], 2))
            i, j = (min(int(np.searchsorted(at, x, 'right')) - 1, len(step) - 1) for x in (s1, s2))
            if i == j or step[i] <= 0 or step[j] <= 0:
                continue
            a = w[i] + (w[i + 1] - w[i]) * ((s1 - at[i]) / step[i])
            b = w[j] + (w[j + 1] - w[j]) * ((s2 - at[j]) / step[j])
            if self._segment_free(a, b):
                w = np.vstack([w[:i + 1], a, b, w[j + 1:]])
        return w

    def _shorten(self, waypoints):
        """The path through the waypoints shortened: _shortcut, then _partial_shortcuts, interpolated to steps
        <= delta; the partial shortcuts' interpolated points were not all checked, so they are, and the path
        of _shortcut (every point checked) is kept if one of them is not free."""
        waypoints = self._shortcut(waypoints)
        short = self._partial_shortcuts(waypoints)
        path = interpolate_path(short, self.delta)
        if self._path_free(path[1:-1]):
            return short, path
        return waypoints, interpolate_path(waypoints, self.delta)

    def plan(self, q_start, q_goal, time_limit=None):
        """Shortest collision-free path from q_start to q_goal (eqs. 4.1-4.5), PlanResult; time_limit (s of
        wall time) only for real-time callers (the result then depends on the machine's load)."""
        q_start, why_s = self._check(q_start, 'start')
        q_goal, why_g = self._check(q_goal, 'goal')
        if why_s or why_g:
            return PlanResult(False, np.zeros((0, self.dim)), np.inf, why_s or why_g)
        self.queries += 1
        self._ends = (q_start, q_goal)
        straight = interpolate_path(np.array([q_start, q_goal]), self.delta)
        if self._path_free(straight[1:-1]):  # the shortest path of all: no search needed
            self.direct += 1
            return PlanResult(True, straight, path_length(straight))
        # warm start: the known paths with the nearest ends (up to WARM of them), re-joined to this query's ends
        gap = [np.linalg.norm(a - q_start) + np.linalg.norm(b - q_goal) for a, _, b in self._known]
        for k in np.argsort(gap)[:self.WARM]:
            interior = self._known[k][1]
            path = interpolate_path(np.vstack([q_start, interior, q_goal]), self.delta)
            if self._path_free(path[1:-1]):
                self.reused += 1
                self._known = (self._known + [(q_start, interior, q_goal)])[-self.KNOWN:]
                return PlanResult(True, path, path_length(path))
        deadline = None if time_limit is None else time.perf_counter() + float(time_limit)
        self._vertex_ok = np.zeros(len(self._vertices), np.int8)
        self._edge_ok = np.zeros(len(self._edges), np.int8)
        try:
            s, g = self._add_vertices(np.array([q_start, q_goal]))
            self._vertex_ok[[s, g]] = 1
            waypoints = self._search(s, g, self.stretch * float(np.linalg.norm(q_goal - q_start)) + 1e-6, deadline)
        finally:
            self._vertex_ok = self._edge_ok = None
        if waypoints is None:
            return PlanResult(False, np.zeros((0, self.dim)), np.inf,
                              f'PRM* found no path within {self.stretch:g} x the straight distance '
                              f'({len(self._vertices)} roadmap vertices)')
        waypoints, path = self._shorten(waypoints)
        self._known = (self._known + [(q_start, waypoints[1:-1], q_goal)])[-self.KNOWN:]
        return PlanResult(True, path, path_length(path))

    def known_solutions(self):
        """The solutions kept for warm starts: (start, interior waypoints, goal)."""
        return list(self._known)

    def grow(self, seconds, samples=None):
        """Expand the roadmap (Algorithm 4: add waypoints in each re-planning cycle) by the samples free in the
        current scene among `samples` (default BATCH) drawn, within at most `seconds` of wall time."""
        deadline, drawn = time.perf_counter() + float(seconds), 0
        budget = self.BATCH if samples is None else int(samples)
        self._ends = ()
        while drawn < budget and time.perf_counter() < deadline:
            batch = self._sample(min(self.BATCH, budget - drawn))
            drawn += len(batch)
            free = [q for q in batch if self._free(q)]
            if free:
                self._add_vertices(np.array(free))

    def roadmap(self):
        """Current spatial roadmap: vertices (n, 7) and undirected edges [(i, j, length)]."""
        lengths = np.linalg.norm(self._vertices[self._edges[:, 0]] - self._vertices[self._edges[:, 1]], axis=1)
        return self._vertices.copy(), [(int(i), int(j), float(w)) for (i, j), w in zip(self._edges, lengths)]


def _coarse_to_fine(n):
    """The interior indices 1..n-1 of an n-step segment, coarse to fine (midpoint first, then quarters, ...)."""
    order, step = [], 1 << max(0, (n - 1).bit_length())
    seen = set()
    while step >= 1:
        for k in range(step, n, step):
            if k not in seen:
                seen.add(k)
                order.append(k)
        step //= 2
    return order


def cartesian_path(arm, positions, rotations, q0, delta, max_jump=0.5):
    """Joint path through Cartesian waypoints by IK seeded with the previous solution only.

    Returns (path (n, 7) interpolated to steps <= delta, reason); path None with the reason on IK failure
    or a joint jump larger than max_jump between waypoints (a branch switch of the IK). No restarts from
    other seeds when the warm start fails: their solutions are on other branches, which max_jump rejects.
    """
    q = np.asarray(q0, dtype=float)
    out = [q]
    for k, (p, R) in enumerate(zip(positions, rotations)):
        res = arm.ik(p, R, q0=q, max_iter=100, limit_margin=LIMIT_MARGIN, fallback=False)
        if not res.success:
            return None, f'IK failed at waypoint {k}: {res.reason}'
        if np.max(np.abs(res.q - q)) > max_jump:
            return None, f'IK jumps {np.max(np.abs(res.q - q)):.2f} rad at waypoint {k}'
        q = res.q
        out.append(q)
    return interpolate_path(np.array(out), delta), ''
