"""The typed results of a verification run (``lpv-hinf verify``, :mod:`lpv_hinf.analysis.verify`).

One small frozen record per thing measured: the metrics of both loops at a point
(:class:`PointMetrics`), a grid point (:class:`GridRecord`: its metrics, the gamma
re-check, the delay check, the uncertainty box, the PI yardsticks), a mesh point
(:class:`MeshRecord`), the moving-parameter simulations (:class:`MovingResult`), the
comparison with a PI yardstick (:class:`Comparison`) and the per-check summary
(:class:`CheckSummary`).  The report reads their attributes; each record's ``as_dict()``
is its object in ``verify.json`` (docs/verification.md), with the numbers as they are
(non-finite ones included: :meth:`~lpv_hinf.analysis.verify.VerifyResult.to_json` spells them
``"inf"`` / null with :func:`lpv_hinf.jsonfile.json_value`).

Every record is a plain dataclass of numbers, strings, arrays and other records, so the
work units of a parallel run (:mod:`lpv_hinf.analysis.parallel`) return them through
pickling unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .metrics import LoopMetrics
from .targets import Check, Point

__all__ = [
    "PointMetrics",
    "GammaRecheck",
    "LoopRobustness",
    "ParameterOffset",
    "BoxResult",
    "BaselineRecord",
    "GridRecord",
    "MeshRecord",
    "CascadeSimulation",
    "MovingMetrics",
    "MovingCase",
    "MovingMapping",
    "MovingPlan",
    "MovingResult",
    "ComparedPoint",
    "Comparison",
    "CheckSummary",
    "worst_record",
]

LOOPS = ("velocity", "position")


def _loop_name(loop: str) -> str:
    if loop not in LOOPS:
        raise ValueError(f"unknown loop {loop!r} (known: velocity, position)")
    return loop


# ---------------------------------------------------------------------------
# metrics and checks at a point
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class PointMetrics:
    """The metrics (docs/metrics.md) of both loops of the cascade at one point.

    Attributes
    ----------
    f_ar_hz : float
        The point's anti-resonance [Hz] (settling is judged in units of ``1 / f_ar``).
    velocity, position : LoopMetrics
    """

    f_ar_hz: float
    velocity: LoopMetrics
    position: LoopMetrics

    def loop(self, loop: str) -> LoopMetrics:
        """The metrics of ``loop`` (``"velocity"`` or ``"position"``)."""
        return self.velocity if _loop_name(loop) == "velocity" else self.position

    def link_settling_far(self, loop: str) -> float:
        """Link 2 % settling time in units of ``1 / f_ar``; NaN when the link has not settled."""
        m = self.loop(loop)
        if m.link is None or not m.link.settled:
            return math.nan
        return float(m.link.settling_time * self.f_ar_hz)

    def value(self, loop: str, name: str) -> float:
        """One number of ``loop``: a :class:`LoopMetrics` field or ``link_settling_far``
        (NaN where it is not defined).  This is how the heatmaps and the comparison select
        the metric their table names."""
        if name == "link_settling_far":
            return self.link_settling_far(loop)
        v = getattr(self.loop(loop), name)
        return math.nan if v is None else float(v)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"f_ar_hz": self.f_ar_hz}
        for loop in LOOPS:
            d = dataclasses.asdict(self.loop(loop))
            far = self.link_settling_far(loop)
            d["link_settling_far"] = None if math.isnan(far) else far
            out[loop] = d
        return out


@dataclass(frozen=True)
class GammaRecheck:
    """The gamma re-check of one loop at a grid point (:func:`~lpv_hinf.analysis.verify.gamma_recheck`).

    ``norm`` is ``||T_wz||_inf`` of the stored generalized plant closed with the stored
    continuous controller, ``ratio = norm / gamma``; ``order`` the plant's order.  A loop
    the table has no data for carries NaN numbers and ``not_available`` (why).
    """

    gamma: float
    gamma_opt: float
    norm: float
    ratio: float
    order: int | None = None
    not_available: str = ""

    @classmethod
    def missing(cls, why: str) -> GammaRecheck:
        nan = math.nan
        return cls(nan, nan, nan, nan, None, why)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"gamma": self.gamma, "gamma_opt": self.gamma_opt, "norm": self.norm}
        out["ratio"] = self.ratio
        if self.not_available:
            out["not_available"] = self.not_available
        else:
            out["order"] = self.order
        return out


@dataclass(frozen=True)
class LoopRobustness:
    """Spectral radius and disk margin of both discrete loops (the disk margin is 0 when unstable)."""

    velocity_radius: float
    velocity_disk_margin: float
    position_radius: float
    position_disk_margin: float

    def radius(self, loop: str) -> float:
        return self.velocity_radius if _loop_name(loop) == "velocity" else self.position_radius

    def disk_margin(self, loop: str) -> float:
        return self.velocity_disk_margin if _loop_name(loop) == "velocity" else self.position_disk_margin

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


class ParameterOffset(NamedTuple):
    """A plant parameter of the worst case in the uncertainty box: its value and relative offset."""

    value: float
    relative: float


@dataclass(frozen=True)
class BoxResult:
    """The worst case of the uncertainty box around one grid point (:func:`~.verify.box_search`).

    Attributes
    ----------
    worst_score : float
        The smaller disk margin of the two loops there while both are stable, else
        ``1 - spectral radius`` (< 0).
    worst_loop : str
        The loop that sets it.
    worst : dict of str to ParameterOffset
        The worst plant (empty when the box has no width).
    loops : LoopRobustness
        Both loops at the worst plant (the full computation).
    evaluations : int
    optimizer : dict or None
        What the local search did (``ran``, ``start_score``, ``end_score``, ``message``,
        ``nfev``); None when the box has no width.
    screening_score : float or None
        The search's own score at the worst plant (None when the box has no width).
    """

    worst_score: float
    worst_loop: str
    worst: dict[str, ParameterOffset]
    loops: LoopRobustness
    evaluations: int
    optimizer: dict[str, Any] | None = None
    screening_score: float | None = None

    @property
    def stable(self) -> bool:
        """Both loops stable at the worst plant (the score is positive)."""
        return bool(self.worst_score > 0)

    @property
    def radius(self) -> float:
        """The larger spectral radius of the two loops at the worst plant."""
        return max(self.loops.velocity_radius, self.loops.position_radius)

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "worst_score": self.worst_score,
            "worst_loop": self.worst_loop,
            "stable": self.stable,
            "worst": {n: o._asdict() for n, o in self.worst.items()},
            **self.loops.as_dict(),
            "evaluations": self.evaluations,
        }
        if self.optimizer is not None:
            out["optimizer"] = dict(self.optimizer)
        if self.screening_score is not None:
            out["screening_score"] = self.screening_score
        return out


@dataclass(frozen=True)
class BaselineRecord:
    """A PI yardstick at one grid point: its gains and the metrics of its loops, or why there is none.

    ``metrics`` is None when the loops' metrics could not be computed (a failed
    ``metrics`` check says why).
    """

    gains: dict[str, float] = field(default_factory=dict)
    metrics: PointMetrics | None = None
    error: str = ""

    def as_dict(self) -> dict[str, Any]:
        if self.error:
            return {"error": self.error}
        return {
            "gains": dict(self.gains),
            "metrics": None if self.metrics is None else self.metrics.as_dict(),
        }


@dataclass
class GridRecord:
    """Everything measured at one grid point.

    Attributes
    ----------
    point : Point
    f_ar_hz : float
    status : int
        The table's design status (0: designed); a point that was not designed has only
        ``status_reason``.
    metrics : PointMetrics or None
        The discrete loops (None: they could not be computed).
    continuous_metrics : PointMetrics or None
        The continuous loops, when ``continuous_checked``.
    continuous_checked : bool
        The table holds the continuous controllers and they could be read.
    gamma : dict of str to GammaRecheck, or None
        Per loop; None when no loop can be re-checked or the re-check failed.
    delay : LoopRobustness or None
        One extra sample of delay.
    box : BoxResult or None
        The uncertainty box (not run with ``--quick``).
    baseline, robust_baseline : BaselineRecord or None
        The reference-tuned and the robust PI yardsticks.
    """

    point: Point
    f_ar_hz: float
    status: int
    status_reason: str = ""
    metrics: PointMetrics | None = None
    continuous_metrics: PointMetrics | None = None
    continuous_checked: bool = False
    gamma: dict[str, GammaRecheck] | None = None
    delay: LoopRobustness | None = None
    box: BoxResult | None = None
    baseline: BaselineRecord | None = None
    robust_baseline: BaselineRecord | None = None

    @property
    def designed(self) -> bool:
        return self.status == 0

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"point": self.point.as_dict(), "f_ar_hz": self.f_ar_hz, "status": self.status}
        if not self.designed:
            out["status_reason"] = self.status_reason
            return out
        out["metrics"] = None if self.metrics is None else self.metrics.as_dict()
        if self.continuous_checked:
            cm = self.continuous_metrics
            out["continuous_metrics"] = None if cm is None else cm.as_dict()
        if self.gamma is not None:
            out["gamma"] = {lp: g.as_dict() for lp, g in self.gamma.items()}
        if self.delay is not None:
            out["delay"] = self.delay.as_dict()
        if self.box is not None:
            out["box"] = self.box.as_dict()
        for key, rec in (("baseline", self.baseline), ("robust_baseline", self.robust_baseline)):
            if rec is not None:
                out[key] = rec.as_dict()
        return out


@dataclass(frozen=True)
class MeshRecord:
    """One point between the grid points: its metrics, or why it was not checked (``error``)."""

    point: Point
    f_ar_hz: float
    metrics: PointMetrics | None = None
    error: str = ""

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"point": self.point.as_dict(), "f_ar_hz": self.f_ar_hz}
        if self.error:
            out["error"] = self.error
        else:
            out["metrics"] = None if self.metrics is None else self.metrics.as_dict()
        return out


# ---------------------------------------------------------------------------
# moving parameter
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CascadeSimulation:
    """Time series of one simulation of the discrete cascade (:func:`~.verify.simulate_cascade`).

    Angles and velocities on the motor side: ``link_position = Kr theta_l``,
    ``link_velocity = Kr omega_l``, ``twist = Kr delta``, ``twist_velocity = omega_m - Kr omega_l``;
    ``current`` [A]; ``saturated`` per sample; ``parameters``: the scheduling parameters by name.
    """

    t: np.ndarray
    reference: np.ndarray
    motor_position: np.ndarray
    link_position: np.ndarray
    motor_velocity: np.ndarray
    link_velocity: np.ndarray
    twist: np.ndarray
    twist_velocity: np.ndarray
    current: np.ndarray
    saturated: np.ndarray
    parameters: dict[str, np.ndarray] = field(default_factory=dict)

    def signals(self) -> dict[str, np.ndarray]:
        """Every series by name (the signals, then the scheduling parameters), as in ``moving.npz``."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "parameters"}
        out.update(self.parameters)
        return out


@dataclass(frozen=True)
class MovingMetrics:
    """What one moving-parameter simulation measured (:func:`~lpv_hinf.analysis.verify.moving_metrics`).

    A simulation that could not run (``MovingCase.error``) has only ``finite = False`` and
    ``growth = inf``; the other numbers are then None.
    """

    finite: bool
    duration_s: float | None = None
    periods: int | None = None
    link_error_max: float | None = None
    link_error_settled: float | None = None
    link_error_rms: float | None = None
    twist_peak: float | None = None
    twist_velocity_peak: float | None = None
    period_twist_velocity_peaks: list[float] | None = None
    growth: float = math.inf
    current_peak: float | None = None
    saturated_fraction: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class MovingCase:
    """One moving-parameter simulation: its metrics and series, or why it could not run."""

    metrics: MovingMetrics
    series: CascadeSimulation | None = None
    error: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The verify.json object (the series go to the report's ``moving.npz`` instead)."""
        out: dict[str, Any] = {"error": self.error} if self.error else {}
        out["metrics"] = self.metrics.as_dict()
        return out


@dataclass(frozen=True)
class MovingMapping:
    """How the arm's inertia range and rate bound map onto the table's link-inertia axis."""

    arm: str
    arm_path: str
    arm_inertia_range: tuple[float, float]
    arm_rate_bound: float
    table_inertia_range: tuple[float, float]
    scale: float
    rate_bound: float
    fast_rate: float
    other_parameters: dict[str, float]

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["arm_inertia_range"] = list(self.arm_inertia_range)
        d["table_inertia_range"] = list(self.table_inertia_range)
        return d


@dataclass(frozen=True)
class MovingPlan:
    """The moving-parameter cases before they run (:func:`~lpv_hinf.analysis.verify.moving_plan`):
    ``cases`` as ``(name, t, scheduling parameters along t)``, or ``skipped`` (why not)."""

    mapping: MovingMapping | None = None
    cases: list[tuple[str, np.ndarray, dict[str, np.ndarray]]] = field(default_factory=list)
    skipped: str = ""


@dataclass(frozen=True)
class MovingResult:
    """Check 4 of a run: the simulations by case name, or why they were not run (``skipped``)."""

    mapping: MovingMapping | None = None
    cases: dict[str, MovingCase] = field(default_factory=dict)
    skipped: str = ""

    def as_dict(self) -> dict[str, Any]:
        if self.skipped:
            return {"skipped": self.skipped}
        return {
            "mapping": None if self.mapping is None else self.mapping.as_dict(),
            "cases": {k: c.as_dict() for k, c in self.cases.items()},
        }


# ---------------------------------------------------------------------------
# comparison with the PI yardsticks, check summary
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ComparedPoint:
    """One grid point of a comparison: the H-infinity schedule's value and the PI's."""

    index: tuple[int, ...]
    params: dict[str, float]
    hinf: float
    pi: float

    def as_dict(self) -> dict[str, Any]:
        return {"index": list(self.index), "params": dict(self.params), "hinf": self.hinf, "pi": self.pi}


@dataclass(frozen=True)
class Comparison:
    """One metric compared point by point: where the schedule is better and where the PI is."""

    loop: str
    field: str
    better: str  # "lower" or "higher"
    hinf_better: list[ComparedPoint]
    pi_better: list[ComparedPoint]

    def as_dict(self) -> dict[str, Any]:
        return {
            "loop": self.loop,
            "field": self.field,
            "better": self.better,
            "hinf_better": [p.as_dict() for p in self.hinf_better],
            "pi_better": [p.as_dict() for p in self.pi_better],
        }


@dataclass(frozen=True)
class CheckSummary:
    """All evaluations of one check (one name): how many, how many failed, the worst one."""

    name: str
    evaluated: int
    failed: int
    informational: bool
    relation: str
    limit: float
    worst: Check

    @property
    def worst_value(self) -> float:
        return self.worst.value

    @property
    def worst_label(self) -> str:
        return self.worst.where()

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "evaluated": self.evaluated,
            "failed": self.failed,
            "informational": self.informational,
            "relation": self.relation,
            "limit": self.limit,
            "worst_value": self.worst.value,
            "worst_at": None if self.worst.point is None else self.worst.point.as_dict(),
            "worst_label": self.worst_label,
        }


def worst_record(check: Check | None) -> dict[str, Any]:
    """The verify.json ``worst`` object of the worst loop check (``{}`` when there is none)."""
    if check is None:
        return {}
    return {
        "check": check.name,
        "slack": check.slack,
        "point": check.point.as_dict(),
        "label": check.point.label(),
        "value": check.value,
        "limit": check.limit,
    }
