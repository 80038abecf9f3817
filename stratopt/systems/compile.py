"""Turning SymPy expressions into compiled numeric functions.

Two independent back ends are kept on purpose:

* :func:`to_casadi` walks the SymPy tree and builds CasADi SX (used by the planner, the compiled
  flows and, later, the NLP refinement);
* :func:`to_numpy` uses :func:`sympy.lambdify` with NumPy (used by the independent re-simulation,
  so a bug in one back end cannot hide in a check made with the same back end).

Only expressions built by stratopt itself reach these functions (user text is parsed by
:mod:`stratopt.expr` first), so ``lambdify`` never sees user strings.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp

_UNARY = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
    sp.sinh: ca.sinh,
    sp.cosh: ca.cosh,
    sp.tanh: ca.tanh,
    sp.Abs: ca.fabs,
    sp.sec: lambda a: 1 / ca.cos(a),
    sp.csc: lambda a: 1 / ca.sin(a),
    sp.cot: lambda a: 1 / ca.tan(a),
    sp.sign: ca.sign,
}


def to_casadi(expr: sp.Expr, symbol_map: Mapping[sp.Symbol, ca.SX]) -> ca.SX:
    """Build the CasADi SX expression of a SymPy expression.

    Parameters
    ----------
    expr : sympy.Expr
        Expression in the symbols of ``symbol_map`` (parameters already substituted).
    symbol_map : mapping
        SymPy symbol -> CasADi SX scalar.
    """
    cache: dict[sp.Basic, ca.SX] = {}

    def walk(e: sp.Basic) -> ca.SX:
        if e in cache:
            return cache[e]
        if e.is_Symbol:
            if e not in symbol_map:
                raise ValueError(f"symbol {e} has no CasADi counterpart")
            out = symbol_map[e]
        elif e.is_Number or e in (sp.pi, sp.E):
            out = ca.SX(float(e))
        elif e.is_Add:
            out = walk(e.args[0])
            for a in e.args[1:]:
                out = out + walk(a)
        elif e.is_Mul:
            out = walk(e.args[0])
            for a in e.args[1:]:
                out = out * walk(a)
        elif e.is_Pow:
            base, expo = e.args
            if expo.is_Integer:
                p = int(expo)
                b = walk(base)
                out = ca.constpow(b, p) if p >= 0 else 1 / ca.constpow(b, -p)
            elif expo == sp.Rational(1, 2):
                out = ca.sqrt(walk(base))
            else:
                out = ca.power(walk(base), walk(expo))
        elif e.func in _UNARY:
            out = _UNARY[e.func](walk(e.args[0]))
        elif e.func == sp.atan2:
            out = ca.atan2(walk(e.args[0]), walk(e.args[1]))
        elif isinstance(e, sp.Piecewise):
            out = walk(e.args[-1][0])
            for value, cond in reversed(e.args[:-1]):
                out = ca.if_else(_condition(cond, walk), walk(value), out)
        else:
            raise ValueError(f"cannot compile expression node {e.func.__name__} in {expr}")
        cache[e] = out
        return out

    return walk(sp.sympify(expr))


def _condition(cond: sp.Basic, walk: Callable[[sp.Basic], ca.SX]) -> ca.SX:
    """A Piecewise condition as a CasADi 0/1 expression: comparisons (<, <=, >, >=), ``true``,
    ``false`` and any nesting of ``And``, ``Or`` and ``Not`` (a surface whose domain has
    several inequalities, such as a bounded step, gives an ``And``)."""
    if cond is sp.true:
        return ca.SX(1)
    if cond is sp.false:
        return ca.SX(0)
    if isinstance(cond, sp.And):
        parts = [_condition(c, walk) for c in cond.args]
        return functools.reduce(ca.logic_and, parts)
    if isinstance(cond, sp.Or):
        parts = [_condition(c, walk) for c in cond.args]
        return functools.reduce(ca.logic_or, parts)
    if isinstance(cond, sp.Not):
        return ca.logic_not(_condition(cond.args[0], walk))
    ops = {
        sp.StrictLessThan: lambda a, b: a < b,
        sp.LessThan: lambda a, b: a <= b,
        sp.StrictGreaterThan: lambda a, b: a > b,
        sp.GreaterThan: lambda a, b: a >= b,
    }
    for kind, op in ops.items():
        if isinstance(cond, kind):
            return op(walk(cond.args[0]), walk(cond.args[1]))
    raise ValueError(f"cannot compile condition {cond}")


def casadi_function(
    name: str,
    inputs: Sequence[Sequence[sp.Symbol]],
    outputs: Sequence[sp.Matrix],
    input_names: Sequence[str],
    output_names: Sequence[str],
) -> ca.Function:
    """Compile SymPy matrices into one CasADi function of symbol vectors.

    ``inputs`` is a list of symbol groups (for example states, then inputs); each becomes a dense
    column argument. ``outputs`` are SymPy matrices, returned with their shapes.
    """
    groups = [ca.SX.sym(n, len(g)) for n, g in zip(input_names, inputs, strict=True)]
    symbol_map: dict[sp.Symbol, ca.SX] = {}
    for group, syms in zip(groups, inputs, strict=True):
        for i, s in enumerate(syms):
            symbol_map[s] = group[i]
    outs = []
    for mat in outputs:
        mat = sp.Matrix(mat)
        rows = [
            [to_casadi(mat[i, j], symbol_map) for j in range(mat.shape[1])]
            for i in range(mat.shape[0])
        ]
        outs.append(ca.blockcat(rows) if rows and rows[0] else ca.SX(*mat.shape))
    return ca.Function(casadi_name(name), groups, outs, list(input_names), list(output_names))


def to_numpy(exprs: Sequence[sp.Expr], symbols: Sequence[sp.Symbol]) -> Callable[..., list]:
    """NumPy function ``f(*values) -> [e_1, ..., e_k]`` of SymPy expressions (independent of CasADi).

    The values are floats (one point: the components are floats) or arrays of samples (the
    components are arrays, except those that do not depend on the values, which stay scalars:
    the caller broadcasts them).
    """
    return sp.lambdify(list(symbols), list(exprs), modules="numpy", cse=True)


def casadi_name(text: str) -> str:
    """``text`` as the name of a CasADi function, which must be an identifier: every run of
    characters other than letters and digits becomes one ``_``, and ``m_`` is put in front of a
    name that does not start with a letter (``top-001_S1`` -> ``top_001_S1``, ``3d-walker`` ->
    ``m_3d_walker``). System and stratum names come from run and problem names, which may hold
    hyphens and dots."""
    safe = re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")
    return safe if safe[:1].isalpha() else f"m_{safe}"


class BufferedFunction:
    """Repeated numeric evaluation of a CasADi :class:`~casadi.Function` without call overhead.

    ``f(*args)`` returns the function's first output as a flat float ndarray, bit for bit what
    ``np.asarray(function(*args)).ravel()`` returns: the evaluation is the same CasADi virtual
    machine, reached through :meth:`casadi.Function.buffer` (the arguments are copied into fixed
    arrays the buffer reads, the output is copied out of the array it writes). The Python call
    of a ``Function`` converts every argument to a ``DM`` and the result back, which costs more
    than the evaluation of a small function (about 50 microseconds against a few).

    Every input and output must be dense (``nnz == numel``); the arrays are the object's own,
    so an instance is not thread-safe and cannot be pickled (build one where it is used).

    Raises
    ------
    ValueError
        A sparse input or output.
    """

    def __init__(self, function: ca.Function) -> None:
        for kind, count, nnz, numel in (
            ("input", function.n_in(), function.nnz_in, function.numel_in),
            ("output", function.n_out(), function.nnz_out, function.numel_out),
        ):
            for i in range(count):
                if nnz(i) != numel(i):
                    raise ValueError(
                        f"BufferedFunction: {kind} {i} of {function.name()} is sparse "
                        f"({nnz(i)} of {numel(i)} entries)"
                    )
        self.function = function
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._results = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._buffer, self._evaluate = function.buffer()
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._results):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self, *args: Any) -> np.ndarray:
        """The first output at ``args`` (one array-like or float per input, column-major)."""
        if len(args) != len(self._args):
            raise ValueError(
                f"{self.function.name()}: {len(args)} arguments given, {len(self._args)} expected"
            )
        for target, value in zip(self._args, args, strict=True):
            target[:] = np.ravel(value, order="F")
        self._evaluate()
        return self._results[0].copy()
