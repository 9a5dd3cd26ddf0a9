"""Run the node graph of config/graph.yaml as separate processes (this machine's stand-in for ros2 launch).

    python -m manip_learning_ros.ros.graph_runner [--no-sim] [--only NAME ...]

Each node runs as `<executable> --ros-args -r __node:=<name> --params-file <file>...`, its output prefixed
with its name; Ctrl-C (SIGINT) or SIGTERM stops all of them.
"""
import argparse
import shutil
import signal
import subprocess
import sys
import threading
import time

from manip_learning_ros.ros.graph import load_graph


def node_command(spec):
    """Command line that starts one node exactly as the launch file would."""
    exe = shutil.which(spec.executable)
    if exe is None:
        raise FileNotFoundError(f'executable {spec.executable} not on PATH (source scripts/env.sh)')
    cmd = [exe, '--ros-args', '-r', f'__node:={spec.name}']
    for f in spec.parameter_files:
        cmd += ['--params-file', f]
    return cmd


class GraphProcesses:
    """The running node processes of a graph; a context manager that stops them on exit."""

    def __init__(self, specs, stream=sys.stdout, extra_args=None):
        self.specs = specs
        self.stream = stream
        self.extra_args = extra_args or {}
        self.processes = {}

    def __enter__(self):
        for spec in self.specs:
            self._start(spec)
        return self

    def _start(self, spec):
        cmd = node_command(spec) + list(self.extra_args.get(spec.name, []))
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.processes[spec.name] = proc
        threading.Thread(target=self._pump, args=(spec.name, proc), daemon=True).start()

    def crash_and_restart(self, name):
        """Kill one node without letting it shut down (SIGKILL, as a crash would) and start it again with
        the same command line."""
        spec = next((s for s in self.specs if s.name == name), None)
        if spec is None:
            raise KeyError(f'no node {name} in this graph')
        proc = self.processes[name]
        proc.kill()
        proc.wait()
        self._start(spec)

    def _pump(self, name, proc):
        for line in proc.stdout:
            self.stream.write(f'[{name}] {line}')
            self.stream.flush()

    def stop(self, name=None, timeout=10.0):
        names = [name] if name else list(self.processes)
        for n in names:
            proc = self.processes.get(n)
            if proc and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for n in names:
            proc = self.processes.get(n)
            if proc is None:
                continue
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def failed(self):
        """Names of nodes whose process has exited."""
        return [n for n, p in self.processes.items() if p.poll() is not None]

    def __exit__(self, *exc):
        self.stop()


def select(specs, no_sim=False, only=None):
    if only:
        unknown = set(only) - {s.name for s in specs}
        if unknown:
            raise SystemExit(f'unknown node(s): {sorted(unknown)}')
        specs = [s for s in specs if s.name in only]
    return [s for s in specs if not (no_sim and s.simulation)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--no-sim', action='store_true', help='leave out the simulated robot')
    parser.add_argument('--only', nargs='+', help='start only these nodes')
    args = parser.parse_args(argv)
    specs = select(load_graph(), args.no_sim, args.only)
    if not specs:
        print('graph_runner: no nodes to start')
        return 0
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with GraphProcesses(specs) as graph:
        try:
            while not stop.is_set() and not graph.failed():
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        failed = graph.failed()
    if failed and not stop.is_set():
        print(f'graph_runner: node(s) exited: {failed}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
