"""World, touch sensor and proprioception of a relocation run (the paper's section 5: the object is
known only through touch; RELOCATION.md, "Knowing the object only through touch").

Three things are kept apart:

* the **world** (:class:`World`): the true geometry (a relocation model built from the problem's
  ``world:`` section, default the prior) and the true state, which the commanded segments move;
* the **sensor** (:class:`TouchSensor`): the planner's only access to the world. It executes
  segments (the actuators) and returns what the robot measures of its own configuration
  (proprioception: every state but the model's ``world_states``, the object pose of model B);
  it runs guarded motions that stop at the first touch of the true material and returns the
  contact point (with seeded Gaussian noise of standard deviation ``sensing.noise`` on each
  coordinate) and the material's outward normal there;
* the **belief**: the planner's model (built from the problem's geometry: the prior) and its
  estimates, kept by the model's hooks (:mod:`~stratopt.manipulation.surface_steps`,
  :mod:`~stratopt.manipulation.regrasp_steps`).

Every read of the world goes through :meth:`World.reading` (a counter of open reads), so that a
test can seal the world: an access while no read is open raises.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from stratopt.errors import ModelError
from stratopt.plan import Segment

GUARD_SAMPLES = 48
"""Samples per segment of a guarded motion."""
PENETRATION_TOLERANCE = 1e-9
"""A clearance below minus this is a penetration (the guard stops before it)."""
ROOT_TOLERANCE = 1e-14
"""Time tolerance of the touch found by Brent's method."""
RAY_TOLERANCE = 1e-12
"""Tolerance of the ray-face intersection of a straight approach (model B)."""
NORMAL_STEP = 1e-6
"""Finite-difference step of the material's normal at a touch (model A)."""


@dataclass(frozen=True)
class SensingOptions:
    """The touch sensor's noise: ``noise`` the standard deviation of each coordinate of a sensed
    contact point (model units; 0: exact), ``seed`` the seed of its generator."""

    noise: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class Touch:
    """A sensed touch: ``point`` (model A: world frame; model B: palm frame, with the sensor's
    noise), ``normal`` (outward unit normal of the touched material there, same frame) and
    ``valid`` (model B: the touch lies on a face at least ``corner_margin`` from its corners;
    model A: always True)."""

    point: np.ndarray
    normal: np.ndarray
    valid: bool = True


class World:
    """The truth of a run: ``model`` (the true geometry) and the state ``x`` it is in.

    Only :class:`TouchSensor` (while planning) and the plan's checks (after planning) read it;
    each read is inside :meth:`reading`.
    """

    def __init__(self, model, x0: np.ndarray, sensing: SensingOptions | None = None) -> None:
        sensing = sensing or SensingOptions()
        self._reads = 0
        self.model = model
        self.system = model.system
        self.x0 = np.asarray(x0, dtype=float).copy()
        self.x = np.asarray(x0, dtype=float).copy()
        self.sensing = sensing
        self.rng = np.random.default_rng(sensing.seed)

    @contextmanager
    def reading(self) -> Iterator[World]:
        """Open a read of the world (nested reads count)."""
        object.__setattr__(self, "_reads", object.__getattribute__(self, "_reads") + 1)
        try:
            yield self
        finally:
            object.__setattr__(self, "_reads", object.__getattribute__(self, "_reads") - 1)


def proprioceptive(model) -> list[int]:
    """Indices of the states the robot measures (all but ``model.world_states``)."""
    hidden = set(getattr(model, "world_states", ()))
    return [i for i, n in enumerate(model.state_names) if n not in hidden]


class TouchSensor:
    """The planner's access to the world (module docstring)."""

    def __init__(self, world: World) -> None:
        self._world = world
        with world.reading():
            model = world.model
            self.known = proprioceptive(model)
            self.noise = float(world.sensing.noise)

    # ------------------------------------------------------------------ actuation
    def execute(self, segments: Sequence[Segment]) -> np.ndarray:
        """Run ``segments`` on the world (each on its stratum's flow); the proprioceptive state
        after them (the values of the states :attr:`known`)."""
        with self._world.reading() as w:
            for seg in segments:
                flow = w.system.stratum_flow(seg.stratum)
                w.x = flow(w.x, np.array(seg.u), seg.duration)
            return w.x[self.known].copy()

    def proprioception(self) -> np.ndarray:
        """The measured states now (:attr:`known`)."""
        with self._world.reading() as w:
            return w.x[self.known].copy()

    # ------------------------------------------------------------------ sensing
    def _noisy(self, point: np.ndarray) -> np.ndarray:
        p = np.asarray(point, dtype=float)
        if self.noise <= 0.0:
            return p.copy()
        with self._world.reading() as w:
            return p + w.rng.normal(0.0, self.noise, size=p.shape)

    def guard(self, seg: Segment) -> tuple[Segment, str | None]:
        """``seg`` from the world's state as a guarded motion: it stops where a free tip touches
        the true material (its clearance crosses 0, bracketed on :data:`GUARD_SAMPLES` samples,
        found by Brent's method). Returns the (possibly shortened) segment and the finger, or
        None; nothing is executed."""
        with self._world.reading() as w:
            m = w.model
            free = m.free_fingers(seg.stratum)
            if not free or seg.duration == 0:
                return seg, None
            u, flow, x = np.array(seg.u), w.system.stratum_flow(seg.stratum), w.x.copy()

            def clearance(t: float, f: str) -> float:
                return m.clearance(flow(x, u, t), f)

            ts = np.linspace(0.0, seg.duration, GUARD_SAMPLES + 1)
            for f in free:
                vals = [clearance(t, f) for t in ts]
                for k in range(1, len(ts)):
                    if vals[k] < -PENETRATION_TOLERANCE:
                        t_hit = (
                            ts[k - 1]
                            if vals[k - 1] <= 0
                            else brentq(
                                lambda t, f=f: clearance(t, f),
                                ts[k - 1],
                                ts[k],
                                xtol=ROOT_TOLERANCE,
                            )
                        )
                        label = seg.label + " (stopped at touch)"
                        return Segment(seg.stratum, float(t_hit), seg.u, label), f
            return seg, None

    def clearance_at(self, point: Sequence[float]) -> float:
        """Model A: the signed clearance of a world point to the true material (a tip feeling
        its way along a face: the guarded slide of a probe)."""
        with self._world.reading() as w:
            return float(w.model.point_clearance(point))

    def touching(self, finger: str, depth: float) -> bool:
        """Model A: the tip of ``finger`` meets the material within ``depth`` below it (the
        contact switch of a foot set down: its clearance to the true terrain is at most
        ``depth``)."""
        with self._world.reading() as w:
            p = w.model.tip(w.x, finger)
            return float(w.model.point_clearance(p)) <= depth

    def touch(self, finger: str) -> Touch:
        """The contact of ``finger`` now: its tip (world frame for model A, palm frame for
        model B) with the sensor's noise, the true material's outward normal there and, for
        model B, whether it is a valid contact (on a face, ``corner_margin`` from its corners)."""
        with self._world.reading() as w:
            m = w.model
            p = np.asarray(m.tip(w.x, finger), dtype=float)
            if hasattr(m, "object_pose"):
                return self._ray_touch(p)
            normal = _gradient(m.point_clearance, p)
        return Touch(self._noisy(p), normal)

    def approach_depth(
        self, start: np.ndarray, direction: np.ndarray, depth: float
    ) -> float | None:
        """Model B: how far (at most ``depth``) a tip moving from the palm-frame ``start`` along
        ``direction`` goes before it touches the true object (the first face crossed by the ray,
        within the face's segment); None when it does not."""
        with self._world.reading() as w:
            m = w.model
            o, th = m.object_pose(w.x)
            c, s = np.cos(th), np.sin(th)
            R = np.array([[c, -s], [s, c]])
            q0 = R.T @ (np.asarray(start, dtype=float) - o)
            d = R.T @ np.asarray(direction, dtype=float)
            poly = m.geometry.polygon
            best = None
            for a in poly.faces:
                n = poly.normal(a)
                rate = -float(n @ d)
                if rate <= RAY_TOLERANCE:
                    continue
                t = (float(n @ q0) - poly.offset(a)) / rate
                if 0 <= t <= depth:
                    q = q0 + d * t
                    along = float(poly.tangent(a) @ q) - poly.centre(a)
                    if abs(along) <= poly.half_length(a) + RAY_TOLERANCE and (
                        best is None or t < best
                    ):
                        best = t
            return best

    def _ray_touch(self, palm_point: np.ndarray) -> Touch:
        """The touch at a palm-frame point of the true object's boundary (model B)."""
        with self._world.reading() as w:
            m = w.model
            o, th = m.object_pose(w.x)
            c, s = np.cos(th), np.sin(th)
            R = np.array([[c, -s], [s, c]])
            q = R.T @ (palm_point - o)
            poly = m.geometry.polygon
            a = min(poly.faces, key=lambda f: abs(float(poly.normal(f) @ q) - poly.offset(f)))
            along = float(poly.tangent(a) @ q) - poly.centre(a)
            valid = abs(along) <= poly.half_length(a) - m.geometry.corner_margin + RAY_TOLERANCE
            normal = R @ poly.normal(a)
        return Touch(self._noisy(palm_point), normal, valid)


def _gradient(fn, p: np.ndarray) -> np.ndarray:
    """Unit central-difference gradient of the clearance ``fn`` at ``p`` (the outward normal of
    the material there); ``(0, 1)`` where it vanishes."""
    g = np.array(
        [
            (fn(p + e) - fn(p - e)) / (2 * NORMAL_STEP)
            for e in (np.array([NORMAL_STEP, 0.0]), np.array([0.0, NORMAL_STEP]))
        ]
    )
    norm = float(np.linalg.norm(g))
    if not np.isfinite(norm) or norm == 0.0:
        return np.array([0.0, 1.0])
    return g / norm


def world_error(message: str) -> ModelError:
    """A world that does not fit the prior (another number of surfaces, faces or fingers)."""
    return ModelError(f"world: {message}")


__all__ = [
    "SensingOptions",
    "Touch",
    "TouchSensor",
    "World",
    "proprioceptive",
    "world_error",
]
