"""One Dask client for the runs that spread work over workers (:mod:`georeg.flight`,
:mod:`georeg.regress`): a local cluster of single-threaded workers, or an existing scheduler.

Dask is optional (``georeg[dask]``); this module is the one place that imports it for a run and
says how to install it, and that closes the local cluster it started whatever happens.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from .errors import InputError


@contextmanager
def dask_client(workers: int, scheduler: str | None, processes: bool) -> Iterator[Any]:
    """A ``dask.distributed.Client``: of a local cluster of ``workers`` single-threaded workers
    (processes or threads), or of the scheduler at ``scheduler`` (then ``workers`` is ignored).

    Raises
    ------
    InputError
        Dask is not installed.
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise InputError(
            "running on several workers or a scheduler needs Dask: pip install georeg[dask] "
            "(or run with --workers 1)"
        ) from None
    cluster = None
    if scheduler is None:
        # One thread per worker: parallelism is one task per worker (BLAS is limited likewise).
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=processes,
            dashboard_address=None,
        )
    try:
        with Client(cluster if cluster is not None else scheduler) as client:
            yield client
    finally:
        if cluster is not None:
            cluster.close()
