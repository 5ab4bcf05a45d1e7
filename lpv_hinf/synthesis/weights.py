"""H-infinity weighting functions built from time-domain specifications.

Two families, both derived from :class:`~lpv_hinf.synthesis.specs.TimeSpecs`
and the plant rather than by trial and error:

* :func:`standard_weights` - the usual mixed-sensitivity pair of the paper's
  eq. (4)-(11): a Butterworth-shaped ``W_S`` whose corner follows from eq. (8),
  the low-frequency pole ``lambda`` of eq. (10) in place of the integrator,
  and the constant ``W_T`` of eq. (11).
* :func:`zero_preserving_weights` - the plant-zero-preserving pair of eq.
  (15)-(21): the target ``T*`` carries the plant numerator, ``S* = 1 - T*``,
  ``W_S* = s / (s + lambda) / S*`` and ``W_T* = 1 / T*``.  Two documented
  extensions (both optional; :func:`paper_zero_preserving_choices` switches
  them off) fix the weakness measured on the paper's own design (docs/weights.md,
  "Two findings"): an input-disturbance channel with a high-pass weight (the
  four-block problem; it makes the plant's resonance and its slow
  rigid-body pole visible, so the controller can no longer cancel them), and
  a slow pole-zero pair ("dipole") in ``T*`` that raises the low-frequency
  loop gain for load rejection while keeping the reference step within its
  overshoot and settling bands.

Every weight is checked stable, proper and minimum phase (:func:`check_weight`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import control
import numpy as np

from ..errors import WeightError
from ..lti.norms import hinf_norm
from ..roots import assign_zeros, sections
from .genplant import GeneralizedPlant, mixed_sensitivity_plant
from .specs import TimeSpecs, second_order_step_times, second_order_target

__all__ = [
    "WeightSet",
    "minimum_phase",
    "zpk_ss",
    "StandardChoices",
    "ZeroPreservingChoices",
    "SCHEDULE_CHOICES",
    "paper_zero_preserving_choices",
    "standard_weights",
    "zero_preserving_weights",
    "check_weight",
]


def _tf(num: Any, den: Any) -> control.TransferFunction:
    return control.tf(np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float)))


def _trim(p: np.ndarray, rel: float = 1e-12) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, float))
    nz = np.nonzero(np.abs(p) > rel * np.max(np.abs(p), initial=0.0))[0]
    return p[nz[0] :] if nz.size else np.zeros(1)


def minimum_phase(poly: np.ndarray) -> tuple[np.ndarray, int]:
    """Mirror the right-half-plane roots of a polynomial into the left half-plane.

    ``|p(jw)|`` is unchanged (the removed factor is all-pass), and a weight
    enters the H-infinity norm only through its magnitude, so a target whose
    numerator has right-half-plane roots still gives a valid, stable,
    minimum-phase weight.  Returns the new polynomial and how many roots moved.
    """
    p = _trim(poly)
    if p.size <= 1:
        return p, 0
    r = np.roots(p)
    bad = r.real > 0
    if not np.any(bad):
        return p, 0
    r = np.where(bad, -r.real + 1j * r.imag, r)
    return p[0] * np.real(np.poly(r)), int(np.sum(bad))


def check_weight(
    W: control.TransferFunction | float | None, name: str, *, allow_improper: bool = False
) -> None:
    """Raise :class:`WeightError` unless ``W`` is stable, proper and minimum phase.

    A pole or zero is accepted on the stable side only (``Re < 0``); the
    message names the weight and the offending roots.
    """
    if W is None or isinstance(W, (int, float)):
        if W is not None and (not math.isfinite(W) or W <= 0):
            raise WeightError(f"{name} must be a positive finite gain, got {W!r}")
        return
    W = control.tf(W)
    num = _trim(W.num[0][0])
    den = _trim(W.den[0][0])
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise WeightError(f"{name} has non-finite coefficients")
    if len(num) > len(den) and not allow_improper:
        raise WeightError(
            f"{name} is improper (numerator degree {len(num) - 1} > denominator degree {len(den) - 1})"
        )
    p = np.roots(den)
    z = np.roots(num)
    if np.any(p.real >= 0):
        raise WeightError(f"{name} is unstable: poles {np.round(p[p.real >= 0], 6).tolist()}")
    if np.any(z.real >= 0):
        raise WeightError(f"{name} is not minimum phase: zeros {np.round(z[z.real >= 0], 6).tolist()}")


@dataclass(frozen=True)
class WeightSet:
    """A complete set of weights for one loop.

    Attributes
    ----------
    family : str
        ``"standard"`` or ``"zero-preserving"``.
    WS, WT : TransferFunction
        Weights on the error ``e`` and on the output ``y`` (the realizable
        versions used in the generalized plant).
    WU : float or TransferFunction or None
        Control weight.
    Wd : TransferFunction or None
        Input-disturbance weight (four-block problem), or None.
    S_target, T_target : TransferFunction
        The sensitivity and complementary sensitivity the weights mirror (for
        figures: ``|S| <= |1/WS|`` and ``|T| <= |1/WT|``).
    params : dict
        Every number used to build them (goes into design.json).
    """

    family: str
    WS: control.TransferFunction
    WT: control.TransferFunction | None
    WU: float | control.TransferFunction | None
    Wd: control.TransferFunction | None
    S_target: control.TransferFunction
    T_target: control.TransferFunction
    params: dict[str, Any] = field(default_factory=dict)

    def generalized_plant(self, G: control.LTI) -> GeneralizedPlant:
        """The generalized plant of these weights around the SISO plant ``G``."""
        return mixed_sensitivity_plant(G, self.WS, self.WT, self.WU, self.Wd)


# ---------------------------------------------------------------------------
# Standard weights, eq. (4)-(11)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class StandardChoices:
    """Free choices of the standard weights (defaults documented in docs/weights.md).

    ``lambda_ratio``: the low-frequency pole of eq. (10) as a fraction of the
    target natural frequency; ``order`` is ``nu + p`` of eq. (10).
    """

    lambda_ratio: float = 1e-3
    order: int = 1


def standard_weights(specs: TimeSpecs, *, choices: StandardChoices = StandardChoices()) -> WeightSet:
    """Standard mixed-sensitivity weights, eq. (4)-(11), from time specs.

    The second-order target of eq. (16)-(17) (``omega_n``, ``zeta`` from the
    specs) fixes the free parameters:

    * ``a = 2 zeta / omega_n`` so that ``W_S^-1 ~ a s`` matches the target ``S``
      at low frequency (eq. 5);
    * ``S_p0 = ||S_target||_inf`` and ``T_p0 = ||T_target||_inf`` (eq. 6, 9);
    * ``omega_1 = omega_2 = S_p0 / a``, the corner where ``a s`` reaches
      ``S_p0``, which satisfies eq. (7)-(8) identically;
    * ``lambda = lambda_ratio * omega_n`` replaces the pole at the origin (eq. 10).

    Returns
    -------
    WeightSet
        ``WS = W_S,supp`` (eq. 10) and ``WT = W_T,supp = 1/T_p0`` (eq. 11).
    """
    wn, zeta = second_order_target(specs)
    T_t = _tf([wn**2], [1, 2 * zeta * wn, wn**2])
    S_t = _tf([1, 2 * zeta * wn, 0], [1, 2 * zeta * wn, wn**2])
    Sp0 = hinf_norm(control.ss(S_t))[0]
    Tp0 = max(1.0, hinf_norm(control.ss(T_t))[0])
    a = 2 * zeta / wn
    w2 = Sp0 / a
    w1 = w2
    lam = choices.lambda_ratio * wn
    if lam <= 0 or not math.isfinite(lam):
        raise WeightError(f"lambda must be a positive frequency, got {lam!r}")
    k = choices.order
    # W_S = (1 + 1.414 s/w2 + s^2/w2^2) / (a s (1 + s/w1)); times s^k/(s+lam)^k
    num = np.array([1 / w2**2, math.sqrt(2) / w2, 1.0])
    den = np.polymul([a / w1, a], [1.0])  # a (1 + s/w1), the s is cancelled by s^k
    sk1 = np.array([1.0, 0.0]) if k > 1 else np.array([1.0])
    for _ in range(k - 2):
        sk1 = np.polymul(sk1, [1.0, 0.0])
    num = np.polymul(num, sk1)
    for _ in range(k):
        den = np.polymul(den, [1.0, lam])
    WS = _tf(num, den)
    WT = _tf([1.0 / Tp0], [1.0])
    check_weight(WS, "W_S (standard)")
    check_weight(WT, "W_T (standard)")
    params = {
        "omega_n": wn,
        "zeta": zeta,
        "a": a,
        "omega_1": w1,
        "omega_2": w2,
        "S_p0": Sp0,
        "T_p0": Tp0,
        "lambda": lam,
        "order": k,
        "specs": specs.as_dict(),
    }
    return WeightSet("standard", WS, WT, None, None, S_t, T_t, params)


# ---------------------------------------------------------------------------
# Plant-zero-preserving weights, eq. (15)-(21)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class ZeroPreservingChoices:
    """Free choices of the zero-preserving weights, relative to the dominant pole.

    Attributes
    ----------
    dominant_damping : float
        Damping of the imposed dominant pair ``s^2 + f3 s + f4`` (paper: 0.99).
    extra_pole_ratio : float
        ``beta = gamma = extra_pole_ratio * omega_d``, the two further real poles.
    proper_ratio, proper_damping : float
        The high-frequency pair ``s^2 + f1 s + f2`` that makes ``T*`` proper sits at
        ``proper_ratio * beta`` with this damping.
    lambda_ratio : float
        ``lambda = lambda_ratio * omega_d`` (eq. 20).
    dipole_zero_ratio : float or None
        Slow zero of ``T*`` at ``dipole_zero_ratio * omega_d`` with a pole
        ``dipole_spread`` above it; None omits the dipole (paper).
    dipole_spread : float
    disturbance_gain : float or None
        Gain of the input-disturbance weight (four-block problem); None omits
        the channel (paper).
    disturbance_corner_ratio : float
        Corner of the high-pass disturbance weight ``rho s / (s + omega_l)``,
        ``omega_l = disturbance_corner_ratio * omega_d``.
    control_weight : float or None
        Constant control weight (regularizes the problem; None: none).
    dominant_frequency_ratio : float or None
        ``omega_d`` as a multiple of the plant's anti-resonance; None derives
        ``omega_d`` from the rise-time spec at ``dominant_damping``.
    preserve_damping : float
        Plant zeros with a damping ratio below this are carried by ``T*``
        (the lightly damped ones, which a controller must not cancel); the
        others may be cancelled harmlessly.  For the two-mass velocity plant
        this is its whole numerator, as in eq. (15); for the position plant it
        keeps the anti-resonance and drops the velocity controller's
        well-damped zeros.  When no zero is that lightly damped, the least
        damped pair is carried (docs/weights.md, "Any axis").

    The defaults are the result of the spec-driven tuning on the paper axis
    (docs/weights.md; reproduced by ``lpv_hinf.workflow.tuning``).
    """

    dominant_damping: float = 0.99
    extra_pole_ratio: float = 8.13
    proper_ratio: float = 3.0
    proper_damping: float = 0.99
    lambda_ratio: float = 7e-4
    dipole_zero_ratio: float | None = 0.169
    dipole_spread: float = 0.151
    disturbance_gain: float | None = 0.44
    disturbance_corner_ratio: float = 0.678
    control_weight: float | None = 1e-3
    dominant_frequency_ratio: float | None = None
    preserve_damping: float = 0.3

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


#: Choices tuned for a *schedule*: the worst case over the corners and the centre of the
#: paper axis grid (link inertia 0.6-1.6 x nominal, stiffness +-30 %) of the same cost as
#: :class:`ZeroPreservingChoices` (docs/weights.md).  Every corner then meets the reference
#: targets (link settling <= 1.4 / f_ar, overshoot <= 3 %, zeta_min >= 0.25), at the price of
#: load rejection (IAE about 1.2 x the PI baseline's at the nominal point, against 0.85 x with
#: the single-point defaults).
SCHEDULE_CHOICES = ZeroPreservingChoices(
    extra_pole_ratio=12.15,
    dipole_zero_ratio=0.2196,
    dipole_spread=0.1011,
    disturbance_gain=0.3526,
    disturbance_corner_ratio=0.7828,
)


def paper_zero_preserving_choices() -> ZeroPreservingChoices:
    """The zero-preserving weights exactly as the paper states them (Sec. 5).

    Dominant pair at 5 Hz with damping 0.99 (for the paper's 6.3 Hz axis:
    0.795 of the anti-resonance), two further poles at ~800 rad/s, the proper
    pair at ~3150 rad/s (the numbers visible in eq. 22), lambda ~ 0.009 rad/s,
    no disturbance channel, no dipole, no control weight.
    """
    return ZeroPreservingChoices(
        dominant_damping=0.99,
        extra_pole_ratio=25.5,
        proper_ratio=3.93,
        proper_damping=0.99,
        lambda_ratio=2.9e-4,
        dipole_zero_ratio=None,
        disturbance_gain=None,
        control_weight=None,
        dominant_frequency_ratio=0.795,
    )


def _anti_resonance_of(numerator: np.ndarray) -> float:
    """Frequency of the slowest complex zero pair of the plant (its anti-resonance)."""
    z = np.roots(numerator)
    cz = z[np.abs(z.imag) > 1e-9 * np.maximum(np.abs(z), 1.0)]
    if cz.size:
        return float(np.min(np.abs(cz)))
    return float(np.min(np.abs(z))) if z.size else 1.0


def zpk_ss(zeros: np.ndarray, poles: np.ndarray, gain: float) -> control.StateSpace:
    """State-space realization of ``gain prod(s - z) / prod(s - p)`` as a cascade of sections.

    Each first- or second-order section is realized on its own and the
    sections are connected in series, so no high-degree polynomial is ever
    formed: the roots stay exact even when they span many decades and some are
    lightly damped (a polynomial of degree ~10 would move them by more than
    their damping).
    """
    ps = sections(poles)
    if len(np.atleast_1d(zeros)) > len(np.atleast_1d(poles)):
        raise WeightError("zpk_ss: more zeros than poles (improper)")
    try:
        assigned = assign_zeros(sections(zeros), ps)
    except ValueError:
        raise WeightError("zpk_ss: could not pair zeros with poles") from None
    sys = None
    for pg, zr in zip(ps, assigned):
        num = np.real(np.poly(zr)) if zr.size else np.array([1.0])
        sec = control.ss(control.tf(num, np.real(np.poly(pg))))
        sys = sec if sys is None else control.series(sys, sec)
    if sys is None:
        return control.ss([], [], [], [[float(gain)]])
    return control.ss(sys.A, sys.B, np.asarray(sys.C) * gain, np.asarray(sys.D) * gain)


def _log_gain(z: np.ndarray, p: np.ndarray) -> float:
    """``prod(-p) / prod(-z)`` (the gain giving unit DC gain), computed in logs."""
    lz = np.sum(np.log(np.abs(z))) if z.size else 0.0
    lp = np.sum(np.log(np.abs(p))) if p.size else 0.0
    sign = np.sign(np.real(np.prod(-p)) if p.size else 1.0) * np.sign(np.real(np.prod(-z)) if z.size else 1.0)
    return float(sign * np.exp(lp - lz))


def _check_roots(name: str, poles: np.ndarray, zeros: np.ndarray) -> None:
    if np.any(np.asarray(poles).real >= 0):
        bad = np.asarray(poles)[np.asarray(poles).real >= 0]
        raise WeightError(f"{name} is unstable: poles {np.round(bad, 6).tolist()}")
    if np.any(np.asarray(zeros).real >= 0):
        bad = np.asarray(zeros)[np.asarray(zeros).real >= 0]
        raise WeightError(f"{name} is not minimum phase: zeros {np.round(bad, 6).tolist()}")


#: Right-half-plane plant zeros above ``FAR_RHP_ZERO_FACTOR / rise_time`` [rad/s] are not preserved.
FAR_RHP_ZERO_FACTOR = 1e3

#: Largest high-frequency gain ``T*(inf)`` of the zero-preserving target (it must roll off).
MAX_TARGET_HF_GAIN = 0.5

#: Plant zeros on the imaginary axis (an undamped transmission) are carried by ``T*`` with this damping.
MIN_PRESERVED_DAMPING = 1e-3


def _preserved_zeros(zp: np.ndarray, preserve_damping: float) -> tuple[np.ndarray, str]:
    """The plant zeros ``T*`` carries, and which rule picked them.

    The zeros with a damping ratio below ``preserve_damping`` (``"below_threshold"``); when
    there are none (a heavily damped transmission), the least damped complex pair, which is
    still the anti-resonance (``"least_damped_pair"``); when the plant has no complex zeros
    at all (an over-damped transmission), its two slowest zeros (``"slowest_pair"``, the whole
    numerator of the two-mass velocity plant, as in eq. 15).  Zeros on the imaginary axis
    get the damping :data:`MIN_PRESERVED_DAMPING` (1/T* must be stable).
    """
    w = np.abs(zp)
    damp = np.where(w > 0, -zp.real / np.maximum(w, 1e-300), 1.0)
    on_axis = (np.abs(zp.real) <= 1e-12 * np.maximum(w, 1.0)) & (w > 0)
    if np.any(on_axis):
        zeta = MIN_PRESERVED_DAMPING
        moved = w * (-zeta + 1j * np.sign(zp.imag) * math.sqrt(1.0 - zeta * zeta))
        zp = np.where(on_axis, moved, zp)
        damp = np.where(on_axis, MIN_PRESERVED_DAMPING, damp)
    pick = damp < preserve_damping
    if np.any(pick):
        return zp[pick], "below_threshold"
    cplx = np.abs(zp.imag) > 1e-9 * np.maximum(w, 1.0)
    if np.any(cplx):
        i = int(np.argmin(np.where(cplx, damp, np.inf)))
        k = int(np.argmin(np.where(cplx, np.abs(zp - np.conj(zp[i])), np.inf)))
        return zp[[i, k]], "least_damped_pair"
    if zp.size < 2:
        raise WeightError(
            "the plant has fewer than two zeros: nothing for the zero-preserving target to carry "
            "(use the standard weights)"
        )
    return zp[np.argsort(w)[:2]], "slowest_pair"


def _split_preserved(zp: np.ndarray) -> tuple[np.ndarray, list[complex]]:
    """The fastest preserved pair (balanced by the dominant pair) and one root of each further pair."""
    secs = sorted(sections(zp), key=lambda r: float(np.max(np.abs(r))), reverse=True)
    head = np.asarray(secs[0], dtype=complex)
    further: list[complex] = []
    for r in secs[1:]:
        r = np.asarray(r, dtype=complex)
        if r.size != 2:
            raise WeightError("preserved plant zeros must come in pairs")
        further.append(complex(r[0]))
    if head.size != 2:
        raise WeightError("preserved plant zeros must come in pairs")
    return head, further


def zero_preserving_weights(
    G: control.LTI,
    specs: TimeSpecs,
    *,
    choices: ZeroPreservingChoices = ZeroPreservingChoices(),
    plant_zeros: np.ndarray | None = None,
) -> WeightSet:
    """Plant-zero-preserving weights, eq. (15)-(21), from specs and the plant.

    ``T*(s) = K_T N(s) F(s) Z(s) / ((s + beta)(s + gamma)(s^2 + f3 s + f4) P(s))``
    (eq. 18) with ``N`` the plant numerator (its zeros, the anti-resonance),
    ``F = s^2 + f1 s + f2`` the high-frequency pair, ``Z/P`` the optional
    dipole, and ``K_T`` such that ``T*(0) = 1``.  ``N`` holds the lightly damped
    zeros; when there is more than one such pair (a position plant), each pair
    beyond the fastest one gets a pole pair at its own natural frequency in the
    denominator, so that ``T*(inf)`` does not grow with the number of pairs
    (docs/weights.md, "Any axis").  Then ``S* = 1 - T*`` (eq. 19),
    whose zero at the origin is cancelled by the factor ``s / (s + lambda)``:
    ``W_S* = s / ((s + lambda) S*)`` (eq. 20) and ``W_T* = 1 / T*`` (eq. 21).
    Everything is built in pole-zero form and realized as cascades of
    sections (:func:`zpk_ss`); the zeros of ``S*`` are the eigenvalues of
    ``A_T + B_T C_T / (1 - D_T)`` of that realization.

    Parameters
    ----------
    G : LTI
        SISO plant of the loop (current -> motor velocity, or the position
        plant).  Lightly damped right-half-plane zeros are carried mirrored, the
        others are left to the plant (reported in ``params``).
    specs : TimeSpecs
        The rise time sets the dominant pair (unless
        ``choices.dominant_frequency_ratio`` is given).
    choices : ZeroPreservingChoices
    plant_zeros : ndarray, optional
        The plant's zeros when they are known exactly (e.g. the position plant,
        whose zeros are the velocity controller's and the axis'); otherwise
        computed from ``G``.

    Returns
    -------
    WeightSet
    """
    if plant_zeros is None:
        zp = np.asarray(control.ss(G).zeros(), dtype=complex)
    else:
        zp = np.asarray(plant_zeros, dtype=complex)
    if not np.all(np.isfinite(zp)):
        raise WeightError("plant zeros are not finite")
    # A right-half-plane zero far above the loop's band (here: above 1000 / rise time, some
    # 500 times the dominant frequency) limits nothing the loop does, and T* cannot carry it
    # (1/T* would be unstable): it is left to the plant.  Such zeros appear, e.g., in a
    # balanced truncation of a closed velocity loop with very light axes (UR10 base axis).
    far_rhp = (zp.real >= 0) & (np.abs(zp) > FAR_RHP_ZERO_FACTOR / specs.rise_time)
    dropped = zp[far_rhp]
    zp = zp[~far_rhp]
    # Right-half-plane zeros inside the band.  T* carries a zero by its magnitude only
    # (|T*(jw)|, which is all a weight does in the H-infinity norm), so a lightly damped pair
    # just right of the imaginary axis is carried mirrored into the left half-plane: such
    # pairs appear where a model reduction moves the anti-resonance of a closed velocity loop
    # (damping ~0.01) across the axis, within its own error.  A well-damped right-half-plane
    # zero is not something T* would carry anyway (it is no mode the controller could cancel):
    # it is left to the plant.  Both are reported.
    on_axis = (np.abs(zp.real) <= 1e-12 * np.maximum(np.abs(zp), 1.0)) & (np.abs(zp.imag) > 0)
    rhp = (zp.real >= 0) & ~on_axis
    light = rhp & (zp.real < choices.preserve_damping * np.abs(zp))
    mirrored_plant = zp[light]
    left_to_plant = zp[rhp & ~light]
    zp = np.where(light, -zp.real + 1j * zp.imag, zp)[~(rhp & ~light)]
    c = choices
    zp, preserved_rule = _preserved_zeros(zp, c.preserve_damping)
    zd = c.dominant_damping
    if c.dominant_frequency_ratio is not None:
        cz = zp[np.abs(zp.imag) > 1e-9 * np.maximum(np.abs(zp), 1.0)]
        w_ar = float(np.min(np.abs(cz))) if cz.size else float(np.min(np.abs(zp), initial=1.0))
        wd = c.dominant_frequency_ratio * w_ar
    else:
        wd = second_order_step_times(round(min(max(zd, 0.05), 1.0), 6))[0] / specs.rise_time
    beta = c.extra_pole_ratio * wd
    # The fastest preserved zero pair is balanced by the dominant pair, as the plant numerator
    # is in eq. 18; every further preserved pair (a higher-order plant numerator, e.g. the
    # position plant with the velocity controller's lightly damped zeros) gets a well-damped
    # pole pair at its own natural frequency.  That factor is 1 at DC and at high frequency:
    # it carries the zero as a notch and changes nothing else, so T*(inf) stays that of the
    # second-order numerator whatever the number of preserved zeros.
    head, further = _split_preserved(zp)
    notch = np.asarray(
        [r for z in further for r in np.roots([1.0, 2 * zd * abs(z), abs(z) ** 2])], dtype=complex
    )
    wf = c.proper_ratio * beta
    # T*(inf) = prod|poles| / prod|zeros| (T*(0) = 1); it must lie well below 1 so that the
    # target rolls off above the band.  Only preserved zeros far inside the band (below about
    # omega_d / proper_ratio) push it up; the proper pair then moves up until
    # T*(inf) = MAX_TARGET_HF_GAIN, and the factor is reported.
    kt_hf = (wd / float(np.sqrt(np.prod(np.abs(head))))) ** 2 * (beta / wf) ** 2
    if c.dipole_zero_ratio is not None:
        kt_hf *= 1.0 + c.dipole_spread
    proper_raise = 1.0
    if kt_hf > MAX_TARGET_HF_GAIN:
        proper_raise = math.sqrt(kt_hf / MAX_TARGET_HF_GAIN)
        wf *= proper_raise
    F = np.roots([1.0, 2 * c.proper_damping * wf, wf**2])
    dom = np.roots([1.0, 2 * zd * wd, wd**2])
    zT = np.concatenate([zp, F])
    pT = np.concatenate([dom.astype(complex), notch])
    dip: dict[str, float] = {}
    if c.dipole_zero_ratio is not None:
        z0 = c.dipole_zero_ratio * wd
        p0 = z0 * (1.0 + c.dipole_spread)
        zT = np.concatenate([zT, [-z0]])
        pT = np.concatenate([pT, [-p0]])
        dip = {"dipole_zero": z0, "dipole_pole": p0}
    # the two further real poles of eq. 18 (beta, gamma) make T* biproper (W_T* proper)
    if zT.size - pT.size != 2:
        raise WeightError("the target T* would be improper: the plant has too few zeros")
    extra_poles = [beta, beta]
    pT = np.concatenate([pT, -np.asarray(extra_poles, float)])
    KT = _log_gain(zT, pT)
    Tss = zpk_ss(zT, pT, KT)
    DT = float(np.asarray(Tss.D).reshape(()))
    if not 0 < DT < 1:
        raise WeightError(f"T*(inf) = {DT:.3g} must lie in (0, 1); move the proper pair or the extra poles")
    A_T, B_T, C_T = (np.asarray(m, float) for m in (Tss.A, Tss.B, Tss.C))
    zS = np.linalg.eigvals(A_T + B_T @ C_T / (1.0 - DT))
    i0 = int(np.argmin(np.abs(zS)))  # the zero at the origin (T*(0) = 1)
    zS_rest = np.delete(zS, i0)
    mirrored = int(np.sum(zS_rest.real > 0))
    zS_rest = np.where(zS_rest.real > 0, -zS_rest.real + 1j * zS_rest.imag, zS_rest)
    lam = c.lambda_ratio * wd
    WS = zpk_ss(pT, np.concatenate([zS_rest, [-lam]]), 1.0 / (1.0 - DT))
    WT = zpk_ss(pT, zT, 1.0 / DT)
    _check_roots("W_S* (zero-preserving, eq. 20)", np.concatenate([zS_rest, [-lam]]), pT)
    _check_roots("W_T* (zero-preserving, eq. 21)", zT, pT)
    Sstar = control.ss(A_T, B_T, -C_T, 1.0 - DT)
    Wd = None
    if c.disturbance_gain is not None:
        wl = c.disturbance_corner_ratio * wd
        Wd = _tf([c.disturbance_gain, 0.0], [1.0, wl])
    WU = c.control_weight
    check_weight(WU, "W_U")
    params = {
        "omega_d": wd,
        "zeta_d": zd,
        "beta": beta,
        "gamma": beta,
        "extra_poles": [float(x) for x in extra_poles],
        "f1": float(2 * c.proper_damping * wf),
        "f2": float(wf**2),
        "K_T": float(KT),
        "lambda": lam,
        "mirrored_S_zeros": mirrored,
        "preserved_zeros": [[float(z.real), float(z.imag)] for z in zp],
        "preserved_rule": preserved_rule,
        "notch_poles": [[float(p.real), float(p.imag)] for p in notch],
        "proper_pair_raised_by": proper_raise,
        "disturbance_weight": None
        if Wd is None
        else {"gain": c.disturbance_gain, "corner": c.disturbance_corner_ratio * wd},
        "control_weight": WU,
        **dip,
        **(
            {"far_rhp_zeros_not_preserved": [[float(z.real), float(z.imag)] for z in dropped]}
            if dropped.size
            else {}
        ),
        **(
            {"rhp_zeros_mirrored": [[float(z.real), float(z.imag)] for z in mirrored_plant]}
            if mirrored_plant.size
            else {}
        ),
        **(
            {"rhp_zeros_not_preserved": [[float(z.real), float(z.imag)] for z in left_to_plant]}
            if left_to_plant.size
            else {}
        ),
        "choices": c.as_dict(),
        "specs": specs.as_dict(),
    }
    return WeightSet("zero-preserving", WS, WT, WU, Wd, Sstar, Tss, params)
