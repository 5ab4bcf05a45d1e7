"""Zeros, poles and gain of a SISO system, and back; a series of sections as state space.

Root by root, so slow and lightly damped roots stay exact where a polynomial would
blur them; used by the simplification, the discretization and the table I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import control
import numpy as np
import scipy.signal as sig
import slycot

from ..errors import LpvHinfError

__all__ = ["zpk", "from_zpk", "sections_ss", "series_matrices"]

#: ``(A, B, C, D)`` of a state-space model
Matrices = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def zpk(K: control.LTI) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain (``K = k prod(s - z) / prod(s - p)``) of a SISO system."""
    Kt = control.tf(K)
    num = np.trim_zeros(np.asarray(Kt.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(Kt.den[0][0], float), "f")
    if num.size == 0:
        return np.zeros(0), np.roots(den), 0.0
    return np.roots(num), np.roots(den), float(num[0] / den[0])


def from_zpk(z: np.ndarray, p: np.ndarray, k: float, dt: float | None = None) -> control.TransferFunction:
    """Transfer function from zeros, poles and gain (real coefficients)."""
    num = k * np.real(np.poly(z)) if len(z) else np.array([k])
    den = np.real(np.poly(p)) if len(p) else np.array([1.0])
    return control.tf(num, den) if dt is None else control.tf(num, den, dt)


def _leading_trimmed(c: np.ndarray) -> np.ndarray:
    """``c`` without its leading exact zeros (``[0.0]`` when all are zero), as python-control stores it."""
    nz = np.flatnonzero(c)
    return c[nz[0] :] if nz.size else np.zeros(1)


def _common_denominator(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arrays python-control hands to TD04AD for the SISO transfer function ``b / a``.

    ``TransferFunction._common_den`` of python-control 0.10 for one input and one
    output, step for step: leading zeros trimmed, zeros, poles and gain by
    scipy's ``tf2zpk``, poles with an imaginary part below ``2 sqrt(eps)`` made
    real, and both polynomials rebuilt from their roots with ``numpy.poly``.
    """
    num, den = _leading_trimmed(np.asarray(b, float)), _leading_trimmed(np.asarray(a, float))
    if not np.any(num):
        den = np.ones(1)
    eps = np.finfo(float).eps
    imag_tol = 2 * math.sqrt(eps)
    if np.abs(num).max() <= eps:
        z, p, k = np.array([], dtype=float), np.roots(den), 0.0
    else:
        z, p, k = sig.tf2zpk(num, den)
    poles = [c.real if abs(c.imag) < imag_tol else c for c in p]
    n = len(poles)
    den_out = np.zeros((1, n + 1))
    num_out = np.zeros((1, 1, n + 1))
    if not n:
        den_out[0, 0] = 1.0
        num_out[0, 0, 0] = k
    else:
        den_out[0, : n + 1] = np.poly(poles).real
        numpoly = k * np.atleast_1d(np.poly(list(z)))
        if len(numpoly) > n + 1:
            raise LpvHinfError("sections_ss: a section has more zeros than poles")
        num_out[0, 0, n + 1 - len(numpoly) : n + 1] = numpoly.real
    return num_out, den_out, np.array([n])


def _section_matrices(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of ``control.ss(control.tf(b, a))``: python-control's conversion (the
    common-denominator form handed to SLICOT TD04AD, a minimal realization) without the
    model objects and the ``minreal`` that ``control.ss`` computes and discards."""
    num, den, denorder = _common_denominator(b, a)
    n, A, B, C, D = slycot.td04ad("C", 1, 1, denorder, den, num, tol=0)
    return A[:n, :n], B[:n, :1], C[:1, :n], np.asarray(D, float).reshape(1, 1)


def series_matrices(first: Matrices, second: Matrices) -> Matrices:
    """``(A, B, C, D)`` of ``first`` followed by ``second`` (the output of ``first`` drives ``second``).

    The block formulas of python-control's ``control.series(first, second)`` (its
    ``StateSpace.__mul__``: states of ``first`` first), so the matrices are the same bit
    for bit, without building model objects.
    """
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    A = np.concatenate(
        (
            np.concatenate((A1, np.zeros((A1.shape[0], A2.shape[1]))), axis=1),
            np.concatenate((B2 @ C1, A2), axis=1),
        ),
        axis=0,
    )
    return A, np.concatenate((B1, B2 @ D1), axis=0), np.concatenate((D2 @ C1, C2), axis=1), D2 @ D1


def sections_ss(
    sections: Sequence[tuple[np.ndarray, np.ndarray]], dt: float = 0, *, gain: float | None = None
) -> control.StateSpace:
    """State space of a series of SISO sections ``(numerator, denominator)``, the first one first.

    The matrices are those of python-control's ``control.series`` of
    ``control.ss(control.tf(num, den, dt))`` over the sections (after a static
    ``gain`` when given), bit for bit (tests/test_discrete.py), built from the
    same conversion and the block formulas of its series connection with one
    model object at the end: a tenth of the time.

    Parameters
    ----------
    sections : sequence of (num, den)
        Polynomial coefficients, highest power first; each section proper.
    dt : float
        Sample time (0: continuous).
    gain : float, optional
        A static gain in front of the sections.
    """
    if gain is not None:
        A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[float(gain)]])
    else:
        A = B = C = D = None
    for num, den in sections:
        A2, B2, C2, D2 = _section_matrices(num, den)
        if A is None:
            A, B, C, D = A2, B2, C2, D2
            continue
        A, B, C, D = series_matrices((A, B, C, D), (A2, B2, C2, D2))
    if A is None:
        raise LpvHinfError("sections_ss: no section and no gain")
    return control.ss(A, B, C, D, dt)
