"""The Lafferriere-Sussmann planner (MATH.md section 4; the paper's section 2).

One LS step from x toward a goal q:

1. choose P. Hall elements ``B_i`` whose real fields span the required space at x (R^n, or the
   tangent space of the bottom stratum) -- the *extended system* ``x' = sum_i v_i B_i(x)``;
2. fictitious inputs along the straight line ``gamma(t) = x + t (q - x)``, ``t in [0, 1]``:
   ``v(t) = B(gamma(t))^+ gamma'(t)`` (pseudo-inverse; the chosen fields are independent);
3. integrate the formal ODE ``h' = M(h)^-1 v`` in backward P. Hall coordinates to ``h(1)``;
4. synthesise a word of generator flows whose backward coordinates equal ``h(1)`` in the free
   nilpotent group ``G_k^m`` (exact);
5. apply the word to the real system (the caller's *executor*; for stratified systems this inserts
   the moving-off flows).

For a system nilpotent of step <= k one step is exact; otherwise the step is repeated from the reached
point until the error is under the tolerance (:meth:`LafferriereSussmann.solve`).

:class:`ForwardHallLS` is the same planner with step 3 in FORWARD P. Hall coordinates
(``S = e^{h~_1 B_1} ... e^{h~_s B_s}``, the paper's section 5, step 1: the palm motion of finger
relocation).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stratopt.errors import ModelError, NotControllableError, NumericalError
from stratopt.lie import (
    FormalODE,
    TensorAlgebra,
    backward_from_group,
    group_from_forward,
    synthesize_word,
)
from stratopt.lie.formal_ode import FormalODESolution
from stratopt.lie.synthesis import reducer_from_kernel
from stratopt.plan import Segment
from stratopt.stopping import check_stop
from stratopt.systems.driftless import DriftlessSystem, numerical_rank

DIVERGENCE_FACTOR = 20.0
"""An iteration whose error exceeds this multiple of the initial error stops the iteration (as
diverged). The committed plans' points grow at most 2.1 times their initial error before they
converge (trailer_far's first point); the car at order 6 ran a word of 1760 s of flows after an
iteration that had grown the error 30 times (it was 1e3)."""
WANDERING_ITERATIONS = 4
"""Iterations in a row whose error stays above the initial error that stop the iteration as
diverged: LS converges locally, and an iteration that wanders away from the goal runs ever longer
words (the car at order 6: 16 more iterations of about 2000 s of flows each, all discarded, before
the limit). The committed plans' converged points recover after at most 3 such iterations
(trailer_far's first point)."""
MAX_SEGMENT_DURATION = 100.0
"""Longest generator flow (seconds at unit input) one LS step may run. The bundled plans' longest
segment is 3.5 s; a word letter of 1e12 s (a waypoint at x = 1e12) or 8e4 s (the pseudo-inverse
near a rank drop on the line to the goal) would keep the planner's RK4 integrator busy for hours
(0.5 ms per 0.5 s block), so such a step is not executed: the iteration stops as diverged, and the
segmenter may bisect the sub-segment (``planner.bisection``)."""

Word = list[tuple[int, float]]


@dataclass
class Execution:
    """What an executor did with a word: the physical segments and the state reached."""

    segments: list[Segment]
    final: np.ndarray


class Executor(Protocol):
    """Runs a word of generator flows on the real (possibly stratified) system."""

    def execute(self, x: np.ndarray, word: Word) -> Execution: ...


@dataclass
class LSStep:
    """One LS step: the extended system used, the Hall coordinates and the word."""

    elements: list[int]
    h: np.ndarray
    word: Word
    ode_nodes: int
    ode_error: float
    ode_converged: bool = True
    """Whether the formal ODE's error estimate met its tolerance (:class:`FormalODESolution`)."""


@dataclass
class LSResult:
    """Result of iterating LS steps toward one goal.

    ``status`` is ``"converged"``, ``"max_iterations"``, ``"diverged"``, ``"ode_not_converged"``
    (a step's formal ODE missed its tolerance; that step is not executed) or ``"stalled"`` (a step
    whose word the executor ran as no segment and no motion at all, e.g. every letter shorter than
    the gait's ``min_segment_duration``: the next step would be the same); ``errors[0]`` is the
    initial distance and ``errors[i]`` the distance after iteration i. On failure the segments are
    cut back to the iteration with the smallest error (``best_iteration``).
    """

    status: str
    message: str
    final: np.ndarray
    segments: list[Segment]
    errors: list[float]
    steps: list[LSStep] = field(default_factory=list)
    best_iteration: int = 0

    @property
    def success(self) -> bool:
        return self.status == "converged"


class LafferriereSussmann:
    """LS planner on a driftless system with P. Hall coordinates of order ``order``.

    Parameters
    ----------
    system : DriftlessSystem
        The generators (for a stratified problem: the bottom stratified system).
    order : int
        Order k of the free nilpotent approximation.
    elements : sequence of str, optional
        Hall element names (``"[1,2]"``) forming the extended system; chosen at each point if None.
    required_space : callable x -> ndarray (n, r), optional
        Orthonormal basis of the space to span at x (the bottom stratum's tangent space); R^n if None.
    reduce_kernel : bool
        Synthesise words modulo the brackets whose real fields vanish identically (the graded part
        of the kernel of the free Lie algebra onto the system's fields). Exactness is unchanged;
        commutators of commuting fields (wasted motion) are skipped.
    """

    def __init__(
        self,
        system: DriftlessSystem,
        order: int,
        elements: Sequence[str] | None = None,
        required_space: Callable[[np.ndarray], np.ndarray] | None = None,
        reduce_kernel: bool = True,
    ):
        if order < 1:
            raise ValueError(f"order must be >= 1, got {order}")
        self.system = system
        self.order = order
        self.basis = system.hall_basis(order)
        self.ode: FormalODE = system.formal_ode(order, "backward")
        self.required_space = required_space
        self._fixed: list[int] | None = None
        if elements is not None:
            try:
                self._fixed = [self.basis.index_of_name(e) for e in elements]
            except ValueError as exc:  # a name outside the basis is bad input (exit 2)
                raise ModelError(
                    f"planner.elements: {exc}; the basis of order {order} has "
                    f"{', '.join(self.basis.names())}"
                ) from exc
        self.system.bracket_fields(order)
        self._reduce = (
            reducer_from_kernel(self.basis, system.kernel_bases(order)) if reduce_kernel else None
        )

    def elements_at(self, x: np.ndarray) -> list[int]:
        """Indices of the Hall elements of the extended system used at x."""
        space = self.required_space(x) if self.required_space else None
        if self._fixed is None:
            return self.system.choose_elements(x, self.order, space)
        values = self.system.evaluate_fields(x, self.order, self._fixed)
        required = self.system.n if space is None else space.shape[1]
        rank = numerical_rank(values)
        if rank < required:
            raise NotControllableError(
                f"the configured elements {[self.basis[i].name for i in self._fixed]} span rank "
                f"{rank} of {required} at x = {np.round(x, 6).tolist()}",
                rank,
                required,
                [],
            )
        return self._fixed

    def step(self, x: np.ndarray, goal: np.ndarray) -> LSStep:
        """Hall coordinates and word of one LS step from x toward ``goal``."""
        x = np.asarray(x, dtype=float)
        goal = np.asarray(goal, dtype=float)
        idx = self.elements_at(x)
        fmat = self.system.field_matrix_function(self.order, idx)
        delta = goal - x
        n, r, s = self.system.n, len(idx), len(self.basis)
        mapped: dict[int, object] = {}

        def v_of_t(ts: np.ndarray) -> np.ndarray:
            ts = np.asarray(ts, dtype=float)
            count = ts.size
            if count not in mapped:
                mapped[count] = fmat.map(count)
            pts = x[:, None] + delta[:, None] * ts[None, :]
            mats = np.array(mapped[count](pts)).reshape(n, count, r).transpose(1, 0, 2)
            if not np.all(np.isfinite(mats)):
                bad = int(np.nonzero(~np.all(np.isfinite(mats), axis=(1, 2)))[0][0])
                self.system.check_values(mats[bad], pts[:, bad], self.order, idx)
            coeffs = np.linalg.pinv(mats) @ delta
            v = np.zeros((s, count))
            v[idx, :] = coeffs.T
            return v

        sol = self.ode.integrate(v_of_t, 1.0)
        if not np.all(np.isfinite(sol.h_final)):
            raise NumericalError("the formal ODE gave non-finite Hall coordinates")
        word = synthesize_word(self.basis, sol.h_final, reduce=self._reduce)
        return LSStep(idx, sol.h_final, word, sol.nodes, sol.error_estimate, sol.converged)

    def solve(
        self,
        x0: np.ndarray,
        goal: np.ndarray,
        executor: Executor,
        tolerance: float,
        max_iterations: int,
        *,
        distance: Callable[[np.ndarray, np.ndarray], float] | None = None,
        progress: Callable[[int, float], None] | None = None,
    ) -> LSResult:
        """Iterate LS steps from ``x0`` until ``distance(x, goal) <= tolerance``."""
        dist = distance or (lambda a, b: float(np.linalg.norm(a - b)))
        x = np.asarray(x0, dtype=float).copy()
        goal = np.asarray(goal, dtype=float)
        errors = [dist(x, goal)]
        per_iteration: list[list[Segment]] = []
        steps: list[LSStep] = []
        states = [x.copy()]
        status = "max_iterations"
        reason = ""
        above = 0  # iterations in a row with an error above the initial one
        for it in range(max_iterations):
            check_stop()
            if errors[-1] <= tolerance:
                status = "converged"
                break
            try:
                step = self.step(x, goal)
            except NumericalError as exc:  # overflow on the line to a far goal
                status = "diverged"
                reason = f"LS step {it + 1}: {exc}; "
                break
            if not step.ode_converged:
                # LS feeds the formal ODE smooth inputs, so this means the inputs v(t) are not
                # smooth on the segment (the fields lose rank between x and the goal): the Hall
                # coordinates are unreliable and the step is not executed.
                status = "ode_not_converged"
                steps.append(step)
                break
            longest = max((abs(t) for _, t in step.word), default=0.0)
            if not longest <= MAX_SEGMENT_DURATION:  # also NaN
                status = "diverged"
                reason = (
                    f"LS step {it + 1} would run a segment of {longest:.3g} s (limit "
                    f"{MAX_SEGMENT_DURATION:g} s: the goal is too far for one step or the fields "
                    f"nearly lose rank on the line to it); "
                )
                break
            exe = executor.execute(x, step.word)
            if not exe.segments and np.array_equal(exe.final, x):
                status = "stalled"  # nothing ran: the next step would be this one again
                break
            x = exe.final
            steps.append(step)
            per_iteration.append(exe.segments)
            states.append(x.copy())
            errors.append(dist(x, goal))
            if progress:
                progress(it + 1, errors[-1])
            if errors[-1] > DIVERGENCE_FACTOR * max(errors[0], tolerance):
                status = "diverged"
                break
            above = above + 1 if errors[-1] > errors[0] else 0
            if above >= WANDERING_ITERATIONS and errors[-1] > tolerance:
                status = "diverged"
                reason = (
                    f"the error stayed above the initial {errors[0]:.3g} for {above} LS "
                    f"iterations in a row; "
                )
                break
        else:
            if errors[-1] <= tolerance:
                status = "converged"
        best = int(np.argmin(errors))
        if status == "converged":
            best = len(errors) - 1
            message = f"reached the goal to {errors[-1]:.3g} in {len(steps)} LS iteration(s)"
        elif status == "ode_not_converged":
            message = (
                f"the formal ODE did not converge on LS step {len(steps)} (error estimate "
                f"{steps[-1].ode_error:.3g} at {steps[-1].ode_nodes} nodes): the fields lose rank "
                f"or vary too fast between x = {np.round(x, 6).tolist()} and the goal; best error "
                f"{errors[best]:.3g} after iteration {best} (tolerance {tolerance:.3g})"
            )
        else:
            message = reason + (
                f"{status.replace('_', ' ')}: best error {errors[best]:.3g} after iteration {best} "
                f"of {len(steps)} (tolerance {tolerance:.3g})"
            )
            if status == "stalled":
                message += "; the next LS word has no letter the gait runs (all too short)"
        segments = [seg for segs in per_iteration[:best] for seg in segs]
        return LSResult(status, message, states[best], segments, errors, steps, best)


class _ForwardCoordinatesODE:
    """The formal ODE in forward P. Hall coordinates, returning backward coordinates of ``S(T)``.

    ``integrate`` solves ``h~' = M~(h~)^-1 v`` (forward kind) and converts
    ``S = e^{h~_1 B_1} ... e^{h~_s B_s}`` to the backward coordinates LS synthesises a word from;
    the forward coordinates of the last call are kept in ``last_forward``.
    """

    def __init__(self, basis) -> None:
        self.basis = basis
        self.forward = FormalODE(basis, "forward")
        self.algebra = TensorAlgebra(basis.m, basis.k)
        self.last_forward: np.ndarray | None = None

    def integrate(self, v_of_t, T: float = 1.0, **kwargs) -> FormalODESolution:
        sol = self.forward.integrate(v_of_t, T, **kwargs)
        self.last_forward = sol.h_final.copy()
        group = group_from_forward(self.algebra, self.basis, sol.h_final)
        h_back = backward_from_group(self.algebra, self.basis, group)
        return FormalODESolution(h_back, sol.nodes, sol.error_estimate, sol.converged)


class ForwardHallLS(LafferriereSussmann):
    """Lafferriere-Sussmann with the formal ODE solved in forward P. Hall coordinates.

    Identical to :class:`~stratopt.planning.ls.LafferriereSussmann` except for step 3: the
    coordinates of the second kind are the forward ones, ``S = e^{h~_1 B_1} ... e^{h~_s B_s}``;
    ``forward_coordinates[i]`` holds ``h~(1)`` of LS iteration i.
    """

    def __init__(self, system: DriftlessSystem, order: int, **kwargs) -> None:
        super().__init__(system, order, **kwargs)
        self.ode = _ForwardCoordinatesODE(self.basis)
        self.forward_coordinates: list[np.ndarray] = []

    def step(self, x, goal):
        out = super().step(x, goal)
        self.forward_coordinates.append(self.ode.last_forward.copy())
        return out
