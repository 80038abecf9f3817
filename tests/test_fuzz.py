"""Fuzzing (hypothesis) of the expression parser and the YAML loaders.

Whatever the text, the parser returns a SymPy expression built from the whitelist or raises
ExpressionError with a message; the loaders return a spec or raise ConfigError naming the file.
Nothing else may escape (no other exception type, no traceback reaching the user).
"""

from __future__ import annotations

import importlib.util
import string
import sys
from pathlib import Path

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stratopt.config import ConfigError, load_problem, load_run
from stratopt.expr import ALLOWED_FUNCTIONS, ExpressionError, parse_expression

SYMBOLS = {n: sp.Symbol(n, real=True) for n in ("x", "y", "th", "u", "l")}
ALPHABET = string.ascii_letters + string.digits + " +-*/().,_[]{}'\"^%<>=!@#$&|~:;\\\n\t"
FUZZ_CASES = 2000
YAML_CASES = 600
CLI_FUZZ_CASES = 200
"""Examples of the in-process CLI fuzzer (benchmarks/fuzz_inputs.py runs 5000)."""

tokens = st.sampled_from(
    [
        *SYMBOLS,
        *ALLOWED_FUNCTIONS,
        "pi",
        "+",
        "-",
        "*",
        "/",
        "**",
        "(",
        ")",
        ",",
        "1",
        "2.5",
        "1e3",
        "0",
        "__import__",
        "os",
        ".",
        "__class__",
        "lambda",
        "[",
        "]",
        "'s'",
        "^",
        "9" * 30,
        "nan",
        "inf",
        "1j",
        "==",
        "if",
        "else",
        ":",
    ]
)


@settings(max_examples=FUZZ_CASES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(alphabet=ALPHABET, max_size=60))
def test_parser_never_escapes_on_random_text(text):
    try:
        expr = parse_expression(text, SYMBOLS)
    except ExpressionError as exc:
        assert str(exc)
    else:
        assert isinstance(expr, sp.Basic)
        assert expr.free_symbols <= set(SYMBOLS.values())


@settings(max_examples=FUZZ_CASES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(tokens, min_size=1, max_size=14).map(" ".join))
def test_parser_never_escapes_on_token_soup(text):
    try:
        expr = parse_expression(text, SYMBOLS)
    except ExpressionError as exc:
        assert str(exc)
    else:
        assert expr.free_symbols <= set(SYMBOLS.values())


PROBLEM_TEMPLATE = """name: fuzz
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: {a}
  y: {b}
  th: {c}
"""


@settings(
    max_examples=YAML_CASES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    st.text(alphabet=ALPHABET, max_size=20),
    st.sampled_from(["cos(th)*v", "v", "w", "v*w", "x", "sin(", "v**2", "0"]),
    st.text(alphabet=ALPHABET, max_size=12),
)
def test_problem_loader_never_escapes(tmp_path_factory, a, b, c):
    path = tmp_path_factory.mktemp("fz") / "p.yaml"
    path.write_text(PROBLEM_TEMPLATE.format(a=a, b=b, c=c), encoding="utf-8")
    try:
        load_problem(path)
    except ConfigError as exc:
        assert str(path) in str(exc)


@settings(
    max_examples=YAML_CASES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(st.text(alphabet=ALPHABET, max_size=200))
def test_yaml_loaders_never_escape_on_random_documents(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fz") / "r.yaml"
    path.write_text(text, encoding="utf-8")
    for loader in (load_problem, load_run):
        try:
            loader(path)
        except ConfigError as exc:
            assert str(path) in str(exc)


def _cli_fuzzer():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "fuzz_inputs.py"
    spec = importlib.util.spec_from_file_location("fuzz_inputs", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_cli_fuzz_has_no_internal_error_and_no_slow_case():
    """check / solve / simulate on hypothesis-generated problem files and run configs (YAML
    structure and expressions), in process: never exit 1, never a traceback, every example under
    10 s; the codes show that valid models were solved too, not only rejected."""
    fuzzer = _cli_fuzzer()
    tally = fuzzer.fuzz(CLI_FUZZ_CASES, seed_value=0)
    assert tally.failures == []
    assert tally.examples == CLI_FUZZ_CASES
    assert 1 not in tally.codes
    assert tally.codes[0] > 0 and tally.codes[2] > 0
    assert max(seconds for seconds, _ in tally.slowest) < fuzzer.CASE_SECONDS
