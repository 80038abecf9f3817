"""The bundled examples: the robots of ``problems/`` and the runs of ``configs/``, found by name.

An installed stratopt carries the repository's ``problems/`` and ``configs/`` folders (the wheel
copies them into ``stratopt/bundled/``, see ``setup.py``), so that ``stratopt.load_problem("hexapod")``,
``stratopt.load_run("hexapod_constant")`` and ``stratopt solve hexapod_constant`` work from any
directory, in a clone (editable install) as in a wheel. The two folders keep their layout, so
that a config's relative ``problem: ../problems/hexapod.yaml`` names the bundled problem.

A name is the file's path below its folder without ``.yaml``: ``hexapod``, ``unicycle_timed``,
``compare/unicycle``, ``sweeps/unicycle_order_goals``. A path that exists always wins over a
name (:func:`resolve`), so a file ``./hexapod`` is read as that file.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Literal

from stratopt.errors import EXIT_BAD_INPUT, StratoptError

__all__ = [
    "EXAMPLE_KINDS",
    "ExampleNotFoundError",
    "example_names",
    "example_path",
    "examples_root",
    "resolve",
]

ExampleKind = Literal["problems", "configs"]
EXAMPLE_KINDS: tuple[ExampleKind, ...] = ("problems", "configs")
"""The bundled folders: problem files (robots and strata) and run configs."""
EXAMPLE_SUFFIX = ".yaml"
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)?")
"""What can be an example name: one or two path parts of letters, digits, ``_ . -``."""
_PACKAGE_FOLDER = "bundled"
"""The folder of an installed wheel (``stratopt/bundled/{problems,configs}``)."""


class ExampleNotFoundError(StratoptError):
    """Neither a file of that path nor a bundled example of that name exists."""

    exit_code = EXIT_BAD_INPUT


def examples_root() -> Path | None:
    """The folder that holds ``problems/`` and ``configs/``: the package's ``bundled/`` in a
    wheel, the repository root in a clone (an editable install); ``None`` when neither holds
    them (a wheel built without its examples)."""
    package = Path(__file__).resolve().parent
    for root in (package / _PACKAGE_FOLDER, package.parent):
        if all((root / kind).is_dir() for kind in EXAMPLE_KINDS):
            return root
    return None


def example_names(kind: ExampleKind) -> list[str]:
    """The sorted names of the bundled examples of one kind (``[]`` without a bundle)."""
    root = examples_root()
    if root is None:
        return []
    folder = root / kind
    return sorted(
        path.relative_to(folder).with_suffix("").as_posix()
        for path in folder.rglob(f"*{EXAMPLE_SUFFIX}")
        if path.is_file()
    )


def example_path(name: str, kind: ExampleKind) -> Path:
    """The file of the bundled example ``name`` of one kind.

    Raises
    ------
    ExampleNotFoundError
        There is no such example; the message lists the names there are.
    """
    root = examples_root()
    stem = name.removesuffix(EXAMPLE_SUFFIX)
    if root is not None and _NAME.fullmatch(stem):  # no part starts with ".": no ".."
        path = root / kind / f"{stem}{EXAMPLE_SUFFIX}"
        if path.is_file():
            return path
    raise ExampleNotFoundError(_not_found(name, kind))


def resolve(source: str | os.PathLike[str], kind: ExampleKind) -> Path:
    """A path to read: ``source`` itself when it names an existing file, otherwise the bundled
    example of that name, otherwise ``source`` again when it has a file's suffix (``.yaml``,
    ``.yml``: the loader then reports the missing file with its path).

    Raises
    ------
    ExampleNotFoundError
        ``source`` has no file suffix and is neither an existing file nor a bundled example's
        name; the message lists the bundled names.
    """
    path = Path(source)
    if path.exists():
        return path
    try:
        return example_path(str(source), kind)
    except ExampleNotFoundError:
        if path.suffix in {".yaml", ".yml"}:
            return path
        raise


def _not_found(name: str, kind: ExampleKind) -> str:
    names = example_names(kind)
    what = "problem" if kind == "problems" else "run config"
    if not names:
        return f"{name}: no such file, and this installation bundles no examples"
    return f"{name}: no such file, nor a bundled {what}; the bundled ones are: {', '.join(names)}"
