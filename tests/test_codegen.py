"""C export (lpv_hinf.implement.codegen): compile the generated code and compare it with Python."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal as sig

from lpv_hinf.analysis.baseline import setpoint_prefilter
from lpv_hinf.errors import LpvHinfError
from lpv_hinf.implement.codegen import export_c
from lpv_hinf.implement.discrete import discretize, prefilter_sections
from lpv_hinf.implement.scheduler import CascadeRunner, LoopRunner, Schedule
from lpv_hinf.implement.table import ScheduleTable, write_table

TS = 5e-4
FIXED = {
    "motor_inertia": 9.679e-3,
    "gear_ratio": 237.38,
    "damping": 2006.6,
    "motor_friction": 9.842e-3,
    "link_friction": 11.09,
    "torque_constant": 1.053589,
}
JL = np.array([928.2, 1300.0, 1547.0, 2011.0, 2475.2])
K = np.array([1.69e6, 2.05e6, 2.41e6, 2.77e6])
CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")


def tustin(num: list[float], den: list[float]) -> np.ndarray:
    b, a = sig.bilinear(num, den, 1.0 / TS)
    b = np.pad(b, (0, 3 - len(b)))
    a = np.pad(a, (0, 3 - len(a)))
    return np.concatenate([b / a[0], a / a[0]])


def make_table(*, failed=(), n: int = 6, prefilters: bool = False) -> ScheduleTable:
    """6 + 6 sections per point; a PI with a small stable pole in the velocity loop.

    ``prefilters``: the velocity loop gets the setpoint-weight prefilter of a PI,
    ``(b s + ki) / (s + ki)``, times a damped second-order lag, the position loop a
    first-order lag, all moving with the grid point (Tustin, unit-DC sections).
    """
    shape = (JL.size, K.size)
    vel = np.zeros(shape + (n, 6))
    pos = np.zeros(shape + (n, 6))
    for i, j in np.ndindex(*shape):
        w0 = math.sqrt(K[j] / JL[i])
        vel[i, j, 0] = tustin([0.05 * (1 + JL[i] / 2000), 2.0], [1.0, 1e-3])
        pos[i, j, 0] = tustin([30.0 * (1 + JL[i] / 5000)], [1.0])
        for m in range(1, n):
            w = w0 * (0.3 + 0.2 * m)
            vel[i, j, m] = tustin([1.0, 2 * 0.3 * w, w * w], [1.0, 2 * (0.05 + 0.1 * m) * w, w * w])
            w = w0 * (0.5 + 0.15 * m)
            pos[i, j, m] = tustin([1.0, 2 * 0.6 * w, w * w], [1.0, 2 * 0.9 * w, w * w])
    status = np.zeros(shape, np.int8)
    reason = np.full(shape, "", dtype=object)
    for p in failed:
        vel[p] = np.nan
        pos[p] = np.nan
        status[p] = 1
        reason[p] = "LMI infeasible"
    plant: dict = dict(FIXED, current_limit=20.0)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(JL, K, indexing="ij")
    vpf = ppf = None
    if prefilters:
        vpf, ppf = np.zeros(shape + (2, 6)), np.zeros(shape + (1, 6))
        for i, j in np.ndindex(*shape):
            wn = 120.0 + 40.0 * K[j] / 1e6
            F = setpoint_prefilter(15.0 + 0.01 * JL[i], 0.4) * control.tf([wn * wn], [1, 1.6 * wn, wn * wn])
            vpf[i, j] = prefilter_sections(discretize(F, TS))
            ppf[i, j] = prefilter_sections(discretize(control.tf([1.0], [0.02 + 1e-5 * JL[i], 1.0]), TS))
        vpf[status == 1] = np.nan
        ppf[status == 1] = np.nan
    return ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": JL, "stiffness": K}, plant=plant,
        velocity_sos=vel, position_sos=pos, status=status, status_reason=reason.astype(str),
        velocity_prefilter_sos=vpf, position_prefilter_sos=ppf,
    )  # fmt: skip


# A test driver: reads doubles from a binary file, writes doubles to another.
#   cascade IN OUT REPEAT: IN = n, then n rows (ref, pos, vel, p0, p1); OUT = n rows
#       (current, velocity_reference, return code, saturated); prints ns per step.
#   loop IN OUT LIMIT: IN = n, then n rows (error, p0, p1); OUT = n rows (output, rc).
#   lookup IN OUT: IN = n, then n rows (p0, p1); OUT = n rows (rc, vel sos..., pos sos...).
#   track IN OUT LIMIT: IN = n, then n rows (reference, measurement, p0, p1); OUT = n rows
#       (output, rc): the velocity loop with its prefilter, at rest for the first reference.
#   pflookup IN OUT: IN = n, then n rows (p0, p1); OUT = n rows (rc, vel pf sos..., pos pf sos...).
MAIN_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "NAME.h"

#define NA UNAME_N_AXES
#define NV UNAME_VEL_N_SECTIONS
#define NP UNAME_POS_N_SECTIONS
#define VFD UNAME_VEL_PF_DIM
#define PFD UNAME_POS_PF_DIM

static double *read_file(const char *path, long *n, int width)
{
    FILE *f = fopen(path, "rb");
    double dn, *buf;
    if (!f || fread(&dn, sizeof dn, 1, f) != 1) exit(2);
    *n = (long)dn;
    buf = malloc(sizeof(double) * (size_t)(*n * width));
    if (!buf || fread(buf, sizeof(double), (size_t)(*n * width), f) != (size_t)(*n * width)) exit(3);
    fclose(f);
    return buf;
}

static void write_file(const char *path, const double *buf, long count)
{
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(buf, sizeof(double), (size_t)count, f) != (size_t)count) exit(4);
    fclose(f);
}

int main(int argc, char **argv)
{
    long n, k;
    if (argc < 4) return 1;
    if (strcmp(argv[1], "cascade") == 0) {
        int width = 3 + NA, rep, repeat = argc > 4 ? atoi(argv[4]) : 1;
        double *in = read_file(argv[2], &n, width), *out = malloc(sizeof(double) * 4 * n);
        volatile double sink = 0.0;
        clock_t t0;
        NAME_state st;
        NAME_init(&st);
        for (k = 0; k < n; ++k) {
            const double *r = in + k * width;
            double cur = 0.0;
            int rc = NAME_step(&st, r[0], r[1], r[2], r + 3, &cur);
            out[4 * k] = cur;
            out[4 * k + 1] = st.velocity_reference;
            out[4 * k + 2] = rc;
            out[4 * k + 3] = st.saturated;
        }
        write_file(argv[3], out, 4 * n);
        t0 = clock();
        for (rep = 0; rep < repeat; ++rep) {
            NAME_init(&st);
            for (k = 0; k < n; ++k) {
                const double *r = in + k * width;
                double cur = 0.0;
                NAME_step(&st, r[0], r[1], r[2], r + 3, &cur);
                sink += cur;
            }
        }
        printf("%.6f\n", 1e9 * (double)(clock() - t0) / CLOCKS_PER_SEC / ((double)n * repeat));
        (void)sink;
        return 0;
    }
    if (strcmp(argv[1], "loop") == 0) {
        int width = 1 + NA;
        double *in = read_file(argv[2], &n, width), *out = malloc(sizeof(double) * 2 * n);
        double state[NV][2];
        double limit = atof(argv[4]);
        memset(state, 0, sizeof state);
        for (k = 0; k < n; ++k) {
            const double *r = in + k * width;
            double y = 0.0;
            int sat;
            int rc = NAME_loop_step(UNAME_VELOCITY, state, r[0], r + 1, limit, 1, &y, &sat);
            out[2 * k] = y;
            out[2 * k + 1] = rc;
        }
        write_file(argv[3], out, 2 * n);
        return 0;
    }
    if (strcmp(argv[1], "track") == 0) {
        int width = 2 + NA;
        double *in = read_file(argv[2], &n, width), *out = malloc(sizeof(double) * 2 * n);
        double state[NV][2], pf[VFD][3];
        double limit = atof(argv[4]);
        memset(state, 0, sizeof state);
        NAME_prefilter_rest(pf, VFD, in[0]);
        for (k = 0; k < n; ++k) {
            const double *r = in + k * width;
            double y = 0.0;
            int sat;
            int rc = NAME_loop_track(UNAME_VELOCITY, state, pf, r[0], r[1], r + 2, limit, 1, &y, &sat);
            out[2 * k] = y;
            out[2 * k + 1] = rc;
        }
        write_file(argv[3], out, 2 * n);
        return 0;
    }
    if (strcmp(argv[1], "pflookup") == 0) {
        int width = 1 + 6 * (VFD + PFD);
        double *in = read_file(argv[2], &n, NA), *out = malloc(sizeof(double) * width * n);
        for (k = 0; k < n; ++k) {
            double vel[VFD][6], pos[PFD][6];
            int rc = NAME_lookup_prefilters(in + k * NA, vel, pos, NULL);
            out[k * width] = rc;
            memcpy(out + k * width + 1, vel, sizeof vel);
            memcpy(out + k * width + 1 + 6 * VFD, pos, sizeof pos);
        }
        write_file(argv[3], out, width * n);
        return 0;
    }
    if (strcmp(argv[1], "lookup") == 0) {
        int width = 1 + 6 * (NV + NP);
        double *in = read_file(argv[2], &n, NA), *out = malloc(sizeof(double) * width * n);
        for (k = 0; k < n; ++k) {
            double vel[NV][6], pos[NP][6];
            int clamped[NA];
            int rc = NAME_lookup(in + k * NA, vel, pos, clamped);
            out[k * width] = rc;
            memcpy(out + k * width + 1, vel, sizeof vel);
            memcpy(out + k * width + 1 + 6 * NV, pos, sizeof pos);
        }
        write_file(argv[3], out, width * n);
        return 0;
    }
    return 1;
}
"""


def build(sched: Schedule, tmp: Path, name: str = "lpv_schedule") -> Path:
    header, source = export_c(sched, tmp, name=name)
    assert header.name == f"{name}.h" and source.name == f"{name}.c"
    text = source.read_text() + header.read_text()
    for banned in ("malloc", "calloc", "realloc", "free", "alloca"):
        assert not re.search(rf"\b{banned}\s*\(", text), f"generated code calls {banned}"
    main = tmp / "main.c"
    main.write_text(MAIN_C.replace("UNAME", name.upper()).replace("NAME", name))
    exe = tmp / "driver"
    # the generated file on its own, strict warnings as errors
    subprocess.run([CC, "-O2", "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-c", str(source),
                    "-o", str(tmp / f"{name}.o")], check=True, capture_output=True)  # fmt: skip
    subprocess.run([CC, "-O2", "-std=c99", "-I", str(tmp), str(source), str(main), "-o", str(exe)],
                   check=True, capture_output=True)  # fmt: skip
    return exe


def run_driver(exe: Path, mode: str, rows: np.ndarray, tmp: Path, width_out: int, *extra: str) -> tuple:
    fin, fout = tmp / f"{mode}.in", tmp / f"{mode}.out"
    np.concatenate([[float(rows.shape[0])], rows.ravel()]).astype("<f8").tofile(fin)
    cmd = [str(exe), mode, str(fin), str(fout), *extra]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return np.fromfile(fout, dtype="<f8").reshape(rows.shape[0], width_out), res.stdout


def stimulus(n: int, rng: np.random.Generator) -> np.ndarray:
    """Position reference steps and noise, measured signals, parameters sweeping continuously
    through the grid and beyond its edges on both axes."""
    k = np.arange(n)
    ref = np.repeat(rng.uniform(-0.05, 0.05, n // 500 + 1), 500)[:n] + 0.002 * rng.standard_normal(n)
    ref[k % 3000 < 40] += 2.0  # occasional large errors: the current saturates
    pos = 0.01 * np.sin(2 * np.pi * k / 1700) + 0.001 * rng.standard_normal(n)
    vel = 0.5 * np.sin(2 * np.pi * k / 900) + 0.05 * rng.standard_normal(n)
    jl = 0.5 * (JL[0] + JL[-1]) + 0.62 * (JL[-1] - JL[0]) * np.sin(2 * np.pi * k / 7000)
    st = 0.5 * (K[0] + K[-1]) + 0.6 * (K[-1] - K[0]) * np.sin(2 * np.pi * k / 4100 + 1.0)
    return np.column_stack([ref, pos, vel, jl, st])


@pytest.fixture(scope="module")
def sched() -> Schedule:
    return Schedule.from_table(make_table())


@needs_cc
def test_c_cascade_matches_python_sample_by_sample(tmp_path, sched):
    exe = build(sched, tmp_path)
    n = 20000
    rows = stimulus(n, np.random.default_rng(0))
    out, stdout = run_driver(exe, "cascade", rows, tmp_path, 4, "20")
    run = CascadeRunner(sched)
    py = np.empty(n)
    vref = np.empty(n)
    sat = np.empty(n, bool)
    clamped = 0
    for k, (r, th, w, jl, st) in enumerate(rows):
        py[k] = run.step(r, th, w, link_inertia=jl, stiffness=st)
        vref[k] = run.velocity_reference
        sat[k] = run.saturated
        clamped += any(run.clamped.values())
    err = np.abs(out[:, 0] - py) / np.maximum(np.abs(py), 1.0)
    err_v = np.abs(out[:, 1] - vref) / np.maximum(np.abs(vref), 1.0)
    print(f"\nC vs Python cascade over {n} samples: max rel error current {err.max():.3e}, "
          f"v_ref {err_v.max():.3e}; saturated {sat.mean():.1%} of samples, parameters clamped "
          f"{clamped / n:.1%}; C step {float(stdout):.0f} ns")  # fmt: skip
    assert err.max() <= 1e-9
    assert err_v.max() <= 1e-9
    np.testing.assert_array_equal(out[:, 3].astype(bool), sat)
    assert 0.01 < sat.mean() < 0.5  # the limit and the anti-windup were exercised
    assert 0.05 < clamped / n < 0.9  # and points outside the grid
    # return codes: OK inside, CLAMPED outside the grid
    jl, st = rows[:, 3], rows[:, 4]
    outside = (jl < JL[0]) | (jl > JL[-1]) | (st < K[0]) | (st > K[-1])
    np.testing.assert_array_equal(out[:, 2], outside.astype(float))


@needs_cc
def test_c_cascade_with_prefilters_matches_python(tmp_path):
    # the same stimulus with non-trivial reference prefilters in both loops
    sched = Schedule.from_table(make_table(prefilters=True))
    assert sched.has_prefilter("velocity") and sched.has_prefilter("position")
    exe = build(sched, tmp_path)
    assert "_VEL_PF_N_SECTIONS 2" in (tmp_path / "lpv_schedule.h").read_text()
    n = 20000
    rows = stimulus(n, np.random.default_rng(0))
    out, _ = run_driver(exe, "cascade", rows, tmp_path, 4, "1")
    run = CascadeRunner(sched)
    plain = CascadeRunner(Schedule.from_table(make_table()))  # the same controllers, F = 1
    py, vref, sat, ref_only = np.empty(n), np.empty(n), np.empty(n, bool), np.empty(n)
    for k, (r, th, w, jl, st) in enumerate(rows):
        py[k] = run.step(r, th, w, link_inertia=jl, stiffness=st)
        vref[k] = run.velocity_reference
        sat[k] = run.saturated
        ref_only[k] = plain.step(r, th, w, link_inertia=jl, stiffness=st)
    err = np.abs(out[:, 0] - py) / np.maximum(np.abs(py), 1.0)
    err_v = np.abs(out[:, 1] - vref) / np.maximum(np.abs(vref), 1.0)
    print(f"\nC vs Python cascade with prefilters over {n} samples: max rel error current {err.max():.3e}, "
          f"v_ref {err_v.max():.3e}; saturated {sat.mean():.1%}; largest effect of F on the current "
          f"{np.abs(py - ref_only).max():.3g} A")  # fmt: skip
    assert err.max() <= 1e-9 and err_v.max() <= 1e-9
    np.testing.assert_array_equal(out[:, 3].astype(bool), sat)
    assert np.abs(py - ref_only).max() > 1.0  # the prefilters did change the commands
    assert 0.01 < sat.mean() < 0.9  # the limit and the anti-windup were exercised, not always on


@needs_cc
def test_c_loop_track_and_prefilter_lookup_match_python(tmp_path):
    sched = Schedule.from_table(make_table(prefilters=True, failed=[(3, 1)]))
    exe = build(sched, tmp_path, name="axis4")
    rng = np.random.default_rng(5)
    n = 4000
    k = np.arange(n)
    ref = np.repeat(rng.uniform(-20, 20, n // 400 + 1), 400)[:n]
    meas = 2.0 * rng.standard_normal(n)
    jl = 1200.0 + 300.0 * np.sin(2 * np.pi * k / 3000)  # inside cells of ok points only
    st = 2.2e6 + 1e5 * np.cos(2 * np.pi * k / 2000)
    out, _ = run_driver(exe, "track", np.column_stack([ref, meas, jl, st]), tmp_path, 2, "4.0")
    run = LoopRunner(sched, "velocity", limit=4.0)
    py = np.array([run.track(a, b, link_inertia=c, stiffness=d) for a, b, c, d in zip(ref, meas, jl, st)])
    assert np.mean(np.abs(py) == 4.0) > 0.05
    assert np.abs(out[:, 0] - py).max() / max(1.0, np.abs(py).max()) <= 1e-9
    pts = np.column_stack([rng.uniform(800, 2700, 200), rng.uniform(1.5e6, 3e6, 200)])
    out, _ = run_driver(exe, "pflookup", pts, tmp_path, 1 + 6 * 3)
    for (x, y), row in zip(pts, out):
        try:
            kv = sched.controller_at("velocity", link_inertia=x, stiffness=y)
            kp = sched.controller_at("position", link_inertia=x, stiffness=y)
        except LpvHinfError:
            assert row[0] == -2
            continue
        np.testing.assert_allclose(row[1:13].reshape(2, 6), kv.prefilter_sos, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(row[13:].reshape(1, 6), kp.prefilter_sos, rtol=1e-13, atol=1e-15)


@needs_cc
def test_c_loop_step_matches_loop_runner_with_limit(tmp_path, sched):
    exe = build(sched, tmp_path)
    rng = np.random.default_rng(1)
    n = 5000
    k = np.arange(n)
    e = 30.0 * np.sin(2 * np.pi * k / 1300) + 5.0 * rng.standard_normal(n)
    jl = 1700.0 + 900.0 * np.sin(2 * np.pi * k / 3000)
    st = 2.2e6 + 7e5 * np.cos(2 * np.pi * k / 2000)
    out, _ = run_driver(exe, "loop", np.column_stack([e, jl, st]), tmp_path, 2, "4.0")
    run = LoopRunner(sched, "velocity", limit=4.0)
    py = np.array([run.step(x, link_inertia=a, stiffness=b) for x, a, b in zip(e, jl, st)])
    assert np.mean(np.abs(py) == 4.0) > 0.05
    err = np.abs(out[:, 0] - py) / np.maximum(np.abs(py), 1.0)
    assert err.max() <= 1e-9


@needs_cc
def test_c_lookup_matches_controller_at_and_refuses_failed_points(tmp_path):
    sched = Schedule.from_table(make_table(failed=[(3, 1)]))
    exe = build(sched, tmp_path, name="axis2")
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(800, 2700, 300), rng.uniform(1.5e6, 3e6, 300)])
    pts[:5] = [[JL[2], K[1]], [JL[3], K[1]], [JL[0], K[0]], [JL[-1], K[-1]], [2200.0, 2.2e6]]
    pts = np.vstack([pts, [[np.nan, 2e6], [1500.0, np.inf]]])
    out, _ = run_driver(exe, "lookup", pts, tmp_path, 1 + 72)
    n_failed = 0
    for (x, y), row in zip(pts, out):
        rc = row[0]
        if not (np.isfinite(x) and np.isfinite(y)):
            assert rc == -1
            with pytest.raises(LpvHinfError):
                sched.controller_at("velocity", link_inertia=x, stiffness=y)
            continue
        try:
            kv = sched.controller_at("velocity", link_inertia=x, stiffness=y)
            kp = sched.controller_at("position", link_inertia=x, stiffness=y)
        except LpvHinfError as exc:
            assert "design failed" in str(exc)
            assert rc == -2
            n_failed += 1
            continue
        assert rc == float(any(kv.clamped.values()))
        np.testing.assert_allclose(row[1:37].reshape(6, 6), kv.sos, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(row[37:].reshape(6, 6), kp.sos, rtol=1e-13, atol=1e-15)
    assert n_failed > 10
    assert out[0, 0] == 0 and out[1, 0] == -2  # ok neighbour of the failed point; the point itself


def test_export_from_path_and_errors(tmp_path):
    write_table(tmp_path / "t.h5", make_table())
    h, c = export_c(tmp_path / "t.h5", tmp_path / "gen", name="axis_3")
    assert h.exists() and c.exists()
    text = h.read_text()
    assert "AXIS_3_N_AXES 2" in text and "axis_3_step" in text and "AXIS_3_CURRENT_LIMIT 20.0" in text
    assert "static const double" in c.read_text()
    with pytest.raises(LpvHinfError, match="C identifier"):
        export_c(Schedule.from_table(make_table()), tmp_path, name="3axis")
    rng = np.random.default_rng(0)
    ss = {k: rng.standard_normal((2, 2) + s) for k, s in
          {"A": (2, 2), "B": (2, 1), "C": (1, 2), "D": (1, 1)}.items()}  # fmt: skip
    plant = dict(FIXED)
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(JL, K, indexing="ij")
    poly = ScheduleTable.polytopic(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": JL, "stiffness": K}, plant=plant, velocity_ss=ss, position_ss=ss,
        vertex_coordinates="multilinear in (link_inertia, stiffness)",
    )  # fmt: skip
    with pytest.raises(LpvHinfError, match="gridded schedules only"):
        export_c(Schedule.from_table(poly), tmp_path)
