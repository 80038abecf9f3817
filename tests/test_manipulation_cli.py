"""The regrasp demos through the command line (``stratopt``), as a user runs them.

``stratopt solve configs/regrasp*.yaml -o DIR`` plans, re-simulates and writes the outputs;
``stratopt simulate DIR/plan.json`` re-simulates the written plan independently. The tests check
the exit codes, the printed check line (clearance, force-closure margin) and the fields of
``plan.json`` and ``report.md`` (estimates, forces, step-5 decisions).

The commands run in process (:func:`~tests.manipulation_fixtures.invoke_cli`), and the demos are
the session's (solved once per test run by the same ``stratopt solve``); one test,
:func:`test_stair_failure_exits_nonzero_without_traceback`, runs a real ``python -m stratopt``
subprocess end to end.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stratopt.errors import EXIT_NOT_CONVERGED

from .conftest import run_cli
from .manipulation_fixtures import REGRASP_GROUP, invoke_cli
from .test_manipulation_regrasp import BLOCKED_PROBLEM

pytestmark = pytest.mark.xdist_group(REGRASP_GROUP)

ROOT = Path(__file__).resolve().parents[1]
POSE_TOLERANCE = 1e-4
CLEARANCE_TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def solved(regrasp_demo, regrasp_simultaneous_demo):
    """``stratopt solve`` of the regrasp demo (b) and of the simultaneous-relocation demo."""
    return {
        "regrasp": (regrasp_demo.cli, regrasp_demo.directory),
        "regrasp_simultaneous": (
            regrasp_simultaneous_demo.cli,
            regrasp_simultaneous_demo.directory,
        ),
    }


@pytest.mark.parametrize("name", ["regrasp", "regrasp_simultaneous"])
def test_solve_exit_code_and_check_line(solved, name):
    proc, directory = solved[name]
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    line = proc.stdout.strip().splitlines()[-1]
    assert line.startswith("converged:")
    assert "min clearance" in line and "force_closure_margin where held" in line
    for f in (
        "plan.json",
        "report.md",
        "report.html",
        "top_view.png",
        "strata.png",
        "margin.png",
        "regrasp.gif",
    ):
        assert (directory / f).is_file(), f


@pytest.mark.parametrize("name", ["regrasp", "regrasp_simultaneous"])
def test_plan_json_fields(solved, name):
    _, directory = solved[name]
    plan = json.loads((directory / "plan.json").read_text())
    info = plan["info"]
    check = info["check"]
    assert plan["status"] == "converged" and check["status"] == "ok"
    assert check["min_clearance"] >= -CLEARANCE_TOLERANCE
    assert check["min_held_force_closure_margin"] > 0
    forces = check["forces"]
    assert forces["infeasible"] == 0 and 0 < forces["max_utilisation"] < 1
    assert forces["min_normal_force"] >= forces["load"]["min_normal_force"] - 1e-9
    pose = info["pose_estimate"]
    assert pose["unobservable"] == []
    assert all(v is not None and v < POSE_TOLERANCE for v in info["pose_errors"].values())
    normals = info["force_normals"]
    assert normals and all(r["consistent_true"] for r in normals.values())
    # faces with a fitted line (two contacts or more): the fitted normal agrees with the forces
    assert all(r["consistent_fitted"] for r in normals.values() if "fitted_deg" in r)
    kinds = [d["kind"] for d in info["decisions"]]
    expected = "collision_simultaneous" if name == "regrasp_simultaneous" else "obstacle_go_around"
    assert expected in kinds and kinds[-1] == "stop"


def test_report_has_the_estimates_and_forces(solved):
    _, directory = solved["regrasp"]
    report = (directory / "report.md").read_text()
    for text in (
        "## Object pose estimate",
        "| x_o |",
        "| th_o |",
        "friction-cone utilisation",
        "## Face normals: fitted lines cross-checked against the contact forces",
        "min clearance over all samples",
        "min margin",
    ):
        assert text in report, text


@pytest.mark.parametrize("name", ["regrasp", "regrasp_simultaneous"])
def test_simulate_written_plan(solved, name):
    _, directory = solved[name]
    proc = invoke_cli("simulate", str(directory / "plan.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "end-point error" in proc.stdout and "Traceback" not in proc.stderr


BLOCKED_RUN = """name: regrasp_blocked
problem: problem.yaml
start: {x_p: 0.0, y_p: 0.0, th_p: 0.0, x_o: 0.06, y_o: 0.0, th_o: 0.0,
        x_1: 0.11, y_1: 0.01, h_1: -0.01, x_2: 0.01, y_2: 0.01, h_2: -0.01}
start_faces: {"1": "1", "2": "3"}
goal: {"1": "4", "2": "2"}
relocation_order: ["2", "1"]
belief: {A: 0.05, B: 0.02}
options: {scan_spacing: 0.004, scan_points: 1, corner_probes: 6, collision_strategy: auto}
"""


def test_blocked_regrasp_exits_nonzero_without_traceback(tmp_path):
    """No step-5 strategy resolves the finger collision: a clear message and exit code != 0."""
    (tmp_path / "problem.yaml").write_text(BLOCKED_PROBLEM)
    (tmp_path / "run.yaml").write_text(BLOCKED_RUN)
    proc = invoke_cli("solve", str(tmp_path / "run.yaml"), "-o", str(tmp_path / "out"))
    assert proc.returncode == EXIT_NOT_CONVERGED
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "no step-5 strategy resolves the collision of finger 2" in proc.stdout
    assert "alternate:" in proc.stdout and "simultaneous:" in proc.stdout
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["status"] == "failed"


def test_bad_collision_strategy_is_a_config_error(tmp_path):
    (tmp_path / "problem.yaml").write_text(BLOCKED_PROBLEM)
    (tmp_path / "run.yaml").write_text(BLOCKED_RUN.replace("auto", "sideways"))
    proc = invoke_cli("solve", str(tmp_path / "run.yaml"), "-o", str(tmp_path / "out"))
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert "run.yaml:" in proc.stderr and "collision_strategy" in proc.stderr


def test_stair_failure_exits_nonzero_without_traceback(tmp_path):
    """Stair with short legs (l_max = 0.43): no body height lets a finger over the riser, so the
    run is refused before any motion (exit 4); the message names the reason and a blocking limit,
    plan.json is still written.

    The one real subprocess (``python -m stratopt solve``) of the relocation tests: the exit code
    and the streams as a shell sees them."""
    import yaml

    data = yaml.safe_load((ROOT / "problems" / "stair_climb.yaml").read_text())
    data["parameters"]["l_max"] = 0.43
    (tmp_path / "stair.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    cfg = yaml.safe_load((ROOT / "configs" / "stair_climb.yaml").read_text())
    cfg["problem"] = "stair.yaml"
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    proc = run_cli("solve", str(tmp_path / "run.yaml"), "-o", str(tmp_path / "out"))
    assert proc.returncode == EXIT_NOT_CONVERGED, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "out of reach of every posture" in proc.stdout and "length_" in proc.stdout
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["status"] == "refused" and plan["info"]["check"]["min_transfer_clearance"] is None
    assert plan["segments"] == []


def test_simulate_runs_the_manipulation_checks_on_a_committed_plan(tmp_path):
    """`stratopt simulate` of a relocation plan re-runs no slip, clearance, limits and closure;
    a plan that drives the palm past a finger's reach fails them (exit 5, named limit)."""
    plan_file = ROOT / "results" / "stair_climb" / "plan.json"
    good = invoke_cli("simulate", str(plan_file), "--json")
    assert good.returncode == 0, good.stdout + good.stderr
    check = json.loads(good.stdout)["summary"]["manipulation_check"]
    assert check["ok"] is True and "min clearance" in check["message"]

    data = json.loads(plan_file.read_text())
    first = data["segments"][0]
    assert first["label"] == "palm"
    first["u"] = [50 * v for v in first["u"]]  # the palm runs 50x too far with both tips fixed
    bad_file = tmp_path / "plan.json"
    bad_file.write_text(json.dumps(data))
    problem = ROOT / "problems" / "stair_climb.yaml"
    bad = invoke_cli("simulate", str(bad_file), "--problem", str(problem), "--json")
    assert bad.returncode == 5 and "Traceback" not in bad.stderr
    check = json.loads(bad.stdout)["summary"]["manipulation_check"]
    assert check["ok"] is False and "reach_1_min" in check["message"]
