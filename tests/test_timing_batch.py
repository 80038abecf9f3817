"""The retiming of a whole plan at once (arrays) against the one-segment forms it replaces.

:func:`stratopt.timing.line_problems` builds every segment's coefficients as arrays
(:class:`~stratopt.timing.geometry.LineProblems`), :class:`ClosedFormBackend` solves all segments
in one pass (:meth:`ProfileTable.closed_form`) and the utilisation is read off the arrays
(:meth:`ProfileTable.peaks`). On seeded random plans (rest segments, zero durations, several
strata, velocity, acceleration and state limits, constant and state-dependent state rates) each
is compared with the one-segment computation: :class:`PathBound` per limit, :func:`minimum_time`,
:func:`time_optimal_profile`, :meth:`PathProfile.peak_speed_and_jumps`, and a back end that solves
segment by segment (the default :meth:`RetimingBackend.time_optimal_all`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stratopt.config import load_problem
from stratopt.pipeline import build_system
from stratopt.plan import Segment
from stratopt.timing import (
    ClosedFormBackend,
    Limits,
    PathProfile,
    RetimingBackend,
    line_problems,
    minimum_time,
    retime,
    time_optimal_profile,
)
from stratopt.timing.backends import BackendResult
from stratopt.timing.geometry import PathBound
from stratopt.timing.profiles import SHAPES, ProfileTable, profile_shape, profile_shapes

SEEDS = range(6)
SEGMENTS = 40
REST_SHARE = 0.15
"""Share of drawn segments with u = 0 or duration 0."""


class OneByOne(RetimingBackend):
    """The closed form solved segment by segment (the default ``time_optimal_all``)."""

    name = "one_by_one"

    def time_optimal(self, problem):
        return BackendResult(
            time_optimal_profile(problem.length, problem.vmax, problem.amax), self.name
        )


ROOT = Path(__file__).resolve().parents[1]


def _system(name: str):
    system, _warnings = build_system(load_problem(ROOT / "problems" / f"{name}.yaml"))
    return system


def _plan(system, rng: np.random.Generator) -> list[Segment]:
    strata = list(system.strata)
    m = len(system.inputs)
    out = []
    for _ in range(SEGMENTS):
        stratum = strata[int(rng.integers(len(strata)))]
        u = rng.normal(0.0, 1.0, m)
        duration = float(rng.uniform(0.05, 0.4))
        draw = rng.uniform()
        if draw < REST_SHARE / 2:
            u = np.zeros(m)
        elif draw < REST_SHARE:
            duration = 0.0
        out.append(Segment(stratum, duration, tuple(float(v) for v in u)))
    return out


CASES = {
    "unicycle": (
        "unicycle",
        Limits(
            velocity={"v": 0.5, "w": 1.0},
            acceleration={"v": 1.0, "w": 2.0},
            state_velocity={"x": 0.4, "th": 0.9},
        ),
    ),
    "hexapod": (
        "hexapod",
        Limits(
            velocity={"u1": 1.0, "u2": 1.0, "u3": 0.5},
            acceleration={"u1": 4.0, "u3": 2.0, "u4": 2.0},
        ),
    ),
    "velocity_only": ("unicycle", Limits(velocity={"v": 0.5, "w": 1.0})),
    "acceleration_only": ("unicycle", Limits(acceleration={"v": 1.0, "w": 2.0})),
}


@pytest.fixture(scope="module")
def systems():
    return {name: _system(name) for name in ("unicycle", "hexapod")}


def _drawn(systems, case: str, seed: int, stream: int):
    """``(system, limits, segments, x0, line problems)`` of a seeded random plan of ``case``."""
    problem, limits = CASES[case]
    system = systems[problem]
    segments = _plan(system, np.random.default_rng([seed, stream]))
    x0 = np.zeros(system.n)
    return system, limits, segments, x0, line_problems(segments, system, limits, x0)


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed", SEEDS)
def test_line_problems_equal_the_per_segment_bounds(systems, case, seed):
    system, limits, segments, x0, batch = _drawn(systems, case, seed, 1)
    assert len(batch) == len(segments)
    inputs = system.input_names
    for i, seg in enumerate(segments):
        p = batch[i]
        u = np.asarray(seg.u, dtype=float)
        speed = float(np.linalg.norm(u))
        length = speed * seg.duration
        if not length > 0:
            assert p.length == 0.0 and not p.moving and p.bounds == ()
            continue
        assert p.length == pytest.approx(length, rel=1e-15)
        direction = u / speed
        np.testing.assert_allclose(p.direction, direction, rtol=1e-15, atol=1e-16)
        expected = [
            PathBound(kind, name, abs(float(direction[inputs.index(name)])), bound)
            for kind in ("velocity", "acceleration")
            for name, bound in getattr(limits, kind).items()
            if direction[inputs.index(name)] != 0.0
        ]
        got = [b for b in p.bounds if b.kind in ("velocity", "acceleration")]
        assert [(b.kind, b.name, b.bound) for b in got] == [
            (b.kind, b.name, b.bound) for b in expected
        ]
        for b, e in zip(got, expected, strict=True):
            assert b.coefficient == pytest.approx(e.coefficient, rel=1e-15)
        # the arrays' V and A are the tightest bounds of the segment's own list
        vel = [b.path_bound for b in p.bounds if b.is_velocity]
        acc = [b.path_bound for b in p.bounds if not b.is_velocity]
        assert batch.vmax[i] == (min(vel) if vel else math.inf)
        assert batch.amax[i] == (min(acc) if acc else math.inf)
        assert p.vmax == batch.vmax[i] and p.amax == batch.amax[i]


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("seed", SEEDS)
def test_closed_form_of_all_segments_equals_one_by_one(systems, case, seed):
    system, limits, segments, x0, batch = _drawn(systems, case, seed, 2)
    table, names = ClosedFormBackend().time_optimal_all(batch)
    for i in range(len(batch)):
        expected = time_optimal_profile(batch.lengths[i], batch.vmax[i], batch.amax[i])
        got = table[i]
        for field in ("times", "sigma0", "speed0", "accel"):
            np.testing.assert_array_equal(getattr(got, field), getattr(expected, field))
        assert table.durations[i] == expected.duration
        assert names[i] == ("closed_form" if batch.lengths[i] > 0 else "none (rest)")
    shapes = profile_shapes(batch.lengths, batch.vmax, batch.amax)
    for i in range(len(batch)):
        assert SHAPES[shapes[i]] == profile_shape(batch.lengths[i], batch.vmax[i], batch.amax[i])
    fast = retime(segments, system, limits, x0=x0)
    slow = retime(segments, system, limits, x0=x0, backend=OneByOne())
    np.testing.assert_array_equal(fast.durations, slow.durations)
    assert fast.utilisation == slow.utilisation
    assert fast.minimum_duration == slow.minimum_duration
    assert fast.status == slow.status
    for a, b in zip(fast.rows, slow.rows, strict=True):
        assert (a.index, a.shape, a.active_limits, a.minimum_duration, a.duration) == (
            b.index,
            b.shape,
            b.active_limits,
            b.minimum_duration,
            b.duration,
        )
        if a.minimum_duration is not None:
            assert a.minimum_duration == minimum_time(
                batch.lengths[a.index], batch.vmax[a.index], batch.amax[a.index]
            )
    stretched = retime(
        segments, system, limits, "duration", duration=1.7 * fast.total_duration, x0=x0
    )
    one = retime(
        segments,
        system,
        limits,
        "duration",
        duration=1.7 * fast.total_duration,
        x0=x0,
        backend=OneByOne(),
    )
    np.testing.assert_array_equal(stretched.durations, one.durations)
    assert stretched.utilisation == one.utilisation
    assert all(r.active_limits == () for r in stretched.rows)


def _random_profile(rng: np.random.Generator) -> PathProfile:
    """A profile of 0 to 6 pieces, with or without speed jumps."""
    kind = int(rng.integers(4))
    if kind == 0:
        return PathProfile.rest(float(rng.uniform(0, 1)) if rng.uniform() < 0.5 else 0.0)
    if kind == 1:
        return time_optimal_profile(
            float(rng.uniform(0.01, 2)), float(rng.uniform(0.1, 2)), float(rng.uniform(0.1, 5))
        )
    k = int(rng.integers(2 if kind == 2 else 1, 7))
    sigma = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.3, k))])
    speed = rng.uniform(0.1, 2.0, k + 1)
    if kind == 2:
        speed[0] = speed[-1] = 0.0  # rest to rest: continuous
    return PathProfile.from_gridpoints(sigma, speed)


@pytest.mark.parametrize("seed", SEEDS)
def test_profile_table_peaks_equal_each_profile(seed):
    rng = np.random.default_rng([seed, 3])
    profiles = [_random_profile(rng) for _ in range(SEGMENTS)]
    table = ProfileTable.from_profiles(profiles)
    factors = np.where(rng.uniform(size=len(profiles)) < 0.5, 1.0, rng.uniform(1, 3, len(profiles)))
    for tab, profs in (
        (table, profiles),
        (
            table.stretched(factors),
            [f.stretched(k) for f, k in zip(profiles, factors, strict=True)],
        ),
    ):
        peak, peak_accel, jumps = tab.peaks()
        for i, f in enumerate(profs):
            expected_peak, expected_jumps = f.peak_speed_and_jumps()
            assert peak[i] == expected_peak
            assert bool(jumps[i]) == expected_jumps
            assert peak_accel[i] == (f.peak_accel if f.pieces else 0.0)
            assert tab.durations[i] == f.duration
            np.testing.assert_array_equal(tab[i].times, f.times)
    assert table[3] is profiles[3]
