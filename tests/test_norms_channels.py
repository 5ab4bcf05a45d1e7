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
