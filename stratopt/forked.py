"""Output work done beside the main process, in a forked child: figures drawn on a second core.

A solve's figures (timing.png, path.png, the animation) are drawn after the plan is known and
depend only on it; on a machine with two cores or more, :class:`ForkedWork` draws some of them in
a child process while the parent draws the others, and the parent waits for the child before the
result set is committed. The child is a ``fork`` of the parent (Linux only): it starts with the
parent's memory, so nothing is pickled and nothing is imported again, and it writes its files
into the same staging directory. What the child draws is what the parent would have drawn (the
same code on the same data: the tests compare the files byte for byte with a serial run).

The contract, for a safe child:

1. The child runs only the given callable, which writes files into a staging directory, and then
   ends with ``os._exit``: it never returns into the parent's stack (no ``finally`` of the parent,
   no atexit handler, no cleanup of the staging directory runs twice).
2. Signals: the child restores the default actions of SIGINT, SIGTERM, SIGHUP and SIGALRM (the
   parent's stop handlers belong to the parent), forgets the parent's deadline and stop request
   (:func:`stratopt.stopping.reset`: the parent stops and kills it, the child never raises a
   stop of its own), and asks the kernel to kill it when the parent dies
   (``PR_SET_PDEATHSIG``), so a killed solve leaves no orphan writing files.
3. An exception in the child is reported to the parent through a pipe (its exit code, type and
   message), and :meth:`ForkedWork.wait` raises :class:`ForkedWorkError` with them; a child
   killed by a signal is reported as such (an internal error).
4. A parent that stops waiting (an exception, an interrupt, ``--max-time``) kills the child
   (SIGKILL) and reaps it before the exception goes on (:meth:`ForkedWork.cancel`, or leaving the
   ``with`` block with an exception).

Where ``os.fork`` is not offered (not Linux), outside the main thread, or with
``STRATOPT_SERIAL=1`` in the environment, the work runs in the calling process at once: the same
files, on one core.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from types import TracebackType

from stratopt import stopping
from stratopt.errors import EXIT_INTERNAL, StratoptError

SERIAL_ENV = "STRATOPT_SERIAL"
"""Environment variable: ``1`` runs forked work in the calling process (one core)."""
FORK_AVAILABLE = sys.platform.startswith("linux") and hasattr(os, "fork")
"""Whether :class:`ForkedWork` forks here (Linux: ``fork`` and ``PR_SET_PDEATHSIG``)."""
MAX_MESSAGE_BYTES = 4096
"""Longest error message a child sends back."""
PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the kernel sends the child when its parent dies."""
CHILD_RESET_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP", "SIGALRM")
"""Signals whose default action the child restores (the parent's handlers stop the parent)."""


class ForkedWorkError(StratoptError):
    """The work failed in the worker process; ``exit_code`` is that of the error it raised there
    (a :class:`~stratopt.errors.StratoptError`'s own code, otherwise an internal error)."""

    exit_code = EXIT_INTERNAL


def forking() -> bool:
    """Whether forked work runs in a child here: :data:`FORK_AVAILABLE`, not :data:`SERIAL_ENV`,
    and the main thread (a child's death signal follows the thread that forked it, and a worker
    thread of a Dask cluster may end before the child)."""
    return (
        FORK_AVAILABLE
        and os.environ.get(SERIAL_ENV, "") != "1"
        and threading.current_thread() is threading.main_thread()
    )


def _die_with_parent(parent: int) -> None:
    """Have the kernel SIGKILL this child when ``parent`` dies; exit if it already has."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


class ForkedWork:
    """``work()`` run in a forked child, or here at once when :func:`forking` is False.

    Parameters
    ----------
    work : callable
        Writes files (into a staging directory); its return value is ignored.
    what : str
        What the work makes, for messages (``"timing.png and path.png"``).

    Use as a context manager, or call :meth:`wait` (and :meth:`cancel` on an exception)::

        with ForkedWork(lambda: plot(tmp / "a.png"), "a.png"):
            ...  # the parent's own work, on another core
        # here a.png is written, or ForkedWorkError was raised
    """

    def __init__(self, work: Callable[[], object], what: str) -> None:
        self.what = what
        self.pid: int | None = None
        self._pipe: int | None = None
        if not forking():
            work()
            return
        parent = os.getpid()
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            status = 1
            try:
                os.close(read)
                for name in CHILD_RESET_SIGNALS:
                    signal.signal(getattr(signal, name), signal.SIG_DFL)
                stopping.reset()
                _die_with_parent(parent)
                work()
                status = 0
            except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises it
                code = exc.exit_code if isinstance(exc, StratoptError) else EXIT_INTERNAL
                message = f"{code} {type(exc).__name__}: {exc}".encode("utf-8", "replace")
                with contextlib.suppress(OSError):
                    os.write(write, message[:MAX_MESSAGE_BYTES])
            finally:
                os._exit(status)
        os.close(write)
        self.pid, self._pipe = pid, read

    def wait(self) -> None:
        """Wait for the child; raise if it failed.

        Raises
        ------
        ForkedWorkError
            The work raised in the child (its type and message; the exit code of a
            :class:`~stratopt.errors.StratoptError`, else internal), or the child was killed.
        """
        if self.pid is None:
            return
        pid, pipe = self.pid, self._pipe
        try:
            chunks = []
            while chunk := os.read(pipe, MAX_MESSAGE_BYTES):
                chunks.append(chunk)
            _, status = os.waitpid(pid, 0)
        except BaseException:
            self.cancel()
            raise
        self.pid = None
        os.close(pipe)
        self._pipe = None
        status = os.waitstatus_to_exitcode(status)
        if status != 0:
            code, _, message = b"".join(chunks).decode("utf-8", "replace").partition(" ")
            if status < 0:
                message = message or f"killed by signal {signal.Signals(-status).name}"
            error = ForkedWorkError(f"{self.what}: the worker process failed: {message}")
            error.exit_code = int(code) if code.isdigit() else EXIT_INTERNAL
            raise error

    def cancel(self) -> None:
        """Kill the child (SIGKILL) and reap it; nothing when there is none."""
        if self.pid is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(self.pid, 0)
        self.pid = None
        if self._pipe is not None:
            os.close(self._pipe)
            self._pipe = None

    def __enter__(self) -> ForkedWork:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        if kind is None:
            self.wait()
        else:
            self.cancel()
