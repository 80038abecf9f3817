"""One case of a sweep, as run by a worker: build the run, solve it, collect its files and a row.

:func:`run_case` is what the process pool or the Dask workers execute. It never raises for a
problem of the case: invalid values, uncontrollable systems, numerical failures and internal errors
become a :class:`CaseRow` with a status and a message. The files a solve writes are produced in a
worker-local temporary directory and returned, so the client writes every case directory itself
(atomically) and the workers need no access to the output directory.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import signal
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from stratopt.config.errors import ConfigError
from stratopt.config.yaml_positions import NodeInfo, PathKey
from stratopt.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    EXIT_REFINE_FAILED,
    NotControllableError,
    NumericalError,
    StratoptError,
)
from stratopt.sweep.spec import SweepCase, build_case_run
from stratopt.sweep.tempdirs import CASE_KIND, owned_prefix

__all__ = [
    "CONVERGED",
    "ERROR_STATUSES",
    "THREAD_VARIABLES",
    "WORKER_MODULES",
    "CaseResult",
    "CaseRow",
    "CaseTask",
    "error_row",
    "prepare_worker",
    "run_case",
    "single_threaded",
]

CONVERGED = "converged"
STATUS_BAD_INPUT = "bad_input"
STATUS_NOT_CONTROLLABLE = "not_controllable"
STATUS_NUMERICAL = "numerical_error"
STATUS_ERROR = "error"
#: Statuses of cases that raised (no plan written; such cases are run again on a re-run).
ERROR_STATUSES = frozenset(
    {STATUS_BAD_INPUT, STATUS_NOT_CONTROLLABLE, STATUS_NUMERICAL, STATUS_ERROR}
)
#: Environment variables that keep numerical libraries to one thread per worker process.
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
_SINGLE_THREAD = "1"
#: Modules a case needs (imported by :func:`prepare_worker` before the first case).
WORKER_MODULES = ("stratopt.pipeline", "stratopt.report.plots", "stratopt.report.summary")
_PLAN_STATUS_EXIT = {CONVERGED: EXIT_OK, "refine_failed": EXIT_REFINE_FAILED}


def single_threaded() -> None:
    """Limit BLAS/OpenMP to one thread in this process, and draw the figures in it, not in a
    forked worker (:data:`stratopt.forked.SERIAL_ENV`): the sweep's workers already use the
    cores. Keeps values the user set."""
    from stratopt.forked import SERIAL_ENV

    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, _SINGLE_THREAD)
    os.environ.setdefault(SERIAL_ENV, "1")


def prepare_worker() -> None:
    """Initializer of a pool worker: one thread, and the pipeline imported before the first case.

    The imports (SymPy, SciPy, matplotlib) would otherwise be counted in the first case's time.
    """
    single_threaded()
    for name in WORKER_MODULES:
        importlib.import_module(name)


ORPHAN_EXIT = 70
"""Exit status of a worker that ends itself because its sweep process died."""


def start_worker(parent_watch: Any) -> None:
    """Initializer of a local pool worker: end with the sweep process, then :func:`prepare_worker`.

    ``parent_watch`` is the read end of a pipe whose only write end the sweep process holds; a
    daemon thread blocks on it and, at EOF (the sweep process exited or was killed, SIGKILL
    included), ends this worker at once (:func:`os._exit`), whatever case it runs. Workers are
    forked by a fork server, so the death of the sweep process is not a parent death for them.
    SIGINT is ignored: Ctrl-C reaches the whole process group, and the sweep process alone
    handles it (it terminates its workers).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        with contextlib.suppress(EOFError, OSError):
            while True:
                parent_watch.recv_bytes()
        os._exit(ORPHAN_EXIT)

    threading.Thread(target=watch, name="stratopt-sweep-watch", daemon=True).start()
    prepare_worker()


@dataclass
class CaseRow:
    """The summary of one case (one row of the merged table, saved as ``row.json``).

    Attributes
    ----------
    case_id : str
        Stable id (hash of the case's values).
    parameters : dict
        Swept columns -> values.
    status : str
        The plan's status (``converged``, ``partial``, ``refine_failed``, ``invalid``) or, when the
        case raised, ``bad_input``, ``not_controllable``, ``numerical_error`` or ``error``.
    message : str
        The plan's message or the error.
    exit_code : int
        What ``stratopt solve`` would have exited with for this case.
    mean_error, max_error : float or None
        Euclidean errors at the described points.
    segments, switches : int or None
        Plan size and stratum switches.
    duration : float or None
        Total duration of the plan.
    planning_s, wall_s : float or None
        Planning time (LS and segmenter) and wall time of the whole case on its worker.
    config_hash : str
        SHA-256 of the case's run config (a result is reused only while it matches).
    """

    case_id: str
    parameters: dict[str, Any]
    status: str
    message: str
    exit_code: int
    mean_error: float | None = None
    max_error: float | None = None
    segments: int | None = None
    duration: float | None = None
    switches: int | None = None
    planning_s: float | None = None
    wall_s: float | None = None
    config_hash: str = ""

    @property
    def converged(self) -> bool:
        """True if every described point was reached within tolerance."""
        return self.status == CONVERGED

    @property
    def raised(self) -> bool:
        """True if the case raised instead of producing a plan."""
        return self.status in ERROR_STATUSES

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``row.json``."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CaseRow:
        """Read a row written by :meth:`to_dict`.

        Raises
        ------
        StratoptError
            If keys are missing or unknown.
        """
        names = set(cls.__dataclass_fields__)
        if not isinstance(data, dict) or set(data) - names or "case_id" not in data:
            raise StratoptError("not a sweep row")
        try:
            return cls(**data)
        except TypeError as exc:
            raise StratoptError(f"not a sweep row: {exc}") from None


@dataclass(frozen=True)
class CaseTask:
    """Everything a worker needs to run one case (plain, picklable data).

    Attributes
    ----------
    case : SweepCase
        The case (its run config data and where its values came from).
    sweep_path : str
        The sweep file (for error messages).
    base_path : str
        The base run config, absolute (relative ``problem`` refs resolve from its folder).
    base_positions : dict
        Positions of the base config's entries.
    case_dir : str
        Absolute final directory of the case (plan.json's problem path is relative to it).
    temp_root : str or None
        Folder in which the worker writes the case's files before it returns them (the local
        sweep's own ``stratopt-sweep-<pid>-*`` folder, removed by the sweep process whatever
        happens to the worker); ``None``: the worker's temporary folder.
    """

    case: SweepCase
    sweep_path: str
    base_path: str
    base_positions: dict[PathKey, NodeInfo] = field(repr=False)
    case_dir: str
    temp_root: str | None = None


@dataclass
class CaseResult:
    """A finished case: its row and the files of its directory (name -> bytes)."""

    row: CaseRow
    files: dict[str, bytes] = field(default_factory=dict)


def error_row(case: SweepCase, exc: BaseException) -> CaseRow:
    """The row of a case that raised ``exc``."""
    if isinstance(exc, ConfigError):
        status, code = STATUS_BAD_INPUT, EXIT_BAD_INPUT
    elif isinstance(exc, NotControllableError):
        status, code = STATUS_NOT_CONTROLLABLE, exc.exit_code
    elif isinstance(exc, NumericalError):
        status, code = STATUS_NUMERICAL, exc.exit_code
    elif isinstance(exc, StratoptError):
        status, code = STATUS_BAD_INPUT, exc.exit_code
    else:
        status, code = STATUS_ERROR, EXIT_INTERNAL
    message = str(exc) if isinstance(exc, StratoptError) else f"{type(exc).__name__}: {exc}"
    return CaseRow(
        case_id=case.case_id,
        parameters=dict(case.parameters),
        status=status,
        message=message.replace("\n", " "),
        exit_code=code,
        config_hash=case.config_hash,
    )


def _collect(directory: Path) -> dict[str, bytes]:
    return {
        p.relative_to(directory).as_posix(): p.read_bytes()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def run_case(task: CaseTask) -> CaseResult:
    """Build, solve and write one case; every problem of the case becomes its row.

    Parameters
    ----------
    task : CaseTask
        The case and where it came from.

    Returns
    -------
    CaseResult
        The row and, when a plan was produced, the files ``write_outputs`` wrote.
    """
    from stratopt.pipeline import solve_run, write_outputs

    single_threaded()
    case = task.case
    t0 = time.perf_counter()
    try:
        run = build_case_run(Path(task.sweep_path), Path(task.base_path), task.base_positions, case)
        outcome = solve_run(run, Path(task.case_dir))
        with tempfile.TemporaryDirectory(prefix=owned_prefix(CASE_KIND), dir=task.temp_root) as tmp:
            out = Path(tmp) / "case"
            write_outputs(outcome, out)
            files = _collect(out)
    except Exception as exc:  # noqa: BLE001 - a failing case is a row, never a crashed sweep
        row = error_row(case, exc)
        row.wall_s = time.perf_counter() - t0
        return CaseResult(row)
    plan = outcome.plan
    described = [
        e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"
    ]
    row = CaseRow(
        case_id=case.case_id,
        parameters=dict(case.parameters),
        status=plan.status,
        message=plan.message.replace("\n", " "),
        exit_code=_PLAN_STATUS_EXIT.get(plan.status, EXIT_NOT_CONVERGED),
        mean_error=sum(described) / len(described) if described else None,
        max_error=max(described) if described else None,
        segments=len(plan.segments),
        duration=plan.duration,
        switches=int(plan.info.get("switches", 0)),
        planning_s=outcome.timings.get("planning"),
        wall_s=time.perf_counter() - t0,
        config_hash=case.config_hash,
    )
    return CaseResult(row, files)
