"""Tests of lpv_hinf.model.workspace: arm -> axis inertia, its range and rate -> grid file."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import tomllib

from lpv_hinf.errors import LpvHinfError, ParameterError
from lpv_hinf.model.axis import PHYSICAL_NAMES
from lpv_hinf.model.workspace import (
    ARM6_PATH,
    Arm,
    Body,
    Joint,
    arm_from_mapping,
    axis_inertia,
    example_trajectory,
    inertia_gradient,
    inertia_range,
    inertia_rate,
    inertia_rate_bound,
    inertia_trajectory,
    load_arm,
    write_grid,
)

HALF_PI = math.pi / 2

# Fixed axis parameters for the grid-file tests (the paper's axis, rounded).
AXIS = {
    "motor_inertia": 9.679e-3,
    "link_inertia": 1547.0,
    "gear_ratio": 237.38,
    "stiffness": 2.413e6,
    "damping": 2006.6,
    "motor_friction": 9.842e-3,
    "link_friction": 11.09,
    "torque_constant": 1.053589,
}


def _joint(a=0.0, alpha=0.0, d=0.0, offset=0.0, rng=(-math.pi, math.pi), vmax=1.0, body=None) -> Joint:
    return Joint(a, alpha, d, offset, rng[0], rng[1], vmax, body if body is not None else Body(0.0))


@pytest.fixture(scope="module")
def arm6() -> Arm:
    return load_arm(ARM6_PATH)


@pytest.fixture(scope="module")
def arm6_doc() -> dict:
    return tomllib.loads(ARM6_PATH.read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------
# hand-checkable arms
# ----------------------------------------------------------------------------


def test_point_mass_on_horizontal_link_is_m_r2_plus_izz():
    m, r, izz = 12.0, 0.8, 0.35
    arm = Arm((_joint(a=r, body=Body(m, (0.0, 0.0, 0.0), (0.2, 0.25, izz))),))
    for q1 in (-2.0, 0.0, 1.3):
        assert axis_inertia(arm, [q1]) == pytest.approx(m * r**2 + izz, rel=1e-12)


def test_payload_counts_like_a_body_on_the_last_frame():
    m, r, c = 5.0, 0.6, 0.2
    bare = Arm((_joint(a=r),), payload=Body(m, (c, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert axis_inertia(bare, [0.4]) == pytest.approx(m * (r + c) ** 2, rel=1e-12)


def test_scara_two_link_matches_the_textbook_formula():
    a1, a2, c1, c2 = 0.7, 0.5, 0.3, 0.2
    m1, m2, i1, i2 = 20.0, 8.0, 0.9, 0.25
    arm = Arm(
        (
            _joint(a=a1, body=Body(m1, (c1 - a1, 0.0, 0.0), (0.5, 0.5, i1))),
            _joint(a=a2, body=Body(m2, (c2 - a2, 0.0, 0.0), (0.15, 0.15, i2))),
        )
    )
    q2 = np.linspace(-3.0, 3.0, 13)
    poses = np.column_stack([np.full_like(q2, 0.7), q2])
    expected = i1 + m1 * c1**2 + i2 + m2 * (a1**2 + c2**2 + 2 * a1 * c2 * np.cos(q2))
    np.testing.assert_allclose(axis_inertia(arm, poses), expected, rtol=1e-12)
    # the second joint sees only the second link, whatever the pose
    arm2 = dataclasses.replace(arm, axis=2)
    np.testing.assert_allclose(axis_inertia(arm2, poses), i2 + m2 * c2**2, rtol=1e-12)


def test_vertical_link_on_a_turntable_matches_a_hand_formula():
    # Joint 1 about the vertical with a shoulder offset r0; joint 2 horizontal (alpha1 = pi/2),
    # link 2 of length L: a rod of mass M (inertia I about its transverse axes) and a point
    # mass m at its end.  x2 = cos(q2) x0 + sin(q2) z0, so the radii are r0 + L cos(q2) and
    # r0 + L/2 cos(q2), and the rod's own inertia about the vertical is I cos(q2)^2.
    r0, L, M, m, I = 0.4, 1.2, 30.0, 15.0, 3.6
    arm = Arm(
        (_joint(a=r0, alpha=HALF_PI), _joint(a=L, body=Body(M, (-L / 2, 0.0, 0.0), (0.0, I, I)))),
        payload=Body(m),
    )
    q2 = np.linspace(-1.5, 1.5, 11)
    poses = np.column_stack([np.zeros_like(q2), q2])
    expected = m * (r0 + L * np.cos(q2)) ** 2 + M * (r0 + L / 2 * np.cos(q2)) ** 2 + I * np.cos(q2) ** 2
    np.testing.assert_allclose(axis_inertia(arm, poses), expected, rtol=1e-12)


# ----------------------------------------------------------------------------
# an independent check on the full arm: kinetic energy by finite differences
# ----------------------------------------------------------------------------


def _frames(arm: Arm, q: np.ndarray) -> list[np.ndarray]:
    """Homogeneous transforms of frames 1..n, written independently with numpy."""
    T, out = np.eye(4), []
    for j, qi in zip(arm.joints, q):
        th = qi + j.theta_offset
        c, s = np.cos(th), np.sin(th)
        rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        tz = np.eye(4)
        tz[2, 3] = j.d
        tx = np.eye(4)
        tx[0, 3] = j.a
        c, s = np.cos(j.alpha), np.sin(j.alpha)
        rx = np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])
        T = T @ rz @ tz @ tx @ rx
        out.append(T)
    return out


def _twice_kinetic_energy(arm: Arm, q: np.ndarray, k: int, h: float = 1e-6) -> float:
    """2 KE when joint k (1-based) turns at 1 rad/s and the others stand still."""
    dq = np.zeros(arm.n)
    dq[k - 1] = h
    fp, fm, f0 = _frames(arm, q + dq), _frames(arm, q - dq), _frames(arm, q)
    bodies = [(i, j.link) for i, j in enumerate(arm.joints)]
    if arm.payload is not None:
        bodies.append((arm.n - 1, arm.payload))
    total = 0.0
    for i, body in bodies:
        com = np.array(body.com)
        v = (fp[i][:3, :3] @ com + fp[i][:3, 3] - fm[i][:3, :3] @ com - fm[i][:3, 3]) / (2 * h)
        R = f0[i][:3, :3]
        W = (fp[i][:3, :3] - fm[i][:3, :3]) / (2 * h) @ R.T  # skew(omega)
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        total += body.mass * v @ v + w @ R @ np.array(body.inertia) @ R.T @ w
    return float(total)


@pytest.mark.parametrize("axis", [1, 2, 3])
def test_arm6_inertia_equals_twice_the_kinetic_energy_at_unit_speed(arm6, axis):
    arm = dataclasses.replace(arm6, axis=axis)
    rng = np.random.default_rng(7)
    for _ in range(4):
        q = arm.lower + rng.random(arm.n) * (arm.upper - arm.lower)
        assert axis_inertia(arm, q) == pytest.approx(_twice_kinetic_energy(arm, q, axis), rel=1e-7)


def test_inertia_does_not_depend_on_the_axis_own_angle_or_the_inboard_joints(arm6):
    q = 0.5 * (arm6.lower + arm6.upper) + 0.1
    ref = axis_inertia(arm6, q)
    for q1 in (-2.5, 0.0, 2.0):
        q2 = q.copy()
        q2[0] = q1
        assert axis_inertia(arm6, q2) == pytest.approx(ref, rel=1e-13)
    assert abs(inertia_gradient(arm6, q)[0]) < 1e-12 * ref


def test_symbolic_input_gives_a_casadi_expression(arm6):
    q = ca.SX.sym("q", arm6.n)
    expr = axis_inertia(arm6, q)
    assert isinstance(expr, ca.SX)
    f = ca.Function("f", [q], [expr, ca.gradient(expr, q)])
    q0 = np.array([0.0, 0.3, 0.1, 0.2, -0.4, 1.0])
    J, g = f(q0)
    assert float(J) == pytest.approx(axis_inertia(arm6, q0), rel=1e-13)
    np.testing.assert_allclose(np.asarray(g).ravel(), inertia_gradient(arm6, q0), rtol=1e-12, atol=1e-9)


def test_gradient_matches_finite_differences(arm6):
    q0 = np.array([0.2, 0.4, 0.0, 0.7, 0.3, -1.0])
    h = 1e-6
    fd = [(axis_inertia(arm6, q0 + h * e) - axis_inertia(arm6, q0 - h * e)) / (2 * h) for e in np.eye(6)]
    np.testing.assert_allclose(inertia_gradient(arm6, q0), fd, rtol=1e-6, atol=1e-4)


# ----------------------------------------------------------------------------
# range and rate over the workspace
# ----------------------------------------------------------------------------


def test_arm6_range_covers_the_paper_nominal_inertia(arm6):
    r = inertia_range(arm6)
    assert r.min < 1547.0 < r.max
    assert 600.0 < r.min < 900.0
    assert 2000.0 < r.max < 2500.0
    for q, value in ((r.argmin_q, r.min), (r.argmax_q, r.max)):
        assert np.all(q >= arm6.lower) and np.all(q <= arm6.upper)
        assert axis_inertia(arm6, q) == pytest.approx(value, rel=1e-12)


def test_range_encloses_fresh_samples_and_is_deterministic(arm6):
    r = inertia_range(arm6)
    rng = np.random.default_rng(12345)
    poses = arm6.lower + rng.random((3000, arm6.n)) * (arm6.upper - arm6.lower)
    vals = axis_inertia(arm6, poses)
    assert vals.min() >= r.min - 1e-9 and vals.max() <= r.max + 1e-9
    again = inertia_range(arm6)
    assert (again.min, again.max) == (r.min, r.max)
    np.testing.assert_array_equal(again.argmax_q, r.argmax_q)


def test_range_of_the_scara_arm_is_the_cosine_extremes():
    a1, a2, m2 = 0.7, 0.5, 8.0
    arm = Arm((_joint(a=a1), _joint(a=a2, rng=(-2.0, 1.0), body=Body(m2))))
    r = inertia_range(arm, samples=200)
    assert r.max == pytest.approx(m2 * (a1 + a2) ** 2, rel=1e-9)  # q2 = 0
    assert r.min == pytest.approx(m2 * (a1**2 + a2**2 + 2 * a1 * a2 * math.cos(2.0)), rel=1e-9)
    assert r.argmin_q[1] == pytest.approx(-2.0)


def test_rate_bound_covers_the_example_trajectory(arm6):
    bound = inertia_rate_bound(arm6)
    traj = example_trajectory(arm6, duration=8.0, dt=1e-3)
    J = inertia_trajectory(arm6, traj.t, traj.q)
    dJ = np.diff(J) / np.diff(traj.t)
    assert np.max(np.abs(dJ)) <= bound
    # and the sum of |dJ/dq_j| qdot_max_j at random poses
    rng = np.random.default_rng(3)
    poses = arm6.lower + rng.random((2000, arm6.n)) * (arm6.upper - arm6.lower)
    assert np.max(np.abs(inertia_gradient(arm6, poses)) @ arm6.velocity_limits) <= bound + 1e-9
    # the analytic rate agrees with the finite differences
    rate = inertia_rate(arm6, traj.q, traj.qdot)
    np.testing.assert_allclose(dJ, 0.5 * (rate[1:] + rate[:-1]), atol=2e-3 * bound)


def test_rate_bound_of_a_one_link_arm_by_hand():
    # J(q2) = m (a1 + L cos q2)^2: |dJ/dq2| = 2 m L |sin q2| (a1 + L cos q2), maximal in the box.
    a1, L, m, v = 0.4, 1.0, 10.0, 2.0
    arm = Arm((_joint(a=a1, alpha=HALF_PI), _joint(a=L, rng=(-1.2, 1.2), vmax=v)), payload=Body(m))
    q = np.linspace(-1.2, 1.2, 200001)
    expected = np.max(2 * m * L * np.abs(np.sin(q)) * (a1 + L * np.cos(q))) * v
    assert inertia_rate_bound(arm, samples=100) == pytest.approx(expected, rel=1e-8)


def test_example_trajectory_is_within_limits_and_sweeps_the_range(arm6):
    r = inertia_range(arm6)
    traj = example_trajectory(arm6, duration=6.0, dt=2e-3)
    assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(6.0)
    assert np.all(traj.q >= arm6.lower - 1e-12) and np.all(traj.q <= arm6.upper + 1e-12)
    assert np.all(np.abs(traj.qdot) <= arm6.velocity_limits * (1 + 1e-9))
    assert np.max(np.abs(traj.qdot) / arm6.velocity_limits) > 0.99  # some joint at its limit
    J = inertia_trajectory(arm6, traj.t, traj.q)
    assert J.min() <= r.min + 0.05 * (r.max - r.min)
    assert J.max() >= r.max - 0.05 * (r.max - r.min)
    # smooth: starts at rest, and callable at any time with the same values
    np.testing.assert_allclose(traj.qdot[0], 0.0)
    np.testing.assert_allclose(inertia_trajectory(arm6, traj.t[::50], traj), J[::50], rtol=1e-12)
    np.testing.assert_allclose(traj.velocity(traj.t[123]), traj.qdot[123])
    again = example_trajectory(arm6, duration=6.0, dt=2e-3)
    np.testing.assert_array_equal(again.q, traj.q)


# ----------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------


def _mutated(doc: dict, path: tuple, value) -> dict:
    import copy

    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


@pytest.mark.parametrize(
    "path, value, named",
    [
        (("joint", 1, "link", "mass"), -5.0, "joint[2].link.mass"),
        (("payload", "mass"), -1.0, "payload.mass"),
        (("joint", 2, "range"), [0.6, -0.5], "joint[3].range"),
        (("joint", 0, "velocity_limit"), 0.0, "joint[1].velocity_limit"),
        (("payload", "inertia"), [[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "payload.inertia"),
        (("joint", 3, "link", "inertia"), [1.0, -2.0, 1.0], "joint[4].link.inertia"),
        (("joint", 3, "link", "inertia"), [1.0, 1.0, 5.0], "joint[4].link.inertia"),
        (("joint", 4, "link", "com"), [0.0, 0.1], "joint[5].link.com"),
        (("joint", 0, "lenght"), 0.3, "joint[1].lenght"),
        (("joint", 0, "link", "colour"), "red", "joint[1].link.colour"),
        (("payload_mass",), 3.0, "payload_mass"),
        (("axis",), 7, "axis"),
        (("joint", 1, "a"), "long", "joint[2].a"),
        (("joint", 1, "d"), float("nan"), "joint[2].d"),
    ],
)
def test_bad_arm_input_names_the_key(arm6_doc, path, value, named):
    with pytest.raises(ParameterError, match=named.replace("[", r"\[").replace("]", r"\]")):
        arm_from_mapping(_mutated(arm6_doc, path, value), where="arm6.toml")


def test_load_arm_reports_the_file_and_key(tmp_path):
    text = ARM6_PATH.read_text(encoding="utf-8").replace("mass = 220.0", "mass = -220.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text, encoding="utf-8")
    with pytest.raises(ParameterError, match=r"bad\.toml.*payload\.mass"):
        load_arm(bad)
    with pytest.raises(ParameterError, match="no such arm file"):
        load_arm(tmp_path / "missing.toml")
    (tmp_path / "broken.toml").write_text("axis = = 1\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_arm(tmp_path / "broken.toml")


def test_bad_pose_shape_raises(arm6):
    with pytest.raises(ParameterError, match="q must have shape"):
        axis_inertia(arm6, np.zeros(5))
    with pytest.raises(LpvHinfError):
        example_trajectory(arm6, duration=-1.0)


# ----------------------------------------------------------------------------
# grid file
# ----------------------------------------------------------------------------


def test_write_grid_writes_the_documented_keys(arm6, tmp_path):
    out = write_grid(
        tmp_path / "grid.toml",
        AXIS,
        arm=ARM6_PATH,
        link_inertia_count=9,
        stiffness_range=(1.69e6, 3.14e6),
        stiffness_count=7,
        sample_time=0.0005,
    )
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert set(doc) == {"name", "sample_time", "axis", "schedule", "workspace"}
    assert list(doc["axis"]) == list(PHYSICAL_NAMES)
    assert doc["axis"]["link_inertia"] == 1547.0
    assert list(doc["schedule"]) == ["link_inertia", "stiffness"]
    sj, sk = doc["schedule"]["link_inertia"], doc["schedule"]["stiffness"]
    assert sj["count"] == 9 and sj["spacing"] == "linear"
    r = inertia_range(arm6)
    lo, hi = sj["range"]
    assert lo <= r.min and hi >= r.max  # rounded outward
    assert lo == pytest.approx(r.min, rel=1e-5) and hi == pytest.approx(r.max, rel=1e-5)
    assert sk == {"range": [1.69e6, 3.14e6], "count": 7, "spacing": "linear"}
    ws = doc["workspace"]
    assert ws["source"] == "lpv_hinf/data/arm6.toml"
    bound = inertia_rate_bound(arm6)
    assert bound <= ws["link_inertia_rate"] == pytest.approx(bound, rel=1e-5)
    # deterministic text
    again = write_grid(
        tmp_path / "grid2.toml", AXIS, arm=arm6, sample_time=0.0005, stiffness_range=(1.69e6, 3.14e6)
    )
    assert again.read_text(encoding="utf-8") == out.read_text(encoding="utf-8")


def test_write_grid_without_stiffness_and_with_gear_ratio_given_apart(arm6, tmp_path):
    params = {k: v for k, v in AXIS.items() if k not in ("gear_ratio", "link_inertia")}
    out = write_grid(
        tmp_path / "g.toml",
        params,
        arm=arm6,
        gear_ratio=100.0,
        link_inertia_range=(700.0, 2400.0),
        link_inertia_rate=5000.0,
    )
    doc = tomllib.loads(out.read_text(encoding="utf-8"))
    assert list(doc["schedule"]) == ["link_inertia"]
    assert doc["axis"]["gear_ratio"] == 100.0
    assert doc["axis"]["link_inertia"] == pytest.approx(1550.0)  # middle of the range
    assert doc["schedule"]["link_inertia"]["range"] == [700.0, 2400.0]
    assert doc["workspace"]["link_inertia_rate"] == 5000.0


def test_write_grid_is_read_by_the_grid_file_parser(arm6, tmp_path):
    gridfile = pytest.importorskip("lpv_hinf.workflow.gridfile")
    out = write_grid(tmp_path / "grid.toml", AXIS, arm=arm6, stiffness_range=(1.69e6, 3.14e6))
    grid = gridfile.load_grid_file(out)
    assert grid.parameter_names == ("link_inertia", "stiffness")
    assert grid.shape == (9, 7)
    assert "link_inertia_rate" in grid.workspace


@pytest.mark.parametrize(
    "kwargs, named",
    [
        ({"axis_params": {**AXIS, "stiffness": -1.0}}, "stiffness"),
        ({"axis_params": {**AXIS, "mass": 1.0}}, "mass"),
        ({"gear_ratio": 50.0}, "gear_ratio"),
        ({"link_inertia_count": 1}, "link_inertia_count"),
        ({"stiffness_range": (3e6, 1e6)}, "stiffness_range"),
        ({"link_inertia_spacing": "cubic"}, "link_inertia_spacing"),
        ({"link_inertia_range": (-1.0, 5.0)}, "link_inertia_range"),
    ],
)
def test_write_grid_bad_input_names_the_key(arm6, tmp_path, kwargs, named):
    args = {"axis_params": AXIS, "link_inertia_range": (700.0, 2400.0), "link_inertia_rate": 1.0}
    args.update(kwargs)
    with pytest.raises(ParameterError, match=named):
        write_grid(tmp_path / "x.toml", args.pop("axis_params"), arm=arm6, **args)
    assert not (tmp_path / "x.toml").exists()


def test_shipped_arm_file_exists_and_loads(arm6):
    assert Path(ARM6_PATH).is_file()
    assert arm6.n == 6 and arm6.axis == 1 and arm6.payload is not None
    assert 900.0 < arm6.total_mass < 1200.0
