"""Discretization of controllers and second-order sections (scipy's ``sos`` layout).

* :func:`discretize` - Tustin (bilinear) transform prewarped at the loop
  crossover, which maps the continuous frequency response exactly at that
  frequency and so keeps the phase margin there (the paper's Sec. 3 rule).
* :func:`to_sos` - a fixed number of biquads in scipy's convention (each row
  ``b0 b1 b2 1 a1 a2``, overall gain in the first section), with sections
  ordered by a rule that does not jump when the poles move a little: by the
  equivalent continuous natural frequency of each section's poles, slowest
  first, and padded with identity sections.  The same number and order of
  sections at every grid point is what makes coefficient interpolation
  meaningful (docs/schedule_table.md).
* :func:`sos_stable` - the biquad stability triangle ``|a2| < 1``,
  ``|a1| < 1 + a2``.
* :func:`prefilter_sections` - the sections of a reference prefilter as the
  schedule table stores them: each with unit DC gain (so that interpolating
  them keeps ``F(1) = 1``), padded with identity sections.

Default sample time: 0.5 ms (:data:`DEFAULT_SAMPLE_TIME`).
"""

from __future__ import annotations

import math

import control
import numpy as np
import scipy.signal as sig

from ..errors import LpvHinfError
from ..lti.pole_zero import sections_ss
from ..roots import assign_zeros, discrete_modulus, sections

__all__ = [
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
]

DEFAULT_SAMPLE_TIME = 5e-4
IDENTITY_SECTION = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])


def discretize_zpk(
    z: np.ndarray, p: np.ndarray, k: float, Ts: float, *, prewarp: float | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Tustin map of a continuous zero-pole-gain model, root by root.

    ``s = (2/T') (z - 1)/(z + 1)`` with ``T' = 2 tan(w_p Ts / 2) / w_p`` when
    prewarped at ``w_p`` (``T' = Ts`` otherwise).  Each root ``a`` maps to
    ``(1 + a T'/2) / (1 - a T'/2)``; zeros at infinity map to ``z = -1``.  No
    polynomial is formed, so slow and lightly damped roots (and the
    integrator, ``s = 0 -> z = 1``) are mapped exactly.
    """
    if not (math.isfinite(Ts) and Ts > 0):
        raise LpvHinfError(f"sample_time must be a positive number of seconds, got {Ts!r}")
    if prewarp is not None and not (0 < prewarp < math.pi / Ts):
        raise LpvHinfError(
            f"prewarp frequency {prewarp:.4g} rad/s must be in (0, pi/Ts = {math.pi / Ts:.4g})"
        )
    T = Ts if prewarp is None else 2.0 * math.tan(prewarp * Ts / 2.0) / prewarp
    c = 2.0 / T
    z = np.asarray(z, dtype=complex)
    p = np.asarray(p, dtype=complex)
    if z.size > p.size:
        raise LpvHinfError("cannot discretize an improper controller")
    zd = (c + z) / (c - z)
    pd = (c + p) / (c - p)
    zd = np.concatenate([zd, -np.ones(p.size - z.size)])
    kd = k * np.real(np.prod(c - z) / np.prod(c - p)) if (z.size or p.size) else k
    return zd, pd, float(kd)


def discretize(K: control.LTI, Ts: float, *, prewarp: float | None = None) -> np.ndarray:
    """Tustin discretization of ``K`` at ``Ts`` prewarped at ``prewarp``, as second-order sections.

    Returns the sos array (see :func:`to_sos`); use :func:`sos_ss` to get a
    state-space model for analysis.

    A PI ``(s + 10)/s`` at 1 kHz: one section, its integrator exactly at ``z = 1``.

    >>> import control
    >>> discretize(control.tf([1, 10], [1, 0]), 1e-3).round(6).tolist()
    [[1.005, -0.995, 0.0, 1.0, -1.0, 0.0]]
    """
    from ..lti.pole_zero import zpk

    z, p, k = zpk(K)
    zd, pd, kd = discretize_zpk(z, p, k, Ts, prewarp=prewarp)
    return zpk_to_sos(zd, pd, kd, Ts)


def _section_key(poles: np.ndarray, Ts: float) -> float:
    s = np.log(np.where(np.abs(poles) > 0, poles, 1e-300).astype(complex)) / Ts
    return float(np.min(np.abs(s))) if s.size else math.inf


def zpk_to_sos(
    z: np.ndarray, p: np.ndarray, k: float, Ts: float, *, n_sections: int | None = None
) -> np.ndarray:
    """Second-order sections of a discrete zero-pole-gain model.

    One rule for every point of a schedule (:mod:`lpv_hinf.roots`): conjugate pole
    pairs form a section, real poles are paired with their neighbour in
    equivalent continuous frequency ``|ln z| / Ts``, zero groups go to the pole
    section nearest in that frequency, sections are ordered slowest first, each
    numerator is monic in its leading root factor, the gain is folded into the
    first section, and identity sections pad the result to ``n_sections``.

    Returns
    -------
    ndarray (n_sections, 6)
        scipy ``sos`` layout ``b0 b1 b2 1 a1 a2``.
    """
    z = np.asarray(z, dtype=complex)
    p = np.asarray(p, dtype=complex)
    if z.size > p.size:
        raise LpvHinfError("controller is improper; cannot form second-order sections")
    if p.size == 0:
        out = IDENTITY_SECTION[None, :].copy()
        out[0, 0] = k
    else:
        key = discrete_modulus(Ts)
        psec = sections(p, key=key)
        try:
            zsec = assign_zeros(sections(z, key=key), psec, key=key)
        except ValueError:
            raise LpvHinfError("cannot pair the controller's zeros with its poles") from None
        rows = []
        for pg, zg in zip(psec, zsec):
            # prod(z - zeros) / prod(z - poles) in powers of z^-1: the numerator is shifted
            # right by the excess of poles over zeros; both padded to three coefficients
            a = np.real(np.poly(pg))
            b = np.real(np.poly(zg)) if zg.size else np.array([1.0])
            b = np.concatenate([np.zeros(pg.size - zg.size), b])
            rows.append(np.concatenate([b, np.zeros(3 - b.size), a, np.zeros(3 - a.size)]))
        out = np.array(rows)
        out[0, :3] *= k
    if n_sections is not None:
        if out.shape[0] > n_sections:
            raise LpvHinfError(f"controller needs {out.shape[0]} sections, only {n_sections} allowed")
        pad = np.repeat(IDENTITY_SECTION[None, :], n_sections - out.shape[0], axis=0)
        out = np.vstack([out, pad])
    return out


def to_sos(Kd: control.LTI, *, n_sections: int | None = None) -> np.ndarray:
    """Second-order sections of a discrete SISO controller given as an LTI object."""
    Kt = control.ss(Kd)
    if not Kt.isdtime(strict=True):
        raise LpvHinfError("to_sos needs a discrete-time controller")
    z = Kt.zeros()
    p = Kt.poles()
    # gain: match the value at a point away from the roots
    x = complex(0.3, 0.7)
    val = complex(np.asarray(Kt(x)).reshape(()))
    ratio = np.prod(x - z) / np.prod(x - p)
    k = float(np.real(val / ratio))
    return zpk_to_sos(z, p, k, float(Kt.dt), n_sections=n_sections)


def sos_ss(sos: np.ndarray, Ts: float) -> control.StateSpace:
    """State-space model of an sos cascade (one section after the other), exact in the roots.

    The matrices are those of ``control.series`` of ``control.ss(control.tf(section))``
    over the sections, bit for bit (:func:`lpv_hinf.lti.pole_zero.sections_ss`; a
    fraction of the time: verification builds two controllers at each of hundreds
    of mesh points).
    """
    rows = np.asarray(sos, float)
    if rows.shape[0] == 0:
        raise LpvHinfError("sos_ss: the sos array has no section")
    return sections_ss([(r[:3], r[3:]) for r in rows], Ts)


def sos_to_tf(sos: np.ndarray, Ts: float) -> control.TransferFunction:
    """The discrete transfer function of an sos array."""
    b, a = sig.sos2tf(np.asarray(sos, float))
    return control.tf(b, a, Ts)


def sos_stable(sos: np.ndarray, *, allow_integrator: bool = True, tol: float = 1e-12) -> bool:
    """Biquad stability triangle for every section (an integrator pole z = 1 allowed if asked)."""
    a1 = np.asarray(sos)[..., 4]
    a2 = np.asarray(sos)[..., 5]
    strict = (np.abs(a2) < 1) & (np.abs(a1) < 1 + a2)
    if not allow_integrator:
        return bool(np.all(strict))
    # a pole at z = 1: 1 + a1 + a2 == 0; allow it when the other pole is inside
    at_one = np.abs(1 + a1 + a2) <= tol * (1 + np.abs(a1) + np.abs(a2))
    other = a2  # product of the roots of z^2 + a1 z + a2 is a2, so the other root is a2
    ok_one = at_one & (np.abs(other) < 1)
    return bool(np.all(strict | ok_one))


def sos_response(sos: np.ndarray, Ts: float, w: np.ndarray) -> np.ndarray:
    """Frequency response of an sos array at ``w`` [rad/s]."""
    _, h = sig.sosfreqz(np.asarray(sos, float), worN=np.asarray(w) * Ts)
    return h


def prefilter_sections(
    sos: np.ndarray, *, n_sections: int | None = None, dc_tolerance: float = 1e-6
) -> np.ndarray:
    """The sections of a discrete reference prefilter ``F``, each scaled to unit DC gain.

    ``F`` must be stable (no pole on or outside the unit circle) with
    ``F(1) = 1``.  Section ``k`` has the DC gain ``g_k = sum(b_k) / sum(a_k)``
    (finite, since its poles are inside the unit circle, and non-zero, since the
    product of the ``g_k`` is ``F(1) = 1``); its numerator is divided by ``g_k``.
    The product of the ``1 / g_k`` is ``1 / F(1)``, so the transfer function is
    ``F / F(1)``: the same filter, with the rounding of ``F(1)`` removed.  A
    convex combination of unit-DC sections has unit DC gain again, which is why
    the schedule table stores prefilters this way.

    Parameters
    ----------
    sos : ndarray (n, 6)
        scipy ``sos`` layout; ``a0`` is normalised to 1.
    n_sections : int, optional
        Pad with identity sections ``[1, 0, 0, 1, 0, 0]`` to this count.
    dc_tolerance : float
        Largest accepted ``|F(1) - 1|``.

    Raises
    ------
    LpvHinfError
        When ``F`` is not stable, ``|F(1) - 1|`` exceeds ``dc_tolerance``, or it
        needs more than ``n_sections`` sections.
    """
    out = np.array(sos, dtype=float, ndmin=2)
    if out.ndim != 2 or out.shape[1] != 6 or out.shape[0] < 1:
        raise LpvHinfError(f"prefilter sections must have shape (n, 6), got {np.shape(sos)}")
    if not np.all(np.isfinite(out)) or np.any(out[:, 3] == 0):
        raise LpvHinfError("prefilter sections must be finite with a0 != 0")
    out = out / out[:, 3:4]
    if not sos_stable(out, allow_integrator=False):
        raise LpvHinfError("the prefilter is not stable (a pole on or outside the unit circle)")
    g = out[:, :3].sum(axis=1) / out[:, 3:].sum(axis=1)
    dc = float(np.prod(g))
    if not abs(dc - 1.0) <= dc_tolerance:
        raise LpvHinfError(f"the prefilter's DC gain F(1) = {dc:.12g} must be 1 (a prefilter has F(0) = 1)")
    out[:, :3] /= g[:, None]
    if n_sections is not None:
        if out.shape[0] > n_sections:
            raise LpvHinfError(f"the prefilter needs {out.shape[0]} sections, only {n_sections} allowed")
        out = np.vstack([out, np.repeat(IDENTITY_SECTION[None, :], n_sections - out.shape[0], axis=0)])
    return out
