"""Chapter 4 over DDS with the second task model: the sequential planner plans pick-and-place on the
spatiotemporal roadmap (the same planner, through the task model interface) with the policy the learner
publishes (the one learned with Algorithm 3 on the reduced grid, shipped), and the simulated Baxter places
the bottle at the target."""
import numpy as np
import pytest

from manip_learning_msgs.msg import SubgoalPolicy, TaskContext
from manip_learning_msgs.srv import PlanSequence
from manip_learning_ros.ros.node_tools import LATCHED
from manip_learning_ros.sequential import load_task
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    home = tmp_path_factory.mktemp('ch4_pick_place')
    nodes = {'sim': NodeProcess('baxter_sim', 'baxter_sim', {'scene': 'pick_place', 'real_time_factor': 3.0}),
             'learner': NodeProcess('subgoal_learner', 'subgoal_learner',
                                    {'task': 'pick_place', 'policy_file': str(home / 'pick_place.json')}),
             'planner': NodeProcess('sequential_planner', 'sequential_planner',
                                    {'task': 'pick_place', 'subgoal_samples': 5})}
    client = Client('ch4_pick_place_client')
    client.nodes = nodes
    client.policies = client.collect(SubgoalPolicy, '/subgoal_policy', LATCHED)
    client.contexts = client.collect(TaskContext, '/perception/task_context')
    try:
        yield client
    finally:
        client.close()
        stop_all(nodes)


def bottle_xy(graph):
    ctx = graph.contexts[-1]
    return np.array([ctx.object_poses[list(ctx.object_names).index('bottle')].position.x,
                     ctx.object_poses[list(ctx.object_names).index('bottle')].position.y])


def test_planner_places_the_bottle(graph):
    wait_until(lambda: graph.policies and graph.contexts, 180.0, 'no subgoal policy or task context')
    policy = graph.policies[-1]
    assert policy.task == 'pick_place' and policy.n_training_states > 0  # the shipped, learned policy
    target = np.asarray(load_task('pick_place').extra['target'])
    assert np.linalg.norm(bottle_xy(graph) - target) > 0.1
    reply = graph.call(PlanSequence, '/sequential_planner/plan', PlanSequence.Request(task='pick_place', execute=True),
                       timeout=400.0)
    print(reply.message)
    assert reply.success and len(reply.subgoals) == 5, reply.message
    del graph.contexts[:]
    wait_until(lambda: graph.contexts, 10.0, 'no task context')
    assert np.linalg.norm(bottle_xy(graph) - target) <= 0.05
