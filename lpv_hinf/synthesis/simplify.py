"""Controller simplification in pole-zero form (the paper's Sec. 3 practice).

A full-order H-infinity controller carries the weights' dynamics and, near the
optimum, very fast poles.  :func:`simplify_controller`

1. removes poles and zeros far above the crossover (replacing each factor by
   its low-frequency value, so the gain below them is kept);
2. cancels pole-zero pairs that nearly coincide;
3. snaps a slow real pole to an integrator (velocity loop: zero steady-state
   error; the weights' ``lambda`` pole becomes ``s = 0``);
4. keeps the result proper and rescales its gain so that ``|K(j w_c)|`` at the
   loop crossover is unchanged.

It returns the simplified controller and a report of every change, so the
caller can show the effect on ``||S||_inf`` and on the link metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from ..errors import SynthesisError
from ..lti.frequency import freqresp
from ..lti.pole_zero import from_zpk, zpk
from ..roots import conjugate_groups

__all__ = ["Simplification", "simplify_controller", "crossover_frequency"]


@dataclass
class Simplification:
    """What :func:`simplify_controller` did."""

    controller: control.TransferFunction
    removed_poles: list[complex] = field(default_factory=list)
    removed_zeros: list[complex] = field(default_factory=list)
    cancelled_pairs: list[tuple[complex, complex]] = field(default_factory=list)
    snapped_to_integrator: list[complex] = field(default_factory=list)
    crossover: float = math.nan
    order_before: int = 0
    order_after: int = 0

    def summary(self) -> dict:
        def c(v: complex) -> list[float]:
            return [float(np.real(v)), float(np.imag(v))]

        return {
            "order_before": self.order_before,
            "order_after": self.order_after,
            "crossover_rad_s": self.crossover,
            "removed_poles": [c(p) for p in self.removed_poles],
            "removed_zeros": [c(z) for z in self.removed_zeros],
            "cancelled_pairs": [[c(p), c(z)] for p, z in self.cancelled_pairs],
            "snapped_to_integrator": [c(p) for p in self.snapped_to_integrator],
        }


def crossover_frequency(L: control.LTI) -> float:
    """Highest frequency at which ``|L(jw)| = 1`` (the loop's crossover) [rad/s]."""
    Ls = control.ss(L)
    poles = np.abs(np.linalg.eigvals(np.asarray(Ls.A))) if Ls.nstates else np.array([1.0])
    w = np.logspace(-3, math.log10(1e3 * max(1.0, float(np.max(poles)))), 4000)
    mag = np.abs(freqresp(Ls, w))
    idx = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    if idx.size == 0:
        raise SynthesisError("the loop gain never crosses 1: no crossover frequency")
    i = idx[-1]
    # log-linear interpolation
    lm0, lm1 = math.log(mag[i]), math.log(mag[i + 1])
    f = -lm0 / (lm1 - lm0)
    return float(math.exp(math.log(w[i]) + f * (math.log(w[i + 1]) - math.log(w[i]))))


def simplify_controller(
    K: control.LTI,
    *,
    crossover: float,
    far_factor: float = 20.0,
    cancel_tol: float = 0.02,
    slow_factor: float = 0.25,
    slow_cancel_tol: float = 0.0,
    snap_factor: float = 0.01,
    integrator: bool = True,
    max_frequency: float | None = None,
    remove_far_zeros: bool = True,
) -> Simplification:
    """Simplify a SISO controller while keeping its crossover behaviour.

    Parameters
    ----------
    K : LTI
        Controller (``u = K e``).
    crossover : float
        Loop crossover frequency [rad/s] (see :func:`crossover_frequency`).
    far_factor : float
        Poles and zeros with ``|.| > far_factor * crossover`` (or above
        ``max_frequency``) are removed.
    cancel_tol : float
        A pole and a zero closer than ``cancel_tol * |pole|`` cancel.
    slow_factor, slow_cancel_tol : float
        A pole and a zero that both lie below ``slow_factor * crossover`` cancel
        when closer than ``slow_cancel_tol * |pole|``.  Such a slow dipole only
        changes the loop gain far below crossover, where it is large anyway, but
        in closed loop it leaves a tail with the time constant of the zero and a
        residue about equal to the pole-zero gap: a few per cent of gap at
        0.05 rad/s is a 20 s creep that wrecks the 2 % settling time.  Whether
        such a pair appears at all also changes from one grid point to the next,
        which breaks coefficient interpolation between them.  Default 0 (off):
        the velocity loop's slow dipole is the disturbance dipole its weights
        put there on purpose; the position loop turns it on.
    snap_factor : float
        A real pole with ``|p| < snap_factor * crossover`` becomes ``s = 0``
        (only when ``integrator`` is True: velocity loop).
    integrator : bool
        Snap the slowest real pole to an integrator.
    max_frequency : float, optional
        Absolute limit (e.g. a fraction of the Nyquist frequency).
    remove_far_zeros : bool
        Apply the two limits above to zeros as well as poles.  A schedule keeps
        its far zeros (False): a zero that leaves for infinity between two grid
        points moves continuously to ``z = -1`` under Tustin, whereas removing it
        once it passes the limit is a jump between neighbouring controllers.  Far
        poles always go (beyond Nyquist they would become lightly damped
        discrete poles near ``z = -1``).
    """
    z, p, k = zpk(K)
    rep = Simplification(controller=control.tf(K), crossover=float(crossover), order_before=len(p))
    wc = float(crossover)
    limit = far_factor * wc
    if max_frequency is not None:
        limit = min(limit, max_frequency)

    def drop(groups: list[np.ndarray], kind: str, gain: float) -> tuple[list[np.ndarray], float]:
        kept = []
        for g in groups:
            if np.min(np.abs(g)) > limit:
                val = float(np.real(np.prod(-g)))
                gain = gain * val if kind == "zero" else gain / val
                (rep.removed_zeros if kind == "zero" else rep.removed_poles).extend(g.tolist())
            else:
                kept.append(g)
        return kept, gain

    zg = conjugate_groups(z)
    if remove_far_zeros:
        zg, k = drop(zg, "zero", k)
    pg, k = drop(conjugate_groups(p), "pole", k)

    # cancel near-coincident pole and zero groups of the same kind (real/real,
    # pair/pair), nearest first, so that conjugate symmetry is kept
    def near_real(g: np.ndarray) -> list[np.ndarray]:
        if g.size == 2 and abs(g[0].imag) < cancel_tol * abs(g[0]):
            return [np.array([complex(g[0].real, 0)]), np.array([complex(g[1].real, 0)])]
        return [g]

    zg = [h for g in zg for h in near_real(g)]
    pg = [h for g in pg for h in near_real(g)]
    while True:
        best = None
        for i, zz in enumerate(zg):
            for j, pp in enumerate(pg):
                if zz.size != pp.size:
                    continue
                d = float(np.max(np.abs(np.sort_complex(zz) - np.sort_complex(pp))))
                mag = float(np.min(np.abs(pp)))
                slow = max(float(np.max(np.abs(pp))), float(np.max(np.abs(zz)))) < slow_factor * wc
                tol = max(cancel_tol, slow_cancel_tol) if slow else cancel_tol
                if d < tol * max(mag, 1e-12) and (best is None or d < best[0]):
                    best = (d, i, j)
        if best is None:
            break
        _, i, j = best
        zz, pp = zg.pop(i), pg.pop(j)
        rep.cancelled_pairs.extend(zip(pp.tolist(), zz.tolist()))
    zl = [r for g in zg for r in g]
    pl = [r for g in pg for r in g]
    pl = [complex(r) for r in pl]
    if integrator and not any(abs(r) == 0.0 for r in pl):
        real_small = [r for r in pl if abs(r.imag) < 1e-12 and abs(r) < snap_factor * wc]
        if real_small:
            r = min(real_small, key=abs)
            pl[pl.index(r)] = 0j
            rep.snapped_to_integrator.append(r)
    # properness: drop the fastest zeros if needed
    while len(zl) > len(pl):
        groups = conjugate_groups(np.array(zl, dtype=complex))
        g = max(groups, key=lambda gg: float(np.min(np.abs(gg))))
        for r in g:
            zl.remove(min(zl, key=lambda x: abs(x - r)))
        rep.removed_zeros.extend(g.tolist())
        k *= float(np.real(np.prod(-g)))
    Ks = from_zpk(np.array(zl), np.array(pl), k)
    # restore |K(j wc)|
    g0 = abs(np.asarray(control.tf(K)(1j * wc)).reshape(()))
    g1 = abs(np.asarray(Ks(1j * wc)).reshape(()))
    if g1 > 0 and np.isfinite(g1):
        Ks = Ks * (g0 / g1)
    rep.controller = control.tf(Ks)
    rep.order_after = len(pl)
    return rep
