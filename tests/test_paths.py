"""Multi-point paths: the step-length rule, distance correction, time scaling, failures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stratopt.config import load_run
from stratopt.pipeline import solve_run, write_outputs

from .conftest import CONFIGS, ROOT, run_cli, write_run

RESULTS = ROOT / "results"
EXACT = 1e-9


def described_errors(outcome) -> np.ndarray:
    plan = outcome.plan
    return np.array(
        [e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"]
    )


@pytest.mark.parametrize("orientation", ["constant", "tangent"])
def test_step_rule_prevents_error_accumulation(tmp_path, orientation):
    """Paper's Figs. 4 and 5: one LS pass per (sub-)segment, with and without the improvement."""
    plain = solve_run(load_run(CONFIGS / f"hexapod_{orientation}_paper_plain.yaml"), tmp_path / "a")
    rule = solve_run(load_run(CONFIGS / f"hexapod_{orientation}_paper_rule.yaml"), tmp_path / "b")
    e_plain, e_rule = described_errors(plain), described_errors(rule)
    assert len(e_plain) == len(e_rule) == 12
    # without: the last third of the path carries more than twice the first point's error
    assert e_plain[-4:].mean() > 2 * e_plain[0]
    # with: no growth along the path, and smaller errors everywhere on average
    assert e_rule[-4:].mean() <= 2 * e_rule[:4].mean()
    assert e_rule.mean() < e_plain.mean() / 10
    inserted = [w for w in rule.plan.waypoints if w.kind == "inserted"]
    assert inserted, "the step-length rule inserted no point"
    assert not [w for w in plain.plan.waypoints if w.kind != "described"]
    assert plain.simulation.violations == [] and rule.simulation.violations == []


def test_prescribed_times_are_met_exactly(tmp_path):
    run = load_run(CONFIGS / "hexapod_constant.yaml")
    out = solve_run(run, tmp_path / "o")
    plan = out.plan
    times = np.concatenate([[0.0], np.cumsum([s.duration for s in plan.segments])])
    for w in plan.waypoints:
        if w.kind == "described":
            assert abs(times[w.segment_end] - w.t) < 1e-12
    assert np.all(described_errors(out) < EXACT)
    assert plan.info["resimulation_gap"] < EXACT


def test_three_group_robot_follows_its_path(tmp_path):
    out = solve_run(load_run(CONFIGS / "tetrapod_arc.yaml"), tmp_path / "o")
    assert out.plan.status == "converged"
    assert np.all(described_errors(out) < EXACT)
    assert out.simulation.violations == []
    used = {s.stratum for s in out.plan.segments}
    assert {"S123"} < used <= {"S123", "S12", "S13", "S23"}


def test_unreachable_point_reports_best_error_and_partial_plan(tmp_path):
    cfg = write_run(
        tmp_path,
        "unicycle",
        [0, 0, 0],
        [[0, 0.3, 0], [0, 6, 3]],
        name="unreachable",
        planner={"order": 2, "tolerance": 1e-12, "max_iterations": 2},
        segmenter={"bisection": False},
    )
    out_dir = tmp_path / "out"
    proc = run_cli("solve", str(cfg), "-o", str(out_dir))
    assert proc.returncode == 4, proc.stderr
    assert "Traceback" not in proc.stderr
    plan = json.loads((out_dir / "plan.json").read_text())
    assert plan["status"] == "partial"
    assert "best error" in plan["message"]
    history = plan["info"]["iteration_errors"][-1]
    assert plan["errors"][-1] == pytest.approx(min(history), rel=1e-9, abs=1e-15)


def test_run_writes_nothing_on_failure(tmp_path):
    out_dir = tmp_path / "out"
    cfg = write_run(tmp_path, "unicycle", [0, 0, 0], [[0, 0.2, 0]], name="first")
    write_outputs(solve_run(load_run(cfg), out_dir), out_dir)
    before = (out_dir / "plan.json").read_text()
    bad = write_run(tmp_path, "unicycle", [0, 0, 0], [[0, 0.2, 0]], name="second")
    run = load_run(bad)

    class WriteInterruptedError(RuntimeError):
        pass

    import stratopt.pipeline as pipeline

    original = pipeline.trajectory_csv

    def failing(outcome):
        raise WriteInterruptedError("interrupted while writing")

    pipeline.trajectory_csv = failing
    try:
        with pytest.raises(WriteInterruptedError):
            write_outputs(solve_run(run, out_dir), out_dir)
    finally:
        pipeline.trajectory_csv = original
    assert (out_dir / "plan.json").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


@pytest.mark.parametrize(
    "plan_path", sorted(RESULTS.glob("*/plan.json")), ids=lambda p: p.parent.name
)
def test_committed_results_resimulate(plan_path):
    """Every plan in results/ re-simulated from plan.json matches its reached points to 1e-9."""
    from stratopt.pipeline import load_system
    from stratopt.plan import Plan
    from stratopt.simulate import HybridSimulator

    plan = Plan.load(plan_path)
    system, _ = load_system(plan_path.parent / plan.problem)
    sim = HybridSimulator(system).run(plan.x0, plan.segments)
    assert sim.violations == []
    for w, r in zip(plan.waypoints, plan.reached, strict=True):
        assert np.max(np.abs(sim.boundary_states[w.segment_end] - np.array(r))) < EXACT
