"""SIGINT and SIGTERM while the program starts: one line, the signal's exit code, nothing written.

Between the interpreter's start and a command's own stop handlers
(:func:`stratopt.cli._stop_signals`) lie the imports of the command line (typer, rich, click:
0.3-0.5 s with the oldest releases the bounds allow) and typer's parsing of the arguments (typer
0.29 imports pydantic lazily there). In that window

* a SIGINT raised ``KeyboardInterrupt`` inside the import machinery (a traceback), or inside
  typer, which turns it into a silent exit 130 (no line at all);
* a SIGTERM had its default action: the process died of the signal (return code -15), without a
  line.

:func:`hold` (``stratopt.__main__``, before it imports the command line) makes both end the
process at once with one line and exit code 130 or 143: nothing has been written yet.
:func:`release` puts the previous handlers back where they are still :func:`hold`'s. A command
(:func:`stratopt.cli._stop_signals`) first installs its own handlers over hold's, then releases:
no moment lies between the two in which a signal gets the previous disposition. That matters
where the program was started with SIGINT ignored (a background job of a non-interactive shell
inherits ``SIG_IGN``): a SIGINT between a release and the command's handler was lost, and a
sweep interrupted 0.42 s after its start ran to the end with exit code 0.
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType

from stratopt.errors import EXIT_INTERRUPTED, EXIT_TERMINATED

__all__ = ["hold", "original", "release"]

STARTING_LINES = {
    signal.SIGINT: b"error: interrupted (SIGINT) while starting; nothing was written\n",
    signal.SIGTERM: b"error: terminated (SIGTERM) while starting; nothing was written\n",
}
"""The one line each signal ends the starting program with."""
STARTING_EXIT_CODES = {signal.SIGINT: EXIT_INTERRUPTED, signal.SIGTERM: EXIT_TERMINATED}

_previous: dict[int, object] = {}


def _end_while_starting(signum: int, _frame: FrameType | None) -> None:
    os.write(2, STARTING_LINES[signal.Signals(signum)])
    os._exit(STARTING_EXIT_CODES[signal.Signals(signum)])


def hold() -> None:
    """Until :func:`release`, SIGINT and SIGTERM end the process with one line (main thread
    only; elsewhere nothing is changed)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in STARTING_LINES:
        previous = signal.signal(sig, _end_while_starting)
        _previous.setdefault(sig, previous)


def original(sig: int) -> object:
    """The handler of ``sig`` that :func:`hold` replaced (the current one when it holds none):
    what a command's own handler restores when it ends."""
    return _previous.get(sig, signal.getsignal(sig))


def release() -> None:
    """Put back the handlers :func:`hold` replaced, where they are still its own."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig, previous in list(_previous.items()):
        if signal.getsignal(sig) is _end_while_starting:
            signal.signal(sig, previous)
        del _previous[sig]
