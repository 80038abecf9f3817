"""The ``stratopt`` command line.

``stratopt solve CONFIG``     plan a run: writes results/<name>/plan.json, trajectory.csv, path.png, report.md
``stratopt check PROBLEM``    print the model, its fields, brackets, ranks, Theorem 1 and Assumption 1
``stratopt simulate PLAN``    re-simulate a plan with an independent integrator, print the end-point error

Every error a user can cause is printed on one line and ends with a non-zero exit code (README).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from stratopt.errors import (
    EXIT_BAD_INPUT,
    EXIT_CHECK_FAILED,
    EXIT_INTERNAL,
    EXIT_NOT_CONVERGED,
    EXIT_REFINE_FAILED,
    StratoptError,
)

RESIMULATION_TOLERANCE = 1e-9

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Stratified motion planning with Lie brackets and P. Hall coordinates.",
    pretty_exceptions_enable=False,
)
console = Console(highlight=False, soft_wrap=True)
err_console = Console(stderr=True, highlight=False, soft_wrap=True)


def _fail(message: str, code: int) -> None:
    err_console.print(f"error: {message}", markup=False, soft_wrap=True)
    raise typer.Exit(code)


def _guard(fn):
    """Run a command body, turning every exception into one line and an exit code."""

    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except typer.Exit:
            raise
        except StratoptError as exc:
            _fail(str(exc), exc.exit_code)
        except _config_error_type() as exc:
            _fail(str(exc), EXIT_BAD_INPUT)
        except KeyboardInterrupt:
            _fail("interrupted; no output was written", EXIT_INTERNAL)
        except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback
            _fail(f"internal error: {type(exc).__name__}: {exc}", EXIT_INTERNAL)

    wrapper.__name__ = fn.__name__
    wrapper.__doc__ = fn.__doc__
    wrapper.__wrapped__ = fn
    return wrapper


def _config_error_type():
    from stratopt.config import ConfigError

    return ConfigError


def _parse_point(text: str | None, names: tuple[str, ...]) -> np.ndarray:
    from stratopt.expr import parse_constant

    x = np.zeros(len(names))
    if not text:
        return x
    for item in text.split(","):
        if "=" not in item:
            raise StratoptError(f"--at: expected name=value pairs, got {item!r}")
        key, value = (s.strip() for s in item.split("=", 1))
        if key not in names:
            raise StratoptError(f"--at: unknown state {key!r}; states are {', '.join(names)}")
        x[names.index(key)] = parse_constant(value)
    return x


@app.command()
@_guard
def solve(
    configs: Annotated[list[Path], typer.Argument(help="Run config YAML file(s) (see configs/).")],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output", "-o", help="Output directory (default results/<name>; one config)."
        ),
    ] = None,
    summary: Annotated[
        Path | None,
        typer.Option("--summary", help="Also write a markdown table of all runs to this file."),
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print only errors.")] = False,
) -> None:
    """Plan runs and write plan.json, trajectory.csv, path.png and report.md for each.

    Example: stratopt solve configs/unicycle.yaml
    Example: stratopt solve configs/hexapod_*.yaml --summary results/hexapod_summary.md
    """
    from stratopt.config import load_run
    from stratopt.io import write_text_atomic
    from stratopt.pipeline import solve_run, write_outputs
    from stratopt.report.summary import summary_table

    if output is not None and len(configs) > 1:
        raise StratoptError("--output takes one config; without it each run writes results/<name>")
    from stratopt.config.kind import is_relocation_run

    relocation = [c for c in configs if is_relocation_run(c)]
    runs = [load_run(c) for c in configs if c not in relocation]  # validated before any run
    failed = False
    for cfg in relocation:
        from stratopt.manipulation.demo import run_relocation

        rel = run_relocation(cfg, Path(output) if output else None)
        failed |= not rel.success
        if not quiet:
            console.print(
                f"{rel.result.status}: {rel.result.message}; {rel.check.message}; "
                f"wrote {rel.output}",
                markup=False,
            )
    outcomes = []
    for run in runs:
        out_dir = (
            Path(output) if output else Path(run.output.directory or Path("results") / run.name)
        )
        outcome = solve_run(run, out_dir)
        write_outputs(outcome, out_dir)
        outcomes.append(outcome)
        if not quiet:
            _print_outcome(outcome, out_dir)
    if summary is not None and outcomes:
        write_text_atomic(summary, summary_table(outcomes))
        if not quiet:
            console.print(f"wrote {summary}", markup=False)
    if failed or any(o.plan.status not in ("converged", "refine_failed") for o in outcomes):
        raise typer.Exit(EXIT_NOT_CONVERGED)
    if any(o.plan.status == "refine_failed" for o in outcomes):
        raise typer.Exit(EXIT_REFINE_FAILED)


def _print_outcome(outcome, out_dir: Path) -> None:
    plan = outcome.plan
    for w in outcome.warnings:
        err_console.print(f"warning: {w}", markup=False)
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
        f"{len(plan.segments)} segments, duration {plan.duration:.6g}, "
        f"re-simulation gap {plan.info['resimulation_gap']:.2e}; wrote {out_dir}",
        markup=False,
    )


@app.command()
@_guard
def check(
    problem: Annotated[Path, typer.Argument(help="Problem YAML (see problems/).")],
    order: Annotated[int, typer.Option("--order", "-k", help="Largest bracket order.")] = 3,
    at: Annotated[
        str | None, typer.Option("--at", help="Point, e.g. 'th=0.3,x=1' (other states 0).")
    ] = None,
) -> None:
    """Print states, fields, strata, brackets, ranks, Theorem 1 and Assumption 1.

    Example: stratopt check problems/hexapod.yaml
    """
    from stratopt.config import load_problem
    from stratopt.pipeline import build_system
    from stratopt.systems.analysis import assumption1, theorem1
    from stratopt.systems.driftless import numerical_rank
    from stratopt.systems.fields import format_as_derivation, is_zero_field

    if order < 1:
        raise StratoptError(f"--order must be >= 1, got {order}")
    spec = load_problem(problem)
    system, warnings = build_system(spec)
    for w in warnings:
        err_console.print(f"warning: {w}", markup=False)
    x0 = _parse_point(at, system.state_names)
    out = console.print
    out(f"[bold]{system.name}[/bold]  ({problem})")
    out(f"states: {', '.join(system.state_names)}   inputs: {', '.join(system.input_names)}")
    if system.parameters:
        out("parameters: " + ", ".join(f"{k} = {v:g}" for k, v in system.parameters.items()))
    out("")
    for name, st in system.strata.items():
        contacts = ", ".join(sorted(st.contacts)) or "none"
        out(f"[bold]stratum {name}[/bold] (contacts: {contacts})")
        offs = {mo.input_index: mo for mo in system.moving_off(name)}
        for j in st.active_inputs():
            kind = f"moving-off ({offs[j].contact})" if j in offs else "moving-on"
            out(
                f"  {system.inputs[j]}: {format_as_derivation(st.input_fields[j], system.states)}"
                f"   [{kind}]",
                markup=False,
            )
    out("")
    bottom = system.bottom_stratum(x0)
    bsys, gens = system.bottom_system(bottom)
    out(f"[bold]bottom stratum at x0[/bold]: {bottom}   x0 = {x0.tolist()}")
    out("bottom stratified system (generators and the strata realising them):")
    for i, g in enumerate(gens):
        where = ", ".join(f"{r.stratum}:{system.inputs[r.input_index]}" for r in g.realisations)
        out(
            f"  {i + 1} = {format_as_derivation(g.field, system.states)}   on {where}", markup=False
        )
    out("")
    out(f"[bold]P. Hall brackets up to order {order}[/bold] (\\[f,g] = Dg f - Df g):")
    fields = bsys.bracket_fields(order)
    basis = bsys.hall_basis(order)
    zero = []
    for i, f in enumerate(fields):
        if basis[i].degree == 1:
            continue
        if is_zero_field(f, system.states, system.parameters):
            zero.append(basis[i].name)
        else:
            out(f"  {basis[i].name} = {format_as_derivation(f, system.states)}", markup=False)
    if zero:
        out(f"  identically zero: {', '.join(zero)}", markup=False)
    space = system.tangent_space(bottom, x0)
    larc = bsys.larc(x0, order, space)
    out(
        f"rank of the bracket distribution on {bottom} by order: {larc.ranks} "
        f"(required {larc.required})"
    )
    if larc.controllable:
        chosen = bsys.choose_elements(x0, order, space)
        out(
            f"extended system (LS): {', '.join(basis[i].name for i in chosen)}  "
            f"(spans at order {larc.spanning_order})",
            markup=False,
        )
        values = bsys.evaluate_fields(x0, order, chosen)
        gens = [i for i in chosen if basis[i].degree == 1]
        rank_gens = numerical_rank(values[:, : len(gens)])
        out(f"  the generators span {rank_gens} of {larc.required} directions at x0", markup=False)
        for pos, i in enumerate(chosen[len(gens) :], start=len(gens)):
            r_before = numerical_rank(values[:, :pos])
            out(
                f"  added {basis[i].name}: rank {r_before} -> {r_before + 1} "
                f"(the first P. Hall bracket, in basis order, outside the span so far)",
                markup=False,
            )
    else:
        out(f"NOT spanning up to order {order}; missing: {'; '.join(larc.missing)}", markup=False)
    step = bsys.nilpotency_step(order)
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
        if not rep.controllable:
            raise typer.Exit(3)
    elif not larc.controllable:
        raise typer.Exit(3)


@app.command()
@_guard
def simulate(
    plan_file: Annotated[Path, typer.Argument(help="A plan.json written by solve.")],
    problem: Annotated[
        Path | None, typer.Option("--problem", help="Problem YAML (default: the plan's own).")
    ] = None,
    tolerance: Annotated[float, typer.Option(help="Allowed gap to the plan's reached points.")] = (
        RESIMULATION_TOLERANCE
    ),
) -> None:
    """Re-simulate a plan with SciPy DOP853 (rtol 1e-12) and the hybrid checks.

    Example: stratopt simulate results/unicycle/plan.json
    """
    from stratopt.pipeline import load_system
    from stratopt.planning.plan import Plan
    from stratopt.simulate import HybridSimulator

    plan = Plan.load(plan_file)
    problem_path = problem or (plan_file.parent / plan.problem)
    system, _ = load_system(problem_path)
    if list(system.state_names) != plan.state_names or list(system.input_names) != plan.input_names:
        raise StratoptError(f"{plan_file}: state or input names differ from {problem_path}")
    sim = HybridSimulator(system).run(plan.x0, plan.segments)
    gaps = [
        float(np.max(np.abs(sim.boundary_states[w.segment_end] - np.array(r))))
        for w, r in zip(plan.waypoints, plan.reached, strict=True)
    ]
    errors = [
        float(np.linalg.norm(sim.boundary_states[w.segment_end] - np.array(w.state)))
        for w in plan.waypoints
    ]
    end_error = errors[-1] if errors else 0.0
    console.print(
        f"{plan.name}: {len(plan.segments)} segments; end-point error {end_error:.3e}; "
        f"max error at waypoints {max(errors, default=0):.3e}; "
        f"max gap to the plan's reached points {max(gaps, default=0):.3e}",
        markup=False,
    )
    for v in sim.violations[:10]:
        err_console.print(f"hybrid check: {v}", markup=False)
    if sim.violations or max(gaps, default=0.0) > tolerance:
        raise typer.Exit(EXIT_CHECK_FAILED)


@app.command()
@_guard
def compare(
    config: Annotated[Path, typer.Argument(help="Run config with a compare: section.")],
    output: Annotated[
        Path | None, typer.Option("--output", "-o", help="Default results/compare/<name>.")
    ] = None,
    goals: Annotated[int | None, typer.Option(help="Override compare.goals.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Solve a seeded batch of goals with every method side by side; write report.md and a PNG.

    Example: stratopt compare configs/compare/unicycle.yaml
    """
    from stratopt.compare.report import plot, write_report
    from stratopt.compare.runner import run_comparison
    from stratopt.config import load_run
    from stratopt.io import atomic_directory, write_text_atomic
    from stratopt.pipeline import build_system

    run = load_run(config)
    if goals is not None:
        if goals < 1:
            raise StratoptError(f"--goals must be >= 1, got {goals}")
        run = dataclasses.replace(run, compare=run.compare.model_copy(update={"goals": goals}))
    system, _ = build_system(run.problem)
    out_dir = Path(output) if output else Path("results") / "compare" / run.name

    def progress(i: int, n: int) -> None:
        if not quiet:
            err_console.print(f"goal {i}/{n}", markup=False)

    cmp = run_comparison(run, system, progress)
    with atomic_directory(out_dir) as tmp:
        text = write_report(cmp, tmp)
        plot(cmp, tmp / "comparison.png")
        write_text_atomic(tmp / "report.md", text)
    if not quiet:
        console.print(text, markup=False)


@app.command()
@_guard
def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep YAML (see configs/sweeps/).")],
    scheduler: Annotated[
        str | None,
        typer.Option(help="Dask scheduler address (tcp://host:8786); local processes if absent."),
    ] = None,
    workers: Annotated[int | None, typer.Option(help="Local worker processes.")] = None,
    output: Annotated[Path | None, typer.Option("--output", "-o", help="Output directory.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Run every case of a parameter sweep (resumable: finished cases are skipped).

    Example: stratopt sweep configs/sweeps/unicycle_order_goals.yaml --workers 2
    """
    from stratopt.sweep import run_sweep

    if workers is not None and workers < 1:
        raise StratoptError(f"--workers must be >= 1, got {workers}")

    def progress(done: int, total: int, row) -> None:
        if not quiet:
            err_console.print(f"case {done}/{total}: {row.case_id} {row.status}", markup=False)

    result = run_sweep(
        sweep_file, scheduler=scheduler, workers=workers, progress=progress, output=output
    )
    if not quiet:
        console.print(result.message, markup=False)
        console.print(f"table: {result.table_path}", markup=False)
    if result.exit_code:
        raise typer.Exit(result.exit_code)


def main() -> None:
    """Console entry point."""
    try:
        app()
    except SystemExit:
        raise
    except BaseException as exc:  # noqa: BLE001 - last line of defence
        err_console.print(f"error: {exc}", markup=False)
        sys.exit(EXIT_INTERNAL)
