"""Tests of coordinates of words, first/second kind round trips and word synthesis."""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.lie import (
    HallBasis,
    TensorAlgebra,
    backward_coordinates_of_word,
    backward_from_first_kind,
    backward_from_group,
    first_kind_from_backward,
    first_kind_from_group,
    forward_coordinates_of_word,
    forward_from_group,
    group_from_backward,
    group_from_forward,
    group_from_word,
    merge_word,
    synthesize_word,
    word_inverse,
)

CHECK_WORD = [(0, 2.0), (1, 3.0)]
CHECK_BACKWARD = [2, 3, 6, 6, 9, 4, 9, 9]
CHECK_FIRST_KIND = [2, 3, 3, 1, -1.5, 0, -1.5, 0]
SYNTH_TOL = 1e-12
SYNTH_SIZES = [(2, 2), (2, 3), (2, 4), (3, 2), (3, 3)]


def _random_word(rng, m, n):
    return [(int(rng.integers(m)), float(rng.normal())) for _ in range(n)]


def test_math_md_check_vector():
    basis = HallBasis(2, 4)
    algebra = TensorAlgebra(2, 4)
    np.testing.assert_allclose(
        backward_coordinates_of_word(basis, CHECK_WORD), CHECK_BACKWARD, atol=1e-14
    )
    S = group_from_word(algebra, CHECK_WORD)
    np.testing.assert_allclose(backward_from_group(algebra, basis, S), CHECK_BACKWARD, atol=1e-13)
    np.testing.assert_allclose(
        first_kind_from_group(algebra, basis, S), CHECK_FIRST_KIND, atol=1e-13
    )
    np.testing.assert_allclose(
        first_kind_from_backward(algebra, basis, CHECK_BACKWARD), CHECK_FIRST_KIND, atol=1e-13
    )
    # forward: e^{2 X1} e^{3 X2} is already a forward product
    np.testing.assert_allclose(
        forward_coordinates_of_word(basis, CHECK_WORD), [2, 3, 0, 0, 0, 0, 0, 0], atol=1e-13
    )


@pytest.mark.parametrize(("m", "k"), [(2, 4), (2, 5), (3, 3), (3, 4), (4, 3)])
def test_sussmann_expansion_matches_tensor_peel(m, k):
    basis = HallBasis(m, k)
    algebra = TensorAlgebra(m, k)
    rng = np.random.default_rng(m * 10 + k)
    for n in (1, 3, 9):
        word = _random_word(rng, m, n)
        exact = backward_coordinates_of_word(basis, word)
        peeled = backward_from_group(algebra, basis, group_from_word(algebra, word))
        np.testing.assert_allclose(exact, peeled, atol=1e-11)


@pytest.mark.parametrize(("m", "k"), [(2, 4), (3, 3), (2, 6)])
def test_round_trips(m, k):
    basis = HallBasis(m, k)
    algebra = TensorAlgebra(m, k)
    rng = np.random.default_rng(17)
    h = rng.normal(size=len(basis))
    np.testing.assert_allclose(
        backward_from_group(algebra, basis, group_from_backward(algebra, basis, h)), h, atol=1e-12
    )
    np.testing.assert_allclose(
        forward_from_group(algebra, basis, group_from_forward(algebra, basis, h)), h, atol=1e-12
    )
    c = first_kind_from_backward(algebra, basis, h)
    np.testing.assert_allclose(backward_from_first_kind(algebra, basis, c), h, atol=1e-12)
    # degree-1 and degree-2 parts: c1 = h1, and the product is not the first kind in general
    d1 = basis.indices_of_degree(1)
    np.testing.assert_allclose(c[d1.start : d1.stop], h[d1.start : d1.stop], atol=1e-14)
    assert np.max(np.abs(c - h)) > 1e-3


def test_backward_and_forward_differ():
    basis = HallBasis(2, 3)
    algebra = TensorAlgebra(2, 3)
    h = np.array([1.0, 1.0, 0.0, 0.0, 0.0])
    S = group_from_backward(algebra, basis, h)  # e^{X2} e^{X1}
    np.testing.assert_allclose(forward_from_group(algebra, basis, S)[2], -1.0, atol=1e-14)


def test_word_helpers():
    word = [(0, 1.0), (0, 2.0), (1, 0.5), (1, -0.5), (0, -1.0)]
    assert merge_word(word) == [(0, 2.0)]
    assert merge_word([(1, 0.0)]) == []
    assert word_inverse([(0, 1.0), (1, 2.0)]) == [(1, -2.0), (0, -1.0)]
    algebra = TensorAlgebra(2, 3)
    w = [(0, 0.3), (1, -1.2), (0, 0.7)]
    prod = algebra.mul(group_from_word(algebra, w), group_from_word(algebra, word_inverse(w)))
    np.testing.assert_allclose(prod.flat(), algebra.one().flat(), atol=1e-14)


@pytest.mark.parametrize(("m", "k"), SYNTH_SIZES)
def test_synthesize_word_reaches_random_targets(m, k, capsys):
    basis = HallBasis(m, k)
    algebra = TensorAlgebra(m, k)
    rng = np.random.default_rng(1000 + 10 * m + k)
    counts = []
    for _ in range(3):
        h = rng.normal(size=len(basis))
        word = synthesize_word(basis, h, algebra=algebra)
        np.testing.assert_allclose(
            backward_coordinates_of_word(basis, word), h, atol=SYNTH_TOL, rtol=0
        )
        assert all(t != 0.0 for _, t in word)
        assert all(a != b for (a, _), (b, _) in zip(word, word[1:], strict=False))
        counts.append(len(word))
    with capsys.disabled():
        print(f"\n  synthesize_word m={m} k={k}: segments {counts}")


def test_synthesize_zero_and_letter_targets():
    basis = HallBasis(2, 3)
    assert synthesize_word(basis, np.zeros(len(basis))) == []
    h = np.zeros(len(basis))
    h[1] = -2.5
    assert synthesize_word(basis, h) == [(1, -2.5)]
    with pytest.raises(ValueError):
        synthesize_word(basis, np.zeros(3))
