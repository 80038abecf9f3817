"""The mathematics of a run as Markdown: the model's equations, the P. Hall elements and brackets
LS used (their real vector fields, from SymPy), the formal ODE in backward P. Hall coordinates, and
the gait (the stratum sequence).

Conventions as in MATH.md: ``[f,g] = Dg f - Df g``; ``S' = S (sum_i v_i B_i)``; backward
coordinates ``S = e^{h_s B_s} ... e^{h_1 B_1}``, so ``h' = M(h)^-1 v`` with ``v_i = 0`` for the
elements outside the extended system.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import sympy as sp

from stratopt.systems.fields import format_as_derivation, simplify_bounded, simplify_field

__all__ = ["formal_ode_markdown", "gait_markdown", "model_markdown", "brackets_markdown"]

MAX_ODE_ROWS = 60
"""Rows of the formal ODE printed (the others are summarised)."""
MAX_GAIT_ROWS = 30
"""Segments of the gait listed in the report (the whole sequence is in plan.json)."""


def _code(text: str) -> str:
    return f"`{text}`"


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
    for name, stratum in system.strata.items():
        contacts = ", ".join(sorted(stratum.contacts)) or "none"
        desc = f" - {stratum.description}" if getattr(stratum, "description", None) else ""
        lines += [f"Stratum `{name}` (contacts: {contacts}){desc}:", "", "```"]
        for state, rate in zip(system.state_names, stratum.dynamics, strict=True):
            value = simplify_bounded(rate)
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
    lines += ["", "Extended system at the start (the P. Hall elements LS used):", ""]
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
    lines.append("")
    return lines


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
        "```",
    ]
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
