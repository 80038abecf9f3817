"""``stratopt compare``: the same seeded goals solved side by side by every method.

Variants, per goal (all in one process, all re-simulated with the independent DOP853 simulator):

``ls_paper``        one LS pass from the start (the paper's method without improvement);
``ls_step_rule``    the paper's improved method: step-length rule (``D_1``), distance correction,
                    one LS pass per sub-segment;
``ls_iterated``     stratopt's default: LS iterated from the reached point to the tolerance;
``refine_warm``     the best LS plan (``ls_iterated`` where it converged, else the step-rule plan)
                    refined by CasADi/IPOPT for ``compare.objective`` at its own total time, that
                    plan as initial guess;
``cold_zeros``, ``cold_linear``, ``cold_noise``
                    the same NLP (same stratum sequence, same segment structure, same objective)
                    from all-zero, straight-line-state and small-noise initial guesses. The wall
                    time of the warm and of every cold start counts the same things from the same
                    start, the goal: the LS planning of the plan that gives the NLP its structure
                    (and the warm start its guess), the NLP build (each start builds its own),
                    the guess, IPOPT and the re-simulation; their order rotates with the goal;
                    with ``compare.timing_repeats`` R > 1 each start runs R times per goal and
                    its wall time is its fastest run (:func:`_timed_starts`);
``reference``       the dense multistart reference optimum: the same stratum sequence (the visits
                    of the warm-start plan) and total time on a fine mesh of
                    ``reference_intervals`` piecewise-constant intervals spread over the visits by
                    duration, solved from the LS plan and the refined plan sampled on that mesh
                    and from ``reference_starts`` seeded noise starts; the best exact solution
                    (re-simulated by DOP853) is kept. Each variant's *optimality gap* is
                    ``objective / reference - 1``;
``ls_toppra``, ``refine_time``
                    (problems with limits, ``time_objective``) the TOPPRA time-optimal retiming of
                    the LS plan, and of the plan refined for objective ``time`` (one interval per
                    segment), both retimed by :func:`stratopt.timing.retime`;
``motion``, ``motion_reference``
                    (problems with limits, ``time_objective``) the minimum-time motion of the LS
                    plan (:func:`stratopt.motion.solve_motion` at its default options: the tool's
                    time objective, at rest only at the two ends and where an input stops acting)
                    and the dense collocation reference of the same motion problem
                    (:func:`stratopt.motion.reference.solve_reference`, warm started from the
                    motion, cold and in IPOPT's warm-start mode, and from the plan); both hold
                    the comparison's constraints; ``motion``'s gap is ``motion /
                    motion_reference - 1`` (:func:`_motion_rows`);
``peer``            a third-party planner (python-control) where the problem fits one.

The stratum sequence of the cold starts is the warm start's: choosing it (the gait) is what the
symbolic planner contributes and what the peers lack. ``compare.state_bounds`` (``|x_i| <= b_i``
at every shooting node, :func:`state_bound_constraints`) holds in every NLP of the comparison.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stratopt.config.schema import ConstraintsOptions
from stratopt.errors import ModelError
from stratopt.plan import PlanWaypoint, Segment
from stratopt.planning.segmenter import StepRule, follow_path
from stratopt.refine import (
    PathConstraint,
    RefinementOptions,
    RefineResult,
    clear_cache,
    effort,
    refine,
)
from stratopt.refine.constraints import Bound, ConstraintSet
from stratopt.simulate import HybridSimulator
from stratopt.stopping import check_stop
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing import Limits, retime

SUCCESS_ERROR = 1e-9
"""A variant succeeds on a goal when its re-simulated end point is this close."""
OBJECTIVE_SLACK = 1e-6
"""Relative slack when comparing the warm start's objective with the best cold start's."""
COLD_STARTS = ("zeros", "linear", "noise")
VARIANTS = (
    "ls_paper",
    "ls_step_rule",
    "ls_iterated",
    "refine_warm",
    "cold_zeros",
    "cold_linear",
    "cold_noise",
    "reference",
    "ls_toppra",
    "refine_time",
    "motion",
    "motion_reference",
    "peer",
)
SAME_TIME_RTOL = 1e-6
"""Plans whose total times agree to this (relatively) share the reference (and get a gap).

Compaction merges consecutive intervals of one direction, ``(u_a, T_a)`` and ``(c u_a, T_b)``,
into ``(u_a, T_a + c T_b)``: the same path, its time moved by ``(c - 1) T_b`` (measured up to
4.4e-8 of the total on the kinematic-car references). A driftless plan's effort at total time
``T (1 + eps)`` is that of its time scaling at ``T`` divided by ``1 + eps``, so a gap between
plans whose times differ by ``eps`` is off by about ``eps``: 1e-6 is far below the 2 % target,
and plans of really another time (the step-rule and one-pass LS plans) differ by far more."""
REFERENCE_ITERATIONS = 1000
"""IPOPT iterations of each start of ``motion_reference`` (a start that needs more has left the
shooting's basin; the other start still runs)."""
BOUND_SLACK = 1e-9
"""A motion's state excess over a comparison's state bound below this is not named."""
TIME_INTERVALS = 1
"""Intervals per segment of the time objective (each interval is run rest to rest: one per LS
segment keeps the stops of the LS plan)."""


@dataclass
class VariantResult:
    """One variant on one goal."""

    variant: str
    goal: int
    success: bool
    error: float
    iterations: int | None
    wall_time: float
    effort: float
    switches: int
    objective: float | None = None
    status: str = ""
    solve_time: float | None = None
    reported_success: bool | None = None
    total_time: float = float("nan")
    """Sum of the segment durations (for ``ls_toppra`` / ``refine_time``: the TOPPRA duration)."""
    segments: int = 0
    value: float = float("nan")
    """The comparison objective's value of the plan (effort, or time for the time rows)."""
    gap: float | None = None
    """``value / reference - 1`` (None without a reference)."""


@dataclass
class Comparison:
    """All results of a comparison run, with what is needed to write its report."""

    name: str
    goals: list[np.ndarray]
    results: list[VariantResult]
    objective: str
    peer: str
    intervals_per_segment: int
    notes: list[str] = field(default_factory=list)
    reference_intervals: int = 0
    timing_repeats: int = 1
    """Runs per goal of each warm and cold start; their wall time is the fastest run."""

    def of(self, variant: str) -> list[VariantResult]:
        return [r for r in self.results if r.variant == variant]


def _switches(segments: list[Segment]) -> int:
    return sum(
        1 for a, b in zip(segments[:-1], segments[1:], strict=False) if a.stratum != b.stratum
    )


def sample_goals(run, system: StratifiedSystem, bottom: str) -> list[np.ndarray]:
    """Seeded goals: the first waypoint plus uniform noise in the bottom stratum's tangent space."""
    opts = run.compare
    rng = np.random.default_rng(opts.seed)
    center = np.asarray(run.waypoints[0].state, dtype=float)
    basis = system.tangent_space(bottom, center)
    goals = []
    for _ in range(opts.goals):
        coeff = rng.uniform(-opts.radius, opts.radius, basis.shape[1])
        goals.append(center + basis @ coeff)
    return goals


def state_bound_constraints(
    system: StratifiedSystem, bounds: dict[str, float]
) -> tuple[PathConstraint, ...]:
    """``|x_i| <= b_i`` as two path constraints per state, ``b_i - x_i >= 0`` and ``b_i + x_i >=
    0``, at every shooting node (between nodes too when ``x_i'`` is an input, as the car's
    steering ``phi' = u2``: ``x_i`` is then linear on each interval): the rows of
    ``constraints: {state_bounds: {x_i: b_i}}`` (:meth:`ConstraintSet.path_constraints
    <stratopt.refine.constraints.ConstraintSet.path_constraints>`), of which
    ``compare.state_bounds`` is the symmetric shorthand.

    Raises
    ------
    ModelError
        A bound names no state of the system.
    """
    return symmetric_bounds(system, bounds).path_constraints(system)


def symmetric_bounds(system: StratifiedSystem, bounds: dict[str, float]) -> ConstraintSet:
    """``compare.state_bounds`` (``|x_i| <= b_i``) as a :class:`ConstraintSet` of state bounds.

    Raises
    ------
    ModelError
        A bound names no state of the system.
    """
    names = list(system.state_names)
    for name in bounds:
        if name not in names:
            raise ModelError(
                f"compare.state_bounds: {name!r} is not a state of {system.name} "
                f"(states: {', '.join(names)})"
            )
    return ConstraintSet(tuple(Bound(n, -float(b), float(b)) for n, b in bounds.items()))


def comparison_constraints(run, system: StratifiedSystem) -> ConstraintSet:
    """What every NLP of a comparison imposes: the run's ``constraints:`` with
    ``compare.state_bounds`` added (a bound there replaces the same state's in ``constraints:``)."""
    from stratopt.config.constraints import build_constraints

    own = build_constraints(getattr(run, "constraints", None) or ConstraintsOptions(), run.problem)
    return own.merged(symmetric_bounds(system, dict(run.compare.state_bounds)))


def sample_on_mesh(segments: list[Segment], intervals: int, min_per_visit: int) -> list[Segment]:
    """The plan on a fine mesh of its stratum visits (the reference's structured start).

    Consecutive segments of one stratum form a *visit* of duration ``D_v``; it gets ``M_v =
    max(min_per_visit, round(intervals * D_v / T))`` equal intervals, each with the plan's input
    at the interval's midpoint. Visits of zero duration keep one zero-length interval.
    """
    T = float(sum(s.duration for s in segments))
    visits: list[list[Segment]] = []
    for seg in segments:
        if visits and visits[-1][0].stratum == seg.stratum:
            visits[-1].append(seg)
        else:
            visits.append([seg])
    out: list[Segment] = []
    for visit in visits:
        D = float(sum(s.duration for s in visit))
        if D <= 0:
            out.append(Segment(visit[0].stratum, 0.0, visit[0].u, visit[0].label))
            continue
        M = max(min_per_visit, int(round(intervals * D / T)))
        ends = np.cumsum([s.duration for s in visit])
        for j in range(M):
            mid = (j + 0.5) * D / M
            k = min(int(np.searchsorted(ends, mid, side="right")), len(visit) - 1)
            out.append(Segment(visit[0].stratum, D / M, visit[k].u, visit[k].label))
    return out


def run_comparison(
    run,
    system: StratifiedSystem,
    progress: Callable[[int, int], None] | None = None,
) -> Comparison:
    """Solve every seeded goal with every variant (module docstring).

    A ``compare.peer`` whose model is not the problem's is refused before any work
    (:func:`stratopt.compare.peers.check_peer_model`, exit 2).
    """
    from stratopt.compare.peers import check_peer_model

    opts = run.compare
    check_peer_model(opts.peer, system, f"{run.path}: compare.peer")
    x0 = np.asarray(run.start, dtype=float)
    from stratopt.pipeline import build_planner, lift_clearance, problem_limits

    setup = build_planner(run, system)
    bottom, planner, executor = setup.bottom, setup.planner, setup.executor
    sim = HybridSimulator(system)
    tol = run.planner.tolerance
    # the run's refine: section gives the mesh and the physical requirements (a lift clearance,
    # as solve chooses it: without one, effort flattens every lift to micrometres above ground)
    constraints = comparison_constraints(run, system)
    ropts = RefinementOptions(
        intervals_per_segment=run.refine.intervals_per_segment,
        objective=opts.objective,
        regularisation=opts.regularisation,
        lift_clearance=lift_clearance(run, system, opts.objective),
        input_bound=run.refine.input_bound,
        input_bounds=constraints.input_limits(system.input_names) or None,
    )
    limits: Limits | None = problem_limits(run)
    topts = None
    if opts.time_objective and limits is not None:
        topts = RefinementOptions(
            intervals_per_segment=TIME_INTERVALS,
            objective="time",
            regularisation=opts.regularisation,
            lift_clearance=lift_clearance(run, system, "time"),
            limits=limits,
        )
    value_of = effort
    bounds = constraints.path_constraints(system)
    goals = sample_goals(run, system, bottom)
    results: list[VariantResult] = []
    notes: list[str] = []
    # the gap is defined for effort only: effort at one total time does not depend on the mesh,
    # the input changes of smooth do, and closeness measures the distance to the plan itself
    with_reference = opts.reference and opts.objective == "effort"
    if opts.reference and not with_reference:
        notes.append(
            f"No dense reference for objective {opts.objective}: its value depends on the mesh "
            "(smooth) or on the plan refined (closeness), so a gap would not be an optimality gap."
        )
    if bounds:
        notes.append(
            "State bounds in every NLP (warm and cold starts, reference, time rows), at every "
            "shooting node: "
            + ", ".join(
                [b.describe() for b in constraints.state_bounds]
                + [f"{p.name}: {p.text} >= {p.margin:g}" for p in constraints.path]
            )
            + "."
        )
    if opts.time_objective and limits is None:
        notes.append(
            "The problem declares no limits: the minimum-time rows (objective time) are left out."
        )

    def measure(variant, k, segments, wall, iterations, goal) -> VariantResult:
        end = sim.run(x0, segments, check=False, samples_per_segment=2).final
        err = float(np.linalg.norm(end - goal))
        return VariantResult(
            variant,
            k,
            err <= SUCCESS_ERROR,
            err,
            iterations,
            wall,
            effort(segments),
            _switches(segments),
            total_time=float(sum(s.duration for s in segments)),
            segments=len(segments),
            value=value_of(segments),
        )

    def one_pass(x_from, goal):
        return planner.solve(x_from, goal, executor, tol, 1)

    def replay(x, segments):
        for s in segments:
            x = executor.flows[s.stratum](x, np.array(s.u), s.duration)
        return x

    for k, goal in enumerate(goals):
        check_stop()
        t = time.perf_counter()
        res = planner.solve(x0, goal, executor, tol, 1)
        results.append(measure("ls_paper", k, res.segments or [], time.perf_counter() - t, 1, goal))

        t = time.perf_counter()
        rule = StepRule(
            step_rule=True,
            initial_distance=opts.initial_distance,
            distance_correction=True,
            bisection=False,
        )
        path = follow_path(x0, [(goal, None)], one_pass, replay, rule)
        rule_time = time.perf_counter() - t
        passes = sum(len(p.iteration_errors) - 1 for p in path.points)
        results.append(measure("ls_step_rule", k, path.segments, rule_time, passes, goal))

        t = time.perf_counter()
        res = planner.solve(x0, goal, executor, tol, run.planner.max_iterations)
        iter_time = time.perf_counter() - t
        iterated = measure("ls_iterated", k, res.segments, iter_time, len(res.steps), goal)
        results.append(iterated)

        # the warm start: the best LS plan available (iterated where it converged)
        if iterated.success and res.segments:
            base, ls_time = list(res.segments), iter_time
        else:
            base, ls_time = list(path.segments), rule_time
        waypoints = [PlanWaypoint(list(goal), None, "described", 0, len(base))]
        # the warm and the cold starts, each counted from the goal: the LS planning that gives
        # the NLP its structure (and the warm start its guess), then its own refine call with
        # its own NLP build (the cache is emptied before each), guess, IPOPT and re-simulation;
        # the order rotates from goal to goal so that no start always runs first
        solve = functools.partial(
            refine, base, system, x0, waypoints, ropts, seed=k, path_constraints=bounds
        )
        rows, fastest = _timed_starts(k, opts.timing_repeats, solve, notes)
        warm = rows["warm"]
        results.append(_refined("refine_warm", k, warm, ls_time, fastest["warm"]))
        for c in COLD_STARTS:
            results.append(_refined(f"cold_{c}", k, rows[c], ls_time, fastest[c]))
        if with_reference:
            starts = [base] + ([list(warm.segments)] if warm.success else [])
            results.append(_reference(k, starts, system, x0, goal, ropts, opts, bounds))
            clear_cache()
        if topts is not None:
            results += _time_rows(k, base, system, x0, goal, topts, limits, ls_time, bounds)
            clear_cache()
            results += _motion_rows(k, base, system, x0, goal, limits, ls_time, constraints)
        if opts.peer != "none":
            results.append(_peer(opts, k, x0, goal, system))
        if progress:
            progress(k + 1, len(goals))
    if with_reference:
        _gaps(results)
    cmp = Comparison(
        run.name, goals, results, opts.objective, opts.peer, run.refine.intervals_per_segment
    )
    cmp.notes = notes
    cmp.reference_intervals = opts.reference_intervals if with_reference else 0
    cmp.timing_repeats = opts.timing_repeats
    return cmp


def _start_order(k: int) -> list[str]:
    """The warm and cold starts of goal ``k``, rotated by ``k`` (none always runs first)."""
    starts = ["warm", *COLD_STARTS]
    shift = k % len(starts)
    return starts[shift:] + starts[:shift]


def _timed_starts(
    k: int, repeats: int, solve: Callable[..., RefineResult], notes: list[str]
) -> tuple[dict[str, RefineResult], dict[str, float]]:
    """The warm and cold starts of goal ``k``, each run ``repeats`` times; the first run's result
    of each start and its fastest wall time (``compare.timing_repeats``).

    Run ``r`` takes the starts in the order of :func:`_start_order` ``(k + r)``, every run with
    an empty solver cache (each builds its own NLP). The runs do the same deterministic work: a
    repeat whose IPOPT iterations or plan differ from the first run's is named in ``notes``.
    """
    rows: dict[str, RefineResult] = {}
    fastest: dict[str, float] = {}
    for r in range(repeats):
        for initial in _start_order(k + r):
            clear_cache()
            res = solve(initial=initial)
            if initial not in rows:
                rows[initial], fastest[initial] = res, res.wall_time
                continue
            fastest[initial] = min(fastest[initial], res.wall_time)
            first = rows[initial]
            if res.iterations != first.iterations or effort(res.segments) != effort(first.segments):
                notes.append(
                    f"Goal {k}, start {initial}: timing run {r + 1} differs from the first "
                    f"({res.iterations} vs {first.iterations} iterations); the first is reported."
                )
    clear_cache()
    return rows, fastest


def _reference(k, starts, system, x0, goal, ropts, opts, bounds=()) -> VariantResult:
    """Dense multistart reference on the visits of ``starts[0]`` (module docstring)."""
    t = time.perf_counter()
    mesh = [
        sample_on_mesh(s, opts.reference_intervals, opts.reference_min_per_visit) for s in starts
    ]
    # the reference is the multistart of its own starts only (no coarse pre-solve of the warm
    # ones: that is the refinement under test)
    dense = ropts.replace(intervals_per_segment=1, coarse_start=None)
    best = None
    iterations = 0
    guesses = [(m, "warm", 0) for m in mesh]
    guesses += [(mesh[0], "noise", 1000 * k + i) for i in range(opts.reference_starts)]
    for segments, initial, seed in guesses:
        check_stop()
        wps = [PlanWaypoint(list(goal), None, "described", 0, len(segments))]
        res = refine(
            segments, system, x0, wps, dense, initial=initial, seed=seed, path_constraints=bounds
        )
        iterations += res.iterations
        if not (res.success and res.residual_after <= SUCCESS_ERROR):
            continue
        if best is None or effort(res.segments) < effort(best.segments):
            best = res
    wall = time.perf_counter() - t
    if best is None:
        return VariantResult(
            "reference",
            k,
            False,
            float("inf"),
            iterations,
            wall,
            float("nan"),
            0,
            status="no start converged",
        )
    return VariantResult(
        "reference",
        k,
        True,
        float(best.residual_after),
        iterations,
        wall,
        effort(best.segments),
        _switches(best.segments),
        best.objective,
        f"best of {len(guesses)} starts ({best.initial})",
        best.solve_time,
        total_time=float(best.total_time),
        segments=len(best.segments),
        value=effort(best.segments),
    )


def _time_rows(k, base, system, x0, goal, topts, limits, ls_time, bounds=()) -> list[VariantResult]:
    """``ls_toppra`` and ``refine_time``: TOPPRA durations of the LS plan and the time-refined one."""
    t = time.perf_counter()
    before = retime(base, system, limits, "time_optimal", x0=x0).total_duration
    wall_before = time.perf_counter() - t
    end = HybridSimulator(system).run(x0, base, check=False, samples_per_segment=2).final
    err = float(np.linalg.norm(end - goal))
    rows = [
        VariantResult(
            "ls_toppra",
            k,
            err <= SUCCESS_ERROR,
            err,
            None,
            ls_time + wall_before,
            effort(base),
            _switches(base),
            total_time=float(before),
            segments=len(base),
            value=float(before),
        )
    ]
    wps = [PlanWaypoint(list(goal), None, "described", 0, len(base))]
    t = time.perf_counter()
    res = refine(base, system, x0, wps, topts, initial="warm", path_constraints=bounds)
    segments = res.segments if res.success else base
    after = retime(segments, system, limits, "time_optimal", x0=x0).total_duration
    wall = time.perf_counter() - t
    err = res.residual_after if res.success else rows[0].error
    rows.append(
        VariantResult(
            "refine_time",
            k,
            bool(err <= SUCCESS_ERROR),
            float(err),
            res.iterations,
            ls_time + wall,
            effort(segments),
            _switches(segments),
            res.objective,
            str(res.ipopt_status) if res.success else f"kept the LS plan: {res.message}",
            res.solve_time,
            total_time=float(after),
            segments=len(segments),
            value=float(after),
        )
    )
    return rows


def _motion_rows(
    k: int,
    base: list[Segment],
    system: StratifiedSystem,
    x0: np.ndarray,
    goal: np.ndarray,
    limits: Limits,
    ls_time: float,
    constraints: ConstraintSet,
) -> list[VariantResult]:
    """``motion`` and ``motion_reference`` of goal ``k`` (module docstring).

    Both solve the motion problem of the LS plan ``base`` (:func:`stratopt.motion.motion_problem`:
    its stratum sequence, the goal as the described point, the problem's input limits). A row
    succeeds when its solver reports ``converged`` (IPOPT converged, no violation in the
    independent re-simulation) and the re-simulated end point is within :data:`SUCCESS_ERROR`.
    ``value`` and ``total_time`` are the motion's duration; ``motion``'s gap is
    ``T_motion / T_reference - 1`` where both succeed. The motion problem holds the comparison's
    constraints (``constraints``: its state bounds and path constraints at every node, its input
    bounds), as both solvers check densely; the re-simulated samples are also measured against
    the state bounds here (:func:`_bound_excess`) and an excess is named in the row's status.
    """
    from stratopt.errors import NumericalError
    from stratopt.motion import MotionInputError, MotionResult, motion_problem, solve_motion
    from stratopt.motion.reference import ReferenceOptions, solve_reference
    from stratopt.motion.result import STATUS_FAILED

    wps = [PlanWaypoint(list(goal), None, "described", 0, len(base))]
    t = time.perf_counter()
    try:
        problem = motion_problem(
            system,
            base,
            x0,
            wps,
            limits,
            path_constraints=constraints.path_constraints(system),
            input_bounds=constraints.input_limits(system.input_names) or None,
        )
    except MotionInputError as exc:
        setup = time.perf_counter() - t
        return [
            VariantResult(
                v,
                k,
                False,
                float("inf"),
                None,
                ls_time + setup,
                float("nan"),
                0,
                status=f"no motion problem: {exc}",
            )
            for v in ("motion", "motion_reference")
        ]
    setup = time.perf_counter() - t
    try:
        motion = solve_motion(problem)
    except NumericalError as exc:  # its re-simulation diverged (the integrator's step budget)
        motion = MotionResult(
            STATUS_FAILED, f"re-simulation failed: {exc}", [], [], float("nan"), []
        )
        motion.wall_time = time.perf_counter() - t - setup
    reference = solve_reference(
        problem,
        ReferenceOptions(max_iterations=REFERENCE_ITERATIONS),
        motion=motion if motion.segments else None,
    )
    rows = []
    for variant, res, extra in (
        ("motion", motion, ls_time + setup),
        ("motion_reference", reference, 0.0),
    ):
        check = res.check
        err = float(check.residual) if check is not None else float("inf")
        status = res.message
        excess = _bound_excess(system, constraints, check)
        if excess:
            status = f"{status}; outside the comparison's state bounds: {excess}"
        rows.append(
            VariantResult(
                variant,
                k,
                bool(res.success and err <= SUCCESS_ERROR),
                err,
                res.iterations,
                extra + res.wall_time,
                effort(res.segments) if res.segments else float("nan"),
                _switches(res.segments),
                res.duration,
                status,
                res.solve_time,
                total_time=float(res.duration),
                segments=len(res.segments),
                value=float(res.duration),
            )
        )
    if rows[0].success and rows[1].success and rows[1].value > 0:
        rows[0].gap = float(rows[0].value / rows[1].value - 1.0)
        rows[1].gap = 0.0
    return rows


def _bound_excess(system: StratifiedSystem, constraints: ConstraintSet, check) -> str:
    """The largest excess of each state bound on a motion's re-simulated samples ("" when none
    is exceeded or there is nothing to measure)."""
    if check is None or not constraints.state_bounds or not check.simulation.samples:
        return ""
    names = list(system.state_names)
    xs = np.concatenate([x for _, x in check.simulation.samples])
    out = []
    for b in constraints.state_bounds:
        v = xs[:, names.index(b.name)]
        excess = float(max(np.max(b.lower - v), np.max(v - b.upper)))
        if excess > BOUND_SLACK:
            out.append(f"{b.describe()} by {excess:.3g}")
    return ", ".join(out)


def _gaps(results: list[VariantResult]) -> None:
    """``gap = value / reference - 1`` for the rows of a goal at the reference's total time.

    Plans of another total time (the one-pass and step-rule LS plans, the time rows) get none:
    effort scales with the time of a driftless plan, so their ratio is no optimality gap.
    """
    ref = {r.goal: r for r in results if r.variant == "reference" and r.success}
    for r in results:
        best = ref.get(r.goal)
        if best is None or r.variant.startswith("peer") or not np.isfinite(r.value):
            continue
        if r.variant.startswith("motion"):
            continue  # minimum time: its own reference (_motion_rows)
        if abs(r.total_time - best.total_time) > SAME_TIME_RTOL * best.total_time:
            continue
        if best.value > 0:
            r.gap = float(r.value / best.value - 1.0)


def _refined(
    variant: str, k: int, res: RefineResult, extra_time: float, wall: float
) -> VariantResult:
    """A warm or cold start's row: ``wall`` is its refinement's wall time (the fastest run),
    ``extra_time`` the LS planning before it."""
    err = res.residual_after if res.success else float("inf")
    err = float("inf") if err is None or not np.isfinite(err) else float(err)
    return VariantResult(
        variant,
        k,
        bool(res.success) and err <= SUCCESS_ERROR,
        err,
        res.iterations,
        wall + extra_time,
        effort(res.segments) if res.success else float("nan"),
        _switches(res.segments),
        res.objective if res.success else None,
        str(res.ipopt_status),
        res.solve_time,
        total_time=float(res.total_time),
        segments=len(res.segments),
        value=effort(res.segments) if res.success else float("nan"),
    )


def _peer(opts, k: int, x0: np.ndarray, goal: np.ndarray, system) -> VariantResult:
    from stratopt.compare.peers import car_flatsys, unicycle_ocp

    if opts.peer == "flatsys_car":
        l_value = next(iter(system.parameters.values()))
        pr = car_flatsys(x0, goal, float(l_value), opts.peer_duration)
    else:
        pr = unicycle_ocp(x0, goal, opts.peer_duration, seed=k)
    return VariantResult(
        f"peer:{pr.name}",
        k,
        pr.success and pr.error <= SUCCESS_ERROR,
        pr.error,
        pr.iterations,
        pr.wall_time,
        pr.effort,
        0,
        None,
        pr.message,
        None,
        pr.reported_success,
        value=pr.effort,
    )
