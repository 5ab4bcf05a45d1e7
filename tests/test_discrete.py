"""Prewarped Tustin in pole-zero form, second-order sections (scipy sos layout)."""

import math

import control
import numpy as np
import pytest
import scipy.signal as sig

from lpv_hinf.errors import LpvHinfError
from lpv_hinf.implement.discrete import discretize, sos_ss, sos_stable, sos_to_tf, zpk_to_sos


def test_prewarped_tustin_matches_at_the_crossover():
    K = control.tf([0.5, 40, 900], [1, 60, 0]) * control.tf([1], [1 / 800, 1])
    Ts, wc = 5e-4, 120.0
    sos = discretize(K, Ts, prewarp=wc)
    Kd = sos_ss(sos, Ts)
    hc = complex(K(1j * wc))
    hd = complex(np.asarray(Kd(np.exp(1j * wc * Ts))).reshape(()))
    assert abs(hd - hc) / abs(hc) < 1e-9  # exact at the prewarping frequency: the phase margin is kept


def test_integrator_maps_to_z_equals_one_and_sections_are_valid():
    K = control.tf([1.0, 3.0], [1.0, 0.0])  # PI
    sos = discretize(K, 1e-3)
    assert sos.shape[1] == 6 and np.all(sos[:, 3] == 1.0)
    assert sos_stable(sos)
    a = sos[0, 3:]
    assert abs(np.polyval(a, 1.0)) < 1e-12  # pole exactly at z = 1


def test_sos_matches_scipy_filtering():
    K = control.tf([2.0, 30.0, 500.0], [1.0, 25.0, 400.0, 0.0])
    Ts = 1e-3
    sos = discretize(K, Ts, prewarp=50.0)
    b, a = sig.sos2tf(sos)
    x = np.random.default_rng(0).standard_normal(500)
    y1 = sig.sosfilt(sos, x)
    y2 = sig.lfilter(b, a, x)
    np.testing.assert_allclose(y1, y2, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.asarray(sos_to_tf(sos, Ts).num[0][0]), b / a[0] * a[0], rtol=1e-9)


def test_padding_and_errors():
    z = np.array([0.5])
    p = np.array([0.9, 0.8])
    s = zpk_to_sos(z, p, 2.0, 1e-3, n_sections=3)
    assert s.shape == (3, 6)
    np.testing.assert_array_equal(s[1:], [[1, 0, 0, 1, 0, 0]] * 2)
    with pytest.raises(LpvHinfError, match="only 1 allowed"):
        zpk_to_sos(np.zeros(0), np.array([0.9, 0.8, 0.7]), 1.0, 1e-3, n_sections=1)
    with pytest.raises(LpvHinfError, match="prewarp"):
        discretize(control.tf([1], [1, 1]), 1e-3, prewarp=math.pi / 1e-3 * 2)
    assert not sos_stable(np.array([[1, 0, 0, 1, -2.1, 1.1]]))


def _series_of_sections(sos: np.ndarray, Ts: float) -> control.StateSpace:
    """The reference realization: python-control's series of ``ss(tf(section))``."""
    out = None
    for r in np.asarray(sos, float):
        sec = control.ss(control.tf(r[:3], r[3:], Ts))
        out = sec if out is None else control.series(out, sec)
    return out


def test_sos_ss_is_python_controls_series_bit_for_bit():
    # sections of every kind a schedule holds: complex and real pole pairs, first-order
    # sections padded with a zero (b2 = a2 = 0), an integrator, identity padding
    rng = np.random.default_rng(3)
    Ts = 5e-4
    K = control.tf([0.5, 40, 900], [1, 60, 0]) * control.tf([1, 30, 2e4], [1, 50, 9e4])
    pi = discretize(control.tf([2.0, 3.0], [1.0, 0.0]), Ts)
    padded = np.vstack([pi, [[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]] * 2])
    rows = [discretize(K, Ts, prewarp=120.0), padded]
    for _ in range(6):
        p = rng.uniform(0.2, 0.98) * np.exp(1j * rng.uniform(0.01, 2.5))
        z = rng.uniform(-0.9, 0.99, 2)
        rows.append(zpk_to_sos(z, [p, np.conj(p), rng.uniform(0.1, 0.9)], rng.uniform(0.1, 5.0), Ts))
    for sos in rows:
        a, b = _series_of_sections(sos, Ts), sos_ss(sos, Ts)
        for name in "ABCD":
            assert np.array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name))), name
        assert b.dt == Ts


def test_sections_ss_with_a_gain_is_python_controls_series_bit_for_bit():
    # continuous first- and second-order sections after a static gain, as the verification
    # rebuilds a stored continuous controller (zpk_realization)
    from lpv_hinf.lti.pole_zero import sections_ss

    parts = [
        (np.array([1.0]), np.array([1.0, 0.0])),  # integrator
        (np.array([1.0, 30.0]), np.array([1.0, 2.0, 1e4])),  # lightly damped pair, one zero
        (np.array([1.0, 0.4, 4e6]), np.array([1.0, 900.0, 2.5e5])),
        (np.array([1.0, 7.0]), np.array([1.0, 3e3])),
    ]
    ref = control.ss([], [], [], [[2.5]])
    for num, den in parts:
        ref = control.series(ref, control.ss(control.tf(num, den)))
    ref = control.ss(ref)
    got = sections_ss(parts, gain=2.5)
    for name in "ABCD":
        assert np.array_equal(np.asarray(getattr(ref, name)), np.asarray(getattr(got, name))), name
    assert got.isctime(strict=True) and ref.isctime(strict=True)
