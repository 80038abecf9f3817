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

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from stratopt.errors import ModelError
from stratopt.manipulation.contract import register_steps, stratum_label
from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
    NOT_CONTROLLABLE,
    REFUSED,
    RelocationDriver,
    RelocationError,
    RelocationSteps,
)
from stratopt.manipulation.estimate import CONTACT_SIGMA, PoseEstimate, estimate_pose
from stratopt.manipulation.kit.motion import contact_event, palm_step, straight_segment
from stratopt.manipulation.kit.sensing import (
    MIN_LINE_BASELINE,
    Bracket,
    fit_contacts,
    line_crossing,
)
from stratopt.manipulation.kit.sensing import turn as _turn
from stratopt.manipulation.kit.strategies import NoStrategyError, first_free, first_working
from stratopt.manipulation.palm import PalmPlanner
from stratopt.manipulation.regrasp import (
    REGRASP_KIND,
    Polygon,
    best_face_closure,
    finger_inputs,
    grasp_closure_margin,
    grasp_pairs,
    rotation,
)
from stratopt.plan import Segment

DWELL = 0.1
"""Duration of the zero-input segment that marks a contact made (a stratum switch)."""
PATH_SAMPLES = 60
"""Samples per straight motion when a path is checked against the object and the other finger."""
REPAIR_CANDIDATES = 401
"""Candidate contact points on a face when a force-closure target is repaired."""
CLEARANCE_TOLERANCE = 1e-9
"""A planned path point this far inside the object cuts it."""
OBSTACLE_STRATEGIES = ("around", "over")
COLLISION_STRATEGIES = ("alternate", "simultaneous", "auto")
"""Step 5 (finger collision): the other finger gaits away on its own face first (alternate), both
fingers relocate at once through ``S_0`` (simultaneous), or simultaneous when the blocking finger
must be relocated too and alternate otherwise, each falling back to the other (auto)."""
STRING_OPTIONS = {
    "obstacle_strategy": OBSTACLE_STRATEGIES,
    "collision_strategy": COLLISION_STRATEGIES,
}
"""Options of model B (:data:`REGRASP_OPTIONS`) that take one of a fixed set of words."""
MAX_SCHEDULE_DELAY = 3
"""Legs by which the second finger's route may be delayed in a simultaneous relocation."""
MAX_PROBE_EXTENSIONS = 5
"""How often the first corner probe is moved further out when it still touches the face."""
GOAL_CANDIDATES = 41
"""Points per goal face in the early force-closure test of the goal faces."""
TIE_DIGITS = 9
"""Decimals to which two routes' scores are compared (a tie below rounding goes clockwise:
the estimated pose carries rounding-level residues of the in-hand motions)."""
NORMAL_SIGMA_LIMIT = float(np.radians(1.0))
"""Step 4: the largest standard deviation of a scanned face's normal angle a relocation may rely
on (the next motion's direction is turned from it); above it the finger senses more points."""
MAX_EXTRA_POINTS = 6
"""Extra scan points per face that step 4 may add to bring the normal's uncertainty down."""
MARGIN_SIGMAS = 3.0
"""Standard deviations of the estimated force-closure margin kept before a grasp counts as held."""
REANCHOR_SIGMAS = 3.0
"""The estimated frame is turned onto the fitted faces when they disagree with the prior's
normals by more than this many standard deviations of the fits' mean angle."""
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


def _and(items) -> str:
    """``"a"``, ``"a and b"``, ``"a, b and c"``."""
    items = [str(i) for i in items]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


class MotionBlockedError(RelocationError):
    """A planned free motion would break a limit (``limit``: ``finger_gap`` or ``reach``); it was
    not executed."""

    def __init__(self, message: str, limit: str = "finger_gap") -> None:
        super().__init__(message)
        self.limit = limit


REGRASP_OPTIONS: dict[str, float | int | str] = {
    "grip_depth": 0.01,
    "gait_lift": 0.01,
    "standoff": 0.012,
    "probe_depth": 0.01,
    "scan_spacing": 0.012,
    "scan_points": 2,
    "corner_probes": 8,
    "probe_beyond": 0.015,
    "target_margin": 0.014,
    "collision_margin": 0.005,
    "lift_margin": 0.01,
    "min_force_closure_margin": 0.05,
    "obstacle_strategy": "around",
    "collision_strategy": "alternate",
    "speed": 0.05,
    "max_loops": 16,
    "palm_order": 2,
    "tolerance": 1e-9,
}
"""Model B's options and their defaults (:class:`~stratopt.manipulation.contract.RelocationOptions`)."""


@dataclass
class FaceEstimate:
    """Fitted line of a face (object frame): ``n . q = offset``, from ``points`` contacts."""

    face: str
    normal: list[float]
    offset: float
    points: int
    residual: float
    baseline: float = 0.0
    """Spread of the points along the line (at least :data:`MIN_LINE_BASELINE`)."""
    normal_sigma: float = 0.0
    """Standard deviation of the normal's angle (rad): ``sigma_p / sqrt(sum_i (s_i - s_bar)^2)``
    with ``s_i`` the points' coordinates along the line and ``sigma_p`` the sensor's noise (at
    least :data:`~stratopt.manipulation.estimate.CONTACT_SIGMA`)."""


# ---------------------------------------------------------------------- hooks
@register_steps(REGRASP_KIND)
class RegraspSteps(RelocationSteps):
    """Model B's hooks of the driver (module docstring) on a :class:`RegraspModel`."""

    def __init__(self, driver: RelocationDriver) -> None:
        super().__init__(driver)
        self.run = self.task
        self.opts = self.run.options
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
        self._closure: dict[tuple[str, str], tuple[float, list[np.ndarray]]] = {}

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

    def _margin_doubt(self) -> float:
        """:data:`MARGIN_SIGMAS` standard deviations of the estimated force-closure margin of the
        fingers in contact: the fitted normals' angle deviations (a face not fitted: the
        estimate's orientation, as uncertain as the least certain fit) and the sensed points'
        noise over the fingers' smallest distance."""
        held = sorted(self.faces)
        if len(held) < 2:
            return 0.0
        fitted = [e.normal_sigma for e in self.face_est.values()]
        worst = max(fitted, default=0.0)
        var = sum(
            (self.face_est[self.faces[f]].normal_sigma if self.faces[f] in self.face_est else worst)
            ** 2
            for f in held
        )
        qs = [self._q(f) for f in held]
        d = min(np.linalg.norm(a - b) for i, a in enumerate(qs) for b in qs[i + 1 :])
        var += (max(self.drv.sensor.noise, 0.0) / max(float(d), self._gap)) ** 2
        return MARGIN_SIGMAS * float(np.sqrt(var))

    def _estimated_normal(self, face: str) -> np.ndarray:
        est = self.face_est.get(face)
        return np.array(est.normal) if est else self.belief.normal(face)

    def _estimated_margin(self, faces: Mapping[str, str] | None = None, q=None) -> float:
        """:func:`~stratopt.manipulation.regrasp.grasp_closure_margin` of the fingers of
        ``faces`` (default: those in contact) at their points (``q`` overrides some) with the
        estimated normals; ``-pi`` with fewer than two contacts."""
        faces = dict(faces or self.faces)
        held = sorted(faces)
        qs = {**{f: self._q(f) for f in held}, **(q or {})}
        ns = [-self._estimated_normal(faces[f]) for f in held]
        return grasp_closure_margin([qs[f] for f in held], ns, self.geometry.mu)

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

    def _fit(self, face: str) -> np.ndarray | None:
        """Fit face ``face``'s line to its sensed contacts (total least squares) when they span
        at least :data:`MIN_LINE_BASELINE` (else the face keeps its previous estimate), then turn
        the estimated object frame onto the fitted faces (:meth:`_reanchor`); returns that
        rotation of object-frame points, or None."""
        fit = fit_contacts(
            self._face_contacts(face), self._estimated_normal(face), self.drv.sensor.noise
        )
        if fit is None:
            return None
        self.face_est[face] = FaceEstimate(
            face,
            fit.normal.tolist(),
            fit.offset,
            fit.points,
            fit.residual,
            fit.baseline,
            fit.normal_sigma,
        )
        return self._reanchor()

    def _reanchor(self) -> np.ndarray | None:
        """Turn the estimated object frame by ``eps``, the mean angle from the prior's normals to
        the fitted ones (weights ``1 / sigma^2`` of the fits), so that the prior's faces line up
        with the sensed ones: the estimated ``th_o`` gains ``eps`` and every object-frame datum
        (contacts, fitted lines, corners) is turned by ``-eps`` (the palm-frame data stay).
        Returns the rotation ``R(-eps)`` applied, or None when ``|eps|`` is within
        :data:`REANCHOR_SIGMAS` standard deviations ``(sum 1 / sigma^2)^(-1/2)`` of the fits."""
        num, weight = 0.0 + 0.0j, 0.0
        for a, e in self.face_est.items():
            p, n = self.belief.normal(a), np.array(e.normal)
            phi = float(np.arctan2(p[0] * n[1] - p[1] * n[0], p @ n))
            w = 1.0 / max(e.normal_sigma, CONTACT_SIGMA) ** 2
            num, weight = num + w * np.exp(1j * phi), weight + w
        eps = float(np.angle(num)) if abs(num) > 0 else 0.0
        if weight == 0.0 or abs(eps) <= REANCHOR_SIGMAS / np.sqrt(weight):
            return None
        Rm = rotation(-eps)
        for c in self.contacts:
            if c.palm_point is not None:  # this model's contacts (object frame)
                c.point = (Rm @ np.array(c.point)).tolist()
        for e in self.face_est.values():
            e.normal = (Rm @ np.array(e.normal)).tolist()
        for c in self.corners.values():
            for key in ("estimate", "bisection"):
                if key in c:
                    c[key] = (Rm @ np.array(c[key])).tolist()
        self.x[self.model.state_index("th_o")] += eps
        self._decide(
            4,
            "reanchor",
            f"the fitted faces {sorted(self.face_est)} are turned by {np.degrees(eps):.3f} deg "
            f"from the prior's normals: the estimated object orientation th_o is corrected by "
            f"that angle",
            eps=eps,
        )
        return Rm

    def _corner_from_lines(self, name: str) -> np.ndarray | None:
        a, b = self.belief.corner_faces(name)
        if a not in self.face_est or b not in self.face_est:
            return None
        ea, eb = self.face_est[a], self.face_est[b]
        return line_crossing(ea.normal, ea.offset, eb.normal, eb.offset)

    def _corner_estimate(self, name: str) -> np.ndarray:
        q = self._corner_from_lines(name)
        if q is not None:
            self.corners.setdefault(name, {})
            self.corners[name].update({"estimate": q.tolist(), "method": "line intersection"})
            return q
        return np.array(self.corners[name]["estimate"])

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

    def _face_offset(self, face: str) -> float:
        est = self.face_est.get(face)
        if est:
            return est.offset
        n = self.belief.normal(face)
        return float(np.mean([n @ np.array(p) for p in self._face_contacts(face)]))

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

    def _th(self) -> float:
        """The estimated object orientation."""
        return float(self.x[self.model.state_index("th_o")])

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
    def _believed_polygon(self) -> Polygon:
        """The planner's object: the prior's half-planes ``n_a . q <= d_a`` with ``d_a`` the fitted
        offset of a scanned face; a face not scanned keeps its prior offset moved by the offset
        error of the scanned face opposite it (parallel, when there is one: the prior's size error
        is taken as symmetric), else the prior offset."""
        P = self.belief
        err = {a: self.face_est[a].offset - P.offset(a) for a in P.faces if a in self.face_est}
        offsets = []
        for a in P.faces:
            if a in err:
                offsets.append(self.face_est[a].offset)
                continue
            opposite = [err[b] for b in P.antiparallel(a) if b in err]
            offsets.append(P.offset(a) + float(np.mean(opposite)) if opposite else P.offset(a))
        try:
            return Polygon.from_lines([P.normal(a) for a in P.faces], offsets)
        except (ModelError, np.linalg.LinAlgError) as exc:
            raise RelocationError(
                f"the fitted face offsets {np.round(offsets, 5).tolist()} do not bound a convex "
                f"polygon with the believed normals ({exc}): the belief is too far from the object"
            ) from None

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
        if not opposite or margin >= self.opts.min_force_closure_margin:
            return naive
        margins = [self._estimated_margin(faces_after, {finger: c}) for c in cands]
        k = int(np.argmax(margins))
        if margins[k] < self.opts.min_force_closure_margin:
            raise RelocationError(
                f"no point of face {b} gives a force-closure grasp with "
                f"{_and(f'finger {o}' for o in holders)} "
                f"(best {np.degrees(margins[k]):.2f} deg)"
            )
        self._decide(
            3,
            "force_closure_repair",
            f"the target {np.round(naive, 4).tolist()} would lose force closure (margin "
            f"{np.degrees(margin):.2f} deg < {np.degrees(self.opts.min_force_closure_margin):.2f}"
            f"): repaired by choosing the point of face {b} with the largest margin, "
            f"{np.round(cands[k], 5).tolist()} ({np.degrees(margins[k]):.2f} deg)",
            finger,
            rejected=naive.tolist(),
            rejected_margin=margin,
            target=cands[k].tolist(),
            margin=margins[k],
        )
        return cands[k]

    def _targets_on(self, a: str, b: str) -> list[np.ndarray]:
        """:data:`REPAIR_CANDIDATES` targets on face b (estimated line), from ``target_margin``
        past the estimated corner with face a to ``target_margin`` before b's believed end;
        the first is the default target."""
        corner = self._corner_estimate(self.belief.corner_name(a, b))
        along = self._along(a, b)
        length = 2 * self._believed_polygon().half_length(b)
        tm = self.opts.target_margin
        return [corner + along * tau for tau in np.linspace(tm, length - tm, REPAIR_CANDIDATES)]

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

    def _side_normal(self, a: str, b: str) -> np.ndarray:
        """Estimated outward normal of face b: face a's fitted normal turned by the believed angle
        from ``n_a`` to ``n_b`` (``c = n_a . n_b``, ``s = n_a x n_b``; adjacent faces)."""
        n_a = self._estimated_normal(a)
        pa, pb = self.belief.normal(a), self.belief.normal(b)
        c = float(pa @ pb)
        s = float(pa[0] * pb[1] - pa[1] * pb[0])
        return np.array([c * n_a[0] - s * n_a[1], s * n_a[0] + c * n_a[1]])

    def _along(self, a: str, b: str) -> np.ndarray:
        """Unit direction along face b away from its corner with face a (estimated):
        ``J n_b`` when b follows a counter-clockwise, ``-J n_b`` otherwise."""
        n_b = self._side_normal(a, b)
        t_b = _turn(n_b)
        return t_b if b == self.belief.next_face(a) else -t_b

    def _can_close(self, faces) -> bool:
        """Fingers on ``faces`` may be in force closure: some pair of distinct faces has a pair of
        points that is (:meth:`face_closure` > 0; for a rectangle with mu < 1: two opposite
        faces)."""
        return any(a != b and self.face_closure(a, b)[0] > 0 for a, b in grasp_pairs(list(faces)))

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
        kinds = {"around": "obstacle_go_around", "over": "obstacle_lift_over"}
        first = self.opts.obstacle_strategy
        order = [first] + [k for k in OBSTACLE_STRATEGIES if k != first]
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
                f"{self.belief.corner_name(a, b)} nor lifting over the object is free"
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
            ),
            finger,
            rejected=problems,
            route=[[*q.tolist(), hh] for q, hh in route],
        )
        return route, f"relocation: {k}", standoff, n_b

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
        if problems and self._resolve_collision(finger, target, problems):
            return True
        path, how, standoff, n_b = self._route(finger, a, b, target)
        self._release(finger)
        for k, (q, hh) in enumerate(path[1:]):
            self._move(finger, q, hh, how + (": lift-off" if k == 0 and len(path) > 2 else ""))
        q = self._land(finger, b, standoff, n_b, "relocation: approach")
        self._relocated(finger, a, b, q, how)
        return False

    # --------------------------------------------------------------- step 5: finger collision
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

    def _estimate_pose(self) -> PoseEstimate | None:
        """Step 4: object pose and half sides from the palm-frame contacts and bisected corners of
        the current pose epoch (:func:`~stratopt.manipulation.regrasp_estimate.estimate_pose`)."""
        pts: dict[str, list] = {}
        for c in self.contacts:
            if c.kind == "contact" and c.epoch == self.epoch:
                pts.setdefault(c.surface, []).append(c.palm_point)
        corners = {
            n: (c["palm"], c["bracket"][1] - c["bracket"][0])
            for n, c in self.corners.items()
            if "palm" in c and c["epoch"] == self.epoch
        }
        _, th = self.model.object_pose(self.x)  # tracked: orients the fitted normals only
        self.pose = estimate_pose(pts, corners, th, self.belief)
        return self.pose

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

    def _follow(self, pose, before: np.ndarray, after: np.ndarray) -> None:
        """The estimated object pose after an in-hand motion: the rigid motion ``p -> R p + c``
        that took the held tips from ``before`` to ``after`` (measured; no slip), applied to the
        pose before it, ``o' = R o + c``, ``th' = th + angle(R)``. (The planning flow's
        ``o' = (v_x, v_y)`` moves the estimate as the true object only when the estimate is
        exact: the tips turn about the true origin.)"""
        o, th = pose
        d0, d1 = before[-1] - before[0], after[-1] - after[0]
        phi = float(np.arctan2(d0[0] * d1[1] - d0[1] * d1[0], d0 @ d1))
        R = rotation(phi)
        c = after.mean(axis=0) - R @ before.mean(axis=0)
        i = self.model.state_index("x_o")
        self.x[i : i + 2] = R @ o + c
        self.x[i + 2] = th + phi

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

    def face_closure(self, a: str, b: str) -> tuple[float, list[np.ndarray]]:
        """The best force-closure margin of contacts on faces a and b (believed object) and the
        best pair of points: :func:`~stratopt.manipulation.regrasp.best_face_closure` over
        :data:`GOAL_CANDIDATES` points per face, at least ``corner_margin`` from the corners."""
        key = (a, b)
        if key not in self._closure:
            self._closure[key] = best_face_closure(
                self.belief, a, b, self.geometry.mu, self.geometry.corner_margin, GOAL_CANDIDATES
            )
        return self._closure[key]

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

    def estimates(self) -> dict:
        return {
            "pose_estimate": self.pose.to_dict() if self.pose else None,
            "faces": {k: asdict(v) for k, v in self.face_est.items()},
            "corners": self.corners,
        }
