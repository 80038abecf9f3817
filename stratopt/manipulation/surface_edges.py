"""Model A's feel for the end of a surface before a step down (part of
:class:`~stratopt.manipulation.surface_steps.SurfaceSteps`).

A step down is probed by lowering a tip past the end of the surface it stands on. With the body
behind the tip, a leg (body to tip) clears the end's corner ``(e, Z_e)`` for every ``e`` behind
the tip only while the tip is at or above the surface: the leg then rises from the tip and
passes over the corner. Once the tip is lower, a corner anywhere between the leg's crossing of
the surface's height and the tip puts the leg through the step. A landing chosen against the
*believed* end keeps ``leg_clearance`` from the believed corner only; a true end farther in the
direction of travel than that (a world that differs from the prior) is cut.

So the end a landing relies on is sensed first, from above (the paper's step 4: sense again while
what the next motion relies on is not known well enough). The free tip rises
:data:`EDGE_HOVER` above the point where it stands and moves at unit speed along the surface's
believed line, in the direction of travel, feeling the material :data:`EDGE_FEEL_DEPTH` below it
(the touch sensor's clearance of that point, as a probe sliding up a riser feels the face
ahead). Over the surface that point is inside the material (clearance ``<= 0``); past the end it
is in the air. The end is the first sign change, sampled every :data:`EDGE_FEEL_STEP` and found
by Brent's method, so for a vertical riser ``e`` exactly. The believed riser moves there (and the
surface's last valid point with it), and the landing past it keeps
:data:`FELT_CORNER_CLEARANCE` from the true corner (the corner is measured; the larger
``leg_clearance`` is the margin for a corner known only from the prior). A felt end is felt once
(``felt_ends``): a landing deferred for the legs (the body must move on first) lands past it in
a later loop.

The tip never goes below the surface while it feels, so the feel itself keeps every leg above
the corner. A surface that goes on past the finger's reach (a limit, or a leg that would come
closer to the material than the run allows) is believed to go on to the farthest point felt; the
tip lands there and the probe waits until the body has moved (step 4). A feel stopped by a touch
(the surface rising under the hovering tip) records that contact (the belief follows it) and
defers the probe the same way.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from stratopt.manipulation.driver import LIMIT_TOLERANCE, ROOT_TOLERANCE
from stratopt.manipulation.kit.motion import run_guarded
from stratopt.plan import Segment

EDGE_HOVER = 2e-3
"""Height above the surface at which the tip moves while it feels for the surface's end."""
EDGE_FEEL_DEPTH = 5e-3
"""Depth below the hovering tip at which the material is felt (``EDGE_FEEL_DEPTH - EDGE_HOVER``
below the surface where the feel starts: the margin for the surface's line differing from the
believed one along the feel)."""
EDGE_FEEL_STEP = 5e-3
"""Sampling step of the feel along the surface (its length; the tip moves at unit speed)."""
EDGE_FEEL_LENGTH = 1.5
"""Longest feel (the finger's reach ends it sooner on every model of the suite)."""
FELT_CORNER_CLEARANCE = 5e-3
"""Clearance a leg keeps from the material at a landing past a felt end (the corner is measured,
so ``leg_clearance``, the margin for a corner off its prior, is not needed there; this one covers
a riser that is not quite vertical below the felt corner)."""
FEEL_LABEL = "probe: feel for the end of the surface"
"""Label of the feel's motion."""


class EdgeFeel:
    """The feel for a surface's end (module docstring).

    A part of :class:`~stratopt.manipulation.surface_steps.SurfaceSteps`: its methods run on the
    hooks object (the driver's state, the task, the options and the other parts through
    ``self``).
    """

    def _corner_clearance(self, surface: str) -> float | None:
        """The clearance a landing past the end of ``surface`` keeps for its legs:
        :data:`FELT_CORNER_CLEARANCE` when the end is felt, else None (``leg_clearance``)."""
        return FELT_CORNER_CLEARANCE if surface in self.felt_ends else None

    def _feel_end(self, stratum: str, finger: str, surface: str) -> float | None:
        """Feel for the end of ``surface``, on which the free (lifted in ``stratum``) ``finger``
        stands (module docstring). Returns the end's ``X`` (the tip hovering above it), or None
        with the probe deferred and the tip standing on the surface again: the surface goes on
        past the finger's reach (the tip landed at the farthest point felt) or the feel was
        stopped by a touch (that contact recorded)."""
        t_end, touched = self._feel_edge(stratum, finger, self.dir)
        here = self.model.tip(self.x, finger)
        z = float(here[1]) - (0.0 if touched else EDGE_HOVER)
        if touched:  # the surface rose under the tip: that contact, no end felt
            self._land(stratum, finger, surface, FEEL_LABEL + " (touched)")
            self._decide(
                2,
                "probe_deferred",
                f"finger {finger} touched surface {surface} at X = {here[0]:.4f} while feeling "
                "for its end (the surface rises under the tip): the end is felt again in a "
                "later loop (step 4)",
                finger,
            )
            return None
        if t_end is None:
            self._extend_surface(surface, (float(here[0]), z), finger)
            self._land(stratum, finger, surface, FEEL_LABEL + " (lower back)")
            self._decide(
                2,
                "probe_deferred",
                f"finger {finger} felt surface {surface} go on to X = {here[0]:.4f}, the end of "
                "its reach: the end of the surface is felt again after the body has moved "
                "(step 4)",
                finger,
            )
            return None
        X_end = float(here[0])
        self._believe_riser((X_end, z), finger)
        self.last_valid[surface] = X_end
        self.felt_ends[surface] = X_end
        self._decide(
            2,
            "end_felt",
            f"finger {finger} felt the end of surface {surface} at X = {X_end:.4f} (the tip "
            f"{EDGE_HOVER} above it, the material {EDGE_FEEL_DEPTH} below the tip): the landing "
            "past it keeps its leg clear of the true corner",
            finger,
            edge=X_end,
        )
        return X_end

    def _feel_edge(self, stratum: str, finger: str, direction: float) -> tuple[float | None, bool]:
        """The feel's motion (module docstring): the free ``finger``, standing on a surface,
        rises :data:`EDGE_HOVER` and moves along the surface's believed line in the direction
        ``direction`` (``+1`` or ``-1`` in ``X``) until the material :data:`EDGE_FEEL_DEPTH`
        below it ends, within its limits and with its legs clear. Returns ``(t, touched)``: the
        time at which the edge was found (the tip hovering above it) or None (the tip at the
        farthest point felt, hovering), and whether a touch stopped the motion first (the tip
        touching)."""
        tip = np.asarray(self.model.tip(self.x, finger), dtype=float)
        # the believed line through the tip (the scan's: :meth:`_scan_point`)
        slope = self._scan_point(finger, float(tip[0]) + 1.0)[1] - float(tip[1])
        self._run(
            [self._tip_segment(stratum, finger, tip + (0.0, EDGE_HOVER), FEEL_LABEL + " (lift)")]
        )
        velocity = np.array([direction, direction * slope]) / np.hypot(1.0, slope)
        u = self._tip_input(stratum, finger, velocity)
        flow, x0 = self.drv.flow(stratum), self.x.copy()

        def below(t: float) -> float:
            p = self.model.tip(flow(x0, u, t), finger)
            return self.drv.sensor.clearance_at((p[0], p[1] - EDGE_FEEL_DEPTH))

        def within(t: float) -> bool:
            y = flow(x0, u, t)
            limits = self.model.limit_values(y).values()
            return all(v >= -LIMIT_TOLERANCE for v in limits) and self._legs_clear(y, x0)

        t_end, t_ok = None, 0.0
        if below(0.0) > 0.0:
            t_end = 0.0
        for k in range(1, int(EDGE_FEEL_LENGTH / EDGE_FEEL_STEP) + 1):
            if t_end is not None:
                break
            t = k * EDGE_FEEL_STEP
            if not within(t):
                break
            if below(t) > 0.0:
                t_end = float(brentq(below, t_ok, t, xtol=ROOT_TOLERANCE))
            else:
                t_ok = t
        duration = t_ok if t_end is None else t_end
        seg = Segment(stratum, float(duration), tuple(float(v) for v in u), FEEL_LABEL)
        touched = duration > 0.0 and run_guarded(self, [seg]) is not None
        return t_end, touched


__all__ = ["EDGE_FEEL_DEPTH", "EDGE_FEEL_STEP", "EDGE_HOVER", "FELT_CORNER_CLEARANCE", "EdgeFeel"]
