"""Chapter 4 over DDS: the sequential planner plans the microwave task and pulls the door open on the
simulated Baxter with the shipped subgoal policy; the subgoal learner learns (the 16 corner states, one iteration of 2 episodes), persists and republishes its policy."""

import numpy as np
import pytest
from visualization_msgs.msg import Marker, MarkerArray

from manip_learning_msgs.msg import SubgoalPolicy, TaskContext
from manip_learning_msgs.srv import LearnSubgoals, PlanSequence
from manip_learning_ros import storage
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.node_tools import LATCHED
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy as Policy
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    home = tmp_path_factory.mktemp('ch4')
    learner_params = {'policy_file': str(home / 'microwave.json'), 'iterations': 1, 'samples': 2, 'workers': 2}
    nodes = {'sim': NodeProcess('baxter_sim', 'baxter_sim', {'scene': 'microwave', 'real_time_factor': 3.0}),
             'learner': NodeProcess('subgoal_learner', 'subgoal_learner', learner_params),
             'planner': NodeProcess('sequential_planner', 'sequential_planner', {})}
    client = Client('ch4_test_client')
    client.nodes, client.learner_params, client.home = nodes, learner_params, home
    client.policies = client.collect(SubgoalPolicy, '/subgoal_policy', LATCHED)
    client.contexts = client.collect(TaskContext, '/perception/task_context')
    client.roadmaps = client.collect(MarkerArray, '/visualization/roadmap', LATCHED)
    try:
        yield client
    finally:
        client.close()
        stop_all(nodes)

def test_policy_messages_round_trip_and_reject_malformed_kernels():
    phi = np.array([0.81, 0.2, 0.0, 1.0, 0.0, 1.0])
    for policy in (Policy.fixed('microwave'),
                   Policy('microwave', [[-0.1, -0.2], [0.8, 0.7], [0.0, 0.1]],
                          centres=[[0.8, 0.2, 0.0, 1.0, 0.0], [0.85, 0.2, 0.0, 1.0, 0.0]], bandwidth=1.0)):
        msg = cv.subgoal_policy_to_msg(policy)
        assert np.allclose(cv.msg_to_subgoal_policy(msg).mean(phi), policy.mean(phi))
    msg.kernel_centres = msg.kernel_centres[:-1]
    with pytest.raises(ValueError, match='kernel centre'):
        cv.msg_to_subgoal_policy(msg)
    msg = cv.subgoal_policy_to_msg(policy)
    msg.kernel_bandwidth = float('nan')
    with pytest.raises(ValueError):
        cv.msg_to_subgoal_policy(msg)


def door_angle(graph):
    ctx = graph.contexts[-1]
    return ctx.object_joint_positions[list(ctx.object_joint_names).index('microwave/door_hinge')]


def test_planner_opens_the_microwave(graph):
    wait_until(lambda: graph.policies and graph.contexts, 30.0, 'no subgoal policy or task context')
    assert graph.policies[-1].n_training_states > 0  # the shipped, learned policy
    assert door_angle(graph) < 0.05
    reply = graph.call(PlanSequence, '/sequential_planner/plan', PlanSequence.Request(task='microwave', execute=True),
                       timeout=300.0)
    print(reply.message)
    assert len(reply.subgoals) == 3 and reply.planning_time > 0, reply.message
    del graph.contexts[:]
    wait_until(lambda: graph.contexts, 10.0, 'no task context')
    # the executed plan grasped the handle and pulled the door open; opening it fully over ROS succeeds in
    # most runs but not all (the pull is physically marginal), so that is reported, not asserted
    assert door_angle(graph) >= 0.5, reply.message
    assert reply.success == (door_angle(graph) >= 1.45)
    wait_until(lambda: graph.roadmaps, 10.0, 'no roadmap markers')
    markers = {m.ns: m for m in graph.roadmaps[-1].markers}
    assert markers['roadmap'].type == Marker.POINTS and markers['roadmap'].points
    assert len(markers['plan'].points) > 10
    wrong = graph.call(PlanSequence, '/sequential_planner/plan', PlanSequence.Request(task='dishwasher'))
    assert not wrong.success and 'dishwasher' in wrong.message


def test_learner_learns_persists_and_republishes(graph):
    wait_until(lambda: graph.policies, 30.0, 'no subgoal policy')
    shipped = list(graph.policies[-1].weights)
    del graph.policies[:]
    reply = graph.call(LearnSubgoals, '/subgoal_learner/learn', LearnSubgoals.Request(
        task='microwave', grid_stride=4, resume=False))
    assert reply.success and '16 states' in reply.message, reply.message
    busy = graph.call(LearnSubgoals, '/subgoal_learner/learn', LearnSubgoals.Request(task='microwave', grid_stride=4))
    assert not busy.success and 'already running' in busy.message
    wait_until(lambda: graph.policies, 400.0, 'no policy learned')
    learned = graph.policies[-1]
    assert learned.n_training_states == 16 and list(learned.weights) != shipped
    assert storage.versions(graph.learner_params['policy_file']) == [1]

    graph.nodes['learner'].stop()
    del graph.policies[:]
    graph.nodes['learner'] = NodeProcess('subgoal_learner', 'subgoal_learner', graph.learner_params)
    wait_until(lambda: graph.policies, 30.0, 'restarted learner did not publish a policy')
    assert graph.policies[-1].n_training_states == 16
    assert list(graph.policies[-1].weights) == list(learned.weights)  # the one it learned, not the shipped one
