"""Interactive figures of ``report.html``: path, inputs, states, strata timeline, errors, and a
segment table to filter; inline SVG drawn by a small script of stratopt's own
(``interactive.js``), with the data inline: the page stays one self-contained file that loads
nothing.

The data come from the run directory's ``plan.json`` (segments, waypoints, errors) and
``trajectory.csv`` (the independent re-simulation's samples ``t, segment, stratum, x..., u...``),
both written before the report; a directory without them (a comparison) gets no interactive
section. Segment :math:`i` spans :math:`[t_i, t_{i+1}]`, :math:`t_i = \\sum_{j<i} \\tau_j`, its
inputs :math:`u_i + (u^{\\mathrm{end}}_i - u_i)(t - t_i)/\\tau_i` (constant without ``u_end``);
the state shown on hover is linear between the samples.
"""

from __future__ import annotations

import csv
import html
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from stratopt.plan import PLAN_FILE

__all__ = ["MAX_SAMPLES", "figure_data", "interactive_section"]

MAX_SAMPLES = 6000
"""Samples of the trajectory kept in the page (every k-th, the last one always)."""
SIGNIFICANT_DIGITS = 10
"""Digits of the numbers written into the page (far below the plot's resolution)."""
TRAJECTORY_FILE = "trajectory.csv"
STYLE = """
.so-figures h3 { margin-bottom: 0.2rem; }
.so-fig svg { width: 100%; height: auto; display: block; user-select: none; cursor: crosshair;
              font: 11px system-ui, sans-serif; }
.so-hint { color: #555; font-size: 0.88rem; }
.so-tip { position: absolute; display: none; pointer-events: none; background: #fffff4;
          border: 1px solid #999; padding: 0.3rem 0.5rem; font-size: 0.8rem; max-width: 22rem;
          box-shadow: 1px 1px 4px rgba(0,0,0,0.2); z-index: 10; }
.so-tip table { margin: 0.2rem 0 0; font-size: 0.78rem; }
.so-tip td { border: none; padding: 0 0.4rem 0 0; }
.so-legend span { margin-right: 1rem; white-space: nowrap; }
.so-legend i { display: inline-block; width: 1.2rem; height: 0.25rem; vertical-align: middle;
               margin-right: 0.3rem; }
.so-table { max-height: 24rem; overflow-y: auto; display: inline-block; max-width: 100%; }
#so-filter { font-size: 0.9rem; padding: 0.2rem 0.4rem; width: 16rem; max-width: 100%; }
"""
COLORS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
"""The script's colours, in order (the legends name them)."""


def _round(values: np.ndarray) -> list:
    return [float(f"{v:.{SIGNIFICANT_DIGITS}g}") for v in np.asarray(values, dtype=float).ravel()]


def figure_data(directory: Path) -> dict[str, Any] | None:
    """The data of the figures from ``plan.json`` and ``trajectory.csv`` in ``directory``, or
    None when either is missing or is not a plan's (a comparison, a relocation run of another
    format)."""
    directory = Path(directory)
    plan_path, traj_path = directory / PLAN_FILE, directory / TRAJECTORY_FILE
    if not plan_path.is_file() or not traj_path.is_file():
        return None
    try:
        plan = json.loads(plan_path.read_text(encoding="utf-8"))
        states = list(plan["state_names"])
        inputs = list(plan["input_names"])
        segments = list(plan["segments"])
        with traj_path.open(encoding="utf-8", newline="") as handle:
            reader = csv.reader(handle)
            header = next(reader)
            rows = list(reader)
    except (OSError, ValueError, KeyError, TypeError, StopIteration):
        return None
    if header[:3] != ["t", "segment", "stratum"] or header[3 : 3 + len(states)] != states:
        return None
    if not rows or not segments:
        return None
    step = max(1, -(-len(rows) // MAX_SAMPLES))
    keep = rows[::step]
    if keep[-1] is not rows[-1]:
        keep.append(rows[-1])
    strata = list(dict.fromkeys(s["stratum"] for s in segments))
    index = {name: k for k, name in enumerate(strata)}
    try:
        t = np.array([float(r[0]) for r in keep])
        x = np.array([[float(v) for v in r[3 : 3 + len(states)]] for r in keep])
        sample_strata = [index.get(r[2], 0) for r in keep]
        durations = np.array([float(s["duration"]) for s in segments])
        u = [[float(v) for v in s["u"]] for s in segments]
        u_end = [[float(v) for v in (s.get("u_end") or s["u"])] for s in segments]
    except (ValueError, KeyError, TypeError, IndexError):
        return None
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    waypoints = plan.get("waypoints", [])
    errors = [float(e) for e in plan.get("errors", [])]
    ends = [min(int(w.get("segment_end", 0)), len(segments)) for w in waypoints]
    axes = (0, 1) if len(states) > 1 else (0, 0)
    return {
        "name": str(plan.get("name", "")),
        "states": states,
        "inputs": inputs,
        "axes": list(axes),
        "strata": strata,
        "t": _round(t),
        "x": [_round(row) for row in x],
        "sst": sample_strata,
        "segs": {
            "t0": _round(bounds[:-1]),
            "t1": _round(bounds[1:]),
            "stratum": [index[s["stratum"]] for s in segments],
            "label": [str(s.get("label", "")) for s in segments],
            "u": [_round(v) for v in u],
            "ue": [_round(v) for v in u_end],
        },
        "wp": {
            "state": [_round(w["state"]) for w in waypoints],
            "kind": [str(w.get("kind", "described")) for w in waypoints],
            "err": errors[: len(waypoints)] + [0.0] * (len(waypoints) - len(errors)),
            "t": _round(bounds[ends]) if ends else [],
        },
    }


def _script() -> str:
    return resources.files("stratopt.report").joinpath("interactive.js").read_text("utf-8")


def _legend(names: list[str]) -> str:
    items = "".join(
        f'<span><i style="background:{COLORS[k % len(COLORS)]}"></i>{html.escape(n)}</span>'
        for k, n in enumerate(names)
    )
    return f'<p class="so-legend">{items}</p>'


def interactive_section(directory: Path) -> str:
    """The HTML of the interactive figures of the run in ``directory`` (empty without data)."""
    data = figure_data(directory)
    if data is None:
        return ""
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    i, j = data["axes"]
    states, inputs = data["states"], data["inputs"]
    return "\n".join(
        [
            '<section class="so-figures">',
            "<h2>Interactive figures</h2>",
            '<p class="so-hint">Wheel: zoom (along t; the path in both axes), drag: pan, '
            "double-click: reset. Hover: the segment, stratum, time, inputs and state. The "
            "static figures for papers follow below.</p>",
            f"<h3>Path ({html.escape(states[i])}, {html.escape(states[j])}), coloured by "
            "stratum; o described points, green inserted points</h3>",
            _legend(data["strata"]),
            '<div class="so-fig" id="so-path"></div>',
            "<h3>Inputs (as executed: steps and ramps)</h3>",
            _legend(inputs),
            '<div class="so-fig" id="so-inputs"></div>',
            "<h3>States</h3>",
            _legend(states),
            '<div class="so-fig" id="so-states"></div>',
            "<h3>Strata timeline</h3>",
            '<div class="so-fig" id="so-strata"></div>',
            "<h3>Errors at the waypoints</h3>",
            '<div class="so-fig" id="so-errors"></div>',
            "<h3>Segments</h3>",
            '<p><input id="so-filter" type="search" placeholder="filter: stratum or label" '
            'aria-label="filter the segments"> <span id="so-shown" class="so-hint"></span></p>',
            '<div class="so-table"><table><thead><tr><th>#</th><th>stratum</th><th>label</th>'
            f"<th>t0</th><th>duration</th><th>u ({html.escape(', '.join(inputs))})</th></tr>"
            '</thead><tbody id="so-segments"></tbody></table></div>',
            f'<script type="application/json" id="stratopt-data">{payload}</script>',
            f"<script>{_script()}</script>",
            "</section>",
        ]
    )
