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
from stratopt.lie.synthesis import reducer_from_kernel

CHECK_WORD = [(0, 2.0), (1, 3.0)]
CHECK_BACKWARD = [2, 3, 6, 6, 9, 4, 9, 9]
CHECK_FIRST_KIND = [2, 3, 3, 1, -1.5, 0, -1.5, 0]
SYNTH_TOL = 1e-12
SYNTH_SIZES = [(2, 2), (2, 3), (2, 4), (3, 2), (3, 3), (4, 3), (6, 2), (2, 5)]
#: Tolerance of "lies in span(K_d)" and of the homomorphism images in the quotient tests.
QUOTIENT_TOL = 1e-11
#: Singular values below this count as zero when computing a kernel by SVD.
NULL_SPACE_TOL = 1e-9
#: Letter substitutions L(X1, X2, X3) -> L(X1, X2): image of each 0-based letter (None = 0).
DELETE_X3 = (0, 1, None)
X3_TO_X1 = (0, 1, 0)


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


def test_synthesize_word_large_targets_and_sparse_targets():
    basis = HallBasis(2, 4)
    rng = np.random.default_rng(5)
    for scale in (1e-6, 25.0):
        h = scale * rng.normal(size=len(basis))
        h[rng.random(len(basis)) < 0.4] = 0.0
        word = synthesize_word(basis, h)
        err = np.max(np.abs(backward_coordinates_of_word(basis, word) - h))
        assert err <= SYNTH_TOL * max(1.0, scale)


# ------------------------------------------------------------------ quotient by a graded ideal
def _substitute_level(level: np.ndarray, m: int, d: int, images) -> np.ndarray:
    """Apply the letter substitution to one flat tensor level of ``T(R^m)`` (into 2 letters)."""
    S = np.zeros((2, m))
    for a, img in enumerate(images):
        if img is not None:
            S[img, a] = 1.0
    x = level.reshape((m,) * d) if d else level
    for axis in range(d):
        x = np.moveaxis(np.tensordot(S, x, axes=([1], [axis])), 0, axis)
    return np.asarray(x).ravel()


def _substitute_tensor(algebra2, tensor, m, images):
    return algebra2.from_levels(
        [_substitute_level(lvl, m, d, images) for d, lvl in enumerate(tensor.levels)]
    )


def _homomorphism_kernels(basis3, basis2, images):
    """Per degree: the matrix of the Lie homomorphism in Hall coordinates and a kernel basis."""
    algebra2 = TensorAlgebra(2, basis3.k)
    algebra3 = TensorAlgebra(3, basis3.k)
    E3 = algebra3.hall_expansion(basis3)
    kernels = {}
    for d in range(1, basis3.k + 1):
        idx = basis3.indices_of_degree(d)
        cols = []
        for i in idx:
            image = _substitute_tensor(algebra2, E3[i], 3, images)
            cols.append(algebra2.project_lie_degree(basis2, image, d))
        phi = np.array(cols).T
        _, sv, vt = np.linalg.svd(phi)
        rank = int(np.sum(sv > NULL_SPACE_TOL))
        kernels[d] = vt[rank:].T
    return kernels


def _assert_in_span(vec, K):
    if K.shape[1] == 0:
        np.testing.assert_allclose(vec, 0.0, atol=QUOTIENT_TOL)
        return
    coeff, *_ = np.linalg.lstsq(K, vec, rcond=None)
    np.testing.assert_allclose(K @ coeff, vec, atol=QUOTIENT_TOL * max(1.0, np.abs(vec).max()))


def _residual_log(basis, word, h):
    algebra = TensorAlgebra(basis.m, basis.k)
    target = group_from_backward(algebra, basis, h)
    residual = algebra.mul(algebra.inverse(group_from_word(algebra, word)), target)
    return first_kind_from_group(algebra, basis, residual)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_reducer_for_deleted_letter(k):
    """``K`` = span of the Hall elements containing X3: the kernel of ``X3 -> 0``."""
    basis = HallBasis(3, k)
    basis2 = HallBasis(2, k)
    in_k = [("3" in el.name) for el in basis]
    for i in range(len(basis)):  # ideal: [B_j, B_i] stays in K for every B_i in K
        if in_k[i]:
            for j in range(len(basis)):
                assert all(in_k[l] for l in basis.bracket(j, i))
    kernels = {}
    for d in range(1, k + 1):
        idx = basis.indices_of_degree(d)
        local = [j for j, i in enumerate(idx) if in_k[i]]
        kernels[d] = np.eye(len(idx))[:, local]
    svd_kernels = _homomorphism_kernels(basis, basis2, DELETE_X3)
    for d in range(1, k + 1):  # the kernel of the homomorphism is the same subspace
        assert svd_kernels[d].shape == kernels[d].shape
        for col in kernels[d].T:
            _assert_in_span(col, svd_kernels[d])
    reducer = reducer_from_kernel(basis, kernels)
    assert all(not in_k[i] for d in reducer.pivots for i in reducer.pivots[d])
    rng = np.random.default_rng(300 + k)
    for _ in range(3):
        h = rng.normal(size=len(basis))
        plain = synthesize_word(basis, h)
        word = synthesize_word(basis, h, reduce=reducer)
        assert {a for a, _ in word} <= {0, 1}
        assert len(word) < len(plain)
        # image in the 2-letter group: the target's factors in K map to 1
        h2 = np.array([h[basis.index_of_name(name)] for name in basis2.names()])
        np.testing.assert_allclose(
            backward_coordinates_of_word(basis2, word), h2, atol=SYNTH_TOL, rtol=0
        )
        c = _residual_log(basis, word, h)
        np.testing.assert_allclose(c[~np.array(in_k)], 0.0, atol=QUOTIENT_TOL)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_reducer_for_substitution_x3_to_x1(k):
    """``K`` = kernel of ``X3 -> X1``: not spanned by Hall elements, so pivots matter."""
    basis = HallBasis(3, k)
    basis2 = HallBasis(2, k)
    algebra3 = TensorAlgebra(3, k)
    algebra2 = TensorAlgebra(2, k)
    kernels = _homomorphism_kernels(basis, basis2, X3_TO_X1)
    reducer = reducer_from_kernel(basis, kernels)
    for d in range(1, k + 1):
        assert reducer.kernel_rank[d] == kernels[d].shape[1]
        assert len(reducer.pivots[d]) == len(basis2.indices_of_degree(d))
    assert reducer.pivots[1] == (0, 1)
    rng = np.random.default_rng(400 + k)
    for _ in range(3):
        h = rng.normal(size=len(basis))
        for d in range(1, k + 1):  # reducer: c - c' in K_d, c' on the pivots, idempotent
            idx = basis.indices_of_degree(d)
            c = h[idx.start : idx.stop]
            red = reducer(d, c)
            _assert_in_span(c - red, kernels[d])
            off = [j for j in range(len(idx)) if idx.start + j not in reducer.pivots[d]]
            np.testing.assert_array_equal(red[off], 0.0)
            np.testing.assert_allclose(reducer(d, red), red, atol=1e-13)
        plain = synthesize_word(basis, h)
        word = synthesize_word(basis, h, reduce=reducer)
        assert len(word) < len(plain)
        c = _residual_log(basis, word, h)
        for d in range(1, k + 1):
            idx = basis.indices_of_degree(d)
            _assert_in_span(c[idx.start : idx.stop], kernels[d])
        # homomorphism images agree: phi(group(W)) = phi(target)
        image_word = [(X3_TO_X1[a], t) for a, t in word]
        target2 = _substitute_tensor(algebra2, group_from_backward(algebra3, basis, h), 3, X3_TO_X1)
        np.testing.assert_allclose(
            backward_coordinates_of_word(basis2, image_word),
            backward_from_group(algebra2, basis2, target2),
            atol=SYNTH_TOL * 10,
            rtol=0,
        )


def test_reducer_identity_and_validation():
    basis = HallBasis(2, 3)
    h = np.random.default_rng(9).normal(size=len(basis))
    identity = reducer_from_kernel(basis, {})
    assert synthesize_word(basis, h, reduce=identity) == synthesize_word(basis, h)
    everything = reducer_from_kernel(basis, {2: np.ones(1), 3: np.eye(2)})
    assert everything.pivots == {2: (), 3: ()}
    word = synthesize_word(basis, h, reduce=everything)
    assert word == [(0, h[0]), (1, h[1])]
    with pytest.raises(ValueError):
        reducer_from_kernel(basis, {4: np.eye(2)})
    with pytest.raises(ValueError):
        reducer_from_kernel(basis, {3: np.eye(3)})
    with pytest.raises(ValueError):
        reducer_from_kernel(basis, {2: np.array([[np.nan]])})
    with pytest.raises(ValueError):
        identity(2, np.zeros(3))
    with pytest.raises(ValueError):
        synthesize_word(basis, h, reduce=lambda d, c: np.zeros(len(c) + 1))
    with pytest.raises(ValueError):
        synthesize_word(basis, h, reduce=lambda d, c: np.full(len(c), np.inf))
