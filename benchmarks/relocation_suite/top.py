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

**Thin objects** (issue 28, item 4): the :data:`THIN_SHARE` cases after the three-finger ones come
from ``default_rng([seed, 4])``: a thin plate, the rectangle ``(+-R, +-w / 2)`` of width ``w``
uniform in :data:`THIN_WIDTH_RANGE` (around the finger gap) and aspect ``w / 2R`` uniform in
:data:`THIN_ASPECT_RANGE` (faces 1 and 3 the short ends ``x = +-R``, 2 and 4 the long sides ``y =
+-w / 2``), each vertex coordinate moved by up to :data:`THIN_JITTER` ``w / 2`` (a draw that is not
strictly convex or whose ends are shorter than :data:`THIN_MIN_END` is drawn again). Half of them
move the fingers from the ends to the long sides (finger 1 from end 1 onto side 2 or 4, finger 2
from end 3 onto the other side), half from the sides to the ends (the start tips at the pair of
points of the two sides, every ``corner_margin +`` :data:`THIN_START_INSET` from the corners, of
largest force-closure margin among those at least ``finger_gap + collision_margin +``
:data:`THIN_GAP_SLACK` apart). **Feasible by construction**: the start grasp is in force closure
with margin at least :data:`CLOSURE_MARGIN`; finger 1 lands ``target_margin`` past the corner it
crosses (the planner's default target), at least ``finger_gap + collision_margin +``
:data:`THIN_GAP_SLACK` from finger 2, and some point of finger 2's goal face (``corner_margin``
from its corners) lies that far from finger 1's landing point and closes the grasp with margin at
least :data:`THIN_CLOSURE_MARGIN` (on a plate thinner than the gap the points are offset along the
faces: the best-margin point straight across is too close). A fraction
:data:`THIN_INFEASIBLE_FRACTION` instead draws a plate of width (``2 a R``) uniform in
:data:`THIN_INFEASIBLE_WIDTH`, fingers from the ends to the two long sides: every pair of points of
the sides at least ``finger_gap`` apart (the planner's hard limit) is out of force closure (checked
by the generator), so the expected outcome is the early refusal (``no force closure at the goal
keeping finger_gap``).

**A finger passing a holding finger** (issue 28, item 4): the :data:`PASSING_SHARE` cases after the
thin ones come from ``default_rng([seed, 5])``: the object drawn as for two fingers with
:data:`PASSING_VERTICES` vertices, size in :data:`PASSING_SIZE_RANGE` and aspect in
:data:`PASSING_ASPECT_RANGE` (its faces must take two fingers side by side), its origin at
:data:`PASSING_CENTRE`, friction and belief as for two fingers; fingers 1 and 2 on two non-adjacent
faces ``a, b`` at their midpoints (force closure with margin at least :data:`CLOSURE_MARGIN`),
finger 3 at the midpoint of a third face ``c``, its goal a free face ``g`` two corners away ``c ->
m -> g`` whose middle face ``m`` is ``a`` or ``b``, the other way round from ``c`` to ``g`` taking
more corners or as many through the other held face (so the planner's sequence of relocations
passes a holding finger either way); each held face it may land on long enough to take finger 3
beside its finger (half length at least ``target_margin + finger_gap + collision_margin +``
:data:`PASS_SLACK`), finger 3's start and its landing on ``g`` that far from both holders. From its
landing point on ``m`` finger 3 must pass the finger standing at m's midpoint to reach ``g``: the
direct route, going around the corner at the standoff and lifting over the object all come within
the gap of it (a gap is planar), the route that passes it at ``finger_gap + collision_margin`` from
the faces is free. Feasible by construction: fingers 1 and 2 hold in force closure throughout.

Each kind draws from its own stream, so the cases of the other kinds are the draws they were
before these kinds were added (:func:`draw_kind`); ``generate_cases`` puts them in the order
two-finger, three-finger, thin, passing.
"""

from __future__ import annotations

import numpy as np

from benchmarks.relocation_suite.cases import Case
from stratopt.errors import ModelError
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
COLLISION_MARGIN = 0.005
"""The planner's default ``collision_margin`` (a planned finger keeps ``finger_gap`` plus this)."""
THIN_SHARE = 1 / 6
"""Share of the cases that are thin plates (two fingers)."""
PASSING_SHARE = 1 / 6
"""Share of the cases where a third finger passes a holding finger."""
PASSING_VERTICES = (4, 5)
"""Vertices of a passing case's object (its faces must take two fingers side by side)."""
PASSING_SIZE_RANGE = (0.07, 0.09)
"""Size ``R`` of a passing case's object."""
PASSING_ASPECT_RANGE = (0.85, 1.0)
"""Aspect of a passing case's object."""
PASSING_CENTRE = (0.08, 0.0)
"""The object's origin in a passing case (the passing route runs ``finger_gap +
collision_margin + standoff / 2`` from the faces: within ``reach``)."""
PASS_SLACK = 0.005
"""Extra distance kept between finger 3's landing points and a holding finger."""
THIN_WIDTH_RANGE = (0.028, 0.045)
"""Width ``w`` of a feasible thin plate (the finger gap is 0.03, 0.035 with the planner's
collision margin)."""
THIN_ASPECT_RANGE = (0.2, 0.4)
"""Width over length of a thin plate."""
THIN_GAP_SLACK = 0.0025
"""Extra distance kept between the two fingers of a thin plate's grasps."""
THIN_START_INSET = 0.01
"""A start point on a long side keeps ``corner_margin`` plus this from the corners (it stays a
valid contact when the world mode scales and moves the object)."""
THIN_CLOSURE_MARGIN = 0.1
"""Force-closure margin (rad) of a thin plate's final grasp keeping the gap."""
THIN_JITTER = 0.1
"""Largest move of a thin plate's vertex coordinate, as a fraction of its half width."""
THIN_MIN_END = 0.024
"""Shortest end face of a feasible thin plate (two corner margins, a contact, a landing)."""
THIN_INFEASIBLE_FRACTION = 0.25
"""Share of the thin cases drawn too thin to close a grasp across while keeping the gap."""
THIN_INFEASIBLE_WIDTH = (0.014, 0.02)
"""Width of an infeasible thin plate (every gap-keeping pair across is out of force closure for
any ``mu`` of :data:`MU_RANGE`)."""


def _polygon(
    rng: np.random.Generator,
    vertices: tuple[int, int] = VERTEX_RANGE,
    size: tuple[float, float] = SIZE_RANGE,
    aspect_range: tuple[float, float] = ASPECT_RANGE,
) -> Polygon | None:
    m = int(rng.integers(vertices[0], vertices[1] + 1))
    R = float(rng.uniform(*size))
    aspect = float(rng.uniform(*aspect_range))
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


def _write(
    rng, index, poly, mu, faces, goal, feasible, why, points=None, centre=OBJECT_CENTRE
) -> Case | None:
    """The case's problem and run: each finger at the midpoint of its start face (``points``:
    object-frame start points of some fingers instead), the object's origin at ``centre``."""
    centre = np.array(centre)
    if max(np.linalg.norm(centre + np.array(v)) for v in poly.vertices) > PARAMETERS["reach"]:
        return None
    points = points or {}
    tips = {f: centre + points.get(f, _midpoint(poly, a)) for f, a in faces.items()}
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


def _landing(poly: Polygon, a: str, g: str) -> np.ndarray:
    """Where the planner lands a finger crossing from face a onto the adjacent face g by default:
    ``target_margin`` past their corner along g."""
    corner = poly.corner(poly.corner_name(a, g))
    along = poly.tangent(g) if g == poly.next_face(a) else -poly.tangent(g)
    return corner + along * TARGET_MARGIN


def _thin_polygon(rng: np.random.Generator, width: float | None = None) -> Polygon | None:
    """A thin plate (module docstring); ``width``: its width ``2 a R`` instead of the aspect."""
    w = float(rng.uniform(*THIN_WIDTH_RANGE)) if width is None else width
    B = w / 2
    R = B / float(rng.uniform(*THIN_ASPECT_RANGE))
    jitter = rng.uniform(-1, 1, (4, 2)) * THIN_JITTER * B
    base = np.array([(R, -B), (R, B), (-R, B), (-R, -B)]) + jitter
    try:
        return Polygon(tuple((float(x), float(y)) for x, y in base))
    except ModelError:
        return None


def _thin_case(rng: np.random.Generator, index: int, infeasible: bool) -> Case | None:
    """A thin plate regrasped between its ends and its long sides (module docstring)."""
    gap, cm = PARAMETERS["finger_gap"], PARAMETERS["corner_margin"]
    keep = gap + COLLISION_MARGIN + THIN_GAP_SLACK
    width = float(rng.uniform(*THIN_INFEASIBLE_WIDTH)) if infeasible else None
    poly = _thin_polygon(rng, width)
    if poly is None:
        return None
    mu = float(rng.uniform(*MU_RANGE))
    ends = min(2 * poly.half_length(a) for a in ("1", "3"))
    across = bool(infeasible or rng.uniform() < 0.5)  # from the ends onto the long sides
    g1 = "2" if rng.uniform() < 0.5 else "4"
    g2 = "4" if g1 == "2" else "2"
    if infeasible:
        best = best_face_closure(poly, "2", "4", mu, cm, CLOSURE_SAMPLES, gap)[0]
        if best >= 0.0:
            return None
        why = (
            f"thin plate of width {poly.offset('2') + poly.offset('4'):.4f}: every pair of points "
            f"of the long sides 2, 4 at least finger_gap {gap} apart is out of force closure "
            f"(best margin {best:.3f} rad; expected: refused)"
        )
        return _write(rng, index, poly, mu, {"1": "1", "2": "3"}, {"1": g1, "2": g2}, False, why)
    if ends < THIN_MIN_END:
        return None
    if across:
        faces, goal, points = {"1": "1", "2": "3"}, {"1": g1, "2": g2}, {}
        start = [_midpoint(poly, "1"), _midpoint(poly, "3")]
    else:
        start_margin, start = best_face_closure(
            poly, "2", "4", mu, cm + THIN_START_INSET, CLOSURE_SAMPLES, keep
        )
        if start_margin < CLOSURE_MARGIN:
            return None
        ends_goal = ("1", "3") if g1 == "2" else ("3", "1")
        faces, goal = {"1": "2", "2": "4"}, {"1": ends_goal[0], "2": ends_goal[1]}
        points = {"1": start[0], "2": start[1]}
    sm = _margin(poly, faces["1"], faces["2"], start[0], start[1], mu)
    land = _landing(poly, faces["1"], goal["1"])
    if sm < CLOSURE_MARGIN or np.linalg.norm(land - start[1]) < keep:
        return None
    if across:  # finger 2's goal face: a point keeping the gap from finger 1 that closes
        cands = [
            q
            for q in poly.face_points(goal["2"], cm, CLOSURE_SAMPLES)
            if np.linalg.norm(q - land) >= keep
        ]
        final = max(
            (_margin(poly, goal["1"], goal["2"], land, q, mu) for q in cands), default=-np.pi
        )
    else:
        final = _margin(poly, goal["1"], goal["2"], land, _landing(poly, "4", goal["2"]), mu)
    if final < THIN_CLOSURE_MARGIN:
        return None
    width = poly.offset("2") + poly.offset("4")
    why = (
        f"thin plate {2 * poly.half_length('2'):.3f} x {width:.3f}: fingers from faces "
        f"{faces['1']}, {faces['2']} to {goal['1']}, {goal['2']}; start margin {sm:.3f} rad, "
        f"final grasp keeping finger_gap + collision_margin + {THIN_GAP_SLACK} from finger 1's "
        f"landing point: margin {final:.3f} rad (>= {THIN_CLOSURE_MARGIN})"
    )
    return _write(rng, index, poly, mu, faces, goal, True, why, points)


def _passing_case(rng: np.random.Generator, index: int) -> Case | None:
    """Finger 3 passes a finger holding the object on its way (module docstring)."""
    poly = _polygon(rng, PASSING_VERTICES, PASSING_SIZE_RANGE, PASSING_ASPECT_RANGE)
    if poly is None:
        return None
    mu = float(rng.uniform(*MU_RANGE))
    faces = poly.faces
    gap = PARAMETERS["finger_gap"]
    keep = gap + COLLISION_MARGIN + PASS_SLACK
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
    room = TARGET_MARGIN + keep
    held = {a: _midpoint(poly, a), b: _midpoint(poly, b)}

    def path(c: str, g: str, step) -> list[str]:
        out = [c]
        while out[-1] != g:
            out.append(step(out[-1]))
        return out

    moves = []
    for c in faces:
        if c in held or min(np.linalg.norm(_midpoint(poly, c) - q) for q in held.values()) < keep:
            continue
        for step in (poly.next_face, poly.previous_face):
            m, g = step(c), step(step(c))
            if m not in held or g in held or g == c:
                continue
            back = path(c, g, poly.previous_face if step == poly.next_face else poly.next_face)
            if len(back) < 3 or (len(back) == 3 and (back[1] not in held)):
                continue  # the other way round is shorter, or as short without passing
            if any(
                poly.half_length(f) < room for f in [m, *back[1:-1]] if len(back) == 3 or f == m
            ):
                continue
            land = _landing(poly, m, g)
            if min(np.linalg.norm(land - q) for q in held.values()) < keep:
                continue
            moves.append((c, m, g))
    if not moves:
        return None
    c, m, g = moves[int(rng.integers(len(moves)))]
    why = (
        f"fingers 1, 2 on faces {a}, {b} (midpoint margin >= {CLOSURE_MARGIN} rad) hold; finger "
        f"3 from face {c} to face {g} via face {m}, passing the finger at its midpoint"
    )
    return _write(
        rng,
        index,
        poly,
        mu,
        {"1": a, "2": b, "3": c},
        {"1": a, "2": b, "3": g},
        True,
        why,
        centre=PASSING_CENTRE,
    )


KINDS = ("two", "three", "thin", "passing")
"""The case kinds, in the order :func:`generate_cases` puts them."""
_STREAMS = {"two": None, "three": 3, "thin": 4, "passing": 5}
"""The second seed word of each kind's stream (``default_rng([seed, k])``; None: ``seed``)."""


def kind_counts(count: int) -> dict[str, int]:
    """Cases of each kind among ``count``: :data:`THREE_FINGER_SHARE`, :data:`THIN_SHARE` and
    :data:`PASSING_SHARE` of them (rounded down), the rest two-finger cases."""
    n = {
        "three": int(count * THREE_FINGER_SHARE),
        "thin": int(count * THIN_SHARE),
        "passing": int(count * PASSING_SHARE),
    }
    return {"two": count - sum(n.values()), **n}


def draw_kind(kind: str, seed: int, count: int, first_index: int = 0) -> list[Case]:
    """``count`` cases of one kind from its own stream (module docstring), named from
    ``top-<first_index>`` on."""
    word = _STREAMS[kind]
    rng = np.random.default_rng(seed if word is None else [seed, word])
    out: list[Case] = []
    for i in range(first_index, first_index + count):
        infeasible = (kind == "two" and bool(rng.uniform() < INFEASIBLE_FRACTION)) or (
            kind == "thin" and bool(rng.uniform() < THIN_INFEASIBLE_FRACTION)
        )
        for _ in range(MAX_DRAWS):
            if kind == "two":
                case = _case(rng, i, infeasible)
            elif kind == "three":
                case = _three_finger_case(rng, i)
            elif kind == "thin":
                case = _thin_case(rng, i, infeasible)
            else:
                case = _passing_case(rng, i)
            if case is not None:
                out.append(case)
                break
        else:
            raise RuntimeError(f"no top-view {kind} case drawn in {MAX_DRAWS} draws (case {i})")
    return out


def generate_cases(seed: int, count: int) -> list[Case]:
    """``count`` seeded top-view cases (module docstring): :func:`kind_counts` of each kind, in
    the order of :data:`KINDS`."""
    out: list[Case] = []
    for kind, n in kind_counts(count).items():
        out += draw_kind(kind, seed, n, len(out))
    return out


__all__ = ["KINDS", "draw_kind", "generate_cases", "kind_counts"]
