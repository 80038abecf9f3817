"""``python -m stratopt`` and the ``stratopt`` console script: the command line.

Ctrl-C while the interpreter imports the command line (typer, rich, click: 0.3-0.5 s with the
oldest releases the bounds allow) used to end in a ``KeyboardInterrupt`` traceback of the import
machinery, before any of stratopt's handlers existed. Until :mod:`stratopt.cli` is imported,
SIGINT ends the process at once with one line and exit code 130 (nothing has been written yet);
then the default handler is back, and :func:`stratopt.cli.run` handles SIGINT as every command
does.
"""

from __future__ import annotations

import os
import signal
import threading

from stratopt.errors import EXIT_INTERRUPTED

STARTING_INTERRUPT_MESSAGE = b"error: interrupted (SIGINT) while starting; nothing was written\n"


def _interrupted_while_starting(_signum: int, _frame: object) -> None:
    os.write(2, STARTING_INTERRUPT_MESSAGE)
    os._exit(EXIT_INTERRUPTED)


def main() -> None:
    """Import the command line with SIGINT ending the process, then run it."""
    if threading.current_thread() is not threading.main_thread():
        from stratopt.cli import run

        run()
        return
    previous = signal.signal(signal.SIGINT, _interrupted_while_starting)
    from stratopt.cli import run

    signal.signal(signal.SIGINT, previous)
    run()


if __name__ == "__main__":
    main()
