"""lpv_hinf: gain-scheduled / LPV H-infinity control of flexible robot axes.

The names below are the stable entry points (docs/api.md lists them with what each
does; every subpackage -- :mod:`lpv_hinf.model`, :mod:`lpv_hinf.synthesis`,
:mod:`lpv_hinf.implement`, :mod:`lpv_hinf.analysis`, :mod:`lpv_hinf.workflow` --
exports its own, larger set).  Heavy modules are imported on first use, so
``import lpv_hinf`` (and the command line) starts fast.

>>> import lpv_hinf
>>> axis = lpv_hinf.AxisParameters(
...     motor_inertia=4e-3, link_inertia=300.0, gear_ratio=120.0, stiffness=1.2e6,
...     damping=400.0, motor_friction=5e-3, link_friction=3.0, torque_constant=0.8)
>>> w_ar, zeta_ar = lpv_hinf.anti_resonance(axis)   # sqrt(K / J_l) [rad/s], damping ratio
>>> round(w_ar, 3), round(zeta_ar, 4)
(63.246, 0.0106)
"""

from __future__ import annotations

from ._exports import lazy_exports

__version__ = "0.1.0"

_MODULES: dict[str, tuple[str, ...]] = {
    "errors": (
        "LpvHinfError",
        "ParameterError",
        "SpecError",
        "WeightError",
        "SynthesisError",
        "InfeasibleError",
        "SolverError",
        "GridFileError",
        "TableFormatError",
    ),
    "model.axis": ("AxisParameters", "axis_ss", "motor_tf", "link_tf", "resonance", "anti_resonance"),
    "model.fit": ("fit_axis_tf", "fit_axis_frd"),
    "model.random_axis": ("random_axes",),
    "synthesis.specs": ("TimeSpecs", "specs_from_axis"),
    "synthesis.weights": ("zero_preserving_weights", "standard_weights"),
    "synthesis.load_weights": ("four_block_weights",),
    "synthesis.lmi": ("hinfsyn_lmi", "lmi_gamma"),
    "synthesis.riccati": ("hinfsyn_riccati",),
    "synthesis.hinf": ("synthesize",),
    "synthesis.simplify": ("simplify_controller",),
    "synthesis.prefilter": ("model_matching_prefilter",),
    "synthesis.polytopic": ("polytopic_hinf",),
    "synthesis.lpv_grid": ("GriddedLPV", "lpv_synthesis"),
    "implement.discrete": ("discretize", "sos_ss"),
    "implement.table": ("ScheduleTable", "read_table", "write_table"),
    "implement.scheduler": ("Schedule", "LoopRunner", "CascadeRunner"),
    "implement.codegen": ("export_c",),
    "lti.norms": ("hinf_norm",),
    "analysis.loops": ("velocity_loop", "position_loop"),
    "analysis.metrics": ("velocity_metrics", "position_metrics"),
    "analysis.baseline": ("tune_pi", "tune_robust_pi"),
    "analysis.verify": ("verify_table",),
    "workflow.design": ("DesignOptions", "design_axis", "design_velocity", "design_position"),
    "workflow.family": ("run_family", "build_table"),
    "workflow.polytopic_schedule": ("design_polytopic",),
}

_names, __getattr__, __dir__ = lazy_exports(__name__, _MODULES, globals())
__all__ = ["__version__", *_names]
