"""The foundation's "done when" on the shipped paper axis (issue: foundation).

Controllers designed at the nominal link inertia (1547 kg m^2), evaluated at the nominal
axis and at +30 % link inertia (the paper's robustness test, Sec. 3 and 5), in continuous
time and in discrete time at the default sample time (0.5 ms, ZOH plant).
"""

import math

import numpy as np
import pytest

from lpv_hinf.implement.discrete import sos_stable
from lpv_hinf.model.axis import anti_resonance


def test_standard_weights_reproduce_the_paper_failure(paper_axis, paper_standard_design):
    m = paper_standard_design.velocity.metrics["continuous"]
    war = anti_resonance(paper_axis)[0]
    # a closed-loop mode within 10 % of the anti-resonance with damping < 0.05 ...
    assert m.zeta_min < 0.05
    assert abs(m.zeta_min_frequency - war) / war < 0.10
    # ... and a ringing link: link overshoot > 50 % in the velocity step
    assert m.link.overshoot > 0.50
    # while the motor looks fine
    assert m.motor.overshoot < 0.05


def _targets(m, settle, link_os, motor_os=0.05):
    assert m.stable
    assert m.link.settling_time <= settle, m.link
    assert m.link.overshoot <= link_os, m.link
    assert m.motor.overshoot <= motor_os, m.motor
    assert m.steady_state_error <= 1e-3


@pytest.mark.parametrize("case", ["continuous", "discrete"])
def test_zero_preserving_fixes_the_velocity_loop(paper_design, case):
    v = paper_design.velocity
    _targets(v.metrics[case], 0.30, 0.05)
    _targets(v.metrics[f"{case}_plus30"], 0.45, 0.10, motor_os=0.10)


@pytest.mark.parametrize("case", ["continuous", "discrete", "continuous_plus30", "discrete_plus30"])
def test_position_loop_overshoot(paper_design, case):
    m = paper_design.position.metrics[case]
    assert m.stable and m.motor.overshoot <= 0.05


@pytest.mark.parametrize("loop", ["velocity", "position"])
def test_damping_of_all_closed_loop_poles(paper_design, loop):
    # better than the paper's own zero-preserving design (its eq. 22 leaves the 77 rad/s resonance at 0.037)
    for case, m in getattr(paper_design, loop).metrics.items():
        assert m.zeta_min >= 0.2, (loop, case, m.zeta_min)


def test_honest_numbers_of_the_delivered_velocity_loop(paper_design):
    # Reproduces what an independent re-measurement found (issue "Honest numbers"): the 2 % settling
    # of 0.18 s hides a tail that leaves the 1 % band only at 0.47 s; the load step recovers in ~18 s.
    m = paper_design.velocity.metrics["continuous"]
    assert m.link.settling_time == pytest.approx(0.179, abs=0.01)
    assert m.link.settling_time_1pct == pytest.approx(0.472, abs=0.02)
    assert m.load_recovery_time == pytest.approx(18.5, rel=0.1)
    assert m.load_iae_10s == pytest.approx(3.52, rel=0.05)  # 3.5 in the 10 s re-measurement
    assert m.load_iae > m.load_iae_10s  # charged until recovery
    assert m.noise_gain == pytest.approx(0.82, rel=0.03)


def test_position_loop_tail_is_visible(paper_design):
    # a closed-loop pole near -0.059 rad/s: the 2 % band (0.29 s) hides it, the 1 % band and tau do not
    m = paper_design.position.metrics["continuous"]
    assert m.slowest_time_constant == pytest.approx(1 / 0.059, rel=0.05)
    assert m.link.settling_time < 0.35
    assert m.link.settling_time_1pct > 5.0
    assert m.horizon >= 8 * m.slowest_time_constant * 0.999


def test_sensitivity_peak_against_an_independent_sweep(paper_design, paper_axis):
    # reference: python-control's own frequency response on 400k log-spaced points (not our sweep),
    # which gives 1.1078 at 293 rad/s; AB13DD alone returned 1.0 on this S
    import control

    from lpv_hinf.analysis.loops import velocity_loop

    L = velocity_loop(paper_axis, paper_design.velocity.continuous).L
    S = control.feedback(control.ss([], [], [], [[1.0]]), L)
    w = np.logspace(-3, 5, 400_000)
    ref = float(np.max(np.abs(control.frequency_response(S, w).magnitude)))
    assert ref == pytest.approx(1.1078, abs=2e-4)
    assert paper_design.velocity.metrics["continuous"].sensitivity_peak == pytest.approx(ref, rel=1e-5)


def test_robust_pi_yardstick(paper_design, paper_axis):
    # the PI with the lowest load IAE at the H-infinity loop's own zeta_min, disk margin and noise gain
    import control

    from lpv_hinf.analysis.baseline import pi_controller
    from lpv_hinf.analysis.loops import velocity_loop

    h = paper_design.velocity.metrics["continuous"]
    r = paper_design.robust_baseline.velocity
    assert r.bounds.feasible
    m = r.metrics["continuous"]
    assert m.zeta_min >= h.zeta_min - 1e-6
    assert m.disk_margin >= h.disk_margin * (1 - 1e-3)
    assert m.noise_gain <= h.noise_gain * (1 + 1e-3)
    # re-check the noise gain with python-control's frequency response up to Nyquist (independent)
    loop = velocity_loop(paper_axis, pi_controller(r.kp, r.ki))
    w = np.logspace(-3, math.log10(math.pi / 5e-4), 200_000)
    C = pi_controller(r.kp, r.ki)
    cs = np.abs(
        control.frequency_response(C, w).complex / (1 + control.frequency_response(loop.L, w).complex)
    )
    assert float(np.max(cs)) == pytest.approx(m.noise_gain, rel=1e-3)
    # the re-measurement found a PI at 0.36 (10 s IAE); this search finds a better one
    assert 0.2 < m.load_iae < 0.37
    # and the delivered H-infinity loop is an order of magnitude worse on the load step (stated honestly)
    assert h.load_iae / m.load_iae > 8.0


def test_setpoint_weighted_pis_on_the_reference(paper_design):
    for blk in (paper_design.baseline, paper_design.robust_baseline):
        v = blk.velocity
        b = v.setpoint_weight
        assert 0.0 <= b <= 1.0
        plain = v.metrics["continuous"].link
        weighted = v.weighted_metrics["continuous"].link
        # the prefilter F = (b s + ki)/(s + ki) never makes the tuned reference cost worse:
        assert weighted.itae <= plain.itae * (1 + 1e-6)


def test_pi_baseline_is_tuned_and_reasonable(paper_design):
    b = paper_design.baseline.velocity
    # docs/tutorial.md: a PI tuned for the reference step lands near kp 0.8 A s/rad, ki 0.3 rad/s
    assert b.kp == pytest.approx(0.8, rel=0.25)
    assert b.ki == pytest.approx(0.3, rel=0.35)
    m = b.metrics["continuous"]
    assert m.zeta_min > 0.4 and m.link.settling_time < 0.2


def test_controllers_are_implementable(paper_design):
    for loop in (paper_design.velocity, paper_design.position):
        p = np.asarray(loop.continuous.poles())
        z = np.asarray(loop.continuous.zeros())
        assert len(z) <= len(p)  # proper
        unstable = p[p.real > 1e-9]
        assert unstable.size == 0, (loop.loop, unstable)  # stable apart from the integrator
        assert sos_stable(loop.sos)
        assert np.all(np.isfinite(loop.sos))
    integ = np.abs(paper_design.velocity.continuous.poles()) < 1e-9
    assert integ.sum() == 1  # integral action in the velocity loop


def test_gamma_is_rechecked_independently(paper_design):
    for loop in (paper_design.velocity, paper_design.position):
        s = loop.synthesis
        assert s.closed_loop_norm <= s.gamma * (1 + 1e-6)
        assert s.gamma == pytest.approx(s.gamma_opt * 1.05, rel=1e-9)


def test_design_json_follows_the_contract(paper_design):
    doc = paper_design.to_json()
    assert set(doc["axis"]) >= {
        "motor_inertia",
        "link_inertia",
        "gear_ratio",
        "stiffness",
        "damping",
        "motor_friction",
        "link_friction",
        "torque_constant",
    }
    assert doc["weights"] == "zero-preserving"
    for loop in ("velocity", "position"):
        d = doc[loop]
        assert set(d["continuous"]) == {"gain", "zeros", "poles"}
        assert all(len(r) == 6 and r[3] == 1.0 for r in d["sos"])
        assert math.isfinite(d["gamma"]) and "metrics" in d
    assert "continuous" in doc["baseline_pi"]["velocity"] and "metrics" in doc["baseline_pi"]["velocity"]
    assert "metrics" in doc["baseline_robust_pi"]["velocity"]
    m = doc["velocity"]["metrics"]["continuous"]
    for key in (
        "stable",
        "zeta_min",
        "sensitivity_peak",
        "complementary_peak",
        "noise_gain",
        "disk_margin",
        "load_iae",
        "load_recovery_time",
        "slowest_time_constant",
    ):
        assert key in m, key
    for out in ("motor", "link"):
        assert {"overshoot", "settling_time", "settling_time_1pct", "settled"} <= set(m[out])


def test_pi_yardsticks_are_typed_and_give_the_design_json_blocks(paper_design):
    """The report and the CLI read the yardsticks' attributes; as_dict() is their design.json block
    (the layout of docs/metrics.md, "baseline_pi" / "baseline_robust_pi")."""
    from lpv_hinf.jsonfile import json_value

    ref, rob = paper_design.baseline, paper_design.robust_baseline
    doc = paper_design.to_json()
    # to_json spells the non-finite numbers by the JSON convention (lpv_hinf.jsonfile)
    assert doc["baseline_pi"] == json_value(ref.as_dict()) and doc["baseline_robust_pi"] == json_value(
        rob.as_dict()
    )
    v = doc["baseline_pi"]["velocity"]
    assert list(v) == ["kp", "ki", "continuous", "sos", "metrics", "setpoint_weighted", "tuning_cost"]
    assert (
        list(doc["baseline_robust_pi"]["velocity"])[-1] == "bounds"
        and "position" not in doc["baseline_robust_pi"]
    )
    assert (v["kp"], v["ki"], v["setpoint_weighted"]["b"]) == (
        ref.velocity.kp,
        ref.velocity.ki,
        ref.velocity.setpoint_weight,
    )
    assert v["metrics"]["continuous"] == json_value(ref.velocity.metrics["continuous"].as_dict())
    assert doc["baseline_pi"]["position"]["kp"] == ref.position.kp
    assert doc["baseline_robust_pi"]["velocity"]["bounds"]["feasible"] is rob.velocity.bounds.feasible
    # the controllers are the objects the figures draw: C(s) = kp (s + ki) / s (s C -> kp ki), F(0) = 1
    C, kp, ki = ref.velocity.controller, ref.velocity.kp, ref.velocity.ki
    assert float(np.real(C(1e-6j) * 1e-6j)) == pytest.approx(kp * ki, rel=1e-5)
    assert float(np.real(ref.velocity.setpoint_prefilter(0))) == pytest.approx(1.0, rel=1e-12)
    assert np.array_equal(np.asarray(v["sos"]), ref.velocity.sos)
