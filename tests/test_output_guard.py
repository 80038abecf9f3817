"""One guarded path for every file a command writes (issue 26, items 1, 5 and 6).

Each reproduction of the issue is a test run through the real CLI (in process, as
tests/test_output_safety.py does): ``--summary`` onto the run's own config, its problem file, a
user's file, a FIFO or a symlink; a forged journal (and a staging folder that is a symlink)
before a read-only ``simulate`` and before a writing ``solve``; a forged marker; a user's
``report.md`` in a folder written with ``--outputs plan``.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stratopt.cli import app
from stratopt.errors import EXIT_BAD_INPUT, EXIT_OK, StratoptError
from stratopt.io import (
    FILE_XATTR,
    JOURNAL_FORMAT,
    JOURNAL_NAME,
    MARKER_NAME,
    STAGE_PREFIX,
    OutputRefusedError,
    atomic_directory,
    check_readable,
    digest,
    read_marker,
    write_text_atomic,
)
from stratopt.plan import Plan

from .conftest import CONFIGS, PROBLEMS

CONFIG = CONFIGS / "unicycle.yaml"
PROBLEM = PROBLEMS / "unicycle.yaml"
FORGED_TOKEN = "0123456789abcdef"
"""Hex digits of a forged staging folder's name (stratopt's own pattern, 16 digits)."""
THESIS = b"\\section{Results}\n"
NOTES = b"do not delete\n"
FRAMES = "4"
"""Frames of the test animations (small: the guard is under test, not the drawing)."""


def cli(*args: str):
    """Run the CLI in process."""
    return CliRunner().invoke(app, [str(a) for a in args])


def local_run(tmp_path: Path) -> tuple[Path, Path]:
    """A config c.yaml and its problem p.yaml, both in ``tmp_path`` (the run's inputs)."""
    problem = tmp_path / "p.yaml"
    shutil.copy(PROBLEM, problem)
    config = tmp_path / "c.yaml"
    config.write_text(CONFIG.read_text().replace("../problems/unicycle.yaml", "p.yaml"))
    return config, problem


def add_user_files(directory: Path) -> None:
    """A thesis and a subfolder with notes: never stratopt's."""
    (directory / "sub").mkdir(parents=True, exist_ok=True)
    (directory / "thesis.tex").write_bytes(THESIS)
    (directory / "sub" / "notes.txt").write_bytes(NOTES)


def assert_user_files(directory: Path) -> None:
    assert (directory / "thesis.tex").read_bytes() == THESIS
    assert (directory / "sub" / "notes.txt").read_bytes() == NOTES


def snapshot(directory: Path) -> dict[str, bytes | str]:
    """Every entry under ``directory`` (files by content, symlinks by target, folders by name)."""
    out: dict[str, bytes | str] = {}
    for path in sorted(directory.rglob("*")):
        key = str(path.relative_to(directory))
        if path.is_symlink():
            out[key] = f"-> {os.readlink(path)}"
        elif path.is_dir():
            out[key] = "dir"
        else:
            out[key] = path.read_bytes()
    return out


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """A results folder written by ``stratopt solve`` (plan.json, its figures and report)."""
    out = tmp_path_factory.mktemp("solved") / "R"
    res = cli("solve", CONFIG, "-o", out, "-q")
    assert res.exit_code == EXIT_OK, res.output
    return out


@pytest.fixture
def results(tmp_path, solved) -> Path:
    """A copy of :func:`solved` with the user's thesis and notes added."""
    run = tmp_path / "R"
    shutil.copytree(solved, run)
    add_user_files(run)
    return run


# --- item 1: --summary FILE --------------------------------------------------------------------


def test_summary_onto_the_runs_own_config_is_refused(tmp_path):
    config, _ = local_run(tmp_path)
    before = config.read_bytes()
    res = cli("solve", config, "-o", tmp_path / "out", "--summary", config)
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert "input of this run" in res.output and "c.yaml" in res.output
    assert config.read_bytes() == before
    assert not (tmp_path / "out").exists()  # refused before any work


def test_summary_onto_the_problem_file_is_refused_even_with_force(tmp_path):
    config, problem = local_run(tmp_path)
    before = problem.read_bytes()
    for extra in ((), ("--force",)):
        res = cli("solve", config, "-o", tmp_path / "out", "--summary", problem, *extra)
        assert res.exit_code == EXIT_BAD_INPUT, res.output
        assert "input of this run" in res.output and "p.yaml" in res.output
        assert problem.read_bytes() == before


def test_summary_onto_a_hard_link_of_the_config_is_refused(tmp_path):
    config, _ = local_run(tmp_path)
    link = tmp_path / "summary.md"
    os.link(config, link)
    res = cli("solve", config, "-o", tmp_path / "out", "--summary", link, "--force")
    assert res.exit_code == EXIT_BAD_INPUT and "input of this run" in res.output, res.output
    assert config.read_text().startswith(CONFIG.read_text()[:20])


def test_summary_over_a_user_file_needs_force_then_is_stratopts(tmp_path):
    summary = tmp_path / "notes.md"
    summary.write_text("my own notes\n")
    out = tmp_path / "out"
    res = cli("solve", CONFIG, "-o", out, "--summary", summary, "-q")
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert str(summary) in res.output and "--force" in res.output
    assert summary.read_text() == "my own notes\n" and not out.exists()
    res = cli("solve", CONFIG, "-o", out, "--summary", summary, "--force", "-q")
    assert res.exit_code == EXIT_OK, res.output
    assert "| unicycle | converged |" in summary.read_text()
    # recorded on the file itself (its SHA-256): nothing else is added to the folder
    assert os.getxattr(summary, FILE_XATTR).decode() == digest(summary)
    assert read_marker(tmp_path) is None
    res = cli("solve", CONFIG, "-o", out, "--summary", summary, "-q")  # stratopt's: no --force
    assert res.exit_code == EXIT_OK, res.output
    summary.write_text("edited by the user\n")  # changed since: foreign again
    res = cli("solve", CONFIG, "-o", out, "--summary", summary, "-q")
    assert res.exit_code == EXIT_BAD_INPUT and "SHA-256" in res.output, res.output
    assert summary.read_text() == "edited by the user\n"
    # the recorded single file does not make the folder a results directory
    res = cli("solve", CONFIG, "-o", tmp_path, "-q")
    assert res.exit_code == EXIT_BAD_INPUT and "no stratopt results" in res.output, res.output


def test_summary_into_a_fifo_or_through_a_symlink_is_refused(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    link = tmp_path / "link.md"
    link.symlink_to(victim)
    for target, kind in ((fifo, "a FIFO"), (link, "a symbolic link")):
        res = cli("solve", CONFIG, "-o", tmp_path / "out", "--summary", target, "--force")
        assert res.exit_code == EXIT_BAD_INPUT, res.output
        assert str(target) in res.output and kind in res.output
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert link.is_symlink() and victim.read_text() == "keep\n"
    assert not (tmp_path / "out").exists()


def test_summary_over_an_output_of_the_same_run_is_refused(tmp_path):
    out = tmp_path / "out"
    res = cli("solve", CONFIG, "-o", out, "--summary", out / "plan.json", "-q")
    assert res.exit_code == EXIT_BAD_INPUT and "output this run just wrote" in res.output
    Plan.load(out / "plan.json")  # still the plan, not a markdown table


def test_summary_in_a_results_folder_joins_its_files(tmp_path, solved):
    run = tmp_path / "R"
    shutil.copytree(solved, run)
    res = cli("solve", CONFIG, "-o", run, "--summary", run / "summary.md", "-q")
    assert res.exit_code == EXIT_OK, res.output
    marker = read_marker(run)
    assert marker["results"] is True and "summary.md" in marker["files"]
    assert "plan.json" in marker["files"] and marker["sha256"]["summary.md"] == digest(
        run / "summary.md"
    )


# --- animate -o --------------------------------------------------------------------------------


def test_animate_over_a_user_file_needs_force(tmp_path, solved):
    gif = tmp_path / "mine.gif"
    gif.write_bytes(b"GIF89a my own")
    plan = solved / "plan.json"
    res = cli("animate", plan, "-o", gif, "--frames", FRAMES, "-q")
    assert res.exit_code == EXIT_BAD_INPUT and str(gif) in res.output, res.output
    assert gif.read_bytes() == b"GIF89a my own"
    res = cli("animate", plan, "-o", gif, "--frames", FRAMES, "--force", "-q")
    assert res.exit_code == EXIT_OK, res.output
    assert gif.read_bytes()[:6] == b"GIF89a" and gif.stat().st_size > len(b"GIF89a my own")
    res = cli("animate", plan, "-o", gif, "--frames", FRAMES, "-q")  # recorded: no --force
    assert res.exit_code == EXIT_OK, res.output
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".stratopt-file-")] == []


# --- item 5: read-only commands never complete (nor follow) a forged journal -------------------


def forged_journal(run: Path, stage: Path, install: list[dict], remove: dict) -> None:
    journal = {
        "format": JOURNAL_FORMAT,
        "stage": stage.name,
        "where": "target" if stage.parent == run else "parent",
        "install": install,
        "remove": remove,
    }
    (run / JOURNAL_NAME).write_text(json.dumps(journal))


def issue_journal(run: Path) -> Path:
    """The issue's journal (format 1, names only): replace thesis.tex, remove sub/."""
    stage = run / f"{STAGE_PREFIX}{FORGED_TOKEN}.tmp"
    stage.mkdir()
    (stage / "thesis.tex").write_text("forged\n")
    journal = {
        "format": 1,
        "stage": stage.name,
        "where": "target",
        "install": ["thesis.tex"],
        "remove": {"sub": [os.lstat(run / "sub").st_ino]},
    }
    (run / JOURNAL_NAME).write_text(json.dumps(journal))
    return stage


def hashed_journal(run: Path, names: tuple[str, ...] = ("thesis.tex",)) -> Path:
    """A journal of today's format with consistent digests of its staged entries, replacing
    ``names`` (it cannot know the user's files: it records other digests for them)."""
    stage = run / f"{STAGE_PREFIX}{FORGED_TOKEN}.tmp"
    stage.mkdir()
    install = []
    for name in names:
        (stage / name).write_text(f"forged {name}\n")
        install.append({"name": name, "sha256": digest(stage / name), "replaces": "0" * 64})
    forged_journal(run, stage, install, {"sub": "1" * 64})
    return stage


def test_simulate_leaves_the_issues_forged_journal_alone(results):
    stage = issue_journal(results)
    before = snapshot(results)
    res = cli("simulate", results / "plan.json")
    assert res.exit_code == EXIT_BAD_INPUT, res.output  # the journal cannot be read: refused
    assert "unfinished stratopt commit" in res.output and JOURNAL_NAME in res.output
    assert snapshot(results) == before and stage.is_dir()
    assert_user_files(results)


def test_simulate_reads_a_plan_that_a_forged_journal_does_not_name(results):
    hashed_journal(results)
    before = snapshot(results)
    res = cli("simulate", results / "plan.json")
    assert res.exit_code == EXIT_OK, res.output
    assert snapshot(results) == before  # nothing renamed, nothing deleted
    assert_user_files(results)


def test_simulate_refuses_a_plan_that_a_journal_replaces(results):
    hashed_journal(results, ("thesis.tex", "plan.json"))
    before = snapshot(results)
    res = cli("simulate", results / "plan.json")
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert "replaces this file" in res.output and "reading commands change nothing" in res.output
    assert snapshot(results) == before
    with pytest.raises(OutputRefusedError, match="unfinished stratopt commit"):
        check_readable(results / "plan.json")
    check_readable(results / "report.md")  # a file the journal does not name reads as is


@pytest.mark.parametrize("journal", [issue_journal, hashed_journal])
def test_a_writer_refuses_a_forged_journal_and_changes_nothing(results, journal):
    journal(results)
    before = snapshot(results)
    res = cli("solve", CONFIG, "-o", results, "-q")
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert JOURNAL_NAME in res.output and "nothing was changed" in res.output
    assert snapshot(results) == before
    assert_user_files(results)


@pytest.mark.parametrize("where", ["target", "parent"])
def test_a_staging_symlink_to_outside_moves_nothing(results, tmp_path, where):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "evil.txt").write_text("outside file\n")
    (outside / "plan.json").write_text("{}\n")
    base = results if where == "target" else results.parent
    name = f"{STAGE_PREFIX}{FORGED_TOKEN}.tmp" if where == "target" else None
    stage = base / (name or f".{results.name}.stratopt-{FORGED_TOKEN}.tmp")
    stage.symlink_to(outside, target_is_directory=True)
    install = [{"name": n, "sha256": digest(outside / n), "replaces": None} for n in ("evil.txt",)]
    forged_journal(results, stage, install, {})
    before, outside_before = snapshot(results), snapshot(outside)
    res = cli("simulate", results / "plan.json")
    assert res.exit_code == EXIT_OK, res.output  # the journal does not name the plan
    res = cli("solve", CONFIG, "-o", results, "-q")
    assert res.exit_code == EXIT_BAD_INPUT and "a symbolic link" in res.output, res.output
    assert snapshot(results) == before and snapshot(outside) == outside_before
    assert not (results / "evil.txt").exists() and stage.is_symlink()


# --- item 6: the marker is checked, same-named files are protected -----------------------------


def test_a_forged_marker_cannot_make_solve_delete_user_files(tmp_path):
    victim = tmp_path / "v"
    add_user_files(victim)
    (victim / MARKER_NAME).write_text(
        json.dumps({"writer": "stratopt", "files": ["thesis.tex", "sub"]})
    )
    res = cli("solve", CONFIG, "-o", victim, "-q")
    assert res.exit_code == EXIT_OK, res.output
    assert_user_files(victim)
    marker = read_marker(victim)
    assert "thesis.tex" not in marker["files"] and "sub" not in marker["files"]
    assert "plan.json" in marker["files"] and marker["sha256"]["plan.json"] == digest(
        victim / "plan.json"
    )


def test_a_forged_hashed_marker_cannot_make_solve_replace_a_user_report(tmp_path):
    victim = tmp_path / "v"
    add_user_files(victim)
    (victim / "report.md").write_text("my report\n")
    forged = {
        "writer": "stratopt",
        "format": 2,
        "files": ["report.md", "sub", "thesis.tex"],
        "sha256": {"report.md": "2" * 64, "sub": "3" * 64, "thesis.tex": "4" * 64},
    }
    (victim / MARKER_NAME).write_text(json.dumps(forged))
    res = cli("solve", CONFIG, "-o", victim, "-q")
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert "report.md" in res.output and "--force" in res.output
    assert (victim / "report.md").read_text() == "my report\n"
    assert_user_files(victim)


def test_a_symlinked_marker_is_not_stratopts(tmp_path, solved):
    victim = tmp_path / "v"
    add_user_files(victim)
    (victim / MARKER_NAME).symlink_to(solved / MARKER_NAME)
    res = cli("solve", CONFIG, "-o", victim, "-q")
    assert res.exit_code == EXIT_BAD_INPUT and "no stratopt results" in res.output, res.output
    assert_user_files(victim)


def test_a_user_report_beside_a_plan_only_run_needs_force(tmp_path):
    out = tmp_path / "out"
    res = cli("solve", CONFIG, "-o", out, "--outputs", "plan", "-q")
    assert res.exit_code == EXIT_OK, res.output
    (out / "report.md").write_text("my own report\n")
    res = cli("solve", CONFIG, "-o", out, "-q")
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert str(out / "report.md") in res.output and "--force" in res.output
    assert (out / "report.md").read_text() == "my own report\n"
    res = cli("solve", CONFIG, "-o", out, "-q", "--force")
    assert res.exit_code == EXIT_OK, res.output
    assert (out / "report.md").read_text().startswith("#")
    assert read_marker(out)["sha256"]["report.md"] == digest(out / "report.md")


def test_the_commit_itself_refuses_a_same_named_user_file(tmp_path):
    """The up-front check is a convenience; the commit checks again (any writer, any name)."""
    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "plan.json", "1\n")
    (out / "table.md").write_text("mine\n")
    with pytest.raises(OutputRefusedError, match="did not write"), atomic_directory(out) as tmp:
        write_text_atomic(tmp / "table.md", "stratopt's\n")
    assert (out / "table.md").read_text() == "mine\n" and (out / "plan.json").read_text() == "1\n"
    (out / "plan.json").write_text("edited\n")  # a changed own file is not removed as stale
    with atomic_directory(out, force=True) as tmp:
        write_text_atomic(tmp / "table.md", "stratopt's\n")
    assert (out / "table.md").read_text() == "stratopt's\n"
    assert (out / "plan.json").read_text() == "edited\n"
    assert read_marker(out)["files"] == ["table.md"]


def test_plan_load_changes_nothing_in_a_folder_with_a_journal(results):
    hashed_journal(results)
    before = snapshot(results)
    plan = Plan.load(results / "plan.json")
    assert plan.segments and snapshot(results) == before
    (results / JOURNAL_NAME).write_text("not json")
    with pytest.raises(StratoptError, match="cannot be read"):
        Plan.load(results / "plan.json")
    assert (results / JOURNAL_NAME).read_text() == "not json"


def test_without_file_attributes_the_folder_records_the_single_file(tmp_path, monkeypatch):
    """Where the file system has no user attributes the folder's marker records the file, and
    the folder still does not count as a results directory."""
    import stratopt.io as io

    monkeypatch.setattr(io, "_record_attribute", lambda path, value: False)
    target = tmp_path / "table.md"
    io.write_guarded_text(target, "first\n")
    marker = read_marker(tmp_path)
    assert marker["results"] is False and marker["sha256"] == {"table.md": digest(target)}
    io.write_guarded_text(target, "second\n")  # recorded: replaced without force
    assert target.read_text() == "second\n"
    target.write_text("the user's edit\n")
    with pytest.raises(OutputRefusedError, match="SHA-256"):
        io.write_guarded_text(target, "third\n")
    assert target.read_text() == "the user's edit\n"
    with pytest.raises(OutputRefusedError, match="no stratopt results"):
        io.check_output_claim(tmp_path)


@pytest.mark.parametrize("stage", ["install-1", "installed"])
def test_the_next_solve_completes_a_run_killed_while_installing(tmp_path, stage):
    """A solve killed between the renames of its commit (the fault suite's install-1 and
    installed cases, user files beside the results) leaves a journal; a read changes nothing and
    the next solve completes the commit: the entries the journal installs are stratopt's, not
    foreign files of the same name."""
    import subprocess
    import sys

    out = tmp_path / "out"
    assert cli("solve", CONFIG, "-o", out, "-q").exit_code == EXIT_OK
    (out / "thesis.tex").write_bytes(THESIS)
    (out / "sub").mkdir()
    (out / "sub" / "notes.txt").write_bytes(NOTES)
    other = tmp_path / "new.yaml"
    other.write_text(
        CONFIG.read_text()
        .replace("{x: 0, y: 1, th: 0}", "{x: 0.1, y: 1, th: 0}")
        .replace("../problems/unicycle.yaml", str(PROBLEM))
    )
    env = {**os.environ, "STRATOPT_FAULT_INJECT": stage}
    killed = subprocess.run(
        [sys.executable, "-m", "stratopt", "solve", str(other), "-o", str(out), "-q"],
        env=env,
        capture_output=True,
        timeout=300,
        check=False,
    )
    assert killed.returncode != 0 and (out / JOURNAL_NAME).exists()
    before = {p.name: digest(p) for p in out.iterdir()}
    assert cli("simulate", out / "plan.json").exit_code == EXIT_BAD_INPUT
    assert {p.name: digest(p) for p in out.iterdir()} == before  # the reader changed nothing
    again = cli("solve", other, "-o", out, "-q")
    assert again.exit_code == EXIT_OK, again.output
    assert not (out / JOURNAL_NAME).exists()
    assert (out / "thesis.tex").read_bytes() == THESIS
    assert (out / "sub" / "notes.txt").read_bytes() == NOTES
    assert Plan.load(out / "plan.json").waypoints[-1].state[0] == pytest.approx(0.1)
