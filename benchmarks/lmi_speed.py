#!/usr/bin/env python
"""Time of a schedule grid point, of ``lmi_gamma`` and of ``hinfsyn_lmi``, before and after, in one run.

Usage::

    python benchmarks/lmi_speed.py [--repeats N] [--out DIR]

Both routes use the normalized stage 1 (a coarse first solve, then one solve in normalized
variables: the default of ``lmi_gamma``, ``normalize=True`` of ``hinfsyn_lmi``). "before" has
the normalized solve's settings before issue 14's accuracy work (Clarabel's default
tolerances, ending ``optimal_inaccurate``; see ``lmi_accuracy.route``), "after" the current
ones.  Both run interleaved in this process, ``N`` times each (medians).

1. Grid points (first, centre, last of ``grids/paper_axis.toml``): ``design_point`` as a
   schedule worker runs it (warm: one untimed call first), with the two settings; the
   checked SB10FD bisection (``hinfsyn_riccati``, ``rtol=1e-6`` as ``synthesize`` calls it)
   of the same two plants; ``gamma_opt`` of both loops.
2. ``lmi_gamma`` on the velocity and position plants of those points: wall time, Clarabel
   iterations and solver time per stage-1 solve, KKT size of the solves.
3. ``hinfsyn_lmi(normalize=True)`` (defaults otherwise; its default ``normalize=False`` does
   not use the settings compared) on the same plants and the published cases of
   ``tests/data/external``.

The machine may be shared: read the ratios (same run), not the absolute times.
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
from typing import Any  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lmi_accuracy  # noqa: E402  (ROUTES, route: the settings compared)
import run  # noqa: E402  (loop_plants, point_job, patched: the workflow's plants and jobs)

from lpv_hinf.errors import LpvHinfError  # noqa: E402
from lpv_hinf.synthesis import hinf as hinf_mod  # noqa: E402
from lpv_hinf.synthesis import lmi, sdp  # noqa: E402
from lpv_hinf.synthesis.hinf import minimal_plant  # noqa: E402
from lpv_hinf.synthesis.riccati import hinfsyn_riccati, riccati_violations  # noqa: E402
from lpv_hinf.workflow.family import design_point, family_options  # noqa: E402
from lpv_hinf.workflow.gridfile import grid_points, load_grid_file  # noqa: E402

warnings.filterwarnings("ignore")

ROUTES = lmi_accuracy.ROUTES
route = lmi_accuracy.route


def _solve_rows(log) -> list[dict[str, Any]]:
    """The recorded solves (``sdp.record``) as the rows this benchmark writes."""
    out = []
    for r in log:
        rec = {
            "status": r.status,
            "iterations": r.iterations,
            "solver_s": r.solver_seconds,
            "wall_s": r.seconds,
        }
        if r.problem_data is not None:
            d = r.problem_data
            rec["kkt"] = {"variables": d["columns"], "constraints": d["rows"], "nnz_A": d["nonzeros"]}
        out.append(rec)
    return out


def _timed(fn, spent: dict[str, float], key: str):
    """``fn`` adding its wall time to ``spent[key]``."""

    def inner(*a, **kw):
        t0 = time.perf_counter()
        try:
            return fn(*a, **kw)
        finally:
            spent[key] += time.perf_counter() - t0

    return inner


def grid_rows(repeats: int) -> tuple[list[dict], list[tuple[str, control.StateSpace, int, int]]]:
    grid = load_grid_file(run.ROOT / "grids" / "paper_axis.toml")
    pts = dict(grid_points(grid))
    keys = sorted(pts)
    rows, plants = [], []
    for idx in (keys[0], keys[len(keys) // 2], keys[-1]):
        job = run.point_job(grid, idx)
        gps, _ = run.loop_plants(pts[idx], family_options(grid))
        Ps = [(loop, minimal_plant(gp.sys), gp.ny, gp.nu) for loop, gp in zip(("velocity", "position"), gps)]
        plants += [(f"paper_axis{list(idx)} {loop}", P, ny, nu) for loop, P, ny, nu in Ps]
        row: dict[str, Any] = {"point": list(idx)}
        times: dict[str, list[float]] = {r: [] for r in ROUTES}
        inside: dict[str, list[list[float]]] = {r: [] for r in ROUTES}
        ric: list[float] = []
        for k in range(repeats + 1):  # the first round warms up (imports, compiled problems)
            for name in ROUTES:
                spent = {"lmi_gamma": 0.0, "riccati": 0.0}
                timed_lmi = _timed(lmi.lmi_gamma, spent, "lmi_gamma")
                timed_ric = _timed(hinf_mod.hinfsyn_riccati, spent, "riccati")
                with (
                    route(name),
                    run.patched(hinf_mod, "lmi_gamma", timed_lmi),
                    run.patched(hinf_mod, "hinfsyn_riccati", timed_ric),
                ):
                    t0 = time.perf_counter()
                    res = design_point(job)
                    dt = time.perf_counter() - t0
                if k:
                    times[name].append(dt)
                    inside[name].append([spent["lmi_gamma"], spent["riccati"]])
                row[f"{name} ok"] = res.ok
                for loop in ("velocity", "position"):
                    row[f"{name} {loop} gamma_opt"] = res.scalars.get(f"{loop}/gamma_opt")
            t0 = time.perf_counter()
            for _, P, ny, nu in Ps:
                hinfsyn_riccati(P, ny, nu, rtol=1e-6)
            if k:
                ric.append(time.perf_counter() - t0)
        for name in ROUTES:
            row[name] = float(np.median(times[name]))
            lm, rc = np.median(np.array(inside[name]), axis=0)
            row[f"{name} in lmi_gamma"] = float(lm)
            row[f"{name} in riccati cross-check"] = float(rc)
        row["riccati both loops"] = float(np.median(ric))
        rows.append(row)
        print(
            "grid point",
            {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()},
            flush=True,
        )
    return rows, plants


def lmi_gamma_rows(plants, repeats: int) -> list[dict]:
    rows = []
    for name, P, ny, nu in plants:
        row: dict[str, Any] = {"plant": name, "order": int(P.nstates)}
        ref = None if riccati_violations(P, ny, nu) else hinfsyn_riccati(P, ny, nu, rtol=1e-7).gamma
        for name in ROUTES:
            times = []
            for _ in range(repeats):
                with route(name), sdp.record() as log:
                    t0 = time.perf_counter()
                    g, _ = lmi.lmi_gamma(P, ny, nu)
                    times.append(time.perf_counter() - t0)
            row[name] = float(np.median(times))
            row[f"{name} solves"] = _solve_rows(log)
            row[f"{name} rel_dev"] = None if ref is None else float(g / ref - 1.0)
            with route(name), sdp.record(problem_data=True) as log:
                lmi.lmi_gamma(P, ny, nu)  # untimed: the KKT size of each solve
            row[f"{name} kkt"] = [r.get("kkt") for r in _solve_rows(log)]
        rows.append(row)
        print(name, row["before"], row["after"], row["before rel_dev"], row["after rel_dev"], flush=True)
    return rows


def hinfsyn_rows(plants, repeats: int) -> list[dict]:
    ext = run.ROOT / "tests" / "data" / "external"
    cases = list(plants)
    for name, key, ny, nu in [
        ("slicot_sb10fd.json", None, 2, 2),
        ("sgc97_ex7_h2_hinf.json", "hinf_plant", 1, 1),
        ("sp_mixsyn_siso_ex2_11.json", "generalized_plant_from_control.augw", 1, 1),
    ]:
        d = json.loads((ext / name).read_text())
        if key:
            d = d[key]
        cases.append((name.split(".")[0], control.ss(*[np.array(d[k], float) for k in "ABCD"]), ny, nu))
    rows = []
    for name, P, ny, nu in cases:
        row: dict[str, Any] = {"plant": name, "order": int(P.nstates)}
        for name in ROUTES:
            times, status = [], "ok"
            for _ in range(repeats):
                t0 = time.perf_counter()
                try:
                    with route(name):
                        r = lmi.hinfsyn_lmi(P, ny, nu, normalize=True)
                    row[f"{name} gamma_opt"] = r.gamma_opt
                    row[f"{name} max_controller_pole"] = r.info["max_controller_pole"]
                except LpvHinfError as exc:
                    status = f"raised: {exc}"
                times.append(time.perf_counter() - t0)
            row[name] = float(np.median(times))
            row[f"{name} status"] = status
        if not riccati_violations(P, ny, nu):
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                hinfsyn_riccati(P, ny, nu)
                times.append(time.perf_counter() - t0)
            row["riccati"] = float(np.median(times))
        rows.append(row)
        print(name, {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    return rows


def _iters(solves: list[dict]) -> str:
    return " + ".join(f"{s['iterations']}" for s in solves)


def markdown(grid: list[dict], gam: list[dict], hs: list[dict]) -> str:
    L = [
        "## Grid points (design_point, paper axis)",
        "",
        "| point | before [s] | after [s] | after / before | checked Riccati, both loops [s] | "
        "after / Riccati | after: in lmi_gamma, in the Riccati cross-check, rest [s] | "
        "gamma_opt change velocity, position |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in grid:
        dv = r["after velocity gamma_opt"] / r["before velocity gamma_opt"] - 1
        dp = r["after position gamma_opt"] / r["before position gamma_opt"] - 1
        L.append(
            f"| {r['point']} | {r['before']:.2f} | {r['after']:.2f} | {r['after'] / r['before']:.2f} | "
            f"{r['riccati both loops']:.3f} | {r['after'] / r['riccati both loops']:.1f} | "
            f"{r['after in lmi_gamma']:.2f}, {r['after in riccati cross-check']:.2f}, "
            f"{r['after'] - r['after in lmi_gamma'] - r['after in riccati cross-check']:.2f} | "
            f"{dv:+.1e}, {dp:+.1e} |"
        )
    L += [
        "",
        "## lmi_gamma",
        "",
        "| plant | order | before [s] | after [s] | iterations before | iterations after | "
        "ms per iteration (after) | KKT (after): variables x constraints | "
        "gamma_opt / Riccati - 1, before | after | statuses after |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in gam:
        sa = r["after solves"]
        it = sum(s["iterations"] for s in sa)
        ms = 1e3 * sum(s["solver_s"] for s in sa) / max(it, 1)
        kkt = r["after kkt"][-1] or {}
        dev = [("" if r[f"{v} rel_dev"] is None else f"{r[f'{v} rel_dev']:+.1e}") for v in ROUTES]
        L.append(
            f"| {r['plant']} | {r['order']} | {r['before']:.3f} | {r['after']:.3f} | "
            f"{_iters(r['before solves'])} | {_iters(sa)} | {ms:.1f} | "
            f"{kkt.get('variables')} x {kkt.get('constraints')} | {dev[0]} | {dev[1]} | "
            f"{', '.join(s['status'] for s in sa)} |"
        )
    L += [
        "",
        "## hinfsyn_lmi(normalize=True) (defaults otherwise)",
        "",
        "| plant | order | before [s] | after [s] | after / before | after / Riccati bisection | "
        "largest controller pole before, after [rad/s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in hs:
        ric = r.get("riccati")
        flag = {v: ("" if r[f"{v} status"] == "ok" else " (raised)") for v in ROUTES}
        vs_ric = "" if ric is None else f"{r['after'] / ric:.1f}"
        poles = [r.get(f"{v} max_controller_pole", float("nan")) for v in ROUTES]
        L.append(
            f"| {r['plant']} | {r['order']} | {r['before']:.3f}{flag['before']} | "
            f"{r['after']:.3f}{flag['after']} | {r['after'] / r['before']:.2f} | {vs_ric} | "
            f"{poles[0]:.3g}, {poles[1]:.3g} |"
        )
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/lmi_speed"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    grid, plants = grid_rows(args.repeats)
    gam = lmi_gamma_rows(plants, args.repeats)
    hs = hinfsyn_rows(plants, args.repeats)
    meta = {
        "command": "python benchmarks/lmi_speed.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "wall_time": time.perf_counter() - t0,
        "load_average_at_end": list(os.getloadavg()),
    }
    (args.out / "lmi_speed.json").write_text(
        json.dumps({"meta": meta, "grid_points": grid, "lmi_gamma": gam, "hinfsyn_lmi": hs}, indent=1)
    )
    text = (
        f"Command: `{meta['command']}`, {meta['date']}, {meta['wall_time']:.0f} s; load average at the end "
        f"{meta['load_average_at_end'][0]:.1f} (1 min), {meta['load_average_at_end'][1]:.1f} (5 min) on "
        f"{os.cpu_count()} cores: above about 1 other jobs shared the machine, so read the ratios, "
        "not the absolute times.\n\n" + markdown(grid, gam, hs)
    )
    (args.out / "lmi_speed.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
