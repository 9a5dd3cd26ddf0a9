"""Integration-test helpers: start real node processes and talk to them from an rclpy client node."""
import os
import shutil
import signal
import subprocess
import tempfile
import threading

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor

from manip_learning_ros.ros.node_tools import wait_for


class NodeProcess:
    """A node started as its own process (the console script) with parameters; stopped by SIGINT.

    parameters=None starts it without a parameter file (as `ros2 run` does); extra_args are more ROS
    arguments (e.g. ['-p', 'gui:=true']). The parameter file and the log go to the temporary directory,
    which conftest.py points at pytest's."""

    def __init__(self, executable, name, parameters=None, log_dir=None, extra_args=(), env=None):
        exe = shutil.which(executable)
        if exe is None:
            raise FileNotFoundError(f'{executable} not on PATH: run the tests through `make test`')
        self.name = name
        cmd = [exe, '--ros-args', '-r', f'__node:={name}']
        self.param_file = None
        if parameters is not None:
            fd, self.param_file = tempfile.mkstemp(suffix='.yaml', prefix=f'{name}_')
            with os.fdopen(fd, 'w') as fh:
                yaml.safe_dump({name: {'ros__parameters': parameters}}, fh)
            cmd += ['--params-file', self.param_file]
        self.log_path = os.path.join(log_dir or tempfile.gettempdir(), f'{name}_{os.getpid()}.log')
        self.log = open(self.log_path, 'w')
        self.proc = subprocess.Popen(cmd + list(extra_args), stdout=self.log, stderr=subprocess.STDOUT, env=env)

    def alive(self):
        return self.proc.poll() is None

    def output(self):
        if not self.log.closed:
            self.log.flush()
        with open(self.log_path) as fh:
            return fh.read()

    def stop(self, timeout=10.0):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        if self.param_file:
            os.unlink(self.param_file)
            self.param_file = None
        return self.proc.returncode


class Client:
    """An rclpy node in its own context, spun in a background thread."""

    def __init__(self, name='test_client'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)  # see node_tools.spin
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def collect(self, msg_type, topic, qos=10):
        """Subscribe and return the list that received messages are appended to."""
        received = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def call(self, srv_type, name, request, timeout=30.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {name} not available')
        future = client.call_async(request)
        wait_until(future.done, timeout, f'no response from {name}')
        return future.result()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def wait_until(predicate, timeout, message='condition not met'):
    if not wait_for(predicate, timeout, poll=0.05):
        raise TimeoutError(message)


def stop_all(nodes):
    """Stop every node process; fail if one had crashed or did not exit cleanly on SIGINT."""
    alive = {name: node.alive() for name, node in nodes.items()}
    codes = {name: node.stop() for name, node in nodes.items()}
    broken = [name for name in nodes if not (alive[name] and codes[name] == 0)]
    assert not broken, '\n'.join(f'{name} crashed or did not stop cleanly (running before the stop: {alive[name]}, '
                                  f'exit code {codes[name]}):\n{nodes[name].output()[-3000:]}' for name in broken)
