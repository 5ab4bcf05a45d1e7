"""Closed loops of the cascade, built from the plant and the controllers only.

The velocity loop is ``r -> F_v -> e = F_v r - (omega_m + n) -> C_v -> i -> axis``
(two degrees of freedom: ``u = C (F r - y)``, ``F = 1`` when a loop has no
prefilter); a current disturbance ``d`` [A] adds to ``i`` and measurement noise
``n`` to the measured output.  The position loop closes
``C_p : theta_ref - theta_m -> omega_ref`` around the closed velocity loop.
Both work in continuous time or in discrete time (zero-order-hold plant,
discrete controllers at the same sample time).

Nothing here knows how a controller was designed: verification builds the
same loops from a schedule table read back from disk.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import control
import numpy as np

from ..lti.pole_zero import series_matrices
from ..model.axis import AxisParameters, axis_ss

__all__ = ["timebase", "ClosedLoop", "close_loop", "velocity_loop", "position_plant", "position_loop", "zoh"]


@dataclass(frozen=True)
class ClosedLoop:
    """A closed loop with named channels.

    ``sys`` has inputs ``[r, d, n]`` (reference, load disturbance at the plant
    input, noise on the measured output) and outputs ``[y_meas, others..., u]``;
    ``L`` is the loop transfer function (broken at the controller output), in
    the same time domain as ``sys``.  The reference passes through the
    prefilter; the noise does not, so noise-to-``u`` is ``-C S`` whatever the
    prefilter.  ``L_outputs`` (optional) is ``(C, D)``: every output of ``sys``,
    in the order of ``outputs``, as ``C x_L + D e`` of the state ``x_L`` of
    ``L``'s realization and its input ``e`` (the controller's input), so a
    closed loop realized from ``L`` can show them too.
    """

    sys: control.StateSpace
    L: control.StateSpace
    outputs: tuple[str, ...]
    L_outputs: tuple[np.ndarray, np.ndarray] | None = None

    def index(self, name: str) -> int:
        return self.outputs.index(name)


def timebase(sys: control.LTI) -> float:
    """The sample time of a discrete system, 0 for a continuous one (or a static gain)."""
    return sys.dt if sys.isdtime(strict=True) else 0


def zoh(sys: control.StateSpace, Ts: float) -> control.StateSpace:
    """Zero-order-hold discretization of a continuous plant."""
    return control.sample_system(sys, Ts, method="zoh")


Matrices = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _matrices(sys: control.LTI) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``(A, B, C, D, timebase)`` of ``sys`` (converted to state space when it is not)."""
    if not isinstance(sys, control.StateSpace):
        sys = control.ss(sys)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    return A, B, C, D, timebase(sys)


def close_loop(
    P: control.StateSpace,
    C: control.StateSpace,
    out_names: tuple[str, ...],
    *,
    prefilter: control.LTI | None = None,
) -> ClosedLoop:
    """Close ``u = C (F r - y1 - n)`` around a plant with inputs ``[u, d]``.

    Parameters
    ----------
    P : StateSpace
        Inputs ``[u, d]``; outputs ``[y1 (measured), y2, ...]``.
    C : StateSpace
        SISO controller, same time domain as ``P``.
    out_names : tuple of str
        Names of P's outputs; ``"u"`` is appended.
    prefilter : LTI, optional
        Reference prefilter ``F`` (SISO, same time domain); ``F = 1`` if omitted.

    Returns
    -------
    ClosedLoop
        Inputs ``[r, d, n]``; outputs ``P's outputs + [u]``.
    """
    Pm = _matrices(P)
    return _closed_loop(Pm[:4], C, prefilter, Pm[4], tuple(out_names) + ("u",))


def _dt(Ts: float | None) -> float:
    """python-control's time base of a loop sampled at ``Ts`` (0: continuous)."""
    return Ts if Ts is not None else 0


def _prefilter_matrices(prefilter: control.LTI | None) -> Matrices | None:
    return None if prefilter is None else _matrices(prefilter)[:4]


def _closed_loop(
    G: Matrices,
    controller: control.LTI,
    prefilter: control.LTI | None,
    dt: float,
    outputs: tuple[str, ...],
) -> ClosedLoop:
    """The loop :func:`_close` builds, as python-control models with time base ``dt``."""
    C = _matrices(controller)[:4]
    sys_m, L_m = _close(G, C, _prefilter_matrices(prefilter))
    return ClosedLoop(
        sys=control.ss(*sys_m, dt), L=control.ss(*L_m, dt), outputs=outputs, L_outputs=_outputs_of_L(G, C)
    )


def _outputs_of_L(P: Matrices, C: Matrices) -> tuple[np.ndarray, np.ndarray]:
    """The plant's outputs and ``u`` as ``C x_L + D e`` in the coordinates of ``L = series(C, P[u -> y1])``.

    ``x_L = [x_C; x_P]`` (the controller's states first, as :func:`series_matrices`);
    ``u = C_C x_C + D_C e`` and ``y = C_P x_P + D_P[:, u] u`` (the disturbance input aside).
    """
    Cp, Dp = P[2], P[3]
    Cc = C[2].reshape(1, -1)
    Dc = float(np.asarray(C[3]).reshape(()))
    du = Dp[:, :1]
    Cy = np.hstack([du @ Cc, Cp])
    Cu = np.hstack([Cc, np.zeros((1, Cp.shape[1]))])
    return np.vstack([Cy, Cu]), np.vstack([du * Dc, [[Dc]]])


def _close(P: Matrices, C: Matrices, F: Matrices | None) -> tuple[Matrices, Matrices]:
    """The matrices of :func:`close_loop`: the closed loop and the loop transfer function ``L``.

    ``L`` has the realization of ``control.series(C, P[u -> y1])`` (python-control's
    series connection, the same block formulas and products).
    """
    Ap, Bp, Cp, Dp = P
    Ac, Bc, Cc, Dc = C
    nC = Ac.shape[0]
    Bc = Bc.reshape(nC, 1)
    Cc = Cc.reshape(1, nC)
    Dc = float(np.asarray(Dc).reshape(()))
    bu, bd = Bp[:, :1], Bp[:, 1:2]
    c1 = Cp[:1, :]
    du, dd = Dp[:, :1], Dp[:, 1:2]
    # u = Cc xc + Dc (r - y1),  y = Cp xp + du u + dd d
    # -> u (1 + Dc du1) = Cc xc + Dc r - Dc c1 xp - Dc dd1 d
    k = 1.0 / (1.0 + Dc * du[0, 0])
    u_xp = -k * Dc * c1
    u_xc = k * Cc
    u_r = k * Dc
    u_d = -k * Dc * dd[0, 0]
    y1_xp = c1 + du[:1] @ u_xp
    y1_xc = du[:1] @ u_xc
    y1_r = du[0, 0] * u_r
    y1_d = du[0, 0] * u_d + dd[0, 0]
    A = np.block(
        [
            [Ap + bu @ u_xp, bu @ u_xc],
            [-Bc @ y1_xp, Ac - Bc @ y1_xc],
        ]
    )
    B = np.block(
        [
            [bu * u_r, bu * u_d + bd],
            [Bc * (1.0 - y1_r), -Bc * y1_d],
        ]
    )
    Cy = np.hstack([Cp + du @ u_xp, du @ u_xc])
    Cu = np.hstack([u_xp, u_xc])
    Dy = np.hstack([du * u_r, du * u_d + dd])
    Du = np.array([[u_r, u_d]])
    Cc_all = np.vstack([Cy, Cu])
    D_all = np.vstack([Dy, Du])
    # noise on y1 enters the controller exactly like -r (before the prefilter)
    B = np.hstack([B, -B[:, :1]])
    D_all = np.hstack([D_all, -D_all[:, :1]])
    if F is not None:
        A, B, Cc_all, D_all = _prefix_reference(A, B, Cc_all, D_all, F)
    # L = control.series(C, G1) = G1 * C with G1 = (Ap, bu, c1, du[:1]) (python-control's __mul__)
    return (A, B, Cc_all, D_all), series_matrices(C, (Ap, bu, c1, du[:1]))


def _prefix_reference(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, F: Matrices
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Put the SISO filter ``F = (Af, Bf, Cf, Df)`` in front of input 0 of ``(A, B, C, D)``."""
    Af, Bf, Cf, Df = F
    nf, n = Af.shape[0], A.shape[0]
    df = float(Df.reshape(()))
    br, dr = B[:, :1], D[:, :1]
    A2 = np.block([[A, br @ Cf.reshape(1, nf)], [np.zeros((nf, n)), Af]])
    B2 = np.vstack(
        [np.hstack([br * df, B[:, 1:]]), np.hstack([Bf.reshape(nf, 1), np.zeros((nf, B.shape[1] - 1))])]
    )
    C2 = np.hstack([C, dr @ Cf.reshape(1, nf)])
    D2 = np.hstack([dr * df, D[:, 1:]])
    return A2, B2, C2, D2


def _with_disturbance(G: Matrices) -> Matrices:
    """Duplicate the single input so that the plant takes ``[u, d]`` (same channel)."""
    A, B, C, D = G
    return A, np.hstack([B, B]), C, np.hstack([D, D])


def _plant_with_disturbance(G: control.StateSpace) -> control.StateSpace:
    """Duplicate the single input so that the plant takes ``[u, d]`` (same channel)."""
    A, B, C, D, dt = _matrices(G)
    return control.ss(*_with_disturbance((A, B, C, D)), dt)


def _readonly(*arrays: np.ndarray) -> Matrices:
    for a in arrays:
        a.setflags(write=False)
    return arrays  # type: ignore[return-value]


@functools.lru_cache(maxsize=64)
def _axis_matrices(axis: AxisParameters, Ts: float | None) -> Matrices:
    """The axis model (:func:`~lpv_hinf.model.axis.axis_ss`), ZOH-discretized at ``Ts`` when given.

    Cached (read-only arrays): the loops of one point need the same plant several times.
    """
    G = axis_ss(axis)
    if Ts is not None:
        G = zoh(G, Ts)
    return _readonly(*_matrices(G)[:4])


@functools.lru_cache(maxsize=64)
def _position_axis_matrices(axis: AxisParameters, Ts: float | None) -> Matrices:
    """The axis with the motor position as an extra state (:func:`position_plant`), ZOH at ``Ts``."""
    A, B, Cm = _axis_matrices(axis, None)[:3]
    # One extra state, theta_m (integral of omega_m).  The link position is
    # not integrated separately: Kr*theta_l = theta_m - Kr*delta with delta
    # (state 2) the spring deflection, so no redundant marginal mode appears.
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, :n] = Cm[0]
    Ba = np.vstack([B, np.zeros((1, 1))])
    Ca = np.zeros((4, n + 1))
    Ca[0, n] = 1.0
    Ca[1, n] = 1.0
    Ca[1, 2] = -axis.gear_ratio
    Ca[2, :n] = Cm[0]
    Ca[3, :n] = Cm[1]
    Gp = control.ss(Aa, Ba, Ca, np.zeros((4, 1)))
    if Ts is not None:
        Gp = zoh(Gp, Ts)
    return _readonly(*_matrices(Gp)[:4])


def velocity_loop(
    axis: AxisParameters, Cv: control.LTI, *, Ts: float | None = None, prefilter: control.LTI | None = None
) -> ClosedLoop:
    """Closed velocity loop: inputs ``[r (rad/s), d (A), n (rad/s)]``; outputs ``[omega_m, Kr*omega_l, u]``.

    With ``Ts`` the plant is discretized by ZOH and ``Cv`` (and ``prefilter``)
    must be discrete at that sample time.
    """
    G = _with_disturbance(_axis_matrices(axis, Ts))
    return _closed_loop(G, Cv, prefilter, _dt(Ts), ("motor_velocity", "link_velocity", "u"))


def _position_plant_matrices(
    axis: AxisParameters, Cv: control.LTI, Ts: float | None, velocity_prefilter: control.LTI | None
) -> Matrices:
    Ga, Gb, Gc, Gd = _with_disturbance(_position_axis_matrices(axis, Ts))
    # inner loop: u = Cv (omega_ref - omega_m): measured output is row 2
    order = [2, 0, 1, 3]
    F = _prefilter_matrices(velocity_prefilter)
    (A, B, C, D), _ = _close((Ga, Gb, Gc[order], Gd[order]), _matrices(Cv)[:4], F)
    order = [1, 2, 0, 3, 4]  # theta_m, theta_l, omega_m, omega_l, i
    return A, B[:, :2], C[order], D[:, :2][order]  # inputs [omega_ref, d]


def position_plant(
    axis: AxisParameters,
    Cv: control.LTI,
    *,
    Ts: float | None = None,
    velocity_prefilter: control.LTI | None = None,
) -> control.StateSpace:
    """Plant of the position loop: the closed velocity loop plus integration.

    Inputs ``[omega_ref (rad/s), d (A)]``; outputs ``[theta_m, Kr*theta_l,
    omega_m, Kr*omega_l, i]`` (positions in rad, motor side).  In discrete
    time the axis is discretized by ZOH with the position states included,
    so the sampled positions are exact.
    """
    return control.ss(*_position_plant_matrices(axis, Cv, Ts, velocity_prefilter), _dt(Ts))


def position_loop(
    axis: AxisParameters,
    Cv: control.LTI,
    Cp: control.LTI,
    *,
    Ts: float | None = None,
    prefilter: control.LTI | None = None,
    velocity_prefilter: control.LTI | None = None,
) -> ClosedLoop:
    """Closed position loop: inputs ``[theta_ref (rad), d (A), n (rad)]``.

    Outputs ``[theta_m, Kr*theta_l, omega_m, Kr*omega_l, i, omega_ref]``; the
    position controller's output is the velocity loop's reference, which
    passes through ``velocity_prefilter``.
    """
    Pp = _position_plant_matrices(axis, Cv, Ts, velocity_prefilter)
    outputs = ("motor_position", "link_position", "motor_velocity", "link_velocity", "current", "u")
    return _closed_loop(Pp, Cp, prefilter, _dt(Ts), outputs)
