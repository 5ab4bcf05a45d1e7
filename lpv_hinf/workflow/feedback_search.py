"""The free choice of the four-block feedback weights, found per axis by a search.

:func:`lpv_hinf.synthesis.load_weights.four_block_weights` leaves one number
free, the load gain ``k_S`` (how hard the integrated load error is weighted).
It trades load rejection against noise gain and robustness, and where the best
trade lies depends on the axis.  The search scans ``k_S`` on a logarithmic
grid and refines around the best point; every candidate is synthesized
(region-constrained LMIs), simplified, and then judged by the metrics of the
delivered controller, which the H-infinity criterion does not see:

* feasible: stable at the nominal axis and with +30 % link inertia,
  ``zeta_min >= zeta_floor`` at both, disk margin ``>= disk_margin_floor``,
  noise gain ``<= noise_budget``;
* among the feasible ones, the lowest load IAE (until recovery) wins; if none
  is feasible, the one closest to feasibility (largest relative violation
  smallest) is returned and the design reports what it misses.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis.metrics import LoopMetrics
from ..errors import LpvHinfError
from ..synthesis.load_weights import FourBlockChoices

__all__ = ["FeedbackBounds", "SearchResult", "violation", "search_load_gain"]

#: the coarse grid of load gains (relative to the rigid-body bandwidth)
LOAD_GAIN_GRID = tuple(float(x) for x in np.geomspace(0.03, 30.0, 10))
#: refinement rounds (each: two new points at a third of the previous log step)
REFINE_ROUNDS = 3


@dataclass(frozen=True)
class FeedbackBounds:
    """What the feedback must reach (docs/two_dof.md)."""

    noise_budget: float
    zeta_floor: float = 0.3
    disk_margin_floor: float = 1.0
    #: largest slowest closed-loop time constant [s] (no creep); inf: not bounded
    max_time_constant: float = math.inf


@dataclass
class SearchResult:
    """The chosen choices, the candidate's outcome, and the history of the search."""

    choices: FourBlockChoices
    outcome: Any
    feasible: bool
    violation: float
    history: list[dict[str, float]]


def violation(metrics: list[LoopMetrics], nominal: LoopMetrics, bounds: FeedbackBounds) -> float:
    """Largest relative violation of the bounds (0 when all hold; inf when unstable)."""
    if not all(m.stable for m in metrics):
        return math.inf
    z = min(m.zeta_min for m in metrics)
    tau = max(m.slowest_time_constant for m in metrics)
    creep = 0.0
    if math.isfinite(bounds.max_time_constant):
        creep = (tau - bounds.max_time_constant) / bounds.max_time_constant
    return max(
        0.0,
        (bounds.zeta_floor - z) / bounds.zeta_floor,
        (bounds.disk_margin_floor - nominal.disk_margin) / bounds.disk_margin_floor,
        (nominal.noise_gain - bounds.noise_budget) / bounds.noise_budget,
        creep,
    )


def search_load_gain(
    evaluate: Callable[[FourBlockChoices], tuple[Any, list[LoopMetrics]]],
    bounds: FeedbackBounds,
    *,
    start: FourBlockChoices = FourBlockChoices(),
    grid: tuple[float, ...] = LOAD_GAIN_GRID,
    rounds: int = REFINE_ROUNDS,
    progress: Callable[[int, float], None] | None = None,
) -> SearchResult:
    """Search ``k_S`` for the lowest load IAE within the bounds.

    Parameters
    ----------
    evaluate : callable
        ``choices -> (outcome, [nominal metrics, +30 % metrics, ...])``; may
        raise :class:`lpv_hinf.errors.LpvHinfError` (the candidate is then
        skipped).
    bounds : FeedbackBounds

    Raises
    ------
    LpvHinfError
        When no candidate could be synthesized at all.
    """
    history: list[dict[str, float]] = []
    cache: dict[
        float, tuple[float, float, Any, FourBlockChoices]
    ] = {}  # log k -> (violation, iae, outcome, choices)

    def run(lk: float) -> None:
        key = round(lk, 9)
        if key in cache:
            return
        ch = dataclasses.replace(start, load_gain=float(math.exp(lk)))
        try:
            outcome, ms = evaluate(ch)
        except LpvHinfError as exc:
            cache[key] = (math.inf, math.inf, None, ch)
            history.append({"load_gain": ch.load_gain, "error": str(exc)[:200]})  # type: ignore[dict-item]
            return
        v = violation(ms, ms[0], bounds)
        iae = ms[0].load_iae if ms[0].stable else math.inf
        cache[key] = (v, iae, outcome, ch)
        history.append(
            {
                "load_gain": ch.load_gain,
                "violation": v,
                "load_iae": iae,
                "zeta_min": min(m.zeta_min for m in ms),
                "disk_margin": ms[0].disk_margin,
                "noise_gain": ms[0].noise_gain,
            }
        )
        if progress is not None:
            progress(len(history), iae if v == 0 else math.inf)

    def best_key() -> float | None:
        ok = [(c[1], k) for k, c in cache.items() if c[0] == 0.0 and math.isfinite(c[1])]
        if ok:
            return min(ok)[1]
        near = [(c[0], k) for k, c in cache.items() if math.isfinite(c[0])]
        return min(near)[1] if near else None

    logs = [math.log(g) for g in grid]
    for lk in logs:
        run(lk)
    step = (logs[-1] - logs[0]) / max(len(logs) - 1, 1)
    for _ in range(rounds):
        k = best_key()
        if k is None:
            break
        step /= 3.0
        run(k - step)
        run(k + step)
    k = best_key()
    if k is None:
        reasons = "; ".join(sorted({h.get("error", "") for h in history if "error" in h})[:3])
        raise LpvHinfError(f"no four-block feedback could be synthesized on this axis ({reasons})")
    v, _, outcome, ch = cache[k]
    return SearchResult(ch, outcome, v == 0.0, v, history)
