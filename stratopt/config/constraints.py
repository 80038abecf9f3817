"""The ``constraints:`` section and ``refine.cost`` of a run, parsed against its problem.

The pydantic schema (:class:`~stratopt.config.schema.ConstraintsOptions`,
:class:`~stratopt.config.schema.CostTermOptions`) checks the structure; here the names are
checked against the problem's states and inputs and the expressions are parsed by the
whitelisted parser of :mod:`stratopt.expr` (never ``eval``), into the objects the refinement and
the dense check use (:class:`stratopt.refine.constraints.ConstraintSet`,
:class:`stratopt.refine.CostTerm`). Errors are :class:`ConfigError` naming the file, line and
field when a positioned document is at hand (loading a config), the field otherwise (the Python
API).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Sequence

import sympy

from stratopt.config.errors import ConfigError
from stratopt.config.problem import ProblemSpec
from stratopt.config.schema import ConstraintsOptions, CostTermOptions
from stratopt.config.yaml_positions import PathKey, format_path
from stratopt.expr import ExpressionError, SourceLocation, parse_expression
from stratopt.refine.constraints import (
    Bound,
    ConstraintCheck,
    ConstraintSet,
    PathSpec,
    check_constraints,
    check_start_and_goals,
)
from stratopt.refine.options import CostTerm

__all__ = [
    "build_constraints",
    "build_cost_terms",
    "check_run_points",
    "dense_check",
    "run_constraints",
]

Locate = Callable[[PathKey], SourceLocation]
"""Where the value at a path of the run document starts (``PositionedDocument.location``)."""


def _field_only(path: PathKey) -> SourceLocation:
    return SourceLocation(field=format_path(path) or None)


def _error(locate: Locate, path: PathKey, reason: str) -> ConfigError:
    loc = locate(path)
    return ConfigError(reason, file=loc.file, line=loc.line, field=loc.field)


def _parse(
    text: object,
    symbols: dict[str, sympy.Symbol],
    problem: ProblemSpec,
    locate: Locate,
    path: PathKey,
) -> sympy.Expr:
    try:
        return parse_expression(
            text,
            symbols,
            location=locate(path),
            exponent_symbols=[str(s) for s in problem.parameter_symbols],
        )
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None


def _bounds(
    raw: dict[str, tuple[float | None, float | None]],
    known: Sequence[str],
    what: str,
    locate: Locate,
) -> tuple[Bound, ...]:
    out = []
    for name, (lo, hi) in raw.items():
        if name not in known:
            raise _error(
                locate,
                ("constraints", f"{what}_bounds", name),
                f"{name!r} is not {'a state' if what == 'state' else 'an input'} of the problem "
                f"({what}s: {', '.join(known)})",
            )
        out.append(
            Bound(
                name, -math.inf if lo is None else float(lo), math.inf if hi is None else float(hi)
            )
        )
    return tuple(out)


def build_constraints(
    options: ConstraintsOptions, problem: ProblemSpec, locate: Locate | None = None
) -> ConstraintSet:
    """The :class:`ConstraintSet` of a run's ``constraints:`` section.

    Path expressions may use the states and the parameters (not the inputs: ``g(x) >= 0``).

    Raises
    ------
    ConfigError
        An unknown state or input, an expression outside the whitelist or with unknown names.
    """
    locate = locate or _field_only
    states = {str(s): s for s in problem.states}
    parameters = {str(s): s for s in problem.parameter_symbols}
    path = []
    for i, item in enumerate(options.path):
        texts = item.expr if isinstance(item.expr, list) else [item.expr]
        where: list[PathKey] = (
            [("constraints", "path", i, "expr", j) for j in range(len(texts))]
            if isinstance(item.expr, list)
            else [("constraints", "path", i, "expr")]
        )
        pieces = tuple(
            _parse(t, {**states, **parameters}, problem, locate, w)
            for t, w in zip(texts, where, strict=True)
        )
        name = item.name or f"path[{i}]"
        path.append(PathSpec(name, pieces, float(item.margin), " | ".join(map(str, texts))))
    return ConstraintSet(
        _bounds(dict(options.state_bounds), list(states), "state", locate),
        _bounds(dict(options.input_bounds), [str(u) for u in problem.inputs], "input", locate),
        tuple(path),
    )


def build_cost_terms(
    terms: Sequence[CostTermOptions], problem: ProblemSpec, locate: Locate | None = None
) -> tuple[CostTerm, ...]:
    """The :class:`CostTerm` of ``refine.cost``: integrands over states, inputs and parameters.

    Raises
    ------
    ConfigError
        An expression outside the whitelist or with unknown names.
    """
    locate = locate or _field_only
    symbols = {str(s): s for s in (*problem.states, *problem.inputs, *problem.parameter_symbols)}
    out = []
    for i, term in enumerate(terms):
        expr = _parse(term.expr, symbols, problem, locate, ("refine", "cost", i, "expr"))
        out.append(CostTerm(term.name or f"cost[{i}]", expr, float(term.weight), str(term.expr)))
    names = [t.name for t in out]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise _error(locate, ("refine", "cost"), f"cost term names repeat: {', '.join(repeated)}")
    return tuple(out)


RUN_CONSTRAINTS_CACHE = 16
"""How many runs' built constraints :func:`run_constraints` keeps (a planner re-asks for the
same run's several times per goal)."""
_built: OrderedDict[tuple, tuple[tuple, tuple]] = OrderedDict()


def run_constraints(run) -> tuple[ConstraintSet, tuple[CostTerm, ...]]:
    """The constraint set and the cost terms of a loaded run (:class:`~stratopt.config.RunSpec`:
    its ``constraints`` section and ``refine.cost``).

    Built once per (constraints section, cost terms, problem), all immutable (frozen models; the
    cost terms keyed one by one, since their list is not): the cache holds them, so an entry's
    identity key cannot be reused by other objects while it is kept.
    """
    sources = (run.constraints, tuple(run.refine.cost), run.problem)
    key = (id(sources[0]), tuple(map(id, sources[1])), id(sources[2]))
    hit = _built.get(key)
    if hit is not None:
        _built.move_to_end(key)
        return hit[1]
    built = (
        build_constraints(run.constraints, run.problem),
        build_cost_terms(run.refine.cost, run.problem),
    )
    _built[key] = (sources, built)
    while len(_built) > RUN_CONSTRAINTS_CACHE:
        _built.popitem(last=False)
    return built


def check_run_points(run, system, x0: Sequence[float]) -> None:
    """Refuse a run whose start or described points violate its constraints, before planning
    (:func:`stratopt.refine.constraints.check_start_and_goals`; the message names the file and
    line of the waypoint when the run has them).

    Raises
    ------
    stratopt.refine.constraints.ConstraintError
    """
    constraints, _ = run_constraints(run)
    if constraints.empty:
        return
    goals = []
    for k, wp in enumerate(run.waypoints):
        line = f":{wp.line}" if getattr(wp, "line", None) else ""
        goals.append((f"{run.path}{line}: waypoints[{k}]", wp.state))
    check_start_and_goals(system, constraints, x0, goals)


def dense_check(
    run, system, segments, simulation, x0, enforced: bool, *, refinement_failed: bool = False
) -> ConstraintCheck | None:
    """The dense check of a run's constraints and cost terms on the re-simulation of its final
    ``segments`` (:func:`stratopt.refine.constraints.check_constraints`); None when the run has
    neither. ``refinement_failed``: a refinement ran and did not converge (said in the message)."""
    constraints, cost = run_constraints(run)
    if constraints.empty and not cost:
        return None
    check = check_constraints(
        system, segments, simulation, constraints, cost, x0=x0, enforced=enforced
    )
    check.refinement_failed = refinement_failed and not enforced
    return check
