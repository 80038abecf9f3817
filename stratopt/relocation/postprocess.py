"""Refinement (CasADi) and timing (TOPPRA) of finger-relocation plans (docs/relocation.md).

A relocation plan of any model goes through the machinery of ``stratopt solve``
(:func:`stratopt.refine.refine`, :func:`stratopt.timing.retime`), as the run's ``refine:`` and
``timing:`` sections and the problem's ``limits:`` ask.

*End points* (:func:`phase_ends`): every stratum switch, every obstacle touch of a free tip
(:func:`obstacle_touches`), every decision and the final pose, merged across zero-duration
segments; their states are the plan under the planner's integrator (:func:`designed_states`).
The NLP (multiple shooting, N intervals per segment, stratum sequence fixed, warm start and
reference the relocation plan):

    min   w_e sum |U|^2 dt + w_r ||z - z_plan||^2
    s.t.  RK4 continuity on each segment's stratum (no slip is built into the stratum dynamics)
          X_{e N} = g_e                          every phase end point e (exactly)
          phi_c(X_{kN}) = 0                      every contact made at a switch
          max_k q_k(X_node) >= 0                 obstacle clearance of every free tip
          g_l(X_node) >= 0                       the model's limits

with the clearance pieces and limits of the model's ``path_constraints`` (item 12 of
:mod:`stratopt.manipulation.contract`); the free-contact rows ``phi >= 0`` are off and end-point
rows made dependent by conserved quantities are relaxed. The refined plan is re-simulated
(DOP853, check system) and passes :func:`~stratopt.manipulation.check.check_plan`, else the
relocation plan is kept with status ``refine_failed``. *Timing*: :func:`stratopt.timing.retime`
(``time_optimal``, ``duration`` or ``prescribed``) on collinear-merged lines, the limits checked
at dense samples and the path gap to the re-simulated plan reported.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from stratopt.config.relocation import LIFT_CLEARANCE_MESSAGE, PostprocessConfig
from stratopt.config.schema import RefineOptions, TimingOptions
from stratopt.errors import ModelError
from stratopt.io import dumps_json, finite_or_none, write_text_atomic
from stratopt.manipulation.check import PlanCheck, check_plan
from stratopt.manipulation.model import CLEARANCE_PREFIX
from stratopt.plan import Plan, PlanWaypoint, Segment
from stratopt.refine import (
    WALL_CLOCK_KEYS,
    PathConstraint,
    RefineInputError,
    RefinementOptions,
    RefineResult,
    refine,
)
from stratopt.report.progress import (
    STEP_REFINEMENT,
    STEP_RETIMING,
    ProgressCallback,
    step_done,
    step_started,
)
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing import RetimingResult, merge_collinear, retime

STATUS_REFINE_FAILED = "refine_failed"
"""Plan status when a requested refinement failed (the relocation plan is kept)."""
WAYPOINT_KIND = "described"
"""Kind of the constrained phase end points (what :func:`stratopt.refine.refine` meets)."""
MAX_TIMED_ROWS = 6000
"""Rows aimed at in timed_trajectory.csv (samples per segment shrink, minimum 2)."""
REPORT_TIMING_ROWS = 30
"""Segments listed in the report's timing table (all are in timing.json)."""
REPORT_ENDPOINT_ROWS = 12
"""End points listed in the report (all are in refinement.json)."""
TOUCH_TOLERANCE = 1e-9
"""A free tip this close to an obstacle at a segment boundary touches it (a phase end)."""


@dataclass
class PostprocessResult:
    """Outcome of :func:`postprocess_relocation` (``report`` is Markdown for report.md)."""

    config: PostprocessConfig
    status: str
    message: str
    segments: list[Segment]
    refinement: RefineResult | None = None
    refined_check: PlanCheck | None = None
    retiming: RetimingResult | None = None
    end_points: list[int] = field(default_factory=list)
    timing_checks: dict[str, Any] = field(default_factory=dict)
    times: dict[str, float] = field(default_factory=dict)
    report: str = ""


def refinement_options(opts: RefineOptions) -> RefinementOptions:
    """The NLP options of a ``refine:`` section for a relocation plan (module docstring).

    Raises
    ------
    RefineInputError
        ``lift_clearance`` is set (see :data:`LIFT_CLEARANCE_MESSAGE`).
    """
    if opts.lift_clearance is not None:
        raise RefineInputError(f"refine.lift_clearance: {LIFT_CLEARANCE_MESSAGE}")
    fields = opts.model_dump(exclude={"enabled", "initial", "seed"})
    fields["duration_bounds"] = tuple(fields["duration_bounds"])
    return RefinementOptions(**fields, free_contact_rows=False, relax_dependent_goals=True)


# ---------------------------------------------------------------------------------- end points
def phase_ends(segments: Sequence[Segment], decision_ends: Sequence[int] = ()) -> list[int]:
    """Segment counts after which a phase ends (module docstring), one per distinct state.

    Boundary e is the state after e segments; boundaries joined by zero-duration segments are
    the same state and are represented once (by the last of them).
    """
    K = len(segments)
    ends = {K} | {e for e in decision_ends if 1 <= int(e) <= K}
    ends |= {k for k in range(1, K) if segments[k].stratum != segments[k - 1].stratum}
    out = set()
    for e in ends:
        r = int(e)
        while r < K and segments[r].duration == 0:
            r += 1
        out.add(r)
    return sorted(out)


def obstacle_touches(
    system: StratifiedSystem,
    constraints: Sequence[PathConstraint],
    states: np.ndarray,
    tolerance: float = TOUCH_TOLERANCE,
) -> list[int]:
    """Boundaries where a free tip touches an obstacle (guarded stops, probes): clearance ~ 0.

    Boundary e counts when a clearance constraint that applies to segment e-1 or e has
    ``|max_k q_k(x_e)| <= tolerance`` there. Landings on a surface are not counted (the tip is in
    contact after them, where the clearance constraints do not apply).
    """
    x = list(system.states)
    K = len(states) - 1
    out = []
    for c in constraints:
        if not c.name.startswith(CLEARANCE_PREFIX):
            continue
        f = sp.lambdify(x, sp.Matrix([system.substituted(q) for q in c.pieces]), "numpy")
        where = set(range(K)) if c.segments is None else set(c.segments)
        for e in range(1, K):
            if (e - 1) in where and e in where:
                value = float(np.max(np.asarray(f(*states[e]), dtype=float)))
                if abs(value) <= tolerance:
                    out.append(e)
    return sorted(set(out))


def designed_states(
    system: StratifiedSystem, x0: Sequence[float], segments: Sequence[Segment]
) -> np.ndarray:
    """Boundary states of the plan under the planner's own integrator (``StratumFlow``)."""
    x = np.asarray(x0, dtype=float)
    out = [x.copy()]
    for s in segments:
        x = system.stratum_flow(s.stratum)(x, np.asarray(s.u, dtype=float), s.duration)
        out.append(x.copy())
    return np.array(out)


# ------------------------------------------------------------------------------------ pipeline
def _decision_ends(plan: Plan) -> list[int]:
    return [int(d["segment_end"]) for d in plan.info.get("decisions", []) if "segment_end" in d]


def _refined_end(end: int, phase_ends: Sequence[int], result: RefineResult, opts) -> int:
    """Where a boundary ``end`` of the relocation plan lies in the refined plan.

    The phase ends given to the refinement are mapped by the result's ``segment_ends`` (exact
    under compaction, which never merges across them); any other boundary is ``end * N`` (N
    intervals per segment), which holds only when the refined plan was not compacted.
    """
    mapped = dict(zip(phase_ends, result.segment_ends, strict=False))
    if end in mapped:
        return int(mapped[end])
    if result.compacted_from:
        raise ModelError(
            f"segment boundary {end} of the relocation plan is not a phase end of the refinement, "
            "and the compacted refined plan has no boundary for it"
        )
    return end * opts.intervals_per_segment


def refine_relocation(
    model,
    x0: Sequence[float],
    segments: Sequence[Segment],
    opts: RefineOptions,
    decision_ends: Sequence[int] = (),
) -> tuple[RefineResult, PlanCheck | None, list[int], str]:
    """Refine a relocation plan; returns (result, check of the refined plan, ends, failure).

    ``failure`` is "" on success, else why the relocation plan is kept.
    """
    system = model.system
    states = designed_states(system, x0, segments)
    constraints = model.path_constraints(segments)
    touches = obstacle_touches(system, constraints, states)
    ends = phase_ends(segments, [*decision_ends, *touches])
    waypoints = [
        PlanWaypoint(states[e].tolist(), None, WAYPOINT_KIND, i, e) for i, e in enumerate(ends)
    ]
    result = refine(
        segments,
        system,
        x0,
        waypoints,
        refinement_options(opts),
        initial=opts.initial,
        seed=opts.seed,
        path_constraints=constraints,
        verify_system=model.check_system,
    )
    if not result.success:
        return result, None, ends, result.message
    check = check_plan(model, np.asarray(x0, dtype=float), result.segments)
    if not check.ok:
        return result, check, ends, f"manipulation checks of the refined plan: {check.message}"
    return result, check, ends, ""


def postprocess_relocation(
    model,
    plan: Plan,
    check: PlanCheck,
    directory: Path,
    config: PostprocessConfig | None,
    progress: ProgressCallback | None = None,
    figures: bool = True,
) -> PostprocessResult:
    """Refine and retime a relocation ``plan`` as its run asks; update it; write files.

    Parameters
    ----------
    model : RelocationModel
    plan : Plan
        The relocation plan as the demo writes it (``info.decisions`` give the decision ends).
        Updated in place: refined segments, waypoint ``segment_end`` scaled by N, reached states
        and errors from the refined re-simulation, ``info.refine`` / ``info.retiming``; status
        ``refine_failed`` when the refinement fails.
    check : the manipulation check of ``plan`` (its simulation is the reference path)
    directory : Path
        Where refinement.json, timing.json, timed_trajectory.csv and timing.png go.
    config : PostprocessConfig or None
        The loaded run's ``postprocess`` (None: nothing is asked).
    progress : ``progress(step, done, total)``, optional
        Told about the refinement and the retiming (:mod:`stratopt.report.progress`).
    figures : bool, optional
        Draw timing.png (False: ``solve --outputs plan``, the data files only).
    """
    if config is None:
        config = PostprocessConfig(RefineOptions(), TimingOptions(), None)
    out = PostprocessResult(config, plan.status, "", list(plan.segments))
    if not config.enabled:
        return out
    directory = Path(directory)
    x0 = np.asarray(plan.x0, dtype=float)
    sections = []
    sim = check.simulation
    if config.refine.enabled:
        t0 = time.perf_counter()
        step_started(progress, STEP_REFINEMENT)
        res, rchk, ends, failure = refine_relocation(
            model, x0, plan.segments, config.refine, _decision_ends(plan)
        )
        step_done(progress, STEP_REFINEMENT)
        out.times["refinement"] = time.perf_counter() - t0
        out.refinement, out.refined_check, out.end_points = res, rchk, ends
        if not failure:
            plan.segments = list(res.segments)
            sim = rchk.simulation
            for w in plan.waypoints:
                w.segment_end = _refined_end(w.segment_end, ends, res, config.refine)
            plan.reached = [sim.boundary_states[w.segment_end].tolist() for w in plan.waypoints]
            plan.errors = [
                float(np.linalg.norm(np.asarray(r) - np.asarray(w.state)))
                for r, w in zip(plan.reached, plan.waypoints, strict=True)
            ]
            plan.message += (
                f"; refined (CasADi/IPOPT {res.ipopt_status}, {res.iterations} iterations): max "
                f"end-point error {res.residual_before:.3g} -> {res.residual_after:.3g}"
            )
            out.message = res.message
        else:
            plan.status = STATUS_REFINE_FAILED
            plan.message += f"; refinement failed, relocation plan kept: {failure}"
            out.message = failure
        out.status = plan.status
        out.segments = list(plan.segments)
        summary = finite_or_none(
            {
                **res.summary(),
                "failure": failure or None,
                "kept_relocation_plan": bool(failure),
                "phase_ends": ends,
                "refined_check": None
                if rchk is None
                else {"status": rchk.status, "message": rchk.message},
            }
        )
        # plan.json stays byte-identical between identical runs: the wall-clock times go to
        # refinement.json and the report only
        plan.info["refine"] = {k: v for k, v in summary.items() if k not in WALL_CLOCK_KEYS}
        write_text_atomic(directory / "refinement.json", dumps_json(summary))
        sections.append(_refine_section(res, rchk, ends, failure, check, config.refine))
    if config.timing.mode != "computed" and config.limits is not None:
        t0 = time.perf_counter()
        if config.timing.mode == "prescribed":  # the plan's own timing, segment by segment
            lines, boundaries = list(plan.segments), list(range(len(plan.segments) + 1))
        else:
            lines, boundaries = merge_collinear(plan.segments)
        step_started(progress, STEP_RETIMING)
        mode = config.timing.mode
        duration = config.timing.duration if mode == "duration" else None
        timing = retime(lines, model.system, config.limits, mode, duration=duration, x0=x0)
        step_done(progress, STEP_RETIMING)
        out.times["retiming"] = time.perf_counter() - t0
        out.retiming = timing
        per_segment = max(
            2,
            min(config.timing.samples_per_segment, MAX_TIMED_ROWS // max(1, len(plan.segments))),
        )
        t0 = time.perf_counter()
        traj = timing.sample(n_per_segment=per_segment, x0=x0)
        out.times["sampling"] = time.perf_counter() - t0
        violation = traj.max_relative_violation(timing.limits)
        gap = float(np.max(np.abs(traj.boundary_states - sim.boundary_states[boundaries])))
        out.timing_checks = {
            "max_relative_violation_dense": max(violation.values(), default=0.0),
            "violations_dense": violation,
            "path_gap": gap,
            "samples": int(traj.t.size),
            "plan_segments": len(plan.segments),
            "timed_lines": len(lines),
        }
        summary = finite_or_none({**timing.summary(), **out.timing_checks})
        plan.info["retiming"] = summary
        write_text_atomic(directory / "timing.json", dumps_json(summary))
        if timing.mode != "prescribed":
            write_text_atomic(directory / "timed_trajectory.csv", traj.to_csv())
        if figures:  # not with solve --outputs plan
            from stratopt.timing.plots import plot_limits

            plot_limits(directory / "timing.png", traj, timing.limits, plan.name)
        sections.append(_timing_section(timing, out.timing_checks, lines, model.system, x0))
    out.report = "\n".join(sections)
    return out


# ------------------------------------------------------------------------------------- reports
def format_value(v: float | None, spec: str = ".3g") -> str:
    """``v`` formatted by ``spec``; ``n/a`` for None or NaN (a report's missing number)."""
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def _refine_section(
    res: RefineResult,
    rchk: PlanCheck | None,
    ends: list[int],
    failure: str,
    check: PlanCheck,
    opts: RefineOptions,
) -> str:
    status = "converged" if not failure else STATUS_REFINE_FAILED
    lines = [
        "",
        "## Refinement",
        "",
        f"CasADi multiple shooting ({opts.intervals_per_segment} intervals per segment, RK4, "
        f"max step {opts.max_step}), stratum sequence fixed, the relocation plan as warm start; "
        f"IPOPT (MUMPS). Status **{status}**: "
        + (res.message if not failure else f"{failure}; the relocation plan is kept")
        + ".",
        "",
        f"- end points met: {len(ends)} phase ends (every contact made or broken, scan and probe "
        f"points, palm goals, relocations, final pose)",
        f"- max end-point error (Euclidean, re-simulated with DOP853 on the check system): "
        f"before {format_value(res.residual_before)}, after {format_value(res.residual_after)}",
        f"- IPOPT: {res.ipopt_status}, {res.iterations} iterations; NLP {res.n_variables} "
        f"variables, {res.n_constraints} constraints ({res.path_rows} clearance/limit rows, "
        f"{res.relaxed_goal_components} dependent end-point rows relaxed)",
        f"- times: build {res.build_time:.2f} s{' (cached)' if res.cached else ''}, solve "
        f"{res.solve_time:.2f} s, verification {res.verify_time:.2f} s",
        f"- same stratum sequence: {'yes' if res.same_stratum_sequence else 'no'}; smallest "
        f"clearance/limit value at the warm start's nodes {format_value(res.path_min_warm, '.3e')}",
        f"- min clearance over all samples: relocation plan {check.min_clearance:.3e}"
        + (f", refined plan {rchk.min_clearance:.3e}" if rchk is not None else "")
        + (f" (manipulation checks: {rchk.status})" if rchk is not None else ""),
        "",
    ]
    if res.residuals_before:
        shown = list(zip(ends, res.residuals_before, res.residuals_after, strict=False))
        lines += ["| phase end (segments) | error before | error after |", "|---:|---:|---:|"]
        for e, b, a in shown[:REPORT_ENDPOINT_ROWS]:
            lines.append(f"| {e} | {format_value(b)} | {format_value(a)} |")
        if len(shown) > REPORT_ENDPOINT_ROWS:
            lines.append(f"| ... | {len(shown) - REPORT_ENDPOINT_ROWS} more in refinement.json | |")
        lines.append("")
    return "\n".join(lines)


def _timing_section(
    timing: RetimingResult,
    checks: Mapping[str, Any],
    lines_: list[Segment],
    system: StratifiedSystem,
    x0: np.ndarray,
) -> str:
    lines = [
        "",
        "## Timing",
        "",
        f"Mode `{timing.mode}` under the problem's limits ({timing.backend}): {timing.status} - "
        f"{timing.message}.",
        "",
        f"- total duration {timing.total_duration:.6g} s; the relocation plan's nominal timing "
        f"{timing.planned_duration:.6g} s",
        f"- {checks['plan_segments']} plan segments timed as {checks['timed_lines']} lines "
        f"(consecutive segments on one stratum with the same input direction merged: they need "
        f"not stop between them: `stratopt.timing.merge_collinear`)",
        f"- largest relative limit violation at {checks['samples']} dense samples: "
        f"{checks['max_relative_violation_dense']:.2e}",
        f"- path gap (largest state difference at every segment boundary between the timed "
        f"trajectory and the re-simulated plan): {checks['path_gap']:.2e}",
    ]
    if timing.mode != "prescribed":
        from stratopt.timing.compare import compare_uniform_scaling

        cmp = compare_uniform_scaling(
            lines_,
            system,
            timing.limits,
            x0=x0,
            time_optimal=timing if timing.mode == "time_optimal" else None,
        )
        lines += ["", *cmp.table_markdown("nominal (the relocation planner's)")]
    lines += ["", timing.table_markdown(max_rows=REPORT_TIMING_ROWS), ""]
    return "\n".join(lines)


__all__ = [
    "STATUS_REFINE_FAILED",
    "PostprocessConfig",
    "PostprocessResult",
    "designed_states",
    "format_value",
    "obstacle_touches",
    "phase_ends",
    "postprocess_relocation",
    "refine_relocation",
    "refinement_options",
]
