"""No import loop between the modules of stratopt/manipulation/ and its subpackages (the kit;
issue 28, item 5): every import statement counted, those inside functions too, except the
``if TYPE_CHECKING:`` blocks (which do not run)."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "stratopt" / "manipulation"
PREFIX = "stratopt.manipulation."


def _imports(tree: ast.AST) -> set[str]:
    out: set[str] = set()
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(PREFIX):
            out.add(node.module[len(PREFIX) :])
        out |= _imports(node)
    return out


def _name(path: Path) -> str:
    """``kit.motion`` for kit/motion.py, ``kit`` for kit/__init__.py (dotted, below the package)."""
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    return {
        _name(p): _imports(ast.parse(p.read_text())) - {_name(p)} for p in PACKAGE.rglob("*.py")
    }


def test_the_kit_is_in_the_graph():
    graph = _graph()
    assert {"kit.motion", "kit.sensing", "kit.strategies"} <= set(graph)
    assert "kit.sensing" in graph["surface_steps"] and "kit.sensing" in graph["regrasp_steps"]


def test_no_import_loop_inside_manipulation():
    graph = _graph()
    state: dict[str, int] = {}
    loops: list[list[str]] = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                loops.append(path[path.index(n) :] + [n])
            elif n in graph and state.get(n) is None:
                visit(n, path + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not loops, loops
