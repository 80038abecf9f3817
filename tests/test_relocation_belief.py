"""Model A's belief at ramps and joints without a riser (issue 28): a world whose ramp lies
elsewhere than the prior's is found by touch, and a touch the belief cannot explain stops the run
instead of giving a plan that fails against the world."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from stratopt.config.relocation import load_run
from stratopt.manipulation.check import check_plan
from stratopt.manipulation.driver import RelocationDriver

ROOT = Path(__file__).resolve().parents[1]
SLOPE = 0.2
"""The committed ramp's slope (problems/stair_ramp.yaml: H / L)."""


def _ramp_world(tmp_path: Path, dx: float, dz: float) -> Path:
    """configs/stair_ramp.yaml with a world whose terrain from the first joint on is shifted by
    ``dx`` and whose plateau is ``dz`` higher (the ramps lengthened: their slope kept)."""
    cfg = yaml.safe_load((ROOT / "configs" / "stair_ramp.yaml").read_text())
    problem = yaml.safe_load((ROOT / "problems" / "stair_ramp.yaml").read_text())
    P = load_run(ROOT / "configs" / "stair_ramp.yaml").model.profile
    run = dz / SLOPE
    shift = [0.0, dx, dx + run, dx + run, dx + 2 * run, dx + 2 * run]
    lift = [0.0, 0.0, dz, dz, 0.0, 0.0]
    world = [[x + s, z + h] for (x, z), s, h in zip(P, shift, lift, strict=True)]
    problem["world"] = {"manipulation": {"terrain": {"profile": world}}}
    (tmp_path / "problem.yaml").write_text(yaml.safe_dump(problem))
    cfg["problem"] = "problem.yaml"
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _plan(path: Path):
    run = load_run(path)
    drv = RelocationDriver(run.model, run)
    res = drv.plan()
    return run, drv, res, check_plan(run.truth, run.true_start, res.segments)


@pytest.mark.slow
def test_a_ramp_met_earlier_than_believed_is_found_by_touch(tmp_path):
    run, drv, res, chk = _plan(_ramp_world(tmp_path, -0.02, 0.0))
    assert res.success, res.message
    assert chk.ok, chk.message
    kinds = res.kinds()
    assert "joint_found" in kinds and "belief" in kinds
    # the believed joints moved onto the world's (both slopes kept: they slide along the lines)
    believed = np.array(drv.model.profile)
    world = np.array(run.truth.profile)
    assert np.max(np.abs(believed[1:4] - world[1:4])) < 1e-6


@pytest.mark.slow
@pytest.mark.parametrize(("dx", "dz"), [(0.02, 0.0), (-0.02, 0.015), (0.02, -0.015)])
def test_a_touch_the_belief_cannot_explain_stops_instead_of_a_bad_plan(tmp_path, dx, dz):
    _, _, res, chk = _plan(_ramp_world(tmp_path, dx, dz))
    assert chk.ok or not res.success, (res.message, chk.message)
    if not res.success:
        assert res.status == "failed" and "finger" in res.message


def _stair_start(tmp_path: Path, z1: float) -> Path:
    cfg = yaml.safe_load((ROOT / "configs" / "stair_climb.yaml").read_text())
    cfg["problem"] = str((ROOT / "configs" / cfg["problem"]).resolve())
    cfg["start"]["z1"] = z1
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_a_start_tip_just_off_its_surface_is_snapped_onto_it(tmp_path):
    from stratopt.manipulation.model import START_SNAP_TOLERANCE

    run = load_run(_stair_start(tmp_path, 1e-4))  # 0.1 mm above the ground
    tip = run.model.tip(run.start, "1")
    assert abs(tip[1]) < 1e-12
    assert START_SNAP_TOLERANCE > 1e-4


def test_a_start_tip_beyond_the_snap_tolerance_is_refused_naming_it(tmp_path):
    from stratopt.errors import StratoptError

    with pytest.raises(StratoptError, match="START_SNAP_TOLERANCE") as exc:
        load_run(_stair_start(tmp_path, 0.01))
    assert "start" in str(exc.value) and exc.value.exit_code == 2
