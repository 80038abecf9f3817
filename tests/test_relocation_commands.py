"""Relocation runs in the commands and the API that used to refuse them (issue 28, item 3):
``stratopt.load_run`` returns the relocation run, ``stratopt check`` prints the relocation model
and ``stratopt solve --outputs plan`` writes the plan files only."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import stratopt
from stratopt.config.relocation import RelocationRun
from stratopt.config.run import RunSpec
from stratopt.errors import StratoptError

from .manipulation_fixtures import invoke_cli

ROOT = Path(__file__).resolve().parents[1]
EXIT_BAD_INPUT = 2

# name: (model kind, fingers, surfaces or faces, fewest fingers down in a stratum)
MODELS = {
    "stair_climb": ("surfaces", 2, 2, 1),
    "regrasp": ("regrasp", 2, 4, 0),
}


def _strata_count(fingers: int, surfaces: int, min_down: int) -> int:
    """Every finger free or on one of the surfaces, at least ``min_down`` fingers down."""
    return sum(math.comb(fingers, down) * surfaces**down for down in range(min_down, fingers + 1))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_load_run_returns_the_relocation_run(name):
    kind = MODELS[name][0]
    run = stratopt.load_run(name)
    assert isinstance(run, RelocationRun)
    assert run.name == name and run.model.kind == kind
    assert run.problem_path.name == f"{name}.yaml"
    assert run.start.shape == (len(run.model.state_names),)
    assert np.all(np.isfinite(run.start))
    by_path = stratopt.load_run(ROOT / "configs" / f"{name}.yaml")
    assert isinstance(by_path, RelocationRun)
    np.testing.assert_array_equal(by_path.start, run.start)


def test_load_run_keeps_the_stratified_type():
    assert isinstance(stratopt.load_run("unicycle"), RunSpec)


def test_planner_refuses_a_relocation_run():
    with pytest.raises(StratoptError, match="finger-relocation run"):
        stratopt.Planner("stair_climb")


def test_load_run_names_the_bad_field_of_a_relocation_config(tmp_path):
    (tmp_path / "configs").mkdir()
    (tmp_path / "problems").mkdir()
    shutil.copy(ROOT / "problems" / "stair_climb.yaml", tmp_path / "problems")
    text = (ROOT / "configs" / "stair_climb.yaml").read_text()
    config = tmp_path / "configs" / "stair_climb.yaml"
    config.write_text(text + "\nbogus_section: 1\n")
    with pytest.raises(StratoptError, match="bogus_section") as err:
        stratopt.load_run(config)
    assert "stair_climb.yaml" in str(err.value)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_check_prints_the_relocation_model(name):
    kind, fingers, surfaces, min_down = MODELS[name]
    res = invoke_cli("check", name, "--json")
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads(res.stdout)["summary"]
    model = stratopt.load_run(name).model
    assert summary["kind"] == kind
    assert summary["states"] == list(model.state_names)
    assert summary["inputs"] == list(model.input_names)
    assert len(summary["fingers"]) == fingers and len(summary["surfaces"]) == surfaces
    count = _strata_count(fingers, surfaces, min_down)
    assert len(summary["strata"]) == len(set(summary["strata"])) == count
    assert ("S0" in summary["strata"]) == (min_down == 0)
    assert summary["limits"]  # both models have limits
    text = invoke_cli("check", name)
    assert text.returncode == 0, text.stdout + text.stderr
    assert f"generated strata ({count})" in text.stdout
    assert "unknown key" not in text.stdout + text.stderr


def test_check_stair_limits_are_the_problem_entries():
    res = invoke_cli("check", "stair_climb", "--json")
    limits = json.loads(res.stdout)["summary"]["limits"]
    assert "no_crossing" in limits and "reach_1_min" in limits
    assert "s1" in limits["reach_1_min"]


def test_check_bad_relocation_problem_exits_2(tmp_path):
    problem = tmp_path / "stair_climb.yaml"
    text = (ROOT / "problems" / "stair_climb.yaml").read_text()
    assert "manipulation:\n" in text
    problem.write_text(text.replace("manipulation:\n", "manipulation:\n  kind: no_such_model\n", 1))
    res = invoke_cli("check", str(problem))
    assert res.returncode == EXIT_BAD_INPUT
    out = res.stdout + res.stderr
    assert "no_such_model" in out and "stair_climb.yaml" in out
    assert "Traceback" not in out


def test_check_refuses_at_for_a_relocation_problem():
    res = invoke_cli("check", "regrasp", "--at", "x_p=0.1")
    assert res.returncode == EXIT_BAD_INPUT
    assert "--at applies to stratified problems" in res.stdout + res.stderr


def _files(directory: Path) -> set[str]:
    return {p.name for p in directory.iterdir() if not p.name.startswith(".")}


def test_solve_outputs_plan_writes_the_plan_only(tmp_path):
    plan_only, full = tmp_path / "plan", tmp_path / "all"
    res = invoke_cli("solve", "stair_climb", "--outputs", "plan", "-o", str(plan_only))
    assert res.returncode == 0, res.stdout + res.stderr
    assert _files(plan_only) == {"plan.json"}
    res = invoke_cli("solve", "stair_climb", "-o", str(full))
    assert res.returncode == 0, res.stdout + res.stderr
    assert {"plan.json", "report.md", "report.html"} <= _files(full)
    assert (plan_only / "plan.json").read_bytes() == (full / "plan.json").read_bytes()


def test_solve_outputs_plan_keeps_the_postprocessing_data(tmp_path):
    out = tmp_path / "timed"
    res = invoke_cli("solve", "regrasp_timed", "--outputs", "plan", "-o", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    assert _files(out) == {"plan.json", "refinement.json", "timing.json", "timed_trajectory.csv"}
    plan = json.loads((out / "plan.json").read_text())
    assert "retiming" in plan["info"] and "refine" in plan["info"]


@pytest.mark.parametrize("config", ["unicycle", "stair_climb"])
def test_check_of_a_run_config_names_its_problem_file(config):
    """``check`` takes a problem file; given a run config it says so and names the problem."""
    path = ROOT / "configs" / f"{config}.yaml"
    res = invoke_cli("check", str(path))
    out = res.stdout + res.stderr
    assert res.returncode == EXIT_BAD_INPUT
    assert "is a run config" in out and f"problems/{config}.yaml" in out
    assert "unknown key" not in out and "Traceback" not in out
