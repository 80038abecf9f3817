"""Model A's part of a relocation run's outputs (multi-surface, ``configs/stair_climb.yaml``).

The one writer (:func:`stratopt.relocation.run_relocation`) adds what is specific to a
multi-surface model: the surface estimates against the true geometry, the relocation clearance
over the riser, ``side_view.png`` (terrain, tips' and body's paths) and ``strata.png`` (the strata
sequence as in the paper's Fig. 6).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import sympy as sp

from stratopt.config.relocation import RelocationRun
from stratopt.manipulation.check import PlanCheck
from stratopt.manipulation.driver import RelocationResult
from stratopt.manipulation.figures import plot_side_view, plot_strata_sequence
from stratopt.manipulation.model import TIP_X, TIP_Z
from stratopt.relocation.animation import animate_relocation

TITLE = "finger relocation (paper section 5)"
ALGORITHM = "finger relocation (paper section 5, steps 1-6)"


def _true_edge(run: RelocationRun, surface: str, near: float) -> float | None:
    """The bound of the surface's own domain nearest ``near``: the root ``X`` of each domain
    inequality ``d(X, Z) = a X + b >= 0`` that bounds ``X`` (``a != 0``, at ``Z = 0``); None when
    the domain has none."""
    m = run.truth
    roots = []
    for d in m.surface(surface).domain:
        d = sp.sympify(d).subs(m.parameters)
        a = sp.diff(d, TIP_X)
        if a.is_number and a != 0:
            roots.append(float(-d.subs({TIP_X: 0, TIP_Z: 0}) / a))
    return min(roots, key=lambda v: abs(v - near)) if roots else None


def _true_normal(run: RelocationRun, surface: str) -> np.ndarray:
    """Unit gradient of the surface's level in ``(X, Z)`` (the upward normal of a plane)."""
    level = run.truth.surface(surface).level.subs(run.truth.parameters)
    g = np.array([float(sp.diff(level, v).subs({TIP_X: 0, TIP_Z: 0})) for v in (TIP_X, TIP_Z)])
    return g / np.linalg.norm(g)


def intro(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    return []


def info(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> dict:
    return {}


def check_lines(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    return [
        f"- min clearance during the relocation transfers over the riser: "
        f"{chk.min_transfer_clearance:.6f} (planned clearance {run.options.clearance})",
    ]


def sections(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    """The surface estimates against the true geometry."""
    est = res.estimates["estimates"]
    lines = [
        "## Surface estimates vs the true geometry",
        "",
        "| quantity | estimate | truth | error | from |",
        "|---|---|---|---|---|",
    ]
    for s, e in est.items():
        true_h = run.truth.surface_height(s)  # None for a slope
        if e["height"] is not None and true_h is not None:
            lines.append(
                f"| height of surface {s} ({run.truth.surface(s).label}) | {e['height']:.9f} | "
                f"{true_h:.9f} | {abs(e['height'] - true_h):.2e} | {e['points']} contact points "
                f"(spread {e['spread']:.1e}) |"
            )
    for s, e in est.items():
        if e["normal"] is not None:
            true_n = _true_normal(run, s)
            err = float(np.degrees(np.arccos(np.clip(np.dot(e["normal"], true_n), -1.0, 1.0))))
            lines.append(
                f"| plane normal of surface {s} | {np.round(e['normal'], 9).tolist()} | "
                f"{np.round(true_n, 9).tolist()} | {err:.2e} deg | total-least-squares line "
                f"through the {e['points']} contacts (RMS residual {e['line_residual']:.1e}) |"
            )
    seen: set[float] = set()
    joints = {d.data["edge"] for d in res.decisions if d.kind == "joint_found"}
    for s, e in est.items():
        true_x = None if e["edge"] is None else _true_edge(run, s, e["edge"])
        if true_x is None or true_x in seen:
            continue  # a riser shared by two surfaces has one row
        seen.add(true_x)
        b = e["edge_bracket"]
        joint = e["edge"] in joints
        lines.append(
            f"| edge of surface {s} ({'joint' if joint else 'riser'}) | {e['edge']:.9f} | "
            f"{true_x:.9f} | {abs(e['edge'] - true_x):.2e} | "
            + ("crossing of the estimated lines" if joint else "riser touch")
            + f"; bracket from the last valid contact [{b[0]:.4f}, {b[1]:.4f}] |"
        )
    return lines


def figures(
    tmp: Path, run: RelocationRun, res: RelocationResult, chk: PlanCheck, *, animation: bool = True
) -> list:
    """side_view.png, strata.png and, with ``animation``, animation.gif (the side view in
    motion)."""
    overstep = next((d.data.get("overstep") for d in res.decisions if "overstep" in d.data), None)
    title = f"{run.truth.description or run.truth.name} (side view, re-simulated)"
    plot_side_view(tmp / "side_view.png", run.truth, chk.simulation, overstep, title)
    title = "Strata sequence (cf. Fig. 6)"
    plot_strata_sequence(tmp / "strata.png", run.truth, res.segments, title)
    if not (res.segments and animation):
        return [("side_view.png", "side view"), ("strata.png", "strata sequence")]
    animate_relocation(
        tmp / "animation.gif",
        run.truth,
        chk.simulation,
        [seg.stratum for seg in res.segments],
        run.name,
    )
    return [
        ("side_view.png", "side view"),
        ("strata.png", "strata sequence"),
        ("animation.gif", "animation (side view)"),
    ]
