"""Riccati (Glover-Doyle) H-infinity synthesis through SLICOT, as a cross-check.

``control.hinfsyn``'s reported gamma is not trusted here (python-control 0.10.2
misreports it on the paper's axis); instead the SLICOT routines are called
directly and every candidate controller is checked by the closed-loop norm:

* :func:`hinfsyn_riccati` bisects on gamma with SB10FD (suboptimal central
  controller at a given level), accepting a level only when the controller
  stabilises the plant and the independently computed closed-loop norm is
  below it;
* :func:`hinfsyn_sb10ad` calls SB10AD's own gamma iteration once.

The Riccati method needs ``D12`` of full column rank, ``D21`` of full row rank
and no invariant zeros on the imaginary axis; on a mixed-sensitivity plant
with ``D12 = 0`` add a small control weight before calling it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import slycot

from ..errors import InfeasibleError, SynthesisError
from ..lti.norms import hinf_norm, is_stable
from .genplant import partition

__all__ = ["RiccatiResult", "hinfsyn_riccati", "hinfsyn_sb10ad", "riccati_violations"]


@dataclass
class RiccatiResult:
    """Result of a Riccati synthesis (same fields as the LMI result where they apply)."""

    controller: control.StateSpace
    gamma: float
    closed_loop: control.StateSpace
    closed_loop_norm: float
    solve_time: float
    info: dict[str, Any] = field(default_factory=dict)


def riccati_violations(P: control.StateSpace, nmeas: int, ncon: int) -> list[str]:
    """The Riccati-method assumptions the plant violates, one sentence each (empty: none).

    SLICOT SB10FD needs ``D12`` of full column rank and ``D21`` of full row rank."""
    M = partition(control.ss(P), nmeas, ncon)
    problems = []
    if np.linalg.matrix_rank(M["D12"]) < ncon:
        problems.append("D12 does not have full column rank (add a control weight)")
    if np.linalg.matrix_rank(M["D21"]) < nmeas:
        problems.append("D21 does not have full row rank (add measurement noise)")
    return problems


def _sb10fd(P: control.StateSpace, nmeas: int, ncon: int, gamma: float) -> control.StateSpace | None:
    A, B, C, D = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    try:
        AK, BK, CK, DK, _ = slycot.sb10fd(n, m, p, ncon, nmeas, gamma, A, B, C, D)
    except (slycot.exceptions.SlycotError, ValueError, ArithmeticError):
        return None
    return control.ss(AK, BK, CK, DK)


def _accept(P: control.StateSpace, K: control.StateSpace | None, nmeas: int, ncon: int, gamma: float):
    if K is None:
        return None
    CL = P.lft(K, ncon, nmeas)
    if not is_stable(CL):
        return None
    norm, _ = hinf_norm(CL)
    if not norm <= gamma * (1.0 + 1e-9):
        return None
    return CL, norm


def hinfsyn_riccati(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    gamma_max: float | None = None,
    rtol: float = 1e-6,
    max_iter: int = 200,
) -> RiccatiResult:
    """Smallest gamma (to ``rtol``) at which SB10FD returns a checked controller.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant (measurements and controls last).
    nmeas, ncon : int
    gamma_max : float, optional
        Initial upper level; doubled until a controller is accepted.
    rtol : float
        Relative width of the final bisection bracket.

    Returns
    -------
    RiccatiResult
        ``gamma`` is the smallest accepted level; the controller achieves
        ``closed_loop_norm <= gamma``.
    """
    P = control.ss(P)
    bad = riccati_violations(P, nmeas, ncon)
    if bad:
        raise SynthesisError("Riccati synthesis not applicable: " + "; ".join(bad))
    t0 = time.perf_counter()
    hi = gamma_max or 1.0
    best = None
    for _ in range(60):
        K = _sb10fd(P, nmeas, ncon, hi)
        acc = _accept(P, K, nmeas, ncon, hi)
        if acc is not None:
            best = (hi, K, *acc)
            break
        hi *= 2.0
    if best is None:
        raise InfeasibleError(f"SB10FD found no stabilising controller up to gamma = {hi:.3g}")
    lo = 0.0
    it = 0
    while hi - lo > rtol * hi and it < max_iter:
        it += 1
        mid = 0.5 * (lo + hi) if lo > 0 else hi / 2.0
        K = _sb10fd(P, nmeas, ncon, mid)
        acc = _accept(P, K, nmeas, ncon, mid)
        if acc is not None:
            hi = mid
            best = (mid, K, *acc)
        else:
            lo = mid
    g, K, CL, norm = best
    return RiccatiResult(
        controller=K,
        gamma=float(g),
        closed_loop=CL,
        closed_loop_norm=float(norm),
        solve_time=time.perf_counter() - t0,
        info={"iterations": it, "lower_bound": lo},
    )


def hinfsyn_sb10ad(
    P: control.StateSpace, nmeas: int, ncon: int, *, gamma0: float = 1e3, gtol: float = 0.0
) -> RiccatiResult:
    """SB10AD's own gamma iteration (one call), with the result checked.

    The returned ``gamma`` is SB10AD's estimate; ``closed_loop_norm`` is the
    independently computed norm of the closed loop it returns.
    """
    P = control.ss(P)
    bad = riccati_violations(P, nmeas, ncon)
    if bad:
        raise SynthesisError("Riccati synthesis not applicable: " + "; ".join(bad))
    A, B, C, D = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    t0 = time.perf_counter()
    try:
        out = slycot.sb10ad(n, m, p, ncon, nmeas, gamma0, A, B, C, D, job=1, gtol=gtol)
    except (slycot.exceptions.SlycotError, ValueError, ArithmeticError) as exc:
        raise InfeasibleError(f"SB10AD failed: {exc}") from None
    dt = time.perf_counter() - t0
    g = float(out[0])
    K = control.ss(out[1], out[2], out[3], out[4])
    CL = P.lft(K, ncon, nmeas)
    norm = hinf_norm(CL)[0] if is_stable(CL) else math.inf
    return RiccatiResult(controller=K, gamma=g, closed_loop=CL, closed_loop_norm=float(norm), solve_time=dt)
