"""A tampered plan.json cannot make a plan command integrate without end (issue 26, item 3).

The reproduction: one segment ``{duration: 1e4, u: [1e6, 1e6]}`` in a plan whose model hash is
valid (only the segments changed) made ``simulate``, ``retime`` and ``animate`` run past 90 s and
1 GB. The plan's input integral is bounded when the file is read, so each command refuses it with
exit 2 before integrating."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from stratopt.plan import MAX_PLAN_INPUT_INTEGRAL

from .conftest import ROOT

HANG_GUARD_SECONDS = 60
"""A command still running after this fails the test (a hang); speed is measured elsewhere."""


@pytest.fixture
def tampered(tmp_path: Path) -> Path:
    folder = tmp_path / "u"
    shutil.copytree(ROOT / "results" / "unicycle", folder)
    plan = folder / "plan.json"
    data = json.loads(plan.read_text(encoding="utf-8"))
    stratum = data["segments"][0]["stratum"]
    data["segments"] = [{"stratum": stratum, "duration": 1e4, "u": [1e6, 1e6], "label": "x"}]
    for w in data["waypoints"]:
        w["segment_end"] = 1
    plan.write_text(json.dumps(data), encoding="utf-8")
    return plan


@pytest.mark.parametrize(
    "command",
    [
        ["simulate", "{plan}"],
        ["retime", "{plan}", "-o", "{out}"],
        ["animate", "{plan}", "-o", "{out}/a.gif"],
    ],
)
def test_a_tampered_plan_is_refused_before_any_integration(tampered, tmp_path, command):
    args = [a.format(plan=tampered, out=tmp_path / "out") for a in command]
    done = subprocess.run(
        [sys.executable, "-m", "stratopt", *args],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_SECONDS,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert "input integral" in done.stderr and f"{MAX_PLAN_INPUT_INTEGRAL:g}" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


def test_the_committed_plans_are_within_the_input_integral():
    """The limit leaves the committed plans room (the largest, trailer_far, is about 672)."""
    from stratopt.plan import Plan

    worst = 0.0
    for path in (ROOT / "results").rglob("plan.json"):
        plan = Plan.from_dict(json.loads(path.read_text(encoding="utf-8")), str(path))
        total = sum(
            s.duration * max(abs(v) for v in (*s.u, *(s.u_end or ()))) for s in plan.segments
        )
        worst = max(worst, total)
    assert 0 < worst <= MAX_PLAN_INPUT_INTEGRAL / 10


def test_a_start_of_1e308_is_refused(tmp_path):
    """``x0: [1e308, 0, 0]`` was retimed with "every limit holds" (issue 26, item 9)."""
    folder = tmp_path / "u"
    shutil.copytree(ROOT / "results" / "unicycle", folder)
    plan = folder / "plan.json"
    data = json.loads(plan.read_text(encoding="utf-8"))
    data["x0"] = [1e308, 0.0, 0.0]
    plan.write_text(json.dumps(data), encoding="utf-8")
    for args in (["simulate", str(plan)], ["retime", str(plan), "-o", str(tmp_path / "o")]):
        done = subprocess.run(
            [sys.executable, "-m", "stratopt", *args],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert done.returncode == 2 and "x0: a state exceeds 1e+100" in done.stderr


def test_an_edited_rehashed_model_is_refused_by_retime_and_animate_as_by_simulate(tmp_path):
    """A plan whose recorded model was edited and re-hashed (``th: 2*w``) failed simulate's
    check (exit 5) but was retimed and animated (issue 26, item 9): all three refuse it now."""
    from stratopt.plan import record_hash

    folder = tmp_path / "u"
    shutil.copytree(ROOT / "results" / "unicycle", folder)
    plan = folder / "plan.json"
    data = json.loads(plan.read_text(encoding="utf-8"))
    for stratum in data["model"]["strata"]:
        stratum["dynamics"]["th"] = "2*w"
    data["model_hash"] = record_hash(data["model"])
    plan.write_text(json.dumps(data), encoding="utf-8")
    for args in (
        ["simulate", str(plan)],
        ["retime", str(plan), "-o", str(tmp_path / "r")],
        ["animate", str(plan), "-o", str(tmp_path / "a.gif"), "--frames", "4"],
    ):
        done = subprocess.run(
            [sys.executable, "-m", "stratopt", *args],
            capture_output=True,
            text=True,
            timeout=HANG_GUARD_SECONDS,
            check=False,
        )
        assert done.returncode == 5, (args, done.stderr)
    assert not (tmp_path / "r").exists() and not (tmp_path / "a.gif").exists()
