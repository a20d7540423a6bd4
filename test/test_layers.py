# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The layout's promises: a ROS-free core, no import circles, every dependency declared."""

import ast
from pathlib import Path
import subprocess
import sys

from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('hyperarm_sim', 'hyperarm_control')
ROS_WIRING = ('hyperarm_sim.ros', 'hyperarm_control.ros')
FRONT_ENDS = ('hyperarm_control.cli',)
"""The user CLI: ROS-free to import, it reaches the wiring only inside ``hyperarm demo``."""
STDLIB = set(sys.stdlib_module_names)

ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'numba': 'python3-numba',
    'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib', 'tqdm': 'python3-tqdm',
    'mcap': 'python3-mcap-pip', 'mcap_ros2': 'python3-mcap-ros2-support-pip',
    'rosbags': 'python3-rosbags-pip', 'foxglove': 'python3-foxglove-sdk-pip',
    'ament_index_python': 'ament_index_python',
    'launch': 'launch', 'launch_ros': 'launch_ros',
}
"""Import name -> rosdep key, for the imports whose key is not the import name itself."""


def modules() -> dict[str, Path]:
    """Every module of the two packages, by dotted name."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob('*.py')):
            parts = path.relative_to(ROOT).with_suffix('').parts
            found['.'.join(parts[:-1] if parts[-1] == '__init__' else parts)] = path
    return found


def imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at any depth of its code."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


def is_core(name: str) -> bool:
    return not any(name == w or name.startswith(w + '.') for w in ROS_WIRING)


BLOCK_ROS = """
import importlib.abc, sys
class NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split('.')[0]
        if top in ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'launch', 'launch_ros') \\
                or top.endswith('_msgs') or top.endswith('_srvs'):
            raise ImportError(f'{name} is blocked: the core must not import ROS')
sys.meta_path.insert(0, NoRos())
import importlib
for name in sys.argv[1:]:
    importlib.import_module(name)
"""


def test_the_core_imports_with_rclpy_and_every_message_package_unimportable():
    core = sorted(name for name in modules() if is_core(name))
    assert 'hyperarm_sim.physics.stepper' in core and 'hyperarm_control.records.bag_reader' \
        in core and 'hyperarm_sim.loop.sim_loop' in core
    proc = subprocess.run([sys.executable, '-c', BLOCK_ROS, *core], capture_output=True,
                          text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_no_module_is_part_of_an_import_circle():
    found = modules()
    graph = {name: imports(path) & found.keys() for name, path in found.items()}

    def reaches(start: str, goal: str) -> bool:
        seen, todo = {start}, [start]  # each module visited once: not every path
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt == goal:
                    return True
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return False
    circular = sorted(name for name in graph if reaches(name, name))
    assert not circular, circular


def test_the_core_never_imports_the_ros_wiring():
    for name, path in modules().items():
        if is_core(name) and name not in FRONT_ENDS:
            wiring = sorted(i for i in imports(path)
                            if not is_core(i) and i.startswith('hyperarm'))
            assert not wiring, f'{name} imports {wiring}'


def test_package_xml_declares_every_third_party_import():
    exec_depends = {d.name for d in parse_package(str(ROOT / 'package.xml')).exec_depends}
    paths = list(modules().values()) + list((ROOT / 'launch').glob('*.py'))
    tops = {i.split('.')[0] for path in paths for i in imports(path)}
    third_party = sorted(t for t in tops - STDLIB if not t.startswith('hyperarm'))
    missing = [t for t in third_party if ROSDEP_KEYS.get(t, t) not in exec_depends]
    assert not missing, f'no exec_depend for {missing}'
