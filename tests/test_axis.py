"""Axis model (paper eq. 2-3): transfer functions, state space and validation."""

import math

import control
import numpy as np
import pytest

from lpv_hinf.errors import ParameterError
from lpv_hinf.model.axis import AxisParameters, anti_resonance, axis_ss, link_tf, motor_tf, resonance


def _axis(**kw):
    base = dict(
        motor_inertia=9.6652e-3,
        link_inertia=1547.0,
        gear_ratio=237.85,
        stiffness=2.4012e6,
        damping=2003.1,
        motor_friction=9.938e-3,
        link_friction=7.866,
        torque_constant=1.053589,
    )
    base.update(kw)
    return AxisParameters(**base)


def test_state_space_motor_channel_equals_eq2():
    a = _axis()
    G = control.tf(axis_ss(a)[0, 0])
    ref = motor_tf(a, include_actuator=True)
    w = np.logspace(-1, 3, 50)
    np.testing.assert_allclose(G(1j * w), ref(1j * w), rtol=1e-9)


def test_link_channel_is_eq3_times_eq2():
    # current -> Kr*omega_l  ==  Kt*G_pm(s) * Kr*G_pl(s)   (velocity ratio = position ratio)
    a = _axis()
    Gl = control.tf(axis_ss(a)[1, 0])
    ref = motor_tf(a, include_actuator=True) * link_tf(a) * a.gear_ratio
    w = np.logspace(-1, 3, 50)
    np.testing.assert_allclose(Gl(1j * w), ref(1j * w), rtol=1e-6)  # tf products lose ~1e-7


def test_link_dc_gain_is_one_over_gear_ratio():
    a = _axis()
    assert control.dcgain(link_tf(a)) == pytest.approx(1 / a.gear_ratio, rel=1e-12)


def test_modes_of_the_paper_axis():
    # paper eq. 12: zeros s^2 + 1.309 s + 1565 (39.6 rad/s), poles s^2 + 5.786 s + 6005 (77.5 rad/s)
    a = _axis()
    war, zar = anti_resonance(a)
    wr, zr = resonance(a)
    assert war == pytest.approx(math.sqrt(1565), rel=0.02)
    assert wr == pytest.approx(math.sqrt(6005), rel=0.02)
    assert zar < 0.03 and zr < 0.05


def test_no_rigid_body_position_state():
    assert axis_ss(_axis()).nstates == 3


@pytest.mark.parametrize(
    "name, value, fragment",
    [
        ("motor_inertia", 0.0, "motor_inertia must be > 0"),
        ("link_inertia", -1.0, "link_inertia must be > 0"),
        ("stiffness", float("nan"), "stiffness must be finite"),
        ("damping", -0.1, "damping must be >= 0"),
        ("gear_ratio", "ten", "gear_ratio must be a real number"),
        ("torque_constant", float("inf"), "torque_constant must be finite"),
    ],
)
def test_bad_parameters_are_named(name, value, fragment):
    with pytest.raises(ParameterError, match=fragment):
        _axis(**{name: value})


def test_unknown_and_missing_keys():
    d = _axis().as_dict()
    with pytest.raises(ParameterError, match="unknown parameter 'mass'"):
        AxisParameters.from_mapping(d | {"mass": 1.0})
    d.pop("damping")
    with pytest.raises(ParameterError, match="missing parameter 'damping'"):
        AxisParameters.from_mapping(d)
