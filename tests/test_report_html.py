"""report.md sections (equations, brackets, formal ODE, gait, timing, figures) and report.html."""

from __future__ import annotations

import pytest

from stratopt.report.html import markdown_to_html, write_html_report

from .conftest import CONFIGS

# a 1x1 PNG
PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
    "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082"
)


def test_markdown_to_html_embeds_local_images(tmp_path):
    (tmp_path / "fig.png").write_bytes(PNG)
    text = "# Title\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n![fig](fig.png)\n\n![gone](missing.png)\n"
    page = markdown_to_html(text, tmp_path, "Title")
    assert page.startswith("<!DOCTYPE html>")
    assert "<table>" in page and "<td>1</td>" in page
    assert 'src="data:image/png;base64,' in page
    assert 'src="missing.png"' in page  # a missing file is left as a link


def test_html_escapes_raw_html(tmp_path):
    page = markdown_to_html("<script>alert(1)</script>\n", tmp_path)
    assert "<script>" not in page


def test_write_html_report_is_atomic(tmp_path):
    md = tmp_path / "report.md"
    md.write_text("# run\n\ntext\n")
    target = write_html_report(md)
    assert target == tmp_path / "report.html"
    assert "<title>run</title>" in target.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html", "report.md"]


@pytest.fixture(scope="module")
def unicycle_run(tmp_path_factory):
    from stratopt.config import load_run
    from stratopt.pipeline import solve_run, write_outputs

    out = tmp_path_factory.mktemp("uni") / "run"
    outcome = solve_run(load_run(CONFIGS / "unicycle.yaml"), out)
    write_outputs(outcome, out)
    return out


def test_report_has_model_brackets_formal_ode_and_figures(unicycle_run):
    text = (unicycle_run / "report.md").read_text()
    for fragment in (
        "## Model",
        "x' = v*cos(th)",
        "th' = w",
        "## Bottom stratified system and P. Hall elements",
        "[1,2] = ",
        "## Formal ODE (backward P. Hall coordinates)",
        "h3' = h1*v2 + v3",
        "## Timing",
        "| # | kind | error |",
        "![path.png](path.png)",
    ):
        assert fragment in text, fragment
    html = (unicycle_run / "report.html").read_text()
    assert "data:image/png;base64," in html and "<table>" in html


def test_report_of_a_stratified_problem_has_contacts_and_gait(tmp_path):
    from stratopt.config import load_run
    from stratopt.pipeline import solve_run
    from stratopt.report.summary import run_report

    outcome = solve_run(load_run(CONFIGS / "hexapod_constant.yaml"), tmp_path / "h")
    text = run_report(outcome)
    for fragment in (
        "`phi_c1(x) = h1`",
        "Stratum `S1` (contacts: c1)",
        "x' = u1*cos(th)",
        "B_5 = [1,2] = (-2*l*sin(th))*d/dx + (2*l*cos(th))*d/dy",
        "h5' = h1*v2 + v5",
        "## Gait",
        "| S12 | c1, c2 |",
    ):
        assert fragment in text, fragment
