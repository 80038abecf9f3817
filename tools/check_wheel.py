"""Check the installed package as a user of the wheel meets it, outside any clone.

1. build the wheel with ``python -m build --wheel`` (from the source distribution's files: the
   bundled examples come from ``setup.py``'s build step, ``py.typed`` from the package data);
2. install it in a new virtual environment (``pip install DIST/stratopt-*.whl``: the newest
   releases the bounds allow, as a new user gets them);
3. from an empty directory, with that environment only:
   ``python -c "import stratopt; print(stratopt.load_problem('hexapod'))"``,
   ``stratopt.load_run('hexapod_constant')`` and ``stratopt solve hexapod_constant`` (a bundled
   example solved by name), and ``stratopt check unicycle``;
4. ``mypy`` on a three-line script that uses ``stratopt.Planner``: ``reveal_type`` must name the
   class (the package ships ``py.typed``; the lazily loaded API names are visible to type
   checkers through their ``TYPE_CHECKING`` imports).

Run as ``python tools/check_wheel.py`` from an environment that has ``build`` and ``mypy``
(``pip install build mypy``); ``.ci/run`` runs it. Exit code 0 when every step holds, 1
otherwise; each step's command and outcome are printed.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TYPED_SCRIPT = """import stratopt

planner = stratopt.Planner(stratopt.load_run("unicycle"))
reveal_type(planner)
"""
EXPECTED_TYPE = "stratopt.api.Planner"
"""What mypy's ``reveal_type`` must print for the planner (``Any`` if the names were hidden)."""
LINE_SHOWN = 240
"""Characters shown of each of a step's last output lines."""


def _run(args: list[str], cwd: Path, what: str) -> subprocess.CompletedProcess:
    print(f"$ {' '.join(args)}   # {what}", flush=True)
    proc = subprocess.run(args, cwd=cwd, capture_output=True, text=True, check=False)
    tail = (proc.stdout + proc.stderr).strip().splitlines()[-3:]
    for line in tail:
        print(f"    {line[:LINE_SHOWN]}{'...' if len(line) > LINE_SHOWN else ''}")
    if proc.returncode != 0:
        print(f"FAILED ({what}): exit {proc.returncode}", flush=True)
        raise SystemExit(1)
    return proc


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="stratopt-wheel-") as tmp:
        tmp_path = Path(tmp)
        dist, venv, empty = tmp_path / "dist", tmp_path / "venv", tmp_path / "empty"
        empty.mkdir()
        _run(
            [sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT)],
            ROOT,
            "build the wheel",
        )
        (wheel,) = dist.glob("stratopt-*.whl")
        _run([sys.executable, "-m", "venv", str(venv)], empty, "a new environment")
        python, script = venv / "bin" / "python", venv / "bin" / "stratopt"
        _run([str(python), "-m", "pip", "install", "-q", str(wheel)], empty, "install the wheel")
        where = _run(
            [str(python), "-c", "import stratopt; print(stratopt.__file__)"], empty, "installed"
        )
        if str(ROOT) in where.stdout:
            print(f"FAILED: stratopt was imported from the clone {ROOT}, not the wheel")
            return 1
        _run(
            [str(python), "-c", "import stratopt; print(stratopt.load_problem('hexapod'))"],
            empty,
            "a bundled problem by name",
        )
        _run(
            [
                str(python),
                "-c",
                "import stratopt; print(stratopt.load_run('hexapod_constant').name)",
            ],
            empty,
            "a bundled run by name",
        )
        _run(
            [str(script), "solve", "hexapod_constant", "-o", "out", "--outputs", "plan"],
            empty,
            "a bundled example solved by name",
        )
        _run([str(script), "check", "unicycle"], empty, "a bundled problem checked by name")
        typed = empty / "typed.py"
        typed.write_text(TYPED_SCRIPT, encoding="utf-8")
        proc = subprocess.run(
            [sys.executable, "-m", "mypy", "--python-executable", str(python), str(typed)],
            cwd=empty,
            capture_output=True,
            text=True,
            check=False,
        )
        print(f"$ mypy {typed.name}\n    {proc.stdout.strip()}")
        if f'Revealed type is "{EXPECTED_TYPE}"' not in proc.stdout:
            print(f"FAILED: mypy does not see {EXPECTED_TYPE}")
            return 1
    print("the wheel is complete: examples by name, the CLI, and types")
    return 0


if __name__ == "__main__":
    sys.exit(main())
