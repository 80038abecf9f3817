"""DOP853 with each step compiled: the verification integrator of :class:`HybridSimulator`.

The method is SciPy's DOP853 (Dormand-Prince 8(5,3), Hairer, Norsett and Wanner, *Solving
Ordinary Differential Equations I*, section II.10), with SciPy's tableau read from SciPy's own
``dop853_coefficients`` module (:mod:`stratopt._dop853`), SciPy's initial step
(``select_initial_step``) and SciPy's dense-output class; only where the arithmetic runs differs.
SciPy evaluates the twelve stages of a step one Python call of the right-hand side at a time, with
NumPy on arrays of a few entries, and the Python overhead is most of the cost (about 100
microseconds a step, of which the right-hand side is about 15 %). Here one CasADi function per
stratum computes a whole step from ``(y, f(y), t, h, u0, du/dt)``:

* the stages ``K_s = f(t + c_s h, y + h sum_j a_sj K_j)``, ``s = 1..11`` (``K_0 = f(y)``, first
  same as last), the 8th-order solution ``y_new = y + h sum_s b_s K_s`` and ``K_12 = f(y_new)``;
* the error norm of the step, ``|h| e5^2 / sqrt(n (e5^2 + 0.01 e3^2))`` with ``e_k`` the RMS norms
  of ``sum_s E_k,s K_s`` scaled by ``atol + rtol max(|y|, |y_new|)`` (Hairer's combination of the
  5th- and 3rd-order estimates);
* when samples are asked for, the three extra stages and the seven coefficient rows ``F`` of the
  7th-degree continuous extension, given to SciPy's ``Dop853DenseOutput``.

The step-size controller runs in Python on floats and is the standard one: accept when the error
norm is below 1 and grow ``h`` by ``min(10, 0.9 err^(-1/8))`` (at most 1 after a rejection), else
shrink it by ``max(0.2, 0.9 err^(-1/8))``; steps are clipped to the segment's end. The right-hand
side is the stratum's dynamics from the model's SymPy expressions through ``sympy.lambdify`` with
CasADi's functions: neither the planner's RK4 nor its CasADi code generator
(:func:`stratopt.systems.compile.to_casadi`). A model that ``lambdify`` cannot write for CasADi
(``Piecewise``) has no compiled stepper and the simulation runs SciPy's DOP853.

The same method, tableau, tolerances and controller as SciPy's give the same steps up to the
rounding of the stage sums: on the committed plans the boundary states agree with SciPy's DOP853
to about 1e-15 relative (:func:`stratopt.simulate.integrator_agreement`,
``benchmarks/check_committed_plans.py --integrator``).
"""

from __future__ import annotations

import math
import sys
import weakref
from collections.abc import Callable

import casadi as ca
import numpy as np
import sympy as sp

from stratopt._dop853 import DOP853
from stratopt.systems.strata import StratifiedSystem

SAFETY = 0.9
"""Step-size controller: safety factor on the optimal step."""
MIN_FACTOR = 0.2
"""Smallest factor by which a rejected step shrinks."""
MAX_FACTOR = 10.0
"""Largest factor by which an accepted step grows."""
ERROR_EXPONENT = -1.0 / 8.0
"""``-1 / (q + 1)`` with ``q = 7`` the order of DOP853's error estimator."""
ORDER = 8
"""Order of the method (SciPy's ``select_initial_step`` needs the error estimator's order 7)."""
ERROR_ESTIMATOR_ORDER = 7
INITIAL_NORM_FLOOR = 1e-5
"""Initial step: below this scaled norm of the state or the rate, the trial step is 1e-6."""
INITIAL_TRIAL_STEP = 1e-6
INITIAL_STEP_FRACTION = 0.01
"""Initial step: the trial step is this fraction of ``|y0| / |f0|`` (scaled norms)."""
INITIAL_FLAT = 1e-15
"""Initial step: rates and their change below this mean a flat start (step max(1e-6, h0/1000))."""
THIRD_ORDER_WEIGHT = 0.01
"""Weight of the 3rd-order estimate in the combined error norm."""
MIN_STEP_ULPS = 10
"""A step shorter than this many ulps of ``t`` fails (the step size became too small)."""
_TABLEAU = sys.modules[DOP853.__module__.rsplit(".", 1)[0] + ".dop853_coefficients"]


class CompiledStepError(RuntimeError):
    """The compiled integration cannot go on (a non-finite value, a step too small, too many
    steps): the caller integrates the plan with SciPy's DOP853 instead, which reports it."""


CASADI_NAMES = {"abs": ca.fabs, "Abs": ca.fabs}
"""Names SymPy's printer writes that CasADi's module lacks: ``Abs`` is printed as Python's
``abs``, which CasADi 3.8's SX supports but 3.6.1 (the lowest CasADi allowed) does not: it raised
``TypeError`` and the model fell back to SciPy's DOP853)."""


def _lambdified_rhs(system: StratifiedSystem, stratum: str) -> Callable | None:
    """``(x SX, u SX) -> SX`` of the stratum's dynamics through ``sympy.lambdify`` with CasADi's
    functions, or None when the expressions use something CasADi has no function for."""
    dyn = [system.substituted(e) for e in system.strata[stratum].dynamics]
    if any(e.has(sp.Piecewise) for e in dyn):
        return None
    symbols = list(system.states) + list(system.inputs)
    try:
        fn = sp.lambdify(symbols, dyn, modules=[CASADI_NAMES, ca])
        x = ca.SX.sym("x", system.n)
        u = ca.SX.sym("u", len(system.inputs))
        out = fn(*[x[i] for i in range(system.n)], *[u[j] for j in range(u.numel())])
        ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in out])
    except (TypeError, NameError, AttributeError, NotImplementedError, RuntimeError):
        return None

    def rhs(xs: ca.SX, us: ca.SX) -> ca.SX:
        vals = fn(*[xs[i] for i in range(system.n)], *[us[j] for j in range(us.numel())])
        return ca.vertcat(*[v if isinstance(v, ca.SX) else ca.SX(float(v)) for v in vals])

    return rhs


class _Buffered:
    """A CasADi function of one dense vector to one dense vector, evaluated through
    :meth:`casadi.Function.buffer` on this object's own arrays: ``arg`` is read, ``res`` written
    (no conversion, no copy; copy what must survive the next call)."""

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.arg = np.zeros(function.nnz_in(0))
        self.res = np.zeros(function.nnz_out(0))
        self._buffer, self._evaluate = function.buffer()
        self._buffer.set_arg(0, memoryview(self.arg))
        self._buffer.set_res(0, memoryview(self.res))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        self.arg[:] = v
        self._evaluate()
        return self.res


class StratumStepper:
    """The compiled DOP853 step of one stratum (module docstring).

    ``step(v)`` and ``dense(v)`` take ``v = (y, f0, t, h, u0, rate)`` (n, n, 1, 1, m, m) and
    return ``(y_new, f_new, err)`` and ``(y_new, f_new, err, F)`` (F row-major, 7 x n).
    """

    def __init__(self, rhs: Callable, n: int, m: int, rtol: float, atol: float) -> None:
        self.n, self.m = n, m
        v = ca.SX.sym("v", 2 * n + 2 + 2 * m)
        y, f0 = v[0:n], v[n : 2 * n]
        t, h = v[2 * n], v[2 * n + 1]
        u0, rate = v[2 * n + 2 : 2 * n + 2 + m], v[2 * n + 2 + m :]
        A, B, C = _TABLEAU.A, _TABLEAU.B, _TABLEAU.C
        stages = _TABLEAU.N_STAGES

        def f(tau, x):
            return rhs(x, u0 + tau * rate)

        K = [f0]
        for s in range(1, stages):
            dy = sum((A[s, j] * K[j] for j in range(s) if A[s, j] != 0.0), ca.SX.zeros(n))
            K.append(f(t + C[s] * h, y + dy * h))
        y_new = y + h * sum((B[j] * K[j] for j in range(stages) if B[j] != 0.0), ca.SX.zeros(n))
        f_new = f(t + h, y_new)
        K.append(f_new)
        scale = atol + ca.fmax(ca.fabs(y), ca.fabs(y_new)) * rtol
        e5 = sum(_TABLEAU.E5[j] * K[j] for j in range(len(K)) if _TABLEAU.E5[j] != 0.0)
        e3 = sum(_TABLEAU.E3[j] * K[j] for j in range(len(K)) if _TABLEAU.E3[j] != 0.0)
        e5n = ca.sumsqr(e5 / scale)
        e3n = ca.sumsqr(e3 / scale)
        denom = e5n + THIRD_ORDER_WEIGHT * e3n
        err = ca.if_else(denom > 0, ca.fabs(h) * e5n / ca.sqrt(denom * n), 0.0)
        self.step = _Buffered(ca.Function("dop853_step", [v], [ca.vertcat(y_new, f_new, err)]))
        # the continuous extension: three more stages and the coefficient rows F
        for s in range(stages + 1, _TABLEAU.N_STAGES_EXTENDED):
            dy = sum((A[s, j] * K[j] for j in range(s) if A[s, j] != 0.0), ca.SX.zeros(n))
            K.append(f(t + C[s] * h, y + dy * h))
        delta = y_new - y
        rows = [delta, h * f0 - delta, 2 * delta - h * (f_new + f0)]
        D = _TABLEAU.D
        for r in range(D.shape[0]):
            rows.append(h * sum(D[r, j] * K[j] for j in range(len(K)) if D[r, j] != 0.0))
        self.dense = _Buffered(
            ca.Function("dop853_dense", [v], [ca.vertcat(y_new, f_new, err, *rows)])
        )
        # the initial step (Hairer et al., section II.4, as SciPy's select_initial_step): with
        # the RMS norms d0 = |y0 / sc|, d1 = |f0 / sc|, sc = atol + rtol |y0|, a trial step
        # h0 = 0.01 d0 / d1 (1e-6 when either is below 1e-5), at most the interval L = h;
        # d2 = |(f(y0 + h0 f0) - f0) / sc| / h0; h1 = (0.01 / max(d1, d2))^(1/8) (or
        # max(1e-6, 1e-3 h0) when both are below 1e-15); the step is min(100 h0, h1, L)
        f_start = f(t, y)
        sc = atol + ca.fabs(y) * rtol
        root_n = math.sqrt(n)
        d0 = ca.norm_2(y / sc) / root_n
        d1 = ca.norm_2(f_start / sc) / root_n
        h0 = ca.if_else(
            ca.logic_or(d0 < INITIAL_NORM_FLOOR, d1 < INITIAL_NORM_FLOOR),
            INITIAL_TRIAL_STEP,
            INITIAL_STEP_FRACTION * d0 / d1,
        )
        h0 = ca.fmin(h0, h)
        f1 = f(t + h0, y + h0 * f_start)
        d2 = ca.norm_2((f1 - f_start) / sc) / root_n / h0
        h1 = ca.if_else(
            ca.logic_and(d1 <= INITIAL_FLAT, d2 <= INITIAL_FLAT),
            ca.fmax(INITIAL_TRIAL_STEP, h0 * 1e-3),
            (INITIAL_STEP_FRACTION / ca.fmax(d1, d2)) ** (1.0 / (ERROR_ESTIMATOR_ORDER + 1)),
        )
        h_init = ca.fmin(ca.fmin(100 * h0, h1), h)
        self.start = _Buffered(ca.Function("dop853_start", [v], [ca.vertcat(f_start, h_init)]))
        # the start and the first trial step in one call: at t = 0 the first trial step is
        # h_init itself (h_init <= the interval, so no clipping), from (y0, f(y0)); the same
        # expressions as start() then step() / dense() at (y0, f_start, 0, h_init)
        first = ca.vertcat(y, f_start, ca.SX(0.0), h_init, u0, rate)
        for name in ("step", "dense"):
            fn = getattr(self, name).function
            setattr(
                self,
                f"first_{name}",
                _Buffered(
                    ca.Function(
                        f"dop853_first_{name}", [v], [ca.vertcat(f_start, h_init, fn(first))]
                    )
                ),
            )


class CompiledDop853:
    """DOP853 integrations of a system's strata with compiled steps (module docstring).

    Parameters
    ----------
    system : StratifiedSystem
    rtol, atol : float

    Each stratum's step is built on its first use (:meth:`stepper`).
    """

    def __init__(self, system: StratifiedSystem, rtol: float, atol: float) -> None:
        self.system = system
        self.n, self.m = system.n, len(system.inputs)
        self.rtol, self.atol = float(rtol), float(atol)
        self._steppers: dict[str, StratumStepper | None] = {}

    def stepper(self, stratum: str) -> StratumStepper:
        """The compiled step of ``stratum``, built on its first use (a plan visits a few of a
        model's strata: a manipulation model has dozens).

        Raises
        ------
        CompiledStepError
            The stratum's dynamics have no CasADi form.
        """
        if stratum not in self._steppers:
            rhs = _lambdified_rhs(self.system, stratum)
            self._steppers[stratum] = (
                None if rhs is None else StratumStepper(rhs, self.n, self.m, self.rtol, self.atol)
            )
        st = self._steppers[stratum]
        if st is None:
            raise CompiledStepError(f"stratum {stratum}: no CasADi form of its dynamics")
        return st

    def integrate(
        self,
        stratum: str,
        y0: np.ndarray,
        duration: float,
        u0: np.ndarray,
        rate: np.ndarray,
        t_eval: np.ndarray | None,
        max_steps: int,
        samples: bool = True,
    ) -> tuple[np.ndarray, np.ndarray | None, list | None]:
        """``y' = f_S(y, u0 + tau rate)`` from ``y(0) = y0`` to ``tau = duration > 0``.

        Returns the end state, the states at ``t_eval`` (sorted in ``[0, duration]``; None when
        ``t_eval`` is None) and, with ``t_eval``, ``(ends, poly)``: every step's ``t_new`` and
        its continuous extension for :func:`interpolate`. With ``samples`` False the states at
        ``t_eval`` are not evaluated (None; the caller evaluates them later, e.g. for a whole
        plan at once with :func:`interpolate_many`), the dense output is still kept.

        Raises
        ------
        CompiledStepError
            A non-finite value, a step below :data:`MIN_STEP_ULPS` ulps, more than
            ``max_steps`` steps.
        """
        st = self.stepper(stratum)
        n, m = self.n, self.m
        dense = t_eval is not None
        fn = st.dense if dense else st.step
        first = st.first_dense if dense else st.first_step
        v = first.arg
        v[:n] = y0
        v[n : 2 * n] = 0.0
        v[2 * n] = 0.0
        v[2 * n + 1] = duration
        v[2 * n + 2 : 2 * n + 2 + m] = u0
        v[2 * n + 2 + m :] = rate
        first._evaluate()  # (f(y0), h_init) and the first trial step
        f, h_abs = first.res[:n].copy(), float(first.res[n])
        pending = first.res[n + 1 :]  # the step at (y0, f(y0), 0, h_init), unless clipped
        a, r, evaluate = fn.arg, fn.res, fn._evaluate
        a[2 * n + 2 :] = v[2 * n + 2 :]
        if not (np.isfinite(f).all() and math.isfinite(h_abs) and h_abs > 0.0):
            raise CompiledStepError("non-finite rate or initial step")
        # the step's (y, f) stay in the argument buffer: an accepted step copies its (y_new,
        # f_new) there in one assignment
        a[:n] = y0
        a[n : 2 * n] = f
        n2 = 2 * n
        t, t_bound = 0.0, float(duration)
        t_olds: list[float] = []
        hs: list[float] = []
        y_olds: list[np.ndarray] = []
        Fs: list[np.ndarray] = []
        taken = 0
        y_old = a[:n].copy()
        while t < t_bound:
            taken += 1
            if taken > max_steps:
                raise CompiledStepError("too many steps")
            min_step = MIN_STEP_ULPS * abs(math.nextafter(t, math.inf) - t)
            if h_abs < min_step:
                h_abs = min_step
            rejected = False
            while True:
                if h_abs < min_step:
                    raise CompiledStepError("step size too small")
                t_new = t + h_abs
                if t_new > t_bound:
                    t_new = t_bound
                h = t_new - t
                h_abs = abs(h)
                a[n2] = t
                a[n2 + 1] = h
                if pending is not None and t == 0.0 and h == float(first.res[n]):
                    r[:] = pending  # the first trial step, computed with the start
                else:
                    evaluate()
                pending = None
                err = float(r[n2])
                if not math.isfinite(err):
                    raise CompiledStepError("non-finite error estimate")
                if err < 1.0:
                    factor = (
                        MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**ERROR_EXPONENT)
                    )
                    if rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    break
                h_abs *= max(MIN_FACTOR, SAFETY * err**ERROR_EXPONENT)
                rejected = True
            y_old = a[:n].copy()
            if dense:
                t_olds.append(t)
                hs.append(h)
                y_olds.append(y_old)
                Fs.append(r[n2 + 1 :].copy())
            a[:n2] = r[:n2]
            t = t_new
        # the end sample is the last step's interpolant at s = 1: y_old + (y_new - y_old)
        y = a[:n]
        end = y_old + (y - y_old)
        if not np.isfinite(end).all():
            raise CompiledStepError("non-finite state")
        if not dense:
            return end, None, None
        poly = (
            np.array(t_olds),
            np.array(hs),
            np.array(y_olds),
            np.array(Fs).reshape(taken, -1, n),
        )
        ends = poly[0] + poly[1]
        ends[-1] = t_bound
        return end, interpolate(poly, ends, t_eval) if samples else None, (ends, poly)


def interpolate(
    poly: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    ends: np.ndarray,
    tau: np.ndarray,
) -> np.ndarray:
    """States ``(len(tau), n)`` of DOP853's continuous extension at the times ``tau``.

    ``poly = (t_old, h, y_old, F)`` of every step (``F`` of shape (steps, 7, n)); ``tau`` is
    evaluated on the first step that reaches it (``tau <= t_new``, clipped to the last), with
    ``s = (tau - t_old) / h`` and the nested form ``y_old + s (F_0 + (1 - s) (F_1 + s (F_2 +
    ...)))``: per sample the operations of SciPy's ``Dop853DenseOutput``, in its order.
    """
    t_old, h, y_old, F = poly
    owner = np.minimum(np.searchsorted(ends, tau, side="left"), t_old.size - 1)
    return _evaluate(t_old, h, y_old, F, owner, tau)


def _evaluate(
    t_old: np.ndarray,
    h: np.ndarray,
    y_old: np.ndarray,
    F: np.ndarray,
    owner: np.ndarray,
    tau: np.ndarray,
) -> np.ndarray:
    """The dense-output polynomial of step ``owner[j]`` at ``tau[j]``, for every ``j``: with
    ``s = (tau - t_old) / h``, ``y_old + s (F_0 + (1 - s) (F_1 + s (F_2 + ...)))``, evaluated
    innermost first (the operations of SciPy's ``Dop853DenseOutput``, in its order)."""
    x = ((tau - t_old[owner]) / h[owner])[:, None]
    one_minus_x = 1 - x
    k = F.shape[1]
    # coefficient by coefficient into one buffer (gathering F[owner] whole, a (samples, k, n)
    # temporary, took twice as long); the first term is F_{k-1} itself (0 + F_{k-1} exactly)
    y = np.take(F[:, k - 1], owner, axis=0)
    y *= x
    term = np.empty_like(y)
    for i in range(k - 2, -1, -1):
        np.take(F[:, i], owner, axis=0, out=term)
        y += term
        if (k - 1 - i) % 2 == 0:
            y *= x
        else:
            y *= one_minus_x
    np.take(y_old, owner, axis=0, out=term)
    y += term
    return y


def interpolate_many(
    items: list[
        tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray, np.ndarray]
    ],
) -> list[np.ndarray]:
    """:func:`interpolate` of several integrations at once: ``items`` are ``(poly, ends, tau)``
    per integration, the result the list of their states. Every sample is computed by the same
    operations in the same order as :func:`interpolate` computes it (bit for bit the same
    values), the arithmetic of all samples in one pass of NumPy operations."""
    if not items:
        return []
    owners, offset = [], 0
    for (t_old, _h, _y, _F), ends, tau in items:
        owners.append(np.minimum(np.searchsorted(ends, tau, side="left"), t_old.size - 1) + offset)
        offset += t_old.size
    t_old = np.concatenate([it[0][0] for it in items])
    h = np.concatenate([it[0][1] for it in items])
    y_old = np.concatenate([it[0][2] for it in items])
    F = np.concatenate([it[0][3] for it in items])
    tau = np.concatenate([it[2] for it in items])
    y = _evaluate(t_old, h, y_old, F, np.concatenate(owners), tau)
    cuts = np.cumsum([it[2].size for it in items])[:-1]
    return np.split(y, cuts)


_CACHE: weakref.WeakKeyDictionary[StratifiedSystem, dict] = weakref.WeakKeyDictionary()


def compiled_for(system: StratifiedSystem, rtol: float, atol: float) -> CompiledDop853 | None:
    """The compiled integrator of ``system`` (one per system and tolerances, its strata's steps
    built as they are used), or None when the first stratum's dynamics have no CasADi form."""
    per_system = _CACHE.setdefault(system, {})
    key = (float(rtol), float(atol))
    if key not in per_system:
        compiled = CompiledDop853(system, rtol, atol)
        try:
            compiled.stepper(next(iter(system.strata)))
        except CompiledStepError:
            compiled = None
        per_system[key] = compiled
    return per_system[key]
