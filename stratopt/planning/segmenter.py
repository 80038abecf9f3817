"""Multi-point trajectories: the paper's step-length rule, distance correction and time scaling.

The path is a list of *described points* ``q_1, q_2, ...`` (the paper's "o"). Between them the
planner runs LS (:class:`~stratopt.planning.ls.LafferriereSussmann`) from the current point
``p_i``. Options (the paper's section 4):

* **step-length rule** (``step_rule``) with initial distance ``D_1``: before planning toward ``q_i``,
  if ``|q_i - p_i| > D_{i-1}`` then ``D_i = D_{i-1}/2`` and points are inserted on the segment
  ``p_i q_i`` so that consecutive points are at most ``D_i`` apart (the paper's "*"); if
  ``|q_i - p_i| < D_{i-1}/2`` then ``D_i = 2 D_{i-1}``; otherwise ``D_i = D_{i-1}``. stratopt adds a
  floor ``D_min`` (default ``D_1/8``): read literally, the rule halves D at every described segment
  longer than D and never doubles it back on paths whose points are farther apart than D, so D
  would shrink to 0 (seen here: 8000 inserted points on a 12-point path).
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

MIN_DISTANCE_FRACTION = 8.0
"""Default floor of the step-length rule: ``D_min = D_1 / MIN_DISTANCE_FRACTION``."""


@dataclass(frozen=True)
class StepRule:
    """Options of the multi-point segmenter."""

    step_rule: bool = False
    initial_distance: float | None = None
    min_distance: float | None = None
    distance_correction: bool = True
    bisection: bool = True
    max_insertions: int = 64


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
    D = rule.initial_distance if rule.step_rule else None
    D_min = rule.min_distance or (D / MIN_DISTANCE_FRACTION if D else None)
    points: list[PathPoint] = []
    segments: list[Segment] = []
    insertions = 0
    failures: list[str] = []
    for i, (goal, t) in enumerate(targets):
        goal = np.asarray(goal, dtype=float)
        start = x if rule.distance_correction else planned_from
        dist = _distance(goal, start)
        subgoals: list[tuple[np.ndarray, str]] = []
        if D is not None and D > 0:
            if dist > D:
                D = max(D / 2, D_min)
                pieces = max(1, math.ceil(dist / D))
                for k in range(1, pieces):
                    subgoals.append((start + (goal - start) * k / pieces, "inserted"))
            elif dist < D / 2:
                D = 2 * D
        subgoals.append((goal, "described"))
        queue = list(subgoals)
        while queue:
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
