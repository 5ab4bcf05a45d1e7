#!/usr/bin/env python
"""Loop metrics and one paper-grid point, before and after the metrics speed-up, in one run.

Usage::

    python benchmarks/metrics_speed.py [--before REF] [--repeats N] [--out DIR]
    python benchmarks/metrics_speed.py --save-loops tests/data/paper_point_loops.json

The loops are those that ``family.design_point`` evaluates at the centre (4, 3) of
``grids/paper_axis.toml`` (velocity and position, continuous and discrete), captured
once with this checkout.  ``REF`` (default: the commit before the speed-up) is
exported with ``git archive`` and imported in the same process under the name
``lpv_hinf_before`` (the package's own imports are relative).  Each repeat then times,
alternating the two implementations call by call so that a shared machine slows both
alike,

* ``loop_metrics`` on the four captured loops (one call each),
* one ``family.design_point`` of the grid centre (the synthesis is the same code in
  both, so the difference is the metrics),

and the medians over ``N`` repeats are reported.  Read the ratios, not the absolute
times.  The metrics of both implementations are compared field by field (largest
relative difference).  Writes ``DIR/metrics_speed.json`` (default
``benchmarks/results``).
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
import pickle  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from package_at import export_package, load_alias  # noqa: E402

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


def measure(before_pkg: Path, loops_file: Path, repeats: int) -> dict:
    """Alternate the two implementations call by call (before, after, before, ...) in this process."""
    import control

    import lpv_hinf.analysis.metrics as new_metrics
    import lpv_hinf.workflow.family as new_family
    from lpv_hinf.analysis.loops import ClosedLoop

    load_alias(before_pkg, "lpv_hinf_before")
    old_metrics = importlib.import_module("lpv_hinf_before.analysis.metrics")
    old_family = importlib.import_module("lpv_hinf_before.workflow.family")
    old_loops = importlib.import_module("lpv_hinf_before.analysis.loops")
    rec = pickle.loads(loops_file.read_bytes())
    impl = {
        "before": (old_metrics, old_family, old_loops.ClosedLoop),
        "after": (new_metrics, new_family, ClosedLoop),
    }
    loops = {
        k: [(CL(control.ss(*s), control.ss(*lf), o), kw) for s, lf, o, kw in rec]
        for k, (_, _, CL) in impl.items()
    }
    values = {k: [m.loop_metrics(lp, **kw).as_dict() for lp, kw in loops[k]] for k, (m, _, _) in impl.items()}
    _, job = _job()
    for _, fam, _ in impl.values():
        fam.design_point(job)  # warm-up (imports, caches)
    t_lm = {k: [] for k in impl}
    t_pt = {k: [] for k in impl}
    for r in range(repeats):
        for k, (m, _, _) in impl.items():
            t0 = time.perf_counter()
            for lp, kw in loops[k]:
                m.loop_metrics(lp, **kw)
            t_lm[k].append(time.perf_counter() - t0)
        for k, (_, fam, _) in impl.items():
            t0 = time.perf_counter()
            fam.design_point(job)
            t_pt[k].append(time.perf_counter() - t0)
        print(
            f"repeat {r + 1}: loop_metrics before {t_lm['before'][-1]:.3f} s "
            f"after {t_lm['after'][-1]:.3f} s; "
            f"design_point before {t_pt['before'][-1]:.3f} s after {t_pt['after'][-1]:.3f} s",
            flush=True,
        )
    return {
        "loop_metrics_s": t_lm,
        "design_point_s": t_pt,
        "metrics": values,
        "packages": {k: str(Path(m.__file__).parents[1]) for k, (m, _, _) in impl.items()},
    }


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
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results")
    ap.add_argument("--save-loops", type=Path, help="write the captured loops as JSON (test data) and stop")
    args = ap.parse_args()
    sys.path.insert(0, str(REPO))
    if args.save_loops:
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
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        loops_file = tmp / "loops.pkl"
        capture(loops_file)
        res = measure(export_package(args.before, tmp / "before"), loops_file, args.repeats)
    summary = {
        k: {
            "loop_metrics_median_s": float(np.median(res["loop_metrics_s"][k])),
            "design_point_median_s": float(np.median(res["design_point_s"][k])),
        }
        for k in ("before", "after")
    }
    diffs = [_max_rel_diff(a, b) for a, b in zip(res["metrics"]["after"], res["metrics"]["before"])]
    worst = {k: max(d.get(k, 0.0) for d in diffs) for k in diffs[0]}
    b, a = summary["before"], summary["after"]
    doc = {
        "before_ref": args.before,
        "repeats": args.repeats,
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "loadavg_at_end": os.getloadavg(),
        },
        "summary": summary,
        "ratio_loop_metrics": b["loop_metrics_median_s"] / a["loop_metrics_median_s"],
        "ratio_design_point": b["design_point_median_s"] / a["design_point_median_s"],
        "max_relative_difference_after_vs_before": worst,
        "times_s": {"loop_metrics": res["loop_metrics_s"], "design_point": res["design_point_s"]},
        "packages": res["packages"],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics_speed.json").write_text(json.dumps(doc, indent=1))
    print("\n| | before | after | ratio |\n|---|---|---|---|")
    print(
        f"| loop_metrics, the 4 loops of one point [s] | {b['loop_metrics_median_s']:.3f} | "
        f"{a['loop_metrics_median_s']:.3f} | {doc['ratio_loop_metrics']:.1f} |"
    )
    print(
        f"| design_point (4, 3) [s] | {b['design_point_median_s']:.3f} | {a['design_point_median_s']:.3f} | "
        f"{doc['ratio_design_point']:.2f} |"
    )
    print("largest relative differences after vs before (> 1e-9):")
    for k, v in sorted(worst.items(), key=lambda kv: -kv[1]):
        if v > 1e-9:
            print(f"  {k}: {v:.2e}")
    print(f"packages: {res['packages']}; load average at the end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
