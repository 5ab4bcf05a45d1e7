"""The fast loop metrics agree with the previous implementation (tests/reference_metrics.py).

Loops: the four that ``design_point`` evaluates at the centre of the paper grid
(tests/data/paper_point_loops.json: velocity and position, continuous and discrete;
the discrete ones have eigenvector condition numbers of 1e12-1e13), and PI / P
cascades on seeded random axes (lpv_hinf.model.random_axis).

Tolerances, and why:

* norms (``||S||``, ``||T||``, disk margin, noise gain): 1e-7 relative, ten times
  tighter than the 1e-6 at which AB13DD and the sweep are said to agree;
* step and load responses: every time (rise, settling, recovery) to within one
  sample of the grid; ITAE and IAE 1e-5 relative, peaks and final values 1e-6.
  Any double-precision recursion of the discrete loops carries ~1e-7 of rounding
  (the previous one too: both were compared with a long-double recursion), which
  moves an integral over a 35-143 s horizon by up to 2e-6;
* margins: gain margin 1e-7 relative, phase margin 1e-6 degree.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import mpmath
import numpy as np
import pytest
import reference_metrics as ref

from lpv_hinf.analysis.baseline import pi_controller
from lpv_hinf.analysis.loops import ClosedLoop, position_loop, timebase, velocity_loop
from lpv_hinf.analysis.metrics import (
    _sens,
    loop_metrics,
    position_metrics,
    step_responses,
    time_grid,
    velocity_metrics,
)
from lpv_hinf.lti.frequency import ResponseEvaluator
from lpv_hinf.lti.norms import hinf_norm_checked, peak_gain_sweep
from lpv_hinf.model.random_axis import axis_figures, draw_random_axis

DATA = Path(__file__).resolve().parent / "data" / "paper_point_loops.json"


def _ss(m: list) -> control.StateSpace:
    A, B, C, D, dt = m
    return control.ss(
        np.array(A, float).reshape(len(A), -1),
        np.array(B, float).reshape(len(A), -1),
        np.array(C, float).reshape(-1, len(A)),
        np.array(D, float),
        dt,
    )


def _paper_loops() -> list[tuple[ClosedLoop, dict]]:
    doc = json.loads(DATA.read_text())
    return [(ClosedLoop(_ss(d["sys"]), _ss(d["L"]), tuple(d["outputs"])), d["kwargs"]) for d in doc["loops"]]


PAPER = _paper_loops()
KINDS = ["velocity continuous", "velocity discrete", "position continuous", "position discrete"]


def _spacing(t: np.ndarray, at: float) -> float:
    """Sample spacing of the grid ``t`` around the instant ``at``."""
    i = int(np.clip(np.searchsorted(t, at), 1, t.size - 1))
    return float(t[i] - t[i - 1])


def _assert_same_metrics(new, old, t: np.ndarray, tl: np.ndarray) -> None:
    assert new.stable == old.stable
    for a, b in ((new.motor, old.motor), (new.link, old.link)):
        assert a.overshoot == pytest.approx(b.overshoot, abs=1e-6)
        for key in ("rise_time", "settling_time", "settling_time_1pct"):
            x, y = getattr(a, key), getattr(b, key)
            assert abs(x - y) <= _spacing(t, y) * (1 + 1e-9), key
        assert (a.settled, a.settled_1pct) == (b.settled, b.settled_1pct)
        assert a.itae == pytest.approx(b.itae, rel=1e-5)
        assert a.final_value == pytest.approx(b.final_value, abs=1e-6)
        assert a.horizon == b.horizon
    for key in ("sensitivity_peak", "complementary_peak", "disk_margin", "noise_gain"):
        assert getattr(new, key) == pytest.approx(getattr(old, key), rel=1e-7), key
    assert new.gain_margin == pytest.approx(old.gain_margin, rel=1e-7)
    assert new.phase_margin == pytest.approx(old.phase_margin, abs=1e-6)
    for key in ("zeta_min", "zeta_min_frequency", "slowest_time_constant", "horizon"):
        assert getattr(new, key) == getattr(old, key), key
    assert new.steady_state_error == pytest.approx(old.steady_state_error, abs=1e-9)
    assert new.load_iae == pytest.approx(old.load_iae, rel=1e-5)
    assert new.load_iae_10s == pytest.approx(old.load_iae_10s, rel=1e-5)
    assert new.load_peak == pytest.approx(old.load_peak, rel=1e-6)
    assert new.load_link_peak == pytest.approx(old.load_link_peak, rel=1e-6)
    assert abs(new.load_recovery_time - old.load_recovery_time) <= _spacing(tl, old.load_recovery_time) * (
        1 + 1e-9
    )
    assert (new.load_recovered, new.load_rings) == (old.load_recovered, old.load_rings)
    assert new.current_peak == pytest.approx(old.current_peak, rel=1e-6)


def _grids(loop: ClosedLoop, kw: dict) -> tuple[np.ndarray, np.ndarray]:
    from lpv_hinf.analysis.metrics import IAE_WINDOW, response_horizon

    sys = loop.sys
    t = time_grid(sys, response_horizon(sys, kw.get("t_ref", 2.0)))
    tl = time_grid(sys, response_horizon(sys, max(kw.get("t_load", 2.0), IAE_WINDOW)))
    return t, tl


@pytest.mark.parametrize("k", range(4), ids=KINDS)
def test_paper_point_loops_match_the_previous_implementation(k):
    loop, kw = PAPER[k]
    new = loop_metrics(loop, **kw)
    old = ref.ref_loop_metrics(loop, **kw)
    _assert_same_metrics(new, old, *_grids(loop, kw))


def _random_cascade(seed: int):
    """A random axis, a PI velocity loop (crossover: a third of the anti-resonance), a P position loop."""
    axis = draw_random_axis(seed)
    wc = 2 * math.pi * axis_figures(axis)["f_ar"] / 3
    J = axis.motor_inertia + axis.link_inertia / axis.gear_ratio**2
    Cv = pi_controller(J * wc / axis.torque_constant, wc / 5)
    Cp = control.tf([wc / 8], [1.0])
    return axis, Cv, Cp


@pytest.mark.parametrize("seed", range(4))
def test_random_axis_loops_match_the_previous_implementation(seed):
    axis, Cv, Cp = _random_cascade(seed)
    Ts = 5e-4
    Cvd = control.c2d(Cv, Ts, method="tustin")
    Cpd = control.c2d(Cp, Ts, method="tustin")
    cases = [
        (
            velocity_loop(axis, Cv),
            dict(
                reference_output="motor_velocity",
                link_output="link_velocity",
                load_error_output="motor_velocity",
                nyquist=math.pi / Ts,
            ),
        ),
        (
            velocity_loop(axis, Cvd, Ts=Ts),
            dict(
                reference_output="motor_velocity",
                link_output="link_velocity",
                load_error_output="motor_velocity",
            ),
        ),
        (
            position_loop(axis, Cv, Cp),
            dict(
                reference_output="motor_position",
                link_output="link_position",
                load_error_output="motor_position",
                current_output="current",
                t_ref=3.0,
                nyquist=math.pi / Ts,
            ),
        ),
        (
            position_loop(axis, Cvd, Cpd, Ts=Ts),
            dict(
                reference_output="motor_position",
                link_output="link_position",
                load_error_output="motor_position",
                current_output="current",
                t_ref=3.0,
            ),
        ),
    ]
    stable = 0
    for loop, kw in cases:
        new = loop_metrics(loop, **kw)
        old = ref.ref_loop_metrics(loop, **kw)
        if not old.stable:
            assert not new.stable
            continue
        stable += 1
        _assert_same_metrics(new, old, *_grids(loop, kw))
    assert stable >= 2  # the test compares something on every axis


def test_velocity_and_position_metrics_wrappers_use_the_fast_path(paper_axis):
    # the public wrappers give the loop_metrics numbers (same loops, same keywords)
    Cv = pi_controller(0.8, 0.3)
    Cp = control.tf([5.0], [1.0])
    m = velocity_metrics(paper_axis, Cv, nyquist=2000.0)
    r = ref.ref_loop_metrics(
        velocity_loop(paper_axis, Cv),
        reference_output="motor_velocity",
        link_output="link_velocity",
        load_error_output="motor_velocity",
        nyquist=2000.0,
    )
    assert m.noise_gain == pytest.approx(r.noise_gain, rel=1e-7)
    assert m.load_iae == pytest.approx(r.load_iae, rel=1e-5)
    p = position_metrics(paper_axis, Cv, Cp)
    assert p.stable and p.sensitivity_peak == pytest.approx(
        ref.ref_hinf_norm(_sens(position_loop(paper_axis, Cv, Cp).L)[0]), rel=1e-7
    )


def _mp_gain(sys: control.StateSpace, w: float) -> float:
    """|G(e^{j w Ts})| by a 40-digit mpmath LU solve (an independent reference)."""
    mpmath.mp.dps = 40
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    z = mpmath.exp(1j * mpmath.mpf(w) * mpmath.mpf(float(sys.dt)))
    n = A.shape[0]
    x = mpmath.lu_solve(z * mpmath.eye(n) - mpmath.matrix(A.tolist()), mpmath.matrix(B.tolist()))
    return float(abs((mpmath.matrix(C.tolist()) * x)[0] + D[0, 0]))


def test_sweep_values_are_exact_on_the_ill_conditioned_discrete_loop():
    # discrete paper position loop: S has poles clustered near z = 1 (eigenvector condition 2e12)
    loop, _ = PAPER[3]
    S, _ = _sens(loop.L)
    peak, w = peak_gain_sweep(S)
    truth = _mp_gain(S, w)
    assert peak == pytest.approx(truth, rel=1e-9)
    # why the values come from LU: the Schur (fast) path alone is off by more than 1e-6 there
    ev = ResponseEvaluator(S.A, S.B, S.C, S.D)
    assert not ev.modal
    fast = abs(ev(np.exp(1j * np.array([w]) * float(S.dt)))[0, 0, 0])
    assert abs(fast - truth) > 1e-6 * truth
    e = hinf_norm_checked(S)
    assert e.value == pytest.approx(peak, rel=1e-12) and e.method == "sweep"  # AB13DD is below (1.152)


def test_margins_are_exact_at_the_crossings_of_the_ill_conditioned_loop():
    from lpv_hinf.analysis.metrics import classical_margins

    loop, _ = PAPER[3]
    gm, pm = classical_margins(loop.L)
    rgm, rpm = ref.ref_classical_margins(loop.L)
    assert gm == pytest.approx(rgm, rel=1e-7)
    assert pm == pytest.approx(rpm, abs=1e-6)


@pytest.mark.parametrize("k", [1, 3], ids=["velocity discrete", "position discrete"])
def test_step_responses_match_a_sample_by_sample_recursion(k):
    # x[k+1] = A x[k] + B u, one sample at a time on the first 10 s of the metrics grid
    loop, _ = PAPER[k]
    sys = loop.sys
    t = time_grid(sys, 10.0)
    y = step_responses(sys, [0, 1], t)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    x = np.zeros((A.shape[0], 2))
    ys = np.empty((t.size, C.shape[0], 2))
    for i in range(t.size):
        ys[i] = C @ x + D[:, :2]
        x = A @ x + B[:, :2]
    ys = ys.transpose(2, 1, 0)
    scale = np.max(np.abs(ys), axis=2, keepdims=True)  # per input and output (the current is ~10 A/rad)
    assert np.max(np.abs(y - ys) / scale) < 1e-6


def test_step_responses_on_a_non_uniform_grid_use_the_eigendecomposition():
    # more than 32 runs of equal steps: the modal formula, checked against the uniform-grid recursion
    sys = control.ss(control.tf([2.0, 3.0], [1.0, 1.2, 4.0, 1.5]))
    t_uniform = np.arange(4001) * 1e-3
    t_log = np.concatenate([[0.0], np.logspace(-3, np.log10(4.0), 300)])
    yu = step_responses(sys, [0], t_uniform)[0, 0]
    yl = step_responses(sys, [0], t_log)[0, 0]
    np.testing.assert_allclose(yl, np.interp(t_log, t_uniform, yu), atol=2e-6)  # interpolation error only
    ref_y = ref.ref_step_response(sys, 0, t_log)[0]
    np.testing.assert_allclose(yl, ref_y, rtol=1e-10, atol=1e-12)
    assert timebase(sys) == 0


@pytest.mark.parametrize("seed", range(6))
def test_checked_norm_matches_the_previous_sweep_on_random_mimo_systems(seed):
    # the synthesis re-checks every gamma with hinf_norm: random MIMO systems, continuous and sampled,
    # some with a lightly damped pole pair; the previous sweep + AB13DD reconciliation as reference
    rng = np.random.default_rng(100 + seed)
    n = 4 + seed
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    if seed % 2:
        wn, z = 40.0 * (1 + seed), 10.0 ** -(1 + seed % 3)
        A[:2, :2] = [[0.0, 1.0], [-(wn**2), -2 * z * wn]]
        A[2:, :2] = 0.0
    sys = control.ss(A, rng.normal(size=(n, 2)), rng.normal(size=(3, n)), 0.1 * rng.normal(size=(3, 2)))
    for s in (sys, control.sample_system(sys, 2e-3)):
        e = hinf_norm_checked(s)
        assert e.value == pytest.approx(ref.ref_hinf_norm(s), rel=1e-7)
        assert math.isfinite(e.ab13dd) and e.method in ("agree", "sweep", "sweep-certified", "ab13dd")


def test_sweep_uses_lu_where_the_modal_formula_is_wrong():
    # a closed loop with a pole at -1.04e9 rad/s (tests/data/fast_pole_closed_loop.json): its peak is the
    # DC gain, 0.998870100774781 by a 50-digit mpmath solve; the modal formula gives 0.998961 (wrong by 9e-5,
    # although the eigenvectors are conditioned < 1e8) and AB13DD 0.999092
    d = json.loads((DATA.parent / "fast_pole_closed_loop.json").read_text())
    sys = control.ss(*[np.array(d[k], float) for k in "ABCD"])
    peak, w = peak_gain_sweep(sys)
    assert peak == pytest.approx(d["dc_gain_norm_mpmath_50_digits"], rel=1e-8)
    old = ref.ref_peak_gain_sweep(sys)[0]
    assert abs(old - d["dc_gain_norm_mpmath_50_digits"]) > 5e-5  # what the previous sweep reported
