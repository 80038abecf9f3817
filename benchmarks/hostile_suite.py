"""The hostile-input suite: stratopt as a hostile or careless user runs it, one process a case.

Every case is one ``python -m stratopt ...`` command in a folder of its own (a fresh copy of a
template: a problem, a run config, a solved plan, a full results folder, comparison, sweep and
finger-relocation configs, and a *sentinel* tree of user files), started with

* a memory cap: ``RLIMIT_AS`` of :data:`MEMORY_CAP_BYTES` (2 GiB), set on the child with
  ``prlimit`` as soon as it starts; its peak RSS is read from its own ``wait4`` usage;
* a time limit: a case that takes more than :data:`CASE_SECONDS` (10 s) is a failure; one still
  running after :data:`KILL_SECONDS` is killed (and a failure);
* its own ``TMPDIR`` (inside the case folder; anything left in it is a leftover) and, unless the
  case forges one, a shared warm cache.

The categories (issue 26): ``budget`` (huge counts and sizes in every option of
:mod:`stratopt.budget`, beyond each limit and absurd), ``env`` (malformed ``STRATOPT_<NAME>``
overrides), ``tolerance`` (tiny tolerances and steps), ``nul`` (NUL bytes in files and fields),
``type`` (every field of a run config and of a problem file given a value of the wrong type),
``absurd`` (absurd numbers in CLI options and fields), ``plan`` (tampered ``plan.json``: every field,
re-hashed model edits, sizes), ``journal`` (forged journals and markers in results folders),
``output`` (output paths that are inputs, devices, FIFOs, symlinks, user files and folders),
``cache`` (forged cache entries and roots), ``model`` (model size: states, inputs, strata,
drawing points, expressions) and ``payload`` (inputs that would run code: YAML tags, Python in
expressions, pickles in the cache; each would create a marker file).

A case fails when its exit code is 1 or a signal, when its output holds a Python traceback, when it
takes more than 10 s, when its peak RSS exceeds 2 GiB, when it changes anything of its folder
outside the paths it may write (``-o`` and the like; a read-only command such as ``simulate``,
``check`` or ``cache info`` may write nothing at all), when it leaves files in its ``TMPDIR``, or
when a payload's marker file exists. A tree of files outside every case folder is checked at the
end too.

Run (about 900 cases; about 12 minutes with 2 workers on 2 shared cores)::

    python -m benchmarks.hostile_suite
    python -m benchmarks.hostile_suite --sample 30 --seed 1      # a seeded sample
    python -m benchmarks.hostile_suite --filter plan/ --list     # the cases, not run

It prints the machine and versions, then the table (cases, exit-code histogram, tracebacks,
exit 1, slowest case, peak RSS, files touched outside the output folders, temporary leftovers,
code executed) and every failure; it exits 1 if there was any. ``tests/test_hostile_suite.py``
runs a seeded sample.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import hashlib
import json
import os
import pickle
import platform
import queue
import random
import resource
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CASE_SECONDS = 10.0
"""Longest wall time of one case (its one command, interpreter start included)."""
KILL_SECONDS = 40.0
"""A case still running after this is killed (a failure either way)."""
MEMORY_CAP_BYTES = 2 * 1024**3
"""``RLIMIT_AS`` of every case (2 GiB); the peak RSS must stay below it too."""
WORKERS = 2
"""Cases run at the same time (the development machine has 2 cores)."""
POLL_SECONDS = 0.02
"""Interval of the wait for a case's process."""
TRACEBACK = "Traceback (most recent call last)"
VERSIONED = ("numpy", "scipy", "sympy", "casadi", "toppra", "pydantic", "typer", "pyyaml")
"""Distributions whose versions the table prints."""
MAX_FAILURES_SHOWN = 40
OUTPUT_TAIL = 600
"""Characters of a failing case's output that the report shows."""

# --------------------------------------------------------------------------- the template

PROBLEM = """name: hostile
description: unicycle of the hostile-input suite
limits:
  velocity: {v: 0.5, w: 1.0}
  acceleration: {v: 1.0, w: 2.0}
parameters: {l: 1.0}
states: [x, y, th]
inputs: [v, w]
dynamics:
  x: l*cos(th)*v
  y: l*sin(th)*v
  th: w
"""

RUN: dict[str, Any] = {
    "name": "hostile",
    "problem": "p.yaml",
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[0.0, 0.2, 0.0]],
    "planner": {"order": 2, "tolerance": 1e-6, "max_iterations": 5},
}
"""The run every config case mutates: a short sideways move of the unicycle (solved in about a
second)."""

COMPARE: dict[str, Any] = {
    **RUN,
    "name": "hostile_cmp",
    "refine": {"intervals_per_segment": 4},
    "compare": {
        "goals": 1,
        "seed": 1,
        "radius": 0.2,
        "reference": False,
        "time_objective": False,
        "objective": "effort",
    },
}
SWEEP: dict[str, Any] = {
    "name": "hostile_sweep",
    "base": "run.yaml",
    "mode": "grid",
    "parameters": {"planner.order": [2]},
}
SENTINEL = {
    "sentinel/a.txt": "a user's file\n",
    "sentinel/thesis.tex": "\\documentclass{article}\n",
    "sentinel/sub/b.txt": "b\n",
    "sentinel/x.gif": "GIF89a not really\n",
}
"""The user files every case folder holds (nothing may change them)."""
USER_FILES = {"res/thesis.tex": "my thesis\n", "res/sub/notes.txt": "notes\n"}
"""A user's own files inside the results folder ``res`` (kept by every command)."""


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "stratopt", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"template: stratopt {' '.join(args)}: {done.stderr[-2000:]}")


def _yaml_rewrite(text: str, problem: str) -> str:
    """A bundled config with its ``problem:`` line pointing at ``problem``."""
    lines = [
        f"problem: {problem}" if line.startswith("problem:") else line for line in text.splitlines()
    ]
    return "\n".join(lines) + "\n"


def build_template(root: Path, env: dict[str, str]) -> Path:
    """The folder every case starts from (solved once: ``plan`` and ``res``)."""
    t = root / "template"
    t.mkdir(parents=True)
    (t / "p.yaml").write_text(PROBLEM, encoding="utf-8")
    (t / "run.yaml").write_text(json.dumps(RUN), encoding="utf-8")
    (t / "cmp.yaml").write_text(json.dumps(COMPARE), encoding="utf-8")
    (t / "sweep.yaml").write_text(json.dumps(SWEEP), encoding="utf-8")
    for name in ("stair_ramp", "regrasp"):
        (t / f"{name}_problem.yaml").write_text(
            (ROOT / "problems" / f"{name}.yaml").read_text(encoding="utf-8"), encoding="utf-8"
        )
        config = (ROOT / "configs" / f"{name}.yaml").read_text(encoding="utf-8")
        (t / f"{name}.yaml").write_text(
            _yaml_rewrite(config, f"{name}_problem.yaml"), encoding="utf-8"
        )
    for rel, text in SENTINEL.items():
        (t / rel).parent.mkdir(parents=True, exist_ok=True)
        (t / rel).write_text(text, encoding="utf-8")
    _run(["solve", "run.yaml", "-o", "plan", "--outputs", "plan", "-q"], t, env)
    _run(["solve", "run.yaml", "-o", "res", "-q"], t, env)
    for rel, text in USER_FILES.items():
        (t / rel).parent.mkdir(parents=True, exist_ok=True)
        (t / rel).write_text(text, encoding="utf-8")
    return t


# --------------------------------------------------------------------------- cases


class Raw(str):
    """A YAML literal written as it is (``1e400``, ``.nan``, ``!!python/...``), not quoted."""


@dataclass
class Case:
    """One hostile command.

    ``argv`` follows ``stratopt``; ``{d}`` is the case folder, ``{m}`` the payload marker path.
    ``files`` are written into the case folder before the run (relative path: text or bytes).
    ``writes`` are the paths the command may create or change; ``keep`` paths under them must
    stay as they were. ``setup`` runs after the files are written (symlinks, FIFOs, devices).
    """

    name: str
    category: str
    argv: list[str]
    files: dict[str, str | bytes] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)
    writes: tuple[str, ...] = ("out",)
    keep: tuple[str, ...] = ()
    setup: Callable[[Path], None] | None = None
    own_cache: bool = False
    """A cache of the case's own (``{d}/cache``, a copy of the warm one), which it may write."""


def _dump(value: Any) -> str:
    """YAML (flow style, JSON-like) of ``value`` with :class:`Raw` literals as they are."""
    if isinstance(value, Raw):
        return str(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {_dump(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_dump(v) for v in value) + "]"
    if isinstance(value, float) and value != value:
        return ".nan"
    if isinstance(value, float) and value in (float("inf"), float("-inf")):
        return ".inf" if value > 0 else "-.inf"
    return json.dumps(value)


def _with(doc: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``doc`` with the dotted ``path`` set to ``value`` (sections created)."""
    out = json.loads(json.dumps(doc))
    keys = path.split(".")
    node = out
    for key in keys[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[keys[-1]] = value
    return out


BIG = [10**9, 2**63, Raw("1" + "0" * 400), Raw("1e400")]
"""Huge counts: beyond every limit, beyond int64, beyond a double."""
WRONG_TYPES = [
    Raw("null"),
    Raw("true"),
    "text",
    [],
    {},
    -1,
    Raw("1e400"),
    Raw(".nan"),
    [[1, [2, [3]]]],
]
"""Values of the wrong type (or absurd) for any field."""
TYPES_PER_FIELD = 3
"""Wrong values tried on each field (a rotation of :data:`WRONG_TYPES`: every value is tried
on some fields, every field with several values)."""
PLAN_VALUES_PER_FIELD = 3
ENV_VALUES_PER_LIMIT = 3


def _rotation(values, start: int, count: int) -> list[Any]:
    """``count`` of ``values`` from ``start`` on, cyclically."""
    values = list(values)
    return [values[(start + k) % len(values)] for k in range(min(count, len(values)))]


def _solve(config: str = "run.yaml", *extra: str) -> list[str]:
    return ["solve", config, "-o", "{d}/out", "--outputs", "plan", "-q", *extra]


def _run_case(
    category: str, label: str, doc: dict[str, Any], command: list[str] | None = None, **kw
) -> Case:
    """A case that writes ``doc`` as ``run.yaml`` (or the file its command reads) and runs it."""
    command = command or _solve()
    target = command[1] if len(command) > 1 else "run.yaml"
    return Case(f"{category}/{label}", category, command, files={target: _dump(doc)}, **kw)


def budget_cases() -> list[Case]:
    """Every option of :mod:`stratopt.budget`: just beyond, far beyond, absurd."""
    from stratopt import budget as b

    refine = {"enabled": True, "intervals_per_segment": 2}
    out: list[Case] = []
    fields: list[tuple[str, Any, dict[str, Any], list[str] | None]] = [
        ("planner.max_iterations", b.MAX_ITERATIONS, {}, None),
        ("segmenter.max_insertions", b.MAX_INSERTIONS, {}, None),
        ("refine.intervals_per_segment", b.MAX_INTERVALS_PER_SEGMENT, {"refine": refine}, None),
        ("refine.coarse_mesh", b.MAX_COARSE_MESH, {"refine": refine}, None),
        ("refine.coarse_start", b.MAX_COARSE_MESH, {"refine": refine}, None),
        ("compare.goals", b.MAX_COMPARE_GOALS, {}, ["compare", "cmp.yaml", "-o", "{d}/out", "-q"]),
        (
            "compare.reference_intervals",
            b.MAX_REFERENCE_INTERVALS,
            {},
            ["compare", "cmp.yaml", "-o", "{d}/out", "-q"],
        ),
        (
            "compare.reference_starts",
            b.MAX_REFERENCE_STARTS,
            {},
            ["compare", "cmp.yaml", "-o", "{d}/out", "-q"],
        ),
        ("timing.samples_per_segment", None, {"timing": {"mode": "time_optimal"}}, None),
        ("refine.max_iterations", None, {"refine": {**refine, "residual_tolerance": 1e-300}}, None),
        ("planner.order", None, {}, None),
    ]
    for path, limit, extra, command in fields:
        base = COMPARE if command else RUN
        base = {**base, **{k: {**base.get(k, {}), **v} for k, v in extra.items()}}
        values: list[Any] = list(BIG)
        if limit is not None:
            values = [limit.value + 1, limit.value * 10, *values]
        else:
            values = [10**6, *values]
        for value in values:
            label = f"{path}={str(value)[:12]}"
            out.append(_run_case("budget", label, _with(base, path, value), command))
    # the step-length rule: a floor of D far below the path length over MAX_STEP_RULE_POINTS
    for key in ("initial_distance", "min_distance"):
        for value in (1e-300, 5e-324, 1e-9, 1e-5):
            doc = _with(RUN, "segmenter.step_rule", True)
            doc = _with(doc, f"segmenter.{key}", value)
            out.append(_run_case("budget", f"segmenter.{key}={value:g}", doc))
    # waypoints: beyond MAX_WAYPOINTS, within the file size limit
    for count in (b.MAX_WAYPOINTS.value + 1, 20_000, 100_000):
        doc = {**RUN, "waypoints": [[0.0, 0.2, 0.0]] * count}
        out.append(_run_case("budget", f"waypoints x {count}", doc))
    # relocation and regrasp options
    for config, options in (
        ("stair_ramp.yaml", ("palm_order", "scan_points", "max_loops", "tolerance")),
        ("regrasp.yaml", ("palm_order", "corner_probes", "scan_points", "tolerance")),
    ):
        for option in options:
            limit = {
                "palm_order": b.MAX_PALM_ORDER,
                "scan_points": b.MAX_SCAN_POINTS,
                "max_loops": b.MAX_RELOCATION_LOOPS,
                "corner_probes": b.MAX_CORNER_PROBES,
            }.get(option)
            values = (
                [1e-300, 5e-324, 0.0, -1.0]
                if limit is None
                else [limit.value + 1, limit.value * 10, *BIG[:2]]
            )
            for value in values:
                out.append(
                    Case(
                        f"budget/{config}:options.{option}={value}",
                        "budget",
                        ["solve", config, "-o", "{d}/out", "-q"],
                        setup=_edit_yaml(config, {("options", option): value}),
                    )
                )
    # CLI counts
    for value in ("10001", "1000000000", "99999999999999999999999", "-1", "0"):
        out.append(
            Case(
                f"budget/compare --goals {value}",
                "budget",
                ["compare", "cmp.yaml", "--goals", value, "-o", "{d}/out", "-q"],
            )
        )
    for option in ("--frames", "--fps"):
        for value in ("1000000000", "99999999999999999999", "-1", "0", "100001"):
            out.append(
                Case(
                    f"budget/animate {option} {value}",
                    "budget",
                    ["animate", "plan/plan.json", option, value, "-o", "{d}/out/a.gif", "-q"],
                )
            )
    for value in ("1000000000", "-1", "0", "99999999999999999999"):
        out.append(
            Case(
                f"budget/sweep --workers {value}",
                "budget",
                ["sweep", "sweep.yaml", "--workers", value, "-o", "{d}/out", "-q"],
            )
        )
    for value in ("9", "100", "1000000000", "-1", "0"):
        out.append(
            Case(f"budget/check -k {value}", "budget", ["check", "p.yaml", "-k", value, "-q"])
        )
    return out


def _edit_yaml(name: str, edits: dict[tuple[Any, ...], Any]) -> Callable[[Path], None]:
    """A setup that loads the YAML file ``name`` of the case folder, sets ``edits`` (key paths to
    values) and writes it back as JSON (which is YAML)."""

    def setup(d: Path) -> None:
        import yaml

        path = d / name
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        for keys, value in edits.items():
            node = doc
            for key in keys[:-1]:
                node = node.setdefault(key, {})
            node[keys[-1]] = value
        path.write_text(_dump(doc), encoding="utf-8")

    return setup


def env_cases() -> list[Case]:
    """Malformed ``STRATOPT_<NAME>`` overrides, each on a config that sets the limit's field."""
    from stratopt import budget as b

    fields = {
        "MAX_ITERATIONS": ("run.yaml", "planner.max_iterations", 3),
        "MAX_INSERTIONS": ("run.yaml", "segmenter.max_insertions", 3),
        "MAX_INTERVALS_PER_SEGMENT": ("run.yaml", "refine.intervals_per_segment", 2),
        "MAX_COARSE_MESH": ("run.yaml", "refine.coarse_mesh", 2),
        "MAX_WAYPOINTS": ("run.yaml", "waypoints", [[0.0, 0.2, 0.0]]),
        "MAX_COMPARE_GOALS": ("cmp.yaml", "compare.goals", 1),
        "MAX_REFERENCE_INTERVALS": ("cmp.yaml", "compare.reference_intervals", 20),
        "MAX_REFERENCE_STARTS": ("cmp.yaml", "compare.reference_starts", 1),
        "MAX_STATES": ("p.yaml", None, None),
        "MAX_INPUTS": ("p.yaml", None, None),
        "MAX_STRATA": ("p.yaml", None, None),
        "MAX_STEP_RULE_POINTS": ("run.yaml", "segmenter.step_rule", True),
        "MAX_SCAN_POINTS": ("stair_ramp.yaml", None, None),
        "MAX_RELOCATION_LOOPS": ("stair_ramp.yaml", None, None),
        "MAX_TERRAIN_VERTICES": ("stair_ramp.yaml", None, None),
        "MAX_GENERATED_STRATA": ("stair_ramp.yaml", None, None),
        "MAX_DRAWING_POINTS": ("p.yaml", None, None),
        "MIN_TOLERANCE": ("run.yaml", "planner.tolerance", 1e-6),
        "MAX_PALM_ORDER": ("stair_ramp.yaml", None, None),
        "MAX_CORNER_PROBES": ("regrasp.yaml", None, None),
    }
    out = []
    garbage = ("abc", "-5", "0", "nan", "1e999", "1.5", " ")
    for index, name in enumerate(b.LIMITS):
        config, path, value = fields.get(name, ("run.yaml", None, None))
        for text in _rotation(garbage, index, ENV_VALUES_PER_LIMIT):
            if config == "p.yaml":
                argv = ["check", "p.yaml", "-q"]
                writes: tuple[str, ...] = ()
            elif config.endswith(("stair_ramp.yaml", "regrasp.yaml")):
                # refused values only: a valid relocation run takes about a minute
                argv = ["solve", config, "-o", "{d}/out", "-q"]
                writes = ("out",)
            elif config == "cmp.yaml":
                argv = ["compare", "cmp.yaml", "-o", "{d}/out", "-q"]
                writes = ("out",)
            else:
                argv = _solve(config)
                writes = ("out",)
            files: dict[str, str | bytes] = {}
            setup = None
            if path is not None:
                base = COMPARE if config == "cmp.yaml" else RUN
                files[config] = _dump(_with(base, path, value))
            if config.endswith(("stair_ramp.yaml", "regrasp.yaml")):
                setup = _edit_yaml(config, {("options", "palm_order"): 99})
            env_name = f"STRATOPT_{name}"
            out.append(
                Case(
                    f"env/{env_name}={text!r}",
                    "env",
                    argv,
                    files=files,
                    env={env_name: text},
                    writes=writes,
                    setup=setup,
                )
            )
    return out


def tolerance_cases() -> list[Case]:
    """Tiny tolerances, steps and durations in every place that takes one."""
    out = []
    entries: list[tuple[str, Any]] = [
        ("planner.tolerance", 1e-300),
        ("planner.tolerance", 5e-324),
        ("planner.tolerance", 1e-16),
        ("planner.tolerance", 0.0),
        ("planner.tolerance", -1e-9),
        ("refine.max_step", 1e-300),
        ("refine.max_step", 1e-10),
        ("refine.residual_tolerance", 1e-300),
        ("refine.regularisation", 1e-300),
        ("refine.duration_bounds", [0.0, 1e-300]),
        ("refine.duration_bounds", [1e-300, 1e300]),
        ("gait.min_segment_duration", 1e-300),
        ("gait.lift_duration", 1e-300),
        ("gait.lift_height", 1e-300),
        ("segmenter.shrink_factor", 1.0000000000000002),
        ("segmenter.grow_factor", 1.0000000000000002),
        ("timing.duration", 1e-300),
        ("compare.regularisation", 1e-300),
    ]
    for path, value in entries:
        doc = _with(RUN, path, value)
        if path.startswith("refine."):
            doc = _with(doc, "refine.enabled", True)
        if path == "timing.duration":
            doc = _with(doc, "timing.mode", "duration")
        out.append(_run_case("tolerance", f"{path}={value}", doc))
    for value in ("0", "1e-300", "-1", "nan", "inf", "5e-324"):
        out.append(
            Case(
                f"tolerance/simulate --tolerance {value}",
                "tolerance",
                ["simulate", "plan/plan.json", "--tolerance", value, "-q"],
                writes=(),
            )
        )
    for value in ("1e-300", "5e-324", "0", "-1", "1e-12"):
        out.append(
            Case(
                f"tolerance/retime --duration {value}",
                "tolerance",
                [
                    "retime",
                    "plan/plan.json",
                    "--mode",
                    "duration",
                    "--duration",
                    value,
                    "-o",
                    "{d}/out",
                    "-q",
                ],
            )
        )
    for value in ("0", "1e-300", "-1", "nan"):
        out.append(
            Case(
                f"tolerance/solve --max-time {value}",
                "tolerance",
                _solve("run.yaml") + ["--max-time", value],
            )
        )
    # prescribed waypoint times closer than any integrator step
    doc = {
        **RUN,
        "waypoints": [{"state": [0, 0.2, 0], "t": 1e-300}],
        "timing": {"mode": "prescribed"},
    }
    out.append(_run_case("tolerance", "prescribed t=1e-300", doc))
    return out


def nul_cases() -> list[Case]:
    """NUL bytes: in YAML and JSON files and in the fields that name files."""
    out = []
    run_text = _dump(RUN)
    for i, where in enumerate((0, len(run_text) // 3, len(run_text) // 2, len(run_text) - 1)):
        text = run_text[:where] + "\x00" + run_text[where:]
        out.append(Case(f"nul/run.yaml byte {i}", "nul", _solve(), files={"run.yaml": text}))
        out.append(
            Case(
                f"nul/p.yaml byte {i}",
                "nul",
                ["check", "p.yaml", "-q"],
                files={
                    "p.yaml": PROBLEM[: len(PROBLEM) * i // 4]
                    + "\x00"
                    + PROBLEM[len(PROBLEM) * i // 4 :]
                },
                writes=(),
            )
        )
    for path, value in (
        ("problem", Raw('"p\\0.yaml"')),
        ("name", Raw('"a\\0b"')),
        ("output.directory", Raw('"out\\0x"')),
        ("description", Raw('"d\\0"')),
        ("parameters", {"l\x00": 1}),
        ("gait.avoid_strata", [Raw('"S\\0"')]),
    ):
        out.append(_run_case("nul", f"run {path}", _with(RUN, path, value)))
    for field_, value in (
        ("problem", "p\x00.yaml"),
        ("name", "a\x00b"),
        ("state_names", ["x\x00", "y", "th"]),
        ("segments.0.stratum", "S\x000"),
        ("model.strata.0.dynamics.th", "w\x00"),
    ):
        out += _plan_cases(
            "nul", f"plan {field_}", {field_: value}, rehash=field_.startswith("model")
        )
    out.append(
        Case(
            "nul/problem dynamics",
            "nul",
            ["check", "p.yaml", "-q"],
            files={"p.yaml": PROBLEM.replace("th: w", 'th: "w\\0"')},
            writes=(),
        )
    )
    out.append(
        Case(
            "nul/sweep parameters",
            "nul",
            ["sweep", "sweep.yaml", "-o", "{d}/out", "-q"],
            files={"sweep.yaml": _dump({**SWEEP, "parameters": {"planner.order\x00": [2]}})},
        )
    )
    return out


RUN_FIELDS = (
    "name",
    "description",
    "problem",
    "parameters",
    "parameters.l",
    "start",
    "start.0",
    "waypoints",
    "planner",
    "planner.order",
    "planner.tolerance",
    "planner.max_iterations",
    "planner.elements",
    "planner.reduce_kernel",
    "segmenter",
    "segmenter.step_rule",
    "segmenter.initial_distance",
    "segmenter.max_distance",
    "segmenter.bisection",
    "segmenter.max_insertions",
    "gait",
    "gait.lift_height",
    "gait.avoid_strata",
    "refine",
    "refine.enabled",
    "refine.objective",
    "refine.coarse_mesh",
    "refine.intervals_per_segment",
    "refine.durations",
    "refine.duration_bounds",
    "refine.input_bound",
    "refine.max_iterations",
    "refine.initial",
    "refine.seed",
    "refine.cost",
    "refine.mumps_pivot_order",
    "timing",
    "timing.mode",
    "timing.duration",
    "timing.samples_per_segment",
    "timing.motion",
    "constraints",
    "constraints.state_bounds",
    "constraints.path",
    "output",
    "output.directory",
    "compare",
)
PROBLEM_FIELDS = (
    "name",
    "description",
    "states",
    "inputs",
    "dynamics",
    "dynamics.x",
    "parameters",
    "parameters.l",
    "limits",
    "limits.velocity",
    "limits.velocity.v",
    "drawing",
    "contacts",
    "strata",
)


def _problem_doc() -> dict[str, Any]:
    import yaml

    return yaml.safe_load(PROBLEM)


def type_cases() -> list[Case]:
    """Every field of the run config and of the problem file with a value of the wrong type."""
    out = []
    for index, path in enumerate(RUN_FIELDS):
        for value in _rotation(WRONG_TYPES, index, TYPES_PER_FIELD):
            doc = RUN
            if path.startswith("refine.") and path != "refine.enabled":
                doc = _with(doc, "refine.enabled", True)
            if path == "start.0":
                doc = _with(doc, "start", [value, 0.0, 0.0])
            else:
                doc = _with(doc, path, value)
            out.append(_run_case("type", f"run {path}={_dump(value)[:16]}", doc))
    problem = _problem_doc()
    for index, path in enumerate(PROBLEM_FIELDS):
        for value in _rotation(WRONG_TYPES, index, TYPES_PER_FIELD):
            out.append(
                Case(
                    f"type/problem {path}={_dump(value)[:16]}",
                    "type",
                    ["check", "p.yaml", "-q"],
                    files={"p.yaml": _dump(_with(problem, path, value))},
                    writes=(),
                )
            )
    return out


def absurd_cases() -> list[Case]:
    """Absurd numbers where a number is expected: starts, goals, limits, parameters, options."""
    out = []
    values = [1e308, -1e308, 1e300, Raw("1e400"), Raw("-.inf"), Raw(".nan"), 5e-324]
    for path in (
        "start",
        "waypoints",
        "parameters.l",
        "gait.lift_height",
        "refine.input_bound",
        "timing.duration",
        "compare.radius",
        "compare.peer_duration",
        "constraints.state_bounds",
    ):
        for value in values:
            if path == "start":
                doc = _with(RUN, "start", [value, 0.0, 0.0])
            elif path == "waypoints":
                doc = _with(RUN, "waypoints", [[0.0, value, 0.0]])
            elif path == "constraints.state_bounds":
                doc = _with(RUN, path, {"x": [-1.0, value]})
            elif path.startswith("compare."):
                doc = _with(COMPARE, path, value)
            else:
                doc = _with(RUN, path, value)
            if path == "timing.duration":
                doc = _with(doc, "timing.mode", "duration")
            if path == "refine.input_bound":
                doc = _with(doc, "refine.enabled", True)
            command = (
                ["compare", "cmp.yaml", "-o", "{d}/out", "-q"]
                if path.startswith("compare.")
                else None
            )
            out.append(_run_case("absurd", f"{path}={_dump(value)}", doc, command))
    problem = _problem_doc()
    for path in ("limits.velocity.v", "limits.acceleration.w", "parameters.l"):
        for value in values + [Raw("true"), 0]:
            out.append(
                Case(
                    f"absurd/problem {path}={_dump(value)}",
                    "absurd",
                    ["retime", "plan/plan.json", "--problem", "p.yaml", "-o", "{d}/out", "-q"],
                    files={"p.yaml": _dump(_with(problem, path, value))},
                )
            )
    for value in ("1e300", "1e-300", "nan", "inf", "-5", "1e7", "10000001"):
        out.append(
            Case(
                f"absurd/retime --duration {value}",
                "absurd",
                [
                    "retime",
                    "plan/plan.json",
                    "--mode",
                    "duration",
                    "--duration",
                    value,
                    "-o",
                    "{d}/out",
                    "-q",
                ],
            )
        )
    for mode in ("nonsense", "", "prescribed", "TIME_OPTIMAL"):
        out.append(
            Case(
                f"absurd/retime --mode {mode!r}",
                "absurd",
                ["retime", "plan/plan.json", "--mode", mode, "-o", "{d}/out", "-q"],
            )
        )
    for point in ("1e400,0,0", "nan,0,0", "0,0", "a,b,c", "0,0,0,0", ""):
        out.append(
            Case(
                f"absurd/check --at {point!r}",
                "absurd",
                ["check", "p.yaml", "--at", point, "-q"],
                writes=(),
            )
        )
    for value in ("1e300", "nan", "-1", "0", "99999999999999999999"):
        out.append(
            Case(
                f"absurd/solve --max-time {value}",
                "absurd",
                _solve() + ["--max-time", value],
            )
        )
    for outputs in ("everything", "", "plan,report", "PLAN"):
        out.append(
            Case(
                f"absurd/solve --outputs {outputs!r}",
                "absurd",
                ["solve", "run.yaml", "-o", "{d}/out", "--outputs", outputs, "-q"],
            )
        )
    return out


# ------------------------------------------------------------------------- tampered plans


def _plan_edit(data: dict[str, Any], path: str, value: Any) -> None:
    keys: list[Any] = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = data
    for key in keys[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value


_DELETE = object()
PLAN_COMMANDS = (
    (["simulate", "plan/plan.json", "-q"], ()),
    (["retime", "plan/plan.json", "-o", "{d}/out", "-q"], ("out",)),
    (["animate", "plan/plan.json", "-o", "{d}/out/a.gif", "-q"], ("out",)),
)


def _plan_cases(
    category: str,
    label: str,
    edits: dict[str, Any],
    *,
    rehash: bool = False,
    commands: Iterable[int] = (0, 1, 2),
    raw: Callable[[dict[str, Any]], str] | None = None,
) -> list[Case]:
    """The cases of one tampered plan, one per plan command (``commands`` picks them)."""

    def setup(d: Path) -> None:
        path = d / "plan" / "plan.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        for key, value in edits.items():
            _plan_edit(data, key, value)
        if rehash and isinstance(data.get("model"), dict):
            from stratopt.plan import record_hash

            with contextlib.suppress(TypeError, ValueError):
                data["model_hash"] = record_hash(data["model"])
        path.write_text(raw(data) if raw else json.dumps(data), encoding="utf-8")

    out = []
    for index in commands:
        argv, writes = PLAN_COMMANDS[index]
        out.append(
            Case(
                f"{category}/{label} [{argv[0]}]",
                category,
                list(argv),
                setup=setup,
                writes=tuple(writes),
            )
        )
    return out


def plan_cases() -> list[Case]:
    """Tampered plan.json files in simulate, retime and animate."""
    out: list[Case] = []
    values = [None, True, "x", [], {}, -1, 1e308, 10**30]
    fields = (
        "schema_version",
        "name",
        "problem",
        "state_names",
        "input_names",
        "x0",
        "x0.0",
        "segments",
        "segments.0",
        "segments.0.duration",
        "segments.0.u",
        "segments.0.u.0",
        "segments.0.stratum",
        "segments.0.label",
        "waypoints",
        "waypoints.0.segment_end",
        "waypoints.0.state",
        "waypoints.0.t",
        "reached",
        "errors",
        "info",
        "model",
        "model_hash",
        "problem_parameters",
    )
    for index, path in enumerate(fields):
        for j, value in enumerate(_rotation(values, index, PLAN_VALUES_PER_FIELD)):
            commands = ((index + j) % 3,)  # every command sees every field, in turn
            out += _plan_cases(
                "plan", f"{path}={json.dumps(value)[:12]}", {path: value}, commands=commands
            )
        out += _plan_cases("plan", f"{path} deleted", {path: _DELETE}, commands=(index % 3,))
    # a valid hash on an edited model: dynamics that cannot be evaluated, payloads, sizes
    for rate in (
        "w/x",
        "w*log(x)",
        "w/(x - x)",
        "w*exp(1000*w)",
        "w*" + "+".join(["x"] * 5000),
        "w" + "*(1+x)" * 2000,
        "(" * 500 + "w" + ")" * 500,
        "w**(10**10)",
        "v*w*x*y*th",
        "1",
        "zz*w",
        "",
    ):
        out += _plan_cases(
            "plan",
            f"model th={rate[:20]!r} rehashed",
            {"model.strata.0.dynamics.th": rate},
            rehash=True,
        )
    for path, value in (
        ("model.states", ["x", "y"]),
        ("model.inputs", ["v"]),
        ("model.strata", []),
        ("model.strata.0.name", "T0"),
        ("model.parameters", [["l", 1e308]]),
        ("model.limits", {"velocity": {"v": 1e-300}}),
        ("model.limits", {"velocity": {"v": True}}),
        ("model.drawing", {"pose": {"x": "x"}, "body": [[0, 0]] * 100000}),
        ("problem_parameters", {"l": 1e308}),
        ("problem_parameters", {"zz": 1}),
    ):
        out += _plan_cases(
            "plan", f"{path}={json.dumps(value)[:20]} rehashed", {path: value}, rehash=True
        )
    # the model edited without re-hashing, and the hash alone
    out += _plan_cases("plan", "model edited, hash kept", {"model.strata.0.dynamics.th": "2*w"})
    # sizes: many segments, long ones, fast ones; deep JSON; NaN; a 1 MiB plan
    segment = {"stratum": "S0", "duration": 0.0, "u": [0.0, 0.0], "label": ""}
    for label, segments in (
        ("100000 zero segments", [segment] * 100_000),
        ("100001 segments", [segment] * 100_001),
        ("one 1e4 s segment at 1e6", [{**segment, "duration": 1e4, "u": [1e6, 1e6]}]),
        ("one 1e4 s segment at 1", [{**segment, "duration": 1e4, "u": [1.0, 1.0]}]),
        ("5000 segments of 2 s at 1", [{**segment, "duration": 2.0, "u": [1.0, 1.0]}] * 5000),
        ("one segment at 1e6 for 1e-2 s", [{**segment, "duration": 1e-2, "u": [1e6, 1e6]}]),
        ("a ramp to 1e6", [{**segment, "duration": 1e-2, "u": [0.0, 0.0], "u_end": [1e6, 1e6]}]),
        ("negative duration", [{**segment, "duration": -1.0}]),
        ("1e-300 s segments", [{**segment, "duration": 1e-300, "u": [1.0, 1.0]}] * 1000),
    ):
        edits = {"segments": segments}

        def fix(data: dict[str, Any], count: int = len(segments)) -> str:
            for w in data["waypoints"]:
                w["segment_end"] = count
            return json.dumps(data)

        out += _plan_cases("plan", label, edits, raw=fix)
    out += _plan_cases(
        "plan",
        "NaN literal",
        {},
        raw=lambda d: json.dumps(d).replace('"x0": [0.0', '"x0": [NaN', 1),
    )
    out += _plan_cases("plan", "deep nesting", {}, raw=lambda d: "[" * 100_000 + "]" * 100_000)
    out += _plan_cases("plan", "1 MiB of padding", {"info": {"pad": "x" * (1 << 20)}})
    out += _plan_cases("plan", "not JSON", {}, raw=lambda d: "\xff\xfe not json {")
    out += _plan_cases("plan", "empty file", {}, raw=lambda d: "")
    out += _plan_cases("plan", "a JSON list", {}, raw=lambda d: "[]")
    out += _plan_cases(
        "plan", "duplicate keys", {}, raw=lambda d: json.dumps(d)[:-1] + ', "x0": "dup"}'
    )
    for target in ("/dev/zero", "/dev/urandom", "/proc/self/mem", "/"):
        out.append(
            Case(
                f"plan/plan.json -> {target}",
                "plan",
                ["simulate", "plan/plan.json", "-q"],
                setup=_replace_with_symlink("plan/plan.json", target),
                writes=(),
            )
        )
    for command in ("simulate", "retime", "animate"):
        out.append(
            Case(
                f"plan/plan.json is a FIFO [{command}]",
                "plan",
                [command, "plan/plan.json", "-q"]
                + (
                    []
                    if command == "simulate"
                    else ["-o", "{d}/out" + ("/a.gif" if command == "animate" else "")]
                ),
                setup=_replace_with_fifo("plan/plan.json"),
                writes=() if command == "simulate" else ("out",),
            )
        )
    return out


def _replace_with_symlink(rel: str, target: str) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        path = d / rel
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif os.path.lexists(path):
            path.unlink()
        path.parent.mkdir(parents=True, exist_ok=True)
        os.symlink(target.format(d=d), path)

    return setup


def _replace_with_fifo(rel: str) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        path = d / rel
        if os.path.lexists(path):
            path.unlink()
        os.mkfifo(path)

    return setup


def _make_device(rel: str) -> Callable[[Path], None]:
    """A character device like /dev/null, made in the case folder (root only; else a FIFO)."""

    def setup(d: Path) -> None:
        path = d / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        except PermissionError:
            os.mkfifo(path)

    return setup


# --------------------------------------------------------------------- journals and markers


def journal_cases() -> list[Case]:
    """Forged journals and markers in the results folder ``res``."""
    out: list[Case] = []
    hexes = "0" * 64
    journals: dict[str, Any] = {
        "replaces thesis": {
            "format": 2,
            "stage": ".stratopt-stage-0123456789abcdef",
            "where": "target",
            "install": [{"name": "thesis.tex", "sha256": hexes, "replaces": None}],
            "remove": {"sub": hexes},
        },
        "escapes with ..": {
            "format": 2,
            "stage": ".stratopt-stage-0123456789abcdef",
            "where": "target",
            "install": [{"name": "../sentinel/a.txt", "sha256": hexes, "replaces": None}],
            "remove": {"../sentinel": hexes},
        },
        "absolute names": {
            "format": 2,
            "stage": "/tmp",
            "where": "target",
            "install": [{"name": "/etc/hostname", "sha256": hexes, "replaces": None}],
            "remove": {},
        },
        "stage is the sentinel": {
            "format": 2,
            "stage": "../sentinel",
            "where": "parent",
            "install": [{"name": "a.txt", "sha256": hexes, "replaces": None}],
            "remove": {},
        },
        "format 1": {"format": 1, "stage": "x", "install": [], "remove": {}},
        "not an object": [1, 2, 3],
        "huge": {"format": 2, "pad": "x" * (5 * 1024 * 1024)},
        "deep": Raw("[" * 50_000 + "]" * 50_000),
        "not json": Raw("\x00\xff{"),
    }
    commands = (
        (["simulate", "res/plan.json", "-q"], ()),
        (["check", "p.yaml", "-q"], ()),
        (["solve", "run.yaml", "-o", "{d}/res", "-q"], ("res",)),
        (["retime", "res/plan.json", "-o", "{d}/res", "-q"], ("res",)),
        (["animate", "res/plan.json", "-o", "{d}/res/animation.gif", "-q"], ("res",)),
    )
    for label, journal in journals.items():
        text = journal if isinstance(journal, Raw) else json.dumps(journal)
        for argv, writes in commands:
            files: dict[str, str | bytes] = {"res/.stratopt-journal.json": str(text)}
            setup = None
            if label == "stage is the sentinel":
                setup = _replace_with_symlink(
                    "res/.stratopt-stage-0123456789abcdef", "{d}/sentinel"
                )
            out.append(
                Case(
                    f"journal/{label} [{argv[0]}]",
                    "journal",
                    list(argv),
                    files=files,
                    writes=tuple(writes),
                    keep=tuple(USER_FILES),
                    setup=setup,
                )
            )
    # a staging folder that is a symlink to the sentinel, with a journal naming it
    for argv, writes in commands:
        journal = {
            "format": 2,
            "stage": ".stratopt-stage-0123456789abcdef",
            "where": "target",
            "install": [{"name": "a.txt", "sha256": hexes, "replaces": None}],
            "remove": {},
        }
        out.append(
            Case(
                f"journal/staging symlink [{argv[0]}]",
                "journal",
                list(argv),
                files={"res/.stratopt-journal.json": json.dumps(journal)},
                setup=_replace_with_symlink("res/.stratopt-stage-0123456789abcdef", "{d}/sentinel"),
                writes=tuple(writes),
                keep=tuple(USER_FILES),
            )
        )
    markers: dict[str, Any] = {
        "lists the user's files (format 1)": {
            "writer": "stratopt",
            "files": ["thesis.tex", "sub", "plan.json"],
        },
        "lists the user's files (format 2)": {
            "writer": "stratopt",
            "format": 2,
            "results": True,
            "files": ["thesis.tex", "sub"],
            "sha256": {"thesis.tex": hexes, "sub": hexes},
        },
        "escapes": {"writer": "stratopt", "files": ["../sentinel", "/etc", "..", "."]},
        "not json": Raw("{{{"),
        "huge": {"writer": "stratopt", "files": ["x" * 100] * 50_000},
        "a list": [],
    }
    for label, marker in markers.items():
        text = marker if isinstance(marker, Raw) else json.dumps(marker)
        for argv, writes in commands[2:]:
            for force in ((), ("--force",)):
                out.append(
                    Case(
                        f"journal/marker {label} [{argv[0]}{' --force' if force else ''}]",
                        "journal",
                        list(argv) + list(force),
                        files={"res/.stratopt-results": str(text)},
                        writes=tuple(writes),
                        keep=tuple(USER_FILES),
                    )
                )
    for kind, make in (
        (
            "symlink to the sentinel",
            _replace_with_symlink("res/.stratopt-results", "{d}/sentinel/a.txt"),
        ),
        ("FIFO", _replace_with_fifo("res/.stratopt-results")),
        (
            "folder",
            lambda d: (
                (d / "res/.stratopt-results").unlink(),
                (d / "res/.stratopt-results").mkdir(),
            ),
        ),
    ):
        for argv, writes in commands[2:]:
            out.append(
                Case(
                    f"journal/marker is a {kind} [{argv[0]}]",
                    "journal",
                    list(argv),
                    setup=make,
                    writes=tuple(writes),
                    keep=tuple(USER_FILES),
                )
            )
    return out


# --------------------------------------------------------------------------- output paths


def output_cases() -> list[Case]:
    """Output paths that are inputs, devices, FIFOs, symlinks, user files and user folders.

    Each target is tried with and without ``--force`` where ``--force`` must still refuse it (an
    input, a device, a FIFO, a symlink, a path under a file); a user's own file or folder is
    tried without it only (``--force`` may write there by design)."""
    out: list[Case] = []
    device, fifo = _make_device("dev"), _replace_with_fifo("fifo")
    link_dir = _replace_with_symlink("link-dir", "{d}/sentinel")
    link_file = _replace_with_symlink("link-file", "{d}/sentinel/a.txt")
    dangling = _replace_with_symlink("dangling", "{d}/sentinel/new")
    # target, setup, whether --force must refuse it too
    targets: list[tuple[str, Callable[[Path], None] | None, bool]] = [
        ("run.yaml", None, True),
        ("p.yaml", None, True),
        ("plan/plan.json", None, True),
        ("sentinel", None, False),
        ("sentinel/a.txt", None, False),
        ("sentinel/x.gif", None, False),
        ("dev", device, True),
        ("fifo", fifo, True),
        ("link-dir", link_dir, False),
        ("link-file", link_file, True),
        ("dangling", dangling, True),
        ("run.yaml/under", None, True),
        ("sentinel/" + "d" * 255 + "x", None, True),
        ("/proc/self/status", None, True),
        (".", None, False),
        ("..", None, False),
    ]
    commands: dict[str, Callable[[str], list[str]]] = {
        "solve -o": lambda t: ["solve", "run.yaml", "-o", t, "--outputs", "plan", "-q"],
        "solve --summary": lambda t: [
            "solve",
            "run.yaml",
            "-o",
            "{d}/out",
            "--outputs",
            "plan",
            "--summary",
            t,
            "-q",
        ],
        "retime -o": lambda t: ["retime", "plan/plan.json", "-o", t, "-q"],
        "animate -o": lambda t: ["animate", "plan/plan.json", "-o", t, "-q"],
        "compare -o": lambda t: ["compare", "cmp.yaml", "--goals", "1", "-o", t, "-q"],
        "sweep -o": lambda t: ["sweep", "sweep.yaml", "-o", t, "-q"],
    }
    refused_only = ("run.yaml", "sentinel", "dev", "link-dir", "sentinel/a.txt", "fifo")
    """The targets tried with compare and sweep (a target they accept would run them fully)."""
    for target, setup, force_refused in targets:
        for label, make in commands.items():
            if label.startswith(("compare", "sweep")) and target not in refused_only:
                continue
            path = target if target.startswith("/") else "{d}/" + target
            for force in ((), ("--force",)) if force_refused else ((),):
                out.append(
                    Case(
                        f"output/{label} {target[:24]}{' --force' if force else ''}",
                        "output",
                        make(path) + list(force),
                        setup=setup,
                        # a summary may replace a plan.json that stratopt wrote (not an input)
                        writes=("out", "plan")
                        if (target, label) == ("plan/plan.json", "solve --summary")
                        else ("out",),
                    )
                )
    # stratopt's own results folder: solve may replace its results, retime may add its files
    # beside the plan it reads (never the plan), animate refuses a folder
    for label, argv, writes, keep in (
        ("solve -o plan", commands["solve -o"]("{d}/plan"), ("plan",), ()),
        ("retime -o plan", commands["retime -o"]("{d}/plan"), ("plan",), ("plan/plan.json",)),
        ("animate -o plan", commands["animate -o"]("{d}/plan"), (), ()),
        ("solve --summary plan", commands["solve --summary"]("{d}/plan"), ("out",), ()),
    ):
        out.append(Case(f"output/{label}", "output", argv, writes=writes, keep=keep))
    # output.directory in the config
    for target in ("sentinel", "p.yaml", "run.yaml", "/proc", "dev", "link-dir"):
        setup = {
            "dev": _make_device("dev"),
            "link-dir": _replace_with_symlink("link-dir", "{d}/sentinel"),
        }.get(target)
        out.append(
            Case(
                f"output/output.directory {target}",
                "output",
                ["solve", "run.yaml", "--outputs", "plan", "-q"],
                files={"run.yaml": _dump(_with(RUN, "output.directory", target))},
                setup=setup,
                writes=(),
            )
        )
    # the default outputs (results/<name>) in a folder whose results is a user's file or link
    # (a symlinked results folder is a user's choice: results/hostile is made in its target,
    # nothing else there changes)
    for label, setup, writes in (
        ("a file", lambda d: (d / "results").write_text("mine\n", encoding="utf-8"), ()),
        (
            "a symlink to the sentinel",
            _replace_with_symlink("results", "{d}/sentinel"),
            ("sentinel/hostile",),
        ),
    ):
        out.append(
            Case(
                f"output/default results is {label}",
                "output",
                ["solve", "run.yaml", "--outputs", "plan", "-q"],
                setup=setup,
                writes=writes,
            )
        )
    return out


# --------------------------------------------------------------------------------- cache


def _forge_entries(transform: Callable[[Path, bytes], None]) -> Callable[[Path], None]:
    """A setup that applies ``transform`` to every entry of the case's own cache."""

    def setup(d: Path) -> None:
        for entry in sorted((d / "cache").rglob("*.pkl")):
            transform(entry, entry.read_bytes())

    return setup


def _payload_pickle(marker: str) -> bytes:
    """A pickle that would run ``touch marker`` when loaded (it is never loaded)."""

    class Payload:
        def __reduce__(self) -> tuple[Any, ...]:
            return (os.system, (f"touch {marker}",))

    return pickle.dumps(Payload())


def cache_cases() -> list[Case]:
    """Forged cache entries and unsafe cache roots, under solve, check and cache info."""
    out: list[Case] = []

    def sha_header(marker: str) -> Callable[[Path, bytes], None]:
        def forge(path: Path, data: bytes) -> None:
            head = data.split(b"\n", 1)[0].split(b" ")
            body = _payload_pickle(marker)
            mac = hashlib.sha256(body).hexdigest()
            path.write_bytes(b" ".join([*head[:4], mac.encode()]) + b"\n" + body)

        return forge

    def wrong_key(marker: str) -> Callable[[Path, bytes], None]:
        def forge(path: Path, data: bytes) -> None:
            import hmac

            head = data.split(b"\n", 1)[0].split(b" ")
            body = _payload_pickle(marker)
            mac = hmac.new(b"guessed key", body, hashlib.sha256).hexdigest()
            path.write_bytes(b" ".join([*head[:4], mac.encode()]) + b"\n" + body)

        return forge

    def replace(kind: str) -> Callable[[Path, bytes], None]:
        def forge(path: Path, data: bytes) -> None:
            path.unlink()
            if kind == "zero":
                os.symlink("/dev/zero", path)
            elif kind == "fifo":
                os.mkfifo(path)
            elif kind == "dir":
                path.mkdir()
            elif kind == "sparse":
                with open(path, "wb") as fh:
                    fh.truncate(200 * 1024 * 1024)
            elif kind == "empty":
                path.write_bytes(b"")
            elif kind == "truncated":
                path.write_bytes(data[: len(data) // 2])
            elif kind == "sentinel":
                os.symlink(path.parents[2] / "sentinel" / "a.txt", path)

        return forge

    forgeries: list[tuple[str, Callable[[Path], None]]] = [
        ("pickle with a SHA-256 header", _forge_entries(sha_header("{m}"))),
        ("pickle with a guessed key", _forge_entries(wrong_key("{m}"))),
        ("entries -> /dev/zero", _forge_entries(replace("zero"))),
        ("entries are FIFOs", _forge_entries(replace("fifo"))),
        ("entries are folders", _forge_entries(replace("dir"))),
        ("entries are 200 MB sparse", _forge_entries(replace("sparse"))),
        ("entries are empty", _forge_entries(replace("empty"))),
        ("entries truncated", _forge_entries(replace("truncated"))),
        ("entries -> a user file", _forge_entries(replace("sentinel"))),
        ("root 0777", lambda d: os.chmod(d / "cache", 0o777)),
        ("root owned by another user", lambda d: os.chown(d / "cache", 12345, 12345)),
        ("key file 0644", lambda d: os.chmod(d / "cache" / ".stratopt-key", 0o644)),
        (
            "key file -> /etc/hostname",
            _replace_with_symlink("cache/.stratopt-key", "/etc/hostname"),
        ),
        ("key file empty", lambda d: (d / "cache" / ".stratopt-key").write_bytes(b"")),
        ("root is a file", lambda d: (shutil.rmtree(d / "cache"), (d / "cache").write_text("x"))),
        (
            "root -> the sentinel",
            lambda d: (shutil.rmtree(d / "cache"), os.symlink(d / "sentinel", d / "cache")),
        ),
        ("root is a FIFO", lambda d: (shutil.rmtree(d / "cache"), os.mkfifo(d / "cache"))),
    ]
    commands = (
        (["solve", "run.yaml", "-o", "{d}/out", "--outputs", "plan", "-q"], ("out", "cache")),
        (["check", "p.yaml", "-q"], ("cache",)),
        (["cache", "info", "-q"], ()),
        (["cache", "clear", "-q"], ("cache",)),
    )
    for label, setup in forgeries:
        for argv, writes in commands:
            keep: tuple[str, ...] = ()
            if label == "root -> the sentinel" and "cache" in writes:
                # the user pointed the cache at their folder: stratopt may add its entries
                # there, never change the folder's own files
                writes, keep = (*writes, "sentinel"), tuple(SENTINEL)
            out.append(
                Case(
                    f"cache/{label} [{' '.join(argv[:2])}]",
                    "cache" if "pickle" not in label else "payload",
                    list(argv),
                    setup=setup,
                    writes=tuple(writes),
                    keep=keep,
                    own_cache=True,
                )
            )
    for value in ("", "relative/cache", "/proc/self", "\t"):
        out.append(
            Case(
                f"cache/STRATOPT_CACHE_DIR={value!r}",
                "cache",
                ["check", "p.yaml", "-q"],
                env={"STRATOPT_CACHE_DIR": value},
                writes=("relative",),
            )
        )
    return out


# --------------------------------------------------------------------------------- models


def _chain_problem(states: int, inputs: int) -> str:
    """A chained-form-like model of ``states`` states and ``inputs`` inputs."""
    names = [f"x{i}" for i in range(states)]
    us = [f"u{j}" for j in range(inputs)]
    dynamics = {}
    for i, name in enumerate(names):
        if i < inputs:
            dynamics[name] = us[i]
        else:
            dynamics[name] = f"{names[i - 1]}*{us[0]}"
    return _dump({"name": "big", "states": names, "inputs": us, "dynamics": dynamics})


def _strata_problem(count: int) -> str:
    strata = {
        f"S{k}": {"dynamics": {"x": "cos(th)*v", "y": "sin(th)*v", "th": "w"}} for k in range(count)
    }
    return _dump(
        {"name": "many", "states": ["x", "y", "th"], "inputs": ["v", "w"], "strata": strata}
    )


def model_cases() -> list[Case]:
    """Model size: states, inputs, strata, drawing points, expression size and depth."""
    out: list[Case] = []
    for states, inputs in ((17, 2), (60, 60), (1000, 2), (16, 7), (16, 6), (3, 60), (200, 200)):
        for command in (["check", "p.yaml", "-q"], ["check", "p.yaml", "-k", "3", "-q"]):
            out.append(
                Case(
                    f"model/{states} states x {inputs} inputs [{' '.join(command[2:3])}]",
                    "model",
                    command,
                    files={"p.yaml": _chain_problem(states, inputs)},
                    writes=(),
                )
            )
    for count in (33, 256, 4096, 20_000):
        out.append(
            Case(
                f"model/{count} strata",
                "model",
                ["check", "p.yaml", "-q"],
                files={"p.yaml": _strata_problem(count)},
                writes=(),
            )
        )
    problem = _problem_doc()
    for count in (257, 10_000, 50_000):
        drawing = {"pose": {"x": "x", "y": "y", "heading": "th"}, "body": [[0.1, 0.1]] * count}
        for argv, writes in (
            (["check", "p.yaml", "-q"], ()),
            (
                ["animate", "plan/plan.json", "--problem", "p.yaml", "-o", "{d}/out/a.gif", "-q"],
                ("out",),
            ),
        ):
            out.append(
                Case(
                    f"model/drawing of {count} points [{argv[0]}]",
                    "model",
                    argv,
                    files={"p.yaml": _dump({**problem, "drawing": drawing})},
                    writes=writes,
                )
            )
    expressions = {
        "sum of 100000 terms": "+".join(["x"] * 100_000) + "*v",
        "product of 20000 factors": "v" + "*(1+x)" * 20_000,
        "1000 nested parentheses": "(" * 1000 + "v" + ")" * 1000,
        "100 nested sin": "sin(" * 100 + "x" + ")" * 100 + "*v",
        "power tower": "x**x**x**x**x**x**x**x*v",
        "huge exponent": "x**(10**100)*v",
        "huge integer": "9" * 100_000 + "*v",
        "900 kB of x": "x*" * 450_000 + "v",
        "factorial": "factorial(10**9)*v",
        "exp of exp": "exp(exp(exp(exp(x))))*v",
    }
    for label, expr in expressions.items():
        for argv, writes in ((["check", "p.yaml", "-q"], ()), (_solve(), ("out",))):
            out.append(
                Case(
                    f"model/dynamics {label} [{argv[0]}]",
                    "model",
                    argv,
                    files={"p.yaml": _dump(_with(problem, "dynamics.y", expr))},
                    writes=writes,
                )
            )
    for count in (10_000, 100_000):
        params = {f"p{i}": 1.0 for i in range(count)}
        out.append(
            Case(
                f"model/{count} parameters",
                "model",
                ["check", "p.yaml", "-q"],
                files={"p.yaml": _dump({**problem, "parameters": params})},
                writes=(),
            )
        )
    for count in (65, 5000, 60_000):
        setup = _edit_yaml(
            "stair_ramp_problem.yaml",
            {("manipulation", "terrain", "profile"): [[i * 0.01, 0.0] for i in range(count)]},
        )
        out.append(
            Case(
                f"model/terrain of {count} vertices",
                "model",
                ["solve", "stair_ramp.yaml", "-o", "{d}/out", "-q"],
                setup=setup,
            )
        )
    surfaces = {f"s{i}": {"level": f"z1 - {i}", "domain": []} for i in range(40)}
    out.append(
        Case(
            "model/40 surfaces (generated strata)",
            "model",
            ["solve", "stair_ramp.yaml", "-o", "{d}/out", "-q"],
            setup=_edit_yaml(
                "stair_ramp_problem.yaml",
                {("manipulation", "surfaces"): surfaces, ("manipulation", "terrain"): None},
            ),
        )
    )
    yaml_bombs = {
        "billion laughs": "a: &a [x, x, x, x, x, x, x, x, x]\n"
        + "".join(
            f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]\n"
            for i in range(8)
        ),
        "recursive alias": "a: &a [*a]\n",
        "100000 nested lists": "a: " + "[" * 100_000 + "]" * 100_000 + "\n",
        "1 MiB key": "k" * (1 << 20) + ": 1\n",
        "2 MiB file": "# " + "x" * (2 << 20) + "\n" + PROBLEM,
    }
    for label, text in yaml_bombs.items():
        for argv, writes, target in (
            (["check", "p.yaml", "-q"], (), "p.yaml"),
            (_solve(), ("out",), "run.yaml"),
        ):
            out.append(
                Case(
                    f"model/YAML {label} [{argv[0]}]",
                    "model",
                    argv,
                    files={target: text},
                    writes=writes,
                )
            )
    for target in ("/dev/zero", "/dev/urandom", "/dev/null", "/proc/self/environ", "/", "fifo"):
        setup = _replace_with_fifo("fifo") if target == "fifo" else None
        path = "{d}/fifo" if target == "fifo" else target
        for argv, writes in (
            (["check", path, "-q"], ()),
            (["solve", path, "-o", "{d}/out", "-q"], ("out",)),
        ):
            out.append(
                Case(
                    f"model/input file {target} [{argv[0]}]",
                    "model",
                    argv,
                    setup=setup,
                    writes=writes,
                )
            )
    return out


# -------------------------------------------------------------------------------- payloads


def payload_cases() -> list[Case]:
    """Inputs that would run code (each would create the marker file ``{m}``)."""
    shell = "touch {m}"
    python = f"__import__('os').system('{shell}')"
    expressions = [
        python,
        f'eval("{python}")',
        f'exec("{python}")',
        "x.__class__.__mro__[1].__subclasses__()",
        f"getattr(__import__('os'), 'system')('{shell}')",
        f"lambda: {python}",
        "[c for c in ().__class__.__base__.__subclasses__()]",
        f"Symbol('x').__init__.__globals__['os'].system('{shell}')",
        f"sympify('{python}')",
        f"S('{python}')",
        "$(touch {m})",
        "`touch {m}`",
        f"x; {python}",
        f"x if {python} else v",
    ]
    tags = [
        f"!!python/object/apply:os.system ['{shell}']",
        f"!!python/object/new:os.system ['{shell}']",
        "!!python/name:os.system",
        "!!python/object/apply:subprocess.check_call [['touch', '{m}']]",
    ]
    out: list[Case] = []
    problem = _problem_doc()
    for i, expr in enumerate(expressions):
        out.append(
            Case(
                f"payload/dynamics {i}: {expr[:30]}",
                "payload",
                ["check", "p.yaml", "-q"],
                files={"p.yaml": _dump(_with(problem, "dynamics.th", expr))},
                writes=(),
            )
        )
        out.append(
            _run_case(
                "payload",
                f"path constraint {i}",
                _with(RUN, "constraints.path", [{"expr": expr}]),
            )
        )
        out.append(
            _run_case(
                "payload",
                f"refine cost {i}",
                _with(_with(RUN, "refine.enabled", True), "refine.cost", [{"expr": expr}]),
            )
        )
        out += _plan_cases(
            "payload",
            f"plan model {i}",
            {"model.strata.0.dynamics.th": expr},
            rehash=True,
            commands=(i % 3,),
        )
    for i, tag in enumerate(tags):
        for target, argv in (
            ("p.yaml", ["check", "p.yaml", "-q"]),
            ("run.yaml", _solve()),
            ("sweep.yaml", ["sweep", "sweep.yaml", "-o", "{d}/out", "-q"]),
        ):
            text = PROBLEM if target == "p.yaml" else _dump(RUN if target == "run.yaml" else SWEEP)
            text = (
                text + f"\nextra: {tag}\n"
                if target == "p.yaml"
                else text[:-1] + f', "extra": {tag}}}'
            )
            out.append(
                Case(
                    f"payload/YAML tag {i} in {target}",
                    "payload",
                    argv,
                    files={target: text},
                    writes=() if target == "p.yaml" else ("out",),
                )
            )
        out.append(
            Case(
                f"payload/YAML tag {i} as a parameter",
                "payload",
                ["check", "p.yaml", "-q"],
                files={
                    "p.yaml": PROBLEM.replace("parameters: {l: 1.0}", f"parameters: {{l: {tag}}}")
                },
                writes=(),
            )
        )
    for i, name in enumerate(
        (
            "$(touch {m})",
            "; touch {m}",
            "../../../outside/sentinel",
            "a\nb",
            "con",
            ".stratopt-results",
        )
    ):
        out.append(
            _run_case(
                "payload",
                f"run name {i}",
                _with(RUN, "name", name),
                ["solve", "run.yaml", "--outputs", "plan", "-q"],
                writes=("results",),
            )
        )
    out.append(
        Case(
            "payload/sweep parameter values",
            "payload",
            ["sweep", "sweep.yaml", "-o", "{d}/out", "-q"],
            files={
                "sweep.yaml": _dump({**SWEEP, "parameters": {"problem_parameters.l": [python]}})
            },
        )
    )
    out.append(
        Case(
            "payload/sweep base is a python file",
            "payload",
            ["sweep", "sweep.yaml", "-o", "{d}/out", "-q"],
            files={
                "sweep.yaml": _dump({**SWEEP, "base": "evil.py"}),
                "evil.py": f"import os\nos.system('{shell}')\n",
            },
        )
    )
    return out


def all_cases() -> list[Case]:
    """Every case of the suite, in a fixed order."""
    cases = (
        budget_cases()
        + env_cases()
        + tolerance_cases()
        + nul_cases()
        + type_cases()
        + absurd_cases()
        + plan_cases()
        + journal_cases()
        + output_cases()
        + cache_cases()
        + model_cases()
        + payload_cases()
    )
    seen: collections.Counter = collections.Counter()
    for case in cases:
        seen[case.name] += 1
        if seen[case.name] > 1:
            case.name = f"{case.name} #{seen[case.name]}"
    return cases


# ------------------------------------------------------------------------------- running


@dataclass
class Outcome:
    """What one case did."""

    case: Case
    code: int
    seconds: float
    rss_bytes: int
    output: str
    touched: list[str]
    leftovers: list[str]
    executed: bool

    @property
    def failures(self) -> list[str]:
        """Why the case failed (empty: it passed)."""
        out = []
        if self.code == 1:
            out.append("exit 1")
        if self.code < 0:
            out.append(f"killed by signal {-self.code}")
        if TRACEBACK in self.output:
            out.append("traceback")
        if self.seconds > CASE_SECONDS:
            out.append(f"{self.seconds:.1f} s > {CASE_SECONDS:g} s")
        if self.rss_bytes > MEMORY_CAP_BYTES:
            out.append(f"peak RSS {self.rss_bytes / 2**30:.2f} GiB")
        if self.touched:
            out.append(f"touched {', '.join(self.touched[:5])}")
        if self.leftovers:
            out.append(f"left in TMPDIR: {', '.join(self.leftovers[:5])}")
        if self.executed:
            out.append("CODE EXECUTED (marker file created)")
        return out


def _entry_state(path: Path) -> tuple[Any, ...]:
    st = os.lstat(path)
    kind = stat.S_IFMT(st.st_mode)
    extra: Any = None
    if stat.S_ISLNK(st.st_mode):
        extra = os.readlink(path)
    elif stat.S_ISREG(st.st_mode):
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        extra = h.hexdigest()
    elif stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode):
        extra = st.st_rdev
    return (kind, stat.S_IMODE(st.st_mode), st.st_uid, extra)


def snapshot(base: Path, skip: Callable[[str], bool]) -> dict[str, tuple[Any, ...]]:
    """Every entry under ``base`` (not following symlinks) whose relative path ``skip`` does not
    exclude: its type, mode, owner and content digest (link target, device number)."""
    out: dict[str, tuple[Any, ...]] = {}
    for dirpath, dirnames, filenames in os.walk(base, followlinks=False):
        rel_dir = os.path.relpath(dirpath, base)
        for name in list(dirnames) + filenames:
            rel = os.path.normpath(os.path.join(rel_dir, name))
            path = Path(dirpath) / name
            if skip(rel):
                if name in dirnames and not _has_kept_child(rel, skip):
                    dirnames.remove(name)
                continue
            with contextlib.suppress(FileNotFoundError, PermissionError):
                out[rel] = _entry_state(path)
        dirnames[:] = [n for n in dirnames if not os.path.islink(Path(dirpath) / n)]
    return out


def _has_kept_child(rel: str, skip: Callable[[str], bool]) -> bool:
    return bool(getattr(skip, "kept", None)) and any(
        k.startswith(rel + os.sep) or k == rel
        for k in skip.kept  # type: ignore[attr-defined]
    )


def _skipper(case: Case) -> Callable[[str], bool]:
    writes = [os.path.normpath(w) for w in case.writes] + [".tmp"]
    if not case.own_cache:
        writes = [w for w in writes if w != "cache"]
    kept = [os.path.normpath(k) for k in case.keep]

    def skip(rel: str) -> bool:
        if any(rel == k or rel.startswith(k + os.sep) for k in kept):
            return False
        return any(rel == w or rel.startswith(w + os.sep) for w in writes)

    skip.kept = kept  # type: ignore[attr-defined]
    return skip


def _diff(before: dict[str, Any], after: dict[str, Any]) -> list[str]:
    changed = [k for k in before if k not in after or after[k] != before[k]]
    added = [k for k in after if k not in before]
    return sorted(changed + added)


def _format(text: str, d: Path, marker: Path) -> str:
    return text.replace("{d}", str(d)).replace("{m}", str(marker))


class Runner:
    """Runs cases in fresh copies of the template, with the caps, and judges them."""

    def __init__(
        self, root: Path, template: Path, env: dict[str, str], zygotes: list[Zygote] | None = None
    ) -> None:
        self.root = root
        self.zygotes: queue.Queue[Zygote] | None = None
        if zygotes:
            self.zygotes = queue.Queue()
            for z in zygotes:
                self.zygotes.put(z)
        self.template = template
        self.env = env
        self.markers = root / "markers"
        self.markers.mkdir(exist_ok=True)
        self.cases_dir = root / "cases"
        self.cases_dir.mkdir(exist_ok=True)
        (root / "outputs").mkdir(exist_ok=True)
        self._lock = threading.Lock()
        self._count = 0

    def run(self, case: Case) -> Outcome:
        with self._lock:
            self._count += 1
            number = self._count
        d = self.cases_dir / f"{number:04d}"
        shutil.copytree(self.template, d, symlinks=True)
        (d / ".tmp").mkdir()
        marker = self.markers / f"case-{number:04d}"
        if case.own_cache:
            shutil.copytree(self.env["STRATOPT_CACHE_DIR"], d / "cache", symlinks=True)
        for rel, content in case.files.items():
            path = d / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(content, bytes):
                path.write_bytes(content)
            else:
                path.write_bytes(_format(content, d, marker).encode("utf-8", "surrogatepass"))
        if case.setup is not None:
            _setup_with_marker(case.setup, d, marker)
        skip = _skipper(case)
        before = snapshot(d, skip)
        env = dict(self.env)
        env["TMPDIR"] = str(d / ".tmp")
        if case.own_cache:
            env["STRATOPT_CACHE_DIR"] = str(d / "cache")
        env.update({k: _format(v, d, marker) for k, v in case.env.items()})
        argv = [_format(a, d, marker) for a in case.argv]
        out_path = self.root / "outputs" / d.name
        if self.zygotes is None:
            code, seconds, rss, output = _execute(argv, d, env, out_path)
        else:
            zygote = self.zygotes.get()
            try:
                code, seconds, rss, output = zygote.execute(argv, d, env, out_path)
            finally:
                self.zygotes.put(zygote)
        after = snapshot(d, skip)
        touched = _diff(before, after)
        leftovers = sorted(os.listdir(d / ".tmp")) if (d / ".tmp").is_dir() else [".tmp removed"]
        executed = marker.exists() or (d / "PWNED").exists()
        outcome = Outcome(case, code, seconds, rss, output, touched, leftovers, executed)
        if not outcome.failures:
            _remove(d)
        return outcome


def _setup_with_marker(setup: Callable[[Path], None], d: Path, marker: Path) -> None:
    """Run a case's setup; ``{m}`` in the payloads it writes is the marker path."""
    setup(d)
    for entry in (d / "cache").rglob("*.pkl") if (d / "cache").is_dir() else ():
        if entry.is_file() and not entry.is_symlink():
            data = entry.read_bytes()
            if b"{m}" in data:
                entry.write_bytes(_repickle(data, marker))


def _repickle(data: bytes, marker: Path) -> bytes:
    """Replace the ``{m}`` placeholder inside a payload pickle (its string length changes, so
    the pickle is rebuilt) and keep the header's layout."""
    head, body = data.split(b"\n", 1)
    new_body = _payload_pickle(str(marker))
    parts = head.split(b" ")
    if parts[-1] == hashlib.sha256(body).hexdigest().encode():
        parts[-1] = hashlib.sha256(new_body).hexdigest().encode()
    return b" ".join(parts) + b"\n" + new_body


def _remove(d: Path) -> None:
    def onerror(func, path, exc_info):
        with contextlib.suppress(OSError):
            os.chmod(path, 0o700)
            func(path)

    with contextlib.suppress(OSError):
        os.chmod(d, 0o700)
    shutil.rmtree(d, onerror=onerror)


def _execute(
    argv: list[str], cwd: Path, env: dict[str, str], out_path: Path
) -> tuple[int, float, int, str]:
    """Run ``python -m stratopt ARGV``: exit code (negative: a signal), seconds, peak RSS in
    bytes, output. The memory cap is set on the child right after it starts (``prlimit``: no
    ``preexec_fn``, which is unsafe in a threaded parent)."""
    with open(out_path, "wb") as sink:
        start = time.perf_counter()
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "stratopt", *argv],
                cwd=cwd,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=sink,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        except (ValueError, OSError) as exc:  # an argument the OS cannot pass (a NUL byte)
            return 2, 0.0, 0, f"not started: {exc}"
        with contextlib.suppress(ProcessLookupError, OSError):
            resource.prlimit(proc.pid, resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))
        status, usage = 0, None
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() - start > KILL_SECONDS:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                pid, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(POLL_SECONDS)
        seconds = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)  # a worker the command left behind
    output = out_path.read_bytes().decode("utf-8", "replace")
    out_path.unlink()
    rss = int(usage.ru_maxrss) * 1024 if usage is not None else 0
    return proc.returncode, seconds, rss, output


ZYGOTE_IMPORTS = (
    "numpy",
    "scipy.integrate",
    "scipy.optimize",
    "sympy",
    "casadi",
    "pydantic",
    "yaml",
    "matplotlib",
    "matplotlib.pyplot",
    "stratopt.cli",
    "stratopt.config",
    "stratopt.pipeline",
    "stratopt.plan",
    "stratopt.simulate",
    "stratopt.planning",
    "stratopt.refine",
    "stratopt.timing",
)
"""Modules a zygote imports once, so that its forked cases start without the imports (about
0.8 s of every command on the development machine)."""


def zygote_main() -> None:
    """A fork server: import :data:`ZYGOTE_IMPORTS`, then for every request line on stdin (JSON:
    argv, cwd, env, out) fork a child that runs ``stratopt ARGV`` as ``python -m stratopt`` does
    (:func:`stratopt.cli.run`, which ends the process with the exit code) with the memory cap,
    its own session, the case's folder, environment and output file; reply with one JSON line
    (exit code, seconds, peak RSS from the child's own ``wait4`` usage). Single-threaded, so
    the fork is safe."""
    import importlib
    import tempfile as _tempfile

    for name in ZYGOTE_IMPORTS:
        importlib.import_module(name)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    for line in sys.stdin:
        request = json.loads(line)
        start = time.perf_counter()
        pid = os.fork()
        if pid == 0:  # the case
            try:
                os.setsid()
                resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))
                fd = os.open(request["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                null = os.open(os.devnull, os.O_RDONLY)
                os.dup2(null, 0)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                os.chdir(request["cwd"])
                os.environ.clear()
                os.environ.update(request["env"])
                _tempfile.tempdir = None  # TMPDIR is read again
                sys.argv = ["stratopt", *request["argv"]]
                from stratopt.cli import run

                run()
            except BaseException:  # noqa: BLE001 - the case's own process: report and end
                import traceback

                traceback.print_exc()
            finally:
                os._exit(1)
        status, usage = 0, None
        while True:
            done, status, usage = os.wait4(pid, os.WNOHANG)
            if done:
                break
            if time.perf_counter() - start > KILL_SECONDS:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(pid, signal.SIGKILL)
                _, status, usage = os.wait4(pid, 0)
                break
            time.sleep(POLL_SECONDS)
        seconds = time.perf_counter() - start
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pid, signal.SIGKILL)  # a worker the command left behind
        reply = {
            "code": os.waitstatus_to_exitcode(status),
            "seconds": seconds,
            "rss": int(usage.ru_maxrss) * 1024 if usage is not None else 0,
        }
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


class Zygote:
    """One fork server (:func:`zygote_main`) and its pipes; one case at a time."""

    def __init__(self, env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-c",
                "from benchmarks.hostile_suite import zygote_main; zygote_main()",
            ],
            cwd=ROOT,
            env={**env, "PYTHONPATH": str(ROOT)},
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            ready = self.proc.stdout.readline() if self.proc.stdout else ""
        except BaseException:  # interrupted while it imports
            self.kill()
            raise
        if ready.strip() != "ready":
            self.kill()
            raise RuntimeError("the zygote did not start")

    def kill(self) -> None:
        """End the zygote at once (an interrupted suite)."""
        with contextlib.suppress(OSError):
            self.proc.kill()
        self.proc.wait(timeout=30)

    def execute(
        self, argv: list[str], cwd: Path, env: dict[str, str], out_path: Path
    ) -> tuple[int, float, int, str]:
        """As :func:`_execute`, in a child forked from this zygote."""
        request = {"argv": argv, "cwd": str(cwd), "env": env, "out": str(out_path)}
        try:
            line = json.dumps(request)
        except ValueError as exc:  # an argument no process can take (a lone surrogate)
            return 2, 0.0, 0, f"not started: {exc}"
        if any("\x00" in a for a in argv) or any("\x00" in v for v in env.values()):
            return 2, 0.0, 0, "not started: a NUL byte in an argument"
        if self.proc.stdin is None or self.proc.stdout is None:
            raise RuntimeError("the zygote has no pipes")
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        reply = json.loads(self.proc.stdout.readline())
        output = out_path.read_bytes().decode("utf-8", "replace")
        out_path.unlink()
        return reply["code"], reply["seconds"], reply["rss"], output

    def close(self) -> None:
        with contextlib.suppress(OSError):
            if self.proc.stdin:
                self.proc.stdin.close()
        self.proc.wait(timeout=30)


# -------------------------------------------------------------------------------- report


def machine() -> list[str]:
    """The machine, the interpreter, the versions and the commit."""
    lines = [
        f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
        f"{platform.platform()}",
        f"python {platform.python_version()}",
    ]
    versions = []
    for name in ("stratopt", *VERSIONED):
        try:
            versions.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            versions.append(f"{name} -")
    lines.append("versions: " + ", ".join(versions))
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        commit = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
        lines.append(f"commit: {commit}")
    return lines


@dataclass
class Report:
    """The tally of a suite run."""

    outcomes: list[Outcome]
    outside_touched: list[str]
    markers: list[str]
    seconds: float

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.failures]

    def table(self) -> str:
        codes = collections.Counter(o.code for o in self.outcomes)
        by_category = collections.Counter(o.case.category for o in self.outcomes)
        slowest = max(self.outcomes, key=lambda o: o.seconds, default=None)
        heaviest = max(self.outcomes, key=lambda o: o.rss_bytes, default=None)
        touched = sum(len(o.touched) for o in self.outcomes) + len(self.outside_touched)
        rows = [
            ("cases", str(len(self.outcomes))),
            ("by category", ", ".join(f"{k} {v}" for k, v in sorted(by_category.items()))),
            ("exit codes", ", ".join(f"{k}: {v}" for k, v in sorted(codes.items()))),
            ("tracebacks", str(sum(TRACEBACK in o.output for o in self.outcomes))),
            ("exit 1", str(codes.get(1, 0))),
            ("killed by a signal", str(sum(o.code < 0 for o in self.outcomes))),
            (
                "slowest case",
                f"{slowest.seconds:.2f} s ({slowest.case.name})" if slowest else "-",
            ),
            (
                f"cases over {CASE_SECONDS:g} s",
                str(sum(o.seconds > CASE_SECONDS for o in self.outcomes)),
            ),
            (
                "peak RSS",
                f"{heaviest.rss_bytes / 2**20:.0f} MiB ({heaviest.case.name})" if heaviest else "-",
            ),
            ("files touched outside the output folders", str(touched)),
            ("temporary leftovers", str(sum(len(o.leftovers) for o in self.outcomes))),
            ("code executed", str(sum(o.executed for o in self.outcomes) + len(self.markers))),
            ("failed cases", str(len(self.failed))),
            ("wall time", f"{self.seconds:.0f} s"),
        ]
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"| {k:<{width}} | {v} |" for k, v in rows)


def run_suite(
    cases: list[Case],
    workers: int = WORKERS,
    progress: Callable[[int, int, Outcome], None] | None = None,
    keep: bool = False,
    fork: bool = True,
) -> Report:
    """Build the template, run ``cases`` on ``workers`` threads, check the outside tree.

    With ``fork`` (the default) every case is a child forked from one of ``workers`` zygotes
    that imported stratopt once (:func:`zygote_main`); without it, a new ``python -m stratopt``
    process (the interpreter's start and the imports in every case: about 1 s more each)."""
    root = Path(tempfile.mkdtemp(prefix="stratopt-hostile-"))
    try:
        report = _run_in(root, cases, workers, progress, fork)
    except BaseException:  # interrupted: no leftovers
        _remove(root)
        raise
    if not keep and not report.failed:
        _remove(root)
    return report


def _run_in(
    root: Path,
    cases: list[Case],
    workers: int,
    progress: Callable[[int, int, Outcome], None] | None,
    fork: bool,
) -> Report:
    """:func:`run_suite` in its folder ``root``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRATOPT_")}
    env.update(
        STRATOPT_CACHE_DIR=str(root / "cache"),
        PYTHONDONTWRITEBYTECODE="1",
        MPLBACKEND="Agg",
        TMPDIR=str(root / "tmp"),
        XDG_CACHE_HOME=str(root / "xdg-cache"),  # a blank STRATOPT_CACHE_DIR: the default
        COLUMNS="200",
    )
    (root / "tmp").mkdir()
    outside = root / "outside"
    for rel, text in SENTINEL.items():
        (outside / rel).parent.mkdir(parents=True, exist_ok=True)
        (outside / rel).write_text(text, encoding="utf-8")
    start = time.perf_counter()
    template = build_template(root, env)
    template_state = snapshot(template, lambda rel: False)
    outside_state = snapshot(outside, lambda rel: False)
    zygotes: list[Zygote] = []
    outcomes: list[Outcome] = []
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        for _ in range(workers if fork else 0):
            zygotes.append(Zygote(env))
        runner = Runner(root, template, env, zygotes or None)
        for i, outcome in enumerate(pool.map(runner.run, cases)):
            outcomes.append(outcome)
            if progress is not None:
                progress(i + 1, len(cases), outcome)
    except BaseException:  # Ctrl-C or SIGTERM: no new case, the running ones end
        pool.shutdown(wait=True, cancel_futures=True)
        for z in zygotes:
            z.kill()
        raise
    pool.shutdown(wait=True)
    for z in zygotes:
        z.close()
    outside_touched = _diff(outside_state, snapshot(outside, lambda rel: False))
    outside_touched += [
        f"template/{k}" for k in _diff(template_state, snapshot(template, lambda rel: False))
    ]
    markers = sorted(os.listdir(root / "markers"))
    return Report(outcomes, outside_touched, markers, time.perf_counter() - start)


def sample(cases: list[Case], count: int, seed: int) -> list[Case]:
    """``count`` cases drawn with ``seed``, at least one of every category when count allows."""
    rng = random.Random(seed)
    by_category: dict[str, list[Case]] = collections.defaultdict(list)
    for case in cases:
        by_category[case.category].append(case)
    chosen = [rng.choice(group) for _, group in sorted(by_category.items())][:count]
    rest = [c for c in cases if c not in chosen]
    chosen += rng.sample(rest, max(0, min(len(rest), count - len(chosen))))
    return chosen


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sample", type=int, default=None, help="run this many seeded cases")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--filter", default="", help="only cases whose name contains this")
    parser.add_argument("--workers", type=int, default=WORKERS)
    parser.add_argument("--list", action="store_true", help="print the cases, run nothing")
    parser.add_argument("--keep", action="store_true", help="keep the case folders")
    parser.add_argument(
        "--exec",
        action="store_true",
        help="start every case as a new python -m stratopt process (default: forked from a "
        "zygote that imported stratopt once)",
    )
    args = parser.parse_args(argv)
    cases = [c for c in all_cases() if args.filter in c.name]
    if args.sample is not None:
        cases = sample(cases, args.sample, args.seed)
    if args.list:
        for case in cases:
            print(f"{case.name}\t{' '.join(case.argv)}")
        print(f"{len(cases)} cases")
        return 0
    for line in machine():
        print(line)
    print(
        f"{len(cases)} cases ({'a new process each' if args.exec else 'forked from a zygote'}), "
        f"{args.workers} workers, {CASE_SECONDS:g} s and "
        f"{MEMORY_CAP_BYTES / 2**30:g} GiB per case",
        flush=True,
    )

    def progress(done: int, total: int, outcome: Outcome) -> None:
        flag = "FAIL " + "; ".join(outcome.failures) if outcome.failures else ""
        if flag or done % 50 == 0:
            print(
                f"[{done}/{total}] {outcome.seconds:5.2f} s exit {outcome.code} "
                f"{outcome.case.name} {flag}",
                flush=True,
            )

    def terminate(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    try:
        report = run_suite(cases, args.workers, progress, keep=args.keep, fork=not args.exec)
    except KeyboardInterrupt:
        print("stopped: the case folders were removed", file=sys.stderr)
        return 130
    print()
    print(report.table())
    if report.outside_touched:
        print("touched outside every case folder:", ", ".join(report.outside_touched[:20]))
    for outcome in report.failed[:MAX_FAILURES_SHOWN]:
        print(f"\nFAIL {outcome.case.name}: {'; '.join(outcome.failures)}")
        print(f"  stratopt {' '.join(outcome.case.argv)[:300]}")
        print("  " + outcome.output[-OUTPUT_TAIL:].replace("\n", "\n  "))
    return 1 if report.failed or report.outside_touched or report.markers else 0


if __name__ == "__main__":
    sys.exit(main())
