"""Fast stability and disk-margin figures of the discrete cascade for many plants, one controller.

The uncertainty-box search of ``lpv-hinf verify`` (:func:`lpv_hinf.analysis.verify.box_search`)
keeps the controllers of a grid point fixed and evaluates some seventy plants
around it.  Building both closed loops with python-control and computing each
disk margin with the checked H-infinity norm (AB13DD and a frequency sweep) costs
about 0.2 s per plant; most of that is spent again on the controllers, which do
not change.  :class:`BoxLoopFigures` does the same computation with the
controller parts done once:

* the spectral radius of each discrete closed loop from its state matrix,
  assembled here from the zero-order-hold plant and the controllers' matrices
  (the same loops as :func:`~lpv_hinf.analysis.loops.velocity_loop` and
  :func:`~lpv_hinf.analysis.loops.position_loop`, ``u = C_v (F_v r_v - omega_m)``,
  ``r_v = C_p (theta_ref - theta_m)``);
* the balanced disk margin ``1 / max_w |S - 1/2|`` of each loop, with ``L`` from
  frequency responses: the controllers' responses on a fixed grid are computed
  once, the plant's (four states) per evaluation, plus points packed around every
  lightly damped closed-loop pole (where the peak of ``|S|`` sits) and a
  safeguarded parabolic refinement of the largest local maxima.

The figures agree with the full computation to about 1e-9 (tests/test_verify.py);
the box search uses them to find the worst plant and then re-measures that plant
with the full computation, which is what it reports.
"""

from __future__ import annotations

import math

import control
import numpy as np
import scipy.linalg as sla

from ..model.axis import AxisParameters, axis_ss
from .verify_records import LoopRobustness

__all__ = ["BoxLoopFigures"]

_EIG_COND_LIMIT = 1e8
_GOLDEN = 0.5 * (math.sqrt(5.0) - 1.0)


class _Response:
    """``C (z I - A)^-1 B + D`` (single input, any number of outputs) at many ``z``.

    From the eigendecomposition of ``A`` when its eigenvectors are well
    conditioned, otherwise by batched solves.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> None:
        self.A = np.asarray(A, float)
        self.B = np.asarray(B, float).reshape(-1, 1)
        self.C = np.atleast_2d(np.asarray(C, float))
        self.D = np.asarray(D, float).reshape(-1)
        n = self.A.shape[0]
        self.modal = None
        if n:
            lam, V = np.linalg.eig(self.A)
            if np.linalg.cond(V) <= _EIG_COND_LIMIT:
                self.modal = (lam, self.C @ V, np.linalg.solve(V, self.B.astype(complex))[:, 0])

    def at(self, z: np.ndarray) -> np.ndarray:
        """Responses at ``z`` (1-D complex): shape ``(n_outputs, z.size)``."""
        n = self.A.shape[0]
        if n == 0:
            return np.repeat(self.D.astype(complex)[:, None], z.size, axis=1)
        if self.modal is not None:
            lam, cv, vb = self.modal
            return cv @ (vb[:, None] / (z[None, :] - lam[:, None])) + self.D[:, None]
        M = z[:, None, None] * np.eye(n)[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.B.astype(complex), (z.size, n, 1)))[:, :, 0]
        return self.C @ x.T + self.D[:, None]


def _matrices(sys: control.StateSpace | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(A, B (n,), C (n,), D)`` of a SISO system; a static unit gain for None."""
    if sys is None:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), 1.0
    s = control.ss(sys)
    A = np.asarray(s.A, float)
    n = A.shape[0]
    return (
        A,
        np.asarray(s.B, float).reshape(n),
        np.asarray(s.C, float).reshape(n),
        float(np.asarray(s.D, float).reshape(())),
    )


class BoxLoopFigures:
    """Spectral radii and disk margins of both discrete loops for plants around one grid point.

    Parameters
    ----------
    Cv, Cp : control.StateSpace
        The discrete velocity and position controllers (sample time ``Ts``).
    Ts : float
        Sample time [s].
    Fv : control.StateSpace, optional
        The discrete velocity prefilter, inside the position loop (None: ``F = 1``).
    n_grid : int
        Points of the fixed logarithmic frequency grid (up to the Nyquist frequency).

    Calling the object with an :class:`~lpv_hinf.model.axis.AxisParameters`
    returns a :class:`~lpv_hinf.analysis.verify_records.LoopRobustness` (spectral radius and
    disk margin of both loops, margin 0 for an unstable loop), the record of the full
    evaluation in :mod:`lpv_hinf.analysis.verify`.
    """

    def __init__(
        self,
        Cv: control.StateSpace,
        Cp: control.StateSpace,
        Ts: float,
        Fv: control.StateSpace | None = None,
        *,
        n_grid: int = 3000,
    ) -> None:
        self.Ts = float(Ts)
        self.nyquist = math.pi / self.Ts
        self.cv, self.cp, self.fv = _matrices(Cv), _matrices(Cp), _matrices(Fv)
        self._resp = [_Response(A, B, C, [D]) for A, B, C, D in (self.cv, self.cp, self.fv)]
        self.w = np.logspace(-3.0, math.log10(0.9999 * self.nyquist), n_grid)
        self._zgrid = np.exp(1j * self.w * self.Ts)
        self._ctrl_grid = self._controllers(self._zgrid)

    # -- pieces ------------------------------------------------------------------

    def _controllers(self, z: np.ndarray) -> np.ndarray:
        """Rows: ``C_v(z)``, ``C_p(z)``, ``F_v(z)``."""
        return np.vstack([r.at(z)[0] for r in self._resp])

    def _plant(self, axis: AxisParameters) -> tuple[np.ndarray, np.ndarray]:
        """ZOH model of ``[omega_m, omega_l, delta, theta_m]`` driven by the current."""
        G = axis_ss(axis)
        A3, B3, C3 = (np.asarray(m, float) for m in (G.A, G.B, G.C))
        M = np.zeros((5, 5))
        M[:3, :3] = A3
        M[3, :3] = C3[0]
        M[:3, 4] = B3[:, 0]
        E = sla.expm(M * self.Ts)
        return E[:4, :4], E[:4, 4]

    def _closed_loops(self, Ad: np.ndarray, Bd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State matrices of the velocity loop and of the position loop (reference inputs at zero)."""
        Ac, Bc, Cc, Dc = self.cv
        Aq, Bq, Cq, Dq = self.cp
        Af, Bf, Cf, Df = self.fv
        nc, nq, nf = Ac.shape[0], Aq.shape[0], Af.shape[0]
        # velocity loop: x = [plant (3), Cv]; e = -omega_m
        A3, b3 = Ad[:3, :3], Bd[:3]
        cw3 = np.array([1.0, 0.0, 0.0])
        Av = np.zeros((3 + nc, 3 + nc))
        Av[:3, :3] = A3 - Dc * np.outer(b3, cw3)
        Av[:3, 3:] = np.outer(b3, Cc)
        Av[3:, :3] = -np.outer(Bc, cw3)
        Av[3:, 3:] = Ac
        # position loop: x = [plant (4), Cv, Fv, Cp]; every signal as a row over the state
        n = 4 + nc + nf + nq
        sc, sf, sq = slice(4, 4 + nc), slice(4 + nc, 4 + nc + nf), slice(4 + nc + nf, n)
        cw, ct = np.zeros(n), np.zeros(n)
        cw[0], ct[3] = 1.0, 1.0
        e_p = -ct
        r_v = Dq * e_p
        r_v[sq] += Cq
        f_out = Df * r_v
        f_out[sf] += Cf
        e_v = f_out - cw
        u = Dc * e_v
        u[sc] += Cc
        Ap = np.zeros((n, n))
        Ap[:4, :4] = Ad
        Ap[:4] += np.outer(Bd, u)
        Ap[sc, sc] = Ac
        Ap[sc] += np.outer(Bc, e_v)
        Ap[sf, sf] = Af
        Ap[sf] += np.outer(Bf, r_v)
        Ap[sq, sq] = Aq
        Ap[sq] += np.outer(Bq, e_p)
        return Av, Ap

    def _extra_frequencies(self, poles: np.ndarray) -> np.ndarray:
        """41 points in ``omega_n (1 +- 6 zeta)`` around every closed-loop pole with ``zeta < 0.5``."""
        p = poles[np.abs(poles) > 0]
        s = np.log(p.astype(complex)) / self.Ts
        wn = np.abs(s)
        keep = wn > 1e-9
        s, wn = s[keep], wn[keep]
        zeta = -s.real / wn
        sel = zeta < 0.5
        if not np.any(sel):
            return np.zeros(0)
        off = np.linspace(-6.0, 6.0, 41)
        w = (wn[sel, None] * (1.0 + np.maximum(zeta[sel], 1e-7)[:, None] * off[None, :])).reshape(-1)
        return w[(w > 0) & (w < self.nyquist)]

    def _s_half(self, loop: str, z: np.ndarray, ctrl: np.ndarray, plant: _Response) -> np.ndarray:
        """``|S - 1/2|`` of ``loop`` at ``z`` (controller responses ``ctrl``)."""
        G = plant.at(z)
        Lv = ctrl[0] * G[0]
        if loop == "velocity":
            L = Lv
        else:
            L = ctrl[1] * ctrl[2] * ctrl[0] * G[1] / (1.0 + Lv)
        with np.errstate(all="ignore"):
            v = np.abs(1.0 / (1.0 + L) - 0.5)
        return np.where(np.isfinite(v), v, 0.0)

    def _peak(self, loop: str, poles: np.ndarray, plant: _Response) -> float:
        """``max_w |S - 1/2|``: fixed grid, points around the poles, largest local maxima refined."""
        extra = self._extra_frequencies(poles)
        w = np.concatenate([self.w, extra])
        ctrl = np.hstack([self._ctrl_grid, self._controllers(np.exp(1j * extra * self.Ts))])
        order = np.argsort(w)
        w, ctrl = w[order], ctrl[:, order]
        g = self._s_half(loop, np.exp(1j * w * self.Ts), ctrl, plant)
        peak = float(np.max(g))
        inner = np.nonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:]))[0] + 1
        cand = inner[np.argsort(g[inner])[::-1][:8]]
        if cand.size == 0:
            return peak
        a, m, b = w[cand - 1], w[cand], w[cand + 1]
        fa, fm, fb = g[cand - 1], g[cand], g[cand + 1]

        def f(x: np.ndarray) -> np.ndarray:
            z = np.exp(1j * x * self.Ts)
            return self._s_half(loop, z, self._controllers(z), plant)

        # safeguarded successive parabolic interpolation on brackets a < m < b, f(m) >= f(a), f(b)
        quiet = 0
        for _ in range(30):
            with np.errstate(all="ignore"):
                p = (m - a) ** 2 * (fm - fb) - (m - b) ** 2 * (fm - fa)
                q = (m - a) * (fm - fb) - (m - b) * (fm - fa)
                x = m - 0.5 * p / q
            golden = np.where(b - m > m - a, m + (1.0 - _GOLDEN) * (b - m), m - (1.0 - _GOLDEN) * (m - a))
            tiny = 1e-3 * (b - a)
            bad = ~np.isfinite(x) | (x <= a + tiny) | (x >= b - tiny) | (np.abs(x - m) < tiny)
            x = np.where(bad, golden, x)
            fx = f(x)
            right = x > m
            up = fx >= fm
            # x right of m: a better x becomes the middle (a <- m), a worse one the right end (b <- x)
            a_new = np.where(right & up, m, np.where(~right & ~up, x, a))
            b_new = np.where(~right & up, m, np.where(right & ~up, x, b))
            fa_new = np.where(right & up, fm, np.where(~right & ~up, fx, fa))
            fb_new = np.where(~right & up, fm, np.where(right & ~up, fx, fb))
            gain = float(np.max((np.where(up, fx, fm) - fm) / fm))
            m, fm = np.where(up, x, m), np.where(up, fx, fm)
            a, b, fa, fb = a_new, b_new, fa_new, fb_new
            quiet = quiet + 1 if gain <= 1e-13 else 0
            if quiet == 2 or np.all(b - a <= 1e-9 * b):  # the peaks no longer move
                break
        return max(peak, float(np.max(fm)))

    # -- the figures -------------------------------------------------------------

    def __call__(self, axis: AxisParameters) -> LoopRobustness:
        Ad, Bd = self._plant(axis)
        Av, Ap = self._closed_loops(Ad, Bd)
        plant = _Response(Ad, Bd, np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]), [0.0, 0.0])
        out: list[float] = []
        for loop, A in (("velocity", Av), ("position", Ap)):
            poles = np.linalg.eigvals(A)
            rho = float(np.max(np.abs(poles)))
            out += [rho, 1.0 / self._peak(loop, poles, plant) if rho < 1.0 else 0.0]
        return LoopRobustness(*out)
