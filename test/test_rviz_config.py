# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The RViz2 config and the launch file's ``rviz`` argument, without ROS.

RViz2 is not installed here, so the config is checked as the YAML that RViz2 loads: the
fixed frame, the backbone display's topic and QoS against :mod:`hyperarm_sim.interface`, and
the view. launch and launch_ros are not installed either (``import launch`` finds only the
package's own ``launch/`` directory), so the launch file is read as Python source.
"""

import ast
import math
from pathlib import Path
import runpy

from hyperarm_sim import interface
import pytest
import setuptools
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'rviz' / 'hyperarm.rviz'
LAUNCH = ROOT / 'launch' / 'hyperarm.launch.py'
PUBLISHED = set(interface.RECORDED_TOPICS)
"""Every topic the package's nodes publish (what the recorder records)."""


@pytest.fixture(scope='module')
def config() -> dict:
    return yaml.safe_load(CONFIG.read_text())


@pytest.fixture(scope='module')
def displays(config) -> list[dict]:
    return config['Visualization Manager']['Displays']


def topic_values(node) -> list[str]:
    """Collect every topic the config names: the values under keys ending in ``Topic``."""
    found = []
    if isinstance(node, dict):
        for key, value in node.items():
            if str(key).endswith('Topic'):
                found.append(value['Value'] if isinstance(value, dict) else value)
            else:
                found.extend(topic_values(value))
    elif isinstance(node, list):
        for item in node:
            found.extend(topic_values(item))
    return found


def rviz_qos(spec: interface.QosSpec) -> dict:
    """Spell a contract QoS as RViz2's QoS profile property saves it."""
    return {'Depth': spec.depth,
            'Durability Policy': 'Transient Local' if spec.transient_local else 'Volatile',
            'History Policy': 'Keep All' if spec.keep_all else 'Keep Last',
            'Reliability Policy': 'Reliable' if spec.reliable else 'Best Effort'}


def test_config_has_the_sections_rviz_loads(config):
    assert {'Panels', 'Visualization Manager', 'Window Geometry'} <= set(config)
    manager = config['Visualization Manager']
    assert {'Displays', 'Global Options', 'Tools', 'Views'} <= set(manager)
    for display in manager['Displays']:
        assert display['Class'].startswith('rviz_default_plugins/')
        assert display['Enabled'] is True and display['Name']
    # RViz2 reads both with mapGetBool into an uninitialised bool: give them.
    assert {'Hide Left Dock', 'Hide Right Dock'} <= set(config['Window Geometry'])


def test_fixed_frame_is_the_base_frame(config):
    assert config['Visualization Manager']['Global Options']['Fixed Frame'] == \
        interface.BASE_FRAME


def test_backbone_marker_display_matches_the_simulator_writer(displays):
    markers = [d for d in displays if d['Class'] == 'rviz_default_plugins/Marker']
    assert len(markers) == 1
    topic = markers[0]['Topic']
    # Relative, as interface.py names it: RViz2 resolves it in its node's namespace.
    assert topic['Value'] == interface.BACKBONE and not topic['Value'].startswith('/')
    # The simulator writes the backbone with EVENT_QOS (hyperarm_sim/ros/sim_writers.py).
    assert {k: topic[k] for k in rviz_qos(interface.EVENT_QOS)} == rviz_qos(interface.EVENT_QOS)


def test_grid_lies_in_the_arm_plane(displays):
    grids = [d for d in displays if d['Class'] == 'rviz_default_plugins/Grid']
    assert len(grids) == 1
    grid = grids[0]
    assert grid['Plane'] == 'XZ' and grid['Reference Frame'] == '<Fixed Frame>'
    assert grid['Cell Size'] * grid['Plane Cell Count'] >= 2.0  # a 1 m arm swings in 2 m


def test_view_looks_along_y_at_the_arm_plane(config):
    view = config['Visualization Manager']['Views']['Current']
    assert view['Class'] == 'rviz_default_plugins/Orbit'
    assert view['Target Frame'] == '<Fixed Frame>'
    # Orbit: the eye sits at focal + distance (cos yaw cos pitch, sin yaw cos pitch, sin pitch).
    yaw, pitch = view['Yaw'], view['Pitch']
    eye = (math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch))
    assert abs(eye[1]) == pytest.approx(1.0, abs=1e-4)
    assert view['Focal Point']['Y'] == 0 and -1.0 <= view['Focal Point']['Z'] <= 0.0


def test_every_topic_is_one_the_package_publishes_relatively_named(config):
    topics = topic_values(config)
    assert topics == [interface.BACKBONE]
    assert set(topics) <= PUBLISHED
    assert all(not t.startswith('/') for t in topics)


def launch_calls(name: str) -> list[ast.Call]:
    tree = ast.parse(LAUNCH.read_text())
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', None) == name]


def keywords(call: ast.Call) -> dict[str, ast.expr]:
    return {kw.arg: kw.value for kw in call.keywords}


def test_launch_declares_rviz_false_by_default():
    declared = {ast.literal_eval(c.args[0]): keywords(c) for c in launch_calls(
        'DeclareLaunchArgument')}
    assert ast.literal_eval(declared['rviz']['default_value']) == 'false'


def test_launch_starts_rviz2_on_the_installed_config_in_the_arm_namespace():
    nodes = {ast.literal_eval(keywords(c)['executable']): keywords(c)
             for c in launch_calls('Node')}
    rviz = nodes['rviz2']
    assert ast.literal_eval(rviz['package']) == 'rviz2'
    # The same namespace expression as the simulator's: the relative topic follows the arm.
    assert ast.dump(rviz['namespace']) == ast.dump(nodes['sim_node']['namespace'])
    assert ast.unparse(rviz['condition']) == "IfCondition(LaunchConfiguration('rviz'))"
    assert ast.unparse(rviz['arguments']) == \
        "['-d', os.path.join(share, 'rviz', '" + CONFIG.name + "')]"
    assert "share = get_package_share_directory('hyperarm')" in LAUNCH.read_text()


def test_setup_installs_the_config_in_share_rviz(monkeypatch):
    captured = {}
    monkeypatch.setattr(setuptools, 'setup', lambda **kwargs: captured.update(kwargs))
    monkeypatch.chdir(ROOT)
    runpy.run_path(str(ROOT / 'setup.py'))
    data_files = dict(captured['data_files'])
    assert 'rviz/' + CONFIG.name in data_files['share/hyperarm/rviz']
