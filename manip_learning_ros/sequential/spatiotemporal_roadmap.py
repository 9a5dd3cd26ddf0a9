"""Sequential motion planning on a spatiotemporal roadmap with re-planning (thesis 4.3.4, Algorithm 4).

Graph (microwave task, primitives p1 reach_grasp, p2 pull_open, p3 insert_push); vertices are pairs of a
configuration and a primitive (temporal index):
- p1 spatial roadmap: the PRM* roadmap of the `reach` planner (OMPL planner data, grown in every cycle),
  plus the current configuration S and the pre-grasp configurations of the 10 sampled subgoals g1^m,
  each connected to its 10 nearest roadmap vertices; spatial edge cost w_c x joint-path length.
- transition p1 -> p2 at the grasp configuration of g1^m: approach path + -log N(g1^m; mu_1(s), sigma_1)
  (eqs. 4.13-4.14; the constant of the log density is dropped, so the cost is 0.5 z^2 >= 0).
- p2 edges grasp(g1^m) -> retract(g1^m, g2^n): the Cartesian pull arc to g2^n, release and retract, plus
  the transition cost -log N(g2^n) into p3. The pulls from one grasp share one PullArc: its waypoints are
  computed once up to the largest g2^n, and the first failing waypoint rules out every g2^n beyond it.
- p3: transit retract(., g2^n) -> above-wedge(g2^n, g3^o), then the descent and push sweep to the goal G
  with the transition cost -log N(g3^o). The transit is a query of the `insert` planner, which is warm
  started (primitive_planning.PrimitivePlanner): the transit found before (in this or an earlier cycle)
  whose end configurations are nearest to the new ones is re-connected to them by straight segments and
  re-validated in the current scene; only if it collides does PRM* search.
The geometry-dependent edges (everything but the roadmap itself) are evaluated lazily: Dijkstra (heapq)
runs with estimated costs for edges not evaluated yet (their -log p plus the mean length of the evaluated
edges of the same kind, or the straight-line distance), the edges of the
best path are then evaluated (IK, collision checks, PRM* queries) and the search repeats until the best
path is fully evaluated (lazy shortest path). Spatial roadmap edges are re-validated lazily after every
scene change; the IK of a pre-grasp configuration is seeded with the previous cycle's solution of the same
sample g1^m, the IK above the wedge with the previous cycle's solution of the nearest (g2, g3). This keeps a
re-plan cheap after a perception update.

Closed loop (`run_closed_loop`): at each perception update (every `update_period` s of sim time) while the
robot is still reaching, the perceived state s gives mu_g = W phi(s); if the object moved, the roadmap is
grown, the geometry-dependent edges are reset, the transition costs re-evaluated and the shortest path
re-planned from the current configuration; the robot executes until the next update. Once the gripper
holds the handle the rest of the plan is committed (the microwave is held by the task), except that p3 is
re-planned from the perceived door when the pull left the door more than DOOR_TOLERANCE from g2.
"""
import dataclasses
import heapq
import time

import numpy as np

from manip_learning_ros.sequential.primitive_planning import interpolate_path, path_length
from manip_learning_ros.sequential.sequential_tasks import (LIMB, PrimitiveOutcome, close_on_handle, check_pulled, features,
                                                 insert_push, MicrowaveGeometry, plan_grasp, plan_insert, plan_pull,
                                                 plan_retract, PullArc)
from manip_learning_ros.sequential.subgoal_learning import sample_subgoals

INF = float('inf')
DOOR_TOLERANCE = 0.05   # rad: a door this far from the planned pull angle g2 gets p3 re-planned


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


@dataclasses.dataclass
class Edge:
    src: tuple
    dst: tuple
    transition: float = 0.0  # -log p of the subgoal chosen by this edge
    length: float = 0.0  # joint-path length once evaluated (optimistic 0 / straight line before)
    evaluated: bool = False
    feasible: bool = True
    steps: list = dataclasses.field(default_factory=list)  # ('move', path, planned_links, tol) | ('call', fn)


class SpatiotemporalRoadmap:
    """Algorithm 4 planner for the microwave task on top of an EpisodeRunner (sim, checker, PRM* planners)."""

    def __init__(self, runner, policy, n_samples=10, seed=0, knn=10, w_c=None, plan_time=0.3):
        self.runner, self.policy = runner, policy
        self.plan_time = float(plan_time)
        self.n, self.knn = int(n_samples), int(knn)
        self.rng = np.random.default_rng(seed)
        self.spread = 1.0  # subgoals are sampled from N(mu_g, (spread sigma_g)^2); the costs use sigma_g
        self.w_c = runner.task.costs['w_c'] if w_c is None else float(w_c)
        self.samples = None
        self.edges = {}
        self._ins, self._above_prev = {}, []
        self.stats = {'plans': 0, 'evaluations': 0}

    # ---------------------------------------------------------------- construction / update
    def update(self, context, grow_seconds=0.05):
        """Perception update: mu_g = W phi(s), (re)sample subgoals the first time, grow the p1 roadmap,
        reset the geometry-dependent edges and re-evaluate the transition costs."""
        self.context = context
        e = context['objects'][self.runner.task.object]
        self.geo = MicrowaveGeometry(e['position'], e['yaw'])
        self.mu = self.policy.mean(features(context, self.runner.task))
        if self.samples is None:
            self._draw_samples()
        if grow_seconds > 0:
            self.runner.checker.allow(())
            self.runner.checker.set_object_joint(self.runner.task.object, 'door_hinge', 0.0)
            self.runner.planner('reach').grow(grow_seconds)
        self._build(keep_roadmap_edges=False)

    def resample(self, spread):
        """New subgoal samples from N(mu_g, (spread sigma_g)^2) in the scene of the last update: the edges that
        depend on the samples are rebuilt; the roadmap's edges keep what was evaluated of them."""
        self.spread = float(spread)
        self._draw_samples()
        self._build(keep_roadmap_edges=True)

    def _draw_samples(self):
        self.samples = sample_subgoals(self.mu, self.spread * self.policy.sigma, self.runner.task.bounds, self.n,
                                       self.rng)

    def _build(self, keep_roadmap_edges):
        """Transition costs of the samples (eqs. 4.13-4.14) and the graph's edges on the current roadmap; the
        geometry-dependent ones are evaluated lazily by plan()."""
        sigma = self.policy.sigma
        self.nlp = np.array([[neg_log_prob(g, m, s) for g, m, s in zip(row, self.mu, sigma)] for row in self.samples])
        self.V, rm_edges = self.runner.planner('reach').roadmap()
        fresh = not self.edges  # first update: the roadmap edges were validated by PRM* in this scene
        old = self.edges if keep_roadmap_edges else {}
        self.edges = {}
        self._above_prev = [(v['subgoals'], v['q_above']) for v in self._ins.values() if v is not None]
        self._ins, self._q_ret, self._arcs = {}, {}, {}
        for i, j, L in rm_edges:
            for a, b in ((i, j), (j, i)):
                key = (('r', a), ('r', b))
                if key in old:
                    self.edges[key] = old[key]
                else:
                    self._add(*key, length=L).evaluated = fresh
        previous = getattr(self, 'grasps', {})
        self.grasps = {}
        for m in range(self.n):
            seed = previous[m]['q_pre'] if previous.get(m) is not None else None  # warm start after a move
            grasp, _ = plan_grasp(self.runner, self.geo, self.samples[m, 0], seed)
            self.grasps[m] = grasp
            if grasp is None:
                continue
            self._connect(('pre', m), grasp['q_pre'], incoming=True)
            edge = self._add(('pre', m), ('grasp', m), transition=self.nlp[m, 0],
                             length=path_length(grasp['approach']))
            edge.evaluated = True
            edge.steps = [('move', grasp['approach'], ('handle',), 0.03), ('call', close_on_handle)]
            for n in range(self.n):
                self._add(('grasp', m), ('ret', m, n), transition=self.nlp[n, 1])
        for n in range(self.n):
            for o in range(self.n):
                for m in range(self.n):
                    self._add(('ret', m, n), ('above', n, o), transition=self.nlp[o, 2])
                self._add(('above', n, o), ('G',))

    def _add(self, src, dst, transition=0.0, length=0.0):
        edge = Edge(src, dst, float(transition), float(length))
        self.edges[(src, dst)] = edge
        return edge

    def _connect(self, node, q, incoming):
        """Lazy straight-line edges between a configuration and its k nearest roadmap vertices."""
        if len(self.V) == 0:
            return
        d = np.linalg.norm(self.V - q, axis=1)
        for k in np.argsort(d)[:self.knn]:
            src, dst = (('r', int(k)), node) if incoming else (node, ('r', int(k)))
            self._add(src, dst, length=float(d[k]))

    def _config(self, node):
        kind = node[0]
        if kind == 'r':
            return self.V[node[1]]
        if kind == 'pre':
            return self.grasps[node[1]]['q_pre']
        if kind == 'S':
            return self.q_start
        raise ValueError(f'no stored configuration for {node}')

    def _straight_path(self, edge):
        """The straight joint segment of an edge between stored configurations, in steps <= delta."""
        return interpolate_path(np.array([self._config(edge.src), self._config(edge.dst)]), self.runner.delta)

    # ---------------------------------------------------------------- lazy evaluation
    def _evaluate(self, edge):
        self.stats['evaluations'] += 1
        edge.evaluated = True
        r, task = self.runner, self.runner.task
        a, b = edge.src, edge.dst
        try:
            if a[0] in ('r', 'S', 'pre') and b[0] in ('r', 'pre'):
                path = self._straight_path(edge)
                r.checker.allow(())
                r.checker.set_object_joint(task.object, 'door_hinge', 0.0)
                edge.feasible = r.checker.path_valid(path)
                edge.steps = [('move', path, (), 0.03)]
                edge.length = path_length(path)
            elif a[0] == 'grasp':
                m, n = b[1], b[2]
                g1, g2 = self.samples[m, 0], self.samples[n, 1]
                pull, why = plan_pull(r, self.geo, g1, self.grasps[m]['flip'], g2, None, self._arc(m))
                ret = None
                if pull is not None:
                    ret, why = plan_retract(r, pull['end'], pull['R'], pull['path'][-1], g2)
                edge.feasible = ret is not None
                if edge.feasible:
                    edge.steps = [('move', pull['path'], ('handle',), 0.25),
                                  ('call', lambda runner, g2=g2: check_pulled(runner, g2)),
                                  ('move', ret, ('handle',), 0.03)]
                    edge.length = path_length(pull['path']) + path_length(ret)
                    self._q_ret[(m, n)] = ret[-1]
            elif a[0] == 'ret':
                m, n, o = a[1], a[2], b[2]
                ins = self._insert(n, o)
                if ins is None:
                    edge.feasible = False
                else:
                    transit = self._transit_path(n, self._q_ret[(m, n)], ins['q_above'])
                    edge.feasible = transit is not None
                    if edge.feasible:
                        edge.steps = [('move', np.vstack([transit, ins['descent'][1:]]), (), 0.03)]
                        edge.length = path_length(transit) + path_length(ins['descent'])
            elif a[0] == 'above':
                ins = self._insert(a[1], a[2])
                edge.feasible = ins is not None
                if ins is not None:
                    edge.steps = [('move', ins['push'], ('door', 'handle'), 0.25)]
                    edge.length = path_length(ins['push'])
        except ValueError:
            edge.feasible = False
        return edge.feasible

    def _arc(self, m):
        """The pull arc of grasp g1^m, computed up to the largest sampled g2 on first use; the pulls to the g2^n
        at or beyond the first failing waypoint are infeasible together (their edges are marked at once)."""
        if m not in self._arcs:
            grasp = self.grasps[m]
            arc = PullArc(self.runner, self.geo, self.samples[m, 0], grasp['flip'], grasp['approach'][-1])
            arc.extend(float(np.max(self.samples[:, 1])))
            if arc.failed_at is not None:
                for n in np.flatnonzero(self.samples[:, 1] >= arc.failed_at - 1e-9):
                    edge = self.edges[(('grasp', m), ('ret', m, int(n)))]
                    edge.evaluated, edge.feasible = True, False
            self._arcs[m] = arc
        return self._arcs[m]

    def _transit_path(self, n, q_ret, q_above):
        """p3 transit with the door at g2^n, collision free with steps <= delta: a query of the `insert`
        planner (straight segment, else the known transits with the nearest ends re-connected and re-validated
        in the current scene, else PRM*)."""
        r = self.runner
        r.checker.allow(())
        r.checker.set_object_joint(r.task.object, 'door_hinge', self.samples[n, 1])
        res = r.plan_between('insert', q_ret, q_above, time_limit=self.plan_time)
        return res.path if res.success else None

    def _insert(self, n, o):
        key = (n, o)
        if key not in self._ins:
            seed = self._above_seed(n, o)
            self._ins[key], _ = plan_insert(self.runner, self.geo, self.samples[n, 1], self.samples[o, 2], seed)
            if self._ins[key] is not None:
                self._ins[key]['subgoals'] = self.samples[[n, o], [1, 2]]
        return self._ins[key]

    def _above_seed(self, n, o):
        """IK seed above the wedge: the previous cycle's solution for the nearest subgoals (g2, g3) in units of
        sigma (warm start after a move), else a grasp configuration."""
        if not self._above_prev:
            return self.grasps_any_q()
        g = self.samples[[n, o], [1, 2]]
        d = [np.sum(((g_prev - g) / self.policy.sigma[1:]) ** 2) for g_prev, _ in self._above_prev]
        return self._above_prev[int(np.argmin(d))][1]

    def grasps_any_q(self):
        for g in self.grasps.values():
            if g is not None:
                return g['approach'][-1]
        return self.runner.sim.joint_positions(LIMB)

    def _cost(self, edge, estimates):
        if edge.evaluated and not edge.feasible:
            return INF
        length = edge.length if edge.evaluated else max(edge.length, estimates.get((edge.src[0], edge.dst[0]), 0.0))
        return self.w_c * length + edge.transition

    def _estimates(self):
        """Mean evaluated length per edge kind: the estimate for edges of that kind not evaluated yet."""
        sums = {}
        for e in self.edges.values():
            if e.evaluated and e.feasible:
                s = sums.setdefault((e.src[0], e.dst[0]), [0.0, 0])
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
        for m, g in self.grasps.items():
            if g is not None:
                self._add(('S',), ('pre', m), length=float(np.linalg.norm(g['q_pre'] - self.q_start)))
        adj = {}
        for (a, b), e in self.edges.items():
            adj.setdefault(a, []).append((b, e))
        for _ in range(max_rounds):
            est = self._estimates()
            cost, nodes = dijkstra(adj, ('S',), ('G',), lambda e: self._cost(e, est))
            if not nodes:
                return INF, []
            path_edges = [self.edges[(a, b)] for a, b in zip(nodes[:-1], nodes[1:])]
            todo = [e for e in path_edges if not e.evaluated]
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

    def chosen_subgoals(self, path_edges):
        m = n = o = None
        for e in path_edges:
            if e.dst[0] == 'grasp':
                m = e.dst[1]
            if e.dst[0] == 'ret':
                n = e.dst[2]
            if e.dst[0] == 'above':
                o = e.dst[2]
        return np.array([self.samples[m, 0], self.samples[n, 1], self.samples[o, 2]])


def _reach_path(path_edges):
    """Joint path of the p1 part (start to the grasp, without the closing) and the index of the rest."""
    parts = []
    for k, e in enumerate(path_edges):
        for step in e.steps:
            if step[0] == 'call':
                return np.vstack(parts), k
            parts.append(step[1] if not parts else step[1][1:])
    raise ValueError('plan has no grasp')


def run_closed_loop(runner, policy, state, perturb=None, update_period=0.5, n_samples=10, seed=0,
                    max_cycles=40, tolerance=(0.01, 0.02), resample=3):
    """Algorithm 4 in the simulator: perceive, update the roadmap, re-plan, execute until the next update.

    perturb(sim) is called at every perception update before perceiving (to move the microwave in the
    simulation). If no sequence of the sampled subgoals is feasible, up to `resample` new subgoal sets are
    drawn from the current distribution, the k-th with its standard deviations widened k + 1 times (the
    learned mean can sit outside a narrow feasible band, e.g. of the pitch g3; the transition costs keep
    using sigma_g, so the likeliest feasible subgoals still win). After the object moved, the samples kept
    from before were drawn at the old pose: the first new set is then drawn at the moved pose's own spread.
    Returns a dict: success, reason, subgoals, re-plans, planning times, door angle, the p1 roadmap's
    configurations ('roadmap') and the joint path of the last plan ('path').
    """
    runner.set_state(state)
    sim = runner.sim
    sim.reset()
    sim.clear_contacts()
    st = SpatiotemporalRoadmap(runner, policy, n_samples, seed)
    info = {'replans': 0, 'plan_times': [], 'update_times': [], 'success': False, 'reason': ''}
    last_pose = None
    plan_edges = None
    for _ in range(int(max_cycles)):
        if perturb is not None:
            perturb(sim)
        ctx = runner.perceive()
        e = ctx['objects'][runner.task.object]
        pose = np.array(list(e['position']) + [e['yaw']])
        moved = last_pose is None or np.linalg.norm(pose[:3] - last_pose[:3]) > tolerance[0] or \
            abs(pose[3] - last_pose[3]) > tolerance[1]
        if moved:
            t0 = time.time()
            st.update(ctx, grow_seconds=0.3 if last_pose is None else 0.05)
            info['update_times'].append(time.time() - t0)
            t0 = time.time()
            cost, plan_edges, _ = st.plan_or_resample(sim.joint_positions(LIMB), last_pose is not None, resample)
            info['plan_times'].append(time.time() - t0)
            info['replans'] += last_pose is not None
            last_pose = pose
            if not plan_edges:
                info['reason'] = 'no plan'
                return info
            info['subgoals'] = st.chosen_subgoals(plan_edges).tolist()  # also reported when execution fails
            reach, rest_index = _reach_path(plan_edges)
            out = _start(runner, reach)
            if not out.success:
                info['reason'] = out.reason
                return info
        t_end = sim.sim_time + update_period
        t0 = sim.sim_time
        while sim.trajectory_status(LIMB).state in ('active', 'pending') and sim.sim_time < t_end:
            sim.step()
        bad = runner.unplanned_contacts(t0, ('handle',))
        if bad:
            info['reason'] = f'collision {bad[0]}'
            return info
        status = sim.trajectory_status(LIMB)
        if status.done:
            if status.state != 'succeeded':
                info['reason'] = f'reach trajectory {status.state}: {status.error_string}'
                return info
            break
    else:
        info['reason'] = 'too many cycles'
        return info
    info['roadmap'] = st.V
    info['path'] = st.joint_path(plan_edges)
    replanned_insert = False
    for e in plan_edges[rest_index:]:
        if e.src[0] == 'ret' and abs(sim.door_angle(runner.task.object) - st.samples[e.src[2], 1]) > DOOR_TOLERANCE:
            # p3 was planned for the door at the sampled pull angle g2; it stopped elsewhere: re-plan p3
            # (transit, descent, push) from the current state and the perceived door
            planned = st._ins.get((e.src[2], e.dst[2]))  # its IK solution above the wedge seeds the re-plan
            out = insert_push(runner, st.samples[e.dst[2], 2], None if planned is None else planned['q_above'])
            info['replans'] += 1
            replanned_insert = True
            if not out.success:
                info['reason'] = out.reason
                return info
            continue
        if e.src[0] == 'above' and replanned_insert:
            continue   # the push was part of the re-planned p3
        for step in e.steps:
            if step[0] == 'call':
                out = step[1](runner)
            else:
                if e.dst[0] == 'grasp':
                    continue  # the approach was part of the reach trajectory
                out = runner.execute(step[1], step[2], str(e.dst[0]), goal_tolerance=step[3])
            if not out.success:
                info['reason'] = out.reason
                return info
    info['door_angle'] = sim.door_angle(runner.task.object)
    info['success'] = info['door_angle'] >= float(runner.task.success['door_open'])
    info['reason'] = '' if info['success'] else f'door only at {info["door_angle"]:.2f} rad'
    info['stats'] = dict(st.stats)
    return info


def _start(runner, path):
    times, vel = runner.timing(path)
    try:
        runner.sim.start_trajectory(LIMB, runner.arm.joint_names, times[1:], path[1:], vel[1:],
                                    goal_tolerance=0.03, goal_time_tolerance=0.3)
    except ValueError as exc:
        return PrimitiveOutcome(False, 0.0, f'reach trajectory rejected: {exc}')
    return PrimitiveOutcome(True, path_length(path))
