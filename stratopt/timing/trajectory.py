"""Time-stamped samples of a retimed plan: inputs, input accelerations and integrated states.

On segment ``i`` (direction ``u_hat_i``, profile ``sigma_i(t)``) the physical input is
``u(t) = u_hat_i sigma_i'(t)`` and its derivative ``u_hat_i sigma_i''(t)``. The states come from
integrating ``x' = G_I(x) u(t)`` in time with this time-varying input (SciPy DOP853,
``rtol = atol = 1e-12``), piece by piece for profiles with few pieces (so the integrator never
steps across a kink of ``u``), over the whole segment otherwise. Since the path depends only on the
arc, the states at the segment ends equal the original plan's; the tests check this against the
independent re-simulation of the original constant-input segments.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from stratopt.errors import NumericalError
from stratopt.systems.strata import StratifiedSystem
from stratopt.timing.limits import Limits
from stratopt.timing.profiles import PathProfile

INTEGRATION_RTOL = 1e-12
INTEGRATION_ATOL = 1e-12
PIECEWISE_INTEGRATION_PIECES = 8
"""Profiles with at most this many pieces are integrated piece by piece."""
DEFAULT_SAMPLES_PER_SEGMENT = 9


@dataclass
class TimedTrajectory:
    """Samples of a retimed trajectory.

    Attributes
    ----------
    t : ndarray (N,)
        Times (non-decreasing; a segment boundary appears at the end of one segment and at the
        start of the next, and every profile breakpoint is sampled).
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
        """``max_t |q(t)| / bound`` for every declared limit (1 means the limit is reached)."""
        out: dict[str, float] = {}
        cols = {
            "velocity": (self.u, self.input_names),
            "acceleration": (self.du, self.input_names),
            "state_velocity": (self.xdot, self.state_names),
        }
        for kind, (data, names) in cols.items():
            for name, bound in getattr(limits, kind).items():
                if data is None:
                    continue
                out[f"{kind} {name}"] = float(np.max(np.abs(data[:, names.index(name)]))) / bound
        if self.xddot is not None:
            for name, bound in limits.state_acceleration.items():
                j = self.state_names.index(name)
                out[f"state_acceleration {name}"] = float(np.max(np.abs(self.xddot[:, j]))) / bound
        return out

    def max_relative_violation(self, limits: Limits) -> dict[str, float]:
        """``max(0, max_t |q(t)| / bound - 1)`` for every declared limit."""
        return {k: max(0.0, v - 1.0) for k, v in self.utilisation(limits).items()}

    def to_csv(self) -> str:
        """CSV: ``t, segment, stratum, <states>, <inputs>, d<input>/dt``."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        states = list(self.state_names) if self.x is not None else []
        w.writerow(
            ["t", "segment", "stratum", *states, *self.input_names]
            + [f"d{u}/dt" for u in self.input_names]
        )
        for k in range(self.t.size):
            row = [f"{self.t[k]:.12g}", int(self.segment[k]), self.strata[int(self.segment[k])]]
            if self.x is not None:
                row += [f"{v:.12g}" for v in self.x[k]]
            row += [f"{v:.12g}" for v in self.u[k]] + [f"{v:.12g}" for v in self.du[k]]
            w.writerow(row)
        return buf.getvalue()


def _local_times(profile: PathProfile, dt: float | None, n: int | None) -> np.ndarray:
    T = profile.duration
    if T <= 0.0:
        return np.zeros(1)
    count = max(2, math.ceil(T / dt) + 1) if dt is not None else max(2, int(n or 2))
    return np.unique(np.concatenate([np.linspace(0.0, T, count), profile.times]))


def sample_trajectory(
    system: StratifiedSystem,
    strata: Sequence[str],
    directions: Sequence[np.ndarray],
    profiles: Sequence[PathProfile],
    *,
    dt: float | None = None,
    n_per_segment: int | None = None,
    x0: Sequence[float] | None = None,
) -> TimedTrajectory:
    """Sample the retimed inputs (and, given ``x0``, integrate the states); module docstring."""
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt = {dt}: expected a positive time step")
    if dt is None and n_per_segment is None:
        n_per_segment = DEFAULT_SAMPLES_PER_SEGMENT
    if n_per_segment is not None and n_per_segment < 2:
        raise ValueError(f"n_per_segment = {n_per_segment}: expected at least 2")
    rhs = None
    if x0 is not None:
        args = list(system.states) + list(system.inputs)
        rhs = {
            name: sp.lambdify(args, system.substituted(st.dynamics), modules="numpy", cse=True)
            for name, st in system.strata.items()
        }
        x = np.asarray(x0, dtype=float).copy()
        boundary = [x.copy()]
    ts, segs, us, dus, xs = [], [], [], [], []
    offset = 0.0
    for i, (stratum, d, prof) in enumerate(zip(strata, directions, profiles, strict=True)):
        tl = _local_times(prof, dt, n_per_segment)
        _, v, a = prof.evaluate(tl)
        ts.append(offset + tl)
        segs.append(np.full(tl.size, i))
        us.append(np.outer(v, d))
        dus.append(np.outer(a, d))
        if rhs is not None:
            xs_i = _integrate(rhs[stratum], x, d, prof, tl, i)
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
        Xdot = np.array(
            [
                np.asarray(rhs[strata[k]](*X[r], *u[r]), dtype=float).ravel()
                for r, k in enumerate(seg)
            ]
        ).reshape(X.shape)
        Xddot = np.array(
            [
                np.asarray(rhs[strata[k]](*X[r], *du[r]), dtype=float).ravel()
                for r, k in enumerate(seg)
            ]
        ).reshape(X.shape)
        B = np.array(boundary)
    return TimedTrajectory(
        t, seg, list(strata), u, du, X, Xdot, Xddot, B, system.input_names, system.state_names
    )


def _integrate(
    f, x: np.ndarray, d: np.ndarray, prof: PathProfile, tl: np.ndarray, i: int
) -> np.ndarray:
    """States at the local times ``tl`` of segment ``i`` under ``u(t) = d sigma'(t)``."""
    out = np.empty((tl.size, x.size))
    if prof.duration <= 0.0 or not np.any(d):
        out[:] = x
        return out
    if prof.pieces <= PIECEWISE_INTEGRATION_PIECES:
        chunks = list(zip(prof.times[:-1], prof.times[1:], range(prof.pieces), strict=True))
    else:
        chunks = [(0.0, prof.duration, -1)]
    y = x.copy()
    out[0] = y
    for t0, t1, k in chunks:
        if k >= 0:
            v0, a0 = prof.speed0[k], prof.accel[k]

            def speed(t: float, t0=t0, v0=v0, a0=a0) -> float:
                return v0 + a0 * (t - t0)
        else:

            def speed(t: float) -> float:
                return float(prof.evaluate(np.array([t]))[1][0])

        def rhs(t: float, z: np.ndarray, speed=speed) -> np.ndarray:
            return np.asarray(f(*z, *(d * speed(t))), dtype=float).ravel()

        sel = np.nonzero((tl >= t0) & (tl <= t1))[0]
        sol = solve_ivp(
            rhs,
            (t0, t1),
            y,
            method="DOP853",
            rtol=INTEGRATION_RTOL,
            atol=INTEGRATION_ATOL,
            t_eval=tl[sel] if sel.size else None,
            dense_output=False,
        )
        if not sol.success:
            raise NumericalError(
                f"segment {i}: integrating the retimed inputs failed: {sol.message}"
            )
        if sel.size:
            out[sel] = sol.y.T
        if sel.size == 0 or tl[sel[-1]] != t1:
            raise NumericalError(f"segment {i}: breakpoint {t1} is not sampled")
        y = sol.y[:, -1].copy()
    return out
