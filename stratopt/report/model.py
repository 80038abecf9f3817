"""The mathematics of a run as Markdown: the model's equations, the P. Hall elements and brackets
LS used (their real vector fields, from SymPy), the formal ODE in backward P. Hall coordinates, the
objective and the gait (the stratum sequence).

Every equation is written twice: as LaTeX printed by SymPy in a ```` ```math ```` block (GitHub
renders it; :mod:`stratopt.report.html` typesets it as MathML in ``report.html``, offline) and as
plain text in a ```` ```text ```` block (copyable, searchable; folded under the typeset equation in
``report.html``).

Conventions as in MATH.md: ``[f,g] = Dg f - Df g``; ``S' = S (sum_i v_i B_i)``; backward
coordinates ``S = e^{h_s B_s} ... e^{h_1 B_1}``, so ``h' = M(h)^-1 v`` with ``v_i = 0`` for the
elements outside the extended system.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence

import sympy as sp

from stratopt.systems.fields import format_as_derivation, simplify_bounded, simplify_field

__all__ = [
    "brackets_markdown",
    "formal_ode_markdown",
    "gait_markdown",
    "latex",
    "math_block",
    "model_markdown",
    "objective_markdown",
    "symbol_names",
]

MAX_ODE_ROWS = 60
"""Rows of the formal ODE printed (the others are summarised)."""
MAX_GAIT_ROWS = 30
"""Segments of the gait listed in the report (the whole sequence is in plan.json)."""


MATH_FENCE = "math"
"""Info string of a fenced block of LaTeX (display math)."""
TEXT_FENCE = "text"
"""Info string of the plain-text form of the equations above it."""
_MULTI_LETTER = re.compile(r"([A-Za-z]{2,})((?:_\{[^{}]*\})?)")


def _code(text: str) -> str:
    return f"`{text}`"


def symbol_names(symbols) -> dict[sp.Symbol, str]:
    """LaTeX names of the symbols that SymPy would print as a product of letters.

    ``th`` is printed ``\\mathit{th}`` (one name, not ``t h``), ``th2`` ``\\mathit{th}_{2}``;
    Greek names (``phi1`` as ``\\phi_{1}``) and one-letter names are left to SymPy.
    """
    names = {}
    for symbol in symbols:
        match = _MULTI_LETTER.fullmatch(sp.latex(symbol))
        if match:
            names[symbol] = rf"\mathit{{{match.group(1)}}}{match.group(2)}"
    return names


def latex(expr, names: dict[sp.Symbol, str] | None = None) -> str:
    """SymPy's LaTeX of ``expr`` with the names of :func:`symbol_names`."""
    return sp.latex(expr, symbol_names=names or {})


def _symbols_of(system) -> dict[sp.Symbol, str]:
    symbols = [*system.states, *getattr(system, "inputs", ())]
    symbols += [sp.Symbol(str(k), real=True) for k in getattr(system, "parameters", {})]
    for stratum in system.strata.values():
        symbols += sorted(stratum.dynamics.free_symbols, key=str)
    return symbol_names(symbols)


def math_block(tex: str) -> list[str]:
    """A display equation: a ```` ```math ```` fence of LaTeX."""
    return [f"```{MATH_FENCE}", tex, "```"]


def _equations(rows: Sequence[tuple[str, str]]) -> str:
    """Equations ``lhs = rhs`` one under the other, the signs aligned (an ``rcl`` array)."""
    body = r" \\ ".join(f"{lhs} & = & {rhs}" for lhs, rhs in rows)
    return r"\begin{array}{rcl}" + body + r"\end{array}"


def _dot(name: str) -> str:
    r"""The time derivative of a printed name, the dot on the base: :math:`\dot{\phi}_1`."""
    base, sep, sub = name.partition("_")
    return rf"\dot{{{base}}}{sep}{sub}"


def model_markdown(system) -> list[str]:
    """Each stratum's dynamics ``x' = f_I(x, u)`` and each contact's level function."""
    lines = ["## Model", ""]
    states = ", ".join(system.state_names)
    inputs = ", ".join(system.input_names)
    lines.append(f"States `({states})`, inputs `({inputs})`.")
    if system.parameters:
        lines.append(
            "Parameters: " + ", ".join(f"`{k} = {v:g}`" for k, v in system.parameters.items()) + "."
        )
    lines.append("")
    if system.contacts:
        lines += ["Contacts (each holds where its level function is 0):", ""]
        for name, contact in system.contacts.items():
            label = f" ({contact.label})" if contact.label else ""
            lines.append(f"- `{name}`{label}: `phi_{name}(x) = {sp.sstr(contact.level)}`")
        lines.append("")
    names = _symbols_of(system)
    if system.contacts:
        levels = [
            rf"\varphi_{{\mathrm{{{n}}}}}(x) = {latex(c.level, names)}"
            for n, c in system.contacts.items()
        ]
        lines += [*math_block(r", \quad ".join(levels)), ""]
    for name, stratum in system.strata.items():
        contacts = ", ".join(sorted(stratum.contacts)) or "none"
        desc = f" - {stratum.description}" if getattr(stratum, "description", None) else ""
        rates = [simplify_bounded(r) for r in stratum.dynamics]
        rows = [
            (_dot(latex(x, names)), latex(r, names))
            for x, r in zip(system.states, rates, strict=True)
            if r != 0
        ]
        still = [_dot(latex(x, names)) for x, r in zip(system.states, rates, strict=True) if r == 0]
        if still:
            rows.append((", ".join(still), "0"))
        lines += [f"Stratum `{name}` (contacts: {contacts}){desc}:", ""]
        lines += math_block(_equations(rows))
        lines.append(f"```{TEXT_FENCE}")
        for state, value in zip(system.state_names, rates, strict=True):
            if value != 0:
                lines.append(f"{state}' = {sp.sstr(value)}")
        zero = [s for s, r in zip(system.state_names, stratum.dynamics, strict=True) if r == 0]
        if zero:
            lines.append(f"({', '.join(zero)})' = 0")
        lines += ["```", ""]
    return lines


def brackets_markdown(outcome) -> list[str]:
    """The bottom stratified system's generators and the P. Hall elements LS used, as fields."""
    system = outcome.system
    order = int(outcome.plan.info.get("order", 1))
    bsys, gens = system.bottom_system(outcome.bottom)
    basis = bsys.hall_basis(order)
    fields = bsys.bracket_fields(order)
    names = _symbols_of(system)
    lines = [
        "## Bottom stratified system and P. Hall elements",
        "",
        f"Bottom stratum `{outcome.bottom}`; LS runs on the bottom stratified extended system "
        f"(order {order}, `[f,g] = Dg f - Df g`). Generators (the moving-on fields of the strata "
        f"above, restricted to the bottom stratum):",
        "",
    ]
    for i, g in enumerate(gens):
        where = ", ".join(
            f"{r.stratum}:{system.input_names[r.input_index]}" for r in g.realisations
        )
        lines.append(
            f"- `{i + 1} = {format_as_derivation(g.field, system.states)}` (realised by {where})"
        )
    gens_tex = [
        (f"X_{{{i + 1}}}", _derivation_tex(g.field, system.states, names))
        for i, g in enumerate(gens)
    ]
    lines += ["", *math_block(_equations(gens_tex)), ""]
    lines += ["Extended system at the start (the P. Hall elements LS used):", ""]
    brackets = []
    for name in outcome.elements:
        i = basis.index_of_name(name)
        field = fields[i]
        if basis[i].degree == 1:
            lines.append(f"- `B_{i + 1} = {name}`: generator {name}")
        else:
            lines.append(
                f"- `B_{i + 1} = {name} = {format_as_derivation(field, system.states)}`"
                f" = `{_field_column(field)}`"
            )
            brackets.append(
                (
                    f"B_{{{i + 1}}} = {_bracket_tex(name)}",
                    _derivation_tex(field, system.states, names),
                )
            )
    if brackets:
        lines += ["", "The brackets LS uses, as vector fields (`[f,g] = Dg f - Df g`):", ""]
        lines += math_block(_equations(brackets))
    lines.append("")
    return lines


def _derivation_tex(field: sp.Matrix, states, names: dict[sp.Symbol, str]) -> str:
    r"""A field as the derivation :math:`\sum_j f_j(x)\, \partial / \partial x_j` (LaTeX)."""
    terms = []
    for c, s in zip(simplify_field(field), states, strict=True):
        if c == 0:
            continue
        d = _partial(latex(s, names))
        if c == 1:
            terms.append(d)
        elif c == -1:
            terms.append("-" + d)
        else:
            body = latex(c, names)
            if isinstance(c, sp.Add):
                body = rf"\left({body}\right)"
            terms.append(f"{body} {d}")
    return " + ".join(terms).replace("+ -", "- ") if terms else "0"


def _partial(name: str) -> str:
    return rf"\frac{{\partial}}{{\partial {name}}}"


def _bracket_tex(name: str) -> str:
    """``[1,[1,2]]`` as ``[X_1, [X_1, X_2]]``."""
    return re.sub(r"(\d+)", r"X_{\1}", name).replace(",", ", ")


def _ode_tex(value: sp.Expr) -> str:
    """A row of the formal ODE with ``h1``, ``v1`` printed as :math:`h_1`, :math:`v_1`."""
    names = {}
    for sym in value.free_symbols:
        match = re.fullmatch(r"([hv])(\d+)", str(sym))
        if match:
            names[sym] = f"{match.group(1)}_{{{match.group(2)}}}"
    return latex(value, names)


def _field_column(field: sp.Matrix) -> str:
    return "(" + ", ".join(sp.sstr(c) for c in simplify_field(field)) + ")"


def formal_ode_markdown(outcome) -> list[str]:
    """``h' = M(h)^-1 v`` in backward P. Hall coordinates, with ``v_i = 0`` off the extended system."""
    order = int(outcome.plan.info.get("order", 1))
    bsys, _ = outcome.system.bottom_system(outcome.bottom)
    basis = bsys.hall_basis(order)
    make = getattr(bsys, "formal_ode", None)
    if make is not None:
        ode = make(order, "backward")
    else:  # pragma: no cover - systems without the memoised constructor
        from stratopt.lie import FormalODE

        ode = FormalODE(basis, "backward")
    used = {basis.index_of_name(n) for n in outcome.elements}
    zero_v = {v: 0 for j, v in enumerate(ode.v_symbols) if j not in used}
    rows = []
    for i, rhs in enumerate(ode.rhs_symbolic()):
        value = sp.expand(rhs.subs(zero_v)) if zero_v else rhs
        if value != 0:
            rows.append((i, value))
    lines = [
        "## Formal ODE (backward P. Hall coordinates)",
        "",
        "`S' = S (sum_i v_i B_i)`, `S = e^{h_s B_s} ... e^{h_1 B_1}`, `h(0) = 0`; LS drives the "
        "extended system along a straight line, `v_i = 0` for the elements outside it "
        f"({len(used)} of the {len(basis)} elements of order <= {order} are used), and integrates:",
        "",
        *math_block(
            r"S'(t) = S(t) \sum_{i=1}^{s} v_i B_i, \quad "
            r"S = e^{h_s B_s} \cdots e^{h_2 B_2} e^{h_1 B_1}, \quad h(0) = 0"
        ),
        "",
    ]
    shown = rows[:MAX_ODE_ROWS]
    if shown:
        lines += math_block(
            _equations([(rf"\dot{{h}}_{{{i + 1}}}", _ode_tex(value)) for i, value in shown])
        )
    lines.append(f"```{TEXT_FENCE}")
    for i, value in rows[:MAX_ODE_ROWS]:
        lines.append(f"h{i + 1}' = {sp.sstr(value)}    # B_{i + 1} = {basis[i].name}")
    lines.append("```")
    if len(rows) > MAX_ODE_ROWS:
        lines.append(f"({len(rows) - MAX_ODE_ROWS} further nonzero rows not shown.)")
    zero = len(basis) - len(rows)
    if zero:
        lines.append(f"The other {zero} coordinates stay 0.")
    lines.append("")
    return lines


LS_OBJECTIVE = (
    r"\|x(t_k) - x^\ast_k\|_2 \le \varepsilon, \quad "
    r"\dot{x} = \sum_{i} X_i(x)\, u_i, \quad x(0) = x_0"
)
"""What the LS planner solves: every waypoint reached within the tolerance."""
REFINE_OBJECTIVES = {
    "closeness": r"\min_{z}\; w_e \sum_i \|U_i\|^2 \Delta t_i + w_r \|z - z_{\mathrm{LS}}\|^2",
    "effort": r"\min_{z}\; E = \sum_i \|U_i\|^2 \Delta t_i + w_r \|z - z_{\mathrm{LS}}\|^2",
    "smooth": r"\min_{z}\; \sum_i \|U_i\|^2 \Delta t_i "
    r"+ w_s \sum_i \|U_{i+1} - U_i\|^2 + w_r \|z - z_{\mathrm{LS}}\|^2",
    "time": r"\min_{z}\; T = \sum_i \Delta t_i, \quad |u_j| \le v_j^{\max}, "
    r"\; |\dot u_j| \le a_j^{\max}",
}
"""The refinement's objectives (docs/mathematics.md, "Refinement"): :math:`z` the NLP's
variables (inputs :math:`U_i` and durations :math:`\\Delta t_i` of the intervals), every described
point an equality constraint :math:`x(t_k) = x^\ast_k`."""


def objective_markdown(plan) -> list[str]:
    """What was solved: the LS conditions, and the refinement's objective when it ran."""
    lines = [
        "## Objective",
        "",
        "Lafferriere-Sussmann: reach every waypoint within the planner's tolerance (no cost is "
        "minimised):",
    ]
    lines += ["", *math_block(LS_OBJECTIVE), ""]
    refine = plan.info.get("refine") or {}
    name = refine.get("objective_name")
    if name in REFINE_OBJECTIVES:
        lines += [
            f"Refinement (CasADi/IPOPT, objective `{name}`, every described point an equality "
            f"constraint `x(t_k) = x*_k`):",
            "",
            *math_block(REFINE_OBJECTIVES[name] + r", \quad x(t_k) = x^\ast_k"),
            "",
        ]
        value = refine.get("objective")
        if isinstance(value, (int, float)):
            lines += [
                f"Objective at the solution: `{value:.6g}` ({refine.get('message', '')}).",
                "",
            ]
    return lines


def gait_markdown(plan, contacts_of: dict[str, frozenset[str]] | None = None) -> list[str]:
    """The gait: time per stratum and the first segments of the stratum sequence."""
    segments = plan.segments
    lines = ["## Gait", ""]
    if not segments:
        return [*lines, "The plan has no segments.", ""]
    time_on = Counter()
    for s in segments:
        time_on[s.stratum] += s.duration
    total = sum(time_on.values()) or 1.0
    lines += ["| stratum | contacts | segments | time | share |", "|---|---|---:|---:|---:|"]
    count = Counter(s.stratum for s in segments)
    for name, t in time_on.most_common():
        contacts = ", ".join(sorted((contacts_of or {}).get(name, ()))) or "-"
        lines.append(f"| {name} | {contacts} | {count[name]} | {t:.4g} | {100 * t / total:.1f} % |")
    lines += [
        "",
        f"First {min(MAX_GAIT_ROWS, len(segments))} of {len(segments)} segments (constant "
        f"inputs `{', '.join(plan.input_names)}`):",
        "",
        "| # | stratum | label | duration | u |",
        "|---:|---|---|---:|---|",
    ]
    for k, s in enumerate(segments[:MAX_GAIT_ROWS]):
        u = ", ".join(f"{v:.4g}" for v in s.u)
        lines.append(f"| {k} | {s.stratum} | {s.label or '-'} | {s.duration:.4g} | ({u}) |")
    lines.append("")
    return lines


def arrival_table(plan, boundary_times: Sequence[float]) -> list[str]:
    """Timing of the plan at its described points: desired time and arrival time."""
    lines = [
        "## Timing",
        "",
        "| # | desired t | arrival t in the plan | segments |",
        "|---:|---:|---:|---:|",
    ]
    previous = 0
    for k, w in enumerate(plan.waypoints):
        if w.kind != "described":
            continue
        t = float(boundary_times[w.segment_end]) if len(boundary_times) > w.segment_end else 0.0
        want = "-" if w.t is None else f"{w.t:.6g}"
        lines.append(f"| {k + 1} | {want} | {t:.6g} | {w.segment_end - previous} |")
        previous = w.segment_end
    lines.append("")
    return lines
