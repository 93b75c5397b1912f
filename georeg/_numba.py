"""The one numba decorator of georeg's kernels (``georeg/*/_kernels.py``), and their lighter
loading from numba's disk cache.

Every kernel is compiled with the same options: cached on disk (``cache=True``; where, and how
a cold cache is announced: :mod:`georeg._jit`), IEEE semantics (no fastmath), numpy's error
model, and the GIL released.

Before loading a cached kernel, numba refreshes its CPU target. At a process's first load that
imports every lowering registry numba has, about 0.2 s of a warm ``georeg solve``, yet only
compiling uses them: a cached kernel's machine code needs numba's runtime (NRT) initialised,
nothing more. So the kernels' caches load with the runtime initialised, and refresh the
target only when the cache misses and numba is about to compile. This reaches into numba
internals (``Dispatcher._cache``, ``Cache._load_overload``); where they are not as expected,
numba's own loading is kept.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba as nb

__all__ = ["kernel"]

F = TypeVar("F", bound=Callable[..., Any])

_njit = nb.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)


def kernel(fn: F) -> F:
    """``fn`` compiled by numba with georeg's kernel options, its disk cache loaded lightly."""
    disp: Any = _njit(fn)
    _load_lightly(disp)
    return disp


def _load_lightly(disp: Any) -> None:
    cache: Any = getattr(disp, "_cache", None)
    load = getattr(cache, "_load_overload", None)
    guard = getattr(cache, "_guard_against_spurious_io_errors", None)
    if load is None or guard is None or not callable(getattr(cache, "load_overload", None)):
        return
    try:
        from numba.core.runtime import rtsys
    except ImportError:
        return

    def load_overload(sig: Any, target_context: Any) -> Any:
        rtsys.initialize(target_context)
        got = None
        with guard():  # as numba's: an I/O error reads as a miss
            got = load(sig, target_context)
        if got is None:
            target_context.refresh()  # numba compiles next, which needs the registries
        return got

    cache.load_overload = load_overload
