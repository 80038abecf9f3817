"""Model B of RELOCATION.md: regrasp of a convex polygon across its edges, top view, palm on a carrier.

docs/relocation.md ("Kinematic model B") has the prose; the math, all in the palm frame::

    x = (x_p, y_p, th_p,  x_o, y_o, th_o,  x_1, y_1, h_1,  ...,  x_n, y_n, h_n)

``n = 2`` or ``3`` fingers (:data:`FINGER_COUNTS`) named ``"1"`` ... ``"n"``. The carrier is a
unicycle, ``x_p' = cos(th_p) v``, ``y_p' = sin(th_p) v``, ``th_p' = w`` (``carrier_inputs: [v]``:
no ``w``, the rank condition fails); ``(x_o, y_o, th_o)`` is the object's pose (a strictly convex
:class:`Polygon`, faces ``n_k . q = d_k``, tangent ``t_k = J n_k``, half length ``L_k``, centre
``c_k``); ``p_i = (x_i, y_i)`` a tip, ``h_i`` its height above the object's top (``h_i < 0``: beside
it; over it only with ``h_i >= clearance``); inputs ``v, w``, twist ``(v_x, v_y, omega)``, free
fingers ``(u_ix, u_iy, u_ih)``.

Contact of finger i with face a, ``r_i = p_i - o``, ``R = R(th_o)``: level ``phi_{i,a} = (R n_a) .
r_i - d_a``; domain ``D_a``: ``L_a - m -+ s >= 0`` with ``s = (R t_a) . r_i - c_a`` (``m`` the corner
margin), ``-h_i >= 0``, ``(R n_a) . r_i >= 0`` and ``-phi_{i,b} >= 0`` for both neighbours b. The
check system uses the domain-aware levels ``phi~ = sqrt(phi^2 + sum_k min(0, d_k)^2)`` outside
``D_a`` (:func:`~stratopt.manipulation.contract.domain_aware_level`).

Strata ``S_I^A`` (``(m + 1)^n``): with every finger in contact the contact points are fixed in the
object frame, ``o' = (v_x, v_y)``, ``th_o' = omega``, ``p_i' = (v_x, v_y) + omega J (p_i - o)``,
``h_i' = 0``, and the carrier moves; otherwise the object and the carrier are at rest, the fingers
of ``I`` stand still and every other finger j moves freely, ``(x_j, y_j, h_j)' = (u_jx, u_jy,
u_jh)`` (``S_0``: no contact, the simultaneous relocation of step 5).

Force closure of two contacts (Nguyen): ``margin = atan(mu) - max(angle(c_2 - c_1, n^in_1),
angle(c_1 - c_2, n^in_2)) > 0``; with three contacts the best pair's margin
(:func:`grasp_closure_margin`, sufficient, not necessary).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import cached_property
from itertools import combinations, product

import numpy as np
import sympy as sp

from stratopt.errors import ModelError
from stratopt.manipulation.contract import ON_SURFACE_TOLERANCE, RelocationModel, free_segments
from stratopt.manipulation.forces import (
    ContactForces,
    min_norm_contact_forces,
    palm_friction_wrench,
)
from stratopt.manipulation.model import CLEARANCE_PREFIX, START_SNAP_TOLERANCE
from stratopt.plan import Segment
from stratopt.refine import PathConstraint
from stratopt.simulate import HybridSimulation
from stratopt.systems.strata import StratifiedSystem

REGRASP_KIND = "regrasp"
"""Value of ``manipulation.kind`` that selects this model."""
FINGER_COUNTS = (2, 3)
"""Numbers of fingers of model B (``manipulation.fingers``); fingers are named ``"1"`` ... ``"n"``."""
PALM_STATES = ("x_p", "y_p", "th_p")
OBJECT_STATES = ("x_o", "y_o", "th_o")
CARRIER_INPUTS = ("v", "w")
TWIST_INPUTS = ("v_x", "v_y", "omega")


def finger_states(finger: str) -> tuple[str, str, str]:
    """``(x_i, y_i, h_i)``: the tip of finger i in the palm plane and its height."""
    return (f"x_{finger}", f"y_{finger}", f"h_{finger}")


def finger_inputs(finger: str) -> tuple[str, str, str]:
    """``(u_ix, u_iy, u_ih)``: the rates of a free finger i."""
    return (f"u_{finger}x", f"u_{finger}y", f"u_{finger}h")


def grasp_pairs(fingers: Sequence[str]) -> list[tuple[str, str]]:
    """The pairs ``(i, j)``, ``i < j`` in the given order, of a set of fingers."""
    return list(combinations(fingers, 2))


REQUIRED_PARAMETERS = ("mu", "clearance", "corner_margin", "finger_gap", "reach")
"""Parameters a regrasp problem must declare besides the object (see :class:`RegraspModel`)."""
HALF_SIDES = ("A", "B")
"""Parameters of a rectangular object (half sides) when ``manipulation.vertices`` is not given."""
POSITIVE_PARAMETERS = ("A", "B", "clearance", "finger_gap", "reach")
OVER_TOLERANCE = 1e-9
"""A free tip this far inside the footprint is over the object."""
NONNEGATIVE_PARAMETERS = ("mu", "corner_margin")
MIN_FACES = 3
MAX_FACES = 9
"""Faces are named ``"1"`` ... ``"m"``; with one digit a corner's name ``ab`` is unambiguous."""
CONVEXITY_TOLERANCE = 1e-12
"""Smallest accepted turn ``t_k x t_{k+1}`` at a vertex (a strictly convex corner)."""
ANTIPARALLEL_COSINE = -1.0 + 1e-9
"""Two faces with ``n_a . n_b`` below this are parallel and opposite."""


def rotation(theta: float) -> np.ndarray:
    """``R(theta)``, the rotation of the plane by ``theta``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Polygon:
    """A convex polygon, vertices ``v_1 ... v_m`` counter-clockwise in the object frame.

    Face ``k`` (named ``str(k)``) runs from ``v_k`` to ``v_{k+1}`` (indices mod m): unit tangent
    ``t_k = (v_{k+1} - v_k) / |v_{k+1} - v_k|`` (counter-clockwise), outward normal
    ``n_k = -J t_k = (t_y, -t_x)`` (``J`` the rotation by +90 degrees, so ``t_k = J n_k``),
    offset ``d_k = n_k . v_k`` (the face is the line ``n_k . q = d_k``, the polygon
    ``n_k . q <= d_k`` for every k; the origin lies inside, ``d_k > 0``), tangential interval ``[t_k . v_k, t_k . v_{k+1}]`` of
    half length ``L_k = |v_{k+1} - v_k| / 2`` and centre ``c_k = t_k . (v_k + v_{k+1}) / 2``.
    Corner ``ab`` joins face a to the next face b counter-clockwise: the vertex ``v_{k+1}``.
    The rectangle with half sides ``(A, B)`` is ``(A, -B), (A, B), (-A, B), (-A, -B)``: face 1
    ``x = A``, face 2 ``y = B``, face 3 ``x = -A``, face 4 ``y = -B``.
    """

    vertices: tuple[tuple[float, float], ...]

    def __post_init__(self) -> None:
        m = len(self.vertices)
        if not MIN_FACES <= m <= MAX_FACES:
            raise ModelError(f"the object needs {MIN_FACES} to {MAX_FACES} vertices, got {m}")
        V = self._v
        for k in range(m):
            e0, e1 = V[(k + 1) % m] - V[k], V[(k + 2) % m] - V[(k + 1) % m]
            if min(np.linalg.norm(e0), np.linalg.norm(e1)) == 0.0:
                raise ModelError(f"vertices {k + 1} and {(k + 1) % m + 1} coincide")
            turn = float(e0[0] * e1[1] - e0[1] * e1[0]) / float(
                np.linalg.norm(e0) * np.linalg.norm(e1)
            )
            if turn <= CONVEXITY_TOLERANCE:
                raise ModelError(
                    f"the object is not a strictly convex counter-clockwise polygon: the turn "
                    f"at vertex {(k + 1) % m + 1} is {turn:.3g} (it must be > 0)"
                )
        if self.area <= 0.0:
            raise ModelError("the object's vertices are not counter-clockwise")
        inside = min(self.offset(a) for a in self.faces)
        if inside <= 0.0:
            raise ModelError(
                f"the object frame's origin must lie inside the object (every face offset d_k > 0; "
                f"the smallest is {inside:.4g}): the contact domains use the side of the origin"
            )

    @classmethod
    def rectangle(cls, A: float, B: float) -> Polygon:
        """The rectangle ``|x| <= A, |y| <= B`` (faces 1..4 as in the class docstring)."""
        return cls(((A, -B), (A, B), (-A, B), (-A, -B)))

    @classmethod
    def from_lines(cls, normals: Sequence[Sequence[float]], offsets: Sequence[float]) -> Polygon:
        """The polygon ``n_k . q <= d_k``: vertex ``k + 1`` is where lines k and k + 1 meet."""
        m = len(normals)
        out = []
        for k in range(m):
            M = np.array([normals[k - 1], normals[k]], dtype=float)
            out.append(tuple(map(float, np.linalg.solve(M, [offsets[k - 1], offsets[k]]))))
        return cls(tuple(out))

    @cached_property
    def _v(self) -> np.ndarray:
        return np.array(self.vertices, dtype=float)

    @cached_property
    def faces(self) -> tuple[str, ...]:
        return tuple(str(k + 1) for k in range(len(self.vertices)))

    def _k(self, face: str) -> int:
        return self.faces.index(face)

    def _ends(self, face: str) -> tuple[np.ndarray, np.ndarray]:
        k, V = self._k(face), self._v
        return V[k], V[(k + 1) % len(V)]

    def tangent(self, face: str) -> np.ndarray:
        """Counter-clockwise unit tangent ``t_a`` of face a."""
        v0, v1 = self._ends(face)
        return (v1 - v0) / np.linalg.norm(v1 - v0)

    def normal(self, face: str) -> np.ndarray:
        """Outward unit normal ``n_a`` of face a."""
        t = self.tangent(face)
        return np.array([t[1], -t[0]]) + 0.0  # + 0.0: no negative zeros (angles of -n_a)

    def offset(self, face: str) -> float:
        """``d_a``: face a is the line ``n_a . q = d_a``."""
        return float(self.normal(face) @ self._ends(face)[0])

    def half_length(self, face: str) -> float:
        """``L_a``: half the length of face a."""
        v0, v1 = self._ends(face)
        return float(np.linalg.norm(v1 - v0)) / 2

    def centre(self, face: str) -> float:
        """``c_a``: the tangential coordinate ``t_a . q`` of face a's midpoint."""
        v0, v1 = self._ends(face)
        return float(self.tangent(face) @ ((v0 + v1) / 2))

    def interval(self, face: str) -> tuple[float, float]:
        """``(t_a . v_start, t_a . v_end)``: the tangential coordinates of face a's ends."""
        t = self.tangent(face)
        v0, v1 = self._ends(face)
        return float(t @ v0), float(t @ v1)

    def point(self, face: str, s: float) -> np.ndarray:
        """The point of face a's line at tangential coordinate ``s``: ``n_a d_a + t_a s``."""
        return self.normal(face) * self.offset(face) + self.tangent(face) * s

    def face_points(self, face: str, margin: float, count: int) -> list[np.ndarray]:
        """``count`` evenly spaced points of face a at least ``margin`` from its corners."""
        lo, hi = self.interval(face)
        return [self.point(face, s) for s in np.linspace(lo + margin, hi - margin, count)]

    def next_face(self, face: str) -> str:
        """The face after ``face`` counter-clockwise."""
        return self.faces[(self._k(face) + 1) % len(self.faces)]

    def previous_face(self, face: str) -> str:
        return self.faces[(self._k(face) - 1) % len(self.faces)]

    def adjacent(self, a: str, b: str) -> bool:
        return b in (self.next_face(a), self.previous_face(a))

    def corner_name(self, a: str, b: str) -> str:
        """Name of the corner between adjacent faces ``a`` and ``b`` (counter-clockwise order)."""
        if b == self.next_face(a):
            return a + b
        if a == self.next_face(b):
            return b + a
        raise ModelError(f"faces {a} and {b} are not adjacent")

    def corner_faces(self, name: str) -> tuple[str, str]:
        """The faces ``(a, b)`` of corner ``ab`` (b follows a counter-clockwise)."""
        for a in self.faces:
            if a + self.next_face(a) == name:
                return a, self.next_face(a)
        raise ModelError(f"no corner {name!r}")

    def corner(self, name: str) -> np.ndarray:
        """Corner ``ab``: the end vertex of face a."""
        return self._ends(self.corner_faces(name)[0])[1].copy()

    @cached_property
    def corners(self) -> tuple[str, ...]:
        return tuple(a + self.next_face(a) for a in self.faces)

    def antiparallel(self, face: str) -> list[str]:
        """The faces parallel and opposite to ``face`` (none, or one, for a convex polygon)."""
        n = self.normal(face)
        return [b for b in self.faces if float(self.normal(b) @ n) < ANTIPARALLEL_COSINE]

    @cached_property
    def centrally_symmetric(self) -> bool:
        """True when every face has an antiparallel face of the same length."""
        return all(
            len(self.antiparallel(a)) == 1
            and abs(self.half_length(a) - self.half_length(self.antiparallel(a)[0]))
            <= CONVEXITY_TOLERANCE
            for a in self.faces
        )

    @cached_property
    def area(self) -> float:
        """Shoelace formula ``(1/2) sum_k v_k x v_{k+1}`` (positive: counter-clockwise)."""
        V = self._v
        W = np.roll(V, -1, axis=0)
        return float(0.5 * np.sum(V[:, 0] * W[:, 1] - W[:, 0] * V[:, 1]))

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min, max)`` corners of the bounding box."""
        return self._v.min(axis=0), self._v.max(axis=0)

    def levels(self, q: np.ndarray) -> np.ndarray:
        """``n_a . q - d_a`` for every face (all <= 0 inside)."""
        return np.array([float(self.normal(a) @ q) - self.offset(a) for a in self.faces])

    def signed_distance(self, q: Sequence[float]) -> float:
        """Signed distance of an object-frame point to the polygon.

        Inside: ``max_a (n_a . q - d_a)`` (minus the distance to the nearest face's line);
        outside: the Euclidean distance, the smallest over the faces that see the point (level
        > 0) of the level where the projection lies on the face and of the distance to the
        nearer end vertex otherwise.
        """
        q = np.asarray(q, dtype=float)
        lv = self.levels(q)
        h = float(np.max(lv))
        if h <= 0.0:
            return h
        best = float("inf")
        for a, level in zip(self.faces, lv, strict=True):
            if level <= 0.0:
                continue
            s = float(self.tangent(a) @ q)
            lo, hi = self.interval(a)
            if lo <= s <= hi:
                best = min(best, float(level))
            else:
                v0, v1 = self._ends(a)
                v = v0 if s < lo else v1
                best = min(best, float(np.hypot(q[0] - v[0], q[1] - v[1])))
        return best

    def closed(self) -> np.ndarray:
        """The vertices with the first repeated at the end (a closed outline for plotting)."""
        return np.vstack([self._v, self._v[:1]])

    def describe(self) -> str:
        """One line: the vertices."""
        return f"{len(self.faces)}-gon " + ", ".join(f"({x:g}, {y:g})" for x, y in self.vertices)


def angle_between(u: np.ndarray, v: np.ndarray) -> float:
    """Unsigned angle in ``[0, pi]`` between two non-zero plane vectors."""
    cross = u[0] * v[1] - u[1] * v[0]
    return float(abs(np.arctan2(cross, float(np.dot(u, v)))))


def force_closure_margin(
    c1: Sequence[float],
    n1_in: Sequence[float],
    c2: Sequence[float],
    n2_in: Sequence[float],
    mu: float,
) -> float:
    """Force-closure margin of two frictional point contacts in the plane (radians).

    ``margin = atan(mu) - max(angle(c2 - c1, n1_in), angle(c1 - c2, n2_in))``: positive iff the
    segment between the contact points lies strictly inside both friction cones (half angle
    ``atan(mu)`` about the inward normals ``n_i_in``), which for two contacts in the plane is
    equivalent to force closure (Nguyen 1988). Coincident points give ``-pi``.
    """
    c1, c2 = np.asarray(c1, dtype=float), np.asarray(c2, dtype=float)
    d = c2 - c1
    if float(np.linalg.norm(d)) == 0.0:
        return -float(np.pi)
    a1 = angle_between(d, np.asarray(n1_in, dtype=float))
    a2 = angle_between(-d, np.asarray(n2_in, dtype=float))
    return float(np.arctan(mu) - max(a1, a2))


def grasp_closure_margin(
    points: Sequence[Sequence[float]], inward_normals: Sequence[Sequence[float]], mu: float
) -> float:
    """Force-closure margin of ``k`` frictional point contacts in the plane (radians).

    ``max`` over the pairs ``(i, j)`` of :func:`force_closure_margin` (``-pi`` for fewer than two
    contacts). A grasp that contains a force-closure pair is in force closure (the other contacts
    may carry zero force), so a positive value proves force closure; for three contacts it is a
    sufficient condition only (three contacts can be in force closure with no pair that is).
    """
    return max(
        (
            force_closure_margin(points[i], inward_normals[i], points[j], inward_normals[j], mu)
            for i, j in combinations(range(len(points)), 2)
        ),
        default=-float(np.pi),
    )


def best_face_closure(
    polygon: Polygon,
    a: str,
    b: str,
    mu: float,
    corner_margin: float,
    count: int,
    min_distance: float = 0.0,
) -> tuple[float, list[np.ndarray]]:
    """The best two-finger grasp on faces a and b: the largest :func:`force_closure_margin` over
    ``count`` points per face at least ``corner_margin`` from its corners and, with
    ``min_distance`` (the finger gap), at least that far apart, ``|q_1 - q_2| >= min_distance``;
    and that pair of points (object frame; ``(-pi, [])`` when no pair keeps the distance).

    On a thin object (two long faces closer than the finger gap) the best pair without the
    distance lies straight across; with it the points are offset along the faces, by at least
    ``sqrt(gap^2 - w^2)`` for faces ``w`` apart, which turns the segment from the normals.
    """
    n1, n2 = -polygon.normal(a), -polygon.normal(b)
    best, pair = -float(np.pi), []
    for q1 in polygon.face_points(a, corner_margin, count):
        for q2 in polygon.face_points(b, corner_margin, count):
            if min_distance > 0.0 and float(np.linalg.norm(q1 - q2)) < min_distance:
                continue
            m = force_closure_margin(q1, n1, q2, n2, mu)
            if m > best:
                best, pair = m, [q1, q2]
    return best, pair


@dataclass(frozen=True)
class RegraspGeometry:
    """True geometry and contact parameters of model B (lengths in the problem's units).

    Attributes
    ----------
    polygon : Polygon
        The object, a convex polygon in the object frame (faces ``"1"`` ... ``"m"``).
    mu : float
        Coulomb friction coefficient of the finger contacts (cone half angle ``atan(mu)``).
    clearance : float
        Height above the object's top from which a lifted tip may pass over the object.
    corner_margin : float
        A contact is valid only this far from the face's corners.
    finger_gap : float
        Fingers never come closer than this: ``|p_i - p_j| >= finger_gap``.
    reach : float
        Tips stay within this radius of the palm origin: ``|p_i| <= reach``.
    """

    polygon: Polygon
    mu: float
    clearance: float
    corner_margin: float
    finger_gap: float
    reach: float

    @property
    def faces(self) -> tuple[str, ...]:
        return self.polygon.faces


@dataclass(frozen=True)
class RegraspLoad:
    """Load model of the quasi-static contact forces (:mod:`stratopt.manipulation.forces`).

    Attributes
    ----------
    weight : float
        ``W``: the object's weight, carried by the palm (uniform pressure ``W / area`` over the polygon).
    palm_friction : float
        ``mu_p``: Coulomb coefficient between the object and the palm (loads an in-hand twist).
    min_normal_force : float
        ``f_min``: grip preload, the smallest normal force of a finger in a held grasp.
    external_wrench : tuple of 3 floats
        ``w_ext = (f_x, f_y, tau)`` in the object frame (moment about its centre), always acting.
    """

    weight: float = 1.0
    palm_friction: float = 0.3
    min_normal_force: float = 0.5
    external_wrench: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class RegraspModel(RelocationModel):
    """Model B (module docstring): symbolic strata for planning and re-simulation, numerics.

    Parameters
    ----------
    geometry : RegraspGeometry
        The true object and contact parameters.
    carrier_inputs : sequence of str
        ``("v", "w")`` for the unicycle carrier, ``("v",)`` for a carrier that cannot turn.
    name, source, description : str
    load : RegraspLoad
        The load model of the contact forces (``manipulation.load`` in the problem file).
    finger_count : int
        ``n``, the number of fingers (:data:`FINGER_COUNTS`; ``manipulation.fingers``).
    """

    geometry: RegraspGeometry
    carrier_inputs: tuple[str, ...] = CARRIER_INPUTS
    name: str = "regrasp"
    source: str | None = None
    description: str = ""
    parameters: dict[sp.Symbol, float] = field(default_factory=dict)
    load: RegraspLoad = field(default_factory=RegraspLoad)
    finger_count: int = 2

    kind = REGRASP_KIND
    world_states = OBJECT_STATES
    """States the robot does not measure: the object's pose in the palm frame (the planner's
    estimate; :mod:`~stratopt.manipulation.world`)."""

    def __post_init__(self) -> None:
        bad = [c for c in self.carrier_inputs if c not in CARRIER_INPUTS]
        if bad or "v" not in self.carrier_inputs:
            raise ModelError(
                f"{self.source or self.name}: carrier_inputs must be [v] or [v, w], got "
                f"{list(self.carrier_inputs)}"
            )
        if self.finger_count not in FINGER_COUNTS:
            raise ModelError(
                f"{self.source or self.name}: model B has {' or '.join(map(str, FINGER_COUNTS))} "
                f"fingers, got {self.finger_count}"
            )
        fingers = self.finger_names
        tips = [n for f in fingers for n in finger_states(f)]
        self.sym = {n: sp.Symbol(n, real=True) for n in (*PALM_STATES, *OBJECT_STATES, *tips)}
        names = [
            *self.carrier_inputs,
            *TWIST_INPUTS,
            *(n for f in fingers for n in finger_inputs(f)),
        ]
        self.usym = {n: sp.Symbol(n, real=True) for n in names}

    # ------------------------------------------------------------------ names
    @property
    def states(self) -> tuple[sp.Symbol, ...]:
        return tuple(self.sym.values())

    @property
    def inputs(self) -> tuple[sp.Symbol, ...]:
        return tuple(self.usym.values())

    @property
    def state_names(self) -> list[str]:
        """The names (the symbols' keys, without the contract's ``str`` of every symbol: the
        checks look states up by name at every sample)."""
        return list(self.sym)

    @property
    def input_names(self) -> list[str]:
        return list(self.usym)

    @property
    def palm(self) -> tuple[sp.Symbol, ...]:
        return tuple(self.sym[n] for n in PALM_STATES)

    @property
    def manipulation(self) -> tuple[sp.Symbol, ...]:
        return tuple(s for n, s in self.sym.items() if n not in PALM_STATES)

    @property
    def finger_names(self) -> tuple[str, ...]:
        """``"1"`` ... ``"n"``."""
        return tuple(str(k + 1) for k in range(self.finger_count))

    @property
    def surface_names(self) -> tuple[str, ...]:
        return self.geometry.faces

    # ------------------------------------------------------------------ strata
    def assignments(self) -> list[dict[str, str]]:
        """Every ``{finger: face}`` of every finger set, the most contacts first: the bottom
        strata (all ``n`` fingers in contact), then ``n - 1`` contacts, ..., ``{}`` (``S_0``, no
        contact, the object resting on the palm); ``(m + 1)^n`` strata for ``m`` faces."""
        fingers, faces = self.finger_names, self.geometry.faces
        return [
            dict(zip(held, pick, strict=True))
            for k in range(len(fingers), -1, -1)
            for held in combinations(fingers, k)
            for pick in product(faces, repeat=k)
        ]

    def _relative(self, finger: str) -> tuple[sp.Expr, sp.Expr]:
        xs, ys, _ = (self.sym[n] for n in finger_states(finger))
        return xs - self.sym["x_o"], ys - self.sym["y_o"]

    def _face_terms(self, finger: str, face: str) -> tuple[sp.Expr, sp.Expr]:
        """``((R n_a) . r_i, (R t_a) . r_i)`` symbolically."""
        th = self.sym["th_o"]
        c, s = sp.cos(th), sp.sin(th)
        n0 = self.geometry.polygon.normal(face)
        t0 = self.geometry.polygon.tangent(face)
        n = (c * n0[0] - s * n0[1], s * n0[0] + c * n0[1])
        t = (c * t0[0] - s * t0[1], s * t0[0] + c * t0[1])
        rx, ry = self._relative(finger)
        return n[0] * rx + n[1] * ry, t[0] * rx + t[1] * ry

    def contact_level(self, finger: str, face: str) -> sp.Expr:
        """``phi_{i,a} = (R n_a) . r_i - d_a``."""
        nr, _ = self._face_terms(finger, face)
        return nr - sp.Float(self.geometry.polygon.offset(face))

    def domain(self, finger: str, face: str) -> list[sp.Expr]:
        """The domain inequalities ``d_k >= 0`` of contact ``(i, a)`` (module docstring)."""
        g = self.geometry
        nr, s = self._face_terms(finger, face)
        centre = g.polygon.centre(face)
        if centre != 0.0:
            s = s - sp.Float(centre)
        lm = sp.Float(g.polygon.half_length(face) - g.corner_margin)
        h = self.sym[finger_states(finger)[2]]
        poly = g.polygon
        beside = [
            -self.contact_level(finger, b) for b in (poly.previous_face(face), poly.next_face(face))
        ]
        return [lm - s, lm + s, -h, nr, *beside]

    def stratum_dynamics(self, assignment: Mapping[str, str]) -> sp.Matrix:
        """``f_I(x, u)`` of the stratum (module docstring)."""
        X, U = self.sym, self.usym
        zero = sp.Integer(0)
        rates = dict.fromkeys(self.sym, zero)
        if len(assignment) == self.finger_count:
            v = U["v"]
            rates["x_p"] = sp.cos(X["th_p"]) * v
            rates["y_p"] = sp.sin(X["th_p"]) * v
            if "w" in U:
                rates["th_p"] = U["w"]
            vx, vy, om = U["v_x"], U["v_y"], U["omega"]
            rates["x_o"], rates["y_o"], rates["th_o"] = vx, vy, om
            for f in self.finger_names:
                xs, ys, _ = finger_states(f)
                rates[xs] = vx - om * (X[ys] - X["y_o"])
                rates[ys] = vy + om * (X[xs] - X["x_o"])
        else:
            for f in self.finger_names:
                if f not in assignment:
                    for sname, uname in zip(finger_states(f), finger_inputs(f), strict=True):
                        rates[sname] = U[uname]
        return sp.Matrix([rates[n] for n in self.sym])

    free_description = "no finger in contact: the object rests on the palm"

    def surface_label(self, surface: str) -> str:
        return f"face {surface}"

    @cached_property
    def system(self) -> StratifiedSystem:
        """The planning system (smooth levels), validated: ``dphi_c f_I = 0`` for every contact c
        of ``S_I`` holds identically here, so it is simplified symbolically without restricting
        to the stratum (cheaper than :meth:`StratifiedSystem.validate`, which also passes)."""
        system = self.build_system(checked=False)
        x = sp.Matrix(self.states)
        gradients = {c: sp.Matrix([k.level]).jacobian(x) for c, k in system.contacts.items()}
        simplified: dict[sp.Expr, sp.Expr] = {}  # many strata share a rate: simplify it once
        for name, st in system.strata.items():
            for c in sorted(st.contacts):
                raw = (gradients[c] * st.dynamics)[0]
                if raw not in simplified:
                    simplified[raw] = sp.simplify(raw)
                rate = simplified[raw]
                if rate != 0:
                    raise ModelError(
                        f"{self.source or self.name}: stratum {name} leaves contact {c} "
                        f"(dphi/dt = {rate})"
                    )
        return system

    # ------------------------------------------------------------------ numerics
    def object_pose(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        i = self.state_index("x_o")
        return np.array([x[i], x[i + 1]]), float(x[i + 2])

    def tip(self, x: np.ndarray, finger: str) -> np.ndarray:
        """Tip position ``p_i`` in the palm frame."""
        i = self.state_index(finger_states(finger)[0])
        return np.array([x[i], x[i + 1]])

    def height(self, x: np.ndarray, finger: str) -> float:
        return float(x[self.state_index(finger_states(finger)[2])])

    def to_object(self, x: np.ndarray, point: np.ndarray) -> np.ndarray:
        """Palm-frame point in the object frame: ``R(th_o)^T (p - o)``."""
        o, th = self.object_pose(x)
        return rotation(th).T @ (np.asarray(point, dtype=float) - o)

    def to_palm(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Object-frame point in the palm frame: ``o + R(th_o) q``."""
        o, th = self.object_pose(x)
        return o + rotation(th) @ np.asarray(q, dtype=float)

    def planar_distance(self, x: np.ndarray, point: np.ndarray) -> float:
        """Signed planar distance of a palm-frame point to the object's footprint."""
        g = self.geometry
        return g.polygon.signed_distance(self.to_object(x, point))

    def clearance(self, x: np.ndarray, finger: str) -> float:
        """Clearance of tip i to the object: ``max(planar distance, h_i)``.

        The tip is outside the material when it is outside the footprint or above the top, so the
        clearance is negative exactly when it penetrates; it is 0 at a touch.
        """
        return max(self.planar_distance(x, self.tip(x, finger)), self.height(x, finger))

    def face_level(self, x: np.ndarray, finger: str, face: str) -> float:
        """``phi_{i,a}(x)``."""
        q = self.contact_point(x, finger)
        return float(self.geometry.polygon.normal(face) @ q - self.geometry.polygon.offset(face))

    def on_surface(
        self, x: np.ndarray, finger: str, surface: str, tol: float = ON_SURFACE_TOLERANCE
    ) -> bool:
        """True when finger i touches face a at a valid point: ``|phi_{i,a}| <= tol``,
        ``|s| <= L_a - m + tol`` and ``h_i < 0``."""
        g, face = self.geometry, surface
        s = float(g.polygon.tangent(face) @ self.contact_point(x, finger)) - g.polygon.centre(face)
        return (
            abs(self.face_level(x, finger, face)) <= tol
            and abs(s) <= g.polygon.half_length(face) - g.corner_margin + tol
            and self.height(x, finger) < 0
        )

    def contact_point(self, x: np.ndarray, finger: str) -> np.ndarray:
        """The tip in the object frame: where a finger holding the object must stay."""
        return self.to_object(x, self.tip(x, finger))

    on_face = on_surface

    def snap_start(
        self,
        x: np.ndarray,
        start_faces: Mapping[str, str],
        tolerance: float = START_SNAP_TOLERANCE,
    ) -> np.ndarray:
        """The start state ``x`` with each tip moved onto its start face (the tolerance shared
        with model A, :data:`~stratopt.manipulation.model.START_SNAP_TOLERANCE`).

        Finger i on face a is ``|phi_{i,a}|`` from the face's line (``phi = (R n_a) . r_i -
        d_a`` is the signed distance: ``n_a`` is a unit vector); within ``tolerance`` its tip
        moves along the face's normal onto the line, ``p_i <- p_i - phi R(th_o) n_a`` (then
        ``phi = 0`` up to rounding; the tangential coordinate and the height are kept).

        Raises
        ------
        ModelError
            A tip farther than ``tolerance`` from its start face's line (the finger, the
            distance, the face and the tolerance named).
        """
        y = np.asarray(x, dtype=float).copy()
        R = rotation(self.object_pose(y)[1])
        for f, a in start_faces.items():
            level = self.face_level(y, f, a)
            if abs(level) > tolerance:
                raise ModelError(
                    f"finger {f}'s start tip {np.round(self.tip(y, f), 6).tolist()} is "
                    f"{abs(level):.3g} from its start face {a}, more than START_SNAP_TOLERANCE = "
                    f"{tolerance} (every finger starts on its start face; a tip within it is "
                    "moved onto it)"
                )
            i = self.state_index(finger_states(f)[0])
            y[i : i + 2] -= level * (R @ self.geometry.polygon.normal(a))
        return y

    def model_checks(self, x: np.ndarray, assignment: Mapping[str, str]) -> dict[str, float]:
        """``force_closure_margin`` (:meth:`grasp_margin`) where two or more fingers are in
        contact."""
        if len(assignment) < 2:
            return {}
        return {"force_closure_margin": self.grasp_margin(x, assignment)}

    def path_constraints(self, segments: Sequence[Segment]) -> list[PathConstraint]:
        """Clearance of every free tip and the limits in squared form (refinement rows).

        Clearance of tip i: ``max(phi_{i,1}, ..., phi_{i,m}, h_i) >= 0`` (outside the footprint
        or above the top) on the segments where it is free; limits ``|p_i - p_j|^2 - gap^2 >= 0``
        for every pair and ``reach^2 - |p_i|^2 >= 0`` on every segment.
        """
        g = self.geometry
        out: list[PathConstraint] = []
        tips = {}
        for f in self.finger_names:
            xs, ys, hs = finger_states(f)
            tips[f] = (self.sym[xs], self.sym[ys])
            free = free_segments(self, segments, f)
            if free:
                pieces = (*(self.contact_level(f, a) for a in g.faces), self.sym[hs])
                out.append(PathConstraint(f"{CLEARANCE_PREFIX} finger {f} / object", pieces, free))
        for i, j in grasp_pairs(self.finger_names):
            (x1, y1), (x2, y2) = tips[i], tips[j]
            out.append(
                PathConstraint(
                    f"limit no_collision {i}-{j} (squared)",
                    ((x1 - x2) ** 2 + (y1 - y2) ** 2 - g.finger_gap**2,),
                )
            )
        for f, (x, y) in tips.items():
            out.append(PathConstraint(f"limit reach_{f} (squared)", (g.reach**2 - x**2 - y**2,)))
        return out

    check_samples = 24
    """Samples per segment of the re-simulation checks."""

    def transfer_segment(self, label: str) -> bool:
        """A relocation segment that neither starts nor ends at a face (clearance 0 by design)."""
        return label.startswith("relocation") and not label.endswith(("approach", "lift-off"))

    def check_extras(self, segments: Sequence[Segment], sim: HybridSimulation) -> dict:
        """The quasi-static contact forces where held (:func:`held_forces`) and the smallest
        height of a free tip over the object's footprint on the transfers; ``violations``: the
        held samples where no forces inside the friction cones balance the load."""
        min_over = None
        for seg, (_, ys) in zip(segments, sim.samples, strict=True):
            free = self.free_fingers(seg.stratum)
            if not free or not self.transfer_segment(seg.label):
                continue
            for y in ys:
                for f in free:
                    if self.planar_distance(y, self.tip(y, f)) < -OVER_TOLERANCE:
                        h = self.height(y, f)
                        min_over = h if min_over is None else min(min_over, h)
        forces = held_forces(self, segments, sim)
        violations = []
        if forces["infeasible"]:
            violations.append(
                f"{forces['infeasible']} held sample(s) where no contact forces inside the "
                f"friction cones balance the load; first: {forces['first_infeasible']}"
            )
        return {"forces": forces, "min_over_height": min_over, "violations": violations}

    def grasp_margin(self, x: np.ndarray, assignment: Mapping[str, str]) -> float:
        """Force-closure margin of the fingers in contact (:func:`grasp_closure_margin`, true
        normals; ``-pi`` with fewer than two contacts)."""
        held = sorted(assignment)
        pts = [self.tip(x, f) for f in held]
        return grasp_closure_margin(pts, self._inward_normals(x, assignment), self.geometry.mu)

    def _inward_normals(self, x: np.ndarray, assignment: Mapping[str, str]) -> list[np.ndarray]:
        """The true inward normals ``-R(th_o) n_a`` (palm frame) of the contacts, finger order."""
        R = rotation(self.object_pose(x)[1])
        return [-(R @ self.geometry.polygon.normal(assignment[f])) for f in sorted(assignment)]

    def contact_forces(
        self,
        x: np.ndarray,
        assignment: Mapping[str, str],
        twist: Sequence[float] = (0.0, 0.0, 0.0),
        inward_normals: Mapping[str, np.ndarray] | None = None,
    ) -> ContactForces:
        """Quasi-static forces of the contacts of ``assignment`` (two or more, in finger order) at
        ``x`` (:mod:`stratopt.manipulation.forces`).

        The load is the palm friction of the object sliding with ``twist`` (``(v_x, v_y, omega)``
        relative to the palm; zero at rest) plus the external wrench of :class:`RegraspLoad`
        (object frame, rotated into the palm frame). ``inward_normals`` (palm frame) default to
        the true ones, ``-R(th_o) n_a``.
        """
        held = sorted(assignment)
        if len(held) < 2:
            raise ModelError("contact forces need two or more fingers in contact")
        o, th = self.object_pose(x)
        R = rotation(th)
        pts = np.array([self.tip(x, f) for f in held])
        ns = np.array(
            self._inward_normals(x, assignment)
            if inward_normals is None
            else [np.asarray(inward_normals[f], dtype=float) for f in held]
        )
        ld, g = self.load, self.geometry
        w = palm_friction_wrench(o, th, g.polygon, twist, ld.palm_friction, ld.weight)
        ext = np.asarray(ld.external_wrench, dtype=float)
        w = w + np.array([*(R @ ext[:2]), ext[2]])
        return min_norm_contact_forces(pts, ns, g.mu, w, ld.min_normal_force, o)

    def limit_values(self, x: np.ndarray) -> dict[str, float]:
        """``no_collision = min_{i<j} |p_i - p_j| - finger_gap`` and ``reach_i = reach - |p_i|``
        (each >= 0 where allowed)."""
        g = self.geometry
        p = {f: self.tip(x, f) for f in self.finger_names}
        gaps = (float(np.linalg.norm(p[i] - p[j])) for i, j in grasp_pairs(self.finger_names))
        return {
            "no_collision": min(gaps) - g.finger_gap,
            **{f"reach_{f}": float(g.reach - np.linalg.norm(p[f])) for f in self.finger_names},
        }


def held_forces(model: RegraspModel, segments: Sequence[Segment], sim: HybridSimulation) -> dict:
    """Quasi-static contact forces at every re-simulated sample of every ``held`` segment.

    The forces are :meth:`RegraspModel.contact_forces` with the true geometry (what fingertip force
    sensors would read under the minimum-norm grasp control); the load is the palm friction of the
    segment's in-hand twist plus the external wrench. Returns the summary (largest friction-cone
    utilisation, smallest and largest normal force, infeasible samples), one row per held segment
    (at its middle sample) and, per face, the object-frame force directions of its finger (for
    :func:`~stratopt.manipulation.forces.normal_interval_from_forces`).
    """
    rows, by_face = [], {a: [] for a in model.geometry.faces}
    max_util, min_fn, max_f, infeasible, first = 0.0, float("inf"), 0.0, 0, None
    samples = 0
    for i, (seg, (_, ys)) in enumerate(zip(segments, sim.samples, strict=True)):
        if not seg.label.startswith("held"):
            continue
        faces = model.assignment_of(seg.stratum)
        twist = tuple(float(seg.u[model.input_index(n)]) for n in TWIST_INPUTS)
        seg_util = 0.0
        for k, y in enumerate(ys):
            cf = model.contact_forces(y, faces, twist)
            samples += 1
            if not cf.feasible:
                infeasible += 1
                first = first or f"segment {i} ({seg.label}): {cf.message}"
                continue
            seg_util = max(seg_util, cf.max_utilisation)
            max_util = max(max_util, cf.max_utilisation)
            min_fn = min(min_fn, float(np.min(cf.normal)))
            max_f = max(max_f, float(np.max(np.linalg.norm(cf.forces, axis=1))))
            _, th = model.object_pose(y)
            for f, F in zip(sorted(faces), cf.forces, strict=True):
                by_face[faces[f]].append((rotation(th).T @ F).tolist())
            if k == len(ys) // 2:
                rows.append(
                    {
                        "segment": i,
                        "label": seg.label,
                        "stratum": seg.stratum,
                        "fingers": sorted(faces),
                        "twist": list(twist),
                        "forces": cf.forces.tolist(),
                        "normal": cf.normal.tolist(),
                        "tangential": cf.tangential.tolist(),
                        "utilisation": cf.utilisation.tolist(),
                        # JSON has no infinity: an unbounded side is null
                        "squeeze_interval": (
                            [float(v) if np.isfinite(v) else None for v in cf.squeeze]
                            if cf.squeeze
                            else None
                        ),
                    }
                )
        if rows and rows[-1]["segment"] == i:
            rows[-1]["max_utilisation"] = seg_util
    return {
        "load": {**asdict(model.load), "external_wrench": list(model.load.external_wrench)},
        "samples": samples,
        "max_utilisation": max_util,
        "min_normal_force": min_fn if samples > infeasible else None,
        "max_force": max_f,
        "infeasible": infeasible,
        "first_infeasible": first,
        "segments": rows,
        "face_forces": {a: v for a, v in by_face.items() if v},
    }
