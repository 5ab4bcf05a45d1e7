"""Closed loops of the cascade, built from the plant and the controllers only.

The velocity loop is ``r -> e = r - omega_m -> C_v -> i -> axis``; a current
disturbance ``d`` [A] adds to ``i``.  The position loop closes
``C_p : theta_ref - theta_m -> omega_ref`` around the closed velocity loop.
Both work in continuous time or in discrete time (zero-order-hold plant,
discrete controllers at the same sample time).

Nothing here knows how a controller was designed: verification builds the
same loops from a schedule table read back from disk.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..model.axis import AxisParameters, axis_ss

__all__ = ["timebase", "ClosedLoop", "close_loop", "velocity_loop", "position_plant", "position_loop", "zoh"]


@dataclass(frozen=True)
class ClosedLoop:
    """A closed loop with named channels.

    ``sys`` has inputs ``[r, d]`` and outputs ``[y_meas, others..., u]``;
    ``L`` is the loop transfer function (broken at the controller output), in
    the same time domain as ``sys``.
    """

    sys: control.StateSpace
    L: control.StateSpace
    outputs: tuple[str, ...]

    def index(self, name: str) -> int:
        return self.outputs.index(name)


def timebase(sys: control.LTI) -> float:
    """The sample time of a discrete system, 0 for a continuous one (or a static gain)."""
    return sys.dt if sys.isdtime(strict=True) else 0


def zoh(sys: control.StateSpace, Ts: float) -> control.StateSpace:
    """Zero-order-hold discretization of a continuous plant."""
    return control.sample_system(sys, Ts, method="zoh")


def close_loop(P: control.StateSpace, C: control.StateSpace, out_names: tuple[str, ...]) -> ClosedLoop:
    """Close ``u = C (r - y1)`` around a plant with inputs ``[u, d]``.

    Parameters
    ----------
    P : StateSpace
        Inputs ``[u, d]``; outputs ``[y1 (measured), y2, ...]``.
    C : StateSpace
        SISO controller, same time domain as ``P``.
    out_names : tuple of str
        Names of P's outputs; ``"u"`` is appended.

    Returns
    -------
    ClosedLoop
        Inputs ``[r, d]``; outputs ``P's outputs + [u]``.
    """
    P = control.ss(P)
    C = control.ss(C)
    Ap, Bp, Cp, Dp = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    Ac, Bc, Cc, Dc = (np.asarray(m, float) for m in (C.A, C.B, C.C, C.D))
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
    dt = timebase(P)
    sys = control.ss(A, B, np.vstack([Cy, Cu]), np.vstack([Dy, Du]), dt)
    L = control.series(C, control.ss(Ap, bu, c1, du[:1], dt))
    return ClosedLoop(sys=sys, L=control.ss(L), outputs=tuple(out_names) + ("u",))


def _plant_with_disturbance(G: control.StateSpace) -> control.StateSpace:
    """Duplicate the single input so that the plant takes ``[u, d]`` (same channel)."""
    G = control.ss(G)
    B = np.asarray(G.B, float)
    D = np.asarray(G.D, float)
    dt = timebase(G)
    return control.ss(G.A, np.hstack([B, B]), G.C, np.hstack([D, D]), dt)


def velocity_loop(axis: AxisParameters, Cv: control.LTI, *, Ts: float | None = None) -> ClosedLoop:
    """Closed velocity loop: inputs ``[r (rad/s), d (A)]``; outputs ``[omega_m, Kr*omega_l, u]``.

    With ``Ts`` the plant is discretized by ZOH and ``Cv`` must be discrete
    at that sample time.
    """
    G = axis_ss(axis)
    if Ts is not None:
        G = zoh(G, Ts)
    return close_loop(_plant_with_disturbance(G), control.ss(Cv), ("motor_velocity", "link_velocity"))


def position_plant(axis: AxisParameters, Cv: control.LTI, *, Ts: float | None = None) -> control.StateSpace:
    """Plant of the position loop: the closed velocity loop plus integration.

    Inputs ``[omega_ref (rad/s), d (A)]``; outputs ``[theta_m, Kr*theta_l,
    omega_m, Kr*omega_l, i]`` (positions in rad, motor side).  In discrete
    time the axis is discretized by ZOH with the position states included,
    so the sampled positions are exact.
    """
    G = axis_ss(axis)
    A, B, Cm = (np.asarray(m, float) for m in (G.A, G.B, G.C))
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
    # inner loop: u = Cv (omega_ref - omega_m): measured output is row 2
    Gi = _plant_with_disturbance(Gp)
    order = [2, 0, 1, 3]
    Gi = control.ss(Gi.A, Gi.B, np.asarray(Gi.C)[order], np.asarray(Gi.D)[order], timebase(Gi))
    inner = close_loop(
        Gi, control.ss(Cv), ("motor_velocity", "motor_position", "link_position", "link_velocity")
    )
    S = inner.sys
    order = [1, 2, 0, 3, 4]  # theta_m, theta_l, omega_m, omega_l, i
    return control.ss(S.A, S.B, np.asarray(S.C)[order], np.asarray(S.D)[order], timebase(S))


def position_loop(
    axis: AxisParameters, Cv: control.LTI, Cp: control.LTI, *, Ts: float | None = None
) -> ClosedLoop:
    """Closed position loop: inputs ``[theta_ref (rad), d (A)]``.

    Outputs ``[theta_m, Kr*theta_l, omega_m, Kr*omega_l, i, omega_ref]``.
    """
    Pp = position_plant(axis, Cv, Ts=Ts)
    return close_loop(
        Pp,
        control.ss(Cp),
        ("motor_position", "link_position", "motor_velocity", "link_velocity", "current"),
    )
