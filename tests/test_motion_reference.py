"""The minimum-time reference (dense Hermite-Simpson collocation) against the multiple shooting.

Two independent discretisations of one :class:`~stratopt.motion.problem.MotionProblem`: on the
same input mesh (``N`` piecewise-linear input intervals per phase) they solve the same
finite-dimensional problem with different integrators (RK4 substeps in the shooting, collocation
here) and must give the same minimum time; on a denser mesh the reference may only be shorter
(the coarse motion is a feasible dense one), by the discretisation's own convergence. The goals
are small seeded moves of the comparison configs (``configs/compare/<name>.yaml``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stratopt.compare.runner import comparison_constraints, sample_goals
from stratopt.config import load_run
from stratopt.motion import MotionOptions, motion_problem, solve_motion
from stratopt.motion.reference import STARTS, ReferenceOptions, solve_reference
from stratopt.motion.result import check_motion
from stratopt.pipeline import build_planner, build_system, problem_limits
from stratopt.plan import PlanWaypoint

from .conftest import CONFIGS

SAME_MESH_RTOL = 1e-6
"""Shooting and collocation on one input mesh: the same discrete optimum."""
DENSE_RTOL = 1e-3
"""The reference on two meshes, and against the shooting's dense mesh."""
RESIDUAL = 1e-9
RADIUS = 0.15
"""Half width of the seeded goals around the config's first waypoint."""

PATH_TOLERANCE = 1e-9
"""A path constraint's dense minimum (``g - lower``) may go this far below 0."""
DENSE_SAMPLES = 50
"""Samples per segment of the dense re-simulation the path constraints are measured on."""

# (config, seed, shooting N = collocation N on the same mesh, denser collocation N); the car's
# comparison config bounds its steering angle, |phi| <= 1.2 (without it the minimum time turns
# phi towards pi/2, where tan(phi) is unbounded, and the shooting fails)
CASES = [
    pytest.param("unicycle", 11, 64, 128, id="unicycle"),
    pytest.param("kinematic_car", 12, 64, 128, id="kinematic_car"),
    pytest.param("hexapod", 13, 16, 32, id="hexapod"),
]


def _problem(config: str, seed: int):
    run = load_run(CONFIGS / "compare" / f"{config}.yaml")
    update = {"seed": seed, "radius": RADIUS, "goals": 1}
    run = dataclasses.replace(run, compare=run.compare.model_copy(update=update))
    system, _ = build_system(run.problem)
    setup = build_planner(run, system)
    x0 = np.asarray(run.start, dtype=float)
    goal = sample_goals(run, system, setup.bottom)[0]
    res = setup.planner.solve(
        x0, goal, setup.executor, run.planner.tolerance, run.planner.max_iterations
    )
    plan = list(res.segments)
    waypoints = [PlanWaypoint(list(goal), None, "described", 0, len(plan))]
    constraints = comparison_constraints(run, system)
    return motion_problem(
        system,
        plan,
        x0,
        waypoints,
        problem_limits(run),
        path_constraints=constraints.path_constraints(system),
        input_bounds=constraints.input_limits(system.input_names) or None,
    )


@pytest.mark.parametrize(("config", "seed", "same", "dense"), CASES)
def test_reference_agrees_with_shooting(config, seed, same, dense):
    problem = _problem(config, seed)
    shooting = solve_motion(problem, MotionOptions(intervals=same, multistart=False))
    assert shooting.success, shooting.message
    # the same input mesh: two integrators, one optimum
    on_mesh = solve_reference(problem, ReferenceOptions(intervals=same), motion=shooting)
    assert on_mesh.success, on_mesh.message
    assert on_mesh.method == "collocation"
    assert on_mesh.segments_per_phase == shooting.segments_per_phase
    if problem.path_constraints:
        # the shooting holds them at its nodes, raised where violated in between; the
        # collocation at its nodes and midpoints, raised less: shorter, by little
        assert on_mesh.duration <= shooting.duration * (1 + SAME_MESH_RTOL)
        assert on_mesh.duration == pytest.approx(shooting.duration, rel=DENSE_RTOL)
    else:
        assert on_mesh.duration == pytest.approx(shooting.duration, rel=SAME_MESH_RTOL)
    # a denser mesh (warm started from the plan as well): shorter or equal, within 1e-3
    finer = solve_reference(problem, ReferenceOptions(intervals=dense), motion=shooting)
    assert finer.success, finer.message
    assert finer.duration <= shooting.duration * (1 + SAME_MESH_RTOL)
    assert finer.duration == pytest.approx(on_mesh.duration, rel=DENSE_RTOL)
    assert set(finer.info["starts"]) == set(STARTS)
    # warm started from the motion itself (its inputs exact on the finer mesh): never longer
    assert finer.info["motion_exact"]
    warm = finer.info["starts"]["motion_warm"]
    assert warm["duration"] <= shooting.duration * (1 + SAME_MESH_RTOL)
    # the reference is a motion of the model: exact end points, limits, rests, continuity
    for res in (on_mesh, finer):
        check = res.check
        assert check is not None and not check.violations
        assert check.residual <= RESIDUAL
        assert check.velocity_utilisation <= 1 + 1e-6
        assert check.acceleration_utilisation <= 1 + 1e-6
        first, last = res.segments[0], res.segments[-1]
        assert np.all(np.asarray(first.u) == 0) and np.all(np.asarray(last.final_inputs) == 0)
        # the user's constraints (the car's |phi| <= 1.2), on a denser re-simulation
        dense_check = check_motion(
            problem, res.segments, res.segments_per_phase, samples_per_segment=DENSE_SAMPLES
        )
        assert not dense_check.violations
        assert set(dense_check.path_minimum) == {c.name for c in problem.path_constraints}
        assert all(v >= -PATH_TOLERANCE for v in dense_check.path_minimum.values())
    if config == "kinematic_car":
        assert set(check.path_minimum) == {"phi <= 1.2", "phi >= -1.2"}
