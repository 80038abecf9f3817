"""A seeded sample of the hostile-input suite (benchmarks/hostile_suite.py, issue 26).

The suite runs every case as a ``python -m stratopt`` process under a 2 GiB address-space cap in
a folder of its own; this test runs a sample of it (one case of every category at least) and
asserts what the suite asserts, except the time limit (measured by the suite, not tested): no
exit 1, no traceback, no signal, nothing touched outside the paths the case may write, nothing
left in its TMPDIR, no payload run.
"""

from __future__ import annotations

import importlib.util
import sys

import pytest

from .conftest import ROOT

SAMPLE_SIZE = 24
SAMPLE_SEED = 26


def _suite():
    path = ROOT / "benchmarks" / "hostile_suite.py"
    spec = importlib.util.spec_from_file_location("hostile_suite", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_the_suite_has_at_least_800_cases_in_every_category():
    suite = _suite()
    cases = suite.all_cases()
    assert len(cases) >= 800
    assert len({c.name for c in cases}) == len(cases)
    categories = {c.category for c in cases}
    assert categories >= {
        "budget",
        "env",
        "tolerance",
        "nul",
        "type",
        "absurd",
        "plan",
        "journal",
        "output",
        "cache",
        "model",
        "payload",
    }


def test_every_budget_limit_is_exercised():
    """Each limit of stratopt.budget appears in a case: its field beyond it, or its variable."""
    from stratopt import budget

    suite = _suite()
    text = " ".join(c.name for c in suite.all_cases())
    for name in budget.LIMITS:
        assert f"STRATOPT_{name}" in text


def test_the_judge_sees_a_touched_file_and_a_traceback(tmp_path):
    """The checks of the suite can fail: a changed sentinel file and a traceback are failures."""
    suite = _suite()
    (tmp_path / "a.txt").write_text("a", encoding="utf-8")
    case = suite.Case("judge", "judge", ["check"], writes=())
    skip = suite._skipper(case)
    before = suite.snapshot(tmp_path, skip)
    (tmp_path / "a.txt").write_text("b", encoding="utf-8")
    (tmp_path / "new").mkdir()
    touched = suite._diff(before, suite.snapshot(tmp_path, skip))
    assert touched == ["a.txt", "new"]
    outcome = suite.Outcome(case, 1, 0.5, 1, suite.TRACEBACK, touched, [], False)
    assert {"exit 1", "traceback"} <= set(outcome.failures)


@pytest.mark.slow
def test_a_seeded_sample_of_the_hostile_suite_passes():
    suite = _suite()
    cases = suite.sample(suite.all_cases(), SAMPLE_SIZE, SAMPLE_SEED)
    report = suite.run_suite(cases)
    assert len(report.outcomes) == SAMPLE_SIZE
    for outcome in report.outcomes:
        problems = [f for f in outcome.failures if " s > " not in f]  # time: measured only
        assert problems == [], (outcome.case.name, problems, outcome.output[-800:])
    assert report.outside_touched == []
    assert report.markers == []
    assert {o.code for o in report.outcomes} & {0, 2} == {0, 2}  # some accepted, some refused
