"""The ``solve`` pipeline: run config -> model -> LS on the bottom stratified system -> gait ->
multi-point path -> time scaling -> independent re-simulation -> plan and output files.

This module only wires the layers together; each step's mathematics lives in its own module.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from stratopt.cache import persist_model
from stratopt.config.constraints import check_run_points, dense_check, run_constraints
from stratopt.config.model_record import model_record
from stratopt.config.schema import TIMED_SAMPLES_PER_SEGMENT
from stratopt.errors import ModelError, NumericalError
from stratopt.io import (
    atomic_directory,
    dumps_json,
    finite_or_none,
    write_bytes_atomic,
    write_text_atomic,
)
from stratopt.motion import MotionOptions, MotionResult, motion_problem, solve_motion
from stratopt.plan import Plan, PlanWaypoint, Segment
from stratopt.planning.gait import GaitExecutor, GaitOptions
from stratopt.planning.ls import LafferriereSussmann
from stratopt.planning.segmenter import PathResult, StepRule, follow_path, scale_times
from stratopt.refine import RefinementOptions, RefineResult
from stratopt.refine.constraints import ConstraintCheck, refine_within
from stratopt.report.progress import (
    STEP_ITERATIONS,
    STEP_REFINEMENT,
    STEP_RESIMULATION,
    STEP_RETIMING,
    STEP_SETUP,
    step_done,
    step_started,
)
from stratopt.simulate import HybridSimulation, HybridSimulator, sample_plan
from stratopt.systems.strata import StratifiedSystem, cached_system_from_spec
from stratopt.timing import (
    InfeasibleDurationError,
    Limits,
    RetimingResult,
    retime,
    retiming_backend,
)

SAMPLES_PER_RETIMED_SEGMENT = TIMED_SAMPLES_PER_SEGMENT
"""Samples per segment of timed_trajectory.csv when no run config says (``timing.samples_per_segment``)."""
"""Samples per segment in timed_trajectory.csv and timing.png."""
REPORT_TIMING_ROWS = 40
MAX_CSV_ROWS = 6000
"""Rows aimed at in trajectory.csv / timed_trajectory.csv (samples per segment shrink, min 2)."""
"""Segments listed in the report's timing table (the rest are in timing.json)."""
RESIMULATION_AGREEMENT = 1e-9
IN_MEMORY_PROBLEM = "<in-memory problem>"
"""The plan's ``problem`` of a problem that has no file (built from a dict in the Python API)."""
"""Largest allowed gap between the planner's reached points and the independent re-simulation."""


@dataclass
class SolveOutcome:
    """Everything a solve produced: the plan, the path details and the re-simulation."""

    plan: Plan
    path: PathResult
    system: StratifiedSystem
    simulation: HybridSimulation
    bottom: str
    generator_names: list[str]
    elements: list[str]
    warnings: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    retiming: RetimingResult | None = None
    refinement: RefineResult | None = None
    drawing: object | None = None
    """The problem's ``drawing:`` section (:class:`stratopt.config.drawing.DrawingSpec`)."""
    samples_per_segment: int = SAMPLES_PER_RETIMED_SEGMENT
    """Samples per segment asked for the timed output (``timing.samples_per_segment``)."""
    allow_violations: bool = False
    """The run accepts a timing that violates the problem's limits (``timing.allow_violations``)."""
    motion: MotionResult | None = None
    """The minimum-time motion (``timing.motion: continuous`` or ``refine.objective: time``); on
    success its ramps are the plan's segments and there is no TOPPRA ``retiming``."""
    short_segments: int = 0
    """Segments of the final plan shorter than ``gait.min_segment_duration`` (time scaling can
    shorten letters the gait kept; reported as a warning)."""
    constraints: ConstraintCheck | None = None
    """The dense check of the run's ``constraints:`` and ``refine.cost`` on the re-simulation
    (None when the run has neither); a violation makes ``solve`` exit with code 5."""

    @property
    def success(self) -> bool:
        return self.plan.status == "converged"

    @property
    def motion_limits(self) -> Limits | None:
        """The limits the minimum-time motion was solved under (None without a motion)."""
        if self.motion is None or "limits" not in self.motion.info:
            return None
        return Limits.from_mapping(self.motion.info["limits"])

    @property
    def duration(self) -> float:
        """How long the executed motion takes (:func:`executed_motion`): the TOPPRA retiming's
        total when the plan was retimed (modes time_optimal, duration), else the plan's own."""
        if self.retiming is not None and self.retiming.mode != "prescribed":
            return self.retiming.total_duration
        return self.plan.duration

    def limits_verdict(self, allow: bool = False) -> LimitsVerdict:
        """Whether the plan's timing holds the problem's limits (:class:`LimitsVerdict`);
        ``allow`` accepts a violation as ``timing.allow_violations`` does (``--allow-violations``)."""
        return limits_verdict(self, allow)


VERDICT_HOLDS = "holds"
VERDICT_VIOLATED = "violated"
VERDICT_NOT_CHECKED = "not_checked"


@dataclass(frozen=True)
class LimitsVerdict:
    """The check of a solve's timing against the problem's actuator limits.

    Attributes
    ----------
    verdict : {"holds", "violated", "not_checked"}
        ``not_checked`` when the problem declares no limits or the timing mode is ``computed``.
    accepted : bool
        A violation is accepted (``timing.allow_violations`` or ``--allow-violations``): the solve
        warns and exits 0 instead of exit code 5.
    message : str
        One line for the console: what is violated, by how much, and what meets the limits.
    violations : dict
        Relative excess ``max |q| / bound - 1`` of each violated limit (``"acceleration u1"``),
        ``None`` when unbounded (an impulse at a velocity jump).
    """

    verdict: str
    accepted: bool
    message: str
    violations: dict[str, float | None]

    @property
    def fails(self) -> bool:
        """A violation that is not accepted: the solve exits with code 5."""
        return self.verdict == VERDICT_VIOLATED and not self.accepted

    def to_dict(self) -> dict[str, object]:
        return {
            "verdict": self.verdict,
            "accepted": self.accepted,
            "message": self.message,
            "violations": dict(self.violations),
        }


def _group_names(names: list[str]) -> str:
    """``["acceleration u1", "acceleration u2"]`` -> ``"acceleration u1, u2"``."""
    kinds: dict[str, list[str]] = {}
    for label in names:
        kind, _, name = label.rpartition(" ")
        kinds.setdefault(kind, []).append(name)
    return "; ".join(f"{kind} {', '.join(items)}" for kind, items in kinds.items())


def limits_verdict(outcome: SolveOutcome, allow: bool = False) -> LimitsVerdict:
    """The check of ``outcome``'s timing against its limits (:class:`LimitsVerdict`).

    A limit is violated when its relative excess passes :data:`stratopt.timing.retime.LIMIT_RTOL`
    (the retiming's own status, ``violates_limits``); an acceleration limit is unbounded where the
    velocity jumps (the plan's constant-speed timing, at every segment end).
    """
    from stratopt.timing.retime import LIMIT_RTOL

    name = outcome.plan.name
    timing = outcome.retiming
    accepted = allow or outcome.allow_violations
    motion = outcome.motion
    if timing is None and motion is not None and motion.success and motion.check is not None:
        excess = {
            "velocity": motion.check.velocity_utilisation - 1.0,
            "acceleration": motion.check.acceleration_utilisation - 1.0,
        }
        bad = {k: v for k, v in excess.items() if v > LIMIT_RTOL}
        if not bad:
            return LimitsVerdict(
                VERDICT_HOLDS, accepted, f"{name}: the minimum-time motion holds every limit", {}
            )
        return LimitsVerdict(
            VERDICT_VIOLATED,
            accepted,
            f"{name}: the minimum-time motion exceeds the "
            + ", ".join(f"{k} limits by {100 * v:.3g} %" for k, v in bad.items()),
            {k: float(v) for k, v in bad.items()},
        )
    if timing is None:
        return LimitsVerdict(
            VERDICT_NOT_CHECKED,
            accepted,
            f"{name}: timing not checked (no limits declared, or timing.mode computed)",
            {},
        )
    bad = {k: v for k, v in timing.violations.items() if v > LIMIT_RTOL}
    if timing.success and not bad:
        return LimitsVerdict(
            VERDICT_HOLDS, accepted, f"{name}: {timing.mode} timing holds every limit", {}
        )
    unbounded = sorted(k for k, v in bad.items() if math.isinf(v))
    parts = []
    if unbounded:
        parts.append(f"{_group_names(unbounded)} unbounded (velocity jumps at the segment ends)")
    by_excess: dict[str, list[str]] = {}
    for k, v in sorted(bad.items()):
        if not math.isinf(v):
            by_excess.setdefault(f"{100 * v:.3g} %", []).append(k)
    parts += [f"{_group_names(ks)} exceeded by {pct}" for pct, ks in by_excess.items()]
    if not parts:  # the retiming failed without a measured excess: its message says why
        parts.append(timing.message)
    message = f"{name}: the {timing.mode} timing violates the actuator limits: {'; '.join(parts)}"
    if timing.minimum_duration is not None:
        message += (
            f"; the same path takes {timing.minimum_duration:.6g} s within them "
            f"(timing.mode time_optimal, or duration)"
        )
    message += (
        "; accepted (timing.allow_violations)"
        if accepted
        else "; not accepted (timing.allow_violations: true or --allow-violations accepts it)"
    )
    return LimitsVerdict(
        VERDICT_VIOLATED,
        accepted,
        message,
        {k: (None if math.isinf(v) else float(v)) for k, v in sorted(bad.items())},
    )


def build_system(problem_spec) -> tuple[StratifiedSystem, list[str]]:
    """Stratified system of a loaded problem, validated; returns it with its warnings.

    Its symbolic artefacts (bottom systems, brackets, formal ODEs, compiled functions) are loaded
    from the disk cache when present (:mod:`stratopt.cache`); :func:`solve_run` stores new ones.
    """
    return cached_system_from_spec(problem_spec)


def load_system(problem_path: Path) -> tuple[StratifiedSystem, list[str]]:
    """The system of any problem file: a stratified problem, or a manipulation problem.

    For a manipulation problem (``manipulation:`` section) this is the model's checking system,
    whose contacts count only inside their surfaces' domains (what re-simulation must use).
    """
    from stratopt.config import load_problem
    from stratopt.config.kind import is_manipulation_problem

    if is_manipulation_problem(problem_path):
        from stratopt.config.relocation import load_manipulation_problem

        return load_manipulation_problem(problem_path).check_system, []
    return build_system(load_problem(problem_path))


def _replay(executor: GaitExecutor):
    """Re-run physical segments from another start with the planner's compiled flows."""

    def replay(x: np.ndarray, segments: list[Segment]) -> np.ndarray:
        for s in segments:
            x = executor.flows[s.stratum](x, np.array(s.u), s.duration)
        return x

    return replay


@dataclass
class PlannerSetup:
    """The planning objects of a run: bottom stratum, its generators, the LS planner, the gait."""

    bottom: str
    generators: list
    planner: LafferriereSussmann
    executor: GaitExecutor


def build_planner(run, system: StratifiedSystem) -> PlannerSetup:
    """LS planner on the bottom stratified system at the run's start, and its gait executor."""
    x0 = np.asarray(run.start, dtype=float)
    bottom = system.bottom_stratum(x0)
    bottom_system, generators = system.bottom_system(bottom)

    def space(x: np.ndarray) -> np.ndarray:
        return system.tangent_space(bottom, x)

    opts = run.planner
    planner = LafferriereSussmann(
        bottom_system, opts.order, opts.elements, space, reduce_kernel=opts.reduce_kernel
    )
    gait = run.gait
    executor = GaitExecutor(
        system,
        bottom,
        generators,
        GaitOptions(
            gait.lift_height,
            gait.lift_duration,
            tuple(gait.avoid_strata),
            gait.min_segment_duration,
        ),
    )
    return PlannerSetup(bottom, generators, planner, executor)


@dataclass
class CompiledModel:
    """The model of a run, built once and reused by every solve of the same run.

    Attributes
    ----------
    system : StratifiedSystem
        The validated stratified system (problem with the run's parameter overrides).
    warnings : list of str
        The loader's or the model's warnings (copied into each solve's own list).
    setup : PlannerSetup
        LS planner on the bottom stratified system of the run's start, and its gait executor.
    record : dict
        The resolved model as plan.json records it (:func:`stratopt.config.model_record.model_record`).
    """

    system: StratifiedSystem
    warnings: list[str]
    setup: PlannerSetup
    record: dict[str, Any]


def compile_run(run) -> CompiledModel:
    """Build the model of ``run`` once: system, LS planner and gait executor (:class:`CompiledModel`).

    Every later :func:`solve_run` given ``model=`` reuses it; the planner and the executor only
    depend on the problem, the planner and gait options and the bottom stratum of ``run.start``.
    """
    system, warnings = build_system(run.problem)
    return CompiledModel(
        system, list(warnings), build_planner(run, system), model_record(run.problem)
    )


def _step_rule(run) -> StepRule:
    """The segmenter's step rule of a run: every :class:`StepRule` field from the ``segmenter:``
    section of the same name (the schema has one field per rule parameter)."""
    seg = run.segmenter
    return StepRule(**{f.name: getattr(seg, f.name) for f in dataclasses.fields(StepRule)})


def solve_run(
    run,
    output_dir: Path | None = None,
    *,
    progress: Callable[[str, int, int], None] | None = None,
    model: CompiledModel | None = None,
) -> SolveOutcome:
    """Plan the run described by a loaded :class:`stratopt.config.RunSpec`.

    ``progress(step, done, total)`` (:mod:`stratopt.report.progress`) is told about the symbolic
    setup, the waypoints, the LS iterations, the refinement, the retiming and the re-simulation.
    ``model`` (:func:`compile_run` of a run with the same problem and planner/gait options) is
    reused instead of being built again; its bottom stratum must be that of ``run.start``.
    ``output_dir`` only sets the plan's ``problem`` path (relative to it; absolute when None):
    nothing is written here (:func:`write_outputs` writes).
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    step_started(progress, STEP_SETUP)
    if model is None:
        model = compile_run(run)
    system = model.system
    warnings = list(model.warnings)  # this run's own list (the system's may be shared by a cache)
    x0 = np.asarray(run.start, dtype=float)
    setup = model.setup
    bottom, planner, executor = setup.bottom, setup.planner, setup.executor
    start_bottom = system.bottom_stratum(x0)
    if start_bottom != bottom:
        raise ModelError(
            f"{run.path}: the start lies on stratum {start_bottom}, but the planner was built on "
            f"the bottom stratum {bottom}"
        )
    for k, wp in enumerate(run.waypoints):
        b = system.bottom_stratum(np.asarray(wp.state, dtype=float))
        if b != bottom:
            line = f":{wp.line}" if getattr(wp, "line", None) else ""
            raise ModelError(
                f"{run.path}{line}: waypoints[{k}]: the point lies on stratum {b}, but the path "
                f"is planned on the bottom stratum {bottom} of the start"
            )
    check_run_points(run, system, x0)  # a start or goal outside the constraints: no plan
    opts = run.planner
    elements = [planner.basis[i].name for i in planner.elements_at(x0)]
    timings["setup"] = time.perf_counter() - t0
    step_done(progress, STEP_SETUP)

    def solve(x_from: np.ndarray, goal: np.ndarray):
        return planner.solve(
            x_from,
            goal,
            executor,
            opts.tolerance,
            opts.max_iterations,
            progress=(lambda it, _e: progress(STEP_ITERATIONS, it, opts.max_iterations))
            if progress
            else None,
        )

    rule = _step_rule(run)
    targets = [(np.asarray(w.state, dtype=float), w.t) for w in run.waypoints]
    t1 = time.perf_counter()
    path = follow_path(
        x0,
        targets,
        solve,
        _replay(executor),
        rule,
        progress=(lambda i, n: progress("waypoints", i, n)) if progress else None,
    )
    timings["planning"] = time.perf_counter() - t1
    step_done(progress, STEP_ITERATIONS, opts.max_iterations)
    persist_model(system)
    return finish_solve(
        run, model, path, elements, warnings, timings, output_dir, progress=progress
    )


def finish_solve(
    run,
    model: CompiledModel,
    path: PathResult,
    elements: list[str],
    warnings: list[str],
    timings: dict[str, float],
    output_dir: Path | None = None,
    *,
    progress: Callable[[str, int, int], None] | None = None,
    previous: tuple[list[Segment], HybridSimulation] | None = None,
) -> SolveOutcome:
    """Everything after the LS path of :func:`solve_run`: time scaling, refinement, independent
    re-simulation, retiming and the :class:`Plan` (what ``PlanResult.refine`` reruns on the same
    path with other options). ``previous``: segments and their independent re-simulation made
    before (a plan of the same path); when they are the segments refined here, the refinement
    reuses that simulation of the LS plan instead of integrating it again."""
    system = model.system
    bottom, generators = model.setup.bottom, model.setup.generators
    x0 = np.asarray(run.start, dtype=float)
    opts = run.planner
    rule = _step_rule(run)
    segments = path.segments
    if run.timing.mode == "prescribed":
        segments = scale_times(path.points, segments, x0, bottom, len(system.inputs))
    threshold = run.gait.min_segment_duration
    short = [s.duration for s in segments if s.duration < threshold]
    if short:
        warnings.append(
            f"{len(short)} segment(s) of the plan are shorter than gait.min_segment_duration = "
            f"{threshold:.3g} s (shortest {min(short):.3g} s): the time scaling shortened letters "
            f"the gait kept"
        )

    waypoints = [
        PlanWaypoint([float(v) for v in p.desired], p.t, p.kind, p.described_index, p.segment_end)
        for p in path.points
    ]
    refinement = None
    wants_motion = uses_motion(run)
    if run.refine.enabled and not (wants_motion and run.refine.objective == "time"):
        step_started(progress, STEP_REFINEMENT)
        ls_simulation = None
        if previous is not None and list(previous[0]) == list(segments):
            ls_simulation = previous[1]
        refinement = _refine(run, system, segments, x0, waypoints, timings, warnings, ls_simulation)
        step_done(progress, STEP_REFINEMENT)
        if refinement.success:
            segments = refinement.segments
            for w, end in zip(waypoints, refinement.segment_ends, strict=True):
                w.segment_end = end  # refinement splits and may compact the segments

    motion = None
    if wants_motion:
        step_started(progress, STEP_RETIMING)
        motion, timed = _motion(run, system, segments, x0, waypoints, timings)
        step_done(progress, STEP_RETIMING)
        if motion.success:
            segments, waypoints = list(timed.segments), timed.waypoints
        else:
            warnings.append(
                f"the minimum-time motion failed ({motion.message}); the plan's own path is "
                "retimed instead, at rest at every segment end (timing.motion: segments)"
            )
    t2 = time.perf_counter()
    step_started(progress, STEP_RESIMULATION)
    if motion is not None and motion.success:
        sim = timed.simulation  # the motion's independent re-simulation (check_motion)
    elif refinement is not None and refinement.simulation is not None:
        # refine() re-simulated exactly these segments on this system (DOP853, no verify_system)
        sim = refinement.simulation
    else:
        # the dense part on first use, unless the dense check of constraints or costs reads it
        c = run.constraints
        dense_next = bool(c.state_bounds or c.input_bounds or c.path or run.refine.cost)
        simulator = HybridSimulator(system)
        sim = (simulator.run if dense_next else simulator.run_deferred)(x0, segments)
    step_done(progress, STEP_RESIMULATION)
    timings["resimulation"] = time.perf_counter() - t2
    if (refinement is not None and refinement.success) or (motion is not None and motion.success):
        reached = [sim.boundary_states[w.segment_end] for w in waypoints]
        gap = 0.0  # the refined plan's reached points are the independent re-simulation's
    else:
        reached = [p.reached for p in path.points]
        gap = max(
            (
                float(np.max(np.abs(sim.boundary_states[w.segment_end] - r)))
                for w, r in zip(waypoints, reached, strict=True)
            ),
            default=0.0,
        )
    errors = [
        float(np.linalg.norm(np.asarray(r) - np.array(w.state)))
        for w, r in zip(waypoints, reached, strict=True)
    ]
    status = path.status
    message = path.message
    if refinement is not None:
        if refinement.success:
            described = [e for w, e in zip(waypoints, errors, strict=True) if w.kind == "described"]
            status = (
                "converged"
                if max(described, default=0.0) <= run.refine.residual_tolerance
                else "partial"
            )
            message += (
                f"; refined (CasADi/IPOPT, {refinement.iterations} iterations): max error at the "
                f"described points {refinement.residual_before:.3g} -> {max(described, default=0.0):.3g}"
            )
        else:
            status = "refine_failed"
            message += f"; refinement failed, LS plan kept: {refinement.message}"
    if motion is not None and motion.success:
        timing = None  # the motion is timed: nothing to retime
        described = [e for w, e in zip(waypoints, errors, strict=True) if w.kind == "described"]
        worst = max(described, default=0.0)
        if status != "refine_failed":
            status = "converged" if worst <= motion.info["residual_tolerance"] else "partial"
        message += (
            f"; minimum-time motion ({motion.method}, continuous inputs): "
            f"{motion.duration:.6g} s, max error at the described points {worst:.3g}"
        )
        if run.timing.mode == "duration":
            message += f", stretched to {run.timing.duration:.6g} s"
    else:
        step_started(progress, STEP_RETIMING)
        timing = _retime(run, system, segments, waypoints, x0, timings)
        step_done(progress, STEP_RETIMING)
    if sim.violations:
        status = "invalid"
        message += f"; hybrid checks failed: {'; '.join(sim.violations[:3])}"
    if gap > RESIMULATION_AGREEMENT:
        message += f"; WARNING: re-simulation differs from the planner by {gap:.3g}"
    constraint_check = dense_check(  # the user's constraints, densely on the re-simulation
        run,
        system,
        segments,
        sim,
        x0,
        refinement is not None and refinement.success,
        refinement_failed=refinement is not None and not refinement.success,
    )
    if constraint_check is not None and constraint_check.violated:
        message += f"; {constraint_check.message()}"
    if run.problem_path is None:  # a problem built in memory (stratopt.load_problem of a dict)
        problem_rel = IN_MEMORY_PROBLEM
    elif output_dir is None:
        problem_rel = str(Path(run.problem_path).resolve())
    else:
        problem_rel = os.path.relpath(run.problem_path, Path(output_dir).resolve())
    points = path.points  # one per waypoint of the plan: a timed motion keeps the described
    if motion is not None and motion.success:
        points = [p for p in path.points if p.kind == "described"]
    plan = Plan(
        name=run.name,
        problem=problem_rel,
        state_names=list(system.state_names),
        input_names=list(system.input_names),
        x0=[float(v) for v in x0],
        segments=segments,
        waypoints=waypoints,
        reached=[[float(v) for v in r] for r in reached],
        errors=errors,
        status=status,
        message=message,
        model=model.record,
        problem_parameters=dict(run.problem.overrides),
        info={
            "bottom_stratum": bottom,
            "generators": [g.name for g in generators],
            "order": opts.order,
            "extended_system": elements,
            "step_rule": rule.step_rule,
            "distance_correction": rule.distance_correction,
            "timing": run.timing.mode,
            "iterations": [len(p.iteration_errors) - 1 for p in points],
            "iteration_errors": [p.iteration_errors for p in points],
            "critical_distance": [p.critical_distance for p in points],
            "rule_branch": [p.rule_branch for p in points],
            "resimulation_gap": gap,
            "switches": _count_switches(segments),
            **({"retiming": timing.summary()} if timing is not None else {}),
            **(
                {"motion": finite_or_none(motion.summary(include_times=False))}
                if motion is not None
                else {}
            ),
            **(
                {"refine": finite_or_none(refinement.summary(include_times=False))}
                if refinement is not None
                else {}
            ),
            **(
                {"constraints": finite_or_none(constraint_check.to_dict())}
                if constraint_check is not None
                else {}
            ),
        },
    )
    return SolveOutcome(
        plan,
        path,
        system,
        sim,
        bottom,
        [g.name for g in generators],
        elements,
        warnings,
        timings,
        timing,
        refinement,
        drawing=getattr(run.problem, "drawing", None),
        samples_per_segment=run.timing.samples_per_segment,
        allow_violations=run.timing.allow_violations,
        short_segments=len(short),
        motion=motion,
        constraints=constraint_check,
    )


def lift_clearance(run, system: StratifiedSystem, objective: str) -> float | None:
    """The lift clearance a refinement of ``run`` with ``objective`` uses.

    ``refine.lift_clearance`` when the run sets it; otherwise, for an objective other than
    ``closeness`` on a system with contacts, the gait's lift height (without one the effort
    optimum keeps every lifted contact a hair above its surface: the hexapod's tripods 4e-6
    above the ground where the LS gait lifts them 0.05, a plan no legged robot can walk);
    else None. ``lift_clearance: 0`` allows the flat lifts.
    """
    if "lift_clearance" in run.refine.model_fields_set or objective == "closeness":
        return run.refine.lift_clearance
    return float(run.gait.lift_height) if system.contacts else run.refine.lift_clearance


def _refine(
    run, system, segments, x0, waypoints, timings, warnings: list[str], ls_simulation=None
) -> RefineResult:
    """CasADi refinement of the LS plan on its own stratum sequence (warm start: the LS plan).

    The lift clearance is :func:`lift_clearance`'s; a default chosen there is reported in
    ``warnings``.
    """
    opts = run.refine
    fields = opts.model_dump(exclude={"enabled", "initial", "seed"})
    fields["duration_bounds"] = tuple(fields["duration_bounds"])
    fields["lift_clearance"] = lift_clearance(run, system, opts.objective)
    if fields["lift_clearance"] != opts.lift_clearance:
        warnings.append(
            f"refine.objective {opts.objective}: lift_clearance set to the gait's lift height "
            f"{run.gait.lift_height:g} (every lifted contact clears it mid-air); set "
            "refine.lift_clearance to choose another value, 0 to allow flat lifts"
        )
    if opts.objective == "time":  # minimum time under the problem's limits
        fields["limits"] = problem_limits(run)
    constraints, fields["cost"] = run_constraints(run)
    fields["input_bounds"] = constraints.input_limits(system.input_names) or None
    options = RefinementOptions(**fields)
    if run.timing.mode == "prescribed" and (
        (opts.durations == "free" and not options.holds_time) or opts.objective == "time"
    ):
        raise ModelError(
            f"{run.path}: refine.durations 'free' without hold_time, or objective 'time', would "
            f"break the prescribed times; use durations: fixed (or free with hold_time: true) "
            f"and objective closeness, effort or smooth with timing.mode prescribed"
        )
    t0 = time.perf_counter()
    result = refine_within(  # refine() with the run's constraints, tightened between nodes
        segments,
        system,
        x0,
        waypoints,
        options,
        constraints,
        initial=opts.initial,
        seed=opts.seed,
        ls_simulation=ls_simulation,
    )
    timings["refinement"] = time.perf_counter() - t0
    return result


DURATION_RTOL = 1e-12
"""Relative slack below the minimum time that mode duration still accepts (rounding)."""


def uses_motion(run) -> bool:
    """Whether the run's timed output is the minimum-time motion (:mod:`stratopt.motion`).

    It is for modes ``time_optimal`` and ``duration`` (one total duration) with
    ``timing.motion: continuous`` (the default), and for ``refine.objective: time``, on a problem
    with limits; ``per_waypoint`` durations and ``timing.motion: segments`` use TOPPRA on the
    plan's path.
    """
    timing = run.timing
    if problem_limits(run) is None or timing.mode == "prescribed":
        return False
    if run.refine.enabled and run.refine.objective == "time":
        return True
    return (
        timing.mode in ("time_optimal", "duration")
        and timing.motion == "continuous"
        and not timing.per_waypoint
    )


def stretched(segments: list[Segment], factor: float) -> list[Segment]:
    """The motion run ``factor >= 1`` times slower (``t -> factor t``): durations times
    ``factor``, inputs divided by it; the path is unchanged and the limits still hold (speeds
    scale by ``1 / factor``, accelerations by ``1 / factor^2``)."""
    return [
        Segment(
            s.stratum,
            s.duration * factor,
            tuple(v / factor for v in s.u),
            s.label,
            None if s.u_end is None else tuple(v / factor for v in s.u_end),
        )
        for s in segments
    ]


class TimedPlan(NamedTuple):
    """A successful motion as the plan: its ramps, the described points at their phase ends, and
    its independent re-simulation."""

    segments: list[Segment]
    waypoints: list[PlanWaypoint]
    simulation: HybridSimulation


def _motion(run, system, segments, x0, waypoints, timings):
    """The minimum-time motion of the plan: ``(result, TimedPlan or None)``.

    On success the motion's ramps (stretched to ``timing.duration`` in mode duration) replace
    the plan's segments, the waypoints are the described points at their phase ends, and the
    simulation is the motion's independent re-simulation.

    Raises
    ------
    InfeasibleDurationError
        Mode duration with a duration below the motion's minimum time.
    """
    t0 = time.perf_counter()
    limits = problem_limits(run)
    constraints, _cost = run_constraints(run)
    problem = motion_problem(
        system,
        segments,
        x0,
        waypoints,
        limits,
        path_constraints=constraints.path_constraints(system),
        input_bounds=constraints.input_limits(system.input_names) or None,
    )
    result = solve_motion(problem, MotionOptions(lift_clearance=run.timing.lift_clearance))
    result.info["limits"] = limits.to_dict()
    timings["motion"] = time.perf_counter() - t0
    if not result.success:
        return result, None
    new_segments = list(result.segments)
    sim = result.check.simulation
    if run.timing.mode == "duration":
        target = float(run.timing.duration)
        if target < result.duration * (1 - DURATION_RTOL):
            raise InfeasibleDurationError(
                f"{run.path}: timing.duration = {target:g} s is below the minimum time "
                f"{result.duration:.6g} s of the motion under the limits of {run.problem.path}",
                target,
                result.duration,
            )
        new_segments = stretched(new_segments, target / result.duration)
        sim = HybridSimulator(system).run(x0, new_segments)
    ends = np.cumsum(result.segments_per_phase)
    described = [w for w in waypoints if w.kind == "described"]
    new_waypoints = [
        PlanWaypoint(list(w.state), w.t, w.kind, w.described_index, int(ends[goal.phase]))
        for w, goal in zip(described, problem.goals, strict=True)
    ]
    return result, TimedPlan(new_segments, new_waypoints, sim)


def problem_limits(run) -> Limits | None:
    """The problem's actuator limits (``limits:`` section), or None when it declares none."""
    data = run.problem.limits
    if not data:
        return None
    return Limits.from_mapping(data, source=f"{run.problem.path}: limits")


def _retime(run, system, segments, waypoints, x0, timings) -> RetimingResult | None:
    """Retiming under the problem's limits, per the run's ``timing`` options (its ``backend``)."""
    mode = run.timing.mode
    limits = problem_limits(run)
    if mode in ("time_optimal", "duration") and limits is None:
        raise ModelError(
            f"{run.path}: timing.mode {mode!r} needs actuator limits: add a 'limits:' section "
            f"(velocity/acceleration per input) to {run.problem.path}"
        )
    if limits is None or mode == "computed":
        return None
    t0 = time.perf_counter()
    waypoint_durations = None
    if mode == "duration" and run.timing.per_waypoint:
        waypoint_durations = []
        previous = 0.0
        for p in waypoints:
            if p.kind == "described":
                waypoint_durations.append((p.segment_end, p.t - previous))
                previous = p.t
    result = retime(
        segments,
        system,
        limits,
        "prescribed" if mode == "prescribed" else mode,
        duration=run.timing.duration if waypoint_durations is None else None,
        waypoint_durations=waypoint_durations,
        x0=x0,
        backend=retiming_backend(run.timing.backend),
    )
    timings["retiming"] = time.perf_counter() - t0
    return result


def _count_switches(segments: list[Segment]) -> int:
    return sum(
        1 for a, b in zip(segments[:-1], segments[1:], strict=False) if a.stratum != b.stratum
    )


def trajectory_csv(outcome: SolveOutcome) -> str:
    """Time-stamped samples of the re-simulated trajectory with segment, stratum and inputs.

    Columns ``t, segment, stratum, <states>, <inputs>``, one row per instant (times strictly
    increase, :func:`stratopt.timing.trajectory.one_row_per_instant`): at a switch the row is that
    of the segment starting there, whose inputs hold from that instant on (constant, or its ramp
    at that time; the states are continuous); the last row is the end of the last segment, with
    its inputs.
    """
    from stratopt.timing.trajectory import format_time, one_row_per_instant

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    plan = outcome.plan
    w.writerow(["t", "segment", "stratum", *plan.state_names, *plan.input_names])
    per_segment = max(2, MAX_CSV_ROWS // max(1, len(plan.segments)))
    times: list[np.ndarray] = []
    states: list[np.ndarray] = []
    owners: list[np.ndarray] = []
    for k, (ts, ys) in enumerate(outcome.simulation.samples):
        keep = np.unique(np.linspace(0, len(ts) - 1, min(len(ts), per_segment)).round().astype(int))
        times.append(ts[keep])
        states.append(ys[keep])
        owners.append(np.full(keep.size, k))
    if len(times) != len(plan.segments):
        raise NumericalError(
            f"the re-simulation has {len(times)} sampled segments, the plan {len(plan.segments)}"
        )
    t = np.concatenate(times) if times else np.zeros(0)
    x = np.vstack(states) if states else np.zeros((0, len(plan.state_names)))
    seg = np.concatenate(owners) if owners else np.zeros(0, dtype=int)
    starts = np.asarray(outcome.simulation.times, dtype=float)
    for r in one_row_per_instant(t):
        s = plan.segments[int(seg[r])]
        u = s.inputs_at(t[r] - starts[int(seg[r])]) if s.is_ramp else s.u
        w.writerow(
            [
                format_time(t[r]),
                int(seg[r]),
                s.stratum,
                *(f"{v:.12g}" for v in x[r]),
                *(f"{float(v):.12g}" if s.is_ramp else v for v in u),
            ]
        )
    return buf.getvalue()


OUTPUT_PLAN = "plan"
OUTPUT_REPORT = "report"
OUTPUT_ALL = "all"
OUTPUT_LEVELS = (OUTPUT_PLAN, OUTPUT_REPORT, OUTPUT_ALL)
"""What :func:`write_outputs` writes (``solve --outputs``): ``plan`` the plan files only
(plan.json, trajectory.csv, and timed_trajectory.csv, timing.json when retimed); ``report`` those,
the figures and the report; ``all`` those and animation.gif (when the problem has a drawing)."""


SAMPLED_TRAJECTORY_FILE = "sampled_trajectory.csv"
"""The executed motion sampled at a fixed rate (``solve --rate HZ``, :func:`executed_samples`)."""
EXPORT_FILES = {
    "npz": "sampled_trajectory.npz",
    "json": "sampled_trajectory.json",
    "ros": "joint_trajectory.yaml",
    "ros-json": "joint_trajectory.json",
}
"""The files of ``solve --rate HZ --export FORMAT`` beside :data:`SAMPLED_TRAJECTORY_FILE`: the
same samples as a NumPy archive or JSON, and as a ROS 2 ``trajectory_msgs/JointTrajectory``
(YAML or JSON; the states and, for a problem with leg groups in its ``drawing:``, every leg's
angle and lift; :mod:`stratopt.report.joint_trajectory`)."""
EXPORT_FORMATS = tuple(EXPORT_FILES)


def write_outputs(
    outcome: SolveOutcome,
    directory: Path,
    outputs: str = OUTPUT_ALL,
    *,
    rate: float | None = None,
    exports: tuple[str, ...] | list[str] = (),
) -> Path:
    """Write the outputs of a solve into ``directory``, the plan first, each set atomically.

    The plan files (plan.json, trajectory.csv; timed_trajectory.csv and timing.json when the plan
    was retimed) are committed first, as soon as they are known: a reader of ``directory`` finds
    the new plan while the figures are drawn, and never a report of another plan (the previous
    run's figures and report are removed with that first commit). Unless ``outputs`` is ``plan``,
    a second commit then installs the same plan files (the same bytes), path.png (and gait.png for
    stratified problems), timing.png, report.md, report.html and, for ``all`` when the problem has
    a ``drawing:`` section, animation.gif. With ``rate`` (Hz), the plan files include
    :data:`SAMPLED_TRAJECTORY_FILE`, the plan sampled at times ``k / rate``
    (:func:`stratopt.simulate.sample_plan`) of the executed motion (:func:`executed_motion`),
    and the files of ``exports`` (:data:`EXPORT_FILES`) of the same samples.

    Raises
    ------
    StratoptError
        ``outputs`` is not one of :data:`OUTPUT_LEVELS`, ``rate`` is not a finite number > 0, or
        ``exports`` names an unknown format or is given without ``rate``.
    """
    from stratopt.errors import StratoptError

    if outputs not in OUTPUT_LEVELS:
        raise StratoptError(f"outputs {outputs!r}: expected one of {', '.join(OUTPUT_LEVELS)}")
    directory = Path(directory)
    plan = outcome.plan
    plan_text = dumps_json(plan.to_dict())
    csv_text = trajectory_csv(outcome)
    # the retimed samples: timed_trajectory.csv (a retiming of its own, not the prescribed one)
    # and the figures; a plan-only run of a prescribed timing needs none
    needs_samples = outcome.retiming is not None and (
        outcome.retiming.mode != "prescribed" or outputs != OUTPUT_PLAN
    )
    traj = retimed_samples(outcome) if needs_samples else None
    timing_text = dumps_json(outcome.retiming.summary()) if outcome.retiming is not None else None
    timed_motion = outcome.motion is not None and outcome.motion.success
    if timed_motion:
        traj = motion_samples(outcome)
        timing_text = dumps_json(finite_or_none(outcome.motion.summary(include_times=False)))
    check_exports(exports, rate)
    sampled_text = None
    export_data: dict[str, bytes | str] = {}
    if rate is not None:
        samples = executed_samples(outcome, rate)
        sampled_text = samples.to_csv()
        export_data = _exports(outcome, samples, exports)

    def write_plan(tmp: Path, timing: bool) -> None:
        write_text_atomic(tmp / "plan.json", plan_text)
        write_text_atomic(tmp / "trajectory.csv", csv_text)
        if sampled_text is not None:
            write_text_atomic(tmp / SAMPLED_TRAJECTORY_FILE, sampled_text)
        for name, data in export_data.items():
            if isinstance(data, bytes):
                write_bytes_atomic(tmp / name, data)
            else:
                write_text_atomic(tmp / name, data)
        if timed_motion:
            write_text_atomic(tmp / "timed_trajectory.csv", traj.to_csv())
            write_text_atomic(tmp / "timing.json", timing_text)
        if timing and outcome.retiming is not None:
            if outcome.retiming.mode != "prescribed":  # as _write_retiming
                write_text_atomic(tmp / "timed_trajectory.csv", traj.to_csv())
            write_text_atomic(tmp / "timing.json", timing_text)

    with atomic_directory(directory) as tmp:
        write_plan(tmp, timing=True)
    if outputs == OUTPUT_PLAN:
        return directory
    from stratopt.forked import ForkedWork
    from stratopt.report.html import write_html_report
    from stratopt.report.plots import plot_gait, plot_path
    from stratopt.report.summary import run_report
    from stratopt.timing.plots import plot_limits

    motion_limits = outcome.motion_limits
    with atomic_directory(directory) as tmp:
        write_plan(tmp, timing=False)  # _write_retiming writes the timing files
        pts = outcome.path.points
        axes = (0, 1) if len(plan.state_names) > 1 else (0, 0)

        def draw_beside() -> None:
            """timing.png and path.png, drawn in a worker process beside the rest (forked)."""
            if outcome.retiming is not None:
                plot_limits(tmp / "timing.png", traj, outcome.retiming.limits, plan.name)
            elif timed_motion:
                plot_limits(tmp / "timing.png", traj, motion_limits, plan.name)
            if timed_motion:  # the motion's points are the described ones, reached by it
                desired = [w.state for w in plan.waypoints]
                reached, kinds = plan.reached, [w.kind for w in plan.waypoints]
            else:
                desired, reached = [p.desired for p in pts], [p.reached for p in pts]
                kinds = [p.kind for p in pts]
            plot_path(
                tmp / "path.png",
                outcome.simulation.samples,
                np.array(plan.x0),
                desired,
                reached,
                kinds,
                axes,
                plan.state_names,
                f"{plan.name}: {plan.status}",
            )

        figures = ["path.png", *(["gait.png"] if outcome.system.contacts else [])]
        if outcome.retiming is not None or timed_motion:
            figures.append("timing.png")
        with ForkedWork(draw_beside, "timing.png and path.png"):
            if outcome.system.contacts:
                plot_gait(
                    tmp / "gait.png",
                    outcome.simulation.times,
                    [s.stratum for s in plan.segments],
                    {n: st.contacts for n, st in outcome.system.strata.items()},
                    list(outcome.system.contacts),
                    {c: (v.label or c) for c, v in outcome.system.contacts.items()},
                    plan.name,
                )
            extra = ""
            if outcome.retiming is not None:
                extra = _write_retiming(outcome, tmp, traj, timing_text, draw=False)
            elif timed_motion:
                extra = motion_section(outcome, motion_limits, traj)
            if outcome.drawing is not None and outputs == OUTPUT_ALL:
                from stratopt.report.animate import animate_outcome

                animate_outcome(outcome, tmp / "animation.gif")
                figures.append("animation.gif")
            write_text_atomic(tmp / "report.md", run_report(outcome, figures) + extra)
        # after the worker: the HTML report embeds the figures
        write_html_report(tmp / "report.md")
    return directory


MOTION_SAMPLE_RATE = 100.0
"""Samples per second of a minimum-time motion's timed_trajectory.csv and timing.png (fewer when
the file would pass :data:`MAX_CSV_ROWS` rows)."""


def executed_motion(outcome: SolveOutcome) -> tuple[list[Segment], HybridSimulation]:
    """What the robot executes: ``(segments, their re-simulation)``.

    The plan itself when it is a timed motion (the minimum-time motion's ramps) or when it was
    not retimed (or only checked, mode prescribed); otherwise the TOPPRA retiming of its path as
    ramp segments (:meth:`RetimingResult.executed_segments`), re-simulated independently here.
    """
    timing = outcome.retiming
    if timing is None or timing.mode == "prescribed":
        return list(outcome.plan.segments), outcome.simulation
    segments = timing.executed_segments()
    sim = HybridSimulator(outcome.system).run(outcome.plan.x0, segments, check=False)
    return segments, sim


def executed_samples(outcome: SolveOutcome, rate: float):
    """The executed motion (:func:`executed_motion`) sampled at ``rate`` Hz
    (:func:`stratopt.simulate.sample_plan`: states, inputs and their derivatives)."""
    segments, sim = executed_motion(outcome)
    plan = outcome.plan
    return sample_plan(outcome.system, segments, sim, plan.state_names, plan.input_names, rate)


def motion_samples(outcome: SolveOutcome):
    """The minimum-time motion sampled for timed_trajectory.csv and timing.png, as a
    :class:`~stratopt.timing.trajectory.TimedTrajectory` (:data:`MOTION_SAMPLE_RATE`)."""
    from stratopt.timing.trajectory import from_samples

    duration = max(outcome.plan.duration, 1e-300)
    rate = min(MOTION_SAMPLE_RATE, (MAX_CSV_ROWS - 1) / duration)
    samples = executed_samples(outcome, rate)
    return from_samples(
        samples, [s.stratum for s in outcome.plan.segments], outcome.simulation.boundary_states
    )


def motion_section(outcome: SolveOutcome, limits: Limits, traj) -> str:
    """The report's section on the minimum-time motion."""
    motion = outcome.motion
    use = traj.utilisation(limits)
    lines = [
        "",
        "## Timed motion (minimum time under actuator limits)",
        "",
        f"Mode `{outcome.plan.info.get('timing', '')}`, timing.motion `continuous`: "
        f"{motion.message}.",
        "",
        f"- duration {outcome.plan.duration:.6g} s ({motion.duration:.6g} s at minimum time), "
        f"{len(motion.phase_durations)} phases, {len(outcome.plan.segments)} ramp segments "
        "(inputs linear in time, continuous; at rest only at the two ends and where an input "
        "must vanish at a switch)",
        f"- NLP: {motion.info.get('variables')} variables, {motion.info.get('constraints')} "
        f"constraints, {motion.iterations} IPOPT iterations (the wall times are in "
        "`stratopt solve --summary`)",
        "- utilisation at 100 Hz samples: "
        + ", ".join(f"{k} {v:.4f}" for k, v in sorted(use.items())),
        "",
        "![limits](timing.png)",
        "",
    ]
    return "\n".join(lines)


def check_exports(
    exports, rate: float | None, option: str = "export", rate_option: str = "rate="
) -> None:
    """Refuse an unknown export format, or an export without a sampling rate (named as the
    caller's ``option`` and ``rate_option``: ``--export`` and ``--rate HZ`` for the CLI)."""
    from stratopt.errors import StratoptError

    unknown = sorted(set(exports) - set(EXPORT_FORMATS))
    if unknown:
        raise StratoptError(
            f"{option} {', '.join(unknown)}: expected one of {', '.join(EXPORT_FORMATS)}"
        )
    if exports and rate is None:
        raise StratoptError(f"{option} needs {rate_option} (the samples it writes)")


def _exports(outcome: SolveOutcome, samples, exports) -> dict[str, bytes | str]:
    """The contents of the export files (:data:`EXPORT_FILES`) of ``samples``."""
    from stratopt.report.joint_trajectory import export_joint_trajectory, joint_trajectory_text

    out: dict[str, bytes | str] = {}
    for fmt in dict.fromkeys(exports):
        name = EXPORT_FILES[fmt]
        if fmt == "npz":
            out[name] = samples.to_npz()
        elif fmt == "json":
            out[name] = dumps_json(samples.to_dict())
        else:
            data = export_joint_trajectory(samples, outcome.system, outcome.drawing)
            out[name] = joint_trajectory_text(data, "json" if fmt == "ros-json" else "yaml")
    return out


def path_gap(outcome: SolveOutcome, traj) -> float:
    """Max |x_retimed - x_plan| over the waypoints (the geometric path must be unchanged)."""
    sim = outcome.simulation.boundary_states
    return max(
        (
            float(np.max(np.abs(traj.boundary_states[w.segment_end] - sim[w.segment_end])))
            for w in outcome.plan.waypoints
        ),
        default=0.0,
    )


def retimed_samples(outcome: SolveOutcome):
    """The retimed trajectory sampled as in timed_trajectory.csv.

    ``outcome.samples_per_segment`` samples per segment, fewer when the file would pass
    :data:`MAX_CSV_ROWS` rows (at least 2: the segment's ends). The states are those of the
    plan's independent re-simulation (``outcome.simulation``'s dense output) at the retimed arc
    (:meth:`stratopt.timing.retime.RetimingResult.sample`), not a second integration.
    """
    plan = outcome.plan
    per_segment = max(
        2, min(outcome.samples_per_segment, MAX_CSV_ROWS // max(1, len(plan.segments)))
    )
    return outcome.retiming.sample(
        n_per_segment=per_segment, x0=np.array(plan.x0), simulation=outcome.simulation
    )


def _worst(violation: dict[str, float]) -> str:
    """The largest relative violation as the report prints it (an impulse is "unbounded")."""
    worst = max(violation.values(), default=0.0)
    if math.isinf(worst):
        unbounded = sorted(k for k, v in violation.items() if math.isinf(v))
        return f"unbounded ({_group_names(unbounded)}: velocity jumps, marked in timing.png)"
    return f"{worst:.2e}"


def _write_retiming(
    outcome: SolveOutcome,
    tmp: Path,
    traj=None,
    timing_text: str | None = None,
    draw: bool = True,
) -> str:
    """timed_trajectory.csv, timing.json and (``draw``) timing.png; returns the report's timing
    section.

    ``traj``: the samples of :func:`retimed_samples`, ``timing_text``: timing.json's text, when
    the caller already has them; ``draw=False`` when the caller draws timing.png itself.
    """
    from stratopt.timing.compare import compare_uniform_scaling
    from stratopt.timing.plots import plot_limits

    timing = outcome.retiming
    plan = outcome.plan
    x0 = np.array(plan.x0)
    if traj is None:
        traj = retimed_samples(outcome)
    if timing.mode != "prescribed":
        # in prescribed mode the timing is the plan's own (trajectory.csv); only the check is new
        write_text_atomic(tmp / "timed_trajectory.csv", traj.to_csv())
    if timing_text is None:
        timing_text = dumps_json(timing.summary())
    write_text_atomic(tmp / "timing.json", timing_text)
    if draw:
        plot_limits(tmp / "timing.png", traj, timing.limits, plan.name)
    violation = traj.max_relative_violation(timing.limits)
    lines = [
        "",
        "## Timing under actuator limits",
        "",
        f"Mode `{timing.mode}`: {timing.status} - {timing.message}",
        "",
        f"- total duration {timing.total_duration:.6g} s (planned {timing.planned_duration:.6g} s); "
        f"largest relative limit violation at dense samples: {_worst(violation)}",
        f"- the retimed states are the independent re-simulation's dense output at the retimed "
        f"arc length s(t) (a retiming keeps the path); largest state difference at the "
        f"waypoints between the two (the time map's boundaries): {path_gap(outcome, traj):.2e}",
    ]
    if timing.mode != "prescribed":
        cmp = compare_uniform_scaling(
            plan.segments,
            outcome.system,
            timing.limits,
            x0=x0,
            time_optimal=timing if timing.mode == "time_optimal" else None,
        )
        lines += [
            "",
            *cmp.table_markdown(
                "planned (LS, unit inputs or prescribed)", "acceleration unbounded at corners"
            ),
        ]
    lines += ["", timing.table_markdown(max_rows=REPORT_TIMING_ROWS), ""]
    return "\n".join(lines)
