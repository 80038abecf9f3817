"""Ctrl-C outside a command's own handling still ends with one line and exit code 130.

typer (0.16 and 0.29, the lowest and newest allowed) turns a ``KeyboardInterrupt`` raised while it parses the command
line, or in a command's set-up before its handlers exist, into a silent ``Exit(130)``: no line on
stderr (the CI's ``process-0.423`` case, and about one group SIGINT in two at 0.40-0.45 s with a
fresh cache, where typer imports pydantic while it converts the parameters).
"""

from __future__ import annotations

import sys

import pytest

from stratopt import cli
from stratopt.errors import EXIT_INTERRUPTED


class _InterruptOnCommand:
    """``Invocation`` that raises ``KeyboardInterrupt`` when the command's own is created (the
    first one is :func:`stratopt.cli.main`'s, made before typer parses)."""

    def __init__(self, real: type) -> None:
        self.real, self.calls = real, 0

    def __call__(self, *args, **kwargs):
        self.calls += 1
        if self.calls == 2:
            raise KeyboardInterrupt
        return self.real(*args, **kwargs)


@pytest.mark.parametrize("command", [["check", "problems/unicycle.yaml"], ["cache", "info"]])
def test_an_interrupt_before_the_command_handles_it_is_one_line_and_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], command: list[str]
) -> None:
    monkeypatch.setattr(cli, "Invocation", _InterruptOnCommand(cli.Invocation))
    monkeypatch.setattr(sys, "argv", ["stratopt", *command])
    with pytest.raises(SystemExit) as exit_info:
        cli.main()
    assert exit_info.value.code == EXIT_INTERRUPTED
    _assert_one_interrupt_line(capsys.readouterr().err)


def test_a_command_that_reports_its_interruption_is_not_reported_twice(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The command's own line (from ``_guard``) is the only one."""

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("stratopt.cache.cache_info", interrupted)
    monkeypatch.setattr(sys, "argv", ["stratopt", "cache", "info"])
    with pytest.raises(SystemExit) as exit_info:
        cli.main()
    assert exit_info.value.code == EXIT_INTERRUPTED
    _assert_one_interrupt_line(capsys.readouterr().err)


def _assert_one_interrupt_line(stderr: str) -> None:
    """One error line, the interruption's (pytest shows DeprecationWarnings the program hides:
    the oldest SymPy's imports print two as warning lines)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith("error: interrupted (SIGINT)"), lines
    assert all(line.startswith(("error:", "warning:")) for line in lines), lines


# --------------------------------------------------------------------------- while starting
@pytest.mark.parametrize(
    ("name", "code", "line"),
    [
        ("SIGINT", EXIT_INTERRUPTED, "error: interrupted (SIGINT) while starting"),
        ("SIGTERM", 143, "error: terminated (SIGTERM) while starting"),
    ],
)
def test_a_signal_while_starting_ends_with_one_line_and_its_code(name, code, line):
    """Held as ``python -m stratopt`` holds them until a command starts (a SIGTERM had its
    default action there: return code -15 and no line)."""
    import subprocess

    script = (
        "import os, signal, time\n"
        "from stratopt import startup_signals\n"
        "startup_signals.hold()\n"
        f"os.kill(os.getpid(), signal.{name})\n"
        "time.sleep(10)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == code, proc.stderr
    assert proc.stderr.strip().splitlines() == [f"{line}; nothing was written"]


def test_a_command_puts_the_handlers_back() -> None:
    """``release`` (a command's first step) restores what ``hold`` replaced."""
    import signal

    from stratopt import startup_signals

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    startup_signals.hold()
    try:
        assert all(signal.getsignal(sig) is not h for sig, h in before.items())
    finally:
        startup_signals.release()
    assert {sig: signal.getsignal(sig) for sig in before} == before


@pytest.mark.parametrize("sigint", [True, False], ids=["cooperative", "default"])
def test_a_command_takes_the_signals_over_from_hold_with_no_gap(sigint) -> None:
    """Started with SIGINT ignored (a background job of a shell inherits SIG_IGN): the command's
    handlers replace hold's directly, so SIGINT is never SIG_IGN between the two (a SIGINT sent
    to a sweep there was lost, and the sweep ran to the end with exit code 0); a command that
    does not handle SIGINT gets the inherited disposition back, and the end restores it."""
    import signal

    from stratopt import startup_signals
    from stratopt.cli import _stop_signals

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        startup_signals.hold()
        held = signal.getsignal(signal.SIGINT)
        assert held is not signal.SIG_IGN
        with _stop_signals(None, sigint=sigint):
            inside = signal.getsignal(signal.SIGINT)
            term = signal.getsignal(signal.SIGTERM)
        assert term is not held and callable(term)
        if sigint:
            assert inside is not held and inside is not signal.SIG_IGN and callable(inside)
        else:
            assert inside is signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is before[signal.SIGTERM]
    finally:
        startup_signals.release()
        for sig, handler in before.items():
            signal.signal(sig, handler)
