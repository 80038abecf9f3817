"""Self-describing plans (issue 16 item 2): plan.json records the resolved model it was solved with,
``simulate``/``retime``/``animate`` use it, ``--problem`` overrides it, an edited problem file is
reported, older (schema 1) plans still read."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import sympy
import yaml

from stratopt.cli import RETIME_PATH_TOLERANCE
from stratopt.config import load_problem
from stratopt.config.errors import ConfigError
from stratopt.config.kind import is_manipulation_problem
from stratopt.config.model_record import (
    expression_text,
    model_hash,
    model_record,
    problem_from_record,
)
from stratopt.errors import StratoptError
from stratopt.plan import READABLE_VERSIONS, SCHEMA_VERSION, Plan
from stratopt.simulate import HybridSimulator
from stratopt.systems.strata import cached_system_from_spec

from .conftest import CONFIGS, PROBLEMS, ROOT, run_cli

EXACT = 1e-9
"""Agreement of the re-simulation with the plan's reached points (the issue's bound)."""
OVERRIDDEN_ARM = 0.3
"""The hexapod's moment arm in the run config (the problem file says 0.5)."""
WRONG_MODEL_GAP = 0.1
"""A re-simulation with the file's l = 0.5 misses the plan by more than this (0.4 measured)."""


def _summary(proc) -> dict:
    """The ``summary`` of a command's ``--json`` output."""
    return json.loads(proc.stdout)["summary"]


@pytest.fixture(scope="module")
def hexapod_l03(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The hexapod curved path of configs/hexapod_constant.yaml with ``parameters: {l: 0.3}``,
    solved by ``stratopt solve --outputs plan``; returns the plan file."""
    directory = tmp_path_factory.mktemp("hexapod_l03")
    data = yaml.safe_load((CONFIGS / "hexapod_constant.yaml").read_text(encoding="utf-8"))
    data.update(
        name="hexapod_l03",
        problem=str(PROBLEMS / "hexapod.yaml"),
        parameters={"l": OVERRIDDEN_ARM},
    )
    config = directory / "run.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    out = directory / "out"
    proc = run_cli("solve", str(config), "-o", str(out), "--outputs", "plan", "-q")
    assert proc.returncode == 0, proc.stderr
    return out / "plan.json"


def test_the_plan_records_the_overridden_model(hexapod_l03: Path) -> None:
    data = json.loads(hexapod_l03.read_text(encoding="utf-8"))
    assert data["schema_version"] == SCHEMA_VERSION == 3
    assert data["problem_parameters"] == {"l": OVERRIDDEN_ARM}
    model = data["model"]
    assert model["parameters"] == [["l", OVERRIDDEN_ARM]]
    assert model["states"] == data["state_names"]
    assert model["inputs"] == data["input_names"]
    assert [s["name"] for s in model["strata"]] == ["S12", "S1", "S2", "S0"]
    assert model["strata"][0]["dynamics"]["th"] == "l*u1 - l*u2"
    assert [c["level"] for c in model["contacts"]] == ["h1", "h2"]
    assert model["limits"]["velocity"]["u1"] == 1.0
    assert data["model_hash"] == model_hash(model)


def test_simulate_and_the_independent_resimulation_agree_with_the_overridden_plan(
    hexapod_l03: Path,
) -> None:
    """Today's fault: ``stratopt simulate`` reloaded l = 0.5 and reported a gap of 0.267 (exit 5)."""
    proc = run_cli("simulate", str(hexapod_l03), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = _summary(proc)
    assert summary["max_gap"] <= EXACT
    assert summary["model"]["source"] == "recorded"
    assert summary["model"]["problem_changed"] is False  # the file with l overridden: same model
    plan = Plan.load(hexapod_l03)
    # independent: the recorded model rebuilt through the problem files' parser, DOP853
    spec = problem_from_record(plan.model)
    assert spec.parameters == {"l": OVERRIDDEN_ARM}
    system, _ = cached_system_from_spec(spec)
    sim = HybridSimulator(system).run(plan.x0, plan.segments)
    assert sim.violations == []
    for w, r in zip(plan.waypoints, plan.reached, strict=True):
        assert np.max(np.abs(sim.boundary_states[w.segment_end] - np.array(r))) <= EXACT
    # the test can fail: the file's own l = 0.5 does not reproduce the plan
    default, _ = cached_system_from_spec(load_problem(PROBLEMS / "hexapod.yaml"))
    wrong = HybridSimulator(default).run(plan.x0, plan.segments)
    end = plan.waypoints[-1].segment_end
    assert np.max(np.abs(wrong.boundary_states[end] - np.array(plan.reached[-1]))) > WRONG_MODEL_GAP


def test_retime_and_animate_use_the_recorded_model(hexapod_l03: Path, tmp_path: Path) -> None:
    proc = run_cli(
        "retime", str(hexapod_l03), "--mode", "time_optimal", "-o", str(tmp_path / "t"), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    summary = _summary(proc)
    assert summary["model"]["source"] == "recorded"
    assert summary["path_gap"] <= RETIME_PATH_TOLERANCE
    # the timed trajectory, integrated with the model used, ends where the plan does
    last = (tmp_path / "t" / "timed_trajectory.csv").read_text().splitlines()[-1].split(",")
    end = np.array([float(v) for v in last[3 : 3 + 7]])
    assert (
        np.max(np.abs(end - np.array(Plan.load(hexapod_l03).reached[-1]))) <= RETIME_PATH_TOLERANCE
    )
    gif = tmp_path / "a.gif"
    proc = run_cli("animate", str(hexapod_l03), "-o", str(gif), "--frames", "4", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = _summary(proc)
    assert summary["drawing"] is True and summary["model"]["source"] == "recorded"


@pytest.fixture
def unicycle_copy(tmp_path: Path) -> tuple[Path, Path]:
    """configs/unicycle.yaml solved against a copy of its problem file; (problem copy, plan)."""
    problem = tmp_path / "unicycle.yaml"
    shutil.copyfile(PROBLEMS / "unicycle.yaml", problem)
    data = yaml.safe_load((CONFIGS / "unicycle.yaml").read_text(encoding="utf-8"))
    data["problem"] = str(problem)
    config = tmp_path / "run.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    out = tmp_path / "out"
    proc = run_cli("solve", str(config), "-o", str(out), "--outputs", "plan", "-q")
    assert proc.returncode == 0, proc.stderr
    return problem, out / "plan.json"


def test_an_edited_problem_file_is_detected_and_not_used(unicycle_copy) -> None:
    problem, plan_file = unicycle_copy
    text = problem.read_text(encoding="utf-8")
    problem.write_text(text.replace("th: w", "th: 2*w"), encoding="utf-8")
    proc = run_cli("simulate", str(plan_file), "--json")
    assert proc.returncode == 0, proc.stderr  # the plan's own model still reproduces it
    summary = _summary(proc)
    assert summary["model"]["source"] == "recorded"
    assert summary["model"]["problem_changed"] is True
    assert summary["model"]["problem_file_hash"] != summary["model"]["model_hash"]
    assert "changed since" in proc.stderr and str(problem) in proc.stderr
    # --problem uses the edited file, explicitly: the plan no longer fits it
    proc = run_cli("simulate", str(plan_file), "--problem", str(problem), "--json")
    assert proc.returncode == 5
    summary = _summary(proc)
    assert summary["model"]["source"] == "--problem"
    assert summary["max_gap"] > WRONG_MODEL_GAP
    assert "differs from the one recorded" in proc.stderr


def test_a_comment_is_not_a_change(unicycle_copy) -> None:
    problem, plan_file = unicycle_copy
    problem.write_text("# a new comment\n" + problem.read_text(encoding="utf-8"), encoding="utf-8")
    proc = run_cli("simulate", str(plan_file), "--json")
    assert proc.returncode == 0, proc.stderr
    assert _summary(proc)["model"]["problem_changed"] is False
    assert "changed since" not in proc.stderr


def test_a_missing_problem_file_is_reported_and_the_record_used(unicycle_copy) -> None:
    problem, plan_file = unicycle_copy
    problem.unlink()
    proc = run_cli("simulate", str(plan_file), "--json")
    assert proc.returncode == 0, proc.stderr
    assert "not found; using the plan's recorded model" in proc.stderr


def test_an_edited_record_is_refused(unicycle_copy, tmp_path: Path) -> None:
    _, plan_file = unicycle_copy
    data = json.loads(plan_file.read_text(encoding="utf-8"))
    data["model"]["strata"][0]["dynamics"]["th"] = "2*w"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data), encoding="utf-8")
    with pytest.raises(StratoptError, match="model_hash.*edited"):
        Plan.load(bad)


@pytest.mark.parametrize("name", ["unicycle", "hexapod_constant"])
def test_committed_schema_1_plans_still_read_and_simulate(name: str) -> None:
    """Plans of schema 1 (tests/data/plans_schema_1, as stratopt wrote them before plans recorded
    their model) read and simulate against their problem file."""
    plan_file = ROOT / "tests" / "data" / "plans_schema_1" / name / "plan.json"
    assert json.loads(plan_file.read_text(encoding="utf-8"))["schema_version"] == 1
    plan = Plan.load(plan_file)
    assert plan.schema_version == 1 and plan.model is None and 1 in READABLE_VERSIONS
    proc = run_cli("simulate", str(plan_file), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = _summary(proc)
    assert summary["model"]["source"] == "problem file"
    assert summary["max_gap"] <= EXACT


def test_plan_json_round_trips_byte_for_byte(hexapod_l03: Path) -> None:
    from stratopt.io import dumps_json

    text = hexapod_l03.read_text(encoding="utf-8")
    assert dumps_json(Plan.load(hexapod_l03).to_dict()) == text


@pytest.mark.parametrize(
    "path",
    [p for p in sorted(PROBLEMS.glob("*.yaml")) if not is_manipulation_problem(p)],
    ids=lambda p: p.stem,
)
def test_every_problem_file_round_trips_through_its_record(path: Path) -> None:
    """Finger-relocation problems (their own loader) record no model (``model: null``)."""
    spec = load_problem(path)
    record = model_record(spec)
    back = problem_from_record(json.loads(json.dumps(record)))
    assert model_record(back) == record
    for a, b in zip(spec.strata.values(), back.strata.values(), strict=True):
        assert a.dynamics == b.dynamics and a.contacts == b.contacts
    for a, b in zip(spec.contacts.values(), back.contacts.values(), strict=True):
        assert a.level == b.level
    assert (spec.drawing is None) == (back.drawing is None)


def test_expression_text_reads_back_in_the_parsers_grammar() -> None:
    x, y, p = sympy.symbols("x y p", real=True)
    symbols = {"x": x, "y": y, "p": p}
    cases = {
        sympy.Abs(x) * sympy.Float(0.1): "abs",
        sympy.E * x: "exp(1)",
        sympy.sqrt(x) + x ** sympy.Rational(-3, 2): "sqrt",
        sympy.atan2(y, x) / 3: "atan2",
        x**p + sympy.Float(1e-300) * y: "**p",
    }
    for expr, part in cases.items():
        text = expression_text(expr, symbols, "f")
        assert part in text
    assert expression_text(sympy.Float(0.1) * x, symbols, "f") == "0.1*x"
    with pytest.raises(ConfigError, match="cannot record"):
        expression_text(sympy.sign(x), symbols, "strata.S0.dynamics.x")


def test_a_sweep_over_problem_parameters_writes_plans_that_simulate(tmp_path: Path) -> None:
    from stratopt.sweep.runner import run_sweep

    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        f"name: l_sweep\nbase: {CONFIGS / 'sweeps' / 'hexapod_short.yaml'}\nmode: grid\n"
        f"parameters:\n  problem_parameters.l: [{OVERRIDDEN_ARM}]\n"
        f"output: {tmp_path / 'out'}\nworkers: 1\n",
        encoding="utf-8",
    )
    result = run_sweep(sweep, workers=1)
    (row,) = result.rows
    plan_file = result.output / "cases" / row.case_id / "plan.json"
    assert json.loads(plan_file.read_text())["model"]["parameters"] == [["l", OVERRIDDEN_ARM]]
    proc = run_cli("simulate", str(plan_file), "--json")
    assert proc.returncode == 0, proc.stderr
    assert _summary(proc)["max_gap"] <= EXACT


def test_a_plan_of_an_in_memory_problem_simulates_from_its_record(tmp_path: Path) -> None:
    import stratopt

    data = yaml.safe_load((PROBLEMS / "unicycle.yaml").read_text(encoding="utf-8"))
    problem = stratopt.problem_from_dict(data)
    plan = stratopt.Planner(problem, start=[0.0, 0.0, 0.0]).plan([0.0, 1.0, 0.0])
    out = plan.save(tmp_path / "mem", outputs="plan")
    proc = run_cli("simulate", str(out / "plan.json"), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = _summary(proc)
    assert summary["model"]["source"] == "recorded" and summary["max_gap"] <= EXACT
    assert "warning" not in proc.stderr


def test_load_problem_with_parameters_records_the_override(tmp_path: Path) -> None:
    import stratopt

    problem = stratopt.load_problem(PROBLEMS / "hexapod.yaml", parameters={"l": OVERRIDDEN_ARM})
    record = model_record(problem)
    assert record["parameters"] == [["l", OVERRIDDEN_ARM]]
    assert problem.overrides == {"l": OVERRIDDEN_ARM}
