"""Figure helpers: the gait bars cover what the segments cover, the impulse marks are vlines'."""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.report.plots import contact_spans
from stratopt.timing.plots import impulse_marks


def _covered(spans, grid):
    inside = np.zeros(grid.size, dtype=bool)
    for start, length in spans:
        inside |= (grid > start) & (grid < start + length)
    return inside


@pytest.mark.parametrize("seed", range(8))
def test_contact_spans_cover_exactly_the_held_segments(seed: int) -> None:
    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 60))
    durations = np.where(rng.random(count) < 0.2, 0.0, rng.random(count))
    times = np.concatenate([[0.0], np.cumsum(durations)])
    held = list(rng.random(count) < 0.6)
    spans = contact_spans(times, held)
    per_segment = [
        (a, b - a) for a, b, h in zip(times[:-1], times[1:], held, strict=True) if h and b > a
    ]
    grid = np.linspace(-0.1, times[-1] + 0.1, 4001)
    assert np.array_equal(_covered(spans, grid), _covered(per_segment, grid))
    assert sum(s for _, s in spans) == pytest.approx(sum(s for _, s in per_segment))
    # maximal runs: no two spans touch
    ends = [a + s for a, s in spans]
    assert all(b > e for e, (b, _) in zip(ends[:-1], spans[1:], strict=True))


def test_impulse_marks_are_one_broken_vertical_line_per_time() -> None:
    x, y = impulse_marks(np.array([0.5, 2.0]))
    assert np.array_equal(x[[0, 1, 3, 4]], [0.5, 0.5, 2.0, 2.0])
    assert np.isnan(x[[2, 5]]).all() and np.isnan(y[[2, 5]]).all()
    assert np.array_equal(y[[0, 1, 3, 4]], [0.0, 1.0, 0.0, 1.0])
