"""Frequency response of a state-space model on a whole frequency grid at once.

python-control evaluates ``sys(x)`` with one SLICOT TB05AD call per frequency;
on the 4000-point grids used for crossover and margins that was a tenth of a
grid point's time (docs/benchmarks.md, section 4).  Here the response is
``C (x I - A)^-1 B + D`` for every ``x`` at once, from a decomposition of ``A``
computed once (:class:`ResponseEvaluator`):

* the eigendecomposition ``A = V diag(lambda) V^-1`` when the eigenvectors are
  well conditioned: one matrix product per block of frequencies;
* otherwise (defective or nearly defective ``A``, e.g. the repeated poles at
  ``z = 0`` of a discrete loop) the complex Schur form ``A = Z T Z^H``: the
  triangular systems ``(x I - T) v = Z^H B`` are solved by back substitution
  for all frequencies together, a backward-stable solve of the same quality as
  an LU factorization per frequency.

Both agree with python-control to rounding on well-conditioned systems
(tests/test_frequency.py).  Neither is trusted where digits matter on an
ill-conditioned loop: :meth:`ResponseEvaluator.exact` solves with the original
matrices (one LU per point), and the peak-gain sweep and the margins use it for
the values they report (the fast path only locates the peaks and crossings).
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as la

__all__ = ["freqresp", "ResponseEvaluator", "lu_response"]

_EIG_COND_LIMIT = 1e8
_BLOCK = 2048  # frequencies per batch (bounds the temporaries to BLOCK * n * max(p, m))


class ResponseEvaluator:
    """``G(x) = C (x I - A)^-1 B + D`` for batches of complex ``x``, ``A`` decomposed once.

    Parameters
    ----------
    A, B, C, D : ndarray
        Real state-space matrices (any numbers of inputs and outputs).

    Attributes
    ----------
    poles : ndarray of complex
        Eigenvalues of ``A``.
    modal : bool
        True when the eigendecomposition is used, False for the Schur form.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> None:
        A, B, C, D = (np.asarray(M, float) for M in (A, B, C, D))
        self.n = A.shape[0]
        self._A, self._B, self._C = A, B.astype(complex), C
        self.D = D.astype(complex)
        self.shape = D.shape
        if self.n == 0:
            self.poles = np.zeros(0, complex)
            self.modal = True
            return
        lam, V = np.linalg.eig(A)
        self.modal = bool(np.linalg.cond(V) <= _EIG_COND_LIMIT)
        if self.modal:
            self.poles = lam
            self._cv = C @ V
            self._vb = np.linalg.solve(V, B)
        else:
            T, Z = la.schur(A, output="complex")
            self.poles = np.diag(T).copy()
            self._T = T
            self._zb = Z.conj().T @ B
            self._cz = C @ Z

    def exact(self, x: np.ndarray) -> np.ndarray:
        """Responses by one LU solve per point with the original matrices (:func:`lu_response`)."""
        return lu_response(self._A, self._B, self._C, self.D, x)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Responses at the complex points ``x`` (flattened): shape ``(x.size, p, m)``."""
        x = np.asarray(x, complex).reshape(-1)
        out = np.empty((x.size,) + self.shape, complex)
        for k in range(0, x.size, _BLOCK):
            out[k : k + _BLOCK] = self._block(x[k : k + _BLOCK])
        return out

    def _block(self, x: np.ndarray) -> np.ndarray:
        if self.n == 0:
            return np.broadcast_to(self.D, (x.size,) + self.shape)
        if self.modal:
            r = 1.0 / (x[:, None] - self.poles[None, :])  # (w, n)
            if self.shape[1] == 1:  # one input: a single matrix product
                return ((r * self._vb[:, 0]) @ self._cv.T)[:, :, None] + self.D
            return np.einsum("pi,wi,im->wpm", self._cv, r, self._vb) + self.D
        # Schur form: back substitution of (x I - T) v = Z^H B, all x at once
        n, T, m = self.n, self._T, self.shape[1]
        v = np.empty((n, x.size * m), complex)  # row i: v_i at every (x, input)
        d = np.repeat(x, m)
        zb = np.tile(self._zb, (1, x.size))  # (n, x.size * m), input fastest
        for i in range(n - 1, -1, -1):
            v[i] = (zb[i] + T[i, i + 1 :] @ v[i + 1 :]) / (d - T[i, i])
        return (self._cz @ v).reshape(self.shape[0], x.size, m).transpose(1, 0, 2) + self.D


def lu_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``C (x I - A)^-1 B + D`` by one LU solve of ``(x I - A) v = B`` per point: shape ``(x.size, p, m)``.

    Slower than :class:`ResponseEvaluator` (``n^3`` per point), but its errors
    are those of the data: an orthogonal or modal transformation of a closed
    loop with clustered, nearly cancelling poles (a discrete loop near
    ``z = 1``) or with a pole a million times faster than the others can lose
    five digits that this solve keeps.
    """
    A, C = np.asarray(A, float), np.asarray(C, float)
    B, D = np.asarray(B).astype(complex), np.asarray(D).astype(complex)
    x = np.asarray(x, complex).reshape(-1)
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D, (x.size,) + D.shape).copy()
    out = np.empty((x.size,) + D.shape, complex)
    eye = np.eye(n)
    for k in range(0, x.size, _BLOCK // 4):
        xs = x[k : k + _BLOCK // 4]
        M = xs[:, None, None] * eye[None] - A[None]
        v = np.linalg.solve(M, np.broadcast_to(B, (xs.size,) + B.shape))
        out[k : k + xs.size] = C @ v + D
    return out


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

    Notes
    -----
    From the eigendecomposition when its eigenvectors are well conditioned,
    otherwise one LU solve per frequency (:meth:`ResponseEvaluator.exact`).
    """
    s = sys if isinstance(sys, control.StateSpace) else control.ss(sys)
    w = np.asarray(w, float)
    x = np.exp(1j * w * float(s.dt)) if s.isdtime(strict=True) else 1j * w
    ev = ResponseEvaluator(s.A, s.B, s.C, s.D)
    h = ev(x) if ev.modal else ev.exact(x)  # ill-conditioned eigenvectors: LU, not the Schur form
    return h[:, 0, 0].reshape(w.shape)
