"""``lpv-hinf schedule GRID.toml --method rate-bounded``: a schedule from one gridded LPV synthesis.

Instead of one H-infinity design per grid point (``--method gridded``), one
synthesis covers the whole grid (Wu, Yang, Packard & Becker 1996;
:func:`lpv_hinf.synthesis.lpv_grid.lpv_synthesis`): the projected LMIs with
parameter-dependent Lyapunov matrices ``X(rho), Y(rho)`` are imposed at every
point of an LPV grid and at both ends of the link-inertia rate interval, which
bounds the induced L2 gain for every parameter trajectory on the grid that moves
no faster than the rate bound.

1. The LPV grid: ``points`` values per scheduling axis over the grid file's range
   (fewer when the grid file has fewer).  It is also the table's grid: the runtime
   interpolates between its points, and ``lpv-hinf verify`` checks between them
   (like LPVTools, the grid is not a guarantee between its points).
2. The weights of the polytopic design frozen at the grid centre (the plant zeros
   and the gain of ``W_T*`` follow the plant, eq. 15-21), the measurement filter
   removed (:mod:`lpv_hinf.synthesis.gridded_plant`).
3. The rate bound: ``[workspace] link_inertia_rate`` of the grid file (written by
   ``lpv-hinf workspace`` from the arm's joint speeds) or ``--rate-bound``; the
   Lyapunov matrices are then affine in ``J_ref/J_l``.  Without one, they are
   constant: the bound holds for arbitrarily fast variation (quadratic
   stability), which is more conservative.  The stiffness has no rate bound, so
   the Lyapunov matrices never depend on it.
4. ``gamma = 1.1 gamma_opt``; the controller at each point is the frozen
   (rate-independent) part of the rate-dependent LPV controller, certified point
   by point (its closed loop with the frozen plant has ``||T_wz||_inf <= gamma``,
   re-checked with AB13DD).  A scheduler that does not measure the inertia's rate
   runs that part, as with LPVTools' ``lpvsyn`` controllers.
5. Each point's controller is then implemented, measured and stored like a point
   design (:func:`lpv_hinf.workflow.family.run_family` with the controllers given),
   and the position loop is designed point by point around it; the table is a
   gridded format-version-2 table (same scheduler, same ``verify``), with the LPV
   level, rate bound and basis in ``/provenance``.

References
----------
F. Wu, X. H. Yang, A. Packard, G. Becker, "Induced L2-norm control for LPV
systems with bounded parameter variation rates", Int. J. Robust Nonlinear
Control 6 (1996) 983-998.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import GridFileError, LpvHinfError
from ..jsonfile import json_text
from ..synthesis.gridded_plant import gridded_velocity_plant, inverse_inertia_basis
from ..synthesis.hinf import SynthesisResult
from ..synthesis.lpv_grid import LpvSynResult, constant_basis, lpv_synthesis
from ..synthesis.polytopic import SCHEDULABLE, polytopic_plant, polytopic_weights
from ..synthesis.specs import specs_from_axis
from .family import velocity_synthesis_dict
from .gridfile import GridFile
from .polytopic_schedule import CONTROL_ROLLOFF

__all__ = [
    "DEFAULT_LPV_POINTS",
    "RATE_BOUNDED_BACKOFF",
    "RateBoundedDesign",
    "lpv_axes",
    "design_rate_bounded",
    "point_syntheses",
]

#: Values per scheduling axis of the LPV grid (the synthesis grows with the number of points).
DEFAULT_LPV_POINTS = 3
#: ``gamma = (1 + backoff) gamma_opt``: room for well-conditioned controllers.
RATE_BOUNDED_BACKOFF = 0.1


@dataclass
class RateBoundedDesign:
    """One rate-bounded LPV velocity design over a grid (in memory).

    Attributes
    ----------
    grid : GridFile
        The grid file with its axes replaced by the LPV grid's (the table's axes).
    result : LpvSynResult
    syntheses : dict
        Per grid index, the frozen controller with its generalized plant and levels
        (what each point implements).
    rate_bound : float or None
        ``|dJ_l/dt|`` bound [kg m^2/s] the LMIs hold for; None: arbitrarily fast.
    basis : str
        The Lyapunov-matrix basis, for reports.
    notes : list of str
    timings : dict
    """

    grid: GridFile
    result: LpvSynResult
    syntheses: dict[tuple[int, ...], SynthesisResult]
    rate_bound: float | None
    basis: str
    notes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    def provenance(self) -> dict[str, str]:
        """The ``/provenance`` attributes the table gets."""
        r = self.result
        return {
            "velocity_synthesis": "rate-bounded gridded LPV (Wu et al. 1996); frozen controllers",
            "rate_bounded": json_text(
                {
                    "gamma": r.gamma,
                    "gamma_opt": r.gamma_opt,
                    "max_frozen_norm": r.max_frozen_norm,
                    "link_inertia_rate": self.rate_bound,
                    "basis": self.basis,
                    "solver": r.solver,
                    "status": r.status,
                    "lpv_grid": {n: list(map(float, v)) for n, v in self.grid.axes.items()},
                }
            ),
        }


def lpv_axes(grid: GridFile, points: int) -> dict[str, np.ndarray]:
    """``points`` evenly spaced values per scheduling axis over the grid file's range
    (the grid file's own values when it has at most that many).

    Raises
    ------
    GridFileError
        An axis other than ``link_inertia`` / ``stiffness``, or ``points < 2``.
    """
    if isinstance(points, bool) or not isinstance(points, int) or points < 2:
        raise GridFileError(f"--lpv-points must be an integer >= 2, got {points!r}")
    bad = [n for n in grid.parameter_names if n not in SCHEDULABLE]
    if bad:
        raise GridFileError(
            f"--method rate-bounded schedules on {' and '.join(SCHEDULABLE)} only; "
            f"the grid schedules {bad[0]!r}"
        )
    out = {}
    for n, v in grid.axes.items():
        v = np.asarray(v, float)
        out[n] = v.copy() if v.size <= points else np.linspace(v[0], v[-1], points)
    return out


def design_rate_bounded(
    grid: GridFile,
    *,
    points: int = DEFAULT_LPV_POINTS,
    rate_bound: float | None = None,
    backoff: float = RATE_BOUNDED_BACKOFF,
    progress: bool = True,
) -> RateBoundedDesign:
    """The rate-bounded LPV velocity controller of a grid file (module docstring).

    Parameters
    ----------
    grid : GridFile
    points : int
        Values per scheduling axis of the LPV grid.
    rate_bound : float, optional
        ``|dJ_l/dt|`` [kg m^2/s]; default the grid file's ``[workspace] link_inertia_rate``;
        ``math.inf`` (or no bound anywhere): constant Lyapunov matrices.
    backoff : float
    progress : bool
        Print what is being done.

    Raises
    ------
    LpvHinfError
        Bad grid or rate bound; the LMIs infeasible or unsolved.
    """
    say = print if progress else (lambda *a, **k: None)
    t0 = time.perf_counter()
    axes = lpv_axes(grid, points)
    if rate_bound is None:
        rb = grid.workspace.get("link_inertia_rate")
        rate_bound = float(rb) if rb is not None else math.inf
    if isinstance(rate_bound, bool) or not isinstance(rate_bound, (int, float)) or not rate_bound >= 0:
        raise LpvHinfError(f"the link-inertia rate bound must be >= 0 [kg m^2/s], got {rate_bound!r}")
    rate = float(rate_bound)
    notes: list[str] = []
    centre = {n: 0.5 * (float(v[0]) + float(v[-1])) for n, v in axes.items()}
    reference = grid.axis.with_(**centre)
    specs = grid.specs or specs_from_axis(reference)
    W = polytopic_weights(reference, specs, control_rolloff=CONTROL_ROLLOFF)
    plant, _ = gridded_velocity_plant(
        polytopic_plant(grid.axis, W),
        W.filter_frequency,
        axes,
        link_inertia=grid.axis.link_inertia,
        stiffness=grid.axis.stiffness,
    )
    schedules_inertia = "link_inertia" in axes and axes["link_inertia"].size > 1
    if math.isfinite(rate) and schedules_inertia:
        rates: Any = {"link_inertia": (-rate, rate)}
        basis = inverse_inertia_basis(centre["link_inertia"])
        basis_text = f"[1, {centre['link_inertia']:.6g}/link_inertia]"
        bound: float | None = rate
    else:
        rates, basis, basis_text, bound = None, constant_basis(), "[1] (constant)", None
        notes.append(
            "no link-inertia rate bound (grid file [workspace] link_inertia_rate or --rate-bound): "
            "constant Lyapunov matrices, the level holds for arbitrarily fast variation"
            if schedules_inertia
            else "link inertia not scheduled: constant Lyapunov matrices"
        )
    shape = plant.grid_shape
    say(
        f"rate-bounded LPV synthesis of {grid.name}: {' x '.join(map(str, shape))} LPV grid over "
        f"{', '.join(axes)}, {plant.nstates}-state plant (weights frozen at the centre), "
        + (f"|dJl/dt| <= {rate:.6g} kg m^2/s" if bound is not None else "no rate bound")
        + f", Lyapunov basis {basis_text}, {grid.solver} ...",
        flush=True,
    )
    try:
        res = lpv_synthesis(plant, 1, 1, rates, basis, solver=grid.solver, backoff=backoff, bound=None)
    except LpvHinfError as exc:
        raise LpvHinfError(f"rate-bounded LPV synthesis failed: {exc}") from None
    t1 = time.perf_counter()
    say(
        f"  gamma_opt = {res.gamma_opt:.4g}, gamma = {res.gamma:.4g}; frozen-point ||T_wz|| "
        f"{float(np.min(res.frozen_norms)):.4g} .. {res.max_frozen_norm:.4g} ({res.status}, {t1 - t0:.1f} s)",
        flush=True,
    )
    syntheses = {}
    for idx in np.ndindex(*shape):
        syntheses[idx] = SynthesisResult(
            controller=res.controller_at(idx),
            gamma_opt=float(res.gamma_opt),
            gamma=float(res.gamma),
            closed_loop_norm=float(res.frozen_norms[idx]),
            controller_kind="rate-bounded LPV, frozen (Wu 1996)",
            solver=res.solver,
            riccati_gamma=None,
            plant=plant.at(idx),
        )
    return RateBoundedDesign(
        grid=dataclasses.replace(grid, axes=axes),
        result=res,
        syntheses=syntheses,
        rate_bound=bound,
        basis=basis_text,
        notes=notes,
        timings={"synthesis": t1 - t0},
    )


def point_syntheses(design: RateBoundedDesign) -> dict[tuple[int, ...], dict[str, Any]]:
    """The per-point velocity feedbacks as jobs data for :func:`~lpv_hinf.workflow.family.run_family`."""
    return {idx: velocity_synthesis_dict(s) for idx, s in design.syntheses.items()}
