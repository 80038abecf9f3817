"""Cooperative stops: a deadline (``--max-time``) and SIGTERM end a command at stratopt's own
check points, never by an exception raised into a library's code.

The contract, in the order things happen:

1. A command that has a time limit calls :func:`set_deadline` (the CLI's ``--max-time``); the
   deadline is a point on the monotonic clock.
2. A stop is *requested*, not raised: a signal handler (SIGTERM, or the SIGALRM of the deadline)
   calls :func:`request_stop`. The first request wins; later ones are ignored.
3. stratopt's loops (the LS iterations, the segmenter, the refinement's starts, the relocation
   steps, the timing's segments, the batches of ``compare`` and ``sweep``) call
   :func:`check_stop` once per step. It raises the requested stop, or a time-limit stop once the
   clock passes the deadline, exactly once (:data:`Interrupted`); after that it does nothing,
   so that cleanup code that passes a check point runs to its end.
4. Foreign code that runs long is bounded by its own limit: every IPOPT solve gets
   ``max_wall_time`` = :func:`remaining_time` (:mod:`stratopt.refine.nlp`), and returns with its
   own status at the deadline; the check point after it raises the stop.
5. A signal handler may raise the requested stop itself only when the code it interrupted is
   stratopt's (:func:`in_own_code`); elsewhere it polls again shortly after, until the stop has
   reached a check point or stratopt's code. An exception raised inside a C library (CasADi, at a
   signal check of its own) comes out as that library's failure or as a ``SystemError``: that is
   what this contract avoids.

The state is per process (a forked worker starts with :func:`reset`) and read by the main thread.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from types import FrameType

from stratopt.errors import EXIT_TIME_LIMIT, Interrupted

__all__ = [
    "check_stop",
    "in_own_code",
    "remaining_time",
    "request_stop",
    "reset",
    "set_deadline",
    "stop_requested",
    "time_limit_stop",
]

PACKAGE_DIR = str(Path(__file__).resolve().parent) + os.sep
"""Files below this folder are stratopt's own code (:func:`in_own_code`)."""


@dataclasses.dataclass
class _StopState:
    pending: Interrupted | None = None
    delivered: bool = False
    deadline: float | None = None  # time.monotonic() value
    max_time: float | None = None


_state = _StopState()


def time_limit_stop(max_time: float) -> Interrupted:
    """The stop of an exceeded ``--max-time`` (exit code 7)."""
    return Interrupted(f"time limit of {max_time:g} s exceeded (--max-time)", EXIT_TIME_LIMIT)


def set_deadline(max_time: float | None) -> None:
    """Start the clock of a time limit of ``max_time`` seconds from now (``None``: no limit)."""
    _state.max_time = max_time
    _state.deadline = None if max_time is None else time.monotonic() + max_time


def remaining_time() -> float | None:
    """Seconds left before the deadline (``0.0`` once it passed); ``None`` without a deadline."""
    if _state.deadline is None:
        return None
    return max(0.0, _state.deadline - time.monotonic())


def request_stop(stop: Interrupted) -> None:
    """Record a stop for the next check point (the first request wins)."""
    if _state.pending is None:
        _state.pending = stop


def stop_requested() -> bool:
    """True once a stop was requested or the deadline passed, and not yet raised."""
    if _state.delivered:
        return False
    return _state.pending is not None or remaining_time() == 0.0


def check_stop() -> None:
    """A check point: raise the requested stop, or the time-limit stop once the deadline passed.

    Raises once per command; afterwards (while the stop unwinds and cleanup runs) it does nothing.
    """
    if _state.delivered:
        return
    stop = _state.pending
    if stop is None and remaining_time() == 0.0 and _state.max_time is not None:
        stop = time_limit_stop(_state.max_time)
    if stop is not None:
        _state.delivered = True
        raise stop


def in_own_code(frame: FrameType | None) -> bool:
    """True if ``frame`` (the frame a signal interrupted) runs stratopt's own code.

    Raising there is as safe as raising from any stratopt function: the exception unwinds through
    Python frames. A frame of a library (CasADi's wrapper around a C call, SciPy's integrator, a
    lambdified function) is not: the signal may have been taken at a signal check inside C code.
    """
    return frame is not None and frame.f_code.co_filename.startswith(PACKAGE_DIR)


def reset() -> None:
    """Forget the deadline and any stop (a command ended; a forked worker starts)."""
    _state.pending = None
    _state.delivered = False
    _state.deadline = None
    _state.max_time = None
