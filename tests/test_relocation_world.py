"""World and belief apart (issue 28, item 1): the planner knows the world only through the touch
sensor, and a world that differs from the prior is found out by touch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from stratopt.config.relocation import load_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import RelocationDriver
from stratopt.manipulation.world import SensingOptions, TouchSensor, World

ROOT = Path(__file__).resolve().parents[1]


class SealedWorld(World):
    """A world that raises on any access while no read of the sensor is open."""

    def __getattribute__(self, name: str):
        if name.startswith("__") or name == "reading":
            return object.__getattribute__(self, name)
        if object.__getattribute__(self, "_reads") <= 0:
            raise AssertionError(f"the world's {name!r} was read outside the touch sensor")
        return object.__getattribute__(self, name)


def test_sealed_world_raises_outside_a_read():
    run = load_run(ROOT / "configs" / "regrasp.yaml")
    world = SealedWorld(run.truth, run.true_start)
    with pytest.raises(AssertionError, match="outside the touch sensor"):
        _ = world.model
    with world.reading():
        assert world.model is run.truth


@pytest.mark.parametrize("config", ["regrasp.yaml", "stair_climb.yaml"])
def test_the_planner_reads_the_world_only_through_the_sensor(config):
    """The planner plans with a sealed world: every read goes through the touch sensor."""
    run = load_run(ROOT / "configs" / config)
    world = SealedWorld(run.truth, run.true_start, SensingOptions())
    reads = []
    original = World.reading

    def counted(self):
        reads.append(1)
        return original(self)

    world.reading = counted.__get__(world)
    res = RelocationDriver(run.model, run, world=world).plan()
    assert res.success, res.message
    assert len(reads) > 10  # the sensor read the world (touches, guarded motions, execution)
    assert check_plan(run.truth, run.true_start, res.segments).ok


def test_the_planner_state_holds_the_estimated_object_pose(tmp_path):
    """Model B: the object pose is not measured; the planner's state holds its estimate, which
    follows the in-hand motions from the measured tips."""
    run = load_run(ROOT / "configs" / "regrasp.yaml")
    drv = RelocationDriver(run.model, run)
    assert drv.sensor.known == [
        i for i, n in enumerate(run.model.state_names) if n not in ("x_o", "y_o", "th_o")
    ]
    res = drv.plan()
    i = run.model.state_index("x_o")
    # world = prior and no noise: the estimate follows the true pose to rounding
    assert np.allclose(drv.x[i : i + 3], res.final[i : i + 3], atol=1e-12)


def test_touch_sensor_noise_is_seeded():
    run = load_run(ROOT / "configs" / "regrasp.yaml")
    a, b = (
        TouchSensor(World(run.truth, run.true_start, SensingOptions(5e-4, 3))).touch("1")
        for _ in range(2)
    )
    exact = TouchSensor(World(run.truth, run.true_start)).touch("1")
    assert np.array_equal(a.point, b.point)
    assert 0 < np.linalg.norm(a.point - exact.point) < 0.005
    assert np.allclose(a.normal, exact.normal)


def _world_problem(tmp_path: Path, config: str, world: dict, sensing: dict | None = None) -> Path:
    """The committed run with its problem given a ``world:`` (and ``sensing:``) section."""
    cfg = yaml.safe_load((ROOT / "configs" / config).read_text())
    problem = yaml.safe_load((ROOT / "configs" / cfg["problem"]).resolve().read_text())
    problem["world"] = world
    if sensing:
        problem["sensing"] = sensing
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(problem))
    cfg["problem"] = "problem.yaml"
    cfg.pop("belief", None)
    path = tmp_path / config
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_world_section_is_the_truth_and_the_problem_the_prior(tmp_path):
    path = _world_problem(tmp_path, "regrasp.yaml", {"object_offset": {"th_o": 0.1}})
    run = load_run(path)
    i = run.model.state_index("th_o")
    assert run.true_start[i] == pytest.approx(run.start[i] + 0.1)
    # the fingers touch the true object at the start
    for f, a in run.start_faces.items():
        assert run.truth.on_face(run.true_start, f, a, tol=1e-9)
