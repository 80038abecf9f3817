"""``refine``: LS plan -> exact end points on the same stratum sequence, verified independently.

Steps of :func:`refine`:

1. check the request and derive the :class:`~stratopt.refine.problem.ShootingStructure`;
2. get (or build) the :class:`~stratopt.refine.nlp.ShootingNLP` for that structure;
3. the warm start ``z_warm``: the LS inputs on every interval and the node states they give under
   the NLP's RK4 (so the continuity constraints hold there exactly); it is also the reference of
   the closeness term, whatever the initial guess;
4. the initial guess: ``warm`` (``z_warm``), or a cold start on the same NLP: ``zeros``
   (``z = 0``), ``linear`` (states interpolated linearly in time from ``x0`` through the goals,
   inputs 0), ``noise`` (``z ~ N(0, sigma^2)``, seeded); free durations start at the LS durations;
   a warm start of objective ``effort`` on a long plan is first solved on the plan's coarse,
   low-passed version (:func:`coarse_start`, ``options.coarse_start``) and the NLP starts from
   that solution's inputs instead; a shorter plan without contact or path rows starts from the
   low-passed plan itself (:func:`low_pass_start`);
5. IPOPT (a warm start gets warm-start barrier settings, and an effort warm start from the LS
   plan or its low-pass zero initial multipliers: ``RefinementOptions.warm_barrier`` and
   ``warm_multipliers``);
6. the refined plan is re-simulated by :class:`~stratopt.simulate.HybridSimulator` (SciPy DOP853,
   rtol 1e-12, NumPy model, independent of the NLP's CasADi RK4) on ``verify_system`` (default
   ``system``; a manipulation model passes its domain-aware check system); success means IPOPT
   converged, every constrained point is met to ``residual_tolerance`` and the hybrid checks pass.

Optional generalisations: ``path_constraints`` (:class:`~stratopt.refine.problem.PathConstraint`,
e.g. obstacle clearances and limits of a manipulation model; the piece of each row is chosen at
the warm start), ``options.free_contact_rows`` and ``options.relax_dependent_goals``.

On failure the LS plan is kept as ``segments`` (the NLP's last iterate is in
``refined_segments``; when IPOPT itself fails it is not re-simulated and ``residual_after`` is
NaN); solver failures never raise.

Each plan is re-simulated once for what it is used for: the LS plan first for its end states only
(``residual_before`` and the ``coarse_mesh`` node guess; no dense output, no checks), and with
samples and hybrid checks only when it is kept (a failed refinement returns that re-simulation as
``simulation``); the refined plan with samples, checks and dense output, which the pipeline reuses
as the plan's re-simulation.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from stratopt.errors import StratoptError
from stratopt.plan import Segment
from stratopt.refine.nlp import NLPSolution, ShootingNLP, get_nlp
from stratopt.refine.options import (
    COARSE_START_INTERVALS,
    COARSE_START_MIN_RATIO,
    COARSE_START_STEP_FACTOR,
    COMPACT_DURATION_FLOOR,
    CONTACT_CHECK_TOLERANCE,
    INITIAL_GUESSES,
    INPUT_BOUND_SLOWDOWN_PAD,
    PATH_CONTINUATION_FRACTIONS,
    PATH_CONTINUATION_PAD,
    RefineInputError,
    RefinementOptions,
)
from stratopt.refine.problem import (
    PathConstraint,
    WaypointLike,
    build_structure,
    validate_path_constraints,
    validate_request,
)
from stratopt.simulate import DeferredDenseSimulation, HybridSimulation, HybridSimulator
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.merge import MERGE_DIRECTION_TOLERANCE
from stratopt.timing.profiles import rest_to_rest_terms

STATUS_CONVERGED = "converged"
STATUS_FAILED = "failed"


WALL_CLOCK_KEYS = (
    "wall_time",
    "build_time",
    "solve_time",
    "verify_time",
    "ipopt_wall_time",
    "ipopt_proc_time",
)
"""Summary fields that are wall-clock measurements (they differ between identical runs)."""


@dataclass
class RefineResult:
    """Outcome of :func:`refine` (scipy style: ``status``, ``message``, ``success``).

    Attributes
    ----------
    status : {"converged", "failed"}
    message : str
    success : bool
    segments : list of Segment
        The refined plan (N short segments per LS segment) on success, the LS plan otherwise.
    refined_segments : list of Segment or None
        The NLP's final iterate as a plan (also on failure, for inspection; None if not solved).
    initial : str
        The initial guess used.
    ipopt_status : str
    iterations : int
    objective : float
        ``w_e E + w_r ||z - z_warm||^2`` at the solution.
    effort : float
        ``E = sum |u|^2 dt`` of the returned ``segments``.
    wall_time, build_time, solve_time, verify_time : float
        Seconds: the whole call, building the NLP (0 when cached), IPOPT, re-simulations.
    cached : bool
        The solver came from the cache.
    residual_before, residual_after : float
        Largest Euclidean re-simulated error at the constrained points, LS plan and refined plan.
    residuals_before, residuals_after : list of float
        The same per constrained point.
    same_stratum_sequence : bool
        The refined plan visits the strata of the LS plan in the same order.
    violations : list of str
        Hybrid-check failures of the refined plan's re-simulation.
    n_variables, n_constraints : int
        NLP size.
    waypoints : list of int
        Indices (into the given waypoints) of the constrained points.
    path_rows : int
        Path-constraint rows of the NLP.
    path_min_warm : float or None
        Smallest path-constraint value ``max_k q_k - lower`` at the warm start's nodes.
    relaxed_goal_components : int
        End-point rows left unbounded because they were dependent (``relax_dependent_goals``).
    simulation : HybridSimulation or None
        The independent re-simulation (DOP853 on ``verify_system``, or ``system`` when none is
        given) of the returned ``segments``: the refined plan on success, the LS plan otherwise
        (None when the LS plan was not re-simulated). A caller that re-simulates the same
        segments on the same system can use it instead; it is not part of :meth:`summary`.
    """

    status: str
    message: str
    success: bool
    segments: list[Segment]
    refined_segments: list[Segment] | None
    initial: str
    ipopt_status: str
    iterations: int
    objective: float
    effort: float
    wall_time: float
    build_time: float
    solve_time: float
    verify_time: float
    cached: bool
    residual_before: float
    residual_after: float
    residuals_before: list[float] = field(default_factory=list)
    residuals_after: list[float] = field(default_factory=list)
    same_stratum_sequence: bool = True
    violations: list[str] = field(default_factory=list)
    n_variables: int = 0
    n_constraints: int = 0
    waypoints: list[int] = field(default_factory=list)
    path_rows: int = 0
    path_min_warm: float | None = None
    relaxed_goal_components: int = 0
    simulation: HybridSimulation | None = field(default=None, repr=False, compare=False)
    objective_name: str = "closeness"
    segment_ends: list[int] = field(default_factory=list)
    """Per given waypoint, the number of returned ``segments`` executed when it is reached."""
    compacted_from: int = 0
    """Segments of the refined plan before compaction (0 when not compacted)."""
    total_time: float = 0.0
    """``sum T`` of the returned ``segments``."""
    minimum_time: float | None = None
    """Time objective: the rest-to-rest time-optimal duration of the returned ``segments`` under
    the limits (``sum_i tau(w_i)``, what TOPPRA retiming gives); ``minimum_time_before`` the
    same for the LS plan."""
    minimum_time_before: float | None = None
    ipopt_wall_time: float = 0.0
    """IPOPT's own wall time (``nlpsol`` statistic ``t_wall_total``) of every solve of the call,
    the coarse start's included; ``solve_time`` adds CasADi's call overhead around it."""
    ipopt_proc_time: float = 0.0
    """IPOPT's own process time (``t_proc_total``) of the same solves."""
    coarse_start_pieces: int = 0
    """Pieces of the coarse pre-solve that gave the initial guess (0: none ran,
    :func:`coarse_start`)."""
    coarse_start_iterations: int = 0
    """IPOPT iterations of that pre-solve (included in ``iterations``)."""
    coarse_start_status: str = ""
    """IPOPT's status of that pre-solve ("" when none ran)."""
    constraint_margins: dict[str, float] = field(default_factory=dict)
    """Per user constraint, how far its node bound was raised because the dense check found it
    violated between nodes (:func:`stratopt.refine.constraints.refine_within`; empty: never)."""

    def summary(self, include_times: bool = True) -> dict:
        """JSON-ready summary (everything but the segments).

        ``include_times=False`` leaves out the wall-clock times (``*_time``), so that a plan.json
        carrying the summary is byte-identical from run to run.
        """
        out = {
            "status": self.status,
            "message": self.message,
            "success": self.success,
            "initial": self.initial,
            "ipopt_status": self.ipopt_status,
            "iterations": self.iterations,
            "objective": self.objective,
            "effort": self.effort,
            "wall_time": self.wall_time,
            "build_time": self.build_time,
            "solve_time": self.solve_time,
            "verify_time": self.verify_time,
            "cached": self.cached,
            "residual_before": self.residual_before,
            "residual_after": self.residual_after,
            "residuals_before": self.residuals_before,
            "residuals_after": self.residuals_after,
            "same_stratum_sequence": self.same_stratum_sequence,
            "violations": self.violations,
            "n_variables": self.n_variables,
            "n_constraints": self.n_constraints,
            "n_segments": len(self.segments),
            "waypoints": self.waypoints,
            "path_rows": self.path_rows,
            "path_min_warm": self.path_min_warm,
            "relaxed_goal_components": self.relaxed_goal_components,
            "objective_name": self.objective_name,
            "segment_ends": self.segment_ends,
            "compacted_from": self.compacted_from,
            "total_time": self.total_time,
            "minimum_time": self.minimum_time,
            "minimum_time_before": self.minimum_time_before,
            "ipopt_wall_time": self.ipopt_wall_time,
            "ipopt_proc_time": self.ipopt_proc_time,
        }
        if self.coarse_start_pieces:  # recorded where one ran (a plan without one reads as before)
            out["coarse_start_pieces"] = self.coarse_start_pieces
            out["coarse_start_iterations"] = self.coarse_start_iterations
            out["coarse_start_status"] = self.coarse_start_status
        if self.constraint_margins:  # recorded where a tightening ran
            out["constraint_margins"] = dict(self.constraint_margins)
        if not include_times:
            for key in WALL_CLOCK_KEYS:
                del out[key]
        return out


def effort(segments: Sequence[Segment]) -> float:
    """Control effort ``sum_k |u_k|^2 T_k`` of a plan."""
    return float(sum(float(np.dot(s.u, s.u)) * s.duration for s in segments))


def rest_to_rest_time(
    segments: Sequence[Segment], input_names: Sequence[str], options: RefinementOptions
) -> float:
    """Time-optimal duration of a plan, every segment run rest to rest under the limits.

    A segment of input integral ``w = u T`` takes ``tau = b + a / b`` when ``b^2 >= a`` (trapezoid)
    and ``2 sqrt(a)`` otherwise (triangle), with ``b = max_j |w_j| / vmax_j`` and ``a = max_j
    |w_j| / amax_j``: :func:`stratopt.timing.profiles.rest_to_rest_terms`, the closed form that
    TOPPRA reproduces on a line.
    """
    _, vel, acc = options.time_limits()
    vinv = np.array([1.0 / vel[n] if n in vel else 0.0 for n in input_names])
    ainv = np.array([1.0 / acc[n] if n in acc else 0.0 for n in input_names])
    total = 0.0
    for seg in segments:
        w = np.abs(np.asarray(seg.u, dtype=float)) * seg.duration
        s, q = rest_to_rest_terms(float(np.max(w * vinv)), float(np.max(w * ainv)))
        total += float(s + q)
    return float(total)


def at_minimum_time(
    segments: Sequence[Segment], input_names: Sequence[str], options: RefinementOptions
) -> list[Segment]:
    """Each segment run at the average speed of its time-optimal profile.

    A segment of input integral ``w = u T`` becomes ``(w / tau, tau)`` with ``tau`` its rest-to-rest
    minimum time (:func:`rest_to_rest_time`): the same path and end state (driftless), inputs
    within the velocity limits (``tau >= max_j |w_j| / vmax_j``), and a plan whose total duration
    is the minimum time; segments that do not move get ``tau = 0``.
    """
    out = []
    for seg in segments:
        tau = rest_to_rest_time([seg], input_names, options)
        if tau > 0:
            u = np.asarray(seg.u, dtype=float) * (seg.duration / tau)
            out.append(Segment(seg.stratum, tau, tuple(float(v) for v in u), seg.label))
        else:
            out.append(Segment(seg.stratum, 0.0, seg.u, seg.label))
    return out


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a vector (``sqrt(v . v)``, its own formula for 1-D input, so the
    same value bit for bit) without its per-call dispatch (compaction reads two per segment)."""
    return math.sqrt(float(v.dot(v)))


def compact(
    segments: Sequence[Segment],
    cuts: Sequence[int],
    floor: float = COMPACT_DURATION_FLOOR,
    direction_tolerance: float = MERGE_DIRECTION_TOLERANCE,
) -> tuple[list[Segment], list[int]]:
    """Drop segments shorter than ``floor`` and merge runs of one stratum with one input direction.

    Two consecutive segments on one stratum with ``u_b = c u_a`` (``c > 0``, directions within
    ``direction_tolerance``) follow one path (``dx/dsigma = G(x) u_hat``) and become
    ``(u_a, T_a + c T_b)``; the exact case ``c = 1`` is the sum of the durations. Nothing is merged
    across a boundary in ``cuts`` (boundary indices of the input plan that must survive, the
    waypoints' ``segment_end``).

    Returns
    -------
    segments : list of Segment
    mapping : list of int
        ``mapping[b]`` is the boundary of the compacted plan at boundary ``b`` of the input plan
        (so a waypoint's ``segment_end`` e becomes ``mapping[e]``).
    """
    keep = {int(c) for c in cuts}
    out: list[Segment] = []
    mapping = [0]
    direction: np.ndarray | None = None
    speed = 0.0
    open_run = False  # the last output segment may absorb the next one
    for k, seg in enumerate(segments):
        u = np.asarray(seg.u, dtype=float)
        norm = _norm(u)
        if seg.duration < floor:
            mapping.append(len(out))
            if (k + 1) in keep:
                open_run = False
            continue
        moving = norm > 0
        if (
            open_run
            and out
            and seg.stratum == out[-1].stratum
            and ((not moving and direction is None) or (moving and direction is not None))
            and (not moving or _norm(u / norm - direction) <= direction_tolerance)
        ):
            last = out[-1]
            extra = seg.duration if not moving else norm / speed * seg.duration
            out[-1] = Segment(last.stratum, last.duration + extra, last.u, last.label)
        else:
            out.append(seg)
            direction = u / norm if moving else None
            speed = norm
        open_run = (k + 1) not in keep
        mapping.append(len(out))
    return out, mapping


def coarse_plan(
    segments: Sequence[Segment], ends: Sequence[int], intervals: int
) -> tuple[list[Segment], list[int]]:
    """The plan re-cut into about ``intervals`` pieces at its own boundaries (compaction's guess).

    Cuts are kept at every stratum switch and every waypoint end; inside each stretch between
    them of duration ``D`` the cuts are the plan's boundaries nearest to ``max(1, round(intervals
    D / T))`` equal steps of time. A piece ``[b_j, b_{j+1})`` runs the average input ``sum u_k T_k
    / sum T_k`` for ``sum T_k`` (the net first-order motion; the bracket motion is lost, which is
    why the refinement starts its node states at the LS plan's states at the cuts).

    Returns
    -------
    segments : list of Segment
    cuts : list of int
        The boundaries of the input plan kept, ``0 = cuts[0] < ... < cuts[-1] = len(segments)``.
    """
    K = len(segments)
    T = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
    fixed = {0, K} | {int(e) for e in ends}
    fixed |= {k for k in range(1, K) if segments[k].stratum != segments[k - 1].stratum}
    fixed_sorted = sorted(fixed)
    cuts = set(fixed_sorted)
    total = float(T[-1]) if T[-1] > 0 else 1.0
    for a, b in zip(fixed_sorted[:-1], fixed_sorted[1:], strict=True):
        D = float(T[b] - T[a])
        pieces = max(1, int(round(intervals * D / total)))
        for j in range(1, pieces):
            t = T[a] + j * D / pieces
            k = int(np.clip(np.searchsorted(T, t), a + 1, b - 1)) if b - a > 1 else a
            if a < k < b:
                cuts.add(k)
    cuts_list = sorted(cuts)
    out = []
    for a, b in zip(cuts_list[:-1], cuts_list[1:], strict=True):
        D = float(T[b] - T[a])
        if D > 0:
            u = sum(np.asarray(s.u, dtype=float) * s.duration for s in segments[a:b]) / D
        else:
            u = np.asarray(segments[a].u, dtype=float)
        out.append(Segment(segments[a].stratum, D, tuple(float(v) for v in u), segments[a].label))
    return out, cuts_list


def coarse_path_constraints(
    constraints: Sequence[PathConstraint], cuts: Sequence[int]
) -> tuple[PathConstraint, ...]:
    """Path constraints of a plan moved onto its coarse plan (:func:`coarse_plan`'s ``cuts``).

    Piece ``j`` of the coarse plan runs the segments ``cuts[j] .. cuts[j+1] - 1``; a constraint on
    the segments ``S`` applies to every piece that runs one of them (``segments=None``, every
    segment, stays every piece).
    """
    out = []
    for c in constraints:
        if c.segments is None:
            out.append(c)
            continue
        pieces = frozenset(
            j
            for j, (a, b) in enumerate(zip(cuts[:-1], cuts[1:], strict=True))
            if any(k in c.segments for k in range(a, b))
        )
        out.append(dataclasses.replace(c, segments=pieces))
    return tuple(out)


def _coarse_request(
    plan: Sequence[Segment],
    waypoints: Sequence[WaypointLike],
    states: np.ndarray,
    pieces: int,
    path_constraints: Sequence[PathConstraint],
) -> tuple[list[Segment], list[WaypointLike], np.ndarray, tuple[PathConstraint, ...]]:
    """A refinement request moved onto the plan's coarse plan (:func:`coarse_plan`).

    ``states`` are the plan's states at its boundaries (``len(plan) + 1`` rows). Returns the
    coarse segments, the waypoints at the coarse boundaries (described points sit on cuts; other
    points, inserted by the segmenter, move to the nearest cut at or before them), the plan's
    states at the cuts and the path constraints on the coarse pieces.
    """
    ends = [int(w.segment_end) for w in waypoints]
    kept = [e for w, e in zip(waypoints, ends, strict=True) if w.kind == "described"]
    segments, cuts = coarse_plan(plan, kept, pieces)
    moved: list[WaypointLike] = [
        _at(w, int(np.searchsorted(cuts, e, side="right")) - 1)
        for w, e in zip(waypoints, ends, strict=True)
    ]
    return segments, moved, states[cuts], coarse_path_constraints(path_constraints, cuts)


def _node_states(boundary: np.ndarray, intervals: int, x0: np.ndarray) -> np.ndarray:
    """Multiple-shooting node states from states at the segment boundaries, linear in between.

    Node ``kN + j`` gets ``b_k + j / N (b_{k+1} - b_k)``; node 0 is ``x0``.
    """
    frac = np.arange(intervals)[:, None] / intervals
    inner = [a + frac * (b - a) for a, b in zip(boundary[:-1], boundary[1:], strict=True)]
    out = np.vstack([*inner, boundary[-1:]])
    out[0] = x0
    return out


def resample_inputs(
    source: Sequence[Segment], target: Sequence[Segment], intervals: int
) -> list[np.ndarray]:
    """The inputs of plan ``source`` on the mesh of ``target`` (``intervals`` per segment).

    Interval ``j`` of segment ``k`` of ``target`` spans ``[t_k + j T_k / N, t_k + (j + 1) T_k /
    N]``; it gets ``source``'s input at the interval's midpoint (the segment of ``source`` whose
    time span holds it; the last one past its end). Returns one ``N x m`` array per segment of
    ``target``.
    """
    ends = np.cumsum([s.duration for s in source])
    inputs = np.array([s.u for s in source], dtype=float)
    start = np.concatenate([[0.0], np.cumsum([s.duration for s in target])])
    out = []
    for k, seg in enumerate(target):
        mids = start[k] + (np.arange(intervals) + 0.5) * seg.duration / intervals
        idx = np.minimum(np.searchsorted(ends, mids, side="right"), len(source) - 1)
        out.append(inputs[idx])
    return out


@dataclass
class CoarseStart:
    """Outcome of :func:`coarse_start`: the coarse solution and what it cost.

    ``segments`` is the coarse NLP's solution as a plan (``COARSE_START_INTERVALS`` intervals per
    coarse piece) and ``inputs`` the same as arrays, or both None when IPOPT did not converge (the
    LS plan is then the initial guess, and ``status`` says why).
    """

    pieces: int
    status: str
    iterations: int
    """IPOPT iterations of every coarse solve."""
    solve_time: float
    build_time: float
    starts: int = 1
    ipopt_wall_time: float = 0.0
    """IPOPT's own wall time of the coarse solves (``t_wall_total``)."""
    ipopt_proc_time: float = 0.0
    """IPOPT's own process time of the coarse solves (``t_proc_total``)."""
    """Coarse solves run (least-squares and zero initial multipliers: 2); the best is kept."""
    segments: list[Segment] | None = None
    inputs: list[np.ndarray] | None = None
    times: np.ndarray | None = None
    """:func:`low_pass_start` only: the times of the cuts and the LS plan's ``states`` there."""
    states: np.ndarray | None = None


LOW_PASS_STATUS = "not solved (low-pass guess)"
"""``coarse_start_status`` of a :func:`low_pass_start`."""


def low_pass_start(
    plan: Sequence[Segment],
    waypoints: Sequence[WaypointLike],
    states: np.ndarray,
    options: RefinementOptions,
) -> CoarseStart | None:
    """The low-passed LS plan as the initial guess of a plan too short for :func:`coarse_start`.

    The plan is re-cut into ``P = min(coarse_start, floor(K / COARSE_START_MIN_RATIO))`` pieces
    (:func:`coarse_plan`, each running the plan's average input); the guess has those inputs on
    the NLP's mesh and node states interpolated linearly in time between the LS plan's
    ``states`` at the cuts. Not solved: where a coarse NLP would cost as much as the NLP itself.
    Used only for objective ``effort`` without contact or path rows (averaging the inputs
    flattens the lifts that contact rows ask for: on the 50 seeded hexapod goals the low-passed
    guess took 25 IPOPT iterations against 12 from the LS plan, both with least-squares initial
    multipliers). Measured on the 50 seeded
    unicycle goals: a median of 9 iterations against 10 from the LS plan, and goal 39 at +0.3 %
    of the reference instead of +14 %. None when ``P < 1`` or the objective is not ``effort``.
    """
    if options.objective != "effort" or options.coarse_start is None:
        return None
    pieces = min(options.coarse_start, int(len(plan) // COARSE_START_MIN_RATIO))
    if pieces < 1:
        return None
    ends = [int(w.segment_end) for w in waypoints if w.kind == "described"]
    segments, cuts = coarse_plan(plan, ends, pieces)
    times = np.concatenate([[0.0], np.cumsum([s.duration for s in plan])])[cuts]
    return CoarseStart(
        len(segments),
        LOW_PASS_STATUS,
        0,
        0.0,
        0.0,
        segments=segments,
        times=times,
        states=states[cuts],
    )


def _interpolate(times: np.ndarray, states: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``states`` (one row per entry of the increasing ``times``) interpolated linearly at ``at``
    (zero-length stretches keep their last state)."""
    return np.column_stack([np.interp(at, times, states[:, i]) for i in range(states.shape[1])])


def _node_times(durations: np.ndarray, intervals: int) -> np.ndarray:
    """Times of the multiple-shooting nodes: 0, then the end of every interval (``intervals``
    equal intervals per segment)."""
    return np.concatenate(
        [[0.0], np.cumsum(np.repeat(np.asarray(durations) / intervals, intervals))]
    )


def coarse_guess(
    nlp: ShootingNLP,
    coarse: CoarseStart,
    plan: Sequence[Segment],
    durations: np.ndarray,
    intervals: int,
    x0: np.ndarray,
) -> np.ndarray | None:
    """The fine NLP's initial guess from a :func:`coarse_start` or :func:`low_pass_start`.

    The coarse inputs sampled on the fine mesh (:func:`resample_inputs`), with node states
    interpolated in time between the LS plan's states at the cuts (low-pass) or rolled out under
    the fine NLP's RK4 (coarse solution). None when the coarse solve failed (the LS plan stays
    the guess).
    """
    if coarse.states is None and coarse.inputs is None:
        return None
    fine = resample_inputs(coarse.segments, plan, intervals)
    if coarse.states is not None:  # the low-passed plan itself (no pre-solve)
        states = _interpolate(coarse.times, coarse.states, _node_times(durations, intervals))
        states[0] = x0
    else:
        states = nlp.rollout(x0, fine, durations)
    return nlp.pack(fine, states, durations)


def coarse_start(
    system: StratifiedSystem,
    plan: Sequence[Segment],
    waypoints: Sequence[WaypointLike],
    states: np.ndarray,
    x0: np.ndarray,
    goal_states: Sequence[np.ndarray],
    options: RefinementOptions,
    path_constraints: Sequence[PathConstraint] = (),
) -> CoarseStart | None:
    """Solve the refinement on the plan's coarse plan: the initial guess of the fine NLP.

    The plan is re-cut into about ``options.coarse_start`` pieces (:func:`coarse_plan`: every
    stratum switch and waypoint kept, each piece running the plan's average input ``sum u_k T_k /
    sum T_k``, a low-pass of the LS plan that drops its bracket motions), the node states start at
    the plan's ``states`` at the cuts (linear in between), and the same objective and constraints
    are solved with ``COARSE_START_INTERVALS`` intervals per piece, fixed durations, an RK4
    step ``COARSE_START_STEP_FACTOR`` times ``options.max_step`` (a guess needs no more) and
    IPOPT's default barrier settings (the averaged plan is no near-optimal point to keep; with the
    warm-start settings 47 instead of 48 of the 50 seeded kinematic-car goals came within 2 % of
    the reference). It is solved from IPOPT's least-squares initial multipliers and, with
    ``options.warm_multipliers``, again from zero ones; the lower converged objective is kept
    (the two end in different basins: on 18 car goals of another seed 17 instead of 13 came
    within 2 % of the best optimum found). The fine NLP then starts from this solution's inputs
    sampled on its own mesh (:func:`resample_inputs`, node states rolled out under the fine NLP's
    RK4) with the warm-start settings; its reference ``z_warm`` (the regularisation term) stays
    the LS plan, so the NLP solved is the one the cold starts solve. Nothing here is
    re-simulated.

    Returns None (no pre-solve) unless ``options.coarse_start_applies``: objective ``effort`` and
    at least ``COARSE_START_MIN_RATIO`` plan segments per coarse piece.
    """
    if not options.coarse_start_applies(len(plan)):
        return None
    segments, moved, node_guess, coarse_paths = _coarse_request(
        plan, waypoints, states, options.coarse_start, path_constraints
    )
    if not options.coarse_start_applies(len(plan), len(segments)):
        return None
    copts = options.replace(
        intervals_per_segment=COARSE_START_INTERVALS,
        max_step=options.max_step * COARSE_START_STEP_FACTOR,
        durations="fixed",
        coarse_mesh=None,
        warm_barrier=False,
    )
    structure = build_structure(system, segments, moved, copts, coarse_paths)
    nlp, cached = get_nlp(system, structure, copts)
    build_time = 0.0 if cached else nlp.build_time
    durations = np.array([s.duration for s in segments])
    N = COARSE_START_INTERVALS
    warm_inputs = [np.tile(np.asarray(s.u, dtype=float), (N, 1)) for s in segments]
    warm_states = _node_states(node_guess, N, x0)
    z_warm = nlp.pack(warm_inputs, warm_states, durations)
    w_e, w_r, w_s = objective_weights(copts)
    selection = nlp.select_pieces(warm_states)
    p = nlp.parameters(x0, goal_states, durations, z_warm, w_e, w_r, selection, w_s)
    lbx, ubx, lbg, ubg = nlp.bounds(durations, copts)
    if copts.relax_dependent_goals:
        dependent = nlp.dependent_goal_rows(z_warm, p)
        lbg[dependent], ubg[dependent] = -np.inf, np.inf
    # IPOPT's least-squares initial multipliers, and (warm_multipliers) zero ones: two basins of
    # one cheap NLP; the lower converged objective is kept (the earlier one on a tie)
    runs = [nlp.solve(z_warm, p, lbx, ubx, lbg, ubg)]
    if options.warm_multipliers:
        runs.append(nlp.solve(z_warm, p, lbx, ubx, lbg, ubg, zero_multipliers=True))
    converged = [r for r in runs if r.ipopt_success and np.all(np.isfinite(r.z))]
    sol = min(converged, key=lambda r: r.objective) if converged else runs[0]
    out = CoarseStart(
        len(segments),
        sol.ipopt_status,
        sum(r.iterations for r in runs),
        sum(r.solve_time for r in runs),
        build_time,
        starts=len(runs),
        ipopt_wall_time=sum(r.ipopt_wall_time for r in runs),
        ipopt_proc_time=sum(r.ipopt_proc_time for r in runs),
    )
    if converged:
        out.segments = nlp.segments(sol.z, durations, [s.label for s in segments])
        out.inputs = nlp.unpack(sol.z, durations)[0]
    return out


def stratum_sequence(segments: Sequence[Segment]) -> list[str]:
    """Strata in visiting order, consecutive repeats merged."""
    out: list[str] = []
    for s in segments:
        if not out or out[-1] != s.stratum:
            out.append(s.stratum)
    return out


def initial_guess(
    nlp: ShootingNLP,
    kind: str,
    z_warm: np.ndarray,
    x0: np.ndarray,
    goals: Sequence[np.ndarray],
    goal_nodes: Sequence[int],
    durations: np.ndarray,
    noise_scale: float,
    seed: int | None,
) -> np.ndarray:
    """Initial guess ``kind`` on ``nlp`` (see the module docstring)."""
    if kind == "warm":
        return z_warm.copy()
    m = len(nlp.system.inputs)
    N, K = nlp.structure.intervals, nlp.structure.n_segments
    zero_inputs = [np.zeros((N, m)) for _ in range(K)]
    if kind == "zeros":
        return nlp.pack(zero_inputs, np.zeros((K * N + 1, nlp.n)), durations)
    if kind == "linear":
        t_nodes = _node_times(durations, N)
        t_knots = np.concatenate([[0.0], t_nodes[list(goal_nodes)]])
        x_knots = np.vstack([x0, *goals])
        order = np.argsort(t_knots, kind="stable")
        states = _interpolate(t_knots[order], x_knots[order], t_nodes)
        return nlp.pack(zero_inputs, states, durations)
    if kind == "noise":
        rng = np.random.default_rng(seed)
        z = noise_scale * rng.standard_normal(nlp.n_variables)
        if nlp.t_index is not None:
            z[nlp.t_index] = durations
        return z
    raise RefineInputError(f"refine: initial = {kind!r}; expected one of {INITIAL_GUESSES}")


def objective_weights(options: RefinementOptions) -> tuple[float, float, float]:
    """``(w_e, w_r, w_s)`` of the NLP for the named objective (``RefinementOptions.objective``).

    closeness: ``(effort_weight, warm_weight, 0)``; effort: ``(1, regularisation, 0)``; smooth:
    ``(1, regularisation, smooth_weight)``; time: ``(0, regularisation, 0)`` (the time term has
    weight 1).
    """
    if options.objective == "closeness":
        return options.effort_weight, options.warm_weight, 0.0
    if options.objective == "effort":
        return 1.0, options.regularisation, 0.0
    if options.objective == "smooth":
        return 1.0, options.regularisation, options.smooth_weight
    return 0.0, options.regularisation, 0.0


PATH_ROW_TOLERANCE = 1e-9
"""A path row below ``lower - PATH_ROW_TOLERANCE`` at IPOPT's last iterate is named in the
message of a failed solve (the constraints that could not be met)."""


def _violated_rows(nlp: ShootingNLP, z: np.ndarray, durations: np.ndarray) -> str:
    """``"; path constraints violated at its last iterate: pole (3 nodes, worst -0.02)"``, or
    "" when every path row holds (or the iterate is not finite)."""
    if not np.all(np.isfinite(z)):
        return ""
    out = ""
    if nlp.structure.path_rows:
        _, states, _ = nlp.unpack(z, durations)
        slack = nlp.path_values(states) - nlp.path_lower
        worst: dict[str, list[float]] = {}
        for row, value in zip(nlp.structure.path_rows, slack, strict=True):
            if value < -PATH_ROW_TOLERANCE:
                name = nlp.structure.path_constraints[row.constraint].name
                worst.setdefault(name, []).append(float(value))
        if worst:
            parts = [f"{name} ({len(v)} nodes, worst {min(v):.3g})" for name, v in worst.items()]
            out += "; path constraints violated at its last iterate: " + ", ".join(parts)
    if nlp.input_bounds_at is not None:
        lbx, ubx = nlp.input_bounds_at
        names = list(nlp.system.input_names)
        active: dict[str, int] = {}
        for k, s in enumerate(nlp.structure.strata):
            for a, j in enumerate(nlp.structure.active[s]):
                col = nlp.u_index[k][:, a]
                at = np.isfinite(lbx[col]) & (z[col] <= lbx[col] + PATH_ROW_TOLERANCE)
                at |= np.isfinite(ubx[col]) & (z[col] >= ubx[col] - PATH_ROW_TOLERANCE)
                active[names[j]] = active.get(names[j], 0) + int(np.count_nonzero(at))
        parts = [f"{name} ({count} intervals)" for name, count in active.items() if count]
        if parts:
            out += "; input bounds active at its last iterate: " + ", ".join(parts)
    return out


def _residuals(boundary: np.ndarray, nodes: Sequence[int], goals: Sequence[np.ndarray]):
    return [float(np.linalg.norm(boundary[i] - g)) for i, g in zip(nodes, goals, strict=True)]


def _misses(sim, ends, constrained, goal_states, options) -> bool:
    """The re-simulation misses a constrained point by more than the tolerance."""
    errs = _residuals(sim.boundary_states, [ends[i] for i in constrained], goal_states)
    return max(errs) > options.residual_tolerance or bool(sim.violations)


def refine(
    plan_segments: Sequence[Segment],
    system: StratifiedSystem,
    x0: Sequence[float],
    waypoints: Sequence[WaypointLike],
    options: RefinementOptions | None = None,
    **kw,
) -> RefineResult:
    """Refine an LS plan so that it meets its described points exactly, same stratum sequence.

    See :func:`refine_once` for the parameters. For objective ``time`` from the warm start, when
    the time NLP fails from the LS plan (its rows start active and IPOPT's restoration can fail:
    1 of 5 unicycle goals), the plan is first refined for ``effort`` (same options otherwise) and
    the time NLP started from that exact, smoother plan; the better of the two outcomes is
    returned (``message`` says which).
    """
    t0 = time.perf_counter()
    options = options or RefinementOptions()
    first = refine_once(plan_segments, system, x0, waypoints, options, **kw)
    if first.success or options.objective != "time" or kw.get("initial", "warm") != "warm":
        return first
    smooth = refine_once(
        plan_segments,
        system,
        x0,
        waypoints,
        options.replace(objective="effort", compact=False),
        **kw,
    )
    if not smooth.success:
        return first
    moved = [_at(w, end) for w, end in zip(waypoints, smooth.segment_ends, strict=True)]
    second = refine_once(
        smooth.segments,
        system,
        x0,
        moved,
        options.replace(intervals_per_segment=1, coarse_mesh=None),
        **kw,
    )
    if not second.success:
        return first
    second.minimum_time_before = first.minimum_time_before
    second.residual_before, second.residuals_before = first.residual_before, first.residuals_before
    second.message += " (time NLP from the effort-refined plan; from the LS plan: " + (
        first.ipopt_status + ")"
    )
    second.iterations += smooth.iterations + first.iterations
    second.wall_time = time.perf_counter() - t0
    return second


@dataclass
class _Waypoint:
    """A waypoint moved to another boundary (its ``segment_end``)."""

    state: Sequence[float]
    kind: str
    segment_end: int


def _at(w: WaypointLike, end: int) -> _Waypoint:
    return _Waypoint(w.state, w.kind, max(int(end), 1))


def within_input_bounds(
    segments: Sequence[Segment], system: StratifiedSystem, options: RefinementOptions
) -> tuple[list[Segment], int]:
    """The plan run slower where its inputs exceed the refinement's input bounds.

    A driftless segment ``(u, T)`` and ``(u / k, k T)`` follow the same path to the same end state
    (``x' = G(x) u``: the arc ``|u| t`` is the same), so a segment whose acting input ``u_j``
    exceeds its bound (``options.input_bound``, or ``options.input_bounds``' upper bound for
    ``u_j > 0``, lower bound for ``u_j < 0``) is slowed by the smallest ``k >= 1`` that puts
    every acting input within its bounds. Bounds that exclude 0 are not reached by slowing down
    and are left to the NLP. Returns the segments and how many were slowed.
    """
    if options.input_bound is None and not options.input_bounds:
        return list(segments), 0
    names = list(system.input_names)
    upper = np.full(len(names), np.inf)
    lower = np.full(len(names), -np.inf)
    if options.input_bound is not None:
        upper[:], lower[:] = options.input_bound, -options.input_bound
    for name, (lo, hi) in (options.input_bounds or {}).items():
        j = names.index(name)
        upper[j], lower[j] = min(upper[j], hi), max(lower[j], lo)
    around_zero = (lower <= 0.0) & (upper >= 0.0)
    out: list[Segment] = []
    slowed = 0
    for seg in segments:
        u = np.asarray(seg.u, dtype=float)
        act = system.strata[seg.stratum].active_inputs()
        k = 1.0
        for j in act:
            if not around_zero[j]:
                continue
            if u[j] > upper[j] > 0.0:
                k = max(k, u[j] / upper[j])
            elif u[j] < lower[j] < 0.0:
                k = max(k, u[j] / lower[j])
        if k > 1.0 and not seg.is_ramp:
            k *= 1.0 + INPUT_BOUND_SLOWDOWN_PAD
            out.append(
                dataclasses.replace(
                    seg, duration=seg.duration * k, u=tuple(float(v) for v in u / k)
                )
            )
            slowed += 1
        else:
            out.append(seg)
    return out, slowed


def _path_continuation(
    nlp: ShootingNLP,
    z0: np.ndarray,
    p: np.ndarray,
    lbx: np.ndarray,
    ubx: np.ndarray,
    lbg: np.ndarray,
    ubg: np.ndarray,
    warm_states: np.ndarray,
    direct: NLPSolution,
) -> tuple[list[NLPSolution], NLPSolution]:
    """Continuation on the path rows a warm start breaks: solve with their lower bounds moved
    toward the warm start, then back to the true bounds, each solve from the last iterate.

    Row ``r`` with lower bound ``l_r`` and warm-start value ``v_r < l_r`` gets the bound
    ``l_r + f (v_r - l_r) - PATH_CONTINUATION_PAD`` for the fractions ``f`` of
    :data:`PATH_CONTINUATION_FRACTIONS` (1: the warm start meets it, the last 0: the true bound);
    rows the warm start meets keep theirs. Every stage starts from the previous stage's iterate,
    which breaks the next stage's rows by at most a fraction step of the warm start's violation
    (a phase-1 path from the warm start into the feasible set, the effort objective kept). A
    stage that does not converge ends the continuation; its iterate is the result (a failure
    like the direct solve's).

    Returns
    -------
    earlier : list of NLPSolution
        The direct solve and the relaxed stages before the last solve.
    last : NLPSolution
        The last solve (the true bounds when every stage converged).
    """
    path = nlp.kinds == "path"
    lower = nlp.path_lower
    gap = np.minimum(nlp.path_values(warm_states) - lower, 0.0)
    earlier = [direct]
    z = z0
    last = direct
    for fraction in PATH_CONTINUATION_FRACTIONS:
        stage = lbg.copy()
        relax = fraction * gap - (PATH_CONTINUATION_PAD if fraction > 0 else 0.0)
        stage[path] = lower + np.where(gap < 0.0, relax, 0.0)
        last = nlp.solve(z, p, lbx, ubx, stage, ubg)
        if not last.ipopt_success or fraction == 0.0:
            break
        earlier.append(last)
        z = last.z
    return earlier, last


def refine_once(
    plan_segments: Sequence[Segment],
    system: StratifiedSystem,
    x0: Sequence[float],
    waypoints: Sequence[WaypointLike],
    options: RefinementOptions | None = None,
    *,
    initial: str = "warm",
    seed: int | None = 0,
    goals: Sequence[Sequence[float]] | None = None,
    path_constraints: Sequence[PathConstraint] = (),
    verify_system: StratifiedSystem | None = None,
    ls_simulation: HybridSimulation | None = None,
) -> RefineResult:
    """Refine an LS plan so that it meets its described points exactly, same stratum sequence.

    Parameters
    ----------
    plan_segments : sequence of Segment
        The LS plan: warm start, stratum sequence and (fixed or reference) durations.
    system : StratifiedSystem
    x0 : sequence of float
    waypoints : sequence of PlanWaypoint-like
        ``state``, ``kind`` and ``segment_end``; the ``described`` ones are met (all, or the last
        one with ``endpoints="final"``).
    options : RefinementOptions, optional
    initial : {"warm", "zeros", "linear", "noise"}
        Initial guess; the cold starts run on the same NLP (same reference ``z_warm``).
    seed : int or None
        Seed of the 'noise' guess.
    goals : sequence of states, optional
        Override the constrained points' states (one solver, many goals): one per constrained
        waypoint, in order.
    path_constraints : sequence of PathConstraint, optional
        ``max_k q_k(x) >= lower`` on the nodes of given segments (module docstring of
        :mod:`stratopt.refine.problem`).
    verify_system : StratifiedSystem, optional
        The system of the independent re-simulation (same states, inputs and strata as
        ``system``; default ``system``).
    ls_simulation : HybridSimulation, optional
        The independent re-simulation of ``plan_segments`` from ``x0`` on the verification
        system, already made (the plan's own, :func:`stratopt.pipeline.finish_solve`): its
        boundary states replace the LS plan's end-state integration (the same values bit for
        bit: an end state is the dense output's sample at the segment's end), and when it is a
        checked one (samples, flows) it is the kept LS plan's simulation of a failed refinement.
        Ignored unless it has one boundary state per segment end and starts at ``x0``.

    Returns
    -------
    RefineResult

    Raises
    ------
    RefineInputError
        Malformed requests only (lengths, unknown strata, options, a first stratum whose contacts
        do not hold at x0). Solver and verification failures give ``status == "failed"``.

    Notes
    -----
    The NLP is written out in :mod:`stratopt.refine.nlp`, its constraints in
    :mod:`stratopt.refine.problem`.
    """
    t_start = time.perf_counter()
    options = options or RefinementOptions()
    if initial not in INITIAL_GUESSES:
        raise RefineInputError(f"refine: initial = {initial!r}; expected one of {INITIAL_GUESSES}")
    plan_segments = list(plan_segments)
    validate_request(system, plan_segments, x0, waypoints)
    path_constraints = tuple(path_constraints)
    validate_path_constraints(system, path_constraints, len(plan_segments))
    if verify_system is not None and (
        verify_system.state_names != system.state_names
        or verify_system.input_names != system.input_names
        or set(verify_system.strata) != set(system.strata)
    ):
        raise RefineInputError(
            f"refine: verify_system {verify_system.name} must have the states, inputs and strata "
            f"of {system.name}"
        )
    x0 = np.asarray(x0, dtype=float)
    simulator = HybridSimulator(verify_system or system)
    t_v = time.perf_counter()
    original, original_ends = plan_segments, [int(w.segment_end) for w in waypoints]
    # the LS plan's end states (residual_before, coarse_mesh node guess); its samples and hybrid
    # checks only when it is kept (a failed refinement, fallback_simulation below)
    reuse = (
        ls_simulation is not None
        and len(ls_simulation.boundary_states) == len(original) + 1
        and np.array_equal(ls_simulation.boundary_states[0], x0)
    )
    checked_ls = reuse and (
        isinstance(ls_simulation, DeferredDenseSimulation)  # checked; dense part on first use
        or len(ls_simulation.flows) == len(original)
    )
    ls_sim = ls_simulation if reuse else simulator.run(x0, original, check=False, ends_only=True)
    verify_time = time.perf_counter() - t_v
    node_guess = None
    plan_states = ls_sim.boundary_states  # the LS plan's states at the boundaries of plan_segments
    # a warm start beyond the input bounds is slowed down onto them: the same path, so the same
    # boundary states (the NLP's fixed durations are then long enough for bounded inputs)
    plan_segments, slowed = within_input_bounds(plan_segments, system, options)
    if options.coarse_mesh is not None:
        plan_segments, waypoints, node_guess, path_constraints = _coarse_request(
            plan_segments, waypoints, plan_states, options.coarse_mesh, path_constraints
        )
        plan_states = node_guess
    structure = build_structure(system, plan_segments, waypoints, options, path_constraints)
    constrained = [g.waypoint for g in structure.goals]
    if goals is None:
        goal_states = [np.asarray(waypoints[i].state, dtype=float) for i in constrained]
    else:
        if len(goals) != len(constrained):
            raise RefineInputError(
                f"refine: {len(goals)} goals given for {len(constrained)} constrained waypoints"
            )
        goal_states = [np.asarray(g, dtype=float) for g in goals]
        for i, g in enumerate(goal_states):
            if g.shape != (system.n,) or not np.all(np.isfinite(g)):
                raise RefineInputError(f"refine: goals[{i}] must be {system.n} finite values")
    durations = np.array([s.duration for s in plan_segments])
    labels = [s.label for s in plan_segments]
    # the NLP is built after the goal check and the coarse start (the IPOPT instance it builds
    # first depends on the guess); results returned before that report no NLP
    cached, build_time = False, 0.0
    sizes = {"n_variables": 0, "n_constraints": 0, "path_rows": len(structure.path_rows)}

    before = _residuals(
        ls_sim.boundary_states, [original_ends[i] for i in constrained], goal_states
    )

    def result(status: str, message: str, **kw) -> RefineResult:
        segs = kw.pop("segments", original)
        pre: CoarseStart | None = kw.pop("coarse_start", None)
        if pre is not None and pre.states is not None:
            message += f" (initial guess: the LS plan averaged over {pre.pieces} pieces)"
        elif pre is not None:
            message += (
                f" (initial guess: the refinement on {pre.pieces} coarse pieces, IPOPT "
                f"{pre.status} in {pre.iterations} iterations"
                + (f", the better of {pre.starts} starts" if pre.starts > 1 else "")
                + ("" if pre.inputs is not None else "; the LS plan instead")
                + ")"
            )
        kept_time = 0.0
        if "simulation" not in kw:  # the kept LS plan: its checked, sampled re-simulation
            t_k = time.perf_counter()
            if segs is not original:
                kw["simulation"] = None
            elif checked_ls:
                kw["simulation"] = ls_simulation
            else:
                kw["simulation"] = simulator.run(x0, original)
            kept_time = time.perf_counter() - t_k
        return RefineResult(
            status=status,
            message=message,
            success=status == STATUS_CONVERGED,
            segments=list(segs),
            refined_segments=kw.pop("refined_segments", None),
            initial=initial,
            ipopt_status=kw.pop("ipopt_status", "not_run"),
            iterations=kw.pop("iterations", 0),
            objective=kw.pop("objective", float("nan")),
            effort=effort(segs),
            wall_time=time.perf_counter() - t_start,
            build_time=build_time,
            solve_time=kw.pop("solve_time", 0.0),
            ipopt_wall_time=kw.pop("ipopt_wall_time", 0.0),
            ipopt_proc_time=kw.pop("ipopt_proc_time", 0.0),
            verify_time=kw.pop("verify_time", verify_time) + kept_time,
            cached=cached,
            residual_before=max(before),
            residual_after=kw.pop("residual_after", max(before)),
            residuals_before=before,
            residuals_after=kw.pop("residuals_after", before),
            same_stratum_sequence=kw.pop("same_stratum_sequence", True),
            violations=kw.pop("violations", []),
            waypoints=constrained,
            relaxed_goal_components=kw.pop("relaxed_goal_components", 0),
            path_min_warm=kw.pop("path_min_warm", None),
            simulation=kw.pop("simulation"),
            objective_name=options.objective,
            segment_ends=(
                list(original_ends)
                if segs is original or "segment_ends" not in kw
                else kw.pop("segment_ends")
            ),
            compacted_from=kw.pop("compacted_from", 0) if segs is not original else 0,
            total_time=float(sum(sg.duration for sg in segs)),
            minimum_time=timed(segs),
            minimum_time_before=timed(original),
            coarse_start_pieces=pre.pieces if pre is not None else 0,
            coarse_start_iterations=pre.iterations if pre is not None else 0,
            coarse_start_status=pre.status if pre is not None else "",
            **sizes,
        )

    def timed(segs) -> float | None:
        if options.objective != "time":
            return None
        return rest_to_rest_time(segs, system.input_names, options)

    # goals that contradict a contact constraint at their node: infeasible before any solve
    for goal, g in zip(structure.goals, goal_states, strict=True):
        for comp, contact, value in goal.fixed:
            if abs(g[comp] - value) > CONTACT_CHECK_TOLERANCE:
                return result(
                    STATUS_FAILED,
                    f"infeasible: waypoint {goal.waypoint} asks {system.state_names[comp]} = "
                    f"{g[comp]:.6g}, but contact {contact} holds there "
                    f"({system.state_names[comp]} = {value:.6g}); LS plan kept",
                    ipopt_status="Infeasible_Goal",
                )

    coarse: CoarseStart | None = None
    if initial == "warm" and options.coarse_start is not None:
        coarse = coarse_start(
            system,
            plan_segments,
            waypoints,
            plan_states,
            x0,
            goal_states,
            options,
            path_constraints,
        )
        if coarse is None and not structure.rows and not structure.path_rows:
            coarse = low_pass_start(plan_segments, waypoints, plan_states, options)
    solved_guess = coarse is not None and coarse.inputs is not None
    # IPOPT's warm-start barrier settings serve the warm start only; cold starts get the defaults.
    # The time objective's warm start sits on its rows (s_i = b_i): IPOPT's default barrier there
    # (measured on the unicycle: restoration failed with the warm-start settings)
    solver_options = options.replace(
        warm_barrier=options.warm_barrier and initial == "warm" and options.objective != "time"
    )
    # zero initial multipliers serve an effort warm start from the LS plan or its low-pass, not
    # from a coarse solution (RefinementOptions.warm_multipliers)
    zero_multipliers = (
        options.warm_multipliers
        and initial == "warm"
        and options.objective == "effort"
        and not solved_guess
    )
    nlp, cached = get_nlp(system, structure, solver_options, zero_multipliers)
    build_time = 0.0 if cached else nlp.build_time
    sizes.update(n_variables=nlp.n_variables, n_constraints=nlp.n_constraints)

    N = options.intervals_per_segment
    warm_inputs = [np.tile(np.asarray(s.u, dtype=float), (N, 1)) for s in plan_segments]
    if node_guess is None:
        warm_states = nlp.rollout(x0, warm_inputs, durations)
    else:
        warm_states = _node_states(node_guess, N, x0)
    z_warm = nlp.pack(warm_inputs, warm_states, durations)
    z0 = initial_guess(
        nlp,
        initial,
        z_warm,
        x0,
        goal_states,
        [g.node for g in structure.goals],
        durations,
        options.noise_scale,
        seed,
    )
    if coarse is not None:
        build_time += coarse.build_time
        guess = coarse_guess(nlp, coarse, plan_segments, durations, N, x0)
        if guess is not None:
            z0 = guess
    selection = nlp.select_pieces(warm_states)
    w_e, w_r, w_s = objective_weights(options)
    p = nlp.parameters(x0, goal_states, durations, z_warm, w_e, w_r, selection, w_s)
    lbx, ubx, lbg, ubg = nlp.bounds(durations, options)
    relaxed = 0
    if options.relax_dependent_goals:
        dependent = nlp.dependent_goal_rows(z_warm, p)
        lbg[dependent], ubg[dependent] = -np.inf, np.inf
        relaxed = int(np.count_nonzero(dependent))
    path_min = None
    if structure.path_rows:
        path_min = float(np.min(nlp.path_values(warm_states) - nlp.path_lower))
    sol = nlp.solve(z0, p, lbx, ubx, lbg, ubg, zero_multipliers=zero_multipliers)
    earlier: list[NLPSolution] = []  # solves before the one whose iterate is kept
    if not sol.ipopt_success and path_min is not None and path_min < 0.0:
        # the warm start breaks path rows and the direct solve failed: continuation on them
        earlier, sol = _path_continuation(nlp, z0, p, lbx, ubx, lbg, ubg, warm_states, sol)
    solved = {
        "ipopt_status": sol.ipopt_status,
        "iterations": sum(s.iterations for s in (*earlier, sol))
        + (coarse.iterations if coarse else 0),
        "objective": sol.objective,
        "solve_time": sum(s.solve_time for s in (*earlier, sol))
        + (coarse.solve_time if coarse else 0.0),
        "ipopt_wall_time": sum(s.ipopt_wall_time for s in (*earlier, sol))
        + (coarse.ipopt_wall_time if coarse else 0.0),
        "ipopt_proc_time": sum(s.ipopt_proc_time for s in (*earlier, sol))
        + (coarse.ipopt_proc_time if coarse else 0.0),
        "relaxed_goal_components": relaxed,
        "path_min_warm": path_min,
        "coarse_start": coarse,
    }
    continued = (
        f" (the direct solve ended with {earlier[0].ipopt_status}; then continuation on the "
        f"path rows the warm start broke, {len(earlier) - 1} relaxed solve(s) before this one)"
        if earlier
        else ""
    ) + (
        f"; {slowed} warm-start segment(s) slowed down onto the input bounds (the same path)"
        if slowed
        else ""
    )
    if not np.all(np.isfinite(sol.z)):
        return result(
            STATUS_FAILED,
            f"IPOPT ended with {sol.ipopt_status} and non-finite values; LS plan kept",
            **solved,
        )
    refined = nlp.segments(sol.z, durations, labels)
    if options.objective == "time":
        refined = at_minimum_time(refined, system.input_names, options)
    if not sol.ipopt_success:
        # the iterate is not a plan; re-simulating a diverged iterate can take very long (stiff)
        return result(
            STATUS_FAILED,
            f"IPOPT did not converge ({sol.ipopt_status}, {sol.iterations} iterations)"
            f"{continued}{_violated_rows(nlp, sol.z, durations)}; LS plan kept",
            refined_segments=refined,
            residual_after=float("nan"),
            residuals_after=[float("nan")] * len(before),
            **solved,
        )
    N_ends = [int(w.segment_end) * N for w in waypoints]
    same = stratum_sequence(refined) == stratum_sequence(plan_segments)
    full_plan, full_ends = refined, N_ends
    compacted_from = 0
    if options.compacts:
        compacted, mapping = compact(refined, N_ends)
        if len(compacted) < len(refined):
            refined, N_ends = compacted, [mapping[e] for e in N_ends]
            compacted_from = len(full_plan)
    t_v = time.perf_counter()
    # checked, independent re-simulation; without contacts (no hybrid check) and path rows (whose
    # dense check reads the samples next) its samples and dense output are integrated when first
    # read (DeferredDenseSimulation)
    run_sim = simulator.run if path_constraints else simulator.run_deferred
    try:
        sim = run_sim(x0, refined)
        if compacted_from and _misses(sim, N_ends, constrained, goal_states, options):
            # compaction moved an end point beyond the tolerance: the full refined plan instead
            refined, N_ends, compacted_from = full_plan, full_ends, 0
            sim = run_sim(x0, refined)
    except (StratoptError, ValueError, OverflowError) as exc:
        return result(
            STATUS_FAILED,
            f"IPOPT ended with {sol.ipopt_status}; re-simulating its iterate failed ({exc}); "
            "LS plan kept",
            refined_segments=refined,
            **solved,
        )
    verify_time += time.perf_counter() - t_v
    after = _residuals(sim.boundary_states, [N_ends[i] for i in constrained], goal_states)
    checks = {
        "refined_segments": refined,
        "residual_after": max(after),
        "residuals_after": after,
        "same_stratum_sequence": same,
        "violations": list(sim.violations),
        "verify_time": verify_time,
        "segment_ends": N_ends,
        "compacted_from": compacted_from,
    }
    problems = []
    if max(after) > options.residual_tolerance:
        problems.append(
            f"re-simulated end-point error {max(after):.3g} exceeds {options.residual_tolerance:g}"
        )
    if sim.violations:
        problems.append(f"hybrid checks failed: {'; '.join(sim.violations[:3])}")
    if not same:
        problems.append("the stratum sequence changed")
    if problems:
        return result(STATUS_FAILED, "; ".join(problems) + "; LS plan kept", **solved, **checks)
    return result(
        STATUS_CONVERGED,
        f"IPOPT {sol.ipopt_status} in {sol.iterations} iterations{continued}; re-simulated "
        f"end-point error {max(before):.3g} -> {max(after):.3g}",
        segments=refined,
        simulation=sim,
        **solved,
        **checks,
    )
