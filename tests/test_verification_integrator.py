"""The verification integrator (DOP853 with compiled steps) against SciPy's DOP853.

``HybridSimulator`` integrates with :mod:`stratopt._dop853_compiled` by default: SciPy's method,
tableau and controller with each step one compiled CasADi function. On every committed plan its
boundary states agree with SciPy's DOP853 (both rtol = atol = 1e-12) to 1e-12 relative (measured
about 1e-15, benchmarks/check_committed_plans.py --integrator); its own error against a much
tighter integration is far below the 1e-9 acceptance of a plan.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import stratopt
from stratopt._dop853_compiled import compiled_for
from stratopt.plan import Segment
from stratopt.simulate import (
    RESIMULATION_ATOL,
    RESIMULATION_RTOL,
    HybridSimulator,
    integrator_agreement,
)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from check_committed_plans import load  # noqa: E402

AGREEMENT = 1e-12
"""Largest relative difference of the boundary states to SciPy's DOP853 (the issue's rtol)."""
OWN_ERROR = 1e-11
"""Largest difference to a reference integration at rtol = atol = 1e-14: two orders below the
1e-9 acceptance of a re-simulated plan."""
SMALL_PLAN = 400


def _plans() -> list:
    out = []
    for f in sorted((ROOT / "results").glob("**/plan.json")):
        segments = json.loads(f.read_text()).get("segments", [])
        marks = [pytest.mark.slow] if len(segments) > SMALL_PLAN else []
        out.append(pytest.param(f, id=str(f.parent.relative_to(ROOT / "results")), marks=marks))
    return out


@pytest.mark.parametrize("plan_file", _plans())
def test_committed_plan_agrees_with_scipys_dop853(plan_file):
    plan, system = load(plan_file)
    a = integrator_agreement(system, plan.x0, plan.segments)
    assert a.integrator == "compiled"
    assert a.max_relative <= AGREEMENT


@pytest.fixture(scope="module")
def hexapod_plan():
    planner = stratopt.Planner("configs/hexapod_constant_paper_plain.yaml")
    return planner.system, planner.plan()


def test_checks_samples_and_dense_output_match_scipys(hexapod_plan):
    system, plan = hexapod_plan
    segs = plan.segments[:40]
    ref = HybridSimulator(system, integrator="scipy").run(plan.x0, segs)
    sim = HybridSimulator(system).run(plan.x0, segs)
    assert sim.violations == ref.violations
    rng = np.random.default_rng(0)
    for i, seg in enumerate(segs):
        ts, ys = sim.samples[i]
        np.testing.assert_array_equal(ts, ref.samples[i][0])
        assert np.max(np.abs(ys - ref.samples[i][1])) <= AGREEMENT
        # the dense output at the sample times is the samples, bit for bit; at the end the
        # boundary state; anywhere within the agreement of SciPy's dense output
        np.testing.assert_array_equal(sim.flows[i](np.linspace(0.0, seg.duration, ts.size)), ys)
        np.testing.assert_array_equal(
            sim.states_at(i, [seg.duration])[0], sim.boundary_states[i + 1]
        )
        tau = rng.uniform(-0.1, seg.duration + 0.1, 13)
        assert np.max(np.abs(sim.states_at(i, tau) - ref.states_at(i, tau))) <= AGREEMENT


def test_own_error_is_far_below_the_acceptance(hexapod_plan):
    system, plan = hexapod_plan
    segs = plan.segments[:40]
    sim = HybridSimulator(system).run(plan.x0, segs, check=False, ends_only=True)
    x = np.asarray(plan.x0, dtype=float)
    rhs_of = system.dynamics_numpy
    worst = 0.0
    for k, seg in enumerate(segs):
        rhs, u = rhs_of[seg.stratum], list(seg.u)
        x = solve_ivp(
            lambda _t, y, rhs=rhs, u=u: np.asarray(rhs(*y, *u), dtype=float).ravel(),
            (0.0, seg.duration),
            x,
            method="DOP853",
            rtol=1e-14,
            atol=1e-14,
        ).y[:, -1]
        worst = max(worst, float(np.max(np.abs(sim.boundary_states[k + 1] - x))))
    assert worst <= OWN_ERROR


def test_ramps_agree(hexapod_plan):
    system, plan = hexapod_plan
    ramp = [
        Segment(s.stratum, s.duration, s.u, s.label, tuple(0.5 * v for v in s.u))
        for s in plan.segments[:20]
    ]
    a = integrator_agreement(system, plan.x0, ramp)
    assert a.integrator == "compiled" and a.max_relative <= AGREEMENT


def _small_system():
    problem = stratopt.load_problem(
        {
            "name": "functions",
            "states": ["x", "y"],
            "inputs": ["u"],
            "dynamics": {"x": "u", "y": "(abs(x) + atan2(x, 2) + sqrt(1 + x**2) + exp(-x)) * u"},
        }
    )
    return stratopt.Planner(problem, start=[0.0, 0.0]).system


def test_every_function_of_the_grammar_compiles():
    system = _small_system()
    stratum = next(iter(system.strata))
    segs = [Segment(stratum, 1.0, (1.0,)), Segment(stratum, 2.0, (-0.4,))]
    a = integrator_agreement(system, [0.1, 0.0], segs)  # x > 0: away from the kink of abs
    assert a.integrator == "compiled" and a.max_relative <= AGREEMENT


def test_a_model_without_casadi_form_runs_scipys_dop853(monkeypatch):
    import stratopt._dop853_compiled as compiled

    system = _small_system()
    compiled._CACHE.pop(system, None)
    monkeypatch.setattr(compiled, "_lambdified_rhs", lambda _system, _stratum: None)
    assert compiled_for(system, RESIMULATION_RTOL, RESIMULATION_ATOL) is None
    segs = [Segment(next(iter(system.strata)), 1.0, (1.0,))]
    sim = HybridSimulator(system).run([-0.5, 0.0], segs)
    ref = HybridSimulator(system, integrator="scipy").run([-0.5, 0.0], segs)
    np.testing.assert_array_equal(sim.boundary_states, ref.boundary_states)
    compiled._CACHE.pop(system, None)


def test_unknown_integrator_is_refused(hexapod_plan):
    with pytest.raises(ValueError, match="integrator"):
        HybridSimulator(hexapod_plan[0], integrator="rk4")
