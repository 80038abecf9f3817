"""Model A's belief of the terrain (part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`).

The planner's model is the prior's terrain profile until a touch disagrees with it: a contact on a
surface off its believed line moves the surface's vertices vertically (the prior's slope kept; a
vertex shared with a surface a finger stands on stays), a contact past a surface's believed end
extends it, a touched riser moves the riser (and its top vertex to the sensed top edge). Each
change is a ``belief`` decision with the new profile. The estimates (:class:`SurfaceEstimate`) are
the lines fitted to the sensed contacts (:func:`~stratopt.manipulation.kit.sensing.fit_contacts`)
and the edges bracketed by the probes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from stratopt.errors import ModelError
from stratopt.manipulation.driver import (
    RelocationError,
)
from stratopt.manipulation.kit.sensing import MIN_LINE_BASELINE, fit_contacts, line_crossing

BELIEF_TOLERANCE = 1e-9
"""A sensed point this far from the believed terrain moves the belief."""

DOMAIN_EXTENSION = 1e-3
"""How far past a contact sensed beyond a surface's believed end the surface is then believed to
go on (the true end is found by the next touch of its riser)."""

SCAN_END_MARGIN = 0.01
"""A scan point closer than this inside the believed end of its surface moves on by it, past the
end (a tip on the believed joint of two surfaces stands on either; past it, the end is probed)."""
SURFACE_MATCH_DEGREES = 2.0
"""Largest angle between the sensed normal of a contact and the believed surface's normal; a
larger one is a touch of another surface than believed (a joint elsewhere): the run stops (at
the end of a surface's domain, a joint or a riser's foot, the sensed normal may be either)."""
SURFACE_NORMAL_COSINE = float(np.cos(np.radians(60.0)))
"""A touch whose sensed normal has an upward component above this is a touch of a surface (not
of a riser or an obstacle's side)."""
JOINT_MARGIN = 1e-6
"""A joint slid along a held surface (:meth:`TerrainBelief._slide_joint`) stays this far from the
neighbouring vertices, the standing fingers and the touched point."""
UP = np.array([0.0, 1.0])
"""Orientation of a fitted surface normal (upward in the side view)."""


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


class TerrainBelief:
    """The believed terrain and the surface estimates of model A's hooks.

    A part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

    def _believe(
        self, vertices, message: str, finger: str | None = None, model=None, **data
    ) -> None:
        """Replace the believed terrain profile by ``vertices`` (the planner's model, its
        planning system and every planner built on it; ``model``: that model, already built),
        with a decision saying why."""
        model = model or self.model.with_profile(vertices)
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
        vertically by the offset (the prior's slope kept; a vertex shared at a joint moves the
        neighbour's end with it, and a joint without a riser with a surface a finger stands on
        slides along that surface's line, :meth:`_slide_joint`); a contact past the surface's believed end first extends it
        (:meth:`_extend_surface`)."""
        if self.model.profile is None:
            return
        if self.model.domain_margin(surface, point) < -BELIEF_TOLERANCE and not self._at_joint(
            surface, point
        ):
            self._extend_surface(surface, point, finger)
        z = self.model.surface_z(surface, point[0])
        if z is None or abs(point[1] - z) <= BELIEF_TOLERANCE:
            return
        if self._pivot_surface(surface, point, finger):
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
        # a joint without a riser slides along the neighbour's line (both slopes kept); a vertex
        # at a riser or the profile's end moves vertically, unless a finger stands on its
        # neighbour
        slid = {j: q for j in (k, k + 1) if (q := self._slide_joint(P, k, j, point, finger))}
        ends = sorted(slid[j][0] if j in slid else P[j][0] for j in (k, k + 1))
        if not ends[0] <= float(point[0]) <= ends[1]:
            slid = {}  # the touched point off the slid surface: the joints stay
        moved = [j for j in (k, k + 1) if j not in shared and j not in slid]
        if not moved and not slid:
            return
        for j in moved:
            P[j][1] += dz
        for j, q in slid.items():
            P[j] = list(q)
        self._believe(
            P,
            f"finger {finger} touched surface {surface} at X = {point[0]:.4f}, Z = "
            f"{point[1]:.4f}, {dz:+.4f} from the believed terrain: its vertices {moved} move by "
            f"{dz:+.4f}"
            + "".join(
                f"; the joint vertex {j} slides along the surface a finger stands on to X = "
                f"{q[0]:.4f}, Z = {q[1]:.4f}"
                for j, q in slid.items()
            ),
            finger,
            surface=surface,
            dz=dz,
        )

    def _pivot_surface(self, surface: str, point, finger: str) -> bool:
        """A touch of ``surface`` at ``point`` off its believed line where the surface has a
        measured point at least :data:`MIN_LINE_BASELINE` away along ``X`` (another finger
        standing on it, or an earlier contact's tip, :attr:`touched`): the line turns about the
        farthest such point to pass through ``point`` (two measured points of one line: its
        slope is the world's, where keeping the prior's would lift a standing finger off the
        belief or miss the next touch). Each end vertex then moves onto the new line: at a riser
        or the profile's end vertically, at a joint without a riser to the crossing with the
        neighbour's line (the neighbour kept). False (nothing changed) without such a point,
        when the crossing leaves the neighbour's piece, or when a standing finger would leave
        its surface."""
        anchors = [
            self.model.tip(self.x, f)
            for f, a in self._assignment_or_empty().items()
            if a == surface and f != finger
        ] + [np.asarray(q, dtype=float) for q in self.touched.get(surface, [])]
        anchors = [q for q in anchors if abs(float(q[0]) - float(point[0])) >= MIN_LINE_BASELINE]
        if not anchors:
            return False
        q = max(anchors, key=lambda a: abs(float(a[0]) - float(point[0])))
        m = float(point[1] - q[1]) / float(point[0] - q[0])
        h = float(q[1]) - m * float(q[0])
        k = self._pieces()[self.model.surface_names.index(surface)]
        P = [list(v) for v in self.model.profile]
        for j in (k, k + 1):
            o = j - 1 if j == k else j + 1
            if not 0 <= o < len(P) or P[o][0] == P[j][0]:
                P[j][1] = h + m * P[j][0]
                continue
            mn = (P[j][1] - P[o][1]) / (P[j][0] - P[o][0])
            if abs(m - mn) <= BELIEF_TOLERANCE:
                return False
            X, Z = line_crossing((-m, 1.0), h, (-mn, 1.0), P[o][1] - mn * P[o][0])
            lo, hi = sorted((P[o][0], P[k + 1 if j == k else k][0]))
            if not lo + JOINT_MARGIN < X < hi - JOINT_MARGIN:
                return False
            P[j] = [float(X), float(Z)]
        trial = self._keeping_standing(P, finger, on_line=True)
        if trial is None:
            return False
        self._believe(
            P,
            f"finger {finger} touched surface {surface} at X = {point[0]:.4f}, Z = "
            f"{point[1]:.4f}, off the believed line, which was measured at X = {q[0]:.4f}, "
            f"Z = {q[1]:.4f}: the line turns through both (slope {m:+.4f}); its "
            "ends move onto it (a joint without a riser along the neighbour's line)",
            finger,
            trial,
            surface=surface,
            slope=m,
        )
        return True

    def _joint_earlier(self, finger: str, surface: str, touch) -> str | None:
        """A scan's touch on ``surface`` whose sensed normal is, within
        :data:`SURFACE_MATCH_DEGREES`, that of the next
        surface ``b`` joined to it without a riser (:meth:`_joined`): the tip stands on ``b``
        and the joint comes earlier. ``b``'s line moves through the tip (its slope kept; its far
        vertex vertically), the joint to where it crosses ``surface``'s line. Returns ``b``, or
        None (no such neighbour, another finger stands on ``b``, the crossing is not behind the
        tip, or a standing finger would leave its surface)."""
        b = self._joined(surface)
        if b is None or self._normal_turn(finger, b, touch) > SURFACE_MATCH_DEGREES:
            return None
        here = self._assignment_or_empty()
        if any(a == b for f, a in here.items() if f != finger):
            return None
        tip = self.model.tip(self.x, finger)
        names, pieces = self.model.surface_names, self._pieces()
        k, kb = pieces[names.index(surface)], pieces[names.index(b)]
        shared, far = (k + 1, kb + 1) if kb > k else (k, kb)
        P = [list(v) for v in self.model.profile]
        (x0, z0), (x1, z1) = P[k], P[k + 1]
        m = (z1 - z0) / (x1 - x0)
        mb = (P[far][1] - P[shared][1]) / (P[far][0] - P[shared][0])
        hb = float(tip[1]) - mb * float(tip[0])
        if abs(m - mb) <= BELIEF_TOLERANCE:
            return None
        X, Z = line_crossing((-m, 1.0), z0 - m * x0, (-mb, 1.0), hb)
        other = P[k if shared == k + 1 else k + 1][0]
        if not min(other, float(tip[0])) + JOINT_MARGIN < X < max(other, float(tip[0])):
            return None
        P[shared] = [float(X), float(Z)]
        P[far][1] = hb + mb * P[far][0]
        trial = self._keeping_standing(P, finger, on_line=False)
        if trial is None:
            return None
        # the joint is the edge of both surfaces (bracketed by the tip), the route goes on to b
        self.edges[(surface, "end")] = self.edges[(b, "start")] = (float(X), (float(X), tip[0]))
        self.next_surface[surface] = b
        self._believe(
            P,
            f"finger {finger} touched surface {b} at X = {tip[0]:.4f}, Z = {tip[1]:.4f} (its "
            f"sensed normal is {b}'s, not {surface}'s): the joint of {surface} and {b} comes "
            f"earlier, at X = {X:.4f}, Z = {Z:.4f}; surface {b}'s line moves through the tip",
            finger,
            trial,
            surface=b,
            joint=[float(X), float(Z)],
        )
        return b

    def _keeping_standing(self, vertices, finger: str, on_line: bool):
        """The model with the profile ``vertices`` if every finger but ``finger`` stays in the
        domain of the surface it stands on (with ``on_line``, also on its line), else None."""
        trial = self.model.with_profile(vertices)
        for f, a in self._assignment_or_empty().items():
            if f == finger or a not in trial.surface_names:
                continue
            tip = self.model.tip(self.x, f)
            if trial.domain_margin(a, tip) < -BELIEF_TOLERANCE or (
                on_line and abs(trial.surface_level(a, tip)) > BELIEF_TOLERANCE
            ):
                return None
        return trial

    def _assignment_or_empty(self) -> dict[str, str]:
        """The fingers' surfaces now (believed terrain; empty where it fails)."""
        try:
            return self.assignment()
        except ModelError:
            return {}

    def _slide_joint(
        self, P: list[list[float]], k: int, j: int, point, finger: str
    ) -> tuple[float, float] | None:
        """The new place of vertex ``j`` of surface piece ``k`` (``P[k]`` to ``P[k + 1]``) where it
        is a joint without a riser with the neighbouring surface: the crossing of the
        neighbour's line with surface ``k``'s line moved through the touched ``point`` (its slope
        kept), so that both lines keep their slopes and only the joint moves, along the
        neighbour (whose line holds where a finger stands on it). None at a riser or the
        profile's end, where the lines are parallel, or where the joint would pass a neighbouring
        vertex or leave a standing finger off its surface."""
        o = j - 1 if j == k else j + 1  # the held neighbour's other vertex
        if not 0 <= o < len(P) or P[o][0] == P[j][0]:
            return None
        (x0, z0), (x1, z1) = P[k], P[k + 1]
        m = (z1 - z0) / (x1 - x0)
        mn = (P[j][1] - P[o][1]) / (P[j][0] - P[o][0])
        if abs(m - mn) <= BELIEF_TOLERANCE:
            return None
        q = line_crossing((-m, 1.0), point[1] - m * point[0], (-mn, 1.0), P[o][1] - mn * P[o][0])
        X, far = float(q[0]), P[k + 1 if j == k else k][0]
        lo, hi = sorted((P[o][0], far))
        if not lo + JOINT_MARGIN < X < hi - JOINT_MARGIN:
            return None
        held = sorted((X, P[o][0]))
        others = [f for f in self.model.finger_names if f != finger]  # finger: on the surface
        tips = [float(self.model.tip(self.x, f)[0]) for f in others]
        standing = [t for t in tips if min(P[o][0], P[j][0]) <= t <= max(P[o][0], P[j][0])]
        if any(not held[0] + JOINT_MARGIN <= t <= held[1] - JOINT_MARGIN for t in standing):
            return None
        return X, float(q[1])

    def _joined(self, surface: str) -> str | None:
        """The surface after ``surface`` in the direction of travel when they meet without a
        riser (a joint of the believed profile), else None."""
        if self.model.profile is None:
            return None
        pieces, names = self._pieces(), self.model.surface_names
        i = names.index(surface)
        j = i + (1 if self.dir > 0 else -1)
        if not 0 <= j < len(pieces) or abs(pieces[j] - pieces[i]) != 1:
            return None
        return names[j]

    def _at_joint(self, surface: str, point) -> bool:
        """``point`` lies past the end of ``surface`` where it meets a neighbour without a riser
        (that joint moves, :meth:`_slide_joint`; the surface is not extended past it)."""
        k = self._pieces()[self.model.surface_names.index(surface)]
        P = self.model.profile
        end, o = (k + 1, k + 2) if point[0] > P[k + 1][0] else (k, k - 1)
        return 0 <= o < len(P) and P[o][0] != P[end][0]

    def _held_surfaces(self) -> list[str]:
        """The surfaces the fingers stand on now (believed terrain; none where it fails)."""
        return list(self._assignment_or_empty().values())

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

    def estimates(self) -> dict:
        return {"estimates": {k: asdict(v) for k, v in self.surface_estimates().items()}}
