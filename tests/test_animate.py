"""Animations: ``stratopt animate`` on committed plans, frame counts, sizes, and the GIF that
``solve`` writes when the problem has a ``drawing:`` section."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from stratopt.report.animate import frame_times, sample_states

from .conftest import ROOT, run_cli, write_run

RESULTS = ROOT / "results"
MAX_GIF_BYTES = 2_000_000


def gif_frames(path: Path) -> int:
    with Image.open(path) as im:
        assert im.format == "GIF"
        return im.n_frames


@pytest.mark.parametrize(
    ("plan", "frames", "drawing"),
    [("hexapod_constant", 15, True), ("unicycle", 9, False)],
)
def test_animate_writes_gif_with_expected_frames(tmp_path, plan, frames, drawing):
    out = tmp_path / f"{plan}.gif"
    proc = run_cli(
        "animate",
        str(RESULTS / plan / "plan.json"),
        "-o",
        str(out),
        "--frames",
        str(frames),
        "--fps",
        "5",
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["outputs"] == [str(out)]
    assert data["summary"]["frames"] == frames
    assert data["summary"]["drawing"] is drawing
    assert gif_frames(out) == frames
    assert out.stat().st_size == data["summary"]["bytes"] < MAX_GIF_BYTES
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_animate_rejects_bad_options(tmp_path):
    plan = str(RESULTS / "unicycle" / "plan.json")
    for args, fragment in (
        (["--frames", "0"], "--frames"),
        (["--fps", "500"], "--fps"),
        (["-o", str(tmp_path / "x.png")], ".gif"),
    ):
        proc = run_cli("animate", plan, *args)
        assert proc.returncode == 2, proc.stderr
        assert fragment in proc.stderr and "Traceback" not in proc.stderr


def test_sample_states_interpolates_and_skips_zero_length_segments():
    boundary = np.array([0.0, 1.0, 1.0, 3.0])
    samples = [
        (np.array([0.0, 1.0]), np.array([[0.0], [1.0]])),
        (np.array([1.0]), np.array([[1.0]])),
        (np.array([1.0, 3.0]), np.array([[1.0], [5.0]])),
    ]
    times = frame_times(3.0, 7)
    states, seg = sample_states(times, boundary, samples)
    np.testing.assert_allclose(states[:, 0], [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0])
    assert 1 not in seg.tolist()


def test_solve_writes_animation_for_a_problem_with_drawing(tmp_path):
    from stratopt.config import load_run
    from stratopt.pipeline import solve_run, write_outputs
    from stratopt.report.animate import DEFAULT_FRAMES

    config = write_run(
        tmp_path,
        "hexapod",
        [0.0] * 7,
        [[0.1, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]],
        planner={"order": 2},
        gait={"avoid_strata": ["S0"]},
    )
    out = tmp_path / "run"
    seen: list[str] = []
    outcome = solve_run(load_run(config), out, progress=lambda s, d, t: seen.append(s))
    write_outputs(outcome, out)
    assert gif_frames(out / "animation.gif") == DEFAULT_FRAMES
    assert (out / "animation.gif").stat().st_size < MAX_GIF_BYTES
    report = (out / "report.md").read_text()
    assert "![animation.gif](animation.gif)" in report
    assert "data:image/gif;base64," in (out / "report.html").read_text()
    assert {"symbolic setup", "waypoints", "LS iterations", "re-simulation"} <= set(seen)
