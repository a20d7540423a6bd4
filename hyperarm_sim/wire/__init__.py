# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Serialised (CDR) message layouts, read and written in place with numpy (ROS-free)."""
