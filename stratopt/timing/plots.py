"""Plots of a retimed trajectory against its limits (matplotlib, Agg back end).

One row per limited quantity (inputs first, then state rates): velocity on the left, acceleration
on the right, each with its bound as dashed lines at ``+-bound``. Accelerations are piecewise
constant, drawn as steps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator

from stratopt.timing.limits import Limits
from stratopt.timing.trajectory import TimedTrajectory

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
VISIBLE_TICK_RTOL = 1e-9
"""Relative slack when keeping the ticks inside an axis' view (matplotlib draws those within
1e-10 of it), see :func:`_only_visible_ticks`."""


def _quantities(traj: TimedTrajectory, limits: Limits) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(name, velocity samples, acceleration samples)`` of the quantities to show."""
    out = []
    names = [u for u in traj.input_names if u in limits.velocity or u in limits.acceleration]
    if not names:
        names = [u for j, u in enumerate(traj.input_names) if np.any(traj.u[:, j])]
    for u in names:
        j = traj.input_names.index(u)
        out.append((u, traj.u[:, j], traj.du[:, j]))
    if traj.xdot is not None and traj.xddot is not None:
        for x in traj.state_names:
            if x in limits.state_velocity or x in limits.state_acceleration:
                i = traj.state_names.index(x)
                out.append((f"{x}'", traj.xdot[:, i], traj.xddot[:, i]))
    return out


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
    rows = _quantities(traj, limits)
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
    for r, (name, vel, acc) in enumerate(rows):
        base = name.rstrip("'")
        is_state = name.endswith("'")
        vb = (limits.state_velocity if is_state else limits.velocity).get(base)
        ab = (limits.state_acceleration if is_state else limits.acceleration).get(base)
        ax_v, ax_a = axes[r]
        ax_v.plot(traj.t, vel, linewidth=0.8)
        ax_a.step(traj.t, acc, where="post", linewidth=0.8)
        for ax, bound in ((ax_v, vb), (ax_a, ab)):
            if bound is not None:
                ax.axhline(bound, **LIMIT_STYLE)
                ax.axhline(-bound, **LIMIT_STYLE)
        ax_v.set_ylabel(name if not is_state else f"d{base}/dt")
        ax_v.grid(alpha=0.3)
        ax_a.grid(alpha=0.3)
    # the data are all in: the views are final (the rows share one time axis, so one x locator)
    for ax in axes.flat:
        _only_visible_ticks(ax.yaxis)
    _only_visible_ticks(axes[0][0].xaxis)
    axes[0][0].set_title("velocity (limit dashed)")
    axes[0][1].set_title("acceleration (limit dashed)")
    axes[-1][0].set_xlabel("t [s]")
    axes[-1][1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    path = Path(path)
    fig.savefig(path)
    return path
