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
block is kept whole).  When ``D12`` has full column rank the basis is chosen as
``[[I, 0], [-pinv(D12') B2', U]]``, which keeps the state block whole: the
conditions are then exactly LPVTools' X- and Y-conditions (``A - B2 C12``,
``-B2 B2'``, ``A - B12 C2``, ...) written with the level ``g`` instead of ``1/g``
(``X_LPVTools = X / g``); likewise for ``D21``.  Rank-deficient ``D12`` / ``D21``
(e.g. the paper axis, ``D12 = 0``) fall back to an orthonormal basis: no rank
condition is needed.  ``X`` multiplies ``A`` from the right and enters with
``-dX/dt``, ``Y`` from the left with ``+dY/dt``.

Controller reconstruction
-------------------------
The closed-loop Lyapunov matrix is ``P_cl = [[I, Y], [0, N']] [[X, I], [M', 0]]^-1``
with ``M N' = I - X Y`` and a *constant* ``N`` (the balanced SVD split of
``I - X Y`` at the central grid point).  A constant ``N`` keeps the controller's
state coordinates fixed as ``rho`` moves, and then ``dM/dt N' = -dX/dt Y - X dY/dt``
exactly.  The congruence with ``[[X, I], [M', 0]]`` turns the closed-loop
bounded-real lemma into an LMI that is affine in ``Theta~ = [A~ B^; C^ D^]``,

    [[A X + X A' - dX/dt, A, B1, (C1 X)'], [A', Y A + A'Y + dY/dt, Y B1, C1'],
     [B1', B1'Y, -g I, D11'], [C1 X, C1, D11, -g I]] + sym(Pt' Theta~ Q) < 0,

with ``A~ = A^ + (dY/dt) X`` and the usual change of variables

    A^ = N A_K M' + N B_K C2 X + Y B2 C_K M' + Y (A + B2 D_K C2) X,
    B^ = N B_K + Y B2 D_K,   C^ = C_K M' + D_K C2 X,   D^ = D_K.

One small SDP (all grid points at once; they are independent) finds at every
point ``B^, C^, D^`` and an ``A~`` affine in the rate, ``A~(nu) = A~_0 + sum_i
nu_i A~_i``, satisfying that LMI at all rate vertices, with the smallest norm
(which keeps the controller moderate).  The controller is then affine in the
rate, as LPVTools' rate-dependent controller (``rhoDot`` in its tutorial):

    A_K(rho, nu) = A_K(rho) + sum_i nu_i A_K,i(rho),   B_K(rho), C_K(rho), D_K(rho).

**What is returned.**  :class:`LpvSynResult` gives the rate-independent part
``Ak`` (the controller at ``nu = 0``) as *the* controller -- the usual practice
(a scheduler that does not measure ``d rho / dt``; the frozen-point analysis of
Wu 1996 and of the LPVTools tutorial).  It is certified point by point: every
frozen closed loop has ``||T_wz||_inf <= gamma``, re-checked with AB13DD.  The
rate coefficients ``Ak_rate`` complete it to the rate-dependent controller that
carries the full rate-bounded guarantee, which is re-checked on the grid
(``gamma_certified``: the closed-loop LMI evaluated from the recovered
controller matrices, at every grid point and rate vertex).

Because the reconstruction is done point by point with exact LMIs, it does not
need ``B2, C2, D12, D21`` to be parameter independent (Wu's and Apkarian-Adams'
explicit formulas do); they may vary over the grid.

Conditioning
------------
All coordinate changes are constant over the grid (a parameter-dependent
change would add derivative terms): the control and measurement channels are
normalised by their feedthrough (``D12`` columns, ``D21`` rows -- LPVTools'
orthogonalisation ``u = 280 u~`` in the Wu et al. example), then a diagonal
state scaling (SLICOT TB01ID balancing of the element-wise envelope of
``[A B; C 0]`` over the grid, powers of 2) and a frequency scaling ``s = w0 s~``
(rates ``nu / w0``) are applied, and the eigenvalues of ``X`` and ``Y`` are
bounded (``bound``) in those coordinates.  The reference case
``lpvtools_grid_synthesis_wu96`` fails without this diagonal state scaling.
Near the optimum some directions of ``X`` (states not seen by ``z``) or ``Y``
(states not driven by ``w``) want to grow without bound; Clarabel then stops
at "almost solved" iterates, which are accepted because nothing the solver
returns is trusted alone: the LMIs are re-checked with ``numpy.linalg.eigvalsh``
at the returned point, and every frozen closed loop with SLICOT AB13DD.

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
from typing import Any

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as la
import slycot

from ..errors import InfeasibleError, SolverError, SynthesisError
from .sdp import check_solver, null_space, solve, solved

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
]

_DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    # The gridded LPV LMIs are badly conditioned near the optimum (Lyapunov
    # directions that want to grow without bound): accept Clarabel's
    # "almost solved" iterates; every returned point is re-checked by
    # eigenvalues anyway.
    "CLARABEL": {
        "reduced_tol_gap_rel": 1e-3,
        "reduced_tol_gap_abs": 1e-3,
        "reduced_tol_feas": 1e-6,
        "reduced_tol_ktratio": 1e-3,
    },
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200_000},
    "CVXOPT": {"kktsolver": "robust", "abstol": 1e-10, "reltol": 1e-9, "feastol": 1e-10, "max_iters": 200},
    "MOSEK": {},
}

Scalar = float | Callable[..., float]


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
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    names = [p.name for p in params if p.kind in kinds]
    unknown = [nm for nm in names if nm not in point]
    if unknown:
        raise SynthesisError(
            f"basis function asks for unknown parameter(s) {unknown}; the grid has {list(point)}"
        )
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

    def power(k: int) -> Callable[..., float]:
        return lambda **p: p[name] ** k

    def dpower(k: int) -> Callable[..., float]:
        return lambda **p: k * p[name] ** (k - 1)

    out = [BasisFunction(1.0, {}, "1")]
    for k in range(1, int(degree) + 1):
        out.append(BasisFunction(power(k), {name: dpower(k)}, f"{name}^{k}"))
    return out


def trigonometric_basis(name: str) -> list[BasisFunction]:
    """``[1, cos(rho), sin(rho)]`` (the basis of the Wu et al. 1996 example)."""
    return [
        BasisFunction(1.0, {}, "1"),
        BasisFunction(lambda **p: math.cos(p[name]), {name: lambda **p: -math.sin(p[name])}, f"cos({name})"),
        BasisFunction(lambda **p: math.sin(p[name]), {name: lambda **p: math.cos(p[name])}, f"sin({name})"),
    ]


BasisLike = Sequence[BasisFunction | tuple] | BasisFunction | None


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


def _rate_vertices(
    rates: np.ndarray, dFs: Sequence[np.ndarray], names: Sequence[str]
) -> tuple[list[int], np.ndarray]:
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


def _frequency_scale(A: np.ndarray) -> float:
    """``w0``: power of 2 nearest the geometric mean of the extreme pole moduli over the grid."""
    ev = np.abs(np.concatenate([np.linalg.eigvals(a) for a in A]))
    ev = ev[ev > 1e-9 * max(1.0, float(ev.max(initial=0.0)))]
    if ev.size == 0:
        return 1.0
    return float(2.0 ** np.round(0.5 * (np.log2(ev.min()) + np.log2(ev.max()))))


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
        U = null_space(Dz)
        top = np.hstack([np.eye(n), np.zeros((n, U.shape[1]))])
        bot = np.hstack([-Dp @ Bx, U])
        return np.vstack([top, bot])
    return null_space(np.hstack([Bx, Dz]))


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
    frozen_norms : ndarray
        ``grid_shape``: H-infinity norm (SLICOT AB13DD) of every frozen model,
        a lower bound of the LPV gain when constant trajectories are allowed.
    max_frozen_norm : float
        Their maximum (``<= gamma``).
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
    frozen_norms: np.ndarray
    max_frozen_norm: float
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
    scale: bool | np.ndarray = True,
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
    scale : bool or array_like
        ``True``: constant diagonal state scaling (TB01ID on the grid
        envelope), frequency scaling ``s = w0 s~`` (rates ``nu / w0``) and gain
        normalisation by the largest frozen-point norm, none of which changes
        the bound; a positive vector: that diagonal state scaling
        ``x = diag(d) x~`` (with the other two); ``False``: none.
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
    F. Wu, X. H. Yang, A. Packard, G. Becker, Int. J. Robust Nonlinear Control
    6 (1996) 983-998 (the parameter-dependent bounded-real lemma); LPVTools
    ``lpvnorm`` (Hjartarson, Seiler & Packard 2015).

    Examples
    --------
    >>> import numpy as np
    >>> sys = GriddedLPV({"a": [1.0]}, [[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> round(lpv_norm(sys).gamma, 6)
    1.0
    """
    if not isinstance(sys, GriddedLPV):
        raise SynthesisError(f"lpv_norm expects a GriddedLPV, got {type(sys).__name__}")
    solver = check_solver(solver)
    options = _options(solver, solver_options)
    names = sys.parameter_names
    bas = _normalize_basis(basis, names)
    rates = _normalize_rates(rate_bounds, names)
    F, dF = _evaluate_basis(bas, sys)
    _, verts = _rate_vertices(rates, [dF], names)
    t0 = time.perf_counter()
    A, B, C, D = sys._flat()
    n, m, p, N = sys.nstates, sys.ninputs, sys.noutputs, sys.npoints
    # Frozen-point norms (AB13DD): a lower bound of the LPV gain, and its scale.
    frozen = np.array([_hinf(A[j], B[j], C[j], D[j]) for j in range(N)])
    if not np.all(np.isfinite(frozen)):
        bad = np.unravel_index(int(np.argmax(~np.isfinite(frozen))), sys.grid_shape)
        raise InfeasibleError(f"A is not stable at grid point {bad}: the LPV gain is unbounded")
    d = _resolve_scaling(scale, A, B, C)
    w0 = _frequency_scale(A) if scale is not False else 1.0
    # Gain normalisation: B, C / sqrt(a), D / a with a ~ the largest frozen norm, so that the
    # level of the LMIs is ~ 1 (gamma = a * g~, X unchanged).
    a = 1.0
    if scale is not False:
        crude = max(
            float(np.linalg.norm(C[j], 2) * np.linalg.norm(B[j], 2) / max(np.linalg.norm(A[j], 2), 1e-300))
            + float(np.linalg.norm(D[j], 2))
            for j in range(N)
        )
        fmax = float(np.max(frozen))
        a = fmax if fmax > 1e-3 * crude else (crude if crude > 0 else 1.0)
    sw = 1.0 / math.sqrt(w0 * a)
    # x = diag(d) x~ and s = w0 s~ (the rates become nu / w0); X~ = diag(d) X diag(d).
    As = A * d[None, None, :] / d[None, :, None] / w0
    Bs = B / d[None, :, None] * sw
    Cs = C * d[None, None, :] * sw
    D = D / a
    verts_s = verts / w0

    nb = len(bas)
    Xk = [cp.Variable((n, n), symmetric=True) for _ in range(nb)]
    z = cp.hstack([cp.vec(x, order="F") for x in Xk])
    g = cp.Variable()
    In = np.eye(n)
    mk = n + m + p
    E1 = np.zeros((mk, n))
    E1[:n] = np.eye(n)
    E2 = np.zeros((mk, m))
    E2[n : n + m] = np.eye(m)
    phig = -np.diag(np.r_[np.zeros(n), np.ones(m + p)]).ravel(order="F")
    cons = []
    maps = []  # (Phi, c) of every LMI, for the certificate
    for j in range(N):
        X = sum(F[k, j] * Xk[k] for k in range(nb))
        cons.append(X >> eps * In)
        if bound is not None:
            cons.append(X << bound * In)
        # vec of [[A'X + X A, X B, C'], [B'X, 0, D'], [C, D, 0]] and of the rate term E1 Xd E1'.
        PhiG = (
            np.kron(E1 @ As[j].T, E1)
            + np.kron(E1, E1 @ As[j].T)
            + np.kron(E2 @ Bs[j].T, E1)
            + np.kron(E1, E2 @ Bs[j].T)
        )
        PhiH = np.kron(E1, E1)
        cmat = np.zeros((mk, mk))
        cmat[n + m :, :n] = Cs[j]
        cmat[n + m :, n : n + m] = D[j]
        c = (cmat + cmat.T).ravel(order="F")
        seen = set()
        for v in verts_s:
            coef = dF[:, :, j] @ v  # d f_k / dt at this vertex
            key = tuple(np.round(coef, 14))
            if key in seen:
                continue
            seen.add(key)
            Phi = np.hstack([F[k, j] * PhiG + coef[k] * PhiH for k in range(nb)])
            maps.append((Phi, c))
            cons.append(_sym(_unvec(Phi @ z + g * phig + c, mk)) << -eps * np.eye(mk))
    prob = cp.Problem(cp.Minimize(g), cons)
    build = time.perf_counter() - t0
    solve_time = solve(prob, solver, options)
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError(
            f"LPV bounded-real LMIs are infeasible ({solver}: {prob.status}); "
            "is A(rho) stable at every grid point, and is the basis rich enough?"
        )
    if not solved(prob) or g.value is None:
        raise SolverError(
            f"{solver} returned no usable solution (status {prob.status}); the LMIs may be infeasible "
            "(no Lyapunov matrix in this basis: try a richer basis or finite rate bounds)"
        )
    Xv = np.array([0.5 * (x.value + x.value.T) for x in Xk])
    # Certificate: the smallest level at which every LMI holds for the returned X.
    Xgrid_s = np.einsum("kj,kab->jab", F, Xv)
    if min(np.linalg.eigvalsh(Xgrid_s[j])[0] for j in range(N)) <= 0:
        raise SolverError(f"{solver} returned a Lyapunov matrix that is not positive definite on the grid")
    zv = np.concatenate([x.ravel(order="F") for x in Xv])
    G = -_unvec(phig, mk)
    gamma = _min_level([(_unvec(Phi @ zv + c, mk), G) for Phi, c in maps], float(g.value))
    if not math.isfinite(gamma):
        raise SolverError(f"{solver} returned a point that fails the LMI check (status {prob.status})")
    # X~ = T' X T with T = diag(d)  =>  X = T^-T X~ T^-1; the frequency and gain
    # normalisations leave X unchanged in the original bounded-real LMI.
    X_blocks = [x / np.outer(d, d) for x in Xv]
    Xgrid = np.einsum("kj,kab->jab", F, np.array(X_blocks)).reshape(sys.grid_shape + (n, n))
    info = {
        "state_scaling": d,
        "frequency_scaling": w0,
        "gain_scaling": a,
        "build_time": build,
        "n_lmis": len(maps),
    }
    return LpvNormResult(
        gamma=float(gamma * a),
        gamma_solver=float(g.value) * a,
        frozen_norms=frozen.reshape(sys.grid_shape),
        max_frozen_norm=float(np.max(frozen)),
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
        The LMI level the controller is built for, ``(1 + backoff) *
        gamma_opt`` (LPVTools' ``Gamma`` with its BackOff method): the
        induced L2-gain bound of the closed loop with the rate-dependent
        controller on the grid and the rate box.  Checked independently:
        every frozen closed loop has ``||T_wz||_inf <= gamma`` (AB13DD, see
        ``frozen_norms``; a violation raises).
    gamma_opt : float
        The smallest level the LMIs were found feasible for (solver value).
    gamma_certified : float
        The smallest level at which the closed-loop rate-bounded bounded-real
        LMI holds for the returned rate-dependent controller and the
        closed-loop Lyapunov matrix built from ``X, Y``, re-checked by
        eigenvalues at every grid point and rate vertex (``<= gamma`` up to
        solver round-off; ``nan`` when ``verify=False``).
    Ak, Bk, Ck, Dk : ndarray
        The rate-independent controller (the controller at ``nu = 0``).
    Ak_rate : ndarray
        ``grid_shape + (npar, nk, nk)``: rate coefficients of the state matrix
        (zero for parameters without a rate term).
    frozen_norms : ndarray
        ``grid_shape``: AB13DD H-infinity norm of ``lft(P(rho), K(rho))`` at
        each grid point (frozen parameter, ``nu = 0``, controller ``Ak, Bk,
        Ck, Dk``).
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
        Diagnostics: ``gamma_opt_certified`` (the level the first-stage
        ``X, Y`` satisfy, by eigenvalues; above ``gamma_opt`` when the solver
        stopped at an inaccurate iterate), ``gamma_xy_certified`` (the same
        for the back-off ``X, Y``), ``reconstruction_level``, ``margin`` (of the
        back-off stage), ``scaling`` (``d``, ``du``, ``dy``, ``w0``), ``N`` (the
        constant factor of ``M N' = I - X Y``, original coordinates: with
        ``X(rho), Y(rho)`` it defines the closed-loop Lyapunov matrix),
        ``stage1_status``, ``stage2_status``, ``max_controller_pole``,
        ``cond_coupling``.
    """

    gamma: float
    gamma_opt: float
    gamma_certified: float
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

    def controller_at(
        self, index: tuple[int, ...] | int, rate: Mapping[str, float] | None = None
    ) -> control.StateSpace:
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
        raise SynthesisError(
            f"bad partition: the plant has {m} inputs and {p} outputs, ncon={ncon}, nmeas={nmeas}"
        )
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


def _channel_scaling(Dm: np.ndarray, Bm: np.ndarray, axis: int) -> np.ndarray:
    """Diagonal scaling of control (``axis=1``: columns) or measurement (``axis=0``: rows) channels.

    Each channel is normalised by the largest (over the grid) norm of its
    feedthrough (``D12`` column / ``D21`` row), so that the feedthrough is
    ~ orthonormal as in LPVTools' orthogonalisation; a channel without
    feedthrough is normalised by its ``B2`` column / ``C2`` row instead.
    """
    red = 1 if axis == 1 else 2
    dn = np.sqrt(np.max(np.sum(Dm**2, axis=red), axis=0)) if Dm.size else np.zeros(Bm.shape[3 - red])
    bn = np.sqrt(np.max(np.sum(Bm**2, axis=red), axis=0))
    ref = np.where(dn > 1e-12 * np.maximum(bn, 1e-300), dn, bn)
    return 1.0 / np.where(ref > 0, ref, 1.0)


def _scale_synthesis(M: dict[str, np.ndarray], scale: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Conditioning of the gridded plant (all transformations constant over the grid).

    ``u = du * u~`` and ``y~ = dy * y`` (diagonal, :func:`_channel_scaling`),
    a diagonal state scaling ``x = diag(d) x~`` (TB01ID on the envelope of
    ``[A B; C 0]`` of the channel-normalised plant, rounded to powers of 2)
    and a frequency scaling ``s = w0 s~`` (the geometric mean of the extreme
    pole moduli over the grid); the rates scale as ``nu~ = nu / w0``.
    """
    A = M["A"]
    if scale is False or scale is None:
        du = np.ones(M["B2"].shape[2])
        dy = np.ones(M["C2"].shape[1])
        w0 = 1.0
    else:
        du = _channel_scaling(M["D12"], M["B2"], axis=1)
        dy = _channel_scaling(M["D21"], M["C2"], axis=0)
        w0 = _frequency_scale(A)
    B2 = M["B2"] * du[None, None, :]
    D12 = M["D12"] * du[None, None, :]
    C2 = dy[None, :, None] * M["C2"]
    D21 = dy[None, :, None] * M["D21"]
    if scale is True:
        B = np.concatenate([M["B1"], B2], axis=2)
        C = np.concatenate([M["C1"], C2], axis=1)
        d = _state_scaling(A, B, C)
        d = 2.0 ** np.round(np.log2(d))
    else:
        d = _resolve_scaling(scale, A, M["B1"], M["C1"])
    sw = 1.0 / math.sqrt(w0)
    S = {
        "A": A * d[None, None, :] / d[None, :, None] / w0,
        "B1": M["B1"] / d[None, :, None] * sw,
        "B2": B2 / d[None, :, None] * sw,
        "C1": M["C1"] * d[None, None, :] * sw,
        "C2": C2 * d[None, None, :] * sw,
        "D11": M["D11"],
        "D12": D12,
        "D21": D21,
    }
    return S, {"d": d, "du": du, "dy": dy, "w0": w0}


def _unvec(v: Any, m: int) -> Any:
    """Column-major reshape of a length ``m*m`` vector to ``(m, m)`` (numpy or cvxpy)."""
    if isinstance(v, np.ndarray):
        return v.reshape(m, m, order="F")
    return cp.reshape(v, (m, m), order="F")


def _x_lmi_maps(A, B1, C1, D11, W, nz, nw):
    """``vec(L) = Phi_G vec(X) - Phi_H vec(dX/dt) + g phi_g + c`` for the X-condition.

    ``L = W' [[A X + X A' - dX/dt, X C1', B1], [C1 X, -g I, D11], [B1', D11', -g I]] W``
    with the rows of ``W`` ordered ``(x, z, w)``.
    """
    n = A.shape[0]
    Wx, Wz, Ww = W[:n], W[n : n + nz], W[n + nz :]
    PhiG = (
        np.kron(Wx.T, Wx.T @ A)
        + np.kron(Wx.T @ A, Wx.T)
        + np.kron(Wz.T @ C1, Wx.T)
        + np.kron(Wx.T, Wz.T @ C1)
    )
    PhiH = np.kron(Wx.T, Wx.T)
    phig = -(Wz.T @ Wz + Ww.T @ Ww).ravel(order="F")
    K = Wx.T @ B1 @ Ww + Wz.T @ D11 @ Ww
    c = (K + K.T).ravel(order="F")
    return PhiG, PhiH, phig, c


def _y_lmi_maps(A, B1, C1, D11, W, nw, nz):
    """``vec(L) = Phi_G vec(Y) + Phi_H vec(dY/dt) + g phi_g + c`` for the Y-condition.

    ``L = W' [[A'Y + Y A + dY/dt, Y B1, C1'], [B1'Y, -g I, D11'], [C1, D11, -g I]] W``
    with the rows of ``W`` ordered ``(x, w, z)``.
    """
    n = A.shape[0]
    Vx, Vw, Vz = W[:n], W[n : n + nw], W[n + nw :]
    PhiG = (
        np.kron(Vx.T, Vx.T @ A.T)
        + np.kron(Vx.T @ A.T, Vx.T)
        + np.kron(Vw.T @ B1.T, Vx.T)
        + np.kron(Vx.T, Vw.T @ B1.T)
    )
    PhiH = np.kron(Vx.T, Vx.T)
    phig = -(Vw.T @ Vw + Vz.T @ Vz).ravel(order="F")
    K = Vx.T @ C1.T @ Vz + Vw.T @ D11.T @ Vz
    c = (K + K.T).ravel(order="F")
    return PhiG, PhiH, phig, c


class _Projected:
    """The rate-bounded projected LMIs in ``X(rho), Y(rho)`` on the grid (cvxpy).

    Every LMI is written ``vec(L) = Phi z + g phi_g + c`` with ``z`` the stacked
    ``vec`` of the basis coefficients (fast to compile; the same numeric maps
    serve the eigenvalue certificate).  Two uses, two compiled problems (a
    single template would need a finite upper bound on ``g`` in the first
    stage, which ruins the solver's scaling):

    * ``fixed_level=False``: ``minimize(g)`` with every LMI ``<= -eps I``;
    * ``fixed_level=True`` (back-off): ``g = level`` and ``maximize(t)``, the
      common margin of all LMIs and of the coupling constraint, ``t <= 1``.
    """

    def __init__(self, S, Fx, dFx, Fy, dFy, verts, *, fixed_level: bool, bound: float | None) -> None:
        A, B1, C1, D11 = S["A"], S["B1"], S["C1"], S["D11"]
        N, n = A.shape[0], A.shape[1]
        nw, nz = B1.shape[2], C1.shape[1]
        nbx, nby = Fx.shape[0], Fy.shape[0]
        self.Xk = [cp.Variable((n, n), symmetric=True) for _ in range(nbx)]
        self.Yk = [cp.Variable((n, n), symmetric=True) for _ in range(nby)]
        zx = cp.hstack([cp.vec(x, order="F") for x in self.Xk])
        zy = cp.hstack([cp.vec(y, order="F") for y in self.Yk])
        self.fixed_level = fixed_level
        self.eps = cp.Parameter(nonneg=True)
        if fixed_level:
            self.g = cp.Parameter(pos=True)
            self.t = cp.Variable()
        else:
            self.g = cp.Variable()
            self.t = self.eps
        g, t = self.g, self.t
        I = np.eye(n)
        cons: list[cp.Constraint] = [self.t <= 1.0] if fixed_level else []
        #: numeric maps (kind, point, Phi, phi_g, c, size) of every LMI, for the certificate
        self.maps: list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray, int]] = []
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
            if not np.any(Fx[:, j] != 0) or not np.any(Fy[:, j] != 0):
                raise SynthesisError(f"every basis function of X (or Y) vanishes at grid point {j}")
            for kind, W, F, dF, z, lmi_map in (
                ("X", WX, Fx, dFx, zx, _x_lmi_maps(A[j], B1[j], C1[j], D11[j], WX, nz, nw)),
                ("Y", WY, Fy, dFy, zy, _y_lmi_maps(A[j], B1[j], C1[j], D11[j], WY, nw, nz)),
            ):
                PhiG, PhiH, phig, c = lmi_map
                sign = -1.0 if kind == "X" else 1.0
                m = W.shape[1]
                seen: set = set()
                for v in verts:
                    coef = dF[:, :, j] @ v
                    key = tuple(np.round(coef, 14))
                    if key in seen:
                        continue
                    seen.add(key)
                    Phi = np.hstack([F[k, j] * PhiG + sign * coef[k] * PhiH for k in range(F.shape[0])])
                    self.maps.append((kind, j, Phi, phig, c, m))
                    L = _unvec(Phi @ z + g * phig + c, m)
                    cons.append(_sym(L) << -t * np.eye(m))
            X = comb(Fx[:, j], self.Xk)
            Y = comb(Fy[:, j], self.Yk)
            cpl = cp.bmat([[X, I], [I, Y]])
            cons.append(_sym(cpl) >> t * np.eye(2 * n))
            if bound is not None:
                cons += [X << bound * I, Y << bound * I]
        self.problem = cp.Problem(cp.Maximize(self.t) if fixed_level else cp.Minimize(self.g), cons)

    def certificate(self, Xv: np.ndarray, Yv: np.ndarray, start: float) -> float:
        """Smallest level at which every projected LMI holds for fixed ``X, Y`` (eigenvalues)."""
        zx = np.concatenate([x.ravel(order="F") for x in Xv])
        zy = np.concatenate([y.ravel(order="F") for y in Yv])
        blocks = []
        for kind, _, Phi, phig, c, m in self.maps:
            z = zx if kind == "X" else zy
            blocks.append((_unvec(Phi @ z + c, m), -_unvec(phig, m)))
        return _min_level(blocks, start)


def _vec_sym_map(Pt: np.ndarray, Q: np.ndarray, mk: int) -> np.ndarray:
    """Matrix of ``Theta -> Pt Theta Q + (Pt Theta Q)'`` acting on ``vec(Theta)`` (column-major)."""
    K1 = np.kron(Q.T, Pt)
    idx = np.arange(mk * mk).reshape(mk, mk, order="F").T.ravel(order="F")
    return K1 + K1[idx]


class _PointReconstruction:
    """The closed-loop LMIs at one grid point, affine in ``Theta~ = [A~_0 B^; C^ D^]`` and ``A~_i``.

    After the congruence with ``diag([[X, I], [M', 0]], I, I)`` the
    rate-bounded bounded-real lemma of the closed loop reads, at a rate
    vertex ``nu``,

        [[A X + X A' - dX/dt, A,            B1,    (C1 X)'],
         [A',                 Y A + A'Y + dY/dt, Y B1, C1'],
         [B1',                B1'Y,         -g I,  D11'   ],
         [C1 X,               C1,           D11,   -g I   ]]
        + sym(Pt' [A~(nu) B^; C^ D^] Q)  <=  -eps I

    with ``Pt' = [0 B2; I 0; 0 0; 0 D12]``, ``Q = [I 0 0 0; 0 C2 D21 0]`` and
    ``A~(nu) = A~_0 + sum_i nu_i A~_i``.
    """

    def __init__(self, Sj, X, Y, Xds, Yds, verts_used, level, eps) -> None:
        A, B1, B2, C1, C2 = Sj["A"], Sj["B1"], Sj["B2"], Sj["C1"], Sj["C2"]
        D11, D12, D21 = Sj["D11"], Sj["D12"], Sj["D21"]
        n, nw, nz, nu, ny = A.shape[0], B1.shape[1], C1.shape[0], B2.shape[1], C2.shape[0]
        self.n, self.nrate = n, len(Xds)
        self.data = (A, B2, C2, X, Y, Yds)
        mk = 2 * n + nw + nz
        Z = np.zeros
        Psi0 = np.block(
            [
                [A @ X + X @ A.T, A, B1, (C1 @ X).T],
                [A.T, Y @ A + A.T @ Y, Y @ B1, C1.T],
                [B1.T, B1.T @ Y, -level * np.eye(nw), D11.T],
                [C1 @ X, C1, D11, -level * np.eye(nz)],
            ]
        )
        Pt = np.block(
            [[Z((n, n)), B2], [np.eye(n), Z((n, nu))], [Z((nw, n)), Z((nw, nu))], [Z((nz, n)), D12]]
        )
        Q = np.block([[np.eye(n), Z((n, n)), Z((n, nw)), Z((n, nz))], [Z((ny, n)), C2, D21, Z((ny, nz))]])
        Ea = np.zeros((mk, n))
        Ea[n : 2 * n] = np.eye(n)  # A~_i sits in block (2, 1)
        Eq = np.zeros((n, mk))
        Eq[:, :n] = np.eye(n)
        Phi_theta = _vec_sym_map(Pt, Q, mk)
        Phi_a = _vec_sym_map(Ea, Eq, mk)
        self.Theta = cp.Variable((n + nu, n + ny))
        self.Ai = [cp.Variable((n, n)) for _ in range(self.nrate)]
        theta = cp.hstack([cp.vec(self.Theta, order="F")] + [cp.vec(a, order="F") for a in self.Ai])
        self.constraints = []
        for nu_v in verts_used if self.nrate else [np.zeros(0)]:
            Psi = Psi0.copy()
            for i in range(self.nrate):
                Psi[:n, :n] -= nu_v[i] * Xds[i]
                Psi[n : 2 * n, n : 2 * n] += nu_v[i] * Yds[i]
            Psi = 0.5 * (Psi + Psi.T)
            Phi = np.hstack([Phi_theta] + [nu_v[i] * Phi_a for i in range(self.nrate)])
            self.constraints.append(_sym(_unvec(Phi @ theta + Psi.ravel(order="F"), mk)) << -eps * np.eye(mk))
        self.size = cp.norm(theta, 2)

    def controller(self, Nc: np.ndarray) -> tuple[Any, ...] | None:
        """``AK0, [AK_i], BK, CK, DK`` from the solved variables.

        ``Nc`` is the constant ``N``; ``M' = N^-1 (I - Y X)``.
        """
        if self.Theta.value is None:
            return None
        A, B2, C2, X, Y, Yds = self.data
        n = self.n
        Th = self.Theta.value
        At0, Bh, Ch, Dh = Th[:n, :n], Th[:n, n:], Th[n:, :n], Th[n:, n:]
        Mt = la.solve(Nc, np.eye(n) - Y @ X)  # M'
        DK = Dh
        BK = la.solve(Nc, Bh - Y @ B2 @ DK)
        CK = la.solve(Mt.T, (Ch - DK @ C2 @ X).T).T
        inner0 = At0 - Y @ A @ X - Bh @ C2 @ X - Y @ B2 @ Ch + Y @ B2 @ DK @ C2 @ X

        def sandwich(Z: np.ndarray) -> np.ndarray:  # N^-1 Z M'^-1
            return la.solve(Mt.T, la.solve(Nc, Z).T).T

        AK0 = sandwich(inner0)
        # A^ = A~ - (dY/dt) X:  the rate part of A_K is N^-1 (A~_i - dY/d rho_i X) M'^-1.
        AKi = [sandwich(self.Ai[i].value - Yds[i] @ X) for i in range(self.nrate)]
        return AK0, AKi, BK, CK, DK


def _constant_N(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The constant factor ``N`` of ``M N' = I - X Y``: the balanced SVD split at one grid point."""
    _, sv, Vt = la.svd(np.eye(X.shape[0]) - X @ Y)  # I - X Y = U S V' = (U S^1/2)(V S^1/2)'
    return Vt.T * np.sqrt(sv)[None, :]


def _reconstruct(S, Xg, Yg, dXg, dYg, verts_used, level, eps, solver, options, points, Nc):
    """Solve the reconstruction LMIs of several grid points in one SDP (they are independent)."""
    recs = []
    cons = []
    for j in points:
        Sj = {k: S[k][j] for k in S}
        r = _PointReconstruction(
            Sj, Xg[j], Yg[j], [d[j] for d in dXg], [d[j] for d in dYg], verts_used, level, eps
        )
        recs.append(r)
        cons += r.constraints
    prob = cp.Problem(cp.Minimize(sum(r.size for r in recs)), cons)
    if solver == "CLARABEL":  # dense 2n+nw+nz blocks: the chordal decomposition only costs time
        options = {"chordal_decomposition_enable": False, **options}
    try:
        dt = solve(prob, solver, options)
    except SolverError:
        return None, 0.0
    if not solved(prob):
        return None, dt
    out = [r.controller(Nc) for r in recs]
    if any(o is None for o in out):
        return None, dt
    return out, dt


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


def _lpv_certificate(S, Fx, Fy, Xv, Yv, dXv, dYv, ctrl, verts_used, level, Nc) -> float:
    """Closed-loop rate-bounded bounded-real check of the rate-dependent controller (scaled data).

    The closed-loop Lyapunov matrix is ``P_cl = Pi2 Pi1^-1`` with
    ``Pi1 = [X I; M' 0]``, ``Pi2 = [I Y; 0 N']``, ``M' = N^-1 (I - Y X)``
    (``N`` constant).  ``P_cl`` itself is badly conditioned near the optimum,
    so the lemma is checked after the (exact, invertible) congruence with
    ``diag(Pi1, I, I)``, which needs no inverse:

        Pi1' (dP_cl/dt + A_cl' P_cl + P_cl A_cl) Pi1
            = d/dt [X I; I Y] - dPi1' Pi2 - Pi2' dPi1 + Pi2' A_cl Pi1 + Pi1' A_cl' Pi2,
        Pi1' P_cl B_cl = Pi2' B_cl,   C_cl Pi1,

    with ``A_cl, B_cl, C_cl, D_cl`` formed from the recovered controller
    matrices (so the recovery algebra and its rate-dependent part are checked),
    and ``P_cl > 0`` iff ``[X I; I Y] > 0``.
    """
    n = S["A"].shape[1]
    nw, nz = S["B1"].shape[2], S["C1"].shape[1]
    Z = np.zeros((n, n))
    In = np.eye(n)
    blocks = []
    for j, (AK0, AKi, BK, CK, DK) in enumerate(ctrl):
        X = np.einsum("k,kab->ab", Fx[:, j], Xv)
        Y = np.einsum("k,kab->ab", Fy[:, j], Yv)
        if np.linalg.eigvalsh(np.block([[X, In], [In, Y]]))[0] <= 0:
            return math.inf
        Mt = la.solve(Nc, In - Y @ X)
        Pi1 = np.block([[X, In], [Mt, Z]])
        Pi2 = np.block([[In, Y], [Z, Nc.T]])
        for v in verts_used if len(verts_used) else [np.zeros(0)]:
            Xd = sum((v[i] * dXv[i][j] for i in range(len(v))), Z.copy())
            Yd = sum((v[i] * dYv[i][j] for i in range(len(v))), Z.copy())
            AK = AK0 + sum((v[i] * AKi[i] for i in range(len(v))), np.zeros_like(AK0))
            Mtd = la.solve(Nc, -Yd @ X - Y @ Xd)  # d/dt M'
            Pi1d = np.block([[Xd, Z], [Mtd, Z]])
            Acl, Bcl, Ccl, Dcl = _closed_loop(
                S["A"][j],
                S["B1"][j],
                S["B2"][j],
                S["C1"][j],
                S["C2"][j],
                S["D11"][j],
                S["D12"][j],
                S["D21"][j],
                np.zeros((S["C2"].shape[1], S["B2"].shape[2])),
                AK,
                BK,
                CK,
                DK,
            )
            dV = la.block_diag(Xd, Yd) - Pi1d.T @ Pi2 - Pi2.T @ Pi1d
            L11 = dV + Pi2.T @ Acl @ Pi1 + Pi1.T @ Acl.T @ Pi2
            M0 = np.block(
                [
                    [L11, Pi2.T @ Bcl, Pi1.T @ Ccl.T],
                    [Bcl.T @ Pi2, np.zeros((nw, nw)), Dcl.T],
                    [Ccl @ Pi1, Dcl, np.zeros((nz, nz))],
                ]
            )
            G = la.block_diag(np.zeros((2 * n, 2 * n)), np.eye(nw), np.eye(nz))
            blocks.append((M0, G))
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
    scale: bool | np.ndarray = True,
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
        ``BackOffFactor = 1.02`` of the Wu et al. example (lpvsyn's help text
        describes 15 %); ``0`` reconstructs at the optimum (ill-conditioned,
        may fail with a :class:`SynthesisError`).
    solver_options : dict, optional
        Extra solver keyword arguments.
    scale : bool or array_like
        ``True``: the constant scalings of the module docstring (channel
        normalisation, TB01ID diagonal state scaling, frequency scaling);
        a positive vector: that diagonal state scaling ``x = diag(d) x~``
        (with the channel and frequency scalings); ``False``: none.
    bound : float or None
        Upper bound on the eigenvalues of ``X`` and ``Y`` (scaled coordinates;
        ``1e6`` leaves the optimum of the Wu et al. example unchanged to
        ``1e-5`` while keeping the solver's iterates bounded).
    eps : float
        Margin of the strict LMIs in the minimization (scaled coordinates).
    verify : bool
        Re-check every frozen closed loop with AB13DD (and raise if one is
        unstable or its norm exceeds ``gamma`` -- when the rate box contains
        ``nu = 0``; otherwise the frozen controller is not covered by the LMIs
        and the norms are only reported) and certify the closed-loop
        rate-bounded LMI of the rate-dependent controller.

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
    solver = check_solver(solver)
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
    nu, ny = S["B2"].shape[2], S["C2"].shape[1]
    info["scaling"] = sc
    w0 = sc["w0"]
    verts_s = verts / w0  # rates in the frequency-scaled time
    lmis = _Projected(S, Fx, dFx, Fy, dFy, verts_s, fixed_level=False, bound=bound)
    lmis.eps.value = eps
    timings["build"] += time.perf_counter() - t0
    timings["solve"] += solve(lmis.problem, solver, options)
    status = str(lmis.problem.status)
    if lmis.problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        raise InfeasibleError(
            f"LPV synthesis LMIs are infeasible ({solver}: {status}); check stabilizability of "
            "(A, B2) and detectability of (C2, A) at every grid point, the rate bounds and the basis"
        )
    if not solved(lmis.problem) or lmis.g.value is None:
        raise SolverError(
            f"{solver} returned no usable solution for the LPV synthesis LMIs (status {status})"
        )
    gamma_opt = float(lmis.g.value)
    Xv = np.array([0.5 * (x.value + x.value.T) for x in lmis.Xk])
    Yv = np.array([0.5 * (y.value + y.value.T) for y in lmis.Yk])
    info["stage1_status"] = status
    info["gamma_opt_certified"] = lmis.certificate(Xv, Yv, gamma_opt)

    # Back-off stage (also at backoff = 0: the most central solution at the optimum).
    level = gamma_opt * (1.0 + backoff)
    t0 = time.perf_counter()
    lmis2 = _Projected(S, Fx, dFx, Fy, dFy, verts_s, fixed_level=True, bound=bound)
    lmis2.g.value = level
    timings["build"] += time.perf_counter() - t0
    try:
        timings["solve"] += solve(lmis2.problem, solver, options)
        ok2 = solved(lmis2.problem) and lmis2.t.value is not None and lmis2.t.value > 0
    except SolverError:
        ok2 = False
    info["stage2_status"] = str(lmis2.problem.status)
    if ok2:
        Xv = np.array([0.5 * (x.value + x.value.T) for x in lmis2.Xk])
        Yv = np.array([0.5 * (y.value + y.value.T) for y in lmis2.Yk])
        info["margin"] = float(lmis2.t.value)
        status = str(lmis2.problem.status)
    # The reconstruction LMI is solved half-way between the level these X, Y
    # certify and the target level: its solution (pushed to the boundary by the
    # norm objective) then meets the target level with a margin.
    gamma_xy = lmis2.certificate(Xv, Yv, level) if ok2 else lmis.certificate(Xv, Yv, level)
    info["gamma_xy_certified"] = gamma_xy
    level_rec = 0.5 * (gamma_xy + level) if gamma_xy < level else level
    info["reconstruction_level"] = level_rec
    # Lyapunov matrices and their partial derivatives on the grid (scaled coordinates).
    Xg = np.einsum("kj,kab->jab", Fx, Xv)
    Yg = np.einsum("kj,kab->jab", Fy, Yv)
    dXg = [np.einsum("kj,kab->jab", dFx[:, i, :], Xv) for i in used]
    dYg = [np.einsum("kj,kab->jab", dFy[:, i, :], Yv) for i in used]
    verts_used = verts_s[:, used] if used else np.zeros((1, 0))

    # -- reconstruction: one SDP for all grid points (they are independent) -----
    t0 = time.perf_counter()
    margin = info.get("margin", 0.0)
    eps_rec = max(min(1e-3 * margin, 1e-6), 1e-10) if margin > 0 else 1e-9
    # A constant N keeps the controller's state coordinates fixed over the grid; the
    # balanced split at the central grid point keeps them well scaled.
    j0 = int(np.ravel_multi_index(tuple(s // 2 for s in sys.grid_shape), sys.grid_shape))
    Nc = _constant_N(Xg[j0], Yg[j0])
    info["central_point"] = j0
    info["N"] = Nc / sc["d"][:, None]  # in the original state coordinates (x = diag(d) x~)
    ctrl, dt = _reconstruct(
        S, Xg, Yg, dXg, dYg, verts_used, level_rec, eps_rec, solver, options, range(N), Nc
    )
    timings["solve"] += dt
    if ctrl is None:
        # Point by point, raising the level a little where needed.
        ctrl = []
        for j in range(N):
            lev = level_rec
            out = None
            for attempt in range(6):
                out, dt = _reconstruct(
                    S, Xg, Yg, dXg, dYg, verts_used, lev, eps_rec, solver, options, [j], Nc
                )
                timings["solve"] += dt
                if out is not None:
                    break
                lev *= 1.0 + 10.0 ** (attempt - 5)
            if out is None:
                where = tuple(int(i) for i in np.unravel_index(j, sys.grid_shape))
                raise SynthesisError(
                    f"controller reconstruction failed at grid point {where} ({solver}); try a larger backoff"
                )
            if lev > level_rec:
                info.setdefault("reconstruction_level_raised", {})[j] = lev
            ctrl.append(out[0])
        level = max([level] + list(info.get("reconstruction_level_raised", {}).values()))
    timings["reconstruct"] = time.perf_counter() - t0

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
        # s = w0 s~:  A_K = w0 A~_K, B_K = sqrt(w0) B~_K, C_K = sqrt(w0) C~_K; with
        # nu~ = nu / w0 the rate coefficients of A_K are those of A~_K.
        AK0 = w0 * AK0
        BKo = math.sqrt(w0) * BK * dy[None, :]
        CKo = math.sqrt(w0) * du[:, None] * CK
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
    # nu = 0 (the frozen controller) is covered by the vertex LMIs iff it lies in the rate box.
    zero_rate_covered = all(rates[i, 0] <= 0.0 <= rates[i, 1] for i in used)
    if verify:
        for j in range(N):
            Acl, Bcl, Ccl, Dcl = _closed_loop(
                Mfull["A"][j],
                Mfull["B1"][j],
                Mfull["B2"][j],
                Mfull["C1"][j],
                Mfull["C2"][j],
                Mfull["D11"][j],
                Mfull["D12"][j],
                Mfull["D21"][j],
                D22[j],
                Ak[j],
                Bk[j],
                Ck[j],
                Dk[j],
            )
            frozen[j] = _hinf(Acl, Bcl, Ccl, Dcl)
            if not math.isfinite(frozen[j]) and zero_rate_covered:
                raise SynthesisError(
                    f"the reconstructed controller does not stabilise the frozen plant at grid point "
                    f"{tuple(int(i) for i in np.unravel_index(j, gshape))}; try a larger backoff"
                )
        if float(np.max(frozen)) > level * (1.0 + 1e-6) and zero_rate_covered:
            raise SynthesisError(
                f"frozen-point closed-loop norm {np.max(frozen):.6g} exceeds the LPV level {level:.6g}; "
                "try a larger backoff"
            )
        try:
            info["lpv_gamma_certified"] = _lpv_certificate(
                S, Fx, Fy, Xv, Yv, dXg, dYg, ctrl, verts_used, level, Nc
            )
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
        gamma_certified=float(info.get("lpv_gamma_certified", math.nan)),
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
