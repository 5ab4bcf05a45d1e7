"""Reading and writing the project's JSON documents, a basic I/O tool.

One convention for every document the package writes (``design.json``, ``verify.json``,
``robot.json``, ``workspace.json``, caches and checkpoints): JSON has no infinity and no
NaN, so a non-finite number is written as the string ``"inf"`` or ``"-inf"`` (unbounded:
a settling time never reached, a gain margin of a loop that never crosses) and NaN as
``null`` (not defined).  :func:`json_number` reads such a value back to the float it was,
so a written document reads back to the same numbers: floats are written in Python's
shortest round-trip form.

:func:`json_value` turns numpy scalars and arrays, tuples, mappings and non-finite floats
into plain JSON values; :func:`json_text` is the one serializer
(``allow_nan=False``: a stray NaN can never produce invalid JSON); :func:`write_json`
writes through a temporary file, flushed to disk and renamed, so a crash never leaves half
a document; :func:`read_json` reads one with a one-line error naming the file.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import LpvHinfError
from .textfile import read_text

__all__ = ["json_value", "json_number", "json_text", "write_json", "read_json"]

#: how +inf and -inf are spelled in every JSON document of the package
INF_TEXT = {math.inf: "inf", -math.inf: "-inf"}


def json_value(x: Any) -> Any:
    """``x`` as plain JSON values, non-finite numbers spelled by the package convention.

    Mappings become objects with string keys, tuples, lists and arrays become lists,
    numpy scalars become Python ones, ``inf``/``-inf`` become ``"inf"``/``"-inf"`` and
    NaN becomes ``None``.

    >>> json_value({"gain": np.float64(2.5), "margin": float("inf"), "z": (1, float("nan"))})
    {'gain': 2.5, 'margin': 'inf', 'z': [1, None]}

    Raises
    ------
    TypeError
        For an object JSON cannot hold (a programming error, not a user's).
    """
    if isinstance(x, Mapping):
        return {str(k): json_value(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_value(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_value(x.tolist())
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        if math.isnan(v):
            return None
        return INF_TEXT.get(v, v)
    raise TypeError(f"cannot write {type(x).__name__} to JSON")


def json_number(v: Any) -> float:
    """The float a JSON number of the package convention stands for.

    >>> [json_number(v) for v in (1.5, 2, "inf", "-inf")]
    [1.5, 2.0, inf, -inf]
    >>> json_number(None)
    nan

    Raises
    ------
    ValueError
        For anything else (a string other than ``"inf"``/``"-inf"``, a bool, a list).
    """
    if v is None:
        return math.nan
    if isinstance(v, str):
        for value, text in INF_TEXT.items():
            if v == text:
                return value
        raise ValueError(f"not a number: {v!r}")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"not a number: {v!r}")
    return float(v)


def json_text(doc: Any, *, indent: int | None = None, sort_keys: bool = False) -> str:
    """``doc`` as JSON text, through :func:`json_value` (also for JSON held in HDF5 attributes).

    >>> json_text({"a": [1.0, float("inf")]})
    '{"a": [1.0, "inf"]}'
    """
    return json.dumps(json_value(doc), indent=indent, sort_keys=sort_keys, allow_nan=False)


def write_json(path: str | os.PathLike[str], doc: Any, *, indent: int | None = 1) -> Path:
    """Write ``doc`` to ``path`` (parents created, one trailing newline) atomically; returns the path.

    The text is built before anything is written, so a document that cannot be
    serialized leaves an existing file untouched.
    """
    p = Path(path)
    text = json_text(doc, indent=indent) + "\n"
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p


def read_json(path: str | os.PathLike[str], what: str, error: type[LpvHinfError] = LpvHinfError) -> Any:
    """The parsed JSON document ``path``.

    Raises ``error`` with ``"<path>: no such <what>"``, ``"<path>: cannot read (...)"``
    or ``"<path>: not valid JSON (...)"``.
    """
    p = Path(path)
    text = read_text(p, what, error)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{p}: not valid JSON ({exc})") from None
