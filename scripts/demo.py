"""`make demo`: the whole graph as separate node processes, driven over its topics and services only.

Stages (one line each with what was measured; report/demo/ gets summary.md, PNG plots and run.mcap):
 1. hand_tracker_ingest replays the shipped Chop tracker session;
 2. segmenter_dmp_learner learns the skill and stores it in the skill library;
 3. a new task (object shifted): the skill generates the hand path and the sim Baxter executes it;
 4. promp_imitator imitates "transfer" for a new start/target, a bowl is in the way; mpc_adapter adapts;
    the sim executes the adapted trajectory;
 5. a scripted operator prefers "around" (feedback_tool nudge around, Algorithm 2): feedback on the last
    executed adaptation, then a new situation, until (at most 3 rounds) the robot goes around there;
 6. the sequential planner opens the microwave (when that node is part of the graph).
With --crash NODE, NODE is killed (SIGKILL) after stage 5 and restarted; it must come back with what it
learned (test/test_pipeline.py runs the demo this way).  summary.json holds the measured figures.
Exits non-zero if any stage failed.  SIGTERM stops the run like Ctrl-C: the graph's node processes are
stopped (GraphProcesses) before the demo exits, so none is left running on the ROS domain.
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Point
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_msgs.msg import ContactEvents, RewardWeights, SkillModel, TaskContext
from manip_learning_msgs.srv import (AdaptMovement, GenerateMovement, ImitateMovement, PlanSequence, ReplaySession,
                                     ResetScene, SetObjectPose)
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros import storage
from manip_learning_ros.robot.arm_motion import execution_timing, lead_in_time
from manip_learning_ros.ros.graph import load_graph
from manip_learning_ros.ros.graph_runner import GraphProcesses
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.mcap_recorder import McapRecorder
from manip_learning_ros.ros.node_tools import SKILLS_QOS, WEIGHTS_QOS, wait_for
from manip_learning_ros.ros.trajectory_client import ThreadSafeActionClient
from manip_learning_ros.paths import share_path
from manip_learning_ros.adaptation.promp import ProMP
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos, obstacle_situation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REPORT = os.path.join(ROOT, 'report', 'demo')
RECORDED = {'/robot/joint_states': 'sensor_msgs/msg/JointState', '/demonstrations': 'manip_learning_msgs/msg/Demonstration',
            '/skills': 'manip_learning_msgs/msg/SkillModel', '/imitation': 'manip_learning_msgs/msg/TrajectoryWithVariance',
            '/adapted_trajectory': 'manip_learning_msgs/msg/AdaptedTrajectory',
            '/reward_weights': 'manip_learning_msgs/msg/RewardWeights',
            '/perception/task_context': 'manip_learning_msgs/msg/TaskContext',
            '/robot/contacts': 'manip_learning_msgs/msg/ContactEvents', '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
            '/visualization/hand_paths': 'visualization_msgs/msg/MarkerArray',
            '/visualization/imitation': 'visualization_msgs/msg/MarkerArray',
            '/visualization/adapted': 'visualization_msgs/msg/MarkerArray'}


PARKED_BOWL_XY = np.array([1.0, -0.35])   # table corner outside the left arm's transfer workspace
FEEDBACK_ROUNDS = 3


class StageFailed(Exception):
    pass


class Demo:
    def __init__(self, node):
        self.node = node
        self.arm = BaxterArm('left')
        self.lines, self.failed, self.measured = [], False, {}
        self.skills, self.contacts, self.contexts = [], [], []
        node.create_subscription(SkillModel, '/skills', self.skills.append, SKILLS_QOS)
        node.create_subscription(ContactEvents, '/robot/contacts', self.contacts.append, 100)
        node.create_subscription(TaskContext, '/perception/task_context', self.contexts.append, 10)
        self.weights = []
        node.create_subscription(RewardWeights, '/reward_weights', self.weights.append, WEIGHTS_QOS)
        self.joints = None
        node.create_subscription(JointState, '/robot/joint_states', self.on_joints, 10)
        self.action = ThreadSafeActionClient(node, ExecuteJointTrajectory, '/robot/limb/left/follow_joint_trajectory')
        # the operator's own model of the transfer skill, only to pick situations with the bowl in the way
        self.promp = ProMP().fit([(d['stamps'], d['positions'])
                                  for d in load_demos(share_path('data', 'transfer_demos', 'train.json'))])

    def on_joints(self, msg):
        try:
            self.joints = cv.joint_state_positions(msg, self.arm.joint_names)
        except ValueError:
            pass

    # ------------------------------------------------------------------ plumbing
    def call(self, srv, name, request, timeout=120.0):
        client = self.node.create_client(srv, name)
        if not client.wait_for_service(timeout_sec=180.0):  # mpc_adapter compiles its NLP on a first run
            raise StageFailed(f'service {name} not available')
        future = client.call_async(request)
        if not wait_for(future.done, timeout):
            raise StageFailed(f'{name} did not answer within {timeout:.0f} s')
        return future.result()

    def stage(self, number, title, func):
        started = time.monotonic()
        try:
            outcome = func()
            line = f'stage {number} {title}: OK  {outcome}  ({time.monotonic() - started:.1f} s)'
        except StageFailed as exc:
            self.failed = True
            line = f'stage {number} {title}: FAILED  {exc}  ({time.monotonic() - started:.1f} s)'
        print(line, flush=True)
        self.lines.append(line)

    def execute(self, times, positions, velocities=None):
        """Run a joint trajectory on the arm; (rms gripper error, [contact object names])."""
        if not self.action.wait_for_server(timeout_sec=10.0):
            raise StageFailed('no trajectory action on the arm')
        if not wait_for(lambda: self.joints is not None, 10.0):
            raise StageFailed('no joint states from the arm')
        lead = lead_in_time(self.arm, self.joints, positions[0])
        del self.contacts[:]
        goal = ExecuteJointTrajectory.Goal(trajectory=cv.arrays_to_joint_trajectory(
            self.arm.joint_names, np.asarray(times) - times[0] + lead, positions, velocities))
        sent = self.action.send_goal_async(goal)
        if not wait_for(sent.done, 10.0) or not sent.result().accepted:
            raise StageFailed('trajectory goal not accepted')
        result_future = sent.result().get_result_async()
        if not wait_for(result_future.done, 60.0 + 4.0 * float(times[-1] + lead)):
            raise StageFailed('execution did not finish')
        result = result_future.result().result
        if result.error_code != ExecuteJointTrajectory.Result.SUCCESSFUL:
            raise StageFailed(f'execution failed: {result.error_string}')
        time.sleep(0.3)
        return result.rms_error, sorted({f'{e.robot_link}-{e.object_name}' for c in self.contacts for e in c.events})

    def context(self):
        del self.contexts[:]
        if not wait_for(lambda: self.contexts, 10.0):
            raise StageFailed('no task context from perception')
        return self.contexts[-1]

    def door_angle(self):
        context = self.context()
        names = list(context.object_joint_names)
        if 'microwave/door_hinge' not in names:
            raise StageFailed(f'the door angle is not perceived (joints {names})')
        return float(context.object_joint_positions[names.index('microwave/door_hinge')])

    @staticmethod
    def perceived_bowl(context):
        """The sphere [x, y, z, r] around the bowl's perceived spheres (baxter_sim reports obstacle_cover_spheres
        per object, its 4-sphere cover by default)."""
        bowl = np.array([np.r_[cv.point_to_array(o.center), o.radius] for o in context.obstacles if o.name == 'bowl'])
        if not len(bowl):
            raise StageFailed('the bowl is not perceived')
        centre = np.mean(bowl[:, :3], axis=0)
        return np.r_[centre, np.max(np.linalg.norm(bowl[:, :3] - centre, axis=1) + bowl[:, 3])]

    # ------------------------------------------------------------------ stages 1-3 (chapter 2)
    def replay(self):
        wait_for(lambda: self.node.count_subscribers('/demonstrations') >= 1, 30.0)
        reply = self.call(ReplaySession, '/hand_tracker_ingest/replay_session', ReplaySession.Request(
            path=share_path('data', 'demonstrations', 'chop_train.csv'), task='chop'))
        if not reply.success:
            raise StageFailed(reply.message)
        return reply.message

    def learn(self):
        if not wait_for(lambda: any(s.name == 'chop' for s in self.skills), 60.0):
            raise StageFailed('no chop skill published on /skills')
        skill = next(s for s in self.skills if s.name == 'chop')
        truth = json.load(open(share_path('data', 'demonstrations', 'chop_train.truth.json')))
        strokes = sum(seg.label.startswith('manipulation') for seg in skill.segments) // 2
        self.measured['learn'] = {'strokes': strokes, 'demonstrated_strokes': truth['stroke_count'],
                                  'grasp_time_s': skill.key_times[0], 'true_grasp_time_s': truth['grasp_time']}
        if strokes != truth['stroke_count']:
            raise StageFailed(f'{strokes} strokes found, the demonstration has {truth["stroke_count"]}')
        return (f'chop v{skill.version}: {len(skill.segments)} DMPs, {strokes} strokes (demonstrated '
                f'{truth["stroke_count"]}), grasp at {skill.key_times[0]:.2f} s (truth {truth["grasp_time"]:.2f} s), '
                f'J_whole {skill.error_total:.5f} m^2')

    def generate(self):
        self.call(ResetScene, '/baxter_sim/reset_scene', ResetScene.Request(scene='empty'))
        truth = json.load(open(share_path('data', 'demonstrations', 'chop_train.truth.json')))
        shift = np.array([0.0, 0.10, 0.0])
        grasp, release = np.array(truth['grasp_position']) + shift, np.array(truth['release_position']) + shift
        reply = self.call(GenerateMovement, '/segmenter_dmp_learner/generate', GenerateMovement.Request(
            skill_name='chop', start=Point(x=0.55, y=0.40, z=0.25), grasp=cv.array_to_point(grasp),
            release=cv.array_to_point(release), duration=1.5 * truth['duration'], execute=True), timeout=240.0)
        if not reply.success:
            raise StageFailed(reply.message)
        path = cv.points_to_array(reply.positions)
        d_grasp = np.min(np.linalg.norm(path - grasp, axis=1))
        d_release = np.min(np.linalg.norm(path - release, axis=1))
        self.measured['generate'] = {'rms_error_m': reply.execution_rms_error, 'grasp_error_m': d_grasp,
                                     'release_error_m': d_release}
        plot_path('stage3_chop.png', 'Chop, object shifted 10 cm in y', {'generated hand path': path},
                  points={'grasp': grasp, 'release': release})
        if reply.execution_rms_error > 0.02 or d_grasp > 0.01 or d_release > 0.01:
            raise StageFailed(f'RMS {reply.execution_rms_error * 1000:.1f} mm, grasp {d_grasp * 1000:.1f} mm, '
                              f'release {d_release * 1000:.1f} mm')
        return (f'object shifted 10 cm: path within {d_grasp * 1000:.1f} / {d_release * 1000:.1f} mm of grasp / '
                f'release, executed with gripper RMS error {reply.execution_rms_error * 1000:.1f} mm')

    # ------------------------------------------------------------------ stages 4-5 (chapter 3)
    def situation(self, seed):
        """A new start/target for the transfer skill with the bowl in the way of its imitation."""
        bowl_now = self.perceived_bowl(self.context())
        try:
            # the sphere around the cover keeps the arm clear of it at both ends; at 0.2-0.35 of its radius
            # below the path the cover's spheres (flatter than it) are in the imitation's way
            start, goal, _, _, centre = obstacle_situation(np.random.default_rng(seed), self.promp, self.arm,
                                                           bowl_now[3], depth=(0.2, 0.35), min_end_clearance=0.02)
        except ValueError as exc:
            raise StageFailed(str(exc)) from exc
        reply = self.call(ImitateMovement, '/promp_imitator/imitate', ImitateMovement.Request(
            skill_name='transfer', start_joints=start.tolist(), goal_joints=goal.tolist()))
        if not reply.success:
            raise StageFailed(reply.message)
        _, times, y_D, _ = cv.trajectory_with_variance_to_arrays(reply.imitation, self.arm.joint_names)
        # the arm goes to the new start with the bowl out of the way (the move there is not obstacle-aware),
        # then the bowl is put where this situation wants it
        self.place_bowl(PARKED_BOWL_XY, keep_height=True)
        self.execute(np.array([0.0, 0.5]), np.array([start, start]))
        return reply.imitation, times, y_D, self.place_bowl(centre)

    def place_bowl(self, centre, keep_height=False):
        """Put the bowl so that its perceived sphere is centred at `centre` (it stands on a stand: on the
        table top its sphere would lie below the demonstrated transfer paths); with keep_height only
        centre's x, y are used."""
        context = self.context()
        position, orientation = cv.pose_to_arrays(context.object_poses[list(context.object_names).index('bowl')])
        offset = self.perceived_bowl(context)[:3] - position
        target = np.r_[centre[:2], position[2]] if keep_height else np.asarray(centre) - offset
        moved = self.call(SetObjectPose, '/baxter_sim/set_object_pose', SetObjectPose.Request(
            name='bowl', pose=cv.arrays_to_pose(target, orientation)))
        if not moved.success:
            raise StageFailed(moved.message)
        time.sleep(0.3)
        return self.perceived_bowl(self.context())

    def adapt_and_execute(self, imitation, times, y_D, bowl, label):
        p_D = self.arm.fk_positions(y_D)
        imitation_clearance = float(np.min(np.linalg.norm(p_D - bowl[:3], axis=1)) - bowl[3])
        reply = self.call(AdaptMovement, '/mpc_adapter/adapt', AdaptMovement.Request(
            imitation=imitation, context=TaskContext(object_type='bottle')), timeout=300.0)
        if not reply.success:
            raise StageFailed(reply.message)
        _, _, y, _ = cv.joint_trajectory_to_arrays(reply.adapted, self.arm.joint_names)
        exec_times, velocities = execution_timing(self.arm, y, nominal=float(times[-1]))
        rms, touched = self.execute(exec_times, y, velocities)
        side = passing_side(self.arm.fk_positions(y), p_D, bowl)
        self.measured[label] = {'side': side, 'contacts': touched, 'rms_error_m': rms,
                                'imitation_clearance_m': imitation_clearance,
                                'adapted_clearance_m': min(reply.min_clearance),
                                'mpc_step_s': reply.mean_step_time}
        plot_path(f'{label}.png', f'{label}: imitation vs adapted around the bowl',
                  {'imitation': p_D, 'adapted': self.arm.fk_positions(y)}, sphere=bowl)
        if any(t.endswith('-bowl') for t in touched):
            raise StageFailed(f'the arm touched the bowl ({", ".join(touched)}; side {side})')
        return side, (f'imitation clearance {imitation_clearance * 100:+.1f} cm, adapted clearance '
                      f'{min(reply.min_clearance) * 100:+.1f} cm, passes {side}, {reply.mean_step_time * 1000:.1f} ms/'
                      f'MPC step, executed in {exec_times[-1]:.1f} s with RMS {rms * 1000:.1f} mm, contacts '
                      f'{touched or "none"}')

    def imitate_adapt(self):
        self.call(ResetScene, '/baxter_sim/reset_scene', ResetScene.Request(scene='table_bowl'))
        imitation, times, y_D, bowl = self.situation(1)
        _, text = self.adapt_and_execute(imitation, times, y_D, bowl, 'stage4_adapted')
        return text

    def feedback(self):
        """Algorithm 2 with a scripted operator: "around" feedback (feedback_tool nudge around) on the last
        executed adaptation, then a new situation; repeated (at most FEEDBACK_ROUNDS) while the robot does
        not go around in the new one."""
        errors = []
        for rounds in range(1, FEEDBACK_ROUNDS + 1):
            tool = subprocess.run(['feedback_tool', 'nudge', 'around'], capture_output=True, text=True, timeout=180)
            if tool.returncode != 0:
                raise StageFailed(f'feedback_tool failed: {tool.stderr.strip() or tool.stdout.strip()}')
            errors += [line.split('e(i)')[-1].strip(' :=') for line in tool.stdout.splitlines() if 'e(i)' in line]
            imitation, times, y_D, bowl = self.situation(1 + rounds)
            side, text = self.adapt_and_execute(imitation, times, y_D, bowl, 'stage5_after_feedback')
            self.measured['stage5_after_feedback']['feedback_rounds'] = rounds
            if side == 'around':
                return f'{rounds} feedback(s), e(i) {", ".join(errors)}; new situation: {text}'
        raise StageFailed(f'after {FEEDBACK_ROUNDS} "around" feedbacks the new situation still passes {side}: {text}')

    def crash(self, graph, name):
        """Kill `name` as a crash would and start it again: it must come back with what it learned (for
        coactive_feedback: the bottle's weights and iteration count from before the crash)."""
        before = [w for w in self.weights if w.object_type == 'bottle']
        graph.crash_and_restart(name)
        del self.weights[:]
        if not wait_for(lambda: (name, '/') in self.node.get_node_names_and_namespaces(), 30.0):
            raise StageFailed(f'{name} did not come back after the crash')
        if name != 'coactive_feedback':
            return f'{name} killed (SIGKILL) and back up'
        if not before:
            raise StageFailed('no bottle weights were published before the crash')
        if not wait_for(lambda: any(w.object_type == 'bottle' for w in self.weights), 30.0):
            raise StageFailed('coactive_feedback did not republish the bottle weights after the restart')
        after = next(w for w in self.weights if w.object_type == 'bottle')
        kept = after.iteration == before[-1].iteration and np.allclose(after.response, before[-1].response) \
            and np.allclose(after.imitation, before[-1].imitation)
        self.measured['crash'] = {'node': name, 'iteration_before': before[-1].iteration,
                                  'iteration_after': after.iteration, 'weights_kept': bool(kept)}
        if not kept:
            raise StageFailed(f'weights changed over the restart: iteration {before[-1].iteration} -> {after.iteration}')
        return (f'{name} killed (SIGKILL) and restarted: bottle weights of iteration {after.iteration} '
                f'republished unchanged')

    def sequence(self):
        """The microwave at a new pose (inside the training range, off the training grid) opened by the
        sequential planner with the subgoal policy from subgoal_learner."""
        self.call(ResetScene, '/baxter_sim/reset_scene', ResetScene.Request(scene='microwave'))
        position, yaw = np.array([0.82, 0.17, -0.02]), 0.12
        moved = self.call(SetObjectPose, '/baxter_sim/set_object_pose', SetObjectPose.Request(
            name='microwave', pose=cv.arrays_to_pose(position, [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])))
        if not moved.success:
            raise StageFailed(moved.message)
        time.sleep(0.5)
        reply = self.call(PlanSequence, '/sequential_planner/plan', PlanSequence.Request(
            task='microwave', execute=True), timeout=600.0)
        door = self.door_angle()
        self.measured['sequence'] = {'success': reply.success, 'door_angle_rad': door, 'subgoals': list(reply.subgoals)}
        if not reply.success:
            raise StageFailed(reply.message)
        return f'perceived door angle {door:.2f} rad; microwave at {position.tolist()}, yaw {yaw}: subgoals {np.round(reply.subgoals, 3).tolist()}, {reply.message}'


def passing_side(positions, imitation_positions, obstacle):
    """'above' if, where the imitation passes closest to the obstacle, the adapted gripper is at least 45 deg
    above the obstacle centre as seen from it, else 'around'."""
    t = int(np.argmin(np.linalg.norm(imitation_positions - obstacle[:3], axis=1)))
    offset = positions[t] - obstacle[:3]
    elevation = np.degrees(np.arctan2(offset[2], np.linalg.norm(offset[:2])))
    return 'above' if elevation >= 45.0 else 'around'


def plot_path(name, title, paths, points=None, sphere=None):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection='3d')
    for label, path in paths.items():
        ax.plot(path[:, 0], path[:, 1], path[:, 2], label=label)
    for label, p in (points or {}).items():
        ax.scatter(*p, label=label, s=30)
    if sphere is not None:
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        c, r = sphere[:3], sphere[3]
        ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v),
                          color='grey', linewidth=0.4)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_zlabel('z (m)')
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(REPORT, name), dpi=100)
    plt.close(fig)


def main(argv=None):
    global REPORT
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--report', default=REPORT, help='report folder (emptied first)')
    parser.add_argument('--crash', choices=[s.name for s in load_graph()],
                        help='after stage 5, kill this node (SIGKILL) and restart it; it must keep what it learned')
    args = parser.parse_args(argv)
    REPORT = os.path.abspath(args.report)
    shutil.rmtree(REPORT, ignore_errors=True)
    os.makedirs(REPORT)
    os.environ['MANIP_LEARNING_HOME'] = os.path.join(REPORT, 'learned')  # the nodes' skill library, weights, ...
    cache = os.path.join(ROOT, 'build', 'casadi_cache')
    extra = {'baxter_sim': ['-p', 'real_time_factor:=3.0'], 'mpc_adapter': ['-p', f'cache_dir:={cache}']}
    started = time.monotonic()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))   # unwinds through GraphProcesses
    rclpy.init()
    node = rclpy.create_node('demo_operator')
    executor = SingleThreadedExecutor()  # see node_tools.spin: the multi-threaded one drops messages
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    recorder = McapRecorder(node, os.path.join(REPORT, 'run.mcap'), RECORDED)
    log = open(os.path.join(REPORT, 'nodes.log'), 'w')
    demo = Demo(node)
    try:
        with GraphProcesses(load_graph(), stream=log, extra_args=extra) as graph:
            names = [s.name for s in load_graph()]
            if not wait_for(lambda: set(names) <= {n for n, _ in node.get_node_names_and_namespaces()}, 60.0):
                print(f'demo: the graph did not come up (exited: {graph.failed()}); see {log.name}')
                return 1
            print(f'graph up: {", ".join(names)}', flush=True)
            demo.stage(1, 'ingest', demo.replay)
            demo.stage(2, 'learn', demo.learn)
            demo.stage(3, 'generate+execute', demo.generate)
            demo.stage(4, 'imitate+adapt+execute', demo.imitate_adapt)
            demo.stage(5, 'feedback+adapt', demo.feedback)
            if args.crash:
                demo.stage('5b', f'crash+restart {args.crash}', lambda: demo.crash(graph, args.crash))
            demo.stage(6, 'sequential task', demo.sequence)
            if graph.failed():
                demo.failed = True
                demo.lines.append(f'node process(es) exited during the run: {graph.failed()}')
    finally:
        recorder.close()
        log.close()
        executor.shutdown()
        node.destroy_node()
        if rclpy.ok():             # rclpy's own SIGTERM handler may have shut the context down already
            rclpy.shutdown()
    total = time.monotonic() - started
    summary = '\n'.join(['# manip_learning_ros demo', ''] + [f'- {line}' for line in demo.lines] + [
        '', f'total {total:.0f} s; recorded {sum(recorder.counts.values())} messages on {len(RECORDED)} topics '
        f'to run.mcap; node output in nodes.log'])
    open(os.path.join(REPORT, 'summary.md'), 'w').write(summary + '\n')
    storage.atomic_write_json(os.path.join(REPORT, 'summary.json'), {
        'failed': demo.failed, 'lines': demo.lines, 'measured': demo.measured, 'total_s': total})
    print(f'demo {"FAILED" if demo.failed else "passed"} in {total:.0f} s; report in {REPORT}')
    return 1 if demo.failed else 0


if __name__ == '__main__':
    sys.exit(main())
