"""sequential_planner: plans and executes a sequential task on the spatiotemporal roadmap (Algorithm 4).

The subgoal distribution comes from /subgoal_policy (subgoal_learner), the state from perception. ~/plan
runs the closed loop of manip_learning_ros.sequential.spatiotemporal_roadmap.run_closed_loop against the robot on
the graph (manip_learning_ros.ros.ros_robot: joint states, trajectory action, gripper, contacts, perception):
at every perception update it expands the roadmap, re-evaluates the edge costs with the latest state,
re-plans from the current configuration and executes until the next update, so a microwave that moves
during the reach is re-planned for.
"""
import threading
import time

import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from manip_learning_msgs.msg import SubgoalPolicy as SubgoalPolicyMsg
from manip_learning_msgs.srv import PlanSequence
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.ros.node_tools import LATCHED, Status, declare, in_thread, serve, setter, spin, subscribe
from manip_learning_ros.ros.ros_robot import RosRobot
from manip_learning_ros.sequential import EpisodeRunner, SpatiotemporalRoadmap, SubgoalPolicy, load_task, run_closed_loop


class SequentialPlannerNode(Node):
    def __init__(self):
        super().__init__('sequential_planner')
        self.task = load_task(declare(self, 'task', 'microwave', 'task model in config/tasks/'))
        # these three apply from the next ~/plan when set at runtime
        self.update_period = declare(self, 'update_period', 0.5, 'perception update / re-planning period (s)',
                                     0.05, 10.0, on_change=setter(self, 'update_period'))
        self.samples = declare(self, 'subgoal_samples', 10, 'subgoals sampled per primitive', 1, 100,
                               on_change=setter(self, 'samples'))
        self.seed = declare(self, 'seed', 0, 'seed of the subgoal sampling', 0, 2 ** 31 - 1,
                            on_change=setter(self, 'seed'))
        self.status = Status(self)
        self.policy = SubgoalPolicy.fixed(self.task.name)
        self.policy_source = 'the initial subgoals'
        subscribe(self, SubgoalPolicyMsg, '/subgoal_policy', self.on_policy, LATCHED)
        self.robot = RosRobot(self)
        self.arm = BaxterArm('left')
        self.marker_pub = self.create_publisher(MarkerArray, '/visualization/roadmap', LATCHED)
        # its own group: while it awaits the closed loop, the default group's callbacks (the robot's) run
        serve(self, PlanSequence, '~/plan', self.on_plan, callback_group=ReentrantCallbackGroup())
        self.busy = threading.Lock()
        self.status.report('ok', f'ready to plan {self.task.name}')

    def on_policy(self, msg):
        if msg.task != self.task.name:
            return
        self.policy, self.policy_source = cv.msg_to_subgoal_policy(msg), 'the learned policy'
        self.status.report('ok', f'using the subgoal policy learned on {msg.n_training_states} states')

    async def on_plan(self, request, response):
        # the closed loop blocks on the robot, whose messages this node's executor keeps taking meanwhile
        return await in_thread(self, self.plan, request, response)

    def plan(self, request, response):
        if request.task and request.task != self.task.name:
            raise ValueError(f'this node plans {self.task.name!r}, not {request.task!r}')
        if not self.busy.acquire(blocking=False):
            response.success, response.message = False, 'a task is already being executed'
            return response
        started = time.monotonic()
        runner = None
        try:
            self.robot.wait_ready()
            objects = self.robot.task_context()['objects']
            if self.task.object not in objects:
                response.success, response.message = False, self.wrong_scene(objects)
                self.status.report('warn', response.message)
                return response
            entry = objects[self.task.object]
            state = np.r_[entry['position'], entry['yaw']]
            runner = EpisodeRunner(self.task.name, robot=self.robot)
            if not request.execute:
                return self.plan_only(runner, state, response, started)
            info = run_closed_loop(runner, self.policy, state, update_period=self.update_period,
                                   n_samples=self.samples, seed=self.seed)
        except (ValueError, TimeoutError, KeyError) as exc:
            response.success, response.message = False, f'cannot plan {self.task.name}: {exc!r}'
            self.status.report('warn', response.message)
            return response
        finally:
            if runner is not None:
                runner.close()
            self.busy.release()
        if 'path' in info:
            self.publish_roadmap(info['roadmap'], info['path'])
        response.success = bool(info['success'])
        response.subgoals = [float(g) for g in info.get('subgoals', [])]
        response.planning_time = float(sum(info['plan_times']) + sum(info['update_times']))
        response.message = (f"{'succeeded' if response.success else 'failed'} with {self.policy_source}: "
                            f"{info['reason'] or info['outcome']}; perceived state {np.round(state, 3).tolist()}, "
                            f"subgoals {np.round(response.subgoals, 3).tolist()}; "
                            f"{info['replans']} re-plan(s), "
                            + ''.join(f"backed off after {r['primitive']} ({r['reason']}) and re-planned, "
                                      for r in info['recoveries'])
                            + f"planning {response.planning_time:.2f} s, "
                            f"total {time.monotonic() - started:.1f} s")
        self.status.report('ok' if response.success else 'warn', response.message)
        return response

    def wrong_scene(self, objects):
        scene = self.task.scene
        return (f"cannot plan {self.task.name}: the robot perceives no {self.task.object} "
                f"(it sees {', '.join(sorted(objects)) or 'no objects'}); load the {scene} scene first: "
                f"ros2 service call /baxter_sim/reset_scene manip_learning_msgs/srv/ResetScene \"{{scene: {scene}}}\" "
                f"(or start the graph with scene:={scene})")

    def plan_only(self, runner, state, response, started):
        """Build the spatiotemporal roadmap for the perceived state and return the shortest path's subgoals."""
        runner.set_state(state)
        roadmap = SpatiotemporalRoadmap(runner, self.policy, self.samples, self.seed)
        roadmap.update(runner.perceive())
        cost, edges = roadmap.plan(self.robot.joint_positions('left'))
        response.planning_time = time.monotonic() - started
        if not edges:
            response.success, response.message = False, 'no path on the spatiotemporal roadmap'
            return response
        self.publish_roadmap(roadmap.V, roadmap.joint_path(edges))
        response.success = True
        response.subgoals = [float(g) for g in roadmap.chosen_subgoals(edges)]
        response.message = f'planned with {self.policy_source}: cost {cost:.3f}, {response.planning_time:.2f} s'
        return response

    def close(self):
        """Cancel a trajectory goal still running (the node is shutting down)."""
        self.robot.shutdown()

    def publish_roadmap(self, configurations, path):
        """The p1 roadmap's vertices (gripper positions) and the gripper path of the plan as markers."""
        vertices = self.arm.fk_positions(np.reshape(configurations, (-1, self.arm.dof))).reshape(-1, 3)
        self.marker_pub.publish(cv.roadmap_markers(vertices, self.arm.fk_positions(path)))


def main(args=None):
    spin(SequentialPlannerNode, args)


if __name__ == '__main__':
    main()
