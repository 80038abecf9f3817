"""The error raised for any problem in a YAML file: it names the file, the line and the field."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from stratopt.errors import StratoptError
from stratopt.expr import ExpressionError

__all__ = ["ConfigError", "ErrorDetail"]


@dataclass(frozen=True)
class ErrorDetail:
    """One further error reported together with the first one of a :class:`ConfigError`."""

    line: int | None
    field: str | None
    reason: str

    def __str__(self) -> str:
        parts = [f"line {self.line}" if self.line is not None else None, self.field, self.reason]
        return ": ".join(p for p in parts if p)


class ConfigError(StratoptError):
    """A problem or run file is invalid.

    Parameters
    ----------
    reason : str
        What is wrong and what was expected.
    file : str or None
        The file as given by the user (or resolved).
    line, column : int or None
        1-based position; ``column`` only where it is meaningful (expressions, YAML syntax).
    field : str or None
        Dotted path of the field, sequence items as ``[i]`` (0-based),
        e.g. ``"strata.S1.dynamics.x"`` or ``"waypoints[2].t"``.
    details : Sequence[ErrorDetail]
        Further errors found in the same pass (shown indented after the first).

    Notes
    -----
    ``str(error)`` is ``"file:line: field: reason"`` (``"file:line:column: ..."`` when the column
    is known), missing parts omitted, followed by one line per further error.
    """

    def __init__(
        self,
        reason: str,
        *,
        file: str | None = None,
        line: int | None = None,
        column: int | None = None,
        field: str | None = None,
        details: Sequence[ErrorDetail] = (),
    ) -> None:
        self.reason = reason
        self.file = file
        self.line = line
        self.column = column
        self.field = field
        self.details = tuple(details)
        super().__init__(str(self))

    @classmethod
    def from_expression(cls, error: ExpressionError) -> ConfigError:
        """Convert an :class:`~stratopt.expr.ExpressionError` keeping its location."""
        loc = error.location
        return cls(error.reason, file=loc.file, line=loc.line, column=loc.column, field=loc.field)

    def __str__(self) -> str:
        head = ""
        if self.file is not None:
            head = self.file
            if self.line is not None:
                head += f":{self.line}"
                if self.column is not None:
                    head += f":{self.column}"
        elif self.line is not None:
            head = f"line {self.line}"
        parts = [p for p in (head, self.field) if p]
        parts.append(self.reason)
        text = ": ".join(parts)
        for detail in self.details:
            text += f"\n  also {detail}"
        return text
