# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The ament_python package: what colcon builds and what ``ros2 run`` and launch rely on."""

import ast
import json
import os
from pathlib import Path
import subprocess
import sys

from catkin_pkg.package import parse_package
import pytest

ROOT = Path(__file__).resolve().parents[1]
PRESETS = {'paper_section4.yaml', 'describing_function.yaml', 'stable.yaml', 'gravity.yaml'}


def colcon(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'colcon', '--log-base', str(cwd / 'log'),
                           *args], cwd=cwd, capture_output=True, text=True, timeout=600)


def test_package_xml_is_format_3_ament_python():
    package = parse_package(str(ROOT / 'package.xml'))
    assert package.package_format == 3 and package.name == 'hyperarm'
    assert package.get_build_type() == 'ament_python'
    assert all('@' in m.email and '.' in m.email.split('@')[1] for m in package.maintainers)
    exec_depends = {d.name for d in package.exec_depends}
    assert {'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'visualization_msgs',
            'diagnostic_msgs', 'rosgraph_msgs'} <= exec_depends


@pytest.fixture(scope='module')
def install_tree(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp('colcon')
    listed = colcon('list', '--base-paths', str(ROOT), cwd=work)
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.split() == ['hyperarm', str(ROOT), '(ros.ament_python)']
    built = colcon('build', '--base-paths', str(ROOT), '--build-base', str(work / 'build'),
                   '--install-base', str(work / 'install'), cwd=work)
    assert built.returncode == 0, built.stdout + built.stderr
    return work / 'install'


@pytest.mark.parametrize('name', ['hyperarm', 'sim_node', 'controller_node', 'recorder_node',
                                  'analysis_node', 'view_node', 'player_node'])
def test_colcon_installs_executables_where_ros2_run_looks(install_tree, name):
    exe = install_tree / 'hyperarm' / 'lib' / 'hyperarm' / name
    assert exe.is_file() and os.access(exe, os.X_OK)


def test_installed_node_executable_starts_and_validates(install_tree):
    """Run what ``ros2 run hyperarm sim_node --ros-args -p dt:=1.0`` runs: a clear refusal."""
    exe = install_tree / 'hyperarm' / 'lib' / 'hyperarm' / 'sim_node'
    proc = subprocess.run([str(exe), '--ros-args', '-p', 'dt:=1.0'], capture_output=True,
                          text=True, timeout=120,
                          env={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith('hyperarm_sim: error: dt: must be below the CFL')


def test_launch_file_is_installed_and_starts_both_nodes(install_tree):
    """Check the launch file: launch is not on PyPI, so its structure and executables."""
    launch = install_tree / 'hyperarm' / 'share' / 'hyperarm' / 'launch' / 'hyperarm.launch.py'
    tree = ast.parse(launch.read_text())
    functions = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    nodes = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', None) == 'Node']
    started = [{kw.arg: kw.value.value for kw in n.keywords
                if kw.arg in ('package', 'executable') and isinstance(kw.value, ast.Constant)}
               for n in nodes]
    ours = {n['executable'] for n in started if n.get('package') == 'hyperarm'}
    assert ours == {'sim_node', 'controller_node', 'recorder_node'}
    assert [n for n in started if n.get('package') != 'hyperarm'] == [
        {'package': 'rviz2', 'executable': 'rviz2'}]  # only with rviz:=true
    for exe in ours:
        assert (install_tree / 'hyperarm' / 'lib' / 'hyperarm' / exe).is_file()


def test_colcon_installs_params_and_the_ament_index_marker(install_tree):
    share = install_tree / 'hyperarm' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'hyperarm').is_file()
    assert (share / 'hyperarm' / 'package.xml').is_file()
    assert PRESETS <= {p.name for p in (share / 'hyperarm' / 'params').glob('*.yaml')}


def test_installed_cli_finds_presets_through_the_ament_index(install_tree, tmp_path):
    exe = install_tree / 'hyperarm' / 'lib' / 'hyperarm' / 'hyperarm'
    script = f'source {install_tree}/setup.bash && cd {tmp_path} && {exe} certify stable --json'
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    env['PATH'] = f'{Path(sys.executable).parent}:{env["PATH"]}'
    proc = subprocess.run(['bash', '-c', script], capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['stable'] is True


def test_installed_cli_writes_the_installed_foxglove_layout(install_tree, tmp_path):
    layout = install_tree / 'hyperarm' / 'share' / 'hyperarm' / 'foxglove' / 'hyperarm_layout.json'
    assert json.loads(layout.read_text()) == json.loads(
        (ROOT / 'foxglove' / 'hyperarm_layout.json').read_text())
    exe = install_tree / 'hyperarm' / 'lib' / 'hyperarm' / 'hyperarm'
    script = (f'source {install_tree}/setup.bash && cd {tmp_path} && '
              f'{exe} view --namespace /arm1 --layout-out arm1.json')
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    env['PATH'] = f'{Path(sys.executable).parent}:{env["PATH"]}'
    proc = subprocess.run(['bash', '-c', script], capture_output=True, text=True, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    written = json.loads((tmp_path / 'arm1.json').read_text())
    assert written['configById']['DiagnosticSummary!hyperarm']['topicToRender'] == \
        '/arm1/diagnostics'
