"""The runtime's pieces: generated filter kernels, the per-loop filter, coefficient producers
(lpv_hinf.implement.loop_filter, lpv_hinf.implement.coefficients, docs/runtime.md)."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest
import scipy.signal as sig
from test_runtime_reference import gridded_three_axes, gridded_two_axes, polytopic

from lpv_hinf.errors import LpvHinfError
from lpv_hinf.implement.coefficients import corner_weights
from lpv_hinf.implement.loop_filter import (
    IncrementalSosKernel,
    LoopFilter,
    SosKernel,
    StateSpaceKernel,
    prefilter_run,
    saturate,
    sos_free,
    sos_run,
)
from lpv_hinf.implement.scheduler import CascadeRunner, LoopRunner, Schedule


@pytest.mark.parametrize("n", [0, 1, 3, 8])
def test_generated_kernels_equal_the_reference_loops_bit_for_bit(n):
    rng = np.random.default_rng(n)
    off = 12
    for _ in range(50):
        c = rng.standard_normal(off + 6 * n + 6).tolist()
        s2 = rng.standard_normal(2 * n).tolist()
        s3 = rng.standard_normal(3 * n).tolist()
        x = float(rng.standard_normal())
        k = SosKernel(off, n)
        assert k.run(c, s2, x) == sos_run(c, off, s2, x)
        assert k._free(c, s2) == sos_free(c, off, s2)
        assert IncrementalSosKernel(off, n).run(c, s3, x) == prefilter_run(c, off, s3, x)


def test_reference_loops_against_scipy_and_the_incremental_form():
    # sos_run is scipy's DF2T cascade; prefilter_run is the same transfer function F = 1 + (1 - z^-1) H
    rng = np.random.default_rng(1)
    sos = np.array([sig.zpk2sos([0.3], [0.8 * np.exp(0.2j), 0.8 * np.exp(-0.2j)], 1.0)[0] for _ in range(1)])
    sos = np.vstack([sos, [0.4, 0.1, 0.0, 1.0, -0.5, 0.0]])
    pf = sos.copy()
    pf[:, :3] *= (pf[:, 3:].sum(1) / pf[:, :3].sum(1))[:, None]  # unit DC gain per section
    x = rng.standard_normal(300)
    c = np.concatenate([sos.ravel(), pf.ravel()]).tolist()
    s, sf, y, yf = [0.0] * 4, [0.0] * 6, [], []
    for v in x:
        out, s = sos_run(c, 0, s, float(v))
        y.append(out)
        out, sf = prefilter_run(c, 12, sf, float(v))
        yf.append(out)
    np.testing.assert_allclose(y, sig.sosfilt(sos, x), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(yf, sig.sosfilt(pf, x), rtol=1e-12, atol=1e-13)
    # free output: the response to a zero input from the state
    assert sos_free(c, 0, s) == sos_run(c, 0, s, 0.0)[0]


def test_kernels_pickle_and_copy():
    k = SosKernel(6, 3)
    for other in (pickle.loads(pickle.dumps(k)), copy.deepcopy(k)):
        assert (other.offset, other.n_sections, other.n_states) == (6, 3, 6)
        c = list(np.arange(30.0) / 30)
        assert other.run(c, [0.1] * 6, 0.5) == k.run(c, [0.1] * 6, 0.5)


def test_saturate_holds_an_integrator_and_commits_otherwise():
    # one PI-like section with a pole at z = 1: b0 = 2, b1 = -1.9, a1 = -1 (free output = s1)
    c = [2.0, -1.9, 0.0, 1.0, -1.0, 0.0]
    f = LoopFilter(SosKernel(0, 1), None)
    u = f.propose(c, 10.0)  # 20, candidate s1 = -19 + 20 = 1 > 0: winds further up
    assert u == 20.0
    assert saturate(u, 5.0, c, (f,)) == (5.0, True)
    assert f.state == [0.0, 0.0]  # held
    u = f.propose(c, -10.0)
    assert saturate(u, 5.0, c, (f,)) == (-5.0, True)
    assert f.state == [0.0, 0.0]  # held: it would wind down
    u = f.propose(c, 1.0)  # 2 inside the limit: committed
    assert saturate(u, 5.0, c, (f,)) == (2.0, False)
    assert f.state == pytest.approx([0.1, 0.0], abs=1e-15)
    plain = LoopFilter(SosKernel(0, 1), None, anti_windup=False)
    plain.propose(c, 10.0)
    saturate(20.0, 5.0, c, (plain,))
    assert plain.state == [1.0, 0.0]  # clipping only: the state integrates
    assert saturate(1e300, None, c, (plain,)) == (1e300, False)


def test_state_space_kernel_and_rest():
    A = np.array([[0.5, 0.1], [0.0, 0.3]])
    B = np.array([[1.0], [0.5]])
    C = np.array([[0.2, 0.4]])
    D = np.array([[0.1]])
    coefs = {"k": (A, B, C, D)}
    k = StateSpaceKernel("k", 2)
    xs = np.array([0.3, -0.2])
    y, nx = k.run(coefs, xs, 0.7)
    assert y == float(C[0] @ xs + D[0, 0] * 0.7)
    np.testing.assert_array_equal(nx, A @ xs + B[:, 0] * 0.7)
    rest = k.rest(coefs, 2.0)
    np.testing.assert_allclose(A @ rest + B[:, 0] * 2.0, rest, rtol=1e-14)  # a fixed point
    assert k.moves(coefs, xs, xs + np.array([1.0, 0.0]), 1.0) and not k.moves(coefs, xs, xs, 1.0)


def test_corner_weights():
    assert corner_weights([0.25, 0.5]) == [0.375, 0.375, 0.125, 0.125]
    w = corner_weights([0.1, 0.2, 0.7])
    assert len(w) == 8 and math.isclose(sum(w), 1.0) and w[5] == 0.1 * 0.8 * 0.7  # bits 101
    assert corner_weights([]) == [1.0]


def test_cell_cache_gives_the_same_bits_as_a_fresh_lookup():
    # the cached cell is half open like the search ([a_i, a_i+1), the last cell closed):
    # a path that creeps along and across cell edges, hits grid values, the upper edge and
    # leaves the grid; every lookup equals that of a producer that has never seen a point
    sched = Schedule.from_table(gridded_two_axes(True))
    jl, k = sched.axes["link_inertia"], sched.axes["stiffness"]
    cached = sched.coefficients()
    pts = [(float(jl[1]), float(k[1])), (float(jl[1]) - 1e-9, float(k[1])), (float(jl[1]), float(k[1]) + 1.0)]
    pts += [(float(jl[0]) + d, float(k[0])) for d in (0.0, 1.0, 2.0)]
    pts += [(float(jl[2]), float(k[1])), (float(jl[2]) - 1.0, float(k[1])), (float(jl[2]), float(k[1]))]
    pts += [(float(jl[2]) + 10.0, float(k[-1])), (float(jl[2]) + 20.0, float(k[-1]) + 1.0)]
    pts += [(float(jl[0]) - 5.0, float(k[1]))]
    rng = np.random.default_rng(0)
    pts += [(float(x), float(y)) for x, y in zip(rng.uniform(900, 2300, 200), rng.uniform(1.6e6, 2.8e6, 200))]
    for x, y in pts:
        fresh = sched.coefficients()
        try:
            want = fresh.at([x, y])
        except LpvHinfError:
            with pytest.raises(LpvHinfError, match="failed"):
                cached.at([x, y])
            continue
        got = cached.at([x, y])
        assert got[0] == want[0] and got[1] == want[1]
    assert cached._cell is not None  # the cache was in use


@pytest.mark.parametrize("make", [gridded_two_axes, gridded_three_axes, polytopic])
def test_runners_share_nothing_mutable(make):
    # two runners of one schedule, interleaved, equal two runners of two schedules
    sched = Schedule.from_table(make(True))
    other = Schedule.from_table(make(True))
    names = sched.parameter_names
    lo = {n: float(sched.axes[n][0]) for n in names}
    a, b = CascadeRunner(sched), LoopRunner(sched, "velocity", limit=2.0)
    c, d = CascadeRunner(other), LoopRunner(other, "velocity", limit=2.0)
    for i in range(200):
        p = {n: lo[n] * (1.0 + 0.002 * i) for n in names}
        q = {n: lo[n] * (1.0 + 0.001 * i) for n in names}
        assert a.step(0.1, 0.0, 0.01, **p) == c.step(0.1, 0.0, 0.01, **p)
        assert b.track(0.2, 0.01, **q) == d.track(0.2, 0.01, **q)


@pytest.mark.parametrize("make", [gridded_two_axes, polytopic])
def test_runners_pickle_mid_run_and_continue_identically(make):
    sched = Schedule.from_table(make(True))
    lo = {n: float(sched.axes[n][0]) * 1.1 for n in sched.parameter_names}
    run = CascadeRunner(sched)
    for i in range(20):
        run.step(0.1 * i, 0.0, 0.0, **lo)
    twin = pickle.loads(pickle.dumps(run))
    for i in range(50):
        assert twin.step(1.0, 0.01 * i, 0.0, **lo) == run.step(1.0, 0.01 * i, 0.0, **lo)
