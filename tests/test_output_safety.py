"""Output directories: stratopt never destroys what it did not write (issue 13, build item 1).

Each data-loss case of the issue is a test: a victim directory with user files, ``-o configs``,
``retime R/plan.json -o R``, ``-o .``, concurrent runs, crashes at named points of the commit
(``STRATOPT_FAULT_INJECT``, in a small subprocess) and ``cache clear`` with a mis-set directory.
"""

from __future__ import annotations

import fcntl
import inspect
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stratopt.cli import app
from stratopt.errors import EXIT_BAD_INPUT, EXIT_OK, StratoptError
from stratopt.io import (
    FAULT_ENV,
    JOURNAL_NAME,
    MARKER_NAME,
    OutputLockedError,
    OutputRefusedError,
    atomic_directory,
    complete_interrupted_commit,
    read_marker,
    write_text_atomic,
)
from stratopt.plan import Plan

from .conftest import CONFIGS, PROBLEMS, ROOT

RESULTS_DIR = ROOT / "results"

SOLVE_OUTPUTS = ("plan.json", "trajectory.csv", "path.png", "report.md", "report.html")
FAULT_SCRIPT_TIMEOUT = 60
"""Seconds allowed for the small writer subprocess of a fault case."""


def cli(*args: str, env: dict[str, str] | None = None):
    """Run the CLI in process (no interpreter start, the imports are shared between tests)."""
    return CliRunner().invoke(app, list(args), env=env)


def user_files(directory: Path) -> dict[str, bytes]:
    """A thesis and a subfolder with notes: what a careless -o must never delete."""
    (directory / "sub").mkdir(parents=True)
    files = {"thesis.tex": b"\\section{Results}\n", "sub/notes.txt": b"do not delete\n"}
    for name, content in files.items():
        (directory / name).write_bytes(content)
    return files


def assert_intact(directory: Path, files: dict[str, bytes]) -> None:
    for name, content in files.items():
        assert (directory / name).read_bytes() == content, name


def leftovers(directory: Path) -> list[str]:
    """Staging, trash and journal files of a write into ``directory`` (beside it and in it)."""
    beside = [
        p.name for p in directory.parent.iterdir() if p.name.startswith(f".{directory.name}.")
    ]
    inside = []
    if directory.is_dir():
        inside = [
            p.name
            for p in directory.iterdir()
            if p.name.startswith(".stratopt-") and p.name != MARKER_NAME
        ]
    return sorted(beside + inside)


def test_solve_refuses_a_directory_with_user_files(tmp_path):
    victim = tmp_path / "victim"
    files = user_files(victim)
    res = cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(victim))
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert str(victim) in res.output and "--force" in res.output
    assert "nothing was written" in res.output
    assert_intact(victim, files)
    assert sorted(p.name for p in victim.iterdir()) == ["sub", "thesis.tex"]
    assert leftovers(victim) == []


def test_solve_with_force_keeps_foreign_files_and_marks_only_its_own(tmp_path):
    victim = tmp_path / "victim"
    files = user_files(victim)
    res = cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(victim), "--force", "-q")
    assert res.exit_code == EXIT_OK, res.output
    assert_intact(victim, files)
    for name in SOLVE_OUTPUTS:
        assert (victim / name).is_file(), name
    marker = read_marker(victim)
    assert marker is not None and marker["command"] == "stratopt solve"
    assert sorted(marker["files"]) == sorted(SOLVE_OUTPUTS)
    assert leftovers(victim) == []
    # marked now: a second write needs no --force, replaces the own files, keeps the user's
    with atomic_directory(victim) as tmp:
        write_text_atomic(tmp / "report.md", "new\n")
    assert_intact(victim, files)
    assert (victim / "report.md").read_text() == "new\n"
    assert not (victim / "plan.json").exists()  # stratopt's, not in the new set
    assert read_marker(victim)["files"] == ["report.md"]


def test_output_into_a_config_folder_is_refused(tmp_path):
    configs = tmp_path / "configs"
    shutil.copytree(CONFIGS, configs, ignore=shutil.ignore_patterns("sweeps", "compare"))
    before = {p.name: p.read_bytes() for p in configs.iterdir() if p.is_file()}
    assert len(before) >= 10
    config = configs / "unicycle.yaml"
    text = config.read_text().replace("../problems/", f"{PROBLEMS}/")
    config.write_text(text)
    before["unicycle.yaml"] = text.encode()
    res = cli("solve", str(config), "-o", str(configs))
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert {p.name: p.read_bytes() for p in configs.iterdir() if p.is_file()} == before


def test_a_config_with_output_directory_cannot_wipe_a_folder(tmp_path):
    victim = tmp_path / "home"
    files = user_files(victim)
    text = (CONFIGS / "unicycle.yaml").read_text().replace("../problems/", f"{PROBLEMS}/")
    config = tmp_path / "shared.yaml"
    config.write_text(text + f"\noutput: {{directory: {victim}}}\n")
    res = cli("solve", str(config))
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert_intact(victim, files)


@pytest.mark.slow  # a real retime (about 7 s on a loaded machine)
def test_retime_into_the_plans_own_directory_keeps_the_plan(tmp_path):
    run = tmp_path / "R"
    shutil.copytree(RESULTS_DIR / "unicycle", run)
    plan = (run / "plan.json").read_bytes()
    problem = str(PROBLEMS / "unicycle.yaml")
    res = cli("retime", str(run / "plan.json"), "--problem", problem, "-o", str(run), "-q")
    assert res.exit_code == EXIT_OK, res.output
    assert (run / "plan.json").read_bytes() == plan
    for name in ("timing.json", "timing.png", "timed_trajectory.csv", "report.md"):
        assert (run / name).is_file(), name
    marker = read_marker(run)
    assert "plan.json" in marker["files"] and "timing.json" in marker["files"]
    assert not (run / "trajectory.csv").exists()  # the solve's own file, replaced by the set
    assert leftovers(run) == []


@pytest.mark.slow  # a real retime (about 7 s on a loaded machine)
def test_retime_into_an_unmarked_plan_directory_is_refused_then_forced(tmp_path):
    run = tmp_path / "R"
    shutil.copytree(RESULTS_DIR / "unicycle", run)
    (run / MARKER_NAME).unlink()
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    problem = str(PROBLEMS / "unicycle.yaml")
    args = ("retime", str(run / "plan.json"), "--problem", problem, "-o", str(run), "-q")
    res = cli(*args)
    assert res.exit_code == EXIT_BAD_INPUT and "--force" in res.output
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    res = cli(*args, "--force")
    assert res.exit_code == EXIT_OK, res.output
    for name, content in before.items():  # --force replaces the new names only
        if name not in ("report.md", "report.html"):
            assert (run / name).read_bytes() == content, name
    assert "retimed" in (run / "report.md").read_text()


def test_output_dot_is_refused_then_written_in_place(tmp_path, monkeypatch):
    here = tmp_path / "work"
    files = user_files(here)
    monkeypatch.chdir(here)
    res = cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", ".")
    assert res.exit_code == EXIT_BAD_INPUT and "--force" in res.output
    res = cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", ".", "--force", "-q")
    assert res.exit_code == EXIT_OK, res.output
    assert_intact(here, files)
    for name in SOLVE_OUTPUTS:
        assert (here / name).is_file(), name
    assert leftovers(here) == [] and Path.cwd() == here


def test_a_second_run_into_a_locked_directory_fails_cleanly(tmp_path):
    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "a.txt", "1\n")
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "a.txt", "2\n")
        with pytest.raises(OutputLockedError, match="another stratopt run"), atomic_directory(out):
            pass
        res = cli("solve", str(CONFIGS / "unicycle.yaml"), "-o", str(out))
        assert res.exit_code == EXIT_BAD_INPUT and "locked" in res.output
    assert (out / "a.txt").read_text() == "2\n"
    assert leftovers(out) == []


def test_a_new_output_never_overwrites_an_input_or_a_foreign_folder(tmp_path):
    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "report.md", "1\n")
    with (
        pytest.raises(OutputRefusedError, match="an input of this run"),
        atomic_directory(out, inputs=[out / "report.md"]) as tmp,
    ):
        write_text_atomic(tmp / "report.md", "2\n")
    (out / "figures").mkdir()
    (out / "figures" / "mine.png").write_bytes(b"png")
    with (
        pytest.raises(OutputRefusedError, match="folder stratopt did not write"),
        atomic_directory(out) as tmp,
    ):
        (tmp / "figures").mkdir()
    assert (out / "report.md").read_text() == "1\n"
    assert (out / "figures" / "mine.png").read_bytes() == b"png"
    assert leftovers(out) == []


def test_a_marker_cannot_point_outside_its_directory(tmp_path):
    out = tmp_path / "out"
    outside = tmp_path / "precious.txt"
    outside.write_text("keep\n")
    out.mkdir()
    marker = {"writer": "stratopt", "files": ["../precious.txt", "/etc/passwd", "a.txt"]}
    (out / MARKER_NAME).write_text(json.dumps(marker))
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "b.txt", "b\n")
    assert outside.read_text() == "keep\n"
    assert read_marker(out)["files"] == ["b.txt"]


def test_sweep_refuses_a_directory_with_user_files(tmp_path):
    victim = tmp_path / "victim"
    files = user_files(victim)
    sweep = CONFIGS / "sweeps" / "unicycle_order_goals.yaml"
    res = cli("sweep", str(sweep), "-o", str(victim), "--workers", "1")
    assert res.exit_code == EXIT_BAD_INPUT and "--force" in res.output, res.output
    assert_intact(victim, files)
    assert sorted(p.name for p in victim.iterdir()) == ["sub", "thesis.tex"]


# --- crashes at named points of a write (a small subprocess kills itself there) ---------------

NEW_SET = ("frames", "plan.json", "report.md", "trajectory.csv")


def write_set(target: Path, tag: str) -> None:
    """A run's result set: three files and a folder; the old one has a file the new one lacks."""
    with atomic_directory(target) as tmp:
        for name in ("plan.json", "report.md", "trajectory.csv"):
            write_text_atomic(tmp / name, f"{name} {tag}\n")
        (tmp / "frames").mkdir()
        write_text_atomic(tmp / "frames" / "0.txt", f"frame {tag}\n")
        if tag == "old":
            write_text_atomic(tmp / "old-only.txt", "stratopt's, not in the new set\n")


WRITER = "\n".join(
    [
        "import sys",
        "from pathlib import Path",
        "from stratopt.io import atomic_directory, write_text_atomic",
        inspect.getsource(write_set),
        "write_set(Path(sys.argv[1]), sys.argv[2])",
    ]
)
"""A writer process that imports nothing but :mod:`stratopt.io`."""


def killed_write(target: Path, tag: str, fault: str) -> int:
    """:func:`write_set` in a subprocess that kills itself at the stage ``fault``."""
    env = {**os.environ, FAULT_ENV: fault, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", WRITER, str(target), tag],
        env=env,
        capture_output=True,
        timeout=FAULT_SCRIPT_TIMEOUT,
        check=False,
    )
    return proc.returncode


def result_set(target: Path) -> str | None:
    """``old`` / ``new`` when every own file of that write is there and complete, else None."""
    for tag in ("old", "new"):
        if (
            all((target / n).read_text() == f"{n} {tag}\n" for n in NEW_SET if n != "frames")
            and (target / "frames" / "0.txt").read_text() == f"frame {tag}\n"
        ):
            return tag
    return None


def safe_result_set(target: Path) -> str | None:
    try:
        return result_set(target)
    except OSError:
        return None


@pytest.mark.parametrize(
    "fault",
    [
        "staging",
        "staged",
        "journal",
        "install-1",
        "install-4",
        "installed",
        "removed",
        "committed",
        "install-2:SIGTERM",
    ],
)
def test_a_write_killed_at_any_stage_leaves_old_or_new_and_recovers(tmp_path, fault):
    target = tmp_path / "out"
    write_set(target, "old")
    (target / "user.txt").write_text("user file\n")
    (target / "user-dir").mkdir()
    code = killed_write(target, "new", fault)
    signame = fault.partition(":")[2] or "SIGKILL"
    assert code == -signal.Signals[signame], code
    after = safe_result_set(target)
    if fault in ("staging", "staged"):
        assert after == "old" and not (target / JOURNAL_NAME).exists()
    elif signame == "SIGTERM":  # held back until the commit was complete
        assert after == "new" and not (target / JOURNAL_NAME).exists()
    elif fault == "committed":
        assert after == "new" and not (target / "old-only.txt").exists()
    else:  # interrupted inside the commit: the journal says how to finish it
        assert (target / JOURNAL_NAME).is_file()
    assert (target / "user.txt").read_text() == "user file\n"
    # the next run finishes or discards the interrupted one, then writes its own set
    write_set(target, "new")
    assert result_set(target) == "new" and not (target / "old-only.txt").exists()
    assert (target / "user.txt").read_text() == "user file\n" and (target / "user-dir").is_dir()
    assert leftovers(target) == []


@pytest.mark.parametrize("fault", ["journal", "install-2", "installed", "removed"])
def test_a_reader_refuses_an_interrupted_commit_and_the_next_writer_completes_it(tmp_path, fault):
    """Between a commit's journal and its deletion the directory mixes old and new files. A
    reader (here :meth:`stratopt.plan.Plan.load`, what simulate, retime and animate use) changes
    nothing (issue 26, item 5: reading commands never rename or delete): it refuses the plan the
    journal replaces, naming the way out; the next writer of the folder completes the commit."""
    target = tmp_path / "out"
    write_set(target, "old")
    (target / "user.txt").write_text("user file\n")
    assert killed_write(target, "new", fault) == -signal.SIGKILL
    assert (target / JOURNAL_NAME).is_file()
    before = sorted(p.name for p in target.iterdir())
    with pytest.raises(StratoptError, match="unfinished stratopt commit"):
        Plan.load(target / "plan.json")
    assert (target / JOURNAL_NAME).is_file() and sorted(p.name for p in target.iterdir()) == before
    assert complete_interrupted_commit(target) is True  # what every writer of the folder does
    assert not (target / JOURNAL_NAME).exists()
    assert result_set(target) == "new" and not (target / "old-only.txt").exists()
    assert (target / "user.txt").read_text() == "user file\n" and leftovers(target) == []
    assert complete_interrupted_commit(target) is False  # nothing left to complete


def test_a_reader_does_not_complete_a_commit_still_running(tmp_path):
    """A journal in a directory whose lock a live run holds is that run's commit in progress:
    the reader says so (exit 2) instead of reading a mixed set or racing the writer."""
    target = tmp_path / "out"
    write_set(target, "old")
    (target / JOURNAL_NAME).write_text("{}")
    fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(OutputLockedError, match="another stratopt run"):
            complete_interrupted_commit(target)
    finally:
        os.close(fd)


@pytest.mark.parametrize("fault", ["staging", "staged", "renamed"])
def test_a_first_write_killed_leaves_nothing_or_everything(tmp_path, fault):
    target = tmp_path / "fresh"
    assert killed_write(target, "new", fault) == -signal.SIGKILL
    if fault == "renamed":
        assert result_set(target) == "new"
    else:
        assert not target.exists()
    write_set(target, "new")
    assert result_set(target) == "new" and leftovers(target) == []


# --- cache clear -------------------------------------------------------------------------------


def test_cache_clear_in_a_mis_set_directory_keeps_the_users_files(tmp_path):
    from stratopt.cache import cache_key, store_entry

    user = tmp_path / "Documents"
    (user / "drafts").mkdir(parents=True)
    (user / "empty").mkdir()
    keep = {
        "notes.tmp": b"draft",
        "drafts/chapter.tmp": b"chapter",
        "drafts/model.pkl": b"not a cache entry",
        f"drafts/{'a' * 64}.pkl": b"named like an entry, but not one",
    }
    for name, content in keep.items():
        (user / name).write_bytes(content)
    entry = store_entry("kind", cache_key("kind", "payload"), {"x": 1}, directory=user)
    assert entry is not None and entry.is_file()
    res = cli("cache", "clear", "--json", env={"STRATOPT_CACHE_DIR": str(user)})
    assert res.exit_code == EXIT_OK, res.output
    assert json.loads(res.stdout.strip().splitlines()[-1])["summary"]["removed"] == 1
    assert not entry.exists() and not entry.parent.exists()  # the cache's own, emptied folder
    for name, content in keep.items():
        assert (user / name).read_bytes() == content, name
    assert (user / "empty").is_dir()
