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

Both runners are thin shells: each loop is one
:class:`~lpv_hinf.implement.loop_filter.LoopFilter` (controller, prefilter,
state, saturation and anti-windup, written once for both kinds of table), fed by
a coefficient producer of :mod:`lpv_hinf.implement.coefficients` that
:meth:`Schedule.coefficients` hands out (gridded: interpolated sections;
polytopic: combined vertex matrices).  Gridded and polytopic schedules differ
only in that producer and in the kernels :meth:`Schedule.loop_filter` puts in the
filter (biquad cascade or state space).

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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import LpvHinfError
from ..model.axis import _POSITIVE, PHYSICAL_NAMES
from .coefficients import GridCoefficients, PolytopicCoefficients
from .loop_filter import IncrementalSosKernel, LoopFilter, SosKernel, StateSpaceKernel, saturate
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

    def system(self) -> Any:
        """The feedback controller ``e -> u`` as a discrete ``control.StateSpace`` (``dt`` =
        the sample time): the sections in cascade (gridded) or the interpolated matrices
        (polytopic)."""
        return _as_statespace(self.sos, self.ss, self.sample_time)

    def prefilter_system(self) -> Any:
        """The reference prefilter ``F`` as a discrete ``control.StateSpace`` (a static unit
        gain when the table has none)."""
        return _as_statespace(self.prefilter_sos, self.prefilter_ss, self.sample_time)


def _as_statespace(sos: np.ndarray | None, ss: tuple[np.ndarray, ...] | None, Ts: float) -> Any:
    import control

    from .discrete import sos_ss

    if sos is not None:
        return sos_ss(np.asarray(sos, float), Ts)
    if ss is not None:
        A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in ss)
        if A.size == 0:
            return control.ss([], [], [], D, Ts)
        return control.ss(A, B, C, D, Ts)
    return control.ss([], [], [], [[1.0]], Ts)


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
        # per cell: (n_coefficients, n_corners), so that coefficients = block @ weights;
        # velocity coefficients first, then position (offset 6 * n_sections["velocity"])
        both_t = np.ascontiguousarray(flat["both"].T)
        if n_cells * self._n_corners * both_t.shape[0] * 8 <= _BLOCK_BYTES:
            self._blocks: Any = [np.ascontiguousarray(both_t[:, corner_flat[i]]) for i in range(n_cells)]
        else:  # very large grids: gather the corners at every lookup instead
            self._blocks = _GatheredBlocks(both_t, corner_flat)
        self._vc_inverse = None
        self._coefficients: Any = GridCoefficients(
            self._ax, self._cell_strides, self._blocks, failed, self._check_failed
        )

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
        self._coefficients = PolytopicCoefficients(lo, hi, self._vc_inverse, self._poly)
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

    def _sections_only(self, loop: str, what: str) -> None:
        """Refuse an unknown loop, and a polytopic schedule where sections are asked for."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        if self.method != "gridded":
            raise LpvHinfError(f"a polytopic schedule has state-space {what}, not sections")

    def n_sections(self, loop: str) -> int:
        """Number of second-order sections of ``loop`` (gridded tables)."""
        self._sections_only(loop, "controllers")
        return self._n_sections[loop]

    def has_prefilter(self, loop: str) -> bool:
        """Whether ``loop`` has a reference prefilter other than ``F = 1`` anywhere."""
        if loop not in LOOPS:
            raise _bad_loop(loop)
        return self._has_prefilter[loop]

    def n_prefilter_sections(self, loop: str) -> int:
        """Number of prefilter sections of ``loop`` in the table (gridded tables)."""
        self._sections_only(loop, "prefilters")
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

    # ------------------------------------------------------------------ the runtime's pieces
    def coefficients(self, loops: tuple[str, ...] = LOOPS) -> GridCoefficients | PolytopicCoefficients:
        """A new coefficient producer for a runner of ``loops`` (its own cache).

        Gridded: every loop's interpolated sections in one flat list (the kernels of
        :meth:`loop_filter` know their offsets); polytopic: the matrices of ``loops`` and
        of their prefilters.
        """
        if self.method == "gridded":
            return self._coefficients.fork()
        parts = [p for lp in loops for p in (lp, f"{lp}_prefilter") if p == lp or self._has_prefilter[lp]]
        return self._coefficients.fork(parts)

    def loop_filter(self, loop: str, *, anti_windup: bool = True) -> LoopFilter:
        """A new runtime filter of ``loop`` (controller, prefilter, anti-windup), at rest.

        It reads its coefficients from what :meth:`coefficients` produces.
        """
        if loop not in LOOPS:
            raise _bad_loop(loop)
        pf_key = f"{loop}_prefilter"
        if self.method == "gridded":
            feedback: Any = SosKernel(self._offset[loop], self._n_sections[loop])
            prefilter: Any = (
                IncrementalSosKernel(self._offset[pf_key], self._n_pf_sections[loop])
                if self._has_prefilter[loop]
                else None
            )
        else:
            feedback = StateSpaceKernel(loop, self._poly[loop][1][0])
            nf = self._poly[pf_key][1][0]
            prefilter = StateSpaceKernel(pf_key, nf) if self._has_prefilter[loop] else None
        return LoopFilter(feedback, prefilter, anti_windup=anti_windup)

    def grid_sections(self, loop: str, *, prefilter: bool = False) -> np.ndarray:
        """The sections of ``loop`` (or its prefilter) at every grid point, as the runtime
        interpolates them: ``grid_shape + (n_sections, 6)``, ``a0 = 1`` at ok points,
        zero rows at failed points (gridded tables; a copy)."""
        self._sections_only(loop, "prefilters" if prefilter else "controllers")
        return (self._node_prefilter_sos if prefilter else self._node_sos)[loop].copy()

    @property
    def failed(self) -> np.ndarray:
        """Grid-shaped bool array: the design of the point failed (``/status != 0``)."""
        return self._status != 0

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
            producer = self._coefficients
            cell_id, w, clamped, used = producer.locate(vals)
            if self._failed_corners[cell_id]:
                self._check_failed(cell_id, w, vals)
            off = self._offset[loop]
            every = producer.interpolate(cell_id, w)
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
        w, clamped, used = self._coefficients.locate(vals)
        mats = self._coefficients.matrices(loop, w)
        pf_mats = self._coefficients.matrices(f"{loop}_prefilter", w)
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


# ---------------------------------------------------------------------- helpers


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
    state-space controller ``x[k+1] = A x + B e``, ``u = C x + D e``.  Both run
    in one :class:`~lpv_hinf.implement.loop_filter.LoopFilter`; only the
    coefficient producer differs.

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
        self.saturated = False
        self._clamped: tuple[bool, ...] = (False,) * len(schedule.parameter_names)
        self._coefs = schedule.coefficients((loop,)).at
        self._filter = schedule.loop_filter(loop, anti_windup=self.anti_windup)
        self._filters = (self._filter,)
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
        self._filter.reset(reference)
        self.saturated = False

    @property
    def state(self) -> np.ndarray:
        """Copy of the state: ``(n_sections, 2)`` DF2T states ``(s1, s2)`` or ``(nx,)``."""
        return self._filter.state_array()

    @state.setter
    def state(self, value: Any) -> None:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        if v.size != self.schedule.n_states(self.loop):
            raise LpvHinfError(f"state must have {self.schedule.n_states(self.loop)} values, got {v.size}")
        self._filter.load_state(v)

    @property
    def prefilter_state(self) -> np.ndarray | None:
        """Copy of the prefilter state, ``None`` before the first :meth:`track` call or
        without a prefilter: ``(n_sections, 3)`` incremental states ``(s1, s2, x_prev)``
        (gridded) or ``(nf,)`` (polytopic)."""
        return self._filter.prefilter_array()

    @property
    def clamped(self) -> dict[str, bool]:
        """Clamping flags of the last call's parameters."""
        return dict(zip(self.schedule.parameter_names, self._clamped))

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
        c, self._clamped = self._coefs(self.schedule._values(params))
        u = self._filter.propose(c, float(error))
        u, self.saturated = saturate(u, self.limit, c, self._filters)
        return u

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
        c, self._clamped = self._coefs(self.schedule._values(params))
        f = self._filter
        u = f.propose(c, f.reference(c, float(reference)) - float(measurement))
        u, self.saturated = saturate(u, self.limit, c, self._filters)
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
    is kept in :attr:`velocity_reference`.  Each loop is one
    :class:`~lpv_hinf.implement.loop_filter.LoopFilter`; the velocity loop's
    saturation direction drives the anti-windup of both.
    """

    def __init__(self, schedule: Schedule, *, limit: float | None = None, anti_windup: bool = True) -> None:
        self.schedule = schedule
        self.limit = _check_limit(schedule.current_limit if limit is None else limit)
        self.anti_windup = bool(anti_windup)
        self._coefs = schedule.coefficients().at
        self._velocity = schedule.loop_filter("velocity", anti_windup=self.anti_windup)
        self._position = schedule.loop_filter("position", anti_windup=self.anti_windup)
        self._filters = (self._velocity, self._position)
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
        self._velocity.reset(velocity_reference)
        self._position.reset(position_reference)
        self.saturated = False
        self.velocity_reference = 0.0

    @property
    def state(self) -> dict[str, np.ndarray]:
        """Copies of the states, ``{"velocity": ..., "position": ...}``."""
        return {"velocity": self._velocity.state_array(), "position": self._position.state_array()}

    @property
    def prefilter_state(self) -> dict[str, np.ndarray | None]:
        """Copies of the prefilter states (see :attr:`LoopRunner.prefilter_state`)."""
        return {"velocity": self._velocity.prefilter_array(), "position": self._position.prefilter_array()}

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
        c, self._clamped = self._coefs(self.schedule._values(params))
        fp = self._position
        fv = self._velocity
        vref = fp.propose(c, fp.reference(c, float(position_ref)) - float(motor_position))
        u = fv.propose(c, fv.reference(c, vref) - float(motor_velocity))
        self.velocity_reference = vref
        u, self.saturated = saturate(u, self.limit, c, self._filters)
        return u
