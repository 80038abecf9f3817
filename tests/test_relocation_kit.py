"""The relocation kit (stratopt/manipulation/kit/) and the typed tasks (issue 28, item 5): the
jobs both models' hooks share are written once, and each model's hooks read a typed task."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stratopt.errors import ModelError
from stratopt.manipulation.driver import RelocationDriver, RelocationError
from stratopt.manipulation.kit.motion import straight_segment
from stratopt.manipulation.kit.sensing import (
    MIN_LINE_BASELINE,
    Bracket,
    fit_contacts,
    line_crossing,
)
from stratopt.manipulation.kit.strategies import NoStrategyError, first_free, first_working
from stratopt.manipulation.tasks import (
    REGRASP_OPTIONS,
    SURFACE_OPTIONS,
    RegraspOptions,
    RegraspTask,
    SurfaceOptions,
    SurfaceTask,
)

ROOT = Path(__file__).resolve().parents[1]


def test_bracket_bisects_to_the_root_and_keeps_its_state_when_a_probe_raises():
    b = Bracket(0.0, 1.0).narrow(lambda s: s < 0.3, width=1e-9)
    assert b.lo <= 0.3 <= b.hi and b.width <= 1e-9
    b = Bracket(0.0, 1.0).narrow(lambda s: s < 0.3, iterations=3)
    assert (b.lo, b.hi) == (0.25, 0.375)

    def probe(s: float) -> bool:  # probes 0.5, 0.25, 0.375, 0.3125, then 0.28125 raises
        if 0.28 < s < 0.3:
            raise RelocationError("blocked")
        return s < 0.3

    b = Bracket(0.0, 1.0)
    with pytest.raises(RelocationError):
        b.narrow(probe, iterations=10)
    assert (b.lo, b.hi) == (0.25, 0.3125)  # the state before the probe that raised
    with pytest.raises(ValueError):
        Bracket(0.0, 1.0).narrow(lambda s: True)


def test_a_line_needs_the_minimum_baseline_and_its_normal_sigma_falls_with_the_spread():
    n = np.array([np.sin(0.2), np.cos(0.2)])
    t = np.array([-n[1], n[0]])
    assert fit_contacts([[0.0, 0.0]], n) is None
    close = [t * 0.0, t * (0.5 * MIN_LINE_BASELINE)]
    assert fit_contacts(close, n) is None
    assert fit_contacts([t * 0.0, t * 0.0], n, min_baseline=0.0) is None  # one point twice
    short = fit_contacts([t * s + 0.3 * n for s in (0.0, 0.01)], n, noise=1e-4)
    wide = fit_contacts([t * s + 0.3 * n for s in (0.0, 0.05)], n, noise=1e-4)
    assert short is not None and wide is not None
    assert np.allclose(wide.normal, n) and wide.offset == pytest.approx(0.3)
    assert wide.baseline == pytest.approx(0.05)
    # sigma_n = sigma_p / sqrt(sum (s - s_bar)^2): two points d apart give sigma_p / (d / sqrt 2)
    assert wide.normal_sigma == pytest.approx(1e-4 / (0.05 / np.sqrt(2)))
    assert short.normal_sigma == pytest.approx(5 * wide.normal_sigma)


def test_line_crossing_is_on_both_lines():
    na, nb = np.array([0.0, 1.0]), np.array([0.6, 0.8])
    q = line_crossing(na, 0.5, nb, 1.0)
    assert na @ q == pytest.approx(0.5) and nb @ q == pytest.approx(1.0)


def test_straight_segment_moves_the_tips_at_the_speed_of_the_farthest():
    def tip_inputs(finger: str, v: np.ndarray) -> dict[int, float]:
        base = {"1": 0, "2": 2}[finger]
        return {base: float(v[0]), base + 1: float(v[1])}

    seg = straight_segment(
        "S0", 4, {"1": np.array([0.3, 0.4]), "2": np.array([0.0, 0.1])}, tip_inputs, "x", 2.0
    )
    assert seg.duration == pytest.approx(0.25)  # |d_1| = 0.5 at speed 2
    assert np.allclose(seg.u, [1.2, 1.6, 0.0, 0.4])  # d_f / T
    assert np.allclose(np.array(seg.u[:2]) * seg.duration, [0.3, 0.4])


def test_strategies_take_the_first_that_works_and_report_the_others():
    rejected: list[str] = []
    name, route = first_free(
        [("around", [1]), ("over", [2])],
        lambda r: ["cuts"] if r == [1] else [],
        lambda k, why: rejected.append(f"{k}: {why}"),
    )
    assert (name, route, rejected) == ("over", [2], ["around: ['cuts']"])
    with pytest.raises(NoStrategyError) as exc:
        first_free([("around", [1])], lambda r: ["cuts"], lambda k, why: None)
    assert exc.value.reasons == {"around": "cuts"}

    def attempt(k: str) -> str:
        if k == "simultaneous":
            raise RelocationError("no schedule")
        return k

    failed: list[str] = []
    assert first_working(["simultaneous", "alternate"], attempt, lambda k, e: failed.append(k)) == (
        "alternate"
    )
    assert failed == ["simultaneous"]
    with pytest.raises(NoStrategyError, match="no schedule"):
        first_working(["simultaneous"], attempt, lambda k, e: None)


def test_each_model_has_its_typed_options_with_its_defaults():
    assert SurfaceOptions().__dict__ == SURFACE_OPTIONS
    assert REGRASP_OPTIONS["collision_strategy"] == "alternate"
    assert SurfaceOptions.given({"scan_points": 5}).scan_points == 5
    with pytest.raises(ModelError, match="'standoff' is not used by a surfaces model"):
        SurfaceOptions.given({"standoff": 0.1})
    with pytest.raises(ModelError, match="'max_slope' is not used by a regrasp model"):
        RegraspOptions.given({"max_slope": 0.1})


@pytest.mark.parametrize(
    ("config", "task", "options"),
    [
        ("stair_climb.yaml", SurfaceTask, SurfaceOptions),
        ("regrasp.yaml", RegraspTask, RegraspOptions),
    ],
)
def test_the_driver_gives_the_hooks_the_typed_task_of_the_model(config, task, options):
    from stratopt.config.relocation import load_run

    run = load_run(ROOT / "configs" / config)
    drv = RelocationDriver(run.model, run)
    assert type(drv.task) is task and type(drv.task.options) is options
    assert drv.steps.task is drv.task
    assert drv.task.goal == run.goal and np.array_equal(drv.task.start, run.start)
    assert drv.task.options is run.options
