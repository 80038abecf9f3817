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
``stratopt.manipulation``  multi-surface strata and the finger-relocation algorithm; reads no file
``stratopt.config``        YAML schemas and loaders with file/line in every error
``stratopt.report``        plots, animations, tables, report.md/html
``stratopt.pipeline``      solving a run (with ``stratopt.relocation``, ``compare``, ``sweep``)
``stratopt.cli``           the ``stratopt`` command

Beside the layers: ``stratopt.errors``, ``stratopt.io`` and ``stratopt.cache`` (they import nothing
above ``systems``).
"""

__version__ = "0.1.0"
