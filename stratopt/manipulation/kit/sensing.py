"""Sensing jobs of the relocation kit: lines fitted to sensed contacts, their crossing, bisection.

A face (model B) or a surface (model A) is the line ``n . q = d`` fitted to its sensed contacts
``q_i`` by total least squares (:func:`~stratopt.manipulation.estimate.fit_line`); with
``s_i = t . q_i`` the contacts' coordinates along it (``t = J n``), the fit is used only when the
baseline ``max s_i - min s_i`` is at least :data:`MIN_LINE_BASELINE` (two touches of one point leave
the normal undetermined), and the standard deviation of the normal's angle is

    sigma_n = sigma_p / sqrt(sum_i (s_i - s_bar)^2),    sigma_p = max(noise, CONTACT_SIGMA).

Two fitted lines cross where ``[n_a; n_b] q = (d_a, d_b)``. A :class:`Bracket` narrows an interval
on a predicate (bisection; it keeps its last state when a probe raises).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from stratopt.manipulation.estimate import CONTACT_SIGMA, MIN_LINE_POINTS, fit_line

MIN_LINE_BASELINE = 0.004
"""A line is fitted only from contacts at least this far apart along it (model units); closer
contacts (two touches of one point) leave the normal undetermined: the planner senses again."""


def turn(n: np.ndarray) -> np.ndarray:
    """``J n``: the plane vector ``n`` turned by +90 degrees (a line's tangent from its normal)."""
    return np.array([-n[1], n[0]])


@dataclass(frozen=True)
class LineFit:
    """A line ``normal . q = offset`` fitted to ``points`` contacts (module docstring)."""

    normal: np.ndarray
    offset: float
    residual: float
    """RMS distance of the contacts to the line."""
    points: int
    baseline: float
    """Spread of the contacts along the line."""
    normal_sigma: float
    """Standard deviation of the normal's angle (rad)."""


def fit_contacts(
    points: Sequence[Sequence[float]],
    orientation: Sequence[float],
    noise: float = 0.0,
    min_baseline: float = MIN_LINE_BASELINE,
) -> LineFit | None:
    """The line through the contacts ``points`` (k x 2), its normal oriented like
    ``orientation``; None below :data:`~stratopt.manipulation.estimate.MIN_LINE_POINTS` contacts
    or below ``min_baseline`` along the line (module docstring). ``noise`` is the sensor's."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) < MIN_LINE_POINTS:
        return None
    n, offset, residual = fit_line(pts, orientation)
    s = pts @ turn(n)
    baseline = float(s.max() - s.min())
    if baseline < min_baseline or baseline <= 0.0:
        return None
    sigma_p = max(noise, CONTACT_SIGMA)
    sigma = sigma_p / float(np.sqrt(np.sum((s - s.mean()) ** 2)))
    return LineFit(n, offset, residual, len(pts), baseline, sigma)


def line_crossing(n_a: Sequence[float], d_a: float, n_b: Sequence[float], d_b: float) -> np.ndarray:
    """The point ``q`` on both lines ``n_a . q = d_a`` and ``n_b . q = d_b`` (not parallel)."""
    return np.linalg.solve(np.array([n_a, n_b], dtype=float), np.array([d_a, d_b], dtype=float))


class Bracket:
    """An interval ``[lo, hi]`` (either order) narrowed by bisection: a midpoint where the
    predicate holds replaces ``lo``, one where it fails replaces ``hi``. A predicate that raises
    leaves the bracket as it was before that probe."""

    def __init__(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi

    @property
    def width(self) -> float:
        return abs(self.hi - self.lo)

    @property
    def mid(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def narrow(
        self,
        holds: Callable[[float], bool],
        iterations: int | None = None,
        width: float | None = None,
    ) -> Bracket:
        """Bisect ``iterations`` times, or (with ``width``) until the bracket is at most that
        wide; returns the bracket."""
        if iterations is None and width is None:
            raise ValueError("a bracket narrows for a number of iterations or to a width")
        k = 0
        while (iterations is None or k < iterations) and (width is None or self.width > width):
            mid = self.mid
            if holds(mid):
                self.lo = mid
            else:
                self.hi = mid
            k += 1
        return self


__all__ = ["MIN_LINE_BASELINE", "Bracket", "LineFit", "fit_contacts", "line_crossing", "turn"]
