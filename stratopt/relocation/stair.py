"""Outputs of a multi-surface relocation run (model A): ``stratopt solve configs/stair_climb.yaml``.

:func:`run_stair` (issue 6, demo a) plans a run such as ``configs/stair_climb.yaml`` (both fingers
start on the ground and end on the stair). It writes ``plan.json`` (the plan contract: segments ``{stratum, duration, u}``),
``side_view.png`` (terrain, tips' and body's paths), ``strata.png`` (the strata sequence as in the
paper's Fig. 6) and ``report.md`` (every decision, the surface estimates against the true
geometry, the re-simulation checks).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from stratopt.config.relocation import RelocationRun, load_relocation_run
from stratopt.errors import StratoptError
from stratopt.io import atomic_directory, dumps_json, finite_or_none, write_text_atomic
from stratopt.manipulation.check import PlanCheck, check_plan
from stratopt.manipulation.figures import plot_side_view, plot_strata_sequence, strata_runs
from stratopt.manipulation.model import display_label
from stratopt.manipulation.planner import PROGRESS_STEP, RelocationPlanner, RelocationResult
from stratopt.plan import Plan, PlanWaypoint
from stratopt.relocation.outcome import RelocationOutcome
from stratopt.relocation.postprocess import STATUS_REFINE_FAILED, postprocess_relocation
from stratopt.report.html import figure_section, write_html_report
from stratopt.report.progress import (
    STEP_RESIMULATION,
    STEP_SETUP,
    ProgressCallback,
    step_done,
    step_started,
)

TRUTH_PARAMETERS = {"stair": {"height_1": None, "height_2": "H", "edge": "x_s"}}
"""Parameters of the true geometry the estimates are compared with."""


def _truth(run: RelocationRun) -> dict[str, dict[str, float]]:
    """True height (Z where the level vanishes at the domain's interior) and edge per surface."""
    m = run.model
    out = {}
    for s in m.surfaces:
        # horizontal surfaces: level = Z - h
        h = -m.surface_level(s.name, (0.0, 0.0))
        out[s.name] = {"height": h}
    with contextlib.suppress(StratoptError):
        out["edge"] = {"X": m.parameter("x_s")}
    return out


def _true_normal(run: RelocationRun, surface: str) -> np.ndarray:
    """Unit gradient of the surface's level in ``(X, Z)`` (the upward normal of a plane)."""
    import sympy as sp

    from stratopt.manipulation.model import TIP_X, TIP_Z

    level = run.model.surface(surface).level.subs(run.model.parameters)
    g = np.array([float(sp.diff(level, v).subs({TIP_X: 0, TIP_Z: 0})) for v in (TIP_X, TIP_Z)])
    return g / np.linalg.norm(g)


def _plan(run: RelocationRun, result: RelocationResult, check: PlanCheck, problem_rel: str) -> Plan:
    sim = check.simulation
    stages = [d for d in result.decisions if d.kind in ("relocated", "palm", "stop")]
    waypoints, reached, errors = [], [], []
    for i, d in enumerate(stages):
        k = min(d.segment_end, len(sim.boundary_states) - 1)
        waypoints.append(PlanWaypoint(sim.boundary_states[k].tolist(), None, d.kind, i, k))
        reached.append(sim.boundary_states[k].tolist())
        errors.append(0.0)
    return Plan(
        name=run.name,
        problem=problem_rel,
        state_names=[str(s) for s in run.model.states],
        input_names=[str(u) for u in run.model.inputs],
        x0=run.start.tolist(),
        segments=result.segments,
        waypoints=waypoints,
        reached=reached,
        errors=errors,
        status=result.status,
        message=result.message,
        info={
            "algorithm": "finger relocation (paper section 5, steps 1-6)",
            "check": {
                "status": check.status,
                "max_slip": check.max_slip,
                "min_clearance": finite_or_none(check.min_clearance),
                # no relocation transfer (a plan that stops before one): null, not infinity
                "min_relocation_clearance": finite_or_none(check.min_relocation_clearance),
                "worst_limit": [check.worst_limit[0], finite_or_none(check.worst_limit[1])],
                "violations": check.violations,
            },
            **result.to_dict(),
        },
    )


def _report(run: RelocationRun, result: RelocationResult, check: PlanCheck) -> str:
    truth = _truth(run)
    lines = [
        f"# {run.name}: finger relocation (paper section 5)",
        "",
        f"Problem `{run.problem_path.name}`, run `{run.path.name if run.path else run.name}`. "
        f"Status **{result.status}**: {result.message}.",
        "",
        f"Reproduce: `stratopt solve configs/{run.path.name if run.path else run.name + '.yaml'}`.",
        "",
        "## Strata",
        "",
        "Bottom strata visited: "
        + " -> ".join(f"${display_label(s)}$" for s in result.bottom_sequence)
        + ".",
        "",
        "Full sequence (consecutive segments on one stratum merged): "
        + " -> ".join(display_label(s) for s, _ in strata_runs(result.segments))
        + ".",
        "",
        f"{len(result.segments)} segments, total duration "
        f"{sum(s.duration for s in result.segments):.4f}.",
        "",
        "## Decisions",
        "",
        "| # | step | kind | stratum | decision |",
        "|---|---|---|---|---|",
    ]
    for i, d in enumerate(result.decisions):
        msg = d.message.replace("|", "/")
        lines.append(
            f"| {i + 1} | {d.step} | {d.kind} | {display_label(d.stratum) if d.stratum else ''} "
            f"| {msg} |"
        )
    lines += [
        "",
        "## Surface estimates vs the true geometry",
        "",
        "| quantity | estimate | truth | error | from |",
        "|---|---|---|---|---|",
    ]
    for s, e in result.estimates.items():
        true_h = truth[s]["height"]
        if e.height is not None:
            lines.append(
                f"| height of surface {s} ({run.model.surface(s).label}) | {e.height:.9f} | "
                f"{true_h:.9f} | {abs(e.height - true_h):.2e} | {e.points} contact points "
                f"(spread {e.spread:.1e}) |"
            )
    for s, e in result.estimates.items():
        if e.normal is not None:
            true_n = _true_normal(run, s)
            err = float(np.degrees(np.arccos(np.clip(np.dot(e.normal, true_n), -1.0, 1.0))))
            lines.append(
                f"| plane normal of surface {s} | {np.round(e.normal, 9).tolist()} | "
                f"{np.round(true_n, 9).tolist()} | {err:.2e} deg | total-least-squares line "
                f"through the {e.points} contacts (RMS residual {e.line_residual:.1e}) |"
            )
    edges = {e.edge for e in result.estimates.values() if e.edge is not None}
    if edges and "edge" in truth:
        e = next(v for v in result.estimates.values() if v.edge is not None)
        lines.append(
            f"| stair edge x_s | {e.edge:.9f} | {truth['edge']['X']:.9f} | "
            f"{abs(e.edge - truth['edge']['X']):.2e} | riser touch; bracket from the last valid "
            f"contact [{e.edge_bracket[0]:.4f}, {e.edge_bracket[1]:.4f}] |"
        )
    lines += [
        "",
        "## Independent re-simulation (SciPy DOP853, domain-aware contacts)",
        "",
        f"- status: **{check.status}** ({check.message})",
        f"- no slip: largest drift of a tip in contact {check.max_slip:.2e}",
        f"- obstacle never penetrated: min clearance over all samples {check.min_clearance:.3e} "
        f"(0 at the designed touches: landings and the riser probe)",
        f"- min clearance during the relocation transfers over the riser: "
        f"{check.min_relocation_clearance:.6f} (planned clearance {run.options.clearance})",
        f"- limits: worst margin {check.worst_limit[0]} = {check.worst_limit[1]:.6f} (>= 0)",
        f"- contacts only on valid surface points: "
        f"{'yes' if not check.invalid_contacts else check.invalid_contacts}",
        f"- end-state gap planner vs re-simulation: "
        f"{float(np.max(np.abs(check.simulation.final - result.final))):.2e}",
        "",
    ]
    return "\n".join(lines)


def run_stair(
    config: Path, output: Path | None = None, progress: ProgressCallback | None = None
) -> RelocationOutcome:
    """Plan, re-simulate and write a multi-surface relocation run (module docstring);
    ``progress(step, done, total)`` is told about each stage (:mod:`stratopt.report.progress`)."""
    step_started(progress, STEP_SETUP)
    run = load_relocation_run(config)
    run.model.system  # noqa: B018 - the symbolic setup (strata, compiled fields) happens here
    step_done(progress, STEP_SETUP)
    planner = RelocationPlanner(run.model, run.options, run.direction, progress)
    result = planner.run(run.start, run.goal, run.relocation_order)
    step_done(progress, PROGRESS_STEP, len(result.decisions))
    step_started(progress, STEP_RESIMULATION)
    check = check_plan(run.model, run.start, result.segments)
    step_done(progress, STEP_RESIMULATION)
    out = Path(output) if output else Path("results") / run.name
    overstep = next(
        (d.data.get("overstep") for d in result.decisions if "overstep" in d.data), None
    )
    with atomic_directory(out) as tmp:
        problem_rel = os.path.relpath(run.problem_path, out.resolve())
        plan = _plan(run, result, check, problem_rel)
        post = postprocess_relocation(  # the run's refine: and timing: sections (issue 6, item 5)
            run.path,
            run.model,
            plan,
            check,
            lambda segments: check_plan(run.model, run.start, segments),
            tmp,
            config=run.postprocess,
            problem_path=run.problem_path,
            progress=progress,
        )
        write_text_atomic(tmp / "plan.json", dumps_json(plan.to_dict()))
        plot_side_view(
            tmp / "side_view.png",
            run.model,
            check.simulation,
            overstep,
            "Two fingers climbing a stair (side view, re-simulated)",
        )
        plot_strata_sequence(
            tmp / "strata.png", run.model, result.segments, "Strata sequence (cf. Fig. 6)"
        )
        figures = [("side_view.png", "side view"), ("strata.png", "strata sequence")]
        report = _report(run, result, check) + post.report + figure_section(tmp, figures)
        write_text_atomic(tmp / "report.md", report)
        write_html_report(tmp / "report.md")
    return RelocationOutcome(run, result, check, out, post.status == STATUS_REFINE_FAILED)
