"""Independent system norms.

Every gamma the synthesis reports is re-checked here, with code that shares
nothing with the synthesis.  The peak gain :func:`hinf_norm` is computed two
independent ways and the two are reconciled:

* SLICOT AB13DD (through Slycot), the two-step Bruinsma-Steinbuch iteration;
* :func:`peak_gain_sweep`: the largest singular value on a dense logarithmic
  frequency grid, with extra points packed around every lightly damped pole
  (``omega_n (1 +- k zeta)``) and the largest local maxima refined; the
  responses come from one decomposition of ``A`` checked against LU solves
  with the original matrices, which give the values where the two disagree
  (:func:`peak_gain_sweep`), and share no code with AB13DD.

A sweep value is attained at a frequency, so it is a true lower bound of the
norm; when AB13DD returns less than the sweep (seen on ``S = 1/(1 + L)`` of a
loop with an integrator: AB13DD gave 1.0, the sweep 1.10) the sweep wins.  When
AB13DD returns more, :func:`hinf_level_certified` (a Hamiltonian eigenvalue
test, Boyd-Balakrishnan-Kabamba 1989) decides whether the sweep missed a
peak.  Neither route alone is trusted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as la
import slycot
from scipy.optimize import minimize_scalar

from ..errors import LpvHinfError
from .frequency import ResponseEvaluator, lu_response

__all__ = [
    "NormEstimate",
    "hinf_norm",
    "hinf_norm_checked",
    "hinf_norms_checked",
    "hinf_norm_ab13dd",
    "peak_gain_sweep",
    "peak_gain_sweeps",
    "hinf_level_certified",
    "is_stable",
    "spectral_abscissa",
]

_AGREE_RTOL = 1e-6  # AB13DD and the sweep agree when within this relative gap


def _abcd(sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(sys, control.StateSpace):
        sys = control.ss(sys)
    return (
        np.asarray(sys.A, float),
        np.asarray(sys.B, float),
        np.asarray(sys.C, float),
        np.asarray(sys.D, float),
    )


def _finite_abcd(sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The matrices of ``sys``, refusing NaN or inf (a norm of them would be meaningless)."""
    A, B, C, D = _abcd(sys)
    if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
        raise LpvHinfError("hinf_norm: system matrices contain NaN or inf")
    return A, B, C, D


def spectral_abscissa(sys: control.StateSpace) -> float:
    """Largest real part (continuous) or largest modulus (discrete) of the poles."""
    A = _abcd(sys)[0]
    if A.size == 0:
        return -math.inf if not sys.isdtime(strict=True) else 0.0
    ev = np.linalg.eigvals(A)
    return float(np.max(np.abs(ev))) if sys.isdtime(strict=True) else float(np.max(ev.real))


def is_stable(sys: control.StateSpace, *, margin: float = 0.0) -> bool:
    """True when every pole lies strictly inside the stability region.

    ``margin`` tightens the test: Re(p) < -margin (continuous) or
    |p| < 1 - margin (discrete).
    """
    a = spectral_abscissa(sys)
    return a < 1.0 - margin if sys.isdtime(strict=True) else a < -margin


def hinf_norm_ab13dd(sys: control.StateSpace, *, tol: float = 1e-10) -> tuple[float, float]:
    """H-infinity norm and peak frequency by SLICOT AB13DD alone (no cross-check).

    Prefer :func:`hinf_norm`, which reconciles this value with a frequency sweep.

    Parameters
    ----------
    sys : control.StateSpace
        Stable continuous- or discrete-time system.
    tol : float
        Relative accuracy requested from AB13DD.

    Returns
    -------
    norm : float
        Peak of the largest singular value over frequency (``inf`` if unstable).
    fpeak : float
        Frequency of the peak in rad/s (for discrete systems, rad/s using the
        sample time).
    """
    A, B, C, D = _finite_abcd(sys)
    if not is_stable(sys):
        return math.inf, math.nan
    return _ab13dd(A, B, C, D, float(sys.dt) if sys.isdtime(strict=True) else None, tol)


def _ab13dd(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float | None, tol: float = 1e-10
) -> tuple[float, float]:
    """AB13DD on the matrices of a stable system with finite entries (``dt``: None when continuous)."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0, 0.0
    dico = "D" if dt is not None else "C"
    gpeak, fpeak = slycot.ab13dd(dico, "I", "S", "D", n, m, p, A, np.eye(n), B, C, D, tol=tol)
    if dt is not None:
        fpeak = float(fpeak) / dt
    return float(gpeak), float(fpeak)


def _sigma_max(G: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix of the stack ``G`` (shape ``(w, p, m)``)."""
    if G.shape[1] == 1 or G.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(G) ** 2, axis=(1, 2)))
    return np.linalg.svd(G, compute_uv=False)[:, 0]


class _Modal:
    """``C (x I - A)^-1 B + D`` from the eigendecomposition, computed once (``ok``: well conditioned)."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> None:
        self.lam, V = np.linalg.eig(A)
        self.ok = bool(np.linalg.cond(V) <= _EIG_COND_LIMIT)
        if self.ok:
            self.cv = C @ V
            self.vb = np.linalg.solve(V, B)
            self.D = D

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, complex).reshape(-1)
        return np.einsum("pi,wi,im->wpm", self.cv, 1.0 / (x[:, None] - self.lam[None, :]), self.vb) + self.D


_REFINE_POINTS = 9  # samples per bracket and zoom step (the bracket shrinks 4-fold per step)
_REFINE_XTOL = 1e-12  # relative width of a bracket at which the zoom stops
_REFINE_VTOL = 1e-12  # ... or relative spread of its samples (the peak cannot be higher by more)
_REFINE_WITHIN = 0.9  # local maxima refined: those at least this fraction of the largest one
_EIG_COND_LIMIT = 1e8  # eigenvectors conditioned better than this: the modal formula is tried
_MODAL_RTOL = 1e-9  # ... and kept when within this (times the peak) of LU at the probes
_FAST_RTOL = 1e-3  # the fast grid is trusted to locate peaks when within this (times the peak) of LU
_PROBE_EVERY = 32  # ... checked at the located peaks and at every this many grid points


def _refine_peaks(
    sigma: Callable[[np.ndarray, np.ndarray], np.ndarray], lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Largest sampled value of ``sigma`` in each bracket ``[lo_k, hi_k]``, zooming in on it.

    Every step samples each bracket at :data:`_REFINE_POINTS` equally spaced
    frequencies (all brackets in one batch: ``sigma(om, k)`` gets the frequencies
    ``om`` of shape ``(brackets, points)`` and the brackets' indices ``k``, and
    returns the values in that shape) and keeps the two intervals around the
    best sample.  A bracket is done when it is narrower than
    :data:`_REFINE_XTOL` times its upper end, or when its samples differ by
    less than :data:`_REFINE_VTOL` of their largest (near a smooth maximum the
    peak exceeds the best sample by less than that spread).  The values
    returned are attained (sampled), so each is a lower bound of the peak in
    its bracket.
    """
    lo, hi = np.array(lo, float), np.array(hi, float)
    best_v = np.full(lo.size, -np.inf)
    best_w = 0.5 * (lo + hi)
    frac = np.linspace(0.0, 1.0, _REFINE_POINTS)
    live = np.ones(lo.size, bool)
    for _ in range(60):  # 4^20 > 1e12: the loop ends after at most about 20 steps
        idx = np.nonzero(live)[0]
        om = lo[idx, None] + (hi - lo)[idx, None] * frac[None, :]
        with np.errstate(all="ignore"):
            g = sigma(om, idx)
        g = np.where(np.isfinite(g), g, -np.inf)
        j = np.argmax(g, axis=1)
        k = np.arange(idx.size)
        gj = g[k, j]
        better = gj > best_v[idx]
        best_v[idx] = np.where(better, gj, best_v[idx])
        best_w[idx] = np.where(better, om[k, j], best_w[idx])
        step = (hi[idx] - lo[idx]) / (_REFINE_POINTS - 1)
        lo[idx] = np.maximum(lo[idx], om[k, j] - step)
        hi[idx] = np.minimum(hi[idx], om[k, j] + step)
        flat = gj - np.min(g, axis=1) <= _REFINE_VTOL * np.abs(gj)
        narrow = hi[idx] - lo[idx] <= _REFINE_XTOL * np.abs(hi[idx])
        live[idx[flat | narrow]] = False
        if not np.any(live):
            break
    return best_v, best_w


def _sweep_grid(poles: np.ndarray, top: float, n_grid: int) -> tuple[np.ndarray, float]:
    """The sweep's frequencies (see :func:`peak_gain_sweep`) and their upper end ``hi``."""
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
    return np.concatenate([[0.0], w]), hi


def _local_maxima(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The eight largest interior local maxima of ``g`` and those with the global maximum (indices)."""
    inner = np.nonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:]))[0] + 1
    cand = inner[np.argsort(g[inner])[::-1][:8]]
    return cand, np.unique(np.append(cand, int(np.argmax(g))))


def peak_gain_sweep(
    sys: control.StateSpace, *, max_frequency: float | None = None, n_grid: int = 3000
) -> tuple[float, float]:
    """Peak gain by a dense frequency sweep with local refinement.

    The grid is logarithmic from a hundredth of the slowest pole (or zero)
    to a hundred times the fastest (continuous) or to the Nyquist frequency
    (discrete), with 41 extra points in ``omega_n (1 +- 6 zeta)`` around every
    pole of damping ``zeta < 0.5`` (a resonance of width ``2 zeta omega_n``
    cannot fall between grid points).  The value is attained at the returned
    frequency, so it never exceeds the true norm.  Evaluation:

    * well-conditioned eigenvectors (condition <= 1e8) whose modal formula
      agrees with an LU solve to 1e-9 of the peak at the probe points (the
      located peaks and every 32nd grid point): the grid and the refinement
      use the eigendecomposition, computed once, and each of the eight
      largest local maxima is refined by a bounded scalar search between its
      neighbours (to 1e-12 relative in frequency);
    * otherwise (ill-conditioned eigenvectors, e.g. a discrete loop with
      clustered poles near ``z = 1``, or a pole a million times faster than
      the others) every value that can be returned is an LU solve with the
      original matrices (:func:`lpv_hinf.lti.frequency.lu_response`); the fast
      grid (modal or Schur form) only locates the peaks, and is replaced by LU
      everywhere when it is off by more than 0.1 % of the peak at the probes.
      Of the eight largest local maxima those within 10 % of the largest (a
      grid point is within about 1 % of its resonance peak) are refined
      together by a zoom (:func:`_refine_peaks`) until the samples of a
      bracket agree to 1e-12.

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

    See Also
    --------
    peak_gain_sweeps : the same sweep for several output channels of one system.
    """
    p = _abcd(sys)[2].shape[0]
    return peak_gain_sweeps(sys, [range(p)], max_frequency=max_frequency, n_grid=n_grid)[0]


def peak_gain_sweeps(
    sys: control.StateSpace,
    channels: Sequence[Sequence[int]],
    *,
    max_frequency: float | None = None,
    n_grid: int = 3000,
) -> list[tuple[float, float]]:
    """:func:`peak_gain_sweep` of several output channels of one system, from one decomposition.

    ``channels[k]`` lists the outputs of channel ``k`` (all inputs); the result
    ``k`` is the sweep's peak and frequency of the system with those outputs
    alone, by the rules of :func:`peak_gain_sweep`, applied to each channel on
    its own (its own probes, its own choice between the modal refinement and
    LU, its own brackets).  What the channels share is what depends on ``A``
    and ``B`` only: the grid (from the poles), the eigendecomposition or Schur
    form, and the LU solves of ``(x I - A) v = B`` at the frequencies that
    several channels need.  The responses of a channel are its rows of the
    shared ones, equal to those of the channel's own system up to the rounding
    of the last product with ``C``.  Used for ``S``, ``T`` and ``S - T`` of one
    loop, which differ only in ``C`` and ``D``.

    Returns
    -------
    list of (peak, frequency [rad/s]), one per channel
    """
    A, B, C, D = _abcd(sys)
    rows = [np.asarray(list(c), int) for c in channels]
    discrete = sys.isdtime(strict=True)
    dt = float(sys.dt) if discrete else 0.0
    nyq = math.pi / dt if discrete else math.inf
    top = min(nyq, max_frequency) if max_frequency is not None else nyq
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
    if discrete and poles.size:
        nz = np.abs(poles) > 0
        poles = np.log(poles[nz]) / dt
    w, hi = _sweep_grid(poles, top, n_grid)

    def x_of(om: np.ndarray) -> np.ndarray:
        return np.exp(1j * om * dt) if discrete else 1j * om

    def lu(om: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):
            return lu_response(A, B, C, D, x_of(om))

    def sig(G: np.ndarray, k: int) -> np.ndarray:
        """Finite largest singular values of channel ``k`` of the responses ``G`` (0 where not finite)."""
        with np.errstate(all="ignore"):
            g = _sigma_max(G[:, rows[k], :])
        return np.where(np.isfinite(g), g, 0.0)

    modal = _Modal(A, B, C, D) if A.size else None
    ev = modal if modal is not None and modal.ok else ResponseEvaluator(A, B, C, D)
    with np.errstate(all="ignore"):
        G = ev(x_of(w))
    every = np.arange(0, w.size, _PROBE_EVERY)
    g = [sig(G, k) for k in range(len(rows))]
    found = [_local_maxima(gk) for gk in g]
    probes = [np.unique(np.concatenate([tops, every])) for _, tops in found]
    union = np.unique(np.concatenate(probes))
    G_union = lu(w[union])
    out: list[tuple[float, float]] = []
    lu_grid: np.ndarray | None = None
    brackets: list[tuple[int, np.ndarray]] = []  # (channel, candidates) refined by LU below
    for k in range(len(rows)):
        (cand, tops), probe = found[k], probes[k]
        gp = sig(G_union[np.searchsorted(union, probe)], k)
        gk = g[k]
        gap = float(np.max(np.abs(gp - gk[probe]))) / max(float(np.max(gp)), 1e-300)
        if ev is modal and gap <= _MODAL_RTOL:
            # the eigendecomposition is as good as LU here: refine with it (one bounded scalar search each)
            best = int(np.argmax(gk))
            peak, wpk = float(gk[best]), float(w[best])
            for i in cand:
                a, b = float(w[i - 1]), float(w[i + 1])

                def f(om: float, k: int = k) -> float:
                    return -float(_sigma_max(modal(x_of(np.array([om])))[:, rows[k], :])[0])

                r = minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-12 * b})
                if -r.fun > peak:
                    peak, wpk = float(-r.fun), float(r.x)
            out.append((peak, wpk))
            continue
        # every value by LU; the fast grid only locates the peaks, unless it is off by too much
        ge = gp[np.searchsorted(probe, tops)]
        if gap > _FAST_RTOL:
            if lu_grid is None:
                lu_grid = lu(w)
            gk = sig(lu_grid, k)
            cand, tops = _local_maxima(gk)
            ge = gk[tops]
        best = int(np.argmax(ge))
        peak, wpk = float(ge[best]), float(w[tops[best]])
        out.append((peak, wpk))
        cand = cand[ge[np.searchsorted(tops, cand)] >= _REFINE_WITHIN * peak]
        if cand.size:
            brackets.append((k, cand))
    if brackets:
        owner = np.concatenate([np.full(c.size, k) for k, c in brackets])
        cand = np.concatenate([c for _, c in brackets])

        def sigma(om: np.ndarray, idx: np.ndarray) -> np.ndarray:
            Gs = lu(om.reshape(-1)).reshape(om.shape + D.shape)
            vals = np.empty(om.shape)
            for k in np.unique(owner[idx]):
                sel = owner[idx] == k
                vals[sel] = _sigma_max(Gs[sel].reshape((-1,) + D.shape)[:, rows[k], :]).reshape(
                    -1, om.shape[1]
                )
            return vals

        vals, freqs = _refine_peaks(sigma, w[cand - 1], w[cand + 1])
        for k, _ in brackets:
            mine = owner == k
            j = int(np.argmax(np.where(mine, vals, -np.inf)))
            if vals[j] > out[k][0]:
                out[k] = (float(vals[j]), float(freqs[j]))
    if not discrete and max_frequency is None and D.size:
        for k in range(len(rows)):
            dinf = float(np.linalg.norm(D[rows[k]], 2))
            if dinf > out[k][0]:
                out[k] = (dinf, math.inf)
    return out


@dataclass(frozen=True)
class NormEstimate:
    """An H-infinity norm with the evidence behind it.

    ``value`` is what the project reports; ``ab13dd`` and ``sweep`` are the two
    independent computations and ``method`` says which one decided
    (``"agree"``, ``"sweep"`` when AB13DD was below an attained sweep value,
    ``"ab13dd"`` when the Hamiltonian test confirmed a peak the sweep missed,
    ``"sweep-certified"`` when it showed AB13DD too high).
    """

    value: float
    frequency: float
    ab13dd: float
    sweep: float
    method: str


def hinf_norm_checked(sys: control.StateSpace, *, max_frequency: float | None = None) -> NormEstimate:
    """H-infinity norm by AB13DD and by :func:`peak_gain_sweep`, reconciled.

    With ``max_frequency`` (a continuous model evaluated only up to, say, the
    Nyquist frequency of its implementation) the sweep alone is used.
    """
    p = _abcd(sys)[2].shape[0]
    return hinf_norms_checked(sys, [range(p)], max_frequency=max_frequency)[0]


def hinf_norms_checked(
    sys: control.StateSpace, channels: Sequence[Sequence[int]], *, max_frequency: float | None = None
) -> list[NormEstimate]:
    """:func:`hinf_norm_checked` of several output channels of one system (outputs ``channels[k]``).

    The sweeps share one decomposition (:func:`peak_gain_sweeps`); AB13DD, and
    the Hamiltonian test where it decides, run on each channel's own system, so
    every value is reconciled exactly as :func:`hinf_norm_checked` would.
    """
    A, B, C, D = _finite_abcd(sys)
    if not is_stable(sys):
        return [NormEstimate(math.inf, math.nan, math.inf, math.inf, "unstable") for _ in channels]
    sweeps = peak_gain_sweeps(sys, channels, max_frequency=max_frequency)
    if max_frequency is not None and not sys.isdtime(strict=True):
        return [NormEstimate(sw, wsw, math.nan, sw, "sweep") for sw, wsw in sweeps]
    out = []
    dt = float(sys.dt) if sys.isdtime(strict=True) else None
    for c, (sw, wsw) in zip(channels, sweeps):
        r = np.asarray(list(c), int)
        whole = r.size == C.shape[0] and np.array_equal(r, np.arange(r.size))
        Cr, Dr = (C, D) if whole else (C[r], D[r])
        ab, wab = _ab13dd(A, B, Cr, Dr, dt)  # stable and finite: checked above
        if abs(ab - sw) <= _AGREE_RTOL * max(ab, sw, 1e-300):
            out.append(NormEstimate(max(ab, sw), wab if ab >= sw else wsw, ab, sw, "agree"))
        elif sw > ab:
            out.append(NormEstimate(sw, wsw, ab, sw, "sweep"))
        # AB13DD above every swept value: did the sweep miss a narrow peak?
        elif hinf_level_certified(sys if whole else control.ss(A, B, Cr, Dr, sys.dt), sw * (1.0 + 1e-5)):
            out.append(NormEstimate(sw, wsw, ab, sw, "sweep-certified"))
        else:
            out.append(NormEstimate(ab, wab, ab, sw, "ab13dd"))
    return out


def hinf_norm(sys: control.StateSpace, *, max_frequency: float | None = None) -> tuple[float, float]:
    """H-infinity norm and peak frequency [rad/s], cross-checked two ways.

    ``inf`` for an unstable system.  See :func:`hinf_norm_checked` for the
    evidence and the rule that reconciles AB13DD with the frequency sweep.
    """
    e = hinf_norm_checked(sys, max_frequency=max_frequency)
    return e.value, e.frequency


def hinf_level_certified(sys: control.StateSpace, level: float, *, rtol: float = 1e-8) -> bool:
    """True when ``||sys||_inf < level`` by a Hamiltonian eigenvalue test.

    For a stable continuous system with ``sigma_max(D) < level`` the norm is
    below ``level`` exactly when the Hamiltonian matrix of the bounded-real
    lemma has no purely imaginary eigenvalue (Boyd, Balakrishnan & Kabamba 1989).
    Discrete systems are mapped to continuous time by the bilinear transform,
    which preserves the H-infinity norm.
    """
    if level <= 0:
        return False
    if not is_stable(sys):
        return False
    A, B, C, D = _abcd(sys)
    if sys.isdtime(strict=True):
        # Bilinear map z = (1+s)/(1-s): norm-preserving, stable -> stable.
        n = A.shape[0]
        I = np.eye(n)
        M = la.solve(I + A, np.eye(n))
        Ac = (A - I) @ M
        Bc = math.sqrt(2.0) * M @ B
        Cc = math.sqrt(2.0) * C @ M
        Dc = D - C @ M @ B
        A, B, C, D = Ac, Bc, Cc, Dc
    if D.size and np.linalg.norm(D, 2) >= level:
        return False
    n = A.shape[0]
    if n == 0:
        return True
    g = level
    R = g * g * np.eye(D.shape[1]) - D.T @ D
    Ri = la.solve(R, np.eye(R.shape[0]), assume_a="pos")
    H = np.block(
        [
            [A + B @ Ri @ D.T @ C, B @ Ri @ B.T],
            [-C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C, -(A + B @ Ri @ D.T @ C).T],
        ]
    )
    ev = np.linalg.eigvals(H)
    scale = max(1.0, float(np.max(np.abs(ev))))
    return not np.any(np.abs(ev.real) <= rtol * scale)
