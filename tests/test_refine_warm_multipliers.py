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

from stratopt.pipeline import lift_clearance
from stratopt.refine import RefinementOptions, clear_cache, effort, refine
from tests.conftest import seeded_comparison

GOALS = 8
"""Seeded hexapod goals of configs/compare/hexapod.yaml compared."""
SAME_OPTIMUM_RTOL = 1e-6


@pytest.fixture(scope="module")
def hexapod():
    case = seeded_comparison("hexapod")
    options = RefinementOptions(
        intervals_per_segment=case.run.refine.intervals_per_segment,
        objective="effort",
        lift_clearance=lift_clearance(case.run, case.system, "effort"),
    )
    cases = []
    for k in range(GOALS):
        res, plan, wps = case.ls_plan(k)
        if res.success:
            cases.append((plan, wps))
    return case.system, case.x0, options, cases


def test_zero_multipliers_reach_the_same_optima_in_fewer_iterations(hexapod):
    system, x0, options, cases = hexapod
    assert len(cases) >= GOALS - 1
    iterations = {True: [], False: []}
    for plan, wps in cases:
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
    plan, wps = cases[0]
    clear_cache()
    for initial, opts in (("linear", options), ("warm", options.replace(objective="closeness"))):
        on = refine(plan, system, x0, wps, opts, initial=initial)
        off = refine(plan, system, x0, wps, opts.replace(warm_multipliers=False), initial=initial)
        assert off.cached  # the flag is not part of the NLP
        assert on.iterations == off.iterations
        assert [s.u for s in on.segments] == [s.u for s in off.segments]
