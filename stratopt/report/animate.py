"""GIF animations of runs (matplotlib + Pillow, headless).

With a problem's ``drawing:`` section (:mod:`stratopt.config.drawing`) the robot is drawn from
above: its body polygon at the pose given by the states, each leg group on the ground (solid, filled
foot) where its contact holds on the current stratum and lifted (dashed, hollow foot) elsewhere,
with the path of the body frame behind it. Without one, the reference point moves along its path in
the first two states. Frames are taken at equally spaced times of the re-simulated trajectory
(linear interpolation between the integrator's dense samples); the file is written atomically.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.patches import Polygon
from matplotlib.ticker import MaxNLocator
from PIL import Image

from stratopt.io import published_mode

__all__ = [
    "DEFAULT_FPS",
    "DEFAULT_FRAMES",
    "MAX_FPS",
    "MAX_FRAMES",
    "AnimationInfo",
    "animate_run",
    "frame_times",
    "sample_states",
]

DEFAULT_FRAMES = 80
"""Frames of a GIF (8 s at the default rate); keeps files well below 2 MB."""
DEFAULT_FPS = 10
TICKS = 5
MAX_FRAMES = 600
MAX_FPS = 50
FIGURE_SIZE = (6.0, 4.2)
DPI = 72
TRAIL_COLOR = "tab:gray"
BODY_COLOR = "0.85"
DEFAULT_LEG_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
LIFTED_ALPHA = 0.45
FOOT_SIZE = 5.0
GENERIC_MARGIN_FRACTION = 0.08
PALETTE_COLORS = 96
"""Colours of the GIF's single palette."""
PALETTE_SAMPLE_FRAMES = 6
"""Frames the palette is built from (spread over the animation)."""
PATH_SAMPLES = 300
"""Samples of the dense trajectory drawn as the body frame's path."""


@dataclass(frozen=True)
class AnimationInfo:
    """What was written: the file, its frame count and rate, and its size in bytes."""

    path: Path
    frames: int
    fps: int
    bytes: int


def frame_times(duration: float, frames: int) -> np.ndarray:
    """``frames`` equally spaced times on ``[0, duration]`` (both ends included)."""
    return np.linspace(0.0, max(0.0, float(duration)), int(frames))


def sample_states(
    times: np.ndarray,
    boundary_times: np.ndarray,
    samples: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray]:
    """States and segment indices at ``times`` from a simulation's per-segment dense samples.

    Parameters
    ----------
    times : ndarray (F,)
    boundary_times : ndarray (S+1,)
        Segment boundaries (``HybridSimulation.times``).
    samples : sequence of (t, x)
        Per segment, times ``(N_k,)`` and states ``(N_k, n)`` (``HybridSimulation.samples``).

    Returns
    -------
    states : ndarray (F, n)
    segment : ndarray (F,) of int
        The segment running at each time (the last one that has started; zero-length segments
        are never chosen unless every segment has zero length).
    """
    n_seg = len(samples)
    if n_seg == 0:
        raise ValueError("a plan without segments cannot be animated")
    idx = np.searchsorted(boundary_times, times, side="right") - 1
    idx = np.clip(idx, 0, n_seg - 1)
    out = np.empty((len(times), samples[0][1].shape[1]))
    for f, (t, k) in enumerate(zip(times, idx, strict=True)):
        # step back over zero-length segments so that the drawn stratum is one that moves
        while k > 0 and boundary_times[k + 1] <= boundary_times[k] and t <= boundary_times[k]:
            k -= 1
        idx[f] = k
        ts, ys = samples[k]
        if len(ts) == 1 or ts[-1] <= ts[0]:
            out[f] = ys[-1]
        else:
            out[f] = [np.interp(t, ts, ys[:, j]) for j in range(ys.shape[1])]
    return out, idx


class _BlittingPillowWriter(PillowWriter):
    """matplotlib's PillowWriter, grabbing the canvas as it was last blitted.

    ``PillowWriter.grab_frame`` re-renders the whole figure (axes, ticks, text) for every frame;
    here the static part is rendered once and each frame only redraws the moving artists
    (:func:`_write_gif`), which is several times faster for the same pixels.
    """

    def grab_frame(self, **savefig_kwargs) -> None:
        canvas = self.fig.canvas
        width, height = canvas.get_width_height()
        image = Image.frombuffer("RGBA", (width, height), bytes(canvas.buffer_rgba()), "raw")
        self._frames.append(image.convert("RGB"))

    def finish(self) -> None:
        """Save with one palette for all frames (built from a few of them), so that Pillow maps
        each frame to it instead of running a median cut per frame."""
        frames = self._frames
        picks = frames[:: max(1, len(frames) // PALETTE_SAMPLE_FRAMES)][:PALETTE_SAMPLE_FRAMES]
        width, height = picks[0].size
        montage = Image.new("RGB", (width, height * len(picks)))
        for k, im in enumerate(picks):
            montage.paste(im, (0, k * height))
        palette = montage.quantize(colors=PALETTE_COLORS, method=Image.Quantize.MEDIANCUT)
        indexed = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in frames]
        indexed[0].save(
            self.outfile,
            save_all=True,
            append_images=indexed[1:],
            duration=int(1000 / self.fps),
            loop=0,
        )


def _write_gif(path: Path, fig, draw_frame, artists: Sequence, frames: int, fps: int) -> int:
    """Grab ``frames`` frames into a temporary GIF next to ``path`` and move it into place.

    The static part of the figure is rendered once; each frame restores it and draws the
    ``artists`` that ``draw_frame(f)`` updated.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp.gif")
    os.close(fd)
    try:
        for artist in artists:
            artist.set_animated(True)
        canvas = fig.canvas
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        writer = _BlittingPillowWriter(fps=fps)
        with writer.saving(fig, tmp, DPI):
            for f in range(frames):
                draw_frame(f)
                canvas.restore_region(background)
                for artist in artists:
                    fig.draw_artist(artist)
                writer.grab_frame()
        os.chmod(tmp, published_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return path.stat().st_size


def animate_run(
    path: Path,
    boundary_times: np.ndarray,
    samples: Sequence[tuple[np.ndarray, np.ndarray]],
    strata: Sequence[str],
    contacts_of: Mapping[str, frozenset[str]],
    state_names: Sequence[str],
    title: str,
    *,
    drawing=None,
    parameters: Mapping | None = None,
    frames: int = DEFAULT_FRAMES,
    fps: int = DEFAULT_FPS,
) -> AnimationInfo:
    """Write a GIF of a run to ``path``.

    Parameters
    ----------
    path : Path
        The GIF file.
    boundary_times, samples : from :class:`stratopt.simulate.HybridSimulation`
        Segment boundaries and dense samples of the re-simulated plan.
    strata : sequence of str
        Stratum of each segment.
    contacts_of : mapping stratum -> frozenset of contact names
        The contacts that hold on each stratum (which leg groups are on the ground).
    state_names : sequence of str
    title : str
    drawing : stratopt.config.drawing.DrawingSpec, optional
        The problem's ``drawing:`` section; None draws the reference point in the first two states.
    parameters : mapping sympy.Symbol -> float, optional
        Parameter values for the drawing's expressions.
    frames, fps : int
        Number of frames (``1..MAX_FRAMES``) and frames per second (``1..MAX_FPS``).

    Returns
    -------
    AnimationInfo
    """
    if not (1 <= frames <= MAX_FRAMES):
        raise ValueError(f"frames must be in 1..{MAX_FRAMES}, got {frames}")
    if not (1 <= fps <= MAX_FPS):
        raise ValueError(f"fps must be in 1..{MAX_FPS}, got {fps}")
    boundary_times = np.asarray(boundary_times, dtype=float)
    duration = float(boundary_times[-1]) if len(boundary_times) else 0.0
    times = frame_times(duration, frames)
    states, seg = sample_states(times, boundary_times, samples)
    dense = np.concatenate([ys for _, ys in samples])
    fig, ax = plt.subplots(figsize=FIGURE_SIZE, dpi=DPI)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.25)
    ax.xaxis.set_major_locator(MaxNLocator(TICKS))
    ax.yaxis.set_major_locator(MaxNLocator(TICKS))
    ax.tick_params(labelsize=7)
    progress_line = fig.add_artist(
        plt.Line2D([0.0, 0.0], [0.004, 0.004], transform=fig.transFigure, color="k", lw=3)
    )
    label = ax.text(
        0.01, 0.99, "", transform=ax.transAxes, va="top", fontsize=8, family="monospace"
    )

    def stamp(f: int) -> None:
        frac = (f + 1) / frames
        progress_line.set_xdata([0.0, frac])
        stratum = strata[int(seg[f])]
        label.set_text(f"t = {times[f]:7.3f} s   stratum {stratum}")

    if drawing is None:
        draw, artists = _generic(ax, dense, states, state_names, title)
    else:
        draw, artists = _robot(
            ax, drawing, parameters or {}, dense, states, seg, strata, contacts_of, title
        )

    def draw_frame(f: int) -> None:
        draw(f)
        stamp(f)

    fig.tight_layout()
    size = _write_gif(Path(path), fig, draw_frame, [*artists, label, progress_line], frames, fps)
    return AnimationInfo(Path(path), frames, fps, size)


def _limits(ax, xs: np.ndarray, ys: np.ndarray, margin: float) -> None:
    x0, x1 = float(np.min(xs)) - margin, float(np.max(xs)) + margin
    y0, y1 = float(np.min(ys)) - margin, float(np.max(ys)) + margin
    ax.set_xlim(x0, x1 if x1 > x0 else x0 + 1.0)
    ax.set_ylim(y0, y1 if y1 > y0 else y0 + 1.0)


def _generic(ax, dense: np.ndarray, states: np.ndarray, names: Sequence[str], title: str):
    """The reference point along its path in the first two states (the third when only one)."""
    i, j = (0, 1) if dense.shape[1] > 1 else (0, 0)
    ax.plot(dense[:, i], dense[:, j], "-", color=TRAIL_COLOR, lw=0.8, alpha=0.5)
    (trail,) = ax.plot([], [], "-", color="tab:blue", lw=1.5)
    (point,) = ax.plot([], [], "o", color="tab:red", ms=7)
    span = max(np.ptp(dense[:, i]), np.ptp(dense[:, j]), 1e-9)
    _limits(ax, dense[:, i], dense[:, j], GENERIC_MARGIN_FRACTION * span)
    ax.set_xlabel(names[i])
    ax.set_ylabel(names[j])
    ax.set_title(title, fontsize=10)

    def draw(f: int) -> None:
        trail.set_data(states[: f + 1, i], states[: f + 1, j])
        point.set_data([states[f, i]], [states[f, j]])

    return draw, [trail, point]


def _robot(ax, drawing, parameters, dense, states, seg, strata, contacts_of, title: str):
    """The robot from above: body polygon, legs on the ground or lifted, the path behind it."""
    geometry = [drawing.frame(x, parameters) for x in states]
    margin = float(drawing.margin.subs(dict(parameters)))
    stride = max(1, len(dense) // PATH_SAMPLES)
    pose_path = np.array([drawing.pose_at(x, parameters)[:2] for x in dense[::stride]])
    pts = [p for g in geometry for p in g["body"]]
    pts += [p for g in geometry for group in g["legs"] for pair in group for p in pair]
    pts += [tuple(g["pose"][:2]) for g in geometry]
    arr = np.array(pts)
    _limits(ax, arr[:, 0], arr[:, 1], margin)
    ax.plot(pose_path[:, 0], pose_path[:, 1], "-", color=TRAIL_COLOR, lw=0.8, alpha=0.5)
    (trail,) = ax.plot([], [], "-", color="k", lw=1.0)
    body = Polygon(
        np.zeros((max(3, len(drawing.body)), 2)),
        closed=True,
        fc=BODY_COLOR,
        ec="k",
        lw=1.0,
        zorder=3,
        visible=bool(drawing.body),
    )
    ax.add_patch(body)
    legs = []
    for g, group in enumerate(drawing.groups):
        color = group.color or DEFAULT_LEG_COLORS[g % len(DEFAULT_LEG_COLORS)]
        artists = []
        for _ in group.legs:
            (line,) = ax.plot([], [], "-", color=color, lw=2.0, zorder=4)
            (foot,) = ax.plot([], [], "o", color=color, ms=FOOT_SIZE, zorder=5)
            artists.append((line, foot))
        legs.append((group, color, artists))
    # a legend is costly to redraw at every frame; one line of text says the same
    key = ", ".join(f"{c.split(':')[-1]}: {g.name}" for g, c, _ in legs)
    ax.set_title(title + (f"\n{key}; dashed: lifted" if key else ""), fontsize=8)
    poses = np.array([g["pose"][:2] for g in geometry])

    def draw(f: int) -> None:
        geo = geometry[f]
        trail.set_data(poses[: f + 1, 0], poses[: f + 1, 1])
        if drawing.body:
            body.set_xy(np.array(geo["body"]))
        holding = contacts_of.get(strata[int(seg[f])], frozenset())
        for (group, color, artists), pairs in zip(legs, geo["legs"], strict=True):
            down = group.contact is None or group.contact in holding
            for (line, foot), (hip, tip) in zip(artists, pairs, strict=True):
                line.set_data([hip[0], tip[0]], [hip[1], tip[1]])
                line.set_linestyle("-" if down else "--")
                line.set_alpha(1.0 if down else LIFTED_ALPHA)
                foot.set_data([tip[0]], [tip[1]])
                foot.set_markerfacecolor(color if down else "white")
                foot.set_alpha(1.0 if down else LIFTED_ALPHA)

    moving = [trail, body, *(a for _, _, artists in legs for pair in artists for a in pair)]
    return draw, moving


def animate_outcome(
    outcome, path: Path, *, frames: int = DEFAULT_FRAMES, fps: int = DEFAULT_FPS
) -> AnimationInfo:
    """GIF of a solved run (:class:`stratopt.pipeline.SolveOutcome`) with its problem's drawing."""
    plan = outcome.plan
    system = outcome.system
    return animate_run(
        path,
        outcome.simulation.times,
        outcome.simulation.samples,
        [s.stratum for s in plan.segments],
        {n: st.contacts for n, st in system.strata.items()},
        plan.state_names,
        f"{plan.name}: {plan.status}",
        drawing=getattr(outcome, "drawing", None),
        parameters=system.parameters,
        frames=frames,
        fps=fps,
    )
