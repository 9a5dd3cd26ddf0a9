from types import SimpleNamespace

import numpy as np
import pybullet as pb
import pytest

from manip_learning_ros.primitive_planning import PlanResult, interpolate_path, path_length
from manip_learning_ros.sequential_tasks import EpisodeRunner
from manip_learning_ros.spatiotemporal_roadmap import SpatiotemporalRoadmap, dijkstra, neg_log_prob, run_closed_loop
from manip_learning_ros.subgoal_learning import SubgoalPolicy


def test_dijkstra_and_transition_cost():
    adj = {'S': [('a', 1.0), ('b', 4.0)], 'a': [('b', 1.0), ('G', 5.0)], 'b': [('G', 1.0)]}
    cost, path = dijkstra(adj, 'S', 'G')
    assert cost == pytest.approx(3.0) and path == ['S', 'a', 'b', 'G']
    assert dijkstra(adj, 'G', 'S') == (float('inf'), [])
    with pytest.raises(ValueError):
        dijkstra({'S': [('G', -1.0)]}, 'S', 'G')
    assert neg_log_prob(0.8, 0.8, 0.1) == 0.0
    assert neg_log_prob(1.0, 0.8, 0.1) == pytest.approx(2.0)
    assert neg_log_prob(1.0, 0.8, 0.1) > neg_log_prob(0.9, 0.8, 0.1)


class _BallChecker:
    """Stub h(q): a ball of radius 0.3 around `centre` in joint space is in collision."""

    def __init__(self, centre):
        self.centre = np.asarray(centre, float)

    def allow(self, pairs):
        pass

    def set_object_joint(self, name, joint, value):
        pass

    def path_valid(self, path):
        return bool(np.all(np.linalg.norm(np.asarray(path) - self.centre, axis=1) > 0.3))


def _stub_roadmap():
    """A SpatiotemporalRoadmap on a stub runner whose PRM* query detours by +1 rad in joint 2."""
    queries = []

    def plan_between(key, a, b, allowed=(), time_limit=None):
        queries.append(key)
        path = interpolate_path(np.array([a, 0.5 * (a + b) + np.eye(7)[1], b]), 0.05)
        return PlanResult(True, path, path_length(path))
    runner = SimpleNamespace(task=SimpleNamespace(costs={'w_c': 0.1}, object='microwave'), delta=0.05,
                             checker=_BallChecker(np.eye(7)[0]), plan_between=plan_between)
    st = SpatiotemporalRoadmap(runner, SimpleNamespace(sigma=np.array([0.02, 0.1, 0.1])))
    st.samples = np.zeros((10, 3))
    return st, queries


def test_transit_is_warm_started_from_the_previous_transit():
    st, queries = _stub_roadmap()
    q_ret, q_above = np.zeros(7), 2.0 * np.eye(7)[0]  # the straight segment crosses the ball
    first = st._transit_path((1, 2, 3), q_ret, q_above)
    assert queries == ['insert'] and st.stats['transit_prm'] == 1
    # after a small move the previous transit, re-connected to the new ends, is reused without a query
    q_ret2, q_above2 = q_ret + 0.04, q_above - 0.04
    path = st._transit_path((1, 2, 3), q_ret2, q_above2)
    assert queries == ['insert'] and st.stats['transit_reused'] == 1
    assert np.allclose(path[0], q_ret2) and np.allclose(path[-1], q_above2)
    assert np.max(np.linalg.norm(np.diff(path, axis=0), axis=1)) <= 0.05 + 1e-9
    assert st.runner.checker.path_valid(path)
    assert path_length(path) == pytest.approx(path_length(first), abs=0.2)
    # the nearest known transit also serves other subgoals with nearby ends
    st._transit_path((4, 2, 3), q_ret2 + 0.02, q_above2)
    assert queries == ['insert'] and st.stats['transit_reused'] == 2
    # an obstacle on the known transit: it is not reused, PRM* is queried
    st.runner.checker.centre = 0.5 * (q_ret + q_above) + np.eye(7)[1]
    st._transit_path((1, 2, 3), q_ret2, q_above2)
    assert queries == ['insert', 'insert'] and st.stats['transit_prm'] == 2


def test_above_wedge_ik_is_seeded_with_the_nearest_previous_solution():
    st, _ = _stub_roadmap()
    q_grasp = np.full(7, 0.3)
    st.grasps = {0: None, 1: {'approach': np.array([np.zeros(7), q_grasp])}}
    assert np.array_equal(st._above_seed(0, 0), q_grasp)  # first cycle: a grasp configuration
    qa, qb = np.full(7, 0.1), np.full(7, 0.2)
    st._above_prev = [(np.array([0.8, -0.2]), qa), (np.array([1.1, 0.1]), qb)]
    st.samples[2, 1], st.samples[5, 2] = 1.05, 0.05
    assert np.array_equal(st._above_seed(2, 5), qb)
    st.samples[2, 1], st.samples[5, 2] = 0.85, -0.15
    assert np.array_equal(st._above_seed(2, 5), qa)


def test_replanning_after_the_microwave_moves():
    runner = EpisodeRunner('microwave')
    moved = []

    def perturb(sim):
        if sim.sim_time > 0.8 and not moved:
            sim.set_object_pose('microwave', [0.75, 0.12, -0.1], pb.getQuaternionFromEuler([0, 0, -0.3]))
            moved.append(sim.sim_time)
    info = run_closed_loop(runner, SubgoalPolicy.fixed('microwave'), np.array([0.7, 0.1, -0.1, -0.5]),
                           perturb=perturb)
    runner.close()
    assert moved and info['replans'] >= 1
    assert info['success'], info['reason']
    assert info['door_angle'] >= 1.45
