"""stratopt: stratified motion planning with Lie brackets, P. Hall coordinates and CasADi.

The layers, bottom to top (a module never imports from a layer above it; ``python -m
stratopt._import_graph`` prints the import graph and fails on an upward arrow or a cycle):

``stratopt.expr``          safe parsing of expressions from YAML
``stratopt.lie``           free Lie algebra: Hall basis, tensor algebra, formal ODE, words
``stratopt.systems``       driftless systems, strata, brackets of real fields, rank tests
``stratopt.plan``          the plan contract: segments, waypoints, plans (plan.json)
``stratopt.simulate``      hybrid re-simulation of plans
``stratopt.planning``      Lafferriere-Sussmann planners (backward and forward), gaits, segmenter
``stratopt.refine``        CasADi refinement (with ``stratopt.timing``, TOPPRA retiming)
``stratopt.motion``        the minimum-time motion with continuous inputs (CasADi/IPOPT)
``stratopt.manipulation``  multi-surface strata and the finger-relocation algorithm; reads no file
``stratopt.config``        YAML schemas and loaders with file/line in every error
``stratopt.report``        plots, animations, tables, report.md/html
``stratopt.pipeline``      solving a run (with ``stratopt.relocation``, ``compare``, ``sweep``)
``stratopt.api``           the Python API (the names below), over ``stratopt.pipeline``
``stratopt.cli``           the ``stratopt`` command

Beside the layers: ``stratopt.errors``, ``stratopt.io``, ``stratopt.inputs``, ``stratopt.cache``,
the loader of SciPy's DOP853 without the rest of ``scipy.integrate`` (``stratopt._dop853``), the
forked figure worker (``stratopt.forked``), the bundled examples found by name
(``stratopt.examples``), the cooperative stops (``stratopt.stopping``) and the resource budget
(``stratopt.budget``); they import nothing above ``systems``.

The Python API (:mod:`stratopt.api`, docs/python_api.md)::

    import stratopt
    planner = stratopt.Planner(stratopt.load_run("configs/unicycle.yaml"))
    plan = planner.plan([0.0, 1.0, 0.0])     # goal after goal, nothing rebuilt
    print(plan.status, plan.errors, plan.simulate().gap)
    plan.save("/tmp/unicycle")

The names are imported on first use, so ``import stratopt`` (and the command line) stays light;
type checkers see them through the ``TYPE_CHECKING`` imports below (the package ships
``py.typed``).
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time the names load on first use
    from stratopt.api import (
        Planner,
        PlanResult,
        Problem,
        SampledTrajectory,
        SimulationCheck,
        load_problem,
        load_run,
        problem_from_dict,
        problem_from_sympy,
    )

__version__ = "0.1.0"

__all__ = [
    "PlanResult",
    "Planner",
    "Problem",
    "SampledTrajectory",
    "SimulationCheck",
    "__version__",
    "load_problem",
    "load_run",
    "problem_from_dict",
    "problem_from_sympy",
]
_API = frozenset(__all__) - {"__version__"}


def __getattr__(name: str) -> Any:
    """The API names, imported from :mod:`stratopt.api` on first use."""
    if name in _API:
        from stratopt import api

        return getattr(api, name)
    raise AttributeError(f"module 'stratopt' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
