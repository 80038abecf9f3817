"""Words (piecewise-constant inputs) realising a given point of the free nilpotent group ``G_k^m``.

Construction (``MATH.md`` section 4), degree by degree: keep a word ``W`` (segments in time order);
for ``d = 1 .. k`` the residual ``R = group(W)^-1 * target`` has first-kind Hall coordinates
vanishing below degree ``d``; for each degree-``d`` element ``B_i`` with coefficient ``c != 0``
append a word realising ``exp(c B_i + higher)``:

* a generator ``X_a``: the single segment ``(a, c)``;
* ``[B', B'']`` of degree ``d``: the group commutator ``g h g^-1 h^-1`` of words ``g`` for ``exp(a'
  B' + ...)`` and ``h`` for ``exp(a'' B'' + ...)`` with ``a' = |c|^(deg'/d)`` and ``a'' =
  |c|^(deg''/d)`` (BCH, X first: ``log(e^X e^Y e^-X e^-Y) = [X, Y] + ...``); for ``c < 0`` the roles
  of ``g`` and ``h`` are swapped.

Degree-``d`` terms are central modulo higher degrees, so each degree is cleared in turn and nothing
is left after degree ``k``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .coordinates import first_kind_from_group, group_from_backward, group_from_word
from .hall import HallBasis
from .tensor import TensorAlgebra

__all__ = ["merge_word", "realise_element", "synthesize_word", "word_inverse"]

#: Coefficients with ``|c|`` at most this (relative to ``max(1, |h_target|_inf)``) are skipped.
COEFFICIENT_SKIP_TOL = 1e-15
#: Merged segments with ``|duration|`` at most this are dropped.
ZERO_DURATION_TOL = 1e-15

Segment = tuple[int, float]


def word_inverse(word: Sequence[Segment]) -> list[Segment]:
    """The word of the inverse group element: reversed order, negated durations."""
    return [(int(a), -float(t)) for a, t in reversed(word)]


def merge_word(word: Sequence[Segment]) -> list[Segment]:
    """Merge adjacent segments of the same letter and drop (near) zero-length ones.

    ``exp(s X) exp(t X) = exp((s + t) X)``, so merging does not change the group element; segments
    with ``|t| <=`` :data:`ZERO_DURATION_TOL` are dropped, after which new neighbours are merged
    again.
    """
    out: list[list] = []
    for a, t in word:
        a, t = int(a), float(t)
        if out and out[-1][0] == a:
            out[-1][1] += t
        else:
            out.append([a, t])
        if abs(out[-1][1]) <= ZERO_DURATION_TOL:
            out.pop()
    return [(a, t) for a, t in out]


def realise_element(basis: HallBasis, i: int, c: float) -> list[Segment]:
    """A word whose group element is ``exp(c B_i + terms of degree > deg B_i)``.

    Every segment has length about ``|c|^(1 / deg B_i)``.
    """
    el = basis[i]
    if c == 0.0:
        return []
    if el.letter is not None:
        return [(el.letter, float(c))]
    d = el.degree
    amp = abs(c) ** (1.0 / d)
    left, right = basis[el.left], basis[el.right]  # type: ignore[index]
    g = realise_element(basis, left.index, amp**left.degree)
    h = realise_element(basis, right.index, amp**right.degree)
    if c < 0:
        g, h = h, g
    return [*g, *h, *word_inverse(g), *word_inverse(h)]


def synthesize_word(
    basis: HallBasis, h_target: np.ndarray, *, algebra: TensorAlgebra | None = None
) -> list[Segment]:
    """A word whose backward Hall coordinates are ``h_target`` (exactly, up to round-off).

    Parameters
    ----------
    basis : HallBasis
        P. Hall basis (step ``k`` of the free nilpotent group).
    h_target : ndarray, shape (s,)
        Backward coordinates, ``target = e^{h_s B_s} ... e^{h_1 B_1}``.
    algebra : TensorAlgebra, optional
        Tensor algebra ``T_k(R^m)`` to reuse (its caches); built when omitted.

    Returns
    -------
    list of (letter, duration)
        Segments in time order (0-based letters, signed durations), merged; empty for ``h = 0``.
    """
    h_target = np.asarray(h_target, dtype=float)
    if h_target.shape != (len(basis),):
        raise ValueError(f"h_target must have shape ({len(basis)},), got {h_target.shape}")
    if not np.all(np.isfinite(h_target)):
        raise ValueError("h_target must be finite")
    if algebra is None:
        algebra = TensorAlgebra(basis.m, basis.k)
    elif algebra.m != basis.m or algebra.k < basis.k:
        raise ValueError(
            f"algebra (m={algebra.m}, k={algebra.k}) does not fit basis (m={basis.m}, k={basis.k})"
        )
    target = group_from_backward(algebra, basis, h_target)
    threshold = COEFFICIENT_SKIP_TOL * max(1.0, float(np.max(np.abs(h_target), initial=0.0)))
    word: list[Segment] = []
    for d in range(1, basis.k + 1):
        residual = algebra.mul(algebra.inverse(group_from_word(algebra, word)), target)
        c = first_kind_from_group(algebra, basis, residual)
        for i in basis.indices_of_degree(d):
            if abs(c[i]) > threshold:
                word.extend(realise_element(basis, i, float(c[i])))
        word = merge_word(word)
    return word
