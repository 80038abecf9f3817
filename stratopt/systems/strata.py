"""Stratified systems: contacts, strata, moving-on / moving-off fields, the bottom stratified system.

Notation (MATH.md section 5, the paper's section 3). A contact ``c`` holds where its level function
``phi_c(x) = 0`` (and ``phi_c >= 0`` when it does not hold: the level is a signed distance). A stratum
``S_I`` is the set where the contacts ``I`` hold; on it ``x' = f_I(x, u) = sum_j g_{I,j}(x) u_j``.
``S_I`` is *below* ``S_J`` (``S_I ⊂ S_J``) when ``J ⊂ I``. The *bottom stratum* of x is the
lowest-dimensional declared stratum containing x.

A field ``g`` of a stratum is *moving-off* when it changes some contact distance (``dphi_c(g) != 0``
for a contact ``c``), otherwise *moving-on*: it keeps the system in its stratum and in the strata
below it that it belongs to.

The *bottom stratified system* at a bottom stratum B collects, restricted to B, the moving-on fields of
every stratum above B (including B): each distinct restricted field is one generator, with the list of
(stratum, input) pairs that realise it.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import combinations
from typing import TypeVar

import casadi as ca
import numpy as np
import sympy as sp

from stratopt.cache import attach_model, note_build
from stratopt.errors import ModelError
from stratopt.systems.compile import casadi_function, to_numpy
from stratopt.systems.driftless import DriftlessSystem
from stratopt.systems.fields import is_zero_field, simplify_bounded, within_simplify_budget
from stratopt.systems.flow import StratumFlow

CONTACT_TOLERANCE = 1e-9
"""|phi_c(x)| below which contact c is taken to hold."""
TANGENT_RANK_TOLERANCE = 1e-12
"""Relative singular value below which level-function gradients count as dependent."""
SYMBOLIC_MEMOS = (
    "moving_off",
    "bottom_generators",
    "bottom_system",
    "gradient",
    "flow",
    "validate",
    "levels",
    "closure_system",
    "assumption1",
    "descriptions",
    "exact_levels",
)
"""Memo tables of a :class:`StratifiedSystem` saved by :meth:`StratifiedSystem.symbolic_state`."""
T = TypeVar("T")
_NON_FINITE = (sp.zoo, sp.nan, sp.oo, -sp.oo)
"""Values a solved restriction must not contain (a division by an identically zero coefficient)."""


@dataclass(frozen=True)
class Contact:
    """A contact: holds where ``level(x) == 0``; ``level > 0`` means separated."""

    name: str
    level: sp.Expr
    label: str | None = None
    surface: str | None = None


class OnDemand(Mapping):
    """A read-only mapping whose value of a key is built by ``builders[key]()`` on first access."""

    def __init__(self, builders: Mapping[str, Callable[[], object]]) -> None:
        self._builders, self._built = dict(builders), {}

    def __getitem__(self, key: str):
        if key not in self._built:
            self._built[key] = self._builders[key]()
        return self._built[key]

    def __iter__(self):
        return iter(self._builders)

    def __len__(self) -> int:
        return len(self._builders)


@dataclass
class Stratum:
    """A stratum ``S_I`` with its driftless dynamics ``x' = sum_j g_j(x) u_j``.

    Attributes
    ----------
    name : str
    contacts : frozenset of str
        The contacts that hold on this stratum.
    dynamics : sympy.Matrix
        ``f_I(x, u)``, an ``n x 1`` column in states, inputs and parameters.
    input_fields : list of sympy.Matrix
        ``g_j = df/du_j`` for every physical input j (zero for inputs that do not act here).
    line : int or None
        Line of its definition in the problem file, for messages.
    """

    name: str
    contacts: frozenset[str]
    dynamics: sp.Matrix
    input_fields: list[sp.Matrix]
    line: int | None = None
    description: str | None = None

    def active_inputs(self) -> list[int]:
        return [j for j, g in enumerate(self.input_fields) if any(c != 0 for c in g)]


@dataclass(frozen=True)
class Realisation:
    """How a bottom-system generator is run: on ``stratum`` with input ``input_index`` at ``scale``."""

    stratum: str
    input_index: int
    scale: float = 1.0


@dataclass
class BottomGenerator:
    """A generator of the bottom stratified system (a restricted moving-on field)."""

    name: str
    field: sp.Matrix
    realisations: list[Realisation] = field(default_factory=list)


@dataclass(frozen=True)
class MovingOff:
    """A moving-off field: input ``input_index`` of ``stratum`` changes the distance of ``contact``."""

    stratum: str
    input_index: int
    contact: str
    rate: sp.Expr


class StratifiedSystem:
    """A stratified system built from symbolic contacts and strata.

    Parameters
    ----------
    states, inputs : sequences of sympy.Symbol
    contacts : mapping name -> Contact
    strata : mapping name -> Stratum
    parameters : mapping sympy.Symbol -> float
    name : str
    source : str or None
        The problem file, named in error messages.
    """

    def __init__(
        self,
        states: Sequence[sp.Symbol],
        inputs: Sequence[sp.Symbol],
        contacts: Mapping[str, Contact],
        strata: Mapping[str, Stratum],
        parameters: Mapping[sp.Symbol, float] | None = None,
        name: str = "system",
        source: str | None = None,
    ):
        self.states = tuple(states)
        self.inputs = tuple(inputs)
        self.contacts = dict(contacts)
        self.strata = dict(strata)
        self.parameters = dict(parameters or {})
        self.name = name
        self.source = source
        if not self.strata:
            raise ModelError(f"{self._where(None)}no strata declared")

    # ------------------------------------------------------------------ helpers
    def _where(self, line: int | None) -> str:
        src = self.source or self.name
        return f"{src}:{line}: " if line else f"{src}: "

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._names("_state_names", self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return self._names("_input_names", self.inputs)

    def _names(self, slot: str, symbols: tuple) -> tuple[str, ...]:
        """``str`` of each symbol, printed once per tuple of symbols (SymPy's printer costs
        microseconds a name, and planning asks for the names on every segment)."""
        kept = self.__dict__.get(slot)
        if kept is None or kept[0] is not symbols:
            kept = (symbols, tuple(str(s) for s in symbols))
            self.__dict__[slot] = kept
        return kept[1]

    @property
    def n(self) -> int:
        return len(self.states)

    def substituted(self, expr):
        return expr.subs(self.parameters) if self.parameters else expr

    # ------------------------------------------------------------------ symbolic memos and cache
    def _memo(self, table: str) -> dict:
        """Memo table ``table`` (one of :data:`SYMBOLIC_MEMOS`), created on first use."""
        memos = self.__dict__.setdefault("_symbolic_memos", {})
        return memos.setdefault(table, {})

    def memoised(self, table: str, key: Hashable, build: Callable[[], T]) -> T:
        """The value of ``key`` in memo table ``table`` (one of :data:`SYMBOLIC_MEMOS`), built once.

        Parameters
        ----------
        table : str
            The memo table; a build is counted under this kind (:func:`stratopt.cache.note_build`),
            so that :func:`stratopt.cache.persist_model` stores the new entry.
        key : hashable
            What the value depends on besides the model (a stratum, an order, ...).
        build : callable
            Builds the value (deterministic, picklable) when the table has none for ``key``.

        Returns
        -------
        object
            The memoised value (the same object on every call).
        """
        memo = self._memo(table)
        if key not in memo:
            note_build(table)
            memo[key] = build()
        return memo[key]

    def fingerprint(self) -> str:
        """Canonical text of everything the symbolic artefacts depend on.

        SymPy ``srepr`` (exact, with assumptions) of the states, inputs, contact levels and every
        stratum's dynamics, the parameter values (``repr`` of the floats, exact), the contact labels
        and surfaces, the name and the source (both appear in compiled-function names and messages).
        Two systems with the same fingerprint build identical artefacts.
        """
        parts = [
            f"class={type(self).__module__}.{type(self).__qualname__}",
            f"name={self.name!r}",
            f"source={self.source!r}",
            f"states={sp.srepr(self.states)}",
            f"inputs={sp.srepr(self.inputs)}",
        ]
        for sym, value in sorted(self.parameters.items(), key=lambda kv: sp.srepr(kv[0])):
            parts.append(f"parameter {sp.srepr(sym)}={float(value)!r}")
        for name, c in self.contacts.items():
            parts.append(
                f"contact {name!r} level={sp.srepr(c.level)} label={c.label!r} "
                f"surface={c.surface!r}"
            )
        for name, st in self.strata.items():
            parts.append(
                f"stratum {name!r} contacts={sorted(st.contacts)!r} "
                f"dynamics={sp.srepr(st.dynamics)}"
            )
        return "\n".join(parts)

    def symbolic_state(self) -> dict:
        """Picklable copy of the memo tables (bottom systems with their brackets, Hall bases,
        formal ODEs, kernel bases and compiled CasADi functions; moving-off fields; flows)."""
        memos = self.__dict__.get("_symbolic_memos", {})
        return {table: dict(memos.get(table, {})) for table in SYMBOLIC_MEMOS}

    def load_symbolic_state(self, state: dict) -> None:
        """Fill the memo tables from :meth:`symbolic_state` of a system with the same fingerprint.

        Entries already built in this process are kept (they are equal by construction).
        """
        for table in SYMBOLIC_MEMOS:
            memo = self._memo(table)
            for key, value in state.get(table, {}).items():
                memo.setdefault(key, value)

    def stratum_flow(self, stratum: str) -> StratumFlow:
        """Compiled RK4 flow of a stratum's dynamics (parameters substituted), built once."""
        memo = self._memo("flow")
        if stratum not in memo:
            note_build("flow")
            memo[stratum] = StratumFlow(
                f"{self.name}_{stratum}",
                self.states,
                self.inputs,
                self.substituted(self.strata[stratum].dynamics),
            )
        return memo[stratum]

    def level_gradient(self, contact: str) -> sp.Matrix:
        """Row vector ``dphi_c``."""
        return sp.Matrix([self.contacts[contact].level]).jacobian(sp.Matrix(self.states))

    def restriction(self, contact_names: Sequence[str]) -> dict[sp.Symbol, sp.Expr]:
        """Substitution that puts a point on the stratum of ``contact_names``.

        Each level function ``phi = a(x) s + b(x)`` linear in some state ``s`` (``a`` free of ``s``)
        is solved for it, ``s -> -b/a`` (``h1 = 0`` gives ``h1 -> 0``). The coefficient ``a`` is
        simplified first: after earlier substitutions it can vanish identically without being
        structurally zero (trigonometric levels such as ``cos(th) (x - x_o) + sin(th) (y - y_o)``
        give ``a = cos(th) tan(th) - sin(th)``), and solving for such a state divides by zero.
        A solution that is not finite (``zoo``, ``nan``) is never used. Earlier values are updated
        with each new one, so no value contains a solved state. Contacts whose level is not linear
        in any free state are left alone (checked numerically).
        """
        subs: dict[sp.Symbol, sp.Expr] = {}
        for c in sorted(contact_names):
            level = self.contacts[c].level.subs(subs)
            for s in self.states:
                if s in subs or not level.has(s):
                    continue
                if sp.diff(level, s, 2) != 0:
                    continue
                coefficient = simplify_bounded(sp.diff(level, s))
                if coefficient == 0:
                    continue
                value = -level.subs(s, 0) / coefficient
                if any(value.has(bad) for bad in _NON_FINITE):
                    continue
                # keep the substitution explicit: earlier values may contain the state just solved
                subs = {k: v.subs(s, value) for k, v in subs.items()}
                subs[s] = value
                break
        return subs

    # ------------------------------------------------------------------ structure
    def is_below(self, lower: str, upper: str) -> bool:
        """True when stratum ``lower`` is a proper substratum of ``upper`` (more contacts)."""
        return self.strata[upper].contacts < self.strata[lower].contacts

    def strata_above(self, bottom: str) -> list[str]:
        """Strata containing ``bottom`` (itself first, then by decreasing number of contacts)."""
        b = self.strata[bottom].contacts
        above = [s for s, st in self.strata.items() if st.contacts <= b]
        return sorted(above, key=lambda s: (-len(self.strata[s].contacts), s))

    def stratum_of_contacts(self, contacts: frozenset[str]) -> str | None:
        for name, st in self.strata.items():
            if st.contacts == contacts:
                return name
        return None

    @property
    def _level_function(self) -> ca.Function:
        """Compiled ``x -> phi(x)`` (the contacts' levels, in declaration order), built once."""
        memo = self._memo("levels")
        if "phi" not in memo:
            note_build("levels")
            names = list(self.contacts)
            if not names:
                memo["phi"] = ca.Function("levels", [ca.SX.sym("x", self.n)], [ca.SX(0, 1)])
            else:
                exprs = sp.Matrix([self.substituted(self.contacts[c].level) for c in names])
                memo["phi"] = casadi_function(
                    f"{self.name}_levels", [self.states], [exprs], ["x"], ["phi"]
                )
        return memo["phi"]

    @cached_property
    def levels_numpy(self) -> Callable[..., list]:
        """``phi(*x) -> [phi_c, ...]`` (declaration order) in NumPy, independent of CasADi.

        Built once per system (:func:`stratopt.systems.compile.to_numpy`); used by the
        re-simulation, on one state or on arrays of samples.
        """
        return to_numpy([self.substituted(c.level) for c in self.contacts.values()], self.states)

    @cached_property
    def dynamics_numpy(self) -> dict[str, Callable[..., list]]:
        """Per stratum ``f_S(*x, *u) -> [x'_1, ..., x'_n]`` in NumPy, independent of CasADi.

        Each stratum is compiled (:func:`stratopt.systems.compile.to_numpy`) on its first use
        and kept (a plan visits few of the ``(m + 1)^n`` strata of a three-finger regrasp); used
        by the re-simulation and the timing check, on one state or on arrays of samples.
        """
        args = [*self.states, *self.inputs]
        return OnDemand(
            {
                name: (lambda st=st: to_numpy(list(self.substituted(st.dynamics)), args))
                for name, st in self.strata.items()
            }
        )

    @cached_property
    def accelerations_numpy(self) -> dict[str, Callable[..., list]]:
        """Per stratum ``a_S(*x, *u, *du) -> [x''_1, ..., x''_n]`` in NumPy.

        Along ``x' = f_S(x, u)`` with ``f_S`` linear in ``u`` (driftless),
        ``x'' = (d f_S / d x)(x, u) f_S(x, u) + f_S(x, du/dt)``; compiled per stratum on first use
        (:meth:`dynamics_numpy`'s compiler), for the state accelerations of a sampled motion.
        """
        rates = [sp.Dummy(f"d{u}") for u in self.inputs]
        args = [*self.states, *self.inputs, *rates]

        def build(st: Stratum) -> Callable[..., list]:
            f = sp.Matrix(self.substituted(st.dynamics))
            along = f.jacobian(sp.Matrix(self.states)) * f
            push = f.subs(dict(zip(self.inputs, rates, strict=True)), simultaneous=True)
            return to_numpy(list(along + push), args)

        return OnDemand({name: (lambda st=st: build(st)) for name, st in self.strata.items()})

    def levels(self, x: np.ndarray) -> dict[str, float]:
        """``{contact: phi_c(x)}``."""
        if not self.contacts:
            return {}
        vals = np.array(self._level_function(np.asarray(x, dtype=float))).ravel()
        return dict(zip(self.contacts, vals, strict=True))

    def contacts_at(self, x: np.ndarray, tol: float = CONTACT_TOLERANCE) -> frozenset[str]:
        return frozenset(c for c, v in self.levels(x).items() if abs(v) <= tol)

    def bottom_stratum(self, x: np.ndarray, tol: float = CONTACT_TOLERANCE) -> str:
        """Lowest-dimensional declared stratum containing x.

        That is the declared stratum with the largest contact set among those whose contacts all hold
        at x. Raises ModelError if no declared stratum contains x.
        """
        holding = self.contacts_at(x, tol)
        candidates = [s for s, st in self.strata.items() if st.contacts <= holding]
        if not candidates:
            raise ModelError(
                f"{self._where(None)}no declared stratum contains x = "
                f"{np.round(np.asarray(x, dtype=float), 6).tolist()} (contacts holding: "
                f"{sorted(holding) or 'none'})"
            )
        return max(candidates, key=lambda s: (len(self.strata[s].contacts), s))

    # ------------------------------------------------------------------ fields
    def moving_off(self, stratum: str) -> list[MovingOff]:
        """Moving-off fields of a stratum: inputs that change the distance of a free contact."""
        memo = self._memo("moving_off")
        if stratum not in memo:
            note_build("moving_off")
            memo[stratum] = self._moving_off(stratum)
        return list(memo[stratum])

    def _moving_off(self, stratum: str) -> list[MovingOff]:
        st = self.strata[stratum]
        out = []
        for j, g in enumerate(st.input_fields):
            for c in self.contacts:
                rate = simplify_bounded((self.level_gradient(c) * g)[0])
                if (
                    rate != 0
                    and not within_simplify_budget(rate)
                    and is_zero_field(sp.Matrix([rate]), self.states, self.parameters)
                ):
                    rate = sp.Integer(0)
                if rate != 0 and c not in st.contacts:
                    out.append(MovingOff(stratum, j, c, rate))
        return out

    def moving_on(self, stratum: str) -> list[int]:
        """Inputs of a stratum whose fields are nonzero and keep every contact distance."""
        off = {mo.input_index for mo in self.moving_off(stratum)}
        return [j for j in self.strata[stratum].active_inputs() if j not in off]

    def validate(self) -> list[str]:
        """Check the model; raise ModelError on inconsistencies, return warnings.

        Errors: a stratum whose dynamics leave its own level set (``dphi_c f_I != 0`` on ``S_I`` for a
        contact ``c`` in ``I``). Warnings: a contact no stratum uses, an input that acts nowhere.
        Only a successful validation is memoised (an inconsistent model raises every time).
        """
        memo = self._memo("validate")
        if "warnings" not in memo:
            note_build("validate")
            memo["warnings"] = self._validate()
        return list(memo["warnings"])

    def _validate(self) -> list[str]:
        warnings: list[str] = []
        for name, st in self.strata.items():
            subs = self.restriction(sorted(st.contacts))
            for c in sorted(st.contacts):
                grad = self.level_gradient(c)
                for j, g in enumerate(st.input_fields):
                    rate = (grad * g)[0].subs(subs)
                    if not is_zero_field(sp.Matrix([rate]), self.states, self.parameters):
                        raise ModelError(
                            f"{self._where(st.line)}strata.{name}.dynamics: input "
                            f"{self.inputs[j]} changes the level of contact {c} "
                            f"(dphi_{c}/dt = {simplify_bounded(rate)} * {self.inputs[j]}), so the "
                            f"dynamics leave the stratum; a field that breaks contact {c} belongs "
                            f"to a stratum without {c}"
                        )
        used = set().union(*(st.contacts for st in self.strata.values()))
        for c in self.contacts:
            if c not in used:
                warnings.append(f"{self._where(None)}contacts.{c}: contact is used by no stratum")
        for j, u in enumerate(self.inputs):
            if not any(j in st.active_inputs() for st in self.strata.values()):
                warnings.append(f"{self._where(None)}inputs.{u}: input acts in no stratum")
        return warnings

    # ------------------------------------------------------------------ bottom system
    def bottom_generators(self, bottom: str, relative: bool = False) -> list[BottomGenerator]:
        """Generators of the bottom stratified system at stratum ``bottom``.

        Every moving-on field of every stratum above ``bottom`` (itself included), restricted to
        ``bottom``; fields equal up to sign are merged into one generator with several realisations.
        With ``relative``, a field of a stratum ``S_J`` above ``S_I = bottom`` is moving-on when
        it keeps the levels of the bottom's own contacts, ``dphi_c g = 0`` on ``S_I`` for
        ``c in I`` (:meth:`relative_moving_on`): the restricted field is then tangent to
        ``S_I``; a contact outside ``I`` does not bear on it (a free tip moved along the ground
        changes its distance to a slope's line elsewhere).
        """
        key = (bottom, "relative") if relative else bottom
        memo = self._memo("bottom_generators")
        if key not in memo:
            note_build("bottom_generators")
            memo[key] = self._bottom_generators(bottom, relative)
        return list(memo[key])

    def relative_moving_on(self, stratum: str, bottom: str) -> list[int]:
        """Inputs of ``stratum`` (above ``bottom``) whose nonzero fields keep the level of every
        contact of ``bottom`` on ``bottom``; :meth:`moving_on` is the stricter set keeping every
        contact's level."""
        subs = self.restriction(sorted(self.strata[bottom].contacts))
        st = self.strata[stratum]
        grads = {c: self.level_gradient(c) for c in self.strata[bottom].contacts - st.contacts}
        return [
            j
            for j in st.active_inputs()
            if all(
                is_zero_field(
                    sp.Matrix([(grads[c] * st.input_fields[j])[0].subs(subs)]),
                    self.states,
                    self.parameters,
                )
                for c in sorted(self.strata[bottom].contacts - st.contacts)
            )
        ]

    def _bottom_generators(self, bottom: str, relative: bool = False) -> list[BottomGenerator]:
        subs = self.restriction(sorted(self.strata[bottom].contacts))
        gens: list[BottomGenerator] = []
        for sname in self.strata_above(bottom):
            st = self.strata[sname]
            on = self.relative_moving_on(sname, bottom) if relative else self.moving_on(sname)
            for j in on:
                g = st.input_fields[j].subs(subs).applyfunc(sp.expand)
                if is_zero_field(g, self.states, self.parameters):
                    continue
                for gen in gens:
                    if is_zero_field(gen.field - g, self.states, self.parameters):
                        gen.realisations.append(Realisation(sname, j, 1.0))
                        break
                    if is_zero_field(gen.field + g, self.states, self.parameters):
                        gen.realisations.append(Realisation(sname, j, -1.0))
                        break
                else:
                    gens.append(
                        BottomGenerator(
                            f"{sname}:{self.inputs[j]}", g, [Realisation(sname, j, 1.0)]
                        )
                    )
        return gens

    def bottom_system(
        self, bottom: str, relative: bool = False
    ) -> tuple[DriftlessSystem, list[BottomGenerator]]:
        """The bottom stratified system as a :class:`DriftlessSystem`, with its generators
        (``relative``: :meth:`bottom_generators`).

        Built once per bottom stratum: the same object (with its memoised brackets, Hall bases,
        formal ODEs and compiled functions) is returned on every call.
        """
        key = (bottom, "relative") if relative else bottom
        memo = self._memo("bottom_system")
        if key not in memo:
            memo[key] = self._bottom_system(bottom, relative)
        return memo[key], self.bottom_generators(bottom, relative)

    def _bottom_system(self, bottom: str, relative: bool = False) -> DriftlessSystem:
        gens = self.bottom_generators(bottom, relative)
        if not gens:
            raise ModelError(f"{self._where(None)}stratum {bottom}: no moving-on field acts there")
        system = DriftlessSystem(
            self.states,
            [g.field for g in gens],
            [g.name for g in gens],
            self.parameters,
            name=f"{self.name}_{bottom}" + ("_relative" if relative else ""),
        )
        return system

    def stratum_system(self, stratum: str) -> DriftlessSystem:
        """The driftless system of one stratum's own nonzero fields (moving-off ones included).

        A new object on every call (see :meth:`closure_system` for the memoised one).
        """
        st = self.strata[stratum]
        active = st.active_inputs()
        return DriftlessSystem(
            self.states,
            [st.input_fields[j] for j in active],
            [f"{stratum}:{self.inputs[j]}" for j in active],
            self.parameters,
            name=f"{self.name}_{stratum}_own",
        )

    def closure_system(self, stratum: str) -> DriftlessSystem:
        """:meth:`stratum_system` of ``stratum``, built once and kept in the symbolic state.

        Its brackets and compiled functions (the closure of the stratum's distribution, used by
        the Theorem 1 test) are saved with the model by :func:`stratopt.cache.persist_model`.
        """
        return self.memoised("closure_system", stratum, lambda: self.stratum_system(stratum))

    def _gradient_function(self, stratum: str) -> ca.Function | None:
        """Compiled ``x -> dphi_I(x)`` (rows: the stratum's contacts, sorted), cached."""
        cache = self._memo("gradient")
        if stratum not in cache:
            note_build("gradient")
            cs = sorted(self.strata[stratum].contacts)
            if not cs:
                cache[stratum] = None
            else:
                grads = sp.Matrix.vstack(*[self.substituted(self.level_gradient(c)) for c in cs])
                cache[stratum] = casadi_function(
                    f"{self.name}_{stratum}_dphi", [self.states], [grads], ["x"], ["dphi"]
                )
        return cache[stratum]

    def tangent_space(self, stratum: str, x: np.ndarray) -> np.ndarray:
        """Orthonormal basis (columns) of the tangent space of a stratum at x: ``ker dphi_I``."""
        fn = self._gradient_function(stratum)
        if fn is None:
            return np.eye(self.n)
        g = np.array(fn(np.asarray(x, dtype=float)), dtype=float)
        _, s, vt = np.linalg.svd(g)
        r = int(np.sum(s > TANGENT_RANK_TOLERANCE * max(1.0, s[0])))
        return vt[r:].T

    # ------------------------------------------------------------------ nested sequences
    def nested_sequences(self, bottom: str) -> list[list[str]]:
        """All maximal chains ``bottom = S_p ⊂ ... ⊂ S_0`` of declared strata, bottom first."""
        chains: list[list[str]] = []

        def extend(chain: list[str]) -> None:
            last = chain[-1]
            ups = [
                s
                for s in self.strata
                if self.strata[s].contacts < self.strata[last].contacts
                and not any(
                    self.strata[s].contacts < self.strata[t].contacts < self.strata[last].contacts
                    for t in self.strata
                )
            ]
            if not ups:
                chains.append(chain)
            for s in sorted(ups):
                extend([*chain, s])

        extend([bottom])
        return chains

    def contact_pairs(self) -> list[tuple[str, str]]:
        return list(combinations(self.contacts, 2))


def cached_system_from_spec(spec) -> tuple[StratifiedSystem, list[str]]:
    """The validated system of a loaded problem, its symbolic state loaded from the disk cache.

    What :func:`stratopt.pipeline.build_system` does, without importing the planning layers
    (``stratopt check`` needs none of them).

    Parameters
    ----------
    spec : stratopt.config.ProblemSpec
        The loaded problem.

    Returns
    -------
    system : StratifiedSystem
        The system, attached to the cache (:func:`stratopt.cache.attach_model`): store what it
        builds with :func:`stratopt.cache.persist_model`.
    warnings : list of str
        The loader's warnings (with lines), else the model's own.

    Raises
    ------
    ModelError
        When a stratum's dynamics leave its own level set.
    """
    system = stratified_system_from_spec(spec)
    attach_model(system)
    model_warnings = system.validate()
    spec_warnings = list(getattr(spec, "warnings", ()))
    return system, spec_warnings if spec_warnings else model_warnings


def stratified_system_from_spec(spec) -> StratifiedSystem:
    """Build a :class:`StratifiedSystem` from a loaded :class:`stratopt.config.ProblemSpec`."""
    u = list(spec.inputs)
    contacts = {
        name: Contact(name, c.level, getattr(c, "label", None), getattr(c, "surface", None))
        for name, c in spec.contacts.items()
    }
    strata = {}
    for name, st in spec.strata.items():
        f = sp.Matrix(list(st.dynamics))
        # element by element: Matrix.diff would import SymPy's array-expression machinery
        # (sympy.tensor.array.expressions, sympy.combinatorics), about 0.3 s of every run
        fields = [f.applyfunc(lambda e, uj=uj: sp.expand(sp.diff(e, uj))) for uj in u]
        strata[name] = Stratum(
            name,
            frozenset(st.contacts),
            f,
            fields,
            getattr(st, "line", None),
            getattr(st, "description", None),
        )
    params = dict(
        zip(
            spec.parameter_symbols,
            [spec.parameters[str(p)] for p in spec.parameter_symbols],
            strict=True,
        )
    )
    return StratifiedSystem(
        spec.states,
        spec.inputs,
        contacts,
        strata,
        params,
        name=spec.name,
        source=str(spec.path) if spec.path else spec.name,
    )
