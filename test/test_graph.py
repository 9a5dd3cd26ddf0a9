"""The graph registry (config/graph.yaml) agrees with setup.py's executables and the parameter files."""
import ast
import os

import pytest
import yaml

from manip_learning_ros.ros.graph import load_graph
from manip_learning_ros.ros.graph_runner import node_command, select
from manip_learning_ros.ros.node_tools import shipped_parameters
from manip_learning_ros.paths import share_path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def setup_py_nodes():
    tree = ast.parse(open(os.path.join(ROOT, 'setup.py')).read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', None) == 'NODES' for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no NODES table')


def test_every_graph_node_has_an_executable_and_its_own_parameter_block():
    nodes = setup_py_nodes()
    for spec in load_graph():
        assert spec.executable in nodes, spec.executable
        for path in spec.parameter_files:
            doc = yaml.safe_load(open(path))
            # keyed /** (any node name): the node loads its file by default, also when renamed
            assert list(doc) == ['/**'] and 'ros__parameters' in doc['/**'], path
            assert spin_default_file(nodes[spec.executable]) == path, path


def node_class(target):
    """The node class of an entry point (module:function)."""
    import importlib
    module = target.split(':')[0]
    classes = [v for v in vars(importlib.import_module(module)).values()
               if isinstance(v, type) and v.__module__ == module and v.__name__.endswith('Node')]
    assert len(classes) == 1, (module, classes)
    return classes[0]


def spin_default_file(target):
    """The parameter file node_tools.spin loads by default for the node class of an entry point."""
    return shipped_parameters(node_class(target))


def test_every_shipped_parameter_is_declared_with_the_same_default():
    """A node always starts with its config/<node>.yaml, so a default changed in the code alone would be
    overridden by the file without a word (it happened: rest_factor). Each node, created without a
    parameter file, declares every parameter of its file with the file's value (but mpc_adapter's `compiled`,
    set false here: the compilation it starts would outlive the test)."""
    import rclpy
    overridden = {'compiled'}
    rclpy.init(args=['--ros-args', '-p', 'compiled:=false'])   # the default context (the harness has its own)
    try:
        nodes = setup_py_nodes()
        for spec in load_graph():
            name, target = spec.name, nodes[spec.executable]
            path = spin_default_file(target)
            shipped = yaml.safe_load(open(path))['/**']['ros__parameters']
            node = node_class(target)()
            try:
                undeclared = sorted(k for k in shipped if not node.has_parameter(k))
                differ = {k: (node.get_parameter(k).value, v) for k, v in shipped.items()
                          if node.has_parameter(k) and k not in overridden and node.get_parameter(k).value != v}
            finally:
                if hasattr(node, 'close'):
                    node.close()
                node.destroy_node()
            assert not undeclared, f'{path} sets parameters {name} does not declare: {undeclared}'
            assert not differ, f'{path} overrides {name}\'s defaults (code, file): {differ}'
    finally:
        rclpy.shutdown()

def test_every_executable_points_at_a_main_function():
    import importlib
    for name, target in setup_py_nodes().items():
        module, func = target.split(':')
        assert callable(getattr(importlib.import_module(module), func)), name


def test_every_config_file_belongs_to_a_node():
    names = {s.name for s in load_graph()} | set(setup_py_nodes())
    for fname in os.listdir(share_path('config')):
        if fname.endswith('.yaml') and fname not in ('graph.yaml',):
            assert fname[:-5] in names, f'config/{fname} configures no node'


def test_runner_selection_and_command_line():
    specs = load_graph()
    assert all(not s.simulation for s in select(specs, no_sim=True))
    with pytest.raises(SystemExit, match='unknown'):
        select(specs, only=['no_such_node'])
    cmd = node_command(specs[0])
    assert cmd[1:4] == ['--ros-args', '-r', f'__node:={specs[0].name}'] and '--params-file' in cmd
