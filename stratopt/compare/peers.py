"""Third-party peers for the comparison reports (python-control, optional dependency).

* :func:`car_flatsys` plans the kinematic car with ``control.flatsys.point_to_point``: the car is
  differentially flat with flat output the rear-axle position ``z = (x, y)``. With the state
  ``(x, y, phi, th)`` of ``problems/kinematic_car.yaml`` and ``v = u1``:
  ``x' = v cos th``, ``y' = v sin th``, ``th' = v tan(phi)/l``, ``phi' = u2``, so
  ``v = sqrt(x'^2 + y'^2)`` (sign from the travel direction), ``th = atan2(y', x')``,
  ``th' = (x' y'' - y' x'')/v^2``, ``phi = atan(l th'/v)`` and ``u2 = phi'`` by differentiating once
  more. The parametrisation is singular at ``v = 0``, so the peer starts and ends with a small
  forward speed (a known limitation of flatness-based planning for this model).
* :func:`unicycle_ocp` solves the unicycle with ``control.optimal.solve_ocp`` (direct shooting,
  SciPy SLSQP) with the goal as a terminal constraint and a control-effort cost.

Both return a :class:`PeerResult` whose ``error`` comes from re-simulating the peer's input with
SciPy DOP853 (rtol 1e-12), not from the peer's own report.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

PEER_RTOL = 1e-12
SUCCESS_ERROR = 1e-6
"""A peer succeeds when its re-simulated end point is this close to the goal (its own report aside)."""
CAR_END_SPEED = 0.2
"""Forward speed at both ends of the flat car trajectory (flatness is singular at zero speed)."""
UNICYCLE_INTERVALS = 10
"""Piecewise-constant input intervals of the unicycle OCP."""
OCP_GUESS_NOISE = 0.1
"""Standard deviation of the seeded random input guess of the unicycle OCP."""


@dataclass
class PeerResult:
    """One peer solve: success, re-simulated end-point error, effort, wall time, message."""

    name: str
    success: bool
    error: float
    reported_success: bool
    effort: float
    wall_time: float
    iterations: int | None
    message: str

    @classmethod
    def raised(cls, name: str, started: float, exc: Exception) -> PeerResult:
        """The result of a peer that raised: a failure with the exception as its message."""
        return cls(
            name,
            False,
            float("inf"),
            False,
            float("nan"),
            time.perf_counter() - started,
            None,
            f"failed: {exc}",
        )


_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # noqa: NPY201 - NumPy 1.26
"""The trapezoidal rule (NumPy 2 names it ``trapezoid``; NumPy 1.26, which the bounds allow,
``trapz``)."""


def _import_control():
    try:
        import control
        import control.flatsys
        import control.optimal
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the peer comparison needs python-control: pip install 'stratopt[compare]'"
        ) from exc
    return control


def car_rhs(l: float):
    def f(_t, x, u):
        return np.array([np.cos(x[3]) * u[0], np.sin(x[3]) * u[0], u[1], np.tan(x[2]) / l * u[0]])

    return f


def car_flatsys(x0: np.ndarray, goal: np.ndarray, l: float, T: float) -> PeerResult:
    """Flatness-based point-to-point plan of the kinematic car (python-control)."""
    control = _import_control()
    fs = control.flatsys

    def forward(x, u, params=None):
        # state (x, y, phi, th), input (v, u2) -> flags of z1 = x, z2 = y up to 3rd derivative
        v, u2 = u
        th, phi = x[3], x[2]
        thd = v * np.tan(phi) / l
        # second derivatives assume v' = 0 (a standard choice of the flag at the ends)
        zx = [x[0], v * np.cos(th), -v * np.sin(th) * thd, 0.0]
        zy = [x[1], v * np.sin(th), v * np.cos(th) * thd, 0.0]
        dthd = v / l / np.cos(phi) ** 2 * u2
        zx[3] = -v * np.cos(th) * thd**2 - v * np.sin(th) * dthd
        zy[3] = -v * np.sin(th) * thd**2 + v * np.cos(th) * dthd
        return [np.array(zx), np.array(zy)]

    def reverse(zflag, params=None):
        zx, zy = zflag
        xd, yd, xdd, ydd = zx[1], zy[1], zx[2], zy[2]
        v = np.hypot(xd, yd)
        th = np.arctan2(yd, xd)
        thd = (xd * ydd - yd * xdd) / v**2
        phi = np.arctan(l * thd / v)
        # phi' from the third derivatives: d/dt (l thd / v) / (1 + (l thd / v)^2)
        xddd, yddd = zx[3], zy[3]
        vd = (xd * xdd + yd * ydd) / v
        thdd = ((xd * yddd - yd * xddd) * v**2 - (xd * ydd - yd * xdd) * 2 * v * vd) / v**4
        r = l * thd / v
        rd = l * (thdd * v - thd * vd) / v**2
        u2 = rd / (1 + r**2)
        return np.array([zx[0], zy[0], phi, th]), np.array([v, u2])

    sys = fs.FlatSystem(forward, reverse, inputs=2, states=4)
    basis = fs.PolyFamily(8)
    t0 = time.perf_counter()
    try:
        traj = fs.point_to_point(
            sys,
            T,
            x0,
            [CAR_END_SPEED, 0.0],
            goal,
            [CAR_END_SPEED, 0.0],
            basis=basis,
        )
    except Exception as exc:  # noqa: BLE001 - any peer failure is a result, not a crash
        return PeerResult.raised("flatsys.point_to_point", t0, exc)
    wall = time.perf_counter() - t0
    ts = np.linspace(0, T, 400)
    _, us = traj.eval(ts)
    f = car_rhs(l)

    def rhs(t, x):
        _, u = traj.eval(np.array([t]))
        return f(t, x, u[:, 0])

    sol = solve_ivp(rhs, (0, T), x0, method="DOP853", rtol=PEER_RTOL, atol=PEER_RTOL)
    err = float(np.linalg.norm(sol.y[:, -1] - goal))
    effort = float(_trapezoid(np.sum(us**2, axis=0), ts))
    return PeerResult(
        "flatsys.point_to_point",
        bool(sol.success) and err <= SUCCESS_ERROR,
        err,
        True,
        effort,
        wall,
        None,
        "polynomial basis of degree 8",
    )


def unicycle_rhs(_t, x, u):
    return np.array([np.cos(x[2]) * u[0], np.sin(x[2]) * u[0], u[1]])


def unicycle_ocp(x0: np.ndarray, goal: np.ndarray, T: float, seed: int = 0) -> PeerResult:
    """Optimal-control peer for the unicycle (python-control, direct shooting with SLSQP).

    From an all-zero input guess SLSQP stops at once (the terminal-constraint Jacobian is singular
    at v = 0, th = const), so the guess is small seeded noise, as for the CasADi cold starts.
    """
    control = _import_control()
    opt = control.optimal

    def updfcn(t, x, u, params):
        return unicycle_rhs(t, x, u)

    sys = control.nlsys(updfcn, None, states=3, inputs=2, outputs=3)
    timepts = np.linspace(0, T, UNICYCLE_INTERVALS + 1)
    cost = opt.quadratic_cost(sys, None, np.eye(2))
    terminal = [opt.state_range_constraint(sys, goal, goal)]
    t0 = time.perf_counter()
    try:
        res = opt.solve_ocp(
            sys,
            timepts,
            x0,
            cost,
            terminal_constraints=terminal,
            trajectory_method="collocation",
            initial_guess=np.random.default_rng(seed).normal(0, OCP_GUESS_NOISE, (2, len(timepts))),
            minimize_method="SLSQP",
            print_summary=False,
        )
    except Exception as exc:  # noqa: BLE001
        return PeerResult.raised("optimal.solve_ocp", t0, exc)
    wall = time.perf_counter() - t0
    us = np.asarray(res.inputs)

    def rhs(t, x):
        # inputs between the time points are interpolated linearly (the collocation's model)
        u = np.array([np.interp(t, timepts, us[i]) for i in range(us.shape[0])])
        return unicycle_rhs(t, x, u)

    sol = solve_ivp(
        rhs,
        (0, T),
        np.asarray(x0, dtype=float),
        method="DOP853",
        rtol=PEER_RTOL,
        atol=PEER_RTOL,
        max_step=T / UNICYCLE_INTERVALS / 4,
    )
    x = sol.y[:, -1]
    err = float(np.linalg.norm(x - goal))
    effort = float(_trapezoid(np.sum(us**2, axis=0), timepts))
    nit = getattr(res, "nit", None)
    return PeerResult(
        "optimal.solve_ocp",
        bool(res.success) and err <= SUCCESS_ERROR,
        err,
        bool(res.success),
        effort,
        wall,
        nit,
        str(res.message),
    )


PEER_CHECK_POINTS = 8
"""Seeded random (state, input) points at which :func:`check_peer_model` compares the problem's
rates with the peer's model."""
PEER_CHECK_SEED = 0
PEER_CHECK_SPAN = 1.0
"""The points are uniform in ``[-PEER_CHECK_SPAN, PEER_CHECK_SPAN]`` per state and input (the
car's steering angle stays away from the ``tan`` pole at pi/2)."""
PEER_MODEL_TOLERANCE = 1e-9
"""Largest relative gap ``|f - f_peer| / max(1, |f_peer|)`` of two rates that are the same model."""
PEER_MODELS = {
    "flatsys_car": "the kinematic car (states x, y, phi, th; inputs v, u2: x' = v cos th, "
    "y' = v sin th, phi' = u2, th' = v tan(phi) / l, one parameter l)",
    "ocp_unicycle": "the unicycle (states x, y, th; inputs v, w: x' = v cos th, y' = v sin th, "
    "th' = w)",
}
"""What each peer solves: its model in words (the refusal's text)."""


def check_peer_model(peer: str, system, source: str) -> None:
    """Refuse a peer whose model is not the problem's: the peer would solve another system.

    The problem must have one stratum with the peer's numbers of states and inputs (and, for
    the car, a parameter, its ``l``), and its rates ``f(x, u)`` must equal the peer's
    (``car_rhs``, ``unicycle_rhs``) at :data:`PEER_CHECK_POINTS` seeded points, within
    :data:`PEER_MODEL_TOLERANCE` relative to ``max(1, |f_peer|)``.

    Parameters
    ----------
    peer : str
        ``compare.peer`` (``none`` passes).
    system : StratifiedSystem
        The problem's system.
    source : str
        Prefix of the message (the config and field, ``c.yaml: compare.peer``).

    Raises
    ------
    StratoptError
        Naming ``source``, the peer's model and what differs (exit 2).
    """
    from stratopt.errors import StratoptError

    if peer == "none":
        return
    wanted = PEER_MODELS[peer]
    states = 4 if peer == "flatsys_car" else 3

    def refuse(reason: str) -> StratoptError:
        return StratoptError(f"{source}: {peer} solves {wanted}; {reason}")

    if len(system.strata) != 1:
        raise refuse(f"the problem has {len(system.strata)} strata")
    if len(system.state_names) != states or len(system.input_names) != 2:
        raise refuse(
            f"the problem has {len(system.state_names)} states and {len(system.input_names)} inputs"
        )
    if peer == "flatsys_car":
        if not system.parameters:
            raise refuse("the problem declares no parameter l")
        length = float(next(iter(system.parameters.values())))
        if not (math.isfinite(length) and length != 0):
            raise refuse(f"its parameter l = {length:g} is not a nonzero finite length")
        model = car_rhs(length)
    else:
        model = unicycle_rhs
    rhs = next(iter(system.dynamics_numpy.values()))
    rng = np.random.default_rng(PEER_CHECK_SEED)
    for _ in range(PEER_CHECK_POINTS):
        x = rng.uniform(-PEER_CHECK_SPAN, PEER_CHECK_SPAN, states)
        u = rng.uniform(-PEER_CHECK_SPAN, PEER_CHECK_SPAN, 2)
        expected = np.asarray(model(0.0, x, u), dtype=float)
        try:
            with np.errstate(all="ignore"):
                got = np.asarray(rhs(*x.tolist(), *u.tolist()), dtype=float).ravel()
        except (ArithmeticError, ValueError):  # singular at the point: not the peer's model
            got = np.full(states, math.nan)
        gap = np.abs(got - expected) / np.maximum(1.0, np.abs(expected))
        if not np.all(gap <= PEER_MODEL_TOLERANCE):
            point = ", ".join(
                f"{n} = {v:.3g}"
                for n, v in zip((*system.state_names, *system.input_names), (*x, *u), strict=True)
            )
            raise refuse(
                f"the problem's rates differ from it at {point} (f = {np.round(got, 6).tolist()}, "
                f"the peer's {np.round(expected, 6).tolist()})"
            )
