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
from lpv_hinf.workflow.design import DesignOptions, design_velocity, rigid_body_bandwidth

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


def test_four_block_weights_refuse_bad_numbers():
    with pytest.raises(WeightError, match="noise_budget"):
        four_block_weights(28.0, -1.0)
    with pytest.raises(WeightError, match="min_damping"):
        four_block_weights(28.0, 1.0, FourBlockChoices(min_damping=1.5))


def _feedback_and_its_robust_pi(axis, sample_time):
    """The four-block velocity feedback (no prefilter), its continuous metrics, and the robust PI
    re-tuned at those figures; the feedback's own bounds asserted on the way."""
    d = design_velocity(
        axis, options=DesignOptions(weights="four-block", prefilter="none", sample_time=sample_time)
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
    assert rp.feasible
    return d, m, rp


@pytest.mark.slow
def test_paper_axis_four_block_feedback_beats_the_robust_pi_at_its_own_figures():
    """Measured on the paper axis (2026-12-18, load channel scaled by the noise budget, region
    floor searched): feedback zeta 0.42, disk margin 1.28, noise gain 1.67 A/(rad/s) (budget:
    2 x the reference PI's 0.868), load IAE 0.0519 against 0.0534 for the best PI at those
    figures (ratio 0.97)."""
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
    0.0188, 0.79 x the robust PI's 0.0237 (measured 2026-12-18).  The yardstick is re-tuned
    here by tune_robust_pi at the delivered loop's own figures, which the search computed the
    same way but on its own (non-cross-checked) synthesis; both tolerances leave about half
    of the measured margin."""
    from lpv_hinf.model.random_axis import random_axes

    _, m, rp = _feedback_and_its_robust_pi(random_axes(6, seed=0)[5], DesignOptions().sample_time)
    assert m.load_iae <= 0.9 * rp.load_iae
    assert m.load_iae <= 0.6 * 0.0396
