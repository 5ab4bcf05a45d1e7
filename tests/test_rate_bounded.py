"""``lpv-hinf schedule --method rate-bounded``: the gridded plant without its filter, the
Lyapunov basis, and a schedule table built by one rate-bounded LPV synthesis (Wu 1996).

References used here are independent of the code under test: the filtered plant of the
polytopic design (its measurement is the error through ``w_f/(s + w_f)``), finite
differences, AB13DD norms of the closed loops rebuilt from the table, and the fact that a
richer Lyapunov basis can only lower the LMI optimum.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import io
import json
import math

import h5py
import numpy as np
import pytest

from lpv_hinf.analysis.verify import gamma_recheck
from lpv_hinf.cli import main
from lpv_hinf.errors import GridFileError, LpvHinfError
from lpv_hinf.examples import load_example
from lpv_hinf.implement.table import read_table
from lpv_hinf.model.axis import AxisParameters
from lpv_hinf.synthesis.gridded_plant import gridded_velocity_plant, inverse_inertia_basis, unfiltered_plant
from lpv_hinf.synthesis.polytopic import polytopic_plant, polytopic_weights
from lpv_hinf.synthesis.specs import specs_from_axis
from lpv_hinf.workflow.gridfile import load_grid_file
from lpv_hinf.workflow.rate_bounded_schedule import design_rate_bounded, lpv_axes
from lpv_hinf.workflow.schedule_command import run_schedule

PAPER = load_example("paper").axis.as_dict(include_limits=True)


def _grid_text(rate: float | None, extra_axis: str = "") -> str:
    text = "name = 'rb'\nsample_time = 0.0005\n[axis]\n" + "".join(f"{k} = {v!r}\n" for k, v in PAPER.items())
    text += "[schedule.link_inertia]\nrange = [928.2, 2475.2]\ncount = 9\n" + extra_axis
    if rate is not None:
        text += f"[workspace]\nlink_inertia_rate = {rate!r}\n"
    return text


@pytest.fixture(scope="module")
def grid_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("rb") / "rb.toml"
    p.write_text(_grid_text(2000.0))
    return p


@pytest.fixture(scope="module")
def weighted():
    g_axis = AxisParameters(**PAPER)
    W = polytopic_weights(g_axis, specs_from_axis(g_axis), control_rolloff=(5.0, 2000.0))
    return g_axis, W, polytopic_plant(g_axis, W)


def test_unfiltered_plant_is_the_filtered_one_without_its_filter(weighted):
    """Reference: the polytopic plant, whose measurement is ``w_f/(s + w_f) e + W_n n``: its
    ``y`` row times ``(s + w_f)/w_f`` (the noise column as it is) must equal the new ``y``
    row, and every performance output must be unchanged."""
    axis, W, L = weighted
    wf = W.filter_frequency
    for J, K in ((928.2, 1.68e6), (1547.0, 2.4e6), (2475.2, 3.12e6)):
        Pf, Pu = L.at(J, K), unfiltered_plant(L, wf, J, K)
        assert Pu.nstates == Pf.nstates - 1
        s = 1j * np.logspace(-1, 4, 13)
        Hf, Hu = Pf(s), Pu(s)
        for i in range(Hf.shape[0] - 1):  # evaluation round-off: relative to each output's largest gain
            assert np.allclose(Hu[i], Hf[i], rtol=1e-6, atol=1e-9 * np.max(np.abs(Hf[i])))
        noise = L.input_names.index("n")
        for j in range(Hf.shape[1]):
            ref = Hf[-1, j] if j == noise else Hf[-1, j] * (s + wf) / wf
            assert np.allclose(Hu[-1, j], ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))


def test_gridded_plant_keeps_every_point_in_balanced_coordinates(weighted):
    axis, W, L = weighted
    axes = {"link_inertia": [928.2, 1700.0, 2475.2], "stiffness": [1.7e6, 3.1e6]}
    S, T = gridded_velocity_plant(L, W.filter_frequency, axes, link_inertia=1547.0, stiffness=2.4e6)
    assert S.grid_shape == (3, 2)
    s = 1j * np.logspace(-1, 4, 9)
    for idx, p in S.points():
        ref = unfiltered_plant(L, W.filter_frequency, p["link_inertia"], p["stiffness"])(s)
        assert np.allclose(S.at(idx)(s), ref, rtol=1e-8, atol=1e-10 * np.max(np.abs(ref)))
    with pytest.raises(LpvHinfError, match="not on 'damping'"):
        gridded_velocity_plant(
            L, W.filter_frequency, {"damping": [1.0, 2.0]}, link_inertia=1.0, stiffness=1.0
        )


def test_inverse_inertia_basis_derivative():
    b = inverse_inertia_basis(1500.0)
    f, df = b[1].value, b[1].partials["link_inertia"]
    for J in (900.0, 1500.0, 2500.0):
        h = 1e-4 * J
        fd = (f(link_inertia=J + h) - f(link_inertia=J - h)) / (2 * h)
        assert df(link_inertia=J) == pytest.approx(fd, rel=1e-7)
    with pytest.raises(LpvHinfError, match="positive"):
        inverse_inertia_basis(-1.0)


def test_lpv_axes(grid_path):
    g = load_grid_file(grid_path)
    assert lpv_axes(g, 3)["link_inertia"].tolist() == pytest.approx([928.2, 1701.7, 2475.2])
    assert lpv_axes(g, 20)["link_inertia"].size == 9  # the grid's own values when it has fewer
    with pytest.raises(GridFileError, match="integer >= 2"):
        lpv_axes(g, 1)


@pytest.mark.slow
def test_rate_bounded_schedule_end_to_end(grid_path, tmp_path):
    """One rate-bounded synthesis on a 2-point LPV grid, then the table.

    Checked independently: (1) with the rate-bounded basis the LMI optimum is at most the
    one with constant Lyapunov matrices on the same grid (a larger set of certificates);
    (2) each point's delivered continuous controller, closed with the generalized plant
    stored in the table, has an AB13DD norm at most the certified level (the simplification
    keeps it within 1 %); (3) the table records how it was made."""
    g = load_grid_file(grid_path)
    const = design_rate_bounded(g, points=2, rate_bound=math.inf, progress=False)
    out = tmp_path / "rb.h5"
    buf = io.StringIO()
    with cf.ThreadPoolExecutor(1) as ex, contextlib.redirect_stdout(buf):
        code = run_schedule(
            grid_path, out, method="rate-bounded", lpv_points=2, executor=ex, allow_failures=True
        )
    text = buf.getvalue()
    assert code == 0, text
    assert "rate-bounded LPV velocity loop" in text
    table = read_table(out)
    assert table.axes["link_inertia"].tolist() == pytest.approx([928.2, 2475.2])
    info = json.loads(table.provenance["rate_bounded"])
    assert info["link_inertia_rate"] == 2000.0
    assert info["gamma_opt"] <= const.result.gamma_opt * (1 + 1e-3)
    assert info["max_frozen_norm"] <= info["gamma"] * (1 + 1e-6)
    for idx in np.ndindex(*table.axes["link_inertia"].shape):
        r = gamma_recheck(table, idx, ("velocity",))["velocity"]
        assert r.gamma == pytest.approx(info["gamma"], rel=1e-12)
        assert r.norm <= 1.01 * info["gamma"], (idx, r)
    with h5py.File(out) as f:
        assert "Wu" in f.attrs["velocity_synthesis"]


def test_bad_input_exits_2(grid_path, tmp_path, capsys):
    assert main(["schedule", str(grid_path), "-o", str(tmp_path / "x.h5"), "--lpv-points", "3"]) == 2
    assert "options of --method rate-bounded" in capsys.readouterr().err
    args = ["schedule", str(grid_path), "-o", str(tmp_path / "x.h5"), "--method", "rate-bounded"]
    assert main([*args, "--lpv-points", "1"]) == 2
    assert "--lpv-points must be an integer >= 2" in capsys.readouterr().err
    assert main([*args, "--rate-bound", "-5"]) == 2
    assert "rate bound must be >= 0" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(_grid_text(None, "[schedule.damping]\nvalues = [1000.0, 3000.0]\n"))
    assert main(["schedule", str(bad), "-o", str(tmp_path / "x.h5"), "--method", "rate-bounded"]) == 2
    assert "schedules on link_inertia and stiffness only" in capsys.readouterr().err
