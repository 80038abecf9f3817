"""Build a :class:`RunSpec` from a run config (``configs/*.yaml``).

A run names its problem (a path relative to the config file), optional parameter overrides, the
start state, the waypoints (each a full or partial state and an optional desired time) and the
options of each stage of the pipeline.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stratopt import budget
from stratopt.config.constraints import build_constraints, build_cost_terms
from stratopt.config.errors import ConfigError
from stratopt.config.problem import ProblemSpec, load_problem
from stratopt.config.schema import (
    DEFAULT_MIN_DISTANCE_FRACTION,
    CompareOptions,
    ConstraintsOptions,
    GaitOptions,
    OutputOptions,
    PlannerOptions,
    RefineOptions,
    RunModel,
    SegmenterOptions,
    TimingOptions,
)
from stratopt.config.yaml_positions import PathKey, PositionedDocument, format_path, load_yaml
from stratopt.expr import MAX_NUMBER_MAGNITUDE, ExpressionError, parse_constant

__all__ = ["DEFAULT_RESULTS_DIRECTORY", "RunSpec", "WaypointSpec", "build_run", "load_run"]

#: Parent of the default output directory ``results/<name>`` (relative to the working directory).
DEFAULT_RESULTS_DIRECTORY = Path("results")
_TIME_KEY = "t"


@dataclass(frozen=True)
class WaypointSpec:
    """A waypoint: the full desired state, its desired time and the states written explicitly.

    States not written keep the previous waypoint's value (the first waypoint: the start's).
    """

    state: tuple[float, ...]
    t: float | None = None
    given: tuple[str, ...] = ()
    line: int | None = None


@dataclass(frozen=True)
class RunSpec:
    """A loaded run config.

    Attributes
    ----------
    name, description
        As in the file.
    path : Path
        The config file.
    problem_path : Path
        The problem file (normalised join of the config's folder and ``problem_ref``).
    problem_ref : str
        The ``problem`` value as written.
    problem : ProblemSpec
        The problem with the config's parameter overrides applied.
    start : tuple of float
        Start state in state order.
    waypoints : tuple of WaypointSpec
        At least one.
    planner, segmenter, gait, refine, timing, output, constraints
        Frozen pydantic option models (``constraints``: state and input bounds, path
        constraints; parsed against the problem by :mod:`stratopt.config.constraints`).
    """

    name: str
    path: Path
    problem_path: Path
    problem_ref: str
    problem: ProblemSpec
    start: tuple[float, ...]
    waypoints: tuple[WaypointSpec, ...]
    planner: PlannerOptions
    segmenter: SegmenterOptions
    gait: GaitOptions
    timing: TimingOptions
    output: OutputOptions
    refine: RefineOptions = RefineOptions()
    compare: CompareOptions = CompareOptions()
    description: str | None = None
    constraints: ConstraintsOptions = ConstraintsOptions()

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the problem's states, the order of ``start`` and waypoint states."""
        return self.problem.state_names

    @property
    def output_directory(self) -> Path:
        """``output.directory`` if given, else ``results/<name>`` (both relative to the cwd)."""
        if self.output.directory is not None:
            return self.output.directory
        return DEFAULT_RESULTS_DIRECTORY / self.name

    @property
    def times(self) -> tuple[float | None, ...]:
        """Desired time of each waypoint (None where not given)."""
        return tuple(w.t for w in self.waypoints)


MIN_WAYPOINT_INTERVAL = 1e-6
"""Shortest time in seconds between two prescribed waypoint times (and from 0 to the first):
prescribed times of 1e-300 s scaled the inputs by 1e300 (the integrator failed, exit 1)."""


def _number(
    doc: PositionedDocument, path: PathKey, raw: Any, parameters: dict[str, float]
) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
        kind = "a boolean" if isinstance(raw, bool) else type(raw).__name__
        raise doc.error(path, f"expected a number or a constant expression, got {kind}")
    try:
        value = parse_constant(raw, parameters=parameters, location=doc.location(path))
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None
    if abs(value) > MAX_NUMBER_MAGNITUDE:
        raise doc.error(
            path,
            f"{value:.3g} is larger than {MAX_NUMBER_MAGNITUDE:g} in magnitude (distances to it "
            "would overflow)",
        )
    return value


def _state_list(
    doc: PositionedDocument,
    path: PathKey,
    raw: list[Any],
    names: tuple[str, ...],
    parameters: dict[str, float],
) -> tuple[float, ...]:
    if len(raw) != len(names):
        raise doc.error(
            path,
            f"expected {len(names)} values ({', '.join(names)}), got {len(raw)}",
        )
    return tuple(_number(doc, (*path, i), v, parameters) for i, v in enumerate(raw))


def _start(
    doc: PositionedDocument, raw: Any, names: tuple[str, ...], parameters: dict[str, float]
) -> tuple[float, ...]:
    path: PathKey = ("start",)
    if isinstance(raw, list):
        return _state_list(doc, path, raw, names, parameters)
    if not isinstance(raw, dict):
        raise doc.error(
            path,
            f"expected a mapping state: value or a list of {len(names)} numbers "
            f"({', '.join(names)})",
        )
    for key in raw:
        if key not in names:
            raise doc.error((*path, key), f"unknown state {key!r}; states are: {', '.join(names)}")
    missing = [n for n in names if n not in raw]
    if missing:
        raise doc.error(path, f"missing start value for {', '.join(missing)} (all states required)")
    return tuple(_number(doc, (*path, n), raw[n], parameters) for n in names)


def _waypoints(
    doc: PositionedDocument,
    raw: list[Any],
    start: tuple[float, ...],
    names: tuple[str, ...],
    parameters: dict[str, float],
) -> tuple[WaypointSpec, ...]:
    result: list[WaypointSpec] = []
    previous = start
    last_time: tuple[float, int] | None = None
    for index, item in enumerate(raw):
        path: PathKey = ("waypoints", index)
        t: float | None = None
        if isinstance(item, list):
            state = _state_list(doc, path, item, names, parameters)
            given = names
        elif isinstance(item, dict):
            values = list(previous)
            for key, value in item.items():
                if key == _TIME_KEY:
                    t = _number(doc, (*path, key), value, parameters)
                elif key in names:
                    values[names.index(key)] = _number(doc, (*path, key), value, parameters)
                else:
                    raise doc.error(
                        (*path, key),
                        f"unknown state {key!r} in waypoint; expected states "
                        f"({', '.join(names)}) or {_TIME_KEY}",
                    )
            state = tuple(values)
            given = tuple(n for n in names if n in item)
        else:
            raise doc.error(
                path,
                f"expected a mapping (states and optional {_TIME_KEY}) or a list of "
                f"{len(names)} numbers, got {type(item).__name__}",
            )
        if t is not None:
            tpath = (*path, _TIME_KEY)
            if t <= 0.0:
                raise doc.error(tpath, f"time must be > 0, got {t:g}")
            gap = t - (last_time[0] if last_time is not None else 0.0)
            if 0.0 < gap < MIN_WAYPOINT_INTERVAL:
                raise doc.error(
                    tpath,
                    f"time {t:g} s is less than {MIN_WAYPOINT_INTERVAL:g} s after the previous "
                    "point (prescribed speeds of 1e300 overflow the integrator)",
                )
            if last_time is not None and t <= last_time[0]:
                raise doc.error(
                    tpath,
                    f"times must be strictly increasing: t = {t:g} is not after "
                    f"t = {last_time[0]:g} of waypoints[{last_time[1]}]",
                )
            last_time = (t, index)
        result.append(WaypointSpec(state, t, given, doc.line(path)))
        previous = state
    return tuple(result)


def _overrides(
    doc: PositionedDocument, problem: ProblemSpec
) -> tuple[ProblemSpec, dict[str, float]]:
    raw = doc.data.get("parameters")
    if raw is None:
        return problem, dict(problem.parameters)
    if not isinstance(raw, dict):
        raise doc.error(("parameters",), "expected a mapping parameter: value")
    effective = dict(problem.parameters)
    overrides: dict[str, float] = {}
    for name, value in raw.items():
        path = ("parameters", name)
        if name not in problem.parameters:
            known = ", ".join(problem.parameters) or "(none)"
            raise doc.error(
                path, f"unknown parameter {name!r}; the problem's parameters are: {known}"
            )
        overrides[name] = effective[name] = _number(doc, path, value, effective)
    try:
        updated = problem.with_parameters(overrides)
    except ExpressionError as exc:
        raise doc.error(
            ("parameters",), f"cannot re-evaluate the problem's parameters: {exc.reason}"
        ) from None
    return updated, dict(updated.parameters)


def _check_step_rule_floor(
    doc: PositionedDocument,
    model: RunModel,
    start: tuple[float, ...],
    waypoints: Sequence[WaypointSpec],
) -> None:
    """Refuse a step-length rule whose floor of D would insert more than
    :data:`stratopt.budget.MAX_STEP_RULE_POINTS` points on the path.

    The rule keeps consecutive points at most D apart and D never falls below its floor
    (``min_distance``, by default ``initial_distance / 8``), so the path length (start through the
    described points, Euclidean in the states) over the floor bounds the points it inserts; the
    step-rule variant of ``stratopt compare`` (``compare.initial_distance``) is bounded on the
    path to the first waypoint plus the goals' perturbation (``radius`` in every state).
    """
    limit = budget.MAX_STEP_RULE_POINTS
    points = [np.asarray(start, dtype=float), *(np.asarray(w.state, float) for w in waypoints)]
    length = float(sum(np.linalg.norm(b - a) for a, b in zip(points, points[1:], strict=False)))
    seg = model.segmenter
    checks = []
    if seg.initial_distance is not None or seg.min_distance is not None:
        floor = seg.min_distance
        key = "min_distance"
        if floor is None:
            floor, key = seg.initial_distance / DEFAULT_MIN_DISTANCE_FRACTION, "initial_distance"
        checks.append((("segmenter", key), floor, length, f"segmenter.{key}"))
    cmp = model.compare
    reach = float(np.linalg.norm(points[1] - points[0])) + cmp.radius * math.sqrt(len(start))
    if "compare" in doc.data:  # only a run that declares a comparison runs its step rule
        checks.append(
            (
                ("compare", "initial_distance"),
                cmp.initial_distance / DEFAULT_MIN_DISTANCE_FRACTION,
                reach,
                "compare.initial_distance",
            )
        )
    for where, floor, span, name in checks:
        # a floor that underflows to 0 (initial_distance 5e-324 over 8) allows any number
        ratio = span / floor if floor > 0 else math.inf
        if span > 0 and limit.exceeded(ratio):
            raise doc.error(
                where,
                f"the step-length rule's floor of D ({floor:.3g}, from {name}) over a path of "
                f"length {span:.3g} would insert up to {ratio:.3g} points, above "
                f"{limit.describe()}: D's floor must be at least {span / limit.value:.3g}",
            )


def build_run(doc: PositionedDocument, path: Path) -> RunSpec:
    """Validate a loaded run document, load its problem and build the :class:`RunSpec`.

    Raises
    ------
    ConfigError
        With file, line and field of the first problem (errors in the problem file name it).
    """
    ref = doc.data.get("problem")
    if ref is None:
        raise ConfigError(
            "missing required key 'problem' (path of the problem file, relative to this file)",
            file=doc.file,
            line=doc.line(()),
            field="problem",
        )
    if not isinstance(ref, str) or not ref.strip():
        raise doc.error(("problem",), "expected the path of a problem file")
    if "\x00" in ref:
        raise doc.error(("problem",), "a file path cannot contain a NUL character")
    problem_path = Path(os.path.normpath(path.parent / ref))
    if not problem_path.exists():
        raise doc.error(("problem",), f"problem file not found: {problem_path}")
    problem = load_problem(problem_path)
    problem, parameters = _overrides(doc, problem)

    model = doc.validate(RunModel, context={"parameters": parameters})
    # names and expressions of constraints: and refine.cost, with file, line and field
    build_constraints(model.constraints, problem, doc.location)
    build_cost_terms(model.refine.cost, problem, doc.location)
    names = problem.state_names
    start = _start(doc, model.start, names, parameters)
    waypoints = _waypoints(doc, model.waypoints, start, names, parameters)
    _check_step_rule_floor(doc, model, start, waypoints)
    needs_times = model.timing.mode == "prescribed" or model.timing.per_waypoint
    if needs_times:
        what = "prescribed" if model.timing.mode == "prescribed" else "duration (per_waypoint)"
        for index, waypoint in enumerate(waypoints):
            if waypoint.t is None:
                raise doc.error(
                    ("waypoints", index),
                    f"timing mode {what!r} needs t on every waypoint; "
                    f"{format_path(('waypoints', index))} has none",
                )
    return RunSpec(
        name=model.name,
        path=path,
        problem_path=problem_path,
        problem_ref=ref,
        problem=problem,
        start=start,
        waypoints=waypoints,
        planner=model.planner,
        segmenter=model.segmenter,
        gait=model.gait,
        timing=model.timing,
        output=model.output,
        refine=model.refine,
        compare=model.compare,
        description=model.description,
        constraints=model.constraints,
    )


def load_run(path: str | Path) -> RunSpec:
    """Load and check a run config and the problem it names.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    RunSpec
        The run, with the problem's parameters overridden as the config says.

    Raises
    ------
    ConfigError
        If the config or its problem is invalid; the error names the file, line and field.
    """
    file_path = Path(path)
    return build_run(load_yaml(file_path), file_path)
