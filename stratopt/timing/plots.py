"""Plots of a retimed trajectory against its limits (matplotlib, Agg back end).

One row per limited quantity (inputs first, then state rates): velocity on the left, acceleration
on the right, each with its bound as dashed lines at ``+-bound``. Accelerations are piecewise
constant, drawn as steps. Where the velocity jumps (a segment of the plan's own constant-speed
timing starts or ends; :func:`stratopt.timing.trajectory.velocity_jumps`) the acceleration is an
impulse, unbounded: its data carry ``+-inf`` there (:func:`limit_rows`), the step line is broken
and a vertical line spanning the axis marks each impulse, with the count in the axis, as the
report calls that limit "unbounded".
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator

from stratopt.timing.limits import Limits
from stratopt.timing.trajectory import (
    TimedTrajectory,
    acceleration_with_impulses,
    velocity_jumps,
)

ROW_HEIGHT = 1.9
FIGURE_WIDTH = 10.0
LIMIT_STYLE = {"color": "tab:red", "linestyle": "--", "linewidth": 0.9}
TOP_MARGIN = 0.75
"""Inches above the first row (figure title and column titles)."""
BOTTOM_MARGIN = 0.5
"""Inches below the last row (tick labels and the time axis label)."""
SIDE_MARGINS = (0.08, 0.985)
"""Left and right edges of the axes grid as figure fractions (room for the y labels)."""
SPACING = {"wspace": 0.22, "hspace": 0.18}
"""Gaps between the axes (rows share the time axis, so only the last row has tick labels)."""
DPI = 110
IMPULSE_STYLE = {"colors": "tab:purple", "linewidth": 0.7, "alpha": 0.45}
"""Vertical lines marking the unbounded (impulsive) accelerations at velocity jumps."""
IMPULSE_LABEL_POSITION = (0.01, 0.96)
"""Where, in axes fractions, the count of impulses is written (top left)."""
IMPULSE_LABEL_BOX = {"facecolor": "white", "edgecolor": "none", "alpha": 0.85, "pad": 1.5}
VISIBLE_TICK_RTOL = 1e-9
"""Relative slack when keeping the ticks inside an axis' view (matplotlib draws those within
1e-10 of it), see :func:`_only_visible_ticks`."""


@dataclass(frozen=True)
class LimitRow:
    """The data of one row of the figure.

    Attributes
    ----------
    name : str
        The input (``u1``) or the state rate (``phi1'``).
    t, velocity : ndarray (N,)
        Sample times (non-decreasing; a boundary twice) and velocities.
    acceleration : ndarray (N,)
        Sampled accelerations, ``+-inf`` at the samples of a velocity jump
        (:func:`stratopt.timing.trajectory.acceleration_with_impulses`).
    jump_times, jump_sizes : ndarray (J,)
        The velocity jumps (impulses of the acceleration) and ``v(t+) - v(t-)``.
    velocity_bound, acceleration_bound : float or None
        The limits drawn dashed (None: unbounded).
    """

    name: str
    t: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jump_times: np.ndarray
    jump_sizes: np.ndarray
    velocity_bound: float | None
    acceleration_bound: float | None


def limit_rows(traj: TimedTrajectory, limits: Limits) -> list[LimitRow]:
    """The rows :func:`plot_limits` draws: the limited inputs (every moving input when none is
    limited), then the state rates with a state limit."""
    series = []
    names = [u for u in traj.input_names if u in limits.velocity or u in limits.acceleration]
    if not names:
        names = [u for j, u in enumerate(traj.input_names) if np.any(traj.u[:, j])]
    for u in names:
        j = traj.input_names.index(u)
        series.append(
            (u, traj.u[:, j], traj.du[:, j], limits.velocity.get(u), limits.acceleration.get(u))
        )
    if traj.xdot is not None and traj.xddot is not None:
        for x in traj.state_names:
            if x in limits.state_velocity or x in limits.state_acceleration:
                i = traj.state_names.index(x)
                series.append(
                    (
                        f"{x}'",
                        traj.xdot[:, i],
                        traj.xddot[:, i],
                        limits.state_velocity.get(x),
                        limits.state_acceleration.get(x),
                    )
                )
    rows = []
    for name, vel, acc, vb, ab in series:
        times, sizes = velocity_jumps(traj.t, vel)
        rows.append(
            LimitRow(
                name,
                traj.t,
                vel,
                acceleration_with_impulses(traj.t, vel, acc),
                times,
                sizes,
                vb,
                ab,
            )
        )
    return rows


def impulse_marks(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One polyline of vertical marks spanning an axis at ``times``: ``(x, y)`` with
    ``x = (t_1, t_1, nan, t_2, t_2, nan, ...)`` and ``y = (0, 1, nan, ...)`` in the axis' x-data,
    y-axes-fraction transform.

    One path with NaN breaks draws as the separate lines of ``vlines`` do, but is built and
    rendered once, where a collection makes a path per line (thousands for a refined plan).
    """
    times = np.asarray(times, dtype=float)
    x = np.repeat(times, 3)
    x[2::3] = np.nan
    y = np.tile([0.0, 1.0, np.nan], times.size)
    return x, y


def _only_visible_ticks(axis) -> None:
    """Fix ``axis``' major ticks to those its locator places inside the current view.

    The default locator also returns a tick beyond each end of the view; matplotlib builds a tick
    (two lines, a grid line and two labels) for each, then does not draw it: a quarter of the
    ticks of the eight axes of a four-row figure. The labels do not change: the formatter looks
    only at the visible ticks for the offset and the order of magnitude, and the decimals follow
    from the ticks' spacing, which is the same.
    """
    lo, hi = sorted(axis.get_view_interval())
    slack = VISIBLE_TICK_RTOL * (hi - lo)
    locs = [v for v in axis.get_majorticklocs() if lo - slack <= v <= hi + slack]
    axis.set_major_locator(FixedLocator(locs))


def plot_limits(path: Path, traj: TimedTrajectory, limits: Limits, title: str = "") -> Path:
    """Write a PNG of velocities and accelerations over time against their limits."""
    rows = limit_rows(traj, limits)
    height = ROW_HEIGHT * max(1, len(rows)) + TOP_MARGIN + BOTTOM_MARGIN
    fig = Figure(figsize=(FIGURE_WIDTH, height), dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(max(1, len(rows)), 2, sharex=True, squeeze=False)
    # fixed margins instead of tight_layout, which draws the whole figure once more to measure it
    fig.subplots_adjust(
        left=SIDE_MARGINS[0],
        right=SIDE_MARGINS[1],
        top=1 - TOP_MARGIN / height,
        bottom=BOTTOM_MARGIN / height,
        **SPACING,
    )
    any_impulse = False
    for r, row in enumerate(rows):
        ax_v, ax_a = axes[r]
        ax_v.plot(row.t, row.velocity, linewidth=0.8)
        finite = np.where(np.isfinite(row.acceleration), row.acceleration, np.nan)
        ax_a.step(row.t, finite, where="post", linewidth=0.8)
        for ax, bound in ((ax_v, row.velocity_bound), (ax_a, row.acceleration_bound)):
            if bound is not None:
                ax.axhline(bound, **LIMIT_STYLE)
                ax.axhline(-bound, **LIMIT_STYLE)
        if row.jump_times.size:
            any_impulse = True
            ax_a.plot(
                *impulse_marks(row.jump_times),
                transform=ax_a.get_xaxis_transform(),
                color=IMPULSE_STYLE["colors"],
                linewidth=IMPULSE_STYLE["linewidth"],
                alpha=IMPULSE_STYLE["alpha"],
            )
            ax_a.text(
                *IMPULSE_LABEL_POSITION,
                f"unbounded: impulses at {row.jump_times.size} velocity jumps",
                transform=ax_a.transAxes,
                fontsize="small",
                verticalalignment="top",
                color=IMPULSE_STYLE["colors"],
                bbox=IMPULSE_LABEL_BOX,
            )
        ax_v.set_ylabel(row.name if not row.name.endswith("'") else f"d{row.name[:-1]}/dt")
        ax_v.grid(alpha=0.3)
        ax_a.grid(alpha=0.3)
    # the data are all in: the views are final (the rows share one time axis, so one x locator)
    for ax in axes.flat:
        _only_visible_ticks(ax.yaxis)
    _only_visible_ticks(axes[0][0].xaxis)
    axes[0][0].set_title("velocity (limit dashed)")
    axes[0][1].set_title(
        "acceleration (limit dashed; impulses: vertical lines)"
        if any_impulse
        else "acceleration (limit dashed)"
    )
    axes[-1][0].set_xlabel("t [s]")
    axes[-1][1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    path = Path(path)
    fig.savefig(path)
    return path
