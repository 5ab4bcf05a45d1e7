"""CPU time of one work unit of every ``lpv-hinf verify`` phase, on a sample of a table's points.

Run it once with the code to measure on ``PYTHONPATH`` (e.g. an old checkout for
"before", the current tree for "after"); it uses only functions that both have
(point_metrics, continuous_metrics, gamma_recheck, delay_check, box_search,
baseline_at, robust_baseline_at, moving_parameter), so the two runs time the
same work on the same points.  Process CPU time is reported besides the wall
time: on a machine shared with other jobs it is the steadier of the two.

    PYTHONPATH=<tree> python benchmarks/verify_phases.py TABLE.h5 --out results.json

Per phase: seconds per unit (mean over the sample) and the extrapolation to the
whole table (units x mean); ``total_cpu_s`` sums the phases (what one process
would need; two workers need about half of it plus the parallel overhead).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--grid-every", type=int, default=8, help="time every N-th grid point")
    ap.add_argument("--mesh-every", type=int, default=60, help="time every N-th mesh point")
    ap.add_argument("--box-points", type=int, default=4)
    ap.add_argument("--baseline-points", type=int, default=4)
    args = ap.parse_args()

    import numpy as _np

    from lpv_hinf.analysis import baseline as B
    from lpv_hinf.analysis import verify as V
    from lpv_hinf.implement.scheduler import Schedule
    from lpv_hinf.implement.table import read_table

    _np.seterr(all="ignore")
    table = read_table(args.table)
    sched = Schedule.from_table(table, validate=False)
    plant = V.PlantModel(table)
    Ts = table.sample_time
    cfg = V.load_config()
    grid = V.grid_point_list(table)
    mesh = V.mesh_points(table, 4)
    res: dict = {"table": str(args.table), "phases": {}}

    def phase(name: str, points: list, count: int, unit) -> None:
        cpu, wall = [], []
        for p in points:
            _, c, w = _timed(lambda p=p: unit(p))
            cpu.append(c)
            wall.append(w)
        res["phases"][name] = {
            "sampled": len(points),
            "units": count,
            "cpu_s_per_unit": float(np.mean(cpu)),
            "wall_s_per_unit": float(np.mean(wall)),
            "cpu_s_total": float(np.mean(cpu)) * count,
        }
        print(
            f"{name:10s} {len(points):3d} of {count:4d}: {np.mean(cpu):7.3f} s CPU / unit "
            f"({np.mean(wall):7.3f} s wall) -> {np.mean(cpu) * count:7.1f} s CPU",
            flush=True,
        )

    def grid_unit(pt):
        axis = plant.at_index(pt.index)
        Cv, Cp = V._controllers(sched, pt.params)
        V.point_metrics(axis, Cv, Cp, Ts)
        V.loop_radius(axis, Cv, Cp, Ts)
        Kv, Kp = (V.continuous_controller(table, lp, pt.index) for lp in V._LOOPS)
        V.continuous_metrics(axis, Kv, Kp, nyquist=math.pi / Ts)
        V.gamma_recheck(table, pt.index, V._LOOPS)
        V.delay_check(axis, Cv, Cp, Ts)

    def mesh_unit(pt):
        axis = plant.at(pt.params)
        Cv, Cp = V._controllers(sched, pt.params)
        V.point_metrics(axis, Cv, Cp, Ts)
        V.loop_radius(axis, Cv, Cp, Ts)

    def box_unit(pt):
        Cv, Cp = V._controllers(sched, pt.params)
        V.box_search(plant.at_index(pt.index), Cv, Cp, Ts, cfg.box)

    def baseline_unit(pt):
        axis = plant.at_index(pt.index)
        V._BASELINE_MEMO.clear()
        if hasattr(B.tune_pi, "cache_clear"):
            B.tune_pi.cache_clear()
        gains, Cv, Cp = V.baseline_at(axis, Ts, V.table_specs(table))
        V.point_metrics(axis, Cv, Cp, Ts)
        Kv, Kp = (V.continuous_controller(table, lp, pt.index) for lp in V._LOOPS)
        hv = V.continuous_metrics(axis, Kv, Kp, nyquist=math.pi / Ts)["velocity"]
        _, Crv = V.robust_baseline_at(axis, Ts, hv)
        V.point_metrics(axis, Crv, Cp, Ts)

    n = len(grid)
    phase("grid", grid[:: args.grid_every], n, grid_unit)
    phase("mesh", mesh[:: args.mesh_every], len(mesh), mesh_unit)
    pick = lambda k: [grid[i] for i in np.linspace(0, n - 1, k).round().astype(int)]  # noqa: E731
    phase("box", pick(args.box_points), n, box_unit)
    phase("baseline", pick(args.baseline_points), n, baseline_unit)
    phase("moving", [None], 1, lambda _: V.moving_parameter(sched, plant, cfg.moving, progress=False))
    res["total_cpu_s"] = sum(p["cpu_s_total"] for p in res["phases"].values())
    print(f"total {res['total_cpu_s']:.1f} s CPU (one process)")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
