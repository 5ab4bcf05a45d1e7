"""LMI H-infinity synthesis (Gahinet-Apkarian) against published cases and the Riccati method.

Every gamma is re-checked by an independent closed-loop norm (SLICOT AB13DD).
"""

import functools

import control
import numpy as np
import pytest
from conftest import external_case, ss_of

from lpv_hinf import hinfsyn_lmi
from lpv_hinf.errors import SolverError, SynthesisError
from lpv_hinf.lti.norms import hinf_level_certified, hinf_norm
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
    r = hinfsyn_lmi(P, 2, 2, backoff=0)
    assert r.gamma_opt == pytest.approx(d["expected_derived"]["gamma_opt_sb10ad"], rel=1e-4)
    n = _check(r, P, 2, 2)
    assert n == pytest.approx(r.gamma, rel=1e-3)  # no back-off: the controller reaches the optimum
    # the default: 1 % back-off, a controller verified at that level
    r1 = hinfsyn_lmi(P, 2, 2)
    assert r1.gamma_opt == pytest.approx(r.gamma_opt, rel=1e-6)
    assert r1.gamma == pytest.approx(1.01 * r1.gamma_opt, rel=1e-12)
    assert _check(r1, P, 2, 2) <= r1.gamma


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


# --------------------------------------------------------------------------
# A verified controller wherever one exists (issue 14)
# --------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _reliability_module():
    """The seeded plant generator and the independent check of benchmarks/lmi_reliability.py."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "lmi_reliability.py"
    spec = importlib.util.spec_from_file_location("lmi_reliability", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["lmi_reliability"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _published_cases():
    cases = []
    for name, key, ny, nu in [
        ("slicot_sb10fd.json", None, 2, 2),
        ("sgc97_ex7_h2_hinf.json", "hinf_plant", 1, 1),
        ("sp_mixsyn_siso_ex2_11.json", "generalized_plant_from_control.augw", 1, 1),
        ("slycot_sb10fd_issue367_negative.json", None, 1, 1),
        ("pc_hinfsyn_1state.json", None, 1, 1),
        ("lpvtools_grid_synthesis_wu96.json", "generalized_plant_at_rho_0", 2, 2),
    ]:
        cases.append(pytest.param(name, key, ny, nu, id=name.split(".")[0]))
    return cases


@pytest.mark.parametrize("name,key,ny,nu", _published_cases())
def test_published_cases_give_a_verified_controller(name, key, ny, nu):
    # every synthesis case of tests/data/external; the check rebuilds the closed loop from the
    # matrices (not control.lft) and certifies ||T_wz|| < gamma by the Hamiltonian test
    d = external_case(name)
    if key is not None:
        key = next(k for k in d if k.startswith(key))
        d = d[key]
    P = ss_of(d)
    r = hinfsyn_lmi(P, ny, nu)
    rel = _reliability_module()
    Acl, Bcl, Ccl, Dcl = rel.closed_loop_matrices(P, r.controller, ny, nu)
    assert np.max(np.linalg.eigvals(Acl).real) < 0
    CL = control.ss(Acl, Bcl, Ccl, Dcl)
    assert hinf_norm(CL)[0] <= r.gamma
    assert hinf_level_certified(CL, r.gamma * (1 + 1e-6))
    # the level is the default back-off above the optimum (the ladder did not have to climb)
    assert r.info["backoff_used"] == 0.01
    if name == "pc_hinfsyn_1state.json":
        # T_wz = 0 is attained (the central controller -1/(s+3) rejects w exactly): an optimum
        # of zero is backed off in absolute terms, to 1e-5 of the data scale
        assert r.gamma_opt < 1e-6 and r.gamma < 1e-4
    else:
        assert r.gamma == pytest.approx(1.01 * r.gamma_opt, rel=1e-12)


def test_thirty_random_regular_plants_all_verified():
    # seeds 0..29 of benchmarks/lmi_reliability.py (its 1000-plant run: docs/benchmarks.md);
    # reference optimum: the checked SB10FD bisection (closed loops re-checked by AB13DD)
    rel = _reliability_module()
    for seed in range(30):
        rp = rel.random_regular_plant(seed)
        r = hinfsyn_lmi(rp.P, 1, 1)
        reason, norm = rel.independent_check(rp.P, r.controller, r.gamma)
        assert reason is None, f"seed {seed}: {reason}"
        ric = hinfsyn_riccati(rp.P, 1, 1, rtol=1e-7)
        assert r.gamma_opt == pytest.approx(ric.gamma, rel=3e-3), f"seed {seed}"
        assert r.gamma <= 1.01 * r.gamma_opt * (1 + 1e-12)


@pytest.mark.parametrize("zero", ["D12", "D21"])
def test_singular_d12_or_d21_still_verified(zero):
    # the LMI route needs no rank condition: zero D12 (or D21) of random regular plants
    rel = _reliability_module()
    for seed in range(5):
        P = rel.random_regular_plant(seed).P
        D = np.array(P.D, float)
        if zero == "D12":
            D[:-1, -1] = 0.0
        else:
            D[-1, :-1] = 0.0
        P0 = control.ss(P.A, P.B, P.C, D)
        r = hinfsyn_lmi(P0, 1, 1)
        reason, _ = rel.independent_check(P0, r.controller, r.gamma)
        assert reason is None, f"seed {seed}: {reason}"


def test_fallback_climbs_the_ladder_when_a_controller_fails(monkeypatch):
    # the first rung's candidate is replaced by K = 0 on an open-loop unstable plant: the check
    # must reject it and the next rung (5 %) deliver a verified controller
    from lpv_hinf.synthesis import lmi

    rel = _reliability_module()
    rp = next(p for p in map(rel.random_regular_plant, range(50)) if p.open_loop_unstable)
    real = lmi._explicit_thetas
    calls = []

    def first_bad(M, R, S, gamma, **kw):
        calls.append(gamma)
        out = real(M, R, S, gamma, **kw)
        if gamma == calls[0]:  # every candidate of the first rung (both centres)
            return [(1.0, np.zeros_like(out[0][1]))]
        return out

    monkeypatch.setattr(lmi, "_explicit_thetas", first_bad)
    r = hinfsyn_lmi(rp.P, 1, 1, reconstruction="explicit")
    assert r.info["backoff_used"] == 0.05
    assert "does not stabilise" in r.info["attempts"][0]["reason"]
    assert rel.independent_check(rp.P, r.controller, r.gamma)[0] is None
    calls.clear()
    with pytest.raises(SynthesisError, match="no verified controller"):
        hinfsyn_lmi(rp.P, 1, 1, reconstruction="explicit", fallback=False)


def test_bad_reconstruction_name_is_a_clear_error():
    P = control.ss([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(SynthesisError, match="reconstruction must be one of"):
        hinfsyn_lmi(P, 1, 1, reconstruction="magic")


def test_polished_optimum_of_the_paper_position_plant_within_a_tenth_of_a_percent(paper_design):
    # issue 14, accuracy: the position generalized plant of the paper axis (15 states after
    # minreal, Riccati-regular thanks to its control weight).  Reference: the checked SB10FD
    # bisection the workflow ran on the same plant.  Clarabel alone stops 0.1-0.4 % above it
    # (benchmarks/results/lmi_accuracy); the CVXOPT polish gets within 0.1 %.
    from lpv_hinf.synthesis.lmi import lmi_gamma

    syn = paper_design.position.synthesis
    assert syn.riccati_gamma is not None
    g, _ = lmi_gamma(syn.plant, 1, 1, polish=True)
    assert g == pytest.approx(syn.riccati_gamma, rel=1e-3)
