"""Fuzz the command line in process with hypothesis: YAML structure and expressions.

Every example writes a problem file (random structure: keys of the schema and others, scalars of
every YAML kind, anchors and aliases, nesting; rates built from a grammar of states, inputs,
numbers, operators and the allowed functions), and, for half of the examples, a run config and a
plan file on top of it; it then runs ``stratopt check`` (and ``solve`` or ``simulate``) through
typer's CliRunner in this process. An example fails when the exit code is 1 (an internal error),
when a traceback is printed, or when the command takes longer than ``--case-seconds``.

Run (about 25 minutes for 5000 examples on 2 shared cores)::

    python benchmarks/fuzz_inputs.py --examples 5000 --seed 1

It prints the exit-code histogram, the slowest cases and the count of failures (0 expected), and
exits 1 if there was any. ``tests/test_fuzz.py`` runs the same property with fewer examples.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASE_SECONDS = 10.0
"""Longest wall time one example (all its commands) may take."""
DEFAULT_EXAMPLES = 5000
STATES = ("x", "y", "th")
INPUTS = ("v", "w")
FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "abs", "atan", "tanh", "cosh")
NUMBERS = ("1", "2", "0.5", "pi", "-1") * 3 + ("0", "1e-9", "1e3", "1e308", "1e-300", "99999999999")
"""Leaves of the grammar: ordinary numbers three times as often as extreme ones."""


TAME_NUMBERS = ("1", "2", "0.5", "pi", "l")
TAME_FUNCTIONS = ("sin", "cos", "exp", "atan", "tanh")


def _expressions(
    variables: tuple[str, ...],
    numbers: tuple[str, ...] = NUMBERS + ("l",),
    functions: tuple[str, ...] = FUNCTIONS,
    max_leaves: int = 10,
) -> st.SearchStrategy[str]:
    """Expression text from a grammar (parenthesised, so any tree is well formed)."""
    leaves = st.sampled_from(variables + numbers)

    def extend(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
        binary = st.tuples(children, st.sampled_from(["+", "-", "*", "/", "**"]), children).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"
        )
        call = st.tuples(st.sampled_from(functions), children).map(lambda t: f"{t[0]}({t[1]})")
        return st.one_of(binary, call)

    return st.recursive(leaves, extend, max_leaves=max_leaves)


state_expressions = st.one_of(
    _expressions(STATES, TAME_NUMBERS, TAME_FUNCTIONS, max_leaves=5),
    _expressions(STATES, TAME_NUMBERS, TAME_FUNCTIONS, max_leaves=5),
    _expressions(STATES),
)
"""Coefficients g(x) of a rate: two thirds from a tame grammar (models that load and solve), one
third from the full one (extreme numbers, every function)."""


@st.composite
def rates(draw) -> str:
    """A rate: mostly linear in the inputs without drift (so the model loads and runs), sometimes
    anything (nonlinear, drift, garbage characters)."""
    kind = draw(st.integers(0, 11))
    if kind < 9:
        terms = [
            f"({draw(state_expressions)})*{u}" for u in INPUTS if draw(st.booleans()) or u == "v"
        ]
        return " + ".join(terms)
    if kind < 11:
        return draw(_expressions(STATES + INPUTS))
    return draw(st.text(alphabet="xyvw+-*/()0123456789.e^%_[]{}' ", max_size=30))


yaml_scalars = st.one_of(
    st.sampled_from(
        [".inf", "-.inf", ".nan", "~", "true", "no", "0x1F", "1e400", "9" * 5000, "''", "[]"]
    ),
    st.integers(-(10**30), 10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(alphabet="abcxyz019_-. ", max_size=12).map(json.dumps),
)


@st.composite
def problem_documents(draw) -> str:
    """A problem YAML text: a valid skeleton mutated at the structure level."""
    doc: dict[str, Any] = {
        "name": "fz",
        "states": list(STATES),
        "inputs": list(INPUTS),
        "parameters": {"l": draw(st.sampled_from(["0.5", "2", "1e300", "-1", "0"]))},
        "dynamics": {s: draw(rates()) for s in STATES},
    }
    if draw(st.integers(0, 3)) == 0:
        doc["limits"] = {
            draw(st.sampled_from(["velocity", "acceleration", "speed"])): {
                draw(st.sampled_from(["v", "w", "zz", "x"])): draw(yaml_scalars)
            }
        }
    text = yaml.safe_dump(doc, sort_keys=False, width=10_000)
    mutation = draw(st.integers(0, 20))
    if mutation == 0:  # a key replaced by an arbitrary scalar
        key = draw(st.sampled_from(list(doc)))
        text = text.replace(f"{key}:", f"{key}: {draw(yaml_scalars)}\n_old_{key}:", 1)
    elif mutation == 1:  # an unknown key
        text += f"{draw(st.text(alphabet='abcxyz_', min_size=1, max_size=8))}: 1\n"
    elif mutation == 2:  # anchors and aliases, possibly recursive
        text += "extra: &a [1, *a]\n" if draw(st.booleans()) else "p: &b {q: 1}\nr: *b\n"
    elif mutation == 3:  # deep nesting
        depth = draw(st.integers(10, 3000))
        text += "deep: " + "[" * depth + "]" * depth + "\n"
    elif mutation == 4:  # a stratified version with a contact
        text = text.replace("dynamics:", "contacts: {c: y}\nstrata:\n  S0:\n    dynamics:", 1)
        text = text.replace("\n  x:", "\n      x:").replace("\n  y:", "\n      y:")
        text = text.replace("\n  th:", "\n      th:")
    elif mutation == 5:  # tabs, truncation
        text = text.replace("  ", "\t", 1) if draw(st.booleans()) else text[: len(text) // 2]
    elif mutation == 6:  # a state list that is not one
        text = text.replace("states: [x, y, th]", f"states: {draw(yaml_scalars)}", 1)
    return text


@st.composite
def run_documents(draw) -> dict[str, Any]:
    """A run config over the fuzzed problem (start, goal and options, some of them bad)."""
    number = st.one_of(
        st.floats(-1, 1, allow_nan=False),
        st.floats(-1, 1, allow_nan=False),
        st.floats(-1, 1, allow_nan=False),
        st.sampled_from([1e12, -1e12, 0.0, float("inf"), float("nan"), 1e308]),
    )
    run: dict[str, Any] = {
        "name": "fz_run",
        "problem": "p.yaml",
        "start": [draw(number) for _ in STATES],
        "waypoints": [[draw(number) for _ in STATES]],
        "planner": {
            "order": draw(st.sampled_from([2, 2, 2, 3, 3, 1, 9, 0])),
            "tolerance": draw(st.sampled_from([1e-6, 1e-2, 1e-2, 1e-2, float("inf"), 0.0, -1.0])),
            "max_iterations": draw(st.sampled_from([1, 2, 3])),
        },
        "segmenter": {"bisection": False},
    }
    if draw(st.booleans()):
        run["gait"] = {"lift_duration": draw(st.sampled_from([0.1, 1e12, float("nan")]))}
    return run


@dataclass
class Tally:
    """What the fuzzing saw."""

    codes: collections.Counter = field(default_factory=collections.Counter)
    commands: int = 0
    examples: int = 0
    slowest: list[tuple[float, str]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)


def _invoke(args: list[str]) -> tuple[int, str, float]:
    from typer.testing import CliRunner

    from stratopt.cli import app

    start = time.perf_counter()
    result = CliRunner().invoke(app, args)
    return result.exit_code, result.stdout + result.stderr, time.perf_counter() - start


def run_example(directory: Path, problem_text: str, run: dict[str, Any] | None, tally: Tally):
    """Write the files of one example, run its commands, record codes and failures."""
    problem = directory / "p.yaml"
    problem.write_text(problem_text, encoding="utf-8")
    commands = [["check", str(problem), "-k", "2", "-q"]]
    if run is not None:
        config = directory / "run.yaml"
        config.write_text(json.dumps(run), encoding="utf-8")  # JSON is YAML (NaN, Infinity too)
        commands.append(["solve", str(config), "-o", str(directory / "out"), "-q"])
    total = 0.0
    for args in commands:
        code, output, elapsed = _invoke(args)
        total += elapsed
        tally.codes[code] += 1
        tally.commands += 1
        label = f"{args[0]} {problem_text[:160]!r} run={run!r}"[:400]
        if code == 1 or "Traceback" in output:
            tally.failures.append(f"exit {code}: {label}\n{output[-600:]}")
        if (plan := directory / "out" / "plan.json").is_file() and args[0] == "solve":
            sim_code, sim_out, sim_elapsed = _invoke(["simulate", str(plan), "-q"])
            total += sim_elapsed
            tally.codes[sim_code] += 1
            tally.commands += 1
            if sim_code == 1 or "Traceback" in sim_out:
                tally.failures.append(f"simulate exit {sim_code}: {label}\n{sim_out[-600:]}")
    tally.examples += 1
    tally.slowest = sorted([*tally.slowest, (total, label)], reverse=True)[:5]
    if total > CASE_SECONDS:
        tally.failures.append(f"{total:.1f} s > {CASE_SECONDS} s: {label}")


def fuzz(examples: int, seed_value: int = 0, case_seconds: float = CASE_SECONDS) -> Tally:
    """Run ``examples`` hypothesis examples; return the tally (no exception on failures)."""
    global CASE_SECONDS
    CASE_SECONDS = case_seconds
    tally = Tally()
    root = Path(tempfile.mkdtemp(prefix="stratopt-fuzz-"))
    os.environ.setdefault("STRATOPT_CACHE_DIR", str(root / "cache"))

    @seed(seed_value)
    @settings(
        max_examples=examples,
        deadline=None,
        database=None,
        derandomize=False,
        suppress_health_check=list(HealthCheck),
    )
    @given(problem_documents(), st.one_of(st.none(), run_documents()))
    def property_(problem_text: str, run: dict[str, Any] | None) -> None:
        directory = Path(tempfile.mkdtemp(dir=root))
        run_example(directory, problem_text, run, tally)

    property_()
    return tally


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=DEFAULT_EXAMPLES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--case-seconds", type=float, default=CASE_SECONDS)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    tally = fuzz(args.examples, args.seed, args.case_seconds)
    print(
        f"{tally.examples} examples, {tally.commands} commands in {time.perf_counter() - start:.0f} s"
    )
    print("exit codes:", dict(sorted(tally.codes.items())))
    print("slowest examples:")
    for seconds, label in tally.slowest:
        print(f"  {seconds:.2f} s  {label[:200]}")
    print(f"failures: {len(tally.failures)}")
    for failure in tally.failures[:20]:
        print("  " + failure.replace("\n", "\n    "))
    return 1 if tally.failures else 0


if __name__ == "__main__":
    sys.exit(main())
