# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The records' errors, each a one-line reason for the user.

Apart from the modules that raise them, so that a command that only catches them (the CLI's
``main``) does not import the reader, the writer and the analysis, and with them mcap,
rosbags and scipy's linalg and optimize.
"""


class BagReadError(RuntimeError):
    """The bag cannot be read or holds no run; the message says why, in one line."""


class BagWriteError(RuntimeError):
    """A bag cannot be written; the message says why."""


class AnalysisError(ValueError):
    """The run cannot be analysed; the message says why, in one line."""
