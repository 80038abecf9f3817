"""Shared fixtures: paths of the bundled problems and configs."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest_plugins = ["tests.manipulation_fixtures"]
"""Session fixtures of the finger-relocation demos (each solved once per test run)."""

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
CONFIGS = ROOT / "configs"
CLI_TIMEOUT = 900
"""Seconds allowed for one command run by a test (the relocation demos take about a minute)."""


def run_cli_subprocess(
    *args: str, cwd: Path | None = None, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run ``python -m stratopt ARGS`` in a subprocess (from the repository root by default).

    For the end-to-end tests that need a process of their own: the disk cache across processes,
    progress on a terminal, signals, start-up without heavy imports.
    """
    return subprocess.run(
        [sys.executable, "-m", "stratopt", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        env=env,
        timeout=CLI_TIMEOUT,
        check=False,
    )


@contextlib.contextmanager
def _process_state(cwd: Path, env: dict[str, str] | None) -> Iterator[None]:
    """Working directory, environment and ``sys.argv`` as a subprocess would have them; restored."""
    saved_cwd, saved_env, saved_argv = os.getcwd(), dict(os.environ), list(sys.argv)
    try:
        os.chdir(cwd)
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        yield
    finally:
        os.chdir(saved_cwd)
        os.environ.clear()
        os.environ.update(saved_env)
        sys.argv[:] = saved_argv


def run_cli(
    *args: str, cwd: Path | None = None, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run the command line ``stratopt ARGS`` in this process, as ``python -m stratopt`` would.

    The same entry point (:func:`stratopt.cli.main`) with ``sys.argv``, the working directory
    (the repository root by default) and the environment set as for a subprocess, standard output
    and error captured as text and the exit code taken from its ``SystemExit``. It skips the
    interpreter start and the imports (about 1.5 s a command); :func:`run_cli_subprocess` keeps a
    process of its own where a test needs one.
    """
    from stratopt import cli

    out, err = io.StringIO(), io.StringIO()
    argv = ["stratopt", *args]
    code = 0
    with (
        _process_state(cwd or ROOT, env),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
    ):
        sys.argv[:] = argv
        try:
            cli.main()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (1 if exc.code else 0)
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


SLOW_LIST = Path(__file__).with_name("slow_tests.txt")
"""Tests measured to take long (tools/slow_tests.py writes it): marked ``slow`` below."""


def slow_tests() -> set[str]:
    """Node ids (``tests/f.py::test_x[params]``) listed in :data:`SLOW_LIST`."""
    rows = (ln.split(None, 1) for ln in SLOW_LIST.read_text().splitlines() if ln[:1] != "#")
    return {row[1].strip() for row in rows if len(row) == 2}


def pytest_collection_modifyitems(config, items) -> None:
    """Mark the tests of :data:`SLOW_LIST` ``slow`` (the CI's run at the lowest releases
    deselects them; the README's full run keeps them). The order stays the collection's: the
    slow tests sorted first gave no clear gain (the whole suite, one run each: 600 s against
    686 s in the working venv, 703 s against 550 s in the CI preview, where the two workers
    then run the tests that start processes of their own at the same time)."""
    if str(ROOT / "tools") not in sys.path:
        sys.path.insert(0, str(ROOT / "tools"))
    from slow_tests import node_id_of

    listed = slow_tests()
    for item in items:
        if node_id_of(item.nodeid) in listed:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True, scope="session")
def _private_stratopt_cache(tmp_path_factory):
    """Every test (and every process it starts) uses a private stratopt cache, never the user's."""
    patch = pytest.MonkeyPatch()
    patch.setenv("STRATOPT_CACHE_DIR", str(tmp_path_factory.mktemp("stratopt-cache")))
    yield
    patch.undo()


@pytest.fixture
def problems_dir() -> Path:
    return PROBLEMS


def write_run(tmp_path: Path, problem: str, start, waypoints, **sections) -> Path:
    """Write a run config into tmp_path that points at a bundled problem; return its path."""
    import yaml

    data = {
        "name": sections.pop("name", "test_run"),
        "problem": str(PROBLEMS / f"{problem}.yaml"),
        "start": list(map(float, start)),
        "waypoints": [list(map(float, w)) for w in waypoints],
    }
    data.update(sections)
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclasses.dataclass
class SeededComparison:
    """A comparison config's run, system, planner setup, start and seeded goals (the goals
    ``stratopt compare`` solves), for tests of the refinement on those goals."""

    run: object
    system: object
    setup: object
    x0: object
    goals: list

    def ls_plan(self, k: int) -> tuple[object, list, list]:
        """Goal ``k``'s iterated LS result, its plan and its one described waypoint (the warm
        start ``stratopt compare`` refines where LS converged)."""
        from stratopt.plan import PlanWaypoint

        goal = self.goals[k]
        planner = self.run.planner
        res = self.setup.planner.solve(
            self.x0, goal, self.setup.executor, planner.tolerance, planner.max_iterations
        )
        plan = list(res.segments)
        return res, plan, [PlanWaypoint(list(goal), None, "described", 0, len(plan))]


def seeded_comparison(config: str, seed: int | None = None) -> SeededComparison:
    """:class:`SeededComparison` of ``configs/compare/<config>.yaml`` (``seed`` overrides
    ``compare.seed``)."""
    import numpy as np

    from stratopt.compare.runner import sample_goals
    from stratopt.config import load_run
    from stratopt.pipeline import build_planner, build_system

    run = load_run(CONFIGS / "compare" / f"{config}.yaml")
    if seed is not None:
        run = dataclasses.replace(run, compare=run.compare.model_copy(update={"seed": seed}))
    system, _ = build_system(run.problem)
    setup = build_planner(run, system)
    goals = sample_goals(run, system, setup.bottom)
    return SeededComparison(run, system, setup, np.asarray(run.start, dtype=float), goals)
