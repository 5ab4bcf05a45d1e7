#!/usr/bin/env python
"""Accuracy of the LMI optimum on the axis plants against the checked Riccati bisection.

Usage::

    python benchmarks/lmi_accuracy.py [--out DIR]

For three grid points (first, middle, last) of ``grids/paper_axis.toml``,
``grids/stiff_axis.toml`` and ``grids/arm6_axis1.toml`` it builds the velocity and
position generalized plants exactly as the design workflow does (``benchmarks/run.py``'s
``loop_plants``, after ``minreal``), once with the design defaults (``design``) and once
with the options a schedule run uses for that grid file (``schedule``,
``family_options``: other weights, so other plants), and reports:

* ``riccati``: :func:`lpv_hinf.synthesis.riccati.hinfsyn_riccati` (SB10FD bisection to
  1e-7; a level is accepted when SB10FD's controller stabilises the plant and its
  independently computed closed-loop norm is at most the level);
* ``achieved``: the smallest closed-loop norm (AB13DD) of a stabilising SB10FD controller
  at the levels ``riccati (1 + k 1e-4)``, ``k = -30 .. 0`` -- an upper bound on the optimum
  proved by a controller.  Where SB10FD's controller has a norm pinned at its level, the
  bisection rejects levels by rounding and ``achieved`` lies below ``riccati``;
* ``lmi_gamma`` with the normalized solve's settings before issue 14's accuracy work
  (Clarabel's default tolerances, ``(R, S)`` accepted at a relative LMI violation of 1e-7:
  ``before``, see :func:`route`) and with the defaults (``after``): ``gamma_opt / riccati - 1``,
  the Clarabel statuses and iterations of its stage-1 solves, wall time.

Writes ``DIR/lmi_accuracy.json`` and prints a Markdown table.
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from pathlib import Path  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
import slycot  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run  # noqa: E402  (loop_plants: the workflow's generalized plants)

from lpv_hinf.lti.norms import hinf_norm, is_stable  # noqa: E402
from lpv_hinf.synthesis import lmi, sdp  # noqa: E402
from lpv_hinf.synthesis.hinf import minimal_plant  # noqa: E402
from lpv_hinf.synthesis.riccati import hinfsyn_riccati, riccati_violations  # noqa: E402
from lpv_hinf.workflow.family import family_options  # noqa: E402
from lpv_hinf.workflow.gridfile import grid_points, load_grid_file  # noqa: E402

warnings.filterwarnings("ignore")

ROUTES = ("before", "after")

#: The normalized solve's settings before issue 14's accuracy work (commit bff86c6): Clarabel's
#: default tolerances, the normalized (R, S) accepted at the general 1e-7 LMI violation.
PREVIOUS = {"_NORMALIZED_CLARABEL": {}, "_NORMALIZED_MARGIN_TOL": lmi._MARGIN_TOL}


@contextlib.contextmanager
def route(name: str) -> Iterator[None]:
    """``lmi`` as it is (``after``) or with the :data:`PREVIOUS` settings (``before``)."""
    with contextlib.ExitStack() as stack:
        if name == "before":
            for attr, value in PREVIOUS.items():
                stack.enter_context(run.patched(lmi, attr, value))
        yield


def achieved_norm(P: control.StateSpace, ny: int, nu: int, ref: float) -> float:
    """Smallest AB13DD norm of a stabilising SB10FD controller at ``ref (1 + k 1e-4)``, k = -30..0."""
    A, B, C, D = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    best = np.inf
    for k in range(-30, 1):
        g = ref * (1 + k * 1e-4)
        try:
            AK, BK, CK, DK, _ = slycot.sb10fd(A.shape[0], B.shape[1], C.shape[0], nu, ny, g, A, B, C, D)
        except (slycot.exceptions.SlycotError, ValueError, ArithmeticError):
            continue
        CL = P.lft(control.ss(AK, BK, CK, DK), nu, ny)
        if is_stable(CL):
            best = min(best, hinf_norm(CL)[0])
    return float(best)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/lmi_accuracy"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    t_all = time.perf_counter()
    for gname in ("paper_axis", "stiff_axis", "arm6_axis1"):
        grid = load_grid_file(run.ROOT / "grids" / f"{gname}.toml")
        pts = dict(grid_points(grid))
        keys = sorted(pts)
        for idx, (oname, opts) in itertools.product(
            (keys[0], keys[len(keys) // 2], keys[-1]),
            (("design", run.DesignOptions()), ("schedule", family_options(grid))),
        ):
            gps, why = run.loop_plants(pts[idx], opts)
            if why:
                rows.append({"case": f"{gname}{list(idx)} ({oname})", "failure": why})
            for loop, gp in zip(("velocity", "position"), gps):
                P = minimal_plant(gp.sys)
                if riccati_violations(P, gp.ny, gp.nu):
                    continue
                ref = hinfsyn_riccati(P, gp.ny, gp.nu, rtol=1e-7).gamma
                row = {
                    "case": f"{gname}{list(idx)} {loop} ({oname})",
                    "order": int(P.nstates),
                    "riccati": ref,
                }
                row["achieved"] = achieved_norm(P, gp.ny, gp.nu, ref)
                for name in ROUTES:
                    with route(name), sdp.record() as log:
                        t0 = time.perf_counter()
                        g, _ = lmi.lmi_gamma(P, gp.ny, gp.nu)
                        dt = time.perf_counter() - t0
                    row[name] = {
                        "gamma_opt": g,
                        "rel_dev": float(g / ref - 1.0),
                        "time": dt,
                        "solves": [{"status": r.status, "iterations": r.iterations} for r in log],
                    }
                rows.append(row)
                print(
                    row["case"],
                    row["order"],
                    f"achieved {row['achieved'] / ref - 1:+.1e}",
                    {r: f"{row[r]['rel_dev']:+.1e}" for r in ROUTES},
                    flush=True,
                )
    wall = time.perf_counter() - t_all
    (args.out / "lmi_accuracy.json").write_text(json.dumps({"wall_time": wall, "rows": rows}, indent=1))

    def fmt(r):
        return "; ".join(f"{s['status']} ({s['iterations']})" for s in r["solves"])

    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    lines = [
        f"Command: `python benchmarks/lmi_accuracy.py`, {stamp}, "
        f"{wall:.0f} s on a shared 2-core machine (times: same run, other jobs running).",
        "",
        "| plant | order | achieved / riccati - 1 | before: gamma_opt / riccati - 1 | statuses (iterations) "
        "| time [s] | after: gamma_opt / riccati - 1 | statuses (iterations) | time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "failure" in r:
            lines.append(f"| {r['case']} | | design failed: {r['failure']} | | | | | | |")
            continue
        b, a = r["before"], r["after"]
        lines.append(
            f"| {r['case']} | {r['order']} | {r['achieved'] / r['riccati'] - 1:+.1e} | "
            f"{b['rel_dev']:+.1e} | {fmt(b)} | {b['time']:.2f} | "
            f"{a['rel_dev']:+.1e} | {fmt(a)} | {a['time']:.2f} |"
        )
    text = "\n".join(lines) + "\n"
    (args.out / "lmi_accuracy.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
