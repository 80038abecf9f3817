"""The multiple-shooting NLP of a refinement, built once per structure and solved by IPOPT.

For a stratum sequence ``S_0 .. S_{K-1}`` with N intervals per segment and RK4 substeps ``M_k``:

Decision variables ``z`` (segment by segment, then the durations when they are free)
    ``U_{k,j} in R^{m_k}`` (the inputs acting on ``S_k``; the others are 0 there) for
    j = 0..N-1, and the node states ``X_{kN+j} in R^n`` for j = 1..N.

Parameters ``p``
    ``x0``; the goals ``g_i`` (full states); the fixed durations ``T_k``; the reference
    ``z_ref`` (the warm start); the piece selection ``sigma`` of the path rows (one-hot per row,
    chosen at the warm start); the held times; each segment's RK4 substeps ``M_k`` (as the index
    of its level, below); the weights ``w_e``, ``w_r``, ``w_s``.

NLP::

    min_z   w_e * sum_{k,j} |U_{k,j}|^2 (T_k / N)  +  w_r * ||z - z_ref||^2
            + sum_c w_c sum_i dt_i (c(X_i, U_i) + c(X_{i+1}, U_i)) / 2     (cost terms, optional)
    s.t.    X_{kN+j+1} = Phi_{S_k}^{M_k}(X_{kN+j}, U_{k,j}, T_k / N)   (continuity, X_0 = x0)
            X_{e_i N}[c_i] = g_i[c_i]                                   (end points)
            phi_c(X_node) = 0                       (contact events / held contacts)
            phi_c(X_node) >= 0  or  >= clearance    (free contacts; air-phase midpoints)
            sum_k sigma_{r,k} q_{c,k}(X_node) >= lower_c   (path rows r of constraint c)
            -u_max <= U <= u_max                    (optional)
            lo_j <= U_{k,i,j} <= hi_j               (optional input bounds, per input)
            lo T_k^warm <= T_k <= hi T_k^warm       (free durations only)

``Phi^M(x, u, dt)`` is M classical RK4 steps of ``h = dt / M`` of the stratum's driftless
dynamics ``f_S(x, u)``, built as CasADi SX from the same SymPy model the planner uses
(:func:`stratopt.systems.compile.to_casadi`). IPOPT (MUMPS) solves it through ``nlpsol``; the
goals, ``x0``, durations, reference, weights and substeps are parameters, so one solver serves
every request on the same stratum sequence (and rows): :func:`get_nlp` builds it once per system
and key and re-solves it for new goals, starts and durations (issue 27, "build once, solve
many"). The substeps ``M_k`` follow the durations (:func:`stratopt.refine.problem.substeps_for`),
so they are parameters too: the continuity rows of a stratum are one switched block
(``Function.conditional``) whose branch ``l`` is ``Phi^{L_l}`` for the levels ``L_l = 1, 2, 4,
..`` up to a cap (:func:`stratopt.refine.problem.substep_levels`); instance ``t`` evaluates only
the branch of its segment's ``M_k``, with the branch's own SX derivatives (patterns united over
the branches). The rows, derivatives and IPOPT iterates are those of the NLP with the substeps
in the graph, bit for bit (``parametric_substeps=False`` builds that one; tests compare them).

How the graph is built (``graph="blocks"``, the default)
    The rows of g fall into *blocks*, each computed by one small SX function of a few local
    inputs, ``r_t = F_b(v_t, q_t)`` for the instances t of block b: ``v_t`` are entries of
    ``w = (z, p)`` (differentiated; entries of p, such as ``x0`` in the first interval, get no
    derivative) and ``q_t`` entries of p. One block per ``(S_k, M_k)`` for the continuity rows
    (``v = (X_i, U_i, X_{i+1}[, T_k])``, ``r = X_{i+1} - Phi(X_i, U_i, T_k / N)``), one for the
    end-point rows (``r = X_node[c] - g_i[c]``), one per contact for the level rows
    (``r = phi_c(X_node)``) and one per path constraint (``r = sigma_r . q_c(X_node)``). The NLP
    is an MX graph with one call of ``F_b.map(count)`` per block and one index vector that puts
    the rows in the order of :attr:`ShootingNLP.kinds`: a few dozen nodes however long the plan.
    IPOPT gets exact derivatives assembled from each block's own SX derivatives, mapped the same
    way (``jac_g`` and ``hess_lag`` of ``nlpsol``): the Jacobian from ``dF_b/dv`` (every row of g
    belongs to one instance), the Hessian of the Lagrangian ``lam_f f + lam_g^T g`` from
    ``d^2 (lam_g[rows_t]^T F_b) / dv^2`` (summed where instances share a variable, such as a node
    state) plus ``lam_f`` times the Hessian of the objective (CasADi's AD of its small MX
    expression). Leaving the derivatives to ``nlpsol``'s AD of the mapped graph works too, but
    its forward and adjoint sweeps through the maps (symbolic seeds, no simplification) made each
    IPOPT iteration 2.5 to 4 times slower. ``graph="sx"`` is the reference: the same NLP in SX
    with every interval's RK4 inlined, differentiated by ``nlpsol``; its build grows with the plan
    (6.8 s against 0.25 s for the 2640 intervals of configs/hexapod_constant_refined.yaml) for
    the same IPOPT iterations and about the same solve time.
"""

from __future__ import annotations

import copy
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from stratopt.plan import Segment
from stratopt.refine.options import (
    DEPENDENT_ROW_RTOL,
    TIME_SPEED_FLOOR,
    WARM_BARRIER_MU_INIT,
    WARM_BARRIER_PUSH,
    WARM_MULTIPLIER_INIT_MAX,
    RefinementOptions,
)
from stratopt.refine.problem import ShootingStructure, substep_levels
from stratopt.stopping import check_stop, remaining_time
from stratopt.systems.compile import BufferedFunction, to_casadi
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.profiles import rest_to_rest_terms

GRAPHS = ("blocks", "sx")
"""The builders of the NLP graph (see the module docstring)."""
GRAPH = "blocks"
"""The builder :class:`ShootingNLP` uses unless told otherwise."""
MIN_WALL_TIME = 1e-3
"""Smallest ``max_wall_time`` given to IPOPT (it must be positive) when a deadline is close."""
PARAMETRIC_SUBSTEPS = True
"""Whether :class:`ShootingNLP` (``blocks`` graph) takes each segment's RK4 substeps as a
parameter: the NLP of a stratum sequence then serves every plan on it whatever substeps its
durations ask for (:func:`get_nlp`), built once and re-solved for new goals, starts and
durations."""
MAP_PARALLELIZATION = "serial"
"""How a mapped block function evaluates its instances (``Function.map``): one after another."""

N_WEIGHTS = 3
"""Weights at the end of p: ``w_e`` (effort), ``w_r`` (distance to z_ref), ``w_s`` (changes)."""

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
    ipopt_wall_time: float = 0.0
    """IPOPT's own wall time of the call (``nlpsol`` statistic ``t_wall_total``)."""
    ipopt_proc_time: float = 0.0
    """IPOPT's own process (CPU) time of the call (``t_proc_total``)."""


def stratum_rhs(system: StratifiedSystem, stratum: str) -> ca.Function:
    """``f_S(x, u_active)``: the stratum's dynamics as an SX function of the acting inputs."""
    st = system.strata[stratum]
    active = st.active_inputs()
    n = system.n
    xs = ca.SX.sym("xs", n)
    u = ca.SX.sym("u", len(active))
    symbol_map: dict[sp.Symbol, ca.SX] = {s: xs[i] for i, s in enumerate(system.states)}
    for j, uj in enumerate(system.inputs):
        symbol_map[uj] = u[active.index(j)] if j in active else ca.SX(0)
    f_expr = system.substituted(st.dynamics)
    return ca.Function(
        "f", [xs, u], [ca.vertcat(*[to_casadi(f_expr[i], symbol_map) for i in range(n)])]
    )


def rk4_interval(
    system: StratifiedSystem, stratum: str, substeps: int, rhs: ca.Function | None = None
) -> ca.Function:
    """``Phi(x, u_active, dt)``: ``substeps`` RK4 steps of ``h = dt / substeps`` on ``stratum``.

    ``x_{i+1} = x_i + h/6 (k1 + 2 k2 + 2 k3 + k4)`` with ``k1 = f(x_i)``, ``k2 = f(x_i + h/2 k1)``,
    ``k3 = f(x_i + h/2 k2)``, ``k4 = f(x_i + h k3)`` and u constant over the interval.
    ``rhs`` is :func:`stratum_rhs` of the stratum when already built.
    """
    f = stratum_rhs(system, stratum) if rhs is None else rhs
    n, m = f.size1_in(0), f.size1_in(1)
    y, u, h = ca.SX.sym("y", n), ca.SX.sym("u", m), ca.SX.sym("h")
    k1 = f(y, u)
    k2 = f(y + h / 2 * k1, u)
    k3 = f(y + h / 2 * k2, u)
    k4 = f(y + h * k3, u)
    step = ca.Function("rk4_step", [y, u, h], [y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    x, dt = ca.SX.sym("x", n), ca.SX.sym("dt")
    h = dt / substeps
    y = x
    for _ in range(substeps):
        y = step(y, u, h)  # inlined: Phi is one flat SX graph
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


@dataclass(frozen=True)
class _Block:
    """Rows of g computed by one SX function: ``r_t = F(v_t, q_t)`` for the instances t.

    Attributes
    ----------
    name : str
    v, q, r : SX
        Local inputs (differentiated), local parameters and the rows, column vectors.
    v_index : (count, len(v)) int array
        ``v_t = w[v_index[t]]`` with ``w = (z, p)``: entries >= n_variables are parameters.
    q_index : (count, len(q)) int array
        ``q_t = p[q_index[t]]``.
    rows : (count, len(r)) int array
        The rows of g that ``r_t`` gives.
    branches : tuple of SX
        A switched block (the continuity rows of one stratum, parametric substeps): the rows
        ``r`` of every substep level; instance t evaluates branch ``p[branch_index[t]]``
        (``Function.conditional``: only that branch runs). Empty for an ordinary block.
    levels : tuple of int
        The substep level of each branch.
    branch_index : (count, 1) int array or None
    """

    name: str
    v: ca.SX
    q: ca.SX
    r: ca.SX
    v_index: np.ndarray
    q_index: np.ndarray
    rows: np.ndarray
    branches: tuple = ()
    levels: tuple[int, ...] = ()
    branch_index: np.ndarray | None = None

    @property
    def count(self) -> int:
        return self.rows.shape[0]


class ShootingNLP:
    """A built refinement NLP and its IPOPT solver (see the module docstring).

    Parameters
    ----------
    system : StratifiedSystem
    structure : ShootingStructure
    options : RefinementOptions
        Only the structural options are used here; numbers come with each call.
    graph : {"blocks", "sx"} or None
        How the graph is built (module docstring); None means :data:`GRAPH`.
    zero_multipliers : bool
        The IPOPT instance built with the NLP (the other one is created on its first
        :meth:`solve`): zero or least-squares initial multipliers.
    parametric_substeps : bool or None
        With the ``blocks`` graph, whether each segment's RK4 substeps are a parameter (one
        switched continuity block per stratum) instead of part of the graph (one block per
        stratum and substeps); None means :data:`PARAMETRIC_SUBSTEPS`. Both give the same rows,
        derivatives and IPOPT iterates.
    """

    def __init__(
        self,
        system: StratifiedSystem,
        structure: ShootingStructure,
        options: RefinementOptions,
        graph: str | None = None,
        zero_multipliers: bool = False,
        parametric_substeps: bool | None = None,
    ):
        t0 = time.perf_counter()
        graph = GRAPH if graph is None else graph
        if graph not in GRAPHS:
            raise ValueError(f"ShootingNLP: graph {graph!r}; expected one of {GRAPHS}")
        self.system = system
        self.structure = structure
        self.graph = graph
        if parametric_substeps is None:
            parametric_substeps = PARAMETRIC_SUBSTEPS
        self.parametric = graph == "blocks" and parametric_substeps
        """Whether each segment's RK4 substeps are a parameter (the ``blocks`` graph): the NLP
        then serves every structure of its key (:meth:`ShootingStructure.key`), bound to one by
        :meth:`bound`."""
        self.levels = (
            substep_levels(structure.substeps, options)
            if self.parametric
            else tuple(sorted(set(structure.substeps)))
        )
        self._level_index = {m: i for i, m in enumerate(self.levels)}
        self.cost_terms = tuple(options.cost)
        self.input_bounds_at: tuple[np.ndarray, np.ndarray] | None = None
        """``(lbx, ubx)`` of the last :meth:`bounds` call with input bounds (else None)."""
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
        self.timed = structure.objective == "time"
        self.s_index = self.a_index = None
        if self.timed:
            self.s_index = offset + np.arange(K * N)
            self.a_index = offset + K * N + np.arange(K * N)
            offset += 2 * K * N
        self.n_variables = offset
        G = len(structure.goals)
        H = len(structure.held)
        self.piece_counts = [len(c.pieces) for c in structure.path_constraints]
        self.n_selection = sum(self.piece_counts[r.constraint] for r in structure.path_rows)
        self.n_parameters = n + G * n + K + self.n_variables + self.n_selection + H + K + N_WEIGHTS
        # ---------------------------------------------------------------- layout of p
        self._goal_start = n
        self._duration_start = n + G * n
        self._ref_start = self._duration_start + K
        self._selection_start = self._ref_start + self.n_variables
        self._held_start = self._selection_start + self.n_selection
        self._branch_start = self._held_start + H
        # ---------------------------------------------------------------- small SX functions
        phis = _PHI_CACHE.setdefault(system, {})
        self._phis: dict[tuple[str, int], ca.Function] = {}
        wanted = (
            [(s, M) for s in dict.fromkeys(structure.strata) for M in self.levels]
            if self.parametric
            else list(zip(structure.strata, structure.substeps, strict=True))
        )
        for key in wanted:
            s = key[0]
            if key not in phis:
                if (s, 0) not in phis:  # M = 0: the stratum's right-hand side itself
                    phis[(s, 0)] = stratum_rhs(system, s)
                phis[key] = rk4_interval(system, s, key[1], phis[(s, 0)])
            self._phis[key] = phis[key]
        xs = ca.SX.sym("x", n)
        smap = {s: xs[i] for i, s in enumerate(system.states)}
        self._levels = {
            c: ca.Function(  # indexed names: contact names may hold characters like '@'
                f"phi_{i}", [xs], [to_casadi(system.substituted(system.contacts[c].level), smap)]
            )
            for i, c in enumerate(system.contacts)
        }
        self.piece_functions = [
            ca.Function(
                f"path_{ci}",
                [xs],
                [ca.vertcat(*[to_casadi(system.substituted(q), smap) for q in c.pieces])],
            )
            for ci, c in enumerate(structure.path_constraints)
        ]
        # ---------------------------------------------------------------- rows of g
        kinds: list[str] = ["eq"] * (K * N * n)
        row_nodes: list[int] = np.repeat(np.arange(1, K * N + 1), n).tolist()
        for goal in structure.goals:
            kinds += ["goal"] * len(goal.components)
            row_nodes += [goal.node] * len(goal.components)
        if system.contacts:
            for row in structure.rows:
                kinds.append("clearance" if row.clearance else row.kind)
                row_nodes.append(row.node)
        for row in structure.path_rows:
            kinds.append("path")
            row_nodes.append(row.node)
        for _a, b in structure.held:
            kinds.append("hold")
            row_nodes.append(b * N)
        self._time_rows = self._time_row_layout() if self.timed else []
        for i, r in self._time_rows:
            kinds += ["time"] * r
            row_nodes += [i + 1] * r
        self.path_lower = np.array(
            [structure.path_constraints[r.constraint].lower for r in structure.path_rows],
            dtype=float,
        )
        self.kinds = np.array(kinds)
        self.row_nodes = np.array(row_nodes, dtype=int)
        self.n_constraints = len(kinds)
        # ---------------------------------------------------------------- graph and solver
        ipopt = {
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "record_time": True,  # t_wall_total, t_proc_total in stats() (IPOPT's own time)
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": options.tolerance,
            "ipopt.constr_viol_tol": options.constraint_tolerance,
            "ipopt.max_iter": options.max_iterations,
            "ipopt.max_wall_time": options.max_wall_time,
            "error_on_fail": False,
        }
        pivot_order = options.pivot_order(self.n_variables)
        if pivot_order is not None:
            ipopt["ipopt.mumps_pivot_order"] = pivot_order
        if options.warm_barrier:
            # warm-start barrier settings (used only for initial="warm", see refine()): a small
            # initial barrier parameter and no push of the guess into the interior
            ipopt["ipopt.mu_init"] = WARM_BARRIER_MU_INIT
            for name in ("bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac"):
                ipopt[f"ipopt.{name}"] = WARM_BARRIER_PUSH
        if graph == "blocks":
            z, p, objective, g, effort = self._graph_blocks()
            ipopt["jac_g"] = self._jac_g
            ipopt["hess_lag"] = self._hess_lag
        else:
            z, p, objective, g, effort = self._graph_sx()
        if g.shape[0] != self.n_constraints:  # the row layout above and the graph must agree
            raise AssertionError(f"g has {g.shape[0]} rows, expected {self.n_constraints}")
        self.effort_function = ca.Function("effort", [z, p], [effort])
        self._problem = {"x": z, "p": p, "f": objective, "g": g}
        self._ipopt = ipopt
        self._solvers: dict[bool, ca.Function] = {}
        self._ipopt_instance(zero_multipliers)  # the one the first solve needs, built here
        self.build_time = time.perf_counter() - t0

    def bound(self, structure: ShootingStructure) -> ShootingNLP:
        """This NLP for ``structure``, a structure of the same key whose segments may take other
        RK4 substeps (parametric substeps): a shallow copy sharing the graph and the IPOPT
        instances, whose :attr:`structure` (substeps, the parameters :meth:`parameters` packs,
        the steps of :meth:`rollout`) is ``structure``; this NLP itself when they agree."""
        if structure.substeps == self.structure.substeps:
            return self
        if not self.parametric:
            raise ValueError("bound(): the substeps of an 'sx' NLP are fixed")
        missing = sorted(set(structure.substeps) - set(self.levels))
        if missing or len(structure.substeps) != self.structure.n_segments:
            raise ValueError(
                f"bound(): substeps {structure.substeps} do not fit levels {self.levels}"
            )
        other = copy.copy(self)
        other.structure = structure
        other.input_bounds_at = None
        return other

    @property
    def solver(self) -> ca.Function:
        """The IPOPT instance with IPOPT's least-squares initial multipliers."""
        return self._ipopt_instance(False)

    def _ipopt_instance(self, zero_multipliers: bool) -> ca.Function:
        """The IPOPT instance on this NLP's graph with least-squares or zero initial
        multipliers, created on first use (both share the graph and derivative functions)."""
        if zero_multipliers not in self._solvers:
            options = self._ipopt_options(zero_multipliers)
            self._solvers[zero_multipliers] = ca.nlpsol("refine", "ipopt", self._problem, options)
        return self._solvers[zero_multipliers]

    def _deadline_instance(self, zero_multipliers: bool, remaining: float) -> ca.Function:
        """A new IPOPT instance like :meth:`_ipopt_instance` whose ``max_wall_time`` is the
        time left before the command's deadline (:mod:`stratopt.stopping`); not kept, since the
        limit is fixed when an instance is created."""
        options = self._ipopt_options(zero_multipliers)
        options["ipopt.max_wall_time"] = max(remaining, MIN_WALL_TIME)
        return ca.nlpsol("refine", "ipopt", self._problem, options)

    def _ipopt_options(self, zero_multipliers: bool) -> dict:
        """IPOPT's options for this NLP, with zero initial multipliers if asked."""
        options = dict(self._ipopt)
        if zero_multipliers:
            options["ipopt.constr_mult_init_max"] = WARM_MULTIPLIER_INIT_MAX
        return options

    # -------------------------------------------------------------------- the graphs
    def _time_row_layout(self) -> list[tuple[int, int]]:
        """``(interval, rows)``: the rows ``s_i -+ w_ij / vmax_j``, ``s_i q_i -+ w_ij / amax_j``."""
        N, bounds = self.structure.intervals, self.structure.time_bounds
        out = []
        for k, s in enumerate(self.structure.strata):
            act = self.structure.active[s]
            rows = 2 * sum((bounds[j][0] > 0) + (bounds[j][1] > 0) for j in act)
            out += [(k * N + j, rows) for j in range(N)]
        return out

    def _time_rows_sx(self, stratum: str) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """``(u, s, a, dt, r)``: the time rows of one interval on ``stratum`` (module docstring)."""
        act = self.structure.active[stratum]
        bounds = self.structure.time_bounds
        u, s, a, dt = ca.SX.sym("u", len(act)), ca.SX.sym("s"), ca.SX.sym("a"), ca.SX.sym("dt")
        rows = []
        for i, j in enumerate(act):
            w = u[i] * dt
            if bounds[j][0] > 0:
                rows += [s - w * bounds[j][0], s + w * bounds[j][0]]
            if bounds[j][1] > 0:  # a is q_i = (acceleration part) / s_i: no division in the NLP
                rows += [s * a - w * bounds[j][1], s * a + w * bounds[j][1]]
        return u, s, a, dt, ca.vertcat(*rows) if rows else ca.SX(0, 1)

    def _objective(self, z, p, effort):
        """``w_e * effort + w_s * changes + w_r * ||z - z_ref||^2`` (+ the time term).

        ``changes = sum_i |U_{i+1} - U_i|^2`` over consecutive intervals (inputs that do not act
        count as 0), built only when ``w_s`` can be nonzero (objective smooth); the time term is
        ``sum_i (s_i + q_i)`` (objective time; ``q_i`` are the ``a_index`` variables).
        """
        z_ref = p[self._ref_start : self._ref_start + self.n_variables]
        w_e, w_r, w_s = p[-3], p[-2], p[-1]
        f = w_e * effort + w_r * ca.sumsqr(z - z_ref)
        if self.cost_terms:
            f = f + self._extra_cost(z, p)
        if self.structure.objective == "smooth":
            f = f + w_s * self._changes(z)
        if self.timed:
            f = f + ca.sum1(z[self.s_index.tolist()]) + ca.sum1(z[self.a_index.tolist()])
        return f

    def _extra_cost(self, z, p):
        """``sum_c w_c sum_i dt_i (c(X_i, U_i) + c(X_{i+1}, U_i)) / 2``: the cost terms
        (``RefinementOptions.cost``) by the trapezoid rule on every interval, ``X_0 = x0``.

        One SX function per stratum of ``(X_i, U_i, X_{i+1}, T_k)``, mapped over the stratum's
        intervals (inputs that do not act there are 0).
        """
        st, n, N, n_z = self.structure, self.n, self.structure.intervals, self.n_variables
        m = len(self.system.inputs)
        x, y, u_full = ca.SX.sym("x", n), ca.SX.sym("y", n), ca.SX.sym("u", m)
        args = {s: x[i] for i, s in enumerate(self.system.states)}
        args.update({s: u_full[j] for j, s in enumerate(self.system.inputs)})
        at_y = {s: y[i] for i, s in enumerate(self.system.states)}
        at_y.update({s: u_full[j] for j, s in enumerate(self.system.inputs)})
        c_x = c_y = ca.SX(0)
        for term in self.cost_terms:
            expr = self.system.substituted(term.expr)
            c_x = c_x + float(term.weight) * to_casadi(expr, args)
            c_y = c_y + float(term.weight) * to_casadi(expr, at_y)
        node_index = self.x_index.copy()
        node_index[0] = n_z + np.arange(n)  # w = (z, p): node 0 is x0 = p[:n]
        w = ca.vertcat(z, p)
        total = ca.MX(0) if isinstance(z, ca.MX) else ca.SX(0)
        members: dict[str, list[int]] = {}
        for k, s in enumerate(st.strata):
            members.setdefault(s, []).extend(range(k * N, (k + 1) * N))
        for s, intervals in members.items():
            act = list(st.active[s])
            u = ca.SX.sym("ua", len(act))
            full = ca.SX.zeros(m)
            for a, j in enumerate(act):
                full[j] = u[a]
            T = ca.SX.sym("T")
            value = ca.substitute(T / N * (c_x + c_y) / 2, u_full, full)
            f = ca.Function(f"cost_{list(members).index(s)}", [ca.vertcat(x, u, y, T)], [value])
            i = np.array(intervals)
            k, j = i // N, i % N
            u_index = np.array([self.u_index[a][b] for a, b in zip(k, j, strict=True)])
            t_col = self.t_index[k] if self.t_index is not None else n_z + self._duration_start + k
            index = np.hstack(
                [
                    node_index[i],
                    u_index.reshape(i.size, len(act)),
                    node_index[i + 1],
                    t_col[:, None],
                ]
            )
            total = total + ca.sum2(_mapped(f, i.size)(_columns(w, index)))
        return total

    def _changes(self, z):
        """``sum_i |U_{i+1} - U_i|^2`` over consecutive intervals (absent inputs are 0)."""
        m, N = len(self.system.inputs), self.structure.intervals
        full = np.full((self.structure.n_segments * N, m), self.n_variables, dtype=int)
        for k, s in enumerate(self.structure.strata):
            act = list(self.structure.active[s])
            if act:
                full[k * N : (k + 1) * N][:, act] = self.u_index[k]
        if full.shape[0] < 2:
            return ca.MX(0) if isinstance(z, ca.MX) else ca.SX(0)
        zero = ca.MX(1, 1) if isinstance(z, ca.MX) else ca.SX(1, 1)
        ext = ca.vertcat(z, zero)
        return ca.sumsqr(ext[full[1:].ravel().tolist()] - ext[full[:-1].ravel().tolist()])

    def _durations(self, z, p):
        """``T``: the duration variables of z when free, else the parameters."""
        if self.t_index is not None:
            return z[self.t_index.tolist()]
        return p[self._duration_start : self._duration_start + self.structure.n_segments]

    def _graph_sx(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """``(z, p, f, g, effort)`` in SX, every interval's RK4 inlined (the reference build)."""
        st, n, N = self.structure, self.n, self.structure.intervals
        z = ca.SX.sym("z", self.n_variables)
        p = ca.SX.sym("p", self.n_parameters)
        x0 = p[:n]
        T = self._durations(z, p)
        selection = p[self._selection_start : self._selection_start + self.n_selection]

        def node(i: int) -> ca.SX:
            return x0 if i == 0 else z[self.x_index[i].tolist()]

        g: list[ca.SX] = []
        effort = ca.SX(0)
        for k, s in enumerate(st.strata):
            phi = self._phis[(s, st.substeps[k])]
            dt = T[k] / N
            for j in range(N):
                uk = z[self.u_index[k][j].tolist()] if self.u_index[k].size else ca.SX(0, 1)
                g.append(node(k * N + j + 1) - phi(node(k * N + j), uk, dt))
                if self.u_index[k].size:
                    effort = effort + ca.sumsqr(uk) * dt
        for i, goal in enumerate(st.goals):
            comps = list(goal.components)
            goal_ix = self._goal_start + i * n + np.array(comps, dtype=int)
            g.append(node(goal.node)[comps] - p[goal_ix.tolist()])
        if self.system.contacts:
            g += [self._levels[row.contact](node(row.node)) for row in st.rows]
        offset_sel = 0
        for row in st.path_rows:
            q = self.piece_counts[row.constraint]
            pieces = self.piece_functions[row.constraint](node(row.node))
            g.append(ca.dot(selection[offset_sel : offset_sel + q], pieces))
            offset_sel += q
        for h, (a, b) in enumerate(st.held):
            g.append(ca.sum1(T[a:b]) - p[self._held_start + h])
        if self.timed:
            for k, s in enumerate(st.strata):
                u, sv, av, dt, r = self._time_rows_sx(s)
                rows = ca.Function("time_rows", [u, sv, av, dt], [r])
                for j in range(N):
                    i = k * N + j
                    uk = z[self.u_index[k][j].tolist()] if self.u_index[k].size else ca.SX(0, 1)
                    g.append(rows(uk, z[int(self.s_index[i])], z[int(self.a_index[i])], T[k] / N))
        return z, p, self._objective(z, p, effort), ca.vertcat(*g), effort

    def _blocks(self) -> list[_Block]:
        """The blocks of rows of g (module docstring), every row of g in exactly one."""
        st, n, N, nz = self.structure, self.n, self.structure.intervals, self.n_variables
        # node i's state is w[node_index[i]], w = (z, p); node 0 is x0 = p[:n]
        node_index = self.x_index.copy()
        node_index[0] = nz + np.arange(n)
        free = self.t_index is not None
        none = ca.SX(0, 1)
        blocks: list[_Block] = []
        # continuity: X_{i+1} - Phi(X_i, U_i, T_k / N) for the intervals i = kN + j of a group
        if self.parametric:  # one switched block per stratum: the substeps are parameters
            groups: dict[tuple[str, int], list[int]] = {
                (s, 0): [] for s in dict.fromkeys(st.strata)
            }
        else:
            groups = {key: [] for key in self._phis}
        for k, s in enumerate(st.strata):
            groups[(s, 0 if self.parametric else st.substeps[k])] += range(k * N, (k + 1) * N)
        for (s, M), members in groups.items():
            i = np.array(members)
            k, j = i // N, i % N
            m = len(st.active[s])
            x, u, x_next, T = (ca.SX.sym(a, b) for a, b in (("x", n), ("u", m), ("y", n), ("T", 1)))
            u_index = np.array([self.u_index[a][b] for a, b in zip(k, j, strict=True)])
            v_index = [node_index[i], u_index.reshape(i.size, m), node_index[i + 1]]
            if free:
                v, q = ca.vertcat(x, u, x_next, T), none
                v_index.append(self.t_index[k][:, None])
                q_index = np.zeros((i.size, 0), dtype=int)
            else:
                v, q = ca.vertcat(x, u, x_next), T
                q_index = (self._duration_start + k)[:, None]
            if self.parametric:
                branches = tuple(x_next - self._phis[(s, L)](x, u, T / N) for L in self.levels)
                blocks.append(
                    _Block(
                        f"continuity_{s}",
                        v,
                        q,
                        branches[-1],
                        np.hstack(v_index),
                        q_index,
                        i[:, None] * n + np.arange(n),
                        branches,
                        self.levels,
                        (self._branch_start + k)[:, None],
                    )
                )
                continue
            blocks.append(
                _Block(
                    f"continuity_{s}_{M}",
                    v,
                    q,
                    x_next - self._phis[(s, M)](x, u, T / N),
                    np.hstack(v_index),
                    q_index,
                    i[:, None] * n + np.arange(n),
                )
            )
        row = len(st.strata) * N * n
        # end points X_{e_i N}[c] - g_i[c], one instance per row
        state_ix, goal_ix = [], []
        for gi, goal in enumerate(st.goals):
            comps = np.array(goal.components, dtype=int)
            state_ix.append(node_index[goal.node][comps])
            goal_ix.append(self._goal_start + gi * n + comps)
        if state_ix:
            state_col = np.concatenate(state_ix)[:, None]
            x, target = ca.SX.sym("x"), ca.SX.sym("g")
            rows = row + np.arange(state_col.shape[0])[:, None]
            blocks.append(
                _Block(
                    "goals",
                    x,
                    target,
                    x - target,
                    state_col,
                    np.concatenate(goal_ix)[:, None],
                    rows,
                )
            )
            row += state_col.shape[0]
        # contact levels phi_c(X_node), one block per contact
        xs = ca.SX.sym("x", n)
        if self.system.contacts:
            contact_rows: dict[str, list[int]] = {}
            for r, lr in enumerate(st.rows):
                contact_rows.setdefault(lr.contact, []).append(r)
            for c, members in contact_rows.items():
                nodes = np.array([st.rows[r].node for r in members])
                blocks.append(
                    _Block(
                        f"level_{list(self.system.contacts).index(c)}",
                        xs,
                        none,
                        self._levels[c](xs),
                        node_index[nodes],
                        np.zeros((nodes.size, 0), dtype=int),
                        row + np.array(members)[:, None],
                    )
                )
            row += len(st.rows)
        # path rows sigma_r . q_c(X_node), one block per path constraint
        offsets = np.cumsum([0] + [self.piece_counts[pr.constraint] for pr in st.path_rows])
        constraint_rows: dict[int, list[int]] = {}
        for r, pr in enumerate(st.path_rows):
            constraint_rows.setdefault(pr.constraint, []).append(r)
        for ci, members in constraint_rows.items():
            r = np.array(members)
            nodes = np.array([st.path_rows[a].node for a in members])
            sigma = ca.SX.sym("sigma", self.piece_counts[ci])
            blocks.append(
                _Block(
                    f"path_{ci}",
                    xs,
                    sigma,
                    ca.dot(sigma, self.piece_functions[ci](xs)),
                    node_index[nodes],
                    self._selection_start + offsets[r][:, None] + np.arange(sigma.numel()),
                    row + r[:, None],
                )
            )
        row += len(st.path_rows)
        # held times sum_{a <= k < b} T_k - t_h, one block per group (groups differ in size)
        for h, (a, b) in enumerate(st.held):
            T, t_h = ca.SX.sym("T", b - a), ca.SX.sym("t")
            blocks.append(
                _Block(
                    f"hold_{h}",
                    T,
                    t_h,
                    ca.sum1(T) - t_h,
                    self.t_index[a:b][None, :],
                    np.array([[self._held_start + h]]),
                    np.array([[row]]),
                )
            )
            row += 1
        # time rows s_i -+ w_ij / vmax_j, s_i q_i -+ w_ij / amax_j, one block per stratum
        if self.timed:
            members: dict[str, list[tuple[int, int, int]]] = {}
            layout = dict(self._time_rows)
            start = row
            for i, r in self._time_rows:
                k = i // N
                members.setdefault(st.strata[k], []).append((i, r, start))
                start += r
            for s, items in members.items():
                u, sv, av, dt, r = self._time_rows_sx(s)
                if r.numel() == 0:
                    continue
                i = np.array([it[0] for it in items])
                k, j = i // N, i % N
                m = len(st.active[s])
                u_index = np.array([self.u_index[a][b] for a, b in zip(k, j, strict=True)])
                v_index = [u_index.reshape(i.size, m), self.s_index[i][:, None]]
                v_index.append(self.a_index[i][:, None])
                T = ca.SX.sym("T")
                if free:
                    v, q = ca.vertcat(u, sv, av, T), none
                    v_index.append(self.t_index[k][:, None])
                    q_index = np.zeros((i.size, 0), dtype=int)
                else:
                    v, q = ca.vertcat(u, sv, av), T
                    q_index = (self._duration_start + k)[:, None]
                rf = ca.Function("time_rows", [u, sv, av, dt], [r])
                blocks.append(
                    _Block(
                        f"time_{list(dict.fromkeys(st.strata)).index(s)}",
                        v,
                        q,
                        rf(u, sv, av, T / N),
                        np.hstack(v_index),
                        q_index,
                        np.array([it[2] for it in items])[:, None] + np.arange(layout[i[0]]),
                    )
                )
            row = start
        return blocks

    def _block_functions(self, b: _Block, intervals: int) -> tuple:
        """``(F, jac, (jr, jc), hess or None, (hr, hc))`` of a block: its SX function, the
        function of its values and Jacobian nonzeros ``dF/dv`` (at the triplets ``jr, jc``) and
        of the nonzeros of the upper triangle of ``d^2 (lam^T F) / dv^2`` (None when zero).

        A continuity block depends only on its stratum, substeps, ``N`` and whether durations
        are free (its name and sizes): its functions are built once per system and reused by
        every NLP of that system (:data:`_BLOCK_CACHE`), the same functions, so the same
        numbers; the other blocks are small and built per NLP.
        """
        key = None
        if b.name.startswith("continuity_"):
            key = (b.name, b.levels, intervals, b.v.numel(), b.q.numel())
            cached = _BLOCK_CACHE.setdefault(self.system, {}).get(key)
            if cached is not None:
                return cached
        if b.branches:
            out = _switched_functions(b)
            _BLOCK_CACHE[self.system][key] = out
            return out
        F = ca.Function(b.name, [b.v, b.q], [b.r])
        J = ca.jacobian(b.r, b.v)
        jr, jc = (np.array(a, dtype=int) for a in J.sparsity().get_triplet())
        jac = ca.Function(f"{b.name}_jac", [b.v, b.q], [b.r, _nonzeros(J)])
        lam = ca.SX.sym("lam", b.r.numel())
        H = ca.triu(ca.hessian(ca.dot(lam, b.r), b.v)[0])
        hess, hr, hc = None, np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        if H.nnz():
            hr, hc = (np.array(a, dtype=int) for a in H.sparsity().get_triplet())
            hess = ca.Function(f"{b.name}_hess", [b.v, b.q, lam], [_nonzeros(H)])
        out = (F, jac, (jr, jc), hess, (hr, hc))
        if key is not None:
            _BLOCK_CACHE[self.system][key] = out
        return out

    def _graph_blocks(self) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX, ca.MX]:
        """``(z, p, f, g, effort)`` in MX from the mapped blocks; sets ``_jac_g`` and ``_hess_lag``.

        ``g = g_blocks[order]``. The Jacobian ``dg/dz`` holds, for every instance t of a block,
        the nonzeros of ``dF/dv (v_t, q_t)`` at ``(rows[t][a], v_index[t][b])``; the Hessian of
        the Lagrangian is ``lam_f d^2 f/dz^2 + sum_t d^2 (lam_g[rows[t]]^T F)/dv^2 (v_t, q_t)``,
        the latter scattered to ``(v_index[t][a], v_index[t][b])`` and summed where instances
        share a variable. Columns of parameters (``v_index >= n_variables``) are dropped.
        """
        n_z, N = self.n_variables, self.structure.intervals
        z = ca.MX.sym("z", n_z)
        p = ca.MX.sym("p", self.n_parameters)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.n_constraints)
        w = ca.vertcat(z, p)
        order = np.full(self.n_constraints, -1, dtype=int)  # row of g -> row of the blocks' rows
        values: list[ca.MX] = []
        jac_values: list[ca.MX] = []
        jac_nz: list[ca.MX] = []
        hess_nz: list[ca.MX] = []
        jac_entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # row, col, position
        hess_entries: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        done_rows = done_jac = done_hess = 0
        for b in self._blocks():
            _check_distinct(b, n_z)
            V, Q = _columns(w, b.v_index), _columns(p, b.q_index)
            t = np.arange(b.count)[:, None]
            order[b.rows.ravel()] = done_rows + np.arange(b.rows.size)
            done_rows += b.rows.size
            F, jac, (jr, jc), hess, (hr, hc) = self._block_functions(b, N)
            # a switched block's first argument: each instance's branch (substep level)
            args = (V, Q) if b.branch_index is None else (_columns(p, b.branch_index), V, Q)
            values.append(ca.vec(_mapped(F, b.count)(*args)))
            # Jacobian: dF/dv of every instance
            R, JNZ = _mapped(jac, b.count)(*args)
            jac_values.append(ca.vec(R))
            jac_nz.append(ca.vec(JNZ))
            rows, cols = b.rows[:, jr], b.v_index[:, jc]
            keep = cols < n_z
            position = done_jac + t * jr.size + np.arange(jr.size)
            jac_entries.append((rows[keep], cols[keep], position[keep]))
            done_jac += b.count * jr.size
            # Hessian of lam^T F (upper triangle in v)
            if hess is None:
                continue
            hess_nz.append(ca.vec(_mapped(hess, b.count)(*args, _columns(lam_g, b.rows))))
            a, c = b.v_index[:, hr], b.v_index[:, hc]
            keep = (a < n_z) & (c < n_z)
            position = done_hess + t * hr.size + np.arange(hr.size)
            hess_entries.append((np.minimum(a, c)[keep], np.maximum(a, c)[keep], position[keep]))
            done_hess += b.count * hr.size
        if np.any(order < 0):
            raise AssertionError("ShootingNLP: rows of g in no block")
        g = ca.vertcat(*values)[order.tolist()]
        # objective: w_e * sum_{k,j} |U_{k,j}|^2 T_k / N + w_r * ||z - z_ref||^2
        T = self._durations(z, p)
        u_all = np.concatenate([idx.ravel() for idx in self.u_index])
        if u_all.size:
            u_segment = np.concatenate([np.full(idx.size, k) for k, idx in enumerate(self.u_index)])
            u = z[u_all.tolist()]
            effort = ca.dot(u * u, T[u_segment.tolist()]) / N
        else:
            effort = ca.MX(0)
        objective = self._objective(z, p, effort)
        # the constraint Jacobian: every nonzero from exactly one instance
        rows, cols, position = (np.concatenate(e) for e in zip(*jac_entries, strict=True))
        key = cols * self.n_constraints + rows
        if np.unique(key).size != key.size:
            raise AssertionError("ShootingNLP: a Jacobian entry from two instances")
        ccs = np.argsort(key, kind="stable")
        jac_sparsity = _sparsity(self.n_constraints, n_z, rows[ccs], cols[ccs])
        J = ca.MX(jac_sparsity, ca.vertcat(*jac_nz)[position[ccs].tolist()])
        self._jac_g = ca.Function(
            "nlp_jac_g",
            [z, p],
            [ca.vertcat(*jac_values)[order.tolist()], J],
            ["x", "p"],
            ["g", "jac_g_x"],
        )
        # the Hessian of the Lagrangian (upper triangle): shared entries summed by S
        hessian = lam_f * ca.triu(ca.hessian(objective, z)[0])
        if hess_entries:
            rows, cols, position = (np.concatenate(e) for e in zip(*hess_entries, strict=True))
            unique, slot = np.unique(cols * n_z + rows, return_inverse=True)
            S = ca.DM(
                ca.Sparsity.triplet(unique.size, done_hess, slot.tolist(), position.tolist()), 1.0
            )
            hess_sparsity = _sparsity(n_z, n_z, unique % n_z, unique // n_z)
            hessian = hessian + ca.MX(hess_sparsity, ca.mtimes(S, ca.vertcat(*hess_nz)))
        self._hess_lag = ca.Function(
            "nlp_hess_l",
            [z, p, lam_f, lam_g],
            [hessian],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        return z, p, objective, g, effort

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
        smooth_weight: float = 0.0,
    ) -> np.ndarray:
        """Pack ``p = (x0, g_1..g_G, T, z_ref, sigma, t_held, w_e, w_r, w_s)``.

        ``selection`` is the one-hot piece choice of the path rows (:meth:`select_pieces`);
        required when the structure has path rows. ``t_held`` are the sums of ``durations`` over
        the held groups.
        """
        if selection is None:
            if self.n_selection:
                raise ValueError("parameters(): the path rows need a piece selection")
            selection = np.zeros(0)
        T = np.asarray(durations, dtype=float)
        held = [float(np.sum(T[a:b])) for a, b in self.structure.held]
        branch = (
            [float(self._level_index[M]) for M in self.structure.substeps]
            if self.parametric
            else [0.0] * self.structure.n_segments
        )
        return np.concatenate(
            [
                np.asarray(x0, dtype=float),
                *[np.asarray(gl, dtype=float) for gl in goals],
                np.asarray(durations, dtype=float),
                np.asarray(z_ref, dtype=float),
                np.asarray(selection, dtype=float),
                held,
                branch,
                [float(effort_weight), float(warm_weight), float(smooth_weight)],
            ]
        )

    def select_pieces(self, states: np.ndarray) -> np.ndarray:
        """One-hot ``sigma``: per path row, the piece that is largest at the node ``states``
        (the first of equal ones), rows in order, each row's pieces in order.

        ``states`` are the node states (KN+1 x n) of the warm start.
        """
        rows = self.structure.path_rows
        if not rows:
            return np.zeros(0)
        sizes = np.array([self.piece_functions[row.constraint].size1_out(0) for row in rows])
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        out = np.zeros(int(sizes.sum()))
        for members, values in self._constraint_pieces(states):
            out[offsets[members] + np.argmax(values, axis=0)] = 1.0
        return out

    def path_values(self, states: np.ndarray) -> np.ndarray:
        """``max_k q_k(X_node)`` per path row at the node ``states`` (the constraint's value)."""
        out = np.zeros(len(self.structure.path_rows))
        for members, values in self._constraint_pieces(states):
            out[members] = np.max(values, axis=0)
        return out

    def _constraint_pieces(self, states: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per path constraint ``c``: its rows (indices into the path rows) and the values of its
        pieces at their nodes' states, ``(pieces, rows)``; each constraint's piece function
        evaluated once on the states of all its rows (``map``)."""
        rows = self.structure.path_rows
        if not rows:
            return []
        constraint = np.array([row.constraint for row in rows], dtype=int)
        node = np.array([row.node for row in rows], dtype=int)
        maps = self.__dict__.setdefault("_piece_maps", {})
        states = np.asarray(states)
        out = []
        for c in dict.fromkeys(constraint.tolist()):
            members = np.flatnonzero(constraint == c)
            if (c, members.size) not in maps:
                maps[(c, members.size)] = self.piece_functions[c].map(int(members.size))
            f = maps[(c, members.size)]
            values = np.asarray(f(states[node[members]].T), dtype=float)
            out.append((members, values.reshape(-1, members.size)))
        return out

    def dependent_goal_rows(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Mask of the goal rows linearly dependent on the earlier equality rows at ``z``.

        Equality rows are taken in the order continuity, contact equalities (events and held
        contacts), goals; :func:`dependent_rows` decides (Gram-Schmidt in that order).

        The test runs block by block between consecutive goal nodes ``a < b``: the previous goal
        (or ``x0``) fixes ``X_a``, so a goal row at ``b`` depends on the earlier rows exactly when
        it depends on the continuity and contact rows of the nodes in ``(a, b]`` with ``X_a``
        held fixed. (Small dense blocks instead of the whole NLP.)
        """
        # the Jacobian IPOPT uses (both IPOPT instances share it: take one already built)
        jac_g = next(iter(self._solvers.values())).get_function("nlp_jac_g")
        J = ca.DM(jac_g(x=z, p=p)["jac_g_x"]).sparse().tocsr()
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
        self.input_bounds_at = None
        if options.input_bound is not None or options.input_bounds:
            self.input_bounds_at = (lbx, ubx)  # named in the message of a failed solve
        if options.input_bounds:  # per input lo_j <= U_{k,i,j} <= hi_j where input j acts
            names = list(self.system.input_names)
            for k, s in enumerate(self.structure.strata):
                for a, j in enumerate(self.structure.active[s]):
                    lo, hi = options.input_bounds.get(names[j], (-np.inf, np.inf))
                    col = self.u_index[k][:, a]
                    lbx[col] = np.maximum(lbx[col], lo)
                    ubx[col] = np.minimum(ubx[col], hi)
        if self.t_index is not None:
            lo, hi = options.duration_bounds
            lbx[self.t_index] = lo * np.asarray(durations)
            ubx[self.t_index] = hi * np.asarray(durations)
            for a, b in self.structure.held:  # no segment longer than its group's held time
                total = float(np.sum(np.asarray(durations)[a:b]))
                ubx[self.t_index[a:b]] = np.minimum(ubx[self.t_index[a:b]], total)
        if self.timed:
            lbx[self.s_index] = TIME_SPEED_FLOOR
            lbx[self.a_index] = 0.0
        lbg = np.zeros(self.n_constraints)
        ubg = np.zeros(self.n_constraints)
        free = (
            (self.kinds == "free")
            | (self.kinds == "clearance")
            | (self.kinds == "path")
            | (self.kinds == "time")
        )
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
        if self.timed:
            z[self.s_index], z[self.a_index] = self.time_guess(inputs, durations)
        return z

    def time_guess(
        self, inputs: Sequence[np.ndarray], durations: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(s_i, q_i)`` at given inputs: ``s = max(b, sqrt A)``, ``q = A / s``.

        ``b = max_j |w_j| / vmax_j`` and ``A = max_j |w_j| / amax_j`` with ``w = U_i dt_i``;
        ``s`` minimises ``s + A / s`` over ``s >= b``, so ``s + q`` is the interval's rest-to-rest
        minimum time (:func:`stratopt.timing.profiles.rest_to_rest_terms`); ``s`` is kept at least
        ``TIME_SPEED_FLOOR`` (intervals that do not move).
        """
        N, bounds = self.structure.intervals, np.array(self.structure.time_bounds)
        s_out, a_out = [], []
        for k in range(self.structure.n_segments):
            w = np.abs(np.asarray(inputs[k], dtype=float)) * (float(durations[k]) / N)
            b = np.max(w * bounds[:, 0], axis=1)
            a = np.max(w * bounds[:, 1], axis=1)
            sk = np.maximum(rest_to_rest_terms(b, a)[0], TIME_SPEED_FLOOR)
            s_out.append(sk)
            a_out.append(a / sk)
        return np.concatenate(s_out), np.concatenate(a_out)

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
        out = [np.asarray(x0, dtype=float)[None, :]]
        x = out[0][0]
        steps = _ROLLOUT_CACHE.setdefault(self.system, {})
        for k, s in enumerate(self.structure.strata):
            key = (s, self.structure.substeps[k], N)
            if key not in steps:  # the N intervals of a segment in one call, in order
                steps[key] = BufferedFunction(self._phis[key[:2]].mapaccum(N))
            act = list(self.structure.active[s])
            u = np.asarray(inputs[k], dtype=float)[:, act]
            X = steps[key](x, u.T, np.full(N, durations[k] / N)).reshape(N, -1)
            out.append(X)
            x = X[-1]
        return np.vstack(out)

    def segments(
        self, z: np.ndarray, durations: np.ndarray, labels: Sequence[str]
    ) -> list[Segment]:
        """The refined plan: one :class:`Segment` per shooting interval."""
        inputs, _, T = self.unpack(z, durations)
        N = self.structure.intervals
        rows = np.concatenate(inputs).tolist() if inputs else []  # Python floats, row by row
        dt = (np.asarray(T, dtype=float) / N).tolist()
        return [
            Segment(s, dt[k], tuple(rows[k * N + j]), labels[k])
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
        zero_multipliers: bool = False,
    ) -> NLPSolution:
        """One IPOPT call; never raises for a solver failure.

        ``zero_multipliers``: the constraint multipliers start at zero instead of IPOPT's
        least-squares estimate (``constr_mult_init_max`` = WARM_MULTIPLIER_INIT_MAX; see
        ``RefinementOptions.warm_multipliers``). That IPOPT instance shares this NLP's graph and
        derivative functions and is created on its first use (within ``solve_time``).
        """
        check_stop()
        t0 = time.perf_counter()
        remaining = remaining_time()
        if remaining is None:
            solver = self._ipopt_instance(zero_multipliers)
        else:  # a time limit: IPOPT's own wall-time limit ends the solve at the deadline
            solver = self._deadline_instance(zero_multipliers, remaining)
        try:
            sol = solver(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            check_stop()  # the deadline passed (IPOPT stopped at max_wall_time), or a SIGTERM
        except RuntimeError as exc:  # evaluation errors (NaN in the model) end here
            check_stop()
            return NLPSolution(
                np.asarray(z0, dtype=float),
                f"Error: {exc}".splitlines()[0],
                False,
                0,
                float("nan"),
                time.perf_counter() - t0,
            )
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        return NLPSolution(
            np.asarray(sol["x"], dtype=float).ravel(),
            status,
            status in IPOPT_SUCCESS,
            int(stats.get("iter_count", 0)),
            float(sol["f"]),
            elapsed,
            float(stats.get("t_wall_total", 0.0)),
            float(stats.get("t_proc_total", 0.0)),
        )


def _switched_functions(b: _Block) -> tuple:
    """:meth:`ShootingNLP._block_functions` of a switched block: per branch (substep level) the
    rows, Jacobian and Hessian as for an ordinary block, the Jacobians (Hessians) projected on
    the union of the branches' patterns (entries a branch lacks are structural zeros), then one
    ``Function.conditional`` of each kind whose first input selects the branch."""
    lam = ca.SX.sym("lam", b.r.numel())
    Js = [ca.jacobian(r, b.v) for r in b.branches]
    Hs = [ca.triu(ca.hessian(ca.dot(lam, r), b.v)[0]) for r in b.branches]
    j_pattern, h_pattern = Js[0].sparsity(), Hs[0].sparsity()
    for J, H in zip(Js[1:], Hs[1:], strict=True):
        j_pattern, h_pattern = j_pattern.unite(J.sparsity()), h_pattern.unite(H.sparsity())
    jr, jc = (np.array(a, dtype=int) for a in j_pattern.get_triplet())
    hr, hc = (np.array(a, dtype=int) for a in h_pattern.get_triplet())
    Fs, jacs, hesses = [], [], []
    for L, r, J, H in zip(b.levels, b.branches, Js, Hs, strict=True):
        Fs.append(ca.Function(f"{b.name}_{L}", [b.v, b.q], [r]))
        jacs.append(
            ca.Function(f"{b.name}_{L}_jac", [b.v, b.q], [r, _nonzeros(ca.project(J, j_pattern))])
        )
        hesses.append(
            ca.Function(
                f"{b.name}_{L}_hess", [b.v, b.q, lam], [_nonzeros(ca.project(H, h_pattern))]
            )
        )
    F = ca.Function.conditional(b.name, Fs, Fs[-1])
    jac = ca.Function.conditional(f"{b.name}_jac", jacs, jacs[-1])
    hess = None
    if h_pattern.nnz():
        hess = ca.Function.conditional(f"{b.name}_hess", hesses, hesses[-1])
    return F, jac, (jr, jc), hess, (hr, hc)


def _mapped(f: ca.Function, count: int) -> ca.Function:
    """``f`` evaluated on ``count`` columns at once."""
    return f.map(count, MAP_PARALLELIZATION)


def _nonzeros(A: ca.SX) -> ca.SX:
    """The structural nonzeros of ``A`` as a column (column-major order)."""
    return A.nz[:] if A.nnz() else ca.SX(0, 1)


def _sparsity(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> ca.Sparsity:
    """The pattern with nonzeros at ``(rows, cols)``, given in column-major order."""
    colind = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n_cols))])
    return ca.Sparsity(n_rows, n_cols, colind.tolist(), np.asarray(rows).tolist())


def _check_distinct(block: _Block, n_variables: int) -> None:
    """Every instance's local inputs are distinct entries of z (the scatter relies on it)."""
    s = np.sort(block.v_index, axis=1)
    if np.any((np.diff(s, axis=1) == 0) & (s[:, 1:] < n_variables)):
        raise AssertionError(f"ShootingNLP: block {block.name} uses a variable twice")


def _columns(v: ca.MX, index: np.ndarray) -> ca.MX:
    """The matrix with column ``j`` equal to ``v[index[j]]`` (``index`` is count x size)."""
    count, size = index.shape
    if index.size == 0:
        return ca.MX(size, count)
    return ca.reshape(v[index.ravel().tolist()], size, count)


_CACHE: weakref.WeakKeyDictionary[StratifiedSystem, dict[tuple, ShootingNLP]] = (
    weakref.WeakKeyDictionary()
)
_BLOCK_CACHE: weakref.WeakKeyDictionary[StratifiedSystem, dict[tuple, tuple]] = (
    weakref.WeakKeyDictionary()
)
_ROLLOUT_CACHE: weakref.WeakKeyDictionary[StratifiedSystem, dict[tuple, BufferedFunction]] = (
    weakref.WeakKeyDictionary()
)
"""Per system, ``Phi^M`` accumulated over the N intervals of a segment (:meth:`rollout`)."""
"""Per system, the functions of its continuity blocks (:meth:`ShootingNLP._block_functions`)."""
_PHI_CACHE: weakref.WeakKeyDictionary[StratifiedSystem, dict[tuple, ca.Function]] = (
    weakref.WeakKeyDictionary()
)
"""Per system, the RK4 interval functions ``Phi^M`` of each ``(stratum, M)``."""


def get_nlp(
    system: StratifiedSystem,
    structure: ShootingStructure,
    options: RefinementOptions,
    zero_multipliers: bool = False,
) -> tuple[ShootingNLP, bool]:
    """The built NLP for ``structure`` (cached per system); returns it and whether it was cached.

    ``zero_multipliers`` names the IPOPT instance a new NLP builds first (:class:`ShootingNLP`).
    """
    per_system = _CACHE.setdefault(system, {})
    key = structure.key(options, parametric_substeps=GRAPH == "blocks" and PARAMETRIC_SUBSTEPS)
    if key in per_system:
        return per_system[key].bound(structure), True
    check_stop()
    try:
        nlp = ShootingNLP(system, structure, options, zero_multipliers=zero_multipliers)
    finally:  # a stop requested while CasADi built the graph wins over the build's own error
        check_stop()
    per_system[key] = nlp
    return nlp, False


def clear_cache() -> None:
    """Forget every built solver (and the block functions they share)."""
    _CACHE.clear()
    _BLOCK_CACHE.clear()
    _PHI_CACHE.clear()
    _ROLLOUT_CACHE.clear()
