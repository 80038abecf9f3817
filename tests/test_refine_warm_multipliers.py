"""Zero initial multipliers for an effort warm start from the LS plan (``warm_multipliers``).

The LS plan meets every constraint but is far from the effort optimum; IPOPT's least-squares
multiplier estimate there puts indefinite curvature into the first steps. Starting the
multipliers at zero must reach the same optimum in fewer IPOPT iterations on seeded hexapod
goals (contact rows and lift clearances), and reach the multistart optimum where the
least-squares start does not (seeded unicycle goal 39, car goals 15 and 18:
tests/test_refine_coarse_start.py). Every plan is re-simulated by DOP853 inside ``refine``.
"""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.compare.runner import sample_goals
from stratopt.config import load_run
from stratopt.pipeline import build_planner, build_system, lift_clearance
from stratopt.plan import PlanWaypoint
from stratopt.refine import RefinementOptions, clear_cache, effort, refine
from tests.conftest import CONFIGS

GOALS = 8
"""Seeded hexapod goals of configs/compare/hexapod.yaml compared."""
SAME_OPTIMUM_RTOL = 1e-6


@pytest.fixture(scope="module")
def hexapod():
    run = load_run(CONFIGS / "compare" / "hexapod.yaml")
    system, _ = build_system(run.problem)
    setup = build_planner(run, system)
    x0 = np.asarray(run.start, dtype=float)
    options = RefinementOptions(
        intervals_per_segment=run.refine.intervals_per_segment,
        objective="effort",
        lift_clearance=lift_clearance(run, system, "effort"),
    )
    cases = []
    for goal in sample_goals(run, system, setup.bottom)[:GOALS]:
        res = setup.planner.solve(x0, goal, setup.executor, 1e-9, run.planner.max_iterations)
        if res.success:
            cases.append((goal, list(res.segments)))
    return system, x0, options, cases


def test_zero_multipliers_reach_the_same_optima_in_fewer_iterations(hexapod):
    system, x0, options, cases = hexapod
    assert len(cases) >= GOALS - 1
    iterations = {True: [], False: []}
    for goal, plan in cases:
        wps = [PlanWaypoint(list(goal), None, "described", 0, len(plan))]
        out = {}
        for zero in (True, False):
            res = refine(plan, system, x0, wps, options.replace(warm_multipliers=zero))
            assert res.success and res.residual_after <= 1e-9, res.message
            iterations[zero].append(res.iterations)
            out[zero] = effort(res.segments)
        assert out[True] == pytest.approx(out[False], rel=SAME_OPTIMUM_RTOL)
    assert sum(iterations[True]) < sum(iterations[False])
    assert np.median(iterations[True]) < np.median(iterations[False])


def test_zero_multipliers_serve_the_effort_warm_start_only(hexapod):
    """Cold starts and the closeness objective keep IPOPT's least-squares estimate: the flag
    changes nothing there (same iterations, same plan); one NLP serves both settings."""
    system, x0, options, cases = hexapod
    goal, plan = cases[0]
    wps = [PlanWaypoint(list(goal), None, "described", 0, len(plan))]
    clear_cache()
    for initial, opts in (("linear", options), ("warm", options.replace(objective="closeness"))):
        on = refine(plan, system, x0, wps, opts, initial=initial)
        off = refine(plan, system, x0, wps, opts.replace(warm_multipliers=False), initial=initial)
        assert off.cached  # the flag is not part of the NLP
        assert on.iterations == off.iterations
        assert [s.u for s in on.segments] == [s.u for s in off.segments]
