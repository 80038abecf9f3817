"""The Python API (stratopt.api): goal after goal on one compiled model, the CLI's plan, the checks,
the validation of every input, and the two narrated examples of docs/python_api.md."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stratopt
from stratopt import pipeline
from stratopt.errors import StratoptError

from .conftest import CONFIGS, ROOT, run_cli

EXAMPLES = ROOT / "docs" / "examples"
EXAMPLE_TIMEOUT = 300
PLAN_TOLERANCE = 1e-9
UNICYCLE_PROBLEM = {
    "name": "unicycle_dict",
    "states": ["x", "y", "th"],
    "inputs": ["v", "w"],
    "parameters": {"r": 1.0},
    "dynamics": {"x": "r*cos(th)*v", "y": "r*sin(th)*v", "th": "w"},
}


@pytest.fixture(scope="module")
def unicycle() -> stratopt.Planner:
    return stratopt.Planner(stratopt.load_run(CONFIGS / "unicycle.yaml"))


def _run_example(name: str, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=EXAMPLE_TIMEOUT,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stdout


@pytest.mark.slow  # about 7 s: a fresh interpreter, the imports and the model
def test_unicycle_example_prints_errors_and_saves(tmp_path: Path) -> None:
    out = _run_example("unicycle_api.py", str(tmp_path))
    errors = re.findall(r": converged, errors \[([^\]]+)\]", out)
    assert len(errors) == 3, out
    assert all(float(e) < PLAN_TOLERANCE for e in errors)
    gaps = [float(g) for g in re.findall(r"re-simulation gap (\S+),", out)]
    assert len(gaps) == 3 and max(gaps) < PLAN_TOLERANCE
    plan = json.loads((tmp_path / "unicycle" / "plan.json").read_text(encoding="utf-8"))
    assert plan["status"] == "converged"
    assert plan["waypoints"][0]["state"] == [0.0, -0.5, 0.0]  # the last goal: {"y": -0.5}


@pytest.mark.slow
def test_hexapod_example_replans_five_goals() -> None:
    out = _run_example("hexapod_api.py")
    rows = re.findall(r"converged, max error (\S+),.*wall time (\S+) s", out)
    assert len(rows) == 5, out
    assert all(float(e) < PLAN_TOLERANCE for e, _ in rows)


def test_goal_after_goal_reuses_the_compiled_model(unicycle, monkeypatch) -> None:
    system, ls, executor = (
        unicycle.system,
        unicycle.model.setup.planner,
        unicycle.model.setup.executor,
    )

    def no_rebuild(*_args, **_kwargs):
        raise AssertionError("the model was rebuilt")

    monkeypatch.setattr(pipeline, "compile_run", no_rebuild)
    monkeypatch.setattr(pipeline, "build_system", no_rebuild)
    monkeypatch.setattr(pipeline, "build_planner", no_rebuild)
    first = unicycle.plan([0.0, 1.0, 0.0])
    second = unicycle.plan({"x": 0.5, "y": 0.5, "th": 0.3})
    assert unicycle.system is system and unicycle.model.setup.planner is ls
    assert unicycle.model.setup.executor is executor
    assert first.outcome.system is second.outcome.system is system
    for plan, goal in ((first, [0.0, 1.0, 0.0]), (second, [0.5, 0.5, 0.3])):
        assert plan.success and plan.status == "converged"
        assert plan.max_error < PLAN_TOLERANCE
        np.testing.assert_allclose(plan.goals[-1], goal)
        np.testing.assert_allclose(plan.states[-1], goal, atol=PLAN_TOLERANCE)
        check = plan.simulate()
        assert check.ok and check.gap < PLAN_TOLERANCE and not check.violations
        np.testing.assert_allclose(check.errors, plan.errors, atol=PLAN_TOLERANCE)


def test_several_goals_with_partial_states(unicycle) -> None:
    plan = unicycle.plan([{"y": 0.5}, {"x": 0.5}])
    described = [w for w in plan.waypoints if w.kind == "described"]
    assert [w.state for w in described] == [[0.0, 0.5, 0.0], [0.5, 0.5, 0.0]]
    assert plan.success and plan.described_errors.size == 2
    assert plan.max_error < PLAN_TOLERANCE


def test_plan_of_the_run_is_the_cli_plan_json(unicycle, tmp_path: Path) -> None:
    cli_dir, api_dir = tmp_path / "cli", tmp_path / "api"
    proc = run_cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(cli_dir))
    assert proc.returncode == 0, proc.stderr
    saved = unicycle.plan().save(api_dir)
    assert saved == api_dir
    assert (api_dir / "plan.json").read_bytes() == (cli_dir / "plan.json").read_bytes()
    assert (api_dir / "trajectory.csv").read_bytes() == (cli_dir / "trajectory.csv").read_bytes()
    for name in ("path.png", "report.md", "report.html"):
        assert (api_dir / name).is_file()


def test_save_refuses_a_directory_stratopt_did_not_write(unicycle, tmp_path: Path) -> None:
    target = tmp_path / "mine"
    target.mkdir()
    (target / "notes.txt").write_text("keep me", encoding="utf-8")
    plan = unicycle.plan([0.0, 1.0, 0.0])
    with pytest.raises(StratoptError, match="marker"):
        plan.save(target)
    assert (target / "notes.txt").read_text(encoding="utf-8") == "keep me"
    assert not (target / "plan.json").exists()


def test_solve_run_without_a_directory() -> None:
    run = stratopt.load_run(CONFIGS / "unicycle.yaml")
    outcome = pipeline.solve_run(run, None)
    assert outcome.plan.status == "converged"
    assert outcome.plan.problem == str((CONFIGS / ".." / "problems" / "unicycle.yaml").resolve())


def test_retime_and_its_validation(unicycle) -> None:
    plan = unicycle.plan([0.0, 1.0, 0.0])
    fast = plan.retime("time_optimal", motion="segments")
    assert fast.timing.success and fast.timing.total_duration > 0
    assert fast.plan.segments == plan.plan.segments  # the path is unchanged
    assert fast.duration == fast.timing.total_duration and fast.planned_duration == plan.duration
    samples = fast.sample(50.0)  # the executed (retimed) motion, not the unit-speed plan
    assert samples.t[-1] == pytest.approx(fast.duration, rel=1e-12)
    slow = plan.retime("duration", duration=2 * fast.timing.total_duration, motion="segments")
    assert slow.timing.total_duration == pytest.approx(2 * fast.timing.total_duration, rel=1e-9)
    best = plan.retime()  # the default: the minimum-time motion, continuous inputs
    assert best.motion.success and best.timing is None
    assert all(s.is_ramp for s in best.segments) and best.duration < fast.duration
    stretched = plan.retime("duration", duration=2 * best.duration)
    assert stretched.duration == pytest.approx(2 * best.duration, rel=1e-12)
    with pytest.raises(StratoptError, match="already a timed motion"):
        best.retime(motion="segments")
    with pytest.raises(StratoptError, match="below the minimum time"):
        plan.retime("duration", duration=0.5 * best.duration)
    with pytest.raises(StratoptError, match="needs duration"):
        plan.retime("duration")
    with pytest.raises(StratoptError, match="expected one of"):
        plan.retime("fastest")
    with pytest.raises(StratoptError, match="only to mode 'duration'"):
        plan.retime("time_optimal", duration=3.0)


def test_refine_of_a_plan_is_the_refined_solve(unicycle) -> None:
    refined = unicycle.plan().refine(intervals_per_segment=1)
    direct = stratopt.Planner(
        unicycle.run, refine={"enabled": True, "intervals_per_segment": 1}
    ).plan()
    assert refined.plan.to_dict() == direct.plan.to_dict()
    assert refined.outcome.refinement is not None and refined.status == "converged"
    assert refined.simulate().ok


@pytest.mark.parametrize(
    ("goal", "fragment"),
    [
        ([0.0, 1.0], r"expected 3 values \(x, y, th\)"),
        ({"z": 1.0}, "unknown state 'z'; the states are x, y, th"),
        ([0.0, float("nan"), 0.0], "non-finite value of y"),
        ({"y": float("inf")}, r"goal\['y'\]: expected a finite number"),
        ({"y": "1"}, "expected a number"),
        ([], r"expected 3 values \(x, y, th\), got shape 0"),
    ],
)
def test_bad_goals_are_clear_errors(unicycle, goal, fragment) -> None:
    with pytest.raises(StratoptError, match=fragment):
        unicycle.plan(goal)


def test_bad_times_starts_and_options_are_clear_errors(unicycle) -> None:
    with pytest.raises(StratoptError, match=r"2 time\(s\) for 1 goal"):
        unicycle.plan([0.0, 1.0, 0.0], times=[1.0, 2.0])
    with pytest.raises(StratoptError, match="strictly increasing"):
        unicycle.plan([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]], times=[2.0, 1.0])
    with pytest.raises(StratoptError, match="start: expected 3 values"):
        unicycle.plan([0.0, 1.0, 0.0], start=[0.0])
    with pytest.raises(StratoptError, match="unknown option"):
        stratopt.Planner(unicycle.run, solver={"x": 1})
    with pytest.raises(StratoptError, match="invalid planner options: planner.order"):
        stratopt.Planner(unicycle.run, planner={"order": "three"})
    timed = stratopt.Planner(unicycle.run, timing={"mode": "prescribed"})
    with pytest.raises(StratoptError, match="needs a time for every goal"):
        timed.plan([0.0, 1.0, 0.0])


def test_problem_from_a_dict_with_parameters() -> None:
    problem = stratopt.load_problem(UNICYCLE_PROBLEM, parameters={"r": 2.0})
    assert problem.parameters["r"] == 2.0
    planner = stratopt.Planner(problem, start=[0.0, 0.0, 0.0], planner={"order": 3})
    plan = planner.plan([0.0, 1.0, 0.0])
    assert plan.success and plan.max_error < PLAN_TOLERANCE
    assert plan.simulate().ok
    assert plan.plan.problem == pipeline.IN_MEMORY_PROBLEM
    with pytest.raises(StratoptError, match="unknown parameter"):
        stratopt.load_problem(UNICYCLE_PROBLEM, parameters={"l": 0.3})
    with pytest.raises(StratoptError, match="finite"):
        stratopt.load_problem(UNICYCLE_PROBLEM, parameters={"r": float("nan")})
    with pytest.raises(StratoptError, match="give start="):
        stratopt.Planner(problem)
    bad = {**UNICYCLE_PROBLEM, "dynamics": {"x": "cos(q)*v", "y": "0", "th": "w"}}
    with pytest.raises(StratoptError, match=r"<dict>: dynamics.x: unknown name 'q'"):
        stratopt.load_problem(bad)


def test_the_face_is_lazy_and_documented() -> None:
    code = "import sys, stratopt; print('stratopt.api' in sys.modules)"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        check=True,
    )
    assert proc.stdout.strip() == "False"  # `import stratopt` (the CLI's start) stays light
    for name in ("load_problem", "load_run", "Planner", "PlanResult", "SimulationCheck"):
        obj = getattr(stratopt, name)
        assert obj.__doc__ and ("Parameters" in obj.__doc__ or "Attributes" in obj.__doc__), name
    with pytest.raises(AttributeError):
        stratopt.no_such_name  # noqa: B018


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_docs_page_quotes_the_examples_as_they_are() -> None:
    """The narrated blocks of docs/python_api.md are lines of the example files (no drift)."""
    page = (ROOT / "docs" / "python_api.md").read_text(encoding="utf-8")
    sections = {
        "unicycle_api.py": page.split("## Example: the unicycle")[1].split("## Example:")[0],
        "hexapod_api.py": page.split("## Example: replanning the hexapod")[1].split("## ")[0],
    }
    for name, section in sections.items():
        source = (EXAMPLES / name).read_text(encoding="utf-8").splitlines()
        blocks = _python_blocks(section)
        assert blocks, name
        for block in blocks:
            for line in block.splitlines():
                if line.strip():
                    assert line in source, (name, line)
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/python_api.md" in readme and "stratopt.Planner(" in readme


def test_sample_at_a_rate_lies_on_the_resimulated_plan(unicycle) -> None:
    from scipy.integrate import solve_ivp

    plan = unicycle.plan([0.0, 1.0, 0.0])
    rate = 20.0
    traj = plan.sample(rate)
    n = traj.t.size
    assert np.all(np.diff(traj.t) > 0)
    assert traj.t[-1] == pytest.approx(plan.duration, abs=1e-12)
    np.testing.assert_array_equal(traj.t[:-1], np.arange(n - 1) / rate)
    np.testing.assert_allclose(traj.states[-1], plan.boundary_states[-1], atol=1e-12)
    for k in (n // 3, n // 2, n - 2):  # an independent integration from the segment's start
        i = int(traj.segment[k])
        seg = plan.segments[i]
        t_start = float(plan.outcome.simulation.times[i])
        v, w = seg.u

        def rhs(_t, y, v=v, w=w):
            return [np.cos(y[2]) * v, np.sin(y[2]) * v, w]

        ref = solve_ivp(
            rhs, (0.0, traj.t[k] - t_start), plan.boundary_states[i], rtol=1e-12, atol=1e-12
        ).y[:, -1]
        np.testing.assert_allclose(traj.states[k], ref, atol=1e-9)
        np.testing.assert_array_equal(traj.inputs[k], seg.u)
        assert traj.stratum[k] == seg.stratum
        # the derivatives of the unicycle, x' = (cos th v, sin th v, w), x'' = (-sin th w v, ...)
        th = traj.states[k, 2]
        np.testing.assert_allclose(traj.state_rates[k], [np.cos(th) * v, np.sin(th) * v, w])
        accel = [-np.sin(th) * w * v, np.cos(th) * w * v, 0.0]
        np.testing.assert_allclose(traj.state_accelerations[k], accel, atol=1e-14)
        np.testing.assert_array_equal(traj.input_rates[k], [0.0, 0.0])
    rows = traj.to_csv().splitlines()
    derivatives = "v_dot,w_dot,x_dot,y_dot,th_dot,x_ddot,y_ddot,th_ddot"
    assert rows[0] == f"t,segment,stratum,x,y,th,v,w,{derivatives}" and len(rows) == n + 1
    with pytest.raises(StratoptError, match="rate must be a finite number > 0"):
        plan.sample(0.0)
