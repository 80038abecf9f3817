"""Build step of the wheel: the bundled examples (``problems/``, ``configs/``) as package data.

Everything else is declared in ``pyproject.toml``. The repository keeps the robots and runs at its
top level (``problems/``, ``configs/``); a wheel copies both folders, with their layout, into
``stratopt/bundled/`` so that an installed stratopt finds them by name
(:mod:`stratopt.examples`). An editable install reads them from the clone instead.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

EXAMPLE_FOLDERS = ("problems", "configs")
EXAMPLE_PATTERN = "*.yaml"


class BuildPyWithExamples(build_py):
    """``build_py`` that also copies the example YAML files into ``stratopt/bundled/``."""

    def run(self) -> None:
        super().run()
        root = Path(__file__).resolve().parent
        target = Path(self.build_lib) / "stratopt" / "bundled"
        for folder in EXAMPLE_FOLDERS:
            source = root / folder
            if not source.is_dir():
                raise FileNotFoundError(f"the examples folder {source} is missing from the source")
            for path in sorted(source.rglob(EXAMPLE_PATTERN)):
                destination = target / folder / path.relative_to(source)
                destination.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, destination)


setup(cmdclass={"build_py": BuildPyWithExamples})
