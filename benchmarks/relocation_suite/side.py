"""Side-view cases of the relocation suite: seeded random terrain profiles for model A.

Every case is the committed stair robot (``problems/stair_climb.yaml``: two fingers, reach
``s_min = -0.6 <= s_i <= s_max = 0.6``, leg length ``l_min = 0.12 <= c - z_i <= l_max = 0.5``,
finger gap 0.15) on a random piecewise-linear terrain given as a ``terrain.profile``; the
fingers start on the ground and the goal is the last surface (both fingers). Drawn within
these ranges (:data:`RANGES`):

* ``steps`` risers, ``1 <= steps <= 3`` (uniform), each a step up or, with probability
  :data:`DOWN_SHARE`, a step down; with probability :data:`RAMP_SHARE` a riser is drawn as a
  ramp instead (the same rise or drop over a run ``|h| / m``, slope ``m`` in ``[0.2, 0.3]``,
  joined to its neighbours without a riser);
* the first riser at ``x_s`` in ``[0.7, 1.5]``, every rise or drop ``|h|`` in ``[0.06, 0.28]``,
  every step depth in ``[0.5, 0.9]`` (the last surface is unbounded);
* the start spacing ``s_1`` in ``[-0.35, -0.15]``, ``s_2`` in ``[0.15, 0.35]``, body at
  ``b = 0.35``, ``c = 0.40``;
* the run: the committed options with ``max_loops = 3 steps + 3``.

**Feasible by construction** (:func:`feasible_rule`): every rise or drop satisfies
``|h| + clearance <= l_max - l_min - leg_margin`` (0.31: a finger can be lifted over a riser up
with the other on the lower surface, and over the edge of a step down and lowered onto the lower
surface with the other already there), every step is at least
``gap + 2 edge_margin + scan_spacing`` deep (0.46: both fingers fit on it, past the edge
margins, and the leading finger can scan to the next riser), and every ramp's slope is at most
``max_slope`` (0.3: a finger standing on it does not slip, the friction coefficient assumed).
The drawn ranges satisfy all three.

One case in :data:`INFEASIBLE_EVERY` is drawn infeasible instead, cycling through four kinds,
each expected to be refused before any motion with a "not supported" or "out of reach" reason:

* ``too_high``: one rise in ``[0.34, 0.45]`` (above 0.31: no posture oversteps it);
* ``too_deep``: one riser is a step down of ``[0.37, 0.45]`` (deeper than a leg reaches);
* ``slope``: the first riser is a ramp of slope ``[0.4, 0.8]``, steeper than ``max_slope``;
* ``wide_gap``: a gap (a trench :data:`GAP_DEPTH` deep) ``[1.2, 1.6]`` wide, wider than any
  stride (:func:`max_stride`: 0.94).

**The geometry just outside the rule above** (issue 28, item 4): the cases whose index ``i``
has ``i %`` :data:`SHAPE_EVERY` in :data:`SHAPE_SLOTS` are drawn, from their own random stream
``default_rng((seed,`` :data:`SHAPE_STREAM` ``, i))``, as one of four shapes in turn
(:data:`SHAPE_KINDS`; the old case of that index is still drawn, and dropped, so that every
other index keeps its case), each feasible by its stated construction:

* ``narrow``: two rises of the same sign (both up or both down), each ``|h|`` in
  ``[0.06, 0.13]``, around a tread ``[0.22, 0.40]`` deep: shallower than 0.46, so both fingers do
  not fit on it and one must stride (stand on it while the other is on a neighbour). Feasible:
  ``|h_1 + h_2| + clearance <= l_max - l_min - leg_margin`` (0.26 + 0.05 <= 0.36: the leading
  finger lifts from the tread to the surface after it, or lowers to it, with the other on the
  surface before it) and the tread at least ``2 edge_margin + scan_spacing / 2`` = 0.235 deep
  (0.22 drawn: the finger on it stands ``edge_margin`` from both edges within 0.02 of the
  search step, and scans the next riser);
* ``gap``: a gap ``[0.10, 0.30]`` wide (a trench :data:`GAP_DEPTH` deep: deeper than a leg
  reaches, it may not be stepped into) after the ground, its far side a rise of ``[0.06, 0.20]``
  (a riser face to touch). Feasible: the width at most :func:`max_stride` (``s_max - s_min -
  2 reach_margin - 2 edge_margin`` = 0.94: a finger strides from ``edge_margin`` before the gap
  to ``edge_margin`` past it, the other on the near side) and the far rise within the rise rule
  (0.31);
* ``ramp_down``: a ramp down of drop ``[0.30, 0.50]`` (deeper than a step down may be: a finger
  walks down it) and slope ``[0.20, 0.30]``. Feasible: the slope at most ``max_slope``;
* ``drops``: two or three step downs in a row, each ``[0.10, 0.28]`` deep, the treads between
  them ``[0.5, 0.9]``. Feasible: the rise rule and the tread rule above.

The shape cases get ``max_loops = 3 surfaces + 3`` (plus one per 0.3 of ramp run).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import yaml

from benchmarks.relocation_suite.cases import Case

ROOT = Path(__file__).resolve().parents[2]
"""The repository root."""
BASE_PROBLEM = ROOT / "problems" / "stair_climb.yaml"
"""The robot of every side-view case (its surfaces and obstacles are replaced)."""
BASE_RUN = ROOT / "configs" / "stair_climb.yaml"
"""The run options of every side-view case."""
RANGES = {
    "steps": (1, 3),
    "x_s": (0.7, 1.5),
    "rise": (0.06, 0.28),
    "depth": (0.5, 0.9),
    "s1": (-0.35, -0.15),
    "s2": (0.15, 0.35),
    "too_high": (0.34, 0.45),
    "too_deep": (0.37, 0.45),
    "ramp_slope": (0.2, 0.3),
    "too_steep": (0.4, 0.8),
}
"""The drawn ranges (module docstring)."""
INFEASIBLE_EVERY = 5
"""Every fifth case is drawn infeasible (module docstring)."""
INFEASIBLE_KINDS = ("too_high", "too_deep", "slope", "wide_gap")
"""The infeasible kinds, in turn."""
DOWN_SHARE = 0.3
"""Probability that a drawn riser is a step down."""
RAMP_SHARE = 0.3
"""Probability that a drawn riser is a ramp (module docstring)."""
MAX_SLOPE = 0.3
"""``max_slope`` of the runs (the option's default)."""
RAMP_STREAM = 1
"""Second entropy word of the ramps' random stream."""
LAST_DEPTH = 2.0
"""Length of the last (unbounded) surface drawn in the profile."""
SHAPE_EVERY = 10
"""The shape cases' period (module docstring)."""
SHAPE_SLOTS = (0, 5, 7)
"""The indices ``i % SHAPE_EVERY`` of the shape cases (0, 5, 7, 10, 15, 17, ...; the committed
tests' old cases 1, 3, 11 and 12 and the infeasible 4 and 14 stay)."""
SHAPE_KINDS = ("narrow", "gap", "ramp_down", "drops")
"""The shapes, in turn."""
SHAPE_STREAM = 2
"""Second entropy word of the shapes' random streams."""
SHAPE_RANGES = {
    "narrow_rise": (0.06, 0.13),
    "narrow_depth": (0.22, 0.40),
    "gap_width": (0.10, 0.30),
    "gap_rise": (0.06, 0.20),
    "wide_gap": (1.2, 1.6),
    "ramp_drop": (0.30, 0.50),
    "ramp_slope": (0.20, 0.30),
    "drops": (2, 3),
    "drop": (0.10, 0.28),
}
"""The drawn ranges of the shapes (module docstring)."""
GAP_DEPTH = 1.0
"""Depth of a gap's trench below the ground (deeper than any leg reaches)."""
LOOP_RUN = 0.3
"""A shape case gets one step-4 loop more per this much ramp run."""
LOOPS_PER_STEP = 3
"""Step-4 loops allowed per riser (two relocations and one scan); plus :data:`EXTRA_LOOPS`."""
EXTRA_LOOPS = 3
"""Step-4 loops allowed beyond ``LOOPS_PER_STEP * steps``."""


def _base() -> tuple[dict, dict]:
    problem = yaml.safe_load(BASE_PROBLEM.read_text())
    run = yaml.safe_load(BASE_RUN.read_text())
    run.pop("problem", None)
    run.pop("name", None)
    return problem, run


def feasible_rule(
    rises: list[float], depths: list[float], problem: dict, run: dict, slopes=()
) -> bool:
    """The feasibility rule of the module docstring, from the robot's parameters and options
    (``slopes``: the ramps' ``|dZ/dX|``)."""
    p, o = problem["parameters"], run["options"]
    high = p["l_max"] - p["l_min"] - o["leg_margin"] - o["clearance"]
    deep = p["gap"] + 2 * o["edge_margin"] + o["scan_spacing"]
    steep = o.get("max_slope", MAX_SLOPE)
    return (
        all(0 < abs(h) <= high for h in rises)
        and all(d >= deep for d in depths)
        and all(m <= steep for m in slopes)
    )


def max_stride(problem: dict, run: dict) -> float:
    """The widest gap a finger strides over: from ``edge_margin`` before it to ``edge_margin``
    past it, the other finger on the near side within the reach limits (``reach_margin`` kept):
    ``s_max - s_min - 2 reach_margin - 2 edge_margin`` (0.94 for the stair robot)."""
    p, o = problem["parameters"], run["options"]
    return p["s_max"] - p["s_min"] - 2 * o["reach_margin"] - 2 * o["edge_margin"]


def _shape_case(name: str, kind: str, rng: np.random.Generator) -> Case:
    """A case of one of :data:`SHAPE_KINDS` (module docstring), or the ``wide_gap`` infeasible
    kind, drawn from ``rng``."""
    problem, run = _base()
    u = lambda key: float(rng.uniform(*SHAPE_RANGES[key]))  # noqa: E731 - a local shorthand
    x_s = float(rng.uniform(*RANGES["x_s"]))
    o, prm = run["options"], problem["parameters"]
    runs: list[float] | None = None
    extra_loops = 0
    if kind == "narrow":
        sign = -1.0 if rng.uniform() < 0.5 else 1.0
        rises = [sign * u("narrow_rise"), sign * u("narrow_rise")]
        depths = [u("narrow_depth")]
        high = prm["l_max"] - prm["l_min"] - o["leg_margin"]
        need = 2 * o["edge_margin"] + o["scan_spacing"] / 2
        ok = abs(sum(rises)) + o["clearance"] <= high and depths[0] >= need - 0.02
        reason = (
            f"a tread {depths[0]:.3f} deep (< 0.46: one finger on it at a time) between rises "
            f"{np.round(rises, 3).tolist()} (|sum| + clearance <= {high:.2f})"
        )
        profile = _profile(x_s, list(np.cumsum(rises)), depths)
    elif kind in ("gap", "wide_gap"):
        width = u("gap_width") if kind == "gap" else u("wide_gap")
        rise = u("gap_rise")
        profile = [
            [0.0, 0.0],
            [x_s, 0.0],
            [x_s, -GAP_DEPTH],
            [x_s + width, -GAP_DEPTH],
            [x_s + width, rise],
            [x_s + width + LAST_DEPTH, rise],
        ]
        profile = [[round(a, 6), round(b, 6)] for a, b in profile]
        stride = max_stride(problem, run)
        ok = kind == "gap" and width <= stride
        reason = (
            f"a gap {width:.3f} wide (a trench {GAP_DEPTH} deep), far side {rise:+.3f}: width <= "
            f"the widest stride {stride:.2f}"
            if kind == "gap"
            else f"a gap {width:.3f} wide: wider than any stride ({stride:.2f})"
        )
    elif kind == "ramp_down":
        drop, slope = u("ramp_drop"), u("ramp_slope")
        runs = [drop / slope]
        profile = _profile(x_s, [-drop], [], runs)
        ok = slope <= o.get("max_slope", MAX_SLOPE)
        reason = f"a ramp down of {drop:.3f} at slope {slope:.3f} <= {MAX_SLOPE}"
        extra_loops = int(np.ceil(runs[0] / LOOP_RUN))
    else:  # drops
        n = int(rng.integers(SHAPE_RANGES["drops"][0], SHAPE_RANGES["drops"][1] + 1))
        rises = [-u("drop") for _ in range(n)]
        depths = [float(rng.uniform(*RANGES["depth"])) for _ in range(n - 1)]
        ok = feasible_rule(rises, depths, problem, run)
        reason = (
            f"{n} step downs in a row {np.round(rises, 3).tolist()}, treads "
            f"{np.round(depths, 3).tolist()} >= 0.46"
        )
        profile = _profile(x_s, list(np.cumsum(rises)), depths)
    man = problem["manipulation"]
    man.pop("surfaces")
    man.pop("obstacles")
    man["terrain"] = {"profile": profile}
    surfaces = sum(1 for a, b in zip(profile, profile[1:], strict=False) if b[0] > a[0])
    problem["name"] = name.replace("-", "_")
    problem["description"] = f"generated side-view terrain {name} ({kind})"
    run["name"] = problem["name"]
    s1, s2 = float(rng.uniform(*RANGES["s1"])), float(rng.uniform(*RANGES["s2"]))
    run["start"] = {**run["start"], "s1": round(s1, 6), "s2": round(s2, 6)}
    run["goal"] = {"1": str(surfaces), "2": str(surfaces)}
    loops = LOOPS_PER_STEP * (surfaces - 1) + EXTRA_LOOPS + extra_loops
    run["options"] = {**run["options"], "max_loops": loops}
    if kind != "wide_gap" and not ok:
        reason = "drawn outside the construction rule: " + reason
    return Case(name, problem, run, ok, f"{kind}: {reason}")


def _profile(
    x_s: float, heights: list[float], depths: list[float], runs: list[float] | None = None
) -> list[list[float]]:
    """Vertices of a terrain: ground to ``x_s``, then a riser (or a ramp of run ``runs[i] > 0``)
    to each height in turn, each step ``depths[i]`` deep (the last :data:`LAST_DEPTH`)."""
    pts, x, z = [[0.0, 0.0], [x_s, 0.0]], x_s, 0.0
    for i, h in enumerate(heights):
        z = h
        x += runs[i] if runs else 0.0
        pts.append([x, z])
        x += depths[i] if i < len(depths) else LAST_DEPTH
        pts.append([x, z])
    return [[round(float(a), 6), round(float(b), 6)] for a, b in pts]


def _case(
    name: str, rng: np.random.Generator, kind: str | None, ramp_rng: np.random.Generator
) -> Case:
    problem, run = _base()
    problem = copy.deepcopy(problem)
    u = lambda key: float(rng.uniform(*RANGES[key]))  # noqa: E731 - a local shorthand
    steps = int(rng.integers(RANGES["steps"][0], RANGES["steps"][1] + 1))
    x_s = u("x_s")
    rises = [u("rise") * (-1.0 if rng.uniform() < DOWN_SHARE else 1.0) for _ in range(steps)]
    depths = [u("depth") for _ in range(steps - 1)]
    # the ramps from their own stream: the steps drawn without them stay those of the seed
    ramps = [ramp_rng.uniform() < RAMP_SHARE for _ in range(steps)]
    slopes = [float(ramp_rng.uniform(*RANGES["ramp_slope"])) for _ in range(steps)]
    if kind == "too_high":
        j = int(rng.integers(steps))
        rises[j], ramps[j] = u("too_high"), False  # a riser (a ramp of that rise is walked)
    elif kind == "too_deep":
        j = int(rng.integers(steps))
        rises[j], ramps[j] = -u("too_deep"), False
    elif kind == "slope":
        ramps[0], slopes[0] = True, float(ramp_rng.uniform(*RANGES["too_steep"]))
    elif kind == "wide_gap":  # drawn by _shape_case; the draws above keep the stream's order
        pass
    heights = list(np.cumsum(rises))
    runs = [abs(h) / m if r else 0.0 for h, m, r in zip(rises, slopes, ramps, strict=True)]
    profile = _profile(x_s, heights, depths, runs)
    drawn = [m for m, r in zip(slopes, ramps, strict=True) if r]
    man = problem["manipulation"]
    man.pop("surfaces")
    man.pop("obstacles")
    man["terrain"] = {"profile": profile}
    surfaces = sum(1 for a, b in zip(profile, profile[1:], strict=False) if b[0] > a[0])
    problem["name"] = name.replace("-", "_")
    problem["description"] = f"generated side-view terrain {name}"
    s1, s2 = u("s1"), u("s2")
    run["name"] = problem["name"]
    run["start"] = {**run["start"], "s1": round(s1, 6), "s2": round(s2, 6)}
    run["goal"] = {"1": str(surfaces), "2": str(surfaces)}
    run["options"] = {**run["options"], "max_loops": LOOPS_PER_STEP * steps + EXTRA_LOOPS}
    if kind is None:
        ok = feasible_rule(rises, depths, problem, run, drawn)
        reason = (
            f"{steps} rise(s) {np.round(rises, 3).tolist()} with |h| <= 0.31, step depth(s) "
            f"{np.round(depths, 3).tolist()} >= 0.46"
            + (f", ramp slope(s) {np.round(drawn, 3).tolist()} <= {MAX_SLOPE}" if drawn else "")
        )
        if not ok:
            reason = "drawn outside the feasibility rule: " + reason
    else:
        ok = False
        if kind == "too_high":
            reason = f"a rise of {max(rises):.3f} > 0.31: out of reach of every posture"
        elif kind == "too_deep":
            reason = f"a step down of {-min(rises):.3f} > 0.31: out of reach of every posture"
        else:
            reason = f"a ramp of slope {slopes[0]:.3f} > max_slope {MAX_SLOPE}: too steep"
    return Case(name, problem, run, ok, reason)


def generate_cases(seed: int, count: int) -> list[Case]:
    """``count`` side-view cases drawn from ``numpy.random.default_rng(seed)`` (module
    docstring; the ramps from ``default_rng((seed,`` :data:`RAMP_STREAM` ``))``); case ``i`` is
    infeasible when ``i % INFEASIBLE_EVERY == INFEASIBLE_EVERY - 1``."""
    rng, ramp_rng = np.random.default_rng(seed), np.random.default_rng((seed, RAMP_STREAM))
    out = []
    shapes = 0
    for i in range(count):
        infeasible = i % INFEASIBLE_EVERY == INFEASIBLE_EVERY - 1
        kind = (
            INFEASIBLE_KINDS[(i // INFEASIBLE_EVERY) % len(INFEASIBLE_KINDS)]
            if infeasible
            else None
        )
        name = f"side-{i:03d}"
        case = _case(name, rng, kind, ramp_rng)  # drawn always: the streams stay the seed's
        if kind == "wide_gap":
            case = _shape_case(name, kind, np.random.default_rng((seed, SHAPE_STREAM, i)))
        elif not infeasible and i % SHAPE_EVERY in SHAPE_SLOTS:
            shape = SHAPE_KINDS[shapes % len(SHAPE_KINDS)]
            shapes += 1
            case = _shape_case(name, shape, np.random.default_rng((seed, SHAPE_STREAM, i)))
        out.append(case)
    return out


__all__ = ["RANGES", "SHAPE_KINDS", "feasible_rule", "generate_cases", "max_stride"]
