"""Python runtime step before/after, in one process: ``CascadeRunner.step`` per sample.

The "before" runtime is the scheduler module of a git revision (default ``5f0e86b``, the
last commit before the per-loop filter object), read with ``git show`` and imported as
a module of the installed package, so that both run on the same table, inputs and
interpreter in the same run.  The table has the dimensions of docs/benchmarks.md
section 5 (20 x 20 grid, 6 velocity and 8 position sections), with smooth synthetic
stable sections; optionally with reference prefilters (2 sections per loop).

Each configuration is timed like section 5 of benchmarks/run.py (one ``perf_counter_ns``
pair around every call, parameters on a smooth sweep through the grid that moves every
sample, or held at the grid centre).  A "before" and an "after" runner run in lockstep,
both called at every sample in alternating order, so that the load of a shared machine
hits both alike; the medians over all calls are reported, with their ratio and the median
of the per-sample ratios.  The outputs of both runtimes are compared bit for bit.

    OMP_NUM_THREADS=1 PYTHONPATH=. python benchmarks/runtime_step.py [--rev 5f0e86b] [--steps 20000]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from lpv_hinf.implement import scheduler as after
from lpv_hinf.implement.table import ScheduleTable

ROOT = Path(__file__).resolve().parents[1]
TS = 5e-4


def load_before(rev: str) -> ModuleType:
    """The scheduler module of git revision ``rev``, imported inside lpv_hinf.implement."""
    src = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:lpv_hinf/implement/scheduler.py"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    name = "lpv_hinf.implement._scheduler_before"
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__package__ = "lpv_hinf.implement"
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:lpv_hinf/implement/scheduler.py", "exec"), mod.__dict__)
    return mod


def _section(rng: np.random.Generator, radius: float, prefilter: bool) -> np.ndarray:
    """A stable biquad with poles and zeros at ``radius`` (unit DC gain for a prefilter)."""
    pr, pa = radius * (0.9 + 0.09 * rng.random()), 0.3 * rng.random()
    zr, za = 0.95 * rng.random(), 0.5 * rng.random()
    a = np.array([1.0, -2 * pr * math.cos(pa), pr * pr])
    b = np.array([1.0, -2 * zr * math.cos(za), zr * zr]) * (0.5 + rng.random())
    if prefilter:
        b *= a.sum() / b.sum()
    return np.concatenate([b, a])


def make_table(n: int, n_vel: int, n_pos: int, n_pf: int) -> ScheduleTable:
    """An n x n gridded table over (link_inertia, stiffness); the sections vary smoothly."""
    jl = np.linspace(900.0, 2500.0, n)
    k = np.linspace(1.6e6, 2.9e6, n)
    rng = np.random.default_rng(0)
    base = {
        name: np.array([_section(rng, 0.9, name.endswith("pf")) for _ in range(m)])
        for name, m in (("vel", n_vel), ("pos", n_pos), ("vpf", n_pf), ("ppf", n_pf))
        if m
    }
    out = {name: np.zeros((n, n) + b.shape) for name, b in base.items()}
    for i, j in np.ndindex(n, n):
        s = 1.0 + 0.02 * (i / n) - 0.01 * (j / n)  # scales the pole radii, keeps them inside
        for name, b in base.items():
            sec = b.copy()
            sec[:, 4] *= s
            sec[:, 5] *= s * s
            if name.endswith("pf"):
                sec[:, :3] *= (sec[:, 3:].sum(1) / sec[:, :3].sum(1))[:, None]
            out[name][i, j] = sec
    plant = {
        "motor_inertia": 9.679e-3, "gear_ratio": 237.38, "damping": 2006.6, "motor_friction": 9.842e-3,
        "link_friction": 11.09, "torque_constant": 1.053589, "current_limit": 20.0,
    }  # fmt: skip
    plant["link_inertia"], plant["stiffness"] = np.meshgrid(jl, k, indexing="ij")
    t = ScheduleTable.gridded(
        sample_time=TS, parameter_names=("link_inertia", "stiffness"),
        axes={"link_inertia": jl, "stiffness": k}, plant=plant,
        velocity_sos=out["vel"], position_sos=out["pos"],
    )  # fmt: skip
    if n_pf:
        t.velocity_prefilter_sos = out["vpf"]
        t.position_prefilter_sos = out["ppf"]
    return t


def time_paired(
    mods: tuple[ModuleType, ModuleType],
    table: ScheduleTable,
    params: list[dict[str, float]],
    inputs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-call times [ns] (n, 2) and outputs (n, 2) of a fresh CascadeRunner of each module,
    run in lockstep: every sample calls both, in alternating order, so that a change of the
    machine's load hits both alike."""
    steps = [mod.CascadeRunner(mod.Schedule.from_table(table)).step for mod in mods]
    n = len(params)
    ts = np.empty((n, 2))
    out = np.empty((n, 2))
    pc = time.perf_counter_ns
    for i in range(n):
        a, b, c = inputs[i]
        p = params[i]
        for j in (0, 1) if i % 2 else (1, 0):
            step = steps[j]
            t0 = pc()
            u = step(a, b, c, **p)
            ts[i, j] = pc() - t0
            out[i, j] = u
    return ts, out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="5f0e86b", help="git revision of the 'before' scheduler")
    ap.add_argument("--steps", type=int, default=20000, help="calls per run")
    ap.add_argument("--rounds", type=int, default=3, help="runs per configuration")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    before = load_before(args.rev)
    n = args.steps
    rng = np.random.default_rng(0)
    inputs = rng.uniform(-1e-3, 1e-3, size=(n, 3))
    inputs[:, 2] *= 10.0
    results: dict[str, Any] = {"rev_before": args.rev, "steps": n, "rounds": args.rounds}
    for label, n_pf in (("no prefilters", 0), ("prefilters", 2)):
        table = make_table(20, 6, 8, n_pf)
        names = table.parameter_names
        lo = {m: float(table.axes[m][0]) for m in names}
        hi = {m: float(table.axes[m][-1]) for m in names}
        s = np.arange(n) / n
        moving = [
            {m: lo[m] + (hi[m] - lo[m]) * (0.5 + 0.45 * math.sin(2 * math.pi * (k + 1) * si))
             for k, m in enumerate(names)}
            for si in s
        ]  # fmt: skip
        mid = [{m: 0.5 * (lo[m] + hi[m]) for m in names}] * n
        for what, params in (("moving", moving), ("constant", mid)):
            runs = [time_paired((before, after), table, params, inputs) for _ in range(args.rounds)]
            ts = np.concatenate([r[0] for r in runs])
            med = {"before": float(np.median(ts[:, 0]) / 1e3), "after": float(np.median(ts[:, 1]) / 1e3)}
            same = all(np.array_equal(r[1][:, 0], r[1][:, 1]) for r in runs)
            row = {
                "before_median_us": med["before"],
                "after_median_us": med["after"],
                "ratio": med["after"] / med["before"],
                "median_paired_ratio": float(np.median(ts[:, 1] / ts[:, 0])),
                "outputs_bit_identical": same,
            }
            results[f"{label}, parameters {what}"] = row
            print(
                f"{label:14s} parameters {what:8s}: before {med['before']:6.2f} us, "
                f"after {med['after']:6.2f} us, ratio {row['ratio']:.3f}, outputs identical: {same}"
            )
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
