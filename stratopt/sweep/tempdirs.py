"""The temporary folders of a local sweep: named after their owner process, removed on every exit.

A local sweep writes below the system's temporary folder (``$TMPDIR``) only in folders whose
names carry the id of the process that owns them (``stratopt-<kind>-<pid>-<random>``):

* ``stratopt-sweep-<pid>-*``: one per sweep, created by the sweep process before its pool starts
  and removed after its workers have ended (a normal end, an error, SIGINT, SIGTERM,
  ``--max-time``); the workers write each case's files in a ``stratopt-case-<pid>-*`` folder
  inside it, so a worker terminated in the middle of a case leaves nothing outside it;
* ``stratopt-mp-<pid>-*``: the folder of :mod:`multiprocessing` (the fork server's socket), which
  would otherwise be an anonymous ``pymp-*`` folder; it lives as long as the process (the fork
  server serves every sweep of the process) and is removed by multiprocessing's own exit
  finaliser. Where ``$TMPDIR`` is too deep for the socket's path (107 bytes), it is made in a
  short system folder (``/tmp``, ``/var/tmp``) instead.

A process killed with SIGKILL removes nothing; the next sweep removes such stale folders
(:func:`remove_stale`): a real folder (not a symbolic link) with one of these names, owned by
this user, not modified for :data:`STALE_AGE` seconds, whose owner process is not alive.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "CASE_KIND",
    "MULTIPROCESSING_KIND",
    "STALE_AGE",
    "SWEEP_KIND",
    "owned_prefix",
    "remove_stale",
    "socket_folder_parent",
    "sweep_temp_root",
    "use_owned_multiprocessing_dir",
]

SWEEP_KIND = "sweep"
"""Kind of the per-sweep folder (the workers' case folders are inside it)."""
CASE_KIND = "case"
"""Kind of a case's folder (a worker writes the case's files there, then returns them)."""
MULTIPROCESSING_KIND = "mp"
"""Kind of the folder used by :mod:`multiprocessing` (the fork server's socket)."""
STALE_AGE = 600.0
"""Seconds since its last change after which a folder of a dead owner is removed."""
_OWNED_NAME = re.compile(
    rf"^stratopt-(?P<kind>{SWEEP_KIND}|{CASE_KIND}|{MULTIPROCESSING_KIND})-(?P<pid>\d+)-"
)
_MULTIPROCESSING_TEMPDIR_KEY = "tempdir"
"""Key of multiprocessing's folder in the process's ``_config`` (see ``util.get_temp_dir``)."""
_MULTIPROCESSING_EXIT_PRIORITY = -100
"""Exit priority of multiprocessing's own removal of its folder (after every other finaliser)."""
MAX_SOCKET_PATH = 107
"""Longest path of a Unix socket (``sun_path`` holds 108 bytes with its final NUL)."""
LISTENER_NAME_LENGTH = len("/listener-") + 8
"""Length the fork server's socket adds to multiprocessing's folder (``/listener-XXXXXXXX``)."""
SHORT_TEMP_DIRS = ("/tmp", "/var/tmp")
"""Short system folders for the fork server's socket when ``$TMPDIR`` is too deep for one (the
fallback CPython 3.13 took for the same limit; 3.10-3.12 fail with "AF_UNIX path too long")."""


def owned_prefix(kind: str) -> str:
    """The name prefix of a temporary folder of ``kind`` owned by this process."""
    return f"stratopt-{kind}-{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (one of another user counts as alive)."""
    if pid <= 0:
        return True  # not a process id: never treated as dead
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def remove_stale(
    directory: Path | None = None, *, age: float = STALE_AGE, now: float | None = None
) -> list[str]:
    """Remove the folders left by killed sweeps in ``directory`` (default: ``$TMPDIR``, and the
    short system folders where a sweep puts its multiprocessing folder when ``$TMPDIR`` is too
    deep for its socket: :func:`socket_folder_parent`).

    Parameters
    ----------
    directory : Path, optional
        Where to look (the system's temporary folder by default).
    age : float
        Seconds since the last change below which a folder is kept (:data:`STALE_AGE`).
    now : float, optional
        The current time (:func:`time.time` by default).

    Returns
    -------
    list of str
        The names of the folders removed. A folder is removed only if its name is one of a
        sweep's (``stratopt-<kind>-<pid>-*``; in a short system folder, ``stratopt-mp-<pid>-*``
        only), it is a real folder owned by this user, it was not changed for ``age`` seconds and
        no process ``pid`` is alive. Errors are ignored: the cleaning never stops a sweep.
    """
    now = time.time() if now is None else now
    if directory is not None:
        return _remove_stale_in(Path(directory), age, now, kinds=None)
    base = tempfile.gettempdir()
    removed = _remove_stale_in(Path(base), age, now, kinds=None)
    if not _socket_fits(base):
        for folder in SHORT_TEMP_DIRS:
            if os.path.isdir(folder):
                removed += _remove_stale_in(Path(folder), age, now, kinds={MULTIPROCESSING_KIND})
    return removed


def _remove_stale_in(root: Path, age: float, now: float, kinds: set[str] | None) -> list[str]:
    """:func:`remove_stale` in one folder, for the folder kinds ``kinds`` (None: every kind)."""
    uid = os.getuid() if hasattr(os, "getuid") else None
    removed: list[str] = []
    try:
        entries = list(os.scandir(root))
    except OSError:
        return removed
    for entry in entries:
        match = _OWNED_NAME.match(entry.name)
        if match is None or (kinds is not None and match["kind"] not in kinds):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISDIR(info.st_mode) or (uid is not None and info.st_uid != uid):
            continue
        if now - info.st_mtime < age or _pid_alive(int(match["pid"])):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        if not os.path.lexists(entry.path):
            removed.append(entry.name)
    return removed


@contextlib.contextmanager
def sweep_temp_root() -> Iterator[Path]:
    """A ``stratopt-sweep-<pid>-*`` folder for one sweep, removed with everything in it on exit."""
    path = Path(tempfile.mkdtemp(prefix=owned_prefix(SWEEP_KIND)))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _socket_fits(folder: str) -> bool:
    """Whether the fork server's socket in a new ``stratopt-mp-<pid>-*`` folder of ``folder``
    fits a Unix socket's path (:data:`MAX_SOCKET_PATH`; the random part is 8 characters)."""
    name = owned_prefix(MULTIPROCESSING_KIND) + "x" * 8
    return len(os.fsencode(os.path.join(folder, name))) + LISTENER_NAME_LENGTH <= MAX_SOCKET_PATH


def socket_folder_parent() -> str:
    """Where the sweep's multiprocessing folder goes: ``$TMPDIR``, or where its fork server's
    socket would not fit there, the first writable folder of :data:`SHORT_TEMP_DIRS`.

    Raises
    ------
    stratopt.errors.StratoptError
        Neither fits (the message names ``$TMPDIR``, its length and the limit).
    """
    from stratopt.errors import StratoptError

    base = tempfile.gettempdir()
    if _socket_fits(base):
        return base
    for folder in SHORT_TEMP_DIRS:
        if os.path.isdir(folder) and os.access(folder, os.W_OK | os.X_OK) and _socket_fits(folder):
            return folder
    raise StratoptError(
        f"the temporary folder {base} ($TMPDIR, {len(os.fsencode(base))} bytes) is too deep for "
        f"the sweep's worker socket (a Unix socket path holds {MAX_SOCKET_PATH} bytes), and none "
        f"of {', '.join(SHORT_TEMP_DIRS)} is writable: set TMPDIR to a shorter folder"
    )


def use_owned_multiprocessing_dir() -> Path | None:
    """Have :mod:`multiprocessing` use a ``stratopt-mp-<pid>-*`` folder instead of ``pymp-*``.

    Only where this process has no multiprocessing folder yet. The folder is made in
    ``$TMPDIR``, or where the fork server's socket would not fit there (:data:`MAX_SOCKET_PATH`),
    in a short system folder (:func:`socket_folder_parent`); it is removed at exit by a finaliser
    of the same priority as multiprocessing's own, and a killed sweep's is removed by the next
    (:func:`remove_stale` looks in both). Returns the folder in use (``None`` where
    multiprocessing does not expose it).
    """
    from multiprocessing import process, util

    config = getattr(process.current_process(), "_config", None)
    if not isinstance(config, dict):
        return None
    current = config.get(_MULTIPROCESSING_TEMPDIR_KEY)
    if current is not None:
        return Path(current)
    path = tempfile.mkdtemp(prefix=owned_prefix(MULTIPROCESSING_KIND), dir=socket_folder_parent())
    util.Finalize(
        None,
        shutil.rmtree,
        args=(path,),
        kwargs={"ignore_errors": True},
        exitpriority=_MULTIPROCESSING_EXIT_PRIORITY,
    )
    config[_MULTIPROCESSING_TEMPDIR_KEY] = path
    return Path(path)
