"""Exceptions shared by every layer, and the exit codes of the command line.

Every error a user can cause derives from :class:`StratoptError`; the CLI prints its message on one
line and exits with its ``exit_code``. The codes are documented in the README.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_NOT_CONTROLLABLE = 3
EXIT_NOT_CONVERGED = 4
EXIT_CHECK_FAILED = 5
EXIT_REFINE_FAILED = 6
EXIT_TIME_LIMIT = 7
"""``--max-time`` was exceeded: the command stopped; runs that had finished keep their outputs."""
EXIT_INTERRUPTED = 130
"""Stopped by SIGINT (Ctrl-C): 128 + the signal number, as a shell reports it."""
EXIT_TERMINATED = 143
"""Stopped by SIGTERM: 128 + the signal number; handled like SIGINT (clean exit, no traceback)."""


class StratoptError(Exception):
    """Base class of the errors stratopt reports to its user."""

    exit_code = EXIT_BAD_INPUT


class ModelError(StratoptError):
    """A model is inconsistent (for example a stratum whose dynamics leave its own level set)."""

    exit_code = EXIT_BAD_INPUT


class NotControllableError(StratoptError):
    """The bracket distribution does not span the required directions.

    Attributes
    ----------
    rank, required : int
        Rank reached and rank required.
    missing : list of str
        Human-readable description of directions that are not reached.
    """

    exit_code = EXIT_NOT_CONTROLLABLE

    def __init__(self, message: str, rank: int, required: int, missing: list[str]):
        super().__init__(message)
        self.rank = rank
        self.required = required
        self.missing = missing


class PlanCheckError(StratoptError):
    """A plan that its own model does not reproduce (its reached states differ from the
    re-simulation: the plan or its model was edited); exit 5, as ``simulate``'s check."""

    exit_code = EXIT_CHECK_FAILED


class NumericalError(StratoptError):
    """A NaN or infinite value appeared, or an integrator failed."""

    exit_code = EXIT_INTERNAL


class LimitError(StratoptError):
    """An input asks for more work than a named limit allows (file size, segment duration, block
    count, sweep size, bracket order, expression size, ``--max-time``); the message names the
    limit and the value that exceeded it."""

    exit_code = EXIT_BAD_INPUT


class Interrupted(BaseException):
    """A stop request delivered by a signal (SIGTERM) or the ``--max-time`` deadline, raised at
    a check point of :mod:`stratopt.stopping` (never inside a library's code).

    Derives from :class:`BaseException`, like :class:`KeyboardInterrupt`, so that no ``except
    Exception`` on the way up (a sweep case, a fallback) swallows it; the CLI turns it into its
    ``exit_code`` and a one-line message.
    """

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code
