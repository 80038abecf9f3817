"""Driftless control systems ``x' = sum_i u_i g_i(x)`` with symbolic fields.

The fields are kept with their parameters symbolic (for printing: ``[f1, f2] = 2 l (...)``) and
substituted for all numerics. Brackets of the real fields are computed for every element of a P. Hall
basis, following the element's tree, with the sign of MATH.md: ``[f, g] = Dg f - Df g``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np
import sympy as sp

from stratopt import budget
from stratopt.cache import note_build
from stratopt.errors import LimitError, ModelError, NotControllableError
from stratopt.lie import FormalODE, HallBasis, witt_dimension
from stratopt.systems.compile import casadi_function
from stratopt.systems.fields import (
    MAX_BRACKET_NODES,
    MAX_BRACKET_WORK,
    count_nodes,
    format_as_derivation,
    is_zero_field,
    lie_bracket,
)

RANK_TOLERANCE = 1e-8
"""Relative singular-value threshold used by every numerical rank decision."""
KERNEL_SAMPLE_POINTS = 6
"""Random points (beyond the minimum) at which fields are sampled to find their linear relations."""
KERNEL_SAMPLE_RADIUS = 0.6
"""Half-width of the box around the origin from which those points are drawn."""
_KERNEL_SEED = 7
MAX_FIELD_MAGNITUDE = 1e150
"""Largest component of a field value the rank tests accept: the singular value decomposition
squares its entries, so larger ones overflow (``1e308*w``); such values, and non-finite ones (a
division by a state that is 0 there), are refused with the fields and the point named."""


def hall_brackets(m: int, order: int) -> int:
    """Number of brackets (elements of degree 2 to ``order``) of the P. Hall basis on ``m``
    generators: the Witt dimensions of degrees 2 to ``order``
    (:func:`stratopt.lie.witt_dimension`), computed without building the basis."""
    if m < 1:
        return 0
    return sum(witt_dimension(m, k) for k in range(2, order + 1))


@dataclass(frozen=True)
class LarcReport:
    """Result of the Lie algebra rank condition test at a point.

    Attributes
    ----------
    point : ndarray
        The point x0.
    required : int
        Rank that must be reached (``n``, or the dimension of a stratum's tangent space).
    ranks : list of int
        ``ranks[k-1]`` is the rank of all brackets of degree <= k at x0.
    spanning_order : int or None
        First order at which the rank equals ``required``; None if it never does.
    missing : list of str
        When the rank is short: directions (unit vectors in state coordinates) not reached.
    """

    point: np.ndarray
    required: int
    ranks: list[int]
    spanning_order: int | None
    missing: list[str] = field(default_factory=list)

    @property
    def controllable(self) -> bool:
        return self.spanning_order is not None


def numerical_rank(matrix: np.ndarray, tol: float = RANK_TOLERANCE) -> int:
    """Rank by singular values relative to the largest (and absolute for tiny matrices)."""
    if matrix.size == 0:
        return 0
    if not np.all(np.isfinite(matrix)) or np.max(np.abs(matrix)) > MAX_FIELD_MAGNITUDE:
        raise ModelError(
            f"field values are not finite or exceed {MAX_FIELD_MAGNITUDE:g} (the dynamics are "
            "singular or too large at this point)"
        )
    s = np.linalg.svd(matrix, compute_uv=False)
    if s[0] == 0:
        return 0
    return int(np.sum(s > tol * max(1.0, s[0])))


def describe_directions(vectors: np.ndarray, names: Sequence[str]) -> list[str]:
    """Write the columns of ``vectors`` as ``0.707*d/dx - 0.707*d/dth`` strings."""
    out = []
    for col in vectors.T:
        col = col / np.max(np.abs(col))
        terms = [f"{c:+.4g}*d/d{n}" for c, n in zip(col, names, strict=True) if abs(c) > 1e-9]
        out.append(" ".join(terms).lstrip("+"))
    return out


def complement_directions(span: np.ndarray, required_space: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis of the part of ``required_space`` (columns; default R^n) not in ``span``."""
    n = span.shape[0]
    space = np.eye(n) if required_space is None else required_space
    if span.size:
        u, s, _ = np.linalg.svd(span, full_matrices=True)
        r = int(np.sum(s > RANK_TOLERANCE * max(1.0, s[0] if s.size else 1.0)))
        range_basis = u[:, :r]
        residual = space - range_basis @ (range_basis.T @ space)
    else:
        residual = space
    u, s, _ = np.linalg.svd(residual, full_matrices=False)
    keep = s > RANK_TOLERANCE * max(1.0, np.max(s) if s.size else 1.0)
    return u[:, keep]


class DriftlessSystem:
    """A driftless system ``x' = sum_i u_i g_i(x)`` given by symbolic fields.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        State coordinates x.
    fields : sequence of sympy.Matrix
        Column vectors g_i(x), possibly containing parameter symbols.
    field_names : sequence of str
        Names of the generators, used in reports.
    parameters : mapping sympy.Symbol -> float
        Values substituted for numerics.
    name : str
        Name used for compiled CasADi functions.
    """

    def __init__(
        self,
        states: Sequence[sp.Symbol],
        fields: Sequence[sp.Matrix],
        field_names: Sequence[str] | None = None,
        parameters: Mapping[sp.Symbol, float] | None = None,
        name: str = "system",
    ):
        self.states = tuple(states)
        self.fields = tuple(sp.Matrix(f) for f in fields)
        if not self.fields:
            raise ValueError(f"{name}: a driftless system needs at least one field")
        for f in self.fields:
            if f.shape != (len(self.states), 1):
                raise ValueError(
                    f"{name}: field of shape {f.shape}, expected ({len(self.states)}, 1)"
                )
        self.field_names = tuple(field_names or [f"g{i + 1}" for i in range(len(self.fields))])
        self.parameters = dict(parameters or {})
        self.name = name
        self._brackets: list[sp.Matrix] = []
        self._bases: dict[int, HallBasis] = {}
        self._compiled: dict[tuple[int, ...], ca.Function] = {}
        self._kernels: dict[int, dict[int, np.ndarray]] = {}
        self._odes: dict[tuple[int, str], FormalODE] = {}

    @property
    def n(self) -> int:
        """Dimension of the state."""
        return len(self.states)

    @property
    def m(self) -> int:
        """Number of generators (inputs)."""
        return len(self.fields)

    def substituted(self, f: sp.Matrix) -> sp.Matrix:
        """``f`` with parameter values substituted."""
        return f.subs(self.parameters) if self.parameters else f

    # ------------------------------------------------------------------ brackets
    def hall_basis(self, order: int) -> HallBasis:
        """P. Hall basis on this system's generators of exactly degree <= ``order`` (cached).

        Bases of increasing order share their prefix (degree-compatible order), so the bracket
        fields computed for one order serve every lower order.
        """
        if order not in self._bases:
            self.check_bracket_budget(order)
            note_build("hall_basis")
            self._bases[order] = HallBasis(self.m, order)
        return self._bases[order]

    def formal_ode(self, order: int, kind: str = "backward") -> FormalODE:
        """The formal ODE ``h' = M(h)^-1 v`` of :meth:`hall_basis` (``order``), built once."""
        key = (order, kind)
        if key not in self._odes:
            note_build("formal_ode")
            self._odes[key] = FormalODE(self.hall_basis(order), kind)
        return self._odes[key]

    def check_bracket_budget(self, order: int) -> None:
        """Refuse, before the basis is built, a bracket computation beyond
        :data:`stratopt.budget.MAX_BRACKET_DERIVATIVES`.

        Each bracket ``[F_l, F_r] = DF_r F_l - DF_l F_r`` of the basis differentiates two fields
        of ``n`` components by ``n`` states; the work is counted as ``b n^2`` with ``b`` the
        brackets (elements of degree >= 2) of the P. Hall basis up to ``order`` on ``m``
        inputs, ``b = sum_{k=2}^{order} (1/k) sum_{d | k} mu(d) m^(k/d)`` (Witt's formula,
        :func:`hall_brackets`), so neither the basis nor a bracket is built first.

        Raises
        ------
        LimitError
            Naming the model, the order, the counts and the budget (exit 2).
        """
        brackets = hall_brackets(self.m, order)
        work = brackets * self.n * self.n
        limit = budget.MAX_BRACKET_DERIVATIVES
        if limit.exceeded(work):
            raise LimitError(
                f"{self.name}: the P. Hall basis up to order {order} on {self.m} inputs has "
                f"{brackets} brackets, each differentiating fields of {self.n} components by "
                f"{self.n} states: {work} derivatives (brackets x states^2) is above "
                f"{limit.describe()}; use a lower order or a smaller model"
            )

    def bracket_fields(self, order: int) -> list[sp.Matrix]:
        """Real vector fields of every P. Hall element up to degree ``order``.

        Element ``[B_l, B_r]`` gets ``[F_l, F_r] = DF_r F_l - DF_l F_r``; the list is indexed like the
        basis returned by :meth:`hall_basis`. Parameters stay symbolic.
        """
        wanted = self.hall_basis(order).elements
        for el in wanted[len(self._brackets) :]:
            note_build("bracket_field")
            if el.letter is not None:
                self._brackets.append(self.fields[el.letter])
            else:
                left, right = self._brackets[el.left], self._brackets[el.right]
                work = sum(count_nodes(c, MAX_BRACKET_WORK) for c in left) * sum(
                    count_nodes(c, MAX_BRACKET_WORK) for c in right
                )
                if work > MAX_BRACKET_WORK:
                    raise LimitError(
                        f"{self.name}: the bracket {el.name} (degree {el.degree}) would multiply "
                        f"fields of {work} nodes (more than {MAX_BRACKET_WORK}, the limit of "
                        f"symbolic work); use a lower order than {order} or simpler dynamics"
                    )
                bracket = lie_bracket(left, right, self.states)
                if bracket.has(sp.DiracDelta, sp.Derivative, sp.Subs):
                    raise ModelError(
                        f"{self.name}: the bracket {el.name} is not a smooth field (its "
                        "derivative has DiracDelta or an unevaluated derivative): the dynamics "
                        "must be differentiable; abs, sign and powers of |x| are not at 0"
                    )
                largest = max(count_nodes(c, MAX_BRACKET_NODES) for c in bracket)
                if largest > MAX_BRACKET_NODES:
                    raise LimitError(
                        f"{self.name}: the bracket {el.name} (degree {el.degree}) has more than "
                        f"{MAX_BRACKET_NODES} nodes in a component (the limit of symbolic work); "
                        f"use a lower order than {order} or simpler dynamics"
                    )
                self._brackets.append(bracket)
        return self._brackets[: len(wanted)]

    def field_matrix_function(self, order: int, indices: Sequence[int]) -> ca.Function:
        """Compiled ``x -> [F_i(x) for i in indices]`` (an ``n x len(indices)`` matrix)."""
        key = (order, *indices)
        if key not in self._compiled:
            note_build("casadi_function")
            fields = self.bracket_fields(order)
            mat = sp.Matrix.hstack(*[self.substituted(fields[i]) for i in indices])
            self._compiled[key] = casadi_function(
                f"{self.name}_fields_{abs(hash(key)) % 10**8}",
                [self.states],
                [mat],
                ["x"],
                ["F"],
            )
        return self._compiled[key]

    def evaluate_fields(self, x: np.ndarray, order: int, indices: Sequence[int]) -> np.ndarray:
        """Numerical matrix of the fields ``indices`` at x.

        Raises
        ------
        ModelError
            If a value is not finite or exceeds :data:`MAX_FIELD_MAGNITUDE` (the fields and the
            point are named).
        """
        values = np.array(self.field_matrix_function(order, indices)(x)).reshape(
            self.n, len(indices), order="F"
        )
        self.check_values(values, x, order, indices)
        return values

    def check_values(
        self, values: np.ndarray, x: np.ndarray, order: int, indices: Sequence[int]
    ) -> None:
        """Raise :class:`~stratopt.errors.ModelError` naming the fields ``indices`` (columns of
        ``values``) whose values at x are not finite or exceed :data:`MAX_FIELD_MAGNITUDE`."""
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(values) | (np.abs(values) > MAX_FIELD_MAGNITUDE)
        if not bad.any():
            return
        basis = self.hall_basis(order)
        names = [basis[indices[j]].name for j in sorted(set(np.nonzero(bad)[1].tolist()))]
        point = ", ".join(f"{s} = {v:.6g}" for s, v in zip(self.states, np.ravel(x), strict=True))
        raise ModelError(
            f"{self.name}: the field(s) {', '.join(names)} are not finite or exceed "
            f"{MAX_FIELD_MAGNITUDE:g} at {point} (the dynamics are singular there, e.g. a "
            "division by a state that is 0, or their values are too large); choose another "
            "point or rewrite the dynamics"
        )

    # ------------------------------------------------------------------ rank tests
    def larc(
        self,
        x0: np.ndarray,
        max_order: int,
        required_space: np.ndarray | None = None,
    ) -> LarcReport:
        """Lie algebra rank condition at ``x0`` up to ``max_order``.

        ``required_space`` (columns) is the space that must be spanned (default R^n; for a stratum its
        tangent space). Reports the rank per order, the first spanning order, and otherwise the
        directions never reached.
        """
        x0 = np.asarray(x0, dtype=float)
        required = self.n if required_space is None else required_space.shape[1]
        ranks: list[int] = []
        spanning: int | None = None
        mat = np.zeros((self.n, 0))
        for k in range(1, max_order + 1):
            basis = self.hall_basis(max_order)
            idx = list(basis.indices_of_degree(k))
            mat = np.hstack([mat, self.evaluate_fields(x0, max_order, idx)])
            rank = numerical_rank(mat)
            ranks.append(rank)
            if rank >= required and spanning is None:
                spanning = k
                break
        missing: list[str] = []
        if spanning is None:
            missing = describe_directions(
                complement_directions(mat, required_space), [str(s) for s in self.states]
            )
        return LarcReport(x0, required, ranks, spanning, missing)

    def require_controllable(
        self, x0: np.ndarray, max_order: int, required_space: np.ndarray | None = None
    ) -> LarcReport:
        """Like :meth:`larc`, raising :class:`NotControllableError` when the rank is short."""
        rep = self.larc(x0, max_order, required_space)
        if not rep.controllable:
            raise NotControllableError(
                f"{self.name}: brackets up to order {max_order} reach rank {rep.ranks[-1]} "
                f"of {rep.required} at x0 = {np.round(x0, 6).tolist()}; "
                f"missing directions: {'; '.join(rep.missing)}",
                rank=rep.ranks[-1],
                required=rep.required,
                missing=rep.missing,
            )
        return rep

    def nilpotency_step(self, max_order: int) -> int | None:
        """Smallest k <= ``max_order`` with every bracket of degree k+1 identically zero.

        All brackets of degree > k+1 lie in the ideal generated by those of degree k+1, so this is the
        step of nilpotency of the system's Lie algebra. None if no such k <= ``max_order``.
        """
        fields = self.bracket_fields(max_order + 1)
        basis = self.hall_basis(max_order + 1)
        subs = self.parameters
        for k in range(1, max_order + 1):
            if all(
                is_zero_field(fields[i], self.states, subs) for i in basis.indices_of_degree(k + 1)
            ):
                return k
        return None

    def choose_elements(
        self,
        x: np.ndarray,
        order: int,
        required_space: np.ndarray | None = None,
    ) -> list[int]:
        """Hall elements (in basis order) whose fields at x are independent and span the space.

        Greedy: walk the basis by degree, keep an element when it raises the rank, stop when the
        rank equals the dimension of ``required_space`` (default ``n``). Raises
        :class:`NotControllableError` when the basis up to ``order`` does not span.
        """
        basis = self.hall_basis(order)
        required = self.n if required_space is None else required_space.shape[1]
        all_idx = list(range(len(basis)))
        values = self.evaluate_fields(np.asarray(x, dtype=float), order, all_idx)
        chosen: list[int] = []
        current = np.zeros((self.n, 0))
        for i in all_idx:
            trial = np.hstack([current, values[:, i : i + 1]])
            if numerical_rank(trial) > current.shape[1]:
                chosen.append(i)
                current = trial
                if len(chosen) == required:
                    return chosen
        rep = self.larc(x, order, required_space)
        raise NotControllableError(
            f"{self.name}: the P. Hall brackets up to order {order} span rank {current.shape[1]} "
            f"of {required} at x = {np.round(np.asarray(x, dtype=float), 6).tolist()}; "
            f"missing directions: {'; '.join(rep.missing)}",
            rank=current.shape[1],
            required=required,
            missing=rep.missing,
        )

    def kernel_bases(self, order: int) -> dict[int, np.ndarray]:
        """Per degree d, a basis of ``K ∩ L_d``: combinations of degree-d Hall elements whose real
        fields vanish identically.

        ``K`` is the kernel of the Lie algebra homomorphism from the free Lie algebra onto the
        system's fields, so ``⊕_d (K ∩ L_d)`` is a graded ideal; synthesising words modulo it keeps
        LS exact while skipping commutators of fields that commute (wasted motion). The relations are
        found numerically: the degree-d fields are sampled at random points and the null space of
        the stacked samples is taken (a relation that holds at generic points holds identically for
        analytic fields). Degree 1 is left out on purpose: linear relations among the generators
        themselves (one generator the difference of two others) would let the reducer swap a
        generator for others realised on different strata, a longer gait for the same motion;
        ``⊕_{d >= 2} (K ∩ L_d)`` is still an ideal.
        """
        if order in self._kernels:
            return {d: k.copy() for d, k in self._kernels[order].items()}
        note_build("kernel_basis")
        basis = self.hall_basis(order)
        self.bracket_fields(order)
        rng = np.random.default_rng(_KERNEL_SEED)
        out: dict[int, np.ndarray] = {1: np.zeros((len(basis.indices_of_degree(1)), 0))}
        for d in range(2, order + 1):
            idx = list(basis.indices_of_degree(d))
            points = len(idx) // max(1, self.n) + KERNEL_SAMPLE_POINTS
            rows = []
            for _ in range(points):
                x = rng.uniform(-KERNEL_SAMPLE_RADIUS, KERNEL_SAMPLE_RADIUS, self.n)
                rows.append(self.evaluate_fields(x, order, idx))
            stacked = np.vstack(rows)
            scale = max(1.0, float(np.max(np.abs(stacked)))) if stacked.size else 1.0
            _, s, vt = np.linalg.svd(stacked, full_matrices=True)
            rank = int(np.sum(s > RANK_TOLERANCE * scale))
            out[d] = vt[rank:].T
        self._kernels[order] = {d: k.copy() for d, k in out.items()}
        return out

    def describe(self, order: int) -> list[tuple[str, str]]:
        """``(Hall name, field as a derivation)`` for every element up to ``order``."""
        basis = self.hall_basis(order)
        fields = self.bracket_fields(order)
        return [
            (basis.elements[i].name, format_as_derivation(fields[i], self.states))
            for i in range(len(fields))
        ]

    @cached_property
    def generators_function(self) -> ca.Function:
        """Compiled ``x -> [g_1(x) ... g_m(x)]``."""
        return self.field_matrix_function(1, list(range(self.m)))
