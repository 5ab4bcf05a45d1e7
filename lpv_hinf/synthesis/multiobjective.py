"""H-infinity synthesis with closed-loop pole-region constraints, by LMIs.

Linearizing change of variables of Scherer, Gahinet & Chilali (1997): with
the Lyapunov pair ``X, Y`` and ``Theta^ = [A^ B^; C^ D^]`` the closed-loop
matrices become affine,

    A(v) = [[A Y + B2 C^, A + B2 D^ C2], [A^, X A + B^ C2]]
    B(v) = [[B1 + B2 D^ D21], [X B1 + B^ D21]]
    C(v) = [C1 Y + D12 C^, C1 + D12 D^ C2],   D(v) = D11 + D12 D^ D21

and both the bounded-real LMI and the LMI-region constraints of Chilali &
Gahinet (1996) are affine in ``(X, Y, Theta^, gamma)``.  One SDP returns the
smallest ``gamma`` for which a controller with all closed-loop poles in the
region exists *with a common Lyapunov matrix* (an upper bound on the true
constrained optimum), and the controller itself.

The problem is compiled once per size and region structure (cvxpy
Parameters; products of two data matrices enter as Kronecker-product
parameters so that the problem stays DPP) and re-solved for every plant.

References
----------
C. Scherer, P. Gahinet, M. Chilali, "Multiobjective output-feedback control
via LMI optimization", IEEE TAC 42(7) (1997) 896-911.
M. Chilali, P. Gahinet, IEEE TAC 41(3) (1996) 358-367.
"""

from __future__ import annotations

import math
from typing import Any

import cvxpy as cp
import numpy as np

from ..errors import InfeasibleError
from .pole_region import PoleRegion
from .sdp import solved

__all__ = ["solve_multiobjective"]


class _CovProblem:
    def __init__(
        self, n: int, nw: int, nz: int, nu: int, ny: int, region: PoleRegion, fixed_gamma: bool
    ) -> None:
        self.dims = (n, nw, nz, nu, ny)
        P = cp.Parameter
        self.A = P((n, n))
        self.B1 = P((n, nw))
        self.B2 = P((n, nu))
        self.C1 = P((nz, n))
        self.C2 = P((ny, n))
        self.D11 = P((nz, nw))
        self.D12 = P((nz, nu))
        self.D21 = P((ny, nw))
        m = nu * ny
        self.kBC = P((n * n, m))
        self.kBD = P((n * nw, m))
        self.kEC = P((nz * n, m))
        self.kED = P((nz * nw, m))
        self.eps = P(nonneg=True)
        self.X = cp.Variable((n, n), symmetric=True)
        self.Y = cp.Variable((n, n), symmetric=True)
        self.Ah = cp.Variable((n, n))
        self.Bh = cp.Variable((n, ny))
        self.Ch = cp.Variable((nu, n))
        self.Dh = cp.Variable((nu, ny))
        if fixed_gamma:
            self.gamma = P(nonneg=True)
        else:
            self.gamma = cp.Variable()
        X, Y, Ah, Bh, Ch, Dh = self.X, self.Y, self.Ah, self.Bh, self.Ch, self.Dh
        vD = cp.vec(Dh, order="F")

        def r(k, shape):
            return cp.reshape(k @ vD, shape, order="F")

        BDC, BDD = r(self.kBC, (n, n)), r(self.kBD, (n, nw))
        EDC, EDD = r(self.kEC, (nz, n)), r(self.kED, (nz, nw))
        Av = cp.bmat([[self.A @ Y + self.B2 @ Ch, self.A + BDC], [Ah, X @ self.A + Bh @ self.C2]])
        Bv = cp.bmat([[self.B1 + BDD], [X @ self.B1 + Bh @ self.D21]])
        Cv = cp.bmat([[self.C1 @ Y + self.D12 @ Ch, self.C1 + EDC]])
        Dv = self.D11 + EDD
        g = self.gamma
        H = cp.bmat(
            [
                [Av + Av.T, Bv, Cv.T],
                [Bv.T, -g * np.eye(nw), Dv.T],
                [Cv, Dv, -g * np.eye(nz)],
            ]
        )
        I = np.eye(n)
        Xv = cp.bmat([[Y, I], [I, X]])
        e = self.eps
        cons = [H << -e * np.eye(2 * n + nw + nz), Xv >> e * np.eye(2 * n)]
        if region.min_damping is not None:
            th = math.acos(region.min_damping)
            s, c = math.sin(th), math.cos(th)
            cons.append(
                cp.bmat([[s * (Av + Av.T), c * (Av - Av.T)], [c * (Av.T - Av), s * (Av + Av.T)]])
                << -e * np.eye(4 * n)
            )
        if region.max_frequency is not None:
            self.radius = P(nonneg=True)
            cons.append(cp.bmat([[-self.radius * Xv, Av], [Av.T, -self.radius * Xv]]) << -e * np.eye(4 * n))
        if region.min_decay is not None:
            self.decay = P(nonneg=True)
            cons.append(Av + Av.T + 2 * self.decay * Xv << -e * np.eye(2 * n))
        if fixed_gamma:
            # Well-conditioned solution at a backed-off level: smallest
            # controller variables (keeps the controller's gains and poles moderate).
            self.t = cp.Variable()
            Th = cp.bmat([[Ah, Bh], [Ch, Dh]])
            cons.append(cp.bmat([[self.t * np.eye(n + nu), Th], [Th.T, self.t * np.eye(n + ny)]]) >> 0)
            obj = cp.Minimize(self.t)
        else:
            obj = cp.Minimize(g)
        self.problem = cp.Problem(obj, cons)


_CACHE: dict[tuple, _CovProblem] = {}


def _problem(dims: tuple[int, ...], region: PoleRegion, fixed: bool) -> _CovProblem:
    key = (dims, region.key(), region.min_damping, fixed)
    if key not in _CACHE:
        _CACHE[key] = _CovProblem(*dims, region, fixed)
    return _CACHE[key]


def solve_multiobjective(
    M: dict[str, np.ndarray],
    region: PoleRegion,
    *,
    w0: float,
    solver: str,
    options: dict[str, Any],
    eps: float,
    gamma_level: float | None = None,
    solve_fn,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, float]:
    """Solve the region-constrained H-infinity SDP on a scaled plant.

    Parameters
    ----------
    M : dict
        Scaled plant matrices (``A, B1, B2, C1, C2, D11, D12, D21``); the
        frequency scale ``w0`` is used to scale the region.
    gamma_level : float, optional
        If given, ``gamma`` is fixed to it and the smallest controller
        variables are sought (back-off solve).

    Returns
    -------
    gamma, R(=Y), S(=X), Theta_hat, solve_time
    """
    A = M["A"]
    n, nw, nz = A.shape[0], M["B1"].shape[1], M["C1"].shape[0]
    nu, ny = M["B2"].shape[1], M["C2"].shape[0]
    fixed = gamma_level is not None
    p = _problem((n, nw, nz, nu, ny), region, fixed)
    for k in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21"):
        getattr(p, k).value = M[k]
    p.kBC.value = np.kron(M["C2"].T, M["B2"])
    p.kBD.value = np.kron(M["D21"].T, M["B2"])
    p.kEC.value = np.kron(M["C2"].T, M["D12"])
    p.kED.value = np.kron(M["D21"].T, M["D12"])
    p.eps.value = eps
    if region.max_frequency is not None:
        p.radius.value = region.max_frequency / w0
    if region.min_decay is not None:
        p.decay.value = region.min_decay / w0
    if fixed:
        p.gamma.value = gamma_level
    t = solve_fn(p.problem, solver, options)
    if not solved(p.problem) or p.X.value is None:
        raise InfeasibleError(f"region-constrained H-infinity LMIs infeasible ({solver}: {p.problem.status})")
    Th = np.block([[p.Ah.value, p.Bh.value], [p.Ch.value, p.Dh.value]])
    g = float(gamma_level if fixed else p.gamma.value)
    return g, p.Y.value, p.X.value, Th, t
