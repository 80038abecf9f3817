"""Fault suite, sweep SIGINT group: Ctrl-C a real ``stratopt sweep`` at seeded times.

Usage (from the repository root; about a minute)::

    python benchmarks/sweep_sigint.py                 # 20 seeded times in [0.3, 1.5] s
    python benchmarks/sweep_sigint.py --count 4 --seed 7

Every case runs ``stratopt sweep configs/sweeps/unicycle_order_goals.yaml --workers 2`` into a
fresh output folder, with a private ``$TMPDIR`` (an empty folder of its own), and sends SIGINT
after the case's time: alternately to the whole process group, as Ctrl-C in a terminal does (the
sweep, its fork server, its resource tracker and its workers all receive it), and to the sweep
process alone (``kill -INT``). It then waits until every process of the group has ended and
checks

* ``exit``: the exit code, which must be 130;
* ``lines``: the lines on stderr, which must be one (``error: interrupted (SIGINT); ...``);
* ``tracebacks``: the ``Traceback`` lines on stderr, which must be 0;
* ``leftovers``: the entries left in the private ``$TMPDIR`` (``stratopt-case-*``, ``pymp-*``),
  which must be 0.

A case run to completion before its time is reported as such (exit 0, ``finished``) and fails:
the times are meant to land inside the sweep. The exit status is 1 when any case fails.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "configs" / "sweeps" / "unicycle_order_goals.yaml"
WORKERS = 2
SEED = 26
COUNT = 20
EARLIEST = 0.3
"""Earliest SIGINT, seconds after the start of the command."""
LATEST = 1.5
"""Latest SIGINT, seconds after the start of the command."""
EXIT_INTERRUPTED = 130
RUN_TIMEOUT = 120.0
"""Seconds a run may take after its SIGINT before the case is killed and failed."""
GONE_TIMEOUT = 10.0
"""Seconds after the exit by which every process of the group must have ended."""
POLL = 0.05
TRACEBACK = "Traceback"
TARGETS = ("group", "process")
"""Where the SIGINT goes, alternately: the process group (Ctrl-C) or the sweep process."""


@dataclass
class Case:
    """One interrupted sweep and its check."""

    when: float
    target: str
    exit_code: int
    lines: int
    tracebacks: int
    leftovers: list[str]
    first_line: str
    stderr: str = ""
    sent: bool = True

    @property
    def ok(self) -> bool:
        return (
            self.sent
            and self.exit_code == EXIT_INTERRUPTED
            and self.lines == 1
            and self.tracebacks == 0
            and not self.leftovers
        )


def _group_alive(pgid: int) -> bool:
    """Whether any process of the group ``pgid`` is still running."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run_case(when: float, target: str, work: Path, cache: str | None) -> Case:
    """Start a sweep, send SIGINT after ``when`` seconds, wait for the group, check it."""
    tmpdir = work / "tmp"
    tmpdir.mkdir()
    env = dict(os.environ, TMPDIR=str(tmpdir))
    if cache is not None:
        env["STRATOPT_CACHE_DIR"] = cache
    cmd = [sys.executable, "-m", "stratopt", "sweep", str(SWEEP), "-o", str(work / "out")]
    cmd += ["--workers", str(WORKERS), "-q"]
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    pgid = proc.pid
    time.sleep(when)
    sent = proc.poll() is None
    if sent:
        if target == "group":
            os.killpg(pgid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=RUN_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(pgid, signal.SIGKILL)
        _, stderr = proc.communicate()
    deadline = time.monotonic() + GONE_TIMEOUT
    while _group_alive(pgid) and time.monotonic() < deadline:
        time.sleep(POLL)
    if _group_alive(pgid):
        os.killpg(pgid, signal.SIGKILL)
    text = stderr.decode("utf-8", "replace")
    lines = [line for line in text.splitlines() if line.strip()]
    return Case(
        when=when,
        target=target,
        exit_code=proc.returncode,
        lines=len(lines),
        tracebacks=text.count(TRACEBACK),
        leftovers=sorted(p.name for p in tmpdir.iterdir()),
        first_line=lines[0] if lines else "",
        stderr=text,
        sent=sent,
    )


def table(cases: list[Case]) -> str:
    """The markdown table of the cases, then the totals."""
    out = [
        "| # | SIGINT at (s) | to | exit | stderr lines | tracebacks | leftovers | ok |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, c in enumerate(cases, 1):
        left = ", ".join(c.leftovers) if c.leftovers else "0"
        out.append(
            f"| {i} | {c.when:.3f} | {c.target if c.sent else 'none (finished)'} | {c.exit_code} | {c.lines} | {c.tracebacks} | "
            f"{left} | {'yes' if c.ok else 'NO'} |"
        )
    exits = sum(1 for c in cases if c.exit_code == EXIT_INTERRUPTED)
    out.append("")
    out.append(
        f"{len(cases)} SIGINTs: {exits} exit {EXIT_INTERRUPTED}, "
        f"{sum(1 for c in cases if c.lines == 1)} with one stderr line, "
        f"{sum(c.tracebacks for c in cases)} tracebacks, "
        f"{sum(len(c.leftovers) for c in cases)} leftovers in $TMPDIR, "
        f"{sum(1 for c in cases if not c.ok)} failed"
    )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Run the group; print the table; 1 when any case failed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=COUNT, help="number of SIGINTs")
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--earliest", type=float, default=EARLIEST)
    parser.add_argument("--latest", type=float, default=LATEST)
    parser.add_argument("--verbose", action="store_true", help="print each failed case's stderr")
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    times = [round(rng.uniform(args.earliest, args.latest), 3) for _ in range(args.count)]
    cache = os.environ.get("STRATOPT_CACHE_DIR")
    cases = []
    root = Path(tempfile.mkdtemp(prefix="sweep-sigint-"))
    try:
        for i, when in enumerate(times):
            work = root / f"case{i:02d}"
            work.mkdir()
            case = run_case(when, TARGETS[i % len(TARGETS)], work, cache)
            cases.append(case)
            mark = "ok" if case.ok else "FAIL"
            print(
                f"{i + 1:2d}/{len(times)} {when:.3f} s {case.target:7s} exit {case.exit_code} "
                f"{mark}: {case.first_line[:100]}",
                flush=True,
            )
            if args.verbose and not case.ok:
                print(case.stderr, case.leftovers, flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print()
    print(table(cases))
    return 0 if all(c.ok for c in cases) else 1


if __name__ == "__main__":
    sys.exit(main())
