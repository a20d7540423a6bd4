# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 wiring of the simulator: the node, its loop thread and what every node shares."""
