"""Retiming inside `solve`: the timed configs keep their path and respect every limit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stratopt.config import load_run
from stratopt.errors import StratoptError
from stratopt.pipeline import motion_samples, path_gap, solve_run, write_outputs
from stratopt.timing import retime
from stratopt.timing.backends import BACKEND_NONE

from .conftest import CONFIGS, write_run

LIMIT_SLACK = 1e-6
PATH_TOLERANCE = 1e-9


@pytest.mark.parametrize("backend", ["closed_form", "toppra"])
@pytest.mark.parametrize("config", ["hexapod_constant_timed", "unicycle_timed"])
def test_timed_configs_keep_path_and_limits_on_the_plans_path(tmp_path, config, backend):
    """timing.motion: segments: the plan's own path retimed, every segment rest to rest, by the
    closed form (the default) or by TOPPRA (timing.backend: toppra)."""
    run = load_run(CONFIGS / f"{config}.yaml")
    update = {"motion": "segments", "backend": backend}
    run = dataclasses.replace(run, timing=run.timing.model_copy(update=update))
    out = solve_run(run, tmp_path / "o")
    timing = out.retiming
    assert out.motion is None
    assert timing is not None and timing.status == "success", timing.message
    assert set(timing.backend_used) - {BACKEND_NONE} == {backend}
    traj = timing.sample(n_per_segment=20, x0=np.array(out.plan.x0))
    violation = traj.max_relative_violation(timing.limits)
    assert max(violation.values()) <= LIMIT_SLACK
    assert path_gap(out, traj) < PATH_TOLERANCE
    if run.timing.mode == "duration":
        assert timing.total_duration == pytest.approx(run.timing.duration, rel=1e-12)
    else:
        assert timing.total_duration >= timing.minimum_duration * (1 - 1e-12)
    assert out.duration == timing.total_duration > out.plan.duration
    write_outputs(out, tmp_path / "o")
    for name in ("timed_trajectory.csv", "timing.png", "timing.json"):
        assert (tmp_path / "o" / name).exists()


@pytest.mark.parametrize("config", ["hexapod_constant_timed", "unicycle_timed"])
def test_timed_configs_get_the_minimum_time_motion(tmp_path, config):
    """The default timed path: the minimum-time motion, exact, within the limits, faster than
    TOPPRA on the plan's path, its inputs continuous and at rest at both ends."""
    run = load_run(CONFIGS / f"{config}.yaml")
    out = solve_run(run, tmp_path / "o")
    motion = out.motion
    assert motion is not None and motion.success, motion.message
    assert out.retiming is None and out.limits_verdict().verdict == "holds"
    assert all(s.is_ramp for s in out.plan.segments)
    described = [e for w, e in zip(out.plan.waypoints, out.plan.errors, strict=True)]
    assert max(described) <= 1e-9
    assert out.duration == pytest.approx(motion.duration, rel=1e-12)
    segments = out.plan.segments
    assert max(abs(v) for v in segments[0].u + segments[-1].final_inputs) == 0.0
    for a, b in zip(segments, segments[1:], strict=False):
        assert a.final_inputs == b.u  # continuous inputs: shared node values
    traj = motion_samples(out)
    assert max(traj.max_relative_violation(out.motion_limits).values()) <= LIMIT_SLACK
    toppra = retime(out.path.segments, out.system, out.motion_limits, "time_optimal")
    assert out.duration < toppra.total_duration
    write_outputs(out, tmp_path / "o", rate=50.0)
    for name in ("timed_trajectory.csv", "timing.png", "timing.json", "sampled_trajectory.csv"):
        assert (tmp_path / "o" / name).exists()


def test_duration_below_minimum_names_the_minimum(tmp_path):
    cfg = write_run(
        tmp_path, "unicycle", [0, 0, 0], [[0, 0.5, 0]], timing={"mode": "duration", "duration": 0.5}
    )
    with pytest.raises(StratoptError, match="minimum"):
        solve_run(load_run(cfg), tmp_path / "o")


def test_time_optimal_without_limits_is_a_clear_error(tmp_path):
    cfg = write_run(
        tmp_path, "brockett", [0, 0, 0], [[0.1, 0, 0.1]], timing={"mode": "time_optimal"}
    )
    with pytest.raises(StratoptError, match="needs actuator limits"):
        solve_run(load_run(cfg), tmp_path / "o")


def test_samples_per_segment_sets_the_timed_csv_density(tmp_path):
    """timing.samples_per_segment samples per segment (plus the profiles' breakpoints)."""
    rows = {}
    for samples in (2, 5):
        cfg = write_run(
            tmp_path,
            "unicycle",
            [0, 0, 0],
            [[0, 0.5, 0]],
            timing={"mode": "time_optimal", "samples_per_segment": samples, "motion": "segments"},
        )
        out = solve_run(load_run(cfg), tmp_path / f"o{samples}")
        write_outputs(out, tmp_path / f"o{samples}")
        csv_text = (tmp_path / f"o{samples}" / "timed_trajectory.csv").read_text()
        rows[samples] = len(csv_text.strip().splitlines()) - 1
        # per segment of positive duration: the samples uniform times and the profile's
        # breakpoints, each instant once; consecutive segments share their boundary instant
        expected = 1
        for prof in out.retiming.profiles:
            if prof.duration > 0:
                uniform = np.linspace(0.0, prof.duration, samples)
                expected += len(np.unique(np.concatenate([uniform, prof.times]))) - 1
        assert rows[samples] == expected
        moving = sum(1 for p in out.retiming.profiles if p.duration > 0)
        assert rows[samples] >= (samples - 1) * moving + 1


def test_toppra_backend_from_the_config_agrees_with_the_closed_form(tmp_path):
    """timing.backend: toppra retimes the same path as the closed form, each segment at most
    TOPPRA_MAX_EXCESS longer (TOPPRA's grid) and never shorter than the exact minimum."""
    from stratopt.timing.backends import TOPPRA_MAX_EXCESS

    run = load_run(CONFIGS / "unicycle_timed.yaml")
    durations = {}
    for backend in ("closed_form", "toppra"):
        update = {"motion": "segments", "backend": backend}
        timed = dataclasses.replace(run, timing=run.timing.model_copy(update=update))
        timing = solve_run(timed, tmp_path / backend).retiming
        durations[backend] = np.array([r.duration for r in timing.rows])
    exact, toppra = durations["closed_form"], durations["toppra"]
    assert toppra.shape == exact.shape
    assert np.all(toppra >= exact * (1 - 1e-12))
    assert np.all(toppra <= exact * (1 + TOPPRA_MAX_EXCESS))


def test_unknown_timing_backend_is_bad_input(tmp_path):
    path = write_run(
        tmp_path,
        "unicycle",
        (0, 0, 0),
        [(0, 1, 0)],
        timing={"mode": "time_optimal", "backend": "spline"},
    )
    with pytest.raises(StratoptError, match="backend"):
        load_run(path)
