"""Write ``tests/slow_tests.txt``: the test functions that take long, measured by pytest.

Usage::

    python -m pytest -n 2 -p no:randomly --durations=0 > durations.txt
    python tools/slow_tests.py durations.txt            # writes tests/slow_tests.txt

A test (one parametrisation of a test function) is listed when one of its phases (setup, call or
teardown) took at least ``--threshold`` seconds (default :data:`THRESHOLD_SECONDS`).
``tests/conftest.py`` marks every listed test ``slow``; the CI's run at the lowest releases
(``.ci/run``) deselects them with ``-m "not slow"``, and the full suite (the README's command, the
newest releases) runs them all. A measurement on another machine, or with a new heavy test, is
taken into the list by running this tool again; the list names the seconds measured, and
``tests/test_slow_list.py`` checks that every listed test function exists.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIST_PATH = ROOT / "tests" / "slow_tests.txt"
THRESHOLD_SECONDS = 4.0
"""A phase this long, on the 2-core CI machine with two workers, makes its function slow."""
DURATION_LINE = re.compile(r"^(?P<seconds>[0-9.]+)s (?:setup|call|teardown)\s+(?P<node>.+?)\s*$")
HEADER = """\
# Tests marked `slow` by tests/conftest.py (deselect them with -m "not slow").
# Written by tools/slow_tests.py from a `pytest --durations=0` run: a test is listed when one
# of its phases (setup, call, teardown) took at least {threshold:g} s. Columns: the longest phase
# measured (s), the test's node id (file::function[parameters]).
"""


def node_id_of(node: str) -> str:
    """``tests/f.py::test_x[param]@group`` -> ``tests/f.py::test_x[param]``: the node id without
    the xdist group that ``--dist loadgroup`` appends."""
    head, bracket, params = node.partition("[")
    if bracket:
        params, close, _group = params.rpartition("]")
        return f"{head}[{params}{close}"
    return head.split("@", 1)[0]


def function_of(test: str) -> str:
    """``tests/f.py::test_x[param]`` -> ``tests/f.py::test_x``."""
    return test.split("[", 1)[0]


def slow_tests(lines: list[str], threshold: float) -> dict[str, float]:
    """The longest phase of each test whose longest phase is at least ``threshold``."""
    longest: dict[str, float] = defaultdict(float)
    for line in lines:
        match = DURATION_LINE.match(line)
        if match:
            name = node_id_of(match["node"])
            longest[name] = max(longest[name], float(match["seconds"]))
    return {name: s for name, s in longest.items() if s >= threshold}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument("durations", type=Path, help="output of pytest --durations=0")
    parser.add_argument("--threshold", type=float, default=THRESHOLD_SECONDS)
    parser.add_argument("-o", "--output", type=Path, default=LIST_PATH)
    args = parser.parse_args(argv)
    found = slow_tests(args.durations.read_text().splitlines(), args.threshold)
    if not found:
        print(
            f"{args.durations}: no duration lines at or above {args.threshold} s", file=sys.stderr
        )
        return 1
    rows = sorted(found.items(), key=lambda item: (-item[1], item[0]))
    text = HEADER.format(threshold=args.threshold)
    text += "".join(f"{seconds:6.1f} {name}\n" for name, seconds in rows)
    tmp = args.output.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(args.output)
    print(f"{args.output}: {len(rows)} slow tests")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
