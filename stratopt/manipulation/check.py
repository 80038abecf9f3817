"""Independent re-simulation of a relocation plan and the manipulation checks, over the contract.

:class:`stratopt.simulate.HybridSimulator` (DOP853) re-simulates the plan on the model's check
system (domain-aware levels: its hybrid checks also establish that contacts are made only on
valid surface points); on its ``model.check_samples`` samples per segment, for any
:class:`~stratopt.manipulation.contract.RelocationModel`: **no slip** (``contact_point(x, i)``
constant while finger i is in contact), **obstacles** (``clearance(x, i) >= -tolerance``; the
free tips' smallest clearance on the transfer segments reported apart), **limits**
(``limit_values(x) >= 0``), **model checks** (``model_checks(x, assignment) > 0`` on the
segments labelled ``held``, reported elsewhere) and the model's **extras** (``check_extras``,
whose ``violations`` join the check's).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from stratopt.manipulation.contract import RelocationModel
from stratopt.plan import Segment
from stratopt.simulate import HybridSimulation, HybridSimulator

NO_SLIP_TOLERANCE = 1e-9
"""Largest allowed drift of a contact point in contact."""
CLEARANCE_TOLERANCE = 1e-9
"""A clearance or limit below minus this is a violation."""
HELD_PREFIX = "held"
"""Label prefix of the segments on which the model checks must be positive."""


@dataclass
class PlanCheck:
    """Result of re-simulating a relocation plan (module docstring).

    ``status`` is ``"ok"`` or ``"violations"``; ``violations`` lists every failed check;
    ``margins`` holds ``(t, value, held)`` of the first model check on every sample where it
    applies; ``extras`` the model's extra results.
    """

    status: str
    message: str
    simulation: HybridSimulation
    max_slip: float
    min_clearance: float
    min_transfer_clearance: float
    worst_limit: tuple[str, float]
    invalid_contacts: list[str] = field(default_factory=list)
    violations: list[str] = field(default_factory=list)
    min_held_margin: float = float("inf")
    held_samples: int = 0
    resting_margins: list[float] = field(default_factory=list)
    margins: list[tuple[float, float, bool]] = field(default_factory=list)
    extras: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def forces(self) -> dict:
        """The quasi-static contact forces where held (model B), else ``{}``."""
        return self.extras.get("forces", {})

    @property
    def min_over_height(self) -> float | None:
        """The smallest height of a free tip over the object's footprint (model B)."""
        return self.extras.get("min_over_height")


def check_plan(model: RelocationModel, x0: np.ndarray, segments: Sequence[Segment]) -> PlanCheck:
    """Re-simulate ``segments`` from ``x0`` and run every manipulation check (module docstring)."""
    segments = list(segments)
    sim = HybridSimulator(model.check_system).run(
        x0, segments, samples_per_segment=model.check_samples
    )
    violations = list(sim.violations)
    max_slip, min_clear, min_transfer = 0.0, float("inf"), float("inf")
    worst = ("", float("inf"))
    out = PlanCheck("ok", "", sim, 0.0, 0.0, 0.0, worst)
    anchors: dict[str, np.ndarray] = {}
    held_names: set[str] = set()
    for i, (seg, (ts, ys)) in enumerate(zip(segments, sim.samples, strict=True)):
        assignment = model.assignment_of(seg.stratum)
        for f in list(anchors):
            if f not in assignment:
                del anchors[f]
        held = seg.label.startswith(HELD_PREFIX)
        for t, y in zip(ts, ys, strict=True):
            for f in model.finger_names:
                c = model.clearance(y, f)
                min_clear = min(min_clear, c)
                if c < -CLEARANCE_TOLERANCE:
                    violations.append(
                        f"segment {i} ({seg.stratum}): finger {f} penetrates the material "
                        f"(clearance {c:.3g})"
                    )
                if f in assignment:
                    q = model.contact_point(y, f)
                    anchors.setdefault(f, q)
                    max_slip = max(max_slip, float(np.max(np.abs(q - anchors[f]))))
                elif model.transfer_segment(seg.label):
                    min_transfer = min(min_transfer, c)
            for name, v in model.limit_values(y).items():
                if v < worst[1]:
                    worst = (name, v)
                if v < -CLEARANCE_TOLERANCE:
                    violations.append(f"segment {i} ({seg.stratum}): limit {name} = {v:.3g} < 0")
            for name, m in model.model_checks(y, assignment).items():
                out.margins.append((float(t), m, held))
                if not held:
                    out.resting_margins.append(m)
                    continue
                out.held_samples += 1
                held_names.add(name)
                out.min_held_margin = min(out.min_held_margin, m)
                if m <= 0:
                    violations.append(
                        f"segment {i} ({seg.stratum}, {seg.label}): the plan says the object is "
                        f"held but {name} = {m:.3g} <= 0"
                    )
    if max_slip > NO_SLIP_TOLERANCE:
        violations.append(f"a finger in contact slipped by {max_slip:.3g}")
    out.extras = model.check_extras(segments, sim)
    violations += out.extras.pop("violations", [])
    out.invalid_contacts = [
        v for v in sim.violations if "should hold" in v or "not a contact event" in v
    ]
    out.violations = list(dict.fromkeys(violations))
    out.status = "ok" if not out.violations else "violations"
    out.max_slip, out.min_clearance, out.min_transfer_clearance = max_slip, min_clear, min_transfer
    out.worst_limit = worst
    held_text = (
        f", {' and '.join(sorted(held_names))} where held >= {out.min_held_margin:.4g}"
        if out.held_samples
        else ""
    )
    out.message = (
        "no motion planned (0 segments): nothing to re-simulate"
        if not segments
        else f"re-simulated {len(segments)} segments (DOP853): no slip to {max_slip:.2g}, min "
        f"clearance {min_clear:.4g} (transfers {min_transfer:.4g}), worst limit {worst[0]} = "
        f"{worst[1]:.4g}{held_text}"
        if not out.violations
        else f"{len(out.violations)} violation(s); first: {out.violations[0]}"
    )
    return out


__all__ = ["PlanCheck", "check_plan"]
