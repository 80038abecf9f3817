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

Entries are pickles behind a header that repeats the key and the SHA-256 of the body. A truncated,
corrupted, foreign or unreadable entry is ignored with a :class:`CacheWarning` and rebuilt; writes go
through a temporary file and :func:`os.replace`, so concurrent sweep workers writing the same entry
never leave a partial file (the last complete write wins, and every write has the same content).

The cache lives in ``$STRATOPT_CACHE_DIR`` or the user cache directory (``$XDG_CACHE_HOME/stratopt``,
by default ``~/.cache/stratopt``). ``STRATOPT_NO_CACHE=1`` (or :func:`disabled`) turns it off.
Entries are pickles: like any pickle they must only be read from a directory the user controls (the
directory is created private, mode 0700).

:data:`BUILD_COUNTS` counts the artefacts actually built (cache misses) per kind, so tests can check
that a warm run built nothing without measuring time.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import platform
import re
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
    "source_digest",
    "versions",
]

T = TypeVar("T")

CACHE_DIR_ENV = "STRATOPT_CACHE_DIR"
"""Environment variable naming the cache directory."""
NO_CACHE_ENV = "STRATOPT_NO_CACHE"
"""Environment variable that disables the cache when set to a non-empty value other than 0."""
FORMAT_VERSION = 1
"""Layout version of the entries; bump it when the stored objects change shape."""
MAGIC = b"STRATOPT-CACHE"
"""First bytes of every entry file."""
ENTRY_SUFFIX = ".pkl"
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


class CacheWarning(UserWarning):
    """A cache entry could not be used (it is rebuilt) or written (the result is still returned)."""


def cache_dir() -> Path:
    """The cache directory: ``$STRATOPT_CACHE_DIR``, else the platform's user cache dir."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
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


def _header(key: str, body: bytes) -> bytes:
    digest = hashlib.sha256(body).hexdigest()
    return MAGIC + f" {FORMAT_VERSION} {key} {digest}\n".encode()


def load_entry(kind: str, key: str, directory: Path | None = None) -> tuple[bool, Any]:
    """``(True, value)`` for a valid entry, ``(False, None)`` if absent or unusable (warned)."""
    path = _entry_path(directory or cache_dir(), kind, key)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return False, None
    except OSError as exc:
        warnings.warn(f"cache entry {path} unreadable ({exc}); rebuilding", CacheWarning, 2)
        return False, None
    head, sep, body = data.partition(b"\n")
    try:
        magic, fmt, stored_key, digest = head.decode("ascii").split(" ")
    except (UnicodeDecodeError, ValueError):
        magic = fmt = stored_key = digest = ""
    problem = None
    if not sep or magic != MAGIC.decode() or fmt != str(FORMAT_VERSION) or stored_key != key:
        problem = "bad header"
    elif hashlib.sha256(body).hexdigest() != digest:
        problem = "checksum mismatch (truncated or corrupted)"
    if problem is None:
        try:
            return True, pickle.loads(body)
        except Exception as exc:  # noqa: BLE001 - any failure to unpickle means: rebuild
            problem = f"cannot unpickle: {type(exc).__name__}: {exc}"
    warnings.warn(f"cache entry {path} ignored ({problem}); rebuilding", CacheWarning, 2)
    return False, None


def store_entry(kind: str, key: str, value: Any, directory: Path | None = None) -> Path | None:
    """Write an entry atomically (temporary file, fsync, :func:`os.replace`); None on failure."""
    path = _entry_path(directory or cache_dir(), kind, key)
    try:
        body = pickle.dumps(value, protocol=PICKLE_PROTOCOL)
    except Exception as exc:  # noqa: BLE001 - an unpicklable artefact is a bug, not a user error
        warnings.warn(f"cannot cache {kind} artefact: {type(exc).__name__}: {exc}", CacheWarning, 2)
        return None
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        _mark(path.parent.parent)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(_header(key, body))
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
    """Write :data:`CACHE_MARKER` into the cache root if it is missing."""
    marker = directory / CACHE_MARKER
    if not marker.is_file():
        marker.write_text(f"stratopt cache, entry format {FORMAT_VERSION}\n", encoding="utf-8")


def _is_entry(path: Path) -> bool:
    """True for a regular file named like an entry that starts with :data:`MAGIC`."""
    if not ENTRY_NAME.fullmatch(path.name) or path.is_symlink() or not path.is_file():
        return False
    try:
        with path.open("rb") as fh:
            return fh.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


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
    """Where the cache is, and how many entries and bytes it holds per kind."""

    directory: Path
    enabled: bool
    entries: dict[str, int]
    bytes: dict[str, int]

    def lines(self) -> list[str]:
        """Human-readable summary."""
        state = "enabled" if self.enabled else "disabled"
        out = [f"cache directory {self.directory} ({state})"]
        for kind in sorted(self.entries):
            out.append(f"  {kind}: {self.entries[kind]} entries, {self.bytes[kind] / 1e6:.2f} MB")
        if not self.entries:
            out.append("  empty")
        return out


def cache_info(directory: Path | None = None) -> CacheInfo:
    """Count the entries of the cache directory per kind."""
    directory = directory or cache_dir()
    entries: Counter[str] = Counter()
    sizes: Counter[str] = Counter()
    if directory.is_dir():
        for f in directory.glob(f"*/*{ENTRY_SUFFIX}"):
            entries[f.parent.name] += 1
            sizes[f.parent.name] += f.stat().st_size
    return CacheInfo(directory, cache_enabled(), dict(entries), dict(sizes))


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
