"""Tests of the YAML configuration layer (stratopt.config)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import sympy

from stratopt.config import (
    SMOOTH_STRATUM,
    ConfigError,
    PlannerOptions,
    ProblemSpec,
    load_problem,
    load_run,
    load_yaml,
)
from stratopt.config.kind import is_manipulation_problem, is_relocation_run

BAD = Path(__file__).parent / "data" / "bad"

SMOOTH = """\
name: unicycle
description: a unicycle
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: cos(th)*v
  y: sin(th)*v
  th: w
"""

STRATIFIED = """\
name: hexapod
parameters:
  l: 0.5
  d: l/2
states: [x, y, th, phi1, phi2, h1, h2]
inputs: [u1, u2, u3, u4]
contacts:
  c1: h1
  c2: {level: h2, label: "leg group 2", surface: ground}
strata:
  S12:
    description: both groups down
    contacts: [c1, c2]
    dynamics:
      x: cos(th)*(u1 + u2)
      y: sin(th)*(u1 + u2)
      th: l*u1 - l*u2
      phi1: u1
      phi2: u2
  S1:
    contacts: [c1]
    dynamics: {x: cos(th)*u1, y: sin(th)*u1, th: l*u1, phi1: u1, phi2: u2, h2: u4}
  S2:
    contacts: [c2]
    dynamics: {x: cos(th)*u2, y: sin(th)*u2, th: -d*2*u2, phi1: u1, phi2: u2, h1: u3}
"""

RUN = """\
name: unicycle_parking
problem: problem.yaml
start: {x: 0, y: 0, th: 0}
waypoints:
  - {x: 0, y: 1, t: 2.0}
  - [1, 2, "pi/2"]
  - {th: 0, t: "2*pi"}
planner: {order: 2, tolerance: 1e-9, elements: ["[1, 2]", "[1,[1,2]]"]}
timing: {mode: computed}
"""


def write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path


# -- valid files --------------------------------------------------------------------------------


def test_smooth_problem(tmp_path: Path) -> None:
    spec = load_problem(write(tmp_path, "p.yaml", SMOOTH))
    assert spec.name == "unicycle"
    assert spec.description == "a unicycle"
    assert spec.state_names == ("x", "y", "th")
    assert spec.input_names == ("v", "w")
    assert list(spec.strata) == [SMOOTH_STRATUM]
    stratum = spec.strata[SMOOTH_STRATUM]
    assert stratum.contacts == ()
    assert stratum.line == 5
    x, y, th = spec.states
    v, w = spec.inputs
    assert stratum.dynamics == (sympy.cos(th) * v, sympy.sin(th) * v, w)
    assert all(s.is_real for s in (*spec.states, *spec.inputs))
    assert spec.is_smooth
    assert spec.warnings == ()
    assert spec.contacts == {}


def test_stratified_problem(tmp_path: Path) -> None:
    spec = load_problem(write(tmp_path, "p.yaml", STRATIFIED))
    assert list(spec.strata) == ["S12", "S1", "S2"]
    assert spec.parameters == {"l": 0.5, "d": 0.25}
    assert [p.name for p in spec.parameter_symbols] == ["l", "d"]
    sym = spec.symbols
    l, th, u1, u2 = sym["l"], sym["th"], sym["u1"], sym["u2"]
    s12 = spec.strata["S12"]
    assert s12.contacts == ("c1", "c2")
    assert s12.description == "both groups down"
    assert s12.line == 11
    assert s12.dynamics[2] == l * u1 - l * u2
    assert s12.dynamics[5:] == (0, 0)
    assert spec.strata["S1"].dynamics[6] == sym["u4"]
    # parameters stay symbolic; substituted() replaces them
    assert spec.substituted(s12.dynamics[2]) == 0.5 * u1 - 0.5 * u2
    assert spec.strata["S2"].dynamics[2].has(sym["d"])
    assert spec.contacts["c1"].level == sym["h1"]
    assert spec.contacts["c1"].line == 8
    assert spec.contacts["c2"].label == "leg group 2"
    assert spec.contacts["c2"].surface == "ground"
    assert not spec.is_smooth
    assert spec.substituted(sympy.cos(th)) == sympy.cos(th)
    assert spec.warnings == ()


def test_warnings_unused_contact_and_input(tmp_path: Path) -> None:
    text = """\
name: p
states: [x, h]
inputs: [v, w, spare]
contacts:
  c1: h
  c2: h - 1
strata:
  S1: {contacts: [c1], dynamics: {x: v}}
  S0: {dynamics: {x: v, h: w}}
"""
    path = write(tmp_path, "p.yaml", text)
    spec = load_problem(path)
    assert len(spec.warnings) == 2
    contact_warning, input_warning = spec.warnings
    assert contact_warning.startswith(f"{path}:6: contacts.c2: ")
    assert "c2" in contact_warning and "no stratum" in contact_warning
    assert input_warning.startswith(f"{path}:3: inputs[2]: ")
    assert "spare" in input_warning


REPO = Path(__file__).parents[1]


@pytest.mark.parametrize(
    "name",
    sorted(p.name for p in (REPO / "problems").glob("*.yaml") if not is_manipulation_problem(p)),
)
def test_repository_problems_load(name: str) -> None:
    spec = load_problem(Path(__file__).parents[1] / "problems" / name)
    assert spec.strata
    assert all(len(s.dynamics) == len(spec.states) for s in spec.strata.values())


def test_run_config(tmp_path: Path) -> None:
    write(tmp_path, "problem.yaml", SMOOTH)
    path = write(tmp_path, "run.yaml", RUN)
    run = load_run(path)
    assert run.name == "unicycle_parking"
    assert run.path == path
    assert run.problem_ref == "problem.yaml"
    assert run.problem_path == tmp_path / "problem.yaml"
    assert run.problem.name == "unicycle"
    assert run.start == (0.0, 0.0, 0.0)
    first, second, third = run.waypoints
    assert first.state == (0.0, 1.0, 0.0)
    assert first.t == 2.0
    assert first.given == ("x", "y")
    assert first.line == 5
    assert second.state == pytest.approx((1.0, 2.0, math.pi / 2))
    assert second.t is None
    assert second.given == ("x", "y", "th")
    assert third.state == pytest.approx((1.0, 2.0, 0.0))  # x, y kept from the previous one
    assert third.t == pytest.approx(2 * math.pi)
    assert run.planner.order == 2
    assert run.planner.tolerance == 1e-9  # "1e-9" is a string in YAML 1.1
    assert run.planner.elements == ("[1,2]", "[1,[1,2]]")
    assert run.planner.max_iterations == PlannerOptions().max_iterations
    assert run.segmenter.max_insertions == 64
    assert run.gait.lift_height == 0.05
    assert run.timing.mode == "computed"
    assert run.output_directory == Path("results") / "unicycle_parking"
    with pytest.raises(ValueError, match="frozen"):
        run.planner.order = 3  # type: ignore[misc]


def test_run_parameter_overrides(tmp_path: Path) -> None:
    write(tmp_path, "problem.yaml", STRATIFIED)
    text = """\
name: r
problem: problem.yaml
parameters: {l: 0.4}
start: [0, 0, 0, 0, 0, 0, 0]
waypoints:
  - {x: l/2}
gait: {lift_height: "l/8"}
output: {directory: out/here}
"""
    run = load_run(write(tmp_path, "run.yaml", text))
    assert run.problem.parameters == pytest.approx({"l": 0.4, "d": 0.2})
    assert run.waypoints[0].state[0] == pytest.approx(0.2)
    assert run.gait.lift_height == pytest.approx(0.05)
    assert run.output_directory == Path("out/here")


@pytest.mark.parametrize(
    "name",
    sorted(p.name for p in (REPO / "configs").glob("*.yaml") if not is_relocation_run(p)),
)
def test_repository_configs_load(name: str) -> None:
    run = load_run(Path(__file__).parents[1] / "configs" / name)
    assert len(run.start) == len(run.problem.states)
    assert all(len(w.state) == len(run.start) for w in run.waypoints)


def test_positions_recorded(tmp_path: Path) -> None:
    doc = load_yaml(write(tmp_path, "p.yaml", STRATIFIED))
    info = doc.positions[("strata", "S1", "dynamics", "x")]
    assert (info.key.line, info.key.column) == (22, 16)
    assert (info.value.line, info.value.column) == (22, 19)
    assert doc.positions[("contacts", "c2", "label")].style == '"'
    assert doc.positions[("states", 2)].key.line == 5


# -- invalid files ------------------------------------------------------------------------------

PROBLEM_ERRORS = [
    # file, line, column (None: not checked), field, fragment of the reason
    ("p_unclosed_bracket", 3, 7, None, "expected ',' or ']'"),
    ("p_bad_indentation", 6, 2, None, "indentation"),
    ("p_duplicate_key", 6, None, "dynamics.x", "duplicate key 'x' (first given on line 5)"),
    ("p_unknown_top_key", 4, None, "dynamic", "allowed keys: name, description"),
    ("p_stratum_unknown_key", 8, None, "strata.S1.dynamic", "allowed keys: contacts, dynamics"),
    ("p_unknown_state", 7, None, "dynamics.z", "unknown state 'z'"),
    ("p_unknown_name", 7, 11, "dynamics.th", "unknown name 'omega'"),
    ("p_unknown_name_quoted", 4, 20, "dynamics.x", "did you mean 'th'"),
    ("p_caret", 6, 6, "dynamics.y", "**"),
    ("p_hostile", 5, None, "dynamics.x", "only the allowed functions"),
    ("p_nonlinear", 6, None, "dynamics.y", "not linear in the inputs"),
    ("p_drift", 5, None, "dynamics.x", "has drift: 1 is nonzero when all inputs are zero"),
    ("p_undeclared_contact", 11, None, "strata.S0.contacts[0]", "undeclared contact 'c2'"),
    ("p_same_contacts", 7, None, "strata.B.contacts", "same contacts as stratum 'A'"),
    ("p_strata_and_dynamics", 6, None, "dynamics", "not both"),
    ("p_no_dynamics", 1, None, None, "missing 'dynamics'"),
    ("p_name_clash", 3, None, "inputs[0]", "clashes with the state"),
    ("p_reserved_name", 2, None, "states[1]", "reserved"),
    ("p_missing_states", 1, None, "states", "missing required key 'states'"),
    ("p_bad_parameter", 4, 8, "parameters.d", "unknown name 'q'"),
]


@pytest.mark.parametrize(("name", "line", "column", "field", "fragment"), PROBLEM_ERRORS)
def test_bad_problem(
    name: str, line: int, column: int | None, field: str | None, fragment: str
) -> None:
    path = BAD / f"{name}.yaml"
    with pytest.raises(ConfigError) as info:
        load_problem(path)
    error = info.value
    assert error.file == str(path)
    assert error.line == line
    if column is not None:
        assert error.column == column
    assert error.field == field
    assert fragment in error.reason
    assert str(error).startswith(f"{path}:{line}")


RUN_ERRORS = [
    ("r_missing_start_state", 3, "start", "missing start value for th"),
    ("r_start_length", 3, "start", "expected 3 values (x, y, th), got 2"),
    ("r_waypoint_length", 6, "waypoints[1]", "expected 3 values (x, y, th), got 2"),
    ("r_waypoint_unknown_state", 5, "waypoints[0].z", "unknown state 'z'"),
    ("r_times_not_increasing", 7, "waypoints[2].t", "strictly increasing"),
    ("r_negative_time", 5, "waypoints[0].t", "> 0"),
    ("r_prescribed_without_times", 6, "waypoints[1]", "waypoints[1] has none"),
    ("r_problem_missing", 2, "problem", "problem file not found"),
    ("r_no_problem_key", 1, "problem", "missing required key 'problem'"),
    ("r_unknown_parameter", 5, "parameters.q", "unknown parameter 'q'"),
    ("r_unknown_option_key", 8, "planner.ordr", "allowed keys: order, tolerance"),
    ("r_unknown_top_key", 6, "planer", "unknown key 'planer'"),
    ("r_bad_order", 6, "planner.order", "less than or equal to 8"),
    ("r_bad_mode", 6, "timing.mode", "'computed', 'prescribed', 'time_optimal' or 'duration'"),
    ("r_no_waypoints", 4, "waypoints", "at least 1 item"),
    ("r_bad_value", 5, "waypoints[0].y", "unknown name 'm'"),
]


@pytest.mark.parametrize(("name", "line", "field", "fragment"), RUN_ERRORS)
def test_bad_run(name: str, line: int, field: str, fragment: str) -> None:
    path = BAD / f"{name}.yaml"
    with pytest.raises(ConfigError) as info:
        load_run(path)
    error = info.value
    assert error.file == str(path)
    assert error.line == line
    assert error.field == field
    assert fragment in error.reason


def test_bad_value_column() -> None:
    with pytest.raises(ConfigError) as info:
        load_run(BAD / "r_bad_value.yaml")
    assert info.value.column == len('  - {x: 1, y: "2*') + 1


def test_problem_errors_name_the_problem_file() -> None:
    with pytest.raises(ConfigError) as info:
        load_run(BAD / "r_problem_invalid.yaml")
    assert info.value.file == str(BAD / "p_drift.yaml")
    assert info.value.line == 5
    assert info.value.field == "dynamics.x"


@pytest.mark.parametrize("loader", [load_problem, load_run])
def test_missing_file(tmp_path: Path, loader: object) -> None:
    path = tmp_path / "absent.yaml"
    with pytest.raises(ConfigError) as info:
        loader(path)  # type: ignore[operator]
    assert info.value.file == str(path)
    assert "not found" in str(info.value)


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("", 1, "empty"),
        ("- a\n- b\n", 1, "mapping"),
        ("a: 1\n---\nb: 2\n", 2, "single document"),
        ("a: &x {b: 1}\nc:\n  <<: *x\n", 3, "merge keys"),
        ("a:\n\tb: 1\n", 2, "tabs"),
    ],
)
def test_yaml_level_errors(tmp_path: Path, text: str, line: int, fragment: str) -> None:
    path = write(tmp_path, "x.yaml", text)
    with pytest.raises(ConfigError) as info:
        load_yaml(path)
    assert info.value.line == line
    assert fragment in str(info.value)


def test_several_errors_listed(tmp_path: Path) -> None:
    text = "name: p\nstates: x\ninputs: 3\ndynamics: {x: v}\n"
    path = write(tmp_path, "p.yaml", text)
    with pytest.raises(ConfigError) as info:
        load_problem(path)
    assert info.value.line == 2
    assert info.value.field == "states"
    assert [d.line for d in info.value.details] == [3]
    assert "line 3: inputs" in str(info.value)


def test_with_parameters_rejects_unknown(tmp_path: Path) -> None:
    spec: ProblemSpec = load_problem(write(tmp_path, "p.yaml", STRATIFIED))
    with pytest.raises(KeyError):
        spec.with_parameters({"nope": 1.0})
    assert spec.with_parameters({"l": 1.0}).parameters == {"l": 1.0, "d": 0.5}
