"""The minimum-time motion by multiple shooting, solved by IPOPT (CasADi).

Discretisation of :class:`~stratopt.motion.problem.MotionProblem`: phase ``p`` has ``N_p``
intervals of equal length ``h_p = T_p / N_p`` (``N_p`` a multiple of 4, :func:`intervals_for`), nodes
numbered globally ``i = 0..I``. Decision variables: the node states ``X_i``, the node inputs
``U_i`` (the motion's input is linear in time between nodes, so ``u`` is continuous by
construction) and the durations ``T_p``.

NLP::

    min   sum_p T_p  +  w_s sum_i |U_{i+1} - U_i|^2
    s.t.  X_{i+1} = Psi^{M_p}_{S_p}(X_i, U_i, U_{i+1}, h_p)        (continuity; X_0 = x0)
          -amax_j h_p <= U_{i+1,j} - U_{i,j} <= amax_j h_p          (acting inputs j of S_p)
          -vmax_j <= U_{i,j} <= vmax_j;  U_{i,j} = 0 where input j does not act, and U_0 = U_I = 0
          X[goal node][c] = g[c];  contact rows;  phi_c(X_mid) >= h (clearance)
          T_p >= T_min

``Psi^M`` is ``M`` classical RK4 steps of ``x' = f_S(x, u(tau))`` with the input linear in
``tau`` across the interval (stage inputs at ``tau``, ``tau + h/2``, ``tau + h``). Since the
velocity bound holds at the nodes and ``u`` is linear between them, it holds everywhere; the
acceleration bound is exact (``u'`` is constant on an interval). ``w_s`` is a small
regularisation (:data:`SMOOTH_WEIGHT`): without it the minimum-time problem is singular where the
limits are not active and IPOPT wanders.

The warm start comes from the plan: node states on the plan's own re-simulated path (uniform in
plan time within a phase), each phase's duration the plan's rest-to-rest minimum time, the inputs
the plan's scaled to that duration. After IPOPT the motion is re-simulated independently
(:func:`~stratopt.motion.result.check_motion`); when the end points miss the tolerance because
RK4's error is too large, the substeps are doubled and the NLP solved again from the solution.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stratopt.errors import StratoptError
from stratopt.motion.problem import MotionProblem
from stratopt.motion.result import (
    STATUS_CONVERGED,
    STATUS_FAILED,
    MotionResult,
    check_motion,
)
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulator
from stratopt.stopping import check_stop, remaining_time
from stratopt.systems.compile import to_casadi
from stratopt.timing.profiles import rest_to_rest_terms

MIN_INTERVALS = 4
"""Fewest intervals of a phase."""
MAX_INTERVALS = 16
"""Most intervals of a phase."""
INTERVALS_PER_SEGMENT = 2
"""Intervals per plan segment of a phase, between :data:`MIN_INTERVALS` and :data:`MAX_INTERVALS`."""
MAX_STEP = 1e-2
"""Longest RK4 substep (seconds) at the warm start's durations."""
MAX_SUBSTEPS = 256
SMOOTH_WEIGHT = 1e-6
"""Weight ``w_s`` of the input changes next to the total time (seconds)."""
TIME_SCALES = (1.0, 0.5, 0.3, 0.2)
"""The multistart's warm-start durations, as multiples of the plan's rest-to-rest minimum time
(the motion's optimum is 0.26 to 0.37 of it on the 50 unicycle comparison goals)."""
MULTISTART_INTERVALS = 64
"""A problem whose default discretisation has at most this many intervals is multistarted."""
MULTISTART_SECONDS = 20.0
"""No further start begins once the solve has taken this long (wall time): the 8 starts of a
unicycle goal take 1 to 2 s, trailer_far_compact's first start alone 35 s."""
FINE_FACTOR = 4
"""The multistart's second discretisation: this many times the default intervals per phase."""
MAX_FINE_INTERVALS = 64
"""Most intervals per phase of the fine discretisation."""
QUARTERS = 4
"""Intervals per phase come in multiples of this: a lift phase of the optimal motion accelerates
and decelerates at the limit in each half (up to the clearance at the middle and back down), so
its switching times sit at the quarter points (with multiples of 2 the hexapod's motion was
6.07 % above the reference on every goal measured, with 4 it met it)."""
MIN_PHASE_DURATION = 1e-6
"""Lower bound of every phase's duration (seconds)."""
MAX_PHASE_DURATION = 1e4
"""Upper bound of every phase's duration (seconds): a plan file's segment limit."""
RESIDUAL_TOLERANCE = 1e-9
MAX_REFINEMENTS = 3
"""Times the substeps are doubled when the re-simulated end points miss the tolerance."""
IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
MAX_TIGHTENINGS = 3
"""Times a path constraint violated between nodes is raised and the NLP solved again."""
TIGHTENING_FACTOR = 2.0
"""A constraint violated by ``v`` between nodes is raised by this factor times ``v``."""


@dataclass(frozen=True)
class MotionOptions:
    """Settings of :func:`solve_motion`.

    Attributes
    ----------
    intervals : int or None
        ``N_p`` for every phase (rounded up to a multiple of 4); None chooses per phase
        (:func:`intervals_for`).
    max_step : float
        Longest RK4 substep at the warm start's durations.
    smooth_weight : float
        ``w_s``.
    residual_tolerance : float
        Largest re-simulated end-point error accepted.
    tolerance, max_iterations, max_wall_time
        IPOPT's ``tol``, ``max_iter`` and ``max_wall_time``.
    expand : bool
        CasADi's ``expand`` of the NLP into SX (faster iterations, a much slower build: off).
    lift_clearance : bool
        Impose the clearance rows (the problem's legs lifted as high as the plan lifts them).
    multistart, multistart_intervals, multistart_seconds, time_scales, fine_factor
        The multistart of :func:`solve_motion`.
    """

    intervals: int | None = None
    max_step: float = MAX_STEP
    smooth_weight: float = SMOOTH_WEIGHT
    residual_tolerance: float = RESIDUAL_TOLERANCE
    tolerance: float = 1e-10
    max_iterations: int = 3000
    max_wall_time: float = 600.0
    expand: bool = False
    lift_clearance: bool = True
    multistart: bool = True
    multistart_intervals: int = MULTISTART_INTERVALS
    multistart_seconds: float = MULTISTART_SECONDS
    time_scales: tuple[float, ...] = TIME_SCALES
    fine_factor: int = FINE_FACTOR


def intervals_for(segment_count: int) -> int:
    """``N_p``: :data:`INTERVALS_PER_SEGMENT` per plan segment, clipped, rounded up to a multiple
    of :data:`QUARTERS`."""
    n = min(max(INTERVALS_PER_SEGMENT * segment_count, MIN_INTERVALS), MAX_INTERVALS)
    return n + (-n) % QUARTERS


def _dynamics(problem: MotionProblem, stratum: str) -> ca.Function:
    """``f_S(x, u)`` with all ``m`` inputs (those not acting have no effect)."""
    system = problem.system
    x = ca.SX.sym("x", system.n)
    u = ca.SX.sym("u", len(system.inputs))
    symbols = {s: x[i] for i, s in enumerate(system.states)}
    symbols.update({s: u[j] for j, s in enumerate(system.inputs)})
    f = system.substituted(system.strata[stratum].dynamics)
    return ca.Function(
        "f", [x, u], [ca.vertcat(*[to_casadi(f[i], symbols) for i in range(system.n)])]
    )


def ramp_rk4(f: ca.Function, substeps: int) -> ca.Function:
    """``Psi(x, u_a, u_b, h)``: ``substeps`` RK4 steps of ``x' = f(x, u_a + (u_b - u_a) tau / h)``."""
    n, m = f.size1_in(0), f.size1_in(1)
    x, ua, ub, h = ca.SX.sym("x", n), ca.SX.sym("ua", m), ca.SX.sym("ub", m), ca.SX.sym("h")
    dt = h / substeps
    y = x
    for k in range(substeps):
        s0, s1 = k / substeps, (k + 0.5) / substeps
        s2 = (k + 1) / substeps
        u0, u1, u2 = ua + (ub - ua) * s0, ua + (ub - ua) * s1, ua + (ub - ua) * s2
        k1 = f(y, u0)
        k2 = f(y + dt / 2 * k1, u1)
        k3 = f(y + dt / 2 * k2, u1)
        k4 = f(y + dt * k3, u2)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(f"Psi_{substeps}", [x, ua, ub, h], [y])


class _Layout:
    """Node numbering of a discretised problem."""

    def __init__(self, problem: MotionProblem, intervals: list[int]):
        self.N = intervals
        self.start = np.concatenate([[0], np.cumsum(intervals)]).astype(int)
        self.I = int(self.start[-1])
        self.phase_of = np.repeat(np.arange(len(intervals)), intervals)
        n, m = problem.system.n, len(problem.system.inputs)
        self.n, self.m = n, m
        self.nx = n * (self.I + 1)
        self.nu = m * (self.I + 1)
        self.n_variables = self.nx + self.nu + len(intervals)

    def unpack(self, z: np.ndarray):
        X = z[: self.nx].reshape(self.I + 1, self.n)
        U = z[self.nx : self.nx + self.nu].reshape(self.I + 1, self.m)
        return X, U, z[self.nx + self.nu :]


def _forced_zero(problem: MotionProblem, layout: _Layout) -> np.ndarray:
    """(I+1, m) mask of node inputs fixed to 0 (not acting, or at a switch or an end)."""
    zero = np.zeros((layout.I + 1, layout.m), dtype=bool)
    for p, ph in enumerate(problem.phases):
        inactive = np.array([j not in ph.active for j in range(layout.m)])
        a, b = layout.start[p], layout.start[p + 1]
        zero[a : b + 1] |= inactive
        zero[a] |= problem.inactive_at_switch(p)
    zero[layout.I] |= problem.inactive_at_switch(problem.n_phases)
    return zero


def _warm_start(
    problem: MotionProblem, layout: _Layout, zero: np.ndarray, scale: float = 1.0
) -> np.ndarray:
    """``z`` from the plan (module docstring), each phase's duration ``scale`` times the plan's
    rest-to-rest minimum time (the inputs scaled to it, within their bounds)."""
    segs = problem.segments
    # SciPy's DOP853 (the reference integrator): IPOPT's path from this start amplifies
    # rounding-level changes of the states (the committed motions were solved from it)
    sim = HybridSimulator(problem.system, integrator="scipy").run(
        problem.x0, segs, check=False, samples_per_segment=2
    )
    plan_ends = np.asarray(sim.times, dtype=float)
    X = np.empty((layout.I + 1, layout.n))
    U = np.zeros((layout.I + 1, layout.m))
    T = np.empty(problem.n_phases)
    for p, ph in enumerate(problem.phases):
        T[p] = max(scale * _rest_to_rest(problem, segs[ph.first : ph.last]), MIN_PHASE_DURATION)
        scale = ph.plan_duration / T[p] if T[p] > 0 else 0.0
        N, a = layout.N[p], layout.start[p]
        times = np.linspace(plan_ends[ph.first], plan_ends[ph.last], N + 1)
        for j, t in enumerate(times):
            k = int(np.clip(np.searchsorted(plan_ends, t, side="right") - 1, ph.first, ph.last - 1))
            X[a + j] = sim.states_at(k, np.array([t - plan_ends[k]]))[0]
            U[a + j] = np.asarray(segs[k].u, dtype=float) * scale
    lo, hi = problem.input_bounds()
    U = np.clip(U, lo, hi)
    U[zero] = 0.0
    X[0] = problem.x0
    return np.concatenate([X.ravel(), U.ravel(), T])


def _rest_to_rest(problem: MotionProblem, segments) -> float:
    """The rest-to-rest minimum time of plan segments under the limits (closed form)."""
    vinv = np.where(np.isfinite(problem.vmax), 1.0 / problem.vmax, 0.0)
    ainv = np.where(np.isfinite(problem.amax), 1.0 / problem.amax, 0.0)
    total = 0.0
    for s in segments:
        w = np.abs(np.asarray(s.u, dtype=float)) * s.duration
        b, a = rest_to_rest_terms(float(np.max(w * vinv)), float(np.max(w * ainv)))
        total += float(b + a)
    return total


class MotionNLP:
    """The NLP of the module docstring for fixed intervals and substeps, built once."""

    def __init__(
        self,
        problem: MotionProblem,
        intervals: list[int],
        substeps: list[int],
        options: MotionOptions,
        warm: np.ndarray | None = None,
        raised: dict[int, float] | None = None,
    ):
        t0 = time.perf_counter()
        self.problem = problem
        self.layout = L = _Layout(problem, intervals)
        self.substeps = substeps
        system = problem.system
        n, m, I = L.n, L.m, L.I
        z = ca.MX.sym("z", L.n_variables)
        X = ca.reshape(z[: L.nx], n, I + 1)
        U = ca.reshape(z[L.nx : L.nx + L.nu], m, I + 1)
        T = z[L.nx + L.nu :]
        share = ca.DM(  # h_i = T_{p(i)} / N_{p(i)}
            ca.Sparsity.triplet(I, len(L.N), list(range(I)), L.phase_of.tolist()),
            (1.0 / np.array(L.N, dtype=float)[L.phase_of]).tolist(),
        )
        h = ca.reshape(ca.mtimes(share, T), 1, I)
        g, lbg, ubg = [], [], []

        def rows(expr, lo, hi):
            expr = ca.vec(expr)
            g.append(expr)
            lbg.append(np.broadcast_to(lo, (expr.shape[0],)).astype(float))
            ubg.append(np.broadcast_to(hi, (expr.shape[0],)).astype(float))

        # continuity, one mapped call per (stratum, substeps)
        groups: dict[tuple[str, int], list[int]] = {}
        for p, ph in enumerate(problem.phases):
            groups.setdefault((ph.stratum, substeps[p]), []).extend(
                range(L.start[p], L.start[p + 1])
            )
        fs = {s: _dynamics(problem, s) for s in {ph.stratum for ph in problem.phases}}
        for (s, M), members in groups.items():
            idx = np.array(members)
            psi = ramp_rk4(fs[s], M).map(idx.size)
            nxt = psi(
                X[:, idx.tolist()], U[:, idx.tolist()], U[:, (idx + 1).tolist()], h[:, idx.tolist()]
            )
            rows(X[:, (idx + 1).tolist()] - nxt, 0.0, 0.0)
        # accelerations
        D = U[:, 1:] - U[:, :-1]
        for j in range(m):
            if not math.isfinite(problem.amax[j]):
                continue
            acting = [i for i in range(I) if j in problem.phases[L.phase_of[i]].active]
            if acting:
                dj, hj = D[j, acting], h[0, acting] * problem.amax[j]
                rows(hj - dj, 0.0, np.inf)
                rows(hj + dj, 0.0, np.inf)
        # goals
        for goal in problem.goals:
            node = int(L.start[goal.phase + 1])
            rows(X[list(goal.components), node] - ca.DM(goal.values), 0.0, 0.0)
        # contacts
        contacts = list(system.contacts)
        if contacts:
            xs = ca.SX.sym("x", n)
            symbols = {s: xs[i] for i, s in enumerate(system.states)}
            level = {
                c: ca.Function(
                    f"phi_{k}",
                    [xs],
                    [to_casadi(system.substituted(system.contacts[c].level), symbols)],
                )
                for k, c in enumerate(contacts)
            }
            made_next = {
                (r.phase - 1, r.contact) for r in problem.contact_rows if r.kind == "event"
            }
            for r in problem.contact_rows:
                a, N = int(L.start[r.phase]), L.N[r.phase]
                if r.kind == "event":
                    nodes = [a]
                elif r.kind == "held":
                    nodes = list(range(a + 1, a + N + 1))
                else:
                    last = N if (r.phase, r.contact) not in made_next else N - 1
                    nodes = list(range(a + 1, a + last + 1))
                if not nodes:
                    continue
                values = level[r.contact].map(len(nodes))(X[:, nodes])
                lo = 0.0
                rows(values, lo, 0.0 if r.kind != "free" else np.inf)
            for c in problem.clearances if options.lift_clearance else ():
                node = int(L.start[c.phase]) + L.N[c.phase] // 2
                rows(level[c.contact](X[:, node]), c.height, np.inf)
        # the user's path constraints at every node after the start, the piece of each row the
        # one largest at the warm start (as in the refinement), raised where the dense check
        # found them violated between nodes
        xs = ca.SX.sym("x", n)
        symbols = {s: xs[i] for i, s in enumerate(system.states)}
        X_warm = L.unpack(warm)[0] if warm is not None else None
        for ci, c in enumerate(problem.path_constraints):
            pieces = [
                ca.Function(f"q_{ci}_{k}", [xs], [to_casadi(system.substituted(q), symbols)])
                for k, q in enumerate(c.pieces)
            ]
            lower = float(c.lower) + float((raised or {}).get(ci, 0.0))
            chosen = np.zeros(I, dtype=int)
            if len(pieces) > 1 and X_warm is not None:
                values = np.array([np.asarray(q.map(I)(X_warm[1:].T)).ravel() for q in pieces])
                chosen = np.argmax(values, axis=0)
            for k, q in enumerate(pieces):
                nodes = (np.flatnonzero(chosen == k) + 1).tolist()
                if nodes:
                    rows(q.map(len(nodes))(X[:, nodes]), lower, np.inf)
        objective = ca.sum1(T) + options.smooth_weight * ca.sumsqr(D)
        self.g = ca.vertcat(*g)
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        ipopt = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "record_time": True,  # t_wall_total, t_proc_total: IPOPT's own time (last_ipopt)
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": options.tolerance,
            "ipopt.constr_viol_tol": 1e-12,
            "ipopt.max_iter": options.max_iterations,
            "error_on_fail": False,
            "expand": options.expand,
        }
        remaining = remaining_time()
        wall = options.max_wall_time if remaining is None else min(remaining, options.max_wall_time)
        ipopt["ipopt.max_wall_time"] = max(wall, 1e-3)
        self.solver = ca.nlpsol("motion", "ipopt", {"x": z, "f": objective, "g": self.g}, ipopt)
        zero = _forced_zero(problem, L)
        lbx = np.full(L.n_variables, -np.inf)
        ubx = np.full(L.n_variables, np.inf)
        lbx[:n], ubx[:n] = problem.x0, problem.x0
        lo, hi = problem.input_bounds()
        lu = np.tile(lo, (I + 1, 1))
        uu = np.tile(hi, (I + 1, 1))
        lu[zero], uu[zero] = 0.0, 0.0
        lbx[L.nx : L.nx + L.nu], ubx[L.nx : L.nx + L.nu] = lu.ravel(), uu.ravel()
        lbx[L.nx + L.nu :], ubx[L.nx + L.nu :] = MIN_PHASE_DURATION, MAX_PHASE_DURATION
        self.lbx, self.ubx, self.zero = lbx, ubx, zero
        self.n_constraints = int(self.g.shape[0])
        self.last_ipopt = (0.0, 0.0)
        """IPOPT's own wall and process time of the last :meth:`solve` (``t_wall_total``,
        ``t_proc_total``)."""
        self.build_time = time.perf_counter() - t0

    def solve(self, z0: np.ndarray) -> tuple[np.ndarray, str, int, float]:
        """One IPOPT call from ``z0``: ``(z, status, iterations, seconds)``."""
        check_stop()
        t0 = time.perf_counter()
        z0 = np.clip(z0, self.lbx, self.ubx)
        try:
            sol = self.solver(x0=z0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        except RuntimeError as exc:
            check_stop()
            return z0, f"Error: {exc}".splitlines()[0], 0, time.perf_counter() - t0
        check_stop()
        stats = self.solver.stats()
        self.last_ipopt = (
            float(stats.get("t_wall_total", 0.0)),
            float(stats.get("t_proc_total", 0.0)),
        )
        z = np.asarray(sol["x"], dtype=float).ravel()
        z[self.layout.nx : self.layout.nx + self.layout.nu][self.zero.ravel()] = 0.0
        return (
            z,
            str(stats.get("return_status", "unknown")),
            int(stats.get("iter_count", 0)),
            time.perf_counter() - t0,
        )

    def segments(self, z: np.ndarray) -> list[Segment]:
        """The motion of ``z``: one ramp segment per interval."""
        L = self.layout
        X, U, T = L.unpack(z)
        out = []
        for i in range(L.I):
            p = int(L.phase_of[i])
            ph = self.problem.phases[p]
            out.append(
                Segment(
                    ph.stratum,
                    float(T[p] / L.N[p]),
                    tuple(float(v) for v in U[i]),
                    f"motion phase {p}",
                    tuple(float(v) for v in U[i + 1]),
                )
            )
        return out


def _substeps(durations: np.ndarray, intervals: list[int], max_step: float) -> list[int]:
    out = []
    for T, N in zip(durations, intervals, strict=True):
        need = max(1, math.ceil(float(T) / (N * max_step) - 1e-12))
        out.append(int(min(1 << math.ceil(math.log2(need)), MAX_SUBSTEPS)))
    return out


def solve_motion(problem: MotionProblem, options: MotionOptions | None = None) -> MotionResult:
    """The minimum-time motion of ``problem`` (module docstring); never raises for a solver failure.

    The first start is the plan at the default intervals (:func:`intervals_for`) and durations
    (the rest-to-rest minimum time). The problem is not convex, and IPOPT from one start can end
    in a longer local optimum (a parking manoeuvre with another order of moves); so a problem
    whose default discretisation has at most ``options.multistart_intervals`` intervals is also
    solved from the plan with the durations scaled by ``options.time_scales`` and with
    ``options.fine_factor`` times the intervals (one NLP built per discretisation, solved from
    each start), and the shortest verified motion is returned; no further start begins after
    ``options.multistart_seconds``.

    Returns
    -------
    MotionResult
        ``converged`` when IPOPT converged, the re-simulated end points are within
        ``options.residual_tolerance`` and the independent check finds no violation;
        ``info["starts"]`` lists every start's ``(intervals per phase, time scale, duration or
        status)``.
    """
    options = options or MotionOptions()
    t0 = time.perf_counter()
    counts = [ph.last - ph.first for ph in problem.phases]
    if options.intervals:
        base = [options.intervals + (-options.intervals) % QUARTERS for _ in counts]
    else:
        base = [intervals_for(c) for c in counts]
    grids = [base]
    scales: tuple[float, ...] = (1.0,)
    if options.multistart and sum(base) <= options.multistart_intervals:
        scales = tuple(options.time_scales)
        fine = [min(options.fine_factor * n, MAX_FINE_INTERVALS) for n in base]
        if fine != base:
            grids.append(fine)
    best: MotionResult | None = None
    first: MotionResult | None = None
    starts = []
    totals = {
        "iterations": 0,
        "solve_time": 0.0,
        "build_time": 0.0,
        "ipopt_wall_time": 0.0,
        "ipopt_proc_time": 0.0,
    }
    for g, intervals in enumerate(grids):
        cache: dict[tuple, MotionNLP] = {}
        for s, scale in enumerate(scales):
            extra = g > 0 or s > 0
            if extra and time.perf_counter() - t0 > options.multistart_seconds:
                starts.append((max(intervals), scale, "skipped: multistart time used up"))
                continue
            result = _solve_start(problem, intervals, scale, options, cache, totals)
            first = first or result
            starts.append(
                (max(intervals), scale, result.duration if result.success else result.status)
            )
            if result.success and (best is None or result.duration < best.duration):
                best = result
    result = best or first
    if result is None:  # unreachable: there is always one start
        raise RuntimeError("solve_motion: no start was solved")
    result.info["starts"] = starts
    result.iterations = totals["iterations"]
    result.solve_time = totals["solve_time"]
    result.build_time = totals["build_time"]
    result.ipopt_wall_time = totals["ipopt_wall_time"]
    result.ipopt_proc_time = totals["ipopt_proc_time"]
    result.wall_time = time.perf_counter() - t0
    return result


def _solve_start(
    problem: MotionProblem,
    intervals: list[int],
    scale: float,
    options: MotionOptions,
    cache: dict[tuple, MotionNLP],
    totals: dict[str, float],
) -> MotionResult:
    """One start: the plan's warm start with durations scaled by ``scale``, solved, re-simulated,
    with the substeps doubled while RK4 misses the tolerance and path constraints raised while
    they are violated between nodes. NLPs are kept in ``cache`` by their structure."""
    layout = _Layout(problem, intervals)
    zero = _forced_zero(problem, layout)
    z = _warm_start(problem, layout, zero, scale)
    plan_durations = np.array([ph.plan_duration for ph in problem.phases])
    substeps = _substeps(
        np.minimum(layout.unpack(z)[2] / scale, plan_durations), intervals, options.max_step
    )
    iterations = 0
    raised: dict[int, float] = {}
    tightenings = 0
    for _round in range(MAX_REFINEMENTS + MAX_TIGHTENINGS + 1):
        key = (tuple(substeps), tuple(sorted(raised.items())))
        if key not in cache:
            cache[key] = MotionNLP(problem, intervals, substeps, options, warm=z, raised=raised)
            totals["build_time"] += cache[key].build_time
        nlp = cache[key]
        z, status, its, seconds = nlp.solve(z)
        iterations += its
        totals["iterations"] += its
        totals["solve_time"] += seconds
        totals["ipopt_wall_time"] += nlp.last_ipopt[0]
        totals["ipopt_proc_time"] += nlp.last_ipopt[1]
        segments = nlp.segments(z)
        T = layout.unpack(z)[2]
        info = {
            "intervals": int(layout.I),
            "substeps_max": int(max(substeps)),
            "variables": int(layout.n_variables),
            "constraints": int(nlp.n_constraints),
            "rounds": _round + 1,
            "time_scale": scale,
            "residual_tolerance": options.residual_tolerance,
        }
        common = {
            "segments": segments,
            "segments_per_phase": list(intervals),
            "duration": float(np.sum(T)),
            "phase_durations": [float(v) for v in T],
            "ipopt_status": status,
            "iterations": iterations,
            "method": "shooting",
            "info": info,
        }
        if status not in IPOPT_SUCCESS or not np.all(np.isfinite(z)):
            return MotionResult(
                STATUS_FAILED,
                f"IPOPT did not converge ({status}, {iterations} iterations)",
                **common,
            )
        try:
            check = check_motion(problem, segments, intervals)
        except StratoptError as exc:  # an iterate whose re-simulation fails (blows up, stiff)
            return MotionResult(
                STATUS_FAILED,
                f"IPOPT ended with {status}; re-simulating its motion failed ({exc})",
                **common,
            )
        refinable = _round < MAX_REFINEMENTS and max(substeps) < MAX_SUBSTEPS
        if check.residual > options.residual_tolerance and refinable:
            substeps = [min(2 * s, MAX_SUBSTEPS) for s in substeps]
            continue
        if check.path_excess and tightenings < MAX_TIGHTENINGS:
            for ci, excess in check.path_excess.items():  # violated between nodes: raise it
                raised[ci] = raised.get(ci, 0.0) + TIGHTENING_FACTOR * excess
            tightenings += 1
            continue
        if raised:
            info["tightened"] = dict(raised)
        problems = list(check.violations)
        if check.residual > options.residual_tolerance:
            problems.insert(
                0,
                f"re-simulated end-point error {check.residual:.3g} exceeds "
                f"{options.residual_tolerance:g}",
            )
        if problems:
            return MotionResult(STATUS_FAILED, "; ".join(problems), check=check, **common)
        return MotionResult(
            STATUS_CONVERGED,
            f"IPOPT {status} in {iterations} iterations; minimum time {np.sum(T):.6g} s, "
            f"re-simulated end-point error {check.residual:.3g}",
            check=check,
            **common,
        )
    raise RuntimeError("solve_motion: no round produced a result")  # the last round returns
