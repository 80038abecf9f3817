"""Stratified controllability (the paper's Theorem 1) and its Assumption 1, as numerical tests.

Theorem 1: if a nested sequence ``x0 ∈ S_p ⊂ ... ⊂ S_0`` exists with
``sum_j closure(Delta_{S_j})(x0) = T_{x0} M``, the system is locally stratified controllable from x0.
The closure of a stratum uses brackets among that stratum's own fields only (MATH.md section 5).
The test walks every maximal chain of declared strata from the bottom stratum of x0 upward and
records the cumulative rank after each stratum.

Assumption 1: moving-off fields commute with the other fields, so flows on higher strata can be moved
down to the bottom stratum. Checked by computing those brackets symbolically.

The symbolic work of these tests and of the descriptions ``stratopt check`` prints (simplified
fields, zero tests, the nilpotency step) depends on the model and the order only: it is kept in the
system's memo tables (:meth:`StratifiedSystem.memoised`), so it is saved with the model in the disk
cache, and only the numerical rank decisions at the point are made afresh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from stratopt.systems.driftless import (
    complement_directions,
    describe_directions,
    numerical_rank,
)
from stratopt.systems.fields import (
    format_as_derivation,
    is_zero_field,
    lie_bracket,
    simplify_field,
)
from stratopt.systems.strata import StratifiedSystem


@dataclass
class ChainRank:
    """One stratum of a nested sequence: own closure rank and cumulative rank of the sum."""

    stratum: str
    own_rank: int
    cumulative_rank: int


@dataclass
class Theorem1Report:
    """Result of the stratified controllability test at a point."""

    point: np.ndarray
    bottom: str
    chain: list[ChainRank]
    required: int
    controllable: bool
    missing: list[str] = field(default_factory=list)
    other_chains: list[list[ChainRank]] = field(default_factory=list)

    @property
    def deficit(self) -> int:
        return self.required - (self.chain[-1].cumulative_rank if self.chain else 0)


def stratum_closure(
    system: StratifiedSystem, stratum: str, x0: np.ndarray, max_order: int
) -> np.ndarray:
    """Columns spanning ``closure(Delta_S)(x0)``: brackets of S's own fields up to ``max_order``."""
    own = system.closure_system(stratum)
    fields = own.bracket_fields(max_order)
    return own.evaluate_fields(x0, max_order, list(range(len(fields))))


def theorem1(system: StratifiedSystem, x0: np.ndarray, max_order: int = 4) -> Theorem1Report:
    """Run the Theorem 1 rank test at ``x0`` on every maximal nested chain; keep the best one."""
    x0 = np.asarray(x0, dtype=float)
    bottom = system.bottom_stratum(x0)
    chains = system.nested_sequences(bottom)
    closures: dict[str, np.ndarray] = {}
    results: list[tuple[list[ChainRank], np.ndarray]] = []
    for chain in chains:
        ranks: list[ChainRank] = []
        span = np.zeros((system.n, 0))
        for s in chain:
            if s not in closures:
                closures[s] = stratum_closure(system, s, x0, max_order)
            span = np.hstack([span, closures[s]])
            ranks.append(ChainRank(s, numerical_rank(closures[s]), numerical_rank(span)))
        results.append((ranks, span))
    best = max(range(len(results)), key=lambda i: (results[i][0][-1].cumulative_rank, -i))
    ranks, span = results[best]
    controllable = ranks[-1].cumulative_rank == system.n
    missing = []
    if not controllable:
        missing = describe_directions(complement_directions(span), system.state_names)
    others = [r for i, (r, _) in enumerate(results) if i != best]
    return Theorem1Report(x0, bottom, ranks, system.n, controllable, missing, others)


@dataclass
class BracketViolation:
    """A pair (moving-off field, other field) whose bracket does not vanish."""

    moving_off: str
    other: str
    bracket: sp.Matrix


def assumption1(system: StratifiedSystem, bottom: str) -> list[BracketViolation]:
    """Brackets of moving-off fields with the other fields of their stratum and the bottom system.

    Returns the pairs whose bracket is not identically zero (empty list: Assumption 1 holds).
    Computed once per bottom stratum (memo table ``assumption1``).
    """
    return list(system.memoised("assumption1", bottom, lambda: _assumption1(system, bottom)))


def _assumption1(system: StratifiedSystem, bottom: str) -> list[BracketViolation]:
    generators = system.bottom_generators(bottom)
    violations = []
    for sname in system.strata_above(bottom):
        st = system.strata[sname]
        offs = system.moving_off(sname)
        off_inputs = {mo.input_index for mo in offs}
        others = [
            (f"{sname}:{system.inputs[j]}", st.input_fields[j])
            for j in st.active_inputs()
            if j not in off_inputs
        ]
        others += [(f"bottom {g.name}", g.field) for g in generators]
        for mo in offs:
            g_off = st.input_fields[mo.input_index]
            for name, g in others:
                br = lie_bracket(g_off, g, system.states)
                if not is_zero_field(br, system.states, system.parameters):
                    violations.append(
                        BracketViolation(
                            f"{sname}:{system.inputs[mo.input_index]}", name, simplify_field(br)
                        )
                    )
    return violations


@dataclass(frozen=True)
class BottomDescription:
    """The bottom stratified system at a stratum, as ``stratopt check`` prints it.

    Attributes
    ----------
    generators : tuple of str
        Each generator's field as a derivation (``cos(th)*d/dx + ...``), simplified.
    brackets : tuple of (str, str)
        ``(Hall name, field as a derivation)`` of every P. Hall element of degree 2 to the order
        whose field is not identically zero, in basis order.
    zero : tuple of str
        Hall names of the elements of degree 2 to the order whose fields vanish identically.
    nilpotent_step : int or None
        :meth:`~stratopt.systems.driftless.DriftlessSystem.nilpotency_step` up to the order.
    """

    generators: tuple[str, ...]
    brackets: tuple[tuple[str, str], ...]
    zero: tuple[str, ...]
    nilpotent_step: int | None


def describe_strata(system: StratifiedSystem) -> dict[str, dict[int, str]]:
    """Every stratum's active input fields as derivations: ``{stratum: {input index: text}}``.

    Built once per model (memo table ``descriptions``).
    """

    def build() -> dict[str, dict[int, str]]:
        return {
            name: {
                j: format_as_derivation(st.input_fields[j], system.states)
                for j in st.active_inputs()
            }
            for name, st in system.strata.items()
        }

    return system.memoised("descriptions", ("strata",), build)


def describe_bottom(system: StratifiedSystem, bottom: str, order: int) -> BottomDescription:
    """The bottom stratified system at ``bottom`` with its P. Hall brackets up to ``order``.

    Built once per bottom stratum and order (memo table ``descriptions``); the brackets themselves
    are those of :meth:`StratifiedSystem.bottom_system` (memoised there).
    """

    def build() -> BottomDescription:
        bsys, gens = system.bottom_system(bottom)
        basis = bsys.hall_basis(order)
        fields = bsys.bracket_fields(order)
        brackets: list[tuple[str, str]] = []
        zero: list[str] = []
        for element, f in zip(basis.elements, fields, strict=True):
            if element.degree == 1:
                continue
            if is_zero_field(f, system.states, system.parameters):
                zero.append(element.name)
            else:
                brackets.append((element.name, format_as_derivation(f, system.states)))
        return BottomDescription(
            tuple(format_as_derivation(g.field, system.states) for g in gens),
            tuple(brackets),
            tuple(zero),
            bsys.nilpotency_step(order),
        )

    return system.memoised("descriptions", ("bottom", bottom, order), build)
