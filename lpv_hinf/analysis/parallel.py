"""Work units mapped over a ``concurrent.futures`` executor, results in the units' order.

Verification (:func:`lpv_hinf.analysis.verify.verify_table`) runs its grid points,
mesh points, boxes and baselines through :func:`map_in_order`: on an executor (a
process pool or a dask client's executor, made by the caller) or in the calling
process.  Items go out in chunks (fewer round trips for long lists); the progress
bar advances as chunks finish, in any order; the results come back in the order of
the items, so a parallel run returns exactly what a sequential one does when each
unit is a function of its item alone.
"""

from __future__ import annotations

import concurrent.futures as cf
import sys
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["chunk_size", "collect", "map_in_order"]


def chunk_size(n: int) -> int:
    """Items per task: one for short lists, up to eight for long ones (about 64 tasks or more)."""
    return max(1, min(8, n // 64))


def _bar(total: int, desc: str, unit: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr)


def map_in_order(
    run_chunk: Callable[[list[Any]], list[Any]],
    items: Sequence[Any],
    *,
    executor: cf.Executor | None = None,
    desc: str = "",
    progress: bool = False,
    unit: str = "pt",
) -> list[Any]:
    """``run_chunk`` over chunks of ``items``, flattened in the order of ``items``.

    Parameters
    ----------
    run_chunk : callable
        Maps a list of items to the list of their results (picklable when an
        executor runs it in other processes: a module-level function or a
        ``functools.partial`` of one).
    items : sequence
    executor : concurrent.futures.Executor, optional
        None: one item after the other in this process.
    desc, progress, unit
        The tqdm progress bar (on stderr) and whether to show it.

    Raises
    ------
    Exception
        Whatever a unit raised (the remaining tasks are cancelled).
    """
    items = list(items)
    if not items:
        return []
    bar = _bar(len(items), desc, unit, progress)
    try:
        if executor is None:
            out: list[Any] = []
            for item in items:
                out += run_chunk([item])
                if bar is not None:
                    bar.update(1)
            return out
        size = chunk_size(len(items))
        chunks = [items[i : i + size] for i in range(0, len(items), size)]
        futures = {executor.submit(run_chunk, chunk): i for i, chunk in enumerate(chunks)}
        done: dict[int, list[Any]] = {}
        try:
            for fut in cf.as_completed(futures):
                i = futures[fut]
                done[i] = fut.result()
                if bar is not None:
                    bar.update(len(chunks[i]))
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
        return [r for i in range(len(chunks)) for r in done[i]]
    finally:
        if bar is not None:
            bar.close()


def collect(
    futures: Sequence[cf.Future], *, desc: str = "", progress: bool = False, unit: str = "pt"
) -> list[Any]:
    """The results of futures that each return a list, concatenated in the futures' order."""
    bar = _bar(len(futures), desc, unit, progress)
    try:
        out: list[Any] = []
        for fut in futures:
            out += fut.result()
            if bar is not None:
                bar.update(1)
        return out
    finally:
        if bar is not None:
            bar.close()
