"""Killing ``stratopt sweep`` leaves no worker or fork server behind (issue 13).

The sweep runs on a local forkserver pool; its workers are forked by the fork server, so the death
of the sweep process is no parent death for them. Each worker watches a pipe whose only writer is
the sweep process and ends itself at EOF; SIGTERM also stops the pool from the sweep process.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import psutil
import pytest

from .conftest import CONFIGS, ROOT

WORKERS = 2
START_TIMEOUT = 120.0
"""Seconds allowed for the sweep to start its fork server and workers (loaded machine)."""
GRACE = 5.0
"""Seconds after the kill by which no process of the sweep may be alive (the issue's bound)."""
POLL = 0.1


def _alive(processes: list[psutil.Process]) -> list[psutil.Process]:
    out = []
    for p in processes:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.slow  # starts a real sweep: fork server, preloaded pipeline, two workers
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killed_sweep_leaves_no_process_alive(tmp_path, signum):
    sweep = CONFIGS / "sweeps" / "unicycle_order_goals.yaml"
    cmd = [sys.executable, "-m", "stratopt", "sweep", str(sweep), "-o", str(tmp_path / "sw")]
    proc = subprocess.Popen(
        [*cmd, "--workers", str(WORKERS), "-q"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    parent = psutil.Process(proc.pid)
    family: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + START_TIMEOUT
        # the fork server and the resource tracker are children, the workers grandchildren
        while time.monotonic() < deadline and proc.poll() is None:
            family = parent.children(recursive=True)
            workers = [p for p in family if p.ppid() != proc.pid]
            if len(workers) >= WORKERS:
                break
            time.sleep(POLL)
        assert proc.poll() is None, "the sweep ended before its workers started"
        assert len([p for p in family if p.ppid() != proc.pid]) >= WORKERS, family
        family = parent.children(recursive=True)
        proc.send_signal(signum)
        proc.wait(timeout=GRACE)
        gone_by = time.monotonic() + GRACE
        while _alive(family) and time.monotonic() < gone_by:
            time.sleep(POLL)
        alive = _alive(family)
        assert not alive, [(p.pid, p.cmdline()[:4]) for p in alive]
    finally:
        for p in _alive([parent, *family]):
            p.kill()
        proc.wait(timeout=GRACE)
