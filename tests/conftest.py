"""Shared fixtures: paths of the bundled problems and configs."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
CONFIGS = ROOT / "configs"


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
