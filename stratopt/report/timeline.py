"""A plan as a function of time: the state and the inputs at any time, and pieces of segments.

:class:`Timeline` evaluates a plan's motion :math:`x(t)`, :math:`u(t)` for
:math:`t \\in [0, T]`, :math:`T = \\sum_i \\tau_i`, from an independent re-simulation
(:class:`stratopt.simulate.HybridSimulation`, SciPy DOP853 at rtol = atol = 1e-12, its dense
output kept per segment). Segment :math:`i` spans :math:`[t_i, t_{i+1}]` with
:math:`t_i = \\sum_{j<i} \\tau_j`; at a time :math:`t` it is the segment with
:math:`t_i \\le t < t_{i+1}` (inputs are right-continuous at a switch; the end time belongs to the
last segment; a zero-length segment is never the one in force before the end), and

.. math:: x(t) = \\Phi_i(t - t_i;\\, x(t_i)), \\qquad
          u(t) = u_i + (u^{\\mathrm{end}}_i - u_i)\\, \\frac{t - t_i}{\\tau_i}

(the second term only for a ramp, :attr:`stratopt.plan.Segment.u_end`). :class:`PlanPiece` is a
run of consecutive segments (``plan[i]``, ``plan[a:b]`` in the API) on the plan's own clock.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from stratopt.errors import StratoptError
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation

__all__ = ["PlanPiece", "PlanState", "Timeline"]

TIME_SLACK = 1e-12
"""Relative slack of the time range: a time up to ``TIME_SLACK * max(1, T)`` outside ``[0, T]``
(a rounded end time) is taken at the nearest end; further out is an error."""


@dataclass(frozen=True)
class PlanState:
    """The motion at the requested times (:meth:`Timeline.at`).

    For a scalar time the fields are a scalar, ``(n,)``, ``(m,)``, an int and a str; for an array
    of ``K`` times they are ``(K,)``, ``(K, n)``, ``(K, m)``, ``(K,)`` and a list of ``K`` str.

    Attributes
    ----------
    t : float or ndarray
        The times, seconds from the plan's start.
    x : ndarray
        States :math:`x(t)` (the order of the plan's ``state_names``).
    u : ndarray
        Inputs :math:`u(t)` (ramps included).
    segment : int or ndarray of int
        Index of the segment in force.
    stratum : str or list of str
        Its stratum.
    """

    t: float | np.ndarray
    x: np.ndarray
    u: np.ndarray
    segment: int | np.ndarray
    stratum: str | list[str]


class Timeline:
    """The motion of ``segments`` from a re-simulation that kept its dense output.

    Parameters
    ----------
    segments : sequence of Segment
    simulation : HybridSimulation
        The re-simulation of exactly these segments, with ``flows`` (not ``ends_only``).

    Raises
    ------
    StratoptError
        A simulation of other segments, or one without dense output.
    """

    def __init__(self, segments: Sequence[Segment], simulation: HybridSimulation) -> None:
        self.segments: tuple[Segment, ...] = tuple(segments)
        if len(simulation.flows) != len(self.segments):
            raise StratoptError(
                f"timeline: the simulation has {len(simulation.flows)} segment flows for "
                f"{len(self.segments)} segments"
            )
        self.simulation = simulation
        self.times = np.asarray(simulation.times, dtype=float)
        self.boundary_states = np.asarray(simulation.boundary_states, dtype=float)

    @property
    def duration(self) -> float:
        """:math:`T`, the end time."""
        return float(self.times[-1])

    def __len__(self) -> int:
        return len(self.segments)

    def segment_index(self, t: np.ndarray) -> np.ndarray:
        """The segment in force at each of the times ``t`` (within ``[0, T]``)."""
        n = len(self.segments)
        index = np.searchsorted(self.times, t, side="right") - 1
        return np.clip(index, 0, n - 1)

    def at(self, t: float | Sequence[float] | np.ndarray) -> PlanState:
        """The state, inputs and segment at time(s) ``t`` (module docstring).

        Raises
        ------
        StratoptError
            A time that is not a finite number, or outside ``[0, T]``; a plan without segments.
        """
        if not self.segments:
            raise StratoptError("at: the plan has no segments")
        try:
            times = np.asarray(t, dtype=float)
        except (TypeError, ValueError):
            raise StratoptError(f"at: expected a time or an array of times, got {t!r}") from None
        scalar = times.ndim == 0
        flat = times.reshape(-1)
        if not np.all(np.isfinite(flat)):
            raise StratoptError("at: every time must be a finite number")
        end = self.duration
        slack = TIME_SLACK * max(1.0, end)
        bad = flat[(flat < -slack) | (flat > end + slack)]
        if bad.size:
            raise StratoptError(
                f"at: time {float(bad[0]):.6g} is outside the plan's [0, {end:.6g}] s"
            )
        flat = np.clip(flat, 0.0, end)
        index = self.segment_index(flat)
        x = np.empty((flat.size, self.boundary_states.shape[1]))
        u = np.empty((flat.size, len(self.segments[0].u)))
        for i in np.unique(index).tolist():
            rows = np.flatnonzero(index == i)
            tau = flat[rows] - self.times[i]
            x[rows] = self.simulation.flows[i](tau)
            u[rows] = self.segments[i].inputs_at(np.minimum(tau, self.segments[i].duration))
        strata = [self.segments[i].stratum for i in index.tolist()]
        if scalar:
            return PlanState(float(flat[0]), x[0], u[0], int(index[0]), strata[0])
        shape = times.shape
        return PlanState(
            flat.reshape(shape),
            x.reshape(*shape, -1),
            u.reshape(*shape, -1),
            index.reshape(shape),
            strata,
        )

    def piece(self, key: int | slice) -> PlanPiece:
        """Segment ``key`` or the segments of a slice (step 1), as a :class:`PlanPiece`."""
        n = len(self.segments)
        if isinstance(key, slice):
            start, stop, step = key.indices(n)
            if step != 1:
                raise StratoptError("plan[a:b]: a slice of consecutive segments (step 1)")
            stop = max(start, stop)
        elif isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            i = int(key)
            if not -n <= i < n:
                raise IndexError(f"segment {i} out of range: the plan has {n} segments")
            start = i % n
            stop = start + 1
        else:
            raise TypeError(f"plan[...]: expected an int or a slice, got {type(key).__name__}")
        return PlanPiece(self, start, stop)


@dataclass(frozen=True)
class PlanPiece:
    """Consecutive segments ``start .. stop - 1`` of a plan, on the plan's clock.

    Attributes
    ----------
    timeline : Timeline
    start, stop : int
        The segment indices (``stop`` excluded).
    """

    timeline: Timeline
    start: int
    stop: int

    def __len__(self) -> int:
        return self.stop - self.start

    def __iter__(self) -> Iterator[Segment]:
        return iter(self.segments)

    def __repr__(self) -> str:
        return (
            f"PlanPiece(segments {self.start}..{self.stop - 1}, t = [{self.t0:.6g}, "
            f"{self.t1:.6g}] s, strata {sorted({s.stratum for s in self.segments})})"
        )

    @property
    def segments(self) -> list[Segment]:
        """The segments of the piece."""
        return list(self.timeline.segments[self.start : self.stop])

    @property
    def segment(self) -> Segment:
        """The segment of a one-segment piece (``plan[i]``)."""
        if len(self) != 1:
            raise StratoptError(f"segment: this piece has {len(self)} segments, not 1")
        return self.timeline.segments[self.start]

    @property
    def t0(self) -> float:
        """Start time, seconds from the plan's start."""
        return float(self.timeline.times[self.start])

    @property
    def t1(self) -> float:
        """End time."""
        return float(self.timeline.times[self.stop])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    @property
    def times(self) -> np.ndarray:
        """Boundary times of its segments, ``(len + 1,)``."""
        return self.timeline.times[self.start : self.stop + 1].copy()

    @property
    def boundary_states(self) -> np.ndarray:
        """States at its boundaries, ``(len + 1, n)``."""
        return self.timeline.boundary_states[self.start : self.stop + 1].copy()

    @property
    def x0(self) -> np.ndarray:
        """The state where it starts."""
        return self.timeline.boundary_states[self.start].copy()

    def at(self, t: float | Sequence[float] | np.ndarray) -> PlanState:
        """:meth:`Timeline.at` for times in ``[t0, t1]`` (the plan's clock), in these segments
        (at ``t0`` this piece's first segment, at ``t1`` its last)."""
        times = np.asarray(t, dtype=float)
        if times.size and not np.all(np.isfinite(times)):
            raise StratoptError("at: every time must be a finite number")
        slack = TIME_SLACK * max(1.0, self.timeline.duration)
        if times.size and (times.min() < self.t0 - slack or times.max() > self.t1 + slack):
            raise StratoptError(
                f"at: times must lie in this piece's [{self.t0:.6g}, {self.t1:.6g}] s"
            )
        if len(self) == 0:
            raise StratoptError("at: an empty piece")
        state = self.timeline.at(np.clip(times, self.t0, self.t1))
        index = np.asarray(state.segment)
        inside = (index >= self.start) & (index < self.stop)
        if np.all(inside):
            return state
        # at t1 the plan's next segment is in force; this piece ends with its own last one
        return _at_ends(self, times, state)


def _at_ends(piece: PlanPiece, times: np.ndarray, state: PlanState) -> PlanState:
    """``state`` with the times at the piece's end evaluated on its last segment."""
    tl = piece.timeline
    last = piece.stop - 1
    flat_t = np.clip(np.asarray(times, dtype=float).reshape(-1), piece.t0, piece.t1)
    x = np.array(state.x, dtype=float).reshape(flat_t.size, -1)
    u = np.array(state.u, dtype=float).reshape(flat_t.size, -1)
    index = np.array(state.segment).reshape(-1)
    rows = np.flatnonzero(index >= piece.stop)
    tau = flat_t[rows] - tl.times[last]
    x[rows] = tl.simulation.flows[last](tau)
    u[rows] = tl.segments[last].inputs_at(tau)
    index[rows] = last
    strata = [tl.segments[i].stratum for i in index.tolist()]
    if np.asarray(times).ndim == 0:
        return PlanState(float(flat_t[0]), x[0], u[0], int(index[0]), strata[0])
    shape = np.asarray(times).shape
    return PlanState(
        flat_t.reshape(shape),
        x.reshape(*shape, -1),
        u.reshape(*shape, -1),
        index.reshape(shape),
        strata,
    )
