# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The arm PDE: constants, grid, gravity models, the model, steppers and kinematics (ROS-free).

numba keys the cache of a kernel to the bytes of its own file, but the kernels here compile
in kernels of other files (fast_sine into gravity, model and stepper; gravity into model and
stepper; feedback into stepper), and a cache built before a change to one of those would
still be loaded. So every kernel of the package is cached in a directory named by a hash of
all the package's sources, :func:`kernel_cache_dir`: a change to any of them starts a new
cache. It lies under the user's ``NUMBA_CACHE_DIR`` (numba.config.CACHE_DIR) when that is
set, else in the package's __pycache__; the caches of earlier sources stay there until it is
removed.
numba reads numba.config.CACHE_DIR when a kernel is defined, so the modules that define
kernels, ``KERNEL_MODULES``, are imported here with it set, and it is then given back.
"""

import hashlib
import importlib
import os
from pathlib import Path

import numba

KERNEL_MODULES = ('fast_sine', 'feedback', 'gravity', 'model', 'stepper')
"""The modules of this package that define numba kernels."""


def sources_digest(package: Path) -> str:
    """Return a hash of the names and bytes of the Python sources directly in ``package``."""
    digest = hashlib.sha256()
    for path in sorted(package.glob('*.py')):
        source = path.read_bytes()
        digest.update(f'{path.name}\0{len(source)}\0'.encode())
        digest.update(source)
    return digest.hexdigest()[:16]


def kernel_cache_dir(package: Path, user_dir: str) -> Path:
    """
    Return the cache directory of ``package``'s kernels, under ``user_dir`` if it is set.

    Else it is under the package's __pycache__ or, where that cannot be written (a system
    install), under the user's cache directory: were it left to numba, numba would fall back to
    a cache keyed to each file alone.
    """
    if user_dir:
        base = Path(user_dir)
    else:
        base = package / '__pycache__'
        if not os.access(base if base.is_dir() else package, os.W_OK):
            base = Path(os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache') / 'hyperarm'
    return base / f'hyperarm-kernels-{sources_digest(package)}'


def _import_kernel_modules() -> None:
    """Import ``KERNEL_MODULES`` with numba caching their kernels in kernel_cache_dir."""
    user_dir = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = os.fspath(kernel_cache_dir(Path(__file__).parent, user_dir))
    try:
        for name in KERNEL_MODULES:
            importlib.import_module(f'{__name__}.{name}')
    finally:
        numba.config.CACHE_DIR = user_dir


_import_kernel_modules()
