"""Verification of a schedule table read back from disk (``lpv-hinf verify``).

Everything here starts from the HDF5 file: the controllers are the table's discrete
sections (looked up with the runtime :class:`~lpv_hinf.implement.scheduler.Schedule`)
and its stored continuous controllers, the plant is rebuilt from ``/plant``, and the
gamma re-check closes the generalized plant stored in the table (``/<loop>/genplant``)
with the stored continuous controller.  No in-memory design object is used, and
nothing is rebuilt with the design code (no weights, no generalized plant): this
module imports nothing from :mod:`lpv_hinf.workflow`.

Checks (docs/verification.md has the details and how to read the report):

1. **Grid points** - at every grid point, both loops of the cascade in discrete
   time (ZOH plant, the table's controllers): stability, disk / gain / phase
   margins, ``||S||_inf``, ``||T||_inf``, ``zeta_min``, motor and link step
   metrics; the same checks of the continuous loops (the stored continuous
   controllers), which are the targets the schedule job applies
   (:mod:`lpv_hinf.analysis.targets`); and ``gamma`` against ``||T_wz||_inf`` of
   the delivered continuous controller closed around the stored generalized plant.
2. **Between grid points** - the same loop checks on a mesh refined ``N`` times
   (``N - 1`` extra points per cell edge, every combination that is not a grid
   point), with the controllers interpolated by the scheduler and the plant at
   the mesh point.
3. **Beyond the grid** - worst case over an uncertainty box around every grid
   point (corners, random samples, a bounded local search) for stability and
   disk margin, and one extra sample of computational delay.
4. **Moving parameter** - time simulations of the discrete cascade run by
   :class:`~lpv_hinf.implement.scheduler.CascadeRunner` against a two-mass plant
   whose link inertia moves (the arm's example trajectory, a triangle sweep at the
   arm's inertia-rate bound and a faster one).
5. Thresholds from ``lpv_hinf/data/verify_defaults.toml`` (``--config`` overrides).
6. **PI baseline** - tuned at every grid point and put through the same checks,
   for comparison only (it never makes verification fail).

Reference prefilters (format version 2, ``u = C (F r - y)``): the reference-step
metrics (motor and link overshoot and settling, steady-state error) of each
loop are those of the reference passed through the table's prefilter -- the
discrete one (``/<loop>/prefilter_sos`` or ``prefilter_ss``, interpolated by the
scheduler) for the discrete loops, the stored continuous one
(``<loop>/prefilter_continuous_*``) for the continuous loops.  The feedback
metrics of a loop (stability, margins, ``||S||``, ``||T||``, ``zeta_min``, load and
noise response) do not depend on its own prefilter and are computed as before;
the velocity prefilter, however, sits inside the position loop (the position
controller's output is the velocity loop's reference), so the position loop is
always closed through it -- in its metrics, its stability, the uncertainty box,
the delay check and the moving-parameter simulation.

The entry point of the command line is :func:`run_verify`; :func:`verify_table`
returns a :class:`VerifyResult` for programmatic use, and
:mod:`lpv_hinf.analysis.report` turns it into text, JSON, figures and HTML.

Given an executor (``concurrent.futures``: the command line makes one from
``--workers`` / ``--dask``), the grid points, mesh points, boxes, PI baselines and
moving-parameter cases run on its workers (:mod:`lpv_hinf.analysis.parallel`).
Each work unit is a function of the table file, the config and its point alone
and the results are collected in the points' order, so a parallel run gives the
result of a sequential one.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import control
import numpy as np
import scipy.linalg as sla
import tomllib

from ..errors import LpvHinfError
from ..implement.discrete import discretize, sos_ss
from ..implement.scheduler import CascadeRunner, Schedule, ScheduledController
from ..implement.table import ScheduleTable, grid_shape, read_table
from ..jsonfile import json_number, json_value
from ..lti.frequency import freqresp
from ..lti.norms import hinf_norm, spectral_abscissa
from ..model.axis import PHYSICAL_NAMES, AxisParameters, anti_resonance, axis_ss
from .loops import ClosedLoop, position_loop, velocity_loop
from .metrics import LoopMetrics, disk_margin, response_horizon, step_metrics, step_response, time_grid
from .targets import (
    DEFAULTS_PATH,
    Check,
    Point,
    Thresholds,
    VerifyConfigError,
    _fmt,
    _number,
    loop_checks,
    loop_stability,
    parse_thresholds,
)
from .verify_records import (
    BaselineRecord,
    BoxResult,
    CascadeSimulation,
    CheckSummary,
    ComparedPoint,
    Comparison,
    GammaRecheck,
    GridRecord,
    LoopRobustness,
    MeshRecord,
    MovingCase,
    MovingMapping,
    MovingMetrics,
    MovingPlan,
    MovingResult,
    ParameterOffset,
    PointMetrics,
    worst_record,
)

__all__ = [
    "DEFAULTS_PATH",
    "VerifyConfigError",
    "Thresholds",
    "BoxSettings",
    "MovingSettings",
    "VerifyConfig",
    "load_config",
    "Point",
    "Check",
    "PlantModel",
    "VerifyResult",
    "refined_axes",
    "mesh_points",
    "point_metrics",
    "continuous_metrics",
    "loop_checks",
    "gamma_availability",
    "gamma_recheck",
    "stored_genplant",
    "continuous_controller",
    "continuous_prefilter",
    "prefilter_ss",
    "zpk_realization",
    "box_search",
    "delay_check",
    "simulate_cascade",
    "moving_parameter",
    "moving_plan",
    "moving_case",
    "moving_checks",
    "baseline_at",
    "verify_table",
]

_LOOPS = ("velocity", "position")


# ---------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BoxSettings:
    """The uncertainty box around each grid point (``[box]``).

    ``relative`` maps a physical parameter name to the relative half-width of its
    interval (0.3 = +-30 %).
    """

    relative: dict[str, float] = field(
        default_factory=lambda: {"link_inertia": 0.3, "stiffness": 0.2, "motor_inertia": 0.2}
    )
    samples: int = 24
    seed: int = 0
    optimizer_evaluations: int = 40


@dataclass(frozen=True)
class MovingSettings:
    """The moving-parameter simulations (``[moving]``)."""

    arm: str = ""
    trajectory: str = ""
    trajectory_duration: float = 20.0
    sweep_duration: float = 8.0
    fast_factor: float = 5.0
    period: float = 2.0
    amplitude: float = 1.0
    ramp_time: float = 0.5


@dataclass(frozen=True)
class VerifyConfig:
    """Everything that parameterizes a verification run besides the table."""

    thresholds: Thresholds = Thresholds()
    box: BoxSettings = BoxSettings()
    moving: MovingSettings = MovingSettings()
    baseline: bool = True
    source: str = "defaults"

    def as_dict(self) -> dict[str, Any]:
        return {
            "thresholds": json_value(dataclasses.asdict(self.thresholds)),
            "box": {**self.box.relative, **{k: getattr(self.box, k) for k in _BOX_SETTINGS}},
            "moving": dataclasses.asdict(self.moving),
            "baseline": {"enabled": self.baseline},
            "source": self.source,
        }


_BOX_SETTINGS = ("samples", "seed", "optimizer_evaluations")


def _read_toml(path: Path, what: str) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        raise VerifyConfigError(f"{p}: no such {what}")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise VerifyConfigError(f"{p}: cannot read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise VerifyConfigError(f"{p}: not valid TOML ({exc})") from None


def load_config(path: str | os.PathLike[str] | None = None) -> VerifyConfig:
    """The shipped defaults, overridden by the TOML file ``path`` (if given).

    Raises
    ------
    VerifyConfigError
        Missing or invalid file, unknown table or key (the message names it), or a
        value of the wrong type or out of range.
    """
    base = _read_toml(DEFAULTS_PATH, "defaults file")
    where = "defaults"
    user: dict[str, Any] = {}
    if path is not None:
        where = str(path)
        user = _read_toml(Path(path), "config file")
        for sec, val in user.items():
            if sec not in base:
                raise VerifyConfigError(f"{where}: unknown table [{sec}] (known: {', '.join(sorted(base))})")
            if not isinstance(val, dict):
                raise VerifyConfigError(f"{where}: [{sec}] must be a table")
            for key in val:
                known = set(base[sec]) | (set(PHYSICAL_NAMES) if sec == "box" else set())
                if key not in known:
                    raise VerifyConfigError(
                        f"{where}: unknown key '{sec}.{key}' (known: {', '.join(sorted(known))})"
                    )
    merged = {sec: {**vals, **user.get(sec, {})} for sec, vals in base.items()}
    # (unknown user keys were refused above: a missing or unknown key here is in the defaults file)
    thresholds = parse_thresholds(merged["thresholds"], where)
    box = merged["box"]
    rel = {}
    for k, v in box.items():
        if k in _BOX_SETTINGS:
            continue
        if k not in PHYSICAL_NAMES:
            raise VerifyConfigError(f"{where}: unknown key 'box.{k}'")
        x = _number(v, f"box.{k}", where)
        if x >= 1.0:
            raise VerifyConfigError(f"{where}: box.{k} must be < 1 (a relative half-width), got {v!r}")
        if x > 0:
            rel[k] = x
    box_s = BoxSettings(
        relative=rel,
        samples=_number(box["samples"], "box.samples", where, integer=True),
        seed=_number(box["seed"], "box.seed", where, integer=True),
        optimizer_evaluations=_number(
            box["optimizer_evaluations"], "box.optimizer_evaluations", where, integer=True
        ),
    )
    mv = merged["moving"]
    if not isinstance(mv["arm"], str):
        raise VerifyConfigError(f"{where}: moving.arm must be a string (a path, or '' for the shipped arm)")
    if not isinstance(mv["trajectory"], str):
        raise VerifyConfigError(
            f"{where}: moving.trajectory must be a string (a .npz path from 'lpv-hinf workspace', or '')"
        )
    vals: dict[str, Any] = {"arm": mv["arm"], "trajectory": mv["trajectory"]}
    for f in dataclasses.fields(MovingSettings):
        if f.name in ("arm", "trajectory"):
            continue
        x = _number(mv[f.name], f"moving.{f.name}", where)
        if x <= 0:
            raise VerifyConfigError(f"{where}: moving.{f.name} must be > 0, got {mv[f.name]!r}")
        vals[f.name] = x
    if vals["ramp_time"] >= 0.5 * vals["period"]:
        raise VerifyConfigError(f"{where}: moving.ramp_time must be shorter than half of moving.period")
    enabled = merged["baseline"]["enabled"]
    if not isinstance(enabled, bool):
        raise VerifyConfigError(f"{where}: baseline.enabled must be true or false, got {enabled!r}")
    return VerifyConfig(
        thresholds=thresholds,
        box=box_s,
        moving=MovingSettings(**vals),
        baseline=enabled,
        source=where,
    )


# ---------------------------------------------------------------------------
# points, plant, controllers
# ---------------------------------------------------------------------------


class PlantModel:
    """The plant of the table at any point of the scheduling space.

    Scheduling parameters take the point's values; a parameter stored as a scalar
    is fixed; a non-scheduling parameter stored per grid point is interpolated
    multilinearly between grid points (and clamped outside the grid).
    """

    def __init__(self, table: ScheduleTable) -> None:
        self.table = table
        self.names = tuple(table.parameter_names)
        self.axes = [np.asarray(table.axes[n], float) for n in self.names]
        self._fixed: dict[str, float] = {}
        self._gridded: dict[str, np.ndarray] = {}
        for k, v in table.plant.items():
            if k in self.names:
                continue
            arr = np.asarray(v, float)
            if arr.ndim == 0:
                self._fixed[k] = float(arr)
            else:
                self._gridded[k] = arr

    def at_index(self, index: tuple[int, ...]) -> AxisParameters:
        """The plant stored at a grid point."""
        d = {
            k: float(np.asarray(v, float)[index]) if np.ndim(v) else float(v)
            for k, v in self.table.plant.items()
        }
        return AxisParameters(**d)

    def at(self, params: Mapping[str, float]) -> AxisParameters:
        """The plant at the scheduling parameters ``params``."""
        d = dict(self._fixed)
        for k, arr in self._gridded.items():
            d[k] = float(self._interp(arr, params))
        for n in self.names:
            d[n] = float(params[n])
        return AxisParameters(**d)

    def _interp(self, arr: np.ndarray, params: Mapping[str, float]) -> float:
        idx_w: list[list[tuple[int, float]]] = []
        for ax, n in zip(self.axes, self.names):
            x = min(max(float(params[n]), ax[0]), ax[-1])
            if ax.size == 1:
                idx_w.append([(0, 1.0)])
                continue
            i = min(int(np.searchsorted(ax, x, side="right")) - 1, ax.size - 2)
            t = (x - ax[i]) / (ax[i + 1] - ax[i])
            idx_w.append([(i, 1.0 - t), (i + 1, t)])
        total = 0.0
        for combo in itertools.product(*idx_w):
            w = math.prod(c[1] for c in combo)
            if w != 0.0:
                total += w * float(arr[tuple(c[0] for c in combo)])
        return total


def controller_ss(sc: ScheduledController) -> control.StateSpace:
    """A discrete state-space model of a scheduled controller (SOS or polytopic)."""
    if sc.sos is not None:
        return control.ss(sos_ss(sc.sos, sc.sample_time))
    A, B, C, D = sc.ss
    return control.ss(A, B, C, D, sc.sample_time)


def prefilter_ss(sc: ScheduledController) -> control.StateSpace | None:
    """The discrete reference prefilter of a scheduled controller, None when it is ``F = 1``."""
    if sc.prefilter_sos is not None:
        pf = np.asarray(sc.prefilter_sos, float)
        if np.array_equal(pf, np.tile([1.0, 0.0, 0.0, 1.0, 0.0, 0.0], (pf.shape[0], 1))):
            return None
        return control.ss(sos_ss(pf, sc.sample_time))
    if sc.prefilter_ss is not None and np.shape(sc.prefilter_ss[0])[0] > 0:
        return control.ss(*sc.prefilter_ss, sc.sample_time)
    return None


def _controllers(schedule: Schedule, params: Mapping[str, float]) -> tuple[control.StateSpace, ...]:
    return tuple(controller_ss(schedule.controller_at(loop, **params)) for loop in _LOOPS)


def _prefilters(schedule: Schedule, params: Mapping[str, float]) -> tuple[control.StateSpace | None, ...]:
    """The discrete prefilters ``(F_velocity, F_position)`` at ``params`` (None: ``F = 1``)."""
    return tuple(
        prefilter_ss(schedule.controller_at(loop, **params)) if schedule.has_prefilter(loop) else None
        for loop in _LOOPS
    )


def grid_point_list(table: ScheduleTable) -> list[Point]:
    """Every grid point of the table, in C order."""
    names = tuple(table.parameter_names)
    out = []
    for idx in np.ndindex(*grid_shape(table)):
        out.append(Point("grid", idx, {n: float(table.axes[n][i]) for n, i in zip(names, idx)}))
    return out


def refined_axes(table: ScheduleTable, refine: int) -> dict[str, np.ndarray]:
    """Every axis with ``refine - 1`` equally spaced values added inside each cell."""
    out = {}
    for n in table.parameter_names:
        a = np.asarray(table.axes[n], float)
        if a.size == 1 or refine <= 1:
            out[n] = a.copy()
            continue
        parts = [np.linspace(a[i], a[i + 1], refine + 1)[:-1] for i in range(a.size - 1)]
        out[n] = np.concatenate(parts + [a[-1:]])
    return out


def mesh_points(table: ScheduleTable, refine: int) -> list[Point]:
    """The refined mesh without the grid points themselves.

    With ``refine = N`` each cell edge gets ``N - 1`` extra points; the mesh is
    the tensor product of the refined axes, so it holds the extra points on the
    cell edges, on the faces and inside the cells.
    """
    names = tuple(table.parameter_names)
    ref = refined_axes(table, refine)
    out = []
    shape = tuple(ref[n].size for n in names)
    for idx in np.ndindex(*shape):
        on_grid = all((table.axes[n].size == 1) or (i % refine == 0) for n, i in zip(names, idx))
        if on_grid:
            continue
        out.append(Point("mesh", idx, {n: float(ref[n][i]) for n, i in zip(names, idx)}))
    return out


def f_ar_hz(axis: AxisParameters) -> float:
    """The anti-resonance of the axis in Hz."""
    return anti_resonance(axis)[0] / (2 * math.pi)


# ---------------------------------------------------------------------------
# metrics and checks of the two loops
# ---------------------------------------------------------------------------


def _reference_response(
    m: LoopMetrics, loop: Any, reference_output: str, link_output: str, t_ref: float
) -> LoopMetrics:
    """``m`` with its reference-step metrics (motor, link, steady-state error, horizon) taken
    from ``loop``, the same loop with the reference passed through its prefilter; the feedback
    metrics of ``m`` are kept.  Same horizon rule and step metrics as ``loop_metrics``."""
    if not m.stable:
        return m
    sys = loop.sys
    horizon = response_horizon(sys, t_ref)
    t = time_grid(sys, horizon)
    y = step_response(sys, 0, t)
    im, il = loop.index(reference_output), loop.index(link_output)
    dc = control.dcgain(control.ss(sys.A, sys.B[:, :1], sys.C[im : im + 1], sys.D[im : im + 1, :1], sys.dt))
    return dataclasses.replace(
        m,
        motor=step_metrics(t, y[im]),
        link=step_metrics(t, y[il]),
        steady_state_error=abs(1.0 - float(np.real(dc))),
        horizon=horizon,
    )


def _loop_metrics(
    axis: AxisParameters,
    Cv: control.LTI,
    Cp: control.LTI,
    Ts: float | None,
    Fv: control.LTI | None,
    Fp: control.LTI | None,
    nyquist: float | None,
) -> dict[str, LoopMetrics]:
    from .metrics import position_metrics, velocity_metrics

    mv = velocity_metrics(axis, Cv, Ts=Ts, nyquist=nyquist)
    if Fv is not None:
        mv = _reference_response(
            mv, velocity_loop(axis, Cv, Ts=Ts, prefilter=Fv), "motor_velocity", "link_velocity", 2.0
        )
    # the velocity prefilter is inside the position loop: its feedback metrics include it
    mp = position_metrics(axis, Cv, Cp, Ts=Ts, velocity_prefilter=Fv, nyquist=nyquist)
    if Fp is not None:
        loop = position_loop(axis, Cv, Cp, Ts=Ts, prefilter=Fp, velocity_prefilter=Fv)
        mp = _reference_response(mp, loop, "motor_position", "link_position", 3.0)
    return {"velocity": mv, "position": mp}


def point_metrics(
    axis: AxisParameters,
    Cv: control.StateSpace,
    Cp: control.StateSpace,
    Ts: float,
    Fv: control.LTI | None = None,
    Fp: control.LTI | None = None,
) -> dict[str, LoopMetrics]:
    """Metrics (docs/metrics.md) of the discrete velocity and position loops (ZOH plant).

    ``Fv``, ``Fp``: the discrete reference prefilters (None: ``F = 1``); the
    reference-step metrics are those of the prefiltered reference, the feedback
    metrics those of the loop (module docstring).

    Raises
    ------
    ArithmeticError
        When SLICOT cannot compute a norm (a loop at the very edge of stability);
        :func:`verify_table` records that as a failed ``metrics`` check.
    """
    return _loop_metrics(axis, Cv, Cp, Ts, Fv, Fp, None)


def continuous_metrics(
    axis: AxisParameters,
    Kv: control.StateSpace,
    Kp: control.StateSpace,
    *,
    nyquist: float | None = None,
    Fv: control.LTI | None = None,
    Fp: control.LTI | None = None,
) -> dict[str, LoopMetrics]:
    """Metrics of the continuous velocity and position loops (continuous controllers and prefilters).

    ``nyquist`` [rad/s] bounds the frequencies of the noise gain (the implementation's).
    """
    return _loop_metrics(axis, Kv, Kp, None, Fv, Fp, nyquist)


def loop_radius(
    axis: AxisParameters,
    Cv: control.LTI,
    Cp: control.LTI,
    Ts: float | None = None,
    Fv: control.LTI | None = None,
) -> dict[str, float]:
    """The value of the ``stable`` check of both loops (:func:`~lpv_hinf.analysis.targets.loop_stability`),
    with the position loop closed through the velocity prefilter ``Fv``."""
    if Fv is None:
        return loop_stability(axis, Cv, Cp, Ts)
    return {
        "velocity": spectral_abscissa(velocity_loop(axis, Cv, Ts=Ts).sys),
        "position": spectral_abscissa(position_loop(axis, Cv, Cp, Ts=Ts, velocity_prefilter=Fv).sys),
    }


def table_specs(table: ScheduleTable) -> Any:
    """The fixed time specs of the table (provenance ``specs`` as a JSON object), or None.

    None means the specs were derived at every point from its axis (``specs_from_axis``).

    Raises
    ------
    LpvHinfError
        When the provenance ``specs`` is a JSON object that is no set of specs.
    """
    from ..synthesis.specs import TimeSpecs

    raw = table.provenance.get("specs", "")
    if not raw:
        return None
    try:
        s = json.loads(raw)
    except json.JSONDecodeError:
        return None
    if not isinstance(s, dict):
        return None
    try:
        return TimeSpecs(**s)
    except (TypeError, LpvHinfError) as exc:
        raise LpvHinfError(f"provenance 'specs' cannot be read: {exc}") from None


def metrics_record(metrics: Mapping[str, LoopMetrics], f_ar: float) -> PointMetrics:
    """The metrics of both loops (``{"velocity": ..., "position": ...}``) with the point's
    anti-resonance ``f_ar`` [Hz], as a :class:`~lpv_hinf.analysis.verify_records.PointMetrics`."""
    return PointMetrics(float(f_ar), metrics["velocity"], metrics["position"])


# ---------------------------------------------------------------------------
# gamma re-check and the continuous loops (from the table alone)
# ---------------------------------------------------------------------------


def _roots(rows: np.ndarray) -> np.ndarray:
    r = np.asarray(rows, float).reshape(-1, 2)
    r = r[np.all(np.isfinite(r), axis=1)]
    return r[:, 0] + 1j * r[:, 1]


def has_continuous(table: ScheduleTable, loop: str) -> bool:
    """True when the table holds the delivered continuous controller of ``loop``."""
    return all(f"{loop}/continuous_{part}" in table.point_data for part in ("zeros", "poles", "gain"))


def stored_continuous(
    table: ScheduleTable, loop: str, index: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain of the delivered continuous controller at a grid point."""
    pd = table.point_data
    return (
        _roots(pd[f"{loop}/continuous_zeros"][index]),
        _roots(pd[f"{loop}/continuous_poles"][index]),
        float(np.asarray(pd[f"{loop}/continuous_gain"])[index]),
    )


def zpk_realization(zeros: np.ndarray, poles: np.ndarray, gain: float) -> control.StateSpace:
    """``gain prod(s - z) / prod(s - p)`` as a series of first- and second-order sections.

    No polynomial of high degree is formed, so lightly damped roots spread over
    many decades stay where they are.

    Raises
    ------
    LpvHinfError
        More zeros than poles, or zeros that cannot be paired with the sections.
    """
    from ..roots import assign_zeros, sections

    z, p = np.atleast_1d(np.asarray(zeros, complex)), np.atleast_1d(np.asarray(poles, complex))
    if z.size > p.size:
        raise LpvHinfError(f"stored controller has more zeros ({z.size}) than poles ({p.size})")
    ps = sections(p)
    try:
        zs = assign_zeros(sections(z), ps)
    except ValueError:
        raise LpvHinfError("stored controller: the zeros cannot be paired with the poles") from None
    from ..lti.pole_zero import sections_ss  # python-control's series of ss(tf(section)), bit for bit

    parts = [
        (np.real(np.poly(zg)) if zg.size else np.ones(1), np.real(np.poly(pg))) for pg, zg in zip(ps, zs)
    ]
    return sections_ss(parts, gain=float(gain))


def continuous_controller(table: ScheduleTable, loop: str, index: tuple[int, ...]) -> control.StateSpace:
    """The delivered continuous controller of ``loop`` at a grid point, as a state-space model."""
    return zpk_realization(*stored_continuous(table, loop, index))


def continuous_prefilter(
    table: ScheduleTable, loop: str, index: tuple[int, ...]
) -> control.StateSpace | None:
    """The stored continuous prefilter of ``loop`` at a grid point (``<loop>/prefilter_continuous_*``),
    None when the table has none there or it is ``F = 1`` (gain 1, no roots)."""
    pd = table.point_data
    keys = [f"{loop}/prefilter_continuous_{part}" for part in ("zeros", "poles", "gain")]
    if not all(k in pd for k in keys):
        return None
    z, p = _roots(pd[keys[0]][index]), _roots(pd[keys[1]][index])
    g = float(np.asarray(pd[keys[2]])[index])
    if z.size == 0 and p.size == 0 and g == 1.0:
        return None
    return zpk_realization(z, p, g)


def stored_genplant(
    table: ScheduleTable, loop: str, index: tuple[int, ...]
) -> tuple[control.StateSpace, int, int]:
    """The generalized plant of ``loop`` at a grid point: ``(P, nmeas, ncon)`` (padding removed)."""
    gp = table.genplant[loop]
    o = int(np.asarray(gp["order"])[index])
    A = np.asarray(gp["A"], float)[index][:o, :o]
    B = np.asarray(gp["B"], float)[index][:o, :]
    C = np.asarray(gp["C"], float)[index][:, :o]
    D = np.asarray(gp["D"], float)[index]
    if o == 0:
        return control.ss([], [], [], D), int(gp["nmeas"]), int(gp["ncon"])
    return control.ss(A, B, C, D), int(gp["nmeas"]), int(gp["ncon"])


def gamma_availability(table: ScheduleTable) -> dict[str, str]:
    """Per loop: ``""`` when gamma can be re-checked from the table, else why not."""
    out = {}
    for loop in _LOOPS:
        if loop not in table.genplant:
            out[loop] = f"the table has no /{loop}/genplant (generalized plant of the synthesis)"
        elif not has_continuous(table, loop):
            out[loop] = f"the table has no {loop}/continuous_* (delivered continuous controller)"
        elif f"{loop}/gamma" not in table.point_data:
            out[loop] = f"the table has no /{loop}/gamma"
        else:
            out[loop] = ""
    return out


def gamma_recheck(
    table: ScheduleTable, index: tuple[int, ...], loops: Iterable[str] = _LOOPS
) -> dict[str, GammaRecheck]:
    """Closed-loop ``||T_wz||_inf`` of the delivered continuous controllers, from the table alone.

    The generalized plant the synthesis used (``/<loop>/genplant``) is closed
    with the stored continuous controller (``control.lft(P, K)``, ``u = +K y``)
    and its norm computed with :func:`~lpv_hinf.lti.norms.hinf_norm`
    (``inf`` when the closed loop is unstable).  Nothing is rebuilt with the
    design code.

    Returns
    -------
    dict of str to GammaRecheck
        Per loop: ``gamma`` and ``gamma_opt`` (from the table), ``norm`` (the
        recomputed value), ``ratio = norm / gamma`` and ``order`` (of the plant).
    """
    out = {}
    nan = np.full(grid_shape(table), np.nan)
    for loop in loops:
        P, nmeas, ncon = stored_genplant(table, loop, index)
        K = continuous_controller(table, loop, index)
        cl = control.ss(P.lft(K, ncon, nmeas))
        norm = hinf_norm(cl)[0]
        gamma = float(np.asarray(table.point_data.get(f"{loop}/gamma", nan))[index])
        gopt = float(np.asarray(table.point_data.get(f"{loop}/gamma_opt", nan))[index])
        out[loop] = GammaRecheck(gamma, gopt, norm, norm / gamma, int(P.nstates))
    return out


# ---------------------------------------------------------------------------
# robustness: uncertainty box and extra delay
# ---------------------------------------------------------------------------


def _robust_eval(
    axis: AxisParameters,
    Cv: control.StateSpace,
    Cp: control.StateSpace,
    Ts: float,
    Fv: control.LTI | None = None,
) -> LoopRobustness:
    """Spectral radius and disk margin of both discrete loops (0 margin when unstable); the
    position loop closed through the velocity prefilter ``Fv``."""
    out: list[float] = []
    for cl in (velocity_loop(axis, Cv, Ts=Ts), position_loop(axis, Cv, Cp, Ts=Ts, velocity_prefilter=Fv)):
        rho = spectral_abscissa(cl.sys)
        out += [rho, _disk_margin(cl.L) if rho < 1.0 else 0.0]
    return LoopRobustness(*out)


def _disk_margin(L: control.StateSpace) -> float:
    """:func:`~lpv_hinf.analysis.metrics.disk_margin`; if SLICOT's AB13DD does not converge
    (it can fail on loops at the edge of stability), ``2 / max |(1 - L) / (1 + L)|`` on a
    dense logarithmic frequency grid up to the Nyquist frequency instead."""
    try:
        return disk_margin(L)
    except (ArithmeticError, np.linalg.LinAlgError, ValueError):
        Ts = float(L.dt)
        w = np.logspace(-4, math.log10(0.9999 * math.pi / Ts), 40000)
        h = freqresp(L, w).reshape(-1)
        return float(2.0 / np.max(np.abs((1.0 - h) / (1.0 + h))))


def _score(ev: LoopRobustness) -> tuple[float, str]:
    """Worst of both loops: the disk margin when stable, ``1 - radius`` (< 0) when not."""
    best = (math.inf, "")
    for loop in _LOOPS:
        rho = ev.radius(loop)
        s = ev.disk_margin(loop) if rho < 1.0 else min(1.0 - rho, -1e-12)
        if s < best[0]:
            best = (s, loop)
    return best


def box_search(
    axis: AxisParameters,
    Cv: control.StateSpace,
    Cp: control.StateSpace,
    Ts: float,
    box: BoxSettings,
    Fv: control.LTI | None = None,
) -> BoxResult:
    """Worst case of stability and disk margin over the uncertainty box of one point.

    The controllers stay fixed; the plant parameters named in ``box.relative``
    vary in ``nominal * (1 +- half-width)``.  Evaluated at every corner and at
    ``box.samples`` uniform random points (seeded), then a bounded Powell search
    (at most ``box.optimizer_evaluations`` evaluations) from the worst of them
    minimizes the score: the smaller disk margin of the two loops while both are
    stable, ``1 - spectral radius`` (negative) once one is unstable.  The search
    stops at the first unstable sample, which already decides the check.

    The search evaluates the plants with
    :class:`~lpv_hinf.analysis.box_figures.BoxLoopFigures` (the same radii and
    disk margins to about 1e-9, with the controller parts computed once); the
    worst plant it finds is then re-measured with the full computation (the loops
    of :mod:`lpv_hinf.analysis.loops`, the checked disk margin), and that is
    what is returned (``screening_score``: the search's own value there).

    Returns
    -------
    BoxResult
        ``worst_score``, ``worst_loop``, ``stable``, ``worst`` (parameter values and
        relative offsets), the two disk margins and radii there (``loops``), ``evaluations``.
    """
    from scipy.optimize import minimize

    from .box_figures import BoxLoopFigures

    names = list(box.relative)
    if not names:
        ev = _robust_eval(axis, Cv, Cp, Ts, Fv)
        s, loop = _score(ev)
        return BoxResult(s, loop, {}, ev, 1)
    nominal = axis.as_dict()
    half = np.array([box.relative[n] for n in names])
    cache: dict[tuple[float, ...], tuple[float, str, dict[str, float]]] = {}
    figures = BoxLoopFigures(Cv, Cp, Ts, Fv)

    def axis_of(x: np.ndarray) -> AxisParameters:
        ch = {n: nominal[n] * (1.0 + h * float(xi)) for n, h, xi in zip(names, half, x)}
        return axis.with_(**ch)

    def evaluate(x: np.ndarray) -> tuple[float, str, dict[str, float]]:
        key = tuple(np.round(np.clip(x, -1, 1), 12))
        if key not in cache:
            ev = figures(axis_of(np.array(key)))
            s, loop = _score(ev)
            cache[key] = (s, loop, ev)
        return cache[key]

    rng = np.random.default_rng(box.seed)
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=len(names))))
    randoms = rng.uniform(-1.0, 1.0, size=(box.samples, len(names)))
    worst_x, worst = None, None
    for x in itertools.chain(corners, randoms):
        r = evaluate(x)
        if worst is None or r[0] < worst[0]:
            worst_x, worst = x, r
        if r[0] < 0:
            break
    optimizer: dict[str, Any] = {"ran": False}
    if worst[0] >= 0 and box.optimizer_evaluations > 0:
        res = minimize(
            lambda x: evaluate(x)[0],
            worst_x,
            method="Powell",
            bounds=[(-1.0, 1.0)] * len(names),
            options={"maxfev": box.optimizer_evaluations, "xtol": 1e-3, "ftol": 1e-4},
        )
        optimizer = {"ran": True, "start_score": worst[0], "message": str(res.message), "nfev": int(res.nfev)}
        for key, r in cache.items():
            if r[0] < worst[0]:
                worst_x, worst = np.array(key), r
        optimizer["end_score"] = worst[0]
    screening = worst[0]
    ax_w = axis_of(worst_x)
    ev = _robust_eval(ax_w, Cv, Cp, Ts, Fv)  # the reported numbers: the full computation
    s, loop = _score(ev)
    worst_plant = {
        n: ParameterOffset(getattr(ax_w, n), float(h * xi)) for n, h, xi in zip(names, half, worst_x)
    }
    return BoxResult(s, loop, worst_plant, ev, len(cache), optimizer, screening)


def delay_check(
    axis: AxisParameters,
    Cv: control.StateSpace,
    Cp: control.StateSpace,
    Ts: float,
    Fv: control.LTI | None = None,
) -> LoopRobustness:
    """Both loops with one extra sample of computational delay (``z^-1`` after the velocity controller).

    The current command computed from the samples at ``k`` is applied at
    ``k + 1``; the position loop sees the delay through its inner loop.
    """
    z1 = control.ss(control.tf([1.0], [1.0, 0.0], Ts))
    Cvd = control.series(Cv, z1)
    return _robust_eval(axis, control.ss(Cvd), Cp, Ts, Fv)


# ---------------------------------------------------------------------------
# moving parameter
# ---------------------------------------------------------------------------


def reference_pattern(t: np.ndarray, period: float, amplitude: float, ramp_time: float) -> np.ndarray:
    """Motor-position reference: in every period a ramp from 0 to ``amplitude`` over
    ``ramp_time``, a hold until half the period, a step back to 0 and a hold."""
    ph = np.mod(t, period)
    return np.where(ph < ramp_time, amplitude * ph / ramp_time, np.where(ph < 0.5 * period, amplitude, 0.0))


def triangle(t: np.ndarray, lo: float, hi: float, rate: float) -> np.ndarray:
    """A triangle wave from ``lo`` up to ``hi`` and back, with slope ``+-rate``."""
    period = 2.0 * (hi - lo) / rate
    ph = np.mod(t, period) / period
    return lo + (hi - lo) * (1.0 - np.abs(1.0 - 2.0 * ph))


def _plant_matrices(axis: AxisParameters, inertia_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous model with the motor position as a fourth state, for a moving ``Jl``.

    States ``[omega_m, omega_l, delta, theta_m]``.  The link equation is the one of
    the scheduled joint's Lagrangian, ``d(Jl omega_l)/dt = tau_spring - Bl omega_l``,
    i.e. ``Jl omega_l' = ... - Jl' omega_l``: the inertia rate enters as an extra
    (possibly negative) link friction.
    """
    G = axis_ss(axis)
    A3 = np.asarray(G.A, float)
    A = np.zeros((4, 4))
    A[:3, :3] = A3
    A[1, 1] -= inertia_rate / axis.link_inertia
    A[3, 0] = 1.0
    B = np.zeros((4, 1))
    B[:3] = np.asarray(G.B, float)
    return A, B


class _MovingPlant:
    """:func:`_plant_matrices` along a simulation, fast when only the link inertia moves.

    The link inertia enters the two-mass model only through the link equation (row
    1 of :func:`~lpv_hinf.model.axis.axis_ss`, which is divided by ``Jl``), so for a
    new ``Jl`` that row is rescaled by ``Jl_ref / Jl`` instead of rebuilding the model;
    the model is rebuilt whenever any other plant parameter changes.
    """

    def __init__(self, plant: PlantModel) -> None:
        self.plant = plant
        self._fast = not plant._gridded
        self._key: tuple[float, ...] | None = None
        self._ref: tuple[np.ndarray, np.ndarray, float] | None = None

    def matrices(self, params: Mapping[str, float], rate: float) -> tuple[np.ndarray, np.ndarray]:
        if not self._fast or "link_inertia" not in params:
            return _plant_matrices(self.plant.at(params), rate)
        key = tuple(v for k, v in params.items() if k != "link_inertia")
        jl = float(params["link_inertia"])
        if key != self._key:
            A, B = _plant_matrices(self.plant.at(params), 0.0)
            self._key, self._ref = key, (A, B, jl)
        A0, B0, jl0 = self._ref
        A = A0.copy()
        A[1, :3] *= jl0 / jl
        A[1, 1] -= rate / jl
        return A, B0


def simulate_cascade(
    schedule: Schedule,
    plant: PlantModel,
    t: np.ndarray,
    params: Mapping[str, np.ndarray],
    reference: np.ndarray,
) -> CascadeSimulation:
    """Run the discrete cascade (:class:`CascadeRunner`) against a time-varying two-mass plant.

    The runner is called once per sample ``t[k]`` (spacing = the table's sample
    time) with the measured motor position and velocity and the scheduling
    parameters at ``t[k]``; its current command is held over the sample (ZOH).  The
    plant is advanced by the exact ZOH step of the model frozen at the midpoint of
    the sample (``Jl = (Jl[k] + Jl[k+1]) / 2``, ``Jl' = (Jl[k+1] - Jl[k]) / Ts``),
    which is second-order accurate in the inertia's variation over one sample
    (at the arm's rate bound ``Jl`` changes by about 0.2 % per sample).

    Returns
    -------
    CascadeSimulation
        ``t``, ``reference``, ``motor_position``, ``link_position`` (``Kr theta_l``),
        ``motor_velocity``, ``link_velocity`` (``Kr omega_l``), ``twist`` (``Kr delta``),
        ``twist_velocity`` (``omega_m - Kr omega_l``), ``current``, ``saturated``, and the
        scheduling parameters by name (``parameters``).
    """
    Ts = schedule.sample_time
    n = t.size
    names = schedule.parameter_names
    runner = CascadeRunner(schedule)
    runner.reset(position_reference=0.0, velocity_reference=0.0)  # the plant starts at rest
    x = np.zeros(4)
    rec = np.zeros((n, 4))
    cur = np.zeros(n)
    sat = np.zeros(n, bool)
    pvals = {k: np.asarray(params[k], float) for k in names}
    jl = pvals.get("link_inertia")
    moving = _MovingPlant(plant)
    last_key = None
    Ad = Bd = None
    M = np.zeros((5, 5))
    for k in range(n):
        rec[k] = x
        if not np.abs(x).max() < 1e12:  # diverged (or NaN)
            rec[k:] = np.nan
            cur[k:] = np.nan
            break
        p = {name: float(pvals[name][k]) for name in names}
        u = runner.step(float(reference[k]), float(x[3]), float(x[0]), **p)
        cur[k] = u
        sat[k] = runner.saturated
        k1 = min(k + 1, n - 1)
        mid = {name: 0.5 * (pvals[name][k] + pvals[name][k1]) for name in names}
        rate = (jl[k1] - jl[k]) / Ts if jl is not None and k1 > k else 0.0
        key = (tuple(mid.values()), rate)
        if key != last_key:
            A, B = moving.matrices(mid, rate)
            M[:4, :4] = A * Ts
            M[:4, 4:] = B * Ts
            E = sla.expm(M)
            Ad, Bd = E[:4, :4], E[:4, 4]
            last_key = key
        x = Ad @ x + Bd * u
    axis0 = plant.at({name: float(pvals[name][0]) for name in names})
    Kr = axis0.gear_ratio
    return CascadeSimulation(
        t=t,
        reference=np.asarray(reference, float),
        motor_position=rec[:, 3],
        link_position=rec[:, 3] - Kr * rec[:, 2],
        motor_velocity=rec[:, 0],
        link_velocity=Kr * rec[:, 1],
        twist=Kr * rec[:, 2],
        twist_velocity=rec[:, 0] - Kr * rec[:, 1],
        current=cur,
        saturated=sat,
        parameters={name: pvals[name] for name in names},
    )


def moving_metrics(sim: CascadeSimulation, period: float) -> MovingMetrics:
    """Link tracking error, peak twist, and growth of the twist-velocity envelope.

    ``link_error_max`` includes the reference steps themselves;
    ``link_error_settled`` is the largest error in the last 10 % of every half
    period, just before the reference moves again (how well the link settled).

    ``growth`` compares the peak ``|omega_m - Kr omega_l|`` of the last quarter of
    the reference periods (at least one) with that of the first quarter; a loop
    that loses stability while the parameter moves makes it grow without bound.
    """
    t = sim.t
    finite = bool(np.all(np.isfinite(sim.motor_position)))
    err = sim.link_position - sim.reference
    tv = np.abs(sim.twist_velocity)
    n_per = max(1, int(math.floor(t[-1] / period + 1e-9)))
    peaks = []
    for i in range(n_per):
        m = (t >= i * period) & (t < (i + 1) * period)
        peaks.append(float(np.nanmax(tv[m])) if np.any(m) else math.nan)
    q = max(1, n_per // 4)
    first = max(peaks[:q]) if peaks else math.nan
    last = max(peaks[-q:]) if peaks else math.nan
    if not finite:
        growth = math.inf
    elif first > 0:
        growth = last / first
    else:
        growth = 1.0 if last == 0 else math.inf
    # settled error: the last 10 % of every half period (just before the reference changes again)
    half = 0.5 * period
    settled = np.mod(t, half) >= 0.9 * half
    return MovingMetrics(
        finite=finite,
        duration_s=float(t[-1]),
        periods=n_per,
        link_error_max=float(np.nanmax(np.abs(err))) if finite else math.inf,
        link_error_settled=float(np.nanmax(np.abs(err[settled]))) if finite and np.any(settled) else math.inf,
        link_error_rms=float(np.sqrt(np.nanmean(err**2))) if finite else math.inf,
        twist_peak=float(np.nanmax(np.abs(sim.twist))) if finite else math.inf,
        twist_velocity_peak=float(np.nanmax(tv)) if finite else math.inf,
        period_twist_velocity_peaks=peaks,
        growth=growth,
        current_peak=float(np.nanmax(np.abs(sim.current))) if finite else math.inf,
        saturated_fraction=float(np.mean(sim.saturated)),
    )


_ARM_CACHE: dict[str, Any] = {}


def _arm_data(path: str, duration: float, dt: float) -> dict[str, Any]:
    """Arm, inertia range, rate bound and example trajectory (cached per run settings)."""
    from ..model.workspace import (
        ARM6_PATH,
        example_trajectory,
        inertia_range,
        inertia_rate_bound,
        inertia_trajectory,
        load_arm,
    )

    key = json.dumps([path, duration, dt])
    if key not in _ARM_CACHE:
        arm = load_arm(path or ARM6_PATH)
        r = inertia_range(arm)
        rate = inertia_rate_bound(arm)
        traj = example_trajectory(arm, duration=duration, dt=dt)
        J = inertia_trajectory(arm, traj.t, traj.q)
        _ARM_CACHE[key] = {
            "arm": arm.name,
            "arm_path": str(path or ARM6_PATH),
            "min": float(r.min),
            "max": float(r.max),
            "rate": float(rate),
            "t": traj.t,
            "J": J,
        }
    return _ARM_CACHE[key]


def trajectory_data(path: str, duration: float, Ts: float) -> dict[str, Any]:
    """A robot's inertia trajectory (``lpv-hinf workspace``'s ``<joint>_trajectory.npz``) at ``Ts``.

    The samples are resampled linearly onto ``Ts`` steps up to ``duration`` (or
    the file's length, whichever is shorter); the joint's workspace range and
    rate bound come from the file.

    Raises
    ------
    VerifyConfigError
        When the file is missing or lacks ``t``, ``link_inertia``, ``min``, ``max``, ``rate_bound``.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            t, J = np.asarray(z["t"], float), np.asarray(z["link_inertia"], float)
            lo, hi, rate = float(z["min"]), float(z["max"]), float(z["rate_bound"])
            joint = str(z["joint"]) if "joint" in z.files else p.stem
    except (OSError, KeyError, ValueError) as exc:
        raise VerifyConfigError(
            f"moving.trajectory {p}: cannot be read as an inertia trajectory ({exc})"
        ) from None
    if t.ndim != 1 or t.size < 2 or J.shape != t.shape or not (np.all(np.isfinite(J)) and hi > lo):
        raise VerifyConfigError(
            f"moving.trajectory {p}: needs increasing t, finite link_inertia and max > min"
        )
    tt = Ts * np.arange(int(round(min(duration, float(t[-1])) / Ts)) + 1)
    return {
        "arm": f"{joint} ({p.name})",
        "arm_path": str(p),
        "min": lo,
        "max": hi,
        "rate": rate,
        "t": tt,
        "J": np.interp(tt, t, J),
    }


def moving_parameter(
    schedule: Schedule,
    plant: PlantModel,
    settings: MovingSettings,
    *,
    progress: bool = True,
) -> MovingResult:
    """The moving-parameter simulations of check 4.

    Needs ``link_inertia`` among the scheduling parameters.  The arm's inertia
    ``J(t)`` along :func:`~lpv_hinf.model.workspace.example_trajectory` (or the
    robot trajectory file of ``settings.trajectory``, :func:`trajectory_data`) is mapped
    affinely from the arm's range ``[J_min, J_max]`` onto the table's link-inertia
    axis ``[lo, hi]``; the arm's rate bound is scaled by the same factor.  Three
    cases: ``example`` (the mapped trajectory), ``sweep`` (a triangle between ``lo``
    and ``hi`` at the mapped rate bound) and ``fast`` (the same at
    ``fast_factor`` times that rate).  The other scheduling parameters stay at the
    middle of their axes.  The reference is :func:`reference_pattern`.

    Returns
    -------
    MovingResult
        ``skipped`` (why not), or the ``mapping`` and the ``cases`` by name.
    """
    plan = moving_plan(schedule, settings)
    if plan.skipped:
        return MovingResult(skipped=plan.skipped)
    cases = {
        case[0]: moving_case(schedule, plant, settings, case)
        for case in _progress(plan.cases, "moving parameter", progress)
    }
    return MovingResult(plan.mapping, cases)


def moving_plan(schedule: Schedule, settings: MovingSettings) -> MovingPlan:
    """The cases of :func:`moving_parameter` without running them.

    Returns
    -------
    MovingPlan
        ``skipped`` (why not), or the ``mapping`` and the ``cases`` ``[(name, t, params), ...]``
        with the time grid and the scheduling parameters along it per case.
    """
    names = schedule.parameter_names
    if "link_inertia" not in names:
        return MovingPlan(skipped="link_inertia is not a scheduling parameter of this table")
    Ts = schedule.sample_time
    lo, hi = float(schedule.axes["link_inertia"][0]), float(schedule.axes["link_inertia"][-1])
    if not hi > lo:
        return MovingPlan(skipped="the link-inertia axis has a single value")
    if settings.trajectory:
        arm = trajectory_data(settings.trajectory, settings.trajectory_duration, Ts)
    else:
        arm = _arm_data(settings.arm, settings.trajectory_duration, Ts)
    scale = (hi - lo) / (arm["max"] - arm["min"])
    rate = arm["rate"] * scale
    mids = {n: 0.5 * (float(schedule.axes[n][0]) + float(schedule.axes[n][-1])) for n in names}
    cases: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    t = arm["t"]
    cases["example"] = (t, lo + (arm["J"] - arm["min"]) * scale)
    ts = Ts * np.arange(int(round(settings.sweep_duration / Ts)) + 1)
    cases["sweep"] = (ts, triangle(ts, lo, hi, rate))
    cases["fast"] = (ts, triangle(ts, lo, hi, rate * settings.fast_factor))
    mapping = MovingMapping(
        arm=arm["arm"],
        arm_path=arm["arm_path"],
        arm_inertia_range=(arm["min"], arm["max"]),
        arm_rate_bound=arm["rate"],
        table_inertia_range=(lo, hi),
        scale=scale,
        rate_bound=rate,
        fast_rate=rate * settings.fast_factor,
        other_parameters={n: v for n, v in mids.items() if n != "link_inertia"},
    )
    plan = []
    for name, (tt, jl) in cases.items():
        params = {n: (jl if n == "link_inertia" else np.full(tt.size, mids[n])) for n in names}
        plan.append((name, tt, params))
    return MovingPlan(mapping, plan)


def moving_case(
    schedule: Schedule,
    plant: PlantModel,
    settings: MovingSettings,
    case: tuple[str, np.ndarray, Mapping[str, np.ndarray]],
) -> MovingCase:
    """One case ``(name, t, params)`` of :func:`moving_plan`: its metrics and series (only
    ``error`` and ``finite = False`` when the path needs a failed grid point)."""
    _, tt, params = case
    ref = reference_pattern(tt, settings.period, settings.amplitude, settings.ramp_time)
    try:
        sim = simulate_cascade(schedule, plant, tt, params, ref)
    except LpvHinfError as exc:  # e.g. the path needs a failed grid point
        return MovingCase(MovingMetrics(finite=False, growth=math.inf), error=str(exc))
    return MovingCase(moving_metrics(sim, settings.period), sim)


def moving_checks(moving: MovingResult, th: Thresholds, settings: MovingSettings) -> list[Check]:
    """Checks of the moving-parameter simulations.

    Per case: ``growth`` (the twist-velocity envelope of the last quarter of the
    reference periods over the first, infinite when the simulation diverged)
    ``<= th.moving_growth``, and ``settled_error`` (the largest link tracking
    error just before each reference change, as a fraction of the reference
    amplitude) ``<= th.moving_settled_error``.  The ``fast`` case (beyond the
    arm's rate bound) is informational.
    """
    out: list[Check] = []
    for name, case in moving.cases.items():
        mm = case.metrics
        info = name == "fast"
        note = case.error or (
            f"settled link error {_fmt(mm.link_error_settled)} rad, twist peak {_fmt(mm.twist_peak)} rad"
        )
        if info:
            note += f" (fast sweep at {settings.fast_factor:g} x the rate bound: informational)"
        # a simulation that diverged has unbounded growth and error: they fail by the verdict rule
        g = float(mm.growth) if mm.finite else math.inf
        e = float(mm.link_error_settled) / settings.amplitude if mm.finite else math.inf
        out.append(
            Check(
                stage="moving",
                case=name,
                metric="growth",
                value=g,
                limit=th.moving_growth,
                relation="<=",
                informational=info,
                note=note,
            )
        )
        out.append(
            Check(
                stage="moving",
                case=name,
                metric="settled_error",
                value=e,
                limit=th.moving_settled_error,
                relation="<=",
                informational=info,
                note="largest link error before a reference change / amplitude",
            )
        )
    return out


# ---------------------------------------------------------------------------
# PI baseline
# ---------------------------------------------------------------------------

_BASELINE_MEMO: dict[str, tuple[float, float, float]] = {}


def _baseline_key(axis: AxisParameters, specs: Any) -> str:
    doc = json.dumps({"axis": axis.as_dict(), "specs": specs.as_dict()}, sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()[:24]


def baseline_at(
    axis: AxisParameters, Ts: float, specs: Any = None, *, cache: dict[str, Any] | None = None
) -> tuple[dict[str, float], control.StateSpace, control.StateSpace]:
    """The PI baseline at one point: tuned gains and its discrete controllers.

    ``tune_pi`` with the point's specs (``specs_from_axis`` unless the table fixed
    them) and ``tune_position_p`` with the position specs; then the same
    discretization as the design's baseline (Tustin, prewarped at crossover).  The
    tuned gains are memoized by point (and stored in ``cache`` when given).
    """
    from ..synthesis.simplify import crossover_frequency
    from ..synthesis.specs import position_specs, specs_from_axis
    from .baseline import pi_controller, tune_pi, tune_position_p

    specs = specs or specs_from_axis(axis)
    key = _baseline_key(axis, specs)
    gains = None
    if cache is not None and key in cache:
        gains = tuple(json_number(v) for v in cache[key])
    elif key in _BASELINE_MEMO:
        gains = _BASELINE_MEMO[key]
    if gains is None:
        kp, ki, _ = tune_pi(axis, specs)
        kpp, _ = tune_position_p(axis, pi_controller(kp, ki), position_specs(specs))
        gains = (kp, ki, kpp)
    _BASELINE_MEMO[key] = gains
    if cache is not None:
        cache[key] = list(gains)
    kp, ki, kpp = gains
    Cv = pi_controller(kp, ki)
    wc = crossover_frequency(control.series(control.ss(Cv), axis_ss(axis)[0, 0]))
    Cvd = sos_ss(discretize(Cv, Ts, prewarp=min(wc, 0.9 * math.pi / Ts)), Ts)
    Cpd = sos_ss(discretize(control.tf([kpp], [1.0]), Ts), Ts)
    return {"kp": kp, "ki": ki, "kp_position": kpp}, Cvd, Cpd


def robust_baseline_at(
    axis: AxisParameters,
    Ts: float,
    hinf_velocity: LoopMetrics,
    *,
    cache: dict[str, Any] | None = None,
) -> tuple[dict[str, float], control.StateSpace]:
    """The robust-PI yardstick at one point and its discrete controller.

    The PI with the lowest load IAE whose ``zeta_min``, disk margin and noise
    gain are no worse than those of the schedule's continuous velocity loop at
    this point (``hinf_velocity``: its metrics, or anything with those three
    attributes), tuned by :func:`lpv_hinf.analysis.baseline.tune_robust_pi`;
    memoized in ``cache``.

    Raises
    ------
    LpvHinfError
        When one of the three bounds is not defined (NaN).
    """
    from ..synthesis.simplify import crossover_frequency
    from .baseline import pi_controller, tune_robust_pi

    raw = {k: float(getattr(hinf_velocity, k)) for k in ("zeta_min", "disk_margin", "noise_gain")}
    undefined = [k for k, v in raw.items() if math.isnan(v)]
    if undefined:
        raise LpvHinfError(f"robust PI: the H-infinity loop's {undefined[0]} is not defined")
    bounds = (max(0.0, raw["zeta_min"]), raw["disk_margin"], raw["noise_gain"])
    doc = json.dumps({"axis": axis.as_dict(), "bounds": bounds, "Ts": Ts}, sort_keys=True)
    key = "robust:" + hashlib.sha256(doc.encode()).hexdigest()[:24]
    if cache is not None and key in cache:
        gains = {k: json_number(v) for k, v in cache[key].items()}
    else:
        r = tune_robust_pi(
            axis,
            zeta_floor=bounds[0],
            disk_margin_floor=bounds[1],
            noise_gain_ceiling=bounds[2],
            nyquist=math.pi / Ts,
        )
        gains = {"kp": r.kp, "ki": r.ki, "feasible": float(r.feasible), "violation": r.violation}
        if cache is not None:
            cache[key] = gains
    Cv = pi_controller(gains["kp"], gains["ki"])
    wc = crossover_frequency(control.series(control.ss(Cv), axis_ss(axis)[0, 0]))
    return gains, sos_ss(discretize(Cv, Ts, prewarp=min(wc, 0.9 * math.pi / Ts)), Ts)


#: Metrics compared between the schedule and the PI baseline: (label, loop, field, better).
COMPARED = (
    ("link settling [1/f_ar]", "velocity", "link_settling_far", "lower"),
    ("zeta_min", "velocity", "zeta_min", "higher"),
    ("load IAE [rad]", "velocity", "load_iae", "lower"),
    ("disk margin (velocity)", "velocity", "disk_margin", "higher"),
    ("disk margin (position)", "position", "disk_margin", "higher"),
    ("load IAE position [rad s]", "position", "load_iae", "lower"),
)


#: Compared with the robust PI: what it was tuned for (load rejection) at equal robustness.
COMPARED_ROBUST = (
    ("load IAE [rad]", "velocity", "load_iae", "lower"),
    ("load recovery time [s]", "velocity", "load_recovery_time", "lower"),
    ("zeta_min", "velocity", "zeta_min", "higher"),
    ("disk margin (velocity)", "velocity", "disk_margin", "higher"),
)


#: Metrics for which "not defined" (a link that has not settled, a load response that did
#: not recover) means unbounded in the comparison.
_UNBOUNDED_WHEN_UNDEFINED = ("link_settling_far", "load_iae", "load_recovery_time")


def _metric(m: PointMetrics, loop: str, name: str) -> float:
    v = m.value(loop, name)
    return math.inf if math.isnan(v) and name in _UNBOUNDED_WHEN_UNDEFINED else v


def _reference_pi(rec: GridRecord) -> BaselineRecord | None:
    """The reference-tuned PI yardstick of a grid record (the default of :func:`compare_baseline`)."""
    return rec.baseline


def _robust_pi(rec: GridRecord) -> BaselineRecord | None:
    """The robust-PI yardstick of a grid record."""
    return rec.robust_baseline


def compare_baseline(
    grid: list[GridRecord],
    *,
    yardstick: Callable[[GridRecord], BaselineRecord | None] = _reference_pi,
    compared: tuple = COMPARED,
) -> dict[str, Comparison]:
    """Point by point: where the H-infinity schedule beats a PI yardstick (``yardstick(record)``) and
    where not; by metric label."""
    out: dict[str, Comparison] = {}
    for label, loop, name, better in compared:
        wins, losses = [], []
        for rec in grid:
            pi = yardstick(rec)
            if rec.metrics is None or pi is None or pi.metrics is None:
                continue
            h = _metric(rec.metrics, loop, name)
            b = _metric(pi.metrics, loop, name)
            if not (math.isfinite(h) or math.isfinite(b)):
                continue
            hw = h < b if better == "lower" else h > b
            (wins if hw else losses).append(ComparedPoint(rec.point.index, dict(rec.point.params), h, b))
        out[label] = Comparison(loop, name, better, wins, losses)
    return out


# ---------------------------------------------------------------------------
# the whole run
# ---------------------------------------------------------------------------


@dataclass
class VerifyResult:
    """Everything a verification run measured.

    Attributes
    ----------
    table_path : str
    table : ScheduleTable
        The table as read from disk.
    config : VerifyConfig
    refine : int
    quick : bool
    grid : list of GridRecord
        One record per grid point: ``point``, ``status``, ``metrics`` (both loops),
        ``gamma``, ``box``, ``delay``, ``baseline``, ``robust_baseline``.
    mesh : list of MeshRecord
        One record per mesh point: ``point``, ``metrics`` or ``error``.
    moving : MovingResult or None
        Check 4 (see :func:`moving_parameter`); ``skipped`` says why when not run.
    comparison, comparison_robust : dict of str to Comparison
        :func:`compare_baseline` with the reference-tuned and the robust PI, by metric label.
    checks : list of Check
        Every evaluated check (H-infinity and, informational, PI baseline).
    notes : list of str
        Checks that could not be run and why.
    worst : Check or None
        The loop check with the smallest relative slack (its point is the worst point).
    elapsed : dict of str to float
        Seconds per stage.

    :meth:`to_json` is the verify.json document (docs/verification.md).
    """

    table_path: str
    table: ScheduleTable
    config: VerifyConfig
    refine: int
    quick: bool
    grid: list[GridRecord] = field(default_factory=list)
    mesh: list[MeshRecord] = field(default_factory=list)
    moving: MovingResult | None = None
    comparison: dict[str, Comparison] = field(default_factory=dict)
    comparison_robust: dict[str, Comparison] = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    worst: Check | None = None
    elapsed: dict[str, float] = field(default_factory=dict)

    @property
    def failed(self) -> list[Check]:
        """The failed checks that count (not the informational ones)."""
        return [c for c in self.checks if not c.passed and not c.informational]

    @property
    def passed(self) -> bool:
        return not self.failed

    @property
    def moving_cases(self) -> dict[str, MovingCase]:
        """The moving-parameter simulations that ran, by case name (empty when skipped)."""
        return {} if self.moving is None else self.moving.cases

    def check_summary(self) -> list[CheckSummary]:
        """Per check name: how many points, how many failed, the worst value and where."""
        groups: dict[str, list[Check]] = {}
        for c in self.checks:
            groups.setdefault(c.name, []).append(c)
        out = []
        for name, cs in groups.items():
            w = min(cs, key=lambda c: (c.slack, -c.value if c.relation == "stable" else 0.0))
            failed = sum(not c.passed for c in cs)
            out.append(
                CheckSummary(name, len(cs), failed, cs[0].informational, cs[0].relation, cs[0].limit, w)
            )
        return out

    def to_json(self) -> dict[str, Any]:
        """Every number, JSON-ready (time series are left out; see the report's ``moving.npz``)."""
        t = self.table
        return json_value(
            {
                "table": self.table_path,
                "passed": self.passed,
                "settings": {"refine": self.refine, "quick": self.quick, "config": self.config.as_dict()},
                "table_info": {
                    "method": t.method,
                    "sample_time": t.sample_time,
                    "parameter_names": list(t.parameter_names),
                    "axes": {n: np.asarray(t.axes[n]).tolist() for n in t.parameter_names},
                    "created_by": t.provenance.get("created_by", ""),
                },
                "checks": [s.as_dict() for s in self.check_summary()],
                "failed": [c.as_dict() for c in self.failed],
                "baseline_failed": [c.as_dict() for c in self.checks if c.informational and not c.passed],
                "notes": self.notes,
                "worst": worst_record(self.worst),
                "grid": [r.as_dict() for r in self.grid],
                "mesh": [r.as_dict() for r in self.mesh],
                "moving": {} if self.moving is None else self.moving.as_dict(),
                "comparison": {k: c.as_dict() for k, c in self.comparison.items()},
                "comparison_robust_pi": {k: c.as_dict() for k, c in self.comparison_robust.items()},
                "elapsed_s": self.elapsed,
            }
        )


def _progress(items: list[Any], desc: str, enabled: bool) -> Iterator[Any]:
    if not enabled:
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(items, desc=desc, unit="case" if desc == "moving parameter" else "pt", file=sys.stderr)


def _worst_point(checks: Iterable[Check]) -> Check | None:
    """The loop check (grid or mesh point, one loop, not the gamma re-check) with the least slack."""
    loop_checks_ = [
        c
        for c in checks
        if c.point is not None
        and c.point.kind in ("grid", "mesh")
        and c.stage in ("grid", "mesh")
        and c.case is None
        and c.loop in _LOOPS
        and c.metric != "gamma_ratio"
    ]
    if not loop_checks_:
        return None
    return min(loop_checks_, key=lambda c: c.slack)


# ---------------------------------------------------------------------------
# work units: one grid point, one mesh point, one box, one PI baseline, one moving case
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """What a worker process needs to rebuild a run's context: the table file and the config.

    ``stamp`` (modification time and size of the file) makes a worker read a
    rewritten table again instead of using the one it has.
    """

    table_path: str
    stamp: tuple[int, int]
    config: VerifyConfig

    @property
    def key(self) -> tuple[str, tuple[int, int], str]:
        return (self.table_path, self.stamp, json.dumps(self.config.as_dict(), sort_keys=True))


class _Context:
    """The table read back once per process, with what every work unit needs from it."""

    def __init__(self, table: ScheduleTable, cfg: VerifyConfig) -> None:
        self.table = table
        self.cfg = cfg
        self.th = cfg.thresholds
        self.schedule = Schedule.from_table(table, validate=False)
        self.plant = PlantModel(table)
        self.Ts = table.sample_time
        self.status = np.asarray(table.status)
        self.why_not = gamma_availability(table)
        self.gamma_loops = tuple(lp for lp in _LOOPS if not self.why_not[lp])
        self.continuous = all(has_continuous(table, lp) for lp in _LOOPS)
        self.specs: Any = None
        self.specs_error = ""
        if cfg.baseline:
            try:
                self.specs = table_specs(table)
            except LpvHinfError as exc:
                self.specs_error = str(exc)


_CONTEXTS: dict[tuple[str, tuple[int, int], str], _Context] = {}


def _file_stamp(path: str | os.PathLike[str]) -> tuple[int, int]:
    try:
        st = os.stat(path)
    except OSError:
        return (0, 0)
    return (int(st.st_mtime_ns), int(st.st_size))


def _context(job: _Job) -> _Context:
    """The context of ``job`` in this process (read from the file at the first use)."""
    ctx = _CONTEXTS.get(job.key)
    if ctx is None:
        _CONTEXTS.clear()  # one run at a time per process: keep only the newest table
        ctx = _CONTEXTS[job.key] = _Context(read_table(job.table_path), job.config)
    return ctx


def _run_chunk(fn: Any, job: _Job, items: list[Any]) -> list[Any]:
    """Run the work unit ``fn(context, item)`` on every item of a chunk (in a worker or in-process)."""
    ctx = _context(job)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return [fn(ctx, item) for item in items]


def _units(
    fn: Any,
    job: _Job,
    items: list[Any],
    desc: str,
    progress: bool,
    executor: Any = None,
    *,
    unit: str = "pt",
) -> list[Any]:
    """``[fn(context, item) for item in items]``, on ``executor`` when given, in the items' order."""
    from .parallel import map_in_order

    run = functools.partial(_run_chunk, fn, job)
    return map_in_order(run, items, executor=executor, desc=desc, progress=progress, unit=unit)


def _grid_unit(ctx: _Context, pt: Point) -> tuple[GridRecord, list[Check]]:
    """Every check at one grid point: discrete and continuous loops, gamma, delay."""
    table, th, Ts = ctx.table, ctx.th, ctx.Ts
    idx = pt.index
    axis = ctx.plant.at_index(idx)
    far = f_ar_hz(axis)
    checks: list[Check] = []
    rec = GridRecord(pt, far, int(ctx.status[idx]))
    if not rec.designed:
        reason = str(table.status_reason[idx])
        rec.status_reason = reason
        # value 1 (failed) against limit 0: a point the schedule job could not design fails
        checks.append(
            Check(
                stage="grid",
                metric="status",
                point=pt,
                value=1.0,
                limit=0.0,
                relation="<=",
                note=f"design failed: {reason}",
            )
        )
        return rec, checks
    Cv, Cp = _controllers(ctx.schedule, pt.params)
    Fv, Fp = _prefilters(ctx.schedule, pt.params)
    rec.metrics, cs = _evaluate_point(
        "grid", pt, axis, Cv, Cp, Ts, far, th, th.link_settling_grid, prefilters=(Fv, Fp)
    )
    checks += cs
    if ctx.continuous:
        try:
            Kv, Kp = (continuous_controller(table, lp, idx) for lp in _LOOPS)
            Fcv, Fcp = (continuous_prefilter(table, lp, idx) for lp in _LOOPS)
        except LpvHinfError as exc:
            checks.append(
                Check(
                    stage="continuous",
                    metric="controller",
                    point=pt,
                    value=math.nan,
                    limit=math.nan,
                    relation="<=",
                    note=str(exc),
                )
            )
        else:
            rec.continuous_checked = True
            rec.continuous_metrics, cs = _evaluate_point(
                "continuous",
                pt,
                axis,
                Kv,
                Kp,
                None,
                far,
                th,
                th.link_settling_grid,
                nyquist=math.pi / Ts,
                prefilters=(Fcv, Fcp),
            )
            checks += cs
    if ctx.gamma_loops:
        try:
            g = gamma_recheck(table, idx, ctx.gamma_loops)
        except (LpvHinfError, ArithmeticError, np.linalg.LinAlgError) as exc:
            checks.append(
                Check(
                    stage="grid",
                    metric="gamma",
                    point=pt,
                    value=math.nan,
                    limit=1 + th.gamma_rtol,
                    relation="<=",
                    note=str(exc),
                )
            )
        else:
            checked = dict(g)
            for lp in _LOOPS:  # a loop without the data: NaN numbers and the reason
                if lp not in g:
                    g[lp] = GammaRecheck.missing(ctx.why_not[lp])
            rec.gamma = g
            for lp, gl in checked.items():
                r = gl.ratio
                note = f"||T_wz|| = {_fmt(gl.norm)}, gamma = {_fmt(gl.gamma)}"
                if not math.isfinite(gl.norm):
                    note += " (closed loop of the stored plant and controller unstable)"
                checks.append(
                    Check(
                        stage="grid",
                        loop=lp,
                        metric="gamma_ratio",
                        point=pt,
                        value=r,
                        limit=1 + th.gamma_rtol,
                        relation="<=",
                        note=note,
                    )
                )
    d = delay_check(axis, Cv, Cp, Ts, Fv)
    rec.delay = d
    for lp in _LOOPS:
        rho = d.radius(lp)
        stable = Check(
            stage="delay", loop=lp, metric="stable", point=pt, value=rho, limit=1.0, relation="stable"
        )
        checks.append(stable)
        if stable.passed:
            dm = d.disk_margin(lp)
            checks.append(
                Check(
                    stage="delay",
                    loop=lp,
                    metric="disk_margin",
                    point=pt,
                    value=dm,
                    limit=th.delay_disk_margin,
                    relation=">=",
                )
            )
    return rec, checks


def _mesh_unit(ctx: _Context, pt: Point) -> tuple[MeshRecord, list[Check]]:
    """The loop checks at one mesh point (interpolated controllers, the plant at the point)."""
    axis = ctx.plant.at(pt.params)
    far = f_ar_hz(axis)
    try:
        Cv, Cp = _controllers(ctx.schedule, pt.params)
        pf = _prefilters(ctx.schedule, pt.params)
    except LpvHinfError as exc:  # the cell needs a failed grid point
        return MeshRecord(pt, far, error=str(exc)), []
    th = ctx.th
    metrics, checks = _evaluate_point(
        "mesh", pt, axis, Cv, Cp, ctx.Ts, far, th, th.link_settling_mesh, prefilters=pf
    )
    return MeshRecord(pt, far, metrics), checks


def _box_unit(ctx: _Context, pt: Point) -> tuple[BoxResult, list[Check]]:
    """The uncertainty-box search around one grid point and its checks."""
    Cv, Cp = _controllers(ctx.schedule, pt.params)
    Fv = _prefilters(ctx.schedule, pt.params)[0]
    b = box_search(ctx.plant.at_index(pt.index), Cv, Cp, ctx.Ts, ctx.cfg.box, Fv)
    rho = b.radius
    note = _box_note(b)
    checks = [
        Check(stage="box", metric="stable", point=pt, value=rho, limit=1.0, relation="stable", note=note)
    ]
    if checks[0].passed:
        checks.append(
            Check(
                stage="box",
                metric="disk_margin",
                point=pt,
                value=b.worst_score,
                limit=ctx.th.box_disk_margin,
                relation=">=",
                note=note,
            )
        )
    return b, checks


def _moving_unit(ctx: _Context, case: tuple[str, np.ndarray, Mapping[str, np.ndarray]]) -> MovingCase:
    return moving_case(ctx.schedule, ctx.plant, ctx.cfg.moving, case)


def _baseline_unit(
    ctx: _Context, item: tuple[Point, float, PointMetrics | None, dict[str, Any]]
) -> tuple[BaselineRecord, BaselineRecord | None, list[Check], dict[str, Any]]:
    """Both PI yardsticks at one grid point: ``(baseline, robust_baseline, checks, cache entries)``.

    ``item``: the point, its anti-resonance [Hz], the metrics of the schedule's
    continuous loops there (None when the table has none) and the cached gains
    (read; the tuned ones are returned as new cache entries).
    """
    pt, far, cont, cache_in = item
    cache = dict(cache_in)
    th, Ts = ctx.th, ctx.Ts
    axis = ctx.plant.at_index(pt.index)
    try:
        gains, Cv, Cp = baseline_at(axis, Ts, ctx.specs, cache=cache)
    except LpvHinfError as exc:
        return BaselineRecord(error=str(exc)), None, [], _new_entries(cache, cache_in)
    mrec, checks = _evaluate_point(
        "baseline", pt, axis, Cv, Cp, Ts, far, th, th.link_settling_grid, informational=True
    )
    base = BaselineRecord(gains, mrec)
    # the robust PI at the schedule's own damping, disk margin and noise gain (of the
    # continuous loop, the domain the PI search works in)
    if not cont:
        robust = BaselineRecord(error="needs the continuous controllers in the table")
        return base, robust, checks, _new_entries(cache, cache_in)
    try:
        rgains, Crv = robust_baseline_at(axis, Ts, cont.velocity, cache=cache)
        rrec, _ = _evaluate_point(
            "robust_pi", pt, axis, Crv, Cp, Ts, far, th, th.link_settling_grid, informational=True
        )
        robust = BaselineRecord(rgains, rrec)
    except (LpvHinfError, KeyError, TypeError, ArithmeticError) as exc:
        robust = BaselineRecord(error=str(exc))
    return base, robust, checks, _new_entries(cache, cache_in)


def _new_entries(cache: Mapping[str, Any], before: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cache.items() if k not in before or before[k] != v}


def verify_table(
    table_path: str | os.PathLike[str],
    *,
    refine: int = 4,
    config: VerifyConfig | None = None,
    quick: bool = False,
    baseline_cache: dict[str, Any] | None = None,
    progress: bool = True,
    executor: Any = None,
) -> VerifyResult:
    """Run every check on the table at ``table_path`` (read back from disk).

    Parameters
    ----------
    table_path : path
        The HDF5 schedule table.
    refine : int
        Mesh refinement ``N >= 1`` (``N - 1`` extra points per cell edge; 1: none).
    config : VerifyConfig, optional
        Thresholds and settings (default :func:`load_config`).
    quick : bool
        Skip the uncertainty-box search and the moving-parameter simulation.
    baseline_cache : dict, optional
        Tuned PI gains by point (read and updated).
    progress : bool
        Show tqdm progress bars (on a terminal).
    executor : concurrent.futures.Executor, optional
        Where the grid points, mesh points, boxes, PI baselines and moving-parameter
        cases run (a process pool or a dask client's executor; its workers read the
        table from ``table_path``).  None: one after the other in this process.
        The result is the same either way: every work unit is a function of the
        table, the config and its point alone, and the results are collected in
        the points' order.

    Raises
    ------
    TableFormatError
        If the file is not a valid schedule table.
    LpvHinfError
        On any other bad input (e.g. ``refine < 1``).
    """
    if isinstance(refine, bool) or not isinstance(refine, (int, np.integer)) or refine < 1:
        raise LpvHinfError(f"--refine must be an integer >= 1, got {refine!r}")
    refine = int(refine)
    cfg = config or load_config()
    table = read_table(table_path)
    job = _Job(str(Path(table_path).resolve()), _file_stamp(table_path), cfg)
    _CONTEXTS.clear()
    ctx = _CONTEXTS[job.key] = _Context(table, cfg)
    schedule = ctx.schedule
    res = VerifyResult(str(table_path), table, cfg, refine, quick)
    t0 = time.perf_counter()

    for lp in _LOOPS:
        if ctx.why_not[lp]:
            res.notes.append(f"gamma re-check of the {lp} loop not available: {ctx.why_not[lp]}")
    if not ctx.continuous:
        res.notes.append(
            "continuous loops not checked: the table has no delivered continuous controllers "
            "(<loop>/continuous_zeros, _poles, _gain)"
        )
    for lp in _LOOPS:
        if schedule.has_prefilter(lp):
            res.notes.append(f"{lp} loop: reference response checked with the table's prefilter")
            if ctx.continuous and f"{lp}/prefilter_continuous_gain" not in table.point_data:
                res.notes.append(
                    f"{lp} loop: the table has a discrete prefilter but no continuous one "
                    f"({lp}/prefilter_continuous_*); the continuous loops' reference response is "
                    "checked without it"
                )

    # 1. grid points ------------------------------------------------------
    grid_points = grid_point_list(table)
    for rec, checks in _units(_grid_unit, job, grid_points, "grid points", progress, executor):
        res.grid.append(rec)
        res.checks += checks
    with_controller = [r.point for r in res.grid if r.designed]
    res.elapsed["grid"] = time.perf_counter() - t0

    # 2. between grid points -----------------------------------------------
    t1 = time.perf_counter()
    for rec, checks in _units(_mesh_unit, job, mesh_points(table, refine), "mesh points", progress, executor):
        res.mesh.append(rec)
        res.checks += checks
    skipped = sum(bool(r.error) for r in res.mesh)
    if skipped:
        res.notes.append(f"{skipped} mesh point(s) not checked: their cell needs a failed grid point")
    if refine <= 1:
        res.notes.append("no mesh between grid points (--refine 1)")
    res.elapsed["mesh"] = time.perf_counter() - t1

    # 3. uncertainty box (the moving-parameter cases go to the workers first: the longest work) ---
    t2 = time.perf_counter()
    plan = MovingPlan()
    moving_futures: list[Any] = []
    if quick:
        res.notes.append("--quick: uncertainty-box search and moving-parameter simulation skipped")
    else:
        if with_controller:
            plan = moving_plan(schedule, cfg.moving)
            if executor is not None and plan.cases:
                moving_futures = [executor.submit(_run_chunk, _moving_unit, job, [c]) for c in plan.cases]
        by_index = {r.point.index: r for r in res.grid}
        for pt, (b, checks) in zip(
            with_controller,
            _units(_box_unit, job, with_controller, "uncertainty box", progress, executor),
        ):
            by_index[pt.index].box = b
            res.checks += checks
    res.elapsed["box"] = time.perf_counter() - t2

    # 4. moving parameter ---------------------------------------------------
    t3 = time.perf_counter()
    if quick:
        res.moving = MovingResult(skipped="--quick")
    elif not with_controller:
        res.moving = MovingResult(skipped="no grid point with a controller")
    elif plan.skipped:
        res.moving = MovingResult(skipped=plan.skipped)
        res.notes.append(f"moving-parameter simulation not run: {plan.skipped}")
    else:
        if moving_futures:
            from .parallel import collect

            cases = collect(moving_futures, desc="moving parameter", progress=progress, unit="case")
        else:
            cases = _units(_moving_unit, job, plan.cases, "moving parameter", progress, unit="case")
        res.moving = MovingResult(plan.mapping, {c[0]: r for c, r in zip(plan.cases, cases)})
        res.checks += moving_checks(res.moving, cfg.thresholds, cfg.moving)
    res.elapsed["moving"] = time.perf_counter() - t3

    # 6. baseline -----------------------------------------------------------
    t4 = time.perf_counter()
    if cfg.baseline:
        if ctx.specs_error:
            res.notes.append(f"PI baseline tuned with specs derived per point: {ctx.specs_error}")
        recs = [r for r in res.grid if r.metrics is not None]
        cache_in = dict(baseline_cache) if baseline_cache is not None else {}
        items = [(r.point, r.f_ar_hz, r.continuous_metrics, cache_in) for r in recs]
        for rec, (base, robust, checks, entries) in zip(
            recs, _units(_baseline_unit, job, items, "PI baseline", progress, executor)
        ):
            rec.baseline = base
            if robust is not None:
                rec.robust_baseline = robust
            res.checks += checks
            if baseline_cache is not None:
                baseline_cache.update(entries)
            for k, v in entries.items():
                if not k.startswith("robust:"):
                    _BASELINE_MEMO[k] = tuple(v)
        res.comparison = compare_baseline(res.grid)
        res.comparison_robust = compare_baseline(res.grid, yardstick=_robust_pi, compared=COMPARED_ROBUST)
    else:
        res.notes.append("PI baseline not run (baseline.enabled = false)")
    res.elapsed["baseline"] = time.perf_counter() - t4

    res.worst = _worst_point(res.checks)
    res.elapsed["total"] = time.perf_counter() - t0
    return res


def _evaluate_point(
    scope: str,
    pt: Point,
    axis: AxisParameters,
    Cv: control.StateSpace,
    Cp: control.StateSpace,
    Ts: float | None,
    far: float,
    th: Thresholds,
    settling: float,
    *,
    informational: bool = False,
    nyquist: float | None = None,
    prefilters: tuple[control.LTI | None, control.LTI | None] = (None, None),
) -> tuple[PointMetrics | None, list[Check]]:
    """Metrics record and loop checks at one point (a failed ``metrics`` check if they cannot be computed).

    ``Ts=None``: the continuous loops (continuous controllers, continuous plant).
    ``prefilters``: ``(F_velocity, F_position)`` in the loops' time domain (None: ``F = 1``).
    Floating-point warnings of an unstable loop's simulation are silenced here:
    the ``stable`` check reports the condition.
    """
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            Fv, Fp = prefilters
            if Ts is None:
                m = continuous_metrics(axis, Cv, Cp, nyquist=nyquist, Fv=Fv, Fp=Fp)
            else:
                m = point_metrics(axis, Cv, Cp, Ts, Fv, Fp)
            radius = loop_radius(axis, Cv, Cp, Ts, Fv)
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        note = f"metrics could not be computed ({type(exc).__name__}: {str(exc).strip()[:120]})"
        failed = Check(
            stage=scope,
            metric="metrics",
            point=pt,
            value=math.nan,
            limit=math.nan,
            relation="<=",
            informational=informational,
            note=note,
        )
        return None, [failed]
    checks = loop_checks(
        scope,
        pt,
        m,
        far,
        th,
        settling=settling,
        radius=radius,
        continuous=Ts is None,
        informational=informational,
    )
    return metrics_record(m, far), checks


def _box_note(b: BoxResult) -> str:
    w = ", ".join(f"{k} {v.relative:+.0%}" for k, v in b.worst.items())
    return f"worst in {b.worst_loop} loop at {w or 'nominal'} ({b.evaluations} evaluations)"


class PointLoops(NamedTuple):
    """The discrete closed loops at a checked point (:func:`loops_at`)."""

    axis: AxisParameters
    velocity: ClosedLoop
    position: ClosedLoop
    controllers: tuple[control.StateSpace, control.StateSpace]
    prefilters: tuple[control.StateSpace | None, control.StateSpace | None]

    def loop(self, loop: str) -> ClosedLoop:
        """The closed loop ``"velocity"`` or ``"position"``."""
        if loop not in _LOOPS:
            raise ValueError(f"unknown loop {loop!r} (known: velocity, position)")
        return self.velocity if loop == "velocity" else self.position


def loops_at(result: VerifyResult, point: Point) -> PointLoops:
    """The discrete closed loops at a checked point, rebuilt from the table (for figures)."""
    table = result.table
    schedule = Schedule.from_table(table, validate=False)
    plant = PlantModel(table)
    params = dict(point.params)
    axis = plant.at_index(tuple(point.index)) if point.kind == "grid" else plant.at(params)
    Cv, Cp = _controllers(schedule, params)
    Fv, Fp = _prefilters(schedule, params)
    Ts = table.sample_time
    return PointLoops(
        axis,
        velocity_loop(axis, Cv, Ts=Ts, prefilter=Fv),
        position_loop(axis, Cv, Cp, Ts=Ts, prefilter=Fp, velocity_prefilter=Fv),
        (Cv, Cp),
        (Fv, Fp),
    )
