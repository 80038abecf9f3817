"""Model A where the world's terrain differs from the prior (issue 28, items 2 and 4): the end of
a surface felt from above before a step down, a ramp's line turned through two standing points,
a joint that comes earlier than believed, the palm moved first when a leg blocks the target at
every body height; on generated worlds and on the suite's world-mode cases that failed before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from benchmarks.relocation_suite.side import generate_cases
from benchmarks.relocation_suite.world import apply_mode
from stratopt.config.relocation import load_relocation_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import RelocationDriver
from stratopt.manipulation.model import LEG_CHECK_TOLERANCE


def _solve(tmp_path: Path, problem: dict, run: dict):
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(problem, sort_keys=False))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({**run, "problem": "problem.yaml"}))
    loaded = load_relocation_run(tmp_path / "run.yaml")
    res = RelocationDriver(loaded.model, loaded).plan()
    return res, check_plan(loaded.truth, loaded.true_start, res.segments)


def _suite_case(seed: int, index: int, mode: str):
    case = generate_cases(seed, index + 1)[index]
    return apply_mode(case, mode, seed, index)


def _step_down(edge: float, drop: float) -> list[list[float]]:
    return [[0.0, 0.0], [edge, 0.0], [edge, -drop], [edge + 2.0, -drop]]


@pytest.mark.parametrize("seed", range(4))
def test_a_step_down_later_than_believed_is_felt_and_its_corner_cleared(tmp_path, seed):
    """A step down whose true edge lies 1-3 cm past the believed one (and 0-2 cm shallower or
    deeper): the leading finger feels the end from above before it lowers past it. The felt
    end is the world's edge to 1e-9, the plan converges and passes the independent check
    against the world with every leg out of the material (before the feel, the landing chosen
    against the believed corner cut the true one, suite case side-027)."""
    rng = np.random.default_rng([seed, 28, 1])
    base = generate_cases(0, 28)[27]  # a two-finger side-view case: its run and limits
    problem, run = yaml.safe_load(yaml.safe_dump(base.problem)), dict(base.run)
    edge, drop = float(rng.uniform(1.0, 1.25)), float(rng.uniform(0.06, 0.2))
    true_edge = edge + float(rng.uniform(0.01, 0.03))
    true_drop = drop + float(rng.uniform(-0.02, 0.02))
    problem["manipulation"]["terrain"] = {"profile": _step_down(edge, drop)}
    problem["world"] = {"manipulation": {"terrain": {"profile": _step_down(true_edge, true_drop)}}}
    run["goal"] = {"1": "2", "2": "2"}
    res, chk = _solve(tmp_path, problem, run)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    assert chk.extras["min_leg_clearance"] >= -LEG_CHECK_TOLERANCE
    felt = [d for d in res.decisions if d.kind == "end_felt"]
    assert felt, res.kinds()
    assert felt[0].data["edge"] == pytest.approx(true_edge, abs=1e-9)


MENDED = [
    # a leg cut the true corner of a narrow tread's step down by 4.2 mm
    (0, 27, "world", "end_felt"),
    # a leg through the step at every body height: the palm moves first
    (0, 23, "world", "move_palm_first"),
    # a landing deferred after the feel: the tip lands back, later past the end
    (0, 32, "world", "end_felt"),
    # a ramp's line turned through two measured points
    (0, 38, "world", "the line turns through both"),
    # the ramp's top joint comes earlier than believed
    (0, 16, "world", "comes earlier"),
    # a ramp steeper than believed: its joint later
    (1, 1, "world", "the line turns through both"),
    # the joint met earlier is the edge the next target needs
    (1, 3, "world", "comes earlier"),
    # a joint: no leg check at the landing's body height (past a riser only)
    (1, 26, "world", "joint_found"),
    # drops in a row: a felt corner needs no prior's margin
    (0, 37, "prior", "end_felt"),
    # the finger ahead moved leg_margin further; a palm move no longer uses up an alternation
    (0, 11, "prior", "collision_alternate"),
]
"""``(seed, index, mode, what)``: suite cases mended in session 14 and the decision that did it."""


@pytest.mark.parametrize(("seed", "index", "mode", "what"), MENDED)
def test_suite_cases_that_stopped_before_solve(tmp_path, seed, index, mode, what):
    """Cases of the 40-case side-view suite (seeds 0 and 1; world mode unless said) that stopped
    or failed `simulate` on the way to the belief and probe changes of session 14 (1-26 and the
    prior-mode 0-37 only under a too-strict leg check of the landing, 0-11 after a change of
    path): each converges, passes the independent check against the world, and took the decision
    that mended it."""
    case = _suite_case(seed, index, mode)
    assert case.feasible
    res, chk = _solve(tmp_path, case.problem, case.run)
    assert res.success, res.message
    assert chk.ok, chk.violations[:3]
    said = [d.kind for d in res.decisions] + [d.message for d in res.decisions]
    assert any(what == s or what in s for s in said), what


def test_an_iteration_that_changes_nothing_stops_with_its_deferral(tmp_path):
    """A gap whose far side the prior puts 0.10 above the near side and the world only 0.02
    (below the probe's crossing height, the near side + gait_lift 0.04): the probe crosses and
    touches no far face, and defers to a later loop. The iteration ends with the state and the
    belief as it began (hook 14k), so the run stops then, naming the deferral, instead of
    repeating itself up to ``max_loops``. (A far side that the prior, too, puts below the
    crossing height is lowered onto: test_relocation_shapes.py.)"""
    case = next(c for c in generate_cases(0, 20) if c.reason.startswith("gap:"))
    problem = yaml.safe_load(yaml.safe_dump(case.problem))
    profile = problem["manipulation"]["terrain"]["profile"]
    for vertex in profile[-2:]:
        vertex[1] = 0.10
    world = yaml.safe_load(yaml.safe_dump(profile))
    for vertex in world[-2:]:
        vertex[1] = 0.02
    problem["world"] = {"manipulation": {"terrain": {"profile": world}}}
    res, chk = _solve(tmp_path, problem, case.run)
    assert res.status == "failed", res.message
    assert "no progress in iteration" in res.message
    assert "touched no far face within its reach" in res.message
    loops = sum(d.kind == "loop" for d in res.decisions)
    assert loops < case.run["options"]["max_loops"]
    assert res.segments  # it moved before the stop, and what it planned is still valid
    assert chk.ok, chk.violations[:3]


def test_suite_case_side_029_of_seed_1_stops_with_no_progress(tmp_path):
    """Seed 1's side-029 (infeasible: a 0.379 step down, out of reach of every posture): the
    belief takes the drop to a 0.55-wide tread followed by a step up for a gap whose far face
    lies 1 cm out of reach; the probe across it touches nothing and defers, and the iteration
    that changes nothing stops the run (hook 14k) with what it planned still valid."""
    case = _suite_case(1, 29, "prior")
    assert not case.feasible
    res, chk = _solve(tmp_path, case.problem, case.run)
    assert res.status == "failed"
    assert "no progress in iteration" in res.message
    assert "touched no far face within its reach" in res.message
    assert sum(d.kind == "loop" for d in res.decisions) < case.run["options"]["max_loops"]
    assert chk.ok, chk.violations[:3]
