"""The timed motion a robot executes: minimum time under actuator limits, continuous inputs.

:func:`motion_problem` states the problem of a plan (its stratum sequence, described points,
contacts and the input limits; :mod:`stratopt.motion.problem`), :func:`solve_motion` solves it
by multiple shooting (:mod:`stratopt.motion.shooting`) and returns a :class:`MotionResult` whose
``segments`` are ramps (inputs linear in time), checked by an independent re-simulation
(:func:`check_motion`).
"""

from stratopt.motion.problem import MotionInputError, MotionProblem, motion_problem
from stratopt.motion.result import MotionCheck, MotionResult, check_motion
from stratopt.motion.shooting import MotionOptions, solve_motion

__all__ = [
    "MotionCheck",
    "MotionInputError",
    "MotionOptions",
    "MotionProblem",
    "MotionResult",
    "check_motion",
    "motion_problem",
    "solve_motion",
]
