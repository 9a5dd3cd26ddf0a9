"""segmenter_dmp_learner: demonstrations in, learned hand skills out; generates and executes movements.

Thesis sections 2.3.2-2.3.4. Each /demonstrations message is segmented into reach / manipulation
sub-movements / withdraw and modelled with n+3 DMPs (manip_learning_ros.demonstration.hand_skill); the skill
is stored as a new version in the skill library, which records the demonstration's ids in the same file
(one that comes again is not learned twice), and published on /skills; at start the newest version of every
stored skill is published again. With `split_repetitions` a demonstration of the task repeated back to back
gives one skill version per repetition. The segmentation parameters (segmentation.segment_demonstration,
split_repetitions) are declared parameters. The ~/generate service produces the hand path and gripper
opening for new start, grasp and release locations, converts it to a left-arm joint trajectory by IK
(gripper pointing down) and, when asked, executes it on the arm's trajectory action with the gripper
following the learned finger gap, mapped from the demonstration's own closed/open gap range (or
`hand_gap_range`) onto the gripper and `object_width` (saturation is reported): the opening's changes go
with the goal as its gripper schedule, which the robot runs in the trajectory's own time.
"""
import os
import time

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from manip_learning_msgs.action import ExecuteJointTrajectory
from manip_learning_msgs.msg import Demonstration, SkillModel
from manip_learning_msgs.srv import GenerateMovement
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.arm_motion import GRIPPER_MAX_OPENING, PathNotExecutable, cartesian_to_joint_path, \
    check_joint_velocities, gap_to_gripper_percent, gripper_changes, lead_in_time
from manip_learning_ros.demonstration import segmentation as sg
from manip_learning_ros.demonstration.hand_skill import SkillLibrary, generate, learn_skill, learn_skills
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, LATCHED, SKILLS_QOS, Status, declare, \
    demonstration_ids, in_thread, serve, spin, subscribe
from manip_learning_ros.paths import data_home
from manip_learning_ros.ros.trajectory_client import SERVER_TIMEOUT, TrajectoryClient, feedback_clock
from manip_learning_ros.storage import read_checked


class SegmenterDmpLearnerNode(Node):
    def __init__(self):
        super().__init__('segmenter_dmp_learner')
        self.status = Status(self)
        self.library = SkillLibrary(declare(self, 'skill_library', '', 'directory of the skill library, one file '
                                            'per skill version (empty: $MANIP_LEARNING_HOME/skills)') or
                                    data_home('skills'), warn=lambda message: self.status.report('warn', message))
        self.lam = declare(self, 'motion_weight', 0.5, 'lambda of the motion reference s(t), eq. 2.6', 0.0, 1.0)
        self.n_basis = declare(self, 'n_basis', 30, 'basis functions per DMP, eq. 2.4', 2, 200)
        self.segmentation = {name: declare(self, name, default, text, low, high) for name, default, text, low, high in (
            ('smoothing', sg.DEFAULT_SMOOTHING, 'moving average of the derivatives in s(t) (frames)', 1, 61),
            ('prominence', sg.DEFAULT_PROMINENCE, 'extremum prominence, fraction of the largest s(t)', 0.0, 1.0),
            ('depth', sg.DEFAULT_DEPTH, 'a minimum of s(t) counts when its prominence is at least this fraction '
             'of the lower bounding peak, a maximum when at least this fraction of its height', 0.0, 1.0),
            ('noise_prominence', sg.DEFAULT_NOISE_PROMINENCE, 'an extremum of s(t) counts when its prominence in '
             'sqrt(s) is at least this many times the palm velocity\'s noise (estimated from the demonstration)',
             0.0, 50.0),
            ('min_extent', sg.DEFAULT_MIN_EXTENT, 'Algorithm 1 splits a segment only into parts that each span '
             'at least this fraction of its spatial extent (bounding-box diagonal)', 0.0, 1.0),
            ('gap_smoothing', sg.DEFAULT_GAP_SMOOTHING, 'smallest moving average of the finger-gap derivatives '
             '(frames); widened with the noise level estimated from the demonstration', 1, 61),
            ('gap_prominence', sg.DEFAULT_GAP_PROMINENCE, 'a finger-gap closing / opening changes the gap by at '
             'least this fraction of the demonstration\'s own range (5th-95th percentile)', 0.0, 1.0),
            ('event_fraction', sg.DEFAULT_EVENT_FRACTION, 'a finger-gap closing takes effect when slowed to, an '
             'opening when it reaches, this fraction of its peak gap speed: the grasp / release of a one-dwell '
             'hold (press, squeeze), and where any gap event is tested against the palm dwell', 0.01, 0.99),
            ('departure_fraction', sg.DEFAULT_DEPARTURE_FRACTION, 'carried object: the grasp is where the palm '
             'leaves the grasp dwell, its speed (of the smoothed velocity vector) staying above this fraction of '
             'its 95th-percentile speed plus rest_factor x its noise', 0.0, 1.0),
            ('arrival_fraction', sg.DEFAULT_ARRIVAL_FRACTION, 'carried object: the release is where the palm '
             'arrives at the release dwell, its speed falling below this fraction of its 95th-percentile speed '
             'plus rest_factor x its noise', 0.0, 1.0),
            ('rest_factor', sg.DEFAULT_REST_FACTOR, 'carried object: multiples of the palm speed\'s noise (the '
             'tracker noise seen through the smoothing) added to the departure and arrival levels', 0.0, 50.0),
            ('rest_speed', sg.DEFAULT_REST_SPEED, 'carried object: the departure and arrival levels are at least '
             'this palm speed (m/s); a hand holding an object on its support drifts and adjusts its grip at up to '
             'about 1 cm/s', 0.0, 1.0),
            ('dwell_window', sg.DEFAULT_DWELL_WINDOW, 'palm-motion smoothing over the dwell time scale (frames)',
             1, 121),
            ('dwell_speed', sg.DEFAULT_DWELL_SPEED, 'the palm dwells below this fraction of its 95th-percentile '
             'speed', 0.01, 1.0),
            ('event_window', sg.DEFAULT_EVENT_WINDOW, 'a finger-gap event belongs to a dwell this close (s)',
             0.0, 5.0),
            ('min_segment_time', sg.DEFAULT_MIN_SEGMENT_TIME, 'shortest manipulation segment (s)', 0.0, 5.0),
            ('n_candidates', 3, 'GRASP / RELEASE candidates of eq. 2.8 per side', 1, 20))}
        self.split = declare(self, 'split_repetitions', True, 'learn one skill per back-to-back repetition of '
                             'the task (grasp-hold-release cycles) in a demonstration')
        self.object_width = declare(self, 'object_width', 0.0, 'width of the grasped object (m): the gripper '
                                    'closes to it', 0.0, GRIPPER_MAX_OPENING)
        self.hand_gap_range = declare(self, 'hand_gap_range', [0.0, 0.0], 'declared [closed, open] finger gap '
                                      'of the hand (m); [0, 0]: each demonstration\'s own range')
        self.path_rate = declare(self, 'trajectory_rate', 10.0, 'joint trajectory points per second', 1.0, 100.0)
        self.arm = BaxterArm('left')
        self.skill_pub = self.create_publisher(SkillModel, '/skills', SKILLS_QOS)
        self.marker_pub = self.create_publisher(MarkerArray, '/visualization/hand_paths', LATCHED)
        self.learned = self.library.learned_ids() | self.legacy_learned_ids()
        subscribe(self, Demonstration, '/demonstrations', self.on_demonstration, DEMONSTRATIONS_QOS)
        subscribe(self, JointState, '/robot/joint_states', self.on_joint_state, 10)
        # its own group: while it awaits the execution, the default group's callbacks (the action client) run
        serve(self, GenerateMovement, '~/generate', self.on_generate, callback_group=ReentrantCallbackGroup())
        self.trajectories = TrajectoryClient(self, 'left')
        self.joints = None
        skills = self.publish_stored_skills()
        self.status.report('ok', 'ready', skills=skills, library=self.library.directory)

    def legacy_learned_ids(self):
        """The name@stamp ids of the seen-set file written before skill files recorded their sources."""
        path = os.path.join(self.library.directory, '.learned_demonstrations.json')
        if not os.path.isfile(path):
            return set()

        def check(doc):
            if not isinstance(doc, list):
                raise ValueError('not a list of ids')
            return {str(key) for key in doc}
        return read_checked(path, check, self.library.warn) or set()

    def publish_stored_skills(self):
        """Publish the newest readable version of every stored skill on /skills; returns how many."""
        count = 0
        for name in self.library.list():
            try:
                skill, version, source = self.library.entry(name)
            except ValueError as exc:
                self.status.report('warn', f'stored skill not published: {exc}')
                continue
            self.skill_pub.publish(cv.hand_skill_to_msg(skill, version, source.get('task', '')))
            count += 1
        return count

    def on_joint_state(self, msg):
        self.joints = cv.joint_state_positions(msg, self.arm.joint_names)

    def on_demonstration(self, msg):
        if msg.joint_trajectory.points:
            return  # joint-space demonstrations are for the ProMP imitator
        name, task, times, palm, gap = cv.msg_to_hand_demonstration(msg)
        skill_name = task or name
        ids = demonstration_ids(msg)
        if self.learned.intersection(ids):
            return
        started = time.perf_counter()
        learn = learn_skills if self.split else (lambda *a, **k: ([learn_skill(*a, **k)], []))
        try:
            skills, skipped = learn(times, palm, gap, lam=self.lam, n_basis=self.n_basis, name=skill_name,
                                    **self.segmentation)
        except ValueError as exc:
            raise ValueError(f'cannot learn {skill_name} from {name}: {exc}') from exc
        for reason in skipped:
            self.status.report('warn', f'{name}: {reason} (not learned; the other repetitions are)')
        for k, skill in enumerate(skills):
            # each repetition is one write that records the demonstration and which part of it it is: a
            # crash between two of them leaves the demonstration incomplete, so it is learned on (part by part)
            version = self.library.save(skill, source={'ids': ids, 'task': task, 'part': k + 1,
                                                       'parts': len(skills)})
            self.skill_pub.publish(cv.hand_skill_to_msg(skill, version, task))
            self.status.report('ok', f'learned skill {skill_name} v{version} from {name}'
                               + (f' (repetition {k + 1} of {len(skills)})' if len(skills) > 1 else ''),
                               dmps=len(skill.dmps), j_whole=f"{skill.errors['j_whole']:.4f}",
                               seconds=f'{time.perf_counter() - started:.2f}')
        self.learned.update(ids)

    async def on_generate(self, request, response):
        # execution blocks on the trajectory action, whose messages this node's executor keeps taking meanwhile
        return await in_thread(self, self.generate_movement, request, response)

    def generate_movement(self, request, response):
        skill = self.library.load(request.skill_name, request.version or None)
        motion = generate(skill, cv.point_to_array(request.start), cv.point_to_array(request.grasp),
                          cv.point_to_array(request.release), request.duration)
        response.times = motion.times.tolist()
        response.positions = cv.array_to_points(motion.positions)
        declared = tuple(self.hand_gap_range) if max(self.hand_gap_range) > 0 else None
        opening, saturation = gap_to_gripper_percent(motion.gripper, declared or (skill.grasp_gap, skill.open_gap),
                                                     self.object_width)
        if saturation:
            self.status.report('warn', f'generate {request.skill_name}: {saturation}')
        response.gripper_opening = opening.tolist()
        response.phases = list(motion.phases)
        self.marker_pub.publish(cv.path_markers('generated', motion.positions, (0.1, 0.6, 1.0)))
        step = max(1, int(round(1.0 / (self.path_rate * skill.dt))))
        keep = np.unique(np.r_[np.arange(0, len(motion.times), step), motion.key_indices, len(motion.times) - 1])
        try:
            q0 = self.joints if self.joints is not None else 0.5 * (self.arm.lower + self.arm.upper)
            joint_path = cartesian_to_joint_path(self.arm, motion.positions[keep], q0)
            # start from where the arm is: the first point is reached in a move of its own
            lead = lead_in_time(self.arm, q0, joint_path[0])
            times = motion.times[keep] + lead
            check_joint_velocities(self.arm, times, joint_path)
        except PathNotExecutable as exc:
            response.success, response.message = False, f'path not executable: {exc}'
            self.status.report('warn', response.message)
            return response
        response.joint_trajectory = cv.arrays_to_joint_trajectory(self.arm.joint_names, times, joint_path)
        response.success, response.message = True, f'{len(motion.times)} samples generated'
        if request.execute:
            schedule = gripper_changes(lead + motion.times, opening)
            schedule[0][0] = 0.0    # the first opening from the lead-in move on
            response.success, response.message, response.execution_rms_error = self.execute(
                response.joint_trajectory, schedule)
        self.status.report('ok' if response.success else 'warn', f'generate {request.skill_name}: '
                           f'{response.message}')
        return response

    def execute(self, trajectory, gripper_schedule):
        """Run the trajectory on the arm's action with the learned opening's changes as its gripper schedule
        (times (g,) s from the trajectory's start, openings (g,) %), which the robot runs in the trajectory's
        time (so it is not late by the feedback's latency).
        Reports success only for a goal the robot reports succeeded with code 0; the goal is cancelled at its
        deadline (duration + goal time tolerance + trajectory_client.DEADLINE_MARGIN of robot time)."""
        if not self.trajectories.wait_for_server(SERVER_TIMEOUT):
            return False, 'no trajectory action server (is baxter_sim or the robot running?)', 0.0
        on_feedback, progress = feedback_clock()
        times, openings = gripper_schedule
        goal = ExecuteJointTrajectory.Goal(trajectory=trajectory, gripper_times=times.tolist(),
                                           gripper_positions=openings.tolist())
        handle, future = self.trajectories.send(goal, on_feedback)
        if handle is None:
            return False, future, 0.0
        duration = cv.duration_to_sec(trajectory.points[-1].time_from_start)
        out = self.trajectories.wait(handle, future, duration, 1.0, progress)
        if not out.succeeded:
            return False, f'execution {out.state} ({out.error_code}): {out.error_string}', out.rms_error
        return True, f'executed, gripper RMS error {out.rms_error * 1000:.1f} mm', out.rms_error

    def close(self):
        """Cancel a trajectory goal still running (the node is shutting down)."""
        self.trajectories.close()


def main(args=None):
    spin(SegmenterDmpLearnerNode, args)


if __name__ == '__main__':
    main()
