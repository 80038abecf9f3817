"""The user's world: state bounds, input bounds, path constraints and extra cost terms.

A :class:`ConstraintSet` holds what a run config's ``constraints:`` section (or the Python API's
``constraints=``) says, with its expressions already parsed (by the whitelisted parser of
:mod:`stratopt.expr`, in :mod:`stratopt.config.constraints`); a :class:`CostTerm` is one entry of
``refine.cost``. With ``x`` the states, ``u`` the inputs:

State bounds ``lo_i <= x_i <= hi_i``
    Two path constraints ``x_i - lo_i >= 0`` (named ``"x_i >= lo_i"``) and ``hi_i - x_i >= 0``
    (``"x_i <= hi_i"``), one per finite side.
Input bounds ``lo_j <= u_j <= hi_j``
    Bounds of the NLP's input variables: ``lo_j <= U_{k,i,j} <= hi_j`` for every interval i of
    every segment k where input j acts (:meth:`ShootingNLP.bounds
    <stratopt.refine.nlp.ShootingNLP.bounds>`).
Path constraints ``g_c(x) >= 0``
    (``max_p g_{c,p}(x) >= 0`` for several pieces, a disjunction such as the outside of a convex
    polygon). In the NLP: ``g_c(X_node) >= margin_c`` at every shooting node but the start and
    the end points (:class:`~stratopt.refine.problem.PathConstraint` with ``lower = margin_c``).
Cost terms ``w_c ∫ c(x, u) dt``
    Added to the named objective, at the nodes by the trapezoid rule on every interval
    ``i = [t_i, t_i + dt_i]`` with its constant input ``U_i``:
    ``w_c sum_i dt_i (c(X_i, U_i) + c(X_{i+1}, U_i)) / 2``.

The **dense check** (:func:`check_constraints`) runs on the independent re-simulation
(:class:`~stratopt.simulate.HybridSimulation`, DOP853), not on the NLP's RK4 nodes: on each
segment k of duration ``T_k > 0`` at ``S >= DENSE_SAMPLES_PER_SEGMENT`` equally spaced local
times ``tau_s = s T_k / (S - 1)`` (both ends included), from the integrator's dense output,

* a state-bound or path sample is a violation where ``g_c(x(t_k + tau_s)) < -CHECK_TOLERANCE``
  (the margin is not checked: it is the NLP's safety distance, the user's constraint is
  ``g >= 0``);
* an input bound is violated on segment k where ``u_{k,j} < lo_j - CHECK_TOLERANCE`` or
  ``u_{k,j} > hi_j + CHECK_TOLERANCE`` (inputs are constant on a segment);
* the cost terms are integrated by the trapezoid rule on the same samples.

Every violating sample is counted per constraint; nothing is dropped.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from stratopt.errors import StratoptError
from stratopt.plan import Segment
from stratopt.refine.options import CostTerm
from stratopt.refine.problem import PathConstraint
from stratopt.simulate import HybridSimulation, HybridSimulator
from stratopt.systems.compile import to_numpy
from stratopt.systems.strata import StratifiedSystem

DENSE_SAMPLES_PER_SEGMENT = 50
"""Samples per plan segment of the dense check (both ends included)."""
CHECK_TOLERANCE = 1e-9
"""A constraint value below ``-CHECK_TOLERANCE`` (in the constraint's own units) is a violation;
the re-simulation (DOP853, rtol 1e-12) and the NLP's RK4 agree far below it on the committed
runs."""
MAX_REPORTED = 5
"""Violations listed one by one per constraint (all of them are counted)."""
MAX_TIGHTENINGS = 3
"""Re-solves of :func:`refine_within` after a dense check that found a violation between nodes."""
TIGHTENING_FACTOR = 2.0
"""A constraint violated between nodes by ``v`` gets its node bound raised by this times ``v``."""

KIND_STATE = "state_bound"
KIND_INPUT = "input_bound"
KIND_PATH = "path"

__all__ = [
    "CHECK_TOLERANCE",
    "DENSE_SAMPLES_PER_SEGMENT",
    "Bound",
    "ConstraintCheck",
    "ConstraintError",
    "ConstraintSet",
    "CostTerm",
    "PathSpec",
    "Violation",
    "check_constraints",
    "check_start_and_goals",
]


class ConstraintError(StratoptError):
    """A constraint set that cannot hold: the start or a goal violates a constraint, bounds that
    exclude every value, or names that are no states or inputs. Exit code 2 (bad input)."""


@dataclass(frozen=True)
class Bound:
    """``lower <= value <= upper`` on a named state or input (``-inf``/``inf``: no bound)."""

    name: str
    lower: float = -math.inf
    upper: float = math.inf

    def describe(self) -> str:
        """``"|phi| <= 1.2"``, ``"-1 <= phi <= 1.2"``, ``"phi <= 1.2"``."""
        if self.lower == -self.upper and not math.isinf(self.upper):
            return f"|{self.name}| <= {self.upper:g}"
        if math.isinf(self.lower):
            return f"{self.name} <= {self.upper:g}"
        if math.isinf(self.upper):
            return f"{self.name} >= {self.lower:g}"
        return f"{self.lower:g} <= {self.name} <= {self.upper:g}"


@dataclass(frozen=True)
class PathSpec:
    """A path constraint ``max_p pieces[p](x) >= 0``, enforced as ``>= margin`` at the nodes.

    ``text`` is the expression as written (for messages and the plan record).
    """

    name: str
    pieces: tuple[sp.Expr, ...]
    margin: float = 0.0
    text: str = ""


@dataclass(frozen=True)
class ConstraintSet:
    """State bounds, input bounds and path constraints of a run (module docstring)."""

    state_bounds: tuple[Bound, ...] = ()
    input_bounds: tuple[Bound, ...] = ()
    path: tuple[PathSpec, ...] = ()

    @property
    def empty(self) -> bool:
        return not (self.state_bounds or self.input_bounds or self.path)

    def state_constraints(self, system: StratifiedSystem) -> list[tuple[str, str, sp.Expr]]:
        """``(name, kind, g)`` with ``g(x) >= 0`` for every finite side of a state bound."""
        names = list(system.state_names)
        out = []
        for b in self.state_bounds:
            if b.name not in names:
                raise ConstraintError(
                    f"constraints.state_bounds: {b.name!r} is not a state of {system.name} "
                    f"(states: {', '.join(names)})"
                )
            x = system.states[names.index(b.name)]
            if not math.isinf(b.upper):
                out.append((f"{b.name} <= {b.upper:g}", KIND_STATE, sp.Float(b.upper) - x))
            if not math.isinf(b.lower):
                out.append((f"{b.name} >= {b.lower:g}", KIND_STATE, x - sp.Float(b.lower)))
        return out

    def path_constraints(
        self, system: StratifiedSystem, extra: Mapping[str, float] | None = None
    ) -> tuple[PathConstraint, ...]:
        """The refinement's rows, on every segment: state bounds (``g >= 0``) and path
        constraints (``g >= margin``), each raised by ``extra[name]`` where given (the
        tightening of :func:`refine_within`)."""
        extra = extra or {}
        out = [
            PathConstraint(name, (g,), None, float(extra.get(name, 0.0)))
            for name, _, g in self.state_constraints(system)
        ]
        out += [
            PathConstraint(p.name, p.pieces, None, float(p.margin) + float(extra.get(p.name, 0.0)))
            for p in self.path
        ]
        return tuple(out)

    def input_limits(self, input_names: Sequence[str]) -> dict[str, tuple[float, float]]:
        """``{input: (lo, hi)}`` of the bounded inputs (checked against ``input_names``)."""
        out = {}
        for b in self.input_bounds:
            if b.name not in input_names:
                raise ConstraintError(
                    f"constraints.input_bounds: {b.name!r} is not an input (inputs: "
                    f"{', '.join(input_names)})"
                )
            out[b.name] = (float(b.lower), float(b.upper))
        return out

    def merged(self, other: ConstraintSet) -> ConstraintSet:
        """This set with ``other``'s entries added; an entry of ``other`` replaces one of the
        same state, input or path name."""

        def merge(a, b):
            names = {x.name for x in b}
            return tuple(x for x in a if x.name not in names) + tuple(b)

        return ConstraintSet(
            merge(self.state_bounds, other.state_bounds),
            merge(self.input_bounds, other.input_bounds),
            merge(self.path, other.path),
        )

    def point_violations(self, system: StratifiedSystem, x: Sequence[float]) -> list[str]:
        """The state bounds and path constraints ``x`` violates (``g(x) < -CHECK_TOLERANCE``),
        each as ``"name (g = value)"``."""
        values = {s: float(v) for s, v in zip(system.states, x, strict=True)}
        out = []
        for name, _kind, g in self.state_constraints(system):
            value = _value(system, g, values)
            if value < -CHECK_TOLERANCE:
                out.append(f"{name} (it is {value:+.6g} from the bound)")
        for p in self.path:
            value = max(_value(system, q, values) for q in p.pieces)
            if value < -CHECK_TOLERANCE:
                out.append(f"{p.name}: {p.text or p.pieces[0]} >= 0 (it is {value:.6g})")
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON-ready record (plan.json ``info.constraints.set``)."""
        return {
            "state_bounds": {
                b.name: [_finite(b.lower), _finite(b.upper)] for b in self.state_bounds
            },
            "input_bounds": {
                b.name: [_finite(b.lower), _finite(b.upper)] for b in self.input_bounds
            },
            "path": [
                {"name": p.name, "expr": p.text or str(p.pieces[0]), "margin": p.margin}
                for p in self.path
            ],
        }


def _finite(value: float) -> float | None:
    return None if math.isinf(value) else float(value)


def _value(system: StratifiedSystem, expr: sp.Expr, values: Mapping[sp.Symbol, float]) -> float:
    f = _numpy_function(system, (expr,), tuple(system.states))  # lambdified once per system
    return float(np.asarray(f(*[values[s] for s in system.states])[0], dtype=float))


def check_start_and_goals(
    system: StratifiedSystem,
    constraints: ConstraintSet,
    x0: Sequence[float],
    goals: Sequence[tuple[str, Sequence[float]]],
) -> None:
    """Raise :class:`ConstraintError` when the start or a goal violates a state bound or a path
    constraint: no plan can then meet them (``goals`` are ``(label, state)``, the label names
    the point in the message, e.g. ``"configs/x.yaml:7: waypoints[0]"``)."""
    for label, x in [("start", x0), *goals]:
        bad = constraints.point_violations(system, x)
        if bad:
            raise ConstraintError(
                f"{label} violates the constraint(s) {'; '.join(bad)}: no plan can meet them "
                "(move the point or change the constraint)"
            )


@dataclass(frozen=True)
class Violation:
    """One violating sample (or, for an input bound, segment)."""

    constraint: str
    segment: int
    time: float
    value: float
    """``g`` at the sample (negative); for an input bound the excess over the bound (positive)."""


@dataclass
class ConstraintCheck:
    """Outcome of :func:`check_constraints` (module docstring).

    Attributes
    ----------
    samples : int
        State samples checked (all segments).
    samples_per_segment : int
    counts : dict
        Violating samples (segments for input bounds) per constraint name, every constraint
        listed (0 where it holds).
    minimum : dict
        Per state-bound or path constraint, ``min g`` over the samples (>= 0 where it holds);
        per input bound, ``min`` over segments of the distance to the bound.
    violations : list of Violation
        At most ``MAX_REPORTED`` per constraint, the worst first.
    costs : dict
        Per cost term, ``w ∫ c(x, u) dt`` on the samples (trapezoid rule).
    enforced : bool
        Whether the plan checked is a refined one (the constraints were in its NLP).
    constraints : ConstraintSet or None
    """

    samples: int
    samples_per_segment: int
    counts: dict[str, int] = field(default_factory=dict)
    minimum: dict[str, float] = field(default_factory=dict)
    violations: list[Violation] = field(default_factory=list)
    costs: dict[str, float] = field(default_factory=dict)
    enforced: bool = False
    constraints: ConstraintSet | None = None
    refinement_failed: bool = False
    """A refinement was run to enforce them and did not converge (the plan is its warm start)."""

    @property
    def violated(self) -> bool:
        return any(self.counts.values())

    @property
    def total(self) -> int:
        """Violating samples (and segments, for input bounds) in all."""
        return int(sum(self.counts.values()))

    def message(self) -> str:
        """One line: what holds or what is violated, how often and by how much."""
        if not self.violated:
            return (
                f"constraints hold at all {self.samples} dense samples "
                f"({self.samples_per_segment} per segment)"
            )
        inputs = set() if self.constraints is None else self._input_labels()
        parts = [
            f"{name} at {count} {'segment' if name in inputs else 'sample'}(s) "
            f"(worst {self.minimum[name]:.3g})"
            for name, count in self.counts.items()
            if count
        ]
        if self.enforced:
            note = ""
        elif self.refinement_failed:
            note = (
                " (the refinement that enforces them did not converge from this plan, its warm "
                "start: intermediate waypoints or segmenter: {step_rule: true} keep the warm "
                "start closer to the constraints)"
            )
        else:
            note = (
                " (an unrefined plan: the constraints are enforced only by a converged "
                "refinement, refine: {enabled: true})"
            )
        return (
            f"constraints violated on the re-simulation ({self.samples} dense samples, "
            f"{self.samples_per_segment} per segment): {'; '.join(parts)}{note}"
        )

    def _input_labels(self) -> set[str]:
        return {b.describe() for b in self.constraints.input_bounds}

    def to_dict(self) -> dict[str, object]:
        return {
            "samples": self.samples,
            "samples_per_segment": self.samples_per_segment,
            "violated": self.violated,
            "violations_total": self.total,
            "counts": dict(self.counts),
            "minimum": {k: float(v) for k, v in self.minimum.items()},
            "violations": [
                {"constraint": v.constraint, "segment": v.segment, "t": v.time, "value": v.value}
                for v in self.violations
            ],
            "costs": dict(self.costs),
            "enforced": self.enforced,
            "message": self.message(),
            **({"set": self.constraints.to_dict()} if self.constraints is not None else {}),
        }


def check_constraints(
    system: StratifiedSystem,
    segments: Sequence[Segment],
    simulation: HybridSimulation | None,
    constraints: ConstraintSet,
    cost: Sequence[CostTerm] = (),
    x0: Sequence[float] | None = None,
    samples_per_segment: int = DENSE_SAMPLES_PER_SEGMENT,
    enforced: bool = False,
) -> ConstraintCheck:
    """Check ``constraints`` densely on the re-simulation of ``segments`` (module docstring).

    ``simulation`` is the independent re-simulation of exactly these segments; its dense output
    gives the samples. When it has none (a simulation of the end states only) or is None, the
    plan is re-simulated here from ``x0`` (``HybridSimulator.run`` with ``samples_per_segment``).

    Raises
    ------
    ConstraintError
        ``samples_per_segment < DENSE_SAMPLES_PER_SEGMENT``, or names unknown to ``system``.
    """
    if samples_per_segment < DENSE_SAMPLES_PER_SEGMENT:
        raise ConstraintError(
            f"check_constraints: samples_per_segment = {samples_per_segment}; at least "
            f"{DENSE_SAMPLES_PER_SEGMENT} are checked"
        )
    if simulation is None or not simulation.flows:
        if x0 is None:
            raise ConstraintError("check_constraints: a simulation without dense output needs x0")
        simulation = HybridSimulator(system).run(
            x0, segments, check=False, samples_per_segment=samples_per_segment
        )
    states = [*system.states]
    rows = [(n, (g,)) for n, _k, g in constraints.state_constraints(system)]
    rows += [(p.name, p.pieces) for p in constraints.path]
    functions = [_numpy_function(system, pieces, states) for _n, pieces in rows]
    cost_functions = [_numpy_function(system, (c.expr,), (*states, *system.inputs)) for c in cost]
    counts = {name: 0 for name, _ in rows}
    minimum = {name: math.inf for name, _ in rows}
    found: dict[str, list[Violation]] = {name: [] for name, _ in rows}
    costs = {c.name: 0.0 for c in cost}
    starts = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
    # every segment's samples at once: the constraint functions evaluated in one call
    durations = tuple(float(seg.duration) for seg in segments)
    taus, blocks = simulation.uniform_states(durations, samples_per_segment)
    sizes = np.array([t.size for t in taus], dtype=int)
    total = int(sizes.sum())
    owner = np.repeat(np.arange(len(segments)), sizes)
    if total:
        tau_all = np.concatenate(taus)
        xs = np.vstack(blocks)
        columns = [xs[:, i] for i in range(system.n)]
        for (name, _), f in zip(rows, functions, strict=True):
            values = np.max(
                np.array([np.broadcast_to(v, (total,)) for v in f(*columns)], dtype=float), axis=0
            )
            minimum[name] = float(np.min(values))
            bad = np.flatnonzero(values < -CHECK_TOLERANCE)
            counts[name] = int(bad.size)
            found[name] = [
                Violation(
                    name, int(owner[b]), float(starts[owner[b]] + tau_all[b]), float(values[b])
                )
                for b in bad
            ]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    for k, seg in enumerate(segments):
        if seg.duration > 0 and cost:
            tau = taus[k]
            part = slice(int(offsets[k]), int(offsets[k + 1]))
            columns = [xs[part, i] for i in range(system.n)]
            u = list(seg.inputs_at(tau).T)  # constant, or a ramp's values at tau
            for c, f in zip(cost, cost_functions, strict=True):
                integrand = np.broadcast_to(np.asarray(f(*columns, *u)[0], dtype=float), tau.shape)
                costs[c.name] += float(c.weight) * _trapezoid(integrand, tau)
    for name, (lo, hi) in constraints.input_limits(list(system.input_names)).items():
        j = list(system.input_names).index(name)
        label = Bound(name, lo, hi).describe()
        counts[label], minimum[label], found[label] = 0, math.inf, []
        for k, seg in enumerate(segments):
            ends = (float(seg.u[j]), float(seg.final_inputs[j]))  # a ramp's extremes
            slack = min(min(u - lo, hi - u) for u in ends)
            minimum[label] = min(minimum[label], slack)
            if slack < -CHECK_TOLERANCE:
                counts[label] += 1
                found[label].append(Violation(label, k, float(starts[k]), -slack))
    reported: list[Violation] = []
    for items in found.values():
        items.sort(key=lambda v: v.value if v.value < 0 else -v.value)
        reported += items[:MAX_REPORTED]
    return ConstraintCheck(
        total,
        samples_per_segment,
        counts,
        {k: (v if math.isfinite(v) else 0.0) for k, v in minimum.items()},
        reported,
        costs,
        enforced,
        constraints,
    )


_FUNCTIONS: weakref.WeakKeyDictionary[StratifiedSystem, dict[tuple, Callable]] = (
    weakref.WeakKeyDictionary()
)
"""Per system, the NumPy functions of the checked expressions (lambdified once, not per check)."""


def _numpy_function(system: StratifiedSystem, exprs: Sequence, symbols: Sequence) -> Callable:
    """:func:`to_numpy` of ``exprs`` (parameters substituted) in ``symbols``, memoised per system."""
    key = (tuple(exprs), tuple(symbols))
    per_system = _FUNCTIONS.setdefault(system, {})
    if key not in per_system:
        per_system[key] = to_numpy([system.substituted(e) for e in exprs], list(symbols))
    return per_system[key]


def _trapezoid(values: np.ndarray, t: np.ndarray) -> float:
    """``∫ v dt`` by the trapezoid rule on the samples."""
    return float(np.sum((values[1:] + values[:-1]) * np.diff(t)) / 2.0)


def refine_within(
    plan_segments: Sequence[Segment],
    system: StratifiedSystem,
    x0: Sequence[float],
    waypoints: Sequence,
    options,
    constraints: ConstraintSet,
    *,
    path_constraints: Sequence[PathConstraint] = (),
    **kw,
):
    """:func:`stratopt.refine.refine` with the state bounds and path constraints of
    ``constraints`` at every node, checked densely and tightened where they fail between nodes.

    The NLP imposes ``g_c(X_node) >= margin_c`` at the nodes only; between two nodes the
    re-simulated path can dip below (an arc hugging a circular obstacle of radius r cuts a chord
    of length L about ``L^2 / (8 r)`` deep). After each converged solve the refined plan is
    checked densely (:func:`check_constraints`); every constraint with a violating sample, of
    worst value ``-v``, gets its node bound raised by ``TIGHTENING_FACTOR * v`` and the NLP is
    solved again from the LS plan, at most ``MAX_TIGHTENINGS`` times. The result's
    ``constraint_margins`` records the raises (empty: none was needed); the last plan is
    returned whether or not it passes (the caller's dense check reports what it finds).
    ``path_constraints`` are further rows imposed as given; ``kw`` go to ``refine``.
    """
    from stratopt.refine.refine import refine

    extra: dict[str, float] = {}
    result = None
    for attempt in range(MAX_TIGHTENINGS + 1):
        rows = (*path_constraints, *constraints.path_constraints(system, extra))
        result = refine(plan_segments, system, x0, waypoints, options, path_constraints=rows, **kw)
        result.constraint_margins = dict(extra)
        if not result.success or constraints.empty:
            return result
        check = check_constraints(
            system, result.segments, result.simulation, constraints, (), x0, enforced=True
        )
        failing = {
            name: -check.minimum[name]
            for name, count in check.counts.items()
            if count and name in {r.name for r in rows}
        }
        if not failing or attempt == MAX_TIGHTENINGS:
            return result
        for name, depth in failing.items():
            extra[name] = extra.get(name, 0.0) + TIGHTENING_FACTOR * depth
    return result
