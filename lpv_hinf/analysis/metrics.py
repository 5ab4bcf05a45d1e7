"""The metrics a design is judged by (docs/metrics.md).

For a loop (continuous or discrete) and its axis:

* reference step, motor and link (link velocity times ``Kr``): overshoot,
  10-90 % rise time, 2 % and 1 % settling time **about the reference (1.0)**,
  not about the simulated end value, and ITAE; simulated on a horizon long
  enough for the slowest closed-loop mode to decay (eight of its time
  constants, at most :data:`MAX_HORIZON`), so that a slow tail parked just
  inside a band or a creeping pole cannot hide behind a short window; a
  response that is outside the band at the end of the horizon is "not
  settled";
* the slowest closed-loop time constant and ``zeta_min``, the smallest damping
  ratio over *all* closed-loop poles (a controller pole sitting on a plant zero
  shows up here even when a step response hides it); discrete poles are mapped
  to ``s = ln(z) / Ts``;
* ``||S||_inf``, ``||T||_inf`` and the noise gain (measurement noise to drive
  current, up to the Nyquist frequency of the implementation), by
  :func:`lpv_hinf.lti.norms.hinf_norm` (AB13DD reconciled with a dense
  frequency sweep); gain / phase margins and the balanced disk margin;
* load disturbance: a unit current step (1 A) at the plant input; the
  integrated absolute error of the measured output **until it has recovered**
  (stays within 1 % of its peak deviation; not a fixed window, which would
  reward slow recovery), the peak deviation, the recovery time, the 10 s IAE
  for comparison with literature values, and whether the link rings (twist
  velocity still above 5 % of its peak half a second after the step);
* the peak drive current during the reference step (``current_peak``, per unit step).

All responses are computed exactly at the sample instants (the exact
zero-order-hold transition of each run of equal steps, advanced block-wise:
:func:`step_responses`), so long horizons cost little.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control
import numpy as np
import scipy.linalg as la

from ..lti.frequency import ResponseEvaluator
from ..lti.norms import hinf_norm, hinf_norms_checked, is_stable
from ..model.axis import AxisParameters
from .loops import ClosedLoop, position_loop, timebase, velocity_loop

__all__ = [
    "StepMetrics",
    "LoadMetrics",
    "LoopMetrics",
    "MAX_HORIZON",
    "step_metrics",
    "load_metrics",
    "step_response",
    "step_responses",
    "simulate",
    "response_horizon",
    "time_grid",
    "slowest_time_constant",
    "damping_of",
    "zeta_min",
    "disk_margin",
    "noise_gain",
    "loop_metrics",
    "velocity_metrics",
    "position_metrics",
]

MAX_HORIZON = 300.0  # s: the longest simulated horizon
HORIZON_TIME_CONSTANTS = 8.0  # horizon = this many slowest time constants (e^-8 = 3e-4)
FINE_DT = 2e-4  # s: sample spacing of continuous responses up to FINE_SPAN
FINE_SPAN = 10.0  # s
COARSE_POINTS = 5000  # samples between FINE_SPAN and the horizon
RECOVERY_FRACTION = 0.01  # load recovered: within 1 % of the peak deviation
IAE_WINDOW = 10.0  # s: the fixed-window IAE reported beside the IAE until recovery
RING_FRACTION = 0.05
RING_AFTER = 0.5  # s
_EIG_COND_LIMIT = 1e6


@dataclass(frozen=True)
class StepMetrics:
    """Step response of one output toward the reference value (1.0).

    ``settling_time`` / ``settling_time_1pct``: the time after which the
    response stays within 2 % / 1 % of the reference up to the end of the
    horizon; ``settled`` / ``settled_1pct`` say whether it is inside that band
    at the end (else the settling time is the horizon and means "not
    settled").  ``final_value`` is the response at the end of ``horizon``.
    """

    overshoot: float
    rise_time: float
    settling_time: float
    settled: bool
    final_value: float
    settling_time_1pct: float = math.inf
    settled_1pct: bool = False
    itae: float = math.inf
    horizon: float = math.nan

    def as_dict(self) -> dict[str, float | bool]:
        return asdict(self)


@dataclass(frozen=True)
class LoadMetrics:
    """Response of the measured output to a unit load step (1 A at the plant input).

    ``iae`` integrates ``|e|`` until ``recovery_time``, after which ``|e|``
    stays within :data:`RECOVERY_FRACTION` of ``peak``; ``recovered`` is false
    when that never happens on the horizon (``iae`` then covers the horizon).
    """

    iae: float
    peak: float
    recovery_time: float
    recovered: bool
    iae_10s: float
    link_peak: float
    rings: bool
    horizon: float


@dataclass
class LoopMetrics:
    """Everything measured on one loop (continuous or discrete)."""

    stable: bool
    motor: StepMetrics | None
    link: StepMetrics | None
    zeta_min: float
    zeta_min_frequency: float
    steady_state_error: float
    sensitivity_peak: float
    complementary_peak: float
    gain_margin: float
    phase_margin: float
    disk_margin: float
    load_iae: float
    load_link_peak: float
    load_rings: bool
    noise_gain: float = math.inf
    slowest_time_constant: float = math.inf
    load_peak: float = math.inf
    load_recovery_time: float = math.inf
    load_recovered: bool = False
    load_iae_10s: float = math.inf
    horizon: float = math.nan
    #: peak |drive current| during the unit reference step [A per rad/s (velocity loop) or per rad]
    current_peak: float = math.inf

    def as_dict(self) -> dict:
        """Every field as a plain dict (``motor``/``link`` as dicts), numbers as they are.

        Non-finite numbers stay floats; the JSON writers spell them ``"inf"``/``null``
        (:mod:`lpv_hinf.jsonfile`) and :func:`lpv_hinf.analysis.goals.metrics_from_dict`
        reads either form back.
        """
        return asdict(self)


def _band_time(t: np.ndarray, err: np.ndarray, band: float) -> tuple[float, bool]:
    """First time after which ``|err| <= band`` for the rest of the record."""
    outside = np.nonzero(np.abs(err) > band)[0]
    if outside.size == 0:
        return 0.0, True
    if outside[-1] + 1 < t.size:
        return float(t[outside[-1] + 1]), True
    return float(t[-1]), False


def step_metrics(t: np.ndarray, y: np.ndarray, final: float = 1.0, band: float = 0.02) -> StepMetrics:
    """Overshoot, 10-90 % rise, settling (``band`` and 1 %) and ITAE toward ``final``.

    Settling is measured about ``final`` (the reference), never about the
    last simulated value, and only counts as settled when the response is
    inside the band at the end of the record.
    """
    y = np.asarray(y, float)
    t = np.asarray(t, float)
    if not np.all(np.isfinite(y)):
        return StepMetrics(math.inf, math.inf, math.inf, False, math.nan, horizon=float(t[-1]))
    overshoot = max(0.0, float((y.max() - final) / abs(final)))
    i10 = np.argmax(y >= 0.1 * final) if np.any(y >= 0.1 * final) else None
    i90 = np.argmax(y >= 0.9 * final) if np.any(y >= 0.9 * final) else None
    rise = float(t[i90] - t[i10]) if i10 is not None and i90 is not None else math.inf
    err = y - final
    ts, settled = _band_time(t, err, band * abs(final))
    ts1, settled1 = _band_time(t, err, 0.01 * abs(final))
    f = t * np.abs(err) / abs(final)
    itae = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t))) if t.size > 1 else 0.0
    return StepMetrics(overshoot, rise, ts, settled, float(y[-1]), ts1, settled1, itae, float(t[-1]))


def slowest_time_constant(sys: control.StateSpace) -> float:
    """``1 / min(-Re p)`` over the (stable) poles of ``sys`` [s]; ``inf`` if any is unstable."""
    if not sys.nstates:
        return 0.0
    Ts = float(sys.dt) if sys.isdtime(strict=True) else None
    return _slowest_of(np.linalg.eigvals(np.asarray(sys.A, float)), Ts)


def _slowest_of(p: np.ndarray, Ts: float | None) -> float:
    """:func:`slowest_time_constant` from the poles ``p`` of a system with states."""
    if Ts is not None:
        p = p[np.abs(p) > 0]
        if p.size == 0:
            return Ts
        p = np.log(p.astype(complex)) / Ts
    rate = float(np.min(-p.real)) if p.size else math.inf
    return 1.0 / rate if rate > 0 else math.inf


def response_horizon(sys: control.StateSpace, minimum: float) -> float:
    """Simulation horizon: eight slowest time constants, at least ``minimum``, at most :data:`MAX_HORIZON`."""
    return _horizon_of(slowest_time_constant(sys), minimum)


def _horizon_of(tau: float, minimum: float) -> float:
    """:func:`response_horizon` from the slowest time constant ``tau``."""
    return float(min(MAX_HORIZON, max(minimum, HORIZON_TIME_CONSTANTS * tau)))


def time_grid(sys: control.StateSpace, t_end: float) -> np.ndarray:
    """Sample instants for a response up to ``t_end``.

    Continuous systems: every :data:`FINE_DT` up to :data:`FINE_SPAN`, then
    :data:`COARSE_POINTS` uniform samples to ``t_end``.  Discrete systems:
    every sample up to :data:`FINE_SPAN`, then every ``m``-th sample.
    """
    h = float(sys.dt) if sys.isdtime(strict=True) else FINE_DT
    fine_end = min(t_end, FINE_SPAN)
    n_fine = int(round(fine_end / h))
    t = np.arange(n_fine + 1) * h
    if t_end > fine_end * (1 + 1e-12):
        m = max(1, int(math.ceil((t_end - t[-1]) / h / COARSE_POINTS)))
        n_more = int(math.ceil((t_end - t[-1]) / (m * h)))
        t = np.concatenate([t, t[-1] + m * h * np.arange(1, n_more + 1)])
    return t


def _compose(P1: np.ndarray, G1: np.ndarray, P2: np.ndarray, G2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The step ``x -> P2 (P1 x + G1) + G2`` (first 1, then 2) of two affine steps."""
    return P2 @ P1, P2 @ G1 + G2


def _affine_power(Phi: np.ndarray, Gam: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``k`` repetitions of the affine step ``x -> Phi x + Gam``, by repeated squaring."""
    n = Phi.shape[0]
    P, G = np.eye(n), np.zeros_like(Gam)
    Pk, Gk = Phi, Gam
    while k > 0:
        if k & 1:
            P, G = _compose(P, G, Pk, Gk)
        k >>= 1
        if k:
            Pk, Gk = _compose(Pk, Gk, Pk, Gk)
    return P, G


def _transition(A: np.ndarray, B: np.ndarray, h: float, Ts: float | None) -> tuple[np.ndarray, np.ndarray]:
    """State transition ``x(t + h) = Phi x(t) + Gam`` under a constant unit input on every column of ``B``.

    Continuous: the exact zero-order-hold pair from one matrix exponential;
    discrete: ``h / Ts`` steps of the difference equation.
    """
    n, m = B.shape
    if Ts is not None:
        return _affine_power(A, B, int(round(h / Ts)))
    M = la.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    return M[:n, :n], M[:n, n:]


_BLOCK_STEPS = 16  # longest block of the block-wise recursion (see _uniform_run)


def _uniform_run(
    Phi: np.ndarray, Gam: np.ndarray, C: np.ndarray, x0: np.ndarray, count: int
) -> tuple[np.ndarray, np.ndarray]:
    """Outputs ``C x_k`` (without ``D``) for ``k = 1..count`` of ``x_{k+1} = Phi x_k + Gam``, and ``x_count``.

    With ``q`` blocks of ``r`` steps, ``x_{q r + j} = Phi^j x_{q r} + S_j``
    (``S_j = Gam + Phi Gam + ... + Phi^{j-1} Gam``): the ``r`` products
    ``C Phi^j`` and ``C S_j`` and the ``q`` block starts are computed by
    recursion, and every output by one matrix product; no state trajectory is
    stored.  ``r`` is at most :data:`_BLOCK_STEPS`: on the discrete paper
    position loop (eigenvector condition 2e12) the rounding of ``C Phi^j``
    grows with ``j`` (relative error 6e-8 with blocks of 16 steps, 7e-6 with
    256, against a sample-by-sample recursion).
    """
    n, m = Gam.shape
    p = C.shape[0]
    r = min(_BLOCK_STEPS, max(1, int(2 ** math.ceil(math.log2(math.sqrt(count))))))
    q = -(-count // r)  # ceil
    CP = np.empty((r, p, n))
    CS = np.empty((r, p, m))
    CP[0], CS[0] = C, 0.0
    for j in range(1, r):  # C Phi^j and C S_j
        CS[j] = CS[j - 1] + CP[j - 1] @ Gam
        CP[j] = CP[j - 1] @ Phi
    Pr, Gr = _affine_power(Phi, Gam, r)
    X = np.empty((q + 1, n, m))  # block starts x_0, x_r, x_2r, ...
    X[0] = x0
    starts = list(X)  # views: each step written in place, no temporaries
    for k in range(q):
        np.matmul(Pr, starts[k], out=starts[k + 1])
        np.add(starts[k + 1], Gr, out=starts[k + 1])
    # y_{k r + j} = C Phi^j x_{k r} + C S_j for j = 0..r-1, k = 0..q: one batched product,
    # already in the order (k, j) of the samples
    Y = np.matmul(CP.reshape(r * p, n)[None], X).reshape(q + 1, r, p, m) + CS[None]
    Y = Y.reshape((q + 1) * r, p, m)[1 : count + 1]
    kq, j = divmod(count, r)  # the state after the last step, for a following run
    Pj, Gj = _affine_power(Phi, Gam, j)
    xend = Pj @ X[kq] + Gj
    return Y, xend


def _runs(t: np.ndarray, Ts: float | None) -> list[tuple[int, int, float]]:
    """Runs of equal steps of ``t``: ``(first index, number of steps, step)``."""
    steps = np.diff(t)
    runs = []
    i = 0
    while i < steps.size:
        h = steps[i]
        tol = 0.25 * Ts if Ts is not None else 1e-9 * abs(h)
        j, width = i + 1, 64  # look ahead in growing windows: linear in the grid size
        while j < steps.size:
            same = np.abs(steps[j : j + width] - h) <= tol
            if not np.all(same):
                j += int(np.argmin(same))
                break
            j += same.size
            width *= 2
        runs.append((i, j - i, float(h)))
        i = j
    return runs


_MODAL_RUNS = 32  # grids with more runs of equal steps than this use the eigendecomposition


def step_responses(sys: control.StateSpace, inputs: list[int], t: np.ndarray) -> np.ndarray:
    """Unit-step responses of every output to each input of ``inputs`` at the instants ``t``.

    Exact at every instant up to rounding, from zero state at ``t = 0`` (for a
    discrete system the instants must be multiples of its sample time).  On a
    grid made of a few runs of equal steps (:func:`time_grid`,
    :func:`simulate`) the state is advanced by the exact zero-order-hold
    transition of each run (block-wise, :func:`_uniform_run`), whatever the
    conditioning of ``A``.  On other grids with well-conditioned eigenvectors:
    ``x(t) = V diag((e^{lambda t} - 1)/lambda) V^-1 b`` (discrete:
    ``(1 - lambda^k)/(1 - lambda)``).

    Returns
    -------
    y : ndarray (len(inputs), n_outputs, len(t))
    """
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    t = np.asarray(t, float)
    Bu, Du = B[:, inputs], D[:, inputs]
    n, m, p = A.shape[0], len(inputs), C.shape[0]
    if n == 0:
        return np.repeat(Du.T[:, :, None], t.size, axis=2)
    discrete = sys.isdtime(strict=True)
    Ts = float(sys.dt) if discrete else None
    steps = np.diff(t)
    tol = 0.25 * Ts if Ts is not None else 1e-9 * np.abs(steps[1:])
    if np.count_nonzero(np.abs(np.diff(steps)) > tol) >= _MODAL_RUNS:  # at least that many runs
        y = _modal_steps(A, Bu, C, t, Ts)
        if y is not None:
            return y + Du.T[:, :, None]
    runs = _runs(t, Ts)
    y = np.empty((t.size, p, m))
    x = np.zeros((n, m))
    if t[0] != 0.0:
        x = _transition(A, Bu, float(t[0]), Ts)[1]
    y[0] = C @ x
    for i, count, h in runs:
        Phi, Gam = _transition(A, Bu, h, Ts)
        y[i + 1 : i + 1 + count], x = _uniform_run(Phi, Gam, C, x, count)
    return y.transpose(2, 1, 0) + Du.T[:, :, None]


def _modal_steps(
    A: np.ndarray, Bu: np.ndarray, C: np.ndarray, t: np.ndarray, Ts: float | None
) -> np.ndarray | None:
    """Step responses (without ``D``) from the eigendecomposition; None when it is ill conditioned."""
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > _EIG_COND_LIMIT:
        return None
    vb = np.linalg.solve(V, Bu.astype(complex))  # (n, m)
    with np.errstate(all="ignore"):
        if Ts is not None:
            k = np.rint(t / Ts)
            one = np.abs(1.0 - lam) < 1e-14
            g = np.where(
                one[:, None],
                k[None, :],
                (1.0 - lam[:, None] ** k[None, :]) / np.where(one, 1.0, 1.0 - lam)[:, None],
            )
        else:
            small = np.abs(lam) < 1e-14
            g = np.where(
                small[:, None],
                t[None, :],
                np.expm1(lam[:, None] * t[None, :]) / np.where(small, 1.0, lam)[:, None],
            )
    cv = C @ V  # (p, n)
    return np.stack([(cv @ (vb[:, j][:, None] * g)).real for j in range(Bu.shape[1])])


def step_response(sys: control.StateSpace, u_index: int, t: np.ndarray) -> np.ndarray:
    """Unit-step response of every output to input ``u_index`` at the instants ``t``.

    See :func:`step_responses` (several inputs at once) for the method.

    Returns
    -------
    y : ndarray (n_outputs, len(t))
    """
    return step_responses(sys, [u_index], t)[0]


def simulate(
    sys: control.StateSpace, u_index: int, t_end: float, *, dt: float = FINE_DT
) -> tuple[np.ndarray, np.ndarray]:
    """Unit-step response of every output to input ``u_index`` on a uniform grid.

    Continuous systems are sampled exactly every ``dt``; discrete systems at
    their own sample time.

    Returns
    -------
    t : ndarray (N,)
    y : ndarray (n_outputs, N)
    """
    h = float(sys.dt) if sys.isdtime(strict=True) else dt
    t = np.arange(int(round(t_end / h)) + 1) * h
    return t, step_response(sys, u_index, t)


def damping_of(poles: np.ndarray, Ts: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(damping ratios, natural frequencies) of poles; discrete poles mapped by ``ln(z)/Ts``.

    A discrete pole at ``z = 0`` (a pure delay) is infinitely fast: damping 1.
    """
    p = np.asarray(poles, dtype=complex)
    if Ts is not None:
        zero = np.abs(p) == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            p = np.where(zero, -np.inf, np.log(np.where(zero, 1.0, p)) / Ts)
    w = np.abs(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where((w > 0) & np.isfinite(w), -p.real / np.where(w > 0, w, 1.0), 1.0)
    return z, w


def zeta_min(sys: control.StateSpace) -> tuple[float, float]:
    """Smallest damping ratio of the poles of ``sys`` and the frequency of that pole."""
    Ts = float(sys.dt) if sys.isdtime(strict=True) else None
    poles = np.linalg.eigvals(np.asarray(sys.A, float)) if sys.nstates else np.zeros(0)
    return _zeta_of(poles, Ts)


def _zeta_of(poles: np.ndarray, Ts: float | None) -> tuple[float, float]:
    """:func:`zeta_min` from the poles of a system."""
    if poles.size == 0:
        return 1.0, 0.0
    z, w = damping_of(poles, Ts)
    i = int(np.argmin(z))
    return float(z[i]), float(w[i])


def _sens(L: control.StateSpace) -> tuple[control.StateSpace, control.StateSpace]:
    """S = 1/(1+L) and T = 1 - S sharing one realization (same order as L)."""
    L = control.ss(L)
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    d = float(D.reshape(()))
    k = 1.0 / (1.0 + d)
    As = A - k * B @ C
    Bs = k * B
    Cs = -k * C
    dt = timebase(L)
    S = control.ss(As, Bs, Cs, [[k]], dt)
    T = control.ss(As, Bs, -Cs, [[1.0 - k]], dt)
    return S, T


def classical_margins(L: control.StateSpace, *, n_freq: int = 4000) -> tuple[float, float]:
    """Upper gain margin (factor) and phase margin (deg) of a SISO loop.

    Evaluated on a dense logarithmic grid (up to the Nyquist frequency for
    discrete loops) with the phase unwrapped, then refined by linear
    interpolation at every crossing.  The gain margin is the smallest factor
    > 1 by which the gain can grow before a phase crossover reaches the
    critical point (crossings with ``|L| > 1``, gain-*reduction* margins of
    loops with two integrators, are not counted); the phase margin is the
    smallest over all gain crossovers.  These are summary numbers: the disk
    margin (:func:`disk_margin`) is the robustness measure that the
    verification thresholds use.
    """
    L = control.ss(L)
    poles = np.abs(np.linalg.eigvals(np.asarray(L.A))) if L.nstates else np.array([1.0])
    lo = max(1e-4, 1e-2 * float(np.min(poles[poles > 1e-9], initial=1.0)))
    hi = math.pi / float(L.dt) * 0.999 if L.isdtime(strict=True) else 1e3 * float(np.max(poles, initial=1.0))
    w = np.logspace(math.log10(lo), math.log10(hi), n_freq)
    x = np.exp(1j * w * float(L.dt)) if L.isdtime(strict=True) else 1j * w
    ev = ResponseEvaluator(L.A, L.B, L.C, L.D)
    h = ev(x)[:, 0, 0]
    # the fast path locates the crossings; the points around them are recomputed by LU
    mag = np.abs(h)
    ph = np.degrees(np.unwrap(np.angle(h)))
    shifted = (ph + 180.0) / 360.0
    near = np.union1d(np.nonzero(np.diff(np.sign(mag - 1.0)))[0], np.nonzero(np.diff(np.floor(shifted)))[0])
    near = np.unique(np.clip(np.concatenate([near - 1, near, near + 1, near + 2]), 0, w.size - 1))
    if near.size:
        h[near] = ev.exact(x[near])[:, 0, 0]
        mag = np.abs(h)
        ph = np.degrees(np.unwrap(np.angle(h)))
    pms = []
    for i in np.nonzero(np.diff(np.sign(mag - 1.0)))[0]:
        f = (1.0 - mag[i]) / (mag[i + 1] - mag[i])
        phi = ph[i] + f * (ph[i + 1] - ph[i])
        pms.append(abs(((phi + 180.0) + 180.0) % 360.0 - 180.0))
    gms = []
    shifted = (ph + 180.0) / 360.0
    for i in np.nonzero(np.diff(np.floor(shifted)))[0]:
        k = np.floor(shifted[i + 1]) if shifted[i + 1] > shifted[i] else np.floor(shifted[i])
        target = k * 360.0 - 180.0
        f = (target - ph[i]) / (ph[i + 1] - ph[i]) if ph[i + 1] != ph[i] else 0.0
        m = mag[i] + f * (mag[i + 1] - mag[i])
        if 0 < m < 1.0:
            gms.append(1.0 / m)
    return (min(gms) if gms else math.inf), (min(pms) if pms else math.inf)


def _feedback_figures(
    L: control.StateSpace, output: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[float, ...]:
    """``(||S||_inf, ||T||_inf, disk margin)`` of a SISO loop, from one realization, and with
    ``output`` the peak gain of one more channel of ``S``'s system.

    ``S``, ``T = 1 - S`` and ``S - T = 2 S - 1`` share the state matrix and the
    input of :func:`_sens`; they are the three output channels of one system,
    whose norms :func:`~lpv_hinf.lti.norms.hinf_norms_checked` computes from one
    decomposition (AB13DD still on each channel's own realization, the same
    matrices as ``hinf_norm(S)``, ``hinf_norm(T)`` and :func:`disk_margin`).

    ``output = (c, d)`` is a signal ``c x_L + d e`` of the loop in the coordinates of
    ``L`` (``x_L`` its state, ``e`` its input: the controller's input), e.g. the drive
    current (:attr:`~lpv_hinf.analysis.loops.ClosedLoop.L_outputs`).  With the loop
    closed, ``e = S v`` for an input ``v`` added to ``e`` (the noise enters so, with
    ``v = -n``), so the signal is the fourth channel ``(c + d C_S) x + d D_S v`` of
    the same system and its norm (the noise gain ``||C S||_inf`` for the drive
    current) comes from the same decomposition; the first three are unchanged.
    """
    S, T = _sens(L)
    Cs, Ds = np.asarray(S.C, float), np.asarray(S.D, float)
    rows = [Cs, np.asarray(T.C, float), 2 * Cs]
    ds = [Ds, np.asarray(T.D, float), 2 * Ds - 1.0]
    if output is not None:
        c, d = (np.asarray(m, float).reshape(1, -1) for m in output)
        rows.append(c + d @ Cs)
        ds.append(d @ Ds)
    est = hinf_norms_checked(
        control.ss(S.A, S.B, np.vstack(rows), np.vstack(ds), timebase(S)), [[k] for k in range(len(rows))]
    )
    ed = est[2]
    dm = 2.0 / ed.value if ed.value > 0 else math.inf
    return (est[0].value, est[1].value, dm) + tuple(e.value for e in est[3:])


def disk_margin(L: control.StateSpace) -> float:
    """Balanced (skew 0) disk margin ``alpha = 2 / ||S - T||_inf`` of a SISO loop.

    The loop tolerates simultaneous gain and phase changes inside the disk;
    ``alpha = 0.4`` means gains in [0.67, 1.5] and phases within +-22.6 deg.
    """
    S, _ = _sens(control.ss(L))
    A, B, C, D = S.A, S.B, S.C, S.D
    n = hinf_norm(control.ss(A, B, 2 * np.asarray(C), 2 * np.asarray(D) - 1.0, timebase(S)))[0]
    return 2.0 / n if n > 0 else math.inf


def noise_gain(loop: ClosedLoop, current_output: str, *, max_frequency: float | None = None) -> float:
    """Peak gain from measurement noise to the drive current, ``||C S||_inf`` for the velocity loop.

    For a continuous loop ``max_frequency`` (the Nyquist frequency of the
    implementation) bounds the frequencies that count; a discrete loop is
    evaluated up to its own Nyquist frequency.
    """
    sys = loop.sys
    io = loop.index(current_output)
    ch = control.ss(sys.A, sys.B[:, 2:3], sys.C[io : io + 1], sys.D[io : io + 1, 2:3], timebase(sys))
    mf = None if sys.isdtime(strict=True) else max_frequency
    return hinf_norm(ch, max_frequency=mf)[0]


def load_metrics(
    loop: ClosedLoop,
    error_output: str,
    *,
    twist_outputs: tuple[str, str] = ("motor_velocity", "link_velocity"),
    minimum_horizon: float = 2.0,
) -> LoadMetrics:
    """Response to a unit current step at the plant input (input 1 of the loop).

    The horizon is :func:`response_horizon` of the loop, so a slow recovery is
    simulated to its end and charged in full.
    """
    sys = loop.sys
    horizon = response_horizon(sys, max(minimum_horizon, IAE_WINDOW))
    t = time_grid(sys, horizon)
    return _load_from_response(loop, t, step_response(sys, 1, t), error_output, twist_outputs)


def _load_from_response(
    loop: ClosedLoop, t: np.ndarray, y: np.ndarray, error_output: str, twist_outputs: tuple[str, str]
) -> LoadMetrics:
    """:class:`LoadMetrics` from the load-step response ``y`` (all outputs) at the instants ``t``."""
    e = y[loop.index(error_output)]
    ae = np.abs(e)
    peak = float(np.max(ae))
    rec, recovered = _band_time(t, e, RECOVERY_FRACTION * peak) if peak > 0 else (0.0, True)
    seg = np.diff(t)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (ae[1:] + ae[:-1]) * seg)])
    iae = float(np.interp(rec, t, cum))
    iae10 = float(np.interp(min(IAE_WINDOW, t[-1]), t, cum))
    ilv = loop.index(twist_outputs[1])
    link_peak = float(np.max(np.abs(y[ilv])))
    twist = y[loop.index(twist_outputs[0])] - y[ilv]
    tail = twist[t >= RING_AFTER]
    tpk = float(np.max(np.abs(twist))) if twist.size else 0.0
    rings = bool(tpk > 0 and tail.size and np.max(np.abs(tail)) > RING_FRACTION * tpk)
    return LoadMetrics(iae, peak, rec, recovered, iae10, link_peak, rings, float(t[-1]))


def loop_metrics(
    loop: ClosedLoop,
    *,
    reference_output: str,
    link_output: str,
    load_error_output: str,
    current_output: str = "u",
    twist_outputs: tuple[str, str] | None = None,
    t_ref: float = 2.0,
    t_load: float = 2.0,
    nyquist: float | None = None,
) -> LoopMetrics:
    """Compute :class:`LoopMetrics` for a closed loop.

    Parameters
    ----------
    loop : ClosedLoop
        From :func:`lpv_hinf.analysis.loops.velocity_loop` or ``position_loop``.
    reference_output, link_output : str
        Output tracking the reference (motor) and the link output compared with it.
    load_error_output : str
        Output whose deviation under the load step is integrated (the motor velocity).
    current_output : str
        Output carrying the drive current (for the noise gain).
    twist_outputs : (str, str), optional
        Motor and link velocity outputs whose difference is the twist velocity
        used for the "link rings" test (default: the velocity outputs).
    t_ref, t_load : float
        Shortest horizons [s] of the reference and load responses; both are
        extended to eight slowest closed-loop time constants.
    nyquist : float, optional
        Nyquist frequency [rad/s] of the implementation, bounding the noise
        gain of a continuous loop.
    """
    sys = loop.sys
    # the poles, once: stability, damping, slowest time constant and horizons (as is_stable,
    # zeta_min, slowest_time_constant and response_horizon compute them, from the same matrix)
    Ts = float(sys.dt) if sys.isdtime(strict=True) else None
    poles = np.linalg.eigvals(np.asarray(sys.A, float)) if sys.nstates else np.zeros(0)
    if poles.size:
        stable = bool(np.max(np.abs(poles)) < 1.0 if Ts is not None else np.max(poles.real) < 0.0)
    else:
        stable = is_stable(sys)
    zmin, wz = _zeta_of(poles, Ts)
    if not stable:
        return LoopMetrics(
            False, None, None, zmin, wz, math.inf, math.inf, math.inf, 0.0, 0.0, 0.0, math.inf, math.inf, True
        )
    tau = _slowest_of(poles, Ts) if poles.size else 0.0
    horizon = _horizon_of(tau, t_ref)
    t = time_grid(sys, horizon)
    im, il = loop.index(reference_output), loop.index(link_output)
    t_ld = time_grid(sys, _horizon_of(tau, max(t_load, IAE_WINDOW)))
    if t_ld.size == t.size and np.array_equal(t_ld, t):  # one pass for both steps
        y, y_ld = step_responses(sys, [0, 1], t)
    else:
        y, y_ld = step_responses(sys, [0], t)[0], step_responses(sys, [1], t_ld)[0]
    motor = step_metrics(t, y[im])
    link = step_metrics(t, y[il])
    current_peak = float(np.max(np.abs(y[loop.index(current_output)])))
    dc = control.dcgain(control.ss(sys.A, sys.B[:, :1], sys.C[im : im + 1], sys.D[im : im + 1, :1], sys.dt))
    sse = abs(1.0 - float(np.real(dc)))
    # the noise gain from the same decomposition as S and T when the loop knows its current
    # in L's coordinates and every frequency counts (a continuous loop evaluated up to the
    # implementation's Nyquist frequency gets it from its own sweep)
    io = loop.index(current_output)
    shared = loop.L_outputs is not None and (sys.isdtime(strict=True) or nyquist is None)
    current = (loop.L_outputs[0][io], loop.L_outputs[1][io]) if shared else None
    s_peak, t_peak, dm, *more = _feedback_figures(loop.L, current)
    ng = more[0] if shared else noise_gain(loop, current_output, max_frequency=nyquist)
    gm, pm = classical_margins(loop.L)
    ld = _load_from_response(
        loop, t_ld, y_ld, load_error_output, twist_outputs or ("motor_velocity", "link_velocity")
    )
    return LoopMetrics(
        stable=True,
        motor=motor,
        link=link,
        zeta_min=zmin,
        zeta_min_frequency=wz,
        steady_state_error=sse,
        sensitivity_peak=s_peak,
        complementary_peak=t_peak,
        gain_margin=gm,
        phase_margin=pm,
        disk_margin=dm,
        load_iae=ld.iae,
        load_link_peak=ld.link_peak,
        load_rings=ld.rings,
        noise_gain=ng,
        slowest_time_constant=tau,
        load_peak=ld.peak,
        load_recovery_time=ld.recovery_time,
        load_recovered=ld.recovered,
        load_iae_10s=ld.iae_10s,
        horizon=horizon,
        current_peak=current_peak,
    )


def velocity_metrics(
    axis: AxisParameters,
    Cv: control.LTI,
    *,
    Ts: float | None = None,
    prefilter: control.LTI | None = None,
    nyquist: float | None = None,
) -> LoopMetrics:
    """Metrics of the velocity loop (continuous, or discrete at ``Ts``), with its optional prefilter."""
    return loop_metrics(
        velocity_loop(axis, Cv, Ts=Ts, prefilter=prefilter),
        reference_output="motor_velocity",
        link_output="link_velocity",
        load_error_output="motor_velocity",
        current_output="u",
        nyquist=nyquist,
    )


def position_metrics(
    axis: AxisParameters,
    Cv: control.LTI,
    Cp: control.LTI,
    *,
    Ts: float | None = None,
    prefilter: control.LTI | None = None,
    velocity_prefilter: control.LTI | None = None,
    nyquist: float | None = None,
) -> LoopMetrics:
    """Metrics of the position loop around the velocity loop (noise gain: position noise to current)."""
    return loop_metrics(
        position_loop(axis, Cv, Cp, Ts=Ts, prefilter=prefilter, velocity_prefilter=velocity_prefilter),
        reference_output="motor_position",
        link_output="link_position",
        load_error_output="motor_position",
        current_output="current",
        t_ref=3.0,
        t_load=2.0,
        nyquist=nyquist,
    )
