"""``lpv-hinf schedule GRID.toml --method polytopic``: the polytopic LPV schedule table.

One polytopic design (Apkarian, Gahinet & Becker 1995;
:mod:`lpv_hinf.synthesis.polytopic`) on the box spanned by the grid's
``link_inertia`` and ``stiffness`` axes replaces the family of point designs:

1. weights frozen at the box centre in ``(1/J_l, K)`` (the plant zeros and
   ``K_T`` of ``W_T*`` follow the plant), specs from the grid file or derived
   from that centre (docs/specs.md rule);
2. vertex LMIs with common ``(R, S)``, ``gamma`` backed off 10 % from
   ``gamma_opt``, vertex controllers with the common closed-loop Lyapunov
   matrix; if the box is too large for any controller, the largest box
   (fraction of the grid's box about its centre) that works is used and the
   table's axes are cut to it (printed and recorded);
3. the vertex controllers (with the measurement filter), their modes above
   half the Nyquist frequency residualized in common coordinates, then
   discretized by Tustin, prewarped at the velocity-loop crossover at the box
   centre, the same prewarp at every vertex so that the discrete vertex
   matrices share their state coordinates;
4. the position loop: *one* LTI controller designed with
   :func:`lpv_hinf.workflow.design.design_position` around the closed
   velocity loop at the box centre (simplified as a single design; a tuned
   proportional gain if that design is impossible), stored at all four
   vertices, and so is its reference prefilter (``LoopDesign.prefilter_sos``,
   when the design has one: ``/position/prefilter_ss``, the same at every
   vertex, so that every combination is that prefilter exactly).  **There is no
   LPV guarantee for it**: it is only checked point by point.  The polytopic
   velocity loop has no prefilter of its own (``F = 1``);
5. the checks, at every grid point and on a refined mesh (midpoints added):
   the frozen-point ``||T_wz||_inf`` (AB13DD) of the generalized plant at that
   point with the scheduled continuous controller, which must be below
   ``gamma``, stability of the true two-mass model with it, and the discrete
   loops (ZOH plant) with the controllers read back through
   :class:`lpv_hinf.implement.scheduler.Schedule` -- stability, ``zeta_min``,
   link settling / overshoot, load IAE, position loop.

:func:`simulate_moving` runs the discrete controllers of any schedule table
(polytopic or gridded) on the two-mass model with a link inertia that moves
in time (momentum form, ``d(J_l omega_l)/dt = tau``), integrated with
``scipy.integrate.solve_ivp`` between samples.

References
----------
P. Apkarian, P. Gahinet, G. Becker, "Self-scheduled H-infinity control of
linear parameter-varying systems: a design example", Automatica 31(9) (1995)
1251-1261.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import sys
import time
import types
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np

from .. import __version__
from ..analysis.baseline import tune_position_p
from ..analysis.loops import position_loop, velocity_loop
from ..errors import InfeasibleError, LpvHinfError
from ..jsonfile import json_text
from ..lti.norms import is_stable
from ..model.axis import AxisParameters, axis_ss
from ..synthesis.polytopic import (
    SCHEDULABLE,
    ParameterBox,
    PolytopicResult,
    PolytopicWeights,
    axis_lpv,
    frozen_point_check,
    polytopic_hinf,
    polytopic_plant,
    polytopic_weights,
    residualize_vertices,
)
from ..synthesis.simplify import crossover_frequency
from ..synthesis.specs import TimeSpecs, specs_from_axis
from .gridfile import GridFile

__all__ = [
    "PolytopicDesign",
    "design_polytopic",
    "build_polytopic_table",
    "run_polytopic",
    "simulate_moving",
    "MovingResult",
]

SHRINK_FRACTIONS = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.1)
#: Default control-weight roll-off ``(g, w_u)`` of the schedule (docs/polytopic.md).
CONTROL_ROLLOFF = (5.0, 2000.0)
OVER_BOUND = (
    "generalized plant affine in (1/link_inertia, stiffness, stiffness/link_inertia); the parameter set "
    "(a bilinear surface over the box) lies in the tetrahedron of the four corner images; vertices = the "
    "four corner generalized plants; a point is the convex combination with the multilinear weights in "
    "(1/link_inertia, stiffness), exact on the surface"
)
GUARANTEE = (
    "velocity loop: ||T_wz|| < gamma and stability for arbitrarily fast variation inside the polytope, for "
    "the continuous canonical LPV model and the full-order continuous vertex controllers; the implemented "
    "(residualized, discretized) controllers and the position loop are verified at frozen points only"
)


@dataclass
class PolytopicDesign:
    """Everything one polytopic schedule design produced (in memory)."""

    grid: GridFile
    box: ParameterBox
    axes: dict[str, np.ndarray]
    reference: AxisParameters
    specs: TimeSpecs
    weights: PolytopicWeights
    result: PolytopicResult
    prewarp: float
    velocity_ss: dict[tuple[int, ...], control.StateSpace]
    implemented: dict[tuple[int, ...], control.StateSpace]
    position_continuous: control.TransferFunction
    position_discrete: control.StateSpace
    position_gamma: float
    position_gamma_opt: float
    position_description: str = ""
    #: reference prefilter of the position design (continuous, and discrete unit-DC sections); None: F = 1
    position_prefilter: control.LTI | None = None
    position_prefilter_sos: np.ndarray | None = None
    shrunk: float = 1.0
    notes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


def _box_of(grid: GridFile) -> ParameterBox:
    names = grid.parameter_names
    bad = [n for n in names if n not in SCHEDULABLE]
    if bad:
        raise LpvHinfError(
            f"--method polytopic schedules on link_inertia and stiffness only; the grid schedules {bad[0]!r}"
        )
    if not names:
        raise LpvHinfError("--method polytopic needs at least one scheduling axis")
    rng = {}
    for n in SCHEDULABLE:
        if n in names:
            v = np.asarray(grid.axes[n], float)
            if v.size < 2:
                raise LpvHinfError(f"--method polytopic: axis {n!r} needs at least two values (the vertices)")
            rng[n] = (float(v[0]), float(v[-1]))
        else:
            x = float(getattr(grid.axis, n))
            rng[n] = (x, x)
    return ParameterBox(rng["link_inertia"], rng["stiffness"])


def _cut_axes(grid: GridFile, box: ParameterBox) -> dict[str, np.ndarray]:
    """The grid's axes restricted to the box (its ends added as the first and last values)."""
    out = {}
    for n in grid.parameter_names:
        lo, hi = getattr(box, n)
        v = np.asarray(grid.axes[n], float)
        inner = v[(v > lo * (1 + 1e-12)) & (v < hi * (1 - 1e-12))]
        out[n] = np.unique(np.concatenate([[lo], inner, [hi]]))
    return out


def _table_vertex(
    design_box: ParameterBox, names: tuple[str, ...], index: tuple[int, ...]
) -> tuple[int, ...]:
    """Box vertex index (link_inertia, stiffness order) of a table vertex index (``names`` order)."""
    d = dict(zip(names, index))
    return tuple(d[n] for n in design_box.names)


def design_polytopic(
    grid: GridFile,
    *,
    backoff: float = 0.1,
    control_rolloff: tuple[float, float] | None = CONTROL_ROLLOFF,
    continuation: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0),
    progress: bool = True,
) -> PolytopicDesign:
    """Design the polytopic velocity controller and the position controller for a grid file.

    Parameters
    ----------
    grid : GridFile
        Scheduling axes among ``link_inertia``, ``stiffness``; zero-preserving weights.
    backoff : float
        ``gamma = (1 + backoff) gamma_opt``.
    control_rolloff : (float, float) or None
        Roll-off term of the control weight (see
        :func:`lpv_hinf.synthesis.polytopic.polytopic_weights`).
    continuation : tuple of float
        Box fractions of :func:`lpv_hinf.synthesis.polytopic.polytopic_hinf`.
    progress : bool
        Print what is being done.

    Raises
    ------
    LpvHinfError
        Unsupported grid; no box fraction admits a controller.
    """
    from .design import DesignOptions, design_position, position_specs

    t0 = time.perf_counter()
    if grid.weights != "zero-preserving":
        raise LpvHinfError(
            "--method polytopic implements the zero-preserving weights only (weights = 'standard')"
        )
    full = _box_of(grid)
    notes: list[str] = []
    jc, kc = full.centre()
    reference = grid.axis.with_(link_inertia=jc, stiffness=kc)
    specs = grid.specs or specs_from_axis(reference)
    W = polytopic_weights(reference, specs, control_rolloff=control_rolloff)
    P = polytopic_plant(grid.axis, W)
    say = print if progress else (lambda *a, **k: None)
    say(
        f"polytopic design of {grid.name}: box link_inertia "
        f"{full.link_inertia[0]:.6g}..{full.link_inertia[1]:.6g}, "
        f"stiffness {full.stiffness[0]:.6g}..{full.stiffness[1]:.6g}; weights frozen at the centre "
        f"(Jl={jc:.6g}, K={kc:.6g}), {P.nstates}-state generalized plant",
        flush=True,
    )
    box = full
    shrunk = 1.0
    try:
        res = polytopic_hinf(P, full, backoff=backoff, solver=grid.solver, continuation=continuation)
    except InfeasibleError as exc:
        say(f"  no controller on the full box ({exc}); shrinking about the centre", flush=True)
        res = None
        for f in SHRINK_FRACTIONS:
            b = full.scaled(f)
            try:
                res = polytopic_hinf(P, b, backoff=backoff, solver=grid.solver, continuation=continuation)
            except InfeasibleError:
                continue
            box, shrunk = b, f
            notes.append(
                f"the full box is infeasible ({exc}); the largest working box is {f:.0%} of it about the "
                f"centre: link_inertia {b.link_inertia}, stiffness {b.stiffness}"
            )
            break
        if res is None:
            raise LpvHinfError(
                f"no polytopic controller on any box down to 10 % of the grid's ({exc})"
            ) from None
    t1 = time.perf_counter()
    say(
        f"  gamma_opt = {res.gamma_opt:.4g}, gamma = {res.gamma:.4g} (certified {res.gamma_certified:.4g}); "
        f"vertex LTI optima {', '.join(f'{v:.3g}' for v in res.vertex_gammas.values())} "
        f"({t1 - t0:.1f} s)",
        flush=True,
    )
    Ts = grid.sample_time
    nyq = math.pi / Ts
    # implemented controllers: the fast modes (above half the Nyquist frequency) residualized in
    # common coordinates, then Tustin with one prewarp frequency for all vertices
    implemented, n_removed = residualize_vertices(res.delivered, 0.5 * nyq)
    if n_removed:
        notes.append(
            f"{n_removed} controller mode(s) above half the Nyquist frequency ({0.5 * nyq:.4g} rad/s) "
            "residualized in common coordinates before discretization"
        )
    jc2, kc2 = box.centre()
    ax_c = grid.axis.with_(link_inertia=jc2, stiffness=kc2)
    w = box.weights(jc2, kc2)
    Kc = control.ss(
        *[
            sum(wi * np.asarray(getattr(implemented[i], m)) for wi, i in zip(w, box.vertex_indices()))
            for m in "ABCD"
        ]
    )
    wc = crossover_frequency(control.series(Kc, control.ss(axis_ss(ax_c)[0, 0])))
    prewarp = min(wc, 0.9 * nyq)
    vel_d = {
        i: control.sample_system(K, Ts, method="bilinear", prewarp_frequency=prewarp)
        for i, K in implemented.items()
    }
    # position loop: one LTI design around the closed velocity loop at the centre (no LPV guarantee)
    opts = DesignOptions(
        weights="zero-preserving",
        sample_time=Ts,
        solver=grid.solver,
        evaluate_robustness=False,
        baseline=False,
        cross_check=False,
    )
    Kcd = control.sample_system(Kc, Ts, method="bilinear", prewarp_frequency=prewarp)
    vel_ns = types.SimpleNamespace(
        continuous=control.tf(Kc), discrete=Kcd, prefilter=None, prefilter_sos=None, prefilter_discrete=None
    )
    pf_c, pf_sos = None, None
    pspecs = position_specs(specs)
    try:
        pos = design_position(ax_c, vel_ns, pspecs, options=opts)  # type: ignore[arg-type]
        Kp_c, Kp_d = pos.continuous, control.ss(pos.discrete)
        pg, pgo = float(pos.synthesis.gamma), float(pos.synthesis.gamma_opt)
        what = f"H-infinity (order {pos.simplification.order_after}, gamma {pg:.4g})"
        if getattr(pos, "prefilter_sos", None) is not None:
            from ..implement.discrete import prefilter_sections

            pf_c, pf_sos = pos.prefilter, prefilter_sections(np.asarray(pos.prefilter_sos, float))
            what += ", with its reference prefilter"
    except LpvHinfError as exc:
        # e.g. a far right-half-plane zero of the velocity controller makes the zero-preserving
        # position weights impossible: fall back to a proportional gain tuned around the same loop
        kpp, _ = tune_position_p(ax_c, Kc, pspecs)
        Kp_c = control.tf([kpp], [1.0])
        Kp_d = control.ss([[0.0]], [[0.0]], [[0.0]], [[kpp]], Ts)  # one dummy state (pole at z = 0)
        pg = pgo = math.nan
        what = f"proportional kp = {kpp:.4g} 1/s (the H-infinity position design failed: {exc})"
        notes.append(f"position loop: {what}")
    t2 = time.perf_counter()
    say(
        f"  position loop: one LTI controller, {what}, designed at the centre ({t2 - t1:.1f} s); "
        "no LPV guarantee for it",
        flush=True,
    )
    axes = (
        _cut_axes(grid, box)
        if shrunk < 1.0
        else {n: np.asarray(grid.axes[n], float) for n in grid.parameter_names}
    )
    return PolytopicDesign(
        grid=grid,
        box=box,
        axes=axes,
        reference=reference,
        specs=specs,
        weights=W,
        result=res,
        prewarp=float(prewarp),
        velocity_ss=vel_d,
        implemented=implemented,
        position_continuous=control.tf(Kp_c),
        position_discrete=Kp_d,
        position_gamma=pg,
        position_gamma_opt=pgo,
        position_description=f"one LTI position controller at the box centre, {what}",
        position_prefilter=pf_c,
        position_prefilter_sos=pf_sos,
        shrunk=shrunk,
        notes=notes,
        timings={"synthesis": t1 - t0, "position": t2 - t1},
    )


def _vertex_arrays(
    design: PolytopicDesign, names: tuple[str, ...], systems: Callable[[tuple[int, ...]], control.StateSpace]
) -> dict[str, np.ndarray]:
    shape = (2,) * len(names)
    first = systems(_table_vertex(design.box, names, (0,) * len(names)))
    out = {k: np.zeros(shape + np.asarray(getattr(first, k)).shape) for k in "ABCD"}
    for idx in np.ndindex(*shape):
        sys_ = systems(_table_vertex(design.box, names, idx))
        for k in "ABCD":
            out[k][idx] = np.asarray(getattr(sys_, k), float)
    return out


def _refined(v: np.ndarray) -> np.ndarray:
    """Axis values with the midpoints added."""
    v = np.asarray(v, float)
    if v.size < 2:
        return v
    mids = 0.5 * (v[:-1] + v[1:])
    return np.sort(np.concatenate([v, mids]))


def _point_job(job: tuple) -> dict[str, float]:
    """Discrete metrics at one point (the unit of parallel work; plain data in and out).

    ``job`` = (parameters, velocity (A, B, C, D), position (A, B, C, D), Ts, with_position
    [, position prefilter (A, B, C, D) or None]); the position loop's reference response
    goes through its prefilter.
    """
    params, vss, pss, Ts, with_position = job[:5]
    pf = job[5] if len(job) > 5 else None
    from ..analysis.metrics import position_metrics, velocity_metrics

    ax = AxisParameters(**params)
    Kv = control.ss(*vss, Ts)
    out: dict[str, float] = {}
    try:
        m = velocity_metrics(ax, Kv, Ts=Ts)
        out["stable"] = float(m.stable)
        out["zeta_min"] = m.zeta_min
        out["link_settling"] = m.link.settling_time if m.link else math.inf
        out["link_overshoot"] = m.link.overshoot if m.link else math.inf
        out["motor_overshoot"] = m.motor.overshoot if m.motor else math.inf
        out["motor_settling"] = m.motor.settling_time if m.motor else math.inf
        out["load_iae"] = m.load_iae
        out["disk_margin"] = m.disk_margin
        if with_position:
            Kp = control.ss(*pss, Ts)
            Fp = None if pf is None or np.shape(pf[0])[0] == 0 else control.ss(*pf, Ts)
            pm = position_metrics(ax, Kv, Kp, Ts=Ts, prefilter=Fp)
            out["position_stable"] = float(pm.stable)
            out["position_zeta_min"] = pm.zeta_min
            out["position_link_settling"] = pm.link.settling_time if pm.link else math.inf
            out["position_link_overshoot"] = pm.link.overshoot if pm.link else math.inf
    except Exception as exc:  # noqa: BLE001 - a point must report, never kill the run
        out["error"] = float("nan")
        out["stable"] = 0.0
        print(f"point {params.get('link_inertia')}, {params.get('stiffness')}: {type(exc).__name__}: {exc}")
    return out


def _discrete_stable(
    ax: AxisParameters, Kv: control.StateSpace, Kp: control.StateSpace, Ts: float
) -> tuple[bool, bool]:
    v = is_stable(velocity_loop(ax, Kv, Ts=Ts).sys)
    p = is_stable(position_loop(ax, Kv, Kp, Ts=Ts).sys)
    return v, p


def build_polytopic_table(design: PolytopicDesign, *, workers: int = 2, progress: bool = True):
    """The polytopic schedule table (format v2) with its frozen-point verification.

    Returns ``(table, summary)``; the discrete checks use the controllers as
    the runtime scheduler computes them from the table (``Schedule.from_table``).
    """
    from ..implement.scheduler import Schedule
    from ..implement.table import ScheduleTable

    t0 = time.perf_counter()
    grid = design.grid
    res = design.result
    names = grid.parameter_names
    axes = design.axes
    shape = tuple(axes[n].size for n in names)
    Ts = grid.sample_time
    vss = _vertex_arrays(design, names, lambda i: design.velocity_ss[i])
    pss = _vertex_arrays(design, names, lambda i: design.position_discrete)
    ppf = None
    if design.position_prefilter_sos is not None:
        from ..implement.discrete import sos_ss

        Fpd = control.ss(sos_ss(design.position_prefilter_sos, Ts))
        ppf = _vertex_arrays(design, names, lambda i: Fpd)
    # the coordinate items in the order of the table's parameter_names
    items = ["1/link_inertia" if n == "link_inertia" else n for n in names]
    vc = f"multilinear in ({', '.join(items)})"
    mesh = np.meshgrid(*[axes[n] for n in names], indexing="ij")
    base = grid.axis.as_dict(include_limits=True)
    plant = {k: (mesh[names.index(k)].astype(float) if k in names else float(v)) for k, v in base.items()}

    def point(idx: tuple[int, ...], ax_vals: dict[str, np.ndarray] = axes) -> tuple[float, float]:
        d = {n: float(ax_vals[n][i]) for n, i in zip(names, idx)}
        return d.get("link_inertia", grid.axis.link_inertia), d.get("stiffness", grid.axis.stiffness)

    # continuous frozen-point checks on the grid and on the refined mesh
    def frozen(ax_vals: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        jl = ax_vals.get("link_inertia", np.array([grid.axis.link_inertia]))
        kk = ax_vals.get("stiffness", np.array([grid.axis.stiffness]))
        fc = frozen_point_check(res, grid.axis, jl, kk)
        sh = tuple(ax_vals[n].size for n in names)
        norm = np.empty(sh)
        stab = np.empty(sh, bool)
        for idx in np.ndindex(*sh):
            d = dict(zip(names, idx))
            a, b = d.get("link_inertia", 0), d.get("stiffness", 0)
            norm[idx] = fc.norm[a, b]
            stab[idx] = fc.stable_true[a, b]
        return norm, stab

    norm, stab_c = frozen(axes)
    fine = {n: _refined(axes[n]) for n in names}
    norm_f, stab_cf = frozen(fine)
    i_f = np.unravel_index(int(np.argmax(norm_f)), norm_f.shape)
    worst_f = point(tuple(int(i) for i in i_f), fine)
    gamma = res.gamma

    point_data = {
        "velocity/gamma": np.full(shape, gamma),
        "velocity/gamma_opt": np.full(shape, res.gamma_opt),
        "velocity/frozen_norm": norm,
        "position/gamma": np.full(shape, design.position_gamma),
        "position/gamma_opt": np.full(shape, design.position_gamma_opt),
    }
    status = np.zeros(shape, np.int8)
    reason = np.full(shape, "", dtype=object)
    provenance = {
        "created_by": f"lpv_hinf {__version__}",
        "solver": grid.solver,
        "weights": grid.weights,
        "specs": json_text(design.specs.as_dict()),
        "grid_file": grid.source_text,
        "polytopic": json_text(
            {
                "gamma": gamma,
                "gamma_opt": res.gamma_opt,
                "gamma_certified": res.gamma_certified,
                "backoff": res.info.get("backoff"),
                "vertex_lti_gamma": {str(k): v for k, v in res.vertex_gammas.items()},
                "box": {
                    "link_inertia": list(design.box.link_inertia),
                    "stiffness": list(design.box.stiffness),
                },
                "box_fraction_of_grid": design.shrunk,
                "notes": design.notes,
                "over_bound": OVER_BOUND,
                "frozen_weights": design.weights.params,
                "prewarp_rad_s": design.prewarp,
                "measurement_filter_rad_s": res.filter_frequency,
                "guarantee": GUARANTEE,
                "position_loop": f"{design.position_description}; no LPV guarantee",
            },
        ),
    }
    table0 = ScheduleTable.polytopic(
        sample_time=Ts,
        parameter_names=tuple(names),
        axes=axes,
        plant=plant,
        velocity_ss=vss,
        position_ss=pss,
        vertex_coordinates=vc,
        status=status,
        status_reason=reason.astype(str),
        point_data=point_data,
        provenance=provenance,
        position_prefilter_ss=ppf,
    )
    sched = Schedule.from_table(table0)
    # discrete checks at the grid points with the controllers read back through the scheduler
    jobs = []
    for idx in np.ndindex(*shape):
        jl, k = point(idx)
        kv = sched.controller_at("velocity", **{n: float(axes[n][i]) for n, i in zip(names, idx)}).ss
        kpc = sched.controller_at("position", **{n: float(axes[n][i]) for n, i in zip(names, idx)})
        jobs.append(
            (grid.axis.with_(link_inertia=jl, stiffness=k).as_dict(), kv, kpc.ss, Ts, True, kpc.prefilter_ss)
        )
    results = _run_jobs(jobs, workers, progress)
    keys = sorted({k for r in results for k in r})
    ver = {k: np.full(shape, np.nan) for k in keys}
    for idx, r in zip(np.ndindex(*shape), results):
        for k, v in r.items():
            ver[k][idx] = v
    verification = {
        "frozen_norm": norm,
        "stable_true_continuous": stab_c,
        "stable": ver.pop("stable").astype(bool),
    }
    for k, v in ver.items():
        verification[k] = v
    # discrete stability on the refined mesh
    stab_df = np.empty(norm_f.shape, bool)
    stab_pf = np.empty(norm_f.shape, bool)
    for idx in np.ndindex(*norm_f.shape):
        p = {n: float(fine[n][i]) for n, i in zip(names, idx)}
        jl, k = point(idx, fine)
        kv = sched.controller_at("velocity", **p).ss
        kp = sched.controller_at("position", **p).ss
        stab_df[idx], stab_pf[idx] = _discrete_stable(
            grid.axis.with_(link_inertia=jl, stiffness=k), control.ss(*kv, Ts), control.ss(*kp, Ts), Ts
        )
    i_g = np.unravel_index(int(np.argmax(norm)), norm.shape)
    summary = {
        "gamma": gamma,
        "gamma_opt": res.gamma_opt,
        "gamma_certified": res.gamma_certified,
        "vertex_lti_gamma": {str(k): v for k, v in res.vertex_gammas.items()},
        "max_frozen_norm": float(norm.max()),
        "worst_point": point(tuple(int(i) for i in i_g)),
        "max_frozen_norm_refined": float(norm_f.max()),
        "worst_point_refined": worst_f,
        "refined_shape": list(norm_f.shape),
        "stable_true_continuous": bool(stab_c.all() and stab_cf.all()),
        "stable_discrete": bool(verification["stable"].all() and stab_df.all()),
        "position_stable_discrete": bool(
            np.all(verification.get("position_stable", 0) == 1) and stab_pf.all()
        ),
        "link_settling_range": [
            float(np.nanmin(verification["link_settling"])),
            float(np.nanmax(verification["link_settling"])),
        ],
        "zeta_min_min": float(np.nanmin(verification["zeta_min"])),
        "box_fraction": design.shrunk,
        "elapsed_checks": time.perf_counter() - t0,
    }
    attrs = {
        "source": "lpv_hinf.workflow.polytopic_schedule (frozen-point checks at design time)",
        "gamma": float(gamma),
        "max_frozen_norm": summary["max_frozen_norm"],
        "max_frozen_norm_refined": summary["max_frozen_norm_refined"],
        "refined_mesh": "x".join(map(str, norm_f.shape)),
        "refined_all_stable_discrete": bool(stab_df.all()),
        "refined_all_stable_position": bool(stab_pf.all()),
        "refined_all_stable_true_continuous": bool(stab_cf.all()),
    }
    # the checked table: the same content with the verification results filled in
    table = dataclasses.replace(table0, verification=dict(verification), verification_attrs=dict(attrs))
    return table, summary


def _run_jobs(jobs: list[tuple], workers: int, progress: bool) -> list[dict[str, float]]:
    if workers <= 1 or len(jobs) <= 2:
        return [_point_job(j) for j in jobs]
    from .family import limit_blas_threads

    limit_blas_threads()
    import multiprocessing as mp

    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        return list(ex.map(_point_job, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


def run_polytopic(grid: GridFile, output: Path, *, workers: int = 2, allow_failures: bool = False) -> int:
    """Design the polytopic schedule of a grid file, write the table, print a summary.

    Returns the exit code: 0 when every frozen-point check passes (continuous
    norm <= gamma, true plant stable, discrete loops stable), 1 when one fails
    (the table is written anyway; ``allow_failures`` returns 0), 2 on bad input.
    """
    from ..implement.table import write_table

    t0 = time.perf_counter()
    if not isinstance(workers, int) or workers < 1:
        print(f"error: --workers must be a positive integer, got {workers!r}", file=sys.stderr)
        return 2
    try:
        design = design_polytopic(grid)
    except LpvHinfError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table, s = build_polytopic_table(design, workers=workers)
    write_table(Path(output), table)
    g = s["gamma"]
    print(f"gamma = {g:.4g} (gamma_opt = {s['gamma_opt']:.4g}, certified {s['gamma_certified']:.4g})")
    print(
        f"max frozen-point ||T_wz|| = {s['max_frozen_norm']:.4g} at link_inertia={s['worst_point'][0]:.6g}, "
        f"stiffness={s['worst_point'][1]:.6g} (grid); {s['max_frozen_norm_refined']:.4g} at "
        f"({s['worst_point_refined'][0]:.6g}, {s['worst_point_refined'][1]:.6g}) on the "
        f"{'x'.join(map(str, s['refined_shape']))} refined mesh"
    )
    print(
        f"true plant stable (continuous): {s['stable_true_continuous']}; discrete velocity loop stable: "
        f"{s['stable_discrete']}; discrete cascade stable: {s['position_stable_discrete']}"
    )
    print(
        f"discrete link settling {s['link_settling_range'][0]:.3g} .. {s['link_settling_range'][1]:.3g} s, "
        f"zeta_min >= {s['zeta_min_min']:.3g}"
    )
    for n in design.notes:
        print(f"note: {n}")
    print(f"wrote {output} in {time.perf_counter() - t0:.1f} s")
    ok = (
        s["max_frozen_norm_refined"] <= g * (1 + 1e-3)
        and s["stable_true_continuous"]
        and s["stable_discrete"]
        and s["position_stable_discrete"]
    )
    if not ok:
        print("some frozen-point checks FAILED (see /verification in the table)")
        return 0 if allow_failures else 1
    return 0


# --------------------------------------------------------------------------
# moving-parameter simulation
# --------------------------------------------------------------------------


@dataclass
class MovingResult:
    """Time series of :func:`simulate_moving` (sampled at the controller rate)."""

    t: np.ndarray
    reference: np.ndarray
    motor_velocity: np.ndarray
    link_velocity: np.ndarray
    current: np.ndarray
    link_inertia: np.ndarray
    bounded: bool

    def tracking_rms(self, t0: float = 0.0) -> float:
        m = self.t >= t0
        return float(np.sqrt(np.mean((self.reference[m] - self.motor_velocity[m]) ** 2)))

    def link_error_peak(self, t0: float = 0.0) -> float:
        m = self.t >= t0
        return float(np.max(np.abs(self.reference[m] - self.link_velocity[m])))


def simulate_moving(
    schedule: Any,
    axis_fixed: AxisParameters,
    link_inertia: Callable[[float], float],
    *,
    t_end: float,
    reference: Callable[[float], float] = lambda t: 1.0,
    disturbance: Callable[[float], float] = lambda t: 0.0,
    stiffness: float | None = None,
    limit: float | None = math.inf,
    bound: float = 1e3,
) -> MovingResult:
    """Velocity loop of a schedule table on the two-mass axis with a moving link inertia.

    The plant is the momentum form ``x = [omega_m, p_l, delta]`` of
    :func:`lpv_hinf.synthesis.polytopic.axis_lpv` with ``J_l = J_l(t)``
    (``d(J_l omega_l)/dt = tau_spring - Bl omega_l``), integrated with
    ``scipy.integrate.solve_ivp`` (RK45) between the controller samples; the
    current is held (ZOH) over each sample.  The controller is the
    schedule's velocity loop run by :class:`lpv_hinf.implement.scheduler.LoopRunner`
    (``u = C (F r - y)`` with the loop's prefilter, at rest at the start) with the
    parameters of the sampling instant.

    Parameters
    ----------
    schedule : Schedule
        Polytopic or gridded.
    axis_fixed : AxisParameters
        The fixed parameters (and the stiffness when ``stiffness`` is None).
    link_inertia : callable
        ``J_l(t)`` [kg m^2].
    t_end : float
        [s].
    reference, disturbance : callable
        Velocity reference [rad/s] and current disturbance [A] (added at the plant input).
    stiffness : float, optional
        Constant stiffness (default the axis').
    limit : float or None
        Current limit of the runner (default none).
    bound : float
        The run stops (``bounded=False``) when ``|omega_m|`` exceeds it.
    """
    from scipy.integrate import solve_ivp

    from ..implement.scheduler import LoopRunner

    ax = axis_fixed
    Kr = ax.gear_ratio
    K = float(ax.stiffness if stiffness is None else stiffness)
    # the momentum form of axis_lpv, affine in (1/Jl, K, K/Jl): with K fixed,
    # A(t) = A_K + A_J / Jl(t) and B constant
    lpv = axis_lpv(ax)
    A_K = lpv.A[0] + K * lpv.A[2]
    A_J = lpv.A[1] + K * lpv.A[3]
    B = lpv.B[0][:, 0]
    Ts = float(schedule.sample_time)
    run = LoopRunner(schedule, "velocity", limit=limit)
    run.reset(reference=0.0)  # the axis starts at rest: the prefilter too
    names = schedule.parameter_names
    n = int(round(t_end / Ts))
    t = np.arange(n) * Ts
    out = {k: np.zeros(n) for k in ("r", "wm", "wl", "i", "jl")}
    x = np.zeros(3)
    bounded = True

    def rhs(tt: float, xx: np.ndarray, cur: float) -> np.ndarray:
        return (A_K + A_J / link_inertia(tt)) @ xx + B * cur

    for k in range(n):
        tk = t[k]
        jl = float(link_inertia(tk))
        params = {"link_inertia": jl, "stiffness": K}
        r = float(reference(tk))
        cur = run.track(r, x[0], **{nm: params[nm] for nm in names})
        out["r"][k], out["wm"][k], out["wl"][k], out["i"][k], out["jl"][k] = r, x[0], Kr * x[1] / jl, cur, jl
        if not np.all(np.isfinite(x)) or abs(x[0]) > bound:
            bounded = False
            for key in out:
                out[key] = out[key][: k + 1]
            t = t[: k + 1]
            break
        u = cur + float(disturbance(tk))
        sol = solve_ivp(rhs, (tk, tk + Ts), x, args=(u,), rtol=1e-8, atol=1e-10, method="RK45")
        x = sol.y[:, -1]
    return MovingResult(t, out["r"], out["wm"], out["wl"], out["i"], out["jl"], bounded)
