"""Progress reporting: a small callback interface the pipeline calls and the front end implements.

The pipeline and the planners never import a terminal library; they call a *progress callback*
``progress(step, done, total)``:

* ``step`` names a long step (:data:`STEP_SETUP`, :data:`STEP_WAYPOINTS`, :data:`STEP_ITERATIONS`,
  :data:`STEP_REFINEMENT`, :data:`STEP_RETIMING`, :data:`STEP_RESIMULATION`, or a batch such as
  ``"goals"`` or ``"cases"``);
* ``done`` of ``total`` units are finished; ``total = 0`` means "size unknown" (a spinner),
  ``done == total`` (with ``total > 0``) means the step is finished.

A step starts with the first call for it (usually ``done = 0``). :class:`NullProgress` ignores every
call; the command line provides a reporter drawing bars on stderr (``stratopt.report.progress_rich``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

__all__ = [
    "STEP_ITERATIONS",
    "STEP_REFINEMENT",
    "STEP_RESIMULATION",
    "STEP_RETIMING",
    "STEP_SETUP",
    "STEP_WAYPOINTS",
    "NullProgress",
    "ProgressCallback",
    "step_done",
    "step_started",
]

STEP_SETUP = "symbolic setup"
"""Model, bottom stratified system, P. Hall basis, brackets, formal ODE, compiled functions."""
STEP_WAYPOINTS = "waypoints"
"""Sub-segments of the multi-point path (one unit per target point)."""
STEP_ITERATIONS = "LS iterations"
"""Lafferriere-Sussmann iterations towards the current point (``total``: the iteration limit)."""
STEP_REFINEMENT = "refinement"
"""CasADi/IPOPT refinement (one solve; size unknown)."""
STEP_RETIMING = "retiming"
"""TOPPRA retiming under the actuator limits (one solve; size unknown)."""
STEP_RESIMULATION = "re-simulation"
"""Independent hybrid re-simulation (DOP853)."""


@runtime_checkable
class ProgressCallback(Protocol):
    """``progress(step, done, total)``: ``done`` of ``total`` units of ``step`` are finished.

    ``total = 0`` marks a step of unknown size; ``done == total > 0`` marks a finished step.
    Implementations must be cheap and must never raise.
    """

    def __call__(self, step: str, done: int, total: int) -> None: ...


class NullProgress:
    """A progress callback that ignores every call (the default of library functions)."""

    def __call__(self, step: str, done: int, total: int) -> None:
        """Ignore the call."""


def step_started(progress: ProgressCallback | None, step: str, total: int = 0) -> None:
    """Report that ``step`` starts (``0`` of ``total`` done); no-op when ``progress`` is None."""
    if progress is not None:
        progress(step, 0, total)


def step_done(progress: ProgressCallback | None, step: str, total: int = 1) -> None:
    """Report that ``step`` is finished (``total`` of ``total``); no-op when ``progress`` is None."""
    if progress is not None:
        progress(step, max(1, total), max(1, total))
