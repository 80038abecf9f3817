"""The ``drawing:`` section of problem files: the bundled ones load, bad ones give file/line/field."""

from __future__ import annotations

import pytest

from stratopt.config import ConfigError, load_problem

from .conftest import PROBLEMS, run_cli

HEXAPOD = (PROBLEMS / "hexapod.yaml").read_text()


@pytest.mark.parametrize("name", ["hexapod", "tetrapod"])
def test_bundled_drawings_load(name):
    spec = load_problem(PROBLEMS / f"{name}.yaml")
    assert spec.drawing is not None
    frame = spec.drawing.frame([0.0] * len(spec.states), spec.parameter_values)
    assert len(frame["body"]) >= 3
    assert sum(len(g) for g in frame["legs"]) == 6


def _line_of(text: str, fragment: str) -> int:
    for i, line in enumerate(text.splitlines(), start=1):
        if fragment in line:
            return i
    raise AssertionError(fragment)


BAD = [
    # (replace this, with this, field, reason fragment)
    (
        "angle: -pi/2 - phi1}",
        "angle: -pi/2 - psi1}",
        "drawing.leg_groups[0].legs[1].angle",
        "unknown name",
    ),
    ("contact: c1\n", "contact: c9\n", "drawing.leg_groups[0].contact", "unknown contact"),
    ("color: tab:blue", "color: not-a-colour", "drawing.leg_groups[0].color", "colour"),
    (
        "length: 0.22\n      color: tab:orange",
        "length: -0.1\n      color: tab:orange",
        "drawing.leg_groups[1].length",
        "> 0",
    ),
    (
        "angle: pi/3 + phi1}",
        "angle: pi/3 + phi1, bogus: 1}",
        "drawing.leg_groups[0].legs[0].bogus",
        "unknown key 'bogus'",
    ),
    (
        "attach: [0.25, 0.13], angle: pi/3",
        "attach: [phi1, 0.13], angle: pi/3",
        "drawing.leg_groups[0].legs[0].attach[0]",
        "unknown name",
    ),
    (
        "heading: th}",
        "heading: th.__class__}",
        "drawing.pose.heading",
        "",
    ),
    (
        "body: [[0.32, 0.1], [0.2, 0.16], [-0.2, 0.16],",
        "body: [[0.32, 0.1], [0.2, 0.16]]\n  unused: [[-0.2, 0.16],",
        "drawing.unused",
        "unknown key 'unused'",
    ),
    ("  pose: {x: x, y: y, heading: th}\n", "", "drawing.pose", "missing required key 'pose'"),
    ("color: tab:blue", "color: [1, 2]", "drawing.leg_groups[0].color", "string"),
]


@pytest.mark.parametrize(("old", "new", "field", "reason"), BAD)
def test_bad_drawing_names_file_line_and_field(tmp_path, old, new, field, reason):
    assert old in HEXAPOD
    text = HEXAPOD.replace(old, new, 1)
    path = tmp_path / "hexapod_bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_problem(path)
    err = info.value
    message = str(err)
    assert err.file == str(path)
    assert err.line is not None and err.line >= _line_of(text, "drawing:")
    assert message.startswith(f"{path}:{err.line}")
    assert err.field is not None and err.field.startswith(field), (err.field, message)
    assert reason in message, message


def test_body_needs_three_points(tmp_path):
    text = HEXAPOD.replace(
        "body: [[0.32, 0.1], [0.2, 0.16], [-0.2, 0.16], [-0.32, 0.1], [-0.32, -0.1], [-0.2, -0.16], "
        "[0.2, -0.16], [0.32, -0.1]]",
        "body: [[0.32, 0.1], [0.2, 0.16]]",
    )
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="at least 3 points") as info:
        load_problem(path)
    assert info.value.line == _line_of(text, "body:")
    assert info.value.field == "drawing.body"


def test_bad_drawing_on_the_command_line(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(HEXAPOD.replace("angle: -pi/2 - phi1}", "angle: -pi/2 - psi1}"))
    proc = run_cli("check", str(path))
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in proc.stderr
    line = _line_of(path.read_text(), "psi1")
    assert f"{path}:{line}:" in errors[0]
    assert "drawing.leg_groups[0].legs[1].angle" in errors[0]


COLOUR_CASES = ["tab:blue", "C3", "k", "#abc", "#abcd", "#a1b2c3", "#a1b2c3d4", "0.5"]
COLOUR_CASES += ["xkcd:sky blue", "#ab", "#abcde", "tab:bleu", "rouge", ""]


@pytest.mark.parametrize("name", COLOUR_CASES)
def test_the_colour_check_is_matplotlibs(name):
    from matplotlib.colors import is_color_like

    from stratopt.config.drawing import PLAIN_COLOURS, is_colour

    assert is_colour(name) == bool(is_color_like(name))
    assert all(is_color_like(c) for c in PLAIN_COLOURS)


def test_a_plan_only_solve_does_not_import_matplotlib(tmp_path):
    import subprocess
    import sys

    code = (
        "import sys; import stratopt.cli as cli; "
        f"sys.argv = ['stratopt', 'solve', 'configs/hexapod_constant.yaml', '-o', {str(tmp_path)!r}, "
        "'--outputs', 'plan']\n"
        "try:\n    cli.main()\nexcept SystemExit as e:\n    assert e.code == 0, e.code\n"
        "print('matplotlib' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert out.stdout.strip().splitlines()[-1] == "False"
    assert (tmp_path / "plan.json").exists() and not (tmp_path / "path.png").exists()
