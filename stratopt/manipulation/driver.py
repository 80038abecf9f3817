"""The one driver of the paper's section-5 algorithm (steps 1-6) over the relocation contract.

:class:`RelocationDriver` runs the loop on any :class:`~stratopt.manipulation.contract.RelocationModel`;
what differs between models is the model's :class:`RelocationSteps` (item 14 of
:mod:`~stratopt.manipulation.contract`): ``start()`` (step 0), then for ``k = 0, 1, ...``:
``todo()`` and the decision ``loop`` (step 4; empty: converged, ``k = max_loops``: the loop
limit), ``palm(k)`` (step 1), ``scan(k, todo)`` (step 2), ``relocate(k, todo[0])`` (steps 3
and 5); ``finish()`` when converged, ``conclude()`` and the decision ``stop`` (step 6).

A step that cannot continue raises :class:`RelocationError` (its ``status`` is the result's).
The driver keeps the world and the belief apart (:mod:`~stratopt.manipulation.world`): a segment
appended by :meth:`RelocationDriver.run` is executed on the world by the touch sensor, and the
planner's state ``x`` follows it on the planning system (the stratum's RK4 flow) with the measured
states (proprioception) taken from the sensor; the states the robot cannot measure (the object
pose of model B) stay the planner's estimate. :meth:`RelocationDriver.guard` stops a segment
where a free tip touches the true material (the sensor's guarded motion); planned motions are
checked on samples of the planner's model.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from stratopt.errors import ModelError, StratoptError
from stratopt.manipulation.contract import RelocationModel, task_for
from stratopt.manipulation.world import SensingOptions, TouchSensor, World
from stratopt.plan import Segment
from stratopt.stopping import check_stop
from stratopt.systems.flow import StratumFlow

GUARD_SAMPLES = 48
"""Samples per segment of the guarded-motion and obstacle checks."""
PENETRATION_TOLERANCE = 1e-9
"""A clearance below minus this is a penetration."""
LIMIT_TOLERANCE = 1e-9
"""A limit value below minus this is a violation."""
NOT_CONTROLLABLE = "not_controllable"
"""Status of a run whose palm system fails the rank condition (exit code 3)."""
REFUSED = "refused"
"""Status of a run refused before any motion (the reason in its message; exit code 4)."""
ROOT_TOLERANCE = 1e-14
"""Time tolerance of the touch found by Brent's method."""
PROGRESS_STEP = "relocation decisions"
"""The progress step of the driver: ``progress(PROGRESS_STEP, n, 0)`` after its n-th decision
(a spinner: the number of decisions is not known in advance)."""
ProgressCallback = Callable[[str, int, int], None]
"""``progress(step, done, total)`` (the protocol of :mod:`stratopt.report.progress`)."""


NO_PROGRESS_REASONS = ("probe_deferred", "need_information", "scan_stop")
"""Decision kinds that say why an iteration made no progress, the most telling first (the stop
names the last decision of the first kind present)."""


class RelocationError(StratoptError):
    """A step of the relocation cannot continue (the message says which and why).

    ``status`` is the result's status: ``"failed"``, or ``"not_controllable"`` when the palm
    system fails the rank condition.
    """

    def __init__(self, message: str, status: str = "failed") -> None:
        super().__init__(message)
        self.status = status


@dataclass
class Decision:
    """One decision of the algorithm: paper step (0-6), kind, message and its data."""

    step: int
    kind: str
    message: str
    finger: str | None = None
    stratum: str | None = None
    segment_end: int = 0
    data: dict = field(default_factory=dict)


@dataclass
class ContactPoint:
    """A sensed contact of ``finger`` at ``point`` (the frame where contacts stay fixed).

    ``kind`` says what was sensed: a contact on ``surface`` (``surface`` or ``contact``), a
    touch of the material where no valid contact exists (``touch``, ``obstacle_hit``) or the top
    edge of an obstacle face (``obstacle_top``); ``palm_point`` is the tip in the palm frame and
    ``epoch`` counts the in-hand motions of a held object before the contact (model B).
    """

    finger: str
    kind: str
    point: list[float]
    surface: str | None = None
    obstacle: str | None = None
    palm_point: list[float] | None = None
    epoch: int = 0


@dataclass
class RelocationResult:
    """Result of the driver: ``status`` is ``converged``, ``failed`` or ``not_controllable``.

    ``estimates`` holds the model's estimates by name (``steps.estimates()``: surface heights
    and edges, face lines, corners, the object pose) as JSON-ready values.
    """

    status: str
    message: str
    x0: np.ndarray
    final: np.ndarray
    segments: list[Segment]
    decisions: list[Decision]
    contacts: list[ContactPoint]
    bottom_sequence: list[str]
    estimates: dict[str, Any] = field(default_factory=dict)
    final_assignment: dict[str, str] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "converged"

    def kinds(self) -> list[str]:
        return [d.kind for d in self.decisions]

    def to_dict(self) -> dict:
        return {
            "status": self.status,
            "message": self.message,
            "decisions": [asdict(d) for d in self.decisions],
            "contacts": [asdict(c) for c in self.contacts],
            "bottom_sequence": self.bottom_sequence,
            "final_assignment": self.final_assignment,
            **self.estimates,
        }


class RelocationDriver:
    """Steps 1-6 on ``model`` (module docstring); ``run`` is the loaded run the hooks read
    (start, goal, relocation order, options and the model-specific settings)."""

    def __init__(
        self,
        model: RelocationModel,
        run: Any,
        progress: ProgressCallback | None = None,
        world: World | None = None,
    ) -> None:
        self.model, self.progress = model, progress
        self.task = task_for(model, run)
        """The model's typed task (:func:`~stratopt.manipulation.contract.task_for`)."""
        self.system = model.system
        self.m = len(model.inputs)
        self.x = np.asarray(run.start, dtype=float).copy()
        if world is None:
            world = make_world(run)
        self._world = world
        self.sensor = TouchSensor(world)
        """The planner's only access to the world (:class:`~stratopt.manipulation.world.TouchSensor`)."""
        self.x[self.sensor.known] = self.sensor.proprioception()
        self.segments: list[Segment] = []
        self.decisions: list[Decision] = []
        self.contacts: list[ContactPoint] = []
        self.steps = model.relocation_steps(self)

    # ------------------------------------------------------------------ bookkeeping
    def decide(self, step: int, kind: str, message: str, finger=None, **data) -> Decision:
        """Record a decision (at the current stratum and segment count)."""
        d = Decision(
            step, kind, message, finger, self.steps.stratum(), len(self.segments), dict(data)
        )
        self.decisions.append(d)
        if self.progress is not None:
            self.progress(PROGRESS_STEP, len(self.decisions), 0)
        return d

    def flow(self, stratum: str) -> StratumFlow:
        """The RK4 flow of ``stratum`` on the planning system (compiled once)."""
        return self.system.stratum_flow(stratum)

    def run(self, segments: Sequence[Segment]) -> None:
        """Append ``segments``: each executed on the world by the sensor, the planner's state
        integrated on its stratum with the measured states replaced by the sensor's."""
        for seg in segments:
            self.x = self.flow(seg.stratum)(self.x, np.array(seg.u), seg.duration)
            self.x[self.sensor.known] = self.sensor.execute([seg])
            self.segments.append(seg)

    def record_contact(self, finger: str, kind: str, point, surface=None, **extra) -> None:
        """Record a sensed contact (:class:`ContactPoint`)."""
        pt = [float(v) for v in point]
        self.contacts.append(ContactPoint(finger, kind, pt, surface, **extra))

    # ------------------------------------------------------------------ guarded motion
    def guard(self, x: np.ndarray, seg: Segment) -> tuple[Segment, str | None]:
        """Run ``seg`` from the current state as a guarded motion: it stops where a free tip
        touches the true material (:meth:`TouchSensor.guard`). ``x`` must be the current state
        (the world is where the executed segments took it). Returns the (possibly shortened)
        segment and the finger, or None."""
        if x is not self.x and not np.array_equal(x, self.x):
            raise ModelError("a guarded motion starts where the fingers are (the current state)")
        return self.sensor.guard(seg)

    def samples(self, x: np.ndarray, segments: Sequence[Segment]) -> list[tuple[str, np.ndarray]]:
        """``(stratum, state)`` at :data:`GUARD_SAMPLES` + 1 points of every segment."""
        out = []
        for seg in segments:
            u, dt = np.array(seg.u), seg.duration / GUARD_SAMPLES
            out.append((seg.stratum, x.copy()))
            for _ in range(GUARD_SAMPLES):
                x = self.flow(seg.stratum)(x, u, dt)
                out.append((seg.stratum, x.copy()))
        return out

    def min_clearance(self, x: np.ndarray, segments: Sequence[Segment]) -> float:
        """Smallest clearance of the free tips along a planned motion (sampled)."""
        best = float("inf")
        for stratum, y in self.samples(x, segments):
            for f in self.model.free_fingers(stratum):
                best = min(best, self.model.clearance(y, f))
        return best

    def violated_limits(self, x: np.ndarray, segments: Sequence[Segment]) -> dict[str, float]:
        """``{limit: worst value}`` of the limits violated along a planned motion (sampled)."""
        worst: dict[str, float] = {}
        for y in [y for _, y in self.samples(x, segments)] if segments else [x]:
            for name, v in self.model.limit_values(y).items():
                if v < -LIMIT_TOLERANCE:
                    worst[name] = min(worst.get(name, 0.0), v)
        return worst

    # ------------------------------------------------------------------ the loop
    def plan(self) -> RelocationResult:
        """Steps 1-6 (module docstring)."""
        steps = self.steps
        self.start: str | None = None
        status, message = "failed", f"loop limit reached (max_loops = {steps.max_loops})"
        try:
            self.start = steps.start()
            k = 0
            while True:
                check_stop()
                todo = steps.todo()
                if todo and k == steps.max_loops:
                    break
                loop_message = steps.loop_message(k, todo)
                if loop_message:
                    self.decide(4, "loop", loop_message)
                if not todo:
                    status, message = "converged", steps.finish()
                    break
                before, first = steps.progress_key(), len(self.decisions)
                steps.palm(k)
                steps.scan(k, todo)
                steps.relocate(k, todo[0])
                if before is not None and steps.progress_key() == before:
                    raise RelocationError(self._no_progress(k, first))
                k += 1
        except RelocationError as exc:
            status, message = exc.status, str(exc)
        except ModelError as exc:  # the belief left the generated strata: the planner stops
            status, message = "failed", f"the planner's model: {exc}"
        steps.conclude()
        self.decide(6, "stop", f"{status}: {message}")
        bottoms = [self.start] if self.start else []
        for seg in self.segments:
            if len(self.model.assignment_of(seg.stratum)) == len(self.model.finger_names) and (
                not bottoms or bottoms[-1] != seg.stratum
            ):
                bottoms.append(seg.stratum)
        with self._world.reading() as w:  # after planning: what the executed plan did
            x0_world, final_world = w.x0.copy(), w.x.copy()
        belief = (
            {"belief_final": self.x.tolist()} if not np.array_equal(final_world, self.x) else {}
        )
        return RelocationResult(
            status,
            message,
            x0_world,
            final_world,
            list(self.segments),
            list(self.decisions),
            list(self.contacts),
            bottoms,
            {**steps.estimates(), **belief},
            steps.assignment(),
        )

    def _no_progress(self, k: int, first: int) -> str:
        """The stop of iteration ``k`` that ended where it began (hook 14k), with the last
        deferral among its decisions (from index ``first``)."""
        said = {d.kind: d.message for d in self.decisions[first:]}  # the last of each kind
        deferred = [said[kind] for kind in NO_PROGRESS_REASONS if kind in said]
        why = f"; it deferred: {deferred[0]}" if deferred else ""
        return (
            f"no progress in iteration {k + 1}: the state and the belief are as it began, so "
            f"the next iteration would repeat it{why}"
        )


class RelocationSteps:
    """A model's hooks of the driver (item 14 of :mod:`~stratopt.manipulation.contract`).

    The defaults suit a model whose fingers stand on surfaces: the start and the current
    assignment from the domain-aware bottom stratum, the fingers still to relocate in the run's
    ``relocation_order`` (default: the goal's), no palm step, no scan, no estimates. A subclass
    provides at least :meth:`relocate`. ``x``, ``segments``, ``decisions`` and ``contacts`` are
    the driver's.
    """

    max_loops = 4
    """Step-4 loop limit (a model with ``options.max_loops`` uses it)."""

    def __init__(self, driver: RelocationDriver) -> None:
        self.drv, self.model, self.task = driver, driver.model, driver.task
        loops = getattr(getattr(self.task, "options", None), "max_loops", None)
        self.max_loops = self.max_loops if loops is None else int(loops)
        order = getattr(self.task, "relocation_order", None)
        self.order = list(order or self.task.goal)

    x = property(lambda self: self.drv.x, lambda self, v: setattr(self.drv, "x", v))
    segments = property(lambda self: self.drv.segments)
    decisions = property(lambda self: self.drv.decisions)
    contacts = property(lambda self: self.drv.contacts)

    def _decide(self, step: int, kind: str, message: str, finger=None, **data) -> Decision:
        return self.drv.decide(step, kind, message, finger, **data)

    def _run(self, segments: Sequence[Segment]) -> None:
        self.drv.run(segments)

    # ------------------------------------------------------------------ hooks
    def stratum(self) -> str | None:
        """14a. The stratum a decision is recorded on: the last segment's, else the current one."""
        if self.segments:
            return self.segments[-1].stratum
        try:
            return self.model.check_system.bottom_stratum(self.x)
        except ModelError:
            return None

    def assignment(self) -> dict[str, str]:
        """14b. ``{finger: surface}`` now (domain-aware contacts)."""
        return self.model.assignment_of(self.model.check_system.bottom_stratum(self.x))

    def start(self) -> str:
        """14c. Check the start (every finger in contact), record its contacts; the start stratum."""
        start = start_stratum(self.model, self.x)
        for f, s in self.model.assignment_of(start).items():
            self.drv.record_contact(f, "surface", self.model.contact_point(self.x, f), s)
        return start

    def todo(self) -> list[str]:
        """14d. The fingers of the relocation order not on their goal surfaces."""
        here = self.assignment()
        return [f for f in self.order if here.get(f) != self.task.goal[f]]

    def loop_message(self, k: int, todo: list[str]) -> str | None:
        """14e. The step-4 decision opening iteration ``k`` (None: no decision)."""
        return f"iteration {k + 1}: fingers {todo} still to relocate" if todo else None

    def palm(self, k: int) -> None:
        """14f. Step 1 of iteration ``k``: the palm motion with every finger in contact."""

    def scan(self, k: int, todo: list[str]) -> None:
        """14g. Step 2 of iteration ``k``: scanning, touch sensing and the estimates."""

    def relocate(self, k: int, finger: str) -> None:
        """14h. Steps 3 and 5: relocate ``finger`` (towards its goal surface)."""
        raise NotImplementedError

    def finish(self) -> str:
        """14i. Step 6 when converged (final palm motion, final checks): the result's message."""
        return "every finger stands on its goal surface"

    def conclude(self) -> None:
        """14j. After the loop, converged or not: final estimates."""

    def estimates(self) -> dict[str, Any]:
        """14j. The model's estimates by name, JSON-ready (``RelocationResult.estimates``)."""
        return {}

    def progress_key(self) -> object | None:
        """14k. What an iteration must change to make progress (None: not checked)."""
        return None


def plan_relocation(run: Any, progress: ProgressCallback | None = None) -> RelocationResult:
    """Steps 1-6 of ``run`` (a loaded run: its ``model``, start, goal, order and options)."""
    return RelocationDriver(run.model, run, progress).plan()


def make_world(run: Any) -> World:
    """The world of a loaded run: its ``world_model`` (default: the planner's model, the prior)
    at ``world_start`` (default: the run's start) with its ``sensing`` options."""
    model = getattr(run, "world_model", None) or run.model
    start = getattr(run, "world_start", None)
    x0 = run.start if start is None else start
    return World(
        model, np.asarray(x0, dtype=float), getattr(run, "sensing", None) or SensingOptions()
    )


def start_stratum(model: RelocationModel, x: np.ndarray) -> str:
    """The bottom stratum of a start state (domain-aware contacts); every finger in contact."""
    try:
        start = model.check_system.bottom_stratum(x)
    except ModelError as exc:
        raise RelocationError(f"the start state is on no generated stratum: {exc}") from exc
    if len(model.assignment_of(start)) != len(model.finger_names):
        raise RelocationError(f"the start state is on {start}: every finger must be in contact")
    return start


__all__ = [
    "GUARD_SAMPLES",
    "PROGRESS_STEP",
    "ContactPoint",
    "Decision",
    "ProgressCallback",
    "RelocationDriver",
    "RelocationError",
    "RelocationResult",
    "RelocationSteps",
    "make_world",
    "plan_relocation",
    "start_stratum",
]
