"""Bounded reading of the files a user hands to stratopt (YAML configs and problems, plan.json),
and the check that an output directory can be written before any work starts.

Every read goes through :func:`read_input_text`: only regular files (a device such as
``/dev/zero``, a FIFO or a socket would be read until memory runs out, or block forever), at most
:data:`MAX_YAML_BYTES` or :data:`MAX_JSON_BYTES`, UTF-8. The errors name the file and say which
limit was hit; callers turn them into their own error types (exit code 2).
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from pathlib import Path

from stratopt.errors import StratoptError

MAX_YAML_BYTES = 1 << 20
"""Largest YAML input (1 MiB). The bundled configs and problems are under 10 kB; PyYAML's pure
Python parser reads about a megabyte a second, so this bounds a parse to seconds."""
MAX_JSON_BYTES = 64 << 20
"""Largest JSON input (64 MiB). The largest committed plan.json is 1.6 MB (refined hexapod)."""
MAX_PATH_LENGTH = 4096
"""Longest path accepted (PATH_MAX on Linux); longer ones fail in the OS with ENAMETOOLONG."""


class InputFileError(StratoptError):
    """An input file cannot be read: missing, not a regular file, too large or not UTF-8.

    Attributes
    ----------
    path : str
        The file as given.
    reason : str
        What is wrong, without the file name (for callers that prefix their own location).
    """

    def __init__(self, path: str | os.PathLike, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


def check_path_length(path: str | os.PathLike, what: str = "path") -> None:
    """Raise :class:`InputFileError` when ``path`` is longer than :data:`MAX_PATH_LENGTH` or has a
    component longer than the file system allows (``os.pathconf`` NAME_MAX, 255 by default)."""
    text = os.fspath(path)
    if len(os.fsencode(text)) > MAX_PATH_LENGTH:
        raise InputFileError(
            text[:60] + "...", f"{what} is longer than {MAX_PATH_LENGTH} bytes ({len(text)})"
        )
    longest = max((len(os.fsencode(part)) for part in Path(text).parts), default=0)
    if longest > _name_max():
        raise InputFileError(
            text[:60] + "...",
            f"{what} has a component of {longest} bytes, more than the file system's {_name_max()}",
        )


def _name_max() -> int:
    try:
        return int(os.pathconf("/", "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return DEFAULT_NAME_MAX


DEFAULT_NAME_MAX = 255
"""Longest file name component when the OS does not say (ext4, XFS, APFS, NTFS)."""


def read_input_text(path: str | os.PathLike, limit: int, kind: str = "file") -> str:
    """The text of the regular file ``path``, at most ``limit`` bytes, decoded as UTF-8.

    Parameters
    ----------
    path : path-like
        The file.
    limit : int
        Largest size in bytes (:data:`MAX_YAML_BYTES`, :data:`MAX_JSON_BYTES`).
    kind : str
        What the file should be, for messages ("YAML file", "plan file").

    Raises
    ------
    InputFileError
        If the file is missing, a directory, not a regular file, larger than ``limit``, not UTF-8
        or unreadable; the message names the file.
    """
    check_path_length(path)
    p = Path(path)
    try:
        info = p.stat()
    except FileNotFoundError:
        raise InputFileError(path, "file not found") from None
    except OSError as exc:
        raise InputFileError(path, f"cannot read file: {exc.strerror}") from None
    if stat.S_ISDIR(info.st_mode):
        raise InputFileError(path, f"is a directory, expected a {kind}")
    if not stat.S_ISREG(info.st_mode):
        raise InputFileError(
            path, f"is not a regular file (a device, pipe or socket); expected a {kind}"
        )
    if info.st_size > limit:
        raise InputFileError(
            path, f"file is {info.st_size} bytes, larger than the limit of {limit} for a {kind}"
        )
    try:
        with p.open("rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputFileError(path, f"cannot read file: {exc.strerror}") from None
    if len(data) > limit:
        raise InputFileError(path, f"file grew past the limit of {limit} bytes while read")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(path, f"file is not UTF-8 text: {exc.reason}") from None


MIN_FREE_OUTPUT_BYTES = 16 << 20
"""Free space an output directory's file system must have before a run starts (16 MiB; the
largest committed results directory is 4.5 MB)."""
PROBE_BYTES = 4096
"""Bytes written (and removed) by the writability probe of an output directory."""


def check_writable_location(path: str | os.PathLike, what: str = "output directory") -> None:
    """Raise :class:`InputFileError` unless results can be written under ``path``, before any
    work starts (a read-only or full disk was found only after the whole solve ran).

    The path must be short enough (:func:`check_path_length`), must not be an existing
    non-directory, and its nearest existing ancestor must be a directory where a probe file of
    :data:`PROBE_BYTES` can be written and removed, on a file system with at least
    :data:`MIN_FREE_OUTPUT_BYTES` free.
    """
    check_path_length(path, what)
    target = Path(os.path.abspath(path))
    if target.exists() and not target.is_dir():
        raise InputFileError(path, f"{what} exists and is not a directory")
    ancestor = target
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputFileError(path, f"{what}: {ancestor} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".stratopt-probe-", dir=ancestor)
    except OSError as exc:
        raise InputFileError(
            path, f"{what} cannot be created in {ancestor}: {exc.strerror}"
        ) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(b"\0" * PROBE_BYTES)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise InputFileError(path, f"{what}: cannot write in {ancestor}: {exc.strerror}") from None
    finally:
        Path(probe).unlink(missing_ok=True)
    free = shutil.disk_usage(ancestor).free
    if free < MIN_FREE_OUTPUT_BYTES:
        raise InputFileError(
            path,
            f"{what}: only {free} bytes free on the file system of {ancestor} (at least "
            f"{MIN_FREE_OUTPUT_BYTES} needed)",
        )
