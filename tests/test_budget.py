"""The resource budget (issue 26, item 2): one config line no longer exhausts memory.

Each reproduction of the issue runs the real command in a subprocess with a timeout and must
exit 2 before any work, with one message that names the limit of
:mod:`stratopt.budget` and no traceback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from stratopt import budget
from stratopt.errors import EXIT_BAD_INPUT

from .conftest import CONFIGS, PROBLEMS

TIMEOUT_SECONDS = 60.0
"""The subprocess is killed after this (a hang fails the test instead of the suite)."""


def _dump(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _unicycle(tmp: Path, **sections) -> Path:
    data = {
        "name": "budget",
        "problem": str(PROBLEMS / "unicycle.yaml"),
        "start": {"x": 0, "y": 0, "th": 0},
        "waypoints": [{"x": 0, "y": 1, "th": 0}],
        **sections,
    }
    return _dump(tmp / "run.yaml", data)


def _compare(tmp: Path, **options) -> Path:
    data = yaml.safe_load((CONFIGS / "compare" / "unicycle.yaml").read_text(encoding="utf-8"))
    data["problem"] = str(PROBLEMS / "unicycle.yaml")
    data["compare"] = {**data["compare"], **options}
    return _dump(tmp / "compare.yaml", data)


def _relocation(tmp: Path, config: str, **options) -> Path:
    data = yaml.safe_load((CONFIGS / config).read_text(encoding="utf-8"))
    data["problem"] = str((CONFIGS / data["problem"]).resolve())
    data["options"] = {**data["options"], **options}
    return _dump(tmp / "relocation.yaml", data)


def _terrain(tmp: Path, vertices: int) -> Path:
    problem = yaml.safe_load((PROBLEMS / "stair_two_steps.yaml").read_text(encoding="utf-8"))
    profile = [[round(k * 0.002, 6), 0.0 if k % 2 else 1e-4] for k in range(vertices - 1)]
    problem["manipulation"]["terrain"] = {"profile": [*profile, [20, 0]]}
    problem_path = _dump(tmp / "terrain_problem.yaml", problem)
    run = yaml.safe_load((CONFIGS / "stair_two_steps.yaml").read_text(encoding="utf-8"))
    run["problem"] = str(problem_path)
    return _dump(tmp / "terrain.yaml", run)


def _big_model(tmp: Path, states: int, inputs: int) -> Path:
    names = [f"x{i}" for i in range(states)]
    dynamics = {s: f"u{i % inputs}" for i, s in enumerate(names)}
    data = {
        "name": "big",
        "states": names,
        "inputs": [f"u{j}" for j in range(inputs)],
        "dynamics": dynamics,
    }
    return _dump(tmp / "big.yaml", data)


def _many_strata(tmp: Path, contacts: int) -> Path:
    """2**contacts strata (every subset of legs down), written compactly (flow style)."""
    states = ["x", "y", *(f"h{i}" for i in range(contacts))]
    lines = [
        "name: many",
        f"states: {json.dumps(states)}",
        'inputs: ["v", "w"]',
        "contacts: " + json.dumps({f"c{i}": f"h{i}" for i in range(contacts)}),
        "strata:",
    ]
    for mask in range(2**contacts):
        down = [i for i in range(contacts) if mask >> i & 1]
        dynamics = {"x": "v", "y": "w"}
        dynamics.update({f"h{i}": "v" for i in range(contacts) if i not in down})
        body = {"contacts": [f"c{i}" for i in down], "dynamics": dynamics}
        lines.append(f"  S{mask}: {json.dumps(body, separators=(',', ':'))}")
    path = tmp / "strata.yaml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# (id, builder of the command's arguments from tmp_path, limit names expected in the message)
CASES = [
    (
        "refine_intervals_per_segment_1e6",
        lambda t: [
            "solve",
            _unicycle(t, refine={"enabled": True, "intervals_per_segment": 1_000_000}),
        ],
        ["MAX_INTERVALS_PER_SEGMENT"],
    ),
    (
        "segmenter_initial_distance_1e-300",
        lambda t: [
            "solve",
            _unicycle(t, segmenter={"step_rule": True, "initial_distance": 1.0e-300}),
        ],
        ["MAX_STEP_RULE_POINTS"],
    ),
    (
        "relocation_palm_order_50",
        lambda t: ["solve", _relocation(t, "stair_climb.yaml", palm_order=50)],
        ["MAX_PALM_ORDER"],
    ),
    (
        "terrain_profile_5000_vertices",
        lambda t: ["solve", _terrain(t, 5000)],
        ["MAX_TERRAIN_VERTICES"],
    ),
    (
        "terrain_profile_20_vertices_strata",
        lambda t: ["solve", _terrain(t, 20)],
        ["MAX_GENERATED_STRATA"],
    ),
    (
        "compare_reference_intervals_1e9",
        lambda t: ["compare", _compare(t, reference_intervals=1_000_000_000)],
        ["MAX_REFERENCE_INTERVALS"],
    ),
    (
        "compare_goals_option_1e9",
        lambda t: ["compare", _compare(t), "--goals", "1000000000"],
        ["MAX_COMPARE_GOALS"],
    ),
    (
        "compare_goals_key_1e9",
        lambda t: ["compare", _compare(t, goals=1_000_000_000)],
        ["MAX_COMPARE_GOALS"],
    ),
    (
        "corner_probes_1e6",
        lambda t: ["solve", _relocation(t, "regrasp.yaml", corner_probes=1_000_000)],
        ["MAX_CORNER_PROBES"],
    ),
    (
        "planner_tolerance_1e-300_max_iterations_1e9",
        lambda t: [
            "solve",
            _unicycle(t, planner={"tolerance": 1e-300, "max_iterations": 1_000_000_000}),
        ],
        ["MIN_TOLERANCE", "MAX_ITERATIONS"],
    ),
    (
        "refine_coarse_mesh_1e9",
        lambda t: ["solve", _unicycle(t, refine={"enabled": True, "coarse_mesh": 1_000_000_000})],
        ["MAX_COARSE_MESH"],
    ),
    (
        "compare_reference_starts_1e6",
        lambda t: ["compare", _compare(t, reference_starts=1_000_000)],
        ["MAX_REFERENCE_STARTS"],
    ),
    (
        "check_60_states_60_inputs",
        lambda t: ["check", _big_model(t, 60, 60)],
        ["MAX_STATES", "MAX_INPUTS"],
    ),
    (
        "check_4096_strata",  # about 12 YAML nodes a stratum: the reader's node budget first
        lambda t: ["check", _many_strata(t, 12)],
        ["MAX_YAML_NODES"],
    ),
    (
        "refine_max_iterations_10_400",  # reached CasADi as an argument it cannot convert
        lambda t: ["solve", _unicycle(t, refine={"enabled": True, "max_iterations": 10**400})],
        ["MAX_NLP_ITERATIONS"],
    ),
    (
        "check_300_parameters",  # 5000 took 123 s to refuse an unknown name
        lambda t: [
            "check",
            _dump(
                t / "p.yaml",
                {
                    "name": "params",
                    "states": ["x", "y"],
                    "inputs": ["v", "w"],
                    "parameters": {f"p{i}": 1.0 for i in range(300)},
                    "dynamics": {"x": "v", "y": "w"},
                },
            ),
        ],
        ["MAX_PARAMETERS"],
    ),
    (
        "waypoints_20000",  # 80,000 YAML nodes: 14.6 s to build before the count refused them
        lambda t: [
            "solve",
            _unicycle(t, waypoints=[[0, k * 1e-5, 0] for k in range(20_000)]),
        ],
        ["MAX_YAML_NODES"],
    ),
    (
        "check_64_strata",
        lambda t: ["check", _many_strata(t, 6)],
        ["MAX_STRATA"],
    ),
    (
        "check_16_states_6_inputs_order_3",  # the combined budget of brackets x states^2
        lambda t: ["check", _big_model(t, 16, 6)],
        ["MAX_BRACKET_DERIVATIVES"],
    ),
    (
        "waypoints_2000",
        lambda t: [
            "solve",
            _dump(
                t / "run.yaml",
                {
                    "name": "budget",
                    "problem": str(PROBLEMS / "unicycle.yaml"),
                    "start": {"x": 0, "y": 0, "th": 0},
                    "waypoints": [{"x": 0, "y": k * 1e-3, "th": 0} for k in range(2000)],
                },
            ),
        ],
        ["MAX_WAYPOINTS"],
    ),
]


def run_stratopt(args, tmp: Path, env: dict[str, str] | None = None):
    """``python -m stratopt ARGS`` in ``tmp``: exit code, stderr and wall time."""
    start = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-m", "stratopt", *map(str, args)],
        cwd=tmp,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_SECONDS,
        env={**os.environ, **(env or {})},
        check=False,
    )
    return result.returncode, result.stdout + result.stderr, time.perf_counter() - start


@pytest.mark.parametrize(("build", "limits"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_one_line_is_refused_with_the_limit_named(tmp_path, build, limits):
    args = build(tmp_path)
    args += ["-o", tmp_path / "out"] if args[0] in ("solve", "compare") else []
    code, output, _elapsed = run_stratopt(args, tmp_path)
    assert code == EXIT_BAD_INPUT, output[-2000:]
    assert "Traceback" not in output and "internal error" not in output, output[-2000:]
    for name in limits:
        assert name in output, (name, output[-2000:])
        assert name in budget.LIMITS
    assert "budget" in output
    assert not (tmp_path / "out").exists()  # refused before any work (no timing asserted:
    # the 10 s target is a benchmark's, measured in the closing note; TIMEOUT_SECONDS guards)


def test_the_file_line_and_field_are_named(tmp_path):
    path = _unicycle(tmp_path, refine={"enabled": True, "intervals_per_segment": 1_000_000})
    code, output, _ = run_stratopt(["solve", path, "-o", tmp_path / "out"], tmp_path)
    assert code == EXIT_BAD_INPUT
    line = next(ln for ln in output.splitlines() if ln.startswith("error:"))
    assert f"{path}:" in line and "refine.intervals_per_segment" in line
    assert "must be at most 64" in line and "STRATOPT_MAX_INTERVALS_PER_SEGMENT" in line


def test_a_raisable_limit_is_raised_by_its_environment_variable(tmp_path):
    """STRATOPT_MAX_STATES lets the 60-state model past the state limit; the input limit, a
    separate variable, still refuses it."""
    path = _big_model(tmp_path, 60, 60)
    code, output, _ = run_stratopt(["check", path], tmp_path, {"STRATOPT_MAX_STATES": "64"})
    assert code == EXIT_BAD_INPUT
    assert "MAX_INPUTS" in output and "60 states" not in output


def test_a_bad_environment_variable_is_bad_input(tmp_path):
    path = _big_model(tmp_path, 2, 2)
    code, output, _ = run_stratopt(["check", path], tmp_path, {"STRATOPT_MAX_STATES": "many"})
    assert code == EXIT_BAD_INPUT and "Traceback" not in output
    assert "STRATOPT_MAX_STATES='many'" in output


def test_every_limit_has_a_reason_and_a_measurement():
    assert len(budget.LIMITS) >= 19
    for name, limit in budget.LIMITS.items():
        assert limit.name == name and getattr(budget, name) is limit
        assert limit.reason and limit.measured and limit.default > 0
        assert name.startswith(("MAX_", "MIN_"))
        assert f"`{name}`" in budget.table()


def test_the_refinement_api_checks_the_same_limits():
    from stratopt.refine import RefinementOptions
    from stratopt.refine.options import RefineInputError

    with pytest.raises(RefineInputError, match="MAX_INTERVALS_PER_SEGMENT"):
        RefinementOptions(intervals_per_segment=1_000_000)
    with pytest.raises(RefineInputError, match="MAX_COARSE_MESH"):
        RefinementOptions(coarse_mesh=1_000_000_000)


def test_the_committed_configs_are_within_the_budget():
    """The limits leave every committed run config as it is."""
    from stratopt.config import ConfigError, load_run

    for path in sorted(CONFIGS.glob("*.yaml")):
        if "manipulation" in path.read_text(encoding="utf-8"):
            continue
        try:
            load_run(path)
        except ConfigError as exc:  # relocation configs are loaded by their own loader
            assert "budget" not in str(exc), (path, exc)
