"""The minimum-time motion on goals the demos do not use, and the executed motion as the export.

Every motion is checked against independent facts: the end points by an integration with another
integrator (SciPy's RK45 through ``solve_ivp``, not the DOP853 stepping of the re-simulation) of
the ramp inputs, the limits on the ramps' end values and slopes, the continuity of the inputs and
the rests at the ends, and that it is faster than TOPPRA's rest-to-rest retiming of the same plan.
"""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

import stratopt
from stratopt.timing import Limits, retime

from .conftest import CONFIGS, PROBLEMS

EXACT = 1e-9
"""End-point error of a motion (the re-simulation's)."""
INDEPENDENT = 1e-7
"""Agreement of an RK45 integration (rtol 1e-11) with the motion's end points."""
LIMIT_SLACK = 1e-6
FINITE_DIFFERENCE_RTOL = 1e-3

CASES = {
    # problem, start, goal centre, spread (sideways moves), seeds
    "unicycle": ([0.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.3, 0.3, 0.3]),
    "kinematic_car": ([0.0, 0.0, 0.0, 0.0], [0.4, 0.2, 0.0, 0.1], [0.2, 0.2, 0.0, 0.2]),
    "hexapod": (
        [0.0] * 7,
        [0.2, 0.15, 0.05, 0.0, 0.0, 0.0, 0.0],
        [0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.0],
    ),
}
SEEDS = {"unicycle": (11, 12, 13), "kinematic_car": (21, 22), "hexapod": (31,)}


def _goal(name: str, seed: int) -> list[float]:
    _, centre, spread = CASES[name]
    rng = np.random.default_rng(seed)
    return list(np.asarray(centre) + np.asarray(spread) * rng.uniform(-1.0, 1.0, len(centre)))


STEERING_BOUND = 1.2
"""``|phi| <= 1.2`` for the car (its heading rate ``tan(phi) u1 / l`` is unbounded at pi/2)."""


def _planner(name: str) -> stratopt.Planner:
    problem = stratopt.load_problem(PROBLEMS / f"{name}.yaml")
    extra: dict = {}
    if name == "hexapod":
        extra["gait"] = {"lift_height": 0.05, "lift_duration": 0.1, "avoid_strata": ["S0"]}
    if name == "kinematic_car":
        extra["constraints"] = {"state_bounds": {"phi": [-STEERING_BOUND, STEERING_BOUND]}}
    return stratopt.Planner(
        problem,
        start=CASES[name][0],
        planner={"order": 2 if name == "hexapod" else 3, "tolerance": 1e-9},
        **extra,
    )


def _rk45_end(system, x0, segments) -> np.ndarray:
    """The state after ``segments`` by SciPy's RK45 (independent of the re-simulation)."""
    from scipy.integrate import solve_ivp

    rhs = system.dynamics_numpy
    x = np.asarray(x0, dtype=float)
    for seg in segments:
        if seg.duration <= 0:
            continue
        f = rhs[seg.stratum]

        def g(tau, y, f=f, seg=seg):
            return np.asarray(f(*y, *seg.inputs_at(tau)), dtype=float).ravel()

        x = solve_ivp(g, (0.0, seg.duration), x, rtol=1e-11, atol=1e-12).y[:, -1]
    return x


@pytest.mark.parametrize(("name", "seed"), [(n, s) for n, seeds in SEEDS.items() for s in seeds])
def test_the_motion_is_exact_continuous_within_limits_and_beats_toppra(name, seed):
    planner = _planner(name)
    plan = planner.plan(_goal(name, seed))
    assert plan.status == "converged", plan.message
    timed = plan.retime()  # the default: the minimum-time motion
    motion = timed.motion
    assert motion is not None and motion.success, motion.message
    segments = timed.segments
    assert all(s.is_ramp for s in segments)
    # exact at the goal, by the re-simulation and by an independent integrator
    goal = np.array(timed.plan.waypoints[-1].state)
    assert np.linalg.norm(timed.boundary_states[-1] - goal) <= EXACT
    independent = _rk45_end(planner.system, timed.x0, segments)
    assert np.linalg.norm(independent - goal) <= INDEPENDENT
    # continuous inputs, at rest at both ends
    assert segments[0].u == tuple(0.0 for _ in segments[0].u)
    assert segments[-1].final_inputs == tuple(0.0 for _ in segments[0].u)
    for a, b in zip(segments, segments[1:], strict=False):
        assert a.final_inputs == b.u
    # the limits on every ramp (|u| is largest at a ramp's ends, u' constant on it)
    data = yaml.safe_load((PROBLEMS / f"{name}.yaml").read_text())["limits"]
    limits = Limits.from_mapping(data)
    for j, u in enumerate(planner.input_names):
        vmax = limits.velocity.get(u, np.inf)
        amax = limits.acceleration.get(u, np.inf)
        ends = max(max(abs(s.u[j]), abs(s.final_inputs[j])) for s in segments)
        slope = max(abs(s.input_rate[j]) for s in segments)
        assert ends <= vmax * (1 + LIMIT_SLACK) and slope <= amax * (1 + LIMIT_SLACK)
    if name == "kinematic_car":  # the steering bound held densely
        assert timed.constraints is not None and not timed.constraints.violated
        phi = timed.sample(200.0).states[:, 2]
        assert np.max(np.abs(phi)) <= STEERING_BOUND + 1e-9
    # faster than the rest-to-rest TOPPRA retiming of the same plan
    toppra = retime(plan.segments, planner.system, limits, "time_optimal")
    assert timed.duration < toppra.total_duration
    assert timed.duration == pytest.approx(motion.duration, rel=1e-12)


def test_sampled_derivatives_are_those_of_the_states():
    """The samples' state rates and accelerations agree with finite differences of the states
    (central differences at 1 kHz inside the ramps)."""
    planner = _planner("hexapod")
    timed = planner.plan(_goal("hexapod", 32)).retime()
    assert timed.motion.success, timed.motion.message
    samples = timed.sample(1000.0)
    t, x = samples.t, samples.states
    dt = np.diff(t)
    inside = np.flatnonzero(
        (samples.segment[:-2] == samples.segment[2:]) & (np.abs(dt[:-1] - 1e-3) < 1e-12)
    )
    central = (x[2:] - x[:-2]) / (t[2:] - t[:-2])[:, None]
    second = (x[2:] - 2 * x[1:-1] + x[:-2]) / (1e-3**2)
    rate, accel = samples.state_rates[1:-1], samples.state_accelerations[1:-1]
    scale_v = np.max(np.abs(rate)) + 1e-12
    scale_a = np.max(np.abs(accel)) + 1e-12
    assert np.max(np.abs(central[inside] - rate[inside])) <= FINITE_DIFFERENCE_RTOL * scale_v
    assert np.max(np.abs(second[inside] - accel[inside])) <= 10 * FINITE_DIFFERENCE_RTOL * scale_a


def test_solve_rate_samples_the_timed_motion_and_exports_it(tmp_path):
    """``solve configs/unicycle_timed.yaml --rate 100``: the samples end at the motion's duration,
    every 0.01 s, their finite differences stay within the limits, and the ROS-shaped export
    validates against its schema."""
    jsonschema = pytest.importorskip("jsonschema")
    from stratopt.report.joint_trajectory import joint_trajectory_schema

    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "stratopt", "solve", str(CONFIGS / "unicycle_timed.yaml")]
    cmd += ["-o", str(out), "--rate", "100", "--export", "ros", "--export", "npz", "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    record = json.loads(done.stdout)["summary"]["runs"][0]
    rows = list(csv.DictReader(io.StringIO((out / "sampled_trajectory.csv").read_text())))
    t = np.array([float(r["t"]) for r in rows])
    plan = json.loads((out / "plan.json").read_text())
    assert t[-1] == pytest.approx(plan["duration"], rel=1e-12)
    assert t[-1] == pytest.approx(record["duration"], rel=1e-12)
    assert t[-1] < 10.0  # the minimum-time motion (4.4 s), not a rest-to-rest retiming (41 s)
    np.testing.assert_allclose(np.diff(t)[:-1], 0.01, rtol=0, atol=1e-12)
    assert 0 < t[-1] - t[-2] <= 0.01
    x, y, th = (np.array([float(r[k]) for r in rows]) for k in ("x", "y", "th"))
    limits = yaml.safe_load((PROBLEMS / "unicycle.yaml").read_text())["limits"]
    h = np.diff(t)
    speed = np.hypot(np.diff(x), np.diff(y)) / h
    turn = np.diff(th) / h
    slack = 1 + FINITE_DIFFERENCE_RTOL
    assert np.max(speed) <= limits["velocity"]["v"] * slack
    assert np.max(np.abs(turn)) <= limits["velocity"]["w"] * slack
    uniform = np.abs(h[1:] - 0.01) < 1e-12
    turn_rate = np.diff(turn)[uniform[: turn.size - 1]] / 0.01
    assert np.max(np.abs(turn_rate)) <= limits["acceleration"]["w"] * slack
    ros = yaml.safe_load((out / "joint_trajectory.yaml").read_text())
    jsonschema.validate(ros, joint_trajectory_schema())
    assert ros["joint_names"] == ["x", "y", "th"] and len(ros["points"]) == t.size
    last = ros["points"][-1]["time_from_start"]
    assert last["sec"] + last["nanosec"] * 1e-9 == pytest.approx(t[-1], abs=1e-9)
    with np.load(out / "sampled_trajectory.npz", allow_pickle=False) as archive:
        np.testing.assert_array_equal(archive["t"], t)
        assert archive["state_accelerations"].shape == (t.size, 3)


def test_an_export_without_a_rate_is_refused(tmp_path):
    cmd = [sys.executable, "-m", "stratopt", "solve", str(CONFIGS / "unicycle_timed.yaml")]
    done = subprocess.run(
        [*cmd, "-o", str(tmp_path / "o"), "--export", "ros"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode != 0 and "--export needs --rate" in done.stdout + done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "o").exists()


def test_a_timed_motion_is_not_retimed_or_refined_as_a_plan():
    """TOPPRA and the refinement take constant-input segments; a motion's ramps are refused."""
    from stratopt.refine import refine
    from stratopt.refine.options import RefineInputError
    from stratopt.timing import TimingError

    planner = _planner("unicycle")
    timed = planner.plan(_goal("unicycle", 14)).retime()
    assert timed.motion.success
    with pytest.raises(TimingError, match="already a timed motion"):
        retime(timed.segments, planner.system, Limits({"v": 0.5, "w": 1.0}), "time_optimal")
    with pytest.raises(RefineInputError, match="is a ramp"):
        refine(timed.segments, planner.system, timed.x0, timed.plan.waypoints)


def test_the_time_objective_is_the_minimum_time_motion_on_the_hexapod():
    """``refine: {objective: time}`` at the default options converges on the hexapod: it is the
    minimum-time motion (its ramps the plan), not the rest-to-rest refinement that ended in
    Maximum_Iterations_Exceeded at intervals_per_segment 2."""
    problem = stratopt.load_problem(PROBLEMS / "hexapod.yaml")
    planner = stratopt.Planner(
        problem,
        start=CASES["hexapod"][0],
        planner={"order": 2, "tolerance": 1e-9},
        gait={"lift_height": 0.05, "lift_duration": 0.1, "avoid_strata": ["S0"]},
        refine={"objective": "time"},
    )
    plan = planner.plan(_goal("hexapod", 33))
    assert plan.status == "converged", plan.message
    assert plan.motion is not None and plan.motion.success and plan.timing is None
    assert all(s.is_ramp for s in plan.segments) and plan.max_error <= EXACT
    assert "refine" not in plan.plan.info  # the motion is the time objective's solution
