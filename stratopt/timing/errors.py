"""Errors of the timing layer; each names the segment or the limit it is about."""

from __future__ import annotations

from stratopt.errors import StratoptError


class TimingError(StratoptError):
    """Base class of the timing layer's errors."""


class LimitsError(TimingError, ValueError):
    """A limit is malformed (not positive and finite), names an unknown input or state, or cannot
    be enforced on a segment (an acceleration bound on a state whose rate is not a constant input
    combination there)."""


class UnboundedSegmentError(TimingError):
    """A moving segment whose inputs no declared limit bounds: its fastest timing would take no time."""


class InfeasibleDurationError(TimingError):
    """A desired duration below the minimum the limits allow.

    Attributes
    ----------
    requested, minimum : float
        The desired duration and the minimum feasible duration, in seconds.
    """

    def __init__(self, message: str, requested: float, minimum: float):
        super().__init__(message)
        self.requested = requested
        self.minimum = minimum
