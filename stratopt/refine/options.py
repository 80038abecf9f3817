"""Options of the CasADi refinement, their validation and the errors of bad requests.

The options split in two kinds:

* *structural* options change the shape of the NLP (``intervals_per_segment``, the RK4 step
  ``max_step`` and its substep limits, ``durations``, ``endpoints``, whether a ``lift_clearance`` is
  imposed, the IPOPT settings); they are part of the cache key of a built solver;
* *call-time* options only change numbers passed to a built solver (``duration_bounds``,
  ``input_bound``, the value of ``lift_clearance``, the weights): one solver serves them all.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Literal

import sympy as sp

from stratopt import budget
from stratopt.errors import StratoptError
from stratopt.timing.errors import LimitsError
from stratopt.timing.limits import Limits

DEFAULT_INTERVALS_PER_SEGMENT = 2
"""Piecewise-constant input intervals per plan segment."""
DEFAULT_MAX_STEP = 1e-2
"""Largest RK4 step (time units). RK4's global error is O(h^4); measured against DOP853 on one
interval of random inputs of the plans' size: unicycle 3e-13, hexapod 2e-14, kinematic car 3e-10
per second at h = 1e-2 (1.5e-12 at h = 5e-3: use that for the car near phi = 1)."""
DEFAULT_MIN_SUBSTEPS = 1
DEFAULT_MAX_SUBSTEPS = 512
DEFAULT_DURATION_BOUNDS = (0.5, 2.0)
"""Free durations stay in ``[lo * T_k, hi * T_k]`` with ``T_k`` the warm start's duration."""
DEFAULT_EFFORT_WEIGHT = 1e-6
"""Weight of the control effort ``sum |u|^2 dt``: a tie-breaker next to the closeness term, so
refinement is the smallest correction of the LS plan (an exact plan comes back changed by about
``effort_weight / warm_weight * |u| dt``). Raise it to trade closeness for effort."""
DEFAULT_WARM_WEIGHT = 1.0
"""Weight of ``||z - z_warm||^2``. Kept at 1 so IPOPT's dual tolerance is reachable in floating
point (with a weight of 1e8 the dual residual floors near 1e-8)."""
DEFAULT_NOISE_SCALE = 0.1
"""Standard deviation of the 'noise' cold start (every decision variable)."""
DEFAULT_RESIDUAL_TOLERANCE = 1e-9
"""Largest re-simulated end-point error (Euclidean) of a successful refinement."""
DEFAULT_MAX_ITERATIONS = 500
DEFAULT_MAX_WALL_TIME = 300.0
WARM_BARRIER_MU_INIT = 1e-8
"""IPOPT ``mu_init`` for a warm start (the LS plan is close: start near the central path's end)."""
WARM_BARRIER_PUSH = 1e-8
"""IPOPT bound and slack push/frac for a warm start (keep the guess instead of pushing it inward)."""
WARM_MULTIPLIER_INIT_MAX = 0.0
"""IPOPT ``constr_mult_init_max`` of a warm start from the LS plan (``warm_multipliers``): IPOPT
discards least-squares constraint multipliers larger than this and starts from zero ones."""
DEFAULT_COARSE_START = 16
"""Pieces of the coarse pre-solve of a warm effort refinement (``coarse_start``)."""
PATH_CONTINUATION_FRACTIONS = (1.0, 0.5, 0.25, 0.0)
"""Stages of the continuation a failed solve falls back to when its warm start breaks path rows
(:func:`stratopt.refine.refine._path_continuation`): each broken row's lower bound is moved this
fraction of the way to the warm start's value (1: the warm start meets it; the last, 0, is the
true bound), every stage solved from the previous one's iterate."""
INPUT_BOUND_SLOWDOWN_PAD = 1e-6
"""Relative extra slow-down of a warm-start segment put within the input bounds
(:func:`stratopt.refine.refine.within_input_bounds`), so IPOPT starts inside them."""
PATH_CONTINUATION_PAD = 1e-6
"""Room below the warm start's value a relaxed row's bound gets (IPOPT starts inside the rows)."""
COARSE_START_INTERVALS = 8
"""Intervals per coarse piece in that pre-solve."""
COARSE_START_STEP_FACTOR = 10.0
"""The pre-solve's RK4 step is this times ``max_step`` (it only gives a guess)."""
COARSE_START_MIN_RATIO = 4
"""The pre-solve runs only when the plan has at least this many segments per coarse piece (a
plan already about as coarse gains nothing from it and pays a second NLP)."""
DEFAULT_IPOPT_TOL = 1e-10
DEFAULT_CONSTRAINT_TOLERANCE = 1e-12
DEPENDENT_ROW_RTOL = 1e-10
"""An equality row whose component orthogonal to the earlier rows is below this fraction of the
largest one counts as linearly dependent (``relax_dependent_goals``)."""
CONTACT_CHECK_TOLERANCE = 1e-9
"""|phi_c| above which a point is not on a contact's level set (inputs and goals are checked)."""
MUMPS_PIVOT_ORDERS = range(8)
"""IPOPT's ``mumps_pivot_order`` values: 0 AMD, 1 user, 2 AMF, 3 SCOTCH, 4 PORD, 5 METIS, 6 QAMD,
7 automatic (IPOPT's default)."""
MUMPS_AMD = 0
"""``mumps_pivot_order`` chosen for large NLPs (approximate minimum degree)."""
MUMPS_AMD_MIN_VARIABLES = 10_000
"""NLPs with at least this many variables use :data:`MUMPS_AMD` when ``mumps_pivot_order`` is
None (smaller ones keep IPOPT's default ordering). Measured (IPOPT time, median of 3, 3 iterations
each, same objective): the refined hexapod (25080 variables) 0.535 s (default) -> 0.341 s (AMD);
a 40-waypoint hexapod path (90516 variables) 6.97 s -> 1.23 s; a 1030-variable unicycle and a
2-waypoint hexapod within noise (tens of ms either way). These are one ad hoc measurement
(2026-12-17, 2 cores under load, no committed benchmark repeats it): re-measure before moving
the threshold."""

Initial = Literal["warm", "zeros", "linear", "noise"]
INITIAL_GUESSES: tuple[str, ...] = ("warm", "zeros", "linear", "noise")

Objective = Literal["closeness", "effort", "time", "smooth"]
OBJECTIVES: tuple[str, ...] = ("closeness", "effort", "time", "smooth")
"""The objectives a user names (``RefinementOptions.objective``):

``closeness``  ``effort_weight * E + warm_weight * ||z - z_warm||^2``: the smallest correction of
               the LS plan (effort a tie-breaker), the default;
``effort``     ``E = sum_{k,j} |U_{k,j}|^2 dt_{k,j}`` (the integral of ``|u|^2``) at the LS plan's
               times: with free durations the time of every constrained point is held
               (``hold_time``), so the effort is that of a plan as long as the LS plan; a
               ``regularisation`` weight times ``||z - z_warm||^2`` keeps the solution unique;
``time``       the time-optimal (rest-to-rest per interval, TOPPRA) duration of the plan under the
               problem's limits, ``sum_i tau(w_i)`` of the input integrals ``w_i = U_i dt_i``
               (:mod:`stratopt.refine.nlp`), plus ``regularisation * ||z - z_warm||^2``;
``smooth``     ``E + smooth_weight * sum_i |U_{i+1} - U_i|^2`` (input changes between consecutive
               intervals penalised) at the held times, plus ``regularisation * ||z - z_warm||^2``.
"""
DEFAULT_REGULARISATION = 1e-8
"""Weight of ``||z - z_warm||^2`` next to the effort, time and smooth objectives: it only picks one
of several equal optima (its term is about 1e-8 times ``||z - z_warm||^2``, negligible next to
efforts and times of order 1; the comparisons measure the gap to a reference that has it too)."""
DEFAULT_SMOOTH_WEIGHT = 1.0
"""Weight of ``sum |U_{i+1} - U_i|^2`` in the smooth objective (units of effort per input change
squared): larger values trade effort for fewer and smaller input jumps."""
TIME_SPEED_FLOOR = 1e-9
"""Lower bound of the per-interval cruise time ``s_i`` of the time objective (``tau = s + a / s``
needs ``s > 0``); an interval that does not move ends at this floor."""
COMPACT_DURATION_FLOOR = 1e-12
"""Refined intervals shorter than this (seconds) are dropped by compaction (the re-simulation
then checks that the plan is still exact)."""


@dataclass(frozen=True)
class CostTerm:
    """``weight * ∫ expr(x, u) dt`` added to the refinement's objective.

    At the nodes the NLP integrates it by the trapezoid rule on every interval ``i`` with its
    constant input ``U_i``: ``weight * sum_i dt_i (c(X_i, U_i) + c(X_{i+1}, U_i)) / 2``
    (:mod:`stratopt.refine.nlp`); :func:`stratopt.refine.constraints.check_constraints`
    integrates it densely on the re-simulation. ``expr`` is a SymPy expression of the states,
    inputs and parameters (parsed by :mod:`stratopt.expr`), ``text`` as written.
    """

    name: str
    expr: sp.Expr
    weight: float = 1.0
    text: str = ""


class RefineInputError(StratoptError):
    """A refinement request is malformed (wrong lengths, unknown strata, bad options).

    Solver failures are never raised: they are reported by ``RefineResult.status == "failed"``.
    """


@dataclass(frozen=True)
class RefinementOptions:
    """Options of :func:`stratopt.refine.refine`.

    Attributes
    ----------
    intervals_per_segment : int
        N: each plan segment is split into N intervals of equal length with constant inputs.
    max_step : float
        Largest RK4 step; each interval takes ``M_k = ceil(T_k^max / (N max_step))`` substeps,
        rounded up to a power of two (so that plans of similar durations share a solver) and
        clipped to ``[min_substeps, max_substeps]``.
    min_substeps, max_substeps : int
    durations : {"fixed", "free"}
        Fixed: the warm start's durations (passed as parameters). Free: decision variables with
        ``lo T_k <= T_k' <= hi T_k`` (``duration_bounds = (lo, hi)``).
    duration_bounds : (float, float)
    endpoints : {"described", "final"}
        Equality at every described waypoint, or only at the last one.
    lift_clearance : float or None
        If set, ``phi_c >= lift_clearance`` at the middle node of every air phase of contact c.
    input_bound : float or None
        If set, ``|u_j| <= input_bound`` for every acting input.
    input_bounds : mapping of str to (float, float) or None
        Per input name, ``lo_j <= u_j <= hi_j`` on every interval where input j acts (``-inf``
        or ``inf`` for one side); with ``input_bound`` both hold.
    cost : tuple of CostTerm
        Extra terms ``w ∫ c(x, u) dt`` added to the objective (:class:`CostTerm`).
    objective : {"closeness", "effort", "time", "smooth"}
        What the NLP minimises (:data:`OBJECTIVES`). ``effort_weight`` and ``warm_weight`` apply to
        ``closeness`` only; ``regularisation`` to the other three; ``smooth_weight`` to ``smooth``.
    effort_weight, warm_weight : float
        Weights of the closeness objective ``effort_weight * sum |u|^2 dt + warm_weight * ||z -
        z_warm||^2``.
    regularisation : float
        Weight of ``||z - z_warm||^2`` in the effort, time and smooth objectives.
    smooth_weight : float
        Weight of the input changes in the smooth objective.
    hold_time : bool or None
        With free durations: hold the time of every constrained point at the warm start's
        (``sum_{k < e_i} T_k = t_i``), so durations move but the plan is not stretched. None means
        true for ``effort`` and ``smooth`` (comparable effort), false otherwise (``time`` must
        shorten the plan; ``closeness`` keeps the old behaviour).
    compact : bool or None
        After the solve, drop intervals shorter than COMPACT_DURATION_FLOOR and merge consecutive
        intervals of one stratum with equal inputs (:func:`stratopt.refine.compact`); the
        compacted plan is what is re-simulated and returned. None means true except for
        ``closeness``.
    coarse_mesh : int or None
        Compaction of long plans: re-cut the plan into about this many pieces at its own
        boundaries (:func:`stratopt.refine.refine.coarse_plan`, keeping every stratum switch and
        waypoint), each running the plan's average input, and start the node states at the plan's
        re-simulated states at the cuts; then refine with ``intervals_per_segment`` intervals per
        piece. None refines the plan as it is. Path constraints move onto the pieces
        (:func:`stratopt.refine.refine.coarse_path_constraints`).
    limits : Limits or None
        The problem's input limits (:class:`stratopt.timing.Limits`; a mapping ``{"velocity":
        {input: bound}, "acceleration": {input: bound}}`` is turned into one); required by the
        ``time`` objective (a missing input is unbounded there). State limits are refused: the
        time NLP bounds the inputs only.
    noise_scale : float
        Standard deviation of the 'noise' initial guess.
    free_contact_rows : bool
        Impose ``phi_c >= 0`` at the nodes where contact c is free (default). Turn it off when the
        levels are smooth extensions of surfaces that exist only on a domain (multi-surface
        manipulation: ``z_1 - H >= 0`` would forbid a free tip above the ground) and state the
        non-penetration as path constraints instead (:class:`~stratopt.refine.PathConstraint`).
    relax_dependent_goals : bool
        Before solving, find the end-point rows that are linearly dependent, at the warm start,
        on the continuity rows, the contact equalities and the earlier end-point rows (unpivoted
        QR of the transposed equality Jacobian, in that order: ``|R_jj| <=
        DEPENDENT_ROW_RTOL * max |R|``), and leave them unbounded (IPOPT gives them a free
        slack, so the Jacobian keeps full row rank). Such rows appear when end points are
        imposed at both ends of a phase whose strata conserve a quantity (no slip keeps a tip in
        contact fixed): the earlier point already fixes it. The re-simulation still checks every
        component of every end point.
    coarse_start : int or None
        Warm effort refinements: before the NLP, solve the same problem on the plan's coarse plan
        of about this many pieces (:func:`stratopt.refine.refine.coarse_start`: each piece runs
        the plan's average input, a low-pass of the LS plan; node states at the LS plan's states
        at the cuts; ``COARSE_START_INTERVALS`` intervals per piece, an RK4 step
        ``COARSE_START_STEP_FACTOR`` times ``max_step``) and start the NLP from that solution's
        inputs. Only where the plan has at least ``COARSE_START_MIN_RATIO`` segments per coarse
        piece; a shorter plan without contact or path rows starts from the LS plan averaged over
        ``K // COARSE_START_MIN_RATIO`` pieces, not solved
        (:func:`stratopt.refine.refine.low_pass_start`); None never. The LS plan's bracket
        motions steer IPOPT into worse local optima of the effort (measured on 50 seeded kinematic-car goals: within 2 % of a dense multistart
        optimum on 39 from the LS plan, on 48 from the coarse start; on 20 goals of another seed
        15 and 16); its averaged inputs do not.
    warm_barrier : bool
        For ``initial="warm"``, IPOPT's warm-start barrier settings (``mu_init`` =
        WARM_BARRIER_MU_INIT, bound and slack push/frac = WARM_BARRIER_PUSH) in a solver of their
        own; cold starts always use IPOPT's defaults. Measured on 6 hexapod goals: warm 5 -> 4
        iterations, cold starts unchanged.
    warm_multipliers : bool
        For ``initial="warm"`` from the LS plan itself or its low-passed version (not from a
        :func:`~stratopt.refine.refine.coarse_start` solution), IPOPT's constraint multipliers
        start at zero (``constr_mult_init_max`` = WARM_MULTIPLIER_INIT_MAX) instead of IPOPT's
        least-squares estimate. The LS plan meets every constraint but is far from stationary
        (its effort is about three times the optimum's), where least-squares multipliers are
        fitted to a gradient they cannot balance and put indefinite curvature into the first
        Hessians (inertia corrections up to 1 against effort curvatures of ``2 dt``); with zero
        multipliers the first step is the SQP step of the convex effort from a feasible point.
        Measured on the 47 converged LS plans of the 50 seeded hexapod goals (objective effort):
        IPOPT iterations median 12 -> 9, mean 11.7 -> 9.6, 90th percentile 14 -> 12.4, the same
        optima; unicycle (50 goals) mean 10.3 -> 9.6; the cold starts gain nothing (linear 14.5
        -> 15.0 mean, zeros unchanged) and a coarse solution's near-stationary point keeps the
        least-squares estimate. The coarse NLP of :func:`~stratopt.refine.refine.coarse_start`
        is solved from both (two basins of a cheap NLP) and keeps the lower objective: on 18
        converged car goals of ``compare.seed: 7`` 17 instead of 13 came within 2 % of the best
        known optimum (median wall time 0.61 against 0.56 s), on the committed seed 43 instead
        of 42 of 44 within 2 % of the dense reference. Off: IPOPT's estimate everywhere.
    residual_tolerance : float
        A refinement succeeds when the independent re-simulation meets every constrained point to
        this (Euclidean) tolerance and the hybrid checks pass.
    max_iterations, max_wall_time, tolerance, constraint_tolerance
        IPOPT's ``max_iter``, ``max_wall_time``, ``tol`` and ``constr_viol_tol``.
    mumps_pivot_order : int or None
        IPOPT's ``mumps_pivot_order`` (the fill-reducing ordering of the KKT factorisation,
        :data:`MUMPS_PIVOT_ORDERS`); None chooses by size: :data:`MUMPS_AMD` for NLPs of at least
        :data:`MUMPS_AMD_MIN_VARIABLES` variables, IPOPT's default below.
    """

    intervals_per_segment: int = DEFAULT_INTERVALS_PER_SEGMENT
    max_step: float = DEFAULT_MAX_STEP
    min_substeps: int = DEFAULT_MIN_SUBSTEPS
    max_substeps: int = DEFAULT_MAX_SUBSTEPS
    durations: Literal["fixed", "free"] = "fixed"
    duration_bounds: tuple[float, float] = DEFAULT_DURATION_BOUNDS
    endpoints: Literal["described", "final"] = "described"
    lift_clearance: float | None = None
    input_bound: float | None = None
    input_bounds: Mapping[str, tuple[float, float]] | None = None
    cost: tuple[CostTerm, ...] = ()
    effort_weight: float = DEFAULT_EFFORT_WEIGHT
    warm_weight: float = DEFAULT_WARM_WEIGHT
    objective: Objective = "closeness"
    regularisation: float = DEFAULT_REGULARISATION
    smooth_weight: float = DEFAULT_SMOOTH_WEIGHT
    hold_time: bool | None = None
    compact: bool | None = None
    limits: Limits | None = None
    coarse_mesh: int | None = None
    noise_scale: float = DEFAULT_NOISE_SCALE
    residual_tolerance: float = DEFAULT_RESIDUAL_TOLERANCE
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    max_wall_time: float = DEFAULT_MAX_WALL_TIME
    tolerance: float = DEFAULT_IPOPT_TOL
    constraint_tolerance: float = DEFAULT_CONSTRAINT_TOLERANCE
    coarse_start: int | None = DEFAULT_COARSE_START
    warm_barrier: bool = True
    warm_multipliers: bool = True
    free_contact_rows: bool = True
    relax_dependent_goals: bool = False
    mumps_pivot_order: int | None = None

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> RefineInputError:
            return RefineInputError(
                f"refine options: {name} = {getattr(self, name)!r}; expected {expected}"
            )

        for name in ("intervals_per_segment", "min_substeps", "max_substeps", "max_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise bad(name, "an integer >= 1")
        if self.max_substeps < self.min_substeps:
            raise bad("max_substeps", f"an integer >= min_substeps = {self.min_substeps}")
        positive = ("max_step", "residual_tolerance", "max_wall_time", "tolerance")
        for name in (*positive, "constraint_tolerance"):
            if not _finite(getattr(self, name)) or getattr(self, name) <= 0:
                raise bad(name, "a finite number > 0")
        for name in (
            "effort_weight",
            "warm_weight",
            "noise_scale",
            "regularisation",
            "smooth_weight",
        ):
            if not _finite(getattr(self, name)) or getattr(self, name) < 0:
                raise bad(name, "a finite number >= 0")
        for name in (
            "warm_barrier",
            "warm_multipliers",
            "free_contact_rows",
            "relax_dependent_goals",
        ):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "true or false")
        order = self.mumps_pivot_order
        if order is not None and (
            isinstance(order, bool) or not isinstance(order, int) or order not in MUMPS_PIVOT_ORDERS
        ):
            raise bad("mumps_pivot_order", "None or an integer 0..7")
        if self.objective not in OBJECTIVES:
            raise bad("objective", f"one of {', '.join(OBJECTIVES)}")
        for name in ("hold_time", "compact"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), bool):
                raise bad(name, "None, true or false")
        if self.limits is not None:
            self._check_limits()
        if self.coarse_mesh is not None and (
            isinstance(self.coarse_mesh, bool)
            or not isinstance(self.coarse_mesh, int)
            or self.coarse_mesh < 1
        ):
            raise bad("coarse_mesh", "None or an integer >= 1")
        if self.coarse_start is not None and (
            isinstance(self.coarse_start, bool)
            or not isinstance(self.coarse_start, int)
            or self.coarse_start < 1
        ):
            raise bad("coarse_start", "None or an integer >= 1")
        for name, limit in (
            ("intervals_per_segment", budget.MAX_INTERVALS_PER_SEGMENT),
            ("coarse_mesh", budget.MAX_COARSE_MESH),
            ("coarse_start", budget.MAX_COARSE_MESH),
        ):
            value = getattr(self, name)
            if value is not None and limit.exceeded(value):
                raise bad(name, f"an integer that {limit.message()}")
        if self.objective == "time" and not self.time_limits()[0]:
            raise bad(
                "limits",
                "velocity or acceleration limits on at least one input (objective 'time' "
                "minimises the duration under the problem's limits: add a limits: section)",
            )
        if self.durations not in ("fixed", "free"):
            raise bad("durations", "'fixed' or 'free'")
        if self.endpoints not in ("described", "final"):
            raise bad("endpoints", "'described' or 'final'")
        lo_hi = tuple(self.duration_bounds)
        if len(lo_hi) != 2 or not all(_finite(v) for v in lo_hi) or not 0 <= lo_hi[0] <= lo_hi[1]:
            raise bad("duration_bounds", "two factors 0 <= lo <= hi")
        object.__setattr__(self, "duration_bounds", (float(lo_hi[0]), float(lo_hi[1])))
        if self.lift_clearance is not None and (
            not _finite(self.lift_clearance) or self.lift_clearance < 0
        ):
            raise bad("lift_clearance", "None or a finite number >= 0")
        if self.input_bound is not None and (
            not _finite(self.input_bound) or self.input_bound <= 0
        ):
            raise bad("input_bound", "None or a finite number > 0")
        if self.input_bounds is not None:
            self._check_input_bounds()
        object.__setattr__(self, "cost", tuple(self.cost))
        for term in self.cost:
            if not isinstance(term, CostTerm) or not _finite(term.weight) or term.weight < 0:
                raise bad("cost", "a sequence of CostTerm with finite weights >= 0")

    def _check_input_bounds(self) -> None:
        """``input_bounds`` as a dict ``{name: (lo, hi)}`` with ``lo < hi``, not both infinite
        on the same side."""
        if not isinstance(self.input_bounds, Mapping):
            raise RefineInputError(
                f"refine options: input_bounds = {self.input_bounds!r}; expected None or a "
                "mapping of input names to (lo, hi)"
            )
        out = {}
        for name, pair in self.input_bounds.items():
            try:
                lo, hi = (float(v) for v in pair)
            except (TypeError, ValueError):
                raise RefineInputError(
                    f"refine options: input_bounds[{name!r}] = {pair!r}; expected (lo, hi)"
                ) from None
            if math.isnan(lo) or math.isnan(hi) or lo == math.inf or hi == -math.inf or lo >= hi:
                raise RefineInputError(
                    f"refine options: input_bounds[{name!r}] = ({lo:g}, {hi:g}); expected lo < hi"
                )
            out[str(name)] = (lo, hi)
        object.__setattr__(self, "input_bounds", out)

    def pivot_order(self, n_variables: int) -> int | None:
        """The ``mumps_pivot_order`` passed to IPOPT for an NLP of ``n_variables`` (None: IPOPT's
        default)."""
        if self.mumps_pivot_order is not None:
            return self.mumps_pivot_order
        return MUMPS_AMD if n_variables >= MUMPS_AMD_MIN_VARIABLES else None

    def _check_limits(self) -> None:
        """Store :attr:`limits` as a :class:`Limits` (validated there) with input bounds only."""
        limits = self.limits
        if isinstance(limits, Mapping):
            try:
                limits = Limits.from_mapping(limits, source="refine options: limits")
            except LimitsError as exc:
                raise RefineInputError(str(exc)) from exc
        if not isinstance(limits, Limits):
            raise RefineInputError(
                f"refine options: limits = {limits!r}; expected None, a stratopt.timing.Limits or "
                "a mapping of 'velocity' and/or 'acceleration' to {input: bound}"
            )
        if limits.state_velocity or limits.state_acceleration:
            raise RefineInputError(
                "refine options: limits on state rates are not supported (the minimum-time "
                "refinement bounds the inputs only)"
            )
        object.__setattr__(self, "limits", limits)

    def time_limits(self) -> tuple[bool, dict[str, float], dict[str, float]]:
        """(any limit given, velocity bounds, acceleration bounds) by input name."""
        if self.limits is None:
            return False, {}, {}
        vel, acc = dict(self.limits.velocity), dict(self.limits.acceleration)
        return bool(vel or acc), vel, acc

    @property
    def holds_time(self) -> bool:
        """Whether free durations keep the constrained points' times (``hold_time`` resolved)."""
        if self.durations != "free":
            return False
        if self.hold_time is None:
            return self.objective in ("effort", "smooth")
        return self.hold_time

    def coarse_start_applies(self, n_segments: int, n_pieces: int | None = None) -> bool:
        """Whether a warm start of a plan of ``n_segments`` segments is first solved on its coarse
        plan of ``n_pieces`` pieces (``coarse_start``): objective ``effort`` and at least
        ``COARSE_START_MIN_RATIO`` segments per piece, counting at least ``coarse_start`` pieces
        (``n_pieces=None``: the test before the coarse plan is cut)."""
        if self.objective != "effort" or self.coarse_start is None:
            return False
        pieces = max(self.coarse_start, n_pieces or 0)
        return n_segments >= COARSE_START_MIN_RATIO * pieces

    @property
    def compacts(self) -> bool:
        """Whether the refined plan is compacted (``compact`` resolved)."""
        if self.compact is None:
            return self.objective != "closeness"
        return self.compact

    def structural_key(self) -> tuple:
        """The options that shape the NLP and its solver (part of the solver cache key)."""
        return (
            self.intervals_per_segment,
            self.durations,
            self.endpoints,
            self.lift_clearance is not None,
            self.max_iterations,
            self.max_wall_time,
            self.tolerance,
            self.constraint_tolerance,
            self.warm_barrier,
            self.free_contact_rows,
            self.mumps_pivot_order,
            self.objective,
            self.holds_time,
            tuple(tuple(sorted(bounds.items())) for bounds in self.time_limits()[1:]),
            tuple((term.expr, float(term.weight)) for term in self.cost),
        )

    def replace(self, **changes) -> RefinementOptions:
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise RefineInputError(f"refine options: unknown field(s) {sorted(unknown)}")
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return RefinementOptions(**values)


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False
