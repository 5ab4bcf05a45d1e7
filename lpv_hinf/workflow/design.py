"""One axis, designed end to end: velocity loop, then the position loop around it.

For each loop: weights from specs (standard, eq. 4-11, or plant-zero-preserving,
eq. 15-21) -> generalized plant -> H-infinity synthesis (LMI optimum,
controller at the backed-off level) -> simplification -> Tustin
discretization prewarped at crossover -> second-order sections; and the
metrics of docs/metrics.md in continuous and discrete time, at the nominal axis and
with +30 % link inertia (the paper's robustness test), beside a tuned PI
baseline.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .. import __version__
from ..analysis.baseline import (
    RobustPI,
    pi_controller,
    setpoint_prefilter,
    tune_pi,
    tune_position_p,
    tune_robust_pi,
    tune_setpoint_weight,
)
from ..analysis.goals import GoalLimits
from ..analysis.loops import timebase
from ..analysis.metrics import LoopMetrics, position_metrics, velocity_metrics
from ..errors import LpvHinfError, SpecError, SynthesisError
from ..implement.discrete import DEFAULT_SAMPLE_TIME, discretize, sos_ss
from ..jsonfile import json_value
from ..lti.pole_zero import zpk
from ..model.axis import AxisParameters, anti_resonance, axis_ss
from ..synthesis.hinf import SynthesisResult, synthesize
from ..synthesis.load_weights import FourBlockChoices, four_block_weights
from ..synthesis.pole_region import PoleRegion
from ..synthesis.prefilter import MODEL_SETTLING_PRODUCT
from ..synthesis.simplify import Simplification, crossover_frequency, simplify_controller
from ..synthesis.specs import TimeSpecs, position_specs, specs_from_axis
from ..synthesis.weights import (
    StandardChoices,
    WeightSet,
    ZeroPreservingChoices,
    standard_weights,
    zero_preserving_weights,
)
from .feedback_search import FEEDBACK_FAMILIES, FeedbackBounds, search_load_gain, violation
from .two_dof import (
    CURRENT_RATIO,
    PositionTargets,
    reference_targets,
    tune_position_prefilter,
    tune_velocity_prefilter,
)

__all__ = [
    "WEIGHT_FAMILIES",
    "DesignOptions",
    "LoopDesign",
    "PIVelocity",
    "PositionP",
    "PIYardstick",
    "AxisDesign",
    "design_velocity",
    "design_position",
    "design_axis",
    "zpk_dict",
    "design_checks",
    "crossover_warnings",
]

WEIGHT_FAMILIES = ("zero-preserving", "standard", "four-block")
PREFILTERS = ("auto", "none", "model-matching")
ROBUSTNESS_INERTIA_FACTOR = 1.3  # the paper's +30 % link inertia test
#: default noise budget of the four-block feedback, relative to the reference-tuned PI's noise gain:
#: load rejection is bought with noise gain, and at the PI's own noise gain the PI is on the
#: load-rejection front of the paper axis (docs/two_dof.md)
NOISE_BUDGET_FACTOR = 2.0

#: Radius of the four-block design's LMI region, in Nyquist frequencies of the implementation:
#: no closed-loop pole faster than that (without a radius the region optimum put controller
#: poles near 1e9 rad/s on some axes, where the controller reconstruction failed)
REGION_RADIUS_NYQUIST = 1.0
INTEGRATOR_SHIFT_RATIO = 1e-2  # synthesis model of the position loop: 1/s -> 1/(s + 1e-2/rise_time)


@dataclass(frozen=True)
class DesignOptions:
    """Options of one axis design (all have documented defaults)."""

    weights: str = "zero-preserving"
    sample_time: float = DEFAULT_SAMPLE_TIME
    solver: str = "CLARABEL"
    backoff: float = 0.05
    controller: str = "central"
    zero_preserving: ZeroPreservingChoices = ZeroPreservingChoices()
    position_zero_preserving: ZeroPreservingChoices = ZeroPreservingChoices(
        dipole_zero_ratio=None, disturbance_gain=None, lambda_ratio=1e-2, extra_pole_ratio=5.0
    )
    standard: StandardChoices = StandardChoices()
    far_factor: float = 20.0
    position_far_factor: float = 20.0
    cancel_tol: float = 0.02
    position_slow_cancel_tol: float = 0.25
    remove_far_zeros: bool = True
    position_model_order: int = 8
    evaluate_robustness: bool = True
    baseline: bool = True
    cross_check: bool = True
    #: reference prefilter of the velocity loop: "none" (F = 1), "model-matching"
    #: (H-infinity model matching on the link, lpv_hinf.workflow.two_dof) or "auto"
    prefilter: str = "auto"
    #: start of the four-block weights (their load gain is searched per axis)
    four_block: FourBlockChoices = FourBlockChoices()
    #: noise budget [A per rad/s] of the four-block feedback; None: NOISE_BUDGET_FACTOR times
    #: the reference-tuned PI's noise gain
    noise_budget: float | None = None

    @property
    def velocity_prefilter(self) -> str:
        """The prefilter actually used: "auto" means model matching for the four-block feedback."""
        if self.prefilter == "auto":
            return "model-matching" if self.weights == "four-block" else "none"
        return self.prefilter

    def __post_init__(self) -> None:
        if self.weights not in WEIGHT_FAMILIES:
            raise SpecError(f"weights must be one of {', '.join(WEIGHT_FAMILIES)}, got {self.weights!r}")
        if not (
            isinstance(self.sample_time, (int, float))
            and math.isfinite(self.sample_time)
            and self.sample_time > 0
        ):
            raise SpecError(f"sample_time must be a positive number of seconds, got {self.sample_time!r}")
        if self.prefilter not in PREFILTERS:
            raise SpecError(f"prefilter must be one of {', '.join(PREFILTERS)}, got {self.prefilter!r}")


@dataclass
class LoopDesign:
    """Everything about one designed loop."""

    loop: str
    weights: WeightSet
    synthesis: SynthesisResult
    simplification: Simplification
    continuous: control.TransferFunction
    discrete: control.StateSpace
    sos: np.ndarray
    crossover: float
    metrics: dict[str, LoopMetrics] = field(default_factory=dict)
    #: reference prefilter F (continuous, stable, F(0) = 1); None means F = 1
    prefilter: control.LTI | None = None
    #: F discretized at the sample time as second-order sections (DC gain exactly 1)
    prefilter_sos: np.ndarray | None = None
    #: how F was chosen (method, target, weights, measured figures), for design.json
    prefilter_info: dict[str, Any] = field(default_factory=dict)

    @property
    def prefilter_discrete(self) -> control.StateSpace | None:
        """The discrete prefilter as a state-space system (None when F = 1)."""
        if self.prefilter_sos is None:
            return None
        return sos_ss(self.prefilter_sos, timebase(self.discrete))


@dataclass(frozen=True)
class PIVelocity:
    """A velocity-loop PI yardstick of a design: its gains, controllers and metrics by case,
    plain and with setpoint weighting (``u = kp (b r - y) + ki/s (r - y)``, i.e. the
    prefilter ``F(s) = (b s + ki) / (s + ki)`` before the PI).

    ``tuning_cost`` is the reference-step cost the reference-tuned PI was tuned for;
    ``bounds`` what the robust PI was held to (None for the other yardstick).
    """

    kp: float
    ki: float
    controller: control.TransferFunction
    discrete: control.StateSpace
    sos: np.ndarray
    metrics: dict[str, LoopMetrics]
    setpoint_weight: float
    setpoint_prefilter: control.TransferFunction
    setpoint_prefilter_discrete: control.StateSpace
    setpoint_prefilter_sos: np.ndarray
    weighted_metrics: dict[str, LoopMetrics]
    tuning_cost: float | None = None
    bounds: RobustPI | None = None

    def as_dict(self) -> dict[str, Any]:
        """The ``velocity`` block of ``baseline_pi`` / ``baseline_robust_pi`` in design.json."""
        out: dict[str, Any] = {
            "kp": self.kp,
            "ki": self.ki,
            "continuous": zpk_dict(self.controller),
            "sos": self.sos.tolist(),
            "metrics": {k: v.as_dict() for k, v in self.metrics.items()},
            "setpoint_weighted": {
                "b": self.setpoint_weight,
                "prefilter": {
                    "continuous": zpk_dict(self.setpoint_prefilter),
                    "sos": self.setpoint_prefilter_sos.tolist(),
                },
                "metrics": {k: v.as_dict() for k, v in self.weighted_metrics.items()},
            },
        }
        if self.tuning_cost is not None:
            out["tuning_cost"] = self.tuning_cost
        if self.bounds is not None:
            rp = self.bounds
            out["bounds"] = {
                "zeta_min": rp.zeta_floor,
                "disk_margin": rp.disk_margin_floor,
                "noise_gain": rp.noise_gain_ceiling,
                "feasible": rp.feasible,
                "violation": rp.violation,
                "evaluations": rp.evaluations,
            }
        return out


@dataclass(frozen=True)
class PositionP:
    """The proportional position controller tuned around a velocity PI, and its metrics by case."""

    kp: float
    controller: control.TransferFunction
    discrete: control.StateSpace
    metrics: dict[str, LoopMetrics]

    def as_dict(self) -> dict[str, Any]:
        return {
            "kp": self.kp,
            "continuous": zpk_dict(self.controller),
            "metrics": {k: v.as_dict() for k, v in self.metrics.items()},
        }


@dataclass(frozen=True)
class PIYardstick:
    """A PI yardstick of a design: the velocity PI and, for the reference-tuned one, the P
    position loop around it (docs/metrics.md, "two PI yardsticks")."""

    velocity: PIVelocity
    position: PositionP | None = None

    def as_dict(self) -> dict[str, Any]:
        """``baseline_pi`` / ``baseline_robust_pi`` of design.json."""
        out: dict[str, Any] = {"velocity": self.velocity.as_dict()}
        if self.position is not None:
            out["position"] = self.position.as_dict()
        return out


@dataclass
class AxisDesign:
    """One designed axis: both loops, the PI yardsticks (None when not run), the options."""

    axis: AxisParameters
    specs: TimeSpecs
    position_specs: TimeSpecs
    options: DesignOptions
    velocity: LoopDesign
    position: LoopDesign
    baseline: PIYardstick | None
    elapsed: float = math.nan
    robust_baseline: PIYardstick | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``design.json`` document of docs/metrics.md (plus extra keys), as JSON values.

        Non-finite numbers are spelled as in every JSON document of the package
        (:mod:`lpv_hinf.jsonfile`): ``"inf"``/``"-inf"``, NaN as ``null``.  The PI yardsticks
        are their :meth:`PIYardstick.as_dict` (their controller objects are not in the document).
        """
        o = self.options
        out: dict[str, Any] = {
            "axis": self.axis.as_dict(include_limits=True),
            "sample_time": o.sample_time,
            "weights": o.weights,
            "specs": {"velocity": self.specs.as_dict(), "position": self.position_specs.as_dict()},
            "velocity": _loop_json(self.velocity),
            "position": _loop_json(self.position),
            "created_by": f"lpv_hinf {__version__}",
            "solver": o.solver,
            "elapsed_s": self.elapsed,
        }
        if self.baseline is not None:
            out["baseline_pi"] = self.baseline.as_dict()
        if self.robust_baseline is not None:
            out["baseline_robust_pi"] = self.robust_baseline.as_dict()
        return json_value(out)


def zpk_dict(K: control.LTI) -> dict[str, Any]:
    """``{"gain": k, "zeros": [[re, im], ...], "poles": [[re, im], ...]}``."""
    z, p, k = zpk(K)

    def rows(r: np.ndarray) -> list[list[float]]:
        r = sorted(r, key=lambda x: (abs(x), x.imag))
        return [[float(np.real(x)), float(np.imag(x))] for x in r]

    return {"gain": float(k), "zeros": rows(z), "poles": rows(p)}


def _loop_json(d: LoopDesign) -> dict[str, Any]:
    return {
        "continuous": zpk_dict(d.continuous),
        "sos": d.sos.tolist(),
        "gamma": d.synthesis.gamma,
        "gamma_opt": d.synthesis.gamma_opt,
        "closed_loop_norm": d.synthesis.closed_loop_norm,
        "riccati_gamma": d.synthesis.riccati_gamma,
        "controller_kind": d.synthesis.controller_kind,
        "crossover_rad_s": d.crossover,
        "metrics": {k: v.as_dict() for k, v in d.metrics.items()},
        **(
            {
                "prefilter": {
                    "continuous": zpk_dict(d.prefilter),
                    "sos": d.prefilter_sos.tolist(),
                    **d.prefilter_info,
                }
            }
            if d.prefilter is not None and d.prefilter_sos is not None
            else {}
        ),
        "weights": d.weights.params,
        "simplification": d.simplification.summary() | _simplification_effect(d),
        "full_order": int(d.synthesis.controller.nstates),
        "timings_s": d.synthesis.timings,
    }


def _simplification_effect(d: LoopDesign) -> dict[str, Any]:
    """What simplifying the full-order controller changed (||S||, link metrics)."""
    full, simp = d.metrics.get("full_order"), d.metrics.get("continuous")
    if full is None or simp is None or not (full.stable and simp.stable):
        return {}
    return {
        "sensitivity_peak_full": full.sensitivity_peak,
        "sensitivity_peak_simplified": simp.sensitivity_peak,
        "link_settling_full": full.link.settling_time,
        "link_settling_simplified": simp.link.settling_time,
        "link_overshoot_full": full.link.overshoot,
        "link_overshoot_simplified": simp.link.overshoot,
        "zeta_min_full": full.zeta_min,
        "zeta_min_simplified": simp.zeta_min,
    }


def _weights(
    family: str,
    G: control.LTI,
    specs: TimeSpecs,
    zp: ZeroPreservingChoices,
    st: StandardChoices,
    plant_zeros: np.ndarray | None = None,
) -> WeightSet:
    if family == "standard":
        return standard_weights(specs, choices=st)
    return zero_preserving_weights(G, specs, choices=zp, plant_zeros=plant_zeros)


def _synthesize_loop(
    name: str,
    G: control.LTI,
    W: WeightSet,
    options: DesignOptions,
    *,
    integrator: bool,
    far_factor: float,
    slow_cancel_tol: float = 0.0,
    pole_region: PoleRegion | None = None,
) -> LoopDesign:
    """Synthesis -> simplification -> Tustin prewarped at crossover -> sections, for one loop."""
    syn = synthesize(
        W.generalized_plant(G),
        solver=options.solver,
        backoff=options.backoff,
        controller=options.controller,
        cross_check=options.cross_check,
        pole_region=pole_region,
    )
    return _implement_loop(
        name,
        G,
        W,
        syn,
        options,
        integrator=integrator,
        far_factor=far_factor,
        slow_cancel_tol=slow_cancel_tol,
    )


def _implement_loop(
    name: str,
    G: control.LTI,
    W: Any,
    syn: SynthesisResult,
    options: DesignOptions,
    *,
    integrator: bool,
    far_factor: float,
    slow_cancel_tol: float = 0.0,
) -> LoopDesign:
    """Simplification -> Tustin prewarped at crossover -> sections, of a synthesized controller."""

    def L_of(K: control.LTI) -> control.LTI:
        return control.series(control.ss(K), control.ss(G))

    K = syn.controller
    nyq = math.pi / options.sample_time
    simp = simplify_controller(
        K,
        crossover=crossover_frequency(L_of(K)),
        far_factor=far_factor,
        cancel_tol=options.cancel_tol,
        slow_cancel_tol=slow_cancel_tol,
        integrator=integrator,
        max_frequency=0.5 * nyq,
        remove_far_zeros=options.remove_far_zeros,
    )
    Kc = simp.controller
    wc = crossover_frequency(L_of(Kc))
    sos = discretize(Kc, options.sample_time, prewarp=min(wc, 0.9 * nyq))
    return LoopDesign(name, W, syn, simp, Kc, sos_ss(sos, options.sample_time), sos, wc)


def _synthesize_in_region(
    name: str, G: control.LTI, W: WeightSet, options: DesignOptions, region: PoleRegion, **kw: Any
) -> LoopDesign:
    """:func:`_synthesize_loop` with the damping region, or without it when no solver manages it.

    The region-constrained SDP fails on some axes (every solver, every back-off); the plain
    four-block problem (Riccati central controller) still gives a controller, whose damping
    the search then judges like any other candidate (``info["region"]`` records the fallback).
    """
    try:
        return _synthesize_loop(name, G, W, options, pole_region=region, **kw)
    except SynthesisError as exc:
        d = _synthesize_loop(name, G, W, options, **kw)
        d.synthesis.info["region"] = {
            "fallback": "no region-constrained controller",
            "reason": str(exc)[:300],
        }
        return d


def _attach_prefilter(d: LoopDesign, choice: Any, Ts: float, targets: dict[str, float]) -> control.LTI:
    """Put the chosen prefilter on the loop: continuous F, Tustin sections, design.json record."""
    F = choice.result.prefilter
    nyq = math.pi / Ts
    wm = MODEL_SETTLING_PRODUCT / choice.result.model_settling
    d.prefilter = F
    d.prefilter_sos = discretize(F, Ts, prewarp=min(wm, 0.9 * nyq))
    d.prefilter_info = {
        "method": "model-matching",
        "model_settling_1pct": choice.result.model_settling,
        "current_weight": choice.current_weight,
        "gamma": choice.result.gamma,
        "riccati_gamma": choice.result.riccati_gamma,
        "full_order": choice.result.full_order,
        "order": int(F.nstates),
        "targets": targets,
        "peak_current": choice.metrics.current_peak,
        "meets_targets": choice.meets_targets,
        "candidates": choice.candidates,
        "matched_loops": choice.matched_loops,
        "front": list(choice.front),
        "front_chosen": choice.front_index,
    }
    return F


def rigid_body_bandwidth(axis: AxisParameters) -> float:
    """``Kt / (J_m + J_l / K_r^2)`` [rad/s]: the crossover of a unit proportional gain on the rigid axis."""
    return axis.torque_constant / (axis.motor_inertia + axis.link_inertia / axis.gear_ratio**2)


def noise_limited_bandwidth(axis: AxisParameters, noise_budget: float) -> float:
    """``N Kt / (J_m + J_l / K_r^2)`` [rad/s]: the rigid-body crossover of a proportional gain ``N``.

    The frequency scale of the four-block velocity weights.  A unit gain's crossover
    (:func:`rigid_body_bandwidth`) depends on the unit of the current command: on random
    physical axes it lies between 10 and 3600 rad/s while the loops cross at 25-170 rad/s, and
    where it is far above the crossover the weight's integrating corner ``eps w_0`` sits just
    below the crossover and asks for no integral action (docs/two_dof.md).  The crossover that
    the noise budget ``N`` allows a proportional gain is the same on every unit system.
    """
    return noise_budget * rigid_body_bandwidth(axis)


def _default_family(c: FourBlockChoices) -> bool:
    d = FourBlockChoices()
    return c.min_damping == d.min_damping and c.disturbance_gain == d.disturbance_gain


def _four_block_velocity(
    axis: AxisParameters, specs: TimeSpecs, G: control.LTI, options: DesignOptions
) -> LoopDesign:
    """The four-block feedback (load rejection, damping region, noise budget) with its searched load gain."""
    nyq = math.pi / options.sample_time
    budget = options.noise_budget
    if budget is None:
        kp, ki, _ = tune_pi(axis, specs)
        budget = NOISE_BUDGET_FACTOR * velocity_metrics(axis, pi_controller(kp, ki), nyquist=nyq).noise_gain
    w0 = noise_limited_bandwidth(axis, budget)
    ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)

    quick = dataclasses.replace(options, cross_check=False)

    def evaluate(ch: FourBlockChoices, opts: DesignOptions = quick) -> tuple[LoopDesign, list[LoopMetrics]]:
        W = four_block_weights(w0, budget, ch)
        d = _synthesize_in_region(
            "velocity",
            G,
            W,
            opts,
            PoleRegion(min_damping=ch.min_damping, max_frequency=REGION_RADIUS_NYQUIST * nyq),
            integrator=True,
            far_factor=options.far_factor,
        )
        # judged in the four cases of the goals: the sampled loop loses disk margin (ZOH and
        # Tustin: on the paper axis a margin of 1.36 continuous is 1.14 discrete)
        Ts = opts.sample_time
        return d, [
            velocity_metrics(axis, d.continuous, nyquist=nyq),
            velocity_metrics(ax30, d.continuous),
            velocity_metrics(axis, d.discrete, Ts=Ts),
            velocity_metrics(ax30, d.discrete, Ts=Ts),
        ]

    def robust_pi_iae(m: LoopMetrics) -> float:
        # the yardstick of the goal check (robust_baseline_design) at this candidate's figures
        return _robust_pi_at(axis, m, nyq).load_iae

    return _search_four_block(
        evaluate,
        FeedbackBounds(budget),
        options.four_block,
        options,
        # a region floor or load scale set by the caller is kept; the defaults are searched
        families=FEEDBACK_FAMILIES if _default_family(options.four_block) else None,
        yardstick=robust_pi_iae,
    )


def design_velocity(
    axis: AxisParameters,
    specs: TimeSpecs | None = None,
    *,
    options: DesignOptions = DesignOptions(),
    synthesis: SynthesisResult | None = None,
) -> LoopDesign:
    """Velocity loop (current command from motor-velocity error).

    ``synthesis``: a feedback controller synthesized elsewhere (e.g. the frozen
    controller of a rate-bounded LPV design at this point); it is simplified,
    discretized and measured like a controller of this function's own weights,
    which are then not built.
    """
    specs = specs or specs_from_axis(axis)
    G = control.tf(axis_ss(axis)[0, 0])
    Ts = options.sample_time
    nyq = math.pi / Ts
    if synthesis is not None:
        d = _implement_loop(
            "velocity", G, None, synthesis, options, integrator=True, far_factor=options.far_factor
        )
    elif options.weights == "four-block":
        d = _four_block_velocity(axis, specs, G, options)
    else:
        W = _weights(options.weights, G, specs, options.zero_preserving, options.standard)
        d = _synthesize_loop("velocity", G, W, options, integrator=True, far_factor=options.far_factor)
    Kc, Kd, syn = d.continuous, d.discrete, d.synthesis
    F = Fd = None
    if options.velocity_prefilter == "model-matching":
        m0 = velocity_metrics(axis, Kc, nyquist=nyq)
        if m0.stable:
            ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
            targets = reference_targets(
                axis, specs, nyquist=nyq, robust_axis=ax30 if options.evaluate_robustness else None
            )
            choice = tune_velocity_prefilter(axis, Kc, targets, nyquist=nyq, solver=options.solver)
            F = _attach_prefilter(
                d,
                choice,
                Ts,
                {
                    "link_settling_1pct_plus30": targets.robust_link_settling_1pct,
                    "link_settling_1pct": targets.link_settling_1pct,
                    "peak_current": targets.peak_current,
                    "overshoot": targets.overshoot,
                },
            )
            Fd = d.prefilter_discrete
    if F is not None:
        # the feedback alone (F = 1): damping, robustness and noise are its figures, and the
        # robust-PI yardstick is held to them (the prefilter's own poles are outside the loop)
        d.metrics["feedback"] = m0
    d.metrics["continuous"] = velocity_metrics(axis, Kc, prefilter=F, nyquist=nyq)
    d.metrics["discrete"] = velocity_metrics(axis, Kd, Ts=Ts, prefilter=Fd)
    if options.evaluate_robustness:
        d.metrics["full_order"] = velocity_metrics(axis, syn.controller, prefilter=F, nyquist=nyq)
        ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
        d.metrics["continuous_plus30"] = velocity_metrics(ax30, Kc, prefilter=F, nyquist=nyq)
        d.metrics["discrete_plus30"] = velocity_metrics(ax30, Kd, Ts=Ts, prefilter=Fd)
    return d


def position_plant_tf(
    axis: AxisParameters, Cv: control.LTI, *, integrator_shift: float = 0.0
) -> control.TransferFunction:
    """``theta_m / omega_ref = T_v(s) / s`` as a transfer function, by polynomial algebra.

    ``T_v = N_C N_G / (D_C D_G + N_C N_G)``: building it from the factors keeps
    the lightly damped plant zeros exact (a state-space to transfer-function
    conversion of the closed loop perturbs them by more than their damping).
    ``integrator_shift > 0`` replaces ``1/s`` by ``1/(s + shift)``: the
    synthesis model, since an imaginary-axis pole makes the LMIs singular
    (the controller is then checked on the true plant).
    """
    G = control.tf(axis_ss(axis)[0, 0])
    C = control.tf(Cv)
    nG, dG = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)
    nC, dC = np.asarray(C.num[0][0], float), np.asarray(C.den[0][0], float)
    num = np.polymul(nC, nG)
    den = np.polyadd(np.polymul(dC, dG), num)
    return control.tf(num, np.polymul(den, [1.0, float(integrator_shift)]))


def reduced_velocity_loop(
    axis: AxisParameters, Cv: control.LTI, *, order: int = 8, prefilter: control.LTI | None = None
) -> control.StateSpace:
    """The closed velocity loop ``omega_m / omega_ref`` reduced by balanced truncation.

    The position loop is designed on this model: the closed velocity loop has slow,
    nearly cancelling pole-zero pairs (its controller's zeros and the closed-loop
    poles next to them) that a position controller designed on the full model
    would cancel exactly at each grid point and miss in between.  Truncation
    removes them (their Hankel singular values are tiny) and keeps the dominant
    dynamics and the anti-resonance zeros.  The order sits at a gap of the Hankel
    singular values that holds over the whole paper grid (the 8th is 1.7-7 times
    the 9th): at a cut between two nearly equal values (order 6: the 6th and 7th
    agree to 1 % at the high-inertia edge) the truncation keeps one mode at one
    grid point and the other at the next, the position controller changes
    structure between them and its interpolation fails.  The true full loop is
    used for every metric.
    """
    Tv = control.ss(position_plant_tf(axis, Cv) * control.tf([1.0, 0.0], [1.0]))
    Tv = control.ss(control.minreal(Tv, tol=1e-9, verbose=False))
    if Tv.nstates <= order:
        return Tv
    return control.ss(control.balred(Tv, order, method="truncate"))


#: position-loop 1 % settling goal, in periods of the anti-resonance (3 / f_ar)
POSITION_SETTLING_PERIODS = 3.0
#: the position search's bound on the slowest closed-loop time constant, in units of the
#: settling goal: the creep goal's own definition (``GoalLimits.creep_factor``: no mode slower
#: than the 1 % settling time).  It was 1 / ln(100) (the mode alone decays to 1 % within the
#: goal), four and a half times stricter than the goal: on the paper axis and on random axis 0
#: no candidate met it, and the search gave up damping and disk margin to come close
#: (random axis 0: disk margin 0.79 at +30 % inertia; with the goal's bound every position
#: goal holds there, and the paper axis's noise gain falls from 22.4 to 10 within its budget of 20)
CREEP_TIME_CONSTANT_FACTOR = GoalLimits().creep_factor


def _reference_cascade_metrics(axis: AxisParameters, specs: TimeSpecs, nyquist: float) -> LoopMetrics:
    """Position-loop metrics of the reference-tuned PI + P cascade (noise gain, peak current, ...)."""
    kp, ki, _ = tune_pi(axis, specs)
    Cv = pi_controller(kp, ki)
    k, _ = tune_position_p(axis, Cv, position_specs(specs))
    return position_metrics(axis, Cv, control.tf([k], [1.0]), nyquist=nyquist)


def _search_four_block(
    evaluate: Callable[..., tuple[LoopDesign, list[LoopMetrics]]],
    bounds: FeedbackBounds,
    start: FourBlockChoices,
    options: DesignOptions,
    **search: Any,
) -> LoopDesign:
    """Run the load-gain search, re-synthesize the chosen candidate with the cross-check, record it.

    ``evaluate(choices)`` synthesizes without the Riccati cross-check (it costs more than the
    LMIs here); ``evaluate(choices, options)`` with the caller's options.  The second solve
    is judged like every candidate: it is delivered only when it violates the bounds no more
    than the search's controller and its load IAE is within 1 % of it.  Otherwise, or when
    that solve fails, the search's own controller is delivered (the region SDP is not always
    reproducible).
    """
    res = search_load_gain(evaluate, bounds, start=start, controller_of=lambda c: c.continuous, **search)
    d = res.outcome
    if options.cross_check:
        try:
            d2, ms2 = evaluate(res.choices, options)
        except LpvHinfError:
            d.synthesis.info["cross_check"] = "second synthesis failed; the search's controller is delivered"
        else:
            v2 = violation(ms2, ms2[0], bounds, d2.continuous)
            iae2 = ms2[0].load_iae if ms2[0].stable else math.inf
            no_worse = iae2 <= 1.01 * res.load_iae or not math.isfinite(res.load_iae)
            if v2 <= res.violation + 1e-9 and no_worse:
                d = d2
            else:
                d.synthesis.info["cross_check"] = (
                    f"second synthesis judged worse (violation {v2:.3g} against {res.violation:.3g}, "
                    f"load IAE {iae2:.4g} against {res.load_iae:.4g}); the search's controller is delivered"
                )
    d.weights.params["search"] = {
        "feasible": res.feasible,
        "violation": res.violation,
        "bounds": dataclasses.asdict(bounds),
        "history": res.history,
    }
    return d


def _four_block_position(
    axis: AxisParameters,
    velocity: LoopDesign,
    cascade_noise_gain: float,
    Gp: control.LTI,
    options: DesignOptions,
) -> LoopDesign:
    """Four-block position feedback around the closed velocity loop (with its prefilter).

    Same problem as the velocity loop's (:func:`_four_block_velocity`) on the position plant
    ``T_v F_v / s``: the error weight's corner sits at 0.3 ``w_0`` (the plant integrates: no
    integral action is asked of the controller), ``w_0`` is a quarter of the velocity loop's
    crossover, the noise budget NOISE_BUDGET_FACTOR times the reference PI + P cascade's, and
    the search also bounds the slowest closed-loop time constant by the settling goal (no
    creep: :data:`CREEP_TIME_CONSTANT_FACTOR`).
    """
    nyq = math.pi / options.sample_time
    budget = NOISE_BUDGET_FACTOR * cascade_noise_gain
    w0 = velocity.crossover / 4.0
    f_ar = anti_resonance(axis)[0] / (2 * math.pi)
    tau_max = CREEP_TIME_CONSTANT_FACTOR * POSITION_SETTLING_PERIODS / f_ar
    ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
    quick = dataclasses.replace(options, cross_check=False)
    Fv = velocity.prefilter
    # every closed-loop pole decays at least at 1 / tau_max (LMI region): the error weight's own
    # pole, a pole of the generalized closed loop, sits above that rate
    decay = 1.0 / tau_max
    # the load channel keeps the unit scale W_d = 1 it was measured with on the paper axis
    # (d_0 = 1 / N; the velocity loop scales it by its noise budget, d_0 = 1)
    start = dataclasses.replace(
        options.four_block,
        integrator_ratio=max(0.3, 2.0 * decay / w0),
        disturbance_gain=options.four_block.disturbance_gain / budget,
    )

    def evaluate(ch: FourBlockChoices, opts: DesignOptions = quick) -> tuple[LoopDesign, list[LoopMetrics]]:
        W = four_block_weights(w0, budget, ch)
        d = _synthesize_in_region(
            "position",
            Gp,
            W,
            opts,
            PoleRegion(
                min_damping=ch.min_damping, min_decay=decay, max_frequency=REGION_RADIUS_NYQUIST * nyq
            ),
            integrator=False,
            far_factor=options.position_far_factor,
            slow_cancel_tol=options.position_slow_cancel_tol,
        )
        Ts, Fvd = opts.sample_time, velocity.prefilter_discrete
        ms = [
            position_metrics(axis, velocity.continuous, d.continuous, nyquist=nyq, velocity_prefilter=Fv),
            position_metrics(ax30, velocity.continuous, d.continuous, velocity_prefilter=Fv),
            position_metrics(axis, velocity.discrete, d.discrete, Ts=Ts, velocity_prefilter=Fvd),
            position_metrics(ax30, velocity.discrete, d.discrete, Ts=Ts, velocity_prefilter=Fvd),
        ]
        return d, ms

    return _search_four_block(evaluate, FeedbackBounds(budget, max_time_constant=tau_max), start, options)


def design_position(
    axis: AxisParameters,
    velocity: LoopDesign,
    specs: TimeSpecs,
    *,
    options: DesignOptions = DesignOptions(),
    velocity_specs: TimeSpecs | None = None,
) -> LoopDesign:
    """Position loop around the closed (continuous, simplified) velocity loop (paper eq. 23).

    ``velocity_specs`` (default :func:`specs_from_axis`) are those the PI yardsticks of the
    two-degree-of-freedom targets are tuned to.
    """
    vspecs = velocity_specs or specs_from_axis(axis)
    shift = INTEGRATOR_SHIFT_RATIO / specs.rise_time
    Tr = reduced_velocity_loop(
        axis, velocity.continuous, order=options.position_model_order, prefilter=velocity.prefilter
    )
    Gp = control.series(Tr, control.ss(control.tf([1.0], [1.0, shift])))
    zeros = Tr.zeros()
    Ts = options.sample_time
    nyq = math.pi / Ts
    Fv, Fvd = velocity.prefilter, velocity.prefilter_discrete
    cascade = None  # the reference PI + P cascade, the yardstick of both position degrees of freedom
    if options.weights == "four-block" or options.velocity_prefilter == "model-matching":
        cascade = _reference_cascade_metrics(axis, vspecs, nyq)
    if options.weights == "four-block":
        d = _four_block_position(axis, velocity, cascade.noise_gain, Gp, options)
    else:
        W = _weights(options.weights, Gp, specs, options.position_zero_preserving, options.standard, zeros)
        d = _synthesize_loop(
            "position",
            Gp,
            W,
            options,
            integrator=False,
            far_factor=options.position_far_factor,
            slow_cancel_tol=options.position_slow_cancel_tol,
        )
    Kc, Kd, syn = d.continuous, d.discrete, d.synthesis
    Fp = Fpd = None
    if options.velocity_prefilter == "model-matching":
        m0 = position_metrics(axis, velocity.continuous, Kc, nyquist=nyq, velocity_prefilter=Fv)
        if m0.stable:
            d.metrics["feedback"] = m0
            ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
            targets = PositionTargets(
                POSITION_SETTLING_PERIODS / (anti_resonance(axis)[0] / (2 * math.pi)),
                CURRENT_RATIO * cascade.current_peak,
                robust_axis=ax30 if options.evaluate_robustness else None,
            )
            choice = tune_position_prefilter(
                axis, velocity.continuous, Fv, Kc, targets, nyquist=nyq, solver=options.solver
            )
            Fp = _attach_prefilter(
                d,
                choice,
                Ts,
                {
                    "settling_1pct": targets.settling_1pct,
                    "peak_current": targets.peak_current,
                    "motor_overshoot": targets.motor_overshoot,
                    "link_overshoot": targets.link_overshoot,
                },
            )
            Fpd = d.prefilter_discrete
    d.metrics["continuous"] = position_metrics(
        axis, velocity.continuous, Kc, nyquist=nyq, velocity_prefilter=Fv, prefilter=Fp
    )
    if options.evaluate_robustness:
        d.metrics["full_order"] = position_metrics(
            axis, velocity.continuous, syn.controller, nyquist=nyq, velocity_prefilter=Fv, prefilter=Fp
        )
    d.metrics["discrete"] = position_metrics(
        axis, velocity.discrete, Kd, Ts=Ts, velocity_prefilter=Fvd, prefilter=Fpd
    )
    if options.evaluate_robustness:
        ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
        d.metrics["continuous_plus30"] = position_metrics(
            ax30, velocity.continuous, Kc, nyquist=nyq, velocity_prefilter=Fv, prefilter=Fp
        )
        d.metrics["discrete_plus30"] = position_metrics(
            ax30, velocity.discrete, Kd, Ts=Ts, velocity_prefilter=Fvd, prefilter=Fpd
        )
    return d


def _pi_velocity(
    axis: AxisParameters,
    ax30: AxisParameters,
    kp: float,
    ki: float,
    b: float,
    Ts: float,
    *,
    tuning_cost: float | None = None,
    bounds: RobustPI | None = None,
) -> PIVelocity:
    """A velocity PI (plain and setpoint-weighted): its controllers and metrics by case."""
    Cv = pi_controller(kp, ki)
    F = setpoint_prefilter(ki, b)
    nyq = math.pi / Ts
    wc = crossover_frequency(control.series(control.ss(Cv), axis_ss(axis)[0, 0]))
    warp = min(wc, 0.9 * nyq)
    sos_v = discretize(Cv, Ts, prewarp=warp)
    sos_f = discretize(F, Ts, prewarp=warp)
    Cvd, Fd = sos_ss(sos_v, Ts), sos_ss(sos_f, Ts)
    vm = {
        "continuous": velocity_metrics(axis, Cv, nyquist=nyq),
        "discrete": velocity_metrics(axis, Cvd, Ts=Ts),
        "continuous_plus30": velocity_metrics(ax30, Cv, nyquist=nyq),
        "discrete_plus30": velocity_metrics(ax30, Cvd, Ts=Ts),
    }
    wm = {
        "continuous": velocity_metrics(axis, Cv, prefilter=F, nyquist=nyq),
        "discrete": velocity_metrics(axis, Cvd, Ts=Ts, prefilter=Fd),
        "continuous_plus30": velocity_metrics(ax30, Cv, prefilter=F, nyquist=nyq),
        "discrete_plus30": velocity_metrics(ax30, Cvd, Ts=Ts, prefilter=Fd),
    }
    return PIVelocity(kp, ki, Cv, Cvd, sos_v, vm, b, F, Fd, sos_f, wm, tuning_cost, bounds)


def baseline_design(axis: AxisParameters, specs: TimeSpecs, pspecs: TimeSpecs, Ts: float) -> PIYardstick:
    """The reference-tuned PI yardstick and its metrics (``baseline_pi`` of design.json).

    The velocity PI is tuned for the reference step (:func:`tune_pi`), its
    setpoint weight ``b`` for the same cost; the proportional position
    controller around it likewise.
    """
    kp, ki, cost = tune_pi(axis, specs)
    b, _ = tune_setpoint_weight(axis, kp, ki, specs)
    ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
    vel = _pi_velocity(axis, ax30, kp, ki, b, Ts, tuning_cost=cost)
    Cv, Cvd = vel.controller, vel.discrete
    kpp, _ = tune_position_p(axis, Cv, pspecs)
    Cp = control.tf([kpp], [1.0])
    Cpd = sos_ss(discretize(Cp, Ts), Ts)
    nyq = math.pi / Ts
    pm = {
        "continuous": position_metrics(axis, Cv, Cp, nyquist=nyq),
        "discrete": position_metrics(axis, Cvd, Cpd, Ts=Ts),
        "continuous_plus30": position_metrics(ax30, Cv, Cp, nyquist=nyq),
    }
    return PIYardstick(vel, PositionP(kpp, Cp, Cpd, pm))


def _robust_pi_at(axis: AxisParameters, m: LoopMetrics, nyquist: float) -> RobustPI:
    """The PI with the lowest load IAE at the damping, disk margin and noise gain of loop ``m``."""
    return tune_robust_pi(
        axis,
        zeta_floor=max(0.0, m.zeta_min),
        disk_margin_floor=m.disk_margin,
        noise_gain_ceiling=m.noise_gain,
        nyquist=nyquist,
    )


def robust_baseline_design(
    axis: AxisParameters, specs: TimeSpecs, hinf_velocity: LoopMetrics, Ts: float
) -> PIYardstick:
    """The robust-PI yardstick (``baseline_robust_pi`` of design.json).

    The PI with the lowest load IAE whose ``zeta_min``, disk margin and noise
    gain are no worse than those of the delivered (continuous) H-infinity
    velocity loop ``hinf_velocity``; its setpoint weight tuned for the reference.
    """
    rp = _robust_pi_at(axis, hinf_velocity, math.pi / Ts)
    b, _ = tune_setpoint_weight(axis, rp.kp, rp.ki, specs)
    ax30 = axis.with_(link_inertia=axis.link_inertia * ROBUSTNESS_INERTIA_FACTOR)
    return PIYardstick(_pi_velocity(axis, ax30, rp.kp, rp.ki, b, Ts, bounds=rp))


def design_checks(d: AxisDesign) -> list[Any]:
    """The targets of the delivered cascade, with the definition ``schedule`` and ``verify`` use.

    :func:`lpv_hinf.analysis.targets.target_checks` on the continuous and the
    discrete loops at the nominal axis (limits of ``lpv_hinf/data/verify_defaults.toml``),
    plus a stability check of every other case computed (+30 % link inertia).
    The ``design`` command exits 1 when any check fails.
    """
    from ..analysis.targets import Check, target_checks

    v, p = d.velocity, d.position
    checks = target_checks(
        d.axis,
        v.continuous,
        p.continuous,
        {"velocity": v.metrics["continuous"], "position": p.metrics["continuous"]},
    )
    checks += target_checks(
        d.axis,
        v.discrete,
        p.discrete,
        {"velocity": v.metrics["discrete"], "position": p.metrics["discrete"]},
        Ts=d.options.sample_time,
    )
    for L in (v, p):
        for case, m in L.metrics.items():
            if case.endswith("plus30"):
                checks.append(
                    Check(
                        stage=case,
                        loop=L.loop,
                        metric="stable",
                        value=float(m.stable),
                        limit=1.0,
                        relation=">=",
                    )
                )
    return checks


def crossover_warnings(d: AxisDesign) -> list[str]:
    """Loops whose crossover lies above a fifth of the Nyquist frequency (discretization is then poor)."""
    from ..analysis.targets import crossover_warning

    out = [crossover_warning(L.loop, L.crossover, d.options.sample_time) for L in (d.velocity, d.position)]
    return [w for w in out if w]


def design_axis(
    axis: AxisParameters,
    specs: TimeSpecs | None = None,
    *,
    options: DesignOptions = DesignOptions(),
) -> AxisDesign:
    """Design the velocity and position loops of one axis (and the PI baseline).

    Parameters
    ----------
    axis : AxisParameters
    specs : TimeSpecs, optional
        Velocity-loop specs; default :func:`specs_from_axis`.  The position
        loop uses :func:`position_specs`.
    options : DesignOptions

    Raises
    ------
    SynthesisError, SpecError, WeightError
        With a message naming the loop that failed.
    """
    t0 = time.perf_counter()
    specs = specs or specs_from_axis(axis)
    pspecs = position_specs(specs)
    try:
        vel = design_velocity(axis, specs, options=options)
    except SynthesisError as exc:
        raise SynthesisError(f"velocity loop: {exc}") from None
    try:
        pos = design_position(axis, vel, pspecs, options=options, velocity_specs=specs)
    except SynthesisError as exc:
        raise SynthesisError(f"position loop: {exc}") from None
    base = robust = None
    if options.baseline:
        base = baseline_design(axis, specs, pspecs, options.sample_time)
        fb = vel.metrics.get("feedback", vel.metrics["continuous"])
        if fb.stable:
            robust = robust_baseline_design(axis, specs, fb, options.sample_time)
    return AxisDesign(
        axis, specs, pspecs, options, vel, pos, base, elapsed=time.perf_counter() - t0, robust_baseline=robust
    )
