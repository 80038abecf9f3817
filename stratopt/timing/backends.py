"""Retiming back ends: the interface, TOPPRA behind it, and the exact closed form.

A back end turns one :class:`~stratopt.timing.geometry.LineProblem` (move a distance ``L`` with
``sigma' <= V``, ``|sigma''| <= A``, at rest at both ends) into a time-optimal
:class:`~stratopt.timing.profiles.PathProfile`. TOPPRA's README says its Python API may be dropped,
so nothing outside this module imports ``toppra``; another solver is one more subclass of
:class:`RetimingBackend`.

:class:`ToppraBackend` poses the segment as a TOPPRA path of dimension ``d`` = number of limited
quantities: ``q_k(s) = c_k s``, ``s in [0, 1]``, where ``c_k`` is the quantity's rate per unit arc
(``|u_hat_j|`` for an input), with ``JointVelocityConstraint`` and ``JointAccelerationConstraint``
(interpolation discretization) on ``q``; since ``q`` is a straight line (``q_ss = 0``) these are
exactly ``c_k |s'| <= vmax_k`` and ``c_k |s''| <= amax_k``. Time is made dimensionless by
``tau = sqrt(L / A)`` so that TOPPRA's numbers are of order one however short the segment (TOPPRA's
path velocities would otherwise scale like ``1 / L``). The result is the gridpoint velocities; the
profile between gridpoints has constant path acceleration (exactly TOPPRA's
``ParametrizeConstAccel``), so the limits hold everywhere, not only at gridpoints (the default
spline parametrizer overshoots them by a few percent).

TOPPRA's LP tolerances leave excesses over the limits of about ``1e-8`` (relative); up to
``TOPPRA_REPAIR_RTOL`` they are removed by exact time stretching (``t -> k t`` with the smallest
``k``, which keeps the path). Consecutive gridpoint pieces with equal path acceleration are merged
(``MERGE_RTOL``), so a profile has a handful of pieces, not one per grid interval.

Fallback: when TOPPRA fails (it does when the path velocity gets very small: an empty controllable
set or a zero velocity inside the path), or its profile breaks a limit by more than
``TOPPRA_REPAIR_RTOL``, or its duration is not within ``TOPPRA_MAX_EXCESS`` of the closed-form
minimum, the segment gets the closed-form profile and ``backend_used`` says
``"closed_form (fallback: <reason>)"``.
"""

from __future__ import annotations

import abc
import logging
import math
from dataclasses import dataclass

import numpy as np

from stratopt.stopping import check_stop
from stratopt.timing.geometry import LineProblem, LineProblems
from stratopt.timing.profiles import PathProfile, ProfileTable, minimum_time, time_optimal_profile

TOPPRA_GRIDPOINTS = 100
"""Intervals of TOPPRA's uniform grid on ``s in [0, 1]``."""
TOPPRA_RAMP_GRIDPOINTS = 40
"""Extra gridpoints on each of the two end zones ``[0, 2 s_r]``, ``[1 - 2 s_r, 1]`` with
``s_r = V^2 / (2 A L)`` the arc an acceleration phase needs: a uniform grid coarser than the
acceleration phase costs about ``2 / N`` of the duration (the first interval must reach the cruise
speed at constant acceleration), the refined end zones resolve it."""
TOPPRA_REPAIR_RTOL = 1e-6
"""Largest relative limit excess of a TOPPRA profile that is repaired by time stretching (TOPPRA's
LP tolerances give excesses of about 1e-8); a larger excess means the closed-form fallback."""
GRID_MIN_SPACING = 1e-9
"""Gridpoints closer than this (in ``s``) are merged."""
STRETCH_PAD = 4e-16
"""Relative padding of a repair stretch, against rounding."""
MERGE_RTOL = 1e-10
"""Consecutive TOPPRA pieces whose path accelerations agree to this (relative to the peak) are
merged into one (bang-bang phases become single pieces; see PathProfile.merged)."""
TOPPRA_MAX_EXCESS = 1e-2
"""Largest accepted relative excess of TOPPRA's duration over the closed-form minimum."""

BACKEND_CLOSED_FORM = "closed_form"
BACKEND_TOPPRA = "toppra"
BACKEND_NONE = "none (rest)"
"""The back end named for a segment that does not move (nothing to time)."""


@dataclass(frozen=True)
class BackendResult:
    """A back end's answer for one segment: the profile, who made it, and why (for fallbacks)."""

    profile: PathProfile
    backend: str
    note: str = ""


class RetimingBackend(abc.ABC):
    """Interface of a time-optimal parametrizer of one straight segment, rest to rest."""

    name: str = "backend"

    @abc.abstractmethod
    def time_optimal(self, problem: LineProblem) -> BackendResult:
        """The time-optimal rest-to-rest profile of ``problem`` (``problem.length > 0``)."""

    def time_optimal_all(self, problems: LineProblems) -> tuple[ProfileTable, list[str]]:
        """The time-optimal profile of every segment of a plan and who made it.

        Each moving segment is :meth:`time_optimal` in turn (a stop request is honoured between
        segments); a segment that does not move is at rest in zero time, named
        :data:`BACKEND_NONE`. The caller has checked that every moving segment is bounded.
        A back end that can solve all segments at once overrides this step only.
        """
        profiles: list[PathProfile] = []
        names: list[str] = []
        for i, moving in enumerate(problems.moving.tolist()):
            check_stop()
            if not moving:
                profiles.append(PathProfile.rest())
                names.append(BACKEND_NONE)
                continue
            res = self.time_optimal(problems[i])
            profiles.append(res.profile)
            names.append(res.backend)
        return ProfileTable.from_profiles(profiles), names

    def describe(self) -> str:
        return self.name


class ClosedFormBackend(RetimingBackend):
    """The exact bang-bang / trapezoid solution (:func:`~stratopt.timing.profiles.time_optimal_profile`)."""

    name = BACKEND_CLOSED_FORM

    def time_optimal(self, problem: LineProblem) -> BackendResult:
        return BackendResult(
            time_optimal_profile(problem.length, problem.vmax, problem.amax), self.name
        )

    def time_optimal_all(self, problems: LineProblems) -> tuple[ProfileTable, list[str]]:
        """Every segment's closed form at once, on the arrays of ``problems``
        (:meth:`ProfileTable.closed_form`: the same profiles as :meth:`time_optimal`)."""
        table = ProfileTable.closed_form(problems.lengths, problems.vmax, problems.amax)
        names = [self.name if m else BACKEND_NONE for m in problems.moving.tolist()]
        return table, names


class ToppraBackend(RetimingBackend):
    """TOPPRA (reachability analysis) on the segment's straight path, with the closed-form fallback.

    Parameters
    ----------
    gridpoints : int
        Intervals of the uniform grid on ``s in [0, 1]``.
    fallback : RetimingBackend
        Used (and named in ``backend_used``) when TOPPRA fails.
    cache : bool
        Reuse the profile of an identical problem (plans repeat the same flows many times).
    """

    name = BACKEND_TOPPRA

    def __init__(
        self,
        gridpoints: int = TOPPRA_GRIDPOINTS,
        fallback: RetimingBackend | None = None,
        cache: bool = True,
    ):
        if gridpoints < 2:
            raise ValueError(f"gridpoints = {gridpoints}: TOPPRA needs at least 2 intervals")
        self.gridpoints = int(gridpoints)
        self.fallback = fallback or ClosedFormBackend()
        self._cache: dict[tuple, BackendResult] | None = {} if cache else None

    def describe(self) -> str:
        return f"{self.name} (gridpoints {self.gridpoints} + refined ends, fallback {self.fallback.describe()})"

    def _fallback(self, problem: LineProblem, reason: str) -> BackendResult:
        res = self.fallback.time_optimal(problem)
        return BackendResult(res.profile, f"{res.backend} (fallback: {reason})", reason)

    def time_optimal(self, problem: LineProblem) -> BackendResult:
        key = (
            problem.length,
            tuple((b.kind, b.coefficient, b.bound) for b in problem.bounds),
        )
        if self._cache is not None and key in self._cache:
            return self._cache[key]
        res = self._solve(problem)
        if self._cache is not None:
            self._cache[key] = res
        return res

    def _solve(self, problem: LineProblem) -> BackendResult:
        L, V, A = problem.length, problem.vmax, problem.amax
        if math.isinf(A):
            res = self.fallback.time_optimal(problem)
            return BackendResult(
                res.profile, f"{res.backend} (no acceleration limit: exact)", "no acceleration"
            )
        from toppra.exceptions import ToppraError

        try:
            speeds = self._toppra_speeds(problem)
        except (ToppraError, ValueError, RuntimeError, ArithmeticError, IndexError) as exc:
            return self._fallback(problem, f"TOPPRA raised {type(exc).__name__}: {exc}")
        if speeds is None:
            return self._fallback(problem, "TOPPRA found no parametrization")
        if not np.all(np.isfinite(speeds)) or np.any(speeds[1:-1] <= 0.0):
            return self._fallback(problem, "zero or non-finite path velocity inside the segment")
        sigma = L * self._grid(problem)
        speeds[0] = speeds[-1] = 0.0
        profile = PathProfile.from_gridpoints(sigma, speeds)
        over_v = profile.peak_speed / V - 1.0
        over_a = profile.peak_accel / A - 1.0
        if max(over_v, over_a) > TOPPRA_REPAIR_RTOL:
            return self._fallback(
                problem, f"TOPPRA profile exceeds a limit by {max(over_v, over_a):.2g} (relative)"
            )
        if over_v > 0.0 or over_a > 0.0:
            # t -> k t divides speeds by k and accelerations by k^2: the smallest k that repairs
            # both, padded by a few ulps so that the limits hold after rounding.
            k = max(1.0 + max(over_v, 0.0), math.sqrt(1.0 + max(over_a, 0.0))) * (1.0 + STRETCH_PAD)
            profile = profile.stretched(k)
        profile = profile.merged(MERGE_RTOL)
        t_star = minimum_time(L, V, A)
        excess = profile.duration / t_star - 1.0
        if not (-TOPPRA_REPAIR_RTOL <= excess <= TOPPRA_MAX_EXCESS):
            return self._fallback(
                problem,
                f"TOPPRA duration {profile.duration:.6g} s differs from the minimum "
                f"{t_star:.6g} s by {excess:.2g} (relative)",
            )
        return BackendResult(profile, self.name)

    def _grid(self, problem: LineProblem) -> np.ndarray:
        """Gridpoints on ``s in [0, 1]``: uniform, plus refined end zones (TOPPRA_RAMP_GRIDPOINTS)."""
        grid = np.linspace(0.0, 1.0, self.gridpoints + 1)
        ramp = problem.vmax**2 / (2.0 * problem.amax * problem.length)
        if 0.0 < 2.0 * ramp < 0.5:
            zone = np.linspace(0.0, 2.0 * ramp, TOPPRA_RAMP_GRIDPOINTS + 1)
            grid = np.unique(np.concatenate([grid, zone, 1.0 - zone]))
            keep = np.concatenate([[True], np.diff(grid) > GRID_MIN_SPACING])
            keep[-1] = True
            grid = grid[keep]
            if grid[-2] >= 1.0 - GRID_MIN_SPACING:
                grid = np.delete(grid, -2)
        return grid

    def _toppra_speeds(self, problem: LineProblem) -> np.ndarray | None:
        """Path velocities ``sigma'`` at the gridpoints ``sigma_i = L i / N`` from TOPPRA."""
        import toppra
        import toppra.algorithm
        import toppra.constraint

        logging.getLogger("toppra").setLevel(logging.ERROR)
        L, A = problem.length, problem.amax
        tau = math.sqrt(L / A)
        quantities: dict[tuple[bool, str], list[float]] = {}
        for b in problem.bounds:
            key = (b.kind.startswith("state"), b.name)
            entry = quantities.setdefault(key, [b.coefficient, math.inf, math.inf])
            entry[1 if b.is_velocity else 2] = b.bound
        coef = np.array([q[0] for q in quantities.values()])
        vel = np.array([q[1] for q in quantities.values()]) * tau / L
        acc = np.array([q[2] for q in quantities.values()]) * tau**2 / L
        knots = np.linspace(0.0, 1.0, 3)
        path = toppra.SplineInterpolator(knots, np.outer(knots, coef))
        constraints = []
        if np.any(np.isfinite(vel)):
            constraints.append(
                toppra.constraint.JointVelocityConstraint(np.column_stack([-vel, vel]))
            )
        constraints.append(
            toppra.constraint.JointAccelerationConstraint(
                np.column_stack([-acc, acc]),
                discretization_scheme=toppra.constraint.DiscretizationType.Interpolation,
            )
        )
        algo = toppra.algorithm.TOPPRA(
            constraints,
            path,
            gridpoints=self._grid(problem),
            parametrizer="ParametrizeConstAccel",
        )
        _, sd, _ = algo.compute_parameterization(0.0, 0.0)
        if sd is None:
            return None
        sd = np.asarray(sd, dtype=float)
        return np.maximum(sd, 0.0) * L / tau


def retiming_backend(name: str) -> RetimingBackend:
    """The back end of a config's ``timing.backend`` (:data:`BACKEND_CLOSED_FORM` or
    :data:`BACKEND_TOPPRA`)."""
    if name == BACKEND_CLOSED_FORM:
        return ClosedFormBackend()
    if name == BACKEND_TOPPRA:
        return ToppraBackend()
    raise ValueError(
        f"unknown retiming back end {name!r}: use {BACKEND_CLOSED_FORM!r} or {BACKEND_TOPPRA!r}"
    )
