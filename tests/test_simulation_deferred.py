"""HybridSimulator.run_deferred: the end states now, the dense part on first use (issue 27).

A model without contacts has no hybrid check, so a checked re-simulation can integrate the end
states first and the samples and dense output when something reads them. Checked here: the
deferred result equals the full run bit for bit (boundary states, samples, dense output), the
dense part is integrated only when read, a pickle is the full simulation, and a model with
contacts gets the full run at once.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from stratopt.config import load_problem
from stratopt.plan import Segment
from stratopt.simulate import DeferredDenseSimulation, HybridSimulation, HybridSimulator
from stratopt.systems.strata import cached_system_from_spec
from tests.conftest import ROOT

UNICYCLE = """\
name: deferred_unicycle
states: [x, y, th]
inputs: [v, w]
strata:
  S0:
    contacts: []
    dynamics: {x: cos(th)*v, y: sin(th)*v, th: w}
"""
SEGMENTS = [
    Segment("S0", 0.4, (1.0, 0.3)),
    Segment("S0", 0.0, (0.2, 0.1)),
    Segment("S0", 0.7, (-0.5, 1.2)),
    Segment("S0", 0.25, (0.8, -0.9)),
]
X0 = np.array([0.1, -0.2, 0.3])


@pytest.fixture(scope="module")
def unicycle(tmp_path_factory):
    path = tmp_path_factory.mktemp("deferred") / "unicycle.yaml"
    path.write_text(UNICYCLE)
    return cached_system_from_spec(load_problem(path))[0]


def test_deferred_equals_the_full_run(unicycle):
    simulator = HybridSimulator(unicycle)
    full = simulator.run(X0, SEGMENTS)
    deferred = simulator.run_deferred(X0, SEGMENTS)
    assert isinstance(deferred, DeferredDenseSimulation)
    assert not deferred.dense_done
    np.testing.assert_array_equal(deferred.boundary_states, full.boundary_states)
    np.testing.assert_array_equal(deferred.times, full.times)
    assert deferred.violations == [] == full.violations
    assert not deferred.dense_done  # the end states and checks did not need the dense part
    assert deferred.has_dense_output(len(SEGMENTS)) and full.has_dense_output(len(SEGMENTS))
    assert not deferred.dense_done  # saying it has one does not integrate it
    assert not simulator.run(X0, SEGMENTS, check=False, ends_only=True).has_dense_output(
        len(SEGMENTS)
    )
    assert len(deferred.samples) == len(full.samples)
    assert deferred.dense_done
    for (ta, xa), (tb, xb) in zip(deferred.samples, full.samples, strict=True):
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(xa, xb)
    tau = np.linspace(0.0, 0.7, 9)
    np.testing.assert_array_equal(deferred.states_at(2, tau), full.states_at(2, tau))


def test_a_pickle_is_the_full_simulation(unicycle):
    deferred = HybridSimulator(unicycle).run_deferred(X0, SEGMENTS)
    copy = pickle.loads(pickle.dumps(deferred))
    assert type(copy) is HybridSimulation
    np.testing.assert_array_equal(copy.boundary_states, deferred.boundary_states)
    assert len(copy.flows) == len(SEGMENTS)


def test_a_model_with_contacts_is_simulated_in_full():
    system = cached_system_from_spec(load_problem(ROOT / "problems" / "hexapod.yaml"))[0]
    stratum = system.bottom_stratum(np.zeros(system.n))
    segments = [Segment(stratum, 0.2, tuple([0.1] * len(system.inputs)))]
    sim = HybridSimulator(system).run_deferred(np.zeros(system.n), segments)
    assert not isinstance(sim, DeferredDenseSimulation)
    assert len(sim.flows) == 1 and len(sim.samples) == 1


def test_retiming_samples_state_rates_from_the_plan_simulation(unicycle):
    """A state limit whose rate depends on the state (x' = cos(th) v): the retiming samples it
    from the plan's own re-simulation when given, with the same result as a new re-simulation."""
    from stratopt.timing import Limits, retime
    from stratopt.timing.geometry import line_problems

    limits = Limits(
        velocity={"v": 1.0, "w": 2.0}, acceleration={"v": 2.0, "w": 4.0}, state_velocity={"x": 0.6}
    )
    own = HybridSimulator(unicycle).run_deferred(X0, SEGMENTS)
    fresh = line_problems(SEGMENTS, unicycle, limits, X0)
    reused = line_problems(SEGMENTS, unicycle, limits, X0, own)
    assert own.dense_done  # the state-rate samples came from its dense output
    assert [p.bounds for p in reused] == [p.bounds for p in fresh]
    a = retime(SEGMENTS, unicycle, limits, x0=X0)
    b = retime(SEGMENTS, unicycle, limits, x0=X0, simulation=own)
    assert a.summary() == b.summary()
    # a simulation of other segments is not used
    other = HybridSimulator(unicycle).run(X0, SEGMENTS[:2])
    assert [p.bounds for p in line_problems(SEGMENTS, unicycle, limits, X0, other)] == [
        p.bounds for p in fresh
    ]
