"""Independent system norms.

Every gamma the synthesis reports is re-checked here, with code that shares
nothing with the synthesis: the peak gain comes from SLICOT AB13DD (through
Slycot), and :func:`hinf_level_certified` confirms it with a Hamiltonian /
symplectic eigenvalue test at a given level (Boyd-Balakrishnan-Bruinsma-Steinbuch),
never with a frequency grid, which misses lightly damped peaks.
"""

from __future__ import annotations

import math

import control
import numpy as np
import scipy.linalg as la
import slycot

from ..errors import LpvHinfError

__all__ = ["hinf_norm", "hinf_level_certified", "is_stable", "spectral_abscissa"]


def _abcd(sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(sys, control.StateSpace):
        sys = control.ss(sys)
    return (
        np.asarray(sys.A, float),
        np.asarray(sys.B, float),
        np.asarray(sys.C, float),
        np.asarray(sys.D, float),
    )


def spectral_abscissa(sys: control.StateSpace) -> float:
    """Largest real part (continuous) or largest modulus (discrete) of the poles."""
    A = _abcd(sys)[0]
    if A.size == 0:
        return -math.inf if not sys.isdtime(strict=True) else 0.0
    ev = np.linalg.eigvals(A)
    return float(np.max(np.abs(ev))) if sys.isdtime(strict=True) else float(np.max(ev.real))


def is_stable(sys: control.StateSpace, *, margin: float = 0.0) -> bool:
    """True when every pole lies strictly inside the stability region.

    ``margin`` tightens the test: Re(p) < -margin (continuous) or
    |p| < 1 - margin (discrete).
    """
    a = spectral_abscissa(sys)
    return a < 1.0 - margin if sys.isdtime(strict=True) else a < -margin


def hinf_norm(sys: control.StateSpace, *, tol: float = 1e-10) -> tuple[float, float]:
    """H-infinity norm and peak frequency by SLICOT AB13DD.

    Parameters
    ----------
    sys : control.StateSpace
        Stable continuous- or discrete-time system.
    tol : float
        Relative accuracy requested from AB13DD.

    Returns
    -------
    norm : float
        Peak of the largest singular value over frequency (``inf`` if unstable).
    fpeak : float
        Frequency of the peak in rad/s (for discrete systems, rad/s using the
        sample time).
    """
    A, B, C, D = _abcd(sys)
    if not (
        np.all(np.isfinite(A))
        and np.all(np.isfinite(B))
        and np.all(np.isfinite(C))
        and np.all(np.isfinite(D))
    ):
        raise LpvHinfError("hinf_norm: system matrices contain NaN or inf")
    if not is_stable(sys):
        return math.inf, math.nan
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0, 0.0
    dico = "D" if sys.isdtime(strict=True) else "C"
    gpeak, fpeak = slycot.ab13dd(dico, "I", "S", "D", n, m, p, A, np.eye(n), B, C, D, tol=tol)
    if sys.isdtime(strict=True):
        fpeak = float(fpeak) / float(sys.dt)
    return float(gpeak), float(fpeak)


def hinf_level_certified(sys: control.StateSpace, level: float, *, rtol: float = 1e-8) -> bool:
    """True when ``||sys||_inf < level`` by a Hamiltonian eigenvalue test.

    For a stable continuous system with ``sigma_max(D) < level`` the norm is
    below ``level`` exactly when the Hamiltonian matrix of the bounded-real
    lemma has no purely imaginary eigenvalue (Boyd, Balakrishnan & Kabamba 1989).
    Discrete systems are mapped to continuous time by the bilinear transform,
    which preserves the H-infinity norm.
    """
    if level <= 0:
        return False
    if not is_stable(sys):
        return False
    A, B, C, D = _abcd(sys)
    if sys.isdtime(strict=True):
        # Bilinear map z = (1+s)/(1-s): norm-preserving, stable -> stable.
        n = A.shape[0]
        I = np.eye(n)
        M = la.solve(I + A, np.eye(n))
        Ac = (A - I) @ M
        Bc = math.sqrt(2.0) * M @ B
        Cc = math.sqrt(2.0) * C @ M
        Dc = D - C @ M @ B
        A, B, C, D = Ac, Bc, Cc, Dc
    if D.size and np.linalg.norm(D, 2) >= level:
        return False
    n = A.shape[0]
    if n == 0:
        return True
    g = level
    R = g * g * np.eye(D.shape[1]) - D.T @ D
    Ri = la.solve(R, np.eye(R.shape[0]), assume_a="pos")
    H = np.block(
        [
            [A + B @ Ri @ D.T @ C, B @ Ri @ B.T],
            [-C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C, -(A + B @ Ri @ D.T @ C).T],
        ]
    )
    ev = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(ev))))
    return not np.any(np.abs(ev.real) <= rtol * scale)
