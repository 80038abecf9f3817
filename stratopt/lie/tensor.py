"""Truncated tensor algebra ``T_k(R^m)`` with dense numpy levels.

An element is ``a = sum_{d=0}^{k} a_d`` with ``a_d`` in ``(R^m)^{(x) d}``, stored as a flat array of
length ``m**d``; the word ``i_1 i_2 ... i_d`` (0-based letters) sits at the flat index
``i_1 m^{d-1} + ... + i_d`` (first letter most significant). Level 0 is a scalar (array of
shape (1,)).

The product is the concatenation product truncated above degree ``k``:
``(ab)_n = sum_{p+q=n} a_p (x) b_q``. The letter ``X_i`` is represented by ``e_i``, the bracket by
the commutator ``[a, b] = ab - ba`` and the Hall element ``[A, B]`` by ``E(A)E(B) - E(B)E(A)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hall import HallBasis

__all__ = ["TensorAlgebra", "TruncatedTensor", "hall_expansion_exact"]

#: Relative residual above which :meth:`TensorAlgebra.project_lie` decides ``a`` is not Lie.
LIE_RESIDUAL_TOL = 1e-8
#: Tolerance on ``|level0 - 1|`` required by :meth:`TensorAlgebra.log`.
GROUP_LEVEL0_TOL = 1e-12


@dataclass(frozen=True, eq=False)
class TruncatedTensor:
    """Element of ``T_k(R^m)``: ``levels[d]`` is the flat degree-``d`` part (length ``m**d``).

    Treat as immutable: the algebra never modifies the arrays of its arguments.
    """

    levels: tuple[np.ndarray, ...]

    @property
    def k(self) -> int:
        """Order of truncation."""
        return len(self.levels) - 1

    @property
    def scalar(self) -> float:
        """The level-0 coefficient."""
        return float(self.levels[0][0])

    def flat(self) -> np.ndarray:
        """All levels concatenated into one vector."""
        return np.concatenate(self.levels)

    def __repr__(self) -> str:
        return f"TruncatedTensor(k={self.k}, levels={[lvl.tolist() for lvl in self.levels]})"


def _hall_levels_exact(basis: HallBasis) -> list[np.ndarray]:
    m = basis.m
    out: list[np.ndarray] = []
    for el in basis.elements:
        if el.letter is not None:
            v = np.zeros(m, dtype=np.int64)
            v[el.letter] = 1
        else:
            p, q = out[el.left], out[el.right]  # type: ignore[index]
            v = np.outer(p, q).ravel() - np.outer(q, p).ravel()
        out.append(v)
    return out


def hall_expansion_exact(basis: HallBasis) -> list[np.ndarray]:
    """Exact integer expansion of every Hall element in the tensor algebra.

    Returns
    -------
    list of numpy.ndarray
        Entry ``i`` is the homogeneous level ``deg(B_i)`` of ``E(B_i)`` as an ``int64`` array of
        length ``m**deg(B_i)``: ``E(X_a) = e_a``, ``E([A, B]) = E(A) E(B) - E(B) E(A)``.
    """
    return _hall_levels_exact(basis)


class TensorAlgebra:
    """Truncated tensor algebra ``T_k(R^m)``.

    Parameters
    ----------
    m : int
        Number of letters, ``m >= 1``.
    k : int
        Order of truncation, ``k >= 1``.
    """

    def __init__(self, m: int, k: int) -> None:
        if m < 1 or k < 1:
            raise ValueError(f"TensorAlgebra needs m >= 1 and k >= 1, got m={m}, k={k}")
        self.m = m
        self.k = k
        self.sizes = tuple(m**d for d in range(k + 1))
        self._projection_cache: dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray]]] = {}
        self._expansion_cache: dict[tuple[int, int], list[TruncatedTensor]] = {}

    # ------------------------------------------------------------------ construction
    def _check(self, a: TruncatedTensor) -> None:
        if len(a.levels) != self.k + 1:
            raise ValueError(f"tensor has {len(a.levels) - 1} levels, algebra has k={self.k}")

    def from_levels(self, levels) -> TruncatedTensor:
        """Wrap a sequence of ``k + 1`` flat arrays (copied, as float)."""
        levels = [np.array(lvl, dtype=float).ravel() for lvl in levels]
        if len(levels) != self.k + 1:
            raise ValueError(f"expected {self.k + 1} levels, got {len(levels)}")
        for d, lvl in enumerate(levels):
            if lvl.size != self.sizes[d]:
                raise ValueError(f"level {d} must have length {self.sizes[d]}, got {lvl.size}")
        return TruncatedTensor(tuple(levels))

    def zero(self) -> TruncatedTensor:
        """The zero element."""
        return TruncatedTensor(tuple(np.zeros(n) for n in self.sizes))

    def one(self) -> TruncatedTensor:
        """The unit ``1`` (level 0 equal to one)."""
        levels = [np.zeros(n) for n in self.sizes]
        levels[0][0] = 1.0
        return TruncatedTensor(tuple(levels))

    def letter(self, i: int) -> TruncatedTensor:
        """The letter ``e_i`` (0-based) in level 1."""
        if not 0 <= i < self.m:
            raise ValueError(f"letter index {i} out of range 0..{self.m - 1}")
        levels = [np.zeros(n) for n in self.sizes]
        levels[1][i] = 1.0
        return TruncatedTensor(tuple(levels))

    # ------------------------------------------------------------------ linear structure
    def add(self, a: TruncatedTensor, b: TruncatedTensor) -> TruncatedTensor:
        """``a + b``."""
        return TruncatedTensor(tuple(x + y for x, y in zip(a.levels, b.levels, strict=True)))

    def sub(self, a: TruncatedTensor, b: TruncatedTensor) -> TruncatedTensor:
        """``a - b``."""
        return TruncatedTensor(tuple(x - y for x, y in zip(a.levels, b.levels, strict=True)))

    def scale(self, a: TruncatedTensor, c: float) -> TruncatedTensor:
        """``c a``."""
        return TruncatedTensor(tuple(c * x for x in a.levels))

    # ------------------------------------------------------------------ products
    def mul(self, a: TruncatedTensor, b: TruncatedTensor) -> TruncatedTensor:
        """Concatenation product ``(ab)_n = sum_{p+q=n} a_p (x) b_q``, truncated above ``k``."""
        self._check(a)
        self._check(b)
        out = []
        for n in range(self.k + 1):
            acc = np.zeros(self.sizes[n])
            for p in range(n + 1):
                ap = a.levels[p]
                bq = b.levels[n - p]
                if p == 0:
                    acc += ap[0] * bq
                elif p == n:
                    acc += ap * bq[0]
                else:
                    acc += np.outer(ap, bq).ravel()
            out.append(acc)
        return TruncatedTensor(tuple(out))

    def bracket(self, a: TruncatedTensor, b: TruncatedTensor) -> TruncatedTensor:
        """Commutator ``[a, b] = ab - ba``."""
        return self.sub(self.mul(a, b), self.mul(b, a))

    def _nilpotent_series(self, x: TruncatedTensor, coefficients: list[float]) -> TruncatedTensor:
        """``sum_n coefficients[n] x^n`` for ``x`` with zero level 0 (``x^{k+1} = 0``)."""
        result = self.scale(self.one(), coefficients[0])
        power = self.one()
        for n in range(1, self.k + 1):
            power = self.mul(power, x)
            if coefficients[n] != 0:
                result = self.add(result, self.scale(power, coefficients[n]))
        return result

    def _without_scalar(self, a: TruncatedTensor) -> TruncatedTensor:
        levels = list(a.levels)
        levels[0] = np.zeros(1)
        return TruncatedTensor(tuple(levels))

    def exp(self, a: TruncatedTensor) -> TruncatedTensor:
        """Truncated exponential ``exp(a) = e^{a_0} sum_{n<=k} x^n / n!`` with ``x = a - a_0``."""
        self._check(a)
        x = self._without_scalar(a)
        coeffs = [1.0]
        for n in range(1, self.k + 1):
            coeffs.append(coeffs[-1] / n)
        return self.scale(self._nilpotent_series(x, coeffs), float(np.exp(a.levels[0][0])))

    def log(self, a: TruncatedTensor) -> TruncatedTensor:
        """Truncated logarithm ``log(1 + x) = sum_{n<=k} (-1)^{n+1} x^n / n``.

        Raises
        ------
        ValueError
            If ``level0 != 1`` (beyond :data:`GROUP_LEVEL0_TOL`).
        """
        self._check(a)
        if abs(a.levels[0][0] - 1.0) > GROUP_LEVEL0_TOL:
            raise ValueError(f"log needs level 0 equal to 1, got {a.levels[0][0]!r}")
        x = self._without_scalar(a)
        coeffs = [0.0] + [(-1.0) ** (n + 1) / n for n in range(1, self.k + 1)]
        return self._nilpotent_series(x, coeffs)

    def inverse(self, a: TruncatedTensor) -> TruncatedTensor:
        """Multiplicative inverse ``a^{-1} = a_0^{-1} sum_n (-y)^n`` with ``y = a / a_0 - 1``.

        Raises
        ------
        ValueError
            If ``a_0 == 0`` (not invertible).
        """
        self._check(a)
        a0 = float(a.levels[0][0])
        if a0 == 0.0:
            raise ValueError("tensor with zero scalar part is not invertible")
        y = self._without_scalar(self.scale(a, 1.0 / a0))
        coeffs = [(-1.0) ** n for n in range(self.k + 1)]
        return self.scale(self._nilpotent_series(y, coeffs), 1.0 / a0)

    def exp_letter(self, letter: int, t: float) -> TruncatedTensor:
        """``exp(t e_a)``: level ``n`` is ``t^n / n!`` on the word ``a a ... a``."""
        if not 0 <= letter < self.m:
            raise ValueError(f"letter index {letter} out of range 0..{self.m - 1}")
        levels = [np.zeros(n) for n in self.sizes]
        coeff = 1.0
        for n in range(self.k + 1):
            # flat index of a^n is a (m^{n-1} + ... + 1)
            idx = letter * sum(self.m**j for j in range(n))
            levels[n][idx] = coeff
            coeff *= t / (n + 1)
        return TruncatedTensor(tuple(levels))

    # ------------------------------------------------------------------ Lie elements
    def _check_basis(self, basis: HallBasis) -> None:
        if basis.m != self.m or basis.k > self.k:
            raise ValueError(
                f"Hall basis (m={basis.m}, k={basis.k}) does not fit the tensor algebra "
                f"(m={self.m}, k={self.k})"
            )

    def hall_expansion(self, basis: HallBasis) -> list[TruncatedTensor]:
        """``E(B_i)`` for every Hall element: ``E(X_a) = e_a``, ``E([A,B]) = [E(A), E(B)]``."""
        self._check_basis(basis)
        key = (basis.m, basis.k)
        cached = self._expansion_cache.get(key)
        if cached is None:
            cached = []
            for el, lvl in zip(basis.elements, _hall_levels_exact(basis), strict=True):
                levels = [np.zeros(n) for n in self.sizes]
                levels[el.degree] = lvl.astype(float)
                cached.append(TruncatedTensor(tuple(levels)))
            self._expansion_cache[key] = cached
        return list(cached)

    def _projections(self, basis: HallBasis) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per degree ``d``: ``(E_d, E_d^+)`` with ``E_d`` the ``m^d x n_d`` expansion matrix."""
        self._check_basis(basis)
        key = (basis.m, basis.k)
        cached = self._projection_cache.get(key)
        if cached is None:
            exact = _hall_levels_exact(basis)
            cached = [(np.zeros((1, 0)), np.zeros((0, 1)))]
            for d in range(1, basis.k + 1):
                idx = basis.indices_of_degree(d)
                E = np.stack([exact[i] for i in idx], axis=1).astype(float)
                cached.append((E, np.linalg.pinv(E)))
            self._projection_cache[key] = cached
        return cached

    def lie_from_coefficients(self, basis: HallBasis, c: np.ndarray) -> TruncatedTensor:
        """``sum_i c_i E(B_i)`` as a tensor."""
        c = np.asarray(c, dtype=float)
        if c.shape != (len(basis),):
            raise ValueError(f"coefficients must have shape ({len(basis)},), got {c.shape}")
        proj = self._projections(basis)
        levels = [np.zeros(n) for n in self.sizes]
        for d in range(1, basis.k + 1):
            idx = basis.indices_of_degree(d)
            levels[d] = proj[d][0] @ c[idx.start : idx.stop]
        return TruncatedTensor(tuple(levels))

    def project_lie_degree(self, basis: HallBasis, a: TruncatedTensor, d: int) -> np.ndarray:
        """Coefficients of the degree-``d`` Hall elements in level ``d`` of the Lie element ``a``.

        Raises
        ------
        ValueError
            If the least-squares residual exceeds :data:`LIE_RESIDUAL_TOL` (relative), i.e. level
            ``d`` of ``a`` is not a Lie polynomial.
        """
        self._check(a)
        if not 1 <= d <= basis.k:
            raise ValueError(f"degree {d} outside 1..{basis.k}")
        E, Ep = self._projections(basis)[d]
        x = a.levels[d]
        c = Ep @ x
        scale = max(1.0, float(np.max(np.abs(x))) if x.size else 0.0)
        residual = float(np.max(np.abs(E @ c - x))) if x.size else 0.0
        if residual > LIE_RESIDUAL_TOL * scale:
            raise ValueError(
                f"tensor is not a Lie element: degree-{d} residual {residual:.3e} "
                f"exceeds {LIE_RESIDUAL_TOL:.1e} * {scale:.3e}"
            )
        return c

    def project_lie(self, basis: HallBasis, a: TruncatedTensor) -> np.ndarray:
        """Coefficients ``c`` with ``a = sum_i c_i E(B_i)`` for a Lie element ``a``.

        Degree by degree least squares with precomputed pseudo-inverses.

        Raises
        ------
        ValueError
            If level 0 is not zero or a residual exceeds :data:`LIE_RESIDUAL_TOL` (relative), i.e.
            ``a`` is not a Lie element; levels above ``basis.k`` are ignored.
        """
        self._check(a)
        if abs(a.levels[0][0]) > LIE_RESIDUAL_TOL:
            raise ValueError(f"Lie element must have zero level 0, got {a.levels[0][0]!r}")
        out = np.zeros(len(basis))
        for d in range(1, basis.k + 1):
            idx = basis.indices_of_degree(d)
            out[idx.start : idx.stop] = self.project_lie_degree(basis, a, d)
        return out
