"""Figures a user can read (lpv_hinf.analysis.plots, lpv_hinf.analysis.report, design_output).

Every figure is inspected through ``plots.FIGURE_HOOKS`` just before it is saved:
each axes must have an x and a y label (an x label may sit on an axes below that
shares the x axis), finite limits of sane size, a legend when it shows several
labelled curves, and the figure a title; every colour bar a label.  The cases:

* the paper axis with the standard weights, whose discrete velocity and position
  loops are unstable (the trial that found a 1e306 y axis);
* the paper axis with the default weights and the PI baseline;
* a verify report of a table with one destabilised grid point.

Numbers drawn are checked against independent computations where the figure
claims them: the weight bounds are gamma / |W(jw)| evaluated by python-control,
the exact-step tail equals the fixed-step simulation, settling labels agree with
the analytic settling time of 1 - exp(-t).
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

from lpv_hinf.analysis import plots
from lpv_hinf.analysis.baseline import pi_controller
from lpv_hinf.analysis.loops import velocity_loop
from lpv_hinf.analysis.metrics import simulate
from lpv_hinf.implement.discrete import discretize, sos_ss


def _lines(ax):
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def _summary(fig, path: Path) -> dict:
    """What the checks need from a figure, taken before it is written and closed."""
    axes = []
    for ax in fig.axes:
        leg = ax.get_legend()
        axes.append(
            {
                "ax": id(ax),
                "colorbar": hasattr(ax, "_colorbar"),
                "visible": ax.axison,
                "xlabel": ax.get_xlabel(),
                "ylabel": ax.get_ylabel(),
                "title": ax.get_title(),
                "xlim": ax.get_xlim(),
                "ylim": ax.get_ylim(),
                "xscale": ax.get_xscale(),
                "yscale": ax.get_yscale(),
                "n_labelled": len(_lines(ax)),
                "legend": [t.get_text() for t in leg.get_texts()] if leg else None,
                "texts": [t.get_text() for t in ax.texts],
                "patches": len(ax.patches),
                "shared_x": [
                    id(o)
                    for o in list(ax.get_shared_x_axes().get_siblings(ax))
                    + list(ax._twinned_axes.get_siblings(ax))
                    if o is not ax
                ],
                "lines": {ln.get_label(): (ln.get_xdata(), ln.get_ydata()) for ln in _lines(ax)},
            }
        )
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
    return {"name": path.name, "suptitle": sup, "axes": axes}


@pytest.fixture
def captured():
    """Summaries of every figure saved while the test runs, by file name."""
    seen: dict[str, dict] = {}

    def hook(fig, path):
        seen[Path(path).name] = _summary(fig, Path(path))

    plots.FIGURE_HOOKS.append(hook)
    try:
        yield seen
    finally:
        plots.FIGURE_HOOKS.remove(hook)


def check_readable(fig: dict, *, linear_max: float = 1e6) -> None:
    """The rules every figure follows (see the module docstring)."""
    name = fig["name"]
    axes = [a for a in fig["axes"] if a["visible"]]
    assert axes, name
    by_id = {a["ax"]: a for a in fig["axes"]}
    assert fig["suptitle"] or all(a["title"] for a in axes if not a["colorbar"]), f"{name}: no title"
    for a in axes:
        where = f"{name}, axes '{a['title'] or a['ylabel']}'"
        if a["colorbar"]:
            assert a["ylabel"] or a["xlabel"], f"{where}: colour bar without a label"
            continue
        assert a["ylabel"].strip(), f"{where}: no y label"
        if not a["xlabel"].strip():
            assert any(by_id[o]["xlabel"].strip() for o in a["shared_x"] if o in by_id), (
                f"{where}: no x label"
            )
        for lim, scale in ((a["xlim"], a["xscale"]), (a["ylim"], a["yscale"])):
            assert all(math.isfinite(v) for v in lim), f"{where}: limits {lim}"
            if scale == "log":
                assert 1e-15 < min(lim) and max(lim) < 1e15, f"{where}: log limits {lim}"
            else:
                assert max(abs(v) for v in lim) < linear_max, f"{where}: limits {lim}"
        if a["n_labelled"] >= 2 and not a["legend"]:  # then a legend elsewhere must name its curves
            shown = {t for o in axes if o["legend"] for t in o["legend"]}
            assert set(a["lines"]) <= shown, f"{where}: {a['n_labelled']} curves and no legend"


def _run_quiet(fn, *args, **kwargs):
    """Call ``fn`` and fail on any floating-point RuntimeWarning (they used to leak to stderr)."""
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        out = fn(*args, **kwargs)
    leaked = [str(w.message) for w in rec if issubclass(w.category, RuntimeWarning)]
    assert not leaked, leaked
    return out


# ---------------------------------------------------------------------------
# the design figures
# ---------------------------------------------------------------------------

DESIGN_FIGURES = (
    "weights_velocity.png",
    "weights_position.png",
    "velocity_step.png",
    "velocity_load.png",
    "position_step.png",
    "controllers_bode.png",
)


def test_standard_weights_figures_clip_and_name_the_unstable_loop(paper_standard_design, tmp_path, captured):
    from lpv_hinf.workflow.design_output import write_design_figures

    d = paper_standard_design
    assert not d.velocity.metrics["discrete"].stable  # the case this test is about
    paths = _run_quiet(write_design_figures, d, tmp_path)
    assert sorted(p.name for p in paths.values()) == sorted(DESIGN_FIGURES)
    for name in DESIGN_FIGURES:
        assert (tmp_path / name).stat().st_size > 10_000
        check_readable(captured[name])
    # step responses: the y axes stay within a few times the reference although one loop diverges
    for name in ("velocity_step.png", "position_step.png", "velocity_load.png"):
        for a in captured[name]["axes"]:
            if a["yscale"] == "linear":
                assert max(abs(v) for v in a["ylim"]) < 10.0, (name, a["ylim"])
    step = captured["velocity_step.png"]["axes"]
    for a in step:
        unstable = [t for t in a["legend"] if "UNSTABLE" in t]
        assert len(unstable) == 1 and "discrete" in unstable[0], a["legend"]
        assert any("UNSTABLE" in t for t in a["texts"])
        # the continuous loop is drawn solid, the discrete one dashed
        (cont,) = [k for k in a["lines"] if "continuous" in k]
        (disc,) = [k for k in a["lines"] if "discrete" in k]
        assert cont != disc
    # the weight plots draw gamma / |W| (python-control evaluates W independently of the plotting code)
    for name, loop in (("weights_velocity.png", d.velocity), ("weights_position.png", d.position)):
        ax_s, ax_t = captured[name]["axes"][:2]
        assert ax_s["ylabel"] == ax_t["ylabel"] == "magnitude [-]"
        for ax, W in ((ax_s, loop.weights.WS), (ax_t, loop.weights.WT)):
            if W is None:
                continue
            (key,) = [k for k in ax["lines"] if k.startswith("bound gamma/")]
            w, y = ax["lines"][key]
            i = np.linspace(0, len(w) - 1, 7).astype(int)
            ref = loop.synthesis.gamma / np.abs(control.ss(W)(1j * w[i]).reshape(-1))
            np.testing.assert_allclose(y[i], ref, rtol=1e-8)
            assert f"gamma = {loop.synthesis.gamma:.4g}" in key
        # the discrete loop is unstable: its |S| is said to bound nothing
        assert any("UNSTABLE" in t for t in ax_s["legend"]) == (not loop.metrics["discrete"].stable)
    # both controllers, with their units
    bode = [a for a in captured["controllers_bode.png"]["axes"]]
    mags = [a for a in bode if a["ylabel"].startswith("magnitude")]
    assert [a["ylabel"] for a in mags] == ["magnitude [A/(rad/s)]", "magnitude [(rad/s)/rad]"]
    assert "velocity" in mags[0]["title"] and "position" in mags[1]["title"]


def test_default_design_figures_show_pi_and_the_tail(paper_design, tmp_path, captured, monkeypatch):
    from matplotlib.figure import Figure

    from lpv_hinf.workflow.design_output import write_design_figures

    # the hooks see every figure before it is saved; rendering the PNGs (tested above) is skipped here
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: None)
    d = paper_design
    _run_quiet(write_design_figures, d, tmp_path)
    for name in DESIGN_FIGURES:
        check_readable(captured[name])
    # the PI yardstick is beside the H-inf loops in every response and in both Bode columns
    for name in ("velocity_step.png", "position_step.png", "controllers_bode.png"):
        for a in captured[name]["axes"]:
            if a["n_labelled"]:
                assert any("reference-tuned PI" in k or k.startswith("PI") for k in a["lines"]), (
                    name,
                    list(a["lines"]),
                )
    # the residual row of the position step runs long enough for the slowest mode to decay:
    # its horizon covers 6 time constants of the slowest closed-loop pole (capped at 100 x 2 s)
    ps = captured["position_step.png"]["axes"]
    tails = [a for a in ps if a["yscale"] == "log"]
    assert len(tails) == 2
    from lpv_hinf.analysis.loops import position_loop

    Ts = d.options.sample_time
    base = d.baseline
    taus = []
    for sys in (
        position_loop(d.axis, d.velocity.continuous, d.position.continuous).sys,
        position_loop(d.axis, d.velocity.discrete, d.position.discrete, Ts=Ts).sys,
        position_loop(d.axis, base.velocity.controller, base.position.controller).sys,
    ):
        ev = np.linalg.eigvals(np.asarray(sys.A))  # numpy, independent of metrics.slowest_time_constant
        taus.append(
            float(np.max(-Ts / np.log(np.abs(ev)))) if sys.isdtime(strict=True) else 1 / np.min(-ev.real)
        )
    assert tails[0]["xlim"][1] == pytest.approx(min(6 * max(taus), 200.0), rel=1e-6)
    tau = taus[0]
    assert any(f"{tau:.3g} s" in t for t in tails[0]["legend"])
    # settling is measured about the reference and every link-row legend entry says it
    link = [a for a in ps if a["title"].endswith(": link")]
    for a in link:
        for t in a["legend"]:
            if "continuous" in t or "discrete" in t:
                assert "2 %" in t and "1 %" in t, t


# ---------------------------------------------------------------------------
# the building blocks
# ---------------------------------------------------------------------------


def test_unstable_trace_is_clipped_without_warnings(paper_axis, tmp_path, captured):
    """A PI with the wrong sign (positive feedback) beside the right one."""
    good = velocity_loop(paper_axis, pi_controller(0.8, 0.3))
    bad = velocity_loop(paper_axis, -pi_controller(0.8, 0.3))
    assert not plots.loop_is_stable(bad.sys) and plots.loop_is_stable(good.sys)
    curves = [
        ("PI", good, plots.continuous_style("C3")),
        ("PI, sign flipped", bad, plots.continuous_style("C0")),
    ]
    _run_quiet(
        plots.plot_responses,
        [("paper axis", curves)],
        tmp_path / "r.png",
        outputs=("motor_velocity", "link_velocity"),
        t_end=3.0,
        ylabel="velocity [rad/s]",
        title="test",
    )
    fig = captured["r.png"]
    check_readable(fig)
    main = [a for a in fig["axes"] if a["yscale"] == "linear"]
    for a in main:
        assert max(abs(v) for v in a["ylim"]) < 3.0
        assert any("PI, sign flipped: UNSTABLE" in t for t in a["legend"])
        x, y = a["lines"][next(k for k in a["lines"] if "UNSTABLE" in k)]
        shown = y[np.isfinite(y)]
        assert shown.size and np.all((shown >= a["ylim"][0]) & (shown <= a["ylim"][1]))


def test_step_at_times_matches_the_fixed_step_simulation(paper_axis):
    """The exact (matrix-exponential / matrix-power) step of the tail rows equals metrics.simulate."""
    Ts = 5e-4
    for loop in (
        velocity_loop(paper_axis, pi_controller(0.8, 0.3)),
        velocity_loop(paper_axis, sos_ss(discretize(pi_controller(0.8, 0.3), Ts), Ts), Ts=Ts),
    ):
        t, y = simulate(loop.sys, 1, 1.0)
        idx = np.array([1, 7, 250, 1999, len(t) - 1])
        y2 = plots.step_at_times(loop.sys, 1, t[idx])
        np.testing.assert_allclose(y2, y[:, idx], rtol=1e-7, atol=1e-10 * np.abs(y).max())


def test_settling_label_about_the_reference():
    """1 - exp(-t): 2 % band reached at ln 50 = 3.912 s, 1 % at ln 100 = 4.605 s."""
    t = np.linspace(0.0, 10.0, 100_001)
    y = 1.0 - np.exp(-t)
    lab = plots.settling_label(t, y, 1.0)
    assert lab == f"2 % {math.log(50):.3g} s, 1 % {math.log(100):.3g} s"
    short = t <= 4.0
    assert plots.settling_label(t[short], y[short], 1.0) == "2 % 3.91 s, 1 % not settled in 4 s"
    # about the reference, not about the end value: a response parked at 1.015 never settles to 1 %
    assert "1 % not settled" in plots.settling_label(t, 1.015 * y, 1.0)


def test_summary_table_is_aligned(paper_standard_design):
    from lpv_hinf.workflow.design_output import summary_text

    text = summary_text(paper_standard_design)
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("loop / case"))
    header = lines[i]
    rows = [ln for ln in lines[i + 2 :] if ln.startswith(("H-inf", "reference PI", "robust PI"))]
    assert rows
    full = [r for r in rows if "UNSTABLE" not in r]
    # every full row is as long as the header and its columns end where the header's do
    ends = [m.end() for m in re.finditer(r"\S+(?= {2,}|$)", header)]
    for r in full:
        assert len(r) == len(header), (r, header)
        for e in ends[1:]:
            assert r[e - 1] != " ", (r, header)
    assert any("UNSTABLE" in r for r in rows)  # the discrete loops of this design
    assert "not settled" in text  # the undamped continuous link (zeta_min 0.02) does not settle


# ---------------------------------------------------------------------------
# the verify report
# ---------------------------------------------------------------------------


def test_verify_report_figures(paper_axis, tmp_path, captured):
    """A 2 x 2 table with one destabilised point (tests/test_verify.py's ``flip`` case)."""
    from test_verify import cfg_file, make_table

    from lpv_hinf.analysis import verify as V
    from lpv_hinf.analysis.report import write_report

    def flip(idx, s):
        if idx == (1, 0):
            s = s.copy()
            s[0, :3] *= -1.0
        return s

    path = make_table(tmp_path / "flip.h5", paper_axis, mutate=flip)
    res = V.verify_table(path, refine=2, config=V.load_config(cfg_file(tmp_path)), quick=True, progress=False)
    out = _run_quiet(write_report, res, tmp_path / "rep")
    names = {p.name for p in out["figures"]}
    assert {"heat_disk_margin.png", "worst_steps.png", "worst_bode.png", "mesh_disk_margin.png"} <= names
    for name in names:
        check_readable(captured[name])
    for name in names:
        if name.startswith(("heat_", "mesh_")):
            bars = [a for a in captured[name]["axes"] if a["colorbar"]]
            assert bars and all(a["ylabel"] for a in bars), name
    heat = captured["heat_disk_margin.png"]["axes"][0]
    assert heat["ylabel"] == "link_inertia [kg m^2]" and heat["xlabel"] == "stiffness [N m/rad]"
    assert heat["patches"] == 1 and "1 failed cell" in heat["title"]
    assert sum("UNSTABLE" in t for t in heat["texts"]) == 1
    # a cell without a value says why (the flipped point has no settling time: it is unstable)
    settle = captured["heat_link_settling.png"]["axes"][0]
    assert "UNSTABLE" in settle["texts"] and "n/a" not in " ".join(settle["texts"]), settle["texts"]
    assert [a["ylabel"] for a in captured["worst_steps.png"]["axes"]][:3] == [
        "motor velocity [rad/s]",
        "motor velocity deviation [rad/s]",
        "motor position [rad]",
    ]


def test_weights_plot_without_gamma(paper_axis, tmp_path, captured):
    """The call of docs/make_figures.py (no gamma, no discrete loop): the bounds are 1/|W|."""
    from lpv_hinf.model.axis import axis_ss
    from lpv_hinf.synthesis.specs import specs_from_axis
    from lpv_hinf.synthesis.weights import standard_weights

    W = standard_weights(specs_from_axis(paper_axis))
    G = control.tf(axis_ss(paper_axis)[0, 0])
    _run_quiet(plots.plot_weights, G, pi_controller(0.8, 0.3), W.WS, W.WT, tmp_path / "w.png", title="PI")
    fig = captured["w.png"]
    check_readable(fig)
    w, y = fig["axes"][0]["lines"]["bound 1/|W_S|"]
    np.testing.assert_allclose(y[::400], 1 / np.abs(control.ss(W.WS)(1j * w[::400]).reshape(-1)), rtol=1e-8)
    # the peak in the legend is the largest |S| on the plotted grid, with its frequency
    (key,) = [k for k in fig["axes"][0]["lines"] if k.startswith("|S| continuous")]
    ws, s = fig["axes"][0]["lines"][key]
    assert f"peak {s.max():.3g} at {ws[np.argmax(s)]:.3g} rad/s" in key
    # and |S| is 1 / |1 + G C| evaluated by python-control's transfer functions
    L = (G * pi_controller(0.8, 0.3))(1j * ws[::100])
    np.testing.assert_allclose(s[::100], 1 / np.abs(1 + L), rtol=1e-6)


def test_missing_heatmap_values_say_why():
    from types import SimpleNamespace

    from lpv_hinf.analysis.metrics import LoopMetrics, StepMetrics
    from lpv_hinf.analysis.report import missing_reasons
    from lpv_hinf.analysis.targets import Point
    from lpv_hinf.analysis.verify_records import GridRecord, PointMetrics

    def rec(i, stable, settled):
        step = StepMetrics(0.0, 0.1, 0.4, settled, 1.0)  # settles at 0.4 s: 0.8 / f_ar at f_ar = 2 Hz
        m = LoopMetrics(stable, step, step, 0.3, 40.0, 0.0, 1.4, 1.1, 8.0, 60.0, 0.8, 0.2, 0.01, False)
        return GridRecord(
            Point("grid", (i,), {"link_inertia": 1.0 + i}), 2.0, 0, metrics=PointMetrics(2.0, m, m)
        )

    res = SimpleNamespace(grid=[rec(0, True, True), rec(1, True, False), rec(2, False, False)])
    assert res.grid[0].metrics.value("velocity", "link_settling_far") == pytest.approx(0.8, rel=1e-12)
    assert missing_reasons(res, "velocity", "link_settling_far") == {(1,): "not settled", (2,): "unstable"}


def test_bode_of_a_pi_alone_takes_its_zero_as_the_scale(tmp_path):
    """A panel whose controllers' only pole is the integrator (a four-block velocity feedback
    that simplified to a PI, on the issue's ordinary axis) had no corner frequency and the
    Bode plot raised on an empty array (`lpv-hinf design` exit 3).  The PI's zero, ki = 15
    rad/s here, now sets the frequency range: two decades around it at least."""
    K = pi_controller(2.0, 15.0)
    Kd = control.c2d(control.ss(K), 5e-4, "tustin")
    assert plots._corner_frequencies(control.ss(K)) == pytest.approx([15.0])
    path = plots.plot_bode(
        [("velocity", "A s/rad", [("PI", K, {}), ("PI, Tustin", Kd, {"ls": "--"})])],
        tmp_path / "bode.png",
        title="a PI alone",
    )
    assert path.exists() and path.stat().st_size > 0


def test_prefilter_front_draws_both_families_the_targets_and_the_choice(tmp_path, captured):
    """The velocity prefilter's candidates, nominal against +30 % settling: one series per
    matching family, the reference PI's settling at each inertia as lines, the delivered
    candidate ringed; a candidate that never settled (inf) is left out, not plotted at inf."""
    front = [
        {"matched_loops": 1, "settling_1pct": 0.13, "settling_1pct_plus30": 0.23, "miss": 0.5},
        {"matched_loops": 1, "settling_1pct": 0.12, "settling_1pct_plus30": math.inf, "miss": math.inf},
        {"matched_loops": 2, "settling_1pct": 0.21, "settling_1pct_plus30": 0.19, "miss": 0.35},
    ]
    plots.plot_prefilter_front(
        front, tmp_path / "front.png", nominal_target=0.156, robust_target=0.154, chosen=front[2]
    )
    fig = captured["front.png"]
    check_readable(fig)
    lines = fig["axes"][0]["lines"]
    np.testing.assert_allclose(lines["matched on the nominal loop"][0], [0.13])
    np.testing.assert_allclose(lines["matched on nominal and +30 %"][1], [0.19])
    np.testing.assert_allclose(lines["delivered"][0], [0.21])
    assert "reference PI, nominal" in fig["axes"][0]["legend"]
