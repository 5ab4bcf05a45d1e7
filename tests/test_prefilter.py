"""Reference prefilters by H-infinity model matching (lpv_hinf.synthesis.prefilter, workflow.two_dof).

References: the target model's 1 % settling product 6.6384 solves (1 + x) exp(-x) = 0.01
(checked here by scipy); the Riccati optimum of each model-matching problem is the checked
SB10FD bisection (lpv_hinf.synthesis.riccati), an independent solution of the same problem;
every response figure is re-measured with lpv_hinf.analysis.metrics, which the prefilter
search does not use for its criterion.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from lpv_hinf.analysis.baseline import pi_controller
from lpv_hinf.analysis.loops import velocity_loop
from lpv_hinf.analysis.metrics import step_response, velocity_metrics
from lpv_hinf.errors import SpecError, SynthesisError
from lpv_hinf.examples import load_example
from lpv_hinf.implement.discrete import discretize, sos_ss
from lpv_hinf.synthesis.prefilter import MODEL_SETTLING_PRODUCT, model_matching_prefilter, target_model
from lpv_hinf.workflow.design import DesignOptions
from lpv_hinf.workflow.two_dof import ReferenceTargets, tune_velocity_prefilter

AXIS = load_example("paper").axis
ROBUST_PI = (0.8183, 4.081)  # the robust PI of the paper axis (tests/test_design_paper.py)


def _r(C):
    loop = velocity_loop(AXIS, C)
    s = loop.sys
    idx = [loop.index("link_velocity"), loop.index("motor_velocity"), loop.index("u")]
    return control.ss(s.A, s.B[:, :1], s.C[idx, :], s.D[idx, :1])


def test_target_model_settles_in_one_percent_band_at_the_stated_time():
    x = brentq(lambda x: (1 + x) * math.exp(-x) - 0.01, 1.0, 20.0)
    assert MODEL_SETTLING_PRODUCT == pytest.approx(x, abs=1e-4)
    M = target_model(0.2)
    t = np.linspace(0, 1, 20001)
    _, y = control.step_response(M, t)
    late = t[np.abs(1 - y) > 0.01]
    assert late[-1] == pytest.approx(0.2, abs=1e-3)
    with pytest.raises(SynthesisError):
        target_model(-1.0)


def test_model_matching_prefilter_is_stable_unit_dc_and_matches_riccati():
    C = pi_controller(*ROBUST_PI)
    res = model_matching_prefilter(_r(C), 0.15, current_weight=0.3)
    F = res.prefilter
    assert np.all(np.linalg.eigvals(F.A).real < 0)
    assert float(np.real(control.dcgain(F))) == pytest.approx(1.0, abs=1e-12)
    # LMI level (1 % back-off) against the independent Riccati optimum of the same problem
    assert res.riccati_gamma is not None
    assert res.gamma == pytest.approx(res.riccati_gamma, rel=0.03)
    # the link follows the target far better than without the prefilter (time domain, re-measured)
    loop_f, loop_1 = velocity_loop(AXIS, C, prefilter=F), velocity_loop(AXIS, C)
    t = np.linspace(0, 2.0, 4001)
    _, m = control.step_response(target_model(0.15), t)
    il = loop_f.index("link_velocity")
    # (measured: integrated |link - M| 0.0070 with F against 0.0475 without)
    e_f = np.sum(np.abs(step_response(loop_f.sys, 0, t)[il] - m)) * (t[1] - t[0])
    e_1 = np.sum(np.abs(step_response(loop_1.sys, 0, t)[il] - m)) * (t[1] - t[0])
    assert e_f < 0.25 * e_1


def test_prefilter_of_the_robust_pi_meets_reference_targets_of_the_reference_pi():
    """The robust PI's link settles in 0.69 s (1 %); with the prefilter it must reach the
    reference-tuned PI's 0.156 s (tests/test_design_paper.py) at <= 5 % overshoot and
    <= 1.5 x that PI's 0.868 A peak current, re-measured here."""
    C = pi_controller(*ROBUST_PI)
    assert velocity_metrics(AXIS, C).link.settling_time_1pct > 0.6
    ref_pi = pi_controller(0.8677, 0.2723)
    targets = ReferenceTargets(0.1564, 1.5 * velocity_metrics(AXIS, ref_pi).current_peak)
    choice = tune_velocity_prefilter(AXIS, C, targets)
    F = choice.result.prefilter
    m = velocity_metrics(AXIS, C, prefilter=F)
    assert choice.meets_targets
    assert m.link.settling_time_1pct <= 0.1564
    assert m.link.overshoot <= 0.05 and m.motor.overshoot <= 0.05
    assert m.current_peak <= targets.peak_current
    # feedback figures untouched by the prefilter: same load response
    m1 = velocity_metrics(AXIS, C)
    assert m.load_iae == pytest.approx(m1.load_iae, rel=1e-9)
    assert m.disk_margin == pytest.approx(m1.disk_margin, rel=1e-9)
    # discretized: DC gain exactly one, and the discrete loop meets the settling target too
    Ts = 5e-4
    sos = discretize(F, Ts)
    Fd = sos_ss(sos, Ts)
    assert float(np.real(control.dcgain(Fd))) == pytest.approx(1.0, abs=1e-9)
    Cd = sos_ss(discretize(C, Ts), Ts)
    md = velocity_metrics(AXIS, Cd, Ts=Ts, prefilter=Fd)
    assert md.link.settling_time_1pct <= 1.05 * 0.1564


def test_unstable_loop_and_bad_option_are_refused():
    R = control.ss([[1.0]], [[1.0]], [[1.0], [1.0], [1.0]], [[0.0], [0.0], [0.0]])
    with pytest.raises(SynthesisError, match="not stable"):
        model_matching_prefilter(R, 0.1)
    with pytest.raises(SpecError, match="prefilter"):
        DesignOptions(prefilter="fast")


def test_fast_real_poles_go_fastest_first_while_the_prefilter_stays_proper():
    """A fast complex zero pair (15 000 rad/s) holds one fast real pole back; the fastest
    (30 000 rad/s) goes, the next (20 000) stays.  Before, keeping F proper kept every fast
    pole, and a random axis's prefilter kept one above Nyquist (z = -0.6 after Tustin).
    Reference: the factors written out by hand; the static gain must stay that of F."""
    from lpv_hinf.synthesis.prefilter import _drop_fast_real_roots

    num = np.polymul([1.0, 15000.0, 15000.0**2], [1.0, 5.0])
    den = np.polymul(np.polymul([1.0, 10.0], [1.0, 20000.0]), np.polymul([1.0, 30000.0], [1.0, 8.0]))
    F = control.ss(control.tf(num, den))
    F2 = _drop_fast_real_roots(F, 1257.0)
    poles = np.sort(np.abs(np.linalg.eigvals(np.asarray(F2.A))))
    np.testing.assert_allclose(poles, [8.0, 10.0, 20000.0], rtol=1e-6)
    assert float(control.dcgain(F2)) == pytest.approx(float(control.dcgain(F)), rel=1e-9)
    # below the cut the response is that of F within the dropped factor's 1/(1 + s/30000)
    w = 50.0
    r = abs(F2(1j * w) / F(1j * w))
    assert r == pytest.approx(abs(1 + 1j * w / 30000.0), rel=1e-6)


def _error_norm(R, M, F, rho=0.3):
    """Independent ||[M - T_l F; 0.3 (M - T_m F); rho U F; 1e-3 F]||_inf by a dense frequency
    sweep of the transfer functions (python-control), not the synthesis plant's own algebra."""
    w = np.logspace(-1, 5, 6000)
    s = 1j * w
    T = np.array([control.ss(R[i, 0])(s) for i in range(3)])
    m = control.ss(M)(s)
    f = control.ss(F)(s)
    e = np.vstack([m - T[0] * f, 0.3 * (m - T[1] * f), rho * T[2] * f, 1e-3 * f])
    return float(np.max(np.linalg.norm(e, axis=0)))


def test_two_loop_matching_bounds_the_error_on_each_loop():
    """One prefilter matched on the loop at the nominal and at +30 % link inertia (the robust
    PI's loop, paper axis): its level bounds each loop's own matching error (re-measured by
    a frequency sweep), and it is no lower than either loop's single-loop optimum (stacking
    channels can only raise the optimum); the LMI level agrees with Riccati's."""
    C = pi_controller(*ROBUST_PI)
    ax30 = AXIS.with_(link_inertia=1.3 * AXIS.link_inertia)
    loop30 = velocity_loop(ax30, C)
    s = loop30.sys
    idx = [loop30.index("link_velocity"), loop30.index("motor_velocity"), loop30.index("u")]
    R30 = control.ss(s.A, s.B[:, :1], s.C[idx, :], s.D[idx, :1])
    R0 = _r(C)
    kw = dict(current_weight=0.3, tail_emphasis=1.0, order=20)
    both = model_matching_prefilter([R0, R30], [0.15, 0.15], **kw)
    singles = [model_matching_prefilter(R, 0.15, **kw) for R in (R0, R30)]
    M = target_model(0.15)
    # measured: 0.397 on each loop at gamma 0.411 (Riccati 0.407); single-loop optima 0.266 and
    # 0.312.  F is scaled to F(0) = 1 after the synthesis, hence the 1 % allowance.
    for R in (R0, R30):
        assert _error_norm(R, M, both.prefilter) <= 1.01 * both.gamma
    assert both.gamma >= max(r.gamma for r in singles) * (1 - 0.02)
    if both.riccati_gamma is not None:
        assert both.gamma == pytest.approx(both.riccati_gamma, rel=0.03)
    # one target per loop and one weight per loop: a count mismatch is refused
    with pytest.raises(SynthesisError, match="one target per loop"):
        model_matching_prefilter([R0, R30], [0.15, 0.15, 0.2])
    with pytest.raises(SynthesisError, match="weight per loop"):
        model_matching_prefilter([R0, R30], 0.15, loop_weights=[1.0])


@pytest.mark.slow
def test_velocity_prefilter_pools_nominal_and_two_loop_candidates_and_records_them():
    """With a +30 % axis the search pools candidates matched on the nominal loop alone and on
    both loops; the delivered one is the least-missing damped one of the recorded front, and its recorded
    settling times are those re-measured here (lpv_hinf.analysis.metrics on the full loops)."""
    C = pi_controller(*ROBUST_PI)
    ax30 = AXIS.with_(link_inertia=1.3 * AXIS.link_inertia)
    ref_pi = pi_controller(0.8677, 0.2723)
    m_ref, m_ref30 = velocity_metrics(AXIS, ref_pi), velocity_metrics(ax30, ref_pi)
    targets = ReferenceTargets(
        m_ref.link.settling_time_1pct,
        1.5 * m_ref.current_peak,
        robust_axis=ax30,
        robust_link_settling_1pct=m_ref30.link.settling_time_1pct,
    )
    choice = tune_velocity_prefilter(AXIS, C, targets)
    front = choice.front
    assert {r["matched_loops"] for r in front} == {1, 2}
    assert len(front) == choice.candidates
    best = front[choice.front_index]
    # a damped candidate (prefilter poles damped >= 0.3) ranks before any lightly damped one;
    # among them the least worst miss wins
    damped = [r for r in front if r["prefilter_damping"] >= 0.3] or front
    assert best["miss"] == min(r["miss"] for r in damped)
    assert best["prefilter_damping"] >= 0.3 or not [r for r in front if r["prefilter_damping"] >= 0.3]
    assert best["matched_loops"] == choice.matched_loops
    F = choice.result.prefilter
    m, m30 = velocity_metrics(AXIS, C, prefilter=F), velocity_metrics(ax30, C, prefilter=F)
    assert best["settling_1pct"] == pytest.approx(m.link.settling_time_1pct, rel=1e-9)
    assert best["settling_1pct_plus30"] == pytest.approx(m30.link.settling_time_1pct, rel=1e-9)
    assert choice.meets_targets == (best["miss"] == 0.0)


def test_loop_model_of_the_prefilter_synthesis_is_as_damped_as_the_loop():
    """Balanced truncation to order 10 can invent a lightly damped mode (here: a loop of seven
    modes damped 0.35-0.9 whose order-10 truncation has a mode damped 0.19; found by scanning
    seeds of this construction).  The prefilter would invert it and put it into the reference
    response, as it did on the paper axis's position loop (damping 0.235 against the loop's
    0.343).  The model the prefilter is synthesized on keeps the loop's damping."""
    from lpv_hinf.workflow.two_dof import _damping, _reduced

    r = np.random.default_rng(193)
    A = np.zeros((14, 14))
    for k in range(7):
        w, z = 10 ** r.uniform(1, 3), r.uniform(0.35, 0.9)
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-w * w, -2 * z * w]]
    R = control.ss(A, r.normal(size=(14, 1)), r.normal(size=(3, 14)), np.zeros((3, 1)))
    assert _damping(R) == pytest.approx(0.422, abs=1e-3)
    assert _damping(control.ss(control.balred(R, 10, method="truncate"))) < 0.2
    Rr = _reduced(R)
    assert 10 < Rr.nstates < 14
    assert _damping(Rr) >= 0.3
    # the model still describes the loop: its steady state is the loop's
    np.testing.assert_allclose(
        np.ravel(control.dcgain(Rr)),
        np.ravel(control.dcgain(R)),
        rtol=0.02,
        atol=1e-3 * np.abs(control.dcgain(R)).max(),
    )


def test_slow_nearly_cancelling_prefilter_dipole_is_removed_with_the_dc_gain_kept():
    """A prefilter with a dipole at -0.173 / -0.176 rad/s (time constant 5.8 s, the one found on
    random axis 9 of the benchmark against a settling time of 0.42 s) loses it; a dipole
    faster than 1 / settling time, or one whose pole and zero are 10 % apart, is kept.
    Reference: the roots and DC gain, by construction."""
    from lpv_hinf.synthesis.prefilter import cancel_slow_dipoles

    s = control.tf("s")
    core = 400.0 / (s**2 + 28.0 * s + 400.0)
    slow = (s / 0.176 + 1) / (s / 0.173 + 1)
    F = control.ss(core * slow)
    G = cancel_slow_dipoles(F, 1.0 / 0.42)
    assert G.nstates == 2
    assert float(np.real(control.dcgain(G))) == pytest.approx(1.0, rel=1e-9)
    assert np.min(np.abs(control.poles(G))) > 1.0
    # within the settling time's rate: kept
    fast = (s / 17.6 + 1) / (s / 17.3 + 1)
    assert cancel_slow_dipoles(control.ss(core * fast), 1.0 / 0.42).nstates == 3
    # far apart: a real lag, kept
    lag = (s / 0.19 + 1) / (s / 0.173 + 1)
    assert cancel_slow_dipoles(control.ss(core * lag), 1.0 / 0.42).nstates == 3


def test_prefilter_does_not_depend_on_the_unit_of_the_current():
    """The same paper axis and robust PI, once with the current in A and once in mA (torque
    constant / 1000, controller and peak-current target x 1000): the current weights count in
    units of the target, so the same prefilter results.  With the weight in A the mA problem
    weighs the current 1000 x heavier (measured: link settling 0.98 s against 0.15 s).
    Reference: the A problem itself; tolerances 0.1 % on gamma, 1 % on the step (two SDP solves;
    measured 0.03 % and 0.1 %)."""
    ref_pi = pi_controller(0.8677, 0.2723)
    peak = 1.5 * velocity_metrics(AXIS, ref_pi).current_peak
    amps = tune_velocity_prefilter(AXIS, pi_controller(*ROBUST_PI), ReferenceTargets(0.1564, peak))
    axis_ma = AXIS.with_(torque_constant=AXIS.torque_constant / 1000.0)
    C_ma = pi_controller(1000.0 * ROBUST_PI[0], 1000.0 * ROBUST_PI[1])
    milli = tune_velocity_prefilter(axis_ma, C_ma, ReferenceTargets(0.1564, 1000.0 * peak))
    assert milli.current_weight == amps.current_weight
    # the same model-matching problem: the same optimum (its solution F is not unique: two
    # solves at the same level differ above the loop's bandwidth), the same step
    assert milli.result.gamma == pytest.approx(amps.result.gamma, rel=1e-3)
    settle = amps.metrics.link.settling_time_1pct
    assert milli.metrics.link.settling_time_1pct == pytest.approx(settle, rel=1e-2)
    assert milli.metrics.current_peak == pytest.approx(1000.0 * amps.metrics.current_peak, rel=1e-2)
