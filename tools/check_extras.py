"""Check that the package and every extra install on a fresh machine without build-time packages.

A dependency published only as a source archive whose build imports a package that pip's isolated
build environment lacks (iisignature imports NumPy in its ``setup.py``) installs on a machine whose
pip cache holds a wheel built earlier, and fails everywhere else. This script catches that before a
user does, whatever pip's cache holds:

1. for the core dependencies and each extra of ``pyproject.toml``, resolve the requirements with
   ``pip install --dry-run --ignore-installed --only-binary=:all:`` (every package, transitive ones
   included, must have a wheel for this interpreter and platform);
2. for each requirement that has no wheel, build it with ``pip wheel --no-deps`` in pip's isolated
   build environment and without pip's cache (as a fresh ``pip install`` would); a failed build
   is reported. (Step 1 may use the cache: ``--only-binary`` never takes a wheel pip built itself.)

Extras listed in :data:`MANUAL_INSTALL` are documented as needing a manual step (their install
command is printed) and are skipped: their build takes minutes and is known to need NumPy. Run as ``python tools/check_extras.py``; the exit
code is 0 when everything installs, 1 otherwise. ``.ci/run`` runs it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    sys.exit("tools/check_extras.py needs Python 3.11+ (tomllib)")

ROOT = Path(__file__).resolve().parents[1]
MANUAL_INSTALL = {
    "crosscheck": 'pip install numpy setuptools wheel && pip install --no-build-isolation "iisignature>=0.24"',
}
"""Extras whose packages need build-time packages, with the documented command that installs them."""
PROJECT_SELF = "stratopt"


def _pip(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PIP_DISABLE_PIP_VERSION_CHECK="1")
    return subprocess.run(
        [sys.executable, "-m", "pip", *args], capture_output=True, text=True, env=env, check=False
    )


def requirement_sets() -> dict[str, list[str]]:
    """``{"core": [...], extra: [...]}`` from pyproject.toml (self-references expanded)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project.get("optional-dependencies", {})
    sets = {"core": list(project["dependencies"])}
    for name, reqs in extras.items():
        expanded: list[str] = []
        for req in reqs:
            if req.startswith(f"{PROJECT_SELF}["):
                for inner in req[len(PROJECT_SELF) + 1 : -1].split(","):
                    expanded += extras[inner.strip()]
            else:
                expanded.append(req)
        sets[name] = expanded
    return sets


def wheels_only(reqs: list[str]) -> subprocess.CompletedProcess:
    return _pip("install", "--dry-run", "--ignore-installed", "--only-binary=:all:", "-q", *reqs)


def builds_in_isolation(req: str, directory: str) -> subprocess.CompletedProcess:
    return _pip("wheel", "--no-deps", "--no-cache-dir", "-q", "-w", directory, req)


def check(name: str, reqs: list[str], workdir: str) -> tuple[bool, str]:
    """(ok, how) for one requirement set."""
    if wheels_only(reqs).returncode == 0:
        return True, "all wheels"
    built, failed = [], []
    for req in reqs:
        if wheels_only([req]).returncode == 0:
            continue
        (built if builds_in_isolation(req, workdir).returncode == 0 else failed).append(req)
    if failed:
        return False, "needs build-time packages: " + ", ".join(failed)
    return True, "builds in isolation: " + ", ".join(built)


def main() -> int:
    status = 0
    with tempfile.TemporaryDirectory() as workdir:
        for name, reqs in requirement_sets().items():
            manual = MANUAL_INSTALL.get(name)
            if manual:
                print(f"{name:12s} manual install (documented, not checked): {manual}")
                continue
            ok, how = check(name, reqs, workdir)
            print(f"{name:12s} {'ok' if ok else 'FAIL'}: {how}")
            status |= 0 if ok else 1
    return status


if __name__ == "__main__":
    sys.exit(main())
