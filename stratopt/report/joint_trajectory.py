"""A sampled motion as a ROS 2 ``trajectory_msgs/msg/JointTrajectory``, without ROS.

:func:`joint_trajectory` turns a :class:`~stratopt.simulate.SampledTrajectory` (uniform samples
``t_k`` of a plan with the states ``x_k``, their rates ``x'_k`` and accelerations ``x''_k``) into
plain data of the message's shape, which ``yaml.safe_load`` or ``json.load`` reads back and a ROS 2
node can fill a message from field by field::

    header: {stamp: {sec: 0, nanosec: 0}, frame_id: ""}
    joint_names: [x, y, th]
    points:
      - positions: [...]        # one value per joint name
        velocities: [...]
        accelerations: [...]
        effort: []
        time_from_start: {sec: 0, nanosec: 10000000}

The joints are the states by default. For a problem with a ``drawing:`` section
(:mod:`stratopt.config.drawing`), :func:`leg_coordinates` gives each leg's own coordinates, its
``angle`` (the leg's expression) and its ``lift`` (its group's contact level), with their first and
second time derivatives by the chain rule; :func:`joint_trajectory` takes them instead of or beside
the states (:func:`export_joint_trajectory` does both in one call). :func:`save_joint_trajectory`
writes YAML or JSON atomically; ``joint_trajectory.schema.json`` beside this module is the JSON
Schema of the exported shape (:func:`joint_trajectory_schema`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import sympy as sp
import yaml

from stratopt.errors import StratoptError
from stratopt.io import dumps_json, write_text_atomic
from stratopt.systems.compile import to_numpy

if TYPE_CHECKING:
    from stratopt.config.drawing import DrawingSpec
    from stratopt.simulate import SampledTrajectory

__all__ = [
    "SCHEMA_FILE",
    "JointColumns",
    "check_joint_trajectory",
    "export_joint_trajectory",
    "joint_trajectory",
    "joint_trajectory_schema",
    "leg_coordinates",
    "save_joint_trajectory",
    "state_columns",
    "time_from_start",
]

NANOSECONDS_PER_SECOND = 10**9
"""``builtin_interfaces/msg/Duration``: ``nanosec`` runs over ``0 .. 10**9 - 1``."""
INT32_MAX = 2**31 - 1
"""The largest ``sec`` of a ``Duration`` (an ``int32``)."""
SCHEMA_FILE = "joint_trajectory.schema.json"
"""The JSON Schema of the exported shape, a file of this package (``stratopt/report/``)."""
YAML_SUFFIXES = (".yaml", ".yml")
JSON_SUFFIXES = (".json",)
SEPARATOR = "/"
"""Between the parts of a leg coordinate's name: ``<group>/leg_<k>/<coordinate>``."""
ANGLE = "angle"
LIFT = "lift"
LEG_PREFIX = "leg_"
NAME_RUN = re.compile(r"[^A-Za-z0-9_]+")
"""Characters of a group name that a joint name does not keep (a run of them becomes ``_``)."""
HEADER_FIELDS = ("stamp", "frame_id")
POINT_VALUES = ("positions", "velocities", "accelerations")
POINT_FIELDS = (*POINT_VALUES, "effort", "time_from_start")
YAML_WIDTH = 1 << 16
"""Line width of the YAML writer: a list of names stays on one line."""


class JointColumns(NamedTuple):
    """Joint coordinates sampled at the times of a trajectory.

    Attributes
    ----------
    names : tuple of str
        One name per column.
    positions, velocities, accelerations : ndarray (S, J)
        ``q_j(t_k)``, ``q_j'(t_k)`` and ``q_j''(t_k)``: sample ``k`` in row ``k``, joint ``j`` in
        column ``j``.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


# -- time -----------------------------------------------------------------------------------------


def _nanoseconds(t: float) -> int:
    """``round(t * 10**9)`` of the float's exact value (ties to even), as an integer."""
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
        raise StratoptError(f"time_from_start: a time must be a number of seconds, got {t!r}")
    value = float(t)
    if not math.isfinite(value) or value < 0:
        raise StratoptError(f"time_from_start: a time must be finite and >= 0, got {value!r}")
    total = round(Fraction(value) * NANOSECONDS_PER_SECOND)
    if total // NANOSECONDS_PER_SECOND > INT32_MAX:
        raise StratoptError(
            f"time_from_start: {value:g} s is more than a Duration holds ({INT32_MAX} s)"
        )
    return int(total)


def time_from_start(t: float) -> dict[str, int]:
    """``t`` seconds as a ``builtin_interfaces/msg/Duration``: ``{"sec": s, "nanosec": n}``.

    With ``N = round(t * 10**9)`` (the exact value of the float ``t``, ties to even),
    ``s = floor(N / 10**9)`` and ``n = N - 10**9 s`` in ``0 .. 999999999``, so that
    ``|s + n * 1e-9 - t| <= 0.5 ns`` and a fraction that rounds up to a whole second carries into
    ``sec`` (``0.9999999999`` -> ``{"sec": 1, "nanosec": 0}``).

    Raises
    ------
    StratoptError
        ``t`` not a finite number >= 0, or more seconds than an ``int32`` holds.
    """
    sec, nanosec = divmod(_nanoseconds(t), NANOSECONDS_PER_SECOND)
    return {"sec": int(sec), "nanosec": int(nanosec)}


# -- columns --------------------------------------------------------------------------------------


def _checked_trajectory(traj: SampledTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """``(t, states)`` of ``traj`` after checking the shapes and that the derivatives are there."""
    for name in ("t", "states", "state_names", "state_rates", "state_accelerations"):
        if not hasattr(traj, name):
            raise StratoptError(
                f"joint trajectory: expected a SampledTrajectory (PlanResult.sample), got "
                f"{type(traj).__name__} without {name!r}"
            )
    t = np.asarray(traj.t, dtype=float)
    states = np.asarray(traj.states, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise StratoptError("joint trajectory: the trajectory has no sample")
    if states.shape != (t.size, len(traj.state_names)):
        raise StratoptError(
            f"joint trajectory: states of shape {states.shape}, expected "
            f"({t.size}, {len(traj.state_names)}) (samples, state names)"
        )
    for name in ("state_rates", "state_accelerations"):
        values = getattr(traj, name)
        if values is None:
            raise StratoptError(
                f"joint trajectory: the trajectory has no {name} (sample the plan with "
                "PlanResult.sample, which computes the states' rates and accelerations)"
            )
        if np.shape(values) != states.shape:
            raise StratoptError(
                f"joint trajectory: {name} of shape {np.shape(values)}, expected {states.shape}"
            )
    return t, states


def state_columns(traj: SampledTrajectory) -> JointColumns:
    """The states as joints: positions ``x``, velocities ``x'`` and accelerations ``x''``.

    Raises
    ------
    StratoptError
        ``traj`` without samples or without its states' rates and accelerations.
    """
    _, states = _checked_trajectory(traj)
    return JointColumns(
        tuple(str(n) for n in traj.state_names),
        states,
        np.asarray(traj.state_rates, dtype=float),
        np.asarray(traj.state_accelerations, dtype=float),
    )


def _joint_name(text: str) -> str:
    """``text`` with every run of characters other than letters, digits and ``_`` as one ``_``."""
    return NAME_RUN.sub("_", text).strip("_")


def _group_names(drawing: DrawingSpec) -> list[str]:
    """One distinct joint-name prefix per leg group (``tripod 1`` -> ``tripod_1``); a name left
    empty is ``group_<g>``, a repeated one gets ``_<g>`` (``g`` the group's 1-based index)."""
    names: list[str] = []
    for g, group in enumerate(drawing.groups, start=1):
        name = _joint_name(group.name) or f"group_{g}"
        while name in names:
            name = f"{name}_{g}"
        names.append(name)
    return names


def _parameter_values(system: Any) -> dict[str, float]:
    """Parameter values by name (``system.parameters`` keyed by symbols or by names)."""
    return {str(k): float(v) for k, v in dict(getattr(system, "parameters", {}) or {}).items()}


def _contact_level(system: Any, contact: str) -> sp.Expr:
    contacts = getattr(system, "contacts", None)
    if not isinstance(contacts, Mapping):
        raise StratoptError(
            "leg_coordinates: system must be the problem's stratified system (Planner.system) "
            f"or its problem, got {type(system).__name__}"
        )
    if contact not in contacts:
        declared = ", ".join(contacts) or "(none)"
        raise StratoptError(
            f"leg_coordinates: the drawing's contact {contact!r} is not a contact of the "
            f"system (declared: {declared})"
        )
    return sp.sympify(contacts[contact].level)


def _derivative_expressions(
    expr: sp.Expr,
    states: Sequence[sp.Symbol],
    rates: Sequence[sp.Symbol],
    accels: Sequence[sp.Symbol],
) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """``(q, q', q'')`` of ``q = expr(x)`` along a motion with rates ``v = x'``, ``w = x''``:
    ``q' = grad q . v`` and ``q'' = v^T (Hess q) v + grad q . w``."""
    grad = [sp.diff(expr, s) for s in states]
    first = sp.Add(*(g * v for g, v in zip(grad, rates, strict=True)))
    second = sp.Add(
        *(
            sp.diff(grad[i], states[j]) * rates[i] * rates[j]
            for i in range(len(states))
            for j in range(len(states))
        ),
        *(g * w for g, w in zip(grad, accels, strict=True)),
    )
    return expr, first, second


def leg_coordinates(
    traj: SampledTrajectory, system: Any, drawing: DrawingSpec | None
) -> JointColumns:
    """Each leg's angle and lift along a sampled motion, with their first and second derivatives.

    For leg ``k`` of group ``G`` with angle expression ``a(x)`` (the leg's ``angle`` in the
    drawing, parameters replaced by their values) and its group's contact level ``phi_c(x)``
    (``lift``: 0 on the ground, > 0 lifted; 0 throughout for a group without a contact), each
    coordinate ``q(x)`` is sampled with the chain rule along ``x(t)``:

    .. math::

        q' = \\nabla q(x) \\cdot x', \\qquad
        q'' = x'^T \\, \\nabla^2 q(x) \\, x' + \\nabla q(x) \\cdot x'',

    with ``x'`` and ``x''`` the trajectory's ``state_rates`` and ``state_accelerations``. The
    columns are named ``<group>/leg_<k>/angle`` and ``<group>/leg_<k>/lift`` (``k`` from 0 in the
    drawing's order, the group's name with every run of characters other than letters, digits and
    ``_`` made one ``_``: ``tripod 1`` -> ``tripod_1``), leg by leg, group by group.

    Parameters
    ----------
    traj : SampledTrajectory
        The sampled motion (:meth:`stratopt.api.PlanResult.sample`).
    system : StratifiedSystem or ProblemSpec
        Gives the contact levels (``contacts[c].level``) and the parameter values
        (``parameters``): ``Planner.system`` or ``Planner.run.problem``.
    drawing : DrawingSpec
        The problem's ``drawing:`` section (``Planner.run.problem.drawing``).

    Returns
    -------
    JointColumns
        ``(names, positions, velocities, accelerations)``, arrays of shape ``(S, 2 L)`` for ``S``
        samples and ``L`` legs.

    Raises
    ------
    StratoptError
        No drawing or no leg group, a contact or state the system or trajectory lacks, a
        trajectory without derivatives, or a coordinate that is not finite at a sample.
    """
    if drawing is None or not getattr(drawing, "groups", ()):
        raise StratoptError(
            "leg_coordinates: the problem has no drawing: section with leg groups (the legs' "
            "coordinates come from its leg angles and the groups' contacts)"
        )
    t, states = _checked_trajectory(traj)
    state_names = [str(n) for n in traj.state_names]
    parameters = _parameter_values(system)
    state_symbols = [sp.Dummy(n, real=True) for n in state_names]  # any name lambdifies
    by_name = dict(zip(state_names, state_symbols, strict=True))

    def prepared(expr: Any, what: str) -> sp.Expr:
        """``expr`` over :data:`state_symbols` (matched by name), parameters replaced."""
        expr = sp.sympify(expr)
        replace: dict[sp.Symbol, Any] = {}
        for s in expr.free_symbols:
            if s.name in by_name:
                replace[s] = by_name[s.name]
            elif s.name in parameters:
                replace[s] = sp.Float(parameters[s.name])
            else:
                raise StratoptError(
                    f"leg_coordinates: {what} uses {s.name!r}, neither a state of the "
                    f"trajectory ({', '.join(state_names)}) nor a parameter"
                )
        return expr.xreplace(replace)

    names: list[str] = []
    exprs: list[sp.Expr] = []
    zero = sp.Integer(0)
    for prefix, group in zip(_group_names(drawing), drawing.groups, strict=True):
        level = (
            zero
            if group.contact is None
            else prepared(_contact_level(system, group.contact), f"contact {group.contact}")
        )
        for k, leg in enumerate(group.legs):
            leg_name = f"{prefix}{SEPARATOR}{LEG_PREFIX}{k}"
            names += [f"{leg_name}{SEPARATOR}{ANGLE}", f"{leg_name}{SEPARATOR}{LIFT}"]
            exprs += [prepared(leg.angle, f"the angle of {leg_name}"), level]
    rates = [sp.Dummy(f"d_{n}") for n in state_names]
    accels = [sp.Dummy(f"dd_{n}") for n in state_names]
    outputs = [e for q in exprs for e in _derivative_expressions(q, state_symbols, rates, accels)]
    values = to_numpy(outputs, [*state_symbols, *rates, *accels])(
        *states.T,
        *np.asarray(traj.state_rates, dtype=float).T,
        *np.asarray(traj.state_accelerations, dtype=float).T,
    )
    table = np.column_stack(
        [np.broadcast_to(np.asarray(v, dtype=float), t.shape) for v in values]
    ).reshape(t.size, len(names), 3)
    bad = ~np.isfinite(table)
    if bad.any():
        k, j, order = (int(i[0]) for i in np.nonzero(bad))
        what = ("", " rate", " acceleration")[order]
        raise StratoptError(
            f"leg_coordinates: {names[j]}{what} is not finite at t = {t[k]:.9g} s (sample {k})"
        )
    return JointColumns(
        tuple(names), table[:, :, 0].copy(), table[:, :, 1].copy(), table[:, :, 2].copy()
    )


# -- the message ----------------------------------------------------------------------------------


def _as_columns(columns: Any, samples: int) -> JointColumns:
    try:
        names, positions, velocities, accelerations = columns
    except (TypeError, ValueError):
        raise StratoptError(
            "joint_trajectory: columns must be (names, positions, velocities, accelerations) "
            f"(leg_coordinates), got {type(columns).__name__}"
        ) from None
    names = tuple(str(n) for n in names)
    arrays = []
    for label, values in (
        ("positions", positions),
        ("velocities", velocities),
        ("accelerations", accelerations),
    ):
        array = np.asarray(values, dtype=float)
        if array.shape != (samples, len(names)):
            raise StratoptError(
                f"joint_trajectory: columns' {label} of shape {array.shape}, expected "
                f"({samples}, {len(names)}) (the trajectory's samples, the columns' names)"
            )
        arrays.append(array)
    return JointColumns(names, *arrays)


def joint_trajectory(
    traj: SampledTrajectory,
    joint_names: Sequence[str] | None = None,
    columns: JointColumns | None = None,
    *,
    frame_id: str = "",
) -> dict[str, Any]:
    """A sampled motion as a ``trajectory_msgs/msg/JointTrajectory``-shaped mapping.

    One point per sample ``t_k``: ``positions``, ``velocities`` and ``accelerations`` of the
    joints in ``joint_names`` order, an empty ``effort`` and ``time_from_start`` =
    :func:`time_from_start` ``(t_k)``. The header's stamp is zero (the receiver stamps the
    message; ``time_from_start`` counts from it). A sample whose time rounds to the same
    nanosecond as the next one is left out, so the times strictly increase (only the plan's end,
    appended to the grid, can fall within 1 ns of a grid time).

    Parameters
    ----------
    traj : SampledTrajectory
        The sampled motion (:meth:`stratopt.api.PlanResult.sample`), with ``state_rates`` and
        ``state_accelerations``.
    joint_names : sequence of str, optional
        The joints, in order, among the states and ``columns``' names (default: the states, then
        ``columns``' names). ``joint_names=legs.names`` with ``columns=legs`` exports the legs
        instead of the states.
    columns : JointColumns, optional
        More joints sampled at ``traj.t``, e.g. :func:`leg_coordinates`.
    frame_id : str
        The header's ``frame_id`` (default empty).

    Returns
    -------
    dict
        ``header`` (``stamp`` ``{sec, nanosec}``, ``frame_id``), ``joint_names``, ``points``;
        only ``dict``, ``list``, ``str``, ``int`` and ``float``, so ``yaml.safe_dump`` and
        ``json.dumps`` write it (:func:`save_joint_trajectory`).

    Raises
    ------
    StratoptError
        A trajectory without samples or derivatives, times that do not increase, an unknown or
        repeated joint name, columns of the wrong shape, or a value that is not finite.
    """
    t, _ = _checked_trajectory(traj)
    available = [state_columns(traj)]
    if columns is not None:
        available.append(_as_columns(columns, t.size))
    where: dict[str, tuple[int, int]] = {}
    for c, block in enumerate(available):
        for j, name in enumerate(block.names):
            if name in where:
                raise StratoptError(f"joint_trajectory: the joint name {name!r} is repeated")
            where[name] = (c, j)
    if joint_names is None:
        chosen = list(where)
    elif isinstance(joint_names, str):
        raise StratoptError("joint_trajectory: joint_names must be a list of names, not a string")
    else:
        chosen = [str(n) for n in joint_names]
    if not chosen:
        raise StratoptError("joint_trajectory: no joint to export")
    unknown = [n for n in chosen if n not in where]
    if unknown:
        raise StratoptError(
            f"joint_trajectory: unknown joint name(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(where)}"
        )
    if len(set(chosen)) != len(chosen):
        raise StratoptError("joint_trajectory: a joint name is given twice in joint_names")
    tables = {  # + 0.0: a -0.0 is written as 0.0
        field: np.column_stack(
            [getattr(available[where[n][0]], field)[:, where[n][1]] for n in chosen]
        )
        + 0.0
        for field in POINT_VALUES
    }
    for field, table in tables.items():
        bad = np.argwhere(~np.isfinite(table))
        if bad.size:
            k, j = (int(i) for i in bad[0])
            raise StratoptError(
                f"joint_trajectory: {field} of {chosen[j]!r} is not finite at t = {t[k]:.9g} s"
            )
    stamps = [_nanoseconds(v) for v in t]
    for k in range(1, len(stamps)):
        if stamps[k] < stamps[k - 1]:
            raise StratoptError(
                f"joint_trajectory: the times decrease at sample {k} "
                f"({t[k - 1]!r} s, then {t[k]!r} s)"
            )
    kept = [k for k in range(len(stamps)) if k + 1 == len(stamps) or stamps[k] < stamps[k + 1]]
    points = []
    for k in kept:
        sec, nanosec = divmod(stamps[k], NANOSECONDS_PER_SECOND)
        points.append(
            {
                "positions": tables["positions"][k].tolist(),
                "velocities": tables["velocities"][k].tolist(),
                "accelerations": tables["accelerations"][k].tolist(),
                "effort": [],
                "time_from_start": {"sec": int(sec), "nanosec": int(nanosec)},
            }
        )
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": str(frame_id)},
        "joint_names": chosen,
        "points": points,
    }


def export_joint_trajectory(
    traj: SampledTrajectory,
    system: Any = None,
    drawing: DrawingSpec | None = None,
    *,
    states: bool = True,
    legs: bool = True,
    frame_id: str = "",
) -> dict[str, Any]:
    """The export of a run in one call: the states and, when ``drawing`` has leg groups, the
    legs' coordinates beside them (:func:`leg_coordinates`, states first).

    Parameters
    ----------
    traj : SampledTrajectory
    system : StratifiedSystem or ProblemSpec, optional
        Needed for the legs (contact levels, parameter values).
    drawing : DrawingSpec, optional
        The problem's ``drawing:`` section; None or no leg group exports the states only.
    states, legs : bool
        Export the states, the legs' coordinates (when there is a drawing with legs).
    frame_id : str

    Raises
    ------
    StratoptError
        As :func:`joint_trajectory` and :func:`leg_coordinates`; nothing to export (no states and
        no legs); legs asked for with a drawing but no ``system``.
    """
    _checked_trajectory(traj)
    columns = None
    names: list[str] = [str(n) for n in traj.state_names] if states else []
    if legs and drawing is not None and getattr(drawing, "groups", ()):
        if system is None:
            raise StratoptError(
                "export_joint_trajectory: the legs need the system (Planner.system)"
            )
        columns = leg_coordinates(traj, system, drawing)
        names += columns.names
    if not names:
        raise StratoptError(
            "export_joint_trajectory: nothing to export (no states, and no drawing with legs)"
        )
    return joint_trajectory(traj, names, columns, frame_id=frame_id)


# -- files ----------------------------------------------------------------------------------------


def check_joint_trajectory(data: Any) -> None:
    """Check the exported shape, and what its JSON Schema cannot say.

    The fields and types of :func:`joint_trajectory_schema` (header, unique joint names, points
    with ``positions``, ``velocities``, ``accelerations`` of one finite number per joint, an empty
    ``effort``, ``time_from_start`` with ``nanosec`` in ``0 .. 999999999``), and times that
    strictly increase.

    Raises
    ------
    StratoptError
        Naming the first field that is wrong.
    """

    def fail(where: str, why: str) -> StratoptError:
        return StratoptError(f"joint trajectory: {where}: {why}")

    def duration(value: Any, where: str) -> int:
        if not isinstance(value, Mapping) or set(value) != {"sec", "nanosec"}:
            raise fail(where, "must be {sec, nanosec}")
        sec, nanosec = value["sec"], value["nanosec"]
        if any(isinstance(v, bool) or not isinstance(v, int) for v in (sec, nanosec)):
            raise fail(where, "sec and nanosec must be integers")
        if not 0 <= nanosec < NANOSECONDS_PER_SECOND:
            raise fail(where, f"nanosec must be in 0..{NANOSECONDS_PER_SECOND - 1}")
        if abs(sec) > INT32_MAX:
            raise fail(where, f"sec must fit an int32 (|sec| <= {INT32_MAX})")
        return sec * NANOSECONDS_PER_SECOND + nanosec

    if not isinstance(data, Mapping) or set(data) != {"header", "joint_names", "points"}:
        raise fail("top level", "must have exactly header, joint_names and points")
    header = data["header"]
    if not isinstance(header, Mapping) or set(header) != set(HEADER_FIELDS):
        raise fail("header", "must have exactly stamp and frame_id")
    duration(header["stamp"], "header.stamp")
    if not isinstance(header["frame_id"], str):
        raise fail("header.frame_id", "must be a string")
    names = data["joint_names"]
    if (
        not isinstance(names, list)
        or not names
        or not all(isinstance(n, str) and n for n in names)
        or len(set(names)) != len(names)
    ):
        raise fail("joint_names", "must be a non-empty list of distinct non-empty strings")
    points = data["points"]
    if not isinstance(points, list) or not points:
        raise fail("points", "must be a non-empty list")
    previous = None
    for k, point in enumerate(points):
        where = f"points[{k}]"
        if not isinstance(point, Mapping) or set(point) != set(POINT_FIELDS):
            raise fail(where, f"must have exactly {', '.join(POINT_FIELDS)}")
        for field in POINT_VALUES:
            values = point[field]
            if (
                not isinstance(values, list)
                or len(values) != len(names)
                or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    for v in values
                )
            ):
                raise fail(f"{where}.{field}", f"must be {len(names)} finite numbers")
        if point["effort"] != []:
            raise fail(f"{where}.effort", "must be empty")
        stamp = duration(point["time_from_start"], f"{where}.time_from_start")
        if stamp < 0 or (previous is not None and stamp <= previous):
            raise fail(f"{where}.time_from_start", "the times must be >= 0 and strictly increase")
        previous = stamp


def joint_trajectory_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of :func:`joint_trajectory`'s output (:data:`SCHEMA_FILE`)."""
    text = resources.files(__package__).joinpath(SCHEMA_FILE).read_text(encoding="utf-8")
    return json.loads(text)


def save_joint_trajectory(path: str | Path, data: Mapping[str, Any]) -> Path:
    """Write an exported joint trajectory atomically, YAML or JSON by the suffix.

    ``.yaml`` / ``.yml``: the text of ``yaml.safe_dump(data, sort_keys=False,
    default_flow_style=None)`` (fields in the message's order, each list of values on one line;
    ``yaml.safe_load`` reads back the same floats), the points written line by line, which is
    faster; ``.json``: deterministic JSON (:func:`stratopt.io.dumps_json`). ``data`` is checked
    first (:func:`check_joint_trajectory`).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    StratoptError
        Another suffix, or ``data`` not of the exported shape.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in YAML_SUFFIXES + JSON_SUFFIXES:
        raise StratoptError(
            f"save_joint_trajectory: {path.name}: the suffix must be one of "
            f"{', '.join(YAML_SUFFIXES + JSON_SUFFIXES)}"
        )
    write_text_atomic(
        path, joint_trajectory_text(data, "yaml" if suffix in YAML_SUFFIXES else "json")
    )
    return path


def joint_trajectory_text(data: Mapping[str, Any], fmt: str) -> str:
    """The text :func:`save_joint_trajectory` writes, ``fmt`` ``"yaml"`` or ``"json"``, after
    :func:`check_joint_trajectory`."""
    if fmt not in ("yaml", "json"):
        raise StratoptError(f"joint trajectory format {fmt!r}: expected 'yaml' or 'json'")
    check_joint_trajectory(data)
    return _yaml_text(data) if fmt == "yaml" else dumps_json(_plain(data))


def _plain(data: Any) -> Any:
    """``data`` with every mapping a ``dict`` and every sequence a ``list`` (for the writers)."""
    if isinstance(data, Mapping):
        return {str(k): _plain(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [_plain(v) for v in data]
    return data


def _yaml_number(value: float) -> str:
    """A finite number as PyYAML's safe representer writes it: the shortest round-trip text of a
    float, with ``.0`` before an exponent that has no point (``1e-05`` -> ``1.0e-05``), which
    YAML 1.1 needs to read a float and not a string; an integer as itself."""
    if isinstance(value, int):
        return str(value)
    text = repr(float(value)).lower()
    return text.replace("e", ".0e", 1) if "." not in text and "e" in text else text


def _yaml_text(data: Mapping[str, Any]) -> str:
    """The YAML of a checked document: the header and the joint names by ``yaml.safe_dump``, the
    points written line by line in the same flow style (``yaml.safe_dump`` of the whole document
    takes seconds per thousand points; ``yaml.safe_load`` reads both the same)."""
    head = yaml.safe_dump(
        {"header": _plain(data["header"]), "joint_names": list(data["joint_names"])},
        sort_keys=False,
        default_flow_style=None,
        allow_unicode=True,
        width=YAML_WIDTH,
    )
    lines = [head, "points:\n"]
    for point in data["points"]:
        values = [
            f"{field}: [{', '.join(_yaml_number(v) for v in point[field])}]"
            for field in POINT_VALUES
        ]
        stamp = point["time_from_start"]
        lines.append(
            f"- {values[0]}\n  {values[1]}\n  {values[2]}\n  effort: []\n"
            f"  time_from_start: {{sec: {int(stamp['sec'])}, nanosec: {int(stamp['nanosec'])}}}\n"
        )
    return "".join(lines)
