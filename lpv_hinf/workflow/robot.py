"""A whole robot: workspace -> schedule -> verify for every driven axis, one report page.

The shells of ``lpv-hinf workspace`` and ``lpv-hinf robot``.  The numbers come
from :mod:`lpv_hinf.model.urdf_workspace` (inertia range and rate bound of each
driven joint), :func:`lpv_hinf.workflow.schedule_command.run_schedule` (the gain schedule
of one axis, checkpointed per grid point) and
:func:`lpv_hinf.workflow.verify_command.run_verify` (the checks, read back from the
table); this module only strings them together and writes the robot's page.

Layout of ``DIR`` after ``lpv-hinf robot ... -o DIR``::

    DIR/index.html              the robot's page (one row per axis)
    DIR/robot.json              the same numbers
    DIR/grids/<joint>.toml      grid files (as written by ``lpv-hinf workspace``)
    DIR/grids/workspace.json    inertia ranges, rate bounds and poses
    DIR/<joint>/schedule.h5     the axis' schedule table (+ schedule.h5.ckpt/)
    DIR/<joint>/verify/         the axis' verification report (report.html, verify.json)
"""

from __future__ import annotations

import html
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import LpvHinfError
from ..jsonfile import read_json, write_json
from ..model.urdf_workspace import JointWorkspace, Robot, load_robot, robot_workspace, write_workspace
from ..tomlfile import toml_text

__all__ = ["AxisOutcome", "run_workspace", "run_robot", "robot_page"]


def _robot(urdf: Path | None, drives: Path | None, example: str | None, payload: float | None) -> Robot:
    if example is None and urdf is None:
        raise LpvHinfError("give a URDF (ROBOT.urdf --drives DRIVES.toml) or --example NAME")
    if example is not None and (urdf is not None or drives is not None):
        raise LpvHinfError("give either ROBOT.urdf --drives DRIVES.toml or --example NAME, not both")
    if example is None and drives is None:
        raise LpvHinfError(f"{urdf}: a URDF needs its drives file (--drives DRIVES.toml)")
    return load_robot(urdf, drives, example=example, payload=payload)


def _workspace(robot: Robot, out: Path, count: int | None) -> tuple[list[JointWorkspace], list[Path]]:
    t0 = time.perf_counter()
    print(
        f"workspace of {robot.name}: {len(robot.drives.drives)} driven joint(s) of {robot.n}, "
        f"URDF {robot.source}",
        flush=True,
    )
    wss = robot_workspace(robot)
    paths = write_workspace(robot, out, workspaces=wss, count=count)
    doc = {
        "robot": robot.name,
        "urdf": robot.source,
        "drives": robot.drives.source,
        "payload": None
        if robot.payload is None
        else {"frame": robot.payload.frame, "mass": robot.payload.body.mass},
        "joint_names": list(robot.joint_names),
        "joints": [
            {
                **ws.as_dict(),
                "velocity_limit": float(robot.velocity_limits[robot.index(ws.joint)]),
                "grid": p.name,
            }
            for ws, p in zip(wss, paths)
        ],
    }
    write_json(out / "workspace.json", doc)
    print(f"{'joint':<24} {'J_min':>10} {'J_max':>10} {'ratio':>7} {'|dJ/dt| bound':>14}  [kg m^2, kg m^2/s]")
    for ws in wss:
        print(f"{ws.joint:<24} {ws.min:>10.4g} {ws.max:>10.4g} {ws.ratio:>7.2f} {ws.rate_bound:>14.4g}")
    print(f"wrote {len(paths)} grid file(s) in {out} ({time.perf_counter() - t0:.1f} s)")
    return wss, paths


def run_workspace(
    urdf: Path | None,
    drives: Path | None,
    *,
    example: str | None = None,
    payload: float | None = None,
    out: Path,
    count: int | None = None,
) -> int:
    """``lpv-hinf workspace``: one grid file per driven joint in ``out``."""
    _workspace(_robot(urdf, drives, example, payload), Path(out), count)
    return 0


@dataclass(frozen=True)
class AxisOutcome:
    """One axis of a robot run: its workspace, schedule and verification."""

    workspace: JointWorkspace
    velocity_limit: float
    grid: Path
    table: Path
    report: Path
    schedule_code: int
    verify: dict[str, Any]

    @property
    def passed(self) -> bool:
        return bool(self.verify.get("passed"))

    def as_dict(self, root: Path) -> dict[str, Any]:
        v = self.verify
        return {
            **self.workspace.as_dict(),
            "velocity_limit": self.velocity_limit,
            "grid": self.grid.relative_to(root).as_posix(),
            "table": self.table.relative_to(root).as_posix(),
            "report": (self.report / "report.html").relative_to(root).as_posix(),
            "schedule_exit_code": self.schedule_code,
            "passed": self.passed,
            "failed_checks": len(v.get("failed", [])),
            "worst": v.get("worst", {}),
            "grid_points": len(v.get("grid", [])),
            "failed_points": sum(1 for g in v.get("grid", []) if g.get("status", 0) != 0),
        }


def _moving_config(grid: Path) -> Path | None:
    """A verify config whose moving-parameter check follows this robot's own trajectory.

    ``<joint>_trajectory.npz`` is written by the workspace step beside the grid file;
    the config (``<joint>_verify.toml`` there) only sets ``[moving] trajectory``, so
    every other threshold stays at its default.  None when the joint has no trajectory
    (a single-valued inertia).
    """
    from ..model.urdf_workspace import trajectory_path

    traj = trajectory_path(grid)
    if not traj.is_file():
        return None
    cfg = grid.with_name(f"{grid.stem}_verify.toml")
    text = toml_text({"moving": {"trajectory": str(traj.resolve())}})
    if not (cfg.is_file() and cfg.read_text(encoding="utf-8") == text):
        cfg.write_text(text, encoding="utf-8")
    return cfg


def _newer(a: Path, b: Path) -> bool:
    """``a`` exists and is at least as new as ``b``."""
    return a.is_file() and b.is_file() and a.stat().st_mtime >= b.stat().st_mtime


def _read_verify(path: Path) -> dict[str, Any]:
    return read_json(path, "verification result")


def run_robot(
    urdf: Path | None,
    drives: Path | None,
    *,
    example: str | None = None,
    payload: float | None = None,
    out: Path,
    workers: int = 2,
    resume: bool = False,
    refine: int = 4,
    quick: bool = False,
    count: int | None = None,
    config: Path | None = None,
) -> int:
    """``lpv-hinf robot``: workspace, schedule and verify every driven axis; the robot's page.

    With ``resume``, an axis whose table is newer than its grid file is not
    scheduled again, an interrupted schedule continues from its checkpoint, and
    a verification newer than its table is reused.

    Returns
    -------
    int
        0 when every axis passes its verification, 1 otherwise.
    """
    from .schedule_command import run_schedule
    from .verify_command import run_verify

    t0 = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise LpvHinfError(f"-o {out}: exists and is not a directory")
    robot = _robot(urdf, drives, example, payload)
    wss, grids = _workspace(robot, out / "grids", count)
    outcomes: list[AxisOutcome] = []
    for i, (ws, grid) in enumerate(zip(wss, grids), start=1):
        axis_dir = out / ws.joint
        axis_dir.mkdir(parents=True, exist_ok=True)
        table, report = axis_dir / "schedule.h5", axis_dir / "verify"
        head = f"[{i}/{len(wss)}] {ws.joint}"
        if resume and _newer(table, grid):
            print(f"{head}: schedule {table} is up to date (--resume)", flush=True)
            code = 0
        else:
            print(f"{head}: schedule over link_inertia {ws.min:.4g} ... {ws.max:.4g} kg m^2", flush=True)
            code = run_schedule(grid, table, workers=workers, resume=resume, allow_failures=True)
        vjson = report / "verify.json"
        if resume and _newer(vjson, table):
            print(f"{head}: verification {vjson} is up to date (--resume)", flush=True)
        else:
            print(f"{head}: verify", flush=True)
            run_verify(
                table, refine=refine, report=report, config=config or _moving_config(grid), quick=quick
            )
        outcomes.append(
            AxisOutcome(
                ws,
                float(robot.velocity_limits[robot.index(ws.joint)]),
                grid,
                table,
                report,
                code,
                _read_verify(vjson),
            )
        )
    doc = {
        "robot": robot.name,
        "urdf": robot.source,
        "drives": robot.drives.source,
        "payload_mass": 0.0 if robot.payload is None else robot.payload.body.mass,
        "settings": {"refine": refine, "quick": quick, "workers": workers},
        "passed": all(o.passed for o in outcomes),
        "axes": [o.as_dict(out) for o in outcomes],
        "elapsed_s": time.perf_counter() - t0,
    }
    write_json(out / "robot.json", doc)
    page = out / "index.html"
    page.write_text(robot_page(doc), encoding="utf-8")
    for a in doc["axes"]:
        w = a["worst"]
        worst = f"{w.get('check', '-')} at {w.get('label', '-')}" if w else "-"
        print(f"{a['joint']:<24} {'pass' if a['passed'] else 'FAIL':<5} worst: {worst}")
    print(
        f"robot {robot.name}: {sum(o.passed for o in outcomes)} of {len(outcomes)} axes pass; "
        f"page {page} ({time.perf_counter() - t0:.1f} s)"
    )
    return 0 if doc["passed"] else 1


def _g(x: Any, digits: int = 4) -> str:
    if isinstance(x, (int, float)) and math.isfinite(x):
        return f"{x:.{digits}g}"
    return html.escape(str(x))


def robot_page(doc: dict[str, Any]) -> str:
    """The robot's HTML page from the document written to ``robot.json``."""
    esc = html.escape
    rows: list[str] = []
    for a in doc["axes"]:
        w = a.get("worst") or {}
        worst = (
            f"{esc(str(w.get('check', '')))} = {_g(w.get('value'))} (limit {_g(w.get('limit'))}) "
            f"at {esc(str(w.get('label', '')))}"
            if w
            else "-"
        )
        status = "pass" if a["passed"] else f"FAIL ({a['failed_checks']} checks)"
        rows.append(
            "<tr>"
            f"<td>{esc(a['joint'])}</td>"
            f"<td>{_g(a['link_inertia_min'])} &ndash; {_g(a['link_inertia_max'])}</td>"
            f"<td>{_g(a['ratio'], 3)}</td>"
            f"<td>{_g(a['rate_bound'])}</td>"
            f"<td>{_g(a['velocity_limit'])}</td>"
            f"<td>{a['grid_points'] - a['failed_points']} / {a['grid_points']}</td>"
            f"<td class='{'ok' if a['passed'] else 'bad'}'>{esc(status)}</td>"
            f"<td>{worst}</td>"
            f"<td><a href='{esc(a['report'])}'>report</a> &middot; <a href='{esc(a['grid'])}'>grid</a></td>"
            "</tr>"
        )
    verdict = "every axis passes" if doc["passed"] else "some axes fail their checks"
    s = doc.get("settings", {})
    return "\n".join(
        [
            "<!DOCTYPE html><html><head><meta charset='utf-8'>",
            f"<title>lpv-hinf robot {esc(doc['robot'])}</title>",
            "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:4px 8px;text-align:left}"
            ".ok{color:#060}.bad{color:#b00;font-weight:bold}</style></head><body>",
            f"<h1>Robot {esc(doc['robot'])}: {verdict}</h1>",
            f"<p>URDF {esc(doc['urdf'])}<br>drives {esc(doc['drives'])}<br>"
            f"payload {_g(doc.get('payload_mass', 0.0))} kg; verification refine {s.get('refine')}"
            f"{', quick' if s.get('quick') else ''}</p>",
            "<table><tr><th>joint</th><th>link inertia [kg m&sup2;]</th><th>max/min</th>"
            "<th>rate bound [kg m&sup2;/s]</th><th>velocity limit [rad/s]</th><th>grid points designed</th>"
            "<th>verification</th><th>worst point (smallest slack)</th><th></th></tr>",
            *rows,
            "</table>",
            "<p>Link inertia: diagonal of the joint-space mass matrix over the working box (rotors "
            "excluded); rate bound: max of sum_j |dM_kk/dq_j| qdot_max_j (docs/workspace.md). "
            "Each axis report lists every check (docs/verification.md).</p>",
            "</body></html>",
            "",
        ]
    )
