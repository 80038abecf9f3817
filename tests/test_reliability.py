"""Determinism and atomic outputs: same config, same bytes; a killed run leaves results intact."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from .conftest import CONFIGS, ROOT

PLAN_FILES = {"plan.json", "trajectory.csv", "timed_trajectory.csv", "timing.json"}
"""What the plan-first commit of a solve installs (stratopt.pipeline.write_outputs)."""
KILL_AFTER = [0.8, 1.6, 2.4, 3.2]
"""Seconds after start at which a run is killed (import, planning, writing phases)."""


def solve(config: str, out, *options: str, wait: bool = True):
    """``stratopt solve`` in a process of its own (the plan files only with ``--outputs plan``:
    the same plan.json bytes as a full run, see tests/test_plan_first.py)."""
    cmd = [sys.executable, "-m", "stratopt", "solve", str(CONFIGS / config), "-o", str(out), "-q"]
    cmd += list(options)
    if wait:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_same_config_gives_byte_identical_plan(tmp_path):
    """One solve in a process of its own, one in the test's process: the same bytes (no dependence
    on hash seeds, import order or state left by earlier runs in a long-lived process)."""
    from .conftest import run_cli

    out = tmp_path / "out"
    assert solve("hexapod_tangent.yaml", out, "--outputs", "plan").returncode == 0
    first = (out / "plan.json").read_bytes()
    proc = run_cli(
        "solve", str(CONFIGS / "hexapod_tangent.yaml"), "-o", str(out), "-q", "--outputs", "plan"
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "plan.json").read_bytes() == first


@pytest.fixture(scope="module")
def solved_once(tmp_path_factory):
    """One complete result set of hexapod_constant, copied into each killed-run test's target."""
    out = tmp_path_factory.mktemp("reference") / "out"
    assert solve("hexapod_constant.yaml", out).returncode == 0
    return out


@pytest.mark.xdist_group("killed_run")
@pytest.mark.parametrize("delay", KILL_AFTER)
def test_killed_run_leaves_previous_results_intact(tmp_path, delay, solved_once):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(solved_once, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = solve("hexapod_constant.yaml", out, wait=False)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    from stratopt.io import (
        INTERNAL_PREFIX,
        JOURNAL_NAME,
        MARKER_NAME,
        atomic_directory,
        complete_interrupted_commit,
        write_text_atomic,
    )

    if (out / JOURNAL_NAME).exists():
        # killed between the first and the last rename: the next writer rolls the commit forward
        assert complete_interrupted_commit(out)
    machinery = sorted(
        p.name
        for p in out.iterdir()
        if p.name.startswith(INTERNAL_PREFIX) and p.name != MARKER_NAME
    )
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.name not in machinery}
    # the directory is the old one, or the new plan committed first (the plan files alone, the
    # old figures gone with that commit), or, had the run finished, an identical new one: never a
    # mix of two runs, and the marker lists exactly the files present
    marker = json.loads(after[MARKER_NAME])
    assert sorted(marker["files"]) == sorted(name for name in after if not name.startswith("."))
    assert after.keys() == before.keys() or set(marker["files"]) <= PLAN_FILES
    assert after["plan.json"] == before["plan.json"]
    assert after["trajectory.csv"] == before["trajectory.csv"]
    # a kill after the commit, before its cleanup, can leave a staging or trash folder (never a
    # user-visible name); the next write into the folder removes it
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "report.md", "next run\n")
    assert not [p.name for p in out.iterdir() if p.name in machinery]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_a_forked_child_does_not_keep_a_killed_runs_lock(tmp_path):
    """A child forked while a write holds the output lock does not hold it (``flock`` locks
    follow the open file description, which ``fork`` shares): once the writer is killed, the
    next run can write the folder at once, even while the orphan lives on."""
    from stratopt.io import atomic_directory, write_text_atomic

    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        write_text_atomic(tmp / "report.md", "first\n")
    code = (
        "import os, sys, time\n"
        "from stratopt.io import atomic_directory\n"
        f"with atomic_directory({str(out)!r}) as tmp:\n"
        "    if os.fork() == 0:  # the child says it runs: its fork handlers have run\n"
        "        print(os.getpid(), flush=True)\n"
        "        time.sleep(60)\n"
        "        os._exit(0)\n"
        "    time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE)
    orphan = int(proc.stdout.readline())
    try:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        os.kill(orphan, 0)  # the orphan is alive
        with atomic_directory(out) as tmp:
            write_text_atomic(tmp / "report.md", "second\n")
        assert (out / "report.md").read_text() == "second\n"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(orphan, signal.SIGKILL)
        proc.stdout.close()


def test_outputs_get_the_umask_mode_not_tempfile_privacy(tmp_path):
    """Atomic outputs are as readable as a plain open() would make them (tempfile makes 0600)."""
    import os
    import stat

    from stratopt.io import atomic_directory, write_text_atomic

    old = os.umask(0o022)
    try:
        with atomic_directory(tmp_path / "run") as tmp:
            write_text_atomic(tmp / "report.md", "x\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "run").stat().st_mode) == 0o755
    assert stat.S_IMODE((tmp_path / "run" / "report.md").stat().st_mode) == 0o644


def test_refined_plan_is_byte_identical_too(tmp_path):
    """A refined run's plan.json carries the IPOPT summary but no wall-clock times."""
    from .conftest import run_cli, write_run

    cfg = write_run(tmp_path, "unicycle", [0, 0, 0], [[0.3, 0.2, 0.1]], refine={"enabled": True})
    plans = []
    for name in ("a", "b"):
        proc = run_cli("solve", str(cfg), "-o", str(tmp_path / name), "-q")
        assert proc.returncode == 0, proc.stderr
        plans.append((tmp_path / name / "plan.json").read_bytes())
    assert plans[0] == plans[1]
    assert b'"ipopt_status"' in plans[0] and b'"build_time"' not in plans[0]
