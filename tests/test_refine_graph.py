"""The refinement NLP's graph (stratopt.refine.nlp): values and derivatives against references.

A small system with every kind of row (continuity in several ``(stratum, substeps)`` groups,
a stratum without inputs, end points with a dropped component, contact events, held and free
contact rows, a lift clearance, path constraints of one and two pieces), with fixed and with free
durations. The NLP's ``g`` and ``f`` (the functions IPOPT calls) are compared with a plain NumPy
construction (SymPy-lambdified dynamics, a hand-written RK4), its Jacobian and Lagrangian Hessian
with central finite differences, and the mapped-blocks graph with the fully inlined SX graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from stratopt.config import load_problem
from stratopt.plan import Segment
from stratopt.refine import PathConstraint, RefinementOptions, ShootingNLP, build_structure
from stratopt.systems.strata import cached_system_from_spec

TOY = """\
name: toy
description: every kind of refinement row on five states
parameters: {l: 0.5}
states: [x, y, th, h1, h2]
inputs: [v, w, a]
contacts:
  c1: {level: h1}
  c2: {level: h2 - l*sin(x)}
strata:
  S12:
    contacts: [c1, c2]
    dynamics: {x: cos(th)*v, y: sin(th)*v, th: w*x, h2: l*cos(x)*cos(th)*v}
  S1:
    contacts: [c1]
    dynamics: {x: v, h2: a*y}
  S2:
    contacts: [c2]
    dynamics: {h1: a, th: w}
  R:
    contacts: []
    dynamics: {}
"""
PLAN = [("S12", 0.3), ("S1", 0.2), ("R", 0.1), ("S2", 0.25), ("S12", 0.2), ("S12", 0.15)]
"""Strata and durations: substeps 4, 2, 1, 4, 2, 2 at max_step 0.05 (S12 in two groups)."""
MAX_STEP = 0.05
CLEARANCE = 0.01
SCALE = 0.3
"""Size of the random decision variables and parameters."""
FD_STEP = 1e-6
FD_TOL = 1e-6
"""Central differences of step 1e-6 are good to about 1e-9 here."""
VALUE_TOL = 1e-12
DURATION_RANGE = (0.05, 0.3)
"""Random durations (free durations: decision variables) are drawn from this range."""


@dataclass(frozen=True)
class Waypoint:
    state: tuple[float, ...]
    kind: str
    segment_end: int


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    path = tmp_path_factory.mktemp("toy") / "toy.yaml"
    path.write_text(TOY)
    return cached_system_from_spec(load_problem(path))[0]


def _problem(system, durations: str):
    x, y, th, h1, h2 = system.states
    segments = [Segment(s, T, (0.1, -0.2, 0.3)) for s, T in PLAN]
    waypoints = [
        Waypoint((0.1,) * 5, "inserted", 1),
        Waypoint((0.2,) * 5, "described", 2),
        Waypoint((0.3,) * 5, "described", len(PLAN)),
    ]
    paths = [
        PathConstraint("two pieces", (x - y, sp.sin(th) + h1), frozenset({0, 1, 2}), -0.5),
        PathConstraint("one piece", (h2 - x**2,), None, -1.0),
    ]
    options = RefinementOptions(max_step=MAX_STEP, durations=durations, lift_clearance=CLEARANCE)
    return build_structure(system, segments, waypoints, options, paths), options


@pytest.fixture(scope="module", params=["fixed", "free"])
def built(request, system):
    """(nlp, structure, options, reference) with reference(z, p, durations) -> (g, f, kinds)."""
    structure, options = _problem(system, request.param)
    nlp = ShootingNLP(system, structure, options)
    return nlp, structure, options, _reference(system, structure, nlp)


def _random_point(nlp, seed: int = 0):
    rng = np.random.default_rng(seed)
    z = SCALE * rng.standard_normal(nlp.n_variables)
    p = SCALE * rng.standard_normal(nlp.n_parameters)
    K = nlp.structure.n_segments
    durations = rng.uniform(*DURATION_RANGE, K)
    held = len(nlp.structure.held)
    start = nlp.n_parameters - 3 - K - held - nlp.n_selection - nlp.n_variables - K
    p[start : start + K] = durations
    # the substep branch of every segment (parametric substeps), as parameters() packs it
    p[nlp.n_parameters - 3 - K : nlp.n_parameters - 3] = _branches(nlp)
    if nlp.t_index is not None:
        z[nlp.t_index] = rng.uniform(*DURATION_RANGE, K)
    p[-3:] = (0.7, 1.3, 0.0)  # w_e, w_r, w_s
    return z, p, durations


def _branches(nlp) -> list[float]:
    """The branch entries of p: each segment's substeps as an index into the NLP's levels."""
    if not nlp.parametric:
        return [0.0] * nlp.structure.n_segments
    return [float(nlp.levels.index(M)) for M in nlp.structure.substeps]


def _reference(system, structure, nlp):
    """``(z, p, durations) -> (g, f, kinds)``: the NLP of the module docstring, by hand."""
    n, N = system.n, structure.intervals
    G, K = len(structure.goals), structure.n_segments
    args = (tuple(system.states), tuple(system.inputs))
    rhs = {
        s: sp.lambdify(args, system.substituted(system.strata[s].dynamics), "numpy")
        for s in set(structure.strata)
    }
    pieces = [
        sp.lambdify([system.states], [system.substituted(q) for q in c.pieces], "numpy")
        for c in structure.path_constraints
    ]

    def rk4(s, x, u, dt, M):
        def f(y):
            return np.asarray(rhs[s](tuple(y), tuple(u)), dtype=float).ravel()

        h = dt / M
        for _ in range(M):
            k1 = f(x)
            k2 = f(x + h / 2 * k1)
            k3 = f(x + h / 2 * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def evaluate(z, p, durations):
        inputs, states, T = nlp.unpack(z, durations)
        states[0] = p[:n]
        goals = p[n : n + G * n].reshape(G, n)
        z_ref = p[n + G * n + K : n + G * n + K + nlp.n_variables]
        # p = (x0, goals, T, z_ref, sigma, held times, substep branches, w_e, w_r, w_s)
        sigma = p[n + G * n + K + nlp.n_variables : len(p) - 3 - K - len(structure.held)]
        w_e, w_r = p[-3], p[-2]
        g, kinds, effort = [], [], 0.0
        for k, s in enumerate(structure.strata):
            for j in range(N):
                i = k * N + j
                u = inputs[k][j]
                g += list(states[i + 1] - rk4(s, states[i], u, T[k] / N, structure.substeps[k]))
                kinds += ["eq"] * n
                effort += float(u @ u) * T[k] / N
        for i, goal in enumerate(structure.goals):
            comps = list(goal.components)
            g += list(states[goal.node][comps] - goals[i][comps])
            kinds += ["goal"] * len(comps)
        for row in structure.rows:
            g.append(system.levels(states[row.node])[row.contact])
            kinds.append("clearance" if row.clearance else row.kind)
        offset = 0
        for row in structure.path_rows:
            values = np.asarray(pieces[row.constraint](states[row.node]), dtype=float)
            g.append(float(np.dot(sigma[offset : offset + values.size], values)))
            kinds.append("path")
            offset += values.size
        f = w_e * effort + w_r * float(np.sum((z - z_ref) ** 2))
        return np.array(g), f, kinds

    return evaluate


def test_the_toy_has_every_kind_of_row(built):
    nlp, structure, _, _ = built
    assert {"eq", "goal", "event", "held", "free", "clearance", "path"} <= set(nlp.kinds)
    assert 0 in [u.shape[1] for u in nlp.u_index]  # a stratum without inputs
    assert len(set(zip(structure.strata, structure.substeps, strict=True))) == len(PLAN) - 1
    assert any(len(g.components) < nlp.n for g in structure.goals)  # a dropped component
    assert {len(c.pieces) for c in structure.path_constraints} == {1, 2}


def test_values_match_a_numpy_construction(built):
    nlp, _, _, reference = built
    z, p, durations = _random_point(nlp)
    g_ref, f_ref, kinds = reference(z, p, durations)
    g = np.asarray(nlp.solver.get_function("nlp_g")(z, p)).ravel()
    f = float(nlp.solver.get_function("nlp_f")(z, p))
    assert list(nlp.kinds) == kinds
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=VALUE_TOL)
    assert f == pytest.approx(f_ref, rel=VALUE_TOL)
    # the Jacobian function's own g (what IPOPT reads with the Jacobian) is the same g
    g_jac, _ = nlp.solver.get_function("nlp_jac_g")(z, p)
    np.testing.assert_array_equal(np.asarray(g_jac).ravel(), g)


def test_jacobian_matches_central_differences(built):
    nlp, _, _, reference = built
    z, p, durations = _random_point(nlp, seed=1)
    J = ca.DM(nlp.solver.get_function("nlp_jac_g")(z, p)[1]).full()
    fd = np.empty_like(J)
    for j in range(nlp.n_variables):
        e = np.zeros(nlp.n_variables)
        e[j] = FD_STEP
        plus = reference(z + e, p, durations)[0]
        minus = reference(z - e, p, durations)[0]
        fd[:, j] = (plus - minus) / (2 * FD_STEP)
    np.testing.assert_allclose(J, fd, rtol=0, atol=FD_TOL)


def test_lagrangian_hessian_matches_central_differences(built):
    nlp, _, _, _ = built
    z, p, _ = _random_point(nlp, seed=2)
    lam_f = 0.8
    lam_g = np.random.default_rng(3).standard_normal(nlp.n_constraints)
    jac_g = nlp.solver.get_function("nlp_jac_g")
    grad_f = nlp.solver.get_function("nlp_grad_f")

    def grad_lagrangian(zz):
        J = ca.DM(jac_g(zz, p)[1]).full()
        return lam_f * np.asarray(grad_f(zz, p)[1]).ravel() + J.T @ lam_g

    upper = ca.DM(nlp.solver.get_function("nlp_hess_l")(z, p, lam_f, lam_g)).full()
    assert np.array_equal(upper, np.triu(upper))  # IPOPT reads the upper triangle
    H = upper + upper.T - np.diag(np.diag(upper))
    fd = np.empty_like(H)
    for j in range(nlp.n_variables):
        e = np.zeros(nlp.n_variables)
        e[j] = FD_STEP
        fd[:, j] = (grad_lagrangian(z + e) - grad_lagrangian(z - e)) / (2 * FD_STEP)
    np.testing.assert_allclose(H, fd, rtol=0, atol=FD_TOL)


def test_mapped_blocks_equal_the_inlined_sx_graph(system, built):
    nlp, structure, options, _ = built
    assert nlp.graph == "blocks"
    sx = ShootingNLP(system, structure, options, graph="sx")
    z, p, _ = _random_point(nlp, seed=4)
    lam = np.random.default_rng(5).standard_normal(nlp.n_constraints)
    for name, args in [
        ("nlp_f", (z, p)),
        ("nlp_g", (z, p)),
        ("nlp_grad_f", (z, p)),
        ("nlp_jac_g", (z, p)),
        ("nlp_hess_l", (z, p, 0.6, lam)),
    ]:
        ours = nlp.solver.get_function(name)(*args)
        ref = sx.solver.get_function(name)(*args)
        ours, ref = (v if isinstance(v, (list, tuple)) else [v] for v in (ours, ref))
        for a, b in zip(ours, ref, strict=True):
            a, b = ca.DM(a), ca.DM(b)
            assert a.sparsity() == b.sparsity(), name
            np.testing.assert_allclose(a.full(), b.full(), rtol=0, atol=VALUE_TOL, err_msg=name)
    for name in ("kinds", "row_nodes", "path_lower"):
        np.testing.assert_array_equal(getattr(nlp, name), getattr(sx, name))


NEW_OBJECTIVES = {
    "effort_held": {"objective": "effort", "durations": "free"},
    "smooth_held": {"objective": "smooth", "durations": "free"},
    "time_fixed": {"objective": "time"},
    "time_free": {"objective": "time", "durations": "free"},
}
TOY_LIMITS = {"velocity": {"v": 0.5, "w": 1.0}, "acceleration": {"v": 1.0, "a": 2.0}}


@pytest.fixture(scope="module", params=sorted(NEW_OBJECTIVES))
def built_objective(request, system):
    """The toy NLP with a named objective (held-time and time rows), blocks and SX graphs."""
    options = RefinementOptions(
        max_step=MAX_STEP,
        lift_clearance=CLEARANCE,
        limits=TOY_LIMITS,
        **NEW_OBJECTIVES[request.param],
    )
    structure = build_structure(
        system,
        [Segment(s, T, (0.1, -0.2, 0.3)) for s, T in PLAN],
        [Waypoint((0.2,) * 5, "described", 2), Waypoint((0.3,) * 5, "described", len(PLAN))],
        options,
    )
    return (
        ShootingNLP(system, structure, options),
        ShootingNLP(system, structure, options, graph="sx"),
        structure,
    )


def test_named_objectives_blocks_equal_sx_and_fd_hessian(built_objective):
    nlp, sx, structure = built_objective
    if structure.objective == "time":
        assert "time" in set(nlp.kinds)
    if structure.free_durations and structure.objective != "time":
        assert list(nlp.kinds).count("hold") == len(structure.held) == 2
    z, p, _ = _random_point(nlp, seed=6)
    p[-1] = 0.9  # w_s
    if nlp.timed:
        z[nlp.s_index] = np.abs(z[nlp.s_index]) + 0.1
    lam = np.random.default_rng(7).standard_normal(nlp.n_constraints)
    for name, args in [
        ("nlp_f", (z, p)),
        ("nlp_g", (z, p)),
        ("nlp_jac_g", (z, p)),
        ("nlp_hess_l", (z, p, 0.6, lam)),
    ]:
        ours = nlp.solver.get_function(name)(*args)
        ref = sx.solver.get_function(name)(*args)
        ours, ref = (v if isinstance(v, (list, tuple)) else [v] for v in (ours, ref))
        for a, b in zip(ours, ref, strict=True):
            np.testing.assert_allclose(
                ca.DM(a).full(), ca.DM(b).full(), rtol=0, atol=1e-11, err_msg=name
            )
    # the held rows: sum of the group's durations minus its held time
    g = np.asarray(nlp.solver.get_function("nlp_g")(z, p)).ravel()
    for r, (a, b) in zip(np.flatnonzero(nlp.kinds == "hold"), structure.held, strict=True):
        t_h = p[nlp._held_start + list(structure.held).index((a, b))]
        assert g[r] == pytest.approx(np.sum(z[nlp.t_index[a:b]]) - t_h, abs=1e-14)
    jac_g = nlp.solver.get_function("nlp_jac_g")
    grad_f = nlp.solver.get_function("nlp_grad_f")

    def grad_lagrangian(zz):
        J = ca.DM(jac_g(zz, p)[1]).full()
        return 0.6 * np.asarray(grad_f(zz, p)[1]).ravel() + J.T @ lam

    upper = ca.DM(nlp.solver.get_function("nlp_hess_l")(z, p, 0.6, lam)).full()
    H = upper + upper.T - np.diag(np.diag(upper))
    fd = np.empty_like(H)
    for j in range(nlp.n_variables):
        e = np.zeros(nlp.n_variables)
        e[j] = FD_STEP
        fd[:, j] = (grad_lagrangian(z + e) - grad_lagrangian(z - e)) / (2 * FD_STEP)
    np.testing.assert_allclose(H, fd, rtol=0, atol=FD_TOL)
