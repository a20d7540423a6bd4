# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Bags: the MCAP writer and reader, run analysis and figures (ROS-free)."""
