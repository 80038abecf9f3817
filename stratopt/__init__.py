"""stratopt: stratified motion planning with Lie brackets, P. Hall coordinates and CasADi.

The layers, bottom to top (a module never imports from a layer above it):

``stratopt.expr``        safe parsing of expressions from YAML
``stratopt.lie``         free Lie algebra: Hall basis, tensor algebra, formal ODE, words
``stratopt.systems``     driftless systems, strata, brackets of real fields, rank tests
``stratopt.planning``    Lafferriere-Sussmann planner, gaits, multi-point segmenter
``stratopt.simulate``    hybrid simulation of plans
``stratopt.config``      YAML schemas and loading with file/line in every error
``stratopt.report``      plots and tables
``stratopt.cli``         the ``stratopt`` command
"""

__version__ = "0.1.0"
