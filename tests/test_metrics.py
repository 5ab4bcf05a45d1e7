"""Metrics that cannot be gamed (docs/metrics.md), checked against closed forms and python-control."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from lpv_hinf.analysis.loops import ClosedLoop
from lpv_hinf.analysis.metrics import (
    load_metrics,
    noise_gain,
    response_horizon,
    step_metrics,
    step_response,
)
from lpv_hinf.lti.norms import hinf_norm_checked, peak_gain_sweep


def _random_stable(n: int, seed: int, dt: float | None = None) -> control.StateSpace:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    sys = control.ss(A, rng.normal(size=(n, 2)), rng.normal(size=(3, n)), rng.normal(size=(3, 2)))
    return control.sample_system(sys, dt, method="zoh") if dt else sys


@pytest.mark.parametrize("dt", [None, 0.01])
def test_step_response_matches_python_control(dt):
    # reference: control.forced_response (scipy lsim / dlsim), an independent integrator
    sys = _random_stable(6, 3, dt)
    h = dt or 1e-3
    t = np.arange(2001) * h
    ours = step_response(sys, 1, t)
    ref = control.forced_response(sys, t, np.vstack([np.zeros_like(t), np.ones_like(t)])).outputs
    np.testing.assert_allclose(ours, ref, rtol=1e-7, atol=1e-9)


def test_step_response_ill_conditioned_path_matches():
    # a Jordan block (defective A) forces the block-recursion path
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    sys = control.ss(A, [[0.0], [0.0], [1.0]], [[1.0, 0.0, 0.0]], [[0.0]])
    t = np.linspace(0.0, 8.0, 801)
    y = step_response(sys, 0, t)[0]
    # closed form: 1/(s+1)^3 step -> 1 - e^-t (1 + t + t^2/2)
    np.testing.assert_allclose(y, 1 - np.exp(-t) * (1 + t + t**2 / 2), atol=1e-12)


def test_settling_is_about_the_reference_not_the_end_value():
    t = np.linspace(0, 10, 10001)
    # a tail parked just inside the 2 % band: 1.0195 decaying with tau = 5 s
    y = 1 - np.exp(-t / 0.02) + 0.0195 * np.exp(-t / 5.0) * (t > 0.2)
    m = step_metrics(t, y)
    assert m.settled and m.settling_time < 0.25
    # the 1 % band exposes it: 0.0195 e^{-t/5} = 0.01 at t = 5 ln 1.95 = 3.34 s
    assert m.settling_time_1pct == pytest.approx(5 * math.log(1.95), abs=2e-3)
    # a steady-state error of 1.5 %: settled in 2 %, never in 1 % (about 1.0, not the end value)
    m = step_metrics(t, 0.985 * (1 - np.exp(-t / 0.05)))
    assert m.settled and not m.settled_1pct and m.settling_time_1pct == t[-1]


def test_horizon_covers_the_slowest_mode():
    sys = control.ss(control.tf([1.0], [1.0 / 0.059, 1.0]))  # pole at -0.059 rad/s (the paper position loop)
    assert response_horizon(sys, 2.0) == pytest.approx(8.0 / 0.059, rel=1e-9)


def _loop_with_load_response(H: control.TransferFunction) -> ClosedLoop:
    """A ClosedLoop whose load input (1) drives output 0 through H; twist outputs equal (no ringing)."""
    h = control.ss(H)
    n = h.nstates
    B = np.hstack([np.zeros((n, 1)), np.asarray(h.B), np.zeros((n, 1))])
    C = np.vstack([np.asarray(h.C), np.asarray(h.C), np.zeros((1, n))])
    sys = control.ss(h.A, B, C, np.zeros((3, 3)))
    return ClosedLoop(
        sys=sys, L=control.ss([], [], [], [[1.0]]), outputs=("motor_velocity", "link_velocity", "u")
    )


def test_load_iae_is_integrated_until_recovery():
    # step through s/(s+1)^2 gives e(t) = t e^-t: peak 1/e at t = 1
    lm = load_metrics(_loop_with_load_response(control.tf([1.0, 0.0], [1.0, 2.0, 1.0])), "motor_velocity")
    assert lm.peak == pytest.approx(1 / math.e, rel=1e-6)
    # recovered when t e^-t = 0.01/e, on the falling side
    from scipy.optimize import brentq

    tr = brentq(lambda t: t * math.exp(-t) - 0.01 / math.e, 1.5, 20.0)
    assert lm.recovered and lm.recovery_time == pytest.approx(tr, abs=5e-3)
    assert lm.iae == pytest.approx(1 - (1 + tr) * math.exp(-tr), rel=1e-3)
    assert not lm.rings


def test_slow_recovery_is_charged_in_full():
    # two loops with the same first second; the second recovers with tau = 20 s: its IAE must grow
    fast = load_metrics(_loop_with_load_response(control.tf([1.0, 0.0], [1.0, 2.0, 1.0])), "motor_velocity")
    slow_tf = (
        control.tf([1.0, 0.0], [1.0, 2.0, 1.0])
        + control.tf([0.05], [20.0, 1.0])
        - control.tf([0.05], [0.1, 1.0])
    )
    slow = load_metrics(_loop_with_load_response(slow_tf), "motor_velocity")
    # the slow term 0.05 e^{-t/20} falls below 1 % of the peak at t = 20 ln(0.05 / (0.01 peak))
    assert slow.recovery_time == pytest.approx(20 * math.log(0.05 / (0.01 * slow.peak)), abs=0.1)
    assert slow.horizon >= 8 * 20.0
    # what a fixed window misses: the tail after 10 s, int_10^tr 0.05 e^{-t/20} dt
    tr = slow.recovery_time
    assert slow.iae - slow.iae_10s == pytest.approx(1.0 * (math.exp(-0.5) - math.exp(-tr / 20)), rel=1e-3)
    assert fast.iae == pytest.approx(fast.iae_10s, abs=5e-3)  # recovered by 7.6 s: little left after


def test_noise_gain_up_to_nyquist():
    # G = 1/s, C = k: noise -> u is -k s/(s + k); peak k at infinity, k wN / sqrt(wN^2 + k^2) up to wN
    k, wN = 50.0, 200.0
    from lpv_hinf.analysis.loops import close_loop

    P = control.ss([[0.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]])
    loop = close_loop(P, control.ss([], [], [], [[k]]), ("y",))
    assert noise_gain(loop, "u") == pytest.approx(k, rel=1e-6)
    assert noise_gain(loop, "u", max_frequency=wN) == pytest.approx(k * wN / math.hypot(wN, k), rel=1e-6)


def test_sweep_finds_a_narrow_resonance_and_agrees_with_ab13dd():
    wn, z = 77.0, 1e-4
    sys = control.ss(control.tf([wn**2], [1.0, 2 * z * wn, wn**2]))
    peak = 1 / (2 * z * math.sqrt(1 - z * z))  # closed form of the resonant peak
    assert peak_gain_sweep(sys)[0] == pytest.approx(peak, rel=1e-6)
    e = hinf_norm_checked(sys)
    assert e.method == "agree" and e.value == pytest.approx(peak, rel=1e-6)


def test_current_peak_of_the_reference_step_matches_an_independent_simulation(paper_axis):
    # the reference PI of docs/metrics.md (kp 0.8 A s/rad, ki 0.3 rad/s) with and without a
    # setpoint weight: u/r = C F / (1 + C G) simulated by python-control on a fine grid
    from lpv_hinf.analysis.baseline import pi_controller, setpoint_prefilter
    from lpv_hinf.analysis.metrics import velocity_metrics
    from lpv_hinf.model.axis import axis_ss

    C = pi_controller(0.8, 0.3)
    G = control.tf(axis_ss(paper_axis)[0, 0])
    for F in (None, setpoint_prefilter(0.3, 0.5)):
        m = velocity_metrics(paper_axis, C, prefilter=F)
        u_r = control.feedback(C, G) * (1 if F is None else F)
        t = np.linspace(0.0, 2.0, 40001)
        _, u = control.step_response(u_r, t)
        assert m.current_peak == pytest.approx(float(np.max(np.abs(u))), rel=1e-3)
    # without a setpoint weight the proportional kick kp is the peak
    assert velocity_metrics(paper_axis, C).current_peak == pytest.approx(0.8, rel=0.05)
