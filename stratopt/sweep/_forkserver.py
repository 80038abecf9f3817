"""Imported first by the fork server of a local sweep (its first preload module), nowhere else.

The fork server and the workers it forks belong to the terminal's process group, so Ctrl-C
reaches them too; the sweep process alone handles it (it terminates its workers). Importing this
module in the fork server

* ignores SIGINT there, and so in every worker it forks (the fork server gives its children the
  handlers it had before it started serving); the sweep process also starts the fork server
  with SIGINT blocked (:func:`stratopt.sweep.runner._sigint_held`), which covers the fork
  server's start-up before this import;
* makes ``sys.excepthook`` quiet: the fork server reports an exception of a child that fails
  to start (a worker forked while the sweep shuts its pool down finds the pool's semaphores
  gone) with it, which printed a traceback on the user's terminal after the sweep's own message.
  The sweep process notices a worker that died (the pool breaks) and says so in one line.

Set :data:`TRACEBACKS_ENV` to ``1`` to see those tracebacks again.
"""

from __future__ import annotations

import os
import signal
import sys
from types import TracebackType

TRACEBACKS_ENV = "STRATOPT_WORKER_TRACEBACKS"
"""Environment variable: ``1`` keeps the fork server's tracebacks on stderr."""


def _quiet_excepthook(
    kind: type[BaseException], value: BaseException, traceback: TracebackType | None
) -> None:
    """Print nothing: the sweep process reports a worker that failed."""


signal.signal(signal.SIGINT, signal.SIG_IGN)
if os.environ.get(TRACEBACKS_ENV, "") != "1":
    sys.excepthook = _quiet_excepthook
