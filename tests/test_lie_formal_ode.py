"""Tests of the formal ODE in backward / forward P. Hall coordinates."""

from __future__ import annotations

import numpy as np
import pytest
import sympy
from scipy.integrate import solve_ivp

from stratopt.lie import (
    FormalODE,
    HallBasis,
    TensorAlgebra,
    backward_from_group,
    forward_from_group,
)

TENSOR_RTOL = 1e-13
MATCH_TOL = 1e-10
T_FINAL = 1.3


def _math_md_rows():
    h1, h2 = sympy.symbols("h1 h2")
    v = sympy.symbols("v1:9")
    half, sixth = sympy.Rational(1, 2), sympy.Rational(1, 6)
    return [
        v[0],
        v[1],
        v[2] + h1 * v[1],
        v[3] + h1 * v[2] + half * h1**2 * v[1],
        v[4] + h2 * v[2] + h1 * h2 * v[1],
        v[5] + h1 * v[3] + half * h1**2 * v[2] + sixth * h1**3 * v[1],
        v[6] + h1 * v[4] + h2 * v[3] + h1 * h2 * v[2] + half * h1**2 * h2 * v[1],
        v[7] + h2 * v[4] + half * h2**2 * v[2] + half * h1 * h2**2 * v[1],
    ]


def test_math_md_table_rows_1_to_8():
    ode = FormalODE(HallBasis(2, 4))
    rhs = ode.rhs_symbolic()
    assert len(rhs) == 8
    for got, want in zip(rhs, _math_md_rows(), strict=True):
        assert sympy.expand(got - want) == 0, (got, want)


@pytest.mark.parametrize("kind", ["backward", "forward"])
@pytest.mark.parametrize(("m", "k"), [(2, 3), (3, 3), (2, 5)])
def test_matrix_is_unit_lower_triangular_and_inverse_of_rhs(kind, m, k):
    ode = FormalODE(HallBasis(m, k), kind)
    M = ode.matrix_symbolic()
    s = len(ode.basis)
    for i in range(s):
        assert M[i, i] == 1
        for j in range(i + 1, s):
            assert M[i, j] == 0
    hdot = sympy.Matrix(ode.rhs_symbolic())
    residual = (M * hdot - sympy.Matrix(ode.v_symbols)).applyfunc(sympy.expand)
    assert residual == sympy.zeros(s, 1)


def test_casadi_function_name_and_values():
    basis = HallBasis(3, 3)
    ode = FormalODE(basis, "forward")
    f = ode.casadi_function
    assert f.name() == "formal_ode_forward_m3_k3"
    assert f is ode.casadi_function
    rng = np.random.default_rng(3)
    h, v = rng.normal(size=(2, len(basis)))
    np.testing.assert_allclose(np.asarray(f(h, v)).ravel(), ode.rhs(h, v), atol=1e-13)
    H, V = rng.normal(size=(2, len(basis), 5))
    np.testing.assert_allclose(ode.rhs(H, V)[:, 2], ode.rhs(H[:, 2], V[:, 2]), atol=1e-13)
    subs = dict(zip(ode.h_symbols, h, strict=True)) | dict(zip(ode.v_symbols, v, strict=True))
    sym = np.array([float(e.subs(subs)) for e in ode.rhs_symbolic()])
    np.testing.assert_allclose(sym, ode.rhs(h, v), atol=1e-12)


def test_invalid_kind_and_shapes():
    with pytest.raises(ValueError):
        FormalODE(HallBasis(2, 2), "sideways")
    ode = FormalODE(HallBasis(2, 2))
    with pytest.raises(ValueError):
        ode.rhs(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError):
        ode.integrate(lambda t: np.zeros((2, t.size)))


def _inputs(kind_of_input: str, s: int, rng):
    a = rng.normal(size=(s, 4))
    if kind_of_input == "constant":
        return lambda t: np.repeat(a[:, [0]], np.size(t), axis=1)
    if kind_of_input == "polynomial":
        return lambda t: a[:, [0]] + a[:, [1]] * t + a[:, [2]] * t**2
    return lambda t: a[:, [0]] + a[:, [1]] * np.sin(3 * t) + a[:, [2]] * np.cos(2 * t + a[:, [3]])


def _tensor_solution(algebra, basis, v_of_t, T):
    """S(T) for S' = S V(t), S(0) = 1, V = sum v_i E(B_i), integrated in the tensor algebra."""
    splits = np.cumsum(algebra.sizes)[:-1]

    def f(t, y):
        S = algebra.from_levels(np.split(y, splits))
        V = algebra.lie_from_coefficients(basis, v_of_t(np.array([t]))[:, 0])
        return algebra.mul(S, V).flat()

    sol = solve_ivp(
        f, (0.0, T), algebra.one().flat(), method="DOP853", rtol=TENSOR_RTOL, atol=TENSOR_RTOL
    )
    assert sol.success
    return algebra.from_levels(np.split(sol.y[:, -1], splits))


@pytest.mark.parametrize("kind", ["backward", "forward"])
@pytest.mark.parametrize("inp", ["constant", "polynomial", "trig"])
@pytest.mark.parametrize(("m", "k"), [(2, 2), (2, 4), (3, 3)])
def test_integrate_matches_tensor_ode(kind, inp, m, k):
    basis = HallBasis(m, k)
    algebra = TensorAlgebra(m, k)
    ode = FormalODE(basis, kind)
    rng = np.random.default_rng(100 * m + k)
    v_of_t = _inputs(inp, len(basis), rng)
    sol = ode.integrate(v_of_t, T_FINAL)
    assert sol.converged
    S = _tensor_solution(algebra, basis, v_of_t, T_FINAL)
    peel = backward_from_group if kind == "backward" else forward_from_group
    np.testing.assert_allclose(sol.h_final, peel(algebra, basis, S), atol=MATCH_TOL, rtol=0)


@pytest.mark.parametrize("kind", ["backward", "forward"])
@pytest.mark.parametrize(("m", "k"), [(2, 3), (2, 5), (3, 4)])
def test_integrate_constant_matches_exponential(kind, m, k):
    basis = HallBasis(m, k)
    algebra = TensorAlgebra(m, k)
    ode = FormalODE(basis, kind)
    v = np.random.default_rng(5).normal(size=len(basis))
    T = 0.8
    S = algebra.exp(algebra.scale(algebra.lie_from_coefficients(basis, v), T))
    peel = backward_from_group if kind == "backward" else forward_from_group
    np.testing.assert_allclose(ode.integrate_constant(v, T), peel(algebra, basis, S), atol=1e-12)


@pytest.mark.parametrize("kind", ["backward", "forward"])
@pytest.mark.parametrize(("m", "k"), [(2, 4), (3, 3)])
def test_chebyshev_matches_solve_ivp_on_formal_ode(kind, m, k):
    ode = FormalODE(HallBasis(m, k), kind)
    v_of_t = _inputs("trig", len(ode.basis), np.random.default_rng(11))
    sol = ode.integrate(v_of_t, 2.0)
    ref = solve_ivp(
        lambda t, h: ode.rhs(h, v_of_t(np.array([t]))[:, 0]),
        (0.0, 2.0),
        np.zeros(len(ode.basis)),
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
    )
    np.testing.assert_allclose(sol.h_final, ref.y[:, -1], atol=MATCH_TOL, rtol=0)


def test_node_doubling_on_rough_input():
    ode = FormalODE(HallBasis(2, 3))
    sol = ode.integrate(lambda t: np.vstack([np.sin(40 * t)] * 5), 1.0, nodes=16)
    assert sol.nodes > 16
    assert sol.converged
    assert sol.error_estimate < 1e-12
