"""The velocity loop's reference prefilter, chosen from the axis's own reference PI.

The feedback controller is designed first and fixed; then the prefilter
``F`` (:func:`lpv_hinf.synthesis.prefilter.model_matching_prefilter`) is
synthesized for a sequence of link targets and current weights, and each
candidate is judged by the real step responses of the loop it produces
(link 1 % settling about the reference, link and motor overshoot, peak
current), which the model-matching criterion does not see.  The targets are
relative to the axis: the reference-tuned PI's link 1 % settling time and
1.5 times its peak current per unit step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..analysis.baseline import pi_controller, tune_pi
from ..analysis.loops import position_loop, velocity_loop
from ..analysis.metrics import (
    LoopMetrics,
    position_metrics,
    velocity_metrics,
)
from ..errors import SynthesisError
from ..model.axis import AxisParameters
from ..synthesis.prefilter import PrefilterResult, cancel_slow_dipoles, model_matching_prefilter
from ..synthesis.specs import TimeSpecs

__all__ = [
    "PositionTargets",
    "tune_position_prefilter",
    "ReferenceTargets",
    "PrefilterChoice",
    "reference_targets",
    "tune_velocity_prefilter",
]

#: peak current per unit reference step allowed, relative to the reference-tuned PI's
CURRENT_RATIO = 1.5
#: overshoot allowed on the link and on the motor
OVERSHOOT = 0.05
#: target settling times tried, relative to the PI's link 1 % settling
SETTLING_FACTORS = (0.95, 0.85, 0.75)
#: largest order of the loop model the prefilter is synthesized on
SYNTHESIS_LOOP_ORDER = 10
#: smallest damping ratio of the prefilter's own poles (the loops' damping goal)
PREFILTER_DAMPING = 0.3
#: how much larger a candidate's relative miss may get when its slow prefilter dipole is removed
DIPOLE_MISS_SLACK = 0.01
#: current weights tried, from light to heavy: rho of the model-matching criterion in units of
#: the peak-current target (a current at the target costs rho, a unit link error 1), so that
#: the weight means the same on every axis and in every unit of the current.  In A (per rad or
#: per rad/s of reference) rho = 0.1 was negligible on an axis whose target is 6.6 mA per rad/s
#: (random axis 6) and dominated a position loop whose target is 368 A/rad (random axis 8: its
#: prefilter settled in 6.7 / f_ar, matching error 3.4; in units of the target 2.3 / f_ar, 0.24)
CURRENT_WEIGHTS = (0.1, 0.3, 1.0)


@dataclass(frozen=True)
class ReferenceTargets:
    """What the prefiltered reference step must reach (velocity loop).

    ``link_settling_1pct`` and ``peak_current`` hold at the nominal axis; with
    ``robust_axis`` (the +30 % inertia case) the step on that axis is held to
    ``robust_link_settling_1pct`` (the reference PI's on the same axis) and
    the same overshoot and current limits.
    """

    link_settling_1pct: float
    peak_current: float
    overshoot: float = OVERSHOOT
    robust_axis: AxisParameters | None = None
    robust_link_settling_1pct: float = math.inf


@dataclass(frozen=True)
class PrefilterChoice:
    """The chosen prefilter, the measured step and the targets it was held to."""

    result: PrefilterResult
    current_weight: float
    #: the step with this prefilter (its ``current_peak`` is the peak current it asks for)
    metrics: LoopMetrics
    targets: ReferenceTargets
    meets_targets: bool
    candidates: int
    #: every candidate's figures (matched loops, settling factor, current weight, settling
    #: time nominal and on the robust axis, peak current, prefilter damping, miss): the
    #: trade-off the choice was made on
    front: tuple[dict[str, float], ...] = ()
    #: position of the chosen candidate in ``front``
    front_index: int = 0

    @property
    def matched_loops(self) -> int:
        """Loops the chosen prefilter was matched on (1: the nominal axis; 2: with the +30 % one)."""
        return int(self.front[self.front_index]["matched_loops"]) if self.front else 1


def reference_targets(
    axis: AxisParameters,
    specs: TimeSpecs,
    *,
    nyquist: float | None = None,
    robust_axis: AxisParameters | None = None,
) -> ReferenceTargets:
    """Targets from the axis's reference-tuned PI (:func:`lpv_hinf.analysis.baseline.tune_pi`).

    With ``robust_axis`` the same PI's link settling on that axis is the target there.
    """
    kp, ki, _ = tune_pi(axis, specs)
    C = pi_controller(kp, ki)
    m = velocity_metrics(axis, C, nyquist=nyquist)
    if not (m.stable and m.link is not None and math.isfinite(m.link.settling_time_1pct)):
        raise SynthesisError("the reference-tuned PI does not settle on this axis: no reference target")
    robust = math.inf
    if robust_axis is not None:
        mr = velocity_metrics(robust_axis, C, nyquist=nyquist)
        robust = mr.link.settling_time_1pct if mr.stable and mr.link is not None else math.inf
    return ReferenceTargets(
        m.link.settling_time_1pct, CURRENT_RATIO * m.current_peak, OVERSHOOT, robust_axis, robust
    )


def _loop_r(axis: AxisParameters, Cv: control.LTI) -> control.StateSpace:
    loop = velocity_loop(axis, Cv)
    s = loop.sys
    idx = [loop.index("link_velocity"), loop.index("motor_velocity"), loop.index("u")]
    return control.ss(s.A, s.B[:, :1], s.C[idx, :], s.D[idx, :1])


def _miss(m: LoopMetrics, t: ReferenceTargets, settling: float) -> float:
    """Relative distance to the targets (0 when all are met)."""
    if not m.stable or m.link is None or m.motor is None:
        return math.inf
    return max(
        0.0,
        (m.link.settling_time_1pct - settling) / settling,
        (m.current_peak - t.peak_current) / t.peak_current,
        (m.link.overshoot - t.overshoot) / t.overshoot,
        (m.motor.overshoot - t.overshoot) / t.overshoot,
    )


def _damping(sys: control.StateSpace) -> float:
    """Smallest damping ratio of the poles of ``sys`` (1 for a static gain)."""
    if not sys.nstates:
        return 1.0
    p = np.linalg.eigvals(np.asarray(sys.A, float))
    p = p[np.abs(p) > 1e-12]
    return float(np.min(-p.real / np.abs(p))) if p.size else 1.0


def _reduced(R: control.StateSpace) -> control.StateSpace:
    """A balanced truncation of ``R`` of order ``SYNTHESIS_LOOP_ORDER`` or more, as damped as ``R``.

    The truncation can invent a mode damped less than any of the loop's own (measured on the
    paper axis's position loop: a pair at 75 rad/s with damping 0.25 in the model of a loop
    whose poles are all damped 0.34 or more).  The prefilter then inverts that mode, and it
    appears, with its light damping, in the reference response of the real loop.  So the
    order grows until the model is damped at least like the loop (up to the prefilter's
    damping goal), or the loop itself is used.
    """
    goal = min(_damping(R), PREFILTER_DAMPING) * (1.0 - 1e-3)
    for order in range(SYNTHESIS_LOOP_ORDER, R.nstates):
        Rr = control.ss(control.balred(R, order, method="truncate"))
        if _damping(Rr) >= goal:
            return Rr
    return R


def _current_scaled(R: control.StateSpace, unit: float) -> control.StateSpace:
    """``R`` (``r -> [link, motor, current]``) with its current output multiplied by ``unit``."""
    k = np.diag([1.0, 1.0, unit])
    return control.ss(R.A, R.B, k @ np.asarray(R.C), k @ np.asarray(R.D))


#: one model-matching problem: the loops (r -> [link, motor, current]) and each one's base
#: settling time (the target of that loop is ``factor x`` its base)
MatchingSet = tuple[list[control.StateSpace], list[float]]


def _tune(
    sets: list[MatchingSet],
    peak_limit: float,
    judge: Callable[[control.LTI], tuple[float, float, LoopMetrics, float]],
    targets: Any,
    *,
    solver: str,
    order: int,
    nyquist: float | None = None,
) -> PrefilterChoice:
    """Scan link targets and current weights; ``judge(F) -> (miss, settling, metrics, settling_robust)``.

    ``settling_robust`` is the candidate's settling time on the robust axis (NaN without
    one); every candidate's figures go to ``PrefilterChoice.front``.

    Each set of ``sets`` is one model-matching problem (one loop, or the loop at several
    inertias with a target each); the candidates of every set are pooled and judged alike.
    With ``nyquist``, real prefilter roots above a fifth of it are removed (DC kept).

    A candidate whose own poles are damped less than ``PREFILTER_DAMPING`` (the loop's damping
    goal) counts as missing by the shortfall, and ranks after every damped candidate: a
    prefilter that inverts a lightly damped mode would ring in the reference response of a
    slightly different axis, and its poles are closed-loop poles the damping goal counts.
    A slow, nearly cancelling pole-zero pair of a candidate is removed when the measured
    miss allows (:func:`lpv_hinf.synthesis.prefilter.cancel_slow_dipoles`).
    """
    best: tuple[tuple[bool, float, float], PrefilterChoice] | None = None  # (rank key, choice)
    n = 0
    front: list[dict[str, float]] = []
    max_frequency = None if nyquist is None else 0.2 * nyquist
    # the current output in units of its target (CURRENT_WEIGHTS), before the truncation too:
    # the balanced truncation weighs the outputs by their size
    current_unit = 1.0 / peak_limit if math.isfinite(peak_limit) and peak_limit > 0 else 1.0
    for loops, base in sets:
        # the prefilter is synthesized on a balanced truncation of each loop (its slow, nearly
        # cancelling pole-zero pairs and fast modes carry no weight in the model matching) and
        # judged on the full loops
        Rs = [_reduced(_current_scaled(r, current_unit)) for r in loops]
        zeta_loop = min(_damping(r) for r in Rs)
        for factor in SETTLING_FACTORS:
            for rho in CURRENT_WEIGHTS:

                def synth(min_damping: float | None = None) -> PrefilterResult:
                    return model_matching_prefilter(
                        Rs,  # noqa: B023 (called within this iteration)
                        [factor * b for b in base],  # noqa: B023
                        current_weight=rho,  # noqa: B023
                        order=order,
                        solver=solver,
                        max_frequency=max_frequency,
                        min_damping=min_damping,
                    )

                try:
                    res = synth()
                except SynthesisError:
                    continue
                n += 1
                if _damping(res.prefilter) < PREFILTER_DAMPING and zeta_loop > 0 and len(Rs) == 1:
                    # the plain solution inverts a lightly damped mode: impose the damping by LMIs
                    # (one loop only: on two loops the region SDP took 15-30 s per solve on the
                    # paper axis, and such a candidate is judged with its damping shortfall)
                    try:
                        res = synth(min(PREFILTER_DAMPING, 0.95 * zeta_loop))
                    except SynthesisError:
                        pass
                miss, settle, m, settle_r = judge(res.prefilter)
                # a slow, nearly cancelling pole-zero pair of F is a mode slower than the settling
                # time (the creep goal counts it) unless it inverts one of the loop's: F without
                # it is delivered when its measured miss is no worse than DIPOLE_MISS_SLACK
                lean = cancel_slow_dipoles(res.prefilter, 1.0 / min(factor * b for b in base))
                if lean is not res.prefilter:
                    judged = judge(lean)
                    if judged[0] <= miss + DIPOLE_MISS_SLACK:
                        res = dataclasses.replace(res, prefilter=lean)
                        miss, settle, m, settle_r = judged
                zf = _damping(res.prefilter)
                miss = max(miss, (PREFILTER_DAMPING - zf) / PREFILTER_DAMPING)
                front.append(
                    {
                        "matched_loops": len(Rs),
                        "settling_factor": factor,
                        "current_weight": rho,
                        "settling_1pct": settle,
                        "settling_1pct_plus30": settle_r,
                        "peak_current": m.current_peak,
                        "prefilter_damping": zf,
                        "miss": miss,
                    }
                )
                choice = PrefilterChoice(res, rho, m, targets, miss == 0.0, n, front_index=len(front) - 1)
                # a damping shortfall is a goal of its own (zeta_min over every closed-loop pole,
                # the prefilter's included, in both loops: F_v sits inside the position loop), never
                # traded for settling: a damped candidate ranks before any lightly damped one
                key = (zf < PREFILTER_DAMPING, miss, settle)
                if best is None or key < best[0]:
                    best = (key, choice)
                if m.current_peak <= peak_limit:
                    break  # heavier current weights only slow this target down
    if best is None:
        raise SynthesisError("no reference prefilter could be synthesized for this loop")
    return dataclasses.replace(best[1], candidates=n, front=tuple(front))


def tune_velocity_prefilter(
    axis: AxisParameters,
    Cv: control.LTI,
    targets: ReferenceTargets,
    *,
    nyquist: float | None = None,
    solver: str = "CLARABEL",
    order: int = 8,
    robust_matching: bool = True,
) -> PrefilterChoice:
    """The prefilter for the feedback ``Cv`` that meets ``targets`` fastest, or comes closest.

    With ``nyquist``, real prefilter roots above a fifth of it are removed (DC kept).
    Every candidate is judged at the nominal axis and, when ``targets`` has a
    ``robust_axis``, on that one too (the worse of the two counts).  Tries the
    link targets ``SETTLING_FACTORS x targets.link_settling_1pct``
    from slow to fast, and for each the current weights ``CURRENT_WEIGHTS``
    from light to heavy until the peak current is within its target; keeps
    the fastest candidate meeting every target (else the one missing them by
    the least, relatively).

    With ``robust_matching`` (and a robust axis), a second family of candidates is
    matched on both loops at once -- nominal and +30 % inertia, each to a target
    ``factor x`` its own reference-PI settling time
    (:func:`lpv_hinf.synthesis.prefilter.model_matching_plant` with two loops) -- and
    pooled with the nominal-only ones: a prefilter tuned to cancel the nominal loop's
    overshoot leaves a slow tail where the inertia is 30 % larger, which the judge sees
    but the nominal criterion does not.

    Raises
    ------
    SynthesisError
        When no candidate prefilter could be synthesized.
    """

    robust = targets.robust_axis is not None and math.isfinite(targets.robust_link_settling_1pct)

    def judge(F: control.LTI) -> tuple[float, float, LoopMetrics, float]:
        m = velocity_metrics(axis, Cv, prefilter=F, nyquist=nyquist)
        miss = _miss(m, targets, targets.link_settling_1pct)
        settle_r = math.nan
        if robust:
            mr = velocity_metrics(targets.robust_axis, Cv, prefilter=F, nyquist=nyquist)
            miss = max(miss, _miss(mr, targets, targets.robust_link_settling_1pct))
            settle_r = mr.link.settling_time_1pct if mr.link is not None else math.inf
        settle = m.link.settling_time_1pct if m.link is not None else math.inf
        return miss, settle, m, settle_r

    R = _loop_r(axis, Cv)
    sets: list[MatchingSet] = [([R], [targets.link_settling_1pct])]
    if robust_matching and robust:
        sets.append(
            (
                [R, _loop_r(targets.robust_axis, Cv)],
                [targets.link_settling_1pct, targets.robust_link_settling_1pct],
            )
        )
    return _tune(
        sets,
        targets.peak_current,
        judge,
        targets,
        solver=solver,
        order=order,
        nyquist=nyquist,
    )


@dataclass(frozen=True)
class PositionTargets:
    """What the prefiltered position step must reach.

    ``settling_1pct``: motor *and* link position within 1 % of the reference
    for good [s] (the goal: ``3 / f_ar``); ``motor_overshoot`` (goal 2 %),
    ``link_overshoot``; ``peak_current`` per rad of reference step [A/rad].
    """

    settling_1pct: float
    peak_current: float
    motor_overshoot: float = 0.02
    link_overshoot: float = 0.05
    robust_axis: AxisParameters | None = None


def _position_miss(m: LoopMetrics, t: PositionTargets) -> float:
    if not m.stable or m.link is None or m.motor is None:
        return math.inf
    settle = max(m.link.settling_time_1pct, m.motor.settling_time_1pct)
    return max(
        0.0,
        (settle - t.settling_1pct) / t.settling_1pct,
        (m.current_peak - t.peak_current) / t.peak_current,
        (m.motor.overshoot - t.motor_overshoot) / t.motor_overshoot,
        (m.link.overshoot - t.link_overshoot) / t.link_overshoot,
    )


def tune_position_prefilter(
    axis: AxisParameters,
    Cv: control.LTI,
    Fv: control.LTI | None,
    Cp: control.LTI,
    targets: PositionTargets,
    *,
    nyquist: float | None = None,
    solver: str = "CLARABEL",
    order: int = 8,
) -> PrefilterChoice:
    """The position loop's prefilter (same search as :func:`tune_velocity_prefilter`).

    The model matching acts on the closed position loop (``theta_ref ->
    [Kr theta_l, theta_m, current]``, the velocity prefilter ``Fv`` inside it);
    candidates are judged by the position step on the nominal axis and on
    ``targets.robust_axis``.
    """
    loop = position_loop(axis, Cv, Cp, velocity_prefilter=Fv)
    s = loop.sys
    idx = [loop.index("link_position"), loop.index("motor_position"), loop.index("current")]
    R = control.ss(s.A, s.B[:, :1], s.C[idx, :], s.D[idx, :1])

    def settling(m: LoopMetrics) -> float:
        return max(m.link.settling_time_1pct, m.motor.settling_time_1pct) if m.link and m.motor else math.inf

    def judge(F: control.LTI) -> tuple[float, float, LoopMetrics, float]:
        m = position_metrics(axis, Cv, Cp, prefilter=F, velocity_prefilter=Fv, nyquist=nyquist)
        miss = _position_miss(m, targets)
        settle_r = math.nan
        if targets.robust_axis is not None:
            ax = targets.robust_axis
            mr = position_metrics(ax, Cv, Cp, prefilter=F, velocity_prefilter=Fv, nyquist=nyquist)
            miss = max(miss, _position_miss(mr, targets))
            settle_r = settling(mr)
        return miss, settling(m), m, settle_r

    return _tune(
        [([R], [targets.settling_1pct])],
        targets.peak_current,
        judge,
        targets,
        solver=solver,
        order=order,
        nyquist=nyquist,
    )
