"""The PI yardsticks' searches (lpv_hinf.analysis.baseline): fast evaluations equal the reference ones.

The searches evaluate their objective hundreds of times, so they use fast paths
(closed loops assembled from the axis's matrices instead of python-control
models); each fast path is compared here with the definition it replaces, built
from :mod:`lpv_hinf.analysis.loops` (the loops verification and the metrics use).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from lpv_hinf.analysis import baseline as B
from lpv_hinf.analysis.loops import position_loop, velocity_loop
from lpv_hinf.examples import load_example
from lpv_hinf.synthesis.specs import position_specs, specs_from_axis


@pytest.fixture(scope="module")
def axis():
    return load_example("paper").axis


@pytest.mark.parametrize("jl_factor", [0.6, 1.0, 1.6])
def test_step_cost_equals_the_reference_cost_on_the_loops(axis, jl_factor):
    """_StepCost.velocity / .position against _reference_cost on velocity_loop / position_loop: equal to
    1e-9 relative over stable, lightly damped, overshooting and unstable gains, and for a
    higher-order velocity controller in the position loop."""
    ax = axis.with_(link_inertia=axis.link_inertia * jl_factor)
    sp = specs_from_axis(ax)
    psp = position_specs(sp)
    tv, tp = max(1.0, 8.0 * sp.settling_time), max(1.5, 20.0 * psp.settling_time)
    fast_v = B._StepCost(ax, sp, 0.3, tv)
    for kp, ki in [(0.8, 0.3), (0.3, 3.0), (2.5, 0.05), (6.0, 20.0), (-0.5, 1.0)]:
        ref = B._reference_cost(
            velocity_loop(ax, B.pi_controller(kp, ki)), "motor_velocity", "link_velocity", sp, 0.3, tv
        )
        assert fast_v.velocity(kp, ki) == pytest.approx(ref, rel=1e-9), (kp, ki)
    fast_p = B._StepCost(ax, psp, 0.3, tp)
    lead = control.series(B.pi_controller(0.8, 0.3), control.tf([1 / 40.0, 1.0], [1 / 400.0, 1.0]))
    for Cv in (B.pi_controller(0.8, 0.3), lead):
        c = control.ss(Cv)
        n = c.nstates
        cv = (
            np.asarray(c.A).reshape(n, n),
            np.asarray(c.B).reshape(n),
            np.asarray(c.C).reshape(n),
            float(np.asarray(c.D).reshape(())),
        )
        for k in (2.0, 10.34, 40.0, 400.0):
            ref = B._reference_cost(
                position_loop(ax, Cv, control.tf([k], [1.0])), "motor_position", "link_position", psp, 0.3, tp
            )
            assert fast_p.position(cv, k) == pytest.approx(ref, rel=1e-9), k


def test_batched_robust_pi_figures_equal_the_single_ones(axis):
    """The robust-PI search evaluates its candidates in batches; the batched figures (damping, disk
    margin, noise gain; load IAE) are the values of one call per candidate, exactly, so the search
    picks the PI it picked one candidate at a time.  The load IAE of the search is also checked
    against load_metrics on the loop of lpv_hinf.analysis.loops (to 1e-3: the search's uniform
    6001-sample grid against the metrics' own time grid)."""
    from lpv_hinf.analysis.metrics import load_metrics

    fig = B._PILoopFigures(axis, 6283.0)
    rng = np.random.default_rng(0)
    kp = np.exp(rng.uniform(np.log(0.05), np.log(3.0), 70))
    ki = np.exp(rng.uniform(np.log(0.05), np.log(30.0), 70))
    kp[:3], ki[:3] = -0.5, 1.0  # unstable ones too
    many = fig.many(kp, ki, block=16)
    for i in range(kp.size):
        assert tuple(many[i]) == fig(float(kp[i]), float(ki[i])), i
    ok = [i for i in range(kp.size) if many[i, 0] > 0]
    assert len(ok) > 20
    iaes = fig.load_iae_many(kp[ok], ki[ok])
    for j, i in enumerate(ok[:25]):
        assert iaes[j] == fig.load_iae(float(kp[i]), float(ki[i]))
    for j, i in enumerate(ok[:4]):
        ref = load_metrics(
            velocity_loop(axis, B.pi_controller(float(kp[i]), float(ki[i]))), "motor_velocity"
        ).iae
        assert iaes[j] == pytest.approx(ref, rel=1e-3)
