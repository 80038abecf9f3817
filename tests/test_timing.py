"""Timing layer: retiming under limits (TOPPRA and the closed form), durations, prescribed checks."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from stratopt.config import load_problem, load_run
from stratopt.pipeline import build_system, solve_run
from stratopt.simulate import HybridSimulator, Segment
from stratopt.timing import (
    ClosedFormBackend,
    InfeasibleDurationError,
    Limits,
    LimitsError,
    LineProblem,
    PathBound,
    TimingError,
    ToppraBackend,
    UnboundedSegmentError,
    compare_uniform_scaling,
    minimum_time,
    retime,
    time_optimal_profile,
)

ROOT = Path(__file__).resolve().parents[1]
DENSE_SAMPLES = 25
LIMIT_TOL = 1e-6
PATH_TOL = 1e-9
TOPPRA_REL = 1e-3

LIMITS = {
    "hexapod": Limits(
        velocity={"u1": 1.0, "u2": 1.0, "u3": 0.5, "u4": 0.5},
        acceleration={"u1": 4.0, "u2": 4.0, "u3": 2.0, "u4": 2.0},
    ),
    "unicycle": Limits(velocity={"v": 0.5, "w": 1.0}, acceleration={"v": 1.0, "w": 2.0}),
}
CONFIGS = {"hexapod": "configs/hexapod_constant.yaml", "unicycle": "configs/unicycle.yaml"}
BACKENDS = {"closed_form": ClosedFormBackend, "toppra": ToppraBackend}


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    """Solved plans of the two problems: (system, x0, segments)."""
    out = {}
    for name, cfg in CONFIGS.items():
        res = solve_run(load_run(ROOT / cfg), tmp_path_factory.mktemp(name))
        out[name] = (res.system, np.array(res.plan.x0), list(res.plan.segments))
    return out


@pytest.fixture(scope="module")
def retimed(plans):
    """Time-optimal retimings per (problem, backend), computed once."""
    cache = {}

    def get(problem: str, backend: str):
        key = (problem, backend)
        if key not in cache:
            system, x0, segs = plans[problem]
            cache[key] = retime(segs, system, LIMITS[problem], backend=BACKENDS[backend](), x0=x0)
        return cache[key]

    return get


def _line(length: float, vmax: float, amax: float) -> LineProblem:
    bounds = []
    if math.isfinite(vmax):
        bounds.append(PathBound("velocity", "u1", 1.0, vmax))
    if math.isfinite(amax):
        bounds.append(PathBound("acceleration", "u1", 1.0, amax))
    seg = Segment("S0", 1.0, (length, 0.0))
    return LineProblem(0, seg, length, np.array([1.0, 0.0]), tuple(bounds))


# ---------------------------------------------------------------- closed form and TOPPRA
@pytest.mark.parametrize(
    ("length", "vmax", "amax", "shape"),
    [
        (1.0, 1.0, 4.0, "trapezoid"),
        (0.1, 1.0, 4.0, "triangle"),
        (0.25, 1.0, 4.0, "triangle"),  # exactly at the triangle/trapezoid boundary L = V^2 / A
        (3.0, 0.5, 10.0, "trapezoid"),
        (1e-9, 1.0, 4.0, "triangle"),  # tiny path: TOPPRA's small path velocities
        (2.0, math.inf, 3.0, "triangle"),
        (50.0, 2.0, 0.5, "trapezoid"),
    ],
)
def test_closed_form_matches_toppra(length, vmax, amax, shape):
    t_star = minimum_time(length, vmax, amax)
    expected = 2 * math.sqrt(length / amax) if shape == "triangle" else length / vmax + vmax / amax
    assert t_star == pytest.approx(expected, rel=1e-14)
    prof = time_optimal_profile(length, vmax, amax)
    assert prof.duration == pytest.approx(t_star, rel=1e-14)
    assert prof.length == pytest.approx(length, rel=1e-13)
    res = ToppraBackend(cache=False).time_optimal(_line(length, vmax, amax))
    assert res.backend == "toppra", res.backend
    assert res.profile.duration >= t_star * (1 - 1e-12)
    assert res.profile.duration == pytest.approx(t_star, rel=TOPPRA_REL)
    assert res.profile.length == pytest.approx(length, rel=1e-9)
    assert res.profile.peak_speed <= vmax * (1 + 1e-12)
    assert res.profile.peak_accel <= amax * (1 + 1e-12)


@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_toppra_per_segment_minimum_time(retimed, problem):
    closed = retimed(problem, "closed_form")
    top = retimed(problem, "toppra")
    for rc, rt in zip(closed.rows, top.rows, strict=True):
        if rc.length == 0:
            assert rt.duration == 0
            continue
        assert rc.duration == pytest.approx(rc.minimum_duration, rel=1e-14)
        assert rt.duration >= rc.duration * (1 - 1e-12), rt.index
        assert rt.duration == pytest.approx(rc.duration, rel=TOPPRA_REL), rt.index
    assert not top.fallbacks
    assert all(b == "toppra" for b, r in zip(top.backend_used, top.rows, strict=True) if r.length)


def test_toppra_failure_falls_back_and_is_named(plans):
    class Broken(ToppraBackend):
        def _toppra_speeds(self, problem):
            raise RuntimeError("no controllable set")

    system, x0, segs = plans["unicycle"]
    res = retime(segs[:4], system, LIMITS["unicycle"], backend=Broken(), x0=x0)
    assert res.success
    assert res.fallbacks == [0, 1, 2, 3]
    assert all("closed_form (fallback: TOPPRA raised RuntimeError" in b for b in res.backend_used)
    assert "fell back to the closed form" in res.message


# ---------------------------------------------------------------- limits and path
@pytest.mark.parametrize("backend", ["closed_form", "toppra"])
@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_limits_hold_at_dense_samples(retimed, problem, backend):
    res = retimed(problem, backend)
    assert res.success, res.message
    traj = res.sample(n_per_segment=DENSE_SAMPLES, states=False)
    violations = traj.max_relative_violation(LIMITS[problem])
    assert max(violations.values()) <= LIMIT_TOL, violations
    # time-optimal: the acceleration limits are reached (otherwise the profile is too slow)
    util = traj.utilisation(LIMITS[problem])
    reached = [v for k, v in util.items() if k.startswith("acceleration")]
    assert max(reached) >= 1 - LIMIT_TOL, util


@pytest.mark.parametrize("backend", ["closed_form", "toppra"])
def test_hexapod_path_unchanged(plans, retimed, backend):
    system, x0, segs = plans["hexapod"]
    res = retimed("hexapod", backend)
    traj = res.sample(n_per_segment=3)
    original = HybridSimulator(system).run(x0, segs)
    assert original.ok
    err = np.max(np.abs(traj.boundary_states - original.boundary_states))
    assert err <= PATH_TOL, err
    assert traj.t[-1] == pytest.approx(res.total_duration, rel=1e-12)
    # u is continuous and at rest at every segment boundary
    ends = np.isin(traj.t, res.boundary_times)
    assert np.max(np.abs(traj.u[ends])) <= 1e-9


def test_state_rate_limits(plans):
    system, x0, segs = plans["hexapod"]
    limits = Limits(
        velocity={"u3": 0.5, "u4": 0.5},
        acceleration={"u1": 4.0, "u2": 4.0, "u3": 2.0, "u4": 2.0},
        state_velocity={"phi1": 0.5, "phi2": 0.5, "x": 0.3},
        state_acceleration={"phi1": 3.0},
    )
    res = retime(segs, system, limits, backend=ClosedFormBackend(), x0=x0)
    traj = res.sample(n_per_segment=DENSE_SAMPLES)
    violations = traj.max_relative_violation(limits)
    assert max(violations.values()) <= LIMIT_TOL, violations
    assert traj.utilisation(limits)["state_velocity phi1"] >= 1 - LIMIT_TOL
    assert traj.utilisation(limits)["state_acceleration phi1"] >= 1 - LIMIT_TOL
    with pytest.raises(LimitsError, match=r"state_acceleration\.x: on segment 0 \(S12\)"):
        retime(segs, system, Limits(state_acceleration={"x": 1.0}), x0=x0)
    with pytest.raises(LimitsError, match="pass the start state x0"):
        retime(segs, system, Limits(state_velocity={"x": 1.0}))


# ---------------------------------------------------------------- durations
@pytest.mark.parametrize("factor", [1.0, 1.0 + 1e-9, 1.5, 4.0])
@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_desired_duration_is_met_exactly(plans, retimed, problem, factor):
    system, x0, segs = plans[problem]
    t_min = retimed(problem, "closed_form").total_duration
    wanted = factor * t_min
    res = retime(
        segs,
        system,
        LIMITS[problem],
        "duration",
        duration=wanted,
        backend=ClosedFormBackend(),
        x0=x0,
    )
    assert res.success
    assert res.total_duration == pytest.approx(wanted, rel=1e-12)
    assert res.minimum_duration == pytest.approx(t_min, rel=1e-12)
    traj = res.sample(n_per_segment=5, states=False)
    assert max(traj.max_relative_violation(LIMITS[problem]).values()) <= LIMIT_TOL


@pytest.mark.parametrize("fraction", [0.99, 0.5, 1e-3])
@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_infeasible_duration_states_the_minimum(plans, retimed, problem, fraction):
    system, x0, segs = plans[problem]
    t_min = retimed(problem, "closed_form").total_duration
    with pytest.raises(InfeasibleDurationError) as info:
        retime(
            segs,
            system,
            LIMITS[problem],
            "duration",
            duration=fraction * t_min,
            backend=ClosedFormBackend(),
            x0=x0,
        )
    err = info.value
    assert err.minimum == pytest.approx(t_min, rel=1e-12)
    m = re.search(r"minimum feasible duration ([0-9.e+-]+) s", str(err))
    assert m is not None, str(err)
    assert float(m.group(1)) == pytest.approx(t_min, rel=1e-8)


def test_infeasible_duration_with_toppra(plans):
    system, x0, segs = plans["unicycle"]
    t_min = retime(segs, system, LIMITS["unicycle"]).total_duration
    with pytest.raises(InfeasibleDurationError, match=f"minimum feasible duration {t_min:.9g} s"):
        retime(segs, system, LIMITS["unicycle"], "duration", duration=0.999 * t_min)


def test_waypoint_durations(plans):
    system, x0, segs = plans["unicycle"]
    limits = LIMITS["unicycle"]
    base = retime(segs, system, limits, backend=ClosedFormBackend())
    cut = len(segs) // 2
    first = float(np.sum(base.durations[:cut]))
    rest = float(np.sum(base.durations[cut:]))
    res = retime(
        segs,
        system,
        limits,
        "duration",
        waypoint_durations=[(cut, 2 * first), (len(segs), rest + 1.0)],
        backend=ClosedFormBackend(),
    )
    assert float(np.sum(res.durations[:cut])) == pytest.approx(2 * first, rel=1e-12)
    assert float(np.sum(res.durations[cut:])) == pytest.approx(rest + 1.0, rel=1e-12)
    with pytest.raises(InfeasibleDurationError, match=rf"waypoint 1 \(segments {cut}\.\."):
        retime(
            segs,
            system,
            limits,
            "duration",
            waypoint_durations=[(cut, 2 * first), (len(segs), 0.5 * rest)],
            backend=ClosedFormBackend(),
        )


# ---------------------------------------------------------------- degenerate segments
@pytest.mark.parametrize("backend", ["closed_form", "toppra"])
def test_zero_length_and_stationary_segments(backend):
    system, _ = build_system(load_problem(ROOT / "problems/hexapod.yaml"))
    x0 = np.zeros(7)
    segs = [
        Segment("S12", 0.2, (1.0, 0.0, 0.0, 0.0), "move"),
        Segment("S12", 0.0, (0.0, 1.0, 0.0, 0.0), "zero length"),
        Segment("S12", 0.7, (0.0, 0.0, 0.0, 0.0), "stationary S12"),
        Segment("S1", 0.1, (0.0, 0.0, 0.0, 0.5), "lift c2"),
        Segment("S1", 0.4, (0.0, 0.0, 0.0, 0.0), "stationary S1"),
        Segment("S1", 0.1, (0.0, 0.0, 0.0, -0.5), "lower c2"),
    ]
    limits = LIMITS["hexapod"]
    res = retime(segs, system, limits, backend=BACKENDS[backend](), x0=x0)
    assert res.success, res.message
    d = res.durations
    assert d[1] == 0 and d[2] == 0 and d[4] == 0
    assert all(d[i] > 0 for i in (0, 3, 5))
    assert res.rows[2].backend == "none (rest)" and res.rows[2].shape == "rest"
    traj = res.sample(n_per_segment=DENSE_SAMPLES)
    original = HybridSimulator(system).run(x0, segs)
    assert np.max(np.abs(traj.boundary_states - original.boundary_states)) <= PATH_TOL
    assert max(traj.max_relative_violation(limits).values()) <= LIMIT_TOL
    # prescribed keeps the dwell of a stationary segment
    pre = retime(segs, system, Limits(velocity={"u1": 2.0, "u4": 1.0}), "prescribed")
    assert pre.success, pre.message
    assert pre.durations.tolist() == pytest.approx([s.duration for s in segs], rel=0, abs=0)
    only_rest = retime(segs[1:3], system, limits, backend=BACKENDS[backend]())
    assert only_rest.total_duration == 0 and only_rest.success


def test_unbounded_moving_segment_is_an_error(plans):
    system, x0, segs = plans["hexapod"]
    limits = Limits(velocity={"u1": 1.0, "u2": 1.0})  # nothing bounds the lift inputs u3, u4
    with pytest.raises(UnboundedSegmentError, match=r"segment 2 'lift c2' on S1: .* moves u4"):
        retime(segs, system, limits, x0=x0)


# ---------------------------------------------------------------- prescribed mode
@pytest.mark.parametrize("scale", [0.5, 0.9])
def test_prescribed_reports_velocity_violations(plans, scale):
    system, x0, segs = plans["unicycle"]
    speed_v = max(abs(s.u[0]) for s in segs)
    speed_w = max(abs(s.u[1]) for s in segs)
    limits = Limits(velocity={"v": scale * speed_v, "w": 2.0 * speed_w})
    res = retime(segs, system, limits, "prescribed")
    assert res.status == "violates_limits"
    assert res.violations["velocity v"] == pytest.approx(1 / scale - 1, rel=1e-12)
    assert res.violations["velocity w"] == 0.0
    assert "velocity v exceeded by" in res.message
    assert res.total_duration == pytest.approx(sum(s.duration for s in segs), rel=1e-14)
    loose = retime(segs, system, Limits(velocity={"v": 2 * speed_v}), "prescribed")
    assert loose.success, loose.message
    with_accel = retime(
        segs, system, Limits(velocity={"v": 2 * speed_v}, acceleration={"v": 10.0}), "prescribed"
    )
    assert with_accel.status == "violates_limits"
    assert math.isinf(with_accel.violations["acceleration v"])
    assert "acceleration limits need mode time_optimal or duration" in with_accel.message


# ---------------------------------------------------------------- comparison, limits, plots
@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_uniform_scaling_comparison(plans, problem):
    system, x0, segs = plans[problem]
    limits = LIMITS[problem]
    cmp = compare_uniform_scaling(segs, system, limits, backend=ClosedFormBackend(), x0=x0)
    assert cmp.time_optimal <= cmp.uniform_feasible * (1 + 1e-12)
    scaled = [
        Segment(
            s.stratum,
            s.duration * cmp.factor_velocity,
            tuple(np.array(s.u) / cmp.factor_velocity),
            s.label,
        )
        for s in segs
    ]
    pre = retime(scaled, system, Limits(velocity=limits.velocity), "prescribed")
    assert pre.success, pre.message
    assert max(pre.utilisation.values()) == pytest.approx(1.0, rel=1e-12)
    # an existing time-optimal retiming of the same segments is reused, with the same totals
    optimal = retime(segs, system, limits, "time_optimal", backend=ClosedFormBackend(), x0=x0)
    reused = compare_uniform_scaling(segs, system, limits, x0=x0, time_optimal=optimal)
    assert math.isnan(reused.retiming_seconds)
    for name in ("time_optimal", "uniform_feasible", "factor_feasible", "planned"):
        assert getattr(reused, name) == getattr(cmp, name)
    with pytest.raises(ValueError, match="same"):
        compare_uniform_scaling(segs[:-1], system, limits, x0=x0, time_optimal=optimal)


@pytest.mark.parametrize(
    "data",
    [
        {"velocity": {"u1": -1.0}},
        {"velocity": {"u1": 0.0}},
        {"acceleration": {"u1": float("inf")}},
        {"acceleration": {"u1": float("nan")}},
        {"velocity": {"u1": "fast"}},
        {"speed": {"u1": 1.0}},
    ],
)
def test_bad_limits_raise(data):
    with pytest.raises(LimitsError) as info:
        Limits.from_mapping(data, source="problem.yaml:limits")
    assert isinstance(info.value, ValueError)
    assert "problem.yaml:limits" in str(info.value)


def test_unknown_limit_names_and_modes(plans):
    system, _, segs = plans["hexapod"]
    with pytest.raises(LimitsError, match="phi1 is a state: put it under state_velocity"):
        retime(segs, system, Limits(velocity={"phi1": 1.0}))
    with pytest.raises(TimingError, match="expected one of"):
        retime(segs, system, LIMITS["hexapod"], "fastest")
    with pytest.raises(TimingError, match="exactly one of"):
        retime(segs, system, LIMITS["hexapod"], "duration")


def test_plot_and_csv(retimed, tmp_path):
    from stratopt.timing.plots import plot_limits

    res = retimed("unicycle", "closed_form")
    traj = res.sample(dt=0.05)
    png = plot_limits(tmp_path / "timing.png", traj, LIMITS["unicycle"], "unicycle")
    assert png.stat().st_size > 10_000
    csv = traj.to_csv().splitlines()
    assert csv[0] == "t,segment,stratum,x,y,th,v,w,dv/dt,dw/dt"
    # one row per instant: a segment boundary (sampled twice) is written once
    assert len(csv) == np.unique(traj.t).size + 1 < traj.t.size + 1
    times = [float(row.split(",")[0]) for row in csv[1:]]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    assert "| # | stratum |" in res.table_markdown(5)
