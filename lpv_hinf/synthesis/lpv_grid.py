"""Gridded LPV analysis and synthesis with parameter-dependent Lyapunov matrices.

A *gridded LPV system* is a family of state-space models

    dx = A(rho) x + B(rho) w,   z = C(rho) x + D(rho) w

known on the points of a rectangular grid of the scheduling parameters
``rho = (rho_1, ..., rho_p)``.  The parameters may move in time with rates
``nu_i = d rho_i / dt`` in a box ``lo_i <= nu_i <= hi_i``.  Following Wu, Yang,
Packard & Becker (1996) (the formulation of LPVTools' ``lpvnorm`` / ``lpvsyn``),
the Lyapunov matrices are expanded on user-chosen scalar basis functions,

    X(rho) = sum_k f_k(rho) X_k,      dX/dt = sum_k sum_i (d f_k / d rho_i) nu_i X_k,

and every LMI is imposed at each grid point and at each vertex of the rate box.
Both LMIs are affine in ``nu``, so the vertices cover the whole box; the grid,
as in LPVTools, is not a guarantee between points.

Analysis (:func:`lpv_norm`): the bounded-real lemma with a parameter-dependent
``P(rho)``

    [[A'P + P A + dP/dt, P B,   C'  ],
     [B'P,              -g I,  D'  ],
     [C,                 D,   -g I ]]  <  0,      P > 0,

gives the upper bound ``g`` on the induced L2 gain over every parameter
trajectory that stays on the grid and respects the rate bounds.  With a
constant basis (``f = 1``) the bound holds for arbitrarily fast variations.

Synthesis (:func:`lpv_synthesis`): the Gahinet-Apkarian elimination extended to
parameter-dependent Lyapunov matrices (Wu et al. 1996; Apkarian & Adams 1998).
With ``N_X`` and ``N_Y`` bases of the null spaces of ``[B2' D12']`` and
``[C2 D21]`` the conditions are, at each grid point and rate vertex,

    N_X' [[A X + X A' - dX/dt, X C1', B1 ], [C1 X, -g I, D11], [B1', D11', -g I]] N_X < 0
    N_Y' [[A'Y + Y A + dY/dt, Y B1, C1'], [B1'Y, -g I, D11'], [C1, D11, -g I]] N_Y < 0
    [[X, I], [I, Y]] > 0,

(``N_X`` acts on the ``(x, z)`` rows, ``N_Y`` on the ``(x, w)`` rows, the last
block is kept whole).  These are LPVTools' X- and Y-conditions written with the
level ``g`` instead of ``1/g``: ``X`` plays the role of LPVTools' ``X`` (it
multiplies ``A`` from the right and enters with ``-dX/dt``), ``Y`` that of its
``Y``.  Unlike Wu's Riccati-form conditions, no orthogonalisation of ``D12`` /
``D21`` and no rank condition are needed.

Controller reconstruction
-------------------------
The closed-loop Lyapunov matrix ``P_cl`` is built from ``X`` and ``Y`` with
``P_cl [X; M'] = [I; 0]``, ``M N' = I - X Y`` and a *constant* ``N = I``
(a constant ``N`` keeps the controller's state coordinates fixed as ``rho``
moves, so the Lyapunov-derivative term stays exact).  The congruence with
``[[X, I], [M', 0]]`` turns the closed-loop bounded-real lemma into an LMI that
is affine in ``Theta~ = [A~ B^; C^ D^]`` with

    A^ = A~ - (dY/dt) X,
    A^ = N A_K M' + N B_K C2 X + Y B2 C_K M' + Y (A + B2 D_K C2) X,
    B^ = N B_K + Y B2 D_K,   C^ = C_K M' + D_K C2 X,   D^ = D_K.

At each grid point one small SDP finds ``B^, C^, D^`` and an ``A~`` affine in the
rate, ``A~(nu) = A~_0 + sum_i nu_i A~_i``, satisfying the closed-loop LMI at all
rate vertices (with the smallest Frobenius norm, which keeps the controller
moderate).  The resulting controller is affine in the rate,

    A_K(rho, nu) = A_K(rho) + sum_i nu_i A_K,i(rho),   B_K(rho), C_K(rho), D_K(rho),

as LPVTools' rate-dependent controller.  :class:`LpvSynResult` returns the
rate-independent part ``Ak`` (the controller at ``nu = 0``) as *the* controller
-- the usual practice (Wu 1996, LPVTools examples evaluate it at frozen
points), certified point by point: every frozen closed loop has
``||T_wz||_inf <= gamma`` -- and the rate coefficients ``Ak_rate`` for
implementations that measure ``d rho / dt`` and want the full rate-bounded
guarantee (``info["lpv_gamma_certified"]`` checks it on the grid).

Because the reconstruction is done point by point with exact LMIs, it does not
need ``B2, C2, D12, D21`` to be parameter independent (Wu's and Apkarian-Adams'
explicit formulas do); they may vary over the grid.

Conditioning
------------
The LMIs are solved after a *constant* diagonal state scaling (SLICOT TB01ID
balancing of the element-wise envelope of ``[A B; C 0]`` over the grid; a
parameter-dependent scaling would add a derivative term) and unit scaling of
the control and measurement channels; the eigenvalues of ``X`` and ``Y`` are
bounded (``bound``) in those coordinates.  The reference case
``lpvtools_grid_synthesis_wu96`` fails without this scaling.  The level
returned by the solver is never trusted alone: the LMIs are re-checked with
``numpy.linalg.eigvalsh`` at the returned point (the certified levels in
``info``), and every frozen closed loop is re-checked with SLICOT AB13DD.

References
----------
F. Wu, X. H. Yang, A. Packard, G. Becker, "Induced L2-norm control for LPV
systems with bounded parameter variation rates", Int. J. Robust Nonlinear
Control 6(9-10) (1996) 983-998.

P. Gahinet, P. Apkarian, "A linear matrix inequality approach to H-infinity
control", Int. J. Robust Nonlinear Control 4 (1994) 421-448.

P. Apkarian, R. J. Adams, "Advanced gain-scheduling techniques for uncertain
systems", IEEE Trans. Control Syst. Technol. 6(1) (1998) 21-32.

A. Hjartarson, P. Seiler, A. Packard, "LPVTools: a toolbox for modeling,
analysis, and synthesis of parameter varying control systems", IFAC-PapersOnLine
48(26) (2015) 139-145.

Examples
--------
>>> import numpy as np
>>> axes = {"d": np.linspace(-1.0, 1.0, 5)}
>>> A = np.full((5, 1, 1), -1.0)
>>> B = np.ones((5, 1, 1))
>>> C = axes["d"].reshape(5, 1, 1)
>>> sys = GriddedLPV(axes, A, B, C, np.zeros((5, 1, 1)))
>>> res = lpv_norm(sys)                    # constant X: arbitrarily fast rho
>>> round(res.gamma, 4)
1.0
"""

from __future__ import annotations

import inspect
import itertools
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as la
import slycot

from ..errors import InfeasibleError, SolverError, SynthesisError

__all__ = [
    "GriddedLPV",
    "BasisFunction",
    "constant_basis",
    "polynomial_basis",
    "trigonometric_basis",
    "LpvNormResult",
    "LpvSynResult",
    "lpv_norm",
    "lpv_synthesis",
    "SDP_SOLVERS",
]

#: Conic solvers (cvxpy names) able to solve the semidefinite programs here.
SDP_SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS", "CVXOPT", "MOSEK")

_DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000},
    "CVXOPT": {"kktsolver": "robust", "abstol": 1e-10, "reltol": 1e-9, "feastol": 1e-10, "max_iters": 200},
    "MOSEK": {},
}

Scalar = Union[float, Callable[..., float]]


# ==========================================================================
# Data model
# ==========================================================================


def _as_axis(name: Any, values: Any) -> np.ndarray:
    if not isinstance(name, str) or not name:
        raise SynthesisError(f"grid axis names must be non-empty strings, got {name!r}")
    try:
        v = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise SynthesisError(f"grid axis {name!r}: values are not numbers") from None
    if v.ndim == 0:
        v = v.reshape(1)
    if v.ndim != 1 or v.size == 0:
        raise SynthesisError(f"grid axis {name!r} must be a non-empty 1-D array, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise SynthesisError(f"grid axis {name!r} contains NaN or inf")
    if v.size > 1 and not np.all(np.diff(v) > 0):
        raise SynthesisError(f"grid axis {name!r} must be strictly increasing, got {v.tolist()}")
    return v.copy()


@dataclass(frozen=True, eq=False)
class GriddedLPV:
    """A linear parameter-varying system known on a rectangular grid.

    Parameters
    ----------
    axes : mapping of str to 1-D array
        Scheduling parameters and their strictly increasing grid values, in
        order; the grid shape is ``tuple(len(v) for v in axes.values())``.
    A, B, C, D : ndarray
        State-space matrices of shape ``grid_shape + (rows, cols)``; a plain
        2-D matrix is a parameter-independent block, broadcast to the grid.

    Attributes
    ----------
    axes : dict
    A, B, C, D : ndarray
        Always of shape ``grid_shape + (rows, cols)`` (float64).

    Raises
    ------
    SynthesisError
        Bad axes (empty, not 1-D, not strictly increasing, non-finite) or
        matrices of inconsistent shapes / non-finite entries.
    """

    axes: dict[str, np.ndarray]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.axes, Mapping) or len(self.axes) == 0:
            raise SynthesisError("a gridded LPV system needs at least one grid axis (a dict name -> values)")
        axes = {name: _as_axis(name, vals) for name, vals in self.axes.items()}
        gshape = tuple(v.size for v in axes.values())
        g = len(gshape)
        mats = {}
        for key in ("A", "B", "C", "D"):
            try:
                M = np.asarray(getattr(self, key), dtype=float)
            except (TypeError, ValueError):
                raise SynthesisError(f"matrix {key} is not numeric") from None
            if M.ndim == 2:
                M = np.broadcast_to(M, gshape + M.shape)
            if M.ndim != g + 2 or M.shape[:g] != gshape:
                raise SynthesisError(
                    f"matrix {key} has shape {M.shape}; expected grid shape {gshape} + (rows, cols) "
                    "or a 2-D parameter-independent matrix"
                )
            if not np.all(np.isfinite(M)):
                raise SynthesisError(f"matrix {key} contains NaN or inf")
            mats[key] = np.array(M, dtype=float)
        n = mats["A"].shape[-1]
        if mats["A"].shape[-2] != n or n == 0:
            raise SynthesisError(f"A must be square with at least one state, got {mats['A'].shape[-2:]}")
        m, p = mats["B"].shape[-1], mats["C"].shape[-2]
        if mats["B"].shape[-2] != n:
            raise SynthesisError(f"B has {mats['B'].shape[-2]} rows, A has {n} states")
        if mats["C"].shape[-1] != n:
            raise SynthesisError(f"C has {mats['C'].shape[-1]} columns, A has {n} states")
        if mats["D"].shape[-2:] != (p, m):
            raise SynthesisError(f"D has shape {mats['D'].shape[-2:]}, expected ({p}, {m}) from B and C")
        object.__setattr__(self, "axes", axes)
        for key, M in mats.items():
            object.__setattr__(self, key, M)

    # -- construction ------------------------------------------------------
    @classmethod
    def from_function(cls, axes: Mapping[str, Any], fun: Callable[..., Any]) -> GriddedLPV:
        """Sample ``fun(**params)`` on the grid.

        ``fun`` is called with one keyword argument per axis and returns a
        ``control.StateSpace`` or a tuple ``(A, B, C, D)``.
        """
        ax = {name: _as_axis(name, v) for name, v in axes.items()}
        names = list(ax)
        gshape = tuple(v.size for v in ax.values())
        out: dict[str, list[np.ndarray]] = {"A": [], "B": [], "C": [], "D": []}
        for idx in np.ndindex(*gshape):
            val = fun(**{nm: float(ax[nm][i]) for nm, i in zip(names, idx)})
            if isinstance(val, control.StateSpace):
                val = (val.A, val.B, val.C, val.D)
            try:
                a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in val)
            except (TypeError, ValueError):
                raise SynthesisError("from_function: fun must return a StateSpace or (A, B, C, D)") from None
            for key, x in zip("ABCD", (a, b, c, d)):
                if out[key] and out[key][0].shape != x.shape:
                    raise SynthesisError(f"from_function: {key} changes shape over the grid at {idx}")
                out[key].append(x)
        arrs = {k: np.stack(v).reshape(gshape + v[0].shape) for k, v in out.items()}
        return cls(ax, arrs["A"], arrs["B"], arrs["C"], arrs["D"])

    # -- properties ----------------------------------------------------------
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the scheduling parameters, in axis order."""
        return tuple(self.axes)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        """Number of grid values per axis."""
        return tuple(v.size for v in self.axes.values())

    @property
    def npoints(self) -> int:
        """Number of grid points."""
        return int(np.prod(self.grid_shape))

    @property
    def nstates(self) -> int:
        return int(self.A.shape[-1])

    @property
    def ninputs(self) -> int:
        return int(self.B.shape[-1])

    @property
    def noutputs(self) -> int:
        return int(self.C.shape[-2])

    def points(self) -> Iterator[tuple[tuple[int, ...], dict[str, float]]]:
        """Iterate over ``(index, {name: value})`` in C order."""
        names = self.parameter_names
        for idx in np.ndindex(*self.grid_shape):
            yield idx, {nm: float(self.axes[nm][i]) for nm, i in zip(names, idx)}

    def at(self, index: tuple[int, ...] | int) -> control.StateSpace:
        """The frozen LTI model at a grid index (a tuple, or a flat C-order index)."""
        if isinstance(index, (int, np.integer)):
            index = np.unravel_index(int(index), self.grid_shape)
        index = tuple(int(i) for i in index)
        return control.ss(self.A[index], self.B[index], self.C[index], self.D[index])

    def _flat(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        N = self.npoints
        n, m, p = self.nstates, self.ninputs, self.noutputs
        return (
            self.A.reshape(N, n, n),
            self.B.reshape(N, n, m),
            self.C.reshape(N, p, n),
            self.D.reshape(N, p, m),
        )


# ==========================================================================
# Basis functions of the Lyapunov matrices
# ==========================================================================


def _call(fn: Scalar, point: Mapping[str, float]) -> float:
    """Evaluate a scalar or a callable with the parameters it asks for."""
    if not callable(fn):
        return float(fn)
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return float(fn(**point))
    params = sig.parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return float(fn(**point))
    names = [
        p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    ]
    unknown = [nm for nm in names if nm not in point]
    if unknown:
        raise SynthesisError(f"basis function asks for unknown parameter(s) {unknown}; grid has {list(point)}")
    return float(fn(**{nm: point[nm] for nm in names}))


@dataclass(frozen=True)
class BasisFunction:
    """One scalar basis function ``f(rho)`` and its partial derivatives.

    Parameters
    ----------
    value : float or callable
        ``f``; a callable receives, by keyword, the parameters it names
        (``lambda rho: np.cos(rho)``).
    partials : mapping of str to float or callable
        ``d f / d rho_name`` for each parameter ``f`` depends on; omitted
        parameters have a zero partial.  Only their values on the grid are
        used (the rate term of the LMIs).
    label : str
        A name for reports.
    """

    value: Scalar
    partials: Mapping[str, Scalar] = field(default_factory=dict)
    label: str = ""


def constant_basis() -> list[BasisFunction]:
    """The constant basis ``[1]``: a parameter-independent Lyapunov matrix."""
    return [BasisFunction(1.0, {}, "1")]


def polynomial_basis(name: str, degree: int) -> list[BasisFunction]:
    """``[1, rho, rho^2, ..., rho^degree]`` in the parameter ``name`` (LPVTools tutorial)."""
    if not isinstance(degree, (int, np.integer)) or degree < 0:
        raise SynthesisError(f"polynomial_basis: degree must be an integer >= 0, got {degree!r}")
    out = [BasisFunction(1.0, {}, "1")]
    for k in range(1, int(degree) + 1):
        out.append(
            BasisFunction(
                (lambda k: lambda **p: p[name] ** k)(k),
                {name: (lambda k: lambda **p: k * p[name] ** (k - 1))(k)},
                f"{name}^{k}",
            )
        )
    return out


def trigonometric_basis(name: str) -> list[BasisFunction]:
    """``[1, cos(rho), sin(rho)]`` (the basis of the Wu et al. 1996 example)."""
    return [
        BasisFunction(1.0, {}, "1"),
        BasisFunction(lambda **p: math.cos(p[name]), {name: lambda **p: -math.sin(p[name])}, f"cos({name})"),
        BasisFunction(lambda **p: math.sin(p[name]), {name: lambda **p: math.cos(p[name])}, f"sin({name})"),
    ]


BasisLike = Union[None, Sequence[Union[BasisFunction, tuple]]]


def _normalize_basis(basis: BasisLike, names: Sequence[str]) -> list[BasisFunction]:
    if basis is None:
        return constant_basis()
    if isinstance(basis, BasisFunction):
        basis = [basis]
    try:
        items = list(basis)
    except TypeError:
        raise SynthesisError("basis must be a sequence of BasisFunction or (f, partials) pairs") from None
    if not items:
        raise SynthesisError("basis is empty; use constant_basis() for a constant Lyapunov matrix")
    out = []
    for k, b in enumerate(items):
        if isinstance(b, BasisFunction):
            bf = b
        elif isinstance(b, tuple) and 1 <= len(b) <= 2:
            bf = BasisFunction(b[0], dict(b[1]) if len(b) == 2 and b[1] is not None else {})
        elif callable(b) or isinstance(b, (int, float)):
            bf = BasisFunction(b, {})
        else:
            raise SynthesisError(f"basis entry {k} is not a BasisFunction or (f, partials) pair: {b!r}")
        if not isinstance(bf.partials, Mapping):
            raise SynthesisError(f"basis entry {k}: partials must be a mapping name -> derivative")
        for nm in bf.partials:
            if nm not in names:
                raise SynthesisError(f"basis entry {k} has a partial w.r.t. unknown parameter {nm!r}")
        out.append(bf)
    return out


def _evaluate_basis(basis: list[BasisFunction], sys: GriddedLPV) -> tuple[np.ndarray, np.ndarray]:
    """Values ``F[k, j]`` and partials ``dF[k, i, j]`` at the flat grid points ``j``."""
    names = sys.parameter_names
    nb, npar, N = len(basis), len(names), sys.npoints
    F = np.zeros((nb, N))
    dF = np.zeros((nb, npar, N))
    for j, (_, pt) in enumerate(sys.points()):
        for k, b in enumerate(basis):
            F[k, j] = _call(b.value, pt)
            for i, nm in enumerate(names):
                if nm in b.partials:
                    dF[k, i, j] = _call(b.partials[nm], pt)
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(dF))):
        raise SynthesisError("a basis function or partial is NaN or inf on the grid")
    return F, dF


# ==========================================================================
# Rate bounds
# ==========================================================================


def _normalize_rates(rate_bounds: Any, names: Sequence[str]) -> np.ndarray:
    """``(npar, 2)`` array of ``[lo, hi]``; ``[-inf, inf]`` when unbounded."""
    out = np.tile(np.array([-np.inf, np.inf]), (len(names), 1))
    if rate_bounds is None:
        return out
    if isinstance(rate_bounds, Mapping):
        items = dict(rate_bounds)
    else:
        seq = list(rate_bounds)
        if len(names) == 1 and len(seq) == 2 and all(isinstance(x, (int, float, np.number)) for x in seq):
            items = {names[0]: tuple(seq)}
        elif len(seq) == len(names):
            items = dict(zip(names, seq))
        else:
            raise SynthesisError(
                f"rate_bounds must be a dict name -> (lo, hi) or one entry per parameter {list(names)}"
            )
    for nm, rb in items.items():
        if nm not in names:
            raise SynthesisError(f"rate bound for unknown parameter {nm!r}; parameters are {list(names)}")
        i = list(names).index(nm)
        if rb is None:
            continue
        try:
            lo, hi = (float(x) for x in rb)
        except (TypeError, ValueError):
            raise SynthesisError(f"rate bound of {nm!r} must be (lo, hi) or None, got {rb!r}") from None
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise SynthesisError(f"rate bound of {nm!r} must satisfy lo <= hi, got ({lo}, {hi})")
        out[i] = (lo, hi)
    return out


def _rate_vertices(rates: np.ndarray, dFs: Sequence[np.ndarray], names: Sequence[str]) -> tuple[list[int], np.ndarray]:
    """Parameters whose rate enters the LMIs and the vertices of their rate box.

    Returns the indices of the rate-dependent parameters and a ``(nv, npar)``
    array of rate vectors (zero for the other parameters).
    """
    npar = len(names)
    used = []
    for i in range(npar):
        depends = any(np.any(dF[:, i, :] != 0.0) for dF in dFs)
        if not depends:
            continue
        lo, hi = rates[i]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise SynthesisError(
                f"the basis depends on {names[i]!r} but its rate is unbounded; give finite rate_bounds "
                "or use a basis that does not depend on it (constant_basis() for unbounded rates)"
            )
        if lo == 0.0 and hi == 0.0:
            continue
        used.append(i)
    choices = [sorted({rates[i][0], rates[i][1]}) for i in used]
    verts = []
    for combo in itertools.product(*choices):
        v = np.zeros(npar)
        for i, val in zip(used, combo):
            v[i] = val
        verts.append(v)
    return used, np.array(verts).reshape(-1, npar)


# ==========================================================================
# Helpers: solver, scaling, null spaces, eigenvalue certificates
# ==========================================================================


def _check_solver(solver: Any) -> str:
    if not isinstance(solver, str):
        raise SolverError(f"solver must be a cvxpy solver name (str), got {solver!r}")
    s = solver.upper()
    if s not in SDP_SOLVERS:
        raise SolverError(f"unknown or non-SDP solver {solver!r}; choose one of {', '.join(SDP_SOLVERS)}")
    if s not in cp.installed_solvers():
        raise SolverError(f"solver {s} is not installed (installed: {', '.join(cp.installed_solvers())})")
    return s


def _solve(problem: cp.Problem, solver: str, options: dict[str, Any]) -> float:
    t0 = time.perf_counter()
    try:
        problem.solve(solver=solver, **options)
    except cp.error.SolverError as exc:
        raise SolverError(f"{solver} failed: {exc}") from None
    return time.perf_counter() - t0


def _ok(problem: cp.Problem) -> bool:
    return problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def _state_scaling(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """One diagonal scaling ``d`` (``x = diag(d) x~``) for the whole grid.

    SLICOT TB01ID balancing of the element-wise envelope ``max |.|`` of
    ``[A B; C 0]`` over the grid; powers of 2, so the scaling is exact.
    """
    n = A.shape[-1]
    Ae = np.max(np.abs(A), axis=0)
    Be = np.max(np.abs(B), axis=0)
    Ce = np.max(np.abs(C), axis=0)
    try:
        *_, d = slycot.tb01id(n, Be.shape[1], Ce.shape[0], 10.0, Ae.copy(), Be.copy(), Ce.copy(), job="A")
    except Exception:  # pragma: no cover - TB01ID does not fail on finite data
        return np.ones(n)
    d = np.asarray(d, dtype=float)
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        return np.ones(n)
    return d


def _resolve_scaling(scale: Any, A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``scale`` is True (TB01ID on the envelope), False (none) or a positive diagonal."""
    n = A.shape[-1]
    if scale is True:
        return _state_scaling(A, B, C)
    if scale is False or scale is None:
        return np.ones(n)
    try:
        d = np.asarray(scale, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SynthesisError("scale must be True, False or a positive vector of state scalings") from None
    if d.size != n or not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise SynthesisError(f"scale must be a positive finite vector of length {n}, got {scale!r}")
    return d


def _null(M: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the null space of ``M`` (SVD)."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, vt = la.svd(M)
    tol = max(M.shape) * np.finfo(float).eps * (s[0] if s.size else 1.0)
    return vt[int(np.sum(s > tol)):].T


def _annihilator(Bx: np.ndarray, Dz: np.ndarray) -> np.ndarray:
    """A basis ``N`` of the null space of ``[Bx Dz]`` (``Bx`` acts on the states).

    When ``Dz`` has full row rank the basis keeps the state block whole,
    ``N = [[I, 0], [-Dz^+ Bx, U]]`` with ``U`` an orthonormal basis of the null
    space of ``Dz`` (the Riccati-form elimination of Wu et al. / LPVTools):
    the state coordinates, and so the state scaling, keep their meaning in the
    LMI.  Otherwise an orthonormal basis (SVD) is used.
    """
    n = Bx.shape[1]
    if Dz.shape[0] and np.linalg.matrix_rank(Dz) == Dz.shape[0]:
        Dp = la.pinv(Dz)
        U = _null(Dz)
        top = np.hstack([np.eye(n), np.zeros((n, U.shape[1]))])
        bot = np.hstack([-Dp @ Bx, U])
        return np.vstack([top, bot])
    return _null(np.hstack([Bx, Dz]))


def _sym(M: cp.Expression) -> cp.Expression:
    return (M + M.T) / 2


def _min_level(blocks: Sequence[tuple[np.ndarray, np.ndarray]], start: float, rtol: float = 1e-10) -> float:
    """Smallest ``g > 0`` with ``lambda_max(M0 - g G) < 0`` for every ``(M0, G)`` (``G >= 0``).

    ``lambda_max`` is non-increasing in ``g``, so a bisection finds the level;
    ``inf`` when no level up to ``1e8 * start`` works.
    """

    def worst(g: float) -> float:
        return max(float(np.linalg.eigvalsh(0.5 * (M0 + M0.T) - g * G)[-1]) for M0, G in blocks)

    hi = max(float(start), 1e-12)
    k = 0
    while worst(hi) >= 0.0:
        hi *= 2.0
        k += 1
        if k > 90:
            return math.inf
    lo = 0.0
    if worst(lo) < 0.0:
        return 0.0
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if worst(mid) < 0.0:
            hi = mid
        else:
            lo = mid
    return hi


def _hinf(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float = 1e-10) -> float:
    """H-infinity norm of a continuous-time system by SLICOT AB13DD (``inf`` if unstable)."""
    n = A.shape[0]
    if n and np.max(np.linalg.eigvals(A).real) >= 0:
        return math.inf
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    g, _ = slycot.ab13dd("C", "I", "S", "D", n, B.shape[1], C.shape[0], A, np.eye(n), B, C, D, tol=tol)
    return float(g)


def _options(solver: str, solver_options: Mapping[str, Any] | None) -> dict[str, Any]:
    opts = dict(_DEFAULT_OPTIONS.get(solver, {}))
    opts.update(solver_options or {})
    return opts


# ==========================================================================
# Analysis
# ==========================================================================


@dataclass
class LpvNormResult:
    """Result of :func:`lpv_norm`.

    Attributes
    ----------
    gamma : float
        Upper bound on the induced L2 gain, certified for the returned
        Lyapunov matrix by an eigenvalue check of every LMI (grid points x rate
        vertices), independently of the solver's tolerance.
    gamma_solver : float
        The level the solver returned.
    X_blocks : list of ndarray
        Coefficients ``X_k`` of ``X(rho) = sum_k f_k(rho) X_k`` (original state
        coordinates).
    X : ndarray
        ``X(rho)`` on the grid, shape ``grid_shape + (n, n)``.
    basis : list of BasisFunction
    rate_bounds : ndarray
        ``(npar, 2)`` rate box used (``[-inf, inf]`` when unbounded).
    rate_vertices : ndarray
        The rate vectors at which the LMIs were imposed, ``(nv, npar)``.
    solver, status : str
    solve_time : float
        Wall time in the solver [s].
    info : dict
        Diagnostics (scaling, build time, ...).
    """

    gamma: float
    gamma_solver: float
    X_blocks: list[np.ndarray]
    X: np.ndarray
    basis: list[BasisFunction]
    rate_bounds: np.ndarray
    rate_vertices: np.ndarray
    solver: str
    status: str
    solve_time: float
    info: dict[str, Any] = field(default_factory=dict)


def lpv_norm(
    sys: GriddedLPV,
    rate_bounds: Any = None,
    basis: BasisLike = None,
    *,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    scale: bool = True,
    eps: float = 1e-9,
    bound: float | None = None,
) -> LpvNormResult:
    """Induced L2-gain bound of a gridded LPV system (bounded-real LMI).

    Minimizes ``g`` subject to, at every grid point and every vertex of the
    rate box,

        [[A'X + X A + dX/dt, X B, C'], [B'X, -g I, D'], [C, D, -g I]] <= -eps I,
        X(rho) >= eps I,

    with ``X(rho) = sum_k f_k(rho) X_k`` (Wu et al. 1996; LPVTools ``lpvnorm``).

    Parameters
    ----------
    sys : GriddedLPV
        The system (``A`` must be stable at every grid point for a finite bound).
    rate_bounds : dict, sequence or None
        ``{name: (lo, hi)}`` per parameter (``None`` or ``(-inf, inf)``:
        unbounded).  For a single parameter a plain ``(lo, hi)`` is accepted.
    basis : sequence of BasisFunction, optional
        Basis of ``X(rho)``; default ``[1]`` (constant ``X``: the bound holds
        for arbitrarily fast parameter variation).  A basis that depends on a
        parameter needs a finite rate bound for it.
    solver : str
        cvxpy SDP solver (``"CLARABEL"``, ``"SCS"``, ``"CVXOPT"``, ``"MOSEK"``).
    solver_options : dict, optional
        Extra keyword arguments for the solver.
    scale : bool
        Constant diagonal state scaling (TB01ID on the grid envelope) first.
    eps : float
        Margin of the strict inequalities (scaled coordinates).
    bound : float, optional
        Upper bound on the eigenvalues of ``X(rho)`` (scaled coordinates).

    Returns
    -------
    LpvNormResult

    Raises
    ------
    SynthesisError
        Bad input (see :class:`GriddedLPV`, basis, rate bounds).
    SolverError
        Unknown / uninstalled solver, or no usable solution.
    InfeasibleError
        The LMIs are infeasible (e.g. an unstable grid point).

    References
    ----------
    F. Wu et al., Int. J. Robust Nonlinear Control 6 (1996) 983-998, Theorem 3.1.

    Examples
    --------
    >>> import numpy as np
    >>> sys = GriddedLPV({"a": [1.0]}, [[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> round(lpv_norm(sys).gamma, 6)
    1.0
    """
    if not isinstance(sys, GriddedLPV):
        raise SynthesisError(f"lpv_norm expects a GriddedLPV, got {type(sys).__name__}")
    solver = _check_solver(solver)
    options = _options(solver, solver_options)
    names = sys.parameter_names
    bas = _normalize_basis(basis, names)
    rates = _normalize_rates(rate_bounds, names)
    F, dF = _evaluate_basis(bas, sys)
    _, verts = _rate_vertices(rates, [dF], names)
    t0 = time.perf_counter()
    A, B, C, D = sys._flat()
    n, m, p, N = sys.nstates, sys.ninputs, sys.noutputs, sys.npoints
    d = _resolve_scaling(scale, A, B, C)
    As = A * d[None, None, :] / d[None, :, None]  # diag(d)^-1 A diag(d)
    Bs = B / d[None, :, None]
    Cs = C * d[None, None, :]

    nb = len(bas)
    Xk = [cp.Variable((n, n), symmetric=True) for _ in range(nb)]
    g = cp.Variable()
    In, Im, Ip = np.eye(n), np.eye(m), np.eye(p)
    cons = []
    lmi_data = []  # (j, rate coefficient vector) for the certificate
    for j in range(N):
        X = sum(F[k, j] * Xk[k] for k in range(nb))
        cons.append(X >> eps * In)
        if bound is not None:
            cons.append(X << bound * In)
        seen = set()
        for v in verts:
            coef = dF[:, :, j] @ v  # d f_k / dt at this vertex
            key = tuple(np.round(coef, 14))
            if key in seen:
                continue
            seen.add(key)
            lmi_data.append((j, coef))
            Xd = sum(coef[k] * Xk[k] for k in range(nb) if coef[k] != 0.0)
            M11 = As[j].T @ X + X @ As[j]
            if not isinstance(Xd, int):
                M11 = M11 + Xd
            M = cp.bmat([[M11, X @ Bs[j], Cs[j].T], [Bs[j].T @ X, -g * Im, D[j].T], [Cs[j], D[j], -g * Ip]])
            cons.append(_sym(M) << -eps * np.eye(n + m + p))
    prob = cp.Problem(cp.Minimize(g), cons)
    build = time.perf_counter() - t0
    solve_time = _solve(prob, solver, options)
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError(
            f"LPV bounded-real LMIs are infeasible ({solver}: {prob.status}); "
            "is A(rho) stable at every grid point, and is the basis rich enough?"
        )
    if not _ok(prob) or g.value is None:
        raise SolverError(f"{solver} returned no usable solution (status {prob.status})")
    Xv = [0.5 * (x.value + x.value.T) for x in Xk]
    # Certificate: smallest level at which every LMI holds for the returned X.
    blocks = []
    Xgrid_s = np.einsum("kj,kab->jab", F, np.array(Xv))
    if np.min([np.linalg.eigvalsh(Xgrid_s[j])[0] for j in range(N)]) <= 0:
        raise SolverError(f"{solver} returned a Lyapunov matrix that is not positive definite on the grid")
    G = np.zeros((n + m + p, n + m + p))
    G[n:, n:] = np.eye(m + p)
    for j, coef in lmi_data:
        X = Xgrid_s[j]
        Xd = np.einsum("k,kab->ab", coef, np.array(Xv))
        M0 = np.block(
            [
                [As[j].T @ X + X @ As[j] + Xd, X @ Bs[j], Cs[j].T],
                [Bs[j].T @ X, np.zeros((m, m)), D[j].T],
                [Cs[j], D[j], np.zeros((p, p))],
            ]
        )
        blocks.append((M0, G))
    gamma = _min_level(blocks, float(g.value))
    if not math.isfinite(gamma):
        raise SolverError(f"{solver} returned a point that fails the LMI check (status {prob.status})")
    Dm = np.diag(d)
    # X~ = T' X T with T = diag(d)  =>  X = T^-T X~ T^-1
    X_blocks = [Xv_k / np.outer(d, d) for Xv_k in Xv]
    Xgrid = np.einsum("kj,kab->jab", F, np.array(X_blocks)).reshape(sys.grid_shape + (n, n))
    info = {"state_scaling": d, "build_time": build, "n_lmis": len(lmi_data), "T": Dm}
    return LpvNormResult(
        gamma=float(gamma),
        gamma_solver=float(g.value),
        X_blocks=X_blocks,
        X=Xgrid,
        basis=bas,
        rate_bounds=rates,
        rate_vertices=verts,
        solver=solver,
        status=str(prob.status),
        solve_time=solve_time,
        info=info,
    )


# ==========================================================================
# Synthesis
# ==========================================================================


@dataclass
class LpvSynResult:
    """Result of :func:`lpv_synthesis`.

    The controller ``u = +K y`` is given on the grid (arrays of shape
    ``grid_shape + (rows, cols)``) in fixed state coordinates:

        dx_K = (Ak + sum_i nu_i Ak_rate[..., i, :, :]) x_K + Bk y,   u = Ck x_K + Dk y.

    Attributes
    ----------
    gamma : float
        The level the controller is built for, ``(1 + backoff) * gamma_opt``
        (LPVTools' ``Gamma`` with its BackOff method).  Every frozen closed
        loop has ``||T_wz||_inf <= gamma`` (checked, see ``frozen_norms``).
    gamma_opt : float
        The smallest level the LMIs were found feasible for (solver value).
    Ak, Bk, Ck, Dk : ndarray
        The rate-independent controller (the controller at ``nu = 0``).
    Ak_rate : ndarray
        ``grid_shape + (npar, nk, nk)``: rate coefficients of the state matrix
        (zero for parameters without a rate term).
    frozen_norms : ndarray
        ``grid_shape``: AB13DD H-infinity norm of ``lft(P(rho), K(rho))`` at
        each grid point (frozen parameter, ``nu = 0``).
    max_frozen_norm : float
        ``frozen_norms.max()`` (``<= gamma``).
    X_blocks, Y_blocks : list of ndarray
        Basis coefficients of ``X(rho)`` and ``Y(rho)`` (original coordinates).
    basis_x, basis_y : list of BasisFunction
    rate_bounds : ndarray
        ``(npar, 2)``.
    rate_vertices : ndarray
        ``(nv, npar)`` rate vectors at which the LMIs were imposed.
    parameter_names : tuple of str
    solver, status : str
    solve_time : float
        Wall time spent in the solver(s) [s].
    timings : dict
        Wall time per phase [s].
    info : dict
        Diagnostics: certified levels (``gamma_opt_certified``: the projected
        LMIs re-checked by eigenvalues at the returned ``X, Y``;
        ``lpv_gamma_certified``: the closed-loop rate-bounded LMI of the
        rate-dependent controller re-checked on the grid), back-off margin,
        scalings, largest controller pole, ...
    """

    gamma: float
    gamma_opt: float
    Ak: np.ndarray
    Bk: np.ndarray
    Ck: np.ndarray
    Dk: np.ndarray
    Ak_rate: np.ndarray
    frozen_norms: np.ndarray
    max_frozen_norm: float
    X_blocks: list[np.ndarray]
    Y_blocks: list[np.ndarray]
    basis_x: list[BasisFunction]
    basis_y: list[BasisFunction]
    rate_bounds: np.ndarray
    rate_vertices: np.ndarray
    parameter_names: tuple[str, ...]
    solver: str
    status: str
    solve_time: float
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def controller_at(self, index: tuple[int, ...] | int, rate: Mapping[str, float] | None = None) -> control.StateSpace:
        """The controller at a grid index, frozen (``rate=None``) or at a rate ``{name: nu}``."""
        gshape = self.Ak.shape[:-2]
        if isinstance(index, (int, np.integer)):
            index = np.unravel_index(int(index), gshape)
        index = tuple(int(i) for i in index)
        Ak = self.Ak[index].copy()
        for nm, nu in (rate or {}).items():
            if nm not in self.parameter_names:
                raise SynthesisError(f"unknown parameter {nm!r} in rate")
            Ak = Ak + float(nu) * self.Ak_rate[index][self.parameter_names.index(nm)]
        return control.ss(Ak, self.Bk[index], self.Ck[index], self.Dk[index])


def _partition(sys: GriddedLPV, nmeas: Any, ncon: Any) -> dict[str, np.ndarray]:
    for name, v in (("nmeas", nmeas), ("ncon", ncon)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise SynthesisError(f"{name} must be a positive integer, got {v!r}")
    nmeas, ncon = int(nmeas), int(ncon)
    m, p = sys.ninputs, sys.noutputs
    if ncon >= m + 1 or nmeas >= p + 1:
        raise SynthesisError(f"bad partition: plant has {m} inputs and {p} outputs, ncon={ncon}, nmeas={nmeas}")
    nw, nz = m - ncon, p - nmeas
    A, B, C, D = sys._flat()
    return {
        "A": A,
        "B1": B[:, :, :nw],
        "B2": B[:, :, nw:],
        "C1": C[:, :nz, :],
        "C2": C[:, nz:, :],
        "D11": D[:, :nz, :nw],
        "D12": D[:, :nz, nw:],
        "D21": D[:, nz:, :nw],
        "D22": D[:, nz:, nw:],
    }


def _scale_synthesis(M: dict[str, np.ndarray], scale: bool) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Constant diagonal state scaling and unit scaling of ``u`` and ``y``."""
    A = M["A"]
    n = A.shape[-1]
    B = np.concatenate([M["B1"], M["B2"]], axis=2)
    C = np.concatenate([M["C1"], M["C2"]], axis=1)
    d = _resolve_scaling(scale, A, B, C)
    S = {
        "A": A * d[None, None, :] / d[None, :, None],
        "B1": M["B1"] / d[None, :, None],
        "B2": M["B2"] / d[None, :, None],
        "C1": M["C1"] * d[None, None, :],
        "C2": M["C2"] * d[None, None, :],
        "D11": M["D11"],
        "D12": M["D12"],
        "D21": M["D21"],
    }
    if scale is not False:
        cu = np.sqrt(np.max(np.sum(S["B2"] ** 2, axis=1) + np.sum(S["D12"] ** 2, axis=1), axis=0))
        ry = np.sqrt(np.max(np.sum(S["C2"] ** 2, axis=2) + np.sum(S["D21"] ** 2, axis=2), axis=0))
        du = 1.0 / np.where(cu > 0, cu, 1.0)
        dy = 1.0 / np.where(ry > 0, ry, 1.0)
    else:
        du = np.ones(M["B2"].shape[2])
        dy = np.ones(M["C2"].shape[1])
    S["B2"] = S["B2"] * du[None, None, :]
    S["D12"] = S["D12"] * du[None, None, :]
    S["C2"] = dy[None, :, None] * S["C2"]
    S["D21"] = dy[None, :, None] * S["D21"]
    return S, {"d": d, "du": du, "dy": dy}


class _Projected:
    """The rate-bounded projected LMIs in ``X(rho), Y(rho)`` on the grid (cvxpy)."""

    def __init__(self, S, Fx, dFx, Fy, dFy, verts, *, fixed_level: bool, bound: float | None) -> None:
        A, B1, C1, D11 = S["A"], S["B1"], S["C1"], S["D11"]
        N, n = A.shape[0], A.shape[1]
        nw, nz = B1.shape[2], C1.shape[1]
        self.Xk = [cp.Variable((n, n), symmetric=True) for _ in range(Fx.shape[0])]
        self.Yk = [cp.Variable((n, n), symmetric=True) for _ in range(Fy.shape[0])]
        self.eps = cp.Parameter(nonneg=True)
        self.level = cp.Parameter(pos=True) if fixed_level else cp.Variable()
        self.t = cp.Variable() if fixed_level else None
        g = self.level
        margin = self.t if fixed_level else self.eps
        I = np.eye(n)
        cons: list[cp.Constraint] = []
        self.x_lmis: list[tuple[int, np.ndarray]] = []
        self.y_lmis: list[tuple[int, np.ndarray]] = []
        self.NX, self.NY = [], []

        def comb(coefs, mats):
            terms = [c * V for c, V in zip(coefs, mats) if c != 0.0]
            return sum(terms[1:], terms[0]) if terms else None

        for j in range(N):
            NX = _annihilator(S["B2"][j].T, S["D12"][j].T)  # (n + nz) x kx
            NY = _annihilator(S["C2"][j], S["D21"][j])  # (n + nw) x ky
            self.NX.append(NX)
            self.NY.append(NY)
            WX = la.block_diag(NX, np.eye(nw))
            WY = la.block_diag(NY, np.eye(nz))
            X = comb(Fx[:, j], self.Xk)
            Y = comb(Fy[:, j], self.Yk)
            if X is None or Y is None:
                raise SynthesisError(f"every basis function of X (or Y) vanishes at grid point {j}")
            seen = set()
            for v in verts:
                c = dFx[:, :, j] @ v
                key = tuple(np.round(c, 14))
                if key in seen:
                    continue
                seen.add(key)
                self.x_lmis.append((j, c))
                Xd = comb(c, self.Xk)
                M11 = A[j] @ X + X @ A[j].T
                if Xd is not None:
                    M11 = M11 - Xd
                Mx = cp.bmat(
                    [
                        [M11, X @ C1[j].T, B1[j]],
                        [C1[j] @ X, -g * np.eye(nz), D11[j]],
                        [B1[j].T, D11[j].T, -g * np.eye(nw)],
                    ]
                )
                L = WX.T @ _sym(Mx) @ WX
                cons.append(_sym(L) << -margin * np.eye(L.shape[0]))
            seen = set()
            for v in verts:
                c = dFy[:, :, j] @ v
                key = tuple(np.round(c, 14))
                if key in seen:
                    continue
                seen.add(key)
                self.y_lmis.append((j, c))
                Yd = comb(c, self.Yk)
                M11 = A[j].T @ Y + Y @ A[j]
                if Yd is not None:
                    M11 = M11 + Yd
                My = cp.bmat(
                    [
                        [M11, Y @ B1[j], C1[j].T],
                        [B1[j].T @ Y, -g * np.eye(nw), D11[j].T],
                        [C1[j], D11[j], -g * np.eye(nz)],
                    ]
                )
                L = WY.T @ _sym(My) @ WY
                cons.append(_sym(L) << -margin * np.eye(L.shape[0]))
            cpl = cp.bmat([[X, I], [I, Y]])
            cons.append(_sym(cpl) >> (margin if fixed_level else 0.0) * np.eye(2 * n))
            if bound is not None:
                cons += [X << bound * I, Y << bound * I]
        if fixed_level:
            cons.append(self.t <= 1.0)
            self.problem = cp.Problem(cp.Maximize(self.t), cons)
        else:
            self.problem = cp.Problem(cp.Minimize(g), cons)


def _projected_certificate(S, Fx, dFx, Fy, dFy, Xv, Yv, x_lmis, y_lmis, NXs, NYs, start) -> float:
    """Smallest level at which the projected LMIs hold for fixed ``X, Y`` (eigenvalue check)."""
    A, B1, C1, D11 = S["A"], S["B1"], S["C1"], S["D11"]
    n = A.shape[1]
    nw, nz = B1.shape[2], C1.shape[1]
    blocks = []
    for j, c in x_lmis:
        X = np.einsum("k,kab->ab", Fx[:, j], Xv)
        Xd = np.einsum("k,kab->ab", c, Xv)
        M0 = np.block(
            [
                [A[j] @ X + X @ A[j].T - Xd, X @ C1[j].T, B1[j]],
                [C1[j] @ X, np.zeros((nz, nz)), D11[j]],
                [B1[j].T, D11[j].T, np.zeros((nw, nw))],
            ]
        )
        G = la.block_diag(np.zeros((n, n)), np.eye(nz), np.eye(nw))
        W = la.block_diag(NXs[j], np.eye(nw))
        blocks.append((W.T @ M0 @ W, W.T @ G @ W))
    for j, c in y_lmis:
        Y = np.einsum("k,kab->ab", Fy[:, j], Yv)
        Yd = np.einsum("k,kab->ab", c, Yv)
        M0 = np.block(
            [
                [A[j].T @ Y + Y @ A[j] + Yd, Y @ B1[j], C1[j].T],
                [B1[j].T @ Y, np.zeros((nw, nw)), D11[j].T],
                [C1[j], D11[j], np.zeros((nz, nz))],
            ]
        )
        G = la.block_diag(np.zeros((n, n)), np.eye(nw), np.eye(nz))
        W = la.block_diag(NYs[j], np.eye(nz))
        blocks.append((W.T @ M0 @ W, W.T @ G @ W))
    return _min_level(blocks, start)


class _Reconstruction:
    """Per-grid-point SDP for ``Theta~ = [A~_0 B^; C^ D^]`` and ``A~_i`` (compiled once)."""

    def __init__(self, n: int, nw: int, nz: int, nu: int, ny: int, nrate: int, nv: int) -> None:
        self.n, self.nw, self.nz, self.nu, self.ny, self.nrate, self.nv = n, nw, nz, nu, ny, nrate, nv
        mk = 2 * n + nw + nz
        self.mk = mk
        self.Theta = cp.Variable((n + nu, n + ny))
        self.Ai = [cp.Variable((n, n)) for _ in range(nrate)]
        theta = cp.hstack([cp.vec(self.Theta, order="F")] + [cp.vec(a, order="F") for a in self.Ai])
        self.ntheta = (n + nu) * (n + ny) + nrate * n * n
        self.Phi = [cp.Parameter((mk * mk, self.ntheta)) for _ in range(nv)]
        self.psi = [cp.Parameter(mk * mk) for _ in range(nv)]
        self.eps = cp.Parameter(nonneg=True)
        cons = []
        for v in range(nv):
            Mv = cp.reshape(self.Phi[v] @ theta + self.psi[v], (mk, mk), order="F")
            cons.append(_sym(Mv) << -self.eps * np.eye(mk))
        self.problem = cp.Problem(cp.Minimize(cp.norm(theta, 2)), cons)


def _vec_sym_map(Pt: np.ndarray, Q: np.ndarray, mk: int) -> np.ndarray:
    """Matrix of ``Theta -> Pt Theta Q + (Pt Theta Q)'`` acting on ``vec(Theta)`` (column-major)."""
    K1 = np.kron(Q.T, Pt)
    idx = np.arange(mk * mk).reshape(mk, mk, order="F").T.ravel(order="F")
    return K1 + K1[idx]


def _reconstruct_point(rec: _Reconstruction, Sj, X, Y, Xds, Yds, verts_used, level, eps, solver, options):
    """Controller at one grid point (scaled coordinates).

    ``Xds[i]``, ``Yds[i]`` are ``dX/d rho_i``, ``dY/d rho_i`` for the
    rate-dependent parameters; ``verts_used`` the rate vertices restricted to
    them.  Returns ``AK0, [AK_i], BK, CK, DK`` or ``None``.
    """
    A, B1, B2, C1, C2 = Sj["A"], Sj["B1"], Sj["B2"], Sj["C1"], Sj["C2"]
    D11, D12, D21 = Sj["D11"], Sj["D12"], Sj["D21"]
    n, nw, nz, nu, ny = rec.n, rec.nw, rec.nz, rec.nu, rec.ny
    mk = rec.mk
    Z = np.zeros
    Psi0 = np.block(
        [
            [A @ X + X @ A.T, A, B1, (C1 @ X).T],
            [A.T, Y @ A + A.T @ Y, Y @ B1, C1.T],
            [B1.T, B1.T @ Y, -level * np.eye(nw), D11.T],
            [C1 @ X, C1, D11, -level * np.eye(nz)],
        ]
    )
    Pt = np.block([[Z((n, n)), B2], [np.eye(n), Z((n, nu))], [Z((nw, n)), Z((nw, nu))], [Z((nz, n)), D12]])
    Q = np.block([[np.eye(n), Z((n, n)), Z((n, nw)), Z((n, nz))], [Z((ny, n)), C2, D21, Z((ny, nz))]])
    Phi_theta = _vec_sym_map(Pt, Q, mk)
    # A~_i enters as nu_i * [0 ... ; A~_i 0 ...] in block (2, 1) (+ transpose).
    Pa = np.zeros((mk, n))
    Pa[n:2 * n] = np.eye(n)
    Qa = np.zeros((n, mk))
    Qa[:, :n] = np.eye(n)
    Phi_a = _vec_sym_map(Pa, Qa, mk)
    for v in range(rec.nv):
        nu_v = verts_used[v] if rec.nrate else np.zeros(0)
        Psi = Psi0.copy()
        for i in range(rec.nrate):
            Psi[:n, :n] -= nu_v[i] * Xds[i]
            Psi[n:2 * n, n:2 * n] += nu_v[i] * Yds[i]
        rec.Phi[v].value = np.hstack([Phi_theta] + [nu_v[i] * Phi_a for i in range(rec.nrate)])
        rec.psi[v].value = Psi.ravel(order="F")
    rec.eps.value = eps
    try:
        dt = _solve(rec.problem, solver, options)
    except SolverError:
        return None, 0.0
    if not _ok(rec.problem) or rec.Theta.value is None:
        return None, dt
    Th = rec.Theta.value
    At0, Bh, Ch, Dh = Th[:n, :n], Th[:n, n:], Th[n:, :n], Th[n:, n:]
    Ati = [a.value for a in rec.Ai]
    # Recovery with N = I, M = I - X Y (so M' = I - Y X).
    Mt = np.eye(n) - Y @ X  # M'
    DK = Dh
    BK = Bh - Y @ B2 @ DK
    CK = la.solve(Mt.T, (Ch - DK @ C2 @ X).T).T
    inner0 = At0 - Y @ A @ X - Bh @ C2 @ X - Y @ B2 @ Ch + Y @ B2 @ DK @ C2 @ X
    AK0 = la.solve(Mt.T, inner0.T).T
    # A^ = A~ - (dY/dt) X:  the rate part of A_K is (A~_i - dY/d rho_i X) M'^-1.
    AKi = [la.solve(Mt.T, (Ati[i] - Yds[i] @ X).T).T for i in range(rec.nrate)]
    return (AK0, AKi, BK, CK, DK), dt


def _closed_loop(A, B1, B2, C1, C2, D11, D12, D21, D22, AK, BK, CK, DK):
    """``lft(P, K)`` for ``u = +K y`` with a general ``D22``."""
    nu = B2.shape[1]
    E = la.inv(np.eye(nu) - DK @ D22)  # u = E (CK xk + DK C2 x + DK D21 w)
    F = np.eye(D22.shape[0]) + D22 @ E @ DK  # y = F (C2 x + D21 w) + D22 E CK xk
    Acl = np.block([[A + B2 @ E @ DK @ C2, B2 @ E @ CK], [BK @ F @ C2, AK + BK @ D22 @ E @ CK]])
    Bcl = np.vstack([B1 + B2 @ E @ DK @ D21, BK @ F @ D21])
    Ccl = np.hstack([C1 + D12 @ E @ DK @ C2, D12 @ E @ CK])
    Dcl = D11 + D12 @ E @ DK @ D21
    return Acl, Bcl, Ccl, Dcl


def _lpv_certificate(S, Fx, Fy, Xv, Yv, dXv, dYv, ctrl, verts_used, level) -> float:
    """Closed-loop rate-bounded bounded-real check of the rate-dependent controller (scaled data).

    ``P_cl = Pi2 Pi1^-1`` with ``Pi1 = [X I; M' 0]``, ``Pi2 = [I Y; 0 I]``.
    """
    n = S["A"].shape[1]
    nw, nz = S["B1"].shape[2], S["C1"].shape[1]
    blocks = []
    for j, (AK0, AKi, BK, CK, DK) in enumerate(ctrl):
        X = np.einsum("k,kab->ab", Fx[:, j], Xv)
        Y = np.einsum("k,kab->ab", Fy[:, j], Yv)
        Mt = np.eye(n) - Y @ X
        Pi1 = np.block([[X, np.eye(n)], [Mt, np.zeros((n, n))]])
        Pi2 = np.block([[np.eye(n), Y], [np.zeros((n, n)), np.eye(n)]])
        Pi1inv = la.inv(Pi1)
        P = Pi2 @ Pi1inv
        P = 0.5 * (P + P.T)
        if np.linalg.eigvalsh(P)[0] <= 0:
            return math.inf
        for v in verts_used if len(verts_used) else [np.zeros(0)]:
            Xd = sum((v[i] * dXv[i][j] for i in range(len(v))), np.zeros((n, n)))
            Yd = sum((v[i] * dYv[i][j] for i in range(len(v))), np.zeros((n, n)))
            AK = AK0 + sum((v[i] * AKi[i] for i in range(len(v))), np.zeros_like(AK0))
            Md = -Yd @ X - Y @ Xd  # d/dt (M') with N = I
            Pi1d = np.block([[Xd, np.zeros((n, n))], [Md, np.zeros((n, n))]])
            Pi2d = np.block([[np.zeros((n, n)), Yd], [np.zeros((n, n)), np.zeros((n, n))]])
            Pd = Pi2d @ Pi1inv - P @ Pi1d @ Pi1inv
            Pd = 0.5 * (Pd + Pd.T)
            Acl, Bcl, Ccl, Dcl = _closed_loop(
                S["A"][j], S["B1"][j], S["B2"][j], S["C1"][j], S["C2"][j], S["D11"][j], S["D12"][j],
                S["D21"][j], np.zeros((S["C2"].shape[1], S["B2"].shape[2])), AK, BK, CK, DK,
            )
            m0 = 2 * n
            M0 = np.block(
                [
                    [Pd + Acl.T @ P + P @ Acl, P @ Bcl, Ccl.T],
                    [Bcl.T @ P, np.zeros((nw, nw)), Dcl.T],
                    [Ccl, Dcl, np.zeros((nz, nz))],
                ]
            )
            G = la.block_diag(np.zeros((m0, m0)), np.eye(nw), np.eye(nz))
            # Normalise the Lyapunov block (congruence) for a meaningful eigenvalue test.
            sc = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(P)), 1e-300))
            T = np.diag(np.concatenate([sc, np.ones(nw + nz)]))
            blocks.append((T @ M0 @ T, G))
    return _min_level(blocks, level)


def lpv_synthesis(
    sys: GriddedLPV,
    nmeas: int,
    ncon: int,
    rate_bounds: Any = None,
    basis: BasisLike = None,
    *,
    basis_y: BasisLike = None,
    solver: str = "CLARABEL",
    backoff: float = 0.02,
    solver_options: Mapping[str, Any] | None = None,
    scale: bool = True,
    bound: float | None = 1e6,
    eps: float = 1e-8,
    verify: bool = True,
) -> LpvSynResult:
    """Rate-bounded gridded LPV output-feedback synthesis (Wu et al. 1996).

    Minimizes the level ``g`` of the projected LMIs in ``X(rho), Y(rho)`` (see
    the module docstring) over the grid and the rate vertices, then, at
    ``(1 + backoff) * g_opt``, takes the ``X, Y`` with the largest common
    margin on all LMIs (LPVTools' BackOff method, which maximizes the margin
    of the coupling constraint) and reconstructs the controller at every grid
    point.

    Parameters
    ----------
    sys : GriddedLPV
        Generalized plant, inputs ``[w; u]``, outputs ``[z; y]`` (controls and
        measurements last, as ``control.hinfsyn``).  ``D22`` may be nonzero
        (loop shifting); ``B2, C2, D12, D21`` may vary over the grid.
    nmeas, ncon : int
        Number of measurements and controls.
    rate_bounds : dict, sequence or None
        ``{name: (lo, hi)}``; ``None`` / ``(-inf, inf)``: unbounded.
    basis : sequence of BasisFunction, optional
        Basis of ``X(rho)`` (and of ``Y(rho)`` unless ``basis_y`` is given);
        default constant (quadratic, rate-unbounded synthesis).
    basis_y : sequence of BasisFunction, optional
        Separate basis for ``Y(rho)``.
    solver : str
        cvxpy SDP solver name.
    backoff : float
        Relative back-off: the controller is built at
        ``gamma = (1 + backoff) * gamma_opt``.  ``0.02`` reproduces LPVTools'
        ``BackOffFactor = 1.02`` of the Wu et al. example (LPVTools' default is
        larger); ``0`` reconstructs at the optimum (ill-conditioned).
    solver_options : dict, optional
        Extra solver keyword arguments.
    scale : bool
        Constant diagonal state scaling and unit scaling of ``u, y``.
    bound : float or None
        Upper bound on the eigenvalues of ``X`` and ``Y`` (scaled coordinates).
    eps : float
        Margin of the strict LMIs in the minimization (scaled coordinates).
    verify : bool
        Re-check every frozen closed loop with AB13DD (and raise if a norm
        exceeds ``gamma``) and certify the closed-loop rate-bounded LMI.

    Returns
    -------
    LpvSynResult

    Raises
    ------
    SynthesisError
        Bad input, or a reconstructed controller that fails the check.
    SolverError
        Unknown / uninstalled solver or no usable solution.
    InfeasibleError
        The LMIs are infeasible (no controller of this structure exists).

    References
    ----------
    F. Wu, X. H. Yang, A. Packard, G. Becker, Int. J. Robust Nonlinear Control
    6 (1996) 983-998; P. Apkarian, R. J. Adams, IEEE TCST 6 (1998) 21-32;
    P. Gahinet, P. Apkarian, Int. J. Robust Nonlinear Control 4 (1994) 421-448.
    """
    t_start = time.perf_counter()
    if not isinstance(sys, GriddedLPV):
        raise SynthesisError(f"lpv_synthesis expects a GriddedLPV, got {type(sys).__name__}")
    solver = _check_solver(solver)
    options = _options(solver, solver_options)
    if isinstance(backoff, bool) or not (
        isinstance(backoff, (int, float)) and math.isfinite(backoff) and 0 <= backoff <= 10
    ):
        raise SynthesisError(f"backoff must be a number in [0, 10], got {backoff!r}")
    names = sys.parameter_names
    Mfull = _partition(sys, nmeas, ncon)
    bx = _normalize_basis(basis, names)
    by = _normalize_basis(basis_y, names) if basis_y is not None else bx
    rates = _normalize_rates(rate_bounds, names)
    Fx, dFx = _evaluate_basis(bx, sys)
    Fy, dFy = (Fx, dFx) if by is bx else _evaluate_basis(by, sys)
    used, verts = _rate_vertices(rates, [dFx, dFy], names)
    timings = {"build": 0.0, "solve": 0.0, "reconstruct": 0.0, "verify": 0.0}
    info: dict[str, Any] = {"backoff": float(backoff), "rate_parameters": [names[i] for i in used]}

    t0 = time.perf_counter()
    S, sc = _scale_synthesis(Mfull, scale)
    N, n = S["A"].shape[0], S["A"].shape[1]
    nw, nz = S["B1"].shape[2], S["C1"].shape[1]
    nu, ny = S["B2"].shape[2], S["C2"].shape[1]
    info["state_scaling"] = sc["d"]
    stage1 = _Projected(S, Fx, dFx, Fy, dFy, verts, fixed_level=False, bound=bound)
    stage1.eps.value = eps
    timings["build"] += time.perf_counter() - t0
    timings["solve"] += _solve(stage1.problem, solver, options)
    status = str(stage1.problem.status)
    if stage1.problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError(
            f"LPV synthesis LMIs are infeasible ({solver}: {status}); check stabilizability of "
            "(A, B2) and detectability of (C2, A) at every grid point, the rate bounds and the basis"
        )
    if not _ok(stage1.problem) or stage1.level.value is None:
        raise SolverError(f"{solver} returned no usable solution for the LPV synthesis LMIs (status {status})")
    gamma_opt = float(stage1.level.value)
    Xv = np.array([0.5 * (x.value + x.value.T) for x in stage1.Xk])
    Yv = np.array([0.5 * (y.value + y.value.T) for y in stage1.Yk])
    info["stage1_status"] = status
    info["gamma_opt_certified"] = _projected_certificate(
        S, Fx, dFx, Fy, dFy, Xv, Yv, stage1.x_lmis, stage1.y_lmis, stage1.NX, stage1.NY, gamma_opt
    )

    level = gamma_opt * (1.0 + backoff)
    if backoff > 0:
        t0 = time.perf_counter()
        stage2 = _Projected(S, Fx, dFx, Fy, dFy, verts, fixed_level=True, bound=bound)
        stage2.level.value = level
        timings["build"] += time.perf_counter() - t0
        try:
            timings["solve"] += _solve(stage2.problem, solver, options)
            ok2 = _ok(stage2.problem) and stage2.t.value is not None and stage2.t.value > 0
        except SolverError:
            ok2 = False
        info["stage2_status"] = str(stage2.problem.status)
        if ok2:
            Xv = np.array([0.5 * (x.value + x.value.T) for x in stage2.Xk])
            Yv = np.array([0.5 * (y.value + y.value.T) for y in stage2.Yk])
            info["margin"] = float(stage2.t.value)
            status = str(stage2.problem.status)
    # Lyapunov matrices and their partial derivatives on the grid (scaled coordinates).
    Xg = np.einsum("kj,kab->jab", Fx, Xv)
    Yg = np.einsum("kj,kab->jab", Fy, Yv)
    dXg = [np.einsum("kj,kab->jab", dFx[:, i, :], Xv) for i in used]
    dYg = [np.einsum("kj,kab->jab", dFy[:, i, :], Yv) for i in used]
    verts_used = verts[:, used] if used else np.zeros((1, 0))
    nv = verts_used.shape[0]

    # -- reconstruction, point by point ------------------------------------
    t0 = time.perf_counter()
    rec = _Reconstruction(n, nw, nz, nu, ny, len(used), nv)
    margin = info.get("margin", 0.0)
    eps_rec = max(min(1e-3 * margin, 1e-6), 1e-10) if margin > 0 else 1e-9
    ctrl = []
    for j in range(N):
        Sj = {k: S[k][j] for k in S}
        lev = level
        out = None
        for attempt in range(6):
            out, dt = _reconstruct_point(
                rec, Sj, Xg[j], Yg[j], [d[j] for d in dXg], [d[j] for d in dYg], verts_used, lev, eps_rec,
                solver, options,
            )
            timings["solve"] += dt
            if out is not None:
                break
            lev *= 1.0 + 10.0 ** (attempt - 6)
        if out is None:
            raise SynthesisError(
                f"controller reconstruction failed at grid point {np.unravel_index(j, sys.grid_shape)} "
                f"({solver}: {rec.problem.status}); try a larger backoff"
            )
        if lev > level:
            info.setdefault("reconstruction_level_raised", {})[j] = lev
            level = max(level, lev)
        ctrl.append(out)
    timings["reconstruct"] = time.perf_counter() - t0 - 0.0

    # -- undo the u / y scaling, loop-shift D22 --------------------------------
    du, dy = sc["du"], sc["dy"]
    D22 = Mfull["D22"]
    nk = n
    gshape = sys.grid_shape
    npar = len(names)
    Ak = np.zeros((N, nk, nk))
    Akr = np.zeros((N, npar, nk, nk))
    Bk = np.zeros((N, nk, ny))
    Ck = np.zeros((N, nu, nk))
    Dk = np.zeros((N, nu, ny))
    for j, (AK0, AKi, BK, CK, DK) in enumerate(ctrl):
        BKo = BK * dy[None, :]
        CKo = du[:, None] * CK
        DKo = du[:, None] * DK * dy[None, :]
        if np.any(D22[j] != 0):
            # K0 designed for y0 = y - D22 u:  u = (I + DK0 D22)^-1 (CK0 xk + DK0 y).
            E = la.inv(np.eye(nu) + DKo @ D22[j])
            AK0 = AK0 - BKo @ D22[j] @ E @ CKo
            BKo, CKo, DKo = BKo - BKo @ D22[j] @ E @ DKo, E @ CKo, E @ DKo
        Ak[j] = AK0
        for i, pi in enumerate(used):
            Akr[j, pi] = AKi[i]
        Bk[j], Ck[j], Dk[j] = BKo, CKo, DKo
    poles = np.concatenate([np.linalg.eigvals(Ak[j]) for j in range(N)])
    info["max_controller_pole"] = float(np.max(np.abs(poles)))
    info["cond_coupling"] = float(
        max(np.linalg.cond(np.block([[Xg[j], np.eye(n)], [np.eye(n), Yg[j]]])) for j in range(N))
    )

    # -- independent checks ----------------------------------------------------
    t0 = time.perf_counter()
    frozen = np.full(N, math.nan)
    if verify:
        for j in range(N):
            Acl, Bcl, Ccl, Dcl = _closed_loop(
                Mfull["A"][j], Mfull["B1"][j], Mfull["B2"][j], Mfull["C1"][j], Mfull["C2"][j],
                Mfull["D11"][j], Mfull["D12"][j], Mfull["D21"][j], D22[j], Ak[j], Bk[j], Ck[j], Dk[j],
            )
            frozen[j] = _hinf(Acl, Bcl, Ccl, Dcl)
            if not math.isfinite(frozen[j]):
                raise SynthesisError(
                    f"the reconstructed controller does not stabilise the frozen plant at grid point "
                    f"{np.unravel_index(j, gshape)}"
                )
        if float(np.max(frozen)) > level * (1.0 + 1e-6):
            raise SynthesisError(
                f"frozen-point closed-loop norm {np.max(frozen):.6g} exceeds the LPV level {level:.6g}"
            )
        try:
            info["lpv_gamma_certified"] = _lpv_certificate(S, Fx, Fy, Xv, Yv, dXg, dYg, ctrl, verts_used, level)
        except (la.LinAlgError, ValueError):
            info["lpv_gamma_certified"] = math.inf
    timings["verify"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start

    d = sc["d"]
    X_blocks = [x * np.outer(d, d) for x in Xv]  # X = T X~ T'
    Y_blocks = [y / np.outer(d, d) for y in Yv]  # Y = T^-T Y~ T^-1
    return LpvSynResult(
        gamma=float(level),
        gamma_opt=gamma_opt,
        Ak=Ak.reshape(gshape + (nk, nk)),
        Bk=Bk.reshape(gshape + (nk, ny)),
        Ck=Ck.reshape(gshape + (nu, nk)),
        Dk=Dk.reshape(gshape + (nu, ny)),
        Ak_rate=Akr.reshape(gshape + (npar, nk, nk)),
        frozen_norms=frozen.reshape(gshape),
        max_frozen_norm=float(np.max(frozen)) if verify else math.nan,
        X_blocks=X_blocks,
        Y_blocks=Y_blocks,
        basis_x=bx,
        basis_y=by,
        rate_bounds=rates,
        rate_vertices=verts,
        parameter_names=names,
        solver=solver,
        status=status,
        solve_time=float(timings["solve"]),
        timings=timings,
        info=info,
    )
