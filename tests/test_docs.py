"""The documentation: it builds strictly, its reference covers the schemas, its tutorial runs.

* ``mkdocs build --strict`` (mkdocs of the running interpreter) into a temporary directory: broken
  links, missing anchors, missing result figures and pages left out of the nav all fail;
* every field of the run-config, problem and relocation schemas has a description and is on the
  page, and the bundled relocation files validate against their schemas;
* the YAML blocks of ``docs/tutorial.md`` marked ``<!-- file: ... -->`` are the example files, and
  every command in its ``bash`` blocks runs (exit 0) from a copy of the examples; the lines of a
  ``text`` block marked ``<!-- output -->`` appear in the output of the commands before it.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from stratopt.config import reference, schema

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
TUTORIAL = DOCS / "tutorial.md"
SCREENSHOTS = DOCS / "screenshots"  # tools/browser_check.py writes them
_BLOCK = re.compile(r"(?:<!-- (?P<tag>[^>]*?) -->\n)?```(?P<lang>\w*)\n(?P<body>.*?)```", re.S)


def _blocks(path: Path) -> list[tuple[str, str, str]]:
    """(tag, language, body) of every fenced block of a Markdown file, in order."""
    text = path.read_text(encoding="utf-8")
    return [(m["tag"] or "", m["lang"], m["body"]) for m in _BLOCK.finditer(text)]


def test_docs_build_strict(tmp_path: Path) -> None:
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml")]
        + ["-d", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-5000:]}"
    for page in ("tutorial", "mathematics", "reference", "cli", "relocation", "gallery"):
        assert (site / page / "index.html").is_file(), page
    ref = (site / "reference" / "index.html").read_text(encoding="utf-8")
    for name in ("max_iterations", "lift_height", "samples_per_segment", "state_velocity"):
        assert name in ref
    cli = (site / "cli" / "index.html").read_text(encoding="utf-8")
    assert "stratopt solve" in cli and "--output" in cli
    assert (site / "results" / "hexapod_constant" / "path.png").is_file()
    assert (site / "examples" / "tutorial_walker.yaml").is_file()
    assert not (site / "hooks.py").exists()


def test_every_schema_field_has_a_description() -> None:
    missing = reference.undocumented_fields()
    assert not missing, (
        "fields without a description (write a docstring under the field in "
        f"stratopt/config/schema.py): {', '.join(missing)}"
    )


def test_reference_lists_every_field() -> None:
    page = reference.render_reference()
    models = [schema.RunModel, schema.ProblemModel]
    models += [m for top in models[:2] for m in reference.nested_models(top)]
    for model in models:
        for name in model.model_fields:
            assert f"| `{name}` |" in page, f"{model.__name__}.{name}"
    from stratopt.timing.limits import LIMIT_KINDS

    for kind in LIMIT_KINDS:
        assert f"| `{kind}` |" in page


def test_reference_rows_carry_types_defaults_and_constraints() -> None:
    rows = {r.name: r for r in reference.model_rows(schema.PlannerOptions)}
    assert rows["order"].default == f"`{schema.DEFAULT_ORDER}`"
    assert rows["order"].constraint == f">= 1, <= {schema.MAX_ORDER}"
    assert rows["tolerance"].type == "number"
    assert rows["tolerance"].constraint == "> 0, >= 1e-15 (MIN_TOLERANCE)"  # stratopt.budget
    assert rows["max_iterations"].constraint == ">= 1, <= 1000 (MAX_ITERATIONS)"
    assert rows["elements"].type == "list of Hall element or null"
    refine = {r.name: r for r in reference.model_rows(schema.RefineOptions)}
    assert refine["duration_bounds"].type == "[number >= 0, number > 0]"
    assert refine["initial"].type.startswith("`warm` \\| `zeros`")
    run = {r.name: r for r in reference.model_rows(schema.RunModel)}
    assert run["name"].default == "required"
    assert "PlannerOptions" in run["planner"].type


def _relocation_models():
    from stratopt.config import relocation_schema

    tops = [getattr(relocation_schema, top) for _, top in reference.RELOCATION_SECTIONS]
    return tops, [m for top in tops for m in (top, *reference.nested_models(top))]


def test_reference_lists_every_relocation_field() -> None:
    """The relocation problems and runs are pydantic schemas: every field is on the page."""
    page = reference.render_reference()
    _, models = _relocation_models()
    for model in models:
        for name in model.model_fields:
            assert f"| `{name}` |" in page, f"{model.__name__}.{name}"
    assert "{#relocationoptions}" in page  # one options section for both models


def test_bundled_relocation_files_validate_against_the_schemas() -> None:
    """Every bundled manipulation problem and relocation run is an instance of its schema."""
    from stratopt.config import relocation_schema as rs
    from stratopt.config.kind import is_manipulation_problem, is_relocation_run
    from stratopt.config.yaml_positions import load_yaml

    problems = [p for p in sorted((ROOT / "problems").glob("*.yaml")) if is_manipulation_problem(p)]
    runs = [p for p in sorted((ROOT / "configs").glob("*.yaml")) if is_relocation_run(p)]
    assert problems and runs
    for path in problems:
        doc = load_yaml(path)
        regrasp = doc.data["manipulation"].get("kind") == rs.REGRASP_KIND
        doc.validate(rs.RegraspProblemModel if regrasp else rs.SurfacesProblemModel)
    for path in runs:
        doc = load_yaml(path)
        doc.validate(rs.RegraspRunModel if "start_faces" in doc.data else rs.RelocationRunModel)


def test_cli_page_follows_the_commands() -> None:
    data = reference.cli_help()
    names = [c["name"] for c in data["commands"]]
    assert {"solve", "check", "simulate"} <= set(names)
    page = reference.render_cli(data)
    for c in data["commands"]:
        assert f"## `stratopt {c['name']}`" in page
        assert c["help"].strip().splitlines()[0] in page  # the usage line


def test_tutorial_yaml_blocks_are_the_example_files() -> None:
    tagged = [(t, body) for t, lang, body in _blocks(TUTORIAL) if t.startswith("file:")]
    assert len(tagged) == 3
    for tag, body in tagged:
        path = DOCS / tag.split(":", 1)[1].strip()
        assert path.read_text(encoding="utf-8") == body, (
            f"{path.relative_to(ROOT)} differs from its block in docs/tutorial.md"
        )


def _tutorial_steps() -> list[tuple[list[str], list[str]]]:
    """(commands of a bash block, lines of the output excerpts after it) for each bash block."""
    steps: list[tuple[list[str], list[str]]] = []
    for tag, lang, body in _blocks(TUTORIAL):
        if lang == "bash":
            steps.append(([ln for ln in body.splitlines() if ln.strip()], []))
        elif tag == "output":
            steps[-1][1].extend(ln.strip() for ln in body.splitlines() if ln.strip())
    return steps


def test_tutorial_has_its_steps() -> None:
    steps = _tutorial_steps()
    assert [len(commands) for commands, _ in steps] == [1, 2, 1]
    assert steps[0][1], "the check excerpt"


@pytest.mark.parametrize("step", range(len(_tutorial_steps())))
def test_tutorial_commands_run(step: int, tmp_path: Path) -> None:
    """Each bash block of the tutorial runs (exit 0) from a copy of docs/examples, in order."""
    commands, excerpt = _tutorial_steps()[step]
    shutil.copytree(DOCS / "examples", tmp_path / "docs" / "examples")
    output = ""
    for line in commands:
        args = shlex.split(line)
        assert args[0] == "stratopt", f"tutorial command not run by the test: {line}"
        done = subprocess.run(
            [sys.executable, "-m", "stratopt", *args[1:]],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        assert done.returncode == 0, f"{line}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
        output += done.stdout
    for expected in excerpt:
        assert expected in output, f"tutorial excerpt not in the output of {commands}: {expected}"
    run = tmp_path / "results" / "tutorial_walk_refined"
    if any("tutorial_walk_refined" in c for c in commands):
        for name in ("plan.json", "report.md", "timing.png", "timed_trajectory.csv"):
            assert (run / name).is_file(), name
        report = (run / "report.md").read_text(encoding="utf-8")
        assert "refined (CasADi/IPOPT" in report and "time_optimal" in report


@pytest.mark.parametrize("page", ["index.md", "tutorial.md", "mathematics.md", "gallery.md"])
def test_pages_have_no_placeholders(page: str) -> None:
    text = (DOCS / page).read_text(encoding="utf-8")
    assert not re.search(r"\b(TODO|TBD|FIXME|lorem)\b", text, re.I)
    assert len(text.splitlines()) > 20


def _hooks():
    import importlib.util

    spec = importlib.util.spec_from_file_location("stratopt_docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_hooks_serve_results_and_linked_files_without_copies() -> None:
    hooks = _hooks()
    figures = [p.as_posix() for p in hooks.result_figures()]
    assert "results/hexapod_constant/path.png" in figures
    assert "results/regrasp/regrasp.gif" in figures
    linked = [p.as_posix() for p in hooks.linked_repository_files()]
    assert "problems/hexapod.yaml" in linked and "configs/hexapod_constant.yaml" in linked
    assert not any(p.startswith("docs/") or p.endswith(".md") for p in linked)
    # nothing duplicated from results/; docs/screenshots holds the browser check's own pictures
    copies = [p for p in [*DOCS.rglob("*.png"), *DOCS.rglob("*.gif")] if p.parent != SCREENSHOTS]
    assert not copies
    shown = "![a](results/hexapod_constant/path.png)"
    others = hooks.other_figures(shown)
    assert "results/hexapod_constant/path.png" not in others
    assert "results/hexapod_constant/gait.png" in others
    table = hooks.summary_table()
    assert table.startswith("| run |") and "hexapod_constant" in table


def test_tutorial_error_message_is_the_real_one(tmp_path: Path) -> None:
    """The tutorial's example of a mistake: its edit applied to the problem gives that message."""
    (tag, body) = next((t, b) for t, lang, b in _blocks(TUTORIAL) if t.startswith("error:"))
    old, new = re.fullmatch(r'error: replace "(.+)" by "(.+)"', tag).groups()
    text = (DOCS / "examples" / "tutorial_walker.yaml").read_text(encoding="utf-8")
    assert text.count(f"  {old}\n") == 1
    (tmp_path / "tutorial_walker.yaml").write_text(text.replace(f"  {old}\n", f"  {new}\n"))
    done = subprocess.run(
        [sys.executable, "-m", "stratopt", "check", "tutorial_walker.yaml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr.strip() == body.strip()


class _DocBase(schema.StrictModel):
    a: int = 1
    """Base text of a."""
    b: int = 2
    """Base text of b."""


class _DocChild(_DocBase):
    b: int = 3
    """Child text of b."""
    c: int = 4
    d: int = 5
    """Text of d,
    on two lines."""


def test_attribute_docstrings_follow_the_fields_and_their_overrides() -> None:
    from stratopt.config.reference import attribute_docstrings

    docs = attribute_docstrings(_DocChild)
    assert docs == {
        "a": "Base text of a.",
        "b": "Child text of b.",
        "d": "Text of d,\non two lines.",
    }
