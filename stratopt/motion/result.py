"""The outcome of a minimum-time motion solve, and its independent check.

A motion is a sequence of ramp segments (:class:`stratopt.plan.Segment` with ``u_end``): on each,
the inputs run linearly from ``u`` to ``u_end``. :func:`check_motion` re-simulates it with the
independent integrator (:class:`stratopt.simulate.HybridSimulator`: SciPy DOP853, NumPy model)
and measures what the problem asks: the end points, the hybrid checks, the rests at the ends, the
continuity of the inputs and the limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from stratopt.motion.problem import MotionProblem
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation, HybridSimulator

STATUS_CONVERGED = "converged"
STATUS_FAILED = "failed"
LIMIT_RTOL = 1e-6
"""Relative slack on the limits in :func:`check_motion` (IPOPT meets bounds to its tolerance)."""
WALL_CLOCK_KEYS = ("solve_time", "build_time", "wall_time")
"""Summary fields that are wall-clock measurements (they differ between identical runs)."""
REST_TOLERANCE = 1e-9
PATH_TOLERANCE = 1e-9
"""A path constraint below its lower bound by more than this on a dense sample is violated."""
"""Largest input at the two ends (and jump between segments) that counts as zero."""


@dataclass
class MotionCheck:
    """What :func:`check_motion` measured on a motion.

    Attributes
    ----------
    residuals : list of float
        Per goal, the Euclidean error of the re-simulated state in the goal's components.
    violations : list of str
        Hybrid-check failures, limit excesses, input jumps and a motion not at rest at an end.
    velocity_utilisation, acceleration_utilisation : float
        ``max_j max_t |u_j| / vmax_j`` and ``max_j max_t |u_j'| / amax_j`` (0 when unbounded).
    simulation : HybridSimulation
    """

    residuals: list[float]
    violations: list[str]
    velocity_utilisation: float
    acceleration_utilisation: float
    simulation: HybridSimulation
    path_minimum: dict[str, float] = field(default_factory=dict)
    """Per path constraint (by name), ``min (max_k q_k(x) - lower)`` over the dense samples."""
    path_excess: dict[int, float] = field(default_factory=dict)
    """Per violated path constraint (by index), how far below its lower bound it goes."""

    @property
    def residual(self) -> float:
        return max(self.residuals) if self.residuals else 0.0


def goal_indices(problem: MotionProblem, segments_per_phase: Sequence[int]) -> list[int]:
    """The boundary (number of segments done) at which each goal is reached."""
    ends = np.cumsum(segments_per_phase)
    return [int(ends[g.phase]) for g in problem.goals]


def check_motion(
    problem: MotionProblem,
    segments: Sequence[Segment],
    segments_per_phase: Sequence[int],
    samples_per_segment: int = 8,
) -> MotionCheck:
    """Re-simulate a motion and measure it against ``problem`` (module docstring).

    ``segments_per_phase[p]`` is the number of ramp segments of phase ``p``.
    """
    sim = HybridSimulator(problem.system).run(
        problem.x0, segments, check=True, samples_per_segment=samples_per_segment
    )
    nodes = goal_indices(problem, segments_per_phase)
    residuals = []
    for goal, node in zip(problem.goals, nodes, strict=True):
        x = sim.boundary_states[node]
        residuals.append(float(np.linalg.norm(x[list(goal.components)] - np.array(goal.values))))
    violations = list(sim.violations)
    path_minimum, path_excess = {}, {}
    if problem.path_constraints:
        states = np.vstack([xs for _, xs in sim.samples])
        for ci, c in enumerate(problem.path_constraints):
            value = _path_values(problem, c, states)
            worst = float(np.min(value)) if value.size else 0.0
            path_minimum[c.name] = worst
            if worst < -PATH_TOLERANCE:
                path_excess[ci] = -worst
                violations.append(
                    f"path constraint {c.name} violated between nodes (by {-worst:.3g})"
                )
    u0 = np.array([s.u for s in segments], dtype=float)
    u1 = np.array([s.final_inputs for s in segments], dtype=float)
    if np.max(np.abs(u0[0])) > REST_TOLERANCE or np.max(np.abs(u1[-1])) > REST_TOLERANCE:
        violations.append("the motion does not start and end at rest")
    jumps = np.max(np.abs(u0[1:] - u1[:-1]), axis=1) if len(segments) > 1 else np.zeros(0)
    if jumps.size and float(np.max(jumps)) > REST_TOLERANCE:
        k = int(np.argmax(jumps))
        violations.append(f"the inputs jump by {float(jumps[k]):.3g} at the end of segment {k}")
    speed = np.maximum(np.abs(u0), np.abs(u1))  # |u| is largest at a ramp's end
    rate = np.array([np.abs(s.input_rate) for s in segments])
    v_use = _utilisation(speed, problem.vmax)
    a_use = _utilisation(rate, problem.amax)
    if v_use > 1 + LIMIT_RTOL:
        violations.append(f"an input exceeds its velocity limit ({v_use:.6g} of it)")
    if a_use > 1 + LIMIT_RTOL:
        violations.append(f"an input exceeds its acceleration limit ({a_use:.6g} of it)")
    return MotionCheck(residuals, violations, v_use, a_use, sim, path_minimum, path_excess)


def _path_values(problem: MotionProblem, constraint, states: np.ndarray) -> np.ndarray:
    """``max_k q_k(x) - lower`` at the sample ``states`` (rows)."""
    from stratopt.systems.compile import to_numpy

    system = problem.system
    pieces = [system.substituted(q) for q in constraint.pieces]
    f = to_numpy(pieces, list(system.states))
    values = np.array(
        [np.broadcast_to(np.asarray(v, dtype=float), states.shape[:1]) for v in f(*states.T)]
    )
    return np.max(values, axis=0) - float(constraint.lower)


def _utilisation(values: np.ndarray, bound: np.ndarray) -> float:
    finite = np.isfinite(bound)
    if not np.any(finite) or values.size == 0:
        return 0.0
    return float(np.max(values[:, finite] / bound[finite]))


@dataclass
class MotionResult:
    """Outcome of a minimum-time motion solve (scipy style: ``status``, ``message``, ``success``).

    Attributes
    ----------
    status : {"converged", "failed"}
    message : str
    segments : list of Segment
        The motion (ramp segments) on success; the solver's last iterate otherwise (empty when
        nothing was solved).
    segments_per_phase : list of int
    duration : float
        ``sum_p T_p`` of ``segments``.
    phase_durations : list of float
    ipopt_status : str
    iterations : int
    solve_time, build_time, wall_time : float
    check : MotionCheck or None
        The independent re-simulation of ``segments`` (None when IPOPT failed).
    method : str
        Which discretisation produced it (``shooting``, ``collocation``).
    info : dict
        Sizes and settings (intervals, substeps, variables, constraints).
    """

    status: str
    message: str
    segments: list[Segment]
    segments_per_phase: list[int]
    duration: float
    phase_durations: list[float]
    ipopt_status: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    build_time: float = 0.0
    wall_time: float = 0.0
    check: MotionCheck | None = None
    ipopt_wall_time: float = 0.0
    """IPOPT's own wall time of every solve of the motion (``t_wall_total``; 0 when the method
    does not record it). Not in :meth:`summary` (a wall-clock number)."""
    ipopt_proc_time: float = 0.0
    """The same for IPOPT's own process time (``t_proc_total``)."""
    method: str = "shooting"
    info: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == STATUS_CONVERGED

    def summary(self, include_times: bool = True) -> dict:
        """JSON data of the result (no segments); without the wall-clock fields
        (:data:`WALL_CLOCK_KEYS`) unless ``include_times``, so that files written from it are the
        same bytes for the same motion."""
        out = {
            "status": self.status,
            "message": self.message,
            "method": self.method,
            "duration": self.duration,
            "phases": len(self.phase_durations),
            "segments": len(self.segments),
            "ipopt_status": self.ipopt_status,
            "iterations": self.iterations,
            "solve_time": self.solve_time,
            "build_time": self.build_time,
            "wall_time": self.wall_time,
            **self.info,
        }
        if not include_times:
            for key in WALL_CLOCK_KEYS:
                out.pop(key, None)
        if self.check is not None:
            out.update(
                residual=self.check.residual,
                violations=list(self.check.violations),
                velocity_utilisation=self.check.velocity_utilisation,
                acceleration_utilisation=self.check.acceleration_utilisation,
            )
        return out
