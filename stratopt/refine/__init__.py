"""CasADi refinement of stratified plans: exact end points on a fixed stratum sequence.

Small API::

    from stratopt.refine import RefinementOptions, refine
    res = refine(plan.segments, system, plan.x0, plan.waypoints, RefinementOptions())
    res.status, res.residual_before, res.residual_after, res.segments

The NLP (multiple shooting, RK4 from the symbolic model, IPOPT through ``nlpsol`` with parameters)
is documented in :mod:`stratopt.refine.nlp`, its constraints in :mod:`stratopt.refine.problem`.
"""

from stratopt.refine.nlp import ShootingNLP, clear_cache, get_nlp, rk4_interval
from stratopt.refine.options import (
    INITIAL_GUESSES,
    CostTerm,
    RefineInputError,
    RefinementOptions,
)
from stratopt.refine.problem import PathConstraint, PathRow, ShootingStructure, build_structure
from stratopt.refine.refine import (
    WALL_CLOCK_KEYS,
    RefineResult,
    effort,
    refine,
    stratum_sequence,
)

__all__ = [
    "INITIAL_GUESSES",
    "WALL_CLOCK_KEYS",
    "CostTerm",
    "PathConstraint",
    "PathRow",
    "RefineInputError",
    "RefineResult",
    "RefinementOptions",
    "ShootingNLP",
    "ShootingStructure",
    "build_structure",
    "clear_cache",
    "effort",
    "get_nlp",
    "refine",
    "rk4_interval",
    "stratum_sequence",
]
