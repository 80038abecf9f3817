"""The plan first (issue 16 item 3): plan.json and trajectory.csv are committed before any figure,
and ``solve --outputs plan|report|all`` writes the plan files only, no animation, or everything."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import stratopt
from stratopt import pipeline
from stratopt.errors import StratoptError
from stratopt.io import MARKER_NAME

from .conftest import CONFIGS, run_cli

PLAN_FILES = {"plan.json", "trajectory.csv"}
REPORT_FILES = {"path.png", "report.md", "report.html"}


@pytest.fixture(scope="module")
def unicycle_plan() -> stratopt.PlanResult:
    return stratopt.Planner(stratopt.load_run(CONFIGS / "unicycle.yaml")).plan()


def _files(directory: Path) -> set[str]:
    return {p.name for p in directory.iterdir() if p.name != MARKER_NAME}


def test_outputs_plan_writes_the_same_plan_bytes_and_nothing_else(tmp_path: Path) -> None:
    full, plan_only = tmp_path / "full", tmp_path / "plan"
    for out, extra in ((full, ()), (plan_only, ("--outputs", "plan"))):
        proc = run_cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(out), *extra)
        assert proc.returncode == 0, proc.stderr
    assert _files(plan_only) == PLAN_FILES
    assert _files(full) >= PLAN_FILES | REPORT_FILES
    for name in PLAN_FILES:
        assert (plan_only / name).read_bytes() == (full / name).read_bytes(), name


@pytest.mark.parametrize("serial", ["1", "0"])
def test_the_plan_is_committed_before_the_figures(
    unicycle_plan, tmp_path, monkeypatch, serial
) -> None:
    """A failure while drawing leaves the new plan files, and no report of another plan; drawn in
    this process (serial) or in the forked worker (its error is raised here)."""
    from stratopt.forked import SERIAL_ENV, forking

    monkeypatch.setenv(SERIAL_ENV, serial)
    if serial == "0" and not forking():
        pytest.skip("no forked worker on this platform")
    out = tmp_path / "run"
    unicycle_plan.save(out)  # a previous complete result set
    assert _files(out) >= REPORT_FILES
    seen = tmp_path / "seen.txt"  # written by the worker too

    def failing_plot(*_args, **_kwargs):
        seen.write_text(" ".join(sorted(_files(out))))
        raise RuntimeError("the figure failed")

    import stratopt.report.plots as plots

    monkeypatch.setattr(plots, "plot_path", failing_plot)
    again = stratopt.Planner(stratopt.load_run(CONFIGS / "unicycle.yaml")).plan({"y": 0.5})
    expected = RuntimeError if serial == "1" else StratoptError
    with pytest.raises(expected, match="the figure failed"):
        again.save(out)
    assert seen.read_text() == " ".join(sorted(PLAN_FILES))  # the new plan, nothing stale
    assert _files(out) == PLAN_FILES
    data = json.loads((out / "plan.json").read_text(encoding="utf-8"))
    assert data["waypoints"][-1]["state"] == [0.0, 0.5, 0.0]


def test_outputs_report_has_no_animation(tmp_path: Path, monkeypatch) -> None:
    """``report``: the figures and the report without animation.gif, also for a drawn problem."""
    plan = stratopt.Planner(stratopt.load_run(CONFIGS / "unicycle.yaml")).plan()
    calls: list[Path] = []
    import stratopt.report.animate as animate

    monkeypatch.setattr(animate, "animate_outcome", lambda _o, path: calls.append(path))
    monkeypatch.setattr(plan.outcome, "drawing", object())  # as if the problem had a drawing
    plan.save(tmp_path / "report", outputs="report")
    assert not calls
    assert _files(tmp_path / "report") == PLAN_FILES | REPORT_FILES
    assert "animation.gif" not in (tmp_path / "report" / "report.md").read_text(encoding="utf-8")


def test_bad_outputs_value_is_a_clear_error(tmp_path: Path, unicycle_plan) -> None:
    proc = run_cli(
        "solve", str(CONFIGS / "unicycle.yaml"), "-o", str(tmp_path / "x"), "--outputs", "figs"
    )
    assert proc.returncode == 2
    assert "--outputs 'figs': expected one of plan, report, all" in proc.stderr
    assert not (tmp_path / "x").exists()
    with pytest.raises(stratopt.api.StratoptError, match="expected one of plan, report, all"):
        pipeline.write_outputs(unicycle_plan.outcome, tmp_path / "y", "figs")
