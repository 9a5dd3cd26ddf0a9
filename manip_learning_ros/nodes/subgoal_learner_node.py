"""subgoal_learner: learns the subgoal policy of a sequential task by practice (thesis Algorithm 3).

Publishes the task's subgoal distribution N(mu_g(s), Sigma_g), mu_g = W phi(s), on /subgoal_policy
(latched): the newest readable version of the one learned here before (versioned atomic files; unreadable
ones are set aside with a warning), else the policy shipped with the package.
~/learn runs Algorithm 3 in the background over the training grid (grid_stride 1 = the thesis' 625 states):
K subgoal samples per iteration, each planned and executed as an episode in an in-process simulator,
probability-weighted mean updates, then the linear regression of eq. 4.12 (by default the shipped policy's
recipe: linear in the handle pose, only the subgoals the state explains regressed; parameters
kernel_bandwidth, explained_only). Episodes run in parallel over
`workers` processes; finished states are kept, so learning stopped by a restart resumes where it was.
Progress and ETA go to /diagnostics. On shutdown (SIGINT) the run stops at once: the episode processes are
terminated, the states finished so far stay in the results file, and ~/learn with resume continues there.
~/cancel (std_srvs/Trigger) stops a running ~/learn the same way without stopping the node.
"""
import os
import threading

from rclpy.node import Node
from std_srvs.srv import Trigger

from manip_learning_msgs.msg import SubgoalPolicy as SubgoalPolicyMsg
from manip_learning_msgs.srv import LearnSubgoals
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.ros.node_tools import LATCHED, Status, declare, serve, setter, spin
from manip_learning_ros.paths import data_home, share_path
from manip_learning_ros.sequential import SubgoalPolicy, learn_policy, training_states
from manip_learning_ros.sequential.subgoal_learning import LearningStopped, episode_pool, stop_pool
from manip_learning_ros.storage import read_json


class _ProgressToStatus:
    """File-like sink for learn_policy's progress lines: each line becomes a diagnostics status."""

    def __init__(self, status):
        self.status = status

    def write(self, text):
        if text.strip():
            self.status.report('ok', text.strip())

    def flush(self):
        pass


class SubgoalLearnerNode(Node):
    def __init__(self):
        super().__init__('subgoal_learner')
        self.task = declare(self, 'task', 'microwave', 'task model in config/tasks/')
        self.policy_file = declare(self, 'policy_file', '', 'where the learned policy is persisted (empty: '
                                   '$MANIP_LEARNING_HOME/subgoal_policies/<task>.json)') or \
            data_home('subgoal_policies', f'{self.task}.json')
        # these apply from the next ~/learn when set at runtime
        self.iterations = declare(self, 'iterations', 2, 'reinforcement-learning iterations per state', 1, 100,
                                  on_change=setter(self, 'iterations'))
        self.samples = declare(self, 'samples', 10, 'K subgoal samples (episodes) per iteration', 2, 100,
                               on_change=setter(self, 'samples'))
        self.temperature = declare(self, 'temperature', 1.0, 'lambda of the probability weights, eq. 4.10',
                                   1e-3, 100.0, on_change=setter(self, 'temperature'))
        self.workers = declare(self, 'workers', 2, 'parallel episode processes', 1, 64,
                               on_change=setter(self, 'workers'))
        # the defaults are the shipped policy's recipe (data/subgoal_policies/microwave.json): eq. 4.12 linear in
        # the handle pose, fitted to the subgoals the state explains (subgoal_learning.state_explained)
        self.bandwidth = declare(self, 'kernel_bandwidth', 0.0, 'features of eq. 4.12: 0 linear in the handle '
                                 'pose (the shipped recipe), > 0 normalised kernels around the training states, '
                                 'this many grid spacings wide', 0.0, 10.0, on_change=setter(self, 'bandwidth'))
        self.explained_only = declare(self, 'explained_only', True, 'regress only the subgoals the state explains '
                                      '(first-iteration ANOVA p < 0.05), the others keep the constant mean of the '
                                      'tuned subgoals (the shipped recipe); false: regress all',
                                      on_change=setter(self, 'explained_only'))
        self.status = Status(self)
        self.pub = self.create_publisher(SubgoalPolicyMsg, '/subgoal_policy', LATCHED)
        serve(self, LearnSubgoals, '~/learn', self.on_learn)
        serve(self, Trigger, '~/cancel', self.on_cancel)
        self.worker = self.pool = None
        self.stopping = threading.Event()
        policy, info, source = self.load()
        self.publish(policy, info)
        self.status.report('ok', f'subgoal policy of {self.task} from {source}')

    def load(self):
        policy, extra, version = SubgoalPolicy.load_latest(
            self.policy_file, lambda message: self.status.report('warn', message))
        if policy is not None:
            return policy, extra.get('fit', {}), f'{self.policy_file} version {version}'
        shipped = share_path('data', 'subgoal_policies', f'{self.task}.json')
        if os.path.isfile(shipped):
            try:
                return SubgoalPolicy.load(shipped), read_json(shipped).get('fit', {}), shipped
            except (OSError, ValueError, KeyError) as exc:
                self.status.report('warn', f'policy {shipped} unreadable: {exc}')
        return SubgoalPolicy.fixed(self.task), {}, 'the initial subgoals (no learned policy yet)'

    def publish(self, policy, info):
        self.pub.publish(cv.subgoal_policy_to_msg(policy, info))

    def on_learn(self, request, response):
        task = request.task or self.task
        if task != self.task:
            raise ValueError(f'this node learns {self.task!r}, not {task!r}')
        if self.worker is not None and self.worker.is_alive():
            response.success, response.message = False, 'learning is already running'
            return response
        stride = request.grid_stride  # >= 1 (validation)
        states = training_states(self.task, stride)
        if len(states) < 2:
            raise ValueError(f'grid stride {stride} leaves {len(states)} training state of {self.task}: too few to '
                             'fit a policy')
        results = os.path.splitext(self.policy_file)[0] + f'.stride{stride}.states.json'
        self.stopping.clear()
        self.worker = threading.Thread(target=self.learn, args=(states, results, request.resume), daemon=True)
        self.worker.start()
        response.success = True
        response.message = f'learning {len(states)} states (grid stride {stride}); progress on /diagnostics'
        response.policy = cv.subgoal_policy_to_msg(self.load()[0])
        return response

    def learn(self, states, results, resume):
        self.pool = episode_pool(self.workers)
        try:
            policy, _, info = learn_policy(self.task, states, self.iterations, self.samples, self.temperature,
                                           executor=self.pool, results_path=results, resume=resume,
                                           progress=_ProgressToStatus(self.status),
                                           bandwidth=self.bandwidth or None, stop=self.stopping,
                                           explained_only=self.explained_only)
        except LearningStopped:
            return
        except Exception as exc:  # noqa: BLE001 - report any failure of the background run, keep the node
            if not self.stopping.is_set():  # else: the pool was stopped under it
                self.status.report('error', f'subgoal learning failed: {exc!r}')
            return
        finally:
            self.pool.shutdown(cancel_futures=True)
        policy.save_version(self.policy_file, extra={'fit': info})
        self.publish(policy, info)
        self.status.report('ok', f'subgoal policy of {self.task} learned', states=info['n_states'],
                           test_rmse=info['test_rmse'])

    def on_cancel(self, request, response):
        if self.worker is None or not self.worker.is_alive():
            response.success, response.message = False, 'no learning run to cancel'
            return response
        self.close()
        response.success = not self.worker.is_alive()
        response.message = ('learning cancelled; the finished states are kept (~/learn with resume continues)'
                            if response.success else 'learning is stopping')
        self.status.report('ok', response.message)
        return response

    def close(self):
        """Stop a learning run now (~/cancel, and node_tools.spin on shutdown): terminate the episode
        processes; the finished states are already persisted."""
        self.stopping.set()
        if self.pool is not None:
            stop_pool(self.pool)
        if self.worker is not None:
            self.worker.join(1.0)


def main(args=None):
    spin(SubgoalLearnerNode, args)


if __name__ == '__main__':
    main()
