"""H-infinity output-feedback synthesis by linear matrix inequalities.

Formulation of Gahinet & Apkarian (1994): for the plant

    dx = A x + B1 w + B2 u,   z = C1 x + D11 w + D12 u,   y = C2 x + D21 w

a controller of the plant's order with ``||T_wz||_inf < gamma`` exists iff there
are symmetric ``R, S`` with

    [N_R 0; 0 I]' [A R + R A', R C1', B1; C1 R, -g I, D11; B1', D11', -g I] [N_R 0; 0 I] < 0
    [N_S 0; 0 I]' [A' S + S A, S B1, C1'; B1' S, -g I, D11'; C1, D11, -g I] [N_S 0; 0 I] < 0
    [R I; I S] >= 0

where ``N_R`` and ``N_S`` span the null spaces of ``[B2' D12']`` and ``[C2 D21]``.
No rank condition on ``D12``/``D21`` is needed (unlike the Riccati method).
The controller is then reconstructed from the closed-loop Lyapunov matrix
built from ``R`` and ``S``: the bounded-real-lemma LMI is affine in the
controller matrices once that matrix is fixed, and is solved either in closed
form (:func:`_explicit_thetas`, no second SDP) or as an SDP that minimises the
controller's matrix norm.  At the optimum the LMIs are singular, so by default
the controller is built 1 % above it, from the most centred ``(R, S)``, and
every candidate is checked by an independent closed-loop norm; a failed
candidate moves :func:`hinfsyn_lmi` up a ladder of back-offs
(:data:`BACKOFF_LADDER`).

Every LMI is written as ``vec(M) = Phi @ vec(X) + ...`` with the data in cvxpy
Parameters, so the problems are compiled once per size and re-solved for
every plant of that size (a grid of designs).

References
----------
P. Gahinet, P. Apkarian, "A linear matrix inequality approach to H-infinity
control", Int. J. Robust Nonlinear Control 4 (1994) 421-448.

T. Iwasaki, R. E. Skelton, "All controllers for the general H-infinity control
problem: LMI existence conditions and state space formulas", Automatica 30(8)
(1994) 1307-1317.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as la

from ..errors import InfeasibleError, SolverError, SynthesisError
from ..lti.norms import hinf_norm, is_stable
from .genplant import partition
from .pole_region import PoleRegion, in_region
from .scaling import balancing_transform, scale_plant, unscale_controller
from .sdp import SOLVERS, check_solver, installed_solvers, null_space, solve, solved

__all__ = [
    "HinfLmiResult",
    "hinfsyn_lmi",
    "lmi_gamma",
    "BACKOFF_LADDER",
    "DEFAULT_BACKOFF",
    "SOLVER_OPTIONS",
    "projected_lmi_data",
    "reconstruction_lmi_data",
    "reconstruct_variables",
    "recover_controller",
    "coupling_factors",
]


@functools.lru_cache(maxsize=1)
def _clarabel_gamma_options() -> dict[str, Any]:
    """Clarabel's faer sparse LDL on one thread, when this Clarabel build has it.

    Used by :func:`lmi_gamma` (the optimum of a schedule point) and for the
    stage-1 and centring SDPs of :func:`hinfsyn_lmi`: on the axis LMIs it gives
    the same optimum as the default QDLDL factorization in less solver time
    (docs/benchmarks.md, section 4).  The reconstruction SDP keeps QDLDL: with
    faer the reconstructed controller of the Skogestad-Postlethwaite example
    failed the closed-loop check.  A build without faer keeps the default.
    The probe (a one-variable solve) runs once, on the first call, not at import.
    """
    try:
        import clarabel
        import scipy.sparse as sp

        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.direct_solve_method = "faer"
        settings.max_threads = 1
        A = sp.csc_matrix(np.array([[1.0]]))
        solver = clarabel.DefaultSolver(
            sp.csc_matrix((1, 1)),
            np.array([1.0]),
            A,
            np.array([1.0]),
            [clarabel.NonnegativeConeT(1)],
            settings,
        )
        solver.solve()
    except Exception:  # noqa: BLE001 - any failure of the probe: keep Clarabel's defaults
        return {}
    return {"direct_solve_method": "faer", "max_threads": 1}


# Settings that make each solver deliver a usable solution on these
# ill-conditioned problems (measured on the paper axis; see docs/benchmarks.md).
SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {},
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20_000},
    "CVXOPT": {"kktsolver": "robust", "abstol": 1e-7, "reltol": 1e-6, "feastol": 5e-5, "max_iters": 100},
}


@dataclass
class HinfLmiResult:
    """Result of :func:`hinfsyn_lmi`.

    Attributes
    ----------
    controller : control.StateSpace
        The controller, ``u = +K y`` (closed loop ``control.lft(P, K)``).
    gamma : float
        The level the returned controller is certified for: the LMI level used
        in the reconstruction (``(1 + info["backoff_used"]) * gamma_opt``),
        confirmed by an independent AB13DD norm of the closed loop
        (``closed_loop_norm <= gamma``; to 1e-6, or 1e-3 at ``backoff=0``).
    gamma_opt : float
        The smallest level the LMIs proved feasible.
    closed_loop : control.StateSpace
        ``lft(P, controller)``.
    closed_loop_norm : float
        Its H-infinity norm computed independently (SLICOT AB13DD).
    solver : str
        The conic solver used.
    solve_time : float
        Wall time spent inside the conic solver(s) [s].
    timings : dict
        Wall time per phase: ``build``, ``solve``, ``reconstruct``, ``verify`` [s].
    info : dict
        Diagnostics: back-off, condition numbers, largest controller pole, ...
    """

    controller: control.StateSpace
    gamma: float
    gamma_opt: float
    closed_loop: control.StateSpace
    closed_loop_norm: float
    solver: str
    solve_time: float
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------
# vec-form helpers
# --------------------------------------------------------------------------


def _block_rows(m: int, i0: int, j0: int, p: int, q: int) -> np.ndarray:
    """Indices in vec(M) (column-major, M m-by-m) of the block M[i0:i0+p, j0:j0+q]."""
    i = i0 + np.arange(p)[:, None]
    j = j0 + np.arange(q)[None, :]
    return (i + j * m).ravel(order="F")


def _sym_coeff(Lm: np.ndarray, Nm: np.ndarray) -> np.ndarray:
    """Coefficients of ``X -> L X N + N' X L'`` in vec form (``X`` square)."""
    return np.kron(Nm.T, Lm) + np.kron(Lm, Nm.T)


# --------------------------------------------------------------------------
# Compiled problems (built once per size, re-solved with new Parameter values)
# --------------------------------------------------------------------------


class _Stage1:
    """min gamma s.t. the two projected LMIs and the coupling LMI."""

    def __init__(
        self, n: int, m1: int, m2: int, *, fixed_gamma: bool, bounded: bool, coupled: bool = False
    ) -> None:
        self.n, self.m1, self.m2, self.fixed = n, m1, m2, fixed_gamma
        self.R = cp.Variable((n, n), symmetric=True)
        self.S = cp.Variable((n, n), symmetric=True)
        self.Phi1 = cp.Parameter((m1 * m1, n * n))
        self.g1 = cp.Parameter(m1 * m1)
        self.c1 = cp.Parameter(m1 * m1)
        self.Phi2 = cp.Parameter((m2 * m2, n * n))
        self.g2 = cp.Parameter(m2 * m2)
        self.c2 = cp.Parameter(m2 * m2)
        self.eps = cp.Parameter(nonneg=True)
        self.bound = cp.Parameter(nonneg=True)
        if fixed_gamma:
            # gamma fixed: gamma*g + c enters as one parameter (keeps the problem DPP)
            self.gamma = None
            L1 = cp.reshape(self.Phi1 @ cp.vec(self.R, order="F") + self.c1, (m1, m1), order="F")
            L2 = cp.reshape(self.Phi2 @ cp.vec(self.S, order="F") + self.c2, (m2, m2), order="F")
        else:
            self.gamma = cp.Variable()
            g = self.gamma
            L1 = cp.reshape(
                self.Phi1 @ cp.vec(self.R, order="F") + g * self.g1 + self.c1, (m1, m1), order="F"
            )
            L2 = cp.reshape(
                self.Phi2 @ cp.vec(self.S, order="F") + g * self.g2 + self.c2, (m2, m2), order="F"
            )
        I = np.eye(n)
        # the coupling's off-diagonal block: I, or W = T1^-1 T2^-T in normalized variables
        # (R = T1 R~ T1', S = T2 S~ T2', see _normalized_data)
        self.W = cp.Parameter((n, n)) if coupled else None
        Wc = self.W if coupled else I
        if fixed_gamma:
            # Back-off: at a fixed level above the optimum, the solution with
            # the largest common margin t on all three LMIs (a "centred"
            # solution; I - R S stays away from singular and the controller's
            # poles moderate).  t <= 1 keeps the problem bounded.
            self.t = cp.Variable()
            cons = [
                L1 << -self.t * np.eye(m1),
                L2 << -self.t * np.eye(m2),
                cp.bmat([[self.R, I], [I, self.S]]) >> self.t * np.eye(2 * n),
                self.t <= 1.0,
            ]
            obj = cp.Maximize(self.t)
        else:
            cons = [
                L1 << -self.eps * np.eye(m1),
                L2 << -self.eps * np.eye(m2),
                cp.bmat([[self.R, Wc], [Wc.T, self.S]]) >> 0,
            ]
            obj = cp.Minimize(self.gamma)
        if bounded:
            cons += [self.R << self.bound * I, self.S << self.bound * I]
        self.problem = cp.Problem(obj, cons)


class _Stage2:
    """Controller matrices from the bounded-real LMI with the Lyapunov matrix fixed."""

    def __init__(self, mk: int, nk_out: int, nk_in: int) -> None:
        self.mk = mk
        self.Theta = cp.Variable((nk_out, nk_in))
        self.Phi = cp.Parameter((mk * mk, nk_out * nk_in))
        self.psi = cp.Parameter(mk * mk)
        self.eps = cp.Parameter(nonneg=True)
        self.t = cp.Variable()
        M = cp.reshape(self.Phi @ cp.vec(self.Theta, order="F") + self.psi, (mk, mk), order="F")
        norm_lmi = cp.bmat([[self.t * np.eye(nk_out), self.Theta], [self.Theta.T, self.t * np.eye(nk_in)]])
        self.problem = cp.Problem(cp.Minimize(self.t), [M << -self.eps * np.eye(mk), norm_lmi >> 0])


_CACHE: dict[tuple, Any] = {}


def _stage1(n: int, m1: int, m2: int, fixed: bool, bounded: bool, coupled: bool = False) -> _Stage1:
    key = ("s1", n, m1, m2, fixed, bounded, coupled)
    if key not in _CACHE:
        _CACHE[key] = _Stage1(n, m1, m2, fixed_gamma=fixed, bounded=bounded, coupled=coupled)
    return _CACHE[key]


def _stage2(mk: int, a: int, b: int) -> _Stage2:
    key = ("s2", mk, a, b)
    if key not in _CACHE:
        _CACHE[key] = _Stage2(mk, a, b)
    return _CACHE[key]


def clear_problem_cache() -> None:
    """Forget the compiled cvxpy problems (the next synthesis rebuilds them)."""
    _CACHE.clear()


# --------------------------------------------------------------------------
# Stage 1: the projected LMIs in (R, S)
# --------------------------------------------------------------------------


def projected_lmi_data(M: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The two projected LMIs of the H-infinity problem in vec form, affine in ``(R, S, gamma)``.

    Gahinet & Apkarian (1994): with ``N_R`` a basis of the null space of ``[B2' D12']``
    and ``N_S`` of ``[C2 D21]``, a controller of level ``gamma`` exists iff some
    ``R, S`` make both LMIs negative definite and ``[R I; I S] >= 0``.  Each LMI ``k``
    is ``vec(L_k) = Phi_k vec(R or S) + g_k gamma + c_k``.

    Parameters
    ----------
    M : dict
        The partitioned plant (:func:`~lpv_hinf.synthesis.genplant.partition`, no ``D22``).

    Returns
    -------
    dict
        ``Phi1, g1, c1, Phi2, g2, c2`` and the LMI sizes ``m1, m2``.
    """
    A, B1, B2, C1, C2 = M["A"], M["B1"], M["B2"], M["C1"], M["C2"]
    D11, D12, D21 = M["D11"], M["D12"], M["D21"]
    n, nw, nz = A.shape[0], B1.shape[1], C1.shape[0]
    NR = null_space(np.hstack([B2.T, D12.T]))  # (n+nz) x kR
    NS = null_space(np.hstack([C2, D21]))  # (n+nw) x kS
    kR, kS = NR.shape[1], NS.shape[1]
    N1, N2 = NR[:n], NR[n:]
    M1, M2 = NS[:n], NS[n:]
    m1, m2 = kR + nw, kS + nz
    # LMI 1: [L R N1 + N1' R L' - g N2'N2, N1'B1 + N2'D11; *, -g I]
    L = N1.T @ A + N2.T @ C1
    Phi1 = np.zeros((m1 * m1, n * n))
    Phi1[_block_rows(m1, 0, 0, kR, kR)] = _sym_coeff(L, N1)
    g1 = np.zeros(m1 * m1)
    g1[_block_rows(m1, 0, 0, kR, kR)] = -(N2.T @ N2).ravel(order="F")
    g1[_block_rows(m1, kR, kR, nw, nw)] = -np.eye(nw).ravel(order="F")
    c1 = np.zeros(m1 * m1)
    off = N1.T @ B1 + N2.T @ D11
    c1[_block_rows(m1, 0, kR, kR, nw)] = off.ravel(order="F")
    c1[_block_rows(m1, kR, 0, nw, kR)] = off.T.ravel(order="F")
    # LMI 2: [M1' S L2 + L2' S M1 - g M2'M2, M1'C1' + M2'D11'; *, -g I]
    L2 = A @ M1 + B1 @ M2
    Phi2 = np.zeros((m2 * m2, n * n))
    Phi2[_block_rows(m2, 0, 0, kS, kS)] = _sym_coeff(M1.T, L2)
    g2 = np.zeros(m2 * m2)
    g2[_block_rows(m2, 0, 0, kS, kS)] = -(M2.T @ M2).ravel(order="F")
    g2[_block_rows(m2, kS, kS, nz, nz)] = -np.eye(nz).ravel(order="F")
    c2 = np.zeros(m2 * m2)
    off2 = M1.T @ C1.T + M2.T @ D11.T
    c2[_block_rows(m2, 0, kS, kS, nz)] = off2.ravel(order="F")
    c2[_block_rows(m2, kS, 0, nz, kS)] = off2.T.ravel(order="F")
    return {"Phi1": Phi1, "g1": g1, "c1": c1, "Phi2": Phi2, "g2": g2, "c2": c2, "m1": m1, "m2": m2}


def _normalizing_factors(
    R: np.ndarray, S: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``T, T1, T2, Sigma`` (diagonal) with ``R = T1 T1'`` and ``S = T2 T2'`` built from one balancing ``T``.

    ``T`` (:func:`balancing_transform`) makes ``T^-1 R T^-T = T' S T = Sigma``;
    ``T1 = T Sigma^1/2`` and ``T2 = T^-T Sigma^1/2``.  Near the optimum of the axis
    plants ``Sigma`` spans five orders of magnitude, which no state similarity
    can reduce (the eigenvalues of ``R S`` are ``Sigma^2``); the two-sided change of
    variables ``R = T1 R~ T1'``, ``S = T2 S~ T2'`` puts both ``R~`` and ``S~`` near the
    identity instead and moves the spread into the fixed coupling block
    ``W = T1^-1 T2^-T = Sigma^-1``.
    """
    T = balancing_transform(R, S)
    Ti = la.inv(T)
    sig = np.maximum(np.diag(Ti @ (0.5 * (R + R.T)) @ Ti.T).copy(), 1e-300)
    T1 = T * np.sqrt(sig)[None, :]
    T2 = Ti.T * np.sqrt(sig)[None, :]
    return T, T1, T2, sig


def _normalized_data(
    d: dict[str, Any], T1: np.ndarray, T2: np.ndarray, gamma0: float
) -> tuple[dict[str, Any], np.ndarray]:
    """Stage-1 data in the variables ``R~ = T1^-1 R T1^-T``, ``S~ = T2^-1 S T2^-T``.

    Each projected LMI is also scaled by a diagonal congruence (which keeps its
    inertia) that brings its diagonal at ``R~ = S~ = I``, ``gamma = gamma0`` to
    magnitude one.  Returns the data and the coupling block ``W = T1^-1 T2^-T``.
    """
    n = T1.shape[0]
    out = dict(d)
    eye = np.eye(n).ravel(order="F")
    for k, Tk in (("1", T1), ("2", T2)):
        m = d["m" + k]
        Phi = d["Phi" + k] @ np.kron(Tk, Tk)
        g, c = d["g" + k], d["c" + k]
        L0 = (Phi @ eye + c).reshape(m, m, order="F")
        G0 = g.reshape(m, m, order="F")
        dg = np.abs(np.diag(L0)) + abs(gamma0) * np.abs(np.diag(G0))
        Dk = 1.0 / np.sqrt(np.maximum(dg, 1e-300 + 1e-12 * max(float(dg.max(initial=0.0)), 1e-300)))
        K = np.kron(Dk, Dk)  # vec(D L D) = (D kron D) vec(L), D diagonal
        out["Phi" + k] = K[:, None] * Phi
        out["g" + k] = K * g
        out["c" + k] = K * c
    W = la.solve(T1, la.inv(T2).T)
    return out, W


# --------------------------------------------------------------------------
# Stage 2: reconstruction
# --------------------------------------------------------------------------


def coupling_factors(R: np.ndarray, S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M, N`` with ``M N' = I - R S``, split evenly by the SVD (best conditioned)."""
    E = np.eye(R.shape[0]) - R @ S
    U, s, Vt = la.svd(E)
    sq = np.sqrt(s)
    return U * sq[None, :], Vt.T * sq[None, :]


def _brl_blocks(
    M: dict[str, np.ndarray], R: np.ndarray, S: np.ndarray, gamma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Psi, Pt, Q`` of the bounded-real LMI ``Psi + Pt Theta^ Q + (Pt Theta^ Q)' < 0``.

    After the congruence ``diag(Pi, I)`` (``Pi = [R I; M' 0]``, ``X_cl [R; M'] = [I; 0]``)
    the closed-loop LMI is affine in ``Theta^ = [A^ B^; C^ D^]`` and involves only
    ``R`` and ``S``, never the (badly conditioned) ``X_cl`` itself:

        [[A R + R A',  A,          B1,      (C1 R)'],
         [A',          S A + A'S,  S B1,    C1'    ],
         [B1',         B1'S,       -g I,    D11'   ],
         [C1 R,        C1,         D11,     -g I   ]] + sym(Pt Theta^ Q) < 0

    with ``Pt = [0 B2; I 0; 0 0; 0 D12]`` and ``Q = [I 0 0 0; 0 C2 D21 0]``.
    """
    A, B1, B2, C1, C2 = M["A"], M["B1"], M["B2"], M["C1"], M["C2"]
    D11, D12, D21 = M["D11"], M["D12"], M["D21"]
    n, nw, nz, nu, ny = A.shape[0], B1.shape[1], C1.shape[0], B2.shape[1], C2.shape[0]
    Z = np.zeros
    Psi = np.block(
        [
            [A @ R + R @ A.T, A, B1, (C1 @ R).T],
            [A.T, S @ A + A.T @ S, S @ B1, C1.T],
            [B1.T, B1.T @ S, -gamma * np.eye(nw), D11.T],
            [C1 @ R, C1, D11, -gamma * np.eye(nz)],
        ]
    )
    Pt = np.block(
        [
            [Z((n, n)), B2],
            [np.eye(n), Z((n, nu))],
            [Z((nw, n)), Z((nw, nu))],
            [Z((nz, n)), D12],
        ]
    )
    Q = np.block([[np.eye(n), Z((n, n)), Z((n, nw)), Z((n, nz))], [Z((ny, n)), C2, D21, Z((ny, nz))]])
    return 0.5 * (Psi + Psi.T), Pt, Q


def reconstruction_lmi_data(
    M: dict[str, np.ndarray], R: np.ndarray, S: np.ndarray, gamma: float
) -> dict[str, Any]:
    """The bounded-real LMI of :func:`_brl_blocks` in vec form (for the reconstruction SDP)."""
    Psi, Pt, Q = _brl_blocks(M, R, S, gamma)
    n = M["A"].shape[0]
    mk = Psi.shape[0]
    K1 = np.kron(Q.T, Pt)  # vec(Pt Theta Q)
    idx = np.arange(mk * mk).reshape(mk, mk, order="F").T.ravel(order="F")
    Phi = K1 + K1[idx]
    return {"Phi": Phi, "psi": Psi.ravel(order="F"), "mk": mk, "shape": (Pt.shape[1], Q.shape[0]), "nk": n}


def _stage1_margin(M: dict[str, np.ndarray], R: np.ndarray, S: np.ndarray, gamma: float) -> float:
    """Smallest margin of the three stage-1 LMIs at ``(R, S, gamma)``, relative to their size.

    ``min(-lambda_max(L1) / ||L1||, -lambda_max(L2) / ||L2||, lambda_min([R I; I S]) / ||.||)``;
    positive when all three hold strictly.
    """
    d = projected_lmi_data(M)
    n = R.shape[0]
    out = math.inf
    for Phi, g, c, m, X in (
        (d["Phi1"], d["g1"], d["c1"], d["m1"], R),
        (d["Phi2"], d["g2"], d["c2"], d["m2"], S),
    ):
        L = (Phi @ X.ravel(order="F") + gamma * g + c).reshape(m, m, order="F")
        ev = la.eigvalsh(0.5 * (L + L.T))
        out = min(out, -ev[-1] / max(np.max(np.abs(ev)), 1e-300))
    Cp = np.block([[R, np.eye(n)], [np.eye(n), S]])
    ev = la.eigvalsh(0.5 * (Cp + Cp.T))
    return float(min(out, ev[0] / max(np.max(np.abs(ev)), 1e-300)))


def _level_certified(CL: control.StateSpace, level: float) -> bool:
    """``||CL||_inf < level`` by the Hamiltonian test, robust to stiff closed loops.

    The bounded-real Hamiltonian of a stable ``CL`` with ``sigma_max(D) < level`` has an
    eigenvalue ``j w`` exactly when some singular value of ``CL(j w)`` equals ``level``
    (Boyd, Balakrishnan & Kabamba 1989).  Near-optimal controllers give closed loops with
    poles from 1e-3 to 1e10, where a tolerance relative to the largest eigenvalue calls
    slow eigenvalues imaginary; here an eigenvalue counts as imaginary relative to its own
    modulus, and each such candidate ``w`` is confirmed by the frequency response: when
    ``sigma_max(CL(j w)) < level`` the eigenvalue is not on the axis (if it were, some
    singular value there would equal ``level``).
    """
    A, B, C, D = (np.asarray(m, float) for m in (CL.A, CL.B, CL.C, CL.D))
    if D.size and np.linalg.norm(D, 2) >= level:
        return False
    n = A.shape[0]
    if n == 0:
        return True
    Rm = level * level * np.eye(D.shape[1]) - D.T @ D
    Ri = la.solve(Rm, np.eye(Rm.shape[0]), assume_a="pos")
    Ah = A + B @ Ri @ D.T @ C
    H = np.block([[Ah, B @ Ri @ B.T], [-C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T]])
    if not np.all(np.isfinite(H)):
        return False
    ev = np.linalg.eigvals(H)
    floor = 1e3 * np.finfo(float).eps * np.linalg.norm(H, 1)
    for lam in ev[np.abs(ev.real) <= np.maximum(1e-6 * np.abs(ev), floor)]:
        w = abs(lam.imag)
        G = C @ la.solve(1j * w * np.eye(n) - A, B) + D
        if np.linalg.norm(G, 2) >= level * (1.0 - 1e-9):
            return False
    return True


def _explicit_thetas(
    M: dict[str, np.ndarray], R: np.ndarray, S: np.ndarray, gamma: float, *, n_keep: int = 3
) -> list[tuple[float, np.ndarray]]:
    """Solutions ``Theta^`` of the bounded-real LMI by explicit formulas (no second SDP).

    The LMI ``Psi + Pt Th Q + (Pt Th Q)' < 0`` of :func:`_brl_blocks` is solvable
    exactly when its projections on the null spaces of ``Pt'`` and ``Q`` are
    negative definite, which are the two projected LMIs of stage 1 at the level
    ``gamma``.  With ``Pt`` of full column rank and ``Q`` of full row rank, a
    solution for every ``rho`` with ``Phi = (rho Pt Pt' - Psi)^-1 > 0`` is

        Th = -rho Pt' Phi Q' (Q Phi Q')^-1

    (the central member of the family of all solutions, Iwasaki & Skelton
    1994, Gahinet & Apkarian 1994).  ``rho`` must exceed the smallest value
    ``rho_min`` for which ``rho Pt Pt' - Psi`` is positive definite (a Schur
    complement on the range of ``Pt``); a few values above it are tried and
    the solutions are returned with their relative margin
    ``-lambda_max(LMI) / ||LMI terms||``, best first (only those with a
    positive margin).

    Returns
    -------
    list of (margin, Theta^)
    """
    with warnings.catch_warnings():
        # near-singular solves are expected close to the optimum; every candidate is checked
        warnings.simplefilter("ignore", la.LinAlgWarning)
        return _explicit_thetas_impl(M, R, S, gamma, n_keep)


def _explicit_thetas_impl(M, R, S, gamma, n_keep):
    Psi, Pt, Q = _brl_blocks(M, R, S, gamma)
    a = Pt.shape[1]
    if not (np.all(np.isfinite(Psi))):
        return []
    U, sv, _ = la.svd(Pt)
    if sv.size < a or sv[-1] <= 1e-12 * sv[0] or la.svdvals(Q)[-1] <= 1e-12 * la.norm(Q, 2):
        return []  # redundant controls or measurements: left to the SDP reconstruction
    Ur, W = U[:, :a], U[:, a:]
    Pww = W.T @ Psi @ W
    if W.shape[1] and la.eigvalsh(Pww)[-1] >= 0:
        return []  # the projected LMI in R fails at this level: no solution
    Prr, Prw = Ur.T @ Psi @ Ur, Ur.T @ Psi @ W
    Schur = Prr - Prw @ la.solve(Pww, Prw.T, assume_a="sym") if W.shape[1] else Prr
    G = Ur.T @ Pt @ Pt.T @ Ur
    Lg = la.cholesky(0.5 * (G + G.T), lower=True)
    T1 = la.solve_triangular(Lg, Schur, lower=True)
    T2 = la.solve_triangular(Lg, T1.T, lower=True)
    rho_min = float(la.eigvalsh(0.5 * (T2 + T2.T))[-1])
    scale = la.norm(Psi, 2) / la.norm(Pt, 2) ** 2
    out = []
    for k in (-2.0, -1.0, 0.0, 1.0):
        rho = max(rho_min, 0.0) + scale * 10.0**k
        H = rho * (Pt @ Pt.T) - Psi
        try:
            cH = la.cho_factor(0.5 * (H + H.T))
        except la.LinAlgError:
            continue
        Phi_Qt = la.cho_solve(cH, Q.T)  # Phi Q'
        X = Q @ Phi_Qt
        try:
            Th = -rho * la.solve(X.T, (Pt.T @ Phi_Qt).T, assume_a="sym").T
        except (la.LinAlgError, ValueError):
            continue
        if not np.all(np.isfinite(Th)):
            continue
        T = Pt @ Th @ Q
        L = Psi + T + T.T
        lam = float(la.eigvalsh(0.5 * (L + L.T))[-1])
        margin = -lam / (la.norm(Psi, 2) + 2.0 * la.norm(T, 2))
        if margin > 0:
            out.append((margin, Th))
    out.sort(key=lambda mt: -mt[0])
    return out[:n_keep]


def recover_controller(
    M: dict[str, np.ndarray], R: np.ndarray, S: np.ndarray, Th: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Controller matrices from ``Theta^`` (inverse of the change of variables)."""
    A, B2, C2 = M["A"], M["B2"], M["C2"]
    n = A.shape[0]
    Mm, Nm = coupling_factors(R, S)
    Ah, Bh, Ch, Dh = Th[:n, :n], Th[:n, n:], Th[n:, :n], Th[n:, n:]
    DK = Dh
    CK = la.solve(Mm, (Ch - DK @ C2 @ R).T).T  # (C^ - DK C2 R) M^-T
    BK = la.solve(Nm, Bh - S @ B2 @ DK)
    inner = Ah - S @ A @ R - Bh @ C2 @ R - S @ B2 @ Ch + S @ B2 @ DK @ C2 @ R
    AK = la.solve(Nm, la.solve(Mm, inner.T).T)
    return AK, BK, CK, DK


# --------------------------------------------------------------------------
# Public function
# --------------------------------------------------------------------------


#: Back-off ladder of :func:`hinfsyn_lmi`: when the controller built at one level
#: fails the independent closed-loop check, the next larger back-off is tried.
BACKOFF_LADDER: tuple[float, ...] = (0.01, 0.05, 0.15, 0.5, 1.0)

#: Largest back-off at which :func:`hinfsyn_lmi` tries a cheap centre (the coarse first
#: solve's point, or the optimum's ``(R, S)`` scaled up) before the centring SDP.  Above it
#: the caller asked for room, i.e. for a well-conditioned controller, and only the SDP centre
#: gives one: on Skogestad-Postlethwaite ex. 2.11 at a 15 % back-off the scaled optimum's
#: controller has a pole at 2.5e6 rad/s, the SDP centre's at 5e4 (cvxpy 1.9 / Clarabel 0.11).
_CHEAP_CENTRE_MAX_BACKOFF = 0.05

#: Default relative back-off of :func:`hinfsyn_lmi` (see its docstring).
DEFAULT_BACKOFF = 0.01

_RECONSTRUCTIONS = ("auto", "explicit", "lmi")


def hinfsyn_lmi(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    solver: str = "CLARABEL",
    backoff: float = DEFAULT_BACKOFF,
    fallback: bool = True,
    reconstruction: str = "auto",
    centring: str = "auto",
    polish: bool = False,
    pole_region: PoleRegion | None = None,
    solver_options: dict[str, Any] | None = None,
    balance: bool = True,
    rebalance: bool = True,
    normalize: bool = False,
    coordinates: np.ndarray | None = None,
    eps: float = 1e-8,
    bound: float | None = None,
    verify: bool = True,
) -> HinfLmiResult:
    """H-infinity synthesis by LMIs, full-order controller.

    Without ``pole_region`` this is the Gahinet-Apkarian (1994) method: the
    projected LMIs in ``(R, S)`` give ``gamma_opt``; at the level
    ``gamma = (1 + backoff) gamma_opt`` the most centred ``(R, S)`` (largest
    common margin on the three LMIs) is computed, and the controller is
    reconstructed from the bounded-real LMI with the closed-loop Lyapunov
    matrix built from ``R, S`` -- by explicit formulas (no second SDP, see
    :func:`_explicit_thetas`), or by solving that LMI when the formulas do not
    apply.  Every candidate controller is checked independently (closed-loop
    poles, AB13DD norm of ``lft(P, K)``); when the check fails the next rung of
    :data:`BACKOFF_LADDER` is tried (``fallback=True``), so that a controller
    is returned wherever the LMIs are feasible.

    With ``pole_region`` every closed-loop pole is also constrained to the
    region (Chilali-Gahinet 1996) through the linearizing change of variables
    of Scherer-Gahinet-Chilali (1997); the reported ``gamma`` is then the bound
    certified with a common Lyapunov matrix.  At each back-off of the ladder the
    smallest controller variables are sought, and the optimum's own solution is
    tried last; a controller is kept only when its closed loop is stable, within
    the level, and has every pole in the region.

    Why a back-off by default: at ``gamma_opt`` the LMIs are singular (their
    solution set has no interior), so the reconstructed controller is
    arbitrarily ill-conditioned and, in floating point, may fail to stabilise
    the plant.  One per cent above the optimum the centred solution has a
    margin and the controller is well defined; the returned ``gamma`` is then
    within 1 % of the optimum (LPVTools backs off 15 % for the same reason;
    ask for that with ``backoff=0.15`` when controller conditioning matters
    more than the level).

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, inputs ``[w; u]`` and outputs ``[z; y]``
        (measurements and controls last, as in ``control.hinfsyn``).
    nmeas, ncon : int
        Number of measurements ``y`` and controls ``u``.
    solver : {"CLARABEL", "SCS", "CVXOPT"}
        Conic solver used through cvxpy.
    backoff : float
        Relative back-off from the optimum: the controller is built at
        ``gamma = (1 + backoff) * gamma_opt`` from the most centred solution of
        the LMIs.  ``0`` builds it at the optimum (singular LMIs; with
        ``fallback`` it then climbs the ladder when that controller fails).
    fallback : bool
        Try the larger back-offs of :data:`BACKOFF_LADDER` when the controller
        at the requested level fails the closed-loop check.
    reconstruction : {"auto", "explicit", "lmi"}
        ``"explicit"``: closed-form solution of the bounded-real LMI;
        ``"lmi"``: solve it (minimum-norm controller variables);
        ``"auto"`` (default): explicit first, then the LMI, at every rung.
    centring : {"auto", "sdp"}
        Where the ``(R, S)`` of a backed-off level comes from.  ``"sdp"``: the
        solution with the largest common margin on the LMIs (one more SDP).
        ``"auto"`` (default): first the optimum's ``(R, S)`` scaled by
        ``1 + backoff / 2``, kept when it satisfies the three LMIs strictly at
        the level and its explicit controller passes the check (no SDP), else
        the SDP centre; above a 5 % back-off always the SDP centre (a larger
        back-off is asked for conditioning, which the cheap centre lacks).
    polish : bool
        One more stage-1 solve by CVXOPT in the best coordinates (see
        :func:`lmi_gamma`); a more accurate ``gamma_opt`` on nearly singular
        plants, at the cost of that solve.
    pole_region : PoleRegion, optional
        Closed-loop pole region (minimum damping, maximum frequency, minimum
        decay rate).
    solver_options : dict, optional
        Extra keyword arguments for the solver (override the defaults).
    balance : bool
        Balance and frequency-scale the plant before the LMIs.
    rebalance : bool
        After the first solve, change to coordinates where ``R`` and ``S`` are
        equal and diagonal and solve again (better-conditioned reconstruction).
    normalize : bool
        Solve for the optimum in normalized variables after a coarse first solve
        (Clarabel; see :func:`_projected` and :func:`lmi_gamma`, where it is the
        default).  Off by default here: it gives a more accurate ``gamma_opt`` on
        the axis plants, but the controllers built from its nearly singular
        optimum are less well conditioned (Skogestad-Postlethwaite ex. 2.11:
        largest controller pole 7.8e3 instead of 5.1e2 rad/s) and the design
        workflow's LMI controllers change (docs/benchmarks.md).
    coordinates : ndarray, optional
        Initial state transformation (e.g. from a neighbouring design's
        ``info["coordinates"]``); replaces TB01ID balancing.
    eps : float
        Margin of the strict inequalities, relative to the scaled problem.
    bound : float, optional
        Upper bound on the eigenvalues of ``R`` and ``S`` (scaled problem);
        none by default (a loose bound only worsens the solver's scaling).
    verify : bool
        Check every candidate controller (stability, AB13DD norm).  With
        ``False`` the first reconstruction is returned unchecked and no
        fallback happens.

    Returns
    -------
    HinfLmiResult
        ``gamma`` is the level the returned controller was built and verified
        for (``closed_loop_norm <= gamma``); ``info["backoff_used"]`` the rung
        that delivered it and ``info["attempts"]`` every failed candidate with
        its reason.

    Raises
    ------
    SolverError
        Unknown solver or a solver that returned no usable solution.
    InfeasibleError
        No stabilising controller exists (or the LMIs are infeasible).
    SynthesisError
        No candidate controller passed the closed-loop check on any rung.
    """
    if isinstance(backoff, bool) or not (
        isinstance(backoff, (int, float)) and math.isfinite(backoff) and backoff >= 0
    ):
        raise SynthesisError(f"backoff must be a finite number >= 0, got {backoff!r}")
    if centring not in ("auto", "sdp"):
        raise SynthesisError(f"centring must be 'auto' or 'sdp', got {centring!r}")
    if reconstruction not in _RECONSTRUCTIONS:
        raise SynthesisError(
            f"reconstruction must be one of {', '.join(_RECONSTRUCTIONS)}, got {reconstruction!r}"
        )
    P, Mfull, solver, options = _prepare(P, nmeas, ncon, solver, solver_options)
    D22 = Mfull["D22"]
    timings = {"build": 0.0, "solve": 0.0, "reconstruct": 0.0, "verify": 0.0}
    t_start = time.perf_counter()
    info: dict[str, Any] = {"backoff": backoff, "attempts": []}

    M0 = {k: v for k, v in Mfull.items() if k != "D22"}
    Ms, sc = scale_plant(M0, T=coordinates, balance=balance)
    n = Ms["A"].shape[0]

    def timed_solve(problem: cp.Problem, slv: str, opts: dict[str, Any]) -> float:
        dt = solve(problem, slv, opts)
        timings["solve"] += dt
        return dt

    def build(Mx, scx, R, S, Theta) -> control.StateSpace:
        t0 = time.perf_counter()
        AK, BK, CK, DK = unscale_controller(*recover_controller(Mx, R, S, Theta), scx)
        if np.any(D22 != 0):  # loop shifting: K = K0 (I + D22 K0)^-1
            K = control.feedback(control.ss(AK, BK, CK, DK), control.ss([], [], [], D22), sign=-1)
        else:
            K = control.ss(AK, BK, CK, DK)
        timings["reconstruct"] += time.perf_counter() - t0
        return K

    def check(
        K: control.StateSpace, level: float, rtol: float, certify: bool = True
    ) -> tuple[str | None, control.StateSpace, float]:
        """``(reason or None, closed loop, norm)``: the independent closed-loop check.

        Stable ``lft(P, K)``, AB13DD norm ``<= level (1 + rtol)``, and the Hamiltonian test
        certifying ``||.||_inf < level (1 + rtol)`` (it catches an AB13DD peak missed on the
        badly conditioned closed loops of near-optimal controllers).
        """
        t0 = time.perf_counter()
        CL = P.lft(K, ncon, nmeas)
        norm = math.nan
        reason = None
        if verify:
            if not np.all(np.isfinite(np.asarray(K.A))) or not np.all(np.isfinite(np.asarray(CL.A))):
                reason = "controller matrices not finite"
            elif not is_stable(CL):
                reason = "reconstructed controller does not stabilise the plant"
            else:
                norm, _ = hinf_norm(CL)
                if not norm <= level * (1.0 + rtol):
                    reason = f"closed-loop norm {norm:.6g} exceeds the certified level {level:.6g}"
                elif certify and not _level_certified(CL, level * (1.0 + rtol)):
                    reason = f"Hamiltonian test does not certify the level {level:.6g}"
        timings["verify"] += time.perf_counter() - t0
        return reason, CL, norm

    region = pole_region if pole_region is not None and not pole_region.empty else None
    accepted = None  # (K, CL, norm, level, R, S, Theta, method, backoff used)
    if region is None:
        # Clarabel's faer factorization for the stage-1 and centring SDPs (same optimum,
        # less solver time: benchmarks/lmi_reliability.py); the reconstruction SDP, a
        # fallback now, keeps the default factorization (see _clarabel_gamma_options).
        sdp_options = dict(options)
        extra: dict[str, Any] = {}
        if solver == "CLARABEL" and not solver_options:
            sdp_options.update(_clarabel_gamma_options())
        try:
            gamma_opt, R0, S0, Ms, sc, bound = _projected(
                Ms,
                sc,
                M0,
                n,
                solver,
                sdp_options,
                eps,
                bound,
                rebalance,
                timings,
                polish=polish,
                normalize=normalize,
                extra=extra,
            )
        except InfeasibleError:
            # Clarabel (a sparse KKT solver) can fail where CVXOPT's normal-equation steps
            # converge (measured: 1 of 1000 random plants); the rest of the synthesis then
            # uses CVXOPT too.  Not when the caller chose the solver's options.
            if solver != "CLARABEL" or solver_options or "CVXOPT" not in installed_solvers():
                raise
            info["solver_fallback"] = "CLARABEL did not solve the projected LMIs; CVXOPT used"
            solver, options = "CVXOPT", dict(SOLVER_OPTIONS["CVXOPT"])
            sdp_options = options
            gamma_opt, R0, S0, Ms, sc, bound = _projected(
                Ms, sc, M0, n, solver, options, eps, bound, rebalance, timings, normalize=normalize
            )
            extra.clear()
        # Levels are resolved down to a small fraction of the data's own scale: an optimum of
        # (numerically) zero, e.g. a one-block problem with perfect disturbance rejection,
        # is backed off in absolute terms.
        gscale = max(
            float(np.linalg.norm(Ms["D11"], 2)) if Ms["D11"].size else 0.0,
            float(
                np.linalg.norm(np.hstack([Ms["C1"], Ms["D12"]]), 2)
                * np.linalg.norm(np.vstack([Ms["B1"], Ms["D21"]]), 2)
            ),
        )
        rungs = [float(backoff)]
        if fallback and verify:
            rungs += [b for b in BACKOFF_LADDER if b > backoff]
        methods = ("explicit", "lmi") if reconstruction == "auto" else (reconstruction,)
        last_error = "no candidate"
        state = {"last_error": "no candidate"}

        def try_pair(R, S, level, b, meths, tag):
            """Reconstruct from ``(R, S)`` at ``level`` by each method; the first verified controller."""
            for method in meths:
                if method == "explicit":
                    t0 = time.perf_counter()
                    cands = [(th, level) for _, th in _explicit_thetas(Ms, R, S, level)]
                    timings["reconstruct"] += time.perf_counter() - t0
                    if not cands:
                        info["attempts"].append(
                            {
                                "backoff": b,
                                "centre": tag,
                                "method": method,
                                "reason": "explicit formulas not applicable",
                            }
                        )
                else:
                    try:
                        cands = [reconstruct_variables(Ms, R, S, level, solver, options, eps, timings)]
                    except SynthesisError as exc:
                        info["attempts"].append(
                            {"backoff": b, "centre": tag, "method": method, "reason": str(exc)}
                        )
                        cands = []
                for Theta, lev in cands:
                    K = build(Ms, sc, R, S, Theta)
                    # at the optimum itself (backoff 0) the norm may reach the level to 1e-3
                    reason, CL, norm = check(K, lev, 1e-3 if b == 0 else 1e-6)
                    if reason is None:
                        return (K, CL, norm, lev, R, S, Theta, method, b, tag)
                    state["last_error"] = reason
                    info["attempts"].append({"backoff": b, "centre": tag, "method": method, "reason": reason})
            return None

        for b in rungs:
            level = max(gamma_opt * (1.0 + b), 1e-3 * b * gscale)
            if 0 < b <= _CHEAP_CENTRE_MAX_BACKOFF and centring == "auto" and "explicit" in methods:
                # cheap centre first: the optimum's (R, S) scaled up by half the back-off, kept
                # only when it satisfies the three LMIs strictly at the level (no SDP)
                # After the normalized solve its optimum sits on the singular face of the LMIs,
                # and its scaled copy gives controllers with poles ~100 times faster than the
                # SDP centre's (Skogestad-Postlethwaite ex. 2.11: 9e4 against 5e2 rad/s); the
                # coarse first solve's interior point (about 1e-3 above the optimum) is the
                # cheap centre then.  Both only for small back-offs (_CHEAP_CENTRE_MAX_BACKOFF).
                cands = []
                if "coarse" in extra:
                    if extra["coarse"][0] < level:
                        cands.append((extra["coarse"][1], extra["coarse"][2], "coarse"))
                else:
                    cands.append(((1.0 + 0.5 * b) * R0, (1.0 + 0.5 * b) * S0, "scaled"))
                for Rs, Ss, ctag in cands:
                    if _stage1_margin(Ms, Rs, Ss, level) > 0:
                        accepted = try_pair(Rs, Ss, level, b, ("explicit",), ctag)
                    if accepted:
                        break
                if accepted:
                    break
            R, S = R0, S0
            tag = "optimum"
            if b > 0:
                R, S, ok = _well_conditioned(
                    Ms, n, level, R0, S0, solver, sdp_options, eps, bound, timings, info
                )
                tag = "sdp"
                if not ok:
                    info["attempts"].append({"backoff": b, "centre": "sdp", "reason": "no centred solution"})
            accepted = try_pair(R, S, level, b, methods, tag)
            if accepted:
                break
        last_error = state["last_error"]
        if accepted is None:
            raise SynthesisError(
                f"no verified controller up to {rungs[-1]:.0%} above gamma_opt = {gamma_opt:.6g} "
                f"(last failure: {last_error})"
            )
    else:
        from .multiobjective import solve_multiobjective

        def mo(Mx, level=None):
            return solve_multiobjective(
                Mx,
                region,
                w0=sc.w0,
                solver=solver,
                options=options,
                eps=eps,
                gamma_level=level,
                solve_fn=timed_solve,
            )

        try:
            gamma_opt, R, S, Theta, _ = mo(Ms)
        except SolverError:
            gamma_opt = math.nan
        if rebalance or not math.isfinite(gamma_opt):
            T2 = None
            if math.isfinite(gamma_opt):
                try:
                    T2 = balancing_transform(R, S)
                except la.LinAlgError:
                    T2 = None
            if T2 is not None and np.all(np.isfinite(T2)):
                Ms, sc = scale_plant(M0, T=sc.T @ T2, w0=sc.w0)
                try:
                    gamma_opt, R, S, Theta, _ = mo(Ms)
                except SolverError:
                    pass
        if not math.isfinite(gamma_opt):
            raise SolverError(f"{solver} failed on the region-constrained LMIs")
        # the requested back-off, then (fallback) the larger rungs of the ladder: at each level
        # the smallest controller variables, the controller checked independently (stable,
        # norm within the level, every closed-loop pole in the region); the optimum's own
        # solution last (singular LMIs there, but sometimes the only one a solver returns)
        rungs = [float(backoff)] if backoff > 0 else []
        if fallback:
            rungs += [b for b in BACKOFF_LADDER if b > backoff]
        candidates: list[tuple[float, Any]] = [(b, None) for b in rungs] + [(0.0, (R, S, Theta))]
        failures: list[str] = []
        for b, solution in candidates:
            level = gamma_opt * (1.0 + b)
            if solution is None:
                try:
                    _, Rb, Sb, Thb, _ = mo(Ms, level)
                except (SolverError, InfeasibleError) as exc:
                    failures.append(f"+{b:.0%}: {exc}")
                    continue
            else:
                Rb, Sb, Thb = solution
            K = build(Ms, sc, Rb, Sb, Thb)
            reason, CL, norm = check(K, level, 1e-3, certify=False)
            inside = in_region(CL.poles(), region, rtol=1e-3) if verify and reason is None else None
            if reason is None and inside is False:
                reason = "closed-loop poles outside the region"
            info["attempts"].append({"backoff": b, "centre": "region", "reason": reason})
            if reason is None:
                accepted = (K, CL, norm, level, Rb, Sb, Thb, "region", b, "region")
                info["in_region"] = inside
                break
            failures.append(f"+{b:.0%}: {reason}")
        if accepted is None:
            raise SynthesisError(
                f"no verified region-constrained controller up to {max(rungs, default=0.0):.0%} above "
                f"gamma_opt = {gamma_opt:.6g} ({'; '.join(failures[-3:])})"
            )

    K, CL, norm, gamma_level, R, S, Theta, method, b_used, centre_used = accepted
    info["cond_R"] = float(np.linalg.cond(R))
    info["cond_S"] = float(np.linalg.cond(S))
    info["coordinates"] = sc.T
    info["gamma_level"] = gamma_level
    info["backoff_used"] = b_used
    info["reconstruction"] = method
    info["centre"] = centre_used
    poles = np.linalg.eigvals(np.asarray(K.A)) if K.nstates else np.zeros(0)
    info["max_controller_pole"] = float(np.max(np.abs(poles))) if poles.size else 0.0
    info["controller_norm"] = float(np.linalg.norm(Theta, 2))
    timings["total"] = time.perf_counter() - t_start
    return HinfLmiResult(
        controller=K,
        gamma=float(gamma_level),
        gamma_opt=float(gamma_opt),
        closed_loop=CL,
        closed_loop_norm=float(norm),
        solver=solver,
        solve_time=float(timings["solve"]),
        timings=timings,
        info=info,
    )


def _prepare(
    P: control.StateSpace, nmeas: int, ncon: int, solver: str, solver_options: dict[str, Any] | None
) -> tuple[control.StateSpace, dict[str, np.ndarray], str, dict[str, Any]]:
    """Check the solver and the plant; partitioned matrices and the solver options."""
    solver = check_solver(str(solver), accept=SOLVERS)
    options = dict(SOLVER_OPTIONS[solver])
    options.update(solver_options or {})
    P = control.ss(P)
    Mfull = partition(P, nmeas, ncon)
    for k, v in Mfull.items():
        if not np.all(np.isfinite(v)):
            raise SynthesisError(f"generalized plant matrix {k} contains NaN or inf")
    return P, Mfull, solver, options


def lmi_gamma(
    P: control.StateSpace,
    nmeas: int,
    ncon: int,
    *,
    solver: str = "CLARABEL",
    solver_options: dict[str, Any] | None = None,
    rebalance: bool = True,
    eps: float = 1e-8,
    polish: bool = False,
    normalize: bool = True,
) -> tuple[float, dict[str, float]]:
    """Only the optimum: ``gamma_opt`` from the projected LMIs (no controller).

    ``polish=True`` solves the projected LMIs once more with CVXOPT, in the coordinates
    of the best solution, and keeps its level when it is smaller and its ``(R, S)``
    satisfies the LMIs to working precision.  By the previous route (``normalize=False``)
    Clarabel stopped 0.13-0.38 % above the checked Riccati optimum on the axis position
    plants; with CVXOPT's steps (normal equations) seven of eight got within 0.11 %, for
    2.5-3.5 times the time.

    ``normalize=True`` (default, Clarabel): a coarse first solve gives the scale of ``R``
    and ``S``, and the optimum comes from one solve in normalized variables (see
    :func:`_projected`); on the axis plants every optimum is then within 0.1 % of the
    checked Riccati bisection, in 40-50 instead of 70-160 interior-point iterations on
    the position plants.  ``normalize=False`` is the previous route (two full solves).

    Returns ``(gamma_opt, timings)``; raises like :func:`hinfsyn_lmi`.
    """
    P, Mfull, solver, options = _prepare(P, nmeas, ncon, solver, solver_options)
    if solver == "CLARABEL" and not solver_options:
        options.update(_clarabel_gamma_options())  # probed once, on first use
    timings = {"build": 0.0, "solve": 0.0, "reconstruct": 0.0}
    M0 = {k: v for k, v in Mfull.items() if k != "D22"}
    Ms, sc = scale_plant(M0)
    t0 = time.perf_counter()
    g, *_ = _projected(
        Ms,
        sc,
        M0,
        Ms["A"].shape[0],
        solver,
        options,
        eps,
        None,
        rebalance,
        timings,
        polish=polish,
        normalize=normalize,
    )
    timings["total"] = time.perf_counter() - t0
    return float(g), timings


def _set_stage1(
    prob: _Stage1, d: dict[str, np.ndarray], eps: float, bound: float | None, gamma: float | None = None
) -> None:
    if gamma is None:
        for name in ("Phi1", "g1", "c1", "Phi2", "g2", "c2"):
            getattr(prob, name).value = d[name]
    else:  # fixed level: the constant terms absorb gamma
        prob.Phi1.value, prob.Phi2.value = d["Phi1"], d["Phi2"]
        prob.c1.value = d["c1"] + gamma * d["g1"]
        prob.c2.value = d["c2"] + gamma * d["g2"]
        prob.g1.value, prob.g2.value = d["g1"], d["g2"]
    prob.eps.value = eps
    if bound is not None:
        prob.bound.value = bound
    if prob.W is not None:
        prob.W.value = d["W"]


#: Eigenvalue bound on ``R`` and ``S`` (scaled problem) of the second attempt of stage 1,
#: when the unbounded problem is not solved: singular problems (e.g. ``D21 = 0``) can
#: have their optimum at infinity, where the interior-point iterations do not converge.
_RETRY_BOUND = 1e4

#: Relative violation of the stage-1 LMIs accepted as "satisfied to working precision"
#: when the solves in different coordinates are compared (:func:`_stage1_margin`).
_MARGIN_TOL = 1e-7


#: Clarabel tolerances of the first stage-1 solve when a normalized solve follows: the first
#: solve only supplies the variables' scale (``_normalizing_factors``), not the optimum.
#: Measured on the axis plants (benchmarks/lmi_accuracy.py): 1e-3 needs 10-18 iterations
#: instead of 40-55 and the normalized solve after it as many as after a 1e-5 start;
#: 1e-2 saves 3-5 more there but costs up to 15 more in the normalized solve.
_COARSE_CLARABEL = {"tol_gap_abs": 1e-3, "tol_gap_rel": 1e-3, "tol_feas": 1e-4}

#: Clarabel settings of the normalized stage-1 solve (the optimum).  Near the optimum of
#: the axis plants one of ``R, S`` grows without bound (the infimum is approached, not
#: attained: in normalized variables ``S~`` ends 10^2-10^3 times the coarse point's), so
#: Clarabel's residuals, relative to ``||x|| + ||s||``, stall above its default 1e-8 and the
#: solve ended "AlmostSolved" (``optimal_inaccurate``) on every axis plant.  A duality gap of
#: 1e-5 and feasibility of 1e-6 are what the 0.1 % goal needs; steps to 95 % of the cone
#: boundary instead of 99 % keep the iterates central enough that the dual residual does not
#: stall (paper [0, 0] velocity: 1.8e-6 with 0.99).  The data are already scaled (unit
#: diagonal, :func:`_normalized_data`), so Clarabel's own equilibration is held to factors
#: 0.1-10 (default 1e-4-1e4): on the schedule's velocity plants (``D12 = 1e-3``) the full
#: equilibration ended in a NumericalError (stiff axis [4, 3], [8, 6]) or inaccurate, and
#: without any, the 19-state stiff [8, 6] position plant stalled 0.43 % above the optimum.
#: Measured (benchmarks/lmi_accuracy.py and the schedule's plants): status optimal on all
#: 36 axis plants, 10-23 iterations instead of 13-36.
_NORMALIZED_CLARABEL: dict[str, float] = {
    "tol_gap_abs": 1e-5,
    "tol_gap_rel": 1e-5,
    "tol_feas": 1e-6,
    "max_step_fraction": 0.95,
    "equilibrate_min_scaling": 0.1,
    "equilibrate_max_scaling": 10.0,
}

#: Relative violation of the stage-1 LMIs accepted for the normalized solve's ``(R, S)``
#: (:func:`_stage1_margin`), in keeping with its feasibility tolerance of 1e-6 (the residuals
#: are relative to the large ``S~``): on 80 random plants the violations reached 3e-6, and
#: with the stricter :data:`_MARGIN_TOL` 54 of 80 normalized solves were discarded for the
#: previous route (two more solves) although their levels were within 5e-4 of the Riccati
#: optimum.
_NORMALIZED_MARGIN_TOL = 1e-5


def _projected(
    Ms, sc, M0, n, solver, options, eps, bound, rebalance, timings, polish=False, normalize=True, extra=None
):
    """Stage 1: min gamma over the projected LMIs (optionally re-solved in better variables).

    Two routes after the first solve (TB01ID-balanced coordinates):

    * ``normalize=True`` (default, Clarabel only): the first solve is coarse (Clarabel tolerances
      :data:`_COARSE_CLARABEL`) and only gives the scale of ``R`` and ``S``; the optimum
      comes from one solve in the normalized variables of :func:`_normalized_data`
      (``R~``, ``S~`` near the identity, each LMI scaled to unit diagonal).  When that
      solve fails, the route below runs instead.
    * ``normalize=False``: the first solve at full tolerance, then the same problem in the
      coordinates where ``R = S`` is diagonal (:func:`balancing_transform`).

    Returns ``(gamma_opt, R, S, Ms, sc, bound)`` with ``R, S`` in the coordinates of the
    returned plant ``Ms`` (where ``R = S`` diagonal after a re-solve); ``bound`` is the
    eigenvalue bound actually used (``_RETRY_BOUND`` when the unbounded problem was not
    solved).  With ``polish``, one more solve by CVXOPT in the coordinates of the best
    solution (see :func:`lmi_gamma`).  When the normalized solve is kept and ``extra`` is a
    dict, ``extra["coarse"]`` receives ``(gamma, R, S)`` of the coarse first solve in the
    returned coordinates: an interior point about 1e-3 above the optimum, a well-conditioned
    centre for a backed-off level.
    """
    # normalized variables with Clarabel only: SCS's first-order steps do not resolve the
    # spread coupling block (measured: 2 % below the optimum on Scherer et al.'s example 7)
    normalize = bool(normalize and rebalance and n > 0 and solver == "CLARABEL")

    def once(Mx, bnd, slv=solver, opts=options, norm=None):
        t0 = time.perf_counter()
        d = projected_lmi_data(Mx)
        coupled = norm is not None
        if coupled:
            d, W = _normalized_data(d, norm[1], norm[2], norm[3])
            d["W"] = W
        prob = _stage1(n, d["m1"], d["m2"], False, bnd is not None and not coupled, coupled)
        _set_stage1(prob, d, eps, bnd)
        timings["build"] += time.perf_counter() - t0
        try:
            timings["solve"] += solve(prob.problem, slv, opts)
        except SolverError:
            return None
        if not solved(prob.problem) or prob.gamma.value is None:
            return None
        R, S = prob.R.value, prob.S.value
        if coupled:  # back to the balanced coordinates T: R = Sigma^1/2 R~ Sigma^1/2, same for S
            sq = np.sqrt(norm[4])
            R, S = sq[:, None] * R * sq[None, :], sq[:, None] * S * sq[None, :]
        return float(prob.gamma.value), R, S

    def first_solve(opts):
        nonlocal bound
        res = once(Ms, bound, opts=opts)
        if res is None and bound is None:
            bound = _RETRY_BOUND
            res = once(Ms, bound, opts=opts)
        if res is None:
            raise InfeasibleError(
                f"H-infinity LMIs infeasible or unsolved ({solver}); "
                "check that (A, B2) is stabilizable and (C2, A) detectable"
            )
        return res

    found = []
    if normalize:
        first = first_solve({**options, **_COARSE_CLARABEL})
        second = None
        if bound is None:
            try:
                T2, T1n, T2n, sig = _normalizing_factors(first[1], first[2])
            except la.LinAlgError:
                T2 = None
            if T2 is not None and all(np.all(np.isfinite(x)) for x in (T2, T1n, T2n)):
                second = once(
                    Ms, bound, opts={**options, **_NORMALIZED_CLARABEL}, norm=(T2, T1n, T2n, first[0], sig)
                )
        if second is not None:
            Ms2, sc2 = scale_plant(M0, T=sc.T @ T2, w0=sc.w0)
            if _stage1_margin(Ms2, second[1], second[2], second[0]) < -_NORMALIZED_MARGIN_TOL:
                second = None  # not a solution to working precision (e.g. stalled below the optimum)
            else:
                found.append((*second, Ms2, sc2))
                if extra is not None:
                    Ti = la.inv(T2)
                    extra["coarse"] = (first[0], Ti @ first[1] @ Ti.T, T2.T @ first[2] @ T2)
        if second is None:
            normalize = False  # the normalized solve did not work: the plain route below
    if not normalize:
        first = first_solve(options)
        found = [(*first, Ms, sc)]
        if rebalance and n > 0:
            try:
                T2 = balancing_transform(first[1], first[2])
            except la.LinAlgError:
                T2 = None
            if T2 is not None and np.all(np.isfinite(T2)):
                Ms2, sc2 = scale_plant(M0, T=sc.T @ T2, w0=sc.w0)
                second = once(Ms2, bound)
                if second is not None:
                    found.append((*second, Ms2, sc2))
    # The solves are the same problem in different variables; the solver can stop short of
    # the optimum in either (measured: the rebalanced solve up to 3 % above the first on random
    # plants, and below it on the axis plants).  Keep the smallest level whose (R, S)
    # satisfies the LMIs to working precision; later solves win ties (better conditioned).
    # When neither does, the last solve is kept (the behaviour without this comparison).
    tol = _NORMALIZED_MARGIN_TOL if normalize else _MARGIN_TOL  # normalize: found is that one solve
    ok = [f for f in found if _stage1_margin(f[3], f[1], f[2], f[0]) >= -tol]
    best = min(ok, key=lambda f: f[0] * (1.0 - 1e-9 * found.index(f))) if ok else found[-1]
    if polish and solver != "CVXOPT" and "CVXOPT" in installed_solvers():
        polished = once(best[3], bound, "CVXOPT", dict(SOLVER_OPTIONS["CVXOPT"]))
        if (
            polished is not None
            and polished[0] < best[0]
            and _stage1_margin(best[3], polished[1], polished[2], polished[0]) >= -_MARGIN_TOL
        ):
            best = (*polished, best[3], best[4])
    return (*best, bound)


def _well_conditioned(Ms, n, level, R, S, solver, options, eps, bound, timings, info):
    """At a backed-off level, the (R, S) with the largest common margin on the LMIs."""
    t0 = time.perf_counter()
    d1 = projected_lmi_data(Ms)
    prob = _stage1(n, d1["m1"], d1["m2"], True, bound is not None)
    _set_stage1(prob, d1, eps, bound, gamma=level)
    timings["build"] += time.perf_counter() - t0
    try:
        timings["solve"] += solve(prob.problem, solver, options)
    except SolverError:
        return R, S, False
    if solved(prob.problem) and prob.R.value is not None and prob.t.value is not None and prob.t.value > 0:
        info["margin"] = float(prob.t.value)
        return prob.R.value, prob.S.value, True
    return R, S, False


def reconstruct_variables(Ms, R, S, level, solver, options, eps, timings):
    """Stage 2: the controller variables ``Theta^`` from the bounded-real LMI at a fixed level.

    Solves the LMI of :func:`reconstruction_lmi_data` (``R, S`` fixed) for ``Theta^``,
    raising the level slightly when the solver fails at it; returns ``(Theta^, level)``
    (controller matrices by :func:`recover_controller`).  ``timings`` accumulates the
    ``solve`` and ``reconstruct`` times.

    Raises
    ------
    SynthesisError
        No solution after six raised levels.
    """
    t0 = time.perf_counter()
    prob2 = None
    for attempt in range(6):
        d2 = reconstruction_lmi_data(Ms, R, S, level)
        prob2 = _stage2(d2["mk"], *d2["shape"])
        prob2.Phi.value = d2["Phi"]
        prob2.psi.value = d2["psi"]
        prob2.eps.value = eps * 1e-2
        timings["reconstruct"] += time.perf_counter() - t0
        try:
            timings["solve"] += solve(prob2.problem, solver, options)
        except SolverError:
            pass
        t0 = time.perf_counter()
        if solved(prob2.problem) and prob2.Theta.value is not None:
            return prob2.Theta.value, level
        level *= 1.0 + max(1e-6, 10.0 ** (attempt - 6))
    raise SynthesisError(f"controller reconstruction failed ({solver}: {prob2.problem.status})")
