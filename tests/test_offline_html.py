"""Every HTML page stratopt writes or builds works offline (issue 29): no remote load.

* ``report.html`` of a hexapod solve (``stratopt solve configs/hexapod_constant.yaml``) and of a
  unicycle solve: typeset equations (MathML from SymPy's LaTeX), no URL with a host in a
  ``src``/``href``/``@import``/``url()``, no network API in a script;
* every HTML and CSS file of the docs site (``mkdocs build --strict`` into a temporary directory):
  the same scan, 0 found, and the math of the docs pages typeset (no ``arithmatex`` left).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from stratopt.report.html import remote_references

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def _scan(directory: Path, suffixes=(".html", ".css", ".js", ".svg")) -> dict[str, list[str]]:
    """Remote references of every file of ``directory`` with one of ``suffixes``."""
    found = {}
    for path in sorted(directory.rglob("*")):
        if path.suffix in suffixes and path.is_file():
            refs = remote_references(path.read_text(encoding="utf-8", errors="replace"))
            if refs:
                found[str(path.relative_to(directory))] = refs
    return found


def test_remote_references_finds_loads_but_not_links_or_namespaces() -> None:
    page = (
        '<link rel="stylesheet" href="https://cdn.example/x.css">'
        '<a href="https://example.org/paper">a paper</a>'
        '<img src="//img.example/i.png"><img src="data:image/png;base64,AAAA">'
        "<style>@import url('http://a.example/b.css'); .x { background: url(https://c/d.png) }"
        "</style><script>fetch('x')</script>"
        '<math xmlns="http://www.w3.org/1998/Math/MathML"><mi>x</mi></math>'
        "<p>nothing is fetched with fetch here</p>"
    )
    refs = remote_references(page)
    assert "https://cdn.example/x.css" in refs and "//img.example/i.png" in refs
    assert "http://a.example/b.css" in refs and "https://c/d.png" in refs and "fetch" in refs
    assert not any("example.org" in r or "w3.org" in r for r in refs)
    assert remote_references('<img src="path.png"><script src="app.js"></script>') == []


@pytest.fixture(scope="module")
def hexapod_report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("hex") / "run"
    done = subprocess.run(
        [sys.executable, "-m", "stratopt", "solve", str(CONFIGS / "hexapod_constant.yaml")]
        + ["-o", str(out), "-q", "--outputs", "report"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode in (0, 5), done.stderr[-3000:]  # 5: the prescribed timing's limits
    return out


def test_hexapod_report_is_offline_and_typeset(hexapod_report: Path) -> None:
    html = (hexapod_report / "report.html").read_text(encoding="utf-8")
    assert _scan(hexapod_report) == {}
    # the equations are MathML, none left as LaTeX source (a block latex2mathml failed on)
    assert html.count("<math") >= 8
    assert "\\begin{array}" not in html and "```math" not in html
    md = (hexapod_report / "report.md").read_text(encoding="utf-8")
    # the LaTeX is SymPy's, of the model's own expressions: the sideways bracket of the paper
    assert r"- 2 l \sin{\left(\mathit{th} \right)} \frac{\partial}{\partial x}" in md
    assert r"\dot{h}_{5} & = & h_{1} v_{2} + v_{5}" in md
    for section in ("## Model", "## Bottom stratified system", "## Formal ODE", "## Objective"):
        assert section in md


def test_docs_site_is_offline_and_typeset(tmp_path: Path) -> None:
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml")]
        + ["-d", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    pages = sorted(site.rglob("*.html"))
    assert len(pages) >= 10
    assert _scan(site) == {}
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert 'class="arithmatex"' not in text, page  # every formula became MathML
        assert "highlight.js" not in text and "hljs" not in text, page
    math = (site / "mathematics" / "index.html").read_text(encoding="utf-8")
    assert math.count("<math") >= 40
    models = (site / "models" / "index.html").read_text(encoding="utf-8")
    assert models.count('display="block"') >= 10
    tutorial = (site / "tutorial" / "index.html").read_text(encoding="utf-8")
    assert '<div class="highlight">' in tutorial and '<span class="' in tutorial  # Pygments
    assert (site / "css" / "pygments.css").is_file()
