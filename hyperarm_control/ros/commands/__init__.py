# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The terminal commands that talk to a running graph, without ros2cli: play, param and call.

Building each one's argparse parser imports nothing of ROS; running it does.
"""
