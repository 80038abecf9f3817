"""The plan contract: segments, waypoints and plans, what ``plan.json`` holds.

This module sits at the bottom of the layers above ``systems``: simulation, planning, refinement,
timing, manipulation, the pipeline and the CLI read and write plans through it.

``plan.json`` (DESIGN.md) holds, at least: ``schema_version``; ``problem`` (the problem file, relative
to the plan's directory); ``state_names``; ``input_names``; ``x0``; ``segments`` in time order, each
``{stratum, duration, u, label}`` with ``u`` the constant physical inputs in ``input_names`` order;
``waypoints`` (desired states, times, kind and the index of the segment after which each is
reached); ``reached`` (the simulated state at each waypoint) and ``errors``. Simulating the segments
with the problem's dynamics from ``x0`` reproduces ``reached``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stratopt.errors import StratoptError

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Segment:
    """Constant physical inputs ``u`` on ``stratum`` for ``duration``."""

    stratum: str
    duration: float
    u: tuple[float, ...]
    label: str = ""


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
            "segments": [
                {"stratum": s.stratum, "duration": s.duration, "u": list(s.u), "label": s.label}
                for s in self.segments
            ],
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
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "plan") -> Plan:
        try:
            version = data["schema_version"]
            if version != SCHEMA_VERSION:
                raise StratoptError(
                    f"{source}: schema_version {version} is not supported (expected "
                    f"{SCHEMA_VERSION})"
                )
            n, m = len(data["state_names"]), len(data["input_names"])
            segments = []
            for i, s in enumerate(data["segments"]):
                if len(s["u"]) != m:
                    raise StratoptError(
                        f"{source}: segments[{i}].u has {len(s['u'])} values, expected {m}"
                    )
                if float(s["duration"]) < 0:
                    raise StratoptError(f"{source}: segments[{i}].duration is negative")
                segments.append(
                    Segment(
                        str(s["stratum"]),
                        float(s["duration"]),
                        tuple(float(v) for v in s["u"]),
                        str(s.get("label", "")),
                    )
                )
            if len(data["x0"]) != n:
                raise StratoptError(f"{source}: x0 has {len(data['x0'])} values, expected {n}")
            waypoints = [
                PlanWaypoint(
                    [float(v) for v in w["state"]],
                    None if w.get("t") is None else float(w["t"]),
                    str(w.get("kind", "described")),
                    int(w.get("described_index", i)),
                    int(w["segment_end"]),
                )
                for i, w in enumerate(data["waypoints"])
            ]
            return cls(
                name=str(data["name"]),
                problem=str(data["problem"]),
                state_names=list(data["state_names"]),
                input_names=list(data["input_names"]),
                x0=[float(v) for v in data["x0"]],
                segments=segments,
                waypoints=waypoints,
                reached=[[float(v) for v in r] for r in data["reached"]],
                errors=[float(e) for e in data["errors"]],
                status=str(data.get("status", "")),
                message=str(data.get("message", "")),
                info=dict(data.get("info", {})),
            )
        except KeyError as exc:
            raise StratoptError(f"{source}: missing field {exc.args[0]!r}") from exc
        except (TypeError, ValueError) as exc:
            raise StratoptError(f"{source}: malformed plan: {exc}") from exc

    @classmethod
    def load(cls, path: Path) -> Plan:
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise StratoptError(f"{path}: no such plan file") from exc
        except json.JSONDecodeError as exc:
            raise StratoptError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from exc
        if not isinstance(data, dict):
            raise StratoptError(f"{path}: a plan is a JSON object")
        return cls.from_dict(data, str(path))
