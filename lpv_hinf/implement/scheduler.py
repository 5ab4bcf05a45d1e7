"""Runtime scheduler: look up, interpolate and run the controllers of a schedule table.

This is the consumer of the HDF5 schedule table (``docs/schedule_table.md``); the
real-time use is described in ``docs/runtime.md``.

* :class:`Schedule` - a table prepared for fast lookups.
  :meth:`Schedule.controller_at` returns the controller of one loop at one value of
  the scheduling parameters (:class:`ScheduledController`).
* :class:`LoopRunner` - one loop as a stateful, sample-by-sample filter: the
  coefficients are re-interpolated at every call, the filter states carry over
  (bumpless), an optional output limit with anti-windup.
* :class:`CascadeRunner` - the position loop around the velocity loop, the current
  command limited by the drive's current limit.

Two degrees of freedom
----------------------
Both loops apply ``u = C (F r - y)``: the reference goes through the loop's
prefilter ``F`` (format version 2: ``/<loop>/prefilter_sos``, gridded, or
``/<loop>/prefilter_ss``, polytopic; ``F = 1`` when a table has none) before the
error is formed.  In the cascade the position controller's output is the
velocity loop's reference and passes through the velocity prefilter.  The
prefilter coefficients are interpolated exactly like the controller's.  A gridded
prefilter section (unit DC gain, ``b0 + b1 + b2 = 1 + a1 + a2``) runs in
*incremental* form: ``F_k = 1 + (1 - z^-1) H_k`` with ``H_k = (c0 + c1 z^-1) /
(1 + a1 z^-1 + a2 z^-2)``, ``c0 = b0 - 1``, ``c1 = b0 + b1 - 1 - a1``, i.e. the
section outputs ``x + H_k (x - x_prev)``.  At a constant reference its states go
to zero whatever the coefficients, so a parameter change at a constant reference
moves nothing (bumpless) and the DC gain is exactly one.  When a runner starts
(after construction or :meth:`LoopRunner.reset`) the prefilter is put at its
steady state for the first reference it sees (or for the reference given to
``reset``), so switching a runner on while the reference is not zero makes no
bump either.  The prefilter sits outside the loop: its state always updates,
anti-windup (below) concerns the controller ``C`` only.  A loop whose prefilter is
the identity at every grid point (or vertex) skips it entirely: its arithmetic is
that of a table without prefilters, bit for bit.

Interpolation rule (gridded tables)
-----------------------------------
Multilinear interpolation of the SOS *coefficients* over the grid cell that holds
the point (never of roots: docs/runtime.md).  Along axis ``k`` the cell
is ``[a_k[i], a_k[i + 1]]`` with ``a_k[i] <= x_k <= a_k[i + 1]`` and the local
coordinate ``t_k = (x_k - a_k[i]) / (a_k[i + 1] - a_k[i])``; corner ``c`` (one bit
per axis, axis 0 most significant) gets the weight ``prod_k (t_k if bit_k else
1 - t_k)``.  A point outside the grid is clamped to the boundary along each axis
where it is outside and that axis is flagged (``ScheduledController.clamped``).
Values that are no physical parameter value at all (bool, string, NaN, +-inf,
negative, or zero for a parameter that must be > 0) are refused with an
:class:`~lpv_hinf.errors.LpvHinfError` naming the parameter, never clamped.
An axis with a single value always has ``t_k = 0``.  The sections are normalised
to ``a0 = 1`` when the table is loaded.  The stability triangle of a biquad is
convex, so the interpolated sections are stable when the corner sections are.

Failed grid points (``/status == 1``)
-------------------------------------
Their controllers are never used: a point whose interpolation gives a failed grid
point a non-zero weight raises :class:`~lpv_hinf.errors.LpvHinfError` naming that
grid point and the reason it failed.  A failed corner with weight exactly zero (the
point lies on the face of the cell opposite to it, e.g. exactly on an ok grid point)
is not used and does not raise.  The runners raise before touching their state.

Polytopic tables
----------------
The vertex state-space matrices are combined with the multilinear weights of the
point in the coordinates named by ``vertex_coordinates``:
``"multilinear in (<item>, ...)"`` with one item per scheduling parameter, each
``name`` (``t = (x - x_lo) / (x_hi - x_lo)``) or ``1/name`` (``t = (1/x - 1/x_lo) /
(1/x_hi - 1/x_lo)``), where ``x_lo = axes[name][0]`` and ``x_hi = axes[name][-1]``
are the vertices.  ``t`` is clamped to ``[0, 1]`` (flagged).  ``/status`` does not
concern the vertex controllers and is not consulted.

Anti-windup (conditional integration)
-------------------------------------
When the unlimited output ``u`` of a limited loop exceeds the limit ``L`` it is
saturated to ``sign(u) L`` and the state update of this sample is committed only
if it does not drive the controller's *free output* further into saturation.  The
free output ``f(s)`` is what the controller would output from its state ``s`` for a
zero input (for the SOS cascade: ``v = 0; v = b0 v + s1`` section by section; for
a state-space controller ``C x``).  With candidate state ``s'`` the update is kept
unless ``sign(u) (f(s') - f(s)) > 0``; otherwise the old state is kept (this sample
is not integrated).  This needs no knowledge of which section holds the integrator:
for a PI section it is exactly conditional integration.  :class:`CascadeRunner`
applies the same test to the position loop in the direction of the current
saturation (a positive current raises the motor velocity), so the outer loop does
not wind up either while the inner loop is saturated.

Examples
--------
>>> sched = Schedule.load("schedule.h5")                            # doctest: +SKIP
>>> k = sched.controller_at("velocity", link_inertia=1800.0, stiffness=2.2e6)  # doctest: +SKIP
>>> k.sos.shape, k.clamped                                           # doctest: +SKIP
((6, 6), {'link_inertia': False, 'stiffness': False})
>>> run = CascadeRunner(sched)                                       # doctest: +SKIP
>>> i_cmd = run.step(0.1, 0.0, 0.0, link_inertia=1800.0, stiffness=2.2e6)  # doctest: +SKIP
"""

from __future__ import annotations

import math
import numbers
import os
import re
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import LpvHinfError
from ..model.axis import _POSITIVE, PHYSICAL_NAMES
from .table import (
    LOOPS,
    ScheduleTable,
    identity_prefilter_sos,
    identity_prefilter_ss,
    read_table,
    validate_table,
)

__all__ = ["Schedule", "ScheduledController", "LoopRunner", "CascadeRunner", "parse_vertex_coordinates"]

# precompute the per-cell corner blocks up to this size, gather them per lookup above it
_BLOCK_BYTES = 64 * 2**20
# scheduling parameters that may physically be zero (damping, frictions); the others must be > 0
_ZERO_OK = frozenset(PHYSICAL_NAMES) - frozenset(_POSITIVE)
_MISSING = object()
_VC_RE = re.compile(r"^\s*multilinear\s+in\s*\((.*)\)\s*$", re.IGNORECASE)


def parse_vertex_coordinates(text: str, parameter_names: tuple[str, ...]) -> tuple[bool, ...]:
    """Parse a polytopic ``vertex_coordinates`` attribute.

    Parameters
    ----------
    text : str
        ``"multilinear in (<item>, ...)"``; each item is a scheduling parameter
        name or ``1/<name>``; every scheduling parameter appears exactly once.
    parameter_names : tuple of str
        The table's scheduling axes.

    Returns
    -------
    tuple of bool
        For each axis in ``parameter_names`` order, whether it is combined in
        ``1/value`` coordinates.

    Raises
    ------
    LpvHinfError
        If the text is not of that form, names an unknown parameter, repeats one or
        leaves one out.
    """
    m = _VC_RE.match(text or "")
    if m is None:
        raise LpvHinfError(
            f"vertex_coordinates {text!r} not supported (expected 'multilinear in (<name> or "
            f"1/<name>, ...)' over {', '.join(parameter_names)})"
        )
    inverse: dict[str, bool] = {}
    for item in m.group(1).split(","):
        item = item.strip()
        inv = False
        if item.startswith("1/"):
            inv, item = True, item[2:].strip()
        if item not in parameter_names:
            raise LpvHinfError(
                f"vertex_coordinates {text!r}: {item!r} is not a scheduling parameter "
                f"({', '.join(parameter_names)})"
            )
        if item in inverse:
            raise LpvHinfError(f"vertex_coordinates {text!r}: {item!r} appears more than once")
        inverse[item] = inv
    missing = [n for n in parameter_names if n not in inverse]
    if missing:
        raise LpvHinfError(f"vertex_coordinates {text!r}: scheduling parameter {missing[0]!r} missing")
    return tuple(inverse[n] for n in parameter_names)


@dataclass(eq=False)
class ScheduledController:
    """The controller of one loop at one value of the scheduling parameters.

    Attributes
    ----------
    loop : str
        ``"velocity"`` or ``"position"``.
    sample_time : float
        Sample time [s] of the discrete controller.
    sos : ndarray (n_sections, 6) or None
        Gridded tables: the interpolated sections (scipy layout ``b0 b1 b2 1 a1 a2``).
    ss : tuple (A, B, C, D) of ndarray or None
        Polytopic tables: the interpolated discrete state-space controller
        ``x[k+1] = A x[k] + B e[k]``, ``u[k] = C x[k] + D e[k]``.
    clamped : dict of str to bool
        Per scheduling parameter: the point was outside the grid (vertex range) and
        was clamped to its boundary.
    point : dict of str to float
        The (clamped) parameter values actually used.
    cell : tuple of int
        Gridded: index of the lower corner of the cell; polytopic: all zeros.
    corners : tuple of tuple of int
        Grid (vertex) indices of the ``2**n_axes`` corners, axis 0 most significant.
    weights : ndarray (2**n_axes,)
        Multilinear weight of each corner (sum 1).
    prefilter_sos : ndarray (n_prefilter_sections, 6) or None
        Gridded tables: the interpolated reference prefilter ``F`` of the loop
        (identity sections when the table has none), interpolated like ``sos``.
    prefilter_ss : tuple (A, B, C, D) of ndarray or None
        Polytopic tables: ``F`` combined from the vertex prefilters with the
        controller's weights (``A`` is ``(0, 0)`` and ``D = 1`` when there is none).
    """

    loop: str
    sample_time: float
    sos: np.ndarray | None
    ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
    clamped: dict[str, bool]
    point: dict[str, float]
    cell: tuple[int, ...] = ()
    corners: tuple[tuple[int, ...], ...] = ()
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    prefilter_sos: np.ndarray | None = None
    prefilter_ss: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None


def _bad_loop(loop: Any) -> LpvHinfError:
    return LpvHinfError(f"unknown loop {loop!r}: expected 'velocity' or 'position'")


class Schedule:
    """A schedule table prepared for fast lookups and interpolation.

    Build one with :meth:`load` (from an HDF5 file) or :meth:`from_table`.  All
    per-cell data is precomputed, so a lookup costs one binary search per axis and
    one small matrix-vector product.  See the module docstring for the
    interpolation rule, clamping and the treatment of failed grid points.

    Attributes
    ----------
    table : ScheduleTable
        The table this schedule was built from.
    method : str
        ``"gridded"`` or ``"polytopic"``.
    """

    def __init__(self, table: ScheduleTable, *, validate: bool = True) -> None:
        if validate:
            validate_table(table)
        self.table = table
        self.method: str = table.method
        self._names: tuple[str, ...] = tuple(table.parameter_names)
        self._name_set = frozenset(self._names)
        self._axes = {n: np.array(table.axes[n], dtype=np.float64) for n in self._names}
        for a in self._axes.values():
            a.flags.writeable = False
        self._ax: list[list[float]] = [self._axes[n].tolist() for n in self._names]
        n = len(self._names)
        self._n_axes = n
        self._n_corners = 1 << n
        self._no_clamp = (False,) * n
        # corner bits -> per-axis 0/1, axis 0 most significant
        self._bits = [tuple((c >> (n - 1 - k)) & 1 for k in range(n)) for c in range(self._n_corners)]
        lim = table.plant.get("current_limit")
        self._current_limit = None if lim is None else float(np.min(np.asarray(lim, dtype=np.float64)))
        self._status = np.asarray(table.status).astype(np.int8)
        self._reasons = np.asarray(table.status_reason).astype(str)
        if self.method == "gridded":
            self._prepare_gridded()
        elif self.method == "polytopic":
            self._prepare_polytopic()
        else:  # pragma: no cover - validate_table rejects it
            raise LpvHinfError(f"unknown table method {self.method!r}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Schedule:
        """Read a schedule table with :func:`~lpv_hinf.implement.table.read_table`.

        Raises
        ------
        TableFormatError
            If the file is missing or does not follow the schema.
        LpvHinfError
            If a polytopic table's ``vertex_coordinates`` is not supported.
        """
        return cls(read_table(path), validate=False)

    @classmethod
    def from_table(cls, table: ScheduleTable, *, validate: bool = True) -> Schedule:
        """A schedule from an in-memory table (validated first unless ``validate=False``)."""
        return cls(table, validate=validate)

    def _prepare_gridded(self) -> None:
        t = self.table
        shape = tuple(len(a) for a in self._ax)
        self._shape = shape
        ok = self._status == 0
        self._n_sections: dict[str, int] = {}
        flat: dict[str, np.ndarray] = {}
        for loop in LOOPS:
            sos = np.array(getattr(t, f"{loop}_sos"), dtype=np.float64)
            ns = sos.shape[-2]
            self._n_sections[loop] = ns
            # failed points: zero (never used with a non-zero weight; NaN * 0 would poison sums)
            sos[~ok] = 0.0
            a0 = sos[..., 3:4]
            sos = np.where(ok[..., None, None], sos / np.where(a0 == 0.0, 1.0, a0), 0.0)
            sos[..., 3] = np.where(ok[..., None], 1.0, 0.0)
            flat[loop] = sos.reshape(int(np.prod(shape)), ns * 6)
        self._node_sos = {loop: flat[loop].reshape(shape + (self._n_sections[loop], 6)) for loop in LOOPS}
        # the prefilters: normalised like the sections; a loop whose prefilter is the identity at
        # every ok point is left out of the coefficient blocks (and skipped by the runners)
        self._n_pf_sections: dict[str, int] = {}
        self._has_prefilter: dict[str, bool] = {}
        self._node_prefilter_sos: dict[str, np.ndarray] = {}
        parts = [flat["velocity"], flat["position"]]
        self._offset = {"velocity": 0, "position": 6 * self._n_sections["velocity"]}
        width = 6 * (self._n_sections["velocity"] + self._n_sections["position"])
        for loop in LOOPS:
            raw = getattr(t, f"{loop}_prefilter_sos")
            pf = identity_prefilter_sos(shape) if raw is None else np.array(raw, dtype=np.float64)
            ns = pf.shape[-2]
            pf[~ok] = 0.0
            a0 = pf[..., 3:4]
            pf = np.where(ok[..., None, None], pf / np.where(a0 == 0.0, 1.0, a0), 0.0)
            pf[..., 3] = np.where(ok[..., None], 1.0, 0.0)
            self._n_pf_sections[loop] = ns
            self._node_prefilter_sos[loop] = pf
            ident = np.broadcast_to(identity_prefilter_sos((), ns), pf.shape)
            has = bool(np.any((pf != ident)[ok]))
            self._has_prefilter[loop] = has
            if has:
                self._offset[f"{loop}_prefilter"] = width
                parts.append(pf.reshape(int(np.prod(shape)), ns * 6))
                width += 6 * ns
        flat = {"both": np.hstack(parts)}
        # cells: lower-corner index per axis in range(max(n_k - 1, 1))
        cells_shape = tuple(max(s - 1, 1) for s in shape)
        self._cells_shape = cells_shape
        strides = []
        acc = 1
        for m in reversed(cells_shape):
            strides.append(acc)
            acc *= m
        self._cell_strides = tuple(reversed(strides))
        n_cells = acc
        corner_flat = np.zeros((n_cells, self._n_corners), dtype=np.int64)
        point_strides = np.array([int(np.prod(shape[k + 1 :])) for k in range(len(shape))], dtype=np.int64)
        failed: list[tuple[tuple[int, tuple[int, ...]], ...]] = []
        for cell_id, cell in enumerate(np.ndindex(*cells_shape)):
            bad = []
            for c, bits in enumerate(self._bits):
                idx = tuple(min(i + b, s - 1) for i, b, s in zip(cell, bits, shape))
                corner_flat[cell_id, c] = int(np.dot(idx, point_strides))
                if not ok[idx]:
                    bad.append((c, idx))
            failed.append(tuple(bad))
        self._failed_corners = failed
        # per axis: values, last valid lower index (-1: single value), bounds, cell stride
        self._axinfo = [(ax, len(ax) - 2, ax[0], ax[-1], st) for ax, st in zip(self._ax, self._cell_strides)]
        # per cell: (n_coefficients, n_corners), so that coefficients = block @ weights;
        # velocity coefficients first, then position (offset 6 * n_sections["velocity"])
        both_t = np.ascontiguousarray(flat["both"].T)
        if n_cells * self._n_corners * both_t.shape[0] * 8 <= _BLOCK_BYTES:
            self._blocks: Any = [np.ascontiguousarray(both_t[:, corner_flat[i]]) for i in range(n_cells)]
        else:  # very large grids: gather the corners at every lookup instead
            self._blocks = _GatheredBlocks(both_t, corner_flat)
        self._vc_inverse = None

    def _prepare_polytopic(self) -> None:
        t = self.table
        self._vc_inverse = parse_vertex_coordinates(t.vertex_coordinates or "", self._names)
        self._shape = tuple(len(a) for a in self._ax)
        self._poly: dict[str, tuple[np.ndarray, tuple[int, int, int]]] = {}
        for loop in LOOPS:
            ss = getattr(t, f"{loop}_ss")
            mats = [np.asarray(ss[k], dtype=np.float64) for k in ("A", "B", "C", "D")]
            nx = mats[0].shape[-1]
            nu = mats[1].shape[-1]
            ny = mats[2].shape[-2]
            if nu != 1 or ny != 1:
                raise LpvHinfError(
                    f"/{loop}/ss: the runtime scheduler needs single-input single-output "
                    f"controllers, got {ny} output(s) and {nu} input(s)"
                )
            # one row per vertex (C order of the (2,)*n leading shape = corner order)
            stacked = np.hstack([m.reshape(self._n_corners, -1) for m in mats])
            self._poly[loop] = (np.ascontiguousarray(stacked), (nx, nu, ny))
        self._has_prefilter = {}
        for loop in LOOPS:
            pf = getattr(t, f"{loop}_prefilter_ss") or identity_prefilter_ss(self._n_axes)
            mats = [np.asarray(pf[k], dtype=np.float64) for k in ("A", "B", "C", "D")]
            nf = mats[0].shape[-1]
            stacked = np.hstack([m.reshape(self._n_corners, -1) for m in mats])
            self._poly[f"{loop}_prefilter"] = (np.ascontiguousarray(stacked), (nf, 1, 1))
            # no state: the static gain, 1 by the table's DC-gain rule
            self._has_prefilter[loop] = nf > 0
        lo = [a[0] for a in self._ax]
        hi = [a[-1] for a in self._ax]
        self._poly_lo = lo
        self._poly_hi = hi
        # ok[loop] has no meaning for the vertex controllers; /status is not consulted
        self._n_sections = {}
        self._n_pf_sections = {}

    # ------------------------------------------------------------------ properties
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Scheduling parameters, in table order."""
        return self._names

    @property
    def axes(self) -> dict[str, np.ndarray]:
        """``{name: axis values}`` (read-only float64 arrays)."""
        return dict(self._axes)

    @property
    def sample_time(self) -> float:
        """Controller sample time [s]."""
        return float(self.table.sample_time)

    @property
    def current_limit(self) -> float | None:
        """Drive current limit [A] from ``/plant/current_limit`` (its minimum when
        grid-shaped), ``None`` when the table has none."""
        return self._current_limit

    def n_sections(self, loop: str) -> int:
        """Number of second-order sections of ``loop`` (gridded tables)."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        if self.method != "gridded":
            raise LpvHinfError("a polytopic schedule has state-space controllers, not sections")
        return self._n_sections[loop]

    def has_prefilter(self, loop: str) -> bool:
        """Whether ``loop`` has a reference prefilter other than ``F = 1`` anywhere."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        return self._has_prefilter[loop]

    def n_prefilter_sections(self, loop: str) -> int:
        """Number of prefilter sections of ``loop`` in the table (gridded tables)."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        if self.method != "gridded":
            raise LpvHinfError("a polytopic schedule has state-space prefilters, not sections")
        return self._n_pf_sections[loop]

    def n_prefilter_states(self, loop: str) -> int:
        """Number of prefilter states of ``loop`` in the runners: ``3 n_sections`` (incremental
        sections: two filter states and the previous input) or ``nf``; 0 without a prefilter."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        if not self._has_prefilter[loop]:
            return 0
        if self.method == "gridded":
            return 3 * self._n_pf_sections[loop]
        return self._poly[f"{loop}_prefilter"][1][0]

    def n_states(self, loop: str) -> int:
        """Number of controller states of ``loop``: ``2 n_sections`` or ``nx``."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        if self.method == "gridded":
            return 2 * self._n_sections[loop]
        return self._poly[loop][1][0]

    # ------------------------------------------------------------------ lookups
    def _values(self, params: dict[str, Any]) -> list[float]:
        """Parameter values in axis order, checked (fast path first).

        A value must be a real number (not a bool, not a string), finite, and
        physical: > 0, or >= 0 for the parameters that may vanish (damping and
        frictions).  Valid values outside the grid are clamped later (flagged).
        """
        names = self._names
        if len(params) != len(names):
            self._raise_names(params)
        vals = []
        for n in names:
            v = params.get(n, _MISSING)
            t = type(v)
            if (t is float or t is int or t is np.float64) and v > 0.0 and v < math.inf:
                vals.append(float(v))
            else:
                vals.append(self._checked(n, v, params))
        return vals

    def _raise_names(self, params: dict[str, Any]) -> None:
        names = self._names
        for k in params:
            if k not in self._name_set:
                raise LpvHinfError(
                    f"unknown scheduling parameter {k!r} (this schedule uses {', '.join(names)})"
                )
        for n in names:
            if n not in params:
                raise LpvHinfError(
                    f"missing scheduling parameter {n!r} (this schedule uses {', '.join(names)})"
                )
        raise LpvHinfError("bad scheduling parameters")  # pragma: no cover

    def _checked(self, n: str, v: Any, params: dict[str, Any]) -> float:
        """``v`` as the value of parameter ``n``, or an :class:`LpvHinfError` naming it."""
        if v is _MISSING:
            self._raise_names(params)
        if isinstance(v, (bool, np.bool_)):
            raise LpvHinfError(f"scheduling parameter {n} must be a real number, got the bool {v!r}")
        if isinstance(v, (str, bytes)):
            raise LpvHinfError(f"scheduling parameter {n} must be a real number, got the string {v!r}")
        if not isinstance(v, numbers.Real):
            what = type(v).__name__
            raise LpvHinfError(f"scheduling parameter {n} must be a real number, got {what} {v!r}")
        x = float(v)
        if math.isnan(x):
            raise LpvHinfError(f"scheduling parameter {n} is NaN")
        if math.isinf(x):
            raise LpvHinfError(f"scheduling parameter {n} is infinite ({x!r})")
        zero_ok = n in _ZERO_OK
        if x < 0.0 or (x == 0.0 and not zero_ok):
            need = ">= 0" if zero_ok else "> 0"
            raise LpvHinfError(f"scheduling parameter {n} must be {need} (a physical value), got {x!r}")
        return x

    def _locate(self, vals: list[float]) -> tuple[int, list[float], tuple[bool, ...], list[float]]:
        """Cell id, corner weights, clamped flags and clamped values (gridded)."""
        cell_id = 0
        ts = []
        clamped = []
        used = []
        for (ax, last, lo, hi, stride), x in zip(self._axinfo, vals):
            c = False
            if x < lo:
                x = lo
                c = True
            elif x > hi:
                x = hi
                c = True
            if last < 0:  # single-value axis
                ts.append(0.0)
            else:
                i = bisect_right(ax, x) - 1
                if i > last:
                    i = last
                a = ax[i]
                ts.append((x - a) / (ax[i + 1] - a))
                cell_id += i * stride
            clamped.append(c)
            used.append(x)
        return cell_id, _corner_weights(ts), tuple(clamped), used

    def _locate_poly(self, vals: list[float]) -> tuple[list[float], tuple[bool, ...], list[float]]:
        w = [1.0]
        clamped = []
        used = []
        for x, lo, hi, inv in zip(vals, self._poly_lo, self._poly_hi, self._vc_inverse):
            c = False
            if x < lo:
                x = lo
                c = True
            elif x > hi:
                x = hi
                c = True
            t = (1.0 / x - 1.0 / lo) / (1.0 / hi - 1.0 / lo) if inv else (x - lo) / (hi - lo)
            t = min(max(t, 0.0), 1.0)
            s = 1.0 - t
            nw = []
            for wi in w:
                nw.append(wi * s)
                nw.append(wi * t)
            w = nw
            clamped.append(c)
            used.append(x)
        return w, tuple(clamped), used

    def _check_failed(self, cell_id: int, w: list[float], vals: list[float]) -> None:
        for c, idx in self._failed_corners[cell_id]:
            if w[c] != 0.0:
                names = self._names
                here = ", ".join(f"{n}={v:.6g}" for n, v in zip(names, vals))
                node = ", ".join(f"{n}={self._ax[k][i]:.6g}" for k, (n, i) in enumerate(zip(names, idx)))
                raise LpvHinfError(
                    f"the controller at ({here}) needs grid point {tuple(int(i) for i in idx)} ({node}), "
                    f"whose design failed: {self._reasons[idx] or 'status 1'}"
                )

    def _gridded_coefs(self, vals: list[float]) -> tuple[list[float], tuple[bool, ...]]:
        """Interpolated coefficients of both loops (flat, 6 per section) and the clamping flags.

        The velocity sections come first, the position sections start at
        ``self._offset["position"]``.
        """
        # fast path for a point inside the grid; same arithmetic as _locate
        cell_id = 0
        ts = []
        for (ax, last, lo, hi, stride), x in zip(self._axinfo, vals):
            if x < lo or x > hi:
                break
            if last < 0:
                ts.append(0.0)
            else:
                i = bisect_right(ax, x) - 1
                if i > last:
                    i = last
                a = ax[i]
                ts.append((x - a) / (ax[i + 1] - a))
                cell_id += i * stride
        else:
            w = _corner_weights(ts)
            if self._failed_corners[cell_id]:
                self._check_failed(cell_id, w, vals)
            return self._blocks[cell_id].dot(np.array(w)).tolist(), self._no_clamp
        cell_id, w, clamped, _ = self._locate(vals)
        if self._failed_corners[cell_id]:
            self._check_failed(cell_id, w, vals)
        return self._blocks[cell_id].dot(np.array(w)).tolist(), clamped

    def _poly_matrices(self, loop: str, w: list[float]) -> tuple[np.ndarray, ...]:
        stacked, (nx, nu, ny) = self._poly[loop]
        v = np.array(w) @ stacked
        a = nx * nx
        b = a + nx * nu
        c = b + ny * nx
        return (v[:a].reshape(nx, nx), v[a:b].reshape(nx, nu), v[b:c].reshape(ny, nx), v[c:].reshape(ny, nu))

    def controller_at(self, loop: str, **params: float) -> ScheduledController:
        """The controller of ``loop`` at the given scheduling parameters.

        Parameters
        ----------
        loop : {"velocity", "position"}
            Which controller.
        **params : float
            Every scheduling parameter by name (``parameter_names``): a real
            number (not a bool or a string), finite and physical (> 0; >= 0 for
            damping and frictions).  A valid value outside the grid is clamped
            to the grid's boundary and flagged in ``.clamped``.

        Returns
        -------
        ScheduledController
            ``.sos`` (gridded) or ``.ss`` (polytopic), the prefilter
            ``.prefilter_sos`` (gridded) or ``.prefilter_ss`` (polytopic), the
            clamping flags, the cell, corners and weights.

        Raises
        ------
        LpvHinfError
            Unknown loop; a missing, unknown, non-numeric (bool, string, ...),
            NaN, infinite, negative or zero parameter (the message names it);
            the interpolation needs a failed grid point.
        """
        if loop not in LOOPS:
            raise _bad_loop(loop)
        vals = self._values(params)
        n = self._n_axes
        if self.method == "gridded":
            cell_id, w, clamped, used = self._locate(vals)
            if self._failed_corners[cell_id]:
                self._check_failed(cell_id, w, vals)
            off = self._offset[loop]
            every = self._blocks[cell_id].dot(np.array(w))
            coefs = every[off : off + 6 * self._n_sections[loop]].reshape(-1, 6)
            coefs[:, 3] = 1.0  # sum of the weights, 1 up to rounding; a0 is 1 by definition
            nf = self._n_pf_sections[loop]
            if self._has_prefilter[loop]:
                po = self._offset[f"{loop}_prefilter"]
                pf = every[po : po + 6 * nf].reshape(-1, 6)
                pf[:, 3] = 1.0
            else:
                pf = identity_prefilter_sos((), nf)
            cell = tuple(int(i) for i in np.unravel_index(cell_id, self._cells_shape))
            corners = tuple(
                tuple(min(i + b, s - 1) for i, b, s in zip(cell, bits, self._shape)) for bits in self._bits
            )
            return ScheduledController(
                loop=loop,
                sample_time=self.sample_time,
                sos=coefs,
                ss=None,
                clamped=dict(zip(self._names, clamped)),
                point=dict(zip(self._names, used)),
                cell=cell,
                corners=corners,
                weights=np.array(w),
                prefilter_sos=pf,
            )
        w, clamped, used = self._locate_poly(vals)
        mats = self._poly_matrices(loop, w)
        pf_mats = self._poly_matrices(f"{loop}_prefilter", w)
        return ScheduledController(
            loop=loop,
            sample_time=self.sample_time,
            sos=None,
            ss=tuple(m.copy() for m in mats),
            clamped=dict(zip(self._names, clamped)),
            point=dict(zip(self._names, used)),
            cell=(0,) * n,
            corners=tuple(self._bits),
            weights=np.array(w),
            prefilter_ss=tuple(m.copy() for m in pf_mats),
        )

    def __repr__(self) -> str:
        shape = "x".join(str(len(a)) for a in self._ax)
        return (
            f"Schedule(method={self.method!r}, parameters={self._names}, grid={shape}, "
            f"sample_time={self.sample_time:g}, current_limit={self._current_limit})"
        )


# ---------------------------------------------------------------------- filter kernels


def _sos_run(c: list[float], off: int, s: list[float], x: float) -> tuple[float, list[float]]:
    """One sample of a DF2T biquad cascade: output and the candidate next state.

    ``c[off:]`` holds (at least) six coefficients ``b0 b1 b2 1 a1 a2`` per section,
    ``s`` the states ``(s1, s2)`` of every section (``len(s) // 2`` sections).
    ``y = b0 x + s1``, ``s1' = b1 x - a1 y + s2``, ``s2' = b2 x - a2 y``; the output
    of a section is the input of the next.
    """
    ns: list[float] = []
    app = ns.append
    j = off
    for k in range(0, len(s), 2):
        y = c[j] * x + s[k]
        app(c[j + 1] * x - c[j + 4] * y + s[k + 1])
        app(c[j + 2] * x - c[j + 5] * y)
        x = y
        j += 6
    return x, ns


def _sos_free(c: list[float], off: int, s: list[float]) -> float:
    """Output of the cascade from state ``s`` for a zero input (``v = b0 v + s1``)."""
    v = 0.0
    j = off
    for k in range(0, len(s), 2):
        v = c[j] * v + s[k]
        j += 6
    return v


def _pf_run(c: list[float], off: int, s: list[float], x: float) -> tuple[float, list[float]]:
    """One sample of a unit-DC prefilter cascade in incremental form: output and next state.

    Per section (coefficients ``b0 b1 b2 1 a1 a2`` at ``c[j:]``, states ``s1, s2,
    x_prev``): ``d = x - x_prev``, ``h = c0 d + s1``, ``s1' = c1 d - a1 h + s2``,
    ``s2' = -a2 h``, ``x_prev' = x``, output ``x + h``, with ``c0 = b0 - 1`` and
    ``c1 = b0 + b1 - 1 - a1``: the section ``F_k = 1 + (1 - z^-1) H_k``.
    """
    ns: list[float] = []
    app = ns.append
    j = off
    for k in range(0, len(s), 3):
        b0 = c[j]
        a1 = c[j + 4]
        d = x - s[k + 2]
        h = (b0 - 1.0) * d + s[k]
        app((b0 + c[j + 1] - 1.0 - a1) * d - a1 * h + s[k + 1])
        app(-c[j + 5] * h)
        app(x)
        x = x + h
        j += 6
    return x, ns


def _pf_steady(n_sections: int, r: float) -> list[float]:
    """Incremental prefilter state at rest for the constant input ``r`` (every section passes ``r``)."""
    return [0.0, 0.0, float(r)] * n_sections


def _ss_steady(A: np.ndarray, B: np.ndarray, r: float) -> np.ndarray:
    """State-space prefilter state at rest for the constant input ``r``: ``(I - A)^-1 B r``."""
    n = A.shape[0]
    if n == 0:
        return np.zeros(0)
    return np.linalg.solve(np.eye(n) - A, B[:, 0] * float(r))


def _corner_weights(ts: list[float]) -> list[float]:
    """Multilinear corner weights, axis 0 most significant: ``prod_k (t_k or 1 - t_k)``."""
    if len(ts) == 2:
        t0, t1 = ts
        s0 = 1.0 - t0
        s1 = 1.0 - t1
        return [s0 * s1, s0 * t1, t0 * s1, t0 * t1]
    w = [1.0]
    for t in ts:
        s = 1.0 - t
        w = [v for wi in w for v in (wi * s, wi * t)]
    return w


class _GatheredBlocks:
    """``blocks[cell]`` computed on demand (grids too large to precompute every cell)."""

    def __init__(self, coefs_t: np.ndarray, corner_flat: np.ndarray) -> None:
        self._c = coefs_t
        self._corners = corner_flat

    def __getitem__(self, cell_id: int) -> np.ndarray:
        return self._c[:, self._corners[cell_id]]


def _check_limit(limit: float | None) -> float | None:
    if limit is None:
        return None
    lim = float(limit)
    if not (lim > 0.0):  # also rejects NaN
        raise LpvHinfError(f"output limit must be a number > 0 (or None for no limit), got {limit!r}")
    return None if math.isinf(lim) else lim


# ---------------------------------------------------------------------- runners


class LoopRunner:
    """One loop of a schedule as a real-time filter, one call per sample.

    Parameters
    ----------
    schedule : Schedule
        The schedule to run.
    loop : {"velocity", "position"}
        Which controller.
    limit : float or None
        Symmetric output limit ``|u| <= limit`` (None: unlimited).
    anti_windup : bool
        Conditional integration when saturated (module docstring); ``False``
        gives plain output clipping with the state updated as if unlimited.

    Notes
    -----
    Gridded tables: a cascade of biquads in direct form II transposed.  The
    coefficients are interpolated at every call from that call's parameters; the
    states are kept when they change (bumpless: the internal states are
    continuous, only the coefficients move).  Polytopic tables: the interpolated
    state-space controller ``x[k+1] = A x + B e``, ``u = C x + D e``.

    :meth:`track` applies the whole control law ``u = C (F r - y)`` with the
    loop's prefilter ``F``; :meth:`step` runs ``C`` alone on an error the caller
    has formed (no prefilter).
    """

    def __init__(
        self, schedule: Schedule, loop: str, *, limit: float | None = None, anti_windup: bool = True
    ) -> None:
        if loop not in LOOPS:
            raise _bad_loop(loop)
        self.schedule = schedule
        self.loop = loop
        self.limit = _check_limit(limit)
        self.anti_windup = bool(anti_windup)
        self._gridded = schedule.method == "gridded"
        self.saturated = False
        self._clamped: tuple[bool, ...] = (False,) * len(schedule.parameter_names)
        self._last_vals: list[float] | None = None
        self._last_coefs: Any = None
        self._off = schedule._offset[loop] if self._gridded else 0
        self._has_pf = schedule.has_prefilter(loop)
        self._pf_off = schedule._offset.get(f"{loop}_prefilter", 0) if self._gridded else 0
        self._pf_key = f"{loop}_prefilter"
        self.reset()

    def reset(self, reference: float | None = None) -> None:
        """Zero the controller state (and the saturation flag); restart the prefilter.

        Parameters
        ----------
        reference : float, optional
            The reference the prefilter is at rest for when the runner starts
            (bumpless switch-on).  Default: the reference of the first
            :meth:`track` call, so that the prefilter output starts at that
            reference (use ``reset(reference=0.0)`` for a step response from rest).
        """
        n = self.schedule.n_states(self.loop)
        self._s: Any = [0.0] * n if self._gridded else np.zeros(n)
        self.saturated = False
        self._sf: Any = None  # the prefilter state, set at the first track() call
        self._pf_start = None if reference is None else float(reference)

    @property
    def state(self) -> np.ndarray:
        """Copy of the state: ``(n_sections, 2)`` DF2T states ``(s1, s2)`` or ``(nx,)``."""
        s = np.array(self._s, dtype=np.float64)
        return s.reshape(-1, 2) if self._gridded else s

    @state.setter
    def state(self, value: Any) -> None:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        if v.size != self.schedule.n_states(self.loop):
            raise LpvHinfError(f"state must have {self.schedule.n_states(self.loop)} values, got {v.size}")
        self._s = v.tolist() if self._gridded else v.copy()

    @property
    def prefilter_state(self) -> np.ndarray | None:
        """Copy of the prefilter state, ``None`` before the first :meth:`track` call or
        without a prefilter: ``(n_sections, 3)`` incremental states ``(s1, s2, x_prev)``
        (gridded) or ``(nf,)`` (polytopic)."""
        if self._sf is None:
            return None
        s = np.array(self._sf, dtype=np.float64)
        return s.reshape(-1, 3) if self._gridded else s

    @property
    def clamped(self) -> dict[str, bool]:
        """Clamping flags of the last call's parameters."""
        return dict(zip(self.schedule.parameter_names, self._clamped))

    def _coefs(self, vals: list[float]) -> list[float]:
        if vals == self._last_vals:
            return self._last_coefs
        coefs, self._clamped = self.schedule._gridded_coefs(vals)
        self._last_vals = vals
        self._last_coefs = coefs
        return coefs

    def step(self, error: float, **params: float) -> float:
        """Run one sample of the controller ``C`` on an error formed by the caller.

        Parameters
        ----------
        error : float
            Controller input (velocity loop: velocity error [rad/s]; position
            loop: position error [rad]).  No prefilter is applied: use
            :meth:`track` for ``u = C (F r - y)``.
        **params : float
            Every scheduling parameter by name.

        Returns
        -------
        float
            Controller output, limited to ``±limit`` when a limit is set.

        Raises
        ------
        LpvHinfError
            Bad parameters or a failed grid point in the cell (state untouched).
        """
        vals = self.schedule._values(params)
        if self._gridded:
            return self._feedback_sos(self._coefs(vals), float(error))
        w, self._clamped, _ = self.schedule._locate_poly(vals)
        return self._feedback_ss(w, float(error))

    def track(self, reference: float, measurement: float, **params: float) -> float:
        """Run one sample of ``u = C (F r - y)``.

        Parameters
        ----------
        reference : float
            The loop's reference ``r`` (velocity loop: [rad/s]; position loop: [rad]).
        measurement : float
            The measured output ``y`` (motor velocity or motor position).
        **params : float
            Every scheduling parameter by name.

        Returns
        -------
        float
            Controller output, limited to ``±limit`` when a limit is set.  With
            ``F = 1`` this is ``step(reference - measurement)``, bit for bit.

        Raises
        ------
        LpvHinfError
            Bad parameters or a failed grid point in the cell (states untouched).
        """
        vals = self.schedule._values(params)
        r = float(reference)
        if self._gridded:
            coefs = self._coefs(vals)
            if self._has_pf:
                if self._sf is None:
                    start = r if self._pf_start is None else self._pf_start
                    self._sf = _pf_steady(self.schedule._n_pf_sections[self.loop], start)
                r, self._sf = _pf_run(coefs, self._pf_off, self._sf, r)
            return self._feedback_sos(coefs, r - float(measurement))
        w, self._clamped, _ = self.schedule._locate_poly(vals)
        if self._has_pf:
            A, B, C, D = self.schedule._poly_matrices(self._pf_key, w)
            if self._sf is None:
                self._sf = _ss_steady(A, B, r if self._pf_start is None else self._pf_start)
            xf = self._sf
            self._sf = A @ xf + B[:, 0] * r
            r = float(C[0] @ xf + D[0, 0] * r)
        return self._feedback_ss(w, r - float(measurement))

    def _feedback_sos(self, coefs: list[float], x: float) -> float:
        lim = self.limit
        s = self._s
        off = self._off
        u, ns = _sos_run(coefs, off, s, x)
        if lim is not None and (u > lim or u < -lim):
            self.saturated = True
            if u > lim:
                out = lim
                hold = self.anti_windup and _sos_free(coefs, off, ns) > _sos_free(coefs, off, s)
            else:
                out = -lim
                hold = self.anti_windup and _sos_free(coefs, off, ns) < _sos_free(coefs, off, s)
            if not hold:
                self._s = ns
            return out
        self.saturated = False
        self._s = ns
        return u

    def _feedback_ss(self, w: list[float], x: float) -> float:
        lim = self.limit
        A, B, C, D = self.schedule._poly_matrices(self.loop, w)
        xs = self._s
        u = float(C[0] @ xs + D[0, 0] * x)
        nxs = A @ xs + B[:, 0] * x
        if lim is not None and (u > lim or u < -lim):
            self.saturated = True
            d = 1.0 if u > lim else -1.0
            if not (self.anti_windup and d * float(C[0] @ (nxs - xs)) > 0.0):
                self._s = nxs
            return d * lim
        self.saturated = False
        self._s = nxs
        return u


class CascadeRunner:
    """Position loop around the velocity loop, one call per sample.

    Parameters
    ----------
    schedule : Schedule
        The schedule to run (both loops).
    limit : float or None, optional
        Current limit [A]; default ``schedule.current_limit`` (None: unlimited).
        Pass ``math.inf`` for no limit even when the table has one.
    anti_windup : bool
        Conditional integration in both loops while the current is saturated
        (module docstring).

    Notes
    -----
    ``step`` computes ``v_ref = K_position(F_position(position_ref) - motor_position)``
    and ``current = sat(K_velocity(F_velocity(v_ref) - motor_velocity))``; both
    loops are interpolated at the same parameters (one lookup).  ``v_ref`` of the
    last call (the position controller's output, before the velocity prefilter)
    is kept in :attr:`velocity_reference`.
    """

    def __init__(self, schedule: Schedule, *, limit: float | None = None, anti_windup: bool = True) -> None:
        self.schedule = schedule
        self.limit = _check_limit(schedule.current_limit if limit is None else limit)
        self.anti_windup = bool(anti_windup)
        self._gridded = schedule.method == "gridded"
        self._off = schedule._offset["position"] if self._gridded else 0
        self._pf = (schedule.has_prefilter("velocity"), schedule.has_prefilter("position"))
        self._pf_off = (
            (schedule._offset.get("velocity_prefilter", 0), schedule._offset.get("position_prefilter", 0))
            if self._gridded
            else (0, 0)
        )
        self._last_vals: list[float] | None = None
        self._last_coefs: Any = None
        self.saturated = False
        self.velocity_reference = 0.0
        self._clamped: tuple[bool, ...] = (False,) * len(schedule.parameter_names)
        self.reset()

    def reset(self, position_reference: float | None = None, velocity_reference: float | None = None) -> None:
        """Zero both controller states; restart both prefilters.

        Parameters
        ----------
        position_reference, velocity_reference : float, optional
            The references the position and velocity prefilters are at rest for
            when the runner starts (bumpless switch-on).  Default: the first
            step's position reference and the first velocity reference the
            position loop computes.
        """
        nv = self.schedule.n_states("velocity")
        npos = self.schedule.n_states("position")
        if self._gridded:
            self._sv: Any = [0.0] * nv
            self._sp: Any = [0.0] * npos
        else:
            self._sv = np.zeros(nv)
            self._sp = np.zeros(npos)
        self._sfv: Any = None
        self._sfp: Any = None
        self._pf_start = (
            None if velocity_reference is None else float(velocity_reference),
            None if position_reference is None else float(position_reference),
        )
        self.saturated = False
        self.velocity_reference = 0.0

    @property
    def state(self) -> dict[str, np.ndarray]:
        """Copies of the states, ``{"velocity": ..., "position": ...}``."""
        shape = (-1, 2) if self._gridded else (-1,)
        return {
            "velocity": np.array(self._sv, dtype=np.float64).reshape(shape),
            "position": np.array(self._sp, dtype=np.float64).reshape(shape),
        }

    @property
    def prefilter_state(self) -> dict[str, np.ndarray | None]:
        """Copies of the prefilter states (see :attr:`LoopRunner.prefilter_state`)."""
        shape = (-1, 3) if self._gridded else (-1,)
        return {
            name: None if s is None else np.array(s, dtype=np.float64).reshape(shape)
            for name, s in (("velocity", self._sfv), ("position", self._sfp))
        }

    @property
    def clamped(self) -> dict[str, bool]:
        """Clamping flags of the last call's parameters."""
        return dict(zip(self.schedule.parameter_names, self._clamped))

    def step(
        self, position_ref: float, motor_position: float, motor_velocity: float, **params: float
    ) -> float:
        """Run one sample of the cascade.

        Parameters
        ----------
        position_ref, motor_position : float
            Motor-side position reference and measurement [rad].
        motor_velocity : float
            Motor velocity [rad/s].
        **params : float
            Every scheduling parameter by name.

        Returns
        -------
        float
            Current command [A], limited to ``±limit``.

        Raises
        ------
        LpvHinfError
            Bad parameters or a failed grid point in the cell (states untouched).
        """
        sch = self.schedule
        vals = sch._values(params)
        lim = self.limit
        pf_v, pf_p = self._pf
        if self._gridded:
            if vals == self._last_vals:
                c = self._last_coefs
            else:
                c, self._clamped = sch._gridded_coefs(vals)
                self._last_vals = vals
                self._last_coefs = c
            sp = self._sp
            sv = self._sv
            off = self._off
            rp = float(position_ref)
            if pf_p:
                if self._sfp is None:
                    start = self._pf_start[1]
                    self._sfp = _pf_steady(sch._n_pf_sections["position"], rp if start is None else start)
                rp, self._sfp = _pf_run(c, self._pf_off[1], self._sfp, rp)
            vref, nsp = _sos_run(c, off, sp, rp - float(motor_position))
            rv = vref
            if pf_v:
                if self._sfv is None:
                    start = self._pf_start[0]
                    self._sfv = _pf_steady(sch._n_pf_sections["velocity"], vref if start is None else start)
                rv, self._sfv = _pf_run(c, self._pf_off[0], self._sfv, vref)
            u, nsv = _sos_run(c, 0, sv, rv - float(motor_velocity))
            self.velocity_reference = vref
            if lim is not None and (u > lim or u < -lim):
                self.saturated = True
                aw = self.anti_windup
                if u > lim:
                    if not (aw and _sos_free(c, 0, nsv) > _sos_free(c, 0, sv)):
                        self._sv = nsv
                    if not (aw and _sos_free(c, off, nsp) > _sos_free(c, off, sp)):
                        self._sp = nsp
                    return lim
                if not (aw and _sos_free(c, 0, nsv) < _sos_free(c, 0, sv)):
                    self._sv = nsv
                if not (aw and _sos_free(c, off, nsp) < _sos_free(c, off, sp)):
                    self._sp = nsp
                return -lim
            self.saturated = False
            self._sv = nsv
            self._sp = nsp
            return u
        w, self._clamped, _ = sch._locate_poly(vals)
        Ap, Bp, Cp, Dp = sch._poly_matrices("position", w)
        Av, Bv, Cv, Dv = sch._poly_matrices("velocity", w)
        xp = self._sp
        xv = self._sv
        rp = float(position_ref)
        if pf_p:
            Af, Bf, Cf, Df = sch._poly_matrices("position_prefilter", w)
            if self._sfp is None:
                start = self._pf_start[1]
                self._sfp = _ss_steady(Af, Bf, rp if start is None else start)
            xf = self._sfp
            self._sfp = Af @ xf + Bf[:, 0] * rp
            rp = float(Cf[0] @ xf + Df[0, 0] * rp)
        ep = rp - float(motor_position)
        vref = float(Cp[0] @ xp + Dp[0, 0] * ep)
        nxp = Ap @ xp + Bp[:, 0] * ep
        rv = vref
        if pf_v:
            Af, Bf, Cf, Df = sch._poly_matrices("velocity_prefilter", w)
            if self._sfv is None:
                start = self._pf_start[0]
                self._sfv = _ss_steady(Af, Bf, vref if start is None else start)
            xf = self._sfv
            self._sfv = Af @ xf + Bf[:, 0] * vref
            rv = float(Cf[0] @ xf + Df[0, 0] * vref)
        ev = rv - float(motor_velocity)
        u = float(Cv[0] @ xv + Dv[0, 0] * ev)
        nxv = Av @ xv + Bv[:, 0] * ev
        self.velocity_reference = vref
        if lim is not None and (u > lim or u < -lim):
            self.saturated = True
            d = 1.0 if u > lim else -1.0
            if not (self.anti_windup and d * float(Cv[0] @ (nxv - xv)) > 0.0):
                self._sv = nxv
            if not (self.anti_windup and d * float(Cp[0] @ (nxp - xp)) > 0.0):
                self._sp = nxp
            return d * lim
        self.saturated = False
        self._sv = nxv
        self._sp = nxp
        return u
