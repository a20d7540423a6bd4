# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Arm model, grid, gravity models and time steppers of the hyperarm PDE (ROS-free)."""
