"""Executors for :func:`lpv_hinf.workflow.family.run_family`: a local process pool or a dask cluster.

:func:`make_executor` returns a :class:`concurrent.futures.Executor` either way,
so the family code has one code path:

>>> from lpv_hinf.workflow.executors import make_executor           # doctest: +SKIP
>>> with make_executor("dask", address="tcp://scheduler:8786") as ex:  # doctest: +SKIP
...     results = run_family(grid, executor=ex)

* ``kind="process"``: a ``ProcessPoolExecutor`` with ``workers`` processes
  (``spawn`` start method, one BLAS thread per process).
* ``kind="dask"``: the executor of a ``distributed.Client``, connected to
  ``address`` when given (an existing cluster) or else to a new
  ``LocalCluster(workers, threads_per_worker=1, processes=True)``.  Shutting the
  executor down (``with`` block or :meth:`DaskExecutor.shutdown`) closes the
  client and, when it was created here, the cluster.

dask is optional: without it ``make_executor("dask")`` raises
:class:`~lpv_hinf.errors.LpvHinfError` asking to install ``lpv_hinf[dask]``.
The workers of a remote cluster must have the same ``lpv_hinf`` version
installed (docs/benchmarks.md, "Beyond one machine").
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from ..errors import LpvHinfError
from .family import BLAS_ENV, limit_blas_threads

__all__ = ["EXECUTOR_KINDS", "DaskExecutor", "make_executor"]

#: Values accepted for ``kind``.
EXECUTOR_KINDS: tuple[str, ...] = ("process", "dask")


class DaskExecutor(cf.Executor):
    """A ``concurrent.futures`` executor on a dask cluster that owns its client.

    ``submit``/``map`` run on the cluster through ``Client.get_executor()``;
    :meth:`shutdown` closes the client and the cluster created with it (a
    cluster reached by address is left running).

    Attributes
    ----------
    client : distributed.Client
    cluster : distributed.LocalCluster or None
        The local cluster created by :func:`make_executor`, None for a remote one.
    """

    def __init__(self, client: Any, cluster: Any = None) -> None:
        self.client = client
        self.cluster = cluster
        self._executor = client.get_executor(pure=False)
        self._closed = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        """Run ``fn(*args, **kwargs)`` on a worker; returns a ``concurrent.futures.Future``."""
        return self._executor.submit(fn, *args, **kwargs)

    def map(
        self,
        fn: Callable[..., Any],
        *iterables: Iterable[Any],
        timeout: float | None = None,
        chunksize: int = 1,
    ) -> Iterator[Any]:
        """``map(fn, *iterables)`` on the cluster (results in order; ``chunksize`` is ignored)."""
        return self._executor.map(fn, *iterables, timeout=timeout)

    @property
    def n_workers(self) -> int:
        """Number of workers currently connected to the scheduler."""
        return len(self.client.scheduler_info().get("workers", {}))

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop accepting work, then close the client (and the local cluster).

        ``cancel_futures=True`` cancels the pending tasks first; ``wait=True``
        waits for the running ones.
        """
        if self._closed:
            return
        self._closed = True
        try:
            if cancel_futures:
                futures = list(self._executor._futures)
                if futures:
                    self.client.cancel(futures)
            self._executor.shutdown(wait=wait and not cancel_futures)
        finally:
            try:
                self.client.close()
            finally:
                if self.cluster is not None:
                    self.cluster.close()


def make_executor(kind: str = "process", workers: int = 2, address: str | None = None) -> cf.Executor:
    """An executor to pass to :func:`~lpv_hinf.workflow.family.run_family`.

    Parameters
    ----------
    kind : {"process", "dask"}
        A local process pool, or a dask.distributed client's executor.
    workers : int
        Number of worker processes (``"process"``, or the local dask cluster);
        ignored when ``address`` is given (the cluster has its own workers).
    address : str, optional
        ``"dask"`` only: scheduler address of a running cluster, e.g.
        ``"tcp://scheduler:8786"``.  Without it a ``LocalCluster`` with
        ``workers`` single-threaded worker processes is started.

    Returns
    -------
    concurrent.futures.Executor
        Use it as a context manager (or call ``shutdown()``): that closes the
        pool, or the dask client and the local cluster.

    Raises
    ------
    LpvHinfError
        Unknown ``kind``, bad ``workers``, ``address`` with ``kind="process"``, or
        dask not installed.
    """
    if kind not in EXECUTOR_KINDS:
        raise LpvHinfError(f"executor kind must be one of {', '.join(EXECUTOR_KINDS)}, got {kind!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise LpvHinfError(f"workers must be a positive integer, got {workers!r}")
    limit_blas_threads()  # one BLAS thread per process: children (pool, local dask workers) inherit it
    if kind == "process":
        if address is not None:
            raise LpvHinfError("address is only meaningful with kind='dask'")
        return cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    try:
        import distributed
    except ImportError:
        raise LpvHinfError(
            "the dask executor needs dask.distributed: install lpv_hinf[dask] (pip install 'lpv_hinf[dask]')"
        ) from None
    if address is not None:
        try:
            client = distributed.Client(address, timeout="30s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise LpvHinfError(f"cannot connect to the dask scheduler at {address!r}: {exc}") from None
        return DaskExecutor(client)
    cluster = distributed.LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        env={k: "1" for k in BLAS_ENV},
    )
    try:
        client = distributed.Client(cluster)
    except BaseException:
        cluster.close()
        raise
    return DaskExecutor(client, cluster)
