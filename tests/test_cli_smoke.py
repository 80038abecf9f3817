"""Every subcommand as a real process, the way a new user meets it: the installed console script
``stratopt``, started from an empty directory, with the bundled examples named, not pathed.

* every command answers ``--help``;
* every option the README's command table documents (and the options every command has) parses:
  ``stratopt CMD OPTION [VALUE] --help`` exits 0 with the usage, where an unknown option would
  be a usage error (exit 2) before the eager ``--help`` is looked at; and each of them is shown
  in the command's ``--help``;
* one real run of each command (``solve``, ``check``, ``simulate``, ``retime``, ``animate``,
  ``compare``, ``sweep``, ``cache``), its ``--json`` object read back.

This is what a release of the CLI library that drops the options' declarations (typer 0.29.5
saw none: ``No such option: -o``) cannot pass.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from stratopt.errors import EXIT_OK

from .conftest import CLI_TIMEOUT, ROOT

README = ROOT / "README.md"
COMMANDS = ("solve", "check", "simulate", "retime", "animate", "compare", "sweep", "cache")
COMMON_OPTIONS = ("--quiet", "-q", "--json")
"""Options every command takes (README: "Every command has --help ... --quiet/-q ... --json")."""
OPTION_VALUES = {
    "--outputs": "plan",
    "--mode": "duration",
    "--at": "x=0.1",
}
"""A valid value for an option whose README placeholder is a choice or a pattern."""
PLACEHOLDER_VALUE = "1"
"""The value given to any other option that takes one (a number also parses as a path)."""
_ROW = re.compile(r"^\| `stratopt (\w+) ([^`]*)`", re.MULTILINE)
_OPTION = re.compile(r"\[(-{1,2}[a-z][a-z-]*)(?: ([^\]]+))?\]")


def console_script() -> list[str]:
    """The installed ``stratopt`` entry point beside this interpreter (``python -m stratopt``
    where the environment has none)."""
    script = Path(sys.executable).with_name("stratopt")
    return [str(script)] if script.exists() else [sys.executable, "-m", "stratopt"]


def stratopt(
    *args: str, cwd: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*console_script(), *map(str, args)],
        cwd=cwd,
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT,
        check=False,
    )


def documented_options() -> list[tuple[str, str, str | None]]:
    """``(command, option, value)`` for every option of the README's command table, plus the
    options every command has."""
    rows = _ROW.findall(README.read_text(encoding="utf-8"))
    commands = {command for command, _ in rows}
    assert commands == set(COMMANDS), f"README's command table lists {sorted(commands)}"
    out: list[tuple[str, str, str | None]] = []
    for command, synopsis in rows:
        for option, placeholder in _OPTION.findall(synopsis):
            value = OPTION_VALUES.get(option, PLACEHOLDER_VALUE) if placeholder else None
            out.append((command, option, value))
        out += [(command, option, None) for option in COMMON_OPTIONS]
    return out


@pytest.fixture(scope="module")
def empty_dir(tmp_path_factory) -> Path:
    """A directory with nothing in it: no problems/, no configs/, no results/."""
    return tmp_path_factory.mktemp("new_user")


def test_top_level_help_and_version(empty_dir):
    proc = stratopt("--help", cwd=empty_dir)
    assert proc.returncode == EXIT_OK, proc.stderr
    for command in COMMANDS:
        assert command in proc.stdout, command
    version = stratopt("--version", cwd=empty_dir)
    assert version.returncode == EXIT_OK and version.stdout.startswith("stratopt "), version


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_answers_help(command, empty_dir):
    proc = stratopt(command, "--help", cwd=empty_dir)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "Usage" in proc.stdout, proc.stdout


@pytest.mark.parametrize(
    ("command", "option", "value"),
    documented_options(),
    ids=lambda v: str(v),
)
def test_every_documented_option_parses(command, option, value, empty_dir):
    args = [command, option] + ([value] if value is not None else []) + ["--help"]
    proc = stratopt(*args, cwd=empty_dir)
    assert proc.returncode == EXIT_OK, (args, proc.stdout[-300:], proc.stderr[-500:])
    assert "Usage" in proc.stdout
    shown = stratopt(command, "--help", cwd=empty_dir).stdout
    assert re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", shown), (command, option)


def _json(proc: subprocess.CompletedProcess) -> dict:
    assert "Traceback" not in proc.stderr, proc.stderr
    data = json.loads(proc.stdout)
    assert data["exit_code"] == proc.returncode
    return data


@pytest.mark.slow
def test_one_real_run_of_every_command(tmp_path):
    """From an empty directory, with bundled names: solve, check, simulate, retime, animate,
    compare, sweep and cache each run once and say ``ok``."""
    from stratopt.examples import example_path

    work = tmp_path / "work"
    work.mkdir()
    env = {"STRATOPT_CACHE_DIR": str(tmp_path / "cache")}

    def ok(*args: str) -> dict:
        proc = stratopt(*args, "--json", cwd=work, env=env)
        data = _json(proc)
        assert proc.returncode == EXIT_OK, (args, data["error"], proc.stderr[-800:])
        assert data["status"] == "ok"
        return data

    plan_dir = work / "hexapod"
    solved = ok(
        "solve",
        "hexapod_constant",
        "-o",
        str(plan_dir),
        "--outputs",
        "plan",
        "--rate",
        "20",
        "--summary",
        str(work / "summary.md"),
        "--max-time",
        "600",
    )
    assert solved["outputs"][0] == str(plan_dir)
    plan = plan_dir / "plan.json"
    assert plan.is_file() and (plan_dir / "sampled_trajectory.csv").is_file()
    assert (work / "summary.md").is_file()
    assert ok("check", "brockett", "-k", "2", "--at", "x1=0.1")["command"] == "check"
    assert ok("simulate", str(plan), "--tolerance", "1e-8")["command"] == "simulate"
    ok("retime", str(plan), "--mode", "time_optimal", "-o", str(work / "retimed"))
    assert (work / "retimed" / "timing.json").is_file()
    ok("animate", str(plan), "-o", str(work / "walk.gif"), "--fps", "5", "--frames", "3")
    assert (work / "walk.gif").stat().st_size > 0
    ok("compare", "compare/unicycle", "--goals", "1", "-o", str(work / "compare"))
    assert (work / "compare" / "results.csv").is_file()
    sweep = work / "sweep.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "name": "smoke",
                "base": str(example_path("unicycle", "configs")),
                "mode": "grid",
                "parameters": {"planner.order": [2]},
            }
        ),
        encoding="utf-8",
    )
    ok("sweep", str(sweep), "--workers", "1", "-o", str(work / "sweep"))
    assert (work / "sweep" / "table.csv").is_file()
    info = ok("cache", "info")
    assert info["command"] == "cache"
    ok("cache", "clear")
    leftovers = sorted(p.name for p in work.iterdir())
    assert leftovers == sorted(
        ["hexapod", "summary.md", "retimed", "walk.gif", "compare", "sweep.yaml", "sweep"]
    ), leftovers


def test_the_console_script_is_installed():
    """The README's commands call ``stratopt``: the environment that runs the tests has the
    console script beside its interpreter (the smoke tests above then run it, not ``-m``)."""
    assert Path(sys.executable).with_name("stratopt").is_file()
