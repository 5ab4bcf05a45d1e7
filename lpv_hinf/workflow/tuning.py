"""Spec-driven tuning of the zero-preserving weights (no trial and error by hand).

The free choices of :class:`~lpv_hinf.synthesis.weights.ZeroPreservingChoices`
(disturbance-channel gain and corner, dipole, extra-pole ratio) are tuned by a
derivative-free search (Nelder-Mead on their logarithms) whose every
evaluation is the real pipeline: weights -> generalized plant -> H-infinity
synthesis -> simplification -> the metrics of docs/metrics.md at the nominal axis and
with +30 % link inertia.  The objective is the load-disturbance IAE; the
reference targets enter as penalties, each scaled to the axis' anti-resonance
``f_ar`` so the same rule serves any axis:

* link 2 % settling <= 1.9 / f_ar (nominal), <= 2.8 / f_ar (+30 %),
* link and motor overshoot <= 5 % (nominal), link <= 10 % (+30 %),
* zeta_min >= 0.25 over all closed-loop poles (both cases).

:func:`tradeoff` sweeps one choice (by default the disturbance gain, which
trades load rejection against reference overshoot) and returns the metrics
along it, for the trade-off figure.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize

from ..analysis.metrics import velocity_metrics
from ..errors import LpvHinfError
from ..implement.discrete import DEFAULT_SAMPLE_TIME
from ..model.axis import AxisParameters, anti_resonance, axis_ss
from ..synthesis.hinf import synthesize
from ..synthesis.simplify import crossover_frequency, simplify_controller
from ..synthesis.specs import TimeSpecs, specs_from_axis
from ..synthesis.weights import ZeroPreservingChoices, zero_preserving_weights
from .design import ROBUSTNESS_INERTIA_FACTOR

__all__ = ["TUNED_FIELDS", "Targets", "evaluate_choices", "tune_zero_preserving", "tradeoff"]

#: The choices the tuner moves (all positive, searched in log space).
TUNED_FIELDS = (
    "disturbance_gain",
    "disturbance_corner_ratio",
    "dipole_zero_ratio",
    "dipole_spread",
    "extra_pole_ratio",
)


@dataclass(frozen=True)
class Targets:
    """Reference targets of the tuner, relative to the anti-resonance ``f_ar`` [Hz]."""

    settling_periods: float = 1.9
    settling_periods_plus30: float = 2.8
    overshoot: float = 0.05
    overshoot_plus30: float = 0.10
    zeta_min: float = 0.25


def evaluate_choices(
    axis: AxisParameters,
    specs: TimeSpecs,
    choices: ZeroPreservingChoices,
    *,
    solver: str = "CLARABEL",
    backoff: float = 0.05,
    sample_time: float = DEFAULT_SAMPLE_TIME,
) -> dict[str, float]:
    """Metrics of the velocity loop designed with ``choices`` (nominal and +30 %).

    ``noise_gain`` is measured up to the Nyquist frequency of ``sample_time``.
    """
    G = control.tf(axis_ss(axis)[0, 0])
    W = zero_preserving_weights(G, specs, choices=choices)
    syn = synthesize(W.generalized_plant(G), solver=solver, backoff=backoff, cross_check=False)

    def L_of(K: control.LTI) -> control.LTI:
        return control.series(control.ss(K), control.ss(G))

    wc = crossover_frequency(L_of(syn.controller))
    K = simplify_controller(syn.controller, crossover=wc, integrator=True).controller
    m = velocity_metrics(axis, K, nyquist=math.pi / sample_time)
    m30 = velocity_metrics(axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR), K)
    if not (m.stable and m30.stable):
        return {"stable": 0.0}
    return {
        "stable": 1.0,
        "iae": m.load_iae,
        "link_settling": m.link.settling_time,
        "link_overshoot": m.link.overshoot,
        "motor_overshoot": m.motor.overshoot,
        "zeta_min": m.zeta_min,
        "link_settling_plus30": m30.link.settling_time,
        "link_overshoot_plus30": m30.link.overshoot,
        "zeta_min_plus30": m30.zeta_min,
        "disk_margin": m.disk_margin,
        "noise_gain": m.noise_gain,
        "link_settling_1pct": m.link.settling_time_1pct,
        "gamma": syn.gamma,
    }


def _cost(r: dict[str, float], f_ar: float, t: Targets) -> float:
    if not r.get("stable"):
        return 1e3
    pen = 100 * max(0.0, r["link_overshoot"] - 0.9 * t.overshoot)
    pen += 100 * max(0.0, r["motor_overshoot"] - 0.9 * t.overshoot)
    pen += 10 * f_ar * max(0.0, r["link_settling"] - 0.95 * t.settling_periods / f_ar)
    pen += 100 * max(0.0, r["link_overshoot_plus30"] - 0.9 * t.overshoot_plus30)
    pen += 10 * f_ar * max(0.0, r["link_settling_plus30"] - 0.95 * t.settling_periods_plus30 / f_ar)
    pen += 100 * max(0.0, t.zeta_min - r["zeta_min"]) + 100 * max(0.0, t.zeta_min - r["zeta_min_plus30"])
    return r["iae"] + pen


def tune_zero_preserving(
    axis: AxisParameters,
    specs: TimeSpecs | None = None,
    *,
    start: ZeroPreservingChoices = ZeroPreservingChoices(),
    targets: Targets = Targets(),
    max_evaluations: int = 300,
    fields: Sequence[str] = TUNED_FIELDS,
    solver: str = "CLARABEL",
    progress: Callable[[int, float], None] | None = None,
) -> tuple[ZeroPreservingChoices, dict[str, float], list[tuple[dict[str, float], float]]]:
    """Tune the zero-preserving choices for one axis.

    Returns
    -------
    best : ZeroPreservingChoices
    metrics : dict
        :func:`evaluate_choices` of the best choices.
    history : list
        ``(choices as dict, cost)`` of every evaluation.
    """
    specs = specs or specs_from_axis(axis)
    f_ar = anti_resonance(axis)[0] / (2 * math.pi)
    x0 = np.log([getattr(start, f) for f in fields])
    history: list[tuple[dict[str, float], float]] = []

    def to_choices(x: np.ndarray) -> ZeroPreservingChoices:
        return dataclasses.replace(start, **{f: float(v) for f, v in zip(fields, np.exp(x))})

    def f(x: np.ndarray) -> float:
        ch = to_choices(x)
        try:
            r = evaluate_choices(axis, specs, ch, solver=solver)
        except LpvHinfError:
            r = {"stable": 0.0}
        c = _cost(r, f_ar, targets)
        history.append(({k: getattr(ch, k) for k in fields}, c))
        if progress is not None:
            progress(len(history), c)
        return c

    res = minimize(
        f, x0, method="Nelder-Mead", options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-4}
    )
    best = to_choices(res.x)
    return best, evaluate_choices(axis, specs, best, solver=solver), history


def tradeoff(
    axis: AxisParameters,
    specs: TimeSpecs | None = None,
    *,
    field: str = "disturbance_gain",
    values: Sequence[float] | None = None,
    base: ZeroPreservingChoices = ZeroPreservingChoices(),
    solver: str = "CLARABEL",
) -> list[dict[str, float]]:
    """Metrics along one choice (default: the disturbance gain, IAE vs overshoot)."""
    specs = specs or specs_from_axis(axis)
    if values is None:
        v0 = getattr(base, field) or 0.4
        values = list(v0 * np.geomspace(0.1, 4.0, 12))
    out = []
    for v in values:
        ch = dataclasses.replace(base, **{field: float(v)})
        try:
            r = evaluate_choices(axis, specs, ch, solver=solver)
        except LpvHinfError as exc:
            r = {"stable": 0.0, "error": str(exc)}  # type: ignore[dict-item]
        r[field] = float(v)
        out.append(r)
    return out
