"""Pydantic schemas of problem files and run configs (structure and types only).

Semantic checks that need the problem (names in expressions, states in waypoints, linearity in
the inputs, ...) are done when the specs are built, in :mod:`stratopt.config.problem` and
:mod:`stratopt.config.run`, where the positions of the YAML entries are at hand.

Numeric option values may be written as constant expressions (``"pi/2"``, ``"l/2"``, or ``"1e-9"``,
which YAML 1.1 reads as a string); they are evaluated by :func:`stratopt.expr.parse_constant` with
the parameters passed in the validation context under ``"parameters"``.
"""

from __future__ import annotations

import keyword
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictStr,
    ValidationInfo,
    model_validator,
)
from pydantic_core import PydanticCustomError

from stratopt import budget
from stratopt.budget import Limit
from stratopt.expr import ALLOWED_FUNCTIONS, CONSTANTS, ExpressionError, parse_constant

__all__ = [
    "DEFAULT_LIFT_DURATION",
    "DEFAULT_LIFT_HEIGHT",
    "DEFAULT_MIN_SEGMENT_DURATION",
    "DEFAULT_MAX_INSERTIONS",
    "DEFAULT_MAX_ITERATIONS",
    "DEFAULT_MIN_DISTANCE_FRACTION",
    "DEFAULT_RULE_FACTOR",
    "DEFAULT_ORDER",
    "DEFAULT_TOLERANCE",
    "MAX_ORDER",
    "ConstraintsOptions",
    "ContactModel",
    "CostTermOptions",
    "GaitOptions",
    "OutputOptions",
    "PathConstraintOptions",
    "PlannerOptions",
    "ProblemModel",
    "RefineOptions",
    "RunModel",
    "SegmenterOptions",
    "StratumModel",
    "TimingOptions",
    "is_identifier",
    "within",
]

MIN_ORDER = 1
MAX_ORDER = 8
DEFAULT_ORDER = 3
DEFAULT_TOLERANCE = 1.0e-9
DEFAULT_MAX_ITERATIONS = 20
DEFAULT_MAX_INSERTIONS = 64
DEFAULT_MIN_DISTANCE_FRACTION = 8.0
"""Default floor of the step-length rule: ``min_distance = initial_distance / 8``."""
DEFAULT_RULE_FACTOR = 2.0
"""The paper's halving and doubling factor of the step-length rule."""
DEFAULT_LIFT_HEIGHT = 0.05
DEFAULT_LIFT_DURATION = 0.1
DEFAULT_MIN_SEGMENT_DURATION = 1e-9
"""Shortest motion segment (s) the gait runs (``gait.min_segment_duration``): below the planner's
default tolerance, so dropping one moves the end point by less than that at unit speed."""
MAX_LIFT_DURATION = 100.0
"""Longest lift (seconds): as long as the longest LS segment (planning.ls.MAX_SEGMENT_DURATION)."""
DEFAULT_INTERVALS_PER_SEGMENT = 2
DEFAULT_COARSE_START = 16
"""Pieces of the coarse pre-solve of a warm effort refinement (stratopt.refine.options)."""
MAX_TIMING_REPEATS = 20
"""Most runs of one start per goal in ``compare.timing_repeats`` (each run is a whole refinement)."""

_NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
_IDENTIFIER_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_ELEMENT_TOKEN = re.compile(r"\s*(\d+|\[|\]|,)")
RESERVED_NAMES = frozenset(ALLOWED_FUNCTIONS) | frozenset(CONSTANTS)


def is_identifier(name: object) -> bool:
    """True if ``name`` can be used for a state, input, parameter, contact or stratum."""
    return (
        isinstance(name, str)
        and _IDENTIFIER_PATTERN.fullmatch(name) is not None
        and not keyword.iskeyword(name)
    )


def _identifier(value: Any) -> Any:
    if not isinstance(value, str):
        raise PydanticCustomError("identifier", "expected a name, got '{value}'", {"value": value})
    if not is_identifier(value):
        raise PydanticCustomError(
            "identifier",
            "'{value}' is not a valid name (a letter, then letters, digits or _)",
            {"value": value},
        )
    return value


def _run_name(value: Any) -> Any:
    if not isinstance(value, str) or _NAME_PATTERN.fullmatch(value) is None:
        raise PydanticCustomError(
            "name", "expected a name of letters, digits, _ and -, got '{value}'", {"value": value}
        )
    return value


def _scalar(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise PydanticCustomError(
            "scalar",
            "expected a number or an expression string, got {kind}",
            {"kind": "a boolean" if isinstance(value, bool) else type(value).__name__},
        )
    return value


def _constant(value: Any, info: ValidationInfo) -> Any:
    value = _scalar(value)
    if isinstance(value, str):
        parameters = (info.context or {}).get("parameters") or {}
        try:
            return parse_constant(value, parameters=parameters)
        except ExpressionError as exc:
            raise PydanticCustomError(
                "constant",
                "invalid constant '{text}': {reason}",
                {"text": value, "reason": exc.reason},
            ) from None
    try:
        number = float(value)
    except OverflowError:
        raise PydanticCustomError(
            "finite", "number too large (beyond the float range, about 1.8e308)", {}
        ) from None
    if not math.isfinite(number):
        raise PydanticCustomError("finite", "expected a finite number", {})
    return number


def _element(value: Any) -> Any:
    """Normalise a Hall element name such as ``"[1, [1, 2]]"`` to ``"[1,[1,2]]"``."""
    if not isinstance(value, (str, int)) or isinstance(value, bool):
        raise PydanticCustomError("element", "expected a Hall element name like '[1,2]'", {})
    text = str(value).strip()
    tokens: list[str] = []
    position = 0
    while position < len(text):
        match = _ELEMENT_TOKEN.match(text, position)
        if match is None:
            raise PydanticCustomError(
                "element",
                "invalid Hall element '{value}'; expected e.g. '[1,[1,2]]'",
                {"value": value},
            )
        tokens.append(match.group(1))
        position = match.end()

    def parse(index: int) -> int:
        if index < len(tokens) and tokens[index].isdigit():
            if int(tokens[index]) < 1:
                raise ValueError
            return index + 1
        if index >= len(tokens) or tokens[index] != "[":
            raise ValueError
        index = parse(index + 1)
        if index >= len(tokens) or tokens[index] != ",":
            raise ValueError
        index = parse(index + 1)
        if index >= len(tokens) or tokens[index] != "]":
            raise ValueError
        return index + 1

    try:
        end = parse(0)
    except (ValueError, RecursionError):
        end = -1
    if end != len(tokens):
        raise PydanticCustomError(
            "element",
            "invalid Hall element '{value}'; expected e.g. '[1,[1,2]]' (inputs numbered from 1)",
            {"value": value},
        )
    return "".join(tokens)


class _Within:
    """The check of one :class:`~stratopt.budget.Limit` on a number or a collection's length
    (the callable of :func:`within`; ``limit`` is read by the YAML reference)."""

    def __init__(self, limit: Limit, what: str) -> None:
        self.limit = limit
        self.what = what

    def __call__(self, value: Any) -> Any:
        if value is None:
            return value
        counted = isinstance(value, (list, tuple, dict))
        if self.what and not counted:
            return value  # not a collection: the field's own type check reports it
        size = len(value) if counted else value
        try:
            exceeded = self.limit.exceeded(size)
        except budget.BudgetError as exc:
            raise PydanticCustomError("budget", "{text}", {"text": str(exc)}) from None
        if exceeded:  # a number is shown by the error's "(got ...)", a collection is counted
            text = self.limit.message(size, self.what) if counted else self.limit.message()
            raise PydanticCustomError("budget", "{text}", {"text": text})
        return value


def within(limit: Limit, what: str = "") -> AfterValidator | BeforeValidator:
    """The validator that refuses a value (or a collection of more items) beyond ``limit``.

    Parameters
    ----------
    limit : Limit
        A limit of :mod:`stratopt.budget`; its value in force is read at validation time, so
        ``STRATOPT_<NAME>`` applies.
    what : str
        What is counted, for a collection (``"states"``): the message reads "20 states is above
        the budget MAX_STATES = 16 (...)".

    Returns
    -------
    AfterValidator or BeforeValidator
        For an ``Annotated`` field type: a collection is counted before its items are validated
        (4096 strata would take seconds to validate only to be refused), a number after it.
    """
    if what:
        return BeforeValidator(_Within(limit, what))
    return AfterValidator(_Within(limit, what))


Identifier = Annotated[str, BeforeValidator(_identifier)]
RunName = Annotated[str, BeforeValidator(_run_name)]
#: A number or an expression string, kept as written (evaluated when the spec is built).
ScalarValue = Annotated[Any, BeforeValidator(_scalar)]
#: A float that may be written as a constant expression.
ConstFloat = Annotated[float, BeforeValidator(_constant)]
PositiveFloat = Annotated[float, BeforeValidator(_constant), Field(gt=0.0)]
MIN_RK4_STEP = 1e-9
"""Smallest ``refine.max_step`` (seconds): 1e-300 overflowed the substep count (exit 1)."""
NonNegativeFloat = Annotated[float, BeforeValidator(_constant), Field(ge=0.0)]
HallElement = Annotated[str, BeforeValidator(_element)]


TIMED_SAMPLES_PER_SEGMENT = 12
"""Default samples per plan segment of timed_trajectory.csv."""


class StrictModel(BaseModel):
    """Base of all schemas: frozen, unknown keys rejected with the list of allowed ones."""

    # field docstrings are read for the reference only (config.reference.attribute_docstrings)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @classmethod
    def _coerce(cls, data: Any) -> Any:
        """Hook to accept a shorthand form before validation."""
        return data

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        data = cls._coerce(data)
        if data is None:
            return {}
        if isinstance(data, dict):
            allowed = list(cls.model_fields)
            for key in data:
                if key not in cls.model_fields:
                    raise PydanticCustomError(
                        "unknown_key",
                        "unknown key '{key}'; allowed keys: {allowed}",
                        {"key": key, "allowed": ", ".join(allowed)},
                    )
        elif not isinstance(data, BaseModel):
            raise PydanticCustomError(
                "mapping",
                "expected a mapping with keys {allowed}, got {kind}",
                {"allowed": ", ".join(cls.model_fields), "kind": type(data).__name__},
            )
        return data


# -- problem files ------------------------------------------------------------------------------


class ContactModel(StrictModel):
    """A contact: its level function (the contact holds where it is 0), label and surface."""

    level: ScalarValue
    """Level function phi(x) of the states and parameters; the contact holds where it is 0 (a bare expression is shorthand for {level: ...})."""
    label: StrictStr | None = None
    """Human-readable name shown in reports and figures."""
    surface: StrictStr | None = None
    """Surface the contact is made with (informative)."""

    @classmethod
    def _coerce(cls, data: Any) -> Any:
        if isinstance(data, (str, int, float)) and not isinstance(data, bool):
            return {"level": data}
        return data


class StratumModel(StrictModel):
    """A stratum: the contacts that hold on it and its dynamics (state -> rate)."""

    contacts: list[Identifier] = Field(default_factory=list)
    """Names of the contacts that hold on this stratum (none: every contact broken)."""
    dynamics: dict[str, ScalarValue]
    """Rate of each state as an expression in states, inputs and parameters, linear in the inputs without drift; states left out have rate 0."""
    description: StrictStr | None = None
    """Human-readable description shown by check and in reports."""


class ProblemModel(StrictModel):
    """A problem file (``problems/*.yaml``)."""

    name: RunName
    """Name of the problem (letters, digits, _ and -)."""
    description: StrictStr | None = None
    """One-line description shown by check and in reports."""
    parameters: Annotated[
        dict[Identifier, ScalarValue], within(budget.MAX_PARAMETERS, "parameters")
    ] = Field(default_factory=dict)
    """Named constants (numbers or expressions of earlier parameters); a run config can override them."""
    states: Annotated[list[Identifier], within(budget.MAX_STATES, "states")] = Field(min_length=1)
    """State names, in the order of every state vector."""
    inputs: Annotated[list[Identifier], within(budget.MAX_INPUTS, "inputs")] = Field(min_length=1)
    """Input names (the physical controls), in the order of every input vector."""
    contacts: dict[Identifier, ContactModel] = Field(default_factory=dict)
    """Contacts by name, each with its level function (see contacts: below)."""
    strata: (
        Annotated[dict[Identifier, StratumModel], within(budget.MAX_STRATA, "strata")] | None
    ) = None
    """Stratified problem: strata by name with their contacts and dynamics (see strata: below); give either strata or dynamics."""
    dynamics: dict[str, ScalarValue] | None = None
    """Smooth problem: the rate of each state (one stratum S0, no contacts); give either dynamics or strata."""
    limits: dict[str, Any] = Field(default_factory=dict)
    """Actuator limits for timing (sections velocity, acceleration, state_velocity, state_acceleration; see limits: below)."""
    drawing: dict[str, Any] | None = None
    """How to draw the robot from above for animations (pose, body polygon, leg groups; validated by stratopt.config.drawing.DrawingModel)."""


# -- run configs --------------------------------------------------------------------------------


class PlannerOptions(StrictModel):
    """Options of the Lafferriere-Sussmann planner.

    Attributes
    ----------
    order : int
        Nilpotency order k of the truncation, 1..8.
    tolerance : float
        Stop when the end-point error is below it.
    max_iterations : int
        Passes of the planner from the reached point.
    elements : tuple of str or None
        Hall elements (``"[1,2]"``, inputs numbered from 1) forced into the extended system.
    reduce_kernel : bool
        Synthesise words modulo brackets whose real fields vanish identically (fewer segments,
        same exactness).
    """

    order: Annotated[int, Field(strict=True, ge=MIN_ORDER, le=MAX_ORDER)] = DEFAULT_ORDER
    """Nilpotency order k of the truncation (the largest bracket degree LS uses)."""
    tolerance: Annotated[PositiveFloat, within(budget.MIN_TOLERANCE)] = DEFAULT_TOLERANCE
    """LS stops when the end-point error (Euclidean) is below it."""
    max_iterations: Annotated[int, Field(strict=True, ge=1), within(budget.MAX_ITERATIONS)] = (
        DEFAULT_MAX_ITERATIONS
    )
    """Passes of LS from the reached point (1: one pass, as in the paper)."""
    elements: tuple[HallElement, ...] | None = None
    """Hall elements (e.g. '[1,2]', generators numbered from 1) forced into the extended system; by default brackets are added in basis order until the fields span."""
    reduce_kernel: StrictBool = True
    """Synthesise words modulo brackets whose real fields vanish identically (fewer segments, same exactness)."""


class SegmenterOptions(StrictModel):
    """Options of the multi-point segmenter (critical distance, step-length rule).

    The step-length rule (:class:`stratopt.planning.segmenter.StepRule` states it in full), before
    each described point ``q_i`` with ``d_i = |q_i - p_i|``: if ``d_i > D_{i-1}`` then
    ``D_i = max(D_{i-1} / shrink_factor, min_distance)`` and points are inserted so that consecutive
    points are at most ``D_i`` apart; if ``d_i < D_{i-1} / grow_factor`` then
    ``D_i = min(grow_factor D_{i-1}, max_distance)``; otherwise ``D_i = D_{i-1}``. The paper's rule is
    factors 2 with no floor and no ceiling: without the floor D shrinks to 0 on paths whose points
    are farther apart than D_1, and without the ceiling a run of close points doubles D without
    bound. The rule has no error threshold. ``bisection`` splits a sub-segment whose LS iteration
    fails and retries it (stratopt's addition; off reproduces the paper).
    """

    step_rule: StrictBool = False
    """The paper's step-length rule: halve D and insert points where |q_i - p_i| > D, double D where it is below D/2."""
    initial_distance: PositiveFloat | None = None
    """D_1 of the step-length rule (the rule acts only when it is given), in the problem's state units."""
    min_distance: PositiveFloat | None = None
    """Floor D_min of D (default initial_distance / 8)."""
    max_distance: PositiveFloat | None = None
    """Ceiling D_max of D when it doubles back (default initial_distance: the paper 'restores' D)."""
    shrink_factor: Annotated[float, BeforeValidator(_constant), Field(gt=1.0)] = DEFAULT_RULE_FACTOR
    """Factor by which D is divided where |q_i - p_i| > D (the paper's halving: 2)."""
    grow_factor: Annotated[float, BeforeValidator(_constant), Field(gt=1.0)] = DEFAULT_RULE_FACTOR
    """Factor by which D is multiplied where |q_i - p_i| < D / grow_factor (the paper's doubling: 2)."""
    distance_correction: StrictBool = True
    """Plan every sub-segment from the point actually reached, not from the previous described point (off: errors accumulate, the paper's Fig. 4)."""
    bisection: StrictBool = True
    """Split a sub-segment whose LS iteration fails at its midpoint and retry (stratopt's addition; off reproduces the paper)."""
    max_insertions: Annotated[int, Field(strict=True, ge=0), within(budget.MAX_INSERTIONS)] = (
        DEFAULT_MAX_INSERTIONS
    )
    """Largest number of points bisection may insert on the whole path."""

    @model_validator(mode="after")
    def _floor_below_ceiling(self) -> SegmenterOptions:
        d1 = self.initial_distance
        floor = (
            self.min_distance
            if self.min_distance is not None
            else (None if d1 is None else d1 / DEFAULT_MIN_DISTANCE_FRACTION)
        )
        ceiling = self.max_distance if self.max_distance is not None else d1
        if floor is not None and ceiling is not None and floor > ceiling:
            raise ValueError(
                f"the floor of D ({floor:g}, min_distance) is above its ceiling ({ceiling:g}, "
                f"max_distance or initial_distance)"
            )
        return self


class GaitOptions(StrictModel):
    """Options of gait synthesis: height and duration of the moving-off (lift) flows."""

    lift_height: PositiveFloat = DEFAULT_LIFT_HEIGHT
    """Height to which a moving-off flow lifts a contact before the flows of a higher stratum."""
    lift_duration: Annotated[PositiveFloat, Field(le=MAX_LIFT_DURATION)] = DEFAULT_LIFT_DURATION
    """Duration of one lift (and of the matching lowering)."""
    avoid_strata: tuple[str, ...] = ()
    """Strata the gait never uses (e.g. S0 for a hexapod that keeps one tripod down); the bottom stratum cannot be avoided."""
    min_segment_duration: NonNegativeFloat = DEFAULT_MIN_SEGMENT_DURATION
    """Shortest motion segment (s, in the computed timing) the gait runs: shorter letters of an LS word are dropped and neighbouring letters of one generator merged before the strata are assigned, so no contact is lifted for a motion that does not happen (0 runs every letter)."""


class RefineOptions(StrictModel):
    """Options of the CasADi refinement (fixed stratum sequence, exact end points).

    Off by default: LS iterated to its tolerance already meets the points; refinement is what
    makes one-pass (paper-style) plans exact. The fields mirror
    :class:`stratopt.refine.RefinementOptions`, which documents the NLP.
    """

    enabled: StrictBool = False
    """Refine the LS plan with CasADi/IPOPT on the same stratum sequence. A refine: section that sets any key enables refinement unless it says enabled: false."""
    objective: Literal["closeness", "effort", "time", "smooth"] = "closeness"
    """What refinement minimises: closeness (smallest correction of the LS plan; effort_weight, warm_weight), effort (integral of |u|^2 at the LS plan's times), time (time-optimal duration under the problem's limits: use timing.mode time_optimal to run it), smooth (effort plus smooth_weight times the input changes)."""
    regularisation: NonNegativeFloat = 1e-8
    """Weight of the squared distance to the LS plan in the effort, time and smooth objectives (only picks one of equal optima)."""
    smooth_weight: NonNegativeFloat = 1.0
    """Objective smooth: weight of sum |U_{i+1} - U_i|^2 against the effort."""
    hold_time: StrictBool | None = None
    """With durations: free, keep the time of every described point (default: true for effort and smooth, false for time and closeness)."""
    coarse_mesh: Annotated[int, Field(strict=True, ge=1), within(budget.MAX_COARSE_MESH)] | None = (
        None
    )
    """Compaction of long plans: re-cut the LS plan into about this many pieces (every stratum switch and waypoint kept, average inputs, the LS states at the cuts as the start of the node states) and refine that instead."""
    coarse_start: (
        Annotated[int, Field(strict=True, ge=1), within(budget.MAX_COARSE_MESH)] | None
    ) = DEFAULT_COARSE_START
    """Objective effort from the warm start: first solve the refinement on the LS plan re-cut into about this many pieces (each running the plan's average input, a low-pass of the LS plan), then the full NLP from that solution; only when the plan has at least 4 segments per piece; a shorter plan of a system without contacts or path constraints starts from the LS plan averaged over a quarter as many pieces as it has segments (null: neither). The LS plan's own bracket motions lead IPOPT into worse local optima of the effort."""
    compact: StrictBool | None = None
    """Drop zero-length intervals and merge consecutive intervals of one stratum with one input direction after refinement (default: true except for closeness)."""
    intervals_per_segment: Annotated[
        int, Field(strict=True, ge=1), within(budget.MAX_INTERVALS_PER_SEGMENT)
    ] = DEFAULT_INTERVALS_PER_SEGMENT
    """Intervals of constant inputs each plan segment is split into."""
    max_step: Annotated[PositiveFloat, Field(ge=MIN_RK4_STEP)] = 1e-2
    """Largest RK4 step of the multiple-shooting integrator (at least 1e-9 s: the substeps are capped by max_substeps anyway, so a smaller step only hides that cap)."""
    durations: Literal["fixed", "free"] = "fixed"
    """fixed: the LS durations; free: durations are decision variables within duration_bounds."""
    duration_bounds: tuple[NonNegativeFloat, PositiveFloat] = (0.5, 2.0)
    """[lo, hi]: free durations stay within lo*T_k and hi*T_k of the LS durations T_k."""
    endpoints: Literal["described", "final"] = "described"
    """described: meet every described point exactly; final: only the last one."""
    lift_clearance: NonNegativeFloat | None = None
    """If given, every lifted contact clears at least this level at the middle of its air phase."""
    input_bound: PositiveFloat | None = None
    """If given, |u_j| <= input_bound for every acting input."""
    effort_weight: NonNegativeFloat = 1e-6
    """Weight of the control effort sum |u|^2 dt in the objective (a tie-breaker)."""
    warm_weight: NonNegativeFloat = 1.0
    """Weight of the distance to the LS plan ||z - z_warm||^2 in the objective."""
    residual_tolerance: PositiveFloat = 1e-9
    """Largest end-point error of the independent re-simulation for a successful refinement."""
    max_iterations: Annotated[int, Field(strict=True, ge=1), within(budget.MAX_NLP_ITERATIONS)] = (
        500
    )
    """IPOPT iteration limit."""
    initial: Literal["warm", "zeros", "linear", "noise"] = "warm"
    """Initial guess: warm (the LS plan), or a cold start: zeros, linear (states interpolated), noise (seeded)."""
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    """Seed of the noise initial guess."""
    cost: list[CostTermOptions] = Field(default_factory=list)
    """Extra cost terms added to the objective: [{expr: 'phi**2', weight: 0.1}], each weight times the integral of expr over the motion (at the nodes by the trapezoid rule)."""
    mumps_pivot_order: Annotated[int, Field(strict=True, ge=0, le=7)] | None = None
    """IPOPT's mumps_pivot_order (0 AMD, 2 AMF, 3 SCOTCH, 4 PORD, 5 METIS, 6 QAMD, 7 automatic); by default chosen by the NLP's size (stratopt.refine.options.MUMPS_AMD_MIN_VARIABLES)."""

    @classmethod
    def _coerce(cls, data: Any) -> Any:
        """A section that sets anything enables refinement unless it says ``enabled: false``."""
        if isinstance(data, dict) and data and "enabled" not in data:
            return {**data, "enabled": True}
        return data


def _bound(value: Any, info: ValidationInfo) -> Any:
    """A bound ``b`` (shorthand for ``[-b, b]``, b > 0) or ``[lo, hi]`` with ``lo < hi``, either
    side ``null`` for none; numbers may be constant expressions. Returns ``(lo, hi)`` with None
    for a missing side."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise PydanticCustomError(
                "bound",
                "expected [lo, hi] (two values, null for no bound), got {count} values",
                {"count": len(value)},
            )
        lo, hi = (None if v is None else _constant(v, info) for v in value)
        if lo is None and hi is None:
            raise PydanticCustomError("bound", "[null, null] bounds nothing", {})
        if lo is not None and hi is not None and not lo < hi:
            raise PydanticCustomError(
                "bound", "expected lo < hi, got [{lo}, {hi}]", {"lo": f"{lo:g}", "hi": f"{hi:g}"}
            )
        return (lo, hi)
    b = _constant(value, info)
    if not b > 0:
        raise PydanticCustomError(
            "bound", "a single bound b means [-b, b] and must be > 0, got {b}", {"b": f"{b:g}"}
        )
    return (-b, b)


BoundPair = Annotated[tuple[float | None, float | None], BeforeValidator(_bound)]


def _pieces(value: Any) -> Any:
    """An expression, or a non-empty list of them (the constraint is their maximum)."""
    if isinstance(value, list):
        if not value:
            raise PydanticCustomError("pieces", "expected an expression or a non-empty list", {})
        return [_scalar(v) for v in value]
    return _scalar(value)


class PathConstraintOptions(StrictModel):
    """A path constraint ``g(x) >= 0`` over the states and parameters (an obstacle, a limit)."""

    name: StrictStr | None = None
    """Name shown in messages and reports (default path[i])."""
    expr: Annotated[Any, BeforeValidator(_pieces)]
    """g(x): an expression of the states and parameters that must stay >= 0 along the whole motion, e.g. '(x-1)**2 + (y-0.5)**2 - 0.3**2' (outside a circle); a list of expressions means their maximum >= 0 (outside a convex polygon: one piece per side)."""
    margin: NonNegativeFloat = 0.0
    """The refinement imposes g >= margin at its nodes (a safety distance in the units of g); the dense check tests g >= 0."""


class ConstraintsOptions(StrictModel):
    """The user's constraints on the motion: enforced by the refinement at every shooting node
    and checked densely on the independent re-simulation (50 samples per segment; a violation
    makes ``solve`` exit with code 5)."""

    state_bounds: dict[Identifier, BoundPair] = Field(default_factory=dict)
    """Per state, [lo, hi] (null for no bound on one side) or b for [-b, b], e.g. {phi: [-1.2, 1.2]}."""
    input_bounds: dict[Identifier, BoundPair] = Field(default_factory=dict)
    """Per input, [lo, hi] or b for [-b, b] on the plan's inputs (bounds of the NLP's input variables), e.g. {v: [-1, 1]}."""
    path: list[PathConstraintOptions] = Field(default_factory=list)
    """Path constraints g(x) >= 0 (obstacles, limits): [{name: pole, expr: '(x-1)**2 + (y-0.5)**2 - 0.3**2'}]."""

    @model_validator(mode="after")
    def _unique_names(self) -> ConstraintsOptions:
        names = [p.name for p in self.path if p.name is not None]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(
                f"path constraint names must be unique; repeated: {', '.join(repeated)}"
            )
        return self


class CostTermOptions(StrictModel):
    """An extra cost term ``weight * integral of expr(x, u) dt`` added to the refinement's objective."""

    name: StrictStr | None = None
    """Name shown in reports (default cost[i])."""
    expr: ScalarValue
    """The integrand, an expression of the states, inputs and parameters, e.g. 'phi**2'."""
    weight: NonNegativeFloat = 1.0
    """Its weight in the objective."""


class TimingOptions(StrictModel):
    """Timing of the plan.

    ``computed``: the durations LS computed (unit inputs). ``prescribed``: the paper's time
    scaling to the waypoints' ``t`` (checked against the problem's ``limits`` when it declares
    them). ``time_optimal``: the fastest motion under the limits: by default (``motion:
    continuous``) the minimum-time motion through the described points on the plan's stratum
    sequence with continuous inputs, at rest only where it must be; with ``motion: segments``
    the plan's own path retimed (``backend``: the exact closed form or TOPPRA), at rest at every segment end. ``duration``: that motion
    stretched exactly to ``duration`` seconds in all, or, with ``per_waypoint: true`` (TOPPRA
    only), to the waypoints' ``t``; a duration below the minimum is an error naming the minimum.
    """

    mode: Literal["computed", "prescribed", "time_optimal", "duration"] = "computed"
    """computed, prescribed, time_optimal or duration (see above)."""
    duration: PositiveFloat | None = None
    """Total duration of mode duration."""
    per_waypoint: StrictBool = False
    """Mode duration: stretch the motion to the waypoints' t instead of one total duration."""
    samples_per_segment: Annotated[int, Field(strict=True, ge=2)] = TIMED_SAMPLES_PER_SEGMENT
    """Samples per plan segment in timed_trajectory.csv (at least 2; fewer when the file would
    pass 6000 rows)."""
    motion: Literal["continuous", "segments"] = "continuous"
    """Modes time_optimal and duration: ``continuous`` is the minimum-time motion with continuous inputs (stratopt.motion: at rest only at the two ends and where an input must vanish at a switch; the plan's stratum sequence and described points, its path free); ``segments`` is TOPPRA on the plan's own path, every segment rest to rest (also the fallback, with a warning, when the continuous motion fails, and what per_waypoint uses)."""
    backend: Literal["closed_form", "toppra"] = "closed_form"
    """How the plan's path is retimed (``motion: segments``, ``prescribed`` and the fallback): ``closed_form``, the exact minimum time of each segment under its constant bounds (a segment of a driftless plan is a straight line in input space, so its bounds are constant along it), or ``toppra``, the same problem solved numerically by TOPPRA (1e-7 to 3e-5 slower per segment on the committed plans, from its grid)."""
    lift_clearance: StrictBool = True
    """The minimum-time motion lifts every contact as high as the plan lifts it in each air phase (the gait's lift_height, at the middle of the phase); false lets it graze the surface (phi >= 0 only), which is faster (the hexapod_constant_timed motion: 30.4 s with, 16.2 s without)."""
    allow_violations: StrictBool = False
    """Accept a timing that violates the problem's limits (mode prescribed with acceleration limits always does: its speed jumps at every segment end): solve still prints the violation, and exits 0 instead of 5."""

    @model_validator(mode="after")
    def _duration_fields(self) -> TimingOptions:
        if self.mode != "duration" and (self.duration is not None or self.per_waypoint):
            raise ValueError("duration and per_waypoint apply only to mode 'duration'")
        if self.mode == "duration" and (self.duration is None) == (not self.per_waypoint):
            raise ValueError("mode 'duration' needs exactly one of duration or per_waypoint: true")
        return self


class OutputOptions(StrictModel):
    """Where results go; ``None`` means ``results/<name>`` relative to the working directory."""

    directory: Path | None = None
    """Output directory (default results/<name>, relative to the working directory; stratopt solve -o overrides it)."""


class CompareOptions(StrictModel):
    """Options of ``stratopt compare``: a seeded batch of goals around the run's first waypoint.

    Each goal is the first waypoint plus a uniform perturbation of half-width ``radius`` in the
    directions tangent to the bottom stratum. ``objective`` of the NLP shared by the warm and the
    cold starts and the dense reference: ``effort`` (control effort at the LS plan's total time,
    plus ``regularisation`` times the squared distance to the LS plan), ``smooth`` or
    ``closeness`` (the refinement's default: smallest correction of the LS plan). The reference
    (``reference``, ``reference_intervals``, ``reference_starts``) gives every plan's optimality
    gap; ``time_objective`` adds minimum time against the TOPPRA retiming of the LS plan.
    """

    goals: Annotated[int, Field(strict=True, ge=1), within(budget.MAX_COMPARE_GOALS)] = 50
    """Number of seeded goals."""
    seed: Annotated[int, Field(strict=True, ge=0)] = 0
    """Seed of the goal generator."""
    radius: PositiveFloat = 0.5
    """Half-width of the uniform perturbation of the first waypoint."""
    initial_distance: PositiveFloat = 0.25
    """D_1 of the step-length-rule variant."""
    objective: Literal["effort", "closeness", "smooth"] = "effort"
    """Objective of the NLP of the warm and cold starts and of the reference: effort (integral of |u|^2 at the LS plan's total time), closeness or smooth (see refine.objective)."""
    regularisation: NonNegativeFloat = 1e-8
    """Weight of the squared distance to the LS plan in the effort and smooth objectives (only picks one of equal optima)."""
    reference_intervals: Annotated[
        int, Field(strict=True, ge=1), within(budget.MAX_REFERENCE_INTERVALS)
    ] = 200
    """Intervals of the dense reference (spread over the stratum visits by duration, at least reference_min_per_visit each)."""
    reference_min_per_visit: Annotated[
        int, Field(strict=True, ge=1), within(budget.MAX_INTERVALS_PER_SEGMENT)
    ] = 2
    """Fewest intervals of the reference on one stratum visit."""
    reference_starts: Annotated[
        int, Field(strict=True, ge=0), within(budget.MAX_REFERENCE_STARTS)
    ] = 4
    """Seeded random (noise) starts of the reference, besides its two structured starts (the LS plan and the refined plan, each sampled on the reference mesh)."""
    reference: StrictBool = True
    """Compute the dense multistart reference and the optimality gaps."""
    timing_repeats: Annotated[int, Field(strict=True, ge=1, le=MAX_TIMING_REPEATS)] = 1
    """Runs of each warm and cold start per goal; a start's wall time is its fastest run (every run does the same deterministic work, so the minimum measures that work without the machine's scheduling noise; the plans of the repeats are checked to be the same)."""
    time_objective: StrictBool = True
    """Also run objective time (where the problem has limits) against the TOPPRA retiming of the LS plan."""
    peer: Literal["none", "flatsys_car", "ocp_unicycle"] = "none"
    """python-control peer solved on the same goals: none, flatsys_car (differential flatness, kinematic car) or ocp_unicycle (optimal control, unicycle)."""
    peer_duration: PositiveFloat = 5.0
    """Duration of the peer's trajectories."""
    state_bounds: dict[Identifier, PositiveFloat] = Field(default_factory=dict)
    """Bounds |x_i| <= b_i on states, imposed at every shooting node of every NLP of the comparison (warm and cold starts, reference, time rows), e.g. {phi: 1.2} for the car's steering: without it the effort optimum runs into tan(phi) = inf at phi = pi/2, where turning costs no effort. The same as constraints.state_bounds {phi: 1.2} (which the comparison imposes too, with the rest of constraints:)."""


class RunModel(StrictModel):
    """A run config (``configs/*.yaml``); start and waypoints are checked against the problem."""

    name: RunName
    """Name of the run (letters, digits, _ and -); results go to results/<name>."""
    description: StrictStr | None = None
    """One-line description shown in the report."""
    problem: StrictStr
    """The problem file, a path relative to this config file."""
    parameters: Annotated[
        dict[Identifier, ScalarValue], within(budget.MAX_PARAMETERS, "parameters")
    ] = Field(default_factory=dict)
    """Overrides of the problem's parameters (parameters defined from them are re-evaluated)."""
    start: Any = Field(...)
    """The start state: a mapping of every state to a number, or a list in state order."""
    waypoints: Annotated[list[Any], within(budget.MAX_WAYPOINTS, "waypoints")] = Field(min_length=1)
    """Described points in order: a mapping of some states (the others keep the previous point's values) and an optional t (desired time, increasing), or a list of every state."""
    planner: PlannerOptions = Field(default_factory=PlannerOptions)
    """Options of the LS planner."""
    segmenter: SegmenterOptions = Field(default_factory=SegmenterOptions)
    """Options of the multi-point segmenter."""
    gait: GaitOptions = Field(default_factory=GaitOptions)
    """Options of gait synthesis."""
    refine: RefineOptions = Field(default_factory=RefineOptions)
    """Options of the CasADi refinement."""
    compare: CompareOptions = Field(default_factory=CompareOptions)
    """Options of stratopt compare."""
    timing: TimingOptions = Field(default_factory=TimingOptions)
    """Timing of the plan (time scaling, TOPPRA retiming)."""
    constraints: ConstraintsOptions = Field(default_factory=ConstraintsOptions)
    """State bounds, input bounds and path constraints g(x) >= 0: enforced by the refinement at every node, checked densely on the re-simulation (exit 5 on a violation)."""
    output: OutputOptions = Field(default_factory=OutputOptions)
    """Where the results go."""
