"""Chapter 2 over DDS: ingest replays a tracker session, the learner learns and stores the skill, a new
movement is generated for new object locations and executed on the simulated Baxter."""
import json
import math
import os

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point

from manip_learning_msgs.msg import ContactEvents, Demonstration, SkillModel
from manip_learning_msgs.srv import GenerateMovement, ReplaySession
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, LATCHED
from manip_learning_ros.paths import share_path
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration
DATA = share_path('data', 'demonstrations')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    library = str(tmp_path_factory.mktemp('skills'))
    nodes = {'sim': NodeProcess('baxter_sim', 'ch2_sim', {'scene': 'empty', 'real_time_factor': 3.0}),
             'ingest': NodeProcess('hand_tracker_ingest', 'ch2_ingest', {}),
             'learner': NodeProcess('segmenter_dmp_learner', 'ch2_learner', {'skill_library': library})}
    client = Client('ch2_test_client')
    client.library = library
    client.skills = client.collect(SkillModel, '/skills', LATCHED)
    client.contacts = client.collect(ContactEvents, '/robot/contacts')
    client.diagnostics = client.collect(DiagnosticArray, '/diagnostics')
    client.demo_pub = client.node.create_publisher(Demonstration, '/demonstrations', DEMONSTRATIONS_QOS)
    try:
        yield client
    finally:
        client.close()
        stop_all(nodes)

def test_bad_replays_are_rejected_with_a_reason(graph):
    missing = graph.call(ReplaySession, '/ch2_ingest/replay_session', ReplaySession.Request(path='/no/such.csv'))
    assert not missing.success and 'no/such.csv' in missing.message


def test_malformed_demonstration_is_rejected_and_nothing_is_learned(graph):
    bad = Demonstration(name='broken', task='broken', times=[0.0, 0.1, 0.2], palm=[Point()] * 2,
                        finger_gap=[0.0, 0.0, float('nan')])
    wait_until(lambda: graph.demo_pub.get_subscription_count() >= 1, 20.0, 'learner not subscribed')
    graph.demo_pub.publish(bad)
    wait_until(lambda: any('broken' in s.message for d in graph.diagnostics for s in d.status), 20.0,
               'no diagnostic about the malformed demonstration')
    assert not any(s.name == 'broken' for s in graph.skills)


def test_replay_learns_the_chop_skill_and_generation_executes_it(graph):
    truth = json.load(open(os.path.join(DATA, 'chop_train.json')))
    wait_until(lambda: graph.node.count_subscribers('/demonstrations') >= 1, 30.0, 'learner not subscribed')
    reply = graph.call(ReplaySession, '/ch2_ingest/replay_session',
                       ReplaySession.Request(path=os.path.join(DATA, 'chop_train.csv'), task='chop'))
    assert reply.success and reply.accepted == 1, reply.message
    wait_until(lambda: any(s.name == 'chop' for s in graph.skills), 60.0, 'no chop skill published')
    skill = next(s for s in graph.skills if s.name == 'chop')
    manipulation = [seg for seg in skill.segments if seg.label.startswith('manipulation')]
    assert len(manipulation) == 2 * truth['stroke_count']  # a down and an up movement per stroke
    assert abs(skill.key_times[0] - truth['grasp_time']) < 3 / 30.0
    assert os.path.isfile(os.path.join(graph.library, 'chop.v1.json'))

    grasp = np.array(truth['grasp_position']) + [0.05, 0.0, 0.0]
    release = np.array(truth['release_position']) + [0.05, 0.0, 0.0]
    request = GenerateMovement.Request(skill_name='chop', start=Point(x=0.55, y=0.35, z=0.25),
                                       grasp=Point(x=grasp[0], y=grasp[1], z=grasp[2]),
                                       release=Point(x=release[0], y=release[1], z=release[2]),
                                       duration=float(truth['duration']) * 1.5, execute=True)
    del graph.contacts[:]
    reply = graph.call(GenerateMovement, '/ch2_learner/generate', request, timeout=180.0)
    assert reply.success, reply.message
    path = np.array([[p.x, p.y, p.z] for p in reply.positions])
    assert np.linalg.norm(path[0] - [0.55, 0.35, 0.25]) < 1e-6
    assert np.min(np.linalg.norm(path - grasp, axis=1)) < 0.01
    assert np.min(np.linalg.norm(path - release, axis=1)) < 0.01
    assert 'manipulation' in reply.phases and math.isfinite(reply.execution_rms_error)
    print(f'executed chop: gripper RMS error {reply.execution_rms_error * 1000:.1f} mm')
    assert reply.execution_rms_error < 0.02
    assert not [e for c in graph.contacts for e in c.events], 'the arm touched something'
