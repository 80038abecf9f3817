"""Figures of plans (matplotlib's Agg canvas, without pyplot and its global figure state).

* :func:`plot_path`: the reference point's path in two chosen coordinates, with the described points
  ("o"), the reached points ("+") and the inserted points ("*"), as in the paper's Figs. 2-5;
* :func:`plot_gait`: which contacts hold over time (one row per contact), the gait diagram.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 110
PATH_FIGURE_SIZE = (7.0, 5.5)
"""Inches."""
GAIT_FIGURE_WIDTH = 9.0
GAIT_ROW_HEIGHT = 0.5
GAIT_EXTRA_HEIGHT = 0.6
"""Inches: the gait figure is ``GAIT_EXTRA_HEIGHT + GAIT_ROW_HEIGHT * contacts`` high."""
PATH_MARGINS = {"left": 0.11, "right": 0.97, "bottom": 0.09, "top": 0.93}
"""Fixed subplot margins of the path figure (short axis labels; ``tight_layout`` would draw the
figure once more only to find about these values)."""


def plot_path(
    path: Path,
    samples: Sequence[tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    desired: Sequence[np.ndarray],
    reached: Sequence[np.ndarray],
    kinds: Sequence[str],
    axes: tuple[int, int],
    state_names: Sequence[str],
    title: str,
) -> None:
    """Save the path figure to ``path`` (PNG)."""
    i, j = axes
    fig = Figure(figsize=PATH_FIGURE_SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    xs = np.concatenate([ys[:, i] for _, ys in samples]) if samples else np.array([x0[i]])
    ys_ = np.concatenate([ys[:, j] for _, ys in samples]) if samples else np.array([x0[j]])
    ax.plot(xs, ys_, "-", color="tab:blue", lw=1.0, label="reference point")
    ax.plot([x0[i]], [x0[j]], "s", color="k", ms=6, label="start")
    d = [p for p, k in zip(desired, kinds, strict=True) if k == "described"]
    ins = [p for p, k in zip(desired, kinds, strict=True) if k != "described"]
    r = [p for p, k in zip(reached, kinds, strict=True) if k == "described"]
    if d:
        ax.plot(
            [p[i] for p in d],
            [p[j] for p in d],
            "o",
            mfc="none",
            mec="tab:red",
            ms=9,
            label="described points (o)",
        )
    if r:
        ax.plot(
            [p[i] for p in r], [p[j] for p in r], "+", color="k", ms=10, label="reached points (+)"
        )
    if ins:
        ax.plot(
            [p[i] for p in ins],
            [p[j] for p in ins],
            "*",
            color="tab:green",
            ms=5,
            label="inserted points (*)",
            zorder=1,
        )
    ax.set_xlabel(state_names[i])
    ax.set_ylabel(state_names[j])
    ax.set_title(title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.subplots_adjust(**PATH_MARGINS)
    fig.savefig(path)


def contact_spans(times: np.ndarray, held: Sequence[bool]) -> list[tuple[float, float]]:
    """``(start, length)`` of every maximal run of consecutive segments in which a contact holds.

    Segment ``k`` spans ``[times[k], times[k + 1]]``; zero-length segments neither start nor break
    a run. One bar per run draws the same area as a bar per segment, without a seam between
    touching bars, and is drawn once (a refined plan has thousands of segments).
    """
    spans: list[tuple[float, float]] = []
    start = end = None
    for t0, t1, h in zip(times[:-1], times[1:], held, strict=True):
        if not t1 > t0:
            continue
        if h and start is not None and t0 == end:
            end = t1
            continue
        if start is not None:
            spans.append((start, end - start))
        start, end = (t0, t1) if h else (None, None)
    if start is not None:
        spans.append((start, end - start))
    return spans


def plot_gait(
    path: Path,
    times: np.ndarray,
    strata: Sequence[str],
    contacts_of: dict[str, frozenset[str]],
    contact_names: Sequence[str],
    contact_labels: dict[str, str],
    title: str,
) -> None:
    """Save the gait diagram: a bar where each contact holds, segment by segment."""
    height = GAIT_EXTRA_HEIGHT + GAIT_ROW_HEIGHT * len(contact_names)
    fig = Figure(figsize=(GAIT_FIGURE_WIDTH, height), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for row, c in enumerate(contact_names):
        held = [c in contacts_of[s] for s in strata]
        ax.broken_barh(contact_spans(times, held), (row - 0.35, 0.7), color="tab:brown")
    ax.set_yticks(range(len(contact_names)))
    ax.set_yticklabels([contact_labels.get(c, c) for c in contact_names])
    ax.set_xlabel("time")
    ax.set_title(title + " (bars: on the ground / in contact)")
    ax.set_xlim(0, times[-1] if len(times) else 1)
    fig.tight_layout()
    fig.savefig(path)
