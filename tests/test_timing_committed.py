"""The default retiming back end (the exact closed form) against TOPPRA on every committed plan.

Every segment's timing problem has constant bounds (:mod:`stratopt.timing.geometry`), for which
the closed form is the exact minimum; TOPPRA solves the same problem on a grid. On every committed
plan of constant-input segments with limits, TOPPRA's duration of each moving segment is at or
above the closed form's (down to TOPPRA's repair tolerance) and within its discretisation error,
without a fallback: the closed form gives TOPPRA's durations, exactly.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from check_committed_plans import load, plan_limits  # noqa: E402

from stratopt.timing import ClosedFormBackend, ToppraBackend, backend_agreement  # noqa: E402
from stratopt.timing.backends import TOPPRA_REPAIR_RTOL  # noqa: E402

TOPPRA_GRID_EXCESS = 1e-4
"""Largest relative excess of TOPPRA's duration over the exact minimum accepted here (measured on
the committed plans: 1.3e-7 to 3.1e-5, benchmarks/check_committed_plans.py --retiming)."""
SMALL_PLAN = 400
"""Plans with at most this many segments run in the quick suite; the others are marked slow."""


def _retimable() -> list:
    out = []
    for f in sorted((ROOT / "results").glob("**/plan.json")):
        data = json.loads(f.read_text())
        segments = data.get("segments", [])
        limits = (data.get("model") or {}).get("limits") or (
            (data.get("info") or {}).get("retiming") or {}
        ).get("limits")
        if not limits or any(s.get("u_end") is not None for s in segments):
            continue
        marks = [pytest.mark.slow] if len(segments) > SMALL_PLAN else []
        out.append(pytest.param(f, id=str(f.parent.relative_to(ROOT / "results")), marks=marks))
    return out


PLANS = _retimable()


def test_there_are_committed_plans_to_retime():
    assert len(PLANS) >= 10


@pytest.mark.parametrize("plan_file", PLANS)
def test_closed_form_gives_toppras_durations(plan_file):
    plan, system = load(plan_file)
    limits = plan_limits(plan)
    a = backend_agreement(
        plan.segments, system, limits, ClosedFormBackend(), ToppraBackend(), plan.x0
    )
    assert a.moving > 0
    assert a.fallbacks == 0
    assert a.min_excess >= -TOPPRA_REPAIR_RTOL
    assert a.max_excess <= TOPPRA_GRID_EXCESS
