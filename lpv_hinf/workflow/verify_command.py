"""``lpv-hinf verify``: run the checks on a table, print the summary, write the report.

The checks live in :mod:`lpv_hinf.analysis.verify` and the report in
:mod:`lpv_hinf.analysis.report`; this thin shell joins them (and keeps the PI baselines
of a previous run of the same report directory), so neither of the two imports the other.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..analysis.report import summary_text, write_report
from ..analysis.verify import load_config, verify_table
from ..errors import LpvHinfError
from ..jsonfile import read_json, write_json

__all__ = ["run_verify"]


def run_verify(
    table_path: str | os.PathLike[str],
    *,
    refine: int = 4,
    report: str | os.PathLike[str] | None = None,
    config: str | os.PathLike[str] | None = None,
    quick: bool = False,
    executor: Any = None,
) -> int:
    """``lpv-hinf verify``: run :func:`verify_table`, print the summary, write the report.

    ``executor`` (a ``concurrent.futures.Executor``, made by the command line from
    ``--workers`` / ``--dask``) runs the points in parallel; None runs them here.

    Returns
    -------
    int
        0 when every check passes, 1 when any fails.

    Raises
    ------
    LpvHinfError
        Bad input (the command line turns it into exit code 2): an unreadable or
        invalid table, a bad config file, ``refine < 1``, a report path that is a file.
    """
    cfg = load_config(config)
    rdir = None
    cache: dict[str, Any] | None = None
    if report is not None:
        rdir = Path(report)
        if rdir.exists() and not rdir.is_dir():
            raise LpvHinfError(f"--report {rdir}: exists and is not a directory")
        cache_path = rdir / "baseline_cache.json"
        cache = {}
        if cache_path.is_file():
            try:
                cache = read_json(cache_path, "baseline cache")
            except LpvHinfError:
                cache = {}  # a damaged cache is only recomputed
            if not isinstance(cache, dict):
                cache = {}
    result = verify_table(
        table_path, refine=refine, config=cfg, quick=quick, baseline_cache=cache, executor=executor
    )
    print(summary_text(result))
    if rdir is not None:
        paths = write_report(result, rdir, executor=executor)
        if cache:
            write_json(rdir / "baseline_cache.json", cache)
        print(f"report: {paths['html']} (JSON {paths['json']}, {len(paths['figures'])} figures)")
    return 0 if result.passed else 1
