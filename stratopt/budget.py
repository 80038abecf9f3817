"""The resource budget: every count, size and tolerance of an input that scales stratopt's work.

Each limit below is a :class:`Limit` with a one-line reason and the measurement it was chosen
from (what the largest committed config or problem uses, and what one run at the limit costs on
the 2-core, 23 GiB development machine: wall time of the whole command and its peak RSS,
``/usr/bin/time -f %M``). The schemas of :mod:`stratopt.config` enforce them
(:func:`stratopt.config.schema.within`), so a value beyond a limit is a
:class:`~stratopt.config.ConfigError` (exit 2) that names the file, the line, the field and the
limit; :class:`stratopt.refine.RefinementOptions` and ``stratopt compare --goals`` check the same
limits.

A limit a user may legitimately need to raise (a denser mesh, more goals, a larger model) is
``raisable``: the environment variable ``STRATOPT_<NAME>`` (e.g.
``STRATOPT_MAX_COMPARE_GOALS=20000``) replaces its value for the process. The variable is the
operator's setting, not the config's: a config file cannot raise its own budget. The others
(precision floors, the planner's own order) are constants.

Limits stated elsewhere, next to the code they protect: input files (``stratopt.inputs``:
``MAX_YAML_BYTES``, ``MAX_JSON_BYTES``, ``MAX_PATH_LENGTH``), YAML nesting
(``stratopt.config.yaml_positions.MAX_DEPTH``), expressions
(``stratopt.expr``), brackets (``stratopt.systems.fields``: ``MAX_BRACKET_NODES``,
``MAX_BRACKET_WORK``), the planner's order (``stratopt.config.schema.MAX_ORDER``), plan files
(``stratopt.plan``), re-simulation steps (``stratopt.simulate``) and sweeps
(``stratopt.sweep.spec``).

``python -m stratopt.budget`` prints the table.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from stratopt.errors import StratoptError

__all__ = [
    "LIMITS",
    "MAX_BRACKET_DERIVATIVES",
    "MAX_COARSE_MESH",
    "MAX_COMPARE_GOALS",
    "MAX_CORNER_PROBES",
    "MAX_DRAWING_POINTS",
    "MAX_INPUTS",
    "MAX_INSERTIONS",
    "MAX_INTERVALS_PER_SEGMENT",
    "MAX_ITERATIONS",
    "MAX_NLP_ITERATIONS",
    "MAX_PALM_ORDER",
    "MAX_PARAMETERS",
    "MAX_REFERENCE_INTERVALS",
    "MAX_REFERENCE_STARTS",
    "MAX_RELOCATION_LOOPS",
    "MAX_SCAN_POINTS",
    "MAX_STATES",
    "MAX_STEP_RULE_POINTS",
    "MAX_GENERATED_STRATA",
    "MAX_STRATA",
    "MAX_TERRAIN_VERTICES",
    "MAX_WAYPOINTS",
    "MAX_YAML_NODES",
    "MIN_TOLERANCE",
    "BudgetError",
    "Limit",
    "table",
]

ENV_PREFIX = "STRATOPT_"
"""Prefix of the environment variable that sets a raisable limit (``STRATOPT_MAX_STATES``)."""


class BudgetError(StratoptError, ValueError):
    """An environment variable that sets a limit is not a number of the limit's kind (exit 2).

    Also a ``ValueError``, so that inside a schema's validator it becomes the field's error.
    """


@dataclass(frozen=True)
class Limit:
    """A named bound on one input quantity.

    Attributes
    ----------
    name : str
        The constant's name (``MAX_...`` a ceiling, ``MIN_...`` a floor).
    default : int or float
        The bound when no environment variable sets it.
    reason : str
        Why the bound is there (one line).
    measured : str
        The committed use and the cost of one run at the bound.
    raisable : bool
        Whether ``STRATOPT_<name>`` may set the bound.
    """

    name: str
    default: int | float
    reason: str
    measured: str
    raisable: bool = True

    @property
    def is_floor(self) -> bool:
        """A lower bound (``MIN_...``) rather than an upper one."""
        return self.name.startswith("MIN_")

    @property
    def env(self) -> str | None:
        """The environment variable that sets the bound, None for a constant."""
        return f"{ENV_PREFIX}{self.name}" if self.raisable else None

    @property
    def value(self) -> int | float:
        """The bound in force: the environment variable's value if it is set, else the default.

        Raises
        ------
        BudgetError
            When the variable is not a positive number (an integer for an integer limit).
        """
        text = os.environ.get(self.env) if self.env else None
        if text is None or not text.strip():
            return self.default
        try:
            number = int(text) if isinstance(self.default, int) else float(text)
        except ValueError:
            number = math.nan
        if not (math.isfinite(number) and number > 0):
            kind = "a positive integer" if isinstance(self.default, int) else "a positive number"
            raise BudgetError(f"the environment variable {self.env}={text!r} is not {kind}")
        return number

    def exceeded(self, value: float) -> bool:
        """Whether ``value`` is beyond the bound."""
        bound = self.value
        return value < bound if self.is_floor else value > bound

    def describe(self) -> str:
        """``"the budget MAX_X = 64 (set STRATOPT_MAX_X to raise it)"``: the words of every
        refusal (the reason is in :func:`table` and the docstrings)."""
        hint = f" (set {self.env} to raise it)" if self.env else ""
        return f"the budget {self.name} = {_number(self.value)}{hint}"

    def message(self, value: float | None = None, what: str = "") -> str:
        """The refusal: ``"must be at most 64: the budget MAX_X (...)"`` for a field whose value
        is shown next to the message, ``"60 states is above the budget MAX_STATES = 16"`` for a
        counted ``value``."""
        side = "below" if self.is_floor else "above"
        if value is None:
            word = "at least" if self.is_floor else "at most"
            hint = f" (set {self.env} to raise it)" if self.env else ""
            return f"must be {word} {_number(self.value)}: the budget {self.name}{hint}"
        subject = f"{_number(value)} {what}".rstrip()
        return f"{subject} is {side} {self.describe()}"


def _number(value: float) -> str:
    """An integer as written, a float in ``%g``."""
    if isinstance(value, int) or (isinstance(value, float) and value.is_integer() and value < 1e16):
        return str(int(value))
    return f"{value:g}"


MAX_INTERVALS_PER_SEGMENT = Limit(
    "MAX_INTERVALS_PER_SEGMENT",
    64,
    "shooting intervals of the refinement's NLP per plan segment; its variables and memory grow "
    "linearly with them",
    "committed configs use at most 4; unicycle refined at 64: 3.5 s, 181 MB "
    "(1e6 used 4.7 GB in 22 s and ended in MemoryError)",
)
MAX_COARSE_MESH = Limit(
    "MAX_COARSE_MESH",
    10_000,
    "pieces of the re-cut plan of refine.coarse_mesh and refine.coarse_start; more pieces than "
    "any plan's segments only allocate",
    "committed configs use 24 (coarse_start 16 by default); unicycle at 10000: 3.9 s, 161 MB",
)
MAX_STEP_RULE_POINTS = Limit(
    "MAX_STEP_RULE_POINTS",
    1024,
    "points the step-length rule may insert on the path: its floor of D (min_distance, or "
    "initial_distance / 8) must be at least the path length divided by this",
    "committed configs and sweeps need at most 285 (hexapod_tangent, 4.45 over 0.015625); "
    "unicycle with 1000 points: 24.5 s, 302 MB (initial_distance 1e-300 used 8.4 GB)",
)
MAX_INSERTIONS = Limit(
    "MAX_INSERTIONS",
    1024,
    "points bisection may insert on the path (segmenter.max_insertions), each one LS sub-solve",
    "committed configs use the default 64; as MAX_STEP_RULE_POINTS, each point costs one LS "
    "solve (about 25 ms on the unicycle)",
)
MAX_ITERATIONS = Limit(
    "MAX_ITERATIONS",
    1000,
    "passes of LS from the reached point (planner.max_iterations); each pass is one LS solve",
    "committed configs use at most 1000; unicycle at 1000 passes with tolerance 1e-15: "
    "5.4 s, 148 MB",
)
MAX_NLP_ITERATIONS = Limit(
    "MAX_NLP_ITERATIONS",
    10_000,
    "IPOPT iterations of one refinement (refine.max_iterations), each a factorisation of the "
    "NLP's KKT matrix; IPOPT's own default is 3000",
    "committed configs use at most 1000 (trailer_far_compact); 10**400 reached CasADi as an "
    "argument it cannot convert (exit 1)",
)
MIN_TOLERANCE = Limit(
    "MIN_TOLERANCE",
    1e-15,
    "end-point tolerance of LS and of the relocation planner: below this it is under the "
    "rounding of a unit-size state (2.2e-16 relative), so it is never met and only spends "
    "iterations",
    "committed configs use at least 1e-10",
    raisable=False,
)
MAX_PALM_ORDER = Limit(
    "MAX_PALM_ORDER",
    8,
    "P. Hall order of the relocation's palm planner (options.palm_order); the same ceiling as "
    "planner.order, whose basis grows exponentially with the order",
    "committed configs use 2; stair_climb at 8: 8.1 s, 222 MB (50 used 4 GiB)",
    raisable=False,
)
MAX_CORNER_PROBES = Limit(
    "MAX_CORNER_PROBES",
    52,
    "bisection probes of a corner (options.corner_probes): after 52 halvings the probed span "
    "is below the rounding of a double (2^-52)",
    "committed configs use 10; regrasp at 52: 9.8 s, 323 MB",
    raisable=False,
)
MAX_SCAN_POINTS = Limit(
    "MAX_SCAN_POINTS",
    32,
    "scan points per finger and iteration (options.scan_points), each a guarded motion",
    "committed configs use at most 3",
)
MAX_RELOCATION_LOOPS = Limit(
    "MAX_RELOCATION_LOOPS",
    64,
    "loops of the relocation's step 4 (options.max_loops), each a relocation with its scans",
    "committed configs use at most 16",
)
MAX_TERRAIN_VERTICES = Limit(
    "MAX_TERRAIN_VERTICES",
    64,
    "vertices of a terrain.profile; its surfaces multiply the strata (fingers x surfaces), "
    "which MAX_STRATA bounds in turn",
    "committed profiles have at most 6 vertices (a 5000-vertex profile used 4 GiB)",
)
MAX_GENERATED_STRATA = Limit(
    "MAX_GENERATED_STRATA",
    256,
    "strata a finger-relocation model generates (every finger in the air or on one surface): "
    "they are built on demand, only those a plan visits are compiled",
    "committed relocation problems generate at most 35 (stair_ramp: 2 fingers on 5 surfaces); "
    "the relocation suite's terrains up to 7 surfaces (63)",
)
MAX_STRATA = Limit(
    "MAX_STRATA",
    32,
    "strata of a problem, declared or generated from fingers x surfaces: brackets and rank "
    "tests are computed on each",
    "committed problems have at most 15 (stair_two_steps, generated); check of 32 strata of "
    "14 states: 8.3 s, 124 MB (64: 21.5 s; 4096 ran past 60 s)",
)
MAX_STATES = Limit(
    "MAX_STATES",
    16,
    "states of a problem: every bracket field has one component per state",
    "committed problems declare at most 9 states; check of 16 states x 6 inputs (chained "
    "sines, order 3): 9.7 s, 124 MB (24 x 4: 11.5 s)",
)
MAX_INPUTS = Limit(
    "MAX_INPUTS",
    6,
    "inputs of a problem: the P. Hall basis at order k has about m^k / k brackets of m inputs",
    "committed problems declare at most 6 inputs; check of 16 states x 6 inputs: 9.7 s, "
    "124 MB (16 x 8: 14.3 s; 60 x 60 ran past 90 s)",
)
MAX_BRACKET_DERIVATIVES = Limit(
    "MAX_BRACKET_DERIVATIVES",
    40_000,
    "symbolic derivatives of the bracket fields of one stratum: brackets of the P. Hall basis "
    "up to the order used (the nilpotency test of check and solve goes one order higher) "
    "times states^2 (each bracket differentiates two fields of n components by n states); "
    "the combined bound on model size and order that MAX_STATES and MAX_INPUTS leave open",
    "committed configs need at most 6885 (tetrapod, 9 states, 85 brackets); check of tetrapod "
    "(-k 3: 400 brackets x 81 = 32,400): 5.0 s; check of 16 states x 6 inputs (102,400): "
    "5 to 10 s on a loaded machine (26 s profiled); 60 x 60 ran past 90 s",
)
MAX_PARAMETERS = Limit(
    "MAX_PARAMETERS",
    256,
    "named parameters of a problem or of a run's overrides: every expression of the model is "
    "parsed and substituted against all of them",
    "committed problems declare at most 9 (stair_ramp); check of 5000 parameters took "
    "123 s to refuse an unknown name",
)
MAX_WAYPOINTS = Limit(
    "MAX_WAYPOINTS",
    1024,
    "described points of a run, each at least one LS solve",
    "committed configs have at most 12; as MAX_STEP_RULE_POINTS (about 25 ms a point on the "
    "unicycle)",
)
MAX_DRAWING_POINTS = Limit(
    "MAX_DRAWING_POINTS",
    256,
    "points of a drawing (body vertices and legs), all drawn on every animation frame",
    "committed drawings have at most 17 (8 body vertices and 9 legs)",
)
MAX_REFERENCE_INTERVALS = Limit(
    "MAX_REFERENCE_INTERVALS",
    2000,
    "intervals of compare's dense reference NLP, solved from every start of every goal",
    "committed comparisons use the default 200; one unicycle goal at 2000: 10.9 s, 242 MB "
    "(1e9 used 4 GiB)",
)
MAX_REFERENCE_STARTS = Limit(
    "MAX_REFERENCE_STARTS",
    64,
    "noise starts of compare's reference, each one solve of the dense NLP per goal",
    "committed comparisons use the default 4; one unicycle goal with 64: 20.9 s, 233 MB",
)
MAX_COMPARE_GOALS = Limit(
    "MAX_COMPARE_GOALS",
    10_000,
    "goals of stratopt compare (compare.goals, --goals), as many as a sweep's cases "
    "(stratopt.sweep.spec.MAX_SWEEP_CASES)",
    "committed comparisons use 50 (about 6 s a goal: use --max-time); --goals 1e9 used 3.3 GB",
)

MAX_YAML_NODES = Limit(
    "MAX_YAML_NODES",
    20_000,
    "nodes (scalars, lists, mappings, aliases expanded) of one YAML document: the reader "
    "builds and converts a Python object per node",
    "the largest committed file has 335 nodes (problems/tetrapod.yaml); 20,000 waypoints "
    "(80,000 nodes, 0.5 MB) took 14.6 s to be refused on a loaded machine",
)

LIMITS: dict[str, Limit] = {
    limit.name: limit for limit in list(globals().values()) if isinstance(limit, Limit)
}
"""Every limit by name, in the order above."""


def table() -> str:
    """The budget as a Markdown table: name, value in force, how to raise it, reason."""
    rows = ["| limit | value | raise with | reason | measured |", "|---|---|---|---|---|"]
    for limit in LIMITS.values():
        env = f"`{limit.env}`" if limit.env else "(constant)"
        rows.append(
            f"| `{limit.name}` | {limit.value:g} | {env} | {limit.reason} | {limit.measured} |"
        )
    return "\n".join(rows)


if __name__ == "__main__":
    print(table())
