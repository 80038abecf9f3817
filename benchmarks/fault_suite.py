"""Fault suite: kill real ``stratopt solve`` / ``stratopt retime`` runs and check their outputs.

Usage (from the repository root; about 15-25 minutes on two busy cores)::

    python benchmarks/fault_suite.py                  # 24 seeded random kills + every stage
    python benchmarks/fault_suite.py --random 4 --groups random,fresh   # a quick look

Every case starts from a target directory holding a complete *old* result set (a solve of
``configs/unicycle.yaml``) plus user files (``thesis.tex``, ``sub/notes.txt``), runs a command
whose *new* result set differs (the same config with another goal), and kills it

* at seeded random times in ``[0, 1.1 x]`` the duration of the latest complete run, with SIGKILL and
  SIGTERM alternately, and
* at every named stage of the write (``STRATOPT_FAULT_INJECT=<stage>:<SIGNAL>``, see
  :mod:`stratopt.io`), around each rename of the commit, with both signals;

then runs the command again. Columns of the table: ``after kill`` is what the target holds right
after the kill (``old``, ``new``, ``plan``: the new plan files alone, which a solve commits
before its figures and report, ``journal``: a committed journal that the next run completes,
``absent`` for a target that did not exist, anything else is a failure), ``after a read``, for a
journal, what ``stratopt simulate`` of its plan did (``refused``: exit 2, for a plan the journal
replaces, or ``read``: exit 0, for one it does not; the folder unchanged either way, since a
reader never completes a commit), ``next run`` what it
holds after the next run (must be ``new``), ``leftovers`` the staging, trash and journal files
left beside or in the target after the next run (must be 0), ``user files`` whether the user's
files were intact after the kill and after the next run. A retime group does the same for
``stratopt retime PLAN -o DIR`` and for ``retime R/plan.json -o R`` (the plan must survive). The
exit status is 1 when any case fails.

The sweep SIGINT group (Ctrl-C of ``stratopt sweep`` at 20 seeded times in [0.3, 1.5] s: exit
codes, tracebacks, ``$TMPDIR`` leftovers) is ``benchmarks/sweep_sigint.py``.
"""

from __future__ import annotations

import argparse
import hashlib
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
CONFIG = ROOT / "configs" / "unicycle.yaml"
PROBLEM = ROOT / "problems" / "unicycle.yaml"
SEED = 13
RANDOM_KILLS = 24
LATE_FACTOR = 1.1
"""Random kill times are drawn in [0, LATE_FACTOR x the measured duration of the run]."""
STAGES = (
    "staging",
    "staged",
    "journal",
    "install-1",
    "install-3",
    "installed",
    "removed",
    "committed",
)
RETIME_STAGES = ("journal", "install-2", "committed")
SIGNALS = (signal.SIGKILL, signal.SIGTERM)
RUN_TIMEOUT = 600
LAST_DURATION = [0.0]
"""Duration of the latest complete run: random kill times follow the machine's current load."""
GROUPS = ("random", "stages", "fresh", "retime")
MARKER = ".stratopt-results"
JOURNAL = ".stratopt-journal.json"
USER_FILES = {"thesis.tex": b"\\section{Results}\n", "sub/notes.txt": b"do not delete\n"}
NEW_GOAL_LINE = "  - {x: 0, y: 1, th: 0}"
"""The goal line of configs/unicycle.yaml that the *new* config replaces."""
NEW_GOAL = "  - {x: 0.4, y: 0.8, th: 0.2}"


@dataclass
class Case:
    """One killed run and its check."""

    group: str
    signal: str
    when: str
    after_kill: str
    after_read: str
    next_run: str
    leftovers: int
    user_files: bool
    ok: bool


def stratopt(*args: str) -> list[str]:
    return [sys.executable, "-m", "stratopt", *args, "-q"]


def run(cmd: list[str], env: dict[str, str] | None = None) -> int:
    return subprocess.run(
        cmd, cwd=ROOT, env=env, capture_output=True, timeout=RUN_TIMEOUT, check=False
    ).returncode


def digest(directory: Path) -> dict[str, str]:
    """SHA-256 of every own file of a result set (the marker's list; user files excluded)."""
    import json

    files = json.loads((directory / MARKER).read_text())["files"]
    return {n: hashlib.sha256((directory / n).read_bytes()).hexdigest() for n in sorted(files)}


PLAN_FILES = ("plan.json", "trajectory.csv", "timed_trajectory.csv", "timing.json")
"""The plan files ``solve`` commits before its figures and report (issue 16, the plan first)."""
COMPLETE = ("old", "new", "plan")
"""Complete result sets (``plan``: the new plan files alone, committed before the figures)."""
SOLVE_ALLOWED = ("old", "new", "plan", "journal")
"""What a killed solve may leave: the old set, the new one, the new plan files alone, a journal."""


def classify(target: Path, sets: dict[str, dict[str, str]], volatile: set[str]) -> str:
    """``old`` / ``new`` / ``plan`` (complete), ``journal``, ``absent`` or ``BROKEN``."""
    if not target.exists():
        return "absent"
    if (target / JOURNAL).exists():
        return "journal"
    for name, ref in sets.items():
        try:
            got = {n: hashlib.sha256((target / n).read_bytes()).hexdigest() for n in ref}
        except OSError:
            continue
        if all(got[n] == ref[n] or n in volatile for n in ref):
            return name
    return "BROKEN"


def leftovers(target: Path) -> int:
    beside = [p for p in target.parent.iterdir() if p.name.startswith(f".{target.name}.")]
    inside = []
    if target.is_dir():
        inside = [p for p in target.iterdir() if p.name.startswith(".stratopt-")]
        inside = [p for p in inside if p.name != MARKER]
    return len(beside) + len(inside)


def users_intact(target: Path) -> bool:
    try:
        return all((target / n).read_bytes() == c for n, c in USER_FILES.items())
    except OSError:
        return False


def plant_user_files(target: Path) -> None:
    for name, content in USER_FILES.items():
        (target / name).parent.mkdir(parents=True, exist_ok=True)
        (target / name).write_bytes(content)


def kill_case(
    group: str,
    cmd: list[str],
    target: Path,
    reset,
    sets: dict[str, dict[str, str]],
    volatile: set[str],
    signum: int,
    *,
    delay: float | None = None,
    stage: str | None = None,
    allowed: tuple[str, ...] = ("old", "new", "journal"),
    expect_input: tuple[Path, bytes] | None = None,
) -> Case:
    """Reset the target, run ``cmd``, kill it (after ``delay`` s or at ``stage``), run again."""
    reset()
    env = dict(os.environ)
    env.pop("STRATOPT_FAULT_INJECT", None)
    if stage is not None:
        env["STRATOPT_FAULT_INJECT"] = f"{stage}:{signal.Signals(signum).name}"
        run(cmd, env)
        when = stage
    else:
        proc = subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(delay or 0.0)
        finished = proc.poll() is not None
        if not finished:
            proc.send_signal(signum)
        proc.wait(timeout=RUN_TIMEOUT)
        when = f"{delay:.2f} s" + (" (done)" if finished else "")
    env.pop("STRATOPT_FAULT_INJECT", None)
    after = classify(target, sets, volatile)
    read = "-"
    if after == "journal" and "plan.json" in sets["new"]:
        # a reader changes nothing (issue 26): simulate refuses a plan an unfinished commit
        # replaces (exit 2) and leaves the folder as the kill left it, for the next writer
        before = digest(target)
        code = run(stratopt("simulate", str(target / "plan.json")), env)
        unchanged = digest(target) == before
        # exit 2 when the journal replaces the plan; exit 0 when it does not (a retime into the
        # plan's folder installs the timing files only): either way nothing changed
        ok_read = code in (0, 2) and unchanged
        read = ("refused" if code == 2 else "read") if ok_read else f"exit {code}, changed"
    fresh = group.startswith("fresh")  # no user files: the target did not exist
    intact = fresh or users_intact(target)
    t0 = time.perf_counter()
    code = run(cmd, env)
    LAST_DURATION[0] = time.perf_counter() - t0
    nxt = classify(target, sets, volatile) if code == 0 else f"exit {code}"
    left = leftovers(target)
    intact = intact and (fresh or users_intact(target))
    if expect_input is not None:
        intact = intact and expect_input[0].read_bytes() == expect_input[1]
    read_ok = read in ("-", "refused", "read")
    ok = after in allowed and read_ok and nxt == "new" and left == 0 and intact
    return Case(group, signal.Signals(signum).name, when, after, read, nxt, left, intact, ok)


def reference(cmd: list[str], out: Path) -> tuple[dict[str, str], float]:
    t0 = time.perf_counter()
    code = run(cmd)
    if code != 0:
        raise SystemExit(f"reference run failed (exit {code}): {' '.join(cmd)}")
    return digest(out), time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--random", type=int, default=RANDOM_KILLS, help="random kill points")
    parser.add_argument(
        "--groups", default=",".join(GROUPS), help=f"comma-separated subset of {','.join(GROUPS)}"
    )
    args = parser.parse_args(argv)
    groups = set(args.groups.split(","))
    if not groups <= set(GROUPS):
        parser.error(f"--groups: unknown {sorted(groups - set(GROUPS))}")
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="stratopt-faults-"))
    cases: list[Case] = []
    try:
        text = CONFIG.read_text().replace("../problems/", f"{PROBLEM.parent}/")
        if NEW_GOAL_LINE not in text:
            raise SystemExit(f"{CONFIG}: the goal line {NEW_GOAL_LINE!r} is gone; update the suite")
        old_cfg, new_cfg = work / "old.yaml", work / "new.yaml"
        old_cfg.write_text(text)
        new_cfg.write_text(text.replace(NEW_GOAL_LINE, NEW_GOAL))
        ref = work / "ref"
        old_set, _ = reference(stratopt("solve", str(old_cfg), "-o", str(ref / "old")), ref / "old")
        again, _ = reference(
            stratopt("solve", str(old_cfg), "-o", str(ref / "again")), ref / "again"
        )
        volatile = {n for n in old_set if again.get(n) != old_set[n]}
        new_set, duration = reference(
            stratopt("solve", str(new_cfg), "-o", str(ref / "new")), ref / "new"
        )
        # the plan first: a solve commits the new plan files before its figures and report
        plan_set = {n: h for n, h in new_set.items() if n in PLAN_FILES}
        sets = {"old": old_set, "new": new_set, "plan": plan_set}
        target = work / "case" / "out"
        print(f"solve: {duration:.1f} s per run; volatile files: {sorted(volatile) or 'none'}")

        def reset_solve() -> None:
            shutil.rmtree(target.parent, ignore_errors=True)
            target.parent.mkdir(parents=True)
            shutil.copytree(ref / "old", target)
            plant_user_files(target)

        solve_new = stratopt("solve", str(new_cfg), "-o", str(target))
        LAST_DURATION[0] = duration
        for k in range(args.random if "random" in groups else 0):
            signum = SIGNALS[k % len(SIGNALS)]
            delay = rng.uniform(0.0, LATE_FACTOR * LAST_DURATION[0])
            cases.append(
                kill_case(
                    "solve",
                    solve_new,
                    target,
                    reset_solve,
                    sets,
                    volatile,
                    signum,
                    delay=delay,
                    allowed=SOLVE_ALLOWED,
                )
            )
            print(_row(cases[-1]), flush=True)
        if "stages" in groups:
            for stage in STAGES:
                for signum in SIGNALS:
                    cases.append(
                        kill_case(
                            "solve",
                            solve_new,
                            target,
                            reset_solve,
                            sets,
                            volatile,
                            signum,
                            stage=stage,
                            allowed=SOLVE_ALLOWED,
                        )
                    )
                    print(_row(cases[-1]), flush=True)
        if "fresh" in groups:

            def reset_fresh() -> None:
                shutil.rmtree(target.parent, ignore_errors=True)
                target.parent.mkdir(parents=True)

            for stage in ("staged", "renamed"):
                cases.append(
                    kill_case(
                        "fresh solve",
                        solve_new,
                        target,
                        reset_fresh,
                        sets,
                        volatile,
                        signal.SIGKILL,
                        stage=stage,
                        allowed=("absent", "plan", "new"),
                    )
                )
                print(_row(cases[-1]), flush=True)
        if "retime" in groups:
            cases += retime_group(work, ref, rng)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print()
    print(table(cases))
    failed = [c for c in cases if not c.ok]
    print(f"\n{len(cases)} cases, {len(failed)} failed")
    return 1 if failed else 0


def retime_group(work: Path, ref: Path, rng: random.Random) -> list[Case]:
    """``retime PLAN -o DIR`` (old: time_optimal, new: duration 100 s), and into the plan's dir."""
    plan = ref / "old" / "plan.json"
    base = ["retime", str(plan), "--problem", str(PROBLEM)]
    old_cmd = stratopt(*base, "--mode", "time_optimal", "-o", str(ref / "rt_old"))
    new_args = ("--mode", "duration", "--duration", "100")
    old_set, _ = reference(old_cmd, ref / "rt_old")
    new_set, duration = reference(
        stratopt(*base, *new_args, "-o", str(ref / "rt_new")), ref / "rt_new"
    )
    sets = {"old": old_set, "new": new_set}
    target = work / "rt" / "out"
    out: list[Case] = []

    def reset() -> None:
        shutil.rmtree(target.parent, ignore_errors=True)
        target.parent.mkdir(parents=True)
        shutil.copytree(ref / "rt_old", target)
        plant_user_files(target)

    cmd = stratopt(*base, *new_args, "-o", str(target))
    points: list[tuple[str | None, float | None]] = [(s, None) for s in RETIME_STAGES]
    points += [(None, None) for _ in range(4)]
    LAST_DURATION[0] = duration
    for k, (stage, delay) in enumerate(points):
        signum = SIGNALS[k % len(SIGNALS)]
        if stage is None:
            delay = rng.uniform(0.0, LATE_FACTOR * LAST_DURATION[0])
        out.append(
            kill_case("retime", cmd, target, reset, sets, set(), signum, stage=stage, delay=delay)
        )
        print(_row(out[-1]), flush=True)
    # retime R/plan.json -o R: the plan it reads must survive every kill
    own = work / "rt_own" / "R"
    plan_bytes = plan.read_bytes()

    def reset_own() -> None:
        shutil.rmtree(own.parent, ignore_errors=True)
        own.parent.mkdir(parents=True)
        shutil.copytree(ref / "old", own)
        plant_user_files(own)

    own_cmd = stratopt(
        "retime", str(own / "plan.json"), "--problem", str(PROBLEM), *new_args, "-o", str(own)
    )
    # the reference new set is written at the same path (report.md names the plan's path)
    reset_own()
    own_set, _ = reference(own_cmd, own)
    for k, stage in enumerate(RETIME_STAGES):
        out.append(
            kill_case(
                "retime into its plan's dir",
                own_cmd,
                own,
                reset_own,
                {"old": digest(ref / "old"), "new": own_set},
                set(),
                SIGNALS[k % 2],
                stage=stage,
                expect_input=(own / "plan.json", plan_bytes),
            )
        )
        print(_row(out[-1]), flush=True)
    return out


HEADER = (
    "case",
    "signal",
    "when",
    "after kill",
    "after a read",
    "next run",
    "leftovers",
    "user files",
    "ok",
)


def _row(c: Case) -> str:
    cells = (
        c.group,
        c.signal,
        c.when,
        c.after_kill,
        c.after_read,
        c.next_run,
        str(c.leftovers),
        "intact" if c.user_files else "LOST",
        "yes" if c.ok else "FAIL",
    )
    return "| " + " | ".join(cells) + " |"


def table(cases: list[Case]) -> str:
    lines = ["| # | " + " | ".join(HEADER) + " |", "|" + "---|" * (len(HEADER) + 1)]
    lines += [f"| {k} " + _row(c) for k, c in enumerate(cases, start=1)]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
