"""GIF animations of relocation plans, drawn from the plan's re-simulation and its world model.

* **Model A** (fingers on a terrain, ``configs/stair_*.yaml``): the side view. The terrain's
  material (where the model's obstacle clearance is negative) is drawn once, grey; each frame
  shows the body point ``(b, c)``, a leg from it to every tip ``(X_i, Z_i)``, and the tips, filled
  while the finger stands on a surface of the running stratum (its assignment) and hollow while
  it is lifted; the tips' whole paths are drawn faintly behind.
* **Model B** (a regrasp of a polygonal object, ``configs/regrasp*.yaml``): the top view in the
  world frame. Each frame shows the object's outline at its pose (the palm frame carries it,
  ``p + R(theta) c`` for each corner ``c`` in the palm frame), the palm frame's axes and the tips,
  hollow while lifted (``height > 0``).

Frames are taken at equally spaced times of the re-simulated motion (the plan's own clock), with
the states read from the integrator's dense samples (:func:`stratopt.report.animate.sample_states`);
the GIF is written atomically by :func:`stratopt.report.animate.write_animation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon as MplPolygon

from stratopt.manipulation.figures import FINGER_COLOURS
from stratopt.report.animate import (
    DEFAULT_FPS,
    DEFAULT_FRAMES,
    AnimationInfo,
    frame_times,
    sample_states,
    write_animation,
)
from stratopt.simulate import HybridSimulation

__all__ = ["TOP_VIEW_FINGER_COLOURS", "animate_relocation", "is_top_view_model"]

TOP_VIEW_FINGER_COLOURS = ("tab:blue", "tab:red", "tab:green")
"""Colours of fingers 1, 2, 3 in model B's figures (the side view's are those of
:data:`stratopt.manipulation.figures.FINGER_COLOURS`)."""
FIGURE_SIZE = (6.4, 4.0)
TOP_VIEW_SIZE = (5.6, 5.6)
DPI = 90
TERRAIN_COLOUR = "0.85"
TRAIL_ALPHA = 0.35
MARGIN = 0.08
"""Margin around everything drawn, in model units (metres)."""
TERRAIN_DEPTH = 0.2
"""How far below the lowest tip the side view shows the material."""
GRID_POINTS = (500, 250)
"""Samples of the side view's material grid along X and Z."""
PALM_AXIS = 0.04
"""Length of the palm frame's axes in the top view."""
TIP_SIZE = 7.0
LEG_WIDTH = 1.0


def is_top_view_model(model) -> bool:
    """Whether ``model`` is drawn from above (model B: an object polygon carried by the palm)."""
    geometry = getattr(model, "geometry", None)
    return hasattr(model, "to_palm") and getattr(geometry, "polygon", None) is not None


def animate_relocation(
    path: Path,
    model,
    simulation: HybridSimulation,
    strata: Sequence[str],
    title: str,
    *,
    frames: int = DEFAULT_FRAMES,
    fps: int = DEFAULT_FPS,
) -> AnimationInfo:
    """Write the GIF of a relocation plan (module docstring).

    Parameters
    ----------
    path : Path
        The GIF file (written atomically).
    model
        The world's model the plan was checked against (a ``ManipulationModel`` or a
        ``RegraspModel``: :func:`stratopt.relocation.record.truth_from_record` rebuilds it).
    simulation : HybridSimulation
        The plan's re-simulation (its dense samples).
    strata : sequence of str
        The stratum of each segment.
    title : str
        Shown above the view, with the time and the running stratum.
    frames, fps : int
        Frame count and rate.
    """
    duration = float(simulation.times[-1] - simulation.times[0])
    times = simulation.times[0] + frame_times(duration, frames)
    states, segment = sample_states(times, simulation.times, simulation.samples)
    running = [strata[int(k)] for k in segment]
    dense = np.concatenate([ys for _, ys in simulation.samples])
    if is_top_view_model(model):
        fig, draw, artists = _top_view(model, states, dense, times, running, title)
    else:
        fig, draw, artists = _side_view(model, states, dense, times, running, title)
    return write_animation(Path(path), fig, draw, artists, len(times), fps)


def _colours(fingers: Sequence[str], palette: Sequence[str]) -> dict[str, str]:
    return {f: palette[k % len(palette)] for k, f in enumerate(fingers)}


def _stamp(title: str, t: float, stratum: str) -> str:
    return f"{title}\nt = {t:8.3f} s   stratum {stratum}"


def _side_view(model, states, dense, times, running, title: str):
    """Model A: terrain, body, legs and tips in the ``(X, Z)`` plane."""
    fingers = model.finger_names
    tips = np.array([model.tips(y) for y in states])
    trail = np.array([model.tips(y) for y in dense])
    roles = model.palm_roles or {}
    b_i = model.state_index(roles["travel"]) if roles else 0
    c_i = model.state_index(roles["height"]) if roles else 1
    xs = np.concatenate([trail[:, :, 0].ravel(), dense[:, b_i]])
    zs = np.concatenate([trail[:, :, 1].ravel(), dense[:, c_i]])
    lo_x, hi_x = float(xs.min()) - MARGIN, float(xs.max()) + MARGIN
    lo_z, hi_z = float(zs.min()) - TERRAIN_DEPTH, float(zs.max()) + MARGIN
    fig = Figure(figsize=FIGURE_SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    grid_x, grid_z = np.meshgrid(
        np.linspace(lo_x, hi_x, GRID_POINTS[0]), np.linspace(lo_z, hi_z, GRID_POINTS[1])
    )
    solid = model.clearance_grid(grid_x, grid_z) < 0
    ax.contourf(grid_x, grid_z, solid, levels=[0.5, 1.5], colors=[TERRAIN_COLOUR])
    colours = _colours(fingers, FINGER_COLOURS)
    for k, f in enumerate(fingers):
        ax.plot(trail[:, k, 0], trail[:, k, 1], "-", color=colours[f], lw=0.8, alpha=TRAIL_ALPHA)
    ax.plot(dense[:, b_i], dense[:, c_i], "-", color="k", lw=0.8, alpha=TRAIL_ALPHA)
    ax.set_xlim(lo_x, hi_x)
    ax.set_ylim(lo_z, hi_z)
    ax.set_aspect("equal")
    ax.set_xlabel("X")
    ax.set_ylabel("Z")
    legs = {f: ax.plot([], [], "-", color="0.35", lw=LEG_WIDTH)[0] for f in fingers}
    (body,) = ax.plot([], [], "s", color="k", ms=TIP_SIZE - 1)
    markers = {f: ax.plot([], [], "o", color=colours[f], ms=TIP_SIZE)[0] for f in fingers}
    label = ax.set_title(_stamp(title, times[0], running[0]), fontsize=8)  # room for 2 lines
    fig.tight_layout()

    def draw(j: int) -> None:
        b, c = states[j, b_i], states[j, c_i]
        standing = model.assignment_of(running[j])
        body.set_data([b], [c])
        for k, f in enumerate(fingers):
            X, Z = tips[j, k]
            legs[f].set_data([b, X], [c, Z])
            markers[f].set_data([X], [Z])
            markers[f].set_markerfacecolor(colours[f] if f in standing else "white")
        label.set_text(_stamp(title, times[j], running[j]))

    artists = [*legs.values(), body, *markers.values(), label]
    return fig, draw, artists


def _top_view(model, states, dense, times, running, title: str):
    """Model B: the object at its pose, the palm frame and the tips, world frame from above."""
    from stratopt.manipulation.regrasp import rotation

    fingers = model.finger_names
    corners = model.geometry.polygon.closed()

    def world(x):
        p, R = np.asarray(x[:2], dtype=float), rotation(x[2])
        outline = np.array([p + R @ model.to_palm(x, c) for c in corners])
        tips = {f: p + R @ model.tip(x, f) for f in fingers}
        return p, R, outline, tips

    views = [world(x) for x in states]
    reach = np.vstack([v[2] for v in views] + [v[0][None] for v in views])
    reach = np.vstack([reach, *[np.array(list(v[3].values())) for v in views]])
    lo, hi = reach.min(axis=0) - MARGIN, reach.max(axis=0) + MARGIN
    fig = Figure(figsize=TOP_VIEW_SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    palm_path = np.array([v[0] for v in (world(x) for x in dense[:: max(1, len(dense) // 400)])])
    ax.plot(palm_path[:, 0], palm_path[:, 1], "-", color="k", lw=0.8, alpha=TRAIL_ALPHA)
    fill = ax.add_patch(MplPolygon(views[0][2], closed=True, color=TERRAIN_COLOUR))
    (outline,) = ax.plot([], [], "-k", lw=1.5)
    axes = [ax.plot([], [], "-", color="tab:gray", lw=1.2)[0] for _ in range(2)]
    (palm,) = ax.plot([], [], "s", color="tab:gray", ms=TIP_SIZE - 2)
    colours = _colours(fingers, TOP_VIEW_FINGER_COLOURS)
    markers = {f: ax.plot([], [], "o", color=colours[f], ms=TIP_SIZE)[0] for f in fingers}
    label = ax.set_title(_stamp(title, times[0], running[0]), fontsize=8)  # room for 2 lines
    fig.tight_layout()

    def draw(j: int) -> None:
        p, R, shape, tips = views[j]
        fill.set_xy(shape)
        outline.set_data(shape[:, 0], shape[:, 1])
        for line, e in zip(axes, (R @ [PALM_AXIS, 0.0], R @ [0.0, PALM_AXIS]), strict=True):
            line.set_data([p[0], p[0] + e[0]], [p[1], p[1] + e[1]])
        palm.set_data([p[0]], [p[1]])
        for f in fingers:
            lifted = model.height(states[j], f) > 0
            markers[f].set_data([tips[f][0]], [tips[f][1]])
            markers[f].set_markerfacecolor("white" if lifted else colours[f])
        label.set_text(_stamp(title, times[j], running[j]))

    artists = [fill, outline, *axes, palm, *markers.values(), label]
    return fig, draw, artists
