"""Reused re-simulations equal fresh ones (issue 16, item 4: simulate each plan once, reuse it).

Every shortcut is compared with what it replaces: a restarted DOP853 with a new solver, the
end-states-only simulation with the sampled one, the kept dense output with a new integration
at the same times, the batched hybrid checks with a per-sample reference, the retimed states taken
from the re-simulation with the integration of the retimed inputs and a tight reference, and the
refinement's LS-plan re-simulation with a fresh one.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import DOP853

from stratopt.config import load_run
from stratopt.errors import NumericalError
from stratopt.pipeline import retimed_samples, solve_run
from stratopt.refine import RefinementOptions, refine
from stratopt.simulate import (
    RESIMULATION_ATOL,
    RESIMULATION_RTOL,
    Dop853Runner,
    HybridSimulator,
    Segment,
    dop853_end,
    dop853_samples,
    sample_plan,
    uniform_times,
    uniform_times_many,
)
from stratopt.timing import TimingError, retime
from stratopt.timing.trajectory import _local_times
from tests.conftest import CONFIGS
from tests.test_timing_sampling import (
    ACROSS_KINKS_AGREEMENT,
    BACKENDS,
    LIMITS,
    REFERENCE_AGREEMENT,
    SAMPLES,
    SEGMENTS,
    _reference_states,
    _system,
)

SAMPLE_AGREEMENT = 1e-11
"""Retimed states from the dense output against the integration of the retimed inputs piece by
piece (both DOP853 at 1e-12)."""
FAST_FAIL_ITERATIONS = 60


def _rhs(system, seg):
    rhs, inputs = system.dynamics_numpy[seg.stratum], list(seg.u)
    return lambda _t, y: np.asarray(rhs(*y.tolist(), *inputs), dtype=float).ravel()


@pytest.fixture(scope="module")
def hexapod():
    return _system("hexapod")


def test_restarted_solver_takes_a_new_solvers_steps(hexapod):
    """One solver restarted segment after segment gives the samples of a new solver each time."""
    x0, segs = SEGMENTS["hexapod"]
    runner = Dop853Runner(RESIMULATION_RTOL, RESIMULATION_ATOL)
    x_new, x_reused, solvers = x0.copy(), x0.copy(), set()
    for seg in segs:
        f = _rhs(hexapod, seg)
        t_eval = np.linspace(0.0, seg.duration, 5)
        kw = {"rtol": RESIMULATION_RTOL, "atol": RESIMULATION_ATOL, "context": "test"}
        fresh = dop853_samples(f, 0.0, seg.duration, x_new, t_eval, **kw)
        reused = dop853_samples(f, 0.0, seg.duration, x_reused, t_eval, runner=runner, **kw)
        np.testing.assert_array_equal(reused, fresh)
        solvers.add(id(runner._solver))
        x_new, x_reused = fresh[-1], reused[-1]
    assert len(solvers) == 1  # the same solver, restarted
    with pytest.raises(ValueError, match="tolerances"):
        dop853_samples(
            _rhs(hexapod, segs[0]), 0.0, 1.0, x0, np.ones(1), rtol=1e-6, atol=1e-6,
            context="test", runner=runner,
        )  # fmt: skip


def test_end_state_is_the_last_sample_bit_for_bit(hexapod):
    """dop853_end (no dense output) returns the dense output's value at the end exactly."""
    x0, segs = SEGMENTS["hexapod"]
    x = x0.copy()
    kw = {"rtol": RESIMULATION_RTOL, "atol": RESIMULATION_ATOL, "context": "test"}
    for seg in segs:
        f = _rhs(hexapod, seg)
        sampled = dop853_samples(f, 0.0, seg.duration, x, np.array([seg.duration]), **kw)[-1]
        np.testing.assert_array_equal(dop853_end(f, 0.0, seg.duration, x, **kw), sampled)
        solver = DOP853(f, 0.0, x, seg.duration, **{k: kw[k] for k in ("rtol", "atol")})
        while solver.status == "running":
            solver.step()
        np.testing.assert_array_equal(solver.dense_output()(seg.duration), sampled)
        x = sampled


def test_end_states_only_equal_the_sampled_simulation(hexapod):
    x0, segs = SEGMENTS["hexapod"]
    segs = [*segs, Segment("S12", 0.0, (0.0, 0.0, 0.0, 0.0))]  # a zero-length segment too
    sim = HybridSimulator(hexapod)
    full = sim.run(x0, segs)
    ends = sim.run(x0, segs, check=False, ends_only=True)
    np.testing.assert_array_equal(ends.boundary_states, full.boundary_states)
    np.testing.assert_array_equal(ends.times, full.times)
    assert ends.samples == [] and ends.flows == [] and ends.violations == []
    with pytest.raises(NumericalError, match="end states only"):
        ends.states_at(0, np.zeros(1))
    with pytest.raises(ValueError, match="check=False"):
        sim.run(x0, segs, ends_only=True)


def test_dense_output_equals_a_new_integration_at_any_time(hexapod):
    """flows[i](tau) is what dop853_samples returns at tau (the steps do not depend on the
    sample times), the samples at the sample times and the boundary states at the ends."""
    x0, segs = SEGMENTS["hexapod"]
    sim = HybridSimulator(hexapod, integrator="scipy").run(x0, segs)
    rng = np.random.default_rng(3)
    kw = {"rtol": RESIMULATION_RTOL, "atol": RESIMULATION_ATOL, "context": "test"}
    for i, seg in enumerate(segs):
        tau = np.sort(np.concatenate([rng.uniform(0.0, seg.duration, 9), [0.0, seg.duration]]))
        fresh = dop853_samples(
            _rhs(hexapod, seg), 0.0, seg.duration, sim.boundary_states[i], tau, **kw
        )
        np.testing.assert_array_equal(sim.states_at(i, tau), fresh)
        ts, ys = sim.samples[i]
        np.testing.assert_array_equal(sim.flows[i](np.linspace(0.0, seg.duration, ts.size)), ys)
        np.testing.assert_array_equal(
            sim.states_at(i, [seg.duration])[0], sim.boundary_states[i + 1]
        )
        np.testing.assert_array_equal(sim.states_at(i, [-1.0, 2 * seg.duration]), fresh[[0, -1]])


def testuniform_times_are_linspace_bit_for_bit():
    unit = np.arange(8.0)
    rng = np.random.default_rng(5)
    durations = [*rng.uniform(0.0, 5.0, 2000), *(10.0 ** rng.uniform(-300, 300, 2000)), 5e-324]
    for d in durations:
        np.testing.assert_array_equal(uniform_times(float(d), unit), np.linspace(0.0, d, 8))


@pytest.mark.parametrize("count", [2, 8, 50])
def test_uniform_times_of_a_whole_plan_equal_each_segments(count):
    """``uniform_times_many`` (one array product for every segment) against ``linspace``."""
    rng = np.random.default_rng([5, count])
    durations = [*rng.uniform(0.0, 5.0, 500), *(10.0 ** rng.uniform(-300, 300, 500)), 5e-324]
    durations += [0.0, -1.0]
    many = uniform_times_many(durations, count)
    for d, got in zip(durations, many, strict=True):
        expected = np.linspace(0.0, d, count) if d > 0 else np.zeros(1)
        np.testing.assert_array_equal(got, expected)


def _reference_checks(system, x0, segs, sim, tol):
    """The hybrid checks one sample at a time, in the order the simulator reports them."""
    names = list(system.contacts)

    def levels(x):
        return [float(np.broadcast_to(v, ())) for v in system.levels_numpy(*x)]

    out, previous = [], None
    for i, seg in enumerate(segs):
        held = system.strata[seg.stratum].contacts
        new = held if previous is None else held - system.strata[previous].contacts
        at = dict(zip(names, levels(sim.boundary_states[i]), strict=True))
        out += [
            f"segment {i}: switch {previous} -> {seg.stratum} makes contact {c} at phi = "
            f"{at[c]:.3g} (not a contact event)"
            for c in sorted(new)
            if abs(at[c]) > tol
        ]
        for x in sim.samples[i][1]:
            for c, v in zip(names, levels(x), strict=True):
                if c in held and abs(v) > tol:
                    out.append(
                        f"segment {i} ({seg.stratum}): contact {c} should hold but phi = {v:.3g}"
                    )
                elif c not in held and v < -tol:
                    out.append(
                        f"segment {i} ({seg.stratum}): contact {c} penetrates, phi = {v:.3g}"
                    )
        previous = seg.stratum
    return out


def test_batched_checks_report_what_a_per_sample_check_reports(hexapod):
    """A plan that breaks contacts and penetrates: the same violations, in the same order."""
    names = list(hexapod.state_names)
    x0 = np.zeros(len(names))
    x0[names.index("h2")] = 0.02  # tripod 2 lifted, yet the plan starts on S12 (both held)
    h1, h2 = (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)  # the lift inputs (u3, u4)
    segs = [
        Segment("S12", 0.5, (0.3, 0.3, 0.0, 0.0)),
        Segment("S1", 0.2, tuple(-v for v in h2)),  # tripod 2 goes below the ground
        Segment("S2", 0.3, h1),  # switch to S2 makes contact 2 off the ground; lifts 1
        Segment("S12", 0.4, (0.2, -0.1, 0.0, 0.0)),
    ]
    assert set(hexapod.input_names) >= {"u3", "u4"}
    sim = HybridSimulator(hexapod).run(x0, segs)
    assert sim.violations, "the plan was built to fail the checks"
    assert sim.violations == _reference_checks(hexapod, x0, segs, sim, 1e-7)


@pytest.mark.parametrize("backend", ["closed_form", "toppra"])
def test_retimed_states_from_the_simulation(hexapod, backend):
    """States at sigma(t) / |u| of the re-simulation: a tight reference to the sampler's
    agreement, the integration of the retimed inputs to its own accuracy (TOPPRA's many-piece
    profiles are integrated across their kinks, about 3e-9)."""
    x0, segs = SEGMENTS["hexapod"]
    res = retime(
        segs, hexapod, LIMITS["hexapod"], "time_optimal", backend=BACKENDS[backend](), x0=x0
    )
    sim = HybridSimulator(hexapod).run(x0, segs)
    reused = res.sample(n_per_segment=SAMPLES, simulation=sim)
    integrated = res.sample(n_per_segment=SAMPLES)
    agreement = SAMPLE_AGREEMENT if backend == "closed_form" else ACROSS_KINKS_AGREEMENT
    np.testing.assert_array_equal(reused.t, integrated.t)
    assert np.max(np.abs(reused.x - integrated.x)) <= agreement
    assert np.max(np.abs(reused.x - _reference_states(hexapod, res, x0, reused))) <= (
        REFERENCE_AGREEMENT
    )
    assert np.max(np.abs(reused.boundary_states - sim.boundary_states)) <= SAMPLE_AGREEMENT
    with pytest.raises(TimingError, match="not of this plan"):
        res.sample(simulation=HybridSimulator(hexapod).run(x0, segs[:-1]))
    with pytest.raises(TimingError, match="not of this plan"):
        res.sample(simulation=sim, x0=x0 + 0.1)


def test_pipeline_timed_samples_reuse_the_plan_simulation(tmp_path):
    """The timed trajectory of a solve (time-optimal unicycle, TOPPRA profiles) is the
    re-simulation at the retimed arc: on the plan's re-simulated boundary states, and within the
    accuracy of integrating the retimed inputs again (across the profiles' kinks)."""
    run = load_run(CONFIGS / "unicycle_timed.yaml")
    run = dataclasses.replace(run, timing=run.timing.model_copy(update={"motion": "segments"}))
    out = solve_run(run, tmp_path)
    reused = retimed_samples(out)
    integrated = out.retiming.sample(
        n_per_segment=out.samples_per_segment, x0=np.array(out.plan.x0)
    )
    assert reused.x.shape == integrated.x.shape
    assert np.max(np.abs(reused.x - integrated.x)) <= ACROSS_KINKS_AGREEMENT
    gap = np.max(np.abs(reused.boundary_states - out.simulation.boundary_states))
    assert gap <= SAMPLE_AGREEMENT


@pytest.fixture(scope="module")
def brockett(tmp_path_factory):
    out = solve_run(load_run(CONFIGS / "brockett.yaml"), tmp_path_factory.mktemp("brockett"))
    plan = out.plan
    return out.system, np.array(plan.x0), list(plan.segments), plan.waypoints


def test_refine_residual_before_is_a_fresh_simulations(brockett):
    system, x0, segs, wps = brockett
    res = refine(segs, system, x0, wps)
    assert res.success, res.message
    fresh = HybridSimulator(system).run(x0, segs)
    goals = [np.asarray(wps[i].state, dtype=float) for i in res.waypoints]
    before = [
        float(np.linalg.norm(fresh.boundary_states[wps[i].segment_end] - g))
        for i, g in zip(res.waypoints, goals, strict=True)
    ]
    assert res.residuals_before == before  # bit for bit
    again = HybridSimulator(system).run(x0, res.segments)
    np.testing.assert_array_equal(res.simulation.boundary_states, again.boundary_states)


def test_a_kept_ls_plan_has_its_checked_sampled_simulation(brockett):
    """A failed refinement returns the LS plan with the re-simulation a fresh run gives."""
    system, x0, segs, wps = brockett
    opts = RefinementOptions(
        durations="free",
        duration_bounds=(0.0, 0.1),
        input_bound=1.0,
        max_iterations=FAST_FAIL_ITERATIONS,
    )
    res = refine(segs, system, x0, wps, opts)
    assert not res.success and res.segments == segs
    fresh = HybridSimulator(system).run(x0, segs)
    sim = res.simulation
    np.testing.assert_array_equal(sim.boundary_states, fresh.boundary_states)
    assert sim.violations == fresh.violations
    assert len(sim.samples) == len(fresh.samples) == len(segs)
    for (ta, ya), (tb, yb) in zip(sim.samples, fresh.samples, strict=True):
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(ya, yb)


def test_rate_samples_come_from_the_dense_output(hexapod):
    """sample_plan reads the re-simulation's dense output: bit for bit an integration of each
    whole segment at the sample times, and within SAMPLE_AGREEMENT of integrating each segment
    only up to its last sample (what it does for a simulation of the end states only)."""
    x0, segs = SEGMENTS["hexapod"]
    simulator = HybridSimulator(hexapod, integrator="scipy")  # bit for bit dop853_samples
    sim = simulator.run(x0, segs)
    names, inputs = hexapod.state_names, hexapod.input_names
    traj = sample_plan(hexapod, segs, sim, names, inputs, 25.0)
    ends = simulator.run(x0, segs, check=False, ends_only=True)
    integrated = sample_plan(hexapod, segs, ends, names, inputs, 25.0)
    np.testing.assert_array_equal(traj.t, integrated.t)
    assert np.max(np.abs(traj.states - integrated.states)) <= SAMPLE_AGREEMENT
    kw = {"rtol": RESIMULATION_RTOL, "atol": RESIMULATION_ATOL, "context": "test"}
    for i, seg in enumerate(segs):
        rows = np.flatnonzero(traj.segment == i)
        local = np.minimum(traj.t[rows] - sim.times[i], seg.duration)  # the end: rounding
        whole = dop853_samples(
            _rhs(hexapod, seg), 0.0, seg.duration, sim.boundary_states[i], local, **kw
        )
        np.testing.assert_array_equal(traj.states[rows], whole)


@pytest.mark.parametrize("mode", ["prescribed", "time_optimal"])
def test_local_times_are_the_union_of_uniform_times_and_breakpoints(hexapod, mode):
    """The one-piece shortcut of _local_times returns what np.unique of the union returns."""
    x0, segs = SEGMENTS["hexapod"]
    backend = BACKENDS["closed_form"]()
    res = retime(segs, hexapod, LIMITS["hexapod"], mode, backend=backend, x0=x0)
    assert any(p.pieces == 1 for p in res.profiles) or mode != "prescribed"
    for prof in res.profiles:
        for n in (2, 3, 9, 40):
            if prof.duration <= 0.0:
                continue
            union = np.unique(np.concatenate([np.linspace(0.0, prof.duration, n), prof.times]))
            np.testing.assert_array_equal(_local_times(prof, None, n), union)
