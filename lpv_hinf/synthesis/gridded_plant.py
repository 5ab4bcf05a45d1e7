"""The velocity loop's generalized plant on a grid, for the rate-bounded LPV synthesis.

:func:`lpv_hinf.synthesis.polytopic.polytopic_plant` writes the weighted velocity
plant affine in ``theta = (1/J_l, K, K/J_l)`` with the zero-preserving weights in
their parameter-continuous form: the plant zeros and the gain of ``W_T*`` follow
the plant (eq. 15-21 of the seed paper), the other parts are frozen at a
reference point.  The polytopic synthesis needs the measurement behind a filter so
that ``C2`` does not depend on the parameters.  The gridded synthesis of Wu et al.
(1996) lets ``B2, C2, D12, D21`` vary over the grid, so :func:`unfiltered_plant`
takes the filter out again: the measurement is the velocity error itself plus the
weighted noise,

    y = (r - omega_m) + W_n n,

as in a point design, and the controller acts on the velocity error directly.

:func:`gridded_velocity_plant` samples that plant on a grid as a
:class:`~lpv_hinf.synthesis.lpv_grid.GriddedLPV`, in state coordinates that balance
the summed Gramians of all its points (one constant transformation, so the
parameter-dependent Lyapunov matrices keep their meaning); without it the
interior-point solvers do not solve the LMIs of the axis plants (measured on the
paper axis: Clarabel and CVXOPT both fail on one frozen point).
:func:`inverse_inertia_basis` is the basis of the Lyapunov matrices that matches
how the link inertia enters the plant (through ``1/J_l``).

References
----------
F. Wu, X. H. Yang, A. Packard, G. Becker, "Induced L2-norm control for LPV
systems with bounded parameter variation rates", Int. J. Robust Nonlinear
Control 6 (1996) 983-998.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import control
import numpy as np
import scipy.linalg as la

from ..errors import SynthesisError
from .lpv_grid import BasisFunction, GriddedLPV
from .polytopic import SCHEDULABLE, AffineLPV, balancing_coordinates, theta_of

__all__ = ["unfiltered_plant", "gridded_velocity_plant", "inverse_inertia_basis"]


def unfiltered_plant(
    lpv: AffineLPV, filter_frequency: float, link_inertia: float, stiffness: float
) -> control.StateSpace:
    """The frozen plant of :func:`~lpv_hinf.synthesis.polytopic.polytopic_plant` at one
    point, with the measurement filter removed.

    The filter is that plant's last state, ``x_f' = w_f (e - x_f)`` with
    ``e = r - omega_m``, and its measurement is ``y = x_f + W_n n``.  The filter's
    input row divided by ``w_f`` (without its ``-x_f`` term) is ``e``; the new
    measurement row is that plus the noise part of the old one.

    Parameters
    ----------
    lpv : AffineLPV
        From ``polytopic_plant`` (inputs ``[w; u]``, outputs ``[z; y]``, filter state last).
    filter_frequency : float
        The filter's corner ``w_f`` [rad/s] (``PolytopicWeights.filter_frequency``).
    link_inertia, stiffness : float
        The point [kg m^2], [N m/rad].

    Returns
    -------
    control.StateSpace
        Inputs ``[w; u]``, outputs ``[z; y]`` with ``y = e + W_n n``; one state fewer.

    Raises
    ------
    SynthesisError
        The last state is not a first-order filter of the error alone.
    """
    A, B, C, D = lpv.matrices(theta_of(link_inertia, stiffness))
    wf = float(filter_frequency)
    if lpv.state_names and lpv.state_names[-1] != "filter":
        raise SynthesisError("unfiltered_plant: the last state of the plant is not the measurement filter")
    if not np.isclose(A[-1, -1], -wf, rtol=1e-12) or np.any(A[:-1, -1] != 0) or np.any(C[:-1, -1] != 0):
        raise SynthesisError("unfiltered_plant: the filter state is coupled to other states or outputs")
    Cy, Dy = C[:, :-1].copy(), D.copy()
    Cy[-1, :] = A[-1, :-1] / wf + C[-1, :-1]
    Dy[-1, :] = B[-1, :] / wf + D[-1, :]
    return control.ss(A[:-1, :-1], B[:-1, :], Cy, Dy)


def gridded_velocity_plant(
    lpv: AffineLPV,
    filter_frequency: float,
    axes: Mapping[str, Sequence[float]],
    *,
    link_inertia: float,
    stiffness: float,
) -> tuple[GriddedLPV, np.ndarray]:
    """:func:`unfiltered_plant` at every point of a grid, in balanced common coordinates.

    Parameters
    ----------
    lpv, filter_frequency
        As :func:`unfiltered_plant`.
    axes : mapping
        Scheduling axes (names among :data:`SCHEDULABLE`), strictly increasing.
    link_inertia, stiffness : float
        The values of the parameters that are not scheduled.

    Returns
    -------
    (GriddedLPV, ndarray)
        The plant in coordinates ``x = T x_b`` and ``T``.
    """
    bad = [k for k in axes if k not in SCHEDULABLE]
    if bad:
        raise SynthesisError(f"the velocity plant can be scheduled on {SCHEDULABLE}, not on {bad[0]!r}")

    def at(**p: float) -> control.StateSpace:
        return unfiltered_plant(
            lpv, filter_frequency, p.get("link_inertia", link_inertia), p.get("stiffness", stiffness)
        )

    raw = GriddedLPV.from_function(dict(axes), at)
    T, _ = balancing_coordinates([raw.at(i) for i in range(raw.npoints)])
    Ti = la.inv(T)
    return GriddedLPV(raw.axes, Ti @ raw.A @ T, Ti @ raw.B, raw.C @ T, raw.D), T


def inverse_inertia_basis(reference_inertia: float) -> list[BasisFunction]:
    """``[1, J_ref / J_l]``: Lyapunov matrices affine in the inverse link inertia.

    The plant depends on ``J_l`` through ``1/J_l`` (the two-mass model in momentum
    coordinates, :func:`~lpv_hinf.synthesis.polytopic.axis_lpv`), so that is the
    natural first basis term; ``J_ref`` (e.g. the grid centre) keeps it of order
    one.  ``d/dJ_l (J_ref / J_l) = -J_ref / J_l^2``.

    >>> b = inverse_inertia_basis(1000.0)
    >>> b[1].value(link_inertia=500.0), b[1].partials["link_inertia"](link_inertia=500.0)
    (2.0, -0.004)
    """
    j = float(reference_inertia)
    if not (np.isfinite(j) and j > 0):
        raise SynthesisError(f"reference inertia must be positive [kg m^2], got {reference_inertia!r}")
    return [
        BasisFunction(1.0, {}, "1"),
        BasisFunction(
            lambda **p: j / p["link_inertia"],
            {"link_inertia": lambda **p: -j / p["link_inertia"] ** 2},
            "J_ref/link_inertia",
        ),
    ]
