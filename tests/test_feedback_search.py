"""The load-gain search (lpv_hinf.workflow.feedback_search) on synthetic candidates.

The candidates' figures are closed-form functions of the load gain here, so the right
answer is known: the largest gain whose noise gain stays within the budget (load IAE falls
with the gain), or, with nothing feasible, the least-violating one.
"""

from __future__ import annotations

import math

import pytest

from lpv_hinf.analysis.metrics import LoopMetrics
from lpv_hinf.errors import LpvHinfError, SynthesisError
from lpv_hinf.workflow.feedback_search import FeedbackBounds, search_load_gain, violation


def _metrics(k: float, *, zeta: float = 0.5, tau: float = 0.05) -> LoopMetrics:
    # noise gain grows and load IAE falls with the load gain k
    return LoopMetrics(
        stable=True,
        motor=None,
        link=None,
        zeta_min=zeta,
        zeta_min_frequency=1.0,
        steady_state_error=0.0,
        sensitivity_peak=1.1,
        complementary_peak=1.0,
        gain_margin=math.inf,
        phase_margin=60.0,
        disk_margin=1.5,
        load_iae=0.1 / k,
        load_link_peak=0.0,
        load_rings=False,
        noise_gain=1.0 + k,
        slowest_time_constant=tau,
    )


def test_search_takes_the_largest_gain_within_the_noise_budget():
    res = search_load_gain(
        lambda ch: (ch.load_gain, [_metrics(ch.load_gain)]), FeedbackBounds(noise_budget=2.0)
    )
    assert res.feasible and res.violation == 0.0
    # noise 1 + k <= 2  ->  k <= 1; grid point 0.6463 refined by thirds of the log step
    assert 0.8 < res.choices.load_gain <= 1.0
    assert res.outcome == res.choices.load_gain


def test_search_returns_the_least_violating_candidate_when_nothing_is_feasible():
    res = search_load_gain(
        lambda ch: (ch.load_gain, [_metrics(ch.load_gain, zeta=0.2)]), FeedbackBounds(noise_budget=2.0)
    )
    assert not res.feasible
    assert res.violation == pytest.approx((0.3 - 0.2) / 0.3, rel=1e-9)


def test_creep_bound_and_failures():
    m = _metrics(1.0, tau=0.3)
    assert violation([m], m, FeedbackBounds(noise_budget=10.0, max_time_constant=0.1)) == pytest.approx(2.0)

    def always_fails(ch):
        raise SynthesisError("no controller")

    with pytest.raises(LpvHinfError, match="no four-block feedback"):
        search_load_gain(always_fails, FeedbackBounds(noise_budget=1.0))
