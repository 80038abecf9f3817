"""The generated relocation geometry suite (issue 15, item 7).

Run from the repository root as ``python -m benchmarks.relocation_suite`` (see ``__main__.py``).
Generators: ``side.py`` (side-view terrains, model A) and ``top.py`` (top-view objects, model B),
each with ``generate_cases(seed, count) -> list[Case]`` (:class:`~.cases.Case`); import the case
as ``from benchmarks.relocation_suite.cases import Case``.
"""
