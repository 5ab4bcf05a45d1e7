"""Figures people look at: weights against S and T, step and load responses, Bode plots.

All functions take plain controllers / loops and write one PNG each
(matplotlib with the non-interactive Agg backend); they return the path.

Conventions shared by every figure:

* every axes has a labelled x and y axis with units, a title and finite limits;
* a curve is ``(label, loop or controller, matplotlib style)`` (:data:`Curve`),
  so a new yardstick is one more entry in a list; :func:`continuous_style` and
  :func:`discrete_style` give continuous loops solid lines and discrete loops
  thin dashed lines of the same colour;
* an unstable loop is simulated with floating-point warnings silenced, drawn
  until it leaves the range of the stable traces, and named "UNSTABLE" in the
  legend and on the axes, so the axes stay readable;
* before a figure is saved, every function in :data:`FIGURE_HOOKS` is called
  with the figure and the path (tests use this to inspect the axes).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import control
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import LogLocator  # noqa: E402

from ..lti.frequency import freqresp  # noqa: E402
from .loops import ClosedLoop  # noqa: E402
from .metrics import simulate, slowest_time_constant  # noqa: E402

__all__ = [
    "Curve",
    "FIGURE_HOOKS",
    "save_figure",
    "continuous_style",
    "discrete_style",
    "loop_is_stable",
    "step_at_times",
    "settling_label",
    "freq_mag",
    "plot_weights",
    "plot_responses",
    "plot_bode",
    "plot_prefilter_front",
    "plot_tradeoff",
]

Curve = tuple[str, ClosedLoop, dict]  # label, loop, matplotlib style

#: Called as ``hook(fig, path)`` just before a figure is written (and closed).
FIGURE_HOOKS: list[Callable[[Figure, Path], None]] = []

UNSTABLE_COLOR = "#8b0000"
_NOTE_BOX = {"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": UNSTABLE_COLOR, "alpha": 0.9}


def save_figure(fig: Figure, path: str | Path, *, dpi: int = 110) -> Path:
    """Run :data:`FIGURE_HOOKS`, write ``fig`` as PNG and close it."""
    path = Path(path)
    try:
        for ax in fig.axes:  # minor ticks at 2 and 5 per decade: readable, and much faster to lay out
            for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
                if scale == "log":
                    axis.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0), numticks=30))
        for hook in list(FIGURE_HOOKS):
            hook(fig, path)
        fig.savefig(path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def continuous_style(color: str) -> dict[str, Any]:
    """Style of a continuous-time loop: a wide translucent solid line."""
    return {"color": color, "linestyle": "-", "linewidth": 3.2, "alpha": 0.45}


def discrete_style(color: str) -> dict[str, Any]:
    """Style of a discrete-time loop: thin, dashed, opaque, visible on top of its continuous twin."""
    return {"color": color, "linestyle": (0, (4, 2)), "linewidth": 1.1, "alpha": 1.0}


# ---------------------------------------------------------------------------
# numerics for the figures (no metric definitions: those live in metrics.py)
# ---------------------------------------------------------------------------


def _is_discrete(sys: control.LTI) -> bool:
    return bool(sys.isdtime(strict=True))


def loop_is_stable(sys: control.StateSpace) -> bool:
    """All poles in the open left half plane (continuous) or inside the unit circle (discrete)."""
    A = np.asarray(sys.A, float)
    if A.size == 0:
        return True
    with np.errstate(all="ignore"):
        ev = np.linalg.eigvals(A)
    if not np.all(np.isfinite(ev)):
        return False
    return bool(np.max(np.abs(ev)) < 1.0) if _is_discrete(sys) else bool(np.max(ev.real) < 0.0)


def step_at_times(sys: control.StateSpace, u_index: int, times: np.ndarray) -> np.ndarray:
    """Exact unit-step response of every output at arbitrary ``times`` (outputs x times).

    Continuous: ``x(t) = int_0^t e^{A s} ds b`` from the exponential of the
    augmented matrix ``[[A, b], [0, 0]]``; discrete: ``x[k] = sum_{j<k} A^j b`` from
    the power of ``[[A, b], [0, 1]]`` (``times`` rounded down to samples).  Used for
    the long-horizon tail plots, where a fixed-step simulation would take too long.
    Overflowing values (unstable loops) come back as NaN, without warnings.
    """
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    b, d = B[:, u_index], D[:, u_index]
    n = A.shape[0]
    times = np.asarray(times, float)
    if n == 0:
        return np.repeat(d[:, None], times.size, axis=1)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = b
    out = np.full((C.shape[0], times.size), np.nan)
    with np.errstate(all="ignore"):
        for i, t in enumerate(times):
            try:
                if _is_discrete(sys):
                    M[n, n] = 1.0
                    k = int(math.floor(t / float(sys.dt) + 1e-9))
                    x = np.linalg.matrix_power(M, k)[:n, n]
                else:
                    x = sla.expm(M * t)[:n, n]
            except (ValueError, OverflowError, np.linalg.LinAlgError):
                continue
            y = C @ x + d
            out[:, i] = np.where(np.isfinite(y), y, np.nan)
    return out


def _simulate_quiet(sys: control.StateSpace, u_index: int, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`metrics.simulate` with overflow warnings silenced and non-finite values as NaN."""
    with np.errstate(all="ignore"):
        t, y = simulate(sys, u_index, t_end)
        y = np.where(np.isfinite(y) & (np.abs(y) < 1e100), y, np.nan)
    return t, y


def _settling(t: np.ndarray, y: np.ndarray, reference: float, band: float) -> float | None:
    """First time after which ``y`` stays within ``band`` of ``reference``; None if not settled on ``t``."""
    bad = ~(np.abs(y - reference) <= band * abs(reference))
    if not bad.any():
        return 0.0
    last = int(np.nonzero(bad)[0][-1])
    return None if last + 1 >= t.size else float(t[last + 1])


def settling_label(t: np.ndarray, y: np.ndarray, reference: float) -> str:
    """``"2 % 0.18 s, 1 % not settled in 1 s"``: settling about the reference on the plotted horizon."""
    parts = []
    for band, name in ((0.02, "2 %"), (0.01, "1 %")):
        ts = _settling(t, y, reference, band)
        parts.append(f"{name} {ts:.3g} s" if ts is not None else f"{name} not settled in {t[-1]:.3g} s")
    return ", ".join(parts)


def _unstable_note(ax: Any, names: Sequence[str], suffix: str = "") -> None:
    """A boxed note in the top-left corner naming the unstable loops of an axes."""
    if names:
        ax.text(
            0.01,
            0.97,
            "UNSTABLE: " + ", ".join(names) + suffix,
            transform=ax.transAxes,
            color=UNSTABLE_COLOR,
            fontsize=7.5,
            fontweight="bold",
            va="top",
            bbox=_NOTE_BOX,
            zorder=10,
        )


def _mark_nyquist(ax: Any, wn: float) -> None:
    ax.axvline(wn, color="0.5", lw=0.8, ls=":")
    ax.text(
        wn,
        0.03,
        "Nyquist ",
        rotation=90,
        fontsize=7,
        color="0.35",
        ha="right",
        va="bottom",
        transform=ax.get_xaxis_transform(),
    )


def _padded(lo: float, hi: float, frac: float = 0.06) -> tuple[float, float]:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return -1.0, 1.0
    if hi - lo < 1e-12 * max(1.0, abs(hi)):
        lo, hi = lo - 0.5 * max(abs(lo), 1.0), hi + 0.5 * max(abs(hi), 1.0)
    pad = frac * (hi - lo)
    return lo - pad, hi + pad


def _visible_part(y: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, int | None]:
    """``y`` up to the first sample that leaves [lo, hi] (NaN after); index of that sample or None."""
    inside = (y >= lo) & (y <= hi)
    out_idx = np.nonzero(~inside)[0]
    if out_idx.size == 0:
        return y, None
    k = int(out_idx[0])
    v = np.array(y, float)
    v[k:] = np.nan
    return v, k


# ---------------------------------------------------------------------------
# frequency responses
# ---------------------------------------------------------------------------


def freq_mag(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    """|sys(jw)| (or |sys(e^{jwTs})| for discrete systems)."""
    return np.abs(freqresp(sys, w))


def _corner_frequencies(*systems: control.LTI) -> np.ndarray:
    ss = [control.ss(s) for s in systems if s is not None]
    out = [_root_frequencies(np.linalg.eigvals(np.asarray(s.A, float)), s) for s in ss if s.nstates]
    a = np.concatenate(out) if out else np.array([1.0])
    a = a[np.isfinite(a) & (a > 1e-6)]
    if a.size == 0:
        # every pole an integrator (a PI: its only corner is its zero); with no zero either, 1 rad/s
        z = [_root_frequencies(np.asarray(control.zeros(s), complex), s) for s in ss]
        a = np.concatenate(z) if z else np.array([])
        a = a[np.isfinite(a) & (a > 1e-6)]
    return a if a.size else np.array([1.0])


def _root_frequencies(r: np.ndarray, ss: control.StateSpace) -> np.ndarray:
    """|continuous equivalent| of poles or zeros (discrete ones through log(z) / dt)."""
    if _is_discrete(ss):
        r = r[np.abs(r) > 0]
        r = np.log(r.astype(complex)) / float(ss.dt)
    return np.abs(r)


def _sens(L: control.LTI) -> tuple[control.StateSpace, control.StateSpace]:
    one = control.ss([], [], [], [[1.0]], L.dt if _is_discrete(L) else 0)
    S = control.feedback(one, control.ss(L))
    return S, one - S


def _peak(w: np.ndarray, mag: np.ndarray) -> str:
    i = int(np.nanargmax(mag))
    return f"peak {mag[i]:.3g} at {w[i]:.3g} rad/s"


def plot_weights(
    G: control.LTI,
    K: control.LTI,
    WS: control.LTI,
    WT: control.LTI | None,
    path: str | Path,
    *,
    title: str,
    S_target: control.LTI | None = None,
    T_target: control.LTI | None = None,
    gamma: float | None = None,
    discrete_loop: control.LTI | None = None,
) -> Path:
    """|S| against gamma/|W_S| and |T| against gamma/|W_T| for the designed loop.

    The H-infinity design guarantees ``|S| <= gamma / |W_S|`` and
    ``|T| <= gamma / |W_T|`` (with ``gamma`` the level the controller achieves),
    so those are the bounds drawn; without ``gamma`` the bounds are ``1/|W|``.
    ``discrete_loop`` (the loop transfer function ``L`` of the sampled loop) adds
    its |S| and |T| up to the Nyquist frequency (flagged when that closed loop is
    unstable: then they bound nothing).

    Parameters
    ----------
    G, K : LTI
        Plant and controller of the continuous loop ``L = K G``.
    WS, WT : LTI
        The sensitivity and complementary-sensitivity weights (``WT`` may be None).
    path : str or Path
    title : str
    S_target, T_target : LTI, optional
        The target shapes the weights were built from.
    gamma : float, optional
        The H-infinity level the controller achieves (``SynthesisResult.gamma``).
    discrete_loop : LTI, optional
        Discrete loop transfer function at its sample time.

    Returns
    -------
    Path
    """
    L = control.series(control.ss(K), control.ss(G))
    S, T = _sens(L)
    g = 1.0 if gamma is None else float(gamma)
    corners = _corner_frequencies(G, K, WS, WT, S)
    hi = corners.max() * 10
    if discrete_loop is not None:
        hi = max(hi, math.pi / float(discrete_loop.dt))
    w = np.logspace(math.log10(max(1e-3, corners.min() / 10)), math.log10(hi), 2000)
    bound = "bound 1/|W_{}|" if gamma is None else f"bound gamma/|W_{{}}| (gamma = {g:.4g})"
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    mS = freq_mag(S, w)
    mT = freq_mag(T, w)
    axs[0].loglog(w, mS, "k", lw=1.8, label=f"|S| continuous ({_peak(w, mS)})")
    axs[0].loglog(w, g / freq_mag(WS, w), "r--", label=bound.format("S"))
    if S_target is not None:
        axs[0].loglog(w, freq_mag(S_target, w), "b:", label="target S*")
    axs[1].loglog(w, mT, "k", lw=1.8, label=f"|T| continuous ({_peak(w, mT)})")
    if WT is not None:
        axs[1].loglog(w, g / freq_mag(WT, w), "r--", label=bound.format("T"))
    if T_target is not None:
        axs[1].loglog(w, freq_mag(T_target, w), "b:", label="target T*")
    d_ok = True
    if discrete_loop is not None:
        Ts = float(discrete_loop.dt)
        wn = math.pi / Ts
        wd = w[w < 0.999 * wn]
        Sd, Td = _sens(control.ss(discrete_loop))
        d_ok = loop_is_stable(Sd)
        for a, sys, name in ((axs[0], Sd, "S"), (axs[1], Td, "T")):
            m = freq_mag(sys, wd)
            what = _peak(wd, m) if d_ok else "closed loop UNSTABLE: not a gain"
            a.loglog(
                wd,
                m,
                color="C2",
                ls=(0, (4, 2)),
                lw=1.1,
                label=f"|{name}| discrete, Ts {Ts * 1e3:.3g} ms ({what})",
            )
            _mark_nyquist(a, wn)

    for a, t in zip(
        axs, ("sensitivity |S| = |1 / (1 + L)|", "complementary sensitivity |T| = |L / (1 + L)|")
    ):
        a.axhline(1.0, color="0.6", lw=0.6)
        a.set_xlabel("frequency [rad/s]")
        a.set_ylabel("magnitude [-]")
        unstable_d = not d_ok
        a.set_title(
            t + ("\nthe discrete closed loop is UNSTABLE: its |S|, |T| bound nothing" if unstable_d else "")
        )
        if unstable_d:
            a.title.set_color(UNSTABLE_COLOR)
        a.set_xlim(w[0], w[-1])
        lo = min(np.nanmin(line.get_ydata()) for line in a.get_lines() if len(line.get_ydata()) > 2)
        hi_y = max(np.nanmax(line.get_ydata()) for line in a.get_lines() if len(line.get_ydata()) > 2)
        a.set_ylim(max(lo / 2, 1e-8), min(hi_y * 2, 1e8))
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_bode(
    panels: Sequence[tuple[str, str, Sequence[tuple[str, control.LTI, dict]]]],
    path: str | Path,
    *,
    title: str,
) -> Path:
    """Magnitude and phase of controllers, one column per panel.

    Parameters
    ----------
    panels : sequence of (panel title, magnitude unit, curves)
        ``curves`` are ``(label, controller, style)``; a controller may be
        continuous or discrete (drawn up to its Nyquist frequency, marked).
    path : str or Path
    title : str
    """
    n = len(panels)
    fig, axs = plt.subplots(2, n, figsize=(6 * n, 6.5), sharex="col", constrained_layout=True, squeeze=False)
    for k, (ptitle, unit, curves) in enumerate(panels):
        ss = [control.ss(K) for _, K, _ in curves]
        corners = _corner_frequencies(*ss)
        nyq = [math.pi / float(s.dt) for s in ss if _is_discrete(s)]
        lo = max(1e-3, min(1e-2, corners.min() / 10))
        hi = max([corners.max() * 10] + nyq)
        w = np.logspace(math.log10(lo), math.log10(hi), 2000)
        for (label, _, style), s in zip(curves, ss):
            ww = w[w < 0.999 * math.pi / float(s.dt)] if _is_discrete(s) else w
            h = freqresp(s, ww).reshape(-1)
            axs[0, k].loglog(ww, np.abs(h), label=label, **style)
            axs[1, k].semilogx(ww, np.degrees(np.unwrap(np.angle(h))), label=label, **style)
        for wn in sorted(set(nyq)):
            for a in axs[:, k]:
                _mark_nyquist(a, wn)
        axs[0, k].set_title(ptitle)
        axs[0, k].set_ylabel(f"magnitude [{unit}]")
        axs[1, k].set_ylabel("phase [deg]")
        axs[1, k].set_xlabel("frequency [rad/s]")
        axs[1, k].set_xlim(w[0], w[-1])
        for a in axs[:, k]:
            a.grid(True, which="both", alpha=0.3)
        axs[0, k].legend(fontsize=7)
    fig.suptitle(title)
    return save_figure(fig, path)


# ---------------------------------------------------------------------------
# time responses
# ---------------------------------------------------------------------------


def _response_limits(traces: Sequence[np.ndarray], stable: Sequence[bool], reference: float | None) -> tuple:
    vals = [y[np.isfinite(y)] for y, ok in zip(traces, stable) if ok]
    vals = [v for v in vals if v.size]
    if vals:
        allv = np.concatenate(vals)
        lo, hi = float(allv.min()), float(allv.max())
        if reference is not None:
            lo, hi = min(lo, 0.0, reference), max(hi, reference)
        return _padded(lo, hi)
    # nothing stable: a window around the reference (or the start of the first trace)
    scale = abs(reference) if reference else 1.0
    return -1.0 * scale, 2.0 * scale


def plot_responses(
    panels: Sequence[tuple[str, Iterable[Curve]]],
    path: str | Path,
    *,
    outputs: tuple[str, str],
    input_index: int = 0,
    t_end: float = 1.0,
    ylabel: str = "",
    title: str = "",
    reference: float | None = 1.0,
    output_labels: tuple[str, str] = ("motor", "link"),
    row_ylabels: tuple[str, str] | None = None,
    tail_output: str | None = None,
    tail_ylabel: str | None = None,
    tail: bool = True,
    tail_factor: float = 6.0,
    tail_max: float = 100.0,
) -> Path:
    """Step responses (reference or load) of several loops, one column per case.

    Rows: ``outputs[0]`` (motor), ``outputs[1]`` (link) over ``t_end``, and (with
    ``tail``) the absolute error ``|reference - y|`` (or ``|y|`` for a load step) of
    ``tail_output`` (default ``outputs[1]``) on logarithmic axes over a horizon
    long enough for the slowest closed-loop mode to decay (``tail_factor`` times
    the slowest time constant of the stable loops, at most ``tail_max * t_end``),
    so that a slow residual tail cannot hide.  For reference steps the legend of
    each row gives the 2 % and 1 % settling times about the reference on the
    plotted horizon, or "not settled".  Unstable loops are drawn until they leave
    the range of the stable ones and marked "UNSTABLE".

    Parameters
    ----------
    panels : sequence of (column title, curves)
        One column per case (e.g. nominal and +30 % inertia); ``curves`` are
        :data:`Curve` tuples ``(label, ClosedLoop, matplotlib style)``.
    path : str or Path
        The PNG to write.
    outputs : (str, str)
        Output names of the two rows (``ClosedLoop.outputs``).
    input_index : int
        0: reference step, 1: load (current) step at the plant input.
    t_end : float
        Horizon of the two linear rows [s].
    ylabel, row_ylabels : str, (str, str)
        The quantity with its unit; ``row_ylabels`` overrides the label of each row.
    title : str
        Figure title.
    reference : float or None
        Step size of a reference step (bands and settling drawn about it); None
        for a load step.
    output_labels : (str, str)
        Short names of the rows (titles).
    tail_output, tail_ylabel, tail, tail_factor, tail_max
        The residual row: which output, its y label, whether to draw it, and its
        horizon rule (see above).

    Returns
    -------
    Path
    """
    panels = [(t, list(c)) for t, c in panels]
    n = len(panels)
    nrows = 3 if tail else 2
    fig, axs = plt.subplots(nrows, n, figsize=(6 * n, 3.1 * nrows), constrained_layout=True, squeeze=False)
    tail_output = tail_output or outputs[1]
    for k, (ptitle, curves) in enumerate(panels):
        sims = []
        for label, loop, style in curves:
            ok = loop_is_stable(loop.sys)
            t, y = _simulate_quiet(loop.sys, input_index, t_end)
            sims.append((label, loop, style, ok, t, y))
        for row, (out, oname) in enumerate(zip(outputs, output_labels)):
            ax = axs[row, k]
            traces = [y[loop.index(out)] for _, loop, _, _, _, y in sims]
            lo, hi = _response_limits(traces, [s[3] for s in sims], reference)
            unstable_names = []
            for (label, _loop, style, ok, t, _), yy in zip(sims, traces):
                if ok:
                    lab = label
                    if reference is not None:
                        lab += f" ({settling_label(t, yy, reference)})"
                    ax.plot(t, yy, label=lab, **style)
                else:
                    vis, kx = _visible_part(yy, lo, hi)
                    st = dict(style)
                    ax.plot(
                        t,
                        vis,
                        label=f"{label}: UNSTABLE"
                        + (f", leaves the axes at {t[kx]:.3g} s" if kx is not None else ""),
                        **st,
                    )
                    if kx is not None:
                        y_exit = yy[kx] if np.isfinite(yy[kx]) else hi
                        ax.plot(
                            t[kx],
                            np.clip(y_exit, lo, hi),
                            "X",
                            color=style.get("color", "k"),
                            mec="k",
                            ms=8,
                            clip_on=False,
                            zorder=9,
                        )
                    unstable_names.append(label)
            if reference is not None:
                ax.axhline(reference, color="0.5", lw=0.7)
                ax.axhspan(reference * 0.98, reference * 1.02, color="0.88", zorder=0, label="2 % band")
                ax.axhspan(reference * 0.99, reference * 1.01, color="0.78", zorder=0, label="1 % band")
            _unstable_note(ax, unstable_names, " (drawn until it leaves the axes, X)")
            ax.set_ylim(lo, hi)
            ax.set_xlim(0.0, t_end)
            ax.set_title(f"{ptitle}: {oname}")
            ax.set_xlabel("time [s]")
            ax.set_ylabel(row_ylabels[row] if row_ylabels else f"{oname}: {ylabel}".strip(": "))
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=6.5, loc="lower right" if reference is not None else "best")
        if tail:
            what = "|reference - y|" if reference is not None else "|y|"
            unit = re.search(r"\[[^\]]*\]", ylabel)
            tl = tail_ylabel or f"{what} {unit.group(0) if unit else '[-]'}"
            _tail_axes(
                axs[2, k], ptitle, sims, input_index, tail_output, reference, t_end, tail_factor, tail_max, tl
            )
    fig.suptitle(title)
    return save_figure(fig, path)


def _tail_axes(ax, ptitle, sims, input_index, out, reference, t_end, factor, tmax, ylabel) -> None:
    taus = [slowest_time_constant(loop.sys) for _, loop, _, ok, _, _ in sims if ok]
    horizon = min(max([t_end] + [factor * x for x in taus if math.isfinite(x)]), tmax * t_end)
    times = np.logspace(math.log10(t_end / 500), math.log10(horizon), 300)
    ref = 0.0 if reference is None else reference
    peaks = []
    unstable = []
    for label, loop, style, ok, _, _ in sims:
        tt = times
        if loop.sys.isdtime(strict=True):
            tt = np.unique(np.maximum(np.floor(times / float(loop.sys.dt)), 1) * float(loop.sys.dt))
        e = np.abs(ref - step_at_times(loop.sys, input_index, tt)[loop.index(out)])
        if ok:
            peaks.append(np.nanmax(e))
            tau = slowest_time_constant(loop.sys)
            ax.loglog(tt, e, label=f"{label} (slowest closed-loop time constant {tau:.3g} s)", **style)
        else:
            unstable.append((label, style, tt, e))
    top = 2 * max(peaks) if peaks else 10.0 * (abs(ref) or 1.0)
    bottom = top * 1e-6
    for label, style, tt, e in unstable:
        vis, _ = _visible_part(np.where(np.isfinite(e), e, np.inf), 0.0, top)
        ax.loglog(tt, np.maximum(vis, bottom), label=f"{label}: UNSTABLE (clipped)", **style)
    if reference is not None:
        for band, ls in ((0.02, "--"), (0.01, ":")):
            ax.axhline(band * abs(reference), color="0.3", lw=0.8, ls=ls, label=f"{band:.0%} band")
    _unstable_note(ax, [u[0] for u in unstable], " (clipped)")
    ax.set_xlim(times[0], times[-1])
    ax.set_ylim(bottom, top)
    name = out.replace("_", " ")
    ax.set_title(f"{ptitle}: residual of the {name} (slowest mode decays)", fontsize=9)
    ax.set_xlabel("time [s] (log)")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6.5, loc="best")


def plot_tradeoff(
    rows: Sequence[dict], field: str, path: str | Path, *, pi_iae: float | None, title: str
) -> Path:
    """Load IAE, link overshoot, link settling and zeta_min along a swept weight choice."""
    ok = [r for r in rows if r.get("stable")]
    x = [r[field] for r in ok]
    fig, axs = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    panels = [
        ("iae", "load IAE [rad]", pi_iae),
        ("link_overshoot", "link overshoot [-]", 0.05),
        ("link_settling", "link 2 % settling [s]", None),
        ("zeta_min", "zeta_min (all closed-loop poles) [-]", 0.2),
    ]
    for a, (key, lab, ref) in zip(axs.ravel(), panels):
        a.semilogx(x, [r[key] for r in ok], "o-", label="nominal")
        k30 = f"{key}_plus30"
        if ok and k30 in ok[0]:
            a.semilogx(x, [r[k30] for r in ok], "s--", label="+30 % inertia")
        if ref is not None:
            a.axhline(ref, color="r", lw=0.8, label="PI" if key == "iae" else "target")
            if key == "iae":
                a.axhline(0.5 * ref, color="r", lw=0.8, ls=":", label="0.5 x PI")
        a.set_xlabel(f"{field} [-]")
        a.set_ylabel(lab)
        a.set_title(lab.split(" [")[0])
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_prefilter_front(
    front: Sequence[dict],
    path: str | Path,
    *,
    nominal_target: float,
    robust_target: float,
    chosen: dict | None = None,
    title: str = "",
) -> Path:
    """Every prefilter candidate's link 1 % settling: nominal against +30 % inertia.

    The feedback is fixed, so this is the trade-off the reference goal is decided on: a
    candidate meets both settling goals when it lies in the lower-left box (the
    reference-tuned PI's settling at each inertia).  Candidates matched on the nominal loop
    alone and on both loops are drawn apart; ``chosen`` is ringed.
    """
    fig, ax = plt.subplots(figsize=(6.4, 5.2), constrained_layout=True)
    styles = {1: ("o", "C0", "matched on the nominal loop"), 2: ("s", "C1", "matched on nominal and +30 %")}
    pts = [r for r in front if math.isfinite(r.get("settling_1pct", math.nan))]
    for k, (mk, col, lab) in styles.items():
        rows = [r for r in pts if r.get("matched_loops") == k and math.isfinite(r["settling_1pct_plus30"])]
        if rows:
            x = [r["settling_1pct"] for r in rows]
            y = [r["settling_1pct_plus30"] for r in rows]
            ax.plot(x, y, mk, color=col, label=lab, alpha=0.8)
    ax.axvline(nominal_target, color="r", lw=0.9, ls="--", label="reference PI, nominal")
    ax.axhline(robust_target, color="r", lw=0.9, ls=":", label="reference PI, +30 % inertia")
    if chosen is not None:
        ax.plot(
            [chosen["settling_1pct"]],
            [chosen["settling_1pct_plus30"]],
            "o",
            ms=14,
            mfc="none",
            mec="k",
            label="delivered",
        )
    ax.set_xlabel("link 1 % settling, nominal inertia [s]")
    ax.set_ylabel("link 1 % settling, +30 % link inertia [s]")
    ax.set_title(title or "velocity reference prefilter candidates (feedback fixed)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)
