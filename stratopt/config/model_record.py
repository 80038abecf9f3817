"""The resolved model a plan was solved with, as plain JSON data, and back (plan.json ``model``).

A problem file names parameters whose values a run config may override; the plan records the
model as solved, so that it can be re-simulated without the file:

``name``, ``description``
    As in the problem.
``parameters``
    ``[[name, value], ...]`` in declaration order, the values after every override (numbers: a
    parameter defined from others is recorded with its value).
``states``, ``inputs``
    The names, in vector order.
``contacts``
    ``[{name, level, label, surface}, ...]`` in declaration order, ``level`` an expression text.
``strata``
    ``[{name, contacts, dynamics, description}, ...]`` in declaration order; ``dynamics`` maps each
    state with a nonzero rate to its expression text (the others have rate 0).
``smooth``
    True when the problem was written with top-level ``dynamics:`` (one stratum ``S0``).
``limits``, ``drawing``
    The problem's sections as written (``drawing`` null when absent).

Expressions keep the parameters as names (``l*u1 - l*u2``); they are printed by
:func:`expression_text` in the grammar of :mod:`stratopt.expr` (``abs``, ``exp(1)``, floats as
their shortest round-trip ``repr``) and read back by :func:`problem_from_record` through the same
schema and the same safe parser as a problem file (never ``eval``, never ``sympify``). Printing is
checked: :func:`model_record` refuses an expression whose text does not parse back to the same
expression.

:func:`model_hash` is the SHA-256 of the record's canonical JSON (sorted keys, no spaces); two
models with the same hash have the same states, inputs, parameter values, dynamics, contacts,
limits and drawing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import sympy
from sympy.printing.str import StrPrinter

from stratopt.config.errors import ConfigError
from stratopt.config.problem import SMOOTH_STRATUM, ProblemSpec, build_problem
from stratopt.config.yaml_positions import PositionedDocument
from stratopt.expr import ExpressionError, parse_expression
from stratopt.plan import record_hash

__all__ = [
    "RECORD_SOURCE",
    "expression_text",
    "model_hash",
    "model_record",
    "problem_from_record",
]

RECORD_SOURCE = "plan.json: model"
"""File name shown in the errors of a recorded model."""


class _Printer(StrPrinter):
    """SymPy's ``str`` printer, restricted to what :mod:`stratopt.expr` parses back."""

    def _print_Float(self, expr: sympy.Float) -> str:
        value = float(expr)
        if not math.isfinite(value):
            raise ExpressionError(f"{expr} is not a finite number")
        return repr(value)

    def _print_Abs(self, expr: sympy.Abs) -> str:
        return f"abs({self._print(expr.args[0])})"

    def _print_Exp1(self, expr: sympy.Expr) -> str:
        return "exp(1)"


_PRINTER = _Printer({"full_prec": True})


def expression_text(expr: sympy.Expr, symbols: Mapping[str, sympy.Symbol], where: str) -> str:
    """The text of ``expr`` in the grammar of :mod:`stratopt.expr`, checked to parse back.

    Parameters
    ----------
    expr : sympy.Expr
        An expression over ``symbols``.
    symbols : mapping of str to sympy.Symbol
        The names it may use (states, inputs, parameters).
    where : str
        The field, for errors (``strata.S1.dynamics.x``).

    Raises
    ------
    ConfigError
        When the text does not parse back to ``expr`` (a function the parser does not know).
    """
    try:
        text = _PRINTER.doprint(sympy.sympify(expr))
        back = parse_expression(text, symbols, exponent_symbols=tuple(symbols))
    except ExpressionError as exc:
        raise ConfigError(
            f"cannot record {expr} as an expression: {exc.reason}", field=where
        ) from None
    if back != expr and not sympy.expand(back - expr) == 0:
        raise ConfigError(
            f"cannot record {expr} as an expression: its text {text!r} reads back as {back}",
            field=where,
        )
    return text


def model_record(problem: ProblemSpec) -> dict[str, Any]:
    """The resolved model of ``problem`` as JSON data (the module docstring lists the fields)."""
    symbols = problem.symbols
    contacts = [
        {
            "name": c.name,
            "level": expression_text(c.level, symbols, f"contacts.{c.name}.level"),
            "label": c.label,
            "surface": c.surface,
        }
        for c in problem.contacts.values()
    ]
    strata = []
    for st in problem.strata.values():
        dynamics = {
            state.name: expression_text(rate, symbols, f"strata.{st.name}.dynamics.{state.name}")
            for state, rate in zip(problem.states, st.dynamics, strict=True)
            if rate != 0
        }
        strata.append(
            {
                "name": st.name,
                "contacts": list(st.contacts),
                "dynamics": dynamics,
                "description": st.description,
            }
        )
    smooth = problem.is_smooth and list(problem.strata) == [SMOOTH_STRATUM]
    return {
        "name": problem.name,
        "description": problem.description,
        "parameters": [
            [p.name, float(problem.parameters[p.name])] for p in problem.parameter_symbols
        ],
        "states": list(problem.state_names),
        "inputs": list(problem.input_names),
        "contacts": contacts,
        "strata": strata,
        "smooth": smooth,
        "limits": _plain(problem.limits),
        "drawing": None if problem.drawing_source is None else _plain(problem.drawing_source),
    }


def model_hash(record: Mapping[str, Any]) -> str:
    """``sha256:<hex>`` of the canonical JSON of ``record`` (:func:`stratopt.plan.record_hash`)."""
    return record_hash(dict(record))


def problem_from_record(record: Mapping[str, Any], source: str = RECORD_SOURCE) -> ProblemSpec:
    """The :class:`ProblemSpec` of a recorded model, through the problem files' own checks.

    The record is turned back into the content of a problem file (the parameters as numbers) and
    built by :func:`stratopt.config.problem.build_problem`: the same pydantic schema, the same safe
    expression parser and the same driftless checks as a file.

    Raises
    ------
    ConfigError
        Naming ``source`` and the field, for a record that is not a model or not a valid problem.
    """
    data = _problem_data(record, source)
    return build_problem(PositionedDocument(source, data, {}), path=None)


def _problem_data(record: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The problem-file content of a record (checked for shape; the schema checks the rest)."""

    def fail(field: str, reason: str) -> ConfigError:
        return ConfigError(reason, file=source, field=field)

    if not isinstance(record, Mapping):
        raise fail("", "expected a JSON object")
    for key in ("name", "parameters", "states", "inputs", "contacts", "strata"):
        if key not in record:
            raise fail(key, f"missing field {key!r}")
    parameters: dict[str, Any] = {}
    raw_parameters = record["parameters"]
    if not isinstance(raw_parameters, list):
        raise fail("parameters", "expected a list of [name, value] pairs")
    for i, pair in enumerate(raw_parameters):
        if not (isinstance(pair, list) and len(pair) == 2 and isinstance(pair[0], str)):
            raise fail(f"parameters[{i}]", "expected [name, value]")
        parameters[pair[0]] = pair[1]
    contacts: dict[str, Any] = {}
    for i, c in enumerate(_list(record["contacts"], "contacts", fail)):
        if not isinstance(c, Mapping) or not isinstance(c.get("name"), str):
            raise fail(f"contacts[{i}]", "expected an object with a name")
        contacts[c["name"]] = {
            k: c[k] for k in ("level", "label", "surface") if c.get(k) is not None
        }
    strata: dict[str, Any] = {}
    for i, s in enumerate(_list(record["strata"], "strata", fail)):
        if not isinstance(s, Mapping) or not isinstance(s.get("name"), str):
            raise fail(f"strata[{i}]", "expected an object with a name")
        strata[s["name"]] = {
            k: s[k] for k in ("contacts", "dynamics", "description") if s.get(k) is not None
        }
    data: dict[str, Any] = {
        "name": record["name"],
        "parameters": parameters,
        "states": record["states"],
        "inputs": record["inputs"],
    }
    if record.get("description") is not None:
        data["description"] = record["description"]
    if record.get("smooth", False):
        if len(strata) != 1 or contacts:
            raise fail("smooth", "a smooth model has one stratum and no contacts")
        data["dynamics"] = next(iter(strata.values())).get("dynamics", {})
    else:
        data["contacts"] = contacts
        data["strata"] = strata
    if record.get("limits"):
        data["limits"] = record["limits"]
    if record.get("drawing") is not None:
        data["drawing"] = record["drawing"]
    return data


def _list(value: Any, field: str, fail) -> list[Any]:
    if not isinstance(value, list):
        raise fail(field, "expected a list")
    return value


def _plain(value: Any) -> Any:
    """``value`` as JSON data (mappings to dicts, tuples to lists); refuses anything else."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"{value!r} is not a finite number", field="limits or drawing")
        return value
    raise ConfigError(
        f"cannot record a {type(value).__name__} in a plan (expected JSON data)",
        field="limits or drawing",
    )
