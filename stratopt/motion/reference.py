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
          lo_j <= U_{i,j} <= hi_j          (the velocity limit and the user's input bound,
                                            problem.input_bounds(); at every point: u is linear)
          |U_{i+1,j} - U_{i,j}| <= amax_j h_p  (the acceleration bound, exact per input interval)
          U_{i,j} = 0 where input j does not act, at a switch where it does not act on one side,
          and at the two ends (the rests of the motion model, nowhere else)
          X[end of the goal's phase][c] = g[c]
          contact events phi_c = 0 at the phase's first node; held phi_c = 0 and free
          phi_c >= 0 at every node and midpoint of the phase (free: but the last node when the
          contact is made at the next switch, which its event fixes)
          clearance phi_c(X at the phase's middle in time) >= h
          path constraints q_c(X) >= lower_c at every node after the start and every midpoint
          (the piece of a ``max_k q_k`` the largest at the start solved from, as the shooting
          chooses it; raised at the points of an input interval where the dense check,
          CHECK_SAMPLES per interval, finds it violated in between; unraised again when K is
          doubled)
          T_min <= T_p <= T_max

The warm starts (:data:`STARTS`): the shooting solution
(:func:`~stratopt.motion.shooting.solve_motion`, computed here when not given), its
piecewise-linear inputs evaluated on the dense input mesh and its states on the independent
re-simulation, solved twice: ``motion`` by IPOPT from its default barrier (``mu_init`` 0.1,
which moves the iterate away from the start and can end in another local optimum, longer or
shorter), and ``motion_warm`` by IPOPT's warm-start mode (the start kept as the initial point,
bounds pushed by only :data:`WARM_BOUND_PUSH`, barrier from :data:`WARM_MU_INIT`). When the dense
mesh refines the shooting's (``N_p`` a multiple of the shooting's, as with :data:`DENSITY` 8 on
the default and the 4x grids) the motion's inputs are exactly representable and its states meet
the collocation conditions up to their discretisation error, so ``motion_warm`` starts from a
dense-feasible point and descends from it: the reference is never longer than the motion it
starts from, up to IPOPT's tolerance and the collocation error. Third, ``plan``: the plan
itself (the shooting's warm start on the dense mesh, states interpolated linearly between input
nodes). The shortest start that converges and passes
:func:`~stratopt.motion.result.check_motion` is kept.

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
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from stratopt.errors import StratoptError
from stratopt.motion.problem import MotionProblem
from stratopt.motion.result import (
    PATH_TOLERANCE,
    STATUS_CONVERGED,
    STATUS_FAILED,
    MotionCheck,
    MotionResult,
    _path_values,
    check_motion,
)
from stratopt.motion.shooting import (
    IPOPT_SUCCESS,
    MAX_PHASE_DURATION,
    MAX_TIGHTENINGS,
    MIN_PHASE_DURATION,
    SMOOTH_WEIGHT,
    TIGHTENING_FACTOR,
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
MAX_REFINEMENTS = 4
"""Times ``K`` is doubled when the re-simulated end points miss the tolerance."""
RESIDUAL_TOLERANCE = 1e-9
"""Largest re-simulated end-point error of a converged reference."""
STARTS = ("motion", "motion_warm", "plan")
"""The warm starts tried (module docstring)."""
WARM_STARTS = frozenset({"motion_warm"})
"""Starts solved in IPOPT's warm-start mode."""
WARM_MU_INIT = 1e-8
"""Initial barrier parameter of a warm-started solve (IPOPT's default 0.1 leaves the start)."""
WARM_BOUND_PUSH = 1e-10
"""IPOPT's ``warm_start_bound_push``, ``_bound_frac``, ``_slack_bound_push``,
``_slack_bound_frac`` and ``_mult_bound_push`` of a warm-started solve: a start on its bounds (a
bang-bang input at its limit) moves by at most this."""
CHECK_SAMPLES = 50
"""Samples per segment of the reference's re-simulation, on which the path constraints are
measured (and raised where violated): at 8 (:func:`check_motion`'s default) the car's
``phi >= -1.2`` was met there and missed by 6.9e-8 between them."""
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
        # the user's path constraints at every node after the start and every midpoint
        weights = self._path_rows(problem, X, Xm, rows, lbg)
        objective = ca.sum1(T) + options.smooth_weight * ca.sumsqr(D)
        self.g = ca.vertcat(*g)
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        self.options = options
        self.p = ca.vertcat(*weights) if weights else None
        args = [z] + ([self.p] if self.p is not None else [])
        nlp_function = ca.Function("nlp", args, [objective, self.g])
        if options.expand:  # expanded once, shared by the cold and the warm-started solver
            nlp_function = nlp_function.expand()
        xs = ca.SX.sym("z", M.n_variables) if options.expand else ca.MX.sym("z", M.n_variables)
        sym = ca.SX.sym if options.expand else ca.MX.sym
        ps = sym("p", self.p.shape[0]) if self.p is not None else None
        f_expr, g_expr = nlp_function(*([xs] + ([ps] if ps is not None else [])))
        self._nlp = {"x": xs, "f": f_expr, "g": g_expr}
        if ps is not None:
            self._nlp["p"] = ps
        self._solvers: dict[bool, ca.Function] = {}
        self._solver(warm=False)
        zero = _forced_zero(problem, L)
        lbx = np.full(M.n_variables, -np.inf)
        ubx = np.full(M.n_variables, np.inf)
        lbx[:n], ubx[:n] = problem.x0, problem.x0
        lo, hi = problem.input_bounds()
        lu = np.tile(lo, (L.I + 1, 1))
        uu = np.tile(hi, (L.I + 1, 1))
        lu[zero], uu[zero] = 0.0, 0.0
        lbx[b:c], ubx[b:c] = lu.ravel(), uu.ravel()
        lbx[c:], ubx[c:] = MIN_PHASE_DURATION, MAX_PHASE_DURATION
        self.lbx, self.ubx, self.zero = lbx, ubx, zero
        self.n_constraints = int(self.g.shape[0])
        self.build_time = time.perf_counter() - t0

    def _solver(self, warm: bool) -> ca.Function:
        """IPOPT on the NLP: cold (its default barrier) or in its warm-start mode (module
        docstring), built on first use."""
        if warm in self._solvers:
            return self._solvers[warm]
        t0 = time.perf_counter()
        options = self.options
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
        }
        if warm:
            ipopt["ipopt.warm_start_init_point"] = "yes"
            ipopt["ipopt.mu_init"] = WARM_MU_INIT
            for key in (
                "bound_push",
                "bound_frac",
                "slack_bound_push",
                "slack_bound_frac",
                "mult_bound_push",
            ):
                ipopt[f"ipopt.warm_start_{key}"] = WARM_BOUND_PUSH
        name = "reference_warm" if warm else "reference"
        self._solvers[warm] = ca.nlpsol(name, "ipopt", self._nlp, ipopt)
        if hasattr(self, "build_time"):
            self.build_time += time.perf_counter() - t0
        return self._solvers[warm]

    def _path_rows(self, problem, X, Xm, rows, lbg) -> list:
        """Rows ``sum_k w_k q_k(x) >= lower`` of every path constraint at the nodes ``X_1..X_F``
        and the midpoints, one row per point; ``w`` (parameters, one-hot per point) picks the
        piece of a constraint of several pieces (:meth:`pieces_at`). Returns the parameters."""
        system, M = problem.system, self.mesh
        xs = ca.SX.sym("x", M.n)
        symbols = {s: xs[i] for i, s in enumerate(system.states)}
        points = ca.horzcat(X[:, 1:], Xm)
        count = 2 * M.F
        self.path_pieces: list[list[ca.Function]] = []
        self.path_slices: dict[int, slice] = {}
        self.path_weights: dict[int, slice] = {}
        weights = []
        offset = 0
        for ci, c in enumerate(problem.path_constraints):
            pieces = [
                ca.Function(f"q_{ci}_{k}", [xs], [to_casadi(system.substituted(q), symbols)])
                for k, q in enumerate(c.pieces)
            ]
            self.path_pieces.append(pieces)
            values = [q.map(count)(points) for q in pieces]
            if len(pieces) == 1:
                expr = values[0]
            else:
                w = ca.MX.sym(f"w_{ci}", len(pieces), count)
                self.path_weights[ci] = slice(offset, offset + len(pieces) * count)
                offset += len(pieces) * count
                weights.append(ca.vec(w))
                expr = sum(w[k, :] * values[k] for k in range(len(pieces)))
            first = int(sum(v.size for v in lbg))
            rows(expr, float(c.lower), np.inf)
            self.path_slices[ci] = slice(first, first + count)
        return weights

    def pieces_at(self, z: np.ndarray) -> np.ndarray | None:
        """The parameters choosing, at every node and midpoint, the piece of each path constraint
        that is the largest at ``z`` (the start solved from); None without such constraints."""
        if self.p is None:
            return None
        X, Xm, _, _ = self.mesh.unpack(z)
        points = np.vstack([X[1:], Xm]).T
        out = np.zeros(self.p.shape[0])
        for ci, where in self.path_weights.items():
            pieces = self.path_pieces[ci]
            values = np.array([np.asarray(q.map(points.shape[1])(points)).ravel() for q in pieces])
            onehot = np.zeros_like(values)
            onehot[np.argmax(values, axis=0), np.arange(values.shape[1])] = 1.0
            out[where] = onehot.ravel(order="F")  # ca.vec stacks the columns
        return out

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

    def solve(
        self,
        z0: np.ndarray,
        weights: np.ndarray | None = None,
        raised: dict[int, np.ndarray] | None = None,
        warm: bool = False,
    ) -> tuple[np.ndarray, str, int, float]:
        """One IPOPT call from ``z0``: ``(z, status, iterations, seconds)``.

        ``weights`` are the path constraints' pieces (:meth:`pieces_at` of ``z0`` when None),
        ``raised`` raises constraint ``ci``'s lower bound by ``raised[ci]`` (per row: the nodes
        ``X_1..X_F``, then the midpoints), ``warm`` solves in
        IPOPT's warm-start mode.
        """
        check_stop()
        solver = self._solver(warm)
        t0 = time.perf_counter()
        z0 = np.clip(z0, self.lbx, self.ubx)
        lbg = self.lbg.copy()
        for ci, amount in (raised or {}).items():
            lbg[self.path_slices[ci]] += amount
        args = {"x0": z0, "lbx": self.lbx, "ubx": self.ubx, "lbg": lbg, "ubg": self.ubg}
        if self.p is not None:
            args["p"] = self.pieces_at(z0) if weights is None else weights
        try:
            sol = solver(**args)
        except RuntimeError as exc:
            check_stop()
            return z0, f"Error: {exc}".splitlines()[0], 0, time.perf_counter() - t0
        check_stop()
        stats = solver.stats()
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
    raised: dict[int, np.ndarray] = field(default_factory=dict)
    substeps: int = 1
    sizes: tuple[int, int] = (0, 0)
    """``(variables, constraints)`` of its NLP."""

    @property
    def duration(self) -> float:
        return float(np.sum(self.durations))

    @property
    def solved(self) -> bool:
        return self.status in IPOPT_SUCCESS and bool(np.all(np.isfinite(self.z)))

    @property
    def clean(self) -> bool:
        """Solved and re-simulated with no violation (the end-point residual aside)."""
        return self.solved and self.check is not None and not self.check.violations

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
    """:func:`check_motion` of a solved attempt (:data:`CHECK_SAMPLES` per segment) and its
    status; a re-simulation that fails (a diverging motion: the integrator's step budget) makes
    the attempt unsolved."""
    try:
        return check_motion(problem, segments, intervals, CHECK_SAMPLES), status
    except StratoptError as exc:
        return None, f"re-simulation failed: {exc}"


def _local_excess(problem: MotionProblem, mesh: _Mesh, check: MotionCheck) -> dict[int, np.ndarray]:
    """Per violated path constraint, its excess below its lower bound on each input interval
    (segment) of the dense re-simulation, spread to the rows of the points of that interval
    (its collocation nodes, both ends included, and midpoints): ``(2F,)`` per constraint."""
    out = {}
    K, F = mesh.K, mesh.F
    for ci in check.path_excess:
        c = problem.path_constraints[ci]
        need = np.zeros(2 * F)
        for i, (_, xs) in enumerate(check.simulation.samples):
            worst = float(np.min(_path_values(problem, c, xs))) if len(xs) else 0.0
            if worst >= -PATH_TOLERANCE:
                continue
            ks = np.arange(i * K, (i + 1) * K)  # its collocation intervals
            nodes = np.unique(np.concatenate([ks, ks + 1])) - 1  # rows of X_1..X_F
            rows = np.concatenate([nodes[nodes >= 0], F + ks])
            need[rows] = np.maximum(need[rows], -worst)
        out[ci] = need
    return out


def _attempt(
    problem: MotionProblem,
    nlp: CollocationNLP,
    intervals: list[int],
    start: str,
    z0: np.ndarray,
    warm: bool,
) -> _Attempt:
    """Solve ``nlp`` from ``z0`` (the path constraints' pieces chosen at ``z0``) and check the
    motion; while a path constraint is violated between the points it is imposed at, raise it at
    the points of the input intervals where it is violated (:func:`_local_excess`) by
    :data:`~stratopt.motion.shooting.TIGHTENING_FACTOR` times the excess there and solve again
    (warm started from the last solution), up to
    :data:`~stratopt.motion.shooting.MAX_TIGHTENINGS` times. Raising only where violated keeps
    the rest of the path at the user's bound."""
    raised: dict[int, np.ndarray] = {}
    weights = nlp.pieces_at(np.clip(z0, nlp.lbx, nlp.ubx))
    iterations, seconds = 0, 0.0
    for tightening in range(MAX_TIGHTENINGS + 1):
        z, status, its, secs = nlp.solve(z0, weights, raised, warm=warm)
        iterations += its
        seconds += secs
        segments = nlp.segments(z)
        out = _Attempt(
            start,
            z,
            status,
            iterations,
            seconds,
            segments,
            nlp.durations(z),
            raised=dict(raised),
            substeps=nlp.mesh.K,
            sizes=(int(nlp.mesh.n_variables), int(nlp.n_constraints)),
        )
        if not out.solved:
            return out
        out.check, out.status = _checked(problem, segments, intervals, status)
        if out.check is None or not out.check.path_excess or tightening == MAX_TIGHTENINGS:
            return out
        for ci, need in _local_excess(problem, nlp.mesh, out.check).items():
            raised[ci] = raised.get(ci, np.zeros_like(need)) + TIGHTENING_FACTOR * need
        z0, warm = z, True
    return out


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
        ``"motion"`` or ``"motion_warm"`` is among the starts).

    Returns
    -------
    MotionResult
        ``method="collocation"``; ``converged`` when IPOPT converged from some start, the
        re-simulated end points are within ``options.residual_tolerance`` and
        :func:`check_motion` finds no violation (path constraints included, densely). ``info``
        holds the mesh (``intervals``, ``collocation_intervals``, ``substeps``), the sizes, the
        start kept, every start's outcome (``starts``), the path constraints raised
        (``tightened``, when any) and, with a motion to start from, whether the dense mesh
        refines the motion's (``motion_exact``). Never raises for a solver failure.
    """
    options = options or ReferenceOptions()
    t0 = time.perf_counter()
    intervals = reference_intervals(problem, options)
    from_motion = [s for s in options.starts if s in ("motion", "motion_warm")]
    if from_motion and motion is None:
        motion = solve_motion(problem, MotionOptions(max_wall_time=options.max_wall_time))
    K = max(1, int(options.substeps))
    nlp = CollocationNLP(problem, intervals, K, options)
    nlps = [nlp]
    solve_time, iterations = 0.0, 0
    attempts: list[_Attempt] = []
    z_motion: np.ndarray | None = None
    motion_exact = None
    if from_motion and motion is not None and motion.segments:
        motion_exact = all(
            n % s == 0 for n, s in zip(intervals, motion.segments_per_phase, strict=True)
        )
        try:
            z_motion = _from_motion(
                problem,
                nlp.mesh,
                motion.segments,
                motion.segments_per_phase,
                motion.phase_durations,
                motion.check,
            )
        except StratoptError:  # a failed motion whose re-simulation diverges: no start
            z_motion = None
    for start in options.starts:
        if start in ("motion", "motion_warm"):
            if z_motion is None:
                continue
            z0 = z_motion
        elif start == "plan":
            L = nlp.mesh.inputs
            X, U, T = L.unpack(_warm_start(problem, L, nlp.zero))
            z0 = _from_nodes(nlp.mesh, X, U, T)
        else:
            raise ValueError(f"solve_reference: unknown start {start!r} (one of {STARTS})")
        attempt = _attempt(problem, nlp, intervals, start, z0, start in WARM_STARTS)
        iterations += attempt.iterations
        solve_time += attempt.seconds
        attempts.append(attempt)
    # the shortest start without a violation, its residual aside (the finer collocation below
    # brings that down), else the shortest acceptable one, else any solved one
    solved = [a for a in attempts if a.solved]
    best = min(
        solved,
        key=lambda a: (not a.clean, a.duration),
        default=attempts[0] if attempts else None,
    )
    fallback = min(
        (a for a in solved if a.ok(options.residual_tolerance)),
        key=lambda a: a.duration,
        default=None,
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
        nlps.append(nlp)
        z0 = _from_motion(problem, nlp.mesh, best.segments, intervals, best.durations, best.check)
        # the same input mesh, integrated more finely: continue from the solution found; the
        # path constraints start unraised (the finer points hold them more closely in between)
        again = _attempt(problem, nlp, intervals, best.start, z0, True)
        iterations += again.iterations
        solve_time += again.seconds
        if not again.clean:
            break
        best = again
    if fallback is not None and best is not None and not best.ok(options.residual_tolerance):
        best = fallback  # refining the shortest start did not meet the tolerance
    build_time = sum(n.build_time for n in nlps)  # the warm-started solvers built on first use
    info = {
        "intervals": int(sum(intervals)),
        "collocation_intervals": int(sum(intervals)) * (best.substeps if best else K),
        "substeps": best.substeps if best else K,
        "variables": best.sizes[0] if best else int(nlp.mesh.n_variables),
        "constraints": best.sizes[1] if best else int(nlp.n_constraints),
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
    if motion_exact is not None:
        info["motion_exact"] = motion_exact
    if best is not None and best.raised:
        info["tightened"] = {  # the largest raise of each constraint
            problem.path_constraints[ci].name: float(np.max(v)) for ci, v in best.raised.items()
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
                f"{options.residual_tolerance:g} (collocation intervals per input interval "
                f"{best.substeps})",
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
