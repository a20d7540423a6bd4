# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Arm model, grid, gravity models and time steppers of the hyperarm PDE (ROS-free)."""

import os

# Before numpy loads OpenBLAS. The arm's matrices have two rows per grid node: BLAS worker
# threads cost more than they save on them, and on a small machine they spin against the
# nodes' 1 kHz loops and against each other. A user who sets a thread count keeps it.
if not any(name in os.environ for name in ('OPENBLAS_NUM_THREADS', 'GOTO_NUM_THREADS',
                                           'OMP_NUM_THREADS')):
    os.environ['OPENBLAS_NUM_THREADS'] = '1'
