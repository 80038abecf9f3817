"""On-disk cache of symbolic and compiled artefacts (Hall bases, formal ODEs, bracket fields,
bottom systems, compiled CasADi functions), content-addressed by a hash of what they depend on.

An entry's key is the SHA-256 of

* the entry's *kind* (``"planner"``, ``"formal_ode"``, ...) and its canonical *payload* (for a
  model: the SymPy ``srepr`` of every state, input, parameter value, contact and stratum, plus the
  options that shape the symbolic work, such as the order and the bottom stratum);
* the versions of stratopt, Python, NumPy, SymPy and CasADi;
* a hash of the source of the modules that build the artefacts (``stratopt/lie``,
  ``stratopt/systems`` and this file), so that editing the code of an editable install never reuses
  artefacts built by the old code;
* :data:`FORMAT_VERSION` of the entry layout.

An entry is a one-line header (:data:`MAGIC`, the format, the key, the codec, a MAC) and a body. A
body that is plain data (strings, numbers, lists, dicts: the report sections) is JSON, which
executes nothing when read. The rest (a model's symbolic state: SymPy expressions, Hall bases,
compiled CasADi functions, all in objects of ``stratopt.lie`` and ``stratopt.systems``) is a pickle,
and a pickle runs code when loaded: every entry is therefore authenticated with HMAC-SHA256 under a
per-user random key (:data:`KEY_FILE`, 0600, in the cache root) and its body decoded only when the
MAC matches. Without the key nobody can write an entry that is read, whatever header they compute.

The cache root is created 0700. A root that is group- or world-writable, owned by another user,
not a directory, or whose key file is not a private regular file of this user, is not used: one
:class:`CacheWarning`, then the cache is off for that root for the rest of the process (every
artefact is built, nothing read or written; the results are the same). Only regular files of at
most :data:`MAX_ENTRY_BYTES` are read, without following a symbolic link and without blocking (a
FIFO, a device or a symbolic link named like an entry is a miss). A truncated, corrupted, forged,
foreign or unreadable entry is ignored with a :class:`CacheWarning` (once per entry and process)
and rebuilt; no failure to read reaches the caller. Writes go through a temporary file and
:func:`os.replace`, so concurrent sweep workers writing the same entry never leave a partial file
(the last complete write wins, and every write has the same content).

The cache lives in ``$STRATOPT_CACHE_DIR`` or the user cache directory (``$XDG_CACHE_HOME/stratopt``,
by default ``~/.cache/stratopt``). ``STRATOPT_NO_CACHE=1`` (or :func:`disabled`) turns it off.

:data:`BUILD_COUNTS` counts the artefacts actually built (cache misses) per kind, so tests can check
that a warm run built nothing without measuring time.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import math
import os
import pickle
import platform
import re
import secrets
import stat
import sys
import tempfile
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, TypeVar

__all__ = [
    "BUILD_COUNTS",
    "CACHE_DIR_ENV",
    "FORMAT_VERSION",
    "KEY_FILE",
    "MAX_ENTRY_BYTES",
    "NO_CACHE_ENV",
    "CacheInfo",
    "CacheWarning",
    "cache_dir",
    "cache_enabled",
    "cache_info",
    "cache_key",
    "cached",
    "clear_cache",
    "disabled",
    "load_entry",
    "store_entry",
    "attach_model",
    "builds_total",
    "note_build",
    "persist_model",
    "root_problem",
    "source_digest",
    "versions",
]

T = TypeVar("T")

CACHE_DIR_ENV = "STRATOPT_CACHE_DIR"
"""Environment variable naming the cache directory."""
NO_CACHE_ENV = "STRATOPT_NO_CACHE"
"""Environment variable that disables the cache when set to a non-empty value other than 0."""
FORMAT_VERSION = 2
"""Layout version of the entries; bump it when the stored objects change shape (2: authenticated
entries, JSON bodies for plain data)."""
MAGIC = b"STRATOPT-CACHE"
"""First bytes of every entry file."""
ENTRY_SUFFIX = ".pkl"
"""Suffix of an entry file (kept from format 1, so that ``cache clear`` removes old entries too)."""
MAX_ENTRY_BYTES = 128 * 2**20
"""Largest entry file read or written, in bytes (a model's entry is tens of kB); a larger file
named like an entry is a miss."""
MAX_HEADER_BYTES = 512
"""Longest header line of an entry."""
KEY_FILE = ".stratopt-key"
"""File at the cache root holding the per-user HMAC key (mode 0600, created exclusively)."""
KEY_BYTES = 32
"""Length of the HMAC-SHA256 key, in bytes."""
ROOT_MODE = 0o700
"""Mode of a cache root (and of its kind folders) created by the cache."""
KEY_MODE = 0o600
"""Mode of the key file."""
UNSAFE_ROOT_BITS = stat.S_IWGRP | stat.S_IWOTH
"""Permission bits that make a root unusable: anyone else who can write it could plant entries."""
UNSAFE_KEY_BITS = stat.S_IRWXG | stat.S_IRWXO
"""Permission bits that make a key file unusable: anyone else who can read it could forge."""
CODEC_JSON = "json"
"""Codec of a body that is plain data (nothing executes when it is read)."""
CODEC_PICKLE = "pickle"
"""Codec of any other body (decoded only after its MAC is verified)."""
READ_CHUNK_BYTES = 2**20
"""Size of the reads of an entry file."""
PLAIN_DEPTH = 32
"""Deepest nesting of lists and dicts stored as JSON (deeper values are pickled)."""
_POSIX = os.name == "posix"
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_O_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_O_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_O_BINARY = getattr(os, "O_BINARY", 0)
_READ_FLAGS = os.O_RDONLY | _O_NOFOLLOW | _O_NONBLOCK | _O_CLOEXEC | _O_BINARY
"""Open flags of every read: no symbolic link followed, never blocking on a FIFO."""
_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_NOFOLLOW | _O_CLOEXEC | _O_BINARY
CACHE_MARKER = ".stratopt-cache"
"""File at the cache root that says stratopt's cache lives there (written with the first entry)."""
ENTRY_NAME = re.compile(r"[0-9a-f]{64}" + re.escape(ENTRY_SUFFIX))
"""Name of an entry file: the hex SHA-256 key and :data:`ENTRY_SUFFIX`."""
TEMPORARY_NAME = re.compile(r"\.[0-9a-f]{64}" + re.escape(ENTRY_SUFFIX) + r"\.[A-Za-z0-9_]+\.tmp")
"""Name of an entry being written (``.<key>.pkl.<random>.tmp``, :func:`store_entry`)."""
PICKLE_PROTOCOL = 5
CODE_PACKAGES = ("lie", "systems")
"""Subpackages of stratopt whose source is part of every key (they build the artefacts)."""
VERSIONED_DISTRIBUTIONS = ("stratopt", "numpy", "sympy", "casadi")

BUILD_COUNTS: Counter[str] = Counter()
"""Artefacts built because the cache had no valid entry (or was disabled), per kind."""
HIT_COUNTS: Counter[str] = Counter()
"""Entries loaded from the cache, per kind."""

_disabled_depth = 0
_refused_roots: dict[str, str] = {}
"""Cache roots found unusable in this process, with the reason (warned once; the cache is off)."""
_warned: set[str] = set()
"""Warnings given once per process (one per refused root, one per ignored entry)."""


class CacheWarning(UserWarning):
    """A cache entry could not be used (it is rebuilt) or written (the result is still returned)."""


def cache_dir() -> Path:
    """The cache directory: ``$STRATOPT_CACHE_DIR``, else the platform's user cache dir (a blank
    value, like an empty one, is unset: a tab made a folder named by it in the current one)."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env and env.strip():
        return Path(env).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "stratopt"


def cache_enabled() -> bool:
    """False inside :func:`disabled` or when ``STRATOPT_NO_CACHE`` is set (not ``0``)."""
    flag = os.environ.get(NO_CACHE_ENV, "")
    return _disabled_depth == 0 and flag in ("", "0")


@contextlib.contextmanager
def disabled() -> Iterator[None]:
    """Within the block every artefact is built, nothing is read or written."""
    global _disabled_depth
    _disabled_depth += 1
    try:
        yield
    finally:
        _disabled_depth -= 1


def _distribution_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "not-installed"


@cache
def _code_hash() -> str:
    """SHA-256 of the source files of :data:`CODE_PACKAGES` and of this module."""
    root = Path(__file__).resolve().parent
    files = [Path(__file__).resolve()]
    for pkg in CODE_PACKAGES:
        files.extend(sorted((root / pkg).rglob("*.py")))
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.relative_to(root)).encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


@cache
def versions() -> dict[str, str]:
    """Versions that are part of every key: Python, stratopt, NumPy, SymPy, CasADi, the code."""
    out = {
        "python": platform.python_version(),
        "implementation": sys.implementation.name,
        "machine": platform.machine(),
    }
    out.update({d: _distribution_version(d) for d in VERSIONED_DISTRIBUTIONS})
    out["stratopt-code"] = _code_hash()
    out["format"] = str(FORMAT_VERSION)
    return out


def source_digest(*files: Path) -> str:
    """SHA-256 of source files outside :data:`CODE_PACKAGES` that an artefact depends on (put it
    in the payload, so that editing them invalidates the entry)."""
    h = hashlib.sha256()
    for f in files:
        h.update(Path(f).read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def cache_key(kind: str, payload: str) -> str:
    """Hex SHA-256 of ``kind``, the canonical ``payload`` and :func:`versions`."""
    h = hashlib.sha256()
    for part in (kind, payload, *(f"{k}={v}" for k, v in sorted(versions().items()))):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _entry_path(directory: Path, kind: str, key: str) -> Path:
    return directory / kind / f"{key}{ENTRY_SUFFIX}"


def _warn_once(token: str, message: str) -> None:
    """Warn ``message`` as a :class:`CacheWarning` the first time ``token`` is seen."""
    if token in _warned:
        return
    _warned.add(token)
    warnings.warn(message, CacheWarning, stacklevel=4)


def _current_uid() -> int:
    """The effective user id the cache root and key file must belong to (POSIX)."""
    return os.geteuid()


class _UnusableRootError(Exception):
    """The cache root (or its key file) must not be used; the message says why."""


def _check_owner_and_mode(st: os.stat_result, what: str, forbidden: int, why: str) -> None:
    """Raise :class:`_UnusableRootError` when ``st`` belongs to another user or has a
    ``forbidden`` permission bit (``why`` says what that bit allows)."""
    if not _POSIX:
        return
    uid = _current_uid()
    if st.st_uid != uid:
        raise _UnusableRootError(
            f"{what} is owned by uid {st.st_uid}, not by this user (uid {uid})"
        )
    mode = stat.S_IMODE(st.st_mode)
    if mode & forbidden:
        raise _UnusableRootError(f"{what} has mode {mode:04o} ({why})")


def _root_stat(root: Path, create: bool) -> os.stat_result | None:
    """``os.stat`` of the root, creating it 0700 when ``create``; None when absent (a miss)."""
    try:
        return os.stat(root)
    except FileNotFoundError:
        if not create:
            return None
    except OSError as exc:
        raise _UnusableRootError(f"cannot read it ({exc})") from exc
    try:
        root.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileExistsError):  # a concurrent worker made it
            os.mkdir(root, ROOT_MODE)
            os.chmod(root, ROOT_MODE)  # exactly 0700, whatever the umask
        return os.stat(root)
    except OSError as exc:
        raise _UnusableRootError(f"cannot create it ({exc})") from exc


def _read_small(path: Path, limit: int) -> tuple[os.stat_result, bytes]:
    """Stat and content of the regular file ``path`` of at most ``limit`` bytes.

    The link itself is examined (:func:`os.lstat`), opened without following a symbolic link and
    without blocking, and checked again on the open descriptor.

    Raises
    ------
    FileNotFoundError
        When there is no such file.
    OSError
        When it cannot be read, is not a regular file or is larger than ``limit``.
    """
    st = os.lstat(path)
    if not stat.S_ISREG(st.st_mode):
        raise OSError(f"not a regular file (mode {st.st_mode:o})")
    if st.st_size > limit:
        raise OSError(f"{st.st_size} bytes, more than the {limit} read")
    fd = os.open(path, _READ_FLAGS)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > limit:
            raise OSError("changed while it was opened")
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(READ_CHUNK_BYTES, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    finally:
        os.close(fd)
    if total > limit:
        raise OSError(f"grew past {limit} bytes while read")
    return st, b"".join(chunks)


def _create_key(path: Path) -> None:
    """Write a new random key to ``path`` (0600), unless another process has just done so.

    The key is written to a temporary file created with ``O_CREAT | O_EXCL`` and linked into
    place, so that no process ever reads a partial key.
    """
    tmp = path.with_name(f"{path.name}.{secrets.token_hex(8)}.tmp")
    fd = os.open(tmp, _CREATE_FLAGS, KEY_MODE)
    try:
        try:
            if _POSIX:
                os.fchmod(fd, KEY_MODE)
            os.write(fd, secrets.token_bytes(KEY_BYTES))
            os.fsync(fd)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass  # a concurrent worker's key won
        except OSError:  # no hard links on this file system: create the key in place
            with contextlib.suppress(FileExistsError):
                fd = os.open(path, _CREATE_FLAGS, KEY_MODE)
                try:
                    os.write(fd, secrets.token_bytes(KEY_BYTES))
                    os.fsync(fd)
                finally:
                    os.close(fd)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def _read_key(root: Path, create: bool) -> bytes | None:
    """The root's HMAC key, created when missing and ``create``; None when missing otherwise."""
    path = root / KEY_FILE
    for _ in range(2):
        try:
            st, key = _read_small(path, KEY_BYTES)
        except FileNotFoundError:
            if not create:
                return None
            try:
                _create_key(path)
            except OSError as exc:
                raise _UnusableRootError(f"cannot create its key file {path} ({exc})") from exc
            continue
        except OSError as exc:
            raise _UnusableRootError(f"its key file {path} is unusable ({exc})") from exc
        _check_owner_and_mode(
            st, f"its key file {path}", UNSAFE_KEY_BITS, "others can read or write it"
        )
        if len(key) != KEY_BYTES:
            raise _UnusableRootError(f"its key file {path} holds {len(key)} bytes, not {KEY_BYTES}")
        return key
    raise _UnusableRootError(f"its key file {path} vanished while it was created")


def _root_key(directory: Path, create: bool) -> bytes | None:
    """The HMAC key of the cache root ``directory``, or None when the cache must not use it.

    None without a warning when the root or its key does not exist yet and ``create`` is false
    (nothing to read). A root that is unusable (:func:`root_problem`) gives one
    :class:`CacheWarning` per process and None from then on: the cache is off for that root.
    """
    token = os.path.abspath(directory)
    if token in _refused_roots:
        return None
    try:
        return _checked_key(directory, create)
    except _UnusableRootError as exc:
        _refused_roots[token] = str(exc)
        _warn_once(
            f"root:{token}",
            f"cache directory {directory} not used: {exc}; the cache is off for this run "
            f"(every artefact is built)",
        )
        return None


def _checked_key(directory: Path, create: bool) -> bytes | None:
    """The key of a usable root (None when absent and not ``create``), else raise
    :class:`_UnusableRootError`."""
    st = _root_stat(directory, create)
    if st is None:
        return None
    if not stat.S_ISDIR(st.st_mode):
        raise _UnusableRootError("it is not a directory")
    _check_owner_and_mode(st, "it", UNSAFE_ROOT_BITS, "group- or world-writable")
    return _read_key(directory, create)


def root_problem(directory: Path | None = None) -> str | None:
    """Why the cache root ``directory`` is not used, or None when it is (or does not exist yet).

    The root is not used when it is not a directory, belongs to another user, is group- or
    world-writable, or has a key file that is not a regular file of :data:`KEY_BYTES` bytes owned
    by this user and private to them. Creates nothing and warns nothing.

    Parameters
    ----------
    directory : pathlib.Path, optional
        The cache root; :func:`cache_dir` by default.

    Returns
    -------
    str or None
        The reason, as in the warning of the solve that meets it.
    """
    directory = directory or cache_dir()
    token = os.path.abspath(directory)
    if token in _refused_roots:
        return _refused_roots[token]
    try:
        _checked_key(directory, create=False)
    except _UnusableRootError as exc:
        return str(exc)
    return None


def _mac(secret: bytes, kind: str, key: str, codec: str, body: bytes) -> str:
    """Hex HMAC-SHA256 of an entry's identity (format, kind, key, codec) and body."""
    h = hmac.new(secret, f"{FORMAT_VERSION} {kind} {key} {codec}\n".encode(), hashlib.sha256)
    h.update(body)
    return h.hexdigest()


def _header(kind: str, key: str, codec: str, body: bytes, secret: bytes) -> bytes:
    mac = _mac(secret, kind, key, codec, body)
    return MAGIC + f" {FORMAT_VERSION} {key} {codec} {mac}\n".encode()


def _is_plain(value: Any, depth: int = 0) -> bool:
    """True when JSON gives ``value`` back exactly: str, int, bool, None, finite float, and
    lists and str-keyed dicts of them (no tuples, no subclasses)."""
    kind = type(value)
    if kind in (str, int, bool, type(None)):
        return True
    if kind is float:
        return math.isfinite(value)
    if depth >= PLAIN_DEPTH:
        return False
    if kind is list:
        return all(_is_plain(v, depth + 1) for v in value)
    if kind is dict:
        return all(type(k) is str and _is_plain(v, depth + 1) for k, v in value.items())
    return False


def _encode(value: Any) -> tuple[str, bytes]:
    """Codec and body of ``value``: JSON for plain data, else a pickle."""
    if _is_plain(value):
        text = json.dumps(value, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
        return CODEC_JSON, text.encode("utf-8")
    return CODEC_PICKLE, pickle.dumps(value, protocol=PICKLE_PROTOCOL)


def _decode(codec: str, body: bytes) -> Any:
    """The value of an authenticated body."""
    if codec == CODEC_JSON:
        return json.loads(body.decode("utf-8"))
    return pickle.loads(body)  # authenticated: its MAC under the user's key matched


def _ignored(path: Path, problem: str) -> tuple[bool, Any]:
    _warn_once(f"entry:{path}", f"cache entry {path} ignored ({problem}); rebuilding")
    return False, None


def load_entry(kind: str, key: str, directory: Path | None = None) -> tuple[bool, Any]:
    """Read the entry of ``kind`` and ``key``; the body is decoded only when its MAC matches.

    A forged entry is therefore never unpickled. Nothing on disk makes it raise or block: a
    symbolic link, FIFO, device, oversize or unreadable file is a miss.

    Parameters
    ----------
    kind : str
        The entry's kind (its folder).
    key : str
        The entry's key (:func:`cache_key`).
    directory : pathlib.Path, optional
        The cache root; :func:`cache_dir` by default.

    Returns
    -------
    found : bool
        True for a valid entry; False when it is absent, unusable (warned once) or the root is
        not used (:func:`root_problem`).
    value : object
        The stored value, None when not found.
    """
    directory = directory or cache_dir()
    path = _entry_path(directory, kind, key)
    secret = _root_key(directory, create=False)
    if secret is None:
        return False, None
    try:
        _, data = _read_small(path, MAX_ENTRY_BYTES)
    except FileNotFoundError:
        return False, None
    except OSError as exc:
        return _ignored(path, f"unreadable: {exc}")
    head, sep, body = data[:MAX_HEADER_BYTES].partition(b"\n")
    body = data[len(head) + 1 :]
    try:
        magic, fmt, stored_key, codec, mac = head.decode("ascii").split(" ")
    except (UnicodeDecodeError, ValueError):
        magic = fmt = stored_key = codec = mac = ""
    if not sep or magic != MAGIC.decode() or fmt != str(FORMAT_VERSION) or stored_key != key:
        return _ignored(path, "bad header")
    if codec not in (CODEC_JSON, CODEC_PICKLE):
        return _ignored(path, f"unknown codec {codec!r}")
    if not hmac.compare_digest(mac, _mac(secret, kind, key, codec, body)):
        return _ignored(path, "authentication failed: corrupted, or not written by this user")
    try:
        return True, _decode(codec, body)
    except Exception as exc:  # noqa: BLE001 - any failure to decode means: rebuild
        return _ignored(path, f"cannot decode: {type(exc).__name__}: {exc}")


def store_entry(kind: str, key: str, value: Any, directory: Path | None = None) -> Path | None:
    """Write an entry atomically (temporary file, fsync, :func:`os.replace`).

    Plain data is stored as JSON, anything else as a pickle; either is authenticated with the
    root's key (created with the root when missing). Nothing is written into a root the cache
    must not use (:func:`root_problem`), nor an entry larger than :data:`MAX_ENTRY_BYTES`.

    Parameters
    ----------
    kind : str
        The entry's kind (its folder).
    key : str
        The entry's key (:func:`cache_key`).
    value : object
        JSON-representable data or a picklable object.
    directory : pathlib.Path, optional
        The cache root; :func:`cache_dir` by default.

    Returns
    -------
    pathlib.Path or None
        The entry's path; None when nothing was written (warned).
    """
    directory = directory or cache_dir()
    path = _entry_path(directory, kind, key)
    try:
        codec, body = _encode(value)
    except Exception as exc:  # noqa: BLE001 - an unpicklable artefact is a bug, not a user error
        warnings.warn(f"cannot cache {kind} artefact: {type(exc).__name__}: {exc}", CacheWarning, 2)
        return None
    secret = _root_key(directory, create=True)
    if secret is None:
        return None
    header = _header(kind, key, codec, body, secret)
    if len(header) + len(body) > MAX_ENTRY_BYTES:
        _warn_once(
            f"size:{kind}",
            f"{kind} artefact not cached: {len(body)} bytes, more than {MAX_ENTRY_BYTES}",
        )
        return None
    tmp = None
    try:
        path.parent.mkdir(exist_ok=True, mode=ROOT_MODE)
        _mark(directory)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(header)
            fh.write(body)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        warnings.warn(f"cannot write cache entry {path}: {exc}", CacheWarning, 2)
        return None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return path


def _mark(directory: Path) -> None:
    """Write :data:`CACHE_MARKER` into the cache root if it is missing (never through a link)."""
    with contextlib.suppress(FileExistsError):
        fd = os.open(directory / CACHE_MARKER, _CREATE_FLAGS, KEY_MODE)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(f"stratopt cache, entry format {FORMAT_VERSION}\n")


def _is_entry(path: Path) -> bool:
    """True for a regular file named like an entry that starts with :data:`MAGIC`."""
    if not ENTRY_NAME.fullmatch(path.name):
        return False
    try:
        fd = os.open(path, _READ_FLAGS)
    except OSError:
        return False
    try:
        return stat.S_ISREG(os.fstat(fd).st_mode) and os.read(fd, len(MAGIC)) == MAGIC
    except OSError:
        return False
    finally:
        os.close(fd)


def cached(kind: str, payload: str, build: Callable[[], T]) -> T:
    """The artefact of ``kind`` for ``payload``: loaded from the cache, or built and stored.

    ``build`` must be deterministic given ``payload`` and the versions (the key holds nothing
    else), and its result picklable.
    """
    if not cache_enabled():
        BUILD_COUNTS[kind] += 1
        return build()
    key = cache_key(kind, payload)
    found, value = load_entry(kind, key)
    if found:
        HIT_COUNTS[kind] += 1
        return value
    BUILD_COUNTS[kind] += 1
    value = build()
    store_entry(kind, key, value)
    return value


@dataclass(frozen=True)
class CacheInfo:
    """Where the cache is, and how many entries and bytes it holds per kind.

    ``problem`` says why the directory is not used (:func:`root_problem`), else None.
    """

    directory: Path
    enabled: bool
    entries: dict[str, int]
    bytes: dict[str, int]
    problem: str | None = None

    def lines(self) -> list[str]:
        """Human-readable summary."""
        if self.problem is not None:
            state = f"not used: {self.problem}"
        else:
            state = "enabled" if self.enabled else "disabled"
        out = [f"cache directory {self.directory} ({state})"]
        for kind in sorted(self.entries):
            out.append(f"  {kind}: {self.entries[kind]} entries, {self.bytes[kind] / 1e6:.2f} MB")
        if not self.entries:
            out.append("  empty")
        return out


def cache_info(directory: Path | None = None) -> CacheInfo:
    """Count the entries (regular files named like one) of the cache directory per kind."""
    directory = directory or cache_dir()
    entries: Counter[str] = Counter()
    sizes: Counter[str] = Counter()
    problem = root_problem(directory) if cache_enabled() else None
    if directory.is_dir():
        for f in directory.glob(f"*/*{ENTRY_SUFFIX}"):
            try:
                st = os.lstat(f)
            except OSError:
                continue
            if stat.S_ISREG(st.st_mode) and ENTRY_NAME.fullmatch(f.name):
                entries[f.parent.name] += 1
                sizes[f.parent.name] += st.st_size
    enabled = cache_enabled() and problem is None
    return CacheInfo(directory, enabled, dict(entries), dict(sizes), problem)


def clear_cache(directory: Path | None = None) -> int:
    """Delete the entries the cache wrote; returns the number of entries removed.

    Only files of the cache's own naming scheme are touched: ``<kind>/<64 hex>.pkl`` files that
    start with :data:`MAGIC`, and ``<kind>/.<64 hex>.pkl.<random>.tmp`` files left by an
    interrupted write. A kind folder is removed only when this call emptied it. Whatever else the
    directory holds (a mis-set ``STRATOPT_CACHE_DIR`` pointing at a user folder, say) stays.
    """
    directory = directory or cache_dir()
    removed = 0
    if not directory.is_dir():
        return 0
    for folder in sorted(directory.iterdir()):
        if folder.is_symlink() or not folder.is_dir():
            continue
        touched = False
        for f in sorted(folder.iterdir()):
            entry = _is_entry(f)
            if entry or (TEMPORARY_NAME.fullmatch(f.name) and f.is_file() and not f.is_symlink()):
                with contextlib.suppress(FileNotFoundError):
                    f.unlink()
                    removed += entry
                    touched = True
        if touched:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty now
    return removed


def note_build(kind: str) -> None:
    """Count one artefact of ``kind`` built by the code (a memo or cache miss)."""
    BUILD_COUNTS[kind] += 1


def builds_total() -> int:
    """Total of :data:`BUILD_COUNTS` (compare before and after a step to see if it built)."""
    return sum(BUILD_COUNTS.values())


MODEL_KIND = "model"
"""Kind of the entries holding a model's symbolic state (see :func:`attach_model`)."""
_ATTACHED = "_stratopt_cache_attached"


def attach_model(model: Any) -> bool:
    """Load the cached symbolic state of ``model`` into its memo tables; True on a hit.

    ``model`` provides ``fingerprint() -> str``, ``symbolic_state() -> dict`` and
    ``load_symbolic_state(dict)`` (:class:`stratopt.systems.strata.StratifiedSystem` does). The
    entry is keyed by the fingerprint alone and holds the union of everything built for the model
    (every bottom stratum, order and compiled function used so far): :func:`persist_model` stores
    it again whenever something new was built.
    """
    if not cache_enabled():
        return False
    key = cache_key(MODEL_KIND, model.fingerprint())
    found, state = load_entry(MODEL_KIND, key)
    if found:
        try:
            model.load_symbolic_state(state)
        except Exception as exc:  # noqa: BLE001 - a state of the wrong shape: rebuild
            warnings.warn(f"cached model state unusable ({exc}); rebuilding", CacheWarning, 2)
            found = False
        else:
            HIT_COUNTS[MODEL_KIND] += 1
    model.__dict__[_ATTACHED] = (key, builds_total())
    return found


def persist_model(model: Any) -> bool:
    """Store the symbolic state of an attached ``model`` if anything was built since the last
    load or store; True when written."""
    attached = model.__dict__.get(_ATTACHED)
    if attached is None or not cache_enabled():
        return False
    key, baseline = attached
    if builds_total() == baseline:
        return False
    written = store_entry(MODEL_KIND, key, model.symbolic_state()) is not None
    model.__dict__[_ATTACHED] = (key, builds_total())
    return written
