"""Shipped examples: the paper's axis and a stiffer second axis.

``paper`` is the axis fitted to the paper's eq. (12) and (14)
(``lpv_hinf/data/paper_axis.toml``); ``stiff`` is a 12-14 Hz axis of this
project's own design with a different gear ratio (``lpv_hinf/data/stiff_axis.toml``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import LpvHinfError
from .workflow.gridfile import AxisFile, load_axis_file

__all__ = ["EXAMPLES", "example_path", "load_example"]

EXAMPLES = {"paper": "paper_axis.toml", "stiff": "stiff_axis.toml"}


def example_path(name: str) -> Path:
    """Path of a shipped example axis file."""
    if name not in EXAMPLES:
        raise LpvHinfError(f"unknown example {name!r}; choose one of {', '.join(EXAMPLES)}")
    return Path(str(resources.files("lpv_hinf") / "data" / EXAMPLES[name]))


def load_example(name: str) -> AxisFile:
    """The example as an :class:`~lpv_hinf.workflow.gridfile.AxisFile`."""
    return load_axis_file(example_path(name))
