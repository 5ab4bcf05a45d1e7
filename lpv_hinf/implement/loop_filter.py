"""The per-loop runtime filter: feedback, reference prefilter, saturation and anti-windup.

One :class:`LoopFilter` runs one loop's control law ``u = C (F r - y)`` sample by
sample, whatever produced its coefficients.  It carries

* the feedback controller ``C`` as a *kernel*: :class:`SosKernel` (a cascade of
  biquads in direct form II transposed, gridded tables) or :class:`StateSpaceKernel`
  (``x' = A x + B e``, ``u = C x + D e``, polytopic tables);
* the reference prefilter ``F`` (``None`` when the loop has none):
  :class:`IncrementalSosKernel` (unit-DC sections in incremental form) or a
  :class:`StateSpaceKernel`; it starts at rest for the first reference it sees (or
  the one given to :meth:`LoopFilter.reset`), so switching on makes no bump;
* the controller state (kept when the coefficients change: bumpless) and the
  conditional-integration anti-windup, written once in :meth:`LoopFilter.settle`
  and :func:`saturate`.

Every kernel takes its coefficients from the ``coefs`` object a coefficient
producer returns for the current parameters (:mod:`lpv_hinf.implement.coefficients`):
the SOS kernels read a flat list of interpolated section coefficients at their
offset, the state-space kernels read their interpolated matrices by name.  The
filter does not know which producer made them.

The SOS kernels are straight-line Python functions generated for the kernel's
section count and offset (no loop, constant indices): the same arithmetic, in the
same order, as the reference loops :func:`sos_run`, :func:`sos_free` and
:func:`prefilter_run`, which document it (and against which the tests check them).

Anti-windup (conditional integration): when the unlimited output exceeds the limit
in direction ``d`` (+1 or -1), a filter keeps its candidate state only if that does
not move its controller's free output (the output for a zero input) further in
direction ``d``; otherwise it keeps its old state for this sample.  A cascade
applies the velocity loop's ``d`` to the position loop as well.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "LoopFilter",
    "SosKernel",
    "IncrementalSosKernel",
    "StateSpaceKernel",
    "saturate",
    "sos_run",
    "sos_free",
    "prefilter_run",
]


# ---------------------------------------------------------------------- reference loops


def sos_run(c: Sequence[float], off: int, s: Sequence[float], x: float) -> tuple[float, list[float]]:
    """One sample of a DF2T biquad cascade: output and the candidate next state.

    ``c[off:]`` holds (at least) six coefficients ``b0 b1 b2 1 a1 a2`` per section,
    ``s`` the states ``(s1, s2)`` of every section (``len(s) // 2`` sections).
    ``y = b0 x + s1``, ``s1' = b1 x - a1 y + s2``, ``s2' = b2 x - a2 y``; the output
    of a section is the input of the next.
    """
    ns: list[float] = []
    j = off
    for k in range(0, len(s), 2):
        y = c[j] * x + s[k]
        ns.append(c[j + 1] * x - c[j + 4] * y + s[k + 1])
        ns.append(c[j + 2] * x - c[j + 5] * y)
        x = y
        j += 6
    return x, ns


def sos_free(c: Sequence[float], off: int, s: Sequence[float]) -> float:
    """Output of the cascade from state ``s`` for a zero input (``v = b0 v + s1``)."""
    v = 0.0
    j = off
    for k in range(0, len(s), 2):
        v = c[j] * v + s[k]
        j += 6
    return v


def prefilter_run(c: Sequence[float], off: int, s: Sequence[float], x: float) -> tuple[float, list[float]]:
    """One sample of a unit-DC prefilter cascade in incremental form: output and next state.

    Per section (coefficients ``b0 b1 b2 1 a1 a2`` at ``c[j:]``, states ``s1, s2,
    x_prev``): ``d = x - x_prev``, ``h = c0 d + s1``, ``s1' = c1 d - a1 h + s2``,
    ``s2' = -a2 h``, ``x_prev' = x``, output ``x + h``, with ``c0 = b0 - 1`` and
    ``c1 = b0 + b1 - 1 - a1``: the section ``F_k = 1 + (1 - z^-1) H_k``.
    """
    ns: list[float] = []
    j = off
    for k in range(0, len(s), 3):
        b0 = c[j]
        a1 = c[j + 4]
        d = x - s[k + 2]
        h = (b0 - 1.0) * d + s[k]
        ns.append((b0 + c[j + 1] - 1.0 - a1) * d - a1 * h + s[k + 1])
        ns.append(-c[j + 5] * h)
        ns.append(x)
        x = x + h
        j += 6
    return x, ns


# ---------------------------------------------------------------------- generated kernels


def _compile(name: str, lines: list[str]) -> Callable[..., Any]:
    scope: dict[str, Any] = {}
    exec(compile("\n".join(lines), f"<lpv_hinf {name}>", "exec"), scope)
    return scope[name]


def _unpack(prefix: str, n: int) -> str:
    """Unpacking targets ``s0, s1, ...,`` (``[]`` for none: the state must be empty)."""
    return ", ".join(f"{prefix}{k}" for k in range(n)) + "," if n else "[]"


def _gen_sos_run(off: int, n: int) -> Callable[[Sequence[float], Sequence[float], float], tuple]:
    """:func:`sos_run` for ``n`` sections at offset ``off``, unrolled."""
    lines = ["def sos_run(c, s, x):", f"    {_unpack('s', 2 * n)} = s"]
    for i in range(n):
        j = off + 6 * i
        lines += [
            f"    y = c[{j}] * x + s{2 * i}",
            f"    n{2 * i} = c[{j + 1}] * x - c[{j + 4}] * y + s{2 * i + 1}",
            f"    n{2 * i + 1} = c[{j + 2}] * x - c[{j + 5}] * y",
            "    x = y",
        ]
    lines.append(f"    return x, [{', '.join(f'n{k}' for k in range(2 * n))}]")
    return _compile("sos_run", lines)


def _gen_sos_free(off: int, n: int) -> Callable[[Sequence[float], Sequence[float]], float]:
    """:func:`sos_free` for ``n`` sections at offset ``off``, unrolled."""
    lines = ["def sos_free(c, s):", "    v = 0.0"]
    lines += [f"    v = c[{off + 6 * i}] * v + s[{2 * i}]" for i in range(n)]
    lines.append("    return v")
    return _compile("sos_free", lines)


def _gen_prefilter_run(off: int, n: int) -> Callable[[Sequence[float], Sequence[float], float], tuple]:
    """:func:`prefilter_run` for ``n`` sections at offset ``off``, unrolled."""
    lines = ["def prefilter_run(c, s, x):", f"    {_unpack('s', 3 * n)} = s"]
    for i in range(n):
        j = off + 6 * i
        k = 3 * i
        lines += [
            f"    b0 = c[{j}]",
            f"    a1 = c[{j + 4}]",
            f"    d = x - s{k + 2}",
            f"    h = (b0 - 1.0) * d + s{k}",
            f"    n{k} = (b0 + c[{j + 1}] - 1.0 - a1) * d - a1 * h + s{k + 1}",
            f"    n{k + 1} = -c[{j + 5}] * h",
            f"    n{k + 2} = x",
            "    x = x + h",
        ]
    lines.append(f"    return x, [{', '.join(f'n{k}' for k in range(3 * n))}]")
    return _compile("prefilter_run", lines)


class SosKernel:
    """Feedback controller as a DF2T cascade of ``n_sections`` biquads (gridded tables).

    Parameters
    ----------
    offset : int
        Index of the first section's ``b0`` in the flat coefficient list.
    n_sections : int
        Number of sections (at least 1).
    """

    shape = (-1, 2)

    def __init__(self, offset: int, n_sections: int) -> None:
        self.offset = int(offset)
        self.n_sections = int(n_sections)
        self.n_states = 2 * self.n_sections
        self.run = _gen_sos_run(self.offset, self.n_sections)
        self._free = _gen_sos_free(self.offset, self.n_sections)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.offset, self.n_sections))

    def zero(self) -> list[float]:
        """The state at rest."""
        return [0.0] * self.n_states

    def load(self, values: np.ndarray) -> list[float]:
        """A state from ``n_states`` float64 values."""
        return values.tolist()

    def moves(self, c: Sequence[float], s: Sequence[float], ns: Sequence[float], d: float) -> bool:
        """Whether going from state ``s`` to ``ns`` moves the free output in direction ``d``."""
        free = self._free
        return free(c, ns) > free(c, s) if d > 0.0 else free(c, ns) < free(c, s)


class IncrementalSosKernel:
    """Reference prefilter as unit-DC sections in incremental form (gridded tables).

    The state holds ``(s1, s2, x_prev)`` per section; at rest for a constant input
    ``r`` it is ``(0, 0, r)`` whatever the coefficients (see :func:`prefilter_run`).
    """

    shape = (-1, 3)

    def __init__(self, offset: int, n_sections: int) -> None:
        self.offset = int(offset)
        self.n_sections = int(n_sections)
        self.n_states = 3 * self.n_sections
        self.run = _gen_prefilter_run(self.offset, self.n_sections)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.offset, self.n_sections))

    def rest(self, c: Any, r: float) -> list[float]:
        """The state at rest for the constant input ``r`` (every section passes ``r``)."""
        return [0.0, 0.0, float(r)] * self.n_sections


class StateSpaceKernel:
    """A single-input single-output discrete state-space filter (polytopic tables).

    Parameters
    ----------
    key : str
        Name of its interpolated matrices ``(A, B, C, D)`` in the ``coefs`` mapping.
    n_states : int
        Order of the filter.
    """

    shape = (-1,)

    def __init__(self, key: str, n_states: int) -> None:
        self.key = key
        self.n_states = int(n_states)

    def zero(self) -> np.ndarray:
        """The state at rest."""
        return np.zeros(self.n_states)

    def load(self, values: np.ndarray) -> np.ndarray:
        """A state from ``n_states`` float64 values."""
        return values.copy()

    def run(self, coefs: Any, s: np.ndarray, x: float) -> tuple[float, np.ndarray]:
        """Output ``C s + D x`` and next state ``A s + B x``."""
        A, B, C, D = coefs[self.key]
        return float(C[0] @ s + D[0, 0] * x), A @ s + B[:, 0] * x

    def moves(self, coefs: Any, s: np.ndarray, ns: np.ndarray, d: float) -> bool:
        """Whether going from ``s`` to ``ns`` moves the free output ``C x`` in direction ``d``."""
        return d * float(coefs[self.key][2][0] @ (ns - s)) > 0.0

    def rest(self, coefs: Any, r: float) -> np.ndarray:
        """The state at rest for the constant input ``r``: ``(I - A)^-1 B r``."""
        A, B = coefs[self.key][:2]
        n = A.shape[0]
        if n == 0:
            return np.zeros(0)
        return np.linalg.solve(np.eye(n) - A, B[:, 0] * float(r))


# ---------------------------------------------------------------------- the filter


class LoopFilter:
    """One loop's control law ``u = C (F r - y)`` with state, prefilter and anti-windup.

    Parameters
    ----------
    feedback : SosKernel or StateSpaceKernel
        The controller ``C``.
    prefilter : IncrementalSosKernel, StateSpaceKernel or None
        The reference prefilter ``F`` (None: ``F = 1``, skipped).
    anti_windup : bool
        Conditional integration when the output saturates (:meth:`settle`).

    Notes
    -----
    A sample is :meth:`reference` (``F r``, optional), :meth:`propose` (the
    unlimited output and the candidate state) and then either :meth:`commit` or
    :meth:`settle` with the saturation direction; :func:`saturate` does the last
    step for a set of filters sharing one output limit.
    """

    def __init__(self, feedback: Any, prefilter: Any | None, *, anti_windup: bool = True) -> None:
        self.feedback = feedback
        self.prefilter = prefilter
        self.anti_windup = bool(anti_windup)
        self._run = feedback.run
        self._pf_run = None if prefilter is None else prefilter.run
        self.reset()

    def __getstate__(self) -> dict[str, Any]:
        # the kernels' generated functions are rebuilt from the kernels, not pickled
        return {k: v for k, v in self.__dict__.items() if k not in ("_run", "_pf_run")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._run = self.feedback.run
        self._pf_run = None if self.prefilter is None else self.prefilter.run

    def reset(self, reference: float | None = None) -> None:
        """Zero the controller state; restart the prefilter (at rest for ``reference``,
        default: the first reference it is given)."""
        self.state = self.feedback.zero()
        self.next_state = self.state
        self.prefilter_state: Any = None
        self.start = None if reference is None else float(reference)

    def reference(self, coefs: Any, r: float) -> float:
        """``F r`` for this sample (updates the prefilter state); ``r`` without a prefilter."""
        run = self._pf_run
        if run is None:
            return r
        sf = self.prefilter_state
        if sf is None:
            sf = self.prefilter.rest(coefs, r if self.start is None else self.start)
        r, self.prefilter_state = run(coefs, sf, r)
        return r

    def propose(self, coefs: Any, e: float) -> float:
        """The unlimited controller output for the error ``e``; keeps the candidate state."""
        u, self.next_state = self._run(coefs, self.state, e)
        return u

    def commit(self) -> None:
        """Take the candidate state (the output was not limited)."""
        self.state = self.next_state

    def settle(self, coefs: Any, d: float) -> None:
        """The output saturated in direction ``d``: take the candidate state unless the
        anti-windup holds it (it would move the free output further in direction ``d``)."""
        if not (self.anti_windup and self.feedback.moves(coefs, self.state, self.next_state, d)):
            self.state = self.next_state

    def state_array(self) -> np.ndarray:
        """Copy of the controller state as float64 (``(n_sections, 2)`` or ``(nx,)``)."""
        return np.array(self.state, dtype=np.float64).reshape(self.feedback.shape)

    def load_state(self, values: np.ndarray) -> None:
        """Set the controller state from ``n_states`` float64 values."""
        self.state = self.feedback.load(values)

    def prefilter_array(self) -> np.ndarray | None:
        """Copy of the prefilter state, None before the first reference or without one."""
        if self.prefilter_state is None:
            return None
        return np.array(self.prefilter_state, dtype=np.float64).reshape(self.prefilter.shape)


def saturate(u: float, limit: float | None, coefs: Any, filters: Sequence[LoopFilter]) -> tuple[float, bool]:
    """Limit ``u`` to ``±limit`` and end the sample of ``filters`` (the anti-windup, once).

    Returns
    -------
    tuple (float, bool)
        The limited output and whether it saturated.  Unlimited: every filter
        commits its candidate state; saturated in direction ``d``: every filter
        settles with ``d`` (:meth:`LoopFilter.settle`).
    """
    if limit is not None and (u > limit or u < -limit):
        d = 1.0 if u > limit else -1.0
        for f in filters:
            f.settle(coefs, d)
        return d * limit, True
    for f in filters:
        f.state = f.next_state
    return u, False
