# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The simulator's loop logic: free run, lockstep, watchdog and their books (ROS-free)."""
