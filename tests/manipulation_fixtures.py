"""Session fixtures of the finger-relocation tests: each committed demo is solved ONCE per run.

A pytest plugin (``pytest_plugins`` in ``tests/conftest.py``). Every demo is solved in process
by the ``stratopt solve`` command itself (:func:`invoke_cli`, typer's runner), so the fixture
holds both what a CLI-level test checks (exit code, printed line, ``plan.json``, ``report.md``,
``report.html`` and the figures in the output directory) and what a planner-level test checks
(the run, the planner's result and the manipulation check of the outcome). Under ``pytest -n``
(xdist) a session fixture runs once per worker, so the tests that share a demo carry
``@pytest.mark.xdist_group`` (:data:`STAIR_GROUP`, :data:`REGRASP_GROUP`) and the suite runs with
``--dist loadgroup``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
STAIR_GROUP = "stair"
"""xdist group of the tests that share the stair demo."""
REGRASP_GROUP = "regrasp"
"""xdist group of the tests that share the regrasp demos (regrasp, simultaneous)."""


@dataclass
class CliResult:
    """What a command run in process printed and returned (the fields of a CompletedProcess)."""

    returncode: int
    stdout: str
    stderr: str
    exception: BaseException | None = None


def invoke_cli(*args: str) -> CliResult:
    """Run ``stratopt ARGS`` in this process (typer's CliRunner): no interpreter start-up.

    An exception other than the command's own exit is re-raised, so a traceback fails the test
    where a subprocess would have printed it.
    """
    from typer.testing import CliRunner

    from stratopt.cli import app

    res = CliRunner().invoke(app, list(args))
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return CliResult(res.exit_code, res.stdout, res.stderr, res.exception)


@dataclass
class SolvedDemo:
    """A demo solved by ``stratopt solve CONFIG -o DIRECTORY`` in process."""

    cli: CliResult
    directory: Path
    outcome: Any
    """What :func:`stratopt.relocation.run_relocation` returned: ``run``, ``result``, ``check``."""
    progress: list[tuple[str, int, int]]
    """Every ``progress(step, done, total)`` call of the solve, in order."""

    @property
    def triple(self) -> tuple[Any, Any, Any]:
        """``(run, result, check)`` of the solve."""
        return self.outcome.run, self.outcome.result, self.outcome.check


def solve_demo(config: Path, directory: Path) -> SolvedDemo:
    """``stratopt solve config -o directory`` in process, keeping the relocation outcome."""
    import stratopt.relocation as relocation

    outcomes: list[Any] = []
    calls: list[tuple[str, int, int]] = []
    real = relocation.run_relocation

    def keep(
        cfg: Path, output: Path | None = None, progress: Any = None, outputs: str = "all"
    ) -> Any:
        def record(step: str, done: int, total: int) -> None:
            calls.append((step, done, total))
            if progress is not None:
                progress(step, done, total)

        outcomes.append(real(cfg, output, record, outputs))
        return outcomes[-1]

    patch = pytest.MonkeyPatch()
    patch.setattr(relocation, "run_relocation", keep)
    try:
        cli = invoke_cli("solve", str(config), "-o", str(directory))
    finally:
        patch.undo()
    if len(outcomes) != 1:
        raise RuntimeError(f"solve of {config} ran {len(outcomes)} relocations: {cli.stdout}")
    return SolvedDemo(cli, directory, outcomes[0], calls)


def _solved(name: str, tmp_path_factory: pytest.TempPathFactory) -> SolvedDemo:
    return solve_demo(CONFIGS / f"{name}.yaml", tmp_path_factory.mktemp(name) / name)


@pytest.fixture(scope="session")
def stair_demo(_private_stratopt_cache, tmp_path_factory) -> SolvedDemo:
    """``configs/stair_climb.yaml`` solved once."""
    return _solved("stair_climb", tmp_path_factory)


@pytest.fixture(scope="session")
def regrasp_demo(_private_stratopt_cache, tmp_path_factory) -> SolvedDemo:
    """``configs/regrasp.yaml`` solved once."""
    return _solved("regrasp", tmp_path_factory)


@pytest.fixture(scope="session")
def regrasp_simultaneous_demo(_private_stratopt_cache, tmp_path_factory) -> SolvedDemo:
    """``configs/regrasp_simultaneous.yaml`` solved once."""
    return _solved("regrasp_simultaneous", tmp_path_factory)
