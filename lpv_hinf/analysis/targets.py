"""The targets a delivered loop must meet: one definition for ``schedule``, ``verify`` and ``design``.

A *check* is one value against one limit (:class:`Check`; ``passed`` follows from
the value, the limit and the relation by one rule, :func:`verdict`), named by what it
is about (``stage``, ``case``, ``loop``, ``metric``).  :func:`loop_checks` turns the metrics of
both loops of the cascade (velocity, and position around it) at one point into
the list of checks; the limits are the ``[thresholds]`` of
``lpv_hinf/data/verify_defaults.toml`` (:func:`default_thresholds`), the same
file ``lpv-hinf verify`` reads, so that the schedule job and verification call a
point failed for the same reasons.

Checked per loop (docs/verification.md, "The checks"): stability, disk margin,
``||S||_inf``, ``||T||_inf`` (only when a limit is set), ``zeta_min`` over all
closed-loop poles, motor and link overshoot, and the link settling time in units
of ``1/f_ar`` (the point's anti-resonance in Hz; position loop: the limit times
``position_settling_factor``).

A loop whose crossover lies above a fifth of the Nyquist frequency ``pi / Ts``
is not a failure by itself, but the discrete loop then departs from the
continuous design: :func:`crossover_warning` says so in one line.

Examples
--------
>>> from lpv_hinf.analysis.targets import default_thresholds, loop_checks, failed
>>> th = default_thresholds()
>>> th.disk_margin, th.zeta_min
(0.4, 0.2)
>>> checks = loop_checks("discrete", None, {"velocity": mv, "position": mp}, f_ar, th,
...                      settling=th.link_settling_grid)            # doctest: +SKIP
>>> [c.describe() for c in failed(checks)]                          # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import control
import tomllib

from ..errors import LpvHinfError
from ..jsonfile import json_value
from ..lti.norms import spectral_abscissa
from ..model.axis import AxisParameters, anti_resonance
from .loops import position_loop, velocity_loop
from .metrics import LoopMetrics

__all__ = [
    "DEFAULTS_PATH",
    "CROSSOVER_NYQUIST_FRACTION",
    "VerifyConfigError",
    "Thresholds",
    "parse_thresholds",
    "default_thresholds",
    "Point",
    "RELATIONS",
    "verdict",
    "check_name",
    "describe_check",
    "Check",
    "loop_checks",
    "loop_stability",
    "target_checks",
    "failed",
    "targets_met",
    "crossover_warning",
]

#: The shipped defaults of ``lpv-hinf verify`` (thresholds and settings).
DEFAULTS_PATH: Path = Path(str(resources.files("lpv_hinf") / "data" / "verify_defaults.toml"))

#: A crossover above this fraction of the Nyquist frequency ``pi / Ts`` is warned about.
CROSSOVER_NYQUIST_FRACTION = 0.2

LOOPS = ("velocity", "position")


class VerifyConfigError(LpvHinfError):
    """A verification config file (``--config``) has an unknown key or a bad value."""


@dataclass(frozen=True)
class Thresholds:
    """Pass/fail limits (``[thresholds]`` of the config; meanings in the defaults file)."""

    disk_margin: float = 0.4
    sensitivity_peak: float = 2.0
    complementary_peak: float = math.inf
    zeta_min: float = 0.2
    overshoot: float = 0.10
    link_settling_grid: float = 2.0
    link_settling_mesh: float = 2.5
    position_settling_factor: float = 3.0
    gamma_rtol: float = 0.05
    box_disk_margin: float = 0.2
    delay_disk_margin: float = 0.2
    moving_growth: float = 2.0
    moving_settled_error: float = 0.2


def _number(v: Any, key: str, where: str, *, integer: bool = False, allow_inf: bool = False) -> float:
    """A config value as a number >= 0 (an error naming ``key`` otherwise)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise VerifyConfigError(f"{where}: {key} must be a number, got {v!r}")
    if integer:
        if isinstance(v, float) and not v.is_integer():
            raise VerifyConfigError(f"{where}: {key} must be an integer, got {v!r}")
        if v < 0:
            raise VerifyConfigError(f"{where}: {key} must be >= 0, got {v!r}")
        return int(v)
    x = float(v)
    if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
        raise VerifyConfigError(f"{where}: {key} must be a finite number, got {v!r}")
    if x < 0:
        raise VerifyConfigError(f"{where}: {key} must be >= 0, got {v!r}")
    return x


def parse_thresholds(values: Mapping[str, Any], where: str) -> Thresholds:
    """:class:`Thresholds` from a complete ``[thresholds]`` table (every key, no other).

    Raises
    ------
    VerifyConfigError
        A missing or unknown key, or a value that is not a number >= 0 (``inf``
        is accepted).
    """
    th = {}
    for f in dataclasses.fields(Thresholds):
        if f.name not in values:
            raise VerifyConfigError(f"{where}: missing thresholds.{f.name}")
        th[f.name] = _number(values[f.name], f"thresholds.{f.name}", where, allow_inf=True)
    unknown = set(values) - set(th)
    if unknown:
        raise VerifyConfigError(f"{where}: unknown key 'thresholds.{sorted(unknown)[0]}'")
    return Thresholds(**th)


@functools.lru_cache(maxsize=1)
def default_thresholds() -> Thresholds:
    """The ``[thresholds]`` of the shipped ``verify_defaults.toml`` (read once)."""
    try:
        doc = tomllib.loads(DEFAULTS_PATH.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise VerifyConfigError(f"{DEFAULTS_PATH}: cannot read the defaults ({exc})") from None
    return parse_thresholds(doc.get("thresholds", {}), str(DEFAULTS_PATH))


# ---------------------------------------------------------------------------
# checks
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """A point of the scheduling space that was checked.

    Attributes
    ----------
    kind : str
        ``"grid"`` (a grid point of the table) or ``"mesh"`` (between grid points).
    index : tuple of int
        Grid index (grid points) or index into the refined mesh (mesh points).
    params : dict of str to float
        The scheduling parameters.
    """

    kind: str
    index: tuple[int, ...]
    params: dict[str, float]

    def label(self) -> str:
        vals = ", ".join(f"{k}={v:.6g}" for k, v in self.params.items())
        return f"{self.kind} {tuple(int(i) for i in self.index)} ({vals})"

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "index": list(self.index), "params": dict(self.params)}


def _fmt(x: float | None) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.4g}"


#: The relations a check can state between its value and its limit.
RELATIONS = ("<=", ">=", "stable")


def verdict(value: float, limit: float, relation: str) -> bool:
    """Whether ``value`` meets ``limit`` under ``relation``: the one rule every check is judged by.

    * ``">="``: ``value >= limit``;
    * ``"<="``: ``value <= limit`` and ``value`` is bounded: an unbounded value (``+inf``,
      e.g. a response that has not settled, a diverged simulation, the norm of an
      unstable closed loop) never passes, even against an unbounded limit;
    * ``"stable"``: ``value < limit`` (a spectral radius below 1, or a spectral abscissa
      below 0; ``-inf`` passes).

    A NaN value or limit never passes (a quantity that could not be computed, or a
    yardstick that is missing).

    Raises
    ------
    ValueError
        An unknown relation.
    """
    v, lim = float(value), float(limit)
    if relation == ">=":
        return v >= lim
    if relation == "<=":
        return v <= lim and v != math.inf
    if relation == "stable":
        return v < lim
    raise ValueError(f"unknown relation {relation!r} (known: {', '.join(RELATIONS)})")


def check_name(stage: str, case: str | None, loop: str | None, metric: str) -> str:
    """The name of a check: its non-empty parts ``stage/case/loop/metric`` joined by ``/``."""
    return "/".join(p for p in (stage, case, loop, metric) if p)


def describe_check(name: str, where: str, value: float, limit: float, relation: str, note: str = "") -> str:
    """One line for a check (also for a check record read back from a file)."""
    if relation == "stable":
        kind = "spectral radius" if limit == 1.0 else "largest real part of the poles"
        what = f"{kind} {_fmt(value)} (must be < {_fmt(limit)})"
    else:
        what = f"{_fmt(value)} (limit {relation} {_fmt(limit)})"
    note = f"; {note}" if note else ""
    return f"{name} at {where}: {what}{note}"


@dataclass(frozen=True, kw_only=True)
class Check:
    """One evaluated check: a value against a limit, and what it is about.

    Identity (the name ``stage/case/loop/metric`` is made of the parts that are set,
    e.g. ``grid/velocity/disk_margin``, ``box/stable``, ``moving/sweep/growth``,
    ``goal/discrete/position/creep``):

    ``stage``
        Where the check was made: ``"grid"``, ``"mesh"``, ``"continuous"``,
        ``"discrete"``, ``"delay"``, ``"box"``, ``"moving"``, ``"baseline"``,
        ``"robust_pi"``, ``"goal"``, ``"pi"``, ... (``""`` for none).
    ``case``
        A sub-case of the stage, or None: the metrics case of a goal
        (``"continuous"``, ``"discrete_plus30"``, ...) or the moving-parameter
        simulation (``"example"``, ``"sweep"``, ``"fast"``).
    ``loop``
        ``"velocity"``, ``"position"``, or None for a check of the whole cascade.
    ``metric``
        What is checked (``"stable"``, ``"disk_margin"``, ``"gamma_ratio"``, ...).

    ``relation`` is ``">="`` or ``"<="`` (value against limit) or ``"stable"``:
    the value is the spectral radius of a discrete closed loop (limit 1) or the
    spectral abscissa (largest real part of the poles) of a continuous one
    (limit 0), and must be below the limit.  :attr:`passed` follows from the
    value, the limit and the relation by :func:`verdict`, so it cannot disagree
    with them.  ``informational`` checks are reported but never make a run fail.
    """

    stage: str
    case: str | None = None
    loop: str | None = None
    metric: str
    point: Point | None = None
    value: float
    limit: float
    relation: str
    informational: bool = False
    note: str = ""

    def __post_init__(self) -> None:
        if self.relation not in RELATIONS:
            raise ValueError(f"unknown relation {self.relation!r} (known: {', '.join(RELATIONS)})")

    @property
    def name(self) -> str:
        """``stage/case/loop/metric`` (the parts that are set), as in reports and verify.json."""
        return check_name(self.stage, self.case, self.loop, self.metric)

    @property
    def passed(self) -> bool:
        """The verdict (:func:`verdict` of value, limit and relation)."""
        return verdict(self.value, self.limit, self.relation)

    @property
    def slack(self) -> float:
        """Relative distance to the limit (negative when failed)."""
        v, lim = self.value, self.limit
        if self.relation == "stable":
            # a stable loop with integral action has a pole just inside the stability
            # boundary: that is no measure of how close it is to failing, so stable loops
            # rank last and unstable ones first (below every failed margin)
            if self.passed:
                return math.inf
            return -1.0 - (v - lim) if math.isfinite(v) else -math.inf
        if not math.isfinite(lim):
            return math.inf
        if not math.isfinite(v):
            return -math.inf if self.relation == "<=" else math.inf
        scale = abs(lim) if lim != 0 else 1.0
        return (v - lim) / scale if self.relation == ">=" else (lim - v) / scale

    @property
    def miss(self) -> float:
        """By how much a failed ``<=`` / ``>=`` check misses its limit, relative to it (0 when passed).

        NaN for stability checks and for limits of 0 or infinity, where a relative miss means nothing.
        """
        if self.passed:
            return 0.0
        if self.relation not in ("<=", ">=") or self.limit == 0 or not math.isfinite(self.limit):
            return math.nan
        return -self.slack

    def where(self) -> str:
        """The point's label, or what a check without a point is about."""
        if self.point is not None:
            return self.point.label()
        return "the simulation" if self.stage == "moving" else "the table"

    def describe(self) -> str:
        return describe_check(self.name, self.where(), self.value, self.limit, self.relation, self.note)

    def as_dict(self) -> dict[str, Any]:
        """The check as JSON values: value and limit spelled by :func:`~lpv_hinf.jsonfile.json_value`
        (so two dicts of one failed NaN check compare equal)."""
        return {
            "name": self.name,
            "point": None if self.point is None else self.point.as_dict(),
            "value": json_value(self.value),
            "limit": json_value(self.limit),
            "relation": self.relation,
            "passed": self.passed,
            "informational": self.informational,
            "note": self.note,
        }


def loop_stability(
    axis: AxisParameters, Cv: control.LTI, Cp: control.LTI, Ts: float | None = None
) -> dict[str, float]:
    """The value of the ``stable`` check of both loops.

    Spectral radius of the discrete closed loops (``Ts`` given: ZOH plant,
    discrete controllers), or the largest real part of the poles of the
    continuous ones (``Ts=None``).
    """
    return {
        "velocity": spectral_abscissa(velocity_loop(axis, Cv, Ts=Ts).sys),
        "position": spectral_abscissa(position_loop(axis, Cv, Cp, Ts=Ts).sys),
    }


def loop_checks(
    scope: str,
    point: Point | None,
    metrics: Mapping[str, LoopMetrics],
    f_ar: float,
    th: Thresholds | None = None,
    *,
    settling: float | None = None,
    radius: Mapping[str, float] | None = None,
    continuous: bool = False,
    informational: bool = False,
) -> list[Check]:
    """The pass/fail checks of both loops at one point: the targets.

    Parameters
    ----------
    scope : str
        First part of every check name, e.g. ``"grid"`` (discrete loops at the
        grid points), ``"mesh"``, ``"continuous"``; names are ``scope/loop/metric``.
    point : Point or None
        Where (for the messages).
    metrics : mapping
        ``{"velocity": LoopMetrics, "position": LoopMetrics}``.
    f_ar : float
        The point's anti-resonance [Hz]; settling is judged in units of ``1/f_ar``.
    th : Thresholds, optional
        Default :func:`default_thresholds`.
    settling : float, optional
        Velocity-loop link settling limit in units of ``1/f_ar`` (default
        ``th.link_settling_grid``); the position loop uses
        ``settling * th.position_settling_factor``.
    radius : mapping, optional
        Per loop the value of the stability check (:func:`loop_stability`);
        without it the value is 0 (stable) or inf (unstable).
    continuous : bool
        The loops are continuous-time: the stability value is the largest real
        part of the poles, which must be < 0 (discrete: spectral radius < 1).
    informational : bool
        Flag every check informational (reported, never failing a run).
    """
    th = th or default_thresholds()
    settling = th.link_settling_grid if settling is None else settling
    out: list[Check] = []
    stable_limit = 0.0 if continuous else 1.0

    def add(loop: str, metric: str, value: float, limit: float, rel: str, note: str = "") -> None:
        v = float(value) if value is not None else math.nan
        out.append(
            Check(
                stage=scope,
                loop=loop,
                metric=metric,
                point=point,
                value=v,
                limit=float(limit),
                relation=rel,
                informational=informational,
                note=note,
            )
        )

    for loop in LOOPS:
        m = metrics[loop]
        if radius is not None:
            r = radius[loop]
        else:
            r = (-math.inf if continuous else 0.0) if m.stable else math.inf
        add(loop, "stable", r, stable_limit, "stable")
        if not m.stable:
            continue
        add(loop, "disk_margin", m.disk_margin, th.disk_margin, ">=")
        add(loop, "sensitivity_peak", m.sensitivity_peak, th.sensitivity_peak, "<=")
        if math.isfinite(th.complementary_peak):
            add(loop, "complementary_peak", m.complementary_peak, th.complementary_peak, "<=")
        add(loop, "zeta_min", m.zeta_min, th.zeta_min, ">=")
        add(loop, "motor_overshoot", m.motor.overshoot, th.overshoot, "<=")
        add(loop, "link_overshoot", m.link.overshoot, th.overshoot, "<=")
        lim = settling * (th.position_settling_factor if loop == "position" else 1.0)
        ts = m.link.settling_time if m.link.settled else math.inf
        add(
            loop,
            "link_settling",
            ts * f_ar,
            lim,
            "<=",
            f"{_fmt(ts)} s, f_ar {f_ar:.3g} Hz (value and limit in units of 1/f_ar)"
            + ("" if m.link.settled else "; not settled"),
        )
    return out


def target_checks(
    axis: AxisParameters,
    Cv: control.LTI,
    Cp: control.LTI,
    metrics: Mapping[str, LoopMetrics],
    *,
    Ts: float | None = None,
    scope: str | None = None,
    point: Point | None = None,
    thresholds: Thresholds | None = None,
) -> list[Check]:
    """The targets of one delivered cascade: :func:`loop_checks` with everything derived from the axis.

    This is what ``lpv-hinf schedule`` applies to every grid point (once with the
    continuous controllers, once with the discrete ones, scopes ``continuous`` and
    ``grid``) and what a single design should apply too.

    Parameters
    ----------
    axis : AxisParameters
        The plant the loops were closed around (its anti-resonance scales the
        settling limits).
    Cv, Cp : control.LTI
        Velocity and position controllers, continuous (``Ts=None``) or discrete at ``Ts``.
    metrics : mapping
        ``{"velocity": LoopMetrics, "position": LoopMetrics}`` of these loops.
    Ts : float, optional
        Sample time of discrete controllers (ZOH plant); None for continuous ones.
    scope : str, optional
        First part of the check names (default ``"continuous"`` or ``"discrete"``).
    point : Point, optional
        Where (for the messages).
    thresholds : Thresholds, optional
        Default :func:`default_thresholds`; the settling limit is ``link_settling_grid``.

    Examples
    --------
    >>> checks = target_checks(axis, vel.continuous, pos.continuous, m_ct)          # doctest: +SKIP
    >>> checks += target_checks(axis, vel.discrete, pos.discrete, m_dt, Ts=5e-4)    # doctest: +SKIP
    >>> targets_met(checks), [c.describe() for c in failed(checks)]                 # doctest: +SKIP
    """
    th = thresholds or default_thresholds()
    f_ar = anti_resonance(axis)[0] / (2 * math.pi)
    return loop_checks(
        scope or ("continuous" if Ts is None else "discrete"),
        point,
        metrics,
        f_ar,
        th,
        settling=th.link_settling_grid,
        radius=loop_stability(axis, Cv, Cp, Ts),
        continuous=Ts is None,
    )


def failed(checks: Iterable[Check]) -> list[Check]:
    """The failed checks that count (not the informational ones)."""
    return [c for c in checks if not c.passed and not c.informational]


def targets_met(checks: Iterable[Check]) -> bool:
    """True when no check that counts failed."""
    return not failed(checks)


def crossover_warning(loop: str, crossover: float, sample_time: float, *, where: str = "") -> str | None:
    """One line when ``crossover`` [rad/s] is above a fifth of the Nyquist frequency, else None.

    ``where`` is added after the frequency (e.g. ``" at 3 of 63 grid points"``).
    """
    nyq = math.pi / float(sample_time)
    lim = CROSSOVER_NYQUIST_FRACTION * nyq
    if not (math.isfinite(crossover) and crossover > lim):
        return None
    return (
        f"warning: {loop} loop crossover {crossover:.4g} rad/s{where} is above a fifth of the "
        f"Nyquist frequency ({lim:.4g} rad/s at Ts = {sample_time:g} s): the discrete loop "
        "departs from the continuous design; use a shorter sample time or slower specs"
    )
