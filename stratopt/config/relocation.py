"""Loading finger-relocation problems and runs into the models of :mod:`stratopt.manipulation`.

The files are validated by the pydantic schemas of :mod:`stratopt.config.relocation_schema`
(every error names the file, the line and the field); this module makes the checks that need
the declared names and parses the expressions (:func:`stratopt.expr.parse_expression`; surface,
domain and obstacle expressions in the tip coordinates ``X``, ``Z`` and the parameters). A run
and its problem are each read once; the run's ``refine:`` and ``timing:`` sections are part of
the loaded run (``postprocess``). :func:`load_manipulation_problem` loads model A (``kind:
surfaces``, the default) or model B (``kind: regrasp``), whose strata ``S_I^A`` the models
enumerate; :func:`load_run` loads a run of either (the one kind dispatch of a run).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from pydantic import BaseModel

from stratopt import budget
from stratopt.config.errors import ConfigError
from stratopt.config.kind import DEFAULT_MANIPULATION_KIND, MANIPULATION_KEY
from stratopt.config.problem import _check_names, _parameters
from stratopt.config.relocation_schema import (
    RegraspProblemModel,
    RegraspRunModel,
    RelocationRunModel,
    SurfacesProblemModel,
)
from stratopt.config.schema import RefineOptions, TimingOptions
from stratopt.config.yaml_positions import PathKey, PositionedDocument, load_yaml
from stratopt.errors import ModelError
from stratopt.expr import ExpressionError, parse_constant, parse_expression
from stratopt.manipulation.contract import RelocationOptions
from stratopt.manipulation.model import (
    TIP_X,
    TIP_Z,
    Finger,
    Limit,
    ManipulationModel,
    Obstacle,
    Surface,
    terrain_from_profile,
)
from stratopt.manipulation.regrasp import (
    CARRIER_INPUTS,
    HALF_SIDES,
    NONNEGATIVE_PARAMETERS,
    PALM_STATES,
    POSITIVE_PARAMETERS,
    REGRASP_KIND,
    REQUIRED_PARAMETERS,
    Polygon,
    RegraspGeometry,
    RegraspLoad,
    RegraspModel,
)
from stratopt.manipulation.tasks import ModelOptions, RegraspOptions, SurfaceOptions
from stratopt.manipulation.world import SensingOptions
from stratopt.timing import Limits, LimitsError

STAIR_KIND = DEFAULT_MANIPULATION_KIND
"""``manipulation.kind`` of the general multi-surface model (the default; model A)."""
RESERVED_NAMES = ("X", "Z")
"""Tip coordinates; no state, input or parameter may use these names."""
LIFT_CLEARANCE_MESSAGE = (
    "does not apply to relocation plans: their lifts are designed by the planner and the "
    "obstacle clearance of every free tip is imposed instead"
)
START_FACE_TOLERANCE = 1e-9
"""Level tolerance of the start contacts of a regrasp run once snapped onto their faces (a tip
within ``START_SNAP_TOLERANCE`` of its start face is moved onto it, farther is refused)."""
WORLD_KEY = "world"
"""The problem's section of the true geometry (default: the declared geometry, the prior)."""
WORLD_GEOMETRY_KEYS = {
    STAIR_KIND: ("terrain", "surfaces", "obstacles"),
    REGRASP_KIND: ("vertices",),
}
"""The keys of ``manipulation:`` a ``world:`` section may replace, by model kind."""


@dataclass(frozen=True)
class PostprocessConfig:
    """What a relocation run asks for after planning (its ``refine:`` and ``timing:`` sections
    and the problem's actuator ``limits:``)."""

    refine: RefineOptions
    timing: TimingOptions
    limits: Limits | None
    run_path: Path | None = None

    @property
    def enabled(self) -> bool:
        return self.refine.enabled or self.timing.mode != "computed"


@dataclass
class RelocationRun:
    """A loaded relocation run of either model: what the driver and its hooks read.

    ``direction`` is model A's direction of travel; ``start_faces``, ``palm_goal``,
    ``final_palm_goal``, ``object_twist`` (``(v_x, v_y, omega, duration)``) and ``belief`` (the
    believed object) are model B's.
    """

    name: str
    model: ManipulationModel | RegraspModel
    problem_path: Path
    start: np.ndarray
    goal: dict[str, str]
    relocation_order: list[str]
    options: RelocationOptions
    path: Path | None = None
    postprocess: PostprocessConfig | None = None
    direction: float = 1.0
    start_faces: dict[str, str] = field(default_factory=dict)
    palm_goal: np.ndarray | None = None
    final_palm_goal: np.ndarray | None = None
    object_twist: tuple[float, float, float, float] | None = None
    belief: Polygon | None = None
    world_model: ManipulationModel | RegraspModel | None = None
    """The true geometry (the problem's ``world:``; None: the prior, ``model``)."""
    world_start: np.ndarray | None = None
    """The true start state (None: ``start``; model B: the fingers on the true object)."""
    sensing: SensingOptions = field(default_factory=SensingOptions)
    """The touch sensor's noise (the problem's ``sensing:``)."""

    @property
    def truth(self) -> ManipulationModel | RegraspModel:
        """The true geometry: ``world_model``, else the prior ``model``."""
        return self.world_model if self.world_model is not None else self.model

    @property
    def true_start(self) -> np.ndarray:
        """The true start state: ``world_start``, else ``start``."""
        return self.start if self.world_start is None else self.world_start


# ---------------------------------------------------------------------- helpers
def _expr(doc: PositionedDocument, text: Any, path: PathKey, symbols: Mapping[str, sp.Symbol]):
    try:
        return parse_expression(text, symbols, location=doc.location(path))
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None


def _constant(doc: PositionedDocument, text: Any, path: PathKey, params=None) -> float:
    try:
        return parse_constant(text, parameters=params or {}, location=doc.location(path))
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None


def _tip_names(doc: PositionedDocument, spec: SurfacesProblemModel) -> None:
    """No parameter, state or input is named like a tip coordinate (:data:`RESERVED_NAMES`)."""
    named = [(("parameters", p), p) for p in spec.parameters]
    named += [((k, i), n) for k in ("states", "inputs") for i, n in enumerate(getattr(spec, k))]
    for path, n in named:
        if n in RESERVED_NAMES:
            raise doc.error(path, f"{n!r} is reserved for the tip coordinates")


def _state_vector(
    doc: PositionedDocument, raw: Mapping[str, Any], key: str, names: Sequence[str]
) -> np.ndarray:
    unknown = [k for k in raw if k not in names]
    if unknown:
        raise doc.error((key, unknown[0]), f"unknown state; states are {list(names)}")
    missing = [n for n in names if n not in raw]
    if missing:
        raise doc.error((key,), f"missing states {missing}")
    return np.array([_constant(doc, raw[n], (key, n)) for n in names])


def _options(doc: PositionedDocument, spec: BaseModel, options: type[ModelOptions]) -> ModelOptions:
    """The run's ``options:`` over the model's defaults (its typed options); an option the model
    does not use is refused (file, line and field named)."""
    given = spec.model_dump(exclude_none=True)
    try:
        return options.given(given)
    except ModelError as exc:
        unused = next(k for k in given if k not in options.defaults())
        raise doc.error(("options", unused), str(exc)) from None


def _postprocess_config(
    doc: PositionedDocument,
    refine: RefineOptions,
    timing: TimingOptions,
    problem: PositionedDocument,
) -> PostprocessConfig:
    """The ``refine:``/``timing:`` sections of a run (already validated) and the problem's
    ``limits:`` (module docstring of :mod:`stratopt.relocation.postprocess`)."""
    if timing.per_waypoint:
        raise doc.error(
            ("timing", "per_waypoint"),
            "a relocation plan has no waypoint times; use timing.duration (a total) instead",
        )
    if refine.lift_clearance is not None:
        raise doc.error(("refine", "lift_clearance"), LIFT_CLEARANCE_MESSAGE)
    problem_path = problem.file
    raw = problem.data.get("limits") if isinstance(problem.data, dict) else None
    limits = None
    if raw:
        try:
            limits = Limits.from_mapping(raw, source=f"{problem_path}: limits")
        except LimitsError as exc:
            raise problem.error(("limits",), str(exc)) from None
    if timing.mode in ("time_optimal", "duration") and limits is None:
        raise doc.error(
            ("timing", "mode"),
            f"timing.mode {timing.mode!r} needs actuator limits: add a 'limits:' "
            f"section (velocity/acceleration per input) to {problem_path}",
        )
    return PostprocessConfig(refine, timing, limits, doc.file)


# ---------------------------------------------------------------------- problems
def _kind(data: Any) -> Any:
    section = data.get(MANIPULATION_KEY) if isinstance(data, dict) else None
    return section.get("kind", STAIR_KIND) if isinstance(section, dict) else STAIR_KIND


def load_manipulation_problem(path: str | Path) -> ManipulationModel | RegraspModel:
    """Load a problem file with a ``manipulation:`` section (module docstring).

    Raises
    ------
    ConfigError
        For any malformed or inconsistent entry (file, line and field named).
    """
    return _problem(load_yaml(Path(path)))


def _problem(doc: PositionedDocument) -> ManipulationModel | RegraspModel:
    """The model of a loaded problem document, by its ``manipulation.kind``."""
    kind = _kind(doc.data)
    if kind == REGRASP_KIND:
        return _regrasp_problem(doc, Path(doc.file))
    if kind != STAIR_KIND:
        raise doc.error(
            (MANIPULATION_KEY, "kind"),
            f"unknown model kind {kind!r}; expected {STAIR_KIND} or {REGRASP_KIND}",
        )
    return _surfaces_problem(doc, Path(doc.file))


def _check_strata_count(doc: PositionedDocument, man: Any, fingers: int, surfaces: int) -> None:
    """Refuse a model whose strata (every finger in the air or on one surface, at least
    ``min_contacts`` down) would be more than :data:`stratopt.budget.MAX_GENERATED_STRATA`, before they
    are generated; the error points at the terrain profile or the surfaces."""
    count = sum(
        math.comb(fingers, down) * surfaces**down
        for down in range(max(man.min_contacts, 0), fingers + 1)
    )
    if budget.MAX_GENERATED_STRATA.exceeded(count):
        where = (MANIPULATION_KEY, "terrain", "profile") if man.terrain else (MANIPULATION_KEY,)
        raise doc.error(
            where,
            f"{fingers} fingers on {surfaces} surfaces: "
            + budget.MAX_GENERATED_STRATA.message(count, "strata"),
        )


def _surfaces_problem(doc: PositionedDocument, path: Path) -> ManipulationModel:
    """Model A from a validated :class:`SurfacesProblemModel`."""
    spec = doc.validate(SurfacesProblemModel)
    _tip_names(doc, spec)
    _check_names(doc, spec)  # unique across states, inputs and parameters (ordinary problems')
    states, inputs, params = list(spec.states), list(spec.inputs), _parameters(doc, spec)
    sx = {n: sp.Symbol(n, real=True) for n in states}
    su = {n: sp.Symbol(n, real=True) for n in inputs}
    sp_ = {n: sp.Symbol(n, real=True) for n in params}
    state_param = {**sx, **sp_}
    tip_syms = {"X": TIP_X, "Z": TIP_Z, **sp_}

    for k in spec.dynamics:
        if k not in sx:
            raise doc.error(("dynamics", k), f"unknown state {k!r}; states are {states}")
    rates = [
        _expr(doc, spec.dynamics[n], ("dynamics", n), {**sx, **su, **sp_})
        if n in spec.dynamics
        else sp.Integer(0)
        for n in states
    ]
    for n, r in zip(states, rates, strict=True):
        if any(sp.diff(r, u, 2) != 0 for u in su.values()):
            raise doc.error(("dynamics", n), "the kinematics must be linear in the inputs")

    man, mp = spec.manipulation, (MANIPULATION_KEY,)

    def state_symbols(key: str, names: Sequence[str]) -> tuple[sp.Symbol, ...]:
        for i, n in enumerate(names):
            if n not in sx:
                raise doc.error((*mp, key, i), f"unknown state {n!r}; states are {states}")
        return tuple(sx[n] for n in names)

    palm = state_symbols("palm", man.palm)
    manip = state_symbols("manipulation_variables", man.manipulation_variables)
    roles: dict[str, sp.Symbol] = {}
    for role, var in man.palm_roles.items():
        if var not in sx or sx[var] not in palm:
            raise doc.error((*mp, "palm_roles", role), f"{var!r} is not a palm variable")
        roles[role] = sx[var]

    fingers = []
    for name, fd in man.fingers.items():
        fp = (*mp, "fingers", name)
        tip = tuple(_expr(doc, getattr(fd.tip, c), (*fp, "tip", c), state_param) for c in "XZ")
        for i, u in enumerate(fd.inputs):
            if u not in su:
                raise doc.error((*fp, "inputs", i), f"unknown input {u!r}; inputs are {inputs}")
        fingers.append(Finger(name, tip, tuple(su[u] for u in fd.inputs), doc.line(fp)))

    if (man.terrain is None) == (not man.surfaces):
        raise doc.error(
            (*mp,),
            "give the surfaces either as `surfaces:` or as a `terrain:` profile (one of them)",
        )
    surfaces, obstacles = [], []
    if man.terrain is not None:
        tp = (*mp, "terrain", "profile")
        vertices = [
            tuple(_expr(doc, c, (*tp, i, j), sp_) for j, c in enumerate(v))
            for i, v in enumerate(man.terrain.profile)
        ]
        try:
            derived = terrain_from_profile(
                vertices, {sp_[k]: v for k, v in params.items()}, man.terrain.labels
            )
        except ModelError as exc:
            raise doc.error(tp, str(exc)) from None
        surfaces, obstacles = list(derived[0]), list(derived[1])
        numeric = {sp_[k]: v for k, v in params.items()}
        profile = tuple(
            (float(sp.sympify(x).subs(numeric)), float(sp.sympify(z).subs(numeric)))
            for x, z in vertices
        )
    else:
        profile = None
    derived_count = len(obstacles)
    for name, sd in man.surfaces.items():
        spth = (*mp, "surfaces", name)
        level = _expr(doc, sd.level, (*spth, "level"), tip_syms)
        domain = tuple(
            _expr(doc, d, (*spth, "domain", i), tip_syms) for i, d in enumerate(sd.domain)
        )
        surfaces.append(Surface(name, level, domain, sd.label or name, doc.line(spth)))

    _check_strata_count(doc, man, len(fingers), len(surfaces))

    for name, od in man.obstacles.items():
        op = (*mp, "obstacles", name)
        exprs = tuple(_expr(doc, e, (*op, "inside", i), tip_syms) for i, e in enumerate(od.inside))
        for i, e in enumerate(exprs):
            if any(
                sp.diff(e, a, b) != 0 for a, b in ((TIP_X, TIP_X), (TIP_Z, TIP_Z), (TIP_X, TIP_Z))
            ):
                raise doc.error((*op, "inside", i), "obstacle inequalities must be linear in X, Z")
            if sp.diff(e, TIP_X) == 0 and sp.diff(e, TIP_Z) == 0:
                raise doc.error((*op, "inside", i), "obstacle inequality does not depend on X or Z")
        obstacles.append(Obstacle(name, exprs, od.label or name, doc.line(op)))

    limits = [
        Limit(
            name,
            _expr(doc, ld.expr, (*mp, "limits", name, "expr"), state_param),
            ld.kind,
            doc.line((*mp, "limits", name)),
        )
        for name, ld in man.limits.items()
    ]
    return ManipulationModel(
        name=spec.name or path.stem,
        states=tuple(sx.values()),
        inputs=tuple(su.values()),
        free_dynamics=sp.Matrix(rates),
        parameters={sp_[k]: v for k, v in params.items()},
        fingers=tuple(fingers),
        surfaces=tuple(surfaces),
        obstacles=tuple(obstacles),
        limits=tuple(limits),
        palm=palm,
        manipulation=manip,
        palm_roles=roles,
        min_contacts=man.min_contacts,
        source=str(path),
        description=spec.description,
        profile=profile if not man.surfaces else None,
        profile_labels=tuple(man.terrain.labels) if man.terrain is not None else (),
        declared_obstacles=tuple(obstacles[derived_count:]),
    )


def _polygon(doc: PositionedDocument, where: PathKey, vertices, A, B) -> Polygon:
    """The polygon of ``vertices`` (strictly convex, counter-clockwise), else the rectangle of
    half sides ``A, B``; a :class:`ModelError` is reported at ``where`` of the file."""
    try:
        if vertices is not None:
            return Polygon(tuple((float(x), float(y)) for x, y in vertices))
        return Polygon.rectangle(float(A), float(B))
    except ModelError as exc:
        raise doc.error(where, str(exc)) from None


def _regrasp_problem(doc: PositionedDocument, path: Path) -> RegraspModel:
    """Model B from a validated :class:`RegraspProblemModel`: the parameters
    :data:`~stratopt.manipulation.regrasp.REQUIRED_PARAMETERS` (``clearance, finger_gap, reach >
    0``, ``mu, corner_margin >= 0``), the object (``manipulation.vertices``, a strictly convex
    counter-clockwise polygon, or the rectangle of half sides ``A, B > 0``) and
    ``corner_margin`` below every face's half length."""
    spec = doc.validate(RegraspProblemModel)
    params = _parameters(doc, spec)
    vertices = spec.manipulation.vertices
    needed = REQUIRED_PARAMETERS + (HALF_SIDES if vertices is None else ())
    for p in needed:
        if p not in params:
            raise doc.error(("parameters",), f"missing parameter {p!r} (regrasp model)")
    for p in POSITIVE_PARAMETERS:
        if p in params and not params[p] > 0:
            raise doc.error(("parameters", p), f"{p} must be positive, got {params[p]}")
    for p in NONNEGATIVE_PARAMETERS:
        if not params[p] >= 0:
            raise doc.error(
                ("parameters", p),
                f"{p} must be non-negative, got {params[p]}"
                + (" (a friction coefficient is >= 0)" if p == "mu" else ""),
            )
    where = ("parameters",) if vertices is None else (MANIPULATION_KEY, "vertices")
    polygon = _polygon(doc, where, vertices, params.get("A"), params.get("B"))
    shortest = min(polygon.half_length(a) for a in polygon.faces)
    if params["corner_margin"] >= shortest:
        raise doc.error(
            ("parameters", "corner_margin"),
            f"corner_margin must be below every face's half length ({shortest:.6g}"
            + (", min(A, B))" if vertices is None else ")"),
        )
    carrier = spec.manipulation.carrier_inputs
    if "v" not in carrier:
        raise doc.error(
            (MANIPULATION_KEY, "carrier_inputs"), f"expected [v] or [v, w], got {carrier}"
        )
    load = spec.manipulation.load
    return RegraspModel(
        RegraspGeometry(polygon, **{p: float(params[p]) for p in REQUIRED_PARAMETERS}),
        tuple(c for c in CARRIER_INPUTS if c in carrier),
        spec.name or path.stem,
        str(path),
        spec.description,
        {sp.Symbol(k, real=True): v for k, v in params.items()},
        RegraspLoad(load.weight, load.palm_friction, load.min_normal_force, load.external_wrench),
        spec.manipulation.fingers,
    )


# ---------------------------------------------------------------------- the world
def _world_document(doc: PositionedDocument) -> PositionedDocument | None:
    """The problem document with its ``world:`` section applied (parameters and geometry keys
    replaced; positions of the replaced entries from the world section), None without one."""
    data = doc.data if isinstance(doc.data, dict) else {}
    world = data.get(WORLD_KEY)
    if world is None:
        return None
    kind = _kind(data)
    allowed = WORLD_GEOMETRY_KEYS.get(kind, ())
    merged = {k: v for k, v in data.items() if k != WORLD_KEY}
    positions = dict(doc.positions)
    merged["parameters"] = dict(merged.get("parameters") or {})
    for k, v in (world.get("parameters") or {}).items():
        if k not in merged["parameters"]:
            raise doc.error(
                (WORLD_KEY, "parameters", k),
                f"unknown parameter {k!r}: the world changes the values of the problem's "
                f"parameters {sorted(merged['parameters'])}",
            )
        merged["parameters"][k] = v
        _move_positions(positions, (WORLD_KEY, "parameters", k), ("parameters", k))
    man = dict(merged.get(MANIPULATION_KEY) or {})
    for k, v in (world.get(MANIPULATION_KEY) or {}).items():
        if k not in allowed:
            raise doc.error(
                (WORLD_KEY, MANIPULATION_KEY, k),
                f"a world replaces only the geometry keys {list(allowed)} of a {kind} model",
            )
        man[k] = v
        _move_positions(positions, (WORLD_KEY, MANIPULATION_KEY, k), (MANIPULATION_KEY, k))
    merged[MANIPULATION_KEY] = man
    return PositionedDocument(doc.file, merged, positions)


def _move_positions(positions: dict, source: tuple, target: tuple) -> None:
    """Positions under ``source`` also recorded under ``target`` (errors of a replaced entry
    name the world's line)."""
    n = len(source)
    for key in [k for k in positions if k[:n] == source]:
        positions[target + key[n:]] = positions[key]


def _world(doc: PositionedDocument | None, model, x0: np.ndarray, start_faces=None):
    """``(world model, world start, sensing)`` of a problem document (module docstring).

    The world must have the prior's fingers and as many surfaces or faces (named alike). For
    model B an ``object_offset`` moves the true object from the run's start pose and the start
    tips with it: each finger touches the true object at its start contact point's projection
    onto its true face.
    """
    if doc is None:
        return None, None, SensingOptions()
    spec = doc.validate(
        RegraspProblemModel if isinstance(model, RegraspModel) else SurfacesProblemModel
    )
    sensing = SensingOptions(float(spec.sensing.noise), int(spec.sensing.seed))
    wdoc = _world_document(doc)
    if wdoc is None:
        return None, None, sensing
    world = _problem(wdoc)
    if tuple(world.surface_names) != tuple(model.surface_names):
        raise doc.error(
            (WORLD_KEY,),
            f"the world has surfaces or faces {list(world.surface_names)}, the problem "
            f"{list(model.surface_names)}: a world changes positions and sizes, not the count",
        )
    start = np.asarray(x0, dtype=float).copy()
    if isinstance(model, RegraspModel):
        off = spec.world.object_offset
        i = model.state_index("x_o")
        q = {f: model.contact_point(start, f) for f in model.finger_names}
        if off is not None:
            start[i : i + 3] += (off.x_o, off.y_o, off.th_o)
        poly = world.geometry.polygon
        for f, a in (start_faces or {}).items():
            qa = q[f] - (poly.normal(a) @ q[f] - poly.offset(a)) * poly.normal(a)
            j = world.state_index(f"x_{f}")
            start[j : j + 2] = world.to_palm(start, qa)
            if not world.on_face(start, f, a, tol=START_FACE_TOLERANCE):
                raise doc.error(
                    (WORLD_KEY,),
                    f"finger {f}'s start contact does not lie on a valid point of the world's "
                    f"face {a} (within corner_margin of a corner)",
                )
    elif spec.world.object_offset is not None:
        raise doc.error((WORLD_KEY, "object_offset"), "object_offset applies to regrasp models")
    else:
        held = world.assignment_of(world.check_system.bottom_stratum(start))
        if len(held) != len(world.finger_names):
            raise doc.error(
                (WORLD_KEY,),
                f"at the run's start the fingers {sorted(set(world.finger_names) - set(held))} "
                f"do not stand on a surface of the world (the start tips are measured, not "
                f"believed)",
            )
    return world, start, sensing


# ---------------------------------------------------------------------- runs
def _open(path: str | Path, kind: type | None, model=None):
    """A run file read once and its problem read once: ``(path, doc, spec, problem document,
    model)``, the schema of the run chosen by the problem's kind (``kind``: the model class the
    caller needs, None for either; ``model``: the problem's model when already loaded)."""
    path = Path(path)
    doc = load_yaml(path)
    raw = doc.data.get("problem") if isinstance(doc.data, dict) else None
    problem = None
    if isinstance(raw, str):  # else the run's schema names the field
        problem = load_yaml((path.parent / raw).resolve())
        model = _problem(problem) if model is None else model
    if kind is not None and model is not None and not isinstance(model, kind):
        what = "a regrasp model" if kind is RegraspModel else "a multi-surface model"
        doc.validate(RegraspRunModel if kind is RegraspModel else RelocationRunModel)
        raise doc.error(("problem",), f"the problem is not {what}")
    regrasp = kind is RegraspModel or isinstance(model, RegraspModel)
    spec = doc.validate(RegraspRunModel if regrasp else RelocationRunModel)
    return path, doc, spec, problem, model


def load_relocation_run(path: str | Path) -> RelocationRun:
    """Load a relocation run file (model A; the problem path is relative to it)."""
    return _relocation_run(*_open(path, ManipulationModel))


def _relocation_run(path: Path, doc: PositionedDocument, spec, problem, model) -> RelocationRun:
    x0 = _state_vector(doc, spec.start, "start", [str(s) for s in model.states])
    try:  # a start tip within START_SNAP_TOLERANCE of its surface is moved onto it
        x0 = model.snap_start(x0)
    except ModelError as exc:
        raise doc.error(("start",), str(exc)) from None
    for f, s in spec.goal.items():
        if f not in model.finger_names:
            raise doc.error(("goal", f), f"unknown finger; fingers are {list(model.finger_names)}")
        if s not in model.surface_names:
            raise doc.error(
                ("goal", f), f"unknown surface {s!r}; surfaces are {list(model.surface_names)}"
            )
    order = list(spec.goal) if spec.relocation_order is None else list(spec.relocation_order)
    for i, f in enumerate(order):
        if f not in spec.goal:
            raise doc.error(("relocation_order", i), f"finger {f!r} has no goal surface")
    world, world_start, sensing = _world(problem, model, x0)
    return RelocationRun(
        spec.name or path.stem,
        model,
        Path(problem.file),
        x0,
        dict(spec.goal),
        order,
        _options(doc, spec.options, SurfaceOptions),
        path,
        _postprocess_config(doc, spec.refine, spec.timing, problem),
        direction=float(spec.direction),
        world_model=world,
        world_start=world_start,
        sensing=sensing,
    )


def _belief(doc: PositionedDocument, spec, truth: Polygon) -> Polygon:
    """The believed object: ``belief.vertices`` (as many as the object's), ``belief.A, B`` (a
    rectangle, for a rectangular object: four faces), or the true object."""
    if spec is None:
        return truth
    half = (spec.A, spec.B)
    if spec.vertices is not None and any(v is not None for v in half):
        raise doc.error(("belief",), "give either vertices or A and B, not both")
    if spec.vertices is None and None in half:
        raise doc.error(("belief",), "a rectangle belief needs both A and B")
    belief = _polygon(doc, ("belief",), spec.vertices, spec.A, spec.B)
    if len(belief.faces) != len(truth.faces):
        raise doc.error(
            ("belief",),
            f"the believed object has {len(belief.faces)} faces, the object {len(truth.faces)} "
            f"(faces are named by their order: give as many vertices)",
        )
    return belief


def load_regrasp_run(path: str | Path, model: RegraspModel | None = None) -> RelocationRun:
    """Load a regrasp run file (model B; ``model``: the problem's model when already loaded)."""
    return _regrasp_run(*_open(path, RegraspModel, model))


def _regrasp_run(path: Path, doc: PositionedDocument, spec, problem, model) -> RelocationRun:
    x0 = _state_vector(doc, spec.start, "start", model.state_names)

    fingers = model.finger_names

    def faces(key: str, raw: Mapping[str, str]) -> dict[str, str]:
        if set(raw) != set(fingers):
            raise doc.error((key,), f"expected a face for each finger {list(fingers)}")
        for f, a in raw.items():
            if a not in model.surface_names:
                raise doc.error(
                    (key, f), f"unknown face {a!r}; faces are {list(model.surface_names)}"
                )
        return dict(raw)

    start_faces, goal = faces("start_faces", spec.start_faces), faces("goal", spec.goal)
    order = list(fingers) if spec.relocation_order is None else list(spec.relocation_order)
    for i, f in enumerate(order):
        if f not in fingers:
            raise doc.error(("relocation_order", i), f"unknown finger {f!r}")

    def palm_pose(key: str, raw) -> np.ndarray | None:
        return None if raw is None else _state_vector(doc, raw, key, list(PALM_STATES))

    tw = spec.object_twist
    twist = None if tw is None else (tw.v_x, tw.v_y, tw.omega, tw.duration)
    belief = _belief(doc, spec.belief, model.geometry.polygon)
    try:  # a start tip within START_SNAP_TOLERANCE of its start face is moved onto it
        x0 = model.snap_start(x0, start_faces)
    except ModelError as exc:
        raise doc.error(("start",), str(exc)) from None
    world, world_start, sensing = _world(problem, model, x0, start_faces)
    planner = model
    if spec.belief is not None:  # the run's belief is the prior, the problem's object the world
        if world is not None:
            raise doc.error(
                ("belief",),
                "give the true object as the problem's world: or the believed one as the run's "
                "belief:, not both",
            )
        world, world_start = model, x0
        planner = replace(model, geometry=replace(model.geometry, polygon=belief), name=model.name)
    for f in fingers:
        if not model.on_face(x0, f, start_faces[f], tol=START_FACE_TOLERANCE):
            raise doc.error(
                ("start",),
                f"finger {f} is not on a valid point of face {start_faces[f]} (level "
                f"{model.face_level(x0, f, start_faces[f]):.3g}, h must be < 0, the projection "
                f"at least corner_margin from the corners)",
            )
    return RelocationRun(
        spec.name or path.stem,
        planner,
        Path(problem.file),
        x0,
        goal,
        order,
        _options(doc, spec.options, RegraspOptions),
        path,
        _postprocess_config(doc, spec.refine, spec.timing, problem),
        start_faces=start_faces,
        palm_goal=palm_pose("palm_goal", spec.palm_goal),
        final_palm_goal=palm_pose("final_palm_goal", spec.final_palm_goal),
        object_twist=twist,
        belief=belief,
        world_model=world,
        world_start=world_start,
        sensing=sensing,
    )


def load_run(path: str | Path) -> RelocationRun:
    """Load a relocation run of either model, by its problem's ``manipulation.kind`` (each file
    read once)."""
    path, doc, spec, problem, model = _open(path, None)
    build = _regrasp_run if isinstance(model, RegraspModel) else _relocation_run
    return build(path, doc, spec, problem, model)
