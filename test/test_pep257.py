# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""ament_pep257 over the package."""

from ament_pep257.main import main
from lint_paths import LINTED
import pytest


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=LINTED)
    assert rc == 0, 'Found code style errors / warnings'
