# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Output functional, PD law (3.3), gain conditions and stability certificates (ROS-free)."""
