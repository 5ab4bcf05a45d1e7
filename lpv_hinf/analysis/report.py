"""Text summary, JSON, figures and a self-contained HTML page of a verification run.

:func:`summary_text` is what ``lpv-hinf verify`` prints; :func:`write_report` writes
the ``--report DIR``:

* ``verify.json`` - every number per point (grid, mesh, box, delay, moving
  parameter, baseline), the check summary and the failed checks;
* ``moving.npz`` - the time series of the moving-parameter simulations;
* ``heat_<metric>.png`` - heatmaps over the grid, H-infinity schedule and PI
  baseline side by side; ``mesh_disk_margin.png`` over the refined mesh;
* ``worst_bode.png``, ``worst_steps.png`` - the loops at the worst point;
* ``moving_<case>.png`` - motor and link positions, twist, current and the
  inertia trajectory of each moving-parameter simulation;
* ``report.html`` - one page with all figures embedded (base64 data URIs), the
  summary and the table of failed checks;
* ``verified_table.h5`` - a copy of the table with ``/verification`` filled in.

Figures use matplotlib's non-interactive Agg backend.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..errors import LpvHinfError  # noqa: E402
from ..jsonfile import write_json  # noqa: E402
from ..lti.frequency import freqresp  # noqa: E402
from ..model.axis import _UNITS as PARAMETER_UNITS  # noqa: E402
from .metrics import _sens  # noqa: E402
from .plots import _simulate_quiet, _unstable_note, loop_is_stable, save_figure, settling_label  # noqa: E402
from .verify import VerifyResult, loops_at  # noqa: E402
from .verify_records import ComparedPoint, Comparison, GridRecord, MovingCase, PointMetrics  # noqa: E402

__all__ = [
    "HEATMAPS",
    "FIELD_LABELS",
    "failed_cells",
    "summary_text",
    "grid_array",
    "plot_heatmap",
    "plot_mesh",
    "plot_worst",
    "moving_figure",
    "plot_moving",
    "html_page",
    "write_report",
]

#: Heatmaps over the grid: (file stem, title, loop, field in the metrics record).
HEATMAPS = (
    ("disk_margin", "disk margin (velocity loop)", "velocity", "disk_margin"),
    ("disk_margin_position", "disk margin (position loop)", "position", "disk_margin"),
    ("sensitivity_peak", "||S||inf (velocity loop)", "velocity", "sensitivity_peak"),
    ("zeta_min", "zeta_min (all closed-loop poles)", "velocity", "zeta_min"),
    ("link_settling", "link 2 % settling x f_ar (velocity loop)", "velocity", "link_settling_far"),
    ("load_iae", "load IAE (velocity loop)", "velocity", "load_iae"),
)

#: Colour-bar label (quantity and unit) of each metric field of the heatmaps.
FIELD_LABELS = {
    "disk_margin": "balanced disk margin alpha [-]",
    "sensitivity_peak": "||S||inf [-]",
    "complementary_peak": "||T||inf [-]",
    "zeta_min": "smallest closed-loop damping ratio [-]",
    "link_settling_far": "link 2 % settling time x f_ar [-]",
    "load_iae": "IAE of the motor velocity after a 1 A load step [rad]",
    "noise_gain": "||C S||inf [A per rad/s]",
    "load_recovery_time": "load recovery time [s]",
}

#: The check (name after ``<scope>/<loop>/``) that judges each heatmap field.
FIELD_CHECKS = {
    "disk_margin": "disk_margin",
    "sensitivity_peak": "sensitivity_peak",
    "complementary_peak": "complementary_peak",
    "zeta_min": "zeta_min",
    "link_settling_far": "link_settling",
}


def _f(x: Any) -> float:
    if x is None:
        return math.nan
    if isinstance(x, str):
        return math.inf if x == "inf" else (-math.inf if x == "-inf" else math.nan)
    return float(x)


def _g(x: Any) -> str:
    v = _f(x)
    if math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.4g}"


def _g6(x: Any) -> str:
    v = _f(x)
    return _g(x) if not math.isfinite(v) else f"{v:.7g}"


# ---------------------------------------------------------------------------
# text
# ---------------------------------------------------------------------------


def summary_text(result: VerifyResult, *, max_failures: int = 30) -> str:
    """The summary printed by ``lpv-hinf verify``: one row per check, then the failures."""
    t = result.table
    shape = " x ".join(str(np.asarray(t.axes[n]).size) for n in t.parameter_names)
    lines = [
        f"verify {result.table_path}: {t.method} table, {shape} grid over {', '.join(t.parameter_names)}, "
        f"Ts = {t.sample_time:g} s, refine {result.refine}{' (quick)' if result.quick else ''}, "
        f"config: {result.config.source}",
        "",
    ]
    rows = result.check_summary()
    w = max([len(r.name) for r in rows] + [5])
    lines.append(f"{'check':<{w}}  {'points':>6}  {'failed':>6}  {'worst':>10}  {'limit':>12}  worst at")
    for r in rows:
        rel = f"< {_g(r.limit)}" if r.relation == "stable" else f"{r.relation} {_g(r.limit)}"
        tag = " (info)" if r.informational else ""
        worst = _g(r.worst_value) if r.relation != "stable" else _g6(r.worst_value)
        lines.append(
            f"{r.name:<{w}}  {r.evaluated:>6}  {r.failed:>6}  {worst:>10}  {rel:>12}  {r.worst_label}{tag}"
        )
    mv = result.moving_cases
    if mv:
        lines.append("")
        lines.append(
            "moving parameter:  case      growth  link err max [rad]  settled [rad]  twist peak [rad]  "
            "current peak [A]"
        )
        for name, c in mv.items():
            m = c.metrics
            lines.append(
                f"                   {name:<8} {_g(m.growth):>7}  {_g(m.link_error_max):>18}  "
                f"{_g(m.link_error_settled):>13}  {_g(m.twist_peak):>16}  {_g(m.current_peak):>16}"
            )
    for title, comp in _comparisons(result):
        lines.append("")
        lines.append(f"{title} (grid points where each is better):")
        for label, c in comp.items():
            lines.append(f"  {label:<28} H-inf {len(c.hinf_better):>3}   PI {len(c.pi_better):>3}")
    for n in result.notes:
        lines.append(f"note: {n}")
    lines.append("")
    failed = result.failed
    if failed:
        lines.append(f"FAILED: {len(failed)} check(s) at {len({_where(c) for c in failed})} place(s)")
        for c in failed[:max_failures]:
            lines.append(f"  FAIL {c.describe()}")
        if len(failed) > max_failures:
            lines.append(f"  ... and {len(failed) - max_failures} more (see the report's verify.json)")
    else:
        lines.append("PASSED: every check passes")
    return "\n".join(lines)


def _comparisons(result: VerifyResult) -> list[tuple[str, dict[str, Comparison]]]:
    """The yardstick comparisons that were run: (title, comparison)."""
    pairs = [
        ("H-infinity schedule vs the reference-tuned PI", result.comparison),
        (
            "H-infinity schedule vs the robust PI (same damping, disk margin, noise gain)",
            result.comparison_robust,
        ),
    ]
    return [(t, c) for t, c in pairs if c]


def _where(c: Any) -> str:
    return c.where()


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------


SOURCES = ("hinf", "pi", "robust_pi")


def _source_metrics(rec: GridRecord, source: str) -> PointMetrics | None:
    """The metrics of the H-infinity schedule (``"hinf"``) or of a PI yardstick at a grid point."""
    if source == "hinf":
        return rec.metrics
    if source not in SOURCES:
        raise ValueError(f"unknown source {source!r} (known: {', '.join(SOURCES)})")
    pi = rec.baseline if source == "pi" else rec.robust_baseline
    return None if pi is None else pi.metrics


def grid_array(result: VerifyResult, loop: str, field: str, *, source: str = "hinf") -> np.ndarray:
    """A metric over the grid (NaN where missing); ``source`` = ``"hinf"``, ``"pi"`` or ``"robust_pi"``."""
    t = result.table
    shape = tuple(np.asarray(t.axes[n]).size for n in t.parameter_names)
    out = np.full(shape, np.nan)
    for rec in result.grid:
        m = _source_metrics(rec, source)
        if m is None:
            continue
        out[rec.point.index] = m.value(loop, field)
    return out


def _as_2d(arr: np.ndarray, names: Sequence[str], axes: Mapping[str, np.ndarray]):
    """A 2-D slice for display: axis 0 vertical, axis 1 horizontal; 1-D grids get one row."""
    if arr.ndim == 1:
        return arr[None, :], [f"{names[0]}"], [np.asarray(axes[names[0]])], None
    if arr.ndim > 2:
        sl = tuple(slice(None) if k < 2 else arr.shape[k] // 2 for k in range(arr.ndim))
        fixed = ", ".join(
            f"{names[k]}={np.asarray(axes[names[k]])[arr.shape[k] // 2]:.4g}" for k in range(2, arr.ndim)
        )
        arr = arr[sl]
    else:
        fixed = None
    return arr, list(names[:2]), [np.asarray(axes[names[0]]), np.asarray(axes[names[1]])], fixed


def _colour_range(*arrays: np.ndarray, include: Sequence[float] = ()) -> tuple[float, float]:
    """Colour limits over the finite values (and ``include``), widened when (nearly) constant."""
    vals = np.concatenate([np.asarray(a, float).ravel() for a in arrays] + [np.asarray(include, float)])
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return 0.0, 1.0
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo <= 1e-6 * max(abs(lo), abs(hi), 1e-300):
        pad = 0.01 * max(abs(lo), abs(hi)) or 0.5
        lo, hi = lo - pad, hi + pad
    return lo, hi


def _param_label(name: str) -> str:
    unit = PARAMETER_UNITS.get(name)
    return f"{name} [{unit}]" if unit else name


def failed_cells(
    result: VerifyResult, scope: str, loop: str, field: str | None, *, kind: str = "grid"
) -> dict:
    """Grid (or mesh) indices where a check failed: ``{index: "UNSTABLE" | "FAIL"}``.

    ``scope`` is ``"grid"`` (H-infinity schedule), ``"baseline"`` (PI) or
    ``"mesh"``; a failed stability check marks the cell "UNSTABLE", a failed
    check of ``field`` marks it "FAIL".
    """
    want = FIELD_CHECKS.get(field or "")
    out: dict[tuple[int, ...], str] = {}
    for c in result.checks:
        if c.passed or c.point is None or c.point.kind != kind:
            continue
        if c.stage != scope or c.case is not None or c.loop != loop:
            continue
        idx = tuple(int(i) for i in c.point.index)
        if c.metric == "stable":
            out[idx] = "UNSTABLE"
        elif want is not None and c.metric == want and out.get(idx) != "UNSTABLE":
            out[idx] = "FAIL"
    return out


def missing_reasons(result: VerifyResult, loop: str, field: str, *, source: str = "hinf") -> dict:
    """Why a grid cell of ``field`` has no value: "unstable" or, for settling, "not settled"."""
    out: dict[tuple[int, ...], str] = {}
    for rec in result.grid:
        m = _source_metrics(rec, source)
        if m is None or not math.isnan(m.value(loop, field)):
            continue
        idx = tuple(int(i) for i in rec.point.index)
        lm = m.loop(loop)
        if not lm.stable:
            out[idx] = "unstable"
        elif field.startswith("link_settling") and lm.link is not None and not lm.link.settled:
            out[idx] = "not settled"
    return out


def _heat(
    ax: Any,
    arr: np.ndarray,
    names: Sequence[str],
    axes: Mapping[str, np.ndarray],
    vmin: float,
    vmax: float,
    title: str,
    marks: Mapping[tuple[int, ...], str] | None = None,
    missing: Mapping[tuple[int, ...], str] | None = None,
) -> Any:
    """Draw one heatmap; ``marks`` (grid index -> text) outlines failed cells in red.

    ``missing`` (grid index -> text) says why a cell has no value (e.g. "not settled").
    """
    a2, labels, vals, fixed = _as_2d(arr, names, axes)
    disp = np.where(np.isfinite(a2), a2, np.nan)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")
    im = ax.imshow(disp, origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap=cmap)
    if len(vals) == 1:
        ax.set_xticks(range(len(vals[0])), [f"{v:.4g}" for v in vals[0]], rotation=45, fontsize=7)
        ax.set_yticks([])
        ax.set_xlabel(_param_label(labels[0]))
        ax.set_ylabel("(one-parameter grid)")
    else:
        ax.set_yticks(range(len(vals[0])), [f"{v:.4g}" for v in vals[0]], fontsize=7)
        ax.set_xticks(range(len(vals[1])), [f"{v:.4g}" for v in vals[1]], rotation=45, fontsize=7)
        ax.set_ylabel(_param_label(labels[0]))
        ax.set_xlabel(_param_label(labels[1]))
    cell_marks: dict[tuple[int, int], str] = {}
    for idx, text in (marks or {}).items():
        if arr.ndim == 1:
            cell_marks[(0, idx[0])] = text
        elif all(idx[k] == arr.shape[k] // 2 for k in range(2, arr.ndim)):
            cell_marks[(idx[0], idx[1])] = text
    for i, j in cell_marks:
        ax.add_patch(
            matplotlib.patches.Rectangle(
                (j - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="#cf222e", lw=2.0, hatch="//", zorder=3
            )
        )
    why: dict[tuple[int, int], str] = {}
    for idx, text in (missing or {}).items():
        if arr.ndim == 1:
            why[(0, idx[0])] = text
        elif all(idx[k] == arr.shape[k] // 2 for k in range(2, arr.ndim)):
            why[(idx[0], idx[1])] = text
    if a2.size <= 120:
        for (i, j), v in np.ndenumerate(a2):
            mark = cell_marks.get((i, j))
            shown = _g(v) if np.isfinite(v) or (i, j) not in why else why[(i, j)]
            if mark is None:
                txt = shown
            else:
                txt = mark if shown.lower() == mark.lower() else f"{shown}\n{mark}"
            r, g, b, _ = im.cmap(im.norm(v)) if np.isfinite(v) else (0.85, 0.85, 0.85, 1.0)
            ink = "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "w"
            ax.text(
                j,
                i,
                txt,
                ha="center",
                va="center",
                fontsize=6 if mark is None else 6.5,
                color=ink if mark is None else "#8b0000",
                fontweight="normal" if mark is None else "bold",
                bbox=None
                if mark is None
                else {"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.85},
                zorder=4,
                in_layout=False,  # inside its cell: the layout need not measure it
            )
    note = (
        f"\nred: {len(cell_marks)} failed cell(s) (FAIL = this check, UNSTABLE = loop)" if cell_marks else ""
    )
    ax.set_title(title + (f"\n({fixed})" if fixed else "") + note, fontsize=9)
    return im


def plot_heatmap(result: VerifyResult, stem: str, title: str, loop: str, field: str, path: Path) -> Path:
    """One metric over the grid: H-infinity schedule and the PI yardsticks side by side.

    The robust PI (velocity loop only) is shown beside the reference-tuned PI.

    Cells where the metric's check (or the loop's stability) failed are outlined
    in red and labelled; grey cells have no value (e.g. an unstable loop).
    """
    t = result.table
    names = list(t.parameter_names)
    h = grid_array(result, loop, field)
    panels = [("H-inf schedule", h, "grid", "hinf")]
    for label, src, scope in (
        ("reference-tuned PI", "pi", "baseline"),
        ("robust PI (same zeta, disk margin, noise gain)", "robust_pi", "robust_pi"),
    ):
        a = grid_array(result, loop, field, source=src)
        if np.any(np.isfinite(a)) and not (src == "robust_pi" and loop != "velocity"):
            panels.append((label, a, scope, src))
    vmin, vmax = _colour_range(*[a for _, a, _, _ in panels])
    n = len(panels)
    fig, axs = plt.subplots(1, n, figsize=(5.2 * n + 0.8, 4.4), constrained_layout=True)
    axs = np.atleast_1d(axs)
    for k, (label, a, scope, src) in enumerate(panels):
        im_k = _heat(
            axs[k],
            a,
            names,
            t.axes,
            vmin,
            vmax,
            f"{label}: {title}",
            failed_cells(result, scope, loop, field),
            missing_reasons(result, loop, field, source=src),
        )
        if k == 0:
            im = im_k
    if n == 1:
        fig.suptitle("(PI yardsticks not run)", fontsize=8)
    cb = fig.colorbar(im, ax=list(axs), shrink=0.9)
    cb.set_label(FIELD_LABELS.get(field, field))
    return save_figure(fig, path, dpi=100)


def plot_gamma(result: VerifyResult, path: Path) -> Path | None:
    """gamma and the re-computed ||T_wz||inf / gamma of both loops over the grid."""
    t = result.table
    shape = tuple(np.asarray(t.axes[n]).size for n in t.parameter_names)
    g = {lp: np.full(shape, np.nan) for lp in ("velocity", "position")}
    r = {lp: np.full(shape, np.nan) for lp in ("velocity", "position")}
    for rec in result.grid:
        if rec.gamma is None:
            continue
        for lp in g:
            g[lp][rec.point.index] = rec.gamma[lp].gamma
            r[lp][rec.point.index] = rec.gamma[lp].ratio
    if not np.any(np.isfinite(g["velocity"])):
        return None
    names = list(t.parameter_names)
    fig, axs = plt.subplots(1, 4, figsize=(18, 4), constrained_layout=True)
    for k, lp in enumerate(g):
        a = g[lp]
        im = _heat(axs[2 * k], a, names, t.axes, *_colour_range(a), f"gamma ({lp} loop)")
        fig.colorbar(im, ax=axs[2 * k]).set_label("gamma stored in the table [-]")
        b = r[lp]
        limit = 1.0 + result.config.thresholds.gamma_rtol
        im = _heat(
            axs[2 * k + 1],
            b,
            names,
            t.axes,
            *_colour_range(b, include=(1.0, limit)),
            f"||T_wz||inf / gamma ({lp} loop), limit {limit:.3g}",
            failed_cells_gamma(result, lp),
        )
        fig.colorbar(im, ax=axs[2 * k + 1]).set_label("re-computed ||T_wz||inf / gamma [-]")
    fig.suptitle("gamma re-check over the grid", fontsize=10)
    return save_figure(fig, path, dpi=100)


def failed_cells_gamma(result: VerifyResult, loop: str) -> dict:
    """Grid indices where the gamma re-check of ``loop`` failed."""
    return {
        tuple(int(i) for i in c.point.index): "FAIL"
        for c in result.checks
        if not c.passed
        and c.point is not None
        and (c.stage, c.case, c.loop, c.metric) == ("grid", None, loop, "gamma_ratio")
    }


def plot_mesh(
    result: VerifyResult, path: Path, *, loop: str = "velocity", field: str = "disk_margin"
) -> Path:
    """A metric over the refined mesh, grid points included (circled)."""
    from .verify import refined_axes

    t = result.table
    names = list(t.parameter_names)
    ref = refined_axes(t, result.refine)
    shape = tuple(ref[n].size for n in names)
    arr = np.full(shape, np.nan)
    for rec in result.mesh:
        if rec.metrics is not None:
            arr[rec.point.index] = rec.metrics.value(loop, field)
    for rec in result.grid:
        if rec.metrics is not None:
            idx = tuple(
                i * (result.refine if np.asarray(t.axes[n]).size > 1 else 1)
                for i, n in zip(rec.point.index, names)
            )
            arr[idx] = rec.metrics.value(loop, field)
    fin = arr[np.isfinite(arr)]
    vmin, vmax = _colour_range(fin)
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    steps = [result.refine if np.asarray(t.axes[n]).size > 1 else 1 for n in names]
    marks: dict[tuple[int, ...], str] = {}
    for scope, kind in (("mesh", "mesh"), ("grid", "grid")):
        for idx, text in failed_cells(result, scope, loop, field, kind=kind).items():
            if kind == "grid":  # a grid point sits at index * refine of the mesh
                idx = tuple(i * st for i, st in zip(idx, steps))
            marks[idx] = text
    im = _heat(
        ax,
        arr,
        names,
        ref,
        vmin,
        vmax,
        f"{field} ({loop} loop) over the refined mesh (grid points circled)",
        marks,
    )
    a2, *_ = _as_2d(arr, names, ref)
    if arr.ndim >= 2:
        for i in range(0, a2.shape[0], result.refine if np.asarray(t.axes[names[0]]).size > 1 else 1):
            for j in range(0, a2.shape[1], result.refine if np.asarray(t.axes[names[1]]).size > 1 else 1):
                ax.plot(j, i, "o", mfc="none", mec="r", ms=10)
    fig.colorbar(im, ax=ax).set_label(FIELD_LABELS.get(field, field))
    return save_figure(fig, path, dpi=100)


def plot_worst(result: VerifyResult, bode_path: Path, step_path: Path) -> tuple[Path, Path] | None:
    """Bode plots (L, S, T of both loops) and step responses at the worst point."""
    w = result.worst
    if w is None:
        return None
    try:
        lp = loops_at(result, w.point)
    except LpvHinfError as exc:  # e.g. the point's cell needs a failed grid point
        result.notes.append(f"no figures of the worst point: {exc}")
        return None
    label = w.point.label()
    fig, axs = plt.subplots(2, 2, figsize=(12, 7), constrained_layout=True, sharex="col")
    for k, loop in enumerate(("velocity", "position")):
        L = lp.loop(loop).L
        S, T = _sens(L)
        Ts = float(L.dt)
        wv = np.logspace(-2, math.log10(0.999 * math.pi / Ts), 2000)
        for name, sys, st in (("L", L, "k"), ("S", S, "b"), ("T", T, "r")):
            try:
                h = freqresp(sys, wv).reshape(-1)
            except (ValueError, np.linalg.LinAlgError):
                continue
            axs[0, k].loglog(wv, np.abs(h), st, label=f"|{name}|")
            if name == "L":
                axs[1, k].semilogx(wv, np.degrees(np.unwrap(np.angle(h))), st, label="arg L")
        axs[0, k].axhline(1.0, color="0.6", lw=0.8)
        stable = loop_is_stable(lp.loop(loop).sys)
        axs[0, k].set_title(
            f"{loop} loop, discrete (Ts {Ts * 1e3:.3g} ms)" + ("" if stable else ": UNSTABLE")
        )
        if not stable:
            _unstable_note(axs[0, k], [f"{loop} closed loop"], ": |S|, |T| are not gains")
        axs[0, k].set_ylabel("magnitude [-]")
        axs[0, k].legend(fontsize=8)
        axs[1, k].set_xlabel("frequency [rad/s]")
        axs[1, k].set_ylabel("phase of L [deg]")
        axs[1, k].set_xlim(wv[0], wv[-1])
        for a in axs[:, k]:
            a.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"worst point: {label} ({w.name}): loop gain L, sensitivity S, complementary T", fontsize=10)
    save_figure(fig, bode_path, dpi=100)

    fig, axs = plt.subplots(2, 3, figsize=(15, 6.5), constrained_layout=True)
    cases = (
        (
            "velocity step (1 rad/s)",
            lp.velocity,
            0,
            ("motor_velocity", "link_velocity"),
            1.0,
            "velocity [rad/s]",
        ),
        (
            "velocity loop: load step (1 A)",
            lp.velocity,
            1,
            ("motor_velocity", "link_velocity"),
            2.0,
            "velocity deviation [rad/s]",
        ),
        (
            "position step (1 rad)",
            lp.position,
            0,
            ("motor_position", "link_position"),
            3.0,
            "position [rad]",
        ),
    )
    for col, (title, loop, inp, outs, tend, ylab) in enumerate(cases):
        stable = loop_is_stable(loop.sys)
        tt, y = _simulate_quiet(loop.sys, inp, tend)
        ref = 1.0 if inp == 0 else None
        for row, (out, who) in enumerate(zip(outs, ("motor", "link x Kr"))):
            ax = axs[row, col]
            yy = y[loop.index(out)]
            if stable:
                lo, hi = float(np.nanmin(yy)), float(np.nanmax(yy))
                if ref is not None:
                    lo, hi = min(lo, 0.0), max(hi, ref)
                pad = 0.06 * (hi - lo) if hi > lo else 0.5
                lo, hi = lo - pad, hi + pad
                lab = who + (f" ({settling_label(tt, yy, ref)})" if ref is not None else "")
                ax.plot(tt, yy, color="C0", label=lab)
            else:
                lo, hi = (-1.0, 2.0) if ref is not None else (-1.0, 1.0)
                vis = np.where(np.cumsum(~((yy >= lo) & (yy <= hi))) == 0, yy, np.nan)
                ax.plot(tt, vis, color="C0", label=f"{who}: UNSTABLE (clipped)")
                _unstable_note(ax, ["closed loop"], " (drawn until it leaves the axes)")
            if ref is not None:
                ax.axhline(ref, color="0.5", lw=0.7)
                ax.axhspan(0.98, 1.02, color="0.88", zorder=0, label="2 % band")
                ax.axhspan(0.99, 1.01, color="0.78", zorder=0, label="1 % band")
            ax.set_xlim(0.0, tend)
            ax.set_ylim(lo, hi)
            ax.set_title(f"{title}: {who.split()[0]}", fontsize=9)
            ax.set_xlabel("time [s]")
            quantity, unit = ylab.rsplit(" ", 1)
            ax.set_ylabel(f"motor {ylab}" if row == 0 else f"link {quantity} x Kr {unit}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="lower right" if ref is not None else "best")
    fig.suptitle(f"worst point: {label} (discrete loops at the table's sample time)", fontsize=10)
    save_figure(fig, step_path, dpi=100)
    return Path(bode_path), Path(step_path)


def moving_figure(case: str, data: MovingCase) -> Any:
    """The figure of one moving-parameter simulation (returned, not saved).

    Rows: reference, motor and link positions; twist velocity; link tracking
    error and twist; link inertia and current.
    """
    s = data.series
    if s is None:
        raise LpvHinfError(f"moving parameter ({case}): no simulation to draw ({data.error or 'not run'})")
    t = s.t
    fig, axs = plt.subplots(4, 1, figsize=(11, 10), sharex=True, constrained_layout=True)
    axs[0].plot(t, s.reference, color="0.5", lw=1.0, label="reference")
    axs[0].plot(t, s.motor_position, label="motor")
    axs[0].plot(t, s.link_position, "--", label="link (Kr theta_l)")
    axs[0].set_ylabel("position [rad]")
    axs[0].legend(fontsize=8, loc="upper right")
    axs[1].plot(t, s.twist_velocity, label="twist velocity omega_m - Kr omega_l")
    axs[1].set_ylabel("twist velocity [rad/s]")
    axs[1].legend(fontsize=8, loc="upper right")
    axs[2].plot(t, s.link_position - s.reference, label="link tracking error Kr theta_l - ref")
    axs[2].plot(t, s.twist, label="twist Kr delta")
    axs[2].set_ylabel("error, twist [rad]")
    axs[2].legend(fontsize=8, loc="upper right")
    axs[3].plot(t, s.parameters["link_inertia"], "k", label="link inertia")
    axs[3].set_ylabel("link inertia [kg m^2]")
    axs[3].set_xlabel("time [s]")
    ax2 = axs[3].twinx()
    ax2.plot(t, s.current, color="tab:red", lw=0.6, alpha=0.6, label="current")
    ax2.set_ylabel("current [A]", color="tab:red")
    for a in axs:
        a.grid(True, alpha=0.3)
    m = data.metrics
    fig.suptitle(
        f"moving parameter ({case}): growth {_g(m.growth)}, settled link error "
        f"{_g(m.link_error_settled)} rad, twist peak {_g(m.twist_peak)} rad (motor-side angles)",
        fontsize=10,
    )
    return fig


def plot_moving(case: str, data: MovingCase, path: Path) -> Path:
    """Save :func:`moving_figure` as PNG."""
    return save_figure(moving_figure(case, data), path, dpi=100)


# ---------------------------------------------------------------------------
# HTML
# ---------------------------------------------------------------------------


def _img(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(Path(path).name)}"/>'
        f"<figcaption>{html.escape(Path(path).name)}</figcaption></figure>"
    )


def html_page(result: VerifyResult, figures: Sequence[Path]) -> str:
    """One self-contained HTML page: verdict, failed checks, check summary, comparison, figures."""
    esc = html.escape
    verdict = "PASSED" if result.passed else f"FAILED ({len(result.failed)} checks)"
    color = "#1a7f37" if result.passed else "#cf222e"
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>lpv-hinf verify</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1400px}"
        "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 6px}"
        "th{background:#f3f3f3}img{max-width:100%}figure{margin:1em 0}.fail{color:#cf222e}"
        "</style></head><body>",
        f"<h1>Verification of {esc(result.table_path)}</h1>",
        f"<p style='font-size:20px;color:{color}'><b>{verdict}</b></p>",
        f"<pre>{esc(summary_text(result, max_failures=0))}</pre>",
        "<h2>Failed checks</h2>",
    ]
    failed = result.failed
    if failed:
        parts.append("<table><tr><th>check</th><th>point</th><th>value</th><th>limit</th><th>note</th></tr>")
        for c in failed:
            lim = "< 1" if c.relation == "stable" else f"{c.relation} {_g(c.limit)}"
            where = c.where()
            parts.append(
                f"<tr class='fail'><td>{esc(c.name)}</td><td>{esc(where)}</td><td>{_g(c.value)}</td>"
                f"<td>{esc(lim)}</td><td>{esc(c.note)}</td></tr>"
            )
        parts.append("</table>")
    else:
        parts.append("<p>none</p>")
    info = [c for c in result.checks if c.informational and not c.passed]
    if info:
        parts.append(f"<h2>PI baseline and other informational checks that do not pass ({len(info)})</h2>")
        parts.append("<table><tr><th>check</th><th>point</th><th>value</th><th>limit</th></tr>")
        for c in info[:300]:
            lim = "< 1" if c.relation == "stable" else f"{c.relation} {_g(c.limit)}"
            where = c.where()
            parts.append(
                f"<tr><td>{esc(c.name)}</td><td>{esc(where)}</td><td>{_g(c.value)}</td><td>{esc(lim)}</td></tr>"
            )
        parts.append("</table>")
    for title, comp in _comparisons(result):
        parts.append(
            f"<h2>{esc(title)}</h2><table><tr><th>metric</th><th>better</th>"
            "<th>points where H-inf is better</th><th>points where PI is better</th></tr>"
        )
        for label, c in comp.items():

            def pts(rows: list[ComparedPoint]) -> str:
                return ", ".join(f"{tuple(r.index)}: {_g(r.hinf)} vs {_g(r.pi)}" for r in rows) or "-"

            parts.append(
                f"<tr><td>{esc(label)}</td><td>{c.better}</td><td>{esc(pts(c.hinf_better))}</td>"
                f"<td>{esc(pts(c.pi_better))}</td></tr>"
            )
        parts.append("</table>")
    parts.append("<h2>Figures</h2>")
    for p in figures:
        parts.append(_img(p))
    parts.append("</body></html>")
    return "\n".join(parts)


# ---------------------------------------------------------------------------
# the report directory
# ---------------------------------------------------------------------------


def _verification_arrays(result: VerifyResult) -> dict[str, np.ndarray]:
    """Grid-shaped results for ``/verification`` of the verified table copy."""
    out: dict[str, np.ndarray] = {}
    for loop in ("velocity", "position"):
        for f in (
            "stable",
            "disk_margin",
            "sensitivity_peak",
            "complementary_peak",
            "zeta_min",
            "gain_margin",
            "phase_margin",
            "load_iae",
            "link_settling_far",
        ):
            a = grid_array(result, loop, f)
            out[f"{loop}_{f}"] = a
    t = result.table
    shape = tuple(np.asarray(t.axes[n]).size for n in t.parameter_names)
    for loop in ("velocity", "position"):
        g = np.full(shape, np.nan)
        for rec in result.grid:
            if rec.gamma is not None:
                g[rec.point.index] = rec.gamma[loop].norm
        out[f"{loop}_closed_loop_norm_recomputed"] = g
    fails = np.zeros(shape, dtype=np.int64)
    for c in result.failed:
        if c.point is not None and c.point.kind == "grid" and c.stage in ("grid", "delay", "box"):
            fails[tuple(c.point.index)] += 1
    out["failed_checks"] = fails
    return out


def _figure_task(
    fn_name: str, args: tuple[Any, ...], names: tuple[str, ...]
) -> tuple[Any, dict[str, bytes], list]:
    """Draw one figure of the report (in a worker) into a temporary directory.

    Returns what ``fn_name(*args, *paths)`` returned (paths as file names), the PNG
    files' bytes by name and the notes it added to the result.
    """
    import tempfile

    result = next((a for a in args if isinstance(a, VerifyResult)), None)
    n0 = len(result.notes) if result is not None else 0
    with tempfile.TemporaryDirectory() as tmp:
        value = globals()[fn_name](*args, *(Path(tmp) / n for n in names))
        files = {n: (Path(tmp) / n).read_bytes() for n in names if (Path(tmp) / n).is_file()}
    if isinstance(value, Path):
        value = value.name
    elif isinstance(value, tuple):
        value = tuple(v.name for v in value)
    return value, files, (result.notes[n0:] if result is not None else [])


def _draw_figures(
    result: VerifyResult, d: Path, executor: Any, meanwhile: Callable[[], Any] | None = None
) -> list[Path]:
    """Every figure of the report, in the page's order; on ``executor`` when given.

    A worker returns the PNG bytes (written here, so a remote worker needs no access to
    ``d``) and the notes its figure added; :data:`~lpv_hinf.analysis.plots.FIGURE_HOOKS`
    run only for figures drawn in this process.  ``meanwhile`` runs here before the
    figures are collected (before they are drawn when there is no executor), so it sees
    the result without the figures' notes either way.
    """
    jobs: list[tuple[str, tuple[Any, ...], tuple[str, ...]]] = [
        ("plot_heatmap", (result, stem, title, loop, field), (f"heat_{stem}.png",))
        for stem, title, loop, field in HEATMAPS
    ]
    jobs.append(("plot_gamma", (result,), ("heat_gamma.png",)))
    if result.mesh:
        jobs.append(("plot_mesh", (result,), ("mesh_disk_margin.png",)))
    jobs.append(("plot_worst", (result,), ("worst_bode.png", "worst_steps.png")))
    for name, c in result.moving_cases.items():
        if c.series is not None:
            jobs.append(("plot_moving", (name, c), (f"moving_{name}.png",)))
    if executor is None:
        if meanwhile is not None:
            meanwhile()
        values = [globals()[fn](*args, *(d / n for n in names)) for fn, args, names in jobs]
    else:
        futures = [executor.submit(_figure_task, *job) for job in jobs]
        if meanwhile is not None:
            meanwhile()  # while the workers draw
        values = []
        for fut in futures:
            value, files, notes = fut.result()
            for n, data in files.items():
                (d / n).write_bytes(data)
            result.notes.extend(notes)
            values.append(value)
    figures: list[Path] = []
    for v in values:
        if v is not None:
            figures += [d / Path(x).name for x in (v if isinstance(v, tuple) else (v,))]
    return figures


def write_report(result: VerifyResult, directory: str | Path, *, executor: Any = None) -> dict[str, Any]:
    """Write JSON, NPZ, PNG figures, the HTML page and the verified table copy into ``directory``.

    ``executor`` (a ``concurrent.futures.Executor``, e.g. the one the checks ran on)
    draws the figures in parallel; the files are the same either way.

    Returns
    -------
    dict
        ``{"json": path, "html": path, "npz": path or None, "table": path or None,
        "figures": [paths]}``.
    """
    from ..implement.table import write_table

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    jpath = d / "verify.json"
    figures = _draw_figures(result, d, executor, lambda: write_json(jpath, result.to_json()))
    npz = None
    arrays: dict[str, np.ndarray] = {}
    for name, c in result.moving_cases.items():
        if c.series is None:
            continue
        for k, v in c.series.signals().items():
            arrays[f"{name}/{k}"] = np.asarray(v)
    if arrays:
        npz = d / "moving.npz"
        np.savez_compressed(npz, **arrays)
    tpath = None
    try:
        import dataclasses

        t = result.table
        ver = dict(t.verification)
        ver.update(_verification_arrays(result))
        attrs = dict(t.verification_attrs)
        attrs.update(
            {f"threshold_{k}": float(v) for k, v in dataclasses.asdict(result.config.thresholds).items()}
        )
        attrs.update(
            {
                "passed": bool(result.passed),
                "refine": int(result.refine),
                "quick": bool(result.quick),
                "source": f"lpv-hinf verify ({result.config.source})",
            }
        )
        write_table(
            d / "verified_table.h5", dataclasses.replace(t, verification=ver, verification_attrs=attrs)
        )
        tpath = d / "verified_table.h5"
    except Exception as exc:  # noqa: BLE001 - the copy is a convenience; the report stands without it
        result.notes.append(f"verified table copy not written: {exc}")
    hpath = d / "report.html"
    hpath.write_text(html_page(result, figures), encoding="utf-8")
    return {"json": jpath, "html": hpath, "npz": npz, "table": tpath, "figures": figures}
