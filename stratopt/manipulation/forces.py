"""Quasi-static contact forces of point contacts with Coulomb friction in the plane (model B).

**Load model** (top view; docs/relocation.md, "Contact forces"). The object (weight ``W``, a
convex polygon ``O`` of area ``|O|``) lies on the palm with a uniform pressure ``W / |O|``. While
it slides on the palm with the twist ``(v, omega)`` about its centre ``o`` (the in-hand twist of
``S_12^{ab}``), the palm's Coulomb friction (coefficient ``mu_p``) acts on it with

    f_palm   = -mu_p W / |O| int_O  v(r) / |v(r)| dA,
    tau_palm = -mu_p W / |O| int_O  (r - o) x v(r) / |v(r)| dA,   v(r) = v + omega J (r - o),

evaluated by the midpoint rule on a grid of the footprint's bounding box (the cells whose
midpoint lies in ``O``; for a rectangle every cell); at rest relative to the palm (the palm
motion, with the object fixed in the palm frame) the static palm friction carries no load. A
constant external wrench ``w_ext`` (object frame) may be added. The finger forces ``f_i`` (on the
object, at the contact points ``c_i``) balance the load, ``G f + w_palm + w_ext = 0`` with the
grasp matrix ``G = [[I, I], [(c_1 - o) x ., (c_2 - o) x .]]``.

**Forces** (:func:`min_norm_contact_forces`): the two-contact grasp is statically indeterminate
(the internal squeeze along ``c_2 - c_1``), so the forces are the solution of the convex QP

    minimise |f|^2  subject to  G f = -w,  n_i . f_i >= f_min,  |t_i . f_i| <= mu n_i . f_i,

with ``n_i`` the inward normals, ``t_i = J n_i`` and ``f_min`` the grip preload (a minimum normal
force, so that an unloaded grasp still presses). With ``f = f_p + N lambda`` (``f_p = -G^+ w``,
``N`` a basis of ``ker G``) it is a QP in ``lambda``: for two distinct contacts ``ker G`` is
one-dimensional and spanned by the squeeze ``(u, -u)``, ``u = (c_2 - c_1)/|c_2 - c_1|``; the
constraints give an interval of ``lambda`` and the minimiser is the unconstrained one clipped to
it (exact). More contacts use SciPy's SLSQP on ``lambda``. The **friction-cone utilisation** of a
contact is ``|t . f| / (mu n . f)`` (0: along the normal, 1: on the cone's boundary, slipping).

**Normals from forces** (:func:`normal_interval_from_forces`): a force transmitted without slip
lies inside the friction cone, so the inward normal lies within ``atan(mu)`` of the force's
direction; the normals compatible with several forces on one face are the intersection of those
angular intervals (a cross-check of the normals fitted from the contact points).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import null_space
from scipy.optimize import minimize

EQUILIBRIUM_TOLERANCE = 1e-9
"""Largest equilibrium residual ``|G f + w|`` of an accepted solution."""
CONE_TOLERANCE = 1e-12
"""Slack of the cone and preload inequalities (rounding)."""
PALM_GRID = 40
"""Midpoint-rule cells per side of the footprint for the palm friction integral."""
SLIDING_SPEED_FLOOR = 1e-14
"""Material speeds below this count as sticking (no friction direction)."""


@dataclass
class ContactForces:
    """Solution of :func:`min_norm_contact_forces` (palm frame).

    Attributes
    ----------
    feasible : bool
        False when no forces inside the cones with the preload balance the load.
    forces : ndarray (k, 2)
        Force of each finger on the object.
    normal, tangential : ndarray (k,)
        ``n_i . f_i`` and ``t_i . f_i``.
    utilisation : ndarray (k,)
        ``|t_i . f_i| / (mu n_i . f_i)``.
    squeeze : tuple (lo, hi) or None
        Interval of the internal force ``lambda`` allowed by the constraints (two contacts).
    residual : float
        ``|G f + w|``.
    message : str
    """

    feasible: bool
    forces: np.ndarray
    normal: np.ndarray
    tangential: np.ndarray
    utilisation: np.ndarray
    squeeze: tuple[float, float] | None
    residual: float
    message: str = ""

    @property
    def max_utilisation(self) -> float:
        return float(np.max(self.utilisation)) if self.feasible else float("inf")


def grasp_matrix(points: np.ndarray, about: Sequence[float]) -> np.ndarray:
    """``G`` (3 x 2k): force and moment about ``about`` of unit forces at ``points`` (k x 2)."""
    pts = np.asarray(points, dtype=float)
    o = np.asarray(about, dtype=float)
    G = np.zeros((3, 2 * len(pts)))
    for i, c in enumerate(pts):
        r = c - o
        G[0, 2 * i] = G[1, 2 * i + 1] = 1.0
        G[2, 2 * i], G[2, 2 * i + 1] = -r[1], r[0]
    return G


def min_norm_contact_forces(
    points: np.ndarray,
    inward_normals: np.ndarray,
    mu: float,
    load: Sequence[float],
    min_normal_force: float,
    about: Sequence[float],
) -> ContactForces:
    """Minimum-norm contact forces inside the friction cones balancing ``load`` (module docstring).

    Parameters
    ----------
    points, inward_normals : ndarray (k, 2)
        Contact points and unit inward normals (palm frame).
    mu : float
        Coulomb coefficient (>= 0).
    load : sequence of 3 floats
        Wrench ``(f_x, f_y, tau)`` of every other force on the object (moment about ``about``).
    min_normal_force : float
        Grip preload ``f_min >= 0``.
    about : sequence of 2 floats
        Reference point of the moments (the object's centre).
    """
    pts = np.asarray(points, dtype=float)
    ns = np.asarray(inward_normals, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or ns.shape != pts.shape:
        raise ValueError("points and inward_normals must both be k x 2 arrays")
    if mu < 0 or min_normal_force < 0:
        raise ValueError(f"mu and min_normal_force must be >= 0, got {mu}, {min_normal_force}")
    k = len(pts)
    w = np.asarray(load, dtype=float).reshape(3)
    ns = ns / np.linalg.norm(ns, axis=1, keepdims=True)
    ts = np.column_stack([-ns[:, 1], ns[:, 0]])
    G = grasp_matrix(pts, about)
    f_p = -np.linalg.pinv(G) @ w
    N = null_space(G)
    # A f >= b: preload, and the two sides of the cone
    A = np.zeros((3 * k, 2 * k))
    b = np.zeros(3 * k)
    for i in range(k):
        sl = slice(2 * i, 2 * i + 2)
        A[3 * i, sl], b[3 * i] = ns[i], min_normal_force
        A[3 * i + 1, sl] = mu * ns[i] - ts[i]
        A[3 * i + 2, sl] = mu * ns[i] + ts[i]
    squeeze = None
    if N.shape[1] == 0:
        lam = np.zeros(0)
        feasible = bool(np.all(A @ f_p >= b - CONE_TOLERANCE))
        message = "" if feasible else "the unique balancing forces leave a friction cone"
    elif N.shape[1] == 1:
        n0 = N[:, 0]
        if k == 2:  # orient lambda as the squeeze (finger 1 pushes towards finger 2)
            u = pts[1] - pts[0]
            # scaled so that lambda is the squeeze force itself: f_1 = lambda u + ...
            n0 = n0 / float(np.linalg.norm(n0[:2]))
            if float(n0[:2] @ u) < 0:
                n0 = -n0
        a, c = A @ n0, b - A @ f_p
        lo, hi = -np.inf, np.inf
        infeasible = False
        for ai, ci in zip(a, c, strict=True):
            if abs(ai) <= CONE_TOLERANCE:
                infeasible |= ci > CONE_TOLERANCE
            elif ai > 0:
                lo = max(lo, ci / ai)
            else:
                hi = min(hi, ci / ai)
        feasible = not infeasible and lo <= hi + CONE_TOLERANCE
        squeeze = (float(lo), float(hi))
        lam0 = -float(n0 @ f_p) / float(n0 @ n0)
        lam = np.array([float(np.clip(lam0, lo, hi))]) if feasible else np.array([lam0])
        N = n0[:, None]
        message = "" if feasible else "no squeeze keeps every force inside its friction cone"
    else:
        AN, c = A @ N, b - A @ f_p
        sol = minimize(
            lambda x: float(np.sum((f_p + N @ x) ** 2)),
            np.zeros(N.shape[1]),
            jac=lambda x: 2 * N.T @ (f_p + N @ x),
            constraints=[{"type": "ineq", "fun": lambda x: AN @ x - c, "jac": lambda x: AN}],
            method="SLSQP",
        )
        lam = sol.x
        feasible = bool(sol.success and np.all(AN @ lam >= c - 1e-9))
        message = "" if feasible else f"SLSQP: {sol.message}"
    f = f_p + N @ lam
    residual = float(np.linalg.norm(G @ f + w))
    if residual > EQUILIBRIUM_TOLERANCE:
        feasible = False
        message = (
            message or f"the load cannot be balanced by these contacts (residual {residual:.3g})"
        )
    F = f.reshape(k, 2)
    fn = np.einsum("ij,ij->i", F, ns)
    ft = np.einsum("ij,ij->i", F, ts)
    with np.errstate(divide="ignore", invalid="ignore"):
        util = np.where(fn > 0, np.abs(ft) / np.where(mu > 0, mu * fn, np.inf), np.inf)
    util = np.where((mu == 0) & (np.abs(ft) <= CONE_TOLERANCE) & (fn > 0), 0.0, util)
    return ContactForces(bool(feasible), F, fn, ft, util, squeeze, residual, message)


def palm_friction_wrench(
    centre: Sequence[float],
    theta: float,
    polygon,
    twist: Sequence[float],
    palm_friction: float,
    weight: float,
    grid: int = PALM_GRID,
) -> np.ndarray:
    """Wrench ``(f_x, f_y, tau about the centre)`` of the palm's friction on the sliding object.

    Uniform pressure over ``polygon`` (a :class:`~stratopt.manipulation.regrasp.Polygon` in the
    object frame), Coulomb coefficient ``palm_friction``; ``twist = (v_x, v_y, omega)`` is the
    object's velocity relative to the palm (module docstring). Zero at rest.
    """
    v = np.asarray(twist[:2], dtype=float)
    omega = float(twist[2])
    if float(np.linalg.norm(v)) == 0.0 and omega == 0.0:
        return np.zeros(3)
    (x0, y0), (x1, y1) = polygon.bounds
    wx, wy = x1 - x0, y1 - y0
    xs = (np.arange(grid) + 0.5) / grid * wx + x0
    ys = (np.arange(grid) + 0.5) / grid * wy + y0
    QX, QY = np.meshgrid(xs, ys)
    inside = np.ones(QX.shape, dtype=bool)
    for a in polygon.faces:
        n = polygon.normal(a)
        inside &= n[0] * QX + n[1] * QY - polygon.offset(a) <= 0.0
    c, s = np.cos(theta), np.sin(theta)
    rx, ry = c * QX - s * QY, s * QX + c * QY  # r - o in the palm frame
    vx, vy = v[0] - omega * ry, v[1] + omega * rx
    speed = np.hypot(vx, vy)
    moving = (speed > SLIDING_SPEED_FLOOR) & inside
    ex = np.where(moving, vx / np.where(moving, speed, 1.0), 0.0)
    ey = np.where(moving, vy / np.where(moving, speed, 1.0), 0.0)
    density = palm_friction * weight / polygon.area * (wx / grid) * (wy / grid)
    fx, fy = -density * np.sum(ex), -density * np.sum(ey)
    tau = -density * np.sum(rx * ey - ry * ex)
    return np.array([fx, fy, tau])


def normal_interval_from_forces(
    forces: Sequence[Sequence[float]], mu: float
) -> tuple[float, float] | None:
    """Angles (rad) of the inward normals compatible with every force of ``forces`` on one face.

    Each force transmitted without slip lies within ``atan(mu)`` of the inward normal, so the
    normal's angle lies in ``[phi_k - atan(mu), phi_k + atan(mu)]`` with ``phi_k`` the force's
    angle; returns the intersection ``(lo, hi)`` (unwrapped around the first force), or None when
    it is empty or no force is given.
    """
    half = float(np.arctan(mu))
    angles = [float(np.arctan2(f[1], f[0])) for f in forces if np.linalg.norm(f) > 0]
    if not angles:
        return None
    ref = angles[0]
    unwrapped = [ref + float(np.angle(np.exp(1j * (a - ref)))) for a in angles]
    lo = max(a - half for a in unwrapped)
    hi = min(a + half for a in unwrapped)
    return (lo, hi) if lo <= hi else None


def angle_in_interval(angle: float, interval: tuple[float, float]) -> bool:
    """True when ``angle`` (mod 2 pi) lies in ``interval``."""
    mid = 0.5 * (interval[0] + interval[1])
    d = float(np.angle(np.exp(1j * (angle - mid))))
    return abs(d) <= 0.5 * (interval[1] - interval[0]) + CONE_TOLERANCE


__all__ = [
    "ContactForces",
    "angle_in_interval",
    "grasp_matrix",
    "min_norm_contact_forces",
    "normal_interval_from_forces",
    "palm_friction_wrench",
]
