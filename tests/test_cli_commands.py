"""Every command end to end (subprocesses): --help examples, --json objects for success and for each
failure code, --quiet silence, and ``stratopt retime`` on a committed plan."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from .conftest import CONFIGS, PROBLEMS, ROOT, run_cli

DATA = Path(__file__).parent / "data"
RESULTS = ROOT / "results"
COMMANDS = ("solve", "check", "compare", "simulate", "retime", "animate", "sweep")
JSON_FIELDS = {"command", "status", "exit_code", "error", "outputs", "summary"}
LIMIT_RTOL = 1e-9
PATH_TOLERANCE = 1e-6


def json_of(proc: subprocess.CompletedProcess) -> dict:
    """The single JSON object on stdout (nothing else may be there)."""
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stdout
    data = json.loads(lines[0])
    assert set(data) == JSON_FIELDS, data
    assert data["exit_code"] == proc.returncode
    assert "Traceback" not in proc.stderr
    return data


@pytest.mark.parametrize("command", COMMANDS)
def test_help_has_an_example(command):
    proc = run_cli(command, "--help")
    assert proc.returncode == 0, proc.stderr
    text = " ".join(proc.stdout.split())
    assert f"Example: stratopt {command}" in text, proc.stdout
    for option in ("--quiet", "--json"):
        assert option in text, (command, option)


@pytest.mark.parametrize("command", ["solve", "retime", "compare", "sweep", "animate"])
def test_writing_commands_take_output(command):
    text = run_cli(command, "--help").stdout
    assert "--output" in text and "-o" in text


def test_retime_committed_plan_keeps_path_and_respects_limits(tmp_path):
    plan_file = RESULTS / "hexapod_constant" / "plan.json"
    out = tmp_path / "retimed"
    proc = run_cli("retime", str(plan_file), "--mode", "time_optimal", "-o", str(out), "--json")
    data = json_of(proc)
    assert proc.returncode == 0, proc.stderr
    assert data["status"] == "ok" and data["error"] is None
    assert data["outputs"] == [str(out)]
    summary = data["summary"]
    assert summary["timing_status"] == "success"
    assert summary["path_gap"] < PATH_TOLERANCE
    assert summary["max_relative_violation"] <= LIMIT_RTOL
    assert summary["total_duration"] == pytest.approx(summary["minimum_duration"], rel=1e-9)
    for name in ("timing.json", "timing.png", "timed_trajectory.csv", "report.md", "report.html"):
        assert (out / name).exists(), name
    timing = json.loads((out / "timing.json").read_text())
    assert all(u <= 1 + LIMIT_RTOL for u in timing["utilisation"].values()), timing["utilisation"]
    # the path is the plan's: the retimed trajectory ends where the plan's re-simulation ends
    plan = json.loads(plan_file.read_text())
    rows = list(csv.DictReader((out / "timed_trajectory.csv").open()))
    end = np.array([float(rows[-1][s]) for s in plan["state_names"]])
    assert np.max(np.abs(end - np.array(plan["reached"][-1]))) < PATH_TOLERANCE
    assert "## Timing under actuator limits" in (out / "report.md").read_text()


def test_retime_duration_and_infeasible_duration(tmp_path):
    plan_file = RESULTS / "unicycle" / "plan.json"
    out = tmp_path / "slow"
    proc = run_cli(
        "retime",
        str(plan_file),
        "--mode",
        "duration",
        "--duration",
        "100",
        "-o",
        str(out),
        "--json",
    )
    data = json_of(proc)
    assert proc.returncode == 0, proc.stderr
    assert data["summary"]["total_duration"] == pytest.approx(100.0, rel=1e-9)
    assert data["summary"]["path_gap"] < PATH_TOLERANCE
    short = run_cli(
        "retime",
        str(plan_file),
        "--mode",
        "duration",
        "--duration",
        "1",
        "-o",
        str(tmp_path / "short"),
        "--json",
    )
    data = json_of(short)
    assert short.returncode == 2 and data["status"] == "bad_input"
    assert "minimum feasible duration" in data["error"]
    assert not (tmp_path / "short").exists()


def test_retime_needs_limits(tmp_path):
    out = tmp_path / "b"
    solved = run_cli("solve", str(CONFIGS / "brockett.yaml"), "-o", str(out), "-q")
    assert solved.returncode == 0, solved.stderr
    proc = run_cli("retime", str(out / "plan.json"), "--json")
    data = json_of(proc)
    assert proc.returncode == 2 and "limits" in data["error"]


def test_json_success_simulate():
    proc = run_cli("simulate", str(RESULTS / "unicycle" / "plan.json"), "--json")
    data = json_of(proc)
    assert proc.returncode == 0 and data["status"] == "ok" and data["error"] is None
    assert data["command"] == "simulate"
    assert data["summary"]["end_point_error"] < 1e-9
    assert data["summary"]["max_gap"] < 1e-9


def test_json_success_check():
    proc = run_cli("check", str(PROBLEMS / "hexapod.yaml"), "--json")
    data = json_of(proc)
    assert proc.returncode == 0, proc.stderr
    summary = data["summary"]
    assert summary["controllable"] is True
    assert summary["theorem1"]["cumulative_ranks"][-1] == 7
    assert summary["brackets"]["[1,2]"] == "(-2*l*sin(th))*d/dx + (2*l*cos(th))*d/dy"
    assert summary["assumption1"]["holds"] is True


def test_json_solve_success_lists_outputs(tmp_path):
    out = tmp_path / "uni"
    proc = run_cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(out), "--json")
    data = json_of(proc)
    assert proc.returncode == 0, proc.stderr
    assert data["outputs"] == [str(out)]
    (run,) = data["summary"]["runs"]
    assert run["status"] == "converged" and run["max_error"] < 1e-9
    assert run["segments"] > 0 and run["resimulation_gap"] < 1e-9
    for name in ("plan.json", "report.md", "report.html", "path.png"):
        assert (out / name).exists()


@pytest.mark.parametrize(
    ("args", "code", "status", "fragment"),
    [
        (["solve", str(DATA / "bad" / "r_start_length.yaml")], 2, "bad_input", "start"),
        (["check", str(DATA / "bad" / "p_unknown_name.yaml")], 2, "bad_input", "unknown name"),
        (
            ["solve", str(DATA / "models" / "not_controllable_run.yaml")],
            3,
            "not_controllable",
            "missing directions",
        ),
        (["check", str(DATA / "models" / "hexapod_no_air.yaml")], 3, "not_controllable", None),
        (
            ["check", str(PROBLEMS / "unicycle.yaml"), "--at", "th=omega"],
            2,
            "bad_input",
            "--at: th=omega: unknown name 'omega'",
        ),
        (["simulate", str(RESULTS / "unicycle" / "plan.json"), "--bogus"], 2, "bad_input", None),
        (["animate", str(RESULTS / "unicycle" / "plan.json"), "--fps", "0"], 2, "bad_input", "fps"),
    ],
)
def test_json_failures(tmp_path, args, code, status, fragment):
    proc = (
        run_cli(*args, "-o", str(tmp_path / "o"), "--json")
        if args[0] == "solve"
        else run_cli(*args, "--json")
    )
    data = json_of(proc)
    assert proc.returncode == code, proc.stderr
    assert data["status"] == status
    if fragment is not None:
        assert fragment in data["error"], data["error"]
        assert fragment in proc.stderr  # the one-line error is still on stderr


@pytest.mark.parametrize(
    "args",
    [
        ["simulate", str(RESULTS / "unicycle" / "plan.json")],
        ["check", str(PROBLEMS / "unicycle.yaml")],
    ],
)
def test_quiet_prints_nothing_on_success(args):
    proc = run_cli(*args, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""


def test_quiet_solve_prints_nothing(tmp_path):
    proc = run_cli("solve", str(CONFIGS / "brockett.yaml"), "-o", str(tmp_path / "b"), "-q")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and proc.stderr == ""
    assert (tmp_path / "b" / "report.html").exists()


def test_quiet_still_reports_errors():
    proc = run_cli("check", str(DATA / "bad" / "p_unknown_name.yaml"), "-q")
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
