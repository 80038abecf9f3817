"""ForkedWork: figures drawn in a forked worker, the same files as a serial run, no orphans."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stratopt.errors import EXIT_INTERNAL, LimitError, StratoptError
from stratopt.forked import SERIAL_ENV, ForkedWork, forking

needs_fork = pytest.mark.skipif(
    not forking(), reason="forked work needs Linux and no STRATOPT_SERIAL"
)
ROOT = Path(__file__).resolve().parents[1]


@needs_fork
def test_the_work_runs_in_a_child_and_its_files_are_there_after_wait(tmp_path: Path) -> None:
    out = tmp_path / "pid.txt"
    with ForkedWork(lambda: out.write_text(str(os.getpid())), "pid.txt") as work:
        assert work.pid is not None
    assert int(out.read_text()) != os.getpid()
    assert work.pid is None


def test_serial_mode_runs_the_work_here_at_once(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(SERIAL_ENV, "1")
    out = tmp_path / "pid.txt"
    work = ForkedWork(lambda: out.write_text(str(os.getpid())), "pid.txt")
    assert work.pid is None and int(out.read_text()) == os.getpid()
    work.wait()


def test_outside_the_main_thread_the_work_runs_in_that_thread(tmp_path: Path) -> None:
    import threading

    out = tmp_path / "where.txt"
    seen = {}

    def run() -> None:
        seen["work"] = ForkedWork(lambda: out.write_text(str(os.getpid())), "where.txt")

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    assert seen["work"].pid is None and int(out.read_text()) == os.getpid()


@needs_fork
def test_an_exception_in_the_child_is_raised_by_wait() -> None:
    def fail() -> None:
        raise ValueError("no such axis")

    with pytest.raises(StratoptError, match=r"a\.png: .* failed: ValueError: no such axis") as err:
        ForkedWork(fail, "a.png").wait()
    assert err.value.exit_code == EXIT_INTERNAL


@needs_fork
def test_a_stratopt_error_in_the_child_keeps_its_exit_code() -> None:
    def refuse() -> None:
        raise LimitError("too long")

    with pytest.raises(StratoptError, match="LimitError: too long") as err:
        ForkedWork(refuse, "a.png").wait()
    assert err.value.exit_code == LimitError.exit_code


@needs_fork
def test_a_child_killed_by_a_signal_is_reported() -> None:
    with pytest.raises(StratoptError, match="killed by signal SIGKILL"):
        ForkedWork(lambda: os.kill(os.getpid(), signal.SIGKILL), "a.png").wait()


@needs_fork
def test_leaving_the_block_with_an_exception_kills_and_reaps_the_child(tmp_path: Path) -> None:
    late = tmp_path / "late.txt"

    def slow() -> None:
        time.sleep(30)
        late.write_text("written")

    start = time.monotonic()
    with pytest.raises(RuntimeError), ForkedWork(slow, "late.txt") as work:
        pid = work.pid
        raise RuntimeError("the parent stops")
    assert time.monotonic() - start < 10
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # reaped: no zombie left
    assert not late.exists()


@needs_fork
def test_a_killed_parent_leaves_no_child_writing_files(tmp_path: Path) -> None:
    late = tmp_path / "late.txt"
    code = (
        "import os, signal, time\n"
        "from pathlib import Path\n"
        "from stratopt.forked import ForkedWork\n"
        f"late = Path({str(late)!r})\n"
        "def slow():\n"
        "    time.sleep(3)\n"
        "    late.write_text('orphan')\n"
        "work = ForkedWork(slow, 'late.txt')\n"
        "time.sleep(0.5)\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    time.sleep(4)
    assert not late.exists()


@needs_fork
def test_forked_and_serial_solves_write_the_same_bytes(tmp_path: Path) -> None:
    outputs = {}
    for serial in ("0", "1"):
        out = tmp_path / f"serial{serial}"
        env = {**os.environ, SERIAL_ENV: serial}
        subprocess.run(
            [
                sys.executable,
                "-m",
                "stratopt",
                "solve",
                "configs/unicycle_timed.yaml",
                "-o",
                str(out),
                "-q",
            ],
            cwd=ROOT,
            env=env,
            check=True,
            timeout=600,
        )
        outputs[serial] = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert "timing.png" in outputs["0"] and "path.png" in outputs["0"]
    assert outputs["0"].keys() == outputs["1"].keys()
    for name in outputs["0"]:
        if name.startswith("."):
            continue  # the marker records the command's own run
        assert outputs["0"][name] == outputs["1"][name], name
