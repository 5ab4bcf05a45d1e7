"""Seeded random physical axes for benchmarks: plausible robot drives of any kind.

An axis is drawn through the figures a control engineer reads off it, not
through its raw parameters, so that the population covers the cases that
matter for control (docs/benchmarks.md, "Random axes"):

* the anti-resonance ``f_ar`` [Hz], the frequency of the motor transfer
  function's lightly damped zeros, ``sqrt(K / J_l) / (2 pi)``: log-uniform in
  ``f_ar_range`` (default 3-30 Hz);
* the link-to-motor inertia ratio ``r = J_l / (K_r^2 J_m)``: log-uniform in
  ``ratio_range`` (default 0.3-10).  Without friction the resonance (the complex
  poles) sits at ``f_ar sqrt(1 + r)``: a small ratio puts resonance and
  anti-resonance close together;
* the damping ratio of the anti-resonance ``zeta_ar = (beta + B_l) / (2 sqrt(K J_l))``
  (exact: the damping of the zeros of eq. 2), drawn log-uniform so that both
  ``zeta_ar`` and the damping ratio of the resonance (the complex poles of eq. 2,
  ``~ zeta_ar sqrt(1 + r)`` from the shaft plus the motor friction's share) lie in
  ``damping_range`` (default 0.005-0.1); the draw is repeated (same generator)
  until the exact pole damping is inside the range;
* gear ratio ``K_r`` log-uniform in 30-250, motor inertia ``J_m`` in
  2e-4-2e-2 kg m^2 (servo motors from wrist to base axes), torque constant
  ``K_t`` in 0.2-2 N m/A;
* frictions from mechanical time constants: ``B_m = J_m / tau_m`` with
  ``tau_m`` in 0.3-3 s (the paper axis: 0.97 s), ``B_l = J_l / tau_l`` with
  ``tau_l`` in 30-300 s (paper axis: 197 s), the link friction taking at most
  half of the anti-resonance damping (the rest is the shaft damping ``beta``).

Everything else follows: ``J_l = r K_r^2 J_m``, ``K = J_l (2 pi f_ar)^2``,
``beta = 2 zeta_ar sqrt(K J_l) - B_l``.  The functions are pure: the same seed
gives the same axes on every machine (numpy's PCG64 generator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .axis import AxisParameters, motor_tf

__all__ = ["RandomAxisRanges", "draw_random_axis", "random_axes", "axis_figures"]


@dataclass(frozen=True)
class RandomAxisRanges:
    """Ranges (low, high) of the drawn figures; every draw is log-uniform."""

    f_ar: tuple[float, float] = (3.0, 30.0)  # Hz
    ratio: tuple[float, float] = (0.3, 10.0)  # J_l / (K_r^2 J_m)
    damping: tuple[float, float] = (0.005, 0.1)  # anti-resonance and resonance damping ratios
    gear_ratio: tuple[float, float] = (30.0, 250.0)
    motor_inertia: tuple[float, float] = (2e-4, 2e-2)  # kg m^2
    torque_constant: tuple[float, float] = (0.2, 2.0)  # N m / A
    motor_time_constant: tuple[float, float] = (0.3, 3.0)  # s, J_m / B_m
    link_time_constant: tuple[float, float] = (30.0, 300.0)  # s, J_l / B_l

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ParameterError(f"random axis range {name} must satisfy 0 < low <= high, got {(lo, hi)}")


def _log_uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def axis_figures(axis: AxisParameters) -> dict[str, float]:
    """The figures of :func:`random_axis` measured on an axis, from its motor transfer function (eq. 2).

    Returns
    -------
    dict
        ``f_ar`` and ``f_r`` [Hz] (anti-resonance: the complex zeros; resonance: the
        complex poles), ``zeta_ar`` and ``zeta_r`` (their damping ratios), and
        ``ratio`` ``J_l / (K_r^2 J_m)`` (from the parameters).
    """
    G = motor_tf(axis)
    z = np.roots(np.asarray(G.num[0][0], float))
    p = np.roots(np.asarray(G.den[0][0], float))
    zc = z[np.argmax(np.abs(z.imag))]
    pc = p[np.argmax(np.abs(p.imag))]
    return {
        "f_ar": float(abs(zc) / (2 * math.pi)),
        "zeta_ar": float(-zc.real / abs(zc)),
        "f_r": float(abs(pc) / (2 * math.pi)),
        "zeta_r": float(-pc.real / abs(pc)),
        "ratio": axis.link_inertia / (axis.gear_ratio**2 * axis.motor_inertia),
    }


def draw_random_axis(
    seed: int | np.random.Generator, ranges: RandomAxisRanges = RandomAxisRanges(), *, max_draws: int = 100
) -> AxisParameters:
    """One random physical axis (module docstring: what is drawn and how).

    Parameters
    ----------
    seed : int or numpy.random.Generator
        An integer seed (a fresh PCG64 generator) or a generator to draw from.
    ranges : RandomAxisRanges
    max_draws : int
        Draws of the damping before giving up (the default ranges need one or two).

    Returns
    -------
    AxisParameters
        Without a current limit.

    Raises
    ------
    ParameterError
        When the ranges admit no axis (e.g. a damping range that the resonance
        cannot reach at the drawn inertia ratio).

    Examples
    --------
    >>> from lpv_hinf.model.random_axis import axis_figures, draw_random_axis
    >>> f = axis_figures(draw_random_axis(1))
    >>> 3.0 <= f["f_ar"] <= 30.0 and 0.3 <= f["ratio"] <= 10.0
    True
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
    f_ar = _log_uniform(rng, ranges.f_ar)
    r = _log_uniform(rng, ranges.ratio)
    kr = _log_uniform(rng, ranges.gear_ratio)
    jm = _log_uniform(rng, ranges.motor_inertia)
    kt = _log_uniform(rng, ranges.torque_constant)
    jl = r * kr**2 * jm
    k = jl * (2 * math.pi * f_ar) ** 2
    bm = jm / _log_uniform(rng, ranges.motor_time_constant)
    bl_free = jl / _log_uniform(rng, ranges.link_time_constant)
    lo, hi = ranges.damping
    # the shaft damps the resonance about sqrt(1 + r) times more than the anti-resonance
    hi_ar = min(hi, hi / math.sqrt(1.0 + r))
    if hi_ar < lo:
        raise ParameterError(
            f"random axis: no anti-resonance damping in {ranges.damping} keeps the resonance damping "
            f"below {hi} at inertia ratio {r:.3g}"
        )
    for _ in range(max_draws):
        zeta_ar = _log_uniform(rng, (lo, hi_ar))
        total = 2.0 * zeta_ar * math.sqrt(k * jl)  # beta + B_l
        bl = min(bl_free, 0.5 * total)
        axis = AxisParameters(
            motor_inertia=jm,
            link_inertia=jl,
            gear_ratio=kr,
            stiffness=k,
            damping=total - bl,
            motor_friction=bm,
            link_friction=bl,
            torque_constant=kt,
        )
        zr = axis_figures(axis)["zeta_r"]
        if lo <= zr <= hi:
            return axis
    raise ParameterError(
        f"random axis: no resonance damping in {ranges.damping} after {max_draws} draws "
        f"(inertia ratio {r:.3g}, f_ar {f_ar:.3g} Hz)"
    )


def random_axes(n: int, seed: int = 0, ranges: RandomAxisRanges = RandomAxisRanges()) -> list[AxisParameters]:
    """``n`` random axes from one seed; axis ``i`` depends only on ``(seed, i)``.

    Each axis has its own generator (``numpy.random.SeedSequence(seed).spawn``), so
    the first ten axes of a run of 100 are the ten axes of a run of 10.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ParameterError(f"random_axes: n must be a non-negative integer, got {n!r}")
    children = np.random.SeedSequence(int(seed)).spawn(n)
    return [draw_random_axis(np.random.default_rng(c), ranges) for c in children]
