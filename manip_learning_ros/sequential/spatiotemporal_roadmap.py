"""Sequential motion planning on a spatiotemporal roadmap with re-planning (thesis 4.3.4, Algorithm 4), for
any task model with a planning model (task_model.PlanScene and PrimitivePlanning; this module knows no task).

Vertices are pairs of a configuration and a primitive (temporal index). For a task p_1..p_N whose primitive
p_i depends on the subgoals of the primitives D_i (its own included) and may start with a free-space transit:
- p1 spatial roadmap: the PRM* roadmap of p1's transit planner (its vertices, grown in every cycle), plus
  the current configuration S and p1's entry configurations for each choice of its sampled subgoals (10
  samples per subgoal), each connected to its 10 nearest roadmap vertices; edge cost w_c x joint-path length.
- motion edges E_i(key) -> X_i(key) (or X_{i-1} -> X_i for a primitive that starts where the previous one
  ended): the primitive's constrained motion (PlanScene.motion), key the sample indices of D_i; they carry the
  transition cost -log N(g_i; mu_i(s), sigma_i) of the primitive's subgoal (eqs. 4.13-4.14; the constant of the
  log density is dropped, so the cost is 0.5 z^2 >= 0).
- transit edges X_{i-1}(key) -> E_i(key') (i > 1, keys agreeing on shared subgoals): a query of p_i's
  planner, which is warm started (primitive_planning.PrimitivePlanner): the transit found before (in this or
  an earlier cycle) whose end configurations are nearest to the new ones is re-connected to them by straight
  segments and re-validated in the current scene; only if it collides does PRM* search.
- X_N(key) -> G at no cost.
For the microwave (microwave.py): p1 reach_grasp (transit to the pre-grasp of g1, approach), p2 pull_open
(from the grasp of g1: pull to g2, release, retract; D = {1, 2}), p3 insert_push (transit with the door at
the angle of g2 to above the wedge of (g2, g3), descent, push; D = {2, 3}): 10 + 100 + 1000 + 100 edges besides the
roadmap's.
Every edge, the spatial roadmap's too (the PRM* keeps no validity between queries), is evaluated lazily: Dijkstra (heapq)
runs with estimated costs for edges not evaluated yet (their -log p plus the mean length of the evaluated
edges of the same kind, or the straight-line distance), the edges of the best path are then evaluated (IK,
collision checks; the PRM* queries last, up to the first edge that fails) and the search repeats until the
best path is fully evaluated (lazy shortest path). Spatial roadmap edges are re-validated lazily after every
scene change; after a perception update p1's entries keep their previous configurations until the search
reaches them, and the task's PlanScene of an update gets the previous one to warm-start its IK. This keeps a
re-plan cheap after a perception update.

Closed loop (`run_closed_loop`): at each perception update (every `update_period` s of sim time) while the
robot is still reaching, the perceived state s gives mu_g = W phi(s); if the object moved, the roadmap is
grown, the geometry-dependent edges are reset, the transition costs re-evaluated and the shortest path
re-planned from the current configuration; the robot executes until the next update. At the first
primitive's entry (the pre-grasp) it looks once more, from close by, and re-plans for an estimate that moved
more than the grasp takes; then the rest of the plan is committed, except where the task re-plans a
primitive from what it perceives (PlanScene.replan).
"""
import dataclasses
import heapq
import itertools
import time

import numpy as np

from manip_learning_ros.sequential.episodes import LIMB, settle
from manip_learning_ros.sequential.primitive_planning import interpolate_path, path_length
from manip_learning_ros.sequential.subgoal_learning import sample_subgoals
from manip_learning_ros.sequential.task_model import PrimitiveOutcome

INF = float('inf')
# m, rad: at the first primitive's entry (the microwave's pre-grasp) the loop re-plans when the estimate moved
# more than this since the plan; the gripper takes about 3 mm of lateral error on the microwave's handle bar
ENTRY_TOLERANCE = (0.002, 0.01)


def neg_log_prob(g, mu, sigma):
    """Eq. 4.13-4.14 transition cost: -log N(g; mu, sigma) up to its constant (0.5 ((g - mu) / sigma)^2)."""
    if not sigma > 0:
        raise ValueError('sigma must be > 0')
    return 0.5 * ((float(g) - float(mu)) / float(sigma)) ** 2


def dijkstra(adjacency, source, target, cost=float):
    """Shortest path in {u: [(v, c)]} with non-negative edge costs cost(c) (inf: no edge), computed when the
    search reaches the edge; returns (cost, [nodes]) or (inf, [])."""
    dist, prev = {source: 0.0}, {}
    heap = [(0.0, 0, source)]
    counter = 1
    while heap:
        d, _, u = heapq.heappop(heap)
        if u == target:
            path = [u]
            while path[-1] in prev:
                path.append(prev[path[-1]])
            return d, path[::-1]
        if d > dist.get(u, INF):
            continue
        for v, item in adjacency.get(u, ()):
            c = cost(item)
            if c < 0:
                raise ValueError('edge costs must be non-negative')
            nd = d + c
            if nd < dist.get(v, INF):
                dist[v], prev[v] = nd, u
                heapq.heappush(heap, (nd, counter, v))
                counter += 1
    return INF, []


@dataclasses.dataclass(slots=True)
class Edge:
    src: tuple
    dst: tuple
    primitive: int = 0  # the primitive whose transit or motion the edge is part of
    transition: float = 0.0  # -log p of the subgoal chosen by this edge
    length: float = 0.0  # joint-path length once evaluated (optimistic 0 / straight line before)
    evaluated: bool = False
    feasible: bool = True
    steps: list = dataclasses.field(default_factory=list)  # ('move', path, planned_links, tol) | ('call', fn)
    kinds: tuple = ()  # (kind(src), kind(dst)): which length estimate stands in for it before evaluation


def kind(node):
    """The kind of a node for the per-kind length estimates: 'r', 'S', 'G', or ('E' | 'X', primitive)."""
    return node[0] if len(node) < 3 else node[:2]


class SpatiotemporalRoadmap:
    """Algorithm 4 planner for a task model with a planning model (task_model.PlanScene, PrimitivePlanning) on
    top of an EpisodeRunner (sim, checker, PRM* planners)."""

    def __init__(self, runner, policy, n_samples=10, seed=0, knn=10, w_c=None, plan_time=0.3):
        self.runner, self.policy, self.task = runner, policy, runner.task
        self.plan_time = float(plan_time)
        self.n, self.knn = int(n_samples), int(knn)
        self.rng = np.random.default_rng(seed)
        self.spread = 1.0  # subgoals are sampled from N(mu_g, (spread sigma_g)^2); the costs use sigma_g
        self.w_c = self.task.costs['w_c'] if w_c is None else float(w_c)
        self.samples = self.scene = None
        self.edges, self.entries, self.exits, self.anchors = {}, {}, {}, {}
        self.excluded = set()  # motions that failed when executed: (primitive, ((j, subgoal), ...) of its depends)
        self.stats = {'plans': 0, 'evaluations': 0}

    # ---------------------------------------------------------------- construction / update
    def update(self, context, grow_seconds=0.05):
        """Perception update: mu_g = W phi(s), (re)sample subgoals the first time, grow the p1 roadmap,
        reset the geometry-dependent edges and re-evaluate the transition costs."""
        self.context = context
        self.plans = [self.task.planning(i) for i in range(len(self.task.primitives))]
        if self.plans[0].transit is None:
            raise ValueError('the first primitive of a task must start with a transit')
        self.scene = self.task.impl.plan_scene(self.runner, context, self.scene)
        self.mu = self.policy.mean(self.task.features(context))
        if self.samples is None:
            self._draw_samples()
        if grow_seconds > 0:
            self.scene.setup_transit(0, {})
            self.runner.planner(self.plans[0].transit).grow(grow_seconds)
        self._build(keep_roadmap_edges=False, anchored={**self.anchors, **self.entries})

    def resample(self, spread):
        """New subgoal samples from N(mu_g, (spread sigma_g)^2) in the scene of the last update: the edges that
        depend on the samples are rebuilt; the roadmap's edges keep what was evaluated of them."""
        self.spread = float(spread)
        self._draw_samples()
        self.scene = self.task.impl.plan_scene(self.runner, self.context, self.scene)
        self._build(keep_roadmap_edges=True)

    def _draw_samples(self):
        self.samples = sample_subgoals(self.mu, self.spread * self.policy.sigma, self.task.bounds, self.n, self.rng)

    def _keys(self, deps):
        """Every choice of sample indices for the subgoals of the primitives deps: tuples aligned with deps."""
        return itertools.product(range(self.n), repeat=len(deps))

    def values(self, node):
        """{primitive index: subgoal} of the sample indices an E or X node stands for."""
        return {j: float(self.samples[k, j]) for j, k in zip(self.plans[node[1]].depends, node[2])}

    def _build(self, keep_roadmap_edges, anchored=None):
        """Transition costs of the samples (eqs. 4.13-4.14) and the graph's edges on the current roadmap; the
        geometry-dependent ones are evaluated lazily by plan(). Vertices: roadmap configurations ('r', k), the
        start ('S',), the entry ('E', i, key) of each primitive i with a transit and its exit ('X', i, key), key
        the sample indices of the subgoals its motion depends on, and the goal ('G',). The transition cost of
        primitive i's subgoal is carried by its motion edge. anchored: the entries of the previous update for
        the same samples; a p1 entry found there is connected to the roadmap at its previous configuration
        (its anchor) and its IK in the new scene is computed once the search evaluates an edge into it, so
        that a perception update does not solve the IK of every sample (the lazy edges into it are checked
        on the new configuration)."""
        sigma = self.policy.sigma
        self.nlp = np.array([[neg_log_prob(g, m, s) for g, m, s in zip(row, self.mu, sigma)] for row in self.samples])
        self.V, rm_edges = self.runner.planner(self.plans[0].transit).roadmap()
        # the roadmap's edges are evaluated lazily like the others: the PRM* (primitive_planning) keeps its
        # roadmap's geometry between queries but not its validity, so its edges and vertices may be in collision
        # in this scene (trusting them on the first update sent the reach through the table after the same
        # state's episodes had grown the roadmap)
        old = self.edges if keep_roadmap_edges else {}
        self.edges, self.entries, self.exits, self.anchors = {}, {}, {}, {}
        for i, j, L in rm_edges:
            for a, b in ((i, j), (j, i)):
                key = (('r', a), ('r', b))
                if key in old:
                    self.edges[key] = old[key]
                else:
                    self._add(*key, length=L)
        for key in self._keys(self.plans[0].depends):  # p1's entries connect to the roadmap
            node = ('E', 0, key)
            q = (anchored or {}).get(node)
            if q is not None:
                self.anchors[node] = q
            else:
                q = self._entry(node)
            if q is not None:
                self._connect(node, q, incoming=True)
                self._motion_edge(node, ('X', 0, key))
        for i in range(1, len(self.plans)):
            prev, cur = self.plans[i - 1].depends, self.plans[i].depends
            if self.plans[i].transit is None and not set(prev) <= set(cur):
                raise ValueError(f'primitive {i} starts where {i - 1} ended: it must depend on what that depends on')
            union = sorted(set(prev) | set(cur))
            for key in self._keys(union):
                pick = dict(zip(union, key))
                src = ('X', i - 1, tuple(pick[j] for j in prev))
                dst = ('X' if self.plans[i].transit is None else 'E', i, tuple(pick[j] for j in cur))
                if dst[0] == 'X':
                    self._motion_edge(src, dst)
                else:
                    self._add(src, dst, i)
            if self.plans[i].transit is not None:
                for key in self._keys(cur):
                    self._motion_edge(('E', i, key), ('X', i, key))
        last = len(self.plans) - 1
        for key in self._keys(self.plans[last].depends):
            self._add(('X', last, key), ('G',), last).evaluated = True

    def _add(self, src, dst, primitive=0, transition=0.0, length=0.0):
        edge = Edge(src, dst, int(primitive), float(transition), float(length), kinds=(kind(src), kind(dst)))
        self.edges[(src, dst)] = edge
        return edge

    def _motion_edge(self, src, dst):
        i = dst[1]
        edge = self._add(src, dst, i, transition=self.nlp[dst[2][self.plans[i].depends.index(i)], i])
        if self._motion_key(dst) in self.excluded:
            edge.evaluated, edge.feasible = True, False
        return edge

    def _motion_key(self, node):
        return node[1], tuple(sorted(self.values(node).items()))

    def exclude(self, node):
        """The motion into X node `node` failed when it was executed: no later plan uses that primitive with
        those subgoal values (kept through perception updates and resampling, which rebuild the edges)."""
        self.excluded.add(self._motion_key(node))
        for e in self.edges.values():
            if e.dst == node:
                e.evaluated, e.feasible = True, False

    def _connect(self, node, q, incoming):
        """Lazy straight-line edges between a configuration and its k nearest roadmap vertices."""
        if len(self.V) == 0:
            return
        d = np.linalg.norm(self.V - q, axis=1)
        for k in np.argsort(d)[:self.knn]:
            src, dst = (('r', int(k)), node) if incoming else (node, ('r', int(k)))
            self._add(src, dst, length=float(d[k]))

    def _entry(self, node):
        """The entry configuration of an E node in the current scene (PlanScene.entry, computed once), or None."""
        if node not in self.entries:
            self.entries[node], _ = self.scene.entry(node[1], self.values(node))
        return self.entries[node]

    def _config(self, node):
        kind = node[0]
        if kind == 'r':
            return self.V[node[1]]
        if kind == 'E':
            return self._entry(node)
        if kind == 'X':
            return self.exits[node]
        if kind == 'S':
            return self.q_start
        raise ValueError(f'no stored configuration for {node}')

    def _straight_path(self, edge):
        """The straight joint segment of an edge between stored configurations, in steps <= delta."""
        return interpolate_path(np.array([self._config(edge.src), self._config(edge.dst)]), self.runner.delta)

    # ---------------------------------------------------------------- lazy evaluation
    def _evaluate(self, edge):
        """Evaluate an edge in the current scene (_evaluate_motion): whether it is feasible. A ValueError of the
        scene's own input checks (e.g. a non-finite pose or path) makes the edge infeasible rather than ending
        the closed loop."""
        self.stats['evaluations'] += 1
        edge.evaluated = True
        try:
            edge.feasible = self._evaluate_motion(edge)
        except ValueError:
            edge.feasible = False
        return edge.feasible

    def _evaluate_motion(self, edge):
        """Whether an edge is feasible, its steps and length set: a straight segment of the p1 roadmap (collision
        check), the transit into a later primitive's entry (IK of the entry, query of its PRM* planner), or a
        primitive's motion (PlanScene.motion); False at once into or from an entry without IK."""
        a, b = edge.src, edge.dst
        if b[0] == 'r' or (b[0] == 'E' and b[1] == 0):
            if b[0] == 'E' and self._entry(b) is None:
                return False
            path = self._straight_path(edge)
            self.scene.setup_transit(0, {})
            feasible = self.runner.checker.path_valid(path)
            edge.steps = [('move', path, (), 0.03)]
        elif b[0] == 'E':
            i = b[1]
            feasible = self._entry(b) is not None
            if feasible:
                touching = self.scene.setup_transit(i, self.values(b))
                res = self.runner.plan_between(self.plans[i].transit, self.exits[a], self.entries[b],
                                               allowed=self.runner.checker.allowed, time_limit=self.plan_time)
                feasible = res.success
                edge.steps = [('move', res.path, touching, 0.03)] if res.success else []
        else:
            q_start = self._config(a)
            if q_start is None:
                return False
            steps, q_end, _ = self.scene.motion(b[1], self.values(b), q_start)
            feasible = steps is not None
            if feasible:
                edge.steps, self.exits[b] = steps, q_end
        edge.length = sum(path_length(s[1]) for s in edge.steps if s[0] == 'move')
        return feasible

    def _cost(self, edge, estimates):
        if edge.evaluated:
            return self.w_c * edge.length + edge.transition if edge.feasible else INF
        return self.w_c * max(edge.length, estimates.get(edge.kinds, 0.0)) + edge.transition

    def _estimates(self):
        """Mean evaluated length per edge kind: the estimate for edges of that kind not evaluated yet."""
        sums = {}
        for e in self.edges.values():
            if e.evaluated and e.feasible:
                s = sums.setdefault(e.kinds, [0.0, 0])
                s[0] += e.length
                s[1] += 1
        return {k: v[0] / v[1] for k, v in sums.items()}

    # ---------------------------------------------------------------- search
    def plan(self, q_start, max_rounds=200):
        """Lazy shortest path from q_start to G; returns (cost, [Edge]) or (inf, [])."""
        self.stats['plans'] += 1
        self.q_start = np.asarray(q_start, float)
        for key in [k for k in self.edges if k[0] == ('S',)]:
            del self.edges[key]
        self._connect(('S',), self.q_start, incoming=False)
        for node, q in list(self.anchors.items()) + [(n, q) for n, q in self.entries.items() if n not in self.anchors]:
            if node[1] == 0 and q is not None:
                self._add(('S',), node, length=float(np.linalg.norm(q - self.q_start)))
        adj = {}
        for (a, b), e in self.edges.items():
            adj.setdefault(a, []).append((b, e))
        for _ in range(max_rounds):
            est = self._estimates()
            cost, nodes = dijkstra(adj, ('S',), ('G',), lambda e: self._cost(e, est))
            if not nodes:
                return INF, []
            path_edges = [self.edges[(a, b)] for a, b in zip(nodes[:-1], nodes[1:])]
            # the PRM* queries of transits into later primitives last: the path's cheaper edges (IK, Cartesian
            # motions, straight segments) often fail first, and then the query is not needed
            todo = sorted((e for e in path_edges if not e.evaluated), key=lambda e: e.dst[0] == 'E' and e.dst[1] > 0)
            if not todo:
                for e in path_edges:
                    if e.src[0] == e.dst[0] == 'r' and not e.steps:  # validated by PRM*: its straight segment
                        e.steps = [('move', self._straight_path(e), (), 0.03)]
                return cost, path_edges
            for e in todo:
                if not self._evaluate(e):
                    break
        return INF, []

    def plan_or_resample(self, q_start, after_move, resample=3):
        """plan(q_start); while no sequence of the sampled subgoals is feasible, up to `resample` times: draw a
        new set, the k-th (k = 0, 1, ...) with spread k + 2, or k + 1 after the object moved (the kept samples
        came from the old pose; the first new set is drawn at the moved pose's own spread), and plan again.
        Returns (cost, [Edge], number of resamples)."""
        cost, path_edges = self.plan(q_start)
        first = 1.0 if after_move else 2.0
        k = 0
        while not path_edges and k < int(resample):
            self.resample(first + k)
            cost, path_edges = self.plan(q_start)
            k += 1
        return cost, path_edges, k

    def joint_path(self, path_edges):
        """The joint path of a plan: the start configuration and every 'move' step of its edges (N, 7)."""
        return np.vstack([self.q_start] + [step[1] for e in path_edges for step in e.steps if step[0] == 'move'])

    def chosen(self, path_edges):
        """{primitive index: subgoal} of a plan."""
        g = {}
        for e in path_edges:
            if e.dst[0] in ('E', 'X'):
                g.update(self.values(e.dst))
        return g

    def chosen_subgoals(self, path_edges):
        """Subgoals (N,) chosen by a path through the roadmap, one per primitive."""
        g = self.chosen(path_edges)
        return np.array([g[i] for i in range(len(self.plans))])


def _reach_path(path_edges):
    """Joint path of the part of a plan executed under perception updates, the transit into the first
    primitive's entry (the microwave's pre-grasp), the object links it plans to touch, and the index of the
    edge the rest starts with: (path, links, edge index)."""
    parts, links = [], set()
    for k, e in enumerate(path_edges):
        for step in e.steps:
            parts.append(step[1] if not parts else step[1][1:])
            links.update(step[2])
        if e.dst[0] == 'E' and e.dst[1] == 0:
            return np.vstack(parts), tuple(sorted(links)), k + 1
    raise ValueError('plan has no entry into its first primitive')


def run_closed_loop(runner, policy, state, perturb=None, update_period=0.5, n_samples=10, seed=0,
                    max_cycles=40, tolerance=(0.01, 0.02), resample=3, entry_tolerance=ENTRY_TOLERANCE, retries=3,
                    recoveries=2):
    """Algorithm 4 in the simulator: perceive, update the roadmap, re-plan, execute until the next update.

    The transit into the first primitive's entry (the microwave's pre-grasp) runs under perception updates
    every `update_period` s of sim time: if the estimated object pose moved by more than `tolerance` (m, rad)
    since the last plan, the roadmap is updated and the plan re-planned from the current configuration. At
    the entry the arm stops and looks again: the hand camera is close now and the estimate better
    (task_model.PoseEstimator); if it moved by more than `entry_tolerance` (the error the grasp takes), the
    loop re-plans from there and looks again at the new entry; once the estimate holds, the primitives are
    executed. Then the rest of the plan is committed (the object is held), except that before each later
    primitive the task may plan it afresh from what it perceives (PlanScene.replan, e.g. the microwave's p3
    when the door stopped away from the planned pull angle).
    When a committed primitive fails with an outcome the task observes and can undo (PlanScene.recover: the
    microwave's gripper closed on nothing, or a door that stayed short of the planned angle), the arm backs
    off to where the plan can start again, the failed motion is excluded for those subgoals
    (SpatiotemporalRoadmap.exclude) and the loop perceives and re-plans from the configuration it stands
    in, at most `recoveries` times; every recovery is reported (primitive, failure, subgoals).
    When no sequence is feasible for the estimate even so, the arm stands still for `update_period` and
    the loop plans again on the next estimate (the filter has one more measurement), up to `retries` times,
    and gives up at once if the estimate did not change (the truth, or a noise-free estimator).
    perturb(sim) is called at every perception update before perceiving (to move the object in the
    simulation). If no sequence of the sampled subgoals is feasible, up to `resample` new subgoal sets are
    drawn from the current distribution, the k-th with its standard deviations widened k + 1 times (the
    learned mean can sit outside a narrow feasible band, e.g. of the microwave's pitch g3; the transition
    costs keep using sigma_g, so the likeliest feasible subgoals still win). After the object moved, the
    samples kept from before were drawn at the old pose: the first new set is then drawn at the moved pose's
    own spread. Returns a dict: success, reason, outcome (the task's success check), subgoals, re-plans (all,
    and those at the entry: entry_replans), recoveries, the subgoal sets drawn after the first (resamples)
    and the subgoal samples drawn in all (subgoal_samples), every look (sim time, at the entry or not, change
    of the estimate since the plan, re-planned), the estimates planned on ('poses'; their grasp link
    positions 'grasp_links'), planning times, the p1 roadmap's configurations ('roadmap') and the joint path
    of the last plan ('path').
    """
    runner.set_state(state)
    sim = runner.sim
    sim.reset()
    sim.clear_contacts()
    runner.estimator.redraw()
    st = SpatiotemporalRoadmap(runner, policy, n_samples, seed)
    info = {'replans': 0, 'entry_replans': 0, 'resamples': 0, 'subgoal_samples': 0, 'plan_times': [],
            'update_times': [], 'success': False, 'reason': '', 'poses': [], 'grasp_links': [], 'looks': [],
            'recoveries': []}
    while True:
        plan_edges, rest_edge = _reach_entry(runner, st, info, perturb, update_period, n_samples, max_cycles,
                                             tolerance, resample, entry_tolerance, retries)
        if plan_edges is None:
            return info
        info['roadmap'] = st.V
        info['path'] = st.joint_path(plan_edges)
        chosen = st.chosen(plan_edges)
        failed, out = _commit(runner, st.scene, plan_edges[rest_edge:], chosen, info)
        if failed is None:
            break
        back = st.scene.recover(failed.primitive, chosen, out) \
            if len(info['recoveries']) < int(recoveries) and failed.dst[0] == 'X' else None
        if back is None:
            info['reason'] = out.reason
            return info
        info['recoveries'].append({'primitive': runner.task.primitives[failed.primitive].name, 'reason': out.reason,
                                   'subgoals': info['subgoals']})
        undone = back(runner)
        if not undone.success:
            info['reason'] = f'{out.reason}; backing off: {undone.reason}'
            return info
        st.exclude(failed.dst)  # and plan again from here, on what is perceived now
    ok, info['outcome'] = runner.task.impl.success(runner)
    info['success'] = bool(ok)
    info['reason'] = '' if ok else info['outcome']
    info['stats'] = dict(st.stats)
    return info


def _reach_entry(runner, st, info, perturb, update_period, n_samples, max_cycles, tolerance, resample,
                 entry_tolerance, retries):
    """The perception cycles of run_closed_loop, from a first look (the roadmap updated and planned on it) up
    to the first primitive's entry, where the estimate holds: (plan edges, index of the first edge after the
    entry), or (None, None) with info['reason'] set."""
    sim = runner.sim
    last_pose = None
    touching = ()
    at_entry = False  # the transit into the first primitive's entry has ended
    failed = 0  # plans in a row that found no sequence
    first = not info['poses']  # the loop's first plan, not one after a recovery
    for _ in range(int(max_cycles)):
        if perturb is not None:
            perturb(sim)
        ctx = runner.perceive()
        e = ctx['objects'][runner.task.object]
        pose = np.array(list(e['position']) + [e['yaw']])
        tol = entry_tolerance if at_entry else tolerance
        change = (INF, INF) if last_pose is None else (float(np.linalg.norm(pose[:3] - last_pose[:3])),
                                                       float(abs(pose[3] - last_pose[3])))
        if failed and change == (0.0, 0.0):
            info['reason'] = 'no plan'  # nothing new to plan on
            return None, None
        moved = failed > 0 or change[0] > tol[0] or change[1] > tol[1]
        info['looks'].append({'sim_time': sim.sim_time, 'at_entry': at_entry, 'change': list(change),
                              'replanned': bool(moved)})
        if not moved and at_entry:
            return plan_edges, rest_edge  # the estimate at the entry agrees with the plan: execute the primitives
        if moved:
            t0 = time.time()
            st.update(ctx, grow_seconds=0.3 if first else 0.05)
            info['update_times'].append(time.time() - t0)
            t0 = time.time()
            cost, plan_edges, drawn = st.plan_or_resample(sim.joint_positions(LIMB), not first, resample)
            info['plan_times'].append(time.time() - t0)
            info['resamples'] += drawn
            info['subgoal_samples'] = int(n_samples) * (1 + info['resamples'])
            info['replans'] += not first
            info['entry_replans'] += at_entry
            info['poses'].append(pose.tolist())
            info['grasp_links'].append(np.asarray(e.get('grasp_link', e)['position'], float).tolist())
            last_pose, first = pose, False
            if not plan_edges:
                failed += 1
                if failed > int(retries):
                    info['reason'] = 'no plan'
                    return None, None
                # the arm holds (or runs the last plan's transit on) and looks again
                held = runner.wait(update_period, touching, 'waiting for a plan')
                if not held.success:
                    info['reason'] = held.reason
                    return None, None
                continue
            failed = 0
            info['subgoals'] = st.chosen_subgoals(plan_edges).tolist()  # also reported when execution fails
            reach, touching, rest_edge = _reach_path(plan_edges)
            at_entry = len(reach) < 2
            out = PrimitiveOutcome(True, 0.0) if at_entry else _start(runner, reach)
            if not out.success:
                info['reason'] = out.reason
                return None, None
            if at_entry:
                continue
        t_end = sim.sim_time + update_period
        t0 = sim.sim_time
        while sim.trajectory_status(LIMB).state in ('active', 'pending') and sim.sim_time < t_end:
            sim.step()
        if _collided(runner, t0, touching, info):
            return None, None
        status = sim.trajectory_status(LIMB)
        if status.done:
            if status.state != 'succeeded':
                info['reason'] = f'reach trajectory {status.state}: {status.error_string}'
                return None, None
            settle(runner)  # look from where the arm stopped
            at_entry = True
    info['reason'] = 'too many cycles'
    return None, None


def _commit(runner, scene, edges, chosen, info):
    """Execute the committed rest of a plan (`edges`, after the first primitive's entry; `chosen` its
    subgoals), each later primitive planned afresh where the task asks for it (PlanScene.replan, counted in
    info['replans']): (None, None), or (the edge whose step failed, its PrimitiveOutcome); a primitive the
    task re-planned fails with the first of its planned edges."""
    asked, replanned = set(), set()
    for k, e in enumerate(edges):
        i = e.primitive
        if i not in asked and k > 0:
            asked.add(i)
            fresh = scene.replan(i, chosen)
            if fresh is not None:
                info['replans'] += 1
                replanned.add(i)
                out = fresh(runner)
                if not out.success:
                    return e, out
        if i in replanned:
            continue
        for step in e.steps:
            if step[0] == 'call':
                out = step[1](runner)
            else:
                out = runner.execute(step[1], step[2], f'{runner.task.primitives[i].name}', goal_tolerance=step[3])
            if not out.success:
                return e, out
    return None, None


def _collided(runner, since, touching, info):
    """Whether an unplanned contact happened since sim time `since` (then info['reason'] says which)."""
    bad = runner.unplanned_contacts(since, touching)
    if bad:
        info['reason'] = f'collision {bad[0]}'
    return bool(bad)


def _start(runner, path):
    times, vel = runner.timing(path)
    try:
        runner.sim.start_trajectory(LIMB, runner.arm.joint_names, times[1:], path[1:], vel[1:],
                                    goal_tolerance=0.03, goal_time_tolerance=0.3)
    except ValueError as exc:
        return PrimitiveOutcome(False, 0.0, f'reach trajectory rejected: {exc}')
    return PrimitiveOutcome(True, path_length(path))
