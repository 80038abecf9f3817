"""Figures of a relocation plan: the side view of the terrain with the tips' and body's paths, and
the strata sequence drawn as in the paper's Fig. 6 (strata as boxes on levels, flows as arrows)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from stratopt.manipulation.contract import display_label
from stratopt.manipulation.model import ManipulationModel
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation

FINGER_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
FIGURE_DPI = 120
ROLE_COLOURS = {"relocation": "tab:red", "probe": "tab:purple", "gait": "tab:blue"}


def all_samples(simulation: HybridSimulation) -> np.ndarray:
    """Every re-simulated state; the start alone for a plan refused before any motion."""
    if simulation.samples:
        return np.concatenate([ys for _, ys in simulation.samples])
    return np.atleast_2d(simulation.boundary_states)


def plot_side_view(
    path: Path,
    model: ManipulationModel,
    simulation: HybridSimulation,
    overstep: float | None,
    title: str,
) -> None:
    """Terrain (surfaces, obstacles), tip paths ``(X_i, Z_i)`` and the palm path, side view."""
    xs = all_samples(simulation)
    tips = np.array([model.tips(y) for y in xs])
    X_all = tips[:, :, 0].ravel()
    lo, hi = float(X_all.min()) - 0.2, float(X_all.max()) + 0.2
    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=FIGURE_DPI)
    grid = np.linspace(lo, hi, 800)
    zs = np.linspace(-0.2, float(tips[:, :, 1].max()) + 0.6, 400)
    GX, GZ = np.meshgrid(grid, zs)
    solid = model.clearance_grid(GX, GZ) < 0
    ax.contourf(GX, GZ, solid, levels=[0.5, 1.5], colors=["0.85"])
    b_i = model.state_index(model.palm_roles["travel"]) if model.palm_roles else 0
    c_i = model.state_index(model.palm_roles["height"]) if model.palm_roles else 1
    ax.plot(xs[:, b_i], xs[:, c_i], "-", color="k", lw=1.2, label="body (b, c)")
    for k, f in enumerate(model.finger_names):
        col = FINGER_COLOURS[k % len(FINGER_COLOURS)]
        ax.plot(tips[:, k, 0], tips[:, k, 1], "-", color=col, lw=1.2, label=f"tip of finger {f}")
    for y in simulation.boundary_states[[0, -1]]:
        t = model.tips(y)
        for k in range(len(model.finger_names)):
            ax.plot([y[b_i], t[k, 0]], [y[c_i], t[k, 1]], "-", color="0.4", lw=0.8)
    if overstep is not None:
        ax.axhline(
            overstep, ls=":", color="tab:red", lw=1, label="height to overstep (H + clearance)"
        )
    ax.set_xlim(lo, hi)
    ax.set_aspect("equal")
    ax.set_xlabel("X")
    ax.set_ylabel("Z")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def strata_runs(segments: list[Segment]) -> list[tuple[str, str]]:
    """Consecutive segments on the same stratum merged: ``[(stratum, role), ...]`` with role
    ``relocation``, ``probe``, ``gait``, ``palm`` or ``contact`` from the segments' labels."""
    runs: list[tuple[str, list[str]]] = []
    for s in segments:
        if runs and runs[-1][0] == s.stratum:
            runs[-1][1].append(s.label)
        else:
            runs.append((s.stratum, [s.label]))

    def role(labels: list[str]) -> str:
        for key in ("relocation", "probe", "palm"):
            if any(lab.startswith(key) for lab in labels):
                return key
        if all(lab.startswith("contact") for lab in labels):
            return "contact"
        return "gait"

    return [(st, role(labels)) for st, labels in runs]


def plot_strata_sequence(
    path: Path, model: ManipulationModel, segments: list[Segment], title: str
) -> None:
    """Fig. 6 style: bottom strata on the lower level, higher strata above, flows as arrows."""
    runs = strata_runs(segments)
    nf = len(model.finger_names)
    fig, ax = plt.subplots(figsize=(max(8, 0.55 * len(runs)), 3.6), dpi=FIGURE_DPI)
    xs, ys = [], []
    for i, (s, _) in enumerate(runs):
        level = nf - len(model.assignment_of(s))
        xs.append(i)
        ys.append(level)
    ax.plot(xs, ys, "-", color="0.6", lw=0.8, zorder=1)
    for i in range(1, len(runs)):
        ax.annotate(
            "",
            (xs[i], ys[i]),
            (xs[i - 1], ys[i - 1]),
            arrowprops={"arrowstyle": "->", "color": "0.3", "lw": 0.8},
        )
    for i, (s, role) in enumerate(runs):
        if ys[i] > 0:
            ax.text(
                xs[i],
                ys[i] + 0.22,
                role,
                ha="center",
                fontsize=6,
                color=ROLE_COLOURS.get(role, "k"),
            )
        bottom = ys[i] == 0
        ax.text(
            xs[i],
            ys[i],
            f"${display_label(s)}$",
            ha="center",
            va="center",
            fontsize=7,
            bbox={
                "boxstyle": "round,pad=0.25",
                "fc": "lightyellow" if bottom else "lightcyan",
                "ec": "k",
                "lw": 0.6,
            },
            zorder=3,
        )
    ax.axhline(0.5, ls=":", color="tab:red", lw=0.8)
    ax.text(-0.5, 0.55, "lifted fingers overstep the obstacle", fontsize=7, color="tab:red")
    levels = max(nf, max(ys, default=0) + 1)
    ax.set_yticks(range(levels))
    ax.set_yticklabels(
        ["bottom strata (all fingers down)"] + [f"{k} finger(s) free" for k in range(1, levels)]
    )
    ax.set_xticks([])
    ax.set_xlim(-1, len(runs))
    ax.set_ylim(-0.6, levels - 0.4)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
