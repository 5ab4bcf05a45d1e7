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

from lpv_hinf.analysis.metrics import _feedback_figures, _sens, disk_margin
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
    s, t, dm = _feedback_figures(loop.L)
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


@pytest.mark.parametrize("Ts", [None, 5e-4], ids=["continuous", "discrete"])
@pytest.mark.parametrize("loop_name", ["velocity", "position"])
def test_the_noise_gain_as_a_fourth_channel_of_the_sensitivity_system(paper_axis, loop_name, Ts):
    # the drive current in the coordinates of L (ClosedLoop.L_outputs) as a fourth output of
    # S's system: S, T and the disk margin exactly as without it, and the noise gain equal to
    # the reference sweep of the loop's own noise -> current channel of loop.sys (another
    # realization of the same transfer function), with prefilters in both loops
    from lpv_hinf.analysis.baseline import pi_controller
    from lpv_hinf.analysis.loops import position_loop, velocity_loop
    from lpv_hinf.implement.discrete import discretize, sos_ss

    Cv, Cp = pi_controller(0.8, 4.0), control.ss([], [], [], [[12.0]])
    F = control.ss(control.tf([1.0], [0.02, 1.0]) * control.tf([1.0], [0.01, 1.0]))
    if Ts is not None:
        Cv, Cp, F = (sos_ss(discretize(control.tf(m), Ts), Ts) for m in (Cv, Cp, F))
    if loop_name == "velocity":
        loop, current = velocity_loop(paper_axis, Cv, Ts=Ts, prefilter=F), "u"
    else:
        loop, current = position_loop(paper_axis, Cv, Cp, Ts=Ts, prefilter=F, velocity_prefilter=F), "current"
    io = loop.index(current)
    s, t, dm, ng = _feedback_figures(loop.L, (loop.L_outputs[0][io], loop.L_outputs[1][io]))
    assert (s, t, dm) == _feedback_figures(loop.L)
    sys = loop.sys
    ch = control.ss(sys.A, sys.B[:, 2:3], sys.C[io : io + 1], sys.D[io : io + 1, 2:3], sys.dt)
    assert ng == pytest.approx(ref.ref_hinf_norm(ch), rel=1e-7)
    # every output of the loop in L's coordinates: the same response to the noise
    S, _ = _sens(loop.L)
    C, D = loop.L_outputs
    Cs, Ds = np.asarray(S.C), np.asarray(S.D)
    sig = control.ss(S.A, S.B, C + D @ Cs, D @ Ds, S.dt)
    x = np.exp(1j * np.array([0.3, 2.0, 40.0, 600.0]) * Ts) if Ts else 1j * np.array([0.3, 2.0, 40.0, 600.0])
    noise_to_all = control.ss(sys.A, sys.B[:, 2:3], sys.C, sys.D[:, 2:3], sys.dt)
    np.testing.assert_allclose(-sig(x)[:, 0, :], noise_to_all(x)[:, 0, :], rtol=1e-8, atol=1e-12)
