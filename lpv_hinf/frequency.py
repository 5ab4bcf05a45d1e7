"""Frequency response of a SISO state-space model on a whole frequency grid at once.

python-control evaluates ``sys(x)`` with one SLICOT TB05AD call per frequency;
on the 4000-point grids used for crossover and margins that was a tenth of a
grid point's time (docs/benchmarks.md, section 4).  Here the response is
``C (x I - A)^-1 B + D`` for every ``x`` at once: from the eigendecomposition of
``A`` when its eigenvectors are well conditioned, otherwise by one batched LU
solve (numpy) per block of frequencies.  Both agree with python-control to
rounding (tests/test_frequency.py).
"""

from __future__ import annotations

import control
import numpy as np

__all__ = ["freqresp"]

_EIG_COND_LIMIT = 1e8
_BLOCK = 1024  # frequencies per batched solve (bounds the temporary to BLOCK * n^2)


def freqresp(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    """SISO frequency response at the angular frequencies ``w`` [rad/s].

    Parameters
    ----------
    sys : LTI
        Continuous or discrete SISO system (a discrete one is evaluated at
        ``z = exp(j w dt)``).
    w : ndarray
        Frequencies [rad/s].

    Returns
    -------
    ndarray of complex, shape ``w.shape``
    """
    s = control.ss(sys)
    w = np.asarray(w, float)
    x = np.exp(1j * w * float(s.dt)) if s.isdtime(strict=True) else 1j * w
    A, B, C, D = (np.asarray(m, float) for m in (s.A, s.B, s.C, s.D))
    d = complex(D.reshape(()))
    n = A.shape[0]
    if n == 0:
        return np.full(w.shape, d)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) <= _EIG_COND_LIMIT:
        cv = (C @ V).reshape(-1)
        vb = np.linalg.solve(V, B).reshape(-1)
        return ((cv * vb)[None, :] @ (1.0 / (x.reshape(-1)[None, :] - lam[:, None]))).reshape(w.shape) + d
    # defective or nearly defective A: solve (x I - A) v = B for all x, block by block
    xf = x.reshape(-1)
    out = np.empty(xf.size, complex)
    eye = np.eye(n)
    b = B.astype(complex)
    for k in range(0, xf.size, _BLOCK):
        xs = xf[k : k + _BLOCK]
        M = xs[:, None, None] * eye[None] - A[None]
        v = np.linalg.solve(M, np.broadcast_to(b, (xs.size, n, 1)))
        out[k : k + _BLOCK] = (C @ v).reshape(-1) + d
    return out.reshape(w.shape)
