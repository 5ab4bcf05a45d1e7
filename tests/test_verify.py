"""Verification of schedule tables (lpv_hinf.analysis.verify, lpv_hinf.analysis.report, docs/verification.md).

The tables are built by hand (write_table) from a PI velocity controller and a
proportional position controller on the paper's axis, so that every case is
cheap and its outcome is known in advance:

* ``pi``: passes every default threshold (the reference PI of docs/metrics.md, kp = 0.8 A s/rad,
  ki = 0.3 rad/s, position gain tuned once by tune_position_p);
* ``flip``: the velocity controller of one grid point with its sign flipped
  (positive feedback, unstable at that point only);
* ``split``: the same controller at every node, but the gain distributed over
  two sections differently at neighbouring nodes (x20 / x0.05 and x0.05 / x20),
  so each node is exactly the PI while the interpolated coefficients between
  them multiply the gain by about 100 (unstable between the points);
* ``hot``: a velocity gain close to the stability limit, stable at the nodes but
  not over the uncertainty box.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

from lpv_hinf.analysis import verify as V
from lpv_hinf.analysis.baseline import pi_controller
from lpv_hinf.analysis.loops import position_loop
from lpv_hinf.analysis.metrics import simulate
from lpv_hinf.cli import main
from lpv_hinf.implement.discrete import discretize, sos_ss
from lpv_hinf.implement.scheduler import Schedule
from lpv_hinf.implement.table import ScheduleTable, read_table, write_table
from lpv_hinf.lti.norms import hinf_norm
from lpv_hinf.model.axis import axis_ss
from lpv_hinf.synthesis.genplant import mixed_sensitivity_plant
from lpv_hinf.synthesis.specs import position_specs, specs_from_axis
from lpv_hinf.synthesis.weights import standard_weights

TS = 5e-4
KP, KI = 0.8, 0.3  # the reference-tuned PI on the paper axis (docs/tutorial.md)
KPP = 10.34  # tune_position_p(paper axis, PI, position specs), rounded
JL = (1300.0, 1800.0)
STIFF = (2.0e6, 2.8e6)

# small settings that keep every run short
FAST = """
[box]
samples = 2
optimizer_evaluations = 6
[moving]
trajectory_duration = 2.0
sweep_duration = 2.0
period = 1.0
ramp_time = 0.2
[baseline]
enabled = false
"""


@pytest.fixture(scope="module")
def axis():
    from lpv_hinf.examples import load_example

    return load_example("paper").axis


def _sections(kp: float, ki: float, split: float | None = None) -> np.ndarray:
    """PI section and a fast low-pass section (2000 rad/s); ``split`` moves gain between them."""
    pi = discretize(pi_controller(kp, ki), TS)[0]
    lp = discretize(control.tf([2000.0], [1.0, 2000.0]), TS)[0]
    if split is not None:
        pi = pi.copy()
        lp = lp.copy()
        pi[:3] *= split
        lp[:3] /= split
    return np.array([pi, lp])


def _genplants(axis, jl: float, k: float, kp: float, ki: float) -> dict[str, control.StateSpace]:
    """Generalized plants of both loops at one point, built here with the standard weights (the
    velocity loop around current -> motor velocity, the position loop around the closed continuous
    PI loop times a slightly shifted integrator); verification must take them from the table."""
    ax = axis.with_(link_inertia=jl, stiffness=k)
    specs = specs_from_axis(ax)
    G = control.tf(axis_ss(ax)[0, 0])
    W = standard_weights(specs)
    ps = position_specs(specs)
    Tv = control.feedback(control.series(pi_controller(kp, ki), G))
    Gp = control.series(Tv, control.tf([1.0], [1.0, 1e-2 / ps.rise_time]))
    Wp = standard_weights(ps)
    return {
        "velocity": control.ss(mixed_sensitivity_plant(G, W.WS, W.WT, W.WU, W.Wd).sys),
        "position": control.ss(mixed_sensitivity_plant(Gp, Wp.WS, Wp.WT, Wp.WU, Wp.Wd).sys),
    }


def _pad(plants: dict[tuple[int, ...], control.StateSpace], shape: tuple[int, ...]) -> dict:
    """The /<loop>/genplant layout: zero-padded to the largest order, with the per-point order."""
    n = max(P.nstates for P in plants.values())
    P0 = next(iter(plants.values()))
    ni, no = P0.ninputs, P0.noutputs
    out = {
        "A": np.zeros(shape + (n, n)),
        "B": np.zeros(shape + (n, ni)),
        "C": np.zeros(shape + (no, n)),
        "D": np.zeros(shape + (no, ni)),
        "order": np.zeros(shape, np.int64),
        "nmeas": 1,
        "ncon": 1,
    }
    for idx, P in plants.items():
        o = P.nstates
        out["A"][idx][:o, :o], out["B"][idx][:o], out["C"][idx][:, :o] = P.A, P.B, P.C
        out["D"][idx] = P.D
        out["order"][idx] = o
    return out


def make_table(
    path: Path,
    axis,
    *,
    jl=JL,
    stiff=STIFF,
    kp: float = KP,
    ki: float = KI,
    kpp: float = KPP,
    mutate=None,
    gamma_factor: float | None = None,
) -> Path:
    """Write a gridded table with the PI / P controllers at every node.

    ``mutate(index, velocity_sections) -> sections`` changes a node's velocity
    controller; ``gamma_factor`` stores the generalized plants (standard weights),
    the continuous controllers and gamma = norm * factor, so that the gamma re-check runs.
    """
    shape = (len(jl), len(stiff))
    vs = np.zeros(shape + (2, 6))
    ps = np.zeros(shape + (1, 6))
    pos = discretize(control.tf([kpp], [1.0]), TS)
    for idx in np.ndindex(*shape):
        s = _sections(kp, ki)
        vs[idx] = mutate(idx, s) if mutate else s
        ps[idx] = pos
    mesh = np.meshgrid(np.array(jl), np.array(stiff), indexing="ij")
    plant = axis.as_dict(include_limits=True)
    plant["link_inertia"] = mesh[0]
    plant["stiffness"] = mesh[1]
    point_data: dict[str, np.ndarray] = {}
    provenance = {"created_by": "tests/test_verify.py"}
    genplant: dict[str, dict] = {}
    if gamma_factor is not None:
        gv, gp = np.zeros(shape), np.zeros(shape)
        plants: dict[str, dict] = {"velocity": {}, "position": {}}
        Kv, Kp = control.ss(pi_controller(kp, ki)), control.ss(control.tf([kpp], [1.0]))
        for idx in np.ndindex(*shape):
            P = _genplants(axis, jl[idx[0]], stiff[idx[1]], kp, ki)
            plants["velocity"][idx], plants["position"][idx] = P["velocity"], P["position"]
            gv[idx] = hinf_norm(control.ss(P["velocity"].lft(Kv, 1, 1)))[0] * gamma_factor
            gp[idx] = hinf_norm(control.ss(P["position"].lft(Kp, 1, 1)))[0] * gamma_factor
        genplant = {lp: _pad(plants[lp], shape) for lp in plants}
        point_data.update({"velocity/gamma": gv, "position/gamma": gp})
        # the delivered continuous controllers: kp (s + ki) / s and kpp, [re, im] rows (NaN padded)
        point_data["velocity/continuous_zeros"] = np.tile([[-ki, 0.0]], shape + (1, 1))
        point_data["velocity/continuous_poles"] = np.tile([[0.0, 0.0]], shape + (1, 1))
        point_data["velocity/continuous_gain"] = np.full(shape, kp)
        point_data["position/continuous_zeros"] = np.full(shape + (1, 2), np.nan)
        point_data["position/continuous_poles"] = np.full(shape + (1, 2), np.nan)
        point_data["position/continuous_gain"] = np.full(shape, kpp)
        provenance["weights"] = "standard"
        provenance["specs"] = json.dumps("derived from each point's axis (docs/specs.md)")
    t = ScheduleTable.gridded(
        sample_time=TS,
        parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": np.array(jl, float), "stiffness": np.array(stiff, float)},
        plant=plant,
        velocity_sos=vs,
        position_sos=ps,
        point_data=point_data,
        provenance=provenance,
        genplant=genplant,
    )
    write_table(path, t)
    return path


def cfg_file(tmp_path: Path, extra: str = "", name: str = "cfg.toml") -> Path:
    p = tmp_path / name
    p.write_text(FAST + "\n" + extra)
    return p


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    """``lpv-hinf verify ARGS`` in this process (``--workers 1`` unless the test asks for workers:
    these tables are tiny, and test_parallel_run_gives_the_sequential_result covers the pool)."""
    if "--workers" not in args and "--dask" not in args:
        args = (*args, "--workers", "1")
    code = main(["verify", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def pi_path(tmp_path_factory, axis) -> Path:
    return make_table(tmp_path_factory.mktemp("pi") / "pi.h5", axis, gamma_factor=1.02)


# ---------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------


def test_defaults_file_matches_dataclass():
    cfg = V.load_config()
    assert cfg.thresholds == V.Thresholds()
    assert cfg.box == V.BoxSettings()
    assert cfg.moving == V.MovingSettings()
    assert cfg.baseline is True
    th = cfg.thresholds
    assert (th.disk_margin, th.sensitivity_peak, th.zeta_min, th.overshoot) == (0.4, 2.0, 0.2, 0.1)
    assert (th.link_settling_grid, th.link_settling_mesh) == (2.0, 2.5)


def test_config_override_and_unknown_key(tmp_path, capsys, pi_path):
    p = tmp_path / "c.toml"
    p.write_text("[thresholds]\ndisk_margin = 0.7\n[box]\ndamping = 0.1\n")
    cfg = V.load_config(p)
    assert cfg.thresholds.disk_margin == 0.7 and cfg.thresholds.zeta_min == 0.2
    assert cfg.box.relative["damping"] == 0.1 and cfg.box.relative["link_inertia"] == 0.3
    p.write_text("[thresholds]\ndisk_margn = 0.7\n")
    with pytest.raises(V.VerifyConfigError, match="thresholds.disk_margn"):
        V.load_config(p)
    code, out, err = run_cli(capsys, str(pi_path), "--config", str(p))
    assert code == 2
    assert err.count("\n") == 1 and "unknown key 'thresholds.disk_margn'" in err
    p.write_text("[moving]\nperiod = -1\n")
    with pytest.raises(V.VerifyConfigError, match="moving.period"):
        V.load_config(p)
    p.write_text("[nope]\nx = 1\n")
    with pytest.raises(V.VerifyConfigError, match=r"unknown table \[nope\]"):
        V.load_config(p)


def test_bad_input_exit_2(tmp_path, capsys, pi_path):
    # a truncated table
    data = pi_path.read_bytes()
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(data[: len(data) // 3])
    code, out, err = run_cli(capsys, str(bad))
    assert code == 2
    assert err.startswith("lpv-hinf: error: ") and err.count("\n") == 1
    assert str(bad) in err and "truncated or corrupted" in err
    # not HDF5 at all, a missing file, a bad --refine
    junk = tmp_path / "junk.h5"
    junk.write_text("hello")
    code, _, err = run_cli(capsys, str(junk))
    assert code == 2 and "not an HDF5 file" in err
    code, _, err = run_cli(capsys, str(tmp_path / "missing.h5"))
    assert code == 2 and "no such file" in err
    code, _, err = run_cli(capsys, str(pi_path), "--refine", "0")
    assert code == 2 and "--refine" in err and err.count("\n") == 1


# ---------------------------------------------------------------------------
# grid points, mesh, gamma
# ---------------------------------------------------------------------------


def test_bad_worker_count_exit_2(capsys, pi_path):
    code, _, err = run_cli(capsys, str(pi_path), "--workers", "0")
    assert code == 2 and "workers" in err and err.count("\n") == 1


def test_passing_table_exit_0(tmp_path, capsys, pi_path):
    # the command's default executor: a pool of two worker processes
    code, out, err = run_cli(
        capsys,
        str(pi_path),
        "--refine",
        "2",
        "--quick",
        "--config",
        str(cfg_file(tmp_path)),
        "--workers",
        "2",
    )
    assert code == 0, out
    assert "PASSED" in out
    for name in (
        "grid/velocity/stable",
        "grid/velocity/disk_margin",
        "grid/velocity/gamma_ratio",
        "grid/position/gamma_ratio",
        "mesh/velocity/stable",
        "delay/velocity/stable",
    ):
        assert name in out


def test_gamma_recheck_pass_and_fail(tmp_path, axis, pi_path):
    cfg = V.load_config(cfg_file(tmp_path))
    res = V.verify_table(pi_path, refine=1, config=cfg, quick=True, progress=False)
    ratios = [c for c in res.checks if c.name.endswith("gamma_ratio")]
    assert len(ratios) == 8 and all(c.passed for c in ratios)
    assert all(abs(c.value - 1 / 1.02) < 1e-6 for c in ratios)  # both sides computed the same norm
    rec = res.grid[0].gamma["velocity"]
    assert rec.norm == pytest.approx(rec.gamma / 1.02, rel=1e-6)
    low = make_table(tmp_path / "low.h5", axis, gamma_factor=0.5)  # gamma claims half the true norm
    res = V.verify_table(low, refine=1, config=cfg, quick=True, progress=False)
    bad = {c.name for c in res.failed}
    assert bad == {"grid/velocity/gamma_ratio", "grid/position/gamma_ratio"}
    assert all(c.value == pytest.approx(2.0, rel=1e-6) for c in res.failed)


def test_destabilised_grid_point_is_named(tmp_path, capsys, axis):
    def flip(idx, s):
        if idx == (1, 0):
            s = s.copy()
            s[0, :3] *= -1.0  # sign flip: positive feedback
        return s

    path = make_table(tmp_path / "flip.h5", axis, mutate=flip)
    rep = tmp_path / "report"
    code, out, err = run_cli(
        capsys,
        str(path),
        "--refine",
        "2",
        "--quick",
        "--config",
        str(cfg_file(tmp_path)),
        "--report",
        str(rep),
    )
    assert code == 1
    line = "FAIL grid/velocity/stable at grid (1, 0) (link_inertia=1800, stiffness=2e+06)"
    assert line in out
    assert "FAIL grid/position/stable at grid (1, 0)" in out
    failed_grid = {ln.split(" at ")[1].split(":")[0] for ln in out.splitlines() if "FAIL grid/" in ln}
    assert failed_grid == {"grid (1, 0) (link_inertia=1800, stiffness=2e+06)"}
    # the report: JSON with every point, figures, one self-contained HTML page with the failures
    doc = json.loads((rep / "verify.json").read_text())
    assert doc["passed"] is False and len(doc["grid"]) == 4 and len(doc["mesh"]) == 5
    assert any(f["name"] == "grid/velocity/stable" and f["point"]["index"] == [1, 0] for f in doc["failed"])
    html = (rep / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 8 and '<img src="heat_' not in html
    assert "grid/velocity/stable" in html and "Failed checks" in html
    for stem in ("disk_margin", "sensitivity_peak", "zeta_min", "link_settling", "load_iae"):
        assert (rep / f"heat_{stem}.png").stat().st_size > 1000
    assert (rep / "worst_bode.png").exists() and (rep / "worst_steps.png").exists()
    assert doc["worst"]["point"]["index"] == [1, 0]
    ver = read_table(rep / "verified_table.h5").verification
    assert ver["failed_checks"][1, 0] > 0 and ver["failed_checks"][0, 0] == 0


def test_interpolation_failure_between_points(tmp_path, capsys, axis):
    def split(idx, s):
        return _sections(KP, KI, split=20.0 if (idx[0] + idx[1]) % 2 == 0 else 0.05)

    path = make_table(tmp_path / "split.h5", axis, mutate=split)
    # every node holds exactly the PI (the two gains multiply to 1) ...
    sched = Schedule.load(path)
    k = sched.controller_at("velocity", link_inertia=JL[0], stiffness=STIFF[0]).sos
    assert np.allclose(
        control.tf(sos_ss(k, TS)).num[0][0], control.tf(sos_ss(_sections(KP, KI), TS)).num[0][0]
    )
    code, out, err = run_cli(
        capsys, str(path), "--refine", "2", "--quick", "--config", str(cfg_file(tmp_path))
    )
    assert code == 1
    assert "FAIL grid/" not in out  # ... and passes there,
    assert (
        "FAIL mesh/velocity/stable at mesh (1, 0) (link_inertia=1550, stiffness=2e+06)" in out
    )  # not between


def test_mesh_points():
    t = ScheduleTable.gridded(
        sample_time=TS,
        parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": np.array([1.0, 2.0, 4.0]), "stiffness": np.array([5.0])},
        plant={},
        velocity_sos=np.zeros((3, 1, 1, 6)),
        position_sos=np.zeros((3, 1, 1, 6)),
    )
    ax = V.refined_axes(t, 4)
    assert np.allclose(ax["link_inertia"], [1, 1.25, 1.5, 1.75, 2, 2.5, 3, 3.5, 4]) and ax[
        "stiffness"
    ].tolist() == [5]
    pts = V.mesh_points(t, 4)
    assert [p.params["link_inertia"] for p in pts] == [1.25, 1.5, 1.75, 2.5, 3.0, 3.5]
    t2 = dataclasses.replace(
        t, axes={"link_inertia": np.array([1.0, 2.0]), "stiffness": np.array([5.0, 7.0])}
    )
    assert len(V.mesh_points(t2, 3)) == 4 * 4 - 4  # all combinations of the refined axes but the nodes
    assert V.mesh_points(t2, 1) == []


# ---------------------------------------------------------------------------
# uncertainty box and delay
# ---------------------------------------------------------------------------


def test_box_and_delay(tmp_path, axis):
    Cv = sos_ss(_sections(KP, KI), TS)
    Cp = sos_ss(discretize(control.tf([KPP], [1.0]), TS), TS)
    box = V.BoxSettings(samples=3, optimizer_evaluations=8)
    ok = V.box_search(axis, Cv, Cp, TS, box)
    assert ok.stable and ok.worst_score > 0.4 and ok.evaluations >= 8
    assert set(ok.worst) == {"link_inertia", "stiffness", "motor_inertia"}
    assert V.box_search(axis, Cv, Cp, TS, box) == ok  # deterministic
    d = V.delay_check(axis, Cv, Cp, TS)
    assert d.velocity_radius < 1 and d.velocity_disk_margin > 0.2
    # a velocity gain near the stability limit: stable at the node, unstable in the box
    hot = sos_ss(_sections(KP * 40, KI), TS)
    nominal = V._robust_eval(axis, hot, Cp, TS)
    assert nominal.velocity_radius < 1
    bad = V.box_search(axis, hot, Cp, TS, box)
    assert not bad.stable and bad.worst["motor_inertia"].relative < 0
    assert V.delay_check(axis, hot, Cp, TS).velocity_radius > 1


def test_box_figures_agree_with_the_full_loop_evaluation(axis):
    """BoxLoopFigures (the box search's evaluator) against _robust_eval (loops.py closed loops and the
    checked disk margin, AB13DD reconciled with a sweep): radii to 1e-10, disk margins to 1e-8
    relative, on plants spread over the default box, for the PI / P pair, a higher-order velocity
    controller (PI, lead, low-pass) with a velocity prefilter, and a loop unstable in part of the box."""
    from lpv_hinf.analysis.box_figures import BoxLoopFigures

    Cp = sos_ss(discretize(control.tf([KPP], [1.0]), TS), TS)
    lead = control.tf([1 / 40.0, 1.0], [1 / 400.0, 1.0])
    rich = control.series(pi_controller(KP, KI), lead, control.tf([3000.0**2], [1.0, 4200.0, 3000.0**2]))
    Cr = sos_ss(discretize(rich, TS), TS)
    Fv = sos_ss(discretize(control.tf([1.0], [0.02, 1.0]), TS), TS)
    cases = [(sos_ss(_sections(KP, KI), TS), None), (Cr, Fv), (sos_ss(_sections(KP * 40, KI), TS), None)]
    rng = np.random.default_rng(3)
    unstable = 0
    for Cv, F in cases:
        fig = BoxLoopFigures(Cv, Cp, TS, F)
        corners = [[0.0, 0.0, 0.0], [1.0, -1.0, 1.0], [-1.0, 1.0, -1.0]]
        for x in np.vstack([corners, rng.uniform(-1, 1, (4, 3))]):
            ax = axis.with_(
                link_inertia=axis.link_inertia * (1 + 0.3 * x[0]),
                stiffness=axis.stiffness * (1 + 0.2 * x[1]),
                motor_inertia=axis.motor_inertia * (1 + 0.2 * x[2]),
            )
            fast, full = fig(ax), V._robust_eval(ax, Cv, Cp, TS, F)
            for loop in ("velocity", "position"):
                r = full.radius(loop)
                assert fast.radius(loop) == pytest.approx(r, abs=1e-10)
                if r < 1.0:
                    assert fast.disk_margin(loop) == pytest.approx(full.disk_margin(loop), rel=1e-8)
                else:
                    unstable += 1
                    assert fast.disk_margin(loop) == 0.0 == full.disk_margin(loop)
    assert unstable > 0  # the hot controller leaves the stable region somewhere in the box


def test_box_failure_named_by_verify(tmp_path, axis):
    path = make_table(tmp_path / "hot.h5", axis, kp=KP * 40, jl=(1547.0,), stiff=(2.4e6,))
    relax = (
        "[thresholds]\ndisk_margin = 0.0\nsensitivity_peak = 1e9\nzeta_min = 0.0\novershoot = 1e9\n"
        "link_settling_grid = inf\n"
    )
    cfg = V.load_config(cfg_file(tmp_path, relax))
    res = V.verify_table(path, refine=1, config=cfg, quick=False, progress=False)
    names = {c.name for c in res.failed}
    assert "box/stable" in names and "delay/velocity/stable" in names
    assert not any(n.startswith("grid/") for n in names), names
    assert res.moving.skipped == "the link-inertia axis has a single value" and not res.moving.cases


# ---------------------------------------------------------------------------
# moving parameter
# ---------------------------------------------------------------------------


def test_cascade_simulation_matches_lti_loop(axis, pi_path):
    """With frozen parameters and no saturation the runner + plant simulation is the discrete
    position loop of lpv_hinf.analysis.loops (same sampled motor and link positions)."""
    sched = Schedule.load(pi_path)
    plant = V.PlantModel(read_table(pi_path))
    n = 1601
    t = TS * np.arange(n)
    params = {"link_inertia": np.full(n, JL[0]), "stiffness": np.full(n, STIFF[0])}
    sim = V.simulate_cascade(sched, plant, t, params, np.full(n, 0.05))
    ax = plant.at({"link_inertia": JL[0], "stiffness": STIFF[0]})
    loop = position_loop(
        ax, sos_ss(_sections(KP, KI), TS), sos_ss(discretize(control.tf([KPP], [1.0]), TS), TS), Ts=TS
    )
    _, y = simulate(loop.sys, 0, (n - 1) * TS)
    assert not sim.saturated.any()
    assert np.max(np.abs(sim.motor_position - 0.05 * y[loop.index("motor_position")])) < 1e-9
    assert np.max(np.abs(sim.link_position - 0.05 * y[loop.index("link_position")])) < 1e-9


def test_moving_plant_rescaling_is_exact(pi_path):
    """The fast path (link row rescaled by Jl_ref / Jl) equals the model rebuilt at each inertia."""
    plant = V.PlantModel(read_table(pi_path))
    mp = V._MovingPlant(plant)
    for jl, rate in ((1300.0, 0.0), (1750.0, 4000.0), (1412.5, -6000.0)):
        p = {"link_inertia": jl, "stiffness": 2.3e6}
        A, B = mp.matrices(p, rate)
        A2, B2 = V._plant_matrices(plant.at(p), rate)
        assert np.allclose(A, A2, rtol=1e-13, atol=0) and np.array_equal(B, B2)


def test_moving_parameter_deterministic_with_figure(tmp_path, pi_path):
    from lpv_hinf.analysis.report import moving_figure, plot_moving

    cfg = V.load_config(cfg_file(tmp_path))
    table = read_table(pi_path)
    sched, plant = Schedule.from_table(table), V.PlantModel(table)
    a = V.moving_parameter(sched, plant, cfg.moving, progress=False)
    b = V.moving_parameter(sched, plant, cfg.moving, progress=False)
    assert set(a.cases) == {"example", "sweep", "fast"}
    for name in a.cases:
        assert a.cases[name].metrics == b.cases[name].metrics
        assert np.array_equal(a.cases[name].series.motor_position, b.cases[name].series.motor_position)
    m = a.cases["sweep"].metrics
    assert m.finite and m.growth < cfg.thresholds.moving_growth and m.twist_peak > 0
    checks = V.moving_checks(a, cfg.thresholds, cfg.moving)
    assert len(checks) == 6 and all(c.passed for c in checks), [c.describe() for c in checks]
    jl = a.cases["sweep"].series.parameters["link_inertia"]
    assert jl.min() == pytest.approx(JL[0]) and jl.max() == pytest.approx(JL[1], rel=1e-3)
    assert np.max(np.abs(np.diff(jl))) / TS == pytest.approx(a.mapping.rate_bound, rel=1e-6)
    ex = a.cases["example"].series.parameters["link_inertia"]
    assert JL[0] - 1e-6 <= ex.min() and ex.max() <= JL[1] + 1e-6
    fig = moving_figure("sweep", a.cases["sweep"])
    labels = [ln.get_label() for axx in fig.axes for ln in axx.get_lines()]
    assert "motor" in labels and any(lb.startswith("link") for lb in labels) and "link inertia" in labels
    p = plot_moving("sweep", a.cases["sweep"], tmp_path / "moving.png")
    assert p.stat().st_size > 10000


def test_parallel_run_gives_the_sequential_result(tmp_path, axis):
    """verify_table on a process pool (the schedule's executor, two workers) and in-process give
    the same verify.json (every number, every check, in the same order; only the timings differ) and
    the same moving-parameter time series.  One node's velocity controller has its sign flipped
    (unstable there and in the box around it), the box search and the moving cases run, and so do
    both PI yardsticks."""
    from lpv_hinf.workflow.executors import make_executor

    def flip(idx, s):
        if idx == (2, 1):
            s = s.copy()
            s[0, :3] *= -1.0
        return s

    jl, stiff = (1300.0, 1800.0, 2300.0), (2.0e6, 2.8e6)
    path = make_table(tmp_path / "par.h5", axis, jl=jl, stiff=stiff, gamma_factor=1.02, mutate=flip)
    cfg = dataclasses.replace(V.load_config(cfg_file(tmp_path)), baseline=True)
    seq = V.verify_table(path, refine=2, config=cfg, progress=False)
    with make_executor("process", workers=2) as ex:
        par = V.verify_table(path, refine=2, config=cfg, progress=False, executor=ex)
    a, b = seq.to_json(), par.to_json()
    for d in (a, b):
        d.pop("elapsed_s")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert [c.as_dict() for c in seq.checks] == [c.as_dict() for c in par.checks]
    assert {"grid", "mesh", "box", "delay", "moving", "baseline"} <= {c.stage for c in seq.checks}
    assert not seq.passed and any(c.name == "grid/velocity/stable" for c in seq.failed)
    assert all("baseline" in r for r in a["grid"] if r.get("metrics"))
    for name, case in seq.moving.cases.items():
        for sig, x in case.series.signals().items():
            assert np.array_equal(x, par.moving.cases[name].series.signals()[sig], equal_nan=True), (
                name,
                sig,
            )


def test_moving_parameter_failure(tmp_path, axis):
    def flip(idx, s):
        s = s.copy()
        s[0, :3] *= -1.0
        return s

    path = make_table(tmp_path / "flip_all.h5", axis, mutate=flip)
    cfg = V.load_config(cfg_file(tmp_path))
    table = read_table(path)
    mv = V.moving_parameter(Schedule.from_table(table), V.PlantModel(table), cfg.moving, progress=False)
    checks = V.moving_checks(mv, cfg.thresholds, cfg.moving)
    failed = {c.name for c in checks if not c.passed and not c.informational}
    # positive feedback runs the axis away at the current limit: the link never follows the reference
    assert {"moving/example/settled_error", "moving/sweep/settled_error"} <= failed
    sweep = mv.cases["sweep"].metrics
    assert sweep.saturated_fraction > 0.5 and sweep.link_error_settled > 10 * cfg.moving.amplitude


# ---------------------------------------------------------------------------
# baseline and report
# ---------------------------------------------------------------------------


def test_baseline_is_informational_and_cached(tmp_path, capsys, axis, monkeypatch):
    path = make_table(tmp_path / "one.h5", axis, jl=(1547.0,), stiff=(2.4e6,), gamma_factor=1.05)
    cfg = cfg_file(tmp_path, "", name="c.toml")
    cfg.write_text(cfg.read_text().replace("enabled = false", "enabled = true"))
    rep = tmp_path / "rep"
    code, out, _ = run_cli(
        capsys, str(path), "--refine", "1", "--quick", "--config", str(cfg), "--report", str(rep)
    )
    assert code == 0, out
    doc = json.loads((rep / "verify.json").read_text())
    b = doc["grid"][0]["baseline"]
    assert b["gains"]["kp"] > 0 and b["metrics"]["velocity"]["stable"] is True
    assert "link settling [1/f_ar]" in doc["comparison"]
    assert "H-infinity schedule vs the reference-tuned PI" in out and "baseline/velocity/disk_margin" in out
    assert "H-infinity schedule vs the robust PI" in out
    # the robust PI at the schedule's own damping, disk margin and noise gain, compared too
    r = doc["grid"][0]["robust_baseline"]
    assert r["gains"]["kp"] > 0 and r["metrics"]["velocity"]["stable"] is True
    # feasible exactly when the re-measured bounds hold (to 0.1 %)
    assert (r["gains"]["feasible"] == 1.0) == (r["gains"]["violation"] <= 1e-3)
    assert "load IAE [rad]" in doc["comparison_robust_pi"]
    cache = json.loads((rep / "baseline_cache.json").read_text())
    ref_keys = [k for k in cache if not k.startswith("robust:")]
    assert len(ref_keys) == 1 and len(cache[ref_keys[0]]) == 3
    assert len(cache) == 2
    # the second run takes the tuned gains from the report's cache (no tuning)
    V._BASELINE_MEMO.clear()

    def no_tuning(*args, **kwargs):
        raise AssertionError("tune_pi called although the gains are cached")

    monkeypatch.setattr("lpv_hinf.analysis.baseline.tune_pi", no_tuning)
    monkeypatch.setattr("lpv_hinf.analysis.baseline.tune_robust_pi", no_tuning)
    code, _, _ = run_cli(
        capsys, str(path), "--refine", "1", "--quick", "--config", str(cfg), "--report", str(rep)
    )
    assert code == 0
    doc2 = json.loads((rep / "verify.json").read_text())
    assert doc2["grid"][0]["baseline"]["gains"] == b["gains"]
    # an informational failure never fails the run
    res = V.VerifyResult("x", read_table(path), V.load_config(), 1, True)
    res.checks.append(
        V.Check(
            stage="baseline",
            loop="velocity",
            metric="stable",
            value=2.0,
            limit=1.0,
            relation="stable",
            informational=True,
        )
    )
    assert res.passed and res.failed == []


# ---------------------------------------------------------------------------
# gamma re-check from the table alone, continuous loops, independence, warnings
# ---------------------------------------------------------------------------


def _analytic_table(path: Path, axis, gains: dict[tuple[int, int], float], gamma_of) -> Path:
    """The PI table with a hand-made generalized plant per point whose closed-loop norm is known.

    P: x' = -x + w + u, z = x, y = x (nmeas = ncon = 1), closed with the static controller u = K y,
    K = -k: x' = -(1 + k) x + w, so ||T_wz||_inf = 1 / (1 + k) (at w = 0).  Point (1, 1) carries an
    extra, decoupled state (order 2) and every other point is zero-padded to order 2: a re-check
    that kept the padding would see a pole at s = 0 (an unstable closed loop, infinite norm).
    """
    make_table(path, axis)
    t = read_table(path)
    shape = grid_shape_of(t)
    A, B = np.zeros(shape + (2, 2)), np.zeros(shape + (2, 2))
    C, D = np.zeros(shape + (2, 2)), np.zeros(shape + (2, 2))
    order = np.ones(shape, np.int64)
    A[..., 0, 0], B[..., 0, :] = -1.0, 1.0
    C[..., :, 0] = 1.0
    A[1, 1, 1, 1], order[1, 1] = -3.0, 2
    gp = {"A": A, "B": B, "C": C, "D": D, "order": order, "nmeas": 1, "ncon": 1}
    pd = dict(t.point_data)
    pd["velocity/continuous_zeros"] = np.full(shape + (1, 2), np.nan)
    pd["velocity/continuous_poles"] = np.full(shape + (1, 2), np.nan)
    pd["velocity/continuous_gain"] = np.array([[-gains[(i, j)] for j in range(2)] for i in range(2)])
    for part in ("zeros", "poles"):  # the position loop: the PI's proportional gain, stable as well
        pd[f"position/continuous_{part}"] = pd[f"velocity/continuous_{part}"]
    pd["position/continuous_gain"] = pd["velocity/continuous_gain"]
    gam = np.array([[gamma_of(gains[(i, j)]) for j in range(2)] for i in range(2)])
    pd["velocity/gamma"] = pd["position/gamma"] = gam
    write_table(path, dataclasses.replace(t, point_data=pd, genplant={"velocity": gp, "position": gp}))
    return path


def grid_shape_of(t) -> tuple[int, ...]:
    return tuple(t.axes[n].size for n in t.parameter_names)


def test_gamma_recheck_closes_the_stored_plant_with_the_stored_controller(tmp_path, axis):
    gains = {(0, 0): 1.0, (0, 1): 3.0, (1, 0): 0.5, (1, 1): 9.0}
    path = _analytic_table(tmp_path / "an.h5", axis, gains, lambda k: 1.0 / (1.0 + k))
    t = read_table(path)
    for idx, k in gains.items():
        g = V.gamma_recheck(t, idx)
        for lp in ("velocity", "position"):
            assert g[lp].norm == pytest.approx(1.0 / (1.0 + k), rel=1e-8)
            assert g[lp].ratio == pytest.approx(1.0, rel=1e-8)
        assert g["velocity"].order == (2 if idx == (1, 1) else 1)
    # a gamma claimed 20 % below the analytic norm is named at its point
    path = _analytic_table(tmp_path / "low.h5", axis, gains, lambda k: 0.8 / (1.0 + k))
    cfg = V.load_config(cfg_file(tmp_path))
    res = V.verify_table(path, refine=1, config=cfg, quick=True, progress=False)
    bad = [c for c in res.failed if c.name.endswith("gamma_ratio")]
    assert len(bad) == 8 and all(c.value == pytest.approx(1.25, rel=1e-8) for c in bad)
    # a destabilising stored controller (u = +y: x' = 0 x + w) gives an infinite norm, a failure
    path = _analytic_table(tmp_path / "unst.h5", axis, {**gains, (0, 1): -1.0}, lambda k: 1.0)
    res = V.verify_table(path, refine=1, config=cfg, quick=True, progress=False)
    bad = [c for c in res.failed if c.name == "grid/velocity/gamma_ratio"]
    assert [c.point.index for c in bad] == [(0, 1)] and math.isinf(bad[0].value)
    assert "unstable" in bad[0].note


def test_table_without_genplant_reports_gamma_not_available(tmp_path, capsys, axis):
    path = make_table(tmp_path / "old.h5", axis)  # like a table written before the generalized plants
    code, out, _ = run_cli(capsys, str(path), "--refine", "1", "--quick", "--config", str(cfg_file(tmp_path)))
    assert code == 0, out
    assert "gamma re-check of the velocity loop not available: the table has no /velocity/genplant" in out
    assert "gamma_ratio" not in out and "continuous loops not checked" in out


def test_continuous_loops_are_checked_with_the_same_targets(tmp_path, axis):
    # the stored continuous velocity controller with its sign flipped: the discrete sections (what
    # runs) are fine, the continuous design is not, and verify says so at that point only
    path = make_table(tmp_path / "ct.h5", axis, gamma_factor=1.02)
    t = read_table(path)
    gain = t.point_data["velocity/continuous_gain"].copy()
    gain[0, 1] *= -1.0
    write_table(path, dataclasses.replace(t, point_data={**t.point_data, "velocity/continuous_gain": gain}))
    cfg = V.load_config(cfg_file(tmp_path))
    res = V.verify_table(path, refine=1, config=cfg, quick=True, progress=False)
    cont = {(c.name, c.point.index) for c in res.failed if c.name.startswith("continuous/")}
    assert ("continuous/velocity/stable", (0, 1)) in cont and {i for _, i in cont} == {(0, 1)}
    stable = next(c for c in res.failed if c.name == "continuous/velocity/stable")
    assert stable.value > 0 and stable.limit == 0.0 and "largest real part" in stable.describe()
    assert not any(c.name.startswith("grid/velocity/") and "gamma" not in c.name for c in res.failed)


def test_verify_imports_nothing_from_the_design_workflow():
    import subprocess
    import sys

    code = (
        "import sys, lpv_hinf.analysis.verify, lpv_hinf.analysis.targets; "
        "print(sorted(m for m in sys.modules if m.startswith('lpv_hinf.workflow')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    src = Path(V.__file__).read_text()
    assert "workflow" not in src.replace("nothing from :mod:`lpv_hinf.workflow`", "")


def test_floating_point_warnings_of_an_unstable_trace_do_not_leak(axis, monkeypatch):
    """A loop simulation that overflows (as an unstable trace does) warns nothing: the stable check
    reports the condition."""
    import warnings

    real = V.point_metrics

    def overflowing(*args, **kwargs):
        np.exp(np.array([1e4])) * np.array([np.inf]) - np.inf  # overflow, then inf - inf: invalid
        return real(*args, **kwargs)

    monkeypatch.setattr(V, "point_metrics", overflowing)
    Cv, Cp = sos_ss(_sections(-KP, KI), TS), sos_ss(discretize(control.tf([KPP], [1.0]), TS), TS)
    pt = V.Point("grid", (0, 0), {"link_inertia": axis.link_inertia})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec, checks = V._evaluate_point("grid", pt, axis, Cv, Cp, TS, 6.3, V.Thresholds(), 2.0)
    assert [w for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert not next(c for c in checks if c.name == "grid/velocity/stable").passed


def test_one_definition_of_the_targets(axis):
    """verify's thresholds are the targets' defaults, and target_checks (what schedule and design
    call) gives the same checks as verify's loop checks at a point."""
    from lpv_hinf.analysis import targets

    assert V.load_config().thresholds == targets.default_thresholds() == V.Thresholds()
    Cv, Cp = control.ss(pi_controller(KP, KI)), control.ss(control.tf([KPP], [1.0]))
    m = V.continuous_metrics(axis, Cv, Cp)
    checks = targets.target_checks(axis, Cv, Cp, m)
    assert targets.targets_met(checks) and len(checks) == 14
    assert {c.name.split("/")[0] for c in checks} == {"continuous"}
    pt = V.Point("grid", (0, 0), {})
    far = V.f_ar_hz(axis)
    _, via_verify = V._evaluate_point("continuous", pt, axis, Cv, Cp, None, far, V.Thresholds(), 2.0)
    assert [(c.name, c.passed) for c in via_verify] == [(c.name, c.passed) for c in checks]
    # a tighter overshoot limit than the PI's link overshoot fails exactly those checks
    th = dataclasses.replace(targets.default_thresholds(), overshoot=1e-6)
    bad = targets.failed(targets.target_checks(axis, Cv, Cp, m, thresholds=th))
    assert {c.name for c in bad} <= {
        f"continuous/{lp}/{o}_overshoot" for lp in ("velocity", "position") for o in ("motor", "link")
    } and bad


def test_moving_parameter_follows_a_robot_trajectory_file(tmp_path, pi_path):
    # a trajectory written by `lpv-hinf workspace` (here a hand-made one over [900, 2100] kg m^2)
    # is mapped onto the table's link-inertia axis and drives the "example" case
    t = np.linspace(0.0, 4.0, 2001)
    J = 1500.0 + 600.0 * np.sin(2 * np.pi * t / 4.0)
    traj = tmp_path / "j_trajectory.npz"
    np.savez(traj, joint=np.array("j"), t=t, link_inertia=J, min=900.0, max=2100.0, rate_bound=950.0)
    cfg_path = tmp_path / "moving.toml"
    cfg_path.write_text(
        f'[moving]\ntrajectory = "{traj}"\ntrajectory_duration = 3.0\nsweep_duration = 1.0\n'
        "period = 1.0\nramp_time = 0.2\n[baseline]\nenabled = false\n"
    )
    cfg = V.load_config(cfg_path)
    assert cfg.moving.trajectory == str(traj)
    mv = V.moving_parameter(
        Schedule.load(pi_path), V.PlantModel(read_table(pi_path)), cfg.moving, progress=False
    )
    m = mv.mapping
    assert m.arm_path == str(traj) and m.arm_inertia_range == (900.0, 2100.0)
    lo, hi = JL
    assert m.scale == pytest.approx((hi - lo) / 1200.0) and m.rate_bound == pytest.approx(950.0 * m.scale)
    ex = mv.cases["example"]
    assert ex.metrics.finite and ex.series.t[-1] == pytest.approx(3.0)
    # the simulated inertia is the file's, mapped affinely: its mid value 1500 lands at the axis centre
    jl = ex.series.parameters["link_inertia"]
    assert jl[0] == pytest.approx(lo + (1500.0 - 900.0) * m.scale, rel=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text("[moving]\ntrajectory = 3\n")
    with pytest.raises(V.VerifyConfigError, match="moving.trajectory"):
        V.load_config(bad)


# ---------------------------------------------------------------------------
# reference prefilters (format version 2)
# ---------------------------------------------------------------------------

FV = control.tf([1.0], [0.05, 1.0])  # velocity prefilter: a 50 ms lag
FP = control.tf([0.02, 1.0], [0.1, 1.0])  # position prefilter: a lag-lead with F(0) = 1


def _with_prefilters(src: Path, dst: Path) -> Path:
    """The table at ``src`` with both prefilters (discrete: Tustin at TS, unit-DC sections;
    continuous: their zpk as point data), written to ``dst``."""
    from lpv_hinf.implement.discrete import prefilter_sections

    t = read_table(src)
    shape = t.status.shape
    pd = dict(t.point_data)
    pfs = {}
    for loop, F in (("velocity", FV), ("position", FP)):
        pfs[loop] = np.broadcast_to(prefilter_sections(discretize(F, TS)), shape + (1, 6)).copy()
        z, p = control.zeros(F), control.poles(F)
        pd[f"{loop}/prefilter_continuous_zeros"] = np.tile(
            [[z[0].real, 0.0]] if z.size else [[np.nan] * 2], shape + (1, 1)
        )
        pd[f"{loop}/prefilter_continuous_poles"] = np.tile([[p[0].real, 0.0]], shape + (1, 1))
        pd[f"{loop}/prefilter_continuous_gain"] = np.full(shape, float(F.num[0][0][0] / F.den[0][0][0]))
    write_table(
        dst,
        dataclasses.replace(
            t, point_data=pd, velocity_prefilter_sos=pfs["velocity"], position_prefilter_sos=pfs["position"]
        ),
    )
    return dst


def test_reference_checks_use_the_prefilters_feedback_checks_do_not(tmp_path, axis, pi_path):
    from lpv_hinf.analysis.loops import velocity_loop
    from lpv_hinf.analysis.metrics import position_metrics, velocity_metrics
    from lpv_hinf.lti.norms import spectral_abscissa

    path = _with_prefilters(pi_path, tmp_path / "pf.h5")
    cfg = V.load_config(cfg_file(tmp_path))
    plain = V.verify_table(pi_path, refine=2, config=cfg, quick=True, progress=False)
    res = V.verify_table(path, refine=2, config=cfg, quick=True, progress=False)
    assert any("reference response checked with the table's prefilter" in n for n in res.notes)

    def values(r):
        return {(c.name, c.point.index if c.point else None): c.value for c in r.checks}

    a, b = values(plain), values(res)
    assert a.keys() == b.keys()
    feedback = ("stable", "disk_margin", "sensitivity_peak", "complementary_peak", "zeta_min")
    compared = {"feedback": 0, "settling": 0}
    for (name, idx), v in a.items():
        _, loop, metric = (name.split("/") + ["", ""])[:3]
        if loop == "velocity" and metric in feedback:
            assert b[(name, idx)] == v, name  # the velocity loop's own prefilter changes no feedback number
            compared["feedback"] += 1
        if loop == "velocity" and metric == "link_settling":
            assert b[(name, idx)] > v, name  # the 50 ms lag slows the link's reference response
            compared["settling"] += 1
    # grid (4), mesh (5) and continuous (4) points: 13 of each velocity check (at least four
    # feedback checks each: stability, disk margin, ||S||, zeta_min; plus the delay checks)
    assert compared["settling"] == 13 and compared["feedback"] >= 13 * 4
    ax = V.PlantModel(read_table(path)).at_index((0, 1))
    far = V.f_ar_hz(ax)
    sched = Schedule.load(path)
    p = {"link_inertia": JL[0], "stiffness": STIFF[1]}
    Cv, Cp = (V.controller_ss(sched.controller_at(lp, **p)) for lp in ("velocity", "position"))
    Fvd, Fpd = (control.ss(sos_ss(discretize(F, TS), TS)) for F in (FV, FP))
    # the discrete reference numbers are those of the loops with the prefilters in front (built in
    # one piece by lpv_hinf.analysis.metrics), the position loop closed through F_velocity
    mv = velocity_metrics(ax, Cv, Ts=TS, prefilter=Fvd)
    mp = position_metrics(ax, Cv, Cp, Ts=TS, prefilter=Fpd, velocity_prefilter=Fvd)
    assert b[("grid/velocity/link_settling", (0, 1))] == pytest.approx(mv.link.settling_time * far, rel=1e-9)
    assert b[("grid/position/link_settling", (0, 1))] == pytest.approx(mp.link.settling_time * far, rel=1e-9)
    assert b[("grid/position/motor_overshoot", (0, 1))] == pytest.approx(
        mp.motor.overshoot, rel=1e-9, abs=1e-12
    )
    rho = spectral_abscissa(position_loop(ax, Cv, Cp, Ts=TS, velocity_prefilter=Fvd).sys)
    assert b[("grid/position/stable", (0, 1))] == pytest.approx(rho, rel=1e-12)
    # the continuous loops use the stored continuous prefilters
    Kv = V.continuous_controller(read_table(path), "velocity", (0, 1))
    mc = velocity_metrics(ax, Kv, prefilter=FV, nyquist=math.pi / TS)
    assert b[("continuous/velocity/link_settling", (0, 1))] == pytest.approx(
        mc.link.settling_time * far, rel=1e-9
    )
    # and the figures' loops carry them: the link step response is the plain loop's driven by F r
    lp = V.loops_at(res, V.Point("grid", (0, 1), p))
    n = 3000
    _, y = simulate(lp.velocity.sys, 0, (n - 1) * TS)
    plain_loop = velocity_loop(ax, Cv, Ts=TS)
    rf = control.forced_response(Fvd, U=np.ones(n)).outputs
    want = control.forced_response(plain_loop.sys[plain_loop.index("link_velocity"), 0], U=rf).outputs
    np.testing.assert_allclose(y[lp.velocity.index("link_velocity")][:n], want, atol=1e-9)
