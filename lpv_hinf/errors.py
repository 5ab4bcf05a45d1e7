"""Exception types raised by lpv_hinf.

Every error a user can provoke with bad input derives from :class:`LpvHinfError`
so that the command line can turn it into a one-line message and exit code 2,
and API users can catch one type.
"""

from __future__ import annotations

__all__ = [
    "LpvHinfError",
    "ParameterError",
    "SpecError",
    "WeightError",
    "SynthesisError",
    "InfeasibleError",
    "SolverError",
    "GridFileError",
    "TableFormatError",
]


class LpvHinfError(ValueError):
    """Base class of every error caused by the input of a computation."""


class ParameterError(LpvHinfError):
    """A physical parameter is missing, non-finite or non-physical."""


class SpecError(LpvHinfError):
    """A design specification is malformed or cannot be met by construction."""


class WeightError(LpvHinfError):
    """A weighting function is unstable, improper or non-minimum-phase."""


class SynthesisError(LpvHinfError):
    """The H-infinity synthesis could not produce a controller."""


class InfeasibleError(SynthesisError):
    """The LMIs are infeasible for every level tried (no stabilising controller found)."""


class SolverError(SynthesisError):
    """The conic solver is unknown, not installed, or returned no usable solution."""


class GridFileError(LpvHinfError):
    """A grid or axis TOML file has an unknown key, a bad value or a bad axis."""


class TableFormatError(LpvHinfError):
    """An HDF5 schedule table does not follow the documented schema."""
