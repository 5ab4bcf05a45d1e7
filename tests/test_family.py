"""The family of designs over a grid: parallel run, checkpoints and resume, consistent sections."""

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest

from lpv_hinf import Schedule
from lpv_hinf.implement.table import read_table
from lpv_hinf.workflow.family import PointResult, align_sections, build_table, family_options, run_family
from lpv_hinf.workflow.gridfile import parse_grid

AXIS = {
    "motor_inertia": 0.009665199381804842,
    "link_inertia": 1547.0,
    "gear_ratio": 237.85342794284657,
    "stiffness": 2401201.61293671,
    "damping": 2003.0954025023814,
    "motor_friction": 0.009938086488590918,
    "link_friction": 7.86558869341982,
    "torque_constant": 1.053589,
    "current_limit": 40.0,
}


@pytest.fixture(scope="module")
def grid():
    d = {
        "name": "t",
        "axis": AXIS,
        "schedule": {"link_inertia": {"values": [1300.0, 1800.0]}, "stiffness": {"values": [2.2e6, 2.6e6]}},
    }
    return parse_grid(d, "t.toml", text=json.dumps(d))


@pytest.fixture(scope="module")
def full_run(grid, tmp_path_factory):
    ck = tmp_path_factory.mktemp("ck") / "t.ckpt"
    res = run_family(grid, options=family_options(grid), workers=2, checkpoint=ck, progress=False)
    return res, ck


def test_every_point_designed_and_tabled(grid, full_run, tmp_path):
    res, _ = full_run
    assert len(res) == 4 and all(r.ok for r in res.values()), [r.reason for r in res.values()]
    table, info = build_table(grid, res, options=family_options(grid))
    from lpv_hinf.implement.table import write_table

    p = tmp_path / "t.h5"
    write_table(p, table)
    t = read_table(p)
    n = t.velocity_sos.shape[-2]
    assert t.velocity_sos.shape == (2, 2, n, 6) and np.all(t.status == 0)
    # the generalized plants came through the worker processes and are in the table
    assert set(t.genplant) == {"velocity", "position"} and np.all(t.genplant["velocity"]["order"] > 0)
    assert np.all(t.verification["design_failed_checks"] >= 0)  # every point's targets evaluated
    # same number and order of sections: neighbouring coefficients are close
    assert info["velocity_jump"][0] < 0.5
    s = Schedule.load(p)
    c = s.controller_at("velocity", link_inertia=1550.0, stiffness=2.4e6)
    assert np.all(np.isfinite(c.sos))


def test_resume_after_a_kill_gives_the_same_results(grid, full_run, tmp_path):
    res, ck = full_run
    ck2 = tmp_path / "t.ckpt"
    shutil.copytree(ck, ck2)
    # a killed run: two points finished, one torn file
    files = sorted(ck2.glob("point_*.json"))
    files[0].unlink()
    files[1].write_text('{"index": [0, ')
    calls = []
    res2 = run_family(
        grid,
        options=family_options(grid),
        workers=1,
        checkpoint=ck2,
        resume=True,
        progress=False,
        on_result=calls.append,
    )
    assert len(calls) == 2  # only the missing and the torn point were redone
    for idx, r in res.items():
        np.testing.assert_array_equal(np.asarray(r.velocity_sos), np.asarray(res2[idx].velocity_sos))
        np.testing.assert_array_equal(np.asarray(r.position_sos), np.asarray(res2[idx].position_sos))


def test_resume_refuses_another_grid(grid, full_run, tmp_path):
    from lpv_hinf.errors import GridFileError

    _, ck = full_run
    other = parse_grid(
        {"axis": AXIS, "schedule": {"link_inertia": {"values": [1000.0, 2000.0]}}}, "o.toml", text="other"
    )
    with pytest.raises(GridFileError, match="different grid"):
        run_family(
            other, options=family_options(other), workers=1, checkpoint=ck, resume=True, progress=False
        )


def test_a_failed_point_is_recorded_with_its_reason(grid, full_run):
    res, _ = full_run
    bad = dict(res)
    r = bad[(1, 1)]
    bad[(1, 1)] = type(r)(index=(1, 1), ok=False, reason="velocity loop: no central controller")
    table, _ = build_table(grid, bad, options=family_options(grid))
    assert table.status[1, 1] == 1 and "central" in table.status_reason[1, 1]
    assert np.all(np.isnan(table.velocity_sos[1, 1]))


def test_align_sections_reorders_to_match_neighbours():
    Ts = 1e-3
    a = np.array([[1, -0.5, 0, 1, -0.9, 0], [1, 0.2, 0.1, 1, -1.5, 0.6]], float)
    b = a[::-1].copy()
    out = align_sections({(0,): a, (1,): b}, (2,), Ts)
    np.testing.assert_allclose(out[0, :, 3:], out[1, :, 3:])
    # every point keeps its own transfer function
    from lpv_hinf.implement.discrete import sos_response

    w = np.logspace(0, 3, 20)
    for k, s in ((0, a), (1, b)):
        np.testing.assert_allclose(sos_response(out[k], Ts, w), sos_response(s, Ts, w), rtol=1e-9)


def test_align_sections_keeps_a_splitting_pair_in_one_row():
    # a complex pole pair at one point becomes two real poles at the neighbour: same row
    Ts = 1e-3
    pair = np.poly([0.95 + 0.02j, 0.95 - 0.02j]).real
    reals = np.poly([0.96, 0.94])
    other = np.poly([0.5, 0.2])
    a = np.array([np.r_[1, 0, 0, pair], np.r_[1, 0, 0, other]])
    b = np.array([np.r_[1, 0, 0, other], np.r_[1, 0, 0, reals]])
    out = align_sections({(0,): a, (1,): b}, (2,), Ts)
    row = int(np.argmin(np.abs(out[0, :, 4] - pair[1])))
    np.testing.assert_allclose(out[1, row, 3:], reals, atol=1e-12)


def test_align_sections_pairs_real_roots_by_their_tracks():
    # point 0 has four real poles, given in rows (0.6, 0.5) and (0.985, 0.2); at point 1
    # the two slowest-moving tracks (0.985 and 0.6) are one complex pair.  The rows must
    # follow the tracks: (0.985, 0.6) in the row of the pair, (0.5, 0.2) in the other,
    # so that each row's coefficients go continuously from one point to the next.
    Ts = 1e-3
    a = np.array([np.r_[1, 0, 0, np.poly([0.6, 0.5])], np.r_[1, 0, 0, np.poly([0.985, 0.2])]])
    pair = np.poly([0.95 + 0.02j, 0.95 - 0.02j]).real
    b = np.array([np.r_[1, 0, 0, pair], np.r_[1, 0, 0, np.poly([0.5, 0.2])]])
    out = align_sections({(0,): a, (1,): b}, (2,), Ts)
    row_pair = int(np.argmin(np.abs(out[1, :, 4] - pair[1])))
    np.testing.assert_allclose(out[1, row_pair, 3:], pair, atol=1e-12)
    np.testing.assert_allclose(np.sort(np.roots(out[0, row_pair, 3:]).real), [0.6, 0.985], atol=1e-12)
    np.testing.assert_allclose(np.sort(np.roots(out[0, 1 - row_pair, 3:]).real), [0.2, 0.5], atol=1e-12)


# ---------------------------------------------------------------------------
# targets, exit status, generalized plants in the table (one point, designed in this process)
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def one_point_grid(tmp_path_factory):
    d = tmp_path_factory.mktemp("one")
    text = (
        "name = 'one'\nsample_time = 0.0005\n[axis]\n"
        + "".join(f"{k} = {v!r}\n" for k, v in AXIS.items())
        + "[schedule.link_inertia]\nvalues = [1547.0]\n[schedule.stiffness]\nvalues = [2401201.61293671]\n"
    )
    p = d / "one.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def strict_run(one_point_grid, tmp_path_factory):
    """``lpv-hinf schedule`` on one point with a disk-margin target no loop can meet (2.5: the
    balanced disk margin is at most 2), run in this process (a thread executor) so that the
    stricter thresholds apply, and with a crossover limit low enough to warn."""
    import concurrent.futures as cf
    import contextlib
    import io

    from lpv_hinf.analysis import targets
    from lpv_hinf.workflow.schedule_command import run_schedule

    strict = dataclasses.replace(targets.default_thresholds(), disk_margin=2.5)
    mp = pytest.MonkeyPatch()
    mp.setattr(targets, "default_thresholds", lambda: strict)
    mp.setattr(targets, "CROSSOVER_NYQUIST_FRACTION", 1e-3)
    out_path = tmp_path_factory.mktemp("strict") / "one.h5"
    out, err = io.StringIO(), io.StringIO()
    try:
        with cf.ThreadPoolExecutor(1) as ex, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = run_schedule(one_point_grid, out_path, executor=ex)
    finally:
        mp.undo()
    return code, out.getvalue(), err.getvalue(), out_path, strict


def test_schedule_exits_1_and_names_the_missed_targets(strict_run):
    code, out, err, path, _ = strict_run
    assert code == 1, out
    assert "points meeting every target" in out and ": 0 of 1 designed" in out
    line = next(ln for ln in out.splitlines() if "FAIL grid/velocity/disk_margin" in ln)
    assert "at grid (0, 0) (link_inertia=1547, stiffness=2.4012e+06)" in line and "limit >= 2.5" in line
    assert "FAIL continuous/position/disk_margin" in out and "--allow-failures" in out
    t = read_table(path)  # the table is written all the same, with the failed checks per point
    assert t.verification["design_failed_checks"][0, 0] == 4  # disk margin, both loops, ct and dt
    assert "grid/velocity/disk_margin" in t.verification["design_failed_check_names"][0, 0]
    # one warning line per loop on stderr (crossover above the lowered limit)
    warn = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 2 and "velocity loop crossover" in warn[0] and "Nyquist" in warn[0]


def test_schedule_and_verify_agree_on_what_fails(strict_run):
    from lpv_hinf.analysis import verify as V

    _, out, _, path, strict = strict_run
    cfg = dataclasses.replace(V.load_config(), thresholds=strict, baseline=False)
    res = V.verify_table(path, refine=1, config=cfg, quick=True, progress=False)
    in_verify = {c.name for c in res.failed if c.name.split("/")[0] in ("grid", "continuous")}
    in_verify -= {"grid/velocity/gamma_ratio", "grid/position/gamma_ratio"}  # verify's own extra check
    in_schedule = set(str(read_table(path).verification["design_failed_check_names"][0, 0]).split())
    assert in_schedule and in_verify == in_schedule


def test_the_table_carries_what_the_gamma_recheck_needs(strict_run):
    """The generalized plants of the synthesis are in the table; closed with the stored continuous
    controllers they give a norm between the LMI optimum (no controller does better) and gamma
    (within the tolerance of verify: the delivered controller is simplified after synthesis)."""
    from lpv_hinf.analysis import verify as V

    _, _, _, path, _ = strict_run
    t = read_table(path)
    assert set(t.genplant) == {"velocity", "position"}
    g = V.gamma_recheck(t, (0, 0))
    for lp in ("velocity", "position"):
        gp = t.genplant[lp]
        assert (gp["nmeas"], gp["ncon"]) == (1, 1) and gp["order"][0, 0] == gp["A"].shape[-1]
        assert g[lp].gamma_opt * (1 - 1e-3) <= g[lp].norm <= g[lp].gamma * 1.05, g[lp]


def test_allow_failures_exits_0(one_point_grid, strict_run, tmp_path, capsys):
    # the strict run's checkpoint, resumed: nothing is redesigned, only the exit status differs
    from lpv_hinf.workflow.family import _targets_met
    from lpv_hinf.workflow.schedule_command import run_schedule

    _, _, _, path, _ = strict_run
    shutil.copytree(path.with_name(path.name + ".ckpt"), tmp_path / "one.h5.ckpt")
    files = list((tmp_path / "one.h5.ckpt").glob("point_*.json"))
    (r,) = [PointResult.from_json(json.loads(p.read_text())) for p in files]
    assert not _targets_met(r)
    assert run_schedule(one_point_grid, tmp_path / "one.h5", resume=True, allow_failures=True) == 0
    out = capsys.readouterr().out
    assert "FAIL grid/velocity/disk_margin" in out and "exit 1" not in out
    assert run_schedule(one_point_grid, tmp_path / "one.h5", resume=True) == 1


def test_crossover_warning_one_line():
    from lpv_hinf.analysis.targets import crossover_warning

    # Ts = 1 ms: Nyquist pi / Ts = 3141.6 rad/s, a fifth of it 628.3 rad/s
    assert crossover_warning("velocity", 600.0, 1e-3) is None
    w = crossover_warning("velocity", 700.0, 1e-3, where=" at (0, 0)")
    assert w.count("\n") == 0 and "700 rad/s at (0, 0)" in w and "628.3 rad/s" in w
    assert crossover_warning("position", math.nan, 1e-3) is None


def test_design_point_silences_floating_point_warnings(grid, monkeypatch):
    """An overflowing (unstable) simulation inside a point's design warns nothing on stderr; the
    point reports what happened instead."""
    import warnings

    from lpv_hinf.errors import SynthesisError
    from lpv_hinf.workflow import design
    from lpv_hinf.workflow.family import design_point

    def overflowing(*args, **kwargs):
        np.exp(np.array([1e4])) - np.inf  # overflow, then inf - inf
        raise SynthesisError("velocity loop: unstable trace")

    monkeypatch.setattr(design, "design_velocity", overflowing)
    opts = dataclasses.asdict(family_options(grid))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = design_point(((0, 0), AXIS, None, opts))
    assert [w for w in caught if issubclass(w.category, RuntimeWarning)] == []
    assert not r.ok and r.reason == "velocity loop: unstable trace"


# ------------------------------------------------------------------ reference prefilters


def _setpoint_design(loop: str, ki: float, b: float, Ts: float = 5e-4):
    """A loop design carrying a real prefilter: the PI setpoint weight (b s + ki) / (s + ki)."""
    from types import SimpleNamespace

    from lpv_hinf.analysis.baseline import setpoint_prefilter
    from lpv_hinf.implement.discrete import discretize

    F = setpoint_prefilter(ki, b)
    return SimpleNamespace(loop=loop, prefilter=F, prefilter_sos=discretize(F, Ts))


def test_build_table_writes_each_points_prefilter(grid, full_run, tmp_path):
    from lpv_hinf.implement.discrete import sos_response
    from lpv_hinf.implement.table import write_table
    from lpv_hinf.workflow.family import _prefilter_of

    res, _ = full_run
    withpf = {}
    kib = {}
    for idx, r in res.items():
        ki, b = 8.0 + 4.0 * idx[0] + 2.0 * idx[1], 0.3 + 0.2 * idx[1]
        sos, zpk = _prefilter_of(_setpoint_design("velocity", ki, b))
        withpf[idx] = dataclasses.replace(r, velocity_prefilter_sos=sos, velocity_prefilter_zpk=zpk)
        kib[idx] = (ki, b)
    table, info = build_table(grid, withpf, options=family_options(grid))
    p = tmp_path / "pf.h5"
    write_table(p, table)
    t = read_table(p)
    pf = t.velocity_prefilter_sos
    assert pf.shape[:2] == (2, 2) and t.position_prefilter_sos.shape == (2, 2, 1, 6)
    w = np.array([0.0, 1.0, 30.0, 300.0])
    for idx, (ki, b) in kib.items():
        # the stored sections are the point's own prefilter (independent: the Tustin map of
        # (b s + ki) / (s + ki) evaluated directly), with unit DC gain in every row
        zw = np.exp(1j * w * 5e-4)
        c = 2.0 / 5e-4 * (zw - 1) / (zw + 1)
        np.testing.assert_allclose(sos_response(pf[idx], 5e-4, w), (b * c + ki) / (c + ki), rtol=1e-9)
        np.testing.assert_allclose(pf[idx][:, :3].sum(1), pf[idx][:, 3:].sum(1), rtol=0, atol=1e-12)
        assert t.point_data["velocity/prefilter_continuous_gain"][idx] == pytest.approx(b)
    s = Schedule.load(p)
    assert s.has_prefilter("velocity") and not s.has_prefilter("position")
    k = s.controller_at("velocity", link_inertia=1550.0, stiffness=2.4e6).prefilter_sos
    assert abs(np.prod(k[:, :3].sum(1) / k[:, 3:].sum(1)) - 1.0) < 1e-13
    assert "velocity_prefilter" in json.loads(t.provenance["max_coefficient_jump"])
    # a table of designs without prefilters: F = 1
    t0, _ = build_table(grid, res, options=family_options(grid))
    np.testing.assert_array_equal(
        t0.velocity_prefilter_sos[..., 0, :], np.tile([1.0, 0, 0, 1, 0, 0], (2, 2, 1))
    )


def test_design_point_carries_the_loop_designs_prefilter(grid, monkeypatch):
    # the point job takes LoopDesign.prefilter / prefilter_sos of the design (here attached to the
    # real velocity design) into its result; an unstable prefilter fails the point with its reason
    import lpv_hinf.workflow.design as design_mod
    from lpv_hinf.workflow.family import design_point

    real = design_mod.design_velocity
    extra = {"F": _setpoint_design("velocity", 12.0, 0.4)}

    def with_prefilter(*a, **kw):
        d = real(*a, **kw)
        d.prefilter, d.prefilter_sos = extra["F"].prefilter, extra["F"].prefilter_sos
        return d

    monkeypatch.setattr(design_mod, "design_velocity", with_prefilter)
    opts = dataclasses.asdict(family_options(grid))
    params = dict(AXIS)
    params.pop("current_limit")
    r = design_point(((0, 0), params, None, opts))
    assert r.ok, r.reason
    np.testing.assert_allclose(np.asarray(r.velocity_prefilter_sos), extra["F"].prefilter_sos, rtol=1e-12)
    assert r.velocity_prefilter_zpk["gain"] == pytest.approx(0.4)
    assert r.position_prefilter_sos is None
    back = PointResult.from_json(json.loads(json.dumps(r.to_json())))  # the checkpoint keeps it
    assert back.velocity_prefilter_sos == r.velocity_prefilter_sos
    # a prefilter that is not stable, or whose DC gain is not 1, is refused with the loop named
    from types import SimpleNamespace

    from lpv_hinf.errors import LpvHinfError
    from lpv_hinf.workflow.family import _prefilter_of

    bad = SimpleNamespace(loop="position", prefilter=None, prefilter_sos=np.array([[-0.2, 0, 0, 1, -1.2, 0]]))
    with pytest.raises(LpvHinfError, match="position prefilter: the prefilter is not stable"):
        _prefilter_of(bad)
    bad.prefilter_sos = np.array([[0.2, 0, 0, 1, -0.5, 0]])
    with pytest.raises(LpvHinfError, match=r"DC gain F\(1\) = 0.4 must be 1"):
        _prefilter_of(bad)
