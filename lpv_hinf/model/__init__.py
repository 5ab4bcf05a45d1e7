"""Axis models: the two-mass motor-gearbox-link axis from physical parameters, fits to a user's
transfer function or frequency response, random physical axes, and link-inertia ranges of real arms
(URDF / Pinocchio).

Every public name below is importable from this package (``from lpv_hinf.model import ...``)
and documented in docs/api.md; it is loaded from its module on first use.
"""

from __future__ import annotations

from .._exports import lazy_exports

_MODULES: dict[str, tuple[str, ...]] = {
    "axis": (
        "PHYSICAL_NAMES",
        "AxisParameters",
        "motor_tf",
        "link_tf",
        "axis_ss",
        "resonance",
        "anti_resonance",
    ),
    "fit": (
        "FitResult",
        "fit_axis_tf",
        "fit_axis_frd",
        "paper_axis_fit",
        "PAPER_EQ12",
        "PAPER_EQ14",
        "MOTOR_COEFFICIENTS",
        "LINK_COEFFICIENTS",
    ),
    "random_axis": (
        "RandomAxisRanges",
        "draw_random_axis",
        "random_axes",
        "axis_figures",
    ),
    "urdf_workspace": (
        "Drive",
        "Payload",
        "Drives",
        "Robot",
        "JointWorkspace",
        "InertiaTrajectory",
        "EXAMPLES",
        "example_files",
        "load_drives",
        "drives_from_mapping",
        "load_urdf_model",
        "load_robot",
        "joint_inertia_range",
        "joint_rate_bound",
        "joint_workspace",
        "robot_workspace",
        "joint_trajectory",
        "trajectory_path",
        "workspace_grid_text",
        "write_workspace",
    ),
    "workspace": (
        "Body",
        "Joint",
        "Arm",
        "InertiaRange",
        "JointTrajectory",
        "ARM6_PATH",
        "load_arm",
        "arm_from_mapping",
        "axis_inertia",
        "inertia_gradient",
        "inertia_rate",
        "inertia_range",
        "inertia_rate_bound",
        "inertia_trajectory",
        "example_trajectory",
        "box_samples",
        "diverse_starts",
        "arm_urdf",
        "grid_text",
        "range_grid_text",
        "write_grid",
    ),
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _MODULES, globals())
