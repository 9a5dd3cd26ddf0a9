"""`make demo`: bring up the node graph of config/graph.yaml as separate processes and report on it."""
import sys
import time

import rclpy

from manip_learning_ros.graph import load_graph
from manip_learning_ros.graph_runner import GraphProcesses


def wait_for_nodes(node, names, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        present = {n for n, _ in node.get_node_names_and_namespaces()}
        if set(names) <= present:
            return True
        time.sleep(0.2)
    return False


def main():
    specs = load_graph()
    if not specs:
        print('demo: config/graph.yaml lists no nodes yet')
        return 0
    rclpy.init()
    probe = rclpy.create_node('demo_probe')
    try:
        with GraphProcesses(specs) as graph:
            if not wait_for_nodes(probe, [s.name for s in specs], 30.0):
                print(f'demo: nodes did not come up: exited {graph.failed()}')
                return 1
            time.sleep(1.0)
            for spec in specs:
                pubs = probe.get_publisher_names_and_types_by_node(spec.name, '/')
                subs = probe.get_subscriber_names_and_types_by_node(spec.name, '/')
                srvs = probe.get_service_names_and_types_by_node(spec.name, '/')
                print(f'node {spec.name}:')
                for label, items in (('publishes', pubs), ('subscribes', subs), ('services', srvs)):
                    shown = [f'{n} [{t[0]}]' for n, t in items if not n.startswith('/' + spec.name + '/')
                             and 'parameter' not in n]
                    print(f'  {label}: ' + (', '.join(shown) if shown else '-'))
    finally:
        probe.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
