"""stratopt._dop853 is SciPy's DOP853, loaded without scipy.integrate: the same steps, bit for bit."""

from __future__ import annotations

import inspect
import subprocess
import sys

import numpy as np
import pytest
from scipy import integrate
from scipy.integrate import solve_ivp
from scipy.integrate._ivp.common import select_initial_step as public_select_initial_step

from stratopt import _dop853
from stratopt.simulate import HybridSimulator


def _rhs(_t: float, y: np.ndarray) -> np.ndarray:
    return np.array([np.cos(y[2]) * 0.7, np.sin(y[2]) * 0.7, 0.3 - 0.1 * y[0] * y[1]])


def test_the_loader_took_the_fast_path() -> None:
    assert _dop853.LOADED_FROM.startswith("scipy/integrate/_ivp")
    assert _dop853.DOP853 is not integrate.DOP853  # another module object, the same file


@pytest.mark.parametrize("seed", range(4))
def test_every_step_equals_the_public_solver_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    y0 = rng.normal(size=3)
    t1 = float(rng.uniform(0.1, 5.0))
    ours = _dop853.DOP853(_rhs, 0.0, y0, t1, rtol=1e-12, atol=1e-12)
    public = integrate.DOP853(_rhs, 0.0, y0, t1, rtol=1e-12, atol=1e-12)
    assert ours.h_abs == public.h_abs
    while public.status == "running":
        public.step()
        ours.step()
        assert ours.t == public.t and np.array_equal(ours.y, public.y)
        grid = np.linspace(public.t_old, public.t, 5)
        assert np.array_equal(ours.dense_output()(grid), public.dense_output()(grid))
    assert ours.status == public.status == "finished"
    f0 = _rhs(0.0, y0)
    arguments = {
        "fun": _rhs,
        "t0": 0.0,
        "y0": y0,
        "t_bound": t1,
        "max_step": np.inf,
        "f0": f0,
        "direction": 1,
        "order": 7,
        "rtol": 1e-12,
        "atol": 1e-12,
    }
    # SciPy 1.13 added t_bound and max_step; the allowed older releases take neither
    taken = inspect.signature(public_select_initial_step).parameters
    args = {k: v for k, v in arguments.items() if k in taken}
    assert _dop853.select_initial_step(**args) == public_select_initial_step(**args)


def test_a_resimulated_plan_equals_solve_ivp_bit_for_bit() -> None:
    import stratopt

    planner = stratopt.Planner("configs/unicycle.yaml")
    plan = planner.plan()
    sim = HybridSimulator(planner.system, integrator="scipy").run(
        plan.x0, plan.segments, check=False, ends_only=True
    )
    x = np.array(plan.x0, dtype=float)
    rhs_of = planner.system.dynamics_numpy
    for k, seg in enumerate(plan.segments):
        if seg.duration > 0:
            rhs, u = rhs_of[seg.stratum], list(seg.u)
            x = solve_ivp(
                lambda _t, y, rhs=rhs, u=u: np.asarray(rhs(*y, *u), dtype=float).ravel(),
                (0.0, seg.duration),
                x,
                method="DOP853",
                rtol=1e-12,
                atol=1e-12,
            ).y[:, -1]
        assert np.array_equal(sim.boundary_states[k + 1], x), k


def test_loading_the_simulator_does_not_import_scipy_integrate() -> None:
    code = "import sys, stratopt.simulate; print('scipy.integrate' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
