"""The merged table of a sweep: ``table.md`` and ``table.csv``, one row per case.

Rows are sorted by the values of the swept parameters (numbers before booleans before strings,
then by value), so the table does not depend on the order in which the cases finished.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from typing import Any

from stratopt.sweep.case import CaseRow

__all__ = [
    "MESSAGE_WIDTH",
    "RESULT_COLUMNS",
    "TIME_COLUMNS",
    "sort_rows",
    "table_csv",
    "table_markdown",
]

#: Characters of a message kept in table.md (table.csv has it whole).
MESSAGE_WIDTH = 100
#: Result columns after the parameters, in table order.
RESULT_COLUMNS = (
    "status",
    "mean_error",
    "max_error",
    "segments",
    "duration",
    "switches",
    "planning_s",
    "wall_s",
    "message",
)
#: Columns that measure time on the machine (they differ between otherwise identical runs).
TIME_COLUMNS = ("planning_s", "wall_s")
_ERROR_FORMAT = ".3e"
_DURATION_FORMAT = ".6g"
_SECONDS_FORMAT = ".2f"
_FORMATS = {
    "mean_error": _ERROR_FORMAT,
    "max_error": _ERROR_FORMAT,
    "duration": _DURATION_FORMAT,
    "planning_s": _SECONDS_FORMAT,
    "wall_s": _SECONDS_FORMAT,
}
_MISSING = "-"


def _key(value: Any) -> tuple[int, Any]:
    if isinstance(value, bool):
        return (1, int(value))
    if isinstance(value, (int, float)):
        return (0, float(value))
    if isinstance(value, str):
        return (2, value)
    return (3, json.dumps(value, sort_keys=True))


def sort_rows(rows: Sequence[CaseRow], columns: Sequence[str]) -> list[CaseRow]:
    """Rows sorted by their parameter values in column order (ties by case id)."""
    return sorted(
        rows, key=lambda r: (tuple(_key(r.parameters.get(c)) for c in columns), r.case_id)
    )


def _plain(value: Any) -> str:
    """A parameter value as text: shortest round-trip floats, JSON for lists and mappings."""
    if isinstance(value, (list, dict)):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _cell(row: CaseRow, column: str) -> str:
    value = getattr(row, column)
    if value is None:
        return _MISSING
    if column in _FORMATS:
        return format(value, _FORMATS[column])
    return str(value)


def table_csv(rows: Sequence[CaseRow], columns: Sequence[str]) -> str:
    """CSV with ``case_id``, the parameter columns and the result columns (full precision)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["case_id", *columns, *RESULT_COLUMNS])
    for row in sort_rows(rows, columns):
        results = [getattr(row, c) for c in RESULT_COLUMNS]
        writer.writerow(
            [
                row.case_id,
                *(_plain(row.parameters.get(c)) for c in columns),
                *("" if v is None else _plain(v) for v in results),
            ]
        )
    return buf.getvalue()


def _escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table_markdown(
    rows: Sequence[CaseRow], columns: Sequence[str], *, title: str, header: Sequence[str] = ()
) -> str:
    """Markdown table of the rows (messages shortened to ``MESSAGE_WIDTH`` characters)."""
    names = ["case", *columns, *(c.replace("_", " ") for c in RESULT_COLUMNS)]
    lines = [f"# {title}", "", *header, ""] if header else [f"# {title}", ""]
    lines += ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for row in sort_rows(rows, columns):
        message = row.message
        if len(message) > MESSAGE_WIDTH:
            message = message[: MESSAGE_WIDTH - 3] + "..."
        cells = [
            row.case_id,
            *(_plain(row.parameters.get(c)) for c in columns),
            *(_cell(row, c) for c in RESULT_COLUMNS if c != "message"),
            message,
        ]
        lines.append("| " + " | ".join(_escape(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"
