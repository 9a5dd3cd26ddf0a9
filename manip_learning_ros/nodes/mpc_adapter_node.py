"""mpc_adapter: adapts the ProMP imitation trajectory around obstacles by MPC with a learned reward.

Thesis section 3.4.2 (manip_learning_ros.adaptation.mpc_adapter): prediction horizon T_p, joint limits, obstacle
spheres through the symbolic FK, terminal constraint y(T) = y_D(T). The spheres of one name are one object
(baxter_sim reports each object as its sphere cover): one obstacle of the reward with one weight slot
(conversions.grouped_obstacles), at most `max_obstacles` objects of at most `max_spheres` spheres in all (the
NLP's sphere slots). Perceived obstacles are off by the perception's error: the adapter keeps the arm out of
them grown by UNCERTAINTY_K x `perception_std` (mpc_adapter.inflate_obstacles; 0, the default, for the
simulator's truth), and /adapted_trajectory carries the grown spheres. The latest obstacles
(/perception/task_context) and reward weights (/reward_weights, one set per manipulated-object type) are
read from topics and take effect at the next MPC step, also while an adaptation is running. With compiled
true the node serves at once with casadi's virtual machine while a thread compiles the NLP to C (progress on
/diagnostics every 10 s); the compiled solver takes over from the next adaptation. Each adapted
trajectory is returned by ~/adapt and published on /adapted_trajectory with its imitation, context,
weights, clearances and solve times; a trajectory that breaks a hard constraint is never published.
"""
import threading
import time

import numpy as np
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

from manip_learning_msgs.msg import AdaptedTrajectory, RewardWeights, TaskContext, TrajectoryWithVariance
from manip_learning_msgs.srv import AdaptMovement
from manip_learning_ros.ros import conversions as cv
from manip_learning_ros.robot.kinematics import BaxterArm
from manip_learning_ros.adaptation.mpc_adapter import UNCERTAINTY_K, MPCAdapter, inflate_obstacles
from manip_learning_ros.ros.validation import MAX_OBJECT_TYPES
from manip_learning_ros.ros.node_tools import (LATCHED, WEIGHTS_QOS, Status, declare, serve, setter,
                                              shutdown_requested, spin, subscribe)
from manip_learning_ros.paths import data_home



class MpcAdapterNode(Node):
    def __init__(self):
        super().__init__('mpc_adapter')
        horizon = declare(self, 'horizon', 11, 'MPC prediction horizon T_p (steps)', 2, 100)
        n_obstacles = declare(self, 'max_obstacles', 3, 'obstacle objects: weight slots of the reward', 1, 10)
        n_spheres = declare(self, 'max_spheres', 12, 'obstacle spheres of all objects together: sphere slots of '
                            'the NLP (at least max_obstacles)', 1, 30)
        self.perception_std = declare(self, 'perception_std', 0.0, 'standard deviation (m per axis) of the '
                                      f'perceived obstacle centres: the arm is kept out of the spheres grown by '
                                      f'{UNCERTAINTY_K} x it (0: the simulator\'s truth)', 0.0, 0.1,
                                      on_change=setter(self, 'perception_std'))
        compiled = declare(self, 'compiled', True, 'compile the NLP to C with gcc (cached) for speed')
        cache = declare(self, 'cache_dir', '', 'where compiled NLPs are cached (empty: '
                        '$MANIP_LEARNING_HOME/casadi_cache)') or data_home('casadi_cache')
        self.status = Status(self)
        self.arm = BaxterArm('left')
        # serves at once with casadi's virtual machine; the compiled NLP (with the real-time iteration's QP
        # data: 39 s for 12 sphere slots at load 4.6 the first time, bench_ch3, then cached) replaces it when
        # it is ready, progress on /diagnostics meanwhile
        self.adapter = MPCAdapter(self.arm, horizon=horizon, n_obstacles=n_obstacles, compiled=False,
                                  n_spheres=n_spheres)
        self.compiler = self.compile_failure = None
        if compiled:
            self.compiler = threading.Thread(target=self.compile, args=(horizon, n_obstacles, n_spheres, cache),
                                             daemon=True)
            self.compile_started = time.monotonic()
            self.compiler.start()
            self.compile_timer = self.create_timer(10.0, self.report_compile)
        self.layout = self.adapter.layout
        self.lock = threading.Lock()
        self.imitation = None
        self.perceived = None
        self.weights = {}
        self.version = 0
        subscribe(self, TrajectoryWithVariance, '/imitation', self.on_imitation, LATCHED)
        subscribe(self, TaskContext, '/perception/task_context', self.on_context, 10)
        subscribe(self, RewardWeights, '/reward_weights', self.on_weights, WEIGHTS_QOS)
        self.pub = self.create_publisher(AdaptedTrajectory, '/adapted_trajectory', LATCHED)
        self.marker_pub = self.create_publisher(MarkerArray, '/visualization/adapted', LATCHED)
        serve(self, AdaptMovement, '~/adapt', self.on_adapt)
        self.status.report('ok', 'ready', compiled='compiling in the background' if compiled else 'not requested',
                           horizon=horizon)

    def compile(self, horizon, n_obstacles, n_spheres, cache):
        """Build the adapter with the compiled NLP (compiler thread); an adaptation under way finishes on the
        adapter it started with."""
        try:
            self.adapter = MPCAdapter(self.arm, horizon=horizon, n_obstacles=n_obstacles, compiled=True,
                                      cache_dir=cache, n_spheres=n_spheres)
        except Exception as exc:  # noqa: BLE001 - reported; the virtual machine keeps serving
            self.compile_failure = repr(exc)

    def report_compile(self):
        elapsed = round(time.monotonic() - self.compile_started)
        if self.compiler.is_alive():
            self.status.report('ok', 'compiling the NLP to C; adapting with the casadi virtual machine meanwhile',
                               elapsed_s=elapsed)
            return
        self.compile_timer.cancel()
        if self.compile_failure:
            self.status.report('warn', 'compiling the NLP failed, adapting with the virtual machine: '
                               f'{self.compile_failure}')
        else:
            self.status.report('ok', 'compiled NLP in use', compiled=self.adapter.compile_status, elapsed_s=elapsed)

    def on_imitation(self, msg):
        cv.trajectory_with_variance_to_arrays(msg, self.arm.joint_names)  # kept only if adapt can use it
        self.imitation = msg

    def on_context(self, msg):
        obstacles = self.grouped(msg)
        with self.lock:
            self.perceived, self.version = obstacles, self.version + 1

    def on_weights(self, msg):
        w = cv.msg_to_weights(self.layout, msg)
        with self.lock:
            if msg.object_type not in self.weights and len(self.weights) >= MAX_OBJECT_TYPES:
                raise ValueError(f'already weights of {MAX_OBJECT_TYPES} object types; {msg.object_type!r} ignored')
            self.weights[msg.object_type] = w
            self.version += 1
        self.status.report('ok', f'reward weights for {msg.object_type or "default"} updated',
                           iteration=msg.iteration)

    def grouped(self, context):
        """(spheres (K, 4), groups (K,), object names) of a context's obstacles (conversions.grouped_obstacles);
        ValueError beyond the adapter's weight or sphere slots."""
        spheres, groups, names = cv.grouped_obstacles(context, self.layout.n_obstacles)
        if len(spheres) > self.adapter.n_max:
            raise ValueError(f'{len(spheres)} obstacle spheres, the adapter has {self.adapter.n_max} slots')
        return spheres, groups, names

    def current(self, object_type, requested):
        """((spheres, groups, names), weights, version) now: the request's obstacles if it gave any, else the
        perceived ones."""
        with self.lock:
            obstacles = requested if len(requested[0]) else self.perceived
            w = self.weights.get(object_type, self.weights.get('', self.layout.initial()))
            return (obstacles or (np.zeros((0, 4)), np.zeros(0, dtype=int), [])), w, self.version

    def on_adapt(self, request, response):
        imitation = request.imitation if request.imitation.trajectory.points else self.imitation
        if imitation is None:
            raise ValueError('no imitation trajectory: call the ProMP imitator first or pass one')
        _, times, y_D, sigma_D = cv.trajectory_with_variance_to_arrays(imitation, self.arm.joint_names)
        if sigma_D is None:
            sigma_D = np.zeros_like(y_D)
        context = request.context
        requested = self.grouped(context)
        (spheres, groups, _), weights, version = self.current(context.object_type, requested)
        seen = {'version': version}

        def update(_t, _y):
            if shutdown_requested():  # SIGINT: stop at this step, not after the trajectory's last
                raise KeyboardInterrupt('shutdown during an adaptation')
            (obs, obs_groups, _), w, v = self.current(context.object_type, requested)
            if v == seen['version']:
                return None
            seen['version'] = v
            return {'obstacles': obs, 'groups': obs_groups, 'weights': w}

        adapter, perception_std = self.adapter, self.perception_std  # the ones in use now
        result = adapter.adapt(y_D, sigma_D, adapter.make_context(y_D, sigma_D, spheres, groups, perception_std),
                               weights, update=update)
        response.min_clearance = result.min_clearance.tolist()
        response.mean_step_time = float(np.mean(result.solve_times)) if len(result.solve_times) else 0.0
        response.max_step_time = float(np.max(result.solve_times)) if len(result.solve_times) else 0.0
        response.constraints_satisfied = bool(result.success and all(result.checks.values()))
        obstacles, weights, _ = self.current(context.object_type, requested)  # what the last step used
        response.weights = cv.weights_to_msg(self.layout, weights, context.object_type)
        if not response.constraints_satisfied:
            response.success, response.message = False, f'adaptation failed: {result.reason}'
            self.status.report('warn', response.message)
            return response
        response.adapted = cv.arrays_to_joint_trajectory(self.arm.joint_names, times, result.y)
        response.success = True
        cpu = 1e3 * result.cpu_times   # the step's own CPU time: the wall clock also counts the machine's load
        response.message = (f'adapted {len(times)} steps, min clearance {np.round(result.min_clearance, 3).tolist()} m, '
                            f'{response.mean_step_time * 1000:.1f} ms/step (CPU median {np.median(cpu):.2f}, p99 '
                            f'{np.percentile(cpu, 99):.2f} ms; {int(np.sum(~result.rti))} of {len(cpu)} steps by ipopt; '
                            f'{"compiled" if adapter.compile_status.startswith(("compiled", "cached")) else "casadi VM"})')
        out = AdaptedTrajectory(imitation=imitation, adapted=response.adapted, context=context,
                                weights=response.weights, min_clearance=response.min_clearance,
                                mean_step_time=response.mean_step_time, max_step_time=response.max_step_time,
                                constraints_satisfied=True)
        out.context.obstacles = cv.obstacle_spheres_to_msgs(inflate_obstacles(obstacles[0], perception_std),
                                                            *obstacles[1:])   # the spheres the MPC kept out of
        out.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(out)
        self.marker_pub.publish(cv.path_markers('adapted', self.arm.fk_positions(result.y), (1.0, 0.5, 0.1)))
        self.status.report('ok', response.message)
        return response


def main(args=None):
    spin(MpcAdapterNode, args)


if __name__ == '__main__':
    main()
