"""Norms of several output channels of one system (``hinf_norms_checked``), each as if alone.

References: AB13DD on each channel's own system (``hinf_norm_ab13dd``: the same
matrices, so the same number exactly) and the sweep of the implementation before
the speed-ups (tests/reference_metrics.ref_hinf_norm, its own code: a fresh
solve per frequency, one scalar search per peak), to 1e-7 relative as in
tests/test_metrics_fast.py.  Systems: ``S``, ``T`` and ``S - T`` of the four
loops of a paper grid point (the discrete ones have eigenvector condition
numbers of 1e12-1e13, so the LU path is taken; the continuous ones take the
modal path), and random MIMO systems with channels of several outputs.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import reference_metrics as ref
from test_metrics_fast import KINDS, PAPER

from lpv_hinf.analysis.metrics import _feedback_peaks, _sens, disk_margin
from lpv_hinf.lti.norms import hinf_norm_ab13dd, hinf_norms_checked, peak_gain_sweep, peak_gain_sweeps


@pytest.mark.parametrize("k", range(4), ids=KINDS)
def test_sensitivity_channels_of_the_paper_loops(k):
    loop, _ = PAPER[k]
    S, T = _sens(loop.L)
    Cs, Ds = np.asarray(S.C), np.asarray(S.D)
    M = np.asarray(2 * Ds - 1.0)
    DM = control.ss(S.A, S.B, 2 * Cs, M, S.dt)
    three = control.ss(
        S.A, S.B, np.vstack([Cs, np.asarray(T.C), 2 * Cs]), np.vstack([Ds, np.asarray(T.D), M]), S.dt
    )
    got = hinf_norms_checked(three, [[0], [1], [2]])
    for e, alone in zip(got, (S, T, DM)):
        assert e.ab13dd == hinf_norm_ab13dd(alone)[0]
        assert e.value == pytest.approx(ref.ref_hinf_norm(alone), rel=1e-7)
        assert e.value >= e.sweep  # the reported value is never below an attained sweep value
    s, t, dm = _feedback_peaks(loop.L)
    assert (s, t) == (got[0].value, got[1].value)
    assert dm == pytest.approx(disk_margin(loop.L), rel=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_mimo_channels_match_the_previous_sweep(seed):
    rng = np.random.default_rng(seed)
    n = 7
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)
    B, C, D = rng.standard_normal((n, 2)), rng.standard_normal((4, n)), 0.1 * rng.standard_normal((4, 2))
    for dt in (0, 0.05):
        sys = control.ss(A, B, C, D) if dt == 0 else control.sample_system(control.ss(A, B, C, D), dt)
        channels = [[0, 1], [2], [1, 3]]
        Ad, Bd, Cd, Dd = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
        for e, (pk, _), c in zip(
            hinf_norms_checked(sys, channels), peak_gain_sweeps(sys, channels), channels
        ):
            alone = control.ss(Ad, Bd, Cd[c], Dd[c], sys.dt)
            assert e.value == pytest.approx(ref.ref_hinf_norm(alone), rel=1e-7)
            assert pk == pytest.approx(peak_gain_sweep(alone)[0], rel=1e-12)


@pytest.mark.parametrize("k", range(4), ids=KINDS)
def test_feedback_figures_from_the_noise_input_match_the_loop_gain(k):
    # S, T and S - T of the closed loop seen from the noise input against the previous
    # route (the same three channels of S = 1/(1 + L) from the loop gain L), and the noise
    # gain against the reference sweep of the loop's own noise -> current channel: the same
    # transfer functions in other realizations, so equal to the accuracy of the norms
    from lpv_hinf.analysis.metrics import _feedback_figures, noise_gain

    loop, _ = PAPER[k]
    current = "u" if k < 2 else "current"
    s, t, dm, ng = _feedback_figures(loop, current, None)
    s0, t0, dm0 = _feedback_peaks(loop.L)
    assert s == pytest.approx(s0, rel=1e-8) and t == pytest.approx(t0, rel=1e-8)
    assert dm == pytest.approx(dm0, rel=1e-8)
    sys = loop.sys
    io = loop.index(current)
    ch = control.ss(sys.A, sys.B[:, 2:3], sys.C[io : io + 1], sys.D[io : io + 1, 2:3], sys.dt)
    assert ng == pytest.approx(ref.ref_hinf_norm(ch), rel=1e-7)
    if not sys.isdtime(strict=True):  # only frequencies up to a Nyquist count for the noise
        nyq = 0.5 * float(np.max(np.abs(np.linalg.eigvals(np.asarray(sys.A)))))
        s1, t1, dm1, ng1 = _feedback_figures(loop, current, nyq)
        assert (s1, t1, dm1) == (s, t, dm)
        assert ng1 == noise_gain(loop, current, max_frequency=nyq)


def test_a_prefilter_does_not_reach_the_feedback_figures(paper_axis):
    # the reference prefilter's states are not driven by the noise: they are dropped
    # exactly, and the figures are those of the loop without the prefilter
    from lpv_hinf.analysis.baseline import pi_controller
    from lpv_hinf.analysis.loops import velocity_loop
    from lpv_hinf.analysis.metrics import _driven_states, _feedback_figures

    Cv = pi_controller(0.8, 4.0)
    F = control.ss(control.tf([1.0], [0.02, 1.0]) * control.tf([1.0], [0.01, 1.0]))
    plain, filtered = velocity_loop(paper_axis, Cv), velocity_loop(paper_axis, Cv, prefilter=F)
    A, B = np.asarray(filtered.sys.A), np.asarray(filtered.sys.B)
    assert _driven_states(A, B[:, 2:3]).tolist() == list(range(plain.sys.nstates))
    assert _feedback_figures(filtered, "u", None) == _feedback_figures(plain, "u", None)
