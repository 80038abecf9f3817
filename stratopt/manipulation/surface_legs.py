"""Model A's legs against the material (part of
:class:`~stratopt.manipulation.surface_steps.SurfaceSteps`).

A leg is the segment from the body point ``(b, c)`` (the palm roles ``travel`` and ``height``) to
a tip (:meth:`~stratopt.manipulation.model.ManipulationModel.leg_clearances`). The planner keeps
every leg out of the believed material: a posture is *leg-clear* when each leg keeps
``leg_clearance`` from every obstacle its tip is farther from and does not enter the others (the
tip stands on one), or, where a leg is already closer (a posture the run is in), does not
come closer;
and the body does not pass the leading tip in the direction of travel (the leading finger's next
touch of a riser would put its leg through the step). Every motion is checked on samples before
it is written (:meth:`LegChecks._legs_cut`): a leg through the believed material stops the run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stratopt.manipulation.driver import PENETRATION_TOLERANCE
from stratopt.plan import Segment

LEG_SEARCH_STEP = 0.01
"""Step of the search for a leg-clear stand point along a surface."""
LEG_SEARCH_LENGTH = 0.6
"""Longest search for a leg-clear stand point past the first candidate."""


class LegChecks:
    """The legs in model A's planning (module docstring).

    A part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`: its methods run on the
    hooks object (the driver's state, the task, the options and the other parts through
    ``self``).
    """

    def _leg_values(self, y: np.ndarray, clearance: float | None = None) -> np.ndarray:
        """``(fingers, obstacles)``: each leg's clearance to each obstacle at state ``y``
        (believed terrain) minus the clearance it must keep: ``clearance`` (default
        ``leg_clearance``), or for an obstacle its tip is nearer than that the tip's own
        clearance to it, at most 0 (the leg may end on the material it stands on, or go as deep
        as a tip planned into it to be stopped by the touch, no deeper)."""
        keep = self.opt.leg_clearance if clearance is None else clearance
        y = np.asarray(y, dtype=float)[None, :]
        legs = self.model.leg_clearances(y, per_obstacle=True)[0]
        tips = self.model.tips(y[0])
        tip = self.model.segment_clearances(tips, tips)
        near = tip <= keep
        return legs - np.where(near, np.minimum(tip, 0.0), keep)

    def _body_ahead(self, y: np.ndarray) -> float:
        """How far the body point lies ahead of the leading tip (in the direction of travel):
        ``dir b - max_i dir X_i``."""
        lead = float(np.max(self.dir * self.model.tips(y)[:, 0]))
        return float(self.dir * self.model.body_point(y)[0] - lead)

    def _legs_clear(
        self, y: np.ndarray, x0: np.ndarray | None = None, clearance: float | None = None
    ) -> bool:
        """``y`` is leg-clear (module docstring): every leg keeps its clearance
        (:meth:`_leg_values` >= 0, with ``clearance`` for ``leg_clearance`` if given), or does
        not come closer than at ``x0`` (the posture moved from) where it was closer, and the
        body is not ahead of the leading tip (or not further than at ``x0``)."""
        if not self.model.has_legs or not self.model.obstacles:
            return True
        need = np.zeros((len(self.model.fingers), len(self.model.obstacles)))
        ahead = 0.0
        if x0 is not None:
            need = np.minimum(need, self._leg_values(x0, clearance))
            ahead = max(ahead, self._body_ahead(x0))
        if np.any(self._leg_values(y, clearance) < need - PENETRATION_TOLERANCE):
            return False
        return self._body_ahead(y) <= ahead + PENETRATION_TOLERANCE

    def _legs_cut(self, x: np.ndarray, segments: Sequence[Segment]) -> dict[str, float]:
        """``{finger: clearance}`` of the legs the planned ``segments`` put through the believed
        material deeper than their tips (on the driver's samples); empty when none."""
        if not self.model.has_legs or not segments:
            return {}
        ys = np.array([y for _, y in self.drv.samples(x, segments)])
        c = self.model.leg_clearances(ys)
        out = {}
        for j, f in enumerate(self.model.finger_names):
            # a guarded search below the believed surface takes the tip itself into the believed
            # material: its leg may go as deep as the tip, no deeper
            tip = np.array([self.model.clearance(y, f) for y in ys])
            worst = c[:, j] - np.minimum(tip, 0.0)
            if worst.min() < -PENETRATION_TOLERANCE:
                out[f] = float(c[:, j][np.argmin(worst)])
        return out

    def _leg_clear_distance(self, finger: str, stratum: str, surface: str, point, side: float):
        """The distance ``d >= edge_margin`` from ``point`` along ``surface`` (its believed line;
        ``side`` as in :meth:`_back_off`) at which ``finger`` standing there is leg-clear, every
        :data:`LEG_SEARCH_STEP` up to :data:`LEG_SEARCH_LENGTH` further, within the limits
        (``leg_margin``); ``edge_margin`` when none is."""
        d0 = self.opt.edge_margin
        if not self.model.has_legs:
            return d0
        for i in range(int(LEG_SEARCH_LENGTH / LEG_SEARCH_STEP) + 1):
            d = d0 + i * LEG_SEARCH_STEP
            X = float(point[0]) + side * self.dir * d
            z = self.model.surface_z(surface, X)
            if z is None:
                return d0
            y = self._goal_for_tip(self.x, stratum, finger, (X, z))
            if any(v < 0.0 for v in self.model.limit_values(y).values()):
                return d0
            if self._legs_clear(y):
                return d
        return d0


__all__ = ["LEG_SEARCH_LENGTH", "LEG_SEARCH_STEP", "LegChecks"]
