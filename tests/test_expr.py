"""Tests of the whitelist expression parser (stratopt.expr)."""

from __future__ import annotations

import math

import pytest
import sympy

from stratopt.expr import (
    ALLOWED_FUNCTIONS,
    MAX_EXPONENT,
    MAX_EXPRESSION_LENGTH,
    ExpressionError,
    SourceLocation,
    parse_constant,
    parse_expression,
)

NAMES = ("x", "y", "th", "u1", "u2", "l")
SYM = {name: sympy.Symbol(name, real=True) for name in NAMES}
x, y, th, u1, u2, l = (SYM[n] for n in NAMES)
FILE_COLUMN = 20
LOC = SourceLocation(file="p.yaml", line=7, column=FILE_COLUMN, field="dynamics.x")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x", x),
        ("cos(th)*u1", sympy.cos(th) * u1),
        ("sin(th)*(u1 + u2)", sympy.sin(th) * (u1 + u2)),
        ("l*u1 - l*u2", l * u1 - l * u2),
        ("-x", -x),
        ("+x", x),
        ("x**2", x**2),
        ("x**-2", x**-2),
        ("x**(1/2)", sympy.sqrt(x)),
        ("x**l", x**l),
        ("2", sympy.Integer(2)),
        (2, sympy.Integer(2)),
        (0.5, sympy.Float(0.5)),
        ("0.5*x", sympy.Float(0.5) * x),
        ("x/2", x / 2),
        ("tan(th)/l*u1", sympy.tan(th) / l * u1),
        ("atan2(y, x)", sympy.atan2(y, x)),
        ("abs(x)", sympy.Abs(x)),
        ("sqrt(x**2 + y**2)", sympy.sqrt(x**2 + y**2)),
        ("exp(x) + log(y)", sympy.exp(x) + sympy.log(y)),
        ("tanh(x) + sinh(x) + cosh(x)", sympy.tanh(x) + sympy.sinh(x) + sympy.cosh(x)),
        ("asin(x) + acos(x) + atan(x)", sympy.asin(x) + sympy.acos(x) + sympy.atan(x)),
        ("pi/2", sympy.pi / 2),
        ("  x + y  ", x + y),
        ("1e-3*x", sympy.Float(1e-3) * x),
    ],
)
def test_valid_expressions(text: str | int | float, expected: sympy.Expr) -> None:
    result = parse_expression(text, SYM, exponent_symbols=["l"])
    assert sympy.simplify(result - expected) == 0
    assert result.free_symbols <= set(SYM.values())


def test_integers_stay_integers() -> None:
    assert isinstance(parse_expression("2", SYM), sympy.Integer)
    assert parse_expression("2*x", SYM).as_coeff_Mul()[0] == sympy.Integer(2)


def test_all_functions_callable() -> None:
    for name in ALLOWED_FUNCTIONS:
        text = f"{name}(x, y)" if name == "atan2" else f"{name}(x)"
        assert parse_expression(text, SYM).has(x)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("__import__('os')", "unknown function"),
        ("x.__class__", "attribute"),
        ("().__class__", "attribute"),
        ("lambda: 1", "lambda"),
        ("x[0]", "indexing"),
        ("open('f')", "unknown function 'open'"),
        ("eval('1')", "unknown function 'eval'"),
        ("exec('1')", "unknown function 'exec'"),
        ("x if y else 1", "conditional"),
        ("x ^ 2", "**"),
        ("2**1000000", "exponent"),
        (f"x**{MAX_EXPONENT + 1}", "exponent"),
        ("x**(y**99)", "exponent"),
        ("x**y", "exponent"),
        ("x**exp(exp(exp(100)))", "value of exp(): value is not finite"),  # overflows first
        ("nan", "unknown name 'nan'"),
        ("inf", "unknown name 'inf'"),
        ("1e999", "not finite"),
        ("1j", "complex"),
        ('"s"', "string"),
        ("x < 1", "comparison"),
        ("x and y", "boolean"),
        ("sin(x=1)", "keyword"),
        ("sin(*x)", "starred"),
        ("sin(x, y)", "takes 1 argument"),
        ("atan2(x)", "takes 2 arguments"),
        ("foo(x)", "unknown function 'foo'"),
        ("x.real()", "only the allowed functions"),
        ("zz + 1", "unknown name 'zz'"),
        ("_x", "'_'"),
        ("__builtins__", "'_'"),
        ("sin", "is a function"),
        ("x(1)", "not a function"),
        ("x % 2", "'%'"),
        ("x // 2", "'//'"),
        ("~x", "'~'"),
        ("not x", "'not'"),
        ("True", "True"),
        ("[x]", "lists"),
        ("(x, y)", "tuples"),
        ("{1: 2}", "dictionaries"),
        ("[i for i in x]", "comprehensions"),
        ("f'{x}'", "strings"),
        ("(y := 1)", "assignment"),
        ("x +", "invalid syntax"),
        ("(x", "never closed"),
        ("", "empty"),
        ("   ", "empty"),
        ("1/0", "division by zero"),
        ("0**-1", "division by zero"),
        ("x" * (MAX_EXPRESSION_LENGTH + 1), "longer than"),
        ("-" * 150 + "x", "nested"),
        ("x; import os", "invalid syntax"),
    ],
)
def test_hostile_or_invalid_rejected(text: str, fragment: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, SYM, location=LOC)
    assert fragment in str(info.value)
    assert info.value.location.file == "p.yaml"
    assert info.value.location.line == 7
    assert info.value.location.field == "dynamics.x"


@pytest.mark.parametrize("value", [True, None, [1], {"a": 1}, float("nan"), float("inf")])
def test_non_text_values_rejected(value: object) -> None:
    with pytest.raises(ExpressionError):
        parse_expression(value, SYM)  # type: ignore[arg-type]


def test_unknown_name_lists_allowed_and_suggests() -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression("cos(theta)", SYM, location=LOC)
    message = str(info.value)
    assert "unknown name 'theta'" in message
    assert "did you mean 'th'" in message
    for name in (*NAMES, "pi"):
        assert name in message.split("allowed names:")[1]


def test_caret_message_mentions_power() -> None:
    with pytest.raises(ExpressionError, match=r"use \*\* for powers"):
        parse_expression("x ^ 2", SYM)


@pytest.mark.parametrize(
    ("text", "offset"),
    [
        ("zz", 0),
        ("x + zz", 4),
        ("cos(th) * foo(x)", 10),
        ("x ^ 2", 0),
        ("x**99", 3),
        ("sin(x, y=1)", 7),
        ("x + 'a'", 4),
        ("é + zz", 4),  # character columns, not UTF-8 bytes
        ("  zz", 2),  # leading blanks of the scalar are counted
    ],
)
def test_column_points_into_file(text: str, offset: int) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, {**SYM, "é": sympy.Symbol("é")}, location=LOC)
    assert info.value.location.column == FILE_COLUMN + offset
    assert str(info.value).startswith(f"p.yaml:7:{FILE_COLUMN + offset}: dynamics.x: ")


def test_error_string_omits_missing_parts() -> None:
    with pytest.raises(ExpressionError) as info:
        parse_expression("zz", SYM)
    assert str(info.value).startswith("unknown name 'zz'")
    error = ExpressionError("bad", SourceLocation(file="f.yaml", line=3))
    assert str(error) == "f.yaml:3: bad"
    assert error.reason == "bad"


def test_never_evaluates_python() -> None:
    # If the text were passed to eval, this would raise SystemExit rather than ExpressionError.
    with pytest.raises(ExpressionError):
        parse_expression("exit(3)", SYM)


@pytest.mark.parametrize(
    ("text", "parameters", "expected"),
    [
        ("pi/2", None, math.pi / 2),
        (3, None, 3.0),
        (0.25, None, 0.25),
        ("l/2", {"l": 0.4}, 0.2),
        ("2*l**2 + sqrt(4)", {"l": 3.0}, 20.0),
        ("atan2(1, 1)", None, math.pi / 4),
        ("-cos(pi)", None, 1.0),
        ("exp(log(5))", None, 5.0),
        ("1e-9", None, 1e-9),
        ("abs(-2)", None, 2.0),
    ],
)
def test_parse_constant(
    text: str | float, parameters: dict[str, float] | None, expected: float
) -> None:
    assert parse_constant(text, parameters=parameters) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("x", "unknown name 'x'"),
        ("sqrt(-1)", "not real"),
        ("log(0)", "not finite"),
        ("exp(exp(exp(100)))", "not finite"),
        ("l**l", "not finite"),
        ("1/(l - l)", "division by zero"),
        (True, "expected a number"),
    ],
)
def test_parse_constant_rejects(text: str, fragment: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse_constant(text, parameters={"l": 1e6}, location=LOC)
    assert fragment in str(info.value)


@pytest.mark.parametrize("text", ["2x", "1if", "0x1g"])
def test_python_syntax_warnings_are_rejections(text):
    """Text on which Python only warns ('invalid decimal literal') is rejected, not accepted."""
    with pytest.raises(ExpressionError, match="invalid syntax"):
        parse_expression(text, {"x": sympy.Symbol("x")})
