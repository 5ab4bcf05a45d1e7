"""Reading a text file a user named, with one-line errors, a basic I/O tool.

The TOML and JSON readers (:mod:`lpv_hinf.tomlfile`, :mod:`lpv_hinf.jsonfile`) read
through :func:`read_text`, so a missing or unreadable file is reported the same way
whatever its format.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import LpvHinfError

__all__ = ["read_text"]


def read_text(path: str | os.PathLike[str], what: str, error: type[LpvHinfError] = LpvHinfError) -> str:
    """The UTF-8 text of ``path``.

    Raises ``error`` with ``"<path>: no such <what>"`` or ``"<path>: cannot read (...)"``.
    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such {what}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{p}: cannot read ({exc})") from None
