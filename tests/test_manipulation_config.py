"""Errors in finger-relocation YAML name the file, the line and the field (issue 14, item 4).

Every bundled kind of file (a multi-surface problem, a regrasp problem, a relocation run, a
regrasp run) is broken in three ways: a value of the wrong type, an unknown key and a missing
required key; the loader's :class:`~stratopt.config.ConfigError` must point at the line of the
offending entry (the parent mapping's line for a missing key) and name the field.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from stratopt.config import ConfigError
from stratopt.config.relocation import (
    load_manipulation_problem,
    load_regrasp_run,
    load_relocation_run,
)

ROOT = Path(__file__).resolve().parents[1]
STAIR_PROBLEM = ROOT / "problems" / "stair_climb.yaml"
REGRASP_PROBLEM = ROOT / "problems" / "regrasp.yaml"
STAIR_RUN = ROOT / "configs" / "stair_climb.yaml"
REGRASP_RUN = ROOT / "configs" / "regrasp.yaml"

# (file, loader, old text, new text, field named, text of the line the error points at)
CASES = {
    "problem A, wrong type": (
        STAIR_PROBLEM,
        load_manipulation_problem,
        "  min_contacts: 1",
        "  min_contacts: one",
        "manipulation.min_contacts",
        "min_contacts: one",
    ),
    "problem A, unknown key": (
        STAIR_PROBLEM,
        load_manipulation_problem,
        "  palm: [b, c]",
        "  palm: [b, c]\n  pam: [b]",
        "manipulation.pam",
        "pam: [b]",
    ),
    "problem A, missing key": (
        STAIR_PROBLEM,
        load_manipulation_problem,
        '    "2": {label: stair top, level: Z - H, domain: [X - x_s]}',
        '    "2": {label: stair top, domain: [X - x_s]}',
        "manipulation.surfaces.2.level",
        '"2": {label: stair top, domain: [X - x_s]}',
    ),
    "problem B, wrong type": (
        REGRASP_PROBLEM,
        load_manipulation_problem,
        "    weight: 1.0 ",
        "    weight: [1.0] ",
        "manipulation.load.weight",
        "weight: [1.0]",
    ),
    "problem B, unknown key": (
        REGRASP_PROBLEM,
        load_manipulation_problem,
        "  carrier_inputs: [v, w]",
        "  carrier_inputs: [v, w]\n  carrier: unicycle",
        "manipulation.carrier",
        "carrier: unicycle",
    ),
    "run A, wrong type": (
        STAIR_RUN,
        load_relocation_run,
        "  scan_points: 3 ",
        "  scan_points: 2.5 ",
        "options.scan_points",
        "scan_points: 2.5",
    ),
    "run A, unknown key": (
        STAIR_RUN,
        load_relocation_run,
        "direction: 1 ",
        "directions: 1 ",
        "directions",
        "directions: 1",
    ),
    "run A, missing key": (
        STAIR_RUN,
        load_relocation_run,
        'goal: {"1": "2", "2": "2"}',
        "",
        "goal",
        "name: stair_climb",
    ),
    "run B, wrong type": (
        REGRASP_RUN,
        load_regrasp_run,
        "belief: {A: 0.06, B: 0.03}",
        "belief: {A: 0.06, B: wide}",
        "belief.B",
        "belief: {A: 0.06, B: wide}",
    ),
    "run B, unknown key": (
        REGRASP_RUN,
        load_regrasp_run,
        "  corner_probes: 10 ",
        "  corner_probe: 10 ",
        "options.corner_probe",
        "corner_probe: 10",
    ),
    "run A, option of model B": (
        STAIR_RUN,
        load_relocation_run,
        "  scan_points: 3 ",
        "  scan_points: 3\n  corner_probes: 4 ",
        "options.corner_probes",
        "corner_probes: 4",
    ),
    "run B, option of model A": (
        REGRASP_RUN,
        load_regrasp_run,
        "  corner_probes: 10 ",
        "  corner_probes: 10\n  nominal_leg: 0.4 ",
        "options.nominal_leg",
        "nominal_leg: 0.4",
    ),
    "run B, missing key": (
        REGRASP_RUN,
        load_regrasp_run,
        'start_faces: {"1": "1", "2": "3"}',
        "",
        "start_faces",
        "name: regrasp",
    ),
}


def _broken(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text(encoding="utf-8")
    assert old in text, f"{source.name} no longer contains {old!r}"
    text = text.replace(old, new, 1)
    target = tmp_path / source.parent.name / source.name
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text, encoding="utf-8")
    for sibling in ("problems", "configs"):  # a run names its problem as ../problems/<file>
        (tmp_path / sibling).mkdir(exist_ok=True)
    for problem in (STAIR_PROBLEM, REGRASP_PROBLEM):
        copy = tmp_path / "problems" / problem.name
        if not copy.exists():
            copy.write_text(problem.read_text(encoding="utf-8"), encoding="utf-8")
    return target


@pytest.mark.parametrize("case", list(CASES))
def test_error_names_file_line_and_field(tmp_path, case):
    source, loader, old, new, field, line_text = CASES[case]
    path = _broken(tmp_path, source, old, new)
    with pytest.raises(ConfigError) as exc:
        loader(path)
    err = exc.value
    assert err.file is not None and Path(err.file).name == source.name, str(err)
    assert err.field == field, str(err)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert err.line is not None and line_text in lines[err.line - 1], str(err)
    assert f"{source.name}:{err.line}" in str(err)


def test_option_of_another_model_is_refused(tmp_path):
    """One options type (issue 14): an option the run's model does not use is named."""
    path = _broken(tmp_path, STAIR_RUN, "  scan_points: 3 ", "  scan_points: 3\n  speed: 1.0 ")
    with pytest.raises(ConfigError, match="option 'speed' is not used by a surfaces model"):
        load_relocation_run(path)


def test_regrasp_problem_missing_key(tmp_path):
    """Problem B, missing key: a regrasp problem without one of its required parameters names
    the section and the key (its schema requires only ``manipulation.kind``)."""
    path = _broken(tmp_path, REGRASP_PROBLEM, "  reach: 0.2 ", "  reac: 0.2 ")
    with pytest.raises(ConfigError) as exc:
        load_manipulation_problem(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    assert exc.value.field == "parameters" and "missing parameter 'reach'" in str(exc.value)
    assert lines[exc.value.line - 1].startswith("parameters:")
