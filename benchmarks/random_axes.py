#!/usr/bin/env python
"""The goals of the two-degrees-of-freedom design on seeded random physical axes.

Usage::

    python benchmarks/random_axes.py [--n N | --quick] [--seed S] [--weights FAMILY] [--out DIR]

For each of ``N`` random axes (:func:`lpv_hinf.model.random_axis.random_axes`: f_ar 3-30 Hz,
link-to-motor inertia ratio 0.3-10, drive damping ratios 0.005-0.1; default 100, ``--quick``
10) it runs :func:`lpv_hinf.workflow.design.design_axis` with the chosen weight family (the
PI yardsticks included) and evaluates

* every goal of :func:`lpv_hinf.analysis.goals.goal_checks` on the design, in the four cases
  (continuous/discrete, nominal/+30 % link inertia);
* the goals that do not refer to a PI (:func:`lpv_hinf.analysis.goals.pi_goal_checks`) on the
  four PI yardsticks (reference-tuned and robust, each plain and with setpoint weight): the
  best PI "meets the same reference and damping targets" when one of them holds the velocity
  loop's damping (zeta_min) and overshoot goals in every case; the reference-tuned PI with its
  proportional position loop is also judged on the position goals.

A design that raises is recorded with its message (for a valid axis that is a failure of
the design itself: the command line would exit 2).  Writes ``DIR/random_axes.json`` (every
axis: parameters, figures, time, every check) and ``DIR/random_axes.md`` (the shares and
every failure with its reason).  One process, one BLAS thread (the machine is shared).
"""

from __future__ import annotations

import os

for _k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_k] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Iterable  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from lpv_hinf import __version__  # noqa: E402
from lpv_hinf.analysis.goals import goal_checks, goals_met, pi_goal_checks  # noqa: E402
from lpv_hinf.analysis.targets import Check  # noqa: E402
from lpv_hinf.errors import LpvHinfError  # noqa: E402
from lpv_hinf.jsonfile import json_value, write_json  # noqa: E402
from lpv_hinf.model.random_axis import axis_figures, random_axes  # noqa: E402
from lpv_hinf.workflow.design import WEIGHT_FAMILIES, DesignOptions, design_axis  # noqa: E402

warnings.filterwarnings("ignore", message="Solution may be inaccurate")

HERE = Path(__file__).resolve().parent

#: The velocity-loop goals a PI is compared on (reference overshoot and damping).
PI_VELOCITY_GOALS = (
    "velocity/stable",
    "velocity/zeta_min",
    "velocity/link_overshoot",
    "velocity/motor_overshoot",
)


def _goal(c: Check) -> str:
    """The goal of a check without its scope and case (``velocity/zeta_min``)."""
    return f"{c.loop}/{c.metric}"


def _velocity_subset(checks: list[Check]) -> list[Check]:
    return [c for c in checks if _goal(c) in PI_VELOCITY_GOALS and not c.informational]


def _worst_misses(checks: list[Check]) -> list[dict[str, Any]]:
    """Per missed goal the worst case: value, limit, relative miss, note."""
    worst: dict[str, Check] = {}
    for c in checks:
        if c.passed or c.informational:
            continue
        g = _goal(c)
        if g not in worst or c.slack < worst[g].slack:
            worst[g] = c
    out = []
    for g, c in sorted(worst.items(), key=lambda kv: kv[1].slack):
        n_cases = sum(1 for x in checks if _goal(x) == g and not x.passed and not x.informational)
        out.append(
            {
                "goal": g,
                "case": c.case,
                "cases_missed": n_cases,
                "value": json_value(c.value),
                "limit": json_value(c.limit),
                "relation": c.relation,
                "relative_miss": json_value(-c.slack),
                "note": c.note,
            }
        )
    return out


def run_axis(i: int, axis: Any, options: DesignOptions) -> dict[str, Any]:
    """Design one axis and evaluate the goals (never raises: errors are recorded)."""
    fig = axis_figures(axis)
    rec: dict[str, Any] = {"index": i, "axis": axis.as_dict(), "figures": fig}
    t0 = time.perf_counter()
    try:
        d = design_axis(axis, options=options)
    except LpvHinfError as exc:
        rec.update(status="error", error=f"{type(exc).__name__}: {exc}", elapsed_s=time.perf_counter() - t0)
        return rec
    except Exception as exc:  # noqa: BLE001 - recorded, the run goes on
        rec.update(
            status="internal error",
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(limit=6),
            elapsed_s=time.perf_counter() - t0,
        )
        return rec
    rec["elapsed_s"] = time.perf_counter() - t0
    rec["status"] = "designed"
    f_ar = fig["f_ar"]
    base = d.baseline
    ref_v = base.velocity.metrics if base is not None else {}
    rob_v = d.robust_baseline.velocity.metrics if d.robust_baseline is not None else None
    checks = goal_checks(d.velocity.metrics, d.position.metrics, ref_v, rob_v, f_ar)
    rec["goals_met"] = goals_met(checks)
    rec["velocity_goals_met"] = goals_met(_velocity_subset(checks))
    rec["misses"] = _worst_misses(checks)
    rec["checks"] = [c.as_dict() for c in checks]
    # the PI yardsticks on the goals that do not refer to a PI
    pis: dict[str, tuple[dict[str, Any], dict[str, Any] | None]] = {}
    if base is not None:
        pis["reference PI"] = (ref_v, base.position.metrics)
        pis["reference PI, b-weighted"] = (base.velocity.weighted_metrics, None)
    if d.robust_baseline is not None:
        pis["robust PI"] = (rob_v, None)
        pis["robust PI, b-weighted"] = (d.robust_baseline.velocity.weighted_metrics, None)
    pi_rec = {}
    for name, (vm, pm) in pis.items():
        pc = pi_goal_checks(vm, f_ar, position=pm)
        pi_rec[name] = {
            "velocity_goals_met": goals_met(_velocity_subset(pc)),
            "goals_met": goals_met(pc),
            "misses": _worst_misses(pc),
        }
    rec["pi"] = pi_rec
    rec["pi_velocity_goals_met"] = any(p["velocity_goals_met"] for p in pi_rec.values())
    rec["pi_cascade_goals_met"] = bool(pi_rec.get("reference PI", {}).get("goals_met", False))
    rec["velocity_figures"] = {
        k: getattr(d.velocity.metrics["continuous"], k)
        for k in ("zeta_min", "disk_margin", "noise_gain", "load_iae", "current_peak")
    }
    return rec


def _share(recs: list[dict[str, Any]], key: str) -> tuple[int, int]:
    return sum(1 for r in recs if r.get(key)), len(recs)


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100.0 * k / n:.0f} %)" if n else "0/0"


def summary_md(doc: dict[str, Any]) -> str:
    recs = doc["axes"]
    n = len(recs)
    planned = doc.get("n", n)
    quick = doc["quick"]
    cmd = f"python benchmarks/random_axes.py{' --quick' if quick else f' --n {planned}'} --seed {doc['seed']}"
    lines = [
        f"# Random physical axes: the goals ({'quick, ' if quick else ''}{n} axes, seed {doc['seed']})",
        "",
        f"`{cmd} "
        f"--weights {doc['weights']}` — lpv_hinf {doc['version']} (commit {doc['git_commit']}), "
        f"{doc['date']} UTC, one process on a "
        f"shared machine (times are contaminated by other jobs). Axes: f_ar 3–30 Hz, inertia ratio "
        "0.3–10, anti-resonance and resonance damping 0.005–0.1 (`lpv_hinf.model.random_axis`); goals "
        "of `lpv_hinf.analysis.goals` in every case (continuous/discrete, nominal/+30 % link inertia).",
        "",
    ]
    if n < planned:
        lines += [f"**Partial run: {n} of the {planned} planned axes finished**.", ""]
    lines += [
        "| share of axes | H∞ design | best PI |",
        "|---|---|---|",
        f"| designed without an error | {_pct(sum(r['status'] == 'designed' for r in recs), n)} | — |",
        f"| every goal holds (target ≥ 95 %) | {_pct(*_share(recs, 'goals_met'))} | — |",
        f"| velocity loop: zeta_min ≥ 0.3 and overshoot ≤ 5 % | {_pct(*_share(recs, 'velocity_goals_met'))} "
        f"| {_pct(*_share(recs, 'pi_velocity_goals_met'))} (any of the four PIs) |",
        f"| reference PI + P position loop: the same damping, overshoot and position goals | — "
        f"| {_pct(*_share(recs, 'pi_cascade_goals_met'))} |",
        "",
    ]
    times = [r["elapsed_s"] for r in recs if "elapsed_s" in r]
    if times:
        lines += [
            f"Time per axis (design with both PI yardsticks): median {statistics.median(times):.1f} s, "
            f"max {max(times):.1f} s; whole run {doc['elapsed_s']:.0f} s.",
            "",
        ]
    ratios = [
        c["value"] / c["limit"]
        for r in recs
        for c in r.get("checks", [])
        if c["name"] == "goal/continuous/velocity/load_iae"
        and isinstance(c["value"], float)
        and isinstance(c["limit"], float)
        and c["limit"] > 0
    ]
    if ratios:
        lines += [
            f"Load IAE of the H∞ velocity loop over the robust PI's (continuous, nominal): median "
            f"{statistics.median(ratios):.3g}, best {min(ratios):.3g}, worst {max(ratios):.3g} (goal ≤ 1).",
            "",
        ]
    # which goals fail how often
    count: dict[str, int] = {}
    for r in recs:
        for m in r.get("misses", []):
            count[m["goal"]] = count.get(m["goal"], 0) + 1
    if count:
        lines += ["## Goals missed (H∞ design), number of axes", "", "| goal | axes |", "|---|---|"]
        lines += [f"| {g} | {k} |" for g, k in sorted(count.items(), key=lambda kv: -kv[1])]
        lines.append("")
    lines += ["## Every axis", ""]
    lines += [
        "| # | f_ar [Hz] | ratio | ζ_ar | ζ_r | time [s] | H∞: all goals "
        "| misses (worst case: value vs limit) | best PI velocity goals |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in recs:
        f = r["figures"]
        head = (
            f"| {r['index']} | {f['f_ar']:.2f} | {f['ratio']:.2f} | {f['zeta_ar']:.3f} | {f['zeta_r']:.3f} "
        )
        if r["status"] != "designed":
            why = r["error"].replace("|", "/")
            lines.append(f"{head}| {r['elapsed_s']:.1f} | **{r['status']}** | {why} | — |")
            continue
        miss = "; ".join(
            f"{m['goal']} {_fmt(m['value'])} vs {m['relation']} {_fmt(m['limit'])} ({m['case']}"
            + (f", {m['cases_missed']} cases" if m["cases_missed"] > 1 else "")
            + ")"
            for m in r["misses"]
        )
        pi_ok = [k for k, p in r["pi"].items() if p["velocity_goals_met"]]
        lines.append(
            f"{head}| {r['elapsed_s']:.1f} | {'yes' if r['goals_met'] else 'no'} | {miss or '—'} "
            f"| {'; '.join(pi_ok) if pi_ok else 'none'} |"
        )
    lines.append("")
    return "\n".join(lines)


def _fmt(x: Any) -> str:
    if isinstance(x, str) or x is None:
        return str(x)
    return f"{x:.3g}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="number of random axes (default 100)")
    ap.add_argument("--quick", action="store_true", help="10 axes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--weights", choices=WEIGHT_FAMILIES, default=DesignOptions().weights)
    ap.add_argument("--out", type=Path, default=HERE / "results", help="output directory")
    ap.add_argument("--jobs", type=int, default=1, help="axes designed at once, one process each (default 1)")
    args = ap.parse_args(argv)
    n = 10 if args.quick else args.n
    if n < 1:
        ap.error("--n must be >= 1")
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    options = DesignOptions(weights=args.weights)
    axes = random_axes(n, args.seed)
    t0 = time.perf_counter()
    recs: list[dict[str, Any]] = []
    args.out.mkdir(parents=True, exist_ok=True)
    pool = ProcessPoolExecutor(args.jobs) if args.jobs > 1 else None
    if pool is None:
        done: Iterable[Any] = (run_axis(i, axis, options) for i, axis in enumerate(axes))
    else:
        futures = [pool.submit(run_axis, i, a, options) for i, a in enumerate(axes)]
        done = (f.result() for f in as_completed(futures))
    for r in done:
        recs.append(r)
        recs.sort(key=lambda rec: rec["index"])
        i = len(recs) - 1
        f = r["figures"]
        state = r["status"] if r["status"] != "designed" else ("all goals" if r["goals_met"] else "missed")
        extra = "" if r["status"] != "designed" else f" ({len(r['misses'])} goals missed)"
        print(
            f"[{i + 1}/{n}] axis {r['index']}: f_ar {f['f_ar']:.2f} Hz, ratio {f['ratio']:.2f}, "
            f"zeta_ar {f['zeta_ar']:.3f}: "
            f"{state}{extra} in {r['elapsed_s']:.1f} s",
            flush=True,
        )
        # written after every axis, so a run stopped early still leaves its finished axes
        doc = _document(args, n, recs, time.perf_counter() - t0)
        _write(args.out, doc)
    if pool is not None:
        pool.shutdown()
    k, m = doc["shares"]["goals_met"]
    print(f"every goal holds on {k} of {m} axes; wrote {args.out / 'random_axes.json'} and random_axes.md")
    return 0


def _document(args: argparse.Namespace, n: int, recs: list[dict[str, Any]], elapsed: float) -> dict[str, Any]:
    """The result document of the axes finished so far (``n`` planned)."""
    return {
        "benchmark": "random_axes",
        "version": __version__,
        "git_commit": _git_commit(),
        "date": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()},
        "quick": bool(args.quick),
        "n": n,
        "completed": len(recs),
        "seed": args.seed,
        "weights": args.weights,
        "elapsed_s": elapsed,
        "shares": {
            k: _share(recs, k)
            for k in ("goals_met", "velocity_goals_met", "pi_velocity_goals_met", "pi_cascade_goals_met")
        },
        "axes": recs,
    }


def _write(out: Path, doc: dict[str, Any]) -> None:
    write_json(out / "random_axes.json", doc)
    (out / "random_axes.md").write_text(summary_md(doc))


def _git_commit() -> str | None:
    import subprocess

    try:
        out = subprocess.run(
            ["git", "-C", str(HERE), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        dirty = subprocess.run(
            ["git", "-C", str(HERE), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


if __name__ == "__main__":
    sys.exit(main())
