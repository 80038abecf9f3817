"""The optional ``drawing:`` section of a problem file: how to draw the robot seen from above.

Pure data, so that no robot-specific code lives in stratopt: a body polygon in the body frame, a
planar pose given by three expressions of the states, and groups of legs. Each leg is a segment of
length ``length`` from an attachment point on the body, pointing at ``angle`` (radians, in the body
frame, an expression of the states and parameters); a group follows one contact and is drawn as on
the ground where that contact holds and as lifted (dashed, hollow foot) elsewhere::

    drawing:
      pose: {x: x, y: y, heading: th}
      body: [[0.35, 0.15], [0.35, -0.15], [-0.35, -0.15], [-0.35, 0.15]]
      leg_groups:
        - name: tripod 1
          contact: c1
          length: 0.2
          legs:
            - {attach: [0.3, 0.15], angle: pi/2 - phi1}
            - {attach: [0.0, -0.15], angle: -pi/2 + phi1}

Expressions are parsed by :mod:`stratopt.expr` (whitelist, no ``eval``): ``pose`` and ``angle``
over the states and parameters, ``body``, ``attach`` and ``length`` over the parameters only. Every
error names the file, the line and the field.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy
from pydantic import Field, StrictStr

from stratopt import budget
from stratopt.config.errors import ConfigError
from stratopt.config.schema import Identifier, ScalarValue, StrictModel
from stratopt.config.yaml_positions import PathKey, PositionedDocument
from stratopt.expr import ExpressionError, evaluate_numeric, parse_expression

__all__ = [
    "DrawingModel",
    "DrawingSpec",
    "LegGroupModel",
    "LegGroupSpec",
    "LegModel",
    "LegSpec",
    "PoseModel",
    "build_drawing",
]

SECTION = "drawing"
MIN_BODY_VERTICES = 3
DEFAULT_MARGIN = 0.3
IMAGINARY_TOLERANCE = 1e-12
PLAIN_COLOURS = frozenset(
    [f"tab:{c}" for c in ("blue", "orange", "green", "red", "purple")]
    + [f"tab:{c}" for c in ("brown", "pink", "gray", "grey", "olive", "cyan")]
    + [f"C{k}" for k in range(10)]
    + list("bgrcmykw")
    + ["black", "white", "red", "green", "blue", "gray", "grey", "orange", "purple", "none"]
)
"""Colour names every matplotlib release accepts (the Tableau palette, the colour cycle, the
single-letter and a few CSS names), recognised without importing matplotlib: a config that uses
only these and ``#rrggbb``-style hex colours loads without the plotting library (a plan-only run
never imports it); any other name is checked by ``matplotlib.colors.is_color_like``."""
HEX_COLOUR = re.compile(r"#(?:[0-9a-fA-F]{3,4}|[0-9a-fA-F]{6}|[0-9a-fA-F]{8})")


def is_colour(name: str) -> bool:
    """True when matplotlib draws ``name`` as a colour (:data:`PLAIN_COLOURS` and hex without it)."""
    if name in PLAIN_COLOURS or HEX_COLOUR.fullmatch(name):
        return True
    from matplotlib.colors import is_color_like

    return bool(is_color_like(name))


# -- schema ---------------------------------------------------------------------------------------


class PoseModel(StrictModel):
    """The body frame in the plane: position ``(x, y)`` and ``heading`` (radians), expressions."""

    x: ScalarValue
    """World x of the body frame's origin: an expression of the states and parameters."""
    y: ScalarValue
    """World y of the body frame's origin: an expression of the states and parameters."""
    heading: ScalarValue = 0
    """Heading of the body frame in radians (the body x axis), an expression of the states."""


class LegModel(StrictModel):
    """One leg: attachment point ``[bx, by]`` in the body frame and its direction ``angle``."""

    attach: tuple[ScalarValue, ScalarValue]
    """Hip position [bx, by] in the body frame (x forward, y left); parameter expressions."""
    angle: ScalarValue
    """Direction of the leg in the body frame, radians; an expression of the states and parameters."""
    length: ScalarValue | None = None
    """Length of this leg (default: the group's length)."""


class LegGroupModel(StrictModel):
    """Legs that move together and follow one contact (on the ground where it holds)."""

    name: StrictStr | None = None
    """Name shown in the animation's key (default: the contact's name)."""
    contact: Identifier | None = None
    """The contact the group follows: on the ground where it holds, drawn lifted elsewhere (none: always on the ground)."""
    length: ScalarValue = 0.2
    """Leg length (a parameter expression, > 0)."""
    color: StrictStr | None = None
    """A matplotlib colour (default: one of the tab colours)."""
    legs: list[LegModel] = Field(min_length=1)
    """The legs of the group."""


class DrawingModel(StrictModel):
    """The ``drawing:`` section: pose, body polygon (body frame), leg groups and view margin."""

    pose: PoseModel
    """Which states give the body frame in the plane."""
    body: list[tuple[ScalarValue, ScalarValue]] = Field(default_factory=list)
    """Body polygon, at least 3 points [bx, by] in the body frame (empty: no body drawn)."""
    leg_groups: list[LegGroupModel] = Field(default_factory=list)
    """Groups of legs, each following one contact."""
    margin: ScalarValue = DEFAULT_MARGIN
    """Space around the robot's whole motion in the view, in length units (>= 0)."""


class _Section(StrictModel):
    """Wrapper so that validation errors carry the ``drawing.`` prefix and the file's lines."""

    drawing: DrawingModel


# -- built specs ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class LegSpec:
    """A leg: attachment ``(bx, by)`` and ``length`` (parameter expressions), ``angle`` (states)."""

    attach: tuple[sympy.Expr, sympy.Expr]
    angle: sympy.Expr
    length: sympy.Expr


@dataclass(frozen=True)
class LegGroupSpec:
    """A group of legs following ``contact`` (None: always drawn on the ground)."""

    name: str
    contact: str | None
    color: str | None
    legs: tuple[LegSpec, ...]


@dataclass(frozen=True)
class DrawingSpec:
    """A validated ``drawing:`` section; expressions keep the parameters as symbols.

    :meth:`frame` evaluates everything at one state, with the parameter values of the problem.
    """

    pose: tuple[sympy.Expr, sympy.Expr, sympy.Expr]
    body: tuple[tuple[sympy.Expr, sympy.Expr], ...]
    groups: tuple[LegGroupSpec, ...]
    margin: sympy.Expr
    states: tuple[sympy.Symbol, ...]
    line: int | None = None

    def _values(
        self, x: Sequence[float], parameters: Mapping[sympy.Symbol, float]
    ) -> dict[sympy.Symbol, float]:
        values = dict(parameters)
        values.update({s: float(v) for s, v in zip(self.states, x, strict=True)})
        return values

    def pose_at(
        self, x: Sequence[float], parameters: Mapping[sympy.Symbol, float]
    ) -> tuple[float, float, float]:
        """The body frame ``(px, py, heading)`` at state ``x``."""
        values = self._values(x, parameters)
        px, py, th = (float(evaluate_numeric(e, values).real) for e in self.pose)
        return px, py, th

    def frame(self, x: Sequence[float], parameters: Mapping[sympy.Symbol, float]) -> dict[str, Any]:
        """World-frame geometry at state ``x``.

        Returns
        -------
        dict
            ``pose`` (px, py, heading), ``body`` (list of world points), ``legs``: per group a list
            of ``(hip, foot)`` world-point pairs.
        """
        import math

        values = self._values(x, parameters)

        def num(e: sympy.Expr) -> float:
            return float(evaluate_numeric(e, values).real)

        px, py, th = (num(e) for e in self.pose)
        c, s = math.cos(th), math.sin(th)

        def world(bx: float, by: float) -> tuple[float, float]:
            return (px + c * bx - s * by, py + s * bx + c * by)

        body = [world(num(a), num(b)) for a, b in self.body]
        legs = []
        for group in self.groups:
            pairs = []
            for leg in group.legs:
                bx, by = num(leg.attach[0]), num(leg.attach[1])
                ang, length = num(leg.angle), num(leg.length)
                pairs.append(
                    (world(bx, by), world(bx + length * math.cos(ang), by + length * math.sin(ang)))
                )
            legs.append(pairs)
        return {"pose": (px, py, th), "body": body, "legs": legs}


def _expression(
    doc: PositionedDocument,
    path: PathKey,
    text: Any,
    symbols: Mapping[str, sympy.Symbol],
    parameter_names: Sequence[str],
    values: Mapping[sympy.Symbol, float],
    what: str,
) -> sympy.Expr:
    """Parse one expression and check it evaluates to a finite real at a sample point."""
    try:
        expr = parse_expression(
            text, symbols, location=doc.location(path), exponent_symbols=parameter_names
        )
    except ExpressionError as exc:
        raise ConfigError.from_expression(exc) from None
    if expr.free_symbols - set(values):
        return expr  # depends on the states: evaluated frame by frame
    try:
        value = evaluate_numeric(expr, values)
    except ExpressionError as exc:
        raise doc.error(path, f"{what} cannot be evaluated: {exc.reason}") from None
    if abs(value.imag) > IMAGINARY_TOLERANCE * max(1.0, abs(value.real)):
        raise doc.error(path, f"{what} is not real (got {value})")
    return expr


def build_drawing(
    doc: PositionedDocument,
    states: Sequence[sympy.Symbol],
    parameter_symbols: Sequence[sympy.Symbol],
    parameters: Mapping[str, float],
    contacts: Sequence[str],
) -> DrawingSpec | None:
    """Validate the ``drawing:`` section of a loaded problem document (None when absent).

    Parameters
    ----------
    doc : PositionedDocument
        The problem file (positions give the lines of errors).
    states, parameter_symbols : sequence of sympy.Symbol
        The problem's symbols; ``pose`` and ``angle`` may use both, the rest parameters only.
    parameters : mapping str -> float
        Parameter values (to check that every expression evaluates).
    contacts : sequence of str
        Declared contacts, which ``leg_groups[i].contact`` must name.

    Raises
    ------
    ConfigError
        With file, line and field (``drawing.leg_groups[0].legs[1].angle``) of the first problem.
    """
    data = doc.data.get(SECTION) if isinstance(doc.data, dict) else None
    if data is None:
        return None
    section = PositionedDocument(
        doc.file,
        {SECTION: data},
        {k: v for k, v in doc.positions.items() if k == () or k[:1] == (SECTION,)},
    )
    model = section.validate(_Section).drawing
    param_map = {p.name: p for p in parameter_symbols}
    state_map = {s.name: s for s in states}
    with_states = {**param_map, **state_map}
    names = tuple(param_map)
    values = {p: float(parameters[p.name]) for p in parameter_symbols}

    def parse(path: PathKey, text: Any, symbols: Mapping[str, sympy.Symbol], what: str):
        return _expression(doc, path, text, symbols, names, values, what)

    def _positive(expr: sympy.Expr, path: PathKey) -> sympy.Expr:
        if float(evaluate_numeric(expr, values).real) <= 0:
            raise doc.error(path, f"the leg length must be > 0 (got {expr})")
        return expr

    pose_path: PathKey = (SECTION, "pose")
    pose = tuple(
        parse((*pose_path, key), getattr(model.pose, key), with_states, f"pose {key}")
        for key in ("x", "y", "heading")
    )
    points = len(model.body) + sum(len(group.legs) for group in model.leg_groups)
    if budget.MAX_DRAWING_POINTS.exceeded(points):
        where = (SECTION, "body") if len(model.body) >= points / 2 else (SECTION, "leg_groups")
        raise doc.error(
            where,
            "body vertices and legs: " + budget.MAX_DRAWING_POINTS.message(points, "points"),
        )
    if model.body and len(model.body) < MIN_BODY_VERTICES:
        raise doc.error(
            (SECTION, "body"),
            f"the body polygon needs at least {MIN_BODY_VERTICES} points [bx, by], got "
            f"{len(model.body)}",
        )
    body = tuple(
        (
            parse((SECTION, "body", i, 0), bx, param_map, "a body point"),
            parse((SECTION, "body", i, 1), by, param_map, "a body point"),
        )
        for i, (bx, by) in enumerate(model.body)
    )
    groups = []
    for g, group in enumerate(model.leg_groups):
        gpath: PathKey = (SECTION, "leg_groups", g)
        if group.contact is not None and group.contact not in contacts:
            declared = ", ".join(contacts) or "(none declared)"
            raise doc.error(
                (*gpath, "contact"),
                f"unknown contact {group.contact!r}; declared contacts: {declared}",
            )
        if group.color is not None and not is_colour(group.color):
            raise doc.error(
                (*gpath, "color"),
                f"{group.color!r} is not a matplotlib colour (e.g. 'tab:blue', '#1f77b4')",
            )
        group_length = _positive(
            parse((*gpath, "length"), group.length, param_map, "the leg length"),
            (*gpath, "length"),
        )
        legs = []
        for k, leg in enumerate(group.legs):
            lpath: PathKey = (*gpath, "legs", k)
            length = (
                group_length
                if leg.length is None
                else _positive(
                    parse((*lpath, "length"), leg.length, param_map, "the leg length"),
                    (*lpath, "length"),
                )
            )
            legs.append(
                LegSpec(
                    (
                        parse((*lpath, "attach", 0), leg.attach[0], param_map, "an attach point"),
                        parse((*lpath, "attach", 1), leg.attach[1], param_map, "an attach point"),
                    ),
                    parse((*lpath, "angle"), leg.angle, with_states, "the leg angle"),
                    length,
                )
            )
        groups.append(
            LegGroupSpec(
                group.name or (group.contact or f"group {g + 1}"),
                group.contact,
                group.color,
                tuple(legs),
            )
        )
    margin = parse((SECTION, "margin"), model.margin, param_map, "the margin")
    if float(evaluate_numeric(margin, values).real) < 0:
        raise doc.error((SECTION, "margin"), "the margin must be >= 0")
    return DrawingSpec(
        pose,  # type: ignore[arg-type]
        body,
        tuple(groups),
        margin,
        tuple(states),
        doc.line((SECTION,)),
    )
