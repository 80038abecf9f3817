"""Safe, atomic output directories: a run never destroys what stratopt did not write.

A results directory ``T`` that stratopt writes carries a marker, ``T/.stratopt-results`` (JSON:
the top-level entries stratopt wrote, the command and the version). :func:`atomic_directory`

* refuses a non-empty ``T`` without the marker (:class:`OutputRefusedError`, exit 2) unless ``force``
  (the CLI's ``--force``);
* replaces only stratopt's own entries of ``T``: those listed in the old marker plus the names the
  new run writes. Every other file or folder in ``T`` is kept, and so is every input of the run
  that lies in ``T`` (``retime R/plan.json -o R`` keeps the plan); a new output that would
  overwrite an input, or a folder stratopt did not write, is refused;
* holds an exclusive lock (:func:`fcntl.flock` on ``T`` itself, or on the staging directory while
  ``T`` does not exist yet) for the whole write, so that a second run into ``T`` fails cleanly
  (:class:`OutputLockedError`, exit 2) instead of mixing its files with the first one's;
* is crash-safe. The new files are written into a hidden staging directory
  (``.T.stratopt-<hex>.tmp`` beside ``T``, or ``T/.stratopt-stage-<hex>.tmp`` when the parent is
  not writable, as for ``-o .`` in a read-only parent). When ``T`` does not exist the staging
  directory is renamed to ``T`` (one atomic rename). Otherwise the commit writes a journal,
  ``T/.stratopt-journal.json`` (what to install, what to remove), renames each new entry into
  ``T``, removes the stale own entries and deletes the journal. Every run into ``T`` first rolls
  an interrupted commit forward from its journal and removes dead staging and trash directories.
  A crash (SIGKILL) at any point therefore leaves the complete old set, the complete new set, or a
  committed journal that the next run into ``T`` completes before anything else, and so does
  every reader of a plan in ``T`` (:func:`complete_interrupted_commit`, called by
  :meth:`stratopt.plan.Plan.load`): no stratopt command ever reads a mix of the two sets. Every
  single file is complete at all times (written, fsynced, then renamed). SIGINT, SIGTERM and SIGHUP
  arriving during the commit (in the main thread) are held back until it is done.

``STRATOPT_FAULT_INJECT=<stage>[:<SIGNAL>]`` (read only here, for the fault suite
``benchmarks/fault_suite.py``) sends the process ``SIGNAL`` (default SIGKILL) when it reaches the
named stage (:data:`FAULT_STAGES`; ``install-<k>`` is after the k-th rename into ``T``).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import errno
import json
import math
import os
import re
import secrets
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from stratopt.errors import StratoptError

try:  # POSIX; without fcntl (Windows) there is no lock
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]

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
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file (fsynced) and :func:`os.replace`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, published_mode())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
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


MARKER_NAME = ".stratopt-results"
"""Marker of a directory whose listed entries stratopt wrote (JSON, see :func:`read_marker`)."""
JOURNAL_NAME = ".stratopt-journal.json"
"""Journal of a commit in progress (its presence means: roll forward)."""
INTERNAL_PREFIX = ".stratopt-"
"""Names in a results directory that are stratopt's machinery (marker, journal, staging, trash):
never user files, never listed in the marker."""
STAGE_PREFIX = ".stratopt-stage-"
TRASH_PREFIX = ".stratopt-trash-"
JOURNAL_TMP_PREFIX = ".stratopt-journal-"
SIBLING_TAG = ".stratopt-"
"""A staging directory beside ``T`` is ``.T.stratopt-<hex>.tmp``."""
TMP_SUFFIX = ".tmp"
TOKEN_BYTES = 8
"""Random bytes in a staging, trash or journal name (16 hex digits)."""
STAGE_ATTEMPTS = 5
"""Tries to create a staging directory that a concurrent cleanup did not remove first."""
MARKER_FORMAT = 1
WRITER = "stratopt"
SHOWN_ENTRIES = 5
"""Entries of a refused directory named in the error message."""
FAULT_ENV = "STRATOPT_FAULT_INJECT"
FAULT_STAGES = (
    "staging",  # staging directory created, nothing written yet
    "staged",  # every new file and the new marker written into the staging directory
    "journal",  # journal written, nothing renamed into T yet
    "install-<k>",  # after the k-th rename of a new entry into T
    "installed",  # every new entry in T, stale own entries not removed yet
    "removed",  # stale own entries removed, journal not deleted yet
    "committed",  # journal deleted, staging and trash directories not removed yet
    "renamed",  # T did not exist: the staging directory was renamed to T
)
"""Named points of a write at which :data:`FAULT_ENV` stops the process."""
DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Signals held back while a commit renames entries into the target."""


class OutputRefusedError(StratoptError):
    """The output directory holds files stratopt did not write, or an input of the run (exit 2)."""


class OutputLockedError(StratoptError):
    """Another stratopt run is writing the same output directory (exit 2)."""


@dataclasses.dataclass(frozen=True)
class OutputPolicy:
    """What the running command allows in its output directories.

    Attributes
    ----------
    force : bool
        Write into a non-empty directory without a marker (its other files are kept).
    command : str
        Recorded in the marker.
    inputs : tuple of str
        Real paths of the files the command read; never removed or overwritten.
    committed : list of str
        The directories committed so far under this policy, in order (a stopped command names
        them: a plan-first solve stopped while drawing its figures keeps its plan files).
    """

    force: bool = False
    command: str = WRITER
    inputs: tuple[str, ...] = ()
    committed: list[str] = dataclasses.field(default_factory=list)


_POLICY: contextvars.ContextVar[OutputPolicy | None] = contextvars.ContextVar(
    "stratopt_output_policy", default=None
)


def current_policy() -> OutputPolicy:
    """The :class:`OutputPolicy` in force (the default one outside :func:`output_policy`)."""
    return _POLICY.get() or OutputPolicy()


@contextlib.contextmanager
def output_policy(
    *, force: bool = False, command: str = WRITER, inputs: Iterable[Path | str] = ()
) -> Iterator[OutputPolicy]:
    """Set the :class:`OutputPolicy` of the writes in the block (the CLI sets ``--force``)."""
    token = _POLICY.set(OutputPolicy(bool(force), command, _real_paths(inputs)))
    try:
        yield current_policy()
    finally:
        _POLICY.reset(token)


def protect_inputs(*paths: Path | str) -> None:
    """Add files the running command reads to the inputs no write may remove or overwrite."""
    policy = current_policy()
    _POLICY.set(dataclasses.replace(policy, inputs=policy.inputs + _real_paths(paths)))


def _real_paths(paths: Iterable[Path | str]) -> tuple[str, ...]:
    return tuple(os.path.realpath(p) for p in paths)


def _fault(stage: str) -> None:
    """Stop the process here when :data:`FAULT_ENV` names ``stage`` (the fault suite)."""
    spec = os.environ.get(FAULT_ENV, "")
    name, _, signame = spec.partition(":")
    if not spec or name != stage:
        return
    try:
        signum = signal.Signals[signame or "SIGKILL"]
    except KeyError:
        raise ValueError(f"{FAULT_ENV}={spec}: unknown signal {signame!r}") from None
    os.kill(os.getpid(), signum)


def _listing(directory: Path) -> list[str]:
    """The entries of ``directory`` that are not stratopt's machinery, sorted."""
    return sorted(n for n in os.listdir(directory) if not n.startswith(INTERNAL_PREFIX))


def _plain_name(name: object) -> bool:
    return (
        isinstance(name, str)
        and name not in ("", ".", "..")
        and "/" not in name
        and "\0" not in name
        and not name.startswith(INTERNAL_PREFIX)
    )


def _is_dir(path: Path) -> bool:
    return os.path.isdir(path) and not os.path.islink(path)


def _identity(path: Path) -> list[int]:
    """Inode (and for a file size and mtime): a stale entry is removed only if unchanged."""
    st = os.lstat(path)
    if _is_dir(path):
        return [st.st_ino]
    return [st.st_ino, st.st_size, st.st_mtime_ns]


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        with contextlib.suppress(OSError):  # some file systems cannot fsync a directory
            os.fsync(fd)
    finally:
        os.close(fd)


def read_marker(directory: Path) -> dict[str, Any] | None:
    """The marker of a results directory; None when absent, unreadable or not stratopt's.

    The marker is ``{"writer": "stratopt", "format": 1, "version": ..., "command": ...,
    "files": [top-level entries stratopt wrote]}``; names that are not plain entry names are
    dropped (a marker can never point outside its directory).
    """
    try:
        data = json.loads((Path(directory) / MARKER_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("writer") != WRITER:
        return None
    files = data.get("files")
    if not isinstance(files, list):
        return None
    return {**data, "files": [f for f in files if _plain_name(f)]}


def _marker_text(files: Iterable[str], command: str) -> str:
    from stratopt import __version__

    data = {
        "writer": WRITER,
        "format": MARKER_FORMAT,
        "version": __version__,
        "command": command,
        "files": sorted(set(files)),
    }
    return dumps_json(data)


def _lock(fd: int, path: Path) -> None:
    """Exclusive non-blocking :func:`fcntl.flock` on ``fd`` (a directory), or OutputLockedError."""
    if fcntl is None:  # pragma: no cover - not on POSIX
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise OutputLockedError(
            f"{path}: another stratopt run is writing this directory (it is locked); nothing was "
            f"written; wait for that run to finish or choose another -o"
        ) from None
    except OSError as exc:
        raise OutputRefusedError(f"{path}: cannot lock the output directory: {exc}") from None


def _new_name(prefix: str) -> str:
    return f"{prefix}{secrets.token_hex(TOKEN_BYTES)}{TMP_SUFFIX}"


def _name_pattern(prefix: str) -> re.Pattern[str]:
    return re.compile(re.escape(prefix) + f"[0-9a-f]{{{2 * TOKEN_BYTES}}}" + re.escape(TMP_SUFFIX))


def _make_stage(base: Path, prefix: str) -> tuple[Path, int]:
    """A new, locked staging directory in ``base``; returns it and the fd holding the lock.

    A concurrent run's cleanup removes only unlocked staging directories; the inode check finds
    the rare case where it removed this one between its creation and the lock.
    """
    for _ in range(STAGE_ATTEMPTS):
        path = base / _new_name(prefix)
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            continue
        try:
            fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
        except FileNotFoundError:
            continue
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if os.lstat(path).st_ino == os.fstat(fd).st_ino:
                os.chmod(path, published_mode(directory=True))
                return path, fd
        except (BlockingIOError, FileNotFoundError):
            pass
        os.close(fd)
    raise OutputLockedError(
        f"{base}: no staging directory could be created ({STAGE_ATTEMPTS} tries)"
    )


def _remove_if_unlocked(path: Path) -> None:
    """Remove a staging directory whose run is dead (no lock on it)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return  # a live run's staging directory
        shutil.rmtree(path, ignore_errors=True)
    finally:
        os.close(fd)


def _remove_leftovers(parent: Path, name: str, real: Path | None, keep: Path | None) -> int:
    """Remove what interrupted runs into ``parent/name`` left: dead staging directories beside
    it and, in ``real`` (held locked by the caller), staging, trash and journal temporaries.
    Only names of stratopt's exact patterns are touched. Returns the number removed."""
    removed = 0
    if name:
        pattern = _name_pattern(f".{name}{SIBLING_TAG}")
        with contextlib.suppress(OSError):
            for entry in list(os.scandir(parent)):
                path = Path(entry.path)
                if (
                    pattern.fullmatch(entry.name)
                    and entry.is_dir(follow_symlinks=False)
                    and path != keep
                ):
                    _remove_if_unlocked(path)
                    removed += not os.path.lexists(path)
    if real is not None:
        inside = [_name_pattern(p) for p in (STAGE_PREFIX, TRASH_PREFIX, JOURNAL_TMP_PREFIX)]
        for entry in list(os.scandir(real)):
            path = Path(entry.path)
            if path == keep or not any(p.fullmatch(entry.name) for p in inside):
                continue
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
            removed += 1
    return removed


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP back in the block; deliver them again after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: object) -> None:
        pending.append(signum)

    saved: dict[int, Any] = {}
    for sig in DEFERRED_SIGNALS:
        with contextlib.suppress(ValueError, OSError):
            saved[sig] = signal.signal(sig, hold)
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        for sig in dict.fromkeys(pending):
            os.kill(os.getpid(), sig)


def _read_journal(real: Path) -> dict[str, Any] | None:
    """The journal of an interrupted commit into ``real``, or None."""
    path = real / JOURNAL_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    try:
        data = json.loads(text)
        stage, where = data["stage"], data["where"]
        install, remove = list(data["install"]), dict(data["remove"])
        prefix = STAGE_PREFIX if where == "target" else f".{real.name}{SIBLING_TAG}"
        if where not in ("target", "parent") or not _name_pattern(prefix).fullmatch(stage):
            raise ValueError(f"bad staging directory {stage!r} ({where})")
        for name in [*install, *remove]:
            if not (_plain_name(name) or name == MARKER_NAME):
                raise ValueError(f"bad entry name {name!r}")
        if not all(
            isinstance(v, list) and all(isinstance(i, int) for i in v) for v in remove.values()
        ):
            raise ValueError("bad identities in 'remove'")
    except (ValueError, KeyError, TypeError) as exc:
        raise OutputRefusedError(
            f"{path}: unreadable journal of an interrupted stratopt run ({exc}); inspect {real} "
            f"and delete the journal"
        ) from None
    return {"stage": stage, "where": where, "install": install, "remove": remove}


def _write_journal(real: Path, journal: dict[str, Any]) -> None:
    tmp = real / _new_name(JOURNAL_TMP_PREFIX)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(dumps_json(journal))
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, real / JOURNAL_NAME)
    _fsync_dir(real)


def _roll_forward(real: Path, journal: dict[str, Any]) -> None:
    """Complete a commit: install the staged entries, remove stale own ones, drop the journal.

    Idempotent: an entry no longer in the staging directory was installed already, and a stale
    entry is removed only while it is the very file the journal recorded.
    """
    base = real if journal["where"] == "target" else real.parent
    stage = base / journal["stage"]
    trash: Path | None = None

    def discard(path: Path) -> None:
        nonlocal trash
        if trash is None:
            trash = real / _new_name(TRASH_PREFIX)
            os.mkdir(trash, 0o700)
        os.rename(path, trash / path.name)

    for k, name in enumerate(journal["install"], start=1):
        src, dst = stage / name, real / name
        if not os.path.lexists(src):
            continue
        if _is_dir(src) or _is_dir(dst):
            if os.path.lexists(dst):
                discard(dst)
            os.rename(src, dst)
        else:
            os.replace(src, dst)
        _fault(f"install-{k}")
    _fault("installed")
    for name, ident in journal["remove"].items():
        dst = real / name
        if os.path.lexists(dst) and _identity(dst) == list(ident):
            discard(dst)
    _fsync_dir(real)
    _fault("removed")
    with contextlib.suppress(FileNotFoundError):
        os.unlink(real / JOURNAL_NAME)
    _fsync_dir(real)
    _fault("committed")
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)
    shutil.rmtree(stage, ignore_errors=True)


def complete_interrupted_commit(directory: Path | str) -> bool:
    """Complete an interrupted commit into ``directory`` before anything reads it.

    A results directory holds a journal only between the first and the last rename of a commit
    (a run killed there, or one still committing). A reader that finds one takes the directory's
    lock and rolls the commit forward, so that what it reads is the complete new set, never a mix
    of old and new files; a directory locked by a live run is :class:`OutputLockedError` (exit 2).
    Returns True when a commit was completed (its staging and trash directories removed as
    well), False when there was none (the common case: one ``stat``). A directory the reader may not write is :class:`OutputRefusedError`, naming it.
    """
    real = Path(os.path.realpath(directory))
    if not (real / JOURNAL_NAME).exists():
        return False
    try:
        fd = os.open(real, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise OutputRefusedError(f"{directory}: cannot open the results directory: {exc}") from None
    try:
        try:
            return _recover(fd, Path(directory), real)
        except OSError as exc:
            raise OutputRefusedError(
                f"{directory}: holds an interrupted stratopt commit that this user cannot complete "
                f"({exc}); run stratopt into it with write access, or inspect the journal "
                f"{JOURNAL_NAME}"
            ) from None
    finally:
        os.close(fd)


def _refuse_unmarked(target: Path, entries: list[str], marker: dict | None, force: bool) -> None:
    if entries and marker is None and not force:
        shown = ", ".join(entries[:SHOWN_ENTRIES]) + (
            ", ..." if len(entries) > SHOWN_ENTRIES else ""
        )
        raise OutputRefusedError(
            f"{target}: the directory is not empty ({len(entries)} entries: {shown}) and holds "
            f"no stratopt results (no {MARKER_NAME} marker); nothing was written. Use --force to "
            f"add stratopt's files to it (its other files are kept) or choose another -o"
        )


def _absolute(target: Path | str) -> Path:
    target = Path(os.path.abspath(target))
    if os.path.lexists(target) and not os.path.isdir(target):
        raise OutputRefusedError(f"{target}: exists and is not a directory; choose another -o")
    return target


def check_output_claim(target: Path | str, *, force: bool | None = None) -> None:
    """Refuse before any work what :func:`atomic_directory` would refuse at the end.

    Raises :class:`OutputRefusedError` for a file, or a non-empty directory without the marker (unless
    ``force``, default: the :class:`OutputPolicy`), and :class:`OutputLockedError` for a directory
    another run is writing. Nothing is created.
    """
    force = current_policy().force if force is None else bool(force)
    target = _absolute(target)
    if not os.path.isdir(target):
        return
    _refuse_unmarked(target, _listing(target), read_marker(target), force)
    fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)
    try:
        _lock(fd, target)
    finally:
        os.close(fd)  # releases the probe lock


def _protected_names(real: Path, inputs: Iterable[str]) -> set[str]:
    """Top-level entries of ``real`` that hold an input of the run."""
    names = set()
    for path in inputs:
        rel = os.path.relpath(path, real)
        if rel != "." and rel != os.pardir and not rel.startswith(os.pardir + os.sep):
            names.add(rel.split(os.sep)[0])
    return names


@contextlib.contextmanager
def atomic_directory(
    target: Path,
    *,
    force: bool | None = None,
    inputs: Iterable[Path | str] | None = None,
    command: str | None = None,
) -> Iterator[Path]:
    """Yield a staging directory; on success its entries become ``target``'s result set.

    Parameters
    ----------
    target : Path
        The results directory (created with its parents when missing).
    force, inputs, command : optional
        Override the :class:`OutputPolicy` of the running command (see :func:`output_policy`).

    On any exception in the block (KeyboardInterrupt included) the staging directory is removed
    and ``target`` is left as it was. The module docstring states what is replaced, kept,
    refused and recovered.

    Raises
    ------
    OutputRefusedError
        ``target`` is a file, or non-empty without the marker and not ``force``, or a new entry
        would overwrite an input of the run or a folder stratopt did not write.
    OutputLockedError
        Another run is writing ``target``.
    """
    policy = current_policy()
    force = policy.force if force is None else bool(force)
    protected = policy.inputs if inputs is None else _real_paths(inputs)
    command = command or policy.command
    target = _absolute(target)
    if os.path.isdir(target):
        writer = _write_existing(target, force, protected, command)
    else:
        writer = _write_new(target, command)
    with writer as stage:
        yield stage
    policy.committed.append(str(target))


@contextlib.contextmanager
def _write_new(target: Path, command: str) -> Iterator[Path]:
    """``target`` does not exist: stage beside it, rename the staging directory into place."""
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    stage, fd = _make_stage(parent, f".{target.name}{SIBLING_TAG}")
    try:
        _remove_leftovers(parent, target.name, None, keep=stage)
        _fault("staging")
        try:
            yield stage
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        write_text_atomic(stage / MARKER_NAME, _marker_text(_listing(stage), command))
        _fsync_dir(stage)
        _fault("staged")
        with _signals_deferred():
            try:
                os.rename(stage, target)  # the lock on the staging inode now locks target
            except OSError as exc:
                shutil.rmtree(stage, ignore_errors=True)
                if exc.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                    raise OutputLockedError(
                        f"{target}: created by another run while this one was writing; nothing "
                        f"was written; run again or choose another -o"
                    ) from None
                raise
            _fsync_dir(parent)
            _fault("renamed")
    finally:
        os.close(fd)


def _recover(fd: int, target: Path, real: Path) -> bool:
    """Lock ``real`` (``fd`` is open on it), complete an interrupted commit from its journal and
    remove dead staging and trash directories; True when there was a commit to complete."""
    _lock(fd, target)
    journal = _read_journal(real)
    if journal is not None:
        _roll_forward(real, journal)
    _remove_leftovers(real.parent, real.name, real, keep=None)
    return journal is not None


def _claim(fd: int, target: Path, real: Path, force: bool) -> dict[str, Any] | None:
    """Take an existing results directory for writing: lock it (``fd`` is open on ``real``),
    complete an interrupted commit from its journal, remove dead staging and trash directories,
    and refuse it when it is non-empty and unmarked (unless ``force``). Returns its marker."""
    _recover(fd, target, real)
    marker = read_marker(real)
    _refuse_unmarked(target, _listing(real), marker, force)
    return marker


@contextlib.contextmanager
def _write_existing(
    target: Path, force: bool, protected: tuple[str, ...], command: str
) -> Iterator[Path]:
    """``target`` exists: lock it, recover, stage, then commit through the journal."""
    real = Path(os.path.realpath(target))
    fd = os.open(real, os.O_RDONLY | os.O_DIRECTORY)
    stage_fd: int | None = None
    try:
        marker = _claim(fd, target, real, force)
        if real.name and _same_device_writable(real.parent, real):
            where = "parent"
            stage, stage_fd = _make_stage(real.parent, f".{real.name}{SIBLING_TAG}")
        else:
            where = "target"
            stage, stage_fd = _make_stage(real, STAGE_PREFIX)
        _fault("staging")
        try:
            yield stage
            journal = _plan_commit(target, real, stage, where, marker, protected, command)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        _fault("staged")
        with _signals_deferred():
            _write_journal(real, journal)
            _fault("journal")
            _roll_forward(real, journal)
    finally:
        if stage_fd is not None:
            os.close(stage_fd)
        os.close(fd)


def _same_device_writable(parent: Path, real: Path) -> bool:
    try:
        return (
            os.access(parent, os.W_OK | os.X_OK) and os.stat(parent).st_dev == os.stat(real).st_dev
        )
    except OSError:
        return False


def _plan_commit(
    target: Path,
    real: Path,
    stage: Path,
    where: str,
    marker: dict[str, Any] | None,
    protected: tuple[str, ...],
    command: str,
) -> dict[str, Any]:
    """The journal of the commit of ``stage`` into ``real`` (and the new marker, in ``stage``)."""
    new = _listing(stage)
    entries = set(_listing(real))
    owned = set(marker["files"]) if marker is not None else set()
    inputs = _protected_names(real, protected)
    overwritten = sorted(inputs.intersection(new))
    if overwritten:
        raise OutputRefusedError(
            f"{target}: the new {overwritten[0]} would overwrite {real / overwritten[0]}, an input "
            f"of this run; nothing was written; choose another -o"
        )
    foreign_dirs = [n for n in new if n in entries and n not in owned and _is_dir(real / n)]
    if foreign_dirs:
        raise OutputRefusedError(
            f"{real / foreign_dirs[0]}: a folder stratopt did not write has the name of one of its "
            f"outputs; nothing was written; rename the folder or choose another -o"
        )
    kept = (owned & entries & inputs).difference(new)
    stale = sorted((owned & entries).difference(new, inputs))
    write_text_atomic(stage / MARKER_NAME, _marker_text([*new, *kept], command))
    _fsync_dir(stage)
    return {
        "format": MARKER_FORMAT,
        "stage": stage.name,
        "where": where,
        "install": [*new, MARKER_NAME],
        "remove": {name: _identity(real / name) for name in stale},
    }


@contextlib.contextmanager
def claim_directory(
    target: Path,
    files: Iterable[str],
    *,
    force: bool | None = None,
    command: str | None = None,
) -> Iterator[Path]:
    """Hold a results directory that a command fills over time (a sweep's output).

    The directory is created when missing, locked for the whole block (:class:`OutputLockedError`
    for a second run), refused like :func:`atomic_directory` when non-empty without the marker
    (unless ``force``), and marked as holding ``files`` (plus what its old marker listed).
    Yields the real path of the directory.
    """
    policy = current_policy()
    force = policy.force if force is None else bool(force)
    target = _absolute(target)
    target.mkdir(parents=True, exist_ok=True)
    real = Path(os.path.realpath(target))
    fd = os.open(real, os.O_RDONLY | os.O_DIRECTORY)
    try:
        marker = _claim(fd, target, real, force)
        owned = marker["files"] if marker is not None else []
        write_text_atomic(
            real / MARKER_NAME, _marker_text([*owned, *files], command or policy.command)
        )
        yield real
    finally:
        os.close(fd)
