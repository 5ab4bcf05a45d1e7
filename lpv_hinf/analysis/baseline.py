"""The PI baseline: the controller most users would otherwise pick.

A PI velocity controller ``C(s) = kp (1 + ki / s)`` (``kp`` in A s/rad, ``ki``
in rad/s) and a proportional position controller ``kp_pos`` (1/s), each tuned
by numerical optimization (Nelder-Mead on the logarithms of the gains) for the
*same reference targets* as the H-infinity design: the integral of
time-weighted absolute link error of the reference step, with penalties for
motor or link overshoot above the spec and for closed-loop damping below
``zeta_floor``.  Load rejection is deliberately not part of the objective:
that is what a user tuning a PI for the reference step gets, and the honest
yardstick for the H-infinity design's load-disturbance rejection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize

from ..model.axis import AxisParameters
from ..synthesis.specs import TimeSpecs
from .loops import position_loop, velocity_loop
from .metrics import simulate, step_metrics, zeta_min

__all__ = ["PIBaseline", "pi_controller", "tune_pi", "tune_position_p"]


@dataclass(frozen=True)
class PIBaseline:
    kp: float
    ki: float
    kp_position: float
    cost: float

    @property
    def velocity(self) -> control.TransferFunction:
        return pi_controller(self.kp, self.ki)

    @property
    def position(self) -> control.TransferFunction:
        return control.tf([self.kp_position], [1.0])


def pi_controller(kp: float, ki: float) -> control.TransferFunction:
    """``kp (1 + ki/s) = kp (s + ki) / s``."""
    return control.tf([kp, kp * ki], [1.0, 0.0])


def _reference_cost(loop, ref: str, link: str, specs: TimeSpecs, zeta_floor: float, t_end: float) -> float:
    if np.max(np.linalg.eigvals(np.asarray(loop.sys.A)).real) >= 0:
        return 1e6
    t, y = simulate(loop.sys, 0, t_end, dt=5e-4)
    yl = y[loop.index(link)]
    ym = y[loop.index(ref)]
    h = t[1] - t[0]
    itae = float(np.sum(t * np.abs(1.0 - yl)) * h)
    mm = step_metrics(t, ym)
    ml = step_metrics(t, yl)
    z, _ = zeta_min(loop.sys)
    pen = 10.0 * max(0.0, ml.overshoot - specs.overshoot) + 10.0 * max(0.0, mm.overshoot - specs.overshoot)
    pen += 1.0 * max(0.0, zeta_floor - z)
    return itae / t_end + pen


def tune_pi(
    axis: AxisParameters,
    specs: TimeSpecs,
    *,
    zeta_floor: float = 0.3,
    x0: tuple[float, float] | None = None,
) -> tuple[float, float, float]:
    """Tune ``(kp, ki)`` of the velocity PI for the reference step.

    The start point puts the rigid-body crossover ``kp Kt / (Jm + Jl/Kr^2)`` at
    the target bandwidth ``2.2 / rise_time`` and the PI zero a decade below it.

    Returns
    -------
    kp, ki, cost
    """
    J = axis.motor_inertia + axis.link_inertia / axis.gear_ratio**2
    wb = 2.2 / specs.rise_time
    if x0 is None:
        x0 = (wb * J / axis.torque_constant, wb / 10.0)
    t_end = max(1.0, 8.0 * specs.settling_time)

    def f(x: np.ndarray) -> float:
        kp, ki = np.exp(x)
        return _reference_cost(
            velocity_loop(axis, pi_controller(kp, ki)),
            "motor_velocity",
            "link_velocity",
            specs,
            zeta_floor,
            t_end,
        )

    res = minimize(
        f, np.log(x0), method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 400}
    )
    kp, ki = np.exp(res.x)
    return float(kp), float(ki), float(res.fun)


def tune_position_p(
    axis: AxisParameters, Cv: control.LTI, specs: TimeSpecs, *, zeta_floor: float = 0.3
) -> tuple[float, float]:
    """Tune the proportional position gain around a closed velocity loop (1-D search)."""
    t_end = max(1.5, 20.0 * specs.settling_time)

    def f(x: np.ndarray) -> float:
        k = float(np.exp(x[0]))
        return _reference_cost(
            position_loop(axis, Cv, control.tf([k], [1.0])),
            "motor_position",
            "link_position",
            specs,
            zeta_floor,
            t_end,
        )

    k0 = 1.0 / (3.0 * specs.rise_time)
    res = minimize(
        f, [math.log(k0)], method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 200}
    )
    return float(np.exp(res.x[0])), float(res.fun)
