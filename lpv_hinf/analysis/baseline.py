"""The PI yardsticks: the controllers most users would otherwise pick.

Two PIs stand beside every H-infinity design (docs/metrics.md):

* the **reference-tuned PI** (:func:`tune_pi`): the best reference step under
  the design's targets, what a user tuning a PI by hand would get;
* the **robust PI** (:func:`tune_robust_pi`): the PI with the lowest load IAE
  (until recovery) among those at least as damped (``zeta_min``), as robust
  (disk margin) and no noisier (peak gain from measurement noise to current,
  up to the Nyquist frequency) as the H-infinity loop it is compared with: the
  yardstick for disturbance rejection at equal robustness.

Both also run with setpoint weighting, ``u = kp (b r - y) + kp ki int(r - y)``,
which is a two-degrees-of-freedom controller ``u = C (F r - y)`` with the
prefilter ``F(s) = (b s + ki) / (s + ki)`` (:func:`setpoint_prefilter`);
``b`` is tuned for the reference step (:func:`tune_setpoint_weight`).

A PI velocity controller ``C(s) = kp (1 + ki / s)`` (``kp`` in A s/rad, ``ki``
in rad/s) and a proportional position controller ``kp_pos`` (1/s), each tuned
by numerical optimization (Nelder-Mead on the logarithms of the gains) for the
*same reference targets* as the H-infinity design: the integral of
time-weighted absolute link error of the reference step, with penalties for
motor or link overshoot above the spec and for closed-loop damping below
``zeta_floor``.  Load rejection is deliberately not part of the objective:
that is what a user tuning a PI for the reference step gets, and the honest
yardstick for the H-infinity design's load-disturbance rejection.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize

from ..errors import LpvHinfError
from ..model.axis import AxisParameters
from ..synthesis.specs import TimeSpecs
from .loops import velocity_loop
from .metrics import (
    HORIZON_TIME_CONSTANTS,
    IAE_WINDOW,
    MAX_HORIZON,
    RECOVERY_FRACTION,
    damping_of,
    disk_margin,
    load_metrics,
    noise_gain,
    simulate,
    step_metrics,
    step_response,
    zeta_min,
)

__all__ = [
    "PIBaseline",
    "RobustPI",
    "pi_controller",
    "setpoint_prefilter",
    "tune_pi",
    "tune_position_p",
    "tune_robust_pi",
    "tune_setpoint_weight",
]


@dataclass(frozen=True)
class PIBaseline:
    kp: float
    ki: float
    kp_position: float
    cost: float

    @property
    def velocity(self) -> control.TransferFunction:
        return pi_controller(self.kp, self.ki)

    @property
    def position(self) -> control.TransferFunction:
        return control.tf([self.kp_position], [1.0])


def pi_controller(kp: float, ki: float) -> control.TransferFunction:
    """``kp (1 + ki/s) = kp (s + ki) / s``."""
    return control.tf([kp, kp * ki], [1.0, 0.0])


def setpoint_prefilter(ki: float, b: float) -> control.TransferFunction:
    """Prefilter ``F = (b s + ki) / (s + ki)`` equivalent to setpoint weight ``b`` on a PI.

    With ``C = kp (s + ki) / s``, ``C F = kp (b s + ki) / s``: the proportional
    path sees ``b r - y`` and the integral path ``r - y``.  ``F(0) = 1``.
    """
    return control.tf([b, ki], [1.0, ki])


def _reference_cost(loop, ref: str, link: str, specs: TimeSpecs, zeta_floor: float, t_end: float) -> float:
    """ITAE of the link (normalized by the horizon) plus overshoot and damping penalties."""
    if np.max(np.linalg.eigvals(np.asarray(loop.sys.A)).real) >= 0:
        return 1e6
    t, y = simulate(loop.sys, 0, t_end, dt=5e-4)
    yl = y[loop.index(link)]
    ym = y[loop.index(ref)]
    h = t[1] - t[0]
    itae = float(np.sum(t * np.abs(1.0 - yl)) * h)
    mm = step_metrics(t, ym)
    ml = step_metrics(t, yl)
    z, _ = zeta_min(loop.sys)
    pen = 10.0 * max(0.0, ml.overshoot - specs.overshoot) + 10.0 * max(0.0, mm.overshoot - specs.overshoot)
    pen += 1.0 * max(0.0, zeta_floor - z)
    return itae / t_end + pen


class _StepCost:
    """The reference cost of :func:`_reference_cost` for the PI and P loops of one axis, fast.

    The closed loops are assembled here from the axis's state matrices (the
    same loops as :func:`~lpv_hinf.analysis.loops.velocity_loop` and
    :func:`~lpv_hinf.analysis.loops.position_loop` with ``F = 1``), so a cost
    evaluation is one eigendecomposition and one exact step response
    (:func:`~lpv_hinf.analysis.metrics.step_response`) with no python-control
    model built per evaluation.  The numbers equal those of :func:`_reference_cost`
    on the loops of :mod:`lpv_hinf.analysis.loops` to rounding (tests/test_baseline.py).
    """

    def __init__(self, axis: AxisParameters, specs: TimeSpecs, zeta_floor: float, t_end: float) -> None:
        from ..model.axis import axis_ss

        G = axis_ss(axis)
        self.A3, self.B3, self.C3 = (np.asarray(m, float) for m in (G.A, G.B, G.C))
        self.Kr = axis.gear_ratio
        self.specs, self.zeta_floor, self.t_end = specs, zeta_floor, t_end

    def _cost(self, A: np.ndarray, b: np.ndarray, c_ref: np.ndarray, c_link: np.ndarray) -> float:
        poles, V = np.linalg.eig(A)
        if np.max(poles.real) >= 0:
            return 1e6
        h = 5e-4
        t = np.arange(int(round(self.t_end / h)) + 1) * h
        Cm = np.vstack([c_ref, c_link])
        if np.linalg.cond(V) <= 1e6:  # the modal step response of metrics.step_response (exp - 1: faster)
            vb = np.linalg.solve(V, b.astype(complex))
            small = np.abs(poles) < 1e-14
            with np.errstate(all="ignore"):
                g = np.where(
                    small[:, None],
                    t[None, :],
                    (np.exp(poles[:, None] * t[None, :]) - 1.0) / np.where(small, 1.0, poles)[:, None],
                )
            ym, yl = ((Cm @ V) * vb[None, :] @ g).real
        else:
            sys = control.ss(A, b.reshape(-1, 1), Cm, np.zeros((2, 1)))
            ym, yl = step_response(sys, 0, t)
        if not (np.all(np.isfinite(ym)) and np.all(np.isfinite(yl))):
            return math.inf
        itae = float(np.sum(t * np.abs(1.0 - yl)) * (t[1] - t[0]))
        # overshoot about the reference 1 (as step_metrics)
        om, ol = max(0.0, float(ym.max()) - 1.0), max(0.0, float(yl.max()) - 1.0)
        z = float(np.min(damping_of(poles)[0]))
        sp = self.specs
        pen = 10.0 * max(0.0, ol - sp.overshoot) + 10.0 * max(0.0, om - sp.overshoot)
        pen += 1.0 * max(0.0, self.zeta_floor - z)
        return itae / self.t_end + pen

    def velocity(self, kp: float, ki: float) -> float:
        """Cost of the PI velocity loop ``u = kp (e + ki int e)``, ``e = r - omega_m``."""
        A3, b3, C3 = self.A3, self.B3[:, 0], self.C3
        cw = C3[0]
        A = np.zeros((4, 4))
        A[:3, :3] = A3 - kp * np.outer(b3, cw)
        A[:3, 3] = kp * ki * b3
        A[3, :3] = -cw
        b = np.concatenate([kp * b3, [1.0]])
        return self._cost(A, b, np.concatenate([cw, [0.0]]), np.concatenate([C3[1], [0.0]]))

    def position(self, cv: tuple[np.ndarray, np.ndarray, np.ndarray, float], k: float) -> float:
        """Cost of the position loop ``omega_ref = k (theta_ref - theta_m)`` around the velocity
        controller ``cv = (A, B, C, D)``."""
        Ac, Bc, Cc, Dc = cv
        nc = Ac.shape[0]
        A4 = np.zeros((4, 4))
        A4[:3, :3] = self.A3
        A4[3, :3] = self.C3[0]
        b4 = np.concatenate([self.B3[:, 0], [0.0]])
        cw = np.array([1.0, 0.0, 0.0, 0.0])
        ct = np.array([0.0, 0.0, 0.0, 1.0])
        e = -(k * ct + cw)  # e_v = k (theta_ref - theta_m) - omega_m, without the reference
        A = np.zeros((4 + nc, 4 + nc))
        A[:4, :4] = A4 + Dc * np.outer(b4, e)
        A[:4, 4:] = np.outer(b4, Cc)
        A[4:, :4] = np.outer(Bc, e)
        A[4:, 4:] = Ac
        b = k * np.concatenate([Dc * b4, Bc])
        c_link = np.concatenate([[0.0, 0.0, -self.Kr, 1.0], np.zeros(nc)])
        return self._cost(A, b, np.concatenate([ct, np.zeros(nc)]), c_link)


@functools.lru_cache(maxsize=64)
def tune_pi(
    axis: AxisParameters,
    specs: TimeSpecs,
    *,
    zeta_floor: float = 0.3,
    x0: tuple[float, float] | None = None,
) -> tuple[float, float, float]:
    """Tune ``(kp, ki)`` of the velocity PI for the reference step.

    The start point puts the rigid-body crossover ``kp Kt / (Jm + Jl/Kr^2)`` at
    the target bandwidth ``2.2 / rise_time`` and the PI zero a decade below it.
    The result is a pure function of its (hashable) arguments and is cached: one
    design asks for the same axis's reference PI several times (its noise budget, the
    prefilter targets, the position yardstick and the baseline).

    Returns
    -------
    kp, ki, cost
    """
    J = axis.motor_inertia + axis.link_inertia / axis.gear_ratio**2
    wb = 2.2 / specs.rise_time
    if x0 is None:
        x0 = (wb * J / axis.torque_constant, wb / 10.0)
    t_end = max(1.0, 8.0 * specs.settling_time)
    cost = _StepCost(axis, specs, zeta_floor, t_end)

    def f(x: np.ndarray) -> float:
        kp, ki = np.exp(x)
        return cost.velocity(float(kp), float(ki))

    res = minimize(
        f, np.log(x0), method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 400}
    )
    kp, ki = np.exp(res.x)
    return float(kp), float(ki), float(res.fun)


def tune_position_p(
    axis: AxisParameters, Cv: control.LTI, specs: TimeSpecs, *, zeta_floor: float = 0.3
) -> tuple[float, float]:
    """Tune the proportional position gain around a closed velocity loop (1-D search)."""
    t_end = max(1.5, 20.0 * specs.settling_time)
    cost = _StepCost(axis, specs, zeta_floor, t_end)
    c = control.ss(Cv)
    if c.isdtime(strict=True):
        raise LpvHinfError("tune_position_p: the velocity controller must be continuous")
    nc = c.nstates
    cv = (
        np.asarray(c.A, float).reshape(nc, nc),
        np.asarray(c.B, float).reshape(nc),
        np.asarray(c.C, float).reshape(nc),
        float(np.asarray(c.D, float).reshape(())),
    )

    def f(x: np.ndarray) -> float:
        return cost.position(cv, float(np.exp(x[0])))

    k0 = 1.0 / (3.0 * specs.rise_time)
    res = minimize(
        f, [math.log(k0)], method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 200}
    )
    return float(np.exp(res.x[0])), float(res.fun)


def tune_setpoint_weight(
    axis: AxisParameters,
    kp: float,
    ki: float,
    specs: TimeSpecs,
    *,
    zeta_floor: float = 0.0,
    b_range: tuple[float, float] = (0.0, 1.0),
) -> tuple[float, float]:
    """Setpoint weight ``b`` of a PI tuned for the reference step (feedback fixed).

    A 41-point scan of ``b`` refined by a bounded scalar search around the best
    point; the cost is that of :func:`tune_pi` (link ITAE plus overshoot
    penalties), so both PIs are judged on the reference the same way.

    Returns
    -------
    b, cost
    """
    from scipy.optimize import minimize_scalar

    C = pi_controller(kp, ki)
    t_end = max(1.0, 8.0 * specs.settling_time)

    def f(b: float) -> float:
        loop = velocity_loop(axis, C, prefilter=setpoint_prefilter(ki, b))
        return _reference_cost(loop, "motor_velocity", "link_velocity", specs, zeta_floor, t_end)

    grid = np.linspace(b_range[0], b_range[1], 41)
    costs = np.array([f(b) for b in grid])
    i = int(np.argmin(costs))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    if r.fun < costs[i]:
        return float(r.x), float(r.fun)
    return float(grid[i]), float(costs[i])


@dataclass(frozen=True)
class RobustPI:
    """The robust-PI yardstick and the bounds it was held to.

    ``kp`` [A s/rad], ``ki`` [rad/s]; ``load_iae`` is the IAE until recovery of
    the continuous loop it was tuned on.  ``feasible`` is false when no PI met
    the bounds (then the PI closest to them is returned and ``violation`` says
    by how much, relative).
    """

    kp: float
    ki: float
    load_iae: float
    zeta_floor: float
    disk_margin_floor: float
    noise_gain_ceiling: float
    feasible: bool
    violation: float
    evaluations: int


class _PILoopFigures:
    """Fast (zeta_min, disk margin, noise gain) of PI velocity loops on one axis.

    The plant's frequency response is computed once on a dense grid (with
    points packed around its lightly damped poles and zeros), so a PI's ``S``
    and ``C S`` cost a few vector operations; the damping comes from the
    4-state closed loop's eigenvalues.  Used only inside the search: the
    chosen PI is re-measured with the full metrics.
    """

    def __init__(self, axis: AxisParameters, nyquist: float | None) -> None:
        from ..lti.frequency import freqresp
        from ..model.axis import axis_ss

        G = control.ss(axis_ss(axis)[0, 0])
        self.axis = axis
        roots = np.concatenate([np.linalg.eigvals(np.asarray(G.A)), control.ss(G).zeros()])
        wn = np.abs(roots[np.abs(roots) > 1e-9])
        top = nyquist if nyquist is not None else 1e3 * float(np.max(wn))
        w = [np.logspace(math.log10(1e-3 * float(np.min(wn))), math.log10(top), 4000)]
        for r in roots:
            a = abs(r)
            if a > 1e-9 and -r.real / a < 0.5:
                w.append(a * (1.0 + max(-r.real / a, 1e-6) * np.linspace(-8, 8, 81)))
        w = np.unique(np.concatenate(w))
        self.w = w[(w > 0) & (w <= top)]
        self.G = freqresp(G, self.w)
        self.jw = 1j * self.w
        self.A, self.B, self.C = (np.asarray(m, float) for m in (G.A, G.B, G.C))

    def closed_loop_A(self, kp: float, ki: float) -> np.ndarray:
        """State matrix of ``x' = A x + B u``, ``u = kp (e + ki xi)``, ``xi' = e = -C x``."""
        A, B, C = self.A, self.B, self.C
        n = A.shape[0]
        out = np.zeros((n + 1, n + 1))
        out[:n, :n] = A - kp * B @ C
        out[:n, n:] = kp * ki * B
        out[n:, :n] = -C
        return out

    def __call__(self, kp: float, ki: float) -> tuple[float, float, float]:
        p = np.linalg.eigvals(self.closed_loop_A(kp, ki))
        if np.max(p.real) >= 0:
            return -1.0, 0.0, math.inf
        z = float(np.min(-p.real / np.maximum(np.abs(p), 1e-300)))
        C = kp * (1.0 + ki / self.jw)
        S = 1.0 / (1.0 + C * self.G)
        dm = 1.0 / float(np.max(np.abs(S - 0.5)))
        ng = float(np.max(np.abs(C * S)))
        return z, dm, ng

    def many(self, kp: np.ndarray, ki: np.ndarray, block: int = 64) -> np.ndarray:
        """:meth:`__call__` for arrays of gains, rows ``(zeta_min, disk margin, noise gain)``.

        The same operations as :meth:`__call__`, batched over blocks of ``block``
        candidates (one batched eigenvalue call, the frequency responses as arrays),
        so the values are those of one call per candidate.
        """
        kp, ki = np.asarray(kp, float), np.asarray(ki, float)
        out = np.empty((kp.size, 3))
        A, B, C = self.A, self.B, self.C
        n = A.shape[0]
        for i in range(0, kp.size, block):
            p_, i_ = kp[i : i + block], ki[i : i + block]
            M = np.zeros((p_.size, n + 1, n + 1))
            M[:, :n, :n] = A[None] - (p_[:, None, None] * B[None]) * C[None]  # (kp B) C, as closed_loop_A
            M[:, :n, n:] = (p_ * i_)[:, None, None] * B[None]
            M[:, n:, :n] = -C[None]
            poles = np.linalg.eigvals(M)
            stable = np.max(poles.real, axis=1) < 0
            z = np.min(-poles.real / np.maximum(np.abs(poles), 1e-300), axis=1)
            Cw = p_[:, None] * (1.0 + i_[:, None] / self.jw[None, :])
            S = 1.0 / (1.0 + Cw * self.G[None, :])
            dm = 1.0 / np.max(np.abs(S - 0.5), axis=1)
            ng = np.max(np.abs(Cw * S), axis=1)
            out[i : i + block] = np.where(
                stable[:, None], np.column_stack([z, dm, ng]), np.array([[-1.0, 0.0, math.inf]])
            )
        return out

    def load_iae(self, kp: float, ki: float, n: int = 6001) -> float:
        """Load IAE until recovery on ``n`` uniform samples (search use; same rule as ``load_metrics``)."""
        lam, V = np.linalg.eig(self.closed_loop_A(kp, ki))
        return self._load_iae(kp, ki, lam, V, float(np.linalg.cond(V)), n)

    def load_iae_many(self, kp: np.ndarray, ki: np.ndarray, n: int = 6001) -> list[float]:
        """:meth:`load_iae` of several PIs (the eigendecompositions batched; the same values)."""
        if len(kp) == 0:
            return []
        M = np.stack([self.closed_loop_A(float(a), float(b)) for a, b in zip(kp, ki)])
        lam, V = np.linalg.eig(M)
        cond = np.linalg.cond(V)
        return [
            self._load_iae(float(a), float(b), lam[i], V[i], float(cond[i]), n)
            for i, (a, b) in enumerate(zip(kp, ki))
        ]

    def _load_iae(self, kp: float, ki: float, lam: np.ndarray, V: np.ndarray, cond: float, n: int) -> float:
        B, C = self.B, self.C
        rate = float(np.min(-lam.real))
        if rate <= 0 or cond > 1e8:
            return load_metrics(velocity_loop(self.axis, pi_controller(kp, ki)), "motor_velocity").iae
        t = np.linspace(0.0, min(MAX_HORIZON, max(IAE_WINDOW, HORIZON_TIME_CONSTANTS / rate)), n)
        vb = np.linalg.solve(V, np.vstack([B, [[0.0]]]).astype(complex))[:, 0]
        cv = (np.hstack([C, [[0.0]]]) @ V)[0]
        e = np.abs(_modal_step(lam, cv * vb / lam, t))
        peak = float(np.max(e))
        out = np.nonzero(e > RECOVERY_FRACTION * peak)[0]
        k = min(int(out[-1]) + 1, n - 1) if out.size else 0
        return float(np.sum(0.5 * (e[1 : k + 1] + e[:k])) * (t[1] - t[0]))


def _modal_step(lam: np.ndarray, w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``Re sum_i w_i (exp(lam_i t) - 1)`` in real arithmetic (the modes of a real system).

    A complex pair counts twice through its member with positive imaginary part:
    ``2 (exp(a t) (Re w cos(b t) - Im w sin(b t)) - Re w)``, so each pair costs one
    real exponential, a cosine and a sine per sample instead of two complex
    exponentials.  ``exp(x) - 1`` instead of ``expm1``: the absolute error, about
    1e-16 ``|w|``, is far below what the search compares.
    """
    y = np.zeros(t.size)
    for li, wi in zip(lam, w):
        a, b = float(li.real), float(li.imag)
        if abs(b) <= 1e-12 * max(abs(a), 1e-300):
            y += float(wi.real) * (np.exp(a * t) - 1.0)
        elif b > 0:
            bt = b * t
            y += 2.0 * (np.exp(a * t) * (wi.real * np.cos(bt) - wi.imag * np.sin(bt)) - wi.real)
    return y


def tune_robust_pi(
    axis: AxisParameters,
    *,
    zeta_floor: float,
    disk_margin_floor: float,
    noise_gain_ceiling: float,
    nyquist: float | None = None,
    grid: int = 16,
    rounds: int = 4,
) -> RobustPI:
    """The PI with the lowest load IAE at a given damping, robustness and noise gain.

    Minimizes the load IAE until recovery (:func:`lpv_hinf.analysis.metrics.load_metrics`)
    of the continuous velocity loop over ``(kp, ki)`` subject to
    ``zeta_min >= zeta_floor`` (all closed-loop poles), disk margin
    ``>= disk_margin_floor`` and noise gain ``<= noise_gain_ceiling`` [A per
    rad/s].  The constraints are not smooth (the damping floor switches between
    modes), so the search is a logarithmic ``grid x grid`` scan of ``kp`` (up to
    1.5 times the noise ceiling: a PI's noise gain is at least about ``kp``)
    and of ``ki`` relative to the rigid-body crossover, then ``rounds`` scans
    of a shrinking 5 x 5 box around the best feasible point.

    Raises
    ------
    LpvHinfError
        When a bound is not a positive finite number.
    """
    for name, v in (
        ("disk_margin_floor", disk_margin_floor),
        ("noise_gain_ceiling", noise_gain_ceiling),
    ):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise LpvHinfError(f"tune_robust_pi: {name} must be a positive number, got {v!r}")
    J_ki = axis.torque_constant / (axis.motor_inertia + axis.link_inertia / axis.gear_ratio**2)
    fig = _PILoopFigures(axis, nyquist)
    evals = 0
    best: tuple[float, float, float] | None = None  # (iae, log kp, log r)
    closest: tuple[float, float, float] | None = None  # (violation, log kp, log r)
    seen: dict[tuple[float, float], None] = {}
    feasible: list[tuple[float, float, float]] = []

    def consider(pairs: list[tuple[float, float]]) -> None:
        """Evaluate new candidates ``(log kp, log r)`` (figures batched, bookkeeping in order)."""
        nonlocal evals, best, closest
        fresh = []
        for lkp, lr in pairs:
            key = (round(lkp, 9), round(lr, 9))
            if key not in seen:
                seen[key] = None
                fresh.append((lkp, lr))
        if not fresh:
            return
        lk = np.array([f[0] for f in fresh])
        kp_all = np.exp(lk)
        ki_all = np.exp(np.array([f[1] for f in fresh])) * kp_all * J_ki
        figures = fig.many(kp_all, ki_all)
        viols = [
            max(
                0.0,
                (zeta_floor - z) / max(zeta_floor, 1e-3),
                (disk_margin_floor - dm) / disk_margin_floor,
                (ng - noise_gain_ceiling) / noise_gain_ceiling,
            )
            for z, dm, ng in figures
        ]
        ok = [i for i, v in enumerate(viols) if v <= 0.0]
        iaes = dict(zip(ok, fig.load_iae_many(kp_all[ok], ki_all[ok])))
        for i, ((lkp, lr), viol) in enumerate(zip(fresh, viols)):
            evals += 1
            if viol <= 0.0:
                iae = iaes[i]
                if math.isfinite(iae):
                    feasible.append((iae, lkp, lr))
                    if best is None or iae < best[0]:
                        best = (iae, lkp, lr)
            elif math.isfinite(viol) and (closest is None or viol < closest[0]):
                closest = (viol, lkp, lr)

    ng = noise_gain_ceiling
    kps = np.unique(
        np.concatenate(
            [
                np.linspace(math.log(0.01 * ng), math.log(0.6 * ng), grid // 2),
                np.log(np.linspace(0.6 * ng, 1.05 * ng, grid)),  # dense where damping and noise meet
            ]
        )
    )
    rs = np.linspace(math.log(1e-3), math.log(3.0), grid + grid // 4)
    consider([(float(a), float(r)) for a in kps for r in rs])
    # refine around the three best feasible points of the scan (or the closest infeasible one):
    # the feasible set can be a thin band, and the best point of a coarse scan may sit far from it
    dk, dr = 0.5 * (kps[-1] - kps[-2]) + 0.02, rs[1] - rs[0]
    starts = sorted(feasible)[:3] if feasible else ([closest] if closest else [])
    for start in starts:
        c_k, c_r, sk, sr = start[1], start[2], dk, dr
        for _ in range(rounds):
            box = [
                (float(a), float(r))
                for a in np.linspace(c_k - sk, c_k + sk, 7)
                for r in np.linspace(c_r - sr, c_r + sr, 7)
            ]
            consider(box)
            ref = best if best is not None and start is not closest else closest
            if best is not None:
                local = [f for f in feasible if abs(f[1] - c_k) <= sk * 1.01 and abs(f[2] - c_r) <= sr * 1.01]
                ref = min(local) if local else ref
            c_k, c_r = ref[1], ref[2]
            sk, sr = sk / 3.0, sr / 3.0
    if best is None and closest is None:
        raise LpvHinfError("tune_robust_pi: no stabilizing PI found on this axis")
    lkp, lr = (best[1], best[2]) if best is not None else (closest[1], closest[2])
    kp = math.exp(lkp)
    ki = math.exp(lr) * kp * J_ki
    # re-measured with the full metrics, which the search did not use
    loop = velocity_loop(axis, pi_controller(kp, ki))
    z, _ = zeta_min(loop.sys)
    dm = disk_margin(loop.L)
    ng = noise_gain(loop, "u", max_frequency=nyquist)
    iae = load_metrics(loop, "motor_velocity").iae
    viol = max(
        0.0,
        (zeta_floor - z) / max(zeta_floor, 1e-3),
        (disk_margin_floor - dm) / disk_margin_floor,
        (ng - noise_gain_ceiling) / noise_gain_ceiling,
    )
    return RobustPI(kp, ki, iae, zeta_floor, disk_margin_floor, noise_gain_ceiling, viol <= 1e-3, viol, evals)
