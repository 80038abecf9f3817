"""The case of the generated relocation geometry suite (:mod:`benchmarks.relocation_suite`).

A generator (``side.py`` for the side-view terrain of model A, ``top.py`` for the top-view
object of model B) provides ``generate_cases(seed: int, count: int) -> list[Case]``: ``count``
seeded cases whose geometry is drawn within the generator's documented ranges.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Case:
    """One generated relocation case.

    Attributes
    ----------
    name
        Unique name of the case (``side-003``, ``top-011``); a row of the suite's table.
    problem
        The problem file's content, as ``yaml.safe_load`` of a problem YAML would give it
        (``states``, ``inputs``, ``dynamics``, ``parameters``, ``manipulation``, ...).
    run
        The run configuration's content (``start``, ``goal``, ``direction``,
        ``relocation_order``, ``options``, ...) without its ``problem:`` key: the runner
        supplies the problem.
    feasible
        True when the generator's rule says the case is feasible by construction (the suite's
        target: at least 90 % of these solved).
    reason
        Why the case is feasible (the construction rule that holds) or why it is not (the rule
        that fails: the expected refusal).
    """

    name: str
    problem: dict
    run: dict
    feasible: bool
    reason: str


__all__ = ["Case"]
