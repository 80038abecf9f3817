"""``refine.mumps_pivot_order`` (issue 16 item 4): IPOPT's MUMPS ordering, passed through, chosen
by the NLP's size when not given."""

from __future__ import annotations

import pytest

import stratopt
from stratopt.config import ConfigError
from stratopt.config.schema import RefineOptions
from stratopt.refine import nlp as nlp_module
from stratopt.refine.options import (
    MUMPS_AMD,
    MUMPS_AMD_MIN_VARIABLES,
    RefineInputError,
    RefinementOptions,
)

from .conftest import CONFIGS

IPOPT_DEFAULT_ORDER = 7
"""IPOPT's own ``mumps_pivot_order`` (automatic)."""


def test_the_ordering_is_chosen_by_size_and_overridable() -> None:
    auto = RefinementOptions()
    assert auto.pivot_order(MUMPS_AMD_MIN_VARIABLES) == MUMPS_AMD
    assert auto.pivot_order(MUMPS_AMD_MIN_VARIABLES - 1) is None  # IPOPT's default
    explicit = RefinementOptions(mumps_pivot_order=IPOPT_DEFAULT_ORDER)
    assert explicit.pivot_order(10 * MUMPS_AMD_MIN_VARIABLES) == IPOPT_DEFAULT_ORDER
    assert auto.structural_key() != explicit.structural_key()  # separate cached solvers
    for bad in (8, -1, True, 1.0):
        with pytest.raises(RefineInputError, match="mumps_pivot_order"):
            RefinementOptions(mumps_pivot_order=bad)


def test_the_run_config_field_is_validated() -> None:
    assert RefineOptions(mumps_pivot_order=0).mumps_pivot_order == 0
    assert RefineOptions().mumps_pivot_order is None
    with pytest.raises(ValueError, match="less than or equal to 7"):
        RefineOptions(mumps_pivot_order=8)


def test_the_option_reaches_ipopt(monkeypatch) -> None:
    seen: list[dict] = []
    original = nlp_module.ca.nlpsol

    def spy(name, plugin, problem, options):
        seen.append(dict(options))
        return original(name, plugin, problem, options)

    monkeypatch.setattr(nlp_module.ca, "nlpsol", spy)
    nlp_module.clear_cache()
    run = stratopt.load_run(CONFIGS / "unicycle.yaml")
    planner = stratopt.Planner(
        run,
        planner={"tolerance": 1e-2, "max_iterations": 1},
        refine={"enabled": True, "mumps_pivot_order": 0},
    )
    plan = planner.plan()
    assert plan.success
    assert seen and seen[-1]["ipopt.mumps_pivot_order"] == 0
    seen.clear()
    plan.refine(mumps_pivot_order=None)  # a small NLP: IPOPT's default ordering
    assert seen and "ipopt.mumps_pivot_order" not in seen[-1]


def test_a_bad_value_in_a_config_names_the_field(tmp_path) -> None:
    import yaml

    data = yaml.safe_load((CONFIGS / "unicycle.yaml").read_text(encoding="utf-8"))
    data["problem"] = str(CONFIGS.parent / "problems" / "unicycle.yaml")
    data["refine"] = {"enabled": True, "mumps_pivot_order": 9}
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ConfigError, match="refine.mumps_pivot_order"):
        stratopt.load_run(path)
