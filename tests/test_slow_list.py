"""The list of slow tests (tests/slow_tests.txt, see tools/slow_tests.py) names real tests."""

from __future__ import annotations

import ast
import sys

from .conftest import ROOT, slow_tests

sys.path.insert(0, str(ROOT / "tools"))

from slow_tests import function_of, node_id_of


def test_every_listed_test_function_exists():
    listed = slow_tests()
    assert len(listed) >= 50
    functions: dict[str, set[str]] = {}
    for test in listed:
        path, _, name = function_of(test).partition("::")
        if path not in functions:
            tree = ast.parse((ROOT / path).read_text())
            functions[path] = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert name in functions[path], test


def test_node_ids_lose_only_the_xdist_group():
    assert node_id_of("tests/f.py::test_x[a-1]@regrasp") == "tests/f.py::test_x[a-1]"
    assert node_id_of("tests/f.py::test_x@regrasp") == "tests/f.py::test_x"
    assert node_id_of("tests/f.py::test_x[0.02--0.015]") == "tests/f.py::test_x[0.02--0.015]"
    assert function_of("tests/f.py::test_x[a]") == "tests/f.py::test_x"
