"""Finger-relocation runs: load, plan, re-simulate, refine and retime, write (orchestration layer).

:func:`run_relocation` is what ``stratopt solve`` calls for a run whose problem has a
``manipulation:`` section; the model kind of the problem (:func:`stratopt.config.kind.manipulation_kind`)
chooses the writer: :func:`stratopt.relocation.stair.run_stair` (model A, multi-surface) or
:func:`stratopt.relocation.regrasp.run_regrasp` (model B). Both return a :class:`RelocationOutcome`.
"""

from __future__ import annotations

from pathlib import Path

from stratopt.config.kind import manipulation_kind
from stratopt.manipulation.regrasp import REGRASP_KIND
from stratopt.relocation.outcome import RelocationOutcome
from stratopt.report.progress import ProgressCallback


def run_relocation(
    config: Path, output: Path | None = None, progress: ProgressCallback | None = None
) -> RelocationOutcome:
    """Plan, re-simulate and write the finger-relocation run ``config`` into ``output``
    (default ``results/<name>``): plan.json, the figures, report.md and report.html (figures
    embedded). ``progress(step, done, total)`` is told about each stage."""
    if manipulation_kind(config) == REGRASP_KIND:
        from stratopt.relocation.regrasp import run_regrasp

        return run_regrasp(config, output, progress)
    from stratopt.relocation.stair import run_stair

    return run_stair(config, output, progress)


__all__ = ["RelocationOutcome", "run_relocation"]
