from types import SimpleNamespace

import numpy as np
import pybullet as pb
import pytest

from manip_learning_ros.sequential.episodes import EpisodeRunner
from manip_learning_ros.sequential.microwave import MicrowavePlanScene
from manip_learning_ros.sequential.task_model import load_task
from manip_learning_ros.sequential.spatiotemporal_roadmap import SpatiotemporalRoadmap, dijkstra, neg_log_prob, run_closed_loop
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy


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


def _stub_roadmap():
    """A SpatiotemporalRoadmap on a stub runner (no simulator, no planners)."""
    runner = SimpleNamespace(task=SimpleNamespace(costs={'w_c': 0.1}, object='microwave'), delta=0.05)
    st = SpatiotemporalRoadmap(runner, SimpleNamespace(sigma=np.array([0.02, 0.1, 0.1])))
    st.samples = np.zeros((10, 3))
    return st


def test_above_wedge_ik_is_seeded_with_the_nearest_previous_solution():
    runner = SimpleNamespace(task=load_task('microwave'))
    scene = MicrowavePlanScene(runner, {'objects': {'microwave': {'position': [0.8, 0.2, 0.0], 'yaw': 0.0}}})
    q_grasp = np.full(7, 0.3)
    scene.grasps = {-0.1: None, 0.0: {'approach': np.array([np.zeros(7), q_grasp])}}
    assert np.array_equal(scene._above_seed(1.0, 0.0), q_grasp)  # first cycle: a grasp configuration
    qa, qb = np.full(7, 0.1), np.full(7, 0.2)
    scene.prev_inserts = [((0.8, -0.2), qa), ((1.1, 0.1), qb)]
    assert np.array_equal(scene._above_seed(1.05, 0.05), qb)
    assert np.array_equal(scene._above_seed(0.85, -0.15), qa)


def test_plan_through_roadmap_edges_moves_along_them_in_steps_of_delta():
    st = _stub_roadmap()
    st.knn = 1
    st.runner.checker = SimpleNamespace(path_valid=lambda path: True)
    st.scene = SimpleNamespace(setup_transit=lambda i, g: None)
    st.V = np.array([np.zeros(7), np.full(7, 0.4)])
    st._add(('r', 0), ('r', 1), length=np.linalg.norm(st.V[1])).evaluated = True  # validated by PRM*
    st._add(('r', 1), ('G',)).evaluated = True
    cost, edges = st.plan(np.full(7, -0.1))
    assert [e.dst for e in edges] == [('r', 0), ('r', 1), ('G',)]
    path = st.joint_path(edges)
    assert np.allclose(path[-1], st.V[1]) and np.max(np.abs(np.diff(path, axis=0))) <= 0.05 + 1e-9


def test_replanning_after_the_microwave_moves():
    runner = EpisodeRunner('microwave')
    moved = []

    def perturb(sim):
        if sim.sim_time > 0.8 and not moved:
            sim.set_object_pose('microwave', [0.75, 0.12, -0.1], pb.getQuaternionFromEuler([0, 0, -0.3]))
            moved.append(sim.sim_time)
    info = run_closed_loop(runner, SubgoalPolicy.fixed('microwave'), np.array([0.7, 0.1, -0.1, -0.5]),
                           perturb=perturb)
    assert moved and info['replans'] >= 1
    assert info['success'], info['reason']
    assert runner.sim.door_angle('microwave') >= 1.45
    runner.close()


def test_the_closed_loop_backs_off_and_replans_after_a_missed_grasp_and_a_short_pull(monkeypatch):
    """Failures the task observes after the plan was committed: the gripper closed on nothing (its approach
    spoiled to stop short of the bar), then a door that stayed short of the planned angle (the pull spoiled to
    stop a third of the way, the grasp holding). Each time the arm backs off to the pre-grasp, that motion is excluded
    and the loop re-plans from where it stands; the third plan opens the door."""
    motion, recover = MicrowavePlanScene.motion, MicrowavePlanScene.recover
    recovered = []

    def spoiled(self, i, g, q_start):
        steps, q_end, why = motion(self, i, g, q_start)
        if steps is not None and i == len(recovered) < 2:  # the grasps, then (after one recovery) the pulls
            steps = [(s[0], s[1][:max(2, len(s[1]) // 3)] if i else s[1][:2], *s[2:]) if k == 0 else s
                     for k, s in enumerate(steps)]
        return steps, q_end, why

    def recording(self, i, g, outcome):
        back = recover(self, i, g, outcome)
        recovered.append((i, outcome.reason, back is not None))
        return back
    monkeypatch.setattr(MicrowavePlanScene, 'motion', spoiled)
    monkeypatch.setattr(MicrowavePlanScene, 'recover', recording)
    runner = EpisodeRunner('microwave')
    info = run_closed_loop(runner, SubgoalPolicy.fixed('microwave'), np.array([0.7, 0.1, -0.1, -0.5]))
    door = runner.sim.door_angle('microwave')
    runner.close()
    assert [r[0] for r in recovered] == [0, 1] and all(r[2] for r in recovered), recovered
    assert 'grasp failed (gripper 0 %' in recovered[0][1] and 'door at' in recovered[1][1]
    assert [r['primitive'] for r in info['recoveries']] == ['reach_grasp', 'pull_open']
    assert info['success'], info['reason']
    assert door >= 1.45


def test_with_no_plan_the_loop_looks_again_only_if_the_estimate_changed():
    """Out of the arm's reach no sequence is feasible: on the truth the loop gives up after one plan, under
    perception error it stands still, looks again and plans on the new estimate `retries` more times."""
    state = np.array([1.3, 0.2, 0.0, 0.0])
    for perception, plans in ((None, 1), ('task', 2)):
        runner = EpisodeRunner('microwave', perception=perception, seed=1)
        info = run_closed_loop(runner, SubgoalPolicy.fixed('microwave'), state, retries=1, resample=0)
        runner.close()
        assert info['reason'] == 'no plan' and len(info['plan_times']) == plans, info
        assert len(info['poses']) == plans and (plans == 1 or not np.allclose(*info['poses']))


def test_an_update_after_a_move_solves_the_entry_ik_only_where_the_search_goes():
    """After a perception update the p1 entries sit at their previous configurations (anchors) until the
    search evaluates an edge into one: the entry it plans through is the pre-grasp of the moved scene. (At a
    pose where mu0's samples are feasible, so that the first path the search tries is a plan.)"""
    runner = EpisodeRunner('microwave')
    runner.set_state(np.array([0.8, 0.3, 0.0, 0.0]))
    runner.sim.reset()
    st = SpatiotemporalRoadmap(runner, SubgoalPolicy.fixed('microwave'), seed=0)
    st.update(runner.perceive(), grow_seconds=0.1)
    first = {n for n, q in st.entries.items() if q is not None}
    assert len(st.entries) == st.n and first and not st.anchors
    runner.sim.set_object_pose('microwave', [0.82, 0.32, 0.0], pb.getQuaternionFromEuler([0, 0, 0.05]))
    st.update(runner.perceive(), grow_seconds=0.0)
    assert set(st.anchors) == first and not st.entries  # no IK solved yet
    _, edges = st.plan(runner.sim.joint_positions('left'))
    assert edges
    entry = next(e.dst for e in edges if e.dst[:2] == ('E', 0))
    q = st.entries[entry]
    assert q is not None and len(st.entries) < st.n
    q_fresh, _ = MicrowavePlanScene(runner, runner.perceive()).entry(0, st.values(entry))
    assert np.allclose(runner.arm.fk(q)[0], runner.arm.fk(q_fresh)[0], atol=1e-3)
    assert np.allclose(runner.arm.fk(q)[1], runner.arm.fk(q_fresh)[1], atol=1e-2)
    runner.close()


def test_resampling_keeps_the_roadmap_and_what_was_evaluated_of_it():
    runner = EpisodeRunner('microwave')
    runner.set_state(np.array([0.8, 0.2, 0.0, 0.0]))
    st = SpatiotemporalRoadmap(runner, SubgoalPolicy.fixed('microwave'), seed=1)
    st.update(runner.perceive(), grow_seconds=0.1)
    roadmap = {k: e for k, e in st.edges.items() if k[0][0] == k[1][0] == 'r'}
    assert roadmap and not any(e.evaluated for e in roadmap.values())  # checked lazily, in this scene
    checked = next(iter(roadmap.values()))
    st._evaluate(checked)
    before, n_vertices = st.samples.copy(), len(st.V)
    st.resample(2.0)
    assert len(st.V) == n_vertices and not np.allclose(st.samples, before)
    assert all(st.edges[k] is e for k, e in roadmap.items()) and checked.evaluated
    runner.sim.set_object_pose('microwave', [0.85, 0.2, 0.0], pb.getQuaternionFromEuler([0, 0, 0.1]))
    st.update(runner.perceive(), grow_seconds=0.0)  # the scene changed: the roadmap's edges are re-validated
    assert not any(st.edges[k].evaluated for k in roadmap)
    runner.close()


def test_the_closed_loop_plans_on_the_estimate_and_replans_when_it_changes():
    """With the task model's perception error (about 1 cm and 2 degrees at the start, task_model.PoseEstimator)
    the planner plans on the estimated pose; a new estimate 0.8 s into the reach (the filter restarted) is
    re-planned for; at the pre-grasp the hand camera's close look moves the estimate and the loop re-plans
    the approach on it: the handle estimate it grasps on is nearer the truth than the first one, and the
    grasp holds."""
    runner = EpisodeRunner('microwave', perception='task', seed=5)
    state = np.array([0.8, 0.2, 0.0, 0.0])
    runner.set_state(state)
    runner.sim.reset()
    handle = np.asarray(runner.sim.task_context()['objects']['microwave']['grasp_link']['position'])
    changed = []

    def perturb(sim):
        if sim.sim_time > 0.8 and not changed:
            runner.estimator.redraw()
            changed.append(sim.sim_time)
    info = run_closed_loop(runner, SubgoalPolicy.fixed('microwave'), state, perturb=perturb)
    runner.close()
    estimates = np.array(info['poses'])
    assert changed and info['replans'] >= 1 and len(estimates) >= 2, info['reason']
    error = np.abs(estimates - state)
    assert np.all(error[:, :3] < 0.05) and np.all(error[:, 3] < 0.2) and np.any(error > 1e-4)
    assert not np.allclose(estimates[0], estimates[1])
    assert info['entry_replans'] >= 1, info['looks']
    entry = [look for look in info['looks'] if look['at_entry']]
    assert entry[0]['replanned'] and max(entry[0]['change'][0] / 0.002, entry[0]['change'][1] / 0.01) > 1
    assert not entry[-1]['replanned'] and entry[-1]['change'][0] <= 0.002 and entry[-1]['change'][1] <= 0.01
    first, last = (np.linalg.norm(np.array(info['grasp_links'][k]) - handle) for k in (0, -1))
    assert last < first and last < 0.003, (first, last)
    assert not info['reason'].startswith('reach_grasp') and 'grasp failed' not in info['reason'], info['reason']


def test_the_reach_is_checked_on_a_roadmap_other_episodes_grew():
    """Episodes at a state grow its reach roadmap (PRM*, which keeps no validity between queries); the closed
    loop's first update then searches that roadmap: its edges are checked in this scene. Trusting them sent the
    reach through the table here (the finger tip 911 N on it; the executed path's waypoints 9-39 in collision)."""
    runner = EpisodeRunner('microwave')
    state = np.array([0.898, 0.243, -0.044, 0.227])
    runner.set_state(state)
    for _ in range(3):
        assert runner.run(load_task('microwave').mu0).success
    info = run_closed_loop(runner, SubgoalPolicy.fixed('microwave'), state, seed=0)
    runner.close()
    assert info['success'], info['reason']
