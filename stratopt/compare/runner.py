"""``stratopt compare``: the same seeded goals solved side by side by every method.

Variants, per goal (all in one process, all re-simulated with the independent DOP853 simulator):

``ls_paper``        one LS pass from the start (the paper's method without improvement);
``ls_step_rule``    the paper's improved method: step-length rule (``D_1``), distance correction,
                    one LS pass per sub-segment;
``ls_iterated``     stratopt's default: LS iterated from the reached point to the tolerance;
``refine_warm``     the step-rule plan refined by CasADi/IPOPT, the LS plan as initial guess (its
                    wall time includes the LS planning and the NLP build);
``cold_zeros``, ``cold_linear``, ``cold_noise``
                    the same NLP (same stratum sequence, same segment structure, same objective)
                    from all-zero, straight-line-state and small-noise initial guesses; the NLP is
                    built once per goal and shared, and its build time is counted in every row;
``peer``            a third-party planner (python-control) where the problem fits one.

The stratum sequence of the cold starts is the warm start's: choosing it (the gait) is what the
symbolic planner contributes and what the peers lack.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stratopt.plan import PlanWaypoint, Segment
from stratopt.planning.segmenter import StepRule, follow_path
from stratopt.refine import RefinementOptions, clear_cache, effort, refine
from stratopt.simulate import HybridSimulator
from stratopt.systems.strata import StratifiedSystem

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
    "peer",
)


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


def run_comparison(
    run,
    system: StratifiedSystem,
    progress: Callable[[int, int], None] | None = None,
) -> Comparison:
    """Solve every seeded goal with every variant (module docstring)."""
    opts = run.compare
    x0 = np.asarray(run.start, dtype=float)
    from stratopt.pipeline import build_planner

    setup = build_planner(run, system)
    bottom, planner, executor = setup.bottom, setup.planner, setup.executor
    sim = HybridSimulator(system)
    tol = run.planner.tolerance
    if opts.objective == "effort":
        ropts = RefinementOptions(
            intervals_per_segment=run.refine.intervals_per_segment,
            effort_weight=1.0,
            warm_weight=opts.regularisation,
        )
    else:
        ropts = RefinementOptions(intervals_per_segment=run.refine.intervals_per_segment)
    goals = sample_goals(run, system, bottom)
    results: list[VariantResult] = []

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
        )

    def one_pass(x_from, goal):
        return planner.solve(x_from, goal, executor, tol, 1)

    def replay(x, segments):
        for s in segments:
            x = executor.flows[s.stratum](x, np.array(s.u), s.duration)
        return x

    for k, goal in enumerate(goals):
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
        ls_time = time.perf_counter() - t
        passes = sum(len(p.iteration_errors) - 1 for p in path.points)
        results.append(measure("ls_step_rule", k, path.segments, ls_time, passes, goal))

        t = time.perf_counter()
        res = planner.solve(x0, goal, executor, tol, run.planner.max_iterations)
        results.append(
            measure("ls_iterated", k, res.segments, time.perf_counter() - t, len(res.steps), goal)
        )

        waypoints = [PlanWaypoint(list(goal), None, "described", 0, len(path.segments))]
        warm = refine(path.segments, system, x0, waypoints, ropts, initial="warm")
        build = warm.build_time
        results.append(_refined("refine_warm", k, warm, ls_time))
        for c in COLD_STARTS:
            cold = refine(path.segments, system, x0, waypoints, ropts, initial=c, seed=k)
            extra = build if cold.cached else 0.0
            results.append(_refined(f"cold_{c}", k, cold, extra))
        if opts.peer != "none":
            results.append(_peer(opts, k, x0, goal, system))
        # each goal has its own NLP structure: free its solvers (a 50-goal car run was killed for
        # memory with the cache kept)
        clear_cache()
        if progress:
            progress(k + 1, len(goals))
    return Comparison(
        run.name, goals, results, opts.objective, opts.peer, run.refine.intervals_per_segment
    )


def _refined(variant: str, k: int, res, extra_time: float) -> VariantResult:
    err = res.residual_after if res.success else float("inf")
    err = float("inf") if err is None or not np.isfinite(err) else float(err)
    return VariantResult(
        variant,
        k,
        bool(res.success) and err <= SUCCESS_ERROR,
        err,
        res.iterations,
        res.wall_time + extra_time,
        effort(res.segments) if res.success else float("nan"),
        _switches(res.segments),
        res.objective if res.success else None,
        str(res.ipopt_status),
        res.solve_time,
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
    )
