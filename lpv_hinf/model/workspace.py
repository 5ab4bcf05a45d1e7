"""Robot workspace -> link-inertia range and rate bound -> grid file.

The link inertia ``Jl`` of a robot axis is not a constant: it is the inertia the
rest of the arm presents to that joint, and it changes with the pose.  This
module starts from a small rigid-body description of a serial arm and computes
what a gain-scheduled design of one axis needs to know about that variation:

* :func:`axis_inertia` -- the inertia seen by the scheduled joint at a pose, the
  diagonal element of the joint-space mass matrix, built once as a casadi ``SX``
  expression of the joint angles;
* :func:`inertia_range` -- its smallest and largest value over the joint box
  (dense sampling, then IPOPT from the best samples, for both ends);
* :func:`inertia_rate_bound` -- a bound on ``|dJl/dt|`` from the joint velocity
  limits (the rate a rate-bounded LPV design, or a time simulation with a moving
  parameter, has to cover);
* :func:`example_trajectory` and :func:`inertia_trajectory` -- a deterministic
  joint motion within the limits that sweeps the inertia over its range, and the
  inertia along any motion;
* :func:`write_grid` -- a grid file (docs/grid_files.md) whose
  ``[schedule.link_inertia]`` covers the computed range.

The arm file format, the formula and the numbers of the shipped arm are in
docs/workspace.md.

Conventions
-----------
Standard Denavit-Hartenberg parameters: the transform from frame ``i-1`` to frame
``i`` is ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with
``theta_i = q_i + theta_offset_i``.  Joint ``i`` (1-based) turns about ``z_{i-1}``;
link ``i`` is the body moved by joint ``i`` and carries frame ``i`` (at its distal
end); its centre of mass and inertia tensor are given in frame ``i``.  The base
frame 0 has ``z_0`` vertical.  Every joint is revolute.  An optional payload is
rigidly attached to the last frame.  Rotor inertias of the drives are not part
of the arm: ``Jl`` is the link-side inertia of the two-mass axis model, and the
motor side is ``motor_inertia``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..tomlfile import read_toml, toml_text
from .axis import AxisParameters

__all__ = [
    "Body",
    "Joint",
    "Arm",
    "InertiaRange",
    "JointTrajectory",
    "ARM6_PATH",
    "load_arm",
    "arm_from_mapping",
    "axis_inertia",
    "inertia_gradient",
    "inertia_rate",
    "inertia_range",
    "inertia_rate_bound",
    "inertia_trajectory",
    "example_trajectory",
    "box_samples",
    "diverse_starts",
    "arm_urdf",
    "grid_text",
    "range_grid_text",
    "write_grid",
]

#: The shipped example arm (a 6-axis spot-welding robot of the 220 kg class).
ARM6_PATH: Path = Path(str(resources.files("lpv_hinf") / "data" / "arm6.toml"))

_TOL_SYM = 1e-9  # relative tolerance of the inertia-tensor checks

_IPOPT_OPTS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": 0,
    "ipopt.tol": 1e-10,
    "ipopt.acceptable_tol": 1e-8,
    "ipopt.max_iter": 300,
}


# ----------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------


def _real(value: Any, key: str) -> float:
    """A finite real number, or ParameterError naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{key} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{key} must be finite, got {value!r}")
    return v


def _vector(value: Any, key: str, n: int) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) != n:
        raise ParameterError(f"{key} must be a list of {n} numbers, got {value!r}")
    return tuple(_real(v, f"{key}[{i}]") for i, v in enumerate(value))


def _inertia_tensor(value: Any, key: str) -> tuple[tuple[float, float, float], ...]:
    """Accept ``[Ixx, Iyy, Izz]`` or a 3x3 nested list; check it is a physical tensor."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ParameterError(f"{key} must be [Ixx, Iyy, Izz] or a 3x3 matrix, got {value!r}")
    if len(value) == 3 and all(not isinstance(v, (Sequence, np.ndarray)) for v in value):
        diag = _vector(value, key, 3)
        mat = np.diag(diag)
    elif len(value) == 3 and all(isinstance(v, (Sequence, np.ndarray)) for v in value):
        mat = np.array([_vector(row, f"{key}[{i}]", 3) for i, row in enumerate(value)])
    else:
        raise ParameterError(f"{key} must be [Ixx, Iyy, Izz] or a 3x3 matrix, got {value!r}")
    scale = max(float(np.max(np.abs(mat))), 1e-300)
    if np.max(np.abs(mat - mat.T)) > _TOL_SYM * scale:
        raise ParameterError(f"{key} must be symmetric, got {mat.tolist()!r}")
    mat = 0.5 * (mat + mat.T)
    eig = np.linalg.eigvalsh(mat)
    if eig[0] < -_TOL_SYM * scale:
        raise ParameterError(
            f"{key} must be positive (semi-)definite [kg m^2], smallest principal moment is {eig[0]:.6g}"
        )
    # A rigid body's principal moments obey the triangle inequality I1 + I2 >= I3.
    if eig[0] + eig[1] < eig[2] - _TOL_SYM * scale:
        raise ParameterError(
            f"{key} is not the inertia of a rigid body: principal moments {eig.tolist()} "
            "violate I1 + I2 >= I3"
        )
    return tuple(tuple(float(x) for x in row) for row in mat)  # type: ignore[return-value]


def _with_prefix(prefix: str, exc: ParameterError) -> ParameterError:
    return ParameterError(f"{prefix}{exc}")


# ----------------------------------------------------------------------------
# arm description
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Body:
    """A rigid body: mass, centre of mass and inertia about the centre of mass.

    Parameters
    ----------
    mass : float
        Mass [kg], >= 0.
    com : sequence of 3 floats
        Centre of mass in the frame of the body [m].
    inertia : sequence
        Inertia tensor about the centre of mass, in the body frame [kg m^2]:
        either the diagonal ``[Ixx, Iyy, Izz]`` or a symmetric 3x3 matrix.  It must
        be positive semi-definite and satisfy the triangle inequality of the
        principal moments (zero is allowed: a point mass).

    Raises
    ------
    ParameterError
        On a non-physical value; the message names the field.
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        m = _real(self.mass, "mass")
        if m < 0:
            raise ParameterError(f"mass must be >= 0 [kg], got {m!r}")
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", _vector(self.com, "com", 3))
        object.__setattr__(self, "inertia", _inertia_tensor(self.inertia, "inertia"))


@dataclass(frozen=True)
class Joint:
    """One revolute joint with standard DH parameters and the link it moves.

    Parameters
    ----------
    a : float
        DH link length [m] (along ``x_i``).
    alpha : float
        DH link twist [rad] (about ``x_i``).
    d : float
        DH joint offset [m] (along ``z_{i-1}``).
    theta_offset : float
        Constant added to the joint angle: ``theta_i = q_i + theta_offset`` [rad].
    lower, upper : float
        Joint range [rad], ``lower <= upper`` (equal: a locked joint).
    velocity_limit : float
        Largest joint speed [rad/s], > 0.
    link : Body
        The link moved by this joint, described in frame ``i``.
    name : str
        Optional label.
    """

    a: float
    alpha: float
    d: float
    theta_offset: float
    lower: float
    upper: float
    velocity_limit: float
    link: Body
    name: str = ""

    def __post_init__(self) -> None:
        for key in ("a", "alpha", "d", "theta_offset", "lower", "upper", "velocity_limit"):
            object.__setattr__(self, key, _real(getattr(self, key), key))
        if self.lower > self.upper:
            raise ParameterError(f"range: lower end {self.lower!r} exceeds upper end {self.upper!r} [rad]")
        if self.velocity_limit <= 0:
            raise ParameterError(f"velocity_limit must be > 0 [rad/s], got {self.velocity_limit!r}")
        if not isinstance(self.link, Body):
            raise ParameterError(f"link must be a Body, got {type(self.link).__name__}")


@dataclass(frozen=True)
class Arm:
    """A serial arm of revolute joints, base to tip, and the joint being scheduled.

    Parameters
    ----------
    joints : sequence of Joint
        Base to tip.
    axis : int
        The scheduled joint, 1-based (default 1, the base axis about the vertical).
    payload : Body or None
        Tool / payload rigidly attached to the last frame.
    name, description : str
        Labels.
    """

    joints: tuple[Joint, ...]
    axis: int = 1
    payload: Body | None = None
    name: str = "arm"
    description: str = ""
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        joints = tuple(self.joints)
        if not joints or not all(isinstance(j, Joint) for j in joints):
            raise ParameterError("joint: an arm needs at least one Joint")
        object.__setattr__(self, "joints", joints)
        if isinstance(self.axis, bool) or not isinstance(self.axis, (int, np.integer)):
            raise ParameterError(f"axis must be a joint number 1..{len(joints)}, got {self.axis!r}")
        if not 1 <= int(self.axis) <= len(joints):
            raise ParameterError(f"axis must be a joint number 1..{len(joints)}, got {self.axis!r}")
        object.__setattr__(self, "axis", int(self.axis))
        if self.payload is not None and not isinstance(self.payload, Body):
            raise ParameterError("payload must be a Body or None")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits [rad]."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits [rad]."""
        return np.array([j.upper for j in self.joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        """Joint velocity limits [rad/s]."""
        return np.array([j.velocity_limit for j in self.joints])

    @property
    def influencing(self) -> np.ndarray:
        """Boolean mask of the joints the scheduled inertia can depend on.

        The diagonal mass-matrix element of joint ``k`` is invariant to the angles
        of joints ``1..k`` (they only rotate the whole outboard body about, or
        together with, axis ``k``), so only joints ``k+1..n`` matter.
        """
        mask = np.zeros(self.n, dtype=bool)
        mask[self.axis :] = True
        return mask

    @property
    def total_mass(self) -> float:
        """Mass of the moving links and payload [kg]."""
        return sum(j.link.mass for j in self.joints) + (self.payload.mass if self.payload else 0.0)


_JOINT_KEYS = {"name", "a", "alpha", "d", "theta_offset", "range", "velocity_limit", "link"}
_BODY_KEYS = {"mass", "com", "inertia"}
_ARM_KEYS = {"name", "description", "axis", "joint", "payload"}


def _body_from_mapping(doc: Any, where: str) -> Body:
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{where} must be a table with mass, com, inertia")
    unknown = sorted(set(doc) - _BODY_KEYS)
    if unknown:
        raise ParameterError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(sorted(_BODY_KEYS))})")
    if "mass" not in doc:
        raise ParameterError(f"{where}.mass: missing")
    try:
        return Body(
            mass=doc["mass"],
            com=doc.get("com", (0.0, 0.0, 0.0)),
            inertia=doc.get("inertia", (0.0, 0.0, 0.0)),
        )
    except ParameterError as exc:
        raise _with_prefix(f"{where}.", exc) from None


def _joint_from_mapping(doc: Any, where: str) -> Joint:
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{where} must be a table")
    unknown = sorted(set(doc) - _JOINT_KEYS)
    if unknown:
        raise ParameterError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(sorted(_JOINT_KEYS))})")
    for key in ("range", "velocity_limit", "link"):
        if key not in doc:
            raise ParameterError(f"{where}.{key}: missing")
    rng = doc["range"]
    if isinstance(rng, (str, bytes)) or not isinstance(rng, Sequence) or len(rng) != 2:
        raise ParameterError(f"{where}.range must be [lower, upper] in rad, got {rng!r}")
    name = doc.get("name", "")
    if not isinstance(name, str):
        raise ParameterError(f"{where}.name must be a string")
    link = _body_from_mapping(doc["link"], f"{where}.link")
    try:
        return Joint(
            a=doc.get("a", 0.0),
            alpha=doc.get("alpha", 0.0),
            d=doc.get("d", 0.0),
            theta_offset=doc.get("theta_offset", 0.0),
            lower=_real(rng[0], "range[0]"),
            upper=_real(rng[1], "range[1]"),
            velocity_limit=doc["velocity_limit"],
            link=link,
            name=name,
        )
    except ParameterError as exc:
        raise _with_prefix(f"{where}.", exc) from None


def arm_from_mapping(doc: Mapping[str, Any], *, where: str = "arm") -> Arm:
    """Build an :class:`Arm` from a parsed arm file (see docs/workspace.md).

    Parameters
    ----------
    doc : mapping
        ``{"name", "description", "axis", "joint": [...], "payload": {...}}``.
    where : str
        Prefix of error messages (e.g. the file name).

    Raises
    ------
    ParameterError
        On an unknown key, a missing key or a non-physical value; the message
        names the key, e.g. ``joint[3].link.mass``.
    """
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{where}: expected a table")
    unknown = sorted(set(doc) - _ARM_KEYS)
    if unknown:
        raise ParameterError(f"{where}: {unknown[0]}: unknown key (known: {', '.join(sorted(_ARM_KEYS))})")
    joints_doc = doc.get("joint")
    if not isinstance(joints_doc, list) or not joints_doc:
        raise ParameterError(f"{where}: joint: give at least one [[joint]] table")
    try:
        joints = tuple(_joint_from_mapping(j, f"joint[{i + 1}]") for i, j in enumerate(joints_doc))
        payload = _body_from_mapping(doc["payload"], "payload") if "payload" in doc else None
        for key in ("name", "description"):
            if key in doc and not isinstance(doc[key], str):
                raise ParameterError(f"{key} must be a string")
        return Arm(
            joints=joints,
            axis=doc.get("axis", 1),
            payload=payload,
            name=doc.get("name", Path(where).stem),
            description=doc.get("description", ""),
            source=where,
        )
    except ParameterError as exc:
        raise _with_prefix(f"{where}: ", exc) from None


def load_arm(path: str | Path) -> Arm:
    """Read an arm file (TOML, format in docs/workspace.md).

    Parameters
    ----------
    path : str or Path
        The file.  :data:`ARM6_PATH` is the shipped example.

    Returns
    -------
    Arm

    Raises
    ------
    ParameterError
        If the file cannot be read, is not TOML, or has an unknown key or a
        non-physical value (the message names the key).
    """
    doc, _ = read_toml(path, "arm file", ParameterError)
    return arm_from_mapping(doc, where=str(Path(path)))


# ----------------------------------------------------------------------------
# kinematics and the inertia seen by the scheduled joint
# ----------------------------------------------------------------------------


def _dh(theta: ca.SX, d: float, a: float, alpha: float) -> ca.SX:
    """Homogeneous transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = ca.cos(theta), ca.sin(theta)
    ca_, sa = math.cos(alpha), math.sin(alpha)
    # cos/sin of the DH twist: snap exact multiples of pi/2 so that 0 stays 0.
    ca_ = 0.0 if abs(ca_) < 1e-15 else ca_
    sa = 0.0 if abs(sa) < 1e-15 else sa
    T = ca.SX.zeros(4, 4)
    T[0, 0], T[0, 1], T[0, 2], T[0, 3] = ct, -st * ca_, st * sa, a * ct
    T[1, 0], T[1, 1], T[1, 2], T[1, 3] = st, ct * ca_, -ct * sa, a * st
    T[2, 1], T[2, 2], T[2, 3] = sa, ca_, d
    T[3, 3] = 1.0
    return T


def _body_term(body: Body, T: ca.SX, z: ca.SX, o: ca.SX) -> ca.SX:
    """m |z x (p_c - o)|^2 + (R^T z)^T I_c (R^T z) for a body in frame T."""
    R, p = T[0:3, 0:3], T[0:3, 3]
    term = ca.SX(0.0)
    if body.mass > 0:
        pc = p + ca.mtimes(R, ca.DM(body.com))
        r = ca.cross(z, pc - o)
        term += body.mass * ca.dot(r, r)
    Ic = np.asarray(body.inertia)
    if np.any(Ic != 0):
        zl = ca.mtimes(R.T, z)
        term += ca.dot(zl, ca.mtimes(ca.DM(Ic), zl))
    return term


def _inertia_expr(arm: Arm, q: ca.SX) -> ca.SX:
    """The diagonal mass-matrix element of ``arm.axis`` as an SX expression of ``q``.

    For a revolute joint ``k`` with unit axis ``z_{k-1}`` through ``o_{k-1}``, the
    columns of the link Jacobians are ``z x (p_ci - o)`` (linear) and ``z``
    (angular), so ``M_kk = sum_{i>=k} m_i |z x (p_ci - o)|^2 + z^T R_i I_ci R_i^T z``.
    """
    k = arm.axis
    T = ca.SX.eye(4)
    z = o = None
    total = ca.SX(0.0)
    for i, joint in enumerate(arm.joints, start=1):
        if i == k:
            z, o = T[0:3, 2], T[0:3, 3]
        T = ca.mtimes(T, _dh(q[i - 1] + joint.theta_offset, joint.d, joint.a, joint.alpha))
        if i >= k:
            total += _body_term(joint.link, T, z, o)
    if arm.payload is not None:
        total += _body_term(arm.payload, T, z, o)
    return total


class _Functions(NamedTuple):
    J: ca.Function  # q -> J
    grad: ca.Function  # q -> dJ/dq (column)
    rate_bound: ca.Function  # q -> sum_j |dJ/dq_j| qdot_max_j
    solver_range: ca.Function  # nlpsol: min p*J over the box
    solver_rate: ca.Function  # nlpsol: min -sum_j p_j dJ/dq_j qdot_max_j over the box


@functools.lru_cache(maxsize=16)
def _functions(arm: Arm) -> _Functions:
    q = ca.SX.sym("q", arm.n)
    J = _inertia_expr(arm, q)
    g = ca.gradient(J, q)
    vmax = ca.DM(arm.velocity_limits)
    fJ = ca.Function("axis_inertia", [q], [J], ["q"], ["J"])
    fg = ca.Function("inertia_gradient", [q], [g], ["q"], ["dJdq"])
    fr = ca.Function("inertia_rate_bound", [q], [ca.dot(ca.fabs(g), vmax)], ["q"], ["rate"])
    s = ca.SX.sym("s")
    solver_range = ca.nlpsol("inertia_range", "ipopt", {"x": q, "p": s, "f": s * J}, _IPOPT_OPTS)
    sig = ca.SX.sym("sig", arm.n)
    f_rate = -ca.dot(sig, g * vmax)
    solver_rate = ca.nlpsol("inertia_rate", "ipopt", {"x": q, "p": sig, "f": f_rate}, _IPOPT_OPTS)
    return _Functions(fJ, fg, fr, solver_range, solver_rate)


def _as_poses(arm: Arm, q: Any, key: str = "q") -> tuple[np.ndarray, bool]:
    """Numeric poses as an (N, n) array, and whether a single pose was given."""
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 1 and arr.shape[0] == arm.n:
        arr2, single = arr[None, :], True
    elif arr.ndim == 2 and arr.shape[1] == arm.n:
        arr2, single = arr, False
    else:
        raise ParameterError(f"{key} must have shape ({arm.n},) or (N, {arm.n}), got {arr.shape}")
    if not np.all(np.isfinite(arr2)):
        raise ParameterError(f"{key} must be finite")
    return arr2, single


def _eval_many(f: ca.Function, poses: np.ndarray) -> np.ndarray:
    """Evaluate a one-input casadi Function at each row of ``poses``; rows out."""
    if poses.shape[0] == 0:
        return np.zeros((0, f.size1_out(0)))
    out = f.map(poses.shape[0])(poses.T)
    return np.asarray(out).T


def axis_inertia(arm: Arm, q: Any) -> Any:
    """Inertia seen by the scheduled joint at pose ``q`` [kg m^2].

    The diagonal element ``M_kk`` of the joint-space mass matrix for
    ``k = arm.axis``: the link-side inertia of that axis with every other joint
    held.  For joint 1 it does not depend on ``q_1``.

    Parameters
    ----------
    arm : Arm
    q : array_like, casadi SX/MX/DM
        Joint angles [rad]: one pose of shape ``(n,)``, several poses of shape
        ``(N, n)``, or a casadi column of length ``n``.

    Returns
    -------
    float, ndarray of shape (N,), or casadi expression
        A float for one numeric pose, an array for several, and a casadi
        expression (of the same type as ``q``) for symbolic input.
    """
    f = _functions(arm).J
    if isinstance(q, (ca.SX, ca.MX)):
        if q.numel() != arm.n:
            raise ParameterError(f"q must have {arm.n} elements, got {q.numel()}")
        return f(ca.vec(q))
    if isinstance(q, ca.DM):
        q = np.asarray(q).ravel()
    poses, single = _as_poses(arm, q)
    vals = _eval_many(f, poses)[:, 0]
    return float(vals[0]) if single else vals


def inertia_gradient(arm: Arm, q: Any) -> np.ndarray:
    """``dJ/dq`` at one pose (shape ``(n,)``) or several (shape ``(N, n)``) [kg m^2/rad]."""
    poses, single = _as_poses(arm, q)
    g = _eval_many(_functions(arm).grad, poses)
    return g[0] if single else g


def inertia_rate(arm: Arm, q: Any, qdot: Any) -> Any:
    """``dJ/dt = sum_j dJ/dq_j * qdot_j`` [kg m^2/s] at one or several states.

    Parameters
    ----------
    arm : Arm
    q, qdot : array_like
        Joint angles [rad] and speeds [rad/s] of the same shape, ``(n,)`` or ``(N, n)``.
    """
    poses, single = _as_poses(arm, q)
    vel, _ = _as_poses(arm, qdot, "qdot")
    if vel.shape != poses.shape:
        raise ParameterError(f"qdot must have the shape of q {poses.shape}, got {vel.shape}")
    rate = np.sum(_eval_many(_functions(arm).grad, poses) * vel, axis=1)
    return float(rate[0]) if single else rate


# ----------------------------------------------------------------------------
# range and rate over the workspace
# ----------------------------------------------------------------------------


class InertiaRange(NamedTuple):
    """Extremes of the scheduled inertia over the joint box."""

    min: float
    max: float
    argmin_q: np.ndarray
    argmax_q: np.ndarray


def box_samples(
    lower: np.ndarray, upper: np.ndarray, mask: np.ndarray, samples: int, seed: int
) -> np.ndarray:
    """Deterministic points filling a box: random, the centre and corners.

    Coordinates outside ``mask`` (those the sampled function does not depend on)
    sit at the middle of their range; the corners are those of the box of the
    masked coordinates with a nonzero width (when there are at most ten).
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ParameterError(f"samples must be a positive integer, got {samples!r}")
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    mask = np.asarray(mask, bool)
    mid = 0.5 * (lo + hi)
    rng = np.random.default_rng(seed)
    pts = lo + rng.random((int(samples), lo.size)) * (hi - lo)
    free = np.flatnonzero(mask & (hi > lo))
    extra = [mid]
    if 0 < free.size <= 10:  # the corners of the box of the influencing coordinates
        for bits in range(2**free.size):
            c = mid.copy()
            for b, j in enumerate(free):
                c[j] = hi[j] if (bits >> b) & 1 else lo[j]
            extra.append(c)
    pts = np.vstack([pts, np.array(extra)])
    pts[:, ~mask] = mid[~mask]
    return pts


def diverse_starts(
    pts: np.ndarray,
    order: np.ndarray,
    count: int,
    *,
    lower: np.ndarray,
    upper: np.ndarray,
    mask: np.ndarray,
    spread: float = 0.25,
) -> list[int]:
    """Up to ``count`` indices from ``order`` (best first), mutually apart in the box.

    Two points count as apart when they differ by more than ``spread`` of the
    range in some masked coordinate; the best samples of a smooth function tend
    to sit in one basin, and local searches from one basin all end in it.
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    mask = np.asarray(mask, bool)
    span = np.where(hi > lo, hi - lo, 1.0)
    if not mask.any():  # nothing can change the function: one start is enough
        return [int(i) for i in order[: min(count, 1)]]
    chosen: list[int] = []
    for idx in order:
        if len(chosen) >= count:
            break
        x = pts[idx, mask] / span[mask]
        if all(np.max(np.abs(x - pts[c, mask] / span[mask])) > spread for c in chosen):
            chosen.append(int(idx))
    return chosen


def _samples(arm: Arm, samples: int, seed: int) -> np.ndarray:
    """:func:`box_samples` of the joint box; joints that cannot change the inertia at mid-range."""
    return box_samples(arm.lower, arm.upper, arm.influencing, samples, seed)


def _tidy(arm: Arm, q: np.ndarray) -> np.ndarray:
    """Clip to the joint box; non-influencing joints to the middle of their range."""
    q = np.clip(np.asarray(q, float).ravel(), arm.lower, arm.upper)
    mid = 0.5 * (arm.lower + arm.upper)
    q[~arm.influencing] = mid[~arm.influencing]
    return q


def _diverse(arm: Arm, pts: np.ndarray, order: np.ndarray, count: int, spread: float = 0.25) -> list[int]:
    """:func:`diverse_starts` in the arm's joint box."""
    return diverse_starts(
        pts, order, count, lower=arm.lower, upper=arm.upper, mask=arm.influencing, spread=spread
    )


def _check_starts(starts: Any) -> int:
    if isinstance(starts, bool) or not isinstance(starts, (int, np.integer)) or starts < 0:
        raise ParameterError(f"starts must be a non-negative integer, got {starts!r}")
    return int(starts)


def inertia_range(arm: Arm, *, samples: int = 4000, seed: int = 0, starts: int = 12) -> InertiaRange:
    """Smallest and largest scheduled inertia over the joint box.

    The box is sampled densely (``samples`` random poses, its centre and, up to
    ten influencing joints, all its corners), then IPOPT minimises and maximises
    :func:`axis_inertia` with the joint limits as bounds, starting from the
    ``starts`` best samples of each.  The result is the best point found (a
    numerical extreme, exact when the optimiser finds the global one).

    Parameters
    ----------
    arm : Arm
    samples : int
        Number of random poses.
    seed : int
        Seed of the random poses (the result is deterministic for a given seed).
    starts : int
        Number of local optimisations for each end.

    Returns
    -------
    InertiaRange
        ``(min, max, argmin_q, argmax_q)`` in kg m^2 and rad; joints that cannot
        change the inertia are reported at the middle of their range.
    """
    starts = _check_starts(starts)
    fn = _functions(arm)
    pts = _samples(arm, samples, seed)
    vals = _eval_many(fn.J, pts)[:, 0]
    lo, hi = arm.lower, arm.upper
    results = []
    for sign in (1.0, -1.0):  # +1: minimise J, -1: maximise J
        order = np.argsort(sign * vals)
        best_q, best_f = pts[order[0]].copy(), sign * vals[order[0]]
        for idx in _diverse(arm, pts, order, starts):
            sol = fn.solver_range(x0=pts[idx], p=sign, lbx=lo, ubx=hi)
            qs = _tidy(arm, np.asarray(sol["x"]))
            f = sign * float(fn.J(qs))
            if f < best_f:
                best_q, best_f = qs, f
        results.append((sign * best_f, _tidy(arm, best_q)))
    (jmin, qmin), (jmax, qmax) = results
    return InertiaRange(float(jmin), float(jmax), qmin, qmax)


def _rate_search(arm: Arm, samples: int, seed: int, starts: int) -> tuple[float, np.ndarray]:
    """Largest ``sum_j |dJ/dq_j| qdot_max_j`` found, and where."""
    fn = _functions(arm)
    pts = _samples(arm, samples, seed)
    grads = _eval_many(fn.grad, pts)
    vmax = arm.velocity_limits
    vals = np.abs(grads) @ vmax
    # |.| is not smooth: maximise s . (dJ/dq * qdot_max) for a fixed sign pattern s
    # (the max over all patterns is the max of the sum of moduli), one start per
    # pattern seen among the samples, best patterns first.
    signs = np.where(grads >= 0, 1.0, -1.0)
    signs[:, ~arm.influencing] = 0.0
    best_per_pattern: dict[bytes, int] = {}
    for idx in np.argsort(-vals):
        best_per_pattern.setdefault(signs[idx].tobytes(), int(idx))
    best_i = int(np.argmax(vals))
    best_f, best_q = float(vals[best_i]), pts[best_i].copy()
    for idx in list(best_per_pattern.values())[:starts]:
        sol = fn.solver_rate(x0=pts[idx], p=signs[idx], lbx=arm.lower, ubx=arm.upper)
        qs = _tidy(arm, np.asarray(sol["x"]))
        f = float(fn.rate_bound(qs))
        if f > best_f:
            best_f, best_q = f, qs
    return best_f, _tidy(arm, best_q)


def inertia_rate_bound(arm: Arm, *, samples: int = 4000, seed: int = 0, starts: int = 16) -> float:
    """Bound on ``|dJ/dt|`` when every joint respects its velocity limit [kg m^2/s].

    Along any motion ``|dJ/dt| = |sum_j dJ/dq_j qdot_j| <= sum_j |dJ/dq_j| qdot_max_j``;
    this returns the largest value of the right-hand side over the joint box,
    found by sampling and by IPOPT from several starts (casadi gradients).  The
    bound is attained only if all joints can be at their limits with the worst
    signs at the worst pose, so it is conservative for real motions.

    Parameters
    ----------
    arm : Arm
    samples, seed : int
        Sampling of the box, as in :func:`inertia_range`.
    starts : int
        Number of local optimisations (one per gradient sign pattern, the most
        promising patterns first).
    """
    value, _ = _rate_search(arm, samples, seed, _check_starts(starts))
    return value


# ----------------------------------------------------------------------------
# trajectories
# ----------------------------------------------------------------------------


def inertia_trajectory(arm: Arm, t: Any, q_of_t: Callable[[float], Any] | Any) -> np.ndarray:
    """The scheduled inertia along a joint trajectory.

    Parameters
    ----------
    arm : Arm
    t : array_like, shape (N,)
        Times [s].
    q_of_t : callable or array_like
        Either a function ``q(t) -> (n,)`` (e.g. a :class:`JointTrajectory`), or
        the joint angles at ``t`` as an array of shape ``(N, n)``.

    Returns
    -------
    ndarray, shape (N,)
        ``J(t)`` [kg m^2].
    """
    times = np.atleast_1d(np.asarray(t, dtype=float))
    if times.ndim != 1:
        raise ParameterError(f"t must be one-dimensional, got shape {times.shape}")
    if callable(q_of_t):
        poses = np.array([np.asarray(q_of_t(float(ti)), dtype=float).ravel() for ti in times])
        poses = poses.reshape(len(times), -1)
    else:
        poses = np.asarray(q_of_t, dtype=float)
    if poses.shape != (len(times), arm.n):
        raise ParameterError(f"q_of_t must give shape ({len(times)}, {arm.n}), got {poses.shape}")
    return np.asarray(axis_inertia(arm, poses), dtype=float).reshape(len(times))


@dataclass(frozen=True)
class JointTrajectory:
    """A piecewise quintic rest-to-rest joint trajectory, sampled and callable.

    Each move goes from one waypoint to the next with the profile
    ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` (zero speed and acceleration at both
    ends); between moves the arm dwells.  Calling the object evaluates the
    exact profile at any time (held at the last pose after the end).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    q, qdot : ndarray, shape (N, n)
        Joint angles [rad] and speeds [rad/s] at ``t``.
    waypoints : ndarray, shape (M, n)
        The poses the moves connect.
    starts, durations : ndarray, shape (M - 1,)
        Start time and duration of each move [s].
    """

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    waypoints: np.ndarray
    starts: np.ndarray
    durations: np.ndarray

    def _state(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        i = int(np.searchsorted(self.starts, time, side="right")) - 1
        if i < 0:
            return self.waypoints[0].copy(), np.zeros(self.waypoints.shape[1])
        T = self.durations[i]
        tau = (time - self.starts[i]) / T
        q0, q1 = self.waypoints[i], self.waypoints[i + 1]
        if tau >= 1.0:
            return q1.copy(), np.zeros_like(q1)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        return q0 + s * (q1 - q0), ds * (q1 - q0)

    def __call__(self, time: float) -> np.ndarray:
        """Joint angles [rad] at ``time``."""
        return self._state(float(time))[0]

    def velocity(self, time: float) -> np.ndarray:
        """Joint speeds [rad/s] at ``time``."""
        return self._state(float(time))[1]


def example_trajectory(
    arm: Arm,
    duration: float = 20.0,
    dt: float = 1e-3,
    *,
    dwell: float = 0.2,
    speed: float = 1.0,
    axis_swing: float = 0.5,
) -> JointTrajectory:
    """A deterministic joint motion that sweeps the scheduled inertia over its range.

    The arm starts at the middle of the joint box, then moves back and forth
    between the poses of largest and smallest inertia (from :func:`inertia_range`
    with its defaults), dwelling ``dwell`` seconds at each, like a welding robot
    going between stations.  The scheduled joint itself swings by
    ``+/- axis_swing`` rad about the middle of its range (it does not change its
    own inertia, but a real axis moves while the arm reconfigures); joints before
    it stay at mid-range.  Each move is a synchronised quintic whose duration makes
    the limiting joint reach ``speed`` times its velocity limit at mid-move, so
    all joints stay within range and within their limits.

    Parameters
    ----------
    arm : Arm
    duration : float
        Length of the trajectory [s]; the last move may be cut short.
    dt : float
        Sample step of ``t``, ``q`` and ``qdot`` [s].
    dwell : float
        Rest at each waypoint [s], >= 0.
    speed : float
        Fraction of the velocity limits used at the peak of each move, in (0, 1].
    axis_swing : float
        Half amplitude of the scheduled joint's own motion [rad], >= 0 (limited to
        the joint range).

    Returns
    -------
    JointTrajectory
    """
    duration = _real(duration, "duration")
    dt = _real(dt, "dt")
    dwell = _real(dwell, "dwell")
    speed = _real(speed, "speed")
    axis_swing = _real(axis_swing, "axis_swing")
    if duration <= 0:
        raise ParameterError(f"duration must be > 0 s, got {duration}")
    if not 0 < dt <= duration:
        raise ParameterError(f"dt must be in (0, duration], got {dt}")
    if dwell < 0:
        raise ParameterError(f"dwell must be >= 0 s, got {dwell}")
    if not 0 < speed <= 1:
        raise ParameterError(f"speed must be in (0, 1], got {speed}")
    if axis_swing < 0:
        raise ParameterError(f"axis_swing must be >= 0 rad, got {axis_swing}")

    rng_ = inertia_range(arm)
    k = arm.axis - 1
    lo, hi = arm.lower, arm.upper
    mid = 0.5 * (lo + hi)
    swing = min(axis_swing, 0.5 * (hi[k] - lo[k]))
    pmax, pmin = rng_.argmax_q.copy(), rng_.argmin_q.copy()
    pmax[k], pmin[k] = mid[k] + swing, mid[k] - swing
    vmax = speed * arm.velocity_limits
    peak = 1.875  # max of ds/dtau for the quintic profile

    waypoints = [mid.copy()]
    starts: list[float] = []
    durations: list[float] = []
    t_now = 0.0
    target = pmax
    while t_now < duration:
        delta = np.abs(target - waypoints[-1])
        T = float(np.max(peak * delta / vmax))
        if T <= 0.0:  # nothing to move (degenerate arm): only dwell
            T = max(dwell, dt)
        starts.append(t_now)
        durations.append(T)
        waypoints.append(target.copy())
        t_now += T + dwell
        target = pmin if target is pmax else pmax
    traj = JointTrajectory(
        t=np.zeros(0),
        q=np.zeros((0, arm.n)),
        qdot=np.zeros((0, arm.n)),
        waypoints=np.array(waypoints),
        starts=np.array(starts),
        durations=np.array(durations),
    )
    n_steps = int(math.floor(duration / dt + 1e-9))
    t = dt * np.arange(n_steps + 1)
    states = [traj._state(float(ti)) for ti in t]
    q = np.array([s[0] for s in states])
    qdot = np.array([s[1] for s in states])
    return JointTrajectory(t, q, qdot, traj.waypoints, traj.starts, traj.durations)


# ----------------------------------------------------------------------------
# URDF export
# ----------------------------------------------------------------------------


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw of a rotation matrix, ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.cos(pitch) > 1e-12:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _f(x: float) -> str:
    """Shortest round-trip text of a float (no "-0.0")."""
    return repr(float(x) + 0.0)


def _origin(xyz: Sequence[float], R: np.ndarray) -> str:
    return f'<origin xyz="{" ".join(map(_f, xyz))}" rpy="{" ".join(map(_f, _rpy(R)))}"/>'


def _inertial(body: Body, xyz: np.ndarray, R: np.ndarray, indent: str) -> list[str]:
    i = np.asarray(body.inertia)
    return [
        f"{indent}<inertial>",
        f"{indent}  {_origin(xyz, R)}",
        f'{indent}  <mass value="{_f(body.mass)}"/>',
        f'{indent}  <inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}" '
        f'iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/>',
        f"{indent}</inertial>",
    ]


def arm_urdf(arm: Arm) -> str:
    """The arm as a URDF document (the payload is left out; it belongs to the tool).

    Joint ``i`` of the DH chain becomes the revolute joint ``joint[i].name``
    (``joint<i>`` when unnamed) between the links ``<name>_link<i-1>`` and
    ``<name>_link<i>``.  The frame of URDF link ``i`` is DH frame ``i-1`` turned by
    ``q_i + theta_offset_i`` about ``z_{i-1}``, so that the constant rest of the DH
    transform, ``Tz(d_i) Tx(a_i) Rx(alpha_i)``, goes into the origin of the next
    joint and into the inertial origin of link ``i`` (whose centre of mass and
    tensor are given in DH frame ``i``).  A massless link ``<name>_flange`` sits at
    DH frame ``n`` on a fixed joint: a tool or payload is attached there.  The
    joint range and velocity limit of the arm file become the URDF limits
    (``effort`` is a placeholder that nothing here reads).

    Returns
    -------
    str
        The URDF text (deterministic: floats as the shortest round-trip text).
    """
    if not isinstance(arm, Arm):
        raise ParameterError(f"arm must be an Arm, got {type(arm).__name__}")
    name = arm.name or "arm"
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Written by lpv_hinf.model.workspace.arm_urdf from the DH arm {name!r}"
        " (docs/workspace.md). -->",
        f'<robot name="{name}">',
        f'  <link name="{name}_link0"/>',
    ]
    tail_xyz, tail_R = np.zeros(3), np.eye(3)  # DH frame i-1 in URDF link i-1
    for i, joint in enumerate(arm.joints, start=1):
        jname = joint.name or f"joint{i}"
        lines += [
            f'  <joint name="{jname}" type="revolute">',
            f'    <parent link="{name}_link{i - 1}"/>',
            f'    <child link="{name}_link{i}"/>',
            f"    {_origin(tail_xyz, tail_R @ _rot_z(joint.theta_offset))}",
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_f(joint.lower)}" upper="{_f(joint.upper)}" '
            f'velocity="{_f(joint.velocity_limit)}" effort="1000000.0"/>',
            "  </joint>",
        ]
        tail_xyz = np.array([joint.a, 0.0, joint.d])
        tail_R = _rot_x(joint.alpha)
        body = joint.link
        lines.append(f'  <link name="{name}_link{i}">')
        lines += _inertial(body, tail_xyz + tail_R @ np.asarray(body.com), tail_R, "    ")
        lines.append("  </link>")
    n = arm.n
    lines += [
        f'  <joint name="{name}_flange_fixed" type="fixed">',
        f'    <parent link="{name}_link{n}"/>',
        f'    <child link="{name}_flange"/>',
        f"    {_origin(tail_xyz, tail_R)}",
        "  </joint>",
        f'  <link name="{name}_flange"/>',
        "</robot>",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------
# grid file
# ----------------------------------------------------------------------------


def _round_out(x: float, up: bool, digits: int = 6) -> float:
    """Round ``x`` outward (down for a low end, up for a high end) to ``digits`` significant digits."""
    if x == 0:
        return 0.0
    q = 10.0 ** (math.floor(math.log10(abs(x))) - digits + 1)
    v = (math.ceil(x / q - 1e-9) if up else math.floor(x / q + 1e-9)) * q
    return float(f"{v:.{digits}g}")


def _source_label(arm: Arm) -> str:
    """Where the arm came from: its file (package files relative to the package), or its name."""
    if not arm.source:
        return arm.name
    p = Path(arm.source)
    package = Path(str(resources.files("lpv_hinf"))).resolve()
    try:
        return p.resolve().relative_to(package.parent).as_posix()
    except (ValueError, OSError):
        return arm.source


def _check_count(v: Any, key: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2:
        raise ParameterError(f"{key} must be an integer >= 2, got {v!r}")
    return int(v)


def _check_spacing(v: Any, key: str) -> str:
    if v not in ("linear", "log"):
        raise ParameterError(f"{key} must be 'linear' or 'log', got {v!r}")
    return str(v)


def grid_text(
    axis_params: Mapping[str, float],
    *,
    arm: Arm | str | Path,
    link_inertia_count: int = 9,
    link_inertia_spacing: str = "linear",
    stiffness_range: tuple[float, float] | None = None,
    stiffness_count: int = 7,
    stiffness_spacing: str = "linear",
    gear_ratio: float | None = None,
    name: str | None = None,
    sample_time: float | None = None,
    solver: str | None = None,
    weights: str | None = None,
    specs: Mapping[str, float] | None = None,
    source: str | None = None,
    link_inertia_range: tuple[float, float] | None = None,
    link_inertia_rate: float | None = None,
) -> str:
    """The text of a grid file for one axis of ``arm`` (see :func:`write_grid`)."""
    if isinstance(arm, (str, Path)):
        arm = load_arm(arm)
    elif not isinstance(arm, Arm):
        raise ParameterError(f"arm must be an Arm or a path to an arm file, got {type(arm).__name__}")
    comments = [
        f"Arm {arm.name!r}, scheduled joint {arm.axis}; link_inertia is the link-side inertia",
        "of that joint (diagonal of the joint-space mass matrix) over the joint box.",
    ]
    if link_inertia_range is None:
        rng_ = inertia_range(arm)
        link_inertia_range = (rng_.min, rng_.max)
        qmin, qmax = (np.round(x, 4) + 0.0 for x in (rng_.argmin_q, rng_.argmax_q))  # + 0.0: no "-0.0"
        comments += [
            f"link_inertia: min {rng_.min:.6g} kg m^2 at q = {qmin.tolist()} rad,",
            f"              max {rng_.max:.6g} kg m^2 at q = {qmax.tolist()} rad",
        ]
    return range_grid_text(
        axis_params,
        link_inertia_range=link_inertia_range,
        link_inertia_rate=inertia_rate_bound(arm) if link_inertia_rate is None else link_inertia_rate,
        name=name if name is not None else f"{arm.name}_axis{arm.axis}",
        source=source if source is not None else _source_label(arm),
        comments=comments,
        writer="lpv_hinf.model.workspace.write_grid",
        link_inertia_count=link_inertia_count,
        link_inertia_spacing=link_inertia_spacing,
        stiffness_range=stiffness_range,
        stiffness_count=stiffness_count,
        stiffness_spacing=stiffness_spacing,
        gear_ratio=gear_ratio,
        sample_time=sample_time,
        solver=solver,
        weights=weights,
        specs=specs,
    )


def range_grid_text(
    axis_params: Mapping[str, float],
    *,
    link_inertia_range: tuple[float, float],
    link_inertia_rate: float,
    name: str,
    source: str,
    comments: Sequence[str] = (),
    workspace: Mapping[str, Any] | None = None,
    writer: str = "lpv_hinf.model.workspace.range_grid_text",
    link_inertia_count: int = 9,
    link_inertia_spacing: str = "linear",
    stiffness_range: tuple[float, float] | None = None,
    stiffness_count: int = 7,
    stiffness_spacing: str = "linear",
    gear_ratio: float | None = None,
    sample_time: float | None = None,
    solver: str | None = None,
    weights: str | None = None,
    specs: Mapping[str, float] | None = None,
) -> str:
    """The text of a grid file from a computed link-inertia range and rate bound.

    The writer behind :func:`grid_text` for any source of the range (this
    module's DH arms, or a URDF through :mod:`lpv_hinf.model.urdf_workspace`).
    ``comments`` are written as ``#`` lines after the header; ``workspace``
    holds extra keys of the ``[workspace]`` table (after ``source`` and
    ``link_inertia_rate``).  A range with equal ends (an inertia that no joint
    can change) is written as the single value ``values = [J]``.  The other
    arguments are those of :func:`write_grid`.
    """
    if not isinstance(axis_params, Mapping):
        raise ParameterError("axis_params must be a mapping of physical parameter names")
    params: dict[str, float] = dict(axis_params)
    if gear_ratio is not None:
        gr = _real(gear_ratio, "gear_ratio")
        if "gear_ratio" in params and not math.isclose(float(params["gear_ratio"]), gr, rel_tol=1e-12):
            raise ParameterError(
                f"gear_ratio: given as {gr!r} and as {params['gear_ratio']!r} in axis_params"
            )
        params["gear_ratio"] = gr
    n_j = _check_count(link_inertia_count, "link_inertia_count")
    sp_j = _check_spacing(link_inertia_spacing, "link_inertia_spacing")
    if isinstance(link_inertia_range, (str, bytes)) or len(link_inertia_range) != 2:
        raise ParameterError(f"link_inertia_range must be (low, high) [kg m^2], got {link_inertia_range!r}")
    jlo, jhi = (_real(x, "link_inertia_range") for x in link_inertia_range)
    if not 0 < jlo <= jhi:
        raise ParameterError(f"link_inertia_range: need 0 < low <= high [kg m^2], got ({jlo}, {jhi})")
    constant = jlo == jhi  # an inertia no joint can change: one grid point
    if constant:
        jlo = jhi = float(f"{jlo:.6g}")
    else:
        jlo, jhi = _round_out(jlo, up=False), _round_out(jhi, up=True)
    rate = _real(link_inertia_rate, "link_inertia_rate")
    if rate < 0:
        raise ParameterError(f"link_inertia_rate must be >= 0 [kg m^2/s], got {rate}")
    rate = _round_out(rate, up=True) if rate > 0 else 0.0
    params.setdefault("link_inertia", 0.5 * (jlo + jhi))
    axis = AxisParameters.from_mapping(params, where="axis_params")  # validates, names the key

    schedule: list[tuple[str, dict[str, Any]]] = [
        (
            "link_inertia",
            {"values": [float(axis.link_inertia)]}
            if constant
            else {"range": [jlo, jhi], "count": n_j, "spacing": sp_j},
        )
    ]
    if stiffness_range is not None:
        if isinstance(stiffness_range, (str, bytes)) or len(stiffness_range) != 2:
            raise ParameterError(f"stiffness_range must be (low, high) [N m/rad], got {stiffness_range!r}")
        klo, khi = (_real(x, "stiffness_range") for x in stiffness_range)
        if not 0 < klo < khi:
            raise ParameterError(f"stiffness_range: need 0 < low < high [N m/rad], got ({klo}, {khi})")
        schedule.append(
            (
                "stiffness",
                {
                    "range": [klo, khi],
                    "count": _check_count(stiffness_count, "stiffness_count"),
                    "spacing": _check_spacing(stiffness_spacing, "stiffness_spacing"),
                },
            )
        )

    doc: dict[str, Any] = {"name": name}
    for key, val in (("sample_time", sample_time), ("solver", solver), ("weights", weights)):
        if val is not None:
            doc[key] = _real(val, key) if key == "sample_time" else val
    for key in ("name", "solver", "weights"):
        if key in doc and not isinstance(doc[key], str):
            raise ParameterError(f"{key} must be a string, got {doc[key]!r}")
    doc["axis"] = axis.as_dict(include_limits=True)
    if specs is not None:
        if not isinstance(specs, Mapping):
            raise ParameterError("specs must be a mapping")
        doc["specs"] = {key: _real(specs[key], f"specs.{key}") for key in sorted(specs)}
    doc["schedule"] = dict(schedule)
    ws: dict[str, Any] = {"source": source, "link_inertia_rate": rate}
    for key, val in (workspace or {}).items():
        if key in ("source", "link_inertia_rate") or not str(key).isidentifier():
            raise ParameterError(f"workspace: bad extra key {key!r}")
        ws[key] = val
    doc["workspace"] = ws
    header = [f"Grid file written by {writer} (docs/workspace.md).", *comments]
    return toml_text(doc, comments=header, error=ParameterError)


def write_grid(
    path: str | Path,
    axis_params: Mapping[str, float],
    *,
    arm: Arm | str | Path,
    link_inertia_count: int = 9,
    link_inertia_spacing: str = "linear",
    stiffness_range: tuple[float, float] | None = None,
    stiffness_count: int = 7,
    stiffness_spacing: str = "linear",
    gear_ratio: float | None = None,
    name: str | None = None,
    sample_time: float | None = None,
    solver: str | None = None,
    weights: str | None = None,
    specs: Mapping[str, float] | None = None,
    source: str | None = None,
    link_inertia_range: tuple[float, float] | None = None,
    link_inertia_rate: float | None = None,
) -> Path:
    """Write a grid file (docs/grid_files.md) scheduling the axis over the arm's workspace.

    Parameters
    ----------
    path : str or Path
        The file to write (overwritten).
    axis_params : mapping
        Fixed physical parameters of the axis (``PHYSICAL_NAMES``, optionally
        ``current_limit``).  ``link_inertia``, when given, is written as the
        nominal value; otherwise the middle of the computed range is used.
    arm : Arm, str or Path
        The arm (or its file); ``arm.axis`` is the joint being scheduled.
    link_inertia_count, link_inertia_spacing :
        Number of grid points (>= 2) and ``"linear"`` or ``"log"``.
    stiffness_range : (float, float) or None
        Range of a second scheduling axis ``stiffness`` [N m/rad]; ``None``
        schedules the inertia only.
    stiffness_count, stiffness_spacing :
        As for the inertia axis.
    gear_ratio : float or None
        The axis' gear ratio, if not in ``axis_params`` (it must agree when in
        both).  The range written is the arm's joint-space inertia, which already
        is the link-side inertia of the two-mass model: no gear-ratio scaling is
        applied to it.
    name, sample_time, solver, weights : optional
        Top-level keys of the grid file; omitted keys take the format's defaults
        (the name defaults to ``<arm>_axis<k>``).
    specs : mapping or None
        ``[specs]`` table (``rise_time``, ``settling_time``, ``overshoot``).
    source : str or None
        ``[workspace] source`` (default: the arm's file, or its name).
    link_inertia_range, link_inertia_rate : optional
        Precomputed :func:`inertia_range` ends and :func:`inertia_rate_bound`, to
        skip the computation.

    Returns
    -------
    Path
        The written file.  The range is rounded outward and the rate upward to six
        significant digits; the text is deterministic.

    Raises
    ------
    ParameterError
        On a bad argument or axis parameter (the message names it).
    """
    text = grid_text(
        axis_params,
        arm=arm,
        link_inertia_count=link_inertia_count,
        link_inertia_spacing=link_inertia_spacing,
        stiffness_range=stiffness_range,
        stiffness_count=stiffness_count,
        stiffness_spacing=stiffness_spacing,
        gear_ratio=gear_ratio,
        name=name,
        sample_time=sample_time,
        solver=solver,
        weights=weights,
        specs=specs,
        source=source,
        link_inertia_range=link_inertia_range,
        link_inertia_rate=link_inertia_rate,
    )
    p = Path(path)
    p.write_text(text, encoding="utf-8")
    return p
