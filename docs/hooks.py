"""mkdocs hooks of the stratopt documentation (``hooks:`` in ``mkdocs.yml``).

* ``reference.md`` and ``cli.md`` are generated at every build, from the schemas
  (:func:`stratopt.config.reference.render_reference`) and from the ``stratopt`` command
  (:func:`stratopt.config.reference.render_cli`), so they cannot drift from the code;
* the figures of the committed results (``results/**/*.png``, ``*.gif``) are added to the site
  under ``results/`` without being copied into ``docs/``, and so is every other repository file
  that a top-level page links as ``../path`` (a config, a problem file); such links also work
  when the Markdown is read in the repository, and are rewritten to the site's copy; a link to a
  missing file fails ``mkdocs build --strict``;
* ``<!-- include results/SUMMARY.md table -->`` in a page is replaced by the table of
  ``results/SUMMARY.md``, and ``<!-- other result figures -->`` by every result figure the page
  does not show otherwise (so a figure added to ``results/`` appears in the gallery);
* math is typeset at build time, offline: ``$...$`` and ``$$...$$`` (pymdownx.arithmatex, generic
  mode) and ```` ```math ```` blocks become presentation MathML (latex2mathml), which browsers
  render natively; ``models.md`` is generated from the SymPy expressions of two bundled models;
* code is highlighted at build time by Pygments (pymdownx.highlight); its stylesheet
  ``css/pygments.css`` and ``css/stratopt.css`` (MathML fonts, wrapping table cells) are
  generated, so no page loads anything from another host.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

from mkdocs.config.defaults import MkDocsConfig
from mkdocs.structure.files import File, Files
from mkdocs.structure.pages import Page

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
FIGURE_SUFFIXES = (".png", ".gif", ".svg")
SUMMARY_MARKER = "<!-- include results/SUMMARY.md table -->"
OTHERS_MARKER = "<!-- other result figures -->"
_UP_LINK = re.compile(r"(\]\(|src=\")\.\./([^)\"#\s]+)")
DOCS = Path(__file__).resolve().parent
PYGMENTS_CSS = "css/pygments.css"
SITE_CSS = "css/stratopt.css"
SITE_STYLE = """
/* stratopt: MathML typeset with an OpenType math font; tables wrap inside the page. */
math { font-family: "STIX Two Math", "Cambria Math", "Latin Modern Math",
       "DejaVu Math TeX Gyre", math; }
math[display="block"] { display: block; overflow-x: auto; margin: 0.6em 0; font-size: 1.08em; }
mtd[columnalign="left"] { text-align: left; }
mtd[columnalign="right"] { text-align: right; }
.wy-nav-content { max-width: 1000px; }
.wy-table-responsive { overflow: visible; }
.wy-table-responsive table td, .wy-table-responsive table th,
.rst-content table.docutils td, .rst-content table.docutils th { white-space: normal; }
.wy-table-responsive table td, .rst-content table.docutils td { overflow-wrap: break-word; }
.wy-table-responsive table td:last-child, .rst-content table.docutils td:last-child {
  overflow-wrap: anywhere; }
.wy-table-responsive table th, .rst-content table.docutils th { word-break: keep-all; }
.rst-content table.docutils, .wy-table-responsive table { table-layout: auto; width: 100%; }
.rst-content code { overflow-wrap: anywhere; }
.rst-content td:first-child code { white-space: nowrap; overflow-wrap: normal; }
"""
MODEL_PAGES = {"hexapod_constant": "Hexapod (the paper's section 4)", "unicycle": "Unicycle"}
"""Runs whose model, brackets, formal ODE and objective ``models.md`` shows (from SymPy)."""
_ARITHMATEX = re.compile(
    r'<(?P<tag>span|div) class="arithmatex">\s*(?:\\\((?P<inline>.*?)\\\)|\\\[(?P<block>.*?)\\\])\s*</(?P=tag)>',
    re.S,
)
_ROLE = re.compile(r":(?:class|func|meth|attr|mod|exc|data|obj):(<code>)~?")
_MATH_ROLE = re.compile(r":math:<code>(.*?)</code>", re.S)
_MATH_DIRECTIVE = re.compile(r"<p>\.\. math:: (.*?)</p>", re.S)
_MATH_FENCE = re.compile(r"^```math\n(?P<body>.*?)^```\s*$", re.S | re.M)


def generated_pages() -> dict[str, str]:
    """The generated pages by their path in the docs (``reference.md``, ``cli.md``,
    ``models.md``) and the generated stylesheets."""
    from pygments.formatters import HtmlFormatter

    from stratopt.config.reference import cli_help, render_cli, render_reference

    return {
        "reference.md": render_reference(),
        "cli.md": render_cli(cli_help()),
        "models.md": models_page(),
        PYGMENTS_CSS: HtmlFormatter(style="default").get_style_defs(".highlight"),
        SITE_CSS: SITE_STYLE,
    }


def models_page() -> str:
    """The equations of the runs of :data:`MODEL_PAGES`, from their SymPy expressions: each
    stratum's dynamics, the generators and brackets LS uses as vector fields, the formal ODE in
    backward P. Hall coordinates and the objective (the sections of ``report.md``)."""
    from stratopt.config import load_run
    from stratopt.pipeline import compile_run
    from stratopt.report.model import (
        brackets_markdown,
        formal_ode_markdown,
        model_markdown,
        objective_markdown,
    )

    lines = [
        "# Model equations",
        "",
        "Generated at every build from the SymPy expressions of bundled runs, with the functions",
        "that write the mathematics sections of `report.md` and `report.html`",
        "(`stratopt.report.model`): the dynamics of every stratum, the generators of the bottom",
        "stratified system and the brackets LS uses as vector fields, the formal ODE in backward",
        "P. Hall coordinates and the objective. Conventions: [Mathematics](mathematics.md).",
        "",
    ]
    for run_name, title in MODEL_PAGES.items():
        run = load_run(ROOT / "configs" / f"{run_name}.yaml")
        outcome = _model_outcome(run, compile_run(run))  # the model from the disk cache
        lines += [f"## {title}", "", f"Run `configs/{run_name}.yaml`.", ""]
        sections = [
            *model_markdown(outcome.system),
            *brackets_markdown(outcome),
            *formal_ode_markdown(outcome),
            *objective_markdown(outcome.plan),
        ]
        plain = False  # the plain-text copies of the equations are left to report.md
        for line in sections:
            plain = plain or line == "```text"
            if not plain:
                lines.append(("#" + line) if line.startswith("## ") else line)
            elif line == "```":
                plain = False
    return "\n".join(lines) + "\n"


def _model_outcome(run, model):
    """What the report's mathematics sections read, without planning: the system, the bottom
    stratum of the start, the P. Hall elements of the extended system there, the order."""
    from types import SimpleNamespace

    import numpy as np

    planner = model.setup.planner
    x0 = np.asarray(run.start, dtype=float)
    elements = [planner.basis[i].name for i in planner.elements_at(x0)]
    plan = SimpleNamespace(info={"order": run.planner.order}, waypoints=[], segments=[])
    return SimpleNamespace(
        system=model.system, bottom=model.setup.bottom, elements=elements, plan=plan
    )


def mathml(tex: str, display: str) -> str:
    """Presentation MathML of LaTeX (latex2mathml)."""
    from latex2mathml.converter import convert

    return convert(html.unescape(tex).strip(), display=display)


def on_page_content(html_text: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    """Replace the math that arithmatex marked (``\\(...\\)``, ``\\[...\\]``) by MathML."""

    def convert(match: re.Match[str]) -> str:
        if match["inline"] is not None:
            return mathml(match["inline"], "inline")
        return mathml(match["block"], "block")

    html_text = _ARITHMATEX.sub(convert, html_text)
    # the docstrings' Sphinx roles (the API reference): :math:`...` typeset, the others code
    html_text = _MATH_ROLE.sub(lambda m: mathml(m[1], "inline"), html_text)
    html_text = _MATH_DIRECTIVE.sub(lambda m: mathml(m[1], "block"), html_text)
    return _ROLE.sub(r"\1", html_text)


def result_figures() -> list[Path]:
    """The committed result figures, relative to the repository root."""
    return sorted(
        p.relative_to(ROOT) for p in RESULTS.rglob("*") if p.suffix.lower() in FIGURE_SUFFIXES
    )


def summary_table() -> str:
    """The table of ``results/SUMMARY.md`` (its lines that start with ``|``)."""
    lines = (RESULTS / "SUMMARY.md").read_text(encoding="utf-8").splitlines()
    return "\n".join(line for line in lines if line.startswith("|"))


def linked_repository_files() -> list[Path]:
    """Files outside ``docs/`` that the top-level pages link as ``../path`` (not Markdown pages)."""
    found: set[Path] = set()
    for page in DOCS.glob("*.md"):
        for _, target in _UP_LINK.findall(page.read_text(encoding="utf-8")):
            path = ROOT / target
            if path.is_file() and path.suffix != ".md" and DOCS not in path.parents:
                found.add(path.relative_to(ROOT))
    return sorted(found)


def on_files(files: Files, config: MkDocsConfig) -> Files:
    """Add the generated pages, the result figures and the linked repository files."""
    for uri, content in generated_pages().items():
        if files.get_file_from_path(uri) is not None:
            raise RuntimeError(f"docs/{uri} is generated at build time; remove the file")
        files.append(File.generated(config, uri, content=content))
    for path in sorted({*result_figures(), *linked_repository_files()}):
        files.append(
            File(
                path.as_posix(),
                src_dir=str(ROOT),
                dest_dir=config["site_dir"],
                use_directory_urls=config["use_directory_urls"],
            )
        )
    return files


def on_post_template(output: str, template_name: str, config: MkDocsConfig) -> str:
    """Without ``site_url`` the theme's 404 page writes its search form's target as
    ``//search.html``, a protocol-relative URL naming the host ``search.html``; the site's own
    page is ``/search.html``."""
    return output.replace('action="//search.html"', 'action="/search.html"')


def on_page_markdown(markdown: str, page: Page, config: MkDocsConfig, files: Files) -> str:
    """Point ``../path`` links at the site's copies; include the summary table."""
    if "/" not in page.file.src_uri:  # a page at the top of docs/

        def local(match: re.Match[str]) -> str:
            target = match.group(2)
            if files.get_file_from_path(target) is None:
                return match.group(0)  # left as written: strict mode reports it
            return f"{match.group(1)}{target}"

        markdown = _UP_LINK.sub(local, markdown)
    if SUMMARY_MARKER in markdown:
        markdown = markdown.replace(SUMMARY_MARKER, summary_table())
    if OTHERS_MARKER in markdown:
        markdown = markdown.replace(OTHERS_MARKER, other_figures(markdown))
    return _MATH_FENCE.sub(lambda m: f"$$\n{m['body'].strip()}\n$$\n", markdown)


def other_figures(markdown: str) -> str:
    """A Markdown list of links to the result figures that ``markdown`` does not link yet."""
    shown = set(re.findall(r"results/[^)\s\"]+", markdown))
    rest = [p.as_posix() for p in result_figures() if p.as_posix() not in shown]
    if not rest:
        return "None: every figure in `results/` is shown above."
    return "\n".join(f"- [`{p}`]({p})" for p in rest)
