"""Zeros, poles and gain of a SISO system, and back (a basic LTI tool).

Root by root, so slow and lightly damped roots stay exact where a polynomial would
blur them; used by the simplification, the discretization and the table I/O.
"""

from __future__ import annotations

import control
import numpy as np

__all__ = ["zpk", "from_zpk"]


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
