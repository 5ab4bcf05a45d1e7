"""One H-infinity synthesis as the design workflow uses it.

:func:`synthesize` takes a :class:`GeneralizedPlant`, removes its
uncontrollable / unobservable modes (the zero-preserving ``W_T* = 1/T*``
carries the plant zeros as poles, which the plant's own zeros make
uncontrollable), computes the certified optimum ``gamma_opt`` with the LMIs
(:func:`lpv_hinf.synthesis.lmi.hinfsyn_lmi`, Clarabel by default) and returns
a controller at ``gamma_used = (1 + backoff) gamma_opt``.

Which controller: H-infinity suboptimal controllers are not unique, and an
interior-point LMI solution is one arbitrary member of the set, which changes
with the solver and is not a continuous function of the plant data.  A gain
schedule needs a canonical choice that varies smoothly over the grid, so by
default (``controller="central"``) the controller is the *central*
(minimum-entropy) controller at ``gamma_used`` (Glover-Doyle formulas,
SLICOT SB10FD through Slycot), whenever the Riccati assumptions hold; the
LMI's own reconstruction is used otherwise (e.g. ``D12 = 0``) or on request
(``controller="lmi"``).  Either way the closed loop is re-checked by an
independent H-infinity norm, and the LMI optimum is compared with a checked
Riccati bisection (:func:`lpv_hinf.synthesis.riccati.hinfsyn_riccati`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import slycot

from ..errors import InfeasibleError, SolverError, SynthesisError
from ..lti.norms import hinf_norm, is_stable
from .genplant import GeneralizedPlant
from .lmi import hinfsyn_lmi, lmi_gamma
from .pole_region import PoleRegion
from .riccati import hinfsyn_riccati, riccati_violations
from .sdp import installed_solvers

__all__ = ["SynthesisResult", "synthesize", "minimal_plant"]


@dataclass
class SynthesisResult:
    controller: control.StateSpace
    gamma_opt: float
    gamma: float
    closed_loop_norm: float
    controller_kind: str
    solver: str
    riccati_gamma: float | None
    plant: control.StateSpace
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {
            "gamma_opt": self.gamma_opt,
            "gamma": self.gamma,
            "closed_loop_norm": self.closed_loop_norm,
            "controller": self.controller_kind,
            "solver": self.solver,
            "riccati_gamma": self.riccati_gamma,
            "generalized_plant_order": int(self.plant.nstates),
        }


def minimal_plant(P: control.StateSpace, *, tol: float = 1e-9) -> control.StateSpace:
    """Minimal realization of a generalized plant (uncontrollable/unobservable modes removed)."""
    return control.ss(control.minreal(control.ss(P), tol=tol, verbose=False))


def _central(P: control.StateSpace, gamma: float) -> control.StateSpace | None:
    A, B, C, D = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    try:
        AK, BK, CK, DK, _ = slycot.sb10fd(A.shape[0], B.shape[1], C.shape[0], 1, 1, gamma, A, B, C, D)
    except (slycot.exceptions.SlycotError, ValueError, ArithmeticError):
        return None
    return control.ss(AK, BK, CK, DK)


#: (solver, back-off, ladder) tried in turn for a region-constrained synthesis (measured on the
#: four-block velocity plants: Clarabel and CVXOPT each fail on some plants where the other
#: succeeds).  With ``ladder`` the call climbs the back-off ladder of :func:`hinfsyn_lmi` (a
#: larger back-off helps where the reconstruction near the optimum is singular; Clarabel's
#: solves take tenths of a second); without it the requested back-off and the optimum's own
#: solution only (an SCS solve of a position plant takes about 5 s).  The solvers are those
#: of :data:`lpv_hinf.synthesis.sdp.SOLVERS`.
REGION_ATTEMPTS: tuple[tuple[str, float, bool], ...] = (
    ("CLARABEL", 0.05, True),
    ("CVXOPT", 0.05, False),
    ("SCS", 0.05, False),
)


def _region_synthesis(P, gp, region, solver, backoff, info):
    """First verified region-constrained LMI controller over the solver/back-off attempts."""
    first = (solver, backoff, True)
    attempts = [first] + [a for a in REGION_ATTEMPTS if a[:2] != first[:2]]
    errors = []
    for sv, bo, ladder in attempts:
        if sv not in installed_solvers():
            continue
        try:
            res = hinfsyn_lmi(P, gp.ny, gp.nu, solver=sv, backoff=bo, pole_region=region, fallback=ladder)
        except (SynthesisError, InfeasibleError, SolverError) as exc:
            errors.append(f"{sv} at +{bo:.0%}: {exc}")
            continue
        info["region"] = {
            "solver": sv,
            "backoff": float(res.info.get("backoff_used", bo)),
            "failed_attempts": errors,
        }
        return res
    raise SynthesisError("no region-constrained controller: " + "; ".join(errors[-3:]))


def synthesize(
    gp: GeneralizedPlant,
    *,
    solver: str = "CLARABEL",
    backoff: float = 0.05,
    controller: str = "central",
    cross_check: bool = True,
    pole_region: PoleRegion | None = None,
) -> SynthesisResult:
    """H-infinity controller for a SISO generalized plant (one measurement, one control).

    Parameters
    ----------
    gp : GeneralizedPlant
    solver : str
        Conic solver of the LMIs.
    backoff : float
        ``gamma_used = (1 + backoff) gamma_opt``.
    controller : {"central", "lmi"}
    cross_check : bool
        Also run the checked Riccati bisection (when its assumptions hold)
        and report its gamma.
    pole_region : PoleRegion, optional
        Closed-loop pole region imposed by the LMIs (Chilali-Gahinet, a common
        Lyapunov matrix); the controller is then the LMI's own
        (``controller_kind = "lmi-region"``) and ``riccati_gamma`` is the
        *unconstrained* optimum, a lower bound of ``gamma_opt``.  The region
        SDP is numerically harder than the plain one, so it is tried with the
        solvers of :data:`REGION_ATTEMPTS` in turn until a verified controller
        results.

    Raises
    ------
    SynthesisError
        If no controller achieving the level could be produced.
    """
    if controller not in ("central", "lmi"):
        raise SynthesisError(f"controller must be 'central' or 'lmi', got {controller!r}")
    t0 = time.perf_counter()
    P = minimal_plant(gp.sys)
    timings = {"minreal": time.perf_counter() - t0}
    riccati_ok = not riccati_violations(P, gp.ny, gp.nu)
    use_lmi_controller = controller == "lmi" or not riccati_ok or pole_region is not None
    info: dict[str, Any] = {}
    if pole_region is not None:
        res = _region_synthesis(P, gp, pole_region, solver, backoff, info)
        timings["lmi"] = res.timings.get("total", math.nan)
        gamma_opt, gamma_used = res.gamma_opt, res.gamma
    elif use_lmi_controller:
        res = hinfsyn_lmi(P, gp.ny, gp.nu, solver=solver, backoff=backoff)
        timings["lmi"] = res.timings.get("total", math.nan)
        gamma_opt, gamma_used = res.gamma_opt, res.gamma
        info["lmi"] = {k: v for k, v in res.info.items() if k != "coordinates"}
    else:
        try:
            gamma_opt, tl = lmi_gamma(P, gp.ny, gp.nu, solver=solver)
            timings["lmi"] = tl["total"]
            info["gamma_method"] = "lmi"
        except (InfeasibleError, SolverError) as exc:
            # The conic solver could not solve this (ill-conditioned) instance;
            # the checked Riccati bisection still certifies the optimum.
            t1 = time.perf_counter()
            gamma_opt = hinfsyn_riccati(P, gp.ny, gp.nu, rtol=1e-6).gamma
            timings["riccati"] = time.perf_counter() - t1
            info["gamma_method"] = "riccati"
            info["lmi_failure"] = str(exc)
        gamma_used = gamma_opt * (1.0 + backoff)
    ric_gamma = None
    if cross_check and riccati_ok and info.get("gamma_method") != "riccati":
        t1 = time.perf_counter()
        try:
            ric_gamma = hinfsyn_riccati(P, gp.ny, gp.nu, rtol=1e-6).gamma
        except SynthesisError:
            ric_gamma = None
        timings["riccati"] = time.perf_counter() - t1
    if use_lmi_controller:
        K, kind, norm = (
            res.controller,
            ("lmi-region" if pole_region is not None else "lmi"),
            res.closed_loop_norm,
        )
    else:
        K, kind, norm = None, "central", math.inf
        Kc = _central(P, gamma_used)
        if Kc is not None:
            CL = P.lft(Kc, gp.nu, gp.ny)
            if is_stable(CL):
                norm = hinf_norm(CL)[0]
                K = Kc
        if K is None:
            raise SynthesisError(
                f"no central controller at gamma = {gamma_used:.6g} (LMI optimum {gamma_opt:.6g})"
            )
    if pole_region is not None and ric_gamma is not None and gamma_opt < ric_gamma * (1 - 1e-3):
        raise SynthesisError(
            f"region-constrained LMI optimum {gamma_opt:.6g} lies below the unconstrained Riccati optimum "
            f"{ric_gamma:.6g}: the SDP result is wrong"
        )
    if not math.isfinite(norm) or norm > gamma_used * (1 + 1e-3):
        raise SynthesisError(f"controller does not achieve gamma = {gamma_used:.6g} (norm {norm:.6g})")
    timings["total"] = time.perf_counter() - t0
    return SynthesisResult(
        controller=control.ss(K),
        gamma_opt=float(gamma_opt),
        gamma=float(gamma_used),
        closed_loop_norm=float(norm),
        controller_kind=kind,
        solver=str(solver).upper(),
        riccati_gamma=None if ric_gamma is None else float(ric_gamma),
        plant=P,
        timings=timings,
        info=info,
    )
