"""Markdown summary of one run (``report.md``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def run_report(outcome, figures: Sequence[str] | None = None) -> str:
    """The run's report: status, per-point errors and iterations, the model's equations, the P.
    Hall elements and brackets used, the formal ODE, the gait, the timing and the figures.

    Parameters
    ----------
    outcome : stratopt.pipeline.SolveOutcome
    figures : sequence of str, optional
        Figure files in the run directory to embed (default ``path.png``, and ``gait.png`` for
        stratified problems).
    """
    from stratopt.report.model import (
        arrival_table,
        brackets_markdown,
        formal_ode_markdown,
        gait_markdown,
        model_markdown,
        objective_markdown,
    )

    plan = outcome.plan
    lines = [f"# {plan.name}", "", f"Status: **{plan.status}** - {plan.message}", ""]
    lines += [
        f"- problem: `{plan.problem}`",
        f"- bottom stratum: `{outcome.bottom}`; generators: "
        + ", ".join(f"`{i + 1} = {g}`" for i, g in enumerate(outcome.generator_names)),
        f"- extended system at the start (P. Hall elements): {', '.join(outcome.elements)}",
        f"- segments: {len(plan.segments)}, total duration {outcome.duration:.6g} s"
        + (
            f" (retimed; planned {plan.duration:.6g} s)"
            if outcome.duration != plan.duration
            else ""
        )
        + ", "
        f"stratum switches {plan.info.get('switches', 0)}",
        f"- independent re-simulation (DOP853, rtol 1e-12) vs planner: max gap "
        f"{plan.info.get('resimulation_gap', float('nan')):.3g}",
        *_limits_line(outcome),
        *_constraints_line(outcome),
        "",
        "| # | kind | error | LS iterations | error per iteration |",
        "|---|---|---|---|---|",
    ]
    for k, (w, e, it) in enumerate(
        zip(plan.waypoints, plan.errors, plan.info.get("iteration_errors", []), strict=False)
    ):
        seq = ", ".join(f"{v:.2e}" for v in it)
        lines.append(f"| {k + 1} | {w.kind} | {e:.3e} | {len(it) - 1} | {seq} |")
    described = [
        e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"
    ]
    if described:
        lines += [
            "",
            f"Described points: mean error {float(np.mean(described)):.3e}, "
            f"max {float(np.max(described)):.3e}.",
        ]
    if outcome.warnings:
        lines += ["", "Warnings:", *[f"- {w}" for w in outcome.warnings]]
    lines.append("")
    contacts_of = {n: st.contacts for n, st in outcome.system.strata.items()}
    lines += _cached_symbolic_sections(
        outcome,
        lambda: [
            *model_markdown(outcome.system),
            *brackets_markdown(outcome),
            *formal_ode_markdown(outcome),
        ],
    )
    lines += objective_markdown(plan)
    if outcome.system.contacts:
        lines += gait_markdown(plan, contacts_of)
    if outcome.retiming is None:
        lines += arrival_table(plan, outcome.simulation.times)
    if figures is None:
        figures = ["path.png", *(["gait.png"] if outcome.system.contacts else [])]
    lines += ["## Figures", ""]
    for name in figures:
        lines += [f"![{name}]({name})", ""]
    return "\n".join(lines)


def _limits_line(outcome) -> list[str]:
    """The verdict of the timing against the problem's limits, when they were checked."""
    verdict = outcome.limits_verdict()
    if verdict.verdict == "not_checked":
        return []
    if verdict.verdict == "holds":
        return ["- actuator limits: every limit holds (section Timing under actuator limits)"]
    return [f"- actuator limits: **violated**: {verdict.message}"]


def _constraints_line(outcome) -> list[str]:
    """The dense check of the run's constraints (and its cost terms), when it has any."""
    check = getattr(outcome, "constraints", None)
    if check is None:
        return []
    head = "**violated**: " if check.violated else ""
    costs = "".join(f"; cost {name} = {value:.6g}" for name, value in check.costs.items())
    lows = ", ".join(f"min {name}: {value:.3g}" for name, value in check.minimum.items())
    return [f"- constraints: {head}{check.message()}" + (f" ({lows})" if lows else "") + costs]


def _cached_symbolic_sections(outcome, build) -> list[str]:
    """The model, bracket and formal-ODE sections (SymPy simplification and printing), from the
    disk cache when the same model, bottom stratum, order and elements were reported before."""
    from pathlib import Path

    from stratopt import cache
    from stratopt.report import model

    fingerprint = getattr(outcome.system, "fingerprint", None)
    if fingerprint is None:
        return build()
    payload = "\n".join(
        [
            fingerprint(),
            repr([getattr(st, "description", None) for st in outcome.system.strata.values()]),
            f"bottom={outcome.bottom!r} order={outcome.plan.info.get('order')!r}",
            f"elements={list(outcome.elements)!r} generators={list(outcome.generator_names)!r}",
            cache.source_digest(Path(model.__file__), Path(__file__)),
        ]
    )
    return list(cache.cached("report_sections", payload, build))


def summary_table(outcomes) -> str:
    """Markdown table over several runs: errors at the described points, sizes, times."""
    lines = [
        "# Runs",
        "",
        "Errors are Euclidean distances between the described point and the state reached there,",
        "from the planner; every plan was re-simulated independently (DOP853, rtol 1e-12), and the",
        "last column is the largest gap between the two.",
        "",
        "| run | status | step rule | distance correction | LS iterations max | described | inserted "
        "| mean error | max error | segments | switches | duration | planning s | re-sim gap |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for o in outcomes:
        plan = o.plan
        described = [
            e for w, e in zip(plan.waypoints, plan.errors, strict=True) if w.kind == "described"
        ]
        inserted = sum(1 for w in plan.waypoints if w.kind != "described")
        lines.append(
            f"| {plan.name} | {plan.status} | {plan.info['step_rule']} | "
            f"{plan.info['distance_correction']} | {max(plan.info['iterations'], default=0)} | "
            f"{len(described)} | {inserted} | {float(np.mean(described)):.3e} | "
            f"{float(np.max(described)):.3e} | {len(plan.segments)} | {plan.info['switches']} | "
            f"{plan.duration:.4g} | {o.timings.get('planning', float('nan')):.2f} | "
            f"{plan.info['resimulation_gap']:.1e} |"
        )
    return "\n".join(lines) + "\n"
