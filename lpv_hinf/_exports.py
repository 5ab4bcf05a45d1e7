"""Lazy public namespaces: a subpackage lists its public names by module, and a name
is imported from its module on first access (so ``import lpv_hinf.synthesis`` stays
cheap and the command line starts fast).  The public API is documented in docs/api.md.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, modules: Mapping[str, tuple[str, ...]], namespace: dict[str, Any]
) -> tuple[list[str], Callable[[str], Any], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` of a package whose public names live in its modules.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    modules : mapping
        ``{module name (relative): (public names defined there, ...)}``.
    namespace : dict
        The package's ``globals()``: a resolved name is cached there.

    Raises
    ------
    ValueError
        A name listed under two modules (each public name has one home).
    """
    where: dict[str, str] = {}
    for mod, names in modules.items():
        for n in names:
            if n in where:
                raise ValueError(f"{package}: {n!r} is exported from both {where[n]!r} and {mod!r}")
            where[n] = mod

    def __getattr__(name: str) -> Any:
        mod = where.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{mod}"), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return sorted(where), __getattr__, __dir__
