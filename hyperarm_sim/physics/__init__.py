# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The arm PDE: constants, grid, gravity models, the model, steppers and kinematics (ROS-free)."""
