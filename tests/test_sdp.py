"""The solver layer (lpv_hinf.synthesis.sdp): one solver list, cold solves, statuses, records."""

from __future__ import annotations

import json
from pathlib import Path

import control
import cvxpy as cp
import numpy as np
import pytest

from lpv_hinf.errors import SolverError
from lpv_hinf.synthesis import lmi, sdp

DATA = Path(__file__).resolve().parent / "data" / "external"


def test_solver_list_is_shared() -> None:
    assert sdp.SOLVERS[0] == sdp.DEFAULT_SOLVER == "CLARABEL"
    assert lmi.SOLVERS is sdp.SOLVERS
    assert set(sdp.installed_solvers()) >= set(sdp.SOLVERS)  # all three are dependencies
    assert sdp.check_solver("clarabel") == "CLARABEL"
    with pytest.raises(SolverError, match="unknown or non-SDP solver 'ECOS'"):
        sdp.check_solver("ECOS")
    with pytest.raises(SolverError, match="solver name"):
        sdp.check_solver(3)


def test_solve_and_status_on_a_known_sdp() -> None:
    """min t s.t. [[t, 1], [1, t]] >= 0: the optimum is t = 1 (eigenvalues t +- 1)."""
    t = cp.Variable()
    prob = cp.Problem(cp.Minimize(t), [cp.bmat([[t, 1], [1, t]]) >> 0])
    with sdp.record() as log:
        dt = sdp.solve(prob, "CLARABEL")
    assert dt > 0 and sdp.solved(prob)
    assert t.value == pytest.approx(1.0, abs=1e-6)
    assert len(log) == 1 and log[0].status == "optimal" and log[0].iterations >= 1
    assert log[0].variables == 1 and not log[0].failed
    infeasible = cp.Problem(cp.Minimize(t), [t >= 1, t <= 0])
    sdp.solve(infeasible, "CLARABEL")
    assert not sdp.solved(infeasible)


def test_record_nests_and_collects_lmi_solves() -> None:
    d = json.loads((DATA / "slicot_sb10fd.json").read_text())
    P = control.ss(*[np.array(d[k], float) for k in "ABCD"])
    with sdp.record() as outer:
        with sdp.record(problem_data=True) as inner:
            lmi.lmi_gamma(P, 2, 2)
        n = len(inner)
        lmi.lmi_gamma(P, 2, 2)
    assert n >= 1 and len(outer) == 2 * n
    assert all(r.problem_data and r.problem_data["rows"] > 0 for r in inner)
    assert all(r.problem_data is None for r in outer[n:])
    with sdp.record() as after:
        pass
    assert after == []


def test_null_space() -> None:
    rng = np.random.default_rng(1)
    M = rng.standard_normal((3, 7))
    N = sdp.null_space(M)
    assert N.shape == (7, 4)
    np.testing.assert_allclose(M @ N, 0.0, atol=1e-12)
    np.testing.assert_allclose(N.T @ N, np.eye(4), atol=1e-12)
    assert sdp.null_space(np.zeros((0, 3))).shape == (3, 3)
