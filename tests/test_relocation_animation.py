"""Animations of relocation plans (issue 28, item 3): ``stratopt animate`` draws the fingers on
the world's geometry from the plan's record, model A from the side, model B from above, and the
drawn tips follow the re-simulated ones.

The check is independent of the drawing code: in every frame the pixels of a finger's colour
(its tip marker, filled or hollow) are located, and their centroid's column must follow the tip's
horizontal coordinate computed from the model at the frame's time (a linear map, correlation
above :data:`MIN_CORRELATION`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from PIL import Image

from stratopt.manipulation.figures import FINGER_COLOURS
from stratopt.plan import Plan
from stratopt.relocation.animation import TOP_VIEW_FINGER_COLOURS, is_top_view_model
from stratopt.relocation.record import truth_from_record
from stratopt.report.animate import frame_times, sample_states
from stratopt.simulate import HybridSimulator

from .conftest import ROOT, run_cli

RESULTS = ROOT / "results"
FRAMES = 24
MIN_CORRELATION = 0.99
COLOUR_DISTANCE = 40.0
"""Largest RGB distance (0-255) of a pixel counted as a finger's colour (the GIF's palette)."""
MIN_MOVES = 0.05
"""A tip must move by at least this share of the view for its frames to count."""


def _frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB"), dtype=float))
    return out


def _tips_x(model, states) -> np.ndarray:
    """Horizontal coordinate of every tip in every frame (model A: X; model B: world x)."""
    if is_top_view_model(model):
        from stratopt.manipulation.regrasp import rotation

        return np.array(
            [
                [(x[:2] + rotation(x[2]) @ model.tip(x, f))[0] for f in model.finger_names]
                for x in states
            ]
        )
    return np.array([model.tips(x)[:, 0] for x in states])


@pytest.mark.parametrize("name", ["stair_climb", "stair_down", "regrasp"])
def test_the_drawn_tips_follow_the_resimulated_ones(tmp_path, name):
    gif = tmp_path / f"{name}.gif"
    proc = run_cli(
        "animate", str(RESULTS / name), "-o", str(gif), "--frames", str(FRAMES), "--json"
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["summary"]["frames"] == FRAMES
    plan = Plan.load(RESULTS / name / "plan.json")
    model = truth_from_record(plan.model, name)
    sim = HybridSimulator(model.check_system).run(plan.x0, plan.segments)
    times = sim.times[0] + frame_times(sim.times[-1] - sim.times[0], FRAMES)
    states, _ = sample_states(times, sim.times, sim.samples)
    expected = _tips_x(model, states)
    frames = _frames(gif)
    assert len(frames) == FRAMES
    palette = TOP_VIEW_FINGER_COLOURS if is_top_view_model(model) else FINGER_COLOURS
    checked = 0
    for k, _finger in enumerate(model.finger_names):
        colour = 255.0 * np.array(to_rgb(palette[k % len(palette)]))
        columns = []
        for frame in frames:
            mask = np.linalg.norm(frame - colour, axis=2) < COLOUR_DISTANCE
            assert mask.any(), f"finger {k + 1} not drawn"
            columns.append(np.nonzero(mask)[1].mean())
        xs = expected[:, k]
        if np.ptp(xs) < MIN_MOVES * (expected.max() - expected.min()):
            continue
        assert np.corrcoef(xs, columns)[0, 1] > MIN_CORRELATION, (xs, columns)
        checked += 1
    assert checked >= 1


def test_a_stair_solve_writes_its_animation_and_report_outputs_do_not(tmp_path):
    config = ROOT / "configs" / "stair_climb.yaml"
    full = run_cli("solve", str(config), "-o", str(tmp_path / "all"))
    assert full.returncode == 0, full.stderr
    assert (tmp_path / "all" / "animation.gif").is_file()
    assert "animation.gif" in (tmp_path / "all" / "report.md").read_text(encoding="utf-8")
    report = run_cli("solve", str(config), "-o", str(tmp_path / "rep"), "--outputs", "report")
    assert report.returncode == 0, report.stderr
    assert not (tmp_path / "rep" / "animation.gif").exists()
    assert (tmp_path / "rep" / "side_view.png").is_file()
