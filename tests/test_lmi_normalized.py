"""Stage 1 of the LMI synthesis in normalized variables (``lmi._normalized_data``).

The normalized problem must be the same problem (a congruence of every LMI), must give the
axis plants' optimum within 0.1 % of the checked Riccati bisection, must not depend on what
was solved before, and must hand over to the previous route when it cannot be used.
"""

import json

import control
import numpy as np
import pytest
import scipy.linalg as la
from conftest import REPO, external_case, ss_of

from lpv_hinf.synthesis import lmi, sdp
from lpv_hinf.synthesis.genplant import partition
from lpv_hinf.synthesis.riccati import hinfsyn_riccati
from lpv_hinf.synthesis.scaling import scale_plant


def _axis_position_plant():
    # tests/data/paper_axis_position_plant.json: the workflow's position plant at the paper grid centre
    d = json.loads((REPO / "tests" / "data" / "paper_axis_position_plant.json").read_text())
    return control.ss(*[np.array(d[k], float) for k in "ABCD"]), d["nmeas"], d["ncon"]


def _random_spd(rng, n, spread):
    Q, _ = la.qr(rng.standard_normal((n, n)))
    return (Q * np.logspace(0, spread, n)[None, :]) @ Q.T


def test_normalized_lmis_are_congruent_to_the_original_ones():
    # for arbitrary R~, S~, gamma: L_k(normalized data)(X~) = D_k L_k(T_k X~ T_k') D_k exactly,
    # and [R~ W; W' S~] = diag(T1, T2)^-1 [R I; I S] diag(T1, T2)^-T
    rng = np.random.default_rng(7)
    P, ny, nu = _axis_position_plant()
    M0 = {k: v for k, v in partition(P, ny, nu).items() if k != "D22"}
    Ms, _ = scale_plant(M0)
    n = Ms["A"].shape[0]
    R0, S0 = _random_spd(rng, n, 4), _random_spd(rng, n, 4)
    T, T1, T2, sig = lmi._normalizing_factors(R0, S0)
    np.testing.assert_allclose(T1 @ T1.T, R0, rtol=1e-8, atol=1e-8 * la.norm(R0))
    np.testing.assert_allclose(T2 @ T2.T, S0, rtol=1e-8, atol=1e-8 * la.norm(S0))
    d = lmi.projected_lmi_data(Ms)
    dn, W = lmi._normalized_data(d, T1, T2, 1.4)
    Rt, St = _random_spd(rng, n, 1), _random_spd(rng, n, 1)
    g = 1.3
    for k, Xt, Tk in (("1", Rt, T1), ("2", St, T2)):
        m = d["m" + k]
        L = (d["Phi" + k] @ (Tk @ Xt @ Tk.T).ravel(order="F") + g * d["g" + k] + d["c" + k]).reshape(
            m, m, order="F"
        )
        Ln = (dn["Phi" + k] @ Xt.ravel(order="F") + g * dn["g" + k] + dn["c" + k]).reshape(m, m, order="F")
        # D from the normalized diagonal: D = diag(Ln) / diag(L) ** (1/2) per entry
        Dk = np.sqrt(np.diag(Ln) / np.diag(L))
        np.testing.assert_allclose(Ln, Dk[:, None] * L * Dk[None, :], rtol=1e-7, atol=1e-9 * la.norm(Ln))
    np.testing.assert_allclose(T1 @ W @ T2.T, np.eye(n), atol=1e-8)


def test_axis_position_plant_optimum_within_0_1_percent_of_riccati():
    # reference: the checked SB10FD bisection (every accepted level confirmed by an AB13DD norm);
    # the route before the normalized variables ended 0.12 % above it on this plant
    P, ny, nu = _axis_position_plant()
    ric = hinfsyn_riccati(P, ny, nu, rtol=1e-7).gamma
    g, _ = lmi.lmi_gamma(P, ny, nu)
    assert abs(g / ric - 1.0) <= 1e-3


def test_axis_position_plant_normalized_solve_ends_optimal():
    # issue 14: the solve that gives the optimum must end with status optimal (Clarabel "Solved"),
    # not optimal_inaccurate, and stay within 0.1 % of the checked Riccati bisection
    P, ny, nu = _axis_position_plant()
    ric = hinfsyn_riccati(P, ny, nu, rtol=1e-7).gamma
    with sdp.record() as log:
        g, _ = lmi.lmi_gamma(P, ny, nu)
    assert [r.status for r in log] == ["optimal", "optimal"]  # coarse, then normalized: no fallback
    assert abs(g / ric - 1.0) <= 1e-3


def test_schedule_velocity_plant_normalized_solve_ends_optimal():
    # tests/data/stiff_axis_velocity_plant.json (stiff grid centre, schedule options, D12 = 1e-3):
    # with Clarabel's full equilibration its normalized solve ended in a NumericalError and the
    # previous route ran (four solves); reference: the checked Riccati bisection
    d = json.loads((REPO / "tests" / "data" / "stiff_axis_velocity_plant.json").read_text())
    P = control.ss(*[np.array(d[k], float) for k in "ABCD"])
    ric = hinfsyn_riccati(P, d["nmeas"], d["ncon"], rtol=1e-7).gamma
    with sdp.record() as log:
        g, _ = lmi.lmi_gamma(P, d["nmeas"], d["ncon"])
    assert [r.status for r in log] == ["optimal", "optimal"]
    assert abs(g / ric - 1.0) <= 1e-3


def test_lmi_gamma_does_not_depend_on_the_previous_solve():
    # a schedule worker solves many plants of one size in turn: same answer, bit for bit
    P, ny, nu = _axis_position_plant()
    g1, _ = lmi.lmi_gamma(P, ny, nu)
    Q = control.ss(P.A * 1.05, P.B, P.C, P.D)
    lmi.lmi_gamma(Q, ny, nu)
    g2, _ = lmi.lmi_gamma(P, ny, nu)
    assert g1 == g2


def test_previous_route_when_the_normalized_solve_cannot_be_used(monkeypatch):
    # Scherer et al. ex. 7 (sgc97_ex7_h2_hinf.json): without the normalizing factors the result is
    # exactly the previous route's, and within 1e-3 of the checked Riccati bisection
    d = external_case("sgc97_ex7_h2_hinf.json")
    P = ss_of(d["hinf_plant"])
    old, _ = lmi.lmi_gamma(P, 1, 1, normalize=False)

    def fail(R, S):
        raise la.LinAlgError("not positive definite")

    monkeypatch.setattr(lmi, "_normalizing_factors", fail)
    fallback, _ = lmi.lmi_gamma(P, 1, 1)
    assert fallback == old
    assert fallback == pytest.approx(hinfsyn_riccati(P, 1, 1).gamma, rel=1e-3)


def test_hinfsyn_lmi_with_normalized_stage1_gives_a_verified_controller():
    # opt-in for hinfsyn_lmi (its 1000-plant run: 997 verified, docs/benchmarks.md); reference:
    # the checked Riccati bisection of Scherer et al. ex. 7 and an independent AB13DD norm
    d = external_case("sgc97_ex7_h2_hinf.json")
    P = ss_of(d["hinf_plant"])
    r = lmi.hinfsyn_lmi(P, 1, 1, normalize=True)
    assert r.gamma_opt == pytest.approx(hinfsyn_riccati(P, 1, 1).gamma, rel=1e-3)
    CL = P.lft(r.controller, 1, 1)
    assert np.max(np.linalg.eigvals(np.asarray(CL.A)).real) < 0
    from lpv_hinf.lti.norms import hinf_norm

    assert hinf_norm(CL)[0] <= r.gamma
