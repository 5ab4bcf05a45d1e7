"""A family of H-infinity designs over a grid: the gain schedule.

For every grid point: plant -> plant-zero-preserving (or standard) weights ->
LMI optimum -> central controller -> simplification -> cascade -> Tustin ->
second-order sections, run in parallel over a
:class:`concurrent.futures.Executor` (default a process pool, one BLAS thread
per worker; a ``dask.distributed`` client's executor works the same way).
Each finished point is checkpointed to ``<table>.ckpt/`` (one JSON file per
point, written atomically) so an interrupted run resumes with ``--resume``
and loses nothing; a failed point is recorded with its reason.

At the end the sections of all points are brought to one count and one order
(:func:`align_sections`) so that interpolating coefficients between
neighbours is meaningful -- the controllers' and, where the designs have one,
the reference prefilters' (:func:`prefilter_table`: unit-DC sections, identity
where a point has none) -- and the table is written (HDF5, format version 2),
with the generalized plant of every synthesis (``/<loop>/genplant``: what
``lpv-hinf verify`` needs to re-check gamma without this code).

Every designed point's continuous and discrete loops are checked against the
targets of ``lpv-hinf verify`` (:func:`point_target_checks`, through
:mod:`lpv_hinf.analysis.targets`); ``lpv-hinf schedule`` prints the failed checks
and exits 1 when a point failed or misses a target (unless ``--allow-failures``).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import GridFileError, LpvHinfError
from ..jsonfile import json_number, json_text, json_value, read_json, write_json
from ..model.axis import AxisParameters, anti_resonance
from .gridfile import GridFile, grid_points

__all__ = [
    "PointResult",
    "velocity_synthesis_dict",
    "BLAS_ENV",
    "limit_blas_threads",
    "design_point",
    "run_family",
    "align_sections",
    "prefilter_table",
    "build_table",
    "coefficient_jumps",
    "point_target_checks",
    "pad_genplants",
    "target_report",
    "grid_crossover_warnings",
]

_CHECK_KEYS = ("name", "relation", "note")

BLAS_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


@dataclass
class PointResult:
    """What one grid point produced (JSON-serializable through :meth:`to_json`)."""

    index: tuple[int, ...]
    ok: bool
    reason: str = ""
    velocity_sos: list[list[float]] | None = None
    position_sos: list[list[float]] | None = None
    velocity_zpk: dict[str, Any] | None = None
    position_zpk: dict[str, Any] | None = None
    scalars: dict[str, float] = field(default_factory=dict)
    elapsed: float = 0.0
    velocity_genplant: dict[str, Any] | None = None
    position_genplant: dict[str, Any] | None = None
    failed_checks: list[dict[str, Any]] | None = None
    n_checks: int = 0
    #: the loops' reference prefilters (unit-DC sections, continuous zpk); None: F = 1
    velocity_prefilter_sos: list[list[float]] | None = None
    position_prefilter_sos: list[list[float]] | None = None
    velocity_prefilter_zpk: dict[str, Any] | None = None
    position_prefilter_zpk: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The point as JSON values (:mod:`lpv_hinf.jsonfile`); :meth:`from_json` reads it back exactly."""
        return json_value(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PointResult:
        d = dict(d)
        d["index"] = tuple(d["index"])
        d["scalars"] = {k: json_number(v) for k, v in d.get("scalars", {}).items()}
        if d.get("failed_checks") is not None:
            d["failed_checks"] = [
                c | {"value": json_number(c["value"]), "limit": json_number(c["limit"])}
                for c in d["failed_checks"]
            ]
        return cls(**d)


def limit_blas_threads() -> None:
    """One BLAS/OpenMP thread per process: set the variables of :data:`BLAS_ENV` to 1 (child
    processes inherit them)."""
    for k in BLAS_ENV:
        os.environ[k] = "1"


def _genplant_dict(P: Any, nmeas: int = 1, ncon: int = 1) -> dict[str, Any]:
    """The generalized plant of a synthesis as JSON-ready matrices with its partition."""
    return {
        "A": np.asarray(P.A, float).tolist(),
        "B": np.asarray(P.B, float).tolist(),
        "C": np.asarray(P.C, float).tolist(),
        "D": np.asarray(P.D, float).tolist(),
        "nmeas": int(nmeas),
        "ncon": int(ncon),
    }


def point_target_checks(axis: AxisParameters, vel: Any, pos: Any, sample_time: float) -> list[Any]:
    """The targets of one designed point: :func:`lpv_hinf.analysis.targets.target_checks` of the
    continuous loops (scope ``continuous``) and of the discrete loops (scope ``grid``), with the
    thresholds of ``lpv-hinf verify`` (its defaults file) and the grid-point settling limit, so
    that ``lpv-hinf verify`` on the table fails the same checks at this point."""
    from ..analysis.targets import default_thresholds, target_checks

    th = default_thresholds()
    out = []
    for case, scope, Ts in (("continuous", "continuous", None), ("discrete", "grid", sample_time)):
        Cv, Cp = (vel.continuous, pos.continuous) if Ts is None else (vel.discrete, pos.discrete)
        m = {"velocity": vel.metrics[case], "position": pos.metrics[case]}
        out += target_checks(axis, Cv, Cp, m, Ts=Ts, scope=scope, thresholds=th)
    return out


def _prefilter_of(L: Any) -> tuple[list[list[float]] | None, dict[str, Any] | None]:
    """A loop design's reference prefilter as unit-DC sections and continuous zpk (None, None: F = 1).

    Raises
    ------
    LpvHinfError
        When the prefilter is not stable or its DC gain is not 1 (the point fails with that reason).
    """
    from ..implement.discrete import prefilter_sections
    from .design import zpk_dict

    sos = getattr(L, "prefilter_sos", None)
    if sos is None:
        return None, None
    try:
        sections = prefilter_sections(np.asarray(sos, float))
    except LpvHinfError as exc:
        raise LpvHinfError(f"{L.loop} prefilter: {exc}") from None
    F = getattr(L, "prefilter", None)
    return sections.tolist(), (zpk_dict(F) if F is not None else None)


def velocity_synthesis_dict(syn: Any) -> dict[str, Any]:
    """A velocity feedback synthesized outside the point (``SynthesisResult``) as JSON-ready data
    for a job of :func:`design_point` (the controller, its generalized plant and levels)."""
    K = syn.controller
    return {
        "controller": {m: np.asarray(getattr(K, m), float).tolist() for m in "ABCD"},
        "plant": _genplant_dict(syn.plant),
        "gamma": float(syn.gamma),
        "gamma_opt": float(syn.gamma_opt),
        "closed_loop_norm": float(syn.closed_loop_norm),
        "kind": str(syn.controller_kind),
        "solver": str(syn.solver),
    }


def _velocity_synthesis(d: dict[str, Any]) -> Any:
    import control

    from ..synthesis.hinf import SynthesisResult

    c, p = d["controller"], d["plant"]
    return SynthesisResult(
        controller=control.ss(*(np.asarray(c[m], float) for m in "ABCD")),
        gamma_opt=float(d["gamma_opt"]),
        gamma=float(d["gamma"]),
        closed_loop_norm=float(d["closed_loop_norm"]),
        controller_kind=str(d["kind"]),
        solver=str(d["solver"]),
        riccati_gamma=None,
        plant=control.ss(*(np.asarray(p[m], float) for m in "ABCD")),
    )


def design_point(
    job: tuple[tuple[int, ...], dict[str, float], dict[str, float] | None, dict[str, Any]]
    | tuple[tuple[int, ...], dict[str, float], dict[str, float] | None, dict[str, Any], dict[str, Any]],
) -> PointResult:
    """Design both loops at one grid point (the unit of parallel work; never raises).

    ``job`` = (index, physical parameters, specs or None, design options as dict), and
    optionally a velocity feedback synthesized elsewhere (:func:`velocity_synthesis_dict`,
    e.g. the frozen controller of a rate-bounded LPV design), which the point then
    implements and measures instead of synthesizing its own.
    Floating-point warnings (an unstable loop's simulation overflows) are silenced:
    the point's checks report the condition.
    """
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _design_point(job)


def _design_point(
    job: tuple[tuple[int, ...], dict[str, float], dict[str, float] | None, dict[str, Any]],
) -> PointResult:
    index, params, specs_d, opts_d = job[:4]
    given = job[4] if len(job) > 4 else None
    t0 = time.perf_counter()
    try:
        from ..synthesis.specs import TimeSpecs, position_specs, specs_from_axis
        from ..synthesis.weights import StandardChoices, ZeroPreservingChoices
        from .design import DesignOptions, design_position, design_velocity, zpk_dict

        axis = AxisParameters(**params)
        o = dict(opts_d)
        o["zero_preserving"] = ZeroPreservingChoices(**o["zero_preserving"])
        o["position_zero_preserving"] = ZeroPreservingChoices(**o["position_zero_preserving"])
        o["standard"] = StandardChoices(**o["standard"])
        options = DesignOptions(**o)
        specs = TimeSpecs(**specs_d) if specs_d else specs_from_axis(axis)
        vel = design_velocity(
            axis, specs, options=options, synthesis=_velocity_synthesis(given) if given else None
        )
        pos = design_position(axis, vel, position_specs(specs), options=options)
        sc: dict[str, float] = {"f_ar": anti_resonance(axis)[0] / (2 * math.pi)}
        for L in (vel, pos):
            p = L.loop
            sc[f"{p}/gamma"] = L.synthesis.gamma
            sc[f"{p}/gamma_opt"] = L.synthesis.gamma_opt
            sc[f"{p}/closed_loop_norm"] = L.synthesis.closed_loop_norm
            sc[f"{p}/crossover"] = L.crossover
            for case in ("continuous", "discrete"):
                m = L.metrics[case]
                sc[f"{p}/{case}/stable"] = float(m.stable)
                sc[f"{p}/{case}/zeta_min"] = m.zeta_min
                sc[f"{p}/{case}/disk_margin"] = m.disk_margin
                sc[f"{p}/{case}/load_iae"] = m.load_iae
                sc[f"{p}/{case}/link_settling"] = m.link.settling_time if m.link else math.inf
                sc[f"{p}/{case}/link_overshoot"] = m.link.overshoot if m.link else math.inf
                sc[f"{p}/{case}/motor_overshoot"] = m.motor.overshoot if m.motor else math.inf
        checks = point_target_checks(axis, vel, pos, options.sample_time)
        pf = {L.loop: _prefilter_of(L) for L in (vel, pos)}
        return PointResult(
            index=tuple(index),
            ok=True,
            velocity_sos=vel.sos.tolist(),
            position_sos=pos.sos.tolist(),
            velocity_zpk=zpk_dict(vel.continuous),
            position_zpk=zpk_dict(pos.continuous),
            scalars=sc,
            elapsed=time.perf_counter() - t0,
            velocity_genplant=_genplant_dict(vel.synthesis.plant),
            position_genplant=_genplant_dict(pos.synthesis.plant),
            failed_checks=[
                {k: v for k, v in c.as_dict().items() if k in _CHECK_KEYS}
                | {"value": c.value, "limit": c.limit}
                for c in checks
                if not c.passed and not c.informational
            ],
            n_checks=len(checks),
            velocity_prefilter_sos=pf["velocity"][0],
            position_prefilter_sos=pf["position"][0],
            velocity_prefilter_zpk=pf["velocity"][1],
            position_prefilter_zpk=pf["position"][1],
        )
    except LpvHinfError as exc:
        return PointResult(index=tuple(index), ok=False, reason=str(exc), elapsed=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a point must fail with its reason, never kill the run
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return PointResult(
            index=tuple(index), ok=False, reason=f"internal error: {tb}", elapsed=time.perf_counter() - t0
        )


# ---------------------------------------------------------------------------
# checkpoints
# ---------------------------------------------------------------------------


def _fingerprint(grid: GridFile, opts: dict[str, Any]) -> str:
    h = hashlib.sha256()
    h.update(grid.source_text.encode())
    h.update(json.dumps(opts, sort_keys=True, default=str).encode())
    h.update(__version__.encode())
    return h.hexdigest()


def _ckpt_name(index: tuple[int, ...]) -> str:
    return "point_" + "_".join(str(i) for i in index) + ".json"


def _open_checkpoint(ckpt: Path, fingerprint: str, resume: bool) -> dict[tuple[int, ...], PointResult]:
    manifest = ckpt / "manifest.json"
    done: dict[tuple[int, ...], PointResult] = {}
    if ckpt.exists() and resume:
        try:
            man = read_json(manifest, "checkpoint manifest")
        except LpvHinfError:
            raise GridFileError(
                f"{ckpt}: checkpoint has no readable manifest; delete it or run without --resume"
            ) from None
        if not isinstance(man, dict) or man.get("fingerprint") != fingerprint:
            raise GridFileError(
                f"{ckpt}: checkpoint was made for a different grid file, options or package version; "
                "delete it or run without --resume"
            )
        for p in ckpt.glob("point_*.json"):
            try:
                r = PointResult.from_json(read_json(p, "checkpoint"))
            except (LpvHinfError, TypeError, KeyError, ValueError):
                continue  # a torn file from a kill: that point is simply redone
            done[r.index] = r
        return done
    ckpt.mkdir(parents=True, exist_ok=True)
    for p in ckpt.glob("point_*.json"):
        p.unlink()
    write_json(manifest, {"fingerprint": fingerprint, "created_by": f"lpv_hinf {__version__}"})
    return done


# ---------------------------------------------------------------------------
# the family
# ---------------------------------------------------------------------------


def _options_dict(options: Any) -> dict[str, Any]:
    return dataclasses.asdict(options)


def family_options(grid: GridFile) -> Any:
    """Design options of a schedule: the grid's choices, and a simplification that
    keeps the same structure at every point, so that neighbouring controllers
    have matching sections: no pole-zero cancellations (a pair that cancels at one
    point and not at its neighbour is a jump between them), no removal relative to
    the crossover, only poles above half the Nyquist frequency go; zeros stay
    wherever they are (one that leaves for infinity reaches ``z = -1``
    continuously)."""
    from ..synthesis.weights import SCHEDULE_CHOICES
    from .design import DesignOptions

    return DesignOptions(
        zero_preserving=SCHEDULE_CHOICES,
        weights=grid.weights,
        sample_time=grid.sample_time,
        solver=grid.solver,
        evaluate_robustness=False,
        baseline=False,
        cross_check=False,
        far_factor=1e12,
        position_far_factor=1e12,
        cancel_tol=0.0,
        position_slow_cancel_tol=0.0,
        remove_far_zeros=False,
    )


def run_family(
    grid: GridFile,
    *,
    options: Any = None,
    executor: cf.Executor | None = None,
    workers: int = 2,
    checkpoint: Path | None = None,
    resume: bool = False,
    progress: bool = True,
    on_result: Callable[[PointResult], None] | None = None,
    velocity_syntheses: dict[tuple[int, ...], dict[str, Any]] | None = None,
) -> dict[tuple[int, ...], PointResult]:
    """Design every grid point (in parallel) and return the results by index.

    Parameters
    ----------
    grid : GridFile
    options : DesignOptions, optional
        Default: the grid's weights, sample time and solver; no robustness or
        baseline evaluation (verification does that from the table).
    executor : concurrent.futures.Executor, optional
        Where to run the points (e.g. ``dask.distributed.Client(...).get_executor()``);
        default a process pool with ``workers`` processes.
    checkpoint : Path, optional
        Directory of per-point checkpoints.
    resume : bool
        Reuse the points already in ``checkpoint`` (same grid and options only).
    velocity_syntheses : dict, optional
        Per grid index, a velocity feedback synthesized elsewhere
        (:func:`velocity_synthesis_dict`); those points implement it instead of
        synthesizing their own (part of the checkpoint's fingerprint).
    """

    if options is None:
        options = family_options(grid)
    opts = _options_dict(options)
    specs = grid.specs.as_dict() if grid.specs else None
    points = grid_points(grid)
    done: dict[tuple[int, ...], PointResult] = {}
    if checkpoint is not None:
        fp_opts = dict(opts)
        if velocity_syntheses:
            fp_opts["velocity_syntheses"] = {str(k): v for k, v in sorted(velocity_syntheses.items())}
        done = _open_checkpoint(Path(checkpoint), _fingerprint(grid, fp_opts), resume)
    vs = velocity_syntheses or {}
    jobs = [
        (idx, ax.as_dict(), specs, opts, vs[idx]) if idx in vs else (idx, ax.as_dict(), specs, opts)
        for idx, ax in points
        if idx not in done
    ]
    results = dict(done)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(points), initial=len(done), desc="grid points", unit="pt", file=sys.stderr)
    own = executor is None
    if own:
        if not isinstance(workers, int) or workers < 1:
            raise GridFileError(f"--workers must be a positive integer, got {workers!r}")
        limit_blas_threads()  # children inherit the environment: one BLAS thread each
        import multiprocessing as mp

        executor = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    try:
        futures = {executor.submit(design_point, j): j[0] for j in jobs}
        for fut in cf.as_completed(futures):
            r = fut.result()
            results[r.index] = r
            if checkpoint is not None:
                write_json(Path(checkpoint) / _ckpt_name(r.index), r.to_json(), indent=None)
            if on_result is not None:
                on_result(r)
            if bar is not None:
                bar.update(1)
                if not r.ok:
                    bar.write(f"point {r.index} failed: {r.reason}")
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    finally:
        if bar is not None:
            bar.close()
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
    return results


# ---------------------------------------------------------------------------
# consistent sections
# ---------------------------------------------------------------------------


_REF_ANGLE = 0.1 * math.pi  # numerator normalization frequency (a tenth of Nyquist)
_IDENT = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])


_INF = "inf"  # a root "at infinity": a leading zero coefficient of a z^-1 row (one sample of delay)


def _row_roots(c: np.ndarray) -> list:
    """The two roots (in z) of a ``z^-1`` row ``c0 + c1 z^-1 + c2 z^-2``.

    ``None`` stands for a root at ``z = 0`` (a trailing zero coefficient) and
    :data:`_INF` for a root at infinity (a leading zero coefficient).
    """
    c = np.asarray(c, float)
    nz = np.nonzero(c)[0]
    if nz.size == 0:
        return [_INF, _INF]
    out: list = [_INF] * int(nz[0])
    out += [complex(r) for r in np.roots(c[nz[0] : nz[-1] + 1])] if nz[-1] > nz[0] else []
    return out + [None] * (2 - len(out))


def _is_complex(r) -> bool:
    return isinstance(r, complex) and abs(r.imag) > 1e-7 * max(1.0, abs(r))


def _feature(r, Ts: float) -> np.ndarray:
    if r is _INF:
        return np.array([math.log(1000 * math.pi / Ts), 0.0, 2.0])
    if r is None:
        return np.array([math.log(100 * math.pi / Ts), 0.0, 1.0])
    sr = np.log(r) / Ts
    w = max(abs(sr), 1e-9)
    return np.array([math.log(w), math.atan2(sr.imag, -sr.real) if w > 1e-9 else 0.0, 0.0])


def _rebuild(groups: list[list]) -> np.ndarray | None:
    """Real ``z^-1`` rows from two roots each (see :func:`_row_roots`); None if a row is not real."""
    rows = []
    for g in groups:
        n_inf = sum(1 for r in g if r is _INF)
        roots = [r for r in g if r is not None and r is not _INF]
        cplx = [r for r in roots if abs(r.imag) > 1e-7 * max(1.0, abs(r))]
        if len(cplx) == 1 or (
            len(cplx) == 2 and abs(cplx[0] - np.conj(cplx[1])) > 1e-6 * max(1.0, abs(cplx[0]))
        ):
            return None
        poly = np.real(np.poly(roots)) if roots else np.array([1.0])
        rows.append(np.concatenate([np.zeros(n_inf), poly, np.zeros(3 - n_inf - poly.size)]))
    return np.array(rows)


def _track_rows(
    flat: dict[tuple[int, ...], list],
    order: list[tuple[int, ...]],
    neighbours: Callable[[tuple[int, ...]], list[tuple[int, ...]]],
    Ts: float,
) -> dict[tuple[int, ...], list[tuple[int, int]]]:
    """Root tracks over the grid and one pairing of tracks into rows, the same at every point.

    Every point's roots are put in "track" order by a minimum-cost assignment to
    the roots of its already-tracked neighbours (continuous-equivalent log
    frequency, angle and class), in ``order``.  Two tracks that are a conjugate
    pair anywhere share a row (most frequent pairing first); tracks that are real
    everywhere are paired with their neighbour in median frequency.  A complex
    pair that splits into two real roots, which then drift apart, therefore stays
    in one row across the whole grid, and every row's coefficients move
    continuously from point to point.

    Returns, per point, the list of rows as pairs of indices into ``flat[idx]``.
    """
    from scipy.optimize import linear_sum_assignment

    L = len(flat[order[0]])
    feats = {idx: np.array([_feature(r, Ts) for r in flat[idx]]) for idx in flat}
    perm: dict[tuple[int, ...], np.ndarray] = {order[0]: np.arange(L)}
    for idx in order[1:]:
        refs = [r for r in neighbours(idx) if r in perm] or [order[0]]
        cost = np.zeros((L, L))
        for r in refs:
            F1 = feats[r][perm[r]]  # the neighbour's roots in track order
            cost += np.linalg.norm(F1[:, None, :] - feats[idx][None, :, :], axis=2)
        _, col = linear_sum_assignment(cost)
        perm[idx] = col  # track k is root col[k] of this point

    links: dict[tuple[int, int], int] = {}
    for idx, pm in perm.items():
        tr = [flat[idx][c] for c in pm]
        free = [k for k in range(L) if _is_complex(tr[k])]
        while free:
            a = free.pop(0)
            if not free:
                break
            b = min(free, key=lambda k: abs(tr[k] - np.conj(tr[a])))
            free.remove(b)
            key = (min(a, b), max(a, b))
            links[key] = links.get(key, 0) + 1
    pairs: list[tuple[int, int]] = []
    paired: set[int] = set()
    for (a, b), _count in sorted(links.items(), key=lambda kv: (-kv[1], kv[0])):
        if a not in paired and b not in paired:
            pairs.append((a, b))
            paired |= {a, b}

    # each track's (class, log frequency), medians over the grid
    track_f = np.array([[feats[idx][pm[k]] for k in range(L)] for idx, pm in perm.items()])
    med = [(float(np.median(track_f[:, k, 2])), float(np.median(track_f[:, k, 0]))) for k in range(L)]
    rest = sorted((k for k in range(L) if k not in paired), key=lambda k: med[k])
    pairs += [(rest[i], rest[i + 1]) for i in range(0, len(rest) - 1, 2)]
    pairs.sort(key=lambda ab: min(med[ab[0]], med[ab[1]]))
    return {idx: [(int(pm[a]), int(pm[b])) for a, b in pairs] for idx, pm in perm.items()}


def align_sections(
    sos_by_index: dict[tuple[int, ...], np.ndarray],
    shape: tuple[int, ...],
    Ts: float,
    *,
    ref_frequency: float | None = None,
) -> np.ndarray:
    """Same number and order of sections at every point, roots kept in matching rows; NaN where failed.

    Interpolating coefficients between neighbours only means something if each
    row holds "the same" roots at both points.  Every point's poles and zeros are
    tracked root by root over the grid (:func:`_track_rows`: continuous-equivalent
    log frequency and angle, a delay or missing root as its own class,
    breadth-first from the point nearest the grid centre, each point assigned
    against all its already-tracked neighbours), the tracks are paired into rows
    once for the whole grid (two tracks that are a conjugate pair anywhere share a
    row) and every point's rows are rebuilt from its roots in that pairing.  A
    complex pair that becomes two real roots somewhere therefore stays in one row
    everywhere, where its coefficients move continuously through the transition
    (a point where the pairing would split a conjugate pair falls back to a
    row-by-row match against its neighbours).  In the ``z^-1`` layout every row
    is causal whatever its numerator, so numerators and denominators are matched
    independently.  Every row is then scaled to unit gain at ``ref_frequency``
    [rad/s] (the loops' typical crossover; default a tenth of Nyquist), so that
    the rows' gains, and hence the interpolated controller's gain near
    crossover, vary smoothly; the overall gain goes into the first row.
    Identity rows pad every point to the largest count.
    """
    from scipy.optimize import linear_sum_assignment

    if not sos_by_index:
        raise LpvHinfError("no grid point produced a controller")
    n = max(np.asarray(s).shape[0] for s in sos_by_index.values())
    theta = _REF_ANGLE if ref_frequency is None else min(float(ref_frequency) * Ts, 0.9 * math.pi)
    zref = complex(np.exp(1j * theta))

    def value(sos: np.ndarray) -> complex:
        zi = np.array([1.0, 1.0 / zref, 1.0 / zref**2])
        return complex(np.prod(sos[:, :3] @ zi) / np.prod(sos[:, 3:] @ zi))

    roots: dict[tuple[int, ...], tuple[list, list]] = {}
    target: dict[tuple[int, ...], complex] = {}
    for idx, sos in sos_by_index.items():
        pad = np.repeat(_IDENT[None, :], n - np.asarray(sos).shape[0], axis=0)
        sos = np.vstack([np.asarray(sos, float), pad])
        target[idx] = value(sos)
        roots[idx] = ([_row_roots(r[:3]) for r in sos], [_row_roots(r[3:]) for r in sos])

    def match(refs: list[list[list]], cur: list[list]) -> list[list] | None:
        """Assign the roots of ``cur`` to the rows of the aligned neighbours ``refs``:
        conjugate pairs as one unit to a whole row, then the single (real, zero or
        infinite) roots to the free slots; the cost sums over all neighbours, so a
        point agrees with every aligned neighbour, not only with the one it was reached from."""
        items = [r for g in cur for r in g]
        pairs, singles, used = [], [], set()
        for i, r in enumerate(items):
            if i in used:
                continue
            if _is_complex(r):
                j = min(
                    (k for k in range(len(items)) if k not in used and k != i and _is_complex(items[k])),
                    key=lambda k: abs(items[k] - np.conj(r)),
                )
                used |= {i, j}
                pairs.append((r, items[j]))
            else:
                used.add(i)
                singles.append(r)
        nrow = len(refs[0])

        def row_features(g: list) -> np.ndarray:
            return np.array(sorted((_feature(x, Ts) for x in g), key=lambda f: tuple(f)))

        rowf = [[row_features(g) for g in ref] for ref in refs]
        groups: list[list] = [[] for _ in range(nrow)]
        if pairs:
            pf = [row_features(list(pr)) for pr in pairs]
            cost = np.array(
                [[sum(np.linalg.norm(a - rf[k]) for rf in rowf) for k in range(nrow)] for a in pf]
            )
            ri, ci = linear_sum_assignment(cost)
            for i, k in zip(ri, ci):
                groups[k] = list(pairs[i])
        slots = [(k, j) for k in range(nrow) for j in range(2) if not groups[k]]
        if len(slots) != len(singles):
            return None
        if singles:
            F2 = np.array([_feature(r, Ts) for r in singles])
            cost = np.zeros((len(slots), len(singles)))
            for ref in refs:
                F1 = np.array([_feature(ref[k][j], Ts) for k, j in slots])
                cost += np.linalg.norm(F1[:, None, :] - F2[None, :, :], axis=2)
            _, col = linear_sum_assignment(cost)
            for (k, _j), c in zip(slots, col):
                groups[k].append(singles[c])
        return groups if _rebuild(groups) is not None else None

    centre = tuple((k - 1) / 2 for k in shape)
    start = min(roots, key=lambda i: (sum((a - b) ** 2 for a, b in zip(i, centre)), i))

    def neighbours(idx: tuple[int, ...]) -> list[tuple[int, ...]]:
        out = []
        for d in range(len(shape)):
            for step in (-1, 1):
                nb = list(idx)
                nb[d] += step
                if tuple(nb) in roots:
                    out.append(tuple(nb))
        return out

    # breadth-first order from the grid centre; points cut off from it come last
    order, seen, queue = [start], {start}, deque([start])
    while queue:
        for nb in neighbours(queue.popleft()):
            if nb not in seen:
                seen.add(nb)
                order.append(nb)
                queue.append(nb)
    order += sorted(i for i in roots if i not in seen)

    for part in (0, 1):  # numerators, then denominators
        flat = {idx: [r for g in roots[idx][part] for r in g] for idx in roots}
        rows = _track_rows(flat, order, neighbours, Ts)
        grouped: dict[tuple[int, ...], list[list]] = {}
        for idx in order:
            g = [[flat[idx][a], flat[idx][b]] for a, b in rows[idx]]
            if _rebuild(g) is None:  # a pair split across rows here: match it to its neighbours
                refs = [grouped[r] for r in neighbours(idx) if r in grouped]
                g = match(refs, roots[idx][part]) if refs else None
                g = g or roots[idx][part]
            grouped[idx] = g
        for idx, g in grouped.items():
            roots[idx] = (g, roots[idx][1]) if part == 0 else (roots[idx][0], g)
    out = np.full(tuple(shape) + (n, 6), np.nan)
    for idx, (zg, pg) in roots.items():
        s = np.hstack([_rebuild(zg), _rebuild(pg)])
        # rows of unit gain at the reference frequency, the overall gain in row 0
        zi = np.array([1.0, 1.0 / zref, 1.0 / zref**2])
        for r in s:
            m = abs(complex(np.dot(r[:3], zi)) / complex(np.dot(r[3:], zi)))
            if m > 0:
                r[:3] /= m
        s[0, :3] *= float(np.real(target[idx] / value(s)))
        out[idx] = s
    return out


def prefilter_table(
    results: dict[tuple[int, ...], PointResult], loop: str, shape: tuple[int, ...], Ts: float
) -> np.ndarray | None:
    """The ``/<loop>/prefilter_sos`` array of the ok points, or None when no point has a prefilter.

    Every point's prefilter (identity where its design has none) is brought to the
    grid's count and order of sections by :func:`align_sections` (rows scaled at
    DC), then every row is scaled to unit DC gain
    (:func:`~lpv_hinf.implement.discrete.prefilter_sections`), which the table
    requires so that interpolated prefilters keep ``F(1) = 1``.  Failed points are NaN.
    """
    from ..implement.discrete import prefilter_sections

    pfs = {i: getattr(r, f"{loop}_prefilter_sos") for i, r in results.items() if r.ok}
    if not any(v is not None for v in pfs.values()):
        return None
    sections = {i: (_IDENT[None, :].copy() if v is None else np.asarray(v, float)) for i, v in pfs.items()}
    out = align_sections(sections, shape, Ts, ref_frequency=0.0)
    for i in pfs:
        out[i] = prefilter_sections(out[i])
    return out


def _prefilter_zpk_data(
    results: dict[tuple[int, ...], PointResult], loop: str, shape: tuple[int, ...]
) -> dict[str, np.ndarray]:
    """Point data ``<loop>/prefilter_continuous_{gain,zeros,poles}`` (gain 1, no roots where F = 1)."""
    ok = {i: r for i, r in results.items() if r.ok}
    z = {
        i: getattr(r, f"{loop}_prefilter_zpk") or {"gain": 1.0, "zeros": [], "poles": []}
        for i, r in ok.items()
    }
    if not any(getattr(r, f"{loop}_prefilter_zpk") for r in ok.values()):
        return {}
    nz = max(len(v["zeros"]) for v in z.values())
    npl = max(len(v["poles"]) for v in z.values())
    zeros = np.full(shape + (max(nz, 1), 2), np.nan)
    poles = np.full(shape + (max(npl, 1), 2), np.nan)
    gain = np.full(shape, np.nan)
    for i, v in z.items():
        if v["zeros"]:
            zeros[i][: len(v["zeros"])] = v["zeros"]
        if v["poles"]:
            poles[i][: len(v["poles"])] = v["poles"]
        gain[i] = v["gain"]
    return {
        f"{loop}/prefilter_continuous_zeros": zeros,
        f"{loop}/prefilter_continuous_poles": poles,
        f"{loop}/prefilter_continuous_gain": gain,
    }


def coefficient_jumps(sos: np.ndarray, ok: np.ndarray) -> tuple[float, tuple[int, ...] | None, int | None]:
    """Largest relative coefficient change between grid neighbours (both ok).

    Returns (jump, index of the first point of the worst pair, axis).
    """
    worst, where, axis = 0.0, None, None
    shape = ok.shape
    for d in range(len(shape)):
        a = np.take(sos, range(0, shape[d] - 1), axis=d)
        b = np.take(sos, range(1, shape[d]), axis=d)
        both = np.take(ok, range(0, shape[d] - 1), axis=d) & np.take(ok, range(1, shape[d]), axis=d)
        scale = np.maximum(np.max(np.abs(a), axis=-1), np.max(np.abs(b), axis=-1))
        rel = np.max(np.abs(a - b), axis=-1) / np.maximum(scale, 1e-300)
        rel = np.max(rel, axis=-1)
        rel = np.where(both, rel, 0.0)
        if rel.size and rel.max() > worst:
            worst = float(rel.max())
            where = tuple(int(i) for i in np.unravel_index(int(np.argmax(rel)), rel.shape))
            axis = d
    return worst, where, axis


# ---------------------------------------------------------------------------
# table
# ---------------------------------------------------------------------------


def _targets_met(r: PointResult) -> bool:
    """The point's delivered loops (continuous and discrete) meet every target (see
    :func:`point_target_checks`); a result without checks (an old checkpoint) does not."""
    return r.ok and r.failed_checks is not None and not r.failed_checks


def pad_genplants(plants: dict[tuple[int, ...], dict[str, Any]], shape: tuple[int, ...]) -> dict[str, Any]:
    """The ``/<loop>/genplant`` layout of docs/schedule_table.md from per-point plants.

    Every plant is zero-padded to the largest order of the grid; ``order`` holds
    each point's own.  Points without a plant (failed) get zeros and order 0.

    Raises
    ------
    LpvHinfError
        When the points' plants differ in their inputs, outputs or partition.
    """
    ref_idx, ref = next(iter(plants.items()))
    no, ni = np.asarray(ref["D"], float).shape
    part = (int(ref["nmeas"]), int(ref["ncon"]))
    for idx, P in plants.items():
        dims = np.asarray(P["D"], float).shape
        if dims != (no, ni) or (int(P["nmeas"]), int(P["ncon"])) != part:
            raise LpvHinfError(
                f"the generalized plant at {idx} has (outputs, inputs) {dims} and (nmeas, ncon) "
                f"{(P['nmeas'], P['ncon'])}, the one at {ref_idx} {(no, ni)} and {part}"
            )
    n = max(len(P["A"]) for P in plants.values())
    out = {
        "A": np.zeros(shape + (n, n)),
        "B": np.zeros(shape + (n, ni)),
        "C": np.zeros(shape + (no, n)),
        "D": np.zeros(shape + (no, ni)),
        "order": np.zeros(shape, np.int64),
        "nmeas": part[0],
        "ncon": part[1],
    }
    for idx, P in plants.items():
        o = len(P["A"])
        if o:
            out["A"][idx][:o, :o] = np.asarray(P["A"], float)
            out["B"][idx][:o] = np.asarray(P["B"], float)
            out["C"][idx][:, :o] = np.asarray(P["C"], float)
        out["D"][idx] = np.asarray(P["D"], float)
        out["order"][idx] = o
    return out


def build_table(
    grid: GridFile,
    results: dict[tuple[int, ...], PointResult],
    *,
    options: Any = None,
    provenance_extra: dict[str, str] | None = None,
):
    """The gridded schedule table (format version 2, with the points' prefilters) from the point results.

    ``provenance_extra``: more ``/provenance`` attributes (strings), e.g. how the velocity
    feedback was synthesized when it was not by the points themselves."""
    from ..implement.table import ScheduleTable

    shape = grid.shape
    ok = np.zeros(shape, bool)
    reason = np.full(shape, "", dtype=object)
    for idx in np.ndindex(*shape):
        r = results.get(idx)
        if r is None:
            reason[idx] = "not computed"
        elif r.ok:
            ok[idx] = True
        else:
            reason[idx] = r.reason or "failed"
    Ts = grid.sample_time
    okr = [r for r in results.values() if r.ok]

    def crossover(loop: str) -> float | None:
        w = [r.scalars.get(f"{loop}/crossover", math.nan) for r in okr]
        w = [x for x in w if math.isfinite(x)]
        return float(np.median(w)) if w else None

    vel = align_sections(
        {i: np.asarray(r.velocity_sos) for i, r in results.items() if r.ok},
        shape,
        Ts,
        ref_frequency=crossover("velocity"),
    )
    pos = align_sections(
        {i: np.asarray(r.position_sos) for i, r in results.items() if r.ok},
        shape,
        Ts,
        ref_frequency=crossover("position"),
    )
    vpf = prefilter_table(results, "velocity", shape, Ts)
    ppf = prefilter_table(results, "position", shape, Ts)
    keys = sorted({k for r in results.values() if r.ok for k in r.scalars})
    point_data: dict[str, np.ndarray] = {}
    verification: dict[str, np.ndarray] = {}
    for k in keys:
        arr = np.full(shape, np.nan)
        for i, r in results.items():
            if r.ok:
                arr[i] = r.scalars.get(k, np.nan)
        loop, *rest = k.split("/")
        if loop in ("velocity", "position") and len(rest) == 1:
            point_data[k] = arr
        else:
            verification["design_" + k.replace("/", "_")] = arr
    for loop in ("velocity", "position"):
        z = {i: r.velocity_zpk if loop == "velocity" else r.position_zpk for i, r in results.items() if r.ok}
        z = {i: v for i, v in z.items() if v}
        if z:
            nz = max(len(v["zeros"]) for v in z.values())
            npl = max(len(v["poles"]) for v in z.values())
            zeros = np.full(shape + (max(nz, 1), 2), np.nan)
            poles = np.full(shape + (max(npl, 1), 2), np.nan)
            gain = np.full(shape, np.nan)
            for i, v in z.items():
                if v["zeros"]:
                    zeros[i][: len(v["zeros"])] = v["zeros"]
                if v["poles"]:
                    poles[i][: len(v["poles"])] = v["poles"]
                gain[i] = v["gain"]
            # the delivered continuous controller (before Tustin): gain * prod(s - z) / prod(s - p),
            # [re, im] rows padded with NaN; used by verification to re-check gamma
            point_data[f"{loop}/continuous_zeros"] = zeros
            point_data[f"{loop}/continuous_poles"] = poles
            point_data[f"{loop}/continuous_gain"] = gain
        # the continuous prefilter the discrete one came from (verification's continuous loops)
        point_data.update(_prefilter_zpk_data(results, loop, shape))
    plant: dict[str, Any] = {}
    base = grid.axis.as_dict(include_limits=True)
    axis_names = list(grid.axes)
    mesh = np.meshgrid(*[grid.axes[n] for n in axis_names], indexing="ij")
    for k, v in base.items():
        plant[k] = mesh[axis_names.index(k)].astype(float) if k in axis_names else float(v)
    # the targets (analysis.targets, the thresholds of lpv-hinf verify), continuous and discrete
    n_failed = np.full(shape, -1, np.int64)  # -1: not evaluated (failed design, old checkpoint)
    names = np.full(shape, "", dtype=object)
    for i, r in results.items():
        if r.ok and r.failed_checks is not None:
            n_failed[i] = len(r.failed_checks)
            names[i] = " ".join(c["name"] for c in r.failed_checks)
    verification["design_failed_checks"] = n_failed
    verification["design_failed_check_names"] = names.astype(str)
    genplant: dict[str, Any] = {}
    notes: list[str] = []
    for loop in ("velocity", "position"):
        plants = {i: getattr(r, f"{loop}_genplant") for i, r in results.items() if r.ok}
        missing = sorted(i for i, P in plants.items() if P is None)
        plants = {i: P for i, P in plants.items() if P is not None}
        if missing:
            notes.append(
                f"no /{loop}/genplant: point(s) {missing[:3]} have no generalized plant "
                "(checkpoint of an older run); verify cannot re-check gamma"
            )
        elif plants:
            try:
                genplant[loop] = pad_genplants(plants, shape)
            except LpvHinfError as exc:
                notes.append(f"no /{loop}/genplant: {exc}")
    jump, where, d = coefficient_jumps(vel, ok)
    jump_p, where_p, d_p = coefficient_jumps(pos, ok)
    jumps: dict[str, Any] = {"velocity": [jump, where, d], "position": [jump_p, where_p, d_p]}
    for loop, arr in (("velocity", vpf), ("position", ppf)):
        if arr is not None:
            jumps[f"{loop}_prefilter"] = list(coefficient_jumps(arr, ok))
    provenance = {
        "created_by": f"lpv_hinf {__version__}",
        "solver": grid.solver,
        "weights": grid.weights,
        "specs": json_text(
            grid.specs.as_dict() if grid.specs else "derived from each point's axis (docs/specs.md)"
        ),
        "grid_file": grid.source_text,
        "options": json_text(dataclasses.asdict(options) if options is not None else {}),
        "max_coefficient_jump": json_text(jumps),
    }
    for k, v in (provenance_extra or {}).items():
        if k in provenance:
            raise LpvHinfError(f"build_table: provenance key {k!r} is set by the table itself")
        provenance[k] = str(v)
    status = (~ok).astype(np.int8)
    return ScheduleTable.gridded(
        sample_time=grid.sample_time,
        parameter_names=tuple(axis_names),
        axes={n: np.asarray(grid.axes[n], float) for n in axis_names},
        plant=plant,
        velocity_sos=vel,
        position_sos=pos,
        status=status,
        status_reason=np.asarray(reason, dtype=str),
        point_data=point_data,
        verification=verification,
        verification_attrs={"source": "design-time metrics; run 'lpv-hinf verify' for the checks"},
        provenance=provenance,
        genplant=genplant,
        velocity_prefilter_sos=vpf,
        position_prefilter_sos=ppf,
    ), {"velocity_jump": (jump, where, d), "position_jump": (jump_p, where_p, d_p), "notes": notes}


def _point_label(grid: GridFile, index: tuple[int, ...]) -> Any:
    from ..analysis.targets import Point

    names = list(grid.axes)
    return Point("grid", tuple(index), {n: float(grid.axes[n][i]) for n, i in zip(names, index)})


def target_report(grid: GridFile, ok: list[PointResult], *, max_lines: int = 20) -> tuple[list[str], list]:
    """Lines saying which points miss which targets, and the list of those points.

    The failed checks are printed as ``lpv-hinf verify`` prints them
    (``FAIL grid/velocity/zeta_min at grid (i, j) (...): value (limit ...)``).
    """
    from ..analysis.targets import describe_check

    below = [r for r in ok if not _targets_met(r)]
    n_checks = max((r.n_checks for r in ok), default=0)
    lines = [
        f"points meeting every target (continuous and discrete loops, {n_checks} checks each, the "
        f"thresholds of 'lpv-hinf verify'): {len(ok) - len(below)} of {len(ok)} designed"
    ]
    count: dict[str, int] = {}
    for r in below:
        for c in r.failed_checks or []:
            count[c["name"]] = count.get(c["name"], 0) + 1
    if count:
        lines.append("failed checks: " + ", ".join(f"{k} ({v})" for k, v in sorted(count.items())))
    shown = 0
    for r in sorted(below, key=lambda r: r.index):
        if r.failed_checks is None:
            lines.append(
                f"  FAIL targets at {_point_label(grid, r.index).label()}: not evaluated "
                "(checkpoint of an older run; run without --resume)"
            )
            shown += 1
        for c in r.failed_checks or []:
            if shown >= max_lines:
                break
            where = _point_label(grid, r.index).label()
            text = describe_check(c["name"], where, c["value"], c["limit"], c["relation"], c.get("note", ""))
            lines.append(f"  FAIL {text}")
            shown += 1
    total = sum(len(r.failed_checks or [1]) for r in below)
    if total > shown:
        lines.append(f"  ... and {total - shown} more failed checks (the table's /verification/design_*)")
    return lines, below


def grid_crossover_warnings(grid: GridFile, ok: list[PointResult]) -> list[str]:
    """One warning line per loop whose crossover is above a fifth of the Nyquist frequency somewhere."""
    from ..analysis.targets import CROSSOVER_NYQUIST_FRACTION, crossover_warning

    out = []
    lim = CROSSOVER_NYQUIST_FRACTION * math.pi / grid.sample_time
    for loop in ("velocity", "position"):
        wc = [(r.scalars.get(f"{loop}/crossover", math.nan), r.index) for r in ok]
        high = [(w, i) for w, i in wc if math.isfinite(w) and w > lim]
        if high:
            w, i = max(high)
            where = f" (the largest, at {i}; {len(high)} of {len(ok)} points above the limit)"
            out.append(crossover_warning(loop, w, grid.sample_time, where=where))
    return out
