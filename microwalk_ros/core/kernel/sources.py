"""numba's compile cache, invalidated by a change to any of the kernel's source files.

numba stamps a cached function with its own file only, so a function compiled with code
inlined from another file (the step loop inlines the contact solve, the free motion and
the drive) would load stale machine code after that other file changed. Every function
of this package is stamped instead with a digest of all the files its compiled code can
contain: this package and :mod:`microwalk_ros.core.oscillator`. Import this module before
the others of the package (its ``__init__`` does), since numba picks a function's cache
locator when it is decorated.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from numba.core import caching

KERNEL_DIR = Path(__file__).resolve().parent
SOURCE_FILES = (*sorted(KERNEL_DIR.glob("*.py")), KERNEL_DIR.parent / "oscillator.py")


def sources_digest() -> bytes:
    """A digest of every file the kernel's compiled code comes from (names and contents)."""
    stamps = tuple((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in SOURCE_FILES)
    return _digest(stamps)


@functools.lru_cache(maxsize=8)
def _digest(stamps: tuple) -> bytes:  # keyed by the files' stamps: re-read only when one changed
    h = hashlib.sha256()
    for path, _, _ in stamps:
        h.update(Path(path).name.encode())
        h.update(Path(path).read_bytes())
    return h.digest()


class _PackageStamp:
    """Mixin for numba's cache locators: the package's digest as every function's source stamp."""

    def get_source_stamp(self):
        return sources_digest()


_impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # (private before numba 0.61)
_STAMPED = [type(f"Kernel{base.__name__}", (_PackageStamp, base), {}) for base in _impl._locator_classes]


class KernelSourcesLocator:
    """The cache locator numba would choose for a kernel function, stamped with :func:`sources_digest`."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if Path(py_file).resolve().parent != KERNEL_DIR:
            return None
        for stamped in _STAMPED:
            locator = stamped.from_function(py_func, py_file)
            if locator is not None:
                return locator
        return None


if KernelSourcesLocator not in _impl._locator_classes:
    _impl._locator_classes.insert(0, KernelSourcesLocator)
