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
    "DICT_SOURCE",
    "RECORD_SOURCE",
    "SYMPY_SOURCE",
    "expression_source",
    "problem_from_dict",
    "problem_from_sympy",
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


def expression_source(expr: Any, where: str) -> str | int | float:
    """The text of one expression given in Python: a string as it is, an int or float as it is,
    a SymPy expression printed in the parser's grammar (:func:`expression_text` without the
    read-back check, which the problem loader then does by parsing it).

    Raises
    ------
    ConfigError
        Naming ``where`` for anything else (a bool, a list, an object).
    """
    if isinstance(expr, bool):
        raise ConfigError(f"expected an expression, got {expr!r}", file=SYMPY_SOURCE, field=where)
    if isinstance(expr, (str, int, float)):
        return expr
    if isinstance(expr, sympy.Basic):
        try:
            return _PRINTER.doprint(expr)
        except ExpressionError as exc:
            raise ConfigError(exc.reason, file=SYMPY_SOURCE, field=where) from None
    raise ConfigError(
        f"expected a SymPy expression, a string or a number, got {type(expr).__name__}",
        file=SYMPY_SOURCE,
        field=where,
    )


SYMPY_SOURCE = "<sympy>"
"""File name shown in the errors of a problem built by :func:`problem_from_sympy`."""
DICT_SOURCE = "<dict>"
"""File name shown in the errors of a problem built by :func:`problem_from_dict`."""


def problem_from_dict(data: Mapping[str, Any], source: str = DICT_SOURCE) -> ProblemSpec:
    """A problem from the content of a problem file as a mapping (``states``, ``inputs``,
    ``dynamics`` or ``contacts``/``strata``, ``parameters``, ``limits``, ``drawing``).

    The same pydantic schema, safe expression parser and driftless checks as a file; errors name
    ``source`` and the field (``<dict>: strata.S1.dynamics.x: ...``).

    Raises
    ------
    ConfigError
        For anything a problem file would be refused for.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a mapping, got {type(data).__name__}", file=source)
    return build_problem(PositionedDocument(source, dict(data), {}), path=None)


def _name(item: Any, where: str) -> str:
    """The name of a state, input, parameter or contact given as a string or a SymPy symbol."""
    if isinstance(item, str):
        return item
    if isinstance(item, sympy.Symbol):
        return item.name
    raise ConfigError(
        f"expected a name or a SymPy symbol, got {item!r}", file=SYMPY_SOURCE, field=where
    )


def _rates(
    dynamics: Mapping[Any, Any] | Any, states: list[str], where: str
) -> dict[str, str | int | float]:
    """State name -> expression text of a mapping (keys names or symbols) or a sequence (a SymPy
    Matrix too) in state order."""
    if isinstance(dynamics, Mapping):
        out = {}
        for key, rate in dynamics.items():
            name = _name(key, where)
            out[name] = expression_source(rate, f"{where}.{name}")
        return out
    if isinstance(dynamics, (sympy.MatrixBase, list, tuple)):
        items = list(dynamics)
    else:
        raise ConfigError(
            f"expected a mapping state -> rate or one rate per state, got "
            f"{type(dynamics).__name__}",
            file=SYMPY_SOURCE,
            field=where,
        )
    if len(items) != len(states):
        raise ConfigError(
            f"{len(items)} rates for {len(states)} states ({', '.join(states)})",
            file=SYMPY_SOURCE,
            field=where,
        )
    return {
        s: expression_source(r, f"{where}.{s}")
        for s, r in zip(states, items, strict=True)
        if not (isinstance(r, (int, float, sympy.Basic)) and r == 0)
    }


def problem_from_sympy(
    name: str,
    states: Any,
    inputs: Any,
    *,
    dynamics: Mapping[Any, Any] | Any = None,
    strata: Mapping[str, Mapping[str, Any]] | None = None,
    contacts: Mapping[Any, Any] | None = None,
    parameters: Mapping[Any, float] | None = None,
    limits: Mapping[str, Any] | None = None,
    description: str | None = None,
    drawing: Mapping[str, Any] | None = None,
) -> ProblemSpec:
    """A problem from SymPy expressions, checked as a problem file is.

    Each expression is printed in the grammar of :mod:`stratopt.expr` and the result built by
    :func:`problem_from_dict`: the same schema, the same safe parser (a function it does not know
    is an error naming the field) and the driftless check ``f(x, 0) = 0``,
    ``d^2 f / du_j du_k = 0``.

    Parameters
    ----------
    name : str
        Name of the problem.
    states, inputs : sequence of sympy.Symbol or str
        In vector order.
    dynamics : mapping or sequence, optional
        Smooth problem: the rate of each state, a mapping (keys symbols or names; states left out
        have rate 0) or one expression per state (a list or a SymPy Matrix).
    strata : mapping, optional
        Stratified problem: ``{name: {"contacts": [...], "dynamics": ..., "description": ...}}``
        (``dynamics`` as above). Give ``dynamics`` or ``strata``.
    contacts : mapping, optional
        ``{name: level}`` or ``{name: {"level": level, "label": ..., "surface": ...}}``.
    parameters : mapping, optional
        Parameter values by symbol or name; the expressions keep them as symbols.
    limits, drawing : mapping, optional
        As the ``limits:`` and ``drawing:`` sections of a problem file.
    description : str, optional

    Returns
    -------
    ProblemSpec

    Raises
    ------
    ConfigError
        Naming ``<sympy>`` and the field (``strata.S1.dynamics.x``).
    """
    state_names = [_name(s, f"states[{i}]") for i, s in enumerate(_sequence(states, "states"))]
    input_names = [_name(u, f"inputs[{i}]") for i, u in enumerate(_sequence(inputs, "inputs"))]
    data: dict[str, Any] = {"name": name, "states": state_names, "inputs": input_names}
    if description is not None:
        data["description"] = description
    if parameters:
        data["parameters"] = {
            _name(k, "parameters"): expression_source(v, f"parameters.{_name(k, 'parameters')}")
            for k, v in parameters.items()
        }
    if contacts:
        table: dict[str, Any] = {}
        for key, value in contacts.items():
            cname = _name(key, "contacts")
            if isinstance(value, Mapping):
                entry = dict(value)
                if "level" in entry:
                    entry["level"] = expression_source(entry["level"], f"contacts.{cname}.level")
                table[cname] = entry
            else:
                table[cname] = {"level": expression_source(value, f"contacts.{cname}.level")}
        data["contacts"] = table
    if dynamics is not None:
        data["dynamics"] = _rates(dynamics, state_names, "dynamics")
    if strata is not None:
        if not isinstance(strata, Mapping):
            raise ConfigError(
                "expected a mapping name -> stratum", file=SYMPY_SOURCE, field="strata"
            )
        table = {}
        for sname, stratum in strata.items():
            if not isinstance(stratum, Mapping):
                raise ConfigError(
                    "expected a mapping with contacts and dynamics",
                    file=SYMPY_SOURCE,
                    field=f"strata.{sname}",
                )
            entry = dict(stratum)
            entry["contacts"] = [
                _name(c, f"strata.{sname}.contacts") for c in entry.get("contacts", [])
            ]
            if "dynamics" in entry:
                entry["dynamics"] = _rates(
                    entry["dynamics"], state_names, f"strata.{sname}.dynamics"
                )
            table[str(sname)] = entry
        data["strata"] = table
    if limits is not None:
        data["limits"] = dict(limits)
    if drawing is not None:
        data["drawing"] = dict(drawing)
    return problem_from_dict(data, SYMPY_SOURCE)


def _sequence(value: Any, where: str) -> list[Any]:
    if isinstance(value, (str, sympy.Basic)) or not hasattr(value, "__iter__"):
        raise ConfigError(
            f"expected a sequence of names or symbols, got {value!r}",
            file=SYMPY_SOURCE,
            field=where,
        )
    return list(value)
