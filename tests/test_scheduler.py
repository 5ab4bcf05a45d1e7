"""Runtime scheduler: lookup, interpolation, runners (lpv_hinf.implement.scheduler, docs/runtime.md)."""

from __future__ import annotations

import copy
import math
import re

import control
import h5py
import numpy as np
import pytest
import scipy.signal as sig
from scipy.interpolate import RegularGridInterpolator

from lpv_hinf.analysis.baseline import setpoint_prefilter
from lpv_hinf.errors import LpvHinfError, TableFormatError
from lpv_hinf.implement.discrete import discretize, prefilter_sections, sos_ss
from lpv_hinf.implement.scheduler import (
    CascadeRunner,
    LoopRunner,
    Schedule,
    ScheduledController,
    parse_vertex_coordinates,
)
from lpv_hinf.implement.table import ScheduleTable, identity_prefilter_sos, write_table

TS = 5e-4
FIXED = {
    "motor_inertia": 9.679e-3,
    "gear_ratio": 237.38,
    "damping": 2006.6,
    "motor_friction": 9.842e-3,
    "link_friction": 11.09,
    "torque_constant": 1.053589,
}
JL = np.array([928.2, 1547.0, 2011.0, 2475.2])
K = np.array([1.69e6, 2.05e6, 2.77e6])


def tustin(num: list[float], den: list[float]) -> np.ndarray:
    """One sos row of a continuous section of order <= 2 (Tustin, no prewarp)."""
    b, a = sig.bilinear(num, den, 1.0 / TS)
    b = np.pad(b, (0, 3 - len(b)))
    a = np.pad(a, (0, 3 - len(a)))
    return np.concatenate([b / a[0], a / a[0]])


def velocity_sections(jl: float, k: float, n: int = 6) -> np.ndarray:
    """A PI with a small stable pole (passes the table's strict stability check) and n-1
    notch/resonance-like biquads whose frequencies move with sqrt(k / jl)."""
    w0 = math.sqrt(k / jl) / 3.0
    rows = [tustin([2.0, 80.0], [1.0, 1e-3])]
    for m in range(1, n):
        w = w0 * (1.0 + 0.5 * m)
        rows.append(tustin([1.0, 2 * 0.3 * w, w * w], [1.0, 2 * (0.05 + 0.1 * m) * w, w * w]))
    return np.array(rows)


def position_sections(jl: float, k: float, n: int = 6) -> np.ndarray:
    w0 = math.sqrt(k / jl) / 2.0
    rows = [tustin([30.0 * (1.0 + jl / 5000.0)], [1.0])]
    for m in range(1, n):
        w = w0 * (1.0 + 0.3 * m)
        rows.append(tustin([1.0, 2 * 0.6 * w, w * w], [1.0, 2 * 0.9 * w, w * w]))
    return np.array(rows)


def make_table(jl=JL, k=K, *, failed=(), current_limit=20.0, n: int = 6) -> ScheduleTable:
    shape = (jl.size, k.size)
    vel = np.zeros(shape + (n, 6))
    pos = np.zeros(shape + (n, 6))
    for i, j in np.ndindex(*shape):
        vel[i, j] = velocity_sections(jl[i], k[j], n)
        pos[i, j] = position_sections(jl[i], k[j], n)
    status = np.zeros(shape, np.int8)
    reason = np.full(shape, "", dtype=object)
    for p in failed:
        vel[p] = np.nan
        pos[p] = np.nan
        status[p] = 1
        reason[p] = "LMI infeasible"
    plant: dict = dict(FIXED)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(jl, k, indexing="ij")
    if current_limit is not None:
        plant["current_limit"] = current_limit
    return ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": jl, "stiffness": k}, plant=plant,
        velocity_sos=vel, position_sos=pos, status=status, status_reason=reason.astype(str),
    )  # fmt: skip


@pytest.fixture(scope="module")
def table() -> ScheduleTable:
    return make_table()


@pytest.fixture(scope="module")
def sched(table) -> Schedule:
    return Schedule.from_table(table)


# ------------------------------------------------------------------ lookup and interpolation


def test_properties(sched, table):
    assert sched.parameter_names == ("link_inertia", "stiffness")
    assert set(sched.axes) == {"link_inertia", "stiffness"}
    np.testing.assert_array_equal(sched.axes["stiffness"], K)
    assert sched.sample_time == TS
    assert sched.current_limit == 20.0
    assert sched.method == "gridded"
    assert sched.n_sections("velocity") == 6
    assert "gridded" in repr(sched)


def test_current_limit_grid_shaped_takes_minimum_and_absent_is_none():
    t = make_table(current_limit=None)
    assert Schedule.from_table(t).current_limit is None
    lim = np.full((JL.size, K.size), 25.0)
    lim[1, 2] = 12.5
    t = make_table(current_limit=lim)
    assert Schedule.from_table(t).current_limit == 12.5


def test_exact_at_grid_points(sched, table):
    for i, j in np.ndindex(JL.size, K.size):
        for loop in ("velocity", "position"):
            k = sched.controller_at(loop, link_inertia=JL[i], stiffness=K[j])
            assert isinstance(k, ScheduledController)
            np.testing.assert_array_equal(k.sos, getattr(table, f"{loop}_sos")[i, j])
            assert k.sos.dtype == np.float64 and k.sos.shape == (6, 6)
            assert k.clamped == {"link_inertia": False, "stiffness": False}
            assert k.ss is None


def test_off_grid_point_equals_hand_bilinear(sched, table):
    x, y = 1700.0, 2.5e6  # in cell (1, 1): JL[1] <= x <= JL[2], K[1] <= y <= K[2]
    t = (x - JL[1]) / (JL[2] - JL[1])
    u = (y - K[1]) / (K[2] - K[1])
    s = table.velocity_sos
    hand = (1 - t) * (1 - u) * s[1, 1] + (1 - t) * u * s[1, 2] + t * (1 - u) * s[2, 1] + t * u * s[2, 2]
    k = sched.controller_at("velocity", link_inertia=x, stiffness=y)
    np.testing.assert_allclose(k.sos, hand, rtol=1e-14, atol=1e-15)
    assert k.cell == (1, 1)
    assert k.corners == ((1, 1), (1, 2), (2, 1), (2, 2))
    np.testing.assert_allclose(k.weights, [(1 - t) * (1 - u), (1 - t) * u, t * (1 - u), t * u], rtol=1e-15)
    assert math.isclose(k.weights.sum(), 1.0)


def test_interpolation_matches_plain_h5py_and_regular_grid_interpolator(tmp_path, table):
    path = tmp_path / "sched.h5"
    write_table(path, table)
    sched = Schedule.load(path)
    with h5py.File(path, "r") as f:  # the file read without lpv_hinf
        ax = (f["axes/link_inertia"][()], f["axes/stiffness"][()])
        vel = f["velocity/sos"][()]
        pos = f["position/sos"][()]
    rgi = {"velocity": RegularGridInterpolator(ax, vel), "position": RegularGridInterpolator(ax, pos)}
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(JL[0], JL[-1], 50), rng.uniform(K[0], K[-1], 50)])
    for x, y in pts:
        for loop in ("velocity", "position"):
            k = sched.controller_at(loop, link_inertia=x, stiffness=y)
            ref = rgi[loop]([[x, y]])[0]
            np.testing.assert_allclose(k.sos, ref, rtol=1e-12, atol=1e-13)


def test_three_axes_against_regular_grid_interpolator():
    rng = np.random.default_rng(5)
    axes = {"link_inertia": np.array([900.0, 1500.0, 2500.0]), "stiffness": np.array([1.5e6, 2.5e6]),
            "damping": np.array([1000.0, 2000.0, 3000.0, 4000.0])}  # fmt: skip
    names = tuple(axes)
    shape = tuple(a.size for a in axes.values())
    r = 0.3 + 0.6 * rng.random(shape + (2,))
    sos = np.zeros(shape + (2, 6))
    sos[..., 0] = 1 + rng.random(shape + (2,))
    sos[..., 1] = rng.random(shape + (2,))
    sos[..., 3] = 1.0
    sos[..., 4] = -r
    plant = {k: v for k, v in FIXED.items() if k != "damping"}
    grids = np.meshgrid(*axes.values(), indexing="ij")
    plant.update(dict(zip(names, grids)))
    t = ScheduleTable.gridded(sample_time=TS, parameter_names=names, axes=axes, plant=plant,
                              velocity_sos=sos, position_sos=sos)  # fmt: skip
    sched = Schedule.from_table(t)
    rgi = RegularGridInterpolator(tuple(axes.values()), sos)
    for _ in range(30):
        p = [rng.uniform(a[0], a[-1]) for a in axes.values()]
        k = sched.controller_at("position", **dict(zip(names, p)))
        np.testing.assert_allclose(k.sos, rgi([p])[0], rtol=1e-12, atol=1e-14)


def test_single_value_axis():
    t = make_table(k=np.array([2.05e6]))
    sched = Schedule.from_table(t)
    k = sched.controller_at("velocity", link_inertia=1200.0, stiffness=2.05e6)
    s = t.velocity_sos[:, 0]
    w = (1200.0 - JL[0]) / (JL[1] - JL[0])
    np.testing.assert_allclose(k.sos, (1 - w) * s[0] + w * s[1], rtol=1e-14)
    assert k.clamped == {"link_inertia": False, "stiffness": False}
    k = sched.controller_at("velocity", link_inertia=1200.0, stiffness=3e6)
    assert k.clamped["stiffness"] is True


def test_clamping_flags_and_boundary_values(sched, table):
    k = sched.controller_at("velocity", link_inertia=100.0, stiffness=9e6)
    assert k.clamped == {"link_inertia": True, "stiffness": True}
    np.testing.assert_array_equal(k.sos, table.velocity_sos[0, -1])
    assert k.point == {"link_inertia": JL[0], "stiffness": K[-1]}
    # clamped along one axis only: equals the boundary controller at the same other coordinate
    k = sched.controller_at("position", link_inertia=5000.0, stiffness=2.3e6)
    edge = sched.controller_at("position", link_inertia=JL[-1], stiffness=2.3e6)
    assert k.clamped == {"link_inertia": True, "stiffness": False}
    assert edge.clamped == {"link_inertia": False, "stiffness": False}
    np.testing.assert_array_equal(k.sos, edge.sos)


@pytest.mark.parametrize(
    "bad, word", [(math.nan, "is NaN"), (math.inf, "is infinite"), (-math.inf, "is infinite")]
)
def test_non_finite_parameter_rejected(sched, bad, word):
    with pytest.raises(LpvHinfError, match=f"parameter stiffness {word}"):
        sched.controller_at("velocity", link_inertia=1000.0, stiffness=bad)
    run = CascadeRunner(sched)
    with pytest.raises(LpvHinfError, match=word):
        run.step(0.0, 0.0, 0.0, link_inertia=bad, stiffness=2e6)


@pytest.mark.parametrize(
    "bad, words",
    [
        (True, "real number, got the bool True"),
        (np.bool_(False), "real number, got the bool"),
        ("2e6", "real number, got the string '2e6'"),
        (None, "real number, got NoneType"),
        (-2e6, "must be > 0 (a physical value), got -2000000.0"),
        (0.0, "must be > 0 (a physical value), got 0.0"),
        (0, "must be > 0"),
        (-0.0, "must be > 0"),
    ],
)
def test_non_physical_parameter_rejected_not_clamped(sched, bad, words):
    """Bools, strings, negative and zero values are no stiffness: refused with the name, not clamped
    (a bool would otherwise be 1.0 and a negative value the grid's lower edge)."""
    with pytest.raises(LpvHinfError, match=f"scheduling parameter stiffness (must be a )?{re.escape(words)}"):
        sched.controller_at("velocity", link_inertia=1000.0, stiffness=bad)
    run = CascadeRunner(sched)
    with pytest.raises(LpvHinfError, match="stiffness"):
        run.step(0.0, 0.0, 0.0, link_inertia=1000.0, stiffness=bad)
    loop = LoopRunner(sched, "position")
    with pytest.raises(LpvHinfError, match="stiffness"):
        loop.step(0.1, link_inertia=1000.0, stiffness=bad)
    assert np.all(loop.state == 0.0)  # refused before touching the state


def test_valid_values_outside_the_grid_are_clamped_and_flagged(sched, table):
    # a tiny positive inertia and numpy scalar types are valid values: clamped to the grid, flagged
    k = sched.controller_at("velocity", link_inertia=np.float32(1e-3), stiffness=np.int64(2_000_000))
    assert k.clamped == {"link_inertia": True, "stiffness": False} and k.point["link_inertia"] == JL[0]
    np.testing.assert_array_equal(
        k.sos, sched.controller_at("velocity", link_inertia=JL[0], stiffness=2e6).sos
    )


def test_unknown_and_missing_parameters_rejected(sched):
    with pytest.raises(LpvHinfError, match="unknown scheduling parameter 'gear_ratio'"):
        sched.controller_at("velocity", link_inertia=1000.0, stiffness=2e6, gear_ratio=100.0)
    with pytest.raises(LpvHinfError, match="missing scheduling parameter 'stiffness'"):
        sched.controller_at("velocity", link_inertia=1000.0)
    with pytest.raises(LpvHinfError, match="real number"):
        sched.controller_at("velocity", link_inertia="heavy", stiffness=2e6)
    with pytest.raises(LpvHinfError, match="missing scheduling parameter 'link_inertia'"):
        LoopRunner(sched, "velocity").step(0.1, stiffness=2e6)


def test_unknown_loop_rejected(sched):
    with pytest.raises(LpvHinfError, match="unknown loop 'current'"):
        sched.controller_at("current", link_inertia=1000.0, stiffness=2e6)
    with pytest.raises(ValueError, match="velocity"):  # LpvHinfError derives from ValueError
        LoopRunner(sched, "torque")


def test_load_errors_are_table_format_errors(tmp_path):
    with pytest.raises(TableFormatError, match="no such file"):
        Schedule.load(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(TableFormatError):
        Schedule.load(tmp_path / "junk.h5")


# ------------------------------------------------------------------ failed grid points


def test_failed_point_in_cell_raises_and_names_it():
    t = make_table(failed=[(2, 1)])
    sched = Schedule.from_table(t)
    with pytest.raises(LpvHinfError, match=r"grid point \(2, 1\).*link_inertia=2011.*LMI infeasible"):
        sched.controller_at("velocity", link_inertia=1800.0, stiffness=2.2e6)
    with pytest.raises(LpvHinfError, match=r"\(2, 1\)"):
        sched.controller_at("position", link_inertia=2011.0, stiffness=2.05e6)  # the point itself
    # an ok grid point next to it: the failed corner has weight 0 -> used exactly
    k = sched.controller_at("velocity", link_inertia=JL[1], stiffness=K[1])
    np.testing.assert_array_equal(k.sos, t.velocity_sos[1, 1])
    assert np.isfinite(k.sos).all()
    # a cell not touching it is fine, and an edge of the cell opposite to it too
    sched.controller_at("velocity", link_inertia=1000.0, stiffness=1.8e6)
    k = sched.controller_at("velocity", link_inertia=1700.0, stiffness=K[0])
    assert np.isfinite(k.sos).all()
    # the runner raises before touching its state
    run = CascadeRunner(sched)
    run.step(0.01, 0.0, 0.0, link_inertia=1000.0, stiffness=1.8e6)
    before = run.state
    with pytest.raises(LpvHinfError, match="design failed"):
        run.step(0.01, 0.0, 0.0, link_inertia=1800.0, stiffness=2.2e6)
    after = run.state
    np.testing.assert_array_equal(before["velocity"], after["velocity"])
    np.testing.assert_array_equal(before["position"], after["position"])


# ------------------------------------------------------------------ runners


def test_loop_runner_matches_sosfilt_at_fixed_parameters(sched):
    e = np.random.default_rng(0).standard_normal(2000)
    p = {"link_inertia": 1234.0, "stiffness": 2.2e6}
    for loop in ("velocity", "position"):
        run = LoopRunner(sched, loop)
        y = np.array([run.step(x, **p) for x in e])
        ref = sig.sosfilt(sched.controller_at(loop, **p).sos, e)
        np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        run.reset()
        np.testing.assert_array_equal(run.state, 0.0)


def test_cascade_equals_two_loop_runners_when_unlimited(sched):
    rng = np.random.default_rng(1)
    cas = CascadeRunner(sched, limit=math.inf)
    lp = LoopRunner(sched, "position")
    lv = LoopRunner(sched, "velocity")
    for k in range(1000):
        p = {"link_inertia": 1000.0 + k, "stiffness": 2e6 + 300.0 * k}
        r, th, w = rng.standard_normal(3) * [0.01, 0.01, 0.1]
        i = cas.step(r, th, w, **p)
        v = lp.step(r - th, **p)
        assert cas.velocity_reference == v
        assert i == pytest.approx(lv.step(v - w, **p), rel=1e-14, abs=1e-14)


def test_limit_respected(sched):
    run = LoopRunner(sched, "velocity", limit=3.0)
    e = 5.0 * np.random.default_rng(2).standard_normal(3000)
    y = np.array([run.step(x, link_inertia=1500.0, stiffness=2e6) for x in e])
    assert np.abs(y).max() <= 3.0
    assert np.any(np.abs(y) == 3.0)
    with pytest.raises(LpvHinfError, match="limit"):
        LoopRunner(sched, "velocity", limit=-1.0)


def _first_output_change_bound(
    sos_old: np.ndarray, sos_new: np.ndarray, state: np.ndarray, x: float
) -> float:
    """Bound on |y_new - y_old| for one sample from the same DF2T state.

    At one sample only the b0 of every section acts on the output (y_j = b0_j x_j + s1_j);
    the other coefficients only shape the next state.  Changing b0_j by d_j changes the
    output by at most sum_j |d_j| |x_j| prod_{i>j} max(|b0_i|, |b0_i'|), the x_j taken
    from either cascade (max of both).
    """

    def section_inputs(sos):
        xs, v = [], x
        for (b0, *_), (s1, _s2) in zip(sos, state):
            xs.append(v)
            v = b0 * v + s1
        return np.array(xs)

    xin = np.maximum(np.abs(section_inputs(sos_old)), np.abs(section_inputs(sos_new)))
    gains = np.maximum(np.abs(sos_old[:, 0]), np.abs(sos_new[:, 0]))
    tail = np.append(np.cumprod(gains[::-1])[::-1][1:], 1.0)
    return float(np.sum(np.abs(sos_new[:, 0] - sos_old[:, 0]) * xin * tail))


@pytest.mark.parametrize("loop", ["velocity", "position"])
def test_bumpless_parameter_sweep(sched, loop):
    """The states carry over when the coefficients move: the output of the sweeping runner
    differs from that of a runner frozen at the previous coefficients (same state, same
    input) only by what the coefficient change explains, and the difference vanishes
    linearly with the sweep rate."""
    rng = np.random.default_rng(7)
    scale = 0.5 if loop == "velocity" else 0.01
    worst = {}
    for n in (4000, 400):  # the same path through four cells, 10x faster the second time
        e = rng.standard_normal(n) * scale
        s = 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))
        x = JL[0] + (JL[2] - JL[0]) * (0.1 + 0.8 * s)
        y = K[0] + (K[2] - K[0]) * (0.2 + 0.7 * s)
        run = LoopRunner(sched, loop)
        prev = {"link_inertia": x[0], "stiffness": y[0]}
        run.step(e[0], **prev)
        jumps, outputs = [], []
        for k in range(1, n):
            p = {"link_inertia": x[k], "stiffness": y[k]}
            frozen = copy.deepcopy(run)
            state = run.state
            y_sweep = run.step(e[k], **p)
            y_frozen = frozen.step(e[k], **prev)
            bound = _first_output_change_bound(
                sched.controller_at(loop, **prev).sos, sched.controller_at(loop, **p).sos, state, e[k]
            )
            assert abs(y_sweep - y_frozen) <= bound * (1 + 1e-9) + 1e-12 * (1 + abs(y_sweep))
            jumps.append(abs(y_sweep - y_frozen))
            outputs.append(y_sweep)
            prev = p
        worst[n] = max(jumps) / np.std(outputs)
    print(f"\n{loop}: max |y_sweep - y_frozen| / std(y): slow {worst[4000]:.3e}, 10x faster {worst[400]:.3e}")
    assert worst[4000] < 1e-3
    assert 3.0 < worst[400] / worst[4000] < 30.0  # ~linear in the sweep rate: no jump from the states


# ------------------------------------------------------------------ anti-windup


def _pi_table() -> Schedule:
    """Velocity PI (kp = 2 A s/rad, ki = 80 A/rad, integrator pole at s = -1e-4 rad/s) and a
    proportional position loop (30 1/s), the same at both points, current limit 20 A."""
    vel = tustin([2.0, 80.0], [1.0, 1e-4])[None, :]
    pos = tustin([30.0], [1.0])[None, :]
    jl = np.array([1000.0, 2000.0])
    plant = dict(FIXED, stiffness=2e6, link_inertia=jl, current_limit=20.0)
    t = ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia",), axes={"link_inertia": jl}, plant=plant,
        velocity_sos=np.tile(vel, (2, 1, 1)), position_sos=np.tile(pos, (2, 1, 1)),
    )  # fmt: skip
    return Schedule.from_table(t)


def _motor_step(sched: Schedule, anti_windup: bool, step: float, seconds: float = 3.0) -> np.ndarray:
    """Position step on a rigid motor J w' = Kt i - B w, theta' = w (exact ZOH in w)."""
    run = CascadeRunner(sched, anti_windup=anti_windup)
    J, Kt, B = 0.02, 1.053589, 0.01
    a = math.exp(-B / J * TS)
    th = w = 0.0
    out = []
    for _ in range(int(seconds / TS)):
        i = run.step(step, th, w, link_inertia=1500.0)
        wn = a * w + (1 - a) * Kt * i / B
        th += 0.5 * (w + wn) * TS
        w = wn
        out.append((th, w, i))
    return np.array(out)


def test_anti_windup_reduces_overshoot_after_saturation():
    sched = _pi_table()
    step = 2.0
    with_aw = _motor_step(sched, True, step)
    without = _motor_step(sched, False, step)
    for o in (with_aw, without):
        assert np.abs(o[:, 2]).max() <= 20.0
        assert np.mean(np.abs(o[:, 2]) == 20.0) > 0.005  # the step saturates the current
    os_aw = max(with_aw[:, 0].max() - step, 0.0)
    os_no = max(without[:, 0].max() - step, 0.0)
    print(f"\nposition step {step} rad, current limit 20 A: overshoot with anti-windup {os_aw:.4g} rad "
          f"({100 * os_aw / step:.2f} %), without {os_no:.4g} rad ({100 * os_no / step:.1f} %)")  # fmt: skip
    assert os_no > 0.2 * step
    assert os_aw < 0.01 * step
    assert os_aw < 0.05 * os_no
    assert abs(with_aw[-1, 0] - step) < 1e-3  # and it settles


def test_anti_windup_holds_integrator_of_a_single_loop():
    sched = _pi_table()
    run = LoopRunner(sched, "velocity", limit=5.0)
    plain = LoopRunner(sched, "velocity", limit=5.0, anti_windup=False)
    for _ in range(200):  # large constant error: saturated all along
        assert run.step(10.0, link_inertia=1500.0) == 5.0
        assert plain.step(10.0, link_inertia=1500.0) == 5.0
    assert run.saturated and plain.saturated
    # the plain runner's integrator has wound up, the anti-windup one has not
    assert abs(plain.state[0, 0]) > 100 * abs(run.state[0, 0])
    # so when the error reverses, only the anti-windup runner leaves saturation at once
    assert run.step(-1.0, link_inertia=1500.0) < 0.0
    assert plain.step(-1.0, link_inertia=1500.0) == 5.0


# ------------------------------------------------------------------ polytopic


def _poly_table(vc: str = "multilinear in (1/link_inertia, stiffness)") -> ScheduleTable:
    rng = np.random.default_rng(11)
    nx = 3
    jl = np.array([900.0, 1600.0, 2500.0])
    k = np.array([1.7e6, 2.8e6])

    def ss():
        A = 0.5 * np.eye(nx) + 0.1 * rng.standard_normal((2, 2, nx, nx))
        return {"A": A, "B": rng.standard_normal((2, 2, nx, 1)), "C": rng.standard_normal((2, 2, 1, nx)),
                "D": rng.standard_normal((2, 2, 1, 1))}  # fmt: skip

    plant = dict(FIXED)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(jl, k, indexing="ij")
    plant["current_limit"] = 20.0
    return ScheduleTable.polytopic(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": jl, "stiffness": k}, plant=plant,
        velocity_ss=ss(), position_ss=ss(), vertex_coordinates=vc,
    )  # fmt: skip


def test_parse_vertex_coordinates():
    names = ("link_inertia", "stiffness")
    assert parse_vertex_coordinates("multilinear in (1/link_inertia, stiffness)", names) == (True, False)
    assert parse_vertex_coordinates("multilinear in (stiffness, link_inertia)", names) == (False, False)
    for bad in ("affine in (link_inertia, stiffness)", "multilinear in (link_inertia)",
                "multilinear in (link_inertia, gear_ratio, stiffness)",
                "multilinear in (link_inertia, link_inertia, stiffness)"):  # fmt: skip
        with pytest.raises(LpvHinfError, match="vertex_coordinates"):
            parse_vertex_coordinates(bad, names)


def test_polytopic_interpolates_state_space_in_inverse_coordinates(tmp_path):
    t = _poly_table()
    write_table(tmp_path / "poly.h5", t)
    sched = Schedule.load(tmp_path / "poly.h5")
    assert sched.method == "polytopic"
    x, y = 1200.0, 2.0e6
    a = (1 / x - 1 / 900.0) / (1 / 2500.0 - 1 / 900.0)
    b = (y - 1.7e6) / (2.8e6 - 1.7e6)
    w = np.array([[(1 - a) * (1 - b), (1 - a) * b], [a * (1 - b), a * b]])
    k = sched.controller_at("velocity", link_inertia=x, stiffness=y)
    assert k.sos is None
    for got, key in zip(k.ss, "ABCD"):
        want = np.einsum("ij,ij...->...", w, t.velocity_ss[key])
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-14)
    # vertices exactly, clamping outside
    k = sched.controller_at("position", link_inertia=5000.0, stiffness=1e6)
    assert k.clamped == {"link_inertia": True, "stiffness": True}
    np.testing.assert_array_equal(k.ss[0], t.position_ss["A"][1, 0])


def test_polytopic_runners_simulate_state_space():
    sched = Schedule.from_table(_poly_table("multilinear in (link_inertia, stiffness)"))
    rng = np.random.default_rng(4)
    run = LoopRunner(sched, "velocity")
    xs = np.zeros(3)
    for k in range(300):
        p = {"link_inertia": 900.0 + 5 * k, "stiffness": 2e6}
        e = rng.standard_normal()
        A, B, C, D = sched.controller_at("velocity", **p).ss
        want = float(C[0] @ xs + D[0, 0] * e)
        xs = A @ xs + B[:, 0] * e
        assert run.step(e, **p) == pytest.approx(want, rel=1e-12, abs=1e-12)
    cas = CascadeRunner(sched)
    out = [cas.step(1.0, 0.0, 0.0, link_inertia=1500.0, stiffness=2e6) for _ in range(50)]
    assert max(abs(v) for v in out) <= 20.0
    lim = LoopRunner(sched, "position", limit=0.1)
    assert abs(lim.step(100.0, link_inertia=1500.0, stiffness=2e6)) == 0.1


def test_large_grid_fallback_gathers_corners_per_lookup(monkeypatch, table, sched):
    import lpv_hinf.implement.scheduler as mod

    monkeypatch.setattr(mod, "_BLOCK_BYTES", 0)
    lazy = Schedule.from_table(table)
    assert not isinstance(lazy._blocks, list)
    rng = np.random.default_rng(9)
    for _ in range(20):
        p = {"link_inertia": rng.uniform(800, 2600), "stiffness": rng.uniform(1.6e6, 2.9e6)}
        for loop in ("velocity", "position"):
            np.testing.assert_allclose(
                lazy.controller_at(loop, **p).sos, sched.controller_at(loop, **p).sos, rtol=1e-14, atol=1e-15
            )


def test_exact_integrator_sections_run_and_do_not_wind_up():
    """Velocity controllers have an exact pole at z = 1 (1 + a1 + a2 = 0); the scheduler runs
    them as they are (validate=False here while the table check still rejects z = 1)."""
    pi = tustin([2.0, 80.0], [1.0, 0.0])  # kp + ki/s: a1 = -1 exactly
    assert pi[4] == -1.0 and pi[5] == 0.0
    jl = np.array([1000.0, 2000.0])
    plant = dict(FIXED, stiffness=2e6, link_inertia=jl, current_limit=20.0)
    t = ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia",), axes={"link_inertia": jl}, plant=plant,
        velocity_sos=np.tile(pi, (2, 1, 1)), position_sos=np.tile(tustin([30.0], [1.0]), (2, 1, 1)),
    )  # fmt: skip
    sched = Schedule.from_table(t, validate=False)
    k = sched.controller_at("velocity", link_inertia=1234.0)
    assert 1 + k.sos[0, 4] + k.sos[0, 5] == 0.0  # the interpolated pole stays exactly at z = 1
    e = np.random.default_rng(3).standard_normal(500)
    run = LoopRunner(sched, "velocity")
    y = [run.step(x, link_inertia=1234.0) for x in e]
    np.testing.assert_allclose(y, sig.sosfilt(k.sos, e), rtol=1e-12, atol=1e-12)
    run = LoopRunner(sched, "velocity", limit=5.0)
    for _ in range(1000):
        run.step(10.0, link_inertia=1500.0)
    assert abs(run.state[0, 0]) < 10.0  # held, not wound up (would be ~ 0.02 * 10 * 1000 = 200)
    assert run.step(-1.0, link_inertia=1500.0) < 0.0


# ------------------------------------------------------------------ reference prefilters (format v2)


def _velocity_prefilter(jl: float, k: float) -> control.TransferFunction:
    """A setpoint-weight prefilter (b s + ki) / (s + ki) times a damped second-order lag,
    both moving with the grid point (a real, non-trivial F with F(0) = 1)."""
    ki, b = 20.0 + 0.01 * jl, 0.3 + 0.1 * k / 1e6
    wn = 150.0 + 20.0 * k / 1e6
    return setpoint_prefilter(ki, b) * control.tf([wn * wn], [1.0, 2 * 0.8 * wn, wn * wn])


def _position_prefilter(jl: float, k: float) -> control.TransferFunction:
    tau = 0.02 + 1e-5 * jl
    return control.tf([1.0], [tau, 1.0])


def make_prefiltered_table(**kw) -> ScheduleTable:
    """The fixture table with both prefilters (Tustin at TS, unit-DC sections, the position
    prefilter padded with an identity section)."""
    t = make_table(**kw)
    shape = (JL.size, K.size)
    vpf = np.zeros(shape + (2, 6))
    ppf = np.zeros(shape + (2, 6))
    for i, j in np.ndindex(*shape):
        vpf[i, j] = prefilter_sections(discretize(_velocity_prefilter(JL[i], K[j]), TS), n_sections=2)
        ppf[i, j] = prefilter_sections(discretize(_position_prefilter(JL[i], K[j]), TS), n_sections=2)
    t.velocity_prefilter_sos = vpf
    t.position_prefilter_sos = ppf
    return t


@pytest.fixture(scope="module")
def pf_table() -> ScheduleTable:
    return make_prefiltered_table()


@pytest.fixture(scope="module")
def pf_sched(pf_table) -> Schedule:
    return Schedule.from_table(pf_table)


def test_identity_prefilter_is_bit_identical_to_no_prefilter(tmp_path, table, sched):
    # the same controllers with F = 1 written as three identity sections, and as a version-1 file
    # without prefilter datasets: every runner output and state must be the same bits
    t3 = copy.deepcopy(table)
    t3.velocity_prefilter_sos = identity_prefilter_sos((JL.size, K.size), 3)
    t3.position_prefilter_sos = identity_prefilter_sos((JL.size, K.size), 3)
    write_table(tmp_path / "v1.h5", table)
    with h5py.File(tmp_path / "v1.h5", "r+") as f:
        f.attrs["format_version"] = np.int64(1)
        del f["velocity/prefilter_sos"], f["position/prefilter_sos"]
    schedules = [sched, Schedule.from_table(t3), Schedule.load(tmp_path / "v1.h5")]
    assert not any(s.has_prefilter(lp) for s in schedules for lp in ("velocity", "position"))
    rng = np.random.default_rng(7)
    n = 1500
    jl = 900.0 + 1700.0 * np.abs(np.sin(np.arange(n) / 200.0))
    inputs = rng.standard_normal((n, 3)) * [0.02, 0.02, 0.5]
    outs = []
    for s in schedules:
        cas = CascadeRunner(s, limit=4.0)
        lr = LoopRunner(s, "velocity", limit=5.0)
        lr2 = LoopRunner(s, "velocity", limit=5.0)
        rec = []
        for k in range(n):
            p = {"link_inertia": float(jl[k]), "stiffness": 2.1e6}
            r, y, w = inputs[k]
            rec.append((cas.step(r, y, w, **p), lr.track(r, y, **p), lr2.step(r - y, **p), cas.saturated))
        outs.append((np.array(rec), cas.state, lr.state))
    a, *others = outs
    for b in others:
        assert np.array_equal(a[0], b[0])
        assert all(np.array_equal(a[1][key], b[1][key]) for key in ("velocity", "position"))
        assert np.array_equal(a[2], b[2])
    assert np.array_equal(a[0][:, 1], a[0][:, 2])  # track(r, y) == step(r - y), bit for bit
    assert 0.05 < a[0][:, 3].mean() < 0.95  # the limit was active part of the time
    k = schedules[2].controller_at("position", link_inertia=1000.0, stiffness=2e6)
    np.testing.assert_array_equal(k.prefilter_sos, [[1.0, 0, 0, 1, 0, 0]])


def test_prefilter_interpolated_like_the_sections(pf_sched, pf_table):
    # at a grid point: the stored sections; between: the bilinear combination of the corners
    for loop in ("velocity", "position"):
        stored = getattr(pf_table, f"{loop}_prefilter_sos")
        k = pf_sched.controller_at(loop, link_inertia=float(JL[2]), stiffness=float(K[1]))
        np.testing.assert_array_equal(k.prefilter_sos, stored[2, 1])
        x, y = 1300.0, 2.5e6
        a, b = (x - JL[0]) / (JL[1] - JL[0]), (y - K[1]) / (K[2] - K[1])
        want = ((1 - a) * (1 - b) * stored[0, 1] + (1 - a) * b * stored[0, 2]
                + a * (1 - b) * stored[1, 1] + a * b * stored[1, 2])  # fmt: skip
        got = pf_sched.controller_at(loop, link_inertia=x, stiffness=y).prefilter_sos
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
        # unit DC gain per section survives the interpolation: F(1) = 1
        assert abs(np.prod(got[:, :3].sum(1) / got[:, 3:].sum(1)) - 1.0) < 1e-13
        assert pf_sched.has_prefilter(loop)
    assert pf_sched.n_prefilter_sections("velocity") == 2


def test_track_applies_the_prefilter_before_the_error(pf_sched):
    # independent reference: scipy's sosfilt of F on r (from rest), then of C on F r - y
    rng = np.random.default_rng(3)
    p = {"link_inertia": 1400.0, "stiffness": 2.3e6}
    r = np.concatenate([np.zeros(5), np.ones(800), 0.3 * rng.standard_normal(800)])
    y = 0.2 * rng.standard_normal(r.size)
    for loop in ("velocity", "position"):
        k = pf_sched.controller_at(loop, **p)
        want = sig.sosfilt(k.sos, sig.sosfilt(k.prefilter_sos, r) - y)
        run = LoopRunner(pf_sched, loop)
        got = np.array([run.track(a, b, **p) for a, b in zip(r, y)])
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-11 * np.abs(want).max())
        # and the prefilter does shape the response: F r differs from r after the step
        assert np.max(np.abs(sig.sosfilt(k.prefilter_sos, r) - r)) > 0.05


def test_prefilter_starts_at_rest_for_the_current_reference(pf_sched):
    # switched on at r = 0.7 (not zero): F r = r from the first sample, no bump
    p = {"link_inertia": 1800.0, "stiffness": 1.9e6}
    y = 0.1 * np.random.default_rng(5).standard_normal(300)
    for loop in ("velocity", "position"):
        with_f = LoopRunner(pf_sched, loop)
        plain = LoopRunner(pf_sched, loop)
        got = [with_f.track(0.7, v, **p) for v in y]
        want = [plain.step(0.7 - v, **p) for v in y]
        assert got == want  # the incremental sections pass a constant exactly
        np.testing.assert_array_equal(with_f.prefilter_state, [[0.0, 0.0, 0.7]] * 2)
        # reset(reference=...) fixes the rest point; from rest at 0 the step is filtered
        with_f.reset(reference=0.0)
        first = with_f.track(1.0, 0.0, **p)
        k = pf_sched.controller_at(loop, **p)
        assert first == pytest.approx(k.sos[:, 0].prod() * k.prefilter_sos[:, 0].prod(), rel=1e-12)


def test_prefilter_bumpless_when_parameters_move_at_constant_reference(pf_sched):
    # constant reference, parameters sweeping every sample: the prefilter output stays r exactly
    n = 2000
    jl = 928.2 + 1547.0 * (0.5 - 0.5 * np.cos(np.arange(n) / 150.0))
    y = 0.05 * np.random.default_rng(6).standard_normal(n)
    run = LoopRunner(pf_sched, "velocity")
    plain = LoopRunner(pf_sched, "velocity")
    for k in range(n):
        p = {"link_inertia": float(jl[k]), "stiffness": 2.2e6}
        assert run.track(-0.4, y[k], **p) == plain.step(-0.4 - y[k], **p)


def test_prefilter_outside_the_anti_windup(pf_sched):
    # a limited loop: the limit and the conditional integration act on C as before, on F r - y
    p = {"link_inertia": 1500.0, "stiffness": 2e6}
    rng = np.random.default_rng(8)
    r = np.repeat(4.0 * rng.standard_normal(30), 100)
    y = 0.5 * rng.standard_normal(r.size)
    k = pf_sched.controller_at("velocity", **p)
    rf = sig.sosfilt(k.prefilter_sos, r, zi=_sosfilt_rest(k.prefilter_sos, r[0]))[0]
    run = LoopRunner(pf_sched, "velocity", limit=3.0)
    ref = LoopRunner(pf_sched, "velocity", limit=3.0)
    got, want, sat = [], [], []
    for a, b, c in zip(r, y, rf):
        got.append(run.track(a, b, **p))
        want.append(ref.step(c - b, **p))
        sat.append(run.saturated == ref.saturated)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert all(sat) and np.mean(np.abs(got) == 3.0) > 0.05


def _sosfilt_rest(sos: np.ndarray, r0: float) -> np.ndarray:
    """scipy's initial conditions of an sos cascade at rest for the constant input ``r0``."""
    return sig.sosfilt_zi(sos) * r0


def test_cascade_with_prefilters_equals_two_tracking_loops(pf_sched):
    rng = np.random.default_rng(9)
    cas = CascadeRunner(pf_sched, limit=math.inf)
    lp = LoopRunner(pf_sched, "position")
    lv = LoopRunner(pf_sched, "velocity")
    for k in range(1000):
        p = {"link_inertia": 1000.0 + k, "stiffness": 2e6 + 300.0 * k}
        r = 1.0 if k > 10 else 0.0
        th, w = rng.standard_normal(2) * [0.01, 0.1]
        i = cas.step(r, th, w, **p)
        v = lp.track(r, th, **p)
        assert cas.velocity_reference == v
        assert i == lv.track(v, w, **p)
    assert cas.prefilter_state["position"].shape == (2, 3)


def _poly_prefiltered() -> ScheduleTable:
    # one discrete prefilter (Tustin of the velocity prefilter at a point) at all four vertices
    t = _poly_table("multilinear in (link_inertia, stiffness)")
    F = control.ss(sos_ss(discretize(_velocity_prefilter(1500.0, 2e6), TS), TS))
    pf = {key: np.broadcast_to(np.asarray(getattr(F, key), float), (2, 2) + np.shape(getattr(F, key))).copy()
          for key in "ABCD"}  # fmt: skip
    t.velocity_prefilter_ss = pf
    return t


def test_polytopic_prefilter_runs_and_starts_at_rest():
    t = _poly_prefiltered()
    sched = Schedule.from_table(t)
    assert sched.has_prefilter("velocity") and not sched.has_prefilter("position")
    p = {"link_inertia": 1300.0, "stiffness": 2.1e6}
    kc = sched.controller_at("velocity", **p)
    Af, Bf, Cf, Df = kc.prefilter_ss
    np.testing.assert_allclose(Af, t.velocity_prefilter_ss["A"][0, 0], rtol=1e-14, atol=1e-15)
    rng = np.random.default_rng(10)
    r = np.concatenate([np.zeros(3), np.ones(400)])
    y = 0.1 * rng.standard_normal(r.size)
    rf = control.forced_response(control.ss(Af, Bf, Cf, Df, TS), U=r).outputs
    A, B, C, D = kc.ss
    want = control.forced_response(control.ss(A, B, C, D, TS), U=rf - y).outputs
    run = LoopRunner(sched, "velocity")
    got = np.array([run.track(a, b, **p) for a, b in zip(r, y)])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    # switched on at a non-zero reference: at rest, F r = r
    on = LoopRunner(sched, "velocity")
    plain = LoopRunner(sched, "velocity")
    for v in y[:50]:
        assert on.track(0.8, v, **p) == pytest.approx(plain.step(0.8 - v, **p), rel=1e-12, abs=1e-12)
    cas = CascadeRunner(sched, limit=math.inf)
    lp, lv = LoopRunner(sched, "position"), LoopRunner(sched, "velocity")
    for k in range(100):
        i = cas.step(float(k > 5), 0.0, 0.0, **p)
        assert i == pytest.approx(lv.track(lp.track(float(k > 5), 0.0, **p), 0.0, **p), rel=1e-12, abs=1e-12)


def test_controller_as_python_control_system(sched):
    """``ScheduledController.system()`` is the same filter as the sections / matrices: its
    response to random input equals ``scipy.signal.sosfilt`` (gridded) and the hand-run
    state recursion (polytopic); ``prefilter_system()`` is a unit static gain without a
    prefilter."""
    e = np.random.default_rng(5).standard_normal(400)
    c = sched.controller_at("velocity", link_inertia=1234.0, stiffness=2.2e6)
    K = c.system()
    assert isinstance(K, control.StateSpace) and K.dt == sched.sample_time
    y = control.forced_response(K, U=e).outputs
    ref = sig.sosfilt(c.sos, e)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    F = c.prefilter_system()
    assert F.nstates == 0 or np.allclose(control.forced_response(F, U=e).outputs, e)
    poly = Schedule.from_table(_poly_table("multilinear in (link_inertia, stiffness)"))
    cp = poly.controller_at("velocity", link_inertia=1300.0, stiffness=2e6)
    Kp = cp.system()
    A, B, C, D = cp.ss
    xs, want = np.zeros(A.shape[0]), []
    for x in e:
        want.append(float(C[0] @ xs + D[0, 0] * x))
        xs = A @ xs + B[:, 0] * x
    np.testing.assert_allclose(control.forced_response(Kp, U=e).outputs, want, rtol=1e-9, atol=1e-12)
