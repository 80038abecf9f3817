"""Safe parsing of expressions written in YAML files into SymPy objects.

The text is parsed with :func:`ast.parse` and the resulting tree is walked against a whitelist:
numbers, declared names, the constant ``pi``, the operators ``+ - * / **`` (unary ``+``/``-``
included) and calls of a fixed set of functions (:data:`ALLOWED_FUNCTIONS`). SymPy objects are
built directly from the tree, so user text never reaches ``eval``, ``exec`` or ``sympify``.

Every rejection raises :class:`ExpressionError` carrying a :class:`SourceLocation` whose column
points at the offending character in the YAML file (when the caller supplies the column where the
expression text starts).
"""

from __future__ import annotations

import ast
import cmath
import difflib
import math
import warnings
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

import sympy

__all__ = [
    "ALLOWED_FUNCTIONS",
    "CONSTANTS",
    "MAX_DEPTH",
    "MAX_EXPONENT",
    "MAX_EXPRESSION_LENGTH",
    "MAX_INTEGER_BITS",
    "MAX_NUMBER_MAGNITUDE",
    "ExpressionError",
    "evaluate_numeric",
    "SourceLocation",
    "check_constant_arguments",
    "parse_constant",
    "parse_expression",
]

#: Functions that may be called in an expression, by the name used in the text.
ALLOWED_FUNCTIONS: Mapping[str, Callable[..., sympy.Expr]] = MappingProxyType(
    {
        "sin": sympy.sin,
        "cos": sympy.cos,
        "tan": sympy.tan,
        "asin": sympy.asin,
        "acos": sympy.acos,
        "atan": sympy.atan,
        "atan2": sympy.atan2,
        "sinh": sympy.sinh,
        "cosh": sympy.cosh,
        "tanh": sympy.tanh,
        "exp": sympy.exp,
        "log": sympy.log,
        "sqrt": sympy.sqrt,
        "abs": sympy.Abs,
    }
)

#: Number of positional arguments of each allowed function (1 unless listed).
FUNCTION_ARITY: Mapping[str, int] = MappingProxyType({"atan2": 2})
DEFAULT_ARITY = 1

#: Named constants usable in every expression.
CONSTANTS: Mapping[str, sympy.Expr] = MappingProxyType({"pi": sympy.pi})

#: Largest allowed magnitude of a numeric exponent.
MAX_EXPONENT = 16
#: Longest accepted expression text, in characters.
MAX_EXPRESSION_LENGTH = 2000
#: Deepest accepted nesting of the syntax tree. A chain of ``+``/``-`` (or of ``*``/``/``) counts as
#: one level, however many terms it has: ``x + y + z`` is as deep as ``x + y``; parentheses, calls,
#: powers and a change of operator class nest.
MAX_DEPTH = 100
#: Similarity (difflib ratio) above which an unknown name gets a "did you mean" suggestion.
SUGGESTION_CUTOFF = 0.6
#: Shortest shared prefix that makes a name a suggestion for another (``th`` for ``theta``).
MIN_PREFIX = 2
#: Relative size of an imaginary part below which a constant counts as real (rounding).
IMAGINARY_TOLERANCE = 1e-12
#: Largest magnitude of a number in a (non-constant) expression: fields and their brackets
#: multiply such numbers, and the rank tests square them (1e308 overflows).
SHOWN_NAMES = 40
"""Allowed names listed in an unknown-name message (a model of 5000 parameters printed them
all)."""
MAX_NUMBER_MAGNITUDE = 1e100
#: Largest number of bits of an exact integer built by ``**`` of two numbers.
MAX_INTEGER_BITS = 4096

_OPERATOR_NAMES: Mapping[type, str] = MappingProxyType(
    {
        ast.Mod: "%",
        ast.FloorDiv: "//",
        ast.MatMult: "@",
        ast.LShift: "<<",
        ast.RShift: ">>",
        ast.BitOr: "|",
        ast.BitAnd: "&",
        ast.Not: "not",
        ast.Invert: "~",
    }
)

_NODE_NAMES: Mapping[type, str] = MappingProxyType(
    {
        ast.Attribute: "attribute access (.)",
        ast.Subscript: "indexing ([...])",
        ast.Lambda: "lambda",
        ast.IfExp: "conditional expressions (if/else)",
        ast.Compare: "comparisons",
        ast.BoolOp: "boolean operators (and/or)",
        ast.List: "lists",
        ast.Tuple: "tuples",
        ast.Set: "sets",
        ast.Dict: "dictionaries",
        ast.ListComp: "comprehensions",
        ast.SetComp: "comprehensions",
        ast.DictComp: "comprehensions",
        ast.GeneratorExp: "comprehensions",
        ast.JoinedStr: "strings",
        ast.Starred: "starred arguments",
        ast.NamedExpr: "assignment expressions (:=)",
        ast.Await: "await",
        ast.Yield: "yield",
        ast.YieldFrom: "yield",
        ast.Slice: "slices",
    }
)


@dataclass(frozen=True)
class SourceLocation:
    """Where a piece of text comes from.

    Attributes
    ----------
    file : str or None
        File name as shown to the user.
    line, column : int or None
        1-based line and column of the first character of the expression text in ``file``
        (for a quoted YAML scalar, the character after the opening quote).
    field : str or None
        Dotted path of the field, e.g. ``"strata.S1.dynamics.x"``.
    """

    file: str | None = None
    line: int | None = None
    column: int | None = None
    field: str | None = None

    def prefix(self) -> str:
        """Return ``"file:line:col"`` with the missing parts left out (may be empty)."""
        parts: list[str] = []
        if self.file is not None:
            parts.append(self.file)
        if self.line is not None:
            parts.append(str(self.line) if self.file is not None else f"line {self.line}")
            if self.column is not None:
                parts.append(str(self.column))
        return ":".join(parts)


class ExpressionError(ValueError):
    """An expression was rejected.

    Parameters
    ----------
    reason : str
        What is wrong and what was expected.
    location : SourceLocation or None
        Where, with the column of the offending character when known.

    Notes
    -----
    ``str(error)`` is ``"file:line:col: field: reason"`` with the missing parts omitted.
    """

    def __init__(self, reason: str, location: SourceLocation | None = None) -> None:
        self.reason = reason
        self.location = location if location is not None else SourceLocation()
        super().__init__(str(self))

    def __str__(self) -> str:
        head = self.location.prefix()
        parts = [p for p in (head, self.location.field) if p]
        parts.append(self.reason)
        return ": ".join(parts)


def _char_column(line_text: str, byte_offset: int) -> int:
    """Convert an AST UTF-8 byte offset into a 0-based character offset."""
    return len(line_text.encode("utf-8")[:byte_offset].decode("utf-8", errors="ignore"))


class _Builder:
    """Walk a whitelisted syntax tree and build the SymPy expression."""

    def __init__(
        self,
        text: str,
        names: Mapping[str, sympy.Expr],
        exponent_names: Collection[str],
        location: SourceLocation,
        lead: int,
    ) -> None:
        self.lines = text.split("\n")
        self.names = names
        self.exponent_names = frozenset(exponent_names)
        self.location = location
        self.lead = lead

    # -- errors --------------------------------------------------------------------------------
    def located(self, lineno: int | None, char_col: int | None) -> SourceLocation:
        """Location of a 1-based AST line and 0-based character column inside the text."""
        loc = self.location
        if lineno is None or char_col is None:
            return loc
        if lineno == 1:
            column = None if loc.column is None else loc.column + self.lead + char_col
            return replace(loc, column=column)
        line = None if loc.line is None else loc.line + lineno - 1
        return replace(loc, line=line, column=None)

    def error(self, node: ast.AST, reason: str) -> ExpressionError:
        lineno = getattr(node, "lineno", None)
        col = getattr(node, "col_offset", None)
        if lineno is not None and col is not None and 1 <= lineno <= len(self.lines):
            col = _char_column(self.lines[lineno - 1], col)
        return ExpressionError(reason, self.located(lineno, col))

    # -- walking -------------------------------------------------------------------------------
    def build(self, node: ast.AST, depth: int = 0) -> sympy.Expr:
        if depth > MAX_DEPTH:
            raise self.error(node, f"expression is nested more than {MAX_DEPTH} levels deep")
        if isinstance(node, ast.Expression):
            return self.build(node.body, depth + 1)
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp):
            return self.unary(node, depth)
        if isinstance(node, ast.BinOp):
            return self.binop(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        what = _NODE_NAMES.get(type(node), type(node).__name__)
        raise self.error(node, f"{what} not allowed; use numbers, names, + - * / ** and functions")

    def constant(self, node: ast.Constant) -> sympy.Expr:
        value = node.value
        if isinstance(value, bool) or value is None or value is Ellipsis:
            raise self.error(node, f"{value!r} is not allowed; expected a number")
        if isinstance(value, int):
            return sympy.Integer(value)
        if isinstance(value, float):
            if not math.isfinite(value):
                raise self.error(node, "number is not finite")
            return sympy.Float(value)
        if isinstance(value, complex):
            raise self.error(node, "complex numbers are not allowed")
        raise self.error(node, "strings are not allowed inside an expression")

    def name(self, node: ast.Name) -> sympy.Expr:
        ident = node.id
        if ident.startswith("_"):
            raise self.error(node, f"names starting with '_' are not allowed: {ident!r}")
        if ident in self.names:
            return self.names[ident]
        if ident in CONSTANTS:
            return CONSTANTS[ident]
        if ident in ALLOWED_FUNCTIONS:
            raise self.error(node, f"{ident!r} is a function; call it, e.g. {ident}(x)")
        raise self.error(node, self.unknown_name_message(ident))

    def unknown_name_message(self, ident: str) -> str:
        allowed = sorted(set(self.names) | set(CONSTANTS))
        message = f"unknown name {ident!r}"
        suggestion = _suggest(ident, allowed)
        if suggestion is not None:
            message += f" (did you mean {suggestion!r}?)"
        shown = ", ".join(allowed[:SHOWN_NAMES]) if allowed else "(none)"
        if len(allowed) > SHOWN_NAMES:
            shown += f", ... ({len(allowed) - SHOWN_NAMES} more)"
        return f"{message}; allowed names: {shown}"

    def unary(self, node: ast.UnaryOp, depth: int) -> sympy.Expr:
        if isinstance(node.op, ast.USub):
            return -self.build(node.operand, depth + 1)
        if isinstance(node.op, ast.UAdd):
            return self.build(node.operand, depth + 1)
        symbol = _OPERATOR_NAMES.get(type(node.op), type(node.op).__name__)
        raise self.error(node, f"operator {symbol!r} is not allowed")

    def binop(self, node: ast.BinOp, depth: int) -> sympy.Expr:
        # Python parses ``a + b + c`` as ``(a + b) + c``: walk such a left-leaning chain of one
        # operator class iteratively, so that a flat sum is one level deep (and no recursion).
        kind = _chain_class(node.op)
        chain = [node]
        while kind is not None:
            left = chain[-1].left
            if not (isinstance(left, ast.BinOp) and _chain_class(left.op) == kind):
                break
            chain.append(left)
        result = self.build(chain[-1].left, depth + 1)
        for link in reversed(chain):
            result = self.combine(link, result, self.build(link.right, depth + 1))
        return result

    def combine(self, node: ast.BinOp, left: sympy.Expr, right: sympy.Expr) -> sympy.Expr:
        """``left op right`` for the operator of ``node`` (whose operands are built)."""
        op = node.op
        if isinstance(op, ast.BitXor):
            raise self.error(node, "'^' is not a power here; use ** for powers (x**2)")
        if not isinstance(op, (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow)):
            symbol = _OPERATOR_NAMES.get(type(op), type(op).__name__)
            raise self.error(node, f"operator {symbol!r} is not allowed; use + - * / **")
        if isinstance(op, ast.Add):
            return left + right
        if isinstance(op, ast.Sub):
            return left - right
        if isinstance(op, ast.Mult):
            return left * right
        if isinstance(op, ast.Div):
            if right == sympy.S.Zero:
                raise self.error(node.right, "division by zero")
            return left / right
        return self.power(node, left, right)

    def power(self, node: ast.BinOp, base: sympy.Expr, exponent: sympy.Expr) -> sympy.Expr:
        bad = {str(s) for s in exponent.free_symbols} - self.exponent_names
        if bad:
            raise self.error(
                node.right,
                "exponent must be a number or an expression in parameters; "
                f"it uses {', '.join(sorted(bad))}",
            )
        if not exponent.free_symbols:
            magnitude = _magnitude(exponent)
            if magnitude is None or magnitude > MAX_EXPONENT:
                raise self.error(
                    node.right, f"exponent must be a real number with |p| <= {MAX_EXPONENT}"
                )
            if base.is_number:
                base_size = _magnitude(base)
                if base_size is None:
                    raise self.error(node.left, "base of ** is not a real number")
                if magnitude * math.log2(base_size + 2.0) > MAX_INTEGER_BITS:
                    raise self.error(node, "power is too large")
            if base == sympy.S.Zero and exponent.is_negative:
                raise self.error(node, "division by zero (0 to a negative power)")
        value = base**exponent
        if not value.free_symbols and not exponent.is_integer:
            # (-1)**tanh(1) stays unevaluated and is complex: evaluate constant powers
            try:
                number = evaluate_numeric(value, {})
            except ExpressionError as exc:
                raise self.error(node, exc.reason) from None
            if abs(number.imag) > IMAGINARY_TOLERANCE * max(1.0, abs(number.real)):
                raise self.error(node, "power is not real (a negative base to a fractional power)")
        return value

    def call(self, node: ast.Call, depth: int) -> sympy.Expr:
        func = node.func
        if not isinstance(func, ast.Name):
            raise self.error(func, "only the allowed functions may be called: " + _functions())
        ident = func.id
        if ident not in ALLOWED_FUNCTIONS:
            if ident in self.names or ident in CONSTANTS:
                raise self.error(func, f"{ident!r} is not a function")
            message = f"unknown function {ident!r}"
            suggestion = _suggest(ident, sorted(ALLOWED_FUNCTIONS))
            if suggestion is not None:
                message += f" (did you mean {suggestion!r}?)"
            raise self.error(func, f"{message}; allowed functions: {_functions()}")
        if node.keywords:
            raise self.error(node.keywords[0], f"{ident}() takes no keyword arguments")
        arity = FUNCTION_ARITY.get(ident, DEFAULT_ARITY)
        if len(node.args) != arity:
            plural = "" if arity == 1 else "s"
            raise self.error(
                node, f"{ident}() takes {arity} argument{plural}, got {len(node.args)}"
            )
        args = [self.build(arg, depth + 1) for arg in node.args]
        for arg, arg_node in zip(args, node.args, strict=True):
            # SymPy evaluates a function of a number at once (and later ones of exact constants),
            # with the precision the size needs: sin(exp(1e308)) reduces an argument of 1e308
            # digits and never returns. Constant arguments are evaluated here in floating point.
            if arg.free_symbols:
                continue
            try:
                size = abs(evaluate_numeric(arg, {}))
            except ExpressionError as exc:
                raise self.error(arg_node, f"argument of {ident}(): {exc.reason}") from None
            if size > MAX_NUMBER_MAGNITUDE:
                raise self.error(
                    arg_node, f"argument of {ident}() is larger than {MAX_NUMBER_MAGNITUDE:g}"
                )
        value = ALLOWED_FUNCTIONS[ident](*args)
        if not value.free_symbols:
            try:
                size = abs(evaluate_numeric(value, {}))
            except ExpressionError as exc:
                raise self.error(node, f"value of {ident}(): {exc.reason}") from None
            if size > MAX_NUMBER_MAGNITUDE:
                raise self.error(
                    node, f"value of {ident}() is larger than {MAX_NUMBER_MAGNITUDE:g}"
                )
        return value


def _chain_class(op: ast.operator) -> str | None:
    """``"sum"`` for ``+``/``-``, ``"product"`` for ``*``/``/``, None for any other operator (a
    chain of one class counts as one nesting level)."""
    if isinstance(op, (ast.Add, ast.Sub)):
        return "sum"
    if isinstance(op, (ast.Mult, ast.Div)):
        return "product"
    return None


def _suggest(ident: str, candidates: list[str]) -> str | None:
    """Closest candidate to a misspelt name (difflib, then a shared prefix), or None."""
    close = difflib.get_close_matches(ident, candidates, n=1, cutoff=SUGGESTION_CUTOFF)
    if close:
        return close[0]
    prefixed = [c for c in candidates if len(c) >= MIN_PREFIX and ident.startswith(c)]
    prefixed += [c for c in candidates if len(ident) >= MIN_PREFIX and c.startswith(ident)]
    return max(prefixed, key=len) if prefixed else None


def _functions() -> str:
    return ", ".join(sorted(ALLOWED_FUNCTIONS))


def _magnitude(value: sympy.Expr) -> float | None:
    """Absolute value of a real numeric SymPy expression, or None if it is not real/finite."""
    try:
        number = evaluate_numeric(value, {})
    except ExpressionError:
        return None
    if number.imag != 0.0:
        return None
    return abs(number.real)


_COMPLEX_FUNCTIONS: Mapping[type, Callable[[complex], complex]] = MappingProxyType(
    {
        sympy.sin: cmath.sin,
        sympy.cos: cmath.cos,
        sympy.tan: cmath.tan,
        sympy.asin: cmath.asin,
        sympy.acos: cmath.acos,
        sympy.atan: cmath.atan,
        sympy.sinh: cmath.sinh,
        sympy.cosh: cmath.cosh,
        sympy.tanh: cmath.tanh,
        sympy.exp: cmath.exp,
        sympy.log: cmath.log,
    }
)


def evaluate_numeric(expr: sympy.Expr, values: Mapping[sympy.Symbol, float]) -> complex:
    """Evaluate an expression built by this module in double precision.

    A plain recursive walk over the SymPy tree with :mod:`cmath`, so that evaluation time is
    linear in the size of the tree (``sympy.N`` can take unbounded time on towers such as
    ``exp(exp(exp(100)))``).

    Parameters
    ----------
    expr : sympy.Expr
        Expression whose free symbols all appear in ``values``.
    values : Mapping[sympy.Symbol, float]
        Values of the symbols.

    Returns
    -------
    complex
        The value (imaginary part 0 for real results).

    Raises
    ------
    ExpressionError
        If a symbol has no value, the value overflows or is not finite, or a node is unknown.
    """
    try:
        result = _evaluate(expr, values)
    except (OverflowError, ZeroDivisionError, ValueError):
        raise ExpressionError("value is not finite") from None
    except RecursionError:
        raise ExpressionError("expression is nested too deeply") from None
    if not (math.isfinite(result.real) and math.isfinite(result.imag)):
        raise ExpressionError("value is not finite")
    return result


def _evaluate(expr: sympy.Basic, values: Mapping[sympy.Symbol, float]) -> complex:
    if isinstance(expr, sympy.Symbol):
        if expr not in values:
            raise ExpressionError(f"no value for {expr}")
        return complex(values[expr])
    if expr is sympy.I:
        return 1j
    if isinstance(expr, (sympy.Number, sympy.NumberSymbol)):
        if not expr.is_finite:
            raise ExpressionError("value is not finite")
        return complex(float(expr))
    args = [_evaluate(arg, values) for arg in expr.args]
    if isinstance(expr, sympy.Add):
        return sum(args, 0j)
    if isinstance(expr, sympy.Mul):
        product = 1 + 0j
        for arg in args:
            product *= arg
        return product
    if isinstance(expr, sympy.Pow):
        base, exponent = args
        if exponent.imag == 0.0 and exponent.real == int(exponent.real) and base.imag == 0.0:
            return complex(base.real ** int(exponent.real))
        return base**exponent
    if isinstance(expr, sympy.Abs):
        return complex(abs(args[0]))
    if isinstance(expr, sympy.atan2):
        y, x = args
        if y.imag != 0.0 or x.imag != 0.0:
            raise ExpressionError("atan2 of a complex value")
        return complex(math.atan2(y.real, x.real))
    function = _COMPLEX_FUNCTIONS.get(type(expr))
    if function is None:
        raise ExpressionError(f"cannot evaluate {type(expr).__name__}")
    return function(*args)


def _is_bad_number(expr: sympy.Expr) -> bool:
    return bool(expr.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo))


def _prepare(text: str | int | float, location: SourceLocation) -> tuple[str, int] | sympy.Expr:
    """Validate raw input; return (stripped text, leading offset) or a ready number."""
    if isinstance(text, bool):
        raise ExpressionError(f"expected a number or an expression, got {text!r}", location)
    if isinstance(text, int):
        if text.bit_length() > MAX_INTEGER_BITS:
            raise ExpressionError("integer is too large", location)
        return sympy.Integer(text)
    if isinstance(text, float):
        if not math.isfinite(text):
            raise ExpressionError("number is not finite", location)
        return sympy.Float(text)
    if not isinstance(text, str):
        raise ExpressionError(
            f"expected a number or an expression string, got {type(text).__name__}", location
        )
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ExpressionError(
            f"expression is longer than {MAX_EXPRESSION_LENGTH} characters", location
        )
    stripped = text.lstrip()
    lead = len(text) - len(stripped)
    if "\n" in text[:lead]:
        lead = 0  # block scalars: columns cannot be mapped, keep the line only
    stripped = stripped.rstrip()
    if not stripped:
        raise ExpressionError("empty expression", location)
    return stripped, lead


def _parse(
    text: str | int | float,
    names: Mapping[str, sympy.Expr],
    exponent_names: Collection[str],
    location: SourceLocation,
) -> sympy.Expr:
    prepared = _prepare(text, location)
    if isinstance(prepared, sympy.Expr):
        return prepared
    source, lead = prepared
    builder = _Builder(source, names, exponent_names, location, lead)
    try:
        with warnings.catch_warnings():
            # Python warns (and will later refuse) on text like "1if" or "2x": treat it as an error
            warnings.simplefilter("error", SyntaxWarning)
            # ... and on an invalid escape in a string literal ("\)": a DeprecationWarning before
            # Python 3.12), which no expression may contain anyway
            warnings.simplefilter("error", DeprecationWarning)
            tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        offset = exc.offset - 1 if exc.offset is not None and exc.offset >= 1 else len(source)
        raise ExpressionError(
            f"invalid syntax: {exc.msg}", builder.located(exc.lineno, offset)
        ) from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"cannot parse expression: {exc}", location) from None
    try:
        expr = builder.build(tree)
    except RecursionError:
        raise ExpressionError("expression is nested too deeply", location) from None
    if _is_bad_number(expr):
        raise ExpressionError("expression is not finite (division by zero?)", location)
    return expr


def parse_expression(
    text: str | int | float,
    symbols: Mapping[str, sympy.Symbol],
    *,
    location: SourceLocation | None = None,
    exponent_symbols: Collection[str] = (),
) -> sympy.Expr:
    """Parse ``text`` into a SymPy expression over the declared ``symbols``.

    Parameters
    ----------
    text : str, int or float
        Expression text (or a number already decoded by the YAML loader).
    symbols : Mapping[str, sympy.Symbol]
        Names that may appear, e.g. states, inputs and parameters.
    location : SourceLocation, optional
        Where ``text`` starts; ``location.column`` is the column of its first character.
    exponent_symbols : Collection[str], optional
        Names that may appear in an exponent (typically the parameters). Any other name in an
        exponent is rejected; numeric exponents must satisfy ``|p| <= MAX_EXPONENT``.

    Returns
    -------
    sympy.Expr
        The expression; integer literals become ``sympy.Integer``, other numbers ``sympy.Float``.

    Raises
    ------
    ExpressionError
        On anything outside the whitelist, with the column of the offending node.
    """
    loc = location if location is not None else SourceLocation()
    expr = _parse(text, dict(symbols), exponent_symbols, loc)
    if expr.has(sympy.I):
        raise ExpressionError(
            "expression has an imaginary part (e.g. sqrt or log of a negative number); "
            "expressions must be real",
            loc,
        )
    for number in expr.atoms(sympy.Number):
        if abs(number) > MAX_NUMBER_MAGNITUDE:
            raise ExpressionError(
                f"number {sympy.Float(number, 3)} is larger than {MAX_NUMBER_MAGNITUDE:g} "
                "in magnitude (its products would overflow)",
                loc,
            )
    return expr


def check_constant_arguments(
    expr: sympy.Expr,
    values: Mapping[str, float],
    location: SourceLocation | None = None,
) -> None:
    """Check the arguments of the functions in ``expr`` that depend on parameters only.

    Each such argument is evaluated in floating point with the parameter ``values``
    (:func:`evaluate_numeric`) and must be finite and at most :data:`MAX_NUMBER_MAGNITUDE` in
    magnitude: SymPy evaluates a function of a number when the values are substituted, with the
    precision the size needs, so ``sin(exp(l))`` with ``l = 1e300`` would never return.

    Raises
    ------
    ExpressionError
        Naming the function, at ``location``.
    """
    loc = location if location is not None else SourceLocation()
    known = {s for s in expr.free_symbols if s.name in values}
    numbers = {s: float(values[s.name]) for s in known}
    stack: list[sympy.Basic] = [expr]
    while stack:  # the largest subexpressions in parameters only: finite and real
        node = stack.pop()
        if node.free_symbols and node.free_symbols <= known:
            try:
                value = evaluate_numeric(node, numbers)
            except ExpressionError as exc:
                raise ExpressionError(
                    f"{node} with the parameter values: {exc.reason}", loc
                ) from None
            if value.imag != 0.0:  # exact: SymPy keeps any imaginary part when it substitutes
                raise ExpressionError(f"{node} is not real with the parameter values", loc)
            continue
        stack.extend(node.args)
    for node in sympy.preorder_traversal(expr):
        if not isinstance(node, sympy.Function):
            continue
        for arg in node.args:
            if not arg.free_symbols or not arg.free_symbols <= known:
                continue
            name = type(node).__name__
            try:
                size = abs(evaluate_numeric(arg, numbers))
            except ExpressionError as exc:
                raise ExpressionError(
                    f"argument of {name}() with the parameter values: {exc.reason}", loc
                ) from None
            if size > MAX_NUMBER_MAGNITUDE:
                raise ExpressionError(
                    f"argument of {name}() is {size:.3g} with the parameter values, larger than "
                    f"{MAX_NUMBER_MAGNITUDE:g}",
                    loc,
                )


def parse_constant(
    text: str | int | float,
    *,
    parameters: Mapping[str, float] | None = None,
    location: SourceLocation | None = None,
) -> float:
    """Evaluate a constant expression (numbers, ``pi``, parameters, operators, functions).

    Parameters
    ----------
    text : str, int or float
        The expression, e.g. ``"pi/2"`` or ``"l/2"``.
    parameters : Mapping[str, float], optional
        Named values usable in the expression.
    location : SourceLocation, optional
        Where ``text`` starts (see :func:`parse_expression`).

    Returns
    -------
    float
        The value, which must be real and finite.

    Raises
    ------
    ExpressionError
        If the text is not a valid constant expression or its value is not a finite real number.
    """
    loc = location if location is not None else SourceLocation()
    params = dict(parameters or {})
    symbols = {name: sympy.Symbol(name, real=True) for name in params}
    expr = _parse(text, symbols, tuple(params), loc)
    values = {symbols[name]: float(value) for name, value in params.items()}
    try:
        number = evaluate_numeric(expr, values)
    except ExpressionError as exc:
        raise ExpressionError(exc.reason, loc) from None
    if abs(number.imag) > IMAGINARY_TOLERANCE * max(1.0, abs(number.real)):
        raise ExpressionError(f"value is not real: {number}", loc)
    return float(number.real)
