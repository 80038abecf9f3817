"""The minimum-time motion problem of a plan: phases, end points, contact rows and limits.

A plan's segments are grouped into *phases*: maximal runs of consecutive segments on one stratum,
cut where a described point is reached. Phase ``p`` runs on stratum ``S_p`` for a free duration
``T_p``. The motion model (docs/mathematics.md, "The timed motion"):

* ``x' = f_{S_p}(x, u)`` on phase ``p``, ``x(0) = x0``;
* the inputs ``u(t)`` are continuous and piecewise linear in time; an input that does not act on
  ``S_p`` is 0 throughout phase ``p`` (so it is 0 at both ends of the phase);
* ``u(0) = 0`` and ``u(T) = 0``: the motion starts and ends at rest, and rests nowhere else
  unless an input must vanish at a switch (it does not act on one side);
* ``|u_j(t)| <= vmax_j`` and ``|u_j'(t)| <= amax_j`` everywhere;
* the described points are met at the end of their phase (the components a contact of that
  phase already fixes are left out, as in the refinement);
* contact events: ``phi_c(x) = 0`` at the switch into a phase where contact ``c`` is made;
  held contacts whose level the stratum's dynamics do not keep constant: ``phi_c = 0`` along
  the phase; free contacts: ``phi_c >= 0`` (no penetration);
* lift clearance: in every air run of a contact (phases where ``c`` is free, between two phases
  where it holds), ``phi_c >= h`` at the middle (in time) of the run's middle phase, ``h`` the
  highest level the plan itself reaches in that run (the gait's lift height), so that a leg is
  lifted as high as the plan lifts it instead of being dragged along the ground.

Minimise ``T = sum_p T_p``. The problem is stated here, independently of how it is discretised:
:mod:`stratopt.motion.shooting` solves it by multiple shooting on a few intervals per phase,
:mod:`stratopt.motion.reference` by a dense collocation (the reference optimum).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stratopt.errors import StratoptError
from stratopt.plan import Segment
from stratopt.refine.problem import (
    PathConstraint,
    WaypointLike,
    air_runs,
    fixed_component,
    preserved_exactly,
)
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.limits import Limits

CLEARANCE_MIN = 1e-9
"""A plan's air run whose highest level is below this is not lifted: no clearance row."""


class MotionInputError(StratoptError):
    """A plan, start or limits that do not describe a minimum-time motion problem."""


@dataclass(frozen=True)
class Phase:
    """Plan segments ``[first, last)`` on ``stratum``, run as one phase of free duration.

    Attributes
    ----------
    stratum : str
    active : tuple of int
        The inputs acting on the stratum (the others are 0 in the phase).
    first, last : int
        The plan's segments of the phase.
    plan_duration : float
        Their total duration in the plan.
    """

    stratum: str
    active: tuple[int, ...]
    first: int
    last: int
    plan_duration: float


@dataclass(frozen=True)
class MotionGoal:
    """``x[components] = values`` at the end of phase ``phase`` (described point ``waypoint``)."""

    waypoint: int
    phase: int
    components: tuple[int, ...]
    values: tuple[float, ...]


@dataclass(frozen=True)
class ContactRow:
    """A level row on phase ``phase``: ``phi_contact = 0`` (``event`` at the phase's start,
    ``held`` along it) or ``phi_contact >= 0`` (``free``, along it)."""

    phase: int
    contact: str
    kind: str


@dataclass(frozen=True)
class Clearance:
    """``phi_contact >= height`` at the middle (in time) of phase ``phase``."""

    phase: int
    contact: str
    height: float


@dataclass(frozen=True)
class MotionProblem:
    """A minimum-time motion problem (module docstring), numbers included.

    Attributes
    ----------
    system : StratifiedSystem
    x0 : ndarray (n,)
    phases : tuple of Phase
    goals : tuple of MotionGoal
    contact_rows : tuple of ContactRow
    clearances : tuple of Clearance
    vmax, amax : ndarray (m,)
        Per input bounds on ``|u_j|`` and ``|u_j'|``; ``inf`` where unbounded.
    segments : tuple of Segment
        The plan the problem comes from (the warm start).
    path_constraints : tuple of PathConstraint
        The user's state bounds and obstacles, ``max_k q_k(x) >= lower`` along the whole motion
        (:class:`stratopt.refine.problem.PathConstraint`; its ``segments`` are ignored).
    input_lower, input_upper : ndarray (m,)
        The user's input bounds ``lo_j <= u_j <= hi_j`` (``-inf``/``inf`` where none), within
        the velocity limits.
    """

    system: StratifiedSystem
    x0: np.ndarray
    phases: tuple[Phase, ...]
    goals: tuple[MotionGoal, ...]
    contact_rows: tuple[ContactRow, ...]
    clearances: tuple[Clearance, ...]
    vmax: np.ndarray
    amax: np.ndarray
    segments: tuple[Segment, ...]
    path_constraints: tuple[PathConstraint, ...] = ()
    input_lower: np.ndarray | None = None
    input_upper: np.ndarray | None = None

    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` per input: the velocity limits intersected with the user's bounds."""
        lo, hi = -self.vmax, self.vmax.copy()
        if self.input_lower is not None:
            lo = np.maximum(lo, self.input_lower)
        if self.input_upper is not None:
            hi = np.minimum(hi, self.input_upper)
        return lo, hi

    @property
    def n_phases(self) -> int:
        return len(self.phases)

    def goal_states(self) -> list[np.ndarray]:
        """Per goal the full target (NaN where a component is left free)."""
        out = []
        for goal in self.goals:
            x = np.full(self.system.n, np.nan)
            x[list(goal.components)] = goal.values
            out.append(x)
        return out

    def inactive_at_switch(self, p: int) -> np.ndarray:
        """Inputs that must be 0 at the switch from phase ``p - 1`` into ``p`` (not acting on
        one side); at ``p = 0`` and ``p = n_phases`` (the ends) every input is 0."""
        m = len(self.system.inputs)
        if p == 0 or p == self.n_phases:
            return np.ones(m, dtype=bool)
        both = set(self.phases[p - 1].active) & set(self.phases[p].active)
        return np.array([j not in both for j in range(m)], dtype=bool)


def _phases(system: StratifiedSystem, segments: Sequence[Segment], cuts: set[int]) -> list[Phase]:
    out: list[Phase] = []
    start = 0
    for k in range(1, len(segments) + 1):
        if k == len(segments) or segments[k].stratum != segments[start].stratum or k in cuts:
            stratum = segments[start].stratum
            out.append(
                Phase(
                    stratum,
                    tuple(system.strata[stratum].active_inputs()),
                    start,
                    k,
                    float(sum(s.duration for s in segments[start:k])),
                )
            )
            start = k
    return out


def _limits(system: StratifiedSystem, limits: Limits, phases: Sequence[Phase]):
    names = list(system.input_names)
    if limits.state_velocity or limits.state_acceleration:
        raise MotionInputError(
            f"{limits.source}: the minimum-time motion takes limits on the inputs (velocity, "
            "acceleration); state limits are not supported by it: retime with TOPPRA instead "
            "(timing: {motion: segments})"
        )
    vmax = np.array([limits.velocity.get(n, np.inf) for n in names], dtype=float)
    amax = np.array([limits.acceleration.get(n, np.inf) for n in names], dtype=float)
    acting = sorted({j for ph in phases for j in ph.active})
    free = [names[j] for j in acting if not np.isfinite(vmax[j]) and not np.isfinite(amax[j])]
    if free:
        raise MotionInputError(
            f"{limits.source}: the minimum-time motion needs a velocity or an acceleration limit "
            f"on every acting input; {', '.join(free)} has none (its motion would take no time)"
        )
    return vmax, amax


def motion_problem(
    system: StratifiedSystem,
    segments: Sequence[Segment],
    x0: Sequence[float],
    waypoints: Sequence[WaypointLike],
    limits: Limits,
    boundary_states: np.ndarray | None = None,
    path_constraints: Sequence[PathConstraint] = (),
    input_bounds: dict[str, tuple[float, float]] | None = None,
) -> MotionProblem:
    """The :class:`MotionProblem` of a plan (module docstring).

    Parameters
    ----------
    system : StratifiedSystem
    segments : sequence of Segment
        The plan (constant-input segments; its stratum sequence is kept).
    x0 : sequence of float
    waypoints : sequence of waypoints
        Those of kind ``described`` are the end points.
    limits : Limits
    boundary_states : ndarray (len(segments) + 1, n), optional
        The plan's re-simulated states at its segment boundaries (for the clearance heights);
        simulated here when not given.
    path_constraints : sequence of PathConstraint, optional
        State bounds and obstacles held along the motion.
    input_bounds : mapping input name -> (lo, hi), optional
        Bounds on the inputs besides the velocity limits; ``lo <= 0 <= hi`` (the motion rests).

    Raises
    ------
    MotionInputError
        An empty plan, a ramp segment (already a timed motion), no described point, or limits
        that leave an acting input unbounded.
    """
    if not segments:
        raise MotionInputError("motion: the plan has no segments")
    if any(s.is_ramp for s in segments):
        raise MotionInputError("motion: the plan is already a timed motion (ramp segments)")
    n = system.n
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise MotionInputError(f"motion: x0 must be {n} finite numbers")
    described = [(i, w) for i, w in enumerate(waypoints) if w.kind == "described"]
    if not described:
        raise MotionInputError("motion: no described waypoint to meet")
    cuts = {int(w.segment_end) for _, w in described}
    phases = _phases(system, segments, cuts)
    vmax, amax = _limits(system, limits, phases)
    if boundary_states is None:
        from stratopt.simulate import HybridSimulator

        # SciPy's DOP853 (the reference integrator): the warm start of the motion's NLP, whose
        # IPOPT path amplifies rounding-level changes of these states
        boundary_states = (
            HybridSimulator(system, integrator="scipy")
            .run(x0, segments, check=False)
            .boundary_states
        )
    ends = {ph.last: p for p, ph in enumerate(phases)}
    C = [system.strata[ph.stratum].contacts for ph in phases]
    rows: list[ContactRow] = []
    for p, ph in enumerate(phases):
        for c in sorted(C[p] - (C[p - 1] if p else C[p])):
            rows.append(ContactRow(p, c, "event"))
        for c in sorted(C[p]):
            if not preserved_exactly(system, ph.stratum, c):
                rows.append(ContactRow(p, c, "held"))
        for c in sorted(set(system.contacts) - C[p]):
            rows.append(ContactRow(p, c, "free"))
    goals = []
    for i, w in described:
        p = ends[int(w.segment_end)]
        fixed = {}
        for c in C[p]:
            fc = fixed_component(system, c)
            if fc is not None:
                fixed[fc[0]] = fc[1]
        comps = tuple(j for j in range(n) if j not in fixed)
        goals.append(MotionGoal(i, p, comps, tuple(float(w.state[j]) for j in comps)))
    clearances = _clearances(system, phases, C, boundary_states)
    m = len(system.inputs)
    lower, upper = np.full(m, -np.inf), np.full(m, np.inf)
    for name, (lo, hi) in (input_bounds or {}).items():
        if name not in system.input_names:
            raise MotionInputError(f"motion: input bound on {name!r}, which is not an input")
        if not lo <= 0.0 <= hi:
            raise MotionInputError(
                f"motion: the input bound {lo:g} <= {name} <= {hi:g} excludes 0: the motion "
                "starts and ends at rest"
            )
        j = list(system.input_names).index(name)
        lower[j], upper[j] = float(lo), float(hi)
    return MotionProblem(
        system=system,
        x0=x0,
        phases=tuple(phases),
        goals=tuple(goals),
        contact_rows=tuple(rows),
        clearances=tuple(clearances),
        vmax=vmax,
        amax=amax,
        segments=tuple(segments),
        path_constraints=tuple(path_constraints),
        input_lower=lower,
        input_upper=upper,
    )


def _clearances(
    system: StratifiedSystem,
    phases: Sequence[Phase],
    C: Sequence[frozenset[str]],
    boundary_states: np.ndarray,
) -> list[Clearance]:
    """One :class:`Clearance` per air run of a contact the plan lifts (module docstring)."""
    out = []
    for c in system.contacts:
        for start, p in air_runs(C, c):
            a, b = phases[start].first, phases[p - 1].last
            height = max(system.levels(x)[c] for x in boundary_states[a : b + 1])
            if height > CLEARANCE_MIN:
                out.append(Clearance(start + (p - start) // 2, c, float(height)))
    return out
