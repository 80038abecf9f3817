"""Model A's hooks of the one driver (:class:`SurfaceSteps`): steps 1-6 on multi-surface strata.

The driver (:class:`~stratopt.manipulation.driver.RelocationDriver`) runs the loop and records
every :class:`~stratopt.manipulation.driver.Decision`; these hooks do each step for fingers that
stand on surfaces (the steps, decisions and refusals in full: docs/relocation.md, "The
algorithm"):

1. **Palm**: the palm (role ``travel``) forward as far as the reach limits allow with
   ``reach_margin``, its height (role ``height``) back to ``nominal_leg`` above the lowest
   contact within the length limits; forward-Hall LS (:class:`PalmPlanner`), LARC checked.
2. **Scan**: points every ``scan_spacing`` ahead of each finger, reached by LS on the bottom
   stratified system and run as a gait (lift ``gait_lift``); every segment is guarded. A riser
   touched at ``X_hit`` is probed (slide up to the top ``Z_top``, back off ``edge_margin``,
   lower), a bump is lifted over, a step down or a joint without a riser is probed downward.
   The scan points lie on the estimated line of the surface. Estimates: surface lines (mean
   point, slope from :func:`~stratopt.manipulation.estimate.fit_line` or the sensed normal),
   edges (bracketed by the last valid contact; at a joint, the crossing of the two lines).
3. **Relocation** of finger f onto surface a through ``S_{I-f}``: the target is the first point
   ``edge_margin`` past the estimated edge where every limit holds with margin; LS on the common
   stratum's own fields (required space: their span).
4. **Loop** to step 1 until every finger is on its goal surface (``max_loops``).
5. **Obstacles and collisions**: a motion cutting an obstacle becomes smaller steps (lift to
   ``max(heights) + clearance``, reach, lower); the body is raised or lowered first for a length
   limit; another finger is moved ahead first for a collision limit; the palm for reach.
6. **Stop**: ``"converged"`` at the goal strata, otherwise the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import sympy as sp
from scipy.optimize import brentq

from stratopt.errors import ModelError, NotControllableError
from stratopt.manipulation.contract import display_label, register_steps
from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
    NOT_CONTROLLABLE,
    PENETRATION_TOLERANCE,
    REFUSED,
    ROOT_TOLERANCE,
    RelocationDriver,
    RelocationError,
    RelocationSteps,
    start_stratum,
)
from stratopt.manipulation.kit.motion import (
    contact_event,
    palm_step,
    run_guarded,
    straight_segment,
)
from stratopt.manipulation.kit.sensing import Bracket, fit_contacts, line_crossing
from stratopt.manipulation.model import LIMIT_KINDS
from stratopt.manipulation.palm import PalmPlanner
from stratopt.plan import Segment
from stratopt.planning.gait import GaitExecutor, GaitOptions
from stratopt.planning.ls import Execution, LafferriereSussmann, Word
from stratopt.systems.driftless import numerical_rank
from stratopt.systems.flow import StratumFlow

PROBE_DEPTH = 1e-3
"""Distance ahead of a tip at which the obstacle face is sensed while sliding along it."""
TARGET_STEP = 0.01
"""Resolution of the search for a valid target point on a surface."""
TARGET_SEARCH_LENGTH = 2.0
"""Length of surface searched past the estimated edge for a valid target point."""
CONTACT_NEWTON_STEPS = 4
"""Newton corrections of a landing duration so that the contact level is exactly zero."""
PROBE_MAX_HEIGHT = 10.0
"""Largest height a finger slides up along an obstacle while probing it."""
PROBE_FIRST_HEIGHT = 0.05
"""First bracket of the slide's duration (doubled until the top is passed)."""
PROBE_LABEL = "probe: slide up the obstacle face"
"""Label of the slide up a touched face."""
MAX_PALM_TRAVEL = 10.0
"""Longest palm advance step 1 considers (model units)."""
NILPOTENCY_PROBE = 3
"""Largest step of nilpotency looked for when choosing the LS order on a common stratum."""
ROUTE_LENGTH = 10.0
"""Length of terrain ahead of a finger searched for its goal surface by the up-front checks."""
ROUTE_PROBE = 1e-6
"""Height above a surface point at which the up-front checks test that it is not covered."""
JOINT_TOLERANCE = 1e-6
"""Largest distance of two surfaces' line crossing from both domain bounds for a joint without a
riser (:meth:`SurfaceSteps._kink`)."""
PALM_BISECTIONS = 50
"""Bisections of the largest palm move keeping the limits (step 1)."""
MARGIN_TOLERANCE = 1e-12
"""Tolerance of a margin kept from a limit by the palm moves of step 1."""
HEIGHT_STEP = 0.01
"""Resolution of the body height change searched for a target point (step 5, length limit)."""
MAX_HEIGHT_CHANGE = 0.5
"""Largest body height change searched for a target point."""
ALTERNATION_LIMIT = 3
"""Alternating moves of another finger allowed for one relocation."""
LANDING_SEARCH = 0.05
"""How far below the believed surface a guarded landing goes on before it counts as no contact
(the world may lie lower than the prior: the touch sensor stops the tip at the true surface)."""
BELIEF_TOLERANCE = 1e-9
"""A sensed point this far from the believed terrain moves the belief."""
DOMAIN_EXTENSION = 1e-3
"""How far past a contact sensed beyond a surface's believed end the surface is then believed to
go on (the true end is found by the next touch of its riser)."""
SURFACE_NORMAL_COSINE = float(np.cos(np.radians(60.0)))
"""A touch whose sensed normal has an upward component above this is a touch of a surface (not
of a riser or an obstacle's side)."""
UP = np.array([0.0, 1.0])
"""Orientation of a fitted surface normal (upward in the side view)."""


SURFACE_OPTIONS: dict[str, float | int] = {
    "clearance": 0.05,
    "gait_lift": 0.04,
    "edge_margin": 0.08,
    "reach_margin": 0.05,
    "leg_margin": 0.02,
    "nominal_leg": 0.40,
    "scan_spacing": 0.15,
    "scan_points": 3,
    "max_loops": 4,
    "palm_order": 2,
    "tolerance": 1e-10,
    "max_slope": 0.3,
}
"""Model A's options and their defaults (:class:`~stratopt.manipulation.contract.RelocationOptions`)."""


@dataclass
class SurfaceEstimate:
    """A surface estimated from its contact points: its line ``Z = height + slope (X - at)``
    (the mean point and the line's slope), its spread and its estimated edge."""

    surface: str
    height: float | None
    spread: float | None
    points: int
    edge: float | None = None
    edge_bracket: tuple[float, float] | None = None
    normal: tuple[float, float] | None = None
    """Upward unit normal of the line fitted to the contact points ``(X, Z)`` (total least squares:
    the singular vector of the smallest singular value of the centred points); None below
    two contacts or their minimum baseline
    (:func:`~stratopt.manipulation.kit.sensing.fit_contacts`)."""
    line_residual: float | None = None
    """RMS distance of the contact points to the fitted line."""
    slope: float | None = None
    """``dZ/dX`` of the estimated line: from :attr:`normal` (``-n_X / n_Z``), or with a single
    contact from the normal sensed there (the contact's force direction; the declared level's
    gradient stands in for the sensor, as the declared terrain does for every touch)."""
    at: float | None = None
    """Mean ``X`` of the contact points (the line passes through the mean point)."""

    def z(self, X: float) -> float:
        """Height of the estimated line at ``X``."""
        return float(self.height + self.slope * (X - self.at))


class _WordExecutor:
    """Runs a word of one stratum's own fields (letters = its active inputs) on that stratum."""

    def __init__(self, flow: StratumFlow, stratum: str, inputs: Sequence[int], m: int) -> None:
        self.flow, self.stratum, self.inputs, self.m = flow, stratum, list(inputs), m

    def execute(self, x: np.ndarray, word: Word) -> Execution:
        segs = []
        for letter, t in word:
            if abs(t) == 0:
                continue
            u = np.zeros(self.m)
            u[self.inputs[letter]] = float(np.sign(t))
            seg = Segment(self.stratum, abs(float(t)), tuple(float(v) for v in u), "relocation")
            x = self.flow(x, u, seg.duration)
            segs.append(seg)
        return Execution(segs, x)


@register_steps("surfaces")
class SurfaceSteps(RelocationSteps):
    """The section-5 hooks of a :class:`ManipulationModel` (module docstring) for the driver."""

    def __init__(self, driver: RelocationDriver) -> None:
        super().__init__(driver)
        model = self.model
        self.system = model.system
        self.opt = self.task.options
        self.dir = float(self.task.direction)
        for role in ("travel", "height"):
            if role not in model.palm_roles:
                raise ModelError(
                    f"{model.source or model.name}: manipulation.palm_roles.{role} is required by "
                    f"the relocation hooks"
                )
        self._bottom_cache: dict[str, tuple] = {}
        self._palm_cache: dict[str, PalmPlanner] = {}
        self._ls_cache: dict[str, tuple] = {}
        self._order_cache: dict[tuple[str, ...], int] = {}
        self._tip_rate_cache: dict[tuple[str, str], object] = {}
        # (surface, side) -> (edge X, bracket): side "end" where the surface stops in the travel
        # direction, "start" where it begins
        self.edges: dict[tuple[str, str], tuple[float, tuple[float, float]]] = {}
        # surface -> the surface found beginning at its end edge (step 2's probe): the route
        self.next_surface: dict[str, str] = {}
        self.last_valid: dict[str, float] = {}

    def _run(self, segments: Sequence[Segment]) -> None:
        """Append ``segments`` after checking them as planned (step 5): a motion that would break
        a limit is never written; the run stops with the reason instead."""
        viol = self.drv.violated_limits(self.x, segments) if segments else {}
        if viol:
            labels = sorted({s.label for s in segments})
            raise RelocationError(
                f"the planned motion {labels} would violate the limits "
                f"{ {k: round(v, 6) for k, v in viol.items()} }; stopped before writing it"
            )
        self.drv.run(segments)

    def _record_contact(self, finger: str, surface: str) -> None:
        """Record a contact made by ``finger`` on ``surface``; mark the contact event in the plan
        by a zero-duration segment on the bottom stratum reached (so that the re-simulation checks
        the switch)."""
        touch = self.drv.sensor.touch(finger)
        # the belief is moved to where the tip stands (measured, touching); the sensed point,
        # with the sensor's noise, is the contact the estimates use
        self._believe_surface(surface, self.model.tip(self.x, finger), finger)
        contact_event(self, self.model.check_system.bottom_stratum(self.x), f"contact f{finger}")
        p = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "surface", touch.point, surface)
        self.last_valid[surface] = float(p[0])

    # ================================================================== the belief
    def _believe(self, vertices, message: str, finger: str | None = None, **data) -> None:
        """Replace the believed terrain profile by ``vertices`` (the planner's model, its
        planning system and every planner built on it), with a decision saying why."""
        model = self.model.with_profile(vertices)
        self.model = self.drv.model = model
        self.system = self.drv.system = model.system
        for cache in (self._bottom_cache, self._palm_cache, self._ls_cache, self._tip_rate_cache):
            cache.clear()
        self._decide(2, "belief", message, finger, profile=[list(v) for v in model.profile], **data)

    def _pieces(self) -> list[int]:
        """Profile segment index of each surface, in order (non-vertical segments)."""
        P = self.model.profile
        return [k for k in range(len(P) - 1) if P[k + 1][0] > P[k][0]]

    def _believe_surface(self, surface: str, point, finger: str) -> None:
        """A contact made on ``surface`` with the tip at ``point`` (measured: the tip stands
        there, touching): when the believed line misses it, move the surface's two vertices
        vertically by the offset (the prior's slope kept; a vertex shared at a joint moves the neighbour's
        end with it); a contact past the surface's believed end first extends it
        (:meth:`_extend_surface`)."""
        if self.model.profile is None:
            return
        if self.model.domain_margin(surface, point) < -BELIEF_TOLERANCE:
            self._extend_surface(surface, point, finger)
        z = self.model.surface_z(surface, point[0])
        if z is None or abs(point[1] - z) <= BELIEF_TOLERANCE:
            return
        pieces = self._pieces()
        k = pieces[self.model.surface_names.index(surface)]
        P = [list(v) for v in self.model.profile]
        dz = float(point[1] - z)
        # a vertex shared at a joint moves the neighbour's end too, unless a finger stands on it
        held = set(self._held_surfaces()) - {surface}
        shared = {
            j
            for i, a in zip(pieces, self.model.surface_names, strict=True)
            if a in held
            for j in (i, i + 1)
        }
        moved = [j for j in (k, k + 1) if j not in shared]
        if not moved:
            return
        for j in moved:
            P[j][1] += dz
        self._believe(
            P,
            f"finger {finger} touched surface {surface} at X = {point[0]:.4f}, Z = "
            f"{point[1]:.4f}, {dz:+.4f} from the believed terrain: its vertices {moved} move by "
            f"{dz:+.4f}",
            finger,
            surface=surface,
            dz=dz,
        )

    def _held_surfaces(self) -> list[str]:
        """The surfaces the fingers stand on now (believed terrain; none where it fails)."""
        try:
            return list(self.assignment().values())
        except ModelError:
            return []

    def _surface_of(self, finger: str) -> str:
        """The surface ``finger`` stands on (believed terrain), or a stop naming it."""
        here = self.assignment()
        if finger not in here:
            tip = self.model.tip(self.x, finger)
            raise RelocationError(
                f"finger {finger} stands at X = {tip[0]:.4f}, Z = {tip[1]:.4f}, on no surface of "
                "the believed terrain (the sensed terrain differs from the prior where the "
                "belief update does not reach: a joint without a riser)"
            )
        return here[finger]

    def _extend_surface(self, surface: str, point, finger: str) -> None:
        """A contact on ``surface`` outside its believed domain: the surface goes on at least to
        the contact, so the riser at that end of it moves to :data:`DOMAIN_EXTENSION` past it."""
        k = self._pieces()[self.model.surface_names.index(surface)]
        P = [list(v) for v in self.model.profile]
        end = k + 1 if point[0] > P[k + 1][0] else k
        X = float(point[0]) + (DOMAIN_EXTENSION if end == k + 1 else -DOMAIN_EXTENSION)
        riser = [j for j in (end - 1, end + 1) if 0 <= j < len(P) and P[j][0] == P[end][0]]
        for j in (end, *riser):
            P[j][0] = X
        self._believe(
            P,
            f"finger {finger} stands on surface {surface} at X = {point[0]:.4f}, past its "
            f"believed end: the surface is believed to go on to X = {X:.4f}",
            finger,
            surface=surface,
        )

    def _believe_riser(self, hit, finger: str, top=None) -> None:
        """A riser touched at ``hit`` (its top edge sensed at ``top``, if given): the believed
        riser nearest it (vertical profile segment) moves to ``X = hit_X`` and its upper vertex,
        with the surface beginning there, to ``Z = top_Z``."""
        if self.model.profile is None:
            return
        P = [list(v) for v in self.model.profile]
        risers = [k for k in range(len(P) - 1) if P[k + 1][0] == P[k][0]]
        if not risers:
            return
        k = min(risers, key=lambda j: abs(P[j][0] - hit[0]))
        dx = float(hit[0]) - P[k][0]
        moves: list[str] = []
        if abs(dx) > BELIEF_TOLERANCE:
            P[k][0] = P[k + 1][0] = float(hit[0])
            moves.append(f"X {dx:+.4f}")
        if top is not None:
            j = k if P[k][1] > P[k + 1][1] else k + 1
            dz = float(top[1]) - P[j][1]
            if abs(dz) > BELIEF_TOLERANCE:
                other = j - 1 if j == k else j + 1  # the surface's far vertex
                P[j][1] += dz
                if 0 <= other < len(P) and P[other][0] != P[j][0]:
                    P[other][1] += dz
                moves.append(f"Z {dz:+.4f}")
        if moves:
            self._believe(
                P,
                f"finger {finger} touched a riser at X = {hit[0]:.4f}"
                + (f" (top edge Z = {top[1]:.4f})" if top is not None else "")
                + f": the believed riser moves by {', '.join(moves)}",
                finger,
            )

    # ================================================================== geometry helpers
    def _limit_kind(self, name: str) -> str:
        return next(lim.kind for lim in self.model.limits if lim.name == name)

    def _from(self, y: np.ndarray, make: Callable[[], Segment]) -> Segment:
        """The motion ``make()`` plans from the current state, planned from ``y`` instead."""
        x_keep, self.x = self.x, y
        try:
            return make()
        finally:
            self.x = x_keep

    def _free_stratum(self, finger: str) -> str:
        """The stratum of the current contacts with ``finger`` lifted (the common stratum)."""
        here = self.model.assignment_of(self.model.check_system.bottom_stratum(self.x))
        return self.model.stratum_name({f: a for f, a in here.items() if f != finger})

    def _tip_fields(self, x: np.ndarray, stratum: str, finger: str) -> tuple[np.ndarray, list[int]]:
        """``(2 x k)`` tip rates ``(dp_i/dx) g_j(x)`` of the finger's own inputs j on ``stratum``."""
        key = (stratum, finger)
        f = self.model.finger(finger)
        idx = [self.model.input_index(u) for u in f.inputs]
        if key not in self._tip_rate_cache:
            st = self.system.strata[stratum]
            J = sp.Matrix(list(f.tip)).jacobian(sp.Matrix(self.system.states))
            rates = sp.Matrix.hstack(*[J * st.input_fields[j] for j in idx])
            self._tip_rate_cache[key] = sp.lambdify(
                list(self.system.states), self.system.substituted(rates), modules="numpy"
            )
        return np.asarray(self._tip_rate_cache[key](*x), dtype=float).reshape(2, len(idx)), idx

    def _tip_input(self, stratum: str, finger: str, velocity: Sequence[float]) -> np.ndarray:
        """The input ``u`` moving the free tip of ``finger`` at ``velocity`` in the world on
        ``stratum`` (its own inputs only: ``u_f = J^-1 v``, ``J`` of :meth:`_tip_fields`)."""
        J, idx = self._tip_fields(self.x, stratum, finger)
        u = np.zeros(len(self.system.inputs))
        u[idx] = np.linalg.solve(J, np.asarray(velocity, dtype=float))
        return u

    def _tip_segment(self, stratum: str, finger: str, target, label: str) -> Segment:
        """The straight move of the free tip of ``finger`` to ``target`` at unit speed
        (:func:`~stratopt.manipulation.kit.motion.straight_segment`)."""
        d = np.asarray(target, dtype=float) - self.model.tip(self.x, finger)

        def tip_inputs(f: str, v: np.ndarray) -> dict[int, float]:
            J, idx = self._tip_fields(self.x, stratum, f)
            return dict(zip(idx, np.linalg.solve(J, v), strict=True))

        return straight_segment(stratum, len(self.system.inputs), {finger: d}, tip_inputs, label)

    def _goal_for_tip(self, x: np.ndarray, stratum: str, finger: str, target) -> np.ndarray:
        """State with the finger's tip at ``target`` (its own inputs only; exact for kinematics
        linear in those inputs)."""
        J, idx = self._tip_fields(x, stratum, finger)
        delta = np.linalg.solve(J, np.asarray(target, dtype=float) - self.model.tip(x, finger))
        y = x.copy()
        for a, j in zip(delta, idx, strict=True):
            u = np.zeros(len(self.system.inputs))
            u[j] = np.sign(a)
            y = self.drv.flow(stratum)(y, u, abs(a))
        return y

    # ================================================================== estimates
    def surface_estimates(self) -> dict[str, SurfaceEstimate]:
        """Surface lines from the contact points (:class:`SurfaceEstimate`); edges from the
        obstacle hits and joints; the plane normal from a total-least-squares line through the
        contact points, or with one contact the normal sensed there."""
        out = {}
        for s in self.model.surface_names:
            pts = np.array([c.point for c in self.contacts if c.surface == s]).reshape(-1, 2)
            zs = pts[:, 1]
            edge = self.edges.get((s, "end")) or self.edges.get((s, "start"))
            normal, residual, slope = None, None, None
            fit = fit_contacts(pts, UP, self.drv.sensor.noise)
            if fit is not None:
                residual = fit.residual
                normal = (float(fit.normal[0]), float(fit.normal[1]))
                slope = -normal[0] / normal[1]
            elif len(pts):
                g = self.model.level_gradient(s, pts[-1])
                slope = float(-g[0] / g[1])
            out[s] = SurfaceEstimate(
                s,
                float(np.mean(zs)) if len(zs) else None,
                float(np.ptp(zs)) if len(zs) else None,
                len(zs),
                edge[0] if edge else None,
                edge[1] if edge else None,
                normal,
                residual,
                slope,
                float(np.mean(pts[:, 0])) if len(pts) else None,
            )
        return out

    def _scan_point(self, finger: str, X: float) -> tuple[float, float]:
        """The scan point at ``X`` on the believed line of the finger's surface (else its
        estimated line), through its tip: ``(X, Z_tip + m (X - X_tip))`` (``m`` = 0 on a
        horizontal surface)."""
        tip = self.model.tip(self.x, finger)
        surface = self._surface_of(finger)
        line = self.model.surface_line(surface)  # the believed terrain: the gait stays on it
        m = line[0] if line is not None else (self.surface_estimates()[surface].slope or 0.0)
        return float(X), float(tip[1] + m * (X - tip[0]))

    # ================================================================== step 1
    def _palm_planner(self, stratum: str) -> PalmPlanner:
        if stratum not in self._palm_cache:
            self._palm_cache[stratum] = PalmPlanner(
                self.system, stratum, self.model.palm, self.opt.palm_order
            )
        return self._palm_cache[stratum]

    def _palm_line(
        self, role: str, t: float, x: np.ndarray | None = None, stratum: str | None = None
    ) -> np.ndarray:
        """State after moving the palm variable of ``role`` by ``t`` from ``x`` (default: the
        current state) with the tips in contact on ``stratum`` (default: every tip) fixed."""
        x = self.x if x is None else x
        stratum = stratum or self.model.check_system.bottom_stratum(x)
        var = self.model.palm_roles[role]
        st = self.system.strata[stratum]
        i = self.model.state_index(var)
        j = next(j for j in st.active_inputs() if st.input_fields[j][i] != 0)
        rate = float(self.system.substituted(st.input_fields[j][i]))
        u = np.zeros(len(self.system.inputs))
        u[j] = np.sign(t / rate)
        return self.drv.flow(stratum)(x, u, abs(t / rate))

    def _max_palm_move(
        self, role: str, sign: float, limit: float, kinds: Sequence[str], margin: float
    ) -> float:
        """Largest ``t`` in ``[0, limit]`` (palm ``role`` moved by ``sign t``) keeping the limits of
        ``kinds`` at least at ``margin``, or, for a limit already below ``margin`` (a target
        placed with the smaller ``leg_margin``), at least at its present value (bisection)."""
        base = self.model.limit_values(self.x)

        def ok(t: float) -> bool:
            vals = self.model.limit_values(self._palm_line(role, sign * t))
            return all(
                v >= min(margin, base[k]) - MARGIN_TOLERANCE
                for k, v in vals.items()
                if self._limit_kind(k) in kinds
            )

        if ok(limit):
            return limit
        return Bracket(0.0, limit).narrow(ok, iterations=PALM_BISECTIONS).lo

    def palm_move(self, palm_goal: np.ndarray, reason: str, step: int = 1) -> bool:
        """The palm to ``palm_goal`` on the current bottom stratum
        (:func:`~stratopt.manipulation.kit.motion.palm_step`)."""
        stratum = self.model.check_system.bottom_stratum(self.x)

        def describe(res, p0) -> tuple[str, dict]:
            return (
                f"{reason}: palm {np.round(p0, 4).tolist()} -> {np.round(palm_goal, 4).tolist()} "
                f"on {display_label(stratum)} ({res.message}; LARC ranks {res.ranks})",
                {"forward_coordinates": res.forward_coordinates, "elements": res.elements},
            )

        planner = self._palm_planner(stratum)
        return palm_step(self, planner, palm_goal, step, self.opt.tolerance, describe)[0]

    def step1(self) -> bool:
        """Palm forward as far as the reach limits allow; height back to nominal."""
        travel = self._max_palm_move(
            "travel", self.dir, MAX_PALM_TRAVEL, ("reach",), self.opt.reach_margin
        )
        tips = self.model.tips(self.x)
        planner = self._palm_planner(self.model.check_system.bottom_stratum(self.x))
        goal = self.x[planner.palm_indices].copy()
        ti = self.model.palm.index(self.model.palm_roles["travel"])
        hi = self.model.palm.index(self.model.palm_roles["height"])
        goal[ti] += self.dir * travel
        c_nominal = float(np.min(tips[:, 1])) + self.opt.nominal_leg
        dc = c_nominal - goal[hi]
        if dc != 0:
            # keep room for a gait lift of every finger
            allowed = self._max_palm_move(
                "height",
                np.sign(dc),
                abs(dc),
                ("length",),
                self.opt.leg_margin + self.opt.gait_lift,
            )
            goal[hi] += np.sign(dc) * allowed
        return self.palm_move(goal, "advance the palm (trailing reach limit) and nominal height")

    # ================================================================== step 2
    def _bottom(self, bottom: str):
        if bottom not in self._bottom_cache:
            # with a slope in the terrain, a free tip moved along its own surface changes its
            # distance to the slope's line: the generators relative to the bottom's contacts
            relative = any(self._sloped(s) for s in self.model.surface_names)
            dsys, gens = self.system.bottom_system(bottom, relative)
            ex = GaitExecutor(self.system, bottom, gens, GaitOptions(self.opt.gait_lift, 0.1, ()))
            self._bottom_cache[bottom] = (dsys, gens, ex, {})
        return self._bottom_cache[bottom]

    def _gait_planner(self, bottom: str, finger: str) -> LafferriereSussmann:
        dsys, gens, _, lss = self._bottom(bottom)
        if finger not in lss:
            # the bottom stratum's fields and every finger's own fields (from the strata where it
            # is free): moving one finger then needs only its own field, lifted by the gait
            own = {self.model.input_index(u) for fg in self.model.fingers for u in fg.inputs}
            keep = [
                i
                for i, g in enumerate(gens)
                if any(r.stratum == bottom or r.input_index in own for r in g.realisations)
            ]
            x = self.x
            space = self.system.tangent_space(bottom, x)
            vals = dsys.evaluate_fields(x, 1, keep)
            elements = (
                [str(i + 1) for i in keep] if numerical_rank(vals) >= space.shape[1] else None
            )
            lss[finger] = LafferriereSussmann(
                dsys,
                1,
                elements=elements,
                required_space=lambda y, b=bottom: self.system.tangent_space(b, y),
                # the generators are linearly dependent (w2 = S1:u_b - S12:u_b); the kernel
                # reduction would trade the finger's own field for a body swing
                reduce_kernel=False,
            )
        return lss[finger]

    def _sloped(self, surface: str) -> bool:
        line = self.model.surface_line(surface)
        return line is not None and line[0] != 0

    def _gait_spans(self, bottom: str) -> bool:
        """The bottom stratified system's generators span the bottom stratum's tangent space:
        not where a finger stands on a slope (its tip's inputs move it along X and Z, and
        neither alone keeps the level of a sloped contact, so the tip has no moving-on field)."""
        return not any(self._sloped(a) for a in self.model.assignment_of(bottom).values())

    def _lift_reach(self, stratum: str, finger: str, X: float, z: float, label: str) -> str | None:
        """Lift the free tip of ``finger`` to height ``z`` and move it to ``(X, z)``, each move
        guarded (:meth:`RelocationDriver.guard`) and run: the touching finger, or None."""
        tip = self.model.tip(self.x, finger)
        for target, what in (((tip[0], z), "lift"), ((X, z), "reach")):
            seg = self._tip_segment(stratum, finger, target, f"{label}: {what}")
            hit = run_guarded(self, [seg])
            if hit is not None:
                return hit
        return None

    def gait(self, finger: str, X_target: float) -> str | None:
        """Move ``finger`` on its own surface to ``X_target`` (LS on the bottom stratified system,
        gait with lift/lower). Returns the obstacle-touching finger if a guarded segment stopped.

        Where the bottom system's generators do not span the bottom's tangent space (a finger on
        a slope: no single input keeps a sloped contact's level, so its tip has no moving-on
        field; :meth:`_gait_spans`), the step is lift ``gait_lift`` above the higher end, reach
        and lower (:meth:`_lift_reach`, :meth:`_land`) on the finger's own fields."""
        bottom = self.model.check_system.bottom_stratum(self.x)
        surface = self.model.assignment_of(bottom)[finger]
        free = self._free_stratum(finger)
        point = self._scan_point(finger, X_target)
        if not self._gait_spans(bottom):
            z = max(float(self.model.tip(self.x, finger)[1]), point[1]) + self.opt.gait_lift
            hit = self._lift_reach(free, finger, point[0], z, "scan")
            if hit is None:
                self._land(free, finger, surface, "scan: lower")
            return hit
        goal = self._goal_for_tip(self.x, free, finger, point)
        ls = self._gait_planner(bottom, finger)
        _, _, ex, _ = self._bottom(bottom)
        res = ls.solve(self.x, goal, ex, self.opt.tolerance, 4)
        if not res.success:
            raise RelocationError(f"step 2: gait of finger {finger} failed: {res.message}")
        viol = self.drv.violated_limits(self.x, res.segments)
        if viol:
            raise RelocationError(f"step 2: gait of finger {finger} violates limits {viol}")
        hit = run_guarded(self, res.segments)
        if hit is not None:
            return hit
        self._record_contact(finger, surface)
        return None

    def _slide_up(self, stratum: str, finger: str) -> Segment:
        """The slide of the free ``finger`` up the touched face (tip velocity ``(0, 1)``) to the
        height where the point :data:`PROBE_DEPTH` ahead is free (:meth:`_slide`)."""
        return self._slide(
            stratum,
            finger,
            UP,
            lambda p: self.drv.sensor.clearance_at((p[0] + self.dir * PROBE_DEPTH, p[1])),
            PROBE_LABEL,
        )

    def _slide(self, stratum: str, finger: str, velocity, sensed, label: str) -> Segment:
        """The move of the free tip at unit ``velocity`` until ``sensed(tip)`` (negative at the
        start) turns 0: the first bracket :data:`PROBE_FIRST_HEIGHT` doubled up to
        :data:`PROBE_MAX_HEIGHT`, then Brent's method."""
        u = self._tip_input(stratum, finger, velocity)
        flow = self.drv.flow(stratum)
        x0 = self.x.copy()

        def ahead(t: float) -> float:
            return sensed(self.model.tip(flow(x0, u, t), finger))

        t_hi = PROBE_FIRST_HEIGHT
        while ahead(t_hi) < 0 and t_hi < PROBE_MAX_HEIGHT:
            t_hi *= 2
        if ahead(t_hi) < 0:
            raise RelocationError(
                f"finger {finger}: the obstacle at X = {self.model.tip(x0, finger)[0]:.4f} "
                f"extends more than {PROBE_MAX_HEIGHT} (a wall): not supported"
            )
        t_top = brentq(ahead, 0.0, t_hi, xtol=ROOT_TOLERANCE)
        return Segment(stratum, float(t_top), tuple(float(v) for v in u), label)

    def _raise_free(
        self,
        stratum: str,
        finger: str,
        viol: dict[str, float],
        motion: Callable[[], Segment] | None = None,
        what: str = "sliding up the obstacle face",
    ) -> bool:
        """Step 5 while probing: the probe ``motion`` (default: the slide up the face) breaks the
        length limits ``viol``; raise the body on ``stratum`` (tip kept) by the largest shortfall
        plus ``leg_margin`` (or half, or none) if every limit then holds (:meth:`_move_height`)."""
        motion = motion or (lambda: self._slide_up(stratum, finger))
        if {self._limit_kind(k) for k in viol} != {"length"}:
            return False
        shortfall = max(-v for v in viol.values())
        extras = (self.opt.leg_margin, self.opt.leg_margin / 2, LIMIT_TOLERANCE)

        return self._move_height(
            finger,
            [shortfall + e for e in extras],
            lambda y: not self.drv.violated_limits(y, [self._from(y, motion)]),
            lambda dc: (
                f"finger {finger}: {what} violates {sorted(viol)}: raise the body by {dc:.4f} "
                "first",
                {"raise_by": dc},
            ),
            "probe: raise the body",
            free=stratum,
        )

    def _probe_obstacle(self, finger: str, surface: str) -> None:
        """Slide up along the touched face until the point ahead is free; back off; lower."""
        stratum = self.segments[-1].stratum
        hit = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "obstacle_hit", hit)
        slide = self._slide_up(stratum, finger)
        viol = self.drv.violated_limits(self.x, [slide])
        if viol:
            if not self._raise_free(stratum, finger, viol):
                self._decide(
                    2,
                    "probe_deferred",
                    f"finger {finger} touched an obstacle face at X = {hit[0]:.4f}, Z = "
                    f"{hit[1]:.4f}, but sliding up to its top breaks {sorted(viol)} at every body "
                    "height the other fingers allow now: back off and probe it again in a later "
                    "loop (step 4)",
                    finger,
                )
                self._back_off(stratum, finger, surface, hit, "probe: back off from the face")
                return
            slide = self._slide_up(stratum, finger)
        self._run([slide])
        top = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "obstacle_top", top)
        self._believe_riser(hit, finger, top)
        beyond = (top[0] + self.dir * PROBE_DEPTH, top[1])
        top_surface = next(
            (
                s
                for s in self.model.surface_names
                if self.model.domain_margin(s, beyond) >= 0
                and abs(self.model.surface_level(s, beyond)) < 1e-6
            ),
            None,
        )
        if top_surface is None and self.model.domain_margin(surface, beyond) >= 0:
            self._cross_obstacle(stratum, finger, surface, hit, top)
            return
        bracket = (self.last_valid.get(surface, float(hit[0])), float(hit[0]))
        self.edges[(surface, "end")] = (float(hit[0]), bracket)
        if top_surface is not None:
            self.edges[(top_surface, "start")] = (float(hit[0]), bracket)
            self.next_surface[surface] = top_surface
            self.drv.record_contact(finger, "surface", top, top_surface)
        self._decide(
            2,
            "obstacle_found",
            f"finger {finger} touched an obstacle face at X = {hit[0]:.4f}, Z = {hit[1]:.4f}; slid "
            f"up to its top edge at Z = {top[1]:.4f}"
            + (f" (surface {top_surface} begins there)" if top_surface else "")
            + f"; the edge of surface {surface} lies in [{bracket[0]:.4f}, {bracket[1]:.4f}]",
            finger,
            edge=float(hit[0]),
            top=float(top[1]),
            top_surface=top_surface,
        )
        self._back_off(stratum, finger, surface, top, "probe: back off from the edge")

    def _cross_obstacle(self, stratum: str, finger: str, surface: str, hit, top) -> None:
        """Step 5 for a bump (a touched obstacle whose top is not a surface; ``surface`` goes on):
        lift the tip ``gait_lift`` over the top (:meth:`_raise_free` if needed), move on until
        the point ``gait_lift +`` :data:`PROBE_DEPTH` below it is free (Brent), ``edge_margin``
        further, and lower onto ``surface``. Raises when no body height allows the lift."""
        z = float(top[1]) + self.opt.gait_lift
        label = "probe: lift over the obstacle"
        over_top = (float(top[0]) + self.dir * PROBE_DEPTH, z)
        lift = lambda: self._tip_segment(stratum, finger, over_top, label)  # noqa: E731
        viol = self.drv.violated_limits(self.x, [lift()])
        if viol and not self._raise_free(stratum, finger, viol, lift, "lifting over the obstacle"):
            raise RelocationError(
                f"finger {finger}: the obstacle on surface {surface} at X = {hit[0]:.4f} (top "
                f"Z = {top[1]:.4f}) cannot be lifted over: the lift breaks {sorted(viol)} at every "
                "body height the other fingers allow"
            )
        self._run([lift()])
        depth = self.opt.gait_lift + PROBE_DEPTH
        over = self._slide(
            stratum,
            finger,
            (self.dir, 0.0),
            lambda p: self.drv.sensor.clearance_at((p[0], p[1] - depth)),
            "probe: move over the obstacle",
        )
        if self.drv.guard(self.x, over)[1] is not None:
            raise RelocationError(f"finger {finger} touched the obstacle moving over it")
        self._run([over])
        far = self.model.tip(self.x, finger)
        self._decide(
            5,
            "obstacle_crossed",
            f"finger {finger}: the obstacle touched at X = {hit[0]:.4f} has its top at Z = "
            f"{top[1]:.4f}, which is not a surface, and surface {surface} goes on past it (an "
            f"obstacle, not an edge): lifted over it, its far side at X = {far[0]:.4f}; lowered "
            f"onto surface {surface} {self.opt.edge_margin} past it",
            finger,
            obstacle=[float(hit[0]), float(far[0]), float(top[1])],
        )
        self._back_off(stratum, finger, surface, far, "probe: past the obstacle", side=1.0)

    def _back_off(
        self, stratum: str, finger: str, surface: str, point, label: str, side: float = -1.0
    ) -> None:
        """Move the free tip ``edge_margin`` from ``point`` (against the travel direction with
        ``side = -1``, along it with ``+1``; at its height) and lower it onto ``surface``."""
        back = self._goal_for_tip(
            self.x, stratum, finger, (point[0] + side * self.dir * self.opt.edge_margin, point[1])
        )
        self._ls_move(stratum, back, label)
        self._land(stratum, finger, surface, "probe: lower back onto the surface")

    def _drops_at(self, finger: str, surface: str, X: float) -> bool:
        """True when the scan point at ``X`` (:meth:`_scan_point`) leaves ``surface``'s domain
        and either is in the air (no material: not a riser up, which the gait touches; the
        lowering would find no contact) or lies past a joint without a riser (:meth:`_kink`)
        with the surface that holds ``X`` (the declared terrain stands in for the touch sensor,
        as for every landing): the step down or joint is probed (:meth:`_probe_down`)."""
        p = self._scan_point(finger, X)
        if self.model.domain_margin(surface, p) >= 0:
            return False
        return self.model.point_clearance(p) > 0 or self._kink_ahead(surface, X) is not None

    def _kink_ahead(self, surface: str, X: float) -> str | None:
        """The surface whose domain holds ``X`` and which meets ``surface`` without a riser."""
        return next(
            (
                b
                for b in self.model.surface_names
                if b != surface
                and (z := self.model.surface_z(b, X)) is not None
                and self.model.domain_margin(b, (X, z)) >= 0
                and self._kink(surface, b)
            ),
            None,
        )

    def _surface_below(self, finger: str) -> str | None:
        """The surface first met lowering the tip of ``finger`` vertically: the smallest positive
        level among the surfaces whose domain holds the tip."""
        p = self.model.tip(self.x, finger)
        below = [
            (self.model.surface_level(s, p), s)
            for s in self.model.surface_names
            if self.model.domain_margin(s, p) >= 0 and self.model.surface_level(s, p) > 0
        ]
        return min(below)[1] if below else None

    def _probe_down(self, finger: str, surface: str, X: float) -> None:
        """Step 2 at a step down or a joint without a riser (:meth:`_drops_at`): lift
        ``gait_lift`` (at a joint, ``+ max_slope |X - X_tip|``: no slope on the route is
        steeper), reach ``X``, lower onto the surface below (the body height moved first for a
        length limit); at a joint the edge is where the two estimated lines cross
        (:meth:`_joint`) and the finger stays there; at a step down lift, move back (guarded) to
        the riser (the edge), stand ``edge_margin`` past it on the lower surface."""
        stratum = self._free_stratum(finger)
        tip = self.model.tip(self.x, finger)
        kink = self._kink_ahead(surface, X) is not None
        z_lift = float(tip[1]) + self.opt.gait_lift
        if kink:
            z_lift += self.opt.max_slope * abs(X - float(tip[0]))
        if not self._raise_for(finger, z_lift):  # the lift would shorten the leg past its limit
            raise RelocationError(
                f"finger {finger} cannot lift to Z = {z_lift:.4f} to reach past X = {X:.4f}: the "
                "length limits hold at no body height the other fingers allow"
            )
        if self._lift_reach(stratum, finger, X, z_lift, "probe") is not None:
            raise RelocationError(f"finger {finger} touched an obstacle reaching past the edge")
        lower = self._surface_below(finger)
        if lower is None:
            raise RelocationError(
                f"not supported: no surface below X = {X:.4f} past the end of surface {surface} "
                "(a gap)",
                REFUSED,
            )
        label = "probe: lower onto the surface below"

        def short(y: np.ndarray) -> dict[str, float]:
            seg = self._from(y, lambda: self._landing(stratum, finger, lower, label))
            return self._short_limits(self.drv.samples(y, [seg])[-1][1], self.opt.leg_margin)

        viol = short(self.x)
        if viol:
            need = max(self.opt.leg_margin - v for v in viol.values())
            if not self._move_height(
                finger,
                [-need, need],
                lambda y: not short(y),
                lambda dc: (
                    f"finger {finger}: lowering onto the surface below X = {X:.4f} violates "
                    f"{sorted(viol)}: {'raise' if dc > 0 else 'lower'} the body by {abs(dc):.4f} "
                    "first",
                    {"height_change": dc},
                ),
                "probe: move the body height",
                free=stratum,
            ):
                raise RelocationError(
                    f"finger {finger} cannot reach down past the end of surface {surface} at "
                    f"X = {X:.4f}: lowering it breaks {sorted(viol)} at every body height the "
                    "other fingers allow"
                )
        self._land(stratum, finger, lower, label)
        if kink:
            self._joint(finger, surface, lower, X)
            return
        low = self.model.tip(self.x, finger)
        up = (low[0], low[1] + self.opt.gait_lift)
        self._run([self._tip_segment(stratum, finger, up, "probe: lift")])
        seg = self._tip_segment(
            stratum, finger, (self.last_valid[surface], up[1]), "probe: back to the riser"
        )
        short, hit = self.drv.guard(self.x, seg)
        if hit is None:
            raise RelocationError(f"finger {finger}: no riser found behind X = {X:.4f}")
        self._run([short])
        touch = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "obstacle_hit", touch)
        self._believe_riser(touch, finger)
        bracket = (self.last_valid[surface], float(X))
        self.edges[(surface, "end")] = self.edges[(lower, "start")] = (float(touch[0]), bracket)
        self.next_surface[surface] = lower
        z_a, z_b = float(tip[1]), float(low[1])
        self._decide(
            2,
            "step_down_found",
            f"finger {finger}: no contact at X = {X:.4f} at the height of surface {surface} "
            f"(Z = {z_a:.4f}): lowered onto surface {lower} at Z = {z_b:.4f} (a step down of "
            f"{z_a - z_b:.4f}); moved back, touched the riser at X = {touch[0]:.4f} (the edge of "
            f"surface {surface}); the finger stays on surface {lower} past the riser",
            finger,
            edge=float(touch[0]),
            drop=z_a - z_b,
            lower_surface=lower,
        )
        self._back_off(stratum, finger, lower, touch, "probe: past the riser", side=1.0)

    def _joint(self, finger: str, surface: str, lower: str, X: float) -> None:
        """The joint of ``surface`` and the next surface ``lower`` (no riser), where ``finger``
        has just landed at ``X``: the edge of both is the crossing of their estimated lines
        ``Z = h_a + m_a (X - X_a) = h_b + m_b (X - X_b)``, bracketed by the last valid contact
        on ``surface`` and ``X``."""
        est = self.surface_estimates()
        a, b = est[surface], est[lower]
        # the lines Z = h + m (X - at) as (-m, 1) . (X, Z) = h - m at
        edge = float(
            line_crossing(
                (-a.slope, 1.0),
                a.height - a.slope * a.at,
                (-b.slope, 1.0),
                b.height - b.slope * b.at,
            )[0]
        )
        bracket = (self.last_valid[surface], float(X))
        self.edges[(surface, "end")] = self.edges[(lower, "start")] = (float(edge), bracket)
        self.next_surface[surface] = lower
        self._decide(
            2,
            "joint_found",
            f"finger {finger}: surface {surface} (slope {a.slope:+.4f}) ends at X = {X:.4f}: "
            f"lowered onto surface {lower} (slope {b.slope:+.4f}); the estimated lines cross at "
            f"X = {edge:.4f} (the edge, no riser); the finger stays on surface {lower}",
            finger,
            edge=float(edge),
            lower_surface=lower,
        )

    def step2(self, goal: dict[str, str]) -> None:
        """Scan every finger on its own surface (leading finger first)."""
        order = sorted(
            self.model.finger_names, key=lambda f: -self.dir * self.model.tip(self.x, f)[0]
        )
        for finger in order:
            surface = self._surface_of(finger)
            visited = []
            for _ in range(self.opt.scan_points):
                X = self.model.tip(self.x, finger)[0] + self.dir * self.opt.scan_spacing
                reason = self._scan_blocked(finger, surface, X)
                if reason:
                    self._decide(
                        2, "scan_stop", f"finger {finger}: scan point X = {X:.4f} {reason}", finger
                    )
                    break
                if self._drops_at(finger, surface, X):
                    self._probe_down(finger, surface, X)
                    break
                hit = self.gait(finger, X)
                if hit is not None:
                    self._probe_obstacle(finger, surface)
                    break
                visited.append(round(float(X), 6))
            if visited:
                self._decide(
                    2,
                    "scan",
                    f"finger {finger} scanned surface {surface} at X = {visited}",
                    finger,
                    points=visited,
                )
        if goal:
            est = self.surface_estimates()
            self._decide(
                2,
                "estimate",
                "; ".join(
                    f"surface {s}: height {e.height:.6f} from {e.points} contact(s)"
                    + (f", edge at X = {e.edge:.6f}" if e.edge is not None else "")
                    for s, e in est.items()
                    if e.height is not None
                ),
            )

    def _reachable(self, finger: str, X: float) -> float:
        """The point nearest ``X`` between the finger's tip and ``X`` that its own surface's
        gait may reach (:meth:`_scan_blocked` is None; bisection to :data:`TARGET_STEP`)."""
        surface = self._surface_of(finger)
        if self._scan_blocked(finger, surface, X) is None:
            return X
        lo = float(self.model.tip(self.x, finger)[0])
        return (
            Bracket(lo, X)
            .narrow(
                lambda mid: self._scan_blocked(finger, surface, mid) is None, width=TARGET_STEP / 2
            )
            .lo
        )

    def _scan_blocked(self, finger: str, surface: str, X: float) -> str | None:
        edge = self.edges.get((surface, "end"))
        if edge is not None and self.dir * (X - edge[0]) > -self.opt.edge_margin:
            return f"is beyond the estimated edge of surface {surface} (X = {edge[0]:.4f})"
        free = self._free_stratum(finger)
        y = self._goal_for_tip(self.x, free, finger, self._scan_point(finger, X))
        # a limit the scan move leaves as it is (another finger's reach) does not block it
        base = self.model.limit_values(self.x)
        bad = {
            k: v
            for k, v in self.model.limit_values(y).items()
            if v < self.opt.reach_margin - LIMIT_TOLERANCE
            and v < base[k] - LIMIT_TOLERANCE
            and self._limit_kind(k) in ("reach", "collision")
        }
        if bad:
            return f"is outside the reach or collision limits {sorted(bad)}"
        return None

    # ================================================================== steps 3 and 5
    def _ls_move(self, stratum: str, goal: np.ndarray, label: str, commit: bool = True):
        """LS on a stratum's own fields from the current state to ``goal``; returns segments."""
        if stratum not in self._ls_cache:
            dsys = self.system.stratum_system(stratum)
            active = self.system.strata[stratum].active_inputs()

            def span(y, d=dsys):
                vals = d.evaluate_fields(y, 1, list(range(d.m)))
                u, _, _ = np.linalg.svd(vals, full_matrices=False)
                return u[:, : numerical_rank(vals)]

            # nilpotency on a separate copy: DriftlessSystem.hall_basis returns its cached basis of
            # higher order, which a lower-order LS on the same object cannot index
            # the dynamics of S_I^A depend on the fingers I alone (no slip), so does the order
            fingers = tuple(sorted(self.model.assignment_of(stratum)))
            if fingers not in self._order_cache:
                nil = self.system.stratum_system(stratum).nilpotency_step(NILPOTENCY_PROBE)
                self._order_cache[fingers] = nil or 2
            order = self._order_cache[fingers]
            ls = LafferriereSussmann(dsys, order, required_space=span)
            ex = _WordExecutor(self.drv.flow(stratum), stratum, active, len(self.system.inputs))
            self._ls_cache[stratum] = (ls, ex)
        ls, ex = self._ls_cache[stratum]
        res = ls.solve(self.x, goal, ex, self.opt.tolerance, 6)
        if not res.success:
            raise RelocationError(f"LS on {display_label(stratum)} failed: {res.message}")
        segs = [Segment(s.stratum, s.duration, s.u, label) for s in res.segments]
        if commit:
            self._run(segs)
        return segs

    def _landing(self, stratum: str, finger: str, surface: str, label: str) -> Segment:
        """The vertical lowering of the free ``finger`` onto ``surface`` (contact level exactly
        0: Newton on the duration, ``t += lambda / (d lambda / dZ)``: the level falls at the rate
        ``d lambda / dZ`` along the unit downward tip velocity, 1 on a horizontal surface and
        ``1 / sqrt(1 + m^2)`` on a slope ``m``)."""
        u = self._tip_input(stratum, finger, -UP)
        p = self.model.tip(self.x, finger)
        level = self.model.surface_level(surface, p)
        if level < 0:
            raise RelocationError(f"finger {finger} is below surface {surface} before landing")
        t = level / self.model.level_gradient(surface, p)[1]
        flow = self.drv.flow(stratum)
        for _ in range(CONTACT_NEWTON_STEPS):
            p = self.model.tip(flow(self.x, u, t), finger)
            t += self.model.surface_level(surface, p) / self.model.level_gradient(surface, p)[1]
        return Segment(stratum, float(t), tuple(float(v) for v in u), label)

    def _land(self, stratum: str, finger: str, surface: str, label: str) -> None:
        """Lower the finger onto ``surface`` (:meth:`_landing`), guarded; record the contact."""
        seg = self._landing(stratum, finger, surface, label)
        # guarded: the touch sensor stops the tip at the true surface when it is higher than
        # believed; when the tip reaches the believed surface untouched, it goes on down (guarded)
        # at most LANDING_SEARCH
        short, hit = self.drv.guard(self.x, seg)
        if hit is not None and hit != finger:
            raise RelocationError(f"finger {hit} touched the terrain while {finger} was landing")
        self._run([short])
        if hit is None and not self.drv.sensor.touching(finger, LIMIT_TOLERANCE):
            search = Segment(stratum, LANDING_SEARCH, seg.u, label + " (searching)")
            deeper, hit = self.drv.guard(self.x, search)
            if hit != finger:
                raise RelocationError(
                    f"finger {finger} found no contact within {LANDING_SEARCH} below the "
                    f"believed surface {surface} (LANDING_SEARCH)"
                )
            self._run([deeper])
        touch = self.drv.sensor.touch(finger)
        if float(touch.normal[1]) < SURFACE_NORMAL_COSINE:
            raise RelocationError(f"finger {finger} hit an obstacle while landing on {surface}")
        self._believe_surface(surface, self.model.tip(self.x, finger), finger)  # the tip touches
        if self.model.domain_margin(surface, self.model.tip(self.x, finger)) < 0:
            raise RelocationError(f"finger {finger} landed outside the domain of surface {surface}")
        self._record_contact(finger, surface)

    def _target_point(self, finger: str, surface: str, common: str, x: np.ndarray | None = None):
        """First point of ``surface`` (past its estimated start edge, ``edge_margin`` before its
        estimated end edge if known) where every limit holds with margin, from state ``x``
        (default: the current state).

        Returns ``(X, Z, None)`` or ``(None, None, failing_kinds)``.
        """
        x = self.x if x is None else x
        est = self.surface_estimates()[surface]
        start = self.edges.get((surface, "start"))
        if start is None or est.height is None:
            return None, None, {"unknown": "surface not estimated yet"}
        end = self.edges.get((surface, "end"))
        X = start[0] + self.dir * self.opt.edge_margin
        failing: dict[str, float] = {}
        previous: dict[str, float] = {}
        for _ in range(int(TARGET_SEARCH_LENGTH / TARGET_STEP)):
            if end is not None and self.dir * (X - end[0]) > -self.opt.edge_margin:
                break
            Z = est.z(X)
            y = self._goal_for_tip(x, common, finger, (X, Z))
            vals = self.model.limit_values(y)
            bad = {k: v for k, v in vals.items() if v < self.opt.leg_margin - 1e-12}
            if not bad:
                return X, Z, None
            if not failing:
                failing = bad
            if (
                all(self._limit_kind(k) == "reach" for k in bad)
                and set(bad) == set(previous)
                and all(bad[k] < previous[k] for k in bad)
            ):
                # only reach limits fail and they get worse further on: out of reach
                failing = bad
                break
            previous = bad
            X += self.dir * TARGET_STEP
        return None, None, failing

    def _move_height(
        self,
        finger: str,
        changes: Sequence[float],
        accept: Callable[[np.ndarray], bool],
        explain: Callable[[float], tuple[str, dict]],
        reason: str,
        free: str | None = None,
    ) -> bool:
        """Step 5, move another part first: the body height (palm role ``height``) changed by the
        first ``dc`` of ``changes`` whose end state ``y`` passes ``accept(y)``: by the palm planner
        (every finger in contact), or with ``free`` by LS on that stratum keeping the tip of
        ``finger`` and every limit. ``explain(dc)``: the decision's message and data; False when
        no change is accepted."""
        tip = self.model.tip(self.x, finger)
        for dc in changes:
            if free is None:
                y, motion = self._palm_line("height", dc), None
            else:
                y = self._palm_line("height", dc, self.x, free)
                motion = self._ls_move(
                    free, self._goal_for_tip(y, free, finger, tip), reason, False
                )
                if self.drv.violated_limits(self.x, motion):
                    continue
                y = self.drv.samples(self.x, motion)[-1][1] if motion else self.x
            if not accept(y):
                continue
            message, data = explain(dc)
            self._decide(5, "move_other_part_first", message, finger, **data)
            if motion is not None:
                self._run(motion)
                return True
            planner = self._palm_planner(self.model.check_system.bottom_stratum(self.x))
            goal = self.x[planner.palm_indices].copy()
            goal[self.model.palm.index(self.model.palm_roles["height"])] += dc
            return self.palm_move(goal, reason, step=5)
        return False

    def _short_limits(self, y: np.ndarray, margin: float, kinds=("length",)) -> dict[str, float]:
        """The limits of ``kinds`` below ``margin`` at state ``y``."""
        return {
            k: v
            for k, v in self.model.limit_values(y).items()
            if self._limit_kind(k) in kinds and v < margin - LIMIT_TOLERANCE
        }

    def _raise_for(self, finger: str, z_over: float) -> bool:
        """Step 5, move another part first: raise the body (every finger in contact) so that the
        finger can lift to ``z_over`` keeping the length limits with ``leg_margin``."""
        common = self._free_stratum(finger)
        tip = self.model.tip(self.x, finger)
        y = self._goal_for_tip(self.x, common, finger, (tip[0], z_over))
        short = self._short_limits(y, self.opt.leg_margin)
        if not short:
            return True
        need = max(self.opt.leg_margin - v for v in short.values())
        if self._move_height(
            finger,
            [need],
            lambda y: not self._short_limits(y, 0.0),
            lambda dc: (
                f"lifting finger {finger} to Z = {z_over:.4f} violates {sorted(short)} at the "
                f"current body height: raise the body by {dc:.4f} first (all length limits hold)",
                {"raise_by": dc},
            ),
            "raise the body for the relocation",
        ):
            return True
        bad = self._short_limits(self._palm_line("height", need), 0.0)
        self._decide(
            5,
            "raise_impossible",
            f"finger {finger} cannot lift to Z = {z_over:.4f}: raising the body by {need:.4f} "
            f"violates {sorted(bad)}",
            finger,
        )
        return False

    def _height_for_target(
        self, finger: str, surface: str, common: str, failing: dict[str, float]
    ) -> bool:
        """Step 5 for a length limit at the target: raise or lower the body (every finger in
        contact) by the smallest ``dc`` on a grid of :data:`HEIGHT_STEP` (``|dc| <=``
        :data:`MAX_HEIGHT_CHANGE`) after which every limit of the fingers in contact holds
        with ``leg_margin`` and a target point of ``surface`` exists; True when the body moved."""
        steps = np.arange(HEIGHT_STEP, MAX_HEIGHT_CHANGE + HEIGHT_STEP / 2, HEIGHT_STEP)
        found: dict[float, float] = {}

        def target_exists(y: np.ndarray) -> bool:
            if self._short_limits(y, self.opt.leg_margin, LIMIT_KINDS):
                return False
            X, _, _ = self._target_point(finger, surface, common, y)
            found["X"] = X
            return X is not None

        if self._move_height(
            finger,
            [v for a in steps for v in (a, -a)],
            target_exists,
            lambda dc: (
                f"no target point of surface {surface} keeps the length limits "
                f"{sorted(failing)} at the current body height: "
                f"{'raise' if dc > 0 else 'lower'} the body by {abs(dc):.4f} first (target "
                f"X = {found['X']:.4f} then valid)",
                {"height_change": float(dc)},
            ),
            "move the body height for the target",
        ):
            return True
        self._decide(
            5,
            "height_impossible",
            f"no body height within +-{MAX_HEIGHT_CHANGE} gives a target point of surface "
            f"{surface} keeping the length limits {sorted(failing)}",
            finger,
        )
        return False

    def _relocate(self, finger: str, surface: str) -> bool:
        """Steps 3 and 5 for one finger; True when it stands on ``surface``."""
        for attempt in range(ALTERNATION_LIMIT + 1):
            here = self.assignment()
            bottom = self.model.stratum_name(here)
            common = self.model.stratum_name({f: a for f, a in here.items() if f != finger})
            target_bottom = self.model.stratum_name({**here, finger: surface})
            X, Z, failing = self._target_point(finger, surface, common)
            if X is not None:
                break
            kinds = {
                self._limit_kind(k) if k in self.model.limit_values(self.x) else k for k in failing
            }
            if "collision" in kinds and attempt < ALTERNATION_LIMIT:
                other = self._blocking_finger(finger)
                self._decide(
                    5,
                    "collision_alternate",
                    f"no point of {display_label(target_bottom)} keeps finger {finger} clear of "
                    f"finger {other} ({sorted(failing)}): alternate, move finger {other} ahead on its "
                    f"own surface first",
                    finger,
                    other=other,
                )
                tip_o = self.model.tip(self.x, other)
                start = self.edges.get((surface, "start"))
                edge = start[0] if start else tip_o[0]
                need = edge + self.dir * (self.opt.edge_margin + self.opt.scan_spacing)
                X_o = tip_o[0] + self.dir * max(self.opt.scan_spacing, self.dir * (need - tip_o[0]))
                X_o = self._reachable(other, X_o)
                if abs(X_o - tip_o[0]) < TARGET_STEP:
                    self._decide(
                        5,
                        "move_palm_first",
                        f"finger {other} cannot move ahead within its reach: move the palm first",
                        finger,
                    )
                    if not self.step1():
                        return False
                    continue
                if self.gait(other, X_o) is not None:
                    raise RelocationError(f"finger {other} hit an obstacle while making room")
                continue
            if (
                kinds <= {"length"}
                and attempt < ALTERNATION_LIMIT
                and self._height_for_target(finger, surface, common, failing)
            ):
                continue
            if "reach" in kinds and attempt < ALTERNATION_LIMIT:
                self._decide(
                    5,
                    "move_palm_first",
                    f"target out of reach ({sorted(failing)}): move the palm first",
                    finger,
                )
                if not self.step1():
                    return False
                continue
            self._decide(3, "relocation_failed", f"no valid target point: {failing}", finger)
            return False
        self._decide(
            3,
            "target",
            f"relocate finger {finger} from {display_label(bottom)} through {display_label(common)} "
            f"to {display_label(target_bottom)}: target point X = {X:.4f} on surface {surface} "
            f"(any point of the target bottom stratum: the first one past the estimated edge with "
            f"every limit satisfied)",
            finger,
            target=[X, Z],
            common=common,
        )
        tip = self.model.tip(self.x, finger)
        z_here = float(tip[1])
        z_over = max(z_here, Z) + self.opt.clearance
        if not self._raise_for(finger, z_over):
            return False

        def move(point, label: str):  # planned from the current state, checked, not run
            goal = self._goal_for_tip(self.x, common, finger, point)
            segs = self._ls_move(common, goal, label, commit=False)
            return (
                segs,
                self.drv.min_clearance(self.x, segs),
                self.drv.violated_limits(self.x, segs),
            )

        direct, clear, viol = move((X, Z), "relocation (direct)")
        if clear >= -PENETRATION_TOLERANCE and not viol:
            self._decide(
                3, "direct", f"direct relocation is free (min clearance {clear:.4f})", finger
            )
            self._run(direct[:-1] if direct else [])
            self._land(common, finger, surface, "relocation: lower onto the target")
        else:
            self._decide(
                5,
                "obstacle_smaller_steps",
                f"the direct relocation (LS on {display_label(common)}, {len(direct)} segment(s)) "
                f"cuts the obstacle (min clearance {clear:.4f} < 0)"
                + (f" and violates {sorted(viol)}" if viol else "")
                + f": smaller steps: lift to Z = {z_over:.4f} (height to overstep + clearance "
                f"{self.opt.clearance}), reach X = {X:.4f}, lower",
                finger,
                direct_clearance=clear,
                overstep=z_over,
            )
            via = [(tip[0], z_over, "relocation: lift"), (X, z_over, "relocation: reach")]
            for px, pz, label in via:
                segs, c, v = move((px, pz), label)
                if c < -PENETRATION_TOLERANCE or v:
                    self._decide(
                        5, "smaller_step_failed", f"{label}: clearance {c:.4f}, limits {v}", finger
                    )
                    return False
                self._run(segs)
            self._land(common, finger, surface, "relocation: lower onto the target")
        self._decide(
            3,
            "relocated",
            f"finger {finger} on surface {surface}: now on {display_label(self.model.check_system.bottom_stratum(self.x))}",
            finger,
        )
        return True

    def _blocking_finger(self, finger: str) -> str:
        tip = self.model.tip(self.x, finger)
        others = [f for f in self.model.finger_names if f != finger]
        ahead = [f for f in others if self.dir * (self.model.tip(self.x, f)[0] - tip[0]) > 0]
        pool = ahead or others
        return min(pool, key=lambda f: abs(self.model.tip(self.x, f)[0] - tip[0]))

    # ================================================================== the driver's hooks
    def palm(self, k: int) -> None:
        """Step 1: the palm forward as far as the reach limits allow, the height back to nominal."""
        if not self.step1():
            raise RelocationError("step 1 failed")

    def scan(self, k: int, todo: list[str]) -> None:
        """Step 2."""
        self.step2(self.task.goal)

    def start(self) -> str:
        """14c. The start (every finger in contact), then the up-front checks of the declared
        terrain (:meth:`refuse_early`) before any motion is planned."""
        start = super().start()
        self.refuse_early()
        return start

    def route(self, finger: str) -> list[tuple[str, float, float]]:
        """The surfaces met ahead of ``finger`` up to its goal surface, from the declared terrain:
        ``(surface, height, X where it is first met)``; at each ``X`` (every :data:`TARGET_STEP`
        in the direction of travel) the highest straight surface (:meth:`ManipulationModel.surface_z`
        at ``X``) whose domain holds that point and which no obstacle covers. Raises a refusal
        (status :data:`REFUSED`) where no such surface exists, where it is steeper than
        ``max_slope`` (:meth:`_refuse_steep`), or where the goal surface is not met within
        :data:`ROUTE_LENGTH`."""
        x0 = float(self.model.tip(self.x, finger)[0])
        goal = self.task.goal[finger]
        route: list[tuple[str, float, float]] = []
        for i in range(int(ROUTE_LENGTH / TARGET_STEP) + 1):
            X = x0 + self.dir * i * TARGET_STEP
            exposed = [
                (h, s)
                for s in self.model.surface_names
                if (h := self.model.surface_z(s, X)) is not None
                and self.model.domain_margin(s, (X, h)) >= 0
                and self.model.point_clearance((X, h + ROUTE_PROBE)) >= 0
            ]
            if not exposed and route and self._bump(finger, route[-1], X):
                continue
            if not exposed:
                raise RelocationError(
                    f"not supported: at X = {X:.4f}, ahead of finger {finger}, there is no "
                    "straight surface to stand on (a gap, or an obstacle over no surface); "
                    "model A's planner steps between straight surfaces",
                    REFUSED,
                )
            h, s = max(exposed)
            if not route or route[-1][0] != s:
                self._refuse_steep(finger, s, X)
                route.append((s, h, X))
            if s == goal:
                return route
        raise RelocationError(
            f"goal surface {goal} of finger {finger} is not met within {ROUTE_LENGTH} ahead "
            f"(direction {self.dir:+.0f})",
            REFUSED,
        )

    def _refuse_steep(self, finger: str, surface: str, X: float) -> None:
        """Refuse (status :data:`REFUSED`) a surface steeper than ``max_slope``: a finger standing
        on a slope ``m`` must not slip, and with a vertical load (the body's weight; the palm
        planner commands no contact force) the contact force is vertical, inside the friction
        cone iff ``|m| <= mu``; ``max_slope`` is the friction coefficient assumed (docs)."""
        m = self.model.surface_line(surface)[0]
        if abs(m) > self.opt.max_slope:
            raise RelocationError(
                f"not supported: at X = {X:.4f}, ahead of finger {finger}, surface {surface} is "
                f"a slope of {m:+.4f} (dZ/dX), steeper than max_slope {self.opt.max_slope}: a "
                "finger standing on it would slip (no-slip needs the vertical contact force "
                "inside the friction cone, |slope| <= the friction coefficient, which max_slope "
                "assumes)",
                REFUSED,
            )

    def _kink(self, a: str, b: str) -> bool:
        """Surfaces ``a`` and ``b`` meet without a riser, at least one of them a slope: their
        declared lines cross at the bound of ``a``'s domain (the declared terrain stands in for
        the tactile sensor that tells a sloped contact from a riser face)."""
        la, lb = self.model.surface_line(a), self.model.surface_line(b)
        if la is None or lb is None or la[0] == lb[0]:
            return False
        X = (lb[1] - la[1]) / (la[0] - lb[0])
        p = (X, la[1] + la[0] * X)
        return abs(self.model.domain_margin(a, p)) <= JOINT_TOLERANCE and (
            abs(self.model.domain_margin(b, p)) <= JOINT_TOLERANCE
        )

    def _bump(self, finger: str, here: tuple[str, float, float], X: float) -> bool:
        """At ``X`` the route's current surface (``here``: surface, height, X) goes on under an
        obstacle that is not a surface (a bump): True when some body height lets ``finger`` be
        lifted over its top (found by bisection up to :data:`PROBE_MAX_HEIGHT`) by ``gait_lift``
        (as :meth:`_cross_obstacle` does), else a refusal naming the blocking limits."""
        s, _, _ = here
        h = self.model.surface_z(s, X)
        if self.model.domain_margin(s, (X, h)) < 0:
            return False
        lo, hi = h, h + PROBE_MAX_HEIGHT
        if self.model.point_clearance((X, hi)) < 0:
            return False
        hi = (
            Bracket(lo, hi)
            .narrow(lambda mid: self.model.point_clearance((X, mid)) < 0, width=ROUTE_PROBE)
            .hi
        )
        blocking = self._climbable(finger, hi - h + self.opt.gait_lift)
        if blocking:
            raise RelocationError(
                f"an obstacle on surface {s} at X = {X:.4f} (top Z = {hi:.4f}, not a surface) is "
                f"out of reach of every posture: lifting finger {finger} {hi - h:.4f} + gait_lift "
                f"{self.opt.gait_lift} over it breaks the length limits {blocking} at every body "
                f"height within +-{MAX_HEIGHT_CHANGE}",
                REFUSED,
            )
        return True

    def refuse_early(self) -> None:
        """Step 0, before any motion: refuse a palm system failing the rank condition (status
        :data:`NOT_CONTROLLABLE`), a flat joint of two surfaces on a route (:meth:`route`), a
        rise or a drop no body height makes reachable (:meth:`_climbable`; status :data:`REFUSED`)."""
        self._palm_controllable()
        for finger in self.order:
            route = self.route(finger)
            for (a, ha, _), (b, hb, X) in zip(route, route[1:], strict=False):
                if self._kink(a, b):
                    # no riser: the probe lifts by gait_lift + max_slope scan_spacing (a slope)
                    lift = self.opt.gait_lift + self.opt.max_slope * self.opt.scan_spacing
                    blocking = self._climbable(finger, lift)
                    if blocking:
                        raise RelocationError(
                            f"surface {b} (met at X = {X:.4f}) is out of reach of every "
                            f"posture: lifting finger {finger} {lift:.4f} over the joint breaks "
                            f"the length limits {blocking} at every body height within "
                            f"+-{MAX_HEIGHT_CHANGE}",
                            REFUSED,
                        )
                    continue
                if hb == ha:
                    raise RelocationError(
                        f"not supported: surfaces {a} and {b} meet at the same height "
                        f"(Z = {ha:.4f}, X = {X:.4f}) on finger {finger}'s route: no riser to "
                        "sense; declare them as one surface",
                        REFUSED,
                    )
                # a rise is overstepped with clearance; a drop is reached down to
                dz = hb - ha + (self.opt.clearance if hb > ha else 0.0)
                blocking = self._climbable(finger, dz)
                if blocking:
                    how = (
                        f"lifting finger {finger} {hb - ha:.4f} + clearance {self.opt.clearance}"
                        if hb > ha
                        else f"lowering finger {finger} {ha - hb:.4f}"
                    )
                    raise RelocationError(
                        f"surface {b} (Z = {hb:.4f}) is out of reach of every posture: {how} "
                        f"from surface {a} with the other fingers on it breaks the length limits "
                        f"{blocking} at every body height within +-{MAX_HEIGHT_CHANGE}",
                        REFUSED,
                    )

    def _palm_controllable(self) -> None:
        """Step 1 must be possible: the palm system of the start stratum satisfies the LARC (at
        the palm order); else the run stops before any motion with status ``not_controllable``
        (exit code 3) and the reachable and missing directions."""
        stratum = start_stratum(self.model, self.x)
        try:
            planner = self._palm_planner(stratum)
        except NotControllableError as exc:
            raise RelocationError(f"not controllable: {exc}", NOT_CONTROLLABLE) from None
        res = planner.controllability(self.x)
        if res is not None:
            raise RelocationError(f"not controllable: {res.message}", NOT_CONTROLLABLE)

    def _climbable(self, finger: str, dz: float) -> list[str]:
        """The length limits that block ``finger`` moved by ``dz`` in height from the start
        posture (``rise + clearance`` over a riser up, ``-drop`` down a step), the other fingers where they stand, at every body height of a grid of
        :data:`HEIGHT_STEP` (the lifted finger's limits with ``leg_margin``, the others' at 0:
        step 5's rule): those broken at the body height that comes closest; ``[]`` when some
        body height keeps them all."""
        here = self.model.assignment_of(start_stratum(self.model, self.x))
        common = self.model.stratum_name({f: a for f, a in here.items() if f != finger})
        tip = self.model.tip(self.x, finger)
        steps = np.arange(0.0, MAX_HEIGHT_CHANGE + HEIGHT_STEP / 2, HEIGHT_STEP)
        best: tuple[float, list[str]] | None = None
        for dc in (v for a in steps for v in (a, -a)):
            y0 = self._palm_line("height", dc, self.x, common)
            y = self._goal_for_tip(y0, common, finger, (tip[0], tip[1] + dz))
            before, vals = self.model.limit_values(y0), self.model.limit_values(y)
            # the lifted finger's limits (those its tip moves) keep leg_margin, as step 5 does
            short = {
                k: (self.opt.leg_margin if v != before[k] else 0.0) - v
                for k, v in vals.items()
                if self._limit_kind(k) == "length"
            }
            bad = {k: d for k, d in short.items() if d > LIMIT_TOLERANCE}
            if not bad:
                return []
            if best is None or max(bad.values()) < best[0]:
                best = (max(bad.values()), sorted(bad))
        return best[1] if best else []

    def _rank(self, surface: str) -> int:
        """Position of ``surface`` on the sensed route (0 for a surface no probe led to)."""
        back = {b: a for a, b in self.next_surface.items()}
        n = 0
        while surface in back and n <= len(self.model.surface_names):
            surface, n = back[surface], n + 1
        return n

    def todo(self) -> list[str]:
        """14d. The fingers not on their goal surfaces, the one furthest behind on the sensed
        route first (a finger climbs one surface at a time and never leaves the others more than
        one surface behind), in relocation order among equals."""
        here = self.assignment()
        todo = super().todo()
        return sorted(todo, key=lambda f: (self._rank(here[f]), todo.index(f)))

    def next_target(self, finger: str) -> str | None:
        """The surface ``finger`` climbs to next: the one the probe found beginning at the end of
        its current surface, else its goal surface if already estimated; None when not known yet
        (step 4: not enough information)."""
        here = self._surface_of(finger)
        nxt = self.next_surface.get(here)
        if nxt is not None:
            return nxt
        goal = self.task.goal[finger]
        sensed = (goal, "start") in self.edges and any(c.surface == goal for c in self.contacts)
        return goal if sensed else None

    def relocate(self, k: int, finger: str) -> None:
        """Steps 3 and 5 for ``finger`` towards its next surface; a failure names what blocked
        it; with the next surface not sensed yet, step 4: back to step 1 and scan again. A
        finger that reached its goal while scanning (a step down) gives its turn to the next."""
        todo = self.todo()
        if finger not in todo:
            if not todo:
                return
            finger = todo[0]
        target = self.next_target(finger)
        if target is None:
            self._decide(
                4,
                "need_information",
                f"finger {finger}: no surface to climb to has been sensed yet (the scans did not "
                f"reach the end of surface {self._surface_of(finger)}): move the body (step 1) "
                "and scan again",
                finger,
            )
            return
        if not self._relocate(finger, target):
            # the last step-3/5 decision (raise_impossible, smaller_step_failed,
            # relocation_failed, palm_failed)
            blocked = next((d for d in reversed(self.decisions) if d.step in (1, 3, 5)), None)
            raise RelocationError(
                f"relocation of finger {finger} failed"
                + (f" ({blocked.kind}: {blocked.message})" if blocked else "")
            )

    def finish(self) -> str:
        """Step 1 once more on the goal strata."""
        self.step1()
        return super().finish()

    def estimates(self) -> dict:
        return {"estimates": {k: asdict(v) for k, v in self.surface_estimates().items()}}
