"""Multi-surface stratified models for finger relocation (model A; docs/relocation.md).

A model declares the free kinematics ``x' = F(x, u)`` (every finger in the air); fingers ``i``
with a world tip ``p_i(x) = (X_i(x), Z_i(x))`` and the inputs that move them on the palm;
surfaces ``a`` with a level ``lambda_a(X, Z)`` (0 on it, > 0 above) and a domain
``D_a = {d_{a,k}(X, Z) >= 0}``; obstacles ``{o_k(X, Z) >= 0}``; limits ``g(x) >= 0``; the palm
(``P_0``) and manipulation (``S_0``) variables. The contacts ``c_{i,a}`` have the levels
``phi_{i,a}(x) = lambda_a(p_i(x))``; on ``S_I^A`` every finger in contact keeps its tip fixed,
``dp_i/dx F(x, u) = 0`` for ``i in I``, solved for finger i's own inputs (for the stair:
``s_i' = -u_b``). The planning system uses the smooth levels, the check system the domain-aware
levels (:func:`~stratopt.manipulation.contract.domain_aware_level`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from itertools import combinations, product

import numpy as np
import sympy as sp

from stratopt.errors import ModelError
from stratopt.manipulation.contract import ON_SURFACE_TOLERANCE, RelocationModel, free_segments
from stratopt.plan import Segment
from stratopt.refine import PathConstraint
from stratopt.systems.strata import StratifiedSystem

TIP_X = sp.Symbol("X", real=True)
"""World horizontal coordinate of a tip, usable in surface, domain and obstacle expressions."""
TIP_Z = sp.Symbol("Z", real=True)
"""World height of a tip."""
CLEARANCE_PREFIX = "clearance"
"""Name prefix of the obstacle-clearance path constraints (:meth:`RelocationModel.path_constraints`)."""
JACOBIAN_TOLERANCE = 1e-12
"""Smallest |det| of a finger's tip Jacobian (w.r.t. its inputs) accepted for the no-slip solve."""


@dataclass(frozen=True)
class Finger:
    """A finger: tip ``(X(x), Z(x))`` in the world and the inputs that move it on the palm."""

    name: str
    tip: tuple[sp.Expr, sp.Expr]
    inputs: tuple[sp.Symbol, ...]
    line: int | None = None


@dataclass(frozen=True)
class Surface:
    """A smooth surface piece: ``level(X, Z) = 0`` on it, ``> 0`` above; domain ``d_k >= 0``."""

    name: str
    level: sp.Expr
    domain: tuple[sp.Expr, ...] = ()
    label: str = ""
    line: int | None = None


@dataclass(frozen=True)
class Obstacle:
    """Material the tips may not enter: ``{(X, Z): inside_k(X, Z) >= 0 for every k}`` (convex)."""

    name: str
    inside: tuple[sp.Expr, ...]
    label: str = ""
    line: int | None = None


@dataclass(frozen=True)
class Limit:
    """A constraint ``expr(x) >= 0`` of kind ``reach``, ``length``, ``collision`` or ``other``."""

    name: str
    expr: sp.Expr
    kind: str = "other"
    line: int | None = None


LIMIT_KINDS = ("reach", "length", "collision", "other")
START_SNAP_TOLERANCE = 1e-3
"""Largest distance of a start tip from its surface that is snapped onto it (model units: 1 mm
for the metre-scale stairs); farther, the run is refused naming it."""
SNAP_LEVEL_TOLERANCE = 1e-12
"""Level of a snapped tip (the contact levels' tolerance is 1e-9)."""
SNAP_NEWTON_STEPS = 8
"""Newton steps of the snap of a start tip."""
LEG_SAMPLES = 64
"""Points of a leg tested against an obstacle that is not bounded by straight lines (a straight
obstacle's leg clearance is exact, :meth:`ManipulationModel.leg_clearances`)."""
LEG_CHECK_TOLERANCE = 1e-9
"""A leg clearance below minus this is a leg through the material (a violation of the check)."""
LEG_PREFIX = "leg"
"""Start of the check's message for a leg through the material."""


def terrain_from_profile(
    vertices: Sequence[tuple[sp.Expr, sp.Expr]],
    parameters: Mapping[sp.Symbol, float],
    labels: Sequence[str] = (),
) -> tuple[tuple[Surface, ...], tuple[Obstacle, ...]]:
    """Surfaces and obstacles of a piecewise-linear terrain profile (side view).

    The vertices ``v_k = (X_k, Z_k)``, ``k = 0..n``, with ``X_{k+1} >= X_k`` (expressions of the
    parameters), make the segments ``[v_k, v_{k+1}]``. A segment with ``X_{k+1} > X_k`` is a
    surface, named ``1, 2, ...`` in order: with slope ``m = (Z_{k+1} - Z_k) / (X_{k+1} - X_k)``
    its level is the signed distance above its line,
    ``lambda(X, Z) = (Z - Z_k - m (X - X_k)) / sqrt(1 + m^2)`` (``Z - Z_k`` when horizontal),
    and its domain ``X - X_k >= 0``, ``X_{k+1} - X >= 0`` (the first surface unbounded to the
    left, the last to the right: the terrain goes on). A segment with ``X_{k+1} = X_k`` is a
    riser (a step up or down): no surface. The material below each surface is a convex obstacle
    ``{X - X_k >= 0, X_{k+1} - X >= 0, -lambda >= 0}`` (the same unbounded sides), so a riser is
    the side face of the higher neighbour's obstacle.

    Raises
    ------
    ModelError
        Fewer than two vertices, an ``X`` that decreases, or no surface (every segment vertical).
    """
    if len(vertices) < 2:
        raise ModelError("terrain.profile needs at least two vertices")
    num = [
        (float(sp.sympify(x).subs(parameters)), float(sp.sympify(z).subs(parameters)))
        for x, z in vertices
    ]
    pieces = []
    for k in range(len(vertices) - 1):
        if num[k + 1][0] < num[k][0]:
            raise ModelError(
                f"terrain.profile: X decreases from vertex {k} ({num[k][0]}) to vertex {k + 1} "
                f"({num[k + 1][0]}); the vertices must be ordered along X"
            )
        if num[k + 1][0] > num[k][0]:
            pieces.append(k)
    if not pieces:
        raise ModelError("terrain.profile: every segment is vertical, there is no surface")
    if labels and len(labels) != len(pieces):
        raise ModelError(
            f"terrain.labels: {len(labels)} labels for {len(pieces)} surfaces of the profile"
        )
    surfaces, obstacles = [], []
    for i, k in enumerate(pieces):
        x0, z0 = (sp.sympify(v) for v in vertices[k])
        x1, z1 = (sp.sympify(v) for v in vertices[k + 1])
        slope = sp.simplify((z1 - z0) / (x1 - x0))
        if num[k + 1][1] == num[k][1]:
            level = TIP_Z - z0
        else:
            level = (TIP_Z - z0 - slope * (TIP_X - x0)) / sp.sqrt(1 + slope**2)
        bounds = []
        if i > 0:
            bounds.append(TIP_X - x0)
        if i < len(pieces) - 1:
            bounds.append(x1 - TIP_X)
        name = str(i + 1)
        label = labels[i] if labels else f"surface {name}"
        surfaces.append(Surface(name, level, tuple(bounds), label))
        obstacles.append(Obstacle(f"below_{name}", (*bounds, -level), f"material below {label}"))
    return tuple(surfaces), tuple(obstacles)


@dataclass
class ManipulationModel(RelocationModel):
    """A stratified manipulation model on multi-surface strata (module docstring): a
    :class:`~stratopt.manipulation.contract.RelocationModel` whose fingers stand on a terrain
    (the contact point that must not slip is the tip in the world).

    Parameters
    ----------
    name : str
    states, inputs : sequences of sympy.Symbol
    free_dynamics : sympy.Matrix
        ``F(x, u)``, the kinematics with every finger free (n x 1).
    parameters : mapping sympy.Symbol -> float
    fingers, surfaces, obstacles : sequences
    limits : sequence of Limit
    palm, manipulation : sequences of sympy.Symbol
        The palm variables (``P_0``) and the manipulation variables (``S_0``); together the states.
    min_contacts : int
        Strata with fewer fingers in contact are not generated (a body with no finger down falls).
    source : str or None
        The problem file, for messages.
    """

    name: str
    states: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    free_dynamics: sp.Matrix
    parameters: dict[sp.Symbol, float]
    fingers: tuple[Finger, ...]
    surfaces: tuple[Surface, ...]
    obstacles: tuple[Obstacle, ...] = ()
    limits: tuple[Limit, ...] = ()
    palm: tuple[sp.Symbol, ...] = ()
    manipulation: tuple[sp.Symbol, ...] = ()
    palm_roles: dict[str, sp.Symbol] = field(default_factory=dict)
    min_contacts: int = 1
    source: str | None = None
    description: str = ""
    profile: tuple[tuple[float, float], ...] | None = None
    """The terrain profile's vertices (numbers) when the surfaces come from ``terrain:`` alone:
    the planner's belief moves them (:meth:`with_profile`)."""
    profile_labels: tuple[str, ...] = ()
    declared_obstacles: tuple[Obstacle, ...] = ()
    """The obstacles declared besides the profile's (kept by :meth:`with_profile`)."""
    _strata_cache: dict = field(default_factory=dict, repr=False)

    def with_profile(self, vertices) -> ManipulationModel:
        """The model with its terrain profile's vertices replaced (:func:`terrain_from_profile`;
        the fingers, limits and dynamics kept): the planner's belief of a terrain."""
        if self.profile is None:
            raise ModelError(f"{self.source or self.name}: the surfaces are not a terrain profile")
        verts = tuple((float(x), float(z)) for x, z in vertices)
        surfaces, obstacles = terrain_from_profile(
            [(sp.Float(x), sp.Float(z)) for x, z in verts], self.parameters, self.profile_labels
        )
        return replace(
            self,
            surfaces=surfaces,
            obstacles=tuple(obstacles) + tuple(self.declared_obstacles),
            profile=verts,
            _strata_cache={},
        )

    def __post_init__(self) -> None:
        where = f"{self.source or self.name}: "
        if self.free_dynamics.shape != (len(self.states), 1):
            raise ModelError(f"{where}free dynamics must have one rate per state")
        if not self.fingers:
            raise ModelError(f"{where}manipulation.fingers: at least one finger is needed")
        if not self.surfaces:
            raise ModelError(f"{where}manipulation.surfaces: at least one surface is needed")
        if not 0 <= self.min_contacts <= len(self.fingers):
            raise ModelError(
                f"{where}manipulation.min_contacts must be between 0 and {len(self.fingers)}"
            )
        if self.palm and set(self.palm) & set(self.manipulation):
            raise ModelError(f"{where}a variable is both a palm and a manipulation variable")
        if self.palm and set(self.palm) | set(self.manipulation) != set(self.states):
            missing = set(self.states) - set(self.palm) - set(self.manipulation)
            raise ModelError(
                f"{where}palm and manipulation variables must cover the states; missing "
                f"{sorted(map(str, missing))}"
            )

    # ------------------------------------------------------------------ names
    @property
    def finger_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fingers)

    @property
    def surface_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.surfaces)

    def finger(self, name: str) -> Finger:
        for f in self.fingers:
            if f.name == name:
                return f
        raise ModelError(f"unknown finger {name!r}; the model has {list(self.finger_names)}")

    def surface(self, name: str) -> Surface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise ModelError(f"unknown surface {name!r}; the model has {list(self.surface_names)}")

    # ------------------------------------------------------------------ strata
    def assignments(self) -> list[dict[str, str]]:
        """Every ``{finger: surface}`` of ``S_I^A`` with ``|I| >= min_contacts``, bottom first."""
        out: list[dict[str, str]] = []
        names = self.finger_names
        for size in range(len(names), self.min_contacts - 1, -1):
            for subset in combinations(names, size):
                for surfs in product(self.surface_names, repeat=size):
                    out.append(dict(zip(subset, surfs, strict=True)))
        return out

    def contact_level(self, finger: str, surface: str) -> sp.Expr:
        """``phi_{i,a}(x) = lambda_a(X_i(x), Z_i(x))``."""
        f, s = self.finger(finger), self.surface(surface)
        return s.level.subs({TIP_X: f.tip[0], TIP_Z: f.tip[1]}, simultaneous=True)

    def domain(self, finger: str, surface: str) -> list[sp.Expr]:
        """The domain ``d_{a,k}(p_i(x)) >= 0`` of surface a at finger i's tip."""
        f, s = self.finger(finger), self.surface(surface)
        return [d.subs({TIP_X: f.tip[0], TIP_Z: f.tip[1]}, simultaneous=True) for d in s.domain]

    def surface_label(self, surface: str) -> str:
        return self.surface(surface).label or surface

    def stratum_dynamics(self, assignment: Mapping[str, str]) -> sp.Matrix:
        """``f_{I}(x, u)``: the free kinematics with the no-slip constraint of every finger in I.

        For each finger i in contact, ``d/dt p_i = (dp_i/dx) F(x, u) = 0`` is solved for finger i's
        own inputs and substituted; the result does not contain those inputs.
        """
        key = tuple(sorted(assignment))
        if key in self._strata_cache:
            return self._strata_cache[key]
        x = sp.Matrix(self.states)
        F = self.free_dynamics
        subs: dict[sp.Symbol, sp.Expr] = {}
        for fname in key:
            f = self.finger(fname)
            J = sp.Matrix([f.tip[0], f.tip[1]]).jacobian(x)
            tip_rate = (J * F).subs(subs)
            unknowns = list(f.inputs)
            A = tip_rate.jacobian(sp.Matrix(unknowns))
            if A.shape[0] != A.shape[1]:
                raise ModelError(
                    f"{self.source or self.name}: finger {fname} has {len(unknowns)} inputs for a "
                    f"2-dimensional tip: the no-slip constraint needs exactly two"
                )
            det = sp.simplify(A.det().subs(self.parameters))
            if det.is_number and abs(float(det)) < JACOBIAN_TOLERANCE:
                raise ModelError(
                    f"{self.source or self.name}: finger {fname}: the tip velocity does not depend "
                    f"invertibly on the finger's inputs {[str(u) for u in unknowns]}, so the "
                    f"no-slip constraint cannot be solved for them"
                )
            sol = sp.solve(list(tip_rate), unknowns, dict=True)
            if len(sol) != 1:
                raise ModelError(
                    f"{self.source or self.name}: finger {fname}: no unique no-slip solution"
                )
            subs.update({k: sp.simplify(v) for k, v in sol[0].items()})
        dyn = F.subs(subs).applyfunc(sp.expand)
        self._strata_cache[key] = dyn
        return dyn

    @cached_property
    def system(self) -> StratifiedSystem:
        """The planning stratified system (smooth contact levels), validated."""
        sys_ = self.build_system(checked=False)
        sys_.validate()
        return sys_

    # ------------------------------------------------------------------ numerics
    def _lambdify(self, exprs: Sequence[sp.Expr], args: Sequence[sp.Symbol]):
        mat = sp.Matrix([sp.sympify(e).subs(self.parameters) for e in exprs] or [0])
        f = sp.lambdify(list(args), mat, modules="numpy")

        def call(*values: float) -> np.ndarray:
            return np.asarray(f(*values), dtype=float).ravel()

        return call

    @cached_property
    def _tips_fn(self):
        return self._lambdify([e for f in self.fingers for e in f.tip], self.states)

    def tips(self, x: np.ndarray) -> np.ndarray:
        """Tip positions, shape ``(fingers, 2)``: ``(X_i, Z_i)``."""
        return self._tips_fn(*np.asarray(x, dtype=float)).reshape(len(self.fingers), 2)

    def tip(self, x: np.ndarray, finger: str) -> np.ndarray:
        return self.tips(x)[self.finger_names.index(finger)]

    @cached_property
    def _limits_fn(self):
        return self._lambdify([lim.expr for lim in self.limits], self.states)

    def limit_values(self, x: np.ndarray) -> dict[str, float]:
        """``{limit: g(x)}``; a limit is respected when its value is ``>= 0``."""
        if not self.limits:
            return {}
        vals = self._limits_fn(*np.asarray(x, dtype=float))
        return {lim.name: float(v) for lim, v in zip(self.limits, vals, strict=True)}

    @cached_property
    def _obstacle_pieces(self) -> list[list[sp.Expr]]:
        """Per obstacle ``{o_k >= 0}``, the normalised pieces ``o_k / |grad o_k|`` (parameters
        substituted) over the tip coordinates: the signed distance to each bounding line."""
        out = []
        for ob in self.obstacles:
            exprs = [sp.sympify(e).subs(self.parameters) for e in ob.inside]
            out.append(
                [e / sp.sqrt(sp.diff(e, TIP_X) ** 2 + sp.diff(e, TIP_Z) ** 2) for e in exprs]
            )
        return out

    @cached_property
    def _obstacle_fns(self):
        return [self._lambdify(pieces, (TIP_X, TIP_Z)) for pieces in self._obstacle_pieces]

    def clearance(self, x: np.ndarray, finger: str) -> float:
        """Signed clearance of the tip of ``finger`` to the obstacles (:meth:`point_clearance`)."""
        return self.point_clearance(self.tip(x, finger))

    def contact_point(self, x: np.ndarray, finger: str) -> np.ndarray:
        """The tip in the world: where a finger standing on the terrain must stay."""
        return self.tip(x, finger)

    def on_surface(
        self, x: np.ndarray, finger: str, surface: str, tol: float = ON_SURFACE_TOLERANCE
    ) -> bool:
        """``|lambda_a(p_i)| <= tol`` and ``p_i`` in the domain of surface a (to ``tol``)."""
        p = self.tip(x, finger)
        return abs(self.surface_level(surface, p)) <= tol and self.domain_margin(surface, p) >= -tol

    def path_constraints(self, segments: Sequence[Segment]) -> list[PathConstraint]:
        """Obstacle clearance of every free tip and the limits (refinement rows).

        For an obstacle ``{o_k >= 0}`` (convex) the clearance pieces are
        ``q_k = -o_k / |grad o_k|`` at the tip (outside means ``max_k q_k >= 0``), on the
        segments where the finger is free; every limit ``g(x) >= 0`` holds on every segment.
        """
        out: list[PathConstraint] = []
        for f in self.fingers:
            free = free_segments(self, segments, f.name)
            if not free:
                continue
            tip = {TIP_X: f.tip[0], TIP_Z: f.tip[1]}
            for ob in self.obstacles:
                pieces = []
                for e in ob.inside:
                    norm = sp.sqrt(sp.diff(e, TIP_X) ** 2 + sp.diff(e, TIP_Z) ** 2)
                    pieces.append(sp.expand((-e / norm).subs(tip, simultaneous=True)))
                name = f"{CLEARANCE_PREFIX} finger {f.name} / {ob.name}"
                out.append(PathConstraint(name, tuple(pieces), free))
        out += [PathConstraint(f"limit {lim.name}", (lim.expr,)) for lim in self.limits]
        return out

    kind = "surfaces"
    """``manipulation.kind`` of the multi-surface model (the default kind)."""

    def transfer_segment(self, label: str) -> bool:
        """The transfer over the obstacle (a lift starts on a surface: clearance 0 there)."""
        return label in ("relocation: reach", "relocation (direct)")

    def point_clearance(self, point: Sequence[float]) -> float:
        """Signed clearance of a point to the obstacles.

        For a convex obstacle ``{o_k >= 0}`` with normalised ``o^_k = o_k / |grad o_k|``, the
        clearance is ``max_k (-o^_k)``: negative inside (minus the penetration depth), the
        Euclidean distance outside in front of a face, and a lower bound of it near corners (a
        conservative value). The clearance to several obstacles is the minimum.
        """
        if not self.obstacles:
            return float("inf")
        X, Z = float(point[0]), float(point[1])
        return float(min(np.max(-fn(X, Z)) for fn in self._obstacle_fns))

    @cached_property
    def _obstacle_grid_fns(self):
        """Per obstacle, the :attr:`_obstacle_pieces` as functions of arrays."""
        return [
            [sp.lambdify((TIP_X, TIP_Z), e, modules="numpy") for e in pieces]
            for pieces in self._obstacle_pieces
        ]

    def clearance_grid(self, X: np.ndarray, Z: np.ndarray) -> np.ndarray:
        """:meth:`point_clearance` at every point of the arrays ``X``, ``Z`` (same shape)."""
        X, Z = np.asarray(X, dtype=float), np.asarray(Z, dtype=float)
        best = np.full(X.shape, np.inf)
        for pieces in self._obstacle_grid_fns:
            ob = np.max([np.broadcast_to(-fn(X, Z), X.shape) for fn in pieces], axis=0)
            best = np.minimum(best, ob)
        return best

    @cached_property
    def _surface_fns(self):
        return {
            s.name: (
                self._lambdify([s.level], (TIP_X, TIP_Z)),
                self._lambdify(list(s.domain), (TIP_X, TIP_Z)) if s.domain else None,
            )
            for s in self.surfaces
        }

    def surface_level(self, surface: str, point: Sequence[float]) -> float:
        return float(self._surface_fns[surface][0](float(point[0]), float(point[1]))[0])

    def domain_margin(self, surface: str, point: Sequence[float]) -> float:
        """``min_k d_{a,k}(p)``: >= 0 when the point lies in the surface's domain."""
        fn = self._surface_fns[surface][1]
        if fn is None:
            return float("inf")
        return float(np.min(fn(float(point[0]), float(point[1]))))

    def surface_line(self, surface: str) -> tuple[float, float] | None:
        """``(m, h)`` of a straight surface, ``Z = h + m X`` on it (a level ``k (Z - h - m X)``
        with constants ``k > 0``, ``m``); None for any other surface (curved, or vertical)."""
        return self._surface_lines[surface]

    @cached_property
    def _surface_lines(self) -> dict[str, tuple[float, float] | None]:
        out: dict[str, tuple[float, float] | None] = {}
        for s in self.surfaces:
            level = sp.sympify(s.level).subs(self.parameters)
            a, b = sp.diff(level, TIP_X), sp.diff(level, TIP_Z)
            straight = not (a.free_symbols or b.free_symbols) and a.is_number and b.is_number
            out[s.name] = (
                (float(-a / b), float(-level.subs({TIP_X: 0, TIP_Z: 0}) / b))
                if straight and b > 0
                else None
            )
        return out

    def surface_z(self, surface: str, X: float) -> float | None:
        """Height of the straight surface's line at ``X`` (:meth:`surface_line`), or None."""
        line = self.surface_line(surface)
        return None if line is None else line[1] + line[0] * float(X)

    def surface_height(self, surface: str) -> float | None:
        """Height ``h`` of a horizontal surface (:meth:`surface_line` with ``m = 0``); None for
        any other surface (a slope)."""
        line = self.surface_line(surface)
        return None if line is None or line[0] != 0 else line[1]

    @cached_property
    def _gradient_fns(self):
        return {
            s.name: self._lambdify(
                [sp.diff(s.level, TIP_X), sp.diff(s.level, TIP_Z)], (TIP_X, TIP_Z)
            )
            for s in self.surfaces
        }

    def level_gradient(self, surface: str, point: Sequence[float]) -> np.ndarray:
        """``grad lambda_a = (d lambda_a / dX, d lambda_a / dZ)`` at ``point``."""
        return self._gradient_fns[surface](float(point[0]), float(point[1]))

    # ------------------------------------------------------------------ legs
    @property
    def has_legs(self) -> bool:
        """The model has legs: segments from the body point to each tip, the body point
        ``(travel, height)`` of the palm roles (the side view's body ``(b, c)``)."""
        return "travel" in self.palm_roles and "height" in self.palm_roles

    def body_point(self, x: np.ndarray) -> np.ndarray:
        """The body point ``(x[travel], x[height])`` where every leg starts."""
        x = np.asarray(x, dtype=float)
        return np.array(
            [
                x[self.state_index(self.palm_roles["travel"])],
                x[self.state_index(self.palm_roles["height"])],
            ]
        )

    @cached_property
    def _obstacle_lines(self) -> list[np.ndarray | None]:
        """Per obstacle, the rows ``(a_k, b_k, c_k)`` of its normalised pieces
        ``o^_k = a_k X + b_k Z + c_k`` when every piece is straight, else None."""
        out: list[np.ndarray | None] = []
        for pieces in self._obstacle_pieces:
            rows = []
            for e in pieces:
                a, b = sp.diff(e, TIP_X), sp.diff(e, TIP_Z)
                if a.free_symbols or b.free_symbols:
                    rows = None
                    break
                c = e.subs({TIP_X: 0, TIP_Z: 0})
                rows.append((float(a), float(b), float(c)))
            out.append(None if rows is None else np.array(rows))
        return out

    def segment_clearances(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Signed clearance of the segments ``start[j] -> end[j]`` (arrays ``(N, 2)``) to each
        obstacle, shape ``(N, obstacles)``: ``min_t max_k (-o^_k(p(t)))``, ``p(t) = start +
        t (end - start)``, ``t in [0, 1]`` (negative: the segment passes through the material,
        minus the deepest penetration). For a straight obstacle ``-o^_k(p(t))`` is affine in
        ``t``, so the maximum over ``k`` is convex and piecewise linear: its minimum lies at
        ``t = 0``, ``t = 1`` or where two pieces cross, and these candidates give it exactly. Any
        other obstacle is sampled at :data:`LEG_SAMPLES` + 1 points."""
        A, B = np.atleast_2d(np.asarray(start, float)), np.atleast_2d(np.asarray(end, float))
        out = np.full((len(A), len(self.obstacles)), np.inf)
        for k, rows in enumerate(self._obstacle_lines):
            if rows is None:
                t = np.linspace(0.0, 1.0, LEG_SAMPLES + 1)
                P = A[:, None, :] + t[None, :, None] * (B - A)[:, None, :]
                pieces = self._obstacle_grid_fns[k]
                vals = np.max(
                    [np.broadcast_to(-fn(P[..., 0], P[..., 1]), P.shape[:2]) for fn in pieces],
                    axis=0,
                )
                out[:, k] = vals.min(axis=1)
                continue
            qa = -(A @ rows[:, :2].T + rows[:, 2])  # (N, K): -o^_k at the start
            qb = -(B @ rows[:, :2].T + rows[:, 2])
            ts = [np.zeros(len(A)), np.ones(len(A))]
            K = rows.shape[0]
            for i in range(K):
                for j in range(i + 1, K):
                    den = (qb[:, i] - qa[:, i]) - (qb[:, j] - qa[:, j])
                    with np.errstate(divide="ignore", invalid="ignore"):
                        t = np.where(den != 0, (qa[:, j] - qa[:, i]) / den, 0.0)
                    ts.append(np.clip(np.nan_to_num(t), 0.0, 1.0))
            vals = [np.max(qa + t[:, None] * (qb - qa), axis=1) for t in ts]
            out[:, k] = np.min(vals, axis=0)
        return out

    def leg_clearances(self, states: np.ndarray, per_obstacle: bool = False) -> np.ndarray:
        """Clearance of every leg (body point to tip) at each state (rows of ``states``) to the
        material: shape ``(N, fingers)``, or ``(N, fingers, obstacles)`` with ``per_obstacle``
        (:meth:`segment_clearances`); ``+inf`` without legs (:attr:`has_legs`) or obstacles. A
        tip standing on a surface has clearance 0 there, so a leg's is at most 0 then."""
        X = np.atleast_2d(np.asarray(states, dtype=float))
        out = np.full((len(X), len(self.fingers), max(len(self.obstacles), 1)), np.inf)
        if self.has_legs and self.obstacles:
            body = np.array([self.body_point(x) for x in X])
            tips = np.array([self.tips(x) for x in X])
            for i in range(len(self.fingers)):
                out[:, i, :] = self.segment_clearances(body, tips[:, i, :])
        return out if per_obstacle else out.min(axis=2)

    def check_extras(self, segments: Sequence[Segment], simulation) -> dict:
        """The legs against the material on every sample of the re-simulation: a leg whose
        clearance (:meth:`leg_clearances`) is below ``-LEG_CHECK_TOLERANCE`` is a violation
        (the first sample of each segment and finger named); ``min_leg_clearance`` the smallest
        value."""
        if not self.has_legs or not self.obstacles:
            return {}
        violations: list[str] = []
        worst = float("inf")
        for i, (seg, (_, ys)) in enumerate(zip(segments, simulation.samples, strict=True)):
            ys = np.asarray(ys, dtype=float)
            if not len(ys):
                continue
            c = self.leg_clearances(ys)
            worst = min(worst, float(c.min()))
            for j, f in enumerate(self.finger_names):
                if c[:, j].min() < -LEG_CHECK_TOLERANCE:
                    violations.append(
                        f"segment {i} ({seg.stratum}, {seg.label}): {LEG_PREFIX} of finger {f} "
                        f"passes through the material (leg clearance {c[:, j].min():.3g})"
                    )
        return {
            "min_leg_clearance": worst if np.isfinite(worst) else None,
            "violations": violations,
        }

    def snap_start(self, x: np.ndarray, tolerance: float = START_SNAP_TOLERANCE) -> np.ndarray:
        """The start state ``x`` with each tip moved onto its surface: the surface whose domain
        holds the tip and whose distance ``|lambda| / |grad lambda|`` is smallest, at most
        ``tolerance``; the tip's own states (those of its ``X, Z`` that are not palm states) move
        by the least-norm Newton steps ``dq = -lambda J^T g / |J^T g|^2`` (``J = d tip / dq``,
        ``g = grad lambda``) until the level is within :data:`SNAP_LEVEL_TOLERANCE`.

        Raises
        ------
        ModelError
            A tip farther than ``tolerance`` from every surface (the distance, the nearest
            surface and the tolerance named).
        """
        y = np.asarray(x, dtype=float).copy()
        for f in self.fingers:
            p = self.tip(y, f.name)
            near = [
                (
                    abs(self.surface_level(a, p))
                    / float(np.linalg.norm(self.level_gradient(a, p))),
                    a,
                )
                for a in self.surface_names
                if self.domain_margin(a, p) >= 0
            ]
            if not near:
                raise ModelError(
                    f"finger {f.name}'s start tip {np.round(p, 6).tolist()} lies over no surface"
                )
            dist, a = min(near)
            if dist > tolerance:
                raise ModelError(
                    f"finger {f.name}'s start tip {np.round(p, 6).tolist()} is {dist:.3g} from the "
                    f"nearest surface {a}, more than START_SNAP_TOLERANCE = {tolerance} (every finger "
                    "starts on a surface; a tip within it is moved onto it)"
                )
            own = [i for i, q in enumerate(self.states) if q in self._own_states(f)]
            J = self._tip_jacobian(f.name)
            for _ in range(SNAP_NEWTON_STEPS):
                p = self.tip(y, f.name)
                level = self.surface_level(a, p)
                if abs(level) <= SNAP_LEVEL_TOLERANCE:
                    break
                r = np.asarray(J(*y), dtype=float).reshape(2, len(self.states))[:, own].T @ (
                    self.level_gradient(a, p)
                )
                y[own] -= level * r / float(r @ r)
        return y

    def _own_states(self, finger: Finger) -> set[sp.Symbol]:
        """The states a finger's tip depends on that are not palm states (its own joints)."""
        used = set().union(*(sp.sympify(e).free_symbols for e in finger.tip))
        return {q for q in self.states if q in used and q not in set(self.palm)}

    def _tip_jacobian(self, finger: str):
        f = self.finger(finger)
        J = sp.Matrix(list(f.tip)).jacobian(sp.Matrix(self.states)).subs(self.parameters)
        return sp.lambdify(list(self.states), J, modules="numpy")

    def parameter(self, name: str) -> float:
        for sym, v in self.parameters.items():
            if str(sym) == name:
                return float(v)
        raise ModelError(f"unknown parameter {name!r}")


__all__ = [
    "CLEARANCE_PREFIX",
    "terrain_from_profile",
    "TIP_X",
    "TIP_Z",
    "Finger",
    "Limit",
    "ManipulationModel",
    "Obstacle",
    "Surface",
]
