# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The desired shape q_d(s) = amplitude cos(wavenumber s) of Section 4.

Defined in :mod:`hyperarm_sim.config.settings`, with the parameter schema that is generated from
it; the same A cos(k s) (:class:`~hyperarm_sim.config.settings.CosineShape`) is the initial shape.
"""

from hyperarm_sim.config.settings import DesiredShape

__all__ = ['DesiredShape']
