# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm view``'s ROS-free half: what the Foxglove server serves, and how to start it."""

DEFAULT_HOST = '127.0.0.1'
"""Loopback: only this machine reaches the server unless ``--host`` says otherwise."""
DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""
