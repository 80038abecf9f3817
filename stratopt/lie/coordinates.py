"""Coordinates of the first and second kind on the free nilpotent group ``G_k^m``.

Conventions (``/work/shared/MATH.md`` section 1); ``e^A e^B`` means "flow A first, then B":

* backward (second kind): ``S = e^{h_s B_s} ... e^{h_2 B_2} e^{h_1 B_1}``;
* forward (second kind):  ``S = e^{h_1 B_1} e^{h_2 B_2} ... e^{h_s B_s}``;
* first kind:             ``S = exp(sum_i c_i B_i)`` (log-signature in the Hall basis).

A word is a sequence of ``(letter, duration)`` pairs in time order (0-based letter, signed
duration); its group element is ``prod_j exp(t_j X_{a_j})`` from left to right.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import factorial

import numpy as np
from numpy.polynomial import Polynomial

from .hall import HallBasis
from .tensor import TensorAlgebra, TruncatedTensor

__all__ = [
    "backward_coordinates_of_word",
    "backward_from_first_kind",
    "backward_from_group",
    "first_kind_from_backward",
    "first_kind_from_group",
    "forward_coordinates_of_word",
    "forward_from_group",
    "group_from_backward",
    "group_from_first_kind",
    "group_from_forward",
    "group_from_word",
    "sussmann_factorisation",
]

Word = Sequence[tuple[int, float]]


def _check_h(basis: HallBasis, h) -> np.ndarray:
    h = np.asarray(h, dtype=float)
    if h.shape != (len(basis),):
        raise ValueError(f"coordinates must have shape ({len(basis)},), got {h.shape}")
    return h


def _exp_element(algebra: TensorAlgebra, E: list[TruncatedTensor], i: int, t: float):
    return algebra.exp(algebra.scale(E[i], t))


def group_from_backward(algebra: TensorAlgebra, basis: HallBasis, h) -> TruncatedTensor:
    """``S = e^{h_s B_s} ... e^{h_1 B_1}`` (``B_s`` flows first, ``B_1`` last)."""
    h = _check_h(basis, h)
    E = algebra.hall_expansion(basis)
    S = algebra.one()
    for i in reversed(range(len(basis))):
        if h[i] != 0.0:
            S = algebra.mul(S, _exp_element(algebra, E, i, h[i]))
    return S


def group_from_forward(algebra: TensorAlgebra, basis: HallBasis, h) -> TruncatedTensor:
    """``S = e^{h_1 B_1} ... e^{h_s B_s}`` (``B_1`` flows first)."""
    h = _check_h(basis, h)
    E = algebra.hall_expansion(basis)
    S = algebra.one()
    for i in range(len(basis)):
        if h[i] != 0.0:
            S = algebra.mul(S, _exp_element(algebra, E, i, h[i]))
    return S


def group_from_first_kind(algebra: TensorAlgebra, basis: HallBasis, c) -> TruncatedTensor:
    """``S = exp(sum_i c_i E(B_i))``."""
    return algebra.exp(algebra.lie_from_coefficients(basis, _check_h(basis, c)))


def first_kind_from_group(algebra: TensorAlgebra, basis: HallBasis, S: TruncatedTensor):
    """Hall coefficients of ``log S`` (raises ValueError if ``S`` is not group-like)."""
    return algebra.project_lie(basis, algebra.log(S))


def backward_from_group(algebra: TensorAlgebra, basis: HallBasis, S: TruncatedTensor):
    """Backward coordinates ``h`` with ``S = e^{h_s B_s} ... e^{h_1 B_1}``, peeled degree by degree.

    With ``R_1 = S`` and ``Q_d = prod_{deg B_i = d, i descending} e^{h_i B_i}``, degree-``d``
    elements are central modulo higher degrees, so the degree-``d`` Hall coefficients of ``log R_d``
    are the ``h_i`` of degree ``d``; then ``R_{d+1} = R_d Q_d^{-1}``.
    """
    E = algebra.hall_expansion(basis)
    h = np.zeros(len(basis))
    R = S
    for d in range(1, basis.k + 1):
        idx = basis.indices_of_degree(d)
        c = algebra.project_lie_degree(basis, algebra.log(R), d)
        h[idx.start : idx.stop] = c
        if d < basis.k:
            for i in idx:  # Q_d^{-1} = e^{-h_first B_first} ... e^{-h_last B_last}
                if h[i] != 0.0:
                    R = algebra.mul(R, _exp_element(algebra, E, i, -h[i]))
    return h


def forward_from_group(algebra: TensorAlgebra, basis: HallBasis, S: TruncatedTensor):
    """Forward coordinates ``h`` with ``S = e^{h_1 B_1} ... e^{h_s B_s}``, peeled degree by degree.

    ``R_{d+1} = Q_d^{-1} R_d`` with ``Q_d = prod_{deg B_i = d, i ascending} e^{h_i B_i}``.
    """
    E = algebra.hall_expansion(basis)
    h = np.zeros(len(basis))
    R = S
    for d in range(1, basis.k + 1):
        idx = basis.indices_of_degree(d)
        c = algebra.project_lie_degree(basis, algebra.log(R), d)
        h[idx.start : idx.stop] = c
        if d < basis.k:
            for i in idx:  # Q_d^{-1} = e^{-h_last B_last} ... e^{-h_first B_first}; build left
                if h[i] != 0.0:
                    R = algebra.mul(_exp_element(algebra, E, i, -h[i]), R)
    return h


def first_kind_from_backward(algebra: TensorAlgebra, basis: HallBasis, h) -> np.ndarray:
    """First-kind coordinates ``c`` with ``exp(sum c_i B_i) = e^{h_s B_s} ... e^{h_1 B_1}``."""
    return first_kind_from_group(algebra, basis, group_from_backward(algebra, basis, h))


def backward_from_first_kind(algebra: TensorAlgebra, basis: HallBasis, c) -> np.ndarray:
    """Backward coordinates ``h`` of ``exp(sum c_i B_i)``."""
    return backward_from_group(algebra, basis, group_from_first_kind(algebra, basis, c))


def _check_word(word: Word, m: int) -> list[tuple[int, float]]:
    out = []
    for seg in word:
        if len(seg) != 2:
            raise ValueError(f"word segments must be (letter, duration) pairs, got {seg!r}")
        a, t = seg
        a = int(a)
        if not 0 <= a < m:
            raise ValueError(f"letter {a} out of range 0..{m - 1}")
        out.append((a, float(t)))
    return out


def group_from_word(algebra: TensorAlgebra, word: Word) -> TruncatedTensor:
    """``prod_j exp(t_j X_{a_j})`` left to right (the first segment flows first)."""
    S = algebra.one()
    for a, t in _check_word(word, algebra.m):
        if t != 0.0:
            S = algebra.mul(S, algebra.exp_letter(a, t))
    return S


def sussmann_factorisation(basis: HallBasis) -> list[tuple[int, int, int] | None]:
    """For each non-generator ``H = ad_K^n(H')`` with ``n`` maximal: ``(K, n, H')`` (else None).

    ``K = left(H)``; follow right factors while their left factor is ``K``.
    """
    out: list[tuple[int, int, int] | None] = []
    for el in basis.elements:
        if el.letter is not None:
            out.append(None)
            continue
        K = el.left
        n = 1
        cur = basis[el.right]  # type: ignore[index]
        while cur.letter is None and cur.left == K:
            n += 1
            cur = basis[cur.right]  # type: ignore[index]
        out.append((int(K), n, cur.index))  # type: ignore[arg-type]
    return out


def backward_coordinates_of_word(basis: HallBasis, word: Word) -> np.ndarray:
    """Exact backward Hall coordinates of a piecewise-constant word (no tensor algebra).

    Sussmann's product expansion (``MATH.md`` section 3): with only real inputs, for ``H =
    ad_K^n(H')`` with ``n`` maximal, ``h_H' = (h_K^n / n!) h_{H'}'``; during a segment of letter
    ``a`` only ``h_a' = 1`` among the letters. Each ``h_i`` is integrated as an exact polynomial in
    the time ``tau`` of the segment (from 0 to its signed duration), in index order.
    """
    segments = _check_word(word, basis.m)
    fac = sussmann_factorisation(basis)
    s = len(basis)
    h = np.zeros(s)
    inv_fact = [1.0 / factorial(n) for n in range(basis.k + 1)]
    for a, t in segments:
        if t == 0.0:
            continue
        polys: list[Polynomial] = []
        derivs: list[Polynomial | None] = []
        for i in range(s):
            f = fac[i]
            if f is None:
                d = Polynomial([1.0]) if i == a else None
            else:
                K, n, Hp = f
                dHp = derivs[Hp]
                d = None if dHp is None else (polys[K] ** n) * inv_fact[n] * dHp
            derivs.append(d)
            if d is None:
                polys.append(Polynomial([h[i]]))
            else:
                p = d.integ()
                polys.append(p + h[i])
        h = np.array([p(t) for p in polys])
    return h


def forward_coordinates_of_word(
    basis: HallBasis, word: Word, *, algebra: TensorAlgebra | None = None
) -> np.ndarray:
    """Forward Hall coordinates of a word, through the tensor algebra."""
    if algebra is None:
        algebra = TensorAlgebra(basis.m, basis.k)
    return forward_from_group(algebra, basis, group_from_word(algebra, word))
