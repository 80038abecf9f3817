"""Sweeps: expansion and ids, process pool and Dask, resume, interruption, errors as rows."""

from __future__ import annotations

import csv
import io
import json
import logging
from pathlib import Path

import pytest

from stratopt.config import ConfigError, load_run
from stratopt.sweep import case_id_of, load_sweep, parse_parameter_path, run_sweep
from stratopt.sweep.runner import (
    CASES_DIRECTORY,
    PLAN_FILE,
    ROW_FILE,
    STATUS_FAILED,
    STATUS_INTERRUPTED,
    STATUS_OK,
)
from stratopt.sweep.table import TIME_COLUMNS
from tests.conftest import CONFIGS

UNICYCLE = CONFIGS / "unicycle.yaml"
GOALS = "goals: {count: %d, seed: 3, radius: 0.3, waypoint: 0, states: [x, y]}\n"
WORKERS = 2


def write_sweep(directory: Path, body: str, name: str = "sweep_test") -> Path:
    """A sweep file over the bundled unicycle config; ``body`` is the rest of the YAML."""
    path = directory / f"{name}.yaml"
    path.write_text(
        f"name: {name}\nbase: {UNICYCLE}\noutput: {directory / 'out'}\n" + body, encoding="utf-8"
    )
    return path


def table_without_times(path: Path) -> list[dict[str, str]]:
    rows = list(csv.DictReader(io.StringIO(path.read_text(encoding="utf-8"))))
    for row in rows:
        for column in TIME_COLUMNS:
            row.pop(column)
    return rows


# -- expansion ----------------------------------------------------------------------------------


def test_parse_parameter_path() -> None:
    assert parse_parameter_path("waypoints[0].x") == ("waypoints", 0, "x")
    assert parse_parameter_path("planner.order") == ("planner", "order")
    assert parse_parameter_path("refine.duration_bounds[1]") == ("refine", "duration_bounds", 1)
    with pytest.raises(ValueError, match="invalid parameter path"):
        parse_parameter_path("planner..order")


def test_case_id_is_a_stable_hash_of_the_values() -> None:
    one = ((("planner", "order"), 2), (("waypoints", 0, "x"), 0.5))
    assert case_id_of(one) == case_id_of(tuple(reversed(one)))
    assert case_id_of(one) != case_id_of(((("planner", "order"), 3), one[1]))
    # The id must not change between versions: finished cases are found by it.
    assert case_id_of(((("planner", "order"), 2),)) == "75f37964cc41"


@pytest.mark.parametrize(
    ("mode", "body", "count"),
    [
        ("grid", "  planner.order: [2, 3]\n  planner.tolerance: [1.0e-6, 1.0e-9, 1.0e-12]\n", 6),
        ("zip", "  planner.order: [2, 3, 4]\n  planner.tolerance: [1.0e-6, 1.0e-9, 1.0e-12]\n", 3),
        ("grid", "  planner.order: [2, 3]\n" + GOALS % 4, 8),
    ],
)
def test_expansion_is_deterministic(tmp_path: Path, mode: str, body: str, count: int) -> None:
    path = write_sweep(tmp_path, f"mode: {mode}\nparameters:\n" + body)
    first, second = load_sweep(path), load_sweep(path)
    ids = [c.case_id for c in first.cases]
    assert len(ids) == count == len(set(ids))
    assert ids == [c.case_id for c in second.cases]
    assert [c.data for c in first.cases] == [c.data for c in second.cases]
    # Every case is a valid run config carrying its values.
    for case in first.cases:
        run = first.build(case)
        assert run.planner.order == case.parameters["planner.order"]


def test_grid_ids_do_not_depend_on_key_order(tmp_path: Path) -> None:
    a = write_sweep(
        tmp_path, "parameters:\n  planner.order: [2, 3]\n  gait.lift_height: [0.1, 0.2]\n", "a"
    )
    b = write_sweep(
        tmp_path, "parameters:\n  gait.lift_height: [0.1, 0.2]\n  planner.order: [2, 3]\n", "b"
    )
    assert {c.case_id for c in load_sweep(a).cases} == {c.case_id for c in load_sweep(b).cases}


def test_goals_and_problem_parameters_reach_the_run(tmp_path: Path) -> None:
    sweep = tmp_path / "hex.yaml"
    sweep.write_text(
        f"name: hex\nbase: {CONFIGS / 'sweeps' / 'hexapod_short.yaml'}\n"
        "parameters:\n  problem_parameters.l: [0.3, 0.7]\n"
        "goals: {count: 2, seed: 0, radius: 0.1, waypoint: 1, states: [x]}\n",
        encoding="utf-8",
    )
    spec = load_sweep(sweep)
    base = load_run(CONFIGS / "sweeps" / "hexapod_short.yaml")
    for case in spec.cases:
        run = spec.build(case)
        assert run.problem.parameters["l"] == case.parameters["problem_parameters.l"]
        x = run.waypoints[1].state[0]
        assert x == case.parameters["waypoints[1].x"]
        assert abs(x - base.waypoints[1].state[0]) <= 0.1
        assert run.waypoints[1].state[1:] == base.waypoints[1].state[1:]


@pytest.mark.parametrize(
    ("line", "text", "reason"),
    [
        (5, "  planr.order: [2]\n", "unknown run-config key 'planr'"),
        (5, "  planner.ordr: [2]\n", "unknown option 'ordr' of planner"),
        (5, "  problem_parameters.q: [1.0]\n", "unknown problem parameter 'q'"),
        (5, "  waypoints[3].x: [1.0]\n", "waypoint index 3 out of range"),
        (5, "  waypoints[0].z: [1.0]\n", "unknown state 'z'"),
        (5, "  output.directory: [a]\n", "'output' is set by the sweep"),
        (6, "  planner.order: [2]\n  planner.order[0]: [2]\n", "no entry"),
    ],
)
def test_bad_parameter_path_names_sweep_file_and_line(
    tmp_path: Path, line: int, text: str, reason: str
) -> None:
    path = write_sweep(tmp_path, "parameters:\n" + text)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert info.value.file == str(path)
    assert info.value.line == line
    assert reason in info.value.reason


def test_zip_needs_equal_lengths(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path, "mode: zip\nparameters:\n  planner.order: [2, 3]\n  gait.lift_height: [0.1]\n"
    )
    with pytest.raises(ConfigError, match="equal length") as info:
        load_sweep(path)
    assert info.value.line == 4


# -- execution ----------------------------------------------------------------------------------

#: order 1: not controllable; order 9: rejected by the run schema; order 2: converges.
MIXED = "parameters:\n  planner.order: [1, 2, 9]\n" + GOALS % 2


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory: pytest.TempPathFactory):
    directory = tmp_path_factory.mktemp("pool")
    path = write_sweep(directory, MIXED)
    calls: list[tuple[int, int]] = []
    result = run_sweep(path, workers=WORKERS, progress=lambda d, t, _row: calls.append((d, t)))
    return path, result, calls


def test_pool_writes_every_row_and_failures_are_rows(pool_sweep) -> None:
    path, result, calls = pool_sweep
    assert result.status == STATUS_FAILED
    assert (result.ran, result.skipped, result.failed, len(result.rows)) == (6, 0, 4, 6)
    assert sorted(calls) == [(k, 6) for k in range(1, 7)]
    statuses = {}
    for row in result.rows:
        statuses.setdefault(row.parameters["planner.order"], set()).add(row.status)
    assert statuses == {1: {"not_controllable"}, 2: {"converged"}, 9: {"bad_input"}}
    bad = next(r for r in result.rows if r.status == "bad_input")
    # The value's line in the sweep file (planner.order is on line 5).
    assert bad.message.startswith(f"{path}:5: parameters.planner.order[2]:")
    table = table_without_times(result.csv_path)
    assert [r["case_id"] for r in table] == [r.case_id for r in result.rows]
    assert [r["planner.order"] for r in table] == ["1", "1", "2", "2", "9", "9"]
    markdown = result.table_path.read_text(encoding="utf-8")
    assert all(r.case_id in markdown for r in result.rows)
    for row in result.rows:
        case_dir = result.output / CASES_DIRECTORY / row.case_id
        assert json.loads((case_dir / ROW_FILE).read_text())["status"] == row.status
        assert (case_dir / PLAN_FILE).is_file() == row.converged
    # A converged case's config.yaml reproduces it as a normal run config.
    good = next(r for r in result.rows if r.converged)
    run = load_run(result.output / CASES_DIRECTORY / good.case_id / "config.yaml")
    assert run.planner.order == 2


def test_rerun_skips_finished_cases(pool_sweep) -> None:
    path, first, _ = pool_sweep
    again = run_sweep(path, workers=WORKERS)
    assert (again.skipped, again.ran) == (2, 4)  # cases that raised are tried again
    assert table_without_times(again.csv_path) == table_without_times(first.csv_path)


def test_dask_local_cluster_gives_the_same_table(pool_sweep, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    path, pooled, _ = pool_sweep
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as cluster:
        result = run_sweep(path, scheduler=cluster.scheduler_address, output=tmp_path / "dask")
    assert result.ran == 6
    assert table_without_times(result.csv_path) == table_without_times(pooled.csv_path)


def _kill_one_worker() -> None:
    """Kill a pool worker (forked by the fork server, or spawned by this process)."""
    import psutil

    from stratopt.sweep.runner import START_METHOD

    children = psutil.Process().children()
    if START_METHOD == "forkserver":
        workers = [w for child in children for w in child.children()]
    else:
        workers = [c for c in children if "spawn_main" in " ".join(c.cmdline())]
    workers[0].kill()


class InterruptError(Exception):
    """Stands for a Ctrl-C in the middle of a sweep."""


@pytest.mark.parametrize("how", ["raise", "kill"])
def test_interrupted_sweep_keeps_finished_cases(tmp_path: Path, how: str) -> None:
    pytest.importorskip("psutil")
    path = write_sweep(tmp_path, "parameters:\n  planner.order: [2]\n" + GOALS % 5)

    def interrupt(done: int, total: int, _row) -> None:
        if done == 1:
            if how == "raise":
                raise InterruptError
            _kill_one_worker()

    if how == "raise":
        with pytest.raises(InterruptError):
            run_sweep(path, workers=1, progress=interrupt)
    else:
        broken = run_sweep(path, workers=WORKERS, progress=interrupt)
        assert broken.status == STATUS_INTERRUPTED
        assert broken.pending > 0
    cases = tmp_path / "out" / CASES_DIRECTORY
    finished = [
        d for d in cases.iterdir() if (d / PLAN_FILE).is_file() and (d / ROW_FILE).is_file()
    ]
    assert 1 <= len(finished) < 5
    assert not [d for d in cases.iterdir() if d.name.startswith(".")]  # no half-written case
    rows = table_without_times(tmp_path / "out" / "table.csv")
    assert {r["case_id"] for r in rows} == {d.name for d in finished}
    rest = run_sweep(path, workers=WORKERS)
    assert rest.status == STATUS_OK
    assert (rest.skipped, rest.ran) == (len(finished), 5 - len(finished))
    assert len(table_without_times(rest.csv_path)) == 5
