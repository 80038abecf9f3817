"""The generated relocation geometry suite (issue 15, item 7): solve or refuse every case, re-check
every written plan, write the table.

Usage, from the repository root (a few minutes on two busy cores)::

    python -m benchmarks.relocation_suite                       # 24 side + 24 top cases, seed 0
    python -m benchmarks.relocation_suite --side 6 --top 0 -o /tmp/suite   # a quick look

The cases come from ``side.py`` (model A, :func:`benchmarks.relocation_suite.side.generate_cases`)
and ``top.py`` (model B); each is a :class:`~benchmarks.relocation_suite.cases.Case`
whose problem and run are written as YAML into a scratch directory and run in process by
:func:`stratopt.relocation.run_relocation` (the same path as ``stratopt solve``) under a per-case
wall-clock bound (``--time-limit``, SIGALRM). Every plan.json written is then re-simulated by
``stratopt simulate`` (in process, its exit code: 0 passes, 5 fails). The outcome of a case is

* ``solved``: converged and the written plan passes ``stratopt simulate``;
* ``refused``: the planner refused it before any motion (status ``refused``), reason given;
* ``stopped``: the planner stopped after some motion with a reason (status ``failed`` or
  ``not_controllable``);
* ``crash``: an exception that is not a :class:`~stratopt.errors.StratoptError` (a bug);
* ``bad_input``: a :class:`~stratopt.errors.StratoptError` while loading (a generator bug);
* ``timeout``: the time bound was hit.

Outputs (atomically, :mod:`stratopt.io`): ``results/relocation_suite/table.md`` (counts: solved,
refused by reason, stopped, crashes, plans failing simulate, the share of feasible-by-construction
cases solved, time per case) and ``cases.csv`` (one row per case). The exit status is 1 when a
case crashed, a written plan failed ``simulate``, or fewer than :data:`TARGET_SOLVED` of the
feasible cases were solved.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import io
import json
import re
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # `python benchmarks/relocation_suite` as well as `-m`
    sys.path.insert(0, str(ROOT))

from benchmarks.relocation_suite.cases import Case  # noqa: E402
from benchmarks.relocation_suite.world import MODES, apply_mode  # noqa: E402
from stratopt.errors import StratoptError  # noqa: E402
from stratopt.io import write_text_atomic  # noqa: E402
from stratopt.report.progress import STEP_RESIMULATION  # noqa: E402

TARGET_SOLVED = 0.9
"""Share of the feasible-by-construction cases that must be solved."""
DEFAULT_TIME_LIMIT = 60.0
"""Wall-clock bound of one case (seconds)."""
DEFAULT_COUNT = 24
"""Cases per generator."""
REASONS = (
    ("steeper than max_slope", "too steep"),
    ("wider than any stride", "gap wider than any stride"),
    ("no straight surface", "no straight surface (gap)"),
    ("out of reach of every posture", "out of reach of every posture"),
    ("same height", "flat joint"),
    ("not controllable", "not controllable"),
    ("keeping finger_gap", "no force closure keeping finger_gap"),
    ("force closure", "no force closure"),
    ("not supported", "not supported (other)"),
)
"""Message fragment -> reason key of a refusal or a stop (the first match)."""
CSV_FIELDS = (
    "name",
    "model",
    "feasible",
    "construction",
    "outcome",
    "reason",
    "status",
    "simulate_exit",
    "solve_s",
    "total_s",
    "segments",
    "message",
)


class CaseTimeoutError(Exception):
    """The per-case time bound was hit."""


@dataclass
class Row:
    """The outcome of one case (:data:`CSV_FIELDS`)."""

    name: str
    model: str
    feasible: bool
    construction: str
    outcome: str
    reason: str
    status: str
    simulate_exit: int | None
    solve_s: float
    segments: int
    message: str
    total_s: float = 0.0
    """Wall time of the whole run, outputs (figures, report) included; ``solve_s`` stops when
    the plan is re-simulated (model setup, planning, check)."""


def reason_key(message: str) -> str:
    """The short reason of a refusal or stop message (:data:`REASONS`, else its first words)."""
    low = message.lower()
    for fragment, key in REASONS:
        if fragment in low:
            return key
    words = re.sub(r"[^a-z ]", " ", low.split(":")[0]).split()
    return " ".join(words[:6]) or "unknown"


def generators() -> list[tuple[str, object]]:
    """``(model, module)`` of side.py and top.py."""
    return [
        (model, importlib.import_module(f"benchmarks.relocation_suite.{model}"))
        for model in ("side", "top")
    ]


def simulate_exit(plan: Path) -> int:
    """The exit code of ``stratopt simulate PLAN`` (in process)."""
    from typer.testing import CliRunner

    from stratopt.cli import app

    return CliRunner().invoke(app, ["simulate", str(plan), "--quiet"]).exit_code


def _alarm(signum, frame) -> None:
    raise CaseTimeoutError


def run_case(case: Case, model: str, scratch: Path, time_limit: float) -> Row:
    """Write the case's YAML files, run it in process, re-simulate its plan."""
    from stratopt.relocation import run_relocation

    d = scratch / case.name
    d.mkdir(parents=True, exist_ok=True)
    (d / "problem.yaml").write_text(yaml.safe_dump(case.problem, sort_keys=False))
    (d / "run.yaml").write_text(yaml.safe_dump({**case.run, "problem": "problem.yaml"}))
    row = Row(case.name, model, case.feasible, case.reason, "", "", "", None, 0.0, 0, "")
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, time_limit)
    t0 = time.perf_counter()
    checked: list[float] = []

    def progress(step: str, done: int, total: int) -> None:
        if step == STEP_RESIMULATION and total and done == total and not checked:
            checked.append(time.perf_counter() - t0)

    try:
        out = run_relocation(d / "run.yaml", d / "out", progress)
    except CaseTimeoutError:
        row.outcome, row.reason, row.message = "timeout", "time bound", f"> {time_limit} s"
        return row
    except StratoptError as exc:
        row.outcome, row.reason, row.message = "bad_input", reason_key(str(exc)), str(exc)
        return row
    except Exception as exc:  # noqa: BLE001 - a crash is what the suite counts
        row.outcome, row.reason = "crash", type(exc).__name__
        row.message = "".join(traceback.format_exception_only(exc)).strip()
        return row
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        row.total_s = time.perf_counter() - t0
        row.solve_s = checked[0] if checked else row.total_s
    res = out.result
    row.status, row.message, row.segments = res.status, res.message, len(res.segments)
    row.simulate_exit = simulate_exit(d / "out" / "plan.json")
    if res.status == "converged":
        row.outcome = "solved" if row.simulate_exit == 0 else "plan_fails_simulate"
    elif res.status == "refused":
        row.outcome, row.reason = "refused", reason_key(res.message)
    else:
        row.outcome, row.reason = "stopped", reason_key(res.message)
    return row


def table(rows: list[Row], seed: int, time_limit: float, mode: str = "prior") -> str:
    """table.md: the counts of the module docstring, by model and over all."""
    lines = [
        f"# Relocation geometry suite (world mode: {mode})",
        "",
        f"World mode `{mode}` (`--world {mode}`; benchmarks/relocation_suite/world.py): "
        + {
            "prior": "the world is the prior, no touch noise.",
            "world": "the world differs from the prior (stair up to 2 cm higher or lower and "
            "3 cm shifted; object rotated up to 10 degrees and shifted up to 1 cm).",
            "noisy": "the world differs from the prior as in `world`, plus 0.5 mm touch noise.",
        }[mode]
        + " Every written plan is checked against the world by `stratopt simulate`.",
        "",
        f"Seed {seed}; per-case time bound {time_limit:g} s; solve time: model setup, planning "
        "and re-simulation check; with outputs: plus figures and report. Regenerate: "
        "`python -m benchmarks.relocation_suite`. Cases: `side.py` (model A, random terrain "
        "profiles) and `top.py` (model B) in `benchmarks/relocation_suite/`; feasibility by "
        "construction is stated in their docstrings.",
        "",
        "| model | cases | solved | refused | stopped | crashes | bad input | timeouts | "
        "plans failing simulate | feasible solved | solve time mean / max (s) | "
        "with outputs mean / max (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    groups = sorted({r.model for r in rows}) + ["all"]
    for g in groups:
        rs = [r for r in rows if g in ("all", r.model)]
        if not rs:
            continue
        n = {k: sum(r.outcome == k for r in rs) for k in ("solved", "refused", "stopped")}
        feas = [r for r in rs if r.feasible]
        fs = sum(r.outcome == "solved" for r in feas)
        sim_fail = sum(r.simulate_exit not in (None, 0) for r in rs)
        times = [r.solve_s for r in rs]
        totals = [r.total_s for r in rs]
        lines.append(
            f"| {g} | {len(rs)} | {n['solved']} | {n['refused']} | {n['stopped']} | "
            f"{sum(r.outcome == 'crash' for r in rs)} | {sum(r.outcome == 'bad_input' for r in rs)} "
            f"| {sum(r.outcome == 'timeout' for r in rs)} | {sim_fail} | "
            f"{fs}/{len(feas)} ({100 * fs / max(len(feas), 1):.0f} %) | "
            f"{sum(times) / len(times):.1f} / {max(times):.1f} | "
            f"{sum(totals) / len(totals):.1f} / {max(totals):.1f} |"
        )
    lines += ["", "## Refused or stopped, by reason", "", "| model | outcome | reason | cases |"]
    lines.append("|---|---|---|---|")
    keys = sorted({(r.model, r.outcome, r.reason) for r in rows if r.outcome != "solved"})
    for m, o, k in keys:
        names = [r.name for r in rows if (r.model, r.outcome, r.reason) == (m, o, k)]
        lines.append(f"| {m} | {o} | {k} | {len(names)}: {', '.join(names)} |")
    lines += ["", "## Feasible by construction, not solved", ""]
    missed = [r for r in rows if r.feasible and r.outcome != "solved"]
    lines += [f"- {r.name}: {r.outcome}: {r.message[:300]}" for r in missed] or ["none"]
    return "\n".join(lines) + "\n"


def write(rows: list[Row], out: Path, seed: int, time_limit: float, mode: str = "prior") -> None:
    """table.md and cases.csv (``table_<mode>.md``, ``cases_<mode>.csv`` for the world modes
    other than ``prior``), each written atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS)
    w.writeheader()
    for r in rows:
        w.writerow(
            {k: f"{getattr(r, k):.3f}" if k.endswith("_s") else getattr(r, k) for k in CSV_FIELDS}
        )
    suffix = "" if mode == "prior" else f"_{mode}"
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / f"table{suffix}.md", table(rows, seed, time_limit, mode))
    write_text_atomic(out / f"cases{suffix}.csv", buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.relocation_suite")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--side", type=int, default=DEFAULT_COUNT, help="side-view cases")
    ap.add_argument("--top", type=int, default=DEFAULT_COUNT, help="top-view cases (top.py)")
    ap.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT)
    ap.add_argument("-o", "--output", type=Path, default=None)
    ap.add_argument(
        "--world",
        choices=MODES,
        default="prior",
        help="prior: world = prior, no noise; world: a world that differs from the prior; noisy: "
        "that plus 0.5 mm touch noise (benchmarks/relocation_suite/world.py)",
    )
    args = ap.parse_args(argv)
    if args.output is None:
        args.output = ROOT / "results" / "relocation_suite"
    counts = {"side": args.side, "top": args.top}
    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="relocation_suite_") as scratch:
        for model, gen in generators():
            for i, case in enumerate(gen.generate_cases(args.seed, counts[model])):
                case = apply_mode(case, args.world, args.seed, i)
                row = run_case(case, model, Path(scratch), args.time_limit)
                rows.append(row)
                print(
                    json.dumps(
                        {
                            "case": row.name,
                            "outcome": row.outcome,
                            "reason": row.reason,
                            "feasible": row.feasible,
                            "s": round(row.solve_s, 2),
                            "simulate": row.simulate_exit,
                        }
                    ),
                    flush=True,
                )
    write(rows, args.output, args.seed, args.time_limit, args.world)
    print(table(rows, args.seed, args.time_limit, args.world))
    feas = [r for r in rows if r.feasible]
    solved = sum(r.outcome == "solved" for r in feas)
    bad = any(r.outcome == "crash" for r in rows) or any(
        r.simulate_exit not in (None, 0) for r in rows
    )
    return int(bad or (bool(feas) and solved < TARGET_SOLVED * len(feas)))


if __name__ == "__main__":
    sys.exit(main())
