"""Model B's step 5 for finger collisions and the limits of free motions (part of
:class:`~stratopt.manipulation.regrasp_steps.RegraspSteps`).

A planned motion keeps ``finger_gap`` between every pair of tips (the distance of synchronous
straight motions minimised exactly) and the reach at its ends; a relocation that would come within
``finger_gap + collision_margin`` of another finger is resolved by ``collision_strategy``:
alternate (the blocking finger gaits away first), simultaneous (both fingers through ``S_0`` on a
schedule keeping them apart) or auto (:func:`~stratopt.manipulation.kit.strategies.first_working`).
"""

from __future__ import annotations

import numpy as np

from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
    RelocationError,
)
from stratopt.manipulation.kit.sensing import turn as _turn
from stratopt.manipulation.kit.strategies import NoStrategyError, first_working
from stratopt.manipulation.regrasp import (
    grasp_pairs,
    rotation,
)

MAX_SCHEDULE_DELAY = 3
"""Legs by which the second finger's route may be delayed in a simultaneous relocation."""


class FingerCollisions:
    """Finger collisions (step 5) and the finger-gap and reach checks of model B's free motions.

    A part of :class:`~stratopt.manipulation.regrasp_steps.RegraspSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

    def _blocker(self, finger: str, target: np.ndarray) -> str:
        """The finger in contact nearest to ``target`` (the one a step-5 strategy moves)."""
        return min(self._holders(finger), key=lambda f: float(np.linalg.norm(self._q(f) - target)))

    def _alternate(self, finger: str, target: np.ndarray, problems: list[str]) -> None:
        """Step 5 (collision): the blocking finger (:meth:`_blocker`) gaits away on its own face
        first, until it keeps ``finger_gap + collision_margin`` from the target and from the
        direct path to it, and from every other finger."""
        other = self._blocker(finger, target)
        face = self.faces[other]
        t = self.belief.tangent(face)
        gap = self._gap
        q = self._q(other)
        s0 = float(t @ q)
        sign = -np.sign(float(t @ (target - q))) or 1.0
        believed = self._believed_polygon()
        centre = believed.centre(face)
        L = believed.half_length(face) - self.geometry.corner_margin
        # plan the gait points first (estimated face line), so that a failure leaves no motion
        n_est = self._estimated_normal(face)
        t_est = _turn(n_est)
        off = self._face_offset(face)
        q_finger = self._q(finger)
        a = self.faces[finger]
        chain = self.chains[finger]
        b = chain[chain.index(a) + 1]
        approach = target + self._side_normal(a, b) * self.opts.standoff

        def blocks(q: np.ndarray) -> bool:
            """``q`` is within ``gap`` of the target or of the direct path to its standoff."""
            d = self._segment_min_distance(q_finger, approach, q, q)
            return bool(np.linalg.norm(q - target) < gap or d < gap)

        points, s = [], s0
        q_s = self._q(other)
        while blocks(q_s):
            s += sign * self.opts.scan_spacing
            if abs(s - centre) > L - self.opts.scan_spacing / 2:
                raise RelocationError(
                    f"alternate: finger {other} cannot move far enough along face {face} from "
                    f"finger {finger}'s target (the face ends at |s| = {L:.4f}; the target needs "
                    f"{gap:.4f} of clearance)"
                )
            q_s = n_est * off + t_est * s
            for f in self._others(other):
                d = float(np.linalg.norm(q_s - self._q(f)))
                if d < gap:
                    raise RelocationError(
                        f"alternate: moving finger {other} away along face {face} brings it "
                        f"within {d:.4f} < {gap:.4f} of finger {f}"
                    )
            points.append(s)
        self._decide(
            5,
            "collision_alternate",
            f"relocating finger {finger} {'; '.join(problems)}: finger {other} is moved away "
            f"on face {face} first (alternation, {len(points)} gait step(s))",
            other,
            problems=problems,
        )
        for s in points:
            if self._gait_to(other, face, s, f"alternate {face}") != "contact":
                raise RelocationError(f"finger {other} lost its face during the alternation")

    def _pending(self, finger: str) -> str | None:
        """The face ``finger`` relocates to next (adjacent to its face), or None."""
        a, b = self.faces.get(finger), self.run.goal[finger]
        if a is None or a == b:
            return None
        return b if self.belief.adjacent(a, b) else None

    def _resolve_collision(self, finger: str, target: np.ndarray, problems: list[str]) -> bool:
        """Step 5, finger collision, by ``collision_strategy`` (:data:`COLLISION_STRATEGIES`).

        Returns True when a simultaneous relocation completed the relocation of both fingers,
        False when the other finger was moved away (alternation) and ``finger`` is still to move.
        Raises when no strategy works, naming what blocked each.
        """
        other = self._blocker(finger, target)
        strategy = self.opts.collision_strategy

        def attempt(k: str) -> bool:
            if k == "simultaneous":
                self._simultaneous(finger, other, problems)
                return True
            self._alternate(finger, target, problems)
            return False

        if strategy == "alternate":
            return attempt(strategy)
        why_not = (
            None
            if self._pending(other) is not None
            else f"simultaneous: finger {other} has no relocation to an adjacent face (goal "
            f"face {self.run.goal[other]}, now on {self.faces[other]})"
        )
        if strategy == "simultaneous":
            if why_not:
                raise RelocationError(
                    f"relocating finger {finger} {'; '.join(problems)}; {why_not}"
                )
            return attempt(strategy)
        # auto: simultaneous when the blocking finger must relocate too, else alternate
        order = ["simultaneous", "alternate"] if why_not is None else ["alternate"]
        try:
            return first_working(
                order,
                attempt,
                lambda k, exc: self._decide(5, f"collision_{k}_failed", str(exc), finger),
            )
        except NoStrategyError as exc:
            attempts = ([why_not] if why_not else []) + list(exc.reasons.values())
            raise RelocationError(
                f"no step-5 strategy resolves the collision of finger {finger} with finger "
                f"{other} ({'; '.join(problems)}): " + "; ".join(attempts)
            ) from None

    def _simultaneous_targets(
        self, first: str, second: str, a: dict[str, str], b: dict[str, str]
    ) -> tuple[dict[str, np.ndarray], float]:
        """Targets of a simultaneous relocation: ``first`` ``target_margin`` past its corner,
        ``second`` the point of its face that keeps the gap and, when the goal faces are opposite,
        gives the largest estimated force-closure margin (otherwise the nearest to its corner)."""
        gap = self._gap
        fixed = [self._q(f) for f in self.fingers if f not in (first, second)]
        t1 = self._targets_on(a[first], b[first])[0]
        faces_after = {**self.faces, **b}
        opposite = self._can_close(faces_after.values())
        best, best_score = None, -np.inf
        for k, c in enumerate(self._targets_on(a[second], b[second])):
            if min(np.linalg.norm(c - p) for p in [t1, *fixed]) < gap:
                continue
            score = self._estimated_margin(faces_after, {first: t1, second: c}) if opposite else -k
            if score > best_score:
                best, best_score = c, score
        if best is None:
            raise RelocationError(
                f"simultaneous: no point of face {b[second]} keeps finger {second} "
                f"{gap:.4f} from finger {first}'s target on face {b[first]}"
            )
        margin = self._estimated_margin(faces_after, {first: t1, second: best})
        if opposite and margin < self.opts.min_force_closure_margin:
            raise RelocationError(
                f"simultaneous: the best target pair on faces {b[first]}, {b[second]} has "
                f"estimated margin {np.degrees(margin):.2f} deg < "
                f"{np.degrees(self.opts.min_force_closure_margin):.2f}"
            )
        return {first: t1, second: best}, margin

    @staticmethod
    def _segment_min_distance(p0, p1, q0, q1) -> float:
        """Smallest ``|p(s) - q(s)|`` for ``s`` in [0, 1] of two synchronous straight motions."""
        r0, dr = (
            np.asarray(p0) - np.asarray(q0),
            (np.asarray(p1) - np.asarray(q1)) - (np.asarray(p0) - np.asarray(q0)),
        )
        den = float(dr @ dr)
        s = 0.0 if den == 0.0 else float(np.clip(-(r0 @ dr) / den, 0.0, 1.0))
        return float(np.linalg.norm(r0 + s * dr))

    def _schedule(
        self, routes: dict[str, list], order: tuple[str, str], approach: dict[str, np.ndarray]
    ) -> tuple[list[dict[str, tuple[np.ndarray, float]]], int, float]:
        """Synchronous legs of a simultaneous relocation keeping the fingers apart.

        ``first`` lifts off alone, then ``second``; the remaining waypoints are run together leg by
        leg (the shorter route waits at its end), ``second`` delayed by 0 to
        :data:`MAX_SCHEDULE_DELAY` legs; then ``first`` approaches its target, then ``second``.
        The distance of two synchronous straight motions is minimised exactly. Returns the legs
        (each ``{finger: (q, h)}`` of the fingers that move), the delay and the minimum distance.
        """
        first, second = order
        gap = self._gap
        worst = np.inf
        for delay in range(MAX_SCHEDULE_DELAY + 1):
            r1 = routes[first][1:]
            r2 = [routes[second][1]] * delay + routes[second][1:]
            n = max(len(r1), len(r2))
            r1 = r1 + [r1[-1]] * (n - len(r1))
            r2 = r2 + [r2[-1]] * (n - len(r2))
            legs = [{first: routes[first][1]}, {second: routes[second][1]}]
            legs += [{first: r1[k], second: r2[k]} for k in range(1, n)]
            legs += [
                {first: (approach[first], -self.opts.grip_depth)},
                {second: (approach[second], -self.opts.grip_depth)},
            ]
            pos = {first: routes[first][0][0], second: routes[second][0][0]}
            dmin = np.inf
            for leg in legs:
                new = {f: leg[f][0] if f in leg else pos[f] for f in pos}
                dmin = min(
                    dmin,
                    self._segment_min_distance(pos[first], new[first], pos[second], new[second]),
                )
                pos = new
            worst = dmin if delay == 0 else worst
            if dmin >= gap:
                return legs, delay, dmin
        raise RelocationError(
            f"simultaneous: every schedule of fingers {first} and {second} (delays 0 to "
            f"{MAX_SCHEDULE_DELAY}) brings them within {worst:.4f} < {gap:.4f}"
        )

    def _simultaneous(self, first: str, second: str, problems: list[str]) -> None:
        """Step 5 (finger collision): relocate both fingers at once through ``S_0`` (no finger in
        contact, the object resting on the palm), keeping ``finger_gap + collision_margin``.

        Everything is planned (targets, routes, schedule) before any motion, so a failure leaves
        the plan unchanged. Then both new faces are scanned (step 4).
        """
        a = {f: self.faces[f] for f in (first, second)}
        b = {f: self.run.goal[f] for f in (first, second)}
        for f in (first, second):
            if not self.belief.adjacent(a[f], b[f]):
                raise RelocationError(
                    f"simultaneous: finger {f} relocates from face {a[f]} to the non-adjacent "
                    f"face {b[f]}"
                )
        targets, margin = self._simultaneous_targets(first, second, a, b)
        routes, hows, standoffs, normals = {}, {}, {}, {}
        n_decisions = len(self.decisions)
        try:
            for f in (first, second):
                routes[f], hows[f], standoffs[f], normals[f] = self._route(
                    f, a[f], b[f], targets[f], moving=(first, second)
                )
            legs, delay, dmin = self._schedule(routes, (first, second), standoffs)
        except RelocationError:
            del self.decisions[n_decisions:]
            raise
        self._decide(
            5,
            "collision_simultaneous",
            f"relocating finger {first} {'; '.join(problems)}: fingers {first} and {second} are "
            f"relocated simultaneously (faces {a[first]} -> {b[first]} and {a[second]} -> "
            f"{b[second]}) through S_0, the object resting on the palm; {len(legs)} legs, finger "
            f"{second} delayed by {delay} leg(s), min finger distance {dmin:.4f} >= "
            f"{self._gap:.4f}; estimated final "
            f"margin {np.degrees(margin):.2f} deg",
            first,
            other=second,
            problems=problems,
            targets={f: t.tolist() for f, t in targets.items()},
            routes={f: [[*q.tolist(), hh] for q, hh in r] for f, r in routes.items()},
            delay=delay,
            min_distance=dmin,
        )
        moves = legs[:-2]
        for k, leg in enumerate(moves):
            for f in leg:
                self._release(f)
            label = "relocation: simultaneous" + (": lift-off" if k < 2 else "")
            self._move_both(leg, label)
        points = {
            f: self._land(f, b[f], standoffs[f], normals[f], "relocation: simultaneous approach")
            for f in (first, second)
        }
        for f in (first, second):
            self._relocated(f, a[f], b[f], points[f], f"simultaneous {hows[f]}")
        for f in (first, second):
            self._scan_new_face(f, b[f], a[f])

    def _limit_problem(
        self, starts: dict[str, np.ndarray], ends: dict[str, np.ndarray]
    ) -> tuple[str, str] | None:
        """``(limit, why)`` the synchronous straight motions of the tips from ``starts`` to ``ends`` (palm
        frame, every finger) would break a limit, or None: the smallest distance of every pair of
        tips over the motion (exact for straight synchronous motions) against ``finger_gap``, and
        ``|p_i| <= reach`` at the ends (a disc is convex: the ends bound the segment)."""
        g = self.geometry
        d = min(
            self._segment_min_distance(starts[i], ends[i], starts[j], ends[j])
            for i, j in grasp_pairs(self.fingers)
        )
        if d < g.finger_gap - LIMIT_TOLERANCE:
            return (
                "finger_gap",
                f"would bring the fingers {d:.4f} apart (finger_gap {g.finger_gap})",
            )
        for f in self.fingers:
            r = float(np.linalg.norm(ends[f]))
            if r > g.reach + LIMIT_TOLERANCE and r > float(np.linalg.norm(starts[f])):
                return (
                    "reach",
                    f"would take finger {f} {r:.4f} from the palm origin (reach {g.reach})",
                )
        return None

    def _safe_depth(self, finger: str, q: np.ndarray, n: np.ndarray, depth: float) -> float:
        """How far (at most ``depth``) ``finger`` may go from the object-frame point ``q`` along
        ``-n`` before it comes within ``finger_gap`` of the other finger (where it is): with
        ``r = p(q) - p_other`` and the palm-frame direction ``N = R(th_o) n``, the first root of
        ``|r - N t|^2 = gap^2``, ``t_1 = r.N - sqrt((r.N)^2 - |r|^2 + gap^2)``, when it lies in
        ``[0, depth]`` (less :data:`LIMIT_TOLERANCE`); a guarded approach stops there. With
        several other fingers: the smallest such depth."""
        m = self.model
        _, th = m.object_pose(self.x)
        N = rotation(th) @ np.asarray(n, dtype=float)
        gap = self.geometry.finger_gap
        for other in self._others(finger):
            r = m.to_palm(self.x, q) - m.tip(self.x, other)
            if float(r @ r) < gap**2:
                return 0.0
            rn = float(r @ N)
            disc = rn**2 - float(r @ r) + gap**2
            t1 = rn - float(np.sqrt(disc)) if disc > 0.0 else -1.0
            if t1 >= 0.0:
                depth = min(depth, t1 - LIMIT_TOLERANCE)
        return depth

    def _path_blocked(self, legs: list[dict[str, np.ndarray]]) -> tuple[str, str] | None:
        """:meth:`_limit_problem` of successive synchronous straight legs, each ``{finger:
        object-frame point}`` (the object at rest; the other fingers where they are); nothing is
        executed."""
        pos = {f: self.model.tip(self.x, f) for f in self.fingers}  # every tip p_i (palm frame)
        for leg in legs:
            new = {**pos, **{f: self.model.to_palm(self.x, q) for f, q in leg.items()}}
            why = self._limit_problem(pos, new)
            if why:
                return why
            pos = new
        return None
