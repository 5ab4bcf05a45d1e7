"""A check's verdict follows from its value, limit and relation by one rule, and its name from
its identity (stage, case, loop, metric): lpv_hinf.analysis.targets.Check and verdict."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from lpv_hinf.analysis.targets import RELATIONS, Check, Point, check_name, describe_check, verdict

INF, NAN = math.inf, math.nan
VALUES = (-INF, -1.0, 0.0, 0.5, 1.0, 2.0, INF, NAN)
LIMITS = (0.0, 1.0, 2.0, INF, NAN)


def test_verdict_rule_table() -> None:
    """The rule written out by hand (targets.verdict's docstring), case by case."""
    assert verdict(1.0, 1.0, "<=") and verdict(1.0, 1.0, ">=")
    assert not verdict(1.0 + 1e-12, 1.0, "<=") and not verdict(1.0 - 1e-12, 1.0, ">=")
    # an unbounded value never passes "<=", even against an unbounded limit
    assert not verdict(INF, INF, "<=") and verdict(1e300, INF, "<=")
    assert verdict(INF, 5.0, ">=") and verdict(-INF, 0.0, "<=")
    # "stable": strictly below the limit; -inf (a continuous loop with no poles) passes
    assert verdict(0.999, 1.0, "stable") and not verdict(1.0, 1.0, "stable")
    assert verdict(-INF, 0.0, "stable") and not verdict(INF, 1.0, "stable")
    # NaN (not computed, or no yardstick) never passes
    for rel in RELATIONS:
        assert not verdict(NAN, 1.0, rel) and not verdict(1.0, NAN, rel)
    with pytest.raises(ValueError, match="unknown relation"):
        verdict(1.0, 1.0, "<")


# The rules each construction site applied before the verdict was derived (main at bff86c6):
# reproduced here as the reference the one rule must agree with where they were used.
def _old_targets(v: float, lim: float, rel: str) -> bool:  # analysis/targets.loop_checks
    if rel == "stable":
        return math.isfinite(v) and v < lim
    return v >= lim if rel == ">=" else v <= lim


def _old_goals(v: float, lim: float, rel: str) -> bool:  # analysis/goals._Adder
    return v >= lim if rel == ">=" else (v <= lim and not math.isinf(v))


def _old_finite_le(v: float, lim: float) -> bool:  # verify: gamma_ratio, moving growth / error
    return bool(np.isfinite(v) and v <= lim)


@pytest.mark.parametrize("rel", RELATIONS)
def test_one_rule_reproduces_the_former_rules(rel: str) -> None:
    for v, lim in itertools.product(VALUES, LIMITS):
        new = verdict(v, lim, rel)
        # goals also failed -inf against "<=", a value none of their quantities (IAEs, times,
        # overshoots, peaks: all >= 0) can take; the targets and the verdict let it pass
        if rel in ("<=", ">=") and not (rel == "<=" and v == -INF):
            assert new == _old_goals(v, lim, rel), (v, lim, rel)
        if rel == "<=":
            assert new == _old_finite_le(v, lim) or v == -INF, (v, lim)
        # targets: the same everywhere except the two cases no shipped path reaches
        # (an unbounded value against an unbounded limit; -inf as a stable placeholder)
        if not (rel == "<=" and v == INF and lim == INF) and not (rel == "stable" and v == -INF):
            assert new == _old_targets(v, lim, rel), (v, lim, rel)


def test_passed_is_derived_and_cannot_be_set() -> None:
    c = Check(stage="grid", loop="velocity", metric="disk_margin", value=0.5, limit=0.4, relation=">=")
    assert c.passed and c.slack == pytest.approx(0.25, rel=1e-12)  # (0.5 - 0.4) / 0.4
    with pytest.raises(TypeError):
        Check(stage="grid", metric="x", value=1.0, limit=0.0, relation="<=", passed=True)  # type: ignore[call-arg]
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.value = 0.1  # type: ignore[misc]
    failed = dataclasses.replace(c, value=0.3)
    assert not failed.passed and failed.miss == pytest.approx(0.25, rel=1e-12)
    with pytest.raises(ValueError, match="unknown relation"):
        Check(stage="grid", metric="x", value=1.0, limit=0.0, relation="==")


def test_name_is_made_of_the_identity() -> None:
    pt = Point("grid", (1, 0), {"link_inertia": 2.5})
    cases = [
        (dict(stage="grid", loop="velocity", metric="stable"), "grid/velocity/stable"),
        (dict(stage="box", metric="disk_margin"), "box/disk_margin"),
        (dict(stage="moving", case="sweep", metric="growth"), "moving/sweep/growth"),
        (
            dict(stage="goal", case="discrete_plus30", loop="position", metric="creep"),
            "goal/discrete_plus30/position/creep",
        ),
        (
            dict(stage="", case="continuous", loop="velocity", metric="zeta_min"),
            "continuous/velocity/zeta_min",
        ),
    ]
    for ident, name in cases:
        c = Check(**ident, point=pt, value=1.0, limit=2.0, relation="<=")
        assert (
            c.name
            == name
            == check_name(ident["stage"], ident.get("case"), ident.get("loop"), ident["metric"])
        )
        assert c.as_dict()["name"] == name and c.as_dict()["passed"] is True
    sim = Check(
        stage="moving", case="fast", metric="growth", value=INF, limit=2.0, relation="<=", note="diverged"
    )
    assert not sim.passed and sim.where() == "the simulation"
    assert sim.describe() == "moving/fast/growth at the simulation: inf (limit <= 2); diverged"
    assert sim.describe() == describe_check(sim.name, "the simulation", INF, 2.0, "<=", "diverged")
    st = Check(
        stage="delay", loop="position", metric="stable", point=pt, value=1.25, limit=1.0, relation="stable"
    )
    assert st.describe() == (
        "delay/position/stable at grid (1, 0) (link_inertia=2.5): spectral radius 1.25 (must be < 1)"
    )
    assert st.slack == pytest.approx(-1.25, rel=1e-12)  # -1 - (1.25 - 1): below every failed margin
