"""Four-block weights for the feedback of a two-degree-of-freedom loop.

With a reference prefilter taking care of the reference step, the feedback
controller is designed for what only feedback can do: reject load
disturbances, damp every closed-loop mode and stay robust at a bounded noise
gain.  The generalized plant is the mixed-sensitivity plant
(:func:`lpv_hinf.synthesis.genplant.mixed_sensitivity_plant`) with an
input-disturbance channel ``d`` at the plant input (the "four-block" problem,
the remedy the paper's eq. (22) needs: ``S G`` is in the criterion, so the
controller can neither cancel the plant's lightly damped poles nor hide them)::

    z = [ W_S e ; W_U u ],   w = [ n ; d ],   e = -(y + n),   y = G (u + W_d d)

    W_S = k_S w_0 / (s + eps w_0)      integral-like: penalizes the integrated error
    W_U = 1 / N                         N: the noise budget, ||C S|| ~ gamma N
    W_d = d_0 N                         scaling of the load channel

The load channel is scaled by the noise budget: ``d`` then has the unit of
the noise ``n`` (rad/s), and every channel of the criterion is
dimensionless.  With an absolute ``W_d`` (1 A per unit of ``d``) the load
channel's ``W_U T_i`` term alone puts the level at ``1/N`` or more, so on an
axis with a small budget the noise channel stops constraining anything and the
weights' balance depends on the axis's units (docs/two_dof.md, measured on
random axes).

``w_0`` is the frequency scale [rad/s].  The velocity loop passes the
noise-limited bandwidth ``N Kt / (J_m + J_l/K_r^2)``: the rigid-body crossover of a
proportional gain equal to the noise budget, the same in every unit of the
current (:func:`lpv_hinf.workflow.design.noise_limited_bandwidth`).  A unit
gain's crossover ``Kt / (J_m + J_l/K_r^2)`` is not: on random axes it lies 10 to
3600 rad/s, and where it is far above the loop's crossover the corner ``eps w_0``
comes up to a tenth of the crossover and no integral action is asked for.
The closed-loop damping is imposed by an LMI pole region
(:class:`lpv_hinf.synthesis.pole_region.PoleRegion`, Chilali-Gahinet): every
closed-loop pole, the link's resonance included, with damping ratio at least
``min_damping``.  The plant-zero-preserving idea of the paper stays in force:
no weight cancels the anti-resonance, and the pole region forbids the
controller from parking closed-loop poles on it (a pole-zero cancellation of a
lightly damped zero is a lightly damped closed-loop pole).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import control

from ..errors import WeightError
from .weights import WeightSet, check_weight

__all__ = ["FourBlockChoices", "four_block_weights"]


@dataclass(frozen=True)
class FourBlockChoices:
    """Free choices of the four-block weights (relative to ``w_0``).

    Attributes
    ----------
    load_gain : float
        ``k_S``: the weight on the integrated error; larger means stronger
        integral action (and a higher noise gain).  Chosen by the search of
        :mod:`lpv_hinf.workflow.feedback_search`.
    integrator_ratio : float
        ``eps``: the weight's pole at ``eps w_0`` (an integrator would make the
        LMIs singular; the controller's integrator is restored exactly by the
        simplification).
    disturbance_gain : float
        ``d_0``: the load channel's scale in units of the noise budget ``N``
        (``W_d = d_0 N``); the velocity search tries 1 and 0.5.
    min_damping : float
        Damping floor of the LMI pole region (all closed-loop poles of the
        generalized plant); the velocity search tries several
        (:data:`lpv_hinf.workflow.feedback_search.FEEDBACK_FAMILIES`).
    """

    load_gain: float = 1.0
    integrator_ratio: float = 1e-3
    disturbance_gain: float = 1.0
    min_damping: float = 0.35

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def four_block_weights(
    w0: float, noise_budget: float, choices: FourBlockChoices = FourBlockChoices()
) -> WeightSet:
    """The four-block weights of a velocity loop.

    Parameters
    ----------
    w0 : float
        Frequency scale [rad/s] of ``W_S`` (the velocity loop: the noise-limited bandwidth
        ``N Kt / (J_m + J_l/K_r^2)``; the position loop: a quarter of the velocity crossover).
    noise_budget : float
        ``N`` [A per rad/s]: the noise gain the loop may spend.
    choices : FourBlockChoices

    Raises
    ------
    WeightError
        On a non-positive or non-finite number.
    """
    c = choices
    for name, v in (
        ("w0", w0),
        ("noise_budget", noise_budget),
        ("load_gain", c.load_gain),
        ("integrator_ratio", c.integrator_ratio),
        ("disturbance_gain", c.disturbance_gain),
    ):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise WeightError(f"four-block weights: {name} must be a positive number, got {v!r}")
    if not 0 < c.min_damping < 1:
        raise WeightError(f"four-block weights: min_damping must lie in (0, 1), got {c.min_damping!r}")
    eps = c.integrator_ratio * w0
    WS = control.tf([c.load_gain * w0], [1.0, eps])
    WU = 1.0 / noise_budget
    Wd = control.tf([c.disturbance_gain * noise_budget], [1.0])
    check_weight(WS, "W_S (four-block)")
    # |S| <= |1/W_S| (up to gamma) at low frequency, capped at 1 above the corner
    S_t = control.tf([1.0, eps], [1.0, c.load_gain * w0])
    T_t = control.tf([1.0], [1.0])
    params = {
        "w0": w0,
        "noise_budget": noise_budget,
        "epsilon": eps,
        "choices": c.as_dict(),
    }
    return WeightSet("four-block", WS, None, WU, Wd, S_t, T_t, params)
