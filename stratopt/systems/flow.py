"""Compiled flows of a stratum's dynamics under constant inputs (the planner's own integrator).

``flow(x, u, T)`` integrates ``x' = f_I(x, u)`` over a duration T with fixed-step classical RK4
compiled in CasADi: ``RK4_SUBSTEPS`` steps per block, blocks of at most ``MAX_BLOCK_DURATION``.
With constant inputs the fields are smooth, so the global error is far below the planner tolerance;
plans are re-checked with an independent integrator (:mod:`stratopt.simulate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np
import sympy as sp

from stratopt.errors import LimitError, NumericalError
from stratopt.systems.compile import BufferedFunction, casadi_name, to_casadi

RK4_SUBSTEPS = 256
"""RK4 steps per block."""
MAX_BLOCK_DURATION = 0.5
"""Longest duration integrated by one block (longer segments use several blocks)."""
MAX_FLOW_BLOCKS = 20_000
"""Most blocks one flow may run (a segment of 1e4 s; about 10 s of work at 0.5 ms per block).
The planner's own steps stay far below it (:data:`stratopt.planning.ls.MAX_SEGMENT_DURATION`);
a longer segment comes from an input and is refused (:class:`~stratopt.errors.LimitError`)."""


class StratumFlow:
    """Compiled RK4 flow of ``x' = f(x, u)`` with piecewise-constant u.

    Parameters
    ----------
    name : str
    states, inputs : sequences of sympy.Symbol
    dynamics : sympy.Matrix
        ``f(x, u)`` with parameters already substituted.
    """

    def __init__(
        self,
        name: str,
        states: Sequence[sp.Symbol],
        inputs: Sequence[sp.Symbol],
        dynamics: sp.Matrix,
    ):
        n, m = len(states), len(inputs)
        x = ca.SX.sym("x", n)
        u = ca.SX.sym("u", m)
        smap = {s: x[i] for i, s in enumerate(states)}
        smap.update({s: u[i] for i, s in enumerate(inputs)})
        f = ca.vertcat(*[to_casadi(dynamics[i], smap) for i in range(n)]) if n else ca.SX(0, 1)
        self.name = name
        self.n, self.m = n, m
        self.rhs = ca.Function(casadi_name(f"{name}_rhs"), [x, u], [f])
        self._build_block()

    def _build_block(self) -> None:
        """The RK4 block ``(x, [u; h]) -> x(RK4_SUBSTEPS h)`` from :attr:`rhs` (CasADi only)."""
        name, n, m = casadi_name(self.name), self.n, self.m
        x = ca.SX.sym("x", n)
        u = ca.SX.sym("u", m)
        h = ca.SX.sym("h")
        k1 = self.rhs(x, u)
        k2 = self.rhs(x + h / 2 * k1, u)
        k3 = self.rhs(x + h / 2 * k2, u)
        k4 = self.rhs(x + h * k3, u)
        step = ca.Function(
            f"{name}_rk4", [x, ca.vertcat(u, h)], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)]
        )
        block = step.fold(RK4_SUBSTEPS)
        uh = ca.SX.sym("uh", m + 1)
        self._block = ca.Function(
            f"{name}_block", [x, uh], [block(x, ca.repmat(uh, 1, RK4_SUBSTEPS))]
        )
        self._run_block = BufferedFunction(self._block)

    def __getstate__(self) -> dict:
        # The block inlines RK4_SUBSTEPS steps (megabytes serialised, slower to load than to
        # rebuild): pickle the right-hand side only and rebuild the block from it.
        return {"name": self.name, "n": self.n, "m": self.m, "rhs": self.rhs}

    def __setstate__(self, state: dict) -> None:
        self.name, self.n, self.m, self.rhs = state["name"], state["n"], state["m"], state["rhs"]
        self._build_block()

    def __call__(self, x0: np.ndarray, u: np.ndarray, duration: float) -> np.ndarray:
        """State after running constant ``u`` for ``duration`` (>= 0) from ``x0``."""
        if not duration >= 0:  # negative or NaN
            raise ValueError(f"invalid segment duration {duration}")
        x = np.asarray(x0, dtype=float)
        if duration == 0:
            return x.copy()
        if not duration <= MAX_FLOW_BLOCKS * MAX_BLOCK_DURATION:
            raise LimitError(
                f"a segment of {duration:.6g} s on {self.name} is longer than the integrator's "
                f"limit of {MAX_FLOW_BLOCKS * MAX_BLOCK_DURATION:g} s ({MAX_FLOW_BLOCKS} blocks of "
                f"{MAX_BLOCK_DURATION:g} s)"
            )
        blocks = max(1, math.ceil(duration / MAX_BLOCK_DURATION))
        h = duration / (blocks * RK4_SUBSTEPS)
        uh = np.concatenate([np.asarray(u, dtype=float), [h]])
        for _ in range(blocks):
            x = self._run_block(x, uh)
        if not np.all(np.isfinite(x)):
            raise NumericalError(f"non-finite state {x.tolist()} while integrating a segment")
        return x
