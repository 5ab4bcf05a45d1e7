"""Implementation: Tustin discretization into second-order sections, the HDF5 schedule table, the
runtime scheduler and runners, and the C export.

Every public name below is importable from this package (``from lpv_hinf.implement import ...``)
and documented in docs/api.md; it is loaded from its module on first use.
"""

from __future__ import annotations

from .._exports import lazy_exports

_MODULES: dict[str, tuple[str, ...]] = {
    "codegen": ("export_c",),
    "coefficients": (
        "GridCoefficients",
        "PolytopicCoefficients",
        "clamp",
        "corner_weights",
    ),
    "discrete": (
        "DEFAULT_SAMPLE_TIME",
        "discretize",
        "discretize_zpk",
        "zpk_to_sos",
        "to_sos",
        "sos_ss",
        "sos_to_tf",
        "sos_stable",
        "sos_response",
        "prefilter_sections",
        "IDENTITY_SECTION",
    ),
    "loop_filter": (
        "LoopFilter",
        "SosKernel",
        "IncrementalSosKernel",
        "StateSpaceKernel",
        "saturate",
        "sos_run",
        "sos_free",
        "prefilter_run",
    ),
    "scheduler": (
        "Schedule",
        "ScheduledController",
        "LoopRunner",
        "CascadeRunner",
        "parse_vertex_coordinates",
    ),
    "table": (
        "FORMAT",
        "FORMAT_VERSION",
        "READ_VERSIONS",
        "METHODS",
        "LOOPS",
        "OPTIONAL_PLANT_NAMES",
        "ScheduleTable",
        "grid_shape",
        "identity_prefilter_sos",
        "identity_prefilter_ss",
        "validate_table",
        "write_table",
        "read_table",
    ),
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _MODULES, globals())
