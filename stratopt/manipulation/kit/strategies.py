"""Step 5 of the relocation kit: strategies tried in order, each failure recorded.

A relocation that cannot be done directly (it cuts the material, it brings two fingers too close,
it breaks a limit) is done by a strategy of step 5: for an obstacle go around it, lift over it or
take smaller steps; for a finger collision alternate (move the blocking finger first) or move both
simultaneously. :func:`first_free` takes the first route of a list whose check finds no problem;
:func:`first_working` runs the first strategy that does not raise. Both record a decision for each
rejected candidate and, when none works, raise :class:`NoStrategyError` with every reason.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

from stratopt.manipulation.driver import RelocationError

R = TypeVar("R")


class NoStrategyError(RelocationError):
    """No strategy of step 5 works; ``reasons`` maps each tried strategy to why it failed."""

    def __init__(self, message: str, reasons: dict[str, str]) -> None:
        super().__init__(message)
        self.reasons = reasons


def first_free(
    candidates: Sequence[tuple[str, R]],
    problems: Callable[[R], list[str]],
    rejected: Callable[[str, list[str]], None],
) -> tuple[str, R]:
    """The first ``(name, route)`` of ``candidates`` with no ``problems(route)``; each route before
    it is reported to ``rejected(name, problems)``. Raises :class:`NoStrategyError`."""
    reasons: dict[str, str] = {}
    for name, route in candidates:
        found = problems(route)
        if not found:
            return name, route
        rejected(name, found)
        reasons[name] = "; ".join(found)
    raise NoStrategyError(
        "no route is free: " + "; ".join(f"{k}: {v}" for k, v in reasons.items()), reasons
    )


def first_working(
    order: Sequence[str],
    attempt: Callable[[str], R],
    failed: Callable[[str, RelocationError], None],
) -> R:
    """``attempt(name)`` of the first strategy of ``order`` that does not raise a
    :class:`~stratopt.manipulation.driver.RelocationError`; each one that does is reported to
    ``failed(name, error)``. Raises :class:`NoStrategyError` with every reason."""
    reasons: dict[str, str] = {}
    for name in order:
        try:
            return attempt(name)
        except RelocationError as exc:
            failed(name, exc)
            reasons[name] = str(exc)
    raise NoStrategyError("; ".join(reasons.values()), reasons)


__all__ = ["NoStrategyError", "first_free", "first_working"]
