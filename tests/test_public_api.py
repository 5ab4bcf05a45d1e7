"""The documented public API (docs/api.md): every exported name resolves, each has one home,
the subpackages cover their modules' public names, and ``import lpv_hinf`` stays light."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import lpv_hinf

SUBPACKAGES = ("lti", "model", "synthesis", "implement", "analysis", "workflow")
ROOT = Path(__file__).resolve().parents[1]

#: names a module lists in its ``__all__`` although another module defines them (kept for
#: old imports); the subpackage exports them from the defining module
REEXPORTS = {
    "lpv_hinf.analysis.verify": {
        "VerifyConfigError",
        "Thresholds",
        "Point",
        "Check",
        "loop_checks",
        "DEFAULTS_PATH",
    },
}


def _modules(sub: str) -> list[str]:
    pkg = importlib.import_module(f"lpv_hinf.{sub}")
    return [f"lpv_hinf.{sub}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]


@pytest.mark.parametrize("name", ["lpv_hinf", *[f"lpv_hinf.{s}" for s in SUBPACKAGES]])
def test_every_exported_name_resolves(name: str) -> None:
    pkg = importlib.import_module(name)
    assert pkg.__all__ == sorted(pkg.__all__) or name == "lpv_hinf"
    assert len(set(pkg.__all__)) == len(pkg.__all__)
    for n in pkg.__all__:
        assert getattr(pkg, n) is not None, n
        assert n in dir(pkg)
    with pytest.raises(AttributeError, match="no attribute"):
        _ = pkg.no_such_name
    if name != "lpv_hinf":
        # a public name equal to a submodule's name would be replaced by that module on import
        subs = {m.name for m in pkgutil.iter_modules(pkg.__path__)}
        assert not set(pkg.__all__) & subs


@pytest.mark.parametrize("sub", SUBPACKAGES)
def test_subpackage_covers_its_modules(sub: str) -> None:
    """Every name a module of the subpackage makes public is importable from the subpackage,
    and is the very object its module defines."""
    pkg = importlib.import_module(f"lpv_hinf.{sub}")
    for modname in _modules(sub):
        mod = importlib.import_module(modname)
        assert hasattr(mod, "__all__"), f"{modname} has no __all__"
        for n in mod.__all__:
            assert hasattr(mod, n), f"{modname}.__all__ lists {n!r}, which it does not have"
            assert n in pkg.__all__, f"{modname}.{n} is public but not exported by lpv_hinf.{sub}"
            obj = getattr(pkg, n)
            if n not in REEXPORTS.get(modname, ()):
                assert obj is getattr(mod, n), f"lpv_hinf.{sub}.{n} is not {modname}.{n}"
            if inspect.isfunction(obj) or inspect.isclass(obj):
                home = obj.__module__
                assert home.startswith("lpv_hinf."), (n, home)
                if n not in REEXPORTS.get(modname, ()):
                    assert home == modname, f"{modname}.__all__ lists {n!r}, defined in {home}"


def test_top_level_names_are_the_subpackage_objects() -> None:
    for n in lpv_hinf.__all__:
        if n == "__version__":
            continue
        obj = getattr(lpv_hinf, n)
        home = getattr(obj, "__module__", "")
        assert home.startswith("lpv_hinf."), (n, home)


def test_api_doc_lists_every_top_level_name() -> None:
    text = (ROOT / "docs" / "api.md").read_text()
    listed = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", text))
    missing = [n for n in lpv_hinf.__all__ if n not in listed and n != "__version__"]
    assert not missing, f"docs/api.md does not list {missing}"
    for sub in SUBPACKAGES:
        assert f"lpv_hinf.{sub}" in text


def test_import_is_light() -> None:
    """``import lpv_hinf`` and its subpackages import neither cvxpy nor python-control."""
    code = (
        "import sys, lpv_hinf, lpv_hinf.model, lpv_hinf.synthesis, lpv_hinf.implement, "
        "lpv_hinf.analysis, lpv_hinf.workflow; "
        "print(sorted(m for m in ('cvxpy', 'control', 'clarabel', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
