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
  does not show otherwise (so a figure added to ``results/`` appears in the gallery).
"""

from __future__ import annotations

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


def generated_pages() -> dict[str, str]:
    """The generated pages by their path in the docs (``reference.md``, ``cli.md``)."""
    from stratopt.config.reference import cli_help, render_cli, render_reference

    return {
        "reference.md": render_reference(),
        "cli.md": render_cli(cli_help()),
    }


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
    return markdown


def other_figures(markdown: str) -> str:
    """A Markdown list of links to the result figures that ``markdown`` does not link yet."""
    shown = set(re.findall(r"results/[^)\s\"]+", markdown))
    rest = [p.as_posix() for p in result_figures() if p.as_posix() not in shown]
    if not rest:
        return "None: every figure in `results/` is shown above."
    return "\n".join(f"- [`{p}`]({p})" for p in rest)
