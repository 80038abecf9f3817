"""`stratopt compare` on a small batch: every variant runs, warm refinement is exact."""

from __future__ import annotations

import csv
import dataclasses

import pytest

from stratopt.compare.report import CSV_COLUMNS, CSV_NAME, targets, write_report
from stratopt.compare.runner import (
    COLD_STARTS,
    VARIANTS,
    _start_order,
    _timed_starts,
    run_comparison,
    state_bound_constraints,
)
from stratopt.config import load_run
from stratopt.errors import ModelError
from stratopt.pipeline import build_system
from stratopt.simulate import HybridSimulator

from .conftest import CONFIGS


@pytest.mark.parametrize("config", ["unicycle"])
def test_small_comparison(tmp_path, config):
    run = load_run(CONFIGS / "compare" / f"{config}.yaml")
    small = {"goals": 2, "reference_intervals": 40, "reference_starts": 1}
    run = dataclasses.replace(run, compare=run.compare.model_copy(update=small))
    system, _ = build_system(run.problem)
    cmp = run_comparison(run, system)
    variants = {r.variant for r in cmp.results}
    assert {v for v in VARIANTS if v != "peer"} <= variants
    assert any(v.startswith("peer:") for v in variants)
    warm = cmp.of("refine_warm")
    assert len(warm) == 2 and all(r.success and r.error < 1e-9 for r in warm)
    assert all(r.success for r in cmp.of("ls_iterated"))
    # the paper's one-pass LS does not reach a non-nilpotent goal exactly
    assert not all(r.success for r in cmp.of("ls_paper"))
    text = write_report(cmp, tmp_path)
    assert "same stratum sequence" in text
    assert any("Warm-started refinement meets the end point" in t for t in targets(cmp))
    # warm and cold rows are counted from the same start, the goal: the LS planning of the plan
    # they refine (ls_iterated here) is in every one of them, and each built its own NLP
    ls = {r.goal: r.wall_time for r in cmp.of("ls_iterated")}
    for v in ("refine_warm", *(f"cold_{c}" for c in COLD_STARTS)):
        assert all(r.wall_time > ls[r.goal] for r in cmp.of(v))
    assert any("both from the goal" in t for t in targets(cmp))
    assert any("Goal by goal against `cold_" in t for t in targets(cmp))  # the paired view
    # the reference is exact and at the warm start's total time; the gaps are measured
    for ref, w in zip(cmp.of("reference"), warm, strict=True):
        assert ref.success and ref.error <= 1e-9
        assert ref.total_time == pytest.approx(w.total_time, rel=1e-9)
        assert w.gap is not None and w.gap > -0.05  # a coarser mesh cannot beat it by much
    assert all(r.gap is None for r in cmp.of("ls_paper"))  # another total time: no gap
    # minimum time under the unicycle's limits: never longer than the TOPPRA-retimed LS plan
    base = {r.goal: r.total_time for r in cmp.of("ls_toppra")}
    assert all(r.total_time <= base[r.goal] * (1 + 1e-9) for r in cmp.of("refine_time"))
    with open(tmp_path / CSV_NAME, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == list(CSV_COLUMNS)
    assert len(rows) == 1 + len(cmp.results)
    assert [row[-1] for row in rows[1:]] == [r.status for r in cmp.results]  # texts kept whole
    assert "Optimality gap" in text and "Objective `time`" in text


def test_start_order_rotates():
    orders = [_start_order(k) for k in range(1 + len(COLD_STARTS))]
    assert all(sorted(o) == sorted(["warm", *COLD_STARTS]) for o in orders)
    assert len({o[0] for o in orders}) == len(orders)  # each start runs first once


def test_timing_repeats_keep_the_first_result_and_the_fastest_run():
    """compare.timing_repeats: every start runs R times (rotated order, a fresh solver cache
    each), reports its first run's plan and its fastest wall time, and names a repeat that
    differs from the first run."""
    from types import SimpleNamespace

    from stratopt.plan import Segment

    calls = []
    walls = iter([0.5, 0.4, 0.3, 0.2, 0.1, 0.6, 0.7, 0.05])  # two runs of four starts

    def solve(initial):
        calls.append(initial)
        its = 9 if (initial == "noise" and len(calls) > 4) else 5  # noise's repeat differs
        seg = Segment("S", 1.0, (1.0,), "")
        return SimpleNamespace(
            wall_time=next(walls), iterations=its, segments=[seg], run=len(calls)
        )

    notes: list[str] = []
    rows, fastest = _timed_starts(1, 2, solve, notes)
    assert calls == _start_order(1) + _start_order(2)
    assert all(rows[s].run <= 4 for s in rows)  # the first run's results are reported
    first = dict(zip(_start_order(1), [0.5, 0.4, 0.3, 0.2], strict=True))
    second = dict(zip(_start_order(2), [0.1, 0.6, 0.7, 0.05], strict=True))
    assert fastest == {s: min(first[s], second[s]) for s in first}
    assert len(notes) == 1 and "start noise" in notes[0] and "9 vs 5 iterations" in notes[0]


def test_state_bounds_hold_in_the_refinement():
    """|phi| <= b at the nodes of the car's effort NLP (without it phi runs past pi/2)."""
    import numpy as np

    from stratopt.plan import PlanWaypoint, Segment
    from stratopt.refine import RefinementOptions, refine

    run = load_run(CONFIGS / "compare" / "kinematic_car.yaml")
    system, _ = build_system(run.problem)
    with pytest.raises(ModelError, match="not a state"):
        state_bound_constraints(system, {"nope": 1.0})
    bounds = state_bound_constraints(system, {"phi": 0.3})
    assert len(bounds) == 2
    # a plan that steers to phi = 0.5 and back while driving: the bound 0.3 must bend it
    u1, u2 = list(system.input_names).index("u1"), list(system.input_names).index("u2")

    def seg(v, w, t):
        u = [0.0, 0.0]
        u[u1], u[u2] = v, w
        return Segment(next(iter(system.strata)), t, tuple(u))

    plan = [seg(0.0, 1.0, 0.5), seg(1.0, 0.0, 1.0), seg(0.0, -1.0, 0.5), seg(1.0, 0.0, 1.0)]
    end = HybridSimulator(system).run(np.zeros(4), plan).final
    wps = [PlanWaypoint(list(end), None, "described", 0, len(plan))]
    opts = RefinementOptions(objective="effort", intervals_per_segment=4)
    res = refine(plan, system, np.zeros(4), wps, opts, path_constraints=bounds)
    assert res.success
    phi = np.cumsum([s.u[u2] * s.duration for s in res.segments])
    assert np.max(np.abs(phi)) <= 0.3 + 1e-8
