"""Independent H-infinity norm (SLICOT AB13DD) and the Hamiltonian certificate, against published cases."""

import control
import numpy as np
import pytest
from conftest import external_case, ss_of

from lpv_hinf.lti.norms import hinf_level_certified, hinf_norm


def test_ab13dd_lightly_damped_case():
    # SLICOT AB13DD.res (slicot_ab13dd.json): peak 500000.0001 at sqrt(2) rad/s, a frequency grid misses it
    d = external_case("slicot_ab13dd.json")
    n, f = hinf_norm(ss_of(d))
    assert n == pytest.approx(d["expected"]["linf_norm"], rel=1e-9)
    assert f == pytest.approx(d["expected"]["peak_frequency_rad_s"], rel=1e-6)


def test_matlab_references():
    # python-control sysnorm_test.py, values computed in MATLAB (pc_sysnorm_matlab_refs.json), rtol 1e-5
    d = external_case("pc_sysnorm_matlab_refs.json")
    G4 = ss_of(d["systems"]["G4"])
    assert hinf_norm(G4)[0] == pytest.approx(d["expected"]["G4_hinf"], rel=1e-5)
    Gd4 = control.sample_system(G4, 0.1, method="zoh")
    assert hinf_norm(Gd4)[0] == pytest.approx(d["expected"]["Gd4_hinf"], rel=1e-5)
    G1 = control.ss(control.tf([1], [1, 1]))
    assert hinf_norm(G1)[0] == pytest.approx(1.0, rel=1e-9)


def test_octave_discrete_case():
    # GNU Octave control pkg norm.m tests (octave_norm_tests.json): sysd Hinf = 2.7 +- 0.1
    d = external_case("octave_norm_tests.json")
    s = d["systems"]["sysd"]
    sysd = control.ss(*[np.array(s[k], float) for k in "ABCD"], s["dt"])
    assert hinf_norm(sysd)[0] == pytest.approx(d["expected"]["sysd_hinf"], abs=d["expected"]["sysd_hinf_tol"])


@pytest.mark.parametrize("seed", range(4))
def test_hamiltonian_certificate_brackets_ab13dd(seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((6, 6))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(6)
    sys = control.ss(
        A, rng.standard_normal((6, 2)), rng.standard_normal((3, 6)), rng.standard_normal((3, 2)) * 0.1
    )
    for s in (sys, control.sample_system(sys, 0.05)):
        n, _ = hinf_norm(s)
        assert hinf_level_certified(s, n * (1 + 1e-6))
        assert not hinf_level_certified(s, n * (1 - 1e-6))


def test_unstable_system_has_infinite_norm():
    assert hinf_norm(control.ss(control.tf([1], [1, -1])))[0] == np.inf
