"""Top-view cases of the relocation suite: random convex polygons regrasped by two or three fingers
(model B).

``generate_cases(seed, count)`` draws ``count`` cases from ``numpy.random.default_rng(seed)``.

**Object** (object frame, counter-clockwise): ``m`` vertices, ``m`` uniform in
:data:`VERTEX_RANGE` (4 to 6; a triangle has no two non-adjacent faces, and a two-finger grasp
on adjacent faces needs an acute corner, which this construction does not draw), at the angles ``2 pi k / m + j_k`` (``j_k`` uniform within
:data:`ANGLE_JITTER` of the even spacing, so the angles stay ordered) on the ellipse of semi-axes
``(R, a R)``: size ``R`` uniform in :data:`SIZE_RANGE`, aspect ``a`` uniform in
:data:`ASPECT_RANGE`; points on an ellipse in angle order form a strictly convex polygon. A draw
whose shortest face is below :data:`MIN_FACE_LENGTH` (a face must hold a contact, the corner
margins and a gait step) is drawn again. Friction ``mu`` uniform in :data:`MU_RANGE`. The planner's
belief is the object scaled by a factor uniform in :data:`BELIEF_SCALE_RANGE`.

**Start and goal**: finger 1 on face ``a``, finger 2 on face ``b`` (not adjacent), at the faces'
midpoints; the object's centre at :data:`OBJECT_CENTRE` in the palm frame (every vertex within
``reach``).

**Feasible by construction** (``feasible=True``): each finger's goal face is adjacent to its start
face (one relocation across one corner each), the start grasp (the midpoints) is in force closure
with margin at least :data:`CLOSURE_MARGIN` and some pair of points of the goal faces (at least
``corner_margin`` from the corners) is in force closure with margin at least
:data:`CLOSURE_MARGIN` (Nguyen's test, :func:`~stratopt.manipulation.regrasp.force_closure_margin`);
every point of the object lies within ``reach`` of the palm origin. No palm motion is asked for
(the carrier's bracket motion is covered by the committed demos). A fraction
:data:`INFEASIBLE_FRACTION` of the cases instead puts the goal on two adjacent faces
(``feasible=False``): force closure is impossible from the goal alone, so the expected outcome is
the early refusal (status ``refused``).

**Three fingers**: the last :data:`THREE_FINGER_SHARE` of the ``count`` cases (rounded down; the
two-finger cases before them are the same draws as without them) come from their own stream,
``default_rng([seed, 3])``, with the same object, friction and belief ranges: fingers 1 and 2 on
two non-adjacent faces ``a, b`` at their midpoints whose grasp is in force closure with margin at
least :data:`CLOSURE_MARGIN`, finger 3 at the midpoint of a third face ``c``; the goal moves
finger 3 across one corner onto a face ``g`` adjacent to ``c``, either a free face or one of
``a, b`` when its half length leaves ``target_margin + finger_gap +`` :data:`GAP_SLACK` between
the landing point and the midpoint there. Feasible by construction: fingers 1 and 2 hold the
object in force closure throughout (they do not move) and finger 3 makes one relocation; every
such case is feasible (no refusals are drawn with three fingers).
"""

from __future__ import annotations

import numpy as np

from benchmarks.relocation_suite.cases import Case
from stratopt.manipulation.regrasp import Polygon, best_face_closure, force_closure_margin

VERTEX_RANGE = (4, 6)
"""Number of vertices (inclusive)."""
SIZE_RANGE = (0.035, 0.06)
"""Semi-axis ``R`` of the ellipse the vertices lie on (model units, metres)."""
ASPECT_RANGE = (0.7, 1.0)
"""Ratio of the second semi-axis to ``R``."""
ANGLE_JITTER = 0.3
"""Largest vertex-angle jitter as a fraction of half the even spacing ``pi / m``."""
MIN_FACE_LENGTH = 0.04
"""Shortest accepted face."""
MU_RANGE = (0.5, 0.9)
"""Finger friction coefficient."""
BELIEF_SCALE_RANGE = (0.97, 1.03)
"""The believed object is the true one scaled by this factor about the object origin."""
CLOSURE_MARGIN = 0.15
"""Force-closure margin (rad) of the start grasp and of the best goal grasp."""
CLOSURE_SAMPLES = 41
"""Points per face in the goal's force-closure test."""
INFEASIBLE_FRACTION = 0.2
"""Share of cases whose goal faces are adjacent (refused by construction)."""
OBJECT_CENTRE = (0.1, 0.0)
"""The object's origin in the palm frame at the start."""
MAX_DRAWS = 200
"""Draws per case before the generator gives up (a bug in the ranges, not bad luck)."""
PARAMETERS = {
    "clearance": 0.02,
    "corner_margin": 0.006,
    "finger_gap": 0.03,
    "reach": 0.25,
}
"""Fixed parameters of every generated problem."""
OPTIONS = {
    "scan_spacing": 0.006,
    "scan_points": 1,
    "corner_probes": 8,
    "collision_strategy": "auto",
    "min_force_closure_margin": 0.05,
}
"""Run options of every generated case."""
GRIP_DEPTH = 0.01
"""A lowered tip is this far below the object's top."""
THREE_FINGER_SHARE = 0.25
"""Share of the cases with three fingers (two hold, the third relocates)."""
TARGET_MARGIN = 0.014
"""The planner's default ``target_margin``: the landing point's distance past the corner."""
GAP_SLACK = 0.01
"""Extra distance kept between finger 3's landing point and a holding finger on the same face."""


def _polygon(rng: np.random.Generator) -> Polygon | None:
    m = int(rng.integers(VERTEX_RANGE[0], VERTEX_RANGE[1] + 1))
    R = float(rng.uniform(*SIZE_RANGE))
    aspect = float(rng.uniform(*ASPECT_RANGE))
    spacing = 2 * np.pi / m
    angles = spacing * np.arange(m) + rng.uniform(-1, 1, m) * ANGLE_JITTER * spacing / 2
    verts = tuple((R * float(np.cos(a)), aspect * R * float(np.sin(a))) for a in angles)
    poly = Polygon(verts)
    if min(2 * poly.half_length(a) for a in poly.faces) < MIN_FACE_LENGTH:
        return None
    return poly


def _midpoint(poly: Polygon, a: str) -> np.ndarray:
    return poly.point(a, poly.centre(a))


def _margin(poly: Polygon, a: str, b: str, qa, qb, mu: float) -> float:
    return force_closure_margin(qa, -poly.normal(a), qb, -poly.normal(b), mu)


def best_goal_margin(poly: Polygon, a: str, b: str, mu: float, corner_margin: float) -> float:
    """The largest force-closure margin of a point pair on faces a and b: the planner's own
    search (:func:`stratopt.manipulation.regrasp.best_face_closure`), sampled more finely."""
    return best_face_closure(poly, a, b, mu, corner_margin, CLOSURE_SAMPLES)[0]


def _case(rng: np.random.Generator, index: int, infeasible: bool) -> Case | None:
    poly = _polygon(rng)
    if poly is None:
        return None
    mu = float(rng.uniform(*MU_RANGE))
    faces = poly.faces
    pairs = [
        (a, b)
        for a in faces
        for b in faces
        if a != b
        and not poly.adjacent(a, b)
        and _margin(poly, a, b, _midpoint(poly, a), _midpoint(poly, b), mu) >= CLOSURE_MARGIN
    ]
    if not pairs:
        return None
    a, b = pairs[int(rng.integers(len(pairs)))]
    cm = PARAMETERS["corner_margin"]
    if infeasible:
        ga = poly.next_face(a)
        gb = poly.next_face(ga) if poly.next_face(ga) != b else poly.previous_face(ga)
        if not poly.adjacent(ga, gb):
            return None
        why = f"goal faces {ga} and {gb} are adjacent: no force closure (expected: refused)"
    else:
        options = [
            (ga, gb, best_goal_margin(poly, ga, gb, mu, cm))
            for ga in (poly.next_face(a), poly.previous_face(a))
            for gb in (poly.next_face(b), poly.previous_face(b))
            if ga != gb and not poly.adjacent(ga, gb)
        ]
        options = [o for o in options if o[2] >= CLOSURE_MARGIN]
        if not options:
            return None
        ga, gb, best = options[int(rng.integers(len(options)))]
        why = (
            f"start faces {a}, {b} (midpoint margin >= {CLOSURE_MARGIN} rad), goal faces {ga}, "
            f"{gb} each adjacent to the start face, best goal margin {best:.3f} rad"
        )
    return _write(rng, index, poly, mu, {"1": a, "2": b}, {"1": ga, "2": gb}, not infeasible, why)


def _write(rng, index, poly, mu, faces, goal, feasible, why) -> Case | None:
    """The case's problem and run: each finger at the midpoint of its start face."""
    centre = np.array(OBJECT_CENTRE)
    if max(np.linalg.norm(centre + np.array(v)) for v in poly.vertices) > PARAMETERS["reach"]:
        return None
    tips = {f: centre + _midpoint(poly, a) for f, a in faces.items()}
    scale = float(rng.uniform(*BELIEF_SCALE_RANGE))
    start = {
        "x_p": 0.0,
        "y_p": 0.0,
        "th_p": 0.0,
        "x_o": float(centre[0]),
        "y_o": float(centre[1]),
        "th_o": 0.0,
    }
    for f, p in tips.items():
        start.update({f"x_{f}": float(p[0]), f"y_{f}": float(p[1]), f"h_{f}": -GRIP_DEPTH})
    name = f"top-{index:03d}"
    manipulation = {
        "kind": "regrasp",
        "carrier_inputs": ["v", "w"],
        "vertices": [list(v) for v in poly.vertices],
    }
    if len(faces) != 2:
        manipulation["fingers"] = len(faces)
    problem = {
        "name": name,
        "description": f"generated: {poly.describe()}, mu {mu:.3f}",
        "parameters": {"mu": mu, **PARAMETERS},
        "manipulation": manipulation,
    }
    run = {
        "name": name,
        "start": start,
        "start_faces": dict(faces),
        "goal": dict(goal),
        "relocation_order": [f for f in faces if faces[f] != goal[f]],
        "belief": {"vertices": [[scale * x, scale * y] for x, y in poly.vertices]},
        "options": dict(OPTIONS),
    }
    return Case(name, problem, run, feasible, why)


def _three_finger_case(rng: np.random.Generator, index: int) -> Case | None:
    """Fingers 1, 2 hold in force closure, finger 3 relocates across one corner (docstring)."""
    poly = _polygon(rng)
    if poly is None:
        return None
    mu = float(rng.uniform(*MU_RANGE))
    faces = poly.faces
    pairs = [
        (a, b)
        for a in faces
        for b in faces
        if a < b
        and not poly.adjacent(a, b)
        and _margin(poly, a, b, _midpoint(poly, a), _midpoint(poly, b), mu) >= CLOSURE_MARGIN
    ]
    if not pairs:
        return None
    a, b = pairs[int(rng.integers(len(pairs)))]
    room = TARGET_MARGIN + PARAMETERS["finger_gap"] + GAP_SLACK
    moves = [
        (c, g)
        for c in faces
        if c not in (a, b)
        for g in (poly.next_face(c), poly.previous_face(c))
        if g not in (a, b) or poly.half_length(g) >= room
    ]
    if not moves:
        return None
    c, g = moves[int(rng.integers(len(moves)))]
    why = (
        f"fingers 1, 2 on faces {a}, {b} (midpoint margin >= {CLOSURE_MARGIN} rad) hold; finger "
        f"3 from face {c} to the adjacent face {g}"
    )
    return _write(
        rng, index, poly, mu, {"1": a, "2": b, "3": c}, {"1": a, "2": b, "3": g}, True, why
    )


def generate_cases(seed: int, count: int) -> list[Case]:
    """``count`` seeded top-view cases (module docstring): two-finger cases, then the
    :data:`THREE_FINGER_SHARE` three-finger cases."""
    three = int(count * THREE_FINGER_SHARE)
    rng, rng3 = np.random.default_rng(seed), np.random.default_rng([seed, 3])
    out: list[Case] = []
    for i in range(count):
        two = i < count - three
        infeasible = two and bool(rng.uniform() < INFEASIBLE_FRACTION)
        for _ in range(MAX_DRAWS):
            case = _case(rng, i, infeasible) if two else _three_finger_case(rng3, i)
            if case is not None:
                out.append(case)
                break
        else:
            raise RuntimeError(f"no top-view case drawn in {MAX_DRAWS} draws (case {i})")
    return out


__all__ = ["generate_cases"]
