"""Model B's steps 3 and 5 against the object (part of
:class:`~stratopt.manipulation.regrasp_steps.RegraspSteps`): the target, the route and the sequence
of relocations.

The target lies ``target_margin`` past the estimated corner (repaired for force closure when the
final grasp needs it); the route is direct, or goes around the corner or over the object (step 5,
:func:`~stratopt.manipulation.kit.strategies.first_free` in ``obstacle_strategy`` order), every
polyline checked against the believed object and the other fingers; a goal face not adjacent is
reached by a sequence of relocations (fewer corners first, then farther from the other fingers).
"""

from __future__ import annotations

import numpy as np

from stratopt.manipulation.driver import (
    RelocationError,
)
from stratopt.manipulation.kit.strategies import NoStrategyError, first_free
from stratopt.manipulation.tasks import OBSTACLE_STRATEGIES

PATH_SAMPLES = 60
"""Samples per straight motion when a path is checked against the object and the other finger."""

REPAIR_CANDIDATES = 401
"""Candidate contact points on a face when a force-closure target is repaired."""

CLEARANCE_TOLERANCE = 1e-9
"""A planned path point this far inside the object cuts it."""
TIE_DIGITS = 9
"""Decimals to which two routes' scores are compared (a tie below rounding goes clockwise:
the estimated pose carries rounding-level residues of the in-hand motions)."""


def _and(items) -> str:
    """``"a"``, ``"a and b"``, ``"a, b and c"``."""
    items = [str(i) for i in items]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


class ObjectRoutes:
    """Targets, routes and relocation sequences of model B's hooks (steps 3 and 5).

    A part of :class:`~stratopt.manipulation.regrasp_steps.RegraspSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

    def _path_problems(
        self, finger: str, path: list[tuple[np.ndarray, float]], moving: tuple[str, ...] = ()
    ) -> list[str]:
        """Check a polyline of (object-frame point, height) against the estimated object and the
        other fingers at their current points (except those ``moving`` with it); returns the
        reasons it fails (empty when it is fine)."""
        believed = self._believed_polygon()
        fixed = {f: self._q(f) for f in self._others(finger) if f not in moving}
        gap = self._gap
        out = []

        def clear_at(q, h):
            return max(believed.signed_distance(q), h)

        for (qa, ha), (qb, hb) in zip(path[:-1], path[1:], strict=True):
            # a segment that starts or ends at the object (a retraction, an approach) only must
            # not penetrate deeper than its end at the object (a sensed contact lies inside the
            # believed object by the estimate's error: fitted offsets on the believed normals);
            # any other segment keeps half the standoff distance
            end = min(clear_at(qa, ha), clear_at(qb, hb))
            touching = end < self.opts.standoff / 2
            need = (
                min(-CLEARANCE_TOLERANCE, end - CLEARANCE_TOLERANCE)
                if touching
                else (self.opts.standoff / 2)
            )
            for s in np.linspace(0.0, 1.0, PATH_SAMPLES):
                q = qa + s * (qb - qa)
                h = ha + s * (hb - ha)
                clear = clear_at(q, h)
                if clear < need:
                    out.append(f"cuts the object (clearance {clear:.4f} at {np.round(q, 4)})")
                    break
                near = [(f, float(np.linalg.norm(q - p))) for f, p in fixed.items()]
                near = [(f, d) for f, d in near if d < gap]
                if near:
                    out += [
                        f"collides with finger {f} (distance {d:.4f} < {gap:.4f})" for f, d in near
                    ]
                    break
        return list(dict.fromkeys(out))

    def _choose_target(self, finger: str, a: str, b: str) -> np.ndarray:
        """Step 3 target on face b: ``target_margin`` past the corner, repaired for force closure
        when the other finger is already on its goal face and the two faces admit force closure
        (the final grasp must hold; an intermediate grasp may rest on the palm)."""
        cname = self.belief.corner_name(a, b)
        cands = self._targets_on(a, b)
        naive = cands[0]
        holders = self._holders(finger)
        faces_after = {**self.faces, finger: b}
        opposite = (
            len(faces_after) == len(self.fingers)
            and all(faces_after[o] == self.run.goal[o] for o in holders)
            and self._can_close(faces_after.values())
        )
        margin = self._estimated_margin(faces_after, {finger: naive})
        with_ = _and(f"finger {o} on face {faces_after[o]}" for o in holders)
        self._decide(
            3,
            "target",
            f"target on face {b}: {self.opts.target_margin} past the estimated corner {cname} "
            f"at {np.round(naive, 5).tolist()} (object frame); estimated force-closure margin "
            f"with {with_}: {np.degrees(margin):.2f} deg",
            finger,
            target=naive.tolist(),
            margin=margin,
        )
        need = self.opts.min_force_closure_margin
        if not opposite or margin >= need:
            return naive
        margins = [self._estimated_margin(faces_after, {finger: c}) for c in cands]
        n_b = self._side_normal(a, b)
        keeps = [self._keeps_gap(finger, c, n_b) for c in cands]
        kept = [k for k, ok in enumerate(keeps) if ok and margins[k] >= need]
        k = int(np.argmax(margins))
        if margins[k] < need:
            raise RelocationError(
                f"no point of face {b} gives a force-closure grasp with "
                f"{_and(f'finger {o}' for o in holders)} "
                f"(best {np.degrees(margins[k]):.2f} deg)"
            )
        how = "the largest margin"
        if kept:  # among the closure points those the other fingers need not make room for
            k = max(kept, key=lambda j: margins[j])
            if not keeps[int(np.argmax(margins))]:
                best = float(np.max(margins))
                how = (
                    f"the largest margin keeping finger_gap + collision_margin {self._gap:.4f} "
                    f"from {_and(f'finger {o}' for o in self._others(finger))} (the best-margin "
                    f"point, {np.degrees(best):.2f} deg, lies closer)"
                )
        self._decide(
            3,
            "force_closure_repair",
            f"the target {np.round(naive, 4).tolist()} would lose force closure (margin "
            f"{np.degrees(margin):.2f} deg < {np.degrees(need):.2f}"
            f"): repaired by choosing the point of face {b} with {how}, "
            f"{np.round(cands[k], 5).tolist()} ({np.degrees(margins[k]):.2f} deg)",
            finger,
            rejected=naive.tolist(),
            rejected_margin=margin,
            target=cands[k].tolist(),
            margin=margins[k],
        )
        return cands[k]

    def _keeps_gap(self, finger: str, target: np.ndarray, n_b: np.ndarray) -> bool:
        """The target and its standoff point ``target + standoff n_b`` keep ``finger_gap +
        collision_margin`` from every other finger where it stands (no step-5 collision
        strategy needed to land there)."""
        standoff = target + n_b * self.opts.standoff
        return all(
            min(np.linalg.norm(target - q), np.linalg.norm(standoff - q)) >= self._gap
            for q in (self._q(o) for o in self._others(finger))
        )

    def _targets_on(self, a: str, b: str) -> list[np.ndarray]:
        """:data:`REPAIR_CANDIDATES` targets on face b (estimated line), from ``target_margin``
        past the estimated corner with face a to ``target_margin`` before b's believed end;
        the first is the default target."""
        corner = self._corner_estimate(self.belief.corner_name(a, b))
        along = self._along(a, b)
        length = 2 * self._believed_polygon().half_length(b)
        tm = self.opts.target_margin
        return [corner + along * tau for tau in np.linspace(tm, length - tm, REPAIR_CANDIDATES)]

    def _route(
        self, finger: str, a: str, b: str, target: np.ndarray, moving: tuple[str, ...] = ()
    ) -> tuple[list[tuple[np.ndarray, float]], str, np.ndarray, np.ndarray]:
        """Step 3/5 route of ``finger`` from its point on face a to the standoff point of
        ``target`` on face b: direct, or (when the direct motion cuts the estimated object) around
        the corner or over the object (``obstacle_strategy`` first); decisions recorded.

        Returns the polyline ``[(q, h), ...]``, its label, the standoff point and face b's normal.
        """
        n_a = self._estimated_normal(a)
        n_b = self._side_normal(a, b)
        standoff = target + n_b * self.opts.standoff
        h = -self.opts.grip_depth
        q0 = self._q(finger)
        direct = [(q0, h), (standoff, h)]
        problems = self._path_problems(finger, direct, moving)
        if not problems:
            return direct, "relocation (direct)", standoff, n_b
        corner = self._corner_estimate(self.belief.corner_name(a, b))
        lift = self.geometry.clearance + self.opts.lift_margin
        routes = {
            "around": [
                (q0, h),
                (q0 + n_a * self.opts.standoff, h),
                (corner + (n_a + n_b) * self.opts.standoff, h),
                (standoff, h),
            ],
            "over": [(q0, h), (q0, lift), (standoff, lift), (standoff, h)],
        }
        routes["pass"] = self._passing_route(finger, a, b, target)
        kinds = {
            "around": "obstacle_go_around",
            "over": "obstacle_lift_over",
            "pass": "obstacle_pass_finger",
        }
        first = self.opts.obstacle_strategy
        order = [first] + [k for k in OBSTACLE_STRATEGIES if k != first] + ["pass"]
        try:
            k, route = first_free(
                [(k, routes[k]) for k in order],
                lambda r: self._path_problems(finger, r, moving),
                lambda k, why: self._decide(
                    5, f"{kinds[k]}_rejected", f"{k}: {'; '.join(why)}", finger
                ),
            )
        except NoStrategyError:
            raise RelocationError(
                f"no route of finger {finger} onto face {b}: the direct motion "
                f"{'; '.join(problems)} and neither going around corner "
                f"{self.belief.corner_name(a, b)} nor lifting over the object nor passing the "
                f"other fingers at {self._pass_offset():.4f} from the faces is free"
            ) from None
        self._decide(
            5,
            kinds[k],
            f"the direct relocation of finger {finger} {'; '.join(problems)}: "
            + (
                "it goes around the corner at the standoff distance"
                if k == "around"
                else f"it is lifted to h = {lift:.3f} (clearance "
                f"{self.geometry.clearance}) and passes over the object"
                if k == "over"
                else f"it passes {_and(f'finger {o}' for o in self._passed(finger, a, b))} on the "
                f"outside, {self._pass_offset():.4f} from faces {a} and {b} (finger_gap + "
                f"collision_margin {self._gap:.4f} from a finger standing on them), around "
                f"corner {self.belief.corner_name(a, b)}"
            ),
            finger,
            rejected=problems,
            route=[[*q.tolist(), hh] for q, hh in route],
        )
        return route, f"relocation: {k}", standoff, n_b

    def _passed(self, finger: str, a: str, b: str) -> list[str]:
        """The fingers a passing route from face a to face b passes: those holding the object on
        face a or b (else every finger holding it)."""
        holders = self._holders(finger)
        return [o for o in holders if self.faces[o] in (a, b)] or holders

    def _pass_offset(self) -> float:
        """``D = max(standoff, finger_gap + collision_margin + standoff / 2)``: the distance from
        the faces at which a passing route runs (a finger standing on a face is at least ``D -
        standoff / 2`` beyond the gap from it)."""
        return max(self.opts.standoff, self._gap + self.opts.standoff / 2)

    def _passing_route(
        self, finger: str, a: str, b: str, target: np.ndarray
    ) -> list[tuple[np.ndarray, float]]:
        """Step 5: a route from face a to face b that passes the fingers holding the object on
        the outside, the lowered tip ``D`` (:meth:`_pass_offset`) from the faces.

        With ``n_a, n_b`` the estimated normals and ``c`` the estimated corner, the polyline
        runs ``q_0 -> q_0 + D n_a -> c + D (n_a + n_b) / (1 + n_a . n_b) -> target + D n_b ->
        target + standoff n_b``: out from face a, along it at distance D (every point of face a
        is at least D away, so a finger on it keeps the gap), round the corner at distance D from
        both lines (the point on the bisector), along face b at distance D and in to the
        standoff point. It is checked like any other route (:meth:`_path_problems`: the object
        and the gap to every finger on every leg)."""
        n_a = self._estimated_normal(a)
        n_b = self._side_normal(a, b)
        D = self._pass_offset()
        h = -self.opts.grip_depth
        q0 = self._q(finger)
        corner = self._corner_estimate(self.belief.corner_name(a, b))
        bisector = (n_a + n_b) / (1.0 + float(n_a @ n_b))
        return [
            (q0, h),
            (q0 + n_a * D, h),
            (corner + bisector * D, h),
            (target + n_b * D, h),
            (target + n_b * self.opts.standoff, h),
        ]

    def _chain(self, finger: str) -> list[str]:
        """Faces ``finger`` visits: ``[a, b]`` for adjacent faces; otherwise the sequence of
        relocations ``[a, m_1, ..., b]`` around the object, counter-clockwise or clockwise: the
        one with fewer corners, and on a tie the one whose corners lie farther from the other
        finger (the smallest distance of its believed corners; decision
        ``relocation_sequence``)."""
        P = self.belief
        a, b = self.faces[finger], self.run.goal[finger]
        if a == b:
            return [a]
        if P.adjacent(a, b):
            return [a, b]
        others = self._others(finger)
        q_others = [self._q(f) for f in others]
        paths = {}
        for step in (P.next_face, P.previous_face):
            path = [a]
            while path[-1] != b:
                path.append(step(path[-1]))
            paths[path[1]] = path
        shortest = min(len(p) for p in paths.values())
        scores = {
            m: min(
                float(np.linalg.norm(P.corner(P.corner_name(u, v)) - q))
                for u, v in zip(path[:-1], path[1:], strict=True)
                for q in q_others
            )
            for m, path in paths.items()
            if len(path) == shortest
        }
        m = max(
            reversed(list(scores)), key=lambda k: round(scores[k], TIE_DIGITS)
        )  # tie: clockwise
        path = paths[m]
        corners = [P.corner_name(u, v) for u, v in zip(path[:-1], path[1:], strict=True)]
        via = [k for k in paths if k != m][0]
        relation = "opposite" if P.antiparallel(a) == [b] else "not adjacent to"
        self._decide(
            5,
            "relocation_sequence",
            f"finger {finger}: goal face {b} is {relation} face {a} (no common corner): a "
            f"sequence of relocations {' -> '.join(path)} across corners "
            f"{', '.join(corners[:-1])} and {corners[-1]} (the corners of face"
            f"{'s' if len(path) > 3 else ''} {', '.join(path[1:-1])} keep "
            f"{scores[m]:.4f} from finger{'s' if len(others) > 1 else ''} {_and(others)}; via "
            f"face {via}: "
            + (
                f"{min(scores.values()):.4f})"
                if via in scores
                else f"{len(paths[via]) - 1} corners)"
            ),
            finger,
            sequence=path,
            distances=scores,
        )
        return path
