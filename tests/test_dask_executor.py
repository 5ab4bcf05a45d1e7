"""The family on a dask cluster gives the same schedule table as on the local process pool.

A 2 x 2 grid of the paper axis (standard weights: the lowest-order plants, so the
test stays well under 90 s on two cores) runs once on a dask ``LocalCluster`` with
two single-threaded worker processes (``make_executor("dask")``) and once on a
two-process pool (``make_executor("process")``); the tables must agree: status
equal and the SOS arrays equal to 1e-12 (every worker runs one BLAS thread, so
the arithmetic is the same wherever a point runs).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib

from lpv_hinf.errors import LpvHinfError
from lpv_hinf.workflow.executors import make_executor
from lpv_hinf.workflow.family import build_table, family_options, run_family
from lpv_hinf.workflow.gridfile import parse_grid

REPO = Path(__file__).resolve().parents[1]


def _tiny_grid():
    doc = tomllib.loads((REPO / "grids" / "paper_axis.toml").read_text())
    doc["weights"] = "standard"
    doc["schedule"] = {
        "link_inertia": {"values": [1200.0, 1900.0]},
        "stiffness": {"values": [2.0e6, 2.8e6]},
    }
    return parse_grid(doc, "tiny_paper_grid")


def _table(grid, kind: str):
    with make_executor(kind, workers=2) as ex:
        results = run_family(grid, options=family_options(grid), executor=ex, progress=False)
    assert len(results) == 4
    return build_table(grid, results)[0]


def test_dask_and_process_pool_give_identical_tables():
    pytest.importorskip("distributed", reason="dask.distributed not installed (lpv_hinf[dask])")
    grid = _tiny_grid()
    t_dask = _table(grid, "dask")
    t_pool = _table(grid, "process")
    np.testing.assert_array_equal(t_dask.status, t_pool.status)
    np.testing.assert_array_equal(t_dask.status_reason, t_pool.status_reason)
    assert not np.any(t_pool.status), t_pool.status_reason  # every point designed
    for name in ("velocity_sos", "position_sos"):
        a, b = getattr(t_dask, name), getattr(t_pool, name)
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12, err_msg=name)


def test_unknown_executor_kind_is_a_clear_error():
    with pytest.raises(LpvHinfError, match="executor kind"):
        make_executor("threads")
    with pytest.raises(LpvHinfError, match="workers"):
        make_executor("process", workers=0)


def test_missing_dask_asks_for_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(LpvHinfError, match=r"install lpv_hinf\[dask\]"):
        make_executor("dask")


def test_unreachable_scheduler_is_a_clear_error_in_the_cli(tmp_path, capsys):
    pytest.importorskip("distributed", reason="dask.distributed not installed (lpv_hinf[dask])")
    from lpv_hinf.cli import main

    grid = REPO / "grids" / "paper_axis.toml"
    code = main(["schedule", str(grid), "-o", str(tmp_path / "t.h5"), "--dask", "tcp://127.0.0.1:1"])
    assert code == 2
    assert "cannot connect to the dask scheduler" in capsys.readouterr().err
    assert not (tmp_path / "t.h5").exists()
