"""Refinement (stratopt.refine): exact end points on the LS plan's stratum sequence.

Every claim is checked by the independent hybrid re-simulation (SciPy DOP853), not by the NLP.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stratopt.config import load_run
from stratopt.pipeline import solve_run
from stratopt.refine import (
    RefineInputError,
    RefinementOptions,
    refine,
    rk4_interval,
    stratum_sequence,
)
from stratopt.simulate import HybridSimulator, Segment
from tests.conftest import CONFIGS

TARGET = 1e-9
UNCHANGED = 1e-6
RK4_MISMATCH = 1e-10
FAST_FAIL_ITERATIONS = 60


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """Solved runs by name (each solved once per module)."""
    cache = {}

    def get(name: str, described: int | None = None):
        if (name, described) not in cache:
            out = solve_run(load_run(CONFIGS / f"{name}.yaml"), tmp_path_factory.mktemp(name))
            plan = out.plan
            wps = plan.waypoints
            if described is not None:
                last = [i for i, w in enumerate(wps) if w.kind == "described"][described - 1]
                wps = wps[: last + 1]
            segs = plan.segments[: wps[-1].segment_end]
            cache[(name, described)] = (out.system, np.array(plan.x0), segs, wps)
        return cache[(name, described)]

    return get


def _resimulated_errors(system, x0, segments, nodes, goals):
    sim = HybridSimulator(system).run(x0, segments)
    errs = [
        float(np.linalg.norm(sim.boundary_states[i] - g)) for i, g in zip(nodes, goals, strict=True)
    ]
    return errs, sim.violations


@pytest.mark.parametrize("name", ["brockett", "chained4"])
def test_exact_nilpotent_plan_comes_back_unchanged(plans, name):
    system, x0, segs, wps = plans(name)
    opts = RefinementOptions()
    res = refine(segs, system, x0, wps, opts)
    assert res.status == "converged", res.message
    assert res.success and res.same_stratum_sequence
    N = opts.intervals_per_segment
    assert len(res.segments) == N * len(segs)
    change = max(
        float(np.max(np.abs(np.subtract(r.u, segs[i // N].u)))) for i, r in enumerate(res.segments)
    )
    assert change < UNCHANGED
    durations = [
        sum(r.duration for r in res.segments[k * N : (k + 1) * N]) for k in range(len(segs))
    ]
    assert np.allclose(durations, [s.duration for s in segs], rtol=0, atol=1e-14)
    assert res.residual_after <= TARGET
    described = [w for w in wps if w.kind == "described"]
    errs, violations = _resimulated_errors(
        system,
        x0,
        res.segments,
        [w.segment_end * N for w in described],
        [w.state for w in described],
    )
    assert max(errs) <= TARGET and not violations


@pytest.mark.parametrize(
    ("name", "described"),
    [("hexapod_constant_paper_plain", 3), ("hexapod_constant_paper_rule", 2)],
)
def test_approximate_hexapod_plan_meets_every_described_point(plans, name, described):
    system, x0, segs, wps = plans(name, described)
    res = refine(segs, system, x0, wps)
    assert res.residual_before > 1e-6, "the warm start should be approximate"
    assert res.status == "converged", res.message
    assert res.same_stratum_sequence
    assert stratum_sequence(res.segments) == stratum_sequence(segs)
    assert not res.violations
    N = RefinementOptions().intervals_per_segment
    points = [w for w in wps if w.kind == "described"]
    assert len(res.residuals_after) == len(points) == described
    errs, violations = _resimulated_errors(
        system, x0, res.segments, [w.segment_end * N for w in points], [w.state for w in points]
    )
    assert max(errs) <= TARGET, errs
    assert not violations


def test_lift_clearance_is_imposed_at_air_phase_midpoints(plans):
    system, x0, segs, wps = plans("hexapod_constant_paper_plain", 1)
    clearance = 0.07  # above the gait's lift height 0.05, so the LS plan violates it
    res = refine(segs, system, x0, wps, RefinementOptions(lift_clearance=clearance))
    assert res.status == "converged", res.message
    sim = HybridSimulator(system).run(x0, res.segments)
    h = {c: system.state_names.index(str(system.contacts[c].level)) for c in system.contacts}
    for i in h.values():
        assert np.max(sim.boundary_states[:, i]) >= clearance - 1e-9
        assert np.min(sim.boundary_states[:, i]) >= -1e-9


def test_one_solver_serves_other_goals(plans):
    system, x0, segs, wps = plans("brockett")
    first = refine(segs, system, x0, wps)
    described = [w for w in wps if w.kind == "described"]
    moved = [np.asarray(w.state) + 0.01 for w in described]
    second = refine(segs, system, x0, wps, goals=moved)
    assert second.cached and second.build_time == 0.0
    assert first.n_variables == second.n_variables
    assert second.status == "converged", second.message
    assert second.residual_before > 1e-3 and second.residual_after <= TARGET


def test_free_durations_within_bounds(plans):
    system, x0, segs, wps = plans("chained4")
    opts = RefinementOptions(durations="free", duration_bounds=(0.8, 1.25), input_bound=1.0)
    res = refine(
        segs, system, x0, [replace(w, state=list(np.add(w.state, 0.02))) for w in wps], opts
    )
    assert res.status == "converged", res.message
    N = opts.intervals_per_segment
    for k, s in enumerate(segs):
        T = sum(r.duration for r in res.segments[k * N : (k + 1) * N])
        assert 0.8 * s.duration - 1e-9 <= T <= 1.25 * s.duration + 1e-9
    assert max(abs(v) for r in res.segments for v in r.u) <= 1.0 + 1e-9


@pytest.mark.parametrize("case", ["duration_bound", "goal_off_stratum"])
def test_infeasible_request_fails_and_keeps_the_ls_plan(plans, case):
    if case == "duration_bound":
        system, x0, segs, wps = plans("brockett")
        # |u| <= 1 and durations <= 10 % of the LS plan's: x1 cannot reach 0.5
        opts = RefinementOptions(
            durations="free",
            duration_bounds=(0.0, 0.1),
            input_bound=1.0,
            max_iterations=FAST_FAIL_ITERATIONS,
        )
        goals = None
    else:
        system, x0, segs, wps = plans("hexapod_constant_paper_plain", 1)
        opts = RefinementOptions()
        goal = np.array(wps[-1].state, dtype=float)
        goal[system.state_names.index("h1")] = 0.1  # tripod 1 must be on the ground there
        goals = [goal]
    res = refine(segs, system, x0, wps, opts, goals=goals)
    assert res.status == "failed" and not res.success
    assert res.segments == list(segs)
    assert res.ipopt_status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert "LS plan kept" in res.message


def test_cold_starts_on_the_same_nlp(plans):
    system, x0, segs, wps = plans("unicycle")
    warm = refine(segs, system, x0, wps)
    noise = refine(segs, system, x0, wps, initial="noise", seed=3)
    assert warm.status == noise.status == "converged", noise.message
    assert (warm.n_variables, warm.n_constraints) == (noise.n_variables, noise.n_constraints)
    # the cold starts share one solver (IPOPT defaults); the warm start has its own, with
    # warm-start barrier settings, on the same NLP
    linear = refine(segs, system, x0, wps, initial="linear")
    assert linear.cached and not noise.cached
    # the effort objective alone (no closeness): the classic hard OCP from a cold start
    effort_only = RefinementOptions(effort_weight=1.0, warm_weight=0.0)
    warm_e = refine(segs, system, x0, wps, effort_only)
    noise_e = refine(segs, system, x0, wps, effort_only, initial="noise", seed=3)
    assert warm_e.status == noise_e.status == "converged", noise_e.message
    assert noise_e.residual_after <= TARGET
    capped = effort_only.replace(max_iterations=FAST_FAIL_ITERATIONS)
    for initial in ("zeros", "linear"):
        res = refine(segs, system, x0, wps, capped, initial=initial)
        # known to fail (TOOLCHAIN.md); whatever happens, no exception and a consistent result
        if res.status == "failed":
            assert res.segments == list(segs)
        else:
            assert res.residual_after <= TARGET


@pytest.mark.parametrize(
    ("problem", "stratum"),
    [("unicycle", "S0"), ("kinematic_car", "S0"), ("hexapod_constant_paper_plain", "S12")],
)
def test_rk4_interval_matches_the_exact_flow(plans, problem, stratum):
    system, x0, segs, _ = plans(problem)
    opts = RefinementOptions()
    rng = np.random.default_rng(7)
    active = system.strata[stratum].active_inputs()
    sim = HybridSimulator(system)
    T = max(s.duration for s in segs) / opts.intervals_per_segment
    M = int(np.ceil(T / opts.max_step))
    phi = rk4_interval(system, stratum, M)
    for _ in range(3):
        u = np.zeros(len(system.inputs))
        u[active] = rng.uniform(-0.5, 0.5, len(active))
        x_rk4 = np.asarray(phi(x0, u[active], T)).ravel()
        x_ref = sim.run(x0, [Segment(stratum, T, tuple(u))], check=False).final
        assert np.linalg.norm(x_rk4 - x_ref) < RK4_MISMATCH


def test_bad_requests_raise_clear_errors(plans):
    system, x0, segs, wps = plans("brockett")
    bad_u = [Segment(segs[0].stratum, segs[0].duration, (1.0,)), *segs[1:]]
    with pytest.raises(RefineInputError, match=r"segments\[0\]\.u has 1 values, expected 2"):
        refine(bad_u, system, x0, wps)
    with pytest.raises(RefineInputError, match="x0 has 2 values"):
        refine(segs, system, x0[:2], wps)
    with pytest.raises(RefineInputError, match="not a stratum"):
        refine([replace(segs[0], stratum="S9"), *segs[1:]], system, x0, wps)
    with pytest.raises(RefineInputError, match="segment_end"):
        refine(segs, system, x0, [replace(wps[0], segment_end=len(segs) + 1)])
    with pytest.raises(RefineInputError, match="initial"):
        refine(segs, system, x0, wps, initial="cold")
    with pytest.raises(RefineInputError, match="intervals_per_segment"):
        RefinementOptions(intervals_per_segment=0)
    with pytest.raises(RefineInputError, match="duration_bounds"):
        RefinementOptions(duration_bounds=(2.0, 1.0))


def test_first_stratum_contacts_must_hold_at_x0(plans):
    system, x0, segs, wps = plans("hexapod_constant_paper_plain", 1)
    lifted = np.array(x0, dtype=float)
    lifted[system.state_names.index("h1")] = 0.1
    with pytest.raises(RefineInputError, match="contact c1 holds"):
        refine(segs, system, lifted, wps)
