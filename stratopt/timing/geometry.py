"""The geometric path of a plan segment and the bounds the limits put on its path speed.

A segment runs constant inputs ``u`` on a stratum with driftless dynamics
``x' = G(x) u = sum_j g_j(x) u_j`` for a duration ``T``. Write ``|u|`` for the Euclidean norm,
``u_hat = u / |u|`` and ``L = |u| T``. With the *arc* ``sigma = integral |u| dt`` the state obeys
``dx/dsigma = G(x) u_hat``: the geometric path ``x(sigma)``, ``sigma in [0, L]``, does not depend on
how fast it is run. Any time law ``sigma(t)`` with ``sigma(0) = 0`` and ``sigma(T') = L`` gives the
same path and the same end state when the physical input is

    u(t) = u_hat * sigma'(t),    du/dt = u_hat * sigma''(t).

Limits then become bounds on the path speed and acceleration, per segment:

* input velocity ``|u_j| <= vmax_j``:          ``sigma' <= vmax_j / |u_hat_j|``;
* input acceleration ``|du_j/dt| <= amax_j``:   ``|sigma''| <= amax_j / |u_hat_j|``;
* state rate ``|x_i'| = |G_i(x) u_hat| sigma' <= vmax_i``: ``sigma' <= vmax_i / c_i`` with
  ``c_i = max over the segment of |G_i(x(sigma)) u_hat|``. When ``G_i`` does not depend on x (an
  actuated coordinate such as the hexapod's swing angle, ``phi1' = u1``) ``c_i`` is exact; otherwise
  it is the maximum over ``STATE_RATE_SAMPLES`` points of the original plan's re-simulated segment
  (a sampled, not a certified, maximum);
* state acceleration ``x_i'' = (d/dsigma G_i u_hat) sigma'^2 + G_i u_hat sigma''``: linear in
  ``sigma''`` only when the rate coefficient is constant along the segment, so such bounds are
  accepted only there (otherwise :class:`LimitsError` names the segment and the state).

So each segment is the scalar problem "move a distance L with ``0 <= sigma' <= V`` and
``|sigma''| <= A``", ``V = min_k vmax_k / c_k`` and ``A = min_k amax_k / c_k`` over the bounds that
act on it. Rest segments (``u = 0``) and zero-length segments (``T = 0``) have ``L = 0``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import sympy as sp

from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation, HybridSimulator, uniform_times
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.errors import LimitsError
from stratopt.timing.lazy import BuiltOnRead
from stratopt.timing.limits import Limits

STATE_RATE_SAMPLES = 33
"""Points per segment at which a state-dependent rate coefficient ``|G_i(x) u_hat|`` is sampled."""
VELOCITY_KINDS = ("velocity", "state_velocity")
"""The limit kinds that bound the path speed ``sigma'`` (the others bound ``|sigma''|``)."""
CONSTANT_RATE_RTOL = 1e-12
"""Relative spread below which a sampled rate coefficient counts as constant along the segment."""


@dataclass(frozen=True)
class PathBound:
    """One limit acting on one segment: ``coefficient * |sigma^(order)| <= bound``.

    Attributes
    ----------
    kind : {"velocity", "acceleration", "state_velocity", "state_acceleration"}
    name : str
        The input or state it bounds.
    coefficient : float
        ``|u_hat_j|`` for an input, ``max |G_i(x) u_hat|`` for a state rate (positive).
    bound : float
        The declared limit.
    """

    kind: str
    name: str
    coefficient: float
    bound: float

    @property
    def label(self) -> str:
        return f"{self.kind} {self.name}"

    @property
    def path_bound(self) -> float:
        """The bound on ``sigma'`` (velocity kinds) or ``|sigma''|`` (acceleration kinds)."""
        return self.bound / self.coefficient

    @property
    def is_velocity(self) -> bool:
        return self.kind in VELOCITY_KINDS


@dataclass(frozen=True)
class LineProblem:
    """The timing problem of one segment: a distance ``L`` under ``sigma' <= V``, ``|sigma''| <= A``.

    Attributes
    ----------
    index : int
        Position of the segment in the plan.
    segment : Segment
    length : float
        ``L = |u| T`` (0 for rest and zero-length segments).
    direction : ndarray (m,)
        ``u_hat = u / |u|`` (zeros when ``u = 0``).
    bounds : tuple of PathBound
        The limits with a nonzero coefficient on this segment.
    """

    index: int
    segment: Segment
    length: float
    direction: np.ndarray
    bounds: tuple[PathBound, ...]

    @property
    def moving(self) -> bool:
        return self.length > 0.0

    @property
    def name(self) -> str:
        seg = self.segment
        label = f" {seg.label!r}" if seg.label else ""
        return f"segment {self.index}{label} on {seg.stratum}"

    def _tightest(self, velocity: bool) -> PathBound | None:
        cands = [b for b in self.bounds if b.is_velocity == velocity]
        return min(cands, key=lambda b: b.path_bound) if cands else None

    @cached_property
    def velocity_bound(self) -> PathBound | None:
        """The velocity limit that gives ``V`` (None when no velocity limit acts)."""
        return self._tightest(True)

    @cached_property
    def acceleration_bound(self) -> PathBound | None:
        """The acceleration limit that gives ``A`` (None when none acts)."""
        return self._tightest(False)

    @cached_property
    def vmax(self) -> float:
        """``V = min_k vmax_k / c_k`` (inf when unbounded)."""
        b = self.velocity_bound
        return math.inf if b is None else b.path_bound

    @cached_property
    def amax(self) -> float:
        """``A = min_k amax_k / c_k`` (inf when unbounded)."""
        b = self.acceleration_bound
        return math.inf if b is None else b.path_bound

    @cached_property
    def planned_speed(self) -> float:
        """``|u|`` of the plan (the constant path speed of the prescribed timing; computed once,
        read once per bound and per sample)."""
        return float(np.linalg.norm(self.segment.u))


_RATE_ROWS: weakref.WeakKeyDictionary[StratifiedSystem, dict] = weakref.WeakKeyDictionary()
"""Per system and ``(stratum, names)``: the rows of :func:`_build_rate_rows` (a Jacobian and
lambdified functions, built once, not on every retiming)."""


def _rate_rows(
    system: StratifiedSystem, stratum: str, names: Sequence[str]
) -> dict[str, np.ndarray | Callable[..., np.ndarray]]:
    """Per state: the constant row ``G_i`` (array) or a NumPy function ``x -> G_i(x)``."""
    per_system = _RATE_ROWS.setdefault(system, {})
    key = (stratum, tuple(names))
    if key not in per_system:
        per_system[key] = _build_rate_rows(system, stratum, names)
    return per_system[key]


def _build_rate_rows(
    system: StratifiedSystem, stratum: str, names: Sequence[str]
) -> dict[str, np.ndarray | Callable[..., np.ndarray]]:
    """:func:`_rate_rows` built: ``G = d f_S / d u`` by SymPy, each row constant or lambdified."""
    dyn = system.substituted(system.strata[stratum].dynamics)
    G = sp.Matrix(dyn).jacobian(sp.Matrix(system.inputs))
    index = {s: i for i, s in enumerate(system.state_names)}
    out: dict[str, np.ndarray | Callable[..., np.ndarray]] = {}
    for name in names:
        row = G.row(index[name])
        if row.free_symbols & set(system.states):
            fn = sp.lambdify(list(system.states), row, modules="numpy")
            out[name] = lambda x, fn=fn: np.asarray(fn(*x), dtype=float).ravel()
        else:
            out[name] = np.array([float(v) for v in row], dtype=float)
    return out


def _covers(
    simulation: HybridSimulation | None, segments: Sequence[Segment], x0: Sequence[float]
) -> bool:
    """Whether ``simulation`` is a re-simulation with dense output of ``segments`` from ``x0``
    (one flow per segment of its duration, starting at ``x0``)."""
    if simulation is None or len(simulation.boundary_states) != len(segments) + 1:
        return False
    if not np.array_equal(simulation.boundary_states[0], np.asarray(x0, dtype=float)):
        return False
    flows = simulation.flows
    return len(flows) == len(segments) and all(
        f.duration == float(s.duration) for f, s in zip(flows, segments, strict=True)
    )


class LineProblems(BuiltOnRead[LineProblem]):
    """The :class:`LineProblem` of every segment of a plan, held as arrays.

    For ``S`` segments and the ``K`` declared limits (in the order: input velocity limits,
    input acceleration limits, then per bounded state its velocity and acceleration limit):

    Attributes
    ----------
    segments : tuple of Segment
    lengths : ndarray (S,)
        ``L_i = |u_i| T_i`` (0 for rest and zero-length segments).
    speeds : ndarray (S,)
        ``|u_i|``, the plan's constant path speed.
    directions : ndarray (S, m)
        ``u_hat_i`` (zeros when ``L_i = 0``).
    kinds, names : tuple of str (K,)
        Each limit's kind (``"velocity"``, ``"acceleration"``, ``"state_velocity"``,
        ``"state_acceleration"``) and the input or state it bounds.
    limit_values : ndarray (K,)
        The declared bounds.
    coefficients : ndarray (S, K)
        ``c_{ik}`` of limit ``k`` on segment ``i`` (:class:`PathBound`); 0 where it does not act.

    Indexing gives the segment's :class:`LineProblem` (built when first asked for): the
    per-segment back ends and the reports read those, the closed form reads the arrays.
    """

    def __init__(
        self,
        segments: Sequence[Segment],
        lengths: np.ndarray,
        speeds: np.ndarray,
        directions: np.ndarray,
        kinds: Sequence[str],
        names: Sequence[str],
        limit_values: np.ndarray,
        coefficients: np.ndarray,
    ) -> None:
        self.segments = tuple(segments)
        self.lengths = lengths
        self.speeds = speeds
        self.directions = directions
        self.kinds = tuple(kinds)
        self.names = tuple(names)
        self.limit_values = limit_values
        self.coefficients = coefficients
        super().__init__(len(self.segments))

    def _build(self, i: int) -> LineProblem:
        row = self.coefficients[i]
        bounds = tuple(
            PathBound(self.kinds[k], self.names[k], float(row[k]), float(self.limit_values[k]))
            for k in np.flatnonzero(row > 0.0)
        )
        problem = LineProblem(
            i, self.segments[i], float(self.lengths[i]), self.directions[i], bounds
        )
        problem.__dict__["planned_speed"] = float(self.speeds[i])
        return problem

    @cached_property
    def labels(self) -> tuple[str, ...]:
        """``"kind name"`` of each limit (:attr:`PathBound.label`)."""
        return tuple(f"{k} {n}" for k, n in zip(self.kinds, self.names, strict=True))

    @cached_property
    def velocity_columns(self) -> np.ndarray:
        """Which limits bound the path speed (the others its acceleration), ``(K,)`` bool."""
        return np.array([k in VELOCITY_KINDS for k in self.kinds], dtype=bool)

    @cached_property
    def moving(self) -> np.ndarray:
        """``L_i > 0``, ``(S,)`` bool."""
        return self.lengths > 0.0

    @cached_property
    def path_bounds(self) -> np.ndarray:
        """``bound_k / c_{ik}`` where limit k acts on segment i, ``inf`` elsewhere, ``(S, K)``."""
        with np.errstate(divide="ignore"):
            return np.where(self.coefficients > 0.0, self.limit_values / self.coefficients, np.inf)

    def _tightest(self, velocity: bool) -> tuple[np.ndarray, np.ndarray]:
        """Per segment, the smallest path bound of the velocity (or acceleration) limits and the
        column that gives it (-1 when none acts); ties go to the first, as in
        :attr:`LineProblem.velocity_bound`."""
        columns = np.flatnonzero(self.velocity_columns == velocity)
        s = len(self)
        if columns.size == 0:
            return np.full(s, np.inf), np.full(s, -1)
        bounds = self.path_bounds[:, columns]
        best = np.argmin(bounds, axis=1)
        value = bounds[np.arange(s), best]
        return value, np.where(np.isfinite(value), columns[best], -1)

    @cached_property
    def _velocity_tightest(self) -> tuple[np.ndarray, np.ndarray]:
        return self._tightest(True)

    @cached_property
    def _acceleration_tightest(self) -> tuple[np.ndarray, np.ndarray]:
        return self._tightest(False)

    @property
    def vmax(self) -> np.ndarray:
        """``V_i`` (:attr:`LineProblem.vmax`), ``(S,)``."""
        return self._velocity_tightest[0]

    @property
    def amax(self) -> np.ndarray:
        """``A_i`` (:attr:`LineProblem.amax`), ``(S,)``."""
        return self._acceleration_tightest[0]

    @property
    def velocity_column(self) -> np.ndarray:
        """The limit giving ``V_i`` (:attr:`LineProblem.velocity_bound`), -1 for none, ``(S,)``."""
        return self._velocity_tightest[1]

    @property
    def acceleration_column(self) -> np.ndarray:
        """The limit giving ``A_i`` (:attr:`LineProblem.acceleration_bound`), -1 for none."""
        return self._acceleration_tightest[1]

    @cached_property
    def bounded(self) -> np.ndarray:
        """Whether some limit acts on segment i, ``(S,)`` bool."""
        return np.any(self.coefficients > 0.0, axis=1)


def _input_matrix(segments: Sequence[Segment], system: StratifiedSystem) -> np.ndarray:
    """The plan's inputs as an ``(S, m)`` array, after checking every segment's stratum and
    input count (the error names the first bad segment)."""
    m = len(system.inputs)
    for i, seg in enumerate(segments):
        if seg.stratum not in system.strata:
            raise LimitsError(f"segment {i}: unknown stratum {seg.stratum!r}")
        if len(seg.u) != m:
            raise LimitsError(f"segment {i}: u has {len(seg.u)} values, expected {m}")
    if not segments:
        return np.zeros((0, m))
    return np.array([seg.u for seg in segments], dtype=float).reshape(len(segments), m)


def line_problems(
    segments: Sequence[Segment],
    system: StratifiedSystem,
    limits: Limits,
    x0: Sequence[float] | None = None,
    simulation: HybridSimulation | None = None,
) -> LineProblems:
    """Build the :class:`LineProblem` of every segment (module docstring for the math).

    ``x0`` is needed only when a state limit acts on a state whose rate depends on the state; the
    original plan is then re-simulated (:class:`HybridSimulator`) to sample ``G_i(x) u_hat``.
    ``simulation``, the plan's own independent re-simulation of exactly these segments from
    ``x0`` (with its dense output), gives those samples instead (the same values bit for bit:
    the dense output at a segment's uniform times is what a re-simulation with that many samples
    per segment records), so the plan is not integrated again.

    The coefficients of all segments are computed at once (:class:`LineProblems`): the input
    limits' ``|u_hat_j|`` as one array, a constant state-rate row ``G_i`` as one product per
    stratum; only a state-dependent row is sampled segment by segment.
    """
    limits.check_names(system.input_names, system.state_names)
    state_names = sorted(set(limits.state_velocity) | set(limits.state_acceleration))
    rows = {s: _rate_rows(system, s, state_names) for s in system.strata} if state_names else {}
    needs_states = any(callable(r) for per in rows.values() for r in per.values())
    samples: list[np.ndarray] = []
    if needs_states:
        if x0 is None:
            raise LimitsError(
                f"{limits.source}: a state limit acts on a state whose rate depends on the state "
                f"({', '.join(state_names)}); pass the start state x0 to sample it along the plan"
            )
        if _covers(simulation, segments, x0):
            unit = np.arange(STATE_RATE_SAMPLES, dtype=float)
            taus = [
                uniform_times(float(s.duration), unit) if s.duration > 0 else np.zeros(1)
                for s in segments
            ]
            samples = simulation.states_at_many(taus)
        else:
            sim = HybridSimulator(system).run(
                x0, segments, check=False, samples_per_segment=STATE_RATE_SAMPLES
            )
            samples = [ys for _, ys in sim.samples]
    u = _input_matrix(segments, system)
    durations = np.array([float(seg.duration) for seg in segments], dtype=float)
    speeds = np.sqrt(np.einsum("ij,ij->i", u, u))
    lengths = speeds * durations
    moving = lengths > 0.0
    lengths = np.where(moving, lengths, 0.0)
    directions = np.zeros_like(u)
    directions[moving] = u[moving] / speeds[moving, None]
    inputs = system.input_names
    kinds: list[str] = []
    names: list[str] = []
    values: list[float] = []
    columns: list[np.ndarray] = []
    for kind in ("velocity", "acceleration"):
        for name, bound in getattr(limits, kind).items():
            kinds.append(kind)
            names.append(name)
            values.append(float(bound))
            columns.append(np.abs(directions[:, inputs.index(name)]))
    strata = np.array([seg.stratum for seg in segments], dtype=object)
    for name in state_names:
        c = np.zeros(len(segments))
        constant = np.ones(len(segments), dtype=bool)
        for stratum, per in rows.items():
            row = per[name]
            where = np.flatnonzero((strata == stratum) & moving)
            if where.size == 0:
                continue
            if callable(row):
                for i in where:
                    rates = np.array([row(x) @ directions[i] for x in samples[i]])
                    c[i] = float(np.max(np.abs(rates)))
                    constant[i] = float(np.ptp(rates)) <= CONSTANT_RATE_RTOL * max(1.0, c[i])
            else:
                c[where] = np.abs(directions[where] @ row)
        if name in limits.state_velocity:
            kinds.append("state_velocity")
            names.append(name)
            values.append(float(limits.state_velocity[name]))
            columns.append(c)
        if name in limits.state_acceleration:
            bad = np.flatnonzero((c > 0.0) & ~constant)
            if bad.size:
                i = int(bad[0])
                raise LimitsError(
                    f"{limits.source}.state_acceleration.{name}: on segment {i} "
                    f"({segments[i].stratum}) the rate of {name} is not a constant combination "
                    f"of the inputs, so its acceleration is not linear in the path acceleration; "
                    f"bound the inputs that drive {name} instead"
                )
            kinds.append("state_acceleration")
            names.append(name)
            values.append(float(limits.state_acceleration[name]))
            columns.append(c)
    coefficients = (
        np.column_stack(columns) if columns else np.zeros((len(segments), 0), dtype=float)
    )
    coefficients = np.where(moving[:, None], coefficients, 0.0)
    return LineProblems(
        segments, lengths, speeds, directions, kinds, names, np.array(values), coefficients
    )
