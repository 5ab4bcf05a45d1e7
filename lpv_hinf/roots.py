"""Grouping polynomial roots into conjugate pairs and second-order sections.

Shared by the weights (cascade realizations), the simplification and the
discretization, so that every part of the package pairs roots by one rule:
conjugate pairs stay together, real roots are paired with their neighbour in
modulus (slowest with next slowest), and sections are ordered slowest first.
A modulus ``key`` can be given (e.g. the equivalent continuous frequency of
discrete roots).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["conjugate_groups", "sections", "assign_zeros", "discrete_modulus"]

Key = Callable[[np.ndarray], np.ndarray]


def _abs(r: np.ndarray) -> np.ndarray:
    return np.abs(r)


def conjugate_groups(roots: np.ndarray, *, key: Key = _abs, tol: float = 1e-9) -> list[np.ndarray]:
    """Real singletons and conjugate pairs, sorted by ``key`` (default modulus)."""
    r = np.asarray(roots, dtype=complex)
    out: list[np.ndarray] = []
    used = np.zeros(r.size, bool)
    for i in np.argsort(key(r), kind="stable"):
        if used[i]:
            continue
        used[i] = True
        if abs(r[i].imag) > tol * max(1.0, abs(r[i])):
            cand = np.where(used, np.inf, np.abs(r - np.conj(r[i])))
            j = int(np.argmin(cand))
            used[j] = True
            out.append(np.array([r[i], np.conj(r[i])]))
        else:
            out.append(np.array([complex(r[i].real, 0.0)]))
    return out


def sections(roots: np.ndarray, *, key: Key = _abs) -> list[np.ndarray]:
    """Groups of at most two roots: conjugate pairs, then real roots paired by ``key``; slowest first."""
    groups = conjugate_groups(roots, key=key)
    out = [g for g in groups if g.size == 2]
    reals = [g[0] for g in groups if g.size == 1]
    reals.sort(key=lambda x: float(key(np.array([x]))[0]))
    for i in range(0, len(reals) - 1, 2):
        out.append(np.array([reals[i], reals[i + 1]]))
    if len(reals) % 2:
        out.append(np.array([reals[-1]]))
    return sorted(out, key=lambda g: float(np.min(key(g))))


def assign_zeros(
    zero_groups: list[np.ndarray], pole_groups: list[np.ndarray], *, key: Key = _abs
) -> list[np.ndarray]:
    """Distribute zero groups over pole sections (nearest in log-``key``, at most as many zeros as poles).

    Returns the zeros of every pole section (possibly empty); raises ValueError if
    the zeros cannot be placed.
    """

    def lk(g: np.ndarray) -> float:
        return math.log(max(float(np.min(key(g))), 1e-300))

    assigned: list[list[np.ndarray]] = [[] for _ in pole_groups]
    for zg in sorted(zero_groups, key=lambda g: -g.size):
        best = None
        for k, pg in enumerate(pole_groups):
            used = sum(x.size for x in assigned[k])
            if used + zg.size <= pg.size:
                d = abs(lk(zg) - lk(pg))
                if best is None or d < best[0]:
                    best = (d, k)
        if best is None:
            raise ValueError("cannot pair the zeros with the pole sections")
        assigned[best[1]].append(zg)
    return [np.concatenate(a) if a else np.zeros(0, complex) for a in assigned]


def discrete_modulus(Ts: float) -> Key:
    """Key of discrete roots: the modulus of the equivalent continuous root ``ln(z)/Ts``.

    A root at ``z = 0`` (a pure delay) counts as infinitely fast.
    """

    def key(r: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=complex)
        out = np.full(r.shape, np.inf)
        nz = np.abs(r) > 0
        out[nz] = np.abs(np.log(r[nz]) / Ts)
        return out

    return key
