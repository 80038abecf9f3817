"""Model B's hooks of the one driver (:class:`RegraspSteps`): the regrasp across an edge.

The driver (:class:`~stratopt.manipulation.driver.RelocationDriver`) runs the loop and records the
decisions; docs/relocation.md ("Hooks") describes each step and decision. With two or three
fingers, "the other finger" is every other finger (a step-5 strategy moves the nearest one).

1. **palm**: forward-Hall LS of the carrier to ``palm_goal`` when every finger holds the object in
   force closure (estimated margin >= ``min_force_closure_margin``); ``manipulate``: an in-hand
   object twist (contact points fixed in the object frame).
2. **scan**: lift-and-place gait on the finger's face (retract ``gait_lift``, slide, guarded
   approach along ``-n_est``), ``corner_probes`` bisection probes of the corner, total least
   squares lines ``n . q = d``; a corner of two fitted faces is their lines' intersection.
3. **relocate** across the estimated corner to ``target_margin`` past it on the adjacent face
   (``force_closure_repair``: the face point of largest estimated margin).
4. **loop**: scan the new face; ``need_information`` (probes stopped at ``reach``): an in-hand
   translation towards the palm and a rescan.
5. **obstacle / collision**: a lowered tip keeps ``standoff / 2`` from the estimated object and
   ``finger_gap + collision_margin`` from the other fingers (go around / lift over; alternate /
   simultaneous).
6. **stop**: every finger on its goal face, the final grasp in force closure.
"""

from __future__ import annotations

import numpy as np

from stratopt.manipulation.contract import register_steps, stratum_label
from stratopt.manipulation.driver import (
    NOT_CONTROLLABLE,
    REFUSED,
    RelocationDriver,
    RelocationError,
    RelocationSteps,
)
from stratopt.manipulation.estimate import PoseEstimate
from stratopt.manipulation.kit.motion import contact_event, palm_step, straight_segment
from stratopt.manipulation.kit.sensing import (
    MIN_LINE_BASELINE,
    Bracket,
)
from stratopt.manipulation.kit.sensing import turn as _turn
from stratopt.manipulation.palm import PalmPlanner
from stratopt.manipulation.regrasp import (
    REGRASP_KIND,
    Polygon,
    finger_inputs,
    grasp_pairs,
    rotation,
)
from stratopt.manipulation.regrasp_belief import GOAL_CANDIDATES, FaceEstimate, ObjectBelief
from stratopt.manipulation.regrasp_collision import FingerCollisions
from stratopt.manipulation.regrasp_routes import ObjectRoutes, _and
from stratopt.manipulation.tasks import RegraspOptions, RegraspTask
from stratopt.plan import Segment

DWELL = 0.1
"""Duration of the zero-input segment that marks a contact made (a stratum switch)."""
MAX_PROBE_EXTENSIONS = 5
"""How often the first corner probe is moved further out when it still touches the face."""
NORMAL_SIGMA_LIMIT = float(np.radians(1.0))
"""Step 4: the largest standard deviation of a scanned face's normal angle a relocation may rely
on (the next motion's direction is turned from it); above it the finger senses more points."""
MAX_EXTRA_POINTS = 6
"""Extra scan points per face that step 4 may add to bring the normal's uncertainty down."""
MIN_MOTION = 1e-12
"""A planned free motion shorter than this is none (the flow leaves rounding-level residues)."""


def _tip_distance(d: np.ndarray) -> float:
    """The distance a tip motion ``d = (dp, dh)`` covers at the speed: the larger of the palm-frame
    displacement and the height change."""
    return max(float(np.linalg.norm(d[:2])), abs(float(d[2])))


def _fixed(value: float) -> str:
    """``value`` with 6 decimals, never ``-0.000000`` (a fitted normal's zero component is +-1e-17
    from one integrator to another)."""
    return f"{round(float(value), 6) + 0.0:.6f}"


class MotionBlockedError(RelocationError):
    """A planned free motion would break a limit (``limit``: ``finger_gap`` or ``reach``); it was
    not executed."""

    def __init__(self, message: str, limit: str = "finger_gap") -> None:
        super().__init__(message)
        self.limit = limit


# ---------------------------------------------------------------------- hooks
@register_steps(REGRASP_KIND, task=RegraspTask)
class RegraspSteps(FingerCollisions, ObjectRoutes, ObjectBelief, RelocationSteps):
    """Model B's hooks of the driver (module docstring) on a :class:`RegraspModel`."""

    def __init__(self, driver: RelocationDriver) -> None:
        super().__init__(driver)
        self.run: RegraspTask = self.task
        self.opts: RegraspOptions = self.run.options
        self.geometry = self.model.geometry
        self.belief: Polygon = self.run.belief
        """The believed object (the planner's prior; faces named as the true object's)."""
        self.fingers = self.model.finger_names
        self.faces = dict(sorted(self.run.start_faces.items()))
        self.face_est: dict[str, FaceEstimate] = {}
        self.corners: dict[str, dict] = {}
        self.chains: dict[str, list[str]] = {}
        self.palm_result = None
        self.unprobed: dict[str, tuple[str, str, str, np.ndarray]] = {}
        """Corners whose probes stopped at the reach limit: ``(finger, face, towards, the
        farthest probe point in the palm frame)`` (step 4: move the object and scan again)."""
        self.rescan: tuple[str, str, str, np.ndarray] | None = None
        self.retried: set[str] = set()
        self.epoch = 0
        self.pose: PoseEstimate | None = None
        self._closure: dict[tuple[str, str, float], tuple[float, list[np.ndarray]]] = {}

    # --------------------------------------------------------------- bookkeeping
    def stratum(self) -> str:
        return stratum_label(self.faces)

    def assignment(self) -> dict[str, str]:
        return dict(self.faces)

    def _others(self, finger: str) -> list[str]:
        """The fingers other than ``finger``."""
        return [f for f in self.fingers if f != finger]

    def _holders(self, finger: str) -> list[str]:
        """The other fingers in contact (those that hold the object while ``finger`` moves)."""
        return [f for f in self._others(finger) if f in self.faces]

    @property
    def _gap(self) -> float:
        """``finger_gap + collision_margin``: the distance a planned finger keeps from another."""
        return self.geometry.finger_gap + self.opts.collision_margin

    def _q(self, finger: str) -> np.ndarray:
        return self.model.to_object(self.x, self.model.tip(self.x, finger))

    def _move(self, finger: str, q_target: np.ndarray, h_target: float, label: str) -> None:
        """Straight free motion of ``finger`` to the object-frame point ``q_target`` at height
        ``h_target`` (the other finger in contact, the object at rest)."""
        self._move_both({finger: (q_target, h_target)}, label)

    def _release(self, finger: str) -> None:
        self.faces.pop(finger, None)

    def _dwell(self, label: str) -> None:
        contact_event(self, self.stratum(), label, DWELL)

    def _grasp_label(self) -> str:
        """``held`` when the estimated margin exceeds its uncertainty (:meth:`_margin_doubt`),
        else the object rests on the palm (the plan's check verifies a ``held`` label)."""
        if self._estimated_margin() > self._margin_doubt():
            return "held: grasp in force closure"
        return "contact: object rests on the palm"

    # --------------------------------------------------------------- sensing
    def _approach(
        self,
        finger: str,
        face: str,
        q_start: np.ndarray,
        n_est: np.ndarray,
        label: str,
        depth: float | None = None,
    ):
        """Guarded approach from ``q_start`` along ``-n_est`` (object frame of the estimate) for
        at most ``depth`` (default ``standoff + probe_depth``): the touch sensor stops the tip at
        the first touch of the true object (:meth:`TouchSensor.approach_depth`).

        The touched face is the one whose estimated normal is nearest the sensed normal
        (:meth:`_identify`). Returns ``("contact", q)`` (a valid contact on ``face``: the finger
        is now on it), ``("touch", q)`` (touched the object where no valid contact exists: another
        face, or within ``corner_margin`` of a corner) or ``("miss", q)``.
        """
        if depth is None:
            depth = self.opts.standoff + self.opts.probe_depth
        m = self.model
        start = m.to_palm(self.x, q_start)
        direction = -(rotation(m.object_pose(self.x)[1]) @ np.asarray(n_est, dtype=float))
        hit_t = self.drv.sensor.approach_depth(start, direction, depth)
        h = -self.opts.grip_depth
        if hit_t is None:
            self._move(finger, q_start - n_est * depth, h, label + " (miss)")
            return "miss", self._q(finger)
        self._move(finger, q_start - n_est * hit_t, h, label)
        touch = self.drv.sensor.touch(finger)
        hit_face = self._identify(touch.normal)
        q = self._q(finger)
        if hit_face == face and touch.valid:
            self.faces[finger] = face
            self.faces = dict(sorted(self.faces.items()))
            self._sense(finger, face, touch, "contact")
            self._dwell(self._grasp_label())
            return "contact", q
        self._sense(finger, hit_face, touch, "touch")
        return "touch", q

    def _identify(self, normal_palm: np.ndarray) -> str:
        """The face whose estimated outward normal (object frame) is nearest the sensed normal
        (palm frame, turned into the object frame of the estimate)."""
        n = rotation(self.model.object_pose(self.x)[1]).T @ np.asarray(normal_palm, dtype=float)
        return max(self.belief.faces, key=lambda a: float(self._estimated_normal(a) @ n))

    def _land(self, finger: str, face: str, q_start: np.ndarray, n: np.ndarray, label: str):
        """:meth:`_approach` that must end in a valid contact on ``face`` (the run stops
        otherwise); returns the contact point."""
        outcome, q = self._approach(finger, face, q_start, n, label)
        if outcome != "contact":
            raise RelocationError(
                f"finger {finger} found no valid contact on face {face} ({outcome})"
            )
        return q

    def _sense(self, finger: str, face: str, touch, kind: str) -> None:
        """Record a sensed contact (a :class:`~stratopt.manipulation.world.Touch`): the sensed
        palm-frame point, the same point in the object frame of the estimate and the pose epoch
        (the object's pose in the palm frame changes only by an in-hand twist)."""
        palm_point = np.asarray(touch.point, dtype=float)
        q = self.model.to_object(self.x, palm_point)
        self.drv.record_contact(
            finger, kind, q, face, palm_point=palm_point.tolist(), epoch=self.epoch
        )

    def _face_contacts(self, face: str) -> list:
        """The object-frame points of the contacts sensed on ``face``."""
        return [c.point for c in self.contacts if c.surface == face and c.kind == "contact"]

    # --------------------------------------------------------------- step 2
    def _gait_to(self, finger: str, face: str, s: float, label: str) -> str:
        """Lift-and-place gait of ``finger`` on ``face`` to tangential coordinate ``s``."""
        n = self._estimated_normal(face)
        t = _turn(n)
        q0 = self._q(finger)
        off = self._face_offset(face)
        q_ret = q0 + n * (off + self.opts.gait_lift - float(n @ q0))
        q_slide = n * (off + self.opts.gait_lift) + t * s
        depth = self._safe_depth(finger, q_slide, n, self.opts.standoff + self.opts.probe_depth)
        if depth < self.opts.gait_lift:
            raise MotionBlockedError(
                f"{label}: the approach would bring finger {finger} within finger_gap "
                f"{self.geometry.finger_gap} of the other finger before the expected face"
            )
        why = self._path_blocked([{finger: q} for q in (q_ret, q_slide, q_slide - n * depth)])
        if why:
            raise MotionBlockedError(f"{label}: {why[1]}", why[0])
        self._release(finger)
        try:
            self._move(finger, q_ret, -self.opts.grip_depth, f"{label}: retract")
            self._move(finger, q_slide, -self.opts.grip_depth, f"{label}: slide")
            # the approach starts at the gait's lift distance; extend it to the standoff geometry
            return self._approach(finger, face, q_slide, n, f"{label}: approach", depth)[0]
        except MotionBlockedError as exc:  # the guarded approach went past the expected face
            raise RelocationError(
                f"{exc}; finger {finger} is off its face: the run stops"
            ) from None

    def _scan(self, finger: str, face: str, towards: str, step: int = 2) -> None:
        """Step 2 on ``face`` towards the corner with face ``towards``; back to the grasp point."""
        P = self.belief
        sigma = 1.0 if towards == P.next_face(face) else -1.0
        s_end = P.interval(face)[1 if sigma > 0 else 0]
        q_home = self._q(finger)
        n = P.normal(face)
        t = P.tangent(face)
        s_home = float(t @ q_home)
        s_last = s_home
        placed = 0
        for k in range(1, self.opts.scan_points + 1):
            s = s_home + sigma * k * self.opts.scan_spacing
            if sigma * s > sigma * s_end - self.geometry.corner_margin - self.opts.scan_spacing / 2:
                self._decide(
                    step,
                    "scan_stop",
                    f"scan point s = {s:.4f} too close to the believed corner; scanning stops",
                    finger,
                    face=face,
                )
                break
            try:
                outcome = self._gait_to(finger, face, s, f"scan {face}")
            except MotionBlockedError as exc:
                outcome = f"not moved ({exc})"
            if outcome != "contact":
                self._decide(step, "scan_stop", f"scan point s = {s:.4f}: {outcome}", finger)
                break
            placed += 1
            s_last = s
        q_last, th0 = self._q(finger), self._th()
        self._fit(face)
        self._sense_more(finger, face, -sigma, q_home, step)
        turn = rotation(th0 - self._th())  # the estimated frame turned by the fits
        q_home = turn @ q_home
        s_home = float(t @ q_home)
        s_last = float(t @ (turn @ q_last)) if placed else s_home
        cname = P.corner_name(face, towards)
        bracket = Bracket(s_last, s_end + sigma * self.opts.probe_beyond)
        probes: list = []
        blocked = None

        def probe(s: float) -> str:
            probes.append([s, self._gait_to(finger, face, s, f"probe corner {cname}")])
            return probes[-1][1]

        try:
            for _ in range(MAX_PROBE_EXTENSIONS):
                if probe(bracket.hi) == "miss":
                    break
                bracket.lo, bracket.hi = bracket.hi, bracket.hi + sigma * self.opts.probe_beyond
            else:
                raise RelocationError(f"corner {cname} not found past the believed face length")
            bracket.narrow(lambda mid: probe(mid) != "miss", iterations=self.opts.corner_probes)
        except MotionBlockedError as exc:
            blocked = str(exc)
            if exc.limit == "reach" and not any(o == "miss" for _, o in probes):
                # step 4 may move the object towards the palm and scan again (:meth:`relocate`)
                far = self.model.to_palm(
                    self.x, P.point(face, bracket.hi) + n * self.opts.gait_lift
                )
                self.unprobed[cname] = (finger, face, towards, far)
        if blocked is not None and not any(o == "miss" for _, o in probes):
            self._corner_not_probed(finger, face, cname, s_home, blocked, step)
            return
        self.unprobed.pop(cname, None)
        if blocked is not None:
            self._decide(
                step,
                "probe_stop",
                f"corner {cname}: bisection stops at bracket {bracket.width:.2e}: {blocked}",
                finger,
                face=face,
            )
        s_corner = bracket.mid
        ne = self._estimated_normal(face)
        q_corner = ne * self._face_offset(face) + _turn(ne) * s_corner
        self.corners[cname] = {
            "estimate": q_corner.tolist(),
            "bisection": q_corner.tolist(),
            "palm": self.model.to_palm(self.x, q_corner).tolist(),
            "epoch": self.epoch,
            "method": f"bisection along face {face} ({len(probes)} probes, bracket "
            f"{bracket.width:.2e})",
            "bracket": sorted([bracket.lo, bracket.hi]),
        }
        self._return(finger, face, s_home)
        e = self.face_est.get(face)
        self._decide(
            step,
            "scan",
            f"finger {finger} scanned face {face}: {placed} gait points, corner {cname} bisected "
            f"by {len(probes)} probes (bracket {bracket.width:.2e}); line "
            + (
                f"n = ({_fixed(e.normal[0])}, {_fixed(e.normal[1])}), offset {_fixed(e.offset)}"
                if e
                else "not fitted (fewer than 2 contacts)"
            )
            + "; back at the grasp point",
            finger,
            face=face,
            corner=cname,
            probes=probes,
            margin=self._estimated_margin(),
        )

    def _sense_more(
        self, finger: str, face: str, away: float, q_home: np.ndarray, step: int
    ) -> int:
        """Step 4 within a scan: while face ``face``'s fitted normal is missing or its standard
        deviation exceeds :data:`NORMAL_SIGMA_LIMIT` (the relocation across its corner turns
        from it), gait to further points on it every ``scan_spacing`` from the grasp point
        ``q_home``, direction ``away`` (from the corner) first, then the other way, at most
        :data:`MAX_EXTRA_POINTS`, within the believed face (``corner_margin`` from its ends).
        Returns the points added."""
        P, added = self.belief, 0
        lo, hi = P.interval(face)
        margin = self.geometry.corner_margin + self.opts.scan_spacing / 2
        th0 = self._th()
        steps = [(away, k) for k in range(1, MAX_EXTRA_POINTS + 1)]
        steps += [(-away, k) for k in range(1, MAX_EXTRA_POINTS + 1)]
        side_done: set[float] = set()
        for direction, k in steps:
            e = self.face_est.get(face)
            if added >= MAX_EXTRA_POINTS or (
                e is not None and e.normal_sigma <= NORMAL_SIGMA_LIMIT
            ):
                break
            if direction in side_done:
                continue
            home = rotation(th0 - self._th()) @ q_home  # in the frame as turned by the fits
            s = float(P.tangent(face) @ home) + direction * k * self.opts.scan_spacing
            if not lo + margin <= s <= hi - margin:
                side_done.add(direction)  # the face ends this way: the other way from home
                continue
            why = (
                f"no line yet (contacts closer than the minimum baseline {MIN_LINE_BASELINE})"
                if e is None
                else f"normal uncertainty {np.degrees(e.normal_sigma):.3f} deg > "
                f"{np.degrees(NORMAL_SIGMA_LIMIT):.3f} deg"
            )
            try:
                outcome = self._gait_to(finger, face, s, f"scan {face}: sense more")
            except MotionBlockedError as exc:
                outcome = f"not moved ({exc})"
            self._decide(
                4,
                "sense_more",
                f"face {face}: {why}: finger {finger} senses again at s = {s:.4f} ({outcome})",
                finger,
                face=face,
            )
            if outcome != "contact":
                side_done.add(direction)
                continue
            added += 1
            self._fit(face)
        return added

    def _return(self, finger: str, face: str, s_home: float) -> None:
        """The gait back to the grasp point ``s_home`` on ``face`` after a scan."""
        if self._gait_to(finger, face, s_home, f"scan {face}: return") != "contact":
            raise RelocationError(
                f"finger {finger} could not return to its grasp point on face {face}"
            )

    def _corner_not_probed(
        self, finger: str, face: str, cname: str, s_home: float, why: str, step: int
    ) -> None:
        """Step 5 while sensing: the corner probes would break a limit (the other finger is
        near the corner): the corner is taken from the fitted lines when both faces are fitted,
        else from the believed object updated by the fits (:meth:`_believed_polygon`); the
        finger returns to its grasp point."""
        q = self._corner_from_lines(cname)
        method = "line intersection"
        if q is None:
            q = self._believed_polygon().corner(cname)
            method = "believed object (not probed)"
        self.corners[cname] = {"estimate": q.tolist(), "method": method}
        self._return(finger, face, s_home)
        self._decide(
            step,
            "probe_stop",
            f"corner {cname} not probed: {why}; corner from the {method} at "
            f"{np.round(q, 5).tolist()}; back at the grasp point",
            finger,
            face=face,
            corner=cname,
        )

    # --------------------------------------------------------------- step 3 and 5
    def _relocated(self, finger: str, a: str, b: str, q: np.ndarray, how: str) -> None:
        holders = self._holders(finger)
        margin = self._estimated_margin()
        adjacent = any(self.belief.adjacent(self.faces[o], b) for o in holders) and margin <= 0
        in_air = [o for o in self._others(finger) if o not in self.faces]
        self._decide(
            3,
            "relocated",
            f"finger {finger} relocated from face {a} across corner "
            f"{self.belief.corner_name(a, b)} onto "
            f"face {b} at {np.round(q, 5).tolist()} via {how}; "
            + (
                f"fingers on adjacent faces {_and([*(self.faces[o] for o in holders), b])}: not "
                f"a force-closure grasp (margin {np.degrees(margin):.2f} deg), the object "
                "rests on the palm"
                if adjacent
                else f"force-closure margin {np.degrees(margin):.2f} deg"
                if holders
                else f"finger{'s' if len(in_air) > 1 else ''} {_and(in_air)} still in the air"
            ),
            finger,
            margin=margin,
            adjacent=adjacent,
        )

    def _relocate(self, finger: str, a: str, b: str) -> bool:
        """Step 3 (with step 5) from face a across their corner onto face b.

        Returns True when a simultaneous relocation (step 5) moved both fingers and scanned their
        new faces; False when only ``finger`` moved (its new face still to scan).
        """
        target = self._choose_target(finger, a, b)
        n_b = self._side_normal(a, b)
        standoff = target + n_b * self.opts.standoff
        gap = self._gap
        near = [
            o
            for o in self._others(finger)
            if min(np.linalg.norm(target - self._q(o)), np.linalg.norm(standoff - self._q(o))) < gap
        ]
        if near:
            problems = [f"would end within {gap:.4f} of finger {o}" for o in near]
            if self._resolve_collision(finger, target, problems):
                return True
        h = -self.opts.grip_depth
        direct = [(self._q(finger), h), (standoff, h)]
        problems = [p for p in self._path_problems(finger, direct) if "collides" in p]
        if problems:
            try:
                if self._resolve_collision(finger, target, problems):
                    return True
            except RelocationError as exc:  # the fingers in the way stay: pass them (step 5)
                if self._path_problems(finger, self._passing_route(finger, a, b, target)):
                    raise
                self._decide(
                    5,
                    "collision_pass",
                    f"{exc}; finger {finger} passes the fingers in the way instead, "
                    f"{self._pass_offset():.4f} from the faces",
                    finger,
                    problems=problems,
                )
        path, how, standoff, n_b = self._route(finger, a, b, target)
        self._release(finger)
        for k, (q, hh) in enumerate(path[1:]):
            self._move(finger, q, hh, how + (": lift-off" if k == 0 and len(path) > 2 else ""))
        q = self._land(finger, b, standoff, n_b, "relocation: approach")
        self._relocated(finger, a, b, q, how)
        return False

    # --------------------------------------------------------------- step 5: finger collision
    def _move_both(self, targets: dict[str, tuple[np.ndarray, float]], label: str) -> None:
        """Synchronous straight motions of the free fingers in ``targets`` (object at rest) to
        their object-frame points and heights, at the speed of the farthest (the stratum's flow
        ``p_f' = u_f``; a motion shorter than :data:`MIN_MOTION` is none).

        Every motion is checked as it is planned (:meth:`_limit_problem`): one that would break
        the finger gap or the reach raises :class:`MotionBlockedError` and is not executed."""
        m = self.model
        why = self._path_blocked([{f: q for f, (q, _) in targets.items()}])
        if why:
            raise MotionBlockedError(f"{label}: {why[1]}", why[0])
        # the tip coordinates (p_f, h_f), moved by the finger's own inputs (p_f' = u_f)
        moves = {
            f: np.array([*(m.to_palm(self.x, q) - m.tip(self.x, f)), h - m.height(self.x, f)])
            for f, (q, h) in targets.items()
        }
        if max(_tip_distance(d) for d in moves.values()) <= MIN_MOTION:
            return
        for f in targets:
            if f in self.faces:
                raise RelocationError(f"finger {f} is in contact; release it first")

        def tip_inputs(f: str, v: np.ndarray) -> dict[int, float]:
            return {m.input_index(n): float(r) for n, r in zip(finger_inputs(f), v, strict=True)}

        n_inputs, stratum = len(m.inputs), self.stratum()
        seg = straight_segment(
            stratum, n_inputs, moves, tip_inputs, label, self.opts.speed, _tip_distance
        )
        self._run([seg])

    def _scan_new_face(self, finger: str, face: str, came_from: str) -> None:
        """Step 4: a gait step into the new face and back, then the lines and corners."""
        q_home = self._q(finger)
        t = self.belief.tangent(face)
        s_home = float(t @ q_home)
        into = -1.0 if came_from == self.belief.next_face(face) else 1.0
        for k in range(1, self.opts.scan_points + 1):
            try:
                outcome = self._gait_to(
                    finger, face, s_home + into * k * self.opts.scan_spacing, f"scan {face}"
                )
            except MotionBlockedError as exc:
                self._decide(4, "scan_stop", f"scan of face {face} stops: {exc}", finger)
                break
            if outcome != "contact":
                break
        th0 = self._th()
        self._fit(face)
        self._sense_more(finger, face, into, q_home, 4)
        self._return(finger, face, float(t @ (rotation(th0 - self._th()) @ q_home)))
        self._fit(face)
        for cname in self.belief.corners:  # from the lines where both faces are fitted
            if cname in self.corners or self._corner_from_lines(cname) is not None:
                self._corner_estimate(cname)
        e = self.face_est.get(face)
        pose = self._estimate_pose()
        self._decide(
            4,
            "estimate",
            f"face {face} scanned by finger {finger}: "
            + (f"offset {e.offset:.6f} from {e.points} contacts" if e else "not fitted")
            + f"; corners estimated: {sorted(self.corners)}; object pose: "
            + (pose.message if pose else "no data"),
            finger,
            face=face,
            pose=pose.to_dict() if pose else None,
        )

    # --------------------------------------------------------------- step 1
    def _palm(self, goal: np.ndarray, what: str) -> bool:
        """The carrier to ``goal`` (:func:`~stratopt.manipulation.kit.motion.palm_step`), only
        with the object held firmly (:meth:`_firm`)."""
        margin = self._estimated_margin()
        refused = (
            None
            if self._firm()
            else f"{what}: the grasp is not in force closure (margin {np.degrees(margin):.2f} "
            "deg); the carrier does not move"
        )

        def describe(res, p0) -> tuple[str, dict]:
            err = float(np.max(np.abs(res.final[:3] - goal)))
            return (
                f"{what}: palm to {np.round(goal, 4).tolist()} by forward-Hall LS (order "
                f"{self.opts.palm_order}, Hall elements {res.elements}) in {len(res.segments)} "
                f"segments, error {err:.2e}; object held in force closure (margin "
                f"{np.degrees(margin):.2f} deg, estimated)",
                {
                    "forward_coordinates": res.forward_coordinates,
                    "elements": res.elements,
                    "error": err,
                },
            )

        ok, res = palm_step(
            self,
            self._palm_planner(),
            goal,
            1,
            self.opts.tolerance,
            describe,
            refused,
            "held: palm",
        )
        if not ok:
            self.palm_result = res
        return ok

    def _firm(self) -> bool:
        """Every finger in contact and the estimated margin at least ``min_force_closure_margin``
        (the object may be moved: by the carrier or in the hand)."""
        return (
            len(self.faces) == len(self.fingers)
            and self._estimated_margin() - self._margin_doubt()
            >= self.opts.min_force_closure_margin
        )

    def _palm_planner(self) -> PalmPlanner:
        """Forward-Hall LS of the palm on the current (bottom) stratum."""
        return PalmPlanner(self.model.system, self.stratum(), self.model.palm, self.opts.palm_order)

    def _towards_palm(self, finger: str, face: str, towards: str, far: np.ndarray) -> None:
        """Step 1 for missing information: translate the held object in the palm (an in-hand
        twist ``(v_x, v_y, 0)`` at ``speed`` towards the palm origin) by ``|far| - reach +
        probe_beyond``, so that the probe point ``far`` comes within reach with room for the
        bisection; only with every finger in contact in force closure and every tip kept within
        reach (a rigid translation keeps the finger gaps), otherwise ``palm_refused``."""
        g = self.geometry
        r = float(np.linalg.norm(far))
        shift = r - g.reach + self.opts.probe_beyond
        d = -far / r
        tips = [self.model.tip(self.x, f) + d * shift for f in self.fingers]
        worst = max(float(np.linalg.norm(p)) for p in tips)
        margin = self._estimated_margin()
        if not self._firm() or worst > g.reach:
            self._decide(
                1,
                "palm_refused",
                f"the object cannot be moved towards the palm by {shift:.4f}: "
                + (
                    f"a tip would end {worst:.4f} from the palm origin (reach {g.reach})"
                    if worst > g.reach
                    else f"the grasp is not in force closure (margin {np.degrees(margin):.2f} deg)"
                )
                + f"; face {face} is scanned again as it is",
                finger,
            )
            return
        T = shift / self.opts.speed
        self._twist(*(d * self.opts.speed), 0.0, T)

    def _twist(self, vx: float, vy: float, om: float, T: float) -> None:
        """In-hand rigid motion on ``S_12^{ab}`` with a constant object twist (the stratum's
        flow: ``o' = (v_x, v_y)``, ``th_o' = omega``, ``p_i' = (v_x, v_y) + omega J (p_i - o)``)."""
        m = self.model
        u = np.zeros(len(m.inputs))
        for n, v in zip(("v_x", "v_y", "omega"), (vx, vy, om), strict=True):
            u[m.input_index(n)] = v
        label = "held: twist" if self._estimated_margin() > 0 else "contact: twist"
        held = sorted(self.faces)
        before = np.array([m.tip(self.x, f) for f in held])
        pose = self.model.object_pose(self.x)
        self._run([Segment(self.stratum(), T, tuple(map(float, u)), label)])
        self._follow(pose, before, np.array([m.tip(self.x, f) for f in held]))
        self.epoch += 1
        self._decide(
            1,
            "manipulate",
            f"in-hand object twist (v_x, v_y, omega) = ({vx}, {vy}, {om}) for {T}: the contact "
            f"points stay fixed in the object frame (no slip)",
        )

    # --------------------------------------------------------------- the driver's hooks
    def start(self) -> str:
        for f in self.fingers:
            self._sense(f, self.faces[f], self.drv.sensor.touch(f), "contact")
        margin0 = self._estimated_margin()
        self._decide(
            0,
            "start",
            f"start on {self.stratum()}: estimated force-closure margin "
            f"{np.degrees(margin0):.2f} deg (atan(mu) = "
            f"{np.degrees(np.arctan(self.geometry.mu)):.2f} deg)",
            margin=margin0,
        )
        self._refuse_early()
        return self.stratum()

    def _refuse_early(self) -> None:
        """Step 0, before any motion: refuse a goal whose faces admit no force-closure grasp or
        whose face lies out of reach of the palm at the start (``refused``) and a carrier that fails the rank condition when the run moves the palm
        (``not_controllable``, with the reachable directions)."""
        goal = self.run.goal
        gf = [goal[f] for f in self.fingers]
        pairs = grasp_pairs(gf)
        best = max(self.face_closure(a, b)[0] for a, b in pairs)
        need = self.opts.min_force_closure_margin
        if best < need:
            why = (
                "the same face"
                if len(set(gf)) == 1
                else "adjacent faces"
                if all(a == b or self.belief.adjacent(a, b) for a, b in pairs)
                else "faces"
            )
            msg = (
                f"refused before any motion: no force closure at the goal: the fingers on {why} "
                f"{_and(gf)}, where no pair of contact points is a force-closure grasp with mu = "
                f"{self.geometry.mu} (best estimated margin {np.degrees(best):.2f} deg < "
                f"min_force_closure_margin {np.degrees(need):.2f} deg)"
            )
            self._decide(0, "refused", msg, goal=dict(goal), best_margin=best)
            raise RelocationError(msg, REFUSED)
        gap = self.geometry.finger_gap
        kept = max(self.face_closure(a, b, gap)[0] for a, b in pairs if a != b)
        if kept < need:
            a, b = max(((a, b) for a, b in pairs if a != b), key=lambda p: self.face_closure(*p)[0])
            msg = (
                f"refused before any motion: no force closure at the goal keeping finger_gap: "
                f"on faces {_and(gf)} the force-closure grasps (best estimated margin "
                f"{np.degrees(best):.2f} deg, faces {a} and {b}) put the fingers closer than "
                f"finger_gap {gap}; every pair of contact points at least finger_gap apart has "
                f"margin below min_force_closure_margin {np.degrees(need):.2f} deg (best "
                + (f"{np.degrees(kept):.2f} deg)" if kept > -np.pi else "none: too close)")
            )
            self._decide(0, "refused", msg, goal=dict(goal), best_margin=kept)
            raise RelocationError(msg, REFUSED)
        reach = self.geometry.reach
        for f in self.fingers if self.run.object_twist is None else ():  # a twist moves the object
            a = goal[f]
            near = min(
                float(np.linalg.norm(self.model.to_palm(self.x, q)))
                for q in self.belief.face_points(a, self.geometry.corner_margin, GOAL_CANDIDATES)
            )
            if near > reach:
                msg = (
                    f"refused before any motion: goal face {a} of finger {f} is out of reach of "
                    f"every posture: no point of it is within reach of the palm (nearest "
                    f"{near:.4f} > reach {reach}; the object does not move in the palm during a "
                    f"relocation)"
                )
                self._decide(0, "refused", msg, f, nearest=near)
                raise RelocationError(msg, REFUSED)
        if self.run.palm_goal is None and self.run.final_palm_goal is None:
            return
        res = self._palm_planner().controllability(self.x)
        if res is not None:
            msg = f"refused before any motion: the carrier is not controllable: {res.message}"
            self._decide(0, NOT_CONTROLLABLE, msg, reachable=res.reachable, missing=res.missing)
            raise RelocationError(msg, NOT_CONTROLLABLE)

    def loop_message(self, k: int, todo: list[str]) -> str | None:
        return f"back to step 1 with {self.stratum()}" if k else None

    def palm(self, k: int) -> None:
        """Step 1 (first iteration): the palm to ``palm_goal``, then the in-hand twist; after a
        ``need_information`` decision: the in-hand translation towards the palm
        (:meth:`_towards_palm`)."""
        if k:
            if self.rescan is not None:
                self._towards_palm(*self.rescan)
            return
        run = self.run
        if run.palm_goal is not None and not self._palm(run.palm_goal, "step 1"):
            res = self.palm_result
            uncontrollable = res is not None and res.status == NOT_CONTROLLABLE
            status = NOT_CONTROLLABLE if uncontrollable else "failed"
            raise RelocationError(self.decisions[-1].message, status)
        if run.object_twist is not None:
            self._twist(*run.object_twist)

    def scan(self, k: int, todo: list[str]) -> None:
        """Step 2 (first iteration): each finger scans its own face towards the corner it will
        cross; step 5 (obstacle): a goal face opposite the finger's face is reached by a sequence
        of relocations across the corners of an intermediate face. After a ``need_information``
        decision: the scan of that face again."""
        if k:
            if self.rescan is not None:
                finger, face, towards, _ = self.rescan
                self.rescan = None
                self._scan(finger, face, towards)
            return
        self.chains = {f: self._chain(f) for f in self.order}
        for f in self.order:
            if len(self.chains[f]) > 1:
                self._scan(f, self.chains[f][0], self.chains[f][1])

    def relocate(self, k: int, finger: str) -> None:
        """Step 3 across the next corner of the finger's chain, then step 4's scan of the face.

        Change of relocation order (step 4): when the next face of ``finger`` is the face the
        other finger holds and the other finger still has to leave it, the other finger's next
        relocation comes first (decision ``relocation_order``)."""
        chain = self.chains[finger]
        nxt = chain[chain.index(self.faces[finger]) + 1]
        leaving = [
            o
            for o in self._others(finger)
            if o in self.chains and self.faces.get(o) == nxt and self.faces[o] != self.run.goal[o]
        ]
        if leaving:
            other = leaving[0]
            self._decide(
                4,
                "relocation_order",
                f"finger {finger}'s next face {nxt} is held by finger {other}, which has to leave "
                f"it: finger {other} relocates first",
                finger,
                other=other,
            )
            finger = other
            chain = self.chains[finger]
        i = chain.index(self.faces[finger])
        a, b = chain[i], chain[i + 1]
        cname = self.belief.corner_name(a, b)
        if cname in self.unprobed and cname not in self.retried and k + 1 < self.max_loops:
            self.retried.add(cname)
            self.rescan = self.unprobed[cname]
            self._decide(
                4,
                "need_information",
                f"finger {finger}: corner {cname} was not probed (its probes stop at the reach "
                f"limit {self.geometry.reach}): move the object towards the palm (step 1) and "
                f"scan face {a} again",
                finger,
                corner=cname,
            )
            return
        if self._relocate(finger, a, b):
            return
        if i + 2 < len(chain):
            self._scan(finger, b, chain[i + 2], step=4)
        else:
            self._scan_new_face(finger, b, a)

    def finish(self) -> str:
        margin = self._estimated_margin()
        if self.faces != dict(sorted(self.run.goal.items())):
            raise RelocationError(f"ended on {self.stratum()}, not on the goal faces")
        if margin <= 0:
            raise RelocationError(
                f"the final grasp is not in force closure ({np.degrees(margin):.2f})"
            )
        goal = self.run.final_palm_goal
        if goal is not None and not self._palm(goal, "step 1"):
            raise RelocationError(self.decisions[-1].message)
        return (
            f"fingers on faces {_and(self.faces[f] for f in self.fingers)} in force closure "
            f"(margin {np.degrees(margin):.2f} deg)"
        )

    def conclude(self) -> None:
        self._estimate_pose()
