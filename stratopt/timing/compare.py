"""Time-optimal retiming against uniform scaling of the plan's own timing.

Two uniform scalings, both multiplying every planned duration by one common factor ``k`` (the
plan's relative timing is kept; ``|u|`` is divided by ``k``):

* ``uniform_velocity``: the smallest ``k`` with which every *velocity* limit holds on the plan's
  constant-speed segments, ``k_v = max over segments and velocity limits of c_b |u| / vmax_b``
  (``c_b`` the limit's coefficient, :mod:`stratopt.timing.geometry`). Its speed still jumps at every
  segment end, so it meets no acceleration limit; it is the paper's time scaling made to respect
  the velocity limits.
* ``uniform_feasible``: the smallest ``k`` with which every segment can be run rest to rest within
  its scaled duration under *all* limits, ``k_f = max_i T*_i / T_i`` over moving segments
  (``T*_i`` the closed-form minimum, :func:`stratopt.timing.profiles.minimum_time`); each segment is
  then its time-optimal profile stretched to ``k_f T_i``. This is the fair comparison: the same
  limits, the plan's relative timing.

The time-optimal total ``sum_i T*_i`` is never above ``k_f sum_i T_i``, and rest segments (``u = 0``)
count in the uniform totals (they scale with the plan's clock) but not in the time-optimal one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

from stratopt.plan import Segment
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.backends import RetimingBackend
from stratopt.timing.limits import Limits
from stratopt.timing.retime import RetimingResult, retime


@dataclass(frozen=True)
class ScalingComparison:
    """Totals in seconds; ``factor_*`` are the common duration factors ``k`` (module docstring);
    ``factor_feasible_segment`` is the segment that sets ``k_f`` (short segments dominate: their
    planned time ``T = L / |u|`` is linear in ``L`` but ``T* = 2 sqrt(L / A)`` is not)."""

    segments: int
    moving_segments: int
    planned: float
    time_optimal: float
    uniform_velocity: float | None
    factor_velocity: float | None
    uniform_feasible: float
    factor_feasible: float
    factor_feasible_segment: int | None
    retiming_seconds: float
    fallbacks: int

    @property
    def speedup(self) -> float:
        """``uniform_feasible / time_optimal``."""
        return self.uniform_feasible / self.time_optimal if self.time_optimal > 0 else math.nan

    def table_markdown(self, planned_label: str, velocity_note: str = "") -> list[str]:
        """The report's table of total durations: planned, time-optimal, the two uniform scalings.

        ``planned_label`` names the planner's own timing; ``velocity_note`` qualifies the
        velocity-only scaling (for example that accelerations are unbounded at its corners).
        """
        uniform_v = "n/a" if self.uniform_velocity is None else f"{self.uniform_velocity:.6g}"
        note = f" ({velocity_note})" if velocity_note else ""
        return [
            "| timing | total duration s |",
            "|---|---|",
            f"| {planned_label} | {self.planned:.6g} |",
            f"| time-optimal retiming (rest at every segment end) | {self.time_optimal:.6g} |",
            f"| uniform scaling meeting the velocity limits{note} | {uniform_v} |",
            f"| uniform scaling meeting every limit, rest to rest | {self.uniform_feasible:.6g} |",
        ]


def compare_uniform_scaling(
    segments: Sequence[Segment],
    system: StratifiedSystem,
    limits: Limits,
    *,
    backend: RetimingBackend | None = None,
    x0: Sequence[float] | None = None,
    time_optimal: RetimingResult | None = None,
) -> ScalingComparison:
    """Totals of time-optimal retiming and of the two uniform scalings (module docstring).

    ``time_optimal``: a time-optimal retiming of these same ``segments`` under these ``limits``
    that the caller already has (a run with ``timing.mode: time_optimal``); it is used instead of
    computing it again (``retiming_seconds`` is then NaN: this call did not time it).
    """
    if time_optimal is not None:
        if time_optimal.mode != "time_optimal" or len(time_optimal.problems) != len(segments):
            raise ValueError(
                "compare_uniform_scaling: time_optimal must be a time-optimal retiming of the "
                f"same {len(segments)} segments (got mode {time_optimal.mode!r}, "
                f"{len(time_optimal.problems)} segments)"
            )
        result, elapsed = time_optimal, math.nan
    else:
        t0 = time.perf_counter()
        result = retime(segments, system, limits, "time_optimal", backend=backend, x0=x0)
        elapsed = time.perf_counter() - t0
    moving = [p for p in result.problems if p.moving]
    velocity_ratios = [
        b.coefficient * p.planned_speed / b.bound for p in moving for b in p.bounds if b.is_velocity
    ]
    k_v = max(velocity_ratios) if velocity_ratios else None
    ratios = [
        (r.minimum_duration / r.planned_duration, r.index) for r in result.rows if r.length > 0
    ]
    k_f, worst = max(ratios) if ratios else (0.0, None)
    planned = result.planned_duration
    return ScalingComparison(
        segments=len(result.problems),
        moving_segments=len(moving),
        planned=planned,
        time_optimal=result.total_duration,
        uniform_velocity=None if k_v is None else k_v * planned,
        factor_velocity=k_v,
        uniform_feasible=k_f * planned,
        factor_feasible=k_f,
        factor_feasible_segment=worst,
        retiming_seconds=elapsed,
        fallbacks=len(result.fallbacks),
    )


@dataclass(frozen=True)
class BackendAgreement:
    """Per-segment durations of two retiming back ends on the same plan (:func:`backend_agreement`).

    Attributes
    ----------
    segments, moving : int
        Segments of the plan, and those that move (``L > 0``).
    max_excess, min_excess : float
        ``max_i`` and ``min_i`` of ``T_other,i / T_reference,i - 1`` over the moving segments (0
        when none moves).
    fallbacks : int
        Segments the other back end did not solve itself (``"fallback"`` in its name).
    reference_seconds, other_seconds : float
        Wall time of each back end over the plan.
    """

    segments: int
    moving: int
    max_excess: float
    min_excess: float
    fallbacks: int
    reference_seconds: float
    other_seconds: float


def backend_agreement(
    segments: Sequence[Segment],
    system: StratifiedSystem,
    limits: Limits,
    reference: RetimingBackend,
    other: RetimingBackend,
    x0: Sequence[float] | None = None,
) -> BackendAgreement:
    """Time-optimal duration of every moving segment by ``reference`` and by ``other``.

    Both solve the same :class:`~stratopt.timing.geometry.LineProblem` per segment (distance
    ``L`` under ``sigma' <= V``, ``|sigma''| <= A``); the excess of ``other`` over ``reference``
    is ``T_other / T_reference - 1`` (for TOPPRA against the exact closed form, its grid's
    discretisation error: non-negative up to TOPPRA's repair tolerance).
    """
    from stratopt.timing.geometry import line_problems

    problems = [p for p in line_problems(segments, system, limits, x0) if p.moving and p.bounds]
    excess: list[float] = []
    fallbacks = 0
    seconds = [0.0, 0.0]
    for p in problems:
        t0 = time.perf_counter()
        ref = reference.time_optimal(p)
        t1 = time.perf_counter()
        res = other.time_optimal(p)
        t2 = time.perf_counter()
        seconds[0] += t1 - t0
        seconds[1] += t2 - t1
        fallbacks += "fallback" in res.backend
        excess.append(res.profile.duration / ref.profile.duration - 1.0)
    return BackendAgreement(
        len(segments),
        len(problems),
        max(excess, default=0.0),
        min(excess, default=0.0),
        fallbacks,
        seconds[0],
        seconds[1],
    )
