"""The loop metrics as computed before the speed-up (commit 5f0e86b), kept as a slow reference.

tests/test_metrics_fast.py compares the fast paths of lpv_hinf.analysis.metrics,
norms and frequency with these functions.  They are the previous implementation
with its numerics unchanged: step responses from the eigendecomposition of the
closed loop or a per-run recursion, the peak-gain sweep with a fresh
``numpy.linalg.solve`` / ``eig`` per evaluated frequency and one scipy bounded
scalar search per local maximum.  One exception: the margins' frequency
response is one ``scipy.linalg.solve`` per frequency (:func:`ref_freqresp` says
why).  Only the post-processing that did not
change (``step_metrics``, ``_band_time``, ``zeta_min``, ``hinf_norm_ab13dd``...) is
imported from the package.
"""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import scipy.linalg as la
from scipy.optimize import minimize_scalar

from lpv_hinf.analysis.loops import ClosedLoop, timebase
from lpv_hinf.analysis.metrics import (
    IAE_WINDOW,
    RECOVERY_FRACTION,
    RING_AFTER,
    RING_FRACTION,
    LoadMetrics,
    LoopMetrics,
    _band_time,
    response_horizon,
    slowest_time_constant,
    step_metrics,
    time_grid,
    zeta_min,
)
from lpv_hinf.lti.norms import _AGREE_RTOL, _abcd, hinf_level_certified, hinf_norm_ab13dd, is_stable

_EIG_COND_LIMIT = 1e6
_SWEEP_EIG_COND_LIMIT = 1e8


def _recursion(A: np.ndarray, b: np.ndarray, t: np.ndarray, Ts: float | None, block: int = 256) -> np.ndarray:
    """Step-response states at ``t`` by an exact zero-order-hold recursion.

    Each run of equal steps ``h`` is advanced ``block`` samples at a time:
    ``x[k m + j] = Phi^j x[k m] + Gamma_j`` with the powers of the one-step
    transition precomputed, so the Python loop runs ``N / block`` times.
    """
    n = A.shape[0]
    x = np.zeros((n, t.size))
    steps = np.diff(t)
    i = 0
    while i < steps.size:
        h = steps[i]
        j = i
        while j < steps.size and abs(steps[j] - h) <= 1e-9 * h:
            j += 1
        if Ts is not None:
            m = int(round(h / Ts))
            Phi = np.linalg.matrix_power(A, m)
            Gam = np.zeros(n)
            p = b.copy()
            for _ in range(m):
                Gam += p
                p = A @ p
        else:
            M = la.expm(np.block([[A, b[:, None]], [np.zeros((1, n + 1))]]) * h)
            Phi, Gam = M[:n, :n], M[:n, n]
        nb = min(block, j - i)
        P = np.empty((nb, n, n))
        G = np.empty((nb, n))
        P[0], G[0] = Phi, Gam
        for q in range(1, nb):
            P[q] = Phi @ P[q - 1]
            G[q] = Phi @ G[q - 1] + Gam
        k = i
        xk = x[:, i].copy()
        while k < j:
            c = min(nb, j - k)
            xs = P[:c] @ xk + G[:c]
            x[:, k + 1 : k + 1 + c] = xs.T
            xk = xs[-1]
            k += c
        i = j
    return x


def ref_step_response(sys: control.StateSpace, u_index: int, t: np.ndarray) -> np.ndarray:
    """Unit-step response of every output to input ``u_index`` at the instants ``t``.

    Exact at every instant (for a discrete system the instants must be
    multiples of its sample time): ``x(t) = V diag((e^{lambda t} - 1)/lambda) V^-1 b``
    (discrete: ``(1 - lambda^k)/(1 - lambda)``) when the eigenvectors of ``A`` are
    well conditioned, else a zero-order-hold recursion on each run of equal
    steps.

    Returns
    -------
    y : ndarray (n_outputs, len(t))
    """
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    t = np.asarray(t, float)
    b = B[:, u_index]
    d = D[:, u_index]
    n = A.shape[0]
    if n == 0:
        return np.repeat(d[:, None], t.size, axis=1)
    discrete = sys.isdtime(strict=True)
    Ts = float(sys.dt) if discrete else 0.0
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) <= _EIG_COND_LIMIT:
        vb = np.linalg.solve(V, b.astype(complex))
        with np.errstate(all="ignore"):
            if discrete:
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
        x = (V @ (vb[:, None] * g)).real
    else:
        x = _recursion(A, b, t, Ts if discrete else None)
    return C @ x + d[:, None]


def _sigma_max_at(A, B, C, D, x: np.ndarray) -> np.ndarray:
    """Largest singular value of ``C (x I - A)^-1 B + D`` for every complex ``x``."""
    n = A.shape[0]
    x = np.asarray(x, complex).reshape(-1)
    if n == 0:
        G = np.broadcast_to(D.astype(complex), (x.size,) + D.shape)
    else:
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) <= _SWEEP_EIG_COND_LIMIT:
            cv = C @ V
            vb = np.linalg.solve(V, B)
            G = np.einsum("pi,wi,im->wpm", cv, 1.0 / (x[:, None] - lam[None, :]), vb) + D
        else:  # defective or nearly so: batched solves, block by block
            G = np.empty((x.size,) + D.shape, complex)
            eye = np.eye(n)
            for k in range(0, x.size, 512):
                xs = x[k : k + 512]
                M = xs[:, None, None] * eye[None] - A[None]
                G[k : k + 512] = C @ np.linalg.solve(
                    M, np.broadcast_to(B.astype(complex), (xs.size,) + B.shape)
                )
                G[k : k + 512] += D
    if G.shape[1] == 1 or G.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(G) ** 2, axis=(1, 2)))
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def ref_peak_gain_sweep(
    sys: control.StateSpace, *, max_frequency: float | None = None, n_grid: int = 3000
) -> tuple[float, float]:
    """Peak gain by a dense frequency sweep with local refinement.

    The grid is logarithmic from a hundredth of the slowest pole (or zero)
    to a hundred times the fastest (continuous) or to the Nyquist frequency
    (discrete), with 41 extra points in ``omega_n (1 +- 6 zeta)`` around every
    pole of damping ``zeta < 0.5`` (a resonance of width ``2 zeta omega_n``
    cannot fall between grid points).  The eight largest local maxima are then
    refined by a bounded scalar search between their neighbours.  The value is
    attained at the returned frequency, so it never exceeds the true norm.

    Parameters
    ----------
    sys : control.StateSpace
        Stable system (continuous or discrete, any number of inputs/outputs).
    max_frequency : float, optional
        Only frequencies up to this [rad/s] (e.g. the Nyquist frequency of a
        sampled implementation, for a continuous model of it).

    Returns
    -------
    peak, frequency [rad/s]
    """
    A, B, C, D = _abcd(sys)
    discrete = sys.isdtime(strict=True)
    dt = float(sys.dt) if discrete else 0.0
    nyq = math.pi / dt if discrete else math.inf
    top = min(nyq, max_frequency) if max_frequency is not None else nyq
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    if discrete and poles.size:
        nz = np.abs(poles) > 0
        poles = np.log(poles[nz]) / dt
    wn = np.abs(poles)
    wn_pos = wn[wn > 1e-9]
    lo = max(1e-6, 1e-2 * float(np.min(wn_pos))) if wn_pos.size else 1e-3
    hi = 1e2 * float(np.max(wn_pos)) if wn_pos.size else 1e3
    hi = min(hi, top * (1 - 1e-12)) if math.isfinite(top) else hi
    lo = min(lo, 0.5 * hi)
    w = [np.logspace(math.log10(lo), math.log10(hi), n_grid)]
    for p, r in zip(poles, wn):
        if r > 1e-9:
            z = -p.real / r
            if z < 0.5:
                w.append(r * (1.0 + max(z, 1e-7) * np.linspace(-6.0, 6.0, 41)))
    w.append(np.array([hi]))
    w = np.concatenate(w)
    w = np.unique(w[(w > 0) & (w <= hi)])
    w = np.concatenate([[0.0], w])

    def x_of(om: np.ndarray) -> np.ndarray:
        return np.exp(1j * om * dt) if discrete else 1j * om

    with np.errstate(all="ignore"):
        g = _sigma_max_at(A, B, C, D, x_of(w))
    g = np.where(np.isfinite(g), g, 0.0)
    best = int(np.argmax(g))
    peak, wpk = float(g[best]), float(w[best])
    inner = np.nonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:]))[0] + 1
    cand = inner[np.argsort(g[inner])[::-1][:8]]
    for i in cand:
        a, b = float(w[i - 1]), float(w[i + 1])

        def f(om: float) -> float:
            return -float(_sigma_max_at(A, B, C, D, x_of(np.array([om])))[0])

        r = minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-12 * b})
        if -r.fun > peak:
            peak, wpk = float(-r.fun), float(r.x)
    if not discrete and max_frequency is None and D.size:
        dinf = float(np.linalg.norm(D, 2))
        if dinf > peak:
            peak, wpk = dinf, math.inf
    return peak, wpk


def ref_hinf_norm(sys: control.StateSpace, *, max_frequency: float | None = None) -> float:
    """The previous ``hinf_norm``: AB13DD reconciled with :func:`ref_peak_gain_sweep`."""
    if not is_stable(sys):
        return math.inf
    sw, _ = ref_peak_gain_sweep(sys, max_frequency=max_frequency)
    if max_frequency is not None and not sys.isdtime(strict=True):
        return sw
    ab, _ = hinf_norm_ab13dd(sys)
    if abs(ab - sw) <= _AGREE_RTOL * max(ab, sw, 1e-300) or sw > ab:
        return max(ab, sw)
    return sw if hinf_level_certified(sys, sw * (1.0 + 1e-5)) else ab


def ref_freqresp(sys: control.LTI, w: np.ndarray) -> np.ndarray:
    """SISO frequency response by one ``scipy.linalg.solve`` with the original matrices per frequency.

    Not python-control's ``sys(x)`` (SLICOT TB05AD, a Hessenberg reduction): on the
    discrete paper position loop it is off by 5e-5 at the gain crossover, against
    3e-9 for this solve (both compared with a 40-digit mpmath solve).  The previous
    ``freqresp`` used the eigendecomposition there and was off by 4e-4.
    """
    s = control.ss(sys)
    A, B, C, D = (np.asarray(m, float) for m in (s.A, s.B, s.C, s.D))
    x = np.exp(1j * w * float(s.dt)) if s.isdtime(strict=True) else 1j * w
    eye = np.eye(A.shape[0])
    with warnings.catch_warnings():  # near a pole on the unit circle (an integrator at w -> 0)
        warnings.simplefilter("ignore", la.LinAlgWarning)
        return np.array([(C @ la.solve(xk * eye - A, B) + D)[0, 0] for xk in x])


def ref_sens(L: control.StateSpace) -> tuple[control.StateSpace, control.StateSpace]:
    """S = 1/(1+L), T = 1 - S (the previous ``_sens``)."""
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    k = 1.0 / (1.0 + float(D.reshape(())))
    As, dt = A - k * B @ C, timebase(L)
    return control.ss(As, k * B, -k * C, [[k]], dt), control.ss(As, k * B, k * C, [[1.0 - k]], dt)


def ref_classical_margins(L: control.StateSpace, *, n_freq: int = 4000) -> tuple[float, float]:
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
    h = ref_freqresp(L, w).reshape(-1)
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


def ref_load_metrics(
    loop: ClosedLoop, error_output: str, twist_outputs: tuple[str, str], minimum_horizon: float
):
    """The previous ``load_metrics`` on :func:`ref_step_response`."""
    sys = loop.sys
    t = time_grid(sys, response_horizon(sys, max(minimum_horizon, IAE_WINDOW)))
    y = ref_step_response(sys, 1, t)
    e = y[loop.index(error_output)]
    ae = np.abs(e)
    peak = float(np.max(ae))
    rec, recovered = _band_time(t, e, RECOVERY_FRACTION * peak) if peak > 0 else (0.0, True)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (ae[1:] + ae[:-1]) * np.diff(t))])
    ilv = loop.index(twist_outputs[1])
    twist = y[loop.index(twist_outputs[0])] - y[ilv]
    tail = twist[t >= RING_AFTER]
    tpk = float(np.max(np.abs(twist)))
    rings = bool(tpk > 0 and tail.size and np.max(np.abs(tail)) > RING_FRACTION * tpk)
    return LoadMetrics(
        float(np.interp(rec, t, cum)),
        peak,
        rec,
        recovered,
        float(np.interp(min(IAE_WINDOW, t[-1]), t, cum)),
        float(np.max(np.abs(y[ilv]))),
        rings,
        float(t[-1]),
    )


def ref_loop_metrics(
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
    """The previous ``loop_metrics``, built from the reference functions above."""
    sys = loop.sys
    zmin, wz = zeta_min(sys)
    if not is_stable(sys):
        return LoopMetrics(
            False, None, None, zmin, wz, math.inf, math.inf, math.inf, 0.0, 0.0, 0.0, math.inf, math.inf, True
        )
    horizon = response_horizon(sys, t_ref)
    t = time_grid(sys, horizon)
    im, il = loop.index(reference_output), loop.index(link_output)
    y = ref_step_response(sys, 0, t)
    dc = control.dcgain(control.ss(sys.A, sys.B[:, :1], sys.C[im : im + 1], sys.D[im : im + 1, :1], sys.dt))
    S, T = ref_sens(control.ss(loop.L))
    gm, pm = ref_classical_margins(loop.L)
    dm_sys = control.ss(S.A, S.B, 2 * np.asarray(S.C), 2 * np.asarray(S.D) - 1.0, timebase(S))
    dm = ref_hinf_norm(dm_sys)
    ld = ref_load_metrics(
        loop, load_error_output, twist_outputs or ("motor_velocity", "link_velocity"), t_load
    )
    io = loop.index(current_output)
    ch = control.ss(sys.A, sys.B[:, 2:3], sys.C[io : io + 1], sys.D[io : io + 1, 2:3], timebase(sys))
    return LoopMetrics(
        stable=True,
        motor=step_metrics(t, y[im]),
        link=step_metrics(t, y[il]),
        zeta_min=zmin,
        zeta_min_frequency=wz,
        steady_state_error=abs(1.0 - float(np.real(dc))),
        sensitivity_peak=ref_hinf_norm(S),
        complementary_peak=ref_hinf_norm(T),
        gain_margin=gm,
        phase_margin=pm,
        disk_margin=2.0 / dm if dm > 0 else math.inf,
        load_iae=ld.iae,
        load_link_peak=ld.link_peak,
        load_rings=ld.rings,
        noise_gain=ref_hinf_norm(ch, max_frequency=None if sys.isdtime(strict=True) else nyquist),
        slowest_time_constant=slowest_time_constant(sys),
        load_peak=ld.peak,
        load_recovery_time=ld.recovery_time,
        load_recovered=ld.recovered,
        load_iae_10s=ld.iae_10s,
        horizon=horizon,
        current_peak=float(np.max(np.abs(y[loop.index(current_output)]))),
    )
