"""The ``stratopt`` command line.

``stratopt solve CONFIG``     plan a run: writes results/<name>/plan.json, trajectory.csv, figures,
                              report.md, report.html (and animation.gif with a ``drawing:`` section)
``stratopt check PROBLEM``    print the model, its fields, brackets, ranks, Theorem 1 and Assumption 1
``stratopt simulate PLAN``    re-simulate a plan with an independent integrator, print the end-point error
``stratopt retime PLAN``      retime a plan under the problem's actuator limits (TOPPRA)
``stratopt animate PLAN``     GIF of a plan (the robot from above with a ``drawing:`` section)
``stratopt compare CONFIG``   a seeded batch of goals solved by every method side by side
``stratopt sweep SWEEP``      a parameter sweep on local processes or Dask

Every command takes ``--quiet`` (print nothing but errors) and ``--json`` (one JSON object on stdout:
``command``, ``status``, ``exit_code``, ``error``, ``outputs`` and the command's key numbers under
``summary``; human output is suppressed). Every error a user can cause is printed on one line on
stderr and ends with the exit code of the README (0-7, 130, 143). Progress bars (rich) are drawn on stderr
only when it is a terminal and neither ``--quiet`` nor ``--json`` is given.
"""

import contextlib
import dataclasses
import functools
import json
import math
import os
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console

from stratopt.budget import MAX_COMPARE_GOALS
from stratopt.errors import (
    EXIT_BAD_INPUT,
    EXIT_CHECK_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_NOT_CONTROLLABLE,
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    EXIT_REFINE_FAILED,
    EXIT_TERMINATED,
    EXIT_TIME_LIMIT,
    Interrupted,
    LimitError,
    StratoptError,
)

if TYPE_CHECKING:
    import numpy as np

# NumPy, SymPy, CasADi, SciPy and the stratopt layers are imported inside the commands that use
# them, so that --help, ``cache info`` and usage errors start without them.


class LimitsViolatedError(StratoptError):
    """A solve's timing violates the problem's actuator limits and the run does not accept it."""

    exit_code = EXIT_CHECK_FAILED


class ConstraintsViolatedError(StratoptError):
    """A solve's re-simulation violates the run's constraints (state or input bounds, path
    constraints) at some dense sample: never silent, exit code 5."""

    exit_code = EXIT_CHECK_FAILED


RESIMULATION_TOLERANCE = 1e-9
RETIME_PATH_TOLERANCE = 1e-6
"""Largest state difference at the segment ends between a retimed trajectory and the plan."""
STATUS_OF_CODE = {
    EXIT_OK: "ok",
    EXIT_INTERNAL: "internal_error",
    EXIT_BAD_INPUT: "bad_input",
    EXIT_NOT_CONTROLLABLE: "not_controllable",
    EXIT_NOT_CONVERGED: "not_converged",
    EXIT_CHECK_FAILED: "check_failed",
    EXIT_REFINE_FAILED: "refine_failed",
    EXIT_TIME_LIMIT: "time_limit",
    EXIT_INTERRUPTED: "interrupted",
    EXIT_TERMINATED: "terminated",
}
"""The ``status`` field of ``--json`` output for each exit code (README, exit codes)."""
BATCH_STEPS = ("goal", "case")
"""Progress steps printed as plain lines when bars are off (long batches stay visible in logs)."""

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Stratified motion planning with Lie brackets and P. Hall coordinates.",
    pretty_exceptions_enable=False,
)
console = Console(highlight=False, soft_wrap=True)
err_console = Console(stderr=True, highlight=False, soft_wrap=True)

QuietOption = Annotated[
    bool, typer.Option("--quiet", "-q", help="Print nothing but errors (no progress bars).")
]
NoCacheOption = Annotated[
    bool,
    typer.Option(
        "--no-cache",
        help="Build every symbolic artefact, read and write no disk cache "
        "(as STRATOPT_NO_CACHE=1).",
    ),
]
ForceOption = Annotated[
    bool,
    typer.Option(
        "--force",
        help="Write into a non-empty output directory that holds no stratopt results (no "
        ".stratopt-results marker; its other files are kept), or over a regular file stratopt did "
        "not write (never over an input of the run, a folder, a symlink or a device).",
    ),
]
MaxTimeOption = Annotated[
    float | None,
    typer.Option(
        "--max-time",
        metavar="SECONDS",
        help="Stop after this many seconds of wall time (exit code 7); runs that finished keep "
        "their outputs, the interrupted one writes nothing.",
        callback=lambda value: _max_time(value),
    ),
]
JsonOption = Annotated[
    bool,
    typer.Option(
        "--json",
        help="Print one JSON object on stdout (status, exit_code, error, outputs, summary) and "
        "nothing else.",
    ),
]


def _print_version(value: bool) -> None:
    """``--version``: print ``stratopt <version>`` and stop (eager: before any command)."""
    if value:
        from stratopt import __version__

        console.print(f"stratopt {__version__}", markup=False)
        raise typer.Exit(EXIT_OK)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            help="Print stratopt's version and exit.",
            callback=_print_version,
            is_eager=True,
        ),
    ] = False,
) -> None:
    """Stratified motion planning with Lie brackets and P. Hall coordinates."""


@dataclasses.dataclass
class Invocation:
    """What the running command reports in ``--json`` mode, and its output switches."""

    command: str
    json: bool = False
    quiet: bool = False
    outputs: list[str] = dataclasses.field(default_factory=list)
    summary: dict[str, Any] = dataclasses.field(default_factory=dict)
    emitted: bool = False
    reported: bool = False
    """The command's error line is on stderr."""

    def output(self, path: Path | str) -> None:
        """Record a file or directory the command wrote."""
        self.outputs.append(str(path))

    def progress(self):
        """The progress reporter of this command (bars on a terminal, lines for batches)."""
        from stratopt.report.progress_rich import RichProgress

        silent = self.quiet or self.json
        return RichProgress(
            err_console,
            enabled=err_console.is_terminal and not silent,
            line_steps=BATCH_STEPS,
            lines=not silent,
        )

    def say(self, *args: Any, **kwargs: Any) -> None:
        """Human output on stdout (nothing with --quiet or --json)."""
        if not (self.quiet or self.json):
            console.print(*args, **kwargs)

    def warn(self, message: str) -> None:
        """A warning on stderr (nothing with --quiet)."""
        if not self.quiet:
            err_console.print(f"warning: {message}", markup=False)


_current = Invocation("stratopt")


def current() -> Invocation:
    """The invocation of the running command."""
    return _current


@contextlib.contextmanager
def _stdout_to_stderr(active: bool) -> Iterator[None]:
    """In --json mode, send everything written to file descriptor 1 (C libraries such as IPOPT
    included) to stderr, so that stdout holds the JSON object only."""
    if not active:
        yield
        return
    try:
        fd = sys.stdout.fileno()
        err = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # an in-process runner without real fds
        with contextlib.redirect_stdout(sys.stderr):
            yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    os.dup2(err, fd)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Python warnings raised while a command runs (stratopt's own, a library's) print as one
    line ``warning: <message> (<Category>)`` on stderr, without the source file and line of
    the code that raised them (a site-packages path tells a user nothing)."""

    def show(message, category, _filename, _lineno, _file=None, _line=None) -> None:
        text = str(message).strip().splitlines()[0] if str(message).strip() else ""
        err_console.print(f"warning: {text} ({category.__name__})", markup=False, soft_wrap=True)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


@contextlib.contextmanager
def _no_cache(active: bool) -> Iterator[None]:
    """With --no-cache: ``STRATOPT_NO_CACHE=1`` while the command runs (the processes it starts
    inherit it), the previous value restored afterwards."""
    if not active:
        yield
        return
    from stratopt.cache import NO_CACHE_ENV

    saved = os.environ.get(NO_CACHE_ENV)
    os.environ[NO_CACHE_ENV] = "1"
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop(NO_CACHE_ENV, None)
        else:
            os.environ[NO_CACHE_ENV] = saved


@contextlib.contextmanager
def _output_policy(command: str, force: bool) -> Iterator[None]:
    """The output policy of the command (``--force``; the marker records the command)."""
    from stratopt.io import output_policy

    with output_policy(force=force, command=f"stratopt {command}"):
        yield


SHOWN_PATH_LENGTH = 200
"""Longest path shown in a file system error (an over-long path is cut)."""
STOPPED_NOTE = "outputs of finished runs are kept; the interrupted one wrote nothing"


def _stopped_note() -> str:
    """What a stopped command leaves behind: the directories it had committed are complete (a
    plan-first solve stopped while drawing keeps its plan files), nothing else was written."""
    from stratopt.io import current_policy

    committed = list(dict.fromkeys(current_policy().committed))
    if not committed:
        return STOPPED_NOTE
    shown = ", ".join(committed[:3]) + (
        f" and {len(committed) - 3} more" if len(committed) > 3 else ""
    )
    return (
        f"directories committed before the stop are complete and kept ({shown}; a solve commits "
        "its plan files before its figures); nothing is half-written"
    )


IMPORT_POLL_INTERVAL = 0.05
"""Seconds between polls while a requested stop waits for stratopt's code (an import, a library
call in progress; :func:`_stop_signals`)."""


def _inside_import(frame) -> bool:
    """True if ``frame`` or a caller runs in the import machinery.

    An exception raised by a signal handler while an extension module initialises (NumPy,
    CasADi) leaves that module half-built: Python reports "ImportError: initialization failed"
    and may abort at exit. A stop that arrives there is held back until the import is done."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


COOPERATIVE_SIGINT_COMMANDS = frozenset({"sweep"})
"""Commands whose SIGINT is a cooperative stop like SIGTERM (:func:`_stop_signals`): a sweep
starts a fork server and workers and imports the pipeline on demand, and a KeyboardInterrupt
raised inside an import or the pool's machinery left a half-imported NumPy ("cannot load module
more than once per process", exit 1) or the pool's tracebacks."""
SIGINT_MESSAGE = "interrupted (SIGINT)"


@contextlib.contextmanager
def _stop_signals(max_time: float | None, *, sigint: bool = False) -> Iterator[None]:
    """While a command runs: SIGTERM stops it like SIGINT (:class:`~stratopt.errors.Interrupted`
    with exit code 143), and ``--max-time`` stops it after ``max_time`` seconds with exit code 7.

    Both are cooperative (:mod:`stratopt.stopping`): the deadline is set for the check points
    of stratopt's loops and for IPOPT's own ``max_wall_time``; a signal (SIGTERM, or the SIGALRM
    set at the deadline as a backstop for code without check points) only *requests* the stop,
    and its handler raises it only where it interrupted stratopt's own code, outside an import.
    Elsewhere (CasADi, SciPy, an import) it polls again every :data:`IMPORT_POLL_INTERVAL`
    seconds with the real-time timer until a check point or stratopt's code takes the stop. The
    first stop restores the default action of SIGTERM, so that a second SIGTERM ends the process
    at once, and cancels the alarm; the previous handlers are restored afterwards. Signals are
    only handled in the main thread (elsewhere this sets the deadline only).

    With ``sigint`` (:data:`COOPERATIVE_SIGINT_COMMANDS`), SIGINT is such a stop too (exit code
    130); once a stop is taken, a second SIGINT raises ``KeyboardInterrupt`` as usual."""
    import signal
    import threading

    from stratopt import startup_signals, stopping

    stopping.reset()
    stopping.set_deadline(max_time)
    if threading.current_thread() is not threading.main_thread():
        try:
            yield
        finally:
            stopping.reset()
        return

    def disarm() -> None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process
        if sigint:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.setitimer(signal.ITIMER_REAL, 0)

    def on_stop(frame) -> None:
        if not stopping.stop_requested():  # taken by a check point already
            disarm()
            return
        if _inside_import(frame) or not stopping.in_own_code(frame):
            signal.setitimer(signal.ITIMER_REAL, IMPORT_POLL_INTERVAL)
            return
        disarm()
        stopping.check_stop()

    def on_term(signum, frame) -> None:
        stopping.request_stop(Interrupted("terminated (SIGTERM)", EXIT_TERMINATED))
        on_stop(frame)

    def on_int(signum, frame) -> None:
        stopping.request_stop(Interrupted(SIGINT_MESSAGE, EXIT_INTERRUPTED))
        on_stop(frame)

    def on_alarm(signum, frame) -> None:
        if max_time is not None:
            stopping.request_stop(stopping.time_limit_stop(max_time))
        on_stop(frame)

    # the command's handlers replace the start-up ones (stratopt.startup_signals) directly, and
    # restore, at the end, what those replaced; then a SIGINT the command does not handle gets
    # its previous disposition back
    old_term = startup_signals.original(signal.SIGTERM)
    signal.signal(signal.SIGTERM, on_term)
    old_alarm = signal.signal(signal.SIGALRM, on_alarm)
    old_int = startup_signals.original(signal.SIGINT) if sigint else None
    if sigint:
        signal.signal(signal.SIGINT, on_int)
    startup_signals.release()
    if max_time is not None:
        signal.setitimer(signal.ITIMER_REAL, max_time)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
        signal.signal(signal.SIGALRM, old_alarm)
        signal.signal(signal.SIGTERM, old_term)
        stopping.reset()


def _emit(inv: Invocation, code: int, error: str | None) -> None:
    """Write the --json object on stdout."""
    from stratopt.io import finite_or_none

    data = {
        "command": inv.command,
        "status": STATUS_OF_CODE.get(code, "error"),
        "exit_code": code,
        "error": error,
        "outputs": inv.outputs,
        "summary": finite_or_none(inv.summary),
    }
    sys.stdout.write(json.dumps(data, sort_keys=True, default=str) + "\n")
    sys.stdout.flush()
    inv.emitted = True


def _guard(fn):
    """Run a command body: every exception becomes one line on stderr and an exit code; in --json
    mode the outcome is one JSON object on stdout."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        global _current
        inv = Invocation(
            fn.__name__.rstrip("_"),
            json=bool(kwargs.get("json_output", False)),
            quiet=bool(kwargs.get("quiet", False)),
        )
        _current = inv
        code, error = EXIT_OK, None
        with (
            _stdout_to_stderr(inv.json),
            _no_cache(bool(kwargs.get("no_cache", False))),
            _output_policy(inv.command, bool(kwargs.get("force", False))),
            _one_line_warnings(),
        ):
            try:
                with _stop_signals(
                    kwargs.get("max_time"), sigint=inv.command in COOPERATIVE_SIGINT_COMMANDS
                ):
                    fn(*args, **kwargs)
            except typer.Exit as exc:
                code = exc.exit_code
            except StratoptError as exc:
                code, error = exc.exit_code, str(exc)
            except _config_error_type() as exc:
                code, error = EXIT_BAD_INPUT, str(exc)
            except Interrupted as exc:
                code, error = exc.exit_code, f"{exc}; {_stopped_note()}"
            except KeyboardInterrupt:
                code, error = EXIT_INTERRUPTED, f"{SIGINT_MESSAGE}; {_stopped_note()}"
            except OSError as exc:  # the file system refused (full, read-only, name too long)
                name = str(exc.filename or "")
                where = (
                    f": {name[:SHOWN_PATH_LENGTH]}{'...' if len(name) > SHOWN_PATH_LENGTH else ''}"
                )
                code, error = (
                    EXIT_BAD_INPUT,
                    f"file system error: {exc.strerror or exc}{where if name else ''}",
                )
            except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback
                code, error = EXIT_INTERNAL, f"internal error: {type(exc).__name__}: {exc}"
        if error is not None:
            err_console.print(f"error: {error}", markup=False, soft_wrap=True)
            inv.reported = True
        if inv.json:
            _emit(inv, code, error)
        if code != EXIT_OK:
            raise typer.Exit(code)

    return wrapper


def _finite(value: float | None) -> float | None:
    """Option callback: NaN and infinities are usage errors (exit 2)."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"must be a finite number, got {value}")
    return value


def _finite_nonnegative(value: float | None) -> float | None:
    """Option callback: a finite number >= 0."""
    if _finite(value) is not None and value < 0:
        raise typer.BadParameter(f"must be >= 0, got {value}")
    return value


def _finite_positive(value: float | None) -> float | None:
    """Option callback: a finite number > 0."""
    if _finite(value) is not None and value <= 0:
        raise typer.BadParameter(f"must be > 0, got {value}")
    return value


MAX_DURATION_OPTION = 1e7
"""Largest ``retime --duration`` in seconds (116 days; 1e300 printed a nan difference)."""


MAX_TIME_OPTION = 1e7
"""Largest ``--max-time`` in seconds (116 days; 1e300 overflowed the interval timer: exit 1)."""


def _max_time(value: float | None) -> float | None:
    """Option callback: a time limit in ``(0, MAX_TIME_OPTION]`` seconds."""
    if _finite_positive(value) is not None and value > MAX_TIME_OPTION:
        raise typer.BadParameter(f"must be at most {MAX_TIME_OPTION:g} s, got {value:g}")
    return value


def _duration(value: float | None) -> float | None:
    """Option callback: a duration in ``(0, MAX_DURATION_OPTION]`` seconds."""
    if _finite_positive(value) is not None and value > MAX_DURATION_OPTION:
        raise typer.BadParameter(f"must be at most {MAX_DURATION_OPTION:g} s, got {value:g}")
    return value


def _output_path(text: str) -> Path:
    """Option parser of every output path (``-o``, ``--summary``): an empty or blank name is a
    usage error (exit 2) instead of the current directory that ``Path("")`` means (``-o ''``
    wrote into the folder the command ran in; ``-o .`` still names it on purpose)."""
    if not text.strip():
        raise typer.BadParameter(
            "an empty path names no file or folder (pass . to mean the current folder)"
        )
    return Path(text)


def _check_outputs(*groups: list[Path]) -> None:
    """Check every output directory before any work starts
    (:func:`stratopt.inputs.check_writable_location`: writable, not full, path not too long)."""
    from stratopt.inputs import check_writable_location

    for group in groups:
        for path in group:
            check_writable_location(path)


def _config_error_type():
    from stratopt.config import ConfigError

    return ConfigError


def _parse_point(text: str | None, names: tuple[str, ...]) -> "np.ndarray":
    import numpy as np

    from stratopt.expr import ExpressionError, parse_constant

    x = np.zeros(len(names))
    if not text:
        return x
    for item in text.split(","):
        if "=" not in item:
            raise StratoptError(f"--at: expected name=value pairs, got {item!r}")
        key, value = (s.strip() for s in item.split("=", 1))
        if key not in names:
            raise StratoptError(f"--at: unknown state {key!r}; states are {', '.join(names)}")
        try:
            x[names.index(key)] = parse_constant(value)
        except ExpressionError as exc:
            raise StratoptError(f"--at: {key}={value}: {exc}") from exc
    return x


def _described_errors(plan) -> list[float]:
    return [e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"]


@app.command(
    epilog="Example: stratopt solve configs/unicycle.yaml -o /tmp/unicycle --json\n\n"
    "Example: stratopt solve configs/hexapod_*.yaml --summary results/hexapod_summary.md"
)
@_guard
def solve(
    configs: Annotated[
        list[Path],
        typer.Argument(
            help="Run config YAML file(s), or bundled run names (hexapod_constant; see configs/)."
        ),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Output directory (default results/<name>; one config).",
            parser=_output_path,
            metavar="<path>",
        ),
    ] = None,
    summary: Annotated[
        Path | None,
        typer.Option(
            "--summary",
            help="Also write a markdown table of all runs to this file.",
            parser=_output_path,
            metavar="<path>",
        ),
    ] = None,
    allow_violations: Annotated[
        bool,
        typer.Option(
            "--allow-violations",
            help="Accept a timing that violates the problem's actuator limits (as "
            "timing.allow_violations: true): the violation is still printed, the exit code is 0 "
            "instead of 5.",
        ),
    ] = False,
    outputs: Annotated[
        str,
        typer.Option(
            "--outputs",
            help="What to write: plan (plan.json, trajectory.csv and the timing files), report "
            "(those, the figures and the report) or all (those and animation.gif). The plan "
            "files are written first in every case.",
        ),
    ] = "all",
    rate: Annotated[
        float | None,
        typer.Option(
            "--rate",
            help="Also write sampled_trajectory.csv: the executed motion (the timed motion when "
            "the run times one) sampled every 1/HZ s (strictly increasing times, the last one "
            "its end; states, inputs and their derivatives), with the plan files.",
            metavar="HZ",
            callback=_finite_positive,
        ),
    ] = None,
    export: Annotated[
        list[str] | None,
        typer.Option(
            "--export",
            help="With --rate, also write the samples as npz (sampled_trajectory.npz), json "
            "(sampled_trajectory.json), ros (joint_trajectory.yaml: a ROS 2 JointTrajectory, with "
            "each leg's angle and lift for a problem whose drawing: has leg groups) or ros-json "
            "(joint_trajectory.json); repeat for several.",
            metavar="FORMAT",
        ),
    ] = None,
    force: ForceOption = False,
    max_time: MaxTimeOption = None,
    no_cache: NoCacheOption = False,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Plan runs and write their plans, figures and reports.

    Each run writes plan.json, trajectory.csv, path.png (gait.png for stratified problems),
    report.md and report.html, and animation.gif when its problem has a drawing: section;
    plan.json and trajectory.csv are committed first, as soon as they are known (--outputs plan
    writes only them). A run whose timing violates the problem's limits (timing: mode prescribed with acceleration
    limits always does) is printed as a warning and ends in exit code 5, unless the config sets
    timing.allow_violations: true or --allow-violations is given.
    """
    from stratopt.config import load_run
    from stratopt.config.kind import is_relocation_run
    from stratopt.examples import resolve
    from stratopt.io import (
        check_file_claim,
        check_output_claim,
        protect_inputs,
        write_guarded_text,
    )
    from stratopt.pipeline import OUTPUT_LEVELS, solve_run, write_outputs
    from stratopt.report.progress import step_done, step_started
    from stratopt.report.summary import summary_table

    inv = current()
    configs = [resolve(c, "configs") for c in configs]
    if output is not None and len(configs) > 1:
        raise StratoptError("--output takes one config; without it each run writes results/<name>")
    if outputs not in OUTPUT_LEVELS:
        raise StratoptError(f"--outputs {outputs!r}: expected one of {', '.join(OUTPUT_LEVELS)}")
    exports = list(export or ())
    from stratopt.pipeline import check_exports

    check_exports(exports, rate, "--export", "--rate HZ")
    relocation = [c for c in configs if is_relocation_run(c)]
    if relocation and rate is not None:
        raise StratoptError(
            f"--rate applies to stratified runs; the finger-relocation run(s) "
            f"{', '.join(map(str, relocation))} write their own trajectories"
        )
    runs = [load_run(c) for c in configs if c not in relocation]  # validated before any run
    protect_inputs(*configs, *(r.problem_path for r in runs))
    names = _solve_output_names(outputs)
    for run in runs:  # refused before any run, not after the solve
        check_output_claim(_solve_directory(run, output), names=names)
    if output is not None:
        check_output_claim(output, names=names)
    if summary is not None:  # never an input, a device or a file stratopt did not write
        check_file_claim(summary)
    _check_outputs(
        [_solve_directory(run, output) for run in runs],
        [Path(output)] if output is not None else [],
        [summary.parent] if summary is not None else [],
    )
    failed = False
    relocation_refine_failed = False
    relocation_not_controllable = False
    records: list[dict[str, Any]] = []
    for cfg in relocation:
        from stratopt.relocation import run_relocation

        with inv.progress() as progress:
            rel = run_relocation(cfg, Path(output) if output else None, progress, outputs)
        failed |= not rel.success
        relocation_refine_failed |= rel.refine_failed
        relocation_not_controllable |= rel.result.status == "not_controllable"
        inv.output(rel.output)
        records.append(
            {
                "config": str(cfg),
                "output": str(rel.output),
                "status": rel.result.status,
                "success": bool(rel.success),
                "refine_failed": bool(rel.refine_failed),
                "message": rel.result.message,
                "check": rel.check.message,
            }
        )
        inv.say(
            f"{rel.result.status}: {rel.result.message}; {rel.check.message}; wrote {rel.output}",
            markup=False,
        )
    outcomes = []
    violating: list[str] = []
    constrained: list[str] = []  # runs whose re-simulation violates their constraints
    with inv.progress() as progress:
        for run in runs:
            out_dir = _solve_directory(run, output)
            outcome = solve_run(run, out_dir, progress=progress)
            outcome.allow_violations |= allow_violations
            step_started(progress, "writing outputs")
            write_outputs(outcome, out_dir, outputs, rate=rate, exports=exports)
            step_done(progress, "writing outputs")
            outcomes.append(outcome)
            inv.output(out_dir)
            records.append(_solve_record(run, outcome, out_dir))
            verdict = outcome.limits_verdict()
            with progress.paused():
                if not (inv.quiet or inv.json):
                    _print_outcome(outcome, out_dir)
                if verdict.verdict == "violated":
                    inv.warn(verdict.message)
                if verdict.fails:
                    violating.append(outcome.plan.name)
                if outcome.constraints is not None and outcome.constraints.violated:
                    inv.warn(f"{outcome.plan.name}: {outcome.constraints.message()}")
                    constrained.append(outcome.plan.name)
    if summary is not None and outcomes:
        write_guarded_text(summary, summary_table(outcomes))
        inv.output(summary)
        inv.say(f"wrote {summary}", markup=False)
    inv.summary["runs"] = records
    if relocation_not_controllable:  # a relocation whose palm system fails the LARC
        raise typer.Exit(EXIT_NOT_CONTROLLABLE)
    if failed or any(o.plan.status not in ("converged", "refine_failed") for o in outcomes):
        raise typer.Exit(EXIT_NOT_CONVERGED)
    if relocation_refine_failed or any(o.plan.status == "refine_failed" for o in outcomes):
        raise typer.Exit(EXIT_REFINE_FAILED)
    if constrained:
        raise ConstraintsViolatedError(
            f"{len(constrained)} run(s) violate their constraints on the dense re-simulation "
            f"({', '.join(constrained)}); the plans are written, the violations are in plan.json "
            f"(info.constraints) and in --json under summary.runs[].constraints"
        )
    if violating:
        raise LimitsViolatedError(
            f"{len(violating)} run(s) violate their actuator limits ({', '.join(violating)}); "
            f"the plans are written; set timing.allow_violations: true in the config or pass "
            f"--allow-violations to accept the timing, or use timing.mode time_optimal or "
            f"duration to meet the limits"
        )


SOLVE_PLAN_NAMES = (
    "plan.json",
    "trajectory.csv",
    "sampled_trajectory.csv",
    "sampled_trajectory.npz",
    "sampled_trajectory.json",
    "joint_trajectory.yaml",
    "joint_trajectory.json",
    "timed_trajectory.csv",
    "timing.json",
)
"""Files a solve may write with --outputs plan (checked before the run: a same-named file that
stratopt did not write is refused without --force)."""
SOLVE_REPORT_NAMES = ("path.png", "gait.png", "timing.png", "report.md", "report.html")
"""Files a solve may add with --outputs report."""
SOLVE_ALL_NAMES = ("animation.gif",)
"""Files a solve may add with --outputs all."""


def _solve_output_names(outputs: str) -> tuple[str, ...]:
    """The files a solve may write at the ``--outputs`` level (a superset: checked up front)."""
    from stratopt.pipeline import OUTPUT_ALL, OUTPUT_PLAN

    names = SOLVE_PLAN_NAMES
    if outputs != OUTPUT_PLAN:
        names += SOLVE_REPORT_NAMES
    if outputs == OUTPUT_ALL:
        names += SOLVE_ALL_NAMES
    return names


def _solve_directory(run, output: Path | None) -> Path:
    """Output directory of a solved run: ``-o``, else the config's ``output.directory``, else
    results/<name>."""
    return Path(output) if output else Path(run.output.directory or Path("results") / run.name)


def _solve_record(run, outcome, out_dir: Path) -> dict[str, Any]:
    """Key numbers of one solved run for --json."""
    import numpy as np

    plan = outcome.plan
    described = _described_errors(plan)
    record: dict[str, Any] = {
        "config": str(run.path),
        "name": plan.name,
        "output": str(out_dir),
        "status": plan.status,
        "message": plan.message,
        "described_points": len(described),
        "inserted_points": sum(1 for w in plan.waypoints if w.kind != "described"),
        "max_error": max(described, default=0.0),
        "mean_error": float(np.mean(described)) if described else 0.0,
        "segments": len(plan.segments),
        "switches": plan.info.get("switches", 0),
        "duration": outcome.duration,
        "planned_duration": plan.duration,
        "resimulation_gap": plan.info.get("resimulation_gap"),
        "timings": dict(outcome.timings),
        "warnings": list(outcome.warnings),
        "limits": outcome.limits_verdict().to_dict(),
    }
    if outcome.constraints is not None:
        record["constraints"] = outcome.constraints.to_dict()
    if outcome.retiming is not None:
        record["retiming"] = {
            "mode": outcome.retiming.mode,
            "status": outcome.retiming.status,
            "total_duration": outcome.retiming.total_duration,
            "minimum_duration": outcome.retiming.minimum_duration,
        }
    return record


def _print_outcome(outcome, out_dir: Path) -> None:
    from rich.table import Table

    plan = outcome.plan
    for w in outcome.warnings:
        current().warn(w)
    table = Table(title=f"{plan.name}: {plan.status}")
    for col in ("#", "kind", "error", "LS iterations"):
        table.add_column(col)
    for k, (w, e, it) in enumerate(
        zip(plan.waypoints, plan.errors, plan.info["iterations"], strict=True)
    ):
        if w.kind == "described" or len(plan.waypoints) <= 40:
            table.add_row(str(k + 1), w.kind, f"{e:.3e}", str(it))
    console.print(table)
    console.print(plan.message, markup=False)
    console.print(
        f"{len(plan.segments)} segments, duration {outcome.duration:.6g} s"
        + (
            f" (retimed; planned {plan.duration:.6g} s)"
            if outcome.duration != plan.duration
            else ""
        )
        + f", re-simulation gap {plan.info['resimulation_gap']:.2e}; wrote {out_dir}",
        markup=False,
    )


@app.command(
    epilog="Example: stratopt check problems/hexapod.yaml\n\n"
    "Example: stratopt check problems/unicycle.yaml -k 2 --at th=0.3 --json"
)
@_guard
def check(
    problem: Annotated[
        Path,
        typer.Argument(help="Problem YAML, or a bundled problem name (hexapod; see problems/)."),
    ],
    order: Annotated[int, typer.Option("--order", "-k", help="Largest bracket order.")] = 3,
    at: Annotated[
        str | None, typer.Option("--at", help="Point, e.g. 'th=0.3,x=1' (other states 0).")
    ] = None,
    no_cache: NoCacheOption = False,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Print the model, brackets, ranks, Theorem 1 and Assumption 1.

    For a finger-relocation problem (a manipulation: section): its states, inputs, fingers,
    surfaces, generated strata and limits. Writes no files but the disk cache of the model's symbolic work.
    The exit code is 3 when the system is not controllable.
    """
    from stratopt.cache import persist_model
    from stratopt.config import load_problem
    from stratopt.config.schema import MAX_ORDER, MIN_ORDER
    from stratopt.examples import resolve
    from stratopt.report.progress import STEP_SETUP, step_done, step_started
    from stratopt.systems.analysis import describe_bottom, describe_strata
    from stratopt.systems.strata import cached_system_from_spec

    inv = current()
    problem = resolve(problem, "problems")
    if not MIN_ORDER <= order <= MAX_ORDER:
        raise LimitError(
            f"--order must be in {MIN_ORDER}..{MAX_ORDER} (as planner.order), got {order}: the "
            f"P. Hall basis grows exponentially with the order"
        )
    from stratopt.config.kind import is_manipulation_problem, run_config_problem

    named = run_config_problem(problem)
    if named is not None:
        shown = named[:SHOWN_PATH_LENGTH]
        raise StratoptError(
            f"{problem} is a run config (problem: {shown}); stratopt check takes a problem file: "
            f"stratopt check {Path(problem).parent / shown}"
        )
    if is_manipulation_problem(problem):
        if at is not None:
            raise StratoptError(
                f"--at applies to stratified problems; {problem} is a finger-relocation problem "
                f"(manipulation: section)"
            )
        _check_relocation(problem)
        return
    spec = load_problem(problem)
    if spec.limits:
        from stratopt.timing.limits import Limits

        limits = Limits.from_mapping(spec.limits, source=f"{problem}: limits")
        limits.check_names(spec.input_names, spec.state_names)
    system = None
    try:
        with inv.progress() as progress:
            step_started(progress, STEP_SETUP)
            system, warnings = cached_system_from_spec(spec)
            x0 = _parse_point(at, system.state_names)
            bottom = system.bottom_stratum(x0)
            strata_text = describe_strata(system)
            bottom_text = describe_bottom(system, bottom, order)
            step_done(progress, STEP_SETUP)
        _print_check(problem, system, warnings, x0, bottom, order, strata_text, bottom_text)
    finally:
        if system is not None:
            # what was built (brackets, zero tests, closures, compiled functions) is kept, also
            # when the system is not controllable
            persist_model(system)


def _check_relocation(problem: Path) -> None:
    """``stratopt check`` of a finger-relocation problem: load it with the manipulation loader
    (:func:`stratopt.config.relocation.load_manipulation_problem`, errors exit 2) and print (and
    record for --json) its states, inputs, fingers, surfaces (model B: the object's faces), the
    generated strata (every finger free or on one surface, at least ``min_contacts`` down) and
    the limits (model A: the ``limits:`` entries, each ``g(x) >= 0``; model B: finger gap and
    reach)."""
    from stratopt.config.relocation import load_manipulation_problem
    from stratopt.manipulation.regrasp import RegraspModel

    inv = current()
    model = load_manipulation_problem(problem)
    strata = list(model.generated_strata)
    if isinstance(model, RegraspModel):
        geometry = model.geometry
        limits = {
            "no_collision": f"min_(i<j) |p_i - p_j| - {geometry.finger_gap:g}",
            **{f"reach_{f}": f"{geometry.reach:g} - |p_{f}|" for f in model.finger_names},
        }
    else:
        limits = {lim.name: str(lim.expr) for lim in model.limits}
    surfaces = {s: model.surface_label(s) for s in model.surface_names}
    inv.summary.update(
        {
            "problem": str(problem),
            "name": model.name,
            "kind": model.kind,
            "states": list(model.state_names),
            "inputs": list(model.input_names),
            "fingers": list(model.finger_names),
            "surfaces": surfaces,
            "strata": strata,
            "limits": limits,
        }
    )
    out = inv.say
    out(f"[bold]{model.name}[/bold]  ({problem}): finger relocation, model kind {model.kind}")
    out(f"states: {', '.join(model.state_names)}   inputs: {', '.join(model.input_names)}")
    out(f"fingers: {', '.join(model.finger_names)}", markup=False)
    out(
        "surfaces: " + ", ".join(f"{s} ({label})" for s, label in surfaces.items()),
        markup=False,
    )
    out(f"generated strata ({len(strata)}): {', '.join(strata)}", markup=False)
    out("limits (each >= 0):" if limits else "limits: none", markup=False)
    for name, text in limits.items():
        out(f"  {name}: {text}", markup=False)


def _print_check(problem, system, warnings, x0, bottom, order, strata_text, bottom_text) -> None:
    """Print (and record for --json) what ``stratopt check`` found; raise the exit code 3 when
    the system is not controllable. The symbolic parts come from ``strata_text`` and
    ``bottom_text`` (:func:`stratopt.systems.analysis.describe_strata`, ``describe_bottom``)."""
    from stratopt.systems.analysis import assumption1, theorem1
    from stratopt.systems.driftless import numerical_rank

    inv = current()
    for w in warnings:
        inv.warn(w)
    bsys, gens = system.bottom_system(bottom)
    out = inv.say
    summary = inv.summary
    summary.update(
        {
            "problem": str(problem),
            "name": system.name,
            "states": list(system.state_names),
            "inputs": list(system.input_names),
            "order": order,
            "x0": x0.tolist(),
            "bottom_stratum": bottom,
        }
    )
    out(f"[bold]{system.name}[/bold]  ({problem})")
    out(f"states: {', '.join(system.state_names)}   inputs: {', '.join(system.input_names)}")
    if system.parameters:
        out("parameters: " + ", ".join(f"{k} = {v:g}" for k, v in system.parameters.items()))
    out("")
    for name, st in system.strata.items():
        contacts = ", ".join(sorted(st.contacts)) or "none"
        out(f"[bold]stratum {name}[/bold] (contacts: {contacts})")
        offs = {mo.input_index: mo for mo in system.moving_off(name)}
        for j, text in strata_text[name].items():
            kind = f"moving-off ({offs[j].contact})" if j in offs else "moving-on"
            out(f"  {system.inputs[j]}: {text}   [{kind}]", markup=False)
    out("")
    out(f"[bold]bottom stratum at x0[/bold]: {bottom}   x0 = {x0.tolist()}")
    out("bottom stratified system (generators and the strata realising them):")
    summary["generators"] = {}
    for i, (g, text) in enumerate(zip(gens, bottom_text.generators, strict=True)):
        where = ", ".join(f"{r.stratum}:{system.inputs[r.input_index]}" for r in g.realisations)
        summary["generators"][str(i + 1)] = text
        out(f"  {i + 1} = {text}   on {where}", markup=False)
    out("")
    out(f"[bold]P. Hall brackets up to order {order}[/bold] (\\[f,g] = Dg f - Df g):")
    basis = bsys.hall_basis(order)
    summary["brackets"] = {}
    for name, text in bottom_text.brackets:
        summary["brackets"][name] = text
        out(f"  {name} = {text}", markup=False)
    zero = list(bottom_text.zero)
    if zero:
        out(f"  identically zero: {', '.join(zero)}", markup=False)
    summary["zero_brackets"] = zero
    space = system.tangent_space(bottom, x0)
    larc = bsys.larc(x0, order, space)
    summary.update(
        {"ranks": list(larc.ranks), "required_rank": larc.required, "spans": larc.controllable}
    )
    out(
        f"rank of the bracket distribution on {bottom} by order: {larc.ranks} "
        f"(required {larc.required})"
    )
    if larc.controllable:
        chosen = bsys.choose_elements(x0, order, space)
        summary["extended_system"] = [basis[i].name for i in chosen]
        summary["spanning_order"] = larc.spanning_order
        out(
            f"extended system (LS): {', '.join(basis[i].name for i in chosen)}  "
            f"(spans at order {larc.spanning_order})",
            markup=False,
        )
        values = bsys.evaluate_fields(x0, order, chosen)
        gens_idx = [i for i in chosen if basis[i].degree == 1]
        rank_gens = numerical_rank(values[:, : len(gens_idx)])
        out(f"  the generators span {rank_gens} of {larc.required} directions at x0", markup=False)
        for pos, i in enumerate(chosen[len(gens_idx) :], start=len(gens_idx)):
            r_before = numerical_rank(values[:, :pos])
            out(
                f"  added {basis[i].name}: rank {r_before} -> {r_before + 1} "
                f"(the first P. Hall bracket, in basis order, outside the span so far)",
                markup=False,
            )
    else:
        summary["missing"] = list(larc.missing)
        out(f"NOT spanning up to order {order}; missing: {'; '.join(larc.missing)}", markup=False)
    step = bottom_text.nilpotent_step
    summary["nilpotent_step"] = step
    out(
        "nilpotent of step " + str(step)
        if step
        else f"not nilpotent up to order {order} (LS iterates)"
    )
    if system.contacts:
        out("")
        rep = theorem1(system, x0, max(order, 2))
        chain = " ⊂ ".join(c.stratum for c in rep.chain)
        out(f"[bold]Theorem 1[/bold] along {chain}:")
        for c in rep.chain:
            out(f"  closure({c.stratum}) rank {c.own_rank}; cumulative rank {c.cumulative_rank}")
        verdict = "holds" if rep.controllable else f"fails (rank deficit {rep.deficit})"
        out(f"  sum = {rep.chain[-1].cumulative_rank} of {rep.required}: Theorem 1 {verdict}")
        if rep.missing:
            out(f"  missing directions: {'; '.join(rep.missing)}", markup=False)
        viol = assumption1(system, bottom)
        if viol:
            out("[bold]Assumption 1[/bold] fails for:")
            for v in viol:
                out(f"  [{v.moving_off}, {v.other}] = {list(v.bracket)}", markup=False)
        else:
            out("[bold]Assumption 1[/bold] holds: every moving-off field commutes with the others")
        summary["theorem1"] = {
            "chain": [c.stratum for c in rep.chain],
            "cumulative_ranks": [c.cumulative_rank for c in rep.chain],
            "required": rep.required,
            "holds": bool(rep.controllable),
            "deficit": rep.deficit,
            "missing": list(rep.missing),
        }
        summary["assumption1"] = {
            "holds": not viol,
            "violations": [f"[{v.moving_off}, {v.other}]" for v in viol],
        }
        summary["controllable"] = bool(rep.controllable)
        if not rep.controllable:
            raise typer.Exit(EXIT_NOT_CONTROLLABLE)
    else:
        summary["controllable"] = bool(larc.controllable)
        if not larc.controllable:
            raise typer.Exit(EXIT_NOT_CONTROLLABLE)


@dataclasses.dataclass
class _PlanModel:
    """Which model a plan is re-simulated with, and how it compares with the problem file.

    ``source`` is ``recorded`` (the plan's own ``model``), ``--problem`` (the file given, with the
    plan's recorded parameter overrides) or ``problem file`` (a schema 1 plan, or one of a problem
    the record does not cover: the file the plan names). ``file_hash`` is the model hash of the
    problem file as the run would load it (None when there is no file to compare or no record);
    ``changed`` is True when it differs from the plan's ``model_hash``.
    """

    source: str
    problem_path: Path | None
    plan_hash: str | None
    file_hash: str | None = None
    changed: bool = False
    notes: list[str] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "problem": None if self.problem_path is None else str(self.problem_path),
            "model_hash": self.plan_hash,
            "problem_file_hash": self.file_hash,
            "problem_changed": self.changed,
        }

    def compare_with_file(self, file_hash: str, note: str) -> None:
        """Record the problem file's model hash; ``note`` is kept when it differs from the
        plan's (the file changed since the plan was written)."""
        self.file_hash = file_hash
        self.changed = file_hash != self.plan_hash
        if self.changed:
            self.notes.append(note)

    @property
    def where(self) -> str:
        """How reports name the model (the file, or the plan's recorded model)."""
        if self.source == "recorded":
            return "the plan's recorded model"
        return str(self.problem_path)


def _file_model(path: Path, overrides: dict[str, float]):
    """The problem file ``path`` as the run loaded it (its recorded parameter overrides applied)."""
    from stratopt.config import load_problem

    spec = load_problem(path)
    unknown = sorted(set(overrides) - set(spec.parameters))
    if unknown:
        raise StratoptError(
            f"{path}: the plan overrides parameter(s) {', '.join(unknown)}, which the problem "
            f"does not declare"
        )
    return spec.with_parameters(overrides) if overrides else spec


def _plan_path(plan_file: Path) -> Path:
    """``plan_file``, or where it is a folder holding a ``plan.json``, that file (a run folder
    written by ``solve`` given as it is; a folder without one is refused by the plan reader)."""
    from stratopt.plan import PLAN_FILE

    inside = plan_file / PLAN_FILE
    if plan_file.is_dir() and inside.is_file():
        return inside
    return plan_file


def _load_plan_and_system(plan_file: Path, problem: Path | None):
    """The plan, the problem file used (None: the recorded model), the problem spec (None for
    manipulation problems), the system and the :class:`_PlanModel` saying which model it is.

    A plan of schema 2 carries its model: it is used unless ``problem`` (``--problem``) is given,
    and the problem file the plan names, when it still exists, is compared with it (a warning when
    its model hash differs: the file changed since the plan was written).
    """
    from stratopt.config import ConfigError
    from stratopt.config.kind import is_manipulation_problem
    from stratopt.config.model_record import model_hash, model_record, problem_from_record
    from stratopt.expr import ExpressionError
    from stratopt.pipeline import IN_MEMORY_PROBLEM, build_system, load_system
    from stratopt.plan import Plan

    inv = current()
    plan = Plan.load(plan_file)
    named = (
        None
        if plan.problem == IN_MEMORY_PROBLEM
        else Path(os.path.normpath(plan_file.parent / plan.problem))
    )
    recorded = plan.model is not None
    from stratopt.relocation.record import is_relocation_record

    if recorded and problem is None and is_relocation_record(plan.model):
        return _relocation_plan_model(plan_file, plan, named)
    if problem is not None or not recorded:
        problem_path = problem or named
        if problem_path is None:
            raise StratoptError(
                f"{plan_file}: the plan records no model and names no problem file; pass --problem"
            )
        info = _PlanModel(
            "--problem" if problem is not None else "problem file", problem_path, plan.model_hash
        )
        if is_manipulation_problem(problem_path):
            spec = None
            system, _ = load_system(problem_path)
        else:
            spec = _file_model(problem_path, plan.problem_parameters)
            system, _ = build_system(spec)
            if recorded:
                file_hash = model_hash(model_record(spec))
                info.compare_with_file(
                    file_hash,
                    f"--problem {problem_path}: its model differs from the one recorded in "
                    f"{plan_file} (model hash {file_hash} != {plan.model_hash}); using "
                    f"{problem_path} as asked",
                )
    else:
        spec = problem_from_record(plan.model, source=f"{plan_file}: model")
        system, _ = build_system(spec)
        info = _PlanModel("recorded", None, plan.model_hash)
        if named is not None and named.exists():
            try:
                file_hash = model_hash(model_record(_file_model(named, plan.problem_parameters)))
            except (ConfigError, StratoptError, ExpressionError) as exc:
                info.changed = True
                info.notes.append(
                    f"{named}: the problem file the plan names no longer loads ({exc}); using the "
                    f"plan's recorded model"
                )
            else:
                info.compare_with_file(
                    file_hash,
                    f"{named} changed since {plan_file} was written (model hash {file_hash} in "
                    f"the file, {plan.model_hash} in the plan); using the plan's recorded model "
                    f"(pass --problem {named} to use the file)",
                )
        elif named is not None:
            info.notes.append(f"{named} not found; using the plan's recorded model")
    for note in info.notes:
        inv.warn(note)
    where = info.where
    if list(system.state_names) != plan.state_names or list(system.input_names) != plan.input_names:
        raise StratoptError(f"{plan_file}: state or input names differ from {where}")
    for i, seg in enumerate(plan.segments):
        if seg.stratum not in system.strata:
            raise StratoptError(
                f"{plan_file}: segments[{i}].stratum: unknown stratum {seg.stratum!r}; "
                f"{where} has {', '.join(system.strata)}"
            )
    if spec is not None and plan.segments:
        _check_fields_at_start(plan_file, plan, system, where)
    return plan, info.problem_path, spec, system, info


def _check_fields_at_start(plan_file: Path, plan, system, where: str) -> None:
    """The input fields of the plan's first stratum at its ``x0``, checked as ``check`` and
    ``solve`` check a problem file's at the start (finite, at most
    :data:`stratopt.systems.driftless.MAX_FIELD_MAGNITUDE`): a recorded model with ``l: 1e308``
    is refused naming the fields and the point (exit 2) instead of failing in the integrator."""
    import numpy as np

    from stratopt.errors import ModelError

    stratum = system.stratum_system(plan.segments[0].stratum)
    try:
        stratum.evaluate_fields(np.asarray(plan.x0, dtype=float), 1, range(stratum.m))
    except ModelError as exc:
        raise ModelError(f"{plan_file}: {where}: {exc}") from None


def _relocation_plan_model(plan_file: Path, plan, named: Path | None):
    """:func:`_load_plan_and_system` for a relocation plan with its recorded model: the world's
    model rebuilt from the record (its check system), compared with the problem file the plan
    names when it still exists (a note when it changed: not used)."""
    from stratopt.config import ConfigError
    from stratopt.relocation.record import file_record_hash, truth_from_record

    inv = current()
    truth = truth_from_record(plan.model, f"{plan_file}: model")
    info = _PlanModel("recorded", None, plan.model_hash)
    info.relocation = truth  # type: ignore[attr-defined]
    if named is not None and named.exists():
        try:
            file_hash = file_record_hash(named, plan.model)
        except (ConfigError, StratoptError) as exc:
            info.changed = True
            info.notes.append(f"{named}: no longer loads ({exc}); using the plan's recorded model")
        else:
            info.compare_with_file(
                file_hash,
                f"{named} changed since {plan_file} was written (model hash {file_hash} in the "
                f"file, {plan.model_hash} in the plan); using the plan's recorded model (pass "
                f"--problem {named} to use the file)",
            )
    elif named is not None:
        info.notes.append(f"{named} not found; using the plan's recorded model")
    for note in info.notes:
        inv.warn(note)
    return plan, None, None, truth.check_system, info


def _simulate_plan(plan_file: Path, plan, system, where: str, **options):
    """``HybridSimulator(system).run(plan.x0, plan.segments, **options)``, a model that cannot
    be evaluated where the plan goes (``th: w/x`` at ``x = 0``) named with the plan file and the
    model used (exit 2, as the same dynamics in a problem file)."""
    from stratopt.errors import ModelError, NumericalError
    from stratopt.simulate import HybridSimulator

    try:
        return HybridSimulator(system).run(plan.x0, plan.segments, **options)
    except ModelError as exc:
        raise ModelError(f"{plan_file}: {where}: {exc}") from None
    except NumericalError as exc:  # the plan's inputs drive its model where DOP853 cannot follow
        raise ModelError(
            f"{plan_file}: {where}: the plan cannot be re-simulated ({exc}): its inputs or its "
            "model drive the states beyond what the integrator can follow"
        ) from None


def _check_plan_reproduces(plan_file: Path, plan, system, where: str) -> None:
    """Refuse (exit 5) a plan whose reached states its model does not reproduce, as
    ``simulate`` does: the end states of an independent re-simulation (DOP853, no samples)
    against the plan's ``reached``, within :data:`RESIMULATION_TOLERANCE`. ``retime`` and
    ``animate`` call it before they use the plan (an edited, re-hashed model passed them)."""
    import numpy as np

    from stratopt.errors import PlanCheckError

    sim = _simulate_plan(plan_file, plan, system, where, check=False, ends_only=True)
    gap = max(
        (
            float(np.max(np.abs(sim.boundary_states[w.segment_end] - np.array(r))))
            for w, r in zip(plan.waypoints, plan.reached, strict=True)
        ),
        default=0.0,
    )
    if gap > RESIMULATION_TOLERANCE:
        raise PlanCheckError(
            f"{plan_file}: the plan's reached states are not what {where} gives (largest gap "
            f"{gap:.3g} > {RESIMULATION_TOLERANCE:g}): the plan or its model was edited; "
            f"`stratopt simulate {plan_file}` shows where"
        )


def _manipulation_check(problem_path: Path | None, plan, model=None):
    """The finger-relocation checks of a plan (no slip, obstacle clearance, limits, force closure
    where held), re-simulated from the plan file alone with ``model`` (the recorded world) or
    the problem's own model."""
    import numpy as np

    from stratopt.config.relocation import load_manipulation_problem
    from stratopt.manipulation.check import check_plan

    if model is None:
        model = load_manipulation_problem(problem_path)
    return check_plan(model, np.array(plan.x0, dtype=float), list(plan.segments))


PlanFileArgument = Annotated[
    Path, typer.Argument(help="A plan.json written by solve, or the folder it is in.")
]
ProblemOption = Annotated[
    Path | None,
    typer.Option(
        "--problem",
        help="Problem YAML to use instead of the model recorded in the plan (with the plan's "
        "recorded parameter overrides). Default: the recorded model, compared with the problem "
        "file the plan names (a warning when that file changed); a schema 1 plan, which records "
        "no model: that file.",
    ),
]


@app.command(epilog="Example: stratopt simulate results/unicycle/plan.json --json")
@_guard
def simulate(
    plan_file: PlanFileArgument,
    problem: ProblemOption = None,
    tolerance: Annotated[
        float,
        typer.Option(
            help="Allowed gap to the plan's reached points.", callback=_finite_nonnegative
        ),
    ] = RESIMULATION_TOLERANCE,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Re-simulate a plan independently (DOP853) with the hybrid checks.

    SciPy DOP853 at rtol 1e-12; writes nothing; the exit code is 5 when the re-simulation
    disagrees with the plan or a hybrid check fails. For a finger-relocation plan the
    manipulation checks run too (no slip, minimum obstacle clearance, limits, force-closure
    margin wherever the plan says the object is held).
    """
    import numpy as np

    from stratopt.report.progress import STEP_RESIMULATION, step_done, step_started

    inv = current()
    plan_file = _plan_path(plan_file)
    plan, problem_path, spec, system, model = _load_plan_and_system(plan_file, problem)
    with inv.progress() as progress:
        step_started(progress, STEP_RESIMULATION)
        sim = _simulate_plan(plan_file, plan, system, model.where)
        manipulation = (
            _manipulation_check(problem_path, plan, getattr(model, "relocation", None))
            if spec is None
            else None
        )
        step_done(progress, STEP_RESIMULATION)
    gaps = [
        float(np.max(np.abs(sim.boundary_states[w.segment_end] - np.array(r))))
        for w, r in zip(plan.waypoints, plan.reached, strict=True)
    ]
    errors = [
        float(np.linalg.norm(sim.boundary_states[w.segment_end] - np.array(w.state)))
        for w in plan.waypoints
    ]
    end_error = errors[-1] if errors else 0.0
    inv.summary.update(
        {
            "plan": str(plan_file),
            "name": plan.name,
            "segments": len(plan.segments),
            "end_point_error": end_error,
            "max_waypoint_error": max(errors, default=0.0),
            "max_gap": max(gaps, default=0.0),
            "tolerance": tolerance,
            "hybrid_violations": list(sim.violations),
            "model": model.to_dict(),
        }
    )
    inv.say(
        f"{plan.name}: {len(plan.segments)} segments; end-point error {end_error:.3e}; "
        f"max error at waypoints {max(errors, default=0):.3e}; "
        f"max gap to the plan's reached points {max(gaps, default=0):.3e} (model: {model.where})",
        markup=False,
    )
    if manipulation is not None:
        inv.summary["manipulation_check"] = {
            "ok": bool(manipulation.ok),
            "message": manipulation.message,
        }
        inv.say(f"{plan.name}: {manipulation.message}", markup=False)
    if not inv.quiet:
        for v in sim.violations[:10]:
            err_console.print(f"hybrid check: {v}", markup=False)
    manipulation_failed = manipulation is not None and not manipulation.ok
    if sim.violations or manipulation_failed or max(gaps, default=0.0) > tolerance:
        raise typer.Exit(EXIT_CHECK_FAILED)


@dataclasses.dataclass
class _RetimedPlan:
    """What the pipeline's timing writer reads from a solve outcome, for an existing plan."""

    plan: Any
    system: Any
    simulation: Any
    retiming: Any
    samples_per_segment: int
    """Samples per segment of timed_trajectory.csv (the pipeline's default for a plan file)."""


@app.command(
    epilog="Example: stratopt retime results/hexapod_constant/plan.json --mode time_optimal "
    "-o /tmp/hexapod_fast\n\n"
    "Example: stratopt retime results/hexapod_constant/plan.json --mode duration --duration 120"
)
@_guard
def retime(
    plan_file: PlanFileArgument,
    mode: Annotated[
        str,
        typer.Option(
            "--mode",
            help="time_optimal (fastest under the limits), duration (stretched to --duration) "
            "or prescribed (check the plan's own timing).",
        ),
    ] = "time_optimal",
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="Total duration in s (mode duration).", callback=_duration),
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Output directory (default results/<name>_<mode>).",
            parser=_output_path,
            metavar="<path>",
        ),
    ] = None,
    problem: ProblemOption = None,
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Retime a plan under its problem's actuator limits (TOPPRA).

    The limits come from the problem's limits: section; the path is unchanged (every segment is
    run rest to rest). Writes timing.json, timing.png, timed_trajectory.csv (not in prescribed
    mode), report.md and report.html; the exit code is 5 when the timing violates a limit or
    leaves the path.
    """
    import numpy as np

    from stratopt.io import (
        atomic_directory,
        check_output_claim,
        protect_inputs,
        write_text_atomic,
    )
    from stratopt.pipeline import (
        SAMPLES_PER_RETIMED_SEGMENT,
        _write_retiming,
        path_gap,
        retimed_samples,
    )
    from stratopt.report.html import write_html_report
    from stratopt.report.progress import (
        STEP_RESIMULATION,
        STEP_RETIMING,
        step_done,
        step_started,
    )
    from stratopt.simulate import HybridSimulator
    from stratopt.timing import MODES, Limits
    from stratopt.timing import retime as retime_segments

    inv = current()
    plan_file = _plan_path(plan_file)
    if mode not in MODES:
        raise StratoptError(f"--mode {mode!r}: expected one of {', '.join(MODES)}")
    if mode == "duration" and duration is None:
        raise StratoptError("--mode duration needs --duration T (seconds)")
    if mode != "duration" and duration is not None:
        raise StratoptError(f"--duration applies only to --mode duration, not {mode!r}")
    plan, problem_path, spec, system, model = _load_plan_and_system(plan_file, problem)
    # a relocation plan with its recorded model: the recorded problem's limits
    recorded = (plan.model or {}).get("problem") if hasattr(model, "relocation") else None
    limit_data = spec.limits if spec is not None else (recorded or {}).get("limits")
    if not limit_data:
        raise StratoptError(
            f"{model.where}: no 'limits:' section (velocity/acceleration per input); retiming "
            f"needs actuator limits"
        )
    limits = Limits.from_mapping(limit_data, source=f"{model.where}: limits")
    _check_plan_reproduces(plan_file, plan, system, model.where)
    out_dir = Path(output) if output else Path("results") / f"{plan.name}_{mode}"
    # kept when -o is the plan's own directory
    protect_inputs(plan_file, *([problem_path] if problem_path is not None else []))
    check_output_claim(out_dir)
    _check_outputs([out_dir])
    x0 = np.asarray(plan.x0, dtype=float)
    with inv.progress() as progress:
        step_started(progress, STEP_RETIMING)
        result = retime_segments(
            plan.segments,
            system,
            limits,
            mode,
            duration=duration,
            x0=plan.x0,  # type: ignore[arg-type]
        )
        step_done(progress, STEP_RETIMING)
        step_started(progress, STEP_RESIMULATION)
        sim = HybridSimulator(system).run(x0, plan.segments)
        retimed = _RetimedPlan(plan, system, sim, result, SAMPLES_PER_RETIMED_SEGMENT)
        traj = retimed_samples(retimed)
        step_done(progress, STEP_RESIMULATION)
    gap = path_gap(retimed, traj)
    violation = max(traj.max_relative_violation(limits).values(), default=0.0)
    with atomic_directory(out_dir) as tmp:
        section = _write_retiming(retimed, tmp, traj)
        head = [
            f"# {plan.name}: retimed ({mode})",
            "",
            f"Plan `{plan_file}` ({len(plan.segments)} segments, planned duration "
            f"{plan.duration:.6g} s), model: {model.where}; retimed with `stratopt retime`.",
            "",
            "![timing.png](timing.png)",
            "",
        ]
        write_text_atomic(tmp / "report.md", "\n".join(head) + section)
        write_html_report(tmp / "report.md")
    inv.output(out_dir)
    inv.summary.update(
        {
            "plan": str(plan_file),
            "name": plan.name,
            "mode": mode,
            "timing_status": result.status,
            "message": result.message,
            "planned_duration": result.planned_duration,
            "total_duration": result.total_duration,
            "minimum_duration": result.minimum_duration,
            "path_gap": gap,
            "max_relative_violation": violation,
            "fallbacks": result.fallbacks,
            "model": model.to_dict(),
        }
    )
    inv.say(result.message, markup=False)
    inv.say(
        f"duration {result.total_duration:.6g} s (planned {result.planned_duration:.6g} s); "
        f"largest state difference to the plan at the segment ends {gap:.2e}; wrote {out_dir}",
        markup=False,
    )
    if gap > RETIME_PATH_TOLERANCE or not result.success:
        raise typer.Exit(EXIT_CHECK_FAILED)


@app.command(
    epilog="Example: stratopt animate results/hexapod_constant/plan.json -o /tmp/hexapod.gif "
    "--fps 10"
)
@_guard
def animate(
    plan_file: PlanFileArgument,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="GIF file (default animation.gif next to the plan).",
            parser=_output_path,
            metavar="<path>",
        ),
    ] = None,
    fps: Annotated[int, typer.Option("--fps", help="Frames per second.")] = 10,
    frames: Annotated[int, typer.Option("--frames", help="Number of frames.")] = 80,
    problem: ProblemOption = None,
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Write a GIF animation of a plan.

    The robot is drawn from above when its problem has a drawing: section (legs on the ground
    solid, lifted dashed); otherwise the reference point moves along its path.
    """
    from stratopt.io import check_file_claim, guarded_file, protect_inputs
    from stratopt.relocation.animation import animate_relocation
    from stratopt.report.animate import MAX_FPS, MAX_FRAMES, animate_run
    from stratopt.report.progress import step_done, step_started
    from stratopt.simulate import HybridSimulator

    inv = current()
    plan_file = _plan_path(plan_file)
    if not (1 <= fps <= MAX_FPS):
        raise StratoptError(f"--fps must be in 1..{MAX_FPS}, got {fps}")
    if not (1 <= frames <= MAX_FRAMES):
        raise StratoptError(f"--frames must be in 1..{MAX_FRAMES}, got {frames}")
    target = Path(output) if output else plan_file.parent / "animation.gif"
    if target.suffix.lower() != ".gif":
        raise StratoptError(f"--output {target}: expected a .gif file")
    protect_inputs(plan_file, *([problem] if problem is not None else []))
    check_file_claim(target)  # before the work; again when the file is moved into place
    plan, problem_path, spec, system, model = _load_plan_and_system(plan_file, problem)
    if problem_path is not None:
        protect_inputs(problem_path)
        check_file_claim(target)
    if not plan.segments:
        raise StratoptError(f"{plan_file}: the plan has no segments to animate")
    _check_plan_reproduces(plan_file, plan, system, model.where)
    _check_outputs([target.parent])
    with inv.progress() as progress, guarded_file(target) as staged:
        step_started(progress, "animation")
        sim = HybridSimulator(system).run(plan.x0, plan.segments)
        truth = getattr(model, "relocation", None)  # a relocation plan's world model
        info = (
            animate_relocation(
                staged,
                truth,
                sim,
                [s.stratum for s in plan.segments],
                f"{plan.name}: {plan.status}",
                frames=frames,
                fps=fps,
            )
            if truth is not None
            else animate_run(
                staged,
                sim.times,
                sim.samples,
                [s.stratum for s in plan.segments],
                {n: st.contacts for n, st in system.strata.items()},
                plan.state_names,
                f"{plan.name}: {plan.status}",
                drawing=None if spec is None else spec.drawing,
                parameters=system.parameters,
                frames=frames,
                fps=fps,
            )
        )
        step_done(progress, "animation")
    info = dataclasses.replace(info, path=target)
    inv.output(info.path)
    inv.summary.update(
        {
            "plan": str(plan_file),
            "name": plan.name,
            "frames": info.frames,
            "fps": info.fps,
            "bytes": info.bytes,
            "duration": plan.duration,
            "drawing": spec is not None and spec.drawing is not None,
            "model": model.to_dict(),
        }
    )
    inv.say(
        f"wrote {info.path}: {info.frames} frames at {info.fps} fps, {info.bytes / 1e6:.2f} MB",
        markup=False,
    )


@app.command(epilog="Example: stratopt compare configs/compare/unicycle.yaml --goals 5 -o /tmp/cmp")
@_guard
def compare(
    config: Annotated[
        Path,
        typer.Argument(
            help="Run config with a compare: section, or a bundled name (compare/unicycle)."
        ),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="Default results/compare/<name>.",
            parser=_output_path,
            metavar="<path>",
        ),
    ] = None,
    goals: Annotated[int | None, typer.Option(help="Override compare.goals.")] = None,
    force: ForceOption = False,
    max_time: MaxTimeOption = None,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Solve a seeded batch of goals with every method side by side.

    Writes report.md, report.html and comparison.png.
    """
    import numpy as np

    from stratopt.compare.report import plot, write_report
    from stratopt.compare.runner import run_comparison
    from stratopt.config import load_run
    from stratopt.examples import resolve
    from stratopt.io import (
        atomic_directory,
        check_output_claim,
        protect_inputs,
        write_text_atomic,
    )
    from stratopt.pipeline import build_system
    from stratopt.report.html import write_html_report
    from stratopt.report.progress import STEP_SETUP, step_done, step_started

    inv = current()
    config = resolve(config, "configs")
    run = load_run(config)
    if goals is not None:
        if goals < 1:
            raise StratoptError(f"--goals must be >= 1, got {goals}")
        if MAX_COMPARE_GOALS.exceeded(goals):
            raise StratoptError(f"--goals {goals} {MAX_COMPARE_GOALS.message()}")
        run = dataclasses.replace(run, compare=run.compare.model_copy(update={"goals": goals}))
    out_dir = Path(output) if output else Path("results") / "compare" / run.name
    protect_inputs(config, run.problem_path)
    check_output_claim(out_dir)
    _check_outputs([out_dir])
    with inv.progress() as progress:
        step_started(progress, STEP_SETUP)
        system, _ = build_system(run.problem)
        step_done(progress, STEP_SETUP)
        cmp = run_comparison(run, system, lambda i, n: progress("goal", i, n))
    with atomic_directory(out_dir) as tmp:
        text = write_report(cmp, tmp)
        plot(cmp, tmp / "comparison.png")
        write_text_atomic(tmp / "report.md", text)
        write_html_report(tmp / "report.md")
    inv.output(out_dir)
    variants: dict[str, dict[str, Any]] = {}
    for r in cmp.results:
        v = variants.setdefault(r.variant, {"goals": 0, "successes": 0, "errors": []})
        v["goals"] += 1
        v["successes"] += int(bool(r.success))
        v["errors"].append(r.error)
    inv.summary.update(
        {
            "name": cmp.name,
            "goals": len(cmp.goals),
            "variants": {
                k: {
                    "goals": v["goals"],
                    "successes": v["successes"],
                    "max_error": float(np.nanmax(v["errors"])) if v["errors"] else None,
                }
                for k, v in variants.items()
            },
        }
    )
    inv.say(text, markup=False)


@app.command(
    epilog="Example: stratopt sweep configs/sweeps/unicycle_order_goals.yaml --workers 2 "
    "-o /tmp/sweep"
)
@_guard
def sweep(
    sweep_file: Annotated[
        Path, typer.Argument(help="Sweep YAML, or a bundled name (sweeps/unicycle_order_goals).")
    ],
    scheduler: Annotated[
        str | None,
        typer.Option(help="Dask scheduler address (tcp://host:8786); local processes if absent."),
    ] = None,
    workers: Annotated[int | None, typer.Option(help="Local worker processes.")] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", help="Output directory.", parser=_output_path, metavar="<path>"
        ),
    ] = None,
    force: ForceOption = False,
    max_time: MaxTimeOption = None,
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Run every case of a parameter sweep (resumable).

    Finished cases are skipped; every case is written atomically; one merged table.md and
    table.csv.
    """
    from stratopt.examples import resolve
    from stratopt.sweep import run_sweep
    from stratopt.sweep.spec import MAX_SWEEP_WORKERS

    inv = current()
    sweep_file = resolve(sweep_file, "configs")
    if workers is not None and not 1 <= workers <= MAX_SWEEP_WORKERS:
        raise StratoptError(f"--workers must be in 1..{MAX_SWEEP_WORKERS}, got {workers}")
    if output is not None:
        _check_outputs([Path(output)])
    with inv.progress() as progress:

        def report(done: int, total: int, row) -> None:
            progress("case", done, total)

        result = run_sweep(
            sweep_file, scheduler=scheduler, workers=workers, progress=report, output=output
        )
    inv.output(result.table_path)
    inv.summary.update(
        {
            "status": result.status,
            "message": result.message,
            "output": str(result.output),
            "cases": len(result.rows) + result.pending,
            "ran": result.ran,
            "skipped": result.skipped,
            "failed": result.failed,
            "pending": result.pending,
        }
    )
    inv.say(result.message, markup=False)
    inv.say(f"table: {result.table_path}", markup=False)
    if result.exit_code:
        raise typer.Exit(result.exit_code)


@app.command(
    name="cache",
    epilog="Example: stratopt cache info\n\nExample: stratopt cache clear --json",
)
@_guard
def cache_(
    action: Annotated[
        str, typer.Argument(help="info (where the cache is, what it holds) or clear.")
    ] = "info",
    quiet: QuietOption = False,
    json_output: JsonOption = False,
) -> None:
    """Show or clear the disk cache of symbolic artefacts.

    solve and check keep each model's Hall bases, formal ODEs, brackets and
    compiled functions in $STRATOPT_CACHE_DIR (default ~/.cache/stratopt),
    keyed by the model and the versions.
    """
    from stratopt import cache

    inv = current()
    if action not in ("info", "clear"):
        raise StratoptError(f"cache: unknown action {action!r}; expected info or clear")
    if action == "clear":
        removed = cache.clear_cache()
        inv.summary.update({"directory": str(cache.cache_dir()), "removed": removed})
        inv.say(f"removed {removed} entries from {cache.cache_dir()}", markup=False)
        return
    info = cache.cache_info()
    inv.summary.update(
        {
            "directory": str(info.directory),
            "enabled": info.enabled,
            "entries": info.entries,
            "bytes": info.bytes,
        }
    )
    for line in info.lines():
        inv.say(line, markup=False)


def _interrupted_in_parser(exc: BaseException) -> bool:
    """Whether ``exc`` (a ``SystemExit``) comes from a ``KeyboardInterrupt`` that typer caught."""
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if isinstance(link, KeyboardInterrupt):
            return True
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return False


def main() -> None:
    """Console entry point (also callable more than once in one process: each call starts afresh)."""
    global _current
    _current = Invocation("stratopt")
    try:
        app()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else EXIT_INTERNAL if exc.code else EXIT_OK
        if code == EXIT_INTERRUPTED and not _current.reported and _interrupted_in_parser(exc):
            # typer turns a KeyboardInterrupt raised outside a command's own handling (while it
            # parses the command line, or in a command's set-up and tear-down) into a silent
            # exit 130: say it, as every other interruption is said
            err_console.print(f"error: {SIGINT_MESSAGE}; {_stopped_note()}", markup=False)
            _current.reported = True
        if code == EXIT_BAD_INPUT and "--json" in sys.argv[1:] and not _current.emitted:
            # a usage error (unknown option, missing argument) found before the command ran
            _current.command = next((a for a in sys.argv[1:] if not a.startswith("-")), "stratopt")
            _emit(_current, code, "usage error (see stderr)")
        raise
    except KeyboardInterrupt:  # a SIGINT outside a command's own handling (its last lines)
        err_console.print(f"error: {SIGINT_MESSAGE}", markup=False)
        sys.exit(EXIT_INTERRUPTED)
    except BaseException as exc:  # noqa: BLE001 - last line of defence
        err_console.print(f"error: {exc}", markup=False)
        sys.exit(EXIT_INTERNAL)


LATE_STOP_MESSAGE = (
    b"stopped (SIGTERM) while exiting: the command had finished, its outputs are complete\n"
)
LATE_INTERRUPT_MESSAGE = (
    b"stopped (SIGINT) while exiting: the command had finished, its outputs are complete\n"
)


def run() -> None:
    """The ``stratopt`` program (console script and ``python -m stratopt``): :func:`main`, then
    the exit handlers, then the end of the process without the interpreter's teardown.

    The command's stop handlers (:func:`_stop_signals`) end with the command. The interpreter's
    teardown that would follow (hundreds of modules collected: a few tenths of a second) restores
    the default action of SIGTERM early, so a SIGTERM in it killed the process by the signal, with
    no exit code and no message, although the outputs were complete. Here the exit handlers
    (``atexit``: process pools, finalizers) run with a SIGTERM handler that ends the process at
    once with exit code 143 and one line (and a SIGINT handler that does the same with exit code
    130: a KeyboardInterrupt raised in an exit handler printed its traceback), the standard
    streams are flushed, and the process ends with the command's exit code (``os._exit``). If
    the exit handlers are interrupted, the process's temporary folders may remain: the next
    sweep removes those of its own (:mod:`stratopt.sweep.tempdirs`). Only the program does this:
    :func:`main` called in another process (tests, notebooks) leaves that process's handlers and
    exit alone.
    """
    import atexit
    import signal
    import threading

    code: int = EXIT_OK
    try:
        main()
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            code = int(exc.code or 0)
        else:  # a message, as the interpreter prints it
            sys.stderr.write(f"{exc.code}\n")
            code = EXIT_INTERNAL
    if threading.current_thread() is threading.main_thread():

        def late_stop(_signum, _frame) -> None:
            os.write(2, LATE_STOP_MESSAGE)
            os._exit(EXIT_TERMINATED)

        def late_interrupt(_signum, _frame) -> None:
            os.write(2, LATE_INTERRUPT_MESSAGE)
            os._exit(EXIT_INTERRUPTED)

        signal.signal(signal.SIGTERM, late_stop)
        signal.signal(signal.SIGINT, late_interrupt)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe or stream
            stream.flush()
    os._exit(code)
