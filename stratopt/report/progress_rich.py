"""Progress bars on stderr with ``rich``: the command line's implementation of the progress callback.

Only the command line imports this module (the pipeline sees a plain
:class:`~stratopt.report.progress.ProgressCallback`). Bars are drawn only when stderr is a terminal
and the command is neither ``--quiet`` nor ``--json``; otherwise, for batch steps (goals of a
comparison, cases of a sweep) one plain line per finished unit is written to stderr unless quiet,
so that logs of long batches still show where they are.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)

__all__ = ["RichProgress"]

REFRESH_PER_SECOND = 8


class RichProgress:
    """A progress callback drawing one bar (or spinner) per step on ``console`` (stderr).

    Parameters
    ----------
    console : rich.console.Console
        Where to draw (the CLI's stderr console).
    enabled : bool
        Draw bars; the CLI passes ``console.is_terminal and not (quiet or json)``.
    line_steps : collection of str
        Steps reported as plain lines (``"goal 3/50"``) when bars are disabled.
    lines : bool
        Whether plain lines are written at all when bars are disabled (False with --quiet/--json).

    Use as a context manager around the command body; calls after exit are ignored.
    """

    def __init__(
        self,
        console: Console,
        *,
        enabled: bool,
        line_steps: tuple[str, ...] = (),
        lines: bool = True,
    ) -> None:
        self.console = console
        self.enabled = enabled
        self.line_steps = tuple(line_steps)
        self.lines = lines
        self._tasks: dict[str, TaskID] = {}
        self._progress: Progress | None = None

    def __enter__(self) -> RichProgress:
        if self.enabled:
            self._progress = Progress(
                SpinnerColumn(),
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=self.console,
                transient=True,
                refresh_per_second=REFRESH_PER_SECOND,
                redirect_stdout=False,
                redirect_stderr=False,
            )
            self._progress.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None
        self._tasks.clear()

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        """Hide the bars while the caller prints to stdout (a live display on stderr would
        interleave with it), then show them again."""
        if self._progress is None:
            yield
            return
        self._progress.stop()
        try:
            yield
        finally:
            self._progress.start()

    def __call__(self, step: str, done: int, total: int) -> None:
        """Update the bar of ``step`` (created at its first call); never raises."""
        try:
            self._update(step, int(done), int(total))
        except Exception:  # noqa: BLE001 - progress must never break a run
            return

    def _update(self, step: str, done: int, total: int) -> None:
        if self._progress is None:
            if self.lines and step in self.line_steps and done > 0:
                self.console.print(f"{step} {done}/{total}", markup=False, highlight=False)
            return
        task = self._tasks.get(step)
        if task is None:
            task = self._progress.add_task(step, total=total if total > 0 else None)
            self._tasks[step] = task
        if total > 0:
            self._progress.update(task, completed=done, total=total)
            if done >= total:
                self._progress.remove_task(task)
                del self._tasks[step]
        else:
            self._progress.update(task, completed=done)
