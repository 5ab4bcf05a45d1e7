"""HDF5 schedule table, format versions 1 and 2 (lpv_hinf.implement.table, docs/schedule_table.md)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.signal

import lpv_hinf.implement.table as table_mod
from lpv_hinf.errors import TableFormatError
from lpv_hinf.implement.table import (
    FORMAT,
    ScheduleTable,
    grid_shape,
    identity_prefilter_sos,
    identity_prefilter_ss,
    read_table,
    validate_table,
    write_table,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "schedule_table.md"

FIXED = {
    "motor_inertia": 9.679e-3,
    "gear_ratio": 237.38,
    "damping": 2006.6,
    "motor_friction": 9.842e-3,
    "link_friction": 11.09,
    "torque_constant": 1.053589,
    "current_limit": 20.0,
}
JL = np.array([928.2, 1547.0, 2475.2])
K = np.array([1.69e6, 2.05e6, 2.41e6, 2.77e6])
FAILED = (2, 0)  # the one failed point of the gridded fixture


def _plant(jl: np.ndarray, k: np.ndarray) -> dict:
    plant = dict(FIXED)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(jl, k, indexing="ij")
    return plant


def _sos(shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """Two stable sections per point: a complex pair and a real pair."""
    r = 0.5 + 0.4 * rng.random(shape)
    th = 0.3 * rng.random(shape)
    sec0 = np.stack([1 + rng.random(shape), rng.random(shape), rng.random(shape),
                     np.ones(shape), -2 * r * np.cos(th), r**2], axis=-1)  # fmt: skip
    p1, p2 = 0.9 * rng.random(shape), -0.5 * rng.random(shape)
    sec1 = np.stack([np.ones(shape), rng.random(shape), np.zeros(shape),
                     np.ones(shape), -(p1 + p2), p1 * p2], axis=-1)  # fmt: skip
    return np.stack([sec0, sec1], axis=-2)


def _prefilter(shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    """A first-order lag with unit DC gain (pole p, b0 + b1 = 1 - p), then an identity section."""
    p = 0.5 + 0.45 * rng.random(shape)
    b0 = (1 - p) * rng.random(shape)
    one, zero = np.ones(shape), np.zeros(shape)
    sec0 = np.stack([b0, 1 - p - b0, zero, one, -p, zero], axis=-1)
    sec1 = np.stack([one, zero, zero, one, zero, zero], axis=-1)
    return np.stack([sec0, sec1], axis=-2)


def _genplant(shape: tuple[int, ...], rng: np.random.Generator, *, n: int = 4) -> dict:
    """Random generalized plants (2 + 1 inputs, 2 + 1 outputs) of order n - 1 or n, zero-padded to n."""
    order = rng.integers(n - 1, n + 1, size=shape)
    A, B = np.zeros(shape + (n, n)), np.zeros(shape + (n, 3))
    C, D = np.zeros(shape + (3, n)), rng.random(shape + (3, 3))
    for idx in np.ndindex(*shape):
        o = order[idx]
        A[idx][:o, :o] = -np.eye(o) + 0.1 * rng.random((o, o))
        B[idx][:o] = rng.random((o, 3))
        C[idx][:, :o] = rng.random((3, o))
    return {"A": A, "B": B, "C": C, "D": D, "order": order, "nmeas": 1, "ncon": 1}


def make_gridded() -> ScheduleTable:
    rng = np.random.default_rng(0)
    shape = (JL.size, K.size)
    vel, pos = _sos(shape, rng), _sos(shape, rng)
    vel[FAILED] = np.nan  # a failed point may hold NaN coefficients
    pos[FAILED] = np.nan
    status = np.zeros(shape, np.int8)
    status[FAILED] = 1
    reason = np.full(shape, "", dtype=object)
    reason[FAILED] = "LMI infeasible at every level (CLARABEL)"
    gamma = rng.random(shape) + 1.0
    gamma[FAILED] = np.nan
    gp = _genplant(shape, rng)
    gp["A"][FAILED] = np.nan  # a failed point's plant may be NaN
    pf = _prefilter(shape, rng)
    pf[FAILED] = np.nan
    return ScheduleTable(
        sample_time=5e-4,
        method="gridded",
        parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": JL.copy(), "stiffness": K.copy()},
        plant=_plant(JL, K),
        velocity_sos=vel,
        position_sos=pos,
        velocity_ss=None,
        position_ss=None,
        vertex_coordinates=None,
        point_data={
            "velocity/gamma": gamma,
            "velocity/gamma_opt": gamma / 1.15,
            "position/gamma": gamma * 2,
        },  # fmt: skip
        status=status,
        status_reason=reason.astype(str),
        verification={
            "stable": status == 0,
            "zeta_min": rng.random(shape),
            "note": np.full(shape, "ok"),
        },  # fmt: skip
        verification_attrs={"zeta_threshold": 0.3, "refine": 4, "strict": True, "solver": "CLARABEL"},
        provenance={
            "created_by": "lpv_hinf 0.1.0",
            "solver": "CLARABEL",
            "specs": '{"rise_time": 0.112}',
            "grid_file": 'name = "paper"\n',
            "weights": "zero-preserving",
        },  # fmt: skip
        genplant={"velocity": gp, "position": _genplant(shape, rng, n=5)},
        velocity_prefilter_sos=pf,
        position_prefilter_sos=identity_prefilter_sos(shape),
    )


def make_polytopic() -> ScheduleTable:
    rng = np.random.default_rng(1)
    jl, k = JL, K[:2]
    nx, lead = 3, (2, 2)

    def ss():
        return {"A": 0.5 * rng.random(lead + (nx, nx)), "B": rng.random(lead + (nx, 1)),
                "C": rng.random(lead + (1, nx)), "D": rng.random(lead + (1, 1))}  # fmt: skip

    return ScheduleTable.polytopic(
        sample_time=1e-3,
        parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": jl, "stiffness": k},
        plant=_plant(jl, k),
        velocity_ss=ss(),
        position_ss=ss(),
        vertex_coordinates="multilinear in (1/link_inertia, stiffness)",
        point_data={"velocity/gamma": rng.random((3, 2))},
        provenance={"solver": "SCS"},
    )


def assert_tables_equal(a: ScheduleTable, b: ScheduleTable) -> None:
    assert a.sample_time == b.sample_time
    assert a.method == b.method
    assert a.parameter_names == b.parameter_names
    assert a.vertex_coordinates == b.vertex_coordinates
    assert a.provenance == b.provenance
    assert a.verification_attrs == b.verification_attrs
    for d1, d2 in [(a.axes, b.axes), (a.plant, b.plant), (a.point_data, b.point_data),
                   (a.verification, b.verification)]:  # fmt: skip
        assert d1.keys() == d2.keys()
        for key in d1:
            np.testing.assert_array_equal(d1[key], d2[key], err_msg=key)
    for name in ("velocity_sos", "position_sos", "velocity_prefilter_sos", "position_prefilter_sos"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)
    for name in ("velocity_ss", "position_ss", "velocity_prefilter_ss", "position_prefilter_ss"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None)
        if x is not None:
            assert x.keys() == y.keys()
            for key in x:
                np.testing.assert_array_equal(x[key], y[key])
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.status_reason, b.status_reason)
    assert a.genplant.keys() == b.genplant.keys()
    for loop in a.genplant:
        assert a.genplant[loop].keys() == b.genplant[loop].keys()
        for key in a.genplant[loop]:
            np.testing.assert_array_equal(a.genplant[loop][key], b.genplant[loop][key], err_msg=key)


@pytest.fixture
def gridded_file(tmp_path: Path) -> Path:
    path = tmp_path / "table.h5"
    write_table(path, make_gridded())
    return path


def raises(text: str):
    """``pytest.raises(TableFormatError)`` whose message contains ``text`` literally."""
    return pytest.raises(TableFormatError, match=re.escape(text))


def edit(path: Path, change) -> None:
    with h5py.File(path, "r+") as f:
        change(f)


def replace_dataset(f: h5py.File, name: str, data) -> None:
    del f[name]
    f.create_dataset(name, data=data)


# ------------------------------------------------------------------ round trips


def test_gridded_round_trip_preserves_every_field(gridded_file: Path) -> None:
    t = make_gridded()
    back = read_table(gridded_file)
    assert_tables_equal(t, back)
    assert grid_shape(back) == (3, 4)
    assert back.velocity_sos.shape == (3, 4, 2, 6)
    assert back.status.dtype == np.int8
    assert isinstance(back.plant["gear_ratio"], float)
    assert np.isnan(back.velocity_sos[FAILED]).all()
    assert back.status_reason[FAILED].startswith("LMI infeasible")


def test_polytopic_round_trip(tmp_path: Path) -> None:
    t = make_polytopic()
    path = tmp_path / "poly.h5"
    write_table(path, t)
    back = read_table(path)
    assert_tables_equal(t, back)
    assert back.velocity_ss["A"].shape == (2, 2, 3, 3)
    assert back.provenance["created_by"].startswith("lpv_hinf ")
    assert grid_shape(back) == (3, 2)
    with h5py.File(path, "r") as f:
        assert f["velocity/ss"].attrs["vertex_coordinates"] == t.vertex_coordinates


def test_root_attributes_follow_design(gridded_file: Path) -> None:
    with h5py.File(gridded_file, "r") as f:
        a = f.attrs
        assert a["format"] == "lpv-hinf-schedule"
        assert a["format_version"] == 2 and np.issubdtype(a["format_version"].dtype, np.integer)
        assert a["sample_time"] == 5e-4
        assert a["method"] == "gridded"
        assert list(a["parameter_names"]) == ["link_inertia", "stiffness"]
        assert a["created_by"] == "lpv_hinf 0.1.0"
        assert a["weights"] == "zero-preserving"
        assert f["axes/stiffness"].dtype == np.float64
        assert f["plant/damping"].shape == ()
        assert f["plant/stiffness"].shape == (3, 4)
        assert f["status"].dtype == np.int8
        assert f["velocity/gamma"].shape == (3, 4)


def test_extra_content_is_ignored(gridded_file: Path) -> None:
    def add(f):
        f.attrs["extra_number"] = 3.0
        f.create_group("extra").create_dataset("x", data=[1, 2])
        f["velocity"].create_group("notes")

    edit(gridded_file, add)
    back = read_table(gridded_file)
    assert "extra_number" not in back.provenance
    assert_tables_equal(make_gridded(), back)


# ------------------------------------------------------------------ atomic write


def test_failure_mid_write_leaves_existing_file_and_no_temp(gridded_file: Path, monkeypatch) -> None:
    before = gridded_file.read_bytes()
    real = table_mod._write_contents

    def crash(f, table):
        real(f, table)  # the temp file is fully written ...
        assert any(p.name.endswith(".tmp") for p in gridded_file.parent.iterdir())
        raise RuntimeError("disk full")  # ... and then the write fails

    monkeypatch.setattr(table_mod, "_write_contents", crash)
    with pytest.raises(RuntimeError, match="disk full"):
        write_table(gridded_file, make_polytopic())
    assert gridded_file.read_bytes() == before
    assert sorted(p.name for p in gridded_file.parent.iterdir()) == ["table.h5"]
    assert read_table(gridded_file).method == "gridded"


def test_failure_in_replace_leaves_no_temp(gridded_file: Path, monkeypatch) -> None:
    before = gridded_file.read_bytes()

    def boom(src, dst):
        raise OSError("rename failed")

    monkeypatch.setattr(table_mod.os, "replace", boom)
    with pytest.raises(OSError, match="rename failed"):
        write_table(gridded_file, make_polytopic())
    monkeypatch.undo()
    assert gridded_file.read_bytes() == before
    assert sorted(p.name for p in gridded_file.parent.iterdir()) == ["table.h5"]


def test_invalid_table_is_not_written(tmp_path: Path) -> None:
    t = make_gridded()
    t.velocity_sos[0, 0, 0, 5] = 1.5
    path = tmp_path / "bad.h5"
    with pytest.raises(TableFormatError, match=r"refusing to write .*bad\.h5: ") as err:
        write_table(path, t)
    assert "/velocity/sos[0, 0] section 0 is unstable" in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_write_replaces_existing_file_with_normal_permissions(gridded_file: Path) -> None:
    write_table(gridded_file, make_polytopic())
    assert read_table(gridded_file).method == "polytopic"
    umask = os.umask(0)
    os.umask(umask)
    assert gridded_file.stat().st_mode & 0o777 == 0o666 & ~umask


# ------------------------------------------------------------------ schema failures


def test_truncated_file(gridded_file: Path) -> None:
    data = gridded_file.read_bytes()
    gridded_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(TableFormatError, match="truncated"):
        read_table(gridded_file)


def test_not_an_hdf5_file_and_missing_file(tmp_path: Path) -> None:
    text = tmp_path / "table.h5"
    text.write_text("hello")
    with pytest.raises(TableFormatError, match="not an HDF5 file"):
        read_table(text)
    with pytest.raises(TableFormatError, match="no such file"):
        read_table(tmp_path / "missing.h5")


def test_wrong_format_string(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f.attrs.__setitem__("format", "x"))
    with raises("format is 'x', expected 'lpv-hinf-schedule'"):
        read_table(gridded_file)


def test_unknown_format_version(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f.attrs.__setitem__("format_version", np.int64(3)))
    with raises("format_version 3 not supported (this reader knows 1, 2)"):
        read_table(gridded_file)


def test_version_1_table_reads_with_identity_prefilters(gridded_file: Path, tmp_path: Path) -> None:
    # a version-1 file (no prefilter datasets) still loads; both loops get F = 1
    def to_v1(f):
        f.attrs["format_version"] = np.int64(1)
        del f["velocity/prefilter_sos"], f["position/prefilter_sos"]

    edit(gridded_file, to_v1)
    back = read_table(gridded_file)
    expected = make_gridded()
    expected.velocity_prefilter_sos = identity_prefilter_sos((3, 4))
    assert_tables_equal(back, expected)
    assert back.position_prefilter_sos.shape == (3, 4, 1, 6)
    np.testing.assert_array_equal(
        back.position_prefilter_sos[..., 0, :], np.tile([1, 0, 0, 1, 0, 0], (3, 4, 1))
    )
    poly = tmp_path / "poly.h5"
    write_table(poly, make_polytopic())

    def poly_v1(f):
        f.attrs["format_version"] = np.int64(1)
        del f["velocity/prefilter_ss"], f["position/prefilter_ss"]

    edit(poly, poly_v1)
    pf = read_table(poly).velocity_prefilter_ss
    assert pf["A"].shape == (2, 2, 0, 0) and np.all(pf["D"] == 1.0)


def test_version_2_needs_the_prefilters(gridded_file: Path, tmp_path: Path) -> None:
    edit(gridded_file, lambda f: f.__delitem__("position/prefilter_sos"))
    with raises("/position/prefilter_sos (format version 2) missing"):
        read_table(gridded_file)
    poly = tmp_path / "poly.h5"
    write_table(poly, make_polytopic())
    edit(poly, lambda f: f.__delitem__("velocity/prefilter_ss"))
    with raises("/velocity/prefilter_ss (format version 2) missing"):
        read_table(poly)


def test_prefilter_round_trip_and_layout(gridded_file: Path) -> None:
    with h5py.File(gridded_file, "r") as f:
        assert f["velocity/prefilter_sos"].shape == (3, 4, 2, 6)
        assert f["position/prefilter_sos"].shape == (3, 4, 1, 6)
    back = read_table(gridded_file)
    np.testing.assert_array_equal(back.velocity_prefilter_sos, make_gridded().velocity_prefilter_sos)
    assert "velocity/prefilter_sos" not in back.point_data  # reserved, not point data


@pytest.mark.parametrize(
    "row, text",
    [
        ([0.2, 0.2, 0.0, 1.0, -0.5, 0.0], "section 0 has DC gain 0.8, expected 1"),
        ([0.5, 0.5, 0.0, 1.0, -1.0, 0.0], "section 0 is unstable"),  # an integrator: not for F
        ([1.0, 0.5, 0.0, 1.0, -1.5, 0.0], "section 0 is unstable"),
        ([np.nan, 0.5, 0.0, 1.0, -0.5, 0.0], "contains NaN"),
    ],
)
def test_bad_prefilter_section_is_named(row, text) -> None:
    t = make_gridded()
    t.velocity_prefilter_sos[1, 2, 0] = row
    with raises("/velocity/prefilter_sos[1, 2]"):
        validate_table(t)
    with raises(text):
        validate_table(t)


def test_prefilter_of_the_other_method_is_refused() -> None:
    t = make_gridded()
    t.velocity_prefilter_ss = identity_prefilter_ss(2)
    with raises("/velocity/prefilter_ss given but method is 'gridded'"):
        validate_table(t)
    p = make_polytopic()
    p.position_prefilter_sos = identity_prefilter_sos((3, 2))
    with raises("/position/prefilter_sos given but method is 'polytopic'"):
        validate_table(p)


def test_polytopic_prefilter_round_trip_and_checks(tmp_path: Path) -> None:
    # F(z) = (1 - p) / (z - p) at every vertex, a different pole per vertex: DC gain 1
    p = make_polytopic()
    poles = np.array([[0.5, 0.6], [0.7, 0.8]])
    pf = {"A": poles[..., None, None], "B": np.ones((2, 2, 1, 1)),
          "C": (1 - poles)[..., None, None], "D": np.zeros((2, 2, 1, 1))}  # fmt: skip
    p.velocity_prefilter_ss = pf
    path = tmp_path / "poly.h5"
    write_table(path, p)
    back = read_table(path)
    assert_tables_equal(p, back)
    assert back.position_prefilter_ss["A"].shape == (2, 2, 0, 0)  # F = 1 by default
    p.velocity_prefilter_ss["C"] = p.velocity_prefilter_ss["C"] * 1.1
    with raises("/velocity/prefilter_ss[0, 0] has DC gain 1.1"):
        validate_table(p)
    p.velocity_prefilter_ss["A"] = p.velocity_prefilter_ss["A"] + 0.25  # vertex [1, 1]: pole 1.05
    p.velocity_prefilter_ss["C"] = 1 - p.velocity_prefilter_ss["A"]
    with raises("/velocity/prefilter_ss/A[1, 1] is not stable"):
        validate_table(p)


def test_table_without_genplant_reads(gridded_file: Path) -> None:
    # the generalized plants are optional (tables written before they existed have none)
    def drop(f):
        del f["velocity/genplant"], f["position/genplant"]

    edit(gridded_file, drop)
    assert read_table(gridded_file).genplant == {}


@pytest.mark.parametrize(
    "change, text",
    [
        (lambda f: f["velocity/genplant/order"].__setitem__((0, 0), 7), "/velocity/genplant/order[0, 0] = 7"),
        (lambda f: f["velocity/genplant/A"].__setitem__((1, 1, 0, 3), np.nan), "/velocity/genplant/A[1, 1]"),
        (lambda f: f["velocity/genplant"].attrs.__delitem__("nmeas"), "attribute nmeas missing"),
        (lambda f: f["position/genplant"].attrs.__setitem__("ncon", 3), "leave no exogenous input"),
        (lambda f: replace_dataset(f, "velocity/genplant/B", np.zeros((3, 4, 4, 2))), "2 inputs from B"),
        (lambda f: replace_dataset(f, "velocity/genplant/order", np.zeros((3, 4))), "expected integers"),
    ],
)
def test_bad_genplant_is_named(gridded_file: Path, change, text) -> None:
    edit(gridded_file, change)
    with raises(text):
        read_table(gridded_file)


def test_genplant_padding_must_be_zero(gridded_file: Path) -> None:
    t = make_gridded()
    idx = next(i for i in np.ndindex(3, 4) if t.genplant["velocity"]["order"][i] == 3 and i != FAILED)
    edit(gridded_file, lambda f: f["velocity/genplant/C"].__setitem__(idx + (0, 3), 1.0))
    with raises(f"/velocity/genplant/C[{idx[0]}, {idx[1]}] is not zero beyond the point's order 3"):
        read_table(gridded_file)


def test_message_starts_with_the_path(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f.attrs.__setitem__("format", "x"))
    with pytest.raises(TableFormatError) as err:
        read_table(gridded_file)
    assert str(err.value).startswith(f"{gridded_file}: ")


def test_nan_coefficient_at_an_ok_point(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["velocity/sos"].__setitem__((1, 2, 0, 1), np.nan))
    with raises("/velocity/sos[1, 2] contains NaN"):
        read_table(gridded_file)


def test_nan_is_allowed_at_a_failed_point_only(gridded_file: Path) -> None:
    # make_gridded() already has NaN at FAILED; marking it ok must be rejected
    edit(gridded_file, lambda f: f["status"].__setitem__(FAILED, 0))
    with raises("/velocity/sos[2, 0] contains NaN"):
        read_table(gridded_file)


def test_a0_not_one(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["position/sos"].__setitem__((0, 3, 1, 3), 2.0))
    with raises("/position/sos[0, 3] section 1 has a0 != 1"):
        read_table(gridded_file)


def test_unstable_section(gridded_file: Path) -> None:
    # a1 = -2.1, a2 = 0.9: |a1| >= 1 + a2, a real pole outside the unit circle
    edit(gridded_file, lambda f: f["velocity/sos"].__setitem__((1, 3, 1, slice(4, 6)), [-2.1, 0.9]))
    with raises("/velocity/sos[1, 3] section 1 is unstable"):
        read_table(gridded_file)


def test_unstable_section_complex_pair(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["velocity/sos"].__setitem__((0, 1, 0, 5), 1.0))  # |a2| = 1
    with pytest.raises(TableFormatError, match=r"/velocity/sos\[0, 1\] section 0 is unstable .*\|a2\| >= 1"):
        read_table(gridded_file)


def test_axis_not_strictly_increasing(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: replace_dataset(f, "axes/stiffness", K[[0, 2, 1, 3]]))
    with pytest.raises(TableFormatError, match="/axes/stiffness is not strictly increasing"):
        read_table(gridded_file)


def test_wrong_sos_shape(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: replace_dataset(f, "velocity/sos", np.zeros((3, 4, 2, 5))))
    with raises("/velocity/sos has shape (3, 4, 2, 5), expected grid shape (3, 4) + (n, 6)"):
        read_table(gridded_file)


def test_missing_sos(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["position"].__delitem__("sos"))
    with raises("/position/sos missing"):
        read_table(gridded_file)


def test_missing_plant_parameter(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["plant"].__delitem__("damping"))
    with pytest.raises(TableFormatError, match="/plant/damping missing"):
        read_table(gridded_file)


def test_plant_array_of_wrong_shape(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: replace_dataset(f, "plant/motor_friction", np.full((4, 3), 0.01)))
    with raises("/plant/motor_friction has shape (4, 3), expected () (fixed) or the grid shape (3, 4)"):
        read_table(gridded_file)


def test_plant_must_match_scheduling_axis(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["plant/stiffness"].__setitem__((1, 2), 1.0))
    with raises("/plant/stiffness[1, 2] = 1.0 differs from /axes/stiffness[2]"):
        read_table(gridded_file)


def test_non_physical_plant_value(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: replace_dataset(f, "plant/gear_ratio", -1.0))
    with raises("/plant/gear_ratio must be > 0, got -1.0"):
        read_table(gridded_file)


def test_non_finite_sample_time(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f.attrs.__setitem__("sample_time", np.nan))
    with pytest.raises(TableFormatError, match="sample_time must be a finite number > 0"):
        read_table(gridded_file)


def test_unknown_method(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f.attrs.__setitem__("method", "magic"))
    with pytest.raises(TableFormatError, match="method is 'magic', expected 'gridded' or 'polytopic'"):
        read_table(gridded_file)


def test_failed_point_needs_a_reason(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["status_reason"].__setitem__(FAILED, ""))
    with raises("/status_reason[2, 0] is empty but /status[2, 0] = 1"):
        read_table(gridded_file)


def test_status_values(gridded_file: Path) -> None:
    edit(gridded_file, lambda f: f["status"].__setitem__((0, 0), 3))
    with raises("/status[0, 0] = 3, expected 0 (ok) or 1 (failed)"):
        read_table(gridded_file)


def test_polytopic_vertex_shape_and_coordinates(tmp_path: Path) -> None:
    t = make_polytopic()
    t.velocity_ss["B"] = t.velocity_ss["B"][0]
    with raises("/velocity/ss/B has shape (2, 3, 1), expected vertex shape (2, 2)"):
        validate_table(t)
    path = tmp_path / "poly.h5"
    write_table(path, make_polytopic())
    edit(path, lambda f: f["velocity/ss"].attrs.__delitem__("vertex_coordinates"))
    with pytest.raises(TableFormatError, match="/velocity/ss attribute vertex_coordinates missing"):
        read_table(path)


def test_polytopic_vertices_must_be_finite() -> None:
    t = make_polytopic()
    t.position_ss["A"][1, 0, 0, 0] = np.inf
    with raises("/position/ss/A[1, 0] contains inf"):
        validate_table(t)


def test_gridded_constructor_defaults() -> None:
    t = make_gridded()
    g = ScheduleTable.gridded(
        sample_time=t.sample_time, parameter_names=t.parameter_names, axes=t.axes, plant=t.plant,
        velocity_sos=np.where(np.isnan(t.velocity_sos), t.velocity_sos[0, 0], t.velocity_sos),
        position_sos=t.position_sos,
    )  # fmt: skip
    assert g.status.shape == (3, 4) and not g.status.any()
    assert g.provenance["created_by"].startswith("lpv_hinf")
    # no prefilter given: F = 1, one identity section at every point
    np.testing.assert_array_equal(g.velocity_prefilter_sos, identity_prefilter_sos((3, 4)))
    np.testing.assert_array_equal(g.position_prefilter_sos, identity_prefilter_sos((3, 4)))
    with raises("/position/sos[2, 0] contains NaN"):
        validate_table(g)


# ------------------------------------------------------------------ the documented plain-h5py read


def _doc_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


def test_plain_h5py_read_following_the_doc(gridded_file: Path) -> None:
    namespace: dict = {}
    exec(next(b for b in _doc_blocks() if "def read_schedule" in b), namespace)
    raw = namespace["read_schedule"](str(gridded_file))
    t = make_gridded()
    assert raw["parameter_names"] == list(t.parameter_names)
    assert raw["sample_time"] == t.sample_time and raw["method"] == "gridded"
    np.testing.assert_array_equal(raw["axes"]["stiffness"], K)
    np.testing.assert_array_equal(raw["velocity_sos"], t.velocity_sos)
    np.testing.assert_array_equal(raw["plant"]["link_inertia"], t.plant["link_inertia"])
    assert raw["plant"]["damping"] == FIXED["damping"]
    np.testing.assert_array_equal(raw["status"], t.status)
    assert raw["status_reason"][FAILED] == t.status_reason[FAILED]
    # the sos rows run as they are with scipy: the sections are stable, the response bounded
    u = scipy.signal.sosfilt(raw["velocity_sos"][1, 2], np.ones(2000))
    assert np.isfinite(u).all() and abs(u[-1] - u[-2]) < 1e-9


def test_doc_names_every_dataset_the_writer_creates(gridded_file: Path, tmp_path: Path) -> None:
    doc = DOC.read_text()
    poly = tmp_path / "poly.h5"
    write_table(poly, make_polytopic())
    seen: set[str] = set()
    for path in (gridded_file, poly):
        with h5py.File(path, "r") as f:
            seen.update(f.attrs)
            f.visit(seen.add)
    point_data = {"velocity/gamma", "velocity/gamma_opt", "position/gamma"}
    verification = {f"verification/{n}" for n in ("stable", "zeta_min", "note")}
    provenance = {"solver", "specs", "grid_file", "weights"}
    for name in sorted(seen - point_data - verification - provenance):
        # documented once for both loops
        name = name.replace("position/ss/", "velocity/ss/").replace("position/genplant", "velocity/genplant")
        name = name.replace("position/prefilter_ss", "velocity/prefilter_ss")
        group, _, leaf = name.partition("/")
        if group in ("axes", "plant") and leaf:  # documented as /axes/<name>, /plant/<name>
            assert f"`/{group}/<name>`" in doc and (group == "axes" or f"`{leaf}`" in doc), name
        else:
            assert f"`{name}`" in doc or f"`/{name}`" in doc, name
    assert FORMAT in doc


def test_genplant_snippet_of_the_doc(gridded_file: Path) -> None:
    namespace: dict = {}
    exec(next(b for b in _doc_blocks() if "def genplant_at" in b), namespace)
    t = make_gridded()
    for loop in ("velocity", "position"):
        gp = t.genplant[loop]
        for idx in ((0, 0), (1, 3)):
            P, nmeas, ncon = namespace["genplant_at"](str(gridded_file), loop, idx)
            o = gp["order"][idx]
            assert (nmeas, ncon) == (1, 1) and P.nstates == o
            np.testing.assert_array_equal(P.A, gp["A"][idx][:o, :o])
            np.testing.assert_array_equal(P.C, gp["C"][idx][:, :o])
            np.testing.assert_array_equal(P.D, gp["D"][idx])
