"""
The layering of the package, read from the imports (ast), and the README's module table.

Layers (a subpackage may import only those listed for it):
core <- analysis <- params <- {sim, live}; live <- bags; bench measures sim and bags;
ros may import every layer but bench. Only ``ros`` imports rclpy or ROS
message packages. ``cli`` is the one command and may import anything.
"""

import ast
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(ROOT, 'dtdo_attitude')
ALLOWED = {
    'core': set(),
    'analysis': {'core'},
    'params': {'core', 'analysis'},
    'sim': {'core', 'params', 'analysis'},
    'live': {'core', 'params', 'analysis'},
    'bags': {'core', 'params', 'analysis', 'live'},
    'bench': {'core', 'params', 'analysis', 'sim', 'live', 'bags'},
    'ros': {'core', 'params', 'analysis', 'sim', 'live', 'bags'},
}
ROS_MODULES = {'rclpy', 'rosidl_runtime_py', 'sensor_msgs', 'geometry_msgs', 'std_msgs',
               'std_srvs', 'diagnostic_msgs', 'rcl_interfaces', 'builtin_interfaces',
               'lifecycle_msgs', 'tf2_msgs', 'rosgraph_msgs', 'launch', 'launch_ros'}


def _imports(path, package_name):
    """Yield (absolute module imported, line) of one file, relative imports resolved."""
    rel = os.path.relpath(path, os.path.dirname(package_name[1]))
    parts = rel[:-3].split(os.sep)
    if parts[-1] == '__init__':
        parts = parts[:-1]
    tree = ast.parse(open(path, encoding='utf-8').read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[:len(parts) - node.level]
                mod = '.'.join(base + ([node.module] if node.module else []))
                if node.module is None:
                    for alias in node.names:
                        yield f'{mod}.{alias.name}', node.lineno
                    continue
            else:
                mod = node.module
            yield mod, node.lineno


def violations(package_dir):
    """Return one line per import that breaks the layering rules."""
    name = os.path.basename(package_dir)
    out = []
    for folder, _, files in os.walk(package_dir):
        for f in sorted(files):
            if not f.endswith('.py'):
                continue
            path = os.path.join(folder, f)
            layer = os.path.relpath(path, package_dir).split(os.sep)[0]
            layer = layer[:-3] if layer.endswith('.py') else layer
            for mod, line in _imports(path, (name, package_dir)):
                top = mod.split('.')[0]
                where = f'{os.path.relpath(path, package_dir)}:{line}'
                if top in ROS_MODULES and layer != 'ros':
                    out.append(f'{where}: {layer} imports {mod} (only ros/ may use ROS)')
                if top != name or layer not in ALLOWED:
                    continue
                target = mod.split('.')[1] if '.' in mod else ''
                if target in ALLOWED or target == 'cli':
                    if target != layer and target not in ALLOWED[layer]:
                        out.append(f'{where}: {layer} imports {mod}')
    return out


def test_the_package_keeps_its_layering():
    assert violations(PACKAGE) == []


def _fake_package(tmp_path, files):
    pkg = tmp_path / 'dtdo_attitude'
    for rel, text in files.items():
        p = pkg / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    for sub in {os.path.dirname(r) for r in files} - {''}:
        (pkg / sub / '__init__.py').touch()
    return str(pkg)


@pytest.mark.parametrize('files,expected', [
    ({'core/model.py': 'from ..sim import plants\n'}, r'core/model.py:1: core imports .*sim'),
    ({'live/loop.py': 'from ..sim.plants import ContinuousPlant\n'},
     r'live/loop.py:1: live imports dtdo_attitude.sim.plants'),
    ({'bags/replay.py': 'import dtdo_attitude.ros.messages\n'}, r'bags imports .*ros'),
    ({'sim/plants.py': 'def f():\n    import rclpy\n'}, r'sim/plants.py:2: .*only ros/'),
    ({'analysis/report.py': 'from sensor_msgs.msg import Imu\n'}, r'only ros/'),
])
def test_a_deliberate_violation_is_caught(tmp_path, files, expected):
    found = violations(_fake_package(tmp_path, files))
    assert len(found) == 1 and re.search(expected, found[0]), found


def test_ros_may_use_the_core_and_the_core_nothing(tmp_path):
    pkg = _fake_package(tmp_path, {'ros/node.py': 'import rclpy\nfrom ..core import model\n',
                                   'core/model.py': 'import math\nfrom . import types\n'})
    assert violations(pkg) == []


def test_readme_module_table_matches_the_tree():
    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    section = text.split('## Layout', 1)[1].split('\n## ', 1)[0]
    layers = '|'.join(ALLOWED)
    listed = set(re.findall(rf'`((?:{layers})/[a-z0-9_]+\.py)`', section))
    actual = {os.path.relpath(os.path.join(folder, f), PACKAGE)
              for folder, _, files in os.walk(PACKAGE) for f in files
              if f.endswith('.py') and f != '__init__.py' and folder != PACKAGE}
    assert listed == actual
