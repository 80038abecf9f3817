"""Model A's step 5 "move another part first" (part of
:class:`~stratopt.manipulation.surface_steps.SurfaceSteps`): the body height changed before a motion
that would break a length limit.

The height (palm role ``height``) moves by the palm planner with every finger in contact, or with
a finger free by LS on its common stratum keeping that tip; the first change of a list (a grid of
:data:`HEIGHT_STEP` up to :data:`MAX_HEIGHT_CHANGE`) after which the motion keeps the limits is
taken, else the decision says none works.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from stratopt.manipulation.driver import (
    LIMIT_TOLERANCE,
)
from stratopt.manipulation.model import LIMIT_KINDS
from stratopt.manipulation.surface_route import HEIGHT_STEP, MAX_HEIGHT_CHANGE


class BodyHeights:
    """Step 5 of model A's hooks: the body height moved first for a length limit.

    A part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`: its methods run on the hooks
    object (the driver's state, the task, the options and the other parts through ``self``).
    """

    def _move_height(
        self,
        finger: str,
        changes: Sequence[float],
        accept: Callable[[np.ndarray], bool],
        explain: Callable[[float], tuple[str, dict]],
        reason: str,
        free: str | None = None,
    ) -> bool:
        """Step 5, move another part first: the body height (palm role ``height``) changed by the
        first ``dc`` of ``changes`` whose end state ``y`` passes ``accept(y)``: by the palm planner
        (every finger in contact), or with ``free`` by LS on that stratum keeping the tip of
        ``finger`` and every limit. ``explain(dc)``: the decision's message and data; False when
        no change is accepted."""
        tip = self.model.tip(self.x, finger)
        for dc in changes:
            if free is None:
                y, motion = self._palm_line("height", dc), None
            else:
                y = self._palm_line("height", dc, self.x, free)
                motion = self._ls_move(
                    free, self._goal_for_tip(y, free, finger, tip), reason, False
                )
                if self.drv.violated_limits(self.x, motion):
                    continue
                y = self.drv.samples(self.x, motion)[-1][1] if motion else self.x
            if not accept(y):
                continue
            message, data = explain(dc)
            self._decide(5, "move_other_part_first", message, finger, **data)
            if motion is not None:
                self._run(motion)
                return True
            planner = self._palm_planner(self.model.check_system.bottom_stratum(self.x))
            goal = self.x[planner.palm_indices].copy()
            goal[self.model.palm.index(self.model.palm_roles["height"])] += dc
            return self.palm_move(goal, reason, step=5)
        return False

    def _short_limits(self, y: np.ndarray, margin: float, kinds=("length",)) -> dict[str, float]:
        """The limits of ``kinds`` below ``margin`` at state ``y``."""
        return {
            k: v
            for k, v in self.model.limit_values(y).items()
            if self._limit_kind(k) in kinds and v < margin - LIMIT_TOLERANCE
        }

    def _raise_for(self, finger: str, z_over: float) -> bool:
        """Step 5, move another part first: raise the body (every finger in contact) so that the
        finger can lift to ``z_over`` keeping the length limits with ``leg_margin``."""
        common = self._free_stratum(finger)
        tip = self.model.tip(self.x, finger)
        y = self._goal_for_tip(self.x, common, finger, (tip[0], z_over))
        short = self._short_limits(y, self.opt.leg_margin)
        if not short:
            return True
        need = max(self.opt.leg_margin - v for v in short.values())
        if self._move_height(
            finger,
            [need],
            lambda y: not self._short_limits(y, 0.0),
            lambda dc: (
                f"lifting finger {finger} to Z = {z_over:.4f} violates {sorted(short)} at the "
                f"current body height: raise the body by {dc:.4f} first (all length limits hold)",
                {"raise_by": dc},
            ),
            "raise the body for the relocation",
        ):
            return True
        bad = self._short_limits(self._palm_line("height", need), 0.0)
        self._decide(
            5,
            "raise_impossible",
            f"finger {finger} cannot lift to Z = {z_over:.4f}: raising the body by {need:.4f} "
            f"violates {sorted(bad)}",
            finger,
        )
        return False

    def _height_for_target(
        self, finger: str, surface: str, common: str, failing: dict[str, float]
    ) -> tuple[bool, set[str]]:
        """Step 5 for a length limit at the target: raise or lower the body (every finger in
        contact) by the smallest ``dc`` on a grid of :data:`HEIGHT_STEP` (``|dc| <=``
        :data:`MAX_HEIGHT_CHANGE`) after which every limit of the fingers in contact holds
        with ``leg_margin`` and a target point of ``surface`` exists. Returns whether the body
        moved, and the kinds that failed the target at the heights tried (a leg through the
        material there asks for the palm to move first)."""
        steps = np.arange(HEIGHT_STEP, MAX_HEIGHT_CHANGE + HEIGHT_STEP / 2, HEIGHT_STEP)
        found: dict[str, float] = {}
        blocked: set[str] = set()

        def target_exists(y: np.ndarray) -> bool:
            if self._short_limits(y, self.opt.leg_margin, LIMIT_KINDS):
                return False
            X, _, bad = self._target_point(finger, surface, common, y)
            found["X"] = X
            blocked.update(self._limit_kind(k) for k in bad or {})
            return X is not None

        if self._move_height(
            finger,
            [v for a in steps for v in (a, -a)],
            target_exists,
            lambda dc: (
                f"no target point of surface {surface} keeps the length limits "
                f"{sorted(failing)} at the current body height: "
                f"{'raise' if dc > 0 else 'lower'} the body by {abs(dc):.4f} first (target "
                f"X = {found['X']:.4f} then valid)",
                {"height_change": float(dc)},
            ),
            "move the body height for the target",
        ):
            return True, blocked
        self._decide(
            5,
            "height_impossible",
            f"no body height within +-{MAX_HEIGHT_CHANGE} gives a target point of surface "
            f"{surface} keeping the length limits {sorted(failing)}"
            + (f" (failing there: {sorted(blocked)})" if blocked else ""),
            finger,
        )
        return False, blocked
