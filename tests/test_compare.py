"""`stratopt compare` on a small batch: every variant runs, warm refinement is exact."""

from __future__ import annotations

import dataclasses

import pytest

from stratopt.compare.report import targets, write_report
from stratopt.compare.runner import VARIANTS, run_comparison
from stratopt.config import load_run
from stratopt.pipeline import build_system

from .conftest import CONFIGS


@pytest.mark.parametrize("config", ["unicycle"])
def test_small_comparison(tmp_path, config):
    run = load_run(CONFIGS / "compare" / f"{config}.yaml")
    run = dataclasses.replace(run, compare=run.compare.model_copy(update={"goals": 2}))
    system, _ = build_system(run.problem)
    cmp = run_comparison(run, system)
    variants = {r.variant for r in cmp.results}
    assert {v for v in VARIANTS if v != "peer"} <= variants
    assert any(v.startswith("peer:") for v in variants)
    warm = cmp.of("refine_warm")
    assert len(warm) == 2 and all(r.success and r.error < 1e-9 for r in warm)
    assert all(r.success for r in cmp.of("ls_iterated"))
    # the paper's one-pass LS does not reach a non-nilpotent goal exactly
    assert not all(r.success for r in cmp.of("ls_paper"))
    text = write_report(cmp, tmp_path)
    assert "same stratum sequence" in text
    assert any("Warm-started refinement meets the end point" in t for t in targets(cmp))
