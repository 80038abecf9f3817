"""The multiple-shooting NLP of a refinement, built once per structure and solved by IPOPT.

For a stratum sequence ``S_0 .. S_{K-1}`` with N intervals per segment and RK4 substeps ``M_k``:

Decision variables ``z`` (segment by segment, then the durations when they are free)
    ``U_{k,j} in R^{m_k}`` (the inputs acting on ``S_k``; the others are 0 there) for
    j = 0..N-1, and the node states ``X_{kN+j} in R^n`` for j = 1..N.

Parameters ``p``
    ``x0``; the goals ``g_i`` (full states); the fixed durations ``T_k``; the reference
    ``z_ref`` (the warm start); the piece selection ``sigma`` of the path rows (one-hot per row,
    chosen at the warm start); the weights ``w_e``, ``w_r``.

NLP::

    min_z   w_e * sum_{k,j} |U_{k,j}|^2 (T_k / N)  +  w_r * ||z - z_ref||^2
    s.t.    X_{kN+j+1} = Phi_{S_k}^{M_k}(X_{kN+j}, U_{k,j}, T_k / N)   (continuity, X_0 = x0)
            X_{e_i N}[c_i] = g_i[c_i]                                   (end points)
            phi_c(X_node) = 0                       (contact events / held contacts)
            phi_c(X_node) >= 0  or  >= clearance    (free contacts; air-phase midpoints)
            sum_k sigma_{r,k} q_{c,k}(X_node) >= lower_c   (path rows r of constraint c)
            -u_max <= U <= u_max                    (optional)
            lo T_k^warm <= T_k <= hi T_k^warm       (free durations only)

``Phi^M(x, u, dt)`` is M classical RK4 steps of ``h = dt / M`` of the stratum's driftless
dynamics ``f_S(x, u)``, built as CasADi SX from the same SymPy model the planner uses
(:func:`stratopt.systems.compile.to_casadi`). IPOPT (MUMPS) solves it through ``nlpsol``; the
goals, ``x0``, durations, reference and weights are parameters, so one solver serves every request
with the same structure (:func:`get_nlp` caches it per system).
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from stratopt.refine.options import (
    DEPENDENT_ROW_RTOL,
    WARM_BARRIER_MU_INIT,
    WARM_BARRIER_PUSH,
    RefinementOptions,
)
from stratopt.refine.problem import ShootingStructure
from stratopt.simulate import Segment
from stratopt.systems.compile import to_casadi
from stratopt.systems.strata import StratifiedSystem

IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
"""IPOPT return statuses that count as converged (the re-simulation then decides)."""


@dataclass
class NLPSolution:
    """Raw outcome of one IPOPT call."""

    z: np.ndarray
    ipopt_status: str
    ipopt_success: bool
    iterations: int
    objective: float
    solve_time: float


def rk4_interval(system: StratifiedSystem, stratum: str, substeps: int) -> ca.Function:
    """``Phi(x, u_active, dt)``: ``substeps`` RK4 steps of ``h = dt / substeps`` on ``stratum``.

    ``x_{i+1} = x_i + h/6 (k1 + 2 k2 + 2 k3 + k4)`` with ``k1 = f(x_i)``, ``k2 = f(x_i + h/2 k1)``,
    ``k3 = f(x_i + h/2 k2)``, ``k4 = f(x_i + h k3)`` and u constant over the interval.
    """
    st = system.strata[stratum]
    active = st.active_inputs()
    n = system.n
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", len(active))
    dt = ca.SX.sym("dt")
    xs = ca.SX.sym("xs", n)
    symbol_map: dict[sp.Symbol, ca.SX] = {s: xs[i] for i, s in enumerate(system.states)}
    for j, uj in enumerate(system.inputs):
        symbol_map[uj] = u[active.index(j)] if j in active else ca.SX(0)
    f_expr = system.substituted(st.dynamics)
    f = ca.Function(
        "f", [xs, u], [ca.vertcat(*[to_casadi(f_expr[i], symbol_map) for i in range(n)])]
    )
    h = dt / substeps
    y = x
    for _ in range(substeps):
        k1 = f(y, u)
        k2 = f(y + h / 2 * k1, u)
        k3 = f(y + h / 2 * k2, u)
        k4 = f(y + h * k3, u)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(f"Phi_{stratum}_{substeps}", [x, u, dt], [y], ["x", "u", "dt"], ["x_next"])


def dependent_rows(A: np.ndarray, rtol: float) -> np.ndarray:
    """Rows of ``A`` (in order) that are linearly dependent on the independent rows before them.

    Gram-Schmidt with reorthogonalisation: row j is dependent when the norm of its part
    orthogonal to the *independent* earlier rows is at most ``rtol`` times the largest row norm.
    Dependent rows do not enter the basis, so a nearly dependent row (a held contact whose level
    RK4 conserves only to rounding) cannot make a later, genuine row look dependent.
    """
    A = np.asarray(A, dtype=float)
    scale = float(np.max(np.linalg.norm(A, axis=1))) if A.size else 0.0
    basis = np.zeros((0, A.shape[1]))
    out = np.zeros(A.shape[0], dtype=bool)
    for j, row in enumerate(A):
        r = row - basis.T @ (basis @ row)
        r = r - basis.T @ (basis @ r)
        norm = float(np.linalg.norm(r))
        if norm <= rtol * scale:
            out[j] = True
        else:
            basis = np.vstack([basis, r / norm])
    return out


class ShootingNLP:
    """A built refinement NLP and its IPOPT solver (see the module docstring).

    Parameters
    ----------
    system : StratifiedSystem
    structure : ShootingStructure
    options : RefinementOptions
        Only the structural options are used here; numbers come with each call.
    """

    def __init__(
        self, system: StratifiedSystem, structure: ShootingStructure, options: RefinementOptions
    ):
        t0 = time.perf_counter()
        self.system = system
        self.structure = structure
        n, N, K = system.n, structure.intervals, structure.n_segments
        self.n = n
        # ---------------------------------------------------------------- layout of z
        offset = 0
        self.u_index: list[np.ndarray] = []
        self.x_index = np.full((K * N + 1, n), -1, dtype=int)
        for k, s in enumerate(structure.strata):
            m_k = len(structure.active[s])
            self.u_index.append(offset + np.arange(N * m_k).reshape(N, m_k))
            offset += N * m_k
            self.x_index[k * N + 1 : (k + 1) * N + 1] = offset + np.arange(N * n).reshape(N, n)
            offset += N * n
        self.t_index = offset + np.arange(K) if structure.free_durations else None
        offset += K if structure.free_durations else 0
        self.n_variables = offset
        G = len(structure.goals)
        self.piece_counts = [len(c.pieces) for c in structure.path_constraints]
        self.n_selection = sum(self.piece_counts[r.constraint] for r in structure.path_rows)
        self.n_parameters = n + G * n + K + self.n_variables + self.n_selection + 2
        # ---------------------------------------------------------------- symbols
        z = ca.SX.sym("z", self.n_variables)
        p = ca.SX.sym("p", self.n_parameters)
        x0 = p[:n]
        goals = p[n : n + G * n]
        T_par = p[n + G * n : n + G * n + K]
        z_ref = p[n + G * n + K : n + G * n + K + self.n_variables]
        sel_start = n + G * n + K + self.n_variables
        selection = p[sel_start : sel_start + self.n_selection]
        w_e, w_r = p[-2], p[-1]
        T = z[self.t_index.tolist()] if structure.free_durations else T_par

        def node(i: int) -> ca.SX:
            return x0 if i == 0 else z[self.x_index[i].tolist()]

        phis: dict[tuple[str, int], ca.Function] = {}
        g: list[ca.SX] = []
        kinds: list[str] = []
        row_nodes: list[int] = []  # the node each constraint row belongs to
        effort = 0
        for k, s in enumerate(structure.strata):
            M = structure.substeps[k]
            if (s, M) not in phis:
                phis[(s, M)] = rk4_interval(system, s, M)
            phi = phis[(s, M)]
            dt = T[k] / N
            for j in range(N):
                uk = z[self.u_index[k][j].tolist()] if self.u_index[k].size else ca.SX(0, 1)
                x_next = phi(node(k * N + j), uk, dt)
                g.append(node(k * N + j + 1) - x_next)
                kinds += ["eq"] * n
                row_nodes += [k * N + j + 1] * n
                if self.u_index[k].size:
                    effort = effort + ca.sumsqr(uk) * dt
        for i, goal in enumerate(structure.goals):
            comps = list(goal.components)
            g.append(node(goal.node)[comps] - goals[i * n : (i + 1) * n][comps])
            kinds += ["goal"] * len(comps)
            row_nodes += [goal.node] * len(comps)
        contacts = list(system.contacts)
        if contacts:
            xs = ca.SX.sym("x", n)
            smap = {s: xs[i] for i, s in enumerate(system.states)}
            levels = {
                c: ca.Function(  # indexed names: contact names may hold characters like '@'
                    f"phi_{i}",
                    [xs],
                    [to_casadi(system.substituted(system.contacts[c].level), smap)],
                )
                for i, c in enumerate(contacts)
            }
            for row in structure.rows:
                g.append(levels[row.contact](node(row.node)))
                kinds.append("clearance" if row.clearance else row.kind)
                row_nodes.append(row.node)
        xs = ca.SX.sym("x", n)
        smap = {s: xs[i] for i, s in enumerate(system.states)}
        self.piece_functions = [
            ca.Function(
                f"path_{ci}",
                [xs],
                [ca.vertcat(*[to_casadi(system.substituted(q), smap) for q in c.pieces])],
            )
            for ci, c in enumerate(structure.path_constraints)
        ]
        path_lower = []
        offset_sel = 0
        for row in structure.path_rows:
            q = self.piece_counts[row.constraint]
            pieces = self.piece_functions[row.constraint](node(row.node))
            g.append(ca.dot(selection[offset_sel : offset_sel + q], pieces))
            kinds.append("path")
            row_nodes.append(row.node)
            path_lower.append(structure.path_constraints[row.constraint].lower)
            offset_sel += q
        self.path_lower = np.array(path_lower, dtype=float)
        self.kinds = np.array(kinds)
        self.row_nodes = np.array(row_nodes, dtype=int)
        self.n_constraints = len(kinds)
        objective = w_e * effort + w_r * ca.sumsqr(z - z_ref)
        nlp = {"x": z, "p": p, "f": objective, "g": ca.vertcat(*g)}
        self._symbols = (z, p, nlp["g"])
        self._jacobian: ca.Function | None = None
        self.effort_function = ca.Function("effort", [z, p], [effort])
        ipopt = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": options.tolerance,
            "ipopt.constr_viol_tol": options.constraint_tolerance,
            "ipopt.max_iter": options.max_iterations,
            "ipopt.max_wall_time": options.max_wall_time,
            "error_on_fail": False,
        }
        if options.warm_barrier:
            # warm-start barrier settings (used only for initial="warm", see refine()): a small
            # initial barrier parameter and no push of the guess into the interior
            ipopt["ipopt.mu_init"] = WARM_BARRIER_MU_INIT
            for name in ("bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac"):
                ipopt[f"ipopt.{name}"] = WARM_BARRIER_PUSH
        self.solver = ca.nlpsol("refine", "ipopt", nlp, ipopt)
        self._phis = phis
        self.build_time = time.perf_counter() - t0

    # -------------------------------------------------------------------- numbers in and out
    def parameters(
        self,
        x0: np.ndarray,
        goals: Sequence[np.ndarray],
        durations: np.ndarray,
        z_ref: np.ndarray,
        effort_weight: float,
        warm_weight: float,
        selection: np.ndarray | None = None,
    ) -> np.ndarray:
        """Pack ``p = (x0, g_1..g_G, T, z_ref, sigma, w_e, w_r)``.

        ``selection`` is the one-hot piece choice of the path rows (:meth:`select_pieces`);
        required when the structure has path rows.
        """
        if selection is None:
            if self.n_selection:
                raise ValueError("parameters(): the path rows need a piece selection")
            selection = np.zeros(0)
        return np.concatenate(
            [
                np.asarray(x0, dtype=float),
                *[np.asarray(gl, dtype=float) for gl in goals],
                np.asarray(durations, dtype=float),
                np.asarray(z_ref, dtype=float),
                np.asarray(selection, dtype=float),
                [float(effort_weight), float(warm_weight)],
            ]
        )

    def select_pieces(self, states: np.ndarray) -> np.ndarray:
        """One-hot ``sigma``: per path row, the piece that is largest at the node ``states``.

        ``states`` are the node states (KN+1 x n) of the warm start.
        """
        out = []
        for row in self.structure.path_rows:
            values = np.asarray(
                self.piece_functions[row.constraint](states[row.node]), dtype=float
            ).ravel()
            hot = np.zeros(values.size)
            hot[int(np.argmax(values))] = 1.0
            out.append(hot)
        return np.concatenate(out) if out else np.zeros(0)

    def path_values(self, states: np.ndarray) -> np.ndarray:
        """``max_k q_k(X_node)`` per path row at the node ``states`` (the constraint's value)."""
        return np.array(
            [
                float(np.max(np.asarray(self.piece_functions[r.constraint](states[r.node]))))
                for r in self.structure.path_rows
            ]
        )

    def dependent_goal_rows(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Mask of the goal rows linearly dependent on the earlier equality rows at ``z``.

        Equality rows are taken in the order continuity, contact equalities (events and held
        contacts), goals; :func:`dependent_rows` decides (Gram-Schmidt in that order).

        The test runs block by block between consecutive goal nodes ``a < b``: the previous goal
        (or ``x0``) fixes ``X_a``, so a goal row at ``b`` depends on the earlier rows exactly when
        it depends on the continuity and contact rows of the nodes in ``(a, b]`` with ``X_a``
        held fixed. (Small dense blocks instead of the whole NLP.)
        """
        if self._jacobian is None:
            zs, ps, gs = self._symbols
            self._jacobian = ca.Function("jac_g", [zs, ps], [ca.jacobian(gs, zs)])
        J = ca.DM(self._jacobian(z, p)).sparse().tocsr()
        mask = np.zeros(self.n_constraints, dtype=bool)
        goal_rows = np.flatnonzero(self.kinds == "goal")
        if goal_rows.size == 0:
            return mask
        level = (self.kinds == "event") | (self.kinds == "held")
        cont = self.kinds == "eq"
        previous = 0
        for b in sorted(set(self.row_nodes[goal_rows].tolist())):
            inside = (self.row_nodes > previous) & (self.row_nodes <= b)
            order = np.concatenate(
                [
                    np.flatnonzero(cont & inside),
                    np.flatnonzero(level & inside),
                    goal_rows[self.row_nodes[goal_rows] == b],
                ]
            )
            block = J[order]
            fixed = set(self.x_index[previous].tolist()) if previous > 0 else set()
            cols = [c for c in np.unique(block.indices) if c not in fixed]
            dependent = dependent_rows(block[:, cols].toarray(), DEPENDENT_ROW_RTOL)
            for row, dep in zip(order, dependent, strict=True):
                if dep and self.kinds[row] == "goal":
                    mask[row] = True
            previous = b
        return mask

    def bounds(
        self, durations: np.ndarray, options: RefinementOptions
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``lbx, ubx, lbg, ubg`` for the call-time options."""
        lbx = np.full(self.n_variables, -np.inf)
        ubx = np.full(self.n_variables, np.inf)
        if options.input_bound is not None:
            for idx in self.u_index:
                lbx[idx.ravel()] = -options.input_bound
                ubx[idx.ravel()] = options.input_bound
        if self.t_index is not None:
            lo, hi = options.duration_bounds
            lbx[self.t_index] = lo * np.asarray(durations)
            ubx[self.t_index] = hi * np.asarray(durations)
        lbg = np.zeros(self.n_constraints)
        ubg = np.zeros(self.n_constraints)
        free = (self.kinds == "free") | (self.kinds == "clearance") | (self.kinds == "path")
        ubg[free] = np.inf
        lbg[self.kinds == "path"] = self.path_lower
        if options.lift_clearance is not None:
            lbg[self.kinds == "clearance"] = options.lift_clearance
        return lbx, ubx, lbg, ubg

    def pack(
        self, inputs: Sequence[np.ndarray], states: np.ndarray, durations: np.ndarray
    ) -> np.ndarray:
        """``z`` from inputs per segment (N x m full), node states (KN+1 x n) and durations."""
        z = np.zeros(self.n_variables)
        for k, s in enumerate(self.structure.strata):
            act = list(self.structure.active[s])
            z[self.u_index[k].ravel()] = np.asarray(inputs[k])[:, act].ravel()
        z[self.x_index[1:].ravel()] = np.asarray(states)[1:].ravel()
        if self.t_index is not None:
            z[self.t_index] = durations
        return z

    def unpack(
        self, z: np.ndarray, durations: np.ndarray
    ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        """Inverse of :meth:`pack`: (inputs per segment N x m full, node states, durations)."""
        m, N = len(self.system.inputs), self.structure.intervals
        inputs = []
        for k, s in enumerate(self.structure.strata):
            u = np.zeros((N, m))
            u[:, list(self.structure.active[s])] = z[self.u_index[k]]
            inputs.append(u)
        states = np.vstack([np.full(self.n, np.nan), z[self.x_index[1:]]])
        T = z[self.t_index] if self.t_index is not None else np.asarray(durations, dtype=float)
        return inputs, states, np.asarray(T, dtype=float)

    def rollout(
        self, x0: np.ndarray, inputs: Sequence[np.ndarray], durations: np.ndarray
    ) -> np.ndarray:
        """Node states from ``x0`` under the NLP's own RK4 (the warm start's states)."""
        N = self.structure.intervals
        out = [np.asarray(x0, dtype=float)]
        x = out[0]
        for k, s in enumerate(self.structure.strata):
            phi = self._phis[(s, self.structure.substeps[k])]
            act = list(self.structure.active[s])
            for j in range(N):
                x = np.asarray(phi(x, np.asarray(inputs[k][j])[act], durations[k] / N)).ravel()
                out.append(x)
        return np.array(out)

    def segments(
        self, z: np.ndarray, durations: np.ndarray, labels: Sequence[str]
    ) -> list[Segment]:
        """The refined plan: one :class:`Segment` per shooting interval."""
        inputs, _, T = self.unpack(z, durations)
        N = self.structure.intervals
        return [
            Segment(s, float(T[k] / N), tuple(float(v) for v in inputs[k][j]), labels[k])
            for k, s in enumerate(self.structure.strata)
            for j in range(N)
        ]

    def solve(
        self,
        z0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
    ) -> NLPSolution:
        """One IPOPT call; never raises for a solver failure."""
        t0 = time.perf_counter()
        try:
            sol = self.solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        except RuntimeError as exc:  # evaluation errors (NaN in the model) end here
            return NLPSolution(
                np.asarray(z0, dtype=float),
                f"Error: {exc}".splitlines()[0],
                False,
                0,
                float("nan"),
                time.perf_counter() - t0,
            )
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        return NLPSolution(
            np.asarray(sol["x"], dtype=float).ravel(),
            status,
            status in IPOPT_SUCCESS,
            int(stats.get("iter_count", 0)),
            float(sol["f"]),
            elapsed,
        )


_CACHE: weakref.WeakKeyDictionary[StratifiedSystem, dict[tuple, ShootingNLP]] = (
    weakref.WeakKeyDictionary()
)


def get_nlp(
    system: StratifiedSystem, structure: ShootingStructure, options: RefinementOptions
) -> tuple[ShootingNLP, bool]:
    """The built NLP for ``structure`` (cached per system); returns it and whether it was cached."""
    per_system = _CACHE.setdefault(system, {})
    key = structure.key(options)
    if key in per_system:
        return per_system[key], True
    nlp = ShootingNLP(system, structure, options)
    per_system[key] = nlp
    return nlp, False


def clear_cache() -> None:
    """Forget every built solver."""
    _CACHE.clear()
