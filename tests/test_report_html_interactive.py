"""Interactive figures of report.html (issue 29, item 4): inline SVG drawn by stratopt's own
script from data inline in the page, built from the run's plan.json and trajectory.csv.

What a browser does with the page (console errors, requests, hover, width) is checked by
``tools/browser_check.py`` (tests/test_browser_check.py, skipped without Chromium).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from stratopt.report.html import markdown_to_html, remote_references, write_html_report
from stratopt.report.interactive import MAX_SAMPLES, figure_data, interactive_section

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCRIPT = ROOT / "stratopt" / "report" / "interactive.js"
_DATA = re.compile(r'<script type="application/json" id="stratopt-data">(.*?)</script>', re.S)


@pytest.fixture(scope="module")
def hexapod_run(tmp_path_factory) -> Path:
    from stratopt.config import load_run
    from stratopt.pipeline import solve_run, write_outputs

    out = tmp_path_factory.mktemp("hex") / "run"
    outcome = solve_run(load_run(CONFIGS / "hexapod_constant.yaml"), out)
    write_outputs(outcome, out, "report")
    return out


def test_figure_data_is_the_plan_and_its_resimulation(hexapod_run: Path) -> None:
    plan = json.loads((hexapod_run / "plan.json").read_text())
    data = figure_data(hexapod_run)
    assert data is not None
    segs = data["segs"]
    bounds = np.concatenate([[0.0], np.cumsum([s["duration"] for s in plan["segments"]])])
    np.testing.assert_allclose(segs["t0"], bounds[:-1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(segs["t1"], bounds[1:], rtol=1e-9, atol=1e-12)
    assert [data["strata"][k] for k in segs["stratum"]] == [s["stratum"] for s in plan["segments"]]
    assert segs["label"] == [s["label"] for s in plan["segments"]]
    np.testing.assert_allclose(segs["u"], [s["u"] for s in plan["segments"]], rtol=1e-9)
    np.testing.assert_allclose(segs["ue"], segs["u"])  # no ramps in this plan: u_end = u
    np.testing.assert_allclose(data["wp"]["err"], plan["errors"], rtol=1e-9)
    np.testing.assert_allclose(
        data["wp"]["t"], bounds[[w["segment_end"] for w in plan["waypoints"]]], rtol=1e-9
    )
    rows = (hexapod_run / "trajectory.csv").read_text().splitlines()[1:]
    assert len(data["t"]) <= MAX_SAMPLES + 1
    last = rows[-1].split(",")
    assert data["t"][-1] == pytest.approx(float(last[0]), rel=1e-9)
    np.testing.assert_allclose(data["x"][-1], [float(v) for v in last[3:10]], rtol=1e-9, atol=1e-12)
    assert data["states"] == plan["state_names"] and data["inputs"] == plan["input_names"]


def test_report_embeds_the_figures_data_and_script(hexapod_run: Path) -> None:
    page = (hexapod_run / "report.html").read_text(encoding="utf-8")
    found = _DATA.findall(page)
    assert len(found) == 1
    assert json.loads(found[0]) == figure_data(hexapod_run)
    for fig in ("so-path", "so-inputs", "so-states", "so-strata", "so-errors", "so-segments"):
        assert f'id="{fig}"' in page, fig
    assert SCRIPT.read_text(encoding="utf-8") in page  # the script inline, not linked
    # the interactive figures come before the static ones, which stay (for papers)
    assert page.index("Interactive figures") < page.index("<h2>Figures</h2>")
    assert page.count("data:image/png;base64,") >= 2
    assert remote_references(page) == []


def test_payload_cannot_close_its_script(tmp_path: Path, hexapod_run: Path) -> None:
    """A label with ``</script>`` stays data (the JSON escapes ``</``)."""
    run = tmp_path / "run"
    shutil.copytree(hexapod_run, run)
    plan = json.loads((run / "plan.json").read_text())
    plan["segments"][0]["label"] = "</script><script>alert(1)</script>"
    (run / "plan.json").write_text(json.dumps(plan))
    section = interactive_section(run)
    payload = _DATA.search(section).group(1)
    assert "</script" not in payload
    assert json.loads(payload)["segs"]["label"][0] == plan["segments"][0]["label"]


def test_no_interactive_section_without_a_plan(tmp_path: Path) -> None:
    (tmp_path / "report.md").write_text("# compare\n\n## Figures\n\ntext\n")
    page = write_html_report(tmp_path / "report.md").read_text()
    assert "stratopt-data" not in page and "Interactive figures" not in page
    (tmp_path / "plan.json").write_text("{not json")
    (tmp_path / "trajectory.csv").write_text("t,segment,stratum,x\n0,0,S,0\n")
    assert interactive_section(tmp_path) == ""
    assert "so-path" not in markdown_to_html("# x\n", tmp_path)


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
def test_script_parses() -> None:
    done = subprocess.run(
        ["node", "--check", str(SCRIPT)], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stderr
