"""A relocation plan carries its model (issue 28, item 3): simulate works from the record, an
edited problem file is reported and not used, a moved results folder still simulates."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from .manipulation_fixtures import invoke_cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("record")
    (tmp / "configs").mkdir()
    (tmp / "problems").mkdir()
    shutil.copy(ROOT / "configs" / "stair_climb.yaml", tmp / "configs")
    shutil.copy(ROOT / "problems" / "stair_climb.yaml", tmp / "problems")
    res = invoke_cli("solve", str(tmp / "configs" / "stair_climb.yaml"), "-o", str(tmp / "out"))
    assert res.returncode == 0, res.stdout + res.stderr
    return tmp


def test_plan_records_the_relocation_model_with_its_hash(solved):
    plan = json.loads((solved / "out" / "plan.json").read_text())
    model = plan["model"]
    assert model["kind"] == "relocation" and plan["model_hash"].startswith("sha256:")
    assert model["problem"]["parameters"]["H"] == 0.25
    assert model["fingers"] == ["1", "2"] and "S12_12" in model["strata"]
    assert model["strata"]["S12_11"]["b"] == "u_b"


def test_simulate_reports_an_edited_problem_and_uses_the_record(solved, tmp_path):
    work = tmp_path / "w"
    shutil.copytree(solved, work)
    problem = work / "problems" / "stair_climb.yaml"
    problem.write_text(problem.read_text().replace("H: 0.25 ", "H: 0.31 "))
    res = invoke_cli("simulate", str(work / "out" / "plan.json"), "--json")
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads(res.stdout)["summary"]
    assert summary["model"]["source"] == "recorded"
    assert summary["model"]["problem_changed"] is True
    assert summary["manipulation_check"]["ok"] is True
    assert "changed since" in res.stderr
    # the edited file, asked for, is used: the plan no longer fits it
    asked = invoke_cli("simulate", str(work / "out" / "plan.json"), "--problem", str(problem))
    assert asked.returncode == 5


def test_a_moved_results_folder_still_simulates(solved, tmp_path):
    moved = tmp_path / "elsewhere" / "deep"
    shutil.copytree(solved / "out", moved)
    res = invoke_cli("simulate", str(moved / "plan.json"), "--json")
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads(res.stdout)["summary"]
    assert summary["model"]["source"] == "recorded"
    assert summary["manipulation_check"]["ok"] is True
    assert "not found" in res.stderr


def test_retime_works_from_the_record_of_a_moved_plan(solved, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(solved / "out", moved)
    res = invoke_cli(
        "retime", str(moved / "plan.json"), "--mode", "time_optimal", "-o", str(tmp_path / "t")
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert (tmp_path / "t" / "timed_trajectory.csv").exists()
