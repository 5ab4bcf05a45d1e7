"""The verify report drawn on a process pool equals the one drawn in-process, file for file.

Reference: ``write_report`` without an executor (every figure drawn in this
process, the way it always was).  With the pool each figure is drawn in a worker
and its PNG bytes are written here; matplotlib's Agg output is deterministic, so
every file must be byte-identical, the figure list in the same order, and the
notes a figure adds (none here, but the path exists) the same.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_verify import cfg_file, make_table

from lpv_hinf.analysis import verify as V
from lpv_hinf.analysis.report import write_report
from lpv_hinf.workflow.executors import make_executor


@pytest.mark.slow  # a verify run with the moving cases and two reports: ~20-35 s on 2 cores
def test_figures_on_a_pool_are_the_in_process_ones(tmp_path, paper_axis):
    def flip(idx, s):  # one unstable point: the worst-point figures and the red cells are drawn
        if idx == (1, 0):
            s = s.copy()
            s[0, :3] *= -1.0
        return s

    path = make_table(tmp_path / "t.h5", paper_axis, mutate=flip)
    cfg = dataclasses.replace(V.load_config(cfg_file(tmp_path)), baseline=False)
    res = V.verify_table(path, refine=2, config=cfg, quick=False, progress=False)
    n0 = len(res.notes)
    with np.errstate(all="ignore"):
        seq = write_report(res, tmp_path / "seq")
        n1 = len(res.notes)
        with make_executor("process", workers=2) as ex:
            par = write_report(res, tmp_path / "par", executor=ex)
    assert [p.name for p in seq["figures"]] == [p.name for p in par["figures"]]
    assert any(p.name.startswith("moving_") for p in seq["figures"])
    assert {"worst_bode.png", "worst_steps.png", "mesh_disk_margin.png"} <= {p.name for p in seq["figures"]}
    for a, b in zip(seq["figures"], par["figures"]):
        assert b.parent == tmp_path / "par"
        assert a.read_bytes() == b.read_bytes(), a.name
    assert (tmp_path / "seq" / "verify.json").read_text() == (tmp_path / "par" / "verify.json").read_text()
    assert res.notes[n1:] == res.notes[n0:n1]  # the notes the figures add come back from the workers
