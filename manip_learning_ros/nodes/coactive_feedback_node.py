"""coactive_feedback: the service an operator tool calls with a feedback trajectory (thesis Algorithm 2).

Keeps one coactive learner per manipulated-object type (manip_learning_ros.adaptation.coactive_learning), each with
its weights and full update history persisted atomically in versioned files in `weights_dir`; at start it
reads the newest good version of each (unreadable or stray files are set aside with a warning) and publishes
the weights. A retried feedback (same trajectory for the same adapted one) returns the recorded update.
The robot's last adapted trajectory comes from /adapted_trajectory; ~/submit compares the operator's
feedback y_bar with it, updates w with alpha = 1/sqrt(i), projects onto C and publishes the new weights on
/reward_weights, which the MPC adapter uses from its next step. The adapted trajectory's obstacle spheres
of one name are one object with one weight slot, as the MPC adapter used them (conversions.grouped_obstacles).
Malformed feedback changes nothing.
"""
import os
import threading

import numpy as np
from rclpy.node import Node

from manip_learning_msgs.msg import AdaptedTrajectory, RewardWeights
from manip_learning_msgs.srv import SubmitFeedback
from manip_learning_ros import storage
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.adaptation.coactive_learning import CoactiveLearner
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.validation import MAX_OBJECT_TYPES
from manip_learning_ros.ros.node_tools import LATCHED, WEIGHTS_QOS, Status, declare, serve, spin, subscribe
from manip_learning_ros.paths import data_home
from manip_learning_ros.adaptation.reward_features import WeightLayout

DEFAULT_FILE = '_default'  # file name of the learner of object type ''


class CoactiveFeedbackNode(Node):
    def __init__(self):
        super().__init__('coactive_feedback')
        self.directory = declare(self, 'weights_dir', '', 'where weights and their history persist (empty: '
                                 '$MANIP_LEARNING_HOME/coactive)') or data_home('coactive')
        n_obstacles = declare(self, 'max_obstacles', 3, 'obstacle slots of the weight vector', 1, 10)
        self.status = Status(self)
        self.arm = BaxterArm('left')
        self.layout = WeightLayout(self.arm.dof, n_obstacles)
        self.lock = threading.Lock()
        self.learners = {}
        self.pub = self.create_publisher(RewardWeights, '/reward_weights', WEIGHTS_QOS)
        subscribe(self, AdaptedTrajectory, '/adapted_trajectory', self.on_adapted, LATCHED)
        serve(self, SubmitFeedback, '~/submit', self.on_submit)
        os.makedirs(self.directory, exist_ok=True)
        for name in storage.list_items(self.directory, self.warn):
            object_type = '' if name == DEFAULT_FILE else name
            self.publish(self.learner(object_type), object_type)
        self.status.report('ok', 'ready', object_types=len(self.learners), weights_dir=self.directory)

    def learner(self, object_type):
        if object_type and (not storage.ITEM_RE.match(object_type) or object_type == DEFAULT_FILE):
            raise ValueError(f'object type must be empty or match {storage.ITEM_RE.pattern} (not {DEFAULT_FILE!r}), '
                             f'got {object_type[:120]!r}')
        if object_type not in self.learners:
            if len(self.learners) >= MAX_OBJECT_TYPES:
                raise ValueError(f'already {MAX_OBJECT_TYPES} object types; {object_type!r} is not added')
            path = os.path.join(self.directory, f'{object_type or DEFAULT_FILE}.json')
            self.learners[object_type] = CoactiveLearner(path, self.arm, self.layout, warn=self.warn)
        return self.learners[object_type]

    def warn(self, message):
        self.status.report('warn', message)

    def publish(self, learner, object_type):
        self.pub.publish(cv.weights_to_msg(self.layout, learner.weights, object_type, learner.iteration))

    def on_adapted(self, msg):
        _, _, y_D, sigma_D = cv.trajectory_with_variance_to_arrays(msg.imitation, self.arm.joint_names)
        _, _, y, _ = cv.joint_trajectory_to_arrays(msg.adapted, self.arm.joint_names)
        spheres, groups, _ = cv.grouped_obstacles(msg.context, self.layout.n_obstacles)
        with self.lock:
            self.learner(msg.context.object_type).set_adapted(
                y, y_D, np.zeros_like(y_D) if sigma_D is None else sigma_D, spheres,
                source=[msg.header.stamp.sec, msg.header.stamp.nanosec], groups=groups)

    def on_submit(self, request, response):
        object_type = request.context.object_type
        _, _, y_bar, _ = cv.joint_trajectory_to_arrays(request.feedback, self.arm.joint_names)
        with self.lock:
            record = self.learner(object_type).feedback(y_bar, idempotent=True)
        response.success = True
        response.iteration = int(record['iteration'])
        response.learning_error = float(record['error'])
        response.weights_before = cv.weights_to_msg(self.layout, record['weights_before'], object_type,
                                                    record['iteration'] - 1)
        response.weights_after = cv.weights_to_msg(self.layout, record['weights_after'], object_type,
                                                   record['iteration'])
        response.message = f'iteration {record["iteration"]}: e = {record["error"]:.4f}'
        if record.get('repeated'):
            response.message += ' (this feedback was applied before: nothing changed)'
            self.status.report('ok', f'weights for {object_type or "default"}: {response.message}')
            return response
        self.pub.publish(response.weights_after)
        self.status.report('ok', f'weights for {object_type or "default"} updated: {response.message}')
        return response


def main(args=None):
    spin(CoactiveFeedbackNode, args)


if __name__ == '__main__':
    main()
