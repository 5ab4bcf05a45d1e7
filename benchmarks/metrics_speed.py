#!/usr/bin/env python
"""Loop metrics and one paper-grid point, before and after the metrics speed-up, in one run.

Usage::

    python benchmarks/metrics_speed.py [--before REF] [--repeats N] [--rounds K] [--out DIR]

The loops are those that ``family.design_point`` evaluates at the centre (4, 3) of
``grids/paper_axis.toml`` (velocity and position, continuous and discrete), captured
once with this checkout and stored as plain arrays.  ``REF`` (default: the commit
before the speed-up) is exported with ``git archive`` to a temporary directory; one
worker process per implementation then imports its own ``lpv_hinf`` and times

* ``loop_metrics`` on the four captured loops (one call each; median of ``N``),
* one ``family.design_point`` of the grid centre (median of ``N``; the synthesis is
  the same code in both, so the difference is the metrics),

and the workers alternate (before, after, before, ... ``K`` rounds) so that a shared
machine slows both alike.  Read the ratios, not the absolute times.  The metrics of
both implementations are compared field by field (largest relative difference).
Writes ``DIR/metrics_speed.json`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import pickle  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BEFORE_REF = "5f0e86b"  # the last commit before the metrics speed-up
GRID = REPO / "grids" / "paper_axis.toml"
CENTRE = (4, 3)


def _job():
    from lpv_hinf.workflow import family
    from lpv_hinf.workflow.gridfile import grid_points, load_grid_file

    g = load_grid_file(GRID)
    opts = family._options_dict(family.family_options(g))
    pts = dict(grid_points(g))
    return family, (CENTRE, pts[CENTRE].as_dict(), g.specs.as_dict() if g.specs else None, opts)


def capture(path: Path) -> None:
    """Store the loops ``design_point`` evaluates at the grid centre (arrays and keyword arguments)."""
    import numpy as np

    import lpv_hinf.analysis.metrics as M

    family, job = _job()
    seen = []
    orig = M.loop_metrics

    def spy(loop, **kw):
        seen.append((loop, kw))
        return orig(loop, **kw)

    M.loop_metrics = spy
    try:
        family.design_point(job)
    finally:
        M.loop_metrics = orig

    def arrays(S):
        dt = float(S.dt) if S.isdtime(strict=True) else 0.0
        return [np.asarray(S.A), np.asarray(S.B), np.asarray(S.C), np.asarray(S.D), dt]

    path.write_bytes(pickle.dumps([(arrays(lp.sys), arrays(lp.L), lp.outputs, kw) for lp, kw in seen]))


def worker(loops_file: Path, repeats: int) -> dict:
    """Time this interpreter's ``lpv_hinf`` (imported from ``sys.path[0]``)."""
    import control

    import lpv_hinf
    from lpv_hinf.analysis.loops import ClosedLoop
    from lpv_hinf.analysis.metrics import loop_metrics

    rec = pickle.loads(loops_file.read_bytes())
    loops = [(ClosedLoop(control.ss(*s), control.ss(*lf), o), kw) for s, lf, o, kw in rec]
    metrics = [loop_metrics(lp, **kw).as_dict() for lp, kw in loops]  # warm-up and values
    t_lm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for lp, kw in loops:
            loop_metrics(lp, **kw)
        t_lm.append(time.perf_counter() - t0)
    family, job = _job()
    family.design_point(job)  # warm-up (imports, caches)
    t_pt = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        family.design_point(job)
        t_pt.append(time.perf_counter() - t0)
    return {
        "package": str(Path(lpv_hinf.__file__).parent),
        "loop_metrics_s": t_lm,
        "design_point_s": t_pt,
        "metrics": metrics,
    }


def _export(ref: str, dest: Path) -> Path:
    data = subprocess.run(
        ["git", "-C", str(REPO), "archive", ref, "lpv_hinf"], check=True, capture_output=True
    )
    with tarfile.open(fileobj=__import__("io").BytesIO(data.stdout)) as tf:
        tf.extractall(dest, filter="data")
    return dest


def _run_worker(tree: Path, loops_file: Path, repeats: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(
        [sys.executable, __file__, "--worker", str(loops_file), "--repeats", str(repeats)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
        cwd=str(tree),
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _max_rel_diff(a: dict, b: dict) -> dict[str, float]:
    out = {}
    for k, va in a.items():
        vb = b[k]
        if isinstance(va, dict):
            for kk, x in va.items():
                out.update(_max_rel_diff({f"{k}.{kk}": x}, {f"{k}.{kk}": vb[kk]}))
        elif isinstance(va, bool) or va is None or vb is None:
            out[k] = 0.0 if va == vb else math.inf
        elif isinstance(va, float):
            out[k] = abs(va - vb) / max(abs(vb), 1e-300)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default=BEFORE_REF, help="git ref of the implementation before")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--save-loops", type=Path, help="write the captured loops as JSON (test data) and stop")
    args = ap.parse_args()
    if args.save_loops:
        sys.path.insert(0, str(REPO))
        with tempfile.TemporaryDirectory() as tmp:
            capture(Path(tmp) / "loops.pkl")
            rec = pickle.loads((Path(tmp) / "loops.pkl").read_bytes())

        def plain(m):
            return [x.tolist() if hasattr(x, "tolist") else x for x in m]

        doc = {
            "source": "loops of family.design_point at the centre (4, 3) of grids/paper_axis.toml, "
            "captured by: python benchmarks/metrics_speed.py --save-loops <file>",
            "loops": [
                {"sys": plain(s), "L": plain(lf), "outputs": list(o), "kwargs": kw} for s, lf, o, kw in rec
            ],
        }
        args.save_loops.write_text(json.dumps(doc))
        return
    if args.worker:
        print(json.dumps(worker(args.worker, args.repeats)))
        return
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sys.path.insert(0, str(REPO))
        loops_file = tmp / "loops.pkl"
        capture(loops_file)
        before = _export(args.before, tmp / "before")
        runs = {"before": [], "after": []}
        for r in range(args.rounds):
            for name, tree in (("before", before), ("after", REPO)):
                res = _run_worker(tree, loops_file, args.repeats)
                runs[name].append(res)
                print(
                    f"round {r + 1} {name:6s}: loop_metrics x4 {np.median(res['loop_metrics_s']):.3f} s, "
                    f"design_point {np.median(res['design_point_s']):.3f} s",
                    flush=True,
                )
    summary = {}
    for name, rs in runs.items():
        summary[name] = {
            "loop_metrics_median_s": float(np.median([t for r in rs for t in r["loop_metrics_s"]])),
            "design_point_median_s": float(np.median([t for r in rs for t in r["design_point_s"]])),
        }
    diffs = [_max_rel_diff(a, b) for a, b in zip(runs["after"][0]["metrics"], runs["before"][0]["metrics"])]
    worst = {k: max(d.get(k, 0.0) for d in diffs) for k in diffs[0]}
    doc = {
        "before_ref": args.before,
        "repeats": args.repeats,
        "rounds": args.rounds,
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_at_end": os.getloadavg(),
        },
        "summary": summary,
        "ratio_loop_metrics": summary["before"]["loop_metrics_median_s"]
        / summary["after"]["loop_metrics_median_s"],
        "ratio_design_point": summary["before"]["design_point_median_s"]
        / summary["after"]["design_point_median_s"],
        "max_relative_difference_after_vs_before": worst,
        "runs": {
            k: [{kk: vv for kk, vv in r.items() if kk != "metrics"} for r in v] for k, v in runs.items()
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics_speed.json").write_text(json.dumps(doc, indent=1))
    b, a = summary["before"], summary["after"]
    print("\n| | before | after | ratio |\n|---|---|---|---|")
    print(
        f"| loop_metrics, 4 loops of one point [s] | {b['loop_metrics_median_s']:.3f} | "
        f"{a['loop_metrics_median_s']:.3f} | {doc['ratio_loop_metrics']:.1f} |"
    )
    print(
        f"| design_point (4, 3) [s] | {b['design_point_median_s']:.3f} | {a['design_point_median_s']:.3f} | "
        f"{doc['ratio_design_point']:.2f} |"
    )
    big = {k: v for k, v in worst.items() if v > 1e-9}
    print("largest relative differences after vs before (> 1e-9):")
    for k, v in sorted(big.items(), key=lambda kv: -kv[1]):
        print(f"  {k}: {v:.2e}")
    print(f"load average at the end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
