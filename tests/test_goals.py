"""The goals against the PI yardsticks: one check per goal and case, value against limit."""

import math
from dataclasses import replace

import pytest

from lpv_hinf.analysis.goals import (
    CASES,
    GoalLimits,
    goal_checks,
    goals_met,
    metrics_from_dict,
    pi_goal_checks,
)
from lpv_hinf.analysis.metrics import LoopMetrics, StepMetrics

F_AR = 10.0  # Hz: position settling limit 3 / f_ar = 0.3 s


def _step(overshoot=0.0, ts1=0.1, settled=True):
    return StepMetrics(overshoot, 0.03, 0.8 * ts1, settled, 1.0, ts1, settled, 1e-3, 5.0)


def _loop(**kw):
    base = dict(
        stable=True,
        motor=_step(0.01),
        link=_step(0.02),
        zeta_min=0.4,
        zeta_min_frequency=50.0,
        steady_state_error=0.0,
        sensitivity_peak=1.2,
        complementary_peak=1.0,
        gain_margin=4.0,
        phase_margin=60.0,
        disk_margin=1.2,
        load_iae=0.9,
        load_link_peak=0.1,
        load_rings=False,
        noise_gain=1.0,
        slowest_time_constant=0.05,
        current_peak=1.2,
    )
    base.update(kw)
    return LoopMetrics(**base)


def _all(m):
    return {c: m for c in CASES}


GOOD_V = _loop()
GOOD_P = _loop(motor=_step(0.01, ts1=0.25), link=_step(0.0, ts1=0.27), slowest_time_constant=0.08)
REF_PI = _loop(link=_step(0.0, ts1=0.12), current_peak=1.0, load_iae=5.0)
ROBUST_PI = _loop(load_iae=1.0)


def _checks(v=GOOD_V, p=GOOD_P, ref=REF_PI, rob=ROBUST_PI, **kw):
    return goal_checks(_all(v), _all(p), _all(ref), _all(rob), F_AR, **kw)


def _failed(checks):
    return sorted({c.name.split("/", 2)[2] for c in checks if not c.passed and not c.informational})


def test_a_design_meeting_every_goal_passes_every_check():
    checks = _checks()
    assert goals_met(checks)
    # 8 velocity and 7 position goals in each of the four cases
    assert len(checks) == 4 * 15
    assert {c.name.split("/")[1] for c in checks} == set(CASES)


@pytest.mark.parametrize(
    "loop, change, goal, value, limit",
    [
        ("v", dict(load_iae=1.01), "velocity/load_iae", 1.01, 1.0),  # 1.0 x the robust PI's
        ("v", dict(zeta_min=0.29), "velocity/zeta_min", 0.29, 0.3),
        ("v", dict(disk_margin=0.99), "velocity/disk_margin", 0.99, 1.0),
        ("v", dict(link=_step(0.02, ts1=0.121)), "velocity/link_settling_1pct", 0.121, 0.12),
        ("v", dict(link=_step(0.051)), "velocity/link_overshoot", 0.051, 0.05),
        ("v", dict(motor=_step(0.051)), "velocity/motor_overshoot", 0.051, 0.05),
        ("v", dict(current_peak=1.51), "velocity/current_peak", 1.51, 1.5),  # 1.5 x the PI's 1.0
        ("p", dict(zeta_min=0.2), "position/zeta_min", 0.2, 0.3),
        ("p", dict(motor=_step(0.021, ts1=0.25)), "position/motor_overshoot", 0.021, 0.02),
        ("p", dict(motor=_step(0.0, ts1=0.31)), "position/settling_1pct", 3.1, 3.0),  # units of 1/f_ar
        ("p", dict(slowest_time_constant=0.26), "position/creep", 0.26, 0.25),
    ],
)
def test_each_goal_fails_alone_just_past_its_limit(loop, change, goal, value, limit):
    v = replace(GOOD_V, **change) if loop == "v" else GOOD_V
    p = replace(GOOD_P, **change) if loop == "p" else GOOD_P
    checks = _checks(v, p)
    assert _failed(checks) == [goal]
    bad = [c for c in checks if c.name.endswith(goal)]
    assert len(bad) == 4 and not any(c.passed for c in bad)
    assert bad[0].value == pytest.approx(value) and bad[0].limit == pytest.approx(limit)
    assert bad[0].miss == pytest.approx(abs(value - limit) / limit)  # by how much, relative to the limit
    assert all(c.miss == 0.0 for c in checks if c.passed)


def test_an_unsettled_link_fails_even_against_an_unsettled_pi():
    ref = replace(REF_PI, link=_step(0.0, ts1=300.0, settled=False))
    v = replace(GOOD_V, link=_step(0.0, ts1=300.0, settled=False))
    assert _failed(_checks(v=v, ref=ref)) == ["velocity/link_settling_1pct"]
    assert goals_met(_checks(ref=ref))  # a settled design beats an unsettled PI


def test_limits_are_relative_to_the_yardsticks_case_by_case():
    # the +30 % robust PI is worse: the same design load IAE passes there and fails at nominal
    rob = {c: ROBUST_PI if "plus30" not in c else replace(ROBUST_PI, load_iae=2.0) for c in CASES}
    v = replace(GOOD_V, load_iae=1.5)
    checks = goal_checks(_all(v), _all(GOOD_P), _all(REF_PI), rob, F_AR)
    load = {c.name.split("/")[1]: c.passed for c in checks if c.name.endswith("load_iae")}
    assert load == {
        "continuous": False,
        "discrete": False,
        "continuous_plus30": True,
        "discrete_plus30": True,
    }
    # and the limits themselves are parameters
    assert goals_met(goal_checks(_all(v), _all(GOOD_P), _all(REF_PI), rob, F_AR, limits=GoalLimits(1.6)))


def test_an_unsettled_position_loop_creeps_and_misses_its_band():
    p = replace(GOOD_P, motor=_step(0.0, ts1=30.0, settled=False), slowest_time_constant=40.0)
    assert _failed(_checks(p=p)) == ["position/creep", "position/settled_1pct", "position/settling_1pct"]
    c = next(c for c in _checks(p=p) if c.name.endswith("position/settling_1pct"))
    assert c.value == math.inf


def test_unstable_loop_gives_one_failed_check_and_missing_yardstick_fails_the_load_goal():
    checks = _checks(v=replace(GOOD_V, stable=False))
    assert all(c.name.split("/")[2] != "velocity" or c.name.endswith("stable") for c in checks)
    assert _failed(checks) == ["velocity/stable"]
    checks = goal_checks(_all(GOOD_V), _all(GOOD_P), _all(REF_PI), None, F_AR)
    assert _failed(checks) == ["velocity/load_iae"]


def test_pi_goals_leave_out_the_relative_ones_and_the_disk_margin_counts_not():
    pi = replace(GOOD_V, disk_margin=0.5)
    checks = pi_goal_checks({"continuous": pi, "discrete": pi}, F_AR)
    assert goals_met(checks) and len(checks) == 2 * 5
    assert {c.name.split("/", 2)[2] for c in checks} == {
        "velocity/stable",
        "velocity/zeta_min",
        "velocity/disk_margin",
        "velocity/link_overshoot",
        "velocity/motor_overshoot",
    }
    # the inertia-ratio-1 PI of the issue: damped only with a large link overshoot
    bad = replace(GOOD_V, zeta_min=0.39, link=_step(0.69))
    assert _failed(pi_goal_checks({"continuous": bad}, F_AR)) == ["velocity/link_overshoot"]
    checks = pi_goal_checks(
        {"continuous": GOOD_V}, F_AR, position={"continuous": replace(GOOD_P, zeta_min=0.1)}
    )
    assert _failed(checks) == ["position/zeta_min"]


def test_metrics_round_trip_through_their_json_form():
    m = _loop(motor=_step(0.0, ts1=2.0, settled=False), load_iae=math.inf, slowest_time_constant=math.inf)
    back = metrics_from_dict(m.as_dict())
    assert math.isnan(back.horizon) and math.isnan(m.horizon)
    assert replace(back, horizon=0.0) == replace(m, horizon=0.0)
    assert back.load_iae == math.inf and back.motor.settled is False
