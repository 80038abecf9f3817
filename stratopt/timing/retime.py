"""Retiming a plan under actuator limits: time-optimal, a desired duration, or the plan's own timing.

Each segment's geometric path is a straight line in input-integral space (``u(t) = u_hat
sigma'(t)``, see :mod:`stratopt.timing.geometry`), and every segment starts and ends at rest
(``sigma' = 0``):

* at a stratum switch a contact is made or broken, which happens at rest;
* inside one stratum, consecutive segments run different input directions ``u_hat``, so the
  input ``u = u_hat sigma'`` would jump at the corner unless ``sigma' = 0`` there; a jump needs
  infinite input acceleration, which any acceleration limit forbids.

So the segments are timed independently, each rest to rest, and the time-optimal total is the sum
of the per-segment minima. (Consecutive segments with the same stratum and the same direction
could be merged into one line and run without stopping; plans rarely contain them and this module
does not merge.)

Modes
-----
``time_optimal``
    Per segment, the fastest rest-to-rest profile: the exact closed form (bang-bang or
    trapezoid) by default, since every segment's bounds are constant along it; TOPPRA (with the
    closed form as its fallback) when asked for with ``backend=ToppraBackend()``.
``duration``
    A desired total ``D`` (or per-waypoint durations): exact time stretching of the time-optimal
    profile by one common factor ``k = D / T_min >= 1`` (``t -> k t`` scales path velocities by
    ``1/k`` and accelerations by ``1/k^2``, so the limits still hold and the path is unchanged).
    ``D < T_min`` raises :class:`InfeasibleDurationError` stating ``T_min``; there is no silent
    fallback to the fastest profile.
``prescribed``
    The plan's own timing (constant ``|u|`` on each segment, the paper's time scaling), checked
    against the limits. Its speed jumps from 0 to ``|u|`` and back at every segment end, so its
    input acceleration is unbounded (a Dirac at each corner): every declared acceleration limit on
    an input that moves is reported violated with an infinite relative violation. Velocity limits
    are checked exactly (``c_k |u| / vmax_k``). Use ``time_optimal`` or ``duration`` to meet
    acceleration limits.

Rest segments (``u = 0``) and zero-length segments (``T = 0``) have nothing to time: they take no
time in the ``time_optimal`` and ``duration`` modes (a dwell is not needed by any limit; the path is
the same) and keep their planned duration in ``prescribed`` mode.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from stratopt.io import finite_or_none
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.backends import ClosedFormBackend, RetimingBackend
from stratopt.timing.errors import InfeasibleDurationError, TimingError, UnboundedSegmentError
from stratopt.timing.geometry import LineProblem, LineProblems, line_problems
from stratopt.timing.lazy import BuiltOnRead
from stratopt.timing.limits import Limits
from stratopt.timing.profiles import (
    SHAPE_CRUISE,
    SHAPE_REST,
    SHAPE_TRAPEZOID,
    SHAPE_TRIANGLE,
    SHAPES,
    PathProfile,
    ProfileTable,
    minimum_times,
    profile_shapes,
)
from stratopt.timing.trajectory import TimedTrajectory, sample_trajectory

Mode = Literal["time_optimal", "duration", "prescribed"]
MODES: tuple[str, ...] = ("time_optimal", "duration", "prescribed")
STATUS_SUCCESS = "success"
STATUS_VIOLATES = "violates_limits"
DURATION_RTOL = 1e-12
"""A desired duration this close (relatively) below the minimum counts as the minimum."""
LIMIT_RTOL = 1e-9
"""Relative excess over a limit that counts as a violation in the reported status."""
BACKEND_PRESCRIBED = "plan (prescribed)"


@dataclass(frozen=True)
class SegmentTiming:
    """One row of the timing table.

    Attributes
    ----------
    index, stratum, label : the segment
    length : float
        Arc ``L = |u| T`` of the plan.
    planned_duration, duration : float
        Duration in the plan and after retiming.
    minimum_duration : float or None
        Closed-form time-optimal duration ``T*`` (None when no limit bounds the segment).
    shape : str
        ``triangle`` (acceleration limit only active), ``trapezoid`` (acceleration, then velocity
        limit), ``cruise`` (constant speed), ``rest``.
    active_limits : tuple of str
        The limits the profile reaches (``"velocity u1"``, ``"acceleration u1"``); empty when the
        profile is stretched below them; in prescribed mode, those reached or exceeded.
    stretch : float
        ``duration / minimum_duration`` (1 for time-optimal).
    backend : str
        Who produced the profile (``toppra``, ``closed_form (fallback: ...)``, ...).
    """

    index: int
    stratum: str
    label: str
    length: float
    planned_duration: float
    duration: float
    minimum_duration: float | None
    shape: str
    active_limits: tuple[str, ...]
    stretch: float
    backend: str


class TimingRows(BuiltOnRead[SegmentTiming]):
    """The timing table of a plan as columns; indexing gives a segment's :class:`SegmentTiming`.

    ``minimum_durations`` holds NaN where :attr:`SegmentTiming.minimum_duration` is None.
    """

    def __init__(
        self,
        problems: LineProblems,
        durations: np.ndarray,
        minimum_durations: np.ndarray,
        shapes: Sequence[str],
        active_limits: Sequence[tuple[str, ...]],
        stretch: np.ndarray,
        backends: Sequence[str],
    ) -> None:
        self.problems = problems
        self.durations = durations
        self.minimum_durations = minimum_durations
        self.shapes = list(shapes)
        self.active_limits = list(active_limits)
        self.stretch = stretch
        self.backends = list(backends)
        super().__init__(len(problems))

    def _build(self, i: int) -> SegmentTiming:
        seg = self.problems.segments[i]
        minimum = float(self.minimum_durations[i])
        return SegmentTiming(
            i,
            seg.stratum,
            seg.label,
            float(self.problems.lengths[i]),
            seg.duration,
            float(self.durations[i]),
            None if math.isnan(minimum) else minimum,
            self.shapes[i],
            self.active_limits[i],
            float(self.stretch[i]),
            self.backends[i],
        )

    def entries(self) -> list[dict]:
        """Per segment ``index, duration, minimum_duration, shape, active_limits, backend``
        (the ``segments`` of :meth:`RetimingResult.summary`)."""
        minima = [None if math.isnan(v) else v for v in self.minimum_durations.tolist()]
        return [
            {
                "index": i,
                "duration": d,
                "minimum_duration": t,
                "shape": shape,
                "active_limits": list(active),
                "backend": backend,
            }
            for i, (d, t, shape, active, backend) in enumerate(
                zip(
                    self.durations.tolist(),
                    minima,
                    self.shapes,
                    self.active_limits,
                    self.backends,
                    strict=True,
                )
            )
        ]


@dataclass
class RetimingResult:
    """Result of :func:`retime` (``status`` and ``message`` in the manner of ``solve_ivp``).

    Attributes
    ----------
    status : {"success", "violates_limits"}
    message : str
    mode : str
    problems : LineProblems
        Per segment (a sequence of :class:`LineProblem`): arc length, direction and the limits
        acting on it.
    profiles : ProfileTable
        Per segment (a sequence of :class:`PathProfile`): the time law ``sigma(t)`` on
        ``[0, duration]``.
    rows : TimingRows
        Per segment (a sequence of :class:`SegmentTiming`): the timing table.
    utilisation : dict
        ``max_t |q| / bound`` per declared limit (``"velocity u1"``), from the profiles.
    violations : dict
        ``max(0, utilisation - 1)`` per limit (``inf`` for an acceleration limit in prescribed mode).
    minimum_duration : float or None
        Time-optimal total (None when a moving segment is unbounded, in prescribed mode).
    """

    status: str
    message: str
    mode: str
    problems: LineProblems
    profiles: ProfileTable
    rows: TimingRows
    utilisation: dict[str, float]
    violations: dict[str, float]
    minimum_duration: float | None
    limits: Limits
    backend: str
    system: StratifiedSystem = field(repr=False)
    x0: np.ndarray | None = None

    @property
    def success(self) -> bool:
        return self.status == STATUS_SUCCESS

    @property
    def segments(self) -> list[Segment]:
        return list(self.problems.segments)

    @property
    def segments_profiles(self) -> list[tuple[Segment, np.ndarray, PathProfile]]:
        """``(segment, u_hat, profile)``: the physical input is ``u_hat * sigma'(t)``."""
        return [
            (p.segment, p.direction, f) for p, f in zip(self.problems, self.profiles, strict=True)
        ]

    @property
    def durations(self) -> np.ndarray:
        return self.profiles.durations

    @property
    def total_duration(self) -> float:
        return float(np.sum(self.durations))

    @property
    def planned_duration(self) -> float:
        return float(sum(s.duration for s in self.problems.segments))

    @property
    def boundary_times(self) -> np.ndarray:
        """Times of the segment boundaries, ``(S+1,)``."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def backend_used(self) -> list[str]:
        return list(self.rows.backends)

    @property
    def fallbacks(self) -> list[int]:
        """Indices of the segments whose TOPPRA solve fell back to another back end."""
        return [i for i, name in enumerate(self.rows.backends) if "fallback" in name]

    def sample(
        self,
        dt: float | None = None,
        n_per_segment: int | None = None,
        *,
        states: bool = True,
        x0: Sequence[float] | None = None,
        simulation: HybridSimulation | None = None,
    ) -> TimedTrajectory:
        """Time-stamped samples (every profile breakpoint included) of inputs, input derivatives
        and, when ``states`` (needs ``x0`` here or in :func:`retime`), states.

        The states of a segment are integrated under the retimed inputs, unless ``simulation``
        is given: the independent re-simulation (:class:`~stratopt.simulate.HybridSimulator`,
        with its dense output) of the same segments from the same start. Since a segment's path
        depends only on the arc ``sigma``, its retimed states are then the re-simulated ones at
        plan time ``sigma(t) / |u|`` (the plan runs the arc at the constant speed ``|u|``): every
        plan integrated once, not once more per timing.

        Raises
        ------
        TimingError
            ``states`` without a start state; a ``simulation`` of another plan (its segment
            count or start differ) or without dense output.
        """
        start = x0 if x0 is not None else self.x0
        if states and start is None:
            raise TimingError("sample(states=True) needs the start state x0 (here or in retime)")
        paths = None
        if states and simulation is not None:
            paths = self._paths(simulation, np.asarray(start, dtype=float))
        return sample_trajectory(
            self.system,
            [p.segment.stratum for p in self.problems],
            [p.direction for p in self.problems],
            self.profiles,
            dt=dt,
            n_per_segment=n_per_segment,
            x0=start if states else None,
            paths=paths,
        )

    def _paths(self, simulation: HybridSimulation, start: np.ndarray) -> list:
        """Per segment, ``sigma -> x(sigma / |u|)`` from ``simulation``'s dense output."""
        n = len(self.problems)
        if len(simulation.flows) != n or not np.array_equal(simulation.boundary_states[0], start):
            raise TimingError(
                f"sample: the simulation ({len(simulation.flows)} segments with dense output, "
                f"start {simulation.boundary_states[0].tolist()}) is not of this plan ({n} "
                f"segments, start {start.tolist()})"
            )
        return [
            (lambda sigma, i=p.index, speed=p.planned_speed: simulation.states_at(i, sigma / speed))
            if p.moving
            else None
            for p in self.problems
        ]

    def executed_segments(self) -> list[Segment]:
        """The retimed motion as ramp segments, one per profile piece.

        On piece ``k`` of segment ``i`` the input is ``u_hat_i sigma'(t)`` with
        ``sigma'(t) = v_k + a_k (t - t_k)`` linear in time (:class:`PathProfile`), so the piece
        is exactly the ramp from ``u_hat_i v_k`` to ``u_hat_i (v_k + a_k dt_k)``; a segment at
        rest for a time is one constant zero segment, one passed in zero time is left out. These
        are what a robot executes: what ``PlanResult.sample`` and ``solve --rate`` sample.
        """
        out: list[Segment] = []
        for p, prof in zip(self.problems, self.profiles, strict=True):
            seg = p.segment
            direction = np.asarray(p.direction, dtype=float)
            if prof.accel.size == 0:
                continue
            for k in range(prof.accel.size):
                dt = float(prof.times[k + 1] - prof.times[k])
                if dt <= 0:
                    continue
                v0 = float(prof.speed0[k])
                v1 = v0 + float(prof.accel[k]) * dt
                out.append(
                    Segment(
                        seg.stratum,
                        dt,
                        tuple(float(c) for c in direction * v0),
                        seg.label,
                        tuple(float(c) for c in direction * v1),
                    )
                )
        return out

    def table_markdown(self, max_rows: int | None = None) -> str:
        """The timing table (per segment: duration, active limit, back end) as Markdown."""
        lines = [
            "| # | stratum | label | arc | planned [s] | retimed [s] | shape | active limit | backend |",
            "|---:|---|---|---:|---:|---:|---|---|---|",
        ]
        rows = self.rows if max_rows is None else self.rows[:max_rows]
        for r in rows:
            lines.append(
                f"| {r.index} | {r.stratum} | {r.label} | {r.length:.4g} | "
                f"{r.planned_duration:.4g} | {r.duration:.4g} | {r.shape} | "
                f"{', '.join(r.active_limits) or '-'} | {r.backend} |"
            )
        if max_rows is not None and len(self.rows) > max_rows:
            lines.append(f"| ... | {len(self.rows) - max_rows} more segments | | | | | | | |")
        return "\n".join(lines)

    def summary(self) -> dict:
        """JSON-ready summary (for plan.json ``info`` or a timing.json): every number finite,
        an unbounded utilisation or violation (``inf``) given as None."""
        return {
            "mode": self.mode,
            "status": self.status,
            "message": self.message,
            "backend": self.backend,
            "total_duration": self.total_duration,
            "minimum_duration": self.minimum_duration,
            "planned_duration": self.planned_duration,
            "limits": finite_or_none(self.limits.to_dict()),
            "utilisation": finite_or_none(self.utilisation),
            "violations": finite_or_none(self.violations),
            "fallbacks": self.fallbacks,
            "segments": self.rows.entries(),
        }


def _unbounded(problem: LineProblem, system: StratifiedSystem) -> UnboundedSegmentError:
    moving = [n for n, c in zip(system.input_names, problem.direction, strict=True) if c != 0]
    return UnboundedSegmentError(
        f"{problem.name}: no declared limit bounds this segment (it moves "
        f"{', '.join(moving)}), so its fastest timing would take no time; declare a velocity or "
        f"acceleration limit on {' or '.join(moving)}"
    )


def _active(problems: LineProblems, shapes: np.ndarray, factors: np.ndarray) -> list[tuple]:
    """Per segment, the limits its time-optimal profile reaches: the acceleration limit on a
    triangle, both on a trapezoid, the velocity limit on a cruise; none when stretched."""
    labels = problems.labels
    out: list[tuple[str, ...]] = []
    for shape, v, a, k in zip(
        shapes.tolist(),
        problems.velocity_column.tolist(),
        problems.acceleration_column.tolist(),
        factors.tolist(),
        strict=True,
    ):
        if k != 1.0:
            out.append(())
        elif SHAPES[shape] == SHAPE_TRIANGLE and a >= 0:
            out.append((labels[a],))
        elif SHAPES[shape] == SHAPE_TRAPEZOID and a >= 0 and v >= 0:
            out.append((labels[a], labels[v]))
        elif SHAPES[shape] == SHAPE_CRUISE and v >= 0:
            out.append((labels[v],))
        else:
            out.append(())
    return out


def _utilisation(
    problems: LineProblems, profiles: ProfileTable, limits: Limits
) -> dict[str, float]:
    """``max |q| / bound`` per declared limit from the profiles' peak speed and acceleration.

    On segment i, limit k with coefficient ``c_ik > 0`` reaches ``c_ik max|sigma'| / bound_k``
    (velocity kinds) or ``c_ik max|sigma''| / bound_k`` (acceleration kinds; ``inf`` when the
    speed jumps, a Dirac in the acceleration).
    """
    out: dict[str, float] = {}
    for kind in ("velocity", "acceleration", "state_velocity", "state_acceleration"):
        for name in getattr(limits, kind):
            out[f"{kind} {name}"] = 0.0
    if not problems.labels or len(problems) == 0:
        return out
    peak_speed, peak_accel, jumps = profiles.peaks()
    c = problems.coefficients
    velocity = problems.velocity_columns
    peak = np.where(velocity[None, :], peak_speed[:, None], peak_accel[:, None])
    with np.errstate(invalid="ignore"):
        values = c * peak / problems.limit_values[None, :]
    values = np.where(~velocity[None, :] & jumps[:, None], np.inf, values)
    values = np.where(c > 0.0, values, 0.0)
    for label, top in zip(problems.labels, np.max(values, axis=0).tolist(), strict=True):
        out[label] = max(out[label], top)
    return out


def _groups(
    n: int, waypoint_durations: Sequence[tuple[int, float]]
) -> list[tuple[int, int, float, int]]:
    """``(start, end, duration, waypoint)`` for ``segments[start:end]`` of each waypoint."""
    out = []
    start = 0
    for k, item in enumerate(waypoint_durations):
        try:
            end, dur = int(item[0]), float(item[1])
        except (TypeError, ValueError, IndexError) as exc:
            raise TimingError(
                f"waypoint_durations[{k}] = {item!r}: expected (segment_end, duration)"
            ) from exc
        if not (start <= end <= n):
            raise TimingError(
                f"waypoint_durations[{k}]: segment_end {end} must lie in [{start}, {n}] (after "
                f"the previous waypoint, within the plan's {n} segments)"
            )
        out.append((start, end, dur, k))
        start = end
    return out


def _check_duration(value: float, what: str) -> float:
    if not (math.isfinite(value) and value >= 0):
        raise TimingError(f"{what} = {value!r}: expected a finite duration >= 0 s")
    return value


def retime(
    segments: Sequence[Segment],
    system: StratifiedSystem,
    limits: Limits,
    mode: Mode = "time_optimal",
    *,
    duration: float | None = None,
    waypoint_durations: Sequence[tuple[int, float]] | None = None,
    backend: RetimingBackend | None = None,
    x0: Sequence[float] | None = None,
    simulation: HybridSimulation | None = None,
) -> RetimingResult:
    """Retime a plan's segments under ``limits`` (module docstring for the modes and the math).

    Parameters
    ----------
    segments : sequence of Segment
        The plan, constant inputs per segment.
    system : StratifiedSystem
    limits : Limits
    mode : {"time_optimal", "duration", "prescribed"}
    duration : float, optional
        ``duration`` mode: the desired total in seconds.
    waypoint_durations : sequence of (segment_end, duration), optional
        ``duration`` mode: the segments ``segments[previous_end:segment_end]`` (the plan's
        ``waypoints[k].segment_end``) take ``duration`` seconds, each group stretched by its own
        factor; segments after the last group stay time-optimal.
    backend : RetimingBackend, optional
        Default :class:`ClosedFormBackend`: every segment's :class:`LineProblem` has constant
        bounds ``V`` and ``A`` along it, for which the bang-bang / trapezoid profile is the exact
        minimum (TOPPRA's grid solution of the same problem is within its discretisation,
        ``1e-7`` to ``3e-5`` relative, above it on the committed plans; ``tests/test_timing*``
        compare the two). :class:`ToppraBackend` solves the same problem numerically.
    x0 : sequence of float, optional
        Start state: needed for state limits whose rate depends on the state, and kept for
        :meth:`RetimingResult.sample`.
    simulation : HybridSimulation, optional
        The plan's own independent re-simulation of these segments from ``x0`` (dense output):
        the states such limits are sampled at come from it instead of a new re-simulation
        (:func:`~stratopt.timing.geometry.line_problems`; the same values).

    Returns
    -------
    RetimingResult

    Raises
    ------
    InfeasibleDurationError
        A desired (total or waypoint) duration below the minimum; the message states the minimum.
    UnboundedSegmentError
        ``time_optimal`` / ``duration``: a moving segment that no limit bounds.
    LimitsError, TimingError
        Unknown names, malformed arguments.
    """
    if mode not in MODES:
        raise TimingError(f"timing mode {mode!r}: expected one of {', '.join(MODES)}")
    ramps = [i for i, s in enumerate(segments) if s.is_ramp]
    if ramps:
        raise TimingError(
            f"segment {ramps[0]} is a ramp: the plan is already a timed motion (the minimum-time "
            "motion, or an executed retiming); retiming runs on a plan of constant-input segments"
        )
    if mode != "duration" and (duration is not None or waypoint_durations is not None):
        raise TimingError(f"mode {mode!r} takes no duration; use mode 'duration'")
    if mode == "duration" and (duration is None) == (waypoint_durations is None):
        raise TimingError("mode 'duration' needs exactly one of duration= or waypoint_durations=")
    backend = backend or ClosedFormBackend()
    problems = line_problems(segments, system, limits, x0, simulation)
    n = len(problems)
    moving = problems.moving
    unbounded = moving & ~problems.bounded
    t_star = minimum_times(problems.lengths, problems.vmax, problems.amax)
    t_star = np.where(unbounded, np.nan, t_star)
    minimum_total = None if unbounded.any() else float(sum(t_star.tolist()))

    if mode == "prescribed":
        profiles = ProfileTable.from_profiles(
            [
                PathProfile(
                    np.array([0.0, seg.duration]),
                    np.zeros(1),
                    np.array([speed]),
                    np.zeros(1),
                )
                if m
                else PathProfile.rest(seg.duration)
                for seg, speed, m in zip(
                    problems.segments, problems.speeds.tolist(), moving.tolist(), strict=True
                )
            ]
        )
        util = _utilisation(problems, profiles, limits)
        reached = (~problems.velocity_columns[None, :]) | (
            problems.coefficients * problems.speeds[:, None]
            >= problems.limit_values[None, :] * (1 - LIMIT_RTOL)
        )
        reached &= problems.coefficients > 0.0
        labels = problems.labels
        durations = profiles.durations
        with np.errstate(divide="ignore", invalid="ignore"):
            stretch = np.where(t_star > 0, durations / t_star, 1.0)
        rows = TimingRows(
            problems,
            durations,
            t_star,
            [SHAPE_CRUISE if m else SHAPE_REST for m in moving.tolist()],
            [tuple(labels[k] for k in np.flatnonzero(row)) for row in reached],
            stretch,
            [BACKEND_PRESCRIBED] * n,
        )
        return _finish(
            mode, problems, profiles, rows, util, minimum_total, limits, "plan", system, x0
        )

    if unbounded.any():
        raise _unbounded(problems[int(np.flatnonzero(unbounded)[0])], system)
    base, names = backend.time_optimal_all(problems)
    base_durations = base.durations
    minimum_total = float(sum(base_durations.tolist()))
    factors = np.ones(n)
    if mode == "duration":
        if duration is not None:
            groups = [(0, n, _check_duration(float(duration), "duration"), -1)]
        else:
            groups = _groups(n, waypoint_durations or ())
        for start, end, wanted, k in groups:
            if k >= 0:
                _check_duration(wanted, f"waypoint_durations[{k}]")
            t_min = float(sum(base_durations[start:end].tolist()))
            where = "the plan" if k < 0 else f"waypoint {k} (segments {start}..{end - 1})"
            if wanted < t_min * (1.0 - DURATION_RTOL):
                raise InfeasibleDurationError(
                    f"desired duration {wanted:.9g} s for {where} is shorter than the minimum "
                    f"feasible duration {t_min:.9g} s under the limits (time-optimal retiming); "
                    f"ask for at least {t_min:.9g} s",
                    wanted,
                    t_min,
                )
            if t_min == 0.0:
                if wanted > 0.0:
                    raise TimingError(
                        f"{where}: nothing moves, so there is no motion to stretch to "
                        f"{wanted:.9g} s"
                    )
                continue
            factors[start:end] = max(1.0, wanted / t_min)
    profiles = base.stretched(factors)
    util = _utilisation(problems, profiles, limits)
    shapes = profile_shapes(problems.lengths, problems.vmax, problems.amax)
    rows = TimingRows(
        problems,
        profiles.durations,
        t_star,
        [SHAPES[c] for c in shapes.tolist()],
        _active(problems, shapes, factors),
        factors,
        names,
    )
    return _finish(
        mode, problems, profiles, rows, util, minimum_total, limits, backend.describe(), system, x0
    )


def _finish(
    mode: str,
    problems: LineProblems,
    profiles: ProfileTable,
    rows: TimingRows,
    util: dict[str, float],
    minimum_total: float | None,
    limits: Limits,
    backend: str,
    system: StratifiedSystem,
    x0: Sequence[float] | None,
) -> RetimingResult:
    violations = {k: max(0.0, v - 1.0) for k, v in util.items()}
    bad = {k: v for k, v in violations.items() if v > LIMIT_RTOL}
    total = float(sum(profiles.durations.tolist()))
    planned = float(sum(s.duration for s in problems.segments))
    moving = int(np.count_nonzero(problems.moving))
    head = (
        f"{mode} timing of {len(problems)} segments ({moving} moving, "
        f"{len(problems) - moving} rest or zero-length): {total:.6g} s (plan {planned:.6g} s"
    )
    if minimum_total is not None:
        head += f", time-optimal {minimum_total:.6g} s"
    head += ")"
    fallbacks = [i for i, name in enumerate(rows.backends) if "fallback" in name]
    if fallbacks:
        shown = ", ".join(map(str, fallbacks[:10])) + (" ..." if len(fallbacks) > 10 else "")
        head += f"; {len(fallbacks)} segment(s) fell back to the closed form: {shown}"
    if bad:
        parts = [
            f"{k} {'unbounded (velocity jumps at the segment ends)' if math.isinf(v) else f'exceeded by {100 * v:.3g} %'}"
            for k, v in sorted(bad.items())
        ]
        message = f"{head}; violates limits: {'; '.join(parts)}"
        if mode == "prescribed" and any(math.isinf(v) for v in bad.values()):
            message += (
                "; the plan's constant-speed timing jumps in velocity at every segment end, so "
                "acceleration limits need mode time_optimal or duration"
            )
        status = STATUS_VIOLATES
    else:
        message = f"{head}; every limit holds"
        status = STATUS_SUCCESS
    return RetimingResult(
        status,
        message,
        mode,
        problems,
        profiles,
        rows,
        util,
        violations,
        minimum_total,
        limits,
        backend,
        system,
        None if x0 is None else np.asarray(x0, dtype=float),
    )
