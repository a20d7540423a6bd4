# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Configuration: typed parameter dataclasses, the ROS parameter schema built from them, and presets.

:mod:`.typed` declares a parameter as a field of a frozen dataclass; :mod:`.settings` holds the
dataclasses of the grid, the shapes, the gains and the nodes; :mod:`.params` turns them into
the schema the nodes declare and reads params files; :mod:`.params_doc` writes
docs/PARAMETERS.md from them.
"""
