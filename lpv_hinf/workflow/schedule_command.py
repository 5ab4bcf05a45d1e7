"""``lpv-hinf schedule``: a grid file -> a schedule table, by one of three methods.

* ``gridded`` (default): one H-infinity design per grid point
  (:mod:`lpv_hinf.workflow.family`), in parallel;
* ``polytopic``: one polytopic LPV design on the grid's box
  (:mod:`lpv_hinf.workflow.polytopic_schedule`);
* ``rate-bounded``: one gridded LPV design with a bound on the link inertia's rate
  (:mod:`lpv_hinf.workflow.rate_bounded_schedule`).

This module only dispatches, writes the table and prints the summary; it is the
one place that knows all three.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LpvHinfError
from .family import (
    PointResult,
    build_table,
    family_options,
    grid_crossover_warnings,
    run_family,
    target_report,
)
from .gridfile import GridFile, load_grid_file

__all__ = ["METHODS", "run_schedule"]

#: The values of ``--method``.
METHODS = ("gridded", "polytopic", "rate-bounded")


def run_schedule(
    grid_path: Path,
    output: Path,
    *,
    workers: int = 2,
    method: str = "gridded",
    resume: bool = False,
    allow_failures: bool = False,
    solver: str | None = None,
    executor: cf.Executor | None = None,
    lpv_points: int | None = None,
    rate_bound: float | None = None,
) -> int:
    """``lpv-hinf schedule``: design, write the table, print a summary; returns the exit code.

    0: every point designed and meeting its targets; 1: a point failed or misses a
    target (the table is written first; ``allow_failures`` returns 0).  Bad input
    raises :class:`~lpv_hinf.errors.LpvHinfError` (exit 2 in the command line).
    ``lpv_points`` and ``rate_bound`` are options of ``method="rate-bounded"``.
    """
    from ..implement.table import write_table

    t0 = time.perf_counter()
    if method not in METHODS:
        raise LpvHinfError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if method != "rate-bounded" and (lpv_points is not None or rate_bound is not None):
        raise LpvHinfError("--lpv-points and --rate-bound are options of --method rate-bounded")
    grid = load_grid_file(grid_path)
    if solver:
        grid = dataclasses.replace(grid, solver=solver.upper())
    output = Path(output)
    if method == "polytopic":
        from .polytopic_schedule import run_polytopic

        return run_polytopic(grid, output, workers=workers, allow_failures=allow_failures)
    ckpt = output.with_name(output.name + ".ckpt")
    extra: list[str] = []
    syntheses, provenance = None, None
    if method == "rate-bounded":
        from .rate_bounded_schedule import DEFAULT_LPV_POINTS, design_rate_bounded, point_syntheses

        design = design_rate_bounded(
            grid, points=DEFAULT_LPV_POINTS if lpv_points is None else lpv_points, rate_bound=rate_bound
        )
        grid = design.grid
        print(
            f"implementing the frozen controllers and designing the position loops at the "
            f"{' x '.join(map(str, grid.shape))} LPV grid points ({workers} workers)",
            flush=True,
        )
        syntheses, provenance = point_syntheses(design), design.provenance()
        r = design.result
        extra = [
            f"rate-bounded LPV velocity loop: gamma = {r.gamma:.4g} (gamma_opt {r.gamma_opt:.4g}), "
            f"frozen-point ||T_wz|| <= {r.max_frozen_norm:.4g}; "
            + (
                f"|dJl/dt| <= {design.rate_bound:.6g} kg m^2/s"
                if design.rate_bound is not None
                else "arbitrarily fast variation"
            ),
            *[f"note: {n}" for n in design.notes],
        ]
    else:
        print(
            f"scheduling {grid.name}: {' x '.join(map(str, grid.shape))} points over "
            f"{', '.join(grid.parameter_names)} ({grid.weights} weights, {grid.solver}, {workers} workers)",
            flush=True,
        )
    options = family_options(grid)
    results = run_family(
        grid,
        options=options,
        executor=executor,
        workers=workers,
        checkpoint=ckpt,
        resume=resume,
        velocity_syntheses=syntheses,
    )
    table, info = build_table(grid, results, options=options, provenance_extra=provenance)
    write_table(output, table)
    return _summary(grid, results, info, extra, output, ckpt, t0, allow_failures)


def _summary(
    grid: GridFile,
    results: dict[tuple[int, ...], PointResult],
    info: dict[str, Any],
    extra: list[str],
    output: Path,
    ckpt: Path,
    t0: float,
    allow_failures: bool,
) -> int:
    n = int(np.prod(grid.shape))
    failed = [r for r in results.values() if not r.ok]
    ok = [r for r in results.values() if r.ok]
    g = [r.scalars["velocity/gamma"] for r in ok]
    ts = [(r.scalars["velocity/discrete/link_settling"], r.scalars["f_ar"], r.index) for r in ok]
    print(f"points: {n}, ok: {len(ok)}, failed: {len(failed)}")
    for line in extra:
        print(line)
    if ok:
        worst = max(ts, key=lambda x: x[0] * x[1])
        print(f"velocity gamma range: {min(g):.4g} .. {max(g):.4g}")
        print(
            f"worst link settling (discrete): {worst[0]:.3g} s at {worst[2]} "
            f"= {worst[0] * worst[1]:.2f} / f_ar (target <= 2 / f_ar)"
        )
        j = info["velocity_jump"]
        print(
            f"largest relative coefficient jump between neighbours: velocity {j[0]:.3g} "
            f"at {j[1]} (axis {j[2]}), "
            f"position {info['position_jump'][0]:.3g}"
        )
    for line in info.get("notes", []):
        print(f"note: {line}")
    for line in grid_crossover_warnings(grid, ok):
        print(line, file=sys.stderr)
    lines, below = target_report(grid, ok)
    for line in lines:
        print(line)
    for r in failed[:10]:
        print(f"  failed {r.index}: {r.reason}")
    if len(failed) > 10:
        print(f"  ... and {len(failed) - 10} more failed points")
    print(f"wrote {output} in {time.perf_counter() - t0:.1f} s (checkpoint {ckpt})")
    if (failed or below) and not allow_failures:
        what = []
        if failed:
            what.append(f"{len(failed)} point(s) failed to design")
        if below:
            what.append(f"{len(below)} point(s) miss their targets")
        print(f"exit 1: {' and '.join(what)} (--allow-failures to exit 0)")
        return 1
    return 0
