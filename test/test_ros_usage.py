"""What a ROS user meets on the command line (issue 20), over DDS with the nodes as processes: a node started
without a parameter file has the shipped parameters; runtime parameter changes take effect or are rejected;
~/plan on the wrong scene says which scene to load; SIGINT during a plan or during learning ends the node
within 2 s with no traceback and no process left, keeping the learned states for resume; mpc_adapter serves
while it compiles its NLP; gui:=true without a display falls back to DIRECT; feedback_tool show tells whether
coactive_feedback runs."""
import glob
import json
import os
import signal
import subprocess
import time

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from manip_learning_msgs.msg import TaskContext
from manip_learning_msgs.srv import AdaptMovement, LearnSubgoals, PlanSequence, ResetScene
from manip_learning_ros.paths import share_path
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.node_tools import descendants
from ros_harness import Client, NodeProcess, stop_all, wait_until

pytestmark = pytest.mark.integration
EXIT_SECONDS = 2.0


@pytest.fixture(scope='module')
def graph():
    # as `ros2 run manip_learning_ros <node>` starts them: no parameter file, default names
    nodes = {'sim': NodeProcess('baxter_sim', 'baxter_sim'),
             'planner': NodeProcess('sequential_planner', 'sequential_planner')}
    client = Client('usage_test_client')
    client.nodes = nodes
    client.clock = client.collect(Clock, '/clock')
    client.contexts = client.collect(TaskContext, '/perception/task_context')
    client.diagnostics = client.collect(DiagnosticArray, '/diagnostics', 100)
    try:
        wait_until(lambda: client.contexts, 90.0, 'no task context from baxter_sim')
        yield client
    finally:
        client.close()
        stop_all(nodes)


def get_parameters(graph, node, names):
    reply = graph.call(GetParameters, f'/{node}/get_parameters', GetParameters.Request(names=names))
    return dict(zip(names, (parameter_value_to_python(v) for v in reply.values)))


def set_parameter(graph, node, name, value):
    reply = graph.call(SetParameters, f'/{node}/set_parameters',
                       SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    return reply.results[0]


def shipped(node):
    with open(share_path('config', f'{node}.yaml')) as fh:
        return yaml.safe_load(fh)['/**']['ros__parameters']


def clock_rate(graph, seconds=3.0):
    """Sim seconds per wall second of /clock over `seconds`."""
    del graph.clock[:]
    t0 = time.monotonic()
    wait_until(lambda: graph.clock, 10.0, 'no /clock')
    start = cv.time_to_sec(graph.clock[0].clock)
    time.sleep(seconds)
    return (cv.time_to_sec(graph.clock[-1].clock) - start) / (time.monotonic() - t0)


def object_names(graph):
    del graph.contexts[:]
    wait_until(lambda: graph.contexts, 10.0, 'no task context')
    return set(graph.contexts[-1].object_names)


def test_a_node_started_without_parameter_file_has_the_shipped_parameters(graph):
    for node in ('baxter_sim', 'sequential_planner'):
        expected = shipped(node)
        assert get_parameters(graph, node, sorted(expected)) == expected, node
    assert 'bowl' in object_names(graph)  # the shipped scene, table_bowl (the code's default was 'empty')


def test_plan_on_the_wrong_scene_says_which_scene_to_load(graph):
    reply = graph.call(PlanSequence, '/sequential_planner/plan', PlanSequence.Request(task='microwave'),
                       timeout=120.0)
    assert not reply.success
    assert 'load the microwave scene' in reply.message and 'reset_scene' in reply.message, reply.message


def test_runtime_parameters_take_effect_or_are_rejected(graph):
    # real_time_factor applies at once (slowing down is measurable on a loaded machine too)
    assert set_parameter(graph, 'baxter_sim', 'real_time_factor', 0.2).successful
    assert clock_rate(graph) < 0.35
    assert set_parameter(graph, 'baxter_sim', 'real_time_factor', 3.0).successful
    # what is read once at start is read-only: the change is refused with a reason, not ignored
    refused = set_parameter(graph, 'baxter_sim', 'physics_rate', 600.0)
    assert not refused.successful and refused.reason
    assert not set_parameter(graph, 'sequential_planner', 'task', 'pick_place').successful
    assert set_parameter(graph, 'sequential_planner', 'subgoal_samples', 12).successful
    # the scene parameter loads its scene, ~/reset_scene sets the parameter, a bad scene is refused
    assert set_parameter(graph, 'baxter_sim', 'scene', 'empty').successful
    assert 'bowl' not in object_names(graph)
    bad = set_parameter(graph, 'baxter_sim', 'scene', 'no_such_scene')
    assert not bad.successful and 'no_such_scene' in bad.reason
    assert get_parameters(graph, 'baxter_sim', ['scene']) == {'scene': 'empty'}
    reply = graph.call(ResetScene, '/baxter_sim/reset_scene', ResetScene.Request(scene='microwave'))
    assert reply.success, reply.message
    assert get_parameters(graph, 'baxter_sim', ['scene']) == {'scene': 'microwave'}
    assert 'microwave' in object_names(graph)


def running(pid):
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def episode_workers(pid):
    """Running child processes of pid other than multiprocessing's resource tracker (which lives as long
    as the node), with their command lines."""
    found = {}
    for child in descendants(pid):
        try:
            with open(f'/proc/{child}/cmdline', 'rb') as fh:
                command = fh.read().replace(b'\\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if running(child) and 'resource_tracker' not in command:
            found[child] = command
    return found


def interrupt(node):
    """SIGINT a node process; (seconds until it exited, its exit code, its output)."""
    t0 = time.monotonic()
    node.proc.send_signal(signal.SIGINT)
    try:
        code = node.proc.wait(30.0)
    except subprocess.TimeoutExpired:
        code = None
    seconds = time.monotonic() - t0
    node.stop()
    return seconds, code, node.output()


def test_sigint_during_a_plan_ends_the_planner_at_once(graph):
    """Runs after the scene switched to the microwave (test order)."""
    future = graph.node.create_client(PlanSequence, '/sequential_planner/plan').call_async(
        PlanSequence.Request(task='microwave', execute=True))
    time.sleep(3.0)  # planning, or executing the reach (a whole plan took 6.7 s)
    assert not future.done(), future.result().message if future.done() else None
    seconds, code, output = interrupt(graph.nodes.pop('planner'))
    print(f'planner exited {seconds:.2f} s after SIGINT')
    assert code == 0 and seconds < EXIT_SECONDS and 'Traceback' not in output, (seconds, code, output[-3000:])


def test_sigint_during_learning_stops_the_workers_and_keeps_the_finished_states(tmp_path):
    params = {'policy_file': str(tmp_path / 'microwave.json'), 'iterations': 1, 'samples': 2, 'workers': 2}
    results = tmp_path / 'microwave.stride4.states.json'
    learner = NodeProcess('subgoal_learner', 'subgoal_learner', params)
    client = Client('usage_learning_client')
    progress = []
    client.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: progress.extend(
        s.message for s in m.status if s.name == 'subgoal_learner' and s.message.startswith('[')), 100)
    try:
        reply = client.call(LearnSubgoals, '/subgoal_learner/learn',
                            LearnSubgoals.Request(task='microwave', grid_stride=4, resume=False), timeout=90.0)
        assert reply.success, reply.message
        wait_until(lambda: results.is_file(), 600.0, 'no state finished')
        finished = len(json.loads(results.read_text())['states'])
        workers = descendants(learner.proc.pid)
        assert len([p for p in workers if running(p)]) >= 2  # the two episode processes (and the tracker)
        seconds, code, output = interrupt(learner)
        print(f'learner exited {seconds:.2f} s after SIGINT, {finished} states finished')
        assert code == 0 and seconds < EXIT_SECONDS and 'Traceback' not in output, (seconds, code, output[-3000:])
        time.sleep(0.5)
        assert not [p for p in workers if running(p)], 'worker processes left running'
        kept = json.loads(results.read_text())['states']
        assert len(kept) >= finished  # a state that finished while it stopped is kept too
        del progress[:]

        # resume: the restarted learner continues after the kept states
        learner = NodeProcess('subgoal_learner', 'subgoal_learner', params)
        reply = client.call(LearnSubgoals, '/subgoal_learner/learn',
                            LearnSubgoals.Request(task='microwave', grid_stride=4, resume=True), timeout=90.0)
        assert reply.success, reply.message
        wait_until(lambda: progress, 600.0, 'no progress after resuming')
        assert int(progress[0][1:].split('/')[0]) == len(kept) + 1, progress[0]
        # ~/cancel stops the run without stopping the node
        assert len(episode_workers(learner.proc.pid)) >= 2
        reply = client.call(Trigger, '/subgoal_learner/cancel', Trigger.Request(), timeout=30.0)
        assert reply.success, reply.message
        time.sleep(0.5)
        assert learner.alive() and not episode_workers(learner.proc.pid), episode_workers(learner.proc.pid)
        again = client.call(Trigger, '/subgoal_learner/cancel', Trigger.Request(), timeout=30.0)
        assert not again.success and 'no learning run' in again.message
        seconds, code, output = interrupt(learner)
        assert code == 0 and seconds < EXIT_SECONDS and 'Traceback' not in output, (seconds, code, output[-3000:])
    finally:
        client.close()
        learner.stop()


def test_gui_without_a_display_falls_back_to_direct():
    env = {k: v for k, v in os.environ.items() if k != 'DISPLAY'}
    sim = NodeProcess('baxter_sim', 'headless_sim', {'gui': True, 'scene': 'empty'}, env=env)
    try:
        wait_until(lambda: 'simulating scene' in sim.output() or not sim.alive(), 90.0, 'baxter_sim did not start')
        assert sim.alive(), sim.output()[-3000:]
        assert 'no X display' in sim.output() and 'DIRECT' in sim.output()
    finally:
        stop_all({'headless_sim': sim})


def test_mpc_adapter_serves_while_it_compiles_its_nlp(tmp_path):
    mpc = NodeProcess('mpc_adapter', 'mpc_adapter', {'compiled': True, 'cache_dir': str(tmp_path)})
    client = Client('usage_mpc_client')
    messages = []
    client.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: messages.extend(
        s.message for s in m.status if s.name == 'mpc_adapter'), 100)
    try:
        with open(share_path('data', 'transfer_demos', 'held_out.json')) as fh:
            demo = json.load(fh)[0]
        # no obstacle: what is tested is that it answers before its compiled NLP exists
        request = AdaptMovement.Request(imitation=cv.arrays_to_trajectory_with_variance(
            demo['joint_names'], demo['stamps'], demo['positions']))
        reply = client.call(AdaptMovement, '/mpc_adapter/adapt', request, timeout=240.0)
        assert reply.success, reply.message
        assert not glob.glob(str(tmp_path / 'mpc_nlp_*.so')), 'answered only after the compilation'
        wait_until(lambda: any(m.startswith('compiling the NLP to C') for m in messages), 30.0,
                   'no compile progress on /diagnostics')
        compilers = descendants(mpc.proc.pid)
        # SIGINT during an adaptation (ipopt catches it in a solve) and during the compilation
        pending = client.node.create_client(AdaptMovement, '/mpc_adapter/adapt').call_async(request)
        time.sleep(1.0)
        seconds, code, output = interrupt(mpc)
        assert code == 0 and seconds < EXIT_SECONDS and 'Traceback' not in output, (seconds, code, output[-3000:])
        time.sleep(0.5)
        assert not [p for p in compilers if running(p)], 'compiler left running'
    finally:
        client.close()
        mpc.stop()


def feedback_tool_show():
    return subprocess.run(['feedback_tool', '--timeout', '2', 'show'], capture_output=True, text=True,
                          timeout=120).stdout


def test_feedback_tool_show_says_whether_coactive_feedback_runs(tmp_path):
    assert 'coactive_feedback is not running' in feedback_tool_show()
    coactive = NodeProcess('coactive_feedback', 'coactive_feedback', {'weights_dir': str(tmp_path)})
    try:
        wait_until(lambda: 'ready' in coactive.output(), 90.0, 'coactive_feedback did not start')
        out = feedback_tool_show()
        assert 'no feedback given yet' in out and 'is not running' not in out, out
    finally:
        stop_all({'coactive_feedback': coactive})
