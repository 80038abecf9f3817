"""A warm start outside the refinement's constraints: slowed onto the input bounds, continuation on
the path rows it breaks.

* :func:`stratopt.refine.refine.within_input_bounds`: on seeded random plans of the unicycle and
  the hexapod, every slowed segment ``(u / k, k T)`` re-simulates to the same end state as
  ``(u, T)`` (a driftless path does not depend on its speed), every acting input then meets its
  bounds, and segments within them (or with bounds that exclude 0) are kept as they were.
* :func:`stratopt.refine.refine._path_continuation`: the bounds of its stages (each broken row
  moved the stated fraction toward the warm start's value, the others kept, the last stage the
  true bounds), each stage started from the previous iterate, a failing stage ending it.
* A user's robot (``tests/data/user_robots/crab.yaml``, not a bundled example) whose LS warm
  start exceeds an input bound by 25 %: refined within the bound, the plan's end points met; the
  same request without the slow-down fails.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

import stratopt
from stratopt.config import load_problem
from stratopt.pipeline import build_system
from stratopt.plan import Segment
from stratopt.refine.nlp import NLPSolution
from stratopt.refine.options import (
    PATH_CONTINUATION_FRACTIONS,
    PATH_CONTINUATION_PAD,
    RefinementOptions,
)
from stratopt.refine.refine import _path_continuation, within_input_bounds
from stratopt.simulate import HybridSimulator

ROOT = Path(__file__).resolve().parents[1]
SEEDS = range(5)
SEGMENTS = 30
SAME_PATH_RTOL = 1e-9
"""End states of a segment and its slowed copy (DOP853 at rtol 1e-12 each)."""


def _system(name: str):
    system, _ = build_system(load_problem(ROOT / "problems" / f"{name}.yaml"))
    return system


def _plan(system, rng: np.random.Generator) -> list[Segment]:
    strata = list(system.strata)
    out = []
    for _ in range(SEGMENTS):
        stratum = strata[int(rng.integers(len(strata)))]
        u = np.zeros(len(system.inputs))
        act = system.strata[stratum].active_inputs()
        u[act] = rng.normal(0.0, 1.0, len(act))
        out.append(Segment(stratum, float(rng.uniform(0.05, 0.3)), tuple(u.tolist())))
    return out


BOUNDS = {
    "unicycle": RefinementOptions(input_bounds={"v": (-0.6, 0.8), "w": (-0.5, 0.5)}),
    "unicycle_uniform": RefinementOptions(input_bound=0.7),
    "unicycle_positive": RefinementOptions(input_bounds={"v": (0.1, 0.8)}),
    "hexapod": RefinementOptions(input_bound=0.5, input_bounds={"u1": (-0.3, 0.9)}),
}


def _limits(system, options):
    names = list(system.input_names)
    lo, hi = np.full(len(names), -np.inf), np.full(len(names), np.inf)
    if options.input_bound is not None:
        lo[:], hi[:] = -options.input_bound, options.input_bound
    for name, (a, b) in (options.input_bounds or {}).items():
        j = names.index(name)
        lo[j], hi[j] = max(lo[j], a), min(hi[j], b)
    return lo, hi


@pytest.mark.parametrize("case", sorted(BOUNDS))
@pytest.mark.parametrize("seed", SEEDS)
def test_a_slowed_warm_start_follows_the_same_path_within_the_bounds(case, seed):
    system = _system(case.split("_")[0])
    options = BOUNDS[case]
    segments = _plan(system, np.random.default_rng([seed, 27]))
    slowed, count = within_input_bounds(segments, system, options)
    lo, hi = _limits(system, options)
    around_zero = (lo <= 0) & (hi >= 0)
    x0 = np.zeros(system.n)
    sim = HybridSimulator(system)
    changed = 0
    for seg, new in zip(segments, slowed, strict=True):
        act = system.strata[seg.stratum].active_inputs()
        u, v = np.asarray(seg.u), np.asarray(new.u)
        if new is seg:
            outside = [j for j in act if around_zero[j] and not lo[j] <= u[j] <= hi[j]]
            assert outside == []
            continue
        changed += 1
        k = new.duration / seg.duration
        assert k > 1.0
        np.testing.assert_allclose(v * k, u, rtol=1e-15)
        for j in act:
            if around_zero[j]:
                assert lo[j] <= v[j] <= hi[j]
        a = sim.run(x0, [seg], check=False).final
        b = sim.run(x0, [new], check=False).final
        np.testing.assert_allclose(b, a, rtol=SAME_PATH_RTOL, atol=SAME_PATH_RTOL)
    assert changed == count
    if case != "unicycle_positive":
        assert count > 0  # the drawn inputs (standard normal) exceed these bounds somewhere


class _ScriptedNLP:
    """The parts of a ShootingNLP that _path_continuation uses, with scripted solves."""

    def __init__(self, successes):
        self.kinds = np.array(["eq", "path", "path", "path", "free"])
        self.path_lower = np.array([0.0, 1.0, -2.0])
        self.successes = list(successes)
        self.calls = []

    def path_values(self, states):
        return np.array([-1.0, 3.0, -2.5])  # row 0 broken by 1, row 1 met, row 2 broken by 0.5

    def solve(self, z, p, lbx, ubx, lbg, ubg, zero_multipliers=False):
        self.calls.append((np.array(z), lbg.copy()))
        ok = self.successes.pop(0)
        return NLPSolution(
            np.array(z) + 1.0, "Solve_Succeeded" if ok else "Failed", ok, 3, 0.0, 0.0
        )


def _direct():
    return NLPSolution(np.zeros(2), "Infeasible_Problem_Detected", False, 9, 0.0, 0.0)


def test_the_continuation_moves_only_the_broken_rows_stage_by_stage():
    nlp = _ScriptedNLP([True] * len(PATH_CONTINUATION_FRACTIONS))
    lbg = np.array([0.0, 0.0, 1.0, -2.0, 0.0])
    earlier, last = _path_continuation(
        nlp, np.zeros(2), None, None, None, lbg, np.full(5, np.inf), None, _direct()
    )
    assert last.ipopt_success and len(nlp.calls) == len(PATH_CONTINUATION_FRACTIONS)
    assert earlier[0].ipopt_status == "Infeasible_Problem_Detected"
    assert len(earlier) == len(PATH_CONTINUATION_FRACTIONS)  # the direct solve and the relaxed
    for i, (f, (z, stage)) in enumerate(zip(PATH_CONTINUATION_FRACTIONS, nlp.calls, strict=True)):
        pad = PATH_CONTINUATION_PAD if f > 0 else 0.0
        assert stage[0] == 0.0 and stage[4] == 0.0  # other rows untouched
        assert stage[1] == pytest.approx(0.0 + f * (-1.0) - pad)
        assert stage[2] == 1.0  # met by the warm start: its true bound throughout
        assert stage[3] == pytest.approx(-2.0 + f * (-0.5) - pad)
        np.testing.assert_array_equal(z, np.full(2, float(i)))  # from the previous iterate
    np.testing.assert_array_equal(nlp.calls[-1][1], lbg)  # the last stage: the true bounds


def test_a_failing_stage_ends_the_continuation():
    nlp = _ScriptedNLP([True, False, True, True])
    lbg = np.array([0.0, 0.0, 1.0, -2.0, 0.0])
    earlier, last = _path_continuation(
        nlp, np.zeros(2), None, None, None, lbg, np.full(5, np.inf), None, _direct()
    )
    assert len(nlp.calls) == 2 and not last.ipopt_success and len(earlier) == 2


@pytest.mark.slow
def test_a_users_robot_refined_within_an_input_bound_its_warm_start_breaks(monkeypatch):
    """The crab's LS plan drives u1 at 1.0; with |u1| <= 0.8 and the plan's fixed durations the
    refinement is infeasible (IPOPT: Infeasible_Problem_Detected, measured) unless the warm start
    is first slowed onto the bound."""
    run = stratopt.load_run(ROOT / "tests" / "data" / "user_robots" / "crab_two_goals.yaml")
    planner = stratopt.Planner(run)
    plan = planner.plan(run.waypoints[-1].state)
    bounds = {"input_bounds": {"u1": [-0.8, 0.8]}}
    refined = plan.refine(objective="effort", constraints=bounds)
    r = refined.outcome.refinement
    assert r.success, r.message
    assert "slowed down onto the input bounds" in r.message
    assert max(abs(s.u[0]) for s in refined.segments) <= 0.8 * (1 + 1e-9)
    assert refined.max_error <= 1e-9
    assert refined.simulate().ok
    # the same request without the slow-down fails: the feature is what makes it converge
    module = importlib.import_module("stratopt.refine.refine")
    monkeypatch.setattr(module, "within_input_bounds", lambda s, system, o: (list(s), 0))
    unslowed = plan.refine(objective="effort", constraints=bounds).outcome.refinement
    assert not unslowed.success
