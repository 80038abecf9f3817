"""The minimum-time reference: the same motion problem by a dense Hermite-Simpson collocation.

:class:`~stratopt.motion.problem.MotionProblem` discretised independently of
:mod:`stratopt.motion.shooting` (no RK4, no shooting): phase ``p`` has ``N_p`` *input intervals*
of length ``h_p = T_p / N_p`` (``N_p`` even; by default :data:`DENSITY` times the shooting's
:func:`~stratopt.motion.shooting.intervals_for`), and each input interval ``K`` *collocation
intervals* of length ``k_p = h_p / K``. Decision variables: the states ``X_k`` at the collocation
nodes and ``X_{k+1/2}`` at their midpoints, the inputs ``U_i`` at the input nodes and the
durations ``T_p``. The input is linear in time between input nodes, continuous by construction,

    u(t) = U_i + (U_{i+1} - U_i) s,   s = (t - t_i) / h_p in [0, 1],

so on collocation interval ``r`` of input interval ``i`` (``s`` from ``r / K`` to ``(r + 1) / K``)
it is known at the two ends and the midpoint. With ``f_k = f_{S_p}(X_k, u(t_k))`` the
Hermite-Simpson (separated) collocation conditions of a collocation interval are::

    X_{k+1/2} = (X_k + X_{k+1}) / 2 + k_p (f_k - f_{k+1}) / 8
    X_{k+1}   = X_k + k_p (f_k + 4 f_{k+1/2} + f_{k+1}) / 6

(the cubic through ``X_k`` and ``X_{k+1}`` with slopes ``f_k`` and ``f_{k+1}`` meets the
dynamics at the midpoint; fourth order in ``k_p``). NLP::

    min   sum_p T_p  +  w_s sum_i |U_{i+1} - U_i|^2
    s.t.  the collocation conditions;  X_0 = x0
          -vmax_j <= U_{i,j} <= vmax_j     (the velocity bound at every point: u is linear)
          |U_{i+1,j} - U_{i,j}| <= amax_j h_p  (the acceleration bound, exact per input interval)
          U_{i,j} = 0 where input j does not act, at a switch where it does not act on one side,
          and at the two ends (the rests of the motion model, nowhere else)
          X[end of the goal's phase][c] = g[c]
          contact events phi_c = 0 at the phase's first node; held phi_c = 0 and free
          phi_c >= 0 at every node and midpoint of the phase (free: but the last node when the
          contact is made at the next switch, which its event fixes)
          clearance phi_c(X at the phase's middle in time) >= h
          T_min <= T_p <= T_max

The warm starts: the shooting solution (:func:`~stratopt.motion.shooting.solve_motion`, computed
here when not given), its piecewise-linear inputs evaluated on the dense input mesh and its
states on the independent re-simulation, and the plan itself (the shooting's warm start on the
dense mesh, states interpolated linearly between input nodes). Each is solved by IPOPT; the
shortest that converges and passes :func:`~stratopt.motion.result.check_motion` is kept.

The motion is one ramp segment per input interval, re-simulated by DOP853. Collocation meets the
dynamics only to its discretisation error: when the re-simulated end points miss
``residual_tolerance`` (default :data:`RESIDUAL_TOLERANCE`, the shooting's), ``K`` is doubled
(finer collocation, the same input mesh: the same discrete optimum, more exactly integrated) and
the NLP solved again from the re-simulated motion, up to :data:`MAX_REFINEMENTS` times. What is
left (if any) is reported as the result's residual and the result is then ``failed``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stratopt.errors import NumericalError
from stratopt.motion.problem import MotionProblem
from stratopt.motion.result import (
    STATUS_CONVERGED,
    STATUS_FAILED,
    MotionCheck,
    MotionResult,
    check_motion,
)
from stratopt.motion.shooting import (
    IPOPT_SUCCESS,
    MAX_PHASE_DURATION,
    MIN_PHASE_DURATION,
    SMOOTH_WEIGHT,
    MotionOptions,
    _dynamics,
    _forced_zero,
    _Layout,
    _warm_start,
    intervals_for,
    solve_motion,
)
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulator
from stratopt.stopping import check_stop, remaining_time
from stratopt.systems.compile import to_casadi

DENSITY = 8
"""Input intervals per phase: this many times the shooting's :func:`intervals_for`."""
SUBSTEPS = 1
"""Collocation intervals ``K`` per input interval at the first solve."""
MAX_SUBSTEPS = 16
"""Largest ``K``."""
MAX_REFINEMENTS = 3
"""Times ``K`` is doubled when the re-simulated end points miss the tolerance."""
RESIDUAL_TOLERANCE = 1e-9
"""Largest re-simulated end-point error of a converged reference."""
STARTS = ("motion", "plan")
"""The warm starts tried (module docstring)."""
LABEL = "motion reference phase"
"""Label of the reference's ramp segments."""


@dataclass(frozen=True)
class ReferenceOptions:
    """Settings of :func:`solve_reference`.

    Attributes
    ----------
    density : int
        ``N_p = density * intervals_for(segments of phase p)`` when ``intervals`` is None.
    intervals : int or None
        ``N_p`` for every phase (rounded up to even).
    substeps : int
        ``K`` of the first solve.
    smooth_weight : float
        ``w_s`` (as the shooting's; its effect shrinks with the mesh: ``|U_{i+1} - U_i| <= amax
        h_p``).
    residual_tolerance : float
    tolerance, max_iterations, max_wall_time
        IPOPT's ``tol``, ``max_iter`` and ``max_wall_time`` (per solve).
    lift_clearance : bool
        Impose the problem's clearance rows.
    starts : tuple of str
        Among :data:`STARTS`.
    expand : bool
        Expand the NLP to CasADi SX (faster evaluation).
    """

    density: int = DENSITY
    intervals: int | None = None
    substeps: int = SUBSTEPS
    smooth_weight: float = SMOOTH_WEIGHT
    residual_tolerance: float = RESIDUAL_TOLERANCE
    tolerance: float = 1e-10
    max_iterations: int = 3000
    max_wall_time: float = 600.0
    lift_clearance: bool = True
    starts: tuple[str, ...] = STARTS
    expand: bool = True


def reference_intervals(problem: MotionProblem, options: ReferenceOptions) -> list[int]:
    """``N_p`` per phase (even): ``options.intervals``, or ``density * intervals_for(count)``."""
    out = []
    for ph in problem.phases:
        n = options.intervals or options.density * intervals_for(ph.last - ph.first)
        out.append(int(n + n % 2))
    return out


def _hermite_simpson(f: ca.Function) -> ca.Function:
    """``(x_a, x_m, x_b, u_a, u_m, u_b, k) -> (2n,)`` defects of the collocation conditions."""
    n, m = f.size1_in(0), f.size1_in(1)
    xa, xm, xb = ca.SX.sym("xa", n), ca.SX.sym("xm", n), ca.SX.sym("xb", n)
    ua, um, ub = ca.SX.sym("ua", m), ca.SX.sym("um", m), ca.SX.sym("ub", m)
    k = ca.SX.sym("k")
    fa, fm, fb = f(xa, ua), f(xm, um), f(xb, ub)
    mid = xm - (xa + xb) / 2 - k * (fa - fb) / 8
    step = xb - xa - k * (fa + 4 * fm + fb) / 6
    return ca.Function("hs", [xa, xm, xb, ua, um, ub, k], [ca.vertcat(mid, step)])


class _Mesh:
    """Input nodes (per :class:`~stratopt.motion.shooting._Layout`) and collocation nodes."""

    def __init__(self, problem: MotionProblem, intervals: list[int], substeps: int):
        self.inputs = L = _Layout(problem, intervals)
        self.K = substeps
        self.F = L.I * substeps
        self.fstart = L.start * substeps
        self.n, self.m, self.P = L.n, L.m, len(intervals)
        self.nxf = self.n * (self.F + 1)
        self.nxm = self.n * self.F
        self.nu = self.m * (L.I + 1)
        self.n_variables = self.nxf + self.nxm + self.nu + self.P
        k = np.arange(self.F)
        self.input_of = k // substeps  # input interval of every collocation interval
        self.phase_of = L.phase_of[self.input_of]
        self.fraction = (k % substeps) / substeps  # s at a collocation interval's start

    def unpack(self, z: np.ndarray):
        a, b, c = self.nxf, self.nxf + self.nxm, self.nxf + self.nxm + self.nu
        X = z[:a].reshape(self.F + 1, self.n)
        Xm = z[a:b].reshape(self.F, self.n)
        U = z[b:c].reshape(self.inputs.I + 1, self.m)
        return X, Xm, U, z[c:]

    def pack(self, X, Xm, U, T) -> np.ndarray:
        return np.concatenate([np.ravel(X), np.ravel(Xm), np.ravel(U), np.ravel(T)])

    def interpolation(self, offset: float) -> ca.DM:
        """``(I+1, F)`` weights: column ``k`` gives ``u`` at ``s = fraction_k + offset / K``."""
        s = self.fraction + offset / self.K
        i = self.input_of
        rows = np.concatenate([i, i + 1]).tolist()
        cols = np.concatenate([np.arange(self.F)] * 2).tolist()
        vals = np.concatenate([1.0 - s, s]).tolist()
        return ca.DM.triplet(rows, cols, ca.DM(vals), self.inputs.I + 1, self.F)


class CollocationNLP:
    """The NLP of the module docstring for fixed ``N_p`` and ``K``, built once."""

    def __init__(
        self,
        problem: MotionProblem,
        intervals: list[int],
        substeps: int,
        options: ReferenceOptions,
    ):
        t0 = time.perf_counter()
        self.problem = problem
        self.mesh = M = _Mesh(problem, intervals, substeps)
        L = M.inputs
        system = problem.system
        n, m, F = M.n, M.m, M.F
        z = ca.MX.sym("z", M.n_variables)
        a, b, c = M.nxf, M.nxf + M.nxm, M.nxf + M.nxm + M.nu
        X = ca.reshape(z[:a], n, F + 1)
        Xm = ca.reshape(z[a:b], n, F)
        U = ca.reshape(z[b:c], m, L.I + 1)
        T = z[c:]
        Ua, Um, Ub = (ca.mtimes(U, M.interpolation(o)) for o in (0.0, 0.5, 1.0))
        to_fine = ca.DM.triplet(  # k_k = T_{p(k)} / (N_{p(k)} K)
            list(range(F)),
            M.phase_of.tolist(),
            ca.DM(1.0 / (np.array(L.N, dtype=float)[M.phase_of] * substeps)),
            F,
            M.P,
        )
        kf = ca.reshape(ca.mtimes(to_fine, T), 1, F)
        to_input = ca.DM.triplet(  # h_i = T_{p(i)} / N_{p(i)}
            list(range(L.I)),
            L.phase_of.tolist(),
            ca.DM(1.0 / np.array(L.N, dtype=float)[L.phase_of]),
            L.I,
            M.P,
        )
        h = ca.reshape(ca.mtimes(to_input, T), 1, L.I)
        g, lbg, ubg = [], [], []

        def rows(expr, lo, hi):
            expr = ca.vec(expr)
            g.append(expr)
            lbg.append(np.broadcast_to(lo, (expr.shape[0],)).astype(float))
            ubg.append(np.broadcast_to(hi, (expr.shape[0],)).astype(float))

        # collocation conditions, one mapped call per stratum
        members: dict[str, list[int]] = {}
        for k in range(F):
            members.setdefault(problem.phases[int(M.phase_of[k])].stratum, []).append(k)
        for stratum, ks in members.items():
            hs = _hermite_simpson(_dynamics(problem, stratum)).map(len(ks))
            idx = np.array(ks)
            nxt = (idx + 1).tolist()
            ks_ = idx.tolist()
            rows(
                hs(
                    X[:, ks_], Xm[:, ks_], X[:, nxt], Ua[:, ks_], Um[:, ks_], Ub[:, ks_], kf[:, ks_]
                ),
                0.0,
                0.0,
            )
        # accelerations, per input interval
        D = U[:, 1:] - U[:, :-1]
        for j in range(m):
            if not math.isfinite(problem.amax[j]):
                continue
            acting = [i for i in range(L.I) if j in problem.phases[L.phase_of[i]].active]
            if acting:
                dj, hj = D[j, acting], h[0, acting] * problem.amax[j]
                rows(hj - dj, 0.0, np.inf)
                rows(hj + dj, 0.0, np.inf)
        # goals
        for goal in problem.goals:
            node = int(M.fstart[goal.phase + 1])
            rows(X[list(goal.components), node] - ca.DM(goal.values), 0.0, 0.0)
        # contacts
        if system.contacts:
            self._contact_rows(problem, X, Xm, rows, options)
        objective = ca.sum1(T) + options.smooth_weight * ca.sumsqr(D)
        self.g = ca.vertcat(*g)
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        remaining = remaining_time()
        wall = options.max_wall_time if remaining is None else min(remaining, options.max_wall_time)
        ipopt = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": options.tolerance,
            "ipopt.constr_viol_tol": 1e-12,
            "ipopt.max_iter": options.max_iterations,
            "ipopt.max_wall_time": max(wall, 1e-3),
            "error_on_fail": False,
            "expand": options.expand,
        }
        self.solver = ca.nlpsol("reference", "ipopt", {"x": z, "f": objective, "g": self.g}, ipopt)
        zero = _forced_zero(problem, L)
        lbx = np.full(M.n_variables, -np.inf)
        ubx = np.full(M.n_variables, np.inf)
        lbx[:n], ubx[:n] = problem.x0, problem.x0
        lu = np.tile(-problem.vmax, (L.I + 1, 1))
        uu = np.tile(problem.vmax, (L.I + 1, 1))
        lu[zero], uu[zero] = 0.0, 0.0
        lbx[b:c], ubx[b:c] = lu.ravel(), uu.ravel()
        lbx[c:], ubx[c:] = MIN_PHASE_DURATION, MAX_PHASE_DURATION
        self.lbx, self.ubx, self.zero = lbx, ubx, zero
        self.n_constraints = int(self.g.shape[0])
        self.build_time = time.perf_counter() - t0

    def _contact_rows(self, problem, X, Xm, rows, options) -> None:
        """Events, held and free rows at nodes and midpoints, clearances (module docstring)."""
        system, M = problem.system, self.mesh
        xs = ca.SX.sym("x", M.n)
        symbols = {s: xs[i] for i, s in enumerate(system.states)}
        level = {
            c: ca.Function(
                f"phi_{k}", [xs], [to_casadi(system.substituted(system.contacts[c].level), symbols)]
            )
            for k, c in enumerate(system.contacts)
        }
        made_next = {(r.phase - 1, r.contact) for r in problem.contact_rows if r.kind == "event"}
        for r in problem.contact_rows:
            a, e = int(M.fstart[r.phase]), int(M.fstart[r.phase + 1])
            if r.kind == "event":
                rows(level[r.contact](X[:, a]), 0.0, 0.0)
                continue
            last = e if (r.phase, r.contact) not in made_next else e - 1
            nodes = list(range(a + 1, last + 1))
            hi = 0.0 if r.kind == "held" else np.inf
            if nodes:
                rows(level[r.contact].map(len(nodes))(X[:, nodes]), 0.0, hi)
            mids = list(range(a, e))
            rows(level[r.contact].map(len(mids))(Xm[:, mids]), 0.0, hi)
        for c in problem.clearances if options.lift_clearance else ():
            node = (
                int(M.fstart[c.phase]) + (int(M.fstart[c.phase + 1]) - int(M.fstart[c.phase])) // 2
            )
            rows(level[c.contact](X[:, node]), c.height, np.inf)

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
        z = np.asarray(sol["x"], dtype=float).ravel()
        M = self.mesh
        lo = M.nxf + M.nxm
        z[lo : lo + M.nu][self.zero.ravel()] = 0.0
        return (
            z,
            str(stats.get("return_status", "unknown")),
            int(stats.get("iter_count", 0)),
            time.perf_counter() - t0,
        )

    def segments(self, z: np.ndarray) -> list[Segment]:
        """The motion of ``z``: one ramp segment per input interval."""
        _, _, U, T = self.mesh.unpack(z)
        return _ramps(self.problem, self.mesh.inputs, U, T)

    def durations(self, z: np.ndarray) -> list[float]:
        """``T_p`` of ``z``."""
        return [float(v) for v in self.mesh.unpack(z)[3]]


def _ramps(problem: MotionProblem, L: _Layout, U: np.ndarray, T: np.ndarray) -> list[Segment]:
    out = []
    for i in range(L.I):
        p = int(L.phase_of[i])
        out.append(
            Segment(
                problem.phases[p].stratum,
                float(T[p] / L.N[p]),
                tuple(float(v) for v in U[i]),
                f"{LABEL} {p}",
                tuple(float(v) for v in U[i + 1]),
            )
        )
    return out


def _from_nodes(mesh: _Mesh, X: np.ndarray, U: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``z`` from states at the input nodes: collocation states linear in between."""
    K, I = mesh.K, mesh.inputs.I
    s = np.arange(mesh.F + 1) / K
    i = np.minimum(np.floor(s).astype(int), I - 1)
    w = (s - i)[:, None]
    Xf = (1 - w) * X[i] + w * X[i + 1]
    Xm = (Xf[:-1] + Xf[1:]) / 2
    return mesh.pack(Xf, Xm, U, T)


def _from_motion(
    problem: MotionProblem,
    mesh: _Mesh,
    segments: Sequence[Segment],
    segments_per_phase: Sequence[int],
    durations: Sequence[float],
    check: MotionCheck | None,
) -> np.ndarray:
    """``z`` from a motion (ramp segments): its inputs on the mesh, its re-simulated states."""
    if check is not None and check.simulation.flows:
        sim = check.simulation
    else:
        sim = HybridSimulator(problem.system).run(
            problem.x0, segments, check=False, samples_per_segment=2
        )
    L = mesh.inputs
    X = np.empty((mesh.F + 1, mesh.n))
    Xm = np.empty((mesh.F, mesh.n))
    U = np.zeros((L.I + 1, mesh.m))
    T = np.maximum(np.asarray(durations, dtype=float), MIN_PHASE_DURATION)
    first = np.concatenate([[0], np.cumsum(segments_per_phase)]).astype(int)
    for p in range(mesh.P):
        count = int(segments_per_phase[p])
        own = segments[first[p] : first[p] + count]
        nodes_u = np.array([s.u for s in own] + [own[-1].final_inputs], dtype=float)
        nodes_t = np.linspace(0.0, T[p], count + 1)
        width = T[p] / count

        def state(t: float, p=p, count=count, width=width) -> np.ndarray:
            j = int(np.clip(t // width, 0, count - 1))
            return sim.states_at(int(first[p]) + j, np.array([t - j * width]))[0]

        N, a = L.N[p], int(L.start[p])
        for j, t in enumerate(np.linspace(0.0, T[p], N + 1)):
            U[a + j] = [np.interp(t, nodes_t, nodes_u[:, q]) for q in range(mesh.m)]
        fa, F = int(mesh.fstart[p]), N * mesh.K
        times = np.linspace(0.0, T[p], F + 1)
        for j, t in enumerate(times):
            X[fa + j] = state(t)
        for j in range(F):
            Xm[fa + j] = state((times[j] + times[j + 1]) / 2)
    X[0] = problem.x0
    return mesh.pack(X, Xm, U, T)


@dataclass
class _Attempt:
    start: str
    z: np.ndarray
    status: str
    iterations: int
    seconds: float
    segments: list[Segment]
    durations: list[float]
    check: MotionCheck | None = None

    @property
    def duration(self) -> float:
        return float(np.sum(self.durations))

    @property
    def solved(self) -> bool:
        return self.status in IPOPT_SUCCESS and bool(np.all(np.isfinite(self.z)))

    def ok(self, tolerance: float) -> bool:
        return (
            self.solved
            and self.check is not None
            and not self.check.violations
            and self.check.residual <= tolerance
        )


def _checked(
    problem: MotionProblem, segments: list[Segment], intervals: list[int], status: str
) -> tuple[MotionCheck | None, str]:
    """:func:`check_motion` of a solved attempt and its status; a re-simulation that fails (a
    diverging motion: the integrator's step budget) makes the attempt unsolved."""
    try:
        return check_motion(problem, segments, intervals), status
    except NumericalError as exc:
        return None, f"re-simulation failed: {exc}"


def solve_reference(
    problem: MotionProblem,
    options: ReferenceOptions | None = None,
    motion: MotionResult | None = None,
) -> MotionResult:
    """The minimum-time reference of ``problem`` by dense collocation (module docstring).

    Parameters
    ----------
    problem : MotionProblem
    options : ReferenceOptions, optional
    motion : MotionResult, optional
        The shooting solution to warm start from (``solve_motion(problem)`` when not given and
        ``"motion"`` is among the starts).

    Returns
    -------
    MotionResult
        ``method="collocation"``; ``converged`` when IPOPT converged from some start, the
        re-simulated end points are within ``options.residual_tolerance`` and
        :func:`check_motion` finds no violation. ``info`` holds the mesh (``intervals``,
        ``collocation_intervals``, ``substeps``), the sizes, the start kept and every start's
        outcome (``starts``). Never raises for a solver failure.
    """
    options = options or ReferenceOptions()
    t0 = time.perf_counter()
    intervals = reference_intervals(problem, options)
    if "motion" in options.starts and motion is None:
        motion = solve_motion(problem, MotionOptions(max_wall_time=options.max_wall_time))
    K = max(1, int(options.substeps))
    nlp = CollocationNLP(problem, intervals, K, options)
    build_time, solve_time, iterations = nlp.build_time, 0.0, 0
    attempts: list[_Attempt] = []
    for start in options.starts:
        if start == "motion":
            if motion is None or not motion.segments:
                continue
            try:
                z0 = _from_motion(
                    problem,
                    nlp.mesh,
                    motion.segments,
                    motion.segments_per_phase,
                    motion.phase_durations,
                    motion.check,
                )
            except NumericalError:  # a failed motion whose re-simulation diverges: no start
                continue
        elif start == "plan":
            L = nlp.mesh.inputs
            X, U, T = L.unpack(_warm_start(problem, L, nlp.zero))
            z0 = _from_nodes(nlp.mesh, X, U, T)
        else:
            raise ValueError(f"solve_reference: unknown start {start!r} (one of {STARTS})")
        z, status, its, seconds = nlp.solve(z0)
        iterations += its
        solve_time += seconds
        segments = nlp.segments(z)
        attempt = _Attempt(start, z, status, its, seconds, segments, nlp.durations(z))
        if attempt.solved:
            attempt.check, attempt.status = _checked(problem, segments, intervals, status)
        attempts.append(attempt)
    solved = [a for a in attempts if a.solved]
    best = min(
        solved,
        key=lambda a: (not a.ok(options.residual_tolerance), a.duration),
        default=attempts[0] if attempts else None,
    )
    rounds = 1
    while (
        best is not None
        and best.solved
        and best.check is not None
        and best.check.residual > options.residual_tolerance
        and rounds <= MAX_REFINEMENTS
        and 2 * K <= MAX_SUBSTEPS
    ):
        K *= 2
        rounds += 1
        nlp = CollocationNLP(problem, intervals, K, options)
        build_time += nlp.build_time
        z0 = _from_motion(problem, nlp.mesh, best.segments, intervals, best.durations, best.check)
        z, status, its, seconds = nlp.solve(z0)
        iterations += its
        solve_time += seconds
        segments = nlp.segments(z)
        again = _Attempt(best.start, z, status, its, seconds, segments, nlp.durations(z))
        if not again.solved:
            break
        again.check, again.status = _checked(problem, segments, intervals, status)
        if not again.solved:
            break
        best = again
    info = {
        "intervals": int(sum(intervals)),
        "collocation_intervals": int(sum(intervals)) * K,
        "substeps": K,
        "variables": int(nlp.mesh.n_variables),
        "constraints": int(nlp.n_constraints),
        "rounds": rounds,
        "start": best.start if best is not None else None,
        "starts": {
            a.start: {
                "status": a.status,
                "duration": a.duration,
                "iterations": a.iterations,
                "residual": a.check.residual if a.check is not None else None,
            }
            for a in attempts
        },
    }
    if best is None:
        return MotionResult(
            STATUS_FAILED,
            "no warm start to solve from",
            [],
            list(intervals),
            float("nan"),
            [],
            method="collocation",
            info=info,
            wall_time=time.perf_counter() - t0,
        )
    common = {
        "segments": best.segments,
        "segments_per_phase": list(intervals),
        "duration": best.duration,
        "phase_durations": best.durations,
        "ipopt_status": best.status,
        "iterations": iterations,
        "solve_time": solve_time,
        "build_time": build_time,
        "method": "collocation",
        "info": info,
        "check": best.check,
    }
    if not best.solved:
        result = MotionResult(
            STATUS_FAILED,
            f"IPOPT did not converge from any start ({best.status}, {iterations} iterations)",
            **common,
        )
    else:
        problems = list(best.check.violations) if best.check is not None else []
        residual = best.check.residual if best.check is not None else float("inf")
        if residual > options.residual_tolerance:
            problems.insert(
                0,
                f"re-simulated end-point error {residual:.3g} exceeds "
                f"{options.residual_tolerance:g} (collocation intervals per input interval {K})",
            )
        if problems:
            result = MotionResult(STATUS_FAILED, "; ".join(problems), **common)
        else:
            result = MotionResult(
                STATUS_CONVERGED,
                f"IPOPT {best.status} from the {best.start} start, {iterations} iterations in "
                f"all; minimum time {best.duration:.6g} s, re-simulated end-point error "
                f"{residual:.3g}",
                **common,
            )
    result.wall_time = time.perf_counter() - t0
    return result
