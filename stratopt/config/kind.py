"""Which loader a YAML file needs: the stratified-problem schema or the manipulation schema.

A problem file with a top-level ``manipulation:`` section describes fingers, surfaces and obstacles
(:mod:`stratopt.config.relocation`); every other problem uses :func:`stratopt.config.load_problem`.
Unreadable files are reported by the real loaders, so these peeks never raise; they read through
the same bounded loader (:func:`stratopt.config.yaml_positions.load_yaml`: size, regular files,
aliases, nesting), so a peek cannot hang or fail where the loader would report an error.
"""

from __future__ import annotations

from pathlib import Path

from stratopt.config.errors import ConfigError
from stratopt.config.yaml_positions import load_yaml

MANIPULATION_KEY = "manipulation"
DEFAULT_MANIPULATION_KIND = "surfaces"
"""``manipulation.kind`` when the problem does not say (model A, the multi-surface model)."""


def _peek(path: Path) -> dict | None:
    try:
        return load_yaml(path).data
    except ConfigError:
        return None


def is_manipulation_problem(path: str | Path) -> bool:
    """True when the problem file has a top-level ``manipulation:`` section."""
    data = _peek(Path(path))
    return bool(data) and MANIPULATION_KEY in data


def run_config_problem(path: str | Path) -> str | None:
    """The ``problem:`` a run config names, when ``path`` is a run config rather than a problem
    file (it has a ``problem:`` key and no ``states:``); else ``None``."""
    data = _peek(Path(path))
    if not data or "states" in data or not isinstance(data.get("problem"), str):
        return None
    return data["problem"]


def is_relocation_run(path: str | Path) -> bool:
    """True when a run config names a manipulation problem (a finger-relocation run)."""
    data = _peek(Path(path))
    if not data or not isinstance(data.get("problem"), str) or "\x00" in data["problem"]:
        return False  # not a path: the run's own loader says so, naming the line
    return is_manipulation_problem(Path(path).parent / data["problem"])
