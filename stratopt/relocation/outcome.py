"""The outcome of a finger-relocation run, whichever the model (one type for both writers)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass
class RelocationOutcome:
    """A written relocation run: the loaded ``run``, the planner's ``result``, the re-simulation
    ``check`` of its plan and the ``output`` directory.

    ``result`` is the driver's :class:`~stratopt.manipulation.driver.RelocationResult`, ``check``
    the :class:`~stratopt.manipulation.check.PlanCheck` of its plan.
    """

    run: Any
    result: Any
    check: Any
    output: Path
    refine_failed: bool = False
    """A requested refinement failed; the unrefined plan was written (exit code 6)."""

    @property
    def success(self) -> bool:
        return bool(self.result.success and self.check.ok)
