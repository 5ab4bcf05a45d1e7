"""The goals a two-degrees-of-freedom design must meet against the PI yardsticks.

Where :mod:`lpv_hinf.analysis.targets` holds the absolute pass/fail limits that
``schedule`` and ``verify`` apply, this module states the goals relative to the
axis and to its two PI yardsticks (docs/metrics.md, "Goals"), one
:class:`~lpv_hinf.analysis.targets.Check` per goal and case (continuous/discrete,
nominal/+30 % link inertia):

feedback (disturbances, damping, robustness)
    ``velocity/load_iae``: load IAE until recovery <= ``load_iae_ratio`` x the robust
    PI's (the PI with the lowest load IAE at the design's own ``zeta_min``, disk
    margin and noise gain), case by case; ``<loop>/zeta_min`` >= 0.3 over all
    closed-loop poles and ``<loop>/disk_margin`` >= 1.0, both loops;
velocity reference (with the prefilter)
    ``velocity/link_settling_1pct`` <= the reference-tuned PI's at the same case;
    ``velocity/link_overshoot`` and ``velocity/motor_overshoot`` <= 5 %;
    ``velocity/current_peak`` (peak drive current per unit step) <= 1.5 x the
    reference-tuned PI's;
position loop
    ``position/settled_1pct``: the motor position is inside the 1 % band at the end
    of the horizon; ``position/creep``: the slowest closed-loop time constant is no
    longer than the motor position's 1 % settling time (a slower mode is still
    moving inside the band after the response is called settled);
    ``position/motor_overshoot`` <= 2 %; ``position/settling_1pct``: motor position
    1 % settling <= 3 / f_ar (value and limit in units of 1 / f_ar).

:func:`pi_goal_checks` applies to a PI (or any yardstick) the goals that do not
refer to a PI: damping and reference overshoot of the velocity loop, and the
position goals when the PI has a position loop; the disk margin is reported
but informational there.  Both are pure functions of the metrics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from ..jsonfile import json_number
from .metrics import LoopMetrics, StepMetrics
from .targets import Check, Point

__all__ = ["CASES", "GoalLimits", "goal_checks", "pi_goal_checks", "metrics_from_dict", "goals_met"]

#: The cases every goal is checked in (keys of a loop's metrics).
CASES = ("continuous", "discrete", "continuous_plus30", "discrete_plus30")


@dataclass(frozen=True)
class GoalLimits:
    """The limits of the goals (defaults: the issue's goals)."""

    load_iae_ratio: float = 1.0  # H-inf load IAE <= this x the robust PI's
    zeta_min: float = 0.3
    disk_margin: float = 1.0
    overshoot: float = 0.05  # velocity loop, motor and link
    settling_ratio: float = 1.0  # link 1 % settling <= this x the reference-tuned PI's
    current_peak_ratio: float = 1.5  # peak current per unit step <= this x the reference-tuned PI's
    position_overshoot: float = 0.02  # motor position
    position_settling: float = 3.0  # motor position 1 % settling <= this / f_ar
    creep_factor: float = 1.0  # slowest time constant <= this x the position 1 % settling time


class _Adder:
    """Collects the checks ``scope/case/loop/metric`` (verdict: :func:`~.targets.verdict`)."""

    def __init__(self, scope: str, point: Point | None) -> None:
        self.scope, self.point, self.out = scope, point, []

    def __call__(
        self,
        case: str,
        loop: str,
        metric: str,
        value: float,
        limit: float,
        rel: str,
        note: str = "",
        info: bool = False,
    ) -> None:
        v = math.nan if value is None else float(value)
        lim = math.nan if limit is None else float(limit)
        self.out.append(
            Check(
                stage=self.scope,
                case=case,
                loop=loop,
                metric=metric,
                point=self.point,
                value=v,
                limit=lim,
                relation=rel,
                informational=info,
                note=note,
            )
        )


def _settle_1pct(s: StepMetrics | None) -> float:
    return s.settling_time_1pct if s is not None and s.settled_1pct else math.inf


def _stable(add: _Adder, case: str, loop: str, m: LoopMetrics | None) -> bool:
    ok = m is not None and m.stable
    add(case, loop, "stable", 1.0 if ok else 0.0, 1.0, ">=", "" if ok else "unstable or not computed")
    return ok


def _damping(add: _Adder, case: str, loop: str, m: LoopMetrics, lim: GoalLimits, info_dm: bool) -> None:
    add(case, loop, "zeta_min", m.zeta_min, lim.zeta_min, ">=", f"at {m.zeta_min_frequency:.4g} rad/s")
    add(case, loop, "disk_margin", m.disk_margin, lim.disk_margin, ">=", info=info_dm)


def _position(add: _Adder, case: str, m: LoopMetrics, f_ar: float, lim: GoalLimits) -> None:
    ts = _settle_1pct(m.motor)
    add(case, "position", "settled_1pct", 1.0 if m.motor.settled_1pct else 0.0, 1.0, ">=", "motor position")
    tau = m.slowest_time_constant
    t_band = m.motor.settling_time_1pct  # the horizon when not settled
    add(
        case,
        "position",
        "creep",
        tau,
        lim.creep_factor * t_band,
        "<=",
        f"slowest time constant {tau:.4g} s against the 1 % settling time {t_band:.4g} s"
        + ("" if m.motor.settled_1pct else " (not settled: the horizon)"),
    )
    add(case, "position", "motor_overshoot", m.motor.overshoot, lim.position_overshoot, "<=")
    add(
        case,
        "position",
        "settling_1pct",
        ts * f_ar,
        lim.position_settling,
        "<=",
        f"{ts:.4g} s, f_ar {f_ar:.3g} Hz (value and limit in units of 1/f_ar)",
    )


def goal_checks(
    velocity: Mapping[str, LoopMetrics],
    position: Mapping[str, LoopMetrics],
    reference_pi: Mapping[str, LoopMetrics],
    robust_pi: Mapping[str, LoopMetrics] | None,
    f_ar: float,
    *,
    limits: GoalLimits = GoalLimits(),
    cases: tuple[str, ...] = CASES,
    scope: str = "goal",
    point: Point | None = None,
) -> list[Check]:
    """One check per goal (module docstring) and case for a delivered cascade.

    Parameters
    ----------
    velocity, position : mapping of case to LoopMetrics
        The design's loops (velocity with its prefilter; position around it), with
        the keys of :data:`CASES`.
    reference_pi : mapping of case to LoopMetrics
        The reference-tuned PI's velocity loop, same cases.
    robust_pi : mapping of case to LoopMetrics, or None
        The robust PI's velocity loop, same cases (None: not available; the load
        goal then fails with a note).
    f_ar : float
        The axis' anti-resonance [Hz].
    limits : GoalLimits
    cases : tuple of str
        The cases to check.
    scope, point :
        First part of the check names and where (for the messages).

    Returns
    -------
    list of Check
        Names ``scope/case/loop/goal``.  A case a loop has no metrics for, or an
        unstable loop, gives one failed ``stable`` check and no others for it.  An
        unbounded value (a response that has not settled) never passes a ``<=`` goal,
        even against an unbounded limit.
    """
    add = _Adder(scope, point)
    for case in cases:
        v, p = velocity.get(case), position.get(case)
        if _stable(add, case, "velocity", v):
            rob = None if robust_pi is None else robust_pi.get(case)
            if rob is not None and rob.stable:
                add(
                    case,
                    "velocity",
                    "load_iae",
                    v.load_iae,
                    limits.load_iae_ratio * rob.load_iae,
                    "<=",
                    f"{v.load_iae / rob.load_iae:.3g} x the robust PI's {rob.load_iae:.4g}",
                )
            else:
                add(case, "velocity", "load_iae", v.load_iae, math.nan, "<=", "no robust PI yardstick")
            _damping(add, case, "velocity", v, limits, False)
            ref = reference_pi.get(case)
            ref_ok = ref is not None and ref.stable
            ts_ref = _settle_1pct(ref.link) if ref_ok else math.nan
            ts = _settle_1pct(v.link)
            add(
                case,
                "velocity",
                "link_settling_1pct",
                ts,
                limits.settling_ratio * ts_ref,
                "<=",
                f"reference-tuned PI {ts_ref:.4g} s" if ref_ok else "no reference PI yardstick",
            )
            add(case, "velocity", "link_overshoot", v.link.overshoot, limits.overshoot, "<=")
            add(case, "velocity", "motor_overshoot", v.motor.overshoot, limits.overshoot, "<=")
            ip = ref.current_peak if ref_ok else math.nan
            add(
                case,
                "velocity",
                "current_peak",
                v.current_peak,
                limits.current_peak_ratio * ip,
                "<=",
                f"reference-tuned PI {ip:.4g} A per rad/s",
            )
        if _stable(add, case, "position", p):
            _damping(add, case, "position", p, limits, False)
            _position(add, case, p, f_ar, limits)
    return add.out


def pi_goal_checks(
    velocity: Mapping[str, LoopMetrics],
    f_ar: float,
    *,
    position: Mapping[str, LoopMetrics] | None = None,
    limits: GoalLimits = GoalLimits(),
    cases: tuple[str, ...] = CASES,
    scope: str = "pi",
    point: Point | None = None,
) -> list[Check]:
    """The goals that do not refer to a PI, applied to a yardstick (a PI and its position loop).

    Velocity loop: ``zeta_min`` and the motor and link overshoot (the disk margin is
    reported, informational); position loop (when given): ``zeta_min`` and every
    position goal of :func:`goal_checks`.  Only the cases present in ``velocity``
    (and ``position``) are checked: a yardstick need not have all of them.
    """
    add = _Adder(scope, point)
    for case in cases:
        v = velocity.get(case)
        if v is not None and _stable(add, case, "velocity", v):
            _damping(add, case, "velocity", v, limits, True)
            add(case, "velocity", "link_overshoot", v.link.overshoot, limits.overshoot, "<=")
            add(case, "velocity", "motor_overshoot", v.motor.overshoot, limits.overshoot, "<=")
        p = None if position is None else position.get(case)
        if p is not None and _stable(add, case, "position", p):
            _damping(add, case, "position", p, limits, True)
            _position(add, case, p, f_ar, limits)
    return add.out


def goals_met(checks: list[Check]) -> bool:
    """True when every check that counts (not informational) passed."""
    return all(c.passed or c.informational for c in checks)


#: Fields whose ``None`` in ``as_dict`` means "not defined" (NaN) rather than "unbounded".
_NAN_FIELDS = ("horizon", "final_value")


def _number(name: str, x: Any) -> Any:
    if x is None:
        # null: NaN by the package's JSON convention; documents written before it used
        # null for every non-finite number, which for all fields but these meant "unbounded"
        return math.nan if name in _NAN_FIELDS else math.inf
    if isinstance(x, str):
        return json_number(x)
    return x


def metrics_from_dict(d: Mapping[str, Any]) -> LoopMetrics:
    """A :class:`LoopMetrics` back from its ``as_dict()`` or that dict as JSON values.

    Reads the floats of ``as_dict()`` and the JSON spelling of design.json / verify.json
    (``"inf"``, ``"-inf"``; see :mod:`lpv_hinf.jsonfile`) to the same numbers; ``null``
    reads as NaN for the horizons and final values and as ``inf`` for every other field
    (times, norms, IAEs, where only "unbounded" can be meant).
    """
    kw: dict[str, Any] = {}
    for f in fields(LoopMetrics):
        if f.name not in d:
            continue
        v = d[f.name]
        if f.name in ("motor", "link"):
            kw[f.name] = None if v is None else StepMetrics(**{k: _number(k, x) for k, x in v.items()})
        else:
            kw[f.name] = _number(f.name, v)
    return LoopMetrics(**kw)
