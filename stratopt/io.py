"""Safe, atomic outputs: a run never destroys or replaces what stratopt did not write.

A results directory ``T`` that stratopt writes carries a marker, ``T/.stratopt-results`` (JSON:
the top-level entries stratopt wrote with their SHA-256, the command and the version; see
:func:`read_marker`). An entry of ``T`` is stratopt's only while the marker lists it with its
current digest (:func:`digest`: a file's content, a folder's tree; a symlink, FIFO or device is
never stratopt's), so a same-named file of the user (a ``report.md`` added beside a plan-only
run) or a forged marker (listing ``thesis.tex``) is recognised as foreign. A marker of format 1
(before the hashes) is trusted only for :data:`LEGACY_OUTPUT_NAMES`. :func:`atomic_directory`

* refuses a non-empty ``T`` without the marker (:class:`OutputRefusedError`, exit 2) unless ``force``
  (the CLI's ``--force``);
* replaces only stratopt's own entries of ``T``: a new output over a file stratopt did not write
  needs ``force``, over an input of the run, a folder stratopt did not write or a non-regular
  file is always refused; only own entries missing from the new set are removed. Every other
  file or folder in ``T`` is kept, and so is every input of the run that lies in ``T``
  (``retime R/plan.json -o R`` keeps the plan);
* holds an exclusive lock (:func:`fcntl.flock` on ``T`` itself, or on the staging directory while
  ``T`` does not exist yet) for the whole write, so that a second run into ``T`` fails cleanly
  (:class:`OutputLockedError`, exit 2) instead of mixing its files with the first one's;
* is crash-safe. The new files are written into a hidden staging directory
  (``.T.stratopt-<hex>.tmp`` beside ``T``, or ``T/.stratopt-stage-<hex>.tmp`` when the parent is
  not writable, as for ``-o .`` in a read-only parent). When ``T`` does not exist the staging
  directory is renamed to ``T`` (one atomic rename). Otherwise the commit writes a journal,
  ``T/.stratopt-journal.json`` (what to install with its digest and the digest of what it
  replaces, what to remove with its digest), renames each new entry into ``T``, removes the
  stale own entries and deletes the journal. Every run that writes ``T`` first rolls an
  interrupted commit forward from its journal (:func:`complete_interrupted_commit`), after
  checking it against the folder: the staging directory a real direct child (never a symlink),
  every name a plain entry, every staged entry and every replaced one the one recorded; a
  journal that does not describe ``T`` (forged, or stale) is refused and changes nothing. A crash
  (SIGKILL) at any point therefore leaves the complete old set, the complete new set, or a
  committed journal that the next writer of ``T`` completes before anything else. Reading
  commands (``simulate``, ``check``, :meth:`stratopt.plan.Plan.load`) never rename or delete
  anything: a file that a pending journal replaces is refused with a message
  (:func:`check_readable`), any other is read as is. Every single file is complete at all times
  (written, fsynced, then renamed). SIGINT, SIGTERM and SIGHUP arriving during the commit (in the
  main thread) are held back until it is done.

Single output files (``solve --summary FILE``, ``animate -o FILE``) go through
:func:`guarded_file`: written where nothing is, over a regular file stratopt wrote (recorded with
its SHA-256), or with ``force`` over another regular file; never over an input of the run, an
output the run just committed, a symlink, a folder, a FIFO or a device.

``STRATOPT_FAULT_INJECT=<stage>[:<SIGNAL>]`` (read only here, for the fault suite
``benchmarks/fault_suite.py``) sends the process ``SIGNAL`` (default SIGKILL) when it reaches the
named stage (:data:`FAULT_STAGES`; ``install-<k>`` is after the k-th rename into ``T``).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import errno
import hashlib
import json
import math
import os
import re
import secrets
import shutil
import signal
import stat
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
MARKER_FORMAT = 2
"""Format of the marker: 2 records every entry with its SHA-256 (``sha256``)."""
LEGACY_MARKER_FORMAT = 1
"""A marker of stratopt before the hashes: names only (trusted for :data:`LEGACY_OUTPUT_NAMES`)."""
JOURNAL_FORMAT = 2
"""Format of the journal: every entry with its digest and the digest of what it replaces."""
LEGACY_OUTPUT_NAMES = frozenset(
    {
        "animation.gif",
        "cases",
        "cases.csv",
        "comparison.png",
        "config.yaml",
        "gait.png",
        "joint_trajectory.json",
        "joint_trajectory.yaml",
        "margin.png",
        "path.png",
        "plan.json",
        "refinement.json",
        "regrasp.gif",
        "report.html",
        "report.md",
        "results.csv",
        "row.json",
        "sampled_trajectory.csv",
        "sampled_trajectory.json",
        "sampled_trajectory.npz",
        "side_view.png",
        "strata.png",
        "table.csv",
        "table.md",
        "timed_trajectory.csv",
        "timing.json",
        "timing.png",
        "top_view.png",
        "trajectory.csv",
    }
)
"""Every name a stratopt before the format-2 marker wrote (a closed set). A legacy marker, which
records no hashes, is trusted for these names only: a forged marker listing ``thesis.tex`` or a
user's folder can never make stratopt replace or remove them."""
FILE_XATTR = "user.stratopt.sha256"
"""Extended attribute of a single file stratopt wrote outside a results directory: the SHA-256
of the content it wrote (the file is recognised as stratopt's while its content matches; a copy
or an edit is not). Where the file system has no user attributes, the folder's marker records the
file instead (``"results": false``)."""
FILE_STAGE_PREFIX = ".stratopt-file-"
"""Staging directory of a single file (``--summary``, ``animate -o``) beside it."""
MAX_MARKER_BYTES = 4 * 1024 * 1024
"""Largest marker or journal read (a larger one is not stratopt's)."""
MAX_TREE_ENTRIES = 100_000
"""Most entries hashed in one output folder (a larger folder is not recognised as stratopt's)."""
MAX_TREE_DEPTH = 32
"""Deepest nesting hashed in one output folder."""
HASH_CHUNK = 1024 * 1024
"""Bytes read at a time while hashing a file."""
SHA256_HEX = re.compile(r"[0-9a-f]{64}")
TREE_TAG = b"stratopt-tree-1\0"
"""Prefix of a folder's digest (a folder's digest never equals a file's)."""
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


class _UnhashableError(Exception):
    """An entry that stratopt cannot have written (a symlink, a device, a FIFO, too large)."""


def _file_digest(path: Path) -> str:
    """SHA-256 of a regular file, opened without following a symlink or blocking on a FIFO."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise _UnhashableError(str(exc)) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise _UnhashableError("not a regular file")
        h = hashlib.sha256()
        while chunk := os.read(fd, HASH_CHUNK):
            h.update(chunk)
        return h.hexdigest()
    finally:
        _close(fd)


def _tree_digest(path: Path, depth: int, budget: list[int]) -> str:
    """SHA-256 over a folder's sorted entries (names, kinds, digests); no symlink followed."""
    if depth > MAX_TREE_DEPTH:
        raise _UnhashableError("nested too deep")
    h = hashlib.sha256(TREE_TAG)
    try:
        entries = sorted(os.scandir(path), key=lambda e: e.name)
    except OSError as exc:
        raise _UnhashableError(str(exc)) from None
    for entry in entries:
        budget[0] -= 1
        if budget[0] < 0:
            raise _UnhashableError("too many entries")
        child = Path(entry.path)
        mode = os.lstat(child).st_mode
        if stat.S_ISDIR(mode):
            kind, sub = b"d", _tree_digest(child, depth + 1, budget)
        elif stat.S_ISREG(mode):
            kind, sub = b"f", _file_digest(child)
        else:
            raise _UnhashableError(f"{child} is not a regular file or folder")
        h.update(entry.name.encode("utf-8", "surrogateescape") + b"\0" + kind + sub.encode())
    return h.hexdigest()


def digest(path: Path | str) -> str | None:
    """SHA-256 of an output entry: a regular file's content, or a real folder's tree.

    None for anything stratopt never writes: a symlink (never followed), a FIFO, a device, a
    socket, a folder holding one of these or too large (:data:`MAX_TREE_ENTRIES`,
    :data:`MAX_TREE_DEPTH`), or a missing or unreadable entry.
    """
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
        if stat.S_ISDIR(mode):
            return _tree_digest(path, 0, [MAX_TREE_ENTRIES])
        if stat.S_ISREG(mode):
            return _file_digest(path)
    except (_UnhashableError, OSError):
        return None
    return None


def _kind(path: Path) -> str:
    """What a non-regular entry is, for a message."""
    mode = os.lstat(path).st_mode
    for test, name in (
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _read_internal(path: Path) -> bytes | None:
    """The bytes of a marker or journal: None when absent; ValueError when it is not a regular
    file (a symlink is never followed) or larger than :data:`MAX_MARKER_BYTES`."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ValueError(f"cannot be read ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError("not a regular file")
        if st.st_size > MAX_MARKER_BYTES:
            raise ValueError(f"larger than {MAX_MARKER_BYTES} bytes")
        return os.read(fd, MAX_MARKER_BYTES + 1)
    finally:
        _close(fd)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        with contextlib.suppress(OSError):  # some file systems cannot fsync a directory
            os.fsync(fd)
    finally:
        _close(fd)


def read_marker(directory: Path) -> dict[str, Any] | None:
    """The marker of a results directory; None when absent, unreadable or not stratopt's.

    The marker is ``{"writer": "stratopt", "format": 2, "version": ..., "command": ...,
    "results": true, "files": [top-level entries stratopt wrote], "sha256": {entry: digest}}``
    (:func:`digest`; null for an entry a command fills over time, a sweep's ``cases``).
    ``results`` is false in a folder where stratopt only wrote single files (``--summary``,
    ``animate -o``): such a folder is not a results directory. Names that are not plain entry
    names are dropped (a marker can never point outside its directory), and so are malformed
    digests; a marker that is a symlink or not a regular file is not stratopt's. A marker of
    format 1 (no hashes) has ``"sha256": {}``.
    """
    try:
        raw = _read_internal(Path(directory) / MARKER_NAME)
        if raw is None:
            return None
        data = json.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not isinstance(data, dict) or data.get("writer") != WRITER:
        return None
    files = data.get("files")
    if not isinstance(files, list):
        return None
    version = data.get("format", LEGACY_MARKER_FORMAT)
    hashes = data.get("sha256") if version == MARKER_FORMAT else None
    names = list(dict.fromkeys(f for f in files if _plain_name(f)))
    recorded: dict[str, str | None] = {}
    if isinstance(hashes, dict):
        for name in names:
            value = hashes.get(name)
            recorded[name] = (
                value if isinstance(value, str) and SHA256_HEX.fullmatch(value) else None
            )
    return {
        **data,
        "format": MARKER_FORMAT if isinstance(hashes, dict) else LEGACY_MARKER_FORMAT,
        "results": data.get("results", True) is not False,
        "files": names,
        "sha256": recorded,
    }


def _is_results(marker: dict[str, Any] | None) -> bool:
    """A marker that makes its folder a results directory (not only single files in it)."""
    return marker is not None and marker["results"]


def _owned(real: Path, name: str, marker: dict[str, Any] | None, cache: dict[str, Any]) -> bool:
    """Whether ``real/name`` is stratopt's: listed in the marker with its current digest (a
    legacy marker: one of :data:`LEGACY_OUTPUT_NAMES`, a regular file or a real folder)."""
    if marker is None or name not in marker["files"]:
        return False
    if marker["format"] == LEGACY_MARKER_FORMAT:
        try:
            mode = os.lstat(real / name).st_mode
        except OSError:
            return False
        return name in LEGACY_OUTPUT_NAMES and (stat.S_ISREG(mode) or stat.S_ISDIR(mode))
    recorded = marker["sha256"].get(name)
    return recorded is not None and _cached_digest(real / name, cache) == recorded


def _cached_digest(path: Path, cache: dict[str, Any]) -> str | None:
    key = str(path)
    if key not in cache:
        cache[key] = digest(path)
    return cache[key]


def _marker_text(hashes: dict[str, str | None], command: str, *, results: bool = True) -> str:
    from stratopt import __version__

    data = {
        "writer": WRITER,
        "format": MARKER_FORMAT,
        "version": __version__,
        "command": command,
        "results": bool(results),
        "files": sorted(hashes),
        "sha256": {name: hashes[name] for name in sorted(hashes)},
    }
    return dumps_json(data)


_held_locks: set[int] = set()
"""Descriptors on which this process holds an output lock (:func:`_flock`)."""


def _flock(fd: int) -> None:
    """Exclusive non-blocking :func:`fcntl.flock` on ``fd``, recorded in :data:`_held_locks`;
    BlockingIOError when another open file description holds it."""
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    _held_locks.add(fd)


def _close(fd: int) -> None:
    """Close ``fd`` (releasing an output lock held on it: :func:`_flock`)."""
    _held_locks.discard(fd)
    os.close(fd)


def _drop_inherited_locks() -> None:
    """In a forked child: close the child's copies of the parent's lock descriptors.

    A :func:`fcntl.flock` lock belongs to an open file description, which ``fork`` shares: a
    child that kept its copy (a figure worker of :mod:`stratopt.forked`) would hold the results
    directory locked after its parent was killed, until the kernel's death signal reached the
    child too, so the user's next run could find the directory locked by a dead run. Closing
    the copy does not release the parent's lock (the parent's descriptor still holds it), and
    the child never needs it: it writes into the staging directory by path.
    """
    for fd in _held_locks:
        with contextlib.suppress(OSError):
            os.close(fd)
    _held_locks.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_inherited_locks)


def _lock(fd: int, path: Path) -> None:
    """Exclusive non-blocking :func:`fcntl.flock` on ``fd`` (a directory), or OutputLockedError."""
    if fcntl is None:  # pragma: no cover - not on POSIX
        return
    try:
        _flock(fd)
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
                _flock(fd)
            if os.lstat(path).st_ino == os.fstat(fd).st_ino:
                os.chmod(path, published_mode(directory=True))
                return path, fd
        except (BlockingIOError, FileNotFoundError):
            pass
        _close(fd)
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
                _flock(fd)
            except BlockingIOError:
                return  # a live run's staging directory
        shutil.rmtree(path, ignore_errors=True)
    finally:
        _close(fd)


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
        single = _name_pattern(FILE_STAGE_PREFIX)
        for entry in list(os.scandir(real)):
            path = Path(entry.path)
            if single.fullmatch(entry.name) and entry.is_dir(follow_symlinks=False):
                _remove_if_unlocked(path)  # a live single-file write holds its lock
                removed += not os.path.lexists(path)
                continue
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
    """The journal of an interrupted commit into ``real``, or None; its structure checked.

    The staging folder must be named as stratopt names them, every entry a plain name of the
    folder (no ``/``, no ``..``, not absolute) and every digest well formed; a journal that is a
    symlink, not a regular file, too large or of another format is :class:`OutputRefusedError`.
    """
    path = real / JOURNAL_NAME
    try:
        raw = _read_internal(path)
        if raw is None:
            return None
        data = json.loads(raw.decode("utf-8"))
        if not isinstance(data, dict):
            raise ValueError("not a JSON object")
        if data.get("format") != JOURNAL_FORMAT:
            raise ValueError(f"format {data.get('format')!r}, expected {JOURNAL_FORMAT}")
        stage, where = data["stage"], data["where"]
        if where not in ("target", "parent") or not isinstance(stage, str):
            raise ValueError(f"bad staging directory {stage!r} ({where!r})")
        prefix = STAGE_PREFIX if where == "target" else f".{real.name}{SIBLING_TAG}"
        if not _name_pattern(prefix).fullmatch(stage):
            raise ValueError(f"bad staging directory {stage!r} ({where})")
        install = []
        for item in data["install"]:
            name, new, old = item["name"], item["sha256"], item["replaces"]
            if not (_plain_name(name) or name == MARKER_NAME):
                raise ValueError(f"bad entry name {name!r}")
            if not _is_hex(new) or not (old is None or _is_hex(old)):
                raise ValueError(f"bad digest of {name!r}")
            install.append({"name": name, "sha256": new, "replaces": old})
        remove = dict(data["remove"])
        for name, value in remove.items():
            if not _plain_name(name):
                raise ValueError(f"bad entry name {name!r}")
            if not _is_hex(value):
                raise ValueError(f"bad digest of {name!r}")
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, RecursionError) as exc:
        raise OutputRefusedError(
            f"{path}: unreadable journal of an interrupted stratopt run ({exc}); nothing was "
            f"changed; inspect {real} and delete the journal"
        ) from None
    return {"stage": stage, "where": where, "install": install, "remove": remove}


def _is_hex(value: object) -> bool:
    return isinstance(value, str) and SHA256_HEX.fullmatch(value) is not None


def _stage_of(real: Path, journal: dict[str, Any]) -> Path:
    base = real if journal["where"] == "target" else real.parent
    return base / journal["stage"]


def _verify_journal(real: Path, journal: dict[str, Any]) -> None:
    """Refuse (before anything is renamed) a journal that does not describe this folder: its
    staging folder must be a real folder, a direct child (not a symlink), every staged entry
    the one it records, and every entry it would replace the one it recorded replacing."""
    path = real / JOURNAL_NAME
    stage = _stage_of(real, journal)
    try:
        st = os.lstat(stage)
    except FileNotFoundError:
        st = None
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise OutputRefusedError(
            f"{path}: its staging folder {stage} is {_kind(stage)}, not a folder stratopt made; "
            f"nothing was changed; inspect {real} and delete the journal"
        )
    if st is None:
        return  # every entry was installed (or the staging folder is gone): nothing to move
    for item in journal["install"]:
        src, dst = stage / item["name"], real / item["name"]
        if not os.path.lexists(src):
            continue
        if digest(src) != item["sha256"]:
            raise OutputRefusedError(
                f"{path}: the staged {src} is not the entry the journal records (SHA-256 "
                f"differs, or not a regular file or folder); nothing was changed; inspect {real} "
                f"and delete the journal"
            )
        if item["name"] == MARKER_NAME or not os.path.lexists(dst):
            continue
        if digest(dst) != item["replaces"]:
            raise OutputRefusedError(
                f"{dst}: not the entry that the journal {path} replaces (stratopt did not write "
                f"it, or it changed since); nothing was changed; inspect {real} and delete the "
                f"journal"
            )


def _write_journal(real: Path, journal: dict[str, Any]) -> None:
    tmp = real / _new_name(JOURNAL_TMP_PREFIX)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(dumps_json(journal))
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, real / JOURNAL_NAME)
    _fsync_dir(real)


def _roll_forward(real: Path, journal: dict[str, Any], *, verify: bool = True) -> None:
    """Complete a commit: install the staged entries, remove stale own ones, drop the journal.

    Idempotent: an entry no longer in the staging directory was installed already, and a stale
    entry is removed only while it is the very entry the journal recorded (same SHA-256). With
    ``verify`` (a journal found on disk, not the one this process just wrote) the journal is
    checked against the folder first (:func:`_verify_journal`). No symlink is followed.
    """
    if verify:
        _verify_journal(real, journal)
    stage = _stage_of(real, journal)
    trash: Path | None = None

    def discard(path: Path) -> None:
        nonlocal trash
        if trash is None:
            trash = real / _new_name(TRASH_PREFIX)
            os.mkdir(trash, 0o700)
        os.rename(path, trash / path.name)

    for k, item in enumerate(journal["install"], start=1):
        src, dst = stage / item["name"], real / item["name"]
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
    for name, recorded in journal["remove"].items():
        dst = real / name
        if os.path.lexists(dst) and digest(dst) == recorded:
            discard(dst)
    _fsync_dir(real)
    _fault("removed")
    with contextlib.suppress(FileNotFoundError):
        os.unlink(real / JOURNAL_NAME)
    _fsync_dir(real)
    _fault("committed")
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)
    if _is_dir(stage):
        shutil.rmtree(stage, ignore_errors=True)


def complete_interrupted_commit(directory: Path | str) -> bool:
    """Complete an interrupted commit into ``directory``: for a command that writes it.

    A results directory holds a journal only between the first and the last rename of a commit
    (a run killed there, or one still committing). A writer of the directory takes its lock,
    checks the journal against the folder (:func:`_verify_journal`: a forged or stale journal
    is :class:`OutputRefusedError` and changes nothing) and rolls the commit forward; a
    directory locked by a live run is :class:`OutputLockedError` (exit 2). Returns True when a
    commit was completed (its staging and trash directories removed as well), False when there
    was none (the common case: one ``lstat``). A directory the caller may not write is
    :class:`OutputRefusedError`, naming it. Readers never call this: see
    :func:`check_readable`.
    """
    real = Path(os.path.realpath(directory))
    if not os.path.lexists(real / JOURNAL_NAME):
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
        _close(fd)


def check_readable(path: Path | str) -> None:
    """Refuse to read ``path`` while an unfinished commit of its folder replaces or removes it.

    For the commands that only read (``simulate``, ``check``, :meth:`stratopt.plan.Plan.load`):
    nothing is renamed, deleted or locked. A journal in the folder that does not name the file
    leaves it as it is (it is read as is); one that names it, or that cannot be read, is
    :class:`OutputRefusedError` (exit 2) saying how to finish or drop the commit: only a command
    that writes the folder completes it.
    """
    path = Path(path)
    real = Path(os.path.realpath(path.parent))
    if not os.path.lexists(real / JOURNAL_NAME):
        return
    how = (
        f"it is completed by the next stratopt command that writes {path.parent} (run it again), "
        f"or delete {real / JOURNAL_NAME} to keep the files as they are"
    )
    try:
        journal = _read_journal(real)
    except OutputRefusedError as exc:
        raise OutputRefusedError(
            f"{path}: not read: {path.parent} holds an unfinished stratopt commit whose journal "
            f"cannot be read ({exc}); {how}"
        ) from None
    if journal is None:
        return
    names = {item["name"] for item in journal["install"]} | set(journal["remove"])
    if path.name in names:
        raise OutputRefusedError(
            f"{path}: not read: an unfinished stratopt commit in {path.parent} (another run "
            f"writing it, or one that was killed) replaces this file; reading commands change "
            f"nothing; {how}"
        )


def _refuse_unmarked(target: Path, entries: list[str], marker: dict | None, force: bool) -> None:
    if entries and not _is_results(marker) and not force:
        shown = ", ".join(entries[:SHOWN_ENTRIES]) + (
            ", ..." if len(entries) > SHOWN_ENTRIES else ""
        )
        raise OutputRefusedError(
            f"{target}: the directory is not empty ({len(entries)} entries: {shown}) and holds "
            f"no stratopt results (no {MARKER_NAME} marker); nothing was written. Use --force to "
            f"add stratopt's files to it (its other files are kept) or choose another -o"
        )


def _refuse_foreign(
    target: Path, real: Path, names: Iterable[str], owned: set[str], force: bool, why: str
) -> None:
    """Refuse to put an output over an entry of ``real`` that stratopt did not write: a folder
    or a non-regular file always, a regular file unless ``force``."""
    for name in sorted(names):
        path = real / name
        if name in owned or not os.path.lexists(path):
            continue
        mode = os.lstat(path).st_mode
        if stat.S_ISDIR(mode):
            raise OutputRefusedError(
                f"{target / name}: a folder stratopt did not write has the name of one of its "
                f"outputs; nothing was written; rename the folder or choose another -o"
            )
        if not stat.S_ISREG(mode):
            raise OutputRefusedError(
                f"{target / name}: is {_kind(path)}, which stratopt never replaces, and has the "
                f"name of one of its outputs; nothing was written; choose another -o"
            )
        if not force:
            raise OutputRefusedError(
                f"{target / name}: a file stratopt did not write ({why}) has the name of one of "
                f"its outputs; nothing was written; move it, choose another -o, or use --force "
                f"to replace it"
            )


def _foreign_reason(marker: dict[str, Any] | None, name: str) -> str:
    if marker is None or name not in marker["files"]:
        return f"not listed in {MARKER_NAME}"
    if marker["format"] == LEGACY_MARKER_FORMAT:
        return f"listed by a {MARKER_NAME} without file hashes, under a name stratopt never used"
    return (
        f"its SHA-256 differs from the one {MARKER_NAME} records: changed since stratopt wrote it"
    )


def _absolute(target: Path | str) -> Path:
    target = Path(os.path.abspath(target))
    if os.path.lexists(target) and not os.path.isdir(target):
        raise OutputRefusedError(f"{target}: exists and is not a directory; choose another -o")
    return target


def check_output_claim(
    target: Path | str, *, force: bool | None = None, names: Iterable[str] = ()
) -> None:
    """Refuse before any work what :func:`atomic_directory` would refuse at the end.

    Raises :class:`OutputRefusedError` for a file, a non-empty directory without the marker
    (unless ``force``, default: the :class:`OutputPolicy`), an entry among ``names`` (outputs
    the command may write) that stratopt did not write (unless ``force`` for a regular file;
    a folder, a symlink or a device always), or a journal of an interrupted commit that does not
    describe the folder; and :class:`OutputLockedError` for a directory another run is writing.
    Nothing is created, renamed or removed.
    """
    force = current_policy().force if force is None else bool(force)
    target = _absolute(target)
    if not os.path.isdir(target):
        return
    real = Path(os.path.realpath(target))
    marker = read_marker(real)
    _refuse_unmarked(target, _listing(real), marker, force)
    fd = os.open(real, os.O_RDONLY | os.O_DIRECTORY)
    try:
        _lock(fd, target)
        journal = _read_journal(real)
        pending: set[str] = set()
        if journal is not None:
            _verify_journal(real, journal)
            # a verified journal's entries are stratopt's: the new one already installed, or
            # the old one it replaces (this command's writer completes the commit first)
            for item in journal["install"]:
                dst = real / item["name"]
                if os.path.lexists(dst) and digest(dst) in (item["sha256"], item["replaces"]):
                    pending.add(item["name"])
            for name, recorded in journal["remove"].items():  # stale own entries it removes
                if os.path.lexists(real / name) and digest(real / name) == recorded:
                    pending.add(name)
        cache: dict[str, Any] = {}
        present = [n for n in dict.fromkeys(names) if _plain_name(n) and os.path.lexists(real / n)]
        for name in present:
            owned = {name} if name in pending or _owned(real, name, marker, cache) else set()
            _refuse_foreign(target, real, [name], owned, force, _foreign_reason(marker, name))
    finally:
        _close(fd)  # releases the probe lock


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
        hashes = {name: digest(stage / name) for name in _listing(stage)}
        unhashable = sorted(name for name, value in hashes.items() if value is None)
        if unhashable:
            shutil.rmtree(stage, ignore_errors=True)
            raise OutputRefusedError(
                f"{stage / unhashable[0]}: a staged output is not a regular file or folder (or "
                f"too large to record); nothing was written"
            )
        write_text_atomic(stage / MARKER_NAME, _marker_text(hashes, command))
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
        _close(fd)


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
            journal = _plan_commit(target, real, stage, where, marker, protected, command, force)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        _fault("staged")
        with _signals_deferred():
            _write_journal(real, journal)
            _fault("journal")
            _roll_forward(real, journal, verify=False)
    finally:
        if stage_fd is not None:
            _close(stage_fd)
        _close(fd)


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
    force: bool = False,
) -> dict[str, Any]:
    """The journal of the commit of ``stage`` into ``real`` (and the new marker, in ``stage``).

    An entry of ``real`` is stratopt's only when the marker lists it with its current SHA-256
    (:func:`_owned`); only those are replaced without ``force`` or removed as stale. A new
    output never goes over an input of the run, a folder stratopt did not write or a
    non-regular file.
    """
    new = _listing(stage)
    entries = set(_listing(real))
    cache: dict[str, Any] = {}
    listed = set(marker["files"]) if marker is not None else set()
    owned = {n for n in listed & entries if _owned(real, n, marker, cache)}
    inputs = _protected_names(real, protected)
    overwritten = sorted(inputs.intersection(new))
    if overwritten:
        raise OutputRefusedError(
            f"{target}: the new {overwritten[0]} would overwrite {real / overwritten[0]}, an input "
            f"of this run; nothing was written; choose another -o"
        )
    for name in sorted(entries.intersection(new).difference(owned)):
        _refuse_foreign(target, real, [name], owned, force, _foreign_reason(marker, name))
    hashes: dict[str, str | None] = {}
    for name in new:
        hashes[name] = digest(stage / name)
        if hashes[name] is None:
            raise OutputRefusedError(
                f"{stage / name}: a staged output is not a regular file or folder (or too large "
                f"to record); nothing was written"
            )
    for name in (owned & inputs).difference(new):  # kept: an input stratopt wrote earlier
        hashes[name] = _cached_digest(real / name, cache)
    stale = sorted(owned.difference(new, inputs))
    write_text_atomic(stage / MARKER_NAME, _marker_text(hashes, command))
    _fsync_dir(stage)
    install = [
        {
            "name": name,
            "sha256": hashes[name],
            "replaces": _cached_digest(real / name, cache) if name in entries else None,
        }
        for name in new
    ]
    install.append({"name": MARKER_NAME, "sha256": digest(stage / MARKER_NAME), "replaces": None})
    return {
        "format": JOURNAL_FORMAT,
        "stage": stage.name,
        "where": where,
        "install": install,
        "remove": {
            name: value
            for name in stale
            if (value := _cached_digest(real / name, cache)) is not None
        },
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
    (unless ``force``) or when one of ``files`` exists and is not stratopt's (unless ``force``
    for a regular file), and marked as holding ``files`` (plus the entries its old marker lists
    that are still stratopt's). While the block runs the marker records ``files`` without a
    digest (filled over time); at its end, the regular files among them with their SHA-256.
    Yields the real path of the directory.
    """
    policy = current_policy()
    force = policy.force if force is None else bool(force)
    command = command or policy.command
    files = list(dict.fromkeys(files))
    target = _absolute(target)
    target.mkdir(parents=True, exist_ok=True)
    real = Path(os.path.realpath(target))
    fd = os.open(real, os.O_RDONLY | os.O_DIRECTORY)
    try:
        marker = _claim(fd, target, real, force)
        cache: dict[str, Any] = {}
        entries = set(_listing(real))
        listed = set(marker["files"]) if marker is not None else set()
        owned = {n for n in listed & entries if _owned(real, n, marker, cache)}
        if marker is not None and marker["format"] == MARKER_FORMAT:
            # a claim killed before its end recorded its entries without digests
            owned |= {n for n in listed & entries & set(files) if marker["sha256"].get(n) is None}
        _refuse_foreign(target, real, entries.intersection(files), owned, force, "not stratopt's")
        kept = {n: _cached_digest(real / n, cache) for n in owned.difference(files)}
        write_text_atomic(
            real / MARKER_NAME, _marker_text({**kept, **dict.fromkeys(files)}, command)
        )
        try:
            yield real
        finally:
            final = {n: (digest(real / n) if os.path.isfile(real / n) else None) for n in files}
            with contextlib.suppress(OSError):
                write_text_atomic(real / MARKER_NAME, _marker_text({**kept, **final}, command))
    finally:
        _close(fd)


# --- single files: --summary FILE, animate -o FILE ---------------------------------------------


def _same_file(path: Path, inputs: Iterable[str]) -> bool:
    """Whether ``path`` is one of ``inputs`` (the same real path, or the same inode)."""
    real = os.path.realpath(path)
    try:
        st = os.stat(path)
    except OSError:
        st = None
    for item in inputs:
        if item == real:
            return True
        if st is not None:
            with contextlib.suppress(OSError):
                other = os.stat(item)
                if (other.st_dev, other.st_ino) == (st.st_dev, st.st_ino):
                    return True
    return False


def _file_claim(path: Path, force: bool, inputs: tuple[str, ...]) -> None:
    """The checks of :func:`check_file_claim` on an absolute ``path``."""
    name = path.name
    if not _plain_name(name):
        raise OutputRefusedError(f"{path}: not a file name stratopt can write; choose another file")
    parent = path.parent
    if os.path.lexists(parent) and not os.path.isdir(parent):
        raise OutputRefusedError(f"{path}: {parent} is not a directory; choose another file")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputRefusedError(
            f"{path}: cannot be checked ({exc.strerror}); nothing was written"
        ) from None
    if not stat.S_ISREG(st.st_mode):
        raise OutputRefusedError(
            f"{path}: is {_kind(path)}; stratopt writes only regular files and never replaces "
            f"anything else; nothing was written; choose another file"
        )
    if _same_file(path, inputs):
        raise OutputRefusedError(
            f"{path}: is an input of this run; nothing was written; choose another file"
        )
    real_parent = Path(os.path.realpath(parent))
    for directory in current_policy().committed:
        if Path(os.path.realpath(directory)) == real_parent:
            marker = read_marker(real_parent)
            if marker is not None and name in marker["files"] and _is_results(marker):
                raise OutputRefusedError(
                    f"{path}: is an output this run just wrote in {directory}; nothing was "
                    f"written; choose another file"
                )
    marker = read_marker(real_parent)
    if _owned(real_parent, name, marker, {}) or _attribute_owned(path):
        return
    if not force:
        try:
            os.getxattr(path, FILE_XATTR, follow_symlinks=False)
        except (OSError, AttributeError):
            why = _foreign_reason(marker, name)
        else:
            why = "its SHA-256 differs from the one stratopt recorded: changed since it wrote it"
        raise OutputRefusedError(
            f"{path}: exists and stratopt did not write it ({why}); "
            f"nothing was written; use --force to replace it or choose another file"
        )


def _attribute_owned(path: Path) -> bool:
    """Whether ``path`` carries :data:`FILE_XATTR` with the SHA-256 of its current content."""
    try:
        recorded = os.getxattr(path, FILE_XATTR, follow_symlinks=False).decode("ascii")
    except (OSError, AttributeError, UnicodeDecodeError):
        return False
    return _is_hex(recorded) and digest(path) == recorded


def _record_attribute(path: Path, value: str) -> bool:
    """Set :data:`FILE_XATTR` on ``path``; False where the file system cannot."""
    try:
        os.setxattr(path, FILE_XATTR, value.encode("ascii"), follow_symlinks=False)
    except (OSError, AttributeError):
        return False
    return True


def check_file_claim(
    path: Path | str, *, force: bool | None = None, inputs: Iterable[Path | str] | None = None
) -> None:
    """Refuse before any work a single output file that :func:`guarded_file` would refuse.

    A file is written only where nothing is, or over a regular file that stratopt wrote there
    (recorded with its SHA-256 in its folder's marker), or, with ``force``, over another
    regular file. Never over an input of the run (``inputs``, default the
    :class:`OutputPolicy`'s: same path or same inode), an output the run just committed, a
    symlink, a folder, a FIFO or a device. Raises :class:`OutputRefusedError` naming the file.
    Nothing is created.
    """
    policy = current_policy()
    force = policy.force if force is None else bool(force)
    protected = policy.inputs if inputs is None else _real_paths(inputs)
    _file_claim(Path(os.path.abspath(path)), force, protected)


@contextlib.contextmanager
def guarded_file(
    path: Path | str,
    *,
    force: bool | None = None,
    inputs: Iterable[Path | str] | None = None,
    command: str | None = None,
) -> Iterator[Path]:
    """Yield a staging path for one output file; on success it becomes ``path``.

    The block writes the staging path (in a locked staging folder beside ``path``). Then, with
    the folder of ``path`` locked, :func:`check_file_claim` is repeated, the file is renamed
    over ``path`` (atomic) and recorded with its SHA-256: in a results directory it joins the
    files of the directory's marker; elsewhere the file carries it (:data:`FILE_XATTR`), or,
    where the file system has no user attributes, the folder's marker records single files
    (``"results": false``: the folder does not become a results directory). The next write of
    ``path`` therefore replaces it without ``force``, unless it was changed since. On any
    exception nothing is changed.
    """
    policy = current_policy()
    force = policy.force if force is None else bool(force)
    protected = policy.inputs if inputs is None else _real_paths(inputs)
    command = command or policy.command
    target = Path(os.path.abspath(path))
    _file_claim(target, force, protected)
    target.parent.mkdir(parents=True, exist_ok=True)
    real = Path(os.path.realpath(target.parent))
    stage, stage_fd = _make_stage(real, FILE_STAGE_PREFIX)
    try:
        staged = stage / target.name
        yield staged
        if not stat.S_ISREG(os.lstat(staged).st_mode):
            raise OutputRefusedError(f"{staged}: the staged output is not a regular file")
        new_digest = _file_digest(staged)
        fd = os.open(real, os.O_RDONLY | os.O_DIRECTORY)
        try:
            _recover(fd, target.parent, real)
            _file_claim(target, force, protected)  # again, under the lock
            marker = read_marker(real)
            if not _is_results(marker) and _record_attribute(staged, new_digest):
                with _signals_deferred():
                    os.replace(staged, real / target.name)
                    _fsync_dir(real)
                return
            cache: dict[str, Any] = {}
            hashes = {
                n: marker["sha256"].get(n) if marker["format"] == MARKER_FORMAT else None
                for n in (marker["files"] if marker is not None else [])
                if os.path.lexists(real / n)
            }
            if marker is not None and marker["format"] == LEGACY_MARKER_FORMAT:
                hashes = {
                    n: _cached_digest(real / n, cache)
                    for n in hashes
                    if _owned(real, n, marker, cache)
                }
            hashes[target.name] = new_digest
            with _signals_deferred():
                os.replace(staged, real / target.name)
                write_text_atomic(
                    real / MARKER_NAME,
                    _marker_text(hashes, command, results=_is_results(marker)),
                )
                _fsync_dir(real)
        finally:
            _close(fd)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        _close(stage_fd)


def write_guarded_text(path: Path | str, text: str) -> Path:
    """Write one output file through :func:`guarded_file`; returns its path."""
    with guarded_file(path) as staged:
        write_text_atomic(staged, text)
    return Path(path)
