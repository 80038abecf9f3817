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

Implementation (:func:`synthesize_word`). Tensors are lists of flat levels as in
:mod:`.tensor` (level ``n`` of length ``m**n``, first letter most significant; level 0 is 1 and is
not stored). Three facts make the residual cheap to keep:

* the dilation ``delta_l`` (level ``n`` times ``l**n``) is an automorphism with
  ``delta_l group(W) = group(W scaled by l)``; the word for ``(B_i, c)`` is the amplitude-one
  template for ``(B_i, sign c)`` scaled by ``|c|^(1/d)``, so ``group(word)^-1 = delta_l Q_i^sign``
  with ``Q_i^sign`` precomputed once per ``(m, k)``;
* appending a word ``w`` changes the residual by a left product ``R <- group(w)^-1 R``; since
  ``Q_i`` and ``R`` vanish in levels ``1 .. d-1`` the product only needs the terms
  ``Q_p (x) R_q`` with ``q = 0`` or ``q >= d``, and for ``2 d > k`` it reduces to
  ``R_n += sum_i l_i^n Q_{i,n}`` (one matrix-vector product per level);
* when levels ``1 .. d-1`` of ``R`` vanish, level ``d`` of ``log R`` is level ``d`` of ``R``, so no
  logarithm is taken: ``c_d = E_d^+ R_d`` with ``E_d`` the expansion matrix of the degree-``d``
  Hall elements.

The target is built once: ``target = Q_k ... Q_1`` with ``Q_d = prod_{deg B_i = d, i descending}
e^{h_i B_i}``; for ``2 d > k`` the product of all these ``Q_d`` is ``1 + sum_i h_i E(B_i)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .hall import HallBasis
from .tensor import TensorAlgebra, hall_expansion_exact

__all__ = [
    "KernelReducer",
    "merge_word",
    "realise_element",
    "reducer_from_kernel",
    "synthesize_word",
    "word_inverse",
]

#: Coefficients with ``|c|`` at most this (relative to ``max(1, |h_target|_inf)``) are skipped.
COEFFICIENT_SKIP_TOL = 1e-15
#: Merged segments with ``|duration|`` at most this are dropped.
ZERO_DURATION_TOL = 1e-15
#: Singular values (of a kernel basis) and residual norms (of a candidate pivot, against an
#: orthonormal basis) at most this times the largest singular value count as zero.
KERNEL_RANK_TOL = 1e-10

Segment = tuple[int, float]
Reducer = Callable[[int, np.ndarray], np.ndarray]
Levels = list[np.ndarray]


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


# ---------------------------------------------------------------------------------- tensor kernels
def _letter_offsets(m: int, k: int) -> list[list[int]]:
    """``offsets[p][a] = a (1 + m + ... + m^{p-1})``: flat index of ``a^p`` in level ``p``."""
    out = []
    for p in range(k + 1):
        rep = sum(m**j for j in range(p))
        out.append([a * rep for a in range(m)])
    return out


def _left_mul_letter(R: Levels, m: int, offsets, a: int, s: float, lowest: int) -> None:
    """``R <- exp(s e_a) R`` in place, for levels ``lowest .. k``.

    ``(exp(s e_a) R)_n = sum_p s^p / p! e_a^{(x) p} (x) R_{n-p}``; the term ``p`` is the contiguous
    block of level ``n`` whose first ``p`` letters are ``a`` (length ``m^{n-p}``).
    """
    k = len(R) - 1
    for n in range(k, lowest - 1, -1):
        Rn = R[n]
        coeff = 1.0
        for p in range(1, n + 1):
            coeff *= s / p
            q = n - p
            if q == 0:
                Rn[offsets[n][a]] += coeff
            else:
                start = offsets[p][a] * m**q
                Rn[start : start + m**q] += coeff * R[q]


def _right_mul_letter(R: Levels, m: int, offsets, a: int, s: float, nonzero: list[bool]) -> None:
    """``R <- R exp(s e_a)`` in place; ``nonzero[q]`` is False where level ``q`` vanishes.

    ``(R exp(s e_a))_n = sum_p R_{n-p} (x) s^p / p! e_a^{(x) p}``; the term ``p`` is the column
    ``a^p`` of level ``n`` seen as an ``m^{n-p} x m^p`` matrix.
    """
    k = len(R) - 1
    for n in range(k, 0, -1):
        Rn = R[n]
        coeff = 1.0
        for p in range(1, n + 1):
            coeff *= s / p
            q = n - p
            if q == 0:
                Rn[offsets[n][a]] += coeff
            elif nonzero[q]:
                Rn.reshape(m**q, m**p)[:, offsets[p][a]] += coeff * R[q]
    for n in range(1, k + 1):
        nonzero[n] = True


def _right_mul_exp(R: Levels, powers: Sequence[np.ndarray], e: int, t: float, lowest: int) -> None:
    """``R <- R exp(t x)`` in place for ``x`` homogeneous of degree ``e``; ``powers[j] = x^j / j!``.

    ``(R exp(t x))_n = sum_j t^j R_{n - j e} (x) x^j / j!``; levels ``1 .. lowest-1`` of ``R`` are
    zero (terms with ``1 <= n - j e < lowest`` are skipped).
    """
    k = len(R) - 1
    for n in range(k, e - 1, -1):
        Rn = R[n]
        for j in range(1, n // e + 1):
            q = n - j * e
            if q == 0:
                Rn += t**j * powers[j]
            elif q >= lowest:
                Rn += (R[q][:, None] * (t**j * powers[j])[None, :]).ravel()


def _powers(x: np.ndarray, e: int, k: int) -> list[np.ndarray]:
    """``[1, x, x^2/2!, ...]`` for ``x`` homogeneous of degree ``e``, up to level ``k``."""
    out = [np.ones(1), x]
    for j in range(2, k // e + 1):
        out.append((out[-1][:, None] * x[None, :]).ravel() / j)
    return out


# ---------------------------------------------------------------------------------- the plan
@dataclass(frozen=True, eq=False)
class _Plan:
    """Everything :func:`synthesize_word` precomputes for one ``(m, k)``."""

    m: int
    k: int
    offsets: list[list[int]]
    #: ``expand[d]``: ``m^d x n_d`` expansion of the degree-``d`` Hall elements; ``project[d]``
    #: its pseudo-inverse.
    expand: list[np.ndarray]
    project: list[np.ndarray]
    #: ``powers[i]`` for ``2 deg B_i <= k``: ``E(B_i)^j / j!`` (see :func:`_powers`).
    powers: dict[int, list[np.ndarray]]
    #: ``templates[(i, s)]``: letters and signs of ``realise_element(basis, i, s)`` for ``s = +-1``.
    templates: dict[tuple[int, int], tuple[tuple[int, ...], tuple[float, ...]]]
    #: ``inverse[(i, s)]``: levels of ``group(template)^-1`` (levels below ``deg B_i`` are zero).
    inverse: dict[tuple[int, int], Levels]
    #: ``stacked[(d, s)][n]`` for ``2 d > k``: the columns ``inverse[(i, s)][n]``, ``deg B_i = d``.
    stacked: dict[tuple[int, int], dict[int, np.ndarray]]


_PLANS: dict[tuple[int, int], _Plan] = {}


def _build_plan(basis: HallBasis) -> _Plan:
    m, k = basis.m, basis.k
    offsets = _letter_offsets(m, k)
    exact = hall_expansion_exact(basis)
    expand = [np.zeros((1, 0))]
    project = [np.zeros((0, 1))]
    for d in range(1, k + 1):
        E = np.zeros((m**d, len(basis.indices_of_degree(d))))
        for col, i in enumerate(basis.indices_of_degree(d)):
            E[:, col] = exact[i]
        expand.append(E)
        project.append(np.linalg.pinv(E))
    powers = {
        el.index: _powers(exact[el.index].astype(float), el.degree, k)
        for el in basis
        if 2 * el.degree <= k
    }
    templates = {}
    inverse = {}
    for el in basis:
        if el.letter is not None:
            continue
        for s in (1, -1):
            word = realise_element(basis, el.index, float(s))
            templates[(el.index, s)] = (tuple(a for a, _ in word), tuple(t for _, t in word))
            Q = [np.zeros(m**n) for n in range(k + 1)]
            Q[0][0] = 1.0
            for a, t in word:  # Q <- exp(-t e_a) Q, so Q = group(word)^-1 at the end
                _left_mul_letter(Q, m, offsets, a, -t, 1)
            for n in range(1, el.degree):
                Q[n][:] = 0.0
            inverse[(el.index, s)] = Q
    stacked = {}
    for d in range(2, k + 1):
        if 2 * d <= k:
            continue
        idx = basis.indices_of_degree(d)
        for s in (1, -1):
            stacked[(d, s)] = {
                n: np.array([inverse[(i, s)][n] for i in idx]).reshape(len(idx), m**n).T
                for n in range(d + 1, k + 1)
            }
    return _Plan(m, k, offsets, expand, project, powers, templates, inverse, stacked)


def _plan(basis: HallBasis) -> _Plan:
    key = (basis.m, basis.k)
    plan = _PLANS.get(key)
    if plan is None:
        plan = _build_plan(basis)
        _PLANS[key] = plan
    return plan


def _target_levels(plan: _Plan, basis: HallBasis, h: np.ndarray) -> Levels:
    """Levels of ``target = e^{h_s B_s} ... e^{h_1 B_1}``, built left to right.

    For ``2 d > k`` the degree-``d`` factors multiply to ``1 + sum h_i E(B_i)`` and so does their
    product over all such ``d``; the factors with ``2 deg B_i <= k`` follow in descending order.
    """
    m, k = plan.m, plan.k
    T = [np.zeros(m**n) for n in range(k + 1)]
    T[0][0] = 1.0
    nonzero = [True] + [False] * k
    for d in range(k // 2 + 1, k + 1):
        idx = basis.indices_of_degree(d)
        T[d] = plan.expand[d] @ h[idx.start : idx.stop]
        nonzero[d] = True
    for d in range(k // 2, 0, -1):
        idx = basis.indices_of_degree(d)
        for i in reversed(idx):
            if h[i] == 0.0:
                continue
            if d == 1:
                _right_mul_letter(T, m, plan.offsets, i, float(h[i]), nonzero)
            else:
                lowest = next(q for q in range(1, k + 1) if nonzero[q] or q == k)
                _right_mul_exp(T, plan.powers[i], d, float(h[i]), lowest)
                for n in range(d, k + 1):
                    nonzero[n] = True
    return T


def _checked_reduce(reduce: Reducer, d: int, c: np.ndarray) -> np.ndarray:
    out = np.asarray(reduce(d, c.copy()), dtype=float)
    if out.shape != c.shape:
        raise ValueError(f"reduce({d}, c) must return shape {c.shape}, got {out.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"reduce({d}, c) returned non-finite coefficients")
    return out


def synthesize_word(
    basis: HallBasis,
    h_target: np.ndarray,
    *,
    algebra: TensorAlgebra | None = None,
    reduce: Reducer | None = None,
) -> list[Segment]:
    """A word whose backward Hall coordinates are ``h_target`` (exactly, up to round-off).

    Degree by degree (module docstring): with ``R = group(W)^-1 target`` equal to ``1`` in levels
    ``1 .. d-1``, the degree-``d`` Hall coefficients of ``log R`` are ``c_d = E_d^+ R_d``; for each
    ``B_i`` of degree ``d`` with ``c_i != 0`` the word of :func:`realise_element` is appended, which
    clears degree ``d`` because degree-``d`` terms are central modulo higher degrees.

    With ``reduce``, the construction works in the quotient group ``G / exp(K_hom)``. The caller
    guarantees that ``c_d - reduce(d, c_d)`` lies in ``K ∩ L_d`` for a graded ideal
    ``K_hom = ⊕_d (K ∩ L_d)`` of the free nilpotent Lie algebra (e.g. the kernel of a Lie algebra
    homomorphism such as the evaluation on vector fields, when some brackets vanish identically).
    Then ``exp(K_hom)`` is a normal subgroup, the quotient is again graded nilpotent, and
    ``reduce(d, c_d)`` represents the same degree-``d`` class, so realising the reduced
    coefficients clears degree ``d`` modulo ``K``: writing ``kappa_d = c_d - reduce(d, c_d)``, the
    residual is replaced by ``R exp(-kappa_d)`` (same class, levels ``1 .. d`` vanish again). At the
    end ``group(W)^-1 target`` lies in ``exp(K_hom)`` instead of being ``1``: the word reaches the
    target for every system whose Lie algebra homomorphism kills ``K``. Elements whose reduced
    coefficient is (near) zero are skipped, which is the point: no segments are spent on brackets in
    ``K`` (e.g. commutators of vector fields that commute).

    Parameters
    ----------
    basis : HallBasis
        P. Hall basis (step ``k`` of the free nilpotent group).
    h_target : ndarray, shape (s,)
        Backward coordinates, ``target = e^{h_s B_s} ... e^{h_1 B_1}``.
    algebra : TensorAlgebra, optional
        Accepted for compatibility and checked against ``basis``; the tensors used here are
        precomputed once per ``(m, k)`` and cached at module level.
    reduce : callable ``(d, c_d) -> c_d'``, optional
        Representative of the degree-``d`` coefficient vector (Hall elements of degree ``d`` in
        basis order) modulo ``K ∩ L_d``; see above and :func:`reducer_from_kernel`. ``c_d`` is a
        copy.

    Returns
    -------
    list of (letter, duration)
        Segments in time order (0-based letters, signed durations), merged; empty for ``h = 0``.

    Raises
    ------
    ValueError
        For a wrong shape or non-finite ``h_target``, an ``algebra`` that does not fit ``basis``, or
        a ``reduce`` result of the wrong shape or non-finite.
    """
    h_target = np.asarray(h_target, dtype=float)
    if h_target.shape != (len(basis),):
        raise ValueError(f"h_target must have shape ({len(basis)},), got {h_target.shape}")
    if not np.all(np.isfinite(h_target)):
        raise ValueError("h_target must be finite")
    if algebra is not None and (algebra.m != basis.m or algebra.k < basis.k):
        raise ValueError(
            f"algebra (m={algebra.m}, k={algebra.k}) does not fit basis (m={basis.m}, k={basis.k})"
        )
    plan = _plan(basis)
    m, k = plan.m, plan.k
    R = _target_levels(plan, basis, h_target)
    threshold = COEFFICIENT_SKIP_TOL * max(1.0, float(np.max(np.abs(h_target), initial=0.0)))
    word: list[Segment] = []
    for d in range(1, k + 1):
        idx = basis.indices_of_degree(d)
        c = plan.project[d] @ R[d]
        if reduce is not None:
            reduced = _checked_reduce(reduce, d, c)
            kappa = c - reduced
            c = reduced
            if 2 * d <= k and np.any(kappa != 0.0):  # R <- R exp(-kappa_d): same class mod K
                x = plan.expand[d] @ kappa
                _right_mul_exp(R, _powers(x, d, k), d, -1.0, d)
        active = [j for j in range(len(idx)) if abs(c[j]) > threshold]
        if d == 1:
            for a in active:
                word.append((a, float(c[a])))
                if k > 1:
                    _left_mul_letter(R, m, plan.offsets, a, -float(c[a]), 1)
            continue
        amps = np.abs(c) ** (1.0 / d)
        for j in active:
            s = 1 if c[j] > 0 else -1
            letters, signs = plan.templates[(idx.start + j, s)]
            amp = float(amps[j])
            word.extend(zip(letters, [sg * amp for sg in signs], strict=True))
        if d == k or not active:
            continue
        if 2 * d > k:  # R_n += sum_i l_i^n Q_{i,n}: no cross terms below level 2 d
            pos = np.where(c > 0, amps, 0.0)
            neg = np.where(c < 0, amps, 0.0)
            pos[np.abs(c) <= threshold] = 0.0
            neg[np.abs(c) <= threshold] = 0.0
            for n in range(d + 1, k + 1):
                R[n] += plan.stacked[(d, 1)][n] @ pos**n + plan.stacked[(d, -1)][n] @ neg**n
            continue
        for j in active:  # R <- delta_l(Q_i) R, terms Q_p (x) R_q with q = 0 or q >= d
            s = 1 if c[j] > 0 else -1
            Q = plan.inverse[(idx.start + j, s)]
            amp = float(amps[j])
            for n in range(k, d - 1, -1):
                Rn = R[n]
                Rn += amp**n * Q[n]
                for p in range(d, n - d + 1):
                    Rn += ((amp**p * Q[p])[:, None] * R[n - p][None, :]).ravel()
    return merge_word(word)


# ---------------------------------------------------------------------------------- quotients
class KernelReducer:
    """Reducer ``c_d -> c_d'`` onto pivot Hall elements complementary to ``K ∩ L_d``.

    Built by :func:`reducer_from_kernel`. For each degree ``d`` with a kernel, ``c_d'`` is supported
    on :attr:`pivots` ``[d]`` and ``c_d - c_d'`` lies in ``span(K_d)``; degrees without a kernel are
    returned unchanged (a copy).

    Attributes
    ----------
    pivots : dict[int, tuple[int, ...]]
        Per degree with a kernel: the kept Hall elements as global basis indices.
    kernel_rank : dict[int, int]
        Per degree with a kernel: ``dim(K ∩ L_d)``.
    """

    def __init__(
        self,
        sizes: Mapping[int, int],
        local_pivots: Mapping[int, np.ndarray],
        solvers: Mapping[int, np.ndarray],
        offsets: Mapping[int, int],
        kernel_rank: Mapping[int, int],
    ) -> None:
        self._sizes = dict(sizes)
        self._local_pivots = dict(local_pivots)
        self._solvers = dict(solvers)
        self.pivots = {
            d: tuple(int(offsets[d] + j) for j in piv) for d, piv in self._local_pivots.items()
        }
        self.kernel_rank = dict(kernel_rank)

    def __call__(self, d: int, c: np.ndarray) -> np.ndarray:
        """The representative ``c'`` of ``c`` (degree ``d``) supported on the pivots.

        Raises
        ------
        ValueError
            If ``d`` is outside the basis degrees or ``c`` has the wrong shape.
        """
        if d not in self._sizes:
            raise ValueError(f"degree {d} outside 1..{max(self._sizes)}")
        c = np.asarray(c, dtype=float)
        if c.shape != (self._sizes[d],):
            raise ValueError(f"degree-{d} coefficients must have shape ({self._sizes[d]},)")
        solver = self._solvers.get(d)
        if solver is None:
            return c.copy()
        out = np.zeros_like(c)
        out[self._local_pivots[d]] = solver @ c
        return out

    def __repr__(self) -> str:
        return f"KernelReducer(kernel_rank={self.kernel_rank}, pivots={self.pivots})"


def reducer_from_kernel(basis: HallBasis, kernel_bases: Mapping[int, np.ndarray]) -> KernelReducer:
    """A ``reduce`` for :func:`synthesize_word` from bases of ``K ∩ L_d``, degree by degree.

    Pivots: scanning the degree-``d`` Hall elements in basis order, element ``j`` is kept when its
    unit vector ``e_j`` is independent of ``span(K_d)`` plus the unit vectors kept so far (residual
    after orthogonal projection above :data:`KERNEL_RANK_TOL`). The kept set ``P`` is complementary
    to ``K_d``: ``R^{n_d} = span(e_P) ⊕ span(K_d)``. The reducer maps ``c`` to the unique ``c'``
    supported on ``P`` with ``c - c' in span(K_d)``, i.e. the ``P`` part of the least-squares
    solution of ``[I_P | U] (c'_P, y) = c`` (``U`` an orthonormal basis of ``span(K_d)``; the
    matrix is square and invertible).

    Parameters
    ----------
    basis : HallBasis
        P. Hall basis the coefficients refer to.
    kernel_bases : mapping int -> ndarray, shape (n_d, r_d)
        Per degree ``d``: columns spanning ``K ∩ L_d`` in coordinates of the degree-``d`` Hall
        elements (basis order); a 1-D array is one column; missing degrees mean ``K ∩ L_d = 0``.
        The caller guarantees that ``⊕_d (K ∩ L_d)`` is an ideal (not checked).

    Returns
    -------
    KernelReducer
        Callable ``(d, c_d) -> c_d'`` with attributes ``pivots`` and ``kernel_rank``.

    Raises
    ------
    ValueError
        For a degree outside ``1 .. k``, a matrix with the wrong number of rows, or non-finite
        entries.
    """
    sizes = {d: len(basis.indices_of_degree(d)) for d in range(1, basis.k + 1)}
    offsets = {d: basis.indices_of_degree(d).start for d in sizes}
    local_pivots: dict[int, np.ndarray] = {}
    solvers: dict[int, np.ndarray] = {}
    ranks: dict[int, int] = {}
    for d, K in kernel_bases.items():
        if d not in sizes:
            raise ValueError(f"kernel degree {d} outside 1..{basis.k}")
        K = np.asarray(K, dtype=float)
        if K.ndim == 1:
            K = K[:, None]
        n = sizes[d]
        if K.ndim != 2 or K.shape[0] != n:
            raise ValueError(f"degree-{d} kernel basis must have shape ({n}, r), got {K.shape}")
        if not np.all(np.isfinite(K)):
            raise ValueError(f"degree-{d} kernel basis must be finite")
        if K.shape[1] == 0:
            continue
        U, sv, _ = np.linalg.svd(K, full_matrices=False)
        rank = int(np.sum(sv > KERNEL_RANK_TOL * sv[0])) if sv.size and sv[0] > 0 else 0
        if rank == 0:
            continue
        ortho = U[:, :rank]
        kept: list[int] = []
        for j in range(n):
            if ortho.shape[1] == n:
                break
            v = -ortho @ ortho[j]
            v[j] += 1.0
            norm = float(np.linalg.norm(v))
            if norm > KERNEL_RANK_TOL:
                kept.append(j)
                ortho = np.column_stack([ortho, v / norm])
        A = np.column_stack([np.eye(n)[:, kept], U[:, :rank]])
        local_pivots[d] = np.array(kept, dtype=int)
        solvers[d] = np.linalg.pinv(A)[: len(kept)]
        ranks[d] = rank
    return KernelReducer(sizes, local_pivots, solvers, offsets, ranks)
