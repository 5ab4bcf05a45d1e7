#!/usr/bin/env python
"""Benchmarks of lpv_hinf: solvers, compiled problems, parallel grids, one point's profile, runtime step.

Usage::

    python benchmarks/run.py [--quick] [--out DIR] [--repeats N] [--grid N] [--no-figures]

Writes ``DIR/results.json`` (every number, the machine and the package versions)
and figures ``DIR/*.png``; prints progress.  ``--quick`` (about two minutes on an
idle two-core machine) runs a reduced set and labels every reduced or
extrapolated number as such.  What is measured and how to read it:
``docs/benchmarks.md``.

Sections (one run, side by side):

1. ``solvers``: the same generalized plants (velocity and position plants of grid
   points of the paper and the stiff axis, as ``design_velocity`` /
   ``design_position`` build them, and the published cases) through Clarabel,
   SCS and CVXOPT (``hinfsyn_lmi``), Clarabel for the optimum only
   (``lmi_gamma``, what a family point uses), the design workflow's synthesis
   (``synthesize``: LMI optimum + central controller), the checked Riccati
   bisection (``hinfsyn_riccati``) and one SB10AD call (``hinfsyn_sb10ad``):
   wall time (median, IQR), gamma relative to the best, closed-loop norm
   re-checked here (AB13DD), failures with their reason, controller conditioning.
2. ``cache``: cvxpy problems built once (Parameters) versus rebuilt per solve.
3. ``family``: 1 versus 2 worker processes over a grid, time versus grid size and
   versus plant order.
4. ``profile``: where the time of one grid point goes, and a prototype speed-up
   measured against the original in the same run.
5. ``runtime``: ``CascadeRunner.step`` in Python and the exported C step.

BLAS/OpenMP pools are limited to one thread per process (set below, before numpy
is imported; worker processes inherit the environment).
"""

from __future__ import annotations

import os

# lpv_hinf.workflow.family.BLAS_ENV, spelled out: importing the package would import numpy first
_BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")
for _k in _BLAS_ENV + ("NUMEXPR_NUM_THREADS",):
    os.environ[_k] = "1"  # before numpy is imported (here and in every worker process)
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import concurrent.futures as cf  # noqa: E402
import contextlib  # noqa: E402
import cProfile  # noqa: E402
import functools  # noqa: E402
import importlib.metadata as md  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import multiprocessing as mp  # noqa: E402
import platform  # noqa: E402
import pstats  # noqa: E402
import random  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402

from lpv_hinf.analysis import metrics as metrics_mod  # noqa: E402
from lpv_hinf.errors import LpvHinfError  # noqa: E402
from lpv_hinf.jsonfile import write_json  # noqa: E402
from lpv_hinf.lti.norms import hinf_norm, is_stable  # noqa: E402
from lpv_hinf.model.axis import AxisParameters  # noqa: E402
from lpv_hinf.synthesis import hinf as hinf_mod  # noqa: E402
from lpv_hinf.synthesis import lmi as lmi_mod  # noqa: E402
from lpv_hinf.synthesis import sdp  # noqa: E402
from lpv_hinf.synthesis import simplify as reduce_mod  # noqa: E402
from lpv_hinf.synthesis.genplant import GeneralizedPlant  # noqa: E402
from lpv_hinf.synthesis.hinf import minimal_plant, synthesize  # noqa: E402
from lpv_hinf.synthesis.lmi import clear_problem_cache, hinfsyn_lmi, lmi_gamma  # noqa: E402
from lpv_hinf.synthesis.riccati import hinfsyn_riccati, hinfsyn_sb10ad, riccati_violations  # noqa: E402
from lpv_hinf.synthesis.specs import specs_from_axis  # noqa: E402
from lpv_hinf.synthesis.weights import WeightSet, paper_zero_preserving_choices  # noqa: E402
from lpv_hinf.tomlfile import toml_text  # noqa: E402
from lpv_hinf.workflow import design as design_mod  # noqa: E402
from lpv_hinf.workflow.design import DesignOptions, design_position, design_velocity, position_specs  # noqa: E402
from lpv_hinf.workflow.family import (  # noqa: E402
    PointResult,
    _options_dict,
    build_table,
    design_point,
    family_options,
    run_family,
)
from lpv_hinf.workflow.gridfile import GridFile, grid_points, load_grid_file  # noqa: E402

warnings.filterwarnings("ignore", message="Solution may be inaccurate")

ROOT = Path(__file__).resolve().parents[1]
BENCH_GRIDS = Path(__file__).resolve().parent / "grids"
EXTERNAL_DIRS = (ROOT / "tests" / "data" / "external", ROOT.parent / "shared" / "reference" / "external")
LMI_SOLVERS = ("CLARABEL", "SCS", "CVXOPT")
METHODS = ("CLARABEL", "SCS", "CVXOPT", "CLARABEL-gamma", "workflow", "riccati", "sb10ad")
METHOD_LABELS = {
    "CLARABEL": "Clarabel (hinfsyn_lmi)",
    "SCS": "SCS (hinfsyn_lmi)",
    "CVXOPT": "CVXOPT (hinfsyn_lmi)",
    "CLARABEL-gamma": "Clarabel, optimum only (lmi_gamma)",
    "workflow": "synthesize (LMI optimum + central controller)",
    "riccati": "checked SB10FD bisection (hinfsyn_riccati)",
    "sb10ad": "one SB10AD call (hinfsyn_sb10ad)",
}
VERIFY_RTOL = 1e-3  # closed-loop norm may exceed the certified level by this much (as hinfsyn_lmi checks)

T_START = time.perf_counter()


def log(msg: str) -> None:
    """Progress line with the elapsed time of the run."""
    print(f"[{time.perf_counter() - T_START:7.1f} s] {msg}", flush=True)


# ---------------------------------------------------------------------------
# small utilities
# ---------------------------------------------------------------------------


def stats(times: list[float]) -> dict[str, Any]:
    """Median, interquartile range, min and max of a list of wall times [s]."""
    if not times:
        return {"n": 0, "median_s": None, "iqr_s": None, "min_s": None, "max_s": None}
    a = np.asarray(times, float)
    q25, q50, q75 = np.percentile(a, [25, 50, 75])
    return {
        "n": int(a.size),
        "median_s": float(q50),
        "iqr_s": float(q75 - q25),
        "min_s": float(a.min()),
        "max_s": float(a.max()),
    }


def reason_of(exc: BaseException) -> str:
    """One line naming the exception type and its message."""
    return f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"


@contextlib.contextmanager
def patched(obj: Any, name: str, value: Any) -> Iterator[None]:
    """Temporarily replace ``obj.name`` (a module global or a class attribute)."""
    old = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, old)


class SolveSpy:
    """Every conic solve of this process (``lpv_hinf.synthesis.sdp.record``): cvxpy's compile
    time and the solver's time per solve.

    ``problem.compilation_time`` is cvxpy's ``get_problem_data`` (canonicalization, or
    only the Parameter update of an already compiled problem) and
    ``problem.solver_stats.solve_time`` the time the solver reports for itself.
    """

    def __init__(self) -> None:
        # recording for the whole run: the context is entered once and left at exit
        self._ctx = sdp.record()
        self._log = self._ctx.__enter__()

    @property
    def records(self) -> list[dict[str, Any]]:
        out = []
        for r in self._log:
            compile_s = r.compile_seconds if math.isfinite(r.compile_seconds) else 0.0
            if r.failed or not math.isfinite(r.solver_seconds):
                # no statistics of this solve (it raised, or the solver reports none): count its
                # wall time after compilation as solver time
                solver_s = max(0.0, r.seconds - compile_s) if r.failed else 0.0
            else:
                solver_s = r.solver_seconds
            out.append(
                {
                    "solver": r.solver,
                    "wall_s": r.seconds,
                    "compile_s": compile_s,
                    "solver_s": solver_s,
                    "iterations": r.iterations,
                    "status": "raised" if r.failed else r.status,
                    "size": r.variables,
                }
            )
        return out

    def mark(self) -> int:
        return len(self._log)

    def since(self, mark: int) -> dict[str, Any]:
        """Sums over the solves recorded after ``mark``."""
        rec = self.records[mark:]
        return {
            "n_solves": len(rec),
            "wall_s": sum(r["wall_s"] for r in rec),
            "compile_s": sum(r["compile_s"] for r in rec),
            "solver_s": sum(r["solver_s"] for r in rec),
            "statuses": [r["status"] for r in rec],
            "iterations": [r["iterations"] for r in rec],
        }


SPY = SolveSpy()


# ---------------------------------------------------------------------------
# machine
# ---------------------------------------------------------------------------


def machine_info() -> dict[str, Any]:
    """CPU, cores, load, versions of the numerical stack and the BLAS thread settings."""
    cpu = "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions = {"python": platform.python_version()}
    for pkg in ("lpv_hinf", "numpy", "scipy", "control", "slycot", "cvxpy", "clarabel", "scs", "cvxopt"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    for pkg in ("dask", "distributed"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    blas: dict[str, Any] = {k: os.environ.get(k) for k in _BLAS_ENV}
    try:
        cfg = np.show_config(mode="dicts")
        b = cfg.get("Build Dependencies", {}).get("blas", {})
        blas["numpy_blas"] = f"{b.get('name')} {b.get('version')}".strip()
    except Exception:  # noqa: BLE001 - informational only
        blas["numpy_blas"] = "unknown"
    try:
        import threadpoolctl

        blas["threadpools"] = [
            {"api": p.get("internal_api"), "threads": p.get("num_threads")}
            for p in threadpoolctl.threadpool_info()
        ]
    except ImportError:
        blas["threadpools"] = "threadpoolctl not installed; limits set through the variables above"
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    return {
        "cpu_model": cpu,
        "logical_cores": os.cpu_count(),
        "usable_cores": affinity,
        "platform": platform.platform(),
        "versions": versions,
        "blas": blas,
    }


def git_state() -> dict[str, Any]:
    """HEAD commit and the uncommitted changes under lpv_hinf/ (the numbers belong to this code)."""

    def git(*args: str) -> str:
        cp = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
        return cp.stdout.strip() if cp.returncode == 0 else ""

    dirty = [ln for ln in git("status", "--porcelain", "--", "lpv_hinf").splitlines() if ln]
    return {
        "commit": git("rev-parse", "HEAD") or None,
        "subject": git("log", "-1", "--format=%s"),
        "dirty": dirty,
    }


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


# ---------------------------------------------------------------------------
# the plants
# ---------------------------------------------------------------------------


@dataclass
class Case:
    """One generalized plant (measurements and controls last)."""

    name: str
    source: str
    P: control.StateSpace
    nmeas: int
    ncon: int
    gp: GeneralizedPlant | None = None  # the workflow's plant (before minreal), axis cases only
    loop: str = ""
    notes: str = ""

    @property
    def order(self) -> int:
        return int(self.P.nstates)


class _Captured(Exception):
    """Raised by the capturing synthesize to stop the position design once its plant is known."""


def loop_plants(axis: AxisParameters, options: DesignOptions) -> tuple[list[GeneralizedPlant], str | None]:
    """The velocity and position generalized plants exactly as the design workflow builds them.

    ``design_velocity`` runs in full (the position plant wraps its controller);
    ``design_position`` is stopped as soon as it hands its generalized plant
    (weights -> ``WeightSet.generalized_plant``) to ``synthesize``.  Returns the
    plants built and, when the design failed before a plant was built, the reason.
    """
    captured: list[GeneralizedPlant] = []
    real = design_mod.synthesize

    def capture(gp: GeneralizedPlant, **kw: Any) -> Any:
        captured.append(gp)
        if len(captured) == 2:
            raise _Captured
        return real(gp, **kw)

    specs = specs_from_axis(axis)
    try:
        with patched(design_mod, "synthesize", capture):
            vel = design_velocity(axis, specs, options=options)
            with contextlib.suppress(_Captured):
                design_position(axis, vel, position_specs(specs), options=options)
    except LpvHinfError as exc:
        return captured, reason_of(exc)
    return captured, None


def axis_cases(
    grid: GridFile,
    label: str,
    which: list[tuple[int, ...]],
    options: DesignOptions,
    failures: list[dict[str, Any]],
) -> list[Case]:
    """Velocity and position plants (after minreal) of some grid points; build failures go to ``failures``."""
    pts = dict(grid_points(grid))
    out = []
    for idx in which:
        ax = pts[idx]
        where = ", ".join(f"{n}={ax.as_dict()[n]:.4g}" for n in grid.parameter_names)
        gps, why = loop_plants(ax, options)
        if why:
            loop = ("velocity", "position")[len(gps)]
            failures.append({"case": f"{label}{list(idx)} {loop}", "where": where, "reason": why})
            log(f"  {label}{list(idx)}: the {loop} design failed before its plant was built: {why}")
        for loop, gp in zip(("velocity", "position"), gps):
            src = f"{grid.name} grid point {list(idx)} ({where}), {grid.weights} weights"
            out.append(_case(f"{label}{list(idx)} {loop}", src, gp, loop))
    return out


def _case(name: str, source: str, gp: GeneralizedPlant, loop: str) -> Case:
    """A benchmark case from a generalized plant as the workflow hands it to ``synthesize``."""
    return Case(name=name, source=source, P=minimal_plant(gp.sys), nmeas=gp.ny, ncon=gp.nu, gp=gp, loop=loop)


def order_cases(axis: AxisParameters, label0: str, failures: list[dict[str, Any]]) -> list[Case]:
    """Velocity plants of one axis with other weights (lower orders) for the time-versus-order curve."""
    out = []
    for label, opts in (
        ("standard weights", DesignOptions(weights="standard")),
        ("paper's zero-preserving weights", DesignOptions(zero_preserving=paper_zero_preserving_choices())),
    ):
        gps, why = loop_plants(axis, opts)
        if not gps:
            failures.append({"case": f"{label0} velocity, {label}", "reason": why})
            continue
        out.append(
            _case(f"{label0} velocity, {label}", f"{label0}, {label} (plant-order sweep)", gps[0], "velocity")
        )
    return out


def _external(name: str) -> dict[str, Any] | None:
    for d in EXTERNAL_DIRS:
        p = d / name
        if p.exists():
            return json.loads(p.read_text())
    return None


def _ss(d: dict[str, Any]) -> control.StateSpace:
    return control.ss(*[np.array(d[k], float) for k in "ABCD"])


def published_cases() -> list[Case]:
    """The published reference cases (tests/data/external): SB10FD, SGC97 ex. 7, S&P 2.11, issue 367."""
    out = []
    specs = (
        ("sb10fd", "slicot_sb10fd.json", None, 2, 2, "SLICOT SB10FD example (D11, D22 != 0)"),
        ("sgc97", "sgc97_ex7_h2_hinf.json", "hinf_plant", 1, 1, "Scherer-Gahinet-Chilali 1997 ex. 7"),
        (
            "sp_mixsyn",
            "sp_mixsyn_siso_ex2_11.json",
            "generalized_plant_from_control.augw",
            1,
            1,
            "Skogestad-Postlethwaite ex. 2.11 (mixsyn)",
        ),
        ("issue367", "slycot_sb10fd_issue367_negative.json", None, 1, 1, "Slycot issue 367: D21 = 0"),
    )
    for name, file, key, ny, nu, src in specs:
        d = _external(file)
        if d is None:
            log(f"published case {file} not found; skipped")
            continue
        out.append(Case(name=name, source=f"{src} ({file})", P=_ss(d[key] if key else d), nmeas=ny, ncon=nu))
    return out


# ---------------------------------------------------------------------------
# 1. solvers
# ---------------------------------------------------------------------------


def run_method(method: str, case: Case) -> dict[str, Any]:
    """One call of ``method`` on ``case``: wall time, levels, controller; raises on failure."""
    P, ny, nu = case.P, case.nmeas, case.ncon
    mark = SPY.mark()
    t0 = time.perf_counter()
    K = None
    out: dict[str, Any] = {}
    if method in LMI_SOLVERS:
        r = hinfsyn_lmi(P, ny, nu, solver=method)
        dt = time.perf_counter() - t0
        K, gamma, gamma_opt = r.controller, r.gamma, r.gamma_opt
        out["timings"] = {k: v for k, v in r.timings.items()}
    elif method == "CLARABEL-gamma":
        gamma_opt, _ = lmi_gamma(P, ny, nu, solver="CLARABEL")
        dt = time.perf_counter() - t0
        gamma = math.nan
    elif method == "workflow":
        if case.gp is None:
            raise LpvHinfError("workflow synthesis needs the GeneralizedPlant")
        o = (
            DesignOptions()
        )  # the workflow's defaults (what family_options keeps): back-off, central controller
        r = synthesize(
            case.gp, solver="CLARABEL", backoff=o.backoff, controller=o.controller, cross_check=False
        )
        dt = time.perf_counter() - t0
        K, gamma, gamma_opt = r.controller, r.gamma, r.gamma_opt
        P = r.plant
        out["gamma_method"] = r.info.get("gamma_method", "lmi")
        if "lmi_failure" in r.info:
            out["lmi_failure"] = r.info["lmi_failure"]
    elif method == "riccati":
        r = hinfsyn_riccati(P, ny, nu)
        dt = time.perf_counter() - t0
        K, gamma, gamma_opt = r.controller, r.gamma, r.gamma
        out["iterations"] = r.info.get("iterations")
    elif method == "sb10ad":
        r = hinfsyn_sb10ad(P, ny, nu)
        dt = time.perf_counter() - t0
        K, gamma, gamma_opt = r.controller, r.gamma, math.nan
        out["sb10ad_call_s"] = r.solve_time  # the Fortran call alone (no closed-loop check)
    else:  # pragma: no cover
        raise ValueError(method)
    out.update(time_s=dt, gamma=float(gamma), gamma_opt=float(gamma_opt), conic=SPY.since(mark))
    if K is not None:
        CL = P.lft(K, nu, ny)  # re-checked here, independently of what the method reported
        stable = bool(is_stable(CL))
        norm = float(hinf_norm(CL)[0]) if stable else math.inf
        poles = np.linalg.eigvals(np.asarray(K.A)) if K.nstates else np.zeros(0)
        out.update(
            stable=stable,
            closed_loop_norm=norm,
            verified=bool(stable and norm <= gamma * (1 + VERIFY_RTOL)),
            max_controller_pole=float(np.max(np.abs(poles))) if poles.size else 0.0,
            controller_order=int(K.nstates),
        )
    return out


def methods_for(case: Case, quick: bool) -> dict[str, str]:
    """Method -> "" to run it, or the reason it is skipped on this case."""
    axis = case.gp is not None
    sweep = case.source.endswith("(plant-order sweep)")
    plan: dict[str, str] = {}
    for m in METHODS:
        why = ""
        if m == "workflow" and not axis:
            why = "not a workflow plant"
        elif m in ("SCS", "CVXOPT") and axis and (quick or sweep):
            why = "skipped in --quick (tens of seconds to minutes per axis plant)" if quick else "order sweep"
        elif m == "CLARABEL" and axis and quick and case.loop == "position":
            why = "skipped in --quick (the reconstruction SDP of the 21-state plant takes ~15-45 s)"
        elif m == "CLARABEL-gamma" and axis and quick:
            why = "skipped in --quick (the workflow row includes the same LMI optimum)"
        elif m in ("riccati", "sb10ad"):
            bad = riccati_violations(case.P, case.nmeas, case.ncon)
            if bad:
                why = "not applicable: " + "; ".join(bad)
        plan[m] = why
    return plan


def bench_solvers(cases: list[Case], repeats: int, axis_repeats: int, quick: bool) -> dict[str, Any]:
    """Section 1: every method on every case, ``repeats`` calls each (``axis_repeats`` on axis plants)."""
    rows = []
    for case in cases:
        n_calls = axis_repeats if case.gp is not None else repeats
        row: dict[str, Any] = {
            "case": case.name,
            "source": case.source,
            "order": case.order,
            "nw": int(case.P.ninputs - case.ncon),
            "nz": int(case.P.noutputs - case.nmeas),
            "nmeas": case.nmeas,
            "ncon": case.ncon,
            "methods": {},
        }
        for m, skip in methods_for(case, quick).items():
            if skip:
                row["methods"][m] = {"skipped": skip}
                continue
            calls, failures = [], []
            for _ in range(n_calls):
                t0, mark = time.perf_counter(), SPY.mark()
                try:
                    calls.append(run_method(m, case))
                except Exception as exc:  # noqa: BLE001 - a benchmark reports, it does not stop
                    why = reason_of(exc) if isinstance(exc, LpvHinfError) else "internal: " + reason_of(exc)
                    failures.append(
                        {
                            "time_s": time.perf_counter() - t0,
                            "reason": why,
                            "conic_statuses": SPY.since(mark)["statuses"],
                        }
                    )
            times = [c["time_s"] for c in calls] + [f["time_s"] for f in failures]
            rec: dict[str, Any] = {
                "label": METHOD_LABELS[m],
                "attempts": len(times),
                "ok": len(calls),
                "failure_rate": len(failures) / max(1, len(times)),
                "failures": sorted({f["reason"] for f in failures}),
                "failure_conic_statuses": [f["conic_statuses"] for f in failures],
                "time": stats(times),
                "time_ok": stats([c["time_s"] for c in calls]),
                "times_s": times,
            }
            if calls:
                last = calls[-1]
                for k in (
                    "gamma",
                    "gamma_opt",
                    "closed_loop_norm",
                    "stable",
                    "max_controller_pole",
                    "controller_order",
                    "gamma_method",
                    "lmi_failure",
                    "iterations",
                ):
                    if k in last:
                        rec[k] = last[k]
                rec["verified"] = all(c.get("verified", True) for c in calls) if "stable" in last else None
                rec["conic_solver_s"] = stats([c["conic"]["solver_s"] for c in calls])["median_s"]
                rec["conic_compile_s"] = stats([c["conic"]["compile_s"] for c in calls])["median_s"]
                rec["conic_statuses"] = last["conic"]["statuses"]
                if "sb10ad_call_s" in last:
                    rec["sb10ad_call"] = stats([c["sb10ad_call_s"] for c in calls])
                if "timings" in last:
                    rec["phase_timings_s"] = last["timings"]
            row["methods"][m] = rec
            t = rec["time"]["median_s"]
            log(
                f"  {case.name:<34s} {m:<15s} {t:8.3f} s  ok {rec['ok']}/{rec['attempts']}"
                + (
                    f"  gamma {rec['gamma']:.6g}"
                    if calls and math.isfinite(rec.get("gamma", math.nan))
                    else ""
                )
                + (f"  gamma_opt {rec['gamma_opt']:.6g}" if calls and m == "CLARABEL-gamma" else "")
                + (f"  [{rec['failures'][0][:70]}]" if failures else "")
            )
        _gamma_ratios(row)
        rows.append(row)
    return {
        "cases": rows,
        "summary": _solver_summary(rows),
        "repeats": {"published cases": repeats, "axis plants": axis_repeats},
    }


def _gamma_ratios(row: dict[str, Any]) -> None:
    """gamma (and the re-checked norm) relative to the smallest certified gamma on this plant."""
    levels = []
    for m, r in row["methods"].items():
        if r.get("ok"):
            if r.get("verified"):
                levels.append(r["gamma"])
            if m in ("CLARABEL-gamma",) or (m in LMI_SOLVERS and r.get("verified")):
                levels.append(r["gamma_opt"])
    levels = [g for g in levels if g is not None and math.isfinite(g) and g > 0]
    best = min(levels) if levels else math.nan
    row["best_gamma"] = best
    for r in row["methods"].values():
        if r.get("ok") and math.isfinite(best):
            if math.isfinite(r.get("gamma", math.nan)):
                r["gamma_ratio"] = r["gamma"] / best
            if math.isfinite(r.get("gamma_opt", math.nan)):
                r["gamma_opt_ratio"] = r["gamma_opt"] / best
            if "closed_loop_norm" in r and math.isfinite(r["closed_loop_norm"]):
                r["norm_ratio"] = r["closed_loop_norm"] / best


def _solver_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out = {}
    for m in METHODS:
        ran = [(row["case"], row["methods"][m]) for row in rows if "attempts" in row["methods"].get(m, {})]
        if not ran:
            continue
        delivered = [c for c, r in ran if r["ok"] == r["attempts"] and r.get("verified") is not False]
        out[m] = {
            "label": METHOD_LABELS[m],
            "cases_run": len(ran),
            "cases_ok_every_time": len(delivered),
            "cases_failed": {c: r["failures"] for c, r in ran if r["failures"]},
            "cases_not_verified": [c for c, r in ran if r.get("verified") is False],
            "median_gamma_ratio": _median([r.get("gamma_ratio") for _, r in ran]),
            "median_time_s": _median([r["time"]["median_s"] for _, r in ran]),
            "skipped": {
                row["case"]: row["methods"][m]["skipped"] for row in rows if "skipped" in row["methods"][m]
            },
        }
    return out


def _median(v: list[Any]) -> float | None:
    v = [x for x in v if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


# ---------------------------------------------------------------------------
# 2. compiled once (Parameters) versus rebuilt
# ---------------------------------------------------------------------------


def bench_cache(cases: list[tuple[Case, str]], repeats: int) -> dict[str, Any]:
    """Section 2: the same call with the compiled problems cached versus rebuilt before every solve."""
    rows = []
    for case, fn_name in cases:
        fn = hinfsyn_lmi if fn_name == "hinfsyn_lmi" else lmi_gamma

        def call(fn: Callable[..., Any] = fn, case: Case = case) -> dict[str, Any]:
            mark = SPY.mark()
            t0 = time.perf_counter()
            fn(case.P, case.nmeas, case.ncon)
            return {"time_s": time.perf_counter() - t0, **SPY.since(mark)}

        try:
            rebuilt = []
            for _ in range(repeats):
                clear_problem_cache()
                rebuilt.append(call())
            cached = [call() for _ in range(repeats)]
        except LpvHinfError as exc:
            rows.append({"case": case.name, "function": fn_name, "error": reason_of(exc)})
            continue
        tr, tc = stats([r["time_s"] for r in rebuilt]), stats([r["time_s"] for r in cached])
        row = {
            "case": case.name,
            "order": case.order,
            "function": fn_name,
            "rebuilt": tr,
            "cached": tc,
            "ratio_rebuilt_over_cached": tr["median_s"] / tc["median_s"],
            "cvxpy_compile_s": {
                "rebuilt": _median([r["compile_s"] for r in rebuilt]),
                "cached": _median([r["compile_s"] for r in cached]),
            },
            "solver_s": {
                "rebuilt": _median([r["solver_s"] for r in rebuilt]),
                "cached": _median([r["solver_s"] for r in cached]),
            },
        }
        rows.append(row)
        log(
            f"  {case.name:<34s} {fn_name:<12s} rebuilt {tr['median_s']:.3f} s, "
            f"cached {tc['median_s']:.3f} s, ratio {row['ratio_rebuilt_over_cached']:.2f} "
            f"(compile {row['cvxpy_compile_s']['rebuilt']:.3f} s vs {row['cvxpy_compile_s']['cached']:.4f} s)"
        )
    return {"cases": rows, "repeats": repeats}


# ---------------------------------------------------------------------------
# 3. the family: workers, grid size, plant order
# ---------------------------------------------------------------------------


def grid_text(n_inertia: int, n_stiffness: int) -> str:
    """A grid file over the paper axis: link inertia x stiffness over the ranges of grids/paper_axis.toml."""
    base = load_grid_file(ROOT / "grids" / "paper_axis.toml")
    ax = base.axis.as_dict(include_limits=True)
    li, st = base.axes["link_inertia"], base.axes["stiffness"]
    doc = {
        "name": f"paper_axis_{n_inertia}x{n_stiffness}",
        "sample_time": base.sample_time,
        "solver": base.solver,
        "weights": base.weights,
        "axis": {k: float(v) for k, v in ax.items()},
        "schedule": {
            "link_inertia": {"range": [float(li[0]), float(li[-1])], "count": n_inertia},
            "stiffness": {"range": [float(st[0]), float(st[-1])], "count": n_stiffness},
        },
    }
    return toml_text(
        doc,
        comments=[
            f"Benchmark grid (benchmarks/run.py grid_text): the paper axis, "
            f"{n_inertia} x {n_stiffness} points",
            "over the ranges of grids/paper_axis.toml.  Generated; regenerate rather than edit.",
        ],
    )


def bench_grid(n_inertia: int, n_stiffness: int) -> GridFile:
    """The benchmark grid file ``benchmarks/grids/paper_axis_<n>x<m>.toml`` (written if missing)."""
    path = BENCH_GRIDS / f"paper_axis_{n_inertia}x{n_stiffness}.toml"
    text = grid_text(n_inertia, n_stiffness)
    if not path.exists() or path.read_text() != text:
        BENCH_GRIDS.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return load_grid_file(path)


def children_cpu_s() -> float:
    """CPU time [s] of the terminated child processes so far (the pools' workers, once shut down)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _run_summary(
    wall: float, cpu: float, results: list[PointResult], workers: int, load: list[float] | None
) -> dict[str, Any]:
    """Wall time, the workers' CPU share, per-point times and the pool overhead of one pool run."""
    el = [r.elapsed for r in results]
    return {
        "workers": workers,
        "points": len(results),
        "ok": sum(r.ok for r in results),
        "failed": {str(list(r.index)): r.reason for r in results if not r.ok},
        "wall_s": wall,
        "point_elapsed": stats(el),
        "sum_point_elapsed_s": float(sum(el)),
        # wall time not explained by the points themselves: spawning and importing, scheduling, imbalance
        "overhead_s": float(wall - sum(el) / workers),
        "workers_cpu_s": cpu,
        # CPU the workers got / (wall x workers): below ~0.9 the machine was shared (or the pool idle)
        "cpu_share": cpu / (wall * workers),
        "load_average_after": load,
        # ru_maxrss of RUSAGE_CHILDREN: the largest resident set of any child process so far [MB]
        "largest_child_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0,
    }


def time_family(grid: GridFile, workers: int) -> tuple[dict[str, Any], dict[tuple[int, ...], PointResult]]:
    """``run_family`` on a fresh process pool (start-up included, as ``lpv-hinf schedule``)."""
    c0, t0 = children_cpu_s(), time.perf_counter()
    res = run_family(grid, options=family_options(grid), workers=workers, progress=True)
    wall, cpu = time.perf_counter() - t0, children_cpu_s() - c0
    return _run_summary(wall, cpu, list(res.values()), workers, load_average()), res


def time_sample(grid: GridFile, n_per_worker: int, workers: int, seed: int = 1) -> dict[str, Any]:
    """A random sample of the grid's points on a fresh pool (``design_point``, as run_family submits)."""
    pts = grid_points(grid)
    sample = random.Random(seed).sample(pts, min(len(pts), n_per_worker * workers))
    opts = _options_dict(family_options(grid))
    specs = grid.specs.as_dict() if grid.specs else None
    jobs = [(idx, ax.as_dict(), specs, opts) for idx, ax in sample]
    c0, t0 = children_cpu_s(), time.perf_counter()
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        res = list(ex.map(design_point, jobs))
    wall, cpu = time.perf_counter() - t0, children_cpu_s() - c0
    out = _run_summary(wall, cpu, res, workers, load_average())
    out["per_worker"] = n_per_worker
    return out


def extrapolate(run: dict[str, Any], n: int) -> float:
    """Wall time of ``n`` points from a measured run: its overhead + n x (its mean point time) / workers."""
    return run["overhead_s"] + n * run["sum_point_elapsed_s"] / run["points"] / run["workers"]


def bench_family(n_side: int, quick: bool, sample_per_worker: int) -> tuple[dict[str, Any], Any]:
    """Section 3: 1 versus 2 workers on an ``n_side`` x ``n_side`` grid, then time versus grid size."""
    grid = bench_grid(n_side, n_side)
    out: dict[str, Any] = {"grid": f"{n_side} x {n_side}", "grid_file": str(grid_path(n_side, n_side))}
    if quick:
        out["note"] = f"--quick: {n_side} x {n_side} grid instead of 20 x 20"
    runs = {}
    results = None
    for w in (1, 2):
        log(f"family: {n_side} x {n_side} grid, {w} worker(s)")
        runs[w], results = time_family(grid, w)
        log(
            f"  {w} worker(s): {runs[w]['wall_s']:.1f} s, {runs[w]['ok']}/{runs[w]['points']} ok, "
            f"median point {runs[w]['point_elapsed']['median_s']:.2f} s, CPU share {runs[w]['cpu_share']:.2f}"
        )
    sp = runs[1]["wall_s"] / runs[2]["wall_s"]
    out["workers"] = {
        "1": runs[1],
        "2": runs[2],
        "speedup": sp,
        "efficiency": sp / 2,
        # > 1: a point takes longer when two run at once (the cores are shared with something else)
        "point_time_inflation": runs[2]["point_elapsed"]["median_s"] / runs[1]["point_elapsed"]["median_s"],
    }
    # time versus grid size (2 workers)
    n_here = n_side * n_side
    sizes = []
    for n in (100, 400, 1600):
        side = int(round(math.sqrt(n)))
        entry: dict[str, Any] = {"points": n, "grid": f"{side} x {side}", "workers": 2}
        if n == n_here:
            entry.update(wall_s=runs[2]["wall_s"], kind="measured")
        elif not quick and n == 100:
            log("family: 10 x 10 grid, 2 workers (time versus grid size)")
            run, _ = time_family(bench_grid(10, 10), 2)
            entry.update(wall_s=run["wall_s"], kind="measured", run=run)
        elif not quick:
            log(f"family: sample of {sample_per_worker} points per worker of the {side} x {side} grid")
            run = time_sample(bench_grid(side, side), sample_per_worker, 2)
            entry.update(
                wall_s=extrapolate(run, n),
                kind=f"extrapolated: overhead + {n} x mean point time / 2 from {run['points']} random points "
                f"({sample_per_worker} per worker) of the {side} x {side} grid on 2 workers",
                sample=run,
            )
        else:
            entry.update(
                wall_s=extrapolate(runs[2], n),
                kind=f"extrapolated (--quick): overhead + {n} x mean point time / 2 from the {n_here}-point "
                "run on 2 workers",
            )
        entry["s_per_point"] = entry["wall_s"] / n
        sizes.append(entry)
        log(f"  {n} points: {entry['wall_s']:.0f} s ({entry['kind'].split(':')[0]})")
    out["grid_size"] = sizes
    return out, (grid, results)


def grid_path(n_inertia: int, n_stiffness: int) -> Path:
    return BENCH_GRIDS / f"paper_axis_{n_inertia}x{n_stiffness}.toml"


def plant_order_curve(solvers: dict[str, Any]) -> list[dict[str, Any]]:
    """Median time per method versus generalized-plant order (from section 1)."""
    pts = []
    for row in solvers["cases"]:
        for m, r in row["methods"].items():
            if r.get("ok"):
                pts.append(
                    {
                        "case": row["case"],
                        "order": row["order"],
                        "method": m,
                        "median_s": r["time"]["median_s"],
                    }
                )
    return sorted(pts, key=lambda p: (p["method"], p["order"]))


# ---------------------------------------------------------------------------
# 4. one grid point: profile and a prototype speed-up
# ---------------------------------------------------------------------------


class PhaseTimer:
    """Exclusive wall time per phase (the time spent in nested wrapped phases is subtracted)."""

    def __init__(self) -> None:
        self.exclusive: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list[Any]] = []

    def wrap(self, phase: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def inner(*a: Any, **kw: Any) -> Any:
            frame = [phase, 0.0]
            self._stack.append(frame)
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                dt = time.perf_counter() - t0
                self._stack.pop()
                self.exclusive[phase] = self.exclusive.get(phase, 0.0) + dt - frame[1]
                self.calls[phase] = self.calls.get(phase, 0) + 1
                if self._stack:
                    self._stack[-1][1] += dt

        return inner


# (object, attribute, phase) of everything a family grid point calls, by the module that calls it
PROFILE_PHASES = (
    (design_mod, "_weights", "weights"),
    (WeightSet, "generalized_plant", "generalized plant"),
    (design_mod, "position_plant_tf", "position plant (closed velocity loop)"),
    (hinf_mod, "minimal_plant", "minreal"),
    (hinf_mod, "lmi_gamma", "LMI: data, scaling, rebalancing"),
    (hinf_mod, "hinfsyn_lmi", "LMI: data, scaling, rebalancing"),
    (hinf_mod, "_central", "central controller (SB10FD)"),
    (hinf_mod, "hinfsyn_riccati", "Riccati bisection (fallback / cross-check)"),
    (hinf_mod, "hinf_norm", "verification (closed-loop norm, stability)"),
    (hinf_mod, "is_stable", "verification (closed-loop norm, stability)"),
    (design_mod, "crossover_frequency", "crossover frequency"),
    (design_mod, "simplify_controller", "simplification"),
    (design_mod, "discretize", "discretization (Tustin, SOS)"),
    (design_mod, "sos_ss", "discretization (Tustin, SOS)"),
    (design_mod, "velocity_metrics", "metrics"),
    (design_mod, "position_metrics", "metrics"),
    (design_mod, "design_velocity", "velocity loop, other"),
    (design_mod, "design_position", "position loop, other"),
)


def point_job(grid: GridFile, idx: tuple[int, ...]) -> tuple[Any, ...]:
    ax = dict(grid_points(grid))[idx]
    return (
        idx,
        ax.as_dict(),
        grid.specs.as_dict() if grid.specs else None,
        _options_dict(family_options(grid)),
    )


def profile_point(grid: GridFile, idx: tuple[int, ...], out_dir: Path) -> dict[str, Any]:
    """Section 4a: one family grid point, instrumented by phase, then under cProfile."""
    job = point_job(grid, idx)
    design_point(job)  # warm: imports and compiled problems of these sizes (a worker's steady state)
    timer = PhaseTimer()
    plants: list[control.StateSpace] = []
    real_min = hinf_mod.minimal_plant

    def min_and_keep(P: Any, **kw: Any) -> Any:
        Pm = real_min(P, **kw)
        plants.append(Pm)
        return Pm

    loops: dict[str, dict[str, float]] = {}

    def loop_probe(loop: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def inner(*a: Any, **kw: Any) -> Any:
            mark, t1 = SPY.mark(), time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                solves = SPY.since(mark)
                loops[loop] = {"total_s": time.perf_counter() - t1, "sdp_solver_s": solves["solver_s"]}

        return inner

    stack = contextlib.ExitStack()
    with stack:
        for obj, name, phase in PROFILE_PHASES:
            fn = getattr(obj, name)
            if name == "minimal_plant":
                fn = min_and_keep
            elif name in ("design_velocity", "design_position"):
                fn = loop_probe(name.split("_")[1], fn)
            stack.enter_context(patched(obj, name, timer.wrap(phase, fn)))
        mark = SPY.mark()
        t0 = time.perf_counter()
        r = design_point(job)
        total = time.perf_counter() - t0
    conic = SPY.records[mark:]
    ex = dict(timer.exclusive)
    lmi_key = "LMI: data, scaling, rebalancing"
    compile_s = sum(c["compile_s"] for c in conic)
    solver_s = sum(c["solver_s"] for c in conic)
    wall_s = sum(c["wall_s"] for c in conic)
    ex[lmi_key] = ex.get(lmi_key, 0.0) - wall_s
    ex["LMI: cvxpy canonicalization / parameter update (compilation_time)"] = compile_s
    ex["LMI: SDP solver (solver_stats.solve_time)"] = solver_s
    ex["LMI: cvxpy solution retrieval and rest of problem.solve"] = wall_s - compile_s - solver_s
    ex["family bookkeeping (design_point, specs, zpk)"] = total - sum(timer.exclusive.values())
    phases = sorted(({"phase": k, "s": v, "share": v / total} for k, v in ex.items()), key=lambda d: -d["s"])
    # what design_axis adds on top (cross_check=True): the checked Riccati bisection on both plants
    cross = []
    for P in plants:
        t1 = time.perf_counter()
        try:
            hinfsyn_riccati(P, 1, 1)
            cross.append(time.perf_counter() - t1)
        except LpvHinfError:
            cross.append(math.nan)
    # cProfile of the same point
    prof = cProfile.Profile()
    t1 = time.perf_counter()
    prof.runcall(design_point, job)
    t_prof = time.perf_counter() - t1
    s = io.StringIO()
    ps = pstats.Stats(prof, stream=s).sort_stats("cumulative")
    ps.print_stats(40)
    ps.sort_stats("tottime").print_stats(25)
    (out_dir / "profile_point.txt").write_text(s.getvalue())
    top = []
    st = ps.stats  # type: ignore[attr-defined]
    for (file, line, func), (_cc, nc, tt, ct, _callers) in sorted(st.items(), key=lambda kv: -kv[1][2])[:15]:
        top.append(
            {"function": f"{Path(file).name}:{line}({func})", "calls": nc, "tottime_s": tt, "cumtime_s": ct}
        )
    res = {
        "point": list(idx),
        "axis": {k: job[1][k] for k in grid.parameter_names},
        "ok": r.ok,
        "reason": r.reason,
        "total_s": total,
        "phases": phases,
        "phase_calls": timer.calls,
        "conic_solves": [
            {k: c[k] for k in ("solver", "wall_s", "compile_s", "solver_s", "iterations", "status", "size")}
            for c in conic
        ],
        "plant_orders": [int(P.nstates) for P in plants],
        "loops": loops,
        "outside_solver_share": 1.0 - solver_s / total,
        "riccati_cross_check_s": {
            "velocity": cross[0] if cross else None,
            "position": cross[1] if len(cross) > 1 else None,
        },
        "cprofile_total_s": t_prof,
        "cprofile_top_tottime": top,
        "cprofile_file": "profile_point.txt",
    }
    for p in phases[:8]:
        log(f"  {p['phase']:<62s} {p['s']:7.3f} s  {100 * p['share']:5.1f} %")
    log(f"  total {total:.2f} s; outside the SDP solver {100 * res['outside_solver_share']:.1f} %")
    for loop, d in loops.items():
        log(f"  {loop} loop: {d['total_s']:.2f} s, of which SDP solver {d['sdp_solver_s']:.2f} s")
    return res


def freqresp_per_frequency(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    """The frequency response as the package computed it before this benchmark's change.

    python-control's ``sys(x)``: one SLICOT TB05AD call per frequency (the
    package now uses :func:`lpv_hinf.lti.frequency.freqresp`, one eigendecomposition or
    one batched solve for the whole grid).  Running a point with this patched in
    measures "before" against "after" in the same run.
    """
    s = control.ss(sys)
    w = np.asarray(w, float)
    x = np.exp(1j * w * float(s.dt)) if s.isdtime(strict=True) else 1j * w
    return np.asarray(s(x)).reshape(w.shape)


#: Prototype speed-ups: name -> (what, [(object, attribute, replacement), ...])
PROTOTYPES: dict[str, tuple[str, list[tuple[Any, str, Any]]]] = {
    "one stage-1 SDP": (
        "synthesize calls lmi_gamma(..., rebalance=False): one stage-1 SDP per loop instead of two (a "
        "family point needs only gamma_opt from the LMIs; the rebalanced re-solve conditions the LMI "
        "reconstruction)",
        [(hinf_mod, "lmi_gamma", functools.partial(lmi_gamma, rebalance=False))],
    ),
    "before: per-frequency response": (
        "the code before the change (BEFORE, not a speed-up: its ratio < 1 is after/before): crossover "
        "and margins from python-control's per-frequency TB05AD calls instead of lpv_hinf.lti.frequency",
        [(reduce_mod, "freqresp", freqresp_per_frequency), (metrics_mod, "freqresp", freqresp_per_frequency)],
    ),
    "before: Clarabel QDLDL": (
        "the code before the change (BEFORE): lmi_gamma with Clarabel's default QDLDL factorization "
        "instead of faer on one thread",
        [(lmi_mod, "_clarabel_gamma_options", lambda: {})],
    ),
}
PROTOTYPES["before: both"] = (
    "the code before both changes (BEFORE)",
    PROTOTYPES["before: per-frequency response"][1] + PROTOTYPES["before: Clarabel QDLDL"][1],
)


def _rel_changes(a: PointResult, b: PointResult) -> dict[str, Any]:
    """How much a variant changed a point: gamma_opt, crossover, SOS coefficients, two metrics."""
    out: dict[str, Any] = {"gamma_opt_rel_change": {}, "crossover_rel_change": {}, "sos_max_rel_change": {}}
    for loop in ("velocity", "position"):
        for key, name in (("gamma_opt", "gamma_opt_rel_change"), ("crossover", "crossover_rel_change")):
            x, y = a.scalars[f"{loop}/{key}"], b.scalars[f"{loop}/{key}"]
            out[name][loop] = (y - x) / x
        sa, sb = np.asarray(getattr(a, f"{loop}_sos")), np.asarray(getattr(b, f"{loop}_sos"))
        out["sos_max_rel_change"][loop] = (
            float(np.max(np.abs(sb - sa)) / np.max(np.abs(sa))) if sa.shape == sb.shape else None
        )
        for k in ("discrete/zeta_min", "discrete/link_settling"):
            out.setdefault("metrics", {})[f"{loop}/{k}"] = [
                a.scalars[f"{loop}/{k}"],
                b.scalars[f"{loop}/{k}"],
            ]
    return out


def prototype_speedup(grid: GridFile, idx: tuple[int, ...], repeats: int) -> dict[str, Any]:
    """Section 4b: one family point with the original code and with each prototype, interleaved.

    The prototypes (:data:`PROTOTYPES`) are monkeypatches inside this process;
    no file of the package is changed.
    """
    job = point_job(grid, idx)
    times: dict[str, list[float]] = {"original": [], **{k: [] for k in PROTOTYPES}}
    last: dict[str, PointResult] = {}
    for _ in range(repeats):
        for name in times:
            patches = [] if name == "original" else PROTOTYPES[name][1]
            with contextlib.ExitStack() as stack:
                for obj, attr, value in patches:
                    stack.enter_context(patched(obj, attr, value))
                t0 = time.perf_counter()
                last[name] = design_point(job)
                times[name].append(time.perf_counter() - t0)
    orig = stats(times["original"])
    out: dict[str, Any] = {"point": list(idx), "repeats": repeats, "original": orig, "variants": []}
    for name, (what, _) in PROTOTYPES.items():
        t = stats(times[name])
        v: dict[str, Any] = {
            "name": name,
            "what": what,
            "time": t,
            "speedup": orig["median_s"] / t["median_s"],
        }
        v["ok"] = [last["original"].ok, last[name].ok]
        if all(v["ok"]):
            v.update(_rel_changes(last["original"], last[name]))
        out["variants"].append(v)
        log(
            f"  {name:<22s} {orig['median_s']:.2f} s -> {t['median_s']:.2f} s: x{v['speedup']:.2f}; "
            f"gamma_opt change {v.get('gamma_opt_rel_change')}"
        )
    return out


# ---------------------------------------------------------------------------
# 5. runtime step
# ---------------------------------------------------------------------------

C_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* usage: drv N REPEATS lo0 hi0 [lo1 hi1 ...]; prints median and min ns per step and a checksum */
int main(int argc, char **argv) {
    int n = atoi(argv[1]), reps = atoi(argv[2]), i, k, r;
    double *ref = malloc(sizeof(double) * n), *pos = malloc(sizeof(double) * n);
    double *vel = malloc(sizeof(double) * n), *par = malloc(sizeof(double) * n * UNAME_N_AXES);
    double *t = malloc(sizeof(double) * reps), acc = 0.0, cur = 0.0;
    NAME_state st;
    for (i = 0; i < n; i++) {
        double s = (double)i / (double)n;
        ref[i] = 1e-3 * ((i * 7919) % 101 - 50) / 50.0;
        pos[i] = 1e-3 * ((i * 104729) % 97 - 48) / 48.0;
        vel[i] = 1e-2 * ((i * 15485863) % 89 - 44) / 44.0;
        for (k = 0; k < UNAME_N_AXES; k++) {
            double lo = atof(argv[3 + 2 * k]), hi = atof(argv[4 + 2 * k]);
            double tri = s * (k + 1) - (double)(int)(s * (k + 1));
            par[i * UNAME_N_AXES + k] = lo + (hi - lo) * (tri < 0.5 ? 2 * tri : 2 - 2 * tri);
        }
    }
    NAME_init(&st);
    for (r = 0; r < reps; r++) {
        double t0 = now();
        for (i = 0; i < n; i++) {
            NAME_step(&st, ref[i], pos[i], vel[i], par + i * UNAME_N_AXES, &cur);
            acc += cur;
        }
        t[r] = (now() - t0) / n * 1e9;
    }
    qsort(t, reps, sizeof(double), cmp);
    printf("%.6f %.6f %d %.17g\n", t[reps / 2], t[0], st.saturated, acc);
    return 0;
}
"""


def bench_runtime(
    grid: GridFile, results: dict[tuple[int, ...], PointResult], n_steps: int, out_dir: Path
) -> dict[str, Any]:
    """Section 5: CascadeRunner.step (Python) and the exported C step, per sample."""
    from lpv_hinf.implement.codegen import export_c
    from lpv_hinf.implement.scheduler import CascadeRunner, Schedule

    table, _ = build_table(grid, results)
    sch = Schedule.from_table(table)
    names = sch.parameter_names
    lo = {n: float(sch.axes[n][0]) for n in names}
    hi = {n: float(sch.axes[n][-1]) for n in names}
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {
        "table": f"{' x '.join(str(len(sch.axes[n])) for n in names)} grid from section 3",
        "sections": {"velocity": sch.n_sections("velocity"), "position": sch.n_sections("position")},
    }
    # parameters moving every sample (a smooth sweep through the grid) and constant parameters
    s = np.arange(n_steps) / n_steps
    params_moving = [
        {
            n: lo[n] + (hi[n] - lo[n]) * (0.5 + 0.45 * math.sin(2 * math.pi * (k + 1) * si))
            for k, n in enumerate(names)
        }
        for si in s
    ]
    inputs = rng.uniform(-1e-3, 1e-3, size=(n_steps, 3))
    inputs[:, 2] *= 10.0
    mid = {n: 0.5 * (lo[n] + hi[n]) for n in names}
    for label, params in (("moving parameters", params_moving), ("constant parameters", [mid] * n_steps)):
        run = CascadeRunner(sch)
        step = run.step
        ts = np.empty(n_steps)
        pc = time.perf_counter_ns
        for i in range(n_steps):
            a, b, c = inputs[i]
            p = params[i]
            t0 = pc()
            step(a, b, c, **p)
            ts[i] = pc() - t0
        out[f"python_{label.split()[0]}"] = {
            "median_us": float(np.median(ts) / 1e3),
            "p90_us": float(np.percentile(ts, 90) / 1e3),
            "samples": n_steps,
            "what": f"CascadeRunner.step, {label}, one timed call per sample (perf_counter_ns)",
        }
        log(f"  Python CascadeRunner.step ({label}): median {np.median(ts) / 1e3:.2f} us")
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        out["c"] = {"skipped": "no C compiler (cc, gcc or clang) on PATH"}
        return out
    with tempfile.TemporaryDirectory() as td:
        tdir = Path(td)
        export_c(sch, tdir, name="bench")
        (tdir / "main.c").write_text(C_DRIVER.replace("UNAME", "BENCH").replace("NAME", "bench"))
        exe = tdir / "drv"
        cmd = [cc, "-O2", "-std=c99", "-o", str(exe), str(tdir / "main.c"), str(tdir / "bench.c")]
        cp = subprocess.run(cmd, capture_output=True, text=True)
        if cp.returncode != 0:
            out["c"] = {"error": "compile failed: " + cp.stderr.strip()[:500]}
            return out
        args = [str(exe), str(max(n_steps, 100_000)), "21"] + [
            f"{v!r}" for n in names for v in (lo[n], hi[n])
        ]
        run_out = subprocess.run(args, capture_output=True, text=True, check=True).stdout.split()
    out["c"] = {
        "median_us": float(run_out[0]) / 1e3,
        "min_us": float(run_out[1]) / 1e3,
        "what": f"bench_step (export_c) compiled with `{Path(cc).name} -O2 -std=c99`, parameters moving "
        f"every sample, median over 21 repeats of {max(n_steps, 100_000)} steps (clock_gettime in C)",
    }
    log(f"  C step: median {out['c']['median_us'] * 1e3:.1f} ns")
    return out


# ---------------------------------------------------------------------------
# targets and figures
# ---------------------------------------------------------------------------


def targets(res: dict[str, Any]) -> list[dict[str, Any]]:
    """The issue's targets, each met / not met with the numbers behind it."""
    out = []
    zp = [r for r in res["solvers"]["cases"] if r["source"].endswith("zero-preserving weights")]
    for m, what in (
        ("CLARABEL", "hinfsyn_lmi (LMI + reconstruction)"),
        ("workflow", "synthesize (LMI optimum + central)"),
    ):
        per = []
        for r in zp:
            a, ric, ad = (r["methods"].get(k, {}) for k in (m, "riccati", "sb10ad"))
            if not (a.get("ok") and ric.get("ok") and ad.get("ok")):
                continue
            t = a["time"]["median_s"]
            t_ad = ad["sb10ad_call"]["median_s"]
            per.append(
                {
                    "case": r["case"],
                    "t_s": t,
                    "riccati_s": ric["time"]["median_s"],
                    "sb10ad_call_s": t_ad,
                    "ratio_to_riccati": t / ric["time"]["median_s"],
                    "ratio_to_sb10ad": t / t_ad,
                    "verified": a.get("verified"),
                }
            )
        met = bool(per) and all(
            p["ratio_to_riccati"] <= 1 and p["ratio_to_sb10ad"] <= 2 and p["verified"] for p in per
        )
        out.append(
            {
                "target": f"zero-preserving point, Clarabel, verified: {what} <= checked Riccati bisection "
                "and <= 2 x one SB10AD call (every zero-preserving axis plant where both ran)",
                "measured": per,
                "met": met if per else None,
            }
        )
    prof = res.get("profile", {})
    if "outside_solver_share" in prof:
        out.append(
            {
                "target": "time outside the SDP solver <= 25 % of a grid point's total",
                "measured": {"outside_share": prof["outside_solver_share"], "total_s": prof["total_s"]},
                "met": prof["outside_solver_share"] <= 0.25,
            }
        )
    fam = res.get("family", {})
    if "workers" in fam:
        sp = fam["workers"]["speedup"]
        out.append(
            {
                "target": "2 workers >= 1.7 x faster than 1 on the 20 x 20 grid",
                "measured": {"grid": fam["grid"], "speedup": sp, "efficiency": fam["workers"]["efficiency"]},
                "met": sp >= 1.7,
                "note": None if fam["grid"] == "20 x 20" else f"measured on {fam['grid']}, not 20 x 20",
            }
        )
    rt = res.get("runtime", {})
    if "python_moving" in rt:
        t = rt["python_moving"]["median_us"]
        out.append(
            {"target": "Python CascadeRunner.step <= 20 us", "measured": {"median_us": t}, "met": t <= 20}
        )
    if "median_us" in rt.get("c", {}):
        t = rt["c"]["median_us"]
        out.append({"target": "C step <= 1 us", "measured": {"median_us": t}, "met": t <= 1})
    summ = res["solvers"]["summary"]
    for m in ("SCS", "CVXOPT"):
        if m in summ:
            s = summ[m]
            every = s["cases_ok_every_time"] == s["cases_run"]
            out.append(
                {
                    "target": f"{m}: verified controller on every case, or failures reported with the reason",
                    "measured": {
                        "cases_run": s["cases_run"],
                        "delivered": s["cases_ok_every_time"],
                        "failed": s["cases_failed"],
                        "not_verified": s["cases_not_verified"],
                        "skipped": s["skipped"],
                    },
                    "met": True,
                    "how": "verified on every case run"
                    if every
                    else "failures reported with their reason (above)",
                }
            )
    return out


def _f(x: Any, fmt: str = ".3g") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def summary_markdown(res: dict[str, Any]) -> str:
    """The main tables of a run as Markdown (``DIR/summary.md``; docs/benchmarks.md quotes one)."""
    m = res["machine"]
    ld = res.get("machine_loaded", {})
    lines = [
        f"Run: `{res['command']}` on {res['started']}, {res_duration(res)}, lpv_hinf at commit "
        f"{(res.get('git', {}).get('commit') or 'unknown')[:10]}"
        + (
            f" with uncommitted changes in {len(res['git']['dirty'])} file(s)"
            if res.get("git", {}).get("dirty")
            else ""
        )
        + ".",
        f"Machine: {m['cpu_model']}, {m['usable_cores']} usable cores, Python {m['versions']['python']}, "
        + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if k not in ("python",) and v)
        + f"; BLAS {m['blas'].get('numpy_blas')}, OPENBLAS/OMP/MKL_NUM_THREADS = 1.",
        f"Load average at start {ld.get('load_average_start')}, main-process CPU share per section "
        + ", ".join(f"{k.split('.')[0]}: {_f(v, '.2f')}" for k, v in res.get("cpu_share_main", {}).items())
        + (" — **the machine was loaded: timings are upper bounds.**" if ld.get("loaded") else "."),
        "",
        "### 1. Solvers (wall time per call; gamma relative to the best certified gamma on the plant)",
        "",
        "| plant (order) | method | median [s] | IQR [s] | ok | gamma/best | norm/best | max abs ctrl pole "
        "| failure |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in res.get("solvers", {}).get("cases", []):
        for meth, d in row["methods"].items():
            if "skipped" in d:
                continue
            ratio = d.get("gamma_ratio", d.get("gamma_opt_ratio"))
            fail = "; ".join(x[:90] for x in d["failures"])
            if d.get("verified") is False:
                fail = (fail + "; " if fail else "") + "controller not verified (re-checked here)"
            if d.get("gamma_method") == "riccati":
                fail = (fail + "; " if fail else "") + "LMI failed, gamma_opt from the Riccati fallback"
            lines.append(
                f"| {row['case']} ({row['order']}) | {meth} | {_f(d['time']['median_s'])} | "
                f"{_f(d['time']['iqr_s'], '.2g')} | {d['ok']}/{d['attempts']} | {_f(ratio, '.5g')} | "
                f"{_f(d.get('norm_ratio'), '.5g')} | {_f(d.get('max_controller_pole'), '.2g')} | {fail} |"
            )
    for f in res.get("plant_build_failures", []):
        lines.append(
            f"\nNot benchmarked: {f['case']} — the design failed before its plant was built: {f['reason']}"
        )
    lines += [
        "",
        "### 2. Compiled once (Parameters) vs rebuilt before every solve",
        "",
        "| plant | call | rebuilt [s] | cached [s] | ratio | cvxpy compile rebuilt / cached [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in res.get("cache", {}).get("cases", []):
        if "error" in r:
            lines.append(f"| {r['case']} | {r['function']} | – | – | – | {r['error']} |")
            continue
        lines.append(
            f"| {r['case']} | {r['function']} | {_f(r['rebuilt']['median_s'])} | "
            f"{_f(r['cached']['median_s'])} | {_f(r['ratio_rebuilt_over_cached'], '.2f')} | "
            f"{_f(r['cvxpy_compile_s']['rebuilt'], '.3f')} / "
            f"{_f(r['cvxpy_compile_s']['cached'], '.4f')} |"
        )
    fam = res.get("family", {})
    if "workers" in fam:
        w = fam["workers"]
        lines += [
            "",
            f"### 3. Family: {fam['grid']} grid" + (f" ({fam['note']})" if fam.get("note") else ""),
            "",
            "| workers | wall [s] | median point [s] | pool overhead [s] | workers' CPU share |",
            "|---|---|---|---|---|",
        ]
        for k in ("1", "2"):
            r = w[k]
            lines.append(
                f"| {k} | {_f(r['wall_s'], '.1f')} | {_f(r['point_elapsed']['median_s'], '.2f')} | "
                f"{_f(r['overhead_s'], '.1f')} | {_f(r['cpu_share'], '.2f')} |"
            )
        lines += [
            "",
            f"Speed-up {w['speedup']:.2f}, efficiency {w['efficiency']:.2f}; a point took "
            f"{w['point_time_inflation']:.2f} x as long with two workers as with one.",
            "",
            "| points | wall, 2 workers [s] | s per point | how |",
            "|---|---|---|---|",
        ]
        for g in fam["grid_size"]:
            lines.append(f"| {g['points']} | {g['wall_s']:.0f} | {g['s_per_point']:.2f} | {g['kind']} |")
    po = res.get("plant_order", [])
    if po:
        lines += ["", "Time versus plant order (median [s] per method):", ""]
        orders = sorted({p["order"] for p in po})
        meths = [mm for mm in METHODS if any(p["method"] == mm for p in po)]
        lines.append("| method | " + " | ".join(f"n={o}" for o in orders) + " |")
        lines.append("|---|" + "---|" * len(orders))
        for mm in meths:
            cells = []
            for o in orders:
                v = [p["median_s"] for p in po if p["method"] == mm and p["order"] == o]
                cells.append(_f(float(np.median(v))) if v else "")
            lines.append(f"| {mm} | " + " | ".join(cells) + " |")
    prof = res.get("profile", {})
    if "phases" in prof:
        lines += [
            "",
            f"### 4. One grid point {prof['point']} ({prof['total_s']:.2f} s, outside the SDP solver "
            f"{100 * prof['outside_solver_share']:.1f} %)",
            "",
            "| phase | s | share |",
            "|---|---|---|",
        ]
        for ph in prof["phases"]:
            if ph["s"] >= 0.001:
                lines.append(f"| {ph['phase']} | {ph['s']:.3f} | {100 * ph['share']:.1f} % |")
        lp = prof.get("loops", {})
        lines.append("")
        lines.append(
            "Per loop: "
            + "; ".join(
                f"{k} {v['total_s']:.2f} s (SDP solver {v['sdp_solver_s']:.2f} s)" for k, v in lp.items()
            )
            + ". Riccati cross-check (design_axis default, off in a family): "
            + ", ".join(f"{k} {_f(v, '.3f')} s" for k, v in prof.get("riccati_cross_check_s", {}).items())
            + "."
        )
    pr = res.get("prototype", {})
    if "variants" in pr:
        lines += [
            "",
            f"Prototype speed-ups on the same point (monkeypatched in the run, {pr['repeats']} call(s) each, "
            f"original {pr['original']['median_s']:.2f} s):",
            "",
            "| variant | s | speed-up | gamma_opt change (vel, pos) | crossover change "
            "| largest SOS change |",
            "|---|---|---|---|---|---|",
        ]
        for v in pr["variants"]:

            def pair(d: dict[str, Any] | None, fmt: str = "+.1e") -> str:
                return ", ".join(_f(d.get(k), fmt) for k in ("velocity", "position")) if d else "–"

            lines.append(
                f"| {v['name']} | {v['time']['median_s']:.2f} | x{v['speedup']:.2f} | "
                f"{pair(v.get('gamma_opt_rel_change'))} | {pair(v.get('crossover_rel_change'))} | "
                f"{pair(v.get('sos_max_rel_change'), '.1e')} |"
            )
    rt = res.get("runtime", {})
    if "python_moving" in rt:
        lines += [
            "",
            f"### 5. Runtime step ({rt['table']}, {rt['sections']['velocity']} + "
            f"{rt['sections']['position']} sections)",
            "",
            f"- Python `CascadeRunner.step`: {rt['python_moving']['median_us']:.2f} us (parameters moving), "
            f"{rt['python_constant']['median_us']:.2f} us (constant parameters), median of "
            f"{rt['python_moving']['samples']} samples",
            f"- C `bench_step`: {_f(rt.get('c', {}).get('median_us', None), '.3f')} us "
            f"({rt.get('c', {}).get('what', rt.get('c', {}).get('skipped', ''))})",
        ]
    lines += ["", "### Targets", ""]
    for t in res.get("targets", []):
        state = {True: "met", False: "**not met**", None: "n/a"}[t["met"]]
        lines.append(f"- {t['target']}: {state}" + (f" ({t['note']})" if t.get("note") else ""))
    return "\n".join(lines) + "\n"


def res_duration(res: dict[str, Any]) -> str:
    d = res.get("duration_s")
    return "duration unknown" if d is None else f"{d:.0f} s"


def figures(res: dict[str, Any], out_dir: Path) -> list[str]:
    """Bar charts of time per solver and gamma ratio, scaling curves, the point profile."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    rows = res["solvers"]["cases"]
    methods = [m for m in METHODS if any(r["methods"].get(m, {}).get("attempts") for r in rows)]
    x = np.arange(len(rows))
    wdt = 0.8 / max(1, len(methods))
    for key, fname, ylabel, logy in (
        ("time", "solver_time.png", "wall time per call [s] (median, IQR bars)", True),
        ("gamma_ratio", "gamma_ratio.png", "gamma / best gamma on the plant", True),
    ):
        fig, ax = plt.subplots(figsize=(max(9, 0.9 * len(rows) + 4), 5))
        for j, m in enumerate(methods):
            vals, err, fail = [], [], []
            for r in rows:
                d = r["methods"].get(m, {})
                if key == "time":
                    v = d.get("time", {}).get("median_s") if d.get("attempts") else None
                    e = d.get("time", {}).get("iqr_s") if d.get("attempts") else None
                else:
                    v, e = d.get("gamma_ratio", d.get("gamma_opt_ratio")), None
                vals.append(np.nan if v is None else v)
                err.append(0.0 if e is None else e / 2)
                fail.append(bool(d.get("attempts")) and d.get("ok", 0) < d.get("attempts", 0))
            pos = x + (j - (len(methods) - 1) / 2) * wdt
            bars = ax.bar(pos, vals, wdt, yerr=err if key == "time" else None, label=m, capsize=2)
            for b, f, v in zip(bars, fail, vals):
                if f:
                    b.set_hatch("xx")
                    b.set_edgecolor("k")
                    if key != "time" and not np.isfinite(v):  # no controller at all: mark the slot
                        ax.plot(b.get_x() + b.get_width() / 2, 1.0, "kx", ms=6)
        ax.set_xticks(x, [r["case"] for r in rows], rotation=35, ha="right", fontsize=8)
        ax.set_ylabel(ylabel)
        if logy:
            ax.set_yscale("log")
        ax.set_title(
            "Time per call (hatched: some calls failed)"
            if key == "time"
            else "Gamma / best certified gamma (workflow: 5 % back-off by design; x: no controller)"
        )
        ax.legend(fontsize=7, ncol=2)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        fig.savefig(out_dir / fname, dpi=110)
        plt.close(fig)
        files.append(fname)
    fam = res.get("family", {})
    if "grid_size" in fam:
        fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
        gs = fam["grid_size"]
        for kind, mk in (("measured", "o"), ("extrapolated", "s")):
            pts = [g for g in gs if g["kind"].startswith(kind)]
            axs[0].loglog(
                [g["points"] for g in pts], [g["wall_s"] for g in pts], mk, label=f"2 workers, {kind}"
            )
        w = fam["workers"]
        n = w["1"]["points"]
        axs[0].loglog([n], [w["1"]["wall_s"]], "^", label="1 worker, measured")
        axs[0].set_xlabel("grid points")
        axs[0].set_ylabel("wall time [s]")
        axs[0].set_title(f"Family time vs grid size (speed-up 2/1 workers: {w['speedup']:.2f})")
        axs[0].legend(fontsize=8)
        axs[0].grid(alpha=0.3, which="both")
        curve = res.get("plant_order", [])
        for m in METHODS:
            pts = [p for p in curve if p["method"] == m]
            if pts:
                jit = 0.12 * (METHODS.index(m) - len(METHODS) / 2)
                axs[1].semilogy(
                    [p["order"] + jit for p in pts], [p["median_s"] for p in pts], "o", label=m, ms=5
                )
        axs[1].set_xlabel("generalized plant order (after minreal)")
        axs[1].set_ylabel("median wall time [s]")
        axs[1].set_title("Time vs plant order")
        axs[1].legend(fontsize=7)
        axs[1].grid(alpha=0.3, which="both")
        fig.tight_layout()
        fig.savefig(out_dir / "scaling.png", dpi=110)
        plt.close(fig)
        files.append("scaling.png")
    prof = res.get("profile", {})
    if "phases" in prof:
        ph = [p for p in prof["phases"] if p["s"] > 0][:14][::-1]
        fig, ax = plt.subplots(figsize=(9, 5))
        ax.barh([p["phase"] for p in ph], [p["s"] for p in ph])
        ax.set_xlabel("exclusive wall time [s]")
        ax.set_title(f"One grid point {prof['point']}: {prof['total_s']:.2f} s")
        ax.tick_params(axis="y", labelsize=7)
        fig.tight_layout()
        fig.savefig(out_dir / "profile.png", dpi=110)
        plt.close(fig)
        files.append("profile.png")
    return files


# ---------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="reduced run (about 2 minutes on an idle 2-core machine)"
    )
    ap.add_argument("--out", type=Path, default=Path("out/benchmarks"), help="output directory")
    ap.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="calls per solver and plant (default 3; quick: 3, axis plants 1)",
    )
    ap.add_argument(
        "--grid", type=int, default=None, help="side of the 1-vs-2-worker grid (default 20, quick 2)"
    )
    ap.add_argument("--sample", type=int, default=8, help="sampled points per worker for extrapolated sizes")
    ap.add_argument("--no-figures", action="store_true")
    a = ap.parse_args(argv)
    quick = a.quick
    repeats = a.repeats or 3
    n_side = a.grid or (2 if quick else 20)
    if repeats < 1 or n_side < 2:
        ap.error("--repeats must be >= 1 and --grid >= 2")
    out_dir = a.out
    out_dir.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {
        "command": " ".join([Path(sys.argv[0]).name] + (argv if argv is not None else sys.argv[1:])),
        "quick": quick,
        "started": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "machine": machine_info(),
        "git": git_state(),
        "load_average_start": load_average(),
        "cpu_share_main": {},
    }
    log(
        f"machine: {res['machine']['cpu_model']}, {res['machine']['usable_cores']} cores, "
        f"load {res['load_average_start']}"
    )

    gs = res["git"]
    log(
        f"lpv_hinf at {str(gs['commit'])[:10]} ({gs['subject']}); "
        f"uncommitted files under lpv_hinf/: {len(gs['dirty'])}"
    )
    paper = load_grid_file(ROOT / "grids" / "paper_axis.toml")
    stiff = load_grid_file(ROOT / "grids" / "stiff_axis.toml")
    centre = {g.name: tuple(len(v) // 2 for v in g.axes.values()) for g in (paper, stiff)}
    corners = {g.name: [(0, 0), tuple(len(v) - 1 for v in g.axes.values())] for g in (paper, stiff)}
    if quick:  # the centre of each grid
        which = {paper.name: [centre[paper.name]], stiff.name: [centre[stiff.name]]}
    else:  # paper: centre and two opposite corners; stiff: centre and the heavy/stiff corner
        which = {
            paper.name: [centre[paper.name], *corners[paper.name]],
            stiff.name: [centre[stiff.name], corners[stiff.name][1]],
        }
    options = family_options(paper)

    log("building the plants")
    build_failures: list[dict[str, Any]] = []
    cases = published_cases()
    cases += axis_cases(paper, "paper", which[paper.name], options, build_failures)
    cases += axis_cases(stiff, "stiff", which[stiff.name], family_options(stiff), build_failures)
    centre_axis = dict(grid_points(paper))[centre[paper.name]]
    cases += order_cases(centre_axis, f"paper{list(centre[paper.name])}", build_failures)
    res["plant_build_failures"] = build_failures
    res["cases"] = [{"case": c.name, "source": c.source, "order": c.order} for c in cases]

    def section(name: str, fn: Callable[[], Any]) -> Any:
        log(f"== {name}")
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            value = fn()
        except Exception as exc:  # noqa: BLE001 - keep the other sections' numbers
            traceback.print_exc()
            value = {"error": reason_of(exc)}
        wall = time.perf_counter() - t0
        # CPU this (single-threaded) process got while it was computing: < ~0.9 means a shared core
        res["cpu_share_main"][name] = (time.process_time() - c0) / wall if wall > 0 else None
        log(f"== {name} done in {wall:.1f} s (main process CPU share {res['cpu_share_main'][name]:.2f})")
        return value

    axis_repeats = 1 if quick else repeats
    res["solvers"] = section("1. solvers", lambda: bench_solvers(cases, repeats, axis_repeats, quick))
    by_name = {c.name: c for c in cases}
    paper_vel = next(c for c in cases if c.name.startswith("paper") and c.loop == "velocity")
    cache_cases = [(by_name[n], "hinfsyn_lmi") for n in ("sp_mixsyn", "sgc97", "sb10fd") if n in by_name]
    cache_cases.append((paper_vel, "lmi_gamma"))
    if not quick:
        cache_cases.append((paper_vel, "hinfsyn_lmi"))
    res["cache"] = section("2. compiled once vs rebuilt", lambda: bench_cache(cache_cases, max(2, repeats)))
    fam = section("3. family", lambda: bench_family(n_side, quick, a.sample))
    grid_and_results = None
    if isinstance(fam, tuple):
        res["family"], grid_and_results = fam
    else:
        res["family"] = fam
    if "solvers" in res and "cases" in res["solvers"]:
        res["plant_order"] = plant_order_curve(res["solvers"])
    res["profile"] = section(
        "4a. profile of one grid point", lambda: profile_point(paper, centre[paper.name], out_dir)
    )
    res["prototype"] = section(
        "4b. prototype speed-up", lambda: prototype_speedup(paper, centre[paper.name], 1 if quick else 3)
    )
    if grid_and_results is not None:
        g, r = grid_and_results
        res["runtime"] = section(
            "5. runtime step", lambda: bench_runtime(g, r, 5000 if quick else 50_000, out_dir)
        )
    res["targets"] = targets(res) if "cases" in res.get("solvers", {}) else []
    res["load_average_end"] = load_average()
    # the sections that compute in this process (in section 3 it only waits for the pool)
    shares = [v for k, v in res["cpu_share_main"].items() if v is not None and k[0] in "124"]
    load0 = (res["load_average_start"] or [0.0])[0]
    res["machine_loaded"] = {
        "loaded": bool(load0 > 0.5 or (shares and min(shares) < 0.85)),
        "rule": "1-min load average > 0.5 before the run, or the main process got < 85 % of a core "
        "in a section that computes in it (1, 2, 4)",
        "load_average_start": res["load_average_start"],
        "min_cpu_share_main": min(shares) if shares else None,
    }
    res["duration_s"] = time.perf_counter() - T_START
    res["figures"] = [] if a.no_figures else section("figures", lambda: figures(res, out_dir))
    write_json(out_dir / "results.json", res)
    (out_dir / "summary.md").write_text(summary_markdown(res))
    log(f"wrote {out_dir / 'results.json'}")
    for t in res["targets"]:
        state = {True: "MET", False: "NOT MET", None: "n/a"}[t["met"]]
        log(f"  target [{state}] {t['target']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
