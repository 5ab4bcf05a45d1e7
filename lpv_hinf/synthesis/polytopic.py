"""Polytopic self-scheduled H-infinity control of the two-mass axis.

Apkarian, Gahinet & Becker (1995): when the generalized plant depends affinely
on parameters ``theta`` that move in a polytope, and ``B2, C2, D12, D21`` do
not depend on ``theta``, the projected H-infinity LMIs of Gahinet & Apkarian
(1994) imposed at every vertex with *common* Lyapunov matrices ``(R, S)`` give
vertex controllers whose convex combination, in the same polytopic
coordinates as the plant, keeps the closed loop stable with an L2 gain below
``gamma`` for *arbitrarily fast* parameter variation inside the polytope.

This module supplies the three pieces for the axis of ``lpv_hinf``:

LPV model of the axis
---------------------
With ``x = [omega_m, p_l = J_l omega_l, delta]`` (:func:`axis_lpv`) every
entry of the two-mass model is affine in ``theta = (1/J_l, K)``; ``B`` (the
current enters only the motor, ``Kt/Jm``) and the motor-velocity
measurement are constant.  The generalized plant uses a second, equivalent
realization (:func:`axis_lpv_canonical`), the controllable canonical form of
the flat output ``phi = (Kt/Jm)/D_G(s) i`` (``D_G`` the denominator of the
paper's eq. 2), scaled ``xi = [w0^2 phi, w0 phi', phi'']``.  Its matrices are
affine in ``(1/J_l, K, K/J_l)``: the coefficients of ``D_G`` are
``d1 = c + (Bl+beta)/Jl``, ``d2 = K/(Jm Kr^2) + K/Jl + c'/Jl``,
``d3 = (K/Jl) (Bl/(Jm Kr^2) + Bm/Jm)``, and ``omega_m = N(s) phi`` with the
plant numerator ``N = s^2 + (Bl+beta)/Jl s + K/Jl``.

Why the canonical realization: the zero-preserving weight ``W_T* = 1/T*``
carries the plant zeros ``N(s)`` as poles.  Realized on its own (fed by the
measured velocity) those poles are uncontrollable in the generalized plant;
the LTI design removes them by a minimal realization, but a polytopic design
cannot: the S-LMI contains their principal block, and a lightly damped pair
(damping 0.017) whose frequency varies by a factor 1.6 has no common
quadratic Lyapunov function (for two 2x2 vertices Shorten & Narendra's test,
``A1 A2`` must have no negative real eigenvalue, fails as soon as
``|k2 - k1| > c sqrt(2 (k1 + k2))``; by LMI a common one exists up to
+-3.3 % in ``K`` alone, +-1.6 % for a box in ``(1/J_l, K)``).  In the
canonical coordinates ``W_T* y = (1/K_T) n5(s)/(F Z)(s) phi``: the plant-zero
poles cancel exactly against ``omega_m = N(s) phi``, and the weight is
realized on the plant's own states, with ``1/K_T`` (chosen so that
``T*(0) = 1`` at every point) equal to a constant times ``K/J_l``: the
T-channel is exact and affine in ``K/J_l``.

Polytopic over-bound
--------------------
The plant's entries are affine in ``(1/J_l, K, K/J_l)``; the third coordinate
is the product of the first two, so over the rectangle of ``(J_l, K)`` the
parameter set is a bilinear surface, which lies in the tetrahedron spanned
by the images of the four rectangle corners.  The vertices of the polytope
are the four corner generalized plants.  A point of the surface is the
convex combination with the multilinear weights in ``(1/J_l, K)`` (the
bilinear interpolation of a bilinear function is exact), which is exactly
how :class:`lpv_hinf.implement.scheduler.Schedule` combines the vertex
controllers (``"multilinear in (1/link_inertia, stiffness)"``).

What is frozen
--------------
``W_S* = s/((s + lambda) S*)`` with ``S* = 1 - T*``: its poles are the zeros
of ``S*``, whose coefficients involve ``J_l/K`` and ``1/K``; no affine form
exists, so ``W_S*`` is frozen at a reference point.  The dominant pair,
``beta = gamma``, the proper pair ``F``, the dipole and ``lambda`` come from
the specs (rise time from the anti-resonance) and are frozen with them; so
are the disturbance weight and the control weight (optionally with a
roll-off term that makes the controller roll off above the crossover).
Only ``N(s)`` and
``K_T`` follow the plant.  Freezing makes the vertex systems exact convex
combinations; the price is that the targets do not follow the
anti-resonance across the box (a design at the soft corner is asked for the
nominal speed, one at the stiff corner for less than it could do).

Constant input and measurement paths
------------------------------------
``B2`` (the current enters only ``phi''``), ``D12`` (the control weight) are
constant.  In the canonical coordinates the motor velocity
``C_m(theta) xi`` is not, so the measurement is filtered (Apkarian et al.
1995, Sec. 4): ``y = w_f/(s + w_f) (r - omega_m)``, a first-order low pass at
``w_f`` (default 2000 rad/s, ~17x the crossover), whose state is the
measurement (``C2 = [0 .. 0 1]``), plus a high-pass measurement-noise weight
(``D21`` constant and full rank: without it the filter state would be known
exactly and the optimal controller would invert the filter with unbounded
gain).  The filter is part of the delivered controller ``K(s) w_f/(s + w_f)``.
The guarantee is for the canonical LPV model; the coordinate change to the
momentum form depends on ``theta``, so for a moving parameter the physical
(momentum-form) plant differs from it by a rate term.

Synthesis and reconstruction
----------------------------
:func:`polytopic_hinf` minimizes ``gamma`` over the projected LMIs at every
vertex with common ``(R, S)`` (the vec-form data of
:func:`lpv_hinf.synthesis.lmi.projected_lmi_data`), backs off
(``gamma = (1 + backoff) gamma_opt``) to the most-centred ``(R, S)`` and
reconstructs each vertex controller from the bounded-real LMI with the
common closed-loop Lyapunov matrix built from ``(R, S)``
(:func:`lpv_hinf.synthesis.lmi.reconstruction_lmi_data` / ``recover_controller``): that LMI is
jointly affine in the plant data and the controller variables, and the map
back to the controller matrices is affine in them too, so the convex
combination of the vertex controllers satisfies it at every point of the
polytope with the same Lyapunov matrix.

Conditioning: the common coordinates are the balanced realization of the
*sum* of the vertex Gramians, then, after every solve, those in which the
centred ``R`` and ``S`` are equal and diagonal
(:func:`lpv_hinf.synthesis.scaling.balancing_transform`); the box is grown
from the centre to its full size in a few steps (continuation), each step
starting in the coordinates of the previous one.  All coordinate changes
are constant, so they do not alter the LPV problem.

References
----------
P. Apkarian, P. Gahinet, G. Becker, "Self-scheduled H-infinity control of
linear parameter-varying systems: a design example", Automatica 31(9)
(1995) 1251-1261.

P. Gahinet, P. Apkarian, "A linear matrix inequality approach to H-infinity
control", Int. J. Robust Nonlinear Control 4 (1994) 421-448.

R. Shorten, K. Narendra, "On the existence of a common Lyapunov function for
linear stable switching systems", Proc. 10th Yale Workshop on Adaptive and
Learning Systems (1998).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as la
import slycot

from ..errors import InfeasibleError, LpvHinfError, SolverError, SynthesisError
from ..lti.norms import hinf_norm, is_stable
from ..model.axis import AxisParameters, axis_ss
from .lmi import (
    SOLVER_OPTIONS,
    coupling_factors,
    projected_lmi_data,
    reconstruct_variables,
    recover_controller,
)
from .scaling import PlantScaling, balancing_transform, scale_plant, unscale_controller
from .sdp import SOLVERS, check_solver, solve, solved
from .specs import TimeSpecs
from .weights import ZeroPreservingChoices, zero_preserving_weights

__all__ = [
    "COORDINATES",
    "SCHEDULABLE",
    "VERTEX_COORDINATES",
    "AffineLPV",
    "theta_of",
    "axis_lpv",
    "axis_lpv_canonical",
    "PolytopicWeights",
    "polytopic_weights",
    "polytopic_plant",
    "ParameterBox",
    "PolytopicResult",
    "polytopic_hinf",
    "FrozenCheck",
    "frozen_point_check",
    "residualize_vertices",
    "balancing_coordinates",
]

#: Names of the affine coordinates of every LPV model here.
COORDINATES: tuple[str, str, str] = ("1/link_inertia", "stiffness", "stiffness/link_inertia")
#: The physical parameters the LPV velocity plant depends on (and so can be scheduled on).
SCHEDULABLE: tuple[str, str] = ("link_inertia", "stiffness")
#: How the vertex controllers are combined (the schedule table's ``vertex_coordinates``).
VERTEX_COORDINATES = "multilinear in (1/link_inertia, stiffness)"

_SCHEDULED = ("link_inertia", "stiffness")
DEFAULT_FILTER = 2000.0  # rad/s, the measurement filter of the synthesis model
DEFAULT_NOISE_GAIN = 0.01  # measurement noise weight (high pass), rad/s per unit noise
DEFAULT_NOISE_CORNER = 1000.0  # rad/s
DEFAULT_CONTROL_ROLLOFF: tuple[float, float] | None = None


# --------------------------------------------------------------------------
# affine LPV models
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class AffineLPV:
    """``M(theta) = M[0] + sum_k theta_k M[k + 1]`` for ``M`` in ``A, B, C, D``.

    Attributes
    ----------
    coordinates : tuple of str
        Names of ``theta_k`` (:data:`COORDINATES`).
    A, B, C, D : ndarray
        Coefficient stacks of shape ``(1 + len(coordinates), rows, cols)``.
    input_names, output_names, state_names : tuple of str
    """

    coordinates: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()

    @property
    def nstates(self) -> int:
        return int(self.A.shape[-1])

    def matrices(self, theta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` at ``theta`` (one value per coordinate)."""
        th = np.asarray(theta, dtype=float).reshape(-1)
        if th.size != len(self.coordinates):
            raise LpvHinfError(f"theta needs {len(self.coordinates)} values ({', '.join(self.coordinates)})")
        w = np.concatenate([[1.0], th])
        return tuple(np.tensordot(w, M, axes=1) for M in (self.A, self.B, self.C, self.D))  # type: ignore

    def evaluate(self, theta: Any) -> control.StateSpace:
        """The frozen model at ``theta`` as a ``control.StateSpace``."""
        return control.ss(*self.matrices(theta))

    def at(self, link_inertia: float, stiffness: float) -> control.StateSpace:
        """The frozen model at a physical point (``theta = theta_of(...)``)."""
        return self.evaluate(theta_of(link_inertia, stiffness))

    def depends_on(self) -> tuple[str, ...]:
        """The coordinates with a nonzero coefficient in some matrix."""
        return tuple(
            c
            for k, c in enumerate(self.coordinates)
            if any(np.any(M[k + 1] != 0) for M in (self.A, self.B, self.C, self.D))
        )


def theta_of(link_inertia: float, stiffness: float) -> np.ndarray:
    """The affine coordinates ``(1/J_l, K, K/J_l)`` of a physical point."""
    return np.array([1.0 / link_inertia, stiffness, stiffness / link_inertia])


def _stack(blocks: list[np.ndarray]) -> np.ndarray:
    return np.stack([np.asarray(b, dtype=float) for b in blocks])


def axis_lpv(axis_fixed: AxisParameters) -> AffineLPV:
    """The two-mass axis, states ``[omega_m, p_l = J_l omega_l, delta]``, affine in ``(1/J_l, K)``.

    Input: the current ``i`` [A]; outputs ``[omega_m, Kr omega_l]`` (as
    :func:`lpv_hinf.model.axis.axis_ss`, of which it is a similarity
    transform at every point).  With the link momentum as state every entry
    is affine in ``1/J_l`` and ``K`` (``omega_l = p_l / J_l``):

    ``d omega_m/dt = -(Bm + beta/Kr^2)/Jm omega_m + beta/(Kr Jm) (1/Jl) p_l - K/(Kr Jm) delta + Kt/Jm i``
    ``d p_l/dt = beta/Kr omega_m - (Bl + beta) (1/Jl) p_l + K delta``,
    ``d delta/dt = omega_m/Kr - (1/Jl) p_l``;

    ``B`` and the motor-velocity row of ``C`` are constant, the link row is
    ``Kr (1/Jl) p_l``.  The coefficient of ``K/J_l`` is zero.  For a link
    inertia that moves in time this is the momentum form ``d(J_l omega_l)/dt
    = tau``.

    Parameters
    ----------
    axis_fixed : AxisParameters
        The fixed parameters (its ``link_inertia`` and ``stiffness`` are ignored).

    Returns
    -------
    AffineLPV
    """
    ax = axis_fixed
    Jm, Kr, b, Bm, Bl, Kt = (
        ax.motor_inertia,
        ax.gear_ratio,
        ax.damping,
        ax.motor_friction,
        ax.link_friction,
        ax.torque_constant,
    )
    A0 = np.array([[-(Bm + b / Kr**2) / Jm, 0.0, 0.0], [b / Kr, 0.0, 0.0], [1.0 / Kr, 0.0, 0.0]])
    A1 = np.array([[0.0, b / (Kr * Jm), 0.0], [0.0, -(Bl + b), 0.0], [0.0, -1.0, 0.0]])
    A2 = np.array([[0.0, 0.0, -1.0 / (Kr * Jm)], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    Z3 = np.zeros((3, 3))
    B0 = np.array([[Kt / Jm], [0.0], [0.0]])
    C0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    C1 = np.array([[0.0, 0.0, 0.0], [0.0, Kr, 0.0]])
    Z23 = np.zeros((2, 3))
    return AffineLPV(
        COORDINATES,
        _stack([A0, A1, A2, Z3]),
        _stack([B0, 0 * B0, 0 * B0, 0 * B0]),
        _stack([C0, C1, Z23, Z23]),
        np.zeros((4, 2, 1)),
        ("current",),
        ("motor_velocity", "link_velocity"),
        ("motor_velocity", "link_momentum", "deflection"),
    )


def _reference_frequency(axis_ref: AxisParameters) -> float:
    return math.sqrt(axis_ref.stiffness / axis_ref.link_inertia)


def axis_lpv_canonical(axis_fixed: AxisParameters, omega0: float) -> AffineLPV:
    """The axis in scaled controllable canonical form, affine in ``(1/J_l, K, K/J_l)``.

    States ``xi = [omega0^2 phi, omega0 phi', phi'']`` with the flat output
    ``phi = (Kt/Jm)/D_G(s) i``; outputs ``[omega_m, Kr omega_l, phi]`` with
    ``omega_m = N(s) phi = (K/Jl) phi + (Bl+beta)/Jl phi' + phi''`` and
    ``Kr omega_l = (beta/Jl) phi' + (K/Jl) phi``.  ``B`` is constant.

    Parameters
    ----------
    axis_fixed : AxisParameters
        Fixed parameters (``link_inertia``, ``stiffness`` ignored).
    omega0 : float
        State scaling [rad/s], e.g. the reference anti-resonance ``sqrt(K/Jl)``.
    """
    ax = axis_fixed
    Jm, Kr, b, Bm, Bl, Kt = (
        ax.motor_inertia,
        ax.gear_ratio,
        ax.damping,
        ax.motor_friction,
        ax.link_friction,
        ax.torque_constant,
    )
    w0 = float(omega0)
    g = Jm * Kr**2
    # D_G = s^3 + d1 s^2 + d2 s + d3, each coefficient affine in (1/Jl, K, K/Jl)
    d1 = np.array([b / g + Bm / Jm, Bl + b, 0.0, 0.0])
    d2 = np.array([0.0, Bl * b / g + Bl * Bm / Jm + Bm * b / Jm, 1.0 / g, 1.0])
    d3 = np.array([0.0, 0.0, 0.0, Bl / g + Bm / Jm])
    A = np.zeros((4, 3, 3))
    A[0, 0, 1] = w0
    A[0, 1, 2] = w0
    A[:, 2, 0] = -d3 / w0**2
    A[:, 2, 1] = -d2 / w0
    A[:, 2, 2] = -d1
    B = np.zeros((4, 3, 1))
    B[0, 2, 0] = Kt / Jm
    C = np.zeros((4, 3, 3))
    C[0, 0, 2] = 1.0  # omega_m: phi''
    C[1, 0, 1] = (Bl + b) / w0  # (Bl+b)/Jl phi'
    C[3, 0, 0] = 1.0 / w0**2  # K/Jl phi
    C[1, 1, 1] = b / w0
    C[3, 1, 0] = 1.0 / w0**2
    C[0, 2, 0] = 1.0 / w0**2  # phi
    return AffineLPV(
        COORDINATES,
        A,
        B,
        C,
        np.zeros((4, 3, 1)),
        ("current",),
        ("motor_velocity", "link_velocity", "flat_output"),
        ("w0^2 phi", "w0 phi'", "phi''"),
    )


# --------------------------------------------------------------------------
# weights and generalized plant
# --------------------------------------------------------------------------


def _gram_factor(A: np.ndarray, Bt: np.ndarray) -> np.ndarray:
    """Upper Cholesky factor ``U`` of the solution of ``A'X + XA = -Bt'Bt`` (SLICOT SB03OD)."""
    n, m = A.shape[0], Bt.shape[0]
    Bp = np.zeros((max(m, n), n))
    Bp[:m] = Bt
    U, scale, _ = slycot.sb03od(n, m, A.copy(), np.zeros((n, n)), Bp, "C", trans="N")
    return np.triu(U[:n, :n]) / scale


def balancing_coordinates(systems: list[control.StateSpace]) -> tuple[np.ndarray, np.ndarray]:
    """State transformation balancing the *summed* Gramians of stable systems of one size.

    Returns ``(T, sigma)`` with ``x = T x_b``: in ``x_b`` the sums of the
    controllability and of the observability Gramians are equal and
    diagonal (``sigma``).  For one system this is its balanced realization.
    """
    Wc = 0.0
    Wo = 0.0
    for P in systems:
        A, B, C = (np.asarray(m, float) for m in (P.A, P.B, P.C))
        Uc = _gram_factor(A.T, B.T).T
        Uo = _gram_factor(A, C)
        Wc = Wc + Uc @ Uc.T
        Wo = Wo + Uo.T @ Uo
    Lc = la.cholesky(0.5 * (Wc + Wc.T), lower=True)
    Lo = la.cholesky(0.5 * (Wo + Wo.T), lower=True)
    _, s, Vt = la.svd(Lo.T @ Lc)
    return Lc @ Vt.T @ np.diag(s**-0.5), s


def _balanced(sys: control.LTI) -> control.StateSpace:
    sys = control.ss(sys)
    if sys.nstates == 0:
        return sys
    T, _ = balancing_coordinates([sys])
    return control.ss(la.solve(T, sys.A @ T), la.solve(T, sys.B), sys.C @ T, sys.D)


@dataclass(frozen=True)
class PolytopicWeights:
    """The weights of the polytopic design (see the module docstring).

    Attributes
    ----------
    reference : AxisParameters
        Where the frozen parts were computed.
    specs : TimeSpecs
    choices : ZeroPreservingChoices
    WS : StateSpace
        ``W_S*`` frozen at the reference (balanced realization), fed by ``e = r - omega_m``.
    t_poly : ndarray
        Polynomial part ``a2 s^2 + a1 s + a0`` of ``n5/(F Z)`` (highest first).
    t_rest : StateSpace
        The strictly proper rest ``r(s)/(F Z)(s)`` (balanced), fed by ``phi``.
    t_gain : float
        ``c`` with ``1/K_T(theta) = c K/J_l`` (``T*(0) = 1`` at every point).
    Wd : StateSpace or None
        Input-disturbance weight (frozen).
    WU : float or StateSpace or None
        Control weight (constant, or with the roll-off term).
    filter_frequency : float
        Measurement filter ``w_f / (s + w_f)`` [rad/s].
    noise_gain, noise_corner : float
        Measurement-noise weight ``W_n = noise_gain s / (s + noise_corner)``
        added to the filtered measurement (it makes ``D21`` full rank: without
        it the filter state is measured exactly and the optimal controller
        inverts the filter with unbounded gain).
    omega0 : float
        State scaling of the canonical plant (reference anti-resonance).
    params : dict
        The frozen numbers (for provenance).
    """

    reference: AxisParameters
    specs: TimeSpecs
    choices: ZeroPreservingChoices
    WS: control.StateSpace
    t_poly: np.ndarray
    t_rest: control.StateSpace
    t_gain: float
    Wd: control.StateSpace | None
    WU: float | control.StateSpace | None
    filter_frequency: float
    noise_gain: float
    noise_corner: float
    omega0: float
    params: dict[str, Any] = field(default_factory=dict)

    def T_weight(self, link_inertia: float, stiffness: float) -> control.TransferFunction:
        """``W_T* = 1/T*`` at a point: frozen dynamics, that point's ``N(s)`` and ``K_T``."""
        ax = self.reference
        N = np.array([1.0, (ax.link_friction + ax.damping) / link_inertia, stiffness / link_inertia])
        q = control.tf(self.t_poly, [1.0])
        rest = control.tf(self.t_rest)
        k = self.t_gain * stiffness / link_inertia
        return control.tf(k * (q + rest) * control.tf([1.0], N))


def polytopic_weights(
    axis_ref: AxisParameters,
    specs: TimeSpecs,
    *,
    choices: ZeroPreservingChoices = ZeroPreservingChoices(),
    filter_frequency: float = DEFAULT_FILTER,
    noise_gain: float = DEFAULT_NOISE_GAIN,
    noise_corner: float = DEFAULT_NOISE_CORNER,
    control_rolloff: tuple[float, float] | None = DEFAULT_CONTROL_ROLLOFF,
) -> PolytopicWeights:
    """Zero-preserving weights (eq. 15-21) in the parameter-continuous form of the polytopic design.

    The weights of :func:`lpv_hinf.synthesis.weights.zero_preserving_weights`
    at ``axis_ref`` supply the frozen parts; the T-weight is split as
    ``W_T*(theta) y = (K/J_l) c [q(s) + r(s)/(F Z)(s)] phi`` (module docstring)
    with ``q + r/(F Z) = n5/(F Z)``, ``n5 = dom (s+beta)(s+gamma) P`` the
    numerator of ``W_T*`` and ``F Z`` its denominator without the plant zeros.

    Parameters
    ----------
    axis_ref : AxisParameters
        Reference point of the frozen parts.
    specs : TimeSpecs
        Velocity-loop specs (frozen).
    choices : ZeroPreservingChoices
    filter_frequency : float
        Measurement filter corner [rad/s].
    noise_gain, noise_corner : float
        High-pass measurement-noise weight ``noise_gain s / (s + noise_corner)``.
    control_rolloff : (float, float) or None
        ``(g, w_u)``: the control weight becomes ``W_U + g s / (s + w_u)``,
        which asks the controller to roll off above ``w_u`` (the vertex
        controllers of a design at a large level are otherwise free to have
        large gains above the crossover); None keeps the constant ``W_U``.
    """
    for name, v in (
        ("filter_frequency", filter_frequency),
        ("noise_gain", noise_gain),
        ("noise_corner", noise_corner),
    ):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise LpvHinfError(f"{name} must be a positive number, got {v!r}")
    G = control.tf(axis_ss(axis_ref)[0, 0])
    W = zero_preserving_weights(G, specs, choices=choices)
    p = W.params
    wd, zd = p["omega_d"], p["zeta_d"]
    n5 = np.array([1.0, 2 * zd * wd, wd**2])
    for x in p["extra_poles"]:
        n5 = np.polymul(n5, [1.0, x])
    den = np.array([1.0, p["f1"], p["f2"]])
    if "dipole_zero" in p:
        n5 = np.polymul(n5, [1.0, p["dipole_pole"]])
        den = np.polymul(den, [1.0, p["dipole_zero"]])
    if n5.size - den.size != 2:
        raise LpvHinfError(
            "polytopic weights need W_T* with a second-order plant numerator (the velocity plant)"
        )
    q, r = np.polydiv(n5, den)
    rest = _balanced(control.ss(control.tf(r, den)))
    KJ = axis_ref.stiffness / axis_ref.link_inertia
    c = 1.0 / (p["K_T"] * KJ)
    Wd = None if W.Wd is None else _balanced(W.Wd)
    WU: float | control.StateSpace | None = W.WU
    if control_rolloff is not None:
        gU, wU = (float(v) for v in control_rolloff)
        if not (gU > 0 and wU > 0 and math.isfinite(gU) and math.isfinite(wU)):
            raise LpvHinfError(f"control_rolloff must be two positive numbers, got {control_rolloff!r}")
        base = 0.0 if W.WU is None else float(W.WU)
        WU = control.ss(control.tf([base + gU, base * wU], [1.0, wU]))
    params = {
        "reference": axis_ref.as_dict(),
        "specs": specs.as_dict(),
        "omega_d": wd,
        "zeta_d": zd,
        "beta": p["beta"],
        "f1": p["f1"],
        "f2": p["f2"],
        "lambda": p["lambda"],
        "dipole": {k: p[k] for k in ("dipole_zero", "dipole_pole") if k in p},
        "K_T_reference": p["K_T"],
        "t_gain": c,
        "disturbance_weight": p["disturbance_weight"],
        "control_weight": p["control_weight"],
        "control_rolloff": None if control_rolloff is None else list(control_rolloff),
        "filter_frequency": filter_frequency,
        "noise_weight": {"gain": noise_gain, "corner": noise_corner},
        "frozen": "W_S*, dominant pair, beta=gamma, F pair, dipole, lambda, W_d, W_U (reference point)",
        "parameter_dependent": "N(s) (plant zeros) and K_T (T*(0) = 1) of W_T*",
    }
    return PolytopicWeights(
        reference=axis_ref,
        specs=specs,
        choices=choices,
        WS=_balanced(W.WS),
        t_poly=np.asarray(q, float),
        t_rest=rest,
        t_gain=float(c),
        Wd=Wd,
        WU=WU,
        filter_frequency=float(filter_frequency),
        noise_gain=float(noise_gain),
        noise_corner=float(noise_corner),
        omega0=_reference_frequency(axis_ref),
        params=params,
    )


def _mats(sys: control.StateSpace | None) -> tuple[np.ndarray, ...]:
    if sys is None:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
    return tuple(np.atleast_2d(np.asarray(m, float)) for m in (sys.A, sys.B, sys.C, sys.D))


def polytopic_plant(axis_fixed: AxisParameters, weights: PolytopicWeights) -> AffineLPV:
    """The generalized plant of the velocity loop, affine in ``(1/J_l, K, K/J_l)``.

    Inputs ``[r, d, n, u]``: velocity reference, current disturbance (scaled by
    ``W_d``), measurement noise (scaled by ``W_n``), current command.  Outputs
    ``[z_S, z_T, z_U, y]`` with ``z_S = W_S* (r - omega_m)``, ``z_T = W_T*(theta)
    omega_m`` (realized on the canonical plant states, module docstring),
    ``z_U = W_U u`` and the measurement ``y = w_f/(s + w_f) (r - omega_m) + W_n n``.
    States: canonical plant (3), ``W_S*``, rest of ``W_T*``, ``W_d``, ``W_n``,
    measurement filter (last).  ``B2``, ``C2``, ``D12``, ``D21`` have no
    parameter-dependent part (checked; Apkarian, Gahinet & Becker 1995).

    Parameters
    ----------
    axis_fixed : AxisParameters
        Fixed physical parameters (``link_inertia``, ``stiffness`` ignored).
    weights : PolytopicWeights

    Returns
    -------
    AffineLPV
    """
    pl = axis_lpv_canonical(axis_fixed, weights.omega0)
    AS, BS, CS, DS = _mats(weights.WS)
    AR, BR, CR, _ = _mats(weights.t_rest)
    has_d = weights.Wd is not None
    Ad, Bd, Cd, Dd = _mats(weights.Wd)
    if weights.WU is None:
        WUs = None
    elif isinstance(weights.WU, (int, float)):
        WUs = control.ss([], [], [], [[float(weights.WU)]])
    else:
        WUs = control.ss(weights.WU)
    Au, Bu, Cu, Du = _mats(WUs)
    nS, nR, nd, nu_ = AS.shape[0], AR.shape[0], Ad.shape[0], Au.shape[0]
    n = 3 + nS + nR + nd + nu_ + 2
    iS = slice(3, 3 + nS)
    iR = slice(3 + nS, 3 + nS + nR)
    idd = slice(3 + nS + nR, 3 + nS + nR + nd)
    iU = slice(3 + nS + nR + nd, 3 + nS + nR + nd + nu_)
    jn, jf = n - 2, n - 1
    w_names = ("r", "d", "n") if has_d else ("r", "n")
    nw = len(w_names)
    jr, jd, jnoise, iu = 0, 1, nw - 1, nw
    nz = 3 if weights.WU is not None else 2
    p = len(COORDINATES) + 1
    A = np.zeros((p, n, n))
    B = np.zeros((p, n, nw + 1))
    C = np.zeros((p, nz + 1, n))
    D = np.zeros((p, nz + 1, nw + 1))
    a = np.zeros(3)
    a[: weights.t_poly.size] = weights.t_poly[::-1]  # a0, a1, a2
    w0 = weights.omega0
    wf = weights.filter_frequency
    eps_n, wn = weights.noise_gain, weights.noise_corner
    for k in range(p):
        Ap, Bp, cm = pl.A[k], pl.B[k], pl.C[k][0:1]  # cm: the omega_m row
        A[k, :3, :3] = Ap
        B[k, :3, iu] = Bp[:, 0]
        if has_d:
            A[k, :3, idd] = Bp @ Cd
            B[k, :3, jd] = (Bp @ Dd)[:, 0]
        A[k, iS, :3] = -BS @ cm  # W_S* is fed by e = r - omega_m
        A[k, jf, :3] = -wf * cm  # so is the measurement filter
        C[k, 0, :3] = -(DS @ cm)[0]
    A[0, iS, iS] = AS
    B[0, iS, jr] = BS[:, 0]
    A[0, iR, iR] = AR
    A[0, iR, 0] = BR[:, 0] / w0**2  # the rest of W_T* is fed by phi = xi_1 / w0^2
    if has_d:
        A[0, idd, idd] = Ad
        B[0, idd, jd] = Bd[:, 0]
    A[0, jn, jn] = -wn  # W_n = eps_n s / (s + wn): x_n' = -wn x_n + n, out eps_n (n - wn x_n)
    B[0, jn, jnoise] = 1.0
    A[0, jf, jf] = -wf
    B[0, jf, jr] = wf
    C[0, 0, iS] = CS[0]
    D[0, 0, jr] = DS[0, 0]
    if WUs is not None:
        if nu_:
            A[0, iU, iU] = Au
            B[0, iU, iu] = Bu[:, 0]
            C[0, 2, iU] = Cu[0]
        D[0, 2, iu] = Du[0, 0]
    C[0, nz, jf] = 1.0
    C[0, nz, jn] = -eps_n * wn
    D[0, nz, jnoise] = eps_n
    # z_T = c (K/Jl) [a0 phi + a1 phi' + a2 phi'' + C_R x_R]: the coefficient of K/Jl (index 3)
    c = weights.t_gain
    C[3, 1, :3] = c * np.array([a[0] / w0**2, a[1] / w0, a[2]])
    C[3, 1, iR] = c * CR[0]
    z_names = ("z_S", "z_T", "z_U")[:nz]
    lpv = AffineLPV(
        COORDINATES,
        A,
        B,
        C,
        D,
        w_names + ("u",),
        z_names + ("y",),
        tuple(pl.state_names)
        + tuple(f"WS{i}" for i in range(nS))
        + tuple(f"WT{i}" for i in range(nR))
        + tuple(f"Wd{i}" for i in range(nd))
        + tuple(f"WU{i}" for i in range(nu_))
        + ("noise", "filter"),
    )
    for name, M in (
        ("B2", B[1:, :, iu:]),
        ("C2", C[1:, nz:, :]),
        ("D12", D[1:, :nz, iu:]),
        ("D21", D[1:, nz:, :iu]),
    ):
        if np.any(M != 0):
            raise SynthesisError(f"polytopic plant: {name} depends on the parameters")
    return lpv


# --------------------------------------------------------------------------
# parameter box
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class ParameterBox:
    """A rectangle of link inertia and stiffness (either may be a single value).

    ``link_inertia = (lo, hi)``, ``stiffness = (lo, hi)``.  The scheduled
    axes are those with ``lo < hi``, in the order ``link_inertia, stiffness``;
    vertex ``(i, j)`` (table order: index 0 = low value) is at
    ``(link_inertia[i], stiffness[j])``.
    """

    link_inertia: tuple[float, float]
    stiffness: tuple[float, float]

    def __post_init__(self) -> None:
        for name in _SCHEDULED:
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise LpvHinfError(f"ParameterBox: {name} must be 0 < lo <= hi, got ({lo}, {hi})")
            object.__setattr__(self, name, (lo, hi))

    @property
    def names(self) -> tuple[str, ...]:
        """The scheduled axes (those with ``lo < hi``)."""
        return tuple(n for n in _SCHEDULED if getattr(self, n)[0] < getattr(self, n)[1])

    @property
    def shape(self) -> tuple[int, ...]:
        return (2,) * len(self.names)

    def vertex_indices(self) -> list[tuple[int, ...]]:
        """Vertex indices in C order of the ``(2,) * n_axes`` shape."""
        return list(itertools.product(*([0, 1] for _ in self.names)))

    def vertex(self, index: tuple[int, ...]) -> tuple[float, float]:
        """``(link_inertia, stiffness)`` of a vertex."""
        vals = {"link_inertia": self.link_inertia[0], "stiffness": self.stiffness[0]}
        for name, i in zip(self.names, index):
            vals[name] = getattr(self, name)[i]
        return vals["link_inertia"], vals["stiffness"]

    def vertices(self) -> list[tuple[float, float]]:
        return [self.vertex(i) for i in self.vertex_indices()]

    def centre(self) -> tuple[float, float]:
        """Centre in the combination coordinates ``(1/J_l, K)``."""
        a, b = self.link_inertia
        return 2.0 / (1.0 / a + 1.0 / b), 0.5 * (self.stiffness[0] + self.stiffness[1])

    def scaled(self, fraction: float) -> ParameterBox:
        """The box shrunk about its centre (in ``(1/J_l, K)``) to ``fraction`` of its size."""
        jc, kc = self.centre()
        ic = 1.0 / jc
        ih = 0.5 * (1.0 / self.link_inertia[0] - 1.0 / self.link_inertia[1])
        kh = 0.5 * (self.stiffness[1] - self.stiffness[0])
        f = float(fraction)
        return ParameterBox((1.0 / (ic + f * ih), 1.0 / (ic - f * ih)), (kc - f * kh, kc + f * kh))

    def weights(self, link_inertia: float, stiffness: float) -> np.ndarray:
        """Multilinear weights of the vertices in ``(1/J_l, K)`` (scheduler rule, clamped)."""
        w = np.ones(1)
        for name in self.names:
            lo, hi = getattr(self, name)
            x = min(max(link_inertia if name == "link_inertia" else stiffness, lo), hi)
            t = (
                (1.0 / x - 1.0 / lo) / (1.0 / hi - 1.0 / lo)
                if name == "link_inertia"
                else (x - lo) / (hi - lo)
            )
            t = min(max(t, 0.0), 1.0)
            w = np.concatenate([w[:, None] * (1 - t), w[:, None] * t], axis=1).reshape(-1)
        return w

    def vertex_coordinates(self) -> str:
        """The table's ``vertex_coordinates`` text for this box."""
        items = ["1/link_inertia" if n == "link_inertia" else n for n in self.names]
        return f"multilinear in ({', '.join(items)})"

    def contains(self, link_inertia: float, stiffness: float, rtol: float = 1e-12) -> bool:
        a, b = self.link_inertia
        c, d = self.stiffness
        return a * (1 - rtol) <= link_inertia <= b * (1 + rtol) and c * (1 - rtol) <= stiffness <= d * (
            1 + rtol
        )


# --------------------------------------------------------------------------
# synthesis
# --------------------------------------------------------------------------


@dataclass
class PolytopicResult:
    """Result of :func:`polytopic_hinf`.

    Attributes
    ----------
    box : ParameterBox
        The box the guarantee holds on.
    gamma_opt : float
        Smallest level of the vertex LMIs with common ``(R, S)``.
    gamma : float
        The level the vertex controllers are built for, ``(1 + backoff) gamma_opt``
        (raised slightly if a reconstruction needed it); certified by the
        closed-loop bounded-real LMI with the common Lyapunov matrix at every
        vertex (``gamma_certified``).
    gamma_certified : float
        The level at which that LMI holds, re-checked by eigenvalues.
    vertex_controllers : dict
        ``{vertex index: StateSpace}``, ``y -> u`` (the synthesis measurement,
        i.e. after the measurement filter), common state coordinates.
    delivered : dict
        ``{vertex index: StateSpace}``, ``e -> u``: the vertex controller in
        series with the measurement filter (what is implemented).
    vertex_gammas : dict
        LTI optimum at every vertex (same weights, no common Lyapunov matrix),
        for comparison.
    plant : AffineLPV
    info : dict
        Continuation levels, margins, condition numbers, timings.
    """

    box: ParameterBox
    gamma_opt: float
    gamma: float
    gamma_certified: float
    vertex_controllers: dict[tuple[int, ...], control.StateSpace]
    delivered: dict[tuple[int, ...], control.StateSpace]
    vertex_gammas: dict[tuple[int, ...], float]
    plant: AffineLPV
    filter_frequency: float
    info: dict[str, Any] = field(default_factory=dict)

    def _combine(
        self, ctrl: dict[tuple[int, ...], control.StateSpace], Jl: float, K: float
    ) -> control.StateSpace:
        w = self.box.weights(Jl, K)
        idx = self.box.vertex_indices()
        mats = [sum(wi * np.asarray(getattr(ctrl[i], m), float) for wi, i in zip(w, idx)) for m in "ABCD"]
        return control.ss(*mats)

    def controller_at(
        self, link_inertia: float, stiffness: float, *, delivered: bool = True
    ) -> control.StateSpace:
        """The scheduled (continuous) controller at a point: the vertex matrices combined multilinearly.

        ``delivered=True`` (default): from the velocity error ``e`` to the
        current (the filter included); ``False``: from the filtered
        measurement ``y``.
        """
        return self._combine(
            self.delivered if delivered else self.vertex_controllers, link_inertia, stiffness
        )

    def closed_loop_at(self, link_inertia: float, stiffness: float) -> control.StateSpace:
        """``T_wz`` of the frozen generalized plant at a point with the scheduled controller."""
        P = self.plant.at(link_inertia, stiffness)
        K = self.controller_at(link_inertia, stiffness, delivered=False)
        return P.lft(K, 1, 1)


def _parts(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> dict[str, np.ndarray]:
    nw = B.shape[1] - 1
    nz = C.shape[0] - 1
    return {
        "A": A,
        "B1": B[:, :nw],
        "B2": B[:, nw:],
        "C1": C[:nz],
        "C2": C[nz:],
        "D11": D[:nz, :nw],
        "D12": D[:nz, nw:],
        "D21": D[nz:, :nw],
    }


def _lmis(datas: list[dict[str, Any]], n: int, gamma: float | None, eps: float):
    """cvxpy problem of the projected LMIs at every vertex, common ``R, S``.

    ``gamma=None``: minimize gamma with margins ``eps``; else maximize the common
    margin ``t`` (<= 1) at the fixed level (the centred, well-conditioned solution).
    """
    R = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((n, n), symmetric=True)
    g = cp.Variable() if gamma is None else float(gamma)
    t = None if gamma is None else cp.Variable()
    I = np.eye(n)
    cons = []
    for d in datas:
        m1, m2 = d["m1"], d["m2"]
        L1 = cp.reshape(d["Phi1"] @ cp.vec(R, order="F") + g * d["g1"] + d["c1"], (m1, m1), order="F")
        L2 = cp.reshape(d["Phi2"] @ cp.vec(S, order="F") + g * d["g2"] + d["c2"], (m2, m2), order="F")
        L1 = 0.5 * (L1 + L1.T)
        L2 = 0.5 * (L2 + L2.T)
        if t is None:
            cons += [L1 << -eps * np.eye(m1), L2 << -eps * np.eye(m2)]
        else:
            cons += [L1 << -t * np.eye(m1), L2 << -t * np.eye(m2)]
    if t is None:
        cons.append(cp.bmat([[R, I], [I, S]]) >> 0)
        prob = cp.Problem(cp.Minimize(g), cons)
    else:
        cons += [cp.bmat([[R, I], [I, S]]) >> t * np.eye(2 * n), t <= 1.0]
        prob = cp.Problem(cp.Maximize(t), cons)
    return prob, R, S, g, t


def _lmi_residual(datas: list[dict[str, Any]], R: np.ndarray, S: np.ndarray, gamma: float) -> float:
    """Largest eigenvalue over the vertex LMIs and the (negated) coupling LMI (< 0: strictly feasible)."""
    worst = -math.inf
    for d in datas:
        m1, m2 = d["m1"], d["m2"]
        L1 = (d["Phi1"] @ R.ravel(order="F") + gamma * d["g1"] + d["c1"]).reshape(m1, m1, order="F")
        L2 = (d["Phi2"] @ S.ravel(order="F") + gamma * d["g2"] + d["c2"]).reshape(m2, m2, order="F")
        worst = max(worst, la.eigvalsh(0.5 * (L1 + L1.T))[-1], la.eigvalsh(0.5 * (L2 + L2.T))[-1])
    n = R.shape[0]
    cpl = np.block([[R, np.eye(n)], [np.eye(n), S]])
    return float(max(worst, -la.eigvalsh(0.5 * (cpl + cpl.T))[0]))


def _closed_loop_mats(M: dict[str, np.ndarray], K: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    AK, BK, CK, DK = K
    A, B1, B2, C1, C2 = M["A"], M["B1"], M["B2"], M["C1"], M["C2"]
    D11, D12, D21 = M["D11"], M["D12"], M["D21"]
    Acl = np.block([[A + B2 @ DK @ C2, B2 @ CK], [BK @ C2, AK]])
    Bcl = np.vstack([B1 + B2 @ DK @ D21, BK @ D21])
    Ccl = np.hstack([C1 + D12 @ DK @ C2, D12 @ CK])
    Dcl = D11 + D12 @ DK @ D21
    return Acl, Bcl, Ccl, Dcl


def _closed_loop_lyapunov(R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """``X_cl`` (for ``u = +K y`` in the scaled coordinates) from ``R, S`` and the split of ``I - R S``."""

    n = R.shape[0]
    Mm, Nm = coupling_factors(R, S)
    Pi1 = np.block([[R, np.eye(n)], [Mm.T, np.zeros((n, n))]])
    Pi2 = np.block([[np.eye(n), S], [np.zeros((n, n)), Nm.T]])
    return la.solve(Pi1.T, Pi2.T).T  # X_cl Pi1 = Pi2


def _brl_level(X: np.ndarray, cl: tuple[np.ndarray, ...], g0: float) -> float:
    """Smallest level ``g`` (>= near g0, by bisection) with the bounded-real LMI holding for ``X``."""
    Acl, Bcl, Ccl, Dcl = cl
    nw, nz = Bcl.shape[1], Ccl.shape[0]

    def ok(g: float) -> bool:
        Mx = np.block(
            [
                [Acl.T @ X + X @ Acl, X @ Bcl, Ccl.T],
                [Bcl.T @ X, -g * np.eye(nw), Dcl.T],
                [Ccl, Dcl, -g * np.eye(nz)],
            ]
        )
        return bool(la.eigvalsh(0.5 * (Mx + Mx.T))[-1] < 0)

    hi = g0
    for _ in range(40):
        if ok(hi):
            break
        hi *= 1.5
    else:
        return math.inf
    lo = 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
        if hi - lo < 1e-5 * hi:
            break
    return hi


def polytopic_hinf(
    plant: AffineLPV,
    box: ParameterBox,
    *,
    backoff: float = 0.1,
    solver: str = "CLARABEL",
    solver_options: dict[str, Any] | None = None,
    continuation: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0),
    eps: float = 1e-8,
    vertex_gammas: bool = True,
) -> PolytopicResult:
    """Polytopic H-infinity synthesis (Apkarian, Gahinet & Becker 1995) on a box of ``(J_l, K)``.

    Parameters
    ----------
    plant : AffineLPV
        Generalized plant affine in ``(1/J_l, K, K/J_l)`` (:func:`polytopic_plant`);
        one measurement and one control, last; ``B2, C2, D12, D21`` constant.
    box : ParameterBox
    backoff : float
        Controllers are built at ``(1 + backoff) gamma_opt`` from the most
        centred common ``(R, S)`` (10 % by default, for conditioning).
    solver : str
        cvxpy conic solver (CLARABEL by default).
    solver_options : dict, optional
    continuation : tuple of float
        Box fractions solved in turn (ending at 1); each solve supplies the
        coordinates of the next.
    eps : float
        Margin of the strict LMIs in the minimization (scaled problem).
    vertex_gammas : bool
        Also compute the LTI optimum at each vertex (for comparison).

    Returns
    -------
    PolytopicResult

    Raises
    ------
    InfeasibleError
        No common ``(R, S)`` found at some continuation fraction (the message
        names it and the last fraction that worked).
    SolverError, SynthesisError

    References
    ----------
    P. Apkarian, P. Gahinet, G. Becker, Automatica 31 (1995) 1251-1261;
    P. Gahinet, P. Apkarian, Int. J. Robust Nonlinear Control 4 (1994) 421-448.
    """
    t_start = time.perf_counter()
    solver = check_solver(str(solver), accept=SOLVERS)
    if not (isinstance(backoff, (int, float)) and math.isfinite(backoff) and backoff >= 0):
        raise SynthesisError(f"backoff must be a finite number >= 0, got {backoff!r}")
    if not continuation or abs(continuation[-1] - 1.0) > 1e-12:
        raise SynthesisError("continuation must end at 1.0 (the full box)")
    options = dict(SOLVER_OPTIONS[solver])
    options.update(solver_options or {})
    timings = {"build": 0.0, "solve": 0.0, "reconstruct": 0.0, "verify": 0.0}
    info: dict[str, Any] = {"backoff": backoff, "continuation": []}

    def vertex_parts(b: ParameterBox) -> list[dict[str, np.ndarray]]:
        return [_parts(*plant.matrices(theta_of(*b.vertex(i)))) for i in b.vertex_indices()]

    full = vertex_parts(box)
    jc, kc = box.centre()
    Pc = plant.at(jc, kc)
    w0 = float(np.exp(np.median(np.log(np.abs(np.linalg.eigvals(np.asarray(Pc.A)))))))
    T, _ = balancing_coordinates([plant.at(*box.vertex(i)) for i in box.vertex_indices()])

    def scaled(parts: list[dict[str, np.ndarray]], T: np.ndarray) -> tuple[list[dict], PlantScaling]:
        out = [scale_plant(p, T=T, w0=w0) for p in parts]
        return [o[0] for o in out], out[0][1]

    def attempt(prob: cp.Problem) -> bool:
        try:
            timings["solve"] += solve(prob, solver, options)
        except SolverError:
            return False
        return solved(prob)

    n = plant.nstates
    last_ok = 0.0
    gamma_opt = math.nan
    R = S = None
    for frac in continuation:
        parts = vertex_parts(box.scaled(frac)) if frac < 1.0 else full
        t0 = time.perf_counter()
        Ms, _ = scaled(parts, T)
        datas = [projected_lmi_data(M) for M in Ms]
        prob, Rv, Sv, gv, _ = _lmis(datas, n, None, eps)
        timings["build"] += time.perf_counter() - t0
        if not attempt(prob) or gv.value is None:
            raise InfeasibleError(
                f"polytopic LMIs infeasible or unsolved ({solver}) on {frac:.0%} of the box "
                f"(last feasible fraction {last_ok:.0%}, gamma_opt there {gamma_opt:.4g})"
            )
        g = float(gv.value)
        level = (1.0 + max(backoff, 0.05)) * g
        prob2, Rv2, Sv2, _, tv = _lmis(datas, n, level, eps)
        if not attempt(prob2) or tv.value is None or tv.value <= 0:
            raise SolverError(f"no centred solution at gamma = {level:.4g} on {frac:.0%} of the box")
        R, S = Rv2.value, Sv2.value
        info["continuation"].append({"fraction": frac, "gamma_opt": g, "margin": float(tv.value)})
        last_ok, gamma_opt = frac, g
        try:
            T2 = balancing_transform(R, S)
        except la.LinAlgError:
            T2 = None
        if T2 is not None and np.all(np.isfinite(T2)):
            T = T @ T2
    # final: minimum on the full box in the last coordinates, then the centred solution at the level
    Ms, sc = scaled(full, T)
    datas = [projected_lmi_data(M) for M in Ms]
    prob, Rv, Sv, gv, _ = _lmis(datas, n, None, eps)
    if attempt(prob) and gv.value is not None:
        gamma_opt = min(gamma_opt, float(gv.value))
    gamma_level = (1.0 + backoff) * gamma_opt
    prob2, Rv2, Sv2, _, tv = _lmis(datas, n, gamma_level, eps)
    if not attempt(prob2) or tv.value is None or tv.value <= 0:
        raise SolverError(f"no centred solution at gamma = {gamma_level:.4g} on the full box")
    R, S = Rv2.value, Sv2.value
    info["margin"] = float(tv.value)
    info["stage1_residual"] = _lmi_residual(datas, R, S, gamma_level)
    info["cond_R"] = float(np.linalg.cond(R))
    info["cond_S"] = float(np.linalg.cond(S))
    info["coordinates_condition"] = float(np.linalg.cond(T))
    info["coordinates"] = T  # x = T x~ : the well-conditioned common coordinates of the last solve
    info["frequency_scale"] = w0

    # reconstruction at every vertex with the common (R, S)
    t0 = time.perf_counter()
    thetas: dict[tuple[int, ...], np.ndarray] = {}
    levels = []
    idx = box.vertex_indices()
    for i, M in zip(idx, Ms):
        tm: dict[str, float] = {"build": 0.0, "solve": 0.0, "reconstruct": 0.0}
        Th, lev = reconstruct_variables(M, R, S, gamma_level, solver, options, eps, tm)
        timings["solve"] += tm["solve"]
        thetas[i] = Th
        levels.append(lev)
    level = max(levels)
    if level > gamma_level:
        # a vertex needed a higher level: rebuild the others at the common one
        for i, M in zip(idx, Ms):
            Th, _ = reconstruct_variables(
                M, R, S, level, solver, options, eps, {"build": 0.0, "solve": 0.0, "reconstruct": 0.0}
            )
            thetas[i] = Th
    Xcl = _closed_loop_lyapunov(R, S)
    raw: dict[tuple[int, ...], control.StateSpace] = {}
    cert = 0.0
    for i, M in zip(idx, Ms):
        Ks = recover_controller(M, R, S, thetas[i])
        cert = max(cert, _brl_level(0.5 * (Xcl + Xcl.T), _closed_loop_mats(M, Ks), level))
        raw[i] = control.ss(*unscale_controller(*Ks, sc))
    timings["reconstruct"] += time.perf_counter() - t0
    info["x_cl_min_eig"] = float(la.eigvalsh(0.5 * (Xcl + Xcl.T))[0])

    # independent check at the vertices (AB13DD)
    t0 = time.perf_counter()
    wf = float(-plant.A[0, -1, -1])
    filt = control.ss([[-wf]], [[wf]], [[1.0]], [[0.0]])
    delivered = {i: control.series(filt, raw[i]) for i in idx}
    vnorm = {}
    for i in idx:
        CL = plant.at(*box.vertex(i)).lft(raw[i], 1, 1)
        if not is_stable(CL):
            raise SynthesisError(f"vertex controller {i} does not stabilize its vertex plant")
        vnorm[i] = hinf_norm(CL)[0]
    info["vertex_norms"] = {str(k): float(v) for k, v in vnorm.items()}
    if max(vnorm.values()) > level * (1 + 1e-3):
        raise SynthesisError(f"a vertex closed loop has norm {max(vnorm.values()):.6g} > gamma = {level:.6g}")
    vg: dict[tuple[int, ...], float] = {}
    if vertex_gammas:
        for i, M in zip(idx, Ms):
            prob1, _, _, g1, _ = _lmis([projected_lmi_data(M)], n, None, eps)
            vg[i] = float(g1.value) if attempt(prob1) and g1.value is not None else math.nan
    timings["verify"] += time.perf_counter() - t0
    poles = np.concatenate([np.linalg.eigvals(np.asarray(K.A)) for K in raw.values()])
    info["max_controller_pole"] = float(np.max(np.abs(poles)))
    timings["total"] = time.perf_counter() - t_start
    info["timings"] = timings
    return PolytopicResult(
        box=box,
        gamma_opt=float(gamma_opt),
        gamma=float(level),
        gamma_certified=float(cert),
        vertex_controllers=raw,
        delivered=delivered,
        vertex_gammas=vg,
        plant=plant,
        filter_frequency=wf,
        info=info,
    )


# --------------------------------------------------------------------------
# frozen-point verification
# --------------------------------------------------------------------------


@dataclass
class FrozenCheck:
    """Frozen-point checks of a polytopic design on a mesh.

    Attributes
    ----------
    link_inertia, stiffness : ndarray
        The mesh axes.
    norm : ndarray
        ``||T_wz||_inf`` (AB13DD) of the frozen generalized plant with the
        scheduled controller (``inf`` when unstable), mesh shape.
    stable_true : ndarray of bool
        The scheduled (delivered) controller stabilizes the true axis
        (:func:`lpv_hinf.model.axis.axis_ss`) at the point.
    max_norm : float
    worst : tuple of float
        ``(link_inertia, stiffness)`` of ``max_norm``.
    """

    link_inertia: np.ndarray
    stiffness: np.ndarray
    norm: np.ndarray
    stable_true: np.ndarray
    max_norm: float
    worst: tuple[float, float]

    def passed(self, gamma: float, rtol: float = 1e-3) -> bool:
        return bool(np.all(self.stable_true) and self.max_norm <= gamma * (1 + rtol))


def true_velocity_loop(axis: AxisParameters, K: control.StateSpace) -> control.StateSpace:
    """Closed velocity loop ``r -> omega_m`` of the true axis with the controller ``e -> i``."""
    G = control.ss(axis_ss(axis)[0, 0])
    return control.feedback(control.series(K, G), 1)


def frozen_point_check(
    result: PolytopicResult,
    axis_fixed: AxisParameters,
    link_inertia: Any,
    stiffness: Any,
) -> FrozenCheck:
    """Check the scheduled controller at every point of a mesh (frozen parameters).

    At each point: the delivered controller (vertex matrices combined
    multilinearly in ``(1/J_l, K)``) with the true two-mass model (stable?),
    and ``||T_wz||_inf`` of the frozen generalized plant (the same weights as
    the vertices) with it, by SLICOT AB13DD.
    """
    Jl = np.atleast_1d(np.asarray(link_inertia, float))
    Kv = np.atleast_1d(np.asarray(stiffness, float))
    norm = np.full((Jl.size, Kv.size), math.inf)
    stable = np.zeros((Jl.size, Kv.size), bool)
    for a, jl in enumerate(Jl):
        for b, k in enumerate(Kv):
            ax = axis_fixed.with_(link_inertia=float(jl), stiffness=float(k))
            stable[a, b] = is_stable(true_velocity_loop(ax, result.controller_at(jl, k)))
            CL = result.closed_loop_at(jl, k)
            norm[a, b] = hinf_norm(CL)[0] if is_stable(CL) else math.inf
    i, j = np.unravel_index(int(np.argmax(norm)), norm.shape)
    return FrozenCheck(Jl, Kv, norm, stable, float(norm[i, j]), (float(Jl[i]), float(Kv[j])))


def residualize_vertices(
    controllers: dict[tuple[int, ...], control.StateSpace], max_frequency: float
) -> tuple[dict[tuple[int, ...], control.StateSpace], int]:
    """Remove the fast modes of vertex controllers by singular perturbation, in common coordinates.

    The mean of the vertex state matrices is brought to block-diagonal form
    (ordered real Schur form, then a Sylvester equation): modes with
    ``|lambda| <= max_frequency`` first, the fast ones last.  The same constant
    transformation is applied to every vertex, whose fast block is then
    residualized (``x_f = -A22^-1 (A21 x_s + B2 e)``), which keeps each vertex's
    low-frequency response and its DC gain.  The vertex controllers keep common
    state coordinates, so they can still be combined; the result is the
    implemented controller (the LPV certificate of :func:`polytopic_hinf`
    belongs to the full-order one; the reduced one is checked at frozen points).

    Parameters
    ----------
    controllers : dict
        Vertex controllers of one size, common state coordinates.
    max_frequency : float
        Modes faster than this [rad/s] are removed (e.g. half the Nyquist frequency).

    Returns
    -------
    (dict, int)
        The reduced vertex controllers and the number of states removed.
    """
    keys = list(controllers)
    As = [np.asarray(controllers[k].A, float) for k in keys]
    n = As[0].shape[0]
    Aavg = sum(As) / len(As)
    Tq, Z, ns = la.schur(Aavg, output="real", sort=lambda x, y: math.hypot(x, y) <= max_frequency)
    ns = int(ns)
    if ns == n:
        return dict(controllers), 0
    X = la.solve_sylvester(Tq[:ns, :ns], -Tq[ns:, ns:], -Tq[:ns, ns:])
    Tm = Z @ np.block([[np.eye(ns), X], [np.zeros((n - ns, ns)), np.eye(n - ns)]])
    out = {}
    for k in keys:
        K = controllers[k]
        A = la.solve(Tm, np.asarray(K.A, float) @ Tm)
        B = la.solve(Tm, np.asarray(K.B, float))
        C = np.asarray(K.C, float) @ Tm
        D = np.asarray(K.D, float)
        fast = la.solve(A[ns:, ns:], np.hstack([A[ns:, :ns], B[ns:]]))
        out[k] = control.ss(
            A[:ns, :ns] - A[:ns, ns:] @ fast[:, :ns],
            B[:ns] - A[:ns, ns:] @ fast[:, ns:],
            C[:, :ns] - C[:, ns:] @ fast[:, :ns],
            D - C[:, ns:] @ fast[:, ns:],
        )
    return out, n - ns
