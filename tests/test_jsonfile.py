"""The one JSON writer (lpv_hinf.jsonfile) and the documents written through it.

The convention (docs/conventions.md, "JSON documents"): +inf -> "inf", -inf -> "-inf",
NaN -> null; every document the package writes reads back to the same numbers.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lpv_hinf.analysis.goals import metrics_from_dict
from lpv_hinf.analysis.metrics import LoopMetrics, StepMetrics
from lpv_hinf.errors import LpvHinfError
from lpv_hinf.jsonfile import json_number, json_text, json_value, read_json, write_json
from lpv_hinf.workflow.family import PointResult


def test_values_follow_the_convention():
    doc = {
        1: np.float64(math.inf),
        "b": (np.int64(3), -math.inf, math.nan, np.bool_(True)),
        "c": np.array([[1.5, 2.0]]),
        "d": None,
    }
    assert json_value(doc) == {"1": "inf", "b": [3, "-inf", None, True], "c": [[1.5, 2.0]], "d": None}
    with pytest.raises(TypeError, match="object"):
        json_value({"x": object()})


def test_numbers_read_back_bit_for_bit():
    # shortest round-trip floats (repr) and the non-finite spellings
    xs = [0.1, 1 / 3, 2.0**-1074, 1.7976931348623157e308, -0.0, math.inf, -math.inf]
    back = [json_number(v) for v in json.loads(json_text(xs))]
    assert [x.hex() for x in back] == [x.hex() for x in xs]
    assert math.isnan(json_number(json.loads(json_text(math.nan))))
    assert float("inf") == json_number("inf") and float("-inf") == json_number("-inf")
    for bad in ("infinity", True, [1.0]):
        with pytest.raises(ValueError, match="not a number"):
            json_number(bad)


def test_write_is_atomic_and_strict(tmp_path):
    p = tmp_path / "sub" / "doc.json"
    write_json(p, {"a": math.inf})
    assert p.read_text() == '{\n "a": "inf"\n}\n'
    # a document that cannot be written leaves the old file as it was, and no temporary file
    with pytest.raises(TypeError):
        write_json(p, {"a": object()})
    assert p.read_text() == '{\n "a": "inf"\n}\n'
    assert [q.name for q in p.parent.iterdir()] == ["doc.json"]


def test_read_errors_name_the_file(tmp_path):
    with pytest.raises(LpvHinfError, match=r"nope\.json: no such report"):
        read_json(tmp_path / "nope.json", "report")
    bad = tmp_path / "bad.json"
    bad.write_text("{1: 2")
    with pytest.raises(LpvHinfError, match=r"bad\.json: not valid JSON"):
        read_json(bad, "report")


def test_loop_metrics_survive_a_document():
    """design.json / verify.json metrics blocks read back to the same LoopMetrics (the old
    null-for-everything writer lost the difference between unbounded and undefined)."""
    step = StepMetrics(0.0, 0.03, 0.08, True, math.nan, math.inf, False, 1e-3, 5.0)
    m = LoopMetrics(
        stable=True,
        motor=step,
        link=step,
        zeta_min=0.41,
        zeta_min_frequency=50.0,
        steady_state_error=0.0,
        sensitivity_peak=1.2,
        complementary_peak=1.0,
        gain_margin=math.inf,
        phase_margin=60.0,
        disk_margin=math.inf,
        load_iae=0.052,
        load_link_peak=0.1,
        load_rings=False,
    )
    back = metrics_from_dict(json.loads(json_text(m.as_dict())))
    assert back.disk_margin == math.inf and back.zeta_min == 0.41 and back.load_iae == 0.052
    assert back.motor == StepMetrics(**{**step.__dict__, "final_value": back.motor.final_value})
    assert math.isnan(back.motor.final_value) and back.link.settling_time_1pct == math.inf
    # a document of the old writer (null for every non-finite number) still reads
    old = json.loads(json_text(m.as_dict()).replace('"inf"', "null"))
    assert metrics_from_dict(old).disk_margin == math.inf


def test_checkpoint_keeps_infinite_scalars(tmp_path):
    """A resumed schedule reads its checkpoints back exactly (before, inf scalars came back NaN)."""
    r = PointResult(
        index=(1, 0),
        ok=True,
        scalars={"velocity/disk_margin": math.inf, "velocity/gamma": 1.2345678901234567, "x": math.nan},
        failed_checks=[
            {"name": "grid/velocity/zeta_min", "relation": ">=", "note": "", "value": -math.inf, "limit": 0.3}
        ],
    )
    write_json(tmp_path / "p.json", r.to_json(), indent=None)
    back = PointResult.from_json(read_json(tmp_path / "p.json", "checkpoint"))
    assert back.index == (1, 0)
    assert back.scalars["velocity/disk_margin"] == math.inf
    assert back.scalars["velocity/gamma"] == 1.2345678901234567
    assert math.isnan(back.scalars["x"])
    assert back.failed_checks[0]["value"] == -math.inf and back.failed_checks[0]["limit"] == 0.3
