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
from dataclasses import dataclass, fields
from typing import Literal

from stratopt.errors import StratoptError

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
DEFAULT_IPOPT_TOL = 1e-10
DEFAULT_CONSTRAINT_TOLERANCE = 1e-12
DEPENDENT_ROW_RTOL = 1e-10
"""An equality row whose component orthogonal to the earlier rows is below this fraction of the
largest one counts as linearly dependent (``relax_dependent_goals``)."""
CONTACT_CHECK_TOLERANCE = 1e-9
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
2-waypoint hexapod within noise (tens of ms either way)."""
"""|phi_c| above which a point is not on a contact's level set (inputs and goals are checked)."""

Initial = Literal["warm", "zeros", "linear", "noise"]
INITIAL_GUESSES: tuple[str, ...] = ("warm", "zeros", "linear", "noise")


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
    effort_weight, warm_weight : float
        Weights of the objective ``effort_weight * sum |u|^2 dt + warm_weight * ||z - z_warm||^2``.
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
    warm_barrier : bool
        For ``initial="warm"``, IPOPT's warm-start barrier settings (``mu_init`` =
        WARM_BARRIER_MU_INIT, bound and slack push/frac = WARM_BARRIER_PUSH) in a solver of their
        own; cold starts always use IPOPT's defaults. Measured on 6 hexapod goals: warm 5 -> 4
        iterations, cold starts unchanged.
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
    effort_weight: float = DEFAULT_EFFORT_WEIGHT
    warm_weight: float = DEFAULT_WARM_WEIGHT
    noise_scale: float = DEFAULT_NOISE_SCALE
    residual_tolerance: float = DEFAULT_RESIDUAL_TOLERANCE
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    max_wall_time: float = DEFAULT_MAX_WALL_TIME
    tolerance: float = DEFAULT_IPOPT_TOL
    constraint_tolerance: float = DEFAULT_CONSTRAINT_TOLERANCE
    warm_barrier: bool = True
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
        for name in ("effort_weight", "warm_weight", "noise_scale"):
            if not _finite(getattr(self, name)) or getattr(self, name) < 0:
                raise bad(name, "a finite number >= 0")
        for name in ("warm_barrier", "free_contact_rows", "relax_dependent_goals"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, "true or false")
        order = self.mumps_pivot_order
        if order is not None and (
            isinstance(order, bool) or not isinstance(order, int) or order not in MUMPS_PIVOT_ORDERS
        ):
            raise bad("mumps_pivot_order", "None or an integer 0..7")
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

    def pivot_order(self, n_variables: int) -> int | None:
        """The ``mumps_pivot_order`` passed to IPOPT for an NLP of ``n_variables`` (None: IPOPT's
        default)."""
        if self.mumps_pivot_order is not None:
            return self.mumps_pivot_order
        return MUMPS_AMD if n_variables >= MUMPS_AMD_MIN_VARIABLES else None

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
