"""Model B's belief of the object (part of :class:`~stratopt.manipulation.regrasp_steps.RegraspSteps`).

The planner knows the object through the prior polygon and the sensed contacts: a face's line is
fitted to its contacts (:func:`~stratopt.manipulation.kit.sensing.fit_contacts`; a face not fitted
keeps the prior's normal), the estimated frame is turned onto the fitted faces when they disagree
with the prior by more than :data:`REANCHOR_SIGMAS` standard deviations, corners are the crossings
of fitted lines (or bisected), the believed polygon takes the fitted offsets, the pose follows the
in-hand motions from the measured tips, and the force-closure margin is estimated from the
estimated normals with its uncertainty (:data:`MARGIN_SIGMAS`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from stratopt.errors import ModelError
from stratopt.manipulation.driver import (
    RelocationError,
)
from stratopt.manipulation.estimate import CONTACT_SIGMA, PoseEstimate, estimate_pose
from stratopt.manipulation.kit.sensing import (
    fit_contacts,
    line_crossing,
)
from stratopt.manipulation.kit.sensing import turn as _turn
from stratopt.manipulation.regrasp import (
    Polygon,
    best_face_closure,
    grasp_closure_margin,
    grasp_pairs,
    rotation,
)

GOAL_CANDIDATES = 41
"""Points per goal face in the early force-closure test of the goal faces."""

MARGIN_SIGMAS = 3.0
"""Standard deviations of the estimated force-closure margin kept before a grasp counts as held."""

REANCHOR_SIGMAS = 3.0
"""The estimated frame is turned onto the fitted faces when they disagree with the prior's
normals by more than this many standard deviations of the fits' mean angle."""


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


class ObjectBelief:
    """The estimated faces, corners, object frame and grasp margin of model B's hooks.

    A part of :class:`~stratopt.manipulation.regrasp_steps.RegraspSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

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

    def _face_offset(self, face: str) -> float:
        est = self.face_est.get(face)
        if est:
            return est.offset
        n = self.belief.normal(face)
        return float(np.mean([n @ np.array(p) for p in self._face_contacts(face)]))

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

    def face_closure(
        self, a: str, b: str, min_distance: float = 0.0
    ) -> tuple[float, list[np.ndarray]]:
        """The best force-closure margin of contacts on faces a and b (believed object) and the
        best pair of points: :func:`~stratopt.manipulation.regrasp.best_face_closure` over
        :data:`GOAL_CANDIDATES` points per face, at least ``corner_margin`` from the corners and
        at least ``min_distance`` apart (the finger gap: two fingers cannot stand closer)."""
        key = (a, b, min_distance)
        if key not in self._closure:
            self._closure[key] = best_face_closure(
                self.belief,
                a,
                b,
                self.geometry.mu,
                self.geometry.corner_margin,
                GOAL_CANDIDATES,
                min_distance,
            )
        return self._closure[key]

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

    def _th(self) -> float:
        """The estimated object orientation."""
        return float(self.x[self.model.state_index("th_o")])

    def estimates(self) -> dict:
        return {
            "pose_estimate": self.pose.to_dict() if self.pose else None,
            "faces": {k: asdict(v) for k, v in self.face_est.items()},
            "corners": self.corners,
        }
