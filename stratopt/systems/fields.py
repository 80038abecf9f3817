"""Vector fields as SymPy column matrices: Lie brackets, zero tests, pretty strings.

Convention (MATH.md section 1): ``[f, g](x) = Dg(x) f(x) - Df(x) g(x)``, which equals the operator
commutator ``fg - gf`` of the fields acting as derivations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import sympy as sp

ZERO_TEST_POINTS = 4
"""Random points at which a field is evaluated before a symbolic zero test."""
ZERO_TEST_TOLERANCE = 1e-10
"""Absolute size under which a numerically evaluated component counts as zero."""
_ZERO_TEST_SEED = 20261213


def lie_bracket(f: sp.Matrix, g: sp.Matrix, states: Sequence[sp.Symbol]) -> sp.Matrix:
    """Return ``[f, g] = Dg f - Df g`` (MATH.md sign convention)."""
    x = sp.Matrix(states)
    out = g.jacobian(x) * f - f.jacobian(x) * g
    return out.applyfunc(sp.expand)


def simplify_field(f: sp.Matrix) -> sp.Matrix:
    """Simplify every component (trigonometric identities included), for printing and zero tests."""
    return f.applyfunc(lambda e: sp.factor(sp.trigsimp(sp.simplify(e))) if e != 0 else e)


def is_zero_field(
    f: sp.Matrix,
    states: Sequence[sp.Symbol],
    substitutions: dict[sp.Symbol, float] | None = None,
) -> bool:
    """Decide whether ``f`` vanishes identically.

    The field is first evaluated at a few random points (a nonzero value proves it nonzero); if it
    vanishes there, the decision is confirmed symbolically with :func:`sympy.simplify`.
    """
    subs = dict(substitutions or {})
    fs = f.subs(subs) if subs else f
    if all(c == 0 for c in fs):
        return True
    rng = np.random.default_rng(_ZERO_TEST_SEED)
    func = sp.lambdify(list(states), fs, modules="numpy")
    for _ in range(ZERO_TEST_POINTS):
        point = rng.uniform(-0.7, 0.7, size=len(states))
        with np.errstate(all="ignore"):
            value = np.asarray(func(*point), dtype=float)
        if np.all(np.isfinite(value)) and np.max(np.abs(value)) > ZERO_TEST_TOLERANCE:
            return False
    return all(sp.simplify(c) == 0 for c in fs)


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
