"""Coordinate changes that condition an H-infinity problem before the LMI.

Three changes, none of which alters the closed-loop H-infinity norm:

* frequency scaling ``s = w0 * s~`` (the norm is invariant under it);
* a diagonal state similarity that balances ``[A B; C 0]`` (SLICOT TB01ID);
* unit scaling of the control and measurement channels (the controller
  absorbs it).

After a first solve, :func:`balancing_transform` builds the state coordinates
in which the LMI variables ``R`` and ``S`` are equal and diagonal, which keeps
the reconstruction well conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import slycot

__all__ = ["PlantScaling", "scale_plant", "balancing_transform", "unscale_controller"]


@dataclass(frozen=True)
class PlantScaling:
    """The coordinate change applied to a plant (see :func:`scale_plant`).

    ``x = T x~`` (states), ``s = w0 s~`` (frequency), ``u = du * u~`` and
    ``y~ = dy * y`` (controls and measurements; diagonal).
    """

    w0: float
    T: np.ndarray
    Tinv: np.ndarray
    du: np.ndarray
    dy: np.ndarray


def _freq_scale(A: np.ndarray) -> float:
    ev = np.abs(np.linalg.eigvals(A)) if A.size else np.array([1.0])
    ev = ev[ev > 1e-12 * max(1.0, float(ev.max(initial=1.0)))]
    if ev.size == 0:
        return 1.0
    return float(np.exp(np.median(np.log(ev))))


def scale_plant(
    M: dict[str, np.ndarray],
    *,
    T: np.ndarray | None = None,
    w0: float | None = None,
    balance: bool = True,
) -> tuple[dict[str, np.ndarray], PlantScaling]:
    """Scale a partitioned plant (see :func:`lpv_hinf.synthesis.genplant.partition`).

    Parameters
    ----------
    M : dict
        ``A, B1, B2, C1, C2, D11, D12, D21`` (``D22`` must already be zero).
    T : ndarray, optional
        State transformation to use instead of TB01ID balancing (e.g. one
        found by :func:`balancing_transform` at a neighbouring grid point).
    w0 : float, optional
        Frequency scale; default: geometric mean of the extreme pole moduli.
    balance : bool
        Apply TB01ID diagonal balancing when ``T`` is not given.

    Returns
    -------
    scaled : dict
        Matrices of the scaled plant.
    scaling : PlantScaling
        What was applied, for :func:`unscale_controller`.
    """
    A = M["A"]
    n = A.shape[0]
    if w0 is None:
        w0 = _freq_scale(A)
    sw = 1.0 / np.sqrt(w0)
    A1 = A / w0
    B1, B2 = M["B1"] * sw, M["B2"] * sw
    C1, C2 = M["C1"] * sw, M["C2"] * sw
    if T is None:
        if balance and n > 0:
            Bf = np.hstack([B1, B2])
            Cf = np.vstack([C1, C2])
            _, _, _, _, d = slycot.tb01id(
                n, Bf.shape[1], Cf.shape[0], 10.0, A1.copy(), Bf.copy(), Cf.copy(), job="A"
            )
            T = np.diag(d)
            Tinv = np.diag(1.0 / d)
        else:
            T = np.eye(n)
            Tinv = np.eye(n)
    else:
        Tinv = la.inv(T)
    A1 = Tinv @ A1 @ T
    B1, B2 = Tinv @ B1, Tinv @ B2
    C1, C2 = C1 @ T, C2 @ T
    # Unit scaling of u and y channels (columns of B2/D12, rows of C2/D21).
    du = 1.0 / np.maximum(np.sqrt(np.sum(B2**2, 0) + np.sum(M["D12"] ** 2, 0)), 1e-300)
    dy = 1.0 / np.maximum(np.sqrt(np.sum(C2**2, 1) + np.sum(M["D21"] ** 2, 1)), 1e-300)
    B2 = B2 * du[None, :]
    D12 = M["D12"] * du[None, :]
    C2 = dy[:, None] * C2
    D21 = dy[:, None] * M["D21"]
    out = {"A": A1, "B1": B1, "B2": B2, "C1": C1, "C2": C2, "D11": M["D11"], "D12": D12, "D21": D21}
    return out, PlantScaling(w0=float(w0), T=T, Tinv=Tinv, du=du, dy=dy)


def balancing_transform(R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """State transformation ``T`` making ``T^-1 R T^-T = T^T S T = diag(sigma)``.

    ``R`` and ``S`` are the (positive definite) LMI variables; in the new
    coordinates both equal the same diagonal matrix, the best-conditioned
    pair for the reconstruction of the controller.
    """
    R = 0.5 * (R + R.T)
    S = 0.5 * (S + S.T)
    Lr = la.cholesky(R, lower=True)
    W = Lr.T @ S @ Lr
    sig2, U = la.eigh(0.5 * (W + W.T))
    sig = np.sqrt(np.maximum(sig2, 1e-300))
    return Lr @ U @ np.diag(sig**-0.5)


def unscale_controller(
    AK: np.ndarray, BK: np.ndarray, CK: np.ndarray, DK: np.ndarray, sc: PlantScaling
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Map a controller of the scaled plant back to the original coordinates."""
    sq = np.sqrt(sc.w0)
    AK = AK * sc.w0
    BK = BK * sq
    CK = CK * sq
    BK = BK * sc.dy[None, :]
    DK = DK * sc.dy[None, :]
    CK = sc.du[:, None] * CK
    DK = sc.du[:, None] * DK
    return AK, BK, CK, DK
