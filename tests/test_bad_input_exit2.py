"""Bad inputs that ended in exit 1 (an internal error) or a TypeError end in exit 2 or the
project's own error, naming the argument (issue 26, item 8)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import stratopt
from stratopt.errors import StratoptError

from .conftest import CONFIGS, PROBLEMS


def _solve(tmp_path: Path, text: str) -> subprocess.CompletedProcess:
    cfg = tmp_path / "run.yaml"
    cfg.write_bytes(text.encode("utf-8"))
    return subprocess.run(
        [sys.executable, "-m", "stratopt", "solve", str(cfg), "-o", str(tmp_path / "o"), "-q"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def _unicycle_config() -> str:
    return (
        (CONFIGS / "unicycle.yaml")
        .read_text()
        .replace("../problems/unicycle.yaml", str(PROBLEMS / "unicycle.yaml"))
    )


def test_a_nul_byte_in_yaml_is_exit_2_with_its_line(tmp_path):
    text = _unicycle_config().replace("name: unicycle", "name: uni\0cycle", 1)
    done = _solve(tmp_path, text)
    assert done.returncode == 2, done.stderr
    assert "run.yaml:" in done.stderr and "invalid YAML" in done.stderr
    assert "internal error" not in done.stderr and not (tmp_path / "o").exists()


def test_a_tiny_rk4_step_is_refused_with_its_bound(tmp_path):
    done = _solve(tmp_path, _unicycle_config() + "refine: {max_step: 1.0e-300}\n")
    assert done.returncode == 2, done.stderr
    assert "refine.max_step" in done.stderr and "0.000000001" in done.stderr


@pytest.mark.parametrize("value", [None, 3, b"configs/unicycle.yaml"])
@pytest.mark.parametrize("loader", ["load_run", "load_problem", "Planner"])
def test_the_api_names_a_wrong_argument_type(loader, value):
    with pytest.raises(StratoptError, match=type(value).__name__):
        getattr(stratopt, loader)(value)


@pytest.mark.parametrize("value", ["true", "1.0e-300", "1.0e+300"])
def test_an_absurd_limit_is_refused_with_its_bound(tmp_path, value):
    """Limits ``true``, ``1e-300`` and ``1e300`` were accepted (retimed to 8e300 s)."""
    problem = tmp_path / "p.yaml"
    problem.write_text(
        (PROBLEMS / "unicycle.yaml")
        .read_text()
        .replace("velocity: {v: 0.5, w: 1.0}", f"velocity: {{v: {value}, w: 1.0}}")
    )
    text = (
        (CONFIGS / "unicycle_timed.yaml")
        .read_text()
        .replace("../problems/unicycle.yaml", str(problem))
    )
    done = _solve(tmp_path, text)
    assert done.returncode == 2, done.stderr
    assert "limits.velocity.v" in done.stderr and "internal error" not in done.stderr


def test_a_retime_duration_of_1e300_is_refused(tmp_path):
    plan = Path(__file__).resolve().parents[1] / "results" / "unicycle" / "plan.json"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "stratopt",
            "retime",
            str(plan),
            "--mode",
            "duration",
            "--duration",
            "1e300",
            "-o",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 2 and "at most 1e+07 s" in done.stderr
    assert not (tmp_path / "o").exists()


def test_a_nul_byte_in_the_problem_path_is_exit_2(tmp_path):
    text = _unicycle_config().replace(str(PROBLEMS / "unicycle.yaml"), "p\\0.yaml")
    done = _solve(
        tmp_path, text.replace("problem: ", 'problem: "', 1).replace("p\\0.yaml", 'p\\0.yaml"', 1)
    )
    assert done.returncode == 2, done.stderr
    assert "problem: a file path cannot contain a NUL character" in done.stderr


def test_prescribed_times_of_1e_300_are_refused_with_the_bound(tmp_path):
    text = _unicycle_config().replace("{x: 0, y: 1, th: 0}", "{x: 0, y: 1, th: 0, t: 1.0e-300}")
    done = _solve(tmp_path, text + "timing: {mode: prescribed}\n")
    assert done.returncode == 2, done.stderr
    assert "waypoints[0].t" in done.stderr and "1e-06 s" in done.stderr


def test_a_planner_element_outside_the_basis_is_exit_2(tmp_path):
    """``planner.elements`` naming a bracket the basis of that order lacks exited 3 (not
    controllable); it is bad input."""
    text = _unicycle_config().replace(
        "planner: {order: 3, tolerance: 1.0e-9, max_iterations: 20}",
        'planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20, elements: ["[1,[1,2]]"]}',
    )
    done = _solve(tmp_path, text)
    assert done.returncode == 2, done.stderr
    assert "planner.elements" in done.stderr and "not an element of the Hall basis" in done.stderr
