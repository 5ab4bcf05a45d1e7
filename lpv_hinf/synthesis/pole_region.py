"""LMI regions for closed-loop pole placement (Chilali & Gahinet 1996).

A :class:`PoleRegion` is the intersection of

* a conic sector around the negative real axis (minimum damping ratio
  ``min_damping``: every pole ``p`` has ``-Re p >= min_damping |p|``),
* a disk centred at the origin (``|p| <= max_frequency``, which keeps the
  controller implementable at a given sample time), and
* a half-plane (``Re p <= -min_decay``).

Each is an LMI in the closed-loop Lyapunov matrix; imposing it with the same
Lyapunov matrix as the H-infinity constraint is conservative but guarantees
the region for the returned controller.

References
----------
M. Chilali, P. Gahinet, "H-infinity design with pole placement constraints:
an LMI approach", IEEE Trans. Automatic Control 41(3) (1996) 358-367.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SpecError

__all__ = ["PoleRegion", "damping_ratios", "in_region"]


@dataclass(frozen=True)
class PoleRegion:
    """Closed-loop pole region (``None`` disables a part).

    Parameters
    ----------
    min_damping : float or None
        Minimum damping ratio in (0, 1).
    max_frequency : float or None
        Largest pole modulus [rad/s].
    min_decay : float or None
        Smallest decay rate ``-Re p`` [rad/s].
    """

    min_damping: float | None = None
    max_frequency: float | None = None
    min_decay: float | None = None

    def __post_init__(self) -> None:
        z = self.min_damping
        if z is not None and not (0.0 < z < 1.0 and math.isfinite(z)):
            raise SpecError(f"min_damping must be in (0, 1), got {z!r}")
        for name in ("max_frequency", "min_decay"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise SpecError(f"{name} must be a positive finite number, got {v!r}")

    @property
    def empty(self) -> bool:
        return self.min_damping is None and self.max_frequency is None and self.min_decay is None

    def key(self) -> tuple[bool, bool, bool]:
        """Which parts are present (the structure of the LMIs)."""
        return (self.min_damping is not None, self.max_frequency is not None, self.min_decay is not None)


def damping_ratios(poles: np.ndarray) -> np.ndarray:
    """Damping ratio of each pole (1 for real stable poles, negative if unstable)."""
    p = np.asarray(poles, dtype=complex)
    w = np.abs(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(w > 0, -p.real / np.where(w > 0, w, 1.0), 1.0)
    return z


def in_region(poles: np.ndarray, region: PoleRegion, *, rtol: float = 1e-6) -> bool:
    """True when every pole lies in ``region`` (with a relative tolerance)."""
    p = np.asarray(poles, dtype=complex)
    if p.size == 0:
        return True
    w = np.abs(p)
    if region.min_damping is not None and np.any(damping_ratios(p) < region.min_damping * (1 - rtol)):
        return False
    if region.max_frequency is not None and np.any(w > region.max_frequency * (1 + rtol)):
        return False
    if region.min_decay is not None and np.any(-p.real < region.min_decay * (1 - rtol)):
        return False
    return True
