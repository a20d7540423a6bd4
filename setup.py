# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""ament_python set-up for hyperarm."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'hyperarm'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['hyperarm_sim', 'hyperarm_sim.*',
                                    'hyperarm_control', 'hyperarm_control.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/params', glob('params/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/foxglove', glob('foxglove/*.json')),
        ('share/' + PACKAGE + '/rviz', glob('rviz/*.rviz')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'numba', 'PyYAML', 'matplotlib>=3.11',
                      'tqdm', 'mcap', 'mcap-ros2-support', 'rosbags', 'foxglove-sdk'],
    zip_safe=False,
    maintainer='hyperarm maintainers',
    maintainer_email='hyperarm-maintainers@example.org',
    description='Boundary PD control of a hyper-redundant continuum arm (PDE), for ROS 2 Jazzy.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'hyperarm = hyperarm_control.cli:main',
            'sim_node = hyperarm_sim.ros.sim_node:main',
            'controller_node = hyperarm_control.ros.controller_node:main',
            'recorder_node = hyperarm_control.ros.recorder_node:main',
            'analysis_node = hyperarm_control.ros.analysis_node:main',
            'player_node = hyperarm_control.ros.player_node:main',
            'view_node = hyperarm_control.ros.view_node:main',
        ],
    },
)
