"""The typed results of lpv-hinf verify (lpv_hinf.analysis.verify_records): the report reads
attributes, the worst point is found through the checks' fields, and as_dict() is the
verify.json object of docs/verification.md (same keys, in the same order)."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from lpv_hinf.analysis import verify as V
from lpv_hinf.analysis.metrics import LoopMetrics, StepMetrics
from lpv_hinf.analysis.targets import Check, Point
from lpv_hinf.analysis.verify_records import (
    BaselineRecord,
    BoxResult,
    GammaRecheck,
    GridRecord,
    LoopRobustness,
    MeshRecord,
    MovingCase,
    MovingMetrics,
    MovingResult,
    ParameterOffset,
    PointMetrics,
    worst_record,
)
from lpv_hinf.implement.table import read_table

GOLDEN = Path(__file__).parent / "data" / "golden" / "paper_2pt.h5"
PT = Point("grid", (1,), {"link_inertia": 2.0})


def _loop(*, settled: bool = True, dm: float = 0.8) -> LoopMetrics:
    step = StepMetrics(0.01, 0.1, 0.3, settled, 1.0)
    return LoopMetrics(True, step, step, 0.35, 40.0, 0.0, 1.4, 1.1, 8.0, 60.0, dm, 0.2, 0.01, False)


def _check(stage: str, loop: str | None, metric: str, value: float, limit: float, *, point=PT, case=None):
    return Check(
        stage=stage, case=case, loop=loop, metric=metric, point=point, value=value, limit=limit, relation=">="
    )


def test_worst_point_is_chosen_by_the_fields() -> None:
    mesh = Point("mesh", (3,), {"link_inertia": 2.3})
    checks = [
        _check("grid", "velocity", "disk_margin", 0.50, 0.4),  # slack 0.25
        _check("mesh", "position", "zeta_min", 0.22, 0.2, point=mesh),  # slack 0.10: the worst loop check
        _check("delay", "velocity", "disk_margin", 0.201, 0.2),  # not a loop check of grid/mesh
        _check("grid", "velocity", "gamma_ratio", 0.0, 1.0),  # the gamma re-check is not a loop check
        _check("grid", None, "status", 0.0, 1.0),  # no loop
        _check("mesh", "velocity", "disk_margin", 0.0, 1.0, case="x"),  # a sub-case: not a loop check
        _check("moving", None, "growth", 0.0, 1.0, point=None, case="sweep"),
    ]
    w = V._worst_point(checks)
    assert w is checks[1]
    assert worst_record(w) == {
        "check": "mesh/position/zeta_min",
        "slack": pytest.approx(0.1, rel=1e-12),  # (0.22 - 0.2) / 0.2
        "point": mesh.as_dict(),
        "label": "mesh (3,) (link_inertia=2.3)",
        "value": 0.22,
        "limit": 0.2,
    }
    assert V._worst_point(checks[2:]) is None and worst_record(None) == {}


def test_records_as_dict_keys_and_values() -> None:
    pm = PointMetrics(2.0, _loop(), _loop(settled=False))
    d = pm.as_dict()
    assert list(d) == ["f_ar_hz", "velocity", "position"]
    assert d["velocity"]["link_settling_far"] == pytest.approx(0.6, rel=1e-12)  # 0.3 s x 2 Hz
    assert d["position"]["link_settling_far"] is None and math.isnan(
        pm.value("position", "link_settling_far")
    )
    assert pm.value("velocity", "disk_margin") == 0.8 and pm.value("velocity", "stable") == 1.0
    with pytest.raises(ValueError, match="unknown loop"):
        pm.loop("current")
    rob = LoopRobustness(0.9, 0.5, 0.95, 0.45)
    rec = GridRecord(
        PT, 2.0, 0, metrics=pm, gamma={"velocity": GammaRecheck(1.0, 0.9, 0.98, 0.98, 4)}, delay=rob
    )
    rec.gamma["position"] = GammaRecheck.missing("no genplant")
    rec.baseline = BaselineRecord({"kp": 0.8, "ki": 3.0, "kp_position": 20.0}, None)
    rec.robust_baseline = BaselineRecord(error="needs the continuous controllers in the table")
    d = rec.as_dict()
    assert list(d) == [
        "point",
        "f_ar_hz",
        "status",
        "metrics",
        "gamma",
        "delay",
        "baseline",
        "robust_baseline",
    ]
    assert list(d["gamma"]["velocity"]) == ["gamma", "gamma_opt", "norm", "ratio", "order"]
    assert list(d["gamma"]["position"]) == ["gamma", "gamma_opt", "norm", "ratio", "not_available"]
    assert d["delay"] == {
        "velocity_radius": 0.9,
        "velocity_disk_margin": 0.5,
        "position_radius": 0.95,
        "position_disk_margin": 0.45,
    }
    assert d["baseline"] == {"gains": {"kp": 0.8, "ki": 3.0, "kp_position": 20.0}, "metrics": None}
    assert d["robust_baseline"] == {"error": "needs the continuous controllers in the table"}
    rec.continuous_checked = True  # the continuous loops were evaluated but their metrics failed
    assert rec.as_dict()["continuous_metrics"] is None
    failed = GridRecord(PT, 2.0, 3, status_reason="infeasible")
    assert failed.as_dict() == {
        "point": PT.as_dict(),
        "f_ar_hz": 2.0,
        "status": 3,
        "status_reason": "infeasible",
    }
    mp = Point("mesh", (1,), {"link_inertia": 2.5})
    assert list(MeshRecord(mp, 1.5, error="cell needs (0,)").as_dict()) == ["point", "f_ar_hz", "error"]
    assert MeshRecord(mp, 1.5).as_dict()["metrics"] is None
    box = BoxResult(
        -0.01, "velocity", {"stiffness": ParameterOffset(2.0e6, -0.2)}, rob, 25, {"ran": False}, -0.02
    )
    assert not box.stable and box.radius == 0.95
    assert box.as_dict()["worst"] == {"stiffness": {"value": 2.0e6, "relative": -0.2}}
    flat = BoxResult(0.45, "position", {}, rob, 1)
    assert flat.stable and "optimizer" not in flat.as_dict() and "screening_score" not in flat.as_dict()
    err = MovingCase(MovingMetrics(finite=False), error="needs a failed grid point")
    assert err.as_dict() == {
        "error": "needs a failed grid point",
        "metrics": {"finite": False, "growth": math.inf},
    }
    assert MovingResult(skipped="--quick").as_dict() == {"skipped": "--quick"}


def test_records_survive_pickling() -> None:
    """A work unit's result crosses the process pool by pickling (lpv_hinf.analysis.parallel)."""
    rec = GridRecord(
        PT, 2.0, 0, metrics=PointMetrics(2.0, _loop(), _loop()), delay=LoopRobustness(0.9, 0.5, 0.9, 0.5)
    )
    back = pickle.loads(pickle.dumps((rec, [_check("grid", "velocity", "disk_margin", 0.5, 0.4)])))
    assert repr(back[0]) == repr(rec) and back[1][0].passed  # repr: the metrics hold NaN (never == itself)


def test_to_json_of_a_run_is_its_records() -> None:
    """A real run on the shipped two-point table: the document's keys, and its numbers are the attributes'."""
    cfg = V.load_config()
    res = V.verify_table(GOLDEN, refine=1, config=cfg, quick=True, progress=False)
    doc = res.to_json()
    assert list(doc) == [
        "table",
        "passed",
        "settings",
        "table_info",
        "checks",
        "failed",
        "baseline_failed",
        "notes",
        "worst",
        "grid",
        "mesh",
        "moving",
        "comparison",
        "comparison_robust_pi",
        "elapsed_s",
    ]
    assert doc["moving"] == {"skipped": "--quick"} and doc["mesh"] == []
    assert doc["worst"]["check"] == res.worst.name and doc["worst"]["point"]["index"] == list(
        res.worst.point.index
    )
    for rec, jrec in zip(res.grid, doc["grid"], strict=True):
        assert jrec["point"]["index"] == list(rec.point.index)
        for loop in ("velocity", "position"):
            for f in ("disk_margin", "zeta_min", "sensitivity_peak"):
                assert jrec["metrics"][loop][f] == rec.metrics.value(loop, f)
            assert jrec["gamma"][loop]["ratio"] == rec.gamma[loop].ratio
            assert jrec["delay"][f"{loop}_radius"] == rec.delay.radius(loop)
    for s, js in zip(res.check_summary(), doc["checks"], strict=True):
        assert (js["name"], js["evaluated"], js["failed"]) == (s.name, s.evaluated, s.failed)
    assert set(doc["comparison"]) == {c[0] for c in V.COMPARED}
    for label, comp in res.comparison.items():
        assert [p["index"] for p in doc["comparison"][label]["hinf_better"]] == [
            list(p.index) for p in comp.hinf_better
        ]
    # the table's grid index of every record matches its parameters
    t = read_table(GOLDEN)
    for rec in res.grid:
        assert rec.point.params["link_inertia"] == pytest.approx(
            float(np.asarray(t.axes["link_inertia"])[rec.point.index])
        )
