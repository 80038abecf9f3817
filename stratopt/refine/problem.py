"""The shape of a refinement problem: a fixed stratum sequence cut into shooting intervals.

A plan of K segments ``(S_k, T_k, u_k)`` becomes K * N shooting intervals (N =
``intervals_per_segment``). Nodes are numbered globally: node ``kN + j`` (j = 0..N) is the state
after j intervals of segment k, so the end of segment k is the start of segment k + 1 and a
waypoint reached after ``segment_end = e`` segments sits at node ``eN``. Node 0 is the start
``x0`` (a parameter, not a variable).

Which constraints the stratum sequence needs (and which it must *not* repeat, since repeated
equality constraints make the constraint Jacobian rank deficient and IPOPT's restoration phase
struggles):

* **contact events**: for every contact c made at the switch into segment k
  (``c in C_k \\ C_{k-1}``), ``phi_c(X_{kN}) = 0``;
* **held contacts**: when ``phi_c`` is affine in x and its rate ``dphi_c . f_{S_k}(x, u)``
  vanishes identically, RK4 keeps ``phi_c`` constant exactly (every stage derivative has zero
  rate), so nothing more is imposed; otherwise ``phi_c(X_{kN+j}) = 0`` for j = 1..N;
* **free contacts**: ``phi_c(X_{kN+j}) >= 0`` for c not in ``C_k`` at j = 1..N-1, and at j = N
  unless c is made at the next switch (there the event equality holds instead);
* **lift clearance** (optional): ``phi_c >= clearance`` at the middle node of every air phase of c
  (a maximal run of segments with c free, between segments where c holds);
* **end points**: ``X_{e_i N} = g_i`` for the constrained waypoints, *except* the components a
  contact constraint already fixes at that node (a contact whose level is ``s - const`` for a
  state s fixes s; the goal must agree, which is checked before solving);
* **path constraints** (optional, :class:`PathConstraint`): ``max_k q_k(X_node) >= lower`` at
  the nodes ``kN + j`` (j = 1..N) of the segments it applies to, for example an obstacle
  clearance (outside a convex obstacle ``{o_k >= 0}`` means ``max_k (-o_k) >= 0``) or a limit
  ``g(x) >= 0`` (one piece). The maximum of several pieces is a disjunction; the NLP imposes the
  piece that is largest at the warm start, ``q_{k*}(X_node) >= lower``, which implies the
  constraint (a conservative, smooth restriction, like fixing the stratum sequence). Nodes with
  an end point are skipped (the state is fixed there), and so is the last node of a segment when
  the constraint does not apply on the next one (a finger landing: the contact equality holds
  there), and segments of zero duration (their nodes repeat their start).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import sympy as sp

from stratopt.plan import Segment
from stratopt.refine.options import CONTACT_CHECK_TOLERANCE, RefineInputError, RefinementOptions
from stratopt.systems.fields import simplify_bounded
from stratopt.systems.strata import StratifiedSystem


class WaypointLike(Protocol):
    """What the refinement reads from a waypoint (``stratopt.plan.PlanWaypoint``)."""

    state: Sequence[float]
    kind: str
    segment_end: int


@dataclass(frozen=True)
class GoalConstraint:
    """Equality ``X[node, components] = goal[components]`` for one constrained waypoint."""

    waypoint: int
    node: int
    components: tuple[int, ...]
    fixed: tuple[tuple[int, str, float], ...]
    """(state index, contact, value the contact forces on it) for the dropped components."""


@dataclass(frozen=True)
class LevelRow:
    """A level-function constraint ``phi_contact(X[node])`` with its kind.

    ``kind`` is "event" or "held" (equality 0) or "free" (``>= 0``, or ``>= clearance`` when
    ``clearance`` is true).
    """

    node: int
    contact: str
    kind: str
    clearance: bool = False


@dataclass(frozen=True)
class PathConstraint:
    """``max_k pieces[k](x) >= lower`` on the nodes of ``segments`` (see the module docstring).

    Attributes
    ----------
    name : str
        Shown in messages (``"clearance finger 2 / stair"``).
    pieces : tuple of sympy expressions
        Smooth functions of the states (and the system's parameters).
    segments : frozenset of int or None
        Indices of the plan segments it applies to; None means all of them.
    lower : float
    """

    name: str
    pieces: tuple[sp.Expr, ...]
    segments: frozenset[int] | None = None
    lower: float = 0.0


@dataclass(frozen=True)
class PathRow:
    """Path constraint ``constraint`` (an index) imposed at ``node``."""

    node: int
    constraint: int


@dataclass(frozen=True)
class ShootingStructure:
    """Everything about a refinement NLP that does not depend on numbers.

    Attributes
    ----------
    strata : tuple of str
        ``S_k`` per segment.
    active : dict stratum -> tuple of int
        Inputs that act on each stratum (the others are fixed to 0 there, so not variables).
    substeps : tuple of int
        RK4 substeps ``M_k`` per interval of segment k.
    intervals : int
        N.
    goals : tuple of GoalConstraint
    rows : tuple of LevelRow
    free_durations : bool
    """

    strata: tuple[str, ...]
    active: dict[str, tuple[int, ...]]
    substeps: tuple[int, ...]
    intervals: int
    goals: tuple[GoalConstraint, ...]
    rows: tuple[LevelRow, ...]
    free_durations: bool
    path_rows: tuple[PathRow, ...] = ()
    path_constraints: tuple[PathConstraint, ...] = ()
    held: tuple[tuple[int, int], ...] = ()
    """Segment ranges ``[a, b)`` whose total duration is held (free durations, ``hold_time``):
    one per constrained point, from the previous constrained point (or the start)."""
    objective: str = "closeness"
    """The objective's name (the time objective adds variables and rows)."""
    time_bounds: tuple[tuple[float, float], ...] = ()
    """Per input ``(1 / vmax_j, 1 / amax_j)`` (0 where unbounded) for the time objective."""

    @property
    def n_segments(self) -> int:
        return len(self.strata)

    @property
    def n_nodes(self) -> int:
        return self.n_segments * self.intervals + 1

    def key(self, options: RefinementOptions, parametric_substeps: bool = False) -> tuple:
        """Cache key of the built solver.

        With ``parametric_substeps`` (an NLP whose RK4 substeps are parameters: the ``blocks``
        graph of :class:`stratopt.refine.nlp.ShootingNLP`) the key holds the substep levels the
        NLP can select (:func:`substep_levels`) instead of each segment's substeps, so plans of
        one stratum sequence whose durations ask for other substeps share one NLP.
        """
        return (
            self.strata,
            substep_levels(self.substeps, options) if parametric_substeps else self.substeps,
            self.intervals,
            self.goals,
            self.rows,
            self.free_durations,
            self.path_rows,
            tuple((c.pieces, c.lower) for c in self.path_constraints),
            self.held,
            self.objective,
            self.time_bounds,
            options.structural_key(),
        )


def preserved_exactly(system: StratifiedSystem, stratum: str, contact: str) -> bool:
    """True when RK4 on ``stratum`` keeps ``phi_contact`` constant exactly.

    That holds when the level is affine in the state and ``dphi . f(x, u)`` vanishes identically.
    A symbolic fact of the model: memoised on the system (table ``exact_levels``, saved with the
    model cache), so that a refinement does not repeat SymPy's differentiation per call.
    """
    return system.memoised(
        "exact_levels", (stratum, contact), lambda: _level_rate_vanishes(system, stratum, contact)
    )


def _level_rate_vanishes(system: StratifiedSystem, stratum: str, contact: str) -> bool:
    """:func:`preserved_exactly` computed: an affine level whose rate along ``stratum`` is 0."""
    level = system.substituted(system.contacts[contact].level)
    x = sp.Matrix(system.states)
    grad = sp.Matrix([level]).jacobian(x)
    if any(simplify_bounded(g.diff(s)) != 0 for g in grad for s in system.states):
        return False
    rate = simplify_bounded((grad * system.substituted(system.strata[stratum].dynamics))[0])
    return rate == 0


_FIXED_COMPONENTS: weakref.WeakKeyDictionary[StratifiedSystem, dict[str, tuple | None]] = (
    weakref.WeakKeyDictionary()
)
"""Per system, :func:`fixed_component` of each contact (a symbolic fact: SymPy once per contact,
not per refinement)."""


def fixed_component(system: StratifiedSystem, contact: str) -> tuple[int, float] | None:
    """``(i, v)`` when ``phi_contact = 0`` means exactly ``x_i = v``; else None (memoised per
    system)."""
    per_system = _FIXED_COMPONENTS.setdefault(system, {})
    if contact not in per_system:
        per_system[contact] = _fixed_component(system, contact)
    return per_system[contact]


def _fixed_component(system: StratifiedSystem, contact: str) -> tuple[int, float] | None:
    """:func:`fixed_component` computed."""
    level = sp.expand(system.substituted(system.contacts[contact].level))
    present = [i for i, s in enumerate(system.states) if level.has(s)]
    if len(present) != 1:
        return None
    s = system.states[present[0]]
    slope = sp.diff(level, s)
    if slope.free_symbols or sp.diff(level, s, 2) != 0 or slope == 0:
        return None
    value = -level.subs(s, 0) / slope
    if value.free_symbols:
        return None
    return present[0], float(value)


def substeps_for(
    durations: Sequence[float],
    options: RefinementOptions,
    caps: Sequence[float] | None = None,
) -> tuple[int, ...]:
    """RK4 substeps per interval: ``2^ceil(log2(T_max / (N h_max)))``, clipped.

    ``T_max = hi T_k`` for free durations (``T_k`` fixed), at most ``caps[k]`` when given (the
    held time of the segment's group: no segment can last longer).
    """
    n = options.intervals_per_segment
    hi = options.duration_bounds[1] if options.durations == "free" else 1.0
    out = []
    for k, T in enumerate(durations):
        longest = T * hi if caps is None else min(T * hi, caps[k])
        ratio = longest / (n * options.max_step)  # may be huge (a max_step of 1e-300)
        need = int(min(max(1.0, np.ceil(ratio - 1e-12)), options.max_substeps))
        m = 1 << int(np.ceil(np.log2(need)))
        out.append(int(min(max(m, options.min_substeps), options.max_substeps)))
    return tuple(out)


LEVEL_CAP_BASE = 4
"""The substep levels of an NLP with parametric substeps reach the smallest power of this base
that is at least the plan's largest substeps (:func:`substep_levels`): plans whose largest
substeps differ a little share one NLP, and a system builds its switched blocks for a few caps."""


def substep_levels(substeps: Sequence[int], options: RefinementOptions) -> tuple[int, ...]:
    """The substep counts an NLP with parametric substeps selects from: every value
    :func:`substeps_for` can return (``2^j`` clipped to ``[min_substeps, max_substeps]``) up to
    a cap, in increasing order: the cap is the smallest power of :data:`LEVEL_CAP_BASE` at least
    the largest of ``substeps`` (at most ``max_substeps``), so each of ``substeps`` is a level."""
    top = max(substeps, default=options.min_substeps)
    cap = 1
    while cap < top:
        cap *= LEVEL_CAP_BASE
    cap = min(cap, options.max_substeps)
    levels = {int(min(max(1 << j, options.min_substeps), options.max_substeps)) for j in range(64)}
    out = tuple(sorted(v for v in levels if v <= max(cap, top)))
    missing = sorted(set(substeps) - set(out))
    if missing:
        raise ValueError(f"substeps {missing} are not levels of substeps_for ({out})")
    return out


def _segments_valid(system: StratifiedSystem, segments: Sequence[Segment]) -> bool:
    """Whether every segment passes :func:`validate_request`'s per-segment checks (known
    stratum, ``m`` finite inputs, a finite duration >= 0, no ramp), checked at once."""
    m = len(system.inputs)
    if any(
        seg.stratum not in system.strata or seg.u_end is not None or len(seg.u) != m
        for seg in segments
    ):
        return False
    durations = np.array([seg.duration for seg in segments], dtype=float)
    inputs = np.array([seg.u for seg in segments], dtype=float)
    return bool(
        np.all(np.isfinite(durations)) and np.all(durations >= 0) and np.all(np.isfinite(inputs))
    )


def validate_request(
    system: StratifiedSystem,
    segments: Sequence[Segment],
    x0: Sequence[float],
    waypoints: Sequence[WaypointLike],
) -> None:
    """Raise :class:`RefineInputError` for requests that cannot describe a refinement."""
    n, m = system.n, len(system.inputs)
    if len(segments) == 0:
        raise RefineInputError("refine: the plan has no segments")
    if len(x0) != n:
        raise RefineInputError(f"refine: x0 has {len(x0)} values, expected {n} (states)")
    if not np.all(np.isfinite(np.asarray(x0, dtype=float))):
        raise RefineInputError("refine: x0 contains NaN or infinite values")
    # the per-segment checks below only name what fails
    checked = () if _segments_valid(system, segments) else segments
    for k, seg in enumerate(checked):
        if seg.stratum not in system.strata:
            raise RefineInputError(
                f"refine: segments[{k}].stratum {seg.stratum!r} is not a stratum of "
                f"{system.name} (strata: {', '.join(system.strata)})"
            )
        if len(seg.u) != m:
            raise RefineInputError(
                f"refine: segments[{k}].u has {len(seg.u)} values, expected {m} (inputs)"
            )
        if not np.isfinite(seg.duration) or seg.duration < 0:
            raise RefineInputError(
                f"refine: segments[{k}].duration = {seg.duration!r}; expected a finite number >= 0"
            )
        if not np.all(np.isfinite(np.asarray(seg.u, dtype=float))):
            raise RefineInputError(f"refine: segments[{k}].u contains NaN or infinite values")
        if seg.is_ramp:
            raise RefineInputError(
                f"refine: segments[{k}] is a ramp (a timed motion); the refinement takes a plan "
                "of constant-input segments"
            )
    described = [w for w in waypoints if w.kind == "described"]
    if not described:
        raise RefineInputError("refine: no described waypoint to meet")
    for i, w in enumerate(waypoints):
        if len(w.state) != n:
            raise RefineInputError(
                f"refine: waypoints[{i}].state has {len(w.state)} values, expected {n}"
            )
        if not 1 <= int(w.segment_end) <= len(segments):
            raise RefineInputError(
                f"refine: waypoints[{i}].segment_end = {w.segment_end}; expected 1..{len(segments)}"
                " (the number of segments executed when the point is reached)"
            )
    first = system.strata[segments[0].stratum].contacts
    levels = system.levels(np.asarray(x0, dtype=float))
    for c in sorted(first):
        if abs(levels[c]) > CONTACT_CHECK_TOLERANCE:
            raise RefineInputError(
                f"refine: the first segment runs on {segments[0].stratum}, where contact {c} "
                f"holds, but phi_{c}(x0) = {levels[c]:.3g}"
            )


def validate_path_constraints(
    system: StratifiedSystem, constraints: Sequence[PathConstraint], n_segments: int
) -> None:
    """Raise :class:`RefineInputError` for path constraints the NLP cannot impose."""
    known = set(system.states) | set(system.parameters)
    for i, c in enumerate(constraints):
        if not isinstance(c, PathConstraint):
            raise RefineInputError(f"refine: path_constraints[{i}] is not a PathConstraint")
        if not c.pieces:
            raise RefineInputError(f"refine: path constraint {c.name!r} has no pieces")
        for q in c.pieces:
            extra = sp.sympify(q).free_symbols - known
            if extra:
                raise RefineInputError(
                    f"refine: path constraint {c.name!r} uses {sorted(map(str, extra))}, which "
                    f"are neither states nor parameters of {system.name}"
                )
        if not np.isfinite(c.lower):
            raise RefineInputError(f"refine: path constraint {c.name!r}: lower must be finite")
        bad = sorted(k for k in (c.segments or ()) if not 0 <= k < n_segments)
        if bad:
            raise RefineInputError(
                f"refine: path constraint {c.name!r} names segments {bad[:5]} outside "
                f"0..{n_segments - 1}"
            )


def _path_rows(
    constraints: Sequence[PathConstraint],
    durations: Sequence[float],
    goal_nodes: set[int],
    N: int,
) -> tuple[PathRow, ...]:
    """Nodes of every path constraint (module docstring)."""
    K = len(durations)
    rows = []
    for ci, c in enumerate(constraints):
        where = set(range(K)) if c.segments is None else set(c.segments)
        for k in sorted(where):
            if durations[k] <= 0:
                continue
            for j in range(1, N + 1):
                node = k * N + j
                if j == N and k + 1 < K and (k + 1) not in where:
                    continue
                if node in goal_nodes:
                    continue
                rows.append(PathRow(node, ci))
    return tuple(rows)


def build_structure(
    system: StratifiedSystem,
    segments: Sequence[Segment],
    waypoints: Sequence[WaypointLike],
    options: RefinementOptions,
    path_constraints: Sequence[PathConstraint] = (),
) -> ShootingStructure:
    """Derive the :class:`ShootingStructure` of a plan (see the module docstring)."""
    N = options.intervals_per_segment
    strata = tuple(s.stratum for s in segments)
    K = len(strata)
    C = [system.strata[s].contacts for s in strata]
    active = {s: tuple(system.strata[s].active_inputs()) for s in set(strata)}
    preserved = {
        (s, c): preserved_exactly(system, s, c)
        for s in set(strata)
        for c in system.strata[s].contacts
    }
    rows: list[LevelRow] = []
    enforced_at: dict[int, set[str]] = {}

    def add(node: int, contact: str, kind: str) -> None:
        rows.append(LevelRow(node, contact, kind))
        if kind != "free":
            enforced_at.setdefault(node, set()).add(contact)

    for k in range(K):
        base = k * N
        new = C[k] - C[k - 1] if k > 0 else frozenset()
        for c in sorted(new):
            add(base, c, "event")
        for c in sorted(C[k]):
            if preserved[(strata[k], c)]:
                for j in range(1, N + 1):
                    enforced_at.setdefault(base + j, set()).add(c)
            else:
                for j in range(1, N + 1):
                    add(base + j, c, "held")
        if not options.free_contact_rows:
            continue
        for c in sorted(set(system.contacts) - C[k]):
            made_next = k + 1 < K and c in C[k + 1]
            for j in range(1, N + (0 if made_next else 1)):
                add(base + j, c, "free")
    if options.lift_clearance is not None:
        rows = _mark_clearance(rows, C, system, N)

    constrained = [i for i, w in enumerate(waypoints) if w.kind == "described"]
    if options.endpoints == "final":
        constrained = constrained[-1:]
    goals = []
    for i in constrained:
        node = int(waypoints[i].segment_end) * N
        fixed = []
        for c in sorted(enforced_at.get(node, ())):
            fc = fixed_component(system, c)
            if fc is not None:
                fixed.append((fc[0], c, fc[1]))
        dropped = {f[0] for f in fixed}
        comps = tuple(j for j in range(system.n) if j not in dropped)
        goals.append(GoalConstraint(i, node, comps, tuple(fixed)))
    durations = [s.duration for s in segments]
    path_rows = _path_rows(path_constraints, durations, {g.node for g in goals}, N)
    held: list[tuple[int, int]] = []
    caps = None
    if options.holds_time:
        start = 0
        caps = list(durations)
        for goal in goals:
            end = goal.node // N
            if end > start:
                held.append((start, end))
                total = float(sum(durations[start:end]))
                caps[start:end] = [total] * (end - start)
            start = end
    time_bounds: tuple[tuple[float, float], ...] = ()
    if options.objective == "time":
        time_bounds = _time_bounds(system, strata, active, options)
    return ShootingStructure(
        strata=strata,
        active=active,
        substeps=substeps_for(durations, options, caps),
        intervals=N,
        goals=tuple(goals),
        rows=tuple(rows),
        free_durations=options.durations == "free",
        path_rows=path_rows,
        path_constraints=tuple(path_constraints),
        held=tuple(held),
        objective=options.objective,
        time_bounds=time_bounds,
    )


def _time_bounds(
    system: StratifiedSystem,
    strata: Sequence[str],
    active: dict[str, tuple[int, ...]],
    options: RefinementOptions,
) -> tuple[tuple[float, float], ...]:
    """``(1 / vmax_j, 1 / amax_j)`` per input; every acting input must have a limit."""
    _, vel, acc = options.time_limits()
    names = list(system.input_names)
    unknown = sorted((set(vel) | set(acc)) - set(names))
    if unknown:
        raise RefineInputError(
            f"refine: limits name {unknown}, which are not inputs of {system.name} "
            f"(inputs: {', '.join(names)})"
        )
    acting = sorted({j for s in strata for j in active[s]})
    free = [names[j] for j in acting if names[j] not in vel and names[j] not in acc]
    if free:
        raise RefineInputError(
            f"refine: objective 'time' needs a velocity or acceleration limit on every acting "
            f"input; {', '.join(free)} has none (its motion would take no time)"
        )
    return tuple(
        (1.0 / vel[n] if n in vel else 0.0, 1.0 / acc[n] if n in acc else 0.0) for n in names
    )


def air_runs(C: Sequence[frozenset[str]], contact: str) -> list[tuple[int, int]]:
    """``[start, end)`` of every air run of ``contact`` in the contact sets ``C`` (per segment or
    phase): a maximal run where it is free, between two where it holds (not at either end)."""
    runs = []
    K = len(C)
    k = 0
    while k < K:
        if contact in C[k]:
            k += 1
            continue
        start = k
        while k < K and contact not in C[k]:
            k += 1
        if start > 0 and k < K:
            runs.append((start, k))
    return runs


def _mark_clearance(
    rows: list[LevelRow], C: list[frozenset[str]], system: StratifiedSystem, N: int
) -> list[LevelRow]:
    """Flag the free row at the middle node of every air phase (c free between two holds)."""
    index = {(r.node, r.contact): i for i, r in enumerate(rows) if r.kind == "free"}
    out = list(rows)
    for c in system.contacts:
        for start, k in air_runs(C, c):
            nodes = [n for n in range(start * N + 1, k * N) if (n, c) in index]
            if nodes:
                i = index[(nodes[len(nodes) // 2], c)]
                out[i] = LevelRow(out[i].node, c, "free", clearance=True)
    return out
