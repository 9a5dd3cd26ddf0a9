"""The package's layering, read from its imports (no module is imported).

Floors, top to bottom: nodes -> ros -> {adaptation, sequential} -> {demonstration, robot} -> storage/paths.
A module may import its own subpackage and any floor below its own, nothing beside or above it, and only
``ros/`` and ``nodes/`` may import rclpy (or the generated ROS interfaces).
"""
import ast
import os

import pytest

PACKAGE = 'manip_learning_ros'
ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), PACKAGE)
FLOOR = {'nodes': 5, 'ros': 4, 'adaptation': 3, 'sequential': 3, 'demonstration': 2, 'robot': 2,
         'storage': 1, 'paths': 1}
ROS_ONLY = ('rclpy', 'manip_learning_msgs', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'trajectory_msgs',
            'visualization_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'builtin_interfaces', 'rcl_interfaces',
            'action_msgs')
ROS_LAYER = ('ros', 'nodes')


def unit_of(module):
    """'manip_learning_ros.robot.kinematics' -> 'robot'; 'manip_learning_ros.paths' -> 'paths'."""
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[0] == PACKAGE else None


def imports_of(path, module):
    """Every module that the file imports, at any depth of its code, as absolute dotted names."""
    tree = ast.parse(open(path).read(), path)
    package = module if path.endswith('__init__.py') else module.rpartition('.')[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                name = '.'.join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            yield name, node.lineno
            for alias in node.names:   # 'from manip_learning_ros import storage' names a module
                if name == PACKAGE:
                    yield f'{PACKAGE}.{alias.name}', node.lineno


def package_modules():
    for folder, _, files in os.walk(ROOT):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, os.path.dirname(ROOT))[:-3].replace(os.sep, '.')
                yield path, rel[:-len('.__init__')] if rel.endswith('.__init__') else rel


def layering_violations(modules):
    """(file:line, reason) for every upward, sideways or rclpy-in-the-core import among modules."""
    found = []
    for path, module in modules:
        unit = unit_of(module)
        if unit is None:
            continue
        for imported, line in imports_of(path, module):
            where = f'{os.path.relpath(path, os.path.dirname(ROOT))}:{line}'
            if imported.split('.')[0] in ROS_ONLY and unit not in ROS_LAYER:
                found.append((where, f'{unit}/ imports {imported}: only ros/ and nodes/ may'))
            target = unit_of(imported)
            if target is None or target == unit or unit not in FLOOR:
                continue
            if target not in FLOOR:
                found.append((where, f'{imported} is not in a known subpackage'))
            elif FLOOR[target] >= FLOOR[unit]:
                found.append((where, f'{unit}/ (floor {FLOOR[unit]}) imports {imported} (floor {FLOOR[target]})'))
    return found


def test_every_module_is_in_a_floor():
    top = {name[:-3] if name.endswith('.py') else name for name in os.listdir(ROOT)
           if not name.startswith(('_', '.'))}
    assert top == set(FLOOR), f'modules outside the layout: {sorted(top - set(FLOOR))}'


def test_imports_point_down_and_rclpy_stays_in_the_ros_layer():
    assert layering_violations(list(package_modules())) == []


@pytest.mark.parametrize('unit, source, reason', [
    ('robot', 'from manip_learning_ros.sequential.subgoal_learning import SubgoalPolicy\n', 'floor 3'),
    ('adaptation', 'import rclpy\n', 'only ros/ and nodes/'),
    ('demonstration', 'def f():\n    from manip_learning_ros.ros import conversions\n', 'floor 4'),
    ('adaptation', 'from manip_learning_ros.sequential import primitive_planning\n', 'floor 3'),
    ('demonstration', 'from ..nodes import feedback_tool\n', 'floor 5'),
])
def test_the_check_catches_an_upward_or_rclpy_import(tmp_path, unit, source, reason):
    path = tmp_path / 'added.py'
    path.write_text(source)
    found = layering_violations([(str(path), f'{PACKAGE}.{unit}.added')])
    assert len(found) == 1 and reason in found[0][1], found


CORE = ('demonstration', 'adaptation', 'sequential', 'robot')


def undocumented_public_api():
    """'module.name' of every public function, class, method and property of the ROS-free core without a
    docstring (inherited ones count: an override of a documented interface method says what it does)."""
    import importlib
    import inspect
    missing = []
    for path, module in package_modules():
        if unit_of(module) not in CORE or module.endswith('__init__') or module.count('.') < 2:
            continue
        mod = importlib.import_module(module)
        for name, obj in vars(mod).items():
            if name.startswith('_') or getattr(obj, '__module__', None) != module:
                continue
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not inspect.getdoc(obj):
                missing.append(f'{module}.{name}')
            if inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if attr.startswith('_') or not (inspect.isfunction(member) or isinstance(
                            member, (property, classmethod, staticmethod))):
                        continue
                    if not inspect.getdoc(getattr(obj, attr) if not isinstance(member, property) else member):
                        missing.append(f'{module}.{name}.{attr}')
    return missing


def test_every_public_function_of_the_core_has_a_docstring():
    assert undocumented_public_api() == []
