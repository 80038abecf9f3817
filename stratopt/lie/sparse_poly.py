"""Small sparse multivariate polynomials with exact rational coefficients.

A polynomial in ``n`` variables is a ``dict`` mapping an exponent tuple of length ``n`` to a nonzero
:class:`fractions.Fraction`. These are the work horse of :mod:`stratopt.lie.formal_ode`, much faster
than SymPy for the repeated products and sums needed there; conversion to SymPy and CasADi is done
once at the end.
"""

from __future__ import annotations

from fractions import Fraction

__all__ = [
    "Poly",
    "poly_add_into",
    "poly_constant",
    "poly_mul",
    "poly_scale",
    "poly_shift",
]

Monomial = tuple[int, ...]
Poly = dict[Monomial, Fraction]


def poly_constant(c: Fraction | int, nvars: int) -> Poly:
    """The constant polynomial ``c`` (empty dict for zero)."""
    c = Fraction(c)
    return {(0,) * nvars: c} if c != 0 else {}


def poly_add_into(target: Poly, p: Poly, factor: Fraction | int = 1) -> None:
    """In place: ``target += factor * p`` (zero coefficients removed)."""
    for mono, c in p.items():
        new = target.get(mono, 0) + factor * c
        if new == 0:
            target.pop(mono, None)
        else:
            target[mono] = new


def poly_scale(p: Poly, factor: Fraction | int) -> Poly:
    """``factor * p``."""
    if factor == 0:
        return {}
    return {mono: c * factor for mono, c in p.items()}


def poly_shift(p: Poly, var: int, power: int, factor: Fraction | int = 1) -> Poly:
    """``factor * x_var^power * p`` (multiplication by a monomial in one variable)."""
    if factor == 0:
        return {}
    out: Poly = {}
    for mono, c in p.items():
        lst = list(mono)
        lst[var] += power
        out[tuple(lst)] = c * factor
    return out


def poly_mul(p: Poly, q: Poly) -> Poly:
    """Product ``p q``."""
    out: Poly = {}
    for m1, c1 in p.items():
        for m2, c2 in q.items():
            mono = tuple(a + b for a, b in zip(m1, m2, strict=True))
            new = out.get(mono, 0) + c1 * c2
            if new == 0:
                out.pop(mono, None)
            else:
                out[mono] = new
    return out
