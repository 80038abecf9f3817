"""Animations: ``stratopt animate`` on committed plans, frame counts, sizes, and the GIF that
``solve`` writes when the problem has a ``drawing:`` section."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from stratopt.report.animate import frame_times, sample_states

from .conftest import PROBLEMS, ROOT, run_cli, write_run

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


def _hexapod_gif(path: Path, frames: int):
    """A short hexapod run animated with the problem's drawing (both tripods lift once)."""
    from stratopt.config import load_problem
    from stratopt.pipeline import build_system
    from stratopt.report.animate import animate_run
    from stratopt.simulate import HybridSimulator, Segment

    spec = load_problem(PROBLEMS / "hexapod.yaml")
    system, _ = build_system(spec)
    segments = [
        Segment("S12", 1.0, (0.3, 0.2, 0.0, 0.0)),
        Segment("S1", 0.4, (0.0, 0.0, 0.0, 0.5)),
        Segment("S1", 0.6, (0.4, -0.6, 0.0, 0.0)),
        Segment("S2", 0.5, (0.2, 0.3, 0.4, 0.0)),
    ]
    sim = HybridSimulator(system).run(np.zeros(len(system.states)), segments)
    return animate_run(
        path,
        sim.times,
        sim.samples,
        [s.stratum for s in segments],
        {n: st.contacts for n, st in system.strata.items()},
        system.state_names,
        "hexapod: test",
        drawing=spec.drawing,
        parameters=system.parameters,
        frames=frames,
    )


def test_gif_has_its_frames_size_and_the_same_bytes_twice(tmp_path):
    from stratopt.report.animate import DPI, FIGURE_SIZE

    frames = 12
    first = _hexapod_gif(tmp_path / "a.gif", frames)
    second = _hexapod_gif(tmp_path / "b.gif", frames)
    assert first.frames == frames and gif_frames(first.path) == frames
    with Image.open(first.path) as im:
        assert im.size == (round(FIGURE_SIZE[0] * DPI), round(FIGURE_SIZE[1] * DPI))
        im.seek(frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert first.path.read_bytes() == second.path.read_bytes()
    # the progress bar along the bottom edge is full on the last frame
    assert np.all(last[-1, 5:-5] < 64)


def test_stamp_draws_the_text_where_matplotlib_would():
    """The per-frame label, rasterised in one call, lands on matplotlib's own rendering of it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stratopt.report.animate import DPI, FIGURE_SIZE, _Stamp

    fig = Figure(figsize=FIGURE_SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    text = "t =  12.152 s   stratum S1"
    label = ax.text(
        0.01, 0.99, text, transform=ax.transAxes, va="top", fontsize=8, family="monospace"
    )
    fig.canvas.draw()
    reference = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].astype(float)
    label.set_visible(False)
    fig.canvas.draw()
    stamped = np.array(np.asarray(fig.canvas.buffer_rgba()))
    stamp = _Stamp(label, fig.canvas.get_renderer())
    stamp.paint(stamped, text, stamp.baseline_offset("S1", text))
    ink_ref = 255.0 - reference.mean(axis=2)
    ink = 255.0 - stamped[:, :, :3].astype(float).mean(axis=2)

    def centroid(w):
        rows, cols = np.indices(w.shape)
        return np.array([np.sum(rows * w), np.sum(cols * w)]) / np.sum(w)

    # the axes frame is in both; the difference is the text alone. The one bitmap is hinted on
    # whole pixels where matplotlib 3.11 places each glyph at its subpixel position: the same
    # amount of ink, within a pixel of the same place
    background = 255.0 - np.asarray(fig.canvas.buffer_rgba())[:, :, :3].astype(float).mean(axis=2)
    ours, theirs = np.clip(ink - background, 0, None), np.clip(ink_ref - background, 0, None)
    assert np.sum(ours) == pytest.approx(np.sum(theirs), rel=0.1)
    assert np.abs(centroid(ours) - centroid(theirs)).max() < 1.0
