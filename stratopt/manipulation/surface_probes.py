"""Model A's probes of step 2 (part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`).

A scan that touches a riser slides up its face to the top edge (Brent's method on the sensed
clearance ahead), backs off ``edge_margin`` and lowers; a bump whose top is no surface is lifted
over (step 5); a scan point past a surface's end (a step down, or a joint without a riser) is
probed downward: lift, reach, lower onto the surface below, then back to the riser (a step down:
the edge is the riser) or the crossing of the two estimated lines (a joint). A probe that breaks a
length limit moves the body height first (step 5).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
    REFUSED,
    ROOT_TOLERANCE,
    RelocationError,
)
from stratopt.manipulation.kit.motion import run_guarded
from stratopt.manipulation.kit.sensing import Bracket, line_crossing
from stratopt.manipulation.surface_belief import (
    DOMAIN_EXTENSION,
    JOINT_MARGIN,
    SCAN_END_MARGIN,
    SURFACE_NORMAL_COSINE,
    UP,
)
from stratopt.manipulation.surface_edges import EDGE_HOVER
from stratopt.manipulation.surface_legs import LEG_SEARCH_LENGTH, LEG_SEARCH_STEP
from stratopt.manipulation.surface_route import PROBE_MAX_HEIGHT, ROUTE_LENGTH
from stratopt.plan import Segment

JOINT_ON_SURFACE = 1e-9
"""Level tolerance of a finger on the next surface after its line moved through the tip."""
PROBE_DEPTH = 1e-3
"""Distance ahead of a tip at which the obstacle face is sensed while sliding along it."""

PROBE_FIRST_HEIGHT = 0.05
"""First bracket of the slide's duration (doubled until the top is passed)."""

GAP_PROBE_BEYOND = 0.05
"""How far past the believed far edge of a gap the move across it goes (guarded: the far face
stops it)."""
JOINT_LATER_MARGIN = 0.01
"""How far past a touch of the surface before a joint the joint is then believed to be."""
MIN_MOVE = 1e-12
"""A tip move shorter than this is not planned (a zero-duration segment has no inputs)."""
END_BISECTION_WIDTH = 1e-12
"""Width to which the believed end of a surface is bisected (:meth:`TerrainProbes._believed_end`)."""
PROBE_LABEL = "probe: slide up the obstacle face"
"""Label of the slide up a touched face."""


class TerrainProbes:
    """Step 2's probes of risers, bumps, step downs and joints (model A's hooks).

    A part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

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
        """Slide up along the touched face until the point ahead is free; back off; lower. A touch
        whose sensed normal is a surface's (not a riser's) where ``surface`` meets the next one
        without a riser is the next surface met earlier than believed (:meth:`_joint_met`)."""
        stratum = self.segments[-1].stratum
        hit = self.model.tip(self.x, finger)
        if self._joint_met(finger, surface, hit):
            return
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

    def _joint_met(self, finger: str, surface: str, hit) -> bool:
        """A guarded motion of ``finger`` on ``surface`` stopped at ``hit`` where the sensed normal
        is a surface's (upward component at least :data:`SURFACE_NORMAL_COSINE`) and ``surface``
        meets the next surface without a riser (:meth:`_joined`): the finger touched that
        surface before its believed joint. The belief takes its line through the touched point
        (its slope kept; the joint slides along ``surface``), the contact is recorded and the
        edge is the crossing of the two estimated lines (:meth:`_joint`). False otherwise."""
        nxt = self._joined(surface)
        if nxt is None or float(self.drv.sensor.touch(finger).normal[1]) < SURFACE_NORMAL_COSINE:
            return False
        self._believe_surface(nxt, hit, finger)
        if not self.model.on_surface(self.x, finger, nxt, JOINT_ON_SURFACE):
            return False
        self._record_contact(finger, nxt)
        self._joint(finger, surface, nxt, float(hit[0]))
        return True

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
        self,
        stratum: str,
        finger: str,
        surface: str,
        point,
        label: str,
        side: float = -1.0,
        distance: float | None = None,
    ) -> None:
        """Move the free tip ``distance`` (default ``edge_margin``) from ``point`` (against the
        travel direction with ``side = -1``, along it with ``+1``; at its height) and lower it
        onto ``surface``."""
        d = self.opt.edge_margin if distance is None else distance
        back = self._goal_for_tip(
            self.x, stratum, finger, (point[0] + side * self.dir * d, point[1])
        )
        self._ls_move(stratum, back, label)
        self._land(stratum, finger, surface, "probe: lower back onto the surface")

    def _feels_end(self, finger: str, surface: str) -> bool:
        """The end of ``surface`` is felt before ``finger`` lowers past it
        (:mod:`~stratopt.manipulation.surface_edges`): the model has legs, the end is neither
        sensed nor felt yet and the finger stands on ``surface`` (a finger already past the true
        end, whose gait touched nothing, is past any corner it could cut)."""
        return (
            self.model.has_legs
            and (surface, "end") not in self.edges
            and surface not in self.felt_ends
            and self.drv.sensor.touching(finger, LIMIT_TOLERANCE)
            and self._surface_of(finger) == surface
        )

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
        # the tip stands on the surface: a valid contact there (the start's, or a landing's)
        self.last_valid.setdefault(surface, float(tip[0]))
        kink = self._kink_ahead(surface, X) is not None
        felt = not kink and self._feels_end(finger, surface)
        if felt and self._feel_end(stratum, finger, surface) is None:
            return
        end = self.felt_ends.get(surface)
        if end is not None and self.dir * (X - end) < SCAN_END_MARGIN:  # later than believed
            X = end + self.dir * SCAN_END_MARGIN
        if not kink:
            landing = self._leg_clear_landing(finger, stratum, surface, X)
            if landing is None:
                if felt:  # the tip hovers over the end it felt: back to where it stood
                    z = float(self.model.tip(self.x, finger)[1])
                    self._return_over(stratum, finger, surface, tip, z)
                self._decide(
                    2,
                    "probe_deferred",
                    f"finger {finger}: no point past X = {X:.4f} (the end of surface {surface}) "
                    f"within its reach keeps its leg {self.opt.leg_clearance} clear of the "
                    "believed edge at the current body position: the other fingers and the body "
                    "move first, the step down is probed in a later loop (step 4)",
                    finger,
                )
                return
            X = landing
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

        def landed(y: np.ndarray) -> np.ndarray:
            seg = self._from(y, lambda: self._landing(stratum, finger, lower, label))
            return self.drv.samples(y, [seg])[-1][1]

        def short(y: np.ndarray) -> dict[str, float]:
            return self._short_limits(landed(y), self.opt.leg_margin)

        viol = short(self.x)
        if viol:
            need = max(self.opt.leg_margin - v for v in viol.values())
            if not self._move_height(
                finger,
                [-need, need],
                # past a riser the leg is checked where the landing ends (the corner it passes)
                lambda y: (
                    not short(y)
                    and (
                        kink or self._legs_clear(landed(y), self.x, self._corner_clearance(surface))
                    )
                ),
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
        if self._land(stratum, finger, lower, label, surface if kink else None) is not None:
            self._joint_later(finger, surface, lower)
            return
        if kink:
            self._joint(finger, surface, lower, X)
            return
        low = self.model.tip(self.x, finger)
        up = (low[0], low[1] + self.opt.gait_lift)
        riser = self._believed_end(surface, self.last_valid[surface], X)
        at_riser = self._goal_for_tip(self.x, stratum, finger, (riser, up[1]))
        if not self._legs_clear(at_riser):
            self._edge_from_belief(stratum, finger, surface, lower, X, riser, tip, low)
            return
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
        self._back_off(
            stratum,
            finger,
            lower,
            touch,
            "probe: past the riser",
            side=1.0,
            distance=self._leg_clear_distance(finger, stratum, lower, touch, 1.0),
        )

    def _joint_later(self, finger: str, surface: str, lower: str) -> None:
        """A landing past the believed joint of ``surface`` and ``lower`` (no riser) touched
        ``surface`` itself (:meth:`_on_previous`): the joint comes later. The joint vertex moves
        along ``surface``'s line to :data:`JOINT_LATER_MARGIN` past the touch, and ``lower``'s
        line with it (its slope kept): its other vertex slides along the next surface's line where
        they meet without a riser, else keeps its ``X``. The contact is recorded on ``surface``;
        the joint is probed again by a later scan."""
        tip = self.model.tip(self.x, finger)
        pieces, names = self._pieces(), self.model.surface_names
        k = pieces[names.index(lower)]
        P = [list(v) for v in self.model.profile]
        j, o = (k, k + 1) if self.dir > 0 else (k + 1, k)
        m = (P[k + 1][1] - P[k][1]) / (P[k + 1][0] - P[k][0])
        Xj = float(tip[0]) + self.dir * JOINT_LATER_MARGIN
        J = [Xj, float(self.model.surface_z(surface, Xj))]
        far = o + (o - j)  # the next vertex past lower's other end
        if 0 <= far < len(P) and P[far][0] != P[o][0]:
            mn = (P[far][1] - P[o][1]) / (P[far][0] - P[o][0])
            q = line_crossing((-m, 1.0), J[1] - m * J[0], (-mn, 1.0), P[o][1] - mn * P[o][0])
            O = [float(q[0]), float(q[1])] if abs(m - mn) > 1e-12 else P[o]
        else:
            O = [P[o][0], J[1] + m * (P[o][0] - J[0])]
        if not (self.dir * (O[0] - J[0]) > JOINT_MARGIN):
            raise RelocationError(
                f"finger {finger} touched surface {surface} at X = {tip[0]:.4f}, past the "
                f"believed joint with surface {lower}, further than surface {lower} reaches"
            )
        P[j], P[o] = J, O
        self._believe(
            P,
            f"finger {finger} landed past the believed joint of surfaces {surface} and {lower} "
            f"at X = {tip[0]:.4f} and touched surface {surface} itself (its normal and line): "
            f"the joint comes later, at X = {J[0]:.4f} on surface {surface}'s line; surface "
            f"{lower}'s line moves with it (its slope kept)",
            finger,
            surface=lower,
        )
        self._record_contact(finger, surface)
        self._decide(
            2,
            "joint_later",
            f"finger {finger}: surface {surface} goes on past X = {tip[0]:.4f}; the joint is "
            "probed again by the next scan",
            finger,
        )

    def _step_down_early(self, finger: str, surface: str) -> None:
        """A gait on ``surface`` that ends touching nothing (the world's step down comes before
        the believed one): the believed riser moves to :data:`DOMAIN_EXTENSION` before the tip
        (the nearest the true edge can be: the corner a leg must clear), and the step down is
        probed from there (:meth:`_probe_down`); a probe deferred for the legs brings the
        finger back onto ``surface`` at its last contact."""
        tip = self.model.tip(self.x, finger)
        X = float(tip[0])
        self._decide(
            2,
            "step_down_early",
            f"finger {finger}: no contact at X = {X:.4f} where the believed surface {surface} "
            "goes on: the step down comes earlier; the riser is believed just before the tip",
            finger,
        )
        self._believe_riser((X - self.dir * DOMAIN_EXTENSION, float(tip[1])), finger)
        self._probe_down(finger, surface, X)
        if not self.drv.sensor.touching(finger, LIMIT_TOLERANCE):
            back = (self.last_valid.get(surface, X - self.dir * self.opt.edge_margin), tip[1])
            z = float(self.model.tip(self.x, finger)[1]) + self.opt.gait_lift
            self._return_over(self._free_stratum(finger), finger, surface, back, z)

    def _gap_ahead(self, finger: str, surface: str, X: float) -> str | None:
        """The surface beyond a gap past the end of ``surface`` at ``X`` (believed terrain): the
        highest surface below the tip there is a gap's floor (:meth:`_is_gap`: out of reach
        below) and the next surface in the direction of travel is higher than it; None
        otherwise."""
        if self.model.profile is None:
            return None
        tip = self.model.tip(self.x, finger)
        below = self._surfaces_under(surface, X, float(tip[1]))
        if not below:
            return None
        z_floor, floor = max(below)
        names = self.model.surface_names
        j = names.index(floor) + (1 if self.dir > 0 else -1)
        if not 0 <= j < len(names):
            return None
        far = names[j]
        if not self._is_gap(finger, float(tip[1]), z_floor):
            return None
        start = self._believed_end(floor, X, X + self.dir * ROUTE_LENGTH)
        z_far = self.model.surface_z(far, start + self.dir * GAP_PROBE_BEYOND)
        return far if z_far is not None and z_far > z_floor else None

    def _probe_gap(self, finger: str, surface: str, X: float, far: str) -> None:
        """Step 2 at a gap (:meth:`_gap_ahead`): never stepped into. Lift ``gait_lift``, move
        across at that height (guarded, the reach limits kept) until the far riser's face is
        touched, slide up to its top edge (the far surface begins there: the next surface of
        ``surface``), move back at the top's height and lower onto ``surface`` where the finger
        stood. The edge of ``surface`` is its believed end (in the bracket of its last contact
        and ``X``). No face within reach: the probe is deferred (step 4)."""
        stratum = self._free_stratum(finger)
        tip = self.model.tip(self.x, finger)
        self.last_valid.setdefault(surface, float(tip[0]))
        z = float(tip[1]) + self.opt.gait_lift
        if not self._raise_for(finger, z):
            raise RelocationError(f"finger {finger} cannot lift to Z = {z:.4f} over the gap")
        if self._guarded_moves(stratum, finger, [(float(tip[0]), z)], "probe: lift") is not None:
            raise RelocationError(f"finger {finger} touched the terrain lifting over the gap")
        floor_end = self._believed_end(surface, self.last_valid[surface], X)
        start = self._believed_end(
            self._surface_below_at(surface, X), X, X + self.dir * ROUTE_LENGTH
        )
        goal = start + self.dir * GAP_PROBE_BEYOND

        def within(frac: float) -> bool:
            end = tip[0] + frac * (goal - tip[0])
            seg = self._tip_segment(stratum, finger, (end, z), "probe: across the gap")
            return not self.drv.violated_limits(self.x, [seg])

        frac = 1.0 if within(1.0) else Bracket(0.0, 1.0).narrow(within, iterations=30).lo
        end = float(tip[0] + frac * (goal - tip[0]))
        seg = self._tip_segment(stratum, finger, (end, z), "probe: across the gap")
        short, hit = self.drv.guard(self.x, seg)
        self._run([short])
        if hit is None and self._far_side_below(far, end, z):
            self._probe_gap_below(stratum, finger, surface, X, far, tip, z, floor_end)
            return
        if hit is None:
            self._decide(
                2,
                "probe_deferred",
                f"finger {finger}: moving across the gap past X = {X:.4f} it touched no far face "
                f"within its reach (to X = {end:.4f}): back onto surface {surface}; the body moves "
                "first, the gap is probed in a later loop (step 4)",
                finger,
            )
            self._return_over(stratum, finger, surface, tip, z)
            return
        hit_p = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "obstacle_hit", hit_p)
        slide = self._slide_up(stratum, finger)
        viol = self.drv.violated_limits(self.x, [slide])
        if viol:
            if not self._raise_free(stratum, finger, viol):
                raise RelocationError(
                    f"finger {finger}: sliding up the far face of the gap at X = {hit_p[0]:.4f} "
                    f"breaks {sorted(viol)} at every body height the other fingers allow"
                )
            slide = self._slide_up(stratum, finger)
        self._run([slide])
        top = self.model.tip(self.x, finger)
        self.drv.record_contact(finger, "obstacle_top", top)
        self._believe_riser(hit_p, finger, top)
        self.edges[(surface, "end")] = (floor_end, (self.last_valid[surface], float(X)))
        self.edges[(far, "start")] = (float(hit_p[0]), (floor_end, float(hit_p[0])))
        self.next_surface[surface] = far
        self.drv.record_contact(finger, "surface", top, far)
        self._decide(
            2,
            "gap_found",
            f"finger {finger}: no surface within reach below X = {X:.4f} past the end of surface "
            f"{surface} (a gap, never stepped into: its edge at the believed end X = "
            f"{floor_end:.4f}); moved across at Z = {z:.4f}, touched the far face at X = "
            f"{hit_p[0]:.4f}, slid up to its top edge Z = {top[1]:.4f}: surface {far} begins "
            f"there, {abs(hit_p[0] - floor_end):.4f} across; back onto surface {surface}",
            finger,
            edge=floor_end,
            far_edge=float(hit_p[0]),
            top=float(top[1]),
            far_surface=far,
        )
        self._return_over(stratum, finger, surface, tip, max(z, float(top[1])))

    def _far_side_below(self, far: str, X: float, z: float) -> bool:
        """The believed far surface of a gap holds ``X`` and lies below the crossing height ``z``
        there (a far side level with the near one, lower, or higher by less than ``gait_lift``:
        no face to touch on the way across)."""
        z_far = self.model.surface_z(far, X)
        return z_far is not None and z_far < z and self.model.domain_margin(far, (X, z_far)) >= 0

    def _probe_gap_below(
        self, stratum: str, finger: str, surface: str, X: float, far: str, tip, z: float, edge
    ) -> None:
        """Step 2 at a gap whose far side lies below the crossing height (:meth:`_probe_gap`
        crossed to the far side touching nothing): lower onto the far surface where the crossing
        ended (guarded; not when the lowered leg would come within ``leg_clearance`` of the
        material or a length limit would break: the probe is deferred), feel back from above
        for its start (:meth:`_feel_edge` towards the gap: the far edge of the gap, measured),
        then move back at the crossing height and lower onto ``surface`` where the finger
        stood. ``edge`` is the believed end of ``surface`` (the gap's near edge)."""
        label = "probe: lower onto the far side of the gap"
        landed = self.drv.samples(self.x, [self._landing(stratum, finger, far, label)])[-1][1]
        short = self._short_limits(landed, self.opt.leg_margin)
        if short or not self._legs_clear(landed, self.x):
            why = (
                f"breaks {sorted(short)}"
                if short
                else f"brings its leg within leg_clearance {self.opt.leg_clearance} of the material"
            )
            self._return_over(stratum, finger, surface, tip, z)
            self._decide(
                2,
                "probe_deferred",
                f"finger {finger}: lowering onto surface {far} across the gap past X = {X:.4f} "
                f"{why} at the current body position: back onto surface {surface}; the body "
                "moves first, the gap is probed in a later loop (step 4)",
                finger,
            )
            return
        self._land(stratum, finger, far, label)
        down = self.model.tip(self.x, finger)
        t_edge, touched = self._feel_edge(stratum, finger, -self.dir)
        here = self.model.tip(self.x, finger)
        if touched or t_edge is None:
            raise RelocationError(
                f"finger {finger}: feeling back along surface {far} from X = {down[0]:.4f} for "
                "the far edge of the gap, "
                + ("a touch stopped the tip" if touched else "the surface went on to its reach")
            )
        X_far, z_far = float(here[0]), float(here[1]) - EDGE_HOVER
        self._believe_riser((X_far, z_far), finger, (X_far, z_far))
        self.edges[(surface, "end")] = (edge, (self.last_valid[surface], float(X)))
        self.edges[(far, "start")] = (X_far, (edge, X_far))
        self.next_surface[surface] = far
        self._decide(
            2,
            "gap_found",
            f"finger {finger}: no surface within reach below X = {X:.4f} past the end of surface "
            f"{surface} (a gap, never stepped into: its edge at the believed end X = "
            f"{edge:.4f}); moved across at Z = {z:.4f} touching nothing (the far side lies "
            f"below), lowered onto surface {far} at X = {down[0]:.4f}, Z = {down[1]:.4f}, and "
            f"felt back from above for its start: surface {far} begins at X = {X_far:.4f}, "
            f"{abs(X_far - edge):.4f} across; back onto surface {surface}",
            finger,
            edge=edge,
            far_edge=X_far,
            top=z_far,
            far_surface=far,
        )
        self._return_over(stratum, finger, surface, tip, z)

    def _surfaces_under(
        self, surface: str, X: float, below: float = math.inf
    ) -> list[tuple[float, str]]:
        """``(z, name)`` of every believed surface other than ``surface`` whose domain holds the
        point ``(X, z)`` of its line at ``X``, with ``z < below``."""
        out = []
        for s in self.model.surface_names:
            if s == surface:
                continue
            z = self.model.surface_z(s, X)
            if z is not None and z < below and self.model.domain_margin(s, (X, z)) >= 0:
                out.append((z, s))
        return out

    def _surface_below_at(self, surface: str, X: float) -> str:
        """The highest believed surface other than ``surface`` whose domain holds ``X``."""
        return max(self._surfaces_under(surface, X))[1]

    def _return_over(self, stratum: str, finger: str, surface: str, tip, z: float) -> None:
        """Move the free tip back at height ``z`` over ``tip`` (where it stood on ``surface``)
        and lower it onto ``surface`` (guarded)."""
        here = float(self.model.tip(self.x, finger)[0])
        points = [(here, z), (float(tip[0]), z)]
        if self._guarded_moves(stratum, finger, points, "probe: back over the surface"):
            raise RelocationError(f"finger {finger} touched the terrain moving back from the gap")
        self._land(stratum, finger, surface, "probe: lower back onto the surface")

    def _guarded_moves(self, stratum: str, finger: str, points, label: str) -> str | None:
        """Move the free tip straight to each of ``points`` in turn (a move shorter than
        :data:`MIN_MOVE` skipped), guarded: the touching finger, or None."""
        for p in points:
            if np.linalg.norm(np.asarray(p) - self.model.tip(self.x, finger)) < MIN_MOVE:
                continue
            hit = run_guarded(self, [self._tip_segment(stratum, finger, p, label)])
            if hit is not None:
                return hit
        return None

    def _believed_end(self, surface: str, lo: float, hi: float) -> float:
        """Where ``surface`` ends between ``lo`` (in its domain) and ``hi`` (past it) on the
        believed terrain: bisection of its domain margin along its line to
        :data:`END_BISECTION_WIDTH`."""

        def inside(X: float) -> bool:
            z = self.model.surface_z(surface, X)
            return z is not None and self.model.domain_margin(surface, (X, z)) >= 0

        return float(Bracket(lo, hi).narrow(inside, width=END_BISECTION_WIDTH).mid)

    def _edge_from_belief(
        self, stratum: str, finger: str, surface: str, lower: str, X: float, riser: float, tip, low
    ) -> None:
        """A step down whose riser ``finger`` cannot touch from the lower surface (standing there,
        its leg would pass through the step: the body is behind the riser): the edge is the
        believed end ``riser`` of ``surface`` (inside the sensed bracket: the last contact on
        ``surface`` and the point ``X`` where it was missed); the finger stays on ``lower`` where
        it landed when that is at least ``edge_margin`` and leg-clear past the edge, else it
        moves there (:meth:`_back_off` from the edge)."""
        bracket = (self.last_valid[surface], float(X))
        self.edges[(surface, "end")] = self.edges[(lower, "start")] = (float(riser), bracket)
        self.next_surface[surface] = lower
        z_a, z_b = float(tip[1]), float(low[1])
        self._decide(
            2,
            "step_down_found",
            f"finger {finger}: no contact at X = {X:.4f} at the height of surface {surface} "
            f"(Z = {z_a:.4f}): lowered onto surface {lower} at Z = {z_b:.4f} (a step down of "
            f"{z_a - z_b:.4f}); the riser is not touched (standing at its foot, the leg would "
            f"pass through the step with the body behind it): the edge of surface {surface} is "
            f"its believed end X = {riser:.4f}, in the sensed bracket [{bracket[0]:.4f}, "
            f"{bracket[1]:.4f}]; the finger stays on surface {lower} past it",
            finger,
            edge=float(riser),
            drop=z_a - z_b,
            lower_surface=lower,
        )
        d = self._leg_clear_distance(finger, stratum, lower, (riser, z_b), 1.0)
        if self.dir * (float(low[0]) - riser) >= d - LIMIT_TOLERANCE:
            return
        up = (float(low[0]), z_b + self.opt.gait_lift)
        self._run([self._tip_segment(stratum, finger, up, "probe: lift")])
        self._back_off(stratum, finger, lower, (riser, up[1]), "probe: past the edge", 1.0, d)

    def _leg_clear_landing(self, finger: str, stratum: str, surface: str, X: float) -> float | None:
        """The first ``X' >= X`` (in the direction of travel, every
        :data:`~stratopt.manipulation.surface_legs.LEG_SEARCH_STEP` up to
        :data:`~stratopt.manipulation.surface_legs.LEG_SEARCH_LENGTH`) past the end of
        ``surface`` where ``finger`` standing on the believed surface below is leg-clear
        (:meth:`_legs_clear`) with the reach and collision limits kept (a length limit is met by
        moving the body height first); ``X`` itself without legs or without a believed surface
        below, None when no such point exists."""
        if not self.model.has_legs:
            return X
        tip = self.model.tip(self.x, finger)
        for i in range(int(LEG_SEARCH_LENGTH / LEG_SEARCH_STEP) + 1):
            Xi = X + self.dir * i * LEG_SEARCH_STEP
            below = self._surfaces_under(surface, Xi, float(tip[1]))
            if not below:
                return X if i == 0 else None
            y = self._goal_for_tip(self.x, stratum, finger, (Xi, max(below)[0]))
            vals = self.model.limit_values(y)
            if any(v < 0 and self._limit_kind(k) != "length" for k, v in vals.items()):
                return None
            keep = self._corner_clearance(surface)
            if any(
                self._legs_clear(z, None, keep) for z in self._landing_heights(stratum, finger, y)
            ):
                return Xi
        return None

    def _landing_heights(self, stratum: str, finger: str, y: np.ndarray) -> list[np.ndarray]:
        """The landing posture ``y`` (the tip of ``finger`` on the surface below), or, where it
        breaks a length limit, ``y`` with the body height moved as the probe then moves it (by
        the largest shortfall to ``leg_margin``, down then up; the tip kept): the postures the
        landing may end in, for its leg check."""
        short = self._short_limits(y, self.opt.leg_margin)
        if not short:
            return [y]
        tip = self.model.tip(y, finger)
        need = max(self.opt.leg_margin - v for v in short.values())
        out = []
        for dc in (-need, need):
            z = self._goal_for_tip(self._palm_line("height", dc, y, stratum), stratum, finger, tip)
            if not self._short_limits(z, self.opt.leg_margin):
                out.append(z)
        return out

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
        bracket = (self.last_valid.get(surface, float(X)), float(X))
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
