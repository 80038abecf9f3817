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

One case in :data:`INFEASIBLE_EVERY` is drawn infeasible instead, cycling through three kinds,
each expected to be refused before any motion with a "not supported" or "out of reach" reason:

* ``too_high``: one rise in ``[0.34, 0.45]`` (above 0.31: no posture oversteps it);
* ``too_deep``: one riser is a step down of ``[0.37, 0.45]`` (deeper than a leg reaches);
* ``slope``: the first riser is a ramp of slope ``[0.4, 0.8]``, steeper than ``max_slope``.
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
INFEASIBLE_KINDS = ("too_high", "too_deep", "slope")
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
        rises[int(rng.integers(steps))] = u("too_high")
    elif kind == "too_deep":
        rises[int(rng.integers(steps))] = -u("too_deep")
    elif kind == "slope":
        ramps[0], slopes[0] = True, float(ramp_rng.uniform(*RANGES["too_steep"]))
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
    for i in range(count):
        infeasible = i % INFEASIBLE_EVERY == INFEASIBLE_EVERY - 1
        kind = (
            INFEASIBLE_KINDS[(i // INFEASIBLE_EVERY) % len(INFEASIBLE_KINDS)]
            if infeasible
            else None
        )
        out.append(_case(f"side-{i:03d}", rng, kind, ramp_rng))
    return out


__all__ = ["RANGES", "feasible_rule", "generate_cases"]
