#!/usr/bin/env python
"""``lpv-hinf verify`` of one table before and after the verify speed-up, in one run.

    python benchmarks/verify_speed.py TABLE.h5 [--before REF] [--units-only | --commands-only] [--out DIR]

Two measurements, both alternating the two implementations so that a shared
machine slows both alike:

1. **Work units, CPU time** (in this process, one thread): the package at
   ``REF`` (default: the commit before the speed-up) is exported with
   ``git archive`` and imported under the name ``lpv_hinf_before`` beside this
   checkout's ``lpv_hinf``; on a sample of points every verify work unit (grid
   point, mesh point, uncertainty box, PI baselines with their caches cleared)
   runs with one implementation, then the other, point by point.  Per stage:
   the CPU seconds per unit of each and their ratio, and the extrapolation to the
   whole table.  Process CPU time is the steadier number on a loaded machine.
2. **The command, wall time** (unless ``--units-only``): ``python -m
   lpv_hinf.cli verify TABLE --report DIR`` with the default two workers, before,
   after, before, after (``--rounds``), each into a fresh report directory (no
   PI cache); wall time, the CPU time of the process tree, the per-stage times
   of ``verify.json`` and the report (wall time after the checks).  The last
   ``verify.json`` of each is compared with ``benchmarks/verify_compare.py``.

Writes ``DIR/verify_speed.json`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import importlib  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from package_at import export_package, load_alias  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BEFORE_REF = "bff86c6"  # the last commit before the verify speed-up


def _units(table_path: Path, before_pkg: Path, grid_every: int, mesh_every: int, picks: int) -> dict:
    import numpy as np

    np.seterr(all="ignore")
    sys.path.insert(0, str(REPO))
    sys.path.insert(0, str(REPO / "benchmarks"))
    load_alias(before_pkg, "lpv_hinf_before")
    impl = {
        "before": (
            importlib.import_module("lpv_hinf_before.analysis.verify"),
            importlib.import_module("lpv_hinf_before.analysis.baseline"),
        ),
        "after": (
            importlib.import_module("lpv_hinf.analysis.verify"),
            importlib.import_module("lpv_hinf.analysis.baseline"),
        ),
    }
    ctx = {}
    for k, (V, _) in impl.items():
        job = V._Job(str(table_path.resolve()), V._file_stamp(table_path), V.load_config())
        ctx[k] = V._context(job)
    V0 = impl["after"][0]
    grid = V0.grid_point_list(ctx["after"].table)
    mesh = V0.mesh_points(ctx["after"].table, 4)
    n = len(grid)
    pick = [grid[i] for i in np.linspace(0, n - 1, picks).round().astype(int)]
    cont = {}

    def grid_unit(k, pt):
        V = impl[k][0]
        rec, checks = V._grid_unit(ctx[k], pt)
        if isinstance(rec, dict):  # before the typed records (analysis/verify_records.py)
            cont[(k, pt.index)] = (rec["f_ar_hz"], rec.get("continuous_metrics"))
        else:
            cont[(k, pt.index)] = (rec.f_ar_hz, rec.continuous_metrics)
        return rec, checks

    def baseline_unit(k, pt):
        V, B = impl[k]
        V._BASELINE_MEMO.clear()
        B.tune_pi.cache_clear()
        far, cm = cont[(k, pt.index)]
        return V._baseline_unit(ctx[k], (pt, far, cm, {}))

    stages = {
        "grid": (grid[::grid_every], n, grid_unit),
        "mesh": (mesh[::mesh_every], len(mesh), lambda k, pt: impl[k][0]._mesh_unit(ctx[k], pt)),
        "box": (pick, n, lambda k, pt: impl[k][0]._box_unit(ctx[k], pt)),
        "baseline": (pick, n, baseline_unit),
    }
    from verify_compare import differences

    def plain(x):
        """A unit's result as JSON data (checks as dicts) for the comparison."""
        if isinstance(x, (list, tuple)):
            return [plain(v) for v in x]
        if isinstance(x, dict):
            return {str(a): plain(b) for a, b in x.items()}
        if hasattr(x, "as_dict"):
            return plain(x.as_dict())
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, np.ndarray):
            return plain(x.tolist())
        if isinstance(x, (np.floating, np.integer, np.bool_)):
            return plain(x.item())
        return x

    for pt in pick:  # the baselines need the grid records of their points
        for k in impl:
            if (k, pt.index) not in cont:
                grid_unit(k, pt)
    out = {}
    for name, (points, count, unit) in stages.items():
        cpu = {k: [] for k in impl}
        worst = 0.0
        for pt in points:
            got = {}
            for k in impl:
                c0 = time.process_time()
                got[k] = unit(k, pt)
                cpu[k].append(time.process_time() - c0)
            rel = [r for _, r, _, _ in differences(plain(got["before"]), plain(got["after"]))]
            worst = max([worst, *rel])
        row = {
            "sampled": len(points),
            "units": count,
            **{f"{k}_cpu_s_per_unit": float(np.mean(v)) for k, v in cpu.items()},
            "max_relative_difference": worst,
        }
        row["ratio"] = row["before_cpu_s_per_unit"] / row["after_cpu_s_per_unit"]
        row["before_cpu_s_total"] = row["before_cpu_s_per_unit"] * count
        row["after_cpu_s_total"] = row["after_cpu_s_per_unit"] * count
        out[name] = row
        print(
            f"{name:9s} {len(points):3d} of {count:4d} units: before {row['before_cpu_s_per_unit']:.3f} s, "
            f"after {row['after_cpu_s_per_unit']:.3f} s CPU per unit (x{row['ratio']:.2f}); whole table "
            f"{row['before_cpu_s_total']:.0f} -> {row['after_cpu_s_total']:.0f} s CPU; results differ by "
            f"at most {row['max_relative_difference']:.1e} (relative)",
            flush=True,
        )
    return out


def _command(table_path: Path, pythonpath: Path, report: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # run outside the checkout: ``python -m`` puts the working directory first on sys.path,
    # ahead of PYTHONPATH, so a run from the repository root would import this checkout's
    # lpv_hinf for the "before" command too
    proc = subprocess.run(
        [sys.executable, "-m", "lpv_hinf.cli", "verify", str(table_path.resolve()), "--report", str(report)],
        env=env,
        capture_output=True,
        text=True,
        cwd=str(report.parent),
    )
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    which = subprocess.run(
        [sys.executable, "-c", "import lpv_hinf; print(lpv_hinf.__file__)"],
        env=env,
        capture_output=True,
        text=True,
        cwd=str(report.parent),
    ).stdout.strip()
    if not (report / "verify.json").is_file():
        raise SystemExit(f"verify wrote no report (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    doc = json.loads((report / "verify.json").read_text())
    el = doc["elapsed_s"]
    return {
        "exit": proc.returncode,
        "wall_s": wall,
        "cpu_s": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
        "stages_s": el,
        "report_and_startup_s": wall - el["total"],
        "passed": doc["passed"],
        "imported": which,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("table", type=Path)
    ap.add_argument("--before", default=BEFORE_REF, help="git ref of the implementation before")
    ap.add_argument("--rounds", type=int, default=2, help="command runs of each implementation")
    ap.add_argument("--units-only", action="store_true")
    ap.add_argument("--commands-only", action="store_true", help="skip the work-unit measurement")
    ap.add_argument("--grid-every", type=int, default=8)
    ap.add_argument("--mesh-every", type=int, default=30)
    ap.add_argument("--picks", type=int, default=3, help="grid points for the box and baseline units")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    args = ap.parse_args()
    doc: dict = {
        "table": str(args.table),
        "before_ref": args.before,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "loadavg_at_start": os.getloadavg(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before_pkg = export_package(args.before, tmp / "before")
        if not args.commands_only:
            doc["units"] = _units(args.table, before_pkg, args.grid_every, args.mesh_every, args.picks)
        if not args.units_only:
            runs: dict[str, list] = {"before": [], "after": []}
            paths = {"before": before_pkg.parent, "after": REPO}
            for r in range(args.rounds):
                for k in ("before", "after"):
                    rep = tmp / f"report_{k}_{r}"
                    runs[k].append(_command(args.table, paths[k], rep))
                    x = runs[k][-1]
                    print(
                        f"command {k} #{r + 1}: {x['wall_s']:.1f} s wall, {x['cpu_s']:.1f} s CPU; stages "
                        + ", ".join(f"{s} {v:.1f}" for s, v in x["stages_s"].items())
                        + f"; report+startup {x['report_and_startup_s']:.1f} s; imported {x['imported']}",
                        flush=True,
                    )
            doc["command"] = runs
            last = args.rounds - 1
            cmp = subprocess.run(
                [
                    sys.executable,
                    str(REPO / "benchmarks" / "verify_compare.py"),
                    str(tmp / f"report_before_{last}" / "verify.json"),
                    str(tmp / f"report_after_{last}" / "verify.json"),
                ],
                capture_output=True,
                text=True,
            )
            print(cmp.stdout)
            doc["compare"] = {"exit": cmp.returncode, "output": cmp.stdout}
    doc["loadavg_at_end"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "verify_speed.json").write_text(json.dumps(doc, indent=1))
    print(f"load average at the start {doc['loadavg_at_start']}, at the end {doc['loadavg_at_end']}")


if __name__ == "__main__":
    main()
