"""Side-view cases of the relocation suite: seeded random terrain profiles for model A.

Every case is the committed stair robot (``problems/stair_climb.yaml``: two fingers, reach
``s_min = -0.6 <= s_i <= s_max = 0.6``, leg length ``l_min = 0.12 <= c - z_i <= l_max = 0.5``,
finger gap 0.15) on a random piecewise-linear terrain given as a ``terrain.profile``; the
fingers start on the ground and the goal is the last surface (both fingers). Drawn within
these ranges (:data:`RANGES`):

* ``steps`` risers, ``1 <= steps <= 3`` (uniform), each a step up or, with probability
  :data:`DOWN_SHARE`, a step down;
* the first riser at ``x_s`` in ``[0.7, 1.5]``, every rise or drop ``|h|`` in ``[0.06, 0.28]``,
  every step depth in ``[0.5, 0.9]`` (the last surface is unbounded);
* the start spacing ``s_1`` in ``[-0.35, -0.15]``, ``s_2`` in ``[0.15, 0.35]``, body at
  ``b = 0.35``, ``c = 0.40``;
* the run: the committed options with ``max_loops = 3 steps + 3``.

**Feasible by construction** (:func:`feasible_rule`): every rise or drop satisfies
``|h| + clearance <= l_max - l_min - leg_margin`` (0.31: a finger can be lifted over a riser up
with the other on the lower surface, and over the edge of a step down and lowered onto the lower
surface with the other already there) and every step is at least
``gap + 2 edge_margin + scan_spacing`` deep (0.46: both fingers fit on it, past the edge
margins, and the leading finger can scan to the next riser). The drawn ranges satisfy both.

One case in :data:`INFEASIBLE_EVERY` is drawn infeasible instead, cycling through three kinds,
each expected to be refused before any motion with a "not supported" or "out of reach" reason:

* ``too_high``: one rise in ``[0.34, 0.45]`` (above 0.31: no posture oversteps it);
* ``too_deep``: one riser is a step down of ``[0.37, 0.45]`` (deeper than a leg reaches);
* ``slope``: the first step's top is a slope rising ``[0.05, 0.15]`` over its depth.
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
    "slope_rise": (0.05, 0.15),
}
"""The drawn ranges (module docstring)."""
INFEASIBLE_EVERY = 5
"""Every fifth case is drawn infeasible (module docstring)."""
INFEASIBLE_KINDS = ("too_high", "too_deep", "slope")
"""The infeasible kinds, in turn."""
DOWN_SHARE = 0.3
"""Probability that a drawn riser is a step down."""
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


def feasible_rule(rises: list[float], depths: list[float], problem: dict, run: dict) -> bool:
    """The feasibility rule of the module docstring, from the robot's parameters and options."""
    p, o = problem["parameters"], run["options"]
    high = p["l_max"] - p["l_min"] - o["leg_margin"] - o["clearance"]
    deep = p["gap"] + 2 * o["edge_margin"] + o["scan_spacing"]
    return all(0 < abs(h) <= high for h in rises) and all(d >= deep for d in depths)


def _profile(x_s: float, heights: list[float], depths: list[float]) -> list[list[float]]:
    """Vertices of a terrain: ground to ``x_s``, then a riser to each height in turn, each step
    ``depths[i]`` deep (the last :data:`LAST_DEPTH`)."""
    pts, x, z = [[0.0, 0.0], [x_s, 0.0]], x_s, 0.0
    for i, h in enumerate(heights):
        z = h
        pts.append([x, z])
        x += depths[i] if i < len(depths) else LAST_DEPTH
        pts.append([x, z])
    return [[round(float(a), 6), round(float(b), 6)] for a, b in pts]


def _case(name: str, rng: np.random.Generator, kind: str | None) -> Case:
    problem, run = _base()
    problem = copy.deepcopy(problem)
    u = lambda key: float(rng.uniform(*RANGES[key]))  # noqa: E731 - a local shorthand
    steps = int(rng.integers(RANGES["steps"][0], RANGES["steps"][1] + 1))
    x_s = u("x_s")
    rises = [u("rise") * (-1.0 if rng.uniform() < DOWN_SHARE else 1.0) for _ in range(steps)]
    depths = [u("depth") for _ in range(steps - 1)]
    slope = None
    if kind == "too_high":
        rises[int(rng.integers(steps))] = u("too_high")
    elif kind == "too_deep":
        rises[int(rng.integers(steps))] = -u("too_deep")
    elif kind == "slope":
        steps = max(steps, 2)
        rises = (rises + [u("rise")])[:steps]
        depths = (depths + [u("depth")])[: steps - 1]
        slope = u("slope_rise")
    heights = list(np.cumsum(rises))
    profile = _profile(x_s, heights, depths)
    if slope is not None:
        # the top of the first step rises by `slope` over its depth; the next riser starts there
        profile[3][1] = round(profile[3][1] + slope, 6)
        profile[4][1] = max(profile[4][1], profile[3][1])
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
        ok = feasible_rule(rises, depths, problem, run)
        reason = (
            f"{steps} rise(s) {np.round(rises, 3).tolist()} with |h| <= 0.31, step depth(s) "
            f"{np.round(depths, 3).tolist()} >= 0.46"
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
            reason = f"a slope rising {slope:.3f} on the route: not supported"
    return Case(name, problem, run, ok, reason)


def generate_cases(seed: int, count: int) -> list[Case]:
    """``count`` side-view cases drawn from ``numpy.random.default_rng(seed)`` (module
    docstring); case ``i`` is infeasible when ``i % INFEASIBLE_EVERY == INFEASIBLE_EVERY - 1``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        infeasible = i % INFEASIBLE_EVERY == INFEASIBLE_EVERY - 1
        kind = (
            INFEASIBLE_KINDS[(i // INFEASIBLE_EVERY) % len(INFEASIBLE_KINDS)]
            if infeasible
            else None
        )
        out.append(_case(f"side-{i:03d}", rng, kind))
    return out


__all__ = ["RANGES", "feasible_rule", "generate_cases"]
