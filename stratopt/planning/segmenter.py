"""Multi-point trajectories: the paper's step-length rule, distance correction and time scaling.

The path is a list of *described points* ``q_1, q_2, ...`` (the paper's "o"). Between them the
planner runs LS (:class:`~stratopt.planning.ls.LafferriereSussmann`) from the current point
``p_i``. Options (the paper's section 4):

* **step-length rule** (``step_rule``), the paper's rule with stratopt's floor and ceiling, stated
  in full on :class:`StepRule` and applied by :func:`next_distance`: before planning toward the
  described point ``q_i`` from ``p_i``, D halves and points are inserted on the segment ``p_i q_i``
  (the paper's "*") where ``|q_i - p_i| > D_{i-1}``, and D doubles back where
  ``|q_i - p_i| < D_{i-1}/2``.
* **distance correction** (``distance_correction``): every sub-segment is planned from the point
  actually reached (the paper's "+"), not from the previous described point. Without it the words are
  planned from the described points and executed one after the other, so errors accumulate (the
  paper's Fig. 4).
* **bisection** (stratopt's addition, ``bisection``): a sub-segment whose LS iteration fails (diverges
  or exhausts its iterations) is split at its midpoint and retried, up to ``max_insertions``.

**Time scaling** (``prescribed`` timing): a driftless system run with inputs scaled by c takes 1/c
of the time on the same path, so each sub-segment's inputs are multiplied by the quotient of its
computed and desired durations; inserted points get desired times by linear interpolation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from stratopt.plan import Segment
from stratopt.planning.ls import LSResult
from stratopt.stopping import check_stop

MIN_DISTANCE_FRACTION = 8.0
"""Default floor of the step-length rule: ``D_min = D_1 / MIN_DISTANCE_FRACTION``.

The config schema's ``DEFAULT_MIN_DISTANCE_FRACTION`` is the same number (the planning layer
imports nothing from ``config``; ``tests/test_section4_claims.py`` checks that they agree)."""
RULE_FACTOR = 2.0
"""The paper's halving and doubling factor of the step-length rule (``D/2``, ``2 D``); equal to
the config schema's ``DEFAULT_RULE_FACTOR`` (checked by the tests)."""
BRANCH_HALVE = "halve"
BRANCH_DOUBLE = "double"
BRANCH_KEEP = "keep"


@dataclass(frozen=True)
class StepRule:
    r"""Options of the multi-point segmenter: the step-length rule, distance correction, bisection.

    The step-length rule (the paper's section 4; active when ``step_rule`` and ``initial_distance``
    are set) keeps an estimate D of LS's critical distance. Before the described point ``q_i`` is
    planned from the current point ``p_i`` (``p_i = q_{i-1}``, or the point reached there with
    distance correction), with ``d_i = |q_i - p_i|`` (Euclidean, all states):

    * ``d_i > D_{i-1}``: ``D_i = max(D_{i-1} / shrink_factor, D_min)`` and ``ceil(d_i / D_i) - 1``
      equally spaced points are inserted on the segment ``p_i q_i``, so consecutive points are at
      most ``D_i`` apart (branch ``"halve"``);
    * ``d_i < D_{i-1} / grow_factor``: ``D_i = min(grow_factor * D_{i-1}, D_max)`` (``"double"``);
    * otherwise ``D_i = D_{i-1}`` (``"keep"``).

    The paper's rule is ``shrink_factor = grow_factor = 2``, no floor and no ceiling. It looks at
    distances only: there is no error threshold (LS's own ``planner.tolerance`` decides whether a
    sub-segment converged, and the rule never sees it).

    Parameters
    ----------
    step_rule : bool
        Apply the rule (the paper's "improvement").
    initial_distance : float, optional
        ``D_1 > 0``, the first estimate of the critical distance. It has no default: it is a length
        in the problem's state units (the committed hexapod runs use 0.25, justified by
        ``results/sweeps/step_rule_hexapod``).
    min_distance : float, optional
        Floor ``D_min``, default ``D_1 / MIN_DISTANCE_FRACTION`` (``D_1 / 8``). Read literally, the
        rule halves D at every described segment longer than D, and on a path whose points are all
        farther apart than ``D_1`` nothing ever doubles it back, so D would shrink to 0 (8000
        inserted points were seen on a 12-point path before the floor).
    max_distance : float, optional
        Ceiling ``D_max``, default ``D_1``: the paper "restores" D by doubling, read here as never
        above where it started. Without it a run of close points doubles D without bound, and the
        next far described point is planned in one jump longer than any D that ever converged
        (``tests/test_section4_claims.py`` shows that failure).
    shrink_factor, grow_factor : float
        The halving and doubling factors, both ``RULE_FACTOR = 2`` (the paper's), each ``> 1``.
    distance_correction : bool
        Plan every sub-segment from the point actually reached (the paper's "+"); off, words planned
        from the described points are executed one after the other and errors accumulate.
    bisection : bool
        stratopt's addition: split a sub-segment whose LS iteration fails at its midpoint and retry.
    max_insertions : int
        Largest number of points bisection may insert on the whole path.
    """

    step_rule: bool = False
    initial_distance: float | None = None
    min_distance: float | None = None
    max_distance: float | None = None
    shrink_factor: float = RULE_FACTOR
    grow_factor: float = RULE_FACTOR
    distance_correction: bool = True
    bisection: bool = True
    max_insertions: int = 64

    def __post_init__(self) -> None:
        for name in ("shrink_factor", "grow_factor"):
            if not getattr(self, name) > 1:
                raise ValueError(f"StepRule.{name} must be > 1, got {getattr(self, name)}")
        for name in ("initial_distance", "min_distance", "max_distance"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"StepRule.{name} must be > 0, got {value}")
        low, high = self.floor, self.ceiling
        if low is not None and high is not None and low > high:
            raise ValueError(
                f"StepRule: the floor D_min = {low} is above the ceiling D_max = {high}"
            )

    @property
    def active(self) -> bool:
        """Whether the rule acts (``step_rule`` and a ``D_1``)."""
        return self.step_rule and self.initial_distance is not None

    @property
    def floor(self) -> float | None:
        """``D_min``: ``min_distance``, or ``D_1 / MIN_DISTANCE_FRACTION``."""
        if self.min_distance is not None:
            return self.min_distance
        return (
            None if self.initial_distance is None else self.initial_distance / MIN_DISTANCE_FRACTION
        )

    @property
    def ceiling(self) -> float | None:
        """``D_max``: ``max_distance``, or ``D_1``."""
        return self.max_distance if self.max_distance is not None else self.initial_distance


def next_distance(D: float, dist: float, rule: StepRule) -> tuple[float, int, str]:
    """One application of the step-length rule (:class:`StepRule`).

    Parameters
    ----------
    D : float
        ``D_{i-1}``.
    dist : float
        ``d_i = |q_i - p_i|``.

    Returns
    -------
    D_i : float
    pieces : int
        Number of sub-segments of ``p_i q_i`` (1: no point inserted; ``ceil(d_i / D_i)`` after a
        halving).
    branch : str
        ``"halve"``, ``"double"`` or ``"keep"``.
    """
    floor, ceiling = rule.floor, rule.ceiling
    if floor is None or ceiling is None:
        raise ValueError("next_distance: the step-length rule needs initial_distance")
    if dist > D:
        D = max(D / rule.shrink_factor, floor)
        return D, max(1, math.ceil(dist / D)), BRANCH_HALVE
    if dist < D / rule.grow_factor:
        return min(rule.grow_factor * D, ceiling), 1, BRANCH_DOUBLE
    return D, 1, BRANCH_KEEP


@dataclass
class PathPoint:
    """A point of the path: described (given) or inserted, with what was reached there."""

    desired: np.ndarray
    kind: str  # "described" | "inserted" | "bisection"
    described_index: int
    t: float | None = None
    reached: np.ndarray | None = None
    error: float = float("nan")
    segment_start: int = 0
    segment_end: int = 0
    status: str = ""
    iteration_errors: list[float] = field(default_factory=list)
    elements: list[int] = field(default_factory=list)
    critical_distance: float | None = None
    """D of the step-length rule when this point was planned (None without the rule)."""
    rule_branch: str = ""
    """The rule's branch at this point's described segment (:func:`next_distance`), or ""."""


@dataclass
class PathResult:
    """All points of a multi-point plan and the concatenated segments."""

    points: list[PathPoint]
    segments: list[Segment]
    status: str
    message: str

    @property
    def described(self) -> list[PathPoint]:
        return [p for p in self.points if p.kind == "described"]


SolveFn = Callable[[np.ndarray, np.ndarray], LSResult]
ReplayFn = Callable[[np.ndarray, Sequence[Segment]], np.ndarray]


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


def follow_path(
    x0: np.ndarray,
    targets: Sequence[tuple[np.ndarray, float | None]],
    solve: SolveFn,
    replay: ReplayFn,
    rule: StepRule,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> PathResult:
    """Plan through the described points ``targets`` (state, desired time or None).

    Parameters
    ----------
    solve : callable (x_from, goal) -> LSResult
        Iterated LS from ``x_from``; its segments are executed from ``x_from``.
    replay : callable (x, segments) -> final state
        Re-runs physical segments from another point (used without distance correction).
    """
    x = np.asarray(x0, dtype=float).copy()
    planned_from = x.copy()
    D = rule.initial_distance if rule.active else None
    points: list[PathPoint] = []
    segments: list[Segment] = []
    insertions = 0
    failures: list[str] = []
    for i, (goal, t) in enumerate(targets):
        goal = np.asarray(goal, dtype=float)
        start = x if rule.distance_correction else planned_from
        dist = _distance(goal, start)
        subgoals: list[tuple[np.ndarray, str]] = []
        branch = ""
        if D is not None:
            D, pieces, branch = next_distance(D, dist, rule)
            for k in range(1, pieces):
                subgoals.append((start + (goal - start) * k / pieces, "inserted"))
        subgoals.append((goal, "described"))
        queue = list(subgoals)
        while queue:
            check_stop()
            sub, kind = queue.pop(0)
            plan_from = x if rule.distance_correction else planned_from
            res = solve(plan_from, sub)
            if (
                not res.success
                and rule.bisection
                and insertions < rule.max_insertions
                and rule.distance_correction
            ):
                mid = 0.5 * (plan_from + sub)
                queue[:0] = [(mid, "bisection"), (sub, kind)]
                insertions += 1
                continue
            start_index = len(segments)
            if rule.distance_correction:
                x = res.final.copy()
                segments.extend(res.segments)
            else:
                x = replay(x, res.segments)
                segments.extend(res.segments)
            planned_from = sub.copy()
            if not res.success:
                failures.append(f"point {len(points) + 1} ({kind}): {res.message}")
            points.append(
                PathPoint(
                    desired=sub.copy(),
                    kind=kind,
                    described_index=i,
                    t=t if kind == "described" else None,
                    reached=x.copy(),
                    error=_distance(x, sub),
                    segment_start=start_index,
                    segment_end=len(segments),
                    status=res.status,
                    iteration_errors=list(res.errors),
                    elements=list(res.steps[0].elements) if res.steps else [],
                    critical_distance=D,
                    rule_branch=branch,
                )
            )
        if progress:
            progress(i + 1, len(targets))
    status = "converged" if not failures else "partial"
    errs = [p.error for p in points if p.kind == "described"]
    message = (
        f"{len(errs)} described point(s), {len(points) - len(errs)} inserted; "
        f"max error {max(errs):.3g}, mean {float(np.mean(errs)):.3g}"
    )
    if failures:
        message += "; not converged: " + "; ".join(failures[:3])
        if len(failures) > 3:
            message += f"; and {len(failures) - 3} more"
    return PathResult(points, segments, status, message)


def interpolate_times(points: Sequence[PathPoint], x0: np.ndarray) -> list[float]:
    """Desired time of every point: described times given, inserted ones interpolated by distance."""
    times: list[float] = []
    prev_t, prev_x = 0.0, np.asarray(x0, dtype=float)
    i = 0
    while i < len(points):
        j = i
        while points[j].kind != "described":
            j += 1
        t_end = points[j].t
        if t_end is None:
            raise ValueError(f"described point {points[j].described_index + 1} has no time")
        chain = [prev_x] + [p.desired for p in points[i : j + 1]]
        lengths = np.array([_distance(a, b) for a, b in zip(chain[:-1], chain[1:], strict=True)])
        total = float(lengths.sum())
        cum = np.cumsum(lengths) / total if total > 0 else np.linspace(1, 1, len(lengths))
        times.extend(prev_t + (t_end - prev_t) * float(c) for c in cum)
        times[-1] = t_end
        prev_t, prev_x = t_end, points[j].desired
        i = j + 1
    return times


def scale_times(
    points: Sequence[PathPoint],
    segments: Sequence[Segment],
    x0: np.ndarray,
    rest_stratum: str,
    n_inputs: int,
) -> list[Segment]:
    """The paper's time scaling: each sub-segment's inputs times (computed / desired duration).

    A sub-segment that needs no motion but has a positive desired duration becomes a rest segment
    (zero inputs on ``rest_stratum``). The points' segment ranges are updated in place.
    """
    desired = interpolate_times(points, x0)
    out: list[Segment] = []
    prev_t = 0.0
    for p, t in zip(points, desired, strict=True):
        want = t - prev_t
        if want <= 0:
            raise ValueError(f"desired times must increase; got {t} after {prev_t}")
        segs = segments[p.segment_start : p.segment_end]
        computed = sum(s.duration for s in segs)
        start = len(out)
        if computed > 0:
            c = computed / want
            out.extend(
                Segment(s.stratum, s.duration / c, tuple(float(v) * c for v in s.u), s.label)
                for s in segs
            )
        else:
            out.append(Segment(rest_stratum, want, (0.0,) * n_inputs, "rest"))
        p.segment_start, p.segment_end = start, len(out)
        p.t = t
        prev_t = t
    return out
