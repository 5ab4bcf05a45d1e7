"""The load-gain search (lpv_hinf.workflow.feedback_search) on synthetic candidates.

The candidates' figures are closed-form functions of the load gain here, so the right
answer is known: the largest gain whose noise gain stays within the budget (load IAE falls
with the gain), or, with nothing feasible, the least-violating one.
"""

from __future__ import annotations

import dataclasses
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


def _family_metrics(ch) -> list[LoopMetrics]:
    # two families: the 0.35 floor gives IAE 0.1/k at disk margin 1.5; the 0.25 floor a lower
    # IAE, 0.095/k, but at disk margin 1.2, where the PI yardstick below is better (0.09/k)
    k = ch.load_gain
    m = _metrics(k)
    if ch.min_damping < 0.3:
        m = dataclasses.replace(m, load_iae=0.095 / k, disk_margin=1.2)
    return [m]


def _pi_yardstick(m: LoopMetrics) -> float:
    # load IAE of the best PI at noise gain 1 + k: 0.2/k at disk margin 1.5, 0.09/k at 1.2
    k = m.noise_gain - 1.0
    return (0.2 if m.disk_margin > 1.3 else 0.09) / k


def test_search_prefers_the_family_that_beats_the_pi_over_a_lower_iae():
    res = search_load_gain(
        lambda ch: (ch, _family_metrics(ch)),
        FeedbackBounds(noise_budget=2.0),
        families=((0.35, 1.0), (0.25, 1.0)),
        yardstick=_pi_yardstick,
    )
    # the 0.25 family has the lower IAE (0.095/k) but is 1.06 x its PI; the 0.35 family 0.5 x
    assert res.feasible and res.choices.min_damping == 0.35
    assert 0.8 < res.choices.load_gain <= 1.0
    ratios = {h["min_damping"]: h["ratio_to_robust_pi"] for h in res.history}
    assert ratios[0.35] == pytest.approx(0.5) and ratios[0.25] == pytest.approx(0.095 / 0.09)


def test_search_without_a_yardstick_takes_the_lowest_iae_over_the_families():
    res = search_load_gain(
        lambda ch: (ch, _family_metrics(ch)),
        FeedbackBounds(noise_budget=2.0),
        families=((0.35, 1.0), (0.25, 1.0)),
    )
    assert res.choices.min_damping == 0.25 and 0.8 < res.choices.load_gain <= 1.0


def test_search_takes_the_lowest_ratio_when_no_candidate_beats_the_pi():
    res = search_load_gain(
        lambda ch: (ch, _family_metrics(ch)),
        FeedbackBounds(noise_budget=2.0),
        families=((0.35, 1.0), (0.25, 1.0)),
        yardstick=lambda m: 0.5 * _pi_yardstick(m),  # the PI is twice as good: ratios 1.0 and 2.1
    )
    assert res.choices.min_damping == 0.35
    res = search_load_gain(
        lambda ch: (ch, _family_metrics(ch)),
        FeedbackBounds(noise_budget=2.0),
        families=((0.35, 1.0), (0.25, 1.0)),
        yardstick=lambda m: 0.4 * _pi_yardstick(m),  # ratios 1.25 and 2.6: still the 0.35 family
    )
    assert res.choices.min_damping == 0.35 and res.feasible


def test_a_loop_unstable_in_another_case_is_ranked_not_dropped():
    """An axis where every candidate is unstable somewhere (sampled, or at +30 % inertia) gets
    the least-failing design (exit 1 with its misses), not an error; an unstable nominal loop
    is still out (inf)."""
    from lpv_hinf.workflow.feedback_search import UNSTABLE_CASE_VIOLATION

    ok = _metrics(1.0)
    bad = dataclasses.replace(ok, stable=False)
    b = FeedbackBounds(noise_budget=10.0)
    assert violation([ok, bad], ok, b) == UNSTABLE_CASE_VIOLATION
    assert violation([ok, bad, bad], ok, b) == 2 * UNSTABLE_CASE_VIOLATION
    assert violation([bad, ok], bad, b) == math.inf

    def evaluate(ch):
        # one unstable case below k = 1, two above: the least-failing side is k < 1
        m = _metrics(ch.load_gain)
        return ch.load_gain, [m, bad] if ch.load_gain < 1.0 else [m, bad, bad]

    res = search_load_gain(evaluate, b)
    assert not res.feasible and res.violation == UNSTABLE_CASE_VIOLATION
    assert res.choices.load_gain < 1.0


def test_controller_instability_counts_poles_in_the_right_half_plane_but_not_the_integrator():
    """Reference: the damping ratio -Re(p)/|p| of the poles, by hand.  The pair +5.74 +- 84.6j
    is the one the paper axis's feedback search chose (2026-12-18) before the bound existed."""
    import control

    from lpv_hinf.workflow.feedback_search import controller_instability

    s = control.tf("s")
    stable_pi = (2.0 * s + 30.0) / s
    assert controller_instability(stable_pi) == 0.0
    assert (
        controller_instability((s + 13.4) * (s**2 + 32.8 * s + 6500) / (s * (s**2 + 53.4 * s + 10000))) == 0.0
    )
    pair = s**2 - 2 * 5.744 * s + (5.744**2 + 84.585**2)
    k = controller_instability((s + 13.4) * (s**2 + 32.8 * s + 6500) / (s * pair))
    assert k == pytest.approx(5.744 / math.hypot(5.744, 84.585), rel=1e-6)
    assert controller_instability(1.0 / (s - 1.1)) == pytest.approx(1.0)


def test_search_prefers_a_stable_controller_to_a_better_unstable_one():
    """Above k = 0.5 the synthetic candidates' controllers are unstable: the search must stay
    below, at the best stable one, although the unstable ones reject loads better."""
    import control

    s = control.tf("s")

    def evaluate(ch):
        k = ch.load_gain
        K = 1.0 / (s - 1.0) if k > 0.5 else 1.0 / (s + 1.0)
        return K, [_metrics(k)]

    res = search_load_gain(evaluate, FeedbackBounds(noise_budget=10.0), controller_of=lambda K: K)
    assert res.feasible
    assert res.choices.load_gain <= 0.5
    assert res.choices.load_gain > 0.3
    unstable = [h for h in res.history if h["controller_instability"] > 0]
    assert unstable and all(h["violation"] >= 1.0 for h in unstable)
