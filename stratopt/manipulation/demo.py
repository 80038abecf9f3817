"""Relocation demos: ``python -m stratopt.manipulation.demo stair [-o DIR]``.

``stair`` (issue 6, demo a) plans ``configs/stair_climb.yaml``: both fingers start on the ground and
end on the stair. It writes ``plan.json`` (the plan contract: segments ``{stratum, duration, u}``),
``side_view.png`` (terrain, tips' and body's paths), ``strata.png`` (the strata sequence as in the
paper's Fig. 6) and ``report.md`` (every decision, the surface estimates against the true
geometry, the re-simulation checks). :func:`run_demo` is the function a CLI command can call.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stratopt.errors import StratoptError
from stratopt.io import atomic_directory, dumps_json, finite_or_none, write_text_atomic
from stratopt.manipulation.check import PlanCheck, check_plan
from stratopt.manipulation.figures import plot_side_view, plot_strata_sequence, strata_runs
from stratopt.manipulation.loader import RelocationRun, load_relocation_run
from stratopt.manipulation.model import display_label
from stratopt.manipulation.planner import RelocationPlanner, RelocationResult
from stratopt.manipulation.postprocess import STATUS_REFINE_FAILED, postprocess_relocation
from stratopt.planning.plan import Plan, PlanWaypoint

ROOT = Path(__file__).resolve().parents[2]
DEMOS = {
    "stair": ROOT / "configs" / "stair_climb.yaml",
    "regrasp": ROOT / "configs" / "regrasp.yaml",
    "regrasp_collision": ROOT / "configs" / "regrasp_collision.yaml",
}
"""Demo name -> run config."""
DEFAULT_OUTPUT = {
    "stair": ROOT / "results" / "stair_climb",
    "regrasp": ROOT / "results" / "regrasp",
    "regrasp_collision": ROOT / "results" / "regrasp_collision",
}
TRUTH_PARAMETERS = {"stair": {"height_1": None, "height_2": "H", "edge": "x_s"}}
"""Parameters of the true geometry the estimates are compared with."""


@dataclass
class DemoOutcome:
    """A demo run: the loaded run, the planner's result, the re-simulation and the output dir."""

    run: RelocationRun
    result: RelocationResult
    check: PlanCheck
    output: Path
    refine_failed: bool = False
    """A requested refinement failed; the unrefined plan was written (exit code 6)."""

    @property
    def success(self) -> bool:
        return self.result.success and self.check.ok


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
        "Reproduce: `python -m stratopt.manipulation.demo stair`.",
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
        "Figures: `side_view.png` (terrain, tips and body), `strata.png` (Fig. 6 style).",
        "",
    ]
    return "\n".join(lines)


def run_demo(name: str, output: Path | None = None) -> DemoOutcome:
    """Plan, re-simulate and write the demo ``name`` (see :data:`DEMOS`)."""
    if name not in DEMOS:
        raise StratoptError(f"unknown demo {name!r}; demos are {sorted(DEMOS)}")
    return run_relocation(DEMOS[name], output or DEFAULT_OUTPUT[name])


def _is_regrasp_run(config: Path) -> bool:
    """True when the run's problem is a model-B regrasp problem (``manipulation.kind: regrasp``)."""
    from stratopt.config import ConfigError, load_yaml
    from stratopt.manipulation.regrasp import REGRASP_KIND

    try:
        data = load_yaml(config).data
        prob = load_yaml(Path(config).parent / data["problem"]).data
        return prob["manipulation"].get("kind") == REGRASP_KIND
    except (ConfigError, KeyError, TypeError, AttributeError):
        return False  # the stair loader reports unreadable files with their lines


def run_relocation(config: Path, output: Path | None = None):
    """Plan, re-simulate and write a finger-relocation run config (``stratopt solve`` uses it).

    A regrasp run (model B) goes to :func:`stratopt.manipulation.regrasp_demo.run_regrasp`; its
    outcome has the same ``result``, ``check``, ``output`` and ``success``.
    """
    if _is_regrasp_run(config):
        from stratopt.manipulation.regrasp_demo import run_regrasp

        return run_regrasp(config, output)
    run = load_relocation_run(config)
    planner = RelocationPlanner(run.model, run.options, run.direction)
    result = planner.run(run.start, run.goal, run.relocation_order)
    check = check_plan(run.model, run.start, result.segments)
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
            problem_path=run.problem_path,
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
        write_text_atomic(tmp / "report.md", _report(run, result, check) + post.report)
    return DemoOutcome(run, result, check, out, post.status == STATUS_REFINE_FAILED)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stratopt.manipulation.demo")
    parser.add_argument("demo", choices=sorted(DEMOS))
    parser.add_argument("-o", "--output", type=Path, default=None)
    args = parser.parse_args(argv)
    try:
        outcome = run_demo(args.demo, args.output)
    except StratoptError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return exc.exit_code
    sys.stdout.write(
        f"{outcome.result.status}: {outcome.result.message}; {outcome.check.message}; "
        f"wrote {outcome.output}\n"
    )
    return 0 if outcome.success else 4


if __name__ == "__main__":
    raise SystemExit(main())
