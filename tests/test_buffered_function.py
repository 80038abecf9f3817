"""BufferedFunction: the CasADi buffer evaluation is the Function's own call, bit for bit."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from stratopt.systems.compile import BufferedFunction
from stratopt.systems.flow import StratumFlow


def _unicycle_flow() -> StratumFlow:
    x, y, th, v, w = sp.symbols("x y th v w")
    dynamics = sp.Matrix([v * sp.cos(th), v * sp.sin(th), w])
    return StratumFlow("S", [x, y, th], [v, w], dynamics)


@pytest.mark.parametrize("seed", range(5))
def test_a_buffered_flow_block_equals_the_function_call_bit_for_bit(seed: int) -> None:
    flow = _unicycle_flow()
    rng = np.random.default_rng(seed)
    buffered = BufferedFunction(flow._block)
    for _ in range(20):
        x = rng.normal(size=3)
        uh = np.concatenate([rng.normal(size=2), [abs(rng.normal()) * 1e-2]])
        expected = np.asarray(flow._block(x, uh), dtype=float).ravel()
        got = buffered(x, uh)
        assert np.array_equal(got, expected)


def test_a_buffered_result_is_a_copy_and_scalars_are_accepted() -> None:
    a = ca.SX.sym("a", 2)
    h = ca.SX.sym("h")
    f = ca.Function("f", [a, h], [ca.sin(a) * h])
    buffered = BufferedFunction(f)
    first = buffered(np.array([0.1, 0.2]), 2.0)
    second = buffered(np.array([0.3, 0.4]), 3.0)
    assert np.array_equal(first, np.sin([0.1, 0.2]) * 2.0)
    assert np.array_equal(second, np.asarray(f([0.3, 0.4], 3.0)).ravel())


def test_a_sparse_input_and_a_wrong_argument_count_are_refused() -> None:
    s = ca.SX.sym("s", ca.Sparsity.diag(2))
    with pytest.raises(ValueError, match="sparse"):
        BufferedFunction(ca.Function("g", [s], [ca.sum1(ca.sum2(s))]))
    a = ca.SX.sym("a")
    buffered = BufferedFunction(ca.Function("f", [a], [2 * a]))
    with pytest.raises(ValueError, match="1 expected"):
        buffered(1.0, 2.0)


@pytest.mark.parametrize(
    ("text", "expected"),
    [("top-001_S1", "top_001_S1"), ("3d-walker", "m_3d_walker"), ("a..b", "a_b"), ("S12", "S12")],
)
def test_names_from_runs_become_casadi_identifiers(text: str, expected: str) -> None:
    from stratopt.systems.compile import casadi_name

    assert casadi_name(text) == expected


def test_a_flow_of_a_hyphenated_system_compiles_and_keeps_its_name() -> None:
    x, v = sp.symbols("x v")
    flow = StratumFlow("top-001.v2_S1", [x], [v], sp.Matrix([v]))
    assert flow.name == "top-001.v2_S1"
    assert flow(np.array([0.0]), np.array([2.0]), 0.25)[0] == pytest.approx(0.5, abs=1e-15)
