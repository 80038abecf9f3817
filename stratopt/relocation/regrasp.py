"""Model B's part of a relocation run's outputs (regrasp, ``configs/regrasp*.yaml``).

The one writer (:func:`stratopt.relocation.run_relocation`) adds what is specific to a regrasp:
the object and belief, the estimates against the true geometry, the pose estimate, the contact
forces and the force-based normals, the force-closure lines of the checks, and the figures
(top view, strata, margin, GIF). Figures use matplotlib's Agg backend; the animation is drawn by
:func:`stratopt.report.animate.write_animation` (Pillow, no ffmpeg).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from stratopt.config.relocation import RelocationRun
from stratopt.manipulation.check import PlanCheck
from stratopt.manipulation.driver import RelocationResult
from stratopt.manipulation.estimate import (
    CONTACT_SIGMA,
    PoseEstimate,
    force_normal_check,
    pose_errors,
    pose_truth,
)
from stratopt.manipulation.figures import all_samples, plot_strata_sequence
from stratopt.manipulation.regrasp import Polygon
from stratopt.relocation.animation import TOP_VIEW_FINGER_COLOURS, animate_relocation
from stratopt.relocation.postprocess import format_value as _fmt

FIGURE_DPI = 130
FINGER_COLOURS = TOP_VIEW_FINGER_COLOURS
"""Colours of fingers 1, 2, 3 in the figures (those of the animation)."""
GIF_FRAMES = 120
GIF_FPS = 12
TITLE = "regrasp across an edge (RELOCATION.md model B, paper section 5)"
ALGORITHM = "finger relocation, regrasp across an edge (paper section 5, steps 1-6)"


FACE_LABEL_OFFSET = 0.008
"""Distance of a face's label outside the face (model units)."""


def _outline(model, x) -> np.ndarray:
    """The object's closed outline in the palm frame at the state ``x``."""
    return np.array([model.to_palm(x, c) for c in model.geometry.polygon.closed()])


def _shape(poly: Polygon) -> str:
    """The object in words: a rectangle's half sides, else the polygon's vertices."""
    if (
        len(poly.faces) == 4
        and poly.centrally_symmetric
        and poly.vertices == Polygon.rectangle(poly.offset("1"), poly.offset("2")).vertices
    ):
        return f"rectangle A = {poly.offset('1')}, B = {poly.offset('2')}"
    return poly.describe()


def plot_top_view(path: Path, run: RelocationRun, check: PlanCheck, title: str) -> None:
    """Palm-frame top view: the object at the start and the end, faces, tip paths, contacts."""
    m = run.truth
    ys = all_samples(check.simulation)
    fig, ax = plt.subplots(figsize=(7, 6), dpi=FIGURE_DPI)
    for x, style, lab in (
        (run.start, ":", "object at the start"),
        (ys[-1], "-", "object at the end"),
    ):
        r = _outline(m, x)
        ax.plot(r[:, 0], r[:, 1], style, color="k", lw=1.2, label=lab)
    xe = ys[-1]
    g = m.geometry
    poly = g.polygon
    for a in poly.faces:
        mid = m.to_palm(xe, poly.point(a, poly.centre(a)) + poly.normal(a) * FACE_LABEL_OFFSET)
        ax.text(*mid, a, fontsize=9, ha="center", va="center", color="0.3")
    for k, f in enumerate(m.finger_names):
        colour = FINGER_COLOURS[k % len(FINGER_COLOURS)]
        i = m.state_index(f"x_{f}")
        lifted = ys[:, i + 2] > 0
        ax.plot(ys[:, i], ys[:, i + 1], "-", color=colour, lw=0.8, label=f"tip {f}")
        ax.plot(ys[lifted, i], ys[lifted, i + 1], ".", color=colour, ms=2)
        ax.plot(*run.start[i : i + 2], "o", color=colour, mfc="white")
        ax.plot(*xe[i : i + 2], "o", color=colour)
    ax.set_aspect("equal")
    ax.set_xlabel("palm x")
    ax.set_ylabel("palm y")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_margin(path: Path, check: PlanCheck) -> None:
    """Force-closure margin along the two-contact parts of the trajectory (held vs resting)."""
    fig, ax = plt.subplots(figsize=(8, 3), dpi=FIGURE_DPI)
    t = np.array([m[0] for m in check.margins])
    v = np.degrees([m[1] for m in check.margins])
    held = np.array([m[2] for m in check.margins])
    ax.plot(t[held], v[held], ".", ms=2, color="tab:green", label="held (force closure claimed)")
    ax.plot(t[~held], v[~held], ".", ms=2, color="tab:orange", label="object rests on the palm")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("t")
    ax.set_ylabel("force-closure margin (deg)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _pose(res: RelocationResult) -> PoseEstimate | None:
    p = res.estimates.get("pose_estimate")
    return PoseEstimate(**p) if p else None


def intro(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    """The object, the belief and what the planner tracks and estimates."""
    g = run.truth.geometry
    return [
        f"Object: {_shape(g.polygon)}; mu = {g.mu} (cone half angle "
        f"{np.degrees(np.arctan(g.mu)):.2f} deg); corner margin {g.corner_margin}; finger gap "
        f"{g.finger_gap}; pass-over clearance {g.clearance}. Planner belief: "
        f"{_shape(run.belief)}. The planner tracks the object pose from the "
        "planned twists; the scan estimates the geometry (face lines, corners) and, from the "
        "palm-frame contacts, the pose and the shape parameters (below). While the fingers are "
        "on adjacent faces (e.g. $S_{12}^{12}$) the grasp is not in force closure (two contacts "
        "on adjacent faces are not when their normals are more than 2 atan(mu) from opposite): "
        "the object rests on the palm "
        "(quasi-static) and the carrier does not move.",
        "",
    ]


def check_lines(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    """Force closure where held, resting margins, repairs and the transfer clearances."""
    held_min = np.degrees(chk.min_held_margin)
    rest = np.degrees(max(chk.resting_margins)) if chk.resting_margins else float("nan")
    repairs = [d.message for d in res.decisions if d.kind == "force_closure_repair"]
    over = chk.min_over_height
    return [
        f"- force closure wherever the plan says the object is held ({chk.held_samples} "
        f"samples): min margin **{held_min:.3f} deg** (> 0)",
        f"- two-contact samples where the object only rests on the palm: largest margin "
        f"{rest:.2f} deg (not force closure)",
        "- repairs: " + ("; ".join(repairs) or "none"),
        f"- min clearance during the relocation transfers: {chk.min_transfer_clearance:.5f}"
        + (
            f"; min height while over the object {over:.5f} (clearance "
            f"{run.truth.geometry.clearance})"
            if over is not None
            else ""
        ),
    ]


def sections(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    """Estimates against the true geometry, the pose, the forces and the normals."""
    g = run.truth.geometry
    lines = [
        "## Estimates vs the true geometry (object frame)",
        "",
        "| quantity | estimate | truth | error | from |",
        "|---|---|---|---|---|",
    ]
    for a, e in sorted(res.estimates["faces"].items()):
        n_true = g.polygon.normal(a)
        ang = float(np.degrees(np.arccos(np.clip(np.dot(e["normal"], n_true), -1, 1))))
        lines.append(
            f"| face {a} offset d_{a} | {e['offset']:.9f} | {g.polygon.offset(a):.9f} | "
            f"{abs(e['offset'] - g.polygon.offset(a)):.2e} | line fit to {e['points']} contacts (normal "
            f"error {ang:.1e} deg, residual {e['residual']:.1e}) |"
        )
    for c, e in sorted(res.estimates["corners"].items()):
        truth = g.polygon.corner(c)
        if "bisection" in e:
            b = np.array(e["bisection"])
            lines.append(
                f"| corner {c} (bisection) | {np.round(b, 6).tolist()} | {truth.tolist()} | "
                f"{np.linalg.norm(b - truth):.2e} | guarded probes along the face, bracket "
                f"{e['bracket'][1] - e['bracket'][0]:.1e} |"
            )
        q = np.array(e["estimate"])
        lines.append(
            f"| corner {c} ({e['method'].split(' (')[0]}) | {np.round(q, 6).tolist()} | "
            f"{truth.tolist()} | {np.linalg.norm(q - truth):.2e} | {e['method']} |"
        )
    return lines + _estimate_lines(run, res, chk)


def info(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> dict:
    """Pose estimate vs truth and the force-based normal cross-check (plan.json and report)."""
    truth = pose_truth(run.truth, res.final)
    g = run.truth.geometry
    fitted = {a: e["normal"] for a, e in res.estimates["faces"].items()}
    pose = _pose(res)
    return {
        "pose_truth": truth,
        "pose_errors": pose_errors(pose, truth) if pose else None,
        "force_normals": force_normal_check(
            chk.forces.get("face_forces", {}), fitted, run.truth.geometry.mu, g.polygon
        ),
    }


def _estimate_lines(run: RelocationRun, res: RelocationResult, chk: PlanCheck) -> list[str]:
    est = info(run, res, chk)
    pose = _pose(res)
    lines = [
        "",
        "## Object pose estimate (palm frame, from the contacts and corners of the last epoch)",
        "",
    ]
    if pose is None:
        lines.append("No contact data.")
    else:
        lines += [
            f"{pose.message}; weighted RMS residual {pose.rms:.2e} (contact sigma "
            f"{CONTACT_SIGMA:g}, corners uniform in their bracket).",
            "",
            "| quantity | estimate | truth | error |",
            "|---|---|---|---|",
        ]
        for n, v in pose.values.items():
            lines.append(
                f"| {n} | {_fmt(v, '.9f')} | {est['pose_truth'][n]:.9f} | "
                f"{_fmt(est['pose_errors'][n], '.3e')} |"
            )
        lines.append("")
        truth, belief = run.truth.geometry.polygon, run.belief
        errors = ", ".join(
            f"d_{a} {abs(belief.offset(a) - truth.offset(a)):.3f}" for a in truth.faces
        )
        lines.append(
            f"Planner belief before the scan: {_shape(belief)} (face offset errors {errors})."
        )
    F = chk.forces
    fingers = run.truth.finger_names
    ld = F.get("load", {})
    lines += [
        "",
        "## Quasi-static contact forces where the object is held",
        "",
        f"Load: palm friction mu_p = {ld.get('palm_friction')} under the weight W = "
        f"{ld.get('weight')} (uniform pressure; loads the in-hand twist), external wrench "
        f"{ld.get('external_wrench')} (object frame); grip preload f_min = "
        f"{ld.get('min_normal_force')}. Forces: minimum-norm solution of G f = -w inside the "
        "friction cones (docs/relocation.md).",
        "",
        f"- {F.get('samples', 0)} held samples; infeasible: {F.get('infeasible', 0)}",
        f"- largest friction-cone utilisation |f_t| / (mu f_n): **{F.get('max_utilisation', 0):.4f}**"
        " (< 1: no slip)",
        f"- normal forces >= {_fmt(F.get('min_normal_force'), '.4f')}, largest force "
        f"{F.get('max_force', 0):.4f}",
        "",
        "| segments | label | "
        + " | ".join(f"f_{f}" + (" (palm frame)" if k == 0 else "") for k, f in enumerate(fingers))
        + " | utilisation |",
        "|" + "---|" * (len(fingers) + 3),
    ]
    groups: list[list[dict]] = []
    for r in F.get("segments", []):
        if (
            groups
            and groups[-1][-1]["label"] == r["label"]
            and np.allclose(groups[-1][-1]["forces"], r["forces"], atol=1e-9)
        ):
            groups[-1].append(r)
        else:
            groups.append([r])
    for g in groups:
        r = g[0]
        seg = f"{r['segment']}" + (f"-{g[-1]['segment']}" if len(g) > 1 else "")
        by_finger = dict(zip(r["fingers"], r["forces"], strict=True))
        cells = [
            str(np.round(by_finger[f], 4).tolist()) if f in by_finger else "free" for f in fingers
        ]
        lines.append(
            f"| {seg} | {r['label']} | {' | '.join(cells)} | "
            f"{max(x.get('max_utilisation', 0.0) for x in g):.4f} |"
        )
    lines += [
        "",
        "## Face normals: fitted lines cross-checked against the contact forces (object frame)",
        "",
        "A force transmitted without slip lies within atan(mu) of the inward normal: the normals "
        "compatible with every sensed force of a face form an interval.",
        "",
        "| face | forces | compatible inward normals (deg) | force-based estimate | true | "
        "fitted | fitted consistent |",
        "|---|---|---|---|---|---|---|",
    ]
    for a, r in sorted(est["force_normals"].items()):
        iv = r.get("interval_deg")
        lines.append(
            f"| {a} | {r['forces']} | "
            + (f"[{iv[0]:.2f}, {iv[1]:.2f}]" if iv else "empty")
            + f" | {_fmt(r.get('estimate_deg'), '.2f')} +- {_fmt(r.get('half_width_deg'), '.2f')}"
            f" | {r['true_deg']:.2f} | {_fmt(r.get('fitted_deg'), '.4f')} | "
            f"{'yes' if r.get('consistent_fitted') else 'no'} |"
        )
    return lines


def figures(
    tmp: Path, run: RelocationRun, res: RelocationResult, chk: PlanCheck, *, animation: bool = True
) -> list:
    """top_view.png, strata.png, margin.png and, with ``animation``, regrasp.gif (the top view
    alone when the run was refused before any motion)."""
    if not res.segments:
        plot_top_view(tmp / "top_view.png", run, chk, f"{run.name}: the start (no motion)")
        return [("top_view.png", "palm-frame top view at the start (no motion planned)")]
    title = f"{run.name}: palm-frame top view (dots: lifted tip; o start, filled o end)"
    plot_top_view(tmp / "top_view.png", run, chk, title)
    title = f"{run.name}: strata sequence"
    plot_strata_sequence(tmp / "strata.png", run.truth, res.segments, title)
    plot_margin(tmp / "margin.png", chk)
    if animation:
        animate_relocation(
            tmp / "regrasp.gif",
            run.truth,
            chk.simulation,
            [seg.stratum for seg in res.segments],
            f"{run.name} (world top view)",
            frames=GIF_FRAMES,
            fps=GIF_FPS,
        )
    written = [
        ("top_view.png", "palm-frame top view"),
        ("strata.png", "strata sequence"),
        ("margin.png", "force-closure margin"),
    ]
    return [*written, ("regrasp.gif", "animation (world frame)")] if animation else written
