"""The plan contract: segments, waypoints and plans, what ``plan.json`` holds.

This module sits at the bottom of the layers above ``systems``: simulation, planning, refinement,
timing, manipulation, the pipeline and the CLI read and write plans through it.

``plan.json`` (DESIGN.md) holds, at least: ``schema_version``; ``problem`` (the problem file, relative
to the plan's directory); ``state_names``; ``input_names``; ``x0``; ``segments`` in time order, each
``{stratum, duration, u, label}`` with ``u`` the constant physical inputs in ``input_names`` order
(a *ramp* segment of a timed motion adds ``u_end``: the inputs then run linearly in time from ``u``
at its start to ``u_end`` at its end, schema version 3);
``waypoints`` (desired states, times, kind and the index of the segment after which each is
reached); ``reached`` (the simulated state at each waypoint) and ``errors``. Simulating the segments
with the problem's dynamics from ``x0`` reproduces ``reached``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stratopt.errors import StratoptError
from stratopt.expr import MAX_NUMBER_MAGNITUDE
from stratopt.inputs import MAX_JSON_BYTES, InputFileError, read_input_text
from stratopt.io import check_readable

PLAN_FILE = "plan.json"
"""The name of a plan file in a run folder (``solve`` writes it; ``simulate``, ``retime`` and
``animate`` read it from a folder)."""
SCHEMA_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)
"""Schema versions :meth:`Plan.from_dict` reads (1: no recorded model; 2: no ramp segments)."""
HASH_PREFIX = "sha256:"
"""Prefix of :func:`record_hash` (the algorithm)."""
MAX_PLAN_SEGMENTS = 100_000
"""Most segments a plan file may have (the largest committed plan has 3144)."""
MAX_PLAN_SEGMENT_DURATION = 1e4
"""Longest segment of a plan file in seconds (the planner's integrator limit,
:data:`stratopt.systems.flow.MAX_FLOW_BLOCKS` blocks); an infinite one would hang the
re-simulation."""
MAX_PLAN_INPUT = 1e6
"""Largest input magnitude of a plan file (the committed plans stay under 6)."""
MAX_PLAN_STATE = MAX_NUMBER_MAGNITUDE
"""Largest state magnitude of a plan's ``x0`` (as for every number of a config: a start of 1e308
was retimed with "every limit holds")."""
MAX_PLAN_INPUT_INTEGRAL = 1e4
"""Largest ``sum_k T_k max_j |u_kj|`` of a plan file (``u_end`` included): how far its inputs
drive the states, which bounds the re-simulation's work before it starts (DOP853 at rtol 1e-12
takes steps of a few hundredths of that measure). The committed plans stay under 673
(trailer_far); a segment of 1e4 s at inputs 1e6 would integrate for minutes."""


@dataclass(frozen=True)
class Segment:
    """Physical inputs on ``stratum`` for ``duration``: constant ``u``, or a ramp.

    A ramp (``u_end`` given) runs the inputs linearly in time,
    ``u(tau) = u + (u_end - u) tau / duration`` for ``0 <= tau <= duration``: a constant input
    acceleration ``(u_end - u) / duration``. Timed motions (a retiming, the minimum-time motion)
    are sequences of ramps, which is how the inputs stay continuous across segments.
    """

    stratum: str
    duration: float
    u: tuple[float, ...]
    label: str = ""
    u_end: tuple[float, ...] | None = None

    @property
    def is_ramp(self) -> bool:
        """True when the inputs change linearly over the segment (``u_end`` given)."""
        return self.u_end is not None

    @property
    def final_inputs(self) -> tuple[float, ...]:
        """The inputs at the end of the segment (``u_end`` of a ramp, else ``u``)."""
        return self.u if self.u_end is None else self.u_end

    @property
    def input_rate(self) -> np.ndarray:
        """``du/dt`` on the segment: ``(u_end - u) / duration`` for a ramp, else 0."""
        u = np.asarray(self.u, dtype=float)
        if self.u_end is None or self.duration <= 0:
            return np.zeros_like(u)
        return (np.asarray(self.u_end, dtype=float) - u) / self.duration

    def inputs_at(self, tau: np.ndarray | float) -> np.ndarray:
        """``u(tau)`` at local times ``tau`` (rows, one per time; ``(m,)`` for a scalar)."""
        u = np.asarray(self.u, dtype=float)
        t = np.asarray(tau, dtype=float)
        if self.u_end is None or self.duration <= 0:
            return np.broadcast_to(u, (*t.shape, u.size)).copy()
        return u + np.multiply.outer(t, self.input_rate)

    def input_effort(self) -> float:
        """``int_0^T |u(tau)|^2 dtau`` (exact for a ramp: Simpson's rule on a quadratic)."""
        u0 = np.asarray(self.u, dtype=float)
        u1 = np.asarray(self.final_inputs, dtype=float)
        mid = 0.5 * (u0 + u1)
        return float(self.duration * (u0 @ u0 + 4.0 * (mid @ mid) + u1 @ u1) / 6.0)

    def to_dict(self) -> dict[str, Any]:
        """``{stratum, duration, u, label}`` and ``u_end`` for a ramp (plan.json's entry)."""
        out: dict[str, Any] = {
            "stratum": self.stratum,
            "duration": self.duration,
            "u": list(self.u),
            "label": self.label,
        }
        if self.u_end is not None:
            out["u_end"] = list(self.u_end)
        return out


@dataclass
class PlanWaypoint:
    """A waypoint of a plan: the desired ``state`` at time ``t`` (None: free), its ``kind``
    (``described`` or ``inserted`` by the segmenter), the index of the described point it
    belongs to and ``segment_end``, the number of segments after which it is reached."""

    state: list[float]
    t: float | None
    kind: str
    described_index: int
    segment_end: int


@dataclass
class Plan:
    """A plan as written to ``plan.json``."""

    name: str
    problem: str
    state_names: list[str]
    input_names: list[str]
    x0: list[float]
    segments: list[Segment]
    waypoints: list[PlanWaypoint]
    reached: list[list[float]]
    errors: list[float]
    status: str = "converged"
    message: str = ""
    info: dict[str, Any] = field(default_factory=dict)
    model: dict[str, Any] | None = None
    """The resolved model (:func:`stratopt.config.model_record.model_record`), or None."""
    problem_parameters: dict[str, float] = field(default_factory=dict)
    """The parameter overrides of the run (the problem file's values replaced), by name."""
    schema_version: int = SCHEMA_VERSION
    """The version read (a plan written here is always :data:`SCHEMA_VERSION`)."""

    @property
    def model_hash(self) -> str | None:
        """:func:`record_hash` of :attr:`model` (None without a model)."""
        return None if self.model is None else record_hash(self.model)

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": SCHEMA_VERSION,
            "name": self.name,
            "problem": self.problem,
            "state_names": self.state_names,
            "input_names": self.input_names,
            "x0": self.x0,
            "segments": [s.to_dict() for s in self.segments],
            "waypoints": [
                {
                    "state": w.state,
                    "t": w.t,
                    "kind": w.kind,
                    "described_index": w.described_index,
                    "segment_end": w.segment_end,
                }
                for w in self.waypoints
            ],
            "reached": self.reached,
            "errors": self.errors,
            "status": self.status,
            "message": self.message,
            "duration": self.duration,
            "info": self.info,
            "model": self.model,
            "model_hash": self.model_hash,
            "problem_parameters": dict(self.problem_parameters),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "plan") -> Plan:
        """A plan from its JSON object, every field checked.

        Raises
        ------
        StratoptError
            Naming ``source`` and the field (``segments[3].duration``) when a field is missing,
            has the wrong type or length, is not finite, or is out of range: durations in
            ``[0, MAX_PLAN_SEGMENT_DURATION]``, ``|u| <= MAX_PLAN_INPUT``, at most
            :data:`MAX_PLAN_SEGMENTS` segments, ``segment_end`` in ``0..len(segments)``, one entry
            of ``reached`` and ``errors`` per waypoint.
        """
        check = _Checker(source)
        root = check.mapping(data, "")
        version = check.get(root, "schema_version", "")
        if isinstance(version, bool) or version not in READABLE_VERSIONS:
            raise StratoptError(
                f"{source}: schema_version {version!r} is not supported (expected one of "
                f"{', '.join(map(str, READABLE_VERSIONS))})"
            )
        state_names = check.names(check.get(root, "state_names", ""), "state_names")
        input_names = check.names(check.get(root, "input_names", ""), "input_names")
        n, m = len(state_names), len(input_names)
        raw_segments = check.sequence(check.get(root, "segments", ""), "segments")
        if len(raw_segments) > MAX_PLAN_SEGMENTS:
            raise StratoptError(
                f"{source}: segments: {len(raw_segments)} segments, more than the limit of "
                f"{MAX_PLAN_SEGMENTS}"
            )
        segments = []
        for i, raw in enumerate(raw_segments):
            where = f"segments[{i}]"
            seg = check.mapping(raw, where)
            duration = check.number(check.get(seg, "duration", where), f"{where}.duration")
            if not 0 <= duration <= MAX_PLAN_SEGMENT_DURATION:
                raise StratoptError(
                    f"{source}: {where}.duration: {duration!r} is outside [0, "
                    f"{MAX_PLAN_SEGMENT_DURATION:g}] s"
                )
            u = check.vector(check.get(seg, "u", where), f"{where}.u", m)
            if any(abs(v) > MAX_PLAN_INPUT for v in u):
                raise StratoptError(
                    f"{source}: {where}.u: an input exceeds {MAX_PLAN_INPUT:g} in magnitude"
                )
            stratum = check.get(seg, "stratum", where)
            if not isinstance(stratum, str):
                raise StratoptError(f"{source}: {where}.stratum: expected a stratum name")
            label = seg.get("label", "")
            u_end = None
            if "u_end" in seg:
                if version < 3:
                    raise StratoptError(
                        f"{source}: {where}.u_end: ramp segments need schema_version 3"
                    )
                u_end = check.vector(seg["u_end"], f"{where}.u_end", m)
                if any(abs(v) > MAX_PLAN_INPUT for v in u_end):
                    raise StratoptError(
                        f"{source}: {where}.u_end: an input exceeds {MAX_PLAN_INPUT:g} in magnitude"
                    )
                u_end = tuple(u_end)
            segments.append(Segment(stratum, duration, tuple(u), str(label), u_end))
        integral = math.fsum(
            seg.duration * max((abs(v) for v in (*seg.u, *(seg.u_end or ()))), default=0.0)
            for seg in segments
        )
        if integral > MAX_PLAN_INPUT_INTEGRAL:
            raise StratoptError(
                f"{source}: segments: the input integral sum_k T_k max_j |u_kj| = {integral:.3g} "
                f"exceeds the limit of {MAX_PLAN_INPUT_INTEGRAL:g} (the committed plans stay "
                "under 673); its re-simulation would take unbounded work"
            )
        x0 = check.vector(check.get(root, "x0", ""), "x0", n)
        if any(abs(v) > MAX_PLAN_STATE for v in x0):
            raise StratoptError(
                f"{source}: x0: a state exceeds {MAX_PLAN_STATE:g} in magnitude (the bound of "
                "every number a config may hold)"
            )
        raw_waypoints = check.sequence(check.get(root, "waypoints", ""), "waypoints")
        waypoints = []
        for i, raw in enumerate(raw_waypoints):
            where = f"waypoints[{i}]"
            w = check.mapping(raw, where)
            t = w.get("t")
            end = check.integer(check.get(w, "segment_end", where), f"{where}.segment_end")
            if not 0 <= end <= len(segments):
                raise StratoptError(
                    f"{source}: {where}.segment_end: {end} is outside 0..{len(segments)} (the "
                    "number of segments)"
                )
            waypoints.append(
                PlanWaypoint(
                    check.vector(check.get(w, "state", where), f"{where}.state", n),
                    None if t is None else check.number(t, f"{where}.t"),
                    str(w.get("kind", "described")),
                    check.integer(w.get("described_index", i), f"{where}.described_index"),
                    end,
                )
            )
        count = len(waypoints)
        reached = check.sequence(check.get(root, "reached", ""), "reached", count)
        errors = check.sequence(check.get(root, "errors", ""), "errors", count)
        info = root.get("info", {})
        if not isinstance(info, dict):
            raise StratoptError(f"{source}: info: expected a JSON object")
        model, overrides = None, {}
        if version >= 2:
            model, overrides = _recorded_model(check, root)
        return cls(
            name=str(check.get(root, "name", "")),
            problem=check.text(check.get(root, "problem", ""), "problem"),
            state_names=state_names,
            input_names=input_names,
            x0=x0,
            segments=segments,
            waypoints=waypoints,
            reached=[check.vector(r, f"reached[{i}]", n) for i, r in enumerate(reached)],
            errors=[check.number(e, f"errors[{i}]") for i, e in enumerate(errors)],
            status=str(root.get("status", "")),
            message=str(root.get("message", "")),
            info=dict(info),
            model=model,
            problem_parameters=overrides,
            schema_version=int(version),
        )

    @classmethod
    def load(cls, path: Path) -> Plan:
        """Read and check a plan.json (at most :data:`stratopt.inputs.MAX_JSON_BYTES`; JSON's
        ``NaN`` and ``Infinity`` are refused). Reading changes nothing: a plan that the journal
        of an unfinished commit in its folder replaces or removes is refused, naming the way out
        (:func:`stratopt.io.check_readable`); only a command that writes the folder completes
        the commit, so the plan read is never one of a half-installed set."""
        path = Path(path)
        check_readable(path)
        try:
            text = read_input_text(path, MAX_JSON_BYTES, "plan file (plan.json)")
        except InputFileError as exc:
            if exc.reason == "file not found":
                raise StratoptError(f"{path}: no such plan file") from None
            raise
        try:
            data = json.loads(text, parse_constant=_refuse_constant)
        except json.JSONDecodeError as exc:
            raise StratoptError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from exc
        except (ValueError, RecursionError) as exc:
            raise StratoptError(f"{path}: invalid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise StratoptError(f"{path}: a plan is a JSON object")
        return cls.from_dict(data, str(path))


def record_hash(data: Any) -> str:
    """``sha256:<hex>`` of the canonical JSON of ``data`` (sorted keys, compact, ASCII, finite)."""
    text = json.dumps(
        data, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    )
    return HASH_PREFIX + hashlib.sha256(text.encode("ascii")).hexdigest()


def _recorded_model(
    check: _Checker, root: dict[str, Any]
) -> tuple[dict[str, Any] | None, dict[str, float]]:
    """``model`` (its ``model_hash`` checked) and ``problem_parameters`` of a version 2 plan."""
    model = check.get(root, "model", "")
    stored = check.get(root, "model_hash", "")
    if model is None:
        if stored is not None:
            raise check.fail("model_hash", "given without a model")
    else:
        model = check.mapping(model, "model")
        actual = record_hash(model)
        if stored != actual:
            raise check.fail(
                "model_hash",
                f"{stored!r} is not the hash of the recorded model ({actual}): the plan's model "
                "was edited after it was written",
            )
    raw = check.mapping(root.get("problem_parameters", {}), "problem_parameters")
    overrides = {
        check.text(k, "problem_parameters"): check.number(v, f"problem_parameters.{k}")
        for k, v in raw.items()
    }
    return model, overrides


def _refuse_constant(name: str) -> float:
    """``json.loads`` hook for ``NaN``, ``Infinity`` and ``-Infinity``: refuse them."""
    raise ValueError(f"{name} is not a finite number")


class _Checker:
    """Type, length and finiteness checks of a plan's JSON fields, errors naming the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, reason: str) -> StratoptError:
        return StratoptError(
            f"{self.source}: {where}: {reason}" if where else f"{self.source}: {reason}"
        )

    def mapping(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, "expected a JSON object")
        return value

    def get(self, data: dict[str, Any], key: str, where: str) -> Any:
        if key not in data:
            raise self.fail(where, f"missing field {key!r}")
        return data[key]

    def sequence(self, value: Any, where: str, length: int | None = None) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, "expected a list")
        if length is not None and len(value) != length:
            raise self.fail(where, f"has {len(value)} entries, expected {length}")
        return value

    def text(self, value: Any, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(where, "expected a string")
        return value

    def names(self, value: Any, where: str) -> list[str]:
        items = self.sequence(value, where)
        return [self.text(v, f"{where}[{i}]") for i, v in enumerate(items)]

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"expected a number, got {type(value).__name__}")
        try:
            number = float(value)
        except OverflowError:
            raise self.fail(where, "number is too large") from None
        if not math.isfinite(number):
            raise self.fail(where, "number is not finite")
        return number

    def integer(self, value: Any, where: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {type(value).__name__}")
        return value

    def vector(self, value: Any, where: str, length: int) -> list[float]:
        items = self.sequence(value, where, length)
        return [self.number(v, f"{where}[{i}]") for i, v in enumerate(items)]
