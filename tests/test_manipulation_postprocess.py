"""Refinement (CasADi) and timing (TOPPRA) of relocation plans (issue 6, build item 5)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
import yaml

from stratopt.config import ConfigError
from stratopt.config.relocation import load_relocation_run
from stratopt.config.schema import RefineOptions, TimingOptions
from stratopt.refine import PathConstraint, RefineInputError, refine, stratum_sequence
from stratopt.relocation import build_plan
from stratopt.relocation.postprocess import (
    STATUS_REFINE_FAILED,
    PostprocessConfig,
    designed_states,
    phase_ends,
    postprocess_relocation,
)
from stratopt.simulate import HybridSimulator, Segment
from stratopt.timing import MERGE_DIRECTION_TOLERANCE, Limits, merge_collinear

from .manipulation_fixtures import STAIR_GROUP

pytestmark = pytest.mark.xdist_group(STAIR_GROUP)
ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "stair_climb.yaml"
REFINED_CONFIG = ROOT / "configs" / "stair_climb_refined.yaml"
PROBLEM = ROOT / "problems" / "stair_climb.yaml"
END_POINT_TOLERANCE = 1e-9
CLEARANCE_TOLERANCE = 1e-9
LIMIT_RTOL = 1e-9
PATH_GAP = 1e-7
"""TOPPRA's grid parametrisation covers a line's arc to about 2e-8 (the 0.45 palm line)."""
DENSE_SAMPLES = 25
FAST = {"intervals_per_segment": 2, "max_step": 0.5, "effort_weight": 0.0}
"""Model A's stratum fields are constant, so one RK4 step per interval is exact: small NLPs."""


@pytest.fixture(scope="module")
def stair(stair_demo):
    """(run, result, check) of the stair demo, solved once per test run."""
    return stair_demo.triple


def _fresh_plan(stair):
    run, result, check = stair
    return build_plan(run, result, check, "../problems/stair_climb.yaml", {})


def _config(refine: dict | None = None, timing: dict | None = None) -> PostprocessConfig:
    limits = load_relocation_run(REFINED_CONFIG).postprocess.limits
    return PostprocessConfig(
        RefineOptions(**refine) if refine is not None else RefineOptions(),
        TimingOptions(**timing) if timing is not None else TimingOptions(),
        limits,
    )


@pytest.fixture(scope="module")
def refined(stair, tmp_path_factory):
    run, _, check = stair
    plan = _fresh_plan(stair)
    out = tmp_path_factory.mktemp("stair_refined")
    calls: list[tuple[str, int, int]] = []
    post = postprocess_relocation(
        run.model,
        plan,
        check,
        out,
        _config({"enabled": True, **FAST}, {"mode": "time_optimal"}),
        lambda *call: calls.append(call),
    )
    return plan, post, out, calls


def test_refinement_and_retiming_report_progress(refined):
    """Refinement and retiming of a relocation plan tell the progress callback (issue 13)."""
    from stratopt.report.progress import STEP_REFINEMENT, STEP_RETIMING

    calls = refined[3]
    assert calls == [
        (STEP_REFINEMENT, 0, 0),
        (STEP_REFINEMENT, 1, 1),
        (STEP_RETIMING, 0, 0),
        (STEP_RETIMING, 1, 1),
    ]


# ------------------------------------------------------------------------------ refinement
def test_refined_stair_meets_every_end_point_on_the_same_strata(stair, refined):
    run, result, _ = stair
    plan, post, _, _calls = refined
    res = post.refinement
    assert post.status == "converged" and res.success, post.message
    assert res.residual_after <= END_POINT_TOLERANCE
    assert stratum_sequence(plan.segments) == stratum_sequence(result.segments)
    # independently: DOP853 on the check system, every phase end against the designed state
    designed = designed_states(run.model.system, run.start, result.segments)
    sim = HybridSimulator(run.model.check_system).run(run.start, plan.segments)
    assert not sim.violations
    per = FAST["intervals_per_segment"]
    ends = post.end_points
    assert len(ends) >= 15  # every gait landing, probe, relocation, palm goal and the final pose
    errors = [np.linalg.norm(sim.boundary_states[e * per] - designed[e]) for e in ends]
    assert max(errors) <= END_POINT_TOLERANCE


def test_refined_stair_keeps_clearance_no_slip_and_limits(refined):
    _, post, _, _calls = refined
    chk = post.refined_check
    assert chk.ok, chk.message
    assert chk.min_clearance >= -CLEARANCE_TOLERANCE
    assert chk.min_transfer_clearance > 0.0  # the transfers over the riser stay clear
    assert chk.max_slip <= 1e-9
    assert chk.worst_limit[1] >= 0.0
    assert post.refinement.path_rows > 0 and post.refinement.relaxed_goal_components > 0


def test_refined_plan_and_files_written(stair, refined):
    _, result, _ = stair
    plan, post, out, _calls = refined
    per = FAST["intervals_per_segment"]
    assert len(plan.segments) == per * len(result.segments)
    assert plan.waypoints[-1].segment_end == len(plan.segments)
    assert max(plan.errors) <= END_POINT_TOLERANCE
    for name in ("refinement.json", "timing.json", "timed_trajectory.csv", "timing.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "refinement.json").read_text())
    assert summary["status"] == "converged" and summary["iterations"] >= 0
    assert plan.info["refine"]["residual_after"] <= END_POINT_TOLERANCE
    assert "## Refinement" in post.report and "## Timing" in post.report


# ---------------------------------------------------------------------------------- timing
def test_retimed_plan_respects_limits_at_dense_samples_and_keeps_the_path(stair, refined):
    run, _, _ = stair
    plan, post, _, _calls = refined
    timing = post.retiming
    assert timing.success, timing.message
    traj = timing.sample(n_per_segment=DENSE_SAMPLES, x0=run.start)
    util = traj.utilisation(timing.limits)
    assert util and max(util.values()) <= 1.0 + LIMIT_RTOL
    assert post.timing_checks["path_gap"] <= PATH_GAP
    sim = HybridSimulator(run.model.check_system).run(run.start, plan.segments, check=False)
    assert np.max(np.abs(traj.boundary_states[-1] - sim.final)) <= PATH_GAP
    assert timing.total_duration == pytest.approx(timing.minimum_duration)
    # the N intervals of a refined segment that keep one direction are timed as one line (no
    # stop); the probe slide along the riser is the exception (its middle node leaves the face
    # by ~3e-7: interior-point slack of a weakly active clearance row)
    per = FAST["intervals_per_segment"]
    split = 0
    for k, s in enumerate(stair[1].segments):
        if s.duration > 0 and any(s.u):
            dirs = [
                np.asarray(q.u) / np.linalg.norm(q.u)
                for q in plan.segments[k * per : (k + 1) * per]
            ]
            split += any(np.linalg.norm(d - dirs[0]) > MERGE_DIRECTION_TOLERANCE for d in dirs)
    moving = sum(1 for s in stair[1].segments if s.duration > 0 and any(s.u))
    assert split <= 1
    assert sum(1 for p in timing.problems if p.moving) == moving + split * (per - 1)


def test_merge_collinear_keeps_the_path(stair):
    run, result, _ = stair
    split = [
        Segment(s.stratum, s.duration / 2, s.u, s.label) for s in result.segments for _ in (0, 1)
    ]
    merged, boundaries = merge_collinear(split)
    moving = sum(1 for s in result.segments if s.duration > 0 and any(s.u))
    assert len(merged) <= len(split) - moving
    assert len(boundaries) == len(merged) + 1 and boundaries[-1] == len(split)
    sim = HybridSimulator(run.model.system)
    a = sim.run(run.start, split, check=False).boundary_states[boundaries]
    b = sim.run(run.start, merged, check=False).boundary_states
    assert np.max(np.abs(a - b)) <= 1e-12


# --------------------------------------------------------------------------------- failure
def test_infeasible_refinement_fails_and_keeps_the_relocation_plan(stair, tmp_path):
    run, result, check = stair
    plan = _fresh_plan(stair)
    original = list(plan.segments)
    # IPOPT stopped after one iteration, far from converged (inputs bounded far below the plan's
    # speeds: the warm start is first slowed onto the bound, about 1000 times longer)
    post = postprocess_relocation(
        run.model,
        plan,
        check,
        tmp_path,
        _config({"enabled": True, **FAST, "input_bound": 1e-3, "max_iterations": 1}),
    )
    assert post.status == STATUS_REFINE_FAILED == plan.status
    assert plan.segments == original
    assert "refinement failed, relocation plan kept" in plan.message
    summary = json.loads((tmp_path / "refinement.json").read_text())
    assert summary["kept_relocation_plan"] is True and summary["status"] == "failed"
    assert "## Refinement" in post.report and "refine_failed" in post.report


def test_nothing_asked_changes_nothing(stair, tmp_path):
    run, _, check = stair
    plan = _fresh_plan(stair)
    before = plan.to_dict()
    post = postprocess_relocation(
        run.model, plan, check, tmp_path, load_relocation_run(CONFIG).postprocess
    )
    assert post.report == "" and plan.to_dict() == before and not list(tmp_path.iterdir())


# ------------------------------------------------------------------------- building blocks
def test_phase_ends_merge_zero_duration_joins():
    segs = [
        Segment("A", 1.0, (1.0,)),
        Segment("B", 1.0, (1.0,)),
        Segment("C", 0.0, (0.0,)),  # contact made and broken at once
        Segment("B", 1.0, (1.0,)),
        Segment("B", 1.0, (2.0,)),
    ]
    assert phase_ends(segs) == [1, 3, 5]
    assert phase_ends(segs, decision_ends=[4, 0, 9]) == [1, 3, 4, 5]


def test_clearance_constraints_are_outside_the_obstacles(stair):
    run, result, _ = stair
    cons = run.model.path_constraints(result.segments)
    clear = [c for c in cons if c.name.startswith("clearance")]
    assert len(clear) == 4 and all(c.segments for c in clear)
    b, c, s1, z1, s2, z2 = run.model.states
    stair_f2 = next(c for c in clear if c.name == "clearance finger 2 / stair")
    params = run.model.parameters

    def value(point):  # max of the pieces at a state with tip 2 at (X, Z)
        x = {b: 0.0, c: 0.4, s1: -0.3, z1: 0.0, s2: point[0], z2: point[1]}
        return max(float(sp.sympify(q).subs(params).subs(x)) for q in stair_f2.pieces)

    assert value((0.9, 0.1)) == pytest.approx(0.1)  # in front of the riser: distance 0.1
    assert value((1.1, 0.3)) == pytest.approx(0.05)  # above the stair top
    assert value((1.05, 0.2)) < 0  # inside the block


def test_path_constraint_errors(stair):
    run, result, _ = stair
    bad = PathConstraint("bad", (sp.Symbol("nope"),))
    x0 = run.start
    wp = [type("W", (), {"state": list(x0), "kind": "described", "segment_end": 1})()]
    with pytest.raises(RefineInputError, match="nope"):
        refine(result.segments[:1], run.model.system, x0, wp, path_constraints=[bad])
    with pytest.raises(RefineInputError, match="outside"):
        refine(
            result.segments[:1],
            run.model.system,
            x0,
            wp,
            path_constraints=[PathConstraint("far", (run.model.states[0],), frozenset({5}))],
        )


def test_config_sections_and_their_errors(tmp_path):
    cfg = load_relocation_run(REFINED_CONFIG).postprocess
    assert cfg.refine.enabled and cfg.timing.mode == "time_optimal"
    assert isinstance(cfg.limits, Limits) and "u_b" in cfg.limits.velocity
    data = yaml.safe_load(CONFIG.read_text())
    data["problem"] = str(PROBLEM)
    data["timing"] = {"mode": "duration", "per_waypoint": True}
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError, match="no waypoint times"):
        load_relocation_run(bad)
    data["timing"] = {"mode": "time_optimal"}
    data["refine"] = {"enabled": True, "lift_clearance": 0.1}
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError, match="does not apply to relocation plans"):
        load_relocation_run(bad)
    data["refine"] = {"enabled": True, "intervals_per_segment": 0}
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError) as err:
        load_relocation_run(bad)
    assert err.value.line is not None
    problem = yaml.safe_load(PROBLEM.read_text())
    problem.pop("limits")
    bare = tmp_path / "bare.yaml"
    bare.write_text(yaml.safe_dump(problem, sort_keys=False))
    data.pop("refine")
    data["problem"] = str(bare)
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ConfigError, match="needs actuator limits"):
        load_relocation_run(bad)


def test_dependent_rows_ignore_nearly_dependent_rows_in_the_basis():
    from stratopt.refine.nlp import dependent_rows

    e1, e2 = np.eye(3)[0], np.eye(3)[1]
    A = np.array([e1, 2 * e1 + 1e-13 * e2, e2, e1 + e2])
    # row 1 is e1 up to rounding (dependent); row 2 (e2) must stay independent, row 3 dependent
    assert dependent_rows(A, 1e-10).tolist() == [False, True, False, True]


def test_failed_relocation_refinement_exits_6(monkeypatch, tmp_path):
    """`stratopt solve` on a relocation run whose refinement failed exits 6 (as ordinary runs do),
    with the plan written and ``refine_failed`` in the --json record."""
    from types import SimpleNamespace

    from typer.testing import CliRunner

    import stratopt.relocation as relocation
    from stratopt.cli import app
    from stratopt.relocation import RelocationOutcome

    result = SimpleNamespace(success=True, status="converged", message="planned")
    check = SimpleNamespace(ok=True, message="re-simulation ok")
    (tmp_path / "report.md").write_text("# stair_climb\n\nrefinement failed\n")
    outcome = RelocationOutcome(None, result, check, tmp_path, refine_failed=True)
    monkeypatch.setattr(relocation, "run_relocation", lambda cfg, out=None, *args: outcome)
    res = CliRunner().invoke(app, ["solve", str(CONFIG), "--json"])
    assert res.exit_code == 6, res.output
    record = json.loads(res.stdout.strip().splitlines()[-1])["summary"]["runs"][0]
    assert record["refine_failed"] is True and record["success"] is True
    # report.html is the relocation writer's (with its figures; test_report_html_embeds_the_figures)
