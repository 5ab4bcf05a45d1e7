"""H-infinity synthesis: weights (standard mixed sensitivity, the seed paper's plant-zero-preserving
ones, four-block load weights), generalized plants, the LMI solver (cvxpy; Clarabel by default) with
its Riccati cross-check, controller simplification, prefilters, polytopic and rate-bounded gridded
LPV designs.

Every public name below is importable from this package (``from lpv_hinf.synthesis import ...``)
and documented in docs/api.md; it is loaded from its module on first use.
"""

from __future__ import annotations

from .._exports import lazy_exports

_MODULES: dict[str, tuple[str, ...]] = {
    "genplant": (
        "GeneralizedPlant",
        "mixed_sensitivity_plant",
        "partition",
    ),
    "gridded_plant": (
        "unfiltered_plant",
        "gridded_velocity_plant",
        "inverse_inertia_basis",
    ),
    "hinf": (
        "SynthesisResult",
        "synthesize",
        "minimal_plant",
    ),
    "lmi": (
        "HinfLmiResult",
        "hinfsyn_lmi",
        "lmi_gamma",
        "BACKOFF_LADDER",
        "DEFAULT_BACKOFF",
        "SOLVER_OPTIONS",
        "projected_lmi_data",
        "reconstruction_lmi_data",
        "reconstruct_variables",
        "recover_controller",
        "coupling_factors",
    ),
    "load_weights": (
        "FourBlockChoices",
        "four_block_weights",
    ),
    "lpv_grid": (
        "GriddedLPV",
        "BasisFunction",
        "constant_basis",
        "polynomial_basis",
        "trigonometric_basis",
        "LpvNormResult",
        "LpvSynResult",
        "lpv_norm",
        "lpv_synthesis",
    ),
    "multiobjective": ("solve_multiobjective",),
    "pole_region": (
        "PoleRegion",
        "damping_ratios",
        "in_region",
    ),
    "polytopic": (
        "COORDINATES",
        "SCHEDULABLE",
        "VERTEX_COORDINATES",
        "AffineLPV",
        "theta_of",
        "axis_lpv",
        "axis_lpv_canonical",
        "PolytopicWeights",
        "polytopic_weights",
        "polytopic_plant",
        "ParameterBox",
        "PolytopicResult",
        "polytopic_hinf",
        "FrozenCheck",
        "frozen_point_check",
        "residualize_vertices",
        "balancing_coordinates",
    ),
    "prefilter": (
        "MODEL_SETTLING_PRODUCT",
        "PrefilterResult",
        "SLOW_DIPOLE_TOLERANCE",
        "cancel_slow_dipoles",
        "target_model",
        "model_matching_plant",
        "model_matching_prefilter",
    ),
    "riccati": (
        "RiccatiResult",
        "hinfsyn_riccati",
        "hinfsyn_sb10ad",
        "riccati_violations",
    ),
    "scaling": (
        "PlantScaling",
        "scale_plant",
        "balancing_transform",
        "unscale_controller",
    ),
    "sdp": (
        "SOLVERS",
        "OPTIONAL_SOLVERS",
        "DEFAULT_SOLVER",
        "SolveRecord",
        "installed_solvers",
        "check_solver",
        "solve",
        "solved",
        "record",
        "null_space",
    ),
    "simplify": (
        "Simplification",
        "simplify_controller",
        "crossover_frequency",
    ),
    "specs": (
        "TimeSpecs",
        "specs_from_axis",
        "damping_from_overshoot",
        "second_order_target",
        "second_order_step_times",
        "position_specs",
        "POSITION_SPEC_FACTOR",
    ),
    "weights": (
        "WeightSet",
        "minimum_phase",
        "zpk_ss",
        "StandardChoices",
        "ZeroPreservingChoices",
        "SCHEDULE_CHOICES",
        "paper_zero_preserving_choices",
        "standard_weights",
        "zero_preserving_weights",
        "check_weight",
    ),
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _MODULES, globals())
