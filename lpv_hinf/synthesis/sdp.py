"""The one layer between the LMI formulations and the conic solvers (through cvxpy).

Every semidefinite program of the package -- the projected H-infinity LMIs and the
controller reconstruction (:mod:`~lpv_hinf.synthesis.lmi`), the polytopic vertex LMIs
(:mod:`~lpv_hinf.synthesis.polytopic`), the gridded LPV LMIs
(:mod:`~lpv_hinf.synthesis.lpv_grid`) and the pole-region synthesis -- is solved by
:func:`solve` and judged by :func:`solved`, with a solver name checked by
:func:`check_solver` against the one list :data:`SOLVERS`.

* Clarabel (interior point, the default), SCS (first order) and CVXOPT (interior point,
  normal equations) are the selectable solvers; MOSEK is accepted where it is installed
  (it needs a licence, so nothing here depends on it).
* Every solve is cold (``warm_start=False``): a problem that is compiled once and
  re-solved with new parameter values must give what a fresh one gives, so that a grid
  point does not depend on which points its worker solved before.
* :func:`record` collects, for benchmarks, what each solve cost (wall time, the solver's
  own time, cvxpy's compile time, status), without patching anything.

cvxpy, numpy and scipy are imported on first use, so importing this module (e.g. for the
solver list of the command line) stays cheap.
"""

from __future__ import annotations

import contextlib
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import SolverError

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "SOLVERS",
    "OPTIONAL_SOLVERS",
    "DEFAULT_SOLVER",
    "SolveRecord",
    "installed_solvers",
    "check_solver",
    "solve",
    "solved",
    "record",
    "null_space",
]

#: The conic solvers every synthesis accepts (cvxpy names), the default first.
SOLVERS: tuple[str, ...] = ("CLARABEL", "SCS", "CVXOPT")
#: Accepted when installed (commercial licence), never required.
OPTIONAL_SOLVERS: tuple[str, ...] = ("MOSEK",)
DEFAULT_SOLVER = "CLARABEL"


@dataclass(frozen=True)
class SolveRecord:
    """What one :func:`solve` call cost.

    Attributes
    ----------
    solver, status : str
    seconds : float
        Wall time of the call [s].
    solver_seconds : float
        The solver's own time as cvxpy reports it (NaN when it reports none, e.g. CVXOPT).
    compile_seconds : float
        cvxpy's compilation time of this solve (NaN when not reported).
    iterations : int or None
        The solver's iteration count (None when not reported).
    variables : int
        Scalar variables of the cvxpy problem.
    failed : str
        The error when the solver raised, else "".
    problem_data : dict or None
        With ``record(problem_data=True)``: rows, columns and nonzeros of the conic
        constraint matrix the solver received (compiled again after the solve, so not
        inside a timed region).
    """

    solver: str
    status: str
    seconds: float
    solver_seconds: float
    compile_seconds: float
    iterations: int | None = None
    variables: int = 0
    failed: str = ""
    problem_data: dict[str, int] | None = None


_RECORDERS: list[tuple[list[SolveRecord], bool]] = []


def installed_solvers() -> tuple[str, ...]:
    """The solvers of :data:`SOLVERS` + :data:`OPTIONAL_SOLVERS` that cvxpy finds here."""
    import cvxpy as cp

    have = set(cp.installed_solvers())
    return tuple(s for s in SOLVERS + OPTIONAL_SOLVERS if s in have)


def check_solver(solver: Any, accept: tuple[str, ...] = SOLVERS + OPTIONAL_SOLVERS) -> str:
    """The solver's cvxpy name (upper case).

    ``accept``: the SDP solvers the caller can use (a synthesis whose settings are tuned
    for :data:`SOLVERS` only passes that list).

    Raises
    ------
    SolverError
        Not a string, not an SDP solver of :data:`SOLVERS` / :data:`OPTIONAL_SOLVERS`, not
        in ``accept``, or not installed.
    """
    if not isinstance(solver, str):
        raise SolverError(f"solver must be a solver name (str), got {solver!r}")
    s = solver.upper()
    if s not in SOLVERS + OPTIONAL_SOLVERS:
        raise SolverError(f"unknown or non-SDP solver {solver!r}; choose one of {', '.join(accept)}")
    if s not in accept:
        raise SolverError(f"unknown solver {s!r} for this synthesis; choose one of {', '.join(accept)}")
    if s not in installed_solvers():
        raise SolverError(f"solver {s} is not installed (installed: {', '.join(installed_solvers())})")
    return s


def solve(problem: Any, solver: str, options: dict[str, Any] | None = None) -> float:
    """Solve a cvxpy problem cold; returns the wall time [s].

    "Solution may be inaccurate" warnings are silenced: the status says so (see
    :func:`solved`), and every result of the package is verified independently.

    Raises
    ------
    SolverError
        The solver raised (cvxpy wraps most failures; CVXOPT can also leak arithmetic
        errors from its iterations).
    """
    import cvxpy as cp
    import numpy as np

    t0 = time.perf_counter()
    err = ""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=solver, **{"warm_start": False, **(options or {})})
    except (cp.error.SolverError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        err = f"{solver} failed: {type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - t0
    if _RECORDERS:
        _record(problem, solver, seconds, err)
    if err:
        raise SolverError(err) from None
    return seconds


def _record(problem: Any, solver: str, seconds: float, err: str) -> None:
    stats = getattr(problem, "solver_stats", None) if not err else None
    st = getattr(stats, "solve_time", None) if stats is not None else None
    it = getattr(stats, "num_iters", None) if stats is not None else None
    ct = getattr(problem, "compilation_time", None)
    data = None
    if any(want for _, want in _RECORDERS):
        try:
            A = problem.get_problem_data(solver)[0]["A"]
            data = {"rows": int(A.shape[0]), "columns": int(A.shape[1]), "nonzeros": int(A.nnz)}
        except Exception:  # noqa: BLE001 - statistics only
            data = None
    rec = SolveRecord(
        solver=solver,
        status=str(problem.status) if not err else "error",
        seconds=seconds,
        solver_seconds=float(st) if st is not None else float("nan"),
        compile_seconds=float(ct) if ct is not None and not err else float("nan"),
        iterations=int(it) if it is not None else None,
        variables=int(problem.size_metrics.num_scalar_variables),
        failed=err,
        problem_data=data,
    )
    for log, _ in _RECORDERS:
        log.append(rec)


def solved(problem: Any) -> bool:
    """The solver reached an optimum, possibly to reduced accuracy (``optimal_inaccurate``)."""
    import cvxpy as cp

    return problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


@contextlib.contextmanager
def record(*, problem_data: bool = False) -> Iterator[list[SolveRecord]]:
    """Collect a :class:`SolveRecord` for every :func:`solve` inside the ``with`` block
    (``problem_data=True``: also the size of the conic constraint matrix).

    >>> from lpv_hinf.synthesis import sdp
    >>> with sdp.record() as log:
    ...     pass
    >>> log
    []
    """
    log: list[SolveRecord] = []
    entry = (log, bool(problem_data))
    _RECORDERS.append(entry)
    try:
        yield log
    finally:
        del _RECORDERS[next(i for i, e in enumerate(_RECORDERS) if e is entry)]


def null_space(M: np.ndarray) -> np.ndarray:
    """An orthonormal basis of the null space of ``M`` (SVD; rank tolerance ``max(shape) eps s_1``).

    >>> null_space([[1.0, 0.0]]).ravel().tolist()
    [0.0, 1.0]
    """
    import numpy as np
    import scipy.linalg as la

    M = np.atleast_2d(np.asarray(M, float))
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, vt = la.svd(M)
    tol = max(M.shape) * np.finfo(float).eps * (s[0] if s.size else 1.0)
    return vt[int(np.sum(s > tol)) :].T
