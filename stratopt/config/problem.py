"""Build a :class:`ProblemSpec` from a problem file (``problems/*.yaml``).

A problem declares states x, inputs u, parameters, contacts (level functions phi_i(x), the contact
holding where phi_i = 0) and strata S_I, each with a driftless system ``x' = sum_j g_{I,j}(x) u_j``
(MATH.md section 5). The dynamics of each stratum are written as one expression per state; they must
be linear in the inputs with no drift, which is checked symbolically:
``f(x, 0) = 0`` and ``d^2 f / du_j du_k = 0`` for all j, k.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import sympy

from stratopt.config.drawing import DrawingSpec, build_drawing
from stratopt.config.errors import ConfigError
from stratopt.config.schema import RESERVED_NAMES, ProblemModel
from stratopt.config.yaml_positions import PositionedDocument, format_path, load_yaml
from stratopt.expr import (
    ExpressionError,
    check_constant_arguments,
    parse_constant,
    parse_expression,
)
from stratopt.systems.fields import simplify_bounded, vanishes_numerically, within_simplify_budget

__all__ = [
    "SMOOTH_STRATUM",
    "ContactSpec",
    "ProblemSpec",
    "StratumSpec",
    "build_problem",
    "load_problem",
]

#: Name of the single stratum of a smooth problem (top-level ``dynamics:``).
SMOOTH_STRATUM = "S0"


@dataclass(frozen=True)
class ContactSpec:
    """A contact: it holds where ``level`` (a function of the states and parameters) is zero."""

    name: str
    level: sympy.Expr
    label: str | None = None
    surface: str | None = None
    line: int | None = None


@dataclass(frozen=True)
class StratumSpec:
    """A stratum: the contacts holding on it and its rates, one per state in state order."""

    name: str
    contacts: tuple[str, ...]
    dynamics: tuple[sympy.Expr, ...]
    line: int | None = None
    description: str | None = None


@dataclass(frozen=True)
class ProblemSpec:
    """A loaded problem file.

    Expressions keep the parameters as symbols (so brackets can be printed with ``l``);
    :meth:`substituted` replaces them by their values.

    Attributes
    ----------
    name, description, path
        As in the file; ``path`` is the file loaded (None when built from data).
    states, inputs : tuple of sympy.Symbol
        Real symbols in declaration order.
    parameters : dict[str, float]
        Parameter values (after any run-config overrides).
    parameter_symbols : tuple of sympy.Symbol
        Real symbols of the parameters, in declaration order.
    contacts : dict[str, ContactSpec]
        Declared contacts, in file order.
    strata : dict[str, StratumSpec]
        Strata in file order (one stratum ``"S0"`` without contacts for a smooth problem).
    limits : dict
        The free-form ``limits`` section, unvalidated.
    warnings : tuple of str
        ``"file:line: field: message"`` for suspicious but legal content.
    parameter_sources : dict[str, str | int | float]
        Parameter values as written, so that overriding one re-evaluates those defined from it.
    drawing : DrawingSpec or None
        The optional ``drawing:`` section (top view for animations, :mod:`stratopt.config.drawing`).
    drawing_source : dict or None
        The ``drawing:`` section as written (what a plan records of it).
    overrides : dict[str, float]
        The parameter values replaced by :meth:`with_parameters` (a run config's
        ``parameters:``), by name; empty for the file's own values.
    """

    name: str
    description: str | None
    path: Path | None
    states: tuple[sympy.Symbol, ...]
    inputs: tuple[sympy.Symbol, ...]
    parameters: dict[str, float]
    parameter_symbols: tuple[sympy.Symbol, ...]
    contacts: dict[str, ContactSpec]
    strata: dict[str, StratumSpec]
    limits: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    parameter_sources: dict[str, str | int | float] = field(default_factory=dict)
    drawing: DrawingSpec | None = None
    drawing_source: dict[str, Any] | None = None
    overrides: dict[str, float] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ProblemSpec:
        """A problem from the content of a problem file as a mapping
        (:func:`stratopt.config.model_record.problem_from_dict`: the same schema and checks,
        errors naming ``<dict>`` and the field)."""
        from stratopt.config.model_record import problem_from_dict

        return problem_from_dict(data)

    @classmethod
    def from_sympy(cls, name: str, states: Any, inputs: Any, **sections: Any) -> ProblemSpec:
        """A problem from SymPy expressions (:func:`stratopt.config.model_record.problem_from_sympy`,
        whose keywords ``dynamics``, ``strata``, ``contacts``, ``parameters``, ``limits``,
        ``description`` and ``drawing`` it takes), checked as a problem file is."""
        from stratopt.config.model_record import problem_from_sympy

        return problem_from_sympy(name, states, inputs, **sections)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the states in order."""
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the inputs in order."""
        return tuple(u.name for u in self.inputs)

    @property
    def symbols(self) -> dict[str, sympy.Symbol]:
        """All declared symbols (states, inputs, parameters) by name."""
        return {s.name: s for s in (*self.states, *self.inputs, *self.parameter_symbols)}

    @property
    def is_smooth(self) -> bool:
        """True for a problem with a single stratum and no contacts."""
        return len(self.strata) == 1 and not self.contacts

    @property
    def parameter_values(self) -> dict[sympy.Symbol, float]:
        """Substitution map parameter symbol -> value."""
        return {p: self.parameters[p.name] for p in self.parameter_symbols}

    def substituted(self, expr: sympy.Expr) -> sympy.Expr:
        """Return ``expr`` with the parameters replaced by their values."""
        return sympy.sympify(expr).subs(self.parameter_values)

    def with_parameters(self, overrides: Mapping[str, float]) -> ProblemSpec:
        """Return a copy with some parameter values replaced.

        Parameters defined by expressions of overridden ones are re-evaluated, e.g. with
        ``l: 0.5, d: l/2`` overriding ``l`` to 0.4 gives ``d = 0.2``.

        Raises
        ------
        KeyError
            If an override names no parameter.
        ExpressionError
            If a dependent parameter cannot be re-evaluated (e.g. ``log(l)`` with ``l <= 0``).
        """
        unknown = [name for name in overrides if name not in self.parameters]
        if unknown:
            raise KeyError(f"unknown parameter(s): {', '.join(unknown)}")
        values: dict[str, float] = {}
        for name in self.parameters:
            source = self.parameter_sources.get(name, self.parameters[name])
            if name in overrides:
                values[name] = float(overrides[name])
            elif isinstance(source, str):
                values[name] = parse_constant(source, parameters=values)
            else:
                values[name] = float(source)
        for contact in self.contacts.values():
            check_constant_arguments(contact.level, values)
        for stratum in self.strata.values():
            for rate in stratum.dynamics:
                check_constant_arguments(rate, values)
        return replace(
            self,
            parameters=values,
            overrides={**self.overrides, **{k: values[k] for k in overrides}},
        )


def _warning(doc: PositionedDocument, path: Sequence[str | int], message: str) -> str:
    line = doc.line(path)
    where = doc.file if line is None else f"{doc.file}:{line}"
    return f"{where}: {format_path(path)}: {message}"


def _is_zero(expr: sympy.Expr) -> bool:
    if expr == 0:
        return True
    expanded = sympy.expand(expr)
    if expanded == 0:
        return True
    if not within_simplify_budget(expanded):
        return vanishes_numerically(expanded, sorted(expanded.free_symbols, key=str))
    return bool(sympy.simplify(expanded) == 0)


def _check_names(doc: PositionedDocument, model: ProblemModel) -> None:
    """Names must be unique within and across states, inputs and parameters."""
    seen: dict[str, str] = {}
    groups: list[tuple[str, list[tuple[tuple[str | int, ...], str]]]] = [
        ("parameter", [(("parameters", name), name) for name in model.parameters]),
        ("state", [(("states", i), name) for i, name in enumerate(model.states)]),
        ("input", [(("inputs", i), name) for i, name in enumerate(model.inputs)]),
    ]
    for kind, entries in groups:
        for path, name in entries:
            if name in RESERVED_NAMES:
                raise doc.error(path, f"{kind} name {name!r} is reserved (a function or constant)")
            if name in seen:
                other = seen[name]
                what = (
                    f"duplicate {kind} {name!r}"
                    if other == kind
                    else (f"{kind} {name!r} clashes with the {other} of the same name")
                )
                raise doc.error(path, what)
            seen[name] = kind


def _parameters(doc: PositionedDocument, model: ProblemModel) -> dict[str, float]:
    values: dict[str, float] = {}
    for name, source in model.parameters.items():
        try:
            values[name] = parse_constant(
                source, parameters=values, location=doc.location(("parameters", name))
            )
        except ExpressionError as exc:
            raise ConfigError.from_expression(exc) from None
    return values


def _parse(
    doc: PositionedDocument,
    path: tuple[str | int, ...],
    text: str | int | float,
    symbols: Mapping[str, sympy.Symbol],
    parameter_names: Sequence[str],
    values: Mapping[str, float] | None = None,
) -> sympy.Expr:
    try:
        expr = parse_expression(
            text, symbols, location=doc.location(path), exponent_symbols=parameter_names
        )
        if values:
            check_constant_arguments(expr, values, doc.location(path))
        return expr
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None


def _check_driftless(
    doc: PositionedDocument,
    path: tuple[str | int, ...],
    expr: sympy.Expr,
    inputs: Sequence[sympy.Symbol],
) -> None:
    """Raise unless ``expr`` is linear in the inputs with ``expr(x, 0) = 0``."""
    for j, u in enumerate(inputs):
        for v in inputs[j:]:
            second = sympy.diff(expr, u, v)
            if not _is_zero(second):
                raise doc.error(
                    path,
                    f"not linear in the inputs: d^2/d{u}d{v} of {expr} is {simplify_bounded(second)}"
                    " (each rate must be a sum of terms g(x)*u with one input each)",
                )
    drift = expr.subs(dict.fromkeys(inputs, 0))
    if not _is_zero(drift):
        raise doc.error(
            path,
            f"has drift: {simplify_bounded(drift)} is nonzero when all inputs are zero "
            "(systems must be driftless)",
        )


def _dynamics(
    doc: PositionedDocument,
    prefix: tuple[str | int, ...],
    rates: Mapping[str, Any],
    states: Sequence[sympy.Symbol],
    inputs: Sequence[sympy.Symbol],
    symbols: Mapping[str, sympy.Symbol],
    parameter_names: Sequence[str],
    values: Mapping[str, float] | None = None,
) -> tuple[sympy.Expr, ...]:
    index = {s.name: i for i, s in enumerate(states)}
    result: list[sympy.Expr] = [sympy.Integer(0)] * len(states)
    for state, text in rates.items():
        path = (*prefix, state)
        if state not in index:
            raise doc.error(
                path,
                f"unknown state {state!r} in dynamics; states are: "
                + ", ".join(s.name for s in states),
            )
        expr = _parse(doc, path, text, symbols, parameter_names, values)
        _check_driftless(doc, path, expr, inputs)
        result[index[state]] = expr
    return tuple(result)


def build_problem(doc: PositionedDocument, path: Path | None = None) -> ProblemSpec:
    """Validate a loaded problem document and build its :class:`ProblemSpec`.

    Raises
    ------
    ConfigError
        With file, line and field of the first problem found.
    """
    model = doc.validate(ProblemModel)
    _check_names(doc, model)
    parameters = _parameters(doc, model)
    parameter_names = tuple(parameters)
    parameter_symbols = tuple(sympy.Symbol(n, real=True) for n in parameter_names)
    states = tuple(sympy.Symbol(n, real=True) for n in model.states)
    inputs = tuple(sympy.Symbol(n, real=True) for n in model.inputs)
    state_symbols = {s.name: s for s in (*states, *parameter_symbols)}
    all_symbols = {s.name: s for s in (*states, *inputs, *parameter_symbols)}

    if model.strata is not None and model.dynamics is not None:
        raise doc.error(
            ("dynamics",),
            "give either 'strata' (stratified problem) or 'dynamics' (smooth problem), not both",
        )
    if model.strata is None and model.dynamics is None:
        raise doc.error(
            (),
            "missing 'dynamics' (smooth problem) or 'strata' (stratified problem)",
        )

    contacts: dict[str, ContactSpec] = {}
    for name, contact in model.contacts.items():
        cpath = ("contacts", name)
        level_path = (*cpath, "level") if ("contacts", name, "level") in doc.positions else cpath
        level = _parse(doc, level_path, contact.level, state_symbols, parameter_names, parameters)
        if not (level.free_symbols & set(states)):
            raise doc.error(level_path, f"level of contact {name!r} does not depend on the states")
        contacts[name] = ContactSpec(name, level, contact.label, contact.surface, doc.line(cpath))

    strata: dict[str, StratumSpec] = {}
    if model.dynamics is not None:
        rates = _dynamics(
            doc,
            ("dynamics",),
            model.dynamics,
            states,
            inputs,
            all_symbols,
            parameter_names,
            parameters,
        )
        strata[SMOOTH_STRATUM] = StratumSpec(SMOOTH_STRATUM, (), rates, doc.line(("dynamics",)))
    else:
        declared_strata = model.strata or {}
        if not declared_strata:
            raise doc.error(("strata",), "at least one stratum is required")
        by_contacts: dict[frozenset[str], str] = {}
        for name, stratum in declared_strata.items():
            spath = ("strata", name)
            for i, contact in enumerate(stratum.contacts):
                if contact not in contacts:
                    declared = ", ".join(contacts) or "(none declared)"
                    raise doc.error(
                        (*spath, "contacts", i),
                        f"undeclared contact {contact!r}; declared contacts: {declared}",
                    )
                if contact in stratum.contacts[:i]:
                    raise doc.error((*spath, "contacts", i), f"contact {contact!r} listed twice")
            key = frozenset(stratum.contacts)
            if key in by_contacts:
                raise doc.error(
                    (*spath, "contacts"),
                    f"stratum {name!r} has the same contacts as stratum {by_contacts[key]!r}",
                )
            by_contacts[key] = name
            rates = _dynamics(
                doc,
                (*spath, "dynamics"),
                stratum.dynamics,
                states,
                inputs,
                all_symbols,
                parameter_names,
                parameters,
            )
            strata[name] = StratumSpec(
                name, tuple(stratum.contacts), rates, doc.line(spath), stratum.description
            )

    warnings: list[str] = []
    used_contacts = {c for s in strata.values() for c in s.contacts}
    for name in contacts:
        if name not in used_contacts:
            warnings.append(
                _warning(doc, ("contacts", name), f"contact {name!r} is used by no stratum")
            )
    used_symbols: set[sympy.Symbol] = set()
    for stratum in strata.values():
        for rate in stratum.dynamics:
            used_symbols |= rate.free_symbols
    for i, u in enumerate(inputs):
        if u not in used_symbols:
            warnings.append(
                _warning(doc, ("inputs", i), f"input {u.name!r} appears in no stratum's dynamics")
            )

    return ProblemSpec(
        name=model.name,
        description=model.description,
        path=path,
        states=states,
        inputs=inputs,
        parameters=parameters,
        parameter_symbols=parameter_symbols,
        contacts=contacts,
        strata=strata,
        limits=dict(model.limits),
        warnings=tuple(warnings),
        parameter_sources=dict(model.parameters),
        drawing=build_drawing(doc, states, parameter_symbols, parameters, tuple(contacts)),
        drawing_source=None if model.drawing is None else dict(model.drawing),
    )


def load_problem(path: str | Path) -> ProblemSpec:
    """Load and check a problem file.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    ProblemSpec
        The problem, expressions over real symbols, parameters not substituted.

    Raises
    ------
    ConfigError
        If the file is missing, not valid YAML or not a valid problem; the error names the file,
        the line and the field.
    """
    file_path = Path(path)
    return build_problem(load_yaml(file_path), path=file_path)
