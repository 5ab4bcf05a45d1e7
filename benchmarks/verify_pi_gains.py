"""Both PI yardsticks of ``lpv-hinf verify`` at every grid point of a table, for before/after comparisons.

Run it with the code to compare on ``PYTHONPATH`` (an old checkout, then the
current tree); the second run can take the robust-PI bounds (the schedule's
continuous velocity loop: zeta_min, disk margin, noise gain) from the first
run's output so that both search under the same bounds::

    PYTHONPATH=<new tree> python benchmarks/verify_pi_gains.py TABLE.h5 new.json
    PYTHONPATH=<old tree> python benchmarks/verify_pi_gains.py TABLE.h5 old.json --bounds new.json

Per point: the reference-tuned PI (``baseline_at``: kp, ki, kp_position), its
reference cost (``tune_pi``) and the robust PI (``robust_baseline_at``).
"""

from __future__ import annotations

import argparse
import json
import math
from types import SimpleNamespace

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table")
    ap.add_argument("out")
    ap.add_argument("--bounds", default=None, help="take the robust-PI bounds from this earlier output")
    args = ap.parse_args()
    np.seterr(all="ignore")
    from lpv_hinf.analysis import baseline as B
    from lpv_hinf.analysis import verify as V
    from lpv_hinf.implement.table import read_table
    from lpv_hinf.synthesis.specs import specs_from_axis

    table = read_table(args.table)
    plant = V.PlantModel(table)
    Ts = table.sample_time
    bounds = json.load(open(args.bounds)) if args.bounds else None
    out = {}
    for pt in V.grid_point_list(table):
        axis = plant.at_index(pt.index)
        key = str(pt.index)
        g, _, _ = V.baseline_at(axis, Ts, None)
        if bounds is None:
            Kv, Kp = (V.continuous_controller(table, lp, pt.index) for lp in V._LOOPS)
            m = V.continuous_metrics(axis, Kv, Kp, nyquist=math.pi / Ts)["velocity"]
            hv = {k: float(getattr(m, k)) for k in ("zeta_min", "disk_margin", "noise_gain")}
        else:
            hv = bounds[key]["hv"]
        rg, _ = V.robust_baseline_at(axis, Ts, SimpleNamespace(**hv))
        out[key] = {"hv": hv, "ref": g, "ref_cost": B.tune_pi(axis, specs_from_axis(axis))[2], "robust": rg}
        print(key, g, rg, flush=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
