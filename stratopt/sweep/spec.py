"""Sweep files: a base run config, the parameters to vary, and the cases they expand to.

A sweep file (``configs/sweeps/*.yaml``) reads::

    name: unicycle_order_goals
    base: ../unicycle.yaml            # a run config, relative to the sweep file
    mode: grid                        # full grid (default) or zip (lists of equal length)
    parameters:                       # dotted paths into the run config -> list of values
      planner.order: [2, 3]
      problem_parameters.l: [0.3, 0.5]  # the run config's `parameters:` section (alias)
      waypoints[0].x: [0.0, 0.5]
    goals: {count: 4, seed: 1, radius: 0.5, waypoint: 0, states: [x, y]}
    output: results/sweeps/unicycle_order_goals   # default results/sweeps/<name> (cwd)
    workers: 2                        # process-pool size (default: the CPU count)

Each case is the base YAML data with the case's values written at their paths, validated by
:func:`stratopt.config.build_run` exactly like a normal run. Paths are checked against the run
schema and the base config when the sweep is loaded, so an unknown path is a
:class:`~stratopt.config.ConfigError` naming the sweep file and the line of the key; a value the
run rejects makes that case a failed row whose message names the line of the value.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, Field, StrictStr

from stratopt.config.errors import ConfigError
from stratopt.config.run import RunSpec, build_run
from stratopt.config.schema import PositiveFloat, RunModel, RunName, StrictModel
from stratopt.config.yaml_positions import (
    NodeInfo,
    PathKey,
    PositionedDocument,
    format_path,
    load_yaml,
)
from stratopt.io import dumps_json

__all__ = [
    "CASE_ID_LENGTH",
    "DEFAULT_SWEEPS_DIRECTORY",
    "GOAL_COLUMN",
    "GOAL_DECIMALS",
    "MAX_SWEEP_CASES",
    "MAX_SWEEP_WORKERS",
    "PROBLEM_PARAMETERS_ALIAS",
    "GoalsModel",
    "OverrideSource",
    "SweepCase",
    "SweepModel",
    "SweepSpec",
    "build_case_run",
    "case_id_of",
    "load_sweep",
    "parse_parameter_path",
]

#: Parent of the default output directory ``results/sweeps/<name>`` (relative to the cwd).
DEFAULT_SWEEPS_DIRECTORY = Path("results") / "sweeps"
#: Hex digits of the SHA-256 of a case's values kept as its id.
CASE_ID_LENGTH = 12
#: Decimals kept of generated goal coordinates (stable ids, readable tables).
GOAL_DECIMALS = 6
#: Most cases one sweep may expand to (the bundled sweeps have 8 to 24): each case is a solve,
#: and the expansion itself holds every case's config in memory.
MAX_SWEEP_CASES = 10_000
#: Most local worker processes (``workers:``, ``--workers``).
MAX_SWEEP_WORKERS = 256
#: Column of the goal index in the table.
GOAL_COLUMN = "goal"
#: ``problem_parameters.<name>`` is written ``parameters.<name>`` in a run config.
PROBLEM_PARAMETERS_ALIAS = "problem_parameters"
_RUN_PARAMETERS_KEY = "parameters"
_TIME_KEY = "t"
#: Top-level run-config keys the sweep sets itself.
_RESERVED_KEYS = frozenset({"name", "output"})
_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")
#: Builds the error of one parameter path from a reason.
_Fail = Callable[[str], ConfigError]


class GoalsModel(StrictModel):
    """Seeded goals: a waypoint of the base config moved by uniform noise in some states.

    Attributes
    ----------
    count : int
        Number of goals (one axis of the sweep).
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    radius : float
        Half-width of the uniform perturbation of each state.
    waypoint : int
        Index of the base waypoint that is moved (its state is the centre).
    states : tuple of str
        States perturbed (the others keep the base waypoint's values).
    """

    count: Annotated[int, Field(strict=True, ge=1, le=MAX_SWEEP_CASES)]
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    radius: PositiveFloat
    waypoint: Annotated[int, Field(strict=True, ge=0)] = 0
    states: tuple[StrictStr, ...] = Field(min_length=1)


class SweepModel(StrictModel):
    """A sweep file (module docstring)."""

    name: RunName
    description: StrictStr | None = None
    base: StrictStr
    mode: Literal["grid", "zip"] = "grid"
    parameters: dict[StrictStr, Annotated[list[Any], Field(min_length=1)]] = Field(
        default_factory=dict
    )
    goals: GoalsModel | None = None
    output: Path | None = None
    workers: Annotated[int, Field(strict=True, ge=1, le=MAX_SWEEP_WORKERS)] | None = None


@dataclass(frozen=True)
class OverrideSource:
    """Where a case's value was written in the sweep file (for error messages)."""

    field: str
    line: int | None


@dataclass(frozen=True)
class SweepCase:
    """One case of a sweep.

    Attributes
    ----------
    case_id : str
        Stable hash of the values written into the run config (:func:`case_id_of`).
    parameters : dict
        Table columns -> values, in the order of the sweep's axes.
    overrides : tuple of (PathKey, value)
        Paths into the run config and the values written there.
    sources : dict
        Dotted override path -> where the sweep file set it.
    data : dict
        The case's run config (plain YAML data; ``problem`` relative to the base config).
    """

    case_id: str
    parameters: dict[str, Any]
    overrides: tuple[tuple[PathKey, Any], ...]
    sources: dict[str, OverrideSource]
    data: dict[str, Any]

    @property
    def config_hash(self) -> str:
        """SHA-256 of the case's run config data (a changed base invalidates finished cases)."""
        return hashlib.sha256(dumps_json(self.data).encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class SweepSpec:
    """A loaded sweep: its options, the base config and the expanded cases."""

    name: str
    path: Path
    base_path: Path
    mode: str
    output: Path
    workers: int | None
    cases: tuple[SweepCase, ...]
    columns: tuple[str, ...]
    base_positions: dict[PathKey, NodeInfo] = field(repr=False, default_factory=dict)
    description: str | None = None

    def build(self, case: SweepCase) -> RunSpec:
        """Validate a case's run config like a normal run (errors mapped to the sweep file)."""
        return build_case_run(self.path, self.base_path, self.base_positions, case)


@dataclass(frozen=True)
class _Axis:
    """One axis of the sweep: its columns and, per value, the overrides it writes."""

    columns: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]
    overrides: tuple[tuple[tuple[PathKey, Any], ...], ...]
    sources: tuple[tuple[OverrideSource, ...], ...]


def case_id_of(overrides: tuple[tuple[PathKey, Any], ...]) -> str:
    """Stable id of a case: the first hex digits of the SHA-256 of its (path, value) pairs.

    Parameters
    ----------
    overrides : tuple of (PathKey, value)
        Paths into the run config and the values written there (order does not matter).

    Returns
    -------
    str
        ``CASE_ID_LENGTH`` hex digits.
    """
    pairs = sorted([format_path(path), value] for path, value in overrides)
    digest = hashlib.sha256(dumps_json(pairs).encode("utf-8")).hexdigest()
    return digest[:CASE_ID_LENGTH]


def parse_parameter_path(text: str) -> PathKey:
    """Split a dotted path such as ``"waypoints[0].x"`` into ``("waypoints", 0, "x")``.

    Raises
    ------
    ValueError
        If the text is not names separated by dots, each optionally followed by ``[index]``.
    """
    parts: list[str | int] = []
    for segment in text.split("."):
        match = _SEGMENT.fullmatch(segment.strip())
        if match is None:
            raise ValueError(
                f"invalid parameter path {text!r}; expected dotted names with optional [index], "
                f"e.g. 'planner.order' or 'waypoints[0].x'"
            )
        parts.append(match.group(1))
        parts.extend(int(i) for i in _INDEX.findall(match.group(2)))
    return tuple(parts)


def _submodel(key: str) -> type[BaseModel] | None:
    annotation = RunModel.model_fields[key].annotation
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    return None


class _PathResolver:
    """Check sweep paths against the run schema and the base config; give effective paths."""

    def __init__(self, sweep: PositionedDocument, base_data: dict[str, Any], base: RunSpec):
        self.sweep = sweep
        self.base_data = base_data
        self.base = base

    def resolve(self, key: str, sweep_path: PathKey) -> PathKey:
        """The path in the run config written by the sweep key ``key`` (at ``sweep_path``)."""
        try:
            path = list(parse_parameter_path(key))
        except ValueError as exc:
            raise self.sweep.error(sweep_path, str(exc)) from None
        if path[0] == PROBLEM_PARAMETERS_ALIAS:
            path[0] = _RUN_PARAMETERS_KEY
        top = path[0]
        fail = self._fail(key, sweep_path)
        if top in _RESERVED_KEYS:
            raise fail(f"{top!r} is set by the sweep for every case")
        if top not in RunModel.model_fields:
            allowed = ", ".join(
                [k for k in RunModel.model_fields if k not in _RESERVED_KEYS]
                + [PROBLEM_PARAMETERS_ALIAS]
            )
            raise fail(f"unknown run-config key {top!r}; allowed: {allowed}")
        if top == _RUN_PARAMETERS_KEY:
            return self._parameter(path, fail)
        if top == "start":
            return self._state_path(path, 1, self.base_data.get("start"), fail, allow_time=False)
        if top == "waypoints":
            return self._waypoint(path, fail)
        model = _submodel(top)
        if model is not None:
            if len(path) < 2 or not isinstance(path[1], str):
                raise fail(f"name an option of {top}: {', '.join(model.model_fields)}")
            if path[1] not in model.model_fields:
                raise fail(
                    f"unknown option {path[1]!r} of {top}; allowed: {', '.join(model.model_fields)}"
                )
            if len(path) > 2:
                self._existing(path, fail)
            return tuple(path)
        if len(path) > 1:
            raise fail(f"{top!r} takes a single value; it has no sub-fields")
        return tuple(path)

    def _fail(self, key: str, sweep_path: PathKey) -> _Fail:
        def fail(reason: str) -> ConfigError:
            return self.sweep.error(sweep_path, f"parameter path {key!r}: {reason}")

        return fail

    def _parameter(self, path: list[str | int], fail: _Fail) -> PathKey:
        names = list(self.base.problem.parameters)
        if len(path) != 2 or not isinstance(path[1], str):
            raise fail(
                f"expected {PROBLEM_PARAMETERS_ALIAS}.<name> with a problem parameter: "
                f"{', '.join(names) or '(none)'}"
            )
        if path[1] not in names:
            raise fail(
                f"unknown problem parameter {path[1]!r}; the problem's parameters are: "
                f"{', '.join(names) or '(none)'}"
            )
        return tuple(path)

    def _state_path(
        self, path: list[str | int], depth: int, node: Any, fail: _Fail, *, allow_time: bool
    ) -> PathKey:
        """Resolve ``path[depth]`` (a state name or index) inside a state written at ``node``."""
        names = self.base.state_names
        if len(path) == depth:
            return tuple(path)
        if len(path) > depth + 1:
            raise fail("a state value has no sub-fields")
        key = path[depth]
        if isinstance(node, list):
            if isinstance(key, str):
                if key not in names:
                    raise fail(f"unknown state {key!r}; states are: {', '.join(names)}")
                path[depth] = names.index(key)
            elif key >= len(node):
                raise fail(f"index {key} out of range (the base writes {len(node)} values)")
            return tuple(path)
        allowed = list(names) + ([_TIME_KEY] if allow_time else [])
        if not isinstance(key, str) or key not in allowed:
            raise fail(f"unknown state {key!r}; expected one of: {', '.join(allowed)}")
        return tuple(path)

    def _waypoint(self, path: list[str | int], fail: _Fail) -> PathKey:
        waypoints = self.base_data.get("waypoints")
        if len(path) == 1:
            return tuple(path)
        index = path[1]
        if not isinstance(index, int):
            raise fail("expected waypoints[<index>] (0-based)")
        if not isinstance(waypoints, list) or index >= len(waypoints):
            count = len(waypoints) if isinstance(waypoints, list) else 0
            raise fail(f"waypoint index {index} out of range; the base has {count} waypoint(s)")
        if len(path) == 3 and path[2] == _TIME_KEY and isinstance(waypoints[index], list):
            raise fail(
                f"waypoints[{index}] is written as a list in the base; write it as a mapping "
                f"to sweep over {_TIME_KEY}"
            )
        return self._state_path(path, 2, waypoints[index], fail, allow_time=True)

    def _existing(self, path: list[str | int], fail: _Fail) -> None:
        node: Any = self.base_data
        for depth, part in enumerate(path):
            ok = (isinstance(node, dict) and isinstance(part, str) and part in node) or (
                isinstance(node, list) and isinstance(part, int) and part < len(node)
            )
            if not ok:
                where = format_path(path[:depth]) or "the base config"
                raise fail(f"{where} has no entry {part!r} in the base config to replace")
            node = node[part]


def _set_path(data: dict[str, Any], path: PathKey, value: Any) -> None:
    node: Any = data
    for part in path[:-1]:
        if isinstance(node, dict) and node.get(part) is None:
            node[part] = {}
        node = node[part]
    node[path[-1]] = copy.deepcopy(value)


def _parameter_axes(
    doc: PositionedDocument, model: SweepModel, resolver: _PathResolver
) -> list[_Axis]:
    axes: list[_Axis] = []
    seen: dict[PathKey, str] = {}
    for key, values in model.parameters.items():
        sweep_path: PathKey = ("parameters", key)
        path = resolver.resolve(key, sweep_path)
        if path in seen:
            raise doc.error(
                sweep_path, f"parameter path {key!r} writes the same entry as {seen[path]!r}"
            )
        for other, other_key in seen.items():
            if path[: len(other)] == other or other[: len(path)] == path:
                raise doc.error(
                    sweep_path, f"parameter path {key!r} overlaps {other_key!r}; sweep one of them"
                )
        seen[path] = key
        encoded = [dumps_json(v) for v in values]
        for index, text in enumerate(encoded):
            if text in encoded[:index]:
                raise doc.error(
                    (*sweep_path, index),
                    f"duplicate value {values[index]!r} (item {encoded.index(text)} is the same)",
                )
        axes.append(
            _Axis(
                columns=(key,),
                values=tuple((v,) for v in values),
                overrides=tuple(((path, v),) for v in values),
                sources=tuple(
                    (OverrideSource(format_path((*sweep_path, i)), doc.line((*sweep_path, i))),)
                    for i in range(len(values))
                ),
            )
        )
    return axes


def _goal_axis(
    doc: PositionedDocument,
    goals: GoalsModel,
    resolver: _PathResolver,
    base: RunSpec,
    taken: set[PathKey],
) -> _Axis:
    names = base.state_names
    if goals.waypoint >= len(base.waypoints):
        raise doc.error(
            ("goals", "waypoint"),
            f"waypoint index {goals.waypoint} out of range; the base has "
            f"{len(base.waypoints)} waypoint(s)",
        )
    paths: list[PathKey] = []
    for k, state in enumerate(goals.states):
        if state not in names:
            raise doc.error(
                ("goals", "states", k), f"unknown state {state!r}; states are: {', '.join(names)}"
            )
        path = resolver.resolve(f"waypoints[{goals.waypoint}].{state}", ("goals", "states", k))
        if any(path[: len(t)] == t or t[: len(path)] == path for t in taken):
            raise doc.error(
                ("goals", "states", k),
                f"waypoints[{goals.waypoint}].{state} is also swept under parameters",
            )
        paths.append(path)
    if len(set(goals.states)) != len(goals.states):
        raise doc.error(("goals", "states"), "states are listed more than once")
    centre = np.asarray(base.waypoints[goals.waypoint].state, dtype=float)
    indices = [names.index(s) for s in goals.states]
    rng = np.random.default_rng(goals.seed)
    columns = (
        GOAL_COLUMN,
        *(format_path(p[:2]) + f".{s}" for p, s in zip(paths, goals.states, strict=True)),
    )
    values, overrides = [], []
    source = OverrideSource("goals", doc.line(("goals",)))
    for k in range(goals.count):
        offset = rng.uniform(-goals.radius, goals.radius, len(indices))
        point = [
            round(float(centre[i] + o), GOAL_DECIMALS) for i, o in zip(indices, offset, strict=True)
        ]
        values.append((k, *point))
        overrides.append(tuple(zip(paths, point, strict=True)))
    return _Axis(
        columns=columns,
        values=tuple(values),
        overrides=tuple(overrides),
        sources=tuple((source,) * len(paths) for _ in range(goals.count)),
    )


def _combine(doc: PositionedDocument, mode: str, axes: list[_Axis]) -> list[tuple[int, ...]]:
    sizes = [len(a.values) for a in axes]
    if mode == "grid":
        total = math.prod(sizes)
        if total > MAX_SWEEP_CASES:
            listing = " x ".join(str(n) for n in sizes)
            raise doc.error(
                ("parameters",),
                f"the grid has {listing} = {total} cases, more than the limit of "
                f"{MAX_SWEEP_CASES}; sweep fewer values or split the sweep",
            )
        return list(itertools.product(*(range(n) for n in sizes)))
    if len(set(sizes)) > 1:
        listing = ", ".join(f"{a.columns[0]}: {n}" for a, n in zip(axes, sizes, strict=True))
        raise doc.error(("mode",), f"mode 'zip' needs lists of equal length; got {listing}")
    return [(i,) * len(axes) for i in range(sizes[0])]


def load_sweep(path: str | Path) -> SweepSpec:
    """Load a sweep file, check its paths, and expand its cases.

    Parameters
    ----------
    path : str or Path
        The sweep YAML file.

    Returns
    -------
    SweepSpec
        Options and cases, in expansion order (grid: the last axis varies fastest).

    Raises
    ------
    ConfigError
        If the sweep file or its base run config is invalid, or a parameter path does not name an
        entry of the run config (the error names the sweep file, the line and the field).
    """
    sweep_path = Path(path)
    doc = load_yaml(sweep_path)
    model = doc.validate(SweepModel)
    if not model.parameters and model.goals is None:
        raise doc.error(("parameters",), "nothing to sweep: give parameters and/or goals")
    base_path = Path(os.path.normpath(sweep_path.parent / model.base))
    if not base_path.is_file():
        raise doc.error(("base",), f"base run config not found: {base_path}")
    base_doc = load_yaml(base_path)
    base = build_run(base_doc, base_path)
    resolver = _PathResolver(doc, base_doc.data, base)
    axes = _parameter_axes(doc, model, resolver)
    if model.goals is not None:
        taken = {p for axis in axes for p, _ in axis.overrides[0]}
        axes.append(_goal_axis(doc, model.goals, resolver, base, taken))
    combos = _combine(doc, model.mode, axes)
    cases: list[SweepCase] = []
    ids: dict[str, int] = {}
    for number, combo in enumerate(combos):
        overrides = tuple(o for axis, i in zip(axes, combo, strict=True) for o in axis.overrides[i])
        case_id = case_id_of(overrides)
        if case_id in ids:
            raise doc.error(
                ("parameters",), f"cases {ids[case_id]} and {number} write the same values"
            )
        ids[case_id] = number
        data = copy.deepcopy(base_doc.data)
        for override_path, value in overrides:
            _set_path(data, override_path, value)
        data["name"] = f"{base.name}-{case_id}"
        data.pop("output", None)
        parameters = {
            column: value
            for axis, i in zip(axes, combo, strict=True)
            for column, value in zip(axis.columns, axis.values[i], strict=True)
        }
        sources = {
            format_path(p): s
            for axis, i in zip(axes, combo, strict=True)
            for (p, _), s in zip(axis.overrides[i], axis.sources[i], strict=True)
        }
        cases.append(SweepCase(case_id, parameters, overrides, sources, data))
    output = model.output if model.output is not None else DEFAULT_SWEEPS_DIRECTORY / model.name
    return SweepSpec(
        name=model.name,
        path=sweep_path,
        base_path=base_path,
        mode=model.mode,
        output=output,
        workers=model.workers,
        cases=tuple(cases),
        columns=tuple(c for axis in axes for c in axis.columns),
        base_positions=base_doc.positions,
        description=model.description,
    )


def _source_of(field_name: str | None, sources: dict[str, OverrideSource]) -> str | None:
    """The override path an error at ``field_name`` belongs to (None: not an override)."""
    if not field_name:
        return None
    for target in sources:
        if field_name == target or field_name.startswith((target + ".", target + "[")):
            return target
    for target in sources:
        if target.startswith((field_name + ".", field_name + "[")):
            return target
    return None


def build_case_run(
    sweep_path: Path,
    base_path: Path,
    base_positions: dict[PathKey, NodeInfo],
    case: SweepCase,
) -> RunSpec:
    """Build and validate a case's run config with :func:`stratopt.config.build_run`.

    Raises
    ------
    ConfigError
        Where the case's value was written in the sweep file (file, line and field of the value),
        or, for an error not caused by one value, at the sweep's ``parameters`` with the run's
        own message.
    """
    doc = PositionedDocument(str(base_path), case.data, base_positions)
    try:
        return build_run(doc, Path(base_path).resolve())
    except ConfigError as exc:
        target = _source_of(exc.field, case.sources)
        label = ", ".join(f"{k}={v}" for k, v in case.parameters.items())
        if target is None:
            first = next(iter(case.sources.values()), None)
            raise ConfigError(
                f"case {case.case_id} ({label}): {exc}",
                file=str(sweep_path),
                line=None if first is None else first.line,
                field="parameters",
            ) from None
        source = case.sources[target]
        raise ConfigError(
            f"{exc.reason} (case {case.case_id}: {target} in {base_path.name})",
            file=str(sweep_path),
            line=source.line,
            field=source.field,
        ) from None
