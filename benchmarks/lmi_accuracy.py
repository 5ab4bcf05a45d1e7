#!/usr/bin/env python
"""Accuracy of the LMI optimum on the axis plants against the checked Riccati bisection.

Usage::

    python benchmarks/lmi_accuracy.py [--out DIR]

For three grid points (first, middle, last) of ``grids/paper_axis.toml``,
``grids/stiff_axis.toml`` and ``grids/arm6_axis1.toml`` it builds the velocity and
position generalized plants exactly as the design workflow does (``benchmarks/run.py``'s
``loop_plants``, after ``minreal``) and reports, for the stage-1 SDP (min gamma over the
projected LMIs, Clarabel):

* the solver status and ``gamma_opt / gamma_riccati - 1`` in the first coordinates
  (TB01ID balancing) and after each of two rebalancing steps (coordinates where ``R = S``
  diagonal);
* the same with tight Clarabel tolerances (gap and feasibility 1e-11, 400 iterations);
* whether the centred fixed-level problem is feasible (margin ``t > 0``) at
  ``gamma_riccati (1 + 1e-3)`` -- i.e. whether the LMIs can certify a level within 0.1 %;
* ``lmi_gamma`` as the workflow calls it, and with ``polish=True`` (one more stage-1 solve
  by CVXOPT in the best coordinates): deviation and wall time.

The reference is :func:`lpv_hinf.synthesis.riccati.hinfsyn_riccati` (SB10FD bisection to
1e-7, every accepted level checked by an independent closed-loop norm).  Writes
``DIR/lmi_accuracy.json`` and prints a Markdown table.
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

from lpv_hinf.synthesis import lmi  # noqa: E402
from lpv_hinf.synthesis.genplant import partition  # noqa: E402
from lpv_hinf.synthesis.hinf import minimal_plant  # noqa: E402
from lpv_hinf.synthesis.riccati import hinfsyn_riccati, riccati_violations  # noqa: E402
from lpv_hinf.synthesis.scaling import balancing_transform, scale_plant  # noqa: E402
from lpv_hinf.workflow.gridfile import grid_points, load_grid_file  # noqa: E402

warnings.filterwarnings("ignore")

TIGHT = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11, "max_iter": 400}


def stage1_path(P: control.StateSpace, ny: int, nu: int, ref: float, options: dict) -> list[dict]:
    """Status and relative gap to ``ref`` of stage 1 in the first and two rebalanced coordinates."""
    M0 = {k: v for k, v in partition(P, ny, nu).items() if k != "D22"}
    Ms, sc = scale_plant(M0)
    n = Ms["A"].shape[0]
    out = []
    for step in range(3):
        d = lmi._stage1_data(Ms)
        prob = lmi._stage1(n, d["m1"], d["m2"], False, False)
        lmi._set_stage1(prob, d, 1e-8, None)
        t0 = time.perf_counter()
        try:
            lmi._solve(prob.problem, "CLARABEL", options)
        except lmi.SolverError as exc:
            out.append({"step": step, "status": f"failed: {exc}"})
            break
        dt = time.perf_counter() - t0
        g = prob.gamma.value
        out.append(
            {
                "step": step,
                "status": prob.problem.status,
                "rel_gap": None if g is None else float(g / ref - 1.0),
                "time": dt,
                "R": prob.R.value,
                "S": prob.S.value,
                "Ms": Ms,
            }
        )
        if g is None:
            break
        try:
            T2 = balancing_transform(prob.R.value, prob.S.value)
        except np.linalg.LinAlgError:
            out[-1]["status"] += " (R not positive definite: no rebalancing)"
            break
        Ms, sc = scale_plant(M0, T=sc.T @ T2, w0=sc.w0)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/lmi_accuracy"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for gname in ("paper_axis", "stiff_axis", "arm6_axis1"):
        grid = load_grid_file(run.ROOT / "grids" / f"{gname}.toml")
        pts = dict(grid_points(grid))
        keys = sorted(pts)
        for idx in (keys[0], keys[len(keys) // 2], keys[-1]):
            gps, why = run.loop_plants(pts[idx], run.DesignOptions())
            if why:
                rows.append({"case": f"{gname}{list(idx)}", "failure": why})
            for loop, gp in zip(("velocity", "position"), gps):
                P = minimal_plant(gp.sys)
                if riccati_violations(P, gp.ny, gp.nu):
                    continue
                ref = hinfsyn_riccati(P, gp.ny, gp.nu, rtol=1e-7).gamma
                row = {"case": f"{gname}{list(idx)} {loop}", "order": int(P.nstates), "riccati": ref}
                path = stage1_path(P, gp.ny, gp.nu, ref, {})
                row["default"] = [{k: v for k, v in p.items() if k not in ("R", "S", "Ms")} for p in path]
                tight = stage1_path(P, gp.ny, gp.nu, ref, TIGHT)
                row["tight"] = [{k: v for k, v in p.items() if k not in ("R", "S", "Ms")} for p in tight]
                for label, pol in (("lmi_gamma", False), ("lmi_gamma_polish", True)):
                    t0 = time.perf_counter()
                    g, _ = lmi.lmi_gamma(P, gp.ny, gp.nu, polish=pol)
                    row[label] = {"rel_gap": float(g / ref - 1.0), "time": time.perf_counter() - t0}
                best = path[1] if len(path) > 1 and "R" in path[1] else path[0]
                if "R" in best:
                    info: dict = {}
                    n = best["Ms"]["A"].shape[0]
                    tm = {"build": 0.0, "solve": 0.0, "reconstruct": 0.0}
                    _, _, ok = lmi._well_conditioned(
                        best["Ms"],
                        n,
                        ref * (1 + 1e-3),
                        best["R"],
                        best["S"],
                        "CLARABEL",
                        {},
                        1e-8,
                        None,
                        tm,
                        info,
                    )
                    row["centred_feasible_at_1e-3"] = bool(ok)
                rows.append(row)
                print(row["case"], row["order"], [p.get("status") for p in row["default"]], flush=True)
    (args.out / "lmi_accuracy.json").write_text(json.dumps(rows, indent=1))
    lines = [
        "| plant | order | stage 1: status, gamma_opt/riccati - 1 (first, rebalanced, rebalanced twice) "
        "| same, tight tolerances | centred problem feasible at riccati (1 + 1e-3) "
        "| lmi_gamma: gamma_opt/riccati - 1, time | lmi_gamma(polish=True) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "failure" in r:
            lines.append(f"| {r['case']} | | design failed: {r['failure']} | | |")
            continue

        def fmt(path):
            return "; ".join(
                f"{p['status']} {p['rel_gap']:+.1e}" if p.get("rel_gap") is not None else p["status"]
                for p in path
            )

        lines.append(
            f"| {r['case']} | {r['order']} | {fmt(r['default'])} | {fmt(r['tight'])} | "
            f"{r.get('centred_feasible_at_1e-3')} | "
            f"{r['lmi_gamma']['rel_gap']:+.1e}, {r['lmi_gamma']['time']:.2f} s | "
            f"{r['lmi_gamma_polish']['rel_gap']:+.1e}, {r['lmi_gamma_polish']['time']:.2f} s |"
        )
    text = "\n".join(lines) + "\n"
    (args.out / "lmi_accuracy.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
