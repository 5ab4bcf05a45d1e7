"""The TOML writer: what it writes reads back to the same values (tomllib is the reference)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomllib

from lpv_hinf.errors import GridFileError, LpvHinfError
from lpv_hinf.tomlfile import toml_text, toml_value


def test_floats_round_trip_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    xs = np.concatenate(
        [rng.standard_normal(200) * 10.0 ** rng.integers(-300, 300, 200), [0.0, -0.0, 1e-7, 5e-324]]
    )
    doc = tomllib.loads(toml_text({"x": xs.tolist()}))
    back = np.asarray(doc["x"], float)
    assert np.array_equal(back.view(np.int64), xs.view(np.int64))  # signed zero included


def test_nested_tables_and_order() -> None:
    doc = {
        "name": "n",
        "axis": {"gear_ratio": 120.0, "current_limit": 40},
        "schedule": {"link_inertia": {"range": [1.0, 2.0], "count": 3}, "stiffness": {"values": [5.0]}},
        "workspace": {"source": 'a "quoted" ü path', "flag": True},
    }
    text = toml_text(doc, comments=["first", "", "second"])
    assert text.splitlines()[:3] == ["# first", "#", "# second"]
    assert tomllib.loads(text) == doc
    assert (
        text.index("[schedule.link_inertia]") < text.index("[schedule.stiffness]") < text.index("[workspace]")
    )
    assert "[schedule]\n" not in text  # a table holding only tables gets no header of its own


@pytest.mark.parametrize("bad", [math.inf, -math.inf, math.nan])
def test_non_finite_numbers_are_refused(bad: float) -> None:
    with pytest.raises(GridFileError, match="non-finite"):
        toml_value(bad, error=GridFileError)
    with pytest.raises(LpvHinfError, match="non-finite"):
        toml_text({"axis": {"stiffness": bad}})


@pytest.mark.parametrize("key", ["two words", "", "a.b", 3])
def test_bad_keys_are_refused(key: object) -> None:
    with pytest.raises(LpvHinfError, match="cannot write the key"):
        toml_text({key: 1.0})


def test_unsupported_value_is_refused() -> None:
    with pytest.raises(LpvHinfError, match="cannot write"):
        toml_value(object())
