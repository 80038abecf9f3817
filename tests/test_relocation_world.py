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


# ---------------------------------------------------------------------- item 2: line fits
PENTAGON_R = 0.07
PENTAGON_THETA = -0.4
NORMAL_TOLERANCE_DEG = 2.0


def _pentagon_run(tmp_path: Path, *, world: dict | None = None, sensing: dict | None = None):
    """The regular pentagon of circumradius 0.07 at th_o = -0.4 (issue 28: face 4 came out 54
    degrees off), fingers at the midpoints of faces 1 and 3, goal faces 2 and 4."""
    from stratopt.manipulation.regrasp import Polygon, rotation

    verts = [
        (float(PENTAGON_R * np.cos(a)), float(PENTAGON_R * np.sin(a)))
        for a in 2 * np.pi * np.arange(5) / 5 + np.pi / 5
    ]
    poly = Polygon(tuple(verts))
    centre = np.array([0.1, 0.0])
    start = {"x_p": 0.0, "y_p": 0.0, "th_p": 0.0, "x_o": 0.1, "y_o": 0.0, "th_o": PENTAGON_THETA}
    for f, a in (("1", "1"), ("2", "3")):
        mid = poly.point(a, poly.centre(a))
        p = centre + rotation(PENTAGON_THETA) @ mid
        start.update({f"x_{f}": float(p[0]), f"y_{f}": float(p[1]), f"h_{f}": -0.01})
    problem = {
        "name": "pentagon",
        "parameters": {
            "mu": 0.5,
            "clearance": 0.02,
            "corner_margin": 0.006,
            "finger_gap": 0.03,
            "reach": 0.25,
        },
        "manipulation": {"kind": "regrasp", "vertices": [list(v) for v in verts]},
    }
    if world:
        problem["world"] = world
    if sensing:
        problem["sensing"] = sensing
    (tmp_path / "pentagon_problem.yaml").write_text(yaml.safe_dump(problem))
    run = {
        "name": "pentagon",
        "problem": "pentagon_problem.yaml",
        "start": start,
        "start_faces": {"1": "1", "2": "3"},
        "goal": {"1": "2", "2": "4"},
        "options": {"scan_spacing": 0.006, "scan_points": 1, "collision_strategy": "auto"},
    }
    path = tmp_path / "pentagon.yaml"
    path.write_text(yaml.safe_dump(run))
    return load_run(path)


def _normal_errors(run, res) -> dict[str, float]:
    """Angle (deg) between each fitted face normal and the true one, both in the true object frame
    (the fits are in the estimated frame: turned by the estimate's orientation error)."""
    from stratopt.manipulation.regrasp import rotation

    i = run.model.state_index("th_o")
    est = np.array(res.estimates.get("belief_final", res.final))[i]
    err = est - res.final[i]
    out = {}
    for a, e in res.estimates["faces"].items():
        n = rotation(err) @ np.array(e["normal"])
        true = run.truth.geometry.polygon.normal(a)
        out[a] = float(np.degrees(np.arccos(np.clip(n @ true, -1.0, 1.0))))
    return out


@pytest.mark.parametrize(
    "world, sensing",
    [(None, None), ({"object_offset": {"x_o": 0.005, "th_o": 0.12}}, {"noise": 5e-4, "seed": 1})],
    ids=["exact", "moved_and_noisy"],
)
def test_rotated_pentagon_converges_with_normals_within_two_degrees(tmp_path, world, sensing):
    run = _pentagon_run(tmp_path, world=world, sensing=sensing)
    res = RelocationDriver(run.model, run).plan()
    assert res.success, res.message
    assert check_plan(run.truth, run.true_start, res.segments).ok
    errors = _normal_errors(run, res)
    assert errors and max(errors.values()) < NORMAL_TOLERANCE_DEG, errors
    for e in res.estimates["faces"].values():
        assert e["baseline"] >= 0.004


def test_a_line_is_not_fitted_from_points_closer_than_the_baseline(tmp_path):
    from stratopt.manipulation.regrasp_steps import MIN_LINE_BASELINE, RegraspSteps

    run = _pentagon_run(tmp_path)
    drv = RelocationDriver(run.model, run)
    steps: RegraspSteps = drv.steps
    steps.start()
    q = np.array(drv.contacts[0].point)
    drv.record_contact("1", "contact", q + 0.4 * MIN_LINE_BASELINE * np.array([0.0, 1.0]), "1")
    assert steps._fit("1") is None and "1" not in steps.face_est
