"""Polytopic self-scheduled H-infinity design (lpv_hinf.synthesis.polytopic, workflow.polytopic_schedule).

Apkarian, Gahinet & Becker (1995): vertex LMIs with common Lyapunov matrices on
a box of link inertia and stiffness around the paper's axis.  The checks are
independent of the synthesis: frequency responses against ``axis_ss``, SLICOT
AB13DD norms called directly, the table read back through ``Schedule``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import math  # noqa: E402

import control  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import slycot  # noqa: E402

from lpv_hinf import Schedule  # noqa: E402
from lpv_hinf.implement.scheduler import parse_vertex_coordinates  # noqa: E402
from lpv_hinf.implement.table import write_table  # noqa: E402
from lpv_hinf.model.axis import AxisParameters, axis_ss  # noqa: E402
from lpv_hinf.synthesis.polytopic import (  # noqa: E402
    ParameterBox,
    axis_lpv,
    axis_lpv_canonical,
    frozen_point_check,
    theta_of,
)
from lpv_hinf.workflow.gridfile import parse_grid  # noqa: E402
from lpv_hinf.workflow.polytopic_schedule import (  # noqa: E402
    build_polytopic_table,
    design_polytopic,
    simulate_moving,
)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")

PAPER = AxisParameters(
    motor_inertia=0.009665199381804842,
    link_inertia=1547.0,
    gear_ratio=237.85342794284657,
    stiffness=2401201.61293671,
    damping=2003.0954025023814,
    motor_friction=0.009938086488590918,
    link_friction=7.86558869341982,
    torque_constant=1.053589,
    current_limit=40.0,
)
# a modest box around the paper axis: +-15 % in 1/Jl and in K
BOX = ParameterBox((1547.0 / 1.15, 1547.0 / 0.85), (0.85 * PAPER.stiffness, 1.15 * PAPER.stiffness))


def _ab13dd(sys: control.StateSpace) -> float:
    """H-infinity norm by SLICOT AB13DD directly (inf when unstable)."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (sys.A, sys.B, sys.C, sys.D))
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return math.inf
    n = A.shape[0]
    g, _ = slycot.ab13dd("C", "I", "N", "D", n, B.shape[1], C.shape[0], A, np.eye(n), B, C, D)
    return float(g)


def _freq(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    return np.asarray(control.ss(sys)(1j * w))


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    """One polytopic schedule on a 3 x 3 grid spanning BOX (the synthesis is shared by the tests)."""
    text = f"""
name = "modest_box"
sample_time = 0.0005
[axis]
motor_inertia = {PAPER.motor_inertia}
link_inertia = {PAPER.link_inertia}
gear_ratio = {PAPER.gear_ratio}
stiffness = {PAPER.stiffness}
damping = {PAPER.damping}
motor_friction = {PAPER.motor_friction}
link_friction = {PAPER.link_friction}
torque_constant = {PAPER.torque_constant}
current_limit = 40.0
[schedule.link_inertia]
values = [{BOX.link_inertia[0]}, {PAPER.link_inertia}, {BOX.link_inertia[1]}]
[schedule.stiffness]
values = [{BOX.stiffness[0]}, {PAPER.stiffness}, {BOX.stiffness[1]}]
"""
    import tomllib

    grid = parse_grid(tomllib.loads(text), "modest_box.toml", text=text)
    d = design_polytopic(grid, progress=False, continuation=(0.5, 1.0))
    t, summary = build_polytopic_table(d, workers=1, progress=False)
    path = tmp_path_factory.mktemp("poly") / "lpv.h5"
    write_table(path, t)
    return path, d, summary


@pytest.fixture(scope="module")
def design(table):
    _, d, _ = table
    return d.weights, d.result.plant, d.result


def test_affine_models_equal_axis_ss_at_random_points():
    rng = np.random.default_rng(5)
    mom = axis_lpv(PAPER)
    assert mom.depends_on() == ("1/link_inertia", "stiffness")  # exactly affine in (1/Jl, K)
    assert np.all(mom.B[1:] == 0) and np.all(mom.C[1:, 0] == 0)  # constant input and motor row
    w = np.logspace(-2, 3.5, 60)
    for _ in range(5):
        jl = rng.uniform(900.0, 2500.0)
        k = rng.uniform(1.6e6, 3.2e6)
        ref = _freq(axis_ss(PAPER.with_(link_inertia=jl, stiffness=k)), w)
        for lpv in (mom, axis_lpv_canonical(PAPER, omega0=40.0)):
            got = _freq(lpv.at(jl, k), w)[:2]
            np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_generalized_plant_channels(design):
    """z_T = W_T*(theta) omega_m with that point's plant zeros and T*(0) = 1; y = filtered error."""
    W, P, _ = design
    jl, k = 1200.0, 2.7e6
    assert P.depends_on() == ("1/link_inertia", "stiffness", "stiffness/link_inertia")
    ax = PAPER.with_(link_inertia=jl, stiffness=k)
    G = control.tf(axis_ss(ax)[0, 0])
    Pk = P.at(jl, k)
    names = P.input_names
    iu, ir = names.index("u"), names.index("r")
    w = np.logspace(-1, 3, 40)
    zT = _freq(Pk[1, iu], w).ravel()
    expect = _freq(W.T_weight(jl, k) * G, w).ravel()
    np.testing.assert_allclose(zT, expect, rtol=1e-6)
    wt = W.T_weight(jl, k)
    assert abs(float(np.real(control.dcgain(wt))) - 1.0) < 1e-9  # W_T*(0) = 1/T*(0) = 1
    y_r = _freq(Pk[3, ir], w).ravel()
    filt = W.filter_frequency / (1j * w + W.filter_frequency)
    np.testing.assert_allclose(y_r, filt, rtol=1e-6)  # open loop: y = F (r - omega_m), omega_m = 0 for r


def test_vertex_lmis_feasible_on_modest_box(design):
    _, _, res = design
    assert math.isfinite(res.gamma_opt) and res.gamma_opt > 0
    assert res.gamma == pytest.approx(1.1 * res.gamma_opt, rel=1e-3)
    assert res.gamma_certified <= res.gamma * (1 + 1e-3)
    # a common Lyapunov matrix can only cost: every vertex LTI optimum is below the polytopic one
    for g in res.vertex_gammas.values():
        assert g <= res.gamma_opt * (1 + 1e-3)


def test_scheduled_controller_frozen_points(design):
    """Dense mesh: the combined controller stabilizes the true axis; ||T_wz|| <= gamma (AB13DD)."""
    _, P, res = design
    jl = 1.0 / np.linspace(1.0 / BOX.link_inertia[1], 1.0 / BOX.link_inertia[0], 9)
    kk = np.linspace(*BOX.stiffness, 7)
    fc = frozen_point_check(res, PAPER, jl, kk)
    assert fc.stable_true.all()
    assert fc.passed(res.gamma)
    # independent: AB13DD directly, plus the true plant closed loop, on a refined set of points
    rng = np.random.default_rng(1)
    for _ in range(12):
        a, b = rng.uniform(BOX.link_inertia[0], BOX.link_inertia[1]), rng.uniform(*BOX.stiffness)
        K = res.controller_at(a, b, delivered=False)
        CL = P.at(a, b).lft(K, 1, 1)
        assert _ab13dd(CL) <= res.gamma * (1 + 1e-3)
        G = control.ss(axis_ss(PAPER.with_(link_inertia=a, stiffness=b))[0, 0])
        loop = control.feedback(control.series(res.controller_at(a, b), G), 1)
        assert np.max(np.linalg.eigvals(np.asarray(loop.A)).real) < 0
    # the combination is exact on the plant: a point's generalized plant equals the weighted vertices
    a, b = 1400.0, 2.2e6
    wts = BOX.weights(a, b)
    mats = [P.matrices(theta_of(*BOX.vertex(i))) for i in BOX.vertex_indices()]
    A = sum(wi * m[0] for wi, m in zip(wts, mats))
    np.testing.assert_allclose(A, P.matrices(theta_of(a, b))[0], rtol=1e-12, atol=1e-9)


def test_table_roundtrip(table):
    path, d, summary = table
    sched = Schedule.load(path)
    assert sched.method == "polytopic"
    assert parse_vertex_coordinates(sched.table.vertex_coordinates, sched.parameter_names) == (True, False)
    assert summary["max_frozen_norm_refined"] <= summary["gamma"] * (1 + 1e-3)
    assert summary["stable_discrete"] and summary["position_stable_discrete"]
    names = sched.parameter_names
    for idx in np.ndindex(2, 2):
        p = {n: float(sched.axes[n][0 if i == 0 else -1]) for n, i in zip(names, idx)}
        for loop, mats in (("velocity", sched.table.velocity_ss), ("position", sched.table.position_ss)):
            got = sched.controller_at(loop, **p).ss
            for k, m in zip("ABCD", got):
                np.testing.assert_allclose(m, mats[k][idx], rtol=0, atol=1e-12)
        # and the vertex matrices are the Tustin images of the design's vertex controllers
        Kd = d.velocity_ss[idx]
        np.testing.assert_allclose(sched.table.velocity_ss["A"][idx], np.asarray(Kd.A), atol=1e-12)


def test_fast_parameter_variation_stays_bounded(table):
    path, d, _ = table
    sched = Schedule.load(path)
    lo, hi = d.box.link_inertia

    def jl(t: float) -> float:  # sweeps the whole inertia range at 5 Hz
        return 0.5 * (lo + hi) + 0.5 * (hi - lo) * math.sin(2 * math.pi * 5.0 * t)

    r = simulate_moving(
        sched,
        PAPER,
        jl,
        t_end=0.6,
        reference=lambda t: 1.0 if t >= 0.01 else 0.0,
        disturbance=lambda t: 1.0 if t >= 0.3 else 0.0,
    )
    assert r.bounded
    assert np.all(np.isfinite(r.motor_velocity))
    assert np.max(np.abs(r.motor_velocity)) < 3.0
    assert abs(r.motor_velocity[-1] - 1.0) < 0.5


def test_position_prefilter_at_every_vertex_and_in_the_checks(table):
    # the position design's reference prefilter (here a real one attached to the design: a
    # first-order lag, Tustin at Ts, unit DC) goes to /position/prefilter_ss at all four vertices
    import dataclasses

    from lpv_hinf.implement.discrete import discretize, prefilter_sections

    path, d, _ = table
    F = control.tf([1.0], [0.05, 1.0])
    d2 = dataclasses.replace(
        d, position_prefilter=F, position_prefilter_sos=prefilter_sections(discretize(F, 5e-4))
    )
    t, _ = build_polytopic_table(d2, workers=1, progress=False)
    sched = Schedule.from_table(t)
    assert sched.has_prefilter("position") and not sched.has_prefilter("velocity")
    zd = np.exp(1j * np.array([0.0, 5.0, 50.0]) * 5e-4)
    for idx in np.ndindex(2, 2):
        A, B, C, D = (t.position_prefilter_ss[k][idx] for k in "ABCD")
        got = np.array([(C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0] for z in zd])
        c = 2.0 / 5e-4 * (zd - 1) / (zd + 1)  # the Tustin image of 1 / (0.05 s + 1), independently
        np.testing.assert_allclose(got, 1.0 / (0.05 * c + 1.0), rtol=1e-10)
    # the discrete position checks used it: the prefiltered link settles later than without
    before = Schedule.load(path).table.verification["position_link_settling"]
    after = t.verification["position_link_settling"]
    assert np.all(after > before)
