"""A numba cache locator that several copies of the package share.

Under ``NUMBA_CACHE_DIR`` numba files a compiled kernel in a folder named after the absolute
path of its source's folder, so two checkouts or installs of the same package (CI clones, the
Dask workers of a cluster, a virtual environment made anew) never find each other's kernels
and each compiles them again (the tracking kernels ~15 s each).  :class:`PackageCacheLocator`
files the package's kernels by their path inside the package (``sdc_guidance/sim``) instead;
whether a cached kernel is valid stays numba's check of the source stamp (numba 0.68: a hash
of the file's content, joined by :class:`sdc_guidance.jit.CachedJit` with the hash of the
helpers it inlines; older versions stamped the modification time, so that each copy
compiled its own), of its type signature and of numba's version.

Used by naming it first in ``NUMBA_CACHE_LOCATOR_CLASSES`` (read by numba 0.68; versions
that do not know the variable ignore it), followed by numba's own locators for every other
function, with ``NUMBA_CACHE_DIR`` set, both before numba is imported::

    os.environ['NUMBA_CACHE_DIR'] = os.path.expanduser('~/.cache/my-kernels')
    os.environ['NUMBA_CACHE_LOCATOR_CLASSES'] = ','.join((
        'sdc_guidance.kernel_cache.PackageCacheLocator', 'UserProvidedCacheLocator',
        'InTreeCacheLocator', 'UserWideCacheLocator'))

The test sessions do so (test/conftest.py).  Importing this module imports numba.
"""
from __future__ import annotations

import os

try:
    from numba.core.caching import UserProvidedCacheLocator
except ImportError:                      # older numba (0.58.1) names it privately
    from numba.core.caching import _UserProvidedCacheLocator as UserProvidedCacheLocator

#: The package's folder (the parent of this file).
_PACKAGE = os.path.dirname(os.path.abspath(__file__))


class PackageCacheLocator(UserProvidedCacheLocator):
    """``NUMBA_CACHE_DIR``/<the source's folder inside the package>, for the package's own
    source files; None (numba tries its next locator) for any other file or without
    ``NUMBA_CACHE_DIR``."""

    @classmethod
    def get_suitable_cache_subpath(cls, py_file):
        folder = os.path.dirname(os.path.abspath(py_file))
        return os.path.relpath(folder, os.path.dirname(_PACKAGE))

    @classmethod
    def from_function(cls, py_func, py_file):
        if os.path.commonpath([_PACKAGE, os.path.abspath(py_file)]) != _PACKAGE:
            return None
        return super().from_function(py_func, py_file)
