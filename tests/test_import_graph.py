"""The package-level import graph follows the layers: no upward arrow, no cycle (issue 14)."""

from __future__ import annotations

import re

import stratopt
from stratopt import _import_graph as graph


def test_no_upward_arrow_and_no_cycle() -> None:
    g = graph.import_graph()
    assert graph.upward_arrows(g) == []
    assert graph.cycles(g) == []
    assert graph.main([]) == 0


def test_the_checker_finds_an_upward_arrow_and_a_cycle() -> None:
    g = {"manipulation": {"config", "systems"}, "config": {"manipulation"}, "systems": set()}
    assert graph.upward_arrows(g) == [
        "manipulation -> config: upward (layer 7 imports layer 8)",
    ]
    assert graph.cycles(g) == [["config", "manipulation"]]
    assert graph.upward_arrows({"newpackage": set()}) == [
        "newpackage: in no layer (add it to LAYERS)"
    ]


def test_lazy_imports_count() -> None:
    """An import inside a function is an arrow too (manipulation reads no file, lazily either)."""
    g = graph.import_graph()
    assert "config" not in g["manipulation"]
    assert "relocation" in g["cli"]  # cli imports stratopt.relocation inside a command


def test_the_package_docstring_lists_the_layers_in_order() -> None:
    listed = re.findall(r"^``stratopt\.(\w+)``", stratopt.__doc__, flags=re.M)
    rank = {name: level for level, names in enumerate(graph.LAYERS) for name in names}
    assert listed and all(name in rank for name in listed)
    assert [rank[name] for name in listed] == sorted(rank[name] for name in listed)
    assert {names[0] for names in graph.LAYERS} <= set(listed) | {"__main__"}


def test_the_root_face_is_the_api_only() -> None:
    """The root's lazy re-export of the Python API (stratopt.Planner) is its one exempt import."""
    assert graph.ROOT_FACE == ("api",)
    g = graph.import_graph()
    assert g["__init__"] == set()
    assert "pipeline" in g["api"] and "api" not in g["pipeline"]
