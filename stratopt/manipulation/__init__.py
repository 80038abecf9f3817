"""Finger relocation on non-smooth objects (the paper's section 5; MATH.md section 7).

* :mod:`~stratopt.manipulation.model`: multi-surface strata ``S_I^A`` from fingers x surfaces,
  no-slip contact dynamics, obstacles, limits, palm and manipulation variables;
* :mod:`~stratopt.manipulation.palm`: step 1, palm motion by LS in forward P. Hall coordinates;
* :mod:`~stratopt.manipulation.contract`: what a relocation model provides (with the driver's hooks);
* :mod:`~stratopt.manipulation.driver`: the one driver of steps 1-6, every decision recorded;
* :mod:`~stratopt.manipulation.surface_steps` and :mod:`~stratopt.manipulation.regrasp_steps`: the
  hooks of model A (surfaces; parts ``surface_belief``, ``surface_route``, ``surface_probes``,
  ``surface_heights``) and model B (regrasp; parts ``regrasp_belief``, ``regrasp_routes``,
  ``regrasp_collision``);
* :mod:`~stratopt.manipulation.kit`: the jobs both models' hooks share, written once (motion,
  sensing, step-5 strategies);
* :mod:`~stratopt.manipulation.check`: independent hybrid re-simulation and the manipulation checks;
* :mod:`~stratopt.manipulation.estimate`: the line fit and the pose estimate;

This layer reads no file: the problem files and runs are loaded by :mod:`stratopt.config.relocation`
and the runs are written by :mod:`stratopt.relocation`.
"""

from stratopt.manipulation.contract import (
    RelocationOptions,
    contact_label,
    display_label,
    stratum_label,
)
from stratopt.manipulation.driver import (
    ContactPoint,
    Decision,
    RelocationDriver,
    RelocationError,
    RelocationResult,
    RelocationSteps,
)
from stratopt.manipulation.model import (
    Finger,
    Limit,
    ManipulationModel,
    Obstacle,
    Surface,
)
from stratopt.manipulation.palm import PalmPlanner, PalmResult
from stratopt.manipulation.regrasp_steps import RegraspSteps  # registers model B's hooks
from stratopt.manipulation.surface_belief import SurfaceEstimate
from stratopt.manipulation.surface_steps import SurfaceSteps

__all__ = [
    "ContactPoint",
    "Decision",
    "Finger",
    "Limit",
    "ManipulationModel",
    "Obstacle",
    "PalmPlanner",
    "PalmResult",
    "RelocationError",
    "RelocationDriver",
    "RelocationOptions",
    "RelocationResult",
    "RelocationSteps",
    "RegraspSteps",
    "Surface",
    "SurfaceEstimate",
    "SurfaceSteps",
    "contact_label",
    "display_label",
    "stratum_label",
]
