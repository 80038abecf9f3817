"""The package-level import graph of stratopt, checked against the layers (DESIGN.md).

``python -m stratopt._import_graph`` prints one line per package (``stratopt.X``: a top-level
module or subpackage) with the packages it imports, every import statement counted (those
inside functions too: a lazy import is still an arrow), and exits with status 1 when

1. a package imports one of a HIGHER layer than its own (an upward arrow), or
2. the graph between packages has a cycle (packages of the same layer may import each other
   only in one direction).

The layers, bottom to top, are :data:`LAYERS` (the list of ``stratopt/__init__.py`` and
``shared/DESIGN.md``); the root ``stratopt/__init__.py``, ``errors``, ``io`` and ``cache`` sit beside them and may import nothing
above ``systems`` (:data:`BESIDE`). The script reads the sources with :mod:`ast`; it imports
nothing of stratopt, so it runs on a broken package too. ``tests/test_import_graph.py`` runs it.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

PACKAGE = "stratopt"
ROOT = Path(__file__).resolve().parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("expr",),
    ("lie",),
    ("systems",),
    ("plan",),
    ("simulate",),
    ("planning",),
    ("refine", "timing", "motion"),
    ("manipulation",),
    ("config",),
    ("report",),
    ("pipeline", "relocation", "compare", "sweep"),
    ("api",),
    ("cli", "__main__"),
)
"""Packages of each layer, bottom to top: a package imports only from its own layer or below."""

BESIDE: tuple[str, ...] = (
    "__init__",
    "errors",
    "io",
    "inputs",
    "cache",
    "_dop853",
    "_dop853_compiled",
    "forked",
    "examples",
    "stopping",
    "startup_signals",
    "budget",
)
"""Packages beside the layers: the package root (its version and this list), exception types,
atomic writes, bounded reading of input files, the disk cache, SciPy's DOP853 loaded without
the rest of ``scipy.integrate`` and the same method with compiled steps (the verification
integrator), output work in a forked worker process, the bundled examples
found by name, the cooperative stops (deadline and SIGTERM at check points), the signals while
the program starts, and the resource
budget (the limits of every input that scales the work)."""
BESIDE_CEILING = "systems"
"""The highest layer a package of :data:`BESIDE` may import from."""
EXCLUDED = ("_import_graph",)
"""This script (it imports nothing of stratopt)."""
ROOT_FACE = ("api",)
"""The packages whose names the root re-exports on first use (``stratopt.Planner``: a PEP 562
module ``__getattr__`` in ``stratopt/__init__.py``). Not an arrow of the root: nothing is imported
when ``stratopt`` is, only when one of the names is read; every other import of the root counts."""


def _rank() -> dict[str, int]:
    rank = {name: level for level, names in enumerate(LAYERS) for name in names}
    ceiling = rank[BESIDE_CEILING]
    rank.update(dict.fromkeys(BESIDE, ceiling))
    return rank


def package_of(module: str) -> str | None:
    """``stratopt.a.b`` -> ``a``; None for a module outside the package."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1] if len(parts) > 2 else [*parts[:-1], "__init__"]
    return ".".join(parts)


def _imports(path: Path, module: str) -> Iterable[str]:
    """Absolute names of the modules that ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                keep = len(base) - node.level + (1 if is_package else 0)
                prefix = ".".join(base[:keep])
                name = f"{prefix}.{node.module}" if node.module else prefix
            else:
                name = node.module or ""
            yield name
            if name == PACKAGE:  # ``from stratopt import cache`` (not ``__version__``)
                yield from (
                    f"{PACKAGE}.{alias.name}"
                    for alias in node.names
                    if (ROOT / f"{alias.name}.py").is_file() or (ROOT / alias.name).is_dir()
                )


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Package -> the packages it imports (itself excluded)."""
    graph: dict[str, set[str]] = {}
    for path in sorted(root.rglob("*.py")):
        module = _module_name(path)
        source = package_of(module)
        if source is None or source in EXCLUDED:
            continue
        targets = graph.setdefault(source, set())
        for name in _imports(path, module):
            target = package_of(name)
            if target is not None and target != source and target not in EXCLUDED:
                if source == "__init__" and target in ROOT_FACE:
                    continue
                targets.add(target)
    return graph


def upward_arrows(graph: Mapping[str, set[str]]) -> list[str]:
    """Every ``a -> b`` with b in a higher layer than a, and every package of no layer."""
    rank = _rank()
    problems = [f"{name}: in no layer (add it to LAYERS)" for name in graph if name not in rank]
    for source, targets in sorted(graph.items()):
        for target in sorted(targets):
            if source in rank and target in rank and rank[target] > rank[source]:
                problems.append(
                    f"{source} -> {target}: upward (layer {rank[source]} imports "
                    f"layer {rank[target]})"
                )
            elif target not in rank:
                problems.append(f"{source} -> {target}: {target} is in no layer")
    return problems


def cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """The cycles of the graph, one per strongly connected component of two or more packages."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def main(argv: list[str] | None = None) -> int:
    """Print the graph and the problems; 0 when there are none, 1 otherwise."""
    graph = import_graph()
    rank = _rank()
    for source in sorted(graph, key=lambda s: (rank.get(s, -1), s)):
        print(f"{PACKAGE}.{source} -> {', '.join(sorted(graph[source])) or '(nothing)'}")
    problems = upward_arrows(graph) + [f"cycle: {' <-> '.join(c)}" for c in cycles(graph)]
    for problem in problems:
        print(f"error: {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
