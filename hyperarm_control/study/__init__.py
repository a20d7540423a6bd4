# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The paper's analysis, ROS-free: describing function and Nyquist, the gain map, robustness."""
