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

import numpy as np
from matplotlib import rcParams
from matplotlib.backends.backend_agg import FigureCanvasAgg, get_hinting_flag
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.font_manager import findfont, get_font
from matplotlib.lines import Line2D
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
    "write_animation",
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
SUBPIXELS = 64.0
"""FreeType's 26.6 fixed point: units per pixel of bitmap offsets and descents."""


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


class _Stamp:
    """The per-frame text, drawn into the frame's pixels from cached FreeType glyph bitmaps.

    matplotlib renders a text glyph by glyph, loading each glyph every time, which for this one
    line cost more than all the moving artists together. Here each character is rasterised once
    (:meth:`matplotlib.ft2font.FT2Font.draw_glyphs_to_bitmap` after a space, so that the bitmap
    starts at a known pen position) with the font, size and hinting that ``text`` (a hidden artist
    giving the layout) has, and a line is composed from those bitmaps at the pen positions of the
    characters: the bitmap FreeType would draw for the whole line (the hinted advances are whole
    pixels), placed where matplotlib <= 3.10 placed it.
    """

    def __init__(self, text, renderer) -> None:
        self.prop = text.get_fontproperties()
        self.renderer = renderer
        # the face matplotlib's Agg renderer uses, stretched as it stretches it for hinting
        self.hinting_factor = float(rcParams["text.hinting_factor"] or 1)
        self.font = get_font(findfont(self.prop))
        self.color = np.array(to_rgb(text.get_color()))
        self.left, self.top = text.get_transform().transform(text.get_position())
        self.height = renderer.height
        _, self.lp_height, self.lp_descent = self._metrics("lp")
        self.rise: dict[str, float] = {}
        self.glyphs: dict[str, tuple[np.ndarray, float, float, float]] = {}

    def _metrics(self, s: str) -> tuple[float, float, float]:
        return self.renderer.get_text_width_height_descent(s, self.prop, ismath=False)

    def baseline_offset(self, key: str, sample: str) -> float:
        """Distance from the top of the text box to the baseline for lines like ``sample``
        (matplotlib's layout: the line's height and descent, at least those of ``"lp"``)."""
        if key not in self.rise:
            _, h, d = self._metrics(sample)
            self.rise[key] = max(h, self.lp_height) - max(d, self.lp_descent)
        return self.rise[key]

    def _advance(self, ch: str) -> float:
        """Hinted advance of ``ch`` in pixels, from the glyph's own metrics.

        FreeType's ``horiAdvance`` is in 1/64 pixel of a face stretched ``hinting_factor`` times
        horizontally (matplotlib <= 3.10; 3.11 dropped the stretch). The pen positions
        ``FT2Font.set_text`` returns are not used: matplotlib 3.9 returns them in memory it has
        already released, so they are sometimes garbage (measured: the advance of ``"s"`` read
        ``9e-309`` in one process of three, and the stamped line came out 4.8 px short).
        """
        glyph = self.font.load_char(ord(ch), flags=get_hinting_flag())
        return glyph.horiAdvance / (SUBPIXELS * self.hinting_factor)

    def _glyph(self, ch: str) -> tuple[np.ndarray, float, float, float]:
        """Bitmap of ``" " + ch + " "``, rows below the baseline, pen of ``ch`` in the bitmap and
        the advance of ``ch`` (pixels)."""
        if ch not in self.glyphs:
            font = self.font
            font.clear()
            font.set_size(self.prop.get_size_in_points(), self.renderer.dpi)
            lead, advance = self._advance(" "), self._advance(ch)
            font.clear()
            font.set_size(self.prop.get_size_in_points(), self.renderer.dpi)
            font.set_text(f" {ch} ", 0.0, flags=get_hinting_flag())
            font.draw_glyphs_to_bitmap(antialiased=True)
            self.glyphs[ch] = (
                font.get_image().copy(),
                font.get_descent() / SUBPIXELS,
                lead,
                advance,
            )
        return self.glyphs[ch]

    def paint(self, rgba: np.ndarray, s: str, rise: float) -> None:
        """Draw ``s`` into ``rgba`` (H, W, 4 uint8), ``rise`` below the anchor (``baseline_offset``)."""
        baseline = self.height - (self.top - rise)  # rows downwards
        origin = round(self.left)
        placed = []
        pen = 0.0
        for ch in s:
            image, descent, lead, advance = self._glyph(ch)
            if image.any():  # not a space
                bottom = round(baseline + descent) + 1
                placed.append((image, origin + round(pen - lead), bottom - image.shape[0]))
            pen += advance
        if not placed:
            return
        x0 = max(0, min(x for _, x, _ in placed))
        y0 = max(0, min(y for _, _, y in placed))
        x1 = min(rgba.shape[1], max(x + im.shape[1] for im, x, _ in placed))
        y1 = min(rgba.shape[0], max(y + im.shape[0] for im, _, y in placed))
        if x1 <= x0 or y1 <= y0:
            return
        coverage = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        for image, x, y in placed:
            c0, r0 = max(x, x0), max(y, y0)
            c1, r1 = min(x + image.shape[1], x1), min(y + image.shape[0], y1)
            if c1 > c0 and r1 > r0:
                part = coverage[r0 - y0 : r1 - y0, c0 - x0 : c1 - x0]
                np.maximum(part, image[r0 - y : r1 - y, c0 - x : c1 - x], out=part)
        alpha = coverage[:, :, None] / 255.0
        region = rgba[y0:y1, x0:x1, :3]
        region[:] = np.rint(region * (1.0 - alpha) + 255.0 * self.color * alpha).astype(np.uint8)


def _palette(frames: Sequence[Image.Image]) -> Image.Image:
    """One palette (a "P" image) for all frames, from ``frames`` side by side.

    Pillow's fast octree is several times faster than its median cut here and maps the frames
    closer to their colours (antialiased edges between few distinct colours).
    """
    width, height = frames[0].size
    montage = Image.new("RGB", (width, height * len(frames)))
    for k, im in enumerate(frames):
        montage.paste(im, (0, k * height))
    return montage.quantize(colors=PALETTE_COLORS, method=Image.Quantize.FASTOCTREE)


def _save_gif(path: str, indexed: Sequence[np.ndarray], palette: Sequence[int], fps: int) -> None:
    """Write frames of palette indices as a looping GIF.

    Pixels equal to the previous frame's become the transparent index (one past the palette), so
    a frame stores only what changed; Pillow then crops each frame to the changed box. Doing this
    here, rather than with Pillow's ``optimize``, spares it a palette optimisation and RGBA
    comparison per frame, for the same pixels and about the same size.
    """
    transparent = len(palette) // 3
    colors = [*palette, 0, 0, 0]
    images = []
    previous = None
    for idx in indexed:
        shown = idx if previous is None else np.where(idx == previous, transparent, idx)
        im = Image.fromarray(shown.astype(np.uint8))
        im.putpalette(colors)
        images.append(im)
        previous = idx
    images[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=int(1000 / fps),
        loop=0,
        transparency=transparent,
        optimize=False,
    )


def _write_gif(
    path: Path, fig, draw_frame, artists: Sequence, frames: int, fps: int, stamp=None
) -> int:
    """Render ``frames`` frames into a temporary GIF next to ``path`` and move it into place.

    The static part of the figure is rendered once; each frame restores it and draws the
    ``artists`` that ``draw_frame(f)`` updated, then ``stamp(f, rgba)`` paints into the pixels.
    A few frames spread over the animation are rendered first to build the single palette, to
    which every frame is mapped as soon as it is rendered (only palette indices are kept).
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
        width, height = canvas.get_width_height()

        def render(f: int) -> Image.Image:
            draw_frame(f)
            canvas.restore_region(background)
            for artist in artists:
                fig.draw_artist(artist)
            buffer = canvas.buffer_rgba()
            if stamp is not None:
                stamp(f, np.asarray(buffer))
            return Image.frombuffer("RGBA", (width, height), buffer, "raw", "RGBA", 0, 1).convert(
                "RGB"
            )

        step = max(1, frames // PALETTE_SAMPLE_FRAMES)
        palette = _palette([render(f) for f in range(0, frames, step)[:PALETTE_SAMPLE_FRAMES]])
        indexed = [
            np.asarray(render(f).quantize(palette=palette, dither=Image.Dither.NONE))
            for f in range(frames)
        ]
        # older Pillow releases pad the palette to 256 colours; the frames use the first ones
        _save_gif(tmp, indexed, palette.getpalette()[: 3 * PALETTE_COLORS], fps)
        os.chmod(tmp, published_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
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
    fig = Figure(figsize=FIGURE_SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.25)
    ax.xaxis.set_major_locator(MaxNLocator(TICKS))
    ax.yaxis.set_major_locator(MaxNLocator(TICKS))
    ax.tick_params(labelsize=7)
    progress_line = fig.add_artist(
        Line2D([0.0, 0.0], [0.004, 0.004], transform=fig.transFigure, color="k", lw=3)
    )
    # laid out by matplotlib, drawn by _Stamp (never rendered itself)
    label = ax.text(
        0.01, 0.99, "", transform=ax.transAxes, va="top", fontsize=8, family="monospace"
    )
    label.set_visible(False)
    texts = [f"t = {times[f]:7.3f} s   stratum {strata[int(seg[f])]}" for f in range(frames)]

    def progress(f: int) -> None:
        progress_line.set_xdata([0.0, (f + 1) / frames])

    if drawing is None:
        draw, artists = _generic(ax, dense, states, state_names, title)
    else:
        draw, artists = _robot(
            ax, drawing, parameters or {}, dense, states, seg, strata, contacts_of, title
        )

    def draw_frame(f: int) -> None:
        draw(f)
        progress(f)

    fig.tight_layout()
    stamp = None

    def paint(f: int, rgba: np.ndarray) -> None:
        nonlocal stamp
        if stamp is None:  # the layout is final once the background is drawn
            stamp = _Stamp(label, fig.canvas.get_renderer())
        stratum = strata[int(seg[f])]
        rise = stamp.baseline_offset(stratum, f"t = {0.0:7.3f} s   stratum {stratum}")
        stamp.paint(rgba, texts[f], rise)

    size = _write_gif(
        Path(path), fig, draw_frame, [*artists, progress_line], frames, fps, stamp=paint
    )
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
        # one artist for all legs of a group (they are on the ground or lifted together): the
        # segments are separated by NaNs, each drawn (caps, dashes) as a line of its own
        (line,) = ax.plot([], [], "-", color=color, lw=2.0, zorder=4)
        (feet,) = ax.plot([], [], "o", color=color, ms=FOOT_SIZE, zorder=5)
        legs.append((group, color, line, feet))
    # a legend is costly to redraw at every frame; one line of text says the same
    key = ", ".join(f"{c.split(':')[-1]}: {g.name}" for g, c, _, _ in legs)
    ax.set_title(title + (f"\n{key}; dashed: lifted" if key else ""), fontsize=8)
    poses = np.array([g["pose"][:2] for g in geometry])

    def draw(f: int) -> None:
        geo = geometry[f]
        trail.set_data(poses[: f + 1, 0], poses[: f + 1, 1])
        if drawing.body:
            body.set_xy(np.array(geo["body"]))
        holding = contacts_of.get(strata[int(seg[f])], frozenset())
        for (group, color, line, feet), pairs in zip(legs, geo["legs"], strict=True):
            down = group.contact is None or group.contact in holding
            xs = [v for hip, tip in pairs for v in (hip[0], tip[0], np.nan)]
            ys = [v for hip, tip in pairs for v in (hip[1], tip[1], np.nan)]
            line.set_data(xs, ys)
            line.set_linestyle("-" if down else "--")
            line.set_alpha(1.0 if down else LIFTED_ALPHA)
            feet.set_data([tip[0] for _, tip in pairs], [tip[1] for _, tip in pairs])
            feet.set_markerfacecolor(color if down else "white")
            feet.set_alpha(1.0 if down else LIFTED_ALPHA)

    # all legs below all feet, as their z-orders say
    moving = [trail, body, *(a[2] for a in legs), *(a[3] for a in legs)]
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


def write_animation(
    path: Path, fig, draw_frame, artists: Sequence, frames: int, fps: int
) -> AnimationInfo:
    """A GIF of ``frames`` frames of an Agg figure whose ``artists`` ``draw_frame(f)`` updates.

    The rest of the figure is drawn once (the background), each frame redraws only the
    ``artists`` over it; one palette for all frames; written atomically (as :func:`animate_run`).
    """
    if not (1 <= frames <= MAX_FRAMES):
        raise ValueError(f"frames must be in 1..{MAX_FRAMES}, got {frames}")
    size = _write_gif(Path(path), fig, draw_frame, artists, frames, fps)
    return AnimationInfo(Path(path), frames, fps, size)
