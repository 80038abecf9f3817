"""The Python API: load a model once, plan goal after goal, check, refine, retime and save plans.

The face exported by :mod:`stratopt` (``stratopt.load_problem``, ``stratopt.load_run``,
``stratopt.Planner``, ``stratopt.PlanResult``, ``stratopt.SimulationCheck``). It is a thin layer
over the ``solve`` pipeline (:mod:`stratopt.pipeline`): the command line and this module run the
same functions, so a :meth:`Planner.plan` of a run's own waypoints gives the plan ``stratopt solve``
writes, byte for byte, and :meth:`PlanResult.save` writes the files the command writes.

What :class:`Planner` builds once (:func:`stratopt.pipeline.compile_run`): the stratified system
(symbolic brackets and compiled dynamics, from the disk cache when present), the
Lafferriere-Sussmann planner on the bottom stratified system of the start (P. Hall basis, formal
ODE of the chosen order) and the gait executor (compiled flows of every stratum). Every
:meth:`Planner.plan` then only runs LS iterations, the multi-point segmenter, the time scaling, the
optional refinement, the retiming and the independent re-simulation.

Example
-------
>>> import stratopt
>>> planner = stratopt.Planner(stratopt.load_run("configs/unicycle.yaml"))
>>> plan = planner.plan([0.0, 1.0, 0.0])          # x, y, th
>>> plan.status, float(plan.errors.max()) < 1e-9
('converged', True)
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stratopt.config.constraints import build_constraints, build_cost_terms, check_run_points
from stratopt.config.kind import is_relocation_run
from stratopt.config.model_record import DICT_SOURCE, problem_from_dict, problem_from_sympy
from stratopt.config.problem import ProblemSpec
from stratopt.config.problem import load_problem as _load_problem_file
from stratopt.config.relocation import RelocationRun
from stratopt.config.relocation import load_run as _load_relocation_run
from stratopt.config.run import RunSpec, WaypointSpec
from stratopt.config.run import load_run as _load_run_file
from stratopt.config.schema import (
    ConstraintsOptions,
    GaitOptions,
    OutputOptions,
    PlannerOptions,
    RefineOptions,
    SegmenterOptions,
    TimingOptions,
)
from stratopt.errors import StratoptError
from stratopt.examples import resolve as resolve_example
from stratopt.expr import ExpressionError
from stratopt.pipeline import (
    RESIMULATION_AGREEMENT,
    CompiledModel,
    SolveOutcome,
    compile_run,
    executed_samples,
    finish_solve,
    problem_limits,
    solve_run,
    write_outputs,
)
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation, HybridSimulator, SampledTrajectory

__all__ = [
    "PlanResult",
    "Planner",
    "Problem",
    "SampledTrajectory",
    "SimulationCheck",
    "load_problem",
    "load_run",
    "problem_from_dict",
    "problem_from_sympy",
]

Problem = ProblemSpec
"""A loaded problem (:class:`stratopt.config.ProblemSpec`): ``Problem.from_dict(...)``,
``Problem.from_sympy(...)``, or :func:`load_problem` of a file."""

API_WRITER = "stratopt Python API"
"""The writer recorded in the output marker of :meth:`PlanResult.save`."""
_TIME_KEY = "t"
_SECTIONS: dict[str, type] = {
    "planner": PlannerOptions,
    "segmenter": SegmenterOptions,
    "gait": GaitOptions,
    "refine": RefineOptions,
    "timing": TimingOptions,
    "constraints": ConstraintsOptions,
}


def load_problem(
    source: str | os.PathLike[str] | Mapping[str, Any],
    parameters: Mapping[str, float] | None = None,
) -> ProblemSpec:
    """Load and check a problem: a YAML file (``problems/*.yaml``) or the same content as a dict.

    Parameters
    ----------
    source : str, path-like or mapping
        The problem file, the name of a bundled problem (``"hexapod"``, ``"unicycle"``: the
        files of ``problems/``, shipped with the package; a file of that path wins), or a
        mapping with the file's keys (``states``, ``inputs``, ``dynamics``
        or ``strata``/``contacts``, ``parameters``, ``limits``...). Expressions are strings parsed
        by stratopt's safe parser (never ``eval``).
    parameters : mapping of str to float, optional
        Parameter values replacing the problem's (``{"l": 0.3}``); parameters defined by
        expressions of overridden ones are re-evaluated.

    Returns
    -------
    ProblemSpec
        The problem, expressions over real symbols, the parameter values applied.

    Raises
    ------
    StratoptError
        A :class:`stratopt.config.ConfigError` naming the file (``<dict>`` for a mapping), the line
        and the field of the first problem; an unknown or non-finite parameter.
    """
    if isinstance(source, Mapping):
        problem = problem_from_dict(source)
    elif isinstance(source, (str, os.PathLike)) and not isinstance(source, bytes):
        problem = _load_problem_file(resolve_example(source, "problems"))
    else:
        raise StratoptError(
            f"load_problem: expected a path or a mapping, got {type(source).__name__}"
        )
    if parameters:
        return _with_parameters(problem, parameters)
    return problem


def _with_parameters(problem: ProblemSpec, parameters: Mapping[str, float]) -> ProblemSpec:
    unknown = [name for name in parameters if name not in problem.parameters]
    if unknown:
        known = ", ".join(problem.parameters) or "(none)"
        raise StratoptError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))}; the problem's parameters "
            f"are: {known}"
        )
    for name, value in parameters.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise StratoptError(f"parameter {name!r}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise StratoptError(f"parameter {name!r}: expected a finite number, got {value!r}")
    try:
        return problem.with_parameters(parameters)
    except ExpressionError as exc:
        raise StratoptError(f"cannot re-evaluate the problem's parameters: {exc}") from None


def load_run(path: str | os.PathLike[str]) -> RunSpec | RelocationRun:
    """Load and check a run config (``configs/*.yaml``) and the problem it names.

    Parameters
    ----------
    path : str or path-like
        The YAML file, or the name of a bundled run (``"hexapod_constant"``,
        ``"compare/unicycle"``: the files of ``configs/``, shipped with the package; a file of
        that path wins).

    Returns
    -------
    RunSpec or RelocationRun
        A stratified run (:class:`~stratopt.config.run.RunSpec`): problem (with the config's
        ``parameters:`` overrides), start, waypoints and the options of every stage;
        :class:`Planner` takes it. A finger-relocation run (its problem has a ``manipulation:``
        section, e.g. ``"stair_climb"``, ``"regrasp"``):
        :class:`~stratopt.config.relocation.RelocationRun`, the model, start, goal, options and
        the ``refine:``/``timing:`` post-processing, as ``stratopt solve`` plans it
        (:func:`stratopt.relocation.run_relocation`); :class:`Planner` refuses it.

    Raises
    ------
    StratoptError
        A :class:`stratopt.config.ConfigError` naming the file, line and field.
    """
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise StratoptError(
            f"load_run: path must be a file path (str or os.PathLike), got {type(path).__name__}"
        )
    resolved = resolve_example(path, "configs")
    if is_relocation_run(resolved):
        return _load_relocation_run(resolved)
    return _load_run_file(resolved)


@dataclasses.dataclass(frozen=True)
class SimulationCheck:
    """The independent re-simulation of a plan (:meth:`PlanResult.simulate`).

    Attributes
    ----------
    gap : float
        :math:`\\max_k \\|x_\\mathrm{sim}(t_k) - x_\\mathrm{plan}(t_k)\\|_\\infty` over the waypoints
        :math:`k`, between the re-simulated states and the plan's reached states.
    errors : ndarray (K,)
        :math:`\\|x_\\mathrm{sim}(t_k) - x^\\ast_k\\|_2`: distance of the re-simulated state to each
        desired waypoint :math:`x^\\ast_k`.
    violations : list of str
        Failed hybrid checks (a contact off its level set, a switch between non-adjacent strata).
    tolerance : float
        The largest gap accepted by :attr:`ok`.
    simulation : HybridSimulation
        Boundary states, times and samples of every segment.
    """

    gap: float
    errors: np.ndarray
    violations: list[str]
    tolerance: float
    simulation: HybridSimulation

    @property
    def ok(self) -> bool:
        """No hybrid violation and ``gap <= tolerance`` (``stratopt simulate`` exits 0)."""
        return not self.violations and self.gap <= self.tolerance


class PlanResult:
    """A plan and how it was found: what :meth:`Planner.plan` returns.

    Like SciPy's ``OptimizeResult``: read :attr:`status`, :attr:`message` and :attr:`errors`
    before using :attr:`segments`. The plan is a sequence of segments, each a stratum held for a
    ``duration`` with constant inputs ``u`` (in :attr:`input_names` order); simulating them from
    :attr:`x0` with the problem's dynamics reaches :attr:`states` at the waypoints.

    Attributes
    ----------
    plan : stratopt.plan.Plan
        The plan as written to plan.json.
    outcome : stratopt.pipeline.SolveOutcome
        Everything the solve produced (path details, re-simulation, retiming, refinement).
    wall_time : float
        Seconds :meth:`Planner.plan` (or :meth:`refine`, :meth:`retime`) took, checks included.
    """

    def __init__(
        self, outcome: SolveOutcome, planner: Planner, run: RunSpec, wall_time: float
    ) -> None:
        self.outcome = outcome
        self.plan = outcome.plan
        self.wall_time = float(wall_time)
        self._planner = planner
        self._run = run
        self._timeline = None

    def __repr__(self) -> str:
        return (
            f"PlanResult(name={self.plan.name!r}, status={self.status!r}, "
            f"segments={len(self.segments)}, max_error={self.max_error:.3g}, "
            f"duration={self.duration:.6g})"
        )

    @property
    def status(self) -> str:
        """``converged``, ``partial``, ``not_converged``, ``refine_failed`` or ``invalid``."""
        return self.plan.status

    @property
    def success(self) -> bool:
        """The plan converged (every waypoint within the tolerance, hybrid checks passed)."""
        return self.plan.status == "converged"

    @property
    def message(self) -> str:
        """What happened, in one line (as printed by ``stratopt solve``)."""
        return self.plan.message

    @property
    def segments(self) -> list[Segment]:
        """The segments ``(stratum, duration, u, label)`` in time order."""
        return list(self.plan.segments)

    @property
    def waypoints(self) -> list:
        """The waypoints of the path: desired state, time, ``kind`` (``described`` for the goals
        given, ``inserted`` for the segmenter's) and ``segment_end`` (index into
        :attr:`boundary_states` of the state where it is reached)."""
        return list(self.plan.waypoints)

    @property
    def goals(self) -> np.ndarray:
        """Desired states :math:`x^\\ast_k` of the waypoints, shape (K, n)."""
        return np.array([w.state for w in self.plan.waypoints], dtype=float)

    @property
    def states(self) -> np.ndarray:
        """Reached states :math:`x(t_k)` at the waypoints, shape (K, n)."""
        return np.array(self.plan.reached, dtype=float)

    @property
    def errors(self) -> np.ndarray:
        """:math:`\\|x(t_k) - x^\\ast_k\\|_2` at every waypoint, shape (K,)."""
        return np.array(self.plan.errors, dtype=float)

    @property
    def described_errors(self) -> np.ndarray:
        """:attr:`errors` at the goals given (the ``described`` waypoints) only."""
        return np.array(
            [
                e
                for w, e in zip(self.plan.waypoints, self.plan.errors, strict=True)
                if w.kind == "described"
            ],
            dtype=float,
        )

    @property
    def max_error(self) -> float:
        """The largest of :attr:`described_errors` (0 for no waypoint)."""
        errors = self.described_errors
        return float(errors.max()) if errors.size else 0.0

    @property
    def boundary_states(self) -> np.ndarray:
        """States at the start and at the end of every segment (independent re-simulation),
        shape (N+1, n)."""
        return np.array(self.outcome.simulation.boundary_states, dtype=float)

    @property
    def x0(self) -> np.ndarray:
        """The start state."""
        return np.array(self.plan.x0, dtype=float)

    @property
    def duration(self) -> float:
        """How long the executed motion takes, in seconds: the retimed duration when the plan
        was retimed (:meth:`retime`, ``timing.mode time_optimal`` or ``duration``), else
        :math:`\\sum_i \\tau_i` of :attr:`segments` (a minimum-time motion's segments are
        already timed). :attr:`planned_duration` is the plan's own."""
        return self.outcome.duration

    @property
    def planned_duration(self) -> float:
        """:math:`\\sum_i \\tau_i` of :attr:`segments`, before any TOPPRA retiming."""
        return self.plan.duration

    @property
    def motion(self):
        """The minimum-time motion (:class:`stratopt.motion.MotionResult`: ``duration``,
        ``check``, ``summary()``) when the run timed one (``timing.mode time_optimal`` or
        ``duration`` with limits, or ``refine.objective time``), else None. On success its
        ramp segments are :attr:`segments`."""
        return self.outcome.motion

    @property
    def state_names(self) -> list[str]:
        return list(self.plan.state_names)

    @property
    def input_names(self) -> list[str]:
        return list(self.plan.input_names)

    @property
    def warnings(self) -> list[str]:
        """Warnings of the model and of this solve (as ``stratopt solve`` prints them)."""
        return list(self.outcome.warnings)

    @property
    def timing(self):
        """The retiming under the problem's limits (:class:`stratopt.timing.RetimingResult`), or
        None (no limits declared, or ``timing.mode computed``)."""
        return self.outcome.retiming

    @property
    def constraints(self):
        """The dense check of the run's constraints and cost terms on the independent
        re-simulation (:class:`stratopt.refine.constraints.ConstraintCheck`: ``violated``,
        ``counts`` per constraint, ``minimum`` of each ``g``, ``costs``), or None when the run
        has neither. At least 50 samples per segment; the plan's :attr:`message` names every
        violated constraint."""
        return self.outcome.constraints

    # -- the plan as a function of time (issue 29) -------------------------------------------

    @property
    def timeline(self):
        """The plan's motion on its own clock (:class:`stratopt.report.timeline.Timeline`),
        from the independent re-simulation of its segments (its DOP853 dense output)."""
        if self._timeline is None:
            from stratopt.report.timeline import Timeline

            sim = self.outcome.simulation
            if len(sim.flows) != len(self.plan.segments):  # a simulation of other segments
                sim = self._planner.simulator.run(self.plan.x0, self.plan.segments, check=False)
            self._timeline = Timeline(self.plan.segments, sim)
        return self._timeline

    def at(self, t):
        """The state and the inputs at time(s) ``t``, seconds from the start (vectorised).

        Segment :math:`i` is in force on :math:`t_i \\le t < t_{i+1}` (the end time: the last
        segment); :math:`x(t)` is the independent re-simulation of the segments from :attr:`x0`
        (SciPy DOP853, rtol = atol = 1e-12, its dense output), :math:`u(t)` the segment's inputs,
        ramps (``u_end``) included. The clock is the plan's own (:attr:`planned_duration`).

        Parameters
        ----------
        t : float or array-like
            Times in :math:`[0, T]`.

        Returns
        -------
        stratopt.report.timeline.PlanState
            ``t``, ``x`` (``(n,)`` or ``(K, n)``), ``u``, ``segment`` and ``stratum``.

        Raises
        ------
        StratoptError
            A time that is not finite or lies outside :math:`[0, T]`.
        """
        return self.timeline.at(t)

    def __len__(self) -> int:
        """The number of segments."""
        return len(self.plan.segments)

    def __bool__(self) -> bool:
        """Always true, as before results had a length: test :attr:`success`, not the result."""
        return True

    def __iter__(self):
        """The segments in time order."""
        return iter(self.plan.segments)

    def __getitem__(self, key):
        """``plan[i]``: segment ``i`` as a :class:`stratopt.report.timeline.PlanPiece` (its
        ``segment``, ``t0``, ``t1``, ``x0``, ``at(t)``); ``plan[a:b]``: segments ``a .. b-1``."""
        return self.timeline.piece(key)

    def plot_path(self, axes: tuple[int, int] | tuple[str, str] = (0, 1)):
        """The path in two coordinates (indices or state names) with the described, reached and
        inserted points: a :class:`matplotlib.figure.Figure` (not shown, not saved)."""
        from stratopt.report.plots import path_figure

        i, j = (self._state_index(a) for a in axes)
        tl = self.timeline
        samples = _timeline_samples(tl)
        return path_figure(
            samples,
            self.x0,
            list(self.goals),
            list(self.states),
            [w.kind for w in self.waypoints],
            (i, j),
            self.state_names,
            self.plan.name,
        )

    def plot_states(self):
        """Every state against time, the switches marked: a matplotlib Figure."""
        from stratopt.report.plots import states_figure

        tl = self.timeline
        return states_figure(_timeline_samples(tl), tl.times, self.state_names, self.plan.name)

    def plot_inputs(self):
        """Every input against time (steps and ramps as executed): a matplotlib Figure."""
        from stratopt.report.plots import inputs_figure

        tl = self.timeline
        return inputs_figure(tl.times, tl.segments, self.input_names, self.plan.name)

    def plot_strata(self):
        """The strata timeline (one row per stratum; for contacts, the gait): a Figure."""
        from stratopt.report.plots import strata_figure

        tl = self.timeline
        return strata_figure(tl.times, [s.stratum for s in tl.segments], self.plan.name)

    def plot_errors(self):
        """The error at every waypoint (log scale), described and inserted: a Figure."""
        from stratopt.report.plots import errors_figure

        return errors_figure(self.errors, [w.kind for w in self.waypoints], self.plan.name)

    def _state_index(self, axis: int | str) -> int:
        names = self.state_names
        if isinstance(axis, str):
            if axis not in names:
                raise StratoptError(f"unknown state {axis!r}; the states are {', '.join(names)}")
            return names.index(axis)
        if isinstance(axis, bool) or not isinstance(axis, int) or not 0 <= axis < len(names):
            raise StratoptError(f"state index {axis!r}: expected 0 .. {len(names) - 1}")
        return axis

    def simulate(
        self, tolerance: float = RESIMULATION_AGREEMENT, *, fresh: bool = False
    ) -> SimulationCheck:
        """Re-simulate the plan independently (DOP853, rtol 1e-12) with the hybrid checks.

        What ``stratopt simulate`` does: the segments are integrated from :attr:`x0` with the
        problem's dynamics (not the planner's compiled flows) and the states at the segment ends
        compared with the plan's reached states. Every plan was re-simulated so when it was made
        (:class:`~stratopt.simulate.HybridSimulator`, checks included): that simulation of these
        segments is reused, one verification per plan; ``fresh=True`` integrates them again.

        Parameters
        ----------
        tolerance : float, optional
            Largest gap accepted by :attr:`SimulationCheck.ok` (default 1e-9).
        fresh : bool, optional
            Integrate again instead of reusing the plan's own re-simulation.

        Returns
        -------
        SimulationCheck
        """
        _positive("tolerance", tolerance)
        sim = self.outcome.simulation
        if fresh or not _simulates(sim, self.plan):
            sim = self._planner.simulator.run(self.plan.x0, self.plan.segments)
        gaps = [
            float(np.max(np.abs(sim.boundary_states[w.segment_end] - np.asarray(r))))
            for w, r in zip(self.plan.waypoints, self.plan.reached, strict=True)
        ]
        errors = np.array(
            [
                float(np.linalg.norm(sim.boundary_states[w.segment_end] - np.asarray(w.state)))
                for w in self.plan.waypoints
            ]
        )
        return SimulationCheck(
            max(gaps, default=0.0), errors, list(sim.violations), float(tolerance), sim
        )

    def sample(self, rate: float) -> SampledTrajectory:
        """Sample the executed motion at ``rate`` Hz: times ``k / rate`` from 0 to :attr:`duration`.

        The executed motion is the plan itself, or, when it was retimed (:meth:`retime`), the
        retimed motion (TOPPRA's profiles as ramp segments). Each sample is the state of an
        independent re-simulation (SciPy DOP853, rtol = atol = 1e-12) at its time, from its dense
        output, with the inputs, their rates and the state rates and accelerations
        (:class:`~stratopt.simulate.SampledTrajectory`); time stamps strictly increase and the
        motion's end is the last sample.

        Parameters
        ----------
        rate : float
            Samples per second, > 0.

        Returns
        -------
        SampledTrajectory
        """
        return executed_samples(self.outcome, rate)  # it checks rate

    def refine(self, **options: Any) -> PlanResult:
        """Refine this plan with CasADi/IPOPT on its own stratum sequence (warm start: the plan).

        The LS path of this result is kept (no LS iteration is rerun); the refinement, the
        re-simulation and the retiming run as ``refine: {enabled: true, ...}`` in the run config
        would run them: a config solved without refinement and then refined here gives the plan
        of the same config with ``refine.enabled: true``.

        Parameters
        ----------
        constraints : mapping, optional
            Fields of the config's ``constraints:`` section replacing the run's
            (``{"state_bounds": {"phi": [-1.2, 1.2]}, "path": [{"name": "pole", "expr":
            "(x-1)**2 + (y-0.5)**2 - 0.3**2"}]}``): enforced at every node of the NLP, checked
            densely on the re-simulation (:attr:`constraints`).
        **options
            Fields of the config's ``refine:`` section (``intervals_per_segment=2``,
            ``objective="effort"``, ``cost=[{"expr": "phi**2", "weight": 0.1}]``); the others
            keep the run's values.

        Returns
        -------
        PlanResult
            A new result; this one is unchanged. Its :attr:`status` is ``refine_failed`` when
            IPOPT failed (the LS plan is kept).

        Raises
        ------
        StratoptError
            Invalid options; a start or goal that violates a constraint
            (:class:`stratopt.refine.constraints.ConstraintError`).
        """
        t0 = time.perf_counter()
        run = self._run
        if "constraints" in options:
            update = options.pop("constraints")
            if not isinstance(update, Mapping):
                raise StratoptError(
                    f"refine: constraints= must be a mapping of fields, got {type(update).__name__}"
                )
            run = dataclasses.replace(run, constraints=_section(run, "constraints", update))
        section = _section(run, "refine", {"enabled": True, **options})
        run = dataclasses.replace(run, refine=section)
        o = self.outcome
        timings = {k: v for k, v in o.timings.items() if k in ("setup", "planning")}
        model = self._planner.model
        check_run_points(run, model.system, np.asarray(run.start, dtype=float))
        outcome = finish_solve(
            run,
            model,
            o.path,
            list(o.elements),
            list(model.warnings),
            timings,
            previous=(list(o.plan.segments), o.simulation),
        )
        outcome.allow_violations = o.allow_violations
        return PlanResult(outcome, self._planner, run, time.perf_counter() - t0)

    def retime(
        self,
        mode: str = "time_optimal",
        duration: float | None = None,
        motion: str = "continuous",
    ) -> PlanResult:
        """Time the plan under the problem's actuator limits.

        ``time_optimal`` is the fastest timing with :math:`|u_j| \\le v_j^{\\max}`,
        :math:`|\\dot u_j| \\le a_j^{\\max}`; ``duration`` stretches it to ``duration`` seconds
        in all (``t -> k t``, the limits still hold); ``prescribed`` checks the plan's own timing.
        With ``motion="continuous"`` (the default) the timed motion is the minimum-time motion
        with continuous inputs (:mod:`stratopt.motion`): through the described points on the
        plan's stratum sequence, at rest only at the two ends and where an input must vanish
        at a switch; its ramps become the new result's :attr:`segments`. With
        ``motion="segments"`` it is TOPPRA on the plan's own path (what ``stratopt retime``
        does), every segment run rest to rest: :attr:`segments` stay, :attr:`timing` is the
        retiming and :attr:`duration`, :meth:`sample` and :meth:`save` use the retimed motion.

        Parameters
        ----------
        mode : {"time_optimal", "duration", "prescribed"}
        duration : float, optional
            Total duration in seconds, for (and only for) ``mode="duration"``.
        motion : {"continuous", "segments"}

        Returns
        -------
        PlanResult
            A new result; this one is unchanged.

        Raises
        ------
        StratoptError
            Unknown mode or motion, a duration given or missing, a problem without ``limits:``,
            a duration below the minimum time, or TOPPRA asked to retime a timed motion.
        """
        if motion not in ("continuous", "segments"):
            raise StratoptError(f"retime: motion {motion!r}: expected 'continuous' or 'segments'")
        from stratopt.timing import MODES
        from stratopt.timing import retime as retime_segments

        if mode not in MODES:
            raise StratoptError(f"retime: mode {mode!r}: expected one of {', '.join(MODES)}")
        if mode == "duration":
            if duration is None:
                raise StratoptError("retime: mode 'duration' needs duration=T (seconds)")
            _positive("duration", duration)
        elif duration is not None:
            raise StratoptError(f"retime: duration applies only to mode 'duration', not {mode!r}")
        limits = problem_limits(self._run)
        if limits is None:
            raise StratoptError(
                f"{self._run.problem_path}: no 'limits:' section (velocity/acceleration per "
                f"input); retiming needs actuator limits"
            )
        t0 = time.perf_counter()
        if motion == "continuous" and mode != "prescribed":
            update = {"mode": mode, "duration": duration, "motion": "continuous"}
            run = dataclasses.replace(
                self._run, timing=_section(self._run, "timing", {**update, "per_waypoint": False})
            )
            o = self.outcome
            timings = {k: v for k, v in o.timings.items() if k in ("setup", "planning")}
            model = self._planner.model
            outcome = finish_solve(
                run, model, o.path, list(o.elements), list(model.warnings), timings
            )
            outcome.allow_violations = o.allow_violations
            return PlanResult(outcome, self._planner, run, time.perf_counter() - t0)
        if any(s.is_ramp for s in self.plan.segments):
            raise StratoptError(
                "retime: this plan is already a timed motion (ramp segments); TOPPRA retimes a "
                "plan of constant-input segments (retime the result of plan(), or use "
                "motion='continuous')"
            )
        own = self.outcome.simulation  # the plan's re-simulation: state-rate samples from it
        result = retime_segments(
            self.plan.segments,
            self._planner.system,
            limits,
            mode,
            duration=duration,
            x0=self.x0,
            simulation=own if _simulates(own, self.plan) else None,
        )
        info = {**self.plan.info, "retiming": result.summary()}
        plan = dataclasses.replace(self.plan, info=info)
        outcome = dataclasses.replace(self.outcome, plan=plan, retiming=result)
        return PlanResult(outcome, self._planner, self._run, time.perf_counter() - t0)

    def save(
        self,
        directory: str | os.PathLike[str],
        *,
        outputs: str = "all",
        force: bool = False,
        rate: float | None = None,
    ) -> Path:
        """Write the files ``stratopt solve`` writes, atomically, into ``directory``.

        plan.json, trajectory.csv, path.png (gait.png for stratified problems), report.md,
        report.html, the timing files when the plan was retimed, animation.gif when the problem
        has a ``drawing:`` section. The plan's ``problem`` path is written relative to
        ``directory`` (as the command writes it). The directory's previous content is replaced
        only if stratopt wrote it (its marker file), or with ``force=True``. ``outputs`` is
        ``plan`` (the plan files only), ``report`` (no animation) or ``all``, as ``solve
        --outputs``; the plan files are committed first in every case. ``rate`` (Hz) adds
        sampled_trajectory.csv (:meth:`sample`), as ``solve --rate``.

        Returns
        -------
        Path
            ``directory``.

        Raises
        ------
        stratopt.io.OutputRefusedError
            ``directory`` holds files stratopt did not write, and not ``force``.
        """
        from stratopt.io import check_output_claim, output_policy

        target = Path(directory)
        problem = self._run.problem_path
        rel = (
            os.path.relpath(problem, target.resolve()) if problem is not None else self.plan.problem
        )
        outcome = dataclasses.replace(
            self.outcome, plan=dataclasses.replace(self.plan, problem=rel)
        )
        inputs = [p for p in (self._run.path, problem) if p is not None]
        with output_policy(force=force, command=API_WRITER, inputs=inputs):
            check_output_claim(target)
            return write_outputs(outcome, target, outputs, rate=rate)


PLOT_SAMPLES_PER_SEGMENT = 20
"""Times per segment of the figures of :class:`PlanResult` (the dense output between them)."""


def _timeline_samples(timeline) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(t, x)`` per segment, :data:`PLOT_SAMPLES_PER_SEGMENT` times each."""
    out = []
    for i, seg in enumerate(timeline.segments):
        tau = np.linspace(0.0, seg.duration, PLOT_SAMPLES_PER_SEGMENT)
        out.append((timeline.times[i] + tau, timeline.simulation.flows[i](tau)))
    return out


def _simulates(sim: HybridSimulation | None, plan) -> bool:
    """``sim`` is a checked re-simulation (samples, dense output) of ``plan``'s segments from its
    start: the one :func:`stratopt.pipeline.finish_solve` made of the plan it returned."""
    if sim is None or len(sim.boundary_states) != len(plan.segments) + 1:
        return False
    if not sim.has_dense_output(len(plan.segments)):
        return False  # an end-states-only simulation
    times = np.concatenate([[0.0], np.cumsum([s.duration for s in plan.segments])])
    return bool(
        np.array_equal(sim.boundary_states[0], np.asarray(plan.x0, dtype=float))
        and np.allclose(sim.times, times, rtol=0.0, atol=1e-12 * max(1.0, float(times[-1])))
    )


def _positive(name: str, value: Any) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not value > 0
        or not (math.isfinite(value))
    ):
        raise StratoptError(f"{name} must be a finite number > 0, got {value!r}")


def _section(run: RunSpec, name: str, update: Mapping[str, Any]):
    """The run's ``name`` section with the fields of ``update`` replaced, validated; the fields
    neither the config nor ``update`` set stay unset (defaults that depend on other choices,
    such as the lift clearance of a non-closeness objective, still apply)."""
    from pydantic import ValidationError

    cls = _SECTIONS[name]
    current = getattr(run, name)
    try:
        return cls.model_validate(
            {**current.model_dump(exclude_unset=True), **dict(update)},  # unset stays unset
            context={"parameters": dict(run.problem.parameters)},
        )
    except ValidationError as exc:
        details = "; ".join(
            f"{name}.{'.'.join(map(str, e['loc']))}: {e['msg']}"
            if e["loc"]
            else f"{name}: {e['msg']}"
            for e in exc.errors()
        )
        raise StratoptError(f"invalid {name} options: {details}") from None


class Planner:
    """A compiled model that plans goal after goal without rebuilding anything.

    Built once from a run (:func:`load_run`) or a problem (:func:`load_problem`, then ``start``
    is required): the stratified system, the Lafferriere-Sussmann planner on the bottom
    stratified system of the start, the gait executor and the independent simulator. Each
    :meth:`plan` solves

    .. math:: \\dot x = \\sum_i g_i(x)\\, u_i, \\quad x(0) = x_0, \\quad x(t_k) = x^\\ast_k

    through the goals :math:`x^\\ast_k` with the run's options, exactly as ``stratopt solve``.

    Parameters
    ----------
    source : RunSpec, ProblemSpec, str or path-like
        A loaded run, a loaded problem, or the path of a run config.
    start : array-like or mapping, optional
        The start state (default: the run's). Required for a problem. Every later plan must start
        on the same bottom stratum (the planner is built on it).
    name : str, optional
        Name of the plans (default: the run's, or the problem's).
    planner, segmenter, gait, refine, timing, constraints : mapping, optional
        Fields replacing those of the run's sections (the keys of the YAML reference), e.g.
        ``timing={"mode": "computed"}``, ``planner={"tolerance": 1e-6}``,
        ``constraints={"state_bounds": {"phi": [-1.2, 1.2]}}`` (state and input bounds, path
        constraints ``g(x) >= 0``: enforced by the refinement at every node, checked densely on
        the re-simulation of every plan), ``refine={"cost": [{"expr": "phi**2", "weight":
        0.1}]}`` (extra cost terms).

    Attributes
    ----------
    run : RunSpec
        The run the planner was built for (the options in force).
    model : stratopt.pipeline.CompiledModel
        System, warnings, LS planner and gait executor.
    simulator : HybridSimulator
        The independent DOP853 simulator of :meth:`PlanResult.simulate`.
    build_time : float
        Seconds the model took to build (or to load from the cache).
    """

    def __init__(
        self,
        source: RunSpec | ProblemSpec | str | os.PathLike[str],
        *,
        start: Sequence[float] | Mapping[str, float] | np.ndarray | None = None,
        name: str | None = None,
        **options: Mapping[str, Any],
    ) -> None:
        if isinstance(source, (str, os.PathLike)):
            source = load_run(source)
        if isinstance(source, ProblemSpec):
            if start is None:
                raise StratoptError("Planner(problem): give start= (the start state)")
            run = _run_of_problem(source, name)
        elif isinstance(source, RunSpec):
            run = source if name is None else dataclasses.replace(source, name=name)
        elif isinstance(source, RelocationRun):
            raise StratoptError(
                f"Planner: {source.name!r} is a finger-relocation run (its problem has a "
                f"manipulation: section); plan it with `stratopt solve` or "
                f"stratopt.relocation.run_relocation"
            )
        else:
            raise StratoptError(
                f"Planner: expected a run (load_run), a problem (load_problem) or a path, got "
                f"{type(source).__name__}"
            )
        unknown = sorted(set(options) - set(_SECTIONS))
        if unknown:
            raise StratoptError(
                f"Planner: unknown option(s) {', '.join(unknown)}; expected "
                f"{', '.join(_SECTIONS)} (each a mapping of that section's fields)"
            )
        updates = {}
        for key, update in options.items():
            if not isinstance(update, Mapping):
                raise StratoptError(
                    f"Planner: {key}= must be a mapping of fields, got {type(update).__name__}"
                )
            updates[key] = _section(run, key, update)
        run = dataclasses.replace(run, **updates)
        build_constraints(run.constraints, run.problem)  # names and expressions, before any plan
        build_cost_terms(run.refine.cost, run.problem)
        if start is not None:
            x0 = _state(run, start, np.asarray(run.start, dtype=float), "start")
            run = dataclasses.replace(run, start=tuple(float(v) for v in x0))
        t0 = time.perf_counter()
        self.run: RunSpec = run
        self.model: CompiledModel = compile_run(run)
        self.simulator = HybridSimulator(self.model.system)
        self.build_time = time.perf_counter() - t0

    def __repr__(self) -> str:
        return (
            f"Planner(name={self.run.name!r}, states={list(self.state_names)}, "
            f"bottom={self.model.setup.bottom!r})"
        )

    @property
    def system(self):
        """The stratified system (:class:`stratopt.systems.strata.StratifiedSystem`)."""
        return self.model.system

    @property
    def state_names(self) -> tuple[str, ...]:
        """The states, the order of every state vector."""
        return tuple(self.model.system.state_names)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self.model.system.input_names)

    @property
    def start(self) -> np.ndarray:
        """The default start state."""
        return np.asarray(self.run.start, dtype=float)

    def plan(
        self,
        goal: Any = None,
        start: Sequence[float] | Mapping[str, float] | np.ndarray | None = None,
        times: float | Sequence[float] | None = None,
    ) -> PlanResult:
        """Plan from ``start`` through ``goal`` (one state, or several in order).

        Parameters
        ----------
        goal : array-like, mapping or sequence of them, optional
            One goal: ``n`` numbers in :attr:`state_names` order, or a mapping of some states to
            values (the others keep the previous goal's, the first the start's; ``"t"`` is its
            time). Several goals: a sequence of those, or a (K, n) array. Default: the run's own
            waypoints (the plan ``stratopt solve`` writes).
        start : array-like or mapping, optional
            The start state (default :attr:`start`; a mapping replaces some of its states). It
            must lie on the bottom stratum the planner was built on.
        times : float or sequence of float, optional
            The time of each goal (strictly increasing, > 0): required by ``timing.mode
            prescribed`` and ``duration`` with ``per_waypoint``.

        Returns
        -------
        PlanResult
            Check :attr:`PlanResult.status`; a plan that did not converge is returned, not raised.

        Raises
        ------
        StratoptError
            A goal with the wrong number of values, an unknown state name, a NaN or infinite
            value, times missing or not increasing, or a point on another bottom stratum.
        """
        t0 = time.perf_counter()
        run = self.run
        x0 = (
            self.start
            if start is None
            else _state(run, start, np.asarray(run.start, dtype=float), "start")
        )
        if goal is None:
            if times is not None:
                raise StratoptError("plan: times= needs goals (the run's waypoints have theirs)")
            waypoints = run.waypoints
        else:
            waypoints = _waypoints(run, goal, times, x0)
        run = dataclasses.replace(run, start=tuple(float(v) for v in x0), waypoints=waypoints)
        outcome = solve_run(run, None, model=self.model)
        return PlanResult(outcome, self, run, time.perf_counter() - t0)


def _run_of_problem(problem: ProblemSpec, name: str | None) -> RunSpec:
    """A run of ``problem`` with every option at its default (the start is set by the caller)."""
    path = getattr(problem, "path", None)
    n = len(problem.state_names)
    return RunSpec(
        name=name or getattr(problem, "name", None) or "plan",
        path=Path(path) if path is not None else Path(DICT_SOURCE),
        problem_path=Path(path) if path is not None else None,
        problem_ref=str(path) if path is not None else DICT_SOURCE,
        problem=problem,
        start=(0.0,) * n,
        waypoints=(WaypointSpec((0.0,) * n),),
        planner=PlannerOptions(),
        segmenter=SegmenterOptions(),
        gait=GaitOptions(),
        timing=TimingOptions(),
        output=OutputOptions(),
    )


def _state(run: RunSpec, value: Any, previous: np.ndarray, what: str) -> np.ndarray:
    """A full state from ``n`` numbers or a mapping of some states (the others from
    ``previous``); every value finite."""
    names = tuple(run.problem.state_names)
    if isinstance(value, Mapping):
        x = previous.astype(float).copy()
        for key, v in value.items():
            if key == _TIME_KEY:
                continue
            if key not in names:
                raise StratoptError(
                    f"{what}: unknown state {key!r}; the states are {', '.join(names)}"
                )
            x[names.index(key)] = _finite(v, f"{what}[{key!r}]")
        return x
    try:
        x = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise StratoptError(
            f"{what}: expected {len(names)} numbers ({', '.join(names)}) or a mapping of states, "
            f"got {value!r}"
        ) from None
    if x.shape != (len(names),):
        raise StratoptError(
            f"{what}: expected {len(names)} values ({', '.join(names)}), got shape "
            f"{x.shape if x.ndim != 1 else x.size}"
        )
    bad = [n for n, v in zip(names, x, strict=True) if not math.isfinite(v)]
    if bad:
        raise StratoptError(f"{what}: non-finite value of {', '.join(bad)}: {x.tolist()}")
    return x


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise StratoptError(f"{what}: expected a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise StratoptError(f"{what}: expected a finite number, got {value!r}")
    return float(value)


def _is_single(goal: Any) -> bool:
    """One goal (a mapping or a flat sequence of numbers), not a sequence of goals."""
    if isinstance(goal, Mapping):
        return True
    if isinstance(goal, np.ndarray):
        return goal.ndim <= 1
    if isinstance(goal, Sequence) and not isinstance(goal, str):
        return not any(
            isinstance(g, (Mapping, Sequence, np.ndarray)) and not isinstance(g, str) for g in goal
        )
    return True


def _waypoints(
    run: RunSpec, goal: Any, times: float | Sequence[float] | None, x0: np.ndarray
) -> tuple[WaypointSpec, ...]:
    goals = [goal] if _is_single(goal) else list(goal)
    if not goals:
        raise StratoptError("plan: no goal given")
    if times is None:
        stamps: list[float | None] = [None] * len(goals)
    elif isinstance(times, (int, float, np.floating, np.integer)) and not isinstance(times, bool):
        stamps = [float(times)]
    else:
        if isinstance(times, (str, Mapping)) or not isinstance(times, (Sequence, np.ndarray)):
            raise StratoptError(f"plan: times= expected a number or a sequence, got {times!r}")
        stamps = [None if t is None else _finite(t, "plan: times") for t in times]
    if len(stamps) != len(goals):
        raise StratoptError(f"plan: {len(stamps)} time(s) for {len(goals)} goal(s)")
    result = []
    previous = x0
    last: float | None = None
    for k, (g, t) in enumerate(zip(goals, stamps, strict=True)):
        what = "goal" if len(goals) == 1 else f"goal[{k}]"
        if isinstance(g, Mapping) and _TIME_KEY in g:
            if t is not None:
                raise StratoptError(f"{what}: time given both as 't' and in times=")
            t = _finite(g[_TIME_KEY], f"{what}['t']")
        x = _state(run, g, previous, what)
        given = tuple(n for n in run.problem.state_names if not isinstance(g, Mapping) or n in g)
        if t is not None:
            if not math.isfinite(t) or t <= 0:
                raise StratoptError(f"{what}: time must be finite and > 0, got {t!r}")
            if last is not None and t <= last:
                raise StratoptError(
                    f"{what}: times must be strictly increasing: t = {t:g} is not after {last:g}"
                )
            last = t
        result.append(WaypointSpec(tuple(float(v) for v in x), t, given))
        previous = x
    needs = run.timing.mode == "prescribed" or run.timing.per_waypoint
    if needs and any(w.t is None for w in result):
        what = "prescribed" if run.timing.mode == "prescribed" else "duration (per_waypoint)"
        raise StratoptError(
            f"plan: timing mode {what!r} needs a time for every goal: pass times=[...] (or 't' "
            f"in each mapping), or build the Planner with timing={{'mode': 'computed'}}"
        )
    return tuple(result)
