"""``python -m stratopt`` and the ``stratopt`` console script: the command line.

Ctrl-C or SIGTERM while the interpreter imports the command line and typer parses the arguments
end the process at once with one line and exit code 130 or 143 (:mod:`stratopt.startup_signals`:
nothing has been written yet); a command's first step puts the default handlers back, and
:func:`stratopt.cli.run` handles both signals as every command does.
"""

from __future__ import annotations

from stratopt import startup_signals


def main() -> None:
    """Import the command line with SIGINT and SIGTERM ending the process, then run it."""
    startup_signals.hold()
    from stratopt.cli import run

    run()


if __name__ == "__main__":
    main()
