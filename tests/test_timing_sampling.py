"""Sampling a retimed plan: the integrated states against an independent tight reference, and the
step-by-step DOP853 driver against ``solve_ivp``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from stratopt.config import load_problem
from stratopt.pipeline import build_system
from stratopt.simulate import HybridSimulator, Segment, dop853_samples
from stratopt.timing import ClosedFormBackend, Limits, ToppraBackend, retime
from stratopt.timing.trajectory import (
    INTEGRATION_ATOL,
    INTEGRATION_RTOL,
    PIECEWISE_INTEGRATION_PIECES,
    _constant_columns,
    _constant_rate,
)

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 7
REFERENCE_RTOL = 1e-13
REFERENCE_ATOL = 1e-14
"""Tolerances of the reference integration (tighter than the sampler's 1e-12)."""
REFERENCE_AGREEMENT = 1e-10
"""Largest state difference allowed between the sampled states and the reference."""
ACROSS_KINKS_AGREEMENT = 1e-8
"""The same when profiles have more than ``PIECEWISE_INTEGRATION_PIECES`` pieces (TOPPRA's), so
that whole segments are integrated at once, across the kinks of the input (about 3e-9 here, as
before the integrator was driven step by step)."""
PATH_TOL = 1e-9
LIMITS = {
    "hexapod": Limits(
        velocity={"u1": 1.0, "u2": 1.0, "u3": 0.5, "u4": 0.5},
        acceleration={"u1": 4.0, "u2": 4.0, "u3": 2.0, "u4": 2.0},
    ),
    "unicycle": Limits(velocity={"v": 0.5, "w": 1.0}, acceleration={"v": 1.0, "w": 2.0}),
}
# segments that turn the body (state-dependent rates) and that only move joints or only turn
# (constant rates, integrated in closed form)
SEGMENTS = {
    "hexapod": (
        np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0]),
        [
            Segment("S12", 0.8, (1.0, 0.4, 0.0, 0.0)),
            Segment("S1", 0.3, (0.0, 0.0, 0.0, 0.5)),
            Segment("S1", 0.6, (0.0, -1.0, 0.0, 0.0)),
            Segment("S1", 0.5, (0.7, 0.0, 0.0, 0.0)),
            Segment("S1", 0.3, (0.0, 0.0, 0.0, -0.5)),
            Segment("S2", 0.7, (-0.5, 0.8, 0.3, 0.0)),
            Segment("S12", 0.9, (-0.6, 0.6, 0.0, 0.0)),
        ],
    ),
    "unicycle": (
        np.array([0.1, -0.2, 0.4]),
        [
            Segment("S0", 1.5, (0.4, 0.7)),
            Segment("S0", 0.8, (0.0, -1.0)),
            Segment("S0", 2.0, (0.5, 0.0)),
            Segment("S0", 1.2, (-0.3, 0.9)),
        ],
    ),
}
BACKENDS = {"closed_form": ClosedFormBackend, "toppra": ToppraBackend}


def _system(problem: str):
    system, _ = build_system(load_problem(ROOT / "problems" / f"{problem}.yaml"))
    return system


def _reference_states(system, res, x0: np.ndarray, traj) -> np.ndarray:
    """The states at the sample times, integrated piece by piece with ``solve_ivp`` at tighter
    tolerances (never across a kink of the input), from the lambdified column of the dynamics."""
    args = list(system.states) + list(system.inputs)
    funcs = {
        name: sp.lambdify(args, system.substituted(st.dynamics), modules="numpy")
        for name, st in system.strata.items()
    }
    out = np.empty_like(traj.x)
    x = np.array(x0, dtype=float)
    offset = 0.0
    for i, (problem, prof) in enumerate(zip(res.problems, res.profiles, strict=True)):
        rows = np.nonzero(traj.segment == i)[0]
        local = np.clip(traj.t[rows] - offset, 0.0, prof.duration)  # rounding of the offset
        f, d = funcs[problem.segment.stratum], np.asarray(problem.direction, dtype=float)
        out[rows] = x
        for k in range(prof.pieces):
            t0, t1 = prof.times[k], prof.times[k + 1]
            v0, a0 = prof.speed0[k], prof.accel[k]

            def rhs(t, z, t0=t0, v0=v0, a0=a0, f=f, d=d):
                return np.asarray(f(*z, *(d * (v0 + a0 * (t - t0)))), dtype=float).ravel()

            sol = solve_ivp(
                rhs,
                (t0, t1),
                x,
                method="DOP853",
                rtol=REFERENCE_RTOL,
                atol=REFERENCE_ATOL,
                dense_output=True,
            )
            assert sol.success, sol.message
            inside = (local > t0) & (local <= t1)
            if np.any(inside):
                out[rows[inside]] = sol.sol(local[inside]).T
            x = sol.y[:, -1].copy()
        offset += prof.duration
    return out


@pytest.mark.parametrize("backend", ["closed_form", "toppra"])
@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_sampled_states_match_a_tight_reference(problem, backend):
    system = _system(problem)
    x0, segs = SEGMENTS[problem]
    res = retime(segs, system, LIMITS[problem], backend=BACKENDS[backend](), x0=x0)
    assert res.success, res.message
    traj = res.sample(n_per_segment=SAMPLES)
    ref = _reference_states(system, res, x0, traj)
    pieces = max(p.pieces for p in res.profiles)
    across_kinks = pieces > PIECEWISE_INTEGRATION_PIECES
    assert across_kinks == (backend == "toppra")
    agreement = ACROSS_KINKS_AGREEMENT if across_kinks else REFERENCE_AGREEMENT
    assert np.max(np.abs(traj.x - ref)) <= agreement
    original = HybridSimulator(system).run(x0, segs)
    path_tol = ACROSS_KINKS_AGREEMENT if across_kinks else PATH_TOL
    assert np.max(np.abs(traj.boundary_states - original.boundary_states)) <= path_tol
    # the rates are those of the dynamics at the sampled states
    for r in range(0, traj.t.size, SAMPLES):
        stratum = traj.strata[traj.segment[r]]
        g = sp.lambdify(
            list(system.states) + list(system.inputs),
            system.substituted(system.strata[stratum].dynamics),
        )
        np.testing.assert_allclose(
            traj.xdot[r], np.ravel(g(*traj.x[r], *traj.u[r])), rtol=0, atol=1e-14
        )


@pytest.mark.parametrize("problem", ["hexapod", "unicycle"])
def test_constant_rates_are_found(problem):
    """Joint-only hexapod moves and unicycle turns have state-independent rates; the rest not."""
    system = _system(problem)
    columns = {n: _constant_columns(system, st) for n, st in system.strata.items()}
    _, segs = SEGMENTS[problem]
    found = [_constant_rate(columns[s.stratum], np.array(s.u)) is not None for s in segs]
    expected = {
        "hexapod": [False, True, True, False, True, False, False],
        "unicycle": [False, True, False, False],
    }
    assert found == expected[problem]
    rate = _constant_rate(columns[segs[1].stratum], np.array(segs[1].u))
    if problem == "unicycle":
        np.testing.assert_array_equal(rate, [0.0, 0.0, -1.0])


def test_driver_takes_the_steps_of_solve_ivp():
    """The step-by-step DOP853 gives the very samples of ``solve_ivp(..., t_eval=...)``."""

    def rhs(t, z):
        return np.array([np.cos(z[2]) * (1 + t), np.sin(z[2]) * (1 + t), 0.3 - t])

    y0 = np.array([0.1, 0.2, 0.3])
    t_eval = np.linspace(0.0, 2.5, 11)
    ours = dop853_samples(
        rhs, 0.0, 2.5, y0, t_eval, rtol=INTEGRATION_RTOL, atol=INTEGRATION_ATOL, context="test"
    )
    sol = solve_ivp(
        rhs,
        (0.0, 2.5),
        y0,
        method="DOP853",
        rtol=INTEGRATION_RTOL,
        atol=INTEGRATION_ATOL,
        t_eval=t_eval,
    )
    np.testing.assert_array_equal(ours, sol.y.T)
