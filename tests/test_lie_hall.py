"""Tests of the P. Hall basis: sizes, order, names, structure constants."""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.lie import HallBasis, TensorAlgebra, hall_expansion_exact, witt_dimension

WITT_TABLE = {
    2: [2, 1, 2, 3, 6, 9, 18, 30],
    3: [3, 3, 8, 18, 48, 116],
    5: [5, 10, 40, 150, 624],
}

M2K5_NAMES = [
    "1",
    "2",
    "[1,2]",
    "[1,[1,2]]",
    "[2,[1,2]]",
    "[1,[1,[1,2]]]",
    "[2,[1,[1,2]]]",
    "[2,[2,[1,2]]]",
    "[1,[1,[1,[1,2]]]]",
    "[2,[1,[1,[1,2]]]]",
    "[2,[2,[1,[1,2]]]]",
    "[2,[2,[2,[1,2]]]]",
    "[[1,2],[1,[1,2]]]",
    "[[1,2],[2,[1,2]]]",
]

SIZES = [(m, k) for m in range(2, 6) for k in range(1, 7)] + [(2, 7), (2, 8)]
STRUCTURE_SIZES = [(2, 5), (2, 6), (3, 4), (4, 3), (3, 5)]


@pytest.mark.parametrize("m", sorted(WITT_TABLE))
def test_witt_values_from_math_md(m):
    expected = WITT_TABLE[m]
    assert [witt_dimension(m, n) for n in range(1, len(expected) + 1)] == expected


@pytest.mark.parametrize(("m", "k"), SIZES)
def test_sizes_per_degree_equal_witt(m, k):
    basis = HallBasis(m, k)
    for d in range(1, k + 1):
        assert len(basis.indices_of_degree(d)) == witt_dimension(m, d)
    assert len(basis) == sum(witt_dimension(m, d) for d in range(1, k + 1))
    assert [el.degree for el in basis] == sorted(el.degree for el in basis)


def test_m2_k5_names_exactly():
    assert HallBasis(2, 5).names() == M2K5_NAMES


@pytest.mark.parametrize(("m", "k"), [(2, 5), (3, 4), (4, 3)])
def test_hall_conditions_and_names_round_trip(m, k):
    basis = HallBasis(m, k)
    for el in basis:
        assert el.index == basis.index_of_name(el.name)
        assert basis[el.index] is el
        if el.letter is None:
            left, right = basis[el.left], basis[el.right]
            assert left.index < right.index
            assert right.letter is not None or right.left <= left.index
            assert el.degree == left.degree + right.degree
            assert basis.index_of(el.left, el.right) == el.index
            assert " " not in el.name
    with pytest.raises(ValueError):
        basis.index_of_name("[2,1]")


@pytest.mark.parametrize(("m", "k"), [(0, 3), (2, 0), (-1, 1)])
def test_invalid_sizes_raise(m, k):
    with pytest.raises(ValueError):
        HallBasis(m, k)


@pytest.mark.parametrize(("m", "k"), STRUCTURE_SIZES)
def test_structure_constants_match_exact_tensor_expansion(m, k):
    basis = HallBasis(m, k)
    E = hall_expansion_exact(basis)
    checked = 0
    for i in range(len(basis)):
        for j in range(len(basis)):
            d = basis[i].degree + basis[j].degree
            c = basis.bracket(i, j)
            if d > k:
                assert c == {}
                continue
            lhs = np.outer(E[i], E[j]).ravel() - np.outer(E[j], E[i]).ravel()
            rhs = np.zeros_like(lhs)
            for l, cl in c.items():
                assert basis[l].degree == d
                assert isinstance(cl, int)
                rhs += cl * E[l]
            np.testing.assert_array_equal(lhs, rhs)
            checked += 1
    assert checked > 0


def test_structure_constant_examples():
    basis = HallBasis(2, 4)
    assert basis.bracket(0, 1) == {2: 1}
    assert basis.bracket(1, 0) == {2: -1}
    assert basis.bracket(1, 1) == {}
    # [[1,2],[1,[1,2]]] has degree 5 > k: truncated
    assert basis.bracket(2, 3) == {}


@pytest.mark.parametrize(("m", "k"), [(2, 5), (3, 4)])
def test_antisymmetry_and_jacobi_on_random_combinations(m, k):
    basis = HallBasis(m, k)
    rng = np.random.default_rng(7)
    s = len(basis)

    def rand():
        return {i: float(x) for i, x in enumerate(rng.normal(size=s))}

    def close(a, b):
        keys = set(a) | set(b)
        return all(abs(a.get(q, 0.0) - b.get(q, 0.0)) < 1e-9 for q in keys)

    def add(*cs):
        out: dict[int, float] = {}
        for c in cs:
            for q, v in c.items():
                out[q] = out.get(q, 0.0) + v
        return out

    br = basis.bracket_combination
    for _ in range(3):
        x, y, z = rand(), rand(), rand()
        assert close(br(x, y), {q: -v for q, v in br(y, x).items()})
        jac = add(br(x, br(y, z)), br(y, br(z, x)), br(z, br(x, y)))
        assert close(jac, {})
        assert any(abs(v) > 1e-6 for v in br(x, br(y, z)).values())


@pytest.mark.parametrize(("m", "k"), [(2, 4), (3, 3)])
def test_float_expansion_matches_exact(m, k):
    basis = HallBasis(m, k)
    algebra = TensorAlgebra(m, k)
    for el, exact, tensor in zip(
        basis, hall_expansion_exact(basis), algebra.hall_expansion(basis), strict=True
    ):
        np.testing.assert_array_equal(tensor.levels[el.degree], exact)
        c = algebra.project_lie(basis, tensor)
        np.testing.assert_allclose(c, np.eye(len(basis))[el.index], atol=1e-12)


def test_project_lie_rejects_non_lie():
    basis = HallBasis(2, 2)
    algebra = TensorAlgebra(2, 2)
    x = algebra.mul(algebra.letter(0), algebra.letter(1))  # e1 e2 is not a Lie element
    with pytest.raises(ValueError, match="not a Lie element"):
        algebra.project_lie(basis, x)
