"""Seeded random physical axes: the drawn figures hold on the transfer function itself."""

import math

import control
import numpy as np
import pytest

from lpv_hinf.errors import ParameterError
from lpv_hinf.model.axis import axis_ss
from lpv_hinf.model.random_axis import RandomAxisRanges, axis_figures, draw_random_axis, random_axes

AXES = random_axes(60, seed=0)


def _modes(axis):
    """(anti-resonance, resonance) as complex roots, from the state-space model (not eq. 2's coefficients)."""
    G = control.ss(axis_ss(axis)[0, 0])
    z = np.asarray(G.zeros(), complex)
    p = np.asarray(G.poles(), complex)
    return z[np.argmax(z.imag)], p[np.argmax(p.imag)]


@pytest.mark.parametrize("i", range(len(AXES)))
def test_random_axis_has_the_stated_figures(i):
    a = AXES[i]
    zr, pr = _modes(a)
    f_ar = abs(zr) / (2 * math.pi)
    assert 3.0 <= f_ar <= 30.0
    for root in (zr, pr):  # anti-resonance and resonance damping ratios
        assert 0.005 <= -root.real / abs(root) <= 0.1
    ratio = a.link_inertia / (a.gear_ratio**2 * a.motor_inertia)
    assert 0.3 <= ratio <= 10.0
    # without friction the resonance sits at f_ar sqrt(1 + ratio); the frictions move it < 1 %
    assert (abs(pr) / abs(zr)) ** 2 - 1.0 == pytest.approx(ratio, rel=0.01)
    # plausible robot drive: gear ratio, motor inertia, mechanical time constants, frictions
    assert 30.0 <= a.gear_ratio <= 250.0 and 2e-4 <= a.motor_inertia <= 2e-2
    assert 0.3 <= a.motor_inertia / a.motor_friction <= 3.0
    assert a.link_inertia / a.link_friction >= 30.0
    assert a.link_friction <= a.damping  # the shaft carries at least half the anti-resonance damping
    assert 0.2 <= a.torque_constant <= 2.0
    # axis_figures reads the same figures from eq. 2's polynomials
    f = axis_figures(a)
    assert f["f_ar"] == pytest.approx(f_ar, rel=1e-9)
    assert f["zeta_r"] == pytest.approx(-pr.real / abs(pr), rel=1e-6)


def test_random_axes_cover_their_ranges():
    f = np.array([abs(_modes(a)[0]) / (2 * math.pi) for a in AXES])
    r = np.array([a.link_inertia / (a.gear_ratio**2 * a.motor_inertia) for a in AXES])
    # log-uniform: with 60 draws each end decile of the log range is hit with probability > 99.8 %
    assert f.min() < 3.0 * 10**0.1 and f.max() > 30.0 / 10**0.1
    assert r.min() < 0.3 * (10 / 0.3) ** 0.1 and r.max() > 10.0 / (10 / 0.3) ** 0.1


def test_random_axes_are_seeded_and_prefix_stable():
    assert random_axes(5, seed=3) == random_axes(5, seed=3)
    assert random_axes(3, seed=0) == AXES[:3]
    assert random_axes(3, seed=1) != AXES[:3]
    assert draw_random_axis(7) == draw_random_axis(np.random.default_rng(7))


def test_random_axis_rejects_impossible_ranges():
    with pytest.raises(ParameterError, match="f_ar"):
        RandomAxisRanges(f_ar=(10.0, 5.0))
    with pytest.raises(ParameterError, match="resonance damping"):
        draw_random_axis(0, RandomAxisRanges(damping=(0.09, 0.1), ratio=(9.0, 10.0)))
    with pytest.raises(ParameterError, match="n must be"):
        random_axes(-1)
