"""Finger-relocation runs: load, plan, re-simulate, refine and retime, write (orchestration layer).

:func:`run_relocation` is what ``stratopt solve`` calls for a run whose problem has a
``manipulation:`` section, whatever the model: the run is loaded
(:func:`stratopt.config.relocation.load_run`, the one kind dispatch), planned by the one driver
(:class:`~stratopt.manipulation.driver.RelocationDriver`), re-simulated by the one check
(:func:`~stratopt.manipulation.check.check_plan`), refined and retimed as the run asks
(:mod:`stratopt.relocation.postprocess`) and written: plan.json, the figures, report.md and
report.html (figures embedded). The model-specific parts of the report and the figures come from
the model's writer (:mod:`stratopt.relocation.stair` for model A, :mod:`stratopt.relocation.regrasp`
for model B), which provides ``TITLE``, ``ALGORITHM``, ``intro``, ``sections``, ``check_lines``,
``info`` and ``figures``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from stratopt.config.relocation import RelocationRun, load_run
from stratopt.errors import StratoptError
from stratopt.io import atomic_directory, dumps_json, finite_or_none, write_text_atomic
from stratopt.manipulation.check import PlanCheck, check_plan
from stratopt.manipulation.contract import display_label
from stratopt.manipulation.driver import PROGRESS_STEP, RelocationDriver, RelocationResult
from stratopt.manipulation.figures import strata_runs
from stratopt.manipulation.regrasp import REGRASP_KIND
from stratopt.pipeline import OUTPUT_ALL, OUTPUT_LEVELS, OUTPUT_PLAN
from stratopt.plan import Plan, PlanWaypoint
from stratopt.relocation.postprocess import STATUS_REFINE_FAILED, postprocess_relocation
from stratopt.relocation.record import run_record
from stratopt.report.html import figure_section, write_html_report
from stratopt.report.progress import (
    STEP_RESIMULATION,
    STEP_SETUP,
    ProgressCallback,
    step_done,
    step_started,
)

PLAN_FILES = ("plan.json", "refinement.json", "timing.json", "timed_trajectory.csv")
"""What ``solve --outputs plan`` writes of a relocation: plan.json and, when the run refines or
retimes, the post-processing data (:func:`~stratopt.relocation.postprocess.postprocess_relocation`
without timing.png)."""

WAYPOINT_KINDS = ("palm", "manipulate", "relocated", "stop")
"""Decisions whose states are the plan's waypoints."""


@dataclass
class RelocationOutcome:
    """A written relocation run: the loaded ``run``, the planner's ``result``, the re-simulation
    ``check`` of its plan and the ``output`` directory."""

    run: RelocationRun
    result: RelocationResult
    check: PlanCheck
    output: Path
    refine_failed: bool = False
    """A requested refinement failed; the unrefined plan was written (exit code 6)."""

    @property
    def success(self) -> bool:
        return bool(self.result.success and self.check.ok)


def _writer(model) -> ModuleType:
    """The model-specific part of the outputs, by the model's kind."""
    from stratopt.relocation import regrasp, stair

    return regrasp if model.kind == REGRASP_KIND else stair


def check_info(chk: PlanCheck) -> dict[str, Any]:
    """The re-simulation checks as plan.json's ``info.check`` (no infinity: null)."""
    out = {
        "status": chk.status,
        "max_slip": chk.max_slip,
        "min_clearance": finite_or_none(chk.min_clearance),
        # no relocation transfer (a plan that stops before one): null, not infinity
        "min_transfer_clearance": finite_or_none(chk.min_transfer_clearance),
        "worst_limit": [chk.worst_limit[0], finite_or_none(chk.worst_limit[1])],
        "violations": chk.violations,
    }
    if chk.margins:
        # no held sample (a plan that fails before any grasp): null, not infinity
        out["min_held_force_closure_margin"] = finite_or_none(chk.min_held_margin)
    if "forces" in chk.extras:
        out["min_over_height"] = chk.min_over_height
        out["forces"] = {k: v for k, v in chk.forces.items() if k != "face_forces"}
    if "min_leg_clearance" in chk.extras:  # model A: legs (body to tip) against the material
        out["min_leg_clearance"] = chk.extras["min_leg_clearance"]
    return out


def build_plan(run, res: RelocationResult, chk: PlanCheck, problem_rel: str, info: dict) -> Plan:
    """The plan contract of a relocation: its segments, the re-simulated states of the
    :data:`WAYPOINT_KINDS` decisions as waypoints, the decisions and estimates in ``info``."""
    sim = chk.simulation
    waypoints, reached = [], []
    for i, d in enumerate(x for x in res.decisions if x.kind in WAYPOINT_KINDS):
        k = min(d.segment_end, len(sim.boundary_states) - 1)
        waypoints.append(PlanWaypoint(sim.boundary_states[k].tolist(), None, d.kind, i, k))
        reached.append(sim.boundary_states[k].tolist())
    return Plan(
        name=run.name,
        problem=problem_rel,
        state_names=run.model.state_names,
        input_names=run.model.input_names,
        x0=run.true_start.tolist(),
        segments=res.segments,
        waypoints=waypoints,
        reached=reached,
        errors=[0.0] * len(waypoints),
        status=res.status,
        message=res.message,
        info={"check": check_info(chk), **res.to_dict(), **info},
        model=run_record(run),
    )


def report(run, res: RelocationResult, chk: PlanCheck, writer: ModuleType) -> str:
    """report.md before the refinement and timing sections: status, strata, decisions, the
    model's sections and the re-simulation checks."""
    config = run.path.name if run.path else f"{run.name}.yaml"
    lines = [
        f"# {run.name}: {writer.TITLE}",
        "",
        f"Problem `{run.problem_path.name}`, run `{config}`. Status **{res.status}**: "
        f"{res.message}. Re-simulation: **{chk.status}** ({chk.message}).",
        "",
        f"Reproduce: `stratopt solve configs/{config}`; check: "
        f"`stratopt simulate results/{run.name}/plan.json`.",
        "",
        *writer.intro(run, res, chk),
        "## Strata",
        "",
        "Bottom strata visited: "
        + " -> ".join(f"${display_label(s)}$" for s in res.bottom_sequence)
        + ".",
        "",
        "Full sequence (consecutive segments on one stratum merged): "
        + " -> ".join(display_label(s) for s, _ in strata_runs(res.segments))
        + ".",
        "",
        f"{len(res.segments)} segments, total duration "
        f"{sum(s.duration for s in res.segments):.4f}.",
        "",
        "## Decisions",
        "",
        "| # | step | kind | stratum | decision |",
        "|---|---|---|---|---|",
    ]
    for i, d in enumerate(res.decisions):
        lines.append(
            f"| {i + 1} | {d.step} | {d.kind} | {display_label(d.stratum) if d.stratum else ''} "
            f"| {d.message.replace('|', '/')} |"
        )
    step5 = [d.kind for d in res.decisions if d.step == 5]
    lines += ["", f"Step-5 decisions: {', '.join(step5) or 'none'}.", ""]
    lines += writer.sections(run, res, chk)
    lines += [
        "",
        "## Independent re-simulation (SciPy DOP853, domain-aware contacts)",
        "",
        f"- status: **{chk.status}** ({chk.message})",
        f"- no slip: largest drift of a contact point in its frame {chk.max_slip:.2e} "
        "(tolerance 1e-9)",
        f"- material never penetrated: min clearance over all samples {chk.min_clearance:.3e} "
        "(0 at the designed touches: landings, probes, approaches)",
        *writer.check_lines(run, res, chk),
        f"- limits: worst margin {chk.worst_limit[0]} = {chk.worst_limit[1]:.6f} (>= 0)",
        "- hybrid checks (contacts only on valid surface points, switches are contact events): "
        + ("ok" if not chk.simulation.violations else str(chk.simulation.violations[:3])),
        f"- end-state gap planner vs re-simulation: "
        f"{float(np.max(np.abs(chk.simulation.final - res.final))):.2e}",
        "",
    ]
    return "\n".join(lines)


def run_relocation(
    config: Path,
    output: Path | None = None,
    progress: ProgressCallback | None = None,
    outputs: str = OUTPUT_ALL,
) -> RelocationOutcome:
    """Plan, re-simulate and write the finger-relocation run ``config`` into ``output``
    (default ``results/<name>``; module docstring). ``progress(step, done, total)`` is told
    about each stage (:mod:`stratopt.report.progress`). ``outputs`` is ``solve --outputs``
    (:data:`stratopt.pipeline.OUTPUT_LEVELS`): ``plan`` writes the plan files only
    (:data:`PLAN_FILES` that the run produces), ``report`` everything but the animation (a GIF
    of the side or top view: :mod:`stratopt.relocation.animation`), ``all`` everything."""
    if outputs not in OUTPUT_LEVELS:
        raise StratoptError(f"outputs {outputs!r}: expected one of {', '.join(OUTPUT_LEVELS)}")
    everything = outputs != OUTPUT_PLAN
    step_started(progress, STEP_SETUP)
    run = load_run(Path(config))
    model = run.model
    model.system  # noqa: B018 - the symbolic setup (strata, compiled fields) happens here
    step_done(progress, STEP_SETUP)
    res = RelocationDriver(model, run, progress).plan()
    step_done(progress, PROGRESS_STEP, len(res.decisions))
    step_started(progress, STEP_RESIMULATION)
    chk = check_plan(run.truth, run.true_start, res.segments)  # the plan against the world
    step_done(progress, STEP_RESIMULATION)
    writer = _writer(model)
    out = Path(output) if output else Path("results") / run.name
    with atomic_directory(out) as tmp:
        problem_rel = os.path.relpath(run.problem_path, out.resolve())
        info = {"algorithm": writer.ALGORITHM, **writer.info(run, res, chk)}
        plan = build_plan(run, res, chk, problem_rel, info)
        # the run's refine: and timing: sections (issue 6, item 5)
        post = postprocess_relocation(
            run.truth, plan, chk, tmp, run.postprocess, progress, figures=everything
        )
        write_text_atomic(tmp / "plan.json", dumps_json(plan.to_dict()))
        if not everything:
            return RelocationOutcome(run, res, chk, out, post.status == STATUS_REFINE_FAILED)
        figures = writer.figures(tmp, run, res, chk, animation=outputs == OUTPUT_ALL)
        text = report(run, res, chk, writer) + post.report + figure_section(tmp, figures)
        write_text_atomic(tmp / "report.md", text)
        write_html_report(tmp / "report.md")
    return RelocationOutcome(run, res, chk, out, post.status == STATUS_REFINE_FAILED)


__all__ = [
    "PLAN_FILES",
    "RelocationOutcome",
    "build_plan",
    "check_info",
    "report",
    "run_relocation",
]
