"""The lpv_hinf package of another commit, beside the current one, for before/after runs.

:func:`export_package` writes ``lpv_hinf/`` of a git revision into a directory
(``git archive``); :func:`load_alias` imports it under another top-level name, so both
versions run in one process (their imports are relative) and a ratio is measured in one
run.  Used by ``metrics_speed.py`` and ``verify_speed.py``.
"""

from __future__ import annotations

import importlib.util
import io
import subprocess
import sys
import tarfile
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def export_package(ref: str, dest: Path) -> Path:
    """``lpv_hinf/`` at git revision ``ref``, written below ``dest``; returns its directory."""
    data = subprocess.run(
        ["git", "-C", str(REPO), "archive", ref, "lpv_hinf"], check=True, capture_output=True
    )
    with tarfile.open(fileobj=io.BytesIO(data.stdout)) as tf:
        tf.extractall(dest, filter="data")
    return dest / "lpv_hinf"


def load_alias(pkg_dir: Path, name: str) -> ModuleType:
    """Import the package in ``pkg_dir`` under the top-level name ``name``."""
    spec = importlib.util.spec_from_file_location(
        name, pkg_dir / "__init__.py", submodule_search_locations=[str(pkg_dir)]
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
