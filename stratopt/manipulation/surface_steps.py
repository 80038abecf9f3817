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

import numpy as np
import sympy as sp

from stratopt.errors import ModelError
from stratopt.manipulation.contract import display_label, register_steps
from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
    PENETRATION_TOLERANCE,
    RelocationDriver,
    RelocationError,
    RelocationSteps,
)
from stratopt.manipulation.kit.motion import (
    contact_event,
    palm_step,
    run_guarded,
    straight_segment,
)
from stratopt.manipulation.kit.sensing import Bracket
from stratopt.manipulation.palm import PalmPlanner
from stratopt.manipulation.surface_belief import (
    JOINT_MARGIN,
    SCAN_END_MARGIN,
    SURFACE_MATCH_DEGREES,
    SURFACE_NORMAL_COSINE,
    UP,
    TerrainBelief,
)
from stratopt.manipulation.surface_edges import EdgeFeel
from stratopt.manipulation.surface_heights import BodyHeights
from stratopt.manipulation.surface_legs import LegChecks
from stratopt.manipulation.surface_probes import TerrainProbes
from stratopt.manipulation.surface_route import TARGET_STEP, RouteChecks
from stratopt.manipulation.tasks import SurfaceOptions, SurfaceTask
from stratopt.plan import Segment
from stratopt.planning.gait import GaitExecutor, GaitOptions
from stratopt.planning.ls import Execution, LafferriereSussmann, Word
from stratopt.systems.driftless import numerical_rank
from stratopt.systems.flow import StratumFlow

TARGET_SEARCH_LENGTH = 2.0
"""Length of surface searched past the estimated edge for a valid target point."""
CONTACT_NEWTON_STEPS = 4
"""Newton corrections of a landing duration so that the contact level is exactly zero."""
MAX_PALM_TRAVEL = 10.0
"""Longest palm advance step 1 considers (model units)."""
NILPOTENCY_PROBE = 3
"""Largest step of nilpotency looked for when choosing the LS order on a common stratum."""
PALM_BISECTIONS = 50
"""Bisections of the largest palm move keeping the limits (step 1)."""
MARGIN_TOLERANCE = 1e-12
"""Tolerance of a margin kept from a limit by the palm moves of step 1."""
PREVIOUS_LINE = 1e-3
"""Largest distance of a landing's touch from the line of the surface the finger came from for
the touch to be that surface's (:meth:`SurfaceSteps._on_previous`)."""
LEGS = "legs"
"""Failing kind of a target point where a leg would pass through (or too near) the material."""
ALTERNATION_LIMIT = 3
"""Times each step-5 strategy (another finger moved ahead, the body height changed, the palm
moved first) may be used for one relocation."""
STEP5_STRATEGIES = ("alternate", "height", "palm")
"""The step-5 strategies of a relocation (:meth:`SurfaceSteps._relocate`)."""
LANDING_SEARCH = 0.05
"""How far below the believed surface a guarded landing goes on before it counts as no contact
(the world may lie lower than the prior: the touch sensor stops the tip at the true surface)."""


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


@register_steps("surfaces", task=SurfaceTask)
class SurfaceSteps(
    BodyHeights,
    TerrainProbes,
    EdgeFeel,
    RouteChecks,
    TerrainBelief,
    LegChecks,
    RelocationSteps,
):
    """The section-5 hooks of a :class:`ManipulationModel` (module docstring) for the driver."""

    def __init__(self, driver: RelocationDriver) -> None:
        super().__init__(driver)
        model = self.model
        self.system = model.system
        self.task: SurfaceTask
        self.opt: SurfaceOptions = self.task.options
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
        # surface -> its end felt from above before the step down past it is probed
        self.felt_ends: dict[str, float] = {}
        # surface -> the tip at each contact recorded on it (measured: the tip stood there)
        self.touched: dict[str, list[tuple[float, float]]] = {}

    def progress_key(self) -> tuple:
        """Hook 14k: the state, the believed terrain and what step 2 has sensed of it (edges,
        felt ends, the route); contacts that leave all of them as they were are no progress."""
        return (
            np.round(self.x, 12).tobytes(),
            self.model.profile,
            tuple(sorted(self.edges.items())),
            tuple(sorted(self.felt_ends.items())),
            tuple(sorted(self.next_surface.items())),
        )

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
        cut = self._legs_cut(self.x, segments)
        if cut:
            labels = sorted({s.label for s in segments})
            raise RelocationError(
                f"the planned motion {labels} would put the legs of fingers {sorted(cut)} "
                f"through the believed material (leg clearance "
                f"{ {k: round(v, 6) for k, v in cut.items()} }); stopped before writing it"
            )
        self.drv.run(segments)

    def _record_contact(self, finger: str, surface: str) -> None:
        """Record a contact made by ``finger`` on ``surface``; mark the contact event in the plan
        by a zero-duration segment on the bottom stratum reached (so that the re-simulation checks
        the switch). A finger the touch sensor finds off the material is no contact: the run
        stops there (the belief has a surface where the world has none) rather than plan on it."""
        tip = self.model.tip(self.x, finger)
        if not self.drv.sensor.touching(finger, LIMIT_TOLERANCE):
            raise RelocationError(
                f"finger {finger} at X = {tip[0]:.4f}, Z = {tip[1]:.4f} touches nothing where the "
                f"believed surface {surface} is (the sensed terrain differs from the belief there)"
            )
        touch = self.drv.sensor.touch(finger)
        self._check_normal(finger, surface, touch)
        # the belief is moved to where the tip stands (measured, touching); the sensed point,
        # with the sensor's noise, is the contact the estimates use
        self._believe_surface(surface, self.model.tip(self.x, finger), finger)
        bottom = self.model.check_system.bottom_stratum(self.x)
        if self.model.assignment_of(bottom).get(finger) != surface:
            raise RelocationError(
                f"finger {finger} touched surface {surface} at X = {tip[0]:.4f}, Z = {tip[1]:.4f}, "
                f"where the believed terrain puts it on {display_label(bottom)}: at the believed "
                "end of the surface, which the world's does not confirm"
            )
        contact_event(self, bottom, f"contact f{finger}")
        p = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "surface", touch.point, surface)
        self.touched.setdefault(surface, []).append((float(p[0]), float(p[1])))
        # the farthest contact in the direction of travel bounds the surface's end from below
        kept = self.last_valid.get(surface)
        if kept is None or self.dir * (float(p[0]) - kept) > 0:
            self.last_valid[surface] = float(p[0])

    def _normal_turn(self, finger: str, surface: str, touch) -> float:
        """Angle (degrees) between the sensed normal of ``touch`` and the believed ``surface``'s
        at the tip of ``finger``."""
        tip = self.model.tip(self.x, finger)
        g = np.asarray(self.model.level_gradient(surface, tip), dtype=float)
        return float(np.degrees(np.arccos(np.clip(g @ touch.normal / np.linalg.norm(g), -1, 1))))

    def _check_normal(self, finger: str, surface: str, touch) -> None:
        """The touch of ``finger`` is one of the believed ``surface``: its sensed normal within
        :data:`SURFACE_MATCH_DEGREES` of the surface's, else the run stops (another surface
        than believed is touched: a joint elsewhere)."""
        tip = self.model.tip(self.x, finger)
        turn = self._normal_turn(finger, surface, touch)
        # at the believed joint itself (on the surface's line, at its domain's end) the sensed
        # normal may be either surface's
        z = self.model.surface_z(surface, tip[0])
        at_end = abs(self.model.domain_margin(surface, tip)) <= JOINT_MARGIN and (
            z is not None and abs(tip[1] - z) <= JOINT_MARGIN
        )
        if turn > SURFACE_MATCH_DEGREES and not at_end:
            raise RelocationError(
                f"finger {finger} at X = {tip[0]:.4f}, Z = {tip[1]:.4f} touches a surface whose "
                f"sensed normal is {turn:.1f} deg from the believed surface {surface}'s (more than "
                f"SURFACE_MATCH_DEGREES = {SURFACE_MATCH_DEGREES}): the world's joint is not where "
                "the belief has it"
            )

    # ================================================================== geometry helpers
    def _limit_kind(self, name: str) -> str:
        """The kind of limit ``name``; a failing kind that is no limit (:data:`LEGS`) itself."""
        return next((lim.kind for lim in self.model.limits if lim.name == name), name)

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
            y = self._palm_line(role, sign * t)
            if not self._legs_clear(y, self.x):
                return False
            vals = self.model.limit_values(y)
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
                self._land(free, finger, surface, "scan: lower", onward=True)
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
        if not self.drv.sensor.touching(finger, LIMIT_TOLERANCE):
            self._step_down_early(finger, surface)
            return None
        self._record_contact(finger, surface)
        return None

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
                end = self.model.domain_margin(surface, self._scan_point(finger, X))
                if 0.0 <= end < SCAN_END_MARGIN:
                    # not onto the believed end itself (where two surfaces meet): past it
                    X += self.dir * SCAN_END_MARGIN
                reason = self._scan_blocked(finger, surface, X)
                if reason:
                    self._decide(
                        2, "scan_stop", f"finger {finger}: scan point X = {X:.4f} {reason}", finger
                    )
                    break
                if self._drops_at(finger, surface, X):
                    far = self._gap_ahead(finger, surface, X)
                    if far is not None:
                        self._probe_gap(finger, surface, X, far)
                    else:
                        self._probe_down(finger, surface, X)
                    break
                hit = self.gait(finger, X)
                if hit is not None:
                    self._probe_obstacle(finger, surface)
                    break
                visited.append(round(float(X), 6))
                if self._surface_of(finger) != surface:  # past a joint that came earlier
                    break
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
        # down a slope the leg lengthens with every scan point: stop before its length limit
        # (step 1 of the next loop brings the body back to nominal_leg above the lowest contact)
        long = {
            k: v
            for k, v in self.model.limit_values(y).items()
            if self._limit_kind(k) == "length"
            and v < self.opt.leg_margin - LIMIT_TOLERANCE
            and v < base[k] - LIMIT_TOLERANCE
        }
        if long and self.model.domain_margin(surface, self._scan_point(finger, X)) >= 0:
            return f"would break the length limits {sorted(long)} (with leg_margin)"
        # a scan point in the believed material or behind it (the lifted path crosses it) is a
        # touch to come (the guarded gait stops at the face; the legs are checked there, as
        # every motion run), one past the surface's end a probe to come (it places the finger
        # itself): the legs there do not block it
        p = np.array(self._scan_point(finger, X))
        lift = np.array([0.0, self.opt.gait_lift])
        tip = self.model.tip(self.x, finger)
        path = self.model.segment_clearances((tip + lift)[None], (p + lift)[None])
        ahead = (
            self.model.point_clearance(p) < -PENETRATION_TOLERANCE
            or self.model.domain_margin(surface, p) < 0
            or (path.size > 0 and float(path.min()) < -PENETRATION_TOLERANCE)
        )
        if not ahead and not self._legs_clear(y, self.x):
            return (
                f"would bring the leg of finger {finger} within leg_clearance "
                f"{self.opt.leg_clearance} of the believed material"
            )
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

    def _land(
        self,
        stratum: str,
        finger: str,
        surface: str,
        label: str,
        previous: str | None = None,
        onward: bool = False,
    ) -> str | None:
        """Lower the finger onto ``surface`` (:meth:`_landing`), guarded; record the contact.
        With ``onward`` (a scan's step) a touch of the next surface past a joint without a riser
        is that surface's: the joint comes earlier (:meth:`_joint_earlier`)."""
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
        if previous is not None and self._on_previous(finger, previous, touch):
            return previous
        if onward and self._normal_turn(finger, surface, touch) > SURFACE_MATCH_DEGREES:
            surface = self._joint_earlier(finger, surface, touch) or surface
        self._check_normal(finger, surface, touch)
        self._believe_surface(surface, self.model.tip(self.x, finger), finger)  # the tip touches
        if self.model.domain_margin(surface, self.model.tip(self.x, finger)) < 0:
            raise RelocationError(f"finger {finger} landed outside the domain of surface {surface}")
        self._record_contact(finger, surface)
        return None

    def _on_previous(self, finger: str, previous: str, touch) -> bool:
        """The touch of a landing meant for the next surface is one of ``previous`` (the surface
        the finger came from): its sensed normal within :data:`SURFACE_MATCH_DEGREES` of
        ``previous``'s and the tip on ``previous``'s line (within :data:`PREVIOUS_LINE`)."""
        tip = self.model.tip(self.x, finger)
        near = abs(self.model.surface_level(previous, tip)) <= PREVIOUS_LINE
        return self._normal_turn(finger, previous, touch) <= SURFACE_MATCH_DEGREES and near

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
            if not bad and not self._legs_clear(y, x):
                bad = {LEGS: float(np.min(self._leg_values(y)))}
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

    def _no_target(self, finger: str, failing: dict[str, float]) -> bool:
        """Step 3 found no target point and no step-5 strategy is left: record it; False."""
        self._decide(3, "relocation_failed", f"no valid target point: {failing}", finger)
        return False

    def _relocate(self, finger: str, surface: str) -> bool:
        """Steps 3 and 5 for one finger; True when it stands on ``surface``. Each step-5
        strategy (:data:`STEP5_STRATEGIES`) is used at most :data:`ALTERNATION_LIMIT` times, so
        a palm move does not use up the alternations of another finger."""
        used = dict.fromkeys(STEP5_STRATEGIES, 0)

        def allowed(strategy: str) -> bool:
            used[strategy] += 1
            return used[strategy] <= ALTERNATION_LIMIT

        for _ in range(len(STEP5_STRATEGIES) * ALTERNATION_LIMIT + 1):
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
            if "collision" in kinds and allowed("alternate"):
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
                # the target stands edge_margin past the edge; the finger ahead a scan spacing
                # further and leg_margin more, the margin the target's collision limit keeps
                need = edge + self.dir * (
                    self.opt.edge_margin + self.opt.scan_spacing + self.opt.leg_margin
                )
                X_o = tip_o[0] + self.dir * max(self.opt.scan_spacing, self.dir * (need - tip_o[0]))
                X_o = self._reachable(other, X_o)
                on = self._surface_of(other)
                onward = self.next_surface.get(on)
                if abs(X_o - tip_o[0]) < TARGET_STEP and on == surface and onward is not None:
                    self._decide(
                        5,
                        "stride",
                        f"surface {surface} is too short for fingers {finger} and {other} "
                        f"together ({sorted(failing)}) and finger {other} cannot move ahead on it: "
                        f"finger {other} moves on to surface {onward} first (a stride: one finger "
                        "on the tread at a time)",
                        finger,
                        other=other,
                        onward=onward,
                    )
                    if not self._relocate(other, onward):
                        return False
                    continue
                if abs(X_o - tip_o[0]) < TARGET_STEP:
                    if not allowed("palm"):
                        return self._no_target(finger, failing)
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
            if kinds <= {"length"} and allowed("height"):
                moved, blocked = self._height_for_target(finger, surface, common, failing)
                if moved:
                    continue
                kinds |= blocked  # a leg failing at every height: the palm moves first
            if kinds & {"reach", LEGS} and allowed("palm"):
                self._decide(
                    5,
                    "move_palm_first",
                    f"target out of reach or no target keeps the legs clear of the material "
                    f"({sorted(failing)}): move the palm first",
                    finger,
                )
                if not self.step1():
                    return False
                continue
            return self._no_target(finger, failing)
        else:  # not reached: each round ends in a target, a failure or one more strategy used
            return self._no_target(finger, failing)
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
        from_above = self._lands_from_above(finger, surface, direct)
        if clear >= -PENETRATION_TOLERANCE and not viol and from_above:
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
                + "; ".join(
                    why
                    for why, bad in (
                        (
                            f"cuts the obstacle (min clearance {clear:.4f} < 0)",
                            clear < -PENETRATION_TOLERANCE,
                        ),
                        (f"violates {sorted(viol)}", bool(viol)),
                        ("meets the target from below the surface", not from_above),
                    )
                    if bad
                )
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

    def _lands_from_above(self, finger: str, surface: str, direct: list[Segment]) -> bool:
        """The direct relocation ``direct`` ends in a lowering onto ``surface`` from above it:
        its last segment (the tip's vertical motion, replaced by the guarded landing) starts with
        the tip on or above the surface's line. Not so for a plan of one segment (a target at
        the tip's own height, across a gap to a level far side: no vertical motion to replace),
        nor for a path that dips below the target's line (into a gap) and would meet the target
        from below."""
        if len(direct) < 2:
            return False
        y = self.drv.samples(self.x, direct[:-1])[-1][1]
        return self.model.surface_level(surface, self.model.tip(y, finger)) >= 0.0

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
        todo = super().todo()
        # a finger the belief has on no surface stops the run with the reason (_surface_of)
        return sorted(todo, key=lambda f: (self._rank(self._surface_of(f)), todo.index(f)))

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
