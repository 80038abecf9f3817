"""Markdown report and figure of a :class:`~stratopt.compare.runner.Comparison`."""

from __future__ import annotations

import csv
import io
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
from stratopt.io import write_text_atomic

ITERATION_TARGET = 0.5
"""Target: warm-started median IPOPT iterations at most this fraction of the best cold start's."""
OBJECTIVE_TARGET = 0.95
"""Target: fraction of goals where the warm start's objective is no worse than the best cold one."""
GAP_TARGET = 0.02
"""Target: optimality gap of the warm-started refinement against the dense reference ..."""
GAP_SHARE = 0.9
"""... on at least this fraction of the goals."""
MOTION_GAP_TARGET = 0.05
"""Target: the minimum-time motion within this of the dense reference (``motion_reference``) ..."""
MOTION_GAP_SHARE = 0.9
"""... on at least this fraction of the goals."""
EFFORT_SLACK = 1e-9
"""Relative slack of "refined effort no worse than ls_iterated's" (rounding of the effort sums)."""
CSV_NAME = "results.csv"
"""Per-goal results written beside report.md."""
CSV_COLUMNS = (
    "goal",
    "variant",
    "objective_value",
    "gap",
    "total_time",
    "segments",
    "resimulated_error",
    "iterations",
    "wall_time",
    "success",
    "status",
)


def _variants(cmp: Comparison) -> list[str]:
    seen: list[str] = []
    for r in cmp.results:
        if r.variant not in seen:
            seen.append(r.variant)
    return seen


def _fmt(v: float) -> str:
    return "inf" if not np.isfinite(v) else f"{v:.2e}"


def _med(values) -> str:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return f"{np.median(v):.4g}" if v else "-"


def table(cmp: Comparison) -> list[str]:
    rows = [
        "| variant | success | max error | median iterations | wall s median [p10, p90] "
        "| IPOPT solve s median | median objective | gap median [worst] | median total time "
        "| median segments | median switches |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in _variants(cmp):
        rs = cmp.of(v)
        ok = sum(r.success for r in rs)
        its = [r.iterations for r in rs if r.iterations is not None]
        walls = np.array([r.wall_time for r in rs])
        eff = [r.value for r in rs if np.isfinite(r.value)]
        solves = [r.solve_time for r in rs if r.solve_time is not None]
        solve_txt = f"{np.median(solves):.3f}" if solves else "-"
        rows.append(
            f"| {v} | {ok}/{len(rs)} ({100 * ok / len(rs):.0f} %) | {_fmt(max(r.error for r in rs))} "
            f"| {np.median(its) if its else float('nan'):.0f} "
            f"| {np.median(walls):.3f} [{np.percentile(walls, 10):.3f}, {np.percentile(walls, 90):.3f}] "
            f"| {solve_txt} | {np.median(eff) if eff else float('nan'):.4g} "
            f"| {_gap_text(rs)} | {_med([r.total_time for r in rs])} "
            f"| {_med([r.segments for r in rs])} | {np.median([r.switches for r in rs]):.0f} |"
        )
    return rows


def _gap_text(rs) -> str:
    gaps = [r.gap for r in rs if r.gap is not None]
    if not gaps:
        return "-"
    return f"{100 * np.median(gaps):.2f} % [{100 * max(gaps):.2f} %]"


def reference_targets(cmp: Comparison) -> list[str]:
    """The effort targets against the dense reference and ls_iterated, and the time targets."""
    lines = []
    warm = cmp.of("refine_warm")
    n = len(warm)
    refs = {r.goal: r for r in cmp.of("reference")}
    if refs:
        solved = sum(r.success for r in refs.values())
        gaps = [r.gap for r in warm if r.gap is not None]
        within = sum(g <= GAP_TARGET for g in gaps)
        lines.append(
            f"- Dense reference ({cmp.reference_intervals} intervals, multistart) found on "
            f"{solved}/{n} goals."
        )
        if gaps:
            lines.append(
                f"- Optimality gap of `refine_warm` ({cmp.objective}) against the reference: "
                f"median {100 * np.median(gaps):.2f} %, worst {100 * max(gaps):.2f} %, within "
                f"{100 * GAP_TARGET:.0f} % on {within}/{n} goals; target at least "
                f"{100 * GAP_SHARE:.0f} %: **{'met' if within >= GAP_SHARE * n else 'NOT met'}**."
            )
    iterated = {r.goal: r for r in cmp.of("ls_iterated")} if cmp.objective == "effort" else {}
    worse = [
        (r.goal, r.value, iterated[r.goal].value)
        for r in warm
        if r.goal in iterated
        and iterated[r.goal].success
        and not (r.success and r.value <= iterated[r.goal].value * (1 + EFFORT_SLACK))
    ]
    if iterated:  # effort: the refined plan against the LS plan it started from
        lines.append(
            f"- Refined effort no worse than `ls_iterated`'s on {n - len(worse)}/{n} goals: "
            f"**{'met' if not worse else 'NOT met'}**"
            + ("." if not worse else f" (goals {', '.join(str(w[0]) for w in worse[:10])}).")
        )
    base = {r.goal: r for r in cmp.of("ls_toppra")}
    timed = cmp.of("refine_time")
    if timed:
        ratios = [r.total_time / base[r.goal].total_time for r in timed if r.goal in base]
        longer = [r.goal for r, q in zip(timed, ratios, strict=True) if q > 1 + EFFORT_SLACK]
        kept = sum(r.status.startswith("kept") for r in timed)
        lines.append(
            f"- Objective `time`: TOPPRA duration of the time-refined plan over the TOPPRA "
            f"retiming of the LS plan: median {np.median(ratios):.3f}, best {min(ratios):.3f}, "
            f"worst {max(ratios):.3f}; no longer on {len(timed) - len(longer)}/{len(timed)} goals: "
            f"**{'met' if not longer else 'NOT met'}** ({kept} goal{'' if kept == 1 else 's'} kept "
            "the LS plan because the time NLP did not converge or its plan was not exact)."
        )
    lines += motion_targets(cmp)
    return lines


def motion_targets(cmp: Comparison) -> list[str]:
    """The minimum-time motion (``motion``) against its dense reference and against
    ``ls_toppra``: convergence, the gap ``motion / motion_reference - 1`` (a goal where either
    failed counts as missed) and "never slower than the TOPPRA retiming of the LS plan"."""
    motion = cmp.of("motion")
    if not motion:
        return []
    n = len(motion)
    refs = {r.goal: r for r in cmp.of("motion_reference")}
    toppra = {r.goal: r for r in cmp.of("ls_toppra")}
    ok = sum(r.success for r in motion)
    lines = [
        f"- Minimum-time motion (`motion`, multiple shooting at its default options) converged "
        f"on {ok}/{n} goals; its dense collocation reference (`motion_reference`) on "
        f"{sum(r.success for r in refs.values())}/{n}. The reference is validated by an "
        "independent formulation (tests/test_motion_reference.py: the collocation at two "
        "densities and the shooting at 64 intervals per phase agree to 1e-3 relative on seeded "
        "unicycle, kinematic-car and hexapod goals)."
    ]
    gaps = [r.gap for r in motion if r.gap is not None]
    if gaps:
        within = sum(g <= MOTION_GAP_TARGET for g in gaps)
        lines.append(
            f"- Gap `motion / motion_reference - 1`: median {100 * np.median(gaps):.2f} %, worst "
            f"{100 * max(gaps):.2f} %, best {100 * min(gaps):.2f} %; within "
            f"{100 * MOTION_GAP_TARGET:.0f} % on {within}/{n} goals; target at least "
            f"{100 * MOTION_GAP_SHARE:.0f} %: "
            f"**{'met' if within >= MOTION_GAP_SHARE * n else 'NOT met'}**."
        )
    pairs = [(r, toppra[r.goal]) for r in motion if r.goal in toppra]
    if pairs:
        ratios = [m.total_time / t.total_time for m, t in pairs if m.success]
        slower = [m.goal for m, t in pairs if m.success and m.total_time > t.total_time]
        failed = [m.goal for m, _ in pairs if not m.success]
        text = (
            f"- `motion` over `ls_toppra` (TOPPRA retiming of the same LS plan): median "
            f"{np.median(ratios):.3f}, worst {max(ratios):.3f}; "
            if ratios
            else "- `motion` over `ls_toppra`: no converged motion; "
        )
        lines.append(
            text
            + f"no slower on {len(ratios) - len(slower)}/{len(pairs)} goals"
            + (f" (failed on goals {', '.join(map(str, failed[:10]))})" if failed else "")
            + f": **{'met' if not slower and not failed else 'NOT met'}**."
        )
    outside = [r.goal for r in motion if "outside the comparison's state bounds" in r.status]
    if outside:
        lines.append(
            f"- `motion` leaves the comparison's state bounds on {len(outside)}/{n} goals "
            f"(goals {', '.join(map(str, outside[:10]))})."
        )
    return lines


def paired_timing(cmp: Comparison, cold: str) -> str:
    """Warm against cold start ``cold`` goal by goal: the goals where the warm start took fewer
    (more) IPOPT iterations and less wall time, and the median of the per-goal wall-time ratio."""
    colds = {r.goal: r for r in cmp.of(f"cold_{cold}")}
    pairs = [(w, colds[w.goal]) for w in cmp.of("refine_warm") if w.goal in colds]
    fewer = sum(w.iterations < c.iterations for w, c in pairs)
    more = sum(w.iterations > c.iterations for w, c in pairs)
    faster = sum(w.wall_time < c.wall_time for w, c in pairs)
    ratio = float(np.median([w.wall_time / c.wall_time for w, c in pairs]))
    mean_w = float(np.mean([w.iterations for w, _ in pairs]))
    mean_c = float(np.mean([c.iterations for _, c in pairs]))
    return (
        f"Goal by goal against `cold_{cold}`: fewer IPOPT iterations on {fewer} goals, more on "
        f"{more} (mean {mean_w:.1f} vs {mean_c:.1f}); less wall time on {faster}/{len(pairs)} "
        f"goals, median ratio warm / cold {ratio:.3f}."
    )


def csv_text(cmp: Comparison) -> str:
    """One row per goal and variant (:data:`CSV_COLUMNS`)."""

    def cell(v) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return repr(v) if np.isfinite(v) else ("inf" if v > 0 else "nan")
        return str(v)

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")  # quotes a status text with commas
    writer.writerow(CSV_COLUMNS)
    for r in cmp.results:
        row = (
            r.goal,
            r.variant,
            float(r.value),
            r.gap,
            float(r.total_time),
            r.segments,
            float(r.error),
            r.iterations,
            float(r.wall_time),
            bool(r.success),
            r.status,
        )
        writer.writerow([cell(v) for v in row])
    return buffer.getvalue()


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
        f"{best_cold:.0f}; target at most half: **{verdict}**."
    )
    # every warm and cold row is counted from the goal (LS planning, NLP build, guess, IPOPT,
    # re-simulation: stratopt.compare.runner)
    walls = {c: float(np.median([r.wall_time for r in cmp.of(f"cold_{c}")])) for c in COLD_STARTS}
    fastest = min(walls, key=walls.get)
    med_wall = float(np.median([r.wall_time for r in warm]))
    runs = (
        f"; each the fastest of {cmp.timing_repeats} runs per goal"
        if cmp.timing_repeats > 1
        else ""
    )
    lines.append(
        f"- Median wall time: warm {med_wall:.3f} s vs the fastest cold start ({fastest}) "
        f"{walls[fastest]:.3f} s, both from the goal (LS planning, NLP build, guess, IPOPT and "
        f"re-simulation{runs}): **{'met' if med_wall <= walls[fastest] else 'NOT met'}**."
    )
    lines.append("  " + paired_timing(cmp, fastest))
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
    """Return the report text (the caller writes it, atomically, with the figure); writes the
    per-goal CSV :data:`CSV_NAME` into ``directory``."""
    write_text_atomic(Path(directory) / CSV_NAME, csv_text(cmp))
    versions = ", ".join(f"{p} {version(p)}" for p in ("casadi", "numpy", "scipy", "sympy"))
    lines = [
        f"# Comparison: {cmp.name}",
        "",
        f"{len(cmp.goals)} seeded goals; every result re-simulated with SciPy DOP853 (rtol 1e-12); "
        f"success means a re-simulated end point within {SUCCESS_ERROR:g} of the goal.",
        "",
        f"Objective: `{cmp.objective}` at the LS plan's total time (the warm start is `ls_iterated` "
        "where it converged, else the step-rule plan). The cold starts (`cold_*`) solve the same "
        "NLP as `refine_warm`: the same stratum sequence and segment structure, "
        f"{cmp.intervals_per_segment} piecewise-constant intervals per segment. "
        + (
            "`reference` is the dense multistart optimum on the same stratum sequence and total "
            f"time ({cmp.reference_intervals} intervals); gap = objective / reference - 1. "
            if cmp.reference_intervals
            else ""
        )
        + "`ls_toppra` and "
        "`refine_time` are total times: the TOPPRA time-optimal retiming of the LS plan and of the "
        "plan refined for objective `time`. "
        + (
            "`motion` is the minimum-time motion of the LS plan (multiple shooting, inputs "
            "continuous and piecewise linear, at rest only at the two ends and where an input "
            "stops acting; its total time), `motion_reference` the same problem by a dense "
            "Hermite-Simpson collocation (gap = motion / motion_reference - 1); both hold the "
            "comparison's state bounds, where it has any. "
            if cmp.of("motion")
            else ""
        )
        + "Choosing the stratum sequence, the gait, is what the "
        "symbolic planner adds; the peers have none.",
        "",
        *table(cmp),
        "",
        "## Targets",
        "",
        *reference_targets(cmp),
        *targets(cmp),
        *(["", *cmp.notes] if cmp.notes else []),
        "",
        f"Per-goal results: [{CSV_NAME}]({CSV_NAME}) ({', '.join(CSV_COLUMNS)}).",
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
