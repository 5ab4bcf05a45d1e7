"""Figures people look at: weights against S and T, step and load responses, Bode plots.

All functions take plain controllers / loops and write one PNG each
(matplotlib with the non-interactive Agg backend); they return the path.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import control
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..frequency import freqresp  # noqa: E402
from .loops import ClosedLoop  # noqa: E402
from .metrics import simulate  # noqa: E402

__all__ = ["freq_mag", "plot_weights", "plot_responses", "plot_bode", "plot_tradeoff", "Curve"]

Curve = tuple[str, ClosedLoop, dict]  # label, loop, matplotlib style


def freq_mag(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    """|sys(jw)| (or |sys(e^{jwTs})| for discrete systems)."""
    return np.abs(freqresp(sys, w))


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
) -> Path:
    """|S| against |1/W_S| and |T| against |1/W_T| for the designed loop."""
    L = control.series(control.ss(K), control.ss(G))
    one = control.ss([], [], [], [[1.0]])
    S = control.feedback(one, L)
    T = one - S
    poles = np.abs(np.concatenate([control.ss(G).poles(), control.ss(K).poles()]))
    poles = poles[poles > 1e-6]
    w = np.logspace(math.log10(max(1e-2, poles.min() / 10)), math.log10(poles.max() * 10), 1500)
    fig, axs = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    axs[0].loglog(w, freq_mag(S, w), "k", label="|S|")
    axs[0].loglog(w, 1 / freq_mag(WS, w), "r--", label="|1/W_S|")
    if S_target is not None:
        axs[0].loglog(w, freq_mag(S_target, w), "b:", label="target S*")
    axs[1].loglog(w, freq_mag(T, w), "k", label="|T|")
    if WT is not None:
        axs[1].loglog(w, 1 / freq_mag(WT, w), "r--", label="|1/W_T|")
    if T_target is not None:
        axs[1].loglog(w, freq_mag(T_target, w), "b:", label="target T*")
    for a, t in zip(axs, ("sensitivity", "complementary sensitivity")):
        a.set_xlabel("frequency [rad/s]")
        a.set_title(t)
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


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
) -> Path:
    """Step responses (reference or load) of several loops, motor and link, one panel per case."""
    n = len(panels)
    fig, axs = plt.subplots(1, n, figsize=(5.5 * n, 4), constrained_layout=True, squeeze=False)
    for ax, (ptitle, curves) in zip(axs[0], panels):
        for label, loop, style in curves:
            t, y = simulate(loop.sys, input_index, t_end)
            ax.plot(t, y[loop.index(outputs[0])], label=f"{label}: motor", **style)
            st = dict(style)
            st["linestyle"] = "--"
            ax.plot(t, y[loop.index(outputs[1])], label=f"{label}: link", **st)
        if reference is not None:
            ax.axhline(reference, color="0.6", lw=0.8)
            ax.axhspan(reference * 0.98, reference * 1.02, color="0.9", zorder=0)
        ax.set_title(ptitle)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_bode(controllers: Sequence[tuple[str, control.LTI]], path: str | Path, *, title: str) -> Path:
    """Magnitude and phase of controllers (continuous or discrete)."""
    w = np.logspace(-2, math.log10(6000), 1500)
    fig, axs = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    for label, K in controllers:
        s = control.ss(K)
        ww = w[w < math.pi / float(s.dt)] if s.isdtime(strict=True) else w
        h = freqresp(s, ww)
        axs[0].loglog(ww, np.abs(h), label=label)
        axs[1].semilogx(ww, np.degrees(np.unwrap(np.angle(h))), label=label)
    axs[0].set_ylabel("|K| [A s/rad or 1/s]")
    axs[1].set_ylabel("phase [deg]")
    axs[1].set_xlabel("frequency [rad/s]")
    for a in axs:
        a.grid(True, which="both", alpha=0.3)
    axs[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_tradeoff(
    rows: Sequence[dict], field: str, path: str | Path, *, pi_iae: float | None, title: str
) -> Path:
    """Load IAE, link overshoot, link settling and zeta_min along a swept weight choice."""
    ok = [r for r in rows if r.get("stable")]
    x = [r[field] for r in ok]
    fig, axs = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    panels = [
        ("iae", "load IAE over 2 s [rad]", pi_iae),
        ("link_overshoot", "link overshoot [-]", 0.05),
        ("link_settling", "link 2 % settling [s]", None),
        ("zeta_min", "zeta_min (all closed-loop poles)", 0.2),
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
        a.set_xlabel(field)
        a.set_ylabel(lab)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
