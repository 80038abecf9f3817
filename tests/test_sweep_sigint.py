"""Ctrl-C of ``stratopt sweep``: one line, exit 130, no traceback, no temporary folder left
(issue 26, item 7).

The SIGINT goes to the whole process group, as Ctrl-C in a terminal sends it (the sweep, its fork
server, its workers), or to the sweep process alone; ``benchmarks/sweep_sigint.py`` runs 20 seeded
times, these tests a few. Every run has a private ``$TMPDIR`` whose entries are its leftovers.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from benchmarks.sweep_sigint import EARLIEST, EXIT_INTERRUPTED, LATEST, TRACEBACK, run_case
from stratopt.sweep import run_sweep
from stratopt.sweep.tempdirs import (
    CASE_KIND,
    MULTIPROCESSING_KIND,
    STALE_AGE,
    SWEEP_KIND,
    owned_prefix,
    remove_stale,
)
from tests.conftest import CONFIGS

SEED = 2026
TIMES = 3
"""Seeded SIGINT times per target, in the fault suite's interval."""
_times = random.Random(SEED)
CASES = [
    (round(_times.uniform(EARLIEST, LATEST), 3), target)
    for target in ("group", "process")
    for _ in range(TIMES)
]
SHORT_TMP = Path("/tmp")
OLD = 2 * STALE_AGE
"""Age in seconds of a planted stale folder."""


@pytest.mark.parametrize(("when", "target"), CASES, ids=[f"{t}-{w}" for w, t in CASES])
def test_sigint_one_line_exit_130_no_traceback_no_leftovers(
    tmp_path: Path, when: float, target: str
) -> None:
    # a short $TMPDIR: the fork server's socket is then in the sweep's stratopt-mp-<pid>-* folder
    work = Path(tempfile.mkdtemp(prefix="sigint-", dir=SHORT_TMP if SHORT_TMP.is_dir() else None))
    try:
        case = run_case(when, target, work, os.environ.get("STRATOPT_CACHE_DIR"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    assert case.sent, "the sweep ended before its SIGINT"
    assert case.exit_code == EXIT_INTERRUPTED, case.stderr
    assert case.lines == 1, case.stderr
    assert case.first_line.startswith("error: interrupted (SIGINT)"), case.stderr
    assert TRACEBACK not in case.stderr
    assert case.leftovers == []


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _plant(directory: Path, name: str, age: float) -> Path:
    path = directory / name
    (path / "case").mkdir(parents=True)
    (path / "case" / "plan.json").write_text("{}", encoding="utf-8")
    stamp = time.time() - age
    os.utime(path, (stamp, stamp))
    return path


def test_remove_stale_takes_only_old_folders_of_dead_owners(tmp_path: Path) -> None:
    dead = _dead_pid()
    stale = [
        _plant(tmp_path, f"stratopt-{kind}-{dead}-abc", OLD)
        for kind in (SWEEP_KIND, CASE_KIND, MULTIPROCESSING_KIND)
    ]
    young = _plant(tmp_path, f"stratopt-{SWEEP_KIND}-{dead}-young", 0.0)
    alive = _plant(tmp_path, owned_prefix(SWEEP_KIND) + "live", OLD)
    foreign = _plant(tmp_path, "pymp-unrelated", OLD)
    other = _plant(tmp_path, f"stratopt-other-{dead}-x", OLD)
    target = _plant(tmp_path, "target", OLD)
    link = tmp_path / f"stratopt-{SWEEP_KIND}-{dead}-link"
    link.symlink_to(target, target_is_directory=True)
    removed = remove_stale(tmp_path)
    assert sorted(removed) == sorted(p.name for p in stale)
    assert not any(p.exists() for p in stale)
    for kept in (young, alive, foreign, other, target):
        assert (kept / "case" / "plan.json").is_file()
    assert link.is_symlink()


def test_sweep_removes_stale_folders_and_leaves_none_of_its_own(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    private = tmp_path / "tmp"
    private.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(private))
    stale = _plant(private, f"stratopt-{SWEEP_KIND}-{_dead_pid()}-old", OLD)
    sweep = tmp_path / "one.yaml"
    sweep.write_text(
        f"name: one\nbase: {CONFIGS / 'unicycle.yaml'}\noutput: {tmp_path / 'out'}\n"
        "parameters:\n  planner.order: [2]\n",
        encoding="utf-8",
    )
    result = run_sweep(sweep, workers=1)
    assert result.ran == 1
    assert not stale.exists()
    # the process's multiprocessing folder lives as long as the process (its fork server): ours,
    # or multiprocessing's own in a deep $TMPDIR
    process_wide = (f"stratopt-{MULTIPROCESSING_KIND}-", "pymp-")
    assert [p.name for p in private.iterdir() if not p.name.startswith(process_wide)] == []


def _sleep_briefly(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


SLOW_CLEANUP = 0.2
"""Seconds a semaphore's finaliser takes outside the main thread in the test below."""


def test_stopped_pool_is_left_with_its_manager_thread_ended(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """After a stop, no pool thread outlives the sweep's handling of it: the program ends with
    ``os._exit``, and a manager thread still finalising the pool's queues then left the resource
    tracker to report a leaked semaphore (the CI failure of session 10: 1 Ctrl-C in 40). The
    finalisers are slowed outside the main thread, which makes the race certain."""
    import threading
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import synchronize

    from stratopt.sweep.runner import _pool_context, _shut_down_stopped, _stop_workers

    cleanup = synchronize.SemLock._cleanup

    def slow_cleanup(name: str) -> None:
        if threading.current_thread() is not threading.main_thread():
            time.sleep(SLOW_CLEANUP)
        cleanup(name)

    monkeypatch.setattr(synchronize.SemLock, "_cleanup", staticmethod(slow_cleanup))
    pool = ProcessPoolExecutor(1, mp_context=_pool_context())
    future = pool.submit(_sleep_briefly, 30.0)
    time.sleep(0.5)  # the worker runs the task
    manager = pool._executor_manager_thread
    assert manager is not None and manager.is_alive()
    _stop_workers(pool)
    _shut_down_stopped(pool)
    assert not manager.is_alive()
    assert future.done()


# --------------------------------------------------------------------------- a deep $TMPDIR
DEEP_NAME_LENGTH = 120
"""Characters of a temporary folder too deep for the fork server's socket (107 bytes)."""


def _deep_folder(base: Path) -> Path:
    deep = base / ("d" * (DEEP_NAME_LENGTH - len(str(base)) - 1))
    deep.mkdir()
    return deep


def test_a_deep_tmpdir_puts_the_socket_folder_in_a_short_system_folder(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``$TMPDIR`` too deep for a Unix socket: the multiprocessing folder goes to the first short
    system folder; a stale one of a dead sweep there is removed, a live one's is not."""
    from stratopt.sweep import tempdirs

    short = Path(tempfile.mkdtemp(prefix="s-", dir=SHORT_TMP))
    try:
        deep = _deep_folder(short)
        monkeypatch.setattr(tempfile, "tempdir", str(deep))
        monkeypatch.setattr(tempdirs, "SHORT_TEMP_DIRS", (str(short / "missing"), str(short)))
        assert tempdirs.socket_folder_parent() == str(short)
        dead = _plant(short, f"stratopt-{MULTIPROCESSING_KIND}-{_dead_pid()}-old", OLD)
        alive = _plant(short, f"stratopt-{MULTIPROCESSING_KIND}-{os.getpid()}-old", OLD)
        other_kind = _plant(short, f"stratopt-{SWEEP_KIND}-{_dead_pid()}-old", OLD)
        assert tempdirs.remove_stale() == [dead.name]
        assert alive.exists() and other_kind.exists()  # only mp folders in a system folder
    finally:
        shutil.rmtree(short, ignore_errors=True)


def test_a_tmpdir_too_deep_everywhere_is_refused_with_the_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from stratopt.errors import StratoptError
    from stratopt.sweep import tempdirs

    monkeypatch.setattr(tempfile, "tempdir", str(_deep_folder(tmp_path)))
    monkeypatch.setattr(tempdirs, "SHORT_TEMP_DIRS", ())
    with pytest.raises(StratoptError, match=r"too deep.*107 bytes.*set TMPDIR"):
        tempdirs.socket_folder_parent()


def test_a_sweep_in_a_deep_tmpdir_runs_and_leaves_nothing(tmp_path: Path) -> None:
    """The CLI in a fresh process (its fork server starts there) with ``$TMPDIR`` 120
    characters deep: exit 0 (was "AF_UNIX path too long" on Python 3.10-3.12)."""
    deep = _deep_folder(Path(tempfile.mkdtemp(prefix="deep-", dir=SHORT_TMP)))
    try:
        sweep = tmp_path / "one.yaml"
        sweep.write_text(
            f"name: one\nbase: {CONFIGS / 'unicycle.yaml'}\noutput: {tmp_path / 'out'}\n"
            "parameters:\n  planner.order: [2]\n",
            encoding="utf-8",
        )
        env = dict(os.environ, TMPDIR=str(deep))
        proc = subprocess.Popen(
            [sys.executable, "-m", "stratopt", "sweep", str(sweep), "--workers", "1", "-q"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        _, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr
        assert list(deep.iterdir()) == []
        # its socket folder was in /tmp, and went with the process
        assert list(SHORT_TMP.glob(f"stratopt-{MULTIPROCESSING_KIND}-{proc.pid}-*")) == []
    finally:
        shutil.rmtree(deep.parent, ignore_errors=True)
