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
        client = Client(cluster) if cluster is not None else _connect(Client, scheduler)
        with client:
            yield client
    finally:
        if cluster is not None:
            cluster.close()


#: Seconds to wait for a scheduler to answer: long enough for one across a network, short
#: enough that a wrong address is said within a few seconds, not Dask's default 30.
_CONNECT_TIMEOUT_S = 10


def _connect(client_type: Any, scheduler: str | None) -> Any:
    """A client of the scheduler at ``scheduler``; an address Dask cannot parse (no port,
    a typo) or no scheduler answering there is an :class:`InputError` naming the option and
    the address. Dask's own errors were an internal error ("missing port number in address")
    or named a ``TCPConnector`` object, not the address."""
    addr = str(scheduler)
    try:
        from distributed.comm import parse_address, resolve_address

        resolve_address(addr)  # "host:port" or "tcp://host:port"; raises on a malformed one
        parse_address(addr)
    except (ValueError, TypeError, OSError) as e:
        raise InputError(
            f"--scheduler {addr}: not a scheduler address ({e}); give it as tcp://host:port "
            "(e.g. tcp://127.0.0.1:8786, as `dask scheduler` prints it)"
        ) from None
    try:
        return client_type(addr, timeout=_CONNECT_TIMEOUT_S)
    except Exception as e:  # noqa: BLE001 -- whatever fails in the handshake: no scheduler
        # Refused or silent: OSError, TimeoutError; a service of another protocol on that
        # port answers with bytes Dask misreads (a MemoryError for a length of 3 EiB).
        why = " ".join(str(e).split()).split(": ")[-1] or type(e).__name__
        if not isinstance(e, OSError | TimeoutError):
            why = f"{type(e).__name__}: {why[:80]}; another service on that port?"
        raise InputError(
            f"--scheduler {addr}: no Dask scheduler answers there within "
            f"{_CONNECT_TIMEOUT_S} s ({why}): start one (dask scheduler) or check the host "
            "and port; or run without --scheduler (--workers N starts a local cluster)"
        ) from None
