"""Compare two ``verify.json`` files of the same table number by number.

    python benchmarks/verify_compare.py BEFORE/verify.json AFTER/verify.json [--rtol 1e-9]

Walks both documents together and reports every leaf that differs: a number
whose relative difference ``|a - b| / max(|a|, |b|)`` exceeds ``--rtol`` (both
zero, or both None, count as equal), any other value (text, booleans, None
against a number) that is not equal, and keys or list entries present in only
one of them.  Timings (``elapsed_s``) and file paths (``table``, the moving
cases' ``arm_path``) are left out.  Prints the worst relative difference per metric name (the last key of its
path, list positions dropped) and exits 1 when anything differs beyond the
tolerance, 0 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Iterator
from typing import Any

SKIP = {"elapsed_s", "table"}  # at the top level
PATHS = {"arm_path"}  # anywhere: where the package is installed


def _rel(a: float, b: float) -> float:
    if a == b:
        return 0.0
    if math.isnan(a) and math.isnan(b):
        return 0.0
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 and math.isfinite(scale) else math.inf


def differences(a: Any, b: Any, path: str = "") -> Iterator[tuple[str, float, Any, Any]]:
    """``(path, relative difference, a, b)`` of every leaf; ``inf`` for a structural or exact mismatch."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if (not path and k in SKIP) or k in PATHS:
                continue
            if k not in a or k not in b:
                yield f"{path}/{k}", math.inf, a.get(k, "<missing>"), b.get(k, "<missing>")
            else:
                yield from differences(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{path}[len]", math.inf, len(a), len(b)
        for i, (x, y) in enumerate(zip(a, b)):
            yield from differences(x, y, f"{path}[{i}]")
    elif (
        isinstance(a, bool)
        or isinstance(b, bool)
        or not (isinstance(a, (int, float)) and isinstance(b, (int, float)))
    ):
        yield path, (0.0 if a == b else math.inf), a, b
    else:
        yield path, _rel(float(a), float(b)), a, b


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--show", type=int, default=20, help="list this many of the largest differences")
    args = ap.parse_args()
    with open(args.before) as f:
        a = json.load(f)
    with open(args.after) as f:
        b = json.load(f)
    worst: dict[str, tuple[float, str, Any, Any]] = {}
    count = 0
    over = []
    for path, r, x, y in differences(a, b):
        count += 1
        name = re.sub(r"\[\d+\]", "[]", path)
        name = "/".join(p for p in name.split("/") if not p.startswith("[")) or path
        if r > worst.get(name, (-1.0,))[0]:
            worst[name] = (r, path, x, y)
        if r > args.rtol:
            over.append((r, path, x, y))
    print(f"{count} leaves compared; {len(over)} differ by more than {args.rtol:g} (relative)")
    for r, path, x, y in sorted(over, key=lambda t: -t[0])[: args.show]:
        print(f"  {r:9.2e}  {path}: {x!r} vs {y!r}")
    nonzero = sorted(((v[0], k) for k, v in worst.items() if v[0] > 0), reverse=True)
    if nonzero:
        print("largest relative difference per field (> 0):")
        for r, k in nonzero[: args.show]:
            print(f"  {r:9.2e}  {k}  (at {worst[k][1]})")
    sys.exit(1 if over else 0)


if __name__ == "__main__":
    main()
