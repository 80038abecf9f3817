"""Timing under actuator limits: retime a plan's segments (TOPPRA or the exact closed form).

Every segment of a driftless plan is a straight line in input-integral space, run rest to rest;
:func:`retime` finds its time law under :class:`Limits` (``time_optimal``, ``duration``,
``prescribed``), :meth:`RetimingResult.sample` gives time-stamped inputs and integrated states, and
:func:`compare_uniform_scaling` compares against scaling the plan's own timing. The back end is
swappable (:class:`RetimingBackend`): :class:`ClosedFormBackend`, the exact solution of every
segment's constant-bound problem, is the default; :class:`ToppraBackend` solves the same problem
with TOPPRA (the closed form its documented fallback).
"""

from stratopt.timing.backends import (
    BackendResult,
    ClosedFormBackend,
    RetimingBackend,
    ToppraBackend,
    retiming_backend,
)
from stratopt.timing.compare import (
    BackendAgreement,
    ScalingComparison,
    backend_agreement,
    compare_uniform_scaling,
)
from stratopt.timing.errors import (
    InfeasibleDurationError,
    LimitsError,
    TimingError,
    UnboundedSegmentError,
)
from stratopt.timing.geometry import LineProblem, LineProblems, PathBound, line_problems
from stratopt.timing.limits import Limits
from stratopt.timing.merge import MERGE_DIRECTION_TOLERANCE, merge_collinear
from stratopt.timing.profiles import PathProfile, ProfileTable, minimum_time, time_optimal_profile
from stratopt.timing.retime import MODES, RetimingResult, SegmentTiming, TimingRows, retime
from stratopt.timing.trajectory import TimedTrajectory

__all__ = [
    "MERGE_DIRECTION_TOLERANCE",
    "MODES",
    "BackendAgreement",
    "BackendResult",
    "ClosedFormBackend",
    "InfeasibleDurationError",
    "LimitsError",
    "LineProblem",
    "LineProblems",
    "Limits",
    "PathBound",
    "PathProfile",
    "ProfileTable",
    "RetimingBackend",
    "RetimingResult",
    "ScalingComparison",
    "SegmentTiming",
    "TimedTrajectory",
    "TimingRows",
    "TimingError",
    "ToppraBackend",
    "UnboundedSegmentError",
    "backend_agreement",
    "compare_uniform_scaling",
    "line_problems",
    "merge_collinear",
    "retiming_backend",
    "minimum_time",
    "retime",
    "time_optimal_profile",
]
