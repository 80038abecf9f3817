"""The contract of a finger-relocation model (the paper's section 5; MATH.md section 7).

A relocation model is what the section-5 algorithm, its re-simulation checks, the refinement of
its plans and the reports need to know about an object or a terrain and the fingers that touch
it. In the manner of SciPy's ``OdeSolver``, an implementation of :class:`RelocationModel`
provides, with exactly these signatures:

1. **States and inputs**: ``states`` and ``inputs`` (tuples of ``sympy.Symbol``), their
   ``state_names`` and ``input_names``; ``state_index(name)`` and ``input_index(name)`` take a
   NAME (a ``str``) and are provided here.
2. **Palm and manipulation variables**: ``palm`` (the foliation ``P_0``, moved by step 1 with every
   finger in contact) and ``manipulation`` (``S_0``); together they are the states.
3. **Fingers**: ``finger_names`` (a tuple of ``str``).
4. **Surfaces or faces**: ``surface_names``, the surfaces a finger can stand on (terrain surfaces,
   object faces).
5. **Strata** ``S_I^A``: ``assignments()``, every generated ``{finger: surface}`` (fingers ``I``
   in contact with surfaces ``A``), bottom strata (all fingers in contact) first;
   ``stratum_name(assignment)`` and ``assignment_of(stratum)`` map an assignment to its label
   (``S12_11``: fingers 1 and 2 on surface 1) and back.
6. **The system**: ``system``, the :class:`~stratopt.systems.strata.StratifiedSystem` the planner
   plans on (smooth contact levels), and ``check_system``, the same strata with domain-aware
   levels for the hybrid re-simulation (a contact counts only on a valid surface point).
7. **Finger tip**: ``tip(x, finger)``, the tip's position in the model's planning frame.
8. **The contact point that must not slip**: ``contact_point(x, finger)``, the tip expressed in
   the frame where a finger in contact must stay fixed (the world for a terrain, the object frame
   for a held object); the no-slip check compares it over a segment.
9. **Clearance**: ``clearance(x, finger)``, the signed distance of the finger's tip to the
   material (the terrain's obstacles, the object): negative inside, 0 at a touch.
10. **Limits**: ``limit_values(x)``, ``{name: g(x)}`` with ``g(x) >= 0`` where allowed (reach,
    leg length, finger collision).
11. **On-surface test**: ``on_surface(x, finger, surface, tol)``, True when the finger touches the
    surface at a valid point (level 0 to ``tol``, inside the surface's domain).
12. **Path constraints for refinement**: ``path_constraints(segments)``, the
    :class:`~stratopt.refine.PathConstraint` rows (obstacle clearance of every free tip, the
    limits) that the CasADi refinement of a plan with these segments must keep.
13. **Model-specific checks**: ``model_checks(x, assignment)``, named values that must be
    positive where they apply (the force-closure margin of a held two-finger grasp); ``{}`` when
    the model has none.

14. **The driver's hooks**: ``relocation_steps(driver)``, the model's
    :class:`~stratopt.manipulation.driver.RelocationSteps` for one run of the one driver
    (:class:`~stratopt.manipulation.driver.RelocationDriver`, steps 1-6). The driver owns the
    loop, the decisions, the plan, the guarded motion and the contact record; the hooks say what
    differs between models, each with a default (``RelocationSteps``):

    a. ``stratum()``: the stratum a decision is recorded on;
    b. ``assignment()``: ``{finger: surface}`` now (how contacts are tracked);
    c. ``start()``: check the start and record its contacts (step 0);
    d. ``todo()``: the fingers still to relocate, in relocation order (step 4);
    e. ``loop_message(k, todo)``: the words of the return to step 1 (step 4);
    f. ``palm(k)``: how the palm moves with every finger in contact (step 1);
    g. ``scan(k, todo)``: how a finger scans its own surface and a touch is sensed, how an
       obstacle is probed, and the surface estimation (step 2);
    h. ``relocate(k, finger)``: how a free finger moves to the target surface, with the step-5
       strategies (obstacle, collision) (step 3); the one hook without a default;
    i. ``finish()``: the final palm motion and checks when converged (step 6);
    j. ``conclude()`` and ``estimates()``: the final estimates, JSON-ready, for plan.json;
    k. ``progress_key()``: what an iteration must change to make progress (the state and the
       belief); an iteration that ends with the key it began with stops the run with the reason
       it deferred (``None``, the default: not checked).
15. **Checks of the re-simulation**: ``check_samples`` (samples per segment),
    ``transfer_segment(label)``, True for the segments of a relocation transfer whose clearance
    is reported, and ``check_extras(segments, simulation)``, the model's extra results of the
    re-simulated plan (``{}``; a ``violations`` list joins the check's) for
    :func:`~stratopt.manipulation.check.check_plan`.
16. **Kind**: ``kind``, the problem file's ``manipulation.kind`` (the report's writer).
17. **Task and options**: the typed task the model's hooks read (registered with the hooks,
    :func:`register_steps`; :func:`task_for`) and its options at the model's scale (model A
    :class:`~stratopt.manipulation.tasks.SurfaceTask` and
    :class:`~stratopt.manipulation.tasks.SurfaceOptions`, model B
    :class:`~stratopt.manipulation.tasks.RegraspTask` and
    :class:`~stratopt.manipulation.tasks.RegraspOptions`; every option documented once, in
    :class:`RelocationOptions`).

:meth:`RelocationModel.free_fingers` follows from 5.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp

from stratopt.errors import ModelError
from stratopt.plan import Segment
from stratopt.refine import PathConstraint
from stratopt.systems.strata import Contact, StratifiedSystem, Stratum

if TYPE_CHECKING:
    from stratopt.manipulation.driver import RelocationDriver, RelocationSteps

ON_SURFACE_TOLERANCE = 1e-9
"""Default level tolerance of :meth:`RelocationModel.on_surface`."""
DOMAIN_BOUNDARY_TOLERANCE = 1e-7
"""A tip counts as inside a surface's domain (for the domain-aware levels) only this far inside:
a tip touching an obstacle face exactly at a domain boundary is not on that surface."""


def stratum_label(assignment: Mapping[str, str]) -> str:
    """Identifier of ``S_I^A``: ``S12_11`` for fingers 1, 2 on surface 1, ``S1_2`` for finger 1 on
    surface 2 alone (letters, digits and single underscores, so that it can name compiled
    functions; with a multi-character name the parts are joined by ``x``)."""
    fingers = sorted(assignment)
    short = all(len(f) == 1 for f in fingers) and all(len(assignment[f]) == 1 for f in fingers)
    sep = "" if short else "x"
    sub = sep.join(fingers) or "0"
    sup = sep.join(assignment[f] for f in fingers)
    return f"S{sub}_{sup}" if sup else f"S{sub}"


def display_label(stratum: str) -> str:
    """The paper's notation of a stratum identifier (LaTeX): ``S12_11 -> S_{12}^{11}``."""
    head, _, sup = stratum.partition("_")
    return f"S_{{{head[1:]}}}^{{{sup}}}" if sup else f"S_{{{head[1:]}}}"


def contact_label(finger: str, surface: str) -> str:
    """Contact name ``f<i>@s<a>``: finger i on surface a."""
    return f"f{finger}@s{surface}"


def domain_aware_level(level: sp.Expr, domain: Sequence[sp.Expr]) -> sp.Expr:
    """``phi~ = phi`` inside the domain ``{d_k >= 0}`` (by :data:`DOMAIN_BOUNDARY_TOLERANCE`),
    ``sqrt(phi^2 + sum_k min(0, d_k)^2)`` outside it (positive: the surface does not exist
    there); ``phi`` itself without a domain."""
    if not domain:
        return level
    outside = sp.sqrt(level**2 + sum(sp.Piecewise((d, d < 0), (0, True)) ** 2 for d in domain))
    inside = sp.And(*[d >= DOMAIN_BOUNDARY_TOLERANCE for d in domain])
    return sp.Piecewise((level, inside), (outside, True))


class RelocationOptions:
    """Options of a run's hooks, documented once for every model (lengths in the model's units,
    angles in radians): each model's options are a dataclass of the attributes it uses with their
    defaults (item 17 of the module docstring, :mod:`stratopt.manipulation.tasks`); an option the
    model does not use is not one of them.

    Attributes
    ----------
    clearance : float
        Height kept above an obstacle when a relocation oversteps it (H + clearance).
    gait_lift : float
        Lift height of a finger gait on its own surface, or retraction from the face (step 2).
    edge_margin : float
        Distance kept between a contact and an estimated edge of its surface.
    reach_margin, leg_margin : float
        Distances kept from the reach and length limits.
    nominal_leg : float
        Body height above the lowest contact that step 1 goes back to.
    scan_spacing : float
        Distance between successive scan points of a finger (step 2).
    scan_points : int
        Scan points per finger (or face) and loop iteration.
    max_loops : int
        Step 4 loop limit: iterations of steps 1-4 (model B: each relocates a finger across one
        corner, or returns to step 1 for missing information, ``need_information``).
    max_slope : float
        Steepest surface ``|dZ/dX|`` a finger may stand on (model A): the friction coefficient
        assumed, since a vertical contact force stays in the friction cone iff ``|slope| <= mu``.
    leg_clearance : float
        Distance kept between a leg (body point to tip, model A) and the believed material.
    grip_depth : float
        Height of a lowered tip below the object's top (``h_i = -grip_depth``).
    standoff : float
        Distance in front of a face from which a guarded approach starts (step 3).
    probe_depth : float
        How far past the expected face a guarded approach goes before it counts as a miss.
    corner_probes : int
        Bisection probes that locate a corner along a face.
    probe_beyond : float
        The first corner probe is this far past the believed corner (it must miss).
    target_margin : float
        Distance of the relocation target from the estimated corner along the new face.
    collision_margin : float
        Extra distance kept above ``finger_gap`` in planned motions.
    lift_margin : float
        Height above ``clearance`` when a tip passes over the object.
    min_force_closure_margin : float
        Smallest estimated margin accepted for a held grasp (rad).
    obstacle_strategy : str
        Step-5 strategy tried first when the direct relocation cuts the object: around or over.
    collision_strategy : str
        Step-5 strategy when a relocation would bring the fingers within ``finger_gap +
        collision_margin``: alternate, simultaneous or auto.
    speed : float
        Speed of a free tip.
    palm_order : int
        P. Hall order of the palm planner (step 1).
    tolerance : float
        LS tolerance (of the palm planner).
    """


class RelocationModel(ABC):
    """A finger-relocation model: the numbered list of the module docstring.

    Items 1-4 and 6 are attributes or properties of the implementation (``states``, ``inputs``,
    ``state_names``, ``input_names``, ``palm``, ``manipulation``, ``finger_names``,
    ``surface_names``, ``system``, ``check_system``); the methods below are the rest.
    """

    name: str
    kind: str
    source: str | None
    states: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    palm: tuple[sp.Symbol, ...]
    manipulation: tuple[sp.Symbol, ...]
    finger_names: tuple[str, ...]
    surface_names: tuple[str, ...]
    parameters: dict
    system: StratifiedSystem

    # ------------------------------------------------------------------ 1. names
    @property
    def state_names(self) -> list[str]:
        """Names of the states, in order."""
        return [str(s) for s in self.states]

    @property
    def input_names(self) -> list[str]:
        """Names of the inputs, in order."""
        return [str(u) for u in self.inputs]

    def state_index(self, name: str) -> int:
        """Position of the state called ``name``."""
        return self.state_names.index(str(name))

    def input_index(self, name: str) -> int:
        """Position of the input called ``name``."""
        return self.input_names.index(str(name))

    # ------------------------------------------------------------------ 5. strata
    @abstractmethod
    def assignments(self) -> list[dict[str, str]]:
        """Every generated ``{finger: surface}`` of ``S_I^A``, bottom strata first."""

    def stratum_name(self, assignment: Mapping[str, str]) -> str:
        """The label of the stratum of ``assignment`` (:func:`stratum_label`), if generated."""
        name = stratum_label(assignment)
        if name not in self.system.strata:
            raise ModelError(f"stratum {name} is not generated ({self.source or self.name})")
        return name

    def assignment_of(self, stratum: str) -> dict[str, str]:
        """``{finger: surface}`` of the stratum labelled ``stratum``."""
        for a in self.assignments():
            if stratum_label(a) == stratum:
                return a
        raise ModelError(f"unknown stratum {stratum!r}")

    def free_fingers(self, stratum: str) -> list[str]:
        """The fingers not in contact on ``stratum``."""
        held = self.assignment_of(stratum)
        return [f for f in self.finger_names if f not in held]

    # ------------------------------------------------------------------ 6. the system
    free_description = "all fingers free"
    """Description of the stratum with no finger in contact."""

    def surface_label(self, surface: str) -> str:
        """How a surface is named in descriptions."""
        return surface

    def domain(self, finger: str, surface: str) -> list[sp.Expr]:
        """The domain ``d_k(x) >= 0`` of contact (finger, surface); none by default."""
        return []

    def build_system(self, checked: bool) -> StratifiedSystem:
        """The strata ``S_I^A`` of :meth:`assignments` with the contacts of every finger and
        surface (the one strata builder): the smooth levels ``contact_level(f, a)`` for planning,
        the domain-aware levels (:func:`domain_aware_level` with :meth:`domain`) for the check;
        the dynamics ``stratum_dynamics(assignment)`` and their input fields."""
        contacts: dict[str, Contact] = {}
        for f in self.finger_names:
            for a in self.surface_names:
                level = self.contact_level(f, a)
                if checked:
                    level = domain_aware_level(level, self.domain(f, a))
                name = contact_label(f, a)
                contacts[name] = Contact(name, level, f"finger {f} on {self.surface_label(a)}", a)
        return StratifiedSystem(
            self.states,
            self.inputs,
            contacts,
            self.generated_strata,
            self.parameters,
            name=self.name + ("_check" if checked else ""),
            source=self.source,
        )

    @cached_property
    def check_system(self) -> StratifiedSystem:
        """Item 6: the strata with domain-aware contact levels, for the hybrid re-simulation."""
        return self.build_system(checked=True)

    @cached_property
    def generated_strata(self) -> dict[str, Stratum]:
        """The strata of :meth:`assignments`, built once for the planning and the check system
        (their dynamics and input fields do not depend on the levels)."""
        strata: dict[str, Stratum] = {}
        for assignment in self.assignments():
            name = stratum_label(assignment)
            dyn = self.stratum_dynamics(assignment)
            fields = [dyn.diff(u).applyfunc(sp.expand) for u in self.inputs]
            desc = ", ".join(
                f"finger {f} on {self.surface_label(a)}" for f, a in assignment.items()
            )
            held = frozenset(contact_label(f, a) for f, a in assignment.items())
            strata[name] = Stratum(name, held, dyn, fields, None, desc or self.free_description)
        return strata

    @abstractmethod
    def contact_level(self, finger: str, surface: str) -> sp.Expr:
        """``phi_{i,a}(x)``: 0 on the surface, > 0 in front of it (its smooth extension)."""

    @abstractmethod
    def stratum_dynamics(self, assignment: Mapping[str, str]) -> sp.Matrix:
        """``f_I(x, u)`` on the stratum of ``assignment`` (no slip of the fingers in contact)."""

    # ------------------------------------------------------------------ 7-13. geometry
    @abstractmethod
    def tip(self, x: np.ndarray, finger: str) -> np.ndarray:
        """The tip of ``finger`` at state ``x``, in the planning frame."""

    @abstractmethod
    def contact_point(self, x: np.ndarray, finger: str) -> np.ndarray:
        """The tip in the frame where a finger in contact must stay fixed (no slip)."""

    @abstractmethod
    def clearance(self, x: np.ndarray, finger: str) -> float:
        """Signed distance of the tip of ``finger`` to the material (< 0 inside)."""

    @abstractmethod
    def limit_values(self, x: np.ndarray) -> dict[str, float]:
        """``{limit: g(x)}``; a limit holds when its value is ``>= 0``."""

    @abstractmethod
    def on_surface(
        self, x: np.ndarray, finger: str, surface: str, tol: float = ON_SURFACE_TOLERANCE
    ) -> bool:
        """True when ``finger`` touches ``surface`` at a valid point (level within ``tol``)."""

    @abstractmethod
    def path_constraints(self, segments: Sequence[Segment]) -> list[PathConstraint]:
        """The refinement's path constraints of a plan made of ``segments``."""

    def model_checks(self, x: np.ndarray, assignment: Mapping[str, str]) -> dict[str, float]:
        """Named model-specific values that must be positive where they apply (none here)."""
        return {}

    # ------------------------------------------------------------------ 14-15. driver, checks
    def relocation_steps(self, driver: RelocationDriver) -> RelocationSteps:
        """The model's hooks of the driver for one run: the class registered for its kind
        (:func:`register_steps`)."""
        return steps_for(self, driver)

    check_samples: int = 40
    """Samples per segment of the re-simulation checks."""

    def transfer_segment(self, label: str) -> bool:
        """True for a relocation transfer segment (its clearance is reported)."""
        return label.startswith("relocation")

    def check_extras(self, segments: Sequence[Segment], simulation: Any) -> dict:
        """The model's extra results of a re-simulated plan (none here)."""
        return {}


STEPS: dict[str, type] = {}
"""The driver's hooks class of each model kind (:func:`register_steps`; the one registry of the
kinds: ``surfaces`` and ``regrasp`` register when :mod:`stratopt.manipulation` is imported)."""
TASKS: dict[str, type] = {}
"""The typed task of each model kind that registered one (:func:`task_for`)."""


def register_steps(kind: str, task: type | None = None):
    """Class decorator: the hooks class of the models of ``kind`` (:data:`STEPS`) and the typed
    task they read (:data:`TASKS`; None: the run as given)."""

    def register(cls: type) -> type:
        STEPS[kind] = cls
        if task is not None:
            TASKS[kind] = task
        return cls

    return register


def task_for(model: RelocationModel, run: Any) -> Any:
    """The typed task of ``model``'s kind for a loaded ``run`` (its ``from_run``), or ``run`` itself
    when it is one already or the kind registered no task type."""
    cls = TASKS.get(model.kind)
    if cls is None or isinstance(run, cls):
        return run
    return cls.from_run(run)


def steps_for(model: RelocationModel, driver: RelocationDriver) -> RelocationSteps:
    """The registered hooks of ``model``'s kind for ``driver`` (item 14)."""
    try:
        cls = STEPS[model.kind]
    except KeyError:
        raise ModelError(
            f"no relocation hooks are registered for the model kind {model.kind!r} "
            f"(registered: {sorted(STEPS)})"
        ) from None
    return cls(driver)


def free_segments(model: RelocationModel, segments: Sequence[Segment], finger: str) -> frozenset:
    """Indices of the segments on which ``finger`` is free (where its clearance applies)."""
    return frozenset(
        k for k, s in enumerate(segments) if finger not in model.assignment_of(s.stratum)
    )


__all__ = [
    "DOMAIN_BOUNDARY_TOLERANCE",
    "ON_SURFACE_TOLERANCE",
    "RelocationModel",
    "RelocationOptions",
    "contact_label",
    "display_label",
    "domain_aware_level",
    "free_segments",
    "register_steps",
    "steps_for",
    "stratum_label",
    "task_for",
]
