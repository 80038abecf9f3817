"""Markdown report and figure of a :class:`~stratopt.compare.runner.Comparison`."""

from __future__ import annotations

import platform
from importlib.metadata import version
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from stratopt.compare.runner import (
    COLD_STARTS,
    OBJECTIVE_SLACK,
    SUCCESS_ERROR,
    Comparison,
)

ITERATION_TARGET = 0.5
"""Target: warm-started median IPOPT iterations at most this fraction of the best cold start's."""
OBJECTIVE_TARGET = 0.95
"""Target: fraction of goals where the warm start's objective is no worse than the best cold one."""


def _variants(cmp: Comparison) -> list[str]:
    seen: list[str] = []
    for r in cmp.results:
        if r.variant not in seen:
            seen.append(r.variant)
    return seen


def _fmt(v: float) -> str:
    return "inf" if not np.isfinite(v) else f"{v:.2e}"


def table(cmp: Comparison) -> list[str]:
    rows = [
        "| variant | success | max error | median iterations | wall s median [p10, p90] "
        "| IPOPT solve s median | median effort | median switches |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in _variants(cmp):
        rs = cmp.of(v)
        ok = sum(r.success for r in rs)
        its = [r.iterations for r in rs if r.iterations is not None]
        walls = np.array([r.wall_time for r in rs])
        eff = [r.effort for r in rs if np.isfinite(r.effort)]
        solves = [r.solve_time for r in rs if r.solve_time is not None]
        solve_txt = f"{np.median(solves):.3f}" if solves else "-"
        rows.append(
            f"| {v} | {ok}/{len(rs)} ({100 * ok / len(rs):.0f} %) | {_fmt(max(r.error for r in rs))} "
            f"| {np.median(its) if its else float('nan'):.0f} "
            f"| {np.median(walls):.3f} [{np.percentile(walls, 10):.3f}, {np.percentile(walls, 90):.3f}] "
            f"| {solve_txt} | {np.median(eff) if eff else float('nan'):.3g} "
            f"| {np.median([r.switches for r in rs]):.0f} |"
        )
    return rows


def targets(cmp: Comparison) -> list[str]:
    warm = cmp.of("refine_warm")
    n = len(warm)
    lines = []
    ok = sum(r.success for r in warm)
    lines.append(
        f"- Warm-started refinement meets the end point to {SUCCESS_ERROR:g} on {ok}/{n} goals: "
        f"**{'met' if ok == n else 'NOT met'}**."
    )
    med_warm = float(np.median([r.iterations for r in warm]))
    # the best cold start: the most successes, then the fewest median iterations on its successes
    ranking = []
    for c in COLD_STARTS:
        rs = cmp.of(f"cold_{c}")
        its = [r.iterations for r in rs if r.success]
        ranking.append((-len(its), float(np.median(its)) if its else float("inf"), c))
    _, best_cold, best_name = min(ranking)
    verdict = "met" if med_warm <= ITERATION_TARGET * best_cold else "NOT met"
    lines.append(
        f"- Median IPOPT iterations: warm {med_warm:.0f} vs best cold start ({best_name}) "
        f"{best_cold:.0f}; target at most half: **{verdict}** (the warm start's wall time includes "
        f"the LS planning and the NLP build)."
    )
    better, worse = 0, []
    for k, w in enumerate(warm):
        colds = [
            r.objective
            for c in COLD_STARTS
            for r in cmp.of(f"cold_{c}")
            if r.goal == k and r.success and r.objective is not None
        ]
        if not colds:
            better += int(w.success)
            continue
        best = min(colds)
        if (
            w.success
            and w.objective is not None
            and w.objective <= best * (1 + OBJECTIVE_SLACK) + 1e-12
        ):
            better += 1
        else:
            worse.append((k, w.objective, best))
    frac = better / n
    lines.append(
        f"- Objective no worse than the best successful cold start on {better}/{n} goals "
        f"({100 * frac:.0f} %); target {100 * OBJECTIVE_TARGET:.0f} %: "
        f"**{'met' if frac >= OBJECTIVE_TARGET else 'NOT met'}**."
    )
    if worse:
        lines.append("  Goals where a cold start found a better optimum (warm, best cold):")
        for k, wo, bo in worse[:20]:
            lines.append(f"  - goal {k}: {wo if wo is None else f'{wo:.6g}'} vs {bo:.6g}")
    peers = [r for r in cmp.results if r.variant.startswith("peer:")]
    if peers:
        claimed = sum(bool(r.reported_success) for r in peers)
        errs = [r.error for r in peers if np.isfinite(r.error)]
        lines.append(
            f"- Peer `{peers[0].variant[5:]}` reports success on {claimed}/{len(peers)} goals; "
            f"its re-simulated end-point error has median {np.median(errs) if errs else float('nan'):.2e} "
            f"(success here needs {SUCCESS_ERROR:g}: a discretised peer is judged by the true model)."
        )
    for c in COLD_STARTS:
        rs = cmp.of(f"cold_{c}")
        fails = [r for r in rs if not r.success]
        if fails:
            kinds = sorted({r.status for r in fails})
            lines.append(
                f"- Cold start `{c}` failed on {len(fails)}/{len(rs)} goals ({', '.join(kinds)})."
            )
        else:
            lines.append(f"- Cold start `{c}` succeeded on every goal.")
    return lines


def write_report(cmp: Comparison, directory: Path) -> str:
    """Return the report text; the caller writes it (atomically) with the figure."""
    versions = ", ".join(f"{p} {version(p)}" for p in ("casadi", "numpy", "scipy", "sympy"))
    lines = [
        f"# Comparison: {cmp.name}",
        "",
        f"{len(cmp.goals)} seeded goals; every result re-simulated with SciPy DOP853 (rtol 1e-12); "
        f"success means a re-simulated end point within {SUCCESS_ERROR:g} of the goal.",
        "",
        "The cold starts (`cold_*`) solve the same NLP as `refine_warm`: the same stratum sequence "
        "and segment structure (taken from the LS step-rule plan), the same objective "
        f"(`{cmp.objective}`), {cmp.intervals_per_segment} piecewise-constant intervals per segment. "
        "Choosing that sequence, the gait, is what the symbolic planner adds; the peers have none.",
        "",
        *table(cmp),
        "",
        "## Targets",
        "",
        *targets(cmp),
        "",
        f"Machine: {platform.machine()}, {platform.system()}, Python {platform.python_version()}; "
        f"{versions}.",
        "",
        "![comparison](comparison.png)",
        "",
    ]
    return "\n".join(lines)


def plot(cmp: Comparison, path: Path) -> None:
    names = _variants(cmp)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), dpi=100)
    walls = [[r.wall_time for r in cmp.of(v)] for v in names]
    axes[0].boxplot(walls, tick_labels=names, vert=True)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("wall time per goal [s]")
    axes[0].tick_params(axis="x", rotation=60)
    errs = [
        [max(r.error, 1e-16) if np.isfinite(r.error) else 1e3 for r in cmp.of(v)] for v in names
    ]
    axes[1].boxplot(errs, tick_labels=names, vert=True)
    axes[1].axhline(SUCCESS_ERROR, color="tab:red", lw=0.8, ls="--", label="success threshold")
    axes[1].set_yscale("log")
    axes[1].set_ylabel("re-simulated end-point error")
    axes[1].tick_params(axis="x", rotation=60)
    axes[1].legend(fontsize=8)
    fig.suptitle(f"{cmp.name}: {len(cmp.goals)} goals")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
