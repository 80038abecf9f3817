"""Time-stamped samples of a retimed plan: inputs, input accelerations and integrated states.

On segment ``i`` (direction ``u_hat_i``, profile ``sigma_i(t)``) the physical input is
``u(t) = u_hat_i sigma_i'(t)`` and its derivative ``u_hat_i sigma_i''(t)``. The states come from
integrating ``x' = G_I(x) u(t)`` in time with this time-varying input (SciPy DOP853,
``rtol = atol = 1e-12``, samples from its dense output), piece by piece for profiles with few
pieces (so the integrator never steps across a kink of ``u``), over the whole segment otherwise.
Since the path depends only on the arc, the states at the segment ends equal the original plan's;
the tests check this against the independent re-simulation of the original constant-input
segments. The same fact lets a caller that has that re-simulation (with its dense output) skip the
integration: the retimed state is the re-simulated one at plan time ``sigma(t) / |u|``
(``paths`` of :func:`sample_trajectory`, ``simulation`` of ``RetimingResult.sample``; what
``solve`` and ``retime`` write), so every plan is integrated once.

The integrator is driven step by step (:func:`stratopt.simulate.dop853_samples`) rather than through
``solve_ivp``, whose set-up per call cost more than the integration of a short segment; the steps
and the samples are those ``solve_ivp(..., method="DOP853", t_eval=...)`` gives. A segment whose
rate ``G_I(x) u_hat_i = c`` does not depend on the state (a stratum's input columns that are
constant, e.g. joints that only turn) has the exact solution ``x(t) = x(0) + c int_0^t sigma'``,
the integral taken piece by piece from the pieces' speeds and accelerations (not from the
profile's own arc values); it is used instead of the integrator.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from stratopt.errors import NumericalError
from stratopt.simulate import dop853_samples, uniform_times
from stratopt.systems.strata import StratifiedSystem, Stratum
from stratopt.timing.limits import Limits
from stratopt.timing.profiles import PathProfile

INTEGRATION_RTOL = 1e-12
INTEGRATION_ATOL = 1e-12
PIECEWISE_INTEGRATION_PIECES = 8
"""Profiles with at most this many pieces are integrated piece by piece."""
DEFAULT_SAMPLES_PER_SEGMENT = 9
VELOCITY_JUMP_RTOL = 1e-9
"""A velocity (input or state rate) that changes by more than this fraction of its largest
magnitude (at least 1) from one sample to the next at the same instant, or differs so from rest at
the trajectory's ends, jumps there: its acceleration is a Dirac impulse, unbounded."""


@dataclass
class TimedTrajectory:
    """Samples of a retimed trajectory.

    Attributes
    ----------
    t : ndarray (N,)
        Times (non-decreasing; a segment boundary appears at the end of one segment and at the
        start of the next, and every profile breakpoint is sampled; :meth:`to_csv` writes one row
        per instant).
    segment : ndarray (N,) of int
        Segment of each sample.
    u, du : ndarray (N, m)
        Physical inputs and their time derivatives (at a breakpoint, of the piece starting there).
    x, xdot, xddot : ndarray (N, n) or None
        States, state rates ``G(x) u`` and ``G(x) du/dt`` (None when sampled without states).
        ``G(x) du/dt`` is the state acceleration wherever the rate coefficient ``G_i(x) u_hat`` is
        constant along the segment, the only case in which state-acceleration limits are accepted
        (in general ``x'' = G(x) du/dt + (dG/dx x') u``).
    boundary_states : ndarray (S+1, n) or None
        States at the start and the end of every segment.
    """

    t: np.ndarray
    segment: np.ndarray
    strata: list[str]
    u: np.ndarray
    du: np.ndarray
    x: np.ndarray | None
    xdot: np.ndarray | None
    xddot: np.ndarray | None
    boundary_states: np.ndarray | None
    input_names: tuple[str, ...]
    state_names: tuple[str, ...]

    def utilisation(self, limits: Limits) -> dict[str, float]:
        """``max_t |q(t)| / bound`` for every declared limit (1 means the limit is reached).

        An acceleration limit whose velocity jumps somewhere (:func:`velocity_jumps`; the
        trajectory starts and ends at rest) has utilisation ``inf``: the acceleration there is an
        impulse, not one of the sampled (finite) values.
        """
        out: dict[str, float] = {}
        cols = {
            "velocity": (self.u, self.input_names),
            "acceleration": (self.du, self.input_names),
            "state_velocity": (self.xdot, self.state_names),
            "state_acceleration": (self.xddot, self.state_names),
        }
        rates = {"acceleration": self.u, "state_acceleration": self.xdot}
        for kind, (data, names) in cols.items():
            for name, bound in getattr(limits, kind).items():
                if data is None:
                    continue
                j = names.index(name)
                rate = rates.get(kind)
                if rate is not None and velocity_jumps(self.t, rate[:, j])[0].size:
                    out[f"{kind} {name}"] = math.inf
                    continue
                out[f"{kind} {name}"] = float(np.max(np.abs(data[:, j]))) / bound
        return out

    def max_relative_violation(self, limits: Limits) -> dict[str, float]:
        """``max(0, max_t |q(t)| / bound - 1)`` for every declared limit."""
        return {k: max(0.0, v - 1.0) for k, v in self.utilisation(limits).items()}

    def to_csv(self) -> str:
        """CSV: ``t, segment, stratum, <states>, <inputs>, d<input>/dt``, one row per instant.

        Times strictly increase (:func:`one_row_per_instant`): at a segment boundary the row is
        that of the segment starting there (its inputs and input derivatives; the states are
        continuous), so a switch shows as a change of ``segment``/``stratum`` from one row to the
        next; the last row is the end of the last segment.
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        states = list(self.state_names) if self.x is not None else []
        w.writerow(
            ["t", "segment", "stratum", *states, *self.input_names]
            + [f"d{u}/dt" for u in self.input_names]
        )
        for k in one_row_per_instant(self.t):
            row = [format_time(self.t[k]), int(self.segment[k]), self.strata[int(self.segment[k])]]
            if self.x is not None:
                row += [f"{v:.12g}" for v in self.x[k]]
            row += [f"{v:.12g}" for v in self.u[k]] + [f"{v:.12g}" for v in self.du[k]]
            w.writerow(row)
        return buf.getvalue()


def from_samples(samples, strata: Sequence[str], boundary_states: np.ndarray) -> TimedTrajectory:
    """A :class:`TimedTrajectory` of uniform samples of a timed motion
    (:class:`stratopt.simulate.SampledTrajectory` with its derivatives), so that the limit checks
    and the figure of a retiming apply to it; ``strata`` are the motion's segments' strata."""
    return TimedTrajectory(
        t=np.asarray(samples.t, dtype=float),
        segment=np.asarray(samples.segment, dtype=int),
        strata=list(strata),
        u=np.asarray(samples.inputs, dtype=float),
        du=np.asarray(samples.input_rates, dtype=float),
        x=np.asarray(samples.states, dtype=float),
        xdot=np.asarray(samples.state_rates, dtype=float),
        xddot=np.asarray(samples.state_accelerations, dtype=float),
        boundary_states=np.asarray(boundary_states, dtype=float),
        input_names=tuple(samples.input_names),
        state_names=tuple(samples.state_names),
    )


def _jumps(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(k, change)``: the jumps of the sampled velocity, ``change = v[k] - v[k - 1]`` with rest
    before the first sample (``k = 0``) and after the last (``k = N``); see :func:`velocity_jumps`."""
    if t.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    tol = VELOCITY_JUMP_RTOL * max(1.0, float(np.max(np.abs(v))))
    change = np.diff(np.concatenate([[0.0], v, [0.0]]))
    same = np.concatenate([[True], t[1:] == t[:-1], [True]])
    hit = np.flatnonzero(same & (np.abs(change) > tol))
    return hit, change[hit]


def velocity_jumps(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Instants where the sampled velocity ``v(t)`` jumps, and the jumps ``v(t+) - v(t-)``.

    A jump is a pair of consecutive samples at the same instant (a segment boundary) whose values
    differ, or a nonzero value at the first or last sample (the motion starts and ends at rest),
    by more than :data:`VELOCITY_JUMP_RTOL` times ``max(1, max |v|)``. The acceleration at a jump
    is ``(v(t+) - v(t-)) delta(t)``: unbounded.
    """
    t = np.asarray(t, dtype=float)
    hit, change = _jumps(t, np.asarray(v, dtype=float))
    return np.concatenate([t, t[-1:]])[hit], change


def acceleration_with_impulses(t: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The sampled accelerations ``a`` with ``+-inf`` at the samples of each velocity jump.

    At a jump between samples ``k - 1`` and ``k`` (same instant) both get the jump's sign times
    infinity; a jump from rest at the start marks the first sample, one to rest at the end the
    last (:func:`velocity_jumps`). Everywhere else the values are those of ``a``.
    """
    t = np.asarray(t, dtype=float)
    out = np.array(a, dtype=float, copy=True)
    hit, change = _jumps(t, np.asarray(v, dtype=float))
    for k, c in zip(hit.tolist(), change.tolist(), strict=True):
        for r in (k - 1, k):
            if 0 <= r < t.size:
                out[r] = math.copysign(math.inf, c)
    return out


def one_row_per_instant(t: np.ndarray) -> np.ndarray:
    """Indices of the samples written when a sampled trajectory has one row per instant.

    Samples come in time order, a segment boundary twice (the end of one segment, the start of
    the next; a zero-length segment once more); of each run of equal times the *last* is kept,
    the sample of the segment that runs from that instant on. The times at the kept indices
    strictly increase.

    Raises
    ------
    NumericalError
        When the times decrease somewhere (the samples are not in time order).
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=int)
    step = np.diff(t)
    if np.any(step < 0):
        k = int(np.flatnonzero(step < 0)[0])
        raise NumericalError(
            f"trajectory samples out of time order: t[{k + 1}] = {t[k + 1]!r} < t[{k}] = {t[k]!r}"
        )
    keep = np.ones(t.size, dtype=bool)
    keep[:-1] = step > 0
    return np.flatnonzero(keep)


def format_time(t: float) -> str:
    """A time stamp as the shortest decimal that reads back as the same float, so that distinct
    instants never print alike (a fixed number of digits would merge instants 1e-9 s apart)."""
    return repr(float(t))


def _local_times(profile: PathProfile, dt: float | None, n: int | None) -> np.ndarray:
    """``count`` uniform times on ``[0, T]`` and the profile's breakpoints, sorted, each once."""
    T = profile.duration
    if T <= 0.0:
        return np.zeros(1)
    count = max(2, math.ceil(T / dt) + 1) if dt is not None else max(2, int(n or 2))
    uniform = uniform_times(T, np.arange(count, dtype=float))
    if profile.pieces == 1 and T / (count - 1) > 0.0:
        # the breakpoints 0 and T are the first and last uniform times, which strictly increase:
        # the union is the uniform times themselves (what np.unique returns)
        return uniform
    return np.unique(np.concatenate([uniform, profile.times]))


def sample_trajectory(
    system: StratifiedSystem,
    strata: Sequence[str],
    directions: Sequence[np.ndarray],
    profiles: Sequence[PathProfile],
    *,
    dt: float | None = None,
    n_per_segment: int | None = None,
    x0: Sequence[float] | None = None,
    paths: Sequence[Callable[[np.ndarray], np.ndarray]] | None = None,
) -> TimedTrajectory:
    """Sample the retimed inputs (and, given ``x0``, the states); module docstring.

    ``paths`` (one per segment, with ``x0``): the state as a function of the arc,
    ``x_i(sigma)``, e.g. the independent re-simulation's dense output at ``sigma / |u_i|``
    (:meth:`RetimingResult.sample` with ``simulation``). The states of a segment whose rate
    depends on the state are then ``x_i(sigma_i(t))`` instead of a new integration of the
    retimed inputs: the same path (module docstring of :mod:`stratopt.timing.geometry`), one
    integration per plan.
    """
    if paths is not None and len(paths) != len(profiles):
        raise ValueError(f"{len(paths)} paths for {len(profiles)} segments")
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt}: expected a positive time step")
    if dt is None and n_per_segment is None:
        n_per_segment = DEFAULT_SAMPLES_PER_SEGMENT
    if n_per_segment is not None and n_per_segment < 2:
        raise ValueError(f"n_per_segment = {n_per_segment}: expected at least 2")
    rhs = None
    if x0 is not None:
        # one state (floats) or many samples at once (arrays; constant components broadcast)
        rhs = system.dynamics_numpy
        constant = {name: _constant_columns(system, st) for name, st in system.strata.items()}
        x = np.asarray(x0, dtype=float).copy()
        boundary = [x.copy()]
    ts, segs, us, dus, xs = [], [], [], [], []
    offset = 0.0
    for i, (stratum, d, prof) in enumerate(zip(strata, directions, profiles, strict=True)):
        tl = _local_times(prof, dt, n_per_segment)
        sigma, v, a = prof.evaluate(tl)
        ts.append(offset + tl)
        segs.append(np.full(tl.size, i))
        us.append(np.outer(v, d))
        dus.append(np.outer(a, d))
        if rhs is not None:
            rate = _constant_rate(constant[stratum], d)
            if rate is None and paths is not None and prof.duration > 0.0 and np.any(d):
                xs_i = paths[i](sigma)
            elif rate is None:
                xs_i = _integrate(rhs[stratum], x, d, prof, tl, i)
            else:
                xs_i = x + np.outer(_arc(prof, tl), rate)
            x = xs_i[-1].copy()
            boundary.append(x.copy())
            xs.append(xs_i)
        offset += prof.duration
    t = np.concatenate(ts) if ts else np.zeros(0)
    u = np.vstack(us) if us else np.zeros((0, len(system.inputs)))
    du = np.vstack(dus) if dus else np.zeros((0, len(system.inputs)))
    seg = np.concatenate(segs).astype(int) if segs else np.zeros(0, dtype=int)
    X = Xdot = Xddot = B = None
    if rhs is not None:
        X = np.vstack(xs) if xs else np.zeros((0, system.n))
        Xdot = _rates(rhs, strata, seg, X, u)
        Xddot = _rates(rhs, strata, seg, X, du)
        B = np.array(boundary)
    return TimedTrajectory(
        t, seg, list(strata), u, du, X, Xdot, Xddot, B, system.input_names, system.state_names
    )


def _constant_columns(system: StratifiedSystem, stratum: Stratum) -> dict[int, np.ndarray]:
    """The input fields ``g_j`` of a stratum (``x' = sum_j g_j(x) u_j``) that are constant.

    Empty unless the dynamics are linear in the inputs without drift (no field depends on an
    input, zero at ``u = 0``), the form the closed-form solution needs; problem files are checked
    to be so, this does not rely on it.
    """
    inputs = list(system.inputs)
    fields = [sp.Matrix(system.substituted(g)) for g in stratum.input_fields]
    if any(g.free_symbols & set(inputs) for g in fields):
        return {}
    drift = sp.Matrix(system.substituted(stratum.dynamics)).subs(dict.fromkeys(inputs, 0))
    if not drift.is_zero_matrix:
        return {}
    return {
        j: np.array([float(v) for v in g], dtype=float)
        for j, g in enumerate(fields)
        if not g.free_symbols
    }


def _constant_rate(columns: dict[int, np.ndarray], d: np.ndarray) -> np.ndarray | None:
    """``G(x) d`` when it does not depend on ``x`` (``d`` moves some inputs, all with constant
    columns), else None."""
    moved = np.flatnonzero(d).tolist()
    if not moved or not all(j in columns for j in moved):
        return None
    rate = columns[moved[0]] * d[moved[0]]
    for j in moved[1:]:
        rate = rate + columns[j] * d[j]
    return rate


def _arc(prof: PathProfile, tl: np.ndarray) -> np.ndarray:
    """``int_0^t sigma'`` at the local times ``tl``, from the pieces' speeds and accelerations
    (the piece starting at a breakpoint, as :meth:`PathProfile.evaluate`)."""
    if not prof.pieces:
        return np.zeros(tl.size)
    span = np.diff(prof.times)
    start = np.concatenate([[0.0], np.cumsum(prof.speed0 * span + 0.5 * prof.accel * span**2)])
    k = np.clip(np.searchsorted(prof.times, tl, side="right") - 1, 0, prof.pieces - 1)
    tau = tl - prof.times[k]
    return start[k] + prof.speed0[k] * tau + 0.5 * prof.accel[k] * tau**2


def _rates(
    rhs: dict[str, Callable], strata: Sequence[str], seg: np.ndarray, X: np.ndarray, U: np.ndarray
) -> np.ndarray:
    """``G(x_r) u_r`` for every sample ``r`` (the stratum of its segment), one call per stratum."""
    out = np.empty_like(X)
    names = np.array(list(strata), dtype=object)[seg] if seg.size else np.zeros(0, dtype=object)
    for name in dict.fromkeys(names.tolist()):
        rows = np.nonzero(names == name)[0]
        values = rhs[name](*X[rows].T, *U[rows].T)
        for j, v in enumerate(values):
            out[rows, j] = np.broadcast_to(np.asarray(v, dtype=float), rows.shape)
    return out


def _piece_speed(t0: float, v0: float, a0: float) -> Callable[[float], float]:
    """``sigma'(t)`` on one piece."""

    def speed(t: float) -> float:
        return v0 + a0 * (t - t0)

    return speed


def _profile_speed(prof: PathProfile) -> Callable[[float], float]:
    """``sigma'(t)`` over the whole profile (the piece starting at a breakpoint, as
    :meth:`PathProfile.evaluate`, with the same arithmetic on floats)."""
    times = prof.times.tolist()
    speed0 = prof.speed0.tolist()
    accel = prof.accel.tolist()
    last = prof.pieces - 1

    def speed(t: float) -> float:
        k = min(max(bisect.bisect_right(times, t) - 1, 0), last)
        return speed0[k] + accel[k] * (t - times[k])

    return speed


def _integrate(
    f, x: np.ndarray, d: np.ndarray, prof: PathProfile, tl: np.ndarray, i: int
) -> np.ndarray:
    """States at the local times ``tl`` of segment ``i`` under ``u(t) = d sigma'(t)``."""
    out = np.empty((tl.size, x.size))
    if prof.duration <= 0.0 or not np.any(d):
        out[:] = x
        return out
    if prof.pieces <= PIECEWISE_INTEGRATION_PIECES:
        chunks = [
            (t0, t1, _piece_speed(t0, v0, a0))
            for t0, t1, v0, a0 in zip(
                prof.times[:-1].tolist(),
                prof.times[1:].tolist(),
                prof.speed0.tolist(),
                prof.accel.tolist(),
                strict=True,
            )
        ]
    else:
        chunks = [(0.0, prof.duration, _profile_speed(prof))]
    direction = d.tolist()
    y = x.copy()
    out[0] = y
    for t0, t1, speed in chunks:

        def rhs(t: float, z: np.ndarray, speed=speed) -> np.ndarray:
            s = speed(t)
            return np.array(f(*z.tolist(), *[c * s for c in direction]), dtype=float)

        sel = np.nonzero((tl >= t0) & (tl <= t1))[0]
        if sel.size == 0 or tl[sel[-1]] != t1:
            raise NumericalError(f"segment {i}: breakpoint {t1} is not sampled")
        out[sel] = dop853_samples(
            rhs,
            t0,
            t1,
            y,
            tl[sel],
            rtol=INTEGRATION_RTOL,
            atol=INTEGRATION_ATOL,
            context=f"segment {i}: integrating the retimed inputs failed",
        )
        y = out[sel[-1]].copy()
    return out
