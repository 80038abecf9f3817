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


class NumericalError(StratoptError):
    """A NaN or infinite value appeared, or an integrator failed."""

    exit_code = EXIT_INTERNAL


class LimitError(StratoptError):
    """An input asks for more work than a named limit allows (file size, segment duration, block
    count, sweep size, bracket order, expression size, ``--max-time``); the message names the
    limit and the value that exceeded it."""

    exit_code = EXIT_BAD_INPUT
