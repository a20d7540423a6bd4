# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Every source file carries the copyright and licence header.

ament_copyright is used when it is installed (a ROS install from apt); it is not on PyPI, so
elsewhere the same rule is checked directly: a copyright line and the SPDX licence tag.
"""

import re

from lint_paths import LINTED, python_files
import pytest

HEADER = re.compile(r'^# Copyright \d{4} hyperarm maintainers\n'
                    r'# SPDX-License-Identifier: Apache-2\.0\n')


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    try:
        from ament_copyright.main import main
    except ImportError:
        missing = [str(p) for p in python_files() if not HEADER.match(p.read_text())]
        assert not missing, 'No copyright header in:\n' + '\n'.join(missing)
    else:
        assert main(argv=LINTED) == 0, 'Found errors'
