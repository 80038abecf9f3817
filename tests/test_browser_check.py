"""The browser check (tools/browser_check.py): headless Chromium, the network off.

Skipped when no Chromium is installed (Debian: ``apt-get install chromium``). With it:

* a page made to fail (a remote image, a script error, a console error, an element wider than
  the viewport) is caught on each count, so the check can fail;
* the hexapod report and three docs pages pass: no console error, no request outside the page's
  own files, no page wider than 1280 px, equations typeset, the report's figures zoom and hover.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("browser_check", ROOT / "tools" / "browser_check.py")
browser_check = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("browser_check", browser_check)  # its dataclasses look their module up
_spec.loader.exec_module(browser_check)

BROWSER = browser_check.find_browser()
pytestmark = pytest.mark.skipif(
    BROWSER is None, reason="no Chromium on PATH (Debian: apt-get install chromium)"
)

BAD_PAGE = """<!DOCTYPE html><html><head><meta charset="utf-8"><title>bad</title></head><body>
<img src="https://example.invalid/tracker.png" alt="">
<div style="width: 3000px; height: 10px; background: #ccc"></div>
<script>console.error("a console error"); undefinedFunction();</script>
</body></html>
"""


def test_the_check_catches_a_bad_page(tmp_path: Path) -> None:
    (tmp_path / "bad.html").write_text(BAD_PAGE)
    tools = browser_check.DevTools(BROWSER, tmp_path / "profile")
    try:
        result = browser_check.check_page(
            tools, "bad", (tmp_path / "bad.html").as_uri(), tmp_path / "shots", {"bad": ""}
        )
    finally:
        tools.close()
    text = "\n".join(result.problems)
    assert "request to a remote URL: https://example.invalid/tracker.png" in text
    assert "console error: a console error" in text
    assert "uncaught exception" in text and "undefinedFunction" in text
    assert "page wider than its viewport" in text
    assert (tmp_path / "shots" / "bad.png").stat().st_size > 1000


@pytest.mark.slow
def test_report_and_docs_pass_in_a_browser_offline(tmp_path: Path) -> None:
    results = browser_check.check_all(tmp_path / "shots", tmp_path / "work", BROWSER)
    assert [r.name for r in results] == ["report", *browser_check.DOCS_PAGES]
    for r in results:
        assert r.problems == [], (r.name, r.problems)
        assert r.metrics["scrollWidth"] <= browser_check.VIEWPORT[0]
    report = results[0]
    assert "segment" in report.metrics["hover"] and "stratum" in report.metrics["hover"]
    shots = {p.name for r in results for p in r.screenshots}
    assert {"report_equations.png", "report_interactive.png", "api_reference.png"} <= shots
