"""``PlanResult.at(t)``, ``plan[i]``, ``plan[a:b]`` and the figure methods (issue 29, item 3).

The reference of :meth:`PlanResult.at` is a fresh integration, not the dense output ``at`` is
built from: SciPy's ``solve_ivp`` (DOP853, rtol 1e-13, atol 1e-13) of the stratum dynamics
lambdified here from the problem's SymPy expressions, segment after segment from the start, and
for each requested time from the start of its segment to exactly that time (the state at the
time is an integration end point, never an interpolant).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from matplotlib.figure import Figure
from scipy.integrate import solve_ivp

import stratopt
from stratopt.errors import StratoptError
from stratopt.plan import Segment
from stratopt.report.timeline import Timeline
from stratopt.simulate import HybridSimulator

ROOT = Path(__file__).resolve().parents[1]
AGREEMENT = 1e-9
"""``plan.at(t)`` against the fresh integration: the acceptance of issue 29."""
REFERENCE_TOLERANCE = 1e-13
RANDOM_TIMES = 1000
SEED = 29


def _rates(system) -> dict[str, callable]:
    """Per stratum ``f(x, u)`` lambdified from the SymPy dynamics, parameters substituted."""
    values = {
        k if isinstance(k, sp.Symbol) else sp.Symbol(k, real=True): v
        for k, v in system.parameters.items()
    }
    args = [*system.states, *system.inputs]
    out = {}
    for name, stratum in system.strata.items():
        f = sp.lambdify(args, list(sp.Matrix(stratum.dynamics).subs(values)), "numpy")
        out[name] = f
    return out


def _fresh_states(system, x0, segments, times: np.ndarray) -> np.ndarray:
    """The reference: the state at each of ``times`` by integration from ``x0``."""
    rates = _rates(system)
    order = np.argsort(times, kind="stable")
    out = np.empty((times.size, len(x0)))
    x = np.asarray(x0, dtype=float)
    t_start = 0.0
    k = 0
    for i, seg in enumerate(segments):
        f = rates[seg.stratum]
        u0 = np.asarray(seg.u, dtype=float)
        du = seg.input_rate

        def rhs(tau, y, f=f, u0=u0, du=du):
            return np.asarray(f(*y, *(u0 + tau * du)), dtype=float)

        t_end = t_start + seg.duration
        last = i == len(segments) - 1
        while k < times.size and (times[order[k]] < t_end or last):
            tau = times[order[k]] - t_start
            if tau <= 0:
                out[order[k]] = x
            else:
                sol = solve_ivp(
                    rhs,
                    (0.0, tau),
                    x,
                    method="DOP853",
                    rtol=REFERENCE_TOLERANCE,
                    atol=REFERENCE_TOLERANCE,
                )
                assert sol.success, sol.message
                out[order[k]] = sol.y[:, -1]
            k += 1
        if seg.duration > 0:
            sol = solve_ivp(
                rhs,
                (0.0, seg.duration),
                x,
                method="DOP853",
                rtol=REFERENCE_TOLERANCE,
                atol=REFERENCE_TOLERANCE,
            )
            assert sol.success, sol.message
            x = sol.y[:, -1]
        t_start = t_end
    assert k == times.size
    return out


@pytest.fixture(scope="module")
def hexapod():
    planner = stratopt.Planner(stratopt.load_run(ROOT / "configs" / "hexapod_constant.yaml"))
    plan = planner.plan()
    assert plan.success
    return planner, plan


def test_at_agrees_with_a_fresh_integration_at_1000_random_times(hexapod) -> None:
    planner, plan = hexapod
    T = plan.planned_duration
    times = np.random.default_rng(SEED).uniform(0.0, T, RANDOM_TIMES)
    state = plan.at(times)
    assert state.x.shape == (RANDOM_TIMES, len(plan.state_names))
    assert state.u.shape == (RANDOM_TIMES, len(plan.input_names))
    reference = _fresh_states(planner.system, plan.x0, plan.segments, times)
    error = float(np.max(np.abs(state.x - reference)))
    print(f"max |plan.at(t) - fresh DOP853| over {RANDOM_TIMES} times: {error:.3e}")
    assert error <= AGREEMENT
    # the inputs are those of the segment in force; a scalar time gives the same row
    for k in range(0, RANDOM_TIMES, 97):
        seg = plan.segments[int(state.segment[k])]
        assert state.stratum[k] == seg.stratum
        np.testing.assert_array_equal(state.u[k], np.asarray(seg.u))
        one = plan.at(float(times[k]))
        np.testing.assert_array_equal(one.x, state.x[k])
        assert one.segment == state.segment[k]


def test_at_boundaries_and_bad_times(hexapod) -> None:
    _, plan = hexapod
    tl = plan.timeline
    np.testing.assert_array_equal(plan.at(0.0).x, plan.x0)
    np.testing.assert_allclose(
        plan.at(plan.planned_duration).x, plan.boundary_states[-1], atol=1e-12
    )
    # at a switch time the next segment (right-continuous inputs) is in force
    i = next(k for k in range(1, len(plan)) if plan.segments[k].duration > 0)
    s = plan.at(tl.times[i])
    assert s.segment == i and tuple(s.u) == plan.segments[i].u
    np.testing.assert_allclose(s.x, plan.boundary_states[i], atol=1e-12)
    grid = plan.at(np.zeros((2, 3)))
    assert grid.x.shape == (2, 3, len(plan.state_names)) and grid.segment.shape == (2, 3)
    for bad in (-1.0, plan.planned_duration + 1.0, float("nan"), "soon"):
        with pytest.raises(StratoptError):
            plan.at(bad)


def test_plan_is_sliceable_by_segment(hexapod) -> None:
    _, plan = hexapod
    assert len(plan) == len(plan.segments) and list(plan) == plan.segments
    one = plan[5]
    assert one.segment == plan.segments[5] and len(one) == 1
    np.testing.assert_array_equal(one.x0, plan.boundary_states[5])
    assert one.t1 - one.t0 == pytest.approx(plan.segments[5].duration, abs=1e-12)
    assert plan[-1].segment == plan.segments[-1]
    piece = plan[10:40]
    assert piece.segments == plan.segments[10:40] and len(piece) == 30
    np.testing.assert_array_equal(piece.boundary_states, plan.boundary_states[10:41])
    # at the piece's end its own last segment is in force, its state the boundary state
    end = piece.at(piece.t1)
    assert end.segment == 39
    np.testing.assert_allclose(end.x, plan.boundary_states[40], atol=1e-12)
    mid = np.linspace(piece.t0, piece.t1, 7)
    np.testing.assert_array_equal(piece.at(mid[1:-1]).x, plan.at(mid[1:-1]).x)
    with pytest.raises(StratoptError):
        piece.at(piece.t1 + 1.0)
    with pytest.raises(IndexError):
        plan[len(plan)]
    with pytest.raises(StratoptError):
        plan[::2]


def test_at_follows_ramps(hexapod) -> None:
    """Ramp segments (``u_end``): the inputs are linear in time, the states a fresh integration."""
    planner, _ = hexapod
    system = planner.system
    x0 = planner.start
    segments = [
        Segment("S12", 0.4, (0.0, 0.0, 0.0, 0.0), "ramp up", (1.0, 0.5, 0.0, 0.0)),
        Segment("S12", 0.3, (1.0, 0.5, 0.0, 0.0), "ramp down", (0.0, -0.5, 0.0, 0.0)),
        Segment("S12", 0.2, (0.2, 0.1, 0.0, 0.0), "constant"),
    ]
    tl = Timeline(segments, HybridSimulator(system).run(x0, segments))
    times = np.random.default_rng(SEED).uniform(0.0, tl.duration, 200)
    state = tl.at(times)
    reference = _fresh_states(system, x0, segments, times)
    assert float(np.max(np.abs(state.x - reference))) <= AGREEMENT
    t = 0.1
    np.testing.assert_allclose(tl.at(t).u, [0.25, 0.125, 0.0, 0.0], rtol=0, atol=1e-15)
    t = 0.4 + 0.15  # half-way down the second ramp
    np.testing.assert_allclose(tl.at(t).u, [0.5, 0.0, 0.0, 0.0], rtol=0, atol=1e-15)


def test_plot_methods_return_figures_of_the_plan(hexapod) -> None:
    _, plan = hexapod
    figures = {
        "path": plan.plot_path(("x", "y")),
        "states": plan.plot_states(),
        "inputs": plan.plot_inputs(),
        "strata": plan.plot_strata(),
        "errors": plan.plot_errors(),
    }
    for name, fig in figures.items():
        assert isinstance(fig, Figure), name
    # the input lines are the executed inputs: at a segment's middle, plan.at(t).u
    lines = figures["inputs"].axes[0].get_lines()
    assert [line.get_label() for line in lines] == plan.input_names
    i = 7
    t = 0.5 * (plan[i].t0 + plan[i].t1)
    for k, line in enumerate(lines):
        tx, ux = line.get_data()
        assert np.interp(t, tx, ux) == pytest.approx(plan.at(t).u[k], abs=1e-12)
    strata = figures["strata"].axes[0]
    assert [t.get_text() for t in strata.get_yticklabels()] == list(
        dict.fromkeys(s.stratum for s in plan.segments)
    )
    with pytest.raises(StratoptError):
        plan.plot_path(("x", "nope"))
