"""The formal ODE ``S' = S (v_1 B_1 + ... + v_s B_s)`` in P. Hall coordinates of the second kind.

Backward kind (``S = e^{h_s B_s} ... e^{h_1 B_1}``, ``MATH.md`` section 3)::

    S^-1 S' = sum_j h_j' Ad(e^{-h_1 B_1}) ... Ad(e^{-h_{j-1} B_{j-1}}) B_j,

with ``Ad(e^{-hB}) = exp(-h ad_B)`` and the innermost factor (index ``j - 1``) applied first.
Forward kind (``S = e^{h_1 B_1} ... e^{h_s B_s}``)::

    S^-1 S' = sum_j h_j' Ad(e^{-h_s B_s}) ... Ad(e^{-h_{j+1} B_{j+1}}) B_j,

innermost ``j + 1`` first. Column ``j`` of ``M(h)`` is that vector in the Hall basis; ``M`` is unit
lower triangular and polynomial in ``h``, and ``M(h) h' = v`` gives ``h' = M(h)^-1 v`` by forward
substitution. Entry ``M_lj`` is weighted-homogeneous of degree ``deg B_l - deg B_j`` in ``h``
(``h_i`` has weight ``deg B_i``), so ``h_l'`` depends only on the ``h_i`` of strictly lower degree;
hence ``k`` Picard sweeps solve the ODE exactly on any collocation grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property
from math import factorial
from typing import Literal

import casadi
import numpy as np
import sympy

from .chebyshev import chebyshev_rule
from .hall import HallBasis
from .sparse_poly import Poly, poly_add_into, poly_constant, poly_mul, poly_shift

__all__ = ["FormalODE", "FormalODESolution"]

#: Default number of Chebyshev nodes of :meth:`FormalODE.integrate`.
DEFAULT_NODES = 48
#: Upper bound on the nodes reached by doubling in :meth:`FormalODE.integrate`.
MAX_NODES = 768
#: Number of trailing Chebyshev coefficients used for the error estimate.
TAIL_COEFFICIENTS = 3

Kind = Literal["backward", "forward"]
_KINDS = ("backward", "forward")


@dataclass(frozen=True)
class FormalODESolution:
    """Result of :meth:`FormalODE.integrate`.

    Attributes
    ----------
    h_final : ndarray, shape (s,)
        ``h(T)``.
    nodes : int
        Number of Chebyshev nodes of the accepted grid.
    error_estimate : float
        ``(T/2) * max_i sum |a_in|`` over the last :data:`TAIL_COEFFICIENTS` Chebyshev coefficients
        of ``h_i'``: an estimate of the absolute error of ``h(T)``.
    converged : bool
        Whether ``error_estimate <= tol * max(1, |h_final|_inf)``.
    """

    h_final: np.ndarray
    nodes: int
    error_estimate: float
    converged: bool


class _NumpyRHS:
    """Vectorised evaluator of ``h_i' = sum_j sum_mu c_{ij mu} h^mu v_j`` over columns.

    Monomials ``h^mu`` are built level by level (total degree) as ``h^parent * h_var``; the terms
    are gathered, weighted and summed per row with ``numpy.add.reduceat`` (rows sorted).
    """

    def __init__(self, N: list[dict[int, Poly]], s: int, rows: range | None = None) -> None:
        rows = range(s) if rows is None else rows
        zero = (0,) * s
        index: dict[tuple[int, ...], int] = {zero: 0}
        levels: dict[int, list[tuple[int, int, int]]] = {}  # degree -> (idx, parent, var)

        def mono_index(mono: tuple[int, ...]) -> int:
            got = index.get(mono)
            if got is not None:
                return got
            var = next(i for i, e in enumerate(mono) if e)
            lower = list(mono)
            lower[var] -= 1
            parent = mono_index(tuple(lower))
            idx = len(index)
            index[mono] = idx
            levels.setdefault(sum(mono), []).append((idx, parent, var))
            return idx

        cols, monos, coefs, starts = [], [], [], []
        for i in rows:
            starts.append(len(cols))
            for j, p in sorted(N[i].items()):
                for mono, c in p.items():
                    cols.append(j)
                    monos.append(mono_index(mono))
                    coefs.append(float(c))
        self.rows = rows
        self.cols = np.asarray(cols, dtype=np.intp)
        self.monos = np.asarray(monos, dtype=np.intp)
        self.coefs = np.asarray(coefs)[:, None]
        self.starts = np.asarray(starts, dtype=np.intp)
        self.n_monomials = len(index)
        self.levels = [
            tuple(np.asarray(col, dtype=np.intp) for col in zip(*levels[d], strict=True))
            for d in sorted(levels)
        ]

    def __call__(self, H: np.ndarray, V: np.ndarray) -> np.ndarray:
        """Rows ``self.rows`` of ``h'`` at the columns of ``H`` and ``V`` (shape ``(s, N)``)."""
        mono = np.empty((self.n_monomials, H.shape[1]))
        mono[0] = 1.0
        for idx, parent, var in self.levels:
            mono[idx] = np.take(mono, parent, axis=0) * np.take(H, var, axis=0)
        terms = np.take(mono, self.monos, axis=0)
        terms *= np.take(V, self.cols, axis=0)
        terms *= self.coefs
        return np.add.reduceat(terms, self.starts, axis=0)


class FormalODE:
    """``h' = M(h)^-1 v`` for the backward or forward P. Hall coordinates of a :class:`HallBasis`.

    Parameters
    ----------
    basis : HallBasis
        Basis ``B_1 .. B_s`` of the free nilpotent Lie algebra of step ``k``.
    kind : {"backward", "forward"}
        Which product of exponentials the coordinates ``h`` parametrise.

    Notes
    -----
    The matrix ``M(h)`` and ``N(h) = M(h)^-1`` are computed with exact sparse rational polynomials
    at construction; SymPy expressions and the CasADi function are built lazily on first use.
    """

    def __init__(self, basis: HallBasis, kind: Kind = "backward") -> None:
        if kind not in _KINDS:
            raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
        self.basis = basis
        self.kind: Kind = kind
        self.s = len(basis)
        s = self.s
        self.h_symbols: tuple[sympy.Symbol, ...] = tuple(sympy.symbols(f"h1:{s + 1}"))
        self.v_symbols: tuple[sympy.Symbol, ...] = tuple(sympy.symbols(f"v1:{s + 1}"))
        self._M = self._build_M()
        self._N = self._invert_M()
        self._casadi_cache: casadi.Function | None = None
        self._numeric = _NumpyRHS(self._N, self.s)
        self._numeric_by_degree = [
            _NumpyRHS(self._N, self.s, basis.indices_of_degree(d)) for d in range(2, basis.k + 1)
        ]
        self._letters = basis.indices_of_degree(1)

    # ------------------------------------------------------------------ exact construction
    def _ad_exp(self, i: int, w: dict[int, Poly]) -> dict[int, Poly]:
        """``exp(-h_i ad_{B_i}) w = sum_n (-h_i)^n / n! ad_{B_i}^n w`` (truncated, exact)."""
        basis = self.basis
        out: dict[int, Poly] = {l: dict(p) for l, p in w.items()}
        term = w
        n = 0
        while term:
            n += 1
            nxt: dict[int, Poly] = {}
            for l, p in term.items():
                for q, c in basis._bracket(i, l).items():
                    poly_add_into(nxt.setdefault(q, {}), p, c)
            nxt = {q: p for q, p in nxt.items() if p}
            if not nxt:
                break
            factor = Fraction((-1) ** n, factorial(n))
            for q, p in nxt.items():
                poly_add_into(out.setdefault(q, {}), poly_shift(p, i, n, factor))
            term = nxt
        return {l: p for l, p in out.items() if p}

    def _build_M(self) -> list[dict[int, Poly]]:
        """Columns of ``M(h)``: ``M[j]`` maps row index -> polynomial in ``h``."""
        s = self.s
        columns: list[dict[int, Poly]] = []
        for j in range(s):
            w: dict[int, Poly] = {j: poly_constant(1, s)}
            order = range(j - 1, -1, -1) if self.kind == "backward" else range(j + 1, s)
            for i in order:
                w = self._ad_exp(i, w)
            columns.append(w)
        return columns

    def _invert_M(self) -> list[dict[int, Poly]]:
        """Rows of ``N = M^-1``: ``N[i]`` maps column index ``j`` -> polynomial ``N_ij(h)``.

        Forward substitution: ``N_i = e_i - sum_{j<i} M_ij N_j``.
        """
        s = self.s
        rows_M: list[dict[int, Poly]] = [{} for _ in range(s)]
        for j, col in enumerate(self._M):
            for l, p in col.items():
                if l != j:
                    rows_M[l][j] = p
        N: list[dict[int, Poly]] = []
        for i in range(s):
            row: dict[int, Poly] = {i: poly_constant(1, s)}
            for j, mij in rows_M[i].items():
                for c, njc in N[j].items():
                    poly_add_into(row.setdefault(c, {}), poly_mul(mij, njc), -1)
            N.append({c: p for c, p in row.items() if p})
        self._rows_M = rows_M
        return N

    # ------------------------------------------------------------------ symbolic views
    def _poly_to_sympy(self, p: Poly) -> sympy.Expr:
        hs = self.h_symbols
        terms = []
        for mono, c in p.items():
            factors = [sympy.Rational(c.numerator, c.denominator)]
            factors.extend(hs[v] ** e for v, e in enumerate(mono) if e)
            terms.append(sympy.Mul(*factors))
        return sympy.Add(*terms)

    def rhs_symbolic(self) -> list[sympy.Expr]:
        """``h_i' = sum_j N_ij(h) v_j`` as expanded SymPy polynomials in ``h`` and ``v``."""
        return list(self._rhs_symbolic)

    @cached_property
    def _rhs_symbolic(self) -> tuple[sympy.Expr, ...]:
        vs = self.v_symbols
        out = []
        for row in self._N:
            terms = []
            for j in sorted(row):
                terms.extend(
                    sympy.Mul(t, vs[j]) for t in sympy.Add.make_args(self._poly_to_sympy(row[j]))
                )
            out.append(sympy.Add(*terms))
        return tuple(out)

    def matrix_symbolic(self) -> sympy.Matrix:
        """``M(h)``, unit lower triangular, with ``M(h) h' = v``."""
        s = self.s
        mat = sympy.zeros(s, s)
        for j, col in enumerate(self._M):
            for l, p in col.items():
                mat[l, j] = self._poly_to_sympy(p)
        return mat

    def inverse_matrix_symbolic(self) -> sympy.Matrix:
        """``N(h) = M(h)^-1`` (so ``h' = N(h) v``)."""
        s = self.s
        mat = sympy.zeros(s, s)
        for i, row in enumerate(self._N):
            for j, p in row.items():
                mat[i, j] = self._poly_to_sympy(p)
        return mat

    def term_count(self) -> int:
        """Number of monomial terms in the expanded right-hand side (size indicator)."""
        return sum(len(p) for row in self._N for p in row.values())

    # ------------------------------------------------------------------ CasADi
    @property
    def casadi_function(self) -> casadi.Function:
        """``formal_ode_<kind>_m<m>_k<k>``: ``(h (s,1), v (s,1)) -> hdot (s,1)``, built once."""
        if self._casadi_cache is None:
            self._casadi_cache = self._build_casadi()
        return self._casadi_cache

    def _build_casadi(self) -> casadi.Function:
        s = self.s
        h = casadi.SX.sym("h", s)
        v = casadi.SX.sym("v", s)
        hs = [h[i] for i in range(s)]
        zero = (0,) * s
        monomials: dict[tuple[int, ...], casadi.SX] = {zero: casadi.SX(1)}

        def mono_sx(mono: tuple[int, ...]) -> casadi.SX:
            got = monomials.get(mono)
            if got is not None:
                return got
            var = next(i for i, e in enumerate(mono) if e)
            lower = list(mono)
            lower[var] -= 1
            got = mono_sx(tuple(lower)) * hs[var]
            monomials[mono] = got
            return got

        def poly_sx(p: Poly) -> casadi.SX:
            acc = casadi.SX(0)
            for mono, c in p.items():
                acc = acc + float(c) * mono_sx(mono)
            return acc

        # forward substitution hdot_i = v_i - sum_{j<i} M_ij hdot_j (smaller graph than N v)
        hdot: list[casadi.SX] = []
        for i in range(s):
            acc = v[i]
            for j, mij in self._rows_M[i].items():
                acc = acc - poly_sx(mij) * hdot[j]
            hdot.append(acc)
        basis = self.basis
        name = f"formal_ode_{self.kind}_m{basis.m}_k{basis.k}"
        return casadi.Function(name, [h, v], [casadi.vertcat(*hdot)], ["h", "v"], ["hdot"])

    # ------------------------------------------------------------------ numerics
    def rhs(self, h: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``h' = M(h)^-1 v`` for ``h, v`` of shape ``(s,)`` or batched ``(s, N)`` over columns."""
        h = np.asarray(h, dtype=float)
        v = np.asarray(v, dtype=float)
        if h.shape != v.shape or h.shape[0] != self.s or h.ndim not in (1, 2):
            raise ValueError(
                f"h and v must both have shape ({self.s},) or ({self.s}, N); "
                f"got {h.shape}, {v.shape}"
            )
        if h.ndim == 1:
            return self._numeric(h[:, None], v[:, None])[:, 0]
        return self._numeric(h, v)

    def _picard(self, V: np.ndarray, QT: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Picard sweeps degree by degree: ``H_d <- F_d(H_{<d}, V) Q^T``; returns ``(H, F)``.

        Sweep ``d`` only changes the degree-``d`` rows (the others are already exact), so this is
        the same as ``k`` full sweeps ``H <- F(H, V) Q^T`` at the cost of one.
        """
        H = np.empty_like(V)
        F = np.empty_like(V)
        lo, hi = self._letters.start, self._letters.stop
        F[lo:hi] = V[lo:hi]  # letters: h_a' = v_a in both kinds
        H[lo:hi] = F[lo:hi] @ QT
        for ev in self._numeric_by_degree:
            lo, hi = ev.rows.start, ev.rows.stop
            F[lo:hi] = ev(H, V)
            H[lo:hi] = F[lo:hi] @ QT
        return H, F

    def integrate(
        self,
        v_of_t: Callable[[np.ndarray], np.ndarray],
        T: float = 1.0,
        *,
        nodes: int = DEFAULT_NODES,
        tol: float = 1e-13,
    ) -> FormalODESolution:
        """Solve ``h' = M(h)^-1 v(t)``, ``h(0) = 0`` on ``[0, T]`` by Chebyshev collocation.

        ``k`` Picard sweeps are exact on the grid (lower-triangular degree structure). The error is
        estimated from the trailing Chebyshev coefficients of ``h'``; the node count doubles (up to
        :data:`MAX_NODES`) until ``error_estimate <= tol * max(1, |h(T)|_inf)``.

        Parameters
        ----------
        v_of_t : callable
            Maps times of shape ``(N,)`` to inputs of shape ``(s, N)``.
        T : float
            Final time (``T > 0``).
        nodes : int
            Initial number of Chebyshev-Lobatto nodes.
        tol : float
            Relative tolerance on ``h(T)``.
        """
        if not T > 0:
            raise ValueError(f"T must be positive, got {T}")
        n = int(nodes)
        while True:
            rule = chebyshev_rule(n)
            t = 0.5 * T * (rule.x + 1.0)
            V = np.asarray(v_of_t(t), dtype=float)
            if V.shape != (self.s, n):
                raise ValueError(f"v_of_t must return shape ({self.s}, {n}), got {V.shape}")
            H, F = self._picard(V, (0.5 * T) * rule.integration.T)
            tail = np.abs(F @ rule.to_coefficients[-TAIL_COEFFICIENTS:].T).sum(axis=1)
            err = 0.5 * T * float(tail.max()) if tail.size else 0.0
            h_final = H[:, -1].copy()
            converged = err <= tol * max(1.0, float(np.max(np.abs(h_final))))
            if converged or 2 * n > MAX_NODES:
                return FormalODESolution(h_final, n, err, bool(converged))
            n *= 2

    def integrate_constant(self, v: np.ndarray, T: float) -> np.ndarray:
        """``h(T)`` for constant ``v``: the solution is polynomial of degree ``<= k`` in ``t``, so
        ``k + 1`` Chebyshev nodes integrate it exactly."""
        v = np.asarray(v, dtype=float)
        if v.shape != (self.s,):
            raise ValueError(f"v must have shape ({self.s},), got {v.shape}")
        rule = chebyshev_rule(max(self.basis.k + 1, 2))
        V = np.repeat(v[:, None], rule.n, axis=1)
        H, _ = self._picard(V, (0.5 * T) * rule.integration.T)
        return H[:, -1].copy()
