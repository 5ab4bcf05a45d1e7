"""Grid and axis files: every error names the key (docs/grid_files.md)."""

import numpy as np
import pytest

from lpv_hinf.errors import GridFileError
from lpv_hinf.workflow.gridfile import grid_points, load_axis_file, load_grid_file, parse_grid

AXIS = {
    "motor_inertia": 9.6652e-3,
    "link_inertia": 1547.0,
    "gear_ratio": 237.85,
    "stiffness": 2.4012e6,
    "damping": 2003.1,
    "motor_friction": 9.938e-3,
    "link_friction": 7.866,
    "torque_constant": 1.053589,
}


def doc(**over):
    d = {
        "axis": dict(AXIS),
        "schedule": {
            "link_inertia": {"range": [900.0, 2500.0], "count": 3},
            "stiffness": {"values": [2e6, 2.4e6]},
        },
    }
    d.update(over)
    return d


def test_shipped_grid_parses():
    g = load_grid_file("grids/paper_axis.toml")
    assert g.shape == (9, 7)
    assert g.parameter_names == ("link_inertia", "stiffness")
    assert np.all(np.diff(g.axes["link_inertia"]) > 0)
    assert len(grid_points(g)) == 63


def test_log_spacing_and_order():
    d = doc()
    d["schedule"]["link_inertia"] = {"range": [100.0, 10000.0], "count": 3, "spacing": "log"}
    g = parse_grid(d)
    np.testing.assert_allclose(g.axes["link_inertia"], [100, 1000, 10000])


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda d: d.update(colour="red"), "unknown key 'colour'"),
        (lambda d: d["axis"].update(mass=3.0), "unknown parameter 'mass'"),
        (lambda d: d["axis"].pop("damping"), "missing parameter 'damping'"),
        (lambda d: d["axis"].update(stiffness=-1.0), "stiffness must be > 0"),
        (lambda d: d["schedule"].update(link_inertia={"values": []}), "schedule.link_inertia.values"),
        (lambda d: d["schedule"].update(stiffness={"values": [3e6, 2e6]}), "strictly increasing"),
        (
            lambda d: d["schedule"].update(link_inertia={"range": [-5.0, 10.0], "count": 3}),
            "link_inertia must be > 0",
        ),
        (lambda d: d["schedule"].update(speed={"values": [1.0]}), "not a physical parameter"),
        (lambda d: d["schedule"]["stiffness"].update(step=2), "unknown key 'step'"),
        (lambda d: d.update(sample_time=0.0), "sample_time must be > 0"),
        (lambda d: d.update(solver="MOSEK"), "solver must be one of"),
        (lambda d: d.update(specs={"rise_time": 0.1}), "missing key specs."),
        (
            lambda d: d.update(specs={"rise_time": 0.2, "settling_time": 0.1, "overshoot": 0.05}),
            "settling_time",
        ),
        (lambda d: d.update(schedule={}), "schedule"),
    ],
)
def test_errors_name_the_key(mutate, fragment):
    d = doc()
    mutate(d)
    with pytest.raises(GridFileError, match=fragment):
        parse_grid(d, "g.toml")


def test_files(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text("[axis]\n" + "\n".join(f"{k} = {v}" for k, v in AXIS.items()) + "\n")
    a = load_axis_file(p)
    assert a.axis.link_inertia == 1547.0 and a.specs is None
    with pytest.raises(GridFileError, match="no such file"):
        load_axis_file(tmp_path / "missing.toml")
    (tmp_path / "bad.toml").write_text("[axis\n")
    with pytest.raises(GridFileError, match="not valid TOML"):
        load_axis_file(tmp_path / "bad.toml")
