"""World modes of the relocation suite (issue 28, item 4): the generated cases with a world that
differs from the prior and with touch noise.

* ``prior``: the case as generated (the world is the prior; model B cases keep their
  ``belief:``, the planner's prior of a true object scaled by 0.97 to 1.03);
* ``world``: model A: every terrain vertex past the first rise or drop (a riser or a ramp) moved
  by ``dz`` uniform in :data:`STAIR_RISE` (clipped so that the rise stays within the generator's
  rise range: the case stays feasible by construction; a deeper first drop, a gap's trench or a
  deep ramp down, is not clipped; a ramp also lengthened by ``dz / slope``,
  so that its slope is kept) and every vertex from the first rise on by ``dx`` uniform in
  :data:`STAIR_SHIFT`; model B: the prior object is the case's belief, the
  world the true object displaced by ``object_offset`` (rotation uniform in
  :data:`OBJECT_TURN`, a shift of length uniform in :data:`OBJECT_SHIFT` in a uniform
  direction);
* ``noisy``: ``world`` plus touch noise of standard deviation :data:`NOISE` (``sensing:``,
  seeded by the case).

Every draw comes from ``default_rng([seed, case index, 28])``.
"""

from __future__ import annotations

import copy

import numpy as np

from benchmarks.relocation_suite.cases import Case

MODES = ("prior", "world", "noisy")
STAIR_RISE = (-0.02, 0.02)
"""Change of the stair's height (model units, metres)."""
STAIR_SHIFT = (-0.03, 0.03)
"""Shift of the stair along X."""
RISE_RANGE = (0.06, 0.28)
"""The generator's rise range (side.py ``RANGES["rise"]``), kept by the clipped height change."""
OBJECT_TURN = (-np.radians(10.0), np.radians(10.0))
"""Rotation of the true object from its nominal pose."""
OBJECT_SHIFT = (0.0, 0.01)
"""Length of the true object's shift from its nominal pose."""
NOISE = 5e-4
"""Touch noise of the ``noisy`` mode (standard deviation per coordinate)."""


def apply_mode(case: Case, mode: str, seed: int, index: int) -> Case:
    """The case with the world of ``mode`` (module docstring)."""
    if mode == "prior":
        return case
    rng = np.random.default_rng([seed, index, 28])
    problem, run = copy.deepcopy(case.problem), copy.deepcopy(case.run)
    man = problem["manipulation"]
    if man.get("kind") == "regrasp":
        belief = run.pop("belief", None)
        if belief is not None:
            true = man["vertices"]
            man["vertices"] = belief["vertices"]
            world = {"manipulation": {"vertices": true}}
            # the start in the prior's terms: the tips on the prior's faces (the belief is the
            # true object scaled about its origin; the world moves them onto the true faces)
            scale = float(np.linalg.norm(belief["vertices"][0]) / np.linalg.norm(true[0]))
            st = run["start"]
            o = np.array([st["x_o"], st["y_o"]])
            for f in run["start_faces"]:
                p = o + scale * (np.array([st[f"x_{f}"], st[f"y_{f}"]]) - o)
                st[f"x_{f}"], st[f"y_{f}"] = float(p[0]), float(p[1])
        else:
            world = {}
        turn = float(rng.uniform(*OBJECT_TURN))
        r, phi = float(rng.uniform(*OBJECT_SHIFT)), float(rng.uniform(0, 2 * np.pi))
        world["object_offset"] = {
            "x_o": float(r * np.cos(phi)),
            "y_o": float(r * np.sin(phi)),
            "th_o": turn,
        }
    else:
        profile = [list(map(float, v)) for v in man["terrain"]["profile"]]
        k = next((i for i in range(len(profile) - 1) if profile[i + 1][1] != profile[i][1]), 1)
        rise = profile[k + 1][1] - profile[k][1] if k + 1 < len(profile) else 0.0
        length = profile[k + 1][0] - profile[k][0] if k + 1 < len(profile) else 0.0
        dz = float(rng.uniform(*STAIR_RISE))
        if rise and abs(rise) <= RISE_RANGE[1]:  # a deeper drop (a gap, a deep ramp) as drawn
            lo, hi = RISE_RANGE if rise > 0 else (-RISE_RANGE[1], -RISE_RANGE[0])
            dz = float(np.clip(rise + dz, lo, hi) - rise)
        dx = float(rng.uniform(*STAIR_SHIFT))
        ramp = dz * length / rise if rise and length else 0.0  # a ramp keeps its slope
        moved = [
            [x + (dx if i >= k else 0.0) + (ramp if i > k else 0.0), z + (dz if i > k else 0.0)]
            for i, (x, z) in enumerate(profile)
        ]
        world = {"manipulation": {"terrain": {**man["terrain"], "profile": moved}}}
    problem["world"] = world
    if mode == "noisy":
        problem["sensing"] = {"noise": NOISE, "seed": int(index)}
    return Case(case.name, problem, run, case.feasible, case.reason + f" [{mode}]")


__all__ = ["MODES", "apply_mode"]
