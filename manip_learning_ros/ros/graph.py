"""The node graph as data: which nodes run, with which parameter files (config/graph.yaml).

One source of truth read by both launch/pipeline.launch.py (stock ROS 2) and
manip_learning_ros.ros.graph_runner (this machine, where `launch` is not installable).
"""
import os
from dataclasses import dataclass, field

import yaml

from manip_learning_ros.paths import share_path


@dataclass
class NodeSpec:
    """One node of the graph: ROS node name, executable, parameter files, and whether it is the simulator."""

    name: str
    executable: str
    parameter_files: list = field(default_factory=list)
    simulation: bool = False


def load_graph(path=None):
    """Parse config/graph.yaml into NodeSpecs with absolute parameter-file paths."""
    path = path or share_path('config', 'graph.yaml')
    with open(path, encoding='utf-8') as fh:
        doc = yaml.safe_load(fh) or {}
    specs = []
    for entry in doc.get('nodes') or []:
        files = [f if os.path.isabs(f) else share_path('config', f) for f in entry.get('parameters', [])]
        for f in files:
            if not os.path.isfile(f):
                raise FileNotFoundError(f"graph node {entry['name']}: parameter file {f} does not exist")
        specs.append(NodeSpec(entry['name'], entry.get('executable', entry['name']), files,
                              bool(entry.get('simulation', False))))
    return specs
