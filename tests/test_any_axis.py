"""A valid physical axis never ends in an error: misses are reported as failed targets (exit 1)."""

import math

import pytest

from lpv_hinf.analysis.targets import failed
from lpv_hinf.model.axis import AxisParameters
from lpv_hinf.model.random_axis import random_axes
from lpv_hinf.workflow.design import DesignOptions, design_axis, design_checks

#: The axis a new user tried (issue 11): `design --axis` ended in "T*(inf) = 2.25 must lie in
#: (0, 1)" and exit 2.
ORDINARY = AxisParameters(
    motor_inertia=4e-3,
    link_inertia=300.0,
    gear_ratio=120.0,
    stiffness=1.2e6,
    damping=400.0,
    motor_friction=5e-3,
    link_friction=3.0,
    torque_constant=0.8,
)

FAST = DesignOptions(baseline=False, evaluate_robustness=False)


def test_the_ordinary_axis_file_reads_back():
    from pathlib import Path

    from lpv_hinf.workflow.gridfile import load_axis_file

    af = load_axis_file(Path(__file__).parent / "data" / "ordinary_axis.toml")
    assert af.axis == ORDINARY and af.specs is None


# Random axes 5 and 9 of seed 0 failed with "the plant has zeros ... in the closed right half-plane"
# (a truncation of the closed velocity loop moved the anti-resonance across the imaginary axis).
# benchmarks/random_axes.py runs the whole seeded set (with the PI yardsticks).
@pytest.mark.parametrize("name", ["ordinary", "random 5", "random 9"])
def test_valid_axes_design_without_raising(name):
    axis = ORDINARY if name == "ordinary" else random_axes(10, seed=0)[int(name.split()[1])]
    d = design_axis(axis, options=FAST)
    for loop in (d.velocity, d.position):
        assert math.isfinite(loop.synthesis.gamma) and loop.sos.shape[1] == 6
    # the targets are judged (the CLI exits 1 on a miss), each miss named with value and limit
    names = {c.name for c in design_checks(d)}
    assert {"continuous/velocity/stable", "discrete/position/stable"} <= names
    assert all("limit" in c.describe() or "must be" in c.describe() for c in failed(design_checks(d)))
