"""HDF5 schedule table, format versions 1 and 2: data model, atomic writer, validating loader.

The table is the only thing that travels from the design (``lpv-hinf schedule``) to
the runtime scheduler and to verification, which reads the table back and never the
in-memory objects.  The schema is the contract documented in ``docs/schedule_table.md``;
this module writes format version 2 and reads versions 1 and 2; in short::

    /                     attrs: format, format_version, sample_time, method,
                                 parameter_names, created_by, other provenance strings
    /axes/<name>          1-D strictly increasing float64, one per scheduling axis
    /plant/<name>         every physical parameter, scalar or grid-shaped float64
    /velocity/sos         gridded: grid_shape + (n_sections, 6), scipy sos layout
    /position/sos
    /velocity/prefilter_sos   v2, gridded: the reference prefilter F, same layout as sos
    /position/prefilter_sos     (identity sections [1 0 0 1 0 0] where a loop has none)
    /velocity/ss/{A,B,C,D}  polytopic: (2,)*n_axes + matrix shape; attr vertex_coordinates
    /position/ss/{A,B,C,D}
    /velocity/prefilter_ss/{A,B,C,D}   v2, polytopic: F at the vertices, like ss
    /position/prefilter_ss/{A,B,C,D}
    /velocity/genplant/{A,B,C,D,order}   optional: the generalized plant of the
    /position/genplant/{A,B,C,D,order}     synthesis per point (zero-padded); attrs nmeas, ncon
    /velocity/<name>, /position/<name>   extra per-point arrays ("point data")
    /status               grid-shaped int8, 0 ok / 1 failed
    /status_reason        grid-shaped UTF-8 strings, "" when ok
    /verification/<name>  per-point verification results; scalar attrs (thresholds)

Only h5py is used: nothing is pickled or evaluated, and the reader touches only the
documented groups, datasets and attributes (anything else in a file is ignored).
Every violation raises :class:`~lpv_hinf.errors.TableFormatError` whose message names
the dataset or attribute (and the grid point / section) that is wrong.

Examples
--------
>>> import numpy as np
>>> from lpv_hinf.implement.table import ScheduleTable, write_table, read_table
>>> t = ScheduleTable.gridded(
...     sample_time=5e-4, parameter_names=("link_inertia",),
...     axes={"link_inertia": np.array([1000.0, 2000.0])},
...     plant={...},                      # the 8 physical parameters
...     velocity_sos=np.tile([1.0, 0, 0, 1, -0.5, 0], (2, 1, 1)),
...     position_sos=np.tile([2.0, 0, 0, 1, 0, 0], (2, 1, 1)))  # doctest: +SKIP
>>> write_table("table.h5", t); read_table("table.h5").method  # doctest: +SKIP
'gridded'
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import h5py
import numpy as np

from .. import __version__
from ..errors import TableFormatError
from ..model.axis import _POSITIVE, PHYSICAL_NAMES

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "READ_VERSIONS",
    "METHODS",
    "LOOPS",
    "OPTIONAL_PLANT_NAMES",
    "ScheduleTable",
    "grid_shape",
    "identity_prefilter_sos",
    "identity_prefilter_ss",
    "validate_table",
    "write_table",
    "read_table",
]

#: Value of the root attribute ``format``.
FORMAT = "lpv-hinf-schedule"
#: The ``format_version`` this module writes.
FORMAT_VERSION = 2
#: The ``format_version`` values this module reads (version 2 adds the reference prefilters).
READ_VERSIONS: tuple[int, ...] = (1, 2)
#: Values of the root attribute ``method``.
METHODS: tuple[str, ...] = ("gridded", "polytopic")
#: Controller loops (top-level groups).
LOOPS: tuple[str, ...] = ("velocity", "position")
#: Plant parameters that may be present besides :data:`PHYSICAL_NAMES`.
OPTIONAL_PLANT_NAMES: tuple[str, ...] = ("current_limit",)

_SS_KEYS = ("A", "B", "C", "D")
_GENPLANT_KEYS = ("A", "B", "C", "D", "order")
_RESERVED_ROOT = ("format", "format_version", "sample_time", "method", "parameter_names")
_RESERVED_LOOP_NAMES = ("sos", "ss", "genplant", "prefilter_sos", "prefilter_ss")
_STRICTLY_POSITIVE = set(_POSITIVE) | {"current_limit"}
# a0 of every section must be 1; allow for the last bit of a computed normalisation.
_A0_TOL = 1e-12
_INTEGRATOR_TOL = 1e-9
# every prefilter section has unit DC gain: |sum(b) - sum(a)| <= tol * sum(|coefficients|)
_PREFILTER_DC_TOL = 1e-9
# Plant values on a scheduling axis must equal the axis values (same numbers copied).
_AXIS_RTOL = 1e-12
_IDENTITY_SECTION = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)


def identity_prefilter_sos(shape: tuple[int, ...], n_sections: int = 1) -> np.ndarray:
    """``F = 1`` at every point: identity sections ``[1, 0, 0, 1, 0, 0]``, ``shape + (n_sections, 6)``."""
    return np.broadcast_to(np.array(_IDENTITY_SECTION), tuple(shape) + (int(n_sections), 6)).copy()


def identity_prefilter_ss(n_axes: int) -> dict[str, np.ndarray]:
    """``F = 1`` at every vertex: a static gain (no state, ``D = 1``), vertex shape ``(2,) * n_axes``."""
    lead = (2,) * int(n_axes)
    return {
        "A": np.zeros(lead + (0, 0)),
        "B": np.zeros(lead + (0, 1)),
        "C": np.zeros(lead + (1, 0)),
        "D": np.ones(lead + (1, 1)),
    }


def _default_provenance() -> dict[str, str]:
    return {"created_by": f"lpv_hinf {__version__}"}


@dataclass(eq=False)
class ScheduleTable:
    """In-memory image of a schedule table (format version 2).

    See ``docs/schedule_table.md`` for the meaning of every field; the field names
    follow the HDF5 layout.  Use :meth:`gridded` / :meth:`polytopic` for a
    constructor with defaults, :func:`validate_table` to check an instance.

    Attributes
    ----------
    sample_time : float
        Controller sample time [s], finite and > 0.
    method : str
        ``"gridded"`` (one SOS controller per grid point) or ``"polytopic"``
        (vertex state-space controllers).
    parameter_names : tuple of str
        Scheduling axes in order (physical parameter names); axis ``k`` of every
        grid-shaped array runs along ``parameter_names[k]``.
    axes : dict of str to ndarray
        ``{name: 1-D strictly increasing float64}`` for every scheduling axis.
    plant : dict of str to float or ndarray
        Every physical parameter (:data:`PHYSICAL_NAMES`, plus optional
        ``current_limit``), a scalar when fixed or an array of the grid shape.
    velocity_sos, position_sos : ndarray or None
        Gridded: ``grid_shape + (n_sections, 6)`` discrete SOS (scipy layout
        ``b0 b1 b2 1 a1 a2``, gain in the first section).  Optional for polytopic.
    velocity_ss, position_ss : dict or None
        Polytopic: ``{"A", "B", "C", "D"}`` discrete vertex matrices, each with a
        leading shape ``(2,) * n_axes`` (index 0 = ``axes[k][0]``, 1 = ``axes[k][-1]``).
    vertex_coordinates : str or None
        Polytopic: how the vertices are combined, e.g.
        ``"multilinear in (1/link_inertia, stiffness)"``.
    point_data : dict of str to ndarray
        Extra per-point arrays keyed ``"velocity/<name>"`` or ``"position/<name>"``
        (e.g. ``"velocity/gamma"``), leading shape = grid shape.
    status : ndarray
        Grid-shaped int8, 0 = ok, 1 = failed.
    status_reason : ndarray
        Grid-shaped str, why a point failed (``""`` when ok).
    verification : dict of str to ndarray
        ``/verification/<name>`` per-point arrays (leading shape = grid shape).
    verification_attrs : dict of str to scalar
        Scalar attributes of ``/verification`` (thresholds, ...).
    provenance : dict of str to str
        String root attributes; ``created_by`` is required.
    genplant : dict of str to dict
        Optional, per loop (``"velocity"``, ``"position"``): the continuous
        generalized plant the controller was synthesized for, ``{"A", "B", "C",
        "D", "order", "nmeas", "ncon"}``.  ``A``: ``grid_shape + (n, n)``, ``B``:
        ``grid_shape + (n, nw + ncon)``, ``C``: ``grid_shape + (nz + nmeas, n)``,
        ``D``: ``grid_shape + (nz + nmeas, nw + ncon)``, zero-padded to the largest
        order ``n`` of the grid; ``order``: grid-shaped int, the point's own
        order (its plant is ``A[i][:o, :o], B[i][:o], C[i][:, :o], D[i]``);
        ``nmeas``, ``ncon``: the measurements and controls (last outputs and
        inputs).  What verification needs to re-check gamma without the design code.
    velocity_prefilter_sos, position_prefilter_sos : ndarray or None
        Gridded: the reference prefilter ``F`` of the loop (``u = C (F r - y)``),
        ``grid_shape + (n_sections, 6)`` in the layout of ``velocity_sos``; every
        section stable with unit DC gain (so that interpolated prefilters keep
        ``F(1) = 1``).  ``None`` means ``F = 1`` (written as one identity section).
    velocity_prefilter_ss, position_prefilter_ss : dict or None
        Polytopic: ``F`` at the vertices, ``{"A", "B", "C", "D"}`` with the
        layout of ``velocity_ss`` (combined with the same vertex weights); each
        vertex stable with DC gain 1.  ``None`` means ``F = 1``.
    """

    sample_time: float
    method: str
    parameter_names: tuple[str, ...]
    axes: dict[str, np.ndarray]
    plant: dict[str, float | np.ndarray]
    velocity_sos: np.ndarray | None
    position_sos: np.ndarray | None
    velocity_ss: dict[str, np.ndarray] | None
    position_ss: dict[str, np.ndarray] | None
    vertex_coordinates: str | None
    point_data: dict[str, np.ndarray]
    status: np.ndarray
    status_reason: np.ndarray
    verification: dict[str, np.ndarray] = field(default_factory=dict)
    verification_attrs: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, str] = field(default_factory=_default_provenance)
    genplant: dict[str, dict[str, Any]] = field(default_factory=dict)
    velocity_prefilter_sos: np.ndarray | None = None
    position_prefilter_sos: np.ndarray | None = None
    velocity_prefilter_ss: dict[str, np.ndarray] | None = None
    position_prefilter_ss: dict[str, np.ndarray] | None = None

    @classmethod
    def gridded(
        cls,
        *,
        sample_time: float,
        parameter_names: tuple[str, ...],
        axes: Mapping[str, Any],
        plant: Mapping[str, Any],
        velocity_sos: Any,
        position_sos: Any,
        status: Any = None,
        status_reason: Any = None,
        point_data: Mapping[str, Any] | None = None,
        verification: Mapping[str, Any] | None = None,
        verification_attrs: Mapping[str, Any] | None = None,
        provenance: Mapping[str, str] | None = None,
        genplant: Mapping[str, Mapping[str, Any]] | None = None,
        velocity_prefilter_sos: Any = None,
        position_prefilter_sos: Any = None,
    ) -> ScheduleTable:
        """A gridded table; ``status=None`` means every point ok.

        ``provenance`` defaults to ``{"created_by": "lpv_hinf <version>"}``; a
        given mapping without ``created_by`` gets that default added.  A
        prefilter left at ``None`` becomes one identity section at every point
        (``F = 1``).
        """
        return cls._build(
            "gridded",
            sample_time,
            parameter_names,
            axes,
            plant,
            velocity_sos,
            position_sos,
            None,
            None,
            None,
            status,
            status_reason,
            point_data,
            verification,
            verification_attrs,
            provenance,
            genplant,
            prefilters=(velocity_prefilter_sos, position_prefilter_sos),
        )

    @classmethod
    def polytopic(
        cls,
        *,
        sample_time: float,
        parameter_names: tuple[str, ...],
        axes: Mapping[str, Any],
        plant: Mapping[str, Any],
        velocity_ss: Mapping[str, Any],
        position_ss: Mapping[str, Any],
        vertex_coordinates: str,
        velocity_sos: Any = None,
        position_sos: Any = None,
        status: Any = None,
        status_reason: Any = None,
        point_data: Mapping[str, Any] | None = None,
        verification: Mapping[str, Any] | None = None,
        verification_attrs: Mapping[str, Any] | None = None,
        provenance: Mapping[str, str] | None = None,
        genplant: Mapping[str, Mapping[str, Any]] | None = None,
        velocity_prefilter_ss: Mapping[str, Any] | None = None,
        position_prefilter_ss: Mapping[str, Any] | None = None,
    ) -> ScheduleTable:
        """A polytopic table; ``status=None`` means every point ok; a prefilter
        left at ``None`` becomes the static gain 1 at every vertex."""
        return cls._build(
            "polytopic",
            sample_time,
            parameter_names,
            axes,
            plant,
            velocity_sos,
            position_sos,
            velocity_ss,
            position_ss,
            vertex_coordinates,
            status,
            status_reason,
            point_data,
            verification,
            verification_attrs,
            provenance,
            genplant,
            prefilters=(velocity_prefilter_ss, position_prefilter_ss),
        )

    @classmethod
    def _build(
        cls,
        method,
        sample_time,
        parameter_names,
        axes,
        plant,
        vsos,
        psos,
        vss,
        pss,
        vc,
        status,
        status_reason,
        point_data,
        verification,
        verification_attrs,
        provenance,
        genplant=None,
        prefilters=(None, None),
    ) -> ScheduleTable:
        names = tuple(parameter_names)
        axes = {k: np.asarray(v, dtype=np.float64) for k, v in axes.items()}
        shape = tuple(axes[n].size if n in axes else 0 for n in names)
        if status is None:
            status = np.zeros(shape, dtype=np.int8)
        if status_reason is None:
            status_reason = np.full(shape, "", dtype=object).astype(str)
        prov = _default_provenance()
        prov.update(provenance or {})
        pf_sos: list[np.ndarray | None] = [None, None]
        pf_ss: list[dict[str, np.ndarray] | None] = [None, None]
        for k, pf in enumerate(prefilters):
            if method == "gridded":
                pf_sos[k] = identity_prefilter_sos(shape) if pf is None else np.asarray(pf, dtype=np.float64)
            elif pf is None:
                pf_ss[k] = identity_prefilter_ss(len(names))
            else:
                pf_ss[k] = {key: np.asarray(v) for key, v in pf.items()}
        return cls(
            sample_time=sample_time,
            method=method,
            parameter_names=names,
            axes=axes,
            plant=dict(plant),
            velocity_sos=None if vsos is None else np.asarray(vsos, dtype=np.float64),
            position_sos=None if psos is None else np.asarray(psos, dtype=np.float64),
            velocity_ss=None if vss is None else {k: np.asarray(v) for k, v in vss.items()},
            position_ss=None if pss is None else {k: np.asarray(v) for k, v in pss.items()},
            vertex_coordinates=vc,
            point_data=dict(point_data or {}),
            status=np.asarray(status),
            status_reason=np.asarray(status_reason),
            verification=dict(verification or {}),
            verification_attrs=dict(verification_attrs or {}),
            provenance=prov,
            genplant={k: dict(v) for k, v in (genplant or {}).items()},
            velocity_prefilter_sos=pf_sos[0],
            position_prefilter_sos=pf_sos[1],
            velocity_prefilter_ss=pf_ss[0],
            position_prefilter_ss=pf_ss[1],
        )


def grid_shape(table: ScheduleTable) -> tuple[int, ...]:
    """Shape of the grid: the length of each axis, in ``parameter_names`` order."""
    return tuple(int(np.asarray(table.axes[n]).size) for n in table.parameter_names)


# --------------------------------------------------------------------------- checks


def _fail(message: str) -> None:
    raise TableFormatError(message)


def _idx(path: str, index: tuple[int, ...]) -> str:
    return f"{path}[{', '.join(str(int(i)) for i in index)}]"


def _more(count: int) -> str:
    return f" (and {count - 1} more point{'s' if count > 2 else ''})" if count > 1 else ""


def _is_real_scalar(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _real_array(value: Any, where: str) -> np.ndarray:
    """``value`` as float64, rejecting non-numeric, boolean and complex data."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        _fail(f"{where} has dtype {arr.dtype}, expected real floating point (float64)")
    return arr.astype(np.float64, copy=False)


def _is_str_array(arr: np.ndarray) -> bool:
    if arr.dtype.kind == "U":
        return True
    return arr.dtype.kind == "O" and all(isinstance(x, str) for x in arr.flat)


def _check_name(name: Any, where: str) -> None:
    if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
        _fail(f"{where}: invalid name {name!r} (a non-empty string without '/')")


def _check_header(table: ScheduleTable) -> None:
    st = table.sample_time
    if not _is_real_scalar(st) or not math.isfinite(float(st)) or float(st) <= 0.0:
        got = float(st) if _is_real_scalar(st) else st
        _fail(f"root attribute sample_time must be a finite number > 0 [s], got {got!r}")
    if table.method not in METHODS:
        _fail(f"root attribute method is {table.method!r}, expected 'gridded' or 'polytopic'")
    names = table.parameter_names
    if isinstance(names, str) or not isinstance(names, (tuple, list)):
        _fail(f"root attribute parameter_names must be a sequence of names, got {names!r}")
    if len(names) == 0:
        _fail("root attribute parameter_names is empty (a table needs at least one scheduling axis)")
    for n in names:
        if n not in PHYSICAL_NAMES:
            _fail(
                f"root attribute parameter_names: {n!r} is not a physical parameter name "
                f"(known: {', '.join(PHYSICAL_NAMES)})"
            )
    dup = sorted({n for n in names if list(names).count(n) > 1})
    if dup:
        _fail(f"root attribute parameter_names: {dup[0]!r} appears more than once")
    prov = table.provenance
    if not isinstance(prov, Mapping):
        _fail(f"provenance must be a mapping of strings, got {type(prov).__name__}")
    for k, v in prov.items():
        if not isinstance(k, str) or not k:
            _fail(f"provenance: invalid root attribute name {k!r}")
        if k in _RESERVED_ROOT:
            _fail(f"provenance: root attribute {k!r} is reserved for the format itself")
        if not isinstance(v, str):
            _fail(f"root attribute {k} must be a string, got {type(v).__name__}")
    if not prov.get("created_by"):
        _fail("root attribute created_by missing or empty (package and version, e.g. 'lpv_hinf 0.1.0')")


def _check_axes(table: ScheduleTable) -> tuple[int, ...]:
    axes = table.axes
    if not isinstance(axes, Mapping):
        _fail(f"axes must be a mapping {{name: 1-D array}}, got {type(axes).__name__}")
    for n in table.parameter_names:
        if n not in axes:
            _fail(f"/axes/{n} missing (one dataset per name in parameter_names)")
    for n in axes:
        if n not in table.parameter_names:
            _fail(f"/axes/{n} is not a scheduling axis (parameter_names = {tuple(table.parameter_names)})")
    shape = []
    for n in table.parameter_names:
        where = f"/axes/{n}"
        a = _real_array(axes[n], where)
        if a.ndim != 1:
            _fail(f"{where} has shape {a.shape}, expected 1-D")
        minimum = 2 if table.method == "polytopic" else 1
        if a.size < minimum:
            _fail(
                f"{where} has {a.size} value(s), expected at least {minimum}"
                + (" (the vertices are its first and last values)" if minimum == 2 else "")
            )
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            _fail(f"{where}[{bad[0]}] is not finite ({float(a[bad[0]])!r})")
        step = np.flatnonzero(np.diff(a) <= 0.0)
        if step.size:
            i = int(step[0])
            _fail(
                f"{where} is not strictly increasing "
                f"(element {i + 1} = {float(a[i + 1])!r} <= element {i} = {float(a[i])!r})"
            )
        shape.append(a.size)
    return tuple(shape)


def _check_plant(table: ScheduleTable, shape: tuple[int, ...]) -> None:
    plant = table.plant
    if not isinstance(plant, Mapping):
        _fail(f"plant must be a mapping {{name: value}}, got {type(plant).__name__}")
    for n in PHYSICAL_NAMES:
        if n not in plant:
            _fail(
                f"/plant/{n} missing: every physical parameter is required "
                "(a scalar when fixed, an array of the grid shape when it varies)"
            )
    known = PHYSICAL_NAMES + OPTIONAL_PLANT_NAMES
    for n in plant:
        if n not in known:
            _fail(f"/plant/{n}: unknown plant parameter (known: {', '.join(known)})")
    for n in known:
        if n not in plant:
            continue
        where = f"/plant/{n}"
        v = _real_array(plant[n], where)
        if v.shape not in ((), shape):
            _fail(f"{where} has shape {v.shape}, expected () (fixed) or the grid shape {shape}")
        bad = ~np.isfinite(v)
        if bad.any():
            i = np.argwhere(bad)[0] if v.ndim else ()
            _fail(f"{_idx(where, tuple(i)) if v.ndim else where} is not finite ({float(v[tuple(i)])!r})")
        strict = n in _STRICTLY_POSITIVE
        bad = v <= 0.0 if strict else v < 0.0
        if bad.any():
            i = tuple(np.argwhere(bad)[0]) if v.ndim else ()
            _fail(
                f"{_idx(where, i) if v.ndim else where} must be {'> 0' if strict else '>= 0'}, "
                f"got {float(v[i])!r}"
            )
        if n in table.parameter_names:
            k = table.parameter_names.index(n)
            ax = np.asarray(table.axes[n], dtype=np.float64)
            expected = np.broadcast_to(ax.reshape([-1 if j == k else 1 for j in range(len(shape))]), shape)
            got = np.broadcast_to(v, shape)
            bad = ~np.isclose(got, expected, rtol=_AXIS_RTOL, atol=0.0)
            if bad.any():
                i = tuple(np.argwhere(bad)[0])
                _fail(
                    f"{_idx(where, i)} = {float(got[i])!r} differs from /axes/{n}[{i[k]}] = "
                    f"{float(ax[i[k]])!r} (a scheduling parameter must hold its axis value at every point)"
                )


def _status_values(status: np.ndarray, where: str = "/status") -> None:
    bad = (status != 0) & (status != 1)
    if bad.any():
        i = tuple(np.argwhere(bad)[0])
        _fail(f"{_idx(where, i)} = {int(status[i])}, expected 0 (ok) or 1 (failed)")


def _check_status(table: ScheduleTable, shape: tuple[int, ...]) -> np.ndarray:
    status = np.asarray(table.status)
    if status.dtype.kind not in "iu":
        _fail(f"/status has dtype {status.dtype}, expected int8 (0 ok, 1 failed)")
    if status.shape != shape:
        _fail(f"/status has shape {status.shape}, expected the grid shape {shape}")
    _status_values(status)
    reason = np.asarray(table.status_reason)
    if not _is_str_array(reason):
        _fail(f"/status_reason has dtype {reason.dtype}, expected strings")
    if reason.shape != shape:
        _fail(f"/status_reason has shape {reason.shape}, expected the grid shape {shape}")
    bad = (status == 1) & (np.char.str_len(reason.astype(str)) == 0)
    if bad.any():
        i = tuple(np.argwhere(bad)[0])
        _fail(
            f"{_idx('/status_reason', i)} is empty but {_idx('/status', i)} = 1 (a failed point must say why)"
        )
    return status


def _check_sos(
    where: str, value: Any, shape: tuple[int, ...], status: np.ndarray, *, prefilter: bool = False
) -> None:
    """Layout, finiteness, ``a0 = 1`` and stability of a grid of sections.

    ``prefilter``: a reference prefilter, strictly stable (no integrator) with
    unit DC gain in every section.
    """
    sos = _real_array(value, where)
    n = len(shape)
    if sos.ndim != n + 2 or sos.shape[:n] != shape or sos.shape[-1] != 6 or sos.shape[-2] < 1:
        _fail(f"{where} has shape {sos.shape}, expected grid shape {shape} + (n, 6)")
    ok = status == 0
    finite = np.isfinite(sos)
    bad = ok & ~finite.all(axis=(-2, -1))
    if bad.any():
        i = tuple(np.argwhere(bad)[0])
        what = "NaN" if np.isnan(sos[i]).any() else "inf"
        _fail(f"{_idx(where, i)} contains {what}{_more(int(bad.sum()))}")
    a0, a1, a2 = sos[..., 3], sos[..., 4], sos[..., 5]
    bad = ok[..., None] & (np.abs(a0 - 1.0) > _A0_TOL)
    if bad.any():
        *i, s = np.argwhere(bad)[0]
        i = tuple(i)
        _fail(
            f"{_idx(where, i)} section {s} has a0 != 1 (a0 = {float(a0[i + (s,)])!r}; "
            f"scipy sos layout b0 b1 b2 a0 a1 a2 with a0 = 1){_more(int(bad.any(axis=-1).sum()))}"
        )
    with np.errstate(invalid="ignore"):
        unstable = (np.abs(a2) >= 1.0) | (np.abs(a1) >= 1.0 + a2)
        # integral action: one pole exactly at z = 1 (1 + a1 + a2 = 0), the other
        # one (= a2, the product of the two) strictly inside the unit circle
        integrator = (np.abs(1.0 + a1 + a2) <= _INTEGRATOR_TOL) & (np.abs(a2) < 1.0)
    if prefilter:
        integrator = np.zeros_like(integrator)
    bad = ok[..., None] & unstable & ~integrator
    if bad.any():
        *i, s = np.argwhere(bad)[0]
        i = tuple(i)
        _fail(
            f"{_idx(where, i)} section {s} is unstable (poles outside the unit circle, or on it other "
            f"than one integrator pole at z = 1: |a2| >= 1 or |a1| >= 1 + a2; "
            f"a1 = {float(a1[i + (s,)])!r}, a2 = {float(a2[i + (s,)])!r})"
            f"{_more(int(bad.any(axis=-1).sum()))}"
        )
    if prefilter:
        with np.errstate(invalid="ignore"):
            dc = np.abs(sos[..., :3].sum(axis=-1) - sos[..., 3:].sum(axis=-1))
            bad = ok[..., None] & ~(dc <= _PREFILTER_DC_TOL * np.abs(sos).sum(axis=-1))
        if bad.any():
            *i, s = np.argwhere(bad)[0]
            i = tuple(i)
            row = sos[i + (s,)]
            _fail(
                f"{_idx(where, i)} section {s} has DC gain {float(row[:3].sum() / row[3:].sum())!r}, "
                "expected 1 (every prefilter section has unit DC gain, so that F(1) = 1 "
                f"survives interpolation){_more(int(bad.any(axis=-1).sum()))}"
            )


def _check_prefilter_ss(where: str, ss: Mapping[str, Any], n_axes: int) -> None:
    """Vertex prefilters: single input and output, every vertex stable with DC gain 1."""
    mats = {k: np.asarray(ss[k], dtype=np.float64) for k in _SS_KEYS}
    nx = mats["A"].shape[-1]
    if mats["B"].shape[-1] != 1 or mats["C"].shape[-2] != 1:
        _fail(
            f"{where}: a prefilter has one input and one output, got B {mats['B'].shape}, C {mats['C'].shape}"
        )
    for idx in np.ndindex(*((2,) * n_axes)):
        A, B, C, D = (mats[k][idx] for k in _SS_KEYS)
        if nx:
            rho = float(np.max(np.abs(np.linalg.eigvals(A))))
            if not rho < 1.0:
                _fail(f"{_idx(where + '/A', idx)} is not stable (spectral radius {rho!r}; F must be stable)")
            dc = float((C @ np.linalg.solve(np.eye(nx) - A, B) + D)[0, 0])
        else:
            dc = float(D[0, 0])
        if not abs(dc - 1.0) <= 1e-8:
            _fail(f"{_idx(where, idx)} has DC gain {dc!r}, expected 1 (F(1) = 1)")


def _check_ss(where: str, ss: Any, n_axes: int) -> None:
    if not isinstance(ss, Mapping):
        _fail(f"{where} must be a mapping {{'A','B','C','D': array}}, got {type(ss).__name__}")
    for k in _SS_KEYS:
        if k not in ss:
            _fail(f"{where}/{k} missing")
    for k in ss:
        if k not in _SS_KEYS:
            _fail(f"{where}/{k}: unknown matrix (expected A, B, C, D)")
    lead = (2,) * n_axes
    mats = {}
    trail = {"A": "(nx, nx)", "B": "(nx, nu)", "C": "(ny, nx)", "D": "(ny, nu)"}
    for k in _SS_KEYS:
        m = _real_array(ss[k], f"{where}/{k}")
        if m.ndim != n_axes + 2 or m.shape[:n_axes] != lead:
            _fail(f"{where}/{k} has shape {m.shape}, expected vertex shape {lead} + {trail[k]}")
        mats[k] = m
    nx = mats["A"].shape[-1]
    nu = mats["B"].shape[-1]
    ny = mats["C"].shape[-2]
    expected = {"A": (nx, nx), "B": (nx, nu), "C": (ny, nx), "D": (ny, nu)}
    for k in _SS_KEYS:
        if mats[k].shape[-2:] != expected[k]:
            _fail(
                f"{where}/{k} has shape {mats[k].shape}, expected vertex shape {lead} + {expected[k]} "
                f"{trail[k]} (nx = {nx} from A, nu = {nu} from B, ny = {ny} from C)"
            )
    for k in _SS_KEYS:
        m = mats[k]
        if m.size and not np.isfinite(m).all():
            bad = ~np.isfinite(m).all(axis=(-2, -1))
            i = tuple(np.argwhere(bad)[0])
            what = "NaN" if np.isnan(m[i]).any() else "inf"
            _fail(f"{_idx(f'{where}/{k}', i)} contains {what} (vertex controllers must be finite)")


def _check_controllers(table: ScheduleTable, shape: tuple[int, ...], status: np.ndarray) -> None:
    n = len(shape)
    if table.method == "gridded":
        for loop in LOOPS:
            if getattr(table, f"{loop}_ss") is not None:
                _fail(f"/{loop}/ss given but method is 'gridded' (vertex controllers are polytopic)")
            if getattr(table, f"{loop}_sos") is None:
                _fail(f"/{loop}/sos missing (required for method 'gridded')")
        if table.vertex_coordinates is not None:
            _fail("vertex_coordinates given but method is 'gridded'")
    else:
        for loop in LOOPS:
            if getattr(table, f"{loop}_ss") is None:
                _fail(f"/{loop}/ss missing (required for method 'polytopic')")
        vc = table.vertex_coordinates
        if not isinstance(vc, str) or not vc.strip():
            _fail(
                "/velocity/ss attribute vertex_coordinates missing or empty (required for method "
                "'polytopic', e.g. 'multilinear in (1/link_inertia, stiffness)')"
            )
        for loop in LOOPS:
            _check_ss(f"/{loop}/ss", getattr(table, f"{loop}_ss"), n)
    for loop in LOOPS:
        sos = getattr(table, f"{loop}_sos")
        if sos is not None:
            _check_sos(f"/{loop}/sos", sos, shape, status)
    for loop in LOOPS:
        pf_sos = getattr(table, f"{loop}_prefilter_sos")
        pf_ss = getattr(table, f"{loop}_prefilter_ss")
        if table.method == "gridded":
            if pf_ss is not None:
                _fail(f"/{loop}/prefilter_ss given but method is 'gridded' (use /{loop}/prefilter_sos)")
            if pf_sos is not None:
                _check_sos(f"/{loop}/prefilter_sos", pf_sos, shape, status, prefilter=True)
        else:
            if pf_sos is not None:
                _fail(
                    f"/{loop}/prefilter_sos given but method is 'polytopic' "
                    f"(a polytopic table carries its prefilters at the vertices, /{loop}/prefilter_ss)"
                )
            if pf_ss is not None:
                _check_ss(f"/{loop}/prefilter_ss", pf_ss, n)
                _check_prefilter_ss(f"/{loop}/prefilter_ss", pf_ss, n)


def _is_int_scalar(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _check_genplant(table: ScheduleTable, shape: tuple[int, ...], status: np.ndarray) -> None:
    gp_all = table.genplant
    if not isinstance(gp_all, Mapping):
        _fail(f"genplant must be a mapping {{loop: {{...}}}}, got {type(gp_all).__name__}")
    nd = len(shape)
    ok = status == 0
    for loop, gp in gp_all.items():
        where = f"/{loop}/genplant"
        if loop not in LOOPS:
            _fail(f"genplant: unknown loop {loop!r} (expected 'velocity' or 'position')")
        if not isinstance(gp, Mapping):
            _fail(f"{where} must be a mapping of A, B, C, D, order, nmeas, ncon")
        for k in _GENPLANT_KEYS + ("nmeas", "ncon"):
            if k not in gp:
                _fail(f"{where}/{k} missing" if k in _GENPLANT_KEYS else f"{where} attribute {k} missing")
        for k in gp:
            if k not in _GENPLANT_KEYS + ("nmeas", "ncon"):
                _fail(f"{where}/{k}: unknown entry (expected A, B, C, D, order, nmeas, ncon)")
        m = {k: _real_array(gp[k], f"{where}/{k}") for k in _SS_KEYS}
        for k in _SS_KEYS:
            if m[k].ndim != nd + 2 or m[k].shape[:nd] != shape:
                _fail(f"{where}/{k} has shape {m[k].shape}, expected grid shape {shape} + a matrix shape")
        n, ni, no = m["A"].shape[-1], m["B"].shape[-1], m["C"].shape[-2]
        expected = {"A": (n, n), "B": (n, ni), "C": (no, n), "D": (no, ni)}
        for k in _SS_KEYS:
            if m[k].shape[nd:] != expected[k]:
                _fail(
                    f"{where}/{k} has shape {m[k].shape}, expected {shape + expected[k]} "
                    f"(order n = {n} from A, {ni} inputs from B, {no} outputs from C)"
                )
        for k in ("nmeas", "ncon"):
            if not _is_int_scalar(gp[k]) or int(gp[k]) < 1:
                _fail(f"{where} attribute {k} must be an integer >= 1, got {gp[k]!r}")
        nmeas, ncon = int(gp["nmeas"]), int(gp["ncon"])
        if ncon >= ni or nmeas >= no:
            _fail(
                f"{where}: ncon = {ncon} and nmeas = {nmeas} leave no exogenous input or performance "
                f"output ({ni} inputs, {no} outputs)"
            )
        order = np.asarray(gp["order"])
        if order.dtype.kind not in "iu":
            _fail(f"{where}/order has dtype {order.dtype}, expected integers")
        if order.shape != shape:
            _fail(f"{where}/order has shape {order.shape}, expected the grid shape {shape}")
        bad = (order < 0) | (order > n)
        if bad.any():
            i = tuple(np.argwhere(bad)[0])
            _fail(f"{_idx(where + '/order', i)} = {int(order[i])}, expected 0 .. {n} (the padded order)")
        for k in _SS_KEYS:
            bad = ok & ~np.isfinite(m[k]).all(axis=(-2, -1))
            if bad.any():
                i = tuple(np.argwhere(bad)[0])
                _fail(f"{_idx(where + '/' + k, i)} is not finite (status 0 points need a finite plant)")
        if n:
            pos = np.arange(n)
            beyond = pos >= order[..., None]  # grid + (n,): state beyond the point's order
            pad = {
                "A": beyond[..., :, None] | beyond[..., None, :],
                "B": np.broadcast_to(beyond[..., :, None], shape + (n, ni)),
                "C": np.broadcast_to(beyond[..., None, :], shape + (no, n)),
            }
            for k, mask in pad.items():
                bad = ok & np.any(mask & (m[k] != 0.0), axis=(-2, -1))
                if bad.any():
                    i = tuple(np.argwhere(bad)[0])
                    _fail(
                        f"{_idx(where + '/' + k, i)} is not zero beyond the point's order "
                        f"{int(order[i])} (the padding must be zero)"
                    )


def _check_per_point(where: str, value: Any, shape: tuple[int, ...]) -> None:
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf" and not _is_str_array(arr):
        _fail(f"{where} has dtype {arr.dtype}, expected numbers, booleans or strings")
    if arr.shape[: len(shape)] != shape:
        _fail(f"{where} has shape {arr.shape}, expected leading grid shape {shape}")


def _check_extras(table: ScheduleTable, shape: tuple[int, ...]) -> None:
    if not isinstance(table.point_data, Mapping):
        _fail(f"point_data must be a mapping, got {type(table.point_data).__name__}")
    for key, value in table.point_data.items():
        loop, _, name = key.partition("/") if isinstance(key, str) else ("", "", "")
        if loop not in LOOPS:
            _fail(f"point_data key {key!r} must be 'velocity/<name>' or 'position/<name>'")
        _check_name(name, f"point_data key {key!r}")
        if name in _RESERVED_LOOP_NAMES:
            _fail(f"point_data key {key!r}: /{loop}/{name} is reserved for the controllers")
        _check_per_point(f"/{key}", value, shape)
    if not isinstance(table.verification, Mapping):
        _fail(f"verification must be a mapping, got {type(table.verification).__name__}")
    for name, value in table.verification.items():
        _check_name(name, "verification")
        _check_per_point(f"/verification/{name}", value, shape)
    if not isinstance(table.verification_attrs, Mapping):
        _fail(f"verification_attrs must be a mapping, got {type(table.verification_attrs).__name__}")
    for name, value in table.verification_attrs.items():
        if not isinstance(name, str) or not name:
            _fail(f"/verification: invalid attribute name {name!r}")
        if not isinstance(value, (str, bool, int, float, np.bool_, np.integer, np.floating)):
            _fail(
                f"/verification attribute {name} must be a scalar (str, bool, int or float), "
                f"got {type(value).__name__}"
            )


def validate_table(table: ScheduleTable) -> None:
    """Check a table against the schema (format version 2; a prefilter of ``None`` is ``F = 1``).

    The same checks run before :func:`write_table` writes and after
    :func:`read_table` reads.  Points with ``status == 1`` may hold NaN controller
    coefficients; finiteness, ``a0 == 1`` and the stability triangle
    (``|a2| < 1`` and ``|a1| < 1 + a2`` for every section; one pole exactly at
    ``z = 1``, integral action, is accepted when the section's other pole is
    inside) are checked at the points with ``status == 0`` only.  Polytopic vertex matrices must be finite
    (vertex controllers need not be stable on their own).  Prefilters must be
    stable (no integrator) with unit DC gain in every section (gridded) or at
    every vertex (polytopic).

    Raises
    ------
    TableFormatError
        On the first violation, naming the dataset/attribute, the grid point and
        the section (0-based indices, as in numpy).
    """
    if not isinstance(table, ScheduleTable):
        _fail(f"expected a ScheduleTable, got {type(table).__name__}")
    _check_header(table)
    shape = _check_axes(table)
    _check_plant(table, shape)
    status = _check_status(table, shape)
    _check_controllers(table, shape, status)
    _check_genplant(table, shape, status)
    _check_extras(table, shape)


# --------------------------------------------------------------------------- writer


def _create(group: h5py.Group, name: str, value: Any) -> None:
    arr = np.asarray(value)
    if arr.dtype.kind in "UO":
        group.create_dataset(name, data=arr.astype(object), dtype=h5py.string_dtype("utf-8"))
    else:
        group.create_dataset(name, data=arr)


def _scalar_attr(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, (int, np.integer)):
        return np.int64(value)
    if isinstance(value, (float, np.floating)):
        return np.float64(value)
    return str(value)


def _write_contents(f: h5py.File, table: ScheduleTable) -> None:
    """Write a validated table into an open, empty HDF5 file."""
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = np.int64(FORMAT_VERSION)
    f.attrs["sample_time"] = np.float64(table.sample_time)
    f.attrs["method"] = table.method
    f.attrs.create("parameter_names", list(table.parameter_names), dtype=h5py.string_dtype("utf-8"))
    for k, v in table.provenance.items():
        f.attrs[k] = v
    g = f.create_group("axes")
    for n in table.parameter_names:
        g.create_dataset(n, data=np.asarray(table.axes[n], dtype=np.float64))
    g = f.create_group("plant")
    for n in PHYSICAL_NAMES + OPTIONAL_PLANT_NAMES:
        if n in table.plant:
            g.create_dataset(n, data=np.asarray(table.plant[n], dtype=np.float64))
    for loop in LOOPS:
        g = f.create_group(loop)
        sos = getattr(table, f"{loop}_sos")
        if sos is not None:
            g.create_dataset("sos", data=np.asarray(sos, dtype=np.float64))
        ss = getattr(table, f"{loop}_ss")
        if ss is not None:
            s = g.create_group("ss")
            for k in _SS_KEYS:
                s.create_dataset(k, data=np.asarray(ss[k], dtype=np.float64))
            s.attrs["vertex_coordinates"] = table.vertex_coordinates
        if table.method == "gridded":
            pf = getattr(table, f"{loop}_prefilter_sos")
            pf = identity_prefilter_sos(grid_shape(table)) if pf is None else pf
            g.create_dataset("prefilter_sos", data=np.asarray(pf, dtype=np.float64))
        else:
            pf = getattr(table, f"{loop}_prefilter_ss")
            pf = identity_prefilter_ss(len(table.parameter_names)) if pf is None else pf
            s = g.create_group("prefilter_ss")
            for k in _SS_KEYS:
                s.create_dataset(k, data=np.asarray(pf[k], dtype=np.float64))
    for loop, gp in table.genplant.items():
        g = f[loop].create_group("genplant")
        for k in _SS_KEYS:
            g.create_dataset(k, data=np.asarray(gp[k], dtype=np.float64))
        g.create_dataset("order", data=np.asarray(gp["order"]).astype(np.int64))
        g.attrs["nmeas"] = np.int64(gp["nmeas"])
        g.attrs["ncon"] = np.int64(gp["ncon"])
    for key, value in table.point_data.items():
        loop, _, name = key.partition("/")
        _create(f[loop], name, value)
    f.create_dataset("status", data=np.asarray(table.status).astype(np.int8))
    _create(f, "status_reason", np.asarray(table.status_reason).astype(str))
    g = f.create_group("verification")
    for name, value in table.verification.items():
        _create(g, name, value)
    for name, value in table.verification_attrs.items():
        g.attrs[name] = _scalar_attr(value)


def _fsync(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_table(path: str | os.PathLike[str], table: ScheduleTable) -> None:
    """Validate ``table`` and write it to ``path`` atomically.

    The file is written to a temporary file in the same directory, flushed, read
    back with :func:`read_table`, and only then moved over ``path`` with
    :func:`os.replace`.  On any error the temporary file is removed and a file
    already at ``path`` is left untouched.

    Raises
    ------
    TableFormatError
        If the table does not follow the schema (nothing is written).
    OSError
        If the directory is not writable.
    """
    path = os.fspath(path)
    try:
        validate_table(table)
    except TableFormatError as exc:
        raise TableFormatError(f"refusing to write {path}: {exc}") from None
    directory = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(directory, f".{os.path.basename(path)}.{secrets.token_hex(6)}.tmp")
    # O_EXCL: never clobber anything; mode 0o666 lets the umask decide as for any new file.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        with h5py.File(tmp, "w") as f:
            _write_contents(f, table)
        _fsync(tmp)
        read_table(tmp)  # what verification will read must load back
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # make the rename durable where supported
        _fsync(directory)


# --------------------------------------------------------------------------- reader


def _as_str(value: Any, where: str) -> str:
    if isinstance(value, (bytes, np.bytes_)):
        return bytes(value).decode("utf-8")
    if isinstance(value, str):
        return value
    _fail(f"{where} must be a string, got {value!r}")
    raise AssertionError  # unreachable


def _child(group: h5py.Group, name: str, where: str, *, kind: type, required: bool = True) -> Any:
    """``group[name]`` if it is a local object of type ``kind``; refuse external links."""
    link = group.get(name, getlink=True)
    if link is None:
        if required:
            _fail(f"{where} missing")
        return None
    if isinstance(link, h5py.ExternalLink):
        _fail(f"{where} is an external link (a table must be self-contained)")
    obj = group.get(name)
    if obj is None:
        _fail(f"{where} is a dangling link")
    if not isinstance(obj, kind):
        want = "a group" if kind is h5py.Group else "a dataset"
        _fail(f"{where} is not {want}")
    if isinstance(obj, h5py.Dataset) and obj.is_virtual:
        _fail(f"{where} is a virtual dataset (a table must be self-contained)")
    return obj


def _local_datasets(group: h5py.Group) -> list[tuple[str, h5py.Dataset]]:
    """The datasets stored in ``group`` itself (links to other files are skipped)."""
    out = []
    for name in group:
        if isinstance(group.get(name, getlink=True), h5py.ExternalLink):
            continue
        obj = group.get(name)
        if isinstance(obj, h5py.Dataset) and not obj.is_virtual:
            out.append((name, obj))
    return out


def _read_float(group: h5py.Group, name: str, where: str, *, required: bool = True) -> np.ndarray | None:
    ds = _child(group, name, where, kind=h5py.Dataset, required=required)
    if ds is None:
        return None
    if ds.dtype.kind not in "fiu":
        _fail(f"{where} has dtype {ds.dtype}, expected float64")
    return np.asarray(ds[()], dtype=np.float64)


def _read_any(ds: h5py.Dataset, where: str) -> np.ndarray:
    if h5py.check_string_dtype(ds.dtype) is not None:
        return np.asarray(ds.asstr()[()], dtype=object).astype(str)
    if ds.dtype.kind not in "biuf":
        _fail(f"{where} has dtype {ds.dtype}, expected numbers, booleans or strings")
    return np.asarray(ds[()])


def _attr_value(value: Any) -> Any:
    if isinstance(value, (bytes, np.bytes_)):
        return bytes(value).decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_genplant(g: h5py.Group, where: str) -> dict[str, Any]:
    out: dict[str, Any] = {k: _read_float(g, k, f"{where}/{k}") for k in _SS_KEYS}
    ds = _child(g, "order", f"{where}/order", kind=h5py.Dataset)
    if ds.dtype.kind not in "iu":
        _fail(f"{where}/order has dtype {ds.dtype}, expected integers")
    out["order"] = np.asarray(ds[()]).astype(np.int64)
    for k in ("nmeas", "ncon"):
        if k not in g.attrs:
            _fail(f"{where} attribute {k} missing")
        v = _attr_value(g.attrs[k])
        if not _is_int_scalar(v):
            _fail(f"{where} attribute {k} must be an integer, got {v!r}")
        out[k] = int(v)
    return out


def _read_contents(f: h5py.File) -> ScheduleTable:
    attrs = f.attrs
    if "format" not in attrs:
        _fail(f"root attribute format missing: not an {FORMAT!r} table")
    fmt = _attr_value(attrs["format"])
    if fmt != FORMAT:
        _fail(f"format is {fmt!r}, expected {FORMAT!r}")
    if "format_version" not in attrs:
        _fail("root attribute format_version missing")
    version = _attr_value(attrs["format_version"])
    if isinstance(version, bool) or not isinstance(version, int):
        _fail(f"root attribute format_version must be an integer, got {version!r}")
    if version not in READ_VERSIONS:
        known = ", ".join(str(v) for v in READ_VERSIONS)
        _fail(f"format_version {version} not supported (this reader knows {known})")
    for k in ("sample_time", "method", "parameter_names", "created_by"):
        if k not in attrs:
            _fail(f"root attribute {k} missing")
    sample_time = _attr_value(attrs["sample_time"])
    if not _is_real_scalar(sample_time):
        _fail(f"root attribute sample_time must be a number [s], got {sample_time!r}")
    method = _as_str(_attr_value(attrs["method"]), "root attribute method")
    raw_names = attrs["parameter_names"]
    if isinstance(raw_names, (str, bytes, np.bytes_)):
        raw_names = [raw_names]
    raw_names = np.asarray(raw_names, dtype=object)
    if raw_names.ndim != 1:
        _fail(f"root attribute parameter_names must be a 1-D array of strings, got shape {raw_names.shape}")
    names = tuple(_as_str(n, "root attribute parameter_names") for n in raw_names)
    provenance: dict[str, str] = {}
    for k in attrs:
        if k in _RESERVED_ROOT:
            continue
        v = _attr_value(attrs[k])
        if isinstance(v, str):
            provenance[k] = v
        elif k == "created_by":
            _fail(f"root attribute created_by must be a string, got {v!r}")

    g = _child(f, "axes", "/axes", kind=h5py.Group)
    axes = {n: _read_float(g, n, f"/axes/{n}") for n in names}
    g = _child(f, "plant", "/plant", kind=h5py.Group)
    plant: dict[str, float | np.ndarray] = {}
    for n in PHYSICAL_NAMES + OPTIONAL_PLANT_NAMES:
        v = _read_float(g, n, f"/plant/{n}", required=n in PHYSICAL_NAMES)
        if v is not None:
            plant[n] = float(v) if v.ndim == 0 else v

    ds = _child(f, "status", "/status", kind=h5py.Dataset)
    if ds.dtype.kind not in "iu":
        _fail(f"/status has dtype {ds.dtype}, expected int8 (0 ok, 1 failed)")
    status = np.asarray(ds[()])
    _status_values(status)
    status = status.astype(np.int8)
    ds = _child(f, "status_reason", "/status_reason", kind=h5py.Dataset)
    if h5py.check_string_dtype(ds.dtype) is None:
        _fail(f"/status_reason has dtype {ds.dtype}, expected UTF-8 strings")
    status_reason = _read_any(ds, "/status_reason")

    sos: dict[str, np.ndarray | None] = {}
    ss: dict[str, dict[str, np.ndarray] | None] = {}
    pf_sos: dict[str, np.ndarray | None] = {}
    pf_ss: dict[str, dict[str, np.ndarray] | None] = {}
    point_data: dict[str, np.ndarray] = {}
    genplant: dict[str, dict[str, Any]] = {}
    vertex_coordinates = None
    for loop in LOOPS:
        g = _child(f, loop, f"/{loop}", kind=h5py.Group)
        sos[loop] = _read_float(g, "sos", f"/{loop}/sos", required=method == "gridded")
        ss[loop] = None
        if method == "polytopic":
            s = _child(g, "ss", f"/{loop}/ss", kind=h5py.Group)
            ss[loop] = {k: _read_float(s, k, f"/{loop}/ss/{k}") for k in _SS_KEYS}
            if loop == "velocity":
                if "vertex_coordinates" not in s.attrs:
                    _fail(
                        "/velocity/ss attribute vertex_coordinates missing (required for method 'polytopic')"
                    )
                vertex_coordinates = _as_str(
                    _attr_value(s.attrs["vertex_coordinates"]), "/velocity/ss attribute vertex_coordinates"
                )
        # version 1 has no prefilters (F = 1); version 2 requires them
        pf_sos[loop] = pf_ss[loop] = None
        if method == "gridded":
            if version >= 2:
                pf_sos[loop] = _read_float(g, "prefilter_sos", f"/{loop}/prefilter_sos (format version 2)")
            else:
                pf_sos[loop] = identity_prefilter_sos(tuple(axes[n].size for n in names))
        elif method == "polytopic":
            if version >= 2:
                s = _child(g, "prefilter_ss", f"/{loop}/prefilter_ss (format version 2)", kind=h5py.Group)
                pf_ss[loop] = {k: _read_float(s, k, f"/{loop}/prefilter_ss/{k}") for k in _SS_KEYS}
            else:
                pf_ss[loop] = identity_prefilter_ss(len(names))
        gp = _child(g, "genplant", f"/{loop}/genplant", kind=h5py.Group, required=False)
        if gp is not None:
            genplant[loop] = _read_genplant(gp, f"/{loop}/genplant")
        for name, ds in _local_datasets(g):
            if name not in _RESERVED_LOOP_NAMES:
                point_data[f"{loop}/{name}"] = _read_any(ds, f"/{loop}/{name}")

    verification: dict[str, np.ndarray] = {}
    verification_attrs: dict[str, Any] = {}
    g = _child(f, "verification", "/verification", kind=h5py.Group, required=False)
    if g is not None:
        for name, ds in _local_datasets(g):
            verification[name] = _read_any(ds, f"/verification/{name}")
        for name in g.attrs:
            v = _attr_value(g.attrs[name])
            if isinstance(v, (str, bool, int, float)):  # other attributes are not part of v1
                verification_attrs[name] = v

    return ScheduleTable(
        sample_time=float(sample_time),
        method=method,
        parameter_names=names,
        axes=axes,
        plant=plant,
        velocity_sos=sos["velocity"],
        position_sos=sos["position"],
        velocity_ss=ss["velocity"],
        position_ss=ss["position"],
        vertex_coordinates=vertex_coordinates,
        point_data=point_data,
        status=status,
        status_reason=status_reason,
        verification=verification,
        verification_attrs=verification_attrs,
        provenance=provenance,
        genplant=genplant,
        velocity_prefilter_sos=pf_sos["velocity"],
        position_prefilter_sos=pf_sos["position"],
        velocity_prefilter_ss=pf_ss["velocity"],
        position_prefilter_ss=pf_ss["position"],
    )


def read_table(path: str | os.PathLike[str]) -> ScheduleTable:
    """Read and validate a schedule table (format version 1 or 2).

    Only the documented groups, datasets and attributes are read (extra content
    is ignored, see "Versioning" in docs/schedule_table.md); nothing is unpickled
    or evaluated.  The result has float64 arrays, int8 ``status``, str
    ``status_reason``, and scalar plant parameters as Python floats.

    Raises
    ------
    TableFormatError
        If the file is missing, is not HDF5, is truncated, has another ``format``
        or an unknown ``format_version``, or breaks any rule of
        :func:`validate_table`.  The message starts with the path.
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise TableFormatError(f"{p}: no such file")
    if os.path.isdir(p):
        raise TableFormatError(f"{p}: is a directory, not a schedule table")
    try:
        hdf5 = h5py.is_hdf5(p)
    except OSError as exc:
        raise TableFormatError(f"{p}: cannot be read ({exc})") from None
    if not hdf5:
        raise TableFormatError(f"{p}: not an HDF5 file (no HDF5 signature found; empty or not a table)")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise TableFormatError(f"{p}: not a readable HDF5 file, truncated or corrupted ({exc})") from None
    try:
        with f:
            table = _read_contents(f)
    except TableFormatError as exc:
        raise TableFormatError(f"{p}: {exc}") from None
    except (OSError, KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise TableFormatError(
            f"{p}: cannot read the table, truncated or corrupted HDF5 file ({exc})"
        ) from None
    try:
        validate_table(table)
    except TableFormatError as exc:
        raise TableFormatError(f"{p}: {exc}") from None
    return table
