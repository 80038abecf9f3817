"""Run a sweep: skip finished cases, run the others on a process pool or on Dask, merge the table.

Layout of the output directory::

    <output>/cases/<case_id>/   plan.json, trajectory.csv, path.png, report.md, ... (as `solve`),
                                config.yaml (the case's run config) and row.json (its summary)
    <output>/table.md           the merged table (sorted by the swept values)
    <output>/table.csv

Every case directory is written atomically when its case finishes (:func:`stratopt.io.atomic_directory`)
and the tables are rewritten atomically after every finished case, so an interrupted sweep keeps
every finished result. A case is skipped on a re-run when its directory holds ``plan.json`` and a
``row.json`` of the same run config (cases that raised are tried again).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from stratopt.errors import (
    EXIT_INTERNAL,
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    StratoptError,
)
from stratopt.io import atomic_directory, claim_directory, dumps_json, write_text_atomic
from stratopt.plan import PLAN_FILE
from stratopt.stopping import check_stop
from stratopt.sweep.case import (
    THREAD_VARIABLES,
    WORKER_MODULES,
    CaseResult,
    CaseRow,
    CaseTask,
    error_row,
    prepare_worker,
    run_case,
    single_threaded,
    start_worker,
)
from stratopt.sweep.spec import SweepCase, SweepSpec, load_sweep
from stratopt.sweep.table import sort_rows, table_csv, table_markdown
from stratopt.sweep.tempdirs import remove_stale, sweep_temp_root, use_owned_multiprocessing_dir

__all__ = [
    "CASES_DIRECTORY",
    "CONFIG_FILE",
    "PLAN_FILE",
    "ROW_FILE",
    "STATUS_FAILED",
    "STATUS_INTERRUPTED",
    "STATUS_OK",
    "TABLE_CSV",
    "TABLE_MARKDOWN",
    "Progress",
    "SweepResult",
    "execute_sweep",
    "run_sweep",
]

CASES_DIRECTORY = "cases"
ROW_FILE = "row.json"
CONFIG_FILE = "config.yaml"
TABLE_MARKDOWN = "table.md"
TABLE_CSV = "table.csv"
STATUS_OK = "ok"
STATUS_FAILED = "failed"
STATUS_INTERRUPTED = "interrupted"
#: Start method of the local pool: workers fork from a single-threaded server that imported the
#: pipeline once (no fork of a possibly threaded parent, no import per worker); ``spawn`` where
#: there is no fork server.
START_METHOD = "forkserver"
FALLBACK_START_METHOD = "spawn"
#: Modules the fork server imports before it forks workers (the first one ignores SIGINT there
#: and quiets the fork server's tracebacks: :mod:`stratopt.sweep._forkserver`).
PRELOAD_MODULES = ("stratopt.sweep._forkserver", "stratopt.sweep.case", *WORKER_MODULES)
_DASK_KEY_PREFIX = "stratopt-sweep"
#: What a sweep writes in its output directory (listed in its ``.stratopt-results`` marker).
SWEEP_ENTRIES = ("cases", "table.md", "table.csv")
WORKER_STOP_TIMEOUT = 2.0
"""Seconds a terminated worker is given to exit before it is killed."""
STOP_POLL_SECONDS = 0.25
"""Seconds between check points while the sweep waits for its cases (``--max-time``, SIGTERM)."""

#: ``progress(done, total, row)``: called after each case finished in this run; ``done`` counts
#: the skipped cases too.
Progress = Callable[[int, int, CaseRow], None]


@dataclass
class SweepResult:
    """What a sweep did.

    Attributes
    ----------
    status : str
        ``ok`` (every case converged), ``failed`` (some case did not converge or raised) or
        ``interrupted`` (a worker process died; re-run to complete the sweep).
    message : str
        One line for the user.
    rows : list of CaseRow
        Every case with a result, sorted like the table.
    table_path : Path
        ``table.md`` (``table.csv`` beside it).
    skipped, ran, failed : int
        Cases reused from an earlier run, cases run now, and rows that did not converge.
    output : Path
        The sweep's output directory.
    pending : int
        Cases without a result (non-zero only when interrupted).
    """

    status: str
    message: str
    rows: list[CaseRow]
    table_path: Path
    skipped: int
    ran: int
    failed: int
    output: Path = field(default_factory=Path)
    pending: int = 0

    @property
    def csv_path(self) -> Path:
        """``table.csv`` beside ``table.md``."""
        return self.table_path.with_name(TABLE_CSV)

    @property
    def exit_code(self) -> int:
        """0 when every case converged, 4 when some case failed, 1 when interrupted."""
        return {STATUS_OK: EXIT_OK, STATUS_FAILED: EXIT_NOT_CONVERGED}.get(
            self.status, EXIT_INTERNAL
        )


def _finished_row(case_dir: Path, case: SweepCase) -> CaseRow | None:
    """The saved row of a finished case, or None if the case must (re-)run."""
    row_path, plan_path = case_dir / ROW_FILE, case_dir / PLAN_FILE
    if not (row_path.is_file() and plan_path.is_file()):
        return None
    try:
        row = CaseRow.from_dict(json.loads(row_path.read_text(encoding="utf-8")))
        json.loads(plan_path.read_text(encoding="utf-8"))
    except (OSError, ValueError, StratoptError):
        return None
    if row.case_id != case.case_id or row.config_hash != case.config_hash or row.raised:
        return None
    row.parameters = dict(case.parameters)
    return row


def _previous_row(case_dir: Path, case: SweepCase) -> CaseRow | None:
    """The saved row of a case that raised last time (shown until the case runs again)."""
    try:
        row = CaseRow.from_dict(json.loads((case_dir / ROW_FILE).read_text(encoding="utf-8")))
    except (OSError, ValueError, StratoptError):
        return None
    if row.case_id != case.case_id or row.config_hash != case.config_hash:
        return None
    return row


def _case_config(case: SweepCase, base_path: Path, case_dir: Path) -> str:
    """The case's run config as YAML (``problem`` relative to the case directory, or absolute)."""
    data = dict(case.data)
    problem = data.get("problem")
    if isinstance(problem, str):
        absolute = os.path.normpath(base_path.parent / problem)
        shared = os.path.commonpath([absolute, os.path.normpath(case_dir)])
        related = shared != os.path.dirname(shared)  # more in common than the file-system root
        data["problem"] = os.path.relpath(absolute, case_dir) if related else absolute
    header = f"# Case {case.case_id}: " + ", ".join(f"{k}={v}" for k, v in case.parameters.items())
    return header + "\n" + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


class _Recorder:
    """Writes finished cases and the merged table; keeps the rows."""

    def __init__(self, spec: SweepSpec, output: Path, progress: Progress | None) -> None:
        self.spec = spec
        self.output = output
        self.progress = progress
        self.rows: dict[str, CaseRow] = {}
        self.ran = 0
        self.skipped = 0
        self.base_path = spec.base_path.resolve()

    def case_dir(self, case: SweepCase) -> Path:
        return self.output / CASES_DIRECTORY / case.case_id

    def record(self, case: SweepCase, result: CaseResult, *, notify: bool = True) -> None:
        """Write the case directory atomically, rewrite the tables, report progress."""
        directory = self.case_dir(case)
        # the sweep directory is claimed (marked, locked), so its case directories are its own
        with atomic_directory(directory, force=True) as tmp:
            for name, content in result.files.items():
                target = tmp / name
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(content)
            write_text_atomic(tmp / CONFIG_FILE, _case_config(case, self.base_path, directory))
            write_text_atomic(tmp / ROW_FILE, dumps_json(result.row.to_dict()))
        self.rows[case.case_id] = result.row
        self.ran += 1
        self.write_tables()
        if notify and self.progress is not None:
            self.progress(self.skipped + self.ran, len(self.spec.cases), result.row)

    def write_tables(self) -> None:
        rows = list(self.rows.values())
        columns = self.spec.columns
        converged = sum(1 for r in rows if r.converged)
        header = [
            f"Sweep `{self.spec.path}` over base `{self.spec.base_path}` ({self.spec.mode}, "
            f"{len(self.spec.cases)} cases): {len(rows)} with results, {converged} converged.",
            "Errors are Euclidean distances at the described points; each case's files are in "
            f"`{CASES_DIRECTORY}/<case>/`.",
        ]
        write_text_atomic(
            self.output / TABLE_MARKDOWN,
            table_markdown(rows, columns, title=f"Sweep {self.spec.name}", header=header),
        )
        write_text_atomic(self.output / TABLE_CSV, table_csv(rows, columns))


@contextlib.contextmanager
def _thread_environment() -> Iterator[None]:
    """Set the single-thread variables (where unset) while worker processes are started; restore
    them, and :data:`stratopt.forked.SERIAL_ENV`, afterwards (a later solve in this process
    forks its figure work again)."""
    from stratopt.forked import SERIAL_ENV

    saved = {name: os.environ.get(name) for name in (*THREAD_VARIABLES, SERIAL_ENV)}
    single_threaded()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _harvest(futures: dict[Any, CaseTask], recorder: _Recorder, done: set[str]) -> None:
    """Record results that finished but were not consumed yet (after an interruption)."""
    for future, task in futures.items():
        if task.case.case_id in done or not future.done() or future.cancelled():
            continue
        with contextlib.suppress(Exception):
            if future.exception() is None:
                recorder.record(task.case, future.result(), notify=False)
                done.add(task.case.case_id)


def _finished_with_check_points(futures: dict[Any, CaseTask], wait_some) -> Iterator[Any]:
    """The futures as they finish (in case order among those found finished together), with a
    check point of :mod:`stratopt.stopping` between calls of ``wait_some(pending)``, which
    returns when one finished or after about :data:`STOP_POLL_SECONDS`: ``--max-time`` and
    SIGTERM stop a sweep that waits for long cases."""
    pending = list(futures)
    while pending:
        check_stop()
        wait_some(pending)
        finished = [f for f in pending if f.done()]  # one look: done() may change meanwhile
        pending = [f for f in pending if f not in finished]
        yield from finished


def _wait_local(pending: list[Future]) -> None:
    wait(pending, timeout=STOP_POLL_SECONDS, return_when=FIRST_COMPLETED)


def _wait_dask(pending: list[Any]) -> None:
    import asyncio

    from distributed import wait as dask_wait

    # distributed raises asyncio's TimeoutError (the builtin one from Python 3.11)
    with contextlib.suppress(TimeoutError, asyncio.TimeoutError):
        dask_wait(pending, timeout=STOP_POLL_SECONDS, return_when="FIRST_COMPLETED")


def _pool_context() -> multiprocessing.context.BaseContext:
    if START_METHOD not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context(FALLBACK_START_METHOD)
    context = multiprocessing.get_context(START_METHOD)
    context.set_forkserver_preload(list(PRELOAD_MODULES))
    return context


class SweepTerminated(KeyboardInterrupt):
    """SIGTERM reached the sweep process: the pool is stopped like on Ctrl-C."""


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """In the main thread, SIGTERM raises :class:`SweepTerminated` (when no handler is set)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield  # somebody else handles SIGTERM
        return

    def terminate(signum: int, frame: object) -> None:
        raise SweepTerminated("terminated (SIGTERM)")

    signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes (running cases are abandoned), kill stragglers."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()
    deadline = time.monotonic() + WORKER_STOP_TIMEOUT
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()


def _shut_down_stopped(pool: ProcessPoolExecutor) -> None:
    """Shut down a pool whose workers :func:`_stop_workers` ended, and wait for its manager thread.

    ``shutdown(wait=False)``: waiting in ``shutdown`` could block on the call queue's feeder (its
    readers are gone). The manager thread then drops the last references to the pool's queues,
    whose finalisers unlink their named semaphores; the program ends with ``os._exit``
    (:func:`stratopt.cli.run`), which does not wait for that thread as the interpreter's teardown
    would, so a finaliser cut between ``sem_unlink`` and its message to the resource tracker made
    the tracker print "leaked semaphore" warnings after the one-line message (1 Ctrl-C in 40 at
    0.9 s). The thread is joined here, for at most :data:`WORKER_STOP_TIMEOUT` seconds.
    """
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False)
    if isinstance(manager, threading.Thread) and manager is not threading.current_thread():
        manager.join(WORKER_STOP_TIMEOUT)


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Block SIGINT in the main thread while the pool starts its processes, then deliver it.

    The fork server and the workers are started while this holds, and they keep the blocked
    signal (a signal mask survives ``fork`` and ``exec``): Ctrl-C, which reaches the whole
    process group, never interrupts them in their start-up (an import half done, a pickled
    process object half read) and never prints their tracebacks. A SIGINT that arrives meanwhile
    stays pending and is delivered to this process when the block ends, in this function: the
    caller's ``except`` stops the pool. Elsewhere than the main thread, or without
    ``pthread_sigmask``, it does nothing.
    """
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "pthread_sigmask"
    ):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _run_pool(
    tasks: list[CaseTask], recorder: _Recorder, workers: int, temp_root: Path
) -> str | None:
    """Run on a local process pool; returns a message when the pool broke.

    Every worker holds the read end of a pipe whose only writer is this process and ends itself
    when it reads EOF (:func:`stratopt.sweep.case.start_worker`): killed with SIGKILL or SIGTERM,
    the sweep leaves no worker (and so no fork server) behind. SIGTERM and Ctrl-C first record
    the cases that finished, then terminate the workers. The workers ignore SIGINT (Ctrl-C
    reaches the whole process group; this process stops them) and are started with it blocked
    (:func:`_sigint_held`); they write in ``temp_root``, which the caller removes.
    """
    use_owned_multiprocessing_dir()
    context = _pool_context()
    done: set[str] = set()
    tasks = [dataclasses.replace(t, temp_root=str(temp_root)) for t in tasks]
    futures: dict[Future[CaseResult], CaseTask] = {}
    watch_read, watch_write = context.Pipe(duplex=False)
    with (
        contextlib.closing(watch_write),
        contextlib.closing(watch_read),
        _sigterm_raises(),
        _thread_environment(),
    ):
        with _sigint_held():
            pool = ProcessPoolExecutor(
                workers, mp_context=context, initializer=start_worker, initargs=(watch_read,)
            )
        with pool:
            try:
                with _sigint_held():
                    for task in tasks:
                        futures[pool.submit(run_case, task)] = task
                for future in _finished_with_check_points(futures, _wait_local):
                    task = futures[future]
                    try:
                        result = future.result()
                    except BrokenProcessPool as exc:
                        _harvest(futures, recorder, done)
                        return f"a worker process died ({exc})"
                    except Exception as exc:  # noqa: BLE001 - e.g. an unpicklable result
                        result = CaseResult(error_row(task.case, exc))
                    done.add(task.case.case_id)
                    recorder.record(task.case, result)
            except BaseException:
                # no future.cancel(): Python 3.11's pool then fails on the cancelled futures when
                # it finds the terminated workers (InvalidStateError in its thread); the
                # terminated workers run nothing more, and the pool marks every pending case
                # broken
                _stop_workers(pool)
                _harvest(futures, recorder, done)
                _shut_down_stopped(pool)
                raise
    return None


def _run_dask(tasks: list[CaseTask], recorder: _Recorder, scheduler: str) -> str | None:
    """Run on a Dask distributed cluster (``distributed.Client(scheduler)``)."""
    try:
        from distributed import Client
    except ImportError:
        raise StratoptError(
            "--scheduler needs Dask distributed: pip install dask distributed"
        ) from None
    token = uuid.uuid4().hex[:8]
    done: set[str] = set()
    try:
        client = Client(scheduler)
    except (OSError, ValueError, TypeError) as exc:  # unreachable, or not an address at all
        raise StratoptError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
    with client:
        # One thread and the pipeline imported on every worker before the first case.
        with contextlib.suppress(Exception):
            client.run(prepare_worker)
        futures = {
            client.submit(
                run_case, t, key=f"{_DASK_KEY_PREFIX}-{t.case.case_id}-{token}", pure=False
            ): t
            for t in tasks
        }
        try:
            for future in _finished_with_check_points(futures, _wait_dask):
                task = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker: a row, not a crash
                    result = CaseResult(error_row(task.case, exc))
                done.add(task.case.case_id)
                recorder.record(task.case, result)
        except BaseException:
            pending = [f for f, t in futures.items() if t.case.case_id not in done]
            with contextlib.suppress(Exception):
                client.cancel([f for f in pending if not f.done()])
            for future, task in futures.items():
                if task.case.case_id in done or future.status != "finished":
                    continue
                with contextlib.suppress(Exception):
                    recorder.record(task.case, future.result(timeout=1), notify=False)
                    done.add(task.case.case_id)
            raise
    return None


def execute_sweep(
    spec: SweepSpec,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    output: Path | None = None,
    progress: Progress | None = None,
) -> SweepResult:
    """Run a loaded sweep (see :func:`run_sweep`) in its claimed output directory.

    The directory is created, marked and locked for the whole sweep
    (:func:`stratopt.io.claim_directory`): a non-empty directory without a stratopt marker is
    refused unless the policy's ``force`` (``--force``), and a second sweep into it fails.
    """
    if workers is not None and workers < 1:
        raise StratoptError(f"workers must be >= 1, got {workers}")
    out = Path(output if output is not None else spec.output).absolute()
    with claim_directory(out, SWEEP_ENTRIES):
        return _execute_claimed(spec, out, scheduler, workers, progress)


def _execute_claimed(
    spec: SweepSpec,
    out: Path,
    scheduler: str | None,
    workers: int | None,
    progress: Progress | None,
) -> SweepResult:
    """The body of :func:`execute_sweep` once ``out`` is claimed."""
    recorder = _Recorder(spec, out, progress)
    if scheduler is None:
        remove_stale()  # the temporary folders of local sweeps that were killed
    tasks: list[CaseTask] = []
    for case in spec.cases:
        check_stop()
        directory = recorder.case_dir(case)
        row = _finished_row(directory, case)
        if row is not None:
            recorder.rows[case.case_id] = row
            recorder.skipped += 1
            continue
        previous = _previous_row(directory, case)
        if previous is not None:
            recorder.rows[case.case_id] = previous
        tasks.append(
            CaseTask(
                case=case,
                sweep_path=str(spec.path),
                base_path=str(recorder.base_path),
                base_positions=spec.base_positions,
                case_dir=str(directory),
            )
        )
    recorder.write_tables()
    broken: str | None = None
    t0 = time.perf_counter()
    if tasks and scheduler is not None:
        broken = _run_dask(tasks, recorder, scheduler)
        where = f"Dask scheduler {scheduler}"
    elif tasks:
        count = workers or spec.workers or os.cpu_count() or 1
        count = max(1, min(count, len(tasks)))
        with sweep_temp_root() as temp_root:
            broken = _run_pool(tasks, recorder, count, temp_root)
        where = f"{count} local worker process(es)"
    else:
        where = "nothing to run"
    wall = time.perf_counter() - t0
    rows = sort_rows(list(recorder.rows.values()), spec.columns)
    failed = sum(1 for r in rows if not r.converged)
    pending = len(spec.cases) - recorder.skipped - recorder.ran
    if broken is not None:
        status = STATUS_INTERRUPTED
    else:
        status = STATUS_OK if failed == 0 else STATUS_FAILED
    message = (
        f"sweep {spec.name}: {len(spec.cases)} cases, {recorder.ran} run ({where}, {wall:.1f} s), "
        f"{recorder.skipped} skipped (finished earlier), {failed} not converged"
    )
    if broken is not None:
        message += f"; interrupted: {broken}; {pending} case(s) left, re-run to complete"
    message += f"; table {out / TABLE_MARKDOWN}"
    return SweepResult(
        status=status,
        message=message,
        rows=rows,
        table_path=out / TABLE_MARKDOWN,
        skipped=recorder.skipped,
        ran=recorder.ran,
        failed=failed,
        output=out,
        pending=pending,
    )


def run_sweep(
    path: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
    output: Path | None = None,
) -> SweepResult:
    """Load a sweep file and run its cases (the ``stratopt sweep`` command).

    Parameters
    ----------
    path : Path
        The sweep YAML file (:mod:`stratopt.sweep.spec`).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); the cases run on its
        workers, which must import stratopt and read the base config and problem at the same
        paths. Without it the cases run on a local process pool.
    workers : int, optional
        Size of the local pool (default: the sweep file's ``workers``, else the CPU count; never
        more than the cases to run). Ignored with ``scheduler``.
    progress : callable, optional
        ``progress(done, total, row)`` after each case finished in this run.
    output : Path, optional
        Output directory instead of the sweep file's ``output``.

    Returns
    -------
    SweepResult
        Status, message, rows, table path and counts; every case that failed is a row.

    Raises
    ------
    ConfigError
        If the sweep file, its base config or a parameter path is invalid (file, line, field).
    StratoptError
        If the Dask scheduler cannot be reached.
    """
    return execute_sweep(
        load_sweep(path), scheduler=scheduler, workers=workers, output=output, progress=progress
    )
