"""Coefficient producers: the controllers' coefficients at one value of the parameters.

The runtime's per-loop filters (:mod:`lpv_hinf.implement.loop_filter`) do not know
what kind of table they run; a producer turns the checked parameter values into the
``coefs`` object their kernels read:

* :class:`GridCoefficients` (gridded tables): the multilinear interpolation of every
  loop's section coefficients over the grid cell that holds the point, as one flat
  list (velocity sections, position sections, then the prefilters that exist, six
  coefficients per section);
* :class:`PolytopicCoefficients` (polytopic tables): the vertex matrices combined with
  the multilinear weights of the point, ``{part: (A, B, C, D)}``.

A :class:`~lpv_hinf.implement.scheduler.Schedule` builds one producer from its
prepared data; every runner works on its own :meth:`fork` of it, which shares that
data and keeps its own cache (the last point and, for a grid, the last cell, so that
a point that moved inside the same cell needs no search).  The interpolation rule,
the clamping and the treatment of failed grid points are those of the scheduler's
module docstring; the arithmetic is the same whether or not a cache is hit.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["GridCoefficients", "PolytopicCoefficients", "clamp", "corner_weights"]


def clamp(x: float, lo: float, hi: float) -> tuple[float, bool]:
    """``x`` clamped to ``[lo, hi]`` and whether it was outside."""
    if x < lo:
        return lo, True
    if x > hi:
        return hi, True
    return x, False


def corner_weights(ts: Sequence[float]) -> list[float]:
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


class GridCoefficients:
    """Interpolated section coefficients of a gridded schedule.

    Parameters
    ----------
    axes : list of list of float
        Axis values, in the schedule's parameter order.
    cell_strides : tuple of int
        Flat cell index = ``sum_k i_k stride_k`` over the lower-corner indices.
    blocks : sequence of ndarray (n_coefficients, n_corners)
        Per cell: the coefficients of its corners, so that coefficients = block @ weights.
    failed_corners : list of tuple
        Per cell: ``(corner, grid index)`` of its failed grid points.
    check_failed : callable
        ``check_failed(cell, weights, values)`` raises when a failed corner has a
        non-zero weight.
    """

    def __init__(
        self,
        axes: list[list[float]],
        cell_strides: tuple[int, ...],
        blocks: Any,
        failed_corners: list[tuple[Any, ...]],
        check_failed: Callable[[int, list[float], list[float]], None],
    ) -> None:
        # per axis: values, last valid lower index (-1: single value), bounds, cell stride
        self._axinfo = [(ax, len(ax) - 2, ax[0], ax[-1], st) for ax, st in zip(axes, cell_strides)]
        self._blocks = blocks
        self._failed = failed_corners
        self._check_failed = check_failed
        self._no_clamp = (False,) * len(axes)
        # the cell cache needs two axes with at least two values each (the usual table)
        self._two_axes = len(axes) == 2 and all(len(ax) >= 2 for ax in axes)
        self._reset_cache()

    def _reset_cache(self) -> None:
        self._w = np.empty(4)
        self._vals: list[float] | None = None
        self._coefs: list[float] = []
        self._clamped = self._no_clamp
        # the cached cell: [lo, up) per axis, width, block, cell id, failed corners;
        # up is the next float above the upper axis value in the last cell (closed there)
        self._cell: tuple[Any, ...] | None = None

    def fork(self) -> GridCoefficients:
        """A producer sharing this one's data, with its own (empty) cache."""
        new = object.__new__(GridCoefficients)
        new.__dict__.update(self.__dict__)
        new._reset_cache()
        return new

    def locate(self, vals: list[float]) -> tuple[int, list[float], tuple[bool, ...], list[float]]:
        """Cell id, corner weights, clamping flags and clamped values."""
        cell_id = 0
        ts = []
        clamped = []
        used = []
        for (ax, last, lo, hi, stride), x in zip(self._axinfo, vals):
            x, c = clamp(x, lo, hi)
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
        return cell_id, corner_weights(ts), tuple(clamped), used

    def interpolate(self, cell_id: int, w: list[float]) -> np.ndarray:
        """Every coefficient of cell ``cell_id`` at the corner weights ``w``."""
        return self._blocks[cell_id].dot(np.array(w))

    def at(self, vals: list[float]) -> tuple[list[float], tuple[bool, ...]]:
        """Interpolated coefficients (flat list) and clamping flags at the checked values.

        Raises
        ------
        LpvHinfError
            A failed grid point has a non-zero weight (nothing is cached then).
        """
        if vals == self._vals:
            return self._coefs, self._clamped
        cell = self._cell
        if cell is not None:
            x0, x1 = vals
            lo0, up0, d0, lo1, up1, d1, block, cell_id, failed = cell
            if lo0 <= x0 < up0 and lo1 <= x1 < up1:
                t0 = (x0 - lo0) / d0
                t1 = (x1 - lo1) / d1
                s0 = 1.0 - t0
                s1 = 1.0 - t1
                w0 = s0 * s1
                w1 = s0 * t1
                w2 = t0 * s1
                w3 = t0 * t1
                if failed:
                    self._check_failed(cell_id, [w0, w1, w2, w3], vals)
                wa = self._w  # corner_weights(), into this producer's own array
                wa[0] = w0
                wa[1] = w1
                wa[2] = w2
                wa[3] = w3
                coefs = block.dot(wa).tolist()
                self._vals = vals
                self._coefs = coefs
                self._clamped = self._no_clamp
                return coefs, self._no_clamp
        cell_id, w, clamped, _ = self.locate(vals)
        failed = self._failed[cell_id]
        if failed:
            self._check_failed(cell_id, w, vals)
        block = self._blocks[cell_id]
        coefs = block.dot(np.array(w)).tolist()
        self._vals = vals
        self._coefs = coefs
        self._clamped = clamped
        if self._two_axes and not any(clamped):
            self._cell = self._cell_bounds(vals, block, cell_id, failed)
        return coefs, clamped

    def _cell_bounds(self, vals: list[float], block: Any, cell_id: int, failed: Any) -> tuple[Any, ...]:
        out: list[Any] = []
        for (ax, last, _lo, hi, _st), x in zip(self._axinfo, vals):
            i = min(bisect_right(ax, x) - 1, last)
            up = math.nextafter(hi, math.inf) if i == last else ax[i + 1]
            out += [ax[i], up, ax[i + 1] - ax[i]]
        return (*out, block, cell_id, failed)


class PolytopicCoefficients:
    """Vertex matrices combined with the point's multilinear weights.

    Parameters
    ----------
    lower, upper : list of float
        The vertices ``x_lo``, ``x_hi`` per axis.
    inverse : tuple of bool
        Per axis: combined in ``1/x`` coordinates.
    parts : dict of str to (ndarray, (nx, nu, ny))
        Per part (``"velocity"``, ``"position_prefilter"``, ...): one row per vertex of
        the flattened ``A, B, C, D`` (corner order) and the matrix sizes.
    """

    def __init__(
        self,
        lower: list[float],
        upper: list[float],
        inverse: tuple[bool, ...],
        parts: dict[str, tuple[np.ndarray, tuple[int, int, int]]],
    ) -> None:
        self._axinfo = list(zip(lower, upper, inverse))
        self._parts = parts
        self._wanted: tuple[str, ...] = tuple(parts)
        self._vals: list[float] | None = None
        self._coefs: dict[str, tuple[np.ndarray, ...]] = {}
        self._clamped: tuple[bool, ...] = ()

    def fork(self, wanted: Sequence[str] | None = None) -> PolytopicCoefficients:
        """A producer sharing this one's data, computing only the parts ``wanted``."""
        new = object.__new__(PolytopicCoefficients)
        new.__dict__.update(self.__dict__)
        new._wanted = tuple(self._parts if wanted is None else wanted)
        new._vals = None
        new._coefs = {}
        return new

    def locate(self, vals: list[float]) -> tuple[list[float], tuple[bool, ...], list[float]]:
        """Vertex weights, clamping flags and clamped values."""
        w = [1.0]
        clamped = []
        used = []
        for x, (lo, hi, inv) in zip(vals, self._axinfo):
            x, c = clamp(x, lo, hi)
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

    def matrices(self, part: str, w: list[float]) -> tuple[np.ndarray, ...]:
        """``(A, B, C, D)`` of ``part`` at the vertex weights ``w``."""
        stacked, (nx, nu, ny) = self._parts[part]
        v = np.array(w) @ stacked
        a = nx * nx
        b = a + nx * nu
        c = b + ny * nx
        return (v[:a].reshape(nx, nx), v[a:b].reshape(nx, nu), v[b:c].reshape(ny, nx), v[c:].reshape(ny, nu))

    def at(self, vals: list[float]) -> tuple[dict[str, tuple[np.ndarray, ...]], tuple[bool, ...]]:
        """``{part: (A, B, C, D)}`` for the wanted parts and the clamping flags."""
        if vals == self._vals:
            return self._coefs, self._clamped
        w, clamped, _ = self.locate(vals)
        coefs = {part: self.matrices(part, w) for part in self._wanted}
        self._vals = vals
        self._coefs = coefs
        self._clamped = clamped
        return coefs, clamped
