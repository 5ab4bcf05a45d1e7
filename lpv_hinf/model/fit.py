"""Identification of the physical axis parameters from models or measurements.

A user rarely knows ``Jm, Kr, K, beta, Bm, Bl`` directly.  What is usually at hand
is either an identified transfer function (the paper prints its identified
models as eq. 12 and eq. 14) or a measured frequency response of the motor.
This module finds the two-mass parameters of :class:`~lpv_hinf.model.axis.AxisParameters`
that reproduce such data, with casadi building exact derivatives and IPOPT
solving the nonlinear least-squares problem.

* :func:`fit_axis_tf` matches the coefficients of the motor transfer function
  (torque -> motor velocity, eq. 2) and, optionally, of the link transfer
  function (motor position -> link position, eq. 3).
* :func:`fit_axis_frd` matches a measured frequency response of eq. 2.
* :func:`paper_axis_fit` applies :func:`fit_axis_tf` to the paper's eq. 12 and
  eq. 14.

Modelling choices
-----------------
* The model coefficients are those of :func:`~lpv_hinf.model.axis.motor_tf` and
  :func:`~lpv_hinf.model.axis.link_tf`, written once in :func:`_motor_coefficients`
  and :func:`_link_coefficients` for numbers and casadi symbols alike.  They
  include the term ``Bm*beta/(Jm*Jl)`` of the ``s`` coefficient that the
  printed eq. 2 drops (the state-space model has it).
* Both transfer functions are compared after dividing by the leading
  denominator coefficient (monic denominator).  The misfit of a coefficient is
  ``log(model / target)``, so a 1 % error weighs the same on a coefficient of
  ``1e-2`` and one of ``1e5``.
* The unknowns are the logarithms of the free parameters: they stay positive
  without inequality constraints, and the problem is well scaled although the
  parameters span eight decades.  Each log-parameter is boxed to six decades
  around its starting value; a parameter that ends on that box is reported as
  not determined by the data.
* Seen from the motor alone the gear ratio cannot be told apart from the
  link-side quantities (``Jl, K, beta, Bl`` all scale with ``Kr**2``).  Fits
  without a link model therefore need one of ``gear_ratio``, ``link_inertia``,
  ``stiffness``, ``damping`` or ``link_friction`` in ``fixed``.

Failure policy
--------------
Bad input raises :class:`~lpv_hinf.errors.ParameterError`.  A solver that does
not converge does *not* raise: the result carries the best finite point found
(at worst the starting guess), ``success=False`` and IPOPT's status in
``message``.  Results never contain NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import control
import numpy as np

from ..errors import ParameterError
from .axis import PHYSICAL_NAMES, AxisParameters

__all__ = [
    "FitResult",
    "fit_axis_tf",
    "fit_axis_frd",
    "paper_axis_fit",
    "PAPER_EQ12",
    "PAPER_EQ14",
    "MOTOR_COEFFICIENTS",
    "LINK_COEFFICIENTS",
]

#: A transfer function as accepted by :func:`fit_axis_tf`: a SISO continuous-time
#: ``control.TransferFunction``, a tuple ``(gain, num_factors, den_factors)`` or a
#: mapping with those three keys.  ``gain`` multiplies the product of the
#: polynomial factors as written (highest power first), the way the paper prints
#: its models.
TransferFunctionLike = control.TransferFunction | tuple | Mapping

#: Paper, eq. 12: identified motor plant G_pm(s), torque -> motor velocity.
PAPER_EQ12: dict[str, Any] = {
    "gain": 102.46,
    "num_factors": [[1.0, 1.309, 1565.0]],
    "den_factors": [[1.0, 0.269], [1.0, 5.786, 6005.0]],
}
#: Paper, eq. 14: identified link model G_pl(s), motor position -> link position.
PAPER_EQ14: dict[str, Any] = {
    "gain": 0.005374,
    "num_factors": [[1.0, 1196.0]],
    "den_factors": [[1.0, 1.309, 1565.0]],
}
#: Paper: actuator gain (N m/A) and the link inertia held fixed in the fit (kg m^2).
PAPER_TORQUE_CONSTANT = 1.053589
PAPER_LINK_INERTIA = 1547.0

# Parameters the fits can estimate (the torque constant is always given).
_FITTABLE: tuple[str, ...] = tuple(n for n in PHYSICAL_NAMES if n != "torque_constant")
# Parameters that must stay > 0 when fixed; the dissipative ones may be 0.
_STRICTLY_POSITIVE = {"motor_inertia", "link_inertia", "gear_ratio", "stiffness"}
# Fixing one of these removes the gear-ratio scaling ambiguity of the motor response.
_LINK_SIDE = ("gear_ratio", "link_inertia", "stiffness", "damping", "link_friction")

MOTOR_COEFFICIENTS: tuple[str, ...] = (
    "motor_num_s2",
    "motor_num_s1",
    "motor_num_s0",
    "motor_den_s2",
    "motor_den_s1",
    "motor_den_s0",
)
LINK_COEFFICIENTS: tuple[str, ...] = ("link_num_s1", "link_num_s0", "link_den_s1", "link_den_s0")

_IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-10,
    "ipopt.acceptable_tol": 1e-8,
    "ipopt.max_iter": 500,
}
_BOX = math.log(1e6)  # half-width of the search box of each log-parameter


@dataclass(frozen=True)
class FitResult:
    """Outcome of a parameter fit.

    Attributes
    ----------
    axis : AxisParameters
        Fitted parameters; the fixed ones and ``torque_constant`` exactly as given.
    residual : float
        Transfer-function fits: root mean square of the relative coefficient
        errors ``model/target - 1``.  Frequency-response fits: root mean square
        of the relative response error ``|H_fit(jw)/H_data(jw) - 1|``.
    max_relative_error : float
        Largest absolute value among the same relative errors.
    coefficient_errors : dict of str to float
        Transfer-function fits: the signed relative error of every compared
        coefficient of the monic-denominator forms, keyed ``motor_num_s2`` ...
        ``motor_den_s0`` (eq. 2) and ``link_num_s1`` ... ``link_den_s0`` (eq. 3).
        Frequency-response fits: ``log_magnitude_rms`` (neper) and
        ``phase_rms`` (rad) of the misfit.
    success : bool
        True when IPOPT converged and no parameter ended on its search box.
    message : str
        Solver status and diagnostics, in words.
    """

    axis: AxisParameters
    residual: float
    max_relative_error: float
    coefficient_errors: dict[str, float]
    success: bool
    message: str


# --------------------------------------------------------------------------------------
# Model coefficients (numbers or casadi symbols)
# --------------------------------------------------------------------------------------
def _motor_coefficients(p: Mapping[str, Any], actuator_gain: float = 1.0) -> list[Any]:
    """Coefficients of eq. 2 with a monic denominator.

    Returns ``[b2, b1, b0, a2, a1, a0]`` of
    ``(b2 s^2 + b1 s + b0) / (s^3 + a2 s^2 + a1 s + a0)``, the same formulas as
    :func:`~lpv_hinf.model.axis.motor_tf` (with the ``Bm*beta/(Jm*Jl)`` term).
    Works on floats and on casadi expressions.
    """
    Jm, Jl, Kr = p["motor_inertia"], p["link_inertia"], p["gear_ratio"]
    K, b, Bm, Bl = p["stiffness"], p["damping"], p["motor_friction"], p["link_friction"]
    g = actuator_gain / Jm
    return [
        g,
        g * (Bl + b) / Jl,
        g * K / Jl,
        b / (Jm * Kr**2) + Bm / Jm + Bl / Jl + b / Jl,
        Bl * b / (Jm * Kr**2 * Jl) + K / (Jm * Kr**2) + Bl * Bm / (Jm * Jl) + Bm * b / (Jm * Jl) + K / Jl,
        Bl * K / (Jm * Jl * Kr**2) + Bm * K / (Jm * Jl),
    ]


def _link_coefficients(p: Mapping[str, Any]) -> list[Any]:
    """Coefficients of eq. 3 with a monic denominator.

    Returns ``[c1, c0, e1, e0]`` of ``(c1 s + c0) / (s^2 + e1 s + e0)``, i.e.
    :func:`~lpv_hinf.model.axis.link_tf` divided by ``Jl``.
    """
    Jl, Kr, K, b, Bl = p["link_inertia"], p["gear_ratio"], p["stiffness"], p["damping"], p["link_friction"]
    return [b / (Kr * Jl), K / (Kr * Jl), (Bl + b) / Jl, K / Jl]


# --------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------
def _real(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{what} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{what} must be finite, got {v!r}")
    return v


def _check_torque_constant(torque_constant: Any) -> float:
    kt = _real(torque_constant, "torque_constant")
    if kt <= 0.0:
        raise ParameterError(f"torque_constant must be > 0 [N m/A], got {kt!r}")
    return kt


def _check_fixed(fixed: Mapping[str, Any] | None) -> dict[str, float]:
    """Validate the fixed parameters; zero is allowed only for damping and frictions."""
    if fixed is None:
        return {}
    if not isinstance(fixed, Mapping):
        raise ParameterError(
            f"fixed must be a mapping of parameter names to values, got {type(fixed).__name__}"
        )
    out: dict[str, float] = {}
    for name, value in fixed.items():
        if name == "torque_constant":
            raise ParameterError("fixed: torque_constant is given by its own argument, remove it from fixed")
        if name not in _FITTABLE:
            raise ParameterError(f"fixed: unknown parameter {name!r} (known: {', '.join(_FITTABLE)})")
        v = _real(value, f"fixed[{name!r}]")
        if name in _STRICTLY_POSITIVE and v <= 0.0:
            raise ParameterError(f"fixed[{name!r}] must be > 0, got {v!r}")
        if v < 0.0:
            raise ParameterError(f"fixed[{name!r}] must be >= 0, got {v!r}")
        out[name] = v
    return out


def _require_scale(fixed: Mapping[str, float], have_link: bool) -> None:
    """Reject motor-only fits whose gear ratio is not separable from the link side."""
    if have_link or any(fixed.get(n, 0.0) > 0.0 for n in _LINK_SIDE):
        return
    raise ParameterError(
        "the motor response alone cannot separate the gear ratio from the link-side parameters "
        "(Jl, K, beta, Bl all scale with Kr**2): give a link model or fix one of "
        + ", ".join(_LINK_SIDE)
        + " to a positive value"
    )


def _polynomial(coefficients: Any, what: str) -> np.ndarray:
    try:
        arr = np.asarray(coefficients, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{what} must be a sequence of real coefficients, got {coefficients!r}"
        ) from None
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(
            f"{what} must be a non-empty 1-D sequence of coefficients, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{what} contains non-finite coefficients: {arr.tolist()}")
    return arr


def _product(factors: Any, what: str) -> np.ndarray:
    if isinstance(factors, (str, bytes)) or not isinstance(factors, Sequence | np.ndarray):
        raise ParameterError(f"{what} must be a list of polynomial factors, got {factors!r}")
    poly = np.array([1.0])
    for i, factor in enumerate(factors):
        poly = np.polymul(poly, _polynomial(factor, f"{what}[{i}]"))
    return poly


def _num_den(model: TransferFunctionLike, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of a transfer-function-like input (highest power first)."""
    if isinstance(model, control.TransferFunction):
        if model.ninputs != 1 or model.noutputs != 1:
            raise ParameterError(f"{what} must be SISO, got {model.noutputs}x{model.ninputs}")
        if not model.isctime():
            raise ParameterError(f"{what} must be a continuous-time transfer function (dt={model.dt})")
        num = _polynomial(model.num[0][0], f"{what} numerator")
        den = _polynomial(model.den[0][0], f"{what} denominator")
        return num, den
    if isinstance(model, Mapping):
        missing = [k for k in ("gain", "num_factors", "den_factors") if k not in model]
        if missing:
            raise ParameterError(f"{what}: missing key {missing[0]!r} (need gain, num_factors, den_factors)")
        parts = (model["gain"], model["num_factors"], model["den_factors"])
    elif isinstance(model, tuple) and len(model) == 3:
        parts = model
    else:
        raise ParameterError(
            f"{what} must be a control.TransferFunction or (gain, num_factors, den_factors), got {model!r}"
        )
    gain = _real(parts[0], f"{what} gain")
    num = gain * _product(parts[1], f"{what} num_factors")
    den = _product(parts[2], f"{what} den_factors")
    return num, den


def _monic_coefficients(
    model: TransferFunctionLike, what: str, num_degree: int, den_degree: int, names: Sequence[str]
) -> np.ndarray:
    """Numerator coefficients and non-leading denominator coefficients, monic denominator.

    Raises ParameterError when the degrees differ from the model structure or a
    coefficient is not positive (every coefficient of eq. 2 and eq. 3 is positive
    for a dissipative axis).
    """
    num, den = _num_den(model, what)
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if num.size - 1 != num_degree or den.size - 1 != den_degree:
        raise ParameterError(
            f"{what} must have a numerator of degree {num_degree} and a denominator of degree {den_degree}, "
            f"got degrees {num.size - 1} and {den.size - 1}"
        )
    coefficients = np.concatenate([num, den[1:]]) / den[0]
    for name, value in zip(names, coefficients):
        if not value > 0.0:
            raise ParameterError(
                f"{what}: coefficient {name} is {value:.6g}; "
                "the two-mass model has only positive coefficients"
            )
    return coefficients


# --------------------------------------------------------------------------------------
# Starting guesses
# --------------------------------------------------------------------------------------
def _guess_from_coefficients(
    motor: np.ndarray,
    fixed: Mapping[str, float],
    *,
    link: np.ndarray | None = None,
    actuator_gain: float = 1.0,
    friction_share: float | None = None,
) -> dict[str, float]:
    """Physical parameters that (nearly) reproduce the monic coefficients of eq. 2.

    The parameters are first found referred to the motor (as if ``Kr = 1``,
    primes below): ``Jm = 1/b2``; the zeros give ``K'/Jl'`` and
    ``(beta' + Bl')/Jl'``; the ``s`` coefficient of the denominator gives
    ``K'/Jm``; its constant coefficient gives the total friction
    ``Bm + Bl' = a0 Jm Jl'/K'`` and its ``s^2`` coefficient ``beta' + Bm``.  These
    relations are exact; only the small dissipative products in the ``s``
    coefficient are handled by a short fixed-point iteration.  The split of the
    total friction between motor and link is ill-conditioned (a difference of
    nearly equal numbers); when it comes out non-physical, or when
    ``friction_share`` is given, ``Bm = share * (Bm + Bl')`` is used instead
    (multi-start).  The gear ratio then comes from a fixed link-side parameter
    or from the link model (eq. 3: ``Kr = e0/c0``).  Fixed values override the
    guess.  All values returned are finite and positive.
    """
    b2, b1, b0, a2, a1, a0 = (float(c) for c in motor)
    Jm = actuator_gain / b2
    n1, wz2 = b1 / b2, b0 / b2
    friction = a0 * Jm / wz2  # Bm + Bl'
    kappa = max(a1 - wz2, 0.05 * wz2)  # K'/Jm
    for _ in range(3):  # refine K'/Jm with the small dissipative products of a1
        Jl_r = kappa * Jm / wz2
        bsum = n1 * Jl_r  # beta' + Bl'
        Bm = 0.5 * (Jm * (a2 - n1) - bsum + friction)
        if friction_share is not None or not 0.0 < Bm < friction:
            Bm = (0.5 if friction_share is None else friction_share) * friction
        Bl_r = friction - Bm
        b_r = max(bsum - Bl_r, 1e-3 * bsum)
        extra = (Bl_r * b_r + Bl_r * Bm + Bm * b_r) / (Jm * Jl_r)
        kappa = max(a1 - wz2 - extra, 0.05 * wz2)
    Jl_r = kappa * Jm / wz2
    referred = {"link_inertia": Jl_r, "stiffness": kappa * Jm, "damping": b_r, "link_friction": Bl_r}

    # Kr**2 from the first available source, fixed values first.
    scale = None
    if fixed.get("gear_ratio", 0.0) > 0.0:
        scale = fixed["gear_ratio"] ** 2
    for name in ("link_inertia", "stiffness"):
        if scale is None and fixed.get(name, 0.0) > 0.0:
            scale = fixed[name] / referred[name]
    if scale is None and link is not None:
        scale = (float(link[3]) / float(link[1])) ** 2
    for name in ("damping", "link_friction"):
        if scale is None and fixed.get(name, 0.0) > 0.0:
            scale = fixed[name] / referred[name]
    if scale is None or not (math.isfinite(scale) and scale > 0.0):
        scale = 1.0
    guess = {
        "motor_inertia": Jm,
        "motor_friction": Bm,
        "gear_ratio": math.sqrt(scale),
        **{k: v * scale for k, v in referred.items()},
    }
    guess.update(fixed)
    return guess


def _sk_fit(omega: np.ndarray, response: np.ndarray, iterations: int = 12) -> np.ndarray | None:
    """Rational fit ``(b2 s^2+b1 s+b0)/(s^3+a2 s^2+a1 s+a0)`` by Sanathanan-Koerner iterations.

    Linear least squares on ``H*den - num``, divided at each pass by the
    previous ``|den|*|H|`` so that it converges to the relative misfit of the
    response, in a frequency variable normalized by the geometric mean of
    ``omega`` (the columns are equilibrated too).  Returns
    ``[b2, b1, b0, a2, a1, a0]`` in rad/s units, or None when it fails.
    """
    ws = float(np.exp(np.mean(np.log(omega))))
    s = 1j * omega / ws
    basis = np.column_stack([s**2, s, np.ones_like(s), -response * s**2, -response * s, -response])
    rhs = response * s**3
    weight = np.abs(response) * (1.0 + np.abs(s)) ** 3  # first pass: den ~ (1 + s)^3
    theta = None
    for _ in range(iterations):
        A = basis / weight[:, None]
        y = rhs / weight
        A_ri = np.vstack([A.real, A.imag])
        y_ri = np.concatenate([y.real, y.imag])
        col = np.linalg.norm(A_ri, axis=0)
        col[col == 0.0] = 1.0
        sol, *_ = np.linalg.lstsq(A_ri / col, y_ri, rcond=None)
        theta = sol / col
        den = s**3 + theta[3] * s**2 + theta[4] * s + theta[5]
        weight = np.abs(den) * np.abs(response)  # relative misfit of the response
        if not np.all(np.isfinite(weight)) or np.any(weight == 0.0):
            return None
    if theta is None or not np.all(np.isfinite(theta)):
        return None
    powers = np.array([1, 2, 3, 1, 2, 3], dtype=float)
    return theta * ws**powers


def _features_fit(omega: np.ndarray, response: np.ndarray) -> np.ndarray:
    """Coefficients of eq. 2 read off the shape of the response (a fallback guess).

    ``|H| w`` tends to ``1/Jm`` at high frequency, has its minimum at the
    anti-resonance and its maximum at the resonance; the notch and peak heights
    give the damping of zeros and poles, the low-frequency phase the friction
    pole.
    """
    m = np.abs(response) * omega
    n = omega.size
    ip = int(np.argmax(m[1:-1])) + 1 if n > 2 else n - 1
    wp = float(omega[ip])
    iz = int(np.argmin(m[: max(ip, 1)])) if ip > 0 else 0
    wz = float(omega[iz]) if omega[iz] < wp else 0.5 * wp
    if wz >= wp:
        wz = 0.5 * wp
    wl = float(omega[-1])
    g = m[-1] * abs(wl**2 - wp**2) / max(abs(wl**2 - wz**2), 1e-12 * wl**2)
    if not (math.isfinite(g) and g > 0.0):
        g = float(m[-1])
    gap = wp**2 - wz**2
    n1 = float(np.clip(np.abs(response[iz]) * gap / g, 2e-3 * wz, 2.0 * wz))
    q1 = float(np.clip(g * gap / (wp**2 * np.abs(response[ip])), 2e-3 * wp, 2.0 * wp))
    low = g * wz**2 / (wp**2 * response[0])  # ~ j w0 + p
    p = float(low.real) if low.real > 0.0 else 1e-2 * float(omega[0])
    num = g * np.array([1.0, n1, wz**2])
    den = np.polymul([1.0, p], [1.0, q1, wp**2])
    return np.concatenate([num, den[1:]])


# --------------------------------------------------------------------------------------
# IPOPT driver
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Solution:
    x: np.ndarray
    cost: float
    success: bool
    message: str


def _symbolic_parameters(free: Sequence[str], fixed: Mapping[str, float]) -> tuple[ca.MX, dict[str, Any]]:
    """Casadi decision vector (log of the free parameters) and the parameter mapping.

    MX rather than SX: the residuals are vector expressions over all frequency
    points, and building the exact Hessian is ten times faster on the MX graph.
    """
    x = ca.MX.sym("log_p", len(free))
    params: dict[str, Any] = dict(fixed)
    for i, name in enumerate(free):
        params[name] = ca.exp(x[i])
    return x, params


def _least_squares(
    x: ca.MX, residual: ca.MX, starts: Sequence[np.ndarray], free: Sequence[str], tiny: float = 1e-24
) -> _Solution:
    """Minimize ``0.5*|residual|^2`` over ``x`` with IPOPT from several starts; keep the best."""
    cost = 0.5 * ca.sumsqr(residual)
    solver = ca.nlpsol("axis_fit", "ipopt", {"x": x, "f": cost}, _IPOPT_OPTIONS)
    best: _Solution | None = None
    for k, x0 in enumerate(starts):
        lbx, ubx = x0 - _BOX, x0 + _BOX
        try:
            sol = solver(x0=x0, lbx=lbx, ubx=ubx)
        except RuntimeError as exc:  # evaluation error inside IPOPT
            candidate = _Solution(x0, math.inf, False, f"start {k + 1}: IPOPT error {exc}")
        else:
            xs = np.asarray(sol["x"], dtype=float).ravel()
            fs = float(sol["f"])
            stats = solver.stats()
            status = str(stats.get("return_status", "unknown"))
            ok = bool(stats.get("success", False))
            iterations = stats.get("iter_count", "?")
            msg = f"IPOPT: {status} after {iterations} iterations (start {k + 1} of {len(starts)})"
            if not (np.all(np.isfinite(xs)) and math.isfinite(fs)):
                candidate = _Solution(x0, math.inf, False, msg + "; non-finite iterate discarded")
            else:
                on_box = [free[i] for i in range(len(free)) if min(xs[i] - lbx[i], ubx[i] - xs[i]) < 1e-6]
                if on_box:
                    ok = False
                    msg += "; not determined by the data (ran to the search box): " + ", ".join(on_box)
                candidate = _Solution(xs, fs, ok, msg)
        if best is None or candidate.cost < best.cost:
            best = candidate
        if best.success and best.cost < tiny:
            break
    assert best is not None
    if math.isfinite(best.cost):
        note = _spread_note(x, residual, best.x, best.cost, free)
        if note:
            best = _Solution(best.x, best.cost, best.success, best.message + "; " + note)
    return best


def _spread_note(x: ca.MX, residual: ca.MX, x_opt: np.ndarray, cost: float, free: Sequence[str]) -> str:
    """Name the parameters the data determine poorly (a diagnostic, not a failure).

    Linearizes the residual at the optimum: ``sigma^2 (J^T J)^-1`` with
    ``sigma^2`` the residual variance is the covariance of the log-parameters, so
    its diagonal is the squared relative spread.  A rank-deficient ``J`` means
    some combination of parameters is not seen at all.
    """
    jac = np.asarray(ca.Function("residual_jacobian", [x], [ca.jacobian(residual, x)])(x_opt), dtype=float)
    m, n = jac.shape
    if n == 0 or not np.all(np.isfinite(jac)):
        return ""
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    if sv[-1] <= 1e-10 * sv[0]:
        return "the data do not separate the free parameters (singular sensitivity)"
    if m <= n:
        return ""
    sigma2 = 2.0 * cost / (m - n)
    spread = np.sqrt(sigma2 * np.sum((vt / sv[:, None]) ** 2, axis=0))  # sqrt diag(sigma2 (J^T J)^-1)
    loose = [
        f"{free[i]} +-{100.0 * spread[i]:.0f} %" if spread[i] < 1.0 else f"{free[i]} (not even its magnitude)"
        for i in range(n)
        if spread[i] > 0.1
    ]
    return ("poorly determined by the data (1-sigma): " + ", ".join(loose)) if loose else ""


def _start_vector(
    values: Mapping[str, float], free: Sequence[str], fallback: Mapping[str, float]
) -> np.ndarray:
    """Log of the free parameters, replacing non-positive values by ``fallback``."""
    out = []
    for name in free:
        v = float(values[name])
        out.append(math.log(v if v > 0.0 and math.isfinite(v) else fallback[name]))
    return np.array(out)


def _axis_from(
    x: np.ndarray,
    free: Sequence[str],
    fixed: Mapping[str, float],
    torque_constant: float,
    x0: AxisParameters | None,
) -> AxisParameters:
    values = dict(fixed)
    values.update({name: float(np.exp(x[i])) for i, name in enumerate(free)})
    values["torque_constant"] = torque_constant
    limit = x0.current_limit if x0 is not None else None
    return AxisParameters(**values, current_limit=limit)


def _starts(
    guesses: Sequence[Mapping[str, float]], free: Sequence[str], x0: AxisParameters | None
) -> list[np.ndarray]:
    if x0 is not None:
        return [_start_vector(x0.as_dict(), free, guesses[0])]
    return [_start_vector(g, free, guesses[0]) for g in guesses]


# --------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------
def fit_axis_tf(
    motor: TransferFunctionLike,
    *,
    link: TransferFunctionLike | None = None,
    fixed: Mapping[str, float] | None = None,
    torque_constant: float,
    x0: AxisParameters | None = None,
    include_actuator: bool = False,
) -> FitResult:
    """Fit the axis parameters to given transfer functions (eq. 2 and eq. 3).

    The coefficients of the motor transfer function (torque -> motor velocity,
    eq. 2, as in :func:`~lpv_hinf.model.axis.motor_tf`) and, if given, of the
    link transfer function (motor position -> link position, eq. 3, as in
    :func:`~lpv_hinf.model.axis.link_tf`) are brought to monic-denominator form
    and matched in the least-squares sense on ``log(model/target)``, so that
    every coefficient counts the same whatever its magnitude.  The unknowns are
    the logarithms of the free parameters; IPOPT solves the problem.

    Parameters
    ----------
    motor : control.TransferFunction or (gain, num_factors, den_factors) or mapping
        Motor model of the structure of eq. 2 (numerator degree 2, denominator
        degree 3), e.g. the paper's eq. 12.  ``gain`` multiplies the product of
        the factors as written (highest power first).
    link : same types, optional
        Link model of the structure of eq. 3 (degrees 1 and 2), e.g. eq. 14.
        It fixes the gear ratio; without it one link-side parameter must be in
        ``fixed``.
    fixed : mapping of str to float
        Parameters held at the given value (physical names, e.g.
        ``{"link_inertia": 1547.0}``).  ``link_inertia``, ``motor_inertia``,
        ``gear_ratio`` and ``stiffness`` must be > 0; ``damping`` and the
        frictions >= 0.
    torque_constant : float
        Actuator gain ``Kt`` [N m/A] stored in the result (> 0).
    x0 : AxisParameters, optional
        Starting point for the free parameters (its torque constant is ignored).
        Without it the start is computed from the coefficients, and two more
        starts with other splits of the link-side damping are tried.
    include_actuator : bool
        If True, ``motor`` maps current to motor velocity (eq. 2 times ``Kt``).

    Returns
    -------
    FitResult
        See its documentation; ``coefficient_errors`` holds the signed relative
        error of every compared coefficient.

    Raises
    ------
    ParameterError
        On malformed models (wrong degrees, non-finite or non-positive
        coefficients), unknown or non-physical ``fixed`` entries, a bad
        torque constant, or a problem without enough information to separate
        the gear ratio.  A non-converged IPOPT run does not raise; it gives
        ``success=False``.
    """
    kt = _check_torque_constant(torque_constant)
    fixed_v = _check_fixed(fixed)
    if x0 is not None and not isinstance(x0, AxisParameters):
        raise ParameterError(f"x0 must be an AxisParameters or None, got {type(x0).__name__}")
    target_m = _monic_coefficients(motor, "motor transfer function", 2, 3, MOTOR_COEFFICIENTS)
    target_l = (
        None if link is None else _monic_coefficients(link, "link transfer function", 1, 2, LINK_COEFFICIENTS)
    )
    _require_scale(fixed_v, target_l is not None)
    gain = kt if include_actuator else 1.0
    names = MOTOR_COEFFICIENTS + (LINK_COEFFICIENTS if target_l is not None else ())
    target = target_m if target_l is None else np.concatenate([target_m, target_l])

    def model(p: Mapping[str, Any]) -> list[Any]:
        out = _motor_coefficients(p, gain)
        return out + (_link_coefficients(p) if target_l is not None else [])

    free = [n for n in _FITTABLE if n not in fixed_v]
    guesses = [
        _guess_from_coefficients(target_m, fixed_v, link=target_l, actuator_gain=gain, friction_share=share)
        for share in (None, 0.9, 0.1)
    ]
    if free:
        x, params = _symbolic_parameters(free, fixed_v)
        residual = ca.log(ca.vertcat(*model(params)) / ca.DM(target))
        sol = _least_squares(x, residual, _starts(guesses, free, x0), free)
        x_opt, success, message = sol.x, sol.success, sol.message
    else:
        x_opt, success, message = np.zeros(0), True, "nothing to fit: every parameter is fixed"
    axis = _axis_from(x_opt, free, fixed_v, kt, x0)
    values = np.array(model(axis.as_dict()), dtype=float)
    rel = values / target - 1.0
    return FitResult(
        axis=axis,
        residual=float(np.sqrt(np.mean(rel**2))),
        max_relative_error=float(np.max(np.abs(rel))),
        coefficient_errors={n: float(e) for n, e in zip(names, rel)},
        success=success,
        message=message,
    )


def _check_frd(omega: Any, response: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        w = np.asarray(omega, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("omega must be a real array of frequencies [rad/s]") from None
    h = np.asarray(response)
    if w.ndim != 1:
        raise ParameterError(f"omega must be 1-D, got shape {w.shape}")
    if h.shape != w.shape:
        raise ParameterError(f"response must have the shape of omega {w.shape}, got {h.shape}")
    if not np.iscomplexobj(h):
        raise ParameterError("response must be complex (magnitude and phase of the frequency response)")
    h = h.astype(complex)
    if w.size < 8:
        raise ParameterError(f"need at least 8 frequency points, got {w.size}")
    if not np.all(np.isfinite(w)):
        raise ParameterError("omega contains non-finite values")
    if not np.all(np.isfinite(h)):
        raise ParameterError("response contains non-finite values (NaN or inf)")
    if np.any(w <= 0.0):
        raise ParameterError("omega must be > 0 [rad/s] everywhere")
    if np.any(h == 0.0):
        raise ParameterError("response contains zeros; its logarithm is undefined")
    order = np.argsort(w)
    return w[order], h[order]


def fit_axis_frd(
    omega: Any,
    response: Any,
    *,
    fixed: Mapping[str, float] | None = None,
    torque_constant: float,
    x0: AxisParameters | None = None,
    include_actuator: bool = False,
) -> FitResult:
    """Fit the axis parameters to a measured motor frequency response (eq. 2).

    Minimizes, with IPOPT, the squared misfit of log-magnitude (neper) and phase
    (rad) between the data and :func:`~lpv_hinf.model.axis.motor_tf` of the
    parameters, every frequency point counting the same (use log-spaced
    points).  Without ``x0`` the fit is started from a rational fit of the data
    (Sanathanan-Koerner iterations) converted to physical parameters, from a
    guess read off the response shape (``|H| w -> 1/Jm`` at high frequency,
    notch = anti-resonance, peak = resonance), and from a different damping
    split; the best result is returned.

    Parameters
    ----------
    omega : array_like, shape (n,)
        Frequencies [rad/s], > 0, n >= 8 (any order).
    response : array_like of complex, shape (n,)
        Frequency response torque -> motor velocity [rad/s per N m], or
        current -> motor velocity [rad/s per A] when ``include_actuator``.
    fixed : mapping of str to float
        Parameters held at the given value.  The motor response cannot separate
        the gear ratio from the link side, so one of ``gear_ratio``,
        ``link_inertia``, ``stiffness``, ``damping``, ``link_friction`` is
        required (e.g. ``{"link_inertia": 1547.0}``).
    torque_constant : float
        Actuator gain ``Kt`` [N m/A] (> 0); divides the data when
        ``include_actuator``.
    x0 : AxisParameters, optional
        Starting point (the only one used when given).
    include_actuator : bool
        Whether ``response`` includes the actuator gain ``Kt``.

    Returns
    -------
    FitResult
        ``residual`` and ``max_relative_error`` are the rms and maximum of
        ``|H_fit/H_data - 1|``; ``coefficient_errors`` holds
        ``log_magnitude_rms`` and ``phase_rms``.

    Raises
    ------
    ParameterError
        On non-finite, zero or real-valued data, mismatched shapes, fewer than 8
        points, bad ``fixed`` entries or a bad torque constant.  A non-converged
        IPOPT run does not raise; it gives ``success=False``.
    """
    kt = _check_torque_constant(torque_constant)
    fixed_v = _check_fixed(fixed)
    if x0 is not None and not isinstance(x0, AxisParameters):
        raise ParameterError(f"x0 must be an AxisParameters or None, got {type(x0).__name__}")
    w, h = _check_frd(omega, response)
    _require_scale(fixed_v, have_link=False)
    if include_actuator:
        h = h / kt  # torque -> motor velocity from here on

    guesses = []
    sk = _sk_fit(w, h)
    if sk is not None and np.all(sk > 0.0):
        guesses.append(_guess_from_coefficients(sk, fixed_v))
    features = _features_fit(w, h)
    guesses.append(_guess_from_coefficients(features, fixed_v))
    guesses.append(
        _guess_from_coefficients(sk if len(guesses) == 2 else features, fixed_v, friction_share=0.9)
    )

    free = [n for n in _FITTABLE if n not in fixed_v]
    mag = np.abs(h)
    unit = h / mag
    if free:
        x, params = _symbolic_parameters(free, fixed_v)
        b2, b1, b0, a2, a1, a0 = _motor_coefficients(params)
        wd = ca.DM(w)
        nr, ni = b0 - b2 * wd**2, b1 * wd
        dr, di = a0 - a2 * wd**2, a1 * wd - wd**3
        # phase of num * conj(den) * conj(h/|h|), i.e. the phase error at each point
        re_nd, im_nd = nr * dr + ni * di, ni * dr - nr * di
        ur, ui = ca.DM(unit.real), ca.DM(unit.imag)
        phase = ca.atan2(im_nd * ur - re_nd * ui, re_nd * ur + im_nd * ui)
        logmag = 0.5 * ca.log(nr**2 + ni**2) - 0.5 * ca.log(dr**2 + di**2) - ca.DM(np.log(mag))
        residual = ca.vertcat(logmag, phase)
        sol = _least_squares(x, residual, _starts(guesses, free, x0), free)
        x_opt, success, message = sol.x, sol.success, sol.message
    else:
        x_opt, success, message = np.zeros(0), True, "nothing to fit: every parameter is fixed"
    axis = _axis_from(x_opt, free, fixed_v, kt, x0)
    c = np.array(_motor_coefficients(axis.as_dict()), dtype=float)
    s = 1j * w
    fit = np.polyval(c[:3], s) / np.polyval(np.r_[1.0, c[3:]], s)
    ratio = fit / h
    rel = np.abs(ratio - 1.0)
    return FitResult(
        axis=axis,
        residual=float(np.sqrt(np.mean(rel**2))),
        max_relative_error=float(np.max(rel)),
        coefficient_errors={
            "log_magnitude_rms": float(np.sqrt(np.mean(np.log(np.abs(ratio)) ** 2))),
            "phase_rms": float(np.sqrt(np.mean(np.angle(ratio) ** 2))),
        },
        success=success,
        message=message,
    )


def paper_axis_fit() -> FitResult:
    """Physical parameters of the paper's axis, fitted to its eq. 12 and eq. 14.

    Eq. 12 (motor plant, torque -> motor velocity) is
    ``102.46 (s^2 + 1.309 s + 1565) / ((s + 0.269)(s^2 + 5.786 s + 6005))`` and
    eq. 14 (link model, motor position -> link position) is
    ``0.005374 (s + 1196) / (s^2 + 1.309 s + 1565)``; the link inertia is held at
    1547 kg m^2 and the torque constant is 1.053589 N m/A.  The two printed
    models are not exactly consistent with one set of eq. 2-3 parameters, so a
    residual of about 1.5 % remains on the coefficients.
    """
    return fit_axis_tf(
        PAPER_EQ12,
        link=PAPER_EQ14,
        fixed={"link_inertia": PAPER_LINK_INERTIA},
        torque_constant=PAPER_TORQUE_CONSTANT,
    )
