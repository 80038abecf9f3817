"""What a solve tells its user (issue 13, "Tell the user"): the limits verdict on the console and
in --json, figures that agree with the report, no negligible segments and no lift without motion,
one trajectory row per instant.

The hexapod_constant plan is solved once, in process (about 3 s); the CLI cases use a short
unicycle run in process (typer's runner).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from stratopt.config import load_run
from stratopt.config.schema import DEFAULT_MIN_SEGMENT_DURATION
from stratopt.errors import EXIT_CHECK_FAILED, EXIT_OK
from stratopt.pipeline import retimed_samples, solve_run, trajectory_csv
from stratopt.planning.gait import GaitExecutor, GaitOptions

from .conftest import CONFIGS, PROBLEMS

EXACT = 1e-9
"""End-point errors and the planner/re-simulation gap of an exact (LS iterated) plan."""
HEXAPOD_SHORTEST_BEFORE = 1e-6
"""Without pruning the hexapod_constant plan had 36 motion segments shorter than this."""


def _is_lift(label: str) -> bool:
    return label.startswith("lift ")


def _is_lower(label: str) -> bool:
    return label.startswith("lower ")


@pytest.fixture(scope="module")
def hexapod(tmp_path_factory):
    """The bundled quick-start run, solved in process."""
    run = load_run(CONFIGS / "hexapod_constant.yaml")
    return solve_run(run, tmp_path_factory.mktemp("hexapod_constant"))


@pytest.fixture(scope="module")
def hexapod_traj(hexapod):
    """Its trajectory sampled as timing.png and timed_trajectory.csv sample it."""
    return retimed_samples(hexapod)


def _hexapod_prefix(tmp_path: Path, points: int, **gait) -> Path:
    """hexapod_constant cut to its first ``points`` waypoints, with extra gait options."""
    data = yaml.safe_load((CONFIGS / "hexapod_constant.yaml").read_text())
    data["problem"] = str(PROBLEMS / "hexapod.yaml")
    data["waypoints"] = data["waypoints"][:points]
    data["gait"].update(gait)
    path = tmp_path / f"hexapod_{points}_{len(gait)}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# ----------------------------------------------------------------------------- segments, lifts


def test_no_segment_shorter_than_the_threshold(hexapod):
    durations = np.array([s.duration for s in hexapod.plan.segments])
    assert durations.min() >= DEFAULT_MIN_SEGMENT_DURATION
    # not merely above 1e-9: the residual letters (1e-14 s) are gone, the real ones stay
    assert durations.min() > HEXAPOD_SHORTEST_BEFORE
    assert hexapod.short_segments == 0
    assert not [w for w in hexapod.warnings if "min_segment_duration" in w]


def test_no_lift_without_motion(hexapod):
    """Between a lift and the matching lowering there is a motion of the lifted stratum."""
    segs = hexapod.plan.segments
    lifts = 0
    for k, s in enumerate(segs):
        if not _is_lift(s.label):
            continue
        lifts += 1
        contact = s.label.split()[1]
        end = next(j for j in range(k + 1, len(segs)) if segs[j].label == f"lower {contact}")
        inside = segs[k + 1 : end]
        moving = [m for m in inside if not (_is_lift(m.label) or _is_lower(m.label))]
        assert moving, f"segments {k}..{end}: {contact} lifted and lowered for no motion"
        assert all(m.duration >= DEFAULT_MIN_SEGMENT_DURATION for m in moving)
    assert lifts == 48  # before: 66 lifts, 18 of them around a motion of about 1e-14 s


def test_plan_stays_exact(hexapod):
    plan = hexapod.plan
    described = [
        e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"
    ]
    assert len(described) == 12 and max(described) < EXACT
    assert plan.info["resimulation_gap"] < EXACT
    assert plan.status == "converged" and hexapod.simulation.violations == []
    # the prescribed times are met exactly
    times = np.concatenate([[0.0], np.cumsum([s.duration for s in plan.segments])])
    for w in plan.waypoints:
        assert abs(times[w.segment_end] - w.t) < 1e-12


def test_pruning_removes_the_lifts_of_negligible_letters(tmp_path):
    """The same prefix of the path with min_segment_duration 0 (every letter run, as before)
    lifts legs around motions of about 1e-14 s; with the default it does not, and both plans
    reach the same points."""
    raw = solve_run(
        load_run(_hexapod_prefix(tmp_path, 3, min_segment_duration=0.0)), tmp_path / "a"
    )
    pruned = solve_run(load_run(_hexapod_prefix(tmp_path, 3)), tmp_path / "b")
    tiny = [s for s in raw.plan.segments if s.duration < DEFAULT_MIN_SEGMENT_DURATION]
    assert tiny, "the unpruned plan has no negligible segment: the test shows nothing"
    assert min(s.duration for s in pruned.plan.segments) >= DEFAULT_MIN_SEGMENT_DURATION

    def empty_lifts(plan) -> int:
        segs = plan.segments
        return sum(
            1
            for a, m, b in zip(segs, segs[1:], segs[2:], strict=False)
            if _is_lift(a.label)
            and _is_lower(b.label)
            and m.duration < DEFAULT_MIN_SEGMENT_DURATION
        )

    assert empty_lifts(raw.plan) > 0 and empty_lifts(pruned.plan) == 0
    removed = len(raw.plan.segments) - len(pruned.plan.segments)
    assert removed == len(tiny) + 2 * empty_lifts(raw.plan)
    reached_raw = np.array(raw.plan.reached)
    reached_pruned = np.array(pruned.plan.reached)
    assert np.max(np.abs(reached_raw - reached_pruned)) < EXACT
    assert max(pruned.plan.errors) < EXACT and pruned.plan.info["resimulation_gap"] < EXACT


def test_prune_drops_short_letters_and_merges_neighbours(hexapod):
    system = hexapod.system
    _, generators = system.bottom_system(hexapod.bottom)
    executor = GaitExecutor(
        system, hexapod.bottom, generators, GaitOptions(min_segment_duration=1e-9)
    )
    word = [(0, 1.0), (1, 1e-14), (0, 0.5), (1, 2.0), (1, -2.0 + 1e-12), (2, -0.25)]
    assert executor.prune(word) == [(0, 1.5), (2, -0.25)]
    assert executor.prune([(0, 1e-10), (1, -1e-10)]) == []
    keep_all = GaitExecutor(system, hexapod.bottom, generators, GaitOptions())
    as_written = [(0, 1e-14), (1, 1.0), (1, 0.5), (0, 0.0)]
    assert keep_all.prune(as_written) == as_written  # threshold 0: the word as written
    with pytest.raises(Exception, match="min_segment_duration"):
        GaitExecutor(system, hexapod.bottom, generators, GaitOptions(min_segment_duration=-1.0))


def test_ls_stalls_when_the_gait_runs_nothing(hexapod):
    """A word whose letters are all below the threshold runs nothing: LS stops at once with
    status "stalled" (the next step would be the same) instead of repeating it."""
    from stratopt.pipeline import build_planner

    setup = build_planner(load_run(CONFIGS / "hexapod_constant.yaml"), hexapod.system)
    executor = GaitExecutor(
        hexapod.system,
        setup.bottom,
        setup.generators,
        GaitOptions(avoid_strata=("S0",), min_segment_duration=10.0),
    )
    x0 = np.zeros(len(hexapod.plan.state_names))
    goal = x0.copy()
    goal[0] = 0.01
    res = setup.planner.solve(x0, goal, executor, 1e-9, 5)
    assert res.status == "stalled" and not res.success
    assert res.segments == [] and len(res.errors) == 1 and "too short" in res.message


# ----------------------------------------------------------------------------- trajectory files


def _csv_rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_trajectory_csv_has_one_row_per_instant(hexapod):
    rows = _csv_rows(trajectory_csv(hexapod))
    t = np.array([float(r["t"]) for r in rows])
    assert np.all(np.diff(t) > 0), "repeated or decreasing time stamps"
    plan = hexapod.plan
    assert t[0] == 0.0 and t[-1] == pytest.approx(plan.duration, abs=1e-12)
    # a switch is the row of the segment that starts there, with that segment's inputs
    starts = np.concatenate([[0.0], np.cumsum([s.duration for s in plan.segments])])[:-1]
    seg = np.array([int(r["segment"]) for r in rows])
    assert sorted(set(seg.tolist())) == list(range(len(plan.segments)))
    for k in (0, 1, len(plan.segments) // 2, len(plan.segments) - 1):
        first = int(np.flatnonzero(seg == k)[0])
        assert float(rows[first]["t"]) == starts[k]
        assert rows[first]["stratum"] == plan.segments[k].stratum
        u = [float(rows[first][name]) for name in plan.input_names]
        assert u == list(plan.segments[k].u)
    # the states of the rows are the re-simulation's at the segment ends
    end = np.array([float(rows[-1][name]) for name in plan.state_names])
    assert np.max(np.abs(end - hexapod.simulation.final)) < 1e-10


def test_timed_trajectory_csv_has_one_row_per_instant(hexapod_traj):
    traj = hexapod_traj
    assert np.any(np.diff(traj.t) == 0)  # the samples have every boundary twice ...
    rows = _csv_rows(traj.to_csv())
    t = np.array([float(r["t"]) for r in rows])
    assert np.all(np.diff(t) > 0)  # ... the file once
    assert len(rows) == np.unique(traj.t).size


# ----------------------------------------------------------------------------- limits verdict


def test_verdict_of_the_prescribed_hexapod(hexapod):
    verdict = hexapod.limits_verdict()
    assert verdict.verdict == "violated"
    assert verdict.accepted  # configs/hexapod_constant.yaml: timing.allow_violations: true
    assert not verdict.fails
    for u in ("u1", "u2", "u3", "u4"):
        assert verdict.violations[f"acceleration {u}"] is None  # unbounded
        assert verdict.violations[f"velocity {u}"] > 0.5
    assert "unbounded" in verdict.message and "accepted" in verdict.message
    assert json.loads(json.dumps(verdict.to_dict()))["verdict"] == "violated"
    assert hexapod.limits_verdict(allow=False).accepted  # the config accepts it already
    hexapod.allow_violations = False
    try:
        assert hexapod.limits_verdict().fails
        assert "not accepted" in hexapod.limits_verdict().message
    finally:
        hexapod.allow_violations = True


def test_timing_figure_agrees_with_the_report(hexapod, hexapod_traj, tmp_path):
    """Where the report says an acceleration is unbounded, the plotted data carry +-inf and the
    velocity jumps; the report's dense-sample line says unbounded, not a finite number."""
    from stratopt.pipeline import _write_retiming
    from stratopt.timing.plots import limit_rows

    timing = hexapod.retiming
    traj = hexapod_traj
    rows = {r.name: r for r in limit_rows(traj, timing.limits)}
    assert set(rows) == {"u1", "u2", "u3", "u4"}
    boundaries = timing.boundary_times
    for name, row in rows.items():
        assert math.isinf(timing.violations[f"acceleration {name}"])
        assert row.jump_times.size > 0 and np.all(np.isin(row.jump_times, boundaries))
        assert np.isinf(row.acceleration).sum() >= row.jump_times.size
        assert np.all(np.isfinite(row.velocity))
        # every boundary where this input changes is a marked impulse
        u = np.array([s.u[hexapod.plan.input_names.index(name)] for s in hexapod.plan.segments])
        padded = np.concatenate([[0.0], u, [0.0]])
        changes = boundaries[np.flatnonzero(np.diff(padded) != 0)]
        np.testing.assert_array_equal(np.sort(row.jump_times), np.sort(changes))
    assert all(math.isinf(v) for k, v in traj.utilisation(timing.limits).items() if "accel" in k)
    section = _write_retiming(hexapod, tmp_path, traj)
    assert "dense samples: unbounded" in section
    assert (tmp_path / "timing.png").stat().st_size > 10_000


def test_time_optimal_figure_has_no_impulse(tmp_path):
    """A retimed (rest to rest) trajectory has no velocity jump, so nothing is marked."""
    from stratopt.timing.plots import limit_rows

    cfg = _unicycle_run(tmp_path, "time_optimal", motion="segments")
    out = solve_run(load_run(cfg), tmp_path / "o")
    assert out.limits_verdict().verdict == "holds"
    traj = retimed_samples(out)
    for row in limit_rows(traj, out.retiming.limits):
        assert row.jump_times.size == 0 and np.all(np.isfinite(row.acceleration))


# ----------------------------------------------------------------------------- the command line


def _unicycle_run(tmp_path: Path, mode: str, **timing) -> Path:
    """A short unicycle run (problems/unicycle.yaml declares limits) in timing ``mode``."""
    data = {
        "name": f"unicycle_{mode}",
        "problem": str(PROBLEMS / "unicycle.yaml"),
        "start": {"x": 0, "y": 0, "th": 0},
        "waypoints": [
            {"x": 0.3, "y": 0.0, "th": 0.0, "t": 2.0},
            {"x": 0.3, "y": 0.1, "th": 0.3, "t": 5.0},
        ],
        "planner": {"order": 2, "tolerance": 1e-9},
        "timing": {"mode": mode, **timing},
    }
    path = tmp_path / f"{mode}_{len(timing)}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _solve_cli(*args: str):
    from typer.testing import CliRunner

    from stratopt.cli import app

    return CliRunner().invoke(app, ["solve", *args])


def _json(result) -> dict:
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_cli_violation_exits_5_with_the_verdict(tmp_path):
    cfg = _unicycle_run(tmp_path, "prescribed")
    res = _solve_cli(str(cfg), "-o", str(tmp_path / "out"), "--json")
    assert res.exit_code == EXIT_CHECK_FAILED, res.output
    data = _json(res)
    assert data["exit_code"] == EXIT_CHECK_FAILED and data["status"] == "check_failed"
    assert "allow_violations" in data["error"] and "unicycle_prescribed" in data["error"]
    limits = data["summary"]["runs"][0]["limits"]
    assert limits["verdict"] == "violated" and limits["accepted"] is False
    assert limits["violations"]["acceleration v"] is None
    assert (tmp_path / "out" / "plan.json").is_file()  # the plan is written all the same
    assert "violates the actuator limits" in res.stderr


def test_cli_allow_violations_keeps_exit_0_and_warns(tmp_path):
    cfg = _unicycle_run(tmp_path, "prescribed")
    res = _solve_cli(str(cfg), "-o", str(tmp_path / "flag"), "--allow-violations")
    assert res.exit_code == EXIT_OK, res.output
    warning = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert any("violates the actuator limits" in w and "accepted" in w for w in warning)
    report = (tmp_path / "flag" / "report.md").read_text()
    assert "actuator limits: **violated**" in report
    cfg = _unicycle_run(tmp_path, "prescribed", allow_violations=True)
    res = _solve_cli(str(cfg), "-o", str(tmp_path / "config"), "--json")
    assert res.exit_code == EXIT_OK, res.output
    assert _json(res)["summary"]["runs"][0]["limits"]["accepted"] is True


def test_cli_verdict_when_limits_hold_or_are_not_checked(tmp_path):
    res = _solve_cli(
        str(_unicycle_run(tmp_path, "time_optimal")), "-o", str(tmp_path / "a"), "--json"
    )
    assert res.exit_code == EXIT_OK, res.output
    assert _json(res)["summary"]["runs"][0]["limits"]["verdict"] == "holds"
    res = _solve_cli(str(_unicycle_run(tmp_path, "computed")), "-o", str(tmp_path / "b"), "--json")
    assert res.exit_code == EXIT_OK, res.output
    assert _json(res)["summary"]["runs"][0]["limits"]["verdict"] == "not_checked"
