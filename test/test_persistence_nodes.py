"""Learned data over real node processes: start-up with truncated, empty and stray files, kill -9 while
learning, restart republishing (issue 21, 'At start-up' and 'Learned data lost or corrupted')."""
import os
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from manip_learning_msgs.msg import AdaptedTrajectory, Demonstration, ObstacleSphere, RewardWeights, SkillModel, \
    SubgoalPolicy as SubgoalPolicyMsg, TaskContext
from manip_learning_msgs.srv import SubmitFeedback
from manip_learning_ros import storage
from manip_learning_ros.adaptation.coactive_learning import CoactiveLearner
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos
from manip_learning_ros.demonstration.hand_skill import SkillLibrary, learn_skill
from manip_learning_ros.paths import share_path
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, LATCHED, SKILLS_QOS, WEIGHTS_QOS
from ros_harness import Client, NodeProcess, wait_until
from test_segmentation import synthetic   # test/ is on sys.path under pytest's default import mode

pytestmark = pytest.mark.integration


@pytest.fixture
def client():
    client = Client('persistence_test_client')
    client.diagnostics = client.collect(DiagnosticArray, '/diagnostics', 50)
    client.started = []
    try:
        yield client
    finally:
        for node in client.started:
            node.stop()
        client.close()


def start(client, executable, name, parameters, ready='ready'):
    node = NodeProcess(executable, name, parameters)
    client.started.append(node)
    wait_until(lambda: ready in node.output() or not node.alive(), 60.0, f'{name} did not start')
    assert node.alive(), node.output()[-3000:]
    return node


def kill(client, node):
    """kill -9: no clean shutdown, no flush of anything the node had not written yet."""
    node.proc.kill()
    node.proc.wait()
    node.stop()
    client.started.remove(node)


def warned(client, text, node='persist_promp'):
    return any(text in s.message for d in client.diagnostics for s in d.status if s.name == node)


def call_until_answered(client, name, request, attempts=6):
    """A caller that retries: a request sent before the restarted server matched the client is lost."""
    for attempt in range(attempts):
        try:
            return client.call(SubmitFeedback, name, request, timeout=10.0)
        except TimeoutError:
            if attempt == attempts - 1:
                raise


def hand_demo(name, task, seed):
    stamps, palm, gap, _ = synthetic(task, n_strokes=3, seed=seed)
    msg = Demonstration(name=name, task=task, times=(stamps - stamps[0]).tolist(), palm=cv.array_to_points(palm),
                        finger_gap=gap.tolist())
    msg.header.stamp.sec = 1000 + seed
    return msg


def test_skill_learner_starts_on_damaged_files_republishes_and_learns_each_demonstration_once(client, tmp_path):
    library = SkillLibrary(tmp_path)
    stamps, palm, gap, _ = synthetic('chop', n_strokes=3, seed=1)
    for _ in range(2):
        library.save(learn_skill(stamps, palm, gap, name='chop'))
    library.save(learn_skill(stamps, palm, gap, name='wipe'))
    (tmp_path / 'chop.v2.json').write_text((tmp_path / 'chop.v2.json').read_text()[:500])     # truncated
    (tmp_path / 'chop (copy).json').write_text((tmp_path / 'chop.v1.json').read_text())       # stray copy
    (tmp_path / '.learned_demonstrations.json').write_text('["demo@1.0", "de')                # truncated
    skills = client.collect(SkillModel, '/skills', SKILLS_QOS)
    params = {'skill_library': str(tmp_path)}
    learner = start(client, 'segmenter_dmp_learner', 'persist_learner', params)
    out = learner.output()
    assert out.count('set aside') == 3, out
    wait_until(lambda: {(s.name, s.version) for s in skills} == {('chop', 1), ('wipe', 1)}, 20.0,
               f'stored skills not republished: {[(s.name, s.version) for s in skills]}')

    pub = client.node.create_publisher(Demonstration, '/demonstrations', DEMONSTRATIONS_QOS)
    pub.publish(hand_demo('chop_a', 'chop', 2))
    wait_until(lambda: library.versions('chop') == [1, 2], 120.0, 'demonstration not learned')
    kill(client, learner)                                      # right after the version's one write
    learner = start(client, 'segmenter_dmp_learner', 'persist_learner', params)
    pub.publish(hand_demo('chop_b', 'chop', 3))        # after the re-delivered chop_a (transient local, in order)
    wait_until(lambda: len(library.versions('chop')) >= 3, 120.0, 'new demonstration not learned after restart')
    time.sleep(1.0)
    assert library.versions('chop') == [1, 2, 3]       # chop_a was not learned a second time
    assert library.entry('chop', 3)[2]['task'] == 'chop'
    pub.publish(hand_demo('long', 'c' * 240, 4))       # its files' names would be too long (was a crash loop)
    wait_until(lambda: 'Demonstration.task: 240 characters, at most 100' in learner.output(), 60.0,
               'over-long task not refused')
    assert learner.alive()


def test_promp_starts_on_damaged_files_rebuilds_from_every_demonstration_and_refuses_out_of_limit_ones(
        client, tmp_path):
    arm = BaxterArm('left')
    demos = load_demos(share_path('data', 'transfer_demos', 'train.json'))
    model = tmp_path / 'transfer.json'
    params = {'model_file': str(model), 'steps': 100}
    node = start(client, 'promp_imitator', 'persist_promp', params)
    pub = client.node.create_publisher(Demonstration, '/demonstrations', DEMONSTRATIONS_QOS)
    wait_until(lambda: pub.get_subscription_count() >= 1, 20.0, 'imitator not subscribed')
    rng = np.random.default_rng(0)
    for k, demo in enumerate(demos[:3]):
        q = np.clip(demo['positions'] + rng.normal(0.0, 0.02, 7), arm.lower, arm.upper)
        msg = Demonstration(name=f'kin{k}', task='transfer', joint_trajectory=cv.arrays_to_joint_trajectory(
            arm.joint_names, demo['stamps'], q))
        msg.header.stamp.sec = k + 1
        pub.publish(msg)
    bad = demos[3]['positions'].copy()
    bad[:, 0] = np.linspace(3.0, 6.0, len(bad))
    pub.publish(Demonstration(name='beyond', task='transfer', joint_trajectory=cv.arrays_to_joint_trajectory(
        arm.joint_names, demos[3]['stamps'], bad)))
    learned_dir = tmp_path / 'transfer.demonstrations'
    wait_until(lambda: learned_dir.is_dir() and len(os.listdir(learned_dir)) == 3 and warned(client, 'beyond'),
               60.0, 'demonstrations not learned / out-of-limit one not refused')
    assert warned(client, 'outside the joint limits: joint 0 reaches 3.000'), [
        s.message for d in client.diagnostics for s in d.status]
    kill(client, node)

    model.write_text(model.read_text()[:2000])                                         # truncated model
    (tmp_path / 'transfer.learned_demonstrations.json').write_text('["kin0@1.0000')  # an old seen-set, truncated
    node = start(client, 'promp_imitator', 'persist_promp', params)
    out = node.output()
    assert 'set aside' in out and f'demonstrations={len(demos) + 3}' in out, out    # all 3 learned ones are in
    del client.diagnostics[:]
    time.sleep(3.0)                                              # the 4 published ones are re-delivered
    assert len(os.listdir(learned_dir)) == 3 and node.alive()
    assert not warned(client, 'relearned')                       # none of the re-delivered ones learned again


def adaptation(arm, stamp):
    T = 20
    q0 = np.array([-0.9, -1.0, 0.6, 1.8, -0.4, 0.9, -2.5])
    y_D = q0 + np.linspace(0, 1, T + 1)[:, None] * np.array([-0.3, 0.2, 0.0, -0.3, 0.1, 0.1, 0.0])
    y = y_D + 0.02 * np.sin(np.linspace(0, np.pi, T + 1))[:, None] * np.array([0, 1, 0, -1, 0, 0, 0])
    times = np.linspace(0.0, 4.0, T + 1)
    centre = arm.fk_position(y_D[10])
    context = TaskContext(object_type='bottle', obstacles=[ObstacleSphere(name='bowl', radius=0.03)])
    context.obstacles[0].center.x, context.obstacles[0].center.y, context.obstacles[0].center.z = centre
    msg = AdaptedTrajectory(imitation=cv.arrays_to_trajectory_with_variance(arm.joint_names, times, y_D,
                                                                           np.full(y.shape, 0.01)),
                            adapted=cv.arrays_to_joint_trajectory(arm.joint_names, times, y), context=context)
    msg.header.stamp.sec = stamp
    feedback = y_D + 0.05 * np.sin(np.linspace(0, np.pi, T + 1))[:, None] * np.array([1, 0, 0, 0, 0, 0, 0])
    return msg, SubmitFeedback.Request(feedback=cv.arrays_to_joint_trajectory(arm.joint_names, times, feedback),
                                       context=context)


def test_coactive_starts_on_damaged_files_keeps_default_weights_and_applies_a_retried_feedback_once(
        client, tmp_path):
    arm = BaxterArm('left')
    old = CoactiveLearner(None, arm)
    msg, request = adaptation(arm, 1)
    y = cv.joint_trajectory_to_arrays(msg.adapted)[2]
    _, _, y_D, sigma = cv.trajectory_with_variance_to_arrays(msg.imitation)
    old.set_adapted(y, y_D, sigma, cv.obstacle_array(msg.context))
    old.feedback(cv.joint_trajectory_to_arrays(request.feedback)[2])
    old.feedback(cv.joint_trajectory_to_arrays(request.feedback)[2] + 0.01)
    storage.atomic_write_json(str(tmp_path / '_default.json'), old.to_dict())    # learned for object type ''
    (tmp_path / 'bottle.json').write_text('{"format": "coactive_learner/1", "weights": [1.0, ')     # truncated
    (tmp_path / 'cup.json').write_text('')                                                          # empty
    (tmp_path / 'bottle (copy).json').write_text((tmp_path / '_default.json').read_text())         # stray
    weights = client.collect(RewardWeights, '/reward_weights', WEIGHTS_QOS)
    params = {'weights_dir': str(tmp_path)}
    node = start(client, 'coactive_feedback', 'persist_coactive', params)
    assert node.output().count('set aside') == 3, node.output()
    wait_until(lambda: any(w.object_type == '' for w in weights), 20.0, 'default weights not republished')
    default = next(w for w in weights if w.object_type == '')
    assert default.iteration == 2 and np.allclose(np.r_[default.imitation, default.control, default.response],
                                                  old.weights)
    assert not any(w.object_type == '_default' for w in weights)

    adapted_pub = client.node.create_publisher(AdaptedTrajectory, '/adapted_trajectory', LATCHED)
    adapted_pub.publish(msg)
    wait_until(lambda: storage.versions(str(tmp_path / 'bottle.json')), 20.0, 'adapted trajectory not recorded')
    first = client.call(SubmitFeedback, '/persist_coactive/submit', request)
    assert first.success and first.iteration == 1, first.message
    kill(client, node)                                     # the caller retries, as after a reply lost in the crash
    node = start(client, 'coactive_feedback', 'persist_coactive', params)
    retry = call_until_answered(client, '/persist_coactive/submit', request)
    assert retry.success and retry.iteration == 1 and 'applied before' in retry.message, retry.message
    assert list(retry.weights_after.response) == list(first.weights_after.response)
    stored = CoactiveLearner(str(tmp_path / 'bottle.json'), arm)
    assert stored.iteration == 1 and len(stored.history) == 1
    msg.header.stamp.sec = 2                       # the same trajectory adapted again: a new feedback applies
    adapted_pub.publish(msg)
    wait_until(lambda: CoactiveLearner(str(tmp_path / 'bottle.json'), arm).last['id'] != stored.last['id'],
               20.0, 'new adaptation not recorded')
    again = call_until_answered(client, '/persist_coactive/submit', request)
    assert again.success and again.iteration == 2, again.message
    msg.context.object_type = 'b' * 250                # its file's name would be too long (was a crash loop)
    adapted_pub.publish(msg)
    wait_until(lambda: 'AdaptedTrajectory.context.object_type: 250 characters, at most 100' in node.output(), 20.0,
               'over-long object type not refused')
    assert node.alive()


def test_subgoal_learner_starts_on_a_truncated_newest_policy_with_the_one_before(client, tmp_path):
    path = str(tmp_path / 'microwave.json')
    fixed = SubgoalPolicy.fixed('microwave')
    fixed.save_version(path, extra={'fit': {'n_states': 16}})
    SubgoalPolicy('microwave', fixed.W + 0.01).save_version(path, extra={'fit': {'n_states': 625}})
    newest = storage.version_path(path, 2)
    open(newest, 'w').write(open(newest).read()[:100])
    policies = client.collect(SubgoalPolicyMsg, '/subgoal_policy', LATCHED)
    node = start(client, 'subgoal_learner', 'persist_subgoals', {'policy_file': path}, ready='subgoal policy of')
    assert 'set aside' in node.output() and f'{path} version 1' in node.output(), node.output()
    wait_until(lambda: policies, 20.0, 'no policy published')
    assert policies[-1].n_training_states == 16 and np.allclose(policies[-1].weights, fixed.W.ravel())
