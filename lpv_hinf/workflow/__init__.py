"""Workflow: design of one axis, families of designs over a grid, polytopic schedules, robot runs; the
functions behind the command line.

Every public name below is importable from this package (``from lpv_hinf.workflow import ...``)
and documented in docs/api.md; it is loaded from its module on first use.
"""

from __future__ import annotations

from .._exports import lazy_exports

_MODULES: dict[str, tuple[str, ...]] = {
    "design": (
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
    ),
    "design_output": (
        "ControllerSet",
        "controller_sets",
        "write_design",
        "write_design_figures",
        "summary_text",
    ),
    "executors": (
        "EXECUTOR_KINDS",
        "DaskExecutor",
        "make_executor",
    ),
    "family": (
        "PointResult",
        "velocity_synthesis_dict",
        "BLAS_ENV",
        "limit_blas_threads",
        "design_point",
        "run_family",
        "align_sections",
        "prefilter_table",
        "build_table",
        "coefficient_jumps",
        "point_target_checks",
        "pad_genplants",
        "target_report",
        "grid_crossover_warnings",
    ),
    "feedback_search": (
        "FeedbackBounds",
        "SearchResult",
        "controller_instability",
        "violation",
        "search_load_gain",
        "FEEDBACK_FAMILIES",
    ),
    "gridfile": (
        "AxisFile",
        "GridFile",
        "load_axis_file",
        "load_grid_file",
        "parse_grid",
        "grid_points",
    ),
    "polytopic_schedule": (
        "PolytopicDesign",
        "design_polytopic",
        "build_polytopic_table",
        "run_polytopic",
        "simulate_moving",
        "MovingResult",
    ),
    "rate_bounded_schedule": (
        "DEFAULT_LPV_POINTS",
        "RATE_BOUNDED_BACKOFF",
        "RateBoundedDesign",
        "lpv_axes",
        "design_rate_bounded",
        "point_syntheses",
    ),
    "robot": (
        "AxisOutcome",
        "run_workspace",
        "run_robot",
        "robot_page",
    ),
    "schedule_command": (
        "METHODS",
        "run_schedule",
    ),
    "tuning": (
        "TUNED_FIELDS",
        "Targets",
        "evaluate_choices",
        "tune_zero_preserving",
        "tradeoff",
    ),
    "two_dof": (
        "PositionTargets",
        "tune_position_prefilter",
        "ReferenceTargets",
        "PrefilterChoice",
        "reference_targets",
        "tune_velocity_prefilter",
    ),
    "verify_command": ("run_verify",),
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _MODULES, globals())
