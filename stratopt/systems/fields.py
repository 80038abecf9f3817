"""Vector fields as SymPy column matrices: Lie brackets, zero tests, pretty strings.

Convention (MATH.md section 1): ``[f, g](x) = Dg(x) f(x) - Df(x) g(x)``, which equals the operator
commutator ``fg - gf`` of the fields acting as derivations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import sympy as sp
from sympy.functions.elementary.hyperbolic import HyperbolicFunction

from stratopt.errors import ModelError

ZERO_TEST_POINTS = 4
"""Random points at which a field is evaluated before a symbolic zero test."""
ZERO_TEST_TOLERANCE = 1e-10
"""Absolute size under which a numerically evaluated component counts as zero."""
_ZERO_TEST_SEED = 20261213
SIMPLIFY_MAX_OPS = 24
"""Largest operation count (:func:`sympy.count_ops`) of an expression that is simplified
symbolically. SymPy's ``simplify`` grows much faster than the expression: measured on the
2-core machine, a bracket of ``w*sin(sin(sin(x)))`` with 39 operations takes 3.6 s, with 74
operations 8.4 s and with 125 operations 48 s. The bundled problems stay under 20 operations
(the kinematic car at order 5), so their simplified forms are unchanged by the budget. A larger
expression is kept in the expanded form it already has (:func:`lie_bracket` expands), and its zero
test is numerical (:data:`IDENTITY_TEST_POINTS`)."""
MAX_BRACKET_NODES = 4000
"""Largest expression tree (nodes) of one component of a bracket field. Brackets of nested
functions grow geometrically with the order (``w*sin(x)`` nested 8 deep: 457 nodes at order 3,
2193 at order 4, 9423 at order 5 and 31291 at order 6, which took 22 s to build and much more to
compile); the bundled problems stay under 40 nodes up to order 6. A larger bracket is refused
(:class:`~stratopt.errors.LimitError`) with its name and the order."""
MAX_BRACKET_WORK = 10_000
"""Largest product of the sizes (nodes over all components) of the two fields of a bracket, checked
before it is built: ``Dg f - Df g`` multiplies every derivative of one by the other, so the
product predicts the work (``w*sin(x)`` nested 8 deep: 423 at degree 3, 4113 at degree 4, 19737
at degree 5, whose build took 3.5 s and is refused); the bundled problems stay under 400."""
SIMPLIFY_MAX_FUNCTION_DEPTH = 2
"""Deepest nesting of functions (``sin(cos(x))`` is 2) in an expression that is simplified
symbolically: the trigonometric passes of ``simplify`` grow with the nesting (``w*sin(x)`` nested
8 deep has 9 operations and takes 2.1 s, and a bracket of it 8 s per component). The bundled
problems nest at most 1 deep."""
SIMPLIFY_FLOAT_RANGE = (1e-12, 1e12)
"""Magnitudes of the floats in an expression that is simplified symbolically. SymPy's polynomial
algorithms turn a float into an exact rational, so ``sin(1e-300)`` (the float 1e-300) becomes a
300-digit denominator, and the factorisation of a bracket of ``exp(x) + atan(x)`` and
``exp(y)`` with it took 8 s (found by the fuzz run); such an expression keeps its expanded form."""
SIMPLIFY_MAX_NODES = 400
"""Largest expression tree (nodes) of an expression that is simplified symbolically; the walk of
:func:`within_simplify_budget` stops there, before counting operations."""
IDENTITY_TEST_POINTS = 32
"""Random points at which an expression over :data:`SIMPLIFY_MAX_OPS` must vanish (relative to
its scale, :data:`IDENTITY_TEST_TOLERANCE`) to count as identically zero. An analytic function that
is not identically zero vanishes only on a set of measure zero, so a nonzero one passes with
probability zero; the points are seeded, so the decision is deterministic."""
IDENTITY_TEST_TOLERANCE = 1e-9
"""Relative size (to the largest term evaluated) under which a value counts as zero in the
numerical identity test."""


def lie_bracket(f: sp.Matrix, g: sp.Matrix, states: Sequence[sp.Symbol]) -> sp.Matrix:
    """Return ``[f, g] = Dg f - Df g`` (MATH.md sign convention)."""
    x = sp.Matrix(states)
    out = g.jacobian(x) * f - f.jacobian(x) * g
    return out.applyfunc(sp.expand)


def count_nodes(expr: sp.Basic, limit: int) -> int:
    """Nodes of the expression tree of ``expr``, counted up to ``limit + 1`` (the walk stops
    there, so the count is bounded work)."""
    nodes = 0
    stack: list[sp.Basic] = [expr]
    while stack and nodes <= limit:
        node = stack.pop()
        nodes += 1
        stack.extend(node.args)
    return nodes


def within_simplify_budget(expr: sp.Expr) -> bool:
    """True when ``expr`` is cheap to simplify: at most :data:`SIMPLIFY_MAX_NODES` nodes, functions
    nested at most :data:`SIMPLIFY_MAX_FUNCTION_DEPTH` deep, at most :data:`SIMPLIFY_MAX_OPS`
    operations and every float within :data:`SIMPLIFY_FLOAT_RANGE` in magnitude. The walk stops
    at the first limit exceeded, so the test itself is bounded."""
    nodes = 0
    stack: list[tuple[sp.Basic, int]] = [(expr, 0)]
    low, high = SIMPLIFY_FLOAT_RANGE
    while stack:
        node, depth = stack.pop()
        nodes += 1
        if nodes > SIMPLIFY_MAX_NODES:
            return False
        if node.is_Float and node != 0 and not low <= abs(float(node)) <= high:
            return False
        if isinstance(node, sp.Function):
            depth += 1
            if depth > SIMPLIFY_MAX_FUNCTION_DEPTH:
                return False
        stack.extend((arg, depth) for arg in node.args)
    return bool(sp.count_ops(expr) <= SIMPLIFY_MAX_OPS)


def simplify_bounded(expr: sp.Expr) -> sp.Expr:
    """:func:`sympy.simplify` of ``expr`` when it is within :data:`SIMPLIFY_MAX_OPS` operations;
    otherwise ``expr`` unchanged (its work would be unbounded; see the constant)."""
    if expr == 0 or not within_simplify_budget(expr):
        return expr
    return sp.simplify(expr)


def simplify_component(e: sp.Expr) -> sp.Expr:
    """``factor(trigsimp(simplify(e)))``, each step only where its work is bounded.

    A component over :data:`SIMPLIFY_MAX_OPS` operations is kept as it is. A component with a
    hyperbolic function gets only :func:`sympy.cancel` (a rational function of its generators,
    ``tanh(1 - x)`` one of them): ``simplify`` and ``trigsimp`` rewrite hyperbolic functions as
    circular ones and factor every intermediate over an extension field, which took minutes on a
    bracket of ``tanh(1 - x)`` and ``x/y``. Otherwise ``trigsimp`` runs only on a result with
    circular functions, and ``factor`` only on a result still within the budget.
    """
    if e == 0 or not within_simplify_budget(e):
        return e
    if e.has(HyperbolicFunction):
        return sp.cancel(e)
    out = sp.simplify(e)
    if out.has(sp.sin, sp.cos, sp.tan) and within_simplify_budget(out):
        out = sp.trigsimp(out)
    return sp.factor(out) if within_simplify_budget(out) else out


def simplify_field(f: sp.Matrix) -> sp.Matrix:
    """Simplify every component (:func:`simplify_component`), for printing and zero tests."""
    return f.applyfunc(simplify_component)


def _numeric_function(states: Sequence[sp.Symbol], expr, what: str):
    """``sympy.lambdify`` of ``expr`` (NumPy), or :class:`~stratopt.errors.ModelError` naming
    ``what`` when NumPy has no value for a node of it (``zoo``, an unevaluated integral, ...)."""
    try:
        return sp.lambdify(list(states), expr, modules="numpy")
    except (KeyError, NameError, TypeError, NotImplementedError) as exc:
        raise ModelError(f"{what} cannot be evaluated numerically ({exc}): {expr}") from None


def _values_at(func, point: np.ndarray, dtype: type, what: str) -> np.ndarray:
    """``func(*point)`` as a NumPy array of ``dtype``, or :class:`~stratopt.errors.ModelError`
    when the value is not a number (a SymPy object NumPy could not reduce; found by the fuzzer)."""
    try:
        with np.errstate(all="ignore"):
            return np.asarray(func(*point), dtype=dtype)
    except (TypeError, ValueError, NameError, ZeroDivisionError, OverflowError) as exc:
        raise ModelError(f"{what} cannot be evaluated numerically ({exc})") from None


def vanishes_numerically(expr: sp.Expr, states: Sequence[sp.Symbol]) -> bool:
    """The numerical identity test of an expression too large to simplify: zero (relative to the
    size of its terms) at :data:`IDENTITY_TEST_POINTS` seeded random points where it is finite.

    An expression with ``DiracDelta`` (the derivative of ``abs``), or an unevaluated derivative,
    is not a smooth function that vanishes: False (NumPy has no value for it)."""
    if expr.has(sp.DiracDelta, sp.Derivative, sp.Subs):
        return False
    rng = np.random.default_rng(_ZERO_TEST_SEED + 1)
    terms = sp.Add.make_args(sp.expand(expr))
    func = _numeric_function(states, list(terms), "an expression")
    finite = 0
    for _ in range(IDENTITY_TEST_POINTS):
        point = rng.uniform(-0.7, 0.7, size=len(states))
        values = _values_at(func, point, complex, f"the expression {expr}")
        if not np.all(np.isfinite(values)):
            continue
        finite += 1
        scale = max(1.0, float(np.max(np.abs(values))))
        if abs(values.sum()) > IDENTITY_TEST_TOLERANCE * scale:
            return False
    return finite > 0


def is_zero_field(
    f: sp.Matrix,
    states: Sequence[sp.Symbol],
    substitutions: dict[sp.Symbol, float] | None = None,
) -> bool:
    """Decide whether ``f`` vanishes identically.

    The field is first evaluated at a few random points (a nonzero value proves it nonzero); if it
    vanishes there, the decision is confirmed symbolically with :func:`sympy.simplify` when a
    component is within :data:`SIMPLIFY_MAX_OPS` operations and has no hyperbolic function (see
    :func:`simplify_component`), and by the numerical identity test at
    :data:`IDENTITY_TEST_POINTS` points otherwise (bounded work).
    """
    subs = dict(substitutions or {})
    fs = f.subs(subs) if subs else f
    if all(c == 0 for c in fs):
        return True
    rng = np.random.default_rng(_ZERO_TEST_SEED)
    func = _numeric_function(states, fs, "a field")
    for _ in range(ZERO_TEST_POINTS):
        point = rng.uniform(-0.7, 0.7, size=len(states))
        value = _values_at(func, point, complex, f"the field {list(fs)}")
        if np.any(value.imag != 0):  # a complex value: not a real zero there, no decision
            continue
        value = value.real
        if np.all(np.isfinite(value)) and np.max(np.abs(value)) > ZERO_TEST_TOLERANCE:
            return False
    return all(
        sp.simplify(c) == 0
        if within_simplify_budget(c) and not c.has(HyperbolicFunction)
        else vanishes_numerically(c, states)
        for c in fs
    )


def format_field(f: sp.Matrix, states: Sequence[sp.Symbol]) -> str:
    """``(cos(th), sin(th), 0)`` style string of a field, simplified."""
    comps = [sp.sstr(c) for c in simplify_field(f)]
    return "(" + ", ".join(comps) + ")"


def format_as_derivation(f: sp.Matrix, states: Sequence[sp.Symbol]) -> str:
    """``cos(th)*d/dx + sin(th)*d/dy`` style string of a field, simplified."""
    terms = []
    for c, s in zip(simplify_field(f), states, strict=True):
        if c == 0:
            continue
        if c == 1:
            terms.append(f"d/d{s}")
        elif c == -1:
            terms.append(f"-d/d{s}")
        else:
            terms.append(f"({sp.sstr(c)})*d/d{s}")
    return " + ".join(terms) if terms else "0"
