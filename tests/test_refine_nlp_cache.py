"""Build once, solve many (issue 27): the refinement NLP with parametric RK4 substeps.

The NLP of a stratum sequence is cached per system (:func:`stratopt.refine.nlp.get_nlp`) with
each segment's substeps as parameters, so a plan on the same sequence whose durations ask for
other substeps re-solves the cached NLP (:meth:`ShootingNLP.bound`). Checked here: the bound NLP's
functions equal those of an NLP built for those substeps with the substeps in the graph; a
re-solve on the cached NLP gives the plan a fresh build gives; another stratum sequence, segment
count, system or structural option builds another NLP.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest

import stratopt
from stratopt.config import load_problem
from stratopt.plan import Segment
from stratopt.refine import RefinementOptions, build_structure
from stratopt.refine.nlp import ShootingNLP, clear_cache, get_nlp
from stratopt.systems.strata import cached_system_from_spec
from tests.conftest import ROOT

UNICYCLE = """\
name: cache_unicycle
states: [x, y, th]
inputs: [v, w]
strata:
  S0:
    contacts: []
    dynamics: {x: cos(th)*v, y: sin(th)*v, th: w}
"""
CAR = """\
name: cache_car
states: [x, y, phi, th]
inputs: [v, w]
strata:
  S0:
    contacts: []
    dynamics: {x: cos(th)*v, y: sin(th)*v, phi: w, th: tan(phi)*v}
"""
MAX_STEP = 0.05
DURATIONS_A = (0.3, 0.1, 0.2, 0.05)
"""Substeps 4, 1, 2, 1 at N = 2 and max_step 0.05 (``2^ceil(log2(T / (N max_step)))``)."""
DURATIONS_B = (0.05, 0.38, 0.15, 0.7)
"""Substeps 1, 4, 2, 8: other substeps and a higher level on the same stratum sequence."""
INPUTS = ((0.4, 0.2), (-0.1, 0.5), (0.3, -0.4), (0.2, 0.1))
VALUE_TOL = 1e-13
"""The functions of the bound NLP and of a fixed-substep build: the same arithmetic."""
PLAN_TOL = 1e-10
Z_SCALE = 2.0
"""Random decision variables: inputs large enough that other substeps give other RK4 steps."""
SUBSTEP_EFFECT = 1e-9
"""Smallest difference of g under other substeps at such a point (rounding is about 1e-15)."""


@dataclass(frozen=True)
class Waypoint:
    state: tuple[float, ...]
    kind: str
    segment_end: int


def _system(tmp_path_factory, text: str, name: str):
    path = tmp_path_factory.mktemp(name) / f"{name}.yaml"
    path.write_text(text)
    return cached_system_from_spec(load_problem(path))[0]


@pytest.fixture(scope="module")
def unicycle(tmp_path_factory):
    return _system(tmp_path_factory, UNICYCLE, "cache_unicycle")


def _structure(system, durations, options, strata=None):
    strata = strata or ["S0"] * len(durations)
    segments = [Segment(s, T, u) for s, T, u in zip(strata, durations, INPUTS, strict=False)]
    waypoints = [Waypoint((0.1, 0.2, 0.3)[: system.n] + (0.0,) * (system.n - 3), "described", 4)]
    return build_structure(system, segments, waypoints, options)


def _options(**kw) -> RefinementOptions:
    return RefinementOptions(max_step=MAX_STEP, intervals_per_segment=2, **kw)


def test_the_durations_ask_for_other_substeps(unicycle):
    options = _options()
    a, b = _structure(unicycle, DURATIONS_A, options), _structure(unicycle, DURATIONS_B, options)
    assert a.substeps != b.substeps
    assert a.key(options) != b.key(options)  # substeps in the graph: two NLPs
    assert a.key(options, parametric_substeps=True) != b.key(options, parametric_substeps=True)
    # the same largest level: one NLP
    c = _structure(unicycle, (0.7, 0.1, 0.05, 0.2), options)
    assert max(c.substeps) == max(b.substeps) and c.substeps != b.substeps
    assert c.key(options, parametric_substeps=True) == b.key(options, parametric_substeps=True)


def test_a_cached_nlp_bound_to_other_substeps_equals_a_fixed_build(unicycle):
    clear_cache()
    options = _options()
    b = _structure(unicycle, DURATIONS_B, options)
    c = _structure(unicycle, (0.7, 0.1, 0.05, 0.2), options)
    first, cached = get_nlp(unicycle, b, options)
    assert not cached and first.parametric
    bound, cached = get_nlp(unicycle, c, options)
    assert cached and bound.structure is c and bound is not first
    assert bound.solver is first.solver  # the same IPOPT instance, re-solved
    fixed = ShootingNLP(unicycle, c, options, parametric_substeps=False)
    assert not fixed.parametric
    rng = np.random.default_rng(0)
    z = Z_SCALE * rng.standard_normal(bound.n_variables)
    durations = np.array([0.7, 0.1, 0.05, 0.2])
    ref = 0.3 * rng.standard_normal(bound.n_variables)
    p = bound.parameters(np.zeros(3), [np.array([0.1, 0.2, 0.3])], durations, ref, 0.5, 1.0)
    p_fixed = fixed.parameters(np.zeros(3), [np.array([0.1, 0.2, 0.3])], durations, ref, 0.5, 1.0)
    lam = rng.standard_normal(bound.n_constraints)
    for name, args in [
        ("nlp_g", ()),
        ("nlp_jac_g", ()),
        ("nlp_grad_f", ()),
        ("nlp_hess_l", (0.7, lam)),
    ]:
        ours = bound.solver.get_function(name)(z, p, *args)
        want = fixed.solver.get_function(name)(z, p_fixed, *args)
        ours, want = (v if isinstance(v, (list, tuple)) else [v] for v in (ours, want))
        for x, y in zip(ours, want, strict=True):
            x, y = ca.DM(x), ca.DM(y)
            assert x.sparsity() == y.sparsity(), name
            np.testing.assert_allclose(x.full(), y.full(), rtol=0, atol=VALUE_TOL, err_msg=name)
    # the unbound NLP evaluates its own substeps: another g at the same z
    g_first = np.asarray(
        first.solver.get_function("nlp_g")(
            z, first.parameters(np.zeros(3), [np.array([0.1, 0.2, 0.3])], durations, ref, 0.5, 1.0)
        )
    ).ravel()
    g_bound = np.asarray(bound.solver.get_function("nlp_g")(z, p)).ravel()
    assert np.max(np.abs(g_first - g_bound)) > SUBSTEP_EFFECT
    # the rollout uses the bound structure's steps
    inputs = [np.tile(u, (2, 1)) for u in INPUTS]
    np.testing.assert_array_equal(
        bound.rollout(np.zeros(3), inputs, durations), fixed.rollout(np.zeros(3), inputs, durations)
    )


def test_structure_system_and_options_changes_build_another_nlp(unicycle, tmp_path_factory):
    clear_cache()
    options = _options()
    b = _structure(unicycle, DURATIONS_B, options)
    assert not get_nlp(unicycle, b, options)[1]
    assert get_nlp(unicycle, b, options)[1]
    reordered = _structure(unicycle, DURATIONS_B[::-1], options)
    assert reordered.substeps != b.substeps
    assert get_nlp(unicycle, reordered, options)[1]  # same sequence and levels: shared
    # another segment count
    three = build_structure(
        unicycle,
        [Segment("S0", T, u) for T, u in zip(DURATIONS_B[:3], INPUTS, strict=False)],
        [Waypoint((0.1, 0.2, 0.3), "described", 3)],
        options,
    )
    assert not get_nlp(unicycle, three, options)[1]
    # a structural option (tolerance), the lift of levels by min_substeps
    assert not get_nlp(unicycle, b, options.replace(tolerance=1e-9))[1]
    raised = options.replace(min_substeps=2)
    b2 = _structure(unicycle, DURATIONS_B, raised)
    assert not get_nlp(unicycle, b2, raised)[1]
    # another system with the same stratum names and sizes of segments
    car = _system(tmp_path_factory, CAR, "cache_car")
    car_structure = _structure(car, DURATIONS_B, options)
    nlp, cached = get_nlp(car, car_structure, options)
    assert not cached and nlp.system is car


@pytest.fixture(scope="module")
def planner():
    run = stratopt.load_run(ROOT / "configs" / "compare" / "unicycle.yaml")
    return run, stratopt.Planner(run, refine={"enabled": False})


def _plans_on_one_sequence(run, planner):
    """Two LS plans of sampled goals on one stratum sequence whose substeps differ."""
    from stratopt.compare.runner import sample_goals
    from stratopt.refine.problem import substeps_for

    options = RefinementOptions(intervals_per_segment=4)
    seen: dict[int, tuple] = {}
    for goal in sample_goals(run, planner.system, planner.model.setup.bottom):
        plan = planner.plan(goal)
        subs = substeps_for([s.duration for s in plan.segments], options)
        key = len(plan.segments)
        if key in seen and seen[key][1] != subs and max(seen[key][1]) == max(subs):
            return seen[key][0], plan
        seen.setdefault(key, (plan, subs))
    raise AssertionError("no two sampled goals share a sequence with other substeps")


def test_a_re_solve_on_the_cached_nlp_gives_the_fresh_build_plan(planner):
    first, second = _plans_on_one_sequence(*planner)
    clear_cache()
    a = first.refine(objective="effort")
    reused = second.refine(objective="effort")
    assert a.outcome.refinement.success and reused.outcome.refinement.success
    assert reused.outcome.refinement.cached and reused.outcome.refinement.build_time == 0.0
    clear_cache()
    fresh = second.refine(objective="effort")
    assert not fresh.outcome.refinement.cached
    assert fresh.outcome.refinement.iterations == reused.outcome.refinement.iterations
    x = np.array([[s.duration, *s.u] for s in reused.segments])
    y = np.array([[s.duration, *s.u] for s in fresh.segments])
    assert x.shape == y.shape
    np.testing.assert_allclose(x, y, rtol=0, atol=PLAN_TOL)
    assert reused.max_error <= 1e-9
