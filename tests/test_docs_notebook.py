"""The narrated example docs/examples/hexapod_notebook.py (jupytext percent format) runs.

It is executed as a script in a fresh interpreter (what running its cells in order does); its
own assertions check the plan (converged, end state at the goal, re-simulation ok), and this test
checks what it prints and writes.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "docs" / "examples" / "hexapod_notebook.py"


def test_notebook_has_narrated_cells() -> None:
    text = NOTEBOOK.read_text(encoding="utf-8")
    assert "format_name: percent" in text
    cells = re.findall(r"^# %%(.*)$", text, re.M)
    markdown = [c for c in cells if "[markdown]" in c]
    assert len(cells) >= 12 and len(markdown) >= 6


def test_notebook_runs(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, str(NOTEBOOK), str(tmp_path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-4000:]
    out = done.stdout
    assert "status converged" in out and "re-simulation gap" in out and "ok True" in out
    assert len(re.findall(r"^t = .* segment .* on ", out, re.M)) == 7
    for name in ("path", "inputs", "states", "strata", "errors"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000, name
    html = (tmp_path / "run" / "report.html").read_text(encoding="utf-8")
    assert "<math" in html and "stratopt-data" in html
