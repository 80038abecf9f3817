"""The progress callback interface and the rich reporter of the command line."""

from __future__ import annotations

import io
import subprocess
import sys

from rich.console import Console

from stratopt.report.progress import NullProgress, ProgressCallback, step_done, step_started
from stratopt.report.progress_rich import RichProgress

from .conftest import ROOT


def _console(terminal: bool) -> tuple[Console, io.StringIO]:
    buf = io.StringIO()
    return Console(file=buf, force_terminal=terminal, width=100), buf


def test_null_progress_is_a_callback():
    progress = NullProgress()
    assert isinstance(progress, ProgressCallback)
    step_started(progress, "x", 3)
    step_done(progress, "x", 3)
    step_started(None, "x")  # no reporter: nothing happens


def test_rich_progress_draws_bars_on_a_terminal():
    console, buf = _console(terminal=True)
    with RichProgress(console, enabled=True) as progress:
        progress("waypoints", 0, 4)
        progress("waypoints", 2, 4)
        progress("refinement", 0, 0)
        progress("refinement", 1, 1)
    assert "waypoints" in buf.getvalue()


def test_rich_progress_disabled_prints_lines_for_batches_only():
    console, buf = _console(terminal=False)
    with RichProgress(console, enabled=False, line_steps=("goal",)) as progress:
        progress("waypoints", 1, 4)
        progress("goal", 1, 3)
        progress("goal", 2, 3)
    assert buf.getvalue().splitlines() == ["goal 1/3", "goal 2/3"]


def test_rich_progress_quiet_prints_nothing():
    console, buf = _console(terminal=True)
    with RichProgress(console, enabled=False, line_steps=("goal",), lines=False) as progress:
        progress("goal", 1, 3)
    assert buf.getvalue() == ""


def test_rich_progress_never_raises():
    console, _ = _console(terminal=True)
    with RichProgress(console, enabled=True) as progress:
        progress("x", "not a number", 3)  # type: ignore[arg-type]


def test_pipeline_and_planning_do_not_import_rich():
    code = (
        "import sys, stratopt.pipeline, stratopt.planning, stratopt.report.progress; "
        "print(sorted(m for m in sys.modules if m == 'rich' or m.startswith('rich.')))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
