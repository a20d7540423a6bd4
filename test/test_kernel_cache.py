# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The physics kernels' numba cache: one directory per version of the package's sources."""

import importlib
import os
from pathlib import Path
import pkgutil
import shutil
import subprocess
import sys

import hyperarm_sim.physics as physics
from hyperarm_sim.physics import kernel_cache_dir, KERNEL_MODULES
from numba.extending import is_jitted

PACKAGE = Path(physics.__file__).parent
ROOT = PACKAGE.parents[1]


def test_the_cache_directory_changes_with_the_bytes_of_every_physics_source(tmp_path):
    package = tmp_path / 'physics'
    shutil.copytree(PACKAGE, package, ignore=shutil.ignore_patterns('__pycache__'))
    first = kernel_cache_dir(package, '')
    assert first.parent == package / '__pycache__'
    sources = sorted(package.glob('*.py'))
    assert {f'{name}.py' for name in KERNEL_MODULES} < {path.name for path in sources}
    for path in sources:
        source = path.read_bytes()
        path.write_bytes(source + b'\n')
        assert kernel_cache_dir(package, '') != first, path.name
        path.write_bytes(source)  # the same bytes, a new modification time
        assert kernel_cache_dir(package, '') == first, path.name


def test_a_users_numba_cache_dir_holds_the_hashed_directory():
    assert kernel_cache_dir(PACKAGE, '/some/cache').parent == Path('/some/cache')
    assert kernel_cache_dir(PACKAGE, '/some/cache').name == kernel_cache_dir(PACKAGE, '').name


def test_every_module_that_defines_kernels_is_imported_with_the_cache_set():
    """The list must be whole: numba fixes a kernel's cache directory where it is defined."""
    for module in pkgutil.iter_modules(physics.__path__):
        name = f'{physics.__name__}.{module.name}'
        objects = vars(importlib.import_module(name)).values()
        defines = any(is_jitted(f) and f.py_func.__module__ == name for f in objects)
        assert defines == (module.name in KERNEL_MODULES), name


KERNEL = """
import numba
from hyperarm_sim.physics.fast_sine import core_excess
core_excess(2.0)
print(numba.config.CACHE_DIR)
"""


def test_the_kernels_are_cached_under_the_users_numba_cache_dir(tmp_path):
    env = {**os.environ, 'NUMBA_CACHE_DIR': str(tmp_path)}
    run = subprocess.run([sys.executable, '-c', KERNEL], env=env, capture_output=True,
                         text=True, check=True, timeout=120, cwd=ROOT)
    assert run.stdout.strip() == str(tmp_path)  # given back once the kernels are defined
    hashed = kernel_cache_dir(PACKAGE, str(tmp_path))
    assert [path.name for path in tmp_path.iterdir()] == [hashed.name]
    assert list(hashed.rglob('fast_sine.core_excess-*.nbi'))
