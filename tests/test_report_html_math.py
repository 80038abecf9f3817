"""Typeset equations of report.md / report.html (issue 29, item 1): SymPy's LaTeX in ```math
blocks, MathML in the HTML (latex2mathml), nothing left as source."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import sympy as sp

from stratopt.report.html import latex_to_mathml, markdown_to_html
from stratopt.report.model import REFINE_OBJECTIVES, latex, objective_markdown, symbol_names


def test_multi_letter_names_are_one_name() -> None:
    th, phi1, x, th2 = sp.symbols("th phi1 x th2", real=True)
    names = symbol_names([th, phi1, x, th2])
    assert names == {th: r"\mathit{th}", th2: r"\mathit{th}_{2}"}
    assert latex(sp.cos(th) * x, names) == r"x \cos{\left(\mathit{th} \right)}"
    assert latex(phi1, names) == r"\phi_{1}"


@pytest.mark.parametrize("name", sorted(REFINE_OBJECTIVES))
def test_every_objective_is_typeset(name: str) -> None:
    plan = SimpleNamespace(info={"refine": {"objective_name": name, "objective": 1.5}})
    text = "\n".join(objective_markdown(plan))
    assert text.count("```math") == 2 and f"objective `{name}`" in text
    page = markdown_to_html(text)
    assert page.count("<math") == 2 and "<pre>" not in page


def test_a_plan_without_refinement_has_the_ls_conditions_only() -> None:
    text = "\n".join(objective_markdown(SimpleNamespace(info={})))
    assert text.count("```math") == 1 and "Refinement" not in text


def test_text_blocks_fold_under_the_equations_and_bad_latex_shows_its_source() -> None:
    page = markdown_to_html("```math\n\\dot{x} = u\n```\n```text\nx' = u\n```\n")
    assert '<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">' in page
    assert '<details class="plain">' in page and "x&#x27; = u" in page
    assert latex_to_mathml(r"\frac{1}{") == "<pre>\\frac{1}{</pre>"
