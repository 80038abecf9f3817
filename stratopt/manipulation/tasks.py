"""The typed task and options of each relocation model: what a model's hooks read of a run.

A run loaded by :mod:`stratopt.config.relocation` reaches the driver as the task of its model's
kind (:func:`~stratopt.manipulation.contract.task_for`): :class:`SurfaceTask` with
:class:`SurfaceOptions` for model A (fingers on surfaces), :class:`RegraspTask` with
:class:`RegraspOptions` for model B (a regrasp of a polygon). Every task has the start state, the
goal ``{finger: surface or face}``, the relocation order and the options; the options of each model
are its own fields with their defaults (:data:`SURFACE_OPTIONS`, :data:`REGRASP_OPTIONS`; the
meaning of each is documented once, in
:class:`~stratopt.manipulation.contract.RelocationOptions`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from stratopt.errors import ModelError
from stratopt.manipulation.contract import RelocationOptions
from stratopt.manipulation.regrasp import Polygon

OBSTACLE_STRATEGIES = ("around", "over")
"""Step 5 (obstacle) of model B: go around the corner or lift over the object, in this order
unless ``obstacle_strategy`` names the other first."""
COLLISION_STRATEGIES = ("alternate", "simultaneous", "auto")
"""Step 5 (finger collision) of model B: the other finger gaits away on its own face first
(alternate), both fingers relocate at once through ``S_0`` (simultaneous), or simultaneous when the
blocking finger must be relocated too and alternate otherwise, each falling back to the other
(auto)."""
STRING_OPTIONS = {
    "obstacle_strategy": OBSTACLE_STRATEGIES,
    "collision_strategy": COLLISION_STRATEGIES,
}
"""Options of model B that take one of a fixed set of words."""


class ModelOptions(RelocationOptions):
    """The options of one model (a dataclass of its fields with their defaults)."""

    kind: ClassVar[str]

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """``{option: default}`` of the model."""
        return {f.name: f.default for f in fields(cls)}  # type: ignore[arg-type]

    @classmethod
    def given(cls, values: Mapping[str, Any]) -> ModelOptions:
        """The options ``values`` over the model's defaults.

        Raises
        ------
        ModelError
            An option the model does not use, named in the message.
        """
        defaults = cls.defaults()
        for name in values:
            if name not in defaults:
                raise ModelError(
                    f"option {name!r} is not used by a {cls.kind} model; its options are "
                    f"{sorted(defaults)}"
                )
        return cls(**values)


@dataclass
class SurfaceOptions(ModelOptions):
    """Model A's options (their meaning: :class:`~stratopt.manipulation.contract.RelocationOptions`)."""

    kind: ClassVar[str] = "surfaces"
    clearance: float = 0.05
    gait_lift: float = 0.04
    edge_margin: float = 0.08
    reach_margin: float = 0.05
    leg_margin: float = 0.02
    nominal_leg: float = 0.40
    scan_spacing: float = 0.15
    scan_points: int = 3
    max_loops: int = 4
    palm_order: int = 2
    tolerance: float = 1e-10
    max_slope: float = 0.3
    leg_clearance: float = 0.05


@dataclass
class RegraspOptions(ModelOptions):
    """Model B's options (their meaning: :class:`~stratopt.manipulation.contract.RelocationOptions`)."""

    kind: ClassVar[str] = "regrasp"
    grip_depth: float = 0.01
    gait_lift: float = 0.01
    standoff: float = 0.012
    probe_depth: float = 0.01
    scan_spacing: float = 0.012
    scan_points: int = 2
    corner_probes: int = 8
    probe_beyond: float = 0.015
    target_margin: float = 0.014
    collision_margin: float = 0.005
    lift_margin: float = 0.01
    min_force_closure_margin: float = 0.05
    obstacle_strategy: str = "around"
    collision_strategy: str = "alternate"
    speed: float = 0.05
    max_loops: int = 16
    palm_order: int = 2
    tolerance: float = 1e-9


SURFACE_OPTIONS: dict[str, Any] = SurfaceOptions.defaults()
"""Model A's options and their defaults."""
REGRASP_OPTIONS: dict[str, Any] = RegraspOptions.defaults()
"""Model B's options and their defaults."""


@dataclass
class RelocationTask:
    """What every model's hooks read of a run: the start state, the goal ``{finger: surface}``,
    the order in which fingers relocate and the options."""

    start: np.ndarray
    goal: dict[str, str]
    relocation_order: list[str]
    options: ModelOptions

    @classmethod
    def from_run(cls, run: Any) -> RelocationTask:
        """The task of a loaded run (its attributes of the task's fields)."""
        return cls(**{f.name: getattr(run, f.name) for f in fields(cls)})


@dataclass
class SurfaceTask(RelocationTask):
    """Model A's task: ``direction`` is the direction of travel (+1 or -1 along ``X``)."""

    options: SurfaceOptions = field(default_factory=SurfaceOptions)
    direction: float = 1.0


@dataclass
class RegraspTask(RelocationTask):
    """Model B's task: the faces the fingers start on, the believed object (the planner's prior;
    faces named as the true object's), the palm goals of the first and the last step 1 and the
    in-hand twist ``(v_x, v_y, omega, duration)`` of the first (None: no such motion)."""

    options: RegraspOptions = field(default_factory=RegraspOptions)
    start_faces: dict[str, str] = field(default_factory=dict)
    belief: Polygon | None = None
    palm_goal: np.ndarray | None = None
    final_palm_goal: np.ndarray | None = None
    object_twist: tuple[float, float, float, float] | None = None


__all__ = [
    "COLLISION_STRATEGIES",
    "OBSTACLE_STRATEGIES",
    "REGRASP_OPTIONS",
    "STRING_OPTIONS",
    "SURFACE_OPTIONS",
    "ModelOptions",
    "RegraspOptions",
    "RegraspTask",
    "RelocationTask",
    "SurfaceOptions",
    "SurfaceTask",
]
