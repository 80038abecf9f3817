"""Motion jobs of the relocation kit: the palm step, straight tip motions, guarded runs, contact
events (written once for every model's hooks).

* :func:`palm_step`: a palm motion with every finger in contact (step 1, or step 5's "move another
  part first"): refused when the model's precondition fails (``palm_refused``), skipped at the goal
  (``palm_skip``), planned by the palm planner (``palm_failed`` with the reachable and missing
  directions), checked against the limits on samples of the planner's model (``palm_failed``),
  run, and recorded (``palm``) with the model's description.
* :func:`straight_segment`: free tips moved together along straight lines, ``p_f(t) = p_f +
  (t / T) d_f``, at the speed of the farthest (``T = max_f |d_f| / speed``); each finger's inputs
  ``u_f`` give its tip the velocity ``d_f / T`` (the model's :class:`TipInputs`).
* :func:`run_guarded`: segments run as guarded motions
  (:meth:`~stratopt.manipulation.driver.RelocationDriver.guard`): the first touch of the true
  material stops the motion.
* :func:`contact_event`: a contact made is marked in the plan by a zero-input segment on the
  stratum reached, so that the re-simulation checks the switch.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from stratopt.plan import Segment

if TYPE_CHECKING:
    from stratopt.manipulation.driver import RelocationSteps
    from stratopt.manipulation.palm import PalmPlanner, PalmResult

AT_GOAL_TOLERANCE = 1e-12
"""A palm this close to its goal (every coordinate) does not move (``palm_skip``)."""


class TipInputs(Protocol):
    """The model's hook of :func:`straight_segment`: the inputs ``{index: value}`` that move the
    free tip of ``finger`` at ``velocity`` (the model's tip coordinates) on ``stratum``."""

    def __call__(self, finger: str, velocity: np.ndarray) -> Mapping[int, float]: ...


def straight_segment(
    stratum: str,
    n_inputs: int,
    moves: Mapping[str, np.ndarray],
    tip_inputs: TipInputs,
    label: str,
    speed: float = 1.0,
    length: Callable[[np.ndarray], float] = lambda d: float(np.linalg.norm(d)),
) -> Segment:
    """One segment moving the free tips of ``moves`` (``{finger: displacement d_f}``) along
    straight lines at the speed of the farthest (module docstring); ``length(d)`` is the distance
    the speed refers to (the Euclidean norm by default)."""
    duration = max(length(np.asarray(d, dtype=float)) for d in moves.values()) / speed
    u = np.zeros(n_inputs)
    for finger, d in moves.items():
        for j, value in tip_inputs(finger, np.asarray(d, dtype=float) / duration).items():
            u[j] = value
    return Segment(stratum, float(duration), tuple(float(v) for v in u), label)


def run_guarded(steps: RelocationSteps, segments: Sequence[Segment]) -> str | None:
    """Run ``segments`` one by one as guarded motions; the first one stopped by a touch is run to
    the touch and ends the motion. Returns the touching finger, or None."""
    for seg in segments:
        short, hit = steps.drv.guard(steps.x, seg)
        steps._run([short])
        if hit is not None:
            return hit
    return None


def contact_event(steps: RelocationSteps, stratum: str, label: str, dwell: float = 0.0) -> None:
    """Mark a contact made (module docstring): a zero-input segment of ``dwell`` on ``stratum``,
    run like any other; with ``dwell = 0`` nothing moves, so the segment is appended only when the
    plan's last segment is on another stratum (the switch the re-simulation must see)."""
    seg = Segment(stratum, dwell, (0.0,) * steps.drv.m, label)
    if dwell > 0.0:
        steps._run([seg])
    elif steps.segments and steps.segments[-1].stratum != stratum:
        steps.segments.append(seg)


def palm_step(
    steps: RelocationSteps,
    planner: PalmPlanner,
    goal: np.ndarray,
    step: int,
    tolerance: float,
    describe: Callable[[PalmResult, np.ndarray], tuple[str, dict[str, Any]]],
    refused: str | None = None,
    label: str | None = None,
) -> tuple[bool, PalmResult | None]:
    """A palm motion of ``planner`` to the palm ``goal`` (module docstring), recorded as paper
    step ``step``: ``refused`` is the model's reason not to move (its precondition), ``label``
    relabels the planned segments (default: the planner's), ``describe(result, p0)`` gives the
    ``palm`` decision's message and data. Returns whether the palm reached its goal, and the
    planner's result (None when nothing was planned)."""
    if refused is not None:
        steps._decide(step, "palm_refused", refused)
        return False, None
    p0 = steps.x[planner.palm_indices].copy()
    if np.allclose(p0, goal, atol=AT_GOAL_TOLERANCE):
        steps._decide(step, "palm_skip", f"palm already at {np.round(p0, 4).tolist()}")
        return True, None
    res = planner.plan(steps.x, goal, tolerance)
    if not res.success:
        steps._decide(
            step, "palm_failed", res.message, reachable=res.reachable, missing=res.missing
        )
        return False, res
    viol = steps.drv.violated_limits(steps.x, res.segments)
    if viol:
        steps._decide(step, "palm_failed", f"palm motion violates limits {viol}")
        return False, res
    segments = res.segments
    if label is not None:
        segments = [Segment(s.stratum, s.duration, s.u, label) for s in segments]
    steps._run(segments)
    message, data = describe(res, p0)
    steps._decide(step, "palm", message, **data)
    return True, res


__all__ = [
    "AT_GOAL_TOLERANCE",
    "TipInputs",
    "contact_event",
    "palm_step",
    "run_guarded",
    "straight_segment",
]
