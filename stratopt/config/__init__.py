"""YAML problem files and run configs, with file, line and field in every error.

``load_problem`` reads ``problems/*.yaml`` into a :class:`ProblemSpec` (SymPy expressions over
real symbols); ``load_run`` reads ``configs/*.yaml`` into a :class:`RunSpec` (its problem loaded,
parameter overrides applied, start and waypoints as full states in state order).
"""

from stratopt.config.errors import ConfigError, ErrorDetail
from stratopt.config.problem import (
    SMOOTH_STRATUM,
    ContactSpec,
    ProblemSpec,
    StratumSpec,
    build_problem,
    load_problem,
)
from stratopt.config.run import RunSpec, WaypointSpec, build_run, load_run
from stratopt.config.schema import (
    GaitOptions,
    OutputOptions,
    PlannerOptions,
    RefineOptions,
    SegmenterOptions,
    TimingOptions,
)
from stratopt.config.yaml_positions import PositionedDocument, load_yaml

__all__ = [
    "SMOOTH_STRATUM",
    "ConfigError",
    "ContactSpec",
    "ErrorDetail",
    "GaitOptions",
    "OutputOptions",
    "PlannerOptions",
    "PositionedDocument",
    "ProblemSpec",
    "RefineOptions",
    "RunSpec",
    "SegmenterOptions",
    "StratumSpec",
    "TimingOptions",
    "WaypointSpec",
    "build_problem",
    "build_run",
    "load_problem",
    "load_run",
    "load_yaml",
]
