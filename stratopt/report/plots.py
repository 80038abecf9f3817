"""Figures of plans (matplotlib's Agg canvas, without pyplot and its global figure state).

* :func:`plot_path`: the reference point's path in two chosen coordinates, with the described points
  ("o"), the reached points ("+") and the inserted points ("*"), as in the paper's Figs. 2-5;
* :func:`plot_gait`: which contacts hold over time (one row per contact), the gait diagram;
* the ``*_figure`` functions return the :class:`~matplotlib.figure.Figure` instead of writing a
  file (the ``PlanResult.plot_*`` methods of the API): path, states, inputs (steps and ramps as
  executed), strata timeline, errors at the waypoints.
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
    """Save the path figure (:func:`path_figure`) to ``path`` (PNG)."""
    path_figure(samples, x0, desired, reached, kinds, axes, state_names, title).savefig(path)


def path_figure(
    samples: Sequence[tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    desired: Sequence[np.ndarray],
    reached: Sequence[np.ndarray],
    kinds: Sequence[str],
    axes: tuple[int, int],
    state_names: Sequence[str],
    title: str,
) -> Figure:
    """The path in coordinates ``axes`` with the described ("o"), reached ("+") and inserted
    ("*") points; ``samples`` are ``(t, x)`` arrays per segment."""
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
    return fig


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


TIME_FIGURE_SIZE = (9.0, 4.0)
"""Inches: the figures against time."""


def _figure(size: tuple[float, float] = TIME_FIGURE_SIZE) -> Figure:
    fig = Figure(figsize=size, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _switches(ax, times: np.ndarray) -> None:
    """Light vertical lines at the segment boundaries (at most a few hundred)."""
    for t in np.unique(times)[1:-1]:
        ax.axvline(t, color="0.85", lw=0.4, zorder=0)


def states_figure(
    samples: Sequence[tuple[np.ndarray, np.ndarray]],
    times: np.ndarray,
    state_names: Sequence[str],
    title: str,
) -> Figure:
    """Each state against time, from ``(t, x)`` samples per segment."""
    fig = _figure()
    ax = fig.add_subplot()
    if samples:
        t = np.concatenate([s[0] for s in samples])
        x = np.concatenate([s[1] for s in samples])
        for k, name in enumerate(state_names):
            ax.plot(t, x[:, k], lw=1.0, label=name)
    _switches(ax, times)
    ax.set_xlabel("t [s]")
    ax.set_title(title + ": states")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=max(1, len(state_names) // 4))
    fig.tight_layout()
    return fig


def input_polyline(times: np.ndarray, segments: Sequence, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, u_k)`` vertices of input ``k`` as executed: two per segment, ``u`` at its start and
    ``u_end`` (or ``u``) at its end, so steps and ramps are drawn exactly."""
    t = np.repeat(np.asarray(times, dtype=float), 2)[1:-1]
    u = np.empty(2 * len(segments))
    u[0::2] = [s.u[k] for s in segments]
    u[1::2] = [s.final_inputs[k] for s in segments]
    return t, u


def inputs_figure(
    times: np.ndarray, segments: Sequence, input_names: Sequence[str], title: str
) -> Figure:
    """Each input against time, steps and ramps as executed (:func:`input_polyline`)."""
    fig = _figure()
    ax = fig.add_subplot()
    for k, name in enumerate(input_names):
        ax.plot(*input_polyline(times, segments, k), lw=1.0, label=name)
    ax.set_xlabel("t [s]")
    ax.set_title(title + ": inputs")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=max(1, len(input_names) // 4))
    fig.tight_layout()
    return fig


def strata_figure(times: np.ndarray, strata: Sequence[str], title: str) -> Figure:
    """One row per stratum, a bar where the plan is on it (first-visited order)."""
    names = list(dict.fromkeys(strata))
    fig = _figure((GAIT_FIGURE_WIDTH, GAIT_EXTRA_HEIGHT + GAIT_ROW_HEIGHT * max(1, len(names))))
    ax = fig.add_subplot()
    for row, name in enumerate(names):
        spans = contact_spans(np.asarray(times), [s == name for s in strata])
        ax.broken_barh(spans, (row - 0.35, 0.7), color=f"C{row % 10}")
    ax.set_yticks(range(len(names)))
    ax.set_yticklabels(names)
    ax.set_xlabel("t [s]")
    ax.set_xlim(0, times[-1] if len(times) else 1)
    ax.set_title(title + ": strata")
    fig.tight_layout()
    return fig


def errors_figure(errors: Sequence[float], kinds: Sequence[str], title: str) -> Figure:
    """The error at each waypoint on a log scale (a zero error drawn at the axis' floor)."""
    fig = _figure()
    ax = fig.add_subplot()
    e = np.asarray(errors, dtype=float)
    floor = np.finfo(float).tiny
    k = np.arange(1, e.size + 1)
    for kind, marker in (("described", "o"), ("inserted", "*")):
        sel = np.array([w == kind for w in kinds], dtype=bool)
        if sel.any():
            ax.semilogy(k[sel], np.maximum(e[sel], floor), marker, ls="none", label=kind)
    ax.set_xlabel("waypoint")
    ax.set_ylabel("|x(t_k) - x*_k|")
    ax.set_title(title + ": errors")
    ax.grid(True, alpha=0.3, which="both")
    if e.size:
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig
