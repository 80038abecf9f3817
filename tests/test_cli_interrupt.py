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
