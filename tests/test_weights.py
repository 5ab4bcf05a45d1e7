"""Weights from time specs: standard (eq. 4-11) and plant-zero-preserving (eq. 15-21)."""

import math

import control
import numpy as np
import pytest

from lpv_hinf.errors import SpecError, WeightError
from lpv_hinf.lti.norms import hinf_norm
from lpv_hinf.model.axis import axis_ss
from lpv_hinf.synthesis.specs import TimeSpecs, second_order_target, specs_from_axis
from lpv_hinf.synthesis.weights import (
    check_weight,
    paper_zero_preserving_choices,
    standard_weights,
    zero_preserving_weights,
    zpk_ss,
)

PAPER_SPECS = TimeSpecs(0.112, 0.134, 0.05)  # paper Sec. 3 (paper_case.json time_specs_sec3)


def test_specs_rule_reproduces_the_paper_specs(paper_axis):
    # docs/specs.md: rise 0.70/f_ar, settling 0.85/f_ar -> the paper's 0.112 s / 0.134 s within 2 %
    s = specs_from_axis(paper_axis)
    assert s.rise_time == pytest.approx(0.112, rel=0.02)
    assert s.settling_time == pytest.approx(0.134, rel=0.02)
    assert s.overshoot == 0.05


def test_second_order_target_meets_its_specs():
    wn, z = second_order_target(PAPER_SPECS)
    assert z == pytest.approx(0.690, abs=1e-3)  # 5 % overshoot
    T = control.tf([wn**2], [1, 2 * z * wn, wn**2])
    t = np.linspace(0, 1, 20001)
    _, y = control.step_response(T, t)
    assert y.max() - 1 <= 0.05 + 1e-3
    outside = np.nonzero(np.abs(y - 1) > 0.02)[0]
    assert t[outside[-1] + 1] <= PAPER_SPECS.settling_time + 1e-3


def test_standard_weights_satisfy_eq5_to_eq8():
    W = standard_weights(PAPER_SPECS)
    p = W.params
    # eq. 8: omega_2 = sqrt(omega_1 S_p0 / a)
    assert p["omega_2"] == pytest.approx(math.sqrt(p["omega_1"] * p["S_p0"] / p["a"]), rel=1e-12)
    # eq. 6: 1/W_S -> S_p0 at high frequency; eq. 10: 1/W_S ~ a (s + lambda) at low frequency
    w = np.array([1e6])
    assert abs(1 / W.WS(1j * w)[0]) == pytest.approx(p["S_p0"], rel=1e-3)
    assert abs(1 / W.WS(0j)) == pytest.approx(p["a"] * p["lambda"], rel=1e-6)
    assert float(np.asarray(W.WT.num[0][0])[-1]) == pytest.approx(1 / p["T_p0"])


def test_zero_preserving_targets(paper_axis):
    G = control.tf(axis_ss(paper_axis)[0, 0])
    W = zero_preserving_weights(G, specs_from_axis(paper_axis), choices=paper_zero_preserving_choices())
    T, S = W.T_target, W.S_target
    w = np.logspace(-2, 4, 200)
    # eq. 19: S* + T* = 1; T*(0) = 1
    np.testing.assert_allclose(T(1j * w) + S(1j * w), 1.0, atol=1e-9)
    assert abs(T(0j)) == pytest.approx(1.0, rel=1e-9)
    # T* carries the plant zeros (eq. 18): |T*| vanishes at the anti-resonance like |G|
    zr = control.ss(G).zeros()
    assert abs(T(zr[0])) < 1e-6
    # eq. 21: W_T* = 1/T*, with the plant zeros as poles
    assert np.min(np.abs(control.ss(W.WT).poles()[:, None] - zr[None, :])) < 1e-6
    # eq. 20: W_S* = s / ((s + lambda) S*)
    s0 = 1j * 3.0
    lam = W.params["lambda"]
    assert W.WS(s0) == pytest.approx(s0 / ((s0 + lam) * S(s0)), rel=1e-8)


def test_every_weight_is_stable_proper_minimum_phase(paper_axis):
    G = control.tf(axis_ss(paper_axis)[0, 0])
    for W in (standard_weights(PAPER_SPECS), zero_preserving_weights(G, specs_from_axis(paper_axis))):
        for sys in (W.WS, W.WT):
            ss = control.ss(sys)
            assert np.all(ss.poles().real < 0)
            assert np.all(ss.zeros().real < 0)
            assert np.isfinite(hinf_norm(ss)[0])


def test_bad_weights_are_rejected_with_a_message():
    with pytest.raises(WeightError, match="unstable"):
        check_weight(control.tf([1], [1, -1]), "W_S")
    with pytest.raises(WeightError, match="improper"):
        check_weight(control.tf([1, 0, 1], [1, 1]), "W_T")
    with pytest.raises(WeightError, match="not minimum phase"):
        check_weight(control.tf([1, -2], [1, 3]), "W_S")
    with pytest.raises(WeightError, match="nothing for the zero-preserving target"):
        # its only zero is a well-damped right-half-plane one: nothing T* could carry
        zero_preserving_weights(control.tf([1, -1], [1, 2, 3]), PAPER_SPECS)


@pytest.mark.parametrize(
    "kw",
    [
        dict(rise_time=-1, settling_time=1, overshoot=0.05),
        dict(rise_time=0.2, settling_time=0.1, overshoot=0.05),
        dict(rise_time=0.1, settling_time=0.2, overshoot=1.5),
        dict(rise_time=float("nan"), settling_time=0.2, overshoot=0.05),
    ],
)
def test_infeasible_specs(kw):
    with pytest.raises(SpecError):
        TimeSpecs(**kw)


def test_zpk_ss_keeps_lightly_damped_roots_exact():
    z = np.array([-0.01 + 40j, -0.01 - 40j, -3000.0, -0.02])
    p = np.array([-1e-3, -5 + 60j, -5 - 60j, -2000.0, -2500.0])
    s = zpk_ss(z, p, 3.0)

    def key(r):
        return np.array(sorted(r, key=lambda x: (round(abs(x), 6), x.imag)))

    np.testing.assert_allclose(key(s.zeros()), key(z), rtol=1e-9)
    np.testing.assert_allclose(key(s.poles()), key(p), rtol=1e-9)


def test_right_half_plane_zeros_are_left_to_the_plant_or_carried_mirrored():
    # a non-minimum-phase zero far above the band (here 3e5 rad/s against a 0.1 s rise time)
    # cannot be carried by T* (1/T* unstable) and limits nothing: it is dropped, and reported;
    # a well-damped (real) right-half-plane zero inside the band is no mode T* would carry:
    # it is left to the plant and reported; the lightly damped pair is carried
    specs = TimeSpecs(0.1, 0.15, 0.05)
    w0 = 40.0
    base = np.array([1.0, 2 * 0.02 * w0, w0**2])
    den = np.polymul([1.0, 1.0], [1.0, 2 * 0.05 * 80, 80.0**2])
    W = zero_preserving_weights(control.tf(np.polymul(base, [-1.0 / 3e5, 1.0]), den), specs)
    (z,) = W.params["far_rhp_zeros_not_preserved"]
    assert z[0] == pytest.approx(3e5, rel=1e-6) and z[1] == 0.0
    W = zero_preserving_weights(control.tf(np.polymul(base, [-1.0 / 30.0, 1.0]), den), specs)
    (z,) = W.params["rhp_zeros_not_preserved"]
    assert z == pytest.approx([30.0, 0.0], rel=1e-9)
    assert len(W.params["preserved_zeros"]) == 2


def test_lightly_damped_right_half_plane_pair_is_carried_mirrored():
    # a balanced truncation of a closed velocity loop can move the anti-resonance (damping
    # ~0.009) just across the imaginary axis (seen on random axis 5 of seed 0: 0.54 +- 34.6j);
    # T* carries it by its magnitude, mirrored: |T*| still vanishes at 34.6 rad/s, W_T* is stable
    specs = TimeSpecs(0.15, 0.19, 0.05)
    zr = np.array([0.544557 + 34.635245j, 0.544557 - 34.635245j, -40.0])
    W = zero_preserving_weights(control.tf([1.0], [1.0]), specs, plant_zeros=zr)
    np.testing.assert_allclose(
        sorted(np.array(W.params["rhp_zeros_mirrored"])[:, 1]), [-34.635245, 34.635245]
    )
    mirrored = -zr[0].real + 1j * zr[0].imag
    assert abs(W.T_target(mirrored)) < 1e-9
    assert abs(W.T_target(1j * abs(zr[0]))) < 0.05  # a notch at the zero's frequency
    for sys in (W.WS, W.WT):
        assert np.all(control.ss(sys).poles().real < 0)


# The position plant of an ordinary axis (motor_inertia 4e-3, link_inertia 300, gear_ratio 120,
# stiffness 1.2e6, damping 400, frictions 5e-3 and 3, torque constant 0.8): the zeros of the
# order-8 truncation of its closed velocity loop, and its position specs (specs_from_axis,
# position_specs).  Two lightly damped pairs: the anti-resonance (62.75 rad/s, damping 0.0075)
# and the velocity controller's zeros (32.7 rad/s, damping 0.27 < preserve_damping 0.3).
ORDINARY_POSITION_ZEROS = np.array(
    [-1427.03353, -244.955027, -0.46768407 + 62.75290762j, -0.46768407 - 62.75290762j, -37.8952919]
    + [-8.89263575 + 31.46735483j, -8.89263575 - 31.46735483j]
)
ORDINARY_POSITION_SPECS = TimeSpecs(0.10431317679085905, 0.12666600038890027, 0.05)


def test_two_preserved_pairs_keep_the_target_rolling_off():
    # Regression: "T*(inf) = 2.25 must lie in (0, 1)" (exit 2 of `design --axis` on that axis).
    # The old rule put a pole at >= 1.5 beta for each further preserved zero (all below beta),
    # multiplying T*(inf) by ~3.4 beta^2/|z|^2 per pair.  Now a further pair gets a pole pair at
    # its own frequency, so T*(inf) = (omega_d / |z_fast|)^2 (beta / omega_f)^2 = 0.0284 here.
    from lpv_hinf.workflow.design import DesignOptions

    c = DesignOptions().position_zero_preserving
    W = zero_preserving_weights(
        control.tf([1.0], [1.0]), ORDINARY_POSITION_SPECS, choices=c, plant_zeros=ORDINARY_POSITION_ZEROS
    )
    p = W.params
    wd = p["omega_d"]
    expected = (wd / abs(ORDINARY_POSITION_ZEROS[2])) ** 2 / c.proper_ratio**2
    T_inf = float(np.asarray(control.ss(W.T_target).D).reshape(()))
    assert T_inf == pytest.approx(expected, rel=1e-9)
    assert abs(W.T_target(0j)) == pytest.approx(1.0, rel=1e-9)
    # both lightly damped pairs are carried (|T*| vanishes there), the well-damped zeros are not
    for z in ORDINARY_POSITION_ZEROS[[2, 5]]:
        assert abs(W.T_target(z)) < 1e-9
    assert len(p["preserved_zeros"]) == 4
    assert p["preserved_rule"] == "below_threshold" and p["proper_pair_raised_by"] == 1.0
    # the further pair's poles sit at its natural frequency, with the dominant damping
    assert np.abs(np.array(p["notch_poles"]) @ [1, 1j]) == pytest.approx(abs(ORDINARY_POSITION_ZEROS[5]))
    # above the band |T*| falls toward T*(inf) (it rolls off) and the weights are valid
    w = np.logspace(np.log10(10 * wd), 6, 50)
    assert np.all(np.abs(W.T_target(1j * w)) <= max(abs(W.T_target(1j * 10 * wd)), 1.0))
    for sys in (W.WS, W.WT):
        check_weight(control.tf(sys), "W")


def test_zeros_far_inside_the_band_raise_the_proper_pair():
    # preserved zeros at a tenth of the dominant frequency would give T*(inf) > 1 with the proper
    # pair at 3 beta: it moves up until T*(inf) = MAX_TARGET_HF_GAIN, and says by how much
    from lpv_hinf.synthesis.weights import MAX_TARGET_HF_GAIN

    specs = TimeSpecs(0.1, 0.15, 0.05)
    w0 = 3.0  # omega_d is about 33 rad/s for this rise time
    zr = np.roots([1.0, 2 * 0.01 * w0, w0**2])
    W = zero_preserving_weights(control.tf([1.0], [1.0]), specs, plant_zeros=zr)
    T_inf = float(np.asarray(control.ss(W.T_target).D).reshape(()))
    assert T_inf == pytest.approx(MAX_TARGET_HF_GAIN, rel=1e-9)
    assert W.params["proper_pair_raised_by"] > 1.0
    assert abs(W.T_target(zr[0])) < 1e-9


def test_heavily_damped_and_undamped_transmissions_still_give_weights(paper_axis):
    # an anti-resonance damped above preserve_damping: the least damped pair is carried anyway;
    # an undamped one (no shaft damping, no link friction): carried at damping MIN_PRESERVED_DAMPING
    from lpv_hinf.synthesis.weights import MIN_PRESERVED_DAMPING

    specs = specs_from_axis(paper_axis)
    wide = paper_axis.with_(damping=2 * 0.5 * math.sqrt(paper_axis.stiffness * paper_axis.link_inertia))
    W = zero_preserving_weights(control.tf(axis_ss(wide)[0, 0]), specs)
    assert W.params["preserved_rule"] == "least_damped_pair"
    z = np.array(W.params["preserved_zeros"]) @ [1, 1j]
    assert -z[0].real / abs(z[0]) == pytest.approx(
        0.5 + 7.86558869341982 / (2 * math.sqrt(2401201.6 * 1547)), rel=1e-3
    )
    bare = paper_axis.with_(damping=0.0, link_friction=0.0)
    W = zero_preserving_weights(control.tf(axis_ss(bare)[0, 0]), specs)
    z = np.array(W.params["preserved_zeros"]) @ [1, 1j]
    np.testing.assert_allclose(-z.real / np.abs(z), MIN_PRESERVED_DAMPING, rtol=1e-9)
    np.testing.assert_allclose(np.abs(z), math.sqrt(bare.stiffness / bare.link_inertia), rtol=1e-9)
    for sys in (W.WS, W.WT):
        check_weight(control.tf(sys), "W")
