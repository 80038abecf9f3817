"""Merging consecutive collinear segments before retiming (they need not stop between them).

:func:`stratopt.timing.retime` runs every segment rest to rest, because a change of input
direction at a segment end forces ``sigma' = 0`` there. Two consecutive segments ``a``, ``b`` on
the same stratum whose inputs point the same way, ``u_b = c u_a`` with ``c > 0``, follow one
geometric path: with ``u_hat = u_a / |u_a|`` both solve ``dx/dsigma = G(x) u_hat``, so they are
one line of arc ``L = |u_a| T_a + |u_b| T_b`` and can be run as one segment ``(u_a, T_a + c T_b)``
without stopping. This is what a refined plan needs: refinement splits each plan segment into N
shooting intervals whose inputs agree to rounding (the correction is tiny), and timing them one by
one would stop N times per segment.

Directions count as equal when ``|u_hat_a - u_hat_b| <= tolerance``; the merge then moves the
path by at most about ``tolerance * L`` (the caller reports the path gap of the timed trajectory
against the re-simulated plan).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stratopt.plan import Segment
from stratopt.timing.errors import TimingError

MERGE_DIRECTION_TOLERANCE = 1e-9
"""Largest ``|u_hat_a - u_hat_b|`` of two segments merged into one line."""


def merge_collinear(
    segments: Sequence[Segment], tolerance: float = MERGE_DIRECTION_TOLERANCE
) -> tuple[list[Segment], list[int]]:
    """Merge runs of consecutive same-stratum segments with equal input directions.

    Returns
    -------
    merged : list of Segment
        Each merged segment keeps the first segment's input, stratum and label; its duration is
        ``T_a + sum_b (|u_b| / |u_a|) T_b``. Segments with ``u = 0`` or ``T = 0`` are never merged.
    boundaries : list of int
        ``boundaries[j]`` is the index into the original plan's boundaries (0..len(segments)) of
        the merged plan's boundary j, so ``len(boundaries) == len(merged) + 1``.

    Raises
    ------
    TimingError
        A negative or non-finite tolerance.
    """
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise TimingError(f"merge tolerance {tolerance!r}: expected a finite number >= 0")
    merged: list[Segment] = []
    boundaries = [0]
    current: Segment | None = None
    direction: np.ndarray | None = None
    speed = 0.0
    for k, seg in enumerate(segments):
        u = np.asarray(seg.u, dtype=float)
        norm = float(np.linalg.norm(u))
        moving = norm > 0 and seg.duration > 0
        if (
            current is not None
            and direction is not None
            and moving
            and seg.stratum == current.stratum
            and float(np.linalg.norm(u / norm - direction)) <= tolerance
        ):
            current = Segment(
                current.stratum,
                current.duration + norm / speed * seg.duration,
                current.u,
                current.label,
            )
            boundaries[-1] = k + 1
            continue
        if current is not None:
            merged.append(current)
        current = seg
        direction = u / norm if moving else None
        speed = norm
        boundaries.append(k + 1)
    if current is not None:
        merged.append(current)
    return merged, boundaries
