"""A recorded schedule table: refactoring must not change what ``lpv-hinf schedule`` writes.

``tests/data/golden/paper_2pt.h5`` is the table of a two-point grid over the paper axis'
link inertia (the ends of ``grids/paper_axis.toml``), written by this code when it was
recorded, with one BLAS thread (as CI runs).  The test rebuilds it and compares every
dataset: integers and strings exactly, numbers within ``RTOL``.  The tolerance is not
round-off: the position loop's LMI optimum is ill-conditioned, and the same code with two
BLAS threads instead of one moves its sections by 4e-4 (measured).  In one environment
the table is reproduced bit for bit (checked by hand across the refactors of this file's
commit); a change of the code that moves a design moves it by much more than ``RTOL``.
Re-record after a deliberate change of the designs with ``python tests/test_golden_table.py``
and say why in the commit (with ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import io
import json
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "data" / "golden" / "paper_2pt.h5"
RTOL = 5e-3

GRID = """# two points of the paper grid (tests/test_golden_table.py)
name = "paper_2pt"
sample_time = 0.0005
solver = "CLARABEL"
weights = "zero-preserving"

[axis]
motor_inertia = 0.009665199381804842
link_inertia = 1547.0
gear_ratio = 237.85342794284657
stiffness = 2401201.61293671
damping = 2003.0954025023814
motor_friction = 0.009938086488590918
link_friction = 7.86558869341982
torque_constant = 1.053589
current_limit = 40.0

[schedule.link_inertia]
values = [928.2, 2475.2]
"""

#: attributes that legitimately differ between runs (who and when)
VOLATILE_ATTRS = {"created_by"}


def build(out: Path) -> None:
    from lpv_hinf.workflow.schedule_command import run_schedule

    grid = out.with_suffix(".toml")
    grid.write_text(GRID)
    with cf.ThreadPoolExecutor(1) as ex, contextlib.redirect_stdout(io.StringIO()):
        run_schedule(grid, out, executor=ex, allow_failures=True)


def _items(f: h5py.File) -> dict[str, object]:
    out: dict[str, object] = {}

    def visit(name: str, obj: object) -> None:
        if isinstance(obj, h5py.Dataset):
            out[name] = obj[()]

    f.visititems(visit)
    for k, v in f.attrs.items():
        if k not in VOLATILE_ATTRS:
            out[f"@{k}"] = v
    return out


def _numbers(x: object) -> object:
    """A JSON attribute's numbers as an array (other values as they are)."""
    if isinstance(x, (str, bytes)):
        try:
            doc = json.loads(x)
        except ValueError:
            return x
        flat: list[float] = []

        def walk(v: object) -> None:
            if isinstance(v, dict):
                for k in sorted(v):
                    walk(v[k])
            elif isinstance(v, list):
                for e in v:
                    walk(e)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                flat.append(float(v))

        walk(doc)
        return np.asarray(flat) if flat else x
    return x


def _same(name: str, a: object, b: object) -> str | None:
    a, b = _numbers(a), _numbers(b)
    if isinstance(a, np.ndarray) and a.dtype.kind in "fc":
        if a.shape != b.shape:
            return f"{name}: shape {b.shape} != recorded {a.shape}"
        ok = np.allclose(
            b, a, rtol=RTOL, atol=RTOL * max(1.0, float(np.nanmax(np.abs(a), initial=0.0))), equal_nan=True
        )
        return None if ok else f"{name}: differs by {np.nanmax(np.abs(b - a)):.3g}"
    if isinstance(a, np.ndarray):
        return None if np.array_equal(a, b) else f"{name}: {b!r} != recorded {a!r}"
    return None if a == b else f"{name}: {b!r} != recorded {a!r}"


@pytest.mark.slow
def test_schedule_table_is_unchanged(tmp_path: Path) -> None:
    assert GOLDEN.is_file(), "record it: python tests/test_golden_table.py"
    out = tmp_path / "paper_2pt.h5"
    build(out)
    with h5py.File(GOLDEN) as f:
        ref = _items(f)
    with h5py.File(out) as f:
        new = _items(f)
    assert sorted(new) == sorted(ref), "datasets/attributes differ: " + str(set(new) ^ set(ref))
    diffs = [d for k in sorted(ref) if (d := _same(k, ref[k], new[k]))]
    assert not diffs, "\n".join(diffs)


if __name__ == "__main__":
    import os
    import shutil

    if os.environ.get("OPENBLAS_NUM_THREADS") != "1" or os.environ.get("OMP_NUM_THREADS") != "1":
        sys.exit(f"record with one BLAS thread: OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python {__file__}")
    import tempfile

    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as d:
        build(Path(d) / GOLDEN.name)
        shutil.copyfile(Path(d) / GOLDEN.name, GOLDEN)
    print(f"recorded {GOLDEN}", file=sys.stderr)
