"""LMI H-infinity synthesis (Gahinet-Apkarian) against published cases and the Riccati method.

Every gamma is re-checked by an independent closed-loop norm (SLICOT AB13DD).
"""

import control
import numpy as np
import pytest
from conftest import external_case, ss_of

from lpv_hinf import hinfsyn_lmi
from lpv_hinf.analysis.norms import hinf_norm
from lpv_hinf.errors import SolverError, SynthesisError
from lpv_hinf.synthesis.pole_region import PoleRegion
from lpv_hinf.synthesis.riccati import hinfsyn_riccati


def _check(res, P, nmeas, ncon):
    CL = P.lft(res.controller, ncon, nmeas)
    n = hinf_norm(CL)[0]
    assert n == pytest.approx(res.closed_loop_norm, rel=1e-9)
    assert n <= res.gamma * (1 + 1e-3)
    return n


def test_sb10fd_example_gamma_opt():
    # SLICOT SB10FD example (slicot_sb10fd.json); gamma_opt by SB10AD 10.184256 (derived there); D11, D22 != 0
    d = external_case("slicot_sb10fd.json")
    P = ss_of(d)
    r = hinfsyn_lmi(P, 2, 2)
    assert r.gamma_opt == pytest.approx(d["expected_derived"]["gamma_opt_sb10ad"], rel=1e-4)
    n = _check(r, P, 2, 2)
    assert n == pytest.approx(r.gamma, rel=1e-3)  # no back-off: the controller reaches the optimum


def test_mixed_sensitivity_example():
    # Skogestad & Postlethwaite Ex. 2.11 via python-control (sp_mixsyn_siso_ex2_11.json): 1.37 +- 0.01
    d = external_case("sp_mixsyn_siso_ex2_11.json")
    P = ss_of(d["generalized_plant_from_control.augw"])
    r = hinfsyn_lmi(P, 1, 1)
    assert r.gamma_opt == pytest.approx(d["expected"]["gamma_opt"], abs=d["expected"]["gamma_tol_abs"])
    _check(r, P, 1, 1)


def test_backoff_reports_both_levels():
    d = external_case("sp_mixsyn_siso_ex2_11.json")
    P = ss_of(d["generalized_plant_from_control.augw"])
    r0 = hinfsyn_lmi(P, 1, 1)
    r = hinfsyn_lmi(P, 1, 1, backoff=0.15)
    assert r.gamma_opt == pytest.approx(r0.gamma_opt, rel=1e-4)
    assert r.gamma == pytest.approx(1.15 * r.gamma_opt, rel=1e-9)
    _check(r, P, 1, 1)
    assert r.info["max_controller_pole"] < r0.info["max_controller_pole"]


def test_scherer_example_lmi_equals_riccati():
    # Scherer-Gahinet-Chilali 1997 ex. 7 plant (sgc97_ex7_h2_hinf.json; no published gamma):
    # LMI vs checked Riccati
    d = external_case("sgc97_ex7_h2_hinf.json")
    P = ss_of(d["hinf_plant"])
    r = hinfsyn_lmi(P, 1, 1)
    ric = hinfsyn_riccati(P, 1, 1)
    assert r.gamma_opt == pytest.approx(ric.gamma, rel=1e-3)
    _check(r, P, 1, 1)


def test_lmi_works_where_riccati_cannot():
    # python-control issue 367 / Slycot test_sb10fd_2 (slycot_sb10fd_issue367_negative.json): D21 = 0
    d = external_case("slycot_sb10fd_issue367_negative.json")
    P = ss_of(d)
    with pytest.raises(SynthesisError, match="D21"):
        hinfsyn_riccati(P, 1, 1)
    r = hinfsyn_lmi(P, 1, 1)
    _check(r, P, 1, 1)


@pytest.mark.parametrize("solver", ["SCS", "CVXOPT"])
def test_other_solvers_selectable(solver):
    # same optimum as Clarabel / Riccati (9.5081) on the Scherer et al. example plant
    d = external_case("sgc97_ex7_h2_hinf.json")
    P = ss_of(d["hinf_plant"])
    r = hinfsyn_lmi(P, 1, 1, solver=solver, backoff=0.05)
    assert r.solver == solver
    assert r.gamma_opt == pytest.approx(hinfsyn_riccati(P, 1, 1).gamma, rel=1e-3)
    _check(r, P, 1, 1)


def test_unknown_solver_is_a_clear_error():
    P = control.ss([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(SolverError, match="unknown solver 'MOSEK'"):
        hinfsyn_lmi(P, 1, 1, solver="MOSEK")


def test_pole_region_constraint_holds():
    d = external_case("sp_mixsyn_siso_ex2_11.json")
    P = ss_of(d["generalized_plant_from_control.augw"])
    for reg in (PoleRegion(min_damping=0.5), PoleRegion(max_frequency=200.0)):
        r = hinfsyn_lmi(P, 1, 1, pole_region=reg)
        p = r.closed_loop.poles()
        if reg.min_damping:
            assert np.all(-p.real >= 0.5 * np.abs(p) * (1 - 1e-3))
        else:
            assert np.all(np.abs(p) <= 200 * (1 + 1e-3))
        _check(r, P, 1, 1)
        # the region costs performance, never gains it
        assert r.gamma_opt >= hinfsyn_riccati(P, 1, 1).gamma * (1 - 1e-3)


def test_lmi_gamma_within_one_percent_of_slycot_on_the_paper_plant(paper_design):
    # "Trust": the velocity generalized plant of the paper axis (zero-preserving weights with a
    # control weight, so that the Riccati assumptions hold): LMI optimum vs SB10FD bisection and SB10AD.
    syn = paper_design.velocity.synthesis
    assert syn.riccati_gamma is not None
    assert syn.gamma_opt == pytest.approx(syn.riccati_gamma, rel=1e-2)
    # the reported gamma of the delivered controller is re-checked independently (within 0.1 %)
    CL = syn.plant.lft(syn.controller, 1, 1)
    assert hinf_norm(CL)[0] == pytest.approx(syn.closed_loop_norm, rel=1e-3)
    assert syn.closed_loop_norm <= syn.gamma * (1 + 1e-6)
