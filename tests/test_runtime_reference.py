"""The runners reproduce recorded outputs bit for bit (lpv_hinf.implement.scheduler, docs/runtime.md).

``tests/data/runtime_reference.npz`` was written by this module
(``python tests/test_runtime_reference.py``) with the runtime of commit 5f0e86b, before the
per-loop filter object replaced the four hand-written loop bodies.  The scenarios drive
:class:`LoopRunner` and :class:`CascadeRunner` through long randomized sequences of
references, measurements and parameters that move at every sample (random walks, jumps
outside the grid, exact grid values, held stretches, a reset in the middle), with and without
saturation and anti-windup, over gridded tables (two axes with a failed grid point, three axes
with a single-value axis) and polytopic tables, each with and without reference prefilters.
Every output, saturation flag, clamping flag, velocity reference, raised error and (every
50 samples) every controller and prefilter state is compared with exact equality.  The
runtime's interpolation and its state-space filters use numpy (BLAS dot and matrix products,
LAPACK solve); ``blas_canary`` records their bits on fixed data, and the comparison is skipped
(with that reason) on a machine whose numpy rounds them differently from the recording one.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as sig

from lpv_hinf.errors import LpvHinfError
from lpv_hinf.implement.scheduler import CascadeRunner, LoopRunner, Schedule
from lpv_hinf.implement.table import ScheduleTable

REFERENCE = Path(__file__).resolve().parent / "data" / "runtime_reference.npz"
TS = 5e-4
N = 2400  # samples per runner
EVERY = 50  # state snapshots every EVERY samples
WIDTH = 40  # values per snapshot (padded)
PHYS = {
    "motor_inertia": 9.679e-3,
    "gear_ratio": 237.38,
    "damping": 2006.6,
    "motor_friction": 9.842e-3,
    "link_friction": 11.09,
    "torque_constant": 1.053589,
    "link_inertia": 1500.0,
    "stiffness": 2e6,
}


def _tustin(num: list[float], den: list[float]) -> np.ndarray:
    b, a = sig.bilinear(num, den, 1.0 / TS)
    b = np.pad(b, (0, 3 - len(b)))
    a = np.pad(a, (0, 3 - len(a)))
    return np.concatenate([b / a[0], a / a[0]])


def _velocity(w0: float, n: int) -> np.ndarray:
    """A PI (pole near z = 1) and n - 1 resonant biquads moving with w0."""
    rows = [_tustin([2.0, 80.0], [1.0, 1e-3])]
    for m in range(1, n):
        w = w0 * (1.0 + 0.45 * m)
        rows.append(_tustin([1.0, 2 * 0.25 * w, w * w], [1.0, 2 * (0.06 + 0.1 * m) * w, w * w]))
    return np.array(rows)


def _position(w0: float, gain: float, n: int) -> np.ndarray:
    rows = [_tustin([gain], [1.0])]
    for m in range(1, n):
        w = w0 * (1.0 + 0.35 * m)
        rows.append(_tustin([1.0, 2 * 0.7 * w, w * w], [1.0, 2 * 0.9 * w, w * w]))
    return np.array(rows)


def _prefilter(tau: float, wn: float, n: int) -> np.ndarray:
    """Unit-DC sections: a lead-lag (first section) and, for n = 2, a damped second-order lag."""
    rows = [_tustin([0.4 * tau, 1.0], [tau, 1.0])]
    if n == 2:
        rows.append(_tustin([wn * wn], [1.0, 2 * 0.8 * wn, wn * wn]))
    return np.array(rows)


def gridded_two_axes(prefilters: bool) -> ScheduleTable:
    """4 x 3 grid over (link_inertia, stiffness), 4 velocity and 5 position sections, the
    corner point (3, 2) failed, current limit 20 A."""
    jl = np.array([928.2, 1547.0, 2011.0, 2475.2])
    k = np.array([1.69e6, 2.05e6, 2.77e6])
    shape = (jl.size, k.size)
    vel, pos = np.zeros(shape + (4, 6)), np.zeros(shape + (5, 6))
    vpf, ppf = np.zeros(shape + (2, 6)), np.zeros(shape + (1, 6))
    for i, j in np.ndindex(*shape):
        w0 = math.sqrt(k[j] / jl[i])
        vel[i, j] = _velocity(w0 / 3.0, 4)
        pos[i, j] = _position(w0 / 2.0, 30.0 * (1.0 + jl[i] / 5000.0), 5)
        vpf[i, j] = _prefilter(0.01 + 2e-6 * jl[i], 150.0 + 2e-5 * k[j], 2)
        ppf[i, j] = _prefilter(0.02 + 1e-5 * jl[i], 0.0, 1)
    status = np.zeros(shape, np.int8)
    reason = np.full(shape, "", dtype=object)
    vel[3, 2] = pos[3, 2] = np.nan
    status[3, 2] = 1
    reason[3, 2] = "LMI infeasible"
    plant = dict(PHYS, current_limit=20.0)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(jl, k, indexing="ij")
    t = ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": jl, "stiffness": k}, plant=plant,
        velocity_sos=vel, position_sos=pos, status=status, status_reason=reason.astype(str),
    )  # fmt: skip
    if prefilters:
        t.velocity_prefilter_sos = vpf
        t.position_prefilter_sos = ppf
    return t


def gridded_three_axes(prefilters: bool) -> ScheduleTable:
    """3 x 1 x 2 grid over (link_inertia, stiffness, link_friction): the general corner
    weights and a single-value axis; 3 velocity and 2 position sections; a velocity
    prefilter only."""
    jl = np.array([900.0, 1600.0, 2500.0])
    k = np.array([2.2e6])
    fr = np.array([5.0, 20.0])
    shape = (jl.size, k.size, fr.size)
    vel, pos = np.zeros(shape + (3, 6)), np.zeros(shape + (2, 6))
    vpf = np.zeros(shape + (1, 6))
    for i, j, m in np.ndindex(*shape):
        w0 = math.sqrt(k[j] / jl[i]) * (1.0 + 0.01 * fr[m])
        vel[i, j, m] = _velocity(w0 / 3.0, 3)
        pos[i, j, m] = _position(w0 / 2.0, 25.0 + fr[m], 2)
        vpf[i, j, m] = _prefilter(0.01 + 1e-3 * fr[m], 0.0, 1)
    plant = dict(PHYS, current_limit=np.full(shape, 15.0))
    grids = np.meshgrid(jl, k, fr, indexing="ij")
    for name, g in zip(("link_inertia", "stiffness", "link_friction"), grids):
        plant[name] = g
    t = ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia", "stiffness", "link_friction"),
        axes={"link_inertia": jl, "stiffness": k, "link_friction": fr}, plant=plant,
        velocity_sos=vel, position_sos=pos,
    )  # fmt: skip
    if prefilters:
        t.velocity_prefilter_sos = vpf
    return t


def polytopic(prefilters: bool) -> ScheduleTable:
    """Vertex controllers (3 velocity, 4 position states) in (1/link_inertia, stiffness);
    prefilters with 2 (velocity) and 1 (position) states."""
    rng = np.random.default_rng(11)
    jl = np.array([900.0, 1600.0, 2500.0])
    k = np.array([1.7e6, 2.8e6])

    def ss(nx: int, dc: float) -> dict[str, np.ndarray]:
        A = 0.5 * np.eye(nx) + 0.1 * rng.standard_normal((2, 2, nx, nx))
        B = rng.standard_normal((2, 2, nx, 1))
        C = rng.standard_normal((2, 2, 1, nx))
        D = dc * (1.0 + 0.2 * rng.standard_normal((2, 2, 1, 1)))
        return {"A": A, "B": B, "C": C, "D": D}

    def unit_dc(nx: int) -> dict[str, np.ndarray]:
        m = ss(nx, 0.3)
        for v in np.ndindex(2, 2):  # D = 1 - C (I - A)^-1 B: F(1) = 1 at every vertex
            A, B, C = m["A"][v], m["B"][v], m["C"][v]
            m["D"][v] = 1.0 - C @ np.linalg.solve(np.eye(nx) - A, B)
        return m

    plant = dict(PHYS, current_limit=20.0)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(jl, k, indexing="ij")
    t = ScheduleTable.polytopic(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": jl, "stiffness": k}, plant=plant,
        velocity_ss=ss(3, 2.0), position_ss=ss(4, 30.0),
        vertex_coordinates="multilinear in (1/link_inertia, stiffness)",
    )  # fmt: skip
    if prefilters:
        t.velocity_prefilter_ss = unit_dc(2)
        t.position_prefilter_ss = unit_dc(1)
    return t


TABLES = {
    "gridded2": gridded_two_axes,
    "gridded3": gridded_three_axes,
    "polytopic": polytopic,
}


def parameter_path(sched: Schedule, rng: np.random.Generator) -> list[dict[str, float]]:
    """N parameter sets: a random walk over (and 10 % beyond) the axis ranges, moving every
    sample, with held stretches, exact grid values, jumps outside and mixed number types."""
    names = sched.parameter_names
    axes = sched.axes
    lo = np.array([axes[n][0] for n in names])
    hi = np.array([axes[n][-1] for n in names])
    span = np.where(hi > lo, hi - lo, 0.1 * lo)
    x = 0.5 * (lo + hi)
    out = []
    for k in range(N):
        if 600 <= k % 800 < 640:  # held: the same values again
            pass
        elif k % 97 == 0:  # jump anywhere, possibly outside (clamped)
            x = lo - 0.1 * span + 1.2 * span * rng.random(len(names))
        elif k % 89 == 0:  # an exact grid value on every axis
            x = np.array([axes[n][rng.integers(len(axes[n]))] for n in names])
        else:
            x = np.clip(x + 0.004 * span * rng.standard_normal(len(names)), lo - 0.1 * span, hi + 0.1 * span)
        p: dict[str, float] = {}
        for i, n in enumerate(names):
            v = float(x[i])
            p[n] = np.float64(v) if k % 7 == 0 else (int(v) if k % 13 == 0 and v > 1 else v)
        out.append(p)
    return out


def signals(rng: np.random.Generator, scale: float) -> np.ndarray:
    """(N, 3): a piecewise-constant reference with noise, and two measurement-like signals."""
    r = np.repeat(scale * rng.standard_normal(N // 120 + 1), 120)[:N] + 0.02 * scale * rng.standard_normal(N)
    y = 0.3 * scale * rng.standard_normal(N)
    w = 3.0 * scale * rng.standard_normal(N)
    return np.column_stack([r, y, w])


def _flat(state) -> np.ndarray:
    if state is None:
        return np.full(1, -7.0)
    if isinstance(state, dict):
        return np.concatenate([_flat(state["velocity"]), _flat(state["position"])])
    return np.asarray(state, float).reshape(-1)


def _drive(sched: Schedule, kind: str, seed: int) -> dict[str, np.ndarray]:
    """Run one runner configuration; returns the per-sample and snapshot records."""
    rng = np.random.default_rng(seed)
    params = parameter_path(sched, rng)
    scale = {"cascade": 1.0, "cascade_tight": 1.0, "cascade_free": 1.0}.get(kind, 0.5)
    x = signals(rng, scale)
    if kind == "cascade":
        run = CascadeRunner(sched)
    elif kind == "cascade_tight":
        run = CascadeRunner(sched, limit=2.5, anti_windup=False)
    elif kind == "cascade_free":
        run = CascadeRunner(sched, limit=math.inf)
    elif kind == "velocity_track":
        run = LoopRunner(sched, "velocity", limit=3.0)
    elif kind == "position_track":
        run = LoopRunner(sched, "position")
    elif kind == "velocity_step":
        run = LoopRunner(sched, "velocity", limit=2.0, anti_windup=False)
    else:
        run = LoopRunner(sched, "position", limit=0.4)
    rows, snaps = [], []
    for k in range(N):
        if k == N // 2:
            if isinstance(run, CascadeRunner):
                run.reset(position_reference=0.1 if kind == "cascade" else None)
            else:
                run.reset(reference=-0.2 if kind.endswith("track") else None)
        r, y, w = x[k]
        p = params[k]
        err = 0.0
        try:
            if isinstance(run, CascadeRunner):
                u = run.step(r, y, w, **p)
                extra = run.velocity_reference
            elif kind.endswith("track"):
                u = run.track(r, y, **p)
                extra = 0.0
            else:
                u = run.step(r - y, **p)
                extra = 0.0
        except LpvHinfError as e:
            u, extra, err = math.nan, math.nan, float(len(str(e)))
        flags = sum(1 << i for i, c in enumerate(run.clamped.values()) if c)
        rows.append((u, float(run.saturated), extra, float(flags), err))
        if k % EVERY == EVERY - 1:
            a, b = _flat(run.state), _flat(run.prefilter_state)
            snap = np.full(WIDTH, -7.0)  # sizes, the states, padding
            snap[:2] = a.size, b.size
            snap[2 : 2 + a.size + b.size] = np.concatenate([a, b])
            snaps.append(snap)
    return {"rows": np.array(rows), "snaps": np.array(snaps)}


KINDS = (
    "cascade",
    "cascade_tight",
    "cascade_free",
    "velocity_track",
    "position_track",
    "velocity_step",
    "position_step",
)
CASES = [(t, pf) for t in TABLES for pf in (False, True)]


def run_case(table: str, prefilters: bool) -> dict[str, np.ndarray]:
    sched = Schedule.from_table(TABLES[table](prefilters))
    out = {}
    for i, kind in enumerate(KINDS):
        rec = _drive(sched, kind, seed=100 * i + 7 * prefilters + len(table))
        for key, arr in rec.items():
            out[f"{table}/{'pf' if prefilters else 'nopf'}/{kind}/{key}"] = arr
    return out


def blas_canary() -> np.ndarray:
    """The numpy/BLAS operations the runtime uses, on fixed data: the recorded bits assume
    that this machine rounds them exactly as the recording machine did."""
    rng = np.random.default_rng(2026)
    block, w = rng.standard_normal((108, 4)), rng.random(4)
    stacked, A, x = rng.standard_normal((4, 30)), rng.standard_normal((4, 4)), rng.standard_normal(4)
    return np.concatenate(
        [
            block.dot(np.array(w.tolist())),
            w @ stacked,
            A @ x,
            A[0] @ x[:, None],
            np.linalg.solve(np.eye(4) - 0.1 * A, x),
        ]
    )


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(REFERENCE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("table,prefilters", CASES)
def test_runners_reproduce_the_recorded_outputs_bit_for_bit(reference, table, prefilters):
    if not np.array_equal(blas_canary(), reference["blas_canary"]):  # pragma: no cover - other platform
        pytest.skip("numpy/BLAS here rounds differently from the machine that recorded the reference")
    got = run_case(table, prefilters)
    for key, arr in got.items():
        want = reference[key]
        assert arr.shape == want.shape, key
        # exact: NaN (a raised error) at the same samples, every other value the same bits
        assert np.array_equal(arr, want, equal_nan=True), (key, np.nanmax(np.abs(arr - want)))


def test_reference_scenarios_exercise_what_they_claim(reference):
    # saturation part of the time, clamping, raised errors (failed grid point) and prefilters
    rows = reference["gridded2/pf/cascade/rows"]
    assert 0.05 < rows[:, 1].mean() < 0.9
    assert np.any(rows[:, 3] > 0) and np.any(rows[:, 4] > 0) and np.any(np.isnan(rows[:, 0]))
    assert 0.05 < reference["polytopic/pf/velocity_track/rows"][:, 1].mean() < 0.95
    assert 0.05 < reference["gridded3/nopf/velocity_track/rows"][:, 1].mean() < 0.95
    assert np.any(reference["gridded3/pf/position_step/rows"][:, 1] > 0)
    # the prefilter states are recorded (sizes in column 1: 3 per section, -7 before the first call)
    assert reference["gridded2/pf/cascade/snaps"][-1, 1] == 9
    assert reference["polytopic/pf/cascade/snaps"][-1, 1] == 3


if __name__ == "__main__":  # record the reference (only when the runtime's behaviour is meant to change)
    data: dict[str, np.ndarray] = {"blas_canary": blas_canary()}
    for case in CASES:
        data.update(run_case(*case))
    np.savez_compressed(REFERENCE, **data)
    print(f"wrote {REFERENCE} ({len(data)} arrays)", file=sys.stderr)
