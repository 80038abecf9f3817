"""P. Hall basis of the free Lie algebra on ``m`` generators, truncated at degree ``k``.

Conventions (``/work/shared/MATH.md`` section 2):

* ``B_1 .. B_m`` are the generators ``X_1 .. X_m`` (0-based indices ``0 .. m-1`` in code);
* ``deg(B_i) < deg(B_j)`` implies ``i < j``;
* ``[B_i, B_j]`` is a basis element iff ``i < j`` and ``B_j`` is a generator or
  ``B_j = [B_l, B_r]`` with ``l <= i``.

Inside one degree ``d`` the order is that of libalgebra / iisignature's ``'H'`` basis: loop over the
degree ``e = 1 .. d // 2`` of the left factor, then the left index ``a`` (of degree ``e``), then the
right index ``b > a`` (of degree ``d - e``), keeping ``(a, b)`` when ``B_b`` is a letter or
``left(B_b) <= a``.

The bracket is the operator commutator ``[P, Q] = PQ - QP``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["HallBasis", "HallElement", "mobius", "witt_dimension"]

#: Coefficients of a combination whose absolute value is at most this are dropped.
COMBINATION_ZERO_TOL = 0.0

_NAME_TOKEN = re.compile(r"\s+")


def mobius(n: int) -> int:
    """Moebius function ``mu(n)`` for ``n >= 1``.

    ``mu(n) = 0`` if ``n`` has a squared prime factor, else ``(-1)^r`` with ``r`` the number of
    distinct prime factors.
    """
    if n < 1:
        raise ValueError(f"mobius needs n >= 1, got {n}")
    result = 1
    p = 2
    rest = n
    while p * p <= rest:
        if rest % p == 0:
            rest //= p
            if rest % p == 0:
                return 0
            result = -result
        p += 1
    if rest > 1:
        result = -result
    return result


def witt_dimension(m: int, n: int) -> int:
    r"""Dimension of the degree-``n`` part of the free Lie algebra on ``m`` generators.

    Witt's formula: ``(1/n) \sum_{d | n} mu(d) m^(n/d)``.

    Parameters
    ----------
    m : int
        Number of generators, ``m >= 1``.
    n : int
        Degree, ``n >= 1``.
    """
    if m < 1 or n < 1:
        raise ValueError(f"witt_dimension needs m >= 1 and n >= 1, got m={m}, n={n}")
    total = sum(mobius(d) * m ** (n // d) for d in range(1, n + 1) if n % d == 0)
    return total // n


@dataclass(frozen=True)
class HallElement:
    """One element ``B_{index+1}`` of a P. Hall basis.

    Attributes
    ----------
    index : int
        0-based position in the basis.
    degree : int
        ``deg(X_i) = 1``, ``deg([A, B]) = deg(A) + deg(B)``.
    left, right : int or None
        Indices of the factors of ``B = [B_left, B_right]`` (``None`` for generators).
    letter : int or None
        0-based generator number for generators, else ``None``.
    name : str
        Bracket string with 1-based letters and no spaces, e.g. ``"[1,[1,2]]"``.
    """

    index: int
    degree: int
    left: int | None
    right: int | None
    letter: int | None
    name: str

    @property
    def is_letter(self) -> bool:
        """True for the generators ``X_1 .. X_m``."""
        return self.letter is not None


class HallBasis:
    """P. Hall basis of the free Lie algebra on ``m`` generators up to degree ``k``.

    Parameters
    ----------
    m : int
        Number of generators, ``m >= 1``.
    k : int
        Order of truncation (maximal degree), ``k >= 1``.

    Notes
    -----
    Structure constants ``[B_i, B_j] = sum_l c_ijl B_l`` (integers) are computed by the classical
    Hall
    rewriting, memoised, and truncated: terms of degree ``> k`` are dropped (the free nilpotent Lie
    algebra of step ``k``).
    """

    def __init__(self, m: int, k: int) -> None:
        if not isinstance(m, int) or not isinstance(k, int):
            raise ValueError(f"HallBasis needs integer m and k, got m={m!r}, k={k!r}")
        if m < 1:
            raise ValueError(f"HallBasis needs m >= 1 generators, got m={m}")
        if k < 1:
            raise ValueError(f"HallBasis needs order k >= 1, got k={k}")
        self.m = m
        self.k = k
        elements: list[HallElement] = [
            HallElement(index=i, degree=1, left=None, right=None, letter=i, name=str(i + 1))
            for i in range(m)
        ]
        ranges: dict[int, range] = {1: range(m)}
        pair_index: dict[tuple[int, int], int] = {}
        for d in range(2, k + 1):
            start = len(elements)
            for e in range(1, d // 2 + 1):
                for a in ranges[e]:
                    for b in ranges[d - e]:
                        if b <= a:
                            continue
                        eb = elements[b]
                        if eb.letter is None and eb.left is not None and eb.left > a:
                            continue
                        idx = len(elements)
                        name = f"[{elements[a].name},{eb.name}]"
                        elements.append(
                            HallElement(
                                index=idx, degree=d, left=a, right=b, letter=None, name=name
                            )
                        )
                        pair_index[(a, b)] = idx
            ranges[d] = range(start, len(elements))
        self.elements: tuple[HallElement, ...] = tuple(elements)
        self._ranges = ranges
        self._pair_index = pair_index
        self._name_index = {el.name: el.index for el in elements}
        self._bracket_cache: dict[tuple[int, int], dict[int, int]] = {}
        self.degrees: tuple[int, ...] = tuple(el.degree for el in elements)

    # ------------------------------------------------------------------ container protocol
    def __len__(self) -> int:
        return len(self.elements)

    def __getitem__(self, i: int) -> HallElement:
        return self.elements[i]

    def __iter__(self):
        return iter(self.elements)

    def __repr__(self) -> str:
        return f"HallBasis(m={self.m}, k={self.k}, size={len(self)})"

    # ------------------------------------------------------------------ look-ups
    def indices_of_degree(self, d: int) -> range:
        """Indices of the basis elements of degree ``d`` (empty range outside ``1 .. k``)."""
        return self._ranges.get(d, range(0))

    def index_of(self, left: int, right: int) -> int | None:
        """Index of the Hall element ``[B_left, B_right]``, or ``None`` if not in the basis."""
        return self._pair_index.get((left, right))

    def index_of_name(self, name: str) -> int:
        """Inverse of :attr:`HallElement.name` (whitespace is ignored).

        Raises
        ------
        ValueError
            If ``name`` is not the name of an element of this basis.
        """
        key = _NAME_TOKEN.sub("", name)
        try:
            return self._name_index[key]
        except KeyError:
            raise ValueError(
                f"{name!r} is not an element of the Hall basis m={self.m}, k={self.k}"
            ) from None

    def names(self) -> list[str]:
        """Names of all basis elements in basis order."""
        return [el.name for el in self.elements]

    # ------------------------------------------------------------------ structure constants
    def _check_index(self, i: int) -> None:
        if not 0 <= i < len(self.elements):
            raise ValueError(f"basis index {i} out of range 0..{len(self.elements) - 1}")

    def bracket(self, i: int, j: int) -> dict[int, int]:
        """Structure constants ``[B_i, B_j] = sum_l c_l B_l`` truncated above degree ``k``.

        Classical Hall rewriting: ``[B_i, B_j] = -[B_j, B_i]`` for ``i > j``; ``0`` for ``i == j``;
        for ``i < j`` with ``B_j`` a letter or ``left(B_j) <= i`` it is the basis element
        ``index_of(i, j)``; otherwise ``B_j = [B_l, B_r]`` with ``l > i`` and the Jacobi identity
        ``[B_i, [B_l, B_r]] = [[B_i, B_l], B_r] + [B_l, [B_i, B_r]]`` is applied recursively.

        Returns
        -------
        dict[int, int]
            Sparse integer coefficients (a fresh copy; no zero entries).
        """
        self._check_index(i)
        self._check_index(j)
        return dict(self._bracket(i, j))

    def _bracket(self, i: int, j: int) -> dict[int, int]:
        key = (i, j)
        cached = self._bracket_cache.get(key)
        if cached is not None:
            return cached
        result = self._compute_bracket(i, j)
        self._bracket_cache[key] = result
        return result

    def _compute_bracket(self, i: int, j: int) -> dict[int, int]:
        els = self.elements
        if i == j or els[i].degree + els[j].degree > self.k:
            return {}
        if i > j:
            return {l: -c for l, c in self._bracket(j, i).items()}
        ej = els[j]
        if ej.letter is not None or ej.left <= i:  # type: ignore[operator]
            idx = self._pair_index[(i, j)]
            return {idx: 1}
        l, r = int(ej.left), int(ej.right)  # type: ignore[arg-type]
        out: dict[int, int] = {}
        # [[B_i, B_l], B_r]
        for p, cp in self._bracket(i, l).items():
            for q, cq in self._bracket(p, r).items():
                out[q] = out.get(q, 0) + cp * cq
        # [B_l, [B_i, B_r]]
        for p, cp in self._bracket(i, r).items():
            for q, cq in self._bracket(l, p).items():
                out[q] = out.get(q, 0) + cp * cq
        return {q: c for q, c in out.items() if c != 0}

    def bracket_combination(
        self, a: Mapping[int, float], b: Mapping[int, float]
    ) -> dict[int, float]:
        """Bracket of two combinations ``[sum a_i B_i, sum b_j B_j]`` (bilinear, truncated)."""
        out: dict[int, float] = {}
        for i, ai in a.items():
            if ai == 0:
                continue
            for j, bj in b.items():
                if bj == 0:
                    continue
                for l, c in self._bracket(i, j).items():
                    out[l] = out.get(l, 0.0) + ai * bj * c
        return {l: c for l, c in out.items() if abs(c) > COMBINATION_ZERO_TOL}
