"""BLAS thread limits for the solve.

A photo's solve works on small matrices (a few hundred to a few thousand rows: the adjustment's
REML covariances, batched 2 x 2 and 6 x 6 systems of the matcher). For these, BLAS threads cost
more in synchronisation than they gain, and when the cores are busy (another process, or the
workers of ``georeg flight``) OpenBLAS's spinning threads make them far slower: a 300 x 300
Cholesky measured 0.56 s with the default threads on a loaded 2-core machine against 0.012 s
with one (``bench/bench_accuracy.py`` solves ran 2.3x faster). Parallelism belongs a level up,
one photo per process.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

from threadpoolctl import ThreadpoolController

F = TypeVar("F", bound=Callable[..., Any])

__all__ = ["single_threaded_blas"]

_controller: list[ThreadpoolController] = []


def _blas() -> ThreadpoolController:
    # Scanning the loaded libraries costs milliseconds: once per process. The controller
    # limits only the libraries loaded when it scans, and scipy ships its own OpenBLAS beside
    # numpy's: loaded later (the adjustment imports scipy.linalg lazily), it would keep its
    # spinning threads (a 244 x 244 REML step took 165 ms instead of 10 on a busy machine).
    # numba's kernels import scipy.linalg anyway, so loading it here first costs nothing.
    if not _controller:
        import scipy.linalg  # noqa: F401

        _controller.append(ThreadpoolController())
    return _controller[0]


def single_threaded_blas(fn: F) -> F:
    """Run ``fn`` with BLAS limited to one thread (the previous limits are restored after)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _blas().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
