"""Model A's step 0 (part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`): the up-front
refusals before any motion.

From the declared terrain (the prior) the route of every finger to its goal surface is followed
every :data:`TARGET_STEP`: a gap, a surface steeper than ``max_slope`` (the friction coefficient
assumed), two surfaces meeting at one height, a bump no posture lifts over, a rise or a drop no body
height within :data:`MAX_HEIGHT_CHANGE` makes reachable are refused (status ``refused``); a palm
system failing the rank condition stops the run (``not_controllable``).
"""

from __future__ import annotations

import numpy as np

from stratopt.errors import NotControllableError
from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
    NOT_CONTROLLABLE,
    REFUSED,
    RelocationError,
    start_stratum,
)
from stratopt.manipulation.kit.sensing import Bracket

TARGET_STEP = 0.01
"""Resolution of the search for a valid target point on a surface."""

PROBE_MAX_HEIGHT = 10.0
"""Largest height a finger slides up along an obstacle while probing it."""

ROUTE_LENGTH = 10.0
"""Length of terrain ahead of a finger searched for its goal surface by the up-front checks."""

ROUTE_PROBE = 1e-6
"""Height above a surface point at which the up-front checks test that it is not covered."""

JOINT_TOLERANCE = 1e-6
"""Largest distance of two surfaces' line crossing from both domain bounds for a joint without a
riser (:meth:`SurfaceSteps._kink`)."""

HEIGHT_STEP = 0.01
"""Resolution of the body height change searched for a target point (step 5, length limit)."""

MAX_HEIGHT_CHANGE = 0.5
"""Largest body height change searched for a target point."""


class RouteChecks:
    """Step 0 of model A's hooks: the route of each finger and the refusals before any motion.

    A part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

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
            full = self.route(finger)
            route = self._skip_gaps(finger, full)
            position = {name: k for k, (name, _, _) in enumerate(full)}
            for (a, ha, _), (b, hb, X) in zip(route, route[1:], strict=False):
                across = position[b] - position[a] > 1  # a gap between them, stepped over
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
                if hb == ha and not across:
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

    def _is_gap(self, finger: str, here: float, below: float) -> bool:
        """A surface at height ``below`` met after one at ``here`` is a gap's floor: lower, and
        out of reach of every posture from the surface before it (:meth:`_climbable`)."""
        return below < here and bool(self._climbable(finger, below - here))

    def _skip_gaps(
        self, finger: str, route: list[tuple[str, float, float]]
    ) -> list[tuple[str, float, float]]:
        """The route with every gap left out: a surface lower than both its neighbours and out
        of reach below the one before it (:meth:`_is_gap`), which the fingers step over from the
        surface before to the one after. A gap wider than a stride is refused (status
        :data:`REFUSED`): its width (where the far surface is met minus where the floor is) plus
        ``edge_margin`` on either side must lie within the spread of the two fingers' reach
        (:meth:`max_stride`)."""
        out = list(route[:1])
        i = 1
        while i < len(route):
            (_, ha, _), (b, hb, Xb) = out[-1], route[i]
            if i + 1 < len(route) and hb < route[i + 1][1] and self._is_gap(finger, ha, hb):
                _, _, Xc = route[i + 1]
                width = abs(Xc - Xb)
                stride = self.max_stride(finger)
                if width + 2 * self.opt.edge_margin > stride + LIMIT_TOLERANCE:
                    raise RelocationError(
                        f"not supported: a gap {width:.4f} wide at X = {Xb:.4f} (surface {b}, "
                        f"Z = {hb:.4f}, out of reach below) on finger {finger}'s route is wider "
                        f"than any stride: width + 2 edge_margin = "
                        f"{width + 2 * self.opt.edge_margin:.4f} > {stride:.4f}, the spread of "
                        "the fingers' reach (reach_margin kept)",
                        REFUSED,
                    )
                i += 1
                continue
            out.append(route[i])
            i += 1
        return out

    def _reach_offsets(self, finger: str) -> tuple[float, float]:
        """The tip of ``finger`` along ``X`` relative to the body point: the smallest and the
        largest offset within its reach limits with ``reach_margin`` (from the start posture,
        its own inputs, every :data:`TARGET_STEP`)."""
        common = self._free_stratum(finger)
        tip = self.model.tip(self.x, finger)
        b = float(self.model.body_point(self.x)[0]) if self.model.has_legs else 0.0
        out = []
        for sign in (-1.0, 1.0):
            d = 0.0
            for _ in range(int(ROUTE_LENGTH / TARGET_STEP)):
                y = self._goal_for_tip(
                    self.x, common, finger, (tip[0] + sign * (d + TARGET_STEP), tip[1])
                )
                vals = self.model.limit_values(y)
                if any(
                    v < self.opt.reach_margin - LIMIT_TOLERANCE
                    for k, v in vals.items()
                    if self._limit_kind(k) == "reach"
                ):
                    break
                d += TARGET_STEP
            out.append(float(tip[0]) + sign * d - b)
        return out[0], out[1]

    def max_stride(self, finger: str) -> float:
        """The widest span from another finger's tip to ``finger``'s in the direction of travel
        that the reach limits allow (:meth:`_reach_offsets`): ``finger`` at its farthest offset
        ahead, the other at its farthest behind."""
        lo, hi = self._reach_offsets(finger)
        ahead = hi if self.dir > 0 else -lo
        others = [f for f in self.model.finger_names if f != finger]
        if not others:
            return float("inf")
        behind = []
        for f in others:
            lo_f, hi_f = self._reach_offsets(f)
            behind.append(-lo_f if self.dir > 0 else hi_f)
        return float(ahead + max(behind))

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
