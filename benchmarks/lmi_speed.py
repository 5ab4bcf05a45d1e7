#!/usr/bin/env python
"""Time of one ``hinfsyn_lmi`` call on the axis plants, before and after issue 14, in one run.

Usage::

    python benchmarks/lmi_speed.py [--repeats N] [--out DIR]

Plants: the velocity and position generalized plants of three grid points (first, middle,
last) of ``grids/paper_axis.toml``, as the design workflow builds them (``run.loop_plants``,
after ``minreal``), and the published cases of ``tests/data/external``.  Variants, each
called ``N`` times per plant (median reported):

* ``before``: ``backoff=0, fallback=False, reconstruction="lmi"`` with Clarabel's default
  (QDLDL) factorization -- the route before this change: two stage-1 SDPs, the controller
  from the reconstruction SDP at the optimum;
* ``after, SDP centre``: the default route but with the centring SDP at every level
  (``centring="sdp"``): two stage-1 SDPs, one centring SDP, explicit reconstruction;
* ``after``: the defaults (cheap scaled centre first, faer factorization).

Also the checked SB10FD bisection of the same plant where its assumptions hold.  The
machine may be shared: read the ratios (same run), not the absolute times.
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run  # noqa: E402  (loop_plants: the workflow's generalized plants)

from lpv_hinf.errors import LpvHinfError  # noqa: E402
from lpv_hinf.synthesis.hinf import minimal_plant  # noqa: E402
from lpv_hinf.synthesis.lmi import hinfsyn_lmi  # noqa: E402
from lpv_hinf.synthesis.riccati import hinfsyn_riccati, riccati_violations  # noqa: E402
from lpv_hinf.workflow.gridfile import grid_points, load_grid_file  # noqa: E402

warnings.filterwarnings("ignore")

VARIANTS = {
    "before": {
        "backoff": 0.0,
        "fallback": False,
        "reconstruction": "lmi",
        "solver_options": {"direct_solve_method": "qdldl"},
    },
    "after, SDP centre": {"centring": "sdp"},
    "after": {},
}


def plants() -> list[tuple[str, control.StateSpace, int, int]]:
    out = []
    grid = load_grid_file(run.ROOT / "grids" / "paper_axis.toml")
    pts = dict(grid_points(grid))
    keys = sorted(pts)
    for idx in (keys[0], keys[len(keys) // 2], keys[-1]):
        gps, _ = run.loop_plants(pts[idx], run.DesignOptions())
        for loop, gp in zip(("velocity", "position"), gps):
            out.append((f"paper_axis{list(idx)} {loop}", minimal_plant(gp.sys), gp.ny, gp.nu))
    ext = run.ROOT / "tests" / "data" / "external"
    for name, key, ny, nu in [
        ("slicot_sb10fd.json", None, 2, 2),
        ("sgc97_ex7_h2_hinf.json", "hinf_plant", 1, 1),
        ("sp_mixsyn_siso_ex2_11.json", "generalized_plant_from_control.augw", 1, 1),
    ]:
        d = json.loads((ext / name).read_text())
        if key:
            d = d[key]
        out.append((name.split(".")[0], control.ss(*[np.array(d[k], float) for k in "ABCD"]), ny, nu))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/lmi_speed"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, P, ny, nu in plants():
        row: dict = {"plant": name, "order": int(P.nstates)}
        for v, kw in VARIANTS.items():
            times, status = [], "ok"
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                try:
                    r = hinfsyn_lmi(P, ny, nu, **kw)
                    row[f"{v} gamma/gamma_opt"] = r.gamma / r.gamma_opt
                except LpvHinfError as exc:
                    status = f"raised: {exc}"
                times.append(time.perf_counter() - t0)
            row[v] = float(np.median(times))
            row[f"{v} status"] = status
        if not riccati_violations(P, ny, nu):
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                hinfsyn_riccati(P, ny, nu)
                times.append(time.perf_counter() - t0)
            row["riccati"] = float(np.median(times))
        rows.append(row)
        print(name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    lines = [
        "| plant | order | before [s] | after, SDP centre [s] | after [s] | after / before | "
        "after / Riccati bisection |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ric = r.get("riccati")
        flag = "" if r["before status"] == "ok" else " (raised)"
        vs_ric = "" if ric is None else f"{r['after'] / ric:.1f}"
        lines.append(
            f"| {r['plant']} | {r['order']} | {r['before']:.3f}{flag} | {r['after, SDP centre']:.3f} | "
            f"{r['after']:.3f} | {r['after'] / r['before']:.2f} | "
            f"{vs_ric} |"
        )
    ratio = [r["after"] / r["before"] for r in rows]
    lines.append("")
    lines.append(f"median after / before: {np.median(ratio):.2f} over {len(rows)} plants")
    text = "\n".join(lines) + "\n"
    (args.out / "lmi_speed.json").write_text(json.dumps(rows, indent=1))
    (args.out / "lmi_speed.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
