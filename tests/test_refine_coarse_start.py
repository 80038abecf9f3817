"""The coarse start of a warm effort refinement (``RefinementOptions.coarse_start``).

The LS plan of a kinematic-car goal (about 100 segments of bracket motions) is a poor guess for
the effort: IPOPT from it ends in worse local optima. The coarse start solves the refinement on
the LS plan low-passed onto about 16 pieces first; the warm refinement must then be within 2 %
of a multistart on the same NLP, where the plain LS guess is not. Every claim about a plan is
checked by the independent re-simulation (SciPy DOP853).
"""

from __future__ import annotations

import pytest
import sympy as sp

from stratopt.compare.runner import state_bound_constraints
from stratopt.config.schema import DEFAULT_COARSE_START, RefineOptions
from stratopt.plan import PlanWaypoint, Segment
from stratopt.refine import PathConstraint, RefineInputError, RefinementOptions, effort, refine
from stratopt.refine.options import COARSE_START_MIN_RATIO
from stratopt.refine.options import DEFAULT_COARSE_START as OPTIONS_COARSE_START
from stratopt.refine.refine import LOW_PASS_STATUS, coarse_path_constraints, resample_inputs
from tests.conftest import seeded_comparison

GAP = 0.02
"""The comparison's target: effort within 2 % of the best optimum found."""
CAR_GOALS = (15, 18)
"""Seeded goals of configs/compare/kinematic_car.yaml where IPOPT from the LS plan itself ends in
a worse local optimum (measured: +58 % and +23 % over the dense reference)."""
TARGET = 1e-9


@pytest.fixture(scope="module")
def car():
    """The car comparison's system, options and the iterated LS plans of ``CAR_GOALS``."""
    case = seeded_comparison("kinematic_car")
    options = RefinementOptions(
        intervals_per_segment=case.run.refine.intervals_per_segment, objective="effort"
    )
    bounds = state_bound_constraints(case.system, dict(case.run.compare.state_bounds))
    plans = {k: (case.goals[k], case.ls_plan(k)[1]) for k in CAR_GOALS}
    return case.system, case.x0, options, bounds, plans


def _refine(car, k, options, initial="warm", seed=0):
    system, x0, _, bounds, plans = car
    goal, plan = plans[k]
    wps = [PlanWaypoint(list(goal), None, "described", 0, len(plan))]
    res = refine(
        plan, system, x0, wps, options, initial=initial, seed=seed, path_constraints=bounds
    )
    assert res.success and res.residual_after <= TARGET, res.message
    return res


@pytest.mark.slow
@pytest.mark.parametrize("k", CAR_GOALS)
def test_warm_effort_refinement_is_near_a_multistart_optimum(car, k):
    _, _, options, _, plans = car
    best = min(
        effort(_refine(car, k, options, initial, seed).segments)
        for initial, seed in (("zeros", 0), ("noise", k), ("noise", k + 1))
    )
    warm = _refine(car, k, options)
    assert warm.coarse_start_pieces > 0 and warm.coarse_start_status == "Solve_Succeeded"
    assert warm.iterations >= warm.coarse_start_iterations > 0
    assert "coarse pieces" in warm.message
    assert "the better of 2 starts" in warm.message  # least-squares and zero multipliers
    assert effort(warm.segments) <= best * (1 + GAP)
    assert effort(warm.segments) <= effort(plans[k][1])  # never worse than the LS plan
    # the plain LS guess (no coarse start) with IPOPT's least-squares initial multipliers lands
    # in a worse optimum on these goals
    plain = _refine(car, k, options.replace(coarse_start=None, warm_multipliers=False))
    assert plain.coarse_start_pieces == 0
    assert effort(plain.segments) > best * (1 + GAP)


@pytest.mark.parametrize("k", [39])
def test_short_plan_starts_from_the_low_passed_plan(k):
    """A unicycle plan of 20 segments is too short for the coarse solve: its warm guess is the LS
    plan averaged over 5 pieces, which reaches the multistart optimum where the LS plan does not
    (seeded goal 39 of configs/compare/unicycle.yaml: +14 % from the LS plan)."""
    case = seeded_comparison("unicycle")
    system, x0 = case.system, case.x0
    _, plan, wps = case.ls_plan(k)
    options = RefinementOptions(intervals_per_segment=4, objective="effort")

    def solved(opts, initial="warm", seed=0):
        res = refine(plan, system, x0, wps, opts, initial=initial, seed=seed)
        assert res.success and res.residual_after <= TARGET, res.message
        return res

    best = min(
        effort(solved(options, initial, seed).segments)
        for initial, seed in (("zeros", 0), ("linear", 0), ("noise", k))
    )
    warm = solved(options)
    assert warm.coarse_start_status == LOW_PASS_STATUS and warm.coarse_start_iterations == 0
    assert warm.coarse_start_pieces == len(plan) // COARSE_START_MIN_RATIO
    assert "averaged over" in warm.message
    assert effort(warm.segments) <= best * (1 + GAP)
    # the LS plan itself with IPOPT's least-squares initial multipliers does not
    plain = solved(options.replace(coarse_start=None, warm_multipliers=False))
    assert effort(plain.segments) > best * (1 + GAP)


def test_coarse_start_runs_only_where_it_coarsens():
    options = RefinementOptions(objective="effort", coarse_start=4)
    assert options.coarse_start_applies(4 * COARSE_START_MIN_RATIO, 4)
    assert not options.coarse_start_applies(4 * COARSE_START_MIN_RATIO - 1, 4)
    assert not options.coarse_start_applies(5 * COARSE_START_MIN_RATIO - 1, 5)  # 5 pieces cut
    assert not options.coarse_start_applies(4 * COARSE_START_MIN_RATIO - 1)  # before cutting
    assert not options.replace(objective="closeness").coarse_start_applies(100, 4)
    assert not options.replace(coarse_start=None).coarse_start_applies(100, 4)
    for bad in (0, True, 2.5):
        with pytest.raises(RefineInputError, match="coarse_start"):
            RefinementOptions(coarse_start=bad)
    assert RefineOptions().coarse_start == DEFAULT_COARSE_START == OPTIONS_COARSE_START


def test_resample_inputs_takes_the_input_at_each_interval_midpoint():
    source = [Segment("S", 1.0, (1.0, 0.0)), Segment("S", 2.0, (2.0, 0.0))]
    target = [Segment("S", 0.5, (9.0, 9.0)), Segment("S", 2.5, (9.0, 9.0))]
    out = resample_inputs(source, target, 2)
    # midpoints 0.125, 0.375 | 1.125, 2.375 (the second target segment starts at 0.5)
    assert [row[0] for row in out[0]] == [1.0, 1.0]
    assert [row[0] for row in out[1]] == [2.0, 2.0]
    out = resample_inputs(source, target, 5)  # midpoints 0.75 (source 0) and 1.25 (source 1)
    assert [row[0] for row in out[1]] == [1.0, 2.0, 2.0, 2.0, 2.0]


def test_path_constraints_move_onto_the_coarse_pieces():
    x = sp.Symbol("x")
    every = PathConstraint("all", (x,))
    some = PathConstraint("some", (x,), frozenset({1, 4}))
    cuts = [0, 3, 5, 8]  # pieces [0, 3), [3, 5), [5, 8)
    out = coarse_path_constraints([every, some], cuts)
    assert out[0].segments is None
    assert out[1].segments == frozenset({0, 1})


@pytest.mark.parametrize("k", [16])
def test_the_coarse_start_keeps_the_better_of_two_multiplier_starts(k):
    """The coarse NLP is solved from IPOPT's least-squares and from zero initial multipliers and
    the lower objective is kept: on seeded car goal 16 of another seed (7) the least-squares
    start alone ends +65 % above the all-zero cold start's optimum; the pair comes within 2 %."""
    case = seeded_comparison("kinematic_car", seed=7)
    system, x0 = case.system, case.x0
    _, plan, wps = case.ls_plan(k)
    bounds = state_bound_constraints(system, dict(case.run.compare.state_bounds))
    options = RefinementOptions(intervals_per_segment=4, objective="effort")

    def solved(opts, initial="warm"):
        res = refine(plan, system, x0, wps, opts, initial=initial, path_constraints=bounds)
        assert res.success and res.residual_after <= TARGET, res.message
        return res

    best = effort(solved(options, "zeros").segments)
    pair = solved(options)
    assert "the better of 2 starts" in pair.message
    assert effort(pair.segments) <= best * (1 + GAP)
    single = solved(options.replace(warm_multipliers=False))
    assert "better of" not in single.message
    assert effort(single.segments) > best * (1 + GAP)
