"""Loading manipulation problems (``problems/*.yaml`` with a ``manipulation:`` section) and runs.

The problem file declares ``parameters``, ``states``, ``inputs``, the free kinematics
``dynamics`` (every finger in the air) and a ``manipulation`` section with ``palm``,
``manipulation_variables``, ``min_contacts``, ``fingers`` (tip ``{X, Z}`` and ``inputs``),
``surfaces`` (``level``, ``domain``, ``label``), ``obstacles`` (``inside``, ``label``) and
``limits`` (``expr``, ``kind``). Expressions are parsed by the whitelist of
:func:`stratopt.expr.parse_expression`; surface, domain and obstacle expressions are written in the
tip coordinates ``X`` and ``Z`` and the parameters. Every error is a
:class:`stratopt.config.ConfigError` naming the file, the line and the field. The strata ``S_I^A``
are not written in the file: :class:`~stratopt.manipulation.model.ManipulationModel` enumerates them.

The run file names the problem (relative path), the ``start`` state, the ``goal`` assignment
``{finger: surface}``, the ``relocation_order``, the travel ``direction`` and the planner options.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from stratopt.config import ConfigError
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
from stratopt.manipulation.regrasp import REGRASP_KIND, RegraspModel, load_regrasp_section

STAIR_KIND = "surfaces"
"""``manipulation.kind`` of the general multi-surface model (the default; model A)."""
PALM_ROLES = ("travel", "height")
"""Roles a palm variable can have: moving the palm along the travel direction, or up and down."""
RESERVED_NAMES = ("X", "Z")
"""Tip coordinates; no state, input or parameter may use these names."""


@dataclass
class RelocationOptions:
    """Options of the relocation planner (lengths in the model's units).

    Attributes
    ----------
    clearance : float
        Height kept above an obstacle when a relocation oversteps it (H + clearance).
    gait_lift : float
        Lift height of a finger gait on its own surface (step 2).
    edge_margin : float
        Distance kept between a contact and an estimated edge of its surface.
    reach_margin, leg_margin : float
        Distances kept from the reach and length limits.
    nominal_leg : float
        Body height above the lowest contact that step 1 goes back to.
    scan_spacing : float
        Distance between successive scan points of a finger (step 2).
    scan_points : int
        Scan points per finger and loop iteration.
    max_loops : int
        Step 4 loop limit.
    palm_order : int
        P. Hall order of the palm planner (step 1).
    tolerance : float
        LS tolerance.
    """

    clearance: float = 0.05
    gait_lift: float = 0.04
    edge_margin: float = 0.08
    reach_margin: float = 0.05
    leg_margin: float = 0.02
    nominal_leg: float = 0.40
    scan_spacing: float = 0.15
    scan_points: int = 3
    max_loops: int = 4
    palm_order: int = 2
    tolerance: float = 1e-10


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
    :func:`stratopt.manipulation.regrasp.load_regrasp_section`).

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
