"""Loading finger-relocation problems and runs: the files of :mod:`stratopt.manipulation`'s models.

* problem files with a ``manipulation:`` section (:func:`load_manipulation_problem`):
  ``manipulation.kind: surfaces`` (the default, model A) declares ``parameters``, ``states``,
  ``inputs``, the free kinematics ``dynamics`` (every finger in the air) and a ``manipulation``
  section with ``palm``, ``manipulation_variables``, ``min_contacts``, ``fingers`` (tip ``{X, Z}``
  and ``inputs``), ``surfaces`` (``level``, ``domain``, ``label``), ``obstacles`` (``inside``,
  ``label``) and ``limits`` (``expr``, ``kind``); surface, domain and obstacle expressions are
  written in the tip coordinates ``X`` and ``Z`` and the parameters. ``kind: regrasp`` (model B)
  declares the parameters of :class:`~stratopt.manipulation.regrasp.RegraspModel`, the carrier's
  inputs and the optional ``load``. The strata ``S_I^A`` are not written in the file: the models
  enumerate them.
* relocation runs (:func:`load_relocation_run`, model A): the problem (relative path), the
  ``start`` state, the ``goal`` assignment ``{finger: surface}``, the ``relocation_order``, the
  travel ``direction`` and the planner options; regrasp runs (:func:`load_regrasp_run`, model B);
  the ``refine:`` and ``timing:`` sections of either (:func:`load_postprocess_config`).

Expressions are parsed by the whitelist of :func:`stratopt.expr.parse_expression`. Every error is
a :class:`stratopt.config.ConfigError` naming the file, the line and the field.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from pydantic import BaseModel, ConfigDict, Field

from stratopt.config.errors import ConfigError
from stratopt.config.kind import DEFAULT_MANIPULATION_KIND
from stratopt.config.schema import RefineOptions, TimingOptions
from stratopt.config.yaml_positions import PositionedDocument, load_yaml
from stratopt.expr import ExpressionError, parse_constant, parse_expression
from stratopt.manipulation.model import (
    LIMIT_KINDS,
    TIP_X,
    TIP_Z,
    Finger,
    Limit,
    ManipulationModel,
    Obstacle,
    Surface,
)
from stratopt.manipulation.planner import RelocationOptions
from stratopt.manipulation.regrasp import (
    CARRIER_INPUTS,
    FACES,
    FINGERS,
    LOAD_KEYS,
    NONNEGATIVE_PARAMETERS,
    PALM_STATES,
    POSITIVE_PARAMETERS,
    REGRASP_KIND,
    REQUIRED_PARAMETERS,
    RegraspGeometry,
    RegraspLoad,
    RegraspModel,
)
from stratopt.manipulation.regrasp_planner import STRING_OPTIONS, RegraspOptions, RegraspRun
from stratopt.timing import Limits, LimitsError

STAIR_KIND = DEFAULT_MANIPULATION_KIND
"""``manipulation.kind`` of the general multi-surface model (the default; model A)."""
PALM_ROLES = ("travel", "height")
"""Roles a palm variable can have: moving the palm along the travel direction, or up and down."""
RESERVED_NAMES = ("X", "Z")
"""Tip coordinates; no state, input or parameter may use these names."""


@dataclass
class RelocationRun:
    """A loaded relocation run."""

    name: str
    model: ManipulationModel
    problem_path: Path
    start: np.ndarray
    goal: dict[str, str]
    relocation_order: list[str]
    direction: float
    options: RelocationOptions = field(default_factory=RelocationOptions)
    path: Path | None = None


def _require(doc: PositionedDocument, data: Mapping, key: str, path: tuple, kind: type) -> Any:
    if key not in data:
        raise doc.error(path, f"missing required field {key!r}")
    value = data[key]
    if not isinstance(value, kind):
        raise doc.error(
            (*path, key), f"expected a {kind.__name__}, got {type(value).__name__} {value!r}"
        )
    return value


def _names(doc: PositionedDocument, data: Mapping, key: str) -> list[str]:
    items = _require(doc, data, key, (), list)
    out = []
    for i, n in enumerate(items):
        if not isinstance(n, str) or not n.isidentifier():
            raise doc.error((key, i), f"expected an identifier, got {n!r}")
        if n in RESERVED_NAMES:
            raise doc.error((key, i), f"{n!r} is reserved for the tip coordinates")
        if n in out:
            raise doc.error((key, i), f"duplicate name {n!r}")
        out.append(n)
    return out


def _expr(doc: PositionedDocument, text: Any, path: tuple, symbols: Mapping[str, sp.Symbol]):
    try:
        return parse_expression(text, symbols, location=doc.location(path))
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None


def load_manipulation_problem(path: str | Path) -> ManipulationModel | RegraspModel:
    """Load a problem file with a ``manipulation:`` section into a :class:`ManipulationModel`.

    ``manipulation.kind`` selects the model: ``surfaces`` (the default, model A: fingers, surfaces,
    obstacles and limits declared in the file) or ``regrasp`` (model B,
    :func:`load_regrasp_section`).

    Raises
    ------
    ConfigError
        For any malformed or inconsistent entry (file, line and field named).
    """
    path = Path(path)
    doc = load_yaml(path)
    data = doc.data
    name = str(data.get("name", path.stem))
    man_section = data.get("manipulation") if isinstance(data, dict) else None
    if isinstance(man_section, dict) and "kind" in man_section:
        kind = man_section["kind"]
        if kind == REGRASP_KIND:
            return load_regrasp_section(doc, path, name, str(data.get("description", "")))
        if kind != STAIR_KIND:
            raise doc.error(
                ("manipulation", "kind"),
                f"unknown model kind {kind!r}; expected {STAIR_KIND} or {REGRASP_KIND}",
            )
    states = _names(doc, data, "states")
    inputs = _names(doc, data, "inputs")
    raw_params = data.get("parameters", {}) or {}
    if not isinstance(raw_params, dict):
        raise doc.error(("parameters",), "expected a mapping name: value")
    params: dict[str, float] = {}
    for p, v in raw_params.items():
        if not str(p).isidentifier() or p in RESERVED_NAMES:
            raise doc.error(("parameters", p), f"invalid parameter name {p!r}")
        try:
            params[p] = parse_constant(
                v, parameters=params, location=doc.location(("parameters", p))
            )
        except ExpressionError as exc:
            raise ConfigError.from_expression(exc) from None
    clash = (set(states) & set(inputs)) | (set(params) & (set(states) | set(inputs)))
    if clash:
        raise doc.error(("states",), f"names declared twice: {sorted(clash)}")
    sx = {n: sp.Symbol(n, real=True) for n in states}
    su = {n: sp.Symbol(n, real=True) for n in inputs}
    sp_ = {n: sp.Symbol(n, real=True) for n in params}
    all_syms = {**sx, **su, **sp_}
    state_param = {**sx, **sp_}
    tip_syms = {"X": TIP_X, "Z": TIP_Z, **sp_}

    dyn_data = _require(doc, data, "dynamics", (), dict)
    for k in dyn_data:
        if k not in sx:
            raise doc.error(("dynamics", k), f"unknown state {k!r}; states are {states}")
    rates = [
        _expr(doc, dyn_data[n], ("dynamics", n), all_syms) if n in dyn_data else sp.Integer(0)
        for n in states
    ]
    for n, r in zip(states, rates, strict=True):
        nonlinear = [u for u in su.values() if sp.diff(r, u, 2) != 0]
        if nonlinear:
            raise doc.error(("dynamics", n), "the kinematics must be linear in the inputs")

    man = _require(doc, data, "manipulation", (), dict)
    mp = ("manipulation",)

    def sym_list(key: str) -> tuple[sp.Symbol, ...]:
        items = man.get(key, []) or []
        if not isinstance(items, list):
            raise doc.error((*mp, key), "expected a list of state names")
        out = []
        for i, n in enumerate(items):
            if n not in sx:
                raise doc.error((*mp, key, i), f"unknown state {n!r}; states are {states}")
            out.append(sx[n])
        return tuple(out)

    palm = sym_list("palm")
    manip = sym_list("manipulation_variables")
    roles_raw = man.get("palm_roles", {}) or {}
    if not isinstance(roles_raw, dict):
        raise doc.error((*mp, "palm_roles"), "expected a mapping role: palm variable")
    roles: dict[str, sp.Symbol] = {}
    for role, var in roles_raw.items():
        if role not in PALM_ROLES:
            raise doc.error(
                (*mp, "palm_roles", role), f"unknown role; expected one of {PALM_ROLES}"
            )
        if var not in sx or sx[var] not in palm:
            raise doc.error((*mp, "palm_roles", role), f"{var!r} is not a palm variable")
        roles[role] = sx[var]

    fingers = []
    for fname, fd in _require(doc, man, "fingers", mp, dict).items():
        fp = (*mp, "fingers", fname)
        if not isinstance(fd, dict):
            raise doc.error(fp, "expected a mapping with tip and inputs")
        tip = _require(doc, fd, "tip", fp, dict)
        if set(tip) != {"X", "Z"}:
            raise doc.error((*fp, "tip"), "expected exactly the keys X and Z")
        tx = _expr(doc, tip["X"], (*fp, "tip", "X"), state_param)
        tz = _expr(doc, tip["Z"], (*fp, "tip", "Z"), state_param)
        fin = []
        for i, u in enumerate(_require(doc, fd, "inputs", fp, list)):
            if u not in su:
                raise doc.error((*fp, "inputs", i), f"unknown input {u!r}; inputs are {inputs}")
            fin.append(su[u])
        fingers.append(Finger(str(fname), (tx, tz), tuple(fin), doc.line(fp)))

    surfaces = []
    for sname, sd in _require(doc, man, "surfaces", mp, dict).items():
        spth = (*mp, "surfaces", sname)
        if not isinstance(sd, dict):
            raise doc.error(spth, "expected a mapping with level, domain and label")
        level = _expr(
            doc, _require(doc, sd, "level", spth, (str, int, float)), (*spth, "level"), tip_syms
        )
        dom = sd.get("domain", []) or []
        if not isinstance(dom, list):
            raise doc.error((*spth, "domain"), "expected a list of expressions (each >= 0)")
        domain = tuple(_expr(doc, d, (*spth, "domain", i), tip_syms) for i, d in enumerate(dom))
        surfaces.append(
            Surface(str(sname), level, domain, str(sd.get("label", sname)), doc.line(spth))
        )

    obstacles = []
    for oname, od in (man.get("obstacles", {}) or {}).items():
        op = (*mp, "obstacles", oname)
        inside = _require(doc, od, "inside", op, list)
        exprs = tuple(_expr(doc, e, (*op, "inside", i), tip_syms) for i, e in enumerate(inside))
        for i, e in enumerate(exprs):
            if (
                sp.diff(e, TIP_X, 2) != 0
                or sp.diff(e, TIP_Z, 2) != 0
                or sp.diff(e, TIP_X, TIP_Z) != 0
            ):
                raise doc.error((*op, "inside", i), "obstacle inequalities must be linear in X, Z")
            if sp.diff(e, TIP_X) == 0 and sp.diff(e, TIP_Z) == 0:
                raise doc.error((*op, "inside", i), "obstacle inequality does not depend on X or Z")
        obstacles.append(Obstacle(str(oname), exprs, str(od.get("label", oname)), doc.line(op)))

    limits = []
    for lname, ld in (man.get("limits", {}) or {}).items():
        lp = (*mp, "limits", lname)
        if not isinstance(ld, dict):
            raise doc.error(lp, "expected a mapping with expr and kind")
        kind = str(ld.get("kind", "other"))
        if kind not in LIMIT_KINDS:
            raise doc.error((*lp, "kind"), f"unknown kind {kind!r}; expected one of {LIMIT_KINDS}")
        e = _expr(doc, _require(doc, ld, "expr", lp, (str, int, float)), (*lp, "expr"), state_param)
        limits.append(Limit(str(lname), e, kind, doc.line(lp)))

    min_contacts = man.get("min_contacts", 1)
    if not isinstance(min_contacts, int) or isinstance(min_contacts, bool):
        raise doc.error((*mp, "min_contacts"), "expected an integer")
    return ManipulationModel(
        name=name,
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
        min_contacts=min_contacts,
        source=str(path),
        description=str(data.get("description", "")),
    )


def load_relocation_run(path: str | Path) -> RelocationRun:
    """Load a relocation run file (module docstring); the problem path is relative to it."""
    path = Path(path)
    doc = load_yaml(path)
    data = doc.data
    prob = _require(doc, data, "problem", (), str)
    problem_path = (path.parent / prob).resolve()
    model = load_manipulation_problem(problem_path)
    start = _require(doc, data, "start", (), dict)
    names = [str(s) for s in model.states]
    unknown = [k for k in start if k not in names]
    if unknown:
        raise doc.error(("start", unknown[0]), f"unknown state; states are {names}")
    missing = [n for n in names if n not in start]
    if missing:
        raise doc.error(("start",), f"missing states {missing}")
    try:
        x0 = np.array(
            [parse_constant(start[n], location=doc.location(("start", n))) for n in names]
        )
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None
    goal_raw = _require(doc, data, "goal", (), dict)
    goal: dict[str, str] = {}
    for f, s in goal_raw.items():
        if str(f) not in model.finger_names:
            raise doc.error(("goal", f), f"unknown finger; fingers are {list(model.finger_names)}")
        if str(s) not in model.surface_names:
            raise doc.error(
                ("goal", f), f"unknown surface {s!r}; surfaces are {list(model.surface_names)}"
            )
        goal[str(f)] = str(s)
    order = [str(f) for f in data.get("relocation_order", list(goal))]
    for i, f in enumerate(order):
        if f not in goal:
            raise doc.error(("relocation_order", i), f"finger {f!r} has no goal surface")
    direction = data.get("direction", 1)
    if direction not in (1, -1):
        raise doc.error(("direction",), "expected 1 or -1")
    opts = RelocationOptions()
    raw = data.get("options", {}) or {}
    for k, v in raw.items():
        if not hasattr(opts, k):
            raise doc.error(
                ("options", k), f"unknown option; options are {list(vars(RelocationOptions()))}"
            )
        default = getattr(opts, k)
        if isinstance(default, int) and not isinstance(default, bool) and not isinstance(v, int):
            raise doc.error(("options", k), f"expected an integer, got {v!r}")
        if not isinstance(v, (int, float)) or isinstance(v, bool) or v < 0:
            raise doc.error(("options", k), f"expected a non-negative number, got {v!r}")
        setattr(opts, k, type(default)(v))
    return RelocationRun(
        str(data.get("name", path.stem)),
        model,
        problem_path,
        x0,
        goal,
        order,
        float(direction),
        opts,
        path,
    )


# ---------------------------------------------------------------------- regrasp problems
def load_regrasp_section(
    doc: PositionedDocument, path: Path, name: str, description: str
) -> RegraspModel:
    """Build a :class:`RegraspModel` from a problem file whose ``manipulation.kind`` is regrasp.

    The file declares ``parameters`` (:data:`REQUIRED_PARAMETERS`, validated: ``A, B, clearance,
    finger_gap, reach > 0``, ``mu, corner_margin >= 0``, ``corner_margin < min(A, B)``) and
    ``manipulation: {kind: regrasp, carrier_inputs: [v, w]}``; states, inputs and strata are
    those of the module docstring. Errors name the file, the line and the field.
    """
    data = doc.data
    raw = data.get("parameters", {}) or {}
    if not isinstance(raw, dict):
        raise doc.error(("parameters",), "expected a mapping name: value")
    params: dict[str, float] = {}
    for p, v in raw.items():
        try:
            params[str(p)] = parse_constant(
                v, parameters=params, location=doc.location(("parameters", p))
            )
        except ExpressionError as exc:
            raise ConfigError.from_expression(exc) from None
    for p in REQUIRED_PARAMETERS:
        if p not in params:
            raise doc.error(("parameters",), f"missing parameter {p!r} (regrasp model)")
    for p in POSITIVE_PARAMETERS:
        if not params[p] > 0:
            raise doc.error(("parameters", p), f"{p} must be positive, got {params[p]}")
    for p in NONNEGATIVE_PARAMETERS:
        if not params[p] >= 0:
            raise doc.error(
                ("parameters", p),
                f"{p} must be non-negative, got {params[p]}"
                + (" (a friction coefficient is >= 0)" if p == "mu" else ""),
            )
    if params["corner_margin"] >= min(params["A"], params["B"]):
        raise doc.error(("parameters", "corner_margin"), "corner_margin must be below min(A, B)")
    man = data["manipulation"]
    ci = man.get("carrier_inputs", list(CARRIER_INPUTS))
    if not isinstance(ci, list) or any(c not in CARRIER_INPUTS for c in ci) or "v" not in ci:
        raise doc.error(("manipulation", "carrier_inputs"), f"expected [v] or [v, w], got {ci!r}")
    unknown = sorted(set(man) - {"kind", "carrier_inputs", "load"})
    if unknown:
        raise doc.error(
            ("manipulation", unknown[0]),
            "unknown key for a regrasp model; expected kind, carrier_inputs, load",
        )
    geometry = RegraspGeometry(**{p: float(params[p]) for p in REQUIRED_PARAMETERS})
    return RegraspModel(
        geometry,
        tuple(c for c in CARRIER_INPUTS if c in ci),
        name,
        str(path),
        description,
        {sp.Symbol(k, real=True): v for k, v in params.items()},
        _load_section(doc, man.get("load")),
    )


def _load_section(doc: PositionedDocument, raw) -> RegraspLoad:
    """``manipulation.load`` (optional): :class:`RegraspLoad`, validated with file and line."""
    if raw is None:
        return RegraspLoad()
    lp = ("manipulation", "load")
    if not isinstance(raw, dict):
        raise doc.error(lp, f"expected a mapping with keys {list(LOAD_KEYS)}")
    unknown = sorted(set(raw) - set(LOAD_KEYS))
    if unknown:
        raise doc.error((*lp, unknown[0]), f"unknown key; expected {list(LOAD_KEYS)}")
    values: dict = {}
    for key in LOAD_KEYS[:3]:
        if key in raw:
            v = raw[key]
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v >= 0:
                raise doc.error((*lp, key), f"expected a non-negative number, got {v!r}")
            values[key] = float(v)
    if "external_wrench" in raw:
        w = raw["external_wrench"]
        if (
            not isinstance(w, list)
            or len(w) != 3
            or any(not isinstance(c, (int, float)) or isinstance(c, bool) for c in w)
        ):
            raise doc.error(
                (*lp, "external_wrench"), f"expected [f_x, f_y, tau] (three numbers), got {w!r}"
            )
        values["external_wrench"] = tuple(float(c) for c in w)
    return RegraspLoad(**values)


# ---------------------------------------------------------------------- regrasp runs
def _state_vector(doc, data, key, names, required=True) -> np.ndarray | None:
    if key not in data:
        if required:
            raise doc.error((), f"missing required field {key!r}")
        return None
    raw = data[key]
    if not isinstance(raw, dict):
        raise doc.error((key,), "expected a mapping state: value")
    unknown = [k for k in raw if k not in names]
    if unknown:
        raise doc.error((key, unknown[0]), f"unknown state; expected {names}")
    missing = [n for n in names if n not in raw]
    if missing:
        raise doc.error((key,), f"missing {missing}")
    try:
        return np.array([parse_constant(raw[n], location=doc.location((key, n))) for n in names])
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None


def load_regrasp_run(path: str | Path, model: RegraspModel | None = None) -> RegraspRun:
    """Load a regrasp run file: ``problem``, ``start``, ``start_faces``, ``goal``,
    ``relocation_order``, ``palm_goal``, ``final_palm_goal``, ``object_twist``, ``belief`` and
    ``options`` (:class:`RegraspOptions`). Errors name the file, the line and the field."""
    path = Path(path)
    doc = load_yaml(path)
    data = doc.data
    if not isinstance(data.get("problem"), str):
        raise doc.error(("problem",), "expected the problem file (a path relative to this file)")
    problem_path = (path.parent / data["problem"]).resolve()
    if model is None:
        loaded = load_manipulation_problem(problem_path)
        if not isinstance(loaded, RegraspModel):
            raise doc.error(("problem",), "the problem is not a regrasp model")
        model = loaded
    x0 = _state_vector(doc, data, "start", model.state_names)

    def faces(key: str) -> dict[str, str]:
        raw = data.get(key)
        if not isinstance(raw, dict) or set(map(str, raw)) != set(FINGERS):
            raise doc.error((key,), f"expected a face for each finger {list(FINGERS)}")
        out = {}
        for f, a in raw.items():
            if str(a) not in FACES:
                raise doc.error((key, f), f"unknown face {a!r}; faces are {list(FACES)}")
            out[str(f)] = str(a)
        return out

    start_faces, goal = faces("start_faces"), faces("goal")
    order = [str(f) for f in data.get("relocation_order", list(FINGERS))]
    for i, f in enumerate(order):
        if f not in FINGERS:
            raise doc.error(("relocation_order", i), f"unknown finger {f!r}")
    palm_names = list(PALM_STATES)
    palm_goal = _state_vector(doc, data, "palm_goal", palm_names, required=False)
    final_palm = _state_vector(doc, data, "final_palm_goal", palm_names, required=False)
    twist = None
    if "object_twist" in data:
        tw = data["object_twist"]
        keys = ("v_x", "v_y", "omega", "duration")
        if not isinstance(tw, dict) or set(tw) != set(keys):
            raise doc.error(("object_twist",), f"expected exactly the keys {list(keys)}")
        try:
            vals = [parse_constant(tw[k], location=doc.location(("object_twist", k))) for k in keys]
        except ExpressionError as exc:
            raise ConfigError.from_expression(exc) from None
        if vals[3] < 0:
            raise doc.error(("object_twist", "duration"), "expected a non-negative duration")
        twist = tuple(vals)
    g = model.geometry
    belief_raw = data.get("belief", {"A": g.A, "B": g.B})
    if not isinstance(belief_raw, dict) or set(belief_raw) != {"A", "B"}:
        raise doc.error(("belief",), "expected {A: .., B: ..} (the believed half sides)")
    belief = []
    for k in ("A", "B"):
        v = belief_raw[k]
        if not isinstance(v, (int, float)) or isinstance(v, bool) or v <= 0:
            raise doc.error(("belief", k), f"expected a positive number, got {v!r}")
        belief.append(float(v))
    opts = RegraspOptions()
    raw = data.get("options", {}) or {}
    if not isinstance(raw, dict):
        raise doc.error(("options",), "expected a mapping")
    for k, v in raw.items():
        if not hasattr(opts, k):
            raise doc.error(("options", k), f"unknown option; options are {list(vars(opts))}")
        default = getattr(opts, k)
        if isinstance(default, str):
            if v not in STRING_OPTIONS[k]:
                raise doc.error(("options", k), f"expected one of {STRING_OPTIONS[k]}, got {v!r}")
            setattr(opts, k, v)
            continue
        if isinstance(default, int) and not isinstance(v, int):
            raise doc.error(("options", k), f"expected an integer, got {v!r}")
        if not isinstance(v, (int, float)) or isinstance(v, bool) or v < 0:
            raise doc.error(("options", k), f"expected a non-negative number, got {v!r}")
        setattr(opts, k, type(default)(v))
    if opts.speed <= 0:
        raise doc.error(("options", "speed"), "expected a positive speed")
    for f in FINGERS:
        if not model.on_face(x0, f, start_faces[f], tol=1e-9):
            raise doc.error(
                ("start",),
                f"finger {f} is not on a valid point of face {start_faces[f]} (level "
                f"{model.face_level(x0, f, start_faces[f]):.3g}, h must be < 0, the projection "
                f"at least corner_margin from the corners)",
            )
    return RegraspRun(
        str(data.get("name", path.stem)),
        model,
        problem_path,
        x0,
        start_faces,
        goal,
        order,
        palm_goal,
        final_palm,
        twist,
        (belief[0], belief[1]),
        opts,
        path,
    )


# ---------------------------------------------------------------------- refine: and timing:
LIFT_CLEARANCE_MESSAGE = (
    "does not apply to relocation plans: their lifts are designed by the planner and the "
    "obstacle clearance of every free tip is imposed instead"
)


class _Sections(BaseModel):
    """The ``refine:`` and ``timing:`` sections of a relocation run file (other keys ignored)."""

    model_config = ConfigDict(extra="ignore")
    refine: RefineOptions = Field(default_factory=RefineOptions)
    timing: TimingOptions = Field(default_factory=TimingOptions)


@dataclass(frozen=True)
class PostprocessConfig:
    """What a relocation run asks for after planning."""

    refine: RefineOptions
    timing: TimingOptions
    limits: Limits | None
    run_path: Path | None = None

    @property
    def enabled(self) -> bool:
        return self.refine.enabled or self.timing.mode != "computed"


def load_postprocess_config(run_path: str | Path, problem_path: str | Path) -> PostprocessConfig:
    """Read ``refine:``/``timing:`` from the run file and ``limits:`` from the problem file.

    Raises
    ------
    ConfigError
        Malformed sections (file, line and field named), a timing mode that needs limits when the
        problem declares none, or ``per_waypoint`` timing (relocation phases carry no times).
    """
    run_path, problem_path = Path(run_path), Path(problem_path)
    doc = load_yaml(run_path)
    sections = doc.validate(_Sections)
    if sections.timing.per_waypoint:
        raise doc.error(
            ("timing", "per_waypoint"),
            "a relocation plan has no waypoint times; use timing.duration (a total) instead",
        )
    if sections.refine.lift_clearance is not None:
        raise doc.error(("refine", "lift_clearance"), LIFT_CLEARANCE_MESSAGE)
    problem = load_yaml(problem_path)
    raw = problem.data.get("limits") if isinstance(problem.data, dict) else None
    limits = None
    if raw:
        try:
            limits = Limits.from_mapping(raw, source=f"{problem_path}: limits")
        except LimitsError as exc:
            raise problem.error(("limits",), str(exc)) from None
    if sections.timing.mode in ("time_optimal", "duration") and limits is None:
        raise doc.error(
            ("timing", "mode"),
            f"timing.mode {sections.timing.mode!r} needs actuator limits: add a 'limits:' "
            f"section (velocity/acceleration per input) to {problem_path}",
        )
    return PostprocessConfig(sections.refine, sections.timing, limits, run_path)
