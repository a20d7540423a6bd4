# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""ROS 2 wiring of the controller, the recorder, the live analysis and the demo."""
