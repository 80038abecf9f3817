"""The command line end to end (subprocesses): outputs, exit codes, one-line errors, no traceback."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from .conftest import CONFIGS, PROBLEMS, run_cli

DATA = Path(__file__).parent / "data"


def assert_clean_error(proc: subprocess.CompletedProcess, code: int, *fragments: str) -> None:
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, proc.stderr
    for frag in fragments:
        assert frag in proc.stderr, (frag, proc.stderr)


def test_solve_simulate_roundtrip(tmp_path):
    out = tmp_path / "uni"
    proc = run_cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    for f in ("plan.json", "trajectory.csv", "path.png", "report.md"):
        assert (out / f).exists(), f
    sim = run_cli("simulate", str(out / "plan.json"))
    assert sim.returncode == 0, sim.stderr
    assert "end-point error" in sim.stdout
    err = float(sim.stdout.split("end-point error ")[1].split(";")[0])
    assert err < 1e-9
    # the run folder as it is: its plan.json is read (simulate, retime, animate)
    by_folder = run_cli("simulate", str(out))
    assert by_folder.returncode == 0, by_folder.stderr
    assert by_folder.stdout == sim.stdout
    gif = tmp_path / "uni.gif"
    animated = run_cli("animate", str(out), "-o", str(gif), "--frames", "4")
    assert animated.returncode == 0 and gif.is_file(), animated.stderr
    # a folder without a plan.json is refused with the plan reader's message
    assert_clean_error(run_cli("simulate", str(tmp_path)), 2, "is a directory")


def test_check_hexapod_prints_ranks_and_brackets():
    proc = run_cli("check", str(PROBLEMS / "hexapod.yaml"))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "closure(S12) rank 4; cumulative rank 4" in out
    assert "cumulative rank 6" in out and "cumulative rank 7" in out
    assert "[1,2] = (-2*l*sin(th))*d/dx + (2*l*cos(th))*d/dy" in out
    assert "[1,[1,2]] = (-2*l**2*cos(th))*d/dx + (-2*l**2*sin(th))*d/dy" in out
    assert "[2,[1,2]] = (2*l**2*cos(th))*d/dx + (2*l**2*sin(th))*d/dy" in out
    assert "Assumption 1 holds" in out


@pytest.mark.parametrize(
    ("fixture", "fragments"),
    [
        ("p_unclosed_bracket.yaml", ["p_unclosed_bracket.yaml:"]),
        ("p_unknown_name.yaml", ["p_unknown_name.yaml:", "unknown name"]),
        ("p_duplicate_key.yaml", ["duplicate"]),
        ("p_nonlinear.yaml", ["linear"]),
    ],
)
def test_check_bad_problem(fixture, fragments):
    proc = run_cli("check", str(DATA / "bad" / fixture))
    assert_clean_error(proc, 2, *fragments)


@pytest.mark.parametrize(
    ("fixture", "fragments"),
    [
        ("r_start_length.yaml", ["r_start_length.yaml:", "start"]),
        ("r_waypoint_length.yaml", ["waypoints"]),
        ("r_problem_missing.yaml", ["r_problem_missing.yaml"]),
        ("r_unknown_top_key.yaml", ["r_unknown_top_key.yaml:"]),
    ],
)
def test_solve_bad_run(tmp_path, fixture, fragments):
    proc = run_cli("solve", str(DATA / "bad" / fixture), "-o", str(tmp_path / "out"))
    assert_clean_error(proc, 2, *fragments)
    assert not (tmp_path / "out").exists()


def test_solve_not_controllable(tmp_path):
    proc = run_cli(
        "solve", str(DATA / "models" / "not_controllable_run.yaml"), "-o", str(tmp_path / "o")
    )
    assert_clean_error(proc, 3, "rank 1 of 2", "missing directions")


def test_check_theorem1_failure_reports_deficit():
    proc = run_cli("check", str(DATA / "models" / "hexapod_no_air.yaml"))
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "rank deficit 1" in proc.stdout
    assert "missing directions: 1*d/dh1" in proc.stdout
    assert "Traceback" not in proc.stderr


def test_check_stratum_leaving_level_set():
    proc = run_cli("check", str(DATA / "models" / "leaves_stratum.yaml"))
    assert_clean_error(proc, 2, "leaves_stratum.yaml:", "strata.S1.dynamics", "leave the stratum")


def test_simulate_bad_plan(tmp_path):
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps({"schema_version": 1, "name": "x"}))
    proc = run_cli("simulate", str(bad))
    assert_clean_error(proc, 2, "missing field")
    bad.write_text("{not json")
    proc = run_cli("simulate", str(bad))
    assert_clean_error(proc, 2, "invalid JSON")
