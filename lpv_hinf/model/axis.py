"""Two-mass flexible robot axis: physical parameters and their models.

The axis is a motor (inertia ``Jm``, viscous friction ``Bm``) driving a link
(inertia ``Jl``, friction ``Bl``) through a gearbox of ratio ``Kr`` and an elastic
transmission of stiffness ``K`` and damping ``beta``.  The motor torque is
``Kt * i`` with ``i`` the current command.  Only the motor is measured.

Conventions (see docs/conventions.md): SI units; motor-side angles and
velocities; ``Jl, K, beta, Bl`` are link-side quantities; the link velocity is
reported multiplied by ``Kr`` so that it is directly comparable with the motor
velocity.

The transfer functions are those of the paper's eq. (2) (torque -> motor
velocity) and eq. (3) (motor position -> link position).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import control
import numpy as np

from ..errors import ParameterError

__all__ = [
    "PHYSICAL_NAMES",
    "AxisParameters",
    "motor_tf",
    "link_tf",
    "axis_ss",
    "resonance",
    "anti_resonance",
]

#: Names of the physical parameters, in the order used in files and tables.
PHYSICAL_NAMES: tuple[str, ...] = (
    "motor_inertia",
    "link_inertia",
    "gear_ratio",
    "stiffness",
    "damping",
    "motor_friction",
    "link_friction",
    "torque_constant",
)

# Parameters that must be strictly positive; the others must be >= 0.
_POSITIVE = {"motor_inertia", "link_inertia", "gear_ratio", "stiffness", "torque_constant"}

_UNITS = {
    "motor_inertia": "kg m^2",
    "link_inertia": "kg m^2",
    "gear_ratio": "-",
    "stiffness": "N m/rad",
    "damping": "N m s/rad",
    "motor_friction": "N m s/rad",
    "link_friction": "N m s/rad",
    "torque_constant": "N m/A",
    "current_limit": "A",
}


@dataclass(frozen=True)
class AxisParameters:
    """Physical parameters of one motor-gearbox-link axis (SI units).

    Parameters
    ----------
    motor_inertia : float
        Motor-side inertia ``Jm`` [kg m^2], > 0.
    link_inertia : float
        Link-side inertia ``Jl`` [kg m^2], > 0.
    gear_ratio : float
        Gear ratio ``Kr`` (motor angle / link angle), > 0.
    stiffness : float
        Link-side transmission stiffness ``K`` [N m/rad], > 0.
    damping : float
        Link-side transmission damping ``beta`` [N m s/rad], >= 0.
    motor_friction : float
        Motor viscous friction ``Bm`` [N m s/rad], >= 0.
    link_friction : float
        Link viscous friction ``Bl`` [N m s/rad], >= 0.
    torque_constant : float
        Actuator gain ``Kt`` [N m/A] (current -> motor torque), > 0.
    current_limit : float or None
        Drive current limit [A] applied by the runtime scheduler; ``None`` means
        unlimited.

    Raises
    ------
    ParameterError
        If a value is not a finite real number or is non-physical; the message
        names the parameter.
    """

    motor_inertia: float
    link_inertia: float
    gear_ratio: float
    stiffness: float
    damping: float
    motor_friction: float
    link_friction: float
    torque_constant: float
    current_limit: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "current_limit" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ParameterError(f"{f.name} must be a real number [{_UNITS[f.name]}], got {value!r}")
            v = float(value)
            if not math.isfinite(v):
                raise ParameterError(f"{f.name} must be finite, got {v!r}")
            if (f.name in _POSITIVE or f.name == "current_limit") and v <= 0.0:
                raise ParameterError(f"{f.name} must be > 0 [{_UNITS[f.name]}], got {v!r}")
            if v < 0.0:
                raise ParameterError(f"{f.name} must be >= 0 [{_UNITS[f.name]}], got {v!r}")
            object.__setattr__(self, f.name, v)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, where: str = "axis") -> AxisParameters:
        """Build from a mapping of physical names, rejecting unknown or missing keys.

        Parameters
        ----------
        values : mapping
            ``{name: value}`` with the names of :data:`PHYSICAL_NAMES` (and
            optionally ``current_limit``).
        where : str
            Prefix used in error messages (e.g. the TOML table name).
        """
        known = set(PHYSICAL_NAMES) | {"current_limit"}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ParameterError(
                f"{where}: unknown parameter {unknown[0]!r} "
                f"(known: {', '.join(PHYSICAL_NAMES)}, current_limit)"
            )
        missing = [n for n in PHYSICAL_NAMES if n not in values]
        if missing:
            raise ParameterError(f"{where}: missing parameter {missing[0]!r}")
        try:
            return cls(**{k: values[k] for k in values})
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from None

    def as_dict(self, *, include_limits: bool = False) -> dict[str, float]:
        """Physical parameters as a plain ``{name: value}`` dict (file order)."""
        d = {k: v for k, v in asdict(self).items() if k in PHYSICAL_NAMES}
        if include_limits and self.current_limit is not None:
            d["current_limit"] = self.current_limit
        return d

    def with_(self, **changes: float) -> AxisParameters:
        """Copy with some parameters changed (validated again)."""
        return replace(self, **changes)


def motor_tf(axis: AxisParameters, *, include_actuator: bool = False) -> control.TransferFunction:
    """Motor torque -> motor velocity, the paper's eq. (2).

    Parameters
    ----------
    axis : AxisParameters
    include_actuator : bool
        If True, multiply by ``Kt`` so the input is the current command [A].

    Returns
    -------
    control.TransferFunction
        Third-order transfer function in rad/s per N m (or per A).
    """
    Jm, Jl, Kr = axis.motor_inertia, axis.link_inertia, axis.gear_ratio
    K, b, Bm, Bl = axis.stiffness, axis.damping, axis.motor_friction, axis.link_friction
    num = [1.0, (Bl + b) / Jl, K / Jl]
    den = [
        1.0,
        b / (Jm * Kr**2) + Bm / Jm + Bl / Jl + b / Jl,
        Bl * b / (Jm * Kr**2 * Jl) + K / (Jm * Kr**2) + Bl * Bm / (Jm * Jl) + Bm * b / (Jm * Jl) + K / Jl,
        Bl * K / (Jm * Jl * Kr**2) + Bm * K / (Jm * Jl),
    ]
    gain = (axis.torque_constant if include_actuator else 1.0) / Jm
    return control.tf(gain * np.asarray(num), np.asarray(den))


def link_tf(axis: AxisParameters) -> control.TransferFunction:
    """Motor position -> link position, the paper's eq. (3) (DC gain ``1/Kr``)."""
    Jl, Kr, K, b, Bl = (
        axis.link_inertia,
        axis.gear_ratio,
        axis.stiffness,
        axis.damping,
        axis.link_friction,
    )
    return control.tf([b / Kr, K / Kr], [Jl, Bl + b, K])


def axis_ss(axis: AxisParameters) -> control.StateSpace:
    """State-space model of the axis for the velocity loop.

    States ``x = [omega_m, omega_l, delta]`` with ``delta = theta_m/Kr - theta_l``
    the link-side spring deflection (no rigid-body position state).  Input: the
    current command ``i`` [A].  Outputs: ``[omega_m, Kr*omega_l]`` [rad/s], the
    motor velocity and the link velocity seen from the motor side.

    The motor-velocity channel equals ``Kt * motor_tf(axis)`` (eq. 2); the link
    channel equals ``Kt * motor_tf * s*Kr*link_tf / s`` (eq. 3 times eq. 2).

    >>> ax = AxisParameters(motor_inertia=4e-3, link_inertia=300.0, gear_ratio=120.0,
    ...                     stiffness=1.2e6, damping=400.0, motor_friction=5e-3,
    ...                     link_friction=3.0, torque_constant=0.8)
    >>> G = axis_ss(ax)
    >>> G.nstates, G.ninputs, G.noutputs
    (3, 1, 2)
    """
    Jm, Jl, Kr = axis.motor_inertia, axis.link_inertia, axis.gear_ratio
    K, b, Bm, Bl, Kt = (
        axis.stiffness,
        axis.damping,
        axis.motor_friction,
        axis.link_friction,
        axis.torque_constant,
    )
    # Spring torque on the link side: tau_s = K*delta + b*(omega_m/Kr - omega_l);
    # it acts on the motor through the gearbox as tau_s/Kr.
    A = np.array(
        [
            [-(Bm + b / Kr**2) / Jm, b / (Kr * Jm), -K / (Kr * Jm)],
            [b / (Kr * Jl), -(Bl + b) / Jl, K / Jl],
            [1.0 / Kr, -1.0, 0.0],
        ]
    )
    B = np.array([[Kt / Jm], [0.0], [0.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, Kr, 0.0]])
    D = np.zeros((2, 1))
    return control.ss(A, B, C, D, inputs=["current"], outputs=["motor_velocity", "link_velocity"])


def _mode(poly: np.ndarray) -> tuple[float, float]:
    """(natural frequency [rad/s], damping) of the complex pair of a polynomial."""
    roots = np.roots(poly)
    cplx = roots[np.abs(roots.imag) > 0]
    if cplx.size == 0:  # overdamped: report the slower-than-rigid pair as real roots
        r = np.sort(np.abs(roots))[-2:]
        wn = float(np.sqrt(r[0] * r[1]))
        return wn, float((r[0] + r[1]) / (2 * wn))
    r = cplx[0]
    wn = float(abs(r))
    return wn, float(-r.real / wn)


def anti_resonance(axis: AxisParameters) -> tuple[float, float]:
    """Anti-resonance of the motor transfer function (its zeros), as (rad/s, damping).

    For the paper's axis about 39.6 rad/s (6.3 Hz) with damping about 0.017.
    """
    Jl, K, b, Bl = axis.link_inertia, axis.stiffness, axis.damping, axis.link_friction
    return _mode(np.array([1.0, (Bl + b) / Jl, K / Jl]))


def resonance(axis: AxisParameters) -> tuple[float, float]:
    """Resonance of the motor transfer function (its complex poles), as (rad/s, damping)."""
    den = np.asarray(motor_tf(axis).den[0][0], dtype=float)
    return _mode(den)
