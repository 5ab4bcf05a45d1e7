"""Command line: ``lpv-hinf design | schedule | verify | workspace | robot`` (a thin shell).

Exit codes: 0 success; 1 a verification check failed (verify) or some grid
points failed or miss their targets (schedule, without --allow-failures; the
same targets verify checks); 2 bad input (one-line
message naming the problem); 3 an unexpected internal error (re-run with
--debug for the traceback); 130 interrupted.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from . import __version__
from .errors import LpvHinfError
from .synthesis.sdp import SOLVERS

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse exits 2 with usage; keep it one line
        self.exit(2, f"lpv-hinf: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="lpv-hinf", description="Gain-scheduled / LPV H-infinity control of flexible robot axes")
    p.add_argument("--version", action="version", version=f"lpv_hinf {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    d = sub.add_parser("design", help="design the velocity and position loops of one axis")
    src = d.add_mutually_exclusive_group(required=True)
    src.add_argument("--example", choices=["paper", "stiff"], help="a shipped example axis")
    src.add_argument("--axis", type=Path, help="an axis file (TOML, docs/grid_files.md)")
    d.add_argument(
        "--weights",
        choices=["zero-preserving", "standard", "four-block"],
        default=None,
        help="weight family: zero-preserving (the paper's), standard mixed sensitivity, or four-block "
        "(load-rejection feedback with a damping region, two degrees of freedom)",
    )
    d.add_argument(
        "--prefilter",
        choices=["auto", "none", "model-matching"],
        default="auto",
        help="reference prefilter of the velocity loop (two degrees of freedom): none (F = 1), "
        "model-matching (H-infinity model matching on the link, targets from the axis's reference PI), "
        "or auto (default: model-matching with the four-block weights, none otherwise)",
    )
    d.add_argument("--out", type=Path, default=Path("out"), help="output directory (default: out)")
    d.add_argument("--solver", choices=list(SOLVERS), default=None)
    d.add_argument("--sample-time", type=float, default=None, help="controller sample time [s]")
    d.add_argument("--no-baseline", action="store_true", help="skip the PI yardsticks")
    d.add_argument(
        "--allow-failures",
        action="store_true",
        help="exit 0 even when a loop is unstable or misses a target (default: exit 1)",
    )

    s = sub.add_parser(
        "schedule",
        help="design a gain schedule over a grid and write the HDF5 table",
        description="Design both loops at every point of a grid file, write the schedule table "
        "(docs/schedule_table.md) and check every point's delivered loops, continuous and "
        "discrete, against the targets of 'lpv-hinf verify' (its defaults file). Exit 0 when every "
        "point was designed and meets its targets, 1 when a point failed or misses a target (the "
        "points and checks are printed; --allow-failures exits 0), 2 on bad input.",
    )
    s.add_argument("grid", type=Path, help="grid file (TOML: axis, scheduling axes; docs/grid_files.md)")
    s.add_argument(
        "-o", "--output", type=Path, required=True, metavar="TABLE.h5", help="schedule table to write (HDF5)"
    )
    s.add_argument(
        "--workers", type=int, default=2, help="parallel worker processes (default 2; one BLAS thread each)"
    )
    s.add_argument(
        "--method",
        choices=["gridded", "polytopic", "rate-bounded"],
        default="gridded",
        help="gridded: one controller per grid point, interpolated (default); "
        "polytopic: vertex controllers with guarantees between points (docs/polytopic.md); "
        "rate-bounded: one gridded LPV design (Wu 1996) for a bounded link-inertia rate (docs/schedule.md)",
    )
    s.add_argument(
        "--lpv-points",
        type=int,
        default=None,
        metavar="N",
        help="--method rate-bounded: values per scheduling axis of the LPV grid "
        "(= the table's grid; default 3)",
    )
    s.add_argument(
        "--rate-bound",
        type=float,
        default=None,
        metavar="KG_M2_PER_S",
        help="--method rate-bounded: bound on |d link_inertia / dt| (default: the grid file's "
        "[workspace] link_inertia_rate; 'inf': arbitrarily fast)",
    )
    s.add_argument(
        "--resume",
        action="store_true",
        help="reuse the finished points of the checkpoint TABLE.h5.ckpt (same grid file and options only)",
    )
    s.add_argument(
        "--allow-failures",
        action="store_true",
        help="exit 0 even if points failed to design or miss their targets (they are still reported)",
    )
    s.add_argument(
        "--solver",
        choices=list(SOLVERS),
        default=None,
        help="conic solver of the LMIs (default: the grid file's, else CLARABEL)",
    )
    s.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run the points on a dask.distributed cluster (scheduler address, e.g. tcp://host:8786, "
        "or 'local' for a LocalCluster of --workers processes); needs lpv_hinf[dask]",
    )

    v = sub.add_parser(
        "verify",
        help="verify a schedule table read back from disk",
        description="Check a schedule table from the file alone (docs/verification.md): both loops at the "
        "grid points (discrete and continuous) with the gamma re-check, between them on a refined mesh, "
        "over an uncertainty box, with one extra sample of delay and with the link inertia moving. "
        "Exit 0 when every check passes, 1 when any fails, 2 on bad input.",
    )
    v.add_argument("table", type=Path, metavar="TABLE.h5", help="schedule table (docs/schedule_table.md)")
    v.add_argument(
        "--refine",
        type=int,
        default=4,
        metavar="N",
        help="mesh refinement between grid points: N - 1 extra points per cell edge (default 4; 1: no mesh)",
    )
    v.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="DIR",
        help="write verify.json, figures, report.html and verified_table.h5 into DIR",
    )
    v.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="MY.toml",
        help="thresholds and settings (TOML) overriding lpv_hinf/data/verify_defaults.toml",
    )
    v.add_argument(
        "--quick", action="store_true", help="skip the slow checks (uncertainty box, moving parameter)"
    )
    v.add_argument(
        "--workers",
        type=int,
        default=2,
        help="parallel worker processes (default 2; 1: all in this process); same results either way",
    )
    v.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run the points on a dask.distributed cluster (as for schedule; its workers must be able "
        "to read TABLE.h5 at the same path); needs lpv_hinf[dask]",
    )
    _add_robot_commands(sub)
    return p


def _robot_source(p: argparse.ArgumentParser) -> None:
    p.add_argument("urdf", type=Path, nargs="?", default=None, help="the robot (URDF)")
    p.add_argument("--drives", type=Path, default=None, help="drives file (TOML, docs/workspace.md)")
    p.add_argument("--example", choices=["ur10", "panda", "arm6"], default=None, help="a shipped robot")
    p.add_argument("--payload", type=float, default=None, metavar="KG", help="payload mass [kg]")
    p.add_argument("--count", type=int, default=None, help="grid points per axis (default: drives file)")


def _add_robot_commands(sub: Any) -> None:
    w = sub.add_parser("workspace", help="link-inertia range and rate of every driven joint -> grid files")
    _robot_source(w)
    w.add_argument("--out", type=Path, required=True, help="directory of the grid files")
    r = sub.add_parser("robot", help="workspace -> schedule -> verify for every driven axis")
    _robot_source(r)
    r.add_argument("-o", "--output", type=Path, required=True, help="output directory")
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--resume", action="store_true", help="reuse finished schedules and verifications")
    r.add_argument("--refine", type=int, default=4, help="verification mesh refinement (default 4)")
    r.add_argument("--quick", action="store_true", help="verification without the slow checks")
    r.add_argument("--config", type=Path, default=None, help="verification thresholds (TOML)")


def _robot_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    if args.count is not None and args.count < 2:
        raise LpvHinfError(f"--count must be >= 2, got {args.count}")
    return {"example": args.example, "payload": args.payload, "count": args.count}


def _workspace(args: argparse.Namespace) -> int:
    from .workflow.robot import run_workspace

    return run_workspace(args.urdf, args.drives, out=args.out, **_robot_kwargs(args))


def _robot(args: argparse.Namespace) -> int:
    from .workflow.robot import run_robot

    return run_robot(
        args.urdf,
        args.drives,
        out=args.output,
        workers=args.workers,
        resume=args.resume,
        refine=args.refine,
        quick=args.quick,
        config=args.config,
        **_robot_kwargs(args),
    )


def _design(args: argparse.Namespace) -> int:
    from .analysis.targets import failed
    from .examples import load_example
    from .workflow.design import DesignOptions, crossover_warnings, design_axis, design_checks
    from .workflow.design_output import summary_text, write_design
    from .workflow.gridfile import load_axis_file

    af = load_example(args.example) if args.example else load_axis_file(args.axis)
    if args.sample_time is not None and not args.sample_time > 0:
        raise LpvHinfError(f"--sample-time must be > 0 s, got {args.sample_time}")
    opts = DesignOptions(
        weights=args.weights or af.weights,
        sample_time=args.sample_time or af.sample_time,
        solver=args.solver or af.solver,
        baseline=not args.no_baseline,
        prefilter=args.prefilter,
    )
    print(f"designing {af.name} ({opts.weights} weights, solver {opts.solver}) ...", flush=True)
    d = design_axis(af.axis, af.specs, options=opts)
    paths = write_design(d, args.out)
    print(summary_text(d))
    print(f"wrote {paths['json']} and {len(paths) - 2} figures in {args.out}")
    for w in crossover_warnings(d):
        print(f"lpv-hinf: {w}", file=sys.stderr)
    misses = failed(design_checks(d))
    if misses:
        for c in misses:
            by = "" if math.isnan(c.miss) else f" (misses by {c.miss:.1%})"
            print(f"FAIL {c.describe()}{by}", file=sys.stderr)
        if not args.allow_failures:
            print(
                f"lpv-hinf: {len(misses)} target(s) missed (results written to {args.out}; "
                "--allow-failures exits 0)",
                file=sys.stderr,
            )
            return 1
    return 0


def _schedule(args: argparse.Namespace) -> int:
    from .workflow.schedule_command import run_schedule

    if args.dask is not None and args.method == "polytopic":
        raise LpvHinfError(
            "--dask runs the grid points of a gridded schedule; drop it for --method polytopic"
        )
    # without --dask the schedule makes its own process pool of --workers
    with _executor(args.dask, args.workers, own_pool=False) as executor:
        return run_schedule(
            args.grid,
            args.output,
            workers=args.workers,
            method=args.method,
            resume=args.resume,
            allow_failures=args.allow_failures,
            solver=args.solver,
            executor=executor,
            lpv_points=args.lpv_points,
            rate_bound=args.rate_bound,
        )


def _executor(dask: str | None, workers: int, *, own_pool: bool) -> Any:
    """The executor a command runs its points on: a dask cluster (``--dask ADDRESS`` or
    ``local``), a process pool of ``workers`` when ``own_pool``, else none (the command
    runs in this process or makes its own pool)."""
    from contextlib import nullcontext

    if dask is None and not own_pool:
        return nullcontext(None)
    from .workflow.executors import make_executor

    if dask is None:
        return make_executor("process", workers=workers)
    return make_executor("dask", workers=workers, address=None if dask == "local" else dask)


def _verify(args: argparse.Namespace) -> int:
    from .workflow.verify_command import run_verify

    with _executor(args.dask, args.workers, own_pool=args.workers != 1) as executor:
        return run_verify(
            args.table,
            refine=args.refine,
            report=args.report,
            config=args.config,
            quick=args.quick,
            executor=executor,
        )


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors (2), --help / --version (0)
        return int(exc.code or 0)
    t0 = time.perf_counter()
    try:
        commands = {"design": _design, "schedule": _schedule, "verify": _verify}
        commands.update(workspace=_workspace, robot=_robot)
        code = commands[args.command](args)
    except LpvHinfError as exc:
        print(f"lpv-hinf: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lpv-hinf: interrupted (finished work is kept; use --resume where available)", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the shell's last line of defence
        if args.debug:
            raise
        print(f"lpv-hinf: internal error: {type(exc).__name__}: {exc} (re-run with --debug)", file=sys.stderr)
        return 3
    if args.command == "design":
        print(f"done in {time.perf_counter() - t0:.1f} s")
    return code


if __name__ == "__main__":
    sys.exit(main())
