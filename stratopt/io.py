"""Atomic output: a run writes its files into a fresh directory that replaces the old one at once.

A failed or interrupted run leaves the previous results untouched and no half-written file: files
are written in a temporary sibling directory, which is renamed into place only when everything has
been written (the old directory is kept until the rename succeeded).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

FILE_MODE = 0o666
DIRECTORY_MODE = 0o777
"""Modes of a plain ``open`` / ``mkdir`` before the umask (temporary files start private)."""


def published_mode(directory: bool = False) -> int:
    """The mode a plain ``open`` (or ``mkdir``) would give under the process umask.

    :mod:`tempfile` creates files 0600 and directories 0700; outputs moved into place get this
    mode instead, so that results are as readable as any file the user writes.
    """
    mask = os.umask(0)
    os.umask(mask)
    return (DIRECTORY_MODE if directory else FILE_MODE) & ~mask


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and :func:`os.replace`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, published_mode())
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def finite_or_none(data: Any) -> Any:
    """Copy of nested data with non-finite floats replaced by None (JSON has no inf or NaN).

    Used for reports whose infinities mean "unbounded" or "undefined" (for example an acceleration
    at a velocity jump); plans themselves must stay finite and are written without it.
    """
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: finite_or_none(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [finite_or_none(v) for v in data]
    return data


def dumps_json(data: Any) -> str:
    """Deterministic JSON (sorted keys, fixed indentation, shortest round-trip floats)."""
    return json.dumps(data, indent=1, sort_keys=True, allow_nan=False) + "\n"


@contextlib.contextmanager
def atomic_directory(target: Path) -> Iterator[Path]:
    """Yield a temporary directory; on success it replaces ``target`` atomically.

    On any exception (KeyboardInterrupt included) the temporary directory is removed and ``target``
    is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"))
    try:
        os.chmod(tmp, published_mode(directory=True))
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    backup = None
    if target.exists():
        backup = target.parent / f".{target.name}.old-{os.getpid()}"
        os.replace(target, backup)
    try:
        os.replace(tmp, target)
    except BaseException:
        if backup is not None:
            os.replace(backup, target)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if backup is not None:
        shutil.rmtree(backup, ignore_errors=True)
