"""Shared fixtures: paths of the bundled problems and configs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest_plugins = ["tests.manipulation_fixtures"]
"""Session fixtures of the finger-relocation demos (each solved once per test run)."""

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
CONFIGS = ROOT / "configs"
CLI_TIMEOUT = 900
"""Seconds allowed for one command run by a test (the relocation demos take about a minute)."""


def run_cli(
    *args: str, cwd: Path | None = None, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run ``python -m stratopt ARGS`` in a subprocess (from the repository root by default)."""
    return subprocess.run(
        [sys.executable, "-m", "stratopt", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        env=env,
        timeout=CLI_TIMEOUT,
        check=False,
    )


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
