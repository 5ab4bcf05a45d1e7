"""Reading and writing the project's TOML files (grid, axis and config files), a basic I/O tool.

:func:`read_toml` reads a file with one-line errors that name it; :func:`toml_text` is
the one writer: a document of scalars, arrays and (nested) tables as TOML text, with
every float written in its shortest round-trip form, so that a written file reads back
to the same numbers (the text is parsed back before it is returned).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from .errors import LpvHinfError
from .textfile import read_text

__all__ = ["read_toml", "toml_text", "toml_value"]


def read_toml(path: str | Path, what: str, error: type[LpvHinfError]) -> tuple[dict[str, Any], str]:
    """The parsed document and the text of the TOML file ``path``.

    Raises ``error`` with ``"<path>: no such <what>"``, ``"<path>: cannot read (...)"``
    or ``"<path>: not valid TOML (...)"``.
    """
    p = Path(path)
    text = read_text(p, what, error)
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML ({exc})") from None


def toml_value(v: Any, *, error: type[LpvHinfError] = LpvHinfError) -> str:
    """One TOML value: bool, integer, float (shortest round-trip text), string or array.

    >>> toml_value([1.0, 2.5e-07, "a", True])
    '[1.0, 2.5e-7, "a", true]'

    Raises ``error`` for a non-finite float (TOML files here hold physical values) or a
    type TOML cannot hold.
    """
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if not math.isfinite(x):
            raise error(f"cannot write the non-finite number {x!r} to a TOML file")
        text = repr(x)
        if "e" in text:  # TOML allows no leading zeros in exponents: 1e-07 -> 1e-7
            mant, exp = text.split("e")
            text = f"{mant}e{int(exp)}"
        return text
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(x, error=error) for x in v) + "]"
    raise error(f"cannot write {v!r} ({type(v).__name__}) to a TOML file")


def toml_text(
    doc: Mapping[str, Any], *, comments: Sequence[str] = (), error: type[LpvHinfError] = LpvHinfError
) -> str:
    """``doc`` as TOML text: ``#`` comment lines, the top-level values, then one
    ``[table]`` (``[parent.child]`` for nested ones) per mapping, in insertion order.

    >>> print(toml_text({"name": "x", "axis": {"gear_ratio": 120.0}}, comments=["demo"]), end="")
    # demo
    name = "x"
    <BLANKLINE>
    [axis]
    gear_ratio = 120.0

    Raises ``error`` for a key that is not a bare TOML key, or a value :func:`toml_value`
    cannot write.
    """
    lines = [f"# {c}" if c else "#" for c in comments]

    def key_of(k: Any) -> str:
        if not isinstance(k, str) or not k or not all(ch.isalnum() or ch in "_-" for ch in k):
            raise error(f"cannot write the key {k!r} to a TOML file (letters, digits, '_' and '-' only)")
        return k

    def table(prefix: str, d: Mapping[str, Any]) -> None:
        subs = []
        for k, v in d.items():
            if isinstance(v, Mapping):
                subs.append((f"{prefix}.{key_of(k)}" if prefix else key_of(k), v))
            else:
                lines.append(f"{key_of(k)} = {toml_value(v, error=error)}")
        for name, sub in subs:
            if any(not isinstance(v, Mapping) for v in sub.values()) or not sub:
                lines.extend(["", f"[{name}]"] if lines else [f"[{name}]"])
            table(name, sub)

    table("", doc)
    lines.append("")
    text = "\n".join(lines)
    try:
        tomllib.loads(text)  # what is written must read back
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - a bug of this writer
        raise error(f"internal: written TOML does not parse ({exc})") from None
    return text
