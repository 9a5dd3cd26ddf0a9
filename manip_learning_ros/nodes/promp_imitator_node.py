"""promp_imitator: a ProMP per skill in the left arm's joint space, conditioned on new start and target.

Thesis section 3.4.1 (manip_learning_ros.adaptation.promp). The skill's demonstrations are the shipped kinesthetic
transfer demonstrations (parameter `demonstrations`) plus every /demonstrations message whose task is the
skill's name: joint-space ones directly, hand (Cartesian) ones from the chapter 2 pipeline through IK.
Each learned demonstration is one atomic file recording the message's ids, and the model is refitted from
all of them when its own file is missing or unreadable (manip_learning_ros.adaptation.promp_store), so a
restart loses nothing and a re-delivered demonstration is not learned twice; one outside the arm's joint
limits is refused with a reason. ~/imitate returns the imitation trajectory y_D with its per-step variance
Sigma_D, which is also published on /imitation.
"""
import threading

import numpy as np
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from manip_learning_msgs.msg import Demonstration, TrajectoryWithVariance
from manip_learning_msgs.srv import ImitateMovement
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.arm_motion import cartesian_to_joint_path
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import DEMONSTRATIONS_QOS, LATCHED, Status, declare, demonstration_ids, \
    serve, spin, subscribe
from manip_learning_ros.paths import data_home, share_path
from manip_learning_ros.adaptation.promp_store import ProMPStore
from manip_learning_ros.adaptation.transfer_demonstrations import load_demos


class PrompImitatorNode(Node):
    def __init__(self):
        super().__init__('promp_imitator')
        self.skill = declare(self, 'skill_name', 'transfer', 'name of the skill this node imitates')
        self.demo_file = declare(self, 'demonstrations', '', 'JSON file of joint-space demonstrations learned at '
                                 'start (empty: the shipped transfer demonstrations)') or \
            share_path('data', 'transfer_demos', 'train.json')
        self.model_file = declare(self, 'model_file', '', 'where the learned ProMP is persisted (empty: '
                                  '$MANIP_LEARNING_HOME/promp/<skill>.json)') or \
            data_home('promp', f'{self.skill}.json')
        self.n_basis = declare(self, 'n_basis', 10, 'Gaussian basis functions per joint', 2, 100)
        self.n_steps = declare(self, 'steps', 200, 'trajectories are normalised to this many phase steps', 10, 2000)
        self.duration = declare(self, 'duration', 6.0, 'duration of the imitation trajectory (s)', 0.5, 120.0)
        self.sigma_star = declare(self, 'condition_variance', 1e-6, 'Sigma_y* of the start/target (rad^2)',
                                  1e-12, 1.0)
        self.status = Status(self)
        self.arm = BaxterArm('left')
        self.lock = threading.Lock()
        self.pub = self.create_publisher(TrajectoryWithVariance, '/imitation', LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, '/visualization/imitation', LATCHED)
        shipped = [(d['stamps'], d['positions']) for d in load_demos(self.demo_file)]
        self.store = ProMPStore(self.model_file, shipped, self.n_basis, self.n_steps, self.arm.lower, self.arm.upper,
                                warn=lambda message: self.status.report('warn', message))
        subscribe(self, Demonstration, '/demonstrations', self.on_demonstration, DEMONSTRATIONS_QOS)
        serve(self, ImitateMovement, '~/imitate', self.on_imitate)
        self.status.report('ok', f'ProMP {self.skill} ready', demonstrations=len(self.store.demos),
                           learned=len(self.store.learned), model=self.model_file)

    @property
    def promp(self):
        return self.store.promp

    def on_demonstration(self, msg):
        if msg.task != self.skill:
            return
        ids = demonstration_ids(msg)
        if self.store.known(ids):
            return
        try:
            if msg.joint_trajectory.points:
                _, times, positions, _ = cv.joint_trajectory_to_arrays(msg.joint_trajectory, self.arm.joint_names)
            else:
                _, _, times, palm, _ = cv.msg_to_hand_demonstration(msg)
                positions = cartesian_to_joint_path(self.arm, palm, self.promp.prior()[0][0])
            with self.lock:
                learned = self.store.learn(ids, times, positions)
        except ValueError as exc:  # also PathNotExecutable
            raise ValueError(f'demonstration {msg.name} not used: {exc}') from exc
        if learned:
            self.status.report('ok', f'ProMP {self.skill} relearned', demonstrations=len(self.store.demos))

    def on_imitate(self, request, response):
        if request.skill_name and request.skill_name != self.skill:
            raise ValueError(f'this node imitates {self.skill!r}, not {request.skill_name!r}')
        start = self.arm.check_configuration(request.start_joints)
        goal = self.arm.check_configuration(request.goal_joints)
        for name, q in (('start', start), ('goal', goal)):
            if not self.arm.within_limits(q):
                raise ValueError(f'{name} configuration is outside the joint limits')
        with self.lock:
            mean, variance = self.promp.condition(start, goal, self.sigma_star)
        times = np.linspace(0.0, self.duration, mean.shape[0])
        response.imitation = cv.arrays_to_trajectory_with_variance(self.arm.joint_names, times, mean, variance,
                                                                    self.skill)
        response.success, response.message = True, f'{mean.shape[0]} steps'
        self.pub.publish(response.imitation)
        radius = np.sqrt(np.max(variance, axis=1)) * 0.3  # ~ lever arm of a rad of joint spread, for display
        self.marker_pub.publish(cv.path_markers('imitation', self.arm.fk_positions(mean), (0.2, 0.8, 0.2),
                                                variance_radius=radius))
        return response


def main(args=None):
    spin(PrompImitatorNode, args)


if __name__ == '__main__':
    main()
