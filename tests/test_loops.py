"""The closed loops of lpv_hinf.analysis.loops against python-control's own interconnections.

References: the loop transfer function must be python-control's ``series`` of the
controller and the plant, bit for bit (the metrics of a table do not move when the
loops are assembled from arrays); every closed-loop channel must equal the loop
algebra of the same blocks (each evaluated by python-control), to 1e-7 relative at a
few frequencies (a different realization: only the transfer functions can agree,
to the rounding of evaluating each block separately, 1.5e-9 seen at 900 rad/s: 1e-7).
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from lpv_hinf.analysis.baseline import pi_controller
from lpv_hinf.analysis.loops import _axis_matrices, position_loop, velocity_loop, zoh
from lpv_hinf.implement.discrete import discretize, sos_ss
from lpv_hinf.model.axis import axis_ss

TS = 5e-4


def _controllers():
    Kv = control.tf([0.8, 40.0, 500.0], [1.0, 90.0, 0.0]) * control.tf([1.0], [1 / 900.0, 1.0])
    Cv = sos_ss(discretize(Kv, TS, prewarp=60.0), TS)
    Cp = sos_ss(discretize(control.tf([30.0, 60.0], [1.0, 400.0]), TS), TS)
    F = sos_ss(discretize(control.tf([40.0], [1.0, 40.0]), TS), TS)
    return Kv, Cv, Cp, F


def _response(sys: control.StateSpace, x: complex) -> np.ndarray:
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    return C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D


def _same(a: control.StateSpace, b: control.StateSpace) -> bool:
    return all(np.array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k))) for k in "ABCD")


@pytest.mark.parametrize("discrete", [False, True])
def test_loop_transfer_function_is_python_controls_series(paper_axis, discrete):
    Kv, Cv, _, _ = _controllers()
    C = Cv if discrete else control.ss(Kv)
    G = axis_ss(paper_axis)
    if discrete:
        G = zoh(G, TS)
    loop = velocity_loop(paper_axis, C, Ts=TS if discrete else None)
    assert _same(loop.L, control.series(C, G[0, 0]))
    assert loop.L.dt == (TS if discrete else 0)


def _scalar(sys: control.LTI, z: complex) -> complex:
    return complex(np.asarray(sys(z)).reshape(()))


def test_velocity_loop_channels_match_the_loop_algebra(paper_axis):
    # u = C (F r - omega_m - n), y = G (u + d): with S = 1 / (1 + C G_m),
    # r -> y = G C S F, d -> y = G S, n -> y = -G C S, r -> u = C S F, d -> u = -C G_m S, n -> u = -C S
    _, Cv, _, F = _controllers()
    G = zoh(axis_ss(paper_axis), TS)
    loop = velocity_loop(paper_axis, Cv, Ts=TS, prefilter=F)
    for w in (0.3, 7.0, 60.0, 900.0):
        z = np.exp(1j * w * TS)
        H = _response(loop.sys, z)
        g = np.asarray(G(z)).reshape(2)
        c, f = _scalar(Cv, z), _scalar(F, z)
        s = 1.0 / (1.0 + c * g[0])
        expected = np.vstack(
            [np.column_stack([g * c * s * f, g * s, -g * c * s]), [c * s * f, -c * g[0] * s, -c * s]]
        )
        assert np.allclose(H, expected, rtol=1e-7, atol=0)


def test_position_loop_reference_channel_matches_the_loop_algebra(paper_axis):
    # inner: i = Cv (Fv omega_ref - omega_m); outer: omega_ref = Cp (Fp theta_ref - theta_m);
    # theta_m / theta_ref = Fp Lp / (1 + Lp), Lp = Cp Cv Fv / (1 + Cv G_m) G_theta
    _, Cv, Cp, F = _controllers()
    loop = position_loop(paper_axis, Cv, Cp, Ts=TS, prefilter=F, velocity_prefilter=F)
    Gc = axis_ss(paper_axis)
    A, B, C = (np.asarray(m, float) for m in (Gc.A, Gc.B, Gc.C))
    # the current -> theta_m channel, discretized exactly (ZOH of the axis with the integral of omega_m)
    G_theta = zoh(
        control.ss(
            np.block([[A, np.zeros((3, 1))], [C[:1], np.zeros((1, 1))]]),
            np.vstack([B, [[0.0]]]),
            np.array([[0.0, 0.0, 0.0, 1.0]]),
            [[0.0]],
        ),
        TS,
    )
    G = zoh(Gc, TS)
    for w in (0.3, 7.0, 60.0):
        z = np.exp(1j * w * TS)
        gm = complex(np.asarray(G(z)).reshape(2)[0])
        cv, cp, f, gth = _scalar(Cv, z), _scalar(Cp, z), _scalar(F, z), _scalar(G_theta, z)
        lp = cp * cv * f / (1 + cv * gm) * gth
        expected = f * lp / (1 + lp)
        assert abs(_response(loop.sys, z)[0, 0] - expected) <= 1e-7 * abs(expected)


def test_plant_matrices_are_cached_read_only(paper_axis):
    A, B, C, D = _axis_matrices(paper_axis, TS)
    G = zoh(axis_ss(paper_axis), TS)
    assert np.array_equal(A, np.asarray(G.A)) and np.array_equal(B, np.asarray(G.B))
    assert _axis_matrices(paper_axis, TS)[0] is A
    with pytest.raises(ValueError):
        A[0, 0] = 1.0
    # a PI given as a transfer function is converted, as before
    loop = velocity_loop(paper_axis, pi_controller(2.0, 5.0))
    assert loop.sys.nstates == 4
