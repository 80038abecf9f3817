"""The paper's section-4 phenomena (issue 18, docs/section4.md), pinned on small paths.

Each test checks a behaviour, not a committed figure: the step-length rule rescues points farther
apart than LS's critical distance, its doubling branch happens on a far-then-close path, the
ceiling of D keeps a following far point planned in pieces, and without distance correction the
error grows along a long path while with it it does not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stratopt.config import load_run
from stratopt.pipeline import solve_run
from stratopt.planning.segmenter import (
    BRANCH_DOUBLE,
    BRANCH_HALVE,
    BRANCH_KEEP,
    StepRule,
    next_distance,
)

from .conftest import write_run

CAR_START = [0.0, 0.0, 0.0, 0.0]
FAR_HEADING = 1.2
FAR_POINT = [1.0, 1.0, 0.0, FAR_HEADING]  # 1.85 from the start: LS alone does not converge
CLOSE_STEP = 0.03
"""Close points: this far ahead along the heading (below D/2 for every D the rule reaches)."""
CAR_PLANNER = {"order": 3, "tolerance": 1e-9, "max_iterations": 6}
RULE_D1 = 1.0
EXACT = 1e-8


def _close_points(count: int) -> list[list[float]]:
    ahead = np.array([math.cos(FAR_HEADING), math.sin(FAR_HEADING), 0.0, 0.0])
    return [list(np.array(FAR_POINT) + CLOSE_STEP * k * ahead) for k in range(1, count + 1)]


def _car(tmp_path, waypoints, segmenter):
    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = write_run(
        tmp_path,
        "kinematic_car",
        CAR_START,
        waypoints,
        planner=CAR_PLANNER,
        segmenter={"bisection": False, **segmenter},
    )
    return solve_run(load_run(cfg), tmp_path / "out")


def _described_errors(outcome) -> np.ndarray:
    plan = outcome.plan
    return np.array(
        [e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"]
    )


def test_far_point_fails_without_the_rule_and_converges_with_it(tmp_path):
    off = _car(tmp_path / "off", [FAR_POINT], {"step_rule": False})
    assert off.plan.status == "partial"
    assert off.path.points[0].status in ("max_iterations", "diverged")
    assert _described_errors(off)[0] > 1.0  # LS made no progress from 1.85 away
    on = _car(tmp_path / "on", [FAR_POINT], {"step_rule": True, "initial_distance": RULE_D1})
    assert on.plan.status == "converged"
    assert _described_errors(on)[0] < EXACT
    inserted = [p for p in on.path.points if p.kind == "inserted"]
    assert inserted, "the rule inserted no point before the far point"
    assert on.path.points[0].rule_branch == BRANCH_HALVE


def test_doubling_branch_happens_on_far_then_close_points(tmp_path):
    out = _car(
        tmp_path,
        [FAR_POINT, *_close_points(2)],
        {"step_rule": True, "initial_distance": RULE_D1, "max_distance": 4 * RULE_D1},
    )
    assert out.plan.status == "converged"
    described = out.path.described
    assert [p.rule_branch for p in described] == [BRANCH_HALVE, BRANCH_DOUBLE, BRANCH_DOUBLE]
    d = [p.critical_distance for p in described]
    assert d[1] == pytest.approx(2 * d[0]) and d[2] == pytest.approx(2 * d[1])
    assert out.plan.info["rule_branch"].count(BRANCH_DOUBLE) == 2


@pytest.mark.slow
def test_ceiling_keeps_a_far_point_after_close_points_in_pieces(tmp_path):
    """Uncapped, close points double D past any distance that converged (slow: about 6 s)."""
    far_again = list(np.array(_close_points(4)[-1]) + np.array([1.0, 1.0, 0.0, -FAR_HEADING]))
    path = [FAR_POINT, *_close_points(4), far_again]
    capped = _car(tmp_path / "capped", path, {"step_rule": True, "initial_distance": RULE_D1})
    uncapped = _car(
        tmp_path / "uncapped",
        path,
        {"step_rule": True, "initial_distance": RULE_D1, "max_distance": 100.0},
    )
    assert capped.plan.status == "converged"
    assert max(p.critical_distance for p in capped.path.points) == RULE_D1
    assert uncapped.plan.status == "partial"
    last = uncapped.path.points[-1]
    assert last.kind == "described" and last.critical_distance > 8 * RULE_D1


def test_rule_formula_branches_floor_and_ceiling():
    rule = StepRule(step_rule=True, initial_distance=0.25)
    assert rule.floor == pytest.approx(0.25 / 8) and rule.ceiling == 0.25
    assert next_distance(0.25, 0.6, rule) == (0.125, 5, BRANCH_HALVE)  # ceil(0.6 / 0.125)
    assert next_distance(0.25 / 8, 0.6, rule)[0] == pytest.approx(0.25 / 8)  # the floor
    assert next_distance(0.0625, 0.03, rule) == (0.125, 1, BRANCH_DOUBLE)
    assert next_distance(0.25, 0.1, rule) == (0.25, 1, BRANCH_DOUBLE)  # the ceiling
    assert next_distance(0.25, 0.2, rule) == (0.25, 1, BRANCH_KEEP)
    with pytest.raises(ValueError, match="grow_factor"):
        StepRule(step_rule=True, initial_distance=0.25, grow_factor=1.0)
    with pytest.raises(ValueError, match="floor"):
        StepRule(step_rule=True, initial_distance=0.25, min_distance=0.5)


@pytest.mark.parametrize("correction", [False, True])
def test_error_grows_along_a_long_path_only_without_correction(tmp_path, correction):
    """Ten equal diagonal steps, one LS pass each (the paper's Fig. 4 against the correction)."""
    steps = 10
    waypoints = [[0.2 * k, 0.2 * k, 0.0, 0.0, 0.0, 0.0, 0.0] for k in range(1, steps + 1)]
    cfg = write_run(
        tmp_path,
        "hexapod",
        [0.0] * 7,
        waypoints,
        planner={"order": 2, "tolerance": 0.1, "max_iterations": 1},
        segmenter={"step_rule": False, "distance_correction": correction, "bisection": False},
        gait={"avoid_strata": ["S0"]},
    )
    errors = _described_errors(solve_run(load_run(cfg), tmp_path / "out"))
    assert len(errors) == steps and errors[0] > 0
    if correction:
        assert errors.max() < 1.5 * errors[0]
    else:
        assert np.all(np.diff(errors) > 0)
        assert errors[-1] > 0.5 * steps * errors[0]  # about linear: the step errors add up


def test_rule_defaults_agree_between_planning_and_config():
    """The segmenter and the config schema each hold the rule's defaults (no upward import)."""
    from stratopt.config import schema
    from stratopt.planning import segmenter

    assert segmenter.MIN_DISTANCE_FRACTION == schema.DEFAULT_MIN_DISTANCE_FRACTION
    assert segmenter.RULE_FACTOR == schema.DEFAULT_RULE_FACTOR
