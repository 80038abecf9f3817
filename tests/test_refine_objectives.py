"""Named refinement objectives (effort, time, smooth), held times, compaction, the refine: switch.

Small seeded unicycle cases (seconds). Every claim about a plan is checked by the independent
re-simulation (SciPy DOP853), not by the NLP.
"""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.compare.runner import sample_on_mesh
from stratopt.config import load_run
from stratopt.config.schema import RefineOptions
from stratopt.errors import StratoptError
from stratopt.pipeline import build_planner, build_system, solve_run
from stratopt.plan import PlanWaypoint, Segment
from stratopt.refine import RefineInputError, RefinementOptions, effort, refine, stratum_sequence
from stratopt.refine.refine import coarse_plan, compact, rest_to_rest_time
from stratopt.simulate import HybridSimulator
from stratopt.timing import Limits, retime
from tests.conftest import CONFIGS

TARGET = 1e-9
LIMITS = {"velocity": {"v": 0.5, "w": 1.0}, "acceleration": {"v": 1.0, "w": 2.0}}


@pytest.fixture(scope="module")
def unicycle():
    """The unicycle, a sideways goal and its iterated LS plan (exact to 1e-9)."""
    run = load_run(CONFIGS / "compare" / "unicycle.yaml")
    system, _ = build_system(run.problem)
    setup = build_planner(run, system)
    x0, goal = np.zeros(3), np.array([0.1, 0.4, 0.2])
    res = setup.planner.solve(x0, goal, setup.executor, 1e-9, 20)
    wps = [PlanWaypoint(list(goal), None, "described", 0, len(res.segments))]
    return system, x0, goal, list(res.segments), wps


def _end_error(system, x0, segments, end, goal):
    sim = HybridSimulator(system).run(x0, segments)
    return float(np.linalg.norm(sim.boundary_states[end] - goal)), sim.violations


def test_effort_at_the_ls_time_is_exact_and_cheaper(unicycle):
    system, x0, goal, segs, wps = unicycle
    res = refine(segs, system, x0, wps, RefinementOptions(objective="effort"))
    assert res.success, res.message
    err, violations = _end_error(system, x0, res.segments, res.segment_ends[0], goal)
    assert err <= TARGET and not violations
    total = sum(s.duration for s in segs)
    assert abs(res.total_time - total) <= 1e-9 * total
    # an LS plan runs unit inputs on one generator at a time: far from the effort optimum
    assert effort(res.segments) < 0.6 * effort(segs)
    closeness = refine(segs, system, x0, wps, RefinementOptions())
    assert effort(res.segments) < effort(closeness.segments)


def test_free_durations_hold_the_total_time_and_compaction_stays_exact(unicycle):
    system, x0, goal, segs, wps = unicycle
    fixed = refine(segs, system, x0, wps, RefinementOptions(objective="effort"))
    opts = RefinementOptions(
        objective="effort", durations="free", duration_bounds=(0.0, 10.0), max_iterations=3000
    )
    res = refine(segs, system, x0, wps, opts)
    assert res.success, res.message
    total = sum(s.duration for s in segs)
    assert abs(res.total_time - total) <= 1e-7 * total  # held, not stretched to hi * T
    assert effort(res.segments) <= effort(fixed.segments) * (1 + 1e-6)
    err, violations = _end_error(system, x0, res.segments, res.segment_ends[0], goal)
    assert err <= TARGET and not violations
    assert res.segment_ends[0] == len(res.segments)


def test_time_objective_shortens_the_toppra_time(unicycle):
    system, x0, goal, segs, wps = unicycle
    opts = RefinementOptions(objective="time", intervals_per_segment=1, limits=LIMITS)
    res = refine(segs, system, x0, wps, opts)
    assert res.success, res.message
    err, _ = _end_error(system, x0, res.segments, res.segment_ends[0], goal)
    assert err <= TARGET
    limits = Limits.from_mapping(LIMITS)
    before = retime(segs, system, limits, "time_optimal", x0=x0).total_duration
    after = retime(res.segments, system, limits, "time_optimal", x0=x0).total_duration
    # the closed form the NLP minimises is TOPPRA's rest-to-rest time
    assert res.minimum_time_before == pytest.approx(before, rel=1e-3)
    assert res.minimum_time == pytest.approx(after, rel=1e-3)
    assert after < 0.9 * before


def test_time_objective_needs_limits():
    with pytest.raises(RefineInputError, match="limits"):
        RefinementOptions(objective="time")


def test_rest_to_rest_time_closed_form():
    opts = RefinementOptions(objective="time", limits=LIMITS)
    # v-line of length 1: trapezoid (vmax 0.5, amax 1): 1 / 0.5 + 0.5 / 1 = 2.5
    assert rest_to_rest_time([Segment("S", 1.0, (1.0, 0.0))], ("v", "w"), opts) == 2.5
    # w-line of length 0.2: triangle 2 sqrt(0.2 / 2)
    got = rest_to_rest_time([Segment("S", 0.2, (0.0, 1.0))], ("v", "w"), opts)
    assert got == pytest.approx(2 * np.sqrt(0.1))


def test_one_closed_form_for_the_rest_to_rest_time():
    """timing.minimum_time, refine.rest_to_rest_time and the time NLP's guess agree."""
    from stratopt.timing import minimum_time
    from stratopt.timing.profiles import rest_to_rest_terms

    opts = RefinementOptions(objective="time", limits=LIMITS)
    rng = np.random.default_rng(3)
    for _ in range(50):
        length, vmax, amax = rng.uniform(0.01, 3.0, 3)
        # the two shapes written out: trapezoid when length > vmax^2 / amax, else the triangle
        expected = (
            length / vmax + vmax / amax if length > vmax**2 / amax else 2.0 * np.sqrt(length / amax)
        )
        assert minimum_time(length, vmax, amax) == pytest.approx(expected, rel=1e-13)
        s, q = rest_to_rest_terms(length / vmax, length / amax)
        assert float(s + q) == pytest.approx(expected, rel=1e-13)
        # s minimises s + a / s over s >= b
        b, a = length / vmax, length / amax
        grid = np.linspace(b, b + 10.0, 20001)
        assert float(s + q) <= float(np.min(grid + a / grid)) + 1e-12
        # the refinement's per-segment time: a v-line of this length
        seg = Segment("S", length, (1.0, 0.0))
        lv = LIMITS["velocity"]["v"], LIMITS["acceleration"]["v"]
        got = rest_to_rest_time([seg], ("v", "w"), opts)
        assert got == pytest.approx(minimum_time(length, *lv), rel=1e-13)
    assert minimum_time(1.0, float("inf"), 2.0) == pytest.approx(2.0 * np.sqrt(0.5))
    assert minimum_time(1.0, 0.5, float("inf")) == pytest.approx(2.0)
    assert tuple(map(float, rest_to_rest_terms(0.0, 0.0))) == (0.0, 0.0)


def test_refinement_limits_are_timing_limits():
    opts = RefinementOptions(objective="time", limits=LIMITS)
    assert isinstance(opts.limits, Limits)
    assert opts.time_limits() == (True, LIMITS["velocity"], LIMITS["acceleration"])
    same = RefinementOptions(objective="time", limits=Limits.from_mapping(LIMITS))
    assert same.structural_key() == opts.structural_key()
    with pytest.raises(RefineInputError, match="positive"):
        RefinementOptions(limits={"velocity": {"v": -1.0}})
    with pytest.raises(RefineInputError, match="state rates"):
        RefinementOptions(limits={"state_velocity": {"x": 1.0}})
    with pytest.raises(RefineInputError, match="limits"):
        RefinementOptions(limits=[1.0])


def test_smooth_objective_has_smaller_input_changes(unicycle):
    system, x0, goal, segs, wps = unicycle

    def changes(segments):
        u = np.array([s.u for s in segments])
        return float(np.sum(np.diff(u, axis=0) ** 2))

    eff = refine(segs, system, x0, wps, RefinementOptions(objective="effort", compact=False))
    smo = refine(segs, system, x0, wps, RefinementOptions(objective="smooth", smooth_weight=10.0))
    assert eff.success and smo.success, (eff.message, smo.message)
    assert changes(smo.segments) < changes(eff.segments)
    assert _end_error(system, x0, smo.segments, smo.segment_ends[0], goal)[0] <= TARGET


def test_compact_drops_zero_length_and_merges_equal_directions_but_not_across_cuts():
    a, b = (1.0, 0.0), (0.0, 1.0)
    plan = [
        Segment("S1", 1.0, a),
        Segment("S1", 0.0, b),  # zero length: dropped
        Segment("S1", 2.0, (2.0, 0.0)),  # same direction as a: merged (duration 2 * 2)
        Segment("S1", 1.0, b),  # waypoint after this one
        Segment("S1", 1.0, b),  # same direction, but across the cut
        Segment("S2", 1.0, b),  # other stratum
    ]
    out, mapping = compact(plan, cuts=[4])
    assert [(s.stratum, s.duration, s.u) for s in out] == [
        ("S1", 5.0, a),
        ("S1", 1.0, b),
        ("S1", 1.0, b),
        ("S2", 1.0, b),
    ]
    assert mapping == [0, 1, 1, 1, 2, 3, 4]
    assert stratum_sequence(out) == stratum_sequence(plan)


def test_sample_on_mesh_keeps_visits_and_time():
    plan = [
        Segment("S1", 1.0, (1.0, 0.0)),
        Segment("S1", 3.0, (0.0, 1.0)),
        Segment("S2", 0.5, (1.0, 1.0)),
        Segment("S1", 0.0, (1.0, 0.0)),
    ]
    mesh = sample_on_mesh(plan, intervals=45, min_per_visit=2)
    assert stratum_sequence(mesh) == stratum_sequence(plan)
    assert sum(s.duration for s in mesh) == pytest.approx(4.5)
    first = list(mesh[:40])
    assert len(first) == 40 and first[0].u == (1.0, 0.0) and first[-1].u == (0.0, 1.0)


def test_a_refine_section_that_sets_anything_enables_refinement():
    assert RefineOptions.model_validate({"intervals_per_segment": 8}).enabled
    assert RefineOptions.model_validate({"objective": "effort"}).objective == "effort"
    assert not RefineOptions.model_validate({}).enabled
    assert not RefineOptions.model_validate({"enabled": False}).enabled


def test_a_refine_section_without_enabled_refines_the_solve(tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(
        f"name: r\nproblem: {CONFIGS.parent / 'problems' / 'unicycle.yaml'}\n"
        "start: {x: 0, y: 0, th: 0}\nwaypoints:\n  - {x: 0, y: 0.3, th: 0}\n"
        "planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20}\n"
        "refine: {objective: effort}\n"
    )
    out = solve_run(load_run(cfg), tmp_path / "out")
    assert out.refinement is not None and out.refinement.success
    assert "refined" in out.plan.message
    assert out.plan.info["refine"]["objective_name"] == "effort"
    # the waypoint's segment_end points at the end of the refined plan
    assert out.plan.waypoints[-1].segment_end == len(out.plan.segments)


def test_coarse_plan_keeps_switches_and_waypoints_and_the_net_inputs():
    plan = [Segment("S1", 1.0, (1.0, 0.0)), Segment("S1", 1.0, (-1.0, 2.0))] * 4
    plan += [Segment("S2", 2.0, (0.0, 1.0))]
    out, cuts = coarse_plan(plan, ends=[4, len(plan)], intervals=2)
    assert cuts[0] == 0 and cuts[-1] == len(plan) and 4 in cuts and 8 in cuts
    assert stratum_sequence(out) == ["S1", "S2"]
    assert sum(s.duration for s in out) == pytest.approx(10.0)
    # each piece runs the average input of the segments it replaces
    for piece, (a, b) in zip(out, zip(cuts[:-1], cuts[1:], strict=True), strict=True):
        w = sum(np.asarray(s.u) * s.duration for s in plan[a:b])
        np.testing.assert_allclose(np.asarray(piece.u) * piece.duration, w)


@pytest.mark.parametrize("objective", ["effort", "time"])
def test_coarse_mesh_gives_a_short_exact_plan(unicycle, objective):
    system, x0, goal, segs, wps = unicycle
    opts = RefinementOptions(
        objective=objective, coarse_mesh=6, intervals_per_segment=2, limits=LIMITS
    )
    res = refine(segs, system, x0, wps, opts)
    assert res.success, res.message
    assert len(res.segments) <= 12 < len(segs)
    err, violations = _end_error(system, x0, res.segments, res.segment_ends[0], goal)
    assert err <= TARGET and not violations


def test_python_api_passes_the_objective_through():
    import stratopt

    run = load_run(CONFIGS / "compare" / "unicycle.yaml")
    plan = stratopt.Planner(run, refine={"enabled": False}).plan([0.1, 0.4, 0.2])
    refined = plan.refine(objective="effort")
    assert refined.status == "converged", refined.plan.message
    assert refined.outcome.refinement.objective_name == "effort"
    assert effort(refined.plan.segments) < 0.6 * effort(plan.plan.segments)
    assert refined.plan.info["refine"]["objective_name"] == "effort"
    assert refined.simulate().ok


def test_effort_with_free_durations_keeps_prescribed_times(tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(
        f"name: r\nproblem: {CONFIGS.parent / 'problems' / 'unicycle.yaml'}\n"
        "start: {x: 0, y: 0, th: 0}\nwaypoints:\n"
        "  - {x: 0.2, y: 0.2, th: 0, t: 6}\n  - {x: 0.2, y: 0.5, th: 0.3, t: 14}\n"
        "planner: {order: 2, tolerance: 1.0e-9, max_iterations: 20}\n"
        "timing: {mode: prescribed, allow_violations: true}\n"
        "refine: {objective: effort, durations: free, duration_bounds: [0.0, 10.0]}\n"
    )
    out = solve_run(load_run(cfg), tmp_path / "out")
    assert out.refinement.success, out.refinement.message
    ends = np.concatenate([[0.0], np.cumsum([s.duration for s in out.plan.segments])])
    for w in out.plan.waypoints:
        if w.kind == "described":
            assert ends[w.segment_end] == pytest.approx(w.t, rel=1e-7)
    assert max(out.plan.errors) <= TARGET
    time_cfg = cfg.read_text().replace(
        "refine: {objective: effort, durations: free, duration_bounds: [0.0, 10.0]}",
        "refine: {objective: time}",
    )
    cfg.write_text(time_cfg)
    with pytest.raises(StratoptError, match="prescribed times"):
        solve_run(load_run(cfg), tmp_path / "out2")
