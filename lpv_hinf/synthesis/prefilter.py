"""Reference prefilters by H-infinity model matching (the second degree of freedom).

With the feedback controller ``C`` fixed, the reference enters the loop
through a stable prefilter ``F`` (``u = C (F r - y)``), so ``F`` changes the
reference response and nothing else: not the damping, the robustness, the
noise gain or the load rejection.  ``F`` is chosen so that the **link**
follows a target model ``M`` (the motor-side response is secondary: a motor
that tracks crisply can still excite the link's anti-resonance), while the
current it asks for stays bounded:

    minimize  || [ w_l (M - T_l F) ;  w_m (M - T_m F) ;  rho U F ;  delta F ] ||_inf

over stable ``F``, with ``T_l``, ``T_m`` the closed loop's reference-to-link
and reference-to-motor responses and ``U`` its reference-to-current response.
This is a standard H-infinity problem whose "measurement" is the reference
itself (``y = r``) and whose "control" is the prefilter's output; internal
stability of its closed loop is stability of ``F``.  It is solved by the same
LMI route as every other synthesis here (:func:`lpv_hinf.synthesis.hinf.synthesize`,
Riccati cross-check), then reduced by balanced truncation (``F`` is stable)
and scaled to ``F(0) = 1`` exactly.

The target is a critically damped pair, ``M = w^2 / (s + w)^2``, whose 1 %
settling time is ``MODEL_SETTLING_PRODUCT / w``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

from ..errors import SynthesisError
from ..lti.pole_zero import from_zpk, zpk
from .genplant import GeneralizedPlant
from .hinf import synthesize
from .pole_region import PoleRegion

__all__ = [
    "MODEL_SETTLING_PRODUCT",
    "PrefilterResult",
    "SLOW_DIPOLE_TOLERANCE",
    "cancel_slow_dipoles",
    "target_model",
    "model_matching_plant",
    "model_matching_prefilter",
]

#: ``w t`` at which ``(1 + w t) exp(-w t) = 0.01``: the 1 % settling of a critically damped pair
MODEL_SETTLING_PRODUCT = 6.6384


@dataclass(frozen=True)
class PrefilterResult:
    """A synthesized prefilter.

    Attributes
    ----------
    prefilter : control.StateSpace
        ``F`` (continuous, stable, ``F(0) = 1``), reduced.
    full_order : int
        Order of the H-infinity solution before reduction.
    gamma : float
        Level of the model-matching problem achieved by the full-order ``F``.
    riccati_gamma : float or None
        Checked Riccati optimum of the same problem (cross-check).
    model_settling : float
        1 % settling time [s] of the target ``M`` (of the first loop's, with several).
    """

    prefilter: control.StateSpace
    full_order: int
    gamma: float
    riccati_gamma: float | None
    model_settling: float


def _drop_fast_real_roots(F: control.StateSpace, w_max: float) -> control.StateSpace:
    """``F`` without its real poles and zeros above ``w_max`` (each factor replaced by its DC value).

    Every fast real zero goes; fast real poles go fastest first as long as ``F`` stays
    proper (a fast complex zero pair can hold one or two back).  Keeping all of them when
    one had to stay (as before) left a prefilter pole at 16 500 rad/s on a random axis,
    above the Nyquist frequency of 6 283 rad/s, which Tustin put at z = -0.6: a sampled
    mode with damping 0.16.
    """
    z, p, _ = zpk(F)
    dc = float(np.real(control.dcgain(F)))

    def fast(r: np.ndarray) -> np.ndarray:
        return (np.abs(r.imag) <= 1e-9 * np.maximum(np.abs(r), 1.0)) & (np.abs(r) > w_max)

    z2 = z[~fast(z)]
    room = max(p.size - z2.size, 0)  # poles that may go with F staying proper
    drop = [i for i in np.argsort(-np.abs(p)) if fast(p)[i]][:room]
    if z2.size == z.size and not drop:
        return F
    p2 = np.delete(p, drop)
    g = float(np.real(np.prod(-z2) / np.prod(-p2)))  # static gain of prod(s - z) / prod(s - p)
    if not (math.isfinite(g) and g != 0):
        return F
    return control.ss(from_zpk(z2, p2, dc / g))


#: a prefilter pole slower than ``1 / settling time`` is cancelled against a zero of the same
#: kind closer than this fraction of its modulus (:func:`cancel_slow_dipoles`)
SLOW_DIPOLE_TOLERANCE = 0.05


def cancel_slow_dipoles(F: control.StateSpace, rate: float) -> control.StateSpace:
    """``F`` without its slow, nearly cancelling pole-zero pairs (DC gain kept).

    A pole of ``F`` slower than ``rate`` [1/s] (real, or a complex pair of that modulus) goes
    with the nearest zero of the same kind when they are closer than
    :data:`SLOW_DIPOLE_TOLERANCE` of the pole's modulus.  Such a dipole changes the step
    response by up to about that fraction, over the pole's time constant, and is a mode
    slower than the settling time, which the creep goal counts.  It may also be there on
    purpose, inverting a slow dipole of the loop, so the caller judges ``F`` with and
    without it (:func:`lpv_hinf.workflow.two_dof.tune_velocity_prefilter`).  On random
    axis 9 of the benchmark (seed 0) the position prefilter carried one with a time
    constant of 5.8-8.7 s against a settling time of 0.42 s (2026-12-18).
    """
    z, p, _ = zpk(F)
    if p.size == 0 or z.size == 0:
        return F
    dc = float(np.real(control.dcgain(F)))
    zl, pl = list(z), list(p)
    changed = False
    for pole in sorted(p, key=abs):
        if abs(pole) >= rate or pole not in pl:
            continue
        if pole.imag < -1e-12:
            continue  # a pair is handled through its upper member
        real = abs(pole.imag) <= 1e-9 * max(abs(pole), 1e-12)
        cands = [q for q in zl if (abs(q.imag) <= 1e-9 * max(abs(q), 1e-12)) == real and (real or q.imag > 0)]
        if not cands:
            continue
        q = min(cands, key=lambda c: abs(c - pole))
        if abs(q - pole) > SLOW_DIPOLE_TOLERANCE * abs(pole):
            continue
        for group, root in ((pl, pole), (zl, q)):
            group.remove(root)
            if not real:
                group.remove(min(group, key=lambda c: abs(c - np.conj(root))))
        changed = True
    if not changed:
        return F
    zz, pp = np.array(zl, dtype=complex), np.array(pl, dtype=complex)
    g = float(np.real(np.prod(-zz) / np.prod(-pp))) if pp.size else 1.0
    if not (math.isfinite(g) and g != 0):
        return F
    return control.ss(from_zpk(zz, pp, dc / g))


def target_model(settling_time: float) -> control.StateSpace:
    """Critically damped target ``w^2 / (s + w)^2`` settling (1 %) in ``settling_time`` seconds."""
    if not (math.isfinite(settling_time) and settling_time > 0):
        raise SynthesisError(
            f"target settling time must be a positive number of seconds, got {settling_time!r}"
        )
    w = MODEL_SETTLING_PRODUCT / settling_time
    return control.ss(control.tf([w * w], [1.0, 2.0 * w, w * w]))


def _loops(R: control.StateSpace | Sequence[control.StateSpace]) -> list[control.StateSpace]:
    """The loop models as a list (one model, or several of the same loop)."""
    Rs = [control.ss(R)] if isinstance(R, control.LTI) else [control.ss(r) for r in R]
    if not Rs:
        raise SynthesisError("model matching needs at least one closed loop")
    for r in Rs:
        if r.ninputs != 1 or r.noutputs != 3:
            raise SynthesisError(
                f"model matching needs the loop's r -> [link, motor, current], got {r.noutputs}x{r.ninputs}"
            )
    return Rs


def model_matching_plant(
    R: control.StateSpace | Sequence[control.StateSpace],
    M: control.StateSpace,
    *,
    link_weight: float = 1.0,
    motor_weight: float = 0.3,
    current_weight: float = 0.0,
    effort_weight: float = 1e-3,
    tail_emphasis: float = 1.0,
    loop_weights: Sequence[float] | None = None,
) -> GeneralizedPlant:
    """Generalized plant of the model-matching problem.

    Parameters
    ----------
    R : StateSpace or sequence of StateSpace
        Closed loop from the loop's reference (after the prefilter) to
        ``[link, motor, current]`` (three outputs, one input, stable).  Several
        loops (the same feedback on the axis at several link inertias) give one
        set of error channels each, all driven by the one prefilter: the level
        ``gamma`` then bounds the matching error of every one of them (the
        prefilter sees only the reference, so stacking the models is exact, not
        a relaxation).
    M : StateSpace or sequence of StateSpace
        Target model (SISO, stable, ``M(0) = 1``), or one per loop of ``R``.
    link_weight, motor_weight, current_weight, effort_weight : float
        ``w_l``, ``w_m``, ``rho`` and ``delta`` of the criterion (``delta > 0``
        keeps ``D12`` of full rank).
    tail_emphasis : float
        ``k >= 1``: the link errors are weighted by ``(s + w)/(s + w/k)`` (gain
        ``k`` at low frequency, 1 above the target's bandwidth ``w``), so a slow
        residual of the link response -- the tail a 1 % band sees -- costs
        ``k`` times more than a fast transient.
    loop_weights : sequence of float, optional
        A factor on the three error channels of each loop (default 1 each).

    Returns
    -------
    GeneralizedPlant
        Inputs ``[r, v]``, outputs ``[z_link, z_motor, z_current]`` per loop, then
        ``[z_effort, y = r]``.
    """
    Rs = _loops(R)
    Ms = [control.ss(M)] * len(Rs) if isinstance(M, control.LTI) else [control.ss(m) for m in M]
    if len(Ms) != len(Rs):
        raise SynthesisError(f"model matching needs one target per loop: {len(Rs)} loops, {len(Ms)} targets")
    lw = [1.0] * len(Rs) if loop_weights is None else [float(x) for x in loop_weights]
    if len(lw) != len(Rs) or not all(math.isfinite(x) and x > 0 for x in lw):
        raise SynthesisError(f"model matching needs one positive weight per loop, got {loop_weights!r}")
    one = control.ss([], [], [], [[1.0]])
    blocks = []
    for r, Mi, k in zip(Rs, Ms, lw, strict=True):
        wl, wm, rho = k * float(link_weight), k * float(motor_weight), k * float(current_weight)
        Am, Bm, Cm, Dm = (np.asarray(m, float) for m in (Mi.A, Mi.B, Mi.C, Mi.D))
        nm = Am.shape[0]
        dm = float(Dm.reshape(()))
        Ar, Br, Cr, Dr = (np.asarray(m, float) for m in (r.A, r.B, r.C, r.D))
        nr = Ar.shape[0]
        # states [x_loop, x_model]; inputs [r, v]; outputs the three errors of this loop
        A = np.block([[Ar, np.zeros((nr, nm))], [np.zeros((nm, nr)), Am]])
        B = np.block([[np.zeros((nr, 1)), Br], [Bm, np.zeros((nm, 1))]])
        C = np.vstack(
            [
                np.hstack([-wl * Cr[0], wl * Cm[0]]),
                np.hstack([-wm * Cr[1], wm * Cm[0]]),
                np.hstack([rho * Cr[2], np.zeros(nm)]),
            ]
        )
        D = np.array([[wl * dm, -wl * Dr[0, 0]], [wm * dm, -wm * Dr[1, 0]], [0.0, rho * Dr[2, 0]]])
        Pi = control.ss(A, B, C, D)
        if tail_emphasis > 1.0:
            w = float(np.max(np.abs(np.linalg.eigvals(Am)))) if nm else 1.0
            We = control.ss(control.tf([1.0, w], [1.0, w / float(tail_emphasis)]))
            Pi = control.series(Pi, control.append(We, one, one))
        blocks.append(Pi)
    # the tail: effort and measurement (y = r) do not depend on the loops
    tail = control.ss([], [], [], [[0.0, float(effort_weight)], [1.0, 0.0]])
    P = blocks[0]
    for b in blocks[1:] + [tail]:
        P = _stack_outputs(P, b)
    names = []
    for i in range(len(Rs)):
        sfx = "" if len(Rs) == 1 else f"_{i}"
        names += [f"link_error{sfx}", f"motor_error{sfx}", f"current{sfx}"]
    return GeneralizedPlant(P, 1, 1, 3 * len(Rs) + 1, 1, ("r",), (*names, "effort"))


def _stack_outputs(a: control.StateSpace, b: control.StateSpace) -> control.StateSpace:
    """``[a; b]``: the same inputs, the outputs of ``a`` above those of ``b`` (states side by side)."""
    na, nb, m = a.nstates, b.nstates, a.ninputs

    def mat(x: object, rows: int, cols: int) -> np.ndarray:
        return np.asarray(x, float).reshape(rows, cols) if rows * cols else np.zeros((rows, cols))

    A = np.block([[mat(a.A, na, na), np.zeros((na, nb))], [np.zeros((nb, na)), mat(b.A, nb, nb)]])
    B = np.vstack([mat(a.B, na, m), mat(b.B, nb, m)])
    C = np.block(
        [
            [mat(a.C, a.noutputs, na), np.zeros((a.noutputs, nb))],
            [np.zeros((b.noutputs, na)), mat(b.C, b.noutputs, nb)],
        ]
    )
    D = np.vstack([mat(a.D, a.noutputs, m), mat(b.D, b.noutputs, m)])
    return control.ss(A, B, C, D)


def model_matching_prefilter(
    R: control.StateSpace | Sequence[control.StateSpace],
    settling_time: float | Sequence[float],
    *,
    link_weight: float = 1.0,
    motor_weight: float = 0.3,
    current_weight: float = 0.0,
    effort_weight: float = 1e-3,
    tail_emphasis: float = 30.0,
    order: int = 6,
    max_frequency: float | None = None,
    min_damping: float | None = None,
    solver: str = "CLARABEL",
    backoff: float = 0.01,
    loop_weights: Sequence[float] | None = None,
) -> PrefilterResult:
    """The prefilter that makes the link follow a critically damped target.

    Parameters
    ----------
    R : StateSpace or sequence of StateSpace
        Closed loop ``r -> [link, motor, current]`` with the feedback in place;
        several loops (the feedback on the axis at several link inertias): one
        prefilter that matches the target on every one of them
        (:func:`model_matching_plant`).
    settling_time : float or sequence of float
        1 % settling time [s] of the target model; with several loops, one
        target for all or one per loop (e.g. the reference PI's own settling on
        each axis).
    order : int
        Largest order of the delivered ``F`` (balanced truncation of the
        H-infinity solution; its Hankel singular values decay fast, since
        ``F`` only needs to act up to the loop's bandwidth).
    max_frequency : float, optional
        Real poles and zeros of ``F`` faster than this [rad/s] are removed
        with their static gain kept (``a/(s + a) -> 1``): they act far above
        the loop's bandwidth, and in discrete time they would land next to
        ``z = -1``.
    min_damping : float, optional
        Impose this damping on every pole of the model-matching closed loop
        (an LMI region, :func:`lpv_hinf.synthesis.hinf.synthesize`): the
        loop's own poles are fixed there, so it must not exceed their damping;
        it keeps ``F`` from inverting a lightly damped mode.
    solver, backoff
        As :func:`lpv_hinf.synthesis.hinf.synthesize`.
    loop_weights : sequence of float, optional
        As :func:`model_matching_plant`.

    Raises
    ------
    SynthesisError
        When the loop is unstable or no stable prefilter results.
    """
    Rs = _loops(R)
    for r in Rs:
        if np.max(np.linalg.eigvals(np.asarray(r.A, float)).real, initial=-1.0) >= 0:
            raise SynthesisError("the closed loop is not stable: no prefilter can be designed for it")
    times = [float(settling_time)] if np.isscalar(settling_time) else [float(t) for t in settling_time]
    M = [target_model(t) for t in times] if len(times) > 1 else target_model(times[0])
    gp = model_matching_plant(
        Rs,
        M,
        link_weight=link_weight,
        motor_weight=motor_weight,
        current_weight=current_weight,
        effort_weight=effort_weight,
        tail_emphasis=tail_emphasis,
        loop_weights=loop_weights,
    )
    region = None if min_damping is None else PoleRegion(min_damping=float(min_damping))
    syn = synthesize(gp, solver=solver, backoff=max(backoff, 0.05) if region else backoff, pole_region=region)
    F = control.ss(syn.controller)
    full = int(F.nstates)
    if full and np.max(np.linalg.eigvals(np.asarray(F.A, float)).real) >= 0:
        raise SynthesisError("the model-matching solution is not a stable prefilter")
    if full > order:
        F = control.ss(control.balred(F, order, method="truncate"))
    if max_frequency is not None and F.nstates:
        F = _drop_fast_real_roots(F, float(max_frequency))
    if F.nstates and np.max(np.linalg.eigvals(np.asarray(F.A, float)).real) >= 0:
        raise SynthesisError("the reduced prefilter is not stable")
    dc = float(np.real(control.dcgain(F)))
    if not (math.isfinite(dc) and dc > 0):
        raise SynthesisError(f"the prefilter's static gain is {dc:.3g}: cannot scale it to F(0) = 1")
    F = control.ss(F.A, F.B, np.asarray(F.C) / dc, np.asarray(F.D) / dc)
    return PrefilterResult(F, full, float(syn.gamma), syn.riccati_gamma, times[0])
