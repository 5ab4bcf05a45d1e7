"""Basic LTI tools at the bottom of the package: batched frequency responses, independent
H-infinity norms (two methods reconciled), zeros/poles/gain.  Nothing here imports the rest of
``lpv_hinf`` (except its errors), so every layer may use it.
"""

from __future__ import annotations

from .._exports import lazy_exports

_MODULES: dict[str, tuple[str, ...]] = {
    "frequency": (
        "freqresp",
        "ResponseEvaluator",
        "lu_response",
    ),
    "norms": (
        "NormEstimate",
        "hinf_norm",
        "hinf_norm_checked",
        "hinf_norms_checked",
        "hinf_norm_ab13dd",
        "peak_gain_sweep",
        "peak_gain_sweeps",
        "hinf_level_certified",
        "is_stable",
        "spectral_abscissa",
    ),
    "pole_zero": (
        "zpk",
        "from_zpk",
        "sections_ss",
        "series_matrices",
    ),
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _MODULES, globals())
