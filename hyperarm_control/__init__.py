# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The control side: PD law (3.3) and certificates, the paper's analysis, records, the CLI."""

import hyperarm_sim  # noqa: F401 (first: it sets the BLAS threads before numpy loads)
