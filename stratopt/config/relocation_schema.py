"""Pydantic schemas of finger-relocation problem files and runs (structure and types only).

As for ordinary files (:mod:`stratopt.config.schema`), every error becomes a
:class:`~stratopt.config.ConfigError` naming the file, the line and the field; the checks that
need the model are made by :mod:`stratopt.config.relocation`; the YAML reference page is
generated from these models: :class:`SurfacesProblemModel` (model A), :class:`RegraspProblemModel`
(model B), :class:`RelocationRunModel` and :class:`RegraspRunModel`, whose ``options:`` are the
one options model (:func:`options_model`).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, Field, StrictStr, create_model
from pydantic_core import PydanticCustomError

from stratopt import budget
from stratopt.config.kind import DEFAULT_MANIPULATION_KIND
from stratopt.config.reference import numpy_attributes
from stratopt.config.schema import (
    ConstFloat,
    Identifier,
    NonNegativeFloat,
    PositiveFloat,
    RefineOptions,
    RunName,
    ScalarValue,
    StrictModel,
    TimingOptions,
    within,
)
from stratopt.manipulation.contract import RelocationOptions
from stratopt.manipulation.model import LIMIT_KINDS
from stratopt.manipulation.regrasp import CARRIER_INPUTS, FINGER_COUNTS, REGRASP_KIND, RegraspLoad
from stratopt.manipulation.tasks import REGRASP_OPTIONS, STRING_OPTIONS, SURFACE_OPTIONS

NonNegativeInt = Annotated[int, Field(strict=True, ge=0)]
OPTION_LIMITS: dict[str, budget.Limit] = {
    "palm_order": budget.MAX_PALM_ORDER,
    "corner_probes": budget.MAX_CORNER_PROBES,
    "scan_points": budget.MAX_SCAN_POINTS,
    "max_loops": budget.MAX_RELOCATION_LOOPS,
    "tolerance": budget.MIN_TOLERANCE,
}
"""The budget's limit of each relocation option that scales the planner's work."""
PalmRole = Literal["travel", "height"]
"""Roles of a palm variable: moving along the terrain, or up and down."""


def _label(value: Any) -> Any:
    """Finger, surface and face names: strings, or integers written without quotes."""
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise PydanticCustomError("label", "expected a name, got '{value}'", {"value": value})
    return str(value)


Label = Annotated[str, BeforeValidator(_label)]
"""A finger, surface or face name (``"1"`` or ``1``)."""


# -- world and sensor (both models) -------------------------------------------------------------
class SensingModel(StrictModel):
    """The simulated touch sensor."""

    noise: NonNegativeFloat = 0.0
    """Standard deviation of each coordinate of a sensed contact point (model units; 0: exact)."""
    seed: NonNegativeInt = 0
    """Seed of the noise generator (a run is reproducible)."""


class ObjectOffsetModel(StrictModel):
    """Displacement of the true object from the pose the run's start gives it (model B)."""

    x_o: ConstFloat = 0.0
    """Along the palm's x axis."""
    y_o: ConstFloat = 0.0
    """Along the palm's y axis."""
    th_o: ConstFloat = 0.0
    """Rotation (rad)."""


class WorldModel(StrictModel):
    """The true geometry when it differs from the problem's (the planner's prior): the same keys
    as the problem, each replacing the prior's; only the touch sensor and the plan's checks read
    it."""

    parameters: Annotated[
        dict[Identifier, ScalarValue], within(budget.MAX_PARAMETERS, "parameters")
    ] = Field(default_factory=dict)
    """Parameter values of the world (the others are the prior's)."""
    manipulation: dict[StrictStr, Any] = Field(default_factory=dict)
    """Geometry keys of the `manipulation:` section replaced in the world: `terrain`, `surfaces`, `obstacles` (model A) or `vertices` (model B)."""
    object_offset: ObjectOffsetModel | None = None
    """Model B: the true object's displacement from its pose in the run's start."""


# -- model A: multi-surface problems ------------------------------------------------------------
class TipModel(StrictModel):
    """World position of a finger tip as expressions of the states and parameters."""

    X: ScalarValue
    """Horizontal coordinate of the tip."""
    Z: ScalarValue
    """Height of the tip."""


class FingerModel(StrictModel):
    """A finger: its tip and the inputs that move it on the palm."""

    tip: TipModel
    """The tip `{X: expr, Z: expr}` (world frame)."""
    inputs: list[Identifier] = Field(min_length=1)
    """The inputs that move the finger relative to the palm (two: the no-slip solve needs them)."""


class SurfaceModel(StrictModel):
    """A surface a finger can stand on."""

    level: ScalarValue
    """Expression in the tip coordinates `X`, `Z`: 0 on the surface, > 0 above it."""
    domain: list[ScalarValue] = Field(default_factory=list)
    """Expressions `d_k(X, Z) >= 0` where the surface exists (empty: everywhere)."""
    label: StrictStr | None = None
    """Name shown in reports (default: the surface's key)."""


class ObstacleModel(StrictModel):
    """A convex piece of material (the terrain's own)."""

    inside: list[ScalarValue] = Field(min_length=1)
    """Linear expressions `o_k(X, Z) >= 0` that all hold inside the obstacle."""
    label: StrictStr | None = None
    """Name shown in reports (default: the obstacle's key)."""


class LimitModel(StrictModel):
    """A limit `expr(x) >= 0` that must hold along the plan."""

    expr: ScalarValue
    """Expression of the states and parameters, >= 0 where allowed."""
    kind: Literal[LIMIT_KINDS] = "other"  # type: ignore[valid-type]
    """What the limit is (reach, length, collision or other): step 1 keeps margins by kind."""


class TerrainModel(StrictModel):
    """A piecewise-linear terrain profile (side view): each segment with increasing ``X`` a surface
    (``1, 2, ...``), a vertical one a riser, the material below every surface an obstacle
    (:func:`stratopt.manipulation.model.terrain_from_profile`)."""

    profile: Annotated[
        list[tuple[ScalarValue, ScalarValue]],
        within(budget.MAX_TERRAIN_VERTICES, "vertices"),
    ] = Field(min_length=2)
    """The vertices `[X, Z]` (numbers or expressions of the parameters), X non-decreasing."""
    labels: list[StrictStr] = Field(default_factory=list)
    """Names shown in reports, one per surface (default: `surface 1`, ...)."""


class SurfacesSection(StrictModel):
    """The `manipulation:` section of a multi-surface problem (model A)."""

    kind: Literal["surfaces"] = DEFAULT_MANIPULATION_KIND
    """The model: multi-surface (model A, these keys) or `regrasp` (model B, below)."""
    palm: list[Identifier] = Field(default_factory=list)
    """Palm variables (the foliation P_0)."""
    manipulation_variables: list[Identifier] = Field(default_factory=list)
    """Manipulation variables (the foliation S_0); with `palm` they make up the states."""
    palm_roles: dict[PalmRole, Identifier] = Field(default_factory=dict)
    """The palm variable that moves along the terrain (`travel`) and the one that moves up and down (`height`)."""
    min_contacts: NonNegativeInt = 1
    """Strata with fewer fingers in contact are not generated (a body with no finger down falls)."""
    fingers: dict[Label, FingerModel] = Field(min_length=1)
    """Fingers by name."""
    surfaces: dict[Label, SurfaceModel] = Field(default_factory=dict)
    """Surfaces by name (or a `terrain:` profile; one of the two)."""
    terrain: TerrainModel | None = None
    """A piecewise-linear profile from which the surfaces and obstacles are derived (in place of `surfaces:`; explicit `obstacles:` are added to the derived ones)."""
    obstacles: dict[Label, ObstacleModel] = Field(default_factory=dict)
    """Obstacles by name."""
    limits: dict[Identifier, LimitModel] = Field(default_factory=dict)
    """Limits by name."""


class SurfacesProblemModel(StrictModel):
    """A multi-surface finger-relocation problem (model A; the names `X` and `Z` are reserved for
    the tip coordinates)."""

    name: RunName | None = None
    """Name of the problem (default: the file name)."""
    description: StrictStr = ""
    """One-line description shown in reports."""
    parameters: Annotated[
        dict[Identifier, ScalarValue], within(budget.MAX_PARAMETERS, "parameters")
    ] = Field(default_factory=dict)
    """Named constants (numbers or expressions of earlier parameters)."""
    states: Annotated[list[Identifier], within(budget.MAX_STATES, "states")] = Field(min_length=1)
    """State names, in the order of every state vector."""
    inputs: Annotated[list[Identifier], within(budget.MAX_INPUTS, "inputs")] = Field(min_length=1)
    """Input names, in the order of every input vector."""
    dynamics: dict[Identifier, ScalarValue]
    """The free kinematics (every finger in the air): the rate of each state, linear in the inputs."""
    limits: dict[str, Any] = Field(default_factory=dict)
    """Actuator limits for timing (see limits: above)."""
    manipulation: SurfacesSection
    """Fingers, surfaces, obstacles and limits (see below)."""
    world: WorldModel | None = None
    """The true terrain when it differs from the declared one (default: the declared one)."""
    sensing: SensingModel = Field(default_factory=SensingModel)
    """The touch sensor's noise."""


# -- model B: regrasp problems ------------------------------------------------------------------
_LOAD = RegraspLoad()


class LoadModel(StrictModel):
    """The quasi-static contact-force model of a regrasp problem."""

    weight: NonNegativeFloat = _LOAD.weight
    """The object's weight, carried by the palm."""
    palm_friction: NonNegativeFloat = _LOAD.palm_friction
    """Friction coefficient between the object and the palm."""
    min_normal_force: NonNegativeFloat = _LOAD.min_normal_force
    """Grip preload of a finger in a held grasp."""
    external_wrench: tuple[ConstFloat, ConstFloat, ConstFloat] = _LOAD.external_wrench
    """A constant wrench `[f_x, f_y, tau]` in the object frame."""


class RegraspSection(StrictModel):
    """The `manipulation:` section of a regrasp problem (model B)."""

    kind: Literal["regrasp"]
    """Selects model B: a convex polygon regrasped across its edges by two or three fingers, palm on a carrier."""
    fingers: Literal[FINGER_COUNTS] = 2  # type: ignore[valid-type]
    """Number of fingers, 2 or 3, named `"1"` ... `"n"` (states `x_i, y_i, h_i`, inputs `u_ix, u_iy, u_ih`). With three, two fingers in force closure may hold the object while the third relocates."""
    carrier_inputs: list[Literal[CARRIER_INPUTS]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: list(CARRIER_INPUTS), min_length=1
    )
    """Inputs of the unicycle carrier, `[v]` or `[v, w]` (without `w` the rank condition fails)."""
    load: LoadModel = Field(default_factory=LoadModel)
    """The contact-force model."""
    vertices: list[tuple[ConstFloat, ConstFloat]] | None = Field(default=None, min_length=3)
    """The object: a strictly convex polygon, vertices `[x, y]` counter-clockwise in the object frame around its origin (3 to 9); face k runs from vertex k to vertex k + 1. Without it the object is the rectangle of half sides `A`, `B` (parameters)."""


class RegraspProblemModel(StrictModel):
    """A regrasp problem (model B): states, inputs and strata are generated; the parameters
    `mu, clearance, corner_margin, finger_gap, reach` are required, and `A, B` unless
    `manipulation.vertices` gives the object."""

    name: RunName | None = None
    """Name of the problem (default: the file name)."""
    description: StrictStr = ""
    """One-line description shown in reports."""
    parameters: Annotated[
        dict[Identifier, ScalarValue], within(budget.MAX_PARAMETERS, "parameters")
    ] = Field(default_factory=dict)
    """Half sides, friction coefficient, clearance over the object, corner margin, finger gap, reach."""
    limits: dict[str, Any] = Field(default_factory=dict)
    """Actuator limits for timing (see limits: above)."""
    manipulation: RegraspSection
    """The model's section (see below)."""
    world: WorldModel | None = None
    """The true object when it differs from the declared one (default: the declared one)."""
    sensing: SensingModel = Field(default_factory=SensingModel)
    """The touch sensor's noise."""


# -- runs ---------------------------------------------------------------------------------------
def options_model() -> type[BaseModel]:
    """The one strict pydantic model of a run's ``options:`` (the options of
    :class:`~stratopt.manipulation.contract.RelocationOptions`, descriptions from its numpy
    ``Attributes``): every option of any model's table of defaults (``SURFACE_OPTIONS``,
    ``REGRASP_OPTIONS``, named in the description), typed by its default: a float a
    non-negative number or constant expression (``speed`` positive), an int a non-negative
    integer, a str one of :data:`~stratopt.manipulation.tasks.STRING_OPTIONS`. Every
    field defaults to null, the model's own default; the loader refuses an option the run's
    model does not use."""
    attributes = numpy_attributes(RelocationOptions.__doc__)
    tables = {"model A": SURFACE_OPTIONS, "model B": REGRASP_OPTIONS}
    undocumented = {n for t in tables.values() for n in t} - set(attributes)
    if undocumented:
        raise TypeError(f"options without a description in RelocationOptions: {undocumented}")
    fields: dict[str, Any] = {}
    for name in attributes:
        default = next(t[name] for t in tables.values() if name in t)
        kind: Any
        if name in STRING_OPTIONS:
            kind = Literal[STRING_OPTIONS[name]]  # type: ignore[valid-type]
        elif name == "speed":
            kind = PositiveFloat
        elif isinstance(default, int):
            kind = NonNegativeInt
        else:
            kind = NonNegativeFloat
        if name in OPTION_LIMITS:
            kind = Annotated[kind, within(OPTION_LIMITS[name])]
        defaults = ", ".join(
            f"{m} `{t[name]}`" if name in t else f"not used by {m}" for m, t in tables.items()
        )
        text = f"{attributes[name]} Default: {defaults}."
        fields[name] = (kind | None, Field(default=None, description=text))
    model = create_model("RelocationOptions", __base__=StrictModel, **fields)
    model.__doc__ = "Planner options of a relocation run (either model)."
    return model


RelocationOptionsModel = options_model()
"""`options:` of a relocation run (either model; :func:`options_model`)."""


class RelocationRunModel(StrictModel):
    """A relocation run (a config whose problem is a model A manipulation problem)."""

    name: RunName | None = None
    """Name of the run (output directory `results/<name>`; default: the file name)."""
    problem: StrictStr
    """The manipulation problem file, relative to this file."""
    start: dict[Identifier, ScalarValue]
    """The start state (every state)."""
    goal: dict[Label, Label]
    """The final bottom stratum: the surface of each finger."""
    relocation_order: list[Label] | None = None
    """Order in which the fingers are relocated (default: the fingers of `goal`)."""
    direction: Literal[1, -1] = 1
    """Direction of travel along X."""
    options: RelocationOptionsModel = Field(default_factory=RelocationOptionsModel)  # type: ignore[valid-type]
    """Planner options (see options: below)."""
    refine: RefineOptions = Field(default_factory=RefineOptions)
    """CasADi refinement of the relocation plan on its stratum sequence: the keys of refine: (`initial` and `seed` are not used, `lift_clearance` must stay unset)."""
    timing: TimingOptions = Field(default_factory=TimingOptions)
    """Timing of the relocation plan under the problem's limits: the keys of timing: (`per_waypoint` is not available: relocation phases carry no times)."""


class ObjectTwistModel(StrictModel):
    """A constant in-hand twist of the held object."""

    v_x: ConstFloat
    """Object velocity along the palm's x axis."""
    v_y: ConstFloat
    """Object velocity along the palm's y axis."""
    omega: ConstFloat
    """Object angular velocity."""
    duration: NonNegativeFloat
    """How long the twist acts."""


class BeliefModel(StrictModel):
    """The believed object (the planner's prior): half sides of a rectangle, or vertices."""

    A: PositiveFloat | None = None
    """Believed half side along the object's x axis (a rectangular object)."""
    B: PositiveFloat | None = None
    """Believed half side along y (a rectangular object)."""
    vertices: list[tuple[ConstFloat, ConstFloat]] | None = Field(default=None, min_length=3)
    """Believed vertices, counter-clockwise, as many as the object's (any object)."""


class RegraspRunModel(StrictModel):
    """A regrasp run (a config whose problem is a model B regrasp problem)."""

    name: RunName | None = None
    """Name of the run (output directory `results/<name>`; default: the file name)."""
    problem: StrictStr
    """The regrasp problem file, relative to this file."""
    start: dict[Identifier, ScalarValue]
    """The start state (palm, object pose, tips and heights)."""
    start_faces: dict[Label, Label]
    """The face (1..4) each finger touches at the start."""
    goal: dict[Label, Label]
    """The face each finger ends on."""
    relocation_order: list[Label] | None = None
    """Order in which the fingers are relocated (default: 1, 2)."""
    palm_goal: dict[Identifier, ScalarValue] | None = None
    """Palm pose `{x_p, y_p, th_p}` reached in step 1 with the object held."""
    final_palm_goal: dict[Identifier, ScalarValue] | None = None
    """Palm pose reached after the regrasp."""
    object_twist: ObjectTwistModel | None = None
    """An in-hand twist of the object after the first palm motion."""
    belief: BeliefModel | None = None
    """The believed object (default: the true one)."""
    options: RelocationOptionsModel = Field(default_factory=RelocationOptionsModel)  # type: ignore[valid-type]
    """Planner options (see options: below)."""
    refine: RefineOptions = Field(default_factory=RefineOptions)
    """As for relocation runs."""
    timing: TimingOptions = Field(default_factory=TimingOptions)
    """As for relocation runs."""


__all__ = [
    "REGRASP_KIND",
    "BeliefModel",
    "FingerModel",
    "LimitModel",
    "LoadModel",
    "ObjectOffsetModel",
    "ObjectTwistModel",
    "SensingModel",
    "WorldModel",
    "ObstacleModel",
    "RegraspProblemModel",
    "RegraspRunModel",
    "RegraspSection",
    "RelocationOptionsModel",
    "RelocationRunModel",
    "SurfaceModel",
    "SurfacesProblemModel",
    "SurfacesSection",
    "TipModel",
    "options_model",
]
