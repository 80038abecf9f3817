"""``report.html``: a self-contained HTML rendering of a run's ``report.md``.

Markdown is converted with markdown-it-py (CommonMark plus tables); every image whose file lies in
the run directory (``path.png``, ``gait.png``, ``animation.gif``, ...) is embedded as a ``data:`` URI,
so the HTML file can be moved or mailed alone. The file is written atomically.

Equations: a ```` ```math ```` block (LaTeX, as :mod:`stratopt.report.model` prints it from
SymPy) becomes presentation MathML (latex2mathml), which browsers typeset natively: nothing is
loaded from the network; a ```` ```text ```` block, the same equations in plain text, is folded
under it. Nothing the page references lies outside the file.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from pathlib import Path

from markdown_it import MarkdownIt
from markdown_it.renderer import RendererHTML

from stratopt.io import write_text_atomic

__all__ = [
    "figure_section",
    "latex_to_mathml",
    "markdown_to_html",
    "remote_references",
    "write_html_report",
]

MIME_TYPES = {
    ".png": "image/png",
    ".gif": "image/gif",
    ".svg": "image/svg+xml",
    ".jpg": "image/jpeg",
}
TIMING_FIGURE = "timing.png"
"""The figure of a retimed run (velocities and accelerations against the limits)."""
MAX_EMBEDDED_BYTES = 8_000_000
"""Images larger than this are linked instead of embedded."""
STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; }
th { background: #f2f2f2; }
code, pre { font-family: ui-monospace, monospace; font-size: 0.88rem; }
pre { background: #f7f7f7; padding: 0.6rem; overflow-x: auto; }
img { max-width: 100%; }
math { font-family: "STIX Two Math", "Cambria Math", "Latin Modern Math", "DejaVu Math TeX Gyre",
       math; }
mtd[columnalign="left"] { text-align: left; }
mtd[columnalign="right"] { text-align: right; }
math[display="block"] { display: block; overflow-x: auto; padding: 0.4rem 0; font-size: 1.05rem; }
details.plain > summary { color: #666; font-size: 0.85rem; cursor: pointer; }
td { overflow-wrap: anywhere; }
"""
MATH_FENCE = "math"
TEXT_FENCE = "text"
FIGURES_HEADING = "<h2>Figures</h2>"
"""The static figures' section, which the interactive figures precede."""


def _data_uri(path: Path) -> str | None:
    mime = MIME_TYPES.get(path.suffix.lower())
    if mime is None or not path.is_file() or path.stat().st_size > MAX_EMBEDDED_BYTES:
        return None
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


_REMOTE = r"(?:[a-zA-Z][a-zA-Z0-9+.-]*:)?//[^\s\"'<>()]+"
_LOADS = (
    # src=, srcset=, data= (object), poster=, action=, and href= of <link> (stylesheets, icons)
    re.compile(
        r"<(?!a[\s>])[a-zA-Z][^>]*?\s(?:src|srcset|data|poster|href|action)\s*=\s*[\"']?\s*"
        r"(" + _REMOTE + r")",
        re.S,
    ),
    re.compile(r"@import\s+(?:url\()?\s*[\"']?\s*(" + _REMOTE + r")"),
    re.compile(r"url\(\s*[\"']?\s*(" + _REMOTE + r")"),
)
_SCRIPT = re.compile(r"<script\b[^>]*>(.*?)</script>", re.S | re.I)
_NETWORK_API = re.compile(
    r"\b(?:fetch|XMLHttpRequest|importScripts|WebSocket|EventSource|sendBeacon)\b"
)


def remote_references(text: str) -> list[str]:
    """What an HTML or CSS text would load from another host: URLs with a host (``https://``,
    ``http://``, ``//host``) in ``src``, ``srcset``, ``data``, ``poster``, ``action`` or the
    ``href`` of any element but ``<a>`` (a link the reader may follow is not a load), in
    ``@import`` and ``url()``, and any use of a script's network API (``fetch``,
    ``XMLHttpRequest``, ...). An empty list: the page works offline."""
    found = [m.group(1) for pattern in _LOADS for m in pattern.finditer(text)]
    for script in _SCRIPT.finditer(text):
        found += [m.group(0) for m in _NETWORK_API.finditer(script.group(1))]
    return found


def latex_to_mathml(tex: str, display: str = "block") -> str:
    """Presentation MathML of LaTeX ``tex`` (``display`` ``block`` or ``inline``).

    A formula latex2mathml cannot read is shown as its LaTeX source in a ``<pre>`` block (the
    page still opens; the source is what the Markdown says)."""
    from latex2mathml.converter import convert

    try:
        return convert(tex.strip(), display=display)
    except Exception:  # noqa: BLE001 - any parse failure of the converter shows the source
        return f"<pre>{html.escape(tex)}</pre>"


def _fence(self, tokens, idx, options, env) -> str:
    token = tokens[idx]
    info = token.info.strip()
    if info == MATH_FENCE:
        return f'<div class="equation">{latex_to_mathml(token.content)}</div>\n'
    if info == TEXT_FENCE:
        return (
            '<details class="plain"><summary>as plain text</summary>'
            f"<pre><code>{html.escape(token.content)}</code></pre></details>\n"
        )
    return RendererHTML.fence(self, tokens, idx, options, env)


def markdown_to_html(
    text: str, directory: Path | None = None, title: str = "report", interactive: str = ""
) -> str:
    """A standalone HTML page of Markdown ``text``.

    Parameters
    ----------
    text : str
        The Markdown.
    directory : Path, optional
        Where relative image paths are resolved; images found there are embedded.
    title : str
        The page title.
    interactive : str
        HTML of the interactive figures (:func:`stratopt.report.interactive.interactive_section`),
        placed before the ``Figures`` section (the static images), or at the end.
    """
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    md.add_render_rule("fence", _fence)
    tokens = md.parse(text)
    for token in tokens:
        for child in token.children or ():
            if child.type != "image" or directory is None:
                continue
            src = str(child.attrGet("src") or "")
            if not src or "://" in src or src.startswith(("data:", "/")):
                continue
            uri = _data_uri(Path(directory) / src)
            if uri is not None:
                child.attrSet("src", uri)
    body = md.renderer.render(tokens, md.options, {})
    style = STYLE
    if interactive:
        from stratopt.report.interactive import STYLE as INTERACTIVE_STYLE

        style += INTERACTIVE_STYLE
        marker = FIGURES_HEADING
        body = (
            body.replace(marker, interactive + "\n" + marker, 1)
            if marker in body
            else body + interactive + "\n"
        )
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>{style}</style>\n</head>\n<body>\n"
        f"{body}</body>\n</html>\n"
    )


def figure_section(directory: Path, figures: Sequence[tuple[str, str]]) -> str:
    """A Markdown ``## Figures`` section: one image per ``(file, caption)`` that exists in
    ``directory`` (a figure a run did not write is left out), plus ``timing.png`` when the run
    was retimed; :func:`write_html_report` embeds them in ``report.html``."""
    names = [*figures, (TIMING_FIGURE, "timing under the actuator limits")]
    present = [(name, caption) for name, caption in names if (Path(directory) / name).is_file()]
    if not present:
        return ""
    lines = ["", "## Figures", ""]
    for name, caption in present:
        lines += [f"![{caption}]({name})", ""]
    return "\n".join(lines)


def write_html_report(markdown_path: Path, html_path: Path | None = None) -> Path:
    """Convert ``report.md`` (images resolved next to it) into ``report.html``, atomically, with
    the interactive figures of the run when ``plan.json`` and ``trajectory.csv`` lie beside it
    (:mod:`stratopt.report.interactive`)."""
    from stratopt.report.interactive import interactive_section

    markdown_path = Path(markdown_path)
    target = Path(html_path) if html_path is not None else markdown_path.with_suffix(".html")
    text = markdown_path.read_text(encoding="utf-8")
    first = text.lstrip().splitlines()[0] if text.strip() else "report"
    page = markdown_to_html(
        text,
        markdown_path.parent,
        first.lstrip("# ").strip(),
        interactive_section(markdown_path.parent),
    )
    write_text_atomic(target, page)
    return target
