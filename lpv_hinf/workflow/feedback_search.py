"""The free choices of the four-block feedback weights, found per axis by a search.

:func:`lpv_hinf.synthesis.load_weights.four_block_weights` leaves the load gain
``k_S`` (how hard the integrated load error is weighted), the damping floor of
the LMI pole region and the load channel's scale ``d_0`` free.  They trade load
rejection against damping, noise gain and robustness, and where the best trade
lies depends on the axis.  For each (floor, ``d_0``) of :data:`FEEDBACK_FAMILIES`
(a *family*) the search scans ``k_S`` on a logarithmic grid and refines around
the family's best point; every candidate is
synthesized (region-constrained LMIs), simplified, and then judged by the metrics
of the delivered controller, which the H-infinity criterion does not see:

* feasible: stable at the nominal axis and with +30 % link inertia, continuous
  and sampled, with ``zeta_min >= zeta_floor`` and disk margin
  ``>= disk_margin_floor`` in each of these four cases, the nominal noise
  gain ``<= noise_budget``, and a stable controller (every pole but the
  integrator in the open left half-plane: a loop opened by saturation, a
  sensor fault or a mode switch must not leave a diverging controller state
  behind, and the anti-windup of :mod:`lpv_hinf.implement.loop_filter` holds
  states rather than stabilizing them);
* with a yardstick (the load IAE of the best PI at a candidate's own damping,
  disk margin and noise gain: the robust PI of docs/metrics.md), a feasible
  candidate *beats the PI* when its load IAE is no larger than the yardstick's;
* the winner, over all families: the lowest load IAE among the candidates that
  beat the PI; else the feasible candidate with the lowest ratio to its
  yardstick (without a yardstick: the lowest load IAE); if none is feasible, the
  one closest to feasibility (largest relative violation smallest), and the
  design reports what it misses.

The pooled choice matters: a lower region floor frees noise gain and integral
action on some axes and costs damping on others, and the best ``d_0`` differs
between axes too (docs/two_dof.md, measured on the paper, ordinary and random
axes).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..analysis.metrics import LoopMetrics
from ..errors import LpvHinfError
from ..synthesis.load_weights import FourBlockChoices

__all__ = [
    "FeedbackBounds",
    "SearchResult",
    "controller_instability",
    "violation",
    "search_load_gain",
    "FEEDBACK_FAMILIES",
]

#: the coarse grid of load gains (relative to the rigid-body bandwidth)
LOAD_GAIN_GRID = tuple(float(x) for x in np.geomspace(0.03, 30.0, 10))
#: refinement rounds (each: two new points at a third of the previous log step)
REFINE_ROUNDS = 3
#: the families of the velocity loop's search, ``(region floor, d_0)``: the damping floor of the
#: LMI pole region (the delivered loop must still reach ``FeedbackBounds.zeta_floor``, 0.3, in
#: every case) and the load channel's scale in units of the noise budget
FEEDBACK_FAMILIES = tuple((z, d) for d in (1.0, 0.5) for z in (0.35, 0.25, 0.2))


@dataclass(frozen=True)
class FeedbackBounds:
    """What the feedback must reach (docs/two_dof.md)."""

    noise_budget: float
    zeta_floor: float = 0.3
    disk_margin_floor: float = 1.0
    #: largest slowest closed-loop time constant [s] (no creep); inf: not bounded
    max_time_constant: float = math.inf
    #: the controller's own poles (but an integrator) must lie in the open left half-plane
    stable_controller: bool = True


@dataclass
class SearchResult:
    """The chosen choices, the candidate's outcome, and the history of the search."""

    choices: FourBlockChoices
    outcome: Any
    feasible: bool
    violation: float
    history: list[dict[str, float]]
    #: the chosen candidate's nominal load IAE (inf when unstable)
    load_iae: float = math.inf


#: violation charged per case in which a candidate's loop is unstable (its nominal continuous
#: loop being stable): worse than any bound's miss, but still ranked, so that an axis where
#: every candidate fails somewhere gets the least-failing design and exit 1, not an error
UNSTABLE_CASE_VIOLATION = 1e3


def controller_instability(K: control.LTI) -> float:
    """How unstable a controller is: ``max(0, -zeta)`` over its poles but ``s = 0``.

    ``zeta = -Re(p) / |p|`` is a pole's damping ratio, so the number is 0 for a stable
    controller (an integrator allowed) and lies in (0, 1] otherwise (1: a real pole in the
    right half-plane).
    """
    p = np.asarray(control.poles(K), dtype=complex)
    p = p[np.abs(p) > 1e-9 * max(1.0, float(np.max(np.abs(p), initial=1.0)))]
    if p.size == 0:
        return 0.0
    return max(0.0, float(np.max(p.real / np.abs(p))))


def violation(
    metrics: list[LoopMetrics],
    nominal: LoopMetrics,
    bounds: FeedbackBounds,
    controller: control.LTI | None = None,
) -> float:
    """Largest relative violation of the bounds (0 when all hold).

    Stability, damping, disk margin and the slowest time constant are taken over every
    case in ``metrics`` (the goals hold in each: continuous and discrete, nominal and
    +30 % inertia); the noise gain is the ``nominal`` loop's; with ``controller`` (and
    ``bounds.stable_controller``) its :func:`controller_instability` counts too.  inf when
    ``nominal`` is unstable; :data:`UNSTABLE_CASE_VIOLATION` per other unstable case, plus
    the bounds' violation over the stable ones.
    """
    if not nominal.stable:
        return math.inf
    k_v = controller_instability(controller) if controller is not None and bounds.stable_controller else 0.0
    stable = [m for m in metrics if m.stable]
    unstable = len(metrics) - len(stable)
    if unstable:
        return UNSTABLE_CASE_VIOLATION * unstable + max(k_v, violation(stable, nominal, bounds))
    z = min(m.zeta_min for m in metrics)
    dm = min(m.disk_margin for m in metrics)
    tau = max(m.slowest_time_constant for m in metrics)
    creep = 0.0
    if math.isfinite(bounds.max_time_constant):
        creep = (tau - bounds.max_time_constant) / bounds.max_time_constant
    return max(
        0.0,
        k_v,
        (bounds.zeta_floor - z) / bounds.zeta_floor,
        (bounds.disk_margin_floor - dm) / bounds.disk_margin_floor,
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
    families: tuple[tuple[float, float], ...] | None = None,
    yardstick: Callable[[LoopMetrics], float] | None = None,
    progress: Callable[[int, float], None] | None = None,
    controller_of: Callable[[Any], control.LTI] | None = None,
) -> SearchResult:
    """Search ``k_S`` (and the family) for the lowest load IAE within the bounds.

    Parameters
    ----------
    evaluate : callable
        ``choices -> (outcome, [nominal metrics, +30 % metrics, ...])``; may
        raise :class:`lpv_hinf.errors.LpvHinfError` (the candidate is then
        skipped).
    bounds : FeedbackBounds
    start : FourBlockChoices
        The choices that are not searched (and the family when ``families``
        is None).
    families : tuple of (float, float), optional
        ``(min_damping, disturbance_gain)`` of each family (``start``'s alone
        when None).
    yardstick : callable, optional
        ``nominal metrics -> load IAE`` of the robust PI at those figures; called
        for feasible candidates only.
    controller_of : callable, optional
        ``outcome -> controller``: the controller whose own stability
        :func:`violation` checks (not checked when None).

    Raises
    ------
    LpvHinfError
        When no candidate could be synthesized at all.
    """
    history: list[dict[str, float]] = []
    # (family, log k) -> (violation, iae, ratio to the yardstick, outcome, choices)
    Key = tuple[tuple[float, float], float]
    cache: dict[Key, tuple[float, float, float, Any, FourBlockChoices]] = {}
    fams = tuple(families) if families else ((start.min_damping, start.disturbance_gain),)

    def run(fam: tuple[float, float], lk: float) -> None:
        key = (fam, round(lk, 9))
        if key in cache:
            return
        ch = dataclasses.replace(
            start, load_gain=float(math.exp(lk)), min_damping=fam[0], disturbance_gain=fam[1]
        )
        tag = {"min_damping": fam[0], "disturbance_gain": fam[1], "load_gain": ch.load_gain}
        try:
            outcome, ms = evaluate(ch)
        except LpvHinfError as exc:
            cache[key] = (math.inf, math.inf, math.inf, None, ch)
            history.append(
                tag | {"error": str(exc)[:200]}  # type: ignore[operator]
            )
            return
        K = None if controller_of is None else controller_of(outcome)
        v = violation(ms, ms[0], bounds, K)
        iae = ms[0].load_iae if ms[0].stable else math.inf
        ratio = math.nan
        if v == 0.0 and math.isfinite(iae) and yardstick is not None:
            ref = yardstick(ms[0])
            ratio = iae / ref if ref > 0 and math.isfinite(ref) else math.inf
        cache[key] = (v, iae, ratio, outcome, ch)
        history.append(
            {
                **tag,
                "violation": v,
                "load_iae": iae,
                "ratio_to_robust_pi": ratio,
                "zeta_min": min(m.zeta_min for m in ms),
                "disk_margin": min(m.disk_margin for m in ms),
                "noise_gain": ms[0].noise_gain,
                "controller_instability": math.nan if K is None else controller_instability(K),
            }
        )
        if progress is not None:
            progress(len(history), iae if v == 0 else math.inf)

    def best_key(keys: list[Key]) -> Key | None:
        entries = [(cache[k], k) for k in keys]
        ok = [(c, k) for c, k in entries if c[0] == 0.0 and math.isfinite(c[1])]
        beat = [(c[1], k) for c, k in ok if c[2] <= 1.0]
        if beat:
            return min(beat)[1]
        if ok:
            # no yardstick: ratio is nan for all, and the lowest IAE decides
            return min(((c[2], c[1]) if yardstick is not None else (c[1],), k) for c, k in ok)[1]
        near = [(c[0], k) for c, k in entries if math.isfinite(c[0])]
        return min(near)[1] if near else None

    logs = [math.log(g) for g in grid]
    step0 = (logs[-1] - logs[0]) / max(len(logs) - 1, 1)
    for fam in fams:
        for lk in logs:
            run(fam, lk)
        step = step0
        for _ in range(rounds):
            k = best_key([key for key in cache if key[0] == fam])
            if k is None:
                break
            step /= 3.0
            run(fam, k[1] - step)
            run(fam, k[1] + step)
    k = best_key(list(cache))
    if k is None:
        errors = sorted({h.get("error", "") for h in history if "error" in h})
        unstable = sum(1 for h in history if "error" not in h)
        raise LpvHinfError(
            f"no four-block feedback could be synthesized on this axis: of {len(history)} candidates, "
            f"{len(history) - unstable} failed in synthesis"
            + (f" ({'; '.join(errors[:3])})" if errors else "")
            + f" and {unstable} gave an unstable nominal loop"
        )
    v, iae, _, outcome, ch = cache[k]
    return SearchResult(ch, outcome, v == 0.0, v, history, iae)
