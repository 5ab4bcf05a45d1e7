"""Four-block load-rejection feedback with an LMI damping region (synthesis/load_weights.py,
synthesis/hinf.py pole_region, workflow/feedback_search.py).

References: the unconstrained optimum of each generalized plant is the checked Riccati
bisection (SB10FD), a lower bound of any region-constrained level; closed-loop norms are
recomputed by lpv_hinf.lti.norms.hinf_norm (AB13DD reconciled with a sweep); damping
ratios are recomputed from the eigenvalues of the closed loop built by analysis.loops, not by
the synthesis; the robust-PI yardstick is lpv_hinf.analysis.baseline.tune_robust_pi.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from lpv_hinf.analysis.baseline import tune_robust_pi
from lpv_hinf.analysis.loops import velocity_loop
from lpv_hinf.analysis.metrics import velocity_metrics
from lpv_hinf.errors import WeightError
from lpv_hinf.examples import load_example
from lpv_hinf.lti.norms import hinf_norm
from lpv_hinf.model.axis import axis_ss
from lpv_hinf.synthesis.hinf import synthesize
from lpv_hinf.synthesis.load_weights import FourBlockChoices, four_block_weights
from lpv_hinf.synthesis.pole_region import PoleRegion
from lpv_hinf.workflow.design import (
    DesignOptions,
    design_velocity,
    noise_limited_bandwidth,
    rigid_body_bandwidth,
)

PAPER = load_example("paper")
AXIS = PAPER.axis
NYQ = math.pi / PAPER.sample_time


def _damping(poles: np.ndarray) -> float:
    p = poles[np.abs(poles) > 1e-9]
    return float(np.min(-p.real / np.abs(p)))


@pytest.mark.parametrize("load_gain", [0.3, 1.4])
def test_region_synthesis_keeps_every_pole_damped_and_its_level(load_gain):
    G = control.tf(axis_ss(AXIS)[0, 0])
    W = four_block_weights(rigid_body_bandwidth(AXIS), 1.7, FourBlockChoices(load_gain=load_gain))
    gp = W.generalized_plant(G)
    syn = synthesize(gp, pole_region=PoleRegion(min_damping=0.35))
    assert syn.controller_kind == "lmi-region"
    CL = gp.closed_loop(syn.controller)
    # every pole of the generalized closed loop (plant, weights, controller) in the sector
    assert _damping(np.linalg.eigvals(CL.A)) >= 0.35 * (1 - 1e-3)
    # the level holds, independently re-measured, and lies above the unconstrained optimum
    assert hinf_norm(CL)[0] <= syn.gamma * (1 + 1e-3)
    assert syn.riccati_gamma is not None and syn.gamma_opt >= syn.riccati_gamma * (1 - 1e-3)
    # the velocity loop with the (full-order) controller: lightly damped plant modes are damped
    loop = velocity_loop(AXIS, syn.controller)
    assert _damping(np.linalg.eigvals(loop.sys.A)) >= 0.3


def test_four_block_problem_does_not_depend_on_the_unit_of_the_current():
    """The same physical axis with the current counted in units of 10 A (torque constant x 10,
    so G' = 10 G, and the noise budget N' = N / 10 in the new unit) must pose the same
    H-infinity problem: the same optimal level, damping and disk margin, and a controller
    K / 10 (noise gain / 10).  With a unit gain's crossover as the weights' frequency scale
    (until 2026-12-18) the scale moved by x 10 and the integrating corner with it."""
    ch = FourBlockChoices(load_gain=0.5)
    region = PoleRegion(min_damping=0.3, max_frequency=NYQ)
    N = 1.7
    out = []
    for scale in (1.0, 10.0):
        ax = AXIS.with_(torque_constant=AXIS.torque_constant * scale)
        G = control.tf(axis_ss(ax)[0, 0])
        n = N / scale
        W = four_block_weights(noise_limited_bandwidth(ax, n), n, ch)
        gp = W.generalized_plant(G)
        syn = synthesize(gp, pole_region=region)
        m = velocity_metrics(ax, syn.controller, nyquist=NYQ)
        out.append((syn.gamma, m.zeta_min, m.disk_margin, m.noise_gain * scale))
    (g1, z1, dm1, ng1), (g10, z10, dm10, ng10) = out
    assert noise_limited_bandwidth(AXIS.with_(torque_constant=10 * AXIS.torque_constant), N / 10) == (
        pytest.approx(noise_limited_bandwidth(AXIS, N), rel=1e-12)
    )
    assert g10 == pytest.approx(g1, rel=2e-3)
    assert z10 == pytest.approx(z1, abs=5e-3)
    assert dm10 == pytest.approx(dm1, rel=1e-2)
    assert ng10 == pytest.approx(ng1, rel=1e-2)


def test_four_block_weights_refuse_bad_numbers():
    with pytest.raises(WeightError, match="noise_budget"):
        four_block_weights(28.0, -1.0)
    with pytest.raises(WeightError, match="min_damping"):
        four_block_weights(28.0, 1.0, FourBlockChoices(min_damping=1.5))


def _feedback_and_its_robust_pi(axis, sample_time, four_block=FourBlockChoices(), pi_violation=0.0):
    """The four-block velocity feedback (no prefilter), its continuous metrics, and the robust PI
    re-tuned at those figures; the feedback's own bounds asserted on the way.  ``pi_violation``:
    how far the best PI may miss those figures (the goal check then takes the closest PI)."""
    d = design_velocity(
        axis,
        options=DesignOptions(
            weights="four-block", prefilter="none", sample_time=sample_time, four_block=four_block
        ),
    )
    nyq = math.pi / sample_time
    m = velocity_metrics(axis, d.continuous, nyquist=nyq)
    assert d.weights.params["search"]["feasible"]
    assert m.zeta_min >= 0.3 and m.disk_margin >= 1.0
    assert m.noise_gain <= d.weights.params["noise_budget"] * 1.001
    rp = tune_robust_pi(
        axis,
        zeta_floor=m.zeta_min,
        disk_margin_floor=m.disk_margin,
        noise_gain_ceiling=m.noise_gain,
        nyquist=nyq,
    )
    assert rp.feasible or rp.violation <= pi_violation
    return d, m, rp


@pytest.mark.slow
def test_paper_axis_four_block_feedback_beats_the_robust_pi_at_its_own_figures():
    """Measured on the paper axis (2026-12-18, load channel scaled by the noise budget, region
    floor searched, noise-limited frequency scale, stable controller): feedback zeta 0.35,
    disk margin 1.32, noise gain 1.71 A/(rad/s) (budget: 2 x the reference PI's 0.868), load
    IAE 0.0488 against 0.0532 for the best PI at those figures (ratio 0.92; docs/tutorial.md,
    from docs/make_two_dof.py)."""
    d, m, rp = _feedback_and_its_robust_pi(AXIS, PAPER.sample_time)
    assert d.weights.params["noise_budget"] == pytest.approx(2.0 * 0.868, rel=0.01)  # 2 x the reference PI's
    assert m.load_iae <= 1.0 * rp.load_iae
    # +30 % link inertia: still damped and robust
    m30 = velocity_metrics(AXIS.with_(link_inertia=1.3 * AXIS.link_inertia), d.continuous, nyquist=NYQ)
    assert m30.zeta_min >= 0.3 and m30.disk_margin >= 1.0


@pytest.mark.slow
def test_random_axis_four_block_feedback_beats_the_robust_pi_where_the_unit_scaled_load_channel_failed():
    """Random axis 5 of seed 0 (lpv_hinf.model.random_axis: f_ar 5.5 Hz, inertia ratio 5.8,
    drive damping 0.009/0.026), an axis nobody tuned for.  With the load channel in absolute
    units (W_d = 1 A) the search's best feedback had a load IAE of 0.0396, 1.47 x the robust
    PI's; with W_d scaled by the noise budget and the families of floor and d_0 pooled it is
    0.0188, 0.79 x the robust PI's 0.0237, and with the noise-limited frequency scale and a
    stable controller 0.0215 at zeta_min 0.46, 0.64 x the robust PI's 0.0336 at those figures
    (measured 2026-12-18).  The yardstick is re-tuned
    here by tune_robust_pi at the delivered loop's own figures, which the search computed the
    same way but on its own (non-cross-checked) synthesis; both tolerances leave about half
    of the measured margin."""
    from lpv_hinf.model.random_axis import random_axes

    _, m, rp = _feedback_and_its_robust_pi(random_axes(6, seed=0)[5], DesignOptions().sample_time)
    assert m.load_iae <= 0.9 * rp.load_iae
    assert m.load_iae <= 0.6 * 0.0396


@pytest.mark.slow
def test_random_axis_with_a_fast_unit_gain_crossover_gets_integral_action_and_beats_the_robust_pi():
    """Random axis 6 of seed 0 (f_ar 3.9 Hz, inertia ratio 1.14): a unit gain crosses over at
    2876 rad/s, the loops at about 25 rad/s.  With the unit gain's crossover as the weights'
    scale, the integrating corner sat at 2.9 rad/s, the searched load gains above anything the
    noise budget allows, no candidate of this family met the budget, and the delivered
    controller of the full search had no integrator: load IAE 234, 15.7 x the robust PI's
    (benchmarks/results/four_block_prefilter, 2026-12-18).  With the noise-limited bandwidth as
    the scale this one family (floor 0.25, d_0 0.5; the full search pools six) gives a
    feasible feedback with an integrator: zeta 0.32, disk margin 1.29, load IAE 20.6.  No PI
    quite reaches those figures (the closest misses them by 1.4 %, load IAE 23.9; the goal
    check takes it as the yardstick): 0.86 x (measured 2026-12-18).  The tolerance leaves most
    of that margin."""
    from lpv_hinf.model.random_axis import random_axes

    d, m, rp = _feedback_and_its_robust_pi(
        random_axes(7, seed=0)[6],
        DesignOptions().sample_time,
        FourBlockChoices(min_damping=0.25, disturbance_gain=0.5),
        pi_violation=0.05,
    )
    assert np.min(np.abs(control.poles(d.continuous))) < 1e-9  # integral action
    assert m.load_iae <= 0.97 * rp.load_iae
    assert m.load_iae <= 0.2 * 234.0
